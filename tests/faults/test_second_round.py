"""Faults of the second round: every writing command owns what it writes, full disks and
write errors, resumable ``analyse --format``, options and sizes checked up front, impossible
packings, snapshots that do not belong, silent overrides, repeated rows, readable messages.

One test (or a few) per class of docs/robustness.md, each with the command a careless or
unlucky user types; the outcome is one line and exit code 2 with nothing touched, or a
rerun whose results are the same bytes as those of an undisturbed run.
"""

import os
import re
import shutil
import subprocess
import sys

import numpy as np
import pandas as pd
import pytest

from mesoloop import rundir
from mesoloop.config import preset, replace_values

from .test_runs import _cli, _here, _one_line_error, _start, _wait_for

#: A run small enough to start, checkpoint and stop in seconds (no record is reached).
TINY = ["--preset", "demo", "--set", "sample.n_particles=100", "--max-steps", "300",
        "--no-progress"]


def _snapshots(folder, n=12):
    """A run of ``n`` hand-made snapshots (small synthetic networks) with its index."""
    from mesoloop.testing import synthetic_network

    snaps = folder / rundir.SNAPSHOTS_DIR
    snaps.mkdir(parents=True)
    rows = []
    for k in range(n):
        net = synthetic_network(8, 8, merge=0.2, seed=k)
        eps, ev, q = 0.002 * k + 3e-7, -0.001 * k + 1e-4 * k * k, 1000.0 * k - 30.0 * k * k
        rundir.write_snapshot(snaps / rundir.snapshot_name(k), {
            "position": net.positions, "radius": net.radii,
            "contacts": np.sort(net.contacts, axis=1), "walls": np.zeros(4),
            "axial_strain": eps, "volumetric_strain": ev, "q": q, "step": np.int64(10 * k),
            "time": 0.1 * k})
        rows.append({"file": rundir.snapshot_name(k), "step": 10 * k, "time": 0.1 * k,
                     "axial_strain": eps, "volumetric_strain": ev, "q": q})
    pd.DataFrame(rows).to_csv(folder / rundir.SNAPSHOT_INDEX, index=False)
    return folder


@pytest.fixture(scope="module")
def hand_run(tmp_path_factory):
    """A hand-made run, untouched (copy it before use)."""
    return _snapshots(tmp_path_factory.mktemp("hand") / "run")


@pytest.fixture(scope="module")
def analysed_hand(hand_run, tmp_path_factory):
    """The hand-made run analysed without images, undisturbed."""
    run = tmp_path_factory.mktemp("analysed_hand") / "run"
    shutil.copytree(hand_run, run)
    res = _here("analyse", run, "--no-images", "--no-progress", "-j", "1")
    assert res.returncode == 0, res.stderr
    return run


def _copy(src, dst):
    shutil.copytree(src, dst, ignore=shutil.ignore_patterns(rundir.LOCK))
    return dst


def _tree(folder):
    """Every file under ``folder`` with its bytes (what 'nothing touched' compares)."""
    return {str(p.relative_to(folder)): p.read_bytes()
            for p in sorted(folder.rglob("*")) if p.is_file()}


# ---------------------------------------------------------------------------------------
# 1. every writing command owns its output
# ---------------------------------------------------------------------------------------

def test_image_network_stats_refuse_a_run_folder(analysed_hand, tmp_path):
    from mesoloop.network import render_network
    from mesoloop.testing import synthetic_network

    run = _copy(analysed_hand, tmp_path / "run")
    render_network(synthetic_network(6, 6, seed=1)).save(rundir.image_path(run, "00005"))
    before = _tree(run)
    # mesoloop image RUN/images/00005.png -o RUN (replaced indexes.csv with a one-row table)
    res = _here("image", run / "images" / "00005.png", "-o", run, "--no-progress", "-j", "1")
    _one_line_error(res, "is a mesoloop run directory", "mesoloop image")
    res = _here("network", "--example", "-o", run)
    _one_line_error(res, "is a mesoloop run directory", "mesoloop network")
    res = _here("stats", run / rundir.INDEXES, "--method", "graph", "-o", run)
    _one_line_error(res, "is a mesoloop run directory")
    res = _here("stats", run / rundir.INDEXES, "--method", "graph", "-o", run / "stats")
    _one_line_error(res, "is a folder of the run")
    res = _here("export", run / "snapshots" / "00000.npz", "-o", run / "mine.vtk")
    _one_line_error(res, "is a mesoloop run directory")
    assert _tree(run) == before
    # the report still reads the run's own table
    assert _here("report", run, "--method", "graph").returncode == 0


def test_a_folder_inside_a_run_waits_for_the_runs_lock(analysed_hand, tmp_path):
    run = _copy(analysed_hand, tmp_path / "run")
    table = tmp_path / "T.csv"
    shutil.copy(run / rundir.INDEXES, table)
    with rundir.RunLock(run, "analyse"):  # as 'mesoloop analyse RUN' holds it
        res = _cli("stats", table, "--method", "graph", "-o", run / "mine")
    _one_line_error(res, "in use by another mesoloop command", "mesoloop analyse")
    assert not (run / "mine").exists()


def test_a_users_files_are_not_overwritten(hand_run, analysed_hand, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    mine = tmp_path / "U"
    mine.mkdir()
    (mine / "loops.csv").write_text("my own loops\n")
    res = _here("network", "--example", "-o", mine)
    _one_line_error(res, "U/loops.csv", "was not written by mesoloop")
    assert sorted(p.name for p in mine.iterdir()) == ["loops.csv"]
    assert (mine / "loops.csv").read_text() == "my own loops\n"
    # mesoloop export SNAPSHOT -o mine.vtk
    (tmp_path / "mine.vtk").write_text("my own vtk\n")
    snap = hand_run / "snapshots" / "00000.npz"
    res = _here("export", snap, "-o", "mine.vtk")
    _one_line_error(res, "mine.vtk", "was not written by mesoloop")
    assert (tmp_path / "mine.vtk").read_text() == "my own vtk\n"
    # a file it wrote itself it replaces; another command's it does not
    for _ in range(2):
        assert _here("export", snap, "-o", "new.vtk").returncode == 0
    owned = (tmp_path / rundir.OWNED).read_text()
    assert '"new.vtk": "export"' in owned and "mine.vtk" not in owned
    res = _here("render", "--snapshot", snap, "-o", "new.vtk.png")
    assert res.returncode == 0, res.stderr
    (tmp_path / "net.png").write_bytes(b"mine")
    res = _here("render", "--snapshot", snap, "-o", "net.png")
    _one_line_error(res, "net.png", "was not written by mesoloop")
    assert (tmp_path / "net.png").read_bytes() == b"mine"
    # stats: a user's scores.csv is refused; a fit_mine.csv beside the tables stays
    out = tmp_path / "st"
    out.mkdir()
    (out / "fit_mine.csv").write_text("mine\n")
    (out / "scores.csv").write_text("mine\n")
    table = analysed_hand / rundir.INDEXES
    res = _here("stats", table, "--method", "graph", "-o", out)
    _one_line_error(res, "st/scores.csv: exists and was not written by mesoloop")
    assert sorted(p.name for p in out.iterdir()) == ["fit_mine.csv", "scores.csv"]
    (out / "scores.csv").unlink()
    res = _here("stats", table, "--method", "graph", "-o", out)
    assert res.returncode == 0, res.stderr
    assert (out / "fit_mine.csv").read_text() == "mine\n" and (out / "scores.csv").is_file()


# ---------------------------------------------------------------------------------------
# 2. full disks and write errors
# ---------------------------------------------------------------------------------------

def _limited(blocks, *args, cwd=None):
    """The command in a shell whose file size limit is ``blocks`` (of 512 bytes)."""
    cmd = " ".join(["ulimit -f", str(blocks), ";", "exec", sys.executable, "-m", "mesoloop",
                    *(f"'{a}'" for a in map(str, args))])
    return subprocess.run(["bash", "-c", cmd], capture_output=True, text=True, timeout=300,
                          cwd=cwd, env={**os.environ, "PYTHONUNBUFFERED": "1"})


def _same_checkpoint(a, b):
    """Two checkpoints hold the same state (all but the wall-clock seconds)."""
    from mesoloop._io import read_npz

    x, y = read_npz(a / rundir.CHECKPOINT), read_npz(b / rundir.CHECKPOINT)
    assert sorted(x) == sorted(y)
    for k in x:
        if k != "d_phase_wall":
            assert np.array_equal(x[k], y[k]), k


@pytest.fixture(scope="module")
def tiny_reference(tmp_path_factory):
    """``mesoloop simulate TINY -o ref``, undisturbed (it also compiles the kernels, so that
    the limited runs below write nothing but their own files)."""
    ref = tmp_path_factory.mktemp("tiny") / "ref"
    res = _cli("simulate", *TINY, "-o", ref)
    assert res.returncode == 0, res.stderr
    return ref


def test_simulate_with_a_file_size_limit(tiny_reference, tmp_path):
    run = tmp_path / "run"
    # the first checkpoint (40 kB) does not fit in 10 kB
    res = _limited(20, "simulate", *TINY, "-o", run)
    _one_line_error(res, f"{run}/checkpoint/state.npz: cannot be written",
                    "file size limit")
    assert "Traceback" not in res.stderr
    # the folder is as it was (absent), so the same command starts the run again
    assert not run.exists()
    res = _cli("simulate", *TINY, "-o", run)
    assert res.returncode == 0, res.stderr
    _same_checkpoint(run, tiny_reference)
    assert (run / rundir.CONFIG).read_bytes() == (tiny_reference / rundir.CONFIG).read_bytes()


def test_a_failed_first_checkpoint_in_an_empty_folder_can_be_rerun(tiny_reference, tmp_path):
    run = tmp_path / "run"
    run.mkdir()
    res = _limited(20, "simulate", *TINY, "-o", run)
    _one_line_error(res, "cannot be written")
    assert sorted(p.name for p in run.iterdir()) == []  # no lock, no empty checkpoint/
    # a folder that an older version left with an empty checkpoint/ is still a new folder
    (run / rundir.CHECKPOINT_DIR).mkdir()
    res = _cli("simulate", *TINY, "-o", run)
    assert res.returncode == 0, res.stderr
    _same_checkpoint(run, tiny_reference)


def _mount_tmpfs(where, size):
    where.mkdir()
    res = subprocess.run(["mount", "-t", "tmpfs", "-o", f"size={size}", "tmpfs", str(where)],
                         capture_output=True, text=True)
    if res.returncode != 0:
        pytest.skip(f"cannot mount a tmpfs here ({res.stderr.strip() or 'not root'}): the "
                    "full-disk test needs one")


def _umount(where):
    subprocess.run(["umount", str(where)], capture_output=True)


@pytest.mark.skipif(sys.platform != "linux", reason="tmpfs is Linux's")
def test_simulate_on_a_full_disk_then_resume(tiny_reference, tmp_path):
    disk = tmp_path / "disk"
    _mount_tmpfs(disk, "64k")
    try:
        run = disk / "run"
        # the first checkpoint fits; the next one (written beside it, then renamed) does not
        res = _cli("simulate", *TINY, "-o", run)
        _one_line_error(res, "cannot be written", "No space left on device")
        assert "Traceback" not in res.stderr
        assert (run / rundir.CHECKPOINT).is_file() and not list(run.rglob("*.part"))
        subprocess.run(["mount", "-o", "remount,size=16m", str(disk)], check=True)
        res = _cli("simulate", "--resume", run, "--max-steps", "300", "--no-progress")
        assert res.returncode == 0, res.stderr
        _same_checkpoint(run, tiny_reference)
    finally:
        _umount(disk)


def test_analyse_with_a_file_size_limit_then_again(hand_run, analysed_hand, tmp_path):
    run = _copy(hand_run, tmp_path / "run")
    res = _limited(2, "analyse", run, "--no-images", "--no-progress", "-j", "1")
    _one_line_error(res, "cannot be written", "file size limit")
    assert not (run / rundir.INDEXES).exists() and not list(run.rglob("*.part"))
    res = _here("analyse", run, "--no-images", "--no-progress", "-j", "1")
    assert res.returncode == 0, res.stderr
    assert (run / rundir.INDEXES).read_bytes() == (analysed_hand / rundir.INDEXES).read_bytes()


@pytest.mark.skipif(sys.platform != "linux", reason="tmpfs is Linux's")
def test_analyse_on_a_full_disk_then_again(hand_run, analysed_hand, tmp_path):
    disk = tmp_path / "disk"
    pages = sum(-(-p.stat().st_size // 4096) for p in hand_run.rglob("*") if p.is_file())
    _mount_tmpfs(disk, str((pages + 12) * 4096))
    try:
        run = _copy(hand_run, disk / "run")
        res = _here("analyse", run, "--no-images", "--no-progress", "-j", "1")
        _one_line_error(res, "cannot be written", "No space left on device")
        subprocess.run(["mount", "-o", "remount,size=16m", str(disk)], check=True)
        res = _here("analyse", run, "--no-images", "--no-progress", "-j", "1")
        assert res.returncode == 0, res.stderr
        assert (run / rundir.INDEXES).read_bytes() == \
            (analysed_hand / rundir.INDEXES).read_bytes()
    finally:
        _umount(disk)


def _report_files(run):
    """The report's results: the statistics, the figures and the page but for its table of
    what ran (which gives the statistics' time from the file times of this call)."""
    files = {k: v for k, v in _tree(run).items()
             if k.startswith((rundir.STATS_DIR, rundir.FIGURES_DIR))}
    page = (run / rundir.REPORT).read_text()
    files[rundir.REPORT] = re.sub(r"<h3>What ran</h3>.*?download summary_run\.csv</a></p>",
                                  "", page, flags=re.S)
    assert "time: statistics" not in files[rundir.REPORT]
    return files


def test_report_with_a_file_size_limit_then_again(analysed_hand, tmp_path):
    (tmp_path / "a").mkdir()
    (tmp_path / "b").mkdir()
    _copy(analysed_hand, tmp_path / "a" / "run")
    _copy(analysed_hand, tmp_path / "b" / "run")
    res = _cli("report", "run", "--method", "graph", cwd=tmp_path / "a")
    assert res.returncode == 0, res.stderr
    res = _limited(8, "report", "run", "--method", "graph", cwd=tmp_path / "b")
    _one_line_error(res, "cannot be written", "file size limit")
    assert not list((tmp_path / "b").rglob("*.part"))
    res = _cli("report", "run", "--method", "graph", cwd=tmp_path / "b")
    assert res.returncode == 0, res.stderr
    assert _report_files(tmp_path / "b" / "run") == _report_files(tmp_path / "a" / "run")


# ---------------------------------------------------------------------------------------
# 3. analyse --format resumes
# ---------------------------------------------------------------------------------------

def test_analyse_format_killed_then_run_again(tmp_path):
    from mesoloop.testing import synthetic_network

    frames = tmp_path / "frames"
    frames.mkdir()
    for k in range(10):  # large enough to be caught in the middle
        net = synthetic_network(30, 30, merge=0.2, seed=k)
        np.savez(frames / f"f{k:02d}.npz", position=net.positions, radius=net.radii,
                 contacts=np.sort(net.contacts, axis=1), step=np.int64(100 * k))
    pattern = str(frames / "*.npz")
    args = ["analyse", "--format", "snapshot", pattern, "--no-images", "--no-progress",
            "-j", "1", "-o"]
    ref = tmp_path / "ref"
    assert _here(*args, ref).returncode == 0
    out = tmp_path / "out"
    proc = _start(*args, out)
    _wait_for(rundir.rows_path(out, "00001"), proc)
    proc.kill()
    proc.communicate()
    done = {p.name: p.stat().st_mtime_ns for p in (out / rundir.LOOPS_DIR).glob("*_rows.json")}
    assert done and not (out / rundir.INDEXES).exists()
    res = _here(*args, out)  # (was: 'holds no mesoloop run')
    assert res.returncode == 0, res.stderr
    for name, mtime in done.items():  # not analysed again
        assert (out / rundir.LOOPS_DIR / name).stat().st_mtime_ns == mtime, name
    assert (out / rundir.INDEXES).read_bytes() == (ref / rundir.INDEXES).read_bytes()
    # analyse OUT on it keeps the step and time columns
    (out / rundir.INDEXES).unlink()
    assert _here("analyse", out, "--no-images", "--no-progress", "-j", "1").returncode == 0
    assert (out / rundir.INDEXES).read_bytes() == (ref / rundir.INDEXES).read_bytes()
    # other inputs into the same folder are refused
    res = _here("analyse", "--format", "snapshot", str(frames / "f0[0-4].npz"),
                "--no-images", "--no-progress", "-o", out)
    _one_line_error(res, "holds the analysis of other inputs")


# ---------------------------------------------------------------------------------------
# 4. options checked before any work
# ---------------------------------------------------------------------------------------

@pytest.mark.parametrize("option, value, words", [
    ("--px-per-diameter", "-5", "analysis.px_per_diameter (px) must be positive"),
    ("--px-per-diameter", "0", "analysis.px_per_diameter (px) must be positive"),
    ("--px-per-diameter", "nan", "analysis.px_per_diameter must be finite"),
    ("--px-per-diameter", "inf", "analysis.px_per_diameter must be finite"),
    ("--line-width", "0", "analysis.line_width (px) must be positive"),
    ("--line-width", "1000", None),
])
def test_analyse_options_checked_before_any_work(hand_run, tmp_path, option, value, words):
    run = _copy(hand_run, tmp_path / "run")
    before = _tree(run)
    res = _here("analyse", run, "--no-progress", "-j", "1", f"{option}={value}")
    if words is None:  # judged against the scale
        _one_line_error(res, "--line-width", "must be below half of the rendering scale "
                        "(px_per_diameter 20 / 2 = 10 px), or lines close the smallest loops")
    else:
        _one_line_error(res, f"{option}: {words}")
    assert "snapshots failed" not in res.stderr and "the others" not in res.stderr
    assert _tree(run) == before and not (run / rundir.LOOPS_DIR).exists()


def test_other_commands_options_by_their_names(analysed_hand, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    table = analysed_hand / rundir.INDEXES
    for args, words in (
            (["simulate", "--preset", "demo", "--max-axial-strain", "nan", "-o", "x"],
             "--max-axial-strain: protocol.max_axial_strain must be finite"),
            (["simulate", "--preset", "demo", "--particles", "5", "-o", "x"],
             "--particles: sample.n_particles must be at least 10"),
            (["stats", table, "--max-axial-strain", "nan", "-o", "x"],
             "--max-axial-strain: must be a finite number"),
            (["stats", table, "--components", "0", "-o", "x"], "--components: must be at least 1"),
            (["report", analysed_hand, "--max-axial-strain", "-1"],
             "--max-axial-strain: analysis.max_axial_strain must be positive"),
            (["render", "--example", "--line-width", "0", "-o", "x.png"],
             "--line-width: analysis.line_width (px) must be positive"),
            (["stats", table, "--max-iter", "0", "-o", "x"],
             "--max-iter: analysis.varimax_max_iter must be at least 1"),
            (["image", "x.png", "--probe", "0", "-o", "x"],
             "--probe: analysis.probe (px) must be at least 1")):
        res = _here(*args)
        _one_line_error(res, words)
    assert not (tmp_path / "x").exists() and not (tmp_path / "x.png").exists()


# ---------------------------------------------------------------------------------------
# 5. sizes within reach
# ---------------------------------------------------------------------------------------

def test_sizes_within_reach(tmp_path, monkeypatch):
    from mesoloop.dem import biaxial

    # the bound follows the memory available (8 GB here, whatever the machine has)
    monkeypatch.setattr(biaxial, "_available_memory", lambda: 8 * 10 ** 9)
    res = _here("simulate", "--preset", "demo", "--set", "sample.n_particles=100000000",
                "-o", tmp_path / "r")
    _one_line_error(res, "100,000,000 disks need about 102 GB of memory",
                    "more than the 8 GB available")
    res = _here("simulate", "--preset", "demo", "--set", "sample.n_particles=1e30",
                "-o", tmp_path / "r")
    _one_line_error(res, "sample.n_particles must be an integer, got 1e30")
    res = _here("simulate", "--preset", "demo", "--set", "sample.seed=1.0", "-o", tmp_path / "r")
    _one_line_error(res, "sample.seed must be an integer")
    assert not (tmp_path / "r").exists()


# ---------------------------------------------------------------------------------------
# 6. impossible packings
# ---------------------------------------------------------------------------------------

def _packing(path, n=50, r=0.5e-3, edit=None):
    xs, ys = np.meshgrid(np.arange(5), np.arange(n // 5))
    pos = np.c_[xs.ravel(), ys.ravel()].astype(float) * 2.04 * r + r
    rad = np.full(n, r)
    walls = np.array([0.0, 5 * 2.04 * r, 0.0, n // 5 * 2.04 * r])
    if edit is not None:
        edit(pos, rad)
    np.savez(path, position=pos, radius=rad, contacts=np.zeros((0, 2), np.int64),
             walls=walls)
    return path


@pytest.mark.parametrize("edit, words", [
    (lambda pos, rad: pos.__setitem__(1, pos[0]), "disks 0 and 1 have centres 0 m apart"),
    (lambda pos, rad: rad.__setitem__(7, 0.02), "disk 7 (diameter 0.04 m) is larger than its box"),
    (lambda pos, rad: pos.__setitem__(3, (-1.0, 0.0)), "disk 3 (centre -1, 0) lies outside"),
])
def test_impossible_packings_are_refused_up_front(tmp_path, edit, words):
    pack = _packing(tmp_path / "p.npz", edit=edit)
    res = _here("simulate", "--preset", "demo", "--start-from", pack, "-o", tmp_path / "run")
    _one_line_error(res, f"{pack}: {words}")
    assert not (tmp_path / "run").exists()


def test_every_start_from_message_names_the_file(tmp_path):
    (tmp_path / "text.npz").write_text("not a packing\n")
    res = _here("simulate", "--preset", "demo", "--start-from", tmp_path / "text.npz",
                "-o", tmp_path / "run")
    _one_line_error(res, f"{tmp_path / 'text.npz'}: ", "does not begin as a zip archive")
    assert "allow_pickle" not in res.stderr
    np.savez(tmp_path / "nowalls.npz", position=np.zeros((2, 2)), radius=np.ones(2),
             contacts=np.zeros((0, 2), np.int64))
    res = _here("simulate", "--preset", "demo", "--start-from", tmp_path / "nowalls.npz",
                "-o", tmp_path / "run")
    _one_line_error(res, f"{tmp_path / 'nowalls.npz'}: has no walls")


# ---------------------------------------------------------------------------------------
# 7. snapshots checked against the run's index
# ---------------------------------------------------------------------------------------

def test_a_snapshot_from_another_run_is_refused(hand_run, tmp_path):
    from mesoloop.testing import synthetic_network

    run = _copy(hand_run, tmp_path / "run")
    other = synthetic_network(10, 10, seed=99)
    rundir.write_snapshot(run / "snapshots" / "00003.npz", {
        "position": other.positions, "radius": other.radii,
        "contacts": np.sort(other.contacts, axis=1), "axial_strain": 0.05})
    res = _here("analyse", run, "--no-images", "--no-progress", "-j", "1")
    _one_line_error(res, "snapshots/00003.npz: is not the snapshot that snapshots/index.csv "
                         "lists", "100 disks where the run has 64", "axial strain 0.05")
    assert not (run / rundir.LOOPS_DIR).exists() and not (run / rundir.INDEXES).exists()
    # copied over another snapshot of the same run: the strains tell
    run = _copy(hand_run, tmp_path / "run2")
    shutil.copy(run / "snapshots" / "00001.npz", run / "snapshots" / "00004.npz")
    res = _here("analyse", run, "--no-images", "--no-progress", "-j", "1")
    _one_line_error(res, "00004.npz: is not the snapshot", "step 10 where the index has 40")


# ---------------------------------------------------------------------------------------
# 8. no silent overrides
# ---------------------------------------------------------------------------------------

def test_no_silent_overrides(tmp_path):
    pack = _packing(tmp_path / "pack50.npz")
    res = _here("simulate", "--preset", "demo", "--start-from", pack, "--set",
                "sample.n_particles=1000", "-o", tmp_path / "run")
    _one_line_error(res, "pack50.npz: holds 50 disks, but --set sample.n_particles asks for 1000")
    res = _here("simulate", "--preset", "demo", "--start-from", pack, "--particles", "60",
                "-o", tmp_path / "run")
    _one_line_error(res, "--particles asks for 60")
    for name in ("paper", "bogus"):
        cfg = tmp_path / f"{name}.toml"
        cfg.write_text(f'preset = "{name}"\n[sample]\nseed = 3\n')
        res = _here("simulate", "--preset", "demo", "--config", cfg, "-o", tmp_path / "run")
        _one_line_error(res, f"{name}.toml: names preset = '{name}', and --preset demo was given")
    assert not (tmp_path / "run").exists()
    # both saying the same is no contradiction
    from mesoloop.config import resolve_config

    (tmp_path / "demo.toml").write_text('preset = "demo"\n[sample]\nseed = 3\n')
    c = resolve_config("demo", tmp_path / "demo.toml")
    assert c == replace_values(preset("demo"), {"sample": {"seed": 3}})


# ---------------------------------------------------------------------------------------
# 9. statistics on repeated rows
# ---------------------------------------------------------------------------------------

def test_stats_refuses_repeated_rows(analysed_hand, tmp_path):
    table = pd.read_csv(analysed_hand / rundir.INDEXES)
    pd.concat([table, table]).to_csv(tmp_path / "twice.csv", index=False)
    res = _here("stats", tmp_path / "twice.csv", "--method", "graph", "-o", tmp_path / "out")
    _one_line_error(res, "data rows 1 and 25 are the same observation",
                    "snapshot 0, method graph", "12 repeated row(s)")
    assert not (tmp_path / "out").exists()
    # without a snapshot column, a row whose every value repeats is refused the same way
    plain = table[table["method"] == "graph"].drop(columns=["snapshot", "method"])
    pd.concat([plain, plain.iloc[:1]]).to_csv(tmp_path / "plain.csv", index=False)
    res = _here("stats", tmp_path / "plain.csv", "-o", tmp_path / "out")
    _one_line_error(res, "data rows 1 and 13 are the same observation", "all values equal")


# ---------------------------------------------------------------------------------------
# 11. messages a person can read
# ---------------------------------------------------------------------------------------

def test_messages_a_person_can_read(analysed_hand, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    res = _here("report", _copy(analysed_hand, tmp_path / "run"), "--method", "graph",
                "--max-axial-strain", "0.001")
    _one_line_error(res, "with axial strain at most 0.0011")
    assert "None" not in res.stderr and "np.float64" not in res.stderr
    (tmp_path / "p.csv").write_text("id,x,y,radius\n1,0,0,1\n2,5,0,1\n3,0,5,1\n")
    (tmp_path / "c.csv").write_text("i,j\n1,2\n")
    res = _here("network", "--particles", "p.csv", "--contacts", "c.csv", "-o", "out")
    assert res.returncode == 0, res.stderr
    assert "0 loops: L3 n/a, L4 n/a, L5 n/a, L6+ n/a" in res.stdout and "nan" not in res.stdout
    many = os.cpu_count() * 4
    res = _here("analyse", tmp_path / "run", "--no-images", "--no-progress", "-j", str(many))
    assert res.returncode == 0, res.stderr
    assert f"--jobs {many} is more than the" in res.stderr and "; using " in res.stderr

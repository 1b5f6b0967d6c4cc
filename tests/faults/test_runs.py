"""Fault injection on run directories: concurrent writers, kills, edits, stale files.

Each test does what a hostile but realistic user does to a run (two commands on one folder,
SIGKILL at a random moment, an edited config.toml, a deleted snapshot) and checks the
outcome the project promises: one line and exit code 2, or a rerun whose results are the
same bytes as those of a run that was never disturbed.
"""

import os
import signal
import subprocess
import sys
import time

import numpy as np
import pandas as pd
import pytest

from mesoloop import rundir
from mesoloop.config import preset, replace_values, save_config
from mesoloop.dem import run_biaxial

#: A run long enough to be caught in the middle (a few seconds of stepping).
MEDIUM = {"sample": {"n_particles": 300, "seed": 2}, "protocol": {"max_axial_strain": 0.003},
          "records": {"snapshot_every_fine": 0.0003, "history_every": 0.0005}}
ENV = {**os.environ, "PYTHONUNBUFFERED": "1"}


def _cli(*args, **kw):
    """The command in a process of its own (for what needs one: signals, kills, locks)."""
    return subprocess.run([sys.executable, "-m", "mesoloop", *map(str, args)],
                          capture_output=True, text=True, env=ENV, timeout=300, **kw)


class _Result:
    def __init__(self, res):
        self.returncode, self.stdout, self.stderr = res.exit_code, res.stdout, res.stderr


def _here(*args):
    """The command in this process (click's runner): the same code, without the start-up."""
    from click.testing import CliRunner

    from mesoloop.cli import main

    return _Result(CliRunner().invoke(main, [str(a) for a in args]))


def _start(*args):
    return subprocess.Popen([sys.executable, "-m", "mesoloop", *map(str, args)],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=ENV)


def _wait_for(path, proc, timeout=120):
    deadline = time.monotonic() + timeout
    while not path.exists():
        assert proc.poll() is None, proc.communicate()
        assert time.monotonic() < deadline, f"{path} never appeared"
        time.sleep(0.01)


def _one_line_error(res, *words):
    lines = res.stderr.strip().splitlines()
    assert res.returncode == 2, (res.returncode, res.stdout, res.stderr)
    assert len(lines) == 1 and lines[0].startswith("mesoloop: error: "), res.stderr
    for w in words:
        assert w in lines[0], (w, lines[0])


def _same_run(a, b):
    """History, snapshot index and every snapshot array equal, bit for bit."""
    assert (a / rundir.HISTORY).read_bytes() == (b / rundir.HISTORY).read_bytes()
    assert (a / rundir.SNAPSHOT_INDEX).read_bytes() == (b / rundir.SNAPSHOT_INDEX).read_bytes()
    sa = sorted((a / rundir.SNAPSHOTS_DIR).glob("*.npz"))
    sb = sorted((b / rundir.SNAPSHOTS_DIR).glob("*.npz"))
    assert [p.name for p in sa] == [p.name for p in sb]
    for x, y in zip(sa, sb):
        ax, ay = rundir.read_snapshot_arrays(x), rundir.read_snapshot_arrays(y)
        assert list(ax) == list(ay)
        for k in ax:
            assert np.array_equal(ax[k], ay[k]), (x.name, k)


@pytest.fixture(scope="module")
def medium(tmp_path_factory):
    """The parameters (as a TOML file) and an undisturbed run of them."""
    base = tmp_path_factory.mktemp("medium")
    config = replace_values(preset("demo"), MEDIUM)
    save_config(config, base / "medium.toml")
    run_biaxial(config, base / "reference")
    return base / "medium.toml", base / "reference"


@pytest.fixture(scope="module")
def analysed(medium, tmp_path_factory):
    """A copy of the reference run, analysed once without disturbance."""
    import shutil

    run = tmp_path_factory.mktemp("analysed") / "run"
    shutil.copytree(medium[1], run)
    res = _here("analyse", run, "--no-progress", "-j", "1")
    assert res.returncode == 0, res.stderr
    return run


def test_two_writers_on_one_folder(medium, tmp_path):
    cfg, ref = medium
    run = tmp_path / "run"
    first = _start("simulate", "--config", cfg, "--no-progress", "-o", run)
    _wait_for(run / rundir.CHECKPOINT, first)
    # paused, so that it is surely still at work (holding the folder) while the others try
    first.send_signal(signal.SIGSTOP)
    try:
        second = _cli("simulate", "--preset", "demo", "--seed", "9", "--no-progress", "-o",
                      run)
        _one_line_error(second, "in use by another mesoloop command", "simulate")
        analyse = _cli("analyse", run, "--no-progress")
        _one_line_error(analyse, "in use by another mesoloop command")
    finally:
        first.send_signal(signal.SIGCONT)
    out, err = first.communicate(timeout=300)
    assert first.returncode == 0, err
    # the folder holds the first run only, complete
    assert (run / rundir.CONFIG).read_text() == (ref / rundir.CONFIG).read_text()
    _same_run(run, ref)


def test_a_folder_of_the_users_is_not_overwritten(tmp_path):
    run = tmp_path / "mine"
    run.mkdir()
    (run / "history.csv").write_text("my,own\n1,2\n")
    res = _here("simulate", "--preset", "demo", "--no-progress", "-o", run)
    _one_line_error(res, "is not empty", "history.csv")
    assert sorted(p.name for p in run.iterdir()) == ["history.csv"]
    assert (run / "history.csv").read_text() == "my,own\n1,2\n"
    res = _here("run", "--preset", "demo", "--no-progress", "-o", run)
    _one_line_error(res, "is not empty")
    res = _here("simulate", "--preset", "demo", "--no-progress", "-o", run / "history.csv")
    assert res.returncode == 2 and "file" in res.stderr


def test_resume_refuses_an_edited_config(medium, tmp_path):
    cfg, _ = medium
    run = tmp_path / "run"
    res = _here("simulate", "--config", cfg, "--max-steps", "500", "--no-progress", "-o", run)
    assert res.returncode == 0, res.stderr
    text = (run / rundir.CONFIG).read_text()
    (run / rundir.CONFIG).write_text(text.replace("friction = 0.5", "friction = 0.3"))
    before = (run / rundir.CHECKPOINT).read_bytes()
    res = _here("simulate", "--resume", run, "--no-progress")
    _one_line_error(res, "no longer matches", "contact.friction = 0.5 in the checkpoint, 0.3 now")
    assert (run / rundir.CHECKPOINT).read_bytes() == before
    # put back, it resumes
    (run / rundir.CONFIG).write_text(text)
    res = _here("simulate", "--resume", run, "--max-steps", "600", "--no-progress")
    assert res.returncode == 0, res.stderr


def _killed_and_resumed(cfg, run, rng, scale):
    """``simulate`` killed (SIGKILL) up to three times at random moments after its first
    checkpoint, resumed after each; the number of kills that landed while it ran."""
    proc = _start("simulate", "--config", cfg, "--no-progress", "-o", run)
    _wait_for(run / rundir.CHECKPOINT, proc)
    kills = 0
    for _ in range(3):
        time.sleep(scale * rng.uniform(0.1, 1.5))
        if proc.poll() is None:
            proc.kill()
            kills += 1
        proc.communicate()
        if proc.returncode == 0:
            break
        proc = _start("simulate", "--resume", run, "--no-progress")
    out, err = proc.communicate(timeout=300)
    assert proc.returncode == 0, err
    return kills


def test_sigkill_anywhere_then_resume_gives_the_same_bytes(medium, tmp_path):
    cfg, ref = medium
    rng = np.random.default_rng(7)
    # the run lasts about a second after its first checkpoint on a free machine (FIRE's
    # short isotropic stage), so a kill may come after its end; then the whole test is
    # done again in a new folder, the waits halved, until a kill lands in the run
    for attempt in range(5):
        run = tmp_path / f"run{attempt}"
        kills = _killed_and_resumed(cfg, run, rng, scale=0.5 ** attempt)
        if kills:
            break
    assert kills >= 1
    assert not list(run.rglob(f"*{_part()}"))
    _same_run(run, ref)


def _part():
    from mesoloop._io import PART_SUFFIX

    return PART_SUFFIX


def test_sigterm_checkpoints_and_exits_143(medium, tmp_path):
    # (SIGINT and 130: tests/dem/test_biaxial.py, and the image test below)
    cfg, ref = medium
    run = tmp_path / "run"
    proc = _start("simulate", "--config", cfg, "--no-progress", "-o", run)
    _wait_for(run / rundir.CHECKPOINT, proc)
    time.sleep(0.3)
    proc.send_signal(signal.SIGTERM)
    out, err = proc.communicate(timeout=120)
    assert proc.returncode == 143, (out, err)
    assert "--resume" in out
    res = _cli("simulate", "--resume", run, "--no-progress")
    assert res.returncode == 0, res.stderr
    _same_run(run, ref)


def test_analyse_killed_redoes_only_the_unfinished(medium, analysed, tmp_path):
    import shutil

    run = tmp_path / "run"
    shutil.copytree(medium[1], run)
    proc = _start("analyse", run, "--no-progress", "-j", "1")
    _wait_for(rundir.rows_path(run, "00001"), proc)
    proc.kill()
    proc.communicate()
    done = {p.name: p.stat().st_mtime_ns for p in (run / rundir.LOOPS_DIR).glob("*_rows.json")}
    assert 2 <= len(done) < len(list((run / rundir.SNAPSHOTS_DIR).glob("*.npz")))
    assert not (run / rundir.INDEXES).exists()
    res = _cli("analyse", run, "--no-progress", "-j", "1")
    assert res.returncode == 0, res.stderr
    # the snapshots done before the kill were not analysed again
    for name, mtime in done.items():
        assert (run / rundir.LOOPS_DIR / name).stat().st_mtime_ns == mtime, name
    assert not list(run.rglob(f"*{_part()}"))
    assert (run / rundir.INDEXES).read_bytes() == (analysed / rundir.INDEXES).read_bytes()
    for p in (analysed / rundir.IMAGES_DIR).glob("*.png"):
        assert (run / rundir.IMAGES_DIR / p.name).read_bytes() == p.read_bytes()


def test_analyse_in_parallel_gives_the_same_bytes(medium, analysed, tmp_path):
    import shutil

    run = tmp_path / "run"
    shutil.copytree(medium[1], run)
    res = _cli("analyse", run, "--no-progress", "-j", "2")
    assert res.returncode == 0, res.stderr
    assert (run / rundir.INDEXES).read_bytes() == (analysed / rundir.INDEXES).read_bytes()
    for p in (analysed / rundir.LOOPS_DIR).iterdir():
        if not p.name.endswith("_rows.json"):  # those carry the source file's timestamp
            assert (run / rundir.LOOPS_DIR / p.name).read_bytes() == p.read_bytes(), p.name


def test_analyse_refuses_a_run_with_a_snapshot_missing(medium, tmp_path):
    import shutil

    run = tmp_path / "run"
    shutil.copytree(medium[1], run)
    (run / rundir.SNAPSHOTS_DIR / "00002.npz").unlink()
    res = _here("analyse", run, "--no-progress")
    _one_line_error(res, "lists 00002.npz, which is missing")
    assert not (run / rundir.INDEXES).exists()


def test_a_broken_snapshot_is_named_and_the_others_finish(medium, tmp_path):
    import shutil

    run = tmp_path / "run"
    shutil.copytree(medium[1], run)
    bad = run / rundir.SNAPSHOTS_DIR / "00003.npz"
    bad.write_bytes(bad.read_bytes()[:200])
    res = _here("analyse", run, "--no-progress", "-j", "2")
    assert res.returncode == 2, res.stderr
    assert "00003.npz" in res.stderr and "truncated or corrupt" in res.stderr
    n = len(list((run / rundir.SNAPSHOTS_DIR).glob("*.npz")))
    assert len(list((run / rundir.LOOPS_DIR).glob("*_rows.json"))) == n - 1
    assert not (run / rundir.INDEXES).exists()


def test_report_without_indexes_is_refused(medium, tmp_path):
    import shutil

    run = tmp_path / "run"
    shutil.copytree(medium[1], run)
    res = _here("report", run)
    _one_line_error(res, "has no indexes.csv", "mesoloop analyse")
    assert not (run / rundir.REPORT).exists()
    (run / rundir.INDEXES).write_text("")
    res = _here("report", run, "--no-stats")
    _one_line_error(res, "indexes.csv")
    (run / rundir.INDEXES).write_text("axial_strain,omega_3\nabc,def\n")
    res = _here("report", run, "--no-stats")
    _one_line_error(res, "indexes.csv")


def test_stats_into_an_earlier_stats_folder(tmp_path):
    from ..stats.paper_data import TABLE2

    cols = list(rundir.INDEX_COLUMNS)
    df = pd.DataFrame(TABLE2[:, 1:] / 100, columns=cols)
    df.insert(0, "axial_strain", TABLE2[:, 0] / 100)
    df["q"] = np.linspace(0, 1, len(df)) ** 0.5 + 0.01 * np.sin(np.arange(len(df)))
    df.to_csv(tmp_path / "with_q.csv", index=False)
    df.drop(columns="q").to_csv(tmp_path / "without_q.csv", index=False)
    out = tmp_path / "stats"
    assert _here("stats", tmp_path / "with_q.csv", "-o", out).returncode == 0
    assert (out / "regression_q.csv").is_file()
    (out / "my_notes.csv").write_text("mine\n")
    assert _here("stats", tmp_path / "without_q.csv", "-o", out).returncode == 0
    assert not (out / "regression_q.csv").exists() and not (out / "fit_q.csv").exists()
    assert (out / "regression_axial_strain.csv").is_file()
    assert (out / "my_notes.csv").read_text() == "mine\n"


def test_image_run_twice_into_its_input_folder(tmp_path):
    from mesoloop.network import render_network
    from mesoloop.testing import synthetic_network

    folder = tmp_path / "D"
    for k in range(2):
        render_network(synthetic_network(5, 5, merge=0.3, seed=k)).save(folder / f"n{k}.png")
    for _ in range(2):
        res = _here("image", f"{folder}/**/*.png", "-o", folder, "--no-progress")
        assert res.returncode == 0, res.stderr
        table = pd.read_csv(folder / rundir.INDEXES)
        assert sorted(table["stem"]) == ["n0", "n1"]
    res = _here("image", folder / "n0" / "overlay.png", "-o", tmp_path / "x", "--no-progress")
    assert res.returncode == 2 and "is an output of 'mesoloop image'" in res.stderr


def test_image_interrupted_writes_the_table_of_the_images_done(tmp_path):
    from mesoloop.network import render_network
    from mesoloop.testing import synthetic_network

    folder = tmp_path / "imgs"
    n = 40
    for k in range(n):
        render_network(synthetic_network(12, 12, merge=0.3, seed=k),
                       px_per_diameter=40).save(folder / f"n{k:02d}.png")
    out = tmp_path / "out"
    # Python keeps SIGINT ignored when its parent ignored it (a suite started as a
    # background job from a non-interactive shell): give the command Python's own handler,
    # as an interactive shell would, so that the test does not depend on how it was started
    code = ("import runpy, signal, sys; signal.signal(signal.SIGINT, signal.default_int_handler);"
            " sys.argv = ['mesoloop', *sys.argv[1:]]; runpy.run_module('mesoloop', "
            "run_name='__main__')")
    proc = subprocess.Popen([sys.executable, "-c", code, "image", f"{folder}/*.png", "-o",
                             str(out), "--no-progress", "-j", "1"], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, env=ENV)
    _wait_for(out / "n01" / "summary.json", proc)
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 130, err
    table = pd.read_csv(out / rundir.INDEXES)
    assert 2 <= len(table) < n
    assert list(table["stem"]) == [f"n{k:02d}" for k in range(len(table))]


def test_an_extreme_configuration_ends_in_a_named_blow_up(tmp_path):
    res = _here("simulate", "--preset", "demo", "--set", "sample.n_particles=100", "--set",
                "servo.max_velocity=1e4", "--set", "protocol.confining_stress=1e12",
                "--no-progress", "-o", tmp_path / "run")
    assert res.returncode == 3, (res.stdout, res.stderr)
    assert "mesoloop: error: disk " in res.stderr and " at step " in res.stderr
    assert "last checkpoint" in res.stderr


def test_run_killed_anywhere_then_resumed_gives_the_same_bytes(medium, analysed, tmp_path):
    cfg, ref = medium
    run = tmp_path / "run"
    rng = np.random.default_rng(11)
    proc = _start("run", "--config", cfg, "--no-progress", "-j", "1", "-o", run)
    _wait_for(run / rundir.CHECKPOINT, proc)
    kills = 0
    for _ in range(2):
        time.sleep(rng.uniform(1.0, 6.0))
        if proc.poll() is None:
            proc.kill()
            kills += 1
        proc.communicate()
        if proc.returncode == 0:
            break
        proc = _start("run", "--resume", "--no-progress", "-j", "1", "-o", run)
    out, err = proc.communicate(timeout=300)
    assert proc.returncode == 0, err
    assert kills >= 1
    _same_run(run, ref)
    assert (run / rundir.INDEXES).read_bytes() == (analysed / rundir.INDEXES).read_bytes()
    assert (run / rundir.REPORT).is_file() and (run / rundir.PCA).is_file()

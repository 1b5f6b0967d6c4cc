"""The biaxial protocol on a tiny sample: run directory format, resume, blow-up, CLI."""

import dataclasses
import os
import signal
import subprocess
import sys
import time

import numpy as np
import pandas as pd
import pytest
from click.testing import CliRunner

from mesoloop import rundir
from mesoloop.cli import main
from mesoloop.config import load_config, preset, replace_values, save_config
from mesoloop.dem import BlowUpError, record_strains, run_biaxial
from mesoloop.export import export_snapshot
from mesoloop.errors import InputError

TINY = {
    "sample": {"n_particles": 40, "seed": 3},
    "protocol": {"growth_steps": 2000, "max_axial_strain": 0.006, "check_interval": 100},
    "records": {"snapshot_fine_until": 0.003, "snapshot_every_coarse": 0.002},
}
DESIGN_COLUMNS = [
    "time", "step", "axial_strain", "volumetric_strain", "sigma1", "sigma3", "q",
    "coordination_number", "n_contacts", "n_rattlers", "stage", "sigma1_bottom", "love_xx",
    "love_yy", "love_xy", "unbalanced_ratio",
]


@pytest.fixture(scope="module")
def tiny_config():
    return replace_values(preset("demo"), TINY)


@pytest.fixture(scope="module")
def reference_run(tmp_path_factory, tiny_config):
    run = tmp_path_factory.mktemp("ref") / "run"
    res = run_biaxial(tiny_config, run)
    assert res.status == "finished"
    return run, res


def test_record_strains_follow_the_records_section():
    cfg = preset("paper")
    hist, snaps = record_strains(cfg)
    assert hist[0] == 0.0 and hist[-1] == 0.2 and len(hist) == 201
    assert np.allclose(np.diff(hist), 0.001)
    # every 0.1 % up to 2 %, every 1 % after: the strains of the paper's Table 2
    assert snaps[:21] == pytest.approx([k / 1000 for k in range(21)])
    assert snaps[21:] == pytest.approx([k / 100 for k in range(3, 21)])


def test_run_directory_follows_the_design(reference_run, tiny_config):
    run, res = reference_run
    # the parameters as they ran: "auto" written as the relaxation the engine used
    assert tiny_config.protocol.isotropic_relaxation == "auto"
    assert load_config(run / "config.toml") == replace_values(
        tiny_config, {"protocol": {"isotropic_relaxation": "fire"}})
    hist = pd.read_csv(run / "history.csv")
    # the design's columns first, in its order; the quantities the field reports beside
    # them (fabric, mobilised friction, ...) follow
    assert list(hist.columns)[:len(DESIGN_COLUMNS)] == DESIGN_COLUMNS
    assert list(hist.columns) == list(rundir.HISTORY_COLUMNS)
    assert hist["stage"].tolist() == ["isotropic"] + ["biaxial"] * 6
    # a row at the end of the isotropic stage, then every 0.1 % (first step past each)
    assert hist["axial_strain"].iloc[0] == 0.0
    assert np.all(hist["axial_strain"].iloc[1:].to_numpy() - np.arange(1, 7) / 1000 >= 0)
    assert np.all(hist["axial_strain"].iloc[1:].to_numpy() - np.arange(1, 7) / 1000 < 2e-5)
    iso = hist.iloc[0]
    assert iso["unbalanced_ratio"] < 1e-5
    assert iso["sigma1"] == pytest.approx(20e3, rel=5e-3)
    assert iso["sigma3"] == pytest.approx(20e3, rel=5e-3)
    assert iso["q"] == pytest.approx(iso["sigma1"] - iso["sigma3"])
    # in equilibrium the Love stress is the boundary stress
    assert iso["love_xx"] == pytest.approx(20e3, rel=1e-2)
    assert iso["love_yy"] == pytest.approx(20e3, rel=1e-2)
    assert np.all(hist["step"].diff().iloc[1:] > 0)
    assert np.allclose(hist["time"], hist["step"] * (hist["time"].iloc[-1] / hist["step"].iloc[-1]))
    snaps = sorted((run / "snapshots").glob("*.npz"))
    assert [p.name for p in snaps] == [f"{k:05d}.npz" for k in range(6)]
    index = pd.read_csv(run / "snapshots" / "index.csv")
    assert index["file"].tolist() == [p.name for p in snaps]
    assert index["axial_strain"].to_numpy() == pytest.approx(
        [0, 0.001, 0.002, 0.003, 0.004, 0.006], abs=2e-5)
    with np.load(snaps[3]) as z:
        n = z["position"].shape[0]
        assert z["position"].shape == (n, 2) and z["radius"].shape == (n,) and n == 40
        c = z["contacts"]
        assert c.ndim == 2 and c.shape[1] == 2 and c.dtype.kind == "i"
        assert np.all(c[:, 0] < c[:, 1]) and c.min() >= 0 and c.max() < n
        assert z["normal_force"].shape == z["shear_force"].shape == (c.shape[0],)
        assert np.all(z["normal_force"] > 0)
        assert np.all(np.abs(z["shear_force"]) <= 0.5 * z["normal_force"] * (1 + 1e-12))
        w = z["walls"]
        assert w.shape == (4,) and w[0] < w[1] and w[2] < w[3]
        for key in ("axial_strain", "volumetric_strain", "q"):
            assert z[key].shape == ()
        assert float(z["axial_strain"]) == pytest.approx(index["axial_strain"].iloc[3])
        # contacts are exactly the touching disk pairs
        d = np.linalg.norm(z["position"][c[:, 1]] - z["position"][c[:, 0]], axis=1)
        assert np.all(d < z["radius"][c[:, 0]] + z["radius"][c[:, 1]])
        assert c.shape[0] == hist["n_contacts"].iloc[3]


def test_snapshots_load_in_the_network_module(reference_run):
    network = pytest.importorskip("mesoloop.network")
    if not hasattr(network, "read_snapshot"):
        pytest.skip("mesoloop.network.read_snapshot is not there yet")
    run, _ = reference_run
    net = network.read_snapshot(run / "snapshots" / "00002.npz")
    hist = pd.read_csv(run / "history.csv")
    assert net.n_particles == 40
    assert net.coordination_number == pytest.approx(hist["coordination_number"].iloc[2])
    # the engine counts rattlers as the network module does
    assert len(net.rattlers) == hist["n_rattlers"].iloc[2]


def test_resume_repeats_the_uninterrupted_history(reference_run, tiny_config, tmp_path):
    ref, ref_res = reference_run
    run = tmp_path / "run"
    total = ref_res.steps
    # stop in the growth, in the isotropic stage and in the biaxial stage, then carry on
    stops = [1234, (20 * total) // 30, total - 500]
    res = run_biaxial(tiny_config, run, max_steps=stops[0])
    assert res.status == "max_steps" and res.steps == stops[0]
    for k in stops[1:]:
        res = run_biaxial(run_dir=run, resume=True, max_steps=k)
        assert res.status == "max_steps" and res.steps == k
    res = run_biaxial(run_dir=run, resume=True)
    assert res.status == "finished" and res.steps == total
    assert (run / "history.csv").read_bytes() == (ref / "history.csv").read_bytes()
    # the stages' steps are counted across the four sessions as in one
    import json

    from mesoloop import rundir

    meta = json.loads((run / rundir.SIMULATION_META).read_text())
    one = json.loads((ref / rundir.SIMULATION_META).read_text())
    assert meta["status"] == "finished" and meta["steps"] == one["steps"]
    steps = meta["steps"]
    assert steps["growth"] == tiny_config.protocol.growth_steps
    assert steps["growth"] + steps["isotropic"] + steps["biaxial"] == steps["total"] == total
    iso_row = pd.read_csv(ref / "history.csv").query("stage == 'isotropic'")["step"].iloc[-1]
    assert steps["growth"] + steps["isotropic"] == iso_row
    assert all(meta["wall_time_s"][k] >= 0 for k in rundir.DEM_PHASES)
    for a, b in zip(sorted((ref / "snapshots").glob("*.npz")),
                    sorted((run / "snapshots").glob("*.npz")), strict=True):
        with np.load(a) as za, np.load(b) as zb:
            assert za.files == zb.files
            for key in za.files:
                assert np.array_equal(za[key], zb[key]), key


def test_blow_up_stops_with_the_step_named_and_the_checkpoint_kept(tiny_config, tmp_path):
    run = tmp_path / "run"
    # the damped isotropic stage: FIRE would halve a step that is too long until it is not
    damped = replace_values(tiny_config, {"protocol": {"isotropic_relaxation": "damped"}})
    run_biaxial(damped, run, max_steps=3000)
    ckpt = run / "checkpoint" / "state.npz"
    with np.load(ckpt) as z:
        state = {k: z[k] for k in z.files}
    state["s_dt"] = state["s_dt"] * 8  # far past the stability limit
    with open(ckpt, "wb") as fh:
        np.savez(fh, **state)
    before = ckpt.read_bytes()
    with pytest.raises(BlowUpError, match=r"at step \d+.*last checkpoint \(step 3000\)") as info:
        run_biaxial(run_dir=run, resume=True)
    assert info.value.step > 3000
    assert ckpt.read_bytes() == before


def test_new_run_refuses_bad_input_before_writing(tiny_config, tmp_path, reference_run):
    # built without replace_values, so only run_biaxial's own validation stands in the way
    bad = dataclasses.replace(tiny_config, sample=dataclasses.replace(tiny_config.sample,
                                                                      n_particles=5))
    run = tmp_path / "never"
    with pytest.raises(InputError, match="at least 10"):
        run_biaxial(bad, run)
    assert not run.exists()
    with pytest.raises(InputError, match="already holds a run"):
        run_biaxial(tiny_config, reference_run[0])
    with pytest.raises(InputError, match="no checkpoint"):
        run_biaxial(run_dir=tmp_path, resume=True)
    # a checkpoint that is not one of ours
    other = tmp_path / "other"
    run_biaxial(tiny_config, other, max_steps=10)
    with open(other / "checkpoint" / "state.npz", "wb") as fh:
        np.savez(fh, a_position=np.zeros((3, 2)))
    with pytest.raises(InputError, match="another version"):
        run_biaxial(run_dir=other, resume=True)
    (other / "checkpoint" / "state.npz").write_bytes(b"not a zip")
    with pytest.raises(InputError, match="cannot read the checkpoint"):
        run_biaxial(run_dir=other, resume=True)


def test_cli_simulate_and_export(tiny_config, tmp_path, reference_run):
    cfg = tmp_path / "tiny.toml"
    save_config(tiny_config, cfg)
    run = tmp_path / "cli_run"
    runner = CliRunner()
    out = runner.invoke(main, ["simulate", "--config", str(cfg), "--no-progress", "-o", str(run)])
    assert out.exit_code == 0, out.output
    assert "finished" in out.output
    assert (run / "history.csv").read_bytes() == (reference_run[0] / "history.csv").read_bytes()
    out = runner.invoke(main, ["simulate", "--preset", "demo", "--particles", "5", "-o",
                               str(tmp_path / "x")])
    assert out.exit_code == 2 and "at least 10" in out.output
    out = runner.invoke(main, ["simulate", "--max-axial-strain", "1.0", "-o", str(tmp_path / "x")])
    assert out.exit_code == 2 and "max_axial_strain" in out.output
    snap = run / "snapshots" / "00002.npz"
    out = runner.invoke(main, ["export", str(snap), "-o", str(tmp_path / "s.dump")])
    assert out.exit_code == 0, out.output
    lines = (tmp_path / "s.dump").read_text().splitlines()
    assert lines[0] == "ITEM: TIMESTEP" and lines[3] == "40"
    assert lines[8].split()[2:] == ["id", "type", "x", "y", "z", "radius", "vx", "vy", "fx", "fy"]
    with np.load(snap) as z:
        atoms = np.array([line.split() for line in lines[9:]], float)
        assert np.array_equal(atoms[:, 2:4], z["position"])
        assert np.array_equal(atoms[:, 5], z["radius"])
        assert float(lines[5].split()[0]) == z["walls"][0]
        m = z["contacts"].shape[0]
    path = export_snapshot(snap, tmp_path / "s.vtk")
    text = path.read_text()
    assert "POINTS 40 double" in text and f"LINES {m} {3 * m}" in text
    out = runner.invoke(main, ["export", str(snap), "-o", str(tmp_path / "s.xyz")])
    assert out.exit_code == 2 and "suffix" in out.output


def test_sigint_leaves_a_checkpoint_that_resumes_exactly(tmp_path):
    # a sample large enough for its isotropic stage to last a few seconds
    config = replace_values(preset("demo"), {"sample": {"n_particles": 300},
                                             "protocol": {"max_axial_strain": 0.002}})
    reference = tmp_path / "reference"
    run_biaxial(config, reference)
    cfg = tmp_path / "small.toml"
    save_config(config, cfg)
    run = tmp_path / "run"
    cmd = [sys.executable, "-m", "mesoloop", "simulate", "--config", str(cfg), "--no-progress",
           "-o", str(run)]
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            env={**os.environ, "PYTHONUNBUFFERED": "1"})
    # interrupt once the run is stepping (its first checkpoint exists)
    deadline = time.monotonic() + 120
    while not (run / "checkpoint" / "state.npz").exists() and time.monotonic() < deadline:
        time.sleep(0.02)
    time.sleep(0.2)
    proc.send_signal(signal.SIGINT)
    stdout, stderr = proc.communicate(timeout=120)
    assert proc.returncode == 130, stderr
    assert "interrupted" in stdout and "--resume" in stdout
    with np.load(run / "checkpoint" / "state.npz") as z:
        assert int(z["s_step_count"]) > 0
    out = CliRunner().invoke(main, ["simulate", "--resume", str(run), "--no-progress"])
    assert out.exit_code == 0, out.output
    assert (run / "history.csv").read_bytes() == (reference / "history.csv").read_bytes()


def test_isotropic_progress_bar_follows_the_equilibrium_criterion(tiny_config):
    # the bar of the isotropic stage measures decades of the unbalanced ratio towards
    # protocol.equilibrium_ratio (1e-5), never moving back; then the biaxial bar takes over
    from types import SimpleNamespace

    from mesoloop.dem.biaxial import _Progress

    system = SimpleNamespace(walls=np.array([0.0, 1.0, 0.0, 2.0]), wall_force=np.ones(4),
                             thickness=1.0, step_count=0)
    driver = SimpleNamespace(system=system, stage=0, config=tiny_config,
                             strains=lambda: (0.002, 0.0))
    bar = _Progress(driver, True)
    seen = []
    for ratio in (1e-1, 1e-2, 3e-2, 1e-3, 1e-4, 1e-5):
        bar.ratio = ratio
        system.step_count += 100
        bar.update()
        seen.append(bar.bar.n)
    assert seen == pytest.approx([0, 25, 25, 50, 75, 100])
    assert bar.bar.desc == "isotropic"
    driver.stage = 1
    bar.update()
    assert bar.bar.desc == "biaxial" and bar.bar.n == pytest.approx(0.2)
    bar.close()


def test_start_from_a_packing(reference_run, tiny_config, tmp_path):
    # the packing at the end of the reference run's isotropic stage, loaded into a new run
    ref, _ = reference_run
    snap = ref / "snapshots" / "00000.npz"
    run = tmp_path / "from"
    other = replace_values(tiny_config, {"sample": {"n_particles": 999}})
    res = run_biaxial(other, run, start_from=snap)
    assert res.status == "finished"
    # the packing's disks replace the sample's; the file says where it came from
    assert load_config(run / "config.toml").sample.n_particles == 40
    assert str(snap.resolve()) in (run / "config.toml").read_text()
    hist = pd.read_csv(run / "history.csv")
    ref_hist = pd.read_csv(ref / "history.csv")
    # already in equilibrium: the isotropic stage only confirms it, within a few checks
    assert hist["step"].iloc[0] <= 20 * tiny_config.protocol.check_interval
    assert hist["sigma3"].iloc[0] == pytest.approx(20e3, rel=5e-3)
    assert hist["stage"].tolist() == ref_hist["stage"].tolist()
    with np.load(snap) as z, np.load(run / "snapshots" / "00000.npz") as y:
        assert np.array_equal(z["radius"], y["radius"])
        assert np.allclose(z["position"], y["position"], atol=1e-3 * z["radius"].min())
    # the biaxial stage from the same packing follows the reference closely
    assert hist["q"].iloc[1:].to_numpy() == pytest.approx(ref_hist["q"].iloc[1:].to_numpy(),
                                                          rel=0.3, abs=2e3)
    bad = tmp_path / "bad.npz"
    np.savez(bad, position=np.zeros((3, 2)), radius=np.ones(3), contacts=np.zeros((0, 2), int))
    with pytest.raises(InputError, match="has no walls"):
        run_biaxial(tiny_config, tmp_path / "never", start_from=bad)
    assert not (tmp_path / "never").exists()


def test_run_engine_named_else_the_checkpoints_else_builtin(tmp_path):
    from mesoloop.dem.biaxial import run_engine

    run = tmp_path / "run"
    assert run_engine(None, run, resume=True) == "builtin"  # no checkpoint: the resume says so
    (run / rundir.CHECKPOINT_DIR).mkdir(parents=True)
    (run / rundir.CHECKPOINT).write_bytes(b"not a zip")
    assert run_engine(None, run, resume=True) == "builtin"
    np.savez(run / rundir.CHECKPOINT, d_engine=np.array("lammps"))
    assert run_engine(None, run, resume=True) == "lammps"
    assert run_engine(None, run, resume=False) == "builtin"
    assert run_engine("builtin", run, resume=True) == "builtin"

"""``mesoloop ensemble``: members, failures, resumption, parallelism and the aggregation.

The members are tiny studies (60 disks to 1.2 % axial strain, no images, no report page of
their own) so that a member takes seconds; one ensemble (two seeds and a sweep with an
impossible value) is shared.
"""

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from click.testing import CliRunner
from scipy import stats

from mesoloop import rundir
from mesoloop.cli import main
from mesoloop.ensemble import (BOOTSTRAP_SEED, EXIT_SOME_FAILED, N_RESAMPLES, parse_seeds,
                               parse_sweep, tucker_congruence)

SRC = Path(__file__).resolve().parents[1] / "src"
TINY = ["--preset", "demo", "--set", "sample.n_particles=60", "--set",
        "protocol.growth_steps=2000", "--set", "protocol.max_axial_strain=0.012",
        "--no-images", "--no-member-reports", "--no-progress"]
#: Two seeds of friction 0.5; friction -1 is refused by the configuration.
ARGS = [*TINY, "--seeds", "2", "--sweep", "contact.friction=0.5,-1"]
GOOD = ["contact.friction=0.5,seed=0", "contact.friction=0.5,seed=1"]
BAD = ["contact.friction=-1,seed=0", "contact.friction=-1,seed=1"]
#: Ensemble files that record wall times or the parallelism; every other file is compared.
TIMED = {"ensemble.json", "report.html", ".mesoloop.lock", ".mesoloop.owner"}
MEMBER_TIMED = {"report.html", ".mesoloop.lock", ".mesoloop.owner", "state.npz"}


@pytest.fixture(scope="module")
def ens(tmp_path_factory):
    out = tmp_path_factory.mktemp("ens") / "E"
    res = CliRunner().invoke(main, ["ensemble", *ARGS, "--jobs", "1", "-o", str(out)])
    assert res.exit_code == EXIT_SOME_FAILED, res.output
    assert ("member contact.friction=-1,seed=0 failed: contact.friction must not be below 0, "
            "got -1.0") in res.output
    return out


def _outputs(ens):
    """Every result file of an ensemble and of its members (bytes), timed files left out."""
    out = {}
    for p in sorted(ens.rglob("*")):
        if not p.is_file() or p.name in (TIMED if p.parent == ens else MEMBER_TIMED):
            continue
        rel = p.relative_to(ens)
        if rel.parts[0] == "members" and p.suffix == ".json":
            continue  # a member's JSON files name its folder, its times or its files' mtimes
        out[str(rel)] = p.read_bytes()
    return out


def _same(a, b):
    oa, ob = _outputs(a), _outputs(b)
    assert sorted(oa) == sorted(ob)
    different = [k for k in oa if oa[k] != ob[k]]
    assert different == []


def test_parse_seeds_and_sweeps():
    assert parse_seeds("3") == (0, 1, 2) and parse_seeds("2-4") == (2, 3, 4)
    assert parse_sweep("contact.friction=0.1,0.3") == ("contact.friction", (0.1, 0.3))
    assert parse_sweep("protocol.isotropic_relaxation=damped,fire")[1] == ("damped", "fire")
    for bad in ("0", "4-2", "x"):
        with pytest.raises(Exception, match="expected N"):
            parse_seeds(bad)
    with pytest.raises(Exception, match="unknown"):
        parse_sweep("contact.frictoin=0.1")


def test_tucker_congruence_against_a_hand_computation():
    rng = np.random.default_rng(0)
    a, b = rng.normal(size=(8, 3)), rng.normal(size=(8, 2))
    phi = tucker_congruence(a, b)
    i, j = 2, 1
    ref = sum(a[k, i] * b[k, j] for k in range(8)) / np.sqrt(
        sum(a[k, i] ** 2 for k in range(8)) * sum(b[k, j] ** 2 for k in range(8)))
    assert phi.shape == (3, 2) and phi[i, j] == pytest.approx(ref, rel=1e-12)
    assert tucker_congruence(a, -2 * a)[1, 1] == pytest.approx(-1.0)


def test_members_failures_and_tables(ens):
    spec = (ens / "ensemble.toml").read_text()
    assert "seeds = [0, 1]" in spec and '"contact.friction" = [0.5, -1]' in spec
    status = {m["name"]: m for m in json.loads((ens / "ensemble.json").read_text())["members"]}
    assert [n for n in status if status[n]["status"] == "finished"] == GOOD
    for name in BAD:
        assert status[name]["status"] == "failed"
        assert status[name]["reason"] == "contact.friction must not be below 0, got -1.0"
        assert not (ens / "members" / name).exists()
    for name in GOOD:
        run = ens / "members" / name
        for f in ("config.toml", "history.csv", "indexes.csv", "stats/pca.json",
                  "stats/regression.json", "checkpoint/state.npz"):
            assert (run / f).is_file(), (name, f)
    long = pd.read_csv(ens / "indexes.csv", dtype={"snapshot": str})
    assert list(long.columns[:3]) == ["member", "contact.friction", "seed"]
    for k, name in enumerate(GOOD):
        own = pd.read_csv(ens / "members" / name / "indexes.csv", dtype={"snapshot": str})
        part = long[long["member"] == name].drop(columns=["member", "contact.friction",
                                                          "seed"]).reset_index(drop=True)
        pd.testing.assert_frame_equal(part, own)
        assert (long.loc[long["member"] == name, "seed"] == k).all()
    page = (ens / "report.html").read_text()
    for name in BAD:
        assert name in page
    assert "Tucker" in page and "cluster-robust" in page and "omega_3 at the peak" in page
    claims = pd.read_csv(ens / "claims.csv")
    assert len(claims) == 9 and claims["n"].eq(2).all()
    assert claims["fraction_holds"].between(0, 1).all()
    cong = pd.read_csv(ens / "stats" / "congruence.csv")
    assert list(cong["component"]) == ["F1", "F2", "F3"] and (cong["min"] <= cong["mean"]).all()
    coef = pd.read_csv(ens / "stats" / "coefficients.csv")
    assert set(coef["response"]) == {"axial_strain", "volumetric_strain", "q"}


def _loading(history):
    """The loading rows, written out again here: the last isotropic row and the biaxial."""
    iso = np.flatnonzero(history["stage"].to_numpy() == "isotropic")
    rest = history.iloc[iso[-1]:]
    return rest[(rest["stage"] == "biaxial").to_numpy() | (np.arange(len(rest)) == 0)]


def test_bands_recomputed_from_the_members_files(ens):
    bands = pd.read_csv(ens / "bands.csv")
    bands["method"] = bands["method"].fillna("")  # the history's rows have no method
    series = {}
    for name in GOOD:
        run = ens / "members" / name
        idx = pd.read_csv(run / "indexes.csv")
        for method, sub in idx.groupby("method"):
            for col in ("omega_3", "omega_6+", "A_6+", "n_loops"):
                series.setdefault(("indexes", method, col), []).append(
                    dict(zip(np.round(sub["axial_strain"] / 1e-4) * 1e-4, sub[col])))
        h = _loading(pd.read_csv(run / "history.csv"))
        for col, values in (("q_over_sigma3", h["q"] / h["sigma3"]),
                            ("volumetric_strain", h["volumetric_strain"])):
            series.setdefault(("history", "", col), []).append(
                dict(zip(np.round(h["axial_strain"] / 1e-4) * 1e-4, values)))
    checked = 0
    for (source, method, col), members in series.items():
        common = sorted(set(members[0]) & set(members[1]))
        assert len(common) >= 10
        for e in common:
            x = np.array([m[e] for m in members])
            row = bands[(bands["source"] == source) & (bands["method"] == method)
                        & (bands["quantity"] == col)
                        & np.isclose(bands["axial_strain"], e, atol=1e-9, rtol=0)]
            assert len(row) == 1 and row["n"].iloc[0] == 2, (source, method, col, e)
            row = row.iloc[0]
            assert row["mean"] == pytest.approx(x.mean(), rel=1e-12, abs=1e-15)
            assert row["sd"] == pytest.approx(x.std(ddof=1), rel=1e-9, abs=1e-15)
            lo, hi = stats.t.interval(0.95, 1, loc=x.mean(), scale=stats.sem(x)) \
                if x.std() > 0 else (x.mean(), x.mean())
            assert row["ci_t_low"] == pytest.approx(lo, rel=1e-9, abs=1e-12)
            assert row["ci_t_high"] == pytest.approx(hi, rel=1e-9, abs=1e-12)
            b = stats.bootstrap((x,), np.mean, n_resamples=N_RESAMPLES, method="percentile",
                                random_state=np.random.default_rng(BOOTSTRAP_SEED))
            assert row["ci_boot_low"] == pytest.approx(b.confidence_interval.low, rel=1e-12)
            assert row["ci_boot_high"] == pytest.approx(b.confidence_interval.high, rel=1e-12)
            checked += 1
    assert checked > 100


def test_another_member_set_is_refused(ens):
    before = (ens / "ensemble.toml").read_bytes()
    res = CliRunner().invoke(main, ["ensemble", *TINY, "--seeds", "3", "--sweep",
                                    "contact.friction=0.5,-1", "-o", str(ens)])
    assert res.exit_code == 2
    assert res.output.strip().splitlines()[-1].endswith(
        "another member set (seeds 0-2 here, 0-1 in it); choose another folder to run "
        "this one")
    assert (ens / "ensemble.toml").read_bytes() == before


def test_two_processes_give_the_same_bytes(ens, tmp_path):
    out = tmp_path / "E"
    res = CliRunner().invoke(main, ["ensemble", *ARGS, "--jobs", "2", "-o", str(out)])
    assert res.exit_code == EXIT_SOME_FAILED, res.output
    assert json.loads((out / "ensemble.json").read_text())["threads_per_member"] >= 1
    _same(ens, out)


def test_dask_local_cluster_gives_the_same_bytes(ens, tmp_path):
    distributed = pytest.importorskip("distributed", reason="the extra mesoloop[dask]")
    out = tmp_path / "E"
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                  dashboard_address=None) as cluster:
        res = CliRunner().invoke(main, ["ensemble", *ARGS, "--dask",
                                        cluster.scheduler_address, "-o", str(out)])
    assert res.exit_code == EXIT_SOME_FAILED, res.output
    _same(ens, out)


def _stamps(folder):
    return {str(p.relative_to(folder)): (p.read_bytes(), p.stat().st_mtime_ns)
            for p in sorted(folder.rglob("*")) if p.is_file()}


def test_sigkill_in_the_second_member_then_carry_on(ens, tmp_path):
    out = tmp_path / "E"
    cmd = [sys.executable, "-m", "mesoloop", "ensemble", *ARGS, "--jobs", "1", "-o",
           str(out)]
    env = {**os.environ, "PYTHONPATH": str(SRC)}
    proc = subprocess.Popen(cmd, env=env, start_new_session=True, stdout=subprocess.DEVNULL,
                            stderr=subprocess.DEVNULL)
    second = out / "members" / GOOD[1]
    deadline = time.monotonic() + 300
    try:
        while time.monotonic() < deadline and proc.poll() is None:
            if (second / rundir.CONFIG).is_file():  # its simulation has started
                break
            time.sleep(0.02)
        assert proc.poll() is None, "the ensemble ended before its second member ran"
        os.killpg(proc.pid, signal.SIGKILL)
        proc.wait()
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
    assert not (second / rundir.PCA).exists()
    first = _stamps(out / "members" / GOOD[0])
    assert "stats/pca.json" in first
    res = CliRunner().invoke(main, ["ensemble", *ARGS, "--jobs", "1", "-o", str(out)])
    assert res.exit_code == EXIT_SOME_FAILED, res.output
    assert _stamps(out / "members" / GOOD[0]) == first
    _same(ens, out)


def test_report_in_chromium(ens, tmp_path):
    from .report.browser import (Browser, assert_whole_page, downloads, embedded_images,
                                 find_chromium)

    if find_chromium() is None:
        pytest.skip("no Chromium on this machine (.ci/run installs Debian's chromium)")
    with Browser(width=1280, height=1000) as browser:
        browser.open((ens / "report.html").resolve().as_uri())
        assert {"ens_macro", "ens_omega", "ens_area"} <= set(embedded_images(browser))
        names = [c[0] for c in downloads(browser)]
        for name in ("members.csv", "claims.csv", "congruence.csv", "coefficients.csv"):
            assert name in names, names
        members = browser.evaluate("document.querySelector('table').innerText")
        for name in (*GOOD, *BAD):
            assert name in members
        assert_whole_page(browser)
        shot = browser.screenshot(tmp_path / "ensemble.png")
        assert shot.stat().st_size > 50_000


def _lammps_available():
    try:
        import lammps  # noqa: F401
        from mesoloop.dem import _mpi
    except ImportError:
        return False
    return _mpi.mpich_file("bin", "mpiexec") is not None


@pytest.mark.skipif(not _lammps_available(),
                    reason='LAMMPS or the mpich wheel is not installed (pip install '
                           '"mesoloop[lammps]")')
def test_members_on_lammps_under_mpi_ranks(tmp_path):
    out = tmp_path / "E"
    small = TINY
    res = subprocess.run([sys.executable, "-m", "mesoloop", "ensemble", *small, "--seeds", "1",
                          "--engine", "lammps", "--ranks", "2", "-o", str(out)],
                         capture_output=True, text=True, timeout=600)
    assert res.returncode == 0, res.stderr
    assert 'engine = "lammps"' in (out / "ensemble.toml").read_text()
    member = out / "members" / "seed=0"
    sim = json.loads((member / rundir.SIMULATION_META).read_text())
    assert sim["status"] == "finished" and sim["engine"] == "lammps" and sim["ranks"] == [2]
    assert (member / rundir.INDEXES).is_file() and (out / "report.html").is_file()
    status = json.loads((out / "ensemble.json").read_text())["members"]
    assert [m["status"] for m in status] == ["finished"]
    # the engine is part of the member set; the ranks are how it runs
    again = CliRunner().invoke(main, ["ensemble", *small, "--seeds", "1", "-o", str(out)])
    assert again.exit_code == 2 and "engine builtin here, lammps in it" in again.output


def test_ranks_need_the_lammps_engine(tmp_path):
    res = CliRunner().invoke(main, ["ensemble", *TINY, "--ranks", "2", "-o",
                                    str(tmp_path / "E")])
    assert res.exit_code == 2
    assert "--ranks: MPI ranks are for the LAMMPS engine; add --engine lammps" in res.output
    assert not (tmp_path / "E" / "members").exists()

"""The measures beside the loops in a real (small) run: indexes.csv, transitions.csv, the
report's section, and a run analysed for its loops alone keeping its loop columns."""

import shutil

import numpy as np
import pandas as pd
import pytest

from mesoloop import rundir
from mesoloop.chains import force_chains
from mesoloop.network import find_loops, read_snapshot
from mesoloop.pipeline import analyse_run
from mesoloop.rigidity import rigid_clusters
from mesoloop.transitions import track_loops

from .test_report_run import _page, _rows, _section


@pytest.fixture(scope="module")
def measured(small_run, tmp_path_factory):
    """The small run's snapshots analysed with every measure (no images: quick), and its
    report."""
    from mesoloop.report import write_report

    run = tmp_path_factory.mktemp("beside") / "run"
    shutil.copytree(small_run / rundir.SNAPSHOTS_DIR, run / rundir.SNAPSHOTS_DIR)
    for name in (rundir.CONFIG, rundir.HISTORY):
        shutil.copy(small_run / name, run / name)
    analyse_run(run, measures="all", jobs=1, images=False)
    write_report(run)
    return run


def test_default_measures_of_a_run(small_run):
    # mesoloop run's default: the chains and the transitions, not the rigidity (its cost)
    t = pd.read_csv(small_run / rundir.INDEXES)
    assert all(c in t for c in rundir.CHAIN_COLUMNS + rundir.TRANSITION_COLUMNS)
    assert not any(c in t for c in rundir.RIGIDITY_COLUMNS)
    assert (small_run / rundir.TRANSITIONS_FILE).is_file()
    assert "<h2 id='beside'>" in _page(small_run)


def test_every_measure_column_is_in_indexes(measured):
    t = pd.read_csv(measured / rundir.INDEXES, dtype={"snapshot": str})
    for m in (rundir.RIGIDITY, rundir.CHAINS, rundir.TRANSITIONS):
        missing = [c for c in rundir.MEASURE_COLUMNS[m] if c not in t]
        assert not missing, (m, missing)
    # per snapshot, the same on every method's row; the transitions on all but the first
    g = t[t["method"] == rundir.GRAPH].reset_index(drop=True)
    for col in rundir.CHAIN_COLUMNS + rundir.RIGIDITY_COLUMNS:
        per = t.groupby("snapshot")[col].nunique(dropna=False)
        assert (per == 1).all(), col
    assert g.loc[0, list(rundir.TRANSITION_COLUMNS)].isna().all()
    assert g.loc[1:, "tr_balance_holds"].astype(bool).all()
    assert (g["n_chains"] > 0).all()
    assert (g["rigid_particle_fraction"].between(0, 1)).all()


def test_columns_are_those_of_the_modules(measured):
    # one snapshot recomputed by the public API, against its row
    small_run = measured
    t = pd.read_csv(small_run / rundir.INDEXES, dtype={"snapshot": str})
    g = t[t["method"] == rundir.GRAPH].reset_index(drop=True)
    stems = g["snapshot"].tolist()
    k = len(stems) // 2
    net = read_snapshot(small_run / rundir.SNAPSHOTS_DIR / f"{stems[k]}.npz")
    ch = force_chains(net).summary()
    for col, value in ch.items():
        assert g.loc[k, col] == pytest.approx(value, rel=1e-9, nan_ok=True), col
    rc = rigid_clusters(net, friction=0.5)  # the demo preset's friction
    assert g.loc[k, "rigid_particle_fraction"] == pytest.approx(rc.fraction_particles)
    assert g.loc[k, "floppy_modes_per_particle"] == pytest.approx(rc.floppy_modes_per_particle)
    before = read_snapshot(small_run / rundir.SNAPSHOTS_DIR / f"{stems[k - 1]}.npz")
    tr = track_loops(find_loops(before), find_loops(net), before.contacts, net.contacts)
    assert g.loc[k, "tr_kept"] == tr.counts["kept"]
    assert g.loc[k, "tr_merged"] == tr.counts["merged"]
    step = g.loc[k, "axial_strain"] - g.loc[k - 1, "axial_strain"]
    assert g.loc[k, "tr_split_rate"] == pytest.approx(tr.counts["split"] / step)
    pairs = pd.read_csv(small_run / rundir.TRANSITIONS_FILE, dtype={"snapshot": str})
    row = pairs[pairs["snapshot"] == stems[k]].iloc[0]
    assert [row[c] for c in rundir.TRANSITION_MATRIX_COLUMNS] == tr.matrix.ravel().tolist()


def test_report_section_beside_the_loops(measured):
    s = _section(_page(measured), "beside")
    assert "Beside the loops" in s
    assert "beside_curves" in s and "force chains" in s
    rows = _rows(s)
    measures = [r[0] for r in rows]
    assert "chain_particle_fraction" in measures and "rigid_particle_fraction" in measures
    assert any(r and r[0] == "L3" for r in rows)  # a transition matrix
    assert "held on" in s


def test_loops_alone_keep_the_loop_columns(measured, tmp_path):
    run = tmp_path / "run"
    shutil.copytree(measured / rundir.SNAPSHOTS_DIR, run / rundir.SNAPSHOTS_DIR)
    shutil.copy(measured / rundir.CONFIG, run / rundir.CONFIG)
    only = analyse_run(run, measures="loops", jobs=1, images=False)
    full = pd.read_csv(measured / rundir.INDEXES, dtype={"snapshot": str})
    extra = [c for cols in rundir.MEASURE_COLUMNS.values() for c in cols]
    assert not [c for c in only.columns if c in extra]
    assert not (run / rundir.TRANSITIONS_FILE).exists()
    full = full[full["method"].isin(only["method"].unique())].reset_index(drop=True)
    assert list(only.columns) == [c for c in full.columns if c not in extra]
    for col in only.columns:
        a, b = only[col].to_numpy(), full[col].to_numpy()
        if a.dtype.kind == "f":
            assert np.array_equal(a, b, equal_nan=True), col
        else:
            assert [str(x) for x in a] == [str(x) for x in b], col


def test_chains_of_dem_snapshots_match_the_plain_reference(small_run):
    # the plain-Python reference of tests/test_chains.py on the run's own snapshots (its
    # stresses from the disk contacts alone, so the chains here too)
    from tests.test_chains import _reference_chains

    paths = sorted((small_run / rundir.SNAPSHOTS_DIR).glob("*.npz"))
    for path in paths[::max(1, len(paths) // 3)]:
        net = read_snapshot(path)
        ch = force_chains(net, walls=False)
        want, major = _reference_chains(net)
        assert np.allclose(ch.major_stress, major, rtol=1e-9, atol=1e-9 * max(major))
        assert {frozenset(p.tolist()) for p in ch.particles} == want
        assert len(want) > 3

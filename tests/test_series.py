"""A time series of the user's own frames -> indexes.csv -> statistics -> report."""

import json
import shutil

import numpy as np
import pandas as pd
import pytest

from mesoloop import rundir
from mesoloop.errors import InputError
from mesoloop.network import read_snapshot
from mesoloop.pipeline import analyse_run, run_statistics
from mesoloop.report import write_report
from mesoloop.series import analyse_series
from tests.network.test_formats import liggghts_frames, make_network, write_csv


def write_liggghts_series(folder, n_frames=20):
    """A periodic packing compressed over ``n_frames`` LIGGGHTS frames (one atoms and one
    pair/gran/local file per frame, the real data's layout), losing and gaining contacts
    from frame to frame; steps 0, 1000, ..."""
    folder.mkdir()
    steps = []
    for k in range(n_frames):
        pos, rad, con, fn, fs, cell = make_network(seed=100 + k, periodic=True,
                                                   drop=0.05 + 0.015 * k)
        s = 1.0 - 0.001 * k
        net = (pos * s, rad * s, con, fn, fs, cell * s)
        atoms, pairs = liggghts_frames(net, 1000 * k, cell * s)
        (folder / f"compress{1000 * k}.liggghts").write_text("\n".join(atoms) + "\n")
        (folder / f"pair{1000 * k}.txt").write_text("\n".join(pairs) + "\n")
        steps.append(1000 * k)
    return [str(folder / "compress*.liggghts"), str(folder / "pair*.txt")], steps


def write_macro(path, steps, skip=()):
    rng = np.random.default_rng(7)
    rows = [(s, 0.001 * k, -0.0004 * k + 0.0001 * k * k / 20, 1e3 * (1 + k) + 30 *
             rng.standard_normal()) for k, s in enumerate(steps) if s not in skip]
    pd.DataFrame(rows, columns=["step", "axial_strain", "volumetric_strain", "q"]).to_csv(
        path, index=False)
    return path


def test_twenty_liggghts_frames_to_a_report(tmp_path):
    inputs, steps = write_liggghts_series(tmp_path / "post")
    macro = write_macro(tmp_path / "macro.csv", steps)
    out = tmp_path / "study"
    table = analyse_series("liggghts", inputs, out, macro=macro, jobs=1, images=False)
    assert len(table) == 40
    assert list(table.columns[:7]) == ["snapshot", "method", "axial_strain",
                                       "volumetric_strain", "q", "step", "time"]
    for col in rundir.INDEX_COLUMNS:
        assert col in table.columns
    graph = table[table["method"] == rundir.GRAPH]
    assert graph["step"].tolist() == steps
    m = pd.read_csv(macro)
    np.testing.assert_allclose(graph["q"].to_numpy(), m["q"].to_numpy())
    np.testing.assert_allclose(graph["axial_strain"].to_numpy(), m["axial_strain"])
    assert graph["euler_holds"].all()
    assert (graph["n_particles"] == 64).all()
    # the written table is the returned one; the snapshots carry step and macro values
    on_disk = pd.read_csv(out / rundir.INDEXES)
    assert on_disk.shape == table.shape
    snap = np.load(rundir.snapshot_path(out, 19))
    assert int(snap["step"]) == 19000 and float(snap["q"]) == pytest.approx(m["q"].iloc[19])
    # the periodic cell travels with each snapshot (the snapshot schema carries it)
    assert snap["cell"].shape == (2,) and "shear_shift" in snap.files
    assert read_snapshot(rundir.snapshot_path(out, 19)).cell is not None
    meta = json.loads((out / rundir.INDEXES_META).read_text())
    assert meta["n_snapshots"] == 20

    res = run_statistics(out)
    assert res.table.n_rows == 20
    report = write_report(out)
    html = report.read_text()
    assert report.name == rundir.REPORT and "<figure>" in html
    assert (out / rundir.PCA).is_file() and (out / rundir.REGRESSION).is_file()
    assert any((out / rundir.FIGURES_DIR).glob("*.png"))


def test_series_rows_are_those_of_a_run(tmp_path):
    """Open (non-periodic) frames: the same rows as mesoloop's own analyse_run on the
    snapshots the series wrote."""
    for k in range(3):
        write_csv(tmp_path, make_network(seed=20 + k), name=f"f{k}")
    out = tmp_path / "series"
    table = analyse_series("csv", [str(tmp_path / "f*_particles.csv"),
                                   str(tmp_path / "f*_contacts.csv")], out, jobs=1,
                           images=True)
    assert sorted(set(table["method"])) == sorted(rundir.METHODS)
    run = tmp_path / "run"
    (run / rundir.SNAPSHOTS_DIR).mkdir(parents=True)
    for p in sorted((out / rundir.SNAPSHOTS_DIR).glob("*.npz")):
        shutil.copy(p, run / rundir.SNAPSHOTS_DIR / p.name)
    ref = analyse_run(run, jobs=1, images=True)
    got = table.drop(columns=["step", "time"])
    assert list(got.columns) == list(ref.columns)
    pd.testing.assert_frame_equal(got.reset_index(drop=True), ref.reset_index(drop=True),
                                  check_dtype=False)


def test_bad_input_writes_nothing(tmp_path):
    inputs, steps = write_liggghts_series(tmp_path / "post", n_frames=3)
    out = tmp_path / "study"
    macro = write_macro(tmp_path / "macro.csv", steps, skip=(1000,))
    with pytest.raises(InputError, match="no row for step 1000") as exc:
        analyse_series("liggghts", inputs, out, macro=macro, jobs=1, images=False)
    assert str(macro) in str(exc.value)
    assert not out.exists()
    dup = tmp_path / "dup.csv"
    dup.write_text("step,q\n0,1\n0,2\n")
    with pytest.raises(InputError, match="step 0 is given more than once"):
        analyse_series("liggghts", inputs, out, macro=dup, jobs=1, images=False)
    none = tmp_path / "none.csv"
    none.write_text("step,stress\n0,1\n")
    with pytest.raises(InputError, match="none of the macro columns"):
        analyse_series("liggghts", inputs, out, macro=none, jobs=1, images=False)
    pair = tmp_path / "post" / "pair2000.txt"
    lines = pair.read_text().split("\n")
    fields = lines[9].split(" ")
    fields[6] = "7.5"  # an id that is not an integer
    lines[9] = " ".join(fields)
    pair.write_text("\n".join(lines))
    with pytest.raises(InputError) as exc:
        analyse_series("liggghts", inputs, out, jobs=1, images=False)
    assert str(pair) in str(exc.value)
    assert not out.exists()

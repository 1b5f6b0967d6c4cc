"""The report of a real (small) run: its summary, Table 2, the regression as SPSS prints
it, the embedded figures, and the history's new columns against references computed here."""

import base64
import html
import json
import math
import re
import shutil
import tomllib

import numpy as np
import pandas as pd
import pytest

from mesoloop import rundir
from mesoloop.errors import InputError
from mesoloop.config import preset, to_dict
from mesoloop.report import write_report
from mesoloop.report.summary import quasi_static_verdict


def _page(run):
    return (run / rundir.REPORT).read_text()


def _section(page, key):
    """The HTML of one section: from its heading to the next one."""
    start = page.index(f"<h2 id='{key}'>")
    end = page.find("<h2 id=", start + 1)
    return page[start:end if end > 0 else len(page)]


def _rows(table_html):
    return [[html.unescape(re.sub("<[^>]+>", "", c)) for c in re.findall(
        r"<t[dh]>(.*?)</t[dh]>", row)] for row in re.findall(r"<tr>(.*?)</tr>", table_html)]


def test_summary_says_what_ran(small_run):
    s = _section(_page(small_run), "summary")
    assert "engine</td><td>builtin" in s
    assert "seed</td><td>0" in s
    # the run is the demo preset with two parameters changed; the reference: every
    # parameter of its config.toml against the paper preset's
    conf = tomllib.loads((small_run / rundir.CONFIG).read_text())
    paper = to_dict(preset("paper"))
    want = {f"{sec}.{k}": [str(conf[sec][k]), str(v)] for sec, table in paper.items()
            for k, v in table.items() if conf[sec][k] != v}
    assert "sample.n_particles" in want and "protocol.max_axial_strain" in want
    demo = to_dict(preset("demo"))
    n_demo = sum(conf[sec][k] != v for sec, table in demo.items() for k, v in table.items())
    assert "none exactly; closest: " in s and "demo" in s.split("closest: ")[1][:40]
    assert f"({min(n_demo, len(want))} parameters differ" in s
    table = s.split("differ from the paper preset")[1].split("</table>")[0]
    assert {r[0]: r[1:] for r in _rows(table)[1:]} == want
    assert "20 kPa" in s
    assert "mesoloop" in s and "numpy" in s
    assert "time: DEM simulation" in s
    # the isotropic stage ran FIRE (the default): named, and its steps not counted as time
    h = pd.read_csv(small_run / rundir.HISTORY)
    assert "isotropic (FIRE)" in s
    loading = h["time"].iloc[-1] - h["time"].iloc[0]
    assert f"{loading:.4g} s simulated in the loading" in s


def test_states_are_the_history_rows(small_run):
    h = pd.read_csv(small_run / rundir.HISTORY)
    s = _section(_page(small_run), "summary")
    load = h.iloc[int(np.flatnonzero(h["stage"] == "isotropic")[-1]):]
    ratio = (load["q"] / load["sigma3"]).to_numpy()
    k = int(np.argmax(ratio))
    text = (f"peak q / sigma3 = {ratio[k]:.3f} at "
            f"{100 * load['axial_strain'].iloc[k]:.2f} % axial strain "
            f"(q = {load['q'].iloc[k] / 1e3:.2f} kPa)")
    assert text in s
    rows = {r[0]: r[1:] for r in _rows(s.split("Start of loading, peak")[1])}
    first = load.iloc[0]
    assert rows["Z"][0] == f"{first['coordination_number']:.3f}"
    assert rows["area fraction"][0] == f"{first['area_fraction']:.4f}"
    assert rows["rattlers"][0] == f"{first['n_rattlers']:.1f}"
    assert rows["q (kPa)"][1] == f"{load['q'].iloc[k] / 1e3:.2f}"
    n = pd.read_csv(small_run / rundir.INDEXES)["n_particles"].iloc[0]
    assert f"N = {n} disks" in s and n == 200
    assert "The loading was" in s


def test_table2_is_the_index_table_in_percent(small_run):
    idx = pd.read_csv(small_run / rundir.INDEXES)
    sel = idx[idx["method"] == rundir.IMAGE].sort_values("axial_strain")
    rows = _rows(_section(_page(small_run), "table2").split("<table>")[1])
    assert len(rows) == len(sel) + 1
    for row, (_, ref) in zip(rows[1:], sel.iterrows()):
        assert row[0] == f"{100 * ref['axial_strain']:.1f}"
        assert row[1:] == [f"{100 * ref[c]:.2f}%" for c in rundir.INDEX_COLUMNS]


def test_regression_constant_row_as_spss_prints_it(small_run):
    reg = json.loads((small_run / rundir.REGRESSION).read_text())
    s = _section(_page(small_run), "regression")
    for k, name in enumerate(rundir.MACRO_COLUMNS):
        r = reg[name]
        # strains were regressed in percent (unit_scale 100); q in Pa is printed in kPa
        factor = 100.0 / r["unit_scale"] if name in rundir.STRAIN_COLUMNS else 1e-3
        table = s.split(f"Table {7 + k}:")[1].split("</table>")[0]
        rows = _rows(table)
        assert rows[0][:5] == ["Model", "B", "Std. Error", "Beta", "t"]
        const = rows[1]
        assert const[0] == "(Constant)" and const[3] == ""
        assert const[1] == f"{factor * r['intercept']:.3f}"
        assert const[2] == f"{factor * r['intercept_std_err']:.3f}"
        assert const[4] == f"{r['intercept_t']:.3f}"
        p = r["intercept_p"]
        assert const[5] == ("<0.001" if p < 0.001 else f"{p:.3f}")
        assert const[6:8] == [f"{factor * c:.3f}" for c in r["intercept_ci95"]]
        assert [row[0] for row in rows[2:]] == r["predictors"]
        assert [row[3] for row in rows[2:]] == [f"{b:.3f}" for b in r["beta"]]


def test_figures_are_embedded_and_kept(small_run):
    page = _page(small_run)
    images = re.findall(r"<img src='data:image/png;base64,([^']+)' alt='([^']+)' "
                        r"data-file='([^']+)'>", page)
    assert len(images) == page.count("<img ")
    assert len(images) >= 10
    for data, alt, rel in images:
        # the embedded bytes are those of the PNG kept beside the page
        assert base64.b64decode(data) == (small_run / rel).read_bytes(), alt
    assert "src='figures/" not in page and "href='figures/" not in page
    assert "@media print" in page


def test_history_columns_against_the_snapshot(small_run):
    # the first history row and the first snapshot are written from one measurement
    h = pd.read_csv(small_run / rundir.HISTORY)
    assert list(h.columns) == list(rundir.HISTORY_COLUMNS)
    row = h.iloc[0]
    snap = np.load(rundir.snapshot_path(small_run, 0))
    pos, rad, walls = snap["position"], snap["radius"], snap["walls"]
    c, fn = snap["contacts"], snap["normal_force"]
    # references written out here: sums over contacts of n n, force-weighted n n
    f = np.zeros((2, 2))
    g = np.zeros((2, 2))
    for (i, j), force in zip(c, fn):
        d = pos[j] - pos[i]
        n = d / math.hypot(*d)
        f += np.outer(n, n)
        g += force * np.outer(n, n)
    f /= len(c)
    g /= fn.sum()

    def aniso(t):
        ev = np.linalg.eigvalsh(t)
        return 2 * (ev[1] - ev[0]) / (ev[1] + ev[0])

    assert row["fabric_xx"] == pytest.approx(f[0, 0], rel=1e-9)
    assert row["fabric_yy"] == pytest.approx(f[1, 1], rel=1e-9)
    assert row["fabric_xy"] == pytest.approx(f[0, 1], rel=1e-9, abs=1e-12)
    assert row["fabric_anisotropy"] == pytest.approx(aniso(f), rel=1e-9)
    assert row["force_fabric_anisotropy"] == pytest.approx(aniso(g), rel=1e-9)
    _, vec = np.linalg.eigh(f)
    angle = math.degrees(math.atan2(vec[1, 1], vec[0, 1])) % 180
    assert row["fabric_angle"] == pytest.approx(angle, abs=1e-6)
    phi = np.pi * np.sum(rad**2) / ((walls[1] - walls[0]) * (walls[3] - walls[2]))
    assert row["area_fraction"] == pytest.approx(phi, rel=1e-12)
    assert row["void_ratio"] == pytest.approx((1 - phi) / phi, rel=1e-12)
    s1, s3 = h["sigma1"], h["sigma3"]
    np.testing.assert_allclose(h["sin_phi_walls"], (s1 - s3) / (s1 + s3), rtol=1e-12)
    love = h[["love_xx", "love_yy", "love_xy"]].to_numpy()
    mean = love[:, :2].mean(axis=1)
    radius = np.hypot((love[:, 0] - love[:, 1]) / 2, love[:, 2])
    np.testing.assert_allclose(h["sin_phi_love"], radius / mean, rtol=1e-9)
    # the network module's count of the same snapshot (its own rattler pruning)
    idx = pd.read_csv(small_run / rundir.INDEXES)
    zm = idx.loc[idx["snapshot"] == 0, "mechanical_coordination_number"].iloc[0]
    assert row["mechanical_coordination_number"] == pytest.approx(zm, rel=1e-12)
    assert (h["kinetic_energy"] >= 0).all()


def test_disagreeing_loops_are_marked(small_run, tmp_path):
    # change one image loop's type: the check counts it and outlines its exact loop
    run = tmp_path / "run"
    shutil.copytree(small_run, run)
    page = _page(run)
    stem = re.search(r"<h2 id='image'>[^<]*snapshot (\d+)\)", page).group(1)
    before = {r[0]: r[1] for r in _rows(_section(page, "image").split("<table>")[1])}
    assert int(before["exact loops"]) > 50
    path = rundir.loops_path(run, stem, rundir.IMAGE)
    t = pd.read_csv(path)
    inner = t.index[~t["border"]][len(t) // 2]
    t.loc[inner, "junction_type"] = "L6+" if t.loc[inner, "junction_type"] != "L6+" else "L3"
    t.to_csv(path, index=False)
    write_report(run)
    after = {r[0]: r[1] for r in _rows(_section(_page(run), "image").split("<table>")[1])}
    same, other = "exact loops with one image loop of the same type", "... of another type"
    assert int(after[same]) == int(before[same]) - 1
    assert int(after[other]) == int(before[other]) + 1


def test_a_listed_snapshot_that_is_gone_is_refused(small_run, tmp_path):
    # the report lists the snapshots as analyse does: a gap in the run is an error, not
    # a report of the snapshots that are left
    run = tmp_path / "run"
    shutil.copytree(small_run, run)
    gone = sorted((run / rundir.SNAPSHOTS_DIR).glob("*.npz"))[1]
    gone.unlink()
    before = (run / rundir.REPORT).read_bytes()
    with pytest.raises(InputError, match=rf"index.csv: lists {gone.name}, which is missing "
                                         r"from .*the run is incomplete"):
        write_report(run)
    assert (run / rundir.REPORT).read_bytes() == before


@pytest.mark.parametrize("bottom, love, word", [(0.5, 0.7, "far from quasi-static"),
                                               (0.9, 0.95, "close to quasi-static"),
                                               (0.99, 1.0, "was quasi-static")])
def test_quasi_static_verdict(bottom, love, word):
    e = np.linspace(0, 0.02, 21)
    top = 2e4 + 1e6 * e
    h = pd.DataFrame({"axial_strain": e, "sigma1": top, "sigma1_bottom": bottom * top,
                      "love_yy": love * top, "q": top - 2e4, "sigma3": 2e4,
                      "stage": ["isotropic"] + ["biaxial"] * 20})
    sentence, rb, rl = quasi_static_verdict(h)
    assert word in sentence
    assert rb == pytest.approx(bottom) and rl == pytest.approx(love)
    assert f"median {bottom:.2f}" in sentence

"""The measures on the command line: network --measures, stats --columns, bad names."""

import json

import numpy as np
import pandas as pd
from click.testing import CliRunner

from mesoloop.chains import force_chains
from mesoloop.cli import main
from mesoloop.network.examples import example_files
from mesoloop.network.readers import read_csv_network
from mesoloop.rigidity import rigid_clusters
from mesoloop.stats import analyse_table, read_index_table


def _run(args):
    return CliRunner().invoke(main, [str(a) for a in args], catch_exceptions=False)


def test_network_measures_write_chains_and_rigidity(tmp_path):
    out = tmp_path / "out"
    res = _run(["network", "--example", "--measures", "chains,rigidity", "-o", out])
    assert res.exit_code == 0, res.output
    particles, contacts = example_files()
    net = read_csv_network(particles, contacts)
    ch = force_chains(net)
    table = pd.read_csv(out / "chains.csv")
    assert list(table.columns) == ["chain_id", "n_particles", "path_length", "mean_stress",
                                   "orientation", "closed", "particles"]
    assert len(table) == ch.n_chains > 0
    assert table["n_particles"].tolist() == ch.n_particles.tolist()
    first = [int(v) for v in table["particles"][0].split()]
    assert first == net.ids[ch.particles[0]].tolist()
    rig = json.loads((out / "rigidity.json").read_text())
    rc = rigid_clusters(net)
    assert rig["n_clusters"] == rc.n_clusters and rig["floppy_modes"] == rc.floppy_modes
    assert {"particles", "contacts", "spans"} <= set(rig["clusters"][0])
    s = json.loads((out / "summary.json").read_text())
    sk = rc.skeleton_loops(net)
    assert s["rigid_skeleton"]["n_loops"] == int((sk.sides >= 3).sum())
    assert s["chains"]["n_chains"] == ch.n_chains


def test_network_measures_refused_writing_nothing(tmp_path):
    out = tmp_path / "out"
    for bad in ("chians", "transitions"):
        res = _run(["network", "--example", "--measures", bad, "-o", out])
        assert res.exit_code == 2 and res.output.count("\n") == 1, res.output
        assert not out.exists()
    # chains need forces: a network without them is refused before anything is written
    p = tmp_path / "p.csv"
    c = tmp_path / "c.csv"
    p.write_text("id,x,y,radius\n1,0,0,0.5\n2,1,0,0.5\n3,1,1,0.5\n")
    c.write_text("i,j\n1,2\n2,3\n3,1\n")
    res = _run(["network", "--particles", p, "--contacts", c, "--measures", "chains",
                "-o", out])
    assert res.exit_code == 2 and "force" in res.output
    assert not out.exists()


def test_analyse_measures_name_checked(tmp_path):
    res = _run(["analyse", tmp_path, "--measures", "loops,rigid"])
    assert res.exit_code == 2 and "unknown measure 'rigid'" in res.output


def _table(rng, n=30):
    e = np.linspace(0, 0.02, n)
    frame = pd.DataFrame({"axial_strain": e, "q": 1e5 * np.sqrt(e) + rng.normal(0, 1e3, n),
                          "volumetric_strain": -0.5 * e + rng.normal(0, 1e-4, n),
                          "n_chains": rng.integers(10, 30, n).astype(float),
                          "chain_particle_fraction": 0.3 + 3 * e + rng.normal(0, 0.01, n),
                          "rigid_particle_fraction": 0.5 + rng.normal(0, 0.05, n),
                          "tr_merge_rate": rng.uniform(1e3, 2e4, n)})
    frame.loc[0, "tr_merge_rate"] = np.nan  # the first snapshot has no transition
    return frame


def test_stats_columns(tmp_path):
    rng = np.random.default_rng(3)
    frame = _table(rng)
    path = tmp_path / "t.csv"
    frame.to_csv(path, index=False)
    cols = ["n_chains", "chain_particle_fraction", "rigid_particle_fraction",
            "tr_merge_rate"]
    out = tmp_path / "stats"
    res = _run(["stats", path, "--columns", ",".join(cols), "--components", 2, "-o", out])
    assert res.exit_code == 0, res.output
    pca = json.loads((out / "pca.json").read_text())
    assert pca["variables"] == cols
    # the Pearson matrix is numpy's, on the rows where every column has a value
    rows = frame.dropna()
    want = np.corrcoef(rows[cols].to_numpy().T)
    assert np.allclose(np.array(pca["correlation"]), want, atol=1e-12)
    t = read_index_table(path, columns=cols)
    assert t.n_rows == len(frame) - 1 and any("left out" in n for n in t.notes)
    reg = analyse_table(t, n_components=2).regressions
    assert set(reg) == {"axial_strain", "volumetric_strain", "q"}


def test_stats_columns_refused(tmp_path):
    frame = _table(np.random.default_rng(0))
    path = tmp_path / "t.csv"
    frame.to_csv(path, index=False)
    for bad in ("n_chains", "n_chains,nope", "n_chains,n_chains"):
        res = _run(["stats", path, "--columns", bad, "-o", tmp_path / "s"])
        assert res.exit_code == 2 and res.output.count("\n") == 1, res.output
        assert not (tmp_path / "s").exists()

"""Damaged input through the real command line: exit 2, one line on stderr, nothing written.

One subprocess per reader (``python -m mesoloop ...``), so that what a user sees is tested:
no traceback, the file named, the output folder left empty.
"""

import subprocess
import sys

import numpy as np
import pytest

BIG = 2**60


def _run(args, cwd):
    return subprocess.run([sys.executable, "-m", "mesoloop", *args], capture_output=True,
                          check=False, text=True, cwd=cwd, timeout=300)


def _assert_refused(res, out, names):
    assert res.returncode == 2, (res.returncode, res.stdout, res.stderr)
    lines = res.stderr.strip().splitlines()
    assert len(lines) == 1, res.stderr
    assert lines[0].startswith("mesoloop: error: "), lines[0]
    assert names in lines[0], lines[0]
    assert "Traceback" not in res.stderr
    assert not out.exists() or not any(out.rglob("*")), list(out.rglob("*"))


def _lattice_csv(tmp_path):
    p = tmp_path / "p.csv"
    c = tmp_path / "c.csv"
    p.write_text("id,x,y,radius\n" + "".join(f"{BIG + k},{k % 3},{k // 3},0.5\n"
                                             for k in range(9)))
    rows = [f"{BIG + k},{BIG + k + 1}" for k in range(9) if k % 3 < 2]
    rows += [f"{BIG + k},{BIG + k + 3}" for k in range(6)]
    c.write_text("i,j\n" + "\n".join(rows) + "\n")
    return p, c


def test_cli_csv_float_id(tmp_path):
    p, c = _lattice_csv(tmp_path)
    c.write_text(c.read_text().replace(str(BIG + 4), "1.152921504606847e+18", 1))
    out = tmp_path / "out"
    res = _run(["network", "--particles", str(p), "--contacts", str(c), "-o", str(out)],
               tmp_path)
    _assert_refused(res, out, f"{c}: column 'j' must hold integer ids, found "
                              "'1.152921504606847e+18' in data row 3")


def test_cli_csv_crossing(tmp_path):
    p, c = _lattice_csv(tmp_path)
    c.write_text(c.read_text() + f"{BIG + 0},{BIG + 4}\n{BIG + 1},{BIG + 3}\n")
    out = tmp_path / "out"
    res = _run(["network", "--particles", str(p), "--contacts", str(c), "-o", str(out)],
               tmp_path)
    _assert_refused(res, out, f"the branches {BIG}-{BIG + 4} and {BIG + 1}-{BIG + 3} cross")


def test_cli_lammps_cut(tmp_path):
    atoms = tmp_path / "a.dump"
    rows = [f"{k + 1} 1 {k % 3} {k // 3} 0 0.5" for k in range(9)]
    atoms.write_text("\n".join(["ITEM: TIMESTEP", "7", "ITEM: NUMBER OF ATOMS", "9",
                                "ITEM: BOX BOUNDS ff ff pp", "-1 3", "-1 3", "-1 1",
                                "ITEM: ATOMS id type x y z radius"] + rows[:7]) + "\n")
    out = tmp_path / "out"
    res = _run(["network", "--lammps-dump", str(atoms), "-o", str(out)], tmp_path)
    _assert_refused(res, out, f"{atoms}: frame 1 (timestep 7): 'NUMBER OF ATOMS' is 9 but "
                              "only 7 rows follow")


def test_cli_lammps_local_nan_id(tmp_path):
    atoms = tmp_path / "a.dump"
    local = tmp_path / "c.dump"
    rows = [f"{k + 1} 1 {k % 3} {k // 3} 0 0.5" for k in range(9)]
    head = ["ITEM: TIMESTEP", "7", "ITEM: NUMBER OF {}", "{}", "ITEM: BOX BOUNDS ff ff pp",
            "-1 3", "-1 3", "-1 1"]
    atoms.write_text("\n".join([h.format("ATOMS", "9") if "{" in h else h for h in head[:3]]
                               + ["9"] + head[4:] + ["ITEM: ATOMS id type x y z radius"]
                               + rows) + "\n")
    local.write_text("\n".join(head[:2] + ["ITEM: NUMBER OF ENTRIES", "2"] + head[4:]
                               + ["ITEM: ENTRIES index c_p[1] c_p[2]", "1 1 2", "2 nan 3"])
                     + "\n")
    out = tmp_path / "out"
    res = _run(["network", "--lammps-dump", str(atoms), "--lammps-contacts", str(local),
                "-o", str(out)], tmp_path)
    _assert_refused(res, out, f"{local}: frame 1 (timestep 7)")


def test_cli_rigidlibrary_experiment_params(tmp_path):
    d = tmp_path / "exp"
    d.mkdir()
    (d / "particle_positions.txt").write_text("".join(f"1,{k + 1},{100 * (k % 3)},"
                                                      f"{100 * (k // 3)},50,0\n"
                                                      for k in range(9)))
    (d / "Adjacency_list.txt").write_text("1,1,2,0,1\n1,2,3,0,1\n")
    (d / "params.csv").write_text("pixel_convert,0.0oo27,\n")
    out = tmp_path / "out"
    res = _run(["network", "--rigidlibrary", str(d), "-o", str(out)], tmp_path)
    _assert_refused(res, out, f"{d / 'params.csv'}: 'pixel_convert' is '0.0oo27'")


def test_cli_rigidlibrary_simulation_huge_id(tmp_path):
    d = tmp_path / "sim"
    d.mkdir()
    (d / "PosVel0.dat").write_text("".join(f"{k % 2 + 0.5} {k // 2 + 0.5} 0 0 0 0 2\n"
                                           for k in range(4)))
    (d / "Contact0.dat").write_text(f"0 1 1 0 0 1 0\n0 {2**64} 0 1 0 1 0\n")
    (d / "Parameters_final.dat").write_text("boxVec1x 2\nboxVec2y 2\n")
    out = tmp_path / "out"
    res = _run(["network", "--rigidlibrary", str(d), "-o", str(out)], tmp_path)
    _assert_refused(res, out, f"{d / 'Contact0.dat'}: column '1' has the integer "
                              f"{2**64} in data row 2, beyond the 64-bit range")


def test_cli_snapshot_cut(tmp_path):
    path = tmp_path / "00001.npz"
    np.savez(path, position=np.array([[0, 0], [1, 0], [0.5, 0.8]]), radius=np.full(3, 0.5),
             contacts=np.array([[0, 1], [1, 2], [2, 0]]))
    path.write_bytes(path.read_bytes()[:300])
    out = tmp_path / "out"
    res = _run(["network", "--snapshot", str(path), "-o", str(out)], tmp_path)
    _assert_refused(res, out, f"{path}: is not a readable snapshot")


@pytest.mark.parametrize("content, message", [
    (b"", "file is empty"),
    (b"omega_3,omega_4\n0.1,abc\n", "missing"),
    (b"omega_3,omega_4,omega_5,omega_6+,A_3,A_4,A_5,A_6+\n" + b"0.25," * 7 + b"0.2",
     "does not end with a line break"),
])
def test_cli_stats_bad_table(tmp_path, content, message):
    table = tmp_path / "indexes.csv"
    table.write_bytes(content)
    out = tmp_path / "out"
    res = _run(["stats", str(table), "-o", str(out)], tmp_path)
    _assert_refused(res, out, f"{table}: ")
    assert message in res.stderr

"""The network and render commands, end to end, and their handling of bad input."""

import json

import numpy as np
import pandas as pd
import pytest
from click.testing import CliRunner

from mesoloop.cli import main

GOOD_P = "id,x,y,radius\n1,0,0,0.5\n2,1,0,0.5\n3,1,1,0.5\n4,0,1,0.5\n"
GOOD_C = "i,j,normal_force\n1,2,1\n2,3,1\n3,4,1\n4,1,1\n"


def _run(args):
    return CliRunner().invoke(main, args, catch_exceptions=False)


def test_network_example(tmp_path):
    out = tmp_path / "out"
    res = _run(["network", "--example", "-o", str(out)])
    assert res.exit_code == 0, res.output
    loops = pd.read_csv(out / "loops.csv")
    for col in ("loop_id", "sides", "type", "area", "x", "y", "junction_sides", "particles"):
        assert col in loops.columns
    s = json.loads((out / "summary.json").read_text())
    for key in ("n_particles", "n_contacts", "n_rattlers", "coordination_number",
                "mechanical_coordination_number", "n_loops", "euler", "number_fraction",
                "area_fraction", "mesoloop_version", "parameters"):
        assert key in s
    assert set(s["number_fraction"]) == {"L3", "L4", "L5", "L6+"}
    assert s["euler"]["holds"]
    assert s["n_loops"] == len(loops) == s["euler"]["expected"]
    assert s["n_particles"] == 1000
    # the fractions are those of the table
    frac = loops["type"].value_counts(normalize=True)
    assert s["number_fraction"]["L4"] == pytest.approx(frac["L4"])
    a = loops.groupby("type")["area"].sum() / loops["area"].sum()
    assert s["area_fraction"]["L3"] == pytest.approx(a["L3"])
    assert "Euler" in res.output


def test_network_periodic_csv(tmp_path):
    n = 5
    rows = [f"{j * n + i},{i},{j},0.5" for j in range(n) for i in range(n)]
    p = tmp_path / "p.csv"
    p.write_text("id,x,y,radius\n" + "\n".join(rows) + "\n")
    cons = [(j * n + i, j * n + (i + 1) % n) for j in range(n) for i in range(n)]
    cons += [(j * n + i, ((j + 1) % n) * n + i) for j in range(n) for i in range(n)]
    c = tmp_path / "c.csv"
    c.write_text("i,j\n" + "\n".join(f"{a},{b}" for a, b in cons) + "\n")
    res = _run(["network", "--particles", str(p), "--contacts", str(c), "--periodic", "5",
                "5", "-o", str(tmp_path / "o")])
    assert res.exit_code == 0, res.output
    s = json.loads((tmp_path / "o" / "summary.json").read_text())
    assert s["n_loops"] == 25 and s["number_fraction"]["L4"] == 1.0


BAD = {
    "missing column": ("id,x,radius\n1,0,0.5\n", GOOD_C, "p.csv: missing column 'y'"),
    "NaN coordinate": (GOOD_P.replace("1,1,0.5", "nan,1,0.5"), GOOD_C,
                       "p.csv: column 'x' has a missing or non-numeric value"),
    "negative radius": (GOOD_P.replace("2,1,0,0.5", "2,1,0,-0.5"), GOOD_C,
                        "p.csv: particle id 2 has radius -0.5"),
    "self contact": (GOOD_P, GOOD_C + "3,3,1\n", "c.csv: contact in data row 5: particle 3 "
                                                 "is in contact with itself"),
    "id out of range": (GOOD_P, GOOD_C + "3,17,1\n", "c.csv: contact in data row 5 refers to "
                                                     "particle id 17"),
    "duplicate ids": (GOOD_P + "2,5,5,0.5\n", GOOD_C, "p.csv: particle id 2 appears more "
                                                      "than once"),
    "empty file": ("", GOOD_C, "p.csv: the file is empty"),
    "header only": ("id,x,y,radius\n", GOOD_C, "p.csv: has a header but no rows"),
    "binary junk": (bytes(range(256)) * 4, GOOD_C, "p.csv: is not a text table"),
    "text in contacts": (GOOD_P, "i,j\n1,two\n", "c.csv: column 'j' has a missing or "
                                                 "non-numeric value"),
}


@pytest.mark.parametrize("case", sorted(BAD))
def test_bad_input_one_line_exit_2_nothing_written(tmp_path, case):
    ptext, ctext, message = BAD[case]
    p, c = tmp_path / "p.csv", tmp_path / "c.csv"
    for path, text in ((p, ptext), (c, ctext)):
        path.write_bytes(text if isinstance(text, bytes) else text.encode())
    out = tmp_path / "out"
    for command in (["network", "-o", str(out)], ["render", "-o", str(out / "x.png")]):
        res = CliRunner().invoke(main, command + ["--particles", str(p), "--contacts",
                                                  str(c)])
        assert res.exit_code == 2, res.output
        lines = res.output.strip().splitlines()
        assert len(lines) == 1, res.output
        assert message in lines[0]
        assert "Traceback" not in res.output
        assert not out.exists() or not any(out.iterdir())


def test_no_input_is_refused(tmp_path):
    res = CliRunner().invoke(main, ["network", "-o", str(tmp_path / "o")])
    assert res.exit_code == 2 and "give exactly one input" in res.output


def test_library_errors_name_parameters_the_command_line_its_flags(tmp_path):
    from mesoloop import InputError
    from mesoloop.network import read_network
    from mesoloop.network.formats import parse_options, read_frame

    p = tmp_path / "p.csv"
    p.write_text(GOOD_P)
    cases = [  # (library call, its words, the command line, its words)
        (lambda: read_frame("gromacs", [p]), "fmt=: unknown format 'gromacs'",
         ["--format", "gromacs", str(p)], "--format: unknown format 'gromacs'"),
        (lambda: read_frame("csv", [p]), "inputs=: format 'csv' takes 2 input(s)",
         ["--format", "csv", str(p)], "INPUT: format 'csv' takes 2 input(s)"),
        (lambda: parse_options("csv", ["scale=2"]), "options=: format 'csv' has no option "
         "'scale'", ["--format", "csv", str(p), str(p), "--option", "scale=2"],
         "--option: format 'csv' has no option 'scale'"),
        (lambda: read_network(particles=p), "particles= and contacts= go together",
         ["--particles", str(p)], "--particles and --contacts go together"),
        (lambda: read_network(), "give exactly one input: particles= with contacts=, "
         "lammps_dump=, rigidlibrary= or snapshot=", [], "give exactly one input: "
         "--particles with --contacts, --lammps-dump, --rigidlibrary or --snapshot"),
    ]
    for call, words, args, flags in cases:
        with pytest.raises(InputError) as info:
            call()
        assert str(info.value) == words or str(info.value).startswith(words), info.value
        res = CliRunner().invoke(main, ["network", *args, "-o", str(tmp_path / "o")])
        assert res.exit_code == 2
        assert res.output.startswith(f"mesoloop: error: {flags}"), res.output


def test_render_png_and_tiff(tmp_path):
    for name in ("net.png", "net.tif"):
        res = _run(["render", "--example", "-o", str(tmp_path / name), "--px-per-diameter",
                    "12", "--width-by-force"])
        assert res.exit_code == 0, res.output
    from PIL import Image

    a = np.asarray(Image.open(tmp_path / "net.png"))
    b = np.asarray(Image.open(tmp_path / "net.tif"))
    assert np.array_equal(a, b) and a.dtype == np.uint8 and a.min() == 0 and a.max() == 255

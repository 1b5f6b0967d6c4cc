"""Fault injection into every reader of contact data and of index tables.

Each reader gets files cut at line boundaries and inside lines, files with flipped bits and
files with wrong types (text in numeric columns, float, huge and NaN ids). The outcome must
be an InputError naming the file, or -- where the damage leaves a valid file -- the result
that an independent reading of the damaged bytes gives (see ``damage.py``).
"""

import csv
import io
import re
import time
import zipfile

import numpy as np
import pytest

from mesoloop import InputError
from mesoloop.network import (
    read_csv_network,
    read_lammps_dump,
    read_rigidlibrary,
    read_snapshot,
)
from mesoloop.stats import index_table_from_frame, read_index_table

from .damage import cut_offsets, flip_positions, flipped, outcome

BIG = 2**60  # ids far above 2**53, where a float64 id is no longer exact
_INT = re.compile(r"\s*([+-]?\d+)(?:\.0*)?\s*")


# -- an independent reading of the CSV pair ----------------------------------------------

def _int(text):
    m = _INT.fullmatch(text)
    if m is None or not -(2**63) <= int(m.group(1)) < 2**63:
        raise ValueError(text)
    return int(m.group(1))


def _float(text):
    value = float(text.replace("_", "x"))  # Python takes 1_0; a table reader need not
    if not np.isfinite(value):
        raise ValueError(text)
    return value


def _rows(data, need):
    """Header-named rows of CSV bytes, or ValueError for anything a strict reader refuses."""
    if not data.endswith(b"\n"):
        raise ValueError("cut off")
    text = data.decode("utf-8")
    if "\x00" in text:
        raise ValueError("binary")
    recs = [r for r in csv.reader(io.StringIO(text), skipinitialspace=True)
            if any(f.strip() for f in r)]
    head = [h.strip() for h in recs[0]]
    if len(set(head)) != len(head) or any(c not in head for c in need):
        raise ValueError("header")
    rows = []
    for r in recs[1:]:
        if len(r) > len(head):
            raise ValueError("long row")
        rows.append(dict(zip(head, r + [""] * (len(head) - len(r)))))
    if not rows:
        raise ValueError("no rows")
    return rows


def reference_csv_network(pdata, cdata):
    """(ids, positions, radii, contact id pairs) as the bytes say, or None if invalid."""
    try:
        prow = _rows(pdata, ("id", "x", "y", "radius"))
        ids = [_int(r["id"]) for r in prow]
        pos = np.array([[_float(r["x"]), _float(r["y"])] for r in prow])
        rad = np.array([_float(r["radius"]) for r in prow])
        crow = _rows(cdata, ("i", "j"))
        pairs = set()
        for r in crow:
            for name in ("normal_force", "shear_force"):
                if name in r:
                    _float(r[name])
            i, j = _int(r["i"]), _int(r["j"])
            if i < 0 or j < 0:
                continue
            if i not in ids or j not in ids or i == j:
                raise ValueError("bad contact")
            pairs.add(frozenset((i, j)))
    except (ValueError, UnicodeDecodeError, IndexError):
        return None
    if rad.min() <= 0 or len(set(ids)) != len(ids):
        return None
    return ids, pos, rad, pairs


def _pairs_of(net):
    return {frozenset(map(int, net.ids[c])) for c in net.contacts}


def _same(net, ref):
    ids, pos, rad, pairs = ref
    return (net.ids.tolist() == ids and np.allclose(net.positions, pos, rtol=1e-15, atol=0)
            and np.allclose(net.radii, rad, rtol=1e-15, atol=0) and _pairs_of(net) == pairs)


@pytest.fixture
def csv_pair(tmp_path):
    """A 3 x 3 lattice with ids above 2**53, forces, a wall contact and both directions."""
    ids = [BIG + 10 * k + 1 for k in range(9)]
    p = "id,x,y,radius\n" + "".join(
        f"{ids[3 * r + c]},{c * 1.000000000001:.15g},{r * 0.999999999999:.15g},0.5000000001\n"
        for r in range(3) for c in range(3))
    rows = []
    for r in range(3):
        for c in range(3):
            k = 3 * r + c
            if c < 2:
                rows.append(f"{ids[k]},{ids[k + 1]},{1.5 + k},0.25")
            if r < 2:
                rows.append(f"{ids[k + 3]},{ids[k]},{2.5 + k},-0.25")
    rows += [f"{ids[1]},{ids[0]},1.5,0.25", f"{ids[0]},-1,3.0,0"]
    c = "i,j,normal_force,shear_force\n" + "\n".join(rows) + "\n"
    pp, cp = tmp_path / "p.csv", tmp_path / "c.csv"
    pp.write_text(p)
    cp.write_text(c)
    return pp, cp


def test_csv_pair_intact_ids_exact(csv_pair):
    net = read_csv_network(*csv_pair)
    # every id above 2**53 read exactly (through a float64 they would be rounded to
    # multiples of 256, so changed, and merged where they round alike)
    assert net.ids.tolist() == [BIG + 10 * k + 1 for k in range(9)]
    assert net.n_contacts == 12 and net.n_wall_contacts == 1 and net.n_merged_contacts == 1
    assert _same(net, reference_csv_network(*(p.read_bytes() for p in csv_pair)))


@pytest.mark.parametrize("which", ["particles", "contacts"])
def test_csv_pair_cut(tmp_path, csv_pair, which):
    pp, cp = csv_pair
    target = pp if which == "particles" else cp
    data = target.read_bytes()
    for k, at_line in cut_offsets(data):
        target.write_bytes(data[:k])
        kind, value = outcome(lambda: read_csv_network(pp, cp), target, cp)
        ref = reference_csv_network(pp.read_bytes(), cp.read_bytes())
        if kind == "result":
            assert ref is not None and _same(value, ref), (which, k)
        else:
            assert ref is None or which == "particles", (which, k, value)
        if at_line and which == "contacts" and data[:k].count(b"\n") > 1:
            # a contacts table cut after a row is a valid, shorter table: its rows are read
            assert kind == "result", (k, value)
        if not at_line:
            # cut inside a line: the last number may be cut short, so it is refused
            assert kind == "error" and "cut off" in value, (which, k, value)


@pytest.mark.parametrize("which", ["particles", "contacts"])
def test_csv_pair_bit_flips(tmp_path, csv_pair, which):
    pp, cp = csv_pair
    target = pp if which == "particles" else cp
    data = target.read_bytes()
    results = 0
    for byte, bit in flip_positions(data, n=60):
        target.write_bytes(flipped(data, byte, bit))
        kind, value = outcome(lambda: read_csv_network(pp, cp), target, cp)
        if kind == "result":
            results += 1
            ref = reference_csv_network(pp.read_bytes(), cp.read_bytes())
            assert ref is not None and _same(value, ref), (which, byte, bit)
    assert results < 60  # most flips damage something that is checked


BAD_VALUES = {
    # (file, column, bad text, what the message says)
    "text x": ("p", "x", "abc", "column 'x' has a missing or non-numeric value ('abc') in "
                                "data row 2"),
    "float id": ("p", "id", "2.5", "column 'id' must hold integer ids, found '2.5' in data "
                                   "row 2"),
    "exponent id": ("c", "i", "1e20", "column 'i' must hold integer ids, found '1e20' in data "
                                      "row 2"),
    "huge id": ("c", "j", "99999999999999999999", "beyond the 64-bit range"),
    "NaN id": ("c", "i", "nan", "column 'i' has a missing or non-numeric value ('nan') in "
                                "data row 2"),
    "empty id": ("c", "j", "", "column 'j' has a missing or non-numeric value in data row 2"),
    "inf force": ("c", "normal_force", "inf", "column 'normal_force' has a missing or "
                                              "non-numeric value"),
}


@pytest.mark.parametrize("case", sorted(BAD_VALUES))
def test_csv_pair_wrong_types(csv_pair, case):
    which, column, text, message = BAD_VALUES[case]
    pp, cp = csv_pair
    target = pp if which == "p" else cp
    lines = target.read_text().splitlines()
    head = lines[0].split(",")
    row = lines[2].split(",")
    row[head.index(column)] = text
    lines[2] = ",".join(row)
    target.write_text("\n".join(lines) + "\n")
    with pytest.raises(InputError, match=re.escape(message)) as info:
        read_csv_network(pp, cp)
    assert str(info.value).startswith(str(target))


def test_csv_surplus_fields_refused(csv_pair):
    pp, cp = csv_pair
    lines = pp.read_text().splitlines()
    lines[1] += ",7"  # the first data row one field longer than the header
    pp.write_text("\n".join(lines) + "\n")
    with pytest.raises(InputError, match="line 2 has 5 fields but the header has 4"):
        read_csv_network(pp, cp)
    lines = pp.read_text().splitlines()
    lines[1] = lines[1].rsplit(",", 1)[0]
    lines[5] += ",7"  # a later row
    pp.write_text("\n".join(lines) + "\n")
    with pytest.raises(InputError, match="5 fields"):
        read_csv_network(pp, cp)


def test_garbage_line_refused_fast(tmp_path, csv_pair):
    """One long line of separators: refused after reading a block, not parsed for minutes."""
    _, cp = csv_pair
    junk = tmp_path / "junk.csv"
    with open(junk, "wb") as fh:
        for _ in range(32):
            fh.write(b"1," * (1 << 20))
        fh.write(b"\n")
    t0 = time.perf_counter()
    with pytest.raises(InputError, match=r"junk.csv: is not a table: line 1 is longer than"):
        read_csv_network(junk, cp)
    assert time.perf_counter() - t0 < 10


# -- LAMMPS text dumps ---------------------------------------------------------------------

def _atoms_frame(step, ids, shift, time_value=None):
    head = ["ITEM: TIMESTEP", str(step)]
    if time_value is not None:
        head[:0] = []
        head += ["ITEM: TIME", repr(time_value)]
    head += ["ITEM: NUMBER OF ATOMS", str(len(ids)), "ITEM: BOX BOUNDS ff ff pp",
             "-1 4", "-1 4", "-0.5 0.5", "ITEM: ATOMS id type x y z radius"]
    rows = [f"{a} 1 {(k % 3) + shift:.12g} {k // 3:.12g} 0 0.5" for k, a in enumerate(ids)]
    return head + rows


def _local_frame(step, pairs):
    head = ["ITEM: TIMESTEP", str(step), "ITEM: NUMBER OF ENTRIES", str(len(pairs)),
            "ITEM: BOX BOUNDS ff ff pp", "-1 4", "-1 4", "-0.5 0.5",
            "ITEM: ENTRIES index c_p[1] c_p[2] c_f[1]"]
    return head + [f"{k + 1} {a} {b} {0.5 + k}" for k, (a, b) in enumerate(pairs)]


@pytest.fixture
def dumps(tmp_path):
    ids = [BIG + 3 * k for k in range(9)]
    pairs = [(ids[k], ids[k + 1]) for k in range(9) if k % 3 < 2]
    pairs += [(ids[k], ids[k + 3]) for k in range(6)]
    atoms = tmp_path / "atoms.dump"
    local = tmp_path / "local.dump"
    atoms.write_text("\n".join(_atoms_frame(100, ids, 0.0, 0.25)
                               + _atoms_frame(200, ids, 0.001, 0.5)) + "\n")
    local.write_text("\n".join(_local_frame(100, pairs) + _local_frame(200, pairs[:-1]))
                     + "\n")
    return atoms, local


def test_lammps_intact_time_and_exact_ids(dumps):
    net = read_lammps_dump(*dumps, force_column="c_f[1]")
    assert net.meta == {"timestep": 200, "time": 0.5}
    assert net.ids.tolist() == [BIG + 3 * k for k in range(9)]
    assert net.n_contacts == 11
    first = read_lammps_dump(*dumps, frame=0)
    assert first.meta["timestep"] == 100 and first.n_contacts == 12


def test_lammps_time_before_timestep(dumps):
    """dump_modify time yes: LAMMPS writes ITEM: TIME before each frame's ITEM: TIMESTEP."""
    atoms, local = dumps
    text = atoms.read_text()
    for step, t in (("100", "0.25"), ("200", "0.5")):
        text = text.replace(f"ITEM: TIMESTEP\n{step}\nITEM: TIME\n{t}\n",
                            f"ITEM: TIME\n{t}\nITEM: TIMESTEP\n{step}\n")
    atoms.write_text(text)
    assert read_lammps_dump(atoms, local, frame=0).meta == {"timestep": 100, "time": 0.25}
    assert read_lammps_dump(atoms, local).meta == {"timestep": 200, "time": 0.5}
    atoms.write_text(text + "ITEM: TIME\n0.75\n")
    with pytest.raises(InputError, match="ends with an 'ITEM: TIME' that no frame follows"):
        read_lammps_dump(atoms)


def _frame_end(data):
    """Offset of the end of the first frame (where the second's TIMESTEP begins)."""
    return data.index(b"ITEM: TIMESTEP", 1)


@pytest.mark.parametrize("which", ["atoms", "local"])
def test_lammps_cut_at_every_line(dumps, which):
    atoms, local = dumps
    target = atoms if which == "atoms" else local
    data = target.read_bytes()
    first = read_lammps_dump(atoms, local, frame=0)
    ends = [k + 1 for k, b in enumerate(data) if b == 0x0A][:-1]
    assert len(ends) > 20
    for k in ends:
        target.write_bytes(data[:k])
        kind, value = outcome(lambda: read_lammps_dump(atoms, local, frame=0), target)
        if k == _frame_end(data):
            # exactly one whole frame is left: a valid dump with that frame
            assert kind == "result" and _pairs_of(value) == _pairs_of(first)
        else:
            assert kind == "error", (which, k)
            rows_cut = data[:k].count(b"\n") > data[:_frame_end(data)].count(b"\n") and \
                data[:k].rfind(b"ITEM: ATOMS" if which == "atoms" else b"ITEM: ENTRIES") > \
                data[:k].rfind(b"ITEM: TIMESTEP")
            if rows_cut:
                # cut among the rows: the count is named against the rows that are there
                assert re.search(r"frame 2 \(timestep 200\): 'NUMBER OF (ATOMS|ENTRIES)' is "
                                 r"\d+ but only \d+ rows follow", value), value
    for k, _ in cut_offsets(data):
        if data[k - 1] != 0x0A:
            target.write_bytes(data[:k])
            kind, value = outcome(lambda: read_lammps_dump(atoms, local), target)
            assert kind == "error" and "cut off" in value


def reference_atoms(data, frame):
    """(ids, positions) of ``frame`` of an atom dump read plainly, or None if not valid.

    Sections the dump format does not need (``TIME``, or any other name) are skipped.
    """
    need = ["ITEM: TIMESTEP", "ITEM: NUMBER OF ATOMS", "ITEM: BOX BOUNDS ff ff pp",
            "ITEM: ATOMS id type x y z radius"]
    try:
        if not data.endswith(b"\n"):
            return None
        lines = [ln for ln in data.decode("utf-8").split("\n") if ln.strip()]
        assert lines[0] == need[0]
        starts = [k for k, ln in enumerate(lines) if ln == need[0]]
        bounds = list(zip(starts, starts[1:] + [len(lines)]))
        out = None
        for q, (a, b) in enumerate(bounds):
            fr = lines[a:b]
            items = [k for k, ln in enumerate(fr) if ln.startswith("ITEM:")]
            heads = ("ITEM: TIMESTEP", "ITEM: NUMBER OF", "ITEM: BOX BOUNDS", "ITEM: ATOMS")
            known = [k for k in items if fr[k].startswith(heads)]
            assert [next(h for h in heads if fr[k].startswith(h)) for k in known] == \
                list(heads)
            _int(fr[1])
            n = _int(fr[known[1] + 1])
            for v in fr[known[2] + 1:known[2] + 3]:  # x and y; z is not used
                lo, hi = map(_float, v.split())
                assert lo < hi
            rows = fr[known[3] + 1:]
            assert len(rows) == n and not any(r.startswith("ITEM:") for r in rows)
            for k in items:
                if fr[k] == "ITEM: TIME":
                    _float(fr[k + 1])
            if q != frame % len(bounds):
                continue  # only the structure of the other frames matters
            cols = fr[known[3]].split()[2:]
            assert len(cols) == 6 and len(set(cols)) == 6
            ci, cx, cy, cr = (cols.index(c) for c in ("id", "x", "y", "radius"))
            assert all(len(r.split(" ")) == 6 for r in rows)
            ids = [_int(r.split()[ci]) for r in rows]
            pos = np.array([[_float(r.split()[cx]), _float(r.split()[cy])] for r in rows])
            rad = [_float(r.split()[cr]) for r in rows]
            assert min(rad) > 0 and len(set(ids)) == n
            out = (ids, pos)
        return out
    except (ValueError, AssertionError, UnicodeDecodeError, IndexError):
        return None


def test_lammps_bit_flips(dumps):
    atoms, _ = dumps
    data = atoms.read_bytes()
    for byte, bit in flip_positions(data, n=80):
        atoms.write_bytes(flipped(data, byte, bit))
        kind, value = outcome(lambda: read_lammps_dump(atoms), atoms)
        if kind == "result":
            ref = reference_atoms(atoms.read_bytes(), -1)
            assert ref is not None, (byte, bit)
            assert value.ids.tolist() == ref[0]
            assert np.allclose(value.positions, ref[1], rtol=1e-15, atol=0)


@pytest.mark.parametrize("edit, message", [
    (lambda t: t.replace("ITEM: TIMESTEP\n100\n", "", 1),
     "the dump must begin with 'ITEM: TIMESTEP', but line 3 is 'ITEM: NUMBER OF ATOMS'"),
    (lambda t: t.replace("ITEM: TIMESTEP\n200", "ITEM: TIMESTEQ\n200", 1),
     "frame 1 (timestep 100) has a second 'ITEM: NUMBER OF ATOMS' section"),
    (lambda t: t.replace("ITEM: NUMBER OF ATOMS\n9\n", "", 1) + "",
     "'ITEM: ATOMS' on line 9 comes before its 'ITEM: NUMBER OF ...' line"),
    (lambda t: t.replace("ITEM: NUMBER OF ATOMS\n9", "ITEM: NUMBER OF ATOMS\n8", 1),
     "line 20 is not an 'ITEM:' line where one is expected after the rows of frame 1"),
    (lambda t: t.replace("ITEM: NUMBER OF ATOMS\n9", "ITEM: NUMBER OF ATOMS\n10", 1),
     "frame 1 (timestep 100): 'NUMBER OF ATOMS' is 10 but only 9 rows follow"),
    (lambda t: t.replace(f"{BIG + 3} 1", f"{float(BIG + 3)!r} 1", 1),
     "must hold integer ids, found '1.152921504606847e+18'"),
    (lambda t: t.replace(f"{BIG + 3} 1", "nan 1", 1), "column 'id' has a missing or "
                                                     "non-numeric value ('nan')"),
    (lambda t: t.replace("ITEM: TIME\n0.25", "ITEM: TIME\nsoon", 1),
     "the value of 'ITEM: TIME' is 'soon', not a number"),
])
def test_lammps_structure(dumps, edit, message):
    atoms, _ = dumps
    atoms.write_text(edit(atoms.read_text()))
    with pytest.raises(InputError, match=re.escape(message)) as info:
        read_lammps_dump(atoms, frame=0)
    assert str(info.value).startswith(str(atoms))


def test_lammps_local_float_ids_and_timestep_mismatch(dumps):
    atoms, local = dumps
    text = local.read_text()
    local.write_text(text.replace(f" {BIG + 3} ", " 1.15292e+18 ", 1))
    with pytest.raises(InputError, match=r"local.dump: frame 1 \(timestep 100\).*column "
                                         r"'c_p\[2\]' must hold integer ids, found "
                                         r"'1.15292e\+18'"):
        read_lammps_dump(atoms, local, frame=0)
    local.write_text(text.replace("ITEM: TIMESTEP\n200", "ITEM: TIMESTEP\n300"))
    with pytest.raises(InputError, match=r"frame 2 \(timestep 300\) does not match"):
        read_lammps_dump(atoms, local)


# -- RigidLibrary --------------------------------------------------------------------------

@pytest.fixture
def prajima(tmp_path):
    """An experiment folder: two frames of a 3 x 3 lattice in pixels, params.csv."""
    d = tmp_path / "exp"
    d.mkdir()
    pos, adj = [], []
    for frame in (1, 2):
        for k in range(9):
            pos.append(f"{frame},{k + 1},{100 * (k % 3) + frame},{100 * (k // 3)},50,0")
        for k in range(9):
            if k % 3 < 2:
                adj.append(f"{frame},{k + 1},{k + 2},0.01,0.5")
                adj.append(f"{frame},{k + 2},{k + 1},-0.01,0.5")
            if k < 6:
                adj.append(f"{frame},{k + 1},{k + 4},0.02,0.7")
    (d / "particle_positions.txt").write_text("\n".join(pos) + "\n")
    (d / "Adjacency_list.txt").write_text("\n".join(adj) + "\n")
    (d / "params.csv").write_text("datatype, experiment_square,\npixel_convert,0.001,# m/px\n")
    return d


def test_prajima_intact(prajima):
    net = read_rigidlibrary(prajima)
    assert net.n_particles == 9 and net.n_contacts == 12
    np.testing.assert_allclose(net.radii, 0.05)
    np.testing.assert_allclose(net.positions[1], [0.102, 0.0])


@pytest.mark.parametrize("name", ["particle_positions.txt", "Adjacency_list.txt"])
def test_prajima_cut(prajima, name):
    target = prajima / name
    data = target.read_bytes()
    intact = read_rigidlibrary(prajima)
    for k, at_line in cut_offsets(data):
        target.write_bytes(data[:k])
        kind, value = outcome(lambda: read_rigidlibrary(prajima), target,
                              prajima / "Adjacency_list.txt")
        if not at_line:
            assert kind == "error" and "cut off" in value, (k, value)
        elif kind == "result" and name == "Adjacency_list.txt" and \
                data[:k].count(b"\n2,") == data.count(b"\n2,"):
            assert _pairs_of(value) == _pairs_of(intact)
        elif kind == "result":
            # fewer rows of the last frame, or only the first frame left: its own network
            assert value.n_particles in (9,) and value.n_contacts <= 12


@pytest.mark.parametrize("name, row, column, text, message", [
    ("particle_positions.txt", 3, 2, "abc", "column 'x' has a missing or non-numeric value "
                                            "('abc') in data row 3"),
    ("particle_positions.txt", 3, 1, "3.5", "column 'id' must hold integer ids, found '3.5'"),
    ("Adjacency_list.txt", 5, 1, "1e20", "column 'i' must hold integer ids, found '1e20' in "
                                         "data row 5"),
    ("Adjacency_list.txt", 5, 2, "nan", "column 'j' has a missing or non-numeric value "
                                        "('nan') in data row 5"),
    ("Adjacency_list.txt", 16, 2, str(2**70), "beyond the 64-bit range"),
])
def test_prajima_wrong_types(prajima, name, row, column, text, message):
    target = prajima / name
    lines = target.read_text().splitlines()
    fields = lines[row - 1].split(",")
    fields[column] = text
    lines[row - 1] = ",".join(fields)
    target.write_text("\n".join(lines) + "\n")
    with pytest.raises(InputError, match=re.escape(message)) as info:
        read_rigidlibrary(prajima)
    assert str(info.value).startswith(str(target))


@pytest.mark.parametrize("content, message", [
    (b"pixel_convert,abc,\n", "'pixel_convert' is 'abc', not a finite number"),
    (b"pixel_convert,-1,\n", "'pixel_convert' is -1, but it must be positive"),
    (b"pixel_convert,0.00\xff27,\n", "it is not UTF-8 text"),
    (b"pixel_convert,0.00", "does not end with a line break"),
])
def test_prajima_bad_params_named(prajima, content, message):
    (prajima / "params.csv").write_bytes(content)
    with pytest.raises(InputError, match=re.escape(message)) as info:
        read_rigidlibrary(prajima)
    assert str(info.value).startswith(str(prajima / "params.csv"))


@pytest.fixture
def datasim(tmp_path):
    """A sheared-simulation folder: a 4 x 4 square lattice in a periodic 4 x 4 cell."""
    d = tmp_path / "sim"
    d.mkdir()
    n = 4
    pos = [f"{i + 0.5:.6f} {j + 0.5:.6f} 0 0 0 0 4" for j in range(n) for i in range(n)]
    con = []
    for j in range(n):
        for i in range(n):
            k = j * n + i
            con.append(f"{k} {j * n + (i + 1) % n} 1.000000 0.000000 0 1.5 0.1")
            con.append(f"{k} {((j + 1) % n) * n + i} 0.000000 1.000000 0 2.5 0.2")
    (d / "PosVel0.dat").write_text("\n".join(pos) + "\n")
    (d / "Contact0.dat").write_text("\n".join(con) + "\n")
    (d / "Parameters_final.dat").write_text("boxVec1x 4\nboxVec2y 4\nradius 0.5\n"
                                            "BCtype LeesEdwards\n")
    return d


def test_datasim_intact(datasim):
    net = read_rigidlibrary(datasim)
    assert net.n_particles == 16 and net.n_contacts == 32
    assert net.cell.tolist() == [4.0, 4.0]


def test_datasim_cut(datasim):
    target = datasim / "Contact0.dat"
    data = target.read_bytes()
    intact = read_rigidlibrary(datasim)
    for k, at_line in cut_offsets(data):
        target.write_bytes(data[:k])
        kind, value = outcome(lambda: read_rigidlibrary(datasim), target)
        if at_line:
            assert kind == "result", (k, value)
            rows = data[:k].count(b"\n")
            assert _pairs_of(value) == _pairs_of(intact) - set() if rows == 32 else \
                len(value.contacts) == rows
        else:
            assert kind == "error" and "cut off" in value


@pytest.mark.parametrize("name, row, column, text, message", [
    ("PosVel0.dat", 2, 0, "abc", "column '0' has a missing or non-numeric value ('abc') in "
                                 "data row 2"),
    ("Contact0.dat", 3, 0, "2.5", "column '0' must hold integer ids, found '2.5' in data "
                                  "row 3"),
    ("Contact0.dat", 3, 1, "1e20", "column '1' must hold integer ids, found '1e20'"),
    ("Contact0.dat", 3, 1, "nan", "column '1' has a missing or non-numeric value ('nan')"),
    ("Parameters_final.dat", 1, 1, "four", "'boxVec1x' is 'four', not a finite number"),
])
def test_datasim_wrong_types(datasim, name, row, column, text, message):
    target = datasim / name
    lines = target.read_text().splitlines()
    fields = lines[row - 1].split()
    fields[column] = text
    lines[row - 1] = " ".join(fields)
    target.write_text("\n".join(lines) + "\n")
    with pytest.raises(InputError, match=re.escape(message)) as info:
        read_rigidlibrary(datasim)
    assert str(info.value).startswith(str(target))


def test_datasim_parameters_not_utf8(datasim):
    (datasim / "Parameters_final.dat").write_bytes(b"boxVec1x 4\xe9\nboxVec2y 4\n")
    with pytest.raises(InputError, match=r"Parameters_final.dat: is not a RigidLibrary "
                                         r"parameter file: it is not UTF-8"):
        read_rigidlibrary(datasim)


# -- snapshots -----------------------------------------------------------------------------

@pytest.fixture
def snapshot(tmp_path):
    path = tmp_path / "00001.npz"
    np.savez(path, position=np.array([[0, 0], [1, 0], [0.5, 0.8], [1.5, 0.8]]),
             radius=np.full(4, 0.5), contacts=np.array([[0, 1], [1, 2], [2, 0], [1, 3],
                                                         [3, 2]]),
             normal_force=np.ones(5), axial_strain=0.01, q=1234.0)
    return path


def test_snapshot_cut_closes_the_file(snapshot):
    """A refused snapshot leaves no open file behind (warnings are errors in the tests)."""
    data = snapshot.read_bytes()
    snapshot.write_bytes(data[: len(data) // 2])
    import gc

    with pytest.raises(InputError):
        read_snapshot(snapshot)
    gc.collect()


def test_snapshot_cut_and_flipped(snapshot):
    data = snapshot.read_bytes()
    intact = read_snapshot(snapshot)
    cuts = [1, 10, 100, len(data) // 3, len(data) // 2, len(data) - 100, len(data) - 22,
            len(data) - 1]
    for k in cuts:
        snapshot.write_bytes(data[:k])
        kind, value = outcome(lambda: read_snapshot(snapshot), snapshot)
        assert kind == "error", k
    for byte, bit in flip_positions(data, n=60):
        snapshot.write_bytes(flipped(data, byte, bit))
        kind, value = outcome(lambda: read_snapshot(snapshot), snapshot)
        if kind == "result":
            # only bits outside the arrays' bytes (zip timestamps, attributes) can go
            # unnoticed, and they change nothing
            assert np.array_equal(value.positions, intact.positions)
            assert np.array_equal(value.contacts, intact.contacts)
            assert value.meta == intact.meta


def test_snapshot_wrong_types(snapshot, tmp_path):
    np.savez(snapshot, position=np.zeros((2, 2)), radius=np.ones(2),
             contacts=np.array([[0.0, 1.0]]))
    with pytest.raises(InputError, match="'contacts' must be integer"):
        read_snapshot(snapshot)
    with zipfile.ZipFile(snapshot, "w") as z:
        z.writestr("position.npy", b"not an array")
    kind, _ = outcome(lambda: read_snapshot(snapshot), snapshot)
    assert kind == "error"


# -- the statistics' index table -------------------------------------------------------------

def _index_csv(path, n=12):
    rng = np.random.default_rng(3)
    head = "snapshot,method,omega_3,omega_4,omega_5,omega_6+,A_3,A_4,A_5,A_6+,axial_strain,q"
    rows = []
    for k in range(n):
        w = rng.dirichlet(np.ones(4))
        a = rng.dirichlet(np.ones(4))
        for method in ("graph", "image"):
            vals = ",".join(f"{v:.6f}" for v in np.concatenate([w, a]))
            rows.append(f"{k},{method},{vals},{k / 1000:.4f},{1000 + k}")
    path.write_text(head + "\n" + "\n".join(rows) + "\n")
    return path


def reference_index_table(data, method):
    """The table as an independent CSV reading of the bytes gives it, or None if invalid."""
    import pandas as pd

    try:
        if not data.endswith(b"\n"):
            return None
        text = data.decode("utf-8")
        if "\x00" in text:
            return None
        recs = [r for r in csv.reader(io.StringIO(text)) if any(f.strip() for f in r)]
        head = [h.strip() for h in recs[0]]
        if any(len(r) > len(head) for r in recs[1:]) or len(set(head)) != len(head):
            return None
        frame = pd.DataFrame([r + [None] * (len(head) - len(r)) for r in recs[1:]],
                             columns=head)
        return index_table_from_frame(frame, source="ref", method=method)
    except (InputError, UnicodeDecodeError, IndexError, ValueError):
        return None


def test_index_table_cut_and_flipped(tmp_path):
    path = _index_csv(tmp_path / "indexes.csv")
    data = path.read_bytes()
    for k, at_line in cut_offsets(data):
        path.write_bytes(data[:k])
        kind, value = outcome(lambda: read_index_table(path, method="graph"), path)
        ref = reference_index_table(path.read_bytes(), "graph")
        if kind == "result":
            assert ref is not None
            np.testing.assert_array_equal(value.indexes.to_numpy(), ref.indexes.to_numpy())
        if not at_line:
            assert kind == "error" and "cut off" in value
    for byte, bit in flip_positions(data, n=80):
        path.write_bytes(flipped(data, byte, bit))
        kind, value = outcome(lambda: read_index_table(path, method="graph"), path)
        if kind == "result":
            ref = reference_index_table(path.read_bytes(), "graph")
            assert ref is not None, (byte, bit)
            np.testing.assert_allclose(value.indexes.to_numpy(), ref.indexes.to_numpy(),
                                       rtol=1e-15, atol=0)
            np.testing.assert_allclose(value.macro.to_numpy(), ref.macro.to_numpy(),
                                       rtol=1e-15, atol=0)


def test_index_table_rows_named_as_in_the_file(tmp_path):
    """After the method filter, messages name the file's rows and say which rows counted."""
    path = _index_csv(tmp_path / "indexes.csv")
    lines = path.read_text().splitlines()
    fields = lines[6].split(",")  # graph and image rows alternate: data row 6 is image
    assert fields[1] == "image"
    fields = lines[5].split(",")
    assert fields[1] == "graph"
    fields[4] = "abc"
    lines[5] = ",".join(fields)
    path.write_text("\n".join(lines) + "\n")
    with pytest.raises(InputError, match=r"non-numeric value 'abc' in data row 5$"):
        read_index_table(path, method="graph")
    table = read_index_table(_index_csv(tmp_path / "small.csv", n=5), method="graph")
    assert table.source == f"{tmp_path / 'small.csv'} (5 rows of method 'graph')"
    from mesoloop.stats import analyse_table

    with pytest.raises(InputError, match=r"small.csv \(5 rows of method 'graph'\): has 5 rows"):
        analyse_table(table)


def test_index_table_empty_and_garbage(tmp_path):
    path = tmp_path / "t.csv"
    path.write_bytes(b"")
    with pytest.raises(InputError, match="file is empty"):
        read_index_table(path)
    path.write_bytes(b"omega_3," * (1 << 21) + b"\n")
    t0 = time.perf_counter()
    with pytest.raises(InputError, match="line 1 is longer than"):
        read_index_table(path)
    assert time.perf_counter() - t0 < 10

"""The format registry: one network written in every format gives the same network.

The writers here follow each producer's documentation of its files (LAMMPS ``dump custom``
and ``dump local``; LIGGGHTS ``compute pair/gran/local pos id force delta``; MercuryDPM's
2D ``.data`` and ``.fstat``; PeGS2's ``particle_positions.txt`` and ``Adjacency_list.txt``;
what ``docs/yade_export.py`` writes), not the readers' code. The real files of
``shared/data/realdata`` give the counts of its README.
"""

import numpy as np
import pytest

from mesoloop.errors import InputError
from mesoloop.network import ContactNetwork, find_loops, read_csv_network
from mesoloop.network.formats import (
    FORMATS,
    iter_frames,
    list_frames,
    parse_options,
    read_frame,
)
from mesoloop.rundir import write_snapshot

# -- a test network -------------------------------------------------------------------------


def make_network(seed=0, periodic=False, shift=0.0, drop=0.15):
    """A jittered triangular packing with some contacts removed (loops of every type).

    Returns ``(positions, radii, contacts (index pairs), fn, fs, cell)``.
    """
    rng = np.random.default_rng(seed)
    nx, ny, a = 8, 8, 1.0
    h = a * np.sqrt(3) / 2
    pos = np.array([(i * a + 0.5 * a * (j % 2), j * h) for j in range(ny) for i in range(nx)])
    cell = np.array([nx * a, ny * h]) if periodic else None
    if not periodic:
        pos = pos + rng.uniform(-0.04, 0.04, pos.shape)
    probe = ContactNetwork(pos, np.full(len(pos), 0.5), np.zeros((0, 2), int), cell=cell,
                           shear_shift=shift)
    ii, jj = np.triu_indices(len(pos), 1)
    d = probe.minimum_image(pos[jj] - pos[ii])
    near = np.hypot(d[:, 0], d[:, 1]) < 1.1 * a
    con = np.column_stack([ii[near], jj[near]])
    keep = rng.random(len(con)) > drop
    con = con[keep]
    rad = 0.5 * a * (1 + 0.01 * rng.random(len(pos)))
    fn = rng.uniform(0.1, 2.0, len(con))
    fs = rng.uniform(-0.5, 0.5, len(con))
    return pos, rad, con, fn, fs, cell


IDS_OFFSET = 7  # ids 7, 10, 13, ...: any distinct integers, not indices


def ids_of(n):
    return IDS_OFFSET + 3 * np.arange(n)


def g(v):
    """A number as C's %g prints it (6 significant digits), as LIGGGHTS writes."""
    return f"{v:g}"


def r(v):
    return repr(float(v))


# -- writers ----------------------------------------------------------------------------


def write_csv(tmp, net, name="net"):
    pos, rad, con, fn, fs, _ = net
    ids = ids_of(len(pos))
    p = tmp / f"{name}_particles.csv"
    c = tmp / f"{name}_contacts.csv"
    p.write_text("id,x,y,radius\n" + "".join(f"{ids[k]},{r(x)},{r(y)},{r(rr)}\n"
                 for k, ((x, y), rr) in enumerate(zip(pos, rad))))
    rows = [f"{ids[i]},{ids[j]},{r(a)},{r(b)}\n" for (i, j), a, b in zip(con, fn, fs)]
    rows.append(f"{ids[0]},-1,1.0,0.0\n")  # a wall contact
    c.write_text("i,j,normal_force,shear_force\n" + "".join(rows))
    return p, c


def _box_lines(lo, hi, flags="ff ff pp", tilt=None):
    lo, hi = [float(v) for v in lo], [float(v) for v in hi]
    if tilt is None:
        return [f"ITEM: BOX BOUNDS {flags}", f"{lo[0]!r} {hi[0]!r}", f"{lo[1]!r} {hi[1]!r}",
                "-0.5 0.5"]
    # triclinic: xlo_bound xhi_bound xy / ylo_bound yhi_bound xz / zlo zhi yz, bounds
    # widened by the tilt (LAMMPS's "dump" documentation)
    xlb = lo[0] + min(0.0, tilt)
    xhb = hi[0] + max(0.0, tilt)
    return [f"ITEM: BOX BOUNDS xy xz yz {flags}", f"{xlb!r} {xhb!r} {float(tilt)!r}",
            f"{lo[1]!r} {hi[1]!r} 0.0", "-0.5 0.5 0.0"]


def lammps_atoms_frame(net, step, flags="ff ff pp", tilt=None, time=None, wrap=None):
    pos, rad, *_ = net
    ids = ids_of(len(pos))
    lo = pos.min(axis=0) - 1
    hi = pos.max(axis=0) + 1
    if wrap is not None:
        lo, hi = np.zeros(2), wrap
    out = [] if time is None else ["ITEM: TIME", repr(float(time))]
    out += ["ITEM: TIMESTEP", str(step), "ITEM: NUMBER OF ATOMS", str(len(pos))]
    out += _box_lines(lo, hi, flags, tilt)
    out.append("ITEM: ATOMS id type x y z radius")
    out += [f"{ids[k]} 1 {r(x)} {r(y)} 0.0 {r(rr)}" for k, ((x, y), rr) in
            enumerate(zip(pos, rad))]
    return out


def lammps_pairs_frame(net, step, flags="ff ff pp", tilt=None, time=None, wrap=None):
    pos, _, con, fn, *_ = net
    ids = ids_of(len(pos))
    lo, hi = (pos.min(axis=0) - 1, pos.max(axis=0) + 1) if wrap is None else (np.zeros(2),
                                                                              wrap)
    out = [] if time is None else ["ITEM: TIME", repr(float(time))]
    out += ["ITEM: TIMESTEP", str(step), "ITEM: NUMBER OF ENTRIES", str(len(con))]
    out += _box_lines(lo, hi, flags, tilt)
    # compute 1 property/local patom1 patom2; compute 2 pair/local force
    out.append("ITEM: ENTRIES index c_1[1] c_1[2] c_2 ")
    out += [f"{k + 1} {ids[i]} {ids[j]} {r(f)} " for k, ((i, j), f) in
            enumerate(zip(con, fn))]
    return out


def write_lammps(tmp, net, name="lmp", **kw):
    a = tmp / f"{name}.atoms"
    p = tmp / f"{name}.pairs"
    a.write_text("\n".join(lammps_atoms_frame(net, 1000, **kw)) + "\n")
    p.write_text("\n".join(lammps_pairs_frame(net, 1000, **kw)) + "\n")
    return a, p


def liggghts_frames(net, step, box):
    """Atoms dump and pair/gran/local dump (keywords pos id force delta, 13 columns), in
    the real data's layout: trailing blanks, %g numbers, ids printed as floats, j's owned
    position (not its image), the periodic flag where the pair crosses the box."""
    pos, rad, con, fn, fs, cell = net
    ids = ids_of(len(pos))
    head = lambda what, n: ["ITEM: TIMESTEP", str(step), f"ITEM: NUMBER OF {what}", str(n),
                            "ITEM: BOX BOUNDS pp pp pp", f"0 {g(box[0])}", f"0 {g(box[1])}",
                            "0 0.0055"]
    atoms = head("ATOMS", len(pos)) + [
        "ITEM: ATOMS id type x y z ix iy iz vx vy vz fx fy fz omegax omegay omegaz radius "]
    atoms += [f"{ids[k]} 1 {r(x)} {r(y)} 0.00275 0 0 0 0 0 0 0 0 0 0 0 0 {r(rr)} "
              for k, ((x, y), rr) in enumerate(zip(pos, rad))]
    pairs = head("ENTRIES", len(con)) + [
        "ITEM: ENTRIES " + " ".join(f"c_3[{k}]" for k in range(1, 14)) + " "]
    for (i, j), a, b in zip(con, fn, fs):
        d = pos[j] - pos[i]
        dm = d - np.round(d / cell) * cell
        flag = int(np.any(np.abs(dm - d) > 1e-9))
        n = dm / np.hypot(*dm)
        t = np.array([-n[1], n[0]])
        f = -a * n + b * t  # force on i: fn pushes i away from j, fs along t
        delta = rad[i] + rad[j] - np.hypot(*dm)
        pairs.append(f"{r(pos[i][0])} {r(pos[i][1])} 0.00275 {r(pos[j][0])} "
                     f"{r(pos[j][1])} 0.00275 {g(float(ids[i]))} {g(float(ids[j]))} {flag} "
                     f"{r(f[0])} {r(f[1])} 0 {r(delta)} ")
    return atoms, pairs


def write_liggghts(tmp, net, step=1000, name="lig"):
    atoms, pairs = liggghts_frames(net, step, net[5])
    a = tmp / f"compress{step}.liggghts"
    p = tmp / f"pair{step}.txt"
    a.write_text("\n".join(atoms) + "\n")
    p.write_text("\n".join(pairs) + "\n")
    return a, p


def write_mercury(tmp, net, name="md"):
    """2D .data (header N t xmin ymin xmax ymax; rows x y vx vy r theta omega_z info) with
    an empty first frame, and .fstat (3 '#' lines per frame; rows t i j cx cy cz delta
    deltat fn ft nx ny nz tx ty tz, every particle pair twice with opposite normals, walls
    as negative partner ids)."""
    pos, rad, con, fn, fs, _ = net
    data = tmp / f"{name}.data"
    fstat = tmp / f"{name}.fstat"
    lines = ["0 0 0 0 10 10 "]
    lines.append(f"{len(pos)} 0.5 0 0 10 10 ")
    lines += [f"{r(x)} {r(y)} 0 0 {r(rr)} 0 0 0" for (x, y), rr in zip(pos, rad)]
    data.write_text("\n".join(lines) + "\n")
    rows = ["# 0 1", "# 0 0 0 10 10 0", "# 0.5 0.5 0 0 0 0"]
    rows += ["# 0.5 1", "# 0 0 0 10 10 0", "# 0.5 0.5 0 0 0 0"]
    for (i, j), a, b in zip(con, fn, fs):
        d = pos[j] - pos[i]
        nij = -d / np.hypot(*d)  # the normal of row (i, j) points from j to i
        for p, q, nrm in ((i, j, nij), (j, i, -nij)):
            # force on p = fn n + ft t (n of the row, from q to p); the shear of q on p
            # along t' = (-n'_y, n'_x), n' = -n from p to q, is b (Newton's third law
            # makes it the same number from either side)
            tvec = np.array([nrm[1], -nrm[0]]) * np.sign(b)
            c = pos[p] - nrm * rad[p]
            rows.append(f"0.5 {p} {q} {r(c[0])} {r(c[1])} 0 0.001 0 {r(a)} {r(abs(b))} "
                        f"{r(nrm[0])} {r(nrm[1])} 0 {r(tvec[0])} {r(tvec[1])} 0")
    rows.append("0.5 0 -1 0 0 0 0.001 0 1.0 0 0 -1 0 0 0 0")  # a wall contact
    fstat.write_text("\n".join(rows) + "\n")
    return data, fstat


def write_pegs(tmp, net, frames=(1,), name="pegs"):
    """frame,id,x,y,r,edge (pixels, image rows growing downwards) and frame,id1,id2,T,N:
    each pair from both sides, a wall as id2 = -1."""
    pos, rad, con, fn, fs, _ = net
    ids = ids_of(len(pos))
    folder = tmp / name
    folder.mkdir()
    prow, arow = [], []
    for f in frames:
        prow += [f"{f},{ids[k]},{r(x)},{r(-y)},{r(rr)},0" for k, ((x, y), rr) in
                 enumerate(zip(pos, rad))]
        for (i, j), a, b in zip(con, fn, fs):
            arow.append(f"{f},{ids[i]},{ids[j]},{r(b)},{r(a)}")
            arow.append(f"{f},{ids[j]},{ids[i]},{r(b)},{r(a)}")
        arow.append(f"{f},{ids[0]},-1,0.0,1.0")
    (folder / "particle_positions.txt").write_text("\n".join(prow) + "\n")
    (folder / "Adjacency_list.txt").write_text("\n".join(arow) + "\n")
    return folder


def write_yade(tmp, net, iters=(2000,)):
    pos, rad, con, fn, fs, _ = net
    ids = ids_of(len(pos))
    folder = tmp / "yade"
    folder.mkdir()
    p = ["iter,id,x,y,radius"]
    c = ["iter,id1,id2,fn,fs"]
    for it in iters:
        p += [f"{it},{ids[k]},{r(x)},{r(y)},{r(rr)}" for k, ((x, y), rr) in
              enumerate(zip(pos, rad))]
        c += [f"{it},{ids[i]},{ids[j]},{r(a)},{r(b)}" for (i, j), a, b in zip(con, fn, fs)]
        c.append(f"{it},{ids[1]},-1,1.0,0.0")
    (folder / "yade_particles.csv").write_text("\n".join(p) + "\n")
    (folder / "yade_contacts.csv").write_text("\n".join(c) + "\n")
    return folder


def write_rigidlibrary(tmp, net):
    """RigidLibrary's experiment folder: the same PeGS-derived files, last frame read,
    pixel coordinates kept as they are (RigidLibrary's own reading)."""
    pos, rad, con, fn, fs, _ = net
    ids = ids_of(len(pos))
    folder = tmp / "rl"
    folder.mkdir()
    (folder / "particle_positions.txt").write_text("".join(
        f"1,{ids[k]},{r(x)},{r(y)},{r(rr)},0\n" for k, ((x, y), rr) in enumerate(zip(pos, rad))))
    (folder / "Adjacency_list.txt").write_text("".join(
        f"1,{ids[i]},{ids[j]},{r(b)},{r(a)}\n" for (i, j), a, b in zip(con, fn, fs)))
    return folder


def write_npz(tmp, net):
    pos, rad, con, fn, fs, _ = net
    path = tmp / "00000.npz"
    write_snapshot(path, {"position": pos, "radius": rad, "contacts": np.sort(con, axis=1),
                          "normal_force": fn, "shear_force": fs, "step": np.int64(5)})
    return path


# -- comparison -------------------------------------------------------------------------


def pairs_of(net):
    return {tuple(sorted(p)) for p in net.contacts.tolist()}


def loop_signature(net):
    loops = find_loops(net)
    return sorted(loops.sides.tolist()), float(loops.area.sum()), len(loops)


def forces_by_pair(net):
    out = {}
    shear = net.shear_force if net.shear_force is not None else np.zeros(net.n_contacts)
    for (i, j), a, b in zip(net.contacts.tolist(), net.normal_force, shear):
        out[tuple(sorted((i, j)))] = (a, b)
    return out


def assert_same(got, ref, *, flip_y=False, ids=True, shear=True, normal=True):
    pos = got.positions.copy()
    if flip_y:
        pos[:, 1] = -pos[:, 1]
    np.testing.assert_allclose(pos, ref.positions, rtol=0, atol=1e-12)
    np.testing.assert_allclose(got.radii, ref.radii, rtol=0, atol=1e-12)
    if ids:
        np.testing.assert_array_equal(got.ids, ref.ids)
    assert pairs_of(got) == pairs_of(ref)
    gs, ga, gn = loop_signature(got)
    rs, ra, rn = loop_signature(ref)
    assert (gs, gn) == (rs, rn)
    assert ga == pytest.approx(ra, rel=1e-12)
    if normal:
        fg, fr = forces_by_pair(got), forces_by_pair(ref)
        for key, (a, b) in fr.items():
            assert fg[key][0] == pytest.approx(a, rel=1e-9, abs=1e-12)
            if shear:
                assert fg[key][1] == pytest.approx(b, rel=1e-9, abs=1e-12)


@pytest.fixture
def net():
    return make_network(seed=3)


@pytest.fixture
def ref(tmp_path, net):
    p, c = write_csv(tmp_path, net, "ref")
    out = read_frame("csv", [p, c])
    assert out.n_wall_contacts == 1
    return out


def test_registry_names_every_format():
    assert list(FORMATS) == ["csv", "lammps", "liggghts", "mercurydpm", "pegs", "yade",
                             "rigidlibrary", "snapshot"]
    for form in FORMATS.values():
        assert form.inputs and form.doc


def test_csv_path_is_read_csv_network(tmp_path, net, ref):
    p, c = write_csv(tmp_path, net, "again")
    assert_same(read_csv_network(p, c), ref)
    assert len(find_loops(ref)) > 20
    assert set(find_loops(ref).sides.tolist()) >= {3, 4, 5}


def test_lammps(tmp_path, net, ref):
    a, p = write_lammps(tmp_path, net)
    got = read_frame("lammps", [a, p], force_column="c_2")
    assert_same(got, ref, shear=False)
    assert got.meta["step"] == 1000 and got.cell is None


def test_liggghts(tmp_path, ref):
    # the same packing, but in a periodic box large enough that nothing wraps
    net = make_network(seed=3)
    net = (*net[:5], np.array([30.0, 30.0]))
    pos = net[0] + 5.0
    net = (pos, *net[1:])
    a, p = write_liggghts(tmp_path, net)
    got = read_frame("liggghts", [a, p])
    ref_shifted = ContactNetwork(ref.positions + 5.0, ref.radii, ref.contacts, ids=ref.ids,
                                 normal_force=ref.normal_force, shear_force=ref.shear_force)
    assert_same(got, ref_shifted)
    np.testing.assert_allclose(got.cell, [30.0, 30.0])


def test_mercurydpm(tmp_path, net, ref):
    d, f = write_mercury(tmp_path, net)
    frames = list_frames("mercurydpm", [d, f])
    assert [(fr.step, fr.time) for fr in frames] == [(0, 0.0), (1, 0.5)]
    got = read_frame("mercurydpm", [d, f])
    assert got.n_wall_contacts == 1 and got.n_merged_contacts == ref.n_contacts
    assert_same(got, ref, ids=False)
    np.testing.assert_array_equal(got.ids, np.arange(ref.n_particles))
    empty = read_frame("mercurydpm", [d, f], frame=0)  # matched to the empty .data frame
    assert empty.n_particles == 0 and empty.n_contacts == 0


def test_pegs_flips_image_rows(tmp_path, net, ref):
    folder = write_pegs(tmp_path, net, frames=(1, 2))
    assert [fr.step for fr in list_frames("pegs", [folder])] == [1, 2]
    got = read_frame("pegs", [folder / "particle_positions.txt",
                              folder / "Adjacency_list.txt"], step=2)
    # the writer put each disk at image row -y (rows grow downwards); y = -row gives back
    # the y-up frame
    assert_same(got, ref)
    assert got.n_wall_contacts == 1 and got.n_merged_contacts == ref.n_contacts
    scaled = read_frame("pegs", [folder], scale=0.001)
    np.testing.assert_allclose(scaled.radii, 0.001 * ref.radii)


def test_yade(tmp_path, net, ref):
    folder = write_yade(tmp_path, net, iters=(1000, 2000))
    got = read_frame("yade", [folder], step=1000)
    assert_same(got, ref)
    assert got.meta["step"] == 1000 and got.n_wall_contacts == 1


def test_rigidlibrary_and_snapshot(tmp_path, net, ref):
    got = read_frame("rigidlibrary", [write_rigidlibrary(tmp_path, net)])
    assert_same(got, ref)
    snap = read_frame("snapshot", [write_npz(tmp_path, net)])
    assert_same(snap, ref, ids=False)
    assert snap.meta["step"] == 5


@pytest.mark.parametrize("shift", [0.0, 2.0])
def test_periodic_and_lees_edwards_through_the_dumps(tmp_path, shift):
    net = make_network(seed=5, periodic=True, shift=shift, drop=0.1)
    pos, rad, con, _, _, cell = net
    ref = ContactNetwork(pos, rad, con, cell=cell, shear_shift=shift, ids=ids_of(len(pos)))
    tilt = shift if shift else None
    a, p = write_lammps(tmp_path, net, flags="pp pp pp", tilt=tilt, wrap=cell)
    got = read_frame("lammps", [a, p])
    np.testing.assert_allclose(got.cell, cell)
    assert got.shear_shift == pytest.approx(shift)
    assert pairs_of(got) == pairs_of(ref)
    assert loop_signature(got)[::2] == loop_signature(ref)[::2]
    # on the torus the loops tile the cell
    assert loop_signature(got)[1] == pytest.approx(cell[0] * cell[1], rel=1e-9)
    if not shift:
        b, q = write_liggghts(tmp_path, net)
        lig = read_frame("liggghts", [b, q])
        assert pairs_of(lig) == pairs_of(ref)
        assert loop_signature(lig)[::2] == loop_signature(ref)[::2]
        # the flag column says which pairs cross the box; they are the ones whose
        # minimum image is not the raw separation
        d = pos[con[:, 1]] - pos[con[:, 0]]
        assert int((np.abs(ref.branch_vectors - d).max(axis=1) > 1e-9).sum()) > 0


def test_lammps_periodic_in_x_only_is_a_cylinder(tmp_path):
    net = make_network(seed=5, periodic=True, drop=0.1)
    pos, rad, con, fn, fs, cell = net
    # keep only the contacts that do not cross the top/bottom boundary
    d = pos[con[:, 1]] - pos[con[:, 0]]
    keep = np.abs(d[:, 1]) < cell[1] / 2
    net = (pos, rad, con[keep], fn[keep], fs[keep], cell)
    a, p = write_lammps(tmp_path, net, flags="pp fm pp", wrap=cell)
    got = read_frame("lammps", [a, p])
    assert got.cell[0] == pytest.approx(cell[0]) and got.cell[1] > 2 * cell[1]
    loops = find_loops(got)
    assert loops.n_noncontractible == 2  # the walks along the top and bottom rows
    np.testing.assert_allclose(np.hypot(*got.branch_vectors.T).max(), 1.1, atol=0.1)


def multi_frame_dump(tmp_path, time_first):
    net = make_network(seed=3)
    lines_a, lines_p = [], []
    for k, step in enumerate((0, 100, 200)):
        sub = (net[0], net[1], net[2][: 30 + 10 * k], net[3][: 30 + 10 * k], net[4], None)
        # dump_modify time yes: LAMMPS writes ITEM: TIME before ITEM: TIMESTEP
        lines_a += lammps_atoms_frame(sub, step, time=0.5 * k if time_first else None)
        lines_p += lammps_pairs_frame(sub, step, time=0.5 * k if time_first else None)
    a, p = tmp_path / "multi.atoms", tmp_path / "multi.pairs"
    a.write_text("\n".join(lines_a) + "\n")
    p.write_text("\n".join(lines_p) + "\n")
    return a, p


def test_frame_and_step_selection(tmp_path):
    a, p = multi_frame_dump(tmp_path, time_first=False)
    frames = list_frames("lammps", [a, p])
    assert [f.step for f in frames] == [0, 100, 200]
    assert read_frame("lammps", [a, p]).n_contacts == 50
    assert read_frame("lammps", [a, p], frame=0).n_contacts == 30
    assert read_frame("lammps", [a, p], step=100).n_contacts == 40
    with pytest.raises(InputError, match=r"no frame at step 150 \(steps present: 0, 100, 200\)"):
        read_frame("lammps", [a, p], step=150)
    with pytest.raises(InputError, match="not both"):
        read_frame("lammps", [a, p], frame=1, step=100)
    with pytest.raises(InputError, match="frame 3 does not exist"):
        read_frame("lammps", [a, p], frame=3)


def test_lammps_dump_with_time(tmp_path):
    a, p = multi_frame_dump(tmp_path, time_first=True)
    frames = list_frames("lammps", [a, p])
    assert [(f.step, f.time) for f in frames] == [(0, 0.0), (100, 0.5), (200, 1.0)]
    assert read_frame("lammps", [a, p], step=100).meta["time"] == 0.5


def test_glob_of_one_file_per_frame_in_natural_order(tmp_path):
    net = make_network(seed=3, periodic=True)
    for step in (500, 1000, 1500):
        write_liggghts(tmp_path, net, step=step)
    inputs = [tmp_path / "compress*.liggghts", tmp_path / "pair*.txt"]
    assert [f.step for f in list_frames("liggghts", inputs)] == [500, 1000, 1500]
    for fr, got in iter_frames("liggghts", inputs):
        one = read_frame("liggghts", inputs, step=fr.step)
        assert got.meta == one.meta and pairs_of(got) == pairs_of(one)


def test_parse_options():
    assert parse_options("csv", ["cell=2,3.5", "shear_shift=0.5"]) == {
        "cell": (2.0, 3.5), "shear_shift": 0.5}
    assert parse_options("liggghts", ["layout=pos id force delta"]) == {
        "layout": "pos id force delta"}
    assert parse_options("lammps", ["pair_columns=c_1[1],c_1[2]"]) == {
        "pair_columns": ("c_1[1]", "c_1[2]")}
    with pytest.raises(InputError, match="no option 'scale'"):
        parse_options("yade", ["scale=2"])
    with pytest.raises(InputError, match="needs numbers"):
        parse_options("pegs", ["scale=big"])


# -- malformed input: one sentence naming the file --------------------------------------


def _one_sentence(exc, path):
    text = str(exc.value)
    assert str(path) in text
    assert "\n" not in text


def test_malformed_liggghts(tmp_path):
    net = make_network(seed=3, periodic=True)
    a, p = write_liggghts(tmp_path, net)
    lines = p.read_text().split("\n")
    f = lines[9].split(" ")
    bad = [" ".join(f[:6] + ["7.5"] + f[7:]),              # id as a float
           " ".join(f[:8] + ["2"] + f[9:]),                # periodic flag not 0/1
           " ".join(f[:11])]                               # a short row
    for k, row in enumerate(bad):
        q = tmp_path / f"bad{k}.txt"
        q.write_text("\n".join(lines[:9] + [row] + lines[10:]))
        with pytest.raises(InputError) as exc:
            read_frame("liggghts", [a, q])
        _one_sentence(exc, q)
    with pytest.raises(InputError, match="needs 18") as exc:
        read_frame("liggghts", [a, p], layout="pos vel id force")
    with pytest.raises(InputError, match="not a keyword"):
        read_frame("liggghts", [a, p], layout="pos id force colour")
    ap = tmp_path / "open.atoms"
    ap.write_text(a.read_text().replace("BOX BOUNDS pp pp pp", "BOX BOUNDS ff ff pp"))
    with pytest.raises(InputError, match="not periodic") as exc:
        read_frame("liggghts", [ap, p])
    _one_sentence(exc, p)


def test_malformed_lammps(tmp_path, net):
    a, p = write_lammps(tmp_path, net)
    cut = tmp_path / "cut.pairs"
    cut.write_text("\n".join(p.read_text().split("\n")[:-5]) + "\n")
    with pytest.raises(InputError) as exc:
        read_frame("lammps", [a, cut])
    _one_sentence(exc, cut)
    other = tmp_path / "other.pairs"
    other.write_text(p.read_text().replace("TIMESTEP\n1000", "TIMESTEP\n999"))
    with pytest.raises(InputError, match="does not match") as exc:
        read_frame("lammps", [a, other])
    _one_sentence(exc, other)


def test_malformed_mercurydpm(tmp_path, net):
    d, f = write_mercury(tmp_path, net)
    lines = d.read_text().split("\n")
    bad = tmp_path / "bad.data"
    bad.write_text("\n".join(lines[:1] + ["65 0.5 0 0 10 10 "] + lines[2:]))
    with pytest.raises(InputError, match="announces 65 particles") as exc:
        read_frame("mercurydpm", [bad, f])
    _one_sentence(exc, bad)
    rows = f.read_text().split("\n")
    badf = tmp_path / "bad.fstat"
    badf.write_text("\n".join(rows[:6] + [" ".join(rows[6].split()[:15])] + rows[7:]))
    with pytest.raises(InputError, match="has 15 fields") as exc:
        read_frame("mercurydpm", [d, badf])
    _one_sentence(exc, badf)
    late = tmp_path / "late.fstat"
    late.write_text(f.read_text().replace("# 0.5 1", "# 0.7 1"))
    with pytest.raises(InputError, match="t = 0.7") as exc:
        read_frame("mercurydpm", [d, late])
    _one_sentence(exc, late)


def test_malformed_pegs_yade_csv_snapshot(tmp_path, net):
    folder = write_pegs(tmp_path, net)
    adj = folder / "Adjacency_list.txt"
    adj.write_text(adj.read_text().replace(f"1,{IDS_OFFSET},", f"1,{IDS_OFFSET}.5,", 1))
    with pytest.raises(InputError) as exc:
        read_frame("pegs", [folder])
    _one_sentence(exc, adj)
    yfolder = write_yade(tmp_path, net)
    yc = yfolder / "yade_contacts.csv"
    yc.write_text(yc.read_text().replace("iter,id1,id2,fn,fs", "iter,id1,id2,fn"))
    with pytest.raises(InputError, match="5 fields but the header has 4") as exc:
        read_frame("yade", [yfolder])
    _one_sentence(exc, yc)
    p, c = write_csv(tmp_path, net, "bad")
    c.write_text(c.read_text() + "7,99999,1,0\n")
    with pytest.raises(InputError, match="99999") as exc:
        read_frame("csv", [p, c])
    _one_sentence(exc, c)
    npz = tmp_path / "broken.npz"
    np.savez(npz, position=np.zeros((3, 2)))  # no radius, no contacts
    with pytest.raises(InputError, match="lacks radius") as exc:
        read_frame("snapshot", [npz])
    _one_sentence(exc, npz)


def test_registry_refusals(tmp_path):
    with pytest.raises(InputError, match="unknown format 'gromacs'"):
        read_frame("gromacs", ["a", "b"])
    with pytest.raises(InputError, match="takes 2 input"):
        read_frame("lammps", ["a"])
    with pytest.raises(InputError, match="no option 'layout'"):
        read_frame("lammps", ["a", "b"], layout="pos")
    with pytest.raises(InputError, match="matches no file"):
        read_frame("liggghts", [str(tmp_path / "x*.liggghts"), str(tmp_path / "p*.txt")])


# -- the real data's counts (shared/data/realdata/README.md) -----------------------------


@pytest.fixture
def real(shared_dir):
    return shared_dir / "data" / "realdata"


def test_real_liggghts_counts(real):
    base = real / "liggghts-compress2d"
    inputs = [base / "compress*.liggghts", base / "pair*.txt"]
    frames = list_frames("liggghts", inputs)
    assert [f.step for f in frames] == list(range(0, 4001, 500))
    counts, crossing = [], 0
    for f in frames:
        net = read_frame("liggghts", inputs, frame=f.index)
        assert net.n_particles == 415 and net.cell is not None
        counts.append(net.n_contacts)
        if net.n_contacts:
            assert (net.normal_force > 0).all()  # F.(xi - xj) > 0 on every row
            d = net.positions[net.contacts[:, 1]] - net.positions[net.contacts[:, 0]]
            crossing += int((np.abs(net.branch_vectors - d).max(axis=1) > 1e-12).sum())
    assert counts == [0, 56, 109, 166, 236, 295, 366, 446, 555]
    assert sum(counts) == 2229
    assert crossing == 13  # the rows with periodic flag 1
    last = read_frame("liggghts", inputs, step=4000)
    np.testing.assert_allclose(last.cell, [0.124059 - 0.022] * 2)


def test_real_lammps_counts(real):
    base = real / "lammps-uniaxial2d"
    inputs = [base / "visualize.du", base / "dump.neigh"]
    frames = list_frames("lammps", inputs)
    assert [f.step for f in frames] == [0, 1, 0] + list(range(10000, 100001, 10000))
    counts = [read_frame("lammps", inputs, frame=f.index).n_contacts for f in frames]
    assert counts == [2071, 2071, 2071, 1071, 711, 196, 153, 151, 78, 56, 16, 11, 6]
    with pytest.raises(InputError, match="step 0 is on 2 frames"):
        read_frame("lammps", inputs, step=0)
    hexa = read_frame("lammps", [real / "lammps-hex2d" / "visualize.du",
                                 real / "lammps-hex2d" / "dump.neigh"])
    assert (hexa.n_particles, hexa.n_contacts) == (3000, 9000)
    loops = find_loops(hexa)
    assert set(loops.sides.tolist()) == {3}


def test_real_mercurydpm_counts(real):
    base = real / "mercurydpm-polyinsert2d"
    inputs = [base / "PolydisperseInsertionBoundarySelfTest.data",
              base / "PolydisperseInsertionBoundarySelfTest.fstat"]
    frames = list_frames("mercurydpm", inputs)
    assert len(frames) == 26
    assert [f.time for f in frames] == pytest.approx([0.02 * k for k in range(26)])
    pp = wall = merged = 0
    for f in frames:
        net = read_frame("mercurydpm", inputs, frame=f.index)
        pp += net.n_contacts
        wall += net.n_wall_contacts
        merged += net.n_merged_contacts
        if net.n_contacts:  # |xi - xj| = ri + rj - delta fixes the index mapping
            length = np.hypot(*net.branch_vectors.T)
            i, j = net.contacts.T
            assert (length < net.radii[i] + net.radii[j]).all()
    assert (pp, wall, merged) == (623, 217, 623)


def test_real_pegs_counts(real):
    folder = real / "pegs2-step09-luedkej"
    frames = list_frames("pegs", [folder])
    assert [f.step for f in frames] == [1, 2, 3, 4]
    got = [(n.n_particles, n.n_contacts, n.n_wall_contacts) for n in
           (read_frame("pegs", [folder], step=s) for s in (1, 2, 3, 4))]
    assert got == [(29, 25, 8), (29, 26, 8), (29, 23, 9), (29, 25, 9)]

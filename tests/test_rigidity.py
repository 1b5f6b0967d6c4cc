"""Rigid clusters: the pebble game against the rank of the rigidity matrix, and lattices."""

import json

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from mesoloop import _rigidity_kernels as K
from mesoloop.errors import InputError
from mesoloop.network import ContactNetwork
from mesoloop.rigidity import RigidClusters, rigid_clusters, rigid_skeleton_loops

from .network.lattices import square, triangular


# -- the slow reference: linearised constraints and their rank ------------------------------

def disk_rigidity_matrix(xy, radii, contacts, sliding, frictional):
    """Linearised contact constraints of disks; columns (ux, uy, theta) per disk or (ux, uy).

    A contact between disks i and j, unit normal n from i to j, tangent t = (-n_y, n_x),
    touches at a_i = d r_i / (r_i + r_j) from centre i along n (a_j = d - a_i). Normal:
    (u_j - u_i) . n = 0. Tangential (frictional, not sliding): the two surfaces do not slip
    at the contact point, (u_j - u_i) . t - a_i theta_i - a_j theta_j = 0.
    """
    n = len(xy)
    k = 3 if frictional else 2
    rows = []
    for (i, j), s in zip(contacts, sliding):
        d = xy[j] - xy[i]
        length = np.hypot(*d)
        nv = d / length
        row = np.zeros(k * n)
        row[k * i:k * i + 2] = -nv
        row[k * j:k * j + 2] = nv
        rows.append(row)
        if frictional and not s:
            t = np.array([-nv[1], nv[0]])
            ai = length * radii[i] / (radii[i] + radii[j])
            row = np.zeros(k * n)
            row[k * i:k * i + 2] = -t
            row[k * j:k * j + 2] = t
            row[k * i + 2] = -ai
            row[k * j + 2] = -(length - ai)
            rows.append(row)
    return np.array(rows).reshape(-1, k * n)


def generic_body_matrix(xy, contacts, sliding, rng):
    """The same constraint counts on rigid bodies at generic points (columns as above).

    A non-sliding contact pins the two bodies at a random point p (their velocities at p
    agree: 2 rows); a sliding one is a bar through a random point along a random direction
    (1 row). Disk geometry puts every pin on the line of centres, r_i : r_j from the
    centres, which is special: see ``test_disk_geometry_is_not_generic``.
    """
    n = len(xy)
    rows = []
    for (i, j), s in zip(contacts, sliding):
        p = rng.uniform(0, 1, 2)
        dirs = [rng.normal(size=2)] if s else [np.array([1.0, 0.0]), np.array([0.0, 1.0])]
        for d in dirs:
            row = np.zeros(3 * n)
            for b, sign in ((i, -1.0), (j, 1.0)):
                r = p - xy[b]  # velocity at p: u_b + theta_b e_z x r
                row[3 * b:3 * b + 2] = sign * d
                row[3 * b + 2] = sign * (r[0] * d[1] - r[1] * d[0])
            rows.append(row)
    return np.array(rows).reshape(-1, 3 * n)


def rigidity_matrix(xy, radii, contacts, sliding, frictional, rng):
    """The reference matrix: bars along the branches (frictionless), generic bodies."""
    if frictional:
        return generic_body_matrix(xy, contacts, sliding, rng)
    return disk_rigidity_matrix(xy, radii, contacts, sliding, False)


def nullity(mat, ncols):
    return ncols - (np.linalg.matrix_rank(mat) if len(mat) else 0)


def weld_rows(xy, i, j, frictional):
    """Constraints that fix body j to body i (no relative rigid motion)."""
    n = len(xy)
    k = 3 if frictional else 2
    if not frictional:  # a bar between the two points
        d = xy[j] - xy[i]
        row = np.zeros(k * n)
        row[k * i:k * i + 2] = -d
        row[k * j:k * j + 2] = d
        return row[None]
    rows = np.zeros((3, k * n))
    r = xy[j] - xy[i]
    # u_j - u_i - theta_i e_z x r = 0 and theta_j - theta_i = 0
    rows[0, 3 * j], rows[0, 3 * i], rows[0, 3 * i + 2] = 1, -1, r[1]
    rows[1, 3 * j + 1], rows[1, 3 * i + 1], rows[1, 3 * i + 2] = 1, -1, -r[0]
    rows[2, 3 * j + 2], rows[2, 3 * i + 2] = 1, -1
    return rows


def implied(xy, mat, frictional):
    """(N, N) bool: bodies i, j held rigidly together (the weld adds no rank)."""
    n = len(xy)
    base = np.linalg.matrix_rank(mat) if len(mat) else 0
    out = np.eye(n, dtype=bool)
    for i in range(n):
        for j in range(i + 1, n):
            full = np.vstack([mat, weld_rows(xy, i, j, frictional)]) if len(mat) else \
                weld_rows(xy, i, j, frictional)
            out[i, j] = out[j, i] = np.linalg.matrix_rank(full) == base
    return out


def random_network(seed, n, density, p_slide):
    rng = np.random.default_rng(seed)
    xy = rng.uniform(0, 1, (n, 2))
    radii = rng.uniform(0.05, 0.15, n)
    pairs = np.array([(i, j) for i in range(n) for j in range(i + 1, n)]).reshape(-1, 2)
    contacts = pairs[rng.uniform(size=len(pairs)) < density]
    sliding = rng.uniform(size=len(contacts)) < p_slide
    return xy, radii, contacts, sliding, rng


networks = st.tuples(st.integers(0, 2**32 - 1), st.integers(2, 9), st.floats(0.2, 0.95),
                     st.sampled_from([0.0, 0.3, 1.0]))


@settings(max_examples=1000)
@given(networks)
def test_floppy_modes_equal_nullity_of_rigidity_matrix(case):
    """1,000 random networks, each in the frictional and in the frictionless game.

    Both sides count every zero mode: the rigid motions of the whole (3 for a connected
    network) and those of each further connected part or isolated disk are in the game's
    free pebbles and in the null space of the matrix alike.
    """
    xy, radii, contacts, sliding, rng = random_network(*case)
    net = ContactNetwork(xy, radii, contacts)
    for frictional in (True, False):
        rc = rigid_clusters(net, frictional=frictional, sliding=sliding)
        k = 3 if frictional else 2
        mat = rigidity_matrix(xy, radii, contacts, sliding, frictional, rng)
        assert rc.floppy_modes == nullity(mat, k * len(xy))
        assert rc.n_independent == (np.linalg.matrix_rank(mat) if len(mat) else 0)
        assert rc.n_constraints == len(mat)
        if frictional:
            # the disks' own geometry is special: never fewer zero modes than generic
            disks = disk_rigidity_matrix(xy, radii, contacts, sliding, True)
            assert nullity(disks, 3 * len(xy)) >= rc.floppy_modes
    # the bar-joint game with rigid bodies accepts exactly the edges of the plain game
    eu, ev = (np.ascontiguousarray(contacts[:, c], dtype=np.int64) for c in (0, 1))
    n = len(xy)
    ends, other = np.concatenate([eu, ev]), np.concatenate([ev, eu])
    start = np.concatenate([[0], np.cumsum(np.bincount(ends, minlength=n))])
    fast = K.pebble_game_bodies(n, 2, 3, eu, ev, start,
                                np.ascontiguousarray(other[np.argsort(ends, kind="stable")]))
    plain = K.pebble_game(n, 2, 3, eu, ev, np.ones(len(eu), bool))
    assert np.array_equal(fast[0], plain[1])


@pytest.mark.parametrize("frictional", [True, False])
@settings(max_examples=150)
@given(networks)
def test_clusters_equal_rigid_components_of_rigidity_matrix(frictional, case):
    """Contacts share a cluster exactly when the SVD says their disks move as one body."""
    xy, radii, contacts, sliding, rng = random_network(*case)
    net = ContactNetwork(xy, radii, contacts)
    rc = rigid_clusters(net, frictional=frictional, sliding=sliding)
    mat = rigidity_matrix(xy, radii, contacts, sliding, frictional, rng)
    held = implied(xy, mat, frictional)
    for e, (a, b) in enumerate(contacts):
        # the component of contact e: disks held to both of its disks
        comp = np.flatnonzero(held[a] & held[b])
        expect_in = len(comp) >= 3
        assert (rc.contact_label[e] >= 0) == expect_in
        if expect_in:
            assert set(rc.particles_of(rc.contact_label[e])) == set(comp.tolist())
            for f, (c, d) in enumerate(contacts):
                same = held[a, c] and held[a, d] and held[b, c] and held[b, d]
                assert (rc.contact_label[f] == rc.contact_label[e]) == same


def test_disk_geometry_is_not_generic():
    """Four frictional disks in a ring of non-sliding contacts, one diagonal sliding.

    Generic bodies (and the game) count 12 - 9 = 3 zero modes, the rigid motions. With the
    contact points on the lines of centres, by Menelaus the instantaneous centre of disk 1
    relative to disk 6 is their external homothety centre, on the line of the sliding
    contact's normal, which therefore does not stop the four-bar motion: 4 zero modes.
    """
    xy = np.array([[0.0, 0.0], [1.0, 0.1], [1.1, 1.0], [-0.1, 0.9]])
    radii = np.array([0.3, 0.45, 0.35, 0.4])
    contacts = np.array([[0, 1], [1, 2], [2, 3], [3, 0], [0, 2]])
    sliding = np.array([False, False, False, False, True])
    rc = rigid_clusters(ContactNetwork(xy, radii, contacts), sliding=sliding)
    assert rc.floppy_modes == 3 and rc.n_clusters == 1
    disks = disk_rigidity_matrix(xy, radii, contacts, sliding, True)
    assert nullity(disks, 12) == 4
    generic = generic_body_matrix(xy, contacts, sliding, np.random.default_rng(0))
    assert nullity(generic, 12) == 3


@pytest.mark.parametrize("seed", range(12))
def test_bar_joint_bodies_match_the_plain_game_on_larger_networks(seed):
    """The (2, 3) game with rigid bodies gives the plain game's clusters, exactly.

    Triangulations of 400 random points with 55 to 90 % of their edges kept run from floppy
    to rigid through the percolation of rigidity (Z from 3.3 to 5.4), where bodies form,
    grow, pin joints and meet at hinges: more than the tiny networks above can show.
    """
    from scipy.spatial import Delaunay

    rng = np.random.default_rng(seed)
    xy = rng.uniform(0, 20, (400, 2))
    tri = Delaunay(xy).simplices
    edges = np.unique(np.sort(np.concatenate([tri[:, [0, 1]], tri[:, [1, 2]],
                                              tri[:, [2, 0]]]), axis=1), axis=0)
    edges = edges[rng.uniform(size=len(edges)) < 0.55 + 0.35 * seed / 11]
    net = ContactNetwork(xy, np.full(400, 0.1), edges)
    rc = rigid_clusters(net, frictional=False)
    eu, ev = (np.ascontiguousarray(edges[:, c], dtype=np.int64) for c in (0, 1))
    out, independent, _ = K.pebble_game(400, 2, 3, eu, ev, np.ones(len(eu), bool))
    assert rc.n_independent == independent.sum()
    ends = np.concatenate([eu, ev])
    order = np.argsort(ends, kind="stable")
    start = np.concatenate([[0], np.cumsum(np.bincount(ends, minlength=400))])
    label = K.rigid_clusters(400, 2, 3, eu, ev, out, start,
                             np.concatenate([np.arange(len(eu))] * 2)[order], False)[0]
    expected = set()
    for c in np.unique(label[label >= 0]):
        members = np.flatnonzero(label == c)
        if len(np.unique(edges[members])) >= 3:
            expected.add(frozenset(members.tolist()))
    found = {frozenset(rc.contacts_of(c).tolist()) for c in range(rc.n_clusters)}
    assert found == expected


# -- lattices and built cases ---------------------------------------------------------------

def test_triangular_lattice_is_one_rigid_cluster():
    xy, c, r = triangular(8, 7)
    net = ContactNetwork(xy, r, c)
    for frictional in (True, False):
        rc = rigid_clusters(net, frictional=frictional)
        assert rc.n_clusters == 1
        assert rc.cluster_particles[0] == net.n_particles
        assert rc.cluster_contacts[0] == net.n_contacts
        assert np.all(rc.contact_label == 0) and np.all(rc.particle_label == 0)
        assert rc.floppy_modes == 3  # the rigid motions of the whole
        assert rc.spans_x[0] and rc.spans_y[0]
        assert rc.fraction_contacts == rc.fraction_particles == rc.largest_fraction == 1.0


def test_square_lattice_is_not_rigid_without_friction():
    xy, c, r = square(7, 6)
    net = ContactNetwork(xy, r, c)
    rc = rigid_clusters(net, frictional=False)
    assert rc.n_clusters == 0 and np.all(rc.contact_label == -1)
    # no constraint is redundant: 2 N - M floppy modes
    assert rc.floppy_modes == 2 * net.n_particles - net.n_contacts
    # with friction it is (3 N = 126 degrees of freedom, 2 M = 142 constraints) ...
    assert rigid_clusters(net).n_clusters == 1
    # ... unless every contact slides: one square of four disks keeps a floppy mode
    all_slide = rigid_clusters(net, sliding=np.ones(net.n_contacts, bool))
    assert all_slide.n_clusters == 0
    assert all_slide.floppy_modes == 3 * net.n_particles - net.n_contacts


def test_two_triangles_sharing_one_disk():
    xy = np.array([[0, 0], [1, 0], [0.5, 0.8], [1.5, 0.8], [2, 0]], float)
    c = np.array([[0, 1], [1, 2], [0, 2], [1, 3], [3, 4], [1, 4]])
    net = ContactNetwork(xy, np.full(5, 0.3), c)
    rc = rigid_clusters(net, frictional=False)
    assert rc.n_clusters == 2
    assert sorted(map(list, (rc.particles_of(0), rc.particles_of(1)))) == [[0, 1, 2],
                                                                           [1, 3, 4]]
    assert rc.particle_cluster_count.tolist() == [1, 2, 1, 1, 1]
    assert rc.floppy_modes == 4  # 10 - 6: the hinge at disk 1 and the rigid motions
    # a frictional disk is a body: the two triangles welded to it are one cluster
    rf = rigid_clusters(net)
    assert rf.n_clusters == 1 and rf.cluster_particles[0] == 5 and rf.floppy_modes == 3


def test_sliding_contacts_change_counts():
    xy = np.array([[0, 0], [1, 0], [0.5, 0.8]], float)
    c = np.array([[0, 1], [1, 2], [0, 2]])
    fn = np.array([1.0, 1.0, 1.0])
    net = ContactNetwork(xy, np.full(3, 0.5), c, normal_force=fn,
                         shear_force=np.array([0.1, -0.2, 0.5 * (1 - 1e-9)]))
    stuck = rigid_clusters(net, friction=0.5, sliding_tolerance=0)
    assert stuck.sliding.tolist() == [False, False, False]
    assert stuck.n_clusters == 1 and stuck.floppy_modes == 3  # 9 dof, 6 constraints
    slides = rigid_clusters(net, friction=0.5)  # within the default tolerance: at the limit
    assert slides.sliding.tolist() == [False, False, True]
    assert slides.constraints.tolist() == [2, 2, 1]
    assert slides.n_clusters == 0 and slides.floppy_modes == 4
    loose = rigid_clusters(net, friction=0.1)
    assert loose.sliding.all() and loose.floppy_modes == 9 - 3
    assert rigid_clusters(net).sliding.sum() == 0  # no friction coefficient: none slides


def test_periodic_triangular_lattice_wraps_the_cell():
    nx, ny = 6, 6
    h = np.sqrt(3) / 2
    xy = np.array([(i + 0.5 * (j % 2), j * h) for j in range(ny) for i in range(nx)])
    idx = lambda i, j: (j % ny) * nx + (i % nx)  # noqa: E731
    c = set()
    for j in range(ny):
        for i in range(nx):
            s = j % 2
            for a, b in ((i + 1, j), (i - 1 + s, j + 1), (i + s, j + 1)):
                c.add(tuple(sorted((idx(i, j), idx(a, b)))))
    net = ContactNetwork(xy, np.full(len(xy), 0.5), np.array(sorted(c)), cell=(nx, ny * h))
    rc = rigid_clusters(net)
    assert rc.n_clusters == 1 and rc.spans_x[0] and rc.spans_y[0]
    # a strip that does not close around y spans x only
    keep = [k for k, (a, b) in enumerate(net.contacts) if a < 2 * nx and b < 2 * nx]
    strip = ContactNetwork(xy, net.radii, net.contacts[keep], cell=net.cell)
    rs = rigid_clusters(strip)
    assert rs.n_clusters == 1 and rs.spans_x[0] and not rs.spans_y[0]


def test_rattlers_and_walls_options():
    xy, c, r = triangular(5, 4)
    # a rattler: one more disk touching one lattice disk
    xy = np.vstack([xy, [xy[0, 0] - 0.8, xy[0, 1] + 0.6]])
    r = np.append(r, 0.5)
    c = np.vstack([c, [0, len(xy) - 1]])
    net = ContactNetwork(xy, r, c)
    keep = rigid_clusters(net)
    removed = rigid_clusters(net, rattlers="remove")
    assert keep.floppy_modes == 3 + 3 - 2  # the rattler keeps one of its three
    assert removed.floppy_modes == 3
    assert removed.n_particles_counted == net.n_particles - 1
    assert keep.fraction_particles < removed.fraction_particles == 1.0
    # walls touching the lattice on three sides; the left one is clear of every disk
    lo, hi = xy[:-1].min(axis=0) - 0.5, xy[:-1].max(axis=0) + 0.5
    net.meta = {"walls": np.array([lo[0] - 2, hi[0], lo[1], hi[1]])}
    fixed = rigid_clusters(net, walls="fixed")
    assert fixed.floppy_modes == 1  # the rattler's rolling; the walls hold the rest
    assert fixed.touches_walls[0]
    # frictionless: the walls are one body too (not a point), so the lattice is held
    assert rigid_clusters(net, walls="fixed", frictional=False).floppy_modes == 1
    assert rigid_clusters(net, frictional=False).floppy_modes == 3 + 1
    with pytest.raises(InputError, match="walls"):
        rigid_clusters(ContactNetwork(xy, r, c), walls="fixed")
    with pytest.raises(InputError, match="rattlers"):
        rigid_clusters(net, rattlers="drop")
    with pytest.raises(InputError, match="sliding"):
        rigid_clusters(net, sliding=[True])


def test_to_dict_is_json_and_consistent():
    xy = np.array([[0, 0], [1, 0], [0.5, 0.8], [1.5, 0.8], [2, 0]], float)
    c = np.array([[0, 1], [1, 2], [0, 2], [1, 3], [3, 4], [1, 4]])
    rc = rigid_clusters(ContactNetwork(xy, np.full(5, 0.3), c), frictional=False)
    assert isinstance(rc, RigidClusters)
    d = json.loads(json.dumps(rc.to_dict()))
    assert d["n_clusters"] == 2 and len(d["clusters"]) == 2
    assert [x["particles"] for x in d["clusters"]] == [3, 3]
    assert [x["contacts"] for x in d["clusters"]] == [3, 3]
    assert d["floppy_modes"] == 4 and d["fraction_contacts"] == 1.0
    assert d["conventions"]["game"] == "(2,3)"


def test_rigid_skeleton_loops():
    # a triangular patch (rigid) joined by a floppy square ring of contacts
    xy, c, r = triangular(4, 3)
    n = len(xy)
    extra = np.array([[xy[3, 0] + 1, xy[3, 1]], [xy[3, 0] + 1, xy[3, 1] - 1],
                      [xy[3, 0], xy[3, 1] - 1]])
    xy = np.vstack([xy, extra])
    c = np.vstack([c, [[3, n], [n, n + 1], [n + 1, n + 2], [n + 2, 3]]])
    net = ContactNetwork(xy, np.full(len(xy), 0.5), c)
    rc = rigid_clusters(net, frictional=False)
    loops = rigid_skeleton_loops(net, rc)
    assert rc.n_clusters == 1 and rc.cluster_particles[0] == n
    assert sorted(loops.sides.tolist()) == [3] * 12  # the square is not in the skeleton
    idx = rc.skeleton_indexes(net)
    assert idx["counts"] == {"L3": 12, "L4": 0, "L5": 0, "L6+": 0}


# -- RigidLibrary's data --------------------------------------------------------------------
# Reference values: RigidLibrary itself (github.com/silkehenkes/RigidLibrary, commit ca1b63ad,
# Pebbles.py's (3, 3) game and rigid_cluster()) run on the same files with its own reading
# rules (see docs/rigidity.md): free pebbles, failed bonds, cluster sizes and bond counts.

@pytest.mark.shared
def test_rigidlibrary_experiment_as_rigidlibrary_counts_it(shared_dir):
    """DataPrajima frame 100: the rows with i > j, walls left out, |f_t| / f_n > mu."""
    folder = shared_dir / "data" / "rigidlibrary" / "DataPrajima"
    pos = np.loadtxt(folder / "particle_positions.txt", delimiter=",")
    adj = np.loadtxt(folder / "Adjacency_list.txt", delimiter=",")
    pos, adj = pos[pos[:, 0] == 100], adj[adj[:, 0] == 100]
    index = {int(p): k for k, p in enumerate(pos[:, 1])}
    rows = adj[(adj[:, 1] > adj[:, 2]) & (adj[:, 2] > 0)]
    contacts = np.array([(index[int(i)], index[int(j)]) for i, j in rows[:, 1:3]])
    net = ContactNetwork(pos[:, 2:4], pos[:, 4], contacts, normal_force=rows[:, 4],
                         shear_force=rows[:, 3])
    rc = rigid_clusters(net, sliding=np.abs(rows[:, 3]) / rows[:, 4] > 0.3)
    assert (net.n_contacts, int(rc.sliding.sum()), rc.n_constraints) == (748, 129, 1367)
    assert rc.floppy_modes == 325 and rc.n_redundant == 87
    assert rc.cluster_particles.tolist() == [330, 5, 3, 3]
    bonds = [int(rc.constraints[rc.contact_label == c].sum()) for c in range(4)]
    assert bonds == [1074, 12, 6, 6]
    assert int((rc.particle_cluster_count > 0).sum()) == 341


@pytest.mark.shared
def test_rigidlibrary_simulation_as_rigidlibrary_counts_it(shared_dir):
    """DataSim frame 5000: the file's sliding flags, the game on the one periodic cell."""
    from mesoloop.network import read_rigidlibrary

    folder = shared_dir / "data" / "rigidlibrary" / "DataSim"
    raw = np.loadtxt(folder / "Contact5000.dat")
    net = read_rigidlibrary(folder)
    assert net.n_particles == 1024 and net.n_contacts == len(raw) == 1928
    # the flags, matched to the network's contacts by particle pair
    key = {tuple(sorted(p)): bool(f) for p, f in zip(raw[:, :2].astype(int), raw[:, 4])}
    sliding = np.array([key[tuple(sorted(net.ids[p]))] for p in net.contacts])
    rc = rigid_clusters(net, sliding=sliding)
    # the reader keeps the flags, and the game takes them by default
    assert np.array_equal(net.meta["sliding"], sliding)
    assert rigid_clusters(net).conventions["sliding"] == "the data's own sliding flags"
    assert rigid_clusters(net).floppy_modes == rc.floppy_modes
    assert rc.n_constraints == 2 * 1928 - int(raw[:, 4].sum()) == 3315
    assert rc.floppy_modes == 87 and rc.n_redundant == 330
    assert rc.cluster_particles.tolist() == [996] and rc.cluster_contacts[0] == 1928
    assert rc.spans_x[0] and rc.spans_y[0]

"""Invalid geometry is not a result: crossing branches, coincident centres, huge numbers."""

import itertools
import json
from fractions import Fraction

import numpy as np
import pytest
from scipy.spatial import Delaunay

from mesoloop import InputError
from mesoloop.network import ContactNetwork, euler_check, find_loops
from mesoloop.network.planarity import find_crossings
from mesoloop.network.summary import network_summary, write_network_results

SQUARE = [[0, 0], [1, 0], [1, 1], [0, 1]]
SIDES = [[0, 1], [1, 2], [2, 3], [3, 0]]


def _square_with_diagonals():
    return ContactNetwork(SQUARE, [0.5] * 4, SIDES + [[0, 2], [1, 3]], ids=[10, 11, 12, 13])


def test_square_with_both_diagonals_is_refused():
    with pytest.raises(InputError, match=r"the branches 10-12 and 11-13 cross: "):
        find_loops(_square_with_diagonals())


def test_square_with_both_diagonals_allowed_lists_the_crossing(tmp_path):
    net = _square_with_diagonals()
    loops = find_loops(net, allow_crossings=True)
    assert loops.crossings.tolist() == [[4, 5]]
    s = network_summary(net, loops)
    assert s["crossings"] == {"count": 1, "pairs": [[[10, 12], [11, 13]]]}
    write_network_results(tmp_path, net, loops)
    assert json.loads((tmp_path / "summary.json").read_text())["crossings"]["count"] == 1


def test_one_diagonal_is_fine():
    net = ContactNetwork(SQUARE, [0.5] * 4, SIDES + [[0, 2]])
    loops = find_loops(net)
    assert len(loops) == 2 and len(loops.crossings) == 0
    assert network_summary(net, loops)["crossings"] == {"count": 0, "pairs": []}


@pytest.mark.parametrize("positions, contacts, n", [
    # two triangles of separate clusters overlapping: Euler holds, the loops are wrong
    ([[0, 0], [2, 0], [1, 2], [0.5, 1], [3, 1], [2, 3]],
     [[0, 1], [1, 2], [2, 0], [3, 4], [4, 5], [5, 3]], 4),
    # a pentagram: a cycle, Euler holds
    ([[np.cos(a), np.sin(a)] for a in np.linspace(0, 2 * np.pi, 5, endpoint=False)],
     [[0, 2], [2, 4], [4, 1], [1, 3], [3, 0]], 5),
    # a centre lying on another branch (particle 2 on the branch 0-1)
    ([[0, 0], [2, 0], [1, 0], [1, 1], [3, 1]], [[0, 1], [2, 3], [3, 4], [4, 1]], 1),
    # two branches of one particle along each other
    # (and particle 1, on the branch 0-2, touches it with its branch 1-3 too)
    ([[0, 0], [1, 1], [2, 2], [0, 2]], [[0, 1], [0, 2], [1, 3], [3, 0], [2, 3]], 2),
])
def test_crossings_that_euler_misses_are_refused(positions, contacts, n):
    net = ContactNetwork(positions, [0.1] * len(positions), contacts)
    with pytest.raises(InputError, match=r"cross"):
        find_loops(net)
    assert len(find_loops(net, allow_crossings=True).crossings) == n


def _exact_meet(p, q, r, s, shared):
    """Brute-force reference: do closed segments pq and rs meet (beyond a shared end)?"""
    p, q, r, s = ([Fraction(float(c)) for c in v] for v in (p, q, r, s))

    def orient(a, b, c):
        d = (b[0] - a[0]) * (c[1] - a[1]) - (b[1] - a[1]) * (c[0] - a[0])
        return (d > 0) - (d < 0)

    def on(a, b, c):
        return min(a[0], c[0]) <= b[0] <= max(a[0], c[0]) and \
            min(a[1], c[1]) <= b[1] <= max(a[1], c[1])

    if shared:
        # p == r is the shared end: they meet elsewhere only lying along each other
        return orient(p, q, s) == 0 and (q[0] - p[0]) * (s[0] - p[0]) + \
            (q[1] - p[1]) * (s[1] - p[1]) > 0
    o1, o2, o3, o4 = orient(p, q, r), orient(p, q, s), orient(r, s, p), orient(r, s, q)
    if o1 * o2 < 0 and o3 * o4 < 0:
        return True
    return (o1 == 0 and on(p, r, q)) or (o2 == 0 and on(p, s, q)) or \
        (o3 == 0 and on(r, p, s)) or (o4 == 0 and on(r, q, s))


def _brute_force(net):
    out = []
    c, x = net.contacts, net.positions
    for e, f in itertools.combinations(range(len(c)), 2):
        a, b = c[e]
        u, v = c[f]
        common = {a, b} & {u, v}
        if common:
            m = common.pop()
            p, q = (a, b) if a == m else (b, a)
            r, s = (u, v) if u == m else (v, u)
            hit = _exact_meet(x[p], x[q], x[r], x[s], True)
        else:
            hit = _exact_meet(x[a], x[b], x[u], x[v], False)
        if hit:
            out.append([e, f])
    return out


@pytest.mark.parametrize("seed", range(6))
def test_crossings_match_brute_force(seed):
    """Random graphs on a coarse grid (many collinear and touching cases) and jittered."""
    rng = np.random.default_rng(seed)
    n = 40
    xy = rng.integers(0, 6, (n, 2)).astype(float) if seed % 2 else rng.random((n, 2))
    xy = np.unique(xy, axis=0)
    n = len(xy)
    tri = Delaunay(xy + 1e-9 * rng.random(xy.shape)).simplices
    e = np.unique(np.sort(np.concatenate([tri[:, [0, 1]], tri[:, [1, 2]], tri[:, [2, 0]]]),
                          axis=1), axis=0)
    extra = rng.integers(0, n, (6, 2))
    e = np.unique(np.sort(np.vstack([e, extra[extra[:, 0] != extra[:, 1]]]), axis=1), axis=0)
    net = ContactNetwork(xy, np.full(n, 1e-3), e)
    assert find_crossings(net).tolist() == _brute_force(net)
    # what find_loops reports agrees with the full test, with or without the fast path
    assert find_loops(net, allow_crossings=True).crossings.tolist() == _brute_force(net)


def test_valid_triangulation_certified_without_crossings():
    rng = np.random.default_rng(5)
    xy = rng.random((500, 2))
    tri = Delaunay(xy).simplices
    e = np.unique(np.sort(np.concatenate([tri[:, [0, 1]], tri[:, [1, 2]], tri[:, [2, 0]]]),
                          axis=1), axis=0)
    e = e[rng.permutation(len(e))[: int(0.7 * len(e))]]
    net = ContactNetwork(xy, np.full(len(xy), 1e-3), e)
    loops = find_loops(net)
    assert len(loops.crossings) == 0 and euler_check(net, loops)["holds"]


def test_periodic_crossing_on_minimum_image():
    """A 4 x 4 periodic lattice; diagonals across the cell's edge cross on the torus."""
    n = 4
    xy = np.array([[i + 0.5, j + 0.5] for j in range(n) for i in range(n)])
    e = [(j * n + i, j * n + (i + 1) % n) for j in range(n) for i in range(n)]
    e += [(j * n + i, ((j + 1) % n) * n + i) for j in range(n) for i in range(n)]
    net = ContactNetwork(xy, np.full(16, 0.5), e, cell=(4, 4))
    assert len(find_loops(net)) == 16
    # both diagonals of the square of particles 3, 0, 12, 15 (corner of the cell): only the
    # minimum images cross
    bad = ContactNetwork(xy, np.full(16, 0.5), e + [(3, 12), (0, 15)], cell=(4, 4))
    with pytest.raises(InputError, match=r"the branches 3-12 and 0-15 cross"):
        find_loops(bad)


@pytest.mark.parametrize("positions, radii, message", [
    ([[0, 0], [0, 0], [1, 0]], [0.5] * 3, r"particles 0 and 1 are in contact with centres 0 "
                                          r"apart"),
    ([[0, 0], [1e-9, 0], [1, 0]], [0.5] * 3, r"centres 1e-09 apart"),
    ([[0, 0], [1e300, 0], [1, 0]], [0.5] * 3, r"particle id 1 has a coordinate of magnitude "
                                              r"1e\+300"),
    ([[0, 0], [1, 0], [-1e200, 3]], [0.5] * 3, r"particle id 2 has a coordinate"),
    ([[0, 0], [1e-300, 0], [2e-300, 0]], [1e-300] * 3, r"radius 1e-300, too small"),
    ([[0, 0], [1, 0], [2, 0]], [0.5, 1e200, 0.5], r"radius 1e\+200, too large"),
])
def test_degenerate_geometry_refused(positions, radii, message):
    with pytest.raises(InputError, match=message):
        ContactNetwork(positions, radii, [[0, 1], [1, 2]])


def test_coincident_particles_without_contact_between_them():
    """Two centres at one point, each with its own contacts: their branches touch."""
    xy = [[0, 0], [1, 0], [1, 1], [0, 1], [1, 0]]
    net = ContactNetwork(xy, [0.4] * 5, [[0, 1], [1, 2], [2, 3], [3, 0], [4, 2]])
    with pytest.raises(InputError, match="cross"):
        find_loops(net)

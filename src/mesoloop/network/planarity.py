"""Crossing branches: the test that a contact network is planar as drawn.

The loops of :func:`~mesoloop.network.find_loops` are the faces of the contact graph drawn
with straight branches between the particle centres. They are only the loops of the
packing when no two branches cross; where two do (a square with both diagonals, data with
a wrong periodic offset), the face walk still returns something, and Euler's relation alone
does not tell a crossing from a valid graph. So the crossings are found directly.

Method
------
Every branch is a segment (centre to centre; in a periodic cell, the particle's wrapped
centre plus its branch vector, with the images of the segments near the cell's edges). The
segments are sorted into a grid of square bins by their x and y extent (a bucketed sweep:
bins about as wide as a typical branch, so each bin holds a handful of segments); only the
pairs that share a bin and whose bounding boxes overlap are tested, and each pair in one bin
only (the bin of the lower-left corner of the overlap). The test itself uses orientation
signs that are exact: the floating-point determinant is trusted where it exceeds its
rounding error bound (Shewchuk's static filter), and the few pairs it cannot decide are
decided in rational arithmetic (:class:`fractions.Fraction`) on the same coordinates.

Two branches *cross* when they have a point in common other than a particle they share:
a proper crossing, a branch passing through another branch's end (a centre on a branch),
or two branches of one particle that lie along each other.
"""

from fractions import Fraction

import numpy as np
from numba import njit, prange

from .. import _threads
from .._jit import twin

__all__ = ["crossing_ids", "crossing_message", "crossings_of_faces", "find_crossings"]

_EPS = 2.0**-53
#: Bin width in mean segment extents (a bin is as wide as most segments).
_BIN_FACTOR = 2.0
# Shewchuk's error bound of the 2x2 orientation determinant: its sign is exact when
# |det| > _CCW_BOUND * (|left| + |right|).
_CCW_BOUND = (3.0 + 16.0 * _EPS) * _EPS


@njit(cache=True)
def _orient(ax, ay, bx, by, cx, cy):
    """Sign of the turn a -> b -> c (+1 left, -1 right, 0 collinear); 2 if undecided."""
    left = (bx - ax) * (cy - ay)
    right = (by - ay) * (cx - ax)
    det = left - right
    bound = _CCW_BOUND * (abs(left) + abs(right))
    if det > bound:
        return 1
    if -det > bound:
        return -1
    # x - y is zero exactly when x == y, so a zero factor is an exact zero; a product
    # that rounded to zero (underflow) is not
    if (bx == ax or cy == ay) and (by == ay or cx == ax):
        return 0
    return 2


@njit(cache=True)
def _between(p, q, r):
    """q lies in the closed interval spanned by p and r (exact comparisons)."""
    return min(p, r) <= q <= max(p, r)


@njit(cache=True)
def _meet(ax, ay, bx, by, cx, cy, dx, dy):
    """Whether the closed segments ab and cd have a common point: 0, 1, or 2 (undecided)."""
    o1 = _orient(ax, ay, bx, by, cx, cy)
    o2 = _orient(ax, ay, bx, by, dx, dy)
    o3 = _orient(cx, cy, dx, dy, ax, ay)
    o4 = _orient(cx, cy, dx, dy, bx, by)
    if o1 == 2 or o2 == 2 or o3 == 2 or o4 == 2:
        return 2
    if o1 * o2 < 0 and o3 * o4 < 0:
        return 1
    if o1 == 0 and _between(ax, cx, bx) and _between(ay, cy, by):
        return 1
    if o2 == 0 and _between(ax, dx, bx) and _between(ay, dy, by):
        return 1
    if o3 == 0 and _between(cx, ax, dx) and _between(cy, ay, dy):
        return 1
    if o4 == 0 and _between(cx, bx, dx) and _between(cy, by, dy):
        return 1
    return 0


@njit(cache=True)
def _along(ax, ay, bx, by, dx, dy):
    """Segments ab and ad (one end a in common) lie along each other: 0, 1, or 2."""
    o = _orient(ax, ay, bx, by, dx, dy)
    if o != 0:
        return 0 if o != 2 else 2
    t1 = (bx - ax) * (dx - ax)
    t2 = (by - ay) * (dy - ay)
    dot = t1 + t2
    bound = _CCW_BOUND * (abs(t1) + abs(t2))
    if dot > bound:
        return 1
    if -dot > bound:
        return 0
    return 2


@njit(cache=True)
def _pair_geometry(s1, s2, xy, ends):
    """The pair's test as ``(kind, ax, ay, bx, by, cx, cy, dx, dy)``.

    kind 0: no common particle, test ab against cd. kind 1: a common particle, moved to a
    (the other segment translated so that its end at that particle is on a), test whether
    ab and ad lie along each other.
    """
    u1, v1, u2, v2 = ends[s1, 0], ends[s1, 1], ends[s2, 0], ends[s2, 1]
    if u1 != u2 and u1 != v2 and v1 != u2 and v1 != v2:
        return (0, xy[s1, 0], xy[s1, 1], xy[s1, 2], xy[s1, 3],
                xy[s2, 0], xy[s2, 1], xy[s2, 2], xy[s2, 3])
    e1 = 0 if (u1 == u2 or u1 == v2) else 2  # column of s1's end at the common particle
    common = u1 if e1 == 0 else v1
    e2 = 0 if u2 == common else 2
    ax, ay = xy[s1, e1], xy[s1, e1 + 1]
    bx, by = xy[s1, 2 - e1], xy[s1, 3 - e1]
    # exact in an open network (the common end is the same centre in both segments)
    dx = xy[s2, 2 - e2] + (ax - xy[s2, e2])
    dy = xy[s2, 3 - e2] + (ay - xy[s2, e2 + 1])
    return (1, ax, ay, bx, by, 0.0, 0.0, dx, dy)


@njit(cache=True)
def _test_pair(s1, s2, xy, ends):
    """0: the segments do not meet, 1: they do, 2: undecided (bounding boxes overlap)."""
    g = _pair_geometry(s1, s2, xy, ends)
    if g[0] == 0:
        return _meet(g[1], g[2], g[3], g[4], g[5], g[6], g[7], g[8])
    return _along(g[1], g[2], g[3], g[4], g[7], g[8])


@njit(cache=True)
def _boxes(xy):
    box = np.empty((len(xy), 4))
    for k in range(len(xy)):
        box[k, 0] = min(xy[k, 0], xy[k, 2])
        box[k, 1] = min(xy[k, 1], xy[k, 3])
        box[k, 2] = max(xy[k, 0], xy[k, 2])
        box[k, 3] = max(xy[k, 1], xy[k, 3])
    return box


@njit(cache=True)
def _overlap(box, s1, s2):
    return not (box[s2, 0] > box[s1, 2] or box[s1, 0] > box[s2, 2]
                or box[s2, 1] > box[s1, 3] or box[s1, 1] > box[s2, 3])


@njit(cache=True)
def _sort_into_bins(box, short, x0, y0, h, nx, ny):
    """Short segments in bin order (bin of the lower-left corner) and the bins' starts."""
    count = np.zeros(nx * ny + 1, dtype=np.int64)
    key = np.empty(len(box), dtype=np.int64)
    for k in range(len(box)):
        if short[k]:
            ix = min(int((box[k, 0] - x0) / h), nx - 1)
            iy = min(int((box[k, 1] - y0) / h), ny - 1)
            key[k] = ix * ny + iy
            count[key[k] + 1] += 1
    start = np.cumsum(count)
    fill = start[:-1].copy()
    order = np.empty(start[-1], dtype=np.int64)
    for k in range(len(box)):
        if short[k]:
            order[fill[key[k]]] = k
            fill[key[k]] += 1
    return order, start


@njit(cache=True)
def _scan_column(ix, start, nx, ny, xy, box, ends, edge, orig, out, at):
    """Pairs of short segments whose lower-left bins are in column ``ix`` (first of pair).

    The arrays are in bin order (see :func:`_gather`). A short segment is no wider or
    taller than a bin, so two that meet have lower-left corners in the same or adjacent
    bins; each pair is tested from one of its bins (its own, the one above, and the three
    to the right). With ``at >= 0`` the hits ``(segment, segment, state)`` are written to
    ``out[at:]``. Returns the hit count.
    """
    found = 0
    ix = np.int64(ix)  # prange hands out unsigned indices; uint64 + int64 is a float
    for iy in range(ny):
        b = ix * ny + iy
        for s1 in range(start[b], start[b + 1]):
            x1lo, y1lo, x1hi, y1hi = box[s1, 0], box[s1, 1], box[s1, 2], box[s1, 3]
            for d in range(5):
                if d == 0:
                    jx, jy = ix, iy
                elif d == 1:
                    jx, jy = ix, iy + 1
                else:
                    jx, jy = ix + 1, iy + d - 3
                if jx >= nx or jy < 0 or jy >= ny:
                    continue
                c = jx * ny + jy
                for s2 in range(s1 + 1 if d == 0 else start[c], start[c + 1]):
                    if box[s2, 0] > x1hi or box[s2, 2] < x1lo or box[s2, 1] > y1hi \
                            or box[s2, 3] < y1lo:
                        continue
                    if edge[s1] == edge[s2] or not (orig[s1] or orig[s2]):
                        continue
                    state = _test_pair(s1, s2, xy, ends)
                    if state:
                        if at >= 0:
                            out[at + found, 0] = s1
                            out[at + found, 1] = s2
                            out[at + found, 2] = state
                        found += 1
    return found


@njit(cache=True, parallel=True)
def _count_short(start, nx, ny, xy, box, ends, edge, orig):
    hits = np.zeros(nx, dtype=np.int64)
    dummy = np.zeros((0, 3), dtype=np.int64)
    for ix in prange(nx):
        hits[ix] = _scan_column(ix, start, nx, ny, xy, box, ends, edge, orig, dummy, -1)
    return hits


# prange runs as range without parallel=True: the serial twin, for small inputs, where
# starting the threads costs more than the work
_count_short_serial = njit(cache=True)(twin(_count_short.py_func, "_serial"))


@njit(cache=True)
def _collect_short(hits, start, nx, ny, xy, box, ends, edge, orig):
    out = np.empty((hits.sum(), 3), dtype=np.int64)
    at = 0
    for ix in np.flatnonzero(hits):
        at += _scan_column(ix, start, nx, ny, xy, box, ends, edge, orig, out, at)
    return out


@njit(cache=True, parallel=True)
def _gather(order, xy, box, ends, edge, orig):
    """The segments' arrays in bin order, so that a bin's segments lie side by side."""
    n = len(order)
    gxy = np.empty((n, 4))
    gbox = np.empty((n, 4))
    gends = np.empty((n, 2), dtype=np.int64)
    gedge = np.empty(n, dtype=np.int64)
    gorig = np.empty(n, dtype=np.bool_)
    for k in prange(n):
        s = order[k]
        for c in range(4):
            gxy[k, c] = xy[s, c]
            gbox[k, c] = box[s, c]
        gends[k, 0] = ends[s, 0]
        gends[k, 1] = ends[s, 1]
        gedge[k] = edge[s]
        gorig[k] = orig[s]
    return gxy, gbox, gends, gedge, gorig


_gather_serial = njit(cache=True)(twin(_gather.py_func, "_serial"))
#: Below this many items the compiled loops run on one thread.
_PARALLEL_MIN = 50_000


@njit(cache=True, inline="always")
def _candidate_state(s1, s2, xy, box, ends, edge, orig):
    """:func:`_test_pair` of two segments whose boxes overlap, 0 for the pairs never tested
    (two pieces of one edge, or two copies that are both periodic images)."""
    if not _overlap(box, s1, s2):
        return 0
    if edge[s1] == edge[s2] or not (orig[s1] or orig[s2]):
        return 0
    return _test_pair(s1, s2, xy, ends)


@njit(cache=True, inline="always")
def _push(out, found, s1, s2, state):
    """Row ``found`` of the hit table ``out`` (K, 3) set to (s1, s2, state), doubling the
    table when full; returns the table (grown or not)."""
    if found == len(out):
        grown = np.empty((2 * len(out), 3), dtype=np.int64)
        # a loop, not grown[:found] = out: numba's slice assignment compiles its
        # broadcasting checks and their messages for seconds
        for r in range(found):
            for c in range(3):
                grown[r, c] = out[r, c]
        out = grown
    out[found, 0] = s1
    out[found, 1] = s2
    out[found, 2] = state
    return out


@njit(cache=True)
def _long_vs_short(long_idx, order, start, x0, y0, h, nx, ny, xy, box, ends, edge, orig):
    """Hits between each long segment and the short ones in the bins it covers."""
    out = np.empty((16, 3), dtype=np.int64)
    found = 0
    for s1 in long_idx:
        # a short segment reaching into the long one's box starts at most a bin before it
        ix0 = max(int((box[s1, 0] - x0) / h) - 1, 0)
        iy0 = max(int((box[s1, 1] - y0) / h) - 1, 0)
        ix1 = min(int((box[s1, 2] - x0) / h), nx - 1)
        iy1 = min(int((box[s1, 3] - y0) / h), ny - 1)
        for ix in range(ix0, ix1 + 1):
            for iy in range(iy0, iy1 + 1):
                b = ix * ny + iy
                for q in range(start[b], start[b + 1]):
                    s2 = order[q]
                    state = _candidate_state(s1, s2, xy, box, ends, edge, orig)
                    if state:
                        out = _push(out, found, s1, s2, state)
                        found += 1
    return out[:found]


@njit(cache=True)
def _all_pairs(idx, xy, box, ends, edge, orig):
    """Hits among a few segments, every pair tested."""
    out = np.empty((16, 3), dtype=np.int64)
    found = 0
    for a in range(len(idx)):
        for b in range(a + 1, len(idx)):
            s1, s2 = idx[a], idx[b]
            state = _candidate_state(s1, s2, xy, box, ends, edge, orig)
            if state:
                out = _push(out, found, s1, s2, state)
                found += 1
    return out[:found]


def _hits(idx, xy, box, ends, edge, orig):
    """Every meeting pair among the segments ``idx``: rows (segment, segment, state)."""
    if len(idx) < 256:
        return _all_pairs(idx, xy, box, ends, edge, orig)
    sub = box[idx]
    extent = np.maximum(sub[:, 2] - sub[:, 0], sub[:, 3] - sub[:, 1])
    # bins twice as wide as the mean branch: at least half of the segments are short (no
    # wider than a bin); the long ones are tested against the bins they cover, and among
    # themselves by the same method
    h = _BIN_FACTOR * float(extent.mean())
    x0, y0 = float(sub[:, 0].min()), float(sub[:, 1].min())
    wx, wy = float(sub[:, 2].max()) - x0, float(sub[:, 3].max()) - y0
    if not h > 0:
        return _all_pairs(idx, xy, box, ends, edge, orig)
    # no more bins than a few per segment (a sparse network)
    h = max(h, np.sqrt(wx * wy / (4.0 * len(idx))))
    nx, ny = int(wx / h) + 1, int(wy / h) + 1
    short = np.zeros(len(box), dtype=bool)
    short[idx[extent <= h]] = True
    order, start = _sort_into_bins(box, short, x0, y0, h, nx, ny)
    big = len(order) >= _PARALLEL_MIN
    g = (_gather if big else _gather_serial)(order, xy, box, ends, edge, orig)
    counts = (_count_short if big else _count_short_serial)(start, nx, ny, *g)
    parts = []
    if counts.any():
        found = _collect_short(counts, start, nx, ny, *g)
        found[:, :2] = order[found[:, :2]]
        parts.append(found)
    long_idx = idx[extent > h]
    if len(long_idx):
        parts.append(_long_vs_short(long_idx, order, start, x0, y0, h, nx, ny, xy, box,
                                    ends, edge, orig))
        parts.append(_hits(long_idx, xy, box, ends, edge, orig))
    return np.concatenate(parts) if parts else np.zeros((0, 3), dtype=np.int64)


# -- the exact fallback -------------------------------------------------------------------

def _sign(x):
    return (x > 0) - (x < 0)


def _orient_exact(a, b, c):
    return _sign((b[0] - a[0]) * (c[1] - a[1]) - (b[1] - a[1]) * (c[0] - a[0]))


def _decide(g):
    """The exact answer (0 or 1) for the pair geometry ``g`` of :func:`_pair_geometry`."""
    kind = int(g[0])
    a, b, c, d = ((Fraction(g[k]), Fraction(g[k + 1])) for k in (1, 3, 5, 7))
    if kind == 1:
        if _orient_exact(a, b, d) != 0:
            return 0
        return int((b[0] - a[0]) * (d[0] - a[0]) + (b[1] - a[1]) * (d[1] - a[1]) > 0)
    o1, o2 = _orient_exact(a, b, c), _orient_exact(a, b, d)
    o3, o4 = _orient_exact(c, d, a), _orient_exact(c, d, b)
    if o1 * o2 < 0 and o3 * o4 < 0:
        return 1

    def on(p, q, r):
        return min(p[0], r[0]) <= q[0] <= max(p[0], r[0]) and \
            min(p[1], r[1]) <= q[1] <= max(p[1], r[1])

    return int((o1 == 0 and on(a, c, b)) or (o2 == 0 and on(a, d, b))
               or (o3 == 0 and on(c, a, d)) or (o4 == 0 and on(c, b, d)))


# -- segments -----------------------------------------------------------------------------

@njit(cache=True)
def _open_segments(positions, contacts):
    m = len(contacts)
    xy = np.empty((m, 4))
    for e in range(m):
        i, j = contacts[e, 0], contacts[e, 1]
        xy[e, 0] = positions[i, 0]
        xy[e, 1] = positions[i, 1]
        xy[e, 2] = positions[j, 0]
        xy[e, 3] = positions[j, 1]
    return xy


def _segments(network):
    """Segments ``xy (S, 4)``, end particles ``(S, 2)``, contact per segment, originals."""
    c = network.contacts
    m = len(c)
    if network.cell is None:
        xy = _open_segments(network.positions, c)
        return xy, c, np.arange(m), np.ones(m, dtype=bool)
    # periodic: the branch vector from each particle's centre wrapped into the cell, and
    # the images of the segments that reach out of it
    lx, ly = network.cell
    shift = float(network.shear_shift)
    shift -= np.round(shift / lx) * lx
    lo = network.positions.min(axis=0)
    w = network.positions.copy()
    ky = np.floor((w[:, 1] - lo[1]) / ly)
    w[:, 1] -= ky * ly
    w[:, 0] -= ky * shift
    w[:, 0] -= np.floor((w[:, 0] - lo[0]) / lx) * lx
    start = w[c[:, 0]]
    xy = np.concatenate([start, start + network.branch_vectors], axis=1)
    reach = np.abs(network.branch_vectors).max() if m else 0.0
    near = ((xy[:, [0, 2]].min(axis=1) < lo[0] + reach)
            | (xy[:, [0, 2]].max(axis=1) > lo[0] + lx - reach)
            | (xy[:, [1, 3]].min(axis=1) < lo[1] + reach)
            | (xy[:, [1, 3]].max(axis=1) > lo[1] + ly - reach))
    parts, ends, edge, orig = [xy], [c], [np.arange(m)], [np.ones(m, dtype=bool)]
    sel = np.flatnonzero(near)
    for ny_ in (-1, 0, 1):
        for nx_ in (-1, 0, 1):
            if nx_ == 0 and ny_ == 0:
                continue
            off = np.array([nx_ * lx + ny_ * shift, ny_ * ly])
            parts.append(xy[sel] + np.concatenate([off, off]))
            ends.append(c[sel])
            edge.append(sel)
            orig.append(np.zeros(len(sel), dtype=bool))
    return (np.concatenate(parts), np.concatenate(ends), np.concatenate(edge),
            np.concatenate(orig))


def find_crossings(network):
    """Every pair of crossing branches of ``network``.

    Parameters
    ----------
    network : ContactNetwork

    Returns
    -------
    ndarray of int64, shape (K, 2)
        Pairs of contact indices (rows of ``network.contacts``), each pair once with the
        smaller index first, sorted. Empty for a network that is planar as drawn.

    Notes
    -----
    Two branches cross when they have a common point other than a particle they share
    (see the module's notes). The cost is about linear in the number of contacts for
    branches of comparable lengths.
    """
    _threads.prefer_openmp()  # the binned pair tests run threaded kernels
    empty = np.zeros((0, 2), dtype=np.int64)
    if network.n_contacts < 2:
        return empty
    xy, ends, edge, orig = _segments(network)
    xy = np.ascontiguousarray(xy, dtype=np.float64)
    ends = np.ascontiguousarray(ends, dtype=np.int64)
    edge = np.ascontiguousarray(edge, dtype=np.int64)
    box = _boxes(xy)
    found = _hits(np.arange(len(xy)), xy, box, ends, edge, orig)
    if not len(found):
        return empty
    keep = found[:, 2] == 1
    for k in np.flatnonzero(found[:, 2] == 2):
        keep[k] = bool(_decide(_pair_geometry(found[k, 0], found[k, 1], xy, ends)))
    pairs = np.sort(edge[found[keep, :2]], axis=1)
    if not len(pairs):
        return empty
    return np.unique(pairs, axis=0)


# -- the fast certificate ------------------------------------------------------------------

@njit(cache=True)
def _half(dx, dy):
    """0 for a direction in [0, pi), 1 for [pi, 2 pi); exact, since signs of differences are."""
    return 0 if (dy > 0.0 or (dy == 0.0 and dx > 0.0)) else 1


@njit(cache=True)
def _convex_with_margin(fxy, a, b, delta):
    """The walk ``fxy[a:b]``, each corner within ``delta`` of the true one, is certainly a
    convex counter-clockwise polygon (every corner a strict left turn, one turn in all)."""
    k = b - a
    if k == 3:
        # a triangle turning left at one corner turns left at all three, once in all
        ex, ey = fxy[a + 1, 0] - fxy[a, 0], fxy[a + 1, 1] - fxy[a, 1]
        gx, gy = fxy[a + 2, 0] - fxy[a, 0], fxy[a + 2, 1] - fxy[a, 1]
        left = ex * gy
        right = ey * gx
        bound = _CCW_BOUND * (abs(left) + abs(right)) + \
            4.0 * delta * (abs(ex) + abs(ey) + abs(gx) + abs(gy)) + 32.0 * delta * delta
        return left - right > bound
    turns = 0
    for q in range(k):
        i0 = a + q
        i1 = a + (q + 1) % k
        i2 = a + (q + 2) % k
        ex, ey = fxy[i1, 0] - fxy[i0, 0], fxy[i1, 1] - fxy[i0, 1]
        gx, gy = fxy[i2, 0] - fxy[i1, 0], fxy[i2, 1] - fxy[i1, 1]
        if abs(ex) + abs(ey) <= 4.0 * delta:
            return False  # an edge not clearly longer than the uncertainty
        left = ex * gy
        right = ey * gx
        # rounding of this computation, and the corners' own uncertainty
        bound = _CCW_BOUND * (abs(left) + abs(right)) + \
            4.0 * delta * (abs(ex) + abs(ey) + abs(gx) + abs(gy)) + 32.0 * delta * delta
        if not left - right > bound:
            return False
        if _half(ex, ey) == 1 and _half(gx, gy) == 0:
            turns += 1
    return turns == 1


@njit(cache=True)
def _corner(pts, idx, i):
    return pts[idx[i], 0], pts[idx[i], 1]


@njit(cache=True)
def _face_pairs_ok(fvert, fxy, a, b, delta, pts, idx):
    """No two edges of the (non-convex) face walk ``a:b`` meet, except at shared corners.

    The corners in walk order (``fxy``, each within ``delta`` of the true one) settle most
    pairs: consecutive edges whose corner certainly turns, and edges whose boxes (grown by
    ``delta``) are apart. The rest are tested on ``pts[idx]`` (the exact centres in an
    open network).
    """
    k = b - a
    for q in range(k):
        i0, i1, i2 = a + q, a + (q + 1) % k, a + (q + 2) % k
        ex, ey = fxy[i1, 0] - fxy[i0, 0], fxy[i1, 1] - fxy[i0, 1]
        gx, gy = fxy[i2, 0] - fxy[i1, 0], fxy[i2, 1] - fxy[i1, 1]
        left, right = ex * gy, ey * gx
        bound = _CCW_BOUND * (abs(left) + abs(right)) + \
            4.0 * delta * (abs(ex) + abs(ey) + abs(gx) + abs(gy)) + 32.0 * delta * delta
        if abs(left - right) > bound:
            continue
        # a corner that may not turn: do its two edges lie along each other?
        if fvert[i0] == fvert[i2]:
            continue  # the end of a bridge: the walk turns back along the same edge
        px, py = _corner(pts, idx, i1)
        ax_, ay_ = _corner(pts, idx, i0)
        cx, cy = _corner(pts, idx, i2)
        if _along(px, py, ax_, ay_, cx, cy) != 0:
            return False
    for q in range(k):
        p0, p1 = a + q, a + (q + 1) % k
        u1, v1 = fvert[p0], fvert[p1]
        bx0 = min(fxy[p0, 0], fxy[p1, 0]) - 2.0 * delta
        bx1 = max(fxy[p0, 0], fxy[p1, 0]) + 2.0 * delta
        by0 = min(fxy[p0, 1], fxy[p1, 1]) - 2.0 * delta
        by1 = max(fxy[p0, 1], fxy[p1, 1]) + 2.0 * delta
        for r in range(q + 2, k):
            if q == 0 and r == k - 1:
                continue  # consecutive around the end of the walk: done above
            r0, r1 = a + r, a + (r + 1) % k
            if min(fxy[r0, 0], fxy[r1, 0]) > bx1 or max(fxy[r0, 0], fxy[r1, 0]) < bx0 or \
                    min(fxy[r0, 1], fxy[r1, 1]) > by1 or max(fxy[r0, 1], fxy[r1, 1]) < by0:
                continue
            u2, v2 = fvert[r0], fvert[r1]
            if (u1 == u2 and v1 == v2) or (u1 == v2 and v1 == u2):
                continue  # one edge walked on both sides (a bridge)
            ax_, ay_ = _corner(pts, idx, p0)
            bx_, by_ = _corner(pts, idx, p1)
            cx, cy = _corner(pts, idx, r0)
            dx, dy = _corner(pts, idx, r1)
            if u1 == u2:
                state = _along(ax_, ay_, bx_, by_, dx, dy)
            elif u1 == v2:
                state = _along(ax_, ay_, bx_, by_, cx, cy)
            elif v1 == u2:
                state = _along(bx_, by_, ax_, ay_, dx, dy)
            elif v1 == v2:
                state = _along(bx_, by_, ax_, ay_, cx, cy)
            else:
                state = _meet(ax_, ay_, bx_, by_, cx, cy, dx, dy)
            if state != 0:
                return False
    return True


@njit(cache=True)
def _face_scan(f, fstart, fvert, fxy, bounded, perim, pos_scale, positions, pts, idx,
               qxy, qends, x0, y0, h, nx, ny, qstart, qmember, margin):
    """Whether face ``f`` is certified: a simple polygon if bounded, and none of its
    edges meets a query segment."""
    a, b = fstart[f], fstart[f + 1]
    k = b - a
    if bounded[f]:
        delta = 4.0 * (k + 1) * _EPS * (pos_scale + perim[f])
        # pts[idx] are the exact centres where they are the geometry (open network:
        # positions[fvert]), else the walk's corners
        if not _convex_with_margin(fxy, a, b, delta) and \
                not _face_pairs_ok(fvert, fxy, a, b, delta, pts, idx):
            return False
    if len(qxy) == 0:
        return True
    for q in range(k):
        p0 = a + q
        p1 = a + (q + 1) % k
        i, j = fvert[p0], fvert[p1]
        if i > j:
            continue  # each edge from one of its two sides
        lo_x = min(fxy[p0, 0], fxy[p1, 0]) - margin
        hi_x = max(fxy[p0, 0], fxy[p1, 0]) + margin
        lo_y = min(fxy[p0, 1], fxy[p1, 1]) - margin
        hi_y = max(fxy[p0, 1], fxy[p1, 1]) + margin
        ix0 = max(int((lo_x - x0) / h), 0)
        iy0 = max(int((lo_y - y0) / h), 0)
        ix1 = min(int((hi_x - x0) / h), nx - 1)
        iy1 = min(int((hi_y - y0) / h), ny - 1)
        for ix in range(ix0, ix1 + 1):
            for iy in range(iy0, iy1 + 1):
                bn = ix * ny + iy
                for r in range(qstart[bn], qstart[bn + 1]):
                    t = qmember[r]
                    if min(qxy[t, 0], qxy[t, 2]) > hi_x or max(qxy[t, 0], qxy[t, 2]) < lo_x \
                            or min(qxy[t, 1], qxy[t, 3]) > hi_y or \
                            max(qxy[t, 1], qxy[t, 3]) < lo_y:
                        continue
                    if _query_meets(qxy, qends, t, i, j, positions):
                        return False
    return True


@njit(cache=True)
def _query_meets(qxy, qends, t, i, j, positions):
    """Query segment ``t`` meets the branch ``i``-``j`` (exact centres), or may."""
    u, v = qends[t, 0], qends[t, 1]
    if (u == i and v == j) or (u == j and v == i):
        return False
    ax, ay = positions[i, 0], positions[i, 1]
    bx, by = positions[j, 0], positions[j, 1]
    if u == i or u == j:
        if u == i:
            state = _along(ax, ay, bx, by, qxy[t, 2], qxy[t, 3])
        else:
            state = _along(bx, by, ax, ay, qxy[t, 2], qxy[t, 3])
    elif v == i or v == j:
        if v == i:
            state = _along(ax, ay, bx, by, qxy[t, 0], qxy[t, 1])
        else:
            state = _along(bx, by, ax, ay, qxy[t, 0], qxy[t, 1])
    else:
        state = _meet(ax, ay, bx, by, qxy[t, 0], qxy[t, 1], qxy[t, 2], qxy[t, 3])
    return state != 0


@njit(cache=True, parallel=True)
def _faces_ok(fstart, fvert, fxy, bounded, perim, pos_scale, positions, pts, idx,
              qxy, qends, x0, y0, h, nx, ny, qstart, qmember, margin):
    """Whether every face passes :func:`_face_scan` (one pass over the traced faces)."""
    nf = len(fstart) - 1
    bad = np.zeros(nf, dtype=np.bool_)
    for f in prange(nf):
        bad[f] = not _face_scan(f, fstart, fvert, fxy, bounded, perim, pos_scale, positions,
                                pts, idx, qxy, qends, x0, y0, h, nx, ny, qstart, qmember,
                                margin)
    return not bad.any()


_faces_ok_serial = njit(cache=True)(twin(_faces_ok.py_func, "_serial"))


@njit(cache=True)
def _outer_edges(fstart, fvert, bounded):
    """The edges (particle pairs) of the faces that are not bounded, in walk order."""
    n = 0
    for f in range(len(fstart) - 1):
        if not bounded[f]:
            n += fstart[f + 1] - fstart[f]
    out = np.empty((n, 2), dtype=np.int64)
    at = 0
    for f in range(len(fstart) - 1):
        if not bounded[f]:
            a, b = fstart[f], fstart[f + 1]
            for q in range(a, b):
                out[at, 0] = fvert[q]
                out[at, 1] = fvert[q + 1 if q + 1 < b else a]
                at += 1
    return out


@njit(cache=True)
def _bin_span(qxy, k, x0, y0, h, nx, ny):
    """The first and last bin (ix0, iy0, ix1, iy1) that segment ``k``'s box covers."""
    ix0 = max(min(int((min(qxy[k, 0], qxy[k, 2]) - x0) / h), nx - 1), 0)
    iy0 = max(min(int((min(qxy[k, 1], qxy[k, 3]) - y0) / h), ny - 1), 0)
    ix1 = max(min(int((max(qxy[k, 0], qxy[k, 2]) - x0) / h), nx - 1), 0)
    iy1 = max(min(int((max(qxy[k, 1], qxy[k, 3]) - y0) / h), ny - 1), 0)
    return ix0, iy0, ix1, iy1


@njit(cache=True)
def _query_bins(qxy, x0, y0, h, nx, ny):
    """Query segments registered in every bin their bounding box covers (CSR)."""
    count = np.zeros(nx * ny + 1, dtype=np.int64)
    for k in range(len(qxy)):
        ix0, iy0, ix1, iy1 = _bin_span(qxy, k, x0, y0, h, nx, ny)
        for ix in range(ix0, ix1 + 1):
            for iy in range(iy0, iy1 + 1):
                count[ix * ny + iy + 1] += 1
    start = np.cumsum(count)
    fill = start[:-1].copy()
    member = np.empty(start[-1], dtype=np.int64)
    for k in range(len(qxy)):
        ix0, iy0, ix1, iy1 = _bin_span(qxy, k, x0, y0, h, nx, ny)
        for ix in range(ix0, ix1 + 1):
            for iy in range(iy0, iy1 + 1):
                b = ix * ny + iy
                member[fill[b]] = k
                fill[b] += 1
    return start, member


def _certified(network, mask, edges, fstart, fvert, fxy, area, perim, contractible):
    """True where the traced faces prove that no two branches meet (the fast path).

    The argument: the faces are drawn with the angular order of the branches at every
    particle, so if every bounded face is a simple counter-clockwise polygon the drawing
    covers each point near every face, branch and particle once (it is locally one to
    one). In an open network with E backbone contacts, V particles on them and F face
    walks, each component has at least one face that is not counter-clockwise; exactly
    (F - E + V) / 2 such faces means every component is a sphere with one outer boundary
    (Euler). The drawing of each component is then one to one unless its outer boundary
    meets a branch, and two components overlap only if the outer boundary of one meets a
    branch of the other: so the outer boundaries, and the pruned branches that the faces
    do not see, are tested against every branch. In a periodic cell the faces must tile the
    cell exactly once (their areas sum to the cell's, to well within half of it).

    The pass reads the face corners in walk order (``fxy``, the branch vectors summed
    from each face's first centre); a corner there is within a bound of the true centre
    that grows with the face's length, and every test allows for it; pairs that the
    corners cannot settle are tested on the exact centres.
    """
    n_faces = len(area)
    bounded = contractible & (area > 0)
    pos = network.positions
    pos_scale = float(np.abs(pos).max()) if len(pos) else 0.0
    max_len = int(np.diff(fstart).max()) if n_faces else 0
    margin = 8.0 * (max_len + 1) * _EPS * (pos_scale + (float(perim.max()) if n_faces else 0.0))
    if network.cell is not None:
        if not contractible.all() or bounded.sum() != n_faces or not mask.all():
            return False
        cell_area = float(network.cell[0] * network.cell[1])
        if abs(float(area.sum()) - cell_area) > 0.5 * cell_area:
            return False
        qxy = np.zeros((0, 4))
        qends = np.zeros((0, 2), dtype=np.int64)
        grid = (0.0, 0.0, 1.0, 1, 1, np.zeros(2, dtype=np.int64), np.zeros(0, dtype=np.int64))
        faces_ok = _faces_ok if n_faces >= _PARALLEL_MIN else _faces_ok_serial
        return bool(faces_ok(fstart, fvert, fxy, bounded, perim, pos_scale, pos, fxy,
                              np.arange(len(fxy)), qxy, qends, *grid, margin))
    n_vertices = network.n_particles - network.n_rattlers  # each has 2 or more contacts
    n_outer = n_faces - int(bounded.sum())
    if 2 * n_outer != n_faces - len(edges) + n_vertices:
        return False
    # query segments: the outer boundaries' edges and the pruned contacts
    qends = np.concatenate([_outer_edges(fstart, fvert, bounded), network.contacts[~mask]])
    qxy = np.ascontiguousarray(np.concatenate([pos[qends[:, 0]], pos[qends[:, 1]]], axis=1))
    if len(qxy):
        lo = qxy.reshape(-1, 2).min(axis=0) - margin
        hi = qxy.reshape(-1, 2).max(axis=0) + margin
        extent = np.maximum(np.abs(qxy[:, 2] - qxy[:, 0]), np.abs(qxy[:, 3] - qxy[:, 1]))
        # fine bins, so that most branches find theirs empty; no more bins than contacts
        h = max(2.0 * float(extent.mean()),
                float(np.sqrt((hi - lo).prod() / max(network.n_contacts, 1))),
                float((hi - lo).max()) / 65536.0)
        if not h > 0:
            h = 1.0
        nx = int((hi[0] - lo[0]) / h) + 1
        ny = int((hi[1] - lo[1]) / h) + 1
        qstart, qmember = _query_bins(qxy, lo[0], lo[1], h, nx, ny)
        grid = (float(lo[0]), float(lo[1]), h, nx, ny, qstart, qmember)
        # the pruned contacts among themselves and against the outer edges
        among = _hits(np.arange(len(qxy)), qxy, _boxes(qxy), qends,
                      np.arange(len(qxy), dtype=np.int64), np.ones(len(qxy), dtype=bool))
        if len(among):
            return False
    else:
        grid = (0.0, 0.0, 1.0, 1, 1, np.zeros(2, dtype=np.int64), np.zeros(0, dtype=np.int64))
    faces_ok = _faces_ok if n_faces >= _PARALLEL_MIN else _faces_ok_serial
    return bool(faces_ok(fstart, fvert, fxy, bounded, perim, pos_scale, pos, pos, fvert,
                          qxy, qends, *grid, margin))


def crossings_of_faces(network, mask, edges, fstart, fvert, fxy, area, perim, contractible):
    """Crossing branch pairs of ``network``, given the faces that find_loops traced.

    The faces certify a network without crossings at little cost (see
    :func:`_certified`); only where they cannot is the full test
    :func:`find_crossings` run.

    Parameters
    ----------
    network : ContactNetwork
    mask : (M,) bool ndarray
        The backbone contacts (``network.backbone_contacts``) whose faces were traced.
    edges : (E, 2) int32 ndarray
        Those contacts, particle indices.
    fstart, fvert, fxy, area, perim : ndarray
        The traced faces (``_kernels.trace_faces``): CSR offsets (F + 1,), vertices in
        walk order (2E,), unwrapped corners (2E, 2), signed areas (F,) and perimeters (F,)
        in the network's units.
    contractible : (F,) bool ndarray
        Faces that close in the plane (every face of an open network; in a periodic cell
        those that do not wrap the torus).

    Returns
    -------
    (K, 2) int64 ndarray
        As :func:`find_crossings`: pairs of contact indices (rows of
        ``network.contacts``); empty for a network that is planar as drawn.
    """
    _threads.prefer_openmp()  # the face checks run threaded kernels
    if _certified(network, mask, edges, fstart, fvert, fxy, area, perim, contractible):
        return np.zeros((0, 2), dtype=np.int64)
    return find_crossings(network)


def crossing_message(network, crossings):
    """One sentence naming the first crossing pair (by particle ids) and the count.

    Parameters
    ----------
    network : ContactNetwork
    crossings : (K, 2) int ndarray
        Crossing pairs of contact indices, K >= 1 (:func:`find_crossings`).

    Returns
    -------
    str
        The error message of :func:`mesoloop.network.find_loops`.
    """
    (a, b), (c, d) = crossing_ids(network, crossings[:1])[0].tolist()
    n = len(crossings)
    more = "" if n == 1 else f" ({n} crossing pairs in all)"
    return (f"the branches {a}-{b} and {c}-{d} cross{more}: contact loops need a network "
            "whose branches (centre to centre) do not cross; to trace them anyway and list "
            "the crossings in summary.json, allow crossings (mesoloop network "
            "--allow-crossings, or find_loops(..., allow_crossings=True))")


def crossing_ids(network, crossings):
    """The crossing pairs as particle ids.

    Parameters
    ----------
    network : ContactNetwork
    crossings : (K, 2) array_like of int
        Crossing pairs of contact indices (:func:`find_crossings`).

    Returns
    -------
    (K, 2, 2) int64 ndarray
        ``[[i, j], [k, l]]`` per pair: the particle ids of the two branches.
    """
    crossings = np.asarray(crossings, dtype=np.int64).reshape(-1, 2)
    return network.ids[network.contacts[crossings]]

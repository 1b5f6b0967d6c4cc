"""Compiled kernels of the network module (private; inputs are validated by the callers).

Half-edge conventions: contact ``e = (i, j)`` gives half-edge ``2e`` from i to j and ``2e + 1``
from j to i, so the twin of ``h`` is ``h ^ 1``. Around each particle the outgoing half-edges
are sorted counter-clockwise by angle; walking ``next(h)`` = the half-edge just *before*
``twin(h)`` in that order keeps the face on the left, so bounded faces come out
counter-clockwise (positive area) and the outer boundary of a component clockwise.

Tracing is split so that only the pointer chase is serial: the successors ``next(h)`` and
the per-face geometry are computed in parallel (``prange``), each iteration writing only its
own entries, so results do not depend on the thread count.
"""

import numpy as np
from numba import njit, prange

from .._jit import twin

__all__ = []  # private

#: Below this many contacts the face kernels run their serial builds: threads gain nothing
#: on small networks, and a threaded kernel costs about three times its serial twin to
#: compile (the first call after an install pays it).
PARALLEL_MIN = 50_000


@njit(cache=True)
def csr_adjacency(n, edges):
    """Neighbour lists in CSR form: ``nbr[start[v]:start[v+1]]`` are v's neighbours."""
    deg = np.zeros(n + 1, dtype=np.int64)
    for e in range(len(edges)):
        deg[edges[e, 0] + 1] += 1
        deg[edges[e, 1] + 1] += 1
    start = np.cumsum(deg)
    fill = start[:-1].copy()
    nbr = np.empty(2 * len(edges), dtype=np.int64)
    for e in range(len(edges)):
        u = edges[e, 0]
        v = edges[e, 1]
        nbr[fill[u]] = v
        fill[u] += 1
        nbr[fill[v]] = u
        fill[v] += 1
    return start, nbr


@njit(cache=True)
def prune(n, edges):
    """Peel particles of degree < 2 until none is left; return the mask of removed ones.

    A stack-based peel: each removal lowers its neighbours' degrees, so a dangling chain
    goes particle by particle in O(N + M) overall.
    """
    start, nbr = csr_adjacency(n, edges)
    # a loop, not np.diff: numba compiles np.diff for seconds
    deg = np.empty(n, dtype=np.int64)
    for v in range(n):
        deg[v] = start[v + 1] - start[v]
    removed = np.zeros(n, dtype=np.bool_)
    stack = np.empty(n, dtype=np.int64)
    top = 0
    for v in range(n):
        if deg[v] < 2:
            removed[v] = True
            stack[top] = v
            top += 1
    while top > 0:
        top -= 1
        v = stack[top]
        for k in range(start[v], start[v + 1]):
            u = nbr[k]
            if not removed[u]:
                deg[u] -= 1
                if deg[u] < 2:
                    removed[u] = True
                    stack[top] = u
                    top += 1
    return removed


@njit(cache=True)
def _pseudo_angle(dx, dy):
    """A strictly increasing function of the angle of (dx, dy), in [0, 4).

    Sorting by it orders branches exactly as sorting by ``atan2`` (up to where the cycle
    starts, which the walk does not care about), at a fraction of the cost.
    """
    ax = abs(dx)
    ay = abs(dy)
    s = ax + ay
    if s == 0:
        return 0.0
    if dy >= 0:
        return dy / s if dx >= 0 else 2.0 - dy / s
    return 4.0 - ay / s if dx >= 0 else 2.0 + ay / s


@njit(cache=True, parallel=True)
def next_half_edges(n, edges, branch):
    """``nxt[h]``: the half-edge after ``h`` on the face to the left of ``h``.

    Outgoing half-edges are grouped by vertex (CSR) and sorted counter-clockwise by angle;
    the successor of ``h = u -> v`` is the half-edge just before ``twin(h)`` around ``v``.
    """
    m = len(edges)
    nh = 2 * m
    deg = np.zeros(n + 1, dtype=np.int64)
    for e in range(m):
        deg[edges[e, 0] + 1] += 1
        deg[edges[e, 1] + 1] += 1
    start = np.cumsum(deg)
    fill = start[:-1].copy()
    # 32-bit half-edge ids halve the memory traffic of the random accesses (callers keep
    # 2M below 2**31)
    order = np.empty(nh, dtype=np.int32)
    for e in range(m):
        u = edges[e, 0]
        order[fill[u]] = 2 * e
        fill[u] += 1
        v = edges[e, 1]
        order[fill[v]] = 2 * e + 1
        fill[v] += 1
    angle = np.empty(nh, dtype=np.float64)
    for e in prange(m):
        angle[2 * e] = _pseudo_angle(branch[e, 0], branch[e, 1])
        angle[2 * e + 1] = _pseudo_angle(-branch[e, 0], -branch[e, 1])
    nxt = np.empty(nh, dtype=np.int32)
    # Degrees are small (a handful of contacts): insertion sort per vertex block. Around v
    # with outgoing o_0 .. o_{d-1} counter-clockwise, the walk arriving along twin(o_k)
    # leaves along o_{k-1}; each vertex writes only the successors of its incoming edges.
    for v in prange(n):
        a = start[v]
        b = start[v + 1]
        for k in range(a + 1, b):
            hk = order[k]
            ak = angle[hk]
            q = k - 1
            while q >= a and angle[order[q]] > ak:
                order[q + 1] = order[q]
                q -= 1
            order[q + 1] = hk
        for k in range(a, b):
            prev = order[k - 1] if k > a else order[b - 1]
            nxt[order[k] ^ 1] = prev
    return nxt


_next_half_edges_serial = njit(cache=True)(twin(next_half_edges.py_func, "_serial"))


@njit(cache=True)
def _label_faces(nxt):
    """Walk ``nxt`` once: half-edges of each face in walk order (CSR)."""
    nh = len(nxt)
    done = np.zeros(nh, dtype=np.bool_)
    fh = np.empty(nh, dtype=np.int32)
    fstart = np.empty(nh + 1, dtype=np.int64)
    fstart[0] = 0
    nf = 0
    k = 0
    for h0 in range(nh):
        if done[h0]:
            continue
        h = h0
        while not done[h]:
            done[h] = True
            fh[k] = h
            k += 1
            h = nxt[h]
        nf += 1
        fstart[nf] = k
    return fstart[: nf + 1], fh


@njit(cache=True)
def sort_head(x, n):
    """Sort ``x[:n]`` in place, ascending: insertion sort for a few items, heapsort beyond
    (O(n log n) without recursion).

    Written out rather than ``np.sort``: numba compiles its sort for seconds per dtype,
    most of the first call of the loop finder, for arrays that are nearly always a
    handful of items here. Callers pass ``n`` as an int64 variable: a literal would be a
    specialisation of its own (numba compiles once per literal value).
    """
    if n <= 16:
        for k in range(1, n):
            v = x[k]
            q = k - 1
            while q >= 0 and x[q] > v:
                x[q + 1] = x[q]
                q -= 1
            x[q + 1] = v
        return
    # heapsort: heapify, then move the largest to the end one by one
    for root in range(n // 2 - 1, -1, -1):
        _sift_down(x, root, n)
    for end in range(n - 1, 0, -1):
        v = x[0]
        x[0] = x[end]
        x[end] = v
        _sift_down(x, np.int64(0), end)


@njit(cache=True)
def _sift_down(x, root, n):
    """Restore the max-heap below ``root`` of the heap ``x[:n]``."""
    while True:
        child = 2 * root + 1
        if child >= n:
            return
        if child + 1 < n and x[child + 1] > x[child]:
            child += 1
        if x[root] >= x[child]:
            return
        v = x[root]
        x[root] = x[child]
        x[child] = v
        root = child


@njit(cache=True)
def _has_repeat(fvert, a, b):
    if b - a <= 32:
        for i in range(a, b):
            for j in range(i + 1, b):
                if fvert[i] == fvert[j]:
                    return True
        return False
    srt = fvert[a:b].copy()
    sort_head(srt, np.int64(len(srt)))
    for i in range(1, len(srt)):
        if srt[i] == srt[i - 1]:
            return True
    return False


def trace_faces(n, edges, branch, positions):
    """Trace every face of the embedded graph by half-edge walking.

    Parameters
    ----------
    n : int
        Number of vertices.
    edges : int64 (M, 2)
    branch : float64 (M, 2)
        Vector from ``edges[e, 0]`` to ``edges[e, 1]`` (minimum image in a periodic cell).
    positions : float64 (n, 2)
        Vertex positions; each face's polygon starts at its first vertex and follows the
        branch vectors, so faces across a periodic boundary come out unwrapped.

    Returns
    -------
    fstart : int64 (F+1,)  CSR offsets of each face into ``fvert``/``fxy``
    fvert : int64 (2M,)   vertices of each face in walk order
    fxy : float64 (2M, 2) unwrapped polygon vertices
    area : float64 (F,)   signed area (> 0 counter-clockwise)
    perim : float64 (F,)
    closure : float64 (F,) length of the summed branch vectors (0 for a contractible face)
    repeated : bool (F,)  the walk visits some vertex twice (pinch or bridge)

    Threaded from :data:`PARALLEL_MIN` contacts on, serial below: the same numbers.
    """
    kernel = _trace_faces_threads if len(edges) >= PARALLEL_MIN else _trace_faces_serial
    return kernel(n, edges, branch, positions)


def _trace_faces(n, edges, branch, positions):
    nxt = next_half_edges(n, edges, branch)
    fstart, fh = _label_faces(nxt)
    nf = len(fstart) - 1
    nh = len(fh)
    fvert = np.empty(nh, dtype=np.int32)
    fxy = np.empty((nh, 2), dtype=np.float64)
    area = np.empty(nf, dtype=np.float64)
    perim = np.empty(nf, dtype=np.float64)
    closure = np.empty(nf, dtype=np.float64)
    repeated = np.zeros(nf, dtype=np.bool_)
    # The geometry of each face is independent of the others: one face per iteration.
    for f in prange(nf):
        a = fstart[f]
        b = fstart[f + 1]
        h = fh[a]
        u0 = edges[h >> 1, 0] if (h & 1) == 0 else edges[h >> 1, 1]
        x0 = positions[u0, 0]
        y0 = positions[u0, 1]
        # shoelace relative to the first vertex, for accuracy far from the origin
        x = 0.0
        y = 0.0
        a2 = 0.0
        per = 0.0
        for k in range(a, b):
            h = fh[k]
            e = h >> 1
            if (h & 1) == 0:
                u = edges[e, 0]
                dx = branch[e, 0]
                dy = branch[e, 1]
            else:
                u = edges[e, 1]
                dx = -branch[e, 0]
                dy = -branch[e, 1]
            fvert[k] = u
            fxy[k, 0] = x0 + x
            fxy[k, 1] = y0 + y
            a2 += x * dy - y * dx  # x_k y_{k+1} - x_{k+1} y_k
            per += np.sqrt(dx * dx + dy * dy)
            x += dx
            y += dy
        area[f] = 0.5 * a2
        perim[f] = per
        closure[f] = np.sqrt(x * x + y * y)
        repeated[f] = _has_repeat(fvert, a, b)
    return fstart, fvert, fxy, area, perim, closure, repeated


_trace_faces_threads = njit(cache=True, parallel=True)(twin(_trace_faces, "_threads"))
_trace_faces_serial = njit(cache=True)(
    twin(_trace_faces, "_serial", next_half_edges=_next_half_edges_serial))


@njit(cache=True)
def _segment_dist2(px, py, x0, y0, x1, y1):
    """Squared distance from point (px, py) to the segment (x0, y0)-(x1, y1)."""
    ex = x1 - x0
    ey = y1 - y0
    ll = ex * ex + ey * ey
    t = 0.0
    if ll > 0:
        t = ((px - x0) * ex + (py - y0) * ey) / ll
        t = min(1.0, max(0.0, t))
    dx = px - (x0 + t * ex)
    dy = py - (y0 + t * ey)
    return dx * dx + dy * dy


@njit(cache=True)
def _min_dist_to_edges(px, py, xy, a, b):
    best = np.inf
    for q in range(a, b):
        r = q + 1 if q + 1 < b else a
        d = _segment_dist2(px, py, xy[q, 0], xy[q, 1], xy[r, 0], xy[r, 1])
        if d < best:
            best = d
    return np.sqrt(best)


@njit(cache=True)
def _centroid(xy, a, b):
    """Area centroid and area of the polygon ``xy[a:b]`` (relative to its first vertex)."""
    k = b - a
    cx = 0.0
    cy = 0.0
    a2 = 0.0
    x0 = xy[a, 0]
    y0 = xy[a, 1]
    for q in range(k):
        i = a + q
        j = a + (q + 1) % k
        xi = xy[i, 0] - x0
        yi = xy[i, 1] - y0
        xj = xy[j, 0] - x0
        yj = xy[j, 1] - y0
        cr = xi * yj - xj * yi
        a2 += cr
        cx += (xi + xj) * cr
        cy += (yi + yj) * cr
    if a2 == 0:
        return x0, y0, 0.0
    return x0 + cx / (3.0 * a2), y0 + cy / (3.0 * a2), 0.5 * a2


def interior_points(fstart, fxy, faces, levels):
    """A point well inside each polygon in ``faces``.

    The area centroid is taken when it lies inside and at least half the polygon's mean
    inradius ``2 A / P`` from its boundary (as for nearly every loop of a packing). Otherwise the
    candidates are the midpoints of the inside intervals of horizontal scan lines at
    ``levels`` heights, and the one farthest from the boundary wins; this works where the
    centroid falls outside or near an edge of a non-convex loop.

    Threaded from :data:`PARALLEL_MIN` faces on, serial below: the same numbers.
    """
    kernel = (_interior_points_threads if len(faces) >= PARALLEL_MIN
              else _interior_points_serial)
    return kernel(fstart, fxy, faces, levels)


def _interior_points(fstart, fxy, faces, levels):
    out = np.empty((len(faces), 2), dtype=np.float64)
    for t in prange(len(faces)):
        f = faces[t]
        a = fstart[f]
        b = fstart[f + 1]
        gx, gy, ar = _centroid(fxy, a, b)
        if b - a == 3 and ar > 0:
            # a triangle's centroid is a third of each height from that side, which is
            # always more than A / P (P > 2 x the longest side): no test needed
            out[t, 0] = gx
            out[t, 1] = gy
            continue
        per = 0.0
        for q in range(a, b):
            r = q + 1 if q + 1 < b else a
            per += np.hypot(fxy[r, 0] - fxy[q, 0], fxy[r, 1] - fxy[q, 1])
        if ar > 0 and point_in_polygon(gx, gy, fxy, a, b):
            if _min_dist_to_edges(gx, gy, fxy, a, b) >= ar / per:
                out[t, 0] = gx
                out[t, 1] = gy
                continue
        xs = np.empty(b - a + 1, dtype=np.float64)
        ymin = np.inf
        ymax = -np.inf
        for q in range(a, b):
            ymin = min(ymin, fxy[q, 1])
            ymax = max(ymax, fxy[q, 1])
        best = -1.0
        bx = fxy[a, 0]
        by = fxy[a, 1]
        for lev in range(levels):
            # irrational-ish offsets keep scan lines off the vertices
            yl = ymin + (ymax - ymin) * (lev + 0.5 + 0.0137 * (lev + 1)) / levels
            nx = 0
            for q in range(a, b):
                r = q + 1 if q + 1 < b else a
                y1 = fxy[q, 1]
                y2 = fxy[r, 1]
                if (y1 <= yl) != (y2 <= yl):
                    x1 = fxy[q, 0]
                    x2 = fxy[r, 0]
                    xs[nx] = x1 + (yl - y1) * (x2 - x1) / (y2 - y1)
                    nx += 1
            if nx < 2:
                continue
            sort_head(xs, np.int64(nx))
            for s in range(0, nx - 1, 2):
                mx = 0.5 * (xs[s] + xs[s + 1])
                d = _min_dist_to_edges(mx, yl, fxy, a, b)
                if d > best:
                    best = d
                    bx = mx
                    by = yl
        out[t, 0] = bx
        out[t, 1] = by
    return out


_interior_points_threads = njit(cache=True, parallel=True)(
    twin(_interior_points, "_threads"))
_interior_points_serial = njit(cache=True)(twin(_interior_points, "_serial"))


@njit(cache=True)
def gather_faces(fstart, fvert, faces, deg):
    """CSR of the selected faces' vertices, and each face's count of junctions.

    Returns ``offsets`` (len(faces)+1,), ``members`` (flat vertex ids in walk order) and
    ``junctions`` (vertices of degree >= 3 on each walk).
    """
    nf = len(faces)
    offsets = np.zeros(nf + 1, dtype=np.int64)
    for t in range(nf):
        f = faces[t]
        offsets[t + 1] = offsets[t] + fstart[f + 1] - fstart[f]
    members = np.empty(offsets[nf], dtype=np.int64)
    junctions = np.zeros(nf, dtype=np.int64)
    for t in range(nf):
        f = faces[t]
        o = offsets[t]
        c = 0
        for q in range(fstart[f], fstart[f + 1]):
            v = fvert[q]
            members[o] = v
            o += 1
            if deg[v] >= 3:
                c += 1
        junctions[t] = c
    return offsets, members, junctions


@njit(cache=True)
def point_in_polygon(px, py, xy, a, b):
    """Even-odd rule: is (px, py) inside the polygon ``xy[a:b]``?"""
    inside = False
    for q in range(a, b):
        r = q + 1 if q + 1 < b else a
        y1 = xy[q, 1]
        y2 = xy[r, 1]
        if (y1 <= py) != (y2 <= py):
            xc = xy[q, 0] + (py - y1) * (xy[r, 0] - xy[q, 0]) / (y2 - y1)
            if xc > px:
                inside = not inside
    return inside


@njit(cache=True)
def draw_segments(cover, p0, p1, widths, antialias):
    """Coverage of thick segments: max over segments of the pixel's covered fraction.

    Coverage is the box-filtered distance to the segment (clip(w/2 + 1/2 - d, 0, 1)) with
    antialiasing, or ``d <= w/2`` without; taking the maximum (not the sum) keeps joints and
    crossings from darkening beyond black.
    """
    h, w = cover.shape
    for s in range(len(widths)):
        x0 = p0[s, 0]
        y0 = p0[s, 1]
        x1 = p1[s, 0]
        y1 = p1[s, 1]
        half = 0.5 * widths[s]
        pad = half + 1.0
        c0 = max(0, int(np.floor(min(x0, x1) - pad)))
        c1 = min(w - 1, int(np.ceil(max(x0, x1) + pad)))
        r0 = max(0, int(np.floor(min(y0, y1) - pad)))
        r1 = min(h - 1, int(np.ceil(max(y0, y1) + pad)))
        for r in range(r0, r1 + 1):
            for c in range(c0, c1 + 1):
                d = np.sqrt(_segment_dist2(c, r, x0, y0, x1, y1))
                if antialias:
                    v = min(1.0, max(0.0, half + 0.5 - d))
                else:
                    v = 1.0 if d <= half else 0.0
                if v > cover[r, c]:
                    cover[r, c] = v

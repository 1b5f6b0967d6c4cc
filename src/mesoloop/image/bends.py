"""Bend-aware side counts: particles with two contacts on a loop's boundary.

A particle with only two contacts is where one contact line turns into the next; only two
domains meet there, so the Q-Y test (which needs three) cannot see it. In Image III each
domain is, to within a pixel, the polygon through the centres of the particles around the
loop, so its bends are vertices of its outline that are not junctions. For each domain:

1. its outer boundary is traced (Moore neighbour tracing) into a closed chain of pixels;
2. the Q-Y corners it received are anchored on the chain (nearest chain pixel);
3. each stretch of chain between two consecutive anchors is simplified by Douglas-Peucker
   with tolerance ``tolerance`` pixels; the kept interior points are candidate bends;
4. consecutive candidates closer than a line width (plus twice the tolerance) are one
   bend (a rounded turn) turning by the sum of their signed angles;
5. a candidate is a bend when the outline turns there by at least ``min_angle`` degrees
   (between the simplified segments before and after it), and it is farther than
   ``tolerance`` + 1 pixels from every anchor.

A domain with fewer than two corners gets extra anchors at the chain points farthest apart,
counted as bends when they pass steps 4-5. A particle whose two contacts are collinear (turning
angle below ``min_angle``) leaves no trace in the image and is not found.
"""

import numpy as np

from ..errors import InputError
from . import _kernels

__all__ = ["count_bends", "DEFAULT_BEND_TOLERANCE", "DEFAULT_BEND_MIN_ANGLE"]

#: Douglas-Peucker tolerance in pixels.
DEFAULT_BEND_TOLERANCE = 2.0
#: Smallest turning angle (degrees) of the outline at a bend.
DEFAULT_BEND_MIN_ANGLE = 20.0


def _turn(prev, cur, nxt):
    """Signed turning angle (degrees) of the chain prev -> cur -> nxt."""
    a = cur - prev
    b = nxt - cur
    if not (a.any() and b.any()):
        return 0.0
    return float(np.degrees(np.arctan2(a[0] * b[1] - a[1] * b[0], a @ b)))


def _simplify(pts, anchors, tol, keep, stack):
    """Indices of the Douglas-Peucker vertices of the closed chain ``pts`` through anchors."""
    n = len(pts)
    keep[:n] = False
    # contiguous copies: the columns of pts are strided views, and a kernel called with
    # both layouts (here and with the rolled copies below) compiles twice
    xr = np.ascontiguousarray(pts[:, 0])
    xc = np.ascontiguousarray(pts[:, 1])
    m = len(anchors)
    for k in range(m):
        a = anchors[k]
        b = anchors[(k + 1) % m]
        if b <= a:
            b += n
        if b - a < 2:
            keep[a % n] = True
            continue
        if b < n:
            _kernels.douglas_peucker(xr, xc, a, b, tol, keep, stack)
        else:
            # wrap around the start of the chain: work on a rolled copy
            seg = np.concatenate([np.arange(a, n), np.arange(0, b - n + 1)])
            sub_r = xr[seg].copy()
            sub_c = xc[seg].copy()
            kk = np.zeros(len(seg), dtype=np.bool_)
            _kernels.douglas_peucker(sub_r, sub_c, 0, len(seg) - 1, tol, kk, stack)
            keep[seg[kk]] = True
    return np.flatnonzero(keep[:n])


def _check_bend_args(labels, tolerance, min_angle, line):
    """The arguments of :func:`count_bends` checked; the line mask (all False if None)."""
    if labels.dtype != np.int32 or labels.ndim != 2:
        raise InputError("labels must be a 2-D int32 array (Image III)")
    if not tolerance > 0:
        raise InputError(f"bend tolerance must be > 0 pixels, not {tolerance}")
    if not 0 <= min_angle < 180:
        raise InputError(f"bend min_angle must be in [0, 180) degrees, not {min_angle}")
    if line is None:
        return np.broadcast_to(np.zeros((1, 1), bool), labels.shape)
    if line.shape != labels.shape or line.dtype != bool:
        raise InputError("line mask must be a bool array of the labels' shape")
    return line


class _Buffers:
    """Work arrays for one outline, grown on demand (never sized by the outer region)."""

    def __init__(self):
        self.cap = 0

    def get(self, size):
        if self.cap < size:
            self.cap = size
            self.r, self.c = np.empty(size, np.int64), np.empty(size, np.int64)
            self.keep = np.zeros(size, np.bool_)
            self.stack = np.empty((size, 2), np.int64)
        return self.r, self.c, self.keep, self.stack


def _outline(labels, line, g, start, area, buffers):
    """The traced outline of domain ``g`` as (row, col) points, or None under 3 points."""
    r0, c0 = start
    # an outline visits each boundary pixel at most 4 times: start from a compact
    # shape's perimeter and grow to that bound only when the trace overflows
    size = int(16 * np.sqrt(area) + 64)
    while True:
        buf_r, buf_c, _, _ = buffers.get(size)
        m = _kernels.trace_outline(labels, line, g, r0, c0, buf_r, buf_c)
        if m > 0 or size >= 4 * area + 16:
            break
        size = min(2 * size, int(4 * area + 16))
    if m < 3:
        return None
    return np.column_stack([buf_r[:m], buf_c[:m]]).astype(np.float64)


def _anchors(pts, cxy):
    """Outline points where the simplification is pinned: the nearest to each corner
    (``real``), plus the farthest-apart points where fewer than two corners are."""
    if len(cxy):
        d2 = ((pts[None, :, :] - cxy[:, None, :]) ** 2).sum(axis=2)
        anchors = np.unique(d2.argmin(axis=1))
    else:
        anchors = np.zeros(0, np.int64)
    real = set(anchors.tolist())
    if len(anchors) == 0:
        a0 = 0
        a1 = int(((pts - pts[a0]) ** 2).sum(axis=1).argmax())
        a0 = int(((pts - pts[a1]) ** 2).sum(axis=1).argmax())
        anchors = np.unique([a0, a1])
    elif len(anchors) == 1:
        a1 = int(((pts - pts[anchors[0]]) ** 2).sum(axis=1).argmax())
        anchors = np.unique([anchors[0], a1])
    return anchors, real


def _candidates(verts, vpts, pts, real, cxy, near):
    """(vertex number, signed turning angle) of every simplified vertex that is not a
    junction and not close to one."""
    nv = len(verts)
    cand = []
    for k, v in enumerate(verts):
        if int(v) in real:
            continue
        if len(cxy) and np.min(np.hypot(*(cxy - pts[v]).T)) <= near:
            continue
        cand.append((k, _turn(vpts[k - 1], vpts[k], vpts[(k + 1) % nv])))
    return cand


def _merge_candidates(cand, vpts, merge, min_angle):
    """The bends among the candidates, as (col, row): a rounded bend (the outer side of a
    thick line's turn) gives two or three vertices close together, one bend turning by
    the sum of their angles."""
    found = []
    i = 0
    while i < len(cand):
        k0, total = cand[i]
        j = i + 1
        while j < len(cand) and cand[j][0] == cand[j - 1][0] + 1 and \
                np.hypot(*(vpts[cand[j][0]] - vpts[cand[j - 1][0]])) <= merge:
            total += cand[j][1]
            j += 1
        if abs(total) >= min_angle:
            kk = cand[(i + j - 1) // 2][0]
            found.append((vpts[kk, 1], vpts[kk, 0]))
        i = j
    return found


def count_bends(labels, corners, pairs, *, skip=(), tolerance=DEFAULT_BEND_TOLERANCE,
                min_angle=DEFAULT_BEND_MIN_ANGLE, exclusion=0.0, merge=0.0, line=None):
    """Bends (outline vertices that are not Q-Y corners) of each domain of Image III.

    Parameters
    ----------
    labels : ndarray of int32, shape (H, W)
        Image III.
    corners : ndarray of float64, shape (C, 2)
        Corner centroids (col, row).
    pairs : ndarray of int64, shape (P, 2)
        (corner, label) pairs from :func:`mesoloop.image.assign_corners`.
    skip : sequence of int
        Labels not to process (the outer region).
    tolerance : float
        Douglas-Peucker tolerance in pixels (> 0).
    min_angle : float
        Smallest turning angle in degrees (0..180).
    merge : float
        Consecutive candidates closer than ``merge + 2 * tolerance`` pixels make one bend
        (turning by the sum of their signed angles): the outer side of a thick line's
        turn is an arc.
    line : ndarray of bool, shape (H, W), optional
        Line pixels: when given, the outlines traced are those of the open interiors
        (Image I), an inset copy of the loop polygon with sharp corners at junctions;
        without it, those of Image III.
    exclusion : float
        Candidates closer than ``tolerance + 1 + exclusion`` pixels to a corner of the
        domain are not bends (the outline curves near a junction over about a line width).

    Returns
    -------
    counts : ndarray of int64, shape (n + 1,)
        Bends per label (index 0 unused).
    bends : ndarray of float64, shape (B, 2)
        (col, row) of every bend found (a bend shared by two domains appears twice).
    """
    line = _check_bend_args(labels, tolerance, min_angle, line)
    h, w = labels.shape
    n = int(labels.max())
    counts = np.zeros(n + 1, np.int64)
    first = np.full(n + 1, -1, np.int64)
    _kernels.first_pixels(labels, line, first)
    area = np.zeros(n + 1, np.int64)
    _kernels.label_sizes(labels, area)
    order = np.argsort(pairs[:, 1], kind="stable") if len(pairs) else np.zeros(0, np.int64)
    pl = pairs[order, 1] if len(pairs) else np.zeros(0, np.int64)
    starts = np.searchsorted(pl, np.arange(n + 2))
    skip = set(int(s) for s in skip)
    buffers = _Buffers()
    found = []
    near = tolerance + 1.0 + float(exclusion)
    merge = float(merge) + 2.0 * tolerance
    for g in range(1, n + 1):
        if g in skip or first[g] < 0:
            continue
        pts = _outline(labels, line, g, divmod(int(first[g]), w), area[g], buffers)
        if pts is None:
            continue
        cids = pairs[order[starts[g]:starts[g + 1]], 0]
        cxy = corners[cids][:, ::-1] if len(cids) else np.zeros((0, 2))  # (row, col)
        anchors, real = _anchors(pts, cxy)
        _, _, keep, stack = buffers.get(len(pts))
        verts = _simplify(pts, anchors, tolerance, keep, stack)
        if len(verts) < 3:
            continue
        vpts = pts[verts]
        cand = _candidates(verts, vpts, pts, real, cxy, near)
        bends = _merge_candidates(cand, vpts, merge, min_angle)
        found.extend(bends)
        counts[g] = len(bends)
    return counts, (np.array(found, dtype=np.float64).reshape(-1, 2))

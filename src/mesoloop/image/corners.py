"""Q-Y corners (the paper's 2.2 and 2.3): corner pixels, corners, corners per domain.

Reading of Figure 7 and eq. 6 used here (see docs/image.md): the four pixels N_i^k around
the target pixel N_i are the ones at distance ``d`` up, down, left and right of it.
Step 1 keeps N_i when at least two of them have a grey value (label) different from
g_i. Step 2, eq. 6, forms the differences g_i - g_i^k and asks max != min != 0 over the
non-zero differences, i.e. the differing probes carry at least two *distinct* labels: N_i
sees two or more domains other than its own, which happens only where three or more
domains meet. Step 3: the pixels passing both are the corner pixels (Image IV).
"""

import numpy as np

from ..config import AnalysisConfig
from ..errors import InputError
from . import _kernels

__all__ = ["qy_corner_pixels", "group_corners", "merge_corners", "assign_corners",
           "corner_centroids", "corner_multiplicity", "DEFAULT_PROBE"]

#: Probe distance d (pixels) of the Q-Y test.
DEFAULT_PROBE = AnalysisConfig.probe


def _check_labels(labels):
    if not isinstance(labels, np.ndarray) or labels.dtype != np.int32 or labels.ndim != 2:
        raise InputError("labels must be a 2-D int32 array (Image III)")


def qy_corner_pixels(labels, d=DEFAULT_PROBE):
    """Image IV: the Q-Y corner pixels of a label image without lines (Image III).

    Parameters
    ----------
    labels : ndarray of int32, shape (H, W)
        One label per domain (Image III); 0 counts as "no domain".
    d : int
        Distance in pixels from the target pixel to its four probes (up, down, left,
        right).

    Returns
    -------
    ndarray of bool, shape (H, W)
        True on corner pixels: pixels whose four probes carry at least two distinct
        labels other than their own.
    """
    _check_labels(labels)
    d = int(d)
    if d < 1:
        raise InputError(f"probe distance d must be >= 1 pixel, not {d}")
    out = np.empty(labels.shape, dtype=bool)
    _kernels.qy_corner_pixels(labels, d, out)
    return out


def group_corners(mask):
    """Image V: adjacent (8-connected) corner pixels make one corner.

    Parameters
    ----------
    mask : ndarray of bool, shape (H, W)
        Corner pixels (Image IV); not modified.

    Returns
    -------
    pixels : ndarray of int64, shape (K,)
        Flat (row-major) indices of the corner pixels, sorted.
    ids : ndarray of int32, shape (K,)
        Corner number 0..C-1 of each corner pixel.
    n : int
        Number of corners C.
    """
    if not isinstance(mask, np.ndarray) or mask.dtype != bool or mask.ndim != 2:
        raise InputError("corner mask must be a 2-D bool array")
    pix = np.flatnonzero(mask).astype(np.int64)
    ids = np.full(pix.size, -1, dtype=np.int32)
    if pix.size == 0:
        return pix, ids, 0
    work = mask.copy()
    stack = np.empty(pix.size, dtype=np.int64)
    n = _kernels.group_pixels(pix, mask.shape[1], work, ids, stack)
    return pix, ids, int(n)


def corner_centroids(pixels, ids, n, width):
    """Centroid (col, row) of each corner.

    Parameters
    ----------
    pixels : (P,) int ndarray
        Flat indices (row * width + col) of the corner pixels.
    ids : (P,) int ndarray
        The corner each pixel belongs to, in [0, n).
    n : int
        Number of corners.
    width : int
        Image width, pixels.

    Returns
    -------
    (n, 2) float64 ndarray
        ``(col, row)`` of each corner's centroid, pixels.
    """
    if n == 0:
        return np.zeros((0, 2))
    rr = (pixels // width).astype(np.float64)
    cc = (pixels % width).astype(np.float64)
    cnt = np.bincount(ids, minlength=n)
    return np.column_stack([np.bincount(ids, cc, n) / cnt, np.bincount(ids, rr, n) / cnt])


def merge_corners(ids, centroids, radius):
    """Merge corners whose centroids are closer than ``radius`` pixels (single linkage).

    Where four or more contact lines meet, the domains of Image III can meet at two
    triple points a little apart (the line's own width apart, more for sharp angles); both
    belong to one junction.

    Parameters
    ----------
    ids : ndarray of int32, shape (K,)
        Corner number of each corner pixel.
    centroids : ndarray, shape (C, 2)
    radius : float
        Merge distance in pixels (0: no merging).

    Returns
    -------
    ids : ndarray of int32, shape (K,)
        New corner numbers 0..C'-1.
    n : int
        C'.
    """
    n = len(centroids)
    if n < 2 or radius <= 0:
        return ids, n
    radius = float(radius)
    x = np.ascontiguousarray(centroids[:, 0], dtype=np.float64)
    y = np.ascontiguousarray(centroids[:, 1], dtype=np.float64)
    # cells a hair wider than radius, from the points' bounding box: the pairs within
    # radius (by <=, as scipy's cKDTree.query_pairs, which this replaces to keep scipy's
    # import out of the default path) then lie in the same or neighbouring cells even
    # after rounding (and at least a millionth of the extent, so that a tiny radius keeps
    # the cell keys within int64: any side >= radius finds the same pairs)
    extent = max(float(np.ptp(x)), float(np.ptp(y)))
    side = max(radius * (1.0 + 1e-6), extent * 1e-6)
    cx = np.floor((x - x.min()) / side).astype(np.int64)
    cy = np.floor((y - y.min()) / side).astype(np.int64)
    ncols = int(cx.max()) + 1
    key = cy * ncols + cx
    order = np.argsort(key, kind="stable")
    comp = np.empty(n, np.int64)
    nc = _kernels.merge_close_points(x, y, radius, key, order, ncols, comp)
    if nc == n:
        return ids, n
    return comp[ids].astype(np.int32), int(nc)


def assign_corners(labels, pixels, ids, n_corners, grow=1):
    """Image VI: each corner grown into the domains around it.

    A corner is given to every domain that holds one of its pixels or a pixel within
    ``grow`` steps (4-neighbourhood) of one.

    Parameters
    ----------
    labels : ndarray of int32, shape (H, W)
        Image III.
    pixels, ids, n_corners
        From :func:`group_corners`.
    grow : int
        Growth in pixels (0: only the corner's own pixels).

    Returns
    -------
    pairs : ndarray of int64, shape (P, 2)
        Unique (corner, label) pairs, label > 0.
    """
    _check_labels(labels)
    grow = int(grow)
    if grow < 0:
        raise InputError(f"grow must be >= 0 pixels, not {grow}")
    if len(pixels) == 0:
        return np.zeros((0, 2), np.int64)
    order = np.argsort(ids, kind="stable")
    cap = len(pixels) * (4 * grow + 1)
    out_c = np.empty(min(cap, 64 * max(n_corners, 1)), np.int64)
    out_l = np.empty_like(out_c)
    m = _kernels.corner_labels(labels, pixels.astype(np.int64), order, ids, grow, out_c, out_l)
    return np.column_stack([out_c[:m], out_l[:m]])


def corner_multiplicity(labels, centroids, pairs, radius):
    """How many times each domain's outline passes each corner.

    A loop that touches itself at a particle (a pinched loop: its walk visits that
    particle twice) has two separate sectors at that junction; the exact loops count the
    particle twice, and so does this. The labels are read on a circle of ``radius`` pixels
    around the corner (beyond the junction's own blob, short of the next junction).

    Parameters
    ----------
    labels : ndarray of int32, shape (H, W)
        Image III.
    centroids : ndarray, shape (C, 2)
        Corner centroids (col, row).
    pairs : ndarray of int64, shape (P, 2)
        (corner, label) pairs from :func:`assign_corners`.
    radius : float
        Circle radius in pixels (>= 1).

    Returns
    -------
    ndarray of int64, shape (P,)
        Sectors of the pair's domain around the pair's corner, at least 1.
    """
    _check_labels(labels)
    if len(pairs) == 0:
        return np.zeros(0, np.int64)
    radius = max(float(radius), 1.0)
    order = np.argsort(pairs[:, 0], kind="stable")
    pc = np.ascontiguousarray(pairs[order, 0])
    pl = np.ascontiguousarray(pairs[order, 1])
    nsamp = max(16, int(np.ceil(2 * np.pi * radius)))
    out = np.empty(len(pairs), np.int64)
    _kernels.sector_counts(labels, np.ascontiguousarray(centroids[:, 0], dtype=np.float64),
                           np.ascontiguousarray(centroids[:, 1], dtype=np.float64), radius,
                           nsamp, 2, pc, pl, out)
    res = np.empty_like(out)
    res[order] = out
    return res


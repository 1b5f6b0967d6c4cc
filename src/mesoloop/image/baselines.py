"""Baseline corner detectors on Image III, for the paper's Figure 9 comparison.

All three run on the greyscale-assigned image without lines (:func:`grey_assigned`: each
domain of Image III one grey value), as in the paper:

* FAST (Rosten and Drummond): :func:`skimage.feature.corner_fast` with
  :func:`skimage.feature.corner_peaks`.
* Harris (Harris and Stephens): :func:`skimage.feature.corner_harris` with
  :func:`skimage.feature.corner_peaks`.
* SUSAN (Smith and Brady 1997), our implementation (:func:`susan_corners`): circular mask
  of 37 pixels (radius 3.4), similarity exp(-((I - I0)/t)^6), USAN area n; response
  g - n where n < g = n_max / 2; a candidate is kept when its USAN centroid lies at least
  one pixel from the nucleus and every mask pixel on the way from the nucleus toward the
  centroid belongs to the USAN (the paper's false-positive checks), and when it is the
  largest response in its 5 x 5 neighbourhood.
"""

import numpy as np

from ..errors import InputError
from . import _kernels

__all__ = ["grey_assigned", "fast_corners", "harris_corners", "susan_corners",
           "BASELINES"]


def grey_assigned(labels, seed=0):
    """Image III as grey values: each label a grey in 20..235, scattered at random.

    Parameters
    ----------
    labels : ndarray of int32, shape (H, W)
    seed : int
        Seed of the label -> grey permutation (reproducible).

    Returns
    -------
    ndarray of uint8, shape (H, W)
    """
    if labels.dtype != np.int32 or labels.ndim != 2:
        raise InputError("labels must be a 2-D int32 array (Image III)")
    n = int(labels.max())
    rng = np.random.default_rng(seed)
    lut = rng.integers(20, 236, n + 1).astype(np.uint8)
    lut[0] = 0
    return lut[labels]


def _peaks(resp, min_distance, threshold_rel):
    from skimage.feature import corner_peaks

    rc = corner_peaks(resp, min_distance=min_distance, threshold_rel=threshold_rel,
                      exclude_border=False)
    return rc[:, ::-1].astype(np.float64).reshape(-1, 2)


def fast_corners(grey, *, n=9, threshold=0.02, min_distance=3):
    """FAST corners (col, row) of a grey image (uint8).

    Parameters
    ----------
    grey : (H, W) uint8 ndarray
        The image (Image III as grey values, :func:`grey_assigned`).
    n : int, optional
        Contiguous circle pixels that must all be brighter or darker
        (:func:`skimage.feature.corner_fast`).
    threshold : float, optional
        Brightness threshold on the image scaled to [0, 1].
    min_distance : int, optional
        Smallest distance between two corners, pixels.

    Returns
    -------
    (K, 2) float64 ndarray
        ``(col, row)`` of each corner, pixels.
    """
    from skimage.feature import corner_fast

    img = grey.astype(np.float64) / 255.0
    resp = corner_fast(img, n=n, threshold=threshold)
    return _peaks(resp, min_distance, None)


def harris_corners(grey, *, k=0.05, sigma=1.0, min_distance=3, threshold_rel=0.01):
    """Harris corners (col, row) of a grey image (uint8).

    Parameters
    ----------
    grey : (H, W) uint8 ndarray
        The image (Image III as grey values, :func:`grey_assigned`).
    k : float, optional
        Harris' sensitivity factor (:func:`skimage.feature.corner_harris`).
    sigma : float, optional
        Gaussian window, pixels.
    min_distance : int, optional
        Smallest distance between two corners, pixels.
    threshold_rel : float, optional
        Smallest response kept, as a fraction of the largest.

    Returns
    -------
    (K, 2) float64 ndarray
        ``(col, row)`` of each corner, pixels.
    """
    from skimage.feature import corner_harris

    resp = corner_harris(grey.astype(np.float64) / 255.0, method="k", k=k, sigma=sigma)
    return _peaks(resp, min_distance, threshold_rel)


def susan_corners(grey, *, t=10.0, radius=3.4, g_frac=0.5, min_distance=2):
    """SUSAN corners (col, row) of a grey image (our implementation; see module notes).

    Parameters
    ----------
    grey : ndarray of uint8, shape (H, W)
    t : float
        Brightness difference threshold (grey levels).
    radius : float
        Radius of the circular mask (3.4 gives the classic 37 pixels).
    g_frac : float
        Geometric threshold as a fraction of the mask size.
    min_distance : int
        Half-size of the non-maximum suppression window (2: 5 x 5).

    Returns
    -------
    ndarray of float64, shape (K, 2)
    """
    from scipy import ndimage

    if grey.ndim != 2:
        raise InputError("SUSAN needs a 2-D grey image")
    img = grey.astype(np.float64)
    resp = np.zeros(img.shape)
    cr = np.zeros(img.shape)
    cc = np.zeros(img.shape)
    _kernels.susan_response(img, float(radius), float(t), float(g_frac), resp, cr, cc)
    size = 2 * int(min_distance) + 1
    peak = (resp > 0) & (resp == ndimage.maximum_filter(resp, size=size))
    rr, c0 = np.nonzero(peak)
    keep = []
    h, w = img.shape
    for r, c in zip(rr, c0):
        dr, dc = cr[r, c], cc[r, c]
        dist = np.hypot(dr, dc)
        if dist < 1.0:
            continue
        ok = True
        for s in np.arange(1.0, min(radius, dist) + 1e-9, 1.0):
            y = int(round(r + dr / dist * s))
            x = int(round(c + dc / dist * s))
            if not (0 <= y < h and 0 <= x < w) or abs(img[y, x] - img[r, c]) > t:
                ok = False
                break
        if ok:
            keep.append((c, r))
    return np.array(keep, dtype=np.float64).reshape(-1, 2)


#: name -> function(grey) of the baselines.
BASELINES = {"FAST": fast_corners, "Harris": harris_corners, "SUSAN": susan_corners}

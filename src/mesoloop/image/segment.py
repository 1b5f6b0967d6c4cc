"""Segmentation (the paper's 2.1): Otsu threshold, connected domains, line removal.

* :func:`otsu_threshold` is eqs. 1-3 with the paper's rule for ties: when the between-class
  variance has several maxima, their thresholds are averaged.
* :func:`label_domains` gives Image I: the non-line pixels in 4-connected domains, so that a
  line one pixel wide (8-connected) already separates two loops; domains smaller than
  ``min_area`` pixels are noise specks and become line pixels.
* :func:`open_domains` gives Image III from Image II (the labels): every line pixel goes to a
  neighbouring domain, so that neighbouring domains meet directly.
"""

import numpy as np

from ..config import AnalysisConfig
from ..errors import InputError
from . import _kernels

__all__ = ["otsu_threshold", "otsu_variance", "line_mask", "label_domains", "open_domains",
           "components", "DEFAULT_MIN_AREA"]

#: Domains (loop interiors) smaller than this many pixels are taken as noise specks.
DEFAULT_MIN_AREA = AnalysisConfig.min_area


def otsu_variance(hist):
    """Between-class variance eta^2(t) of eq. 3 for every threshold t.

    Parameters
    ----------
    hist : array_like, shape (L,)
        Pixel count of each grey level 0..L-1.

    Returns
    -------
    ndarray of float64, shape (L,)
        eta^2(t) for the split G0 = [0, t], G1 = [t+1, L-1]; 0 where a class is empty.
    """
    h = np.asarray(hist, dtype=np.float64)
    total = h.sum()
    if h.ndim != 1 or total <= 0:
        raise ValueError("hist must be 1-D with a positive sum")
    p = h / total                                   # P_i
    levels = np.arange(h.size, dtype=np.float64)
    a0 = np.cumsum(p)                               # alpha_0(t), eq. 1
    m0e = np.cumsum(levels * p)                     # mu_0^E(t)
    mu = m0e[-1]
    a1 = 1.0 - a0
    with np.errstate(divide="ignore", invalid="ignore"):
        # alpha0 alpha1 (mu0 - mu1)^2 with mu0 = m0e / a0, mu1 = (mu - m0e) / a1, eq. 2-3
        eta = (mu * a0 - m0e) ** 2 / (a0 * a1)
    eta[~((a0 > 0) & (a1 > 1e-15))] = 0.0
    return eta


def otsu_threshold(values, nbins=None):
    """Otsu's threshold: the grey level t* maximising eq. 3, ties averaged.

    Parameters
    ----------
    values : ndarray of uint8 or uint16 (any shape)
        Grey levels.
    nbins : int, optional
        Number of grey levels L; default 256 for uint8 and 65536 for uint16.

    Returns
    -------
    float
        t*: pixels with value > t* form the upper class. When eta^2 has several maxima
        (equal to within 1e-12 relative, as the empty levels between two occupied ones
        give), their mean is returned, which may be a half-integer.

    Raises
    ------
    InputError
        When all values are equal (no threshold separates two classes).
    """
    v = np.asarray(values)
    if v.dtype not in (np.uint8, np.uint16):
        raise InputError(f"Otsu needs uint8 or uint16 grey levels, not {v.dtype}")
    if nbins is None:
        nbins = 256 if v.dtype == np.uint8 else 65536
    if int(v.max()) >= nbins:
        raise InputError(f"grey levels exceed nbins={nbins}")
    hist = np.zeros(nbins, np.int64)
    _kernels.histogram(v.reshape(1, -1) if v.ndim != 2 else v, hist)
    return otsu_of_histogram(hist)


def otsu_of_histogram(hist):
    """Otsu's threshold of a histogram (see :func:`otsu_threshold`), ties averaged.

    Raises
    ------
    InputError
        When fewer than two grey levels are occupied.
    """
    if np.count_nonzero(hist) < 2:
        raise InputError("image is uniform: Otsu's threshold is undefined")
    eta = otsu_variance(hist)
    best = eta.max()
    ties = np.flatnonzero(eta >= best * (1.0 - 1e-12))
    return float(ties.mean())


def line_mask(image, threshold=None):
    """Line pixels (Otsu's upper class) of a :class:`~mesoloop.image.ContactImage`.

    Parameters
    ----------
    image : ContactImage
    threshold : float, optional
        Fixed threshold on ``image.grey``; Otsu's by default.

    Returns
    -------
    mask : ndarray of bool, shape (H, W)
    threshold : float
    """
    t = otsu_threshold(image.grey, nbins=image.maxval + 1) if threshold is None \
        else float(threshold)
    return image.grey > t, t


def label_domains(line, *, min_area=DEFAULT_MIN_AREA):
    """Image I/II: 4-connected domains of the non-line pixels, specks dropped.

    Parameters
    ----------
    line : ndarray of bool, shape (H, W)
        Line pixels. Modified in place: dropped specks become line pixels.
    min_area : int
        Domains with fewer pixels are noise specks.

    Returns
    -------
    labels : ndarray of int32, shape (H, W)
        Domain label 1..n per pixel, 0 on line pixels; each domain its own value (Image II).
    n : int
        Number of domains kept.
    """
    if line.dtype != bool or line.ndim != 2:
        raise InputError("line mask must be a 2-D bool array")
    if min_area < 1:
        raise InputError(f"min_area must be >= 1, not {min_area}")
    # 4-connected, numbered in the order of their first pixel (as scipy.ndimage.label with
    # its default structure, which the tests check against); our own kernel keeps scipy
    # out of the default path, whose import cost more than the labelling
    labels, n, sizes = components(line, False)
    if n == 0:
        return labels, 0
    sizes = sizes[: n + 1]
    keep = sizes >= min_area
    keep[0] = False
    if not keep[1:].all():
        lut = np.zeros(n + 1, dtype=np.int32)
        lut[keep] = np.arange(1, int(keep.sum()) + 1, dtype=np.int32)
        _kernels.relabel_inplace(labels, lut, line)
        n = int(keep.sum())
    return labels, n


def components(mask, value=True, *, conn8=False):
    """Connected components of the pixels of ``mask`` equal to ``value``.

    Parameters
    ----------
    mask : ndarray of bool, shape (H, W)
    value : bool
        Which pixels are labelled (False: the complement, without making a copy).
    conn8 : bool
        8-connectivity instead of 4.

    Returns
    -------
    labels : ndarray of int32, shape (H, W)
        Component 1..n per pixel, numbered in the order of their first pixel (row-major),
        0 elsewhere: the labels of ``scipy.ndimage.label``.
    n : int
    sizes : ndarray of int64
        ``sizes[g]`` pixels in component g for g in 1..n (``sizes[0]`` is 0); may be longer
        than n + 1, with zeros after.
    """
    labels = np.empty(mask.shape, dtype=np.int32)
    # one provisional label per run of pixels: the work space of the union-find
    m = _kernels.count_runs(mask, bool(value)) + 1
    parent = np.empty(m, np.int32)
    sizes = np.empty(m, np.int64)
    n = _kernels.label_runs(mask, bool(value), bool(conn8), labels, parent, sizes)
    return labels, int(n), sizes


def open_domains(labels, *, copy=True, n_unlabelled=None):
    """Image III: every line pixel (label 0) goes to a neighbouring domain.

    The domains are dilated into the line pixels one layer at a time (eq. 5 with the
    4-neighbourhood and the 8-neighbourhood alternately as the structuring element,
    restricted to line pixels), until no line pixel reachable from a domain is left; a
    pixel takes the label of the domain that reaches it first. The meeting line of two
    domains is then the middle of the contact line between them, and at a junction the
    domains around it meet at one point.

    Parameters
    ----------
    labels : ndarray of int32, shape (H, W)
        Image II labels (0 on line pixels).
    copy : bool
        Work on a copy (default) or in place.
    n_unlabelled : int, optional
        Number of 0 pixels, when the caller knows it (saves a pass over the image).

    Returns
    -------
    ndarray of int32, shape (H, W)
        Image III. Pixels that no domain reaches (a line component enclosing nothing)
        stay 0.
    """
    if labels.dtype != np.int32 or labels.ndim != 2:
        raise InputError("labels must be a 2-D int32 array")
    out = labels.copy() if copy else labels
    n0 = int(np.count_nonzero(out == 0)) if n_unlabelled is None else int(n_unlabelled)
    if n0 == 0 or n0 == out.size:
        return out
    queue = np.empty(n0, dtype=np.int32 if out.size < 2**31 else np.int64)
    _kernels.propagate_labels(out, queue)
    return out

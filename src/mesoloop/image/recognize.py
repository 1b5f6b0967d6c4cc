"""The whole recognition of one contact-network image (the paper's Section 2)."""

from dataclasses import dataclass, field

import numpy as np

from ..errors import InputError
from . import _kernels
from .corners import (DEFAULT_PROBE, assign_corners, corner_centroids, corner_multiplicity,
                      group_corners, merge_corners)
from .read import ContactImage, as_contact_image, flatten_background, read_image
from .segment import DEFAULT_MIN_AREA, label_domains, line_mask, open_domains

__all__ = ["ImageLoops", "recognize", "SIDES_JUNCTION", "SIDES_PARTICLES", "MERGE_FACTOR"]

#: Corners closer than this many line widths are one junction (see merge_corners).
MERGE_FACTOR = 1.75
#: Bend candidates closer than this many line widths to a corner are dropped.
BEND_EXCLUSION = 1.5

#: ``sides_definition`` value when a count is the Q-Y junction count.
SIDES_JUNCTION = "junction"
#: ``sides_definition`` value when a count includes the bends (bend-aware mode).
SIDES_PARTICLES = "particles"


@dataclass
class ImageLoops:
    """Loops recognised in one image.

    Attributes
    ----------
    columns : dict of str to ndarray
        The loop table as numpy columns, in order (what :attr:`table` holds; the command
        line writes its files from them without importing pandas).
    table : pandas.DataFrame
        One row per domain that is not the outer region, columns ``loop_id`` (1..n),
        ``label`` (value in ``labels``), ``sides``, ``junction_sides``, ``bends``,
        ``sides_definition``, ``type`` (of ``sides``), ``junction_type`` (of
        ``junction_sides``), ``area_px`` (pixels of the domain in Image III,
        i.e. the polygon between the middles of its contact lines), ``open_area_px``
        (pixels inside its lines, Image I), ``area`` (m^2, NaN without a scale), ``x``,
        ``y`` (column, row of a pixel of the open interior), ``border`` (cut by the image
        border).
    labels : ndarray of int32, shape (H, W)
        Image III (Image I/II is ``labels`` where ``~line``).
    line : ndarray of bool, shape (H, W)
        Line pixels after Otsu, specks added.
    corners : ndarray of float64, shape (C, 2)
        Centroid (col, row) of each Q-Y corner (Image V).
    corner_pixels, corner_ids : ndarray, shape (K,)
        Flat indices of the corner pixels (Image IV) and their corner number.
    corner_pairs : ndarray of int64, shape (P, 2)
        (corner, label) pairs: which domains each corner was given to (Image VI).
    outer : ndarray of int64
        Labels of the outer region(s) (not loops).
    threshold : float
        Otsu's threshold on the lines-bright grey.
    inverted : bool
        True when the lines were light on dark.
    px_per_m : float or None
    bends : ndarray of float64, shape (B, 2)
        Bend vertices (col, row) found by the bend-aware mode (empty without it).
    params : dict
    source : str
    rendering : dict or None
        The pixel mapping stored in the image file by mesoloop's renderer
        (:attr:`mesoloop.image.ContactImage.rendering`), or None.
    lines_used : str
        What the lines were taken as: ``"dark on light"``, ``"light on dark"`` or the
        colour that selected them (:attr:`mesoloop.image.ContactImage.lines_used`).
    """

    columns: dict
    labels: np.ndarray
    line: np.ndarray
    corners: np.ndarray
    corner_pixels: np.ndarray
    corner_ids: np.ndarray
    corner_pairs: np.ndarray
    outer: np.ndarray
    threshold: float
    inverted: bool
    px_per_m: float | None
    bends: np.ndarray = field(default_factory=lambda: np.zeros((0, 2)))
    params: dict = field(default_factory=dict)
    source: str = "<array>"
    rendering: dict | None = None
    lines_used: str = "dark on light"
    _table: object = field(default=None, repr=False, compare=False)

    @property
    def table(self):
        """The loop table as a :class:`pandas.DataFrame` (made from :attr:`columns` once)."""
        if self._table is None:
            import pandas as pd

            self._table = pd.DataFrame(self.columns)
        return self._table

    @property
    def n_loops(self):
        """Rows of the loop table (border loops included)."""
        return len(self.columns["loop_id"])

    @property
    def shape(self):
        return self.labels.shape

    def loops(self, include_border=False):
        """The loop table, without the domains cut by the image border by default.

        Parameters
        ----------
        include_border : bool, optional
            Keep the domains cut by the image border.

        Returns
        -------
        pandas.DataFrame
            Rows of :attr:`table` (one per domain).
        """
        t = self.table
        return t if include_border else t[~t["border"]]


def _type_of(sides):
    from ..indexes import loop_types

    return loop_types(sides)


def recognize(image, *, lines="auto", min_area=DEFAULT_MIN_AREA, probe=DEFAULT_PROBE,
              grow=None, bends=False, bend_tolerance=None, bend_min_angle=None,
              px_per_m=None, threshold=None, max_pixels=None, merge=None, flatten=None,
              colour=None, tolerance=None, max_gap=None, crop=None):
    """Recognise the contact loops of a contact-network image.

    Steps (the paper's Figure 3): Otsu segmentation and 4-connected domains (Image I), one
    label per domain (Image II), line pixels given to neighbouring domains (Image III),
    Q-Y corner pixels (Image IV), corners (Image V), corners given to the domains around
    them (Image VI), sides = corners received.

    Parameters
    ----------
    image : str, os.PathLike, ndarray or ContactImage
        A file, an array ((H, W) grey, (H, W, 3) RGB, (H, W, 4) RGBA; uint8, uint16 or
        float in [0, 1]) or an image already read.
    lines : {"auto", "dark", "light"}
        Polarity of the lines (ignored for a ContactImage).
    min_area : int
        Domains under this many pixels are noise specks (merged into the lines).
    probe : int
        Q-Y probe distance d in pixels.
    grow : int, optional
        Pixels by which a corner is grown into the domains around it (4 directions);
        default ``probe``: a corner goes to every domain its pixels' probes saw, which
        reaches into the thin wedge of a sharp loop corner.
    bends : bool
        Also count bends (2-contact particles) by polygon simplification of each domain's
        outline; ``sides`` is then the particle count.
    bend_tolerance, bend_min_angle : float, optional
        Douglas-Peucker tolerance (px) and smallest turning angle (degrees) of a bend; see
        :func:`mesoloop.image.bends.count_bends`.
    px_per_m : float, optional
        Image scale, for areas in m^2. By default the scale a mesoloop rendering stored in
        the file (:meth:`mesoloop.network.Rendering.save`), if there is one.
    threshold : float, optional
        Fixed threshold instead of Otsu's.
    max_pixels : int, optional
        Decompression-bomb limit when reading a file.
    flatten : int, optional
        Even out uneven illumination first, with this window in pixels
        (:func:`mesoloop.image.flatten_background`; off by default, as in the paper).
    merge : float, optional
        Corners closer than this (pixels) are merged into one; default
        ``MERGE_FACTOR`` times the line width estimated from the image plus 1.5 times the probe
        distance.
    colour : str, optional
        Select the lines by their colour (a name, ``#rrggbb``, ``"colormap"`` or
        ``"auto"``; see :mod:`mesoloop.image.colour`): every other mark of a figure is
        left out, the gaps that marks drawn over the lines cut are closed and bridged
        (:func:`mesoloop.image.colour.clean_lines`). By default the lines are taken by
        their darkness (``lines``), as for mesoloop's own renders; where that finds no
        loop in a colour image, ``"auto"`` is tried, and kept when it finds loops
        (``params["lines_fallback"]`` says so).
    tolerance : float, optional
        Hue tolerance of ``colour`` in degrees (default 30).
    max_gap : float, optional
        Longest gap bridged in lines selected by colour, pixels (default 4 line widths).
    crop : sequence of 4 int, optional
        ``(x0, y0, x1, y1)``: only lines inside this box of pixels count (the figure's
        frame, axes and margins outside it are left out); the image keeps its size.

    Returns
    -------
    ImageLoops
    """
    opts = dict(min_area=min_area, probe=probe, grow=grow, bends=bends,
                bend_tolerance=bend_tolerance, bend_min_angle=bend_min_angle,
                px_per_m=px_per_m, threshold=threshold, merge=merge, flatten=flatten,
                max_gap=max_gap, crop=crop)
    ci = _contact_image(image, lines, colour, tolerance, min_area, max_pixels)
    if colour is not None or not _may_fall_back(image, lines):
        return _recognize(ci, lines=lines, **opts)
    try:
        res = _recognize(ci, lines=lines, **opts)
    except InputError as exc:
        res, first = None, exc
    if res is not None and _has_loops(res):
        return res
    fallback = _colour_fallback(image, lines, tolerance, min_area, max_pixels, opts)
    if fallback is not None:
        return fallback
    if res is None:
        raise first
    return res


def _colour_fallback(image, lines, tolerance, min_area, max_pixels, opts):
    """The recognition with the lines taken by colour (``"auto"``), if it finds loops."""
    try:
        ci = _contact_image(image, lines, "auto", tolerance, min_area, max_pixels)
        res = _recognize(ci, lines=lines, **opts)
    except InputError:
        return None
    if not _has_loops(res):
        return None
    res.params["lines_fallback"] = (
        "the lines taken by darkness gave no loop; 'auto' chose this colour")
    return res


def _has_loops(res):
    t = res.columns
    return bool(((t["sides"] >= 3) & ~t["border"]).any())


def _may_fall_back(image, lines):
    """Whether a colour selection may be tried: a colour file or array, polarity free."""
    if lines != "auto" or isinstance(image, ContactImage):
        return False
    if isinstance(image, np.ndarray):
        return image.ndim == 3 and image.shape[2] in (3, 4)
    return True  # a file: read again in colour (a grey one is refused, quietly)


def _contact_image(image, lines, colour, tolerance, min_area, max_pixels):
    if isinstance(image, ContactImage):
        return image
    if isinstance(image, np.ndarray):
        return as_contact_image(image, lines=lines, min_area=min_area, colour=colour,
                                tolerance=tolerance)
    kw = {} if max_pixels is None else {"max_pixels": int(max_pixels)}
    return read_image(image, lines=lines, min_area=min_area, colour=colour,
                      tolerance=tolerance, **kw)


def _line_pixels(ci, threshold, crop, max_gap):
    """Otsu's line mask, cropped and (for lines selected by colour) made whole."""
    line, t = line_mask(ci, threshold)
    info = None
    if crop is not None:
        x0, y0, x1, y1 = _check_crop(crop, line.shape, ci.source)
        keep = np.zeros_like(line)
        keep[y0:y1, x0:x1] = True
        line &= keep
    if ci.colour is not None and line.any():
        from .colour import clean_lines

        line, info = clean_lines(line, max_gap=max_gap, whole=crop is not None)
    return line, t, info


def _check_crop(crop, shape, source):
    try:
        x0, y0, x1, y1 = (int(v) for v in crop)
    except (TypeError, ValueError):
        raise InputError(f"crop must be four whole numbers x0,y0,x1,y1, not {crop!r}",
                         "--crop") from None
    h, w = shape
    if not (0 <= x0 < x1 <= w and 0 <= y0 < y1 <= h):
        raise InputError(f"crop box {x0},{y0},{x1},{y1} is not inside the image "
                         f"({w} x {h} pixels) with x0 < x1 and y0 < y1", source)
    return x0, y0, x1, y1


def _recognize(ci, *, lines, min_area, probe, grow, bends, bend_tolerance,
               bend_min_angle, px_per_m, threshold, merge, flatten, max_gap, crop):
    """:func:`recognize` on an image already read."""
    if px_per_m is None and ci.rendering is not None:
        px_per_m = ci.rendering["px_per_m"]
    if px_per_m is not None and not (np.isfinite(px_per_m) and px_per_m > 0):
        raise InputError(f"px_per_m must be a positive number, not {px_per_m}", ci.source)
    if flatten:
        ci = flatten_background(ci, flatten)
    line, t, clean = _line_pixels(ci, threshold, crop, max_gap)
    labels, n = label_domains(line, min_area=min_area)
    if n == 0:
        raise InputError("no loop interior found: the image is all lines", ci.source)
    n_line = int(np.count_nonzero(line))
    if n_line == 0:
        raise InputError("no contact lines found after thresholding", ci.source)
    open_domains(labels, copy=False, n_unlabelled=n_line)
    probe = int(probe)
    if probe < 1:
        raise InputError(f"probe distance must be >= 1 pixel, not {probe}", ci.source)
    m = _image3_moments(labels, line, probe, n)
    # a line of length l gives on average 4/pi * l label changes between 4-neighbours
    line_width = n_line / max(m["changes"] / (4.0 / np.pi), 1.0)
    if merge is None:
        # lines selected by colour may be of several widths (force chains): their thick
        # junctions set the merge distance
        wide = line_width if clean is None else max(line_width, clean["width_p90_px"])
        merge = MERGE_FACTOR * wide + 1.5 * probe
    if grow is None:
        grow = probe
    pix, ids, corners, pairs, junction = _junctions(labels, m.pop("mask"), n, float(merge),
                                                    grow)
    h, w = labels.shape
    best_p = _inner_points(labels, line, m, n)
    lab = np.arange(1, n + 1)
    border, outer = _outer(labels, m, best_p)
    params = dict(lines=lines, min_area=int(min_area), probe=int(probe), grow=int(grow),
                  bends=bool(bends), px_per_m=px_per_m, threshold=float(t),
                  merge=float(merge), line_width_px=float(line_width),
                  flatten=None if not flatten else int(flatten))
    if ci.colour is not None:
        params["colour"] = ci.colour
        params["colour_lines"] = clean
    if crop is not None:
        params["crop"] = [int(v) for v in crop]
    n_bends = np.zeros(n, np.int64)
    bend_xy = np.zeros((0, 2))
    if bends:
        n_bends, bend_xy, kw = _bends(labels, corners, pairs, lab[outer], line, line_width,
                                      probe, bend_tolerance, bend_min_angle)
        params.update({f"bend_{k}": v for k, v in kw.items()})
    columns = _loop_columns(lab, outer, border, junction[1:], n_bends, m, best_p, w,
                            px_per_m, bends)
    return ImageLoops(columns=columns, labels=labels, line=line, corners=corners,
                      corner_pixels=pix, corner_ids=ids, corner_pairs=pairs,
                      outer=lab[outer], threshold=float(t), inverted=ci.inverted,
                      px_per_m=px_per_m, bends=bend_xy, params=params, source=ci.source,
                      rendering=ci.rendering, lines_used=ci.lines_used)


def _image3_moments(labels, line, probe, n):
    """Q-Y corner pixels (Image IV), label changes and domain moments, in one pass."""
    h, w = labels.shape
    m = {"mask": np.empty(labels.shape, dtype=bool),
         "area": np.zeros(n + 1, np.int64), "open_area": np.zeros(n + 1, np.int64),
         "sum_r": np.zeros(n + 1, np.float64), "sum_c": np.zeros(n + 1, np.float64),
         "sides_touched": np.zeros(n + 1, np.int64), "box": np.empty((n + 1, 4), np.int64)}
    m["box"][:] = (h, 0, w, 0)
    m["changes"] = _kernels.image3_pass(labels, line, probe, n, m["mask"], m["area"],
                                        m["open_area"], m["sum_r"], m["sum_c"],
                                        m["sides_touched"], m["box"])
    return m


def _junctions(labels, mask, n, merge, grow):
    """Images V and VI: corners (merged), the domains given each, and their counts."""
    w = labels.shape[1]
    pix, ids, nc = group_corners(mask)
    del mask
    raw = corner_centroids(pix, ids, nc, w)
    raw_n = np.bincount(ids, minlength=nc).astype(np.float64)
    first_ids = ids
    ids, nc2 = merge_corners(ids, raw, merge)
    if nc2 != nc:
        # centroid of merged corners = pixel-count weighted mean of their parts
        new = np.zeros(nc, np.int64)
        new[first_ids] = ids
        wsum = np.bincount(new, raw_n, nc2)
        corners = np.column_stack([np.bincount(new, raw[:, 0] * raw_n, nc2) / wsum,
                                   np.bincount(new, raw[:, 1] * raw_n, nc2) / wsum])
    else:
        corners = raw
    pairs = assign_corners(labels, pix, ids, nc2, grow=grow)
    # a pinched loop passes one junction twice: count each pass, as the exact loops do
    mult = corner_multiplicity(labels, corners, pairs, 0.5 * merge + 1.0)
    junction = np.bincount(pairs[:, 1], weights=mult, minlength=n + 1)[: n + 1].astype(
        np.int64) if len(pairs) else np.zeros(n + 1, dtype=np.int64)
    return pix, ids, corners, pairs, junction


def _inner_points(labels, line, m, n):
    """Per domain, the flat index of its open-interior pixel nearest its centroid."""
    safe = np.maximum(m["area"], 1)
    best_d = np.full(n + 1, np.inf)
    best_p = np.full(n + 1, -1, np.int64)
    _kernels.inner_points(labels, line, m["sum_r"] / safe, m["sum_c"] / safe, best_d,
                          best_p)
    return best_p


def _outer(labels, m, best_p):
    """Domains cut by the image border, and the outer region(s) (not loops)."""
    touched = m["sides_touched"][1:]
    border = touched > 0
    nsides = np.zeros(len(touched), np.int64)
    for bit in (1, 2, 4, 8):
        nsides += (touched & bit) > 0
    outer = border & (nsides >= 3)
    outer |= _enclosing(labels, m["area"], m["box"], best_p, outer)
    return border, outer


def _bends(labels, corners, pairs, skip, line, line_width, probe, tolerance, min_angle):
    """The bend-aware count: bends per domain, their vertices, the options used."""
    from .bends import count_bends

    kw = {}
    if tolerance is not None:
        kw["tolerance"] = float(tolerance)
    if min_angle is not None:
        kw["min_angle"] = float(min_angle)
    counts, xy = count_bends(labels, corners, pairs, skip=skip, line=line,
                             exclusion=BEND_EXCLUSION * line_width + probe,
                             merge=line_width, **kw)
    return counts[1:], xy, kw


def _loop_columns(lab, outer, border, jsides, n_bends, m, best_p, w, px_per_m, bends):
    """The loop table as numpy columns, the outer region(s) left out."""
    sides = jsides + n_bends
    keep = ~outer
    n_keep = int(keep.sum())
    area = m["area"][1:][keep]
    return {
        "loop_id": np.arange(1, n_keep + 1),
        "label": lab[keep],
        "sides": sides[keep],
        "junction_sides": jsides[keep],
        "bends": n_bends[keep],
        "sides_definition": np.full(n_keep, SIDES_PARTICLES if bends else SIDES_JUNCTION),
        "type": _type_of(sides[keep]),
        "junction_type": _type_of(jsides[keep]),
        "area_px": area,
        "open_area_px": m["open_area"][1:][keep],
        "area": (area / px_per_m**2) if px_per_m else np.full(n_keep, np.nan),
        "x": (best_p[1:][keep] % w).astype(np.int64),
        "y": (best_p[1:][keep] // w).astype(np.int64),
        "border": border[keep],
    }


def _enclosing(labels, area, box, inner, outer, fraction=0.5, candidates=3):
    """Domains that enclose most other domains: the outside of a network inside a frame.

    A figure's axes box around a network makes the region between the box and the network
    a domain of its own that touches no image side. A loop encloses no other loop (apart
    from a small floating cluster), so a domain holding in its holes the inner points of
    more than ``fraction`` of all domains is an outer region. Only the ``candidates``
    largest domains whose bounding box covers a quarter of the image are examined.
    """
    n = len(area) - 1
    res = np.zeros(n, bool)
    if n < 4:
        return res
    h, w = labels.shape
    order = np.argsort(area[1:])[::-1][:candidates]
    pr = inner[1:] // w
    pc = inner[1:] % w
    for k in order:
        r0, r1, c0, c1 = (int(v) for v in box[k + 1])
        if outer[k] or r1 <= r0 or (r1 - r0) * (c1 - c0) < 0.25 * h * w:
            continue
        # imported here, for the rare large domain: most images never need scipy
        from scipy import ndimage

        mask = labels[r0:r1, c0:c1] == k + 1
        holes = ndimage.binary_fill_holes(mask) & ~mask
        sel = (pr >= r0) & (pr < r1) & (pc >= c0) & (pc < c1)
        inside = holes[pr[sel] - r0, pc[sel] - c0].sum()
        if inside > fraction * n:
            res[k] = True
    return res


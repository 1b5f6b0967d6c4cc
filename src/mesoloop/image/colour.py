"""Picking the contact lines out of a figure by their colour.

Figures drawn by other programs carry more than the network: particle outlines, labels,
wall contacts of another colour, a photograph underneath, axes, colour bars. Where the
branch lines have a colour of their own, they are selected by it:

* :func:`colour_strength` turns an RGB image into one grey channel, lines bright: the
  *chroma* (largest minus smallest channel) of the pixels whose hue lies within a
  tolerance of the lines' hue, 0 elsewhere; or the chroma of every pixel
  (``"colormap"``: lines coloured by a colour map over a grey or white background). Chroma,
  unlike the distance to one RGB value, keeps the anti-aliased edge of a line over a dark
  or textured background (a red line half over black is dark red: lower chroma, same
  hue), and is zero on any grey, however bright;
* :func:`bridge_gaps` joins the pieces of a line cut by marks drawn over it (a particle
  outline crossing it, the strokes of a label): from the end of every line piece, along the
  piece's direction, to the next line pixel within the gap allowed;
* :func:`network_score` measures how much of a mask is a network of straight lines: what
  ``"auto"`` maximises over the colour classes of the image.
"""

import numpy as np

from ..errors import InputError

__all__ = ["parse_lines", "colour_strength", "bridge_gaps", "skeleton_branches",
           "network_score", "colour_classes", "choose_colour", "close_small_gaps",
           "clean_lines", "DEFAULT_TOLERANCE", "DEFAULT_GAP"]

#: Half-width of the hue window of a named line colour, degrees.
DEFAULT_TOLERANCE = 30.0
#: Largest gap bridged, in line widths.
DEFAULT_GAP = 4.0
#: A colour whose chroma is under this (of 255) is a grey: black, white or a grey level.
_GREY_CHROMA = 64
#: Hue centres (degrees) of the classes "auto" tries, with their names.
_CLASSES = {"red": 0.0, "orange": 30.0, "yellow": 60.0, "green": 120.0, "cyan": 180.0,
            "blue": 240.0, "magenta": 300.0}


def parse_lines(spec):
    """What ``--lines`` names.

    Parameters
    ----------
    spec : str
        ``"auto"``, ``"colormap"``, a colour name (anything matplotlib names: ``red``,
        ``tab:blue``, ...), or ``#rrggbb``.

    Returns
    -------
    tuple
        ``("auto",)``, ``("colormap",)``, ``("dark",)`` for black, ``("light",)`` for
        white, or ``("hue", degrees, name)`` for a saturated colour.

    Raises
    ------
    InputError
        An unknown name, or a grey other than black or white.
    """
    s = str(spec).strip()
    low = s.lower()
    if low in ("auto", "colormap", "dark", "light"):
        return (low,)
    if low.startswith("#"):
        if len(low) != 7 or any(ch not in "0123456789abcdef" for ch in low[1:]):
            raise InputError(f"{spec!r} is not a colour #rrggbb", "--lines")
        rgb = tuple(int(low[k:k + 2], 16) for k in (1, 3, 5))
    else:
        from matplotlib.colors import to_rgb

        try:
            rgb = tuple(int(round(255 * v)) for v in to_rgb(low))
        except ValueError:
            raise InputError(f"{spec!r} is not a colour: give a name (red, blue, ...), "
                             "#rrggbb, 'colormap' or 'auto'", "--lines") from None
    hi, lo = max(rgb), min(rgb)
    if hi - lo < _GREY_CHROMA:
        if hi < 64:
            return ("dark",)
        if lo > 191:
            return ("light",)
        raise InputError(f"{spec!r} is a grey, not a colour: grey lines are found by "
                         "their darkness (the default, or --invert)", "--lines")
    return ("hue", _hue(np.array([rgb], np.int32))[0], s)


def _hue(rgb):
    """Hue in degrees [0, 360) of (..., 3) integer colours (HSV hue; 0 for greys)."""
    r, g, b = (rgb[..., k].astype(np.int32) for k in range(3))
    mx = np.maximum(np.maximum(r, g), b)
    c = mx - np.minimum(np.minimum(r, g), b)
    safe = np.maximum(c, 1).astype(np.float32)
    h = np.where(mx == r, (g - b) / safe, np.where(mx == g, 2.0 + (b - r) / safe,
                                                    4.0 + (r - g) / safe))
    h = (h * 60.0) % 360.0
    return np.where(c > 0, h, 0.0)


def colour_strength(rgb, hue=None, tolerance=DEFAULT_TOLERANCE):
    """One grey channel with the lines of a colour bright.

    Parameters
    ----------
    rgb : ndarray of uint8, shape (H, W, 3)
    hue : float, optional
        The lines' hue in degrees; None takes every hue (lines coloured by a colour map).
    tolerance : float
        Half-width of the hue window, degrees.

    Returns
    -------
    ndarray of uint8, shape (H, W)
        The chroma ``max(r, g, b) - min(r, g, b)`` where the hue is within ``tolerance``
        of ``hue``, 0 elsewhere.
    """
    if rgb.dtype != np.uint8:
        rgb = (rgb.astype(np.uint32) * 255 // 65535).astype(np.uint8)
    chroma = np.subtract(rgb.max(axis=2), rgb.min(axis=2), dtype=np.uint8)
    if hue is None:
        return chroma
    tol = float(tolerance)
    if not 0 < tol <= 180:
        raise InputError(f"the hue tolerance must be in (0, 180] degrees, not {tol:g}",
                         "--tolerance")
    d = np.abs(_hue(rgb) - float(hue)) % 360.0
    d = np.minimum(d, 360.0 - d)
    chroma[d > tol] = 0
    return chroma


def colour_classes(rgb, *, min_fraction=0.002):
    """The colour classes of an image that ``"auto"`` tries.

    Parameters
    ----------
    rgb : ndarray of uint8, shape (H, W, 3)
        The image (subsampled to about 250,000 pixels for the count).
    min_fraction : float, optional
        Smallest share of the image's pixels, saturated and in the window, that makes a
        class.

    Returns
    -------
    list of str
        The names of :data:`_CLASSES` whose hue window (+-30 degrees) holds, among the
        pixels with a chroma over 64, at least ``min_fraction`` of the image's pixels
        (counted on a subsample of about 250,000), most pixels first, then
        ``"colormap"`` when two or more classes are present.
    """
    rgb = np.asarray(rgb)
    step = max(1, int(np.sqrt(rgb.shape[0] * rgb.shape[1] / 250_000)))
    sub = rgb[::step, ::step]
    c = sub.max(axis=2).astype(np.int32) - sub.min(axis=2)
    sat = c > _GREY_CHROMA
    if not sat.any():
        return []
    h = _hue(sub[sat])
    counts = {}
    for name, h0 in _CLASSES.items():
        d = np.abs(h - h0) % 360.0
        counts[name] = int((np.minimum(d, 360.0 - d) <= DEFAULT_TOLERANCE).sum())
    names = [k for k, v in sorted(counts.items(), key=lambda kv: -kv[1])
             if v >= max(1, min_fraction * sat.size)]
    if len(names) >= 2:
        names.append("colormap")
    return names


def _neighbours(sk):
    """Skeleton neighbours of each pixel (8-neighbourhood)."""
    p = np.pad(sk, 1).astype(np.uint8)
    h, w = sk.shape
    return sum(p[1 + dr:1 + dr + h, 1 + dc:1 + dc + w] for dr, dc in _RING)


def _ring_connected(bits):
    """Whether the present pixels of a 3 x 3 ring (in :data:`_RING` order) are connected
    to each other without the centre."""
    present = [k for k in range(8) if bits[k]]
    if len(present) < 2:
        return False
    group = {present[0]}
    grew = True
    while grew:
        grew = False
        for k in present:
            if k in group:
                continue
            # ring neighbours are 8-adjacent, and so are two edge pixels (even
            # positions) two apart (N and E, ...)
            if any((k - j) % 8 in (1, 7) or (k % 2 == 0 and (k - j) % 8 in (2, 6))
                   for j in group):
                group.add(k)
                grew = True
    return len(group) == len(present)


def _ring_codes(sk):
    """The 8 neighbours of every pixel as a bit code (bit k: :data:`_RING` [k])."""
    p = np.pad(sk, 1).astype(np.uint8)
    h, w = sk.shape
    code = np.zeros(sk.shape, np.uint8)
    for k, (dr, dc) in enumerate(_RING):
        code |= p[1 + dr:1 + dr + h, 1 + dc:1 + dc + w] << k
    return code


_CONNECTED = None


def _thin(sk):
    """Remove the skeleton pixels whose neighbours stay connected without them (the
    corners of a staircase), so that every pixel with 3 or more neighbours is a branch
    point."""
    global _CONNECTED
    if _CONNECTED is None:
        _CONNECTED = np.array([_ring_connected([(c >> k) & 1 for k in range(8)])
                               for c in range(256)])
    h, w = sk.shape
    # candidates by a lookup of the neighbour code, each checked again in turn as its
    # neighbours go
    for k in np.flatnonzero(sk & _CONNECTED[_ring_codes(sk)]):
        r, c = divmod(int(k), w)
        bits = [0 <= r + dr < h and 0 <= c + dc < w and sk[r + dr, c + dc]
                for dr, dc in _RING]
        if _ring_connected(bits):
            sk[r, c] = False
    return sk


_RING = [(-1, 0), (-1, 1), (0, 1), (1, 1), (1, 0), (1, -1), (0, -1), (-1, -1)]
# 4-neighbours first: a walk along a staircase visits its corner pixels in order
_STEPS = [(-1, 0), (0, 1), (1, 0), (0, -1), (-1, 1), (1, 1), (1, -1), (-1, -1)]


def skeleton_branches(mask):
    """The skeleton of a mask cut into branches between its end and branch points.

    Parameters
    ----------
    mask : ndarray of bool, shape (H, W)

    Returns
    -------
    skeleton : ndarray of bool, shape (H, W)
        :func:`skimage.morphology.skeletonize` of the mask.
    branches : list of ndarray of int64, shape (K, 2)
        (row, col) pixels of each branch in order, with the end or branch point next to
        each of its ends.
    free : list of (bool, bool)
        Whether each branch's first and last pixel is an end point (a skeleton pixel with
        one skeleton neighbour).
    width : float
        Mean line width: mask pixels per skeleton pixel.
    """
    from skimage.morphology import skeletonize

    sk = _thin(skeletonize(mask))
    width = float(mask.sum()) / max(int(sk.sum()), 1)
    spur = max(2.0 * width, 4.0)
    for _ in range(4):
        # a thick line's end or corner leaves short forks on the skeleton: cut them off
        # (the branch point they hang from is then a point of the line, or its end)
        branches, free = _branches(sk)
        cut = [br[:-1] if f[0] else br[1:] for br, f in zip(branches, free)
               if len(br) < spur and (f[0] != f[1])]
        if not cut:
            break
        for br in cut:
            sk[br[:, 0], br[:, 1]] = False
    else:
        branches, free = _branches(sk)
    return sk, branches, free, width


def _branches(sk):
    """Branches of a skeleton (see :func:`skeleton_branches`)."""
    from .segment import components

    count = _neighbours(sk)
    end = sk & (count == 1)
    node = sk & ((count >= 3) | (count == 0))
    inner = sk & ~node & ~end
    labels, n, _ = components(inner, True, conn8=True)
    h, w = sk.shape
    near_end = (_ring_codes(end) > 0).ravel()
    near_node = (_ring_codes(node) > 0).ravel()
    flat = labels.ravel()
    idx = np.flatnonzero(flat)
    order = np.argsort(flat[idx], kind="stable")
    idx = idx[order]
    cuts = np.searchsorted(flat[idx], np.arange(1, n + 2))
    branches = []
    free = []

    def around(r, c, pred):
        for dr, dc in _STEPS:
            rr, cc = r + dr, c + dc
            if 0 <= rr < h and 0 <= cc < w and pred(rr, cc):
                yield rr, cc

    for g in range(n):
        pix = idx[cuts[g]:cuts[g + 1]]
        lab = g + 1

        def in_own(rr, cc, lab=lab):
            return flat[rr * w + cc] == lab

        # a branch is a thin path, but a staircase has pixels with three neighbours:
        # take the shortest path from one end to the farthest pixel (breadth first)
        near = pix[near_end[pix]]
        if not len(near):
            near = pix[near_node[pix]]
        start = divmod(int(near[0] if len(near) else pix[0]), w)
        parent = {start: None}
        frontier = [start]
        last = start
        while frontier:
            nxt_front = []
            for r, c in frontier:
                for q in around(r, c, in_own):
                    if q not in parent:
                        parent[q] = (r, c)
                        nxt_front.append(q)
            if nxt_front:
                last = nxt_front[-1]
            frontier = nxt_front
        path = []
        q = last
        while q is not None:
            path.append(q)
            q = parent[q]
        path.reverse()
        head = next(iter(around(*path[0], lambda rr, cc: end[rr, cc])), None)
        if head is None:
            head = next(iter(around(*path[0], lambda rr, cc: node[rr, cc])), None)
        tail = next(iter(around(*path[-1], lambda rr, cc: end[rr, cc] or node[rr, cc])),
                    None)
        if tail is not None and head is not None and tail == head and len(path) > 1:
            tail = None
        if head is not None and not end[head] and tail is not None and end[tail]:
            head, tail = tail, head
            path.reverse()
        pts = ([head] if head is not None else []) + path + ([tail] if tail is not None
                                                            else [])
        branches.append(np.array(pts, np.int64))
        free.append((head is not None and bool(end[head]),
                     tail is not None and bool(end[tail])))
    return branches, free


def bridge_gaps(line, *, max_gap=None, skeleton=None):
    """Join the pieces of lines cut by marks drawn over them.

    From the end of every line piece (an end point of the skeleton whose branch is at
    least 2 line widths long: shorter ones are the spurs of a thick line's end or corner),
    a ray is cast along the piece's direction (from the point 3 line widths back along the
    branch, or its far end); where it leaves the line and meets a line pixel again within
    ``max_gap``, the two are joined by a line of the same width. A label's strokes across
    a line, or two particle outlines between the two halves of a contact line, are gaps;
    the end of a line at a particle with one contact is not joined to anything unless
    another line lies straight ahead of it within the gap.

    Parameters
    ----------
    line : ndarray of bool, shape (H, W)
        Line pixels; modified in place.
    max_gap : float, optional
        Largest gap in pixels; default :data:`DEFAULT_GAP` line widths.
    skeleton : tuple, optional
        What :func:`skeleton_branches` gave for ``line``, if the caller has it.

    Returns
    -------
    list of ((r0, c0), (r1, c1))
        The bridges drawn, skeleton end to the line pixel met.
    """
    _, branches, free, width = skeleton if skeleton is not None else \
        skeleton_branches(line)
    if max_gap is None:
        max_gap = DEFAULT_GAP * width
    # from every free end: a branch from one, reversed when its free end is the last
    rays = [br if f[0] else br[::-1] for br, f in zip(branches, free) if f[0] or f[1]]
    rays += [br[::-1] for br, f in zip(branches, free) if f[0] and f[1]]
    bridges = []
    for br in rays:
        if len(br) < max(2.0 * width, 4.0):
            continue
        hit = _bridge_target(line, br, width, max_gap)
        if hit is not None:
            bridges.append(((int(br[0][0]), int(br[0][1])), hit))
    # drawn after all are found, so that one bridge does not hide the next gap
    _draw_bridges(line, bridges, width)
    return bridges


def _bridge_target(line, br, width, max_gap):
    """The line pixel a branch's free end ``br[0]`` is bridged to, or None.

    The nearest pixel of another line piece ahead of the end, within the gap and a cone
    of +-30 degrees about the branch's direction (from the point 3 line widths back): the
    two halves of a contact line drawn from each centre to its own contact point end side
    by side, not always in one line. "Another piece" is one not connected to this end
    inside the window looked at (the whole network may well be connected farther away).
    """
    from .segment import components

    h, w = line.shape
    e = br[0].astype(np.float64)
    d = e - br[int(min(len(br) - 1, round(max(3.0 * width, 6.0))))]
    norm = np.hypot(*d)
    if norm == 0:
        return None
    d /= norm
    reach = int(np.ceil(max_gap + width))
    r0, c0 = int(e[0]), int(e[1])
    rlo, rhi = max(0, r0 - reach), min(h, r0 + reach + 1)
    clo, chi = max(0, c0 - reach), min(w, c0 + reach + 1)
    win = np.ascontiguousarray(line[rlo:rhi, clo:chi])
    comp, _, _ = components(win, True, conn8=True)
    rr, cc = np.nonzero(win & (comp != comp[r0 - rlo, c0 - clo]))
    if not len(rr):
        return None
    v = np.column_stack([rr + rlo - e[0], cc + clo - e[1]])
    dist = np.hypot(v[:, 0], v[:, 1])
    ok = (dist <= max_gap + width) & (v @ d >= np.cos(np.radians(30.0)) * dist) & (dist > 0)
    if not ok.any():
        return None
    j = np.flatnonzero(ok)[np.argmin(dist[ok])]
    return int(rr[j] + rlo), int(cc[j] + clo)


def _draw_bridges(line, bridges, width):
    """Draw each bridge as a line ``width`` wide (a disk stamped along it)."""
    h, w = line.shape
    rad = max(0.5, 0.5 * width)
    k = int(np.ceil(rad))
    off = [(dr, dc) for dr in range(-k, k + 1) for dc in range(-k, k + 1)
           if dr * dr + dc * dc <= rad * rad + 0.25]
    for (r0, c0), (r1, c1) in bridges:
        n = int(np.ceil(2 * np.hypot(r1 - r0, c1 - c0))) + 1
        rr = np.round(np.linspace(r0, r1, n)).astype(np.int64)
        cc = np.round(np.linspace(c0, c1, n)).astype(np.int64)
        for dr, dc in off:
            r = rr + dr
            c = cc + dc
            ok = (r >= 0) & (r < h) & (c >= 0) & (c < w)
            line[r[ok], c[ok]] = True


def _sagitta(br):
    """Largest distance of a branch's pixels from its chord, and the chord length."""
    p = br.astype(np.float64)
    a, b = p[0], p[-1]
    d = b - a
    L = np.hypot(*d)
    if L == 0:
        return 0.0, 0.0
    dist = np.abs(d[0] * (p[:, 1] - a[1]) - d[1] * (p[:, 0] - a[0])) / L
    return float(dist.max()), float(L)


def network_score(branches, width):
    """How much of a mask's skeleton is straight lines: straight minus curved length.

    A branch (see :func:`skeleton_branches`) at least 2 line widths long is straight when
    none of its pixels is farther than ``1.5 px + 0.04 x chord`` from its chord (a particle
    outline's arcs between two contacts bow out by a tenth of their chord and more); the
    score is the summed chord length of the straight branches minus that of the curved
    ones, in pixels. A contact network drawn as lines between centres scores about its
    total line length; particle outlines, text and filled areas score below zero.

    Parameters
    ----------
    branches : list of ndarray of int64, shape (K, 2)
        The skeleton's branches as pixel ``(row, col)`` paths (:func:`skeleton_branches`).
    width : float
        The line width, pixels.

    Returns
    -------
    float
        Straight minus curved chord length, pixels.
    """
    score = 0.0
    for br in branches:
        if len(br) < max(2.0 * width, 4.0):
            continue
        s, L = _sagitta(br)
        score += L if s <= 1.5 + 0.04 * L else -L
    return score


def close_small_gaps(line, width):
    """Close gaps narrower than about one line width (a label's strokes across a line).

    A binary closing with a disk of radius ``max(1, round(width / 2))`` (the image padded,
    so that lines at its border are kept); it also rounds the inner corners of junctions
    by as much, which moves no loop's topology for loops wider than a few line widths.

    Parameters
    ----------
    line : ndarray of bool, shape (H, W)
    width : float
        Line width in pixels.

    Returns
    -------
    ndarray of bool, shape (H, W)
    """
    from scipy import ndimage

    r = max(1, int(round(0.5 * width)))
    y, x = np.ogrid[-r:r + 1, -r:r + 1]
    disk = x * x + y * y <= r * r
    padded = np.pad(line, r + 1)
    closed = ndimage.binary_closing(padded, structure=disk)
    return closed[r + 1:-(r + 1), r + 1:-(r + 1)] | line


def _width(mask):
    """Mean line width of a mask: its pixels per skeleton pixel."""
    from skimage.morphology import skeletonize

    return float(mask.sum()) / max(int(skeletonize(mask).sum()), 1)


def _class_mask(grey):
    from .segment import otsu_threshold

    if int(grey.max()) == int(grey.min()):
        return None
    return grey > otsu_threshold(grey)


def choose_colour(rgb, *, tolerance=DEFAULT_TOLERANCE, source=None):
    """The colour class of an image whose pixels form the largest network of lines.

    Each class of :func:`colour_classes` (the hue windows holding a share of the
    saturated pixels, and all saturated colours together as ``"colormap"``) is
    thresholded (Otsu on :func:`colour_strength`), its gaps narrower than a line closed
    (:func:`close_small_gaps`), and scored by :func:`network_score` (straight minus curved
    skeleton length); the best class wins. Particle outlines (circles), text and filled
    areas score below zero and are never chosen.

    Parameters
    ----------
    rgb : ndarray of uint8, shape (H, W, 3)
        The image.
    tolerance : float, optional
        Half-width of each named class's hue window, degrees.
    source : str, optional
        Named in the error (the image's file).

    Returns
    -------
    name : str
        The class chosen.
    grey : ndarray of uint8, shape (H, W)
        Its :func:`colour_strength`.

    Raises
    ------
    InputError
        When no class scores above zero (no coloured network).
    """
    best = None
    for name in colour_classes(rgb):
        grey = colour_strength(rgb, None if name == "colormap" else _CLASSES[name],
                               tolerance)
        mask = _class_mask(grey)
        if mask is None:
            continue
        mask = close_small_gaps(mask, _width(mask))
        _, branches, _, width = skeleton_branches(mask)
        score = network_score(branches, width)
        if score > 0 and (best is None or score > best[0]):
            best = (score, name, grey)
    if best is None:
        raise InputError("no colour of the image forms a network of straight lines "
                         "(--lines auto); name the line colour with --lines", source)
    return best[1], best[2]


def clean_lines(line, *, max_gap=None, whole=False):
    """The line mask of lines selected by colour, made whole.

    Gaps narrower than a line are closed (:func:`close_small_gaps`), longer ones up to
    ``max_gap`` bridged (:func:`bridge_gaps`), and, unless ``whole``, line pixels outside
    the bounding box of the largest connected line network (grown by ``max_gap``) are
    dropped: a colour bar, a legend or a title beside the network.

    Parameters
    ----------
    line : ndarray of bool, shape (H, W)
    max_gap : float, optional
        Pixels; default :data:`DEFAULT_GAP` line widths.
    whole : bool
        Keep lines outside the network's bounding box.

    Returns
    -------
    line : ndarray of bool, shape (H, W)
    info : dict
        ``width_px`` (the mean line width), ``width_p90_px`` (the 90th percentile of the
        local width along the lines, at least the mean), ``max_gap_px``, ``bridges`` (how
        many were drawn) and ``box`` (x0, y0, x1, y1 of the network's box, or None).
    """
    from .segment import components

    line = close_small_gaps(line, _width(line))
    sk = skeleton_branches(line)
    width = sk[3]
    gap = DEFAULT_GAP * width if max_gap is None else float(max_gap)
    bridges = bridge_gaps(line, max_gap=gap, skeleton=sk)
    box = None
    if not whole and line.any():
        labels, n, sizes = components(line, True, conn8=True)
        big = int(np.argmax(sizes[1:n + 1])) + 1
        rows = np.flatnonzero((labels == big).any(axis=1))
        cols = np.flatnonzero((labels == big).any(axis=0))
        pad = int(np.ceil(gap))
        r0, r1 = max(0, rows[0] - pad), min(line.shape[0], rows[-1] + pad + 1)
        c0, c1 = max(0, cols[0] - pad), min(line.shape[1], cols[-1] + pad + 1)
        inside = np.zeros_like(line)
        inside[r0:r1, c0:c1] = True
        line &= inside
        box = [int(c0), int(r0), int(c1), int(r1)]
    # the local width along the skeleton (twice the distance to the background): lines
    # of several widths (force chains) need the corner merge of their thick lines
    from scipy import ndimage

    sk_px = sk[0] & line
    local = 2.0 * ndimage.distance_transform_edt(line)[sk_px] - 1.0
    wide = float(np.percentile(local, 90)) if local.size else float(width)
    return line, {"width_px": float(width), "width_p90_px": max(wide, float(width)),
                  "max_gap_px": float(gap), "bridges": len(bridges), "box": box}

"""Private numba kernels of the image pipeline.

Every kernel takes arrays that its public caller in :mod:`mesoloop.image` has validated and
allocated (so that memory is visible to the caller and to ``tracemalloc``); none allocates
an image-sized array itself. Labels are ``int32`` with 0 meaning "line pixel, not yet
assigned"; flat indices are row-major (``r * W + c``).
"""

import numpy as np
from numba import njit

__all__ = []  # private: use the public functions of mesoloop.image

_D4R = np.array([-1, 1, 0, 0], dtype=np.int64)
_D4C = np.array([0, 0, -1, 1], dtype=np.int64)
_D8R = np.array([-1, -1, -1, 0, 0, 1, 1, 1], dtype=np.int64)
_D8C = np.array([-1, 0, 1, -1, 1, -1, 0, 1], dtype=np.int64)


@njit(cache=True)
def propagate_labels(labels, queue):
    """Grow the labelled domains into the unlabelled (line) pixels, layer by layer.

    Layer 1 takes the 4-neighbours of the original domains, layer 2 the 8-neighbours of
    layer 1, and so on, alternating: the distance is the octagonal one, close to Euclidean,
    so the meeting line of two domains lies on the middle of the line between them. A pixel
    takes the label of the first pixel of the previous layer that reaches it.

    Parameters
    ----------
    labels : int32 (H, W)
        In: domain labels > 0, line pixels 0. Out: every reachable line pixel labelled.
    queue : int32 (n,)
        Work space with n >= number of zero pixels.

    Returns
    -------
    int
        Number of pixels assigned.
    """
    h, w = labels.shape
    n = 0
    # layer 1 from a scan; a negative label marks "assigned in this layer" so that it does
    # not act as a source before the layer ends
    for r in range(h):
        for c in range(w):
            if labels[r, c] != 0:
                continue
            for k in range(4):
                rr = r + _D4R[k]
                cc = c + _D4C[k]
                if 0 <= rr < h and 0 <= cc < w and labels[rr, cc] > 0:
                    labels[r, c] = -labels[rr, cc]
                    queue[n] = r * w + c
                    n += 1
                    break
    for i in range(n):
        p = queue[i]
        labels[p // w, p % w] = -labels[p // w, p % w]
    start = 0
    end = n
    layer = 2
    while end > start:
        use8 = (layer % 2) == 0
        nk = 8 if use8 else 4
        for i in range(start, end):
            p = queue[i]
            r = p // w
            c = p % w
            lab = labels[r, c]
            for k in range(nk):
                if use8:
                    rr = r + _D8R[k]
                    cc = c + _D8C[k]
                else:
                    rr = r + _D4R[k]
                    cc = c + _D4C[k]
                if 0 <= rr < h and 0 <= cc < w and labels[rr, cc] == 0:
                    labels[rr, cc] = lab
                    queue[n] = rr * w + cc
                    n += 1
        start = end
        end = n
        layer += 1
    return n


@njit(cache=True, inline="always")
def _qy_probe(labels, r, c, d, h, w, g):
    """Q-Y test of pixel (r, c) with label g: do its four probes at distance d (up, down,
    left, right) show at least two distinct labels other than g and the lines (0)?"""
    a = 0
    b = 0
    if r - d >= 0:
        x = labels[r - d, c]
        if x != g and x != 0:
            a = x
    if r + d < h:
        x = labels[r + d, c]
        if x != g and x != 0:
            if a == 0:
                a = x
            elif x != a:
                b = x
    if b == 0 and c - d >= 0:
        x = labels[r, c - d]
        if x != g and x != 0:
            if a == 0:
                a = x
            elif x != a:
                b = x
    if b == 0 and c + d < w:
        x = labels[r, c + d]
        if x != g and x != 0:
            if a != 0 and x != a:
                b = x
    return b != 0 and g != 0


@njit(cache=True)
def qy_corner_pixels(labels, d, out):
    """The Q-Y corner test (Steps 1-3, eq. 6) on every pixel.

    The four probes of pixel (r, c) are (r-d, c), (r+d, c), (r, c-d), (r, c+d). A pixel
    is a corner pixel when the probes carry at least two distinct labels other than its
    own (probes outside the image, or on label 0, do not count).

    Parameters
    ----------
    labels : int32 (H, W)
    d : int
        Probe distance in pixels, >= 1.
    out : bool (H, W)
        Set to the corner-pixel mask (Image IV).

    Returns
    -------
    int
        Number of corner pixels.
    """
    h, w = labels.shape
    count = 0
    for r in range(h):
        for c in range(w):
            g = labels[r, c]
            hit = _qy_probe(labels, r, c, d, h, w, g)
            out[r, c] = hit
            if hit:
                count += 1
    return count


@njit(cache=True)
def _bisect_left(a, v):
    """``np.searchsorted(a, v)`` for a sorted 1-D ``a``: the first index with a[i] >= v.

    Written out: numba compiles its searchsorted (with the comparisons of every dtype it
    might meet) for most of a second on the first call after an install."""
    lo = 0
    hi = a.shape[0]
    while lo < hi:
        mid = (lo + hi) // 2
        if a[mid] < v:
            lo = mid + 1
        else:
            hi = mid
    return lo


@njit(cache=True)
def _bisect_right(a, v):
    """``np.searchsorted(a, v, side="right")``: the first index with a[i] > v."""
    lo = 0
    hi = a.shape[0]
    while lo < hi:
        mid = (lo + hi) // 2
        if a[mid] <= v:
            lo = mid + 1
        else:
            hi = mid
    return lo


@njit(cache=True)
def group_pixels(pix, w, mask, ids, stack):
    """8-connected components of the pixels ``pix`` (sorted flat indices) of ``mask``.

    ``mask`` is cleared as the components are found. ``ids[i]`` gets the component number
    (0-based) of ``pix[i]``; returns the number of components.
    """
    n = pix.shape[0]
    h = mask.shape[0]
    ncomp = 0
    for i in range(n):
        p0 = pix[i]
        if not mask[p0 // w, p0 % w]:
            continue
        mask[p0 // w, p0 % w] = False
        top = 0
        stack[top] = p0
        top += 1
        while top > 0:
            top -= 1
            p = stack[top]
            r = p // w
            c = p % w
            j = _bisect_left(pix, p)
            ids[j] = ncomp
            for k in range(8):
                rr = r + _D8R[k]
                cc = c + _D8C[k]
                if 0 <= rr < h and 0 <= cc < w and mask[rr, cc]:
                    mask[rr, cc] = False
                    stack[top] = rr * w + cc
                    top += 1
        ncomp += 1
    return ncomp


@njit(cache=True)
def domain_moments(labels, line, nlab, area, open_area, sum_r, sum_c, sides, box):
    """Area, open (non-line) area, coordinate sums, image sides touched and bounding box.

    ``sides`` bits: 1 top row, 2 bottom row, 4 left column, 8 right column. ``box[g]`` is
    (row min, row max + 1, col min, col max + 1); it starts at (H, 0, W, 0).
    """
    h, w = labels.shape
    for r in range(h):
        for c in range(w):
            g = labels[r, c]
            if g <= 0 or g > nlab:
                continue
            area[g] += 1
            if not line[r, c]:
                open_area[g] += 1
            if r < box[g, 0]:
                box[g, 0] = r
            if r + 1 > box[g, 1]:
                box[g, 1] = r + 1
            if c < box[g, 2]:
                box[g, 2] = c
            if c + 1 > box[g, 3]:
                box[g, 3] = c + 1
            sum_r[g] += r
            sum_c[g] += c
            if r == 0:
                sides[g] |= 1
            if r == h - 1:
                sides[g] |= 2
            if c == 0:
                sides[g] |= 4
            if c == w - 1:
                sides[g] |= 8


@njit(cache=True)
def inner_points(labels, line, cen_r, cen_c, best_d, best_p):
    """For each label, the pixel of its open (non-line) part nearest its centroid.

    Falls back to any pixel of the label where it has no open pixel. ``best_d`` starts at
    +inf, ``best_p`` at -1.
    """
    h, w = labels.shape
    for r in range(h):
        for c in range(w):
            g = labels[r, c]
            if g <= 0:
                continue
            dr = r - cen_r[g]
            dc = c - cen_c[g]
            dd = dr * dr + dc * dc
            if line[r, c]:
                dd += 1e18  # any open pixel beats every line pixel
            if dd < best_d[g]:
                best_d[g] = dd
                best_p[g] = r * w + c


@njit(cache=True)
def trace_outline(labels, line, g, r0, c0, out_r, out_c):
    """Moore-neighbour trace of the outer boundary of label ``g`` from its first pixel.

    Pixels where ``line`` is True are not part of any label (pass an all-False mask to
    trace Image III, the line mask to trace Image I). (r0, c0) must be the first pixel of
    ``g`` (not on a line) in row-major order. The boundary pixels are
    written in order (clockwise in the image, i.e. with rows down) to ``out_r, out_c``;
    returns their number (0 when the buffer is too small, so the caller can retry).
    Tracing stops when the start pixel is entered again from the same direction (Jacob's
    criterion).
    """
    h, w = labels.shape
    # the 8 neighbours clockwise starting west: W, NW, N, NE, E, SE, S, SW
    dr = np.array([0, -1, -1, -1, 0, 1, 1, 1])
    dc = np.array([-1, -1, 0, 1, 1, 1, 0, -1])
    cap = out_r.shape[0]
    n = 0
    out_r[0] = r0
    out_c[0] = c0
    n = 1
    r = r0
    c = c0
    back = 0  # we entered (r0, c0) coming from its west neighbour (outside)
    first_dir = -1
    while True:
        found = -1
        for k in range(1, 9):
            j = (back + k) % 8
            rr = r + dr[j]
            cc = c + dc[j]
            if 0 <= rr < h and 0 <= cc < w and labels[rr, cc] == g and not line[rr, cc]:
                found = j
                break
        if found < 0:
            return n  # a single isolated pixel
        if r == r0 and c == c0:
            if first_dir < 0:
                first_dir = found
            elif found == first_dir:
                return n - 1  # back at the start, leaving as the first time
        # the new backtrack is the ring pixel scanned just before `found` (not in g),
        # expressed as a direction from the new current pixel
        pj = (found + 7) % 8
        br = r + dr[pj]
        bc = c + dc[pj]
        r = r + dr[found]
        c = c + dc[found]
        for k in range(8):
            if dr[k] == br - r and dc[k] == bc - c:
                back = k
                break
        if n >= cap:
            return 0
        out_r[n] = r
        out_c[n] = c
        n += 1
    return n


@njit(cache=True)
def douglas_peucker(xr, xc, i0, i1, eps, keep, stack):
    """Mark in ``keep`` the Douglas-Peucker vertices of the open chain ``x[i0..i1]``.

    The chain's end points are kept; a point is kept when it lies farther than ``eps``
    from the chord of the sub-chain that contains it.
    """
    keep[i0] = True
    keep[i1] = True
    top = 0
    stack[top, 0] = i0
    stack[top, 1] = i1
    top += 1
    while top > 0:
        top -= 1
        a = stack[top, 0]
        b = stack[top, 1]
        if b - a < 2:
            continue
        ar = xr[a]
        ac = xc[a]
        vr = xr[b] - ar
        vc = xc[b] - ac
        ln = np.sqrt(vr * vr + vc * vc)
        best = -1.0
        bi = -1
        for i in range(a + 1, b):
            pr = xr[i] - ar
            pc = xc[i] - ac
            if ln > 0:
                dist = abs(pr * vc - pc * vr) / ln
            else:
                dist = np.sqrt(pr * pr + pc * pc)
            if dist > best:
                best = dist
                bi = i
        if best > eps:
            keep[bi] = True
            stack[top, 0] = a
            stack[top, 1] = bi
            top += 1
            stack[top, 0] = bi
            stack[top, 1] = b
            top += 1


@njit(cache=True)
def susan_response(img, radius, t, g_frac, resp, cen_r, cen_c):
    """SUSAN corner response (Smith and Brady 1997) with the 6th-power similarity.

    For each nucleus, n = sum over the circular mask of exp(-((I - I0) / t)^6); the
    response is g - n where n < g (g = g_frac * n_max) and 0 elsewhere. The USAN centroid
    offset is written to ``cen_r, cen_c`` for the false-positive checks.
    """
    h, w = img.shape
    rad = int(np.floor(radius))
    offs_r = []
    offs_c = []
    for a in range(-rad, rad + 1):
        for b in range(-rad, rad + 1):
            if a * a + b * b <= radius * radius:
                offs_r.append(a)
                offs_c.append(b)
    m = len(offs_r)
    g = g_frac * m
    for r in range(rad, h - rad):
        for c in range(rad, w - rad):
            i0 = img[r, c]
            n = 0.0
            sr = 0.0
            sc = 0.0
            for k in range(m):
                x = (img[r + offs_r[k], c + offs_c[k]] - i0) / t
                x2 = x * x
                s = np.exp(-(x2 * x2 * x2))
                n += s
                sr += s * offs_r[k]
                sc += s * offs_c[k]
            if n < g:
                resp[r, c] = g - n
                cen_r[r, c] = sr / n
                cen_c[r, c] = sc / n
    return m


@njit(cache=True)
def relabel_inplace(labels, lut, line):
    """labels <- lut[labels]; pixels mapped to 0 from a label > 0 are marked in ``line``."""
    h, w = labels.shape
    for r in range(h):
        for c in range(w):
            g = labels[r, c]
            if g > 0:
                ng = lut[g]
                labels[r, c] = ng
                if ng == 0:
                    line[r, c] = True


@njit(cache=True)
def first_pixels(labels, line, first):
    """Flat index of the first non-line pixel (row-major) of each label (start at -1)."""
    h, w = labels.shape
    for r in range(h):
        for c in range(w):
            g = labels[r, c]
            if g > 0 and first[g] < 0 and not line[r, c]:
                first[g] = r * w + c


@njit(cache=True)
def count_label_changes(labels):
    """Number of 4-neighbour pixel pairs with different labels (both > 0)."""
    h, w = labels.shape
    n = 0
    for r in range(h):
        for c in range(w):
            g = labels[r, c]
            if c + 1 < w and labels[r, c + 1] != g:
                n += 1
            if r + 1 < h and labels[r + 1, c] != g:
                n += 1
    return n


@njit(cache=True)
def histogram(values, out):
    """out[v] += 1 for every value of the 2-D array ``values`` (no temporary copy)."""
    h, w = values.shape
    for r in range(h):
        for c in range(w):
            out[values[r, c]] += 1


@njit(cache=True)
def label_sizes(labels, out):
    """Pixels per label (``out`` has n + 1 entries)."""
    h, w = labels.shape
    for r in range(h):
        for c in range(w):
            out[labels[r, c]] += 1


@njit(cache=True)
def corner_labels(labels, pixels, order, ids, grow, out_c, out_l):
    """Unique (corner, label) pairs: labels at each corner's pixels and ``grow`` steps away.

    ``order`` sorts the corner pixels by corner id. Returns the number of pairs written.
    """
    h, w = labels.shape
    n = 0
    k = 0
    m = order.shape[0]
    seen = np.zeros(64, np.int64)
    while k < m:
        cid = ids[order[k]]
        ns = 0
        j = k
        while j < m and ids[order[j]] == cid:
            p = pixels[order[j]]
            r = p // w
            c = p % w
            for s in range(0, grow + 1):
                for q in range(4 if s > 0 else 1):
                    rr = r
                    cc = c
                    if s > 0:
                        if q == 0:
                            rr = max(r - s, 0)
                        elif q == 1:
                            rr = min(r + s, h - 1)
                        elif q == 2:
                            cc = max(c - s, 0)
                        else:
                            cc = min(c + s, w - 1)
                    g = labels[rr, cc]
                    if g <= 0:
                        continue
                    new = True
                    for t in range(ns):
                        if seen[t] == g:
                            new = False
                            break
                    if new and ns < 64:
                        seen[ns] = g
                        ns += 1
            j += 1
        for t in range(ns):
            out_c[n] = cid
            out_l[n] = seen[t]
            n += 1
        k = j
    return n


@njit(cache=True)
def sector_counts(labels, cx, cy, radius, nsamp, min_run, pair_c, pair_l, out):
    """How many separate angular sectors each domain has around each corner.

    The labels are read on a circle of ``radius`` pixels around corner ``k``'s centroid
    (``cx[k], cy[k]``: column, row) at ``nsamp`` points; runs shorter than ``min_run``
    samples (pixel flicker at a boundary) are dropped, equal neighbours joined, and the
    runs of each label counted. ``out[i]`` gets the count for the pair (``pair_c[i]``,
    ``pair_l[i]``) (pairs sorted by corner), at least 1.
    """
    h, w = labels.shape
    ox = np.empty(nsamp)
    oy = np.empty(nsamp)
    for s in range(nsamp):
        ox[s] = radius * np.cos(2.0 * np.pi * s / nsamp)
        oy[s] = radius * np.sin(2.0 * np.pi * s / nsamp)
    seq = np.empty(nsamp, np.int64)
    runs_l = np.empty(nsamp, np.int64)
    runs_n = np.empty(nsamp, np.int64)
    m = pair_c.shape[0]
    i = 0
    while i < m:
        k = pair_c[i]
        j = i
        while j < m and pair_c[j] == k:
            j += 1
        for s in range(nsamp):
            # np.rint: np.round's rounding (half to even), cheaper to compile
            c = int(np.rint(cx[k] + ox[s]))
            r = int(np.rint(cy[k] + oy[s]))
            if 0 <= r < h and 0 <= c < w:
                seq[s] = labels[r, c]
            else:
                seq[s] = 0
        # runs of the circular sequence, starting where the label changes
        start = 0
        for s in range(nsamp):
            if seq[s] != seq[s - 1]:
                start = s
                break
        nr = 0
        for t in range(nsamp):
            v = seq[(start + t) % nsamp]
            if nr > 0 and runs_l[nr - 1] == v:
                runs_n[nr - 1] += 1
            else:
                runs_l[nr] = v
                runs_n[nr] = 1
                nr += 1
        # drop short runs, join equal neighbours (circularly)
        nk = 0
        for t in range(nr):
            if runs_n[t] >= min_run:
                if nk > 0 and runs_l[nk - 1] == runs_l[t]:
                    runs_n[nk - 1] += runs_n[t]
                else:
                    runs_l[nk] = runs_l[t]
                    runs_n[nk] = runs_n[t]
                    nk += 1
        if nk > 1 and runs_l[nk - 1] == runs_l[0]:
            nk -= 1
        for q in range(i, j):
            cnt = 0
            for t in range(nk):
                if runs_l[t] == pair_l[q]:
                    cnt += 1
            out[q] = cnt if cnt > 1 else 1
        i = j


@njit(cache=True)
def image3_pass(labels, line, d, nlab, mask, area, open_area, sum_r, sum_c, sides, box):
    """One pass over Image III: Q-Y corner pixels (as :func:`qy_corner_pixels`), the
    4-neighbour label changes (as :func:`count_label_changes`, returned) and the domain
    moments (as :func:`domain_moments`), fused because each is one read of the image."""
    h, w = labels.shape
    changes = 0
    for r in range(h):
        for c in range(w):
            g = labels[r, c]
            if c + 1 < w and labels[r, c + 1] != g:
                changes += 1
            if r + 1 < h and labels[r + 1, c] != g:
                changes += 1
            # the test of _qy_probe, written out: as a call it cost a fifth of the whole
            # recognition time in this hottest loop
            a = 0
            b = 0
            if r - d >= 0:
                x = labels[r - d, c]
                if x != g and x != 0:
                    a = x
            if r + d < h:
                x = labels[r + d, c]
                if x != g and x != 0:
                    if a == 0:
                        a = x
                    elif x != a:
                        b = x
            if b == 0 and c - d >= 0:
                x = labels[r, c - d]
                if x != g and x != 0:
                    if a == 0:
                        a = x
                    elif x != a:
                        b = x
            if b == 0 and c + d < w:
                x = labels[r, c + d]
                if x != g and x != 0:
                    if a != 0 and x != a:
                        b = x
            mask[r, c] = b != 0 and g != 0
            if g <= 0 or g > nlab:
                continue
            area[g] += 1
            if not line[r, c]:
                open_area[g] += 1
            sum_r[g] += r
            sum_c[g] += c
            if r == 0:
                sides[g] |= 1
            if r == h - 1:
                sides[g] |= 2
            if c == 0:
                sides[g] |= 4
            if c == w - 1:
                sides[g] |= 8
            if r < box[g, 0]:
                box[g, 0] = r
            if r + 1 > box[g, 1]:
                box[g, 1] = r + 1
            if c < box[g, 2]:
                box[g, 2] = c
            if c + 1 > box[g, 3]:
                box[g, 3] = c + 1
    return changes


@njit(cache=True)
def count_runs(mask, value):
    """Number of runs (maximal horizontal stretches) of pixels equal to ``value`` in
    ``mask``: the provisional labels :func:`label_runs` needs room for."""
    h, w = mask.shape
    n = 0
    for r in range(h):
        prev = False
        for c in range(w):
            cur = mask[r, c] == value
            if cur and not prev:
                n += 1
            prev = cur
    return n


@njit(cache=True, inline="always")
def _find(parent, a):
    # path halving: every other node on the way points to its grandparent
    while parent[a] != a:
        parent[a] = parent[parent[a]]
        a = parent[a]
    return a


@njit(cache=True)
def label_runs(mask, value, conn8, labels, parent, sizes):
    """Connected components of the pixels of ``mask`` equal to ``value``.

    Two passes with union-find over runs: each run of a row gets a provisional label and is
    joined with the runs of the row above that touch it (4-connectivity: share a column;
    8-connectivity: also diagonally). A component's root is its smallest provisional
    label, i.e. its first run in row-major order, so the final labels 1..n number the
    components in the order of their first pixel, as ``scipy.ndimage.label`` does.

    Parameters
    ----------
    mask : bool (H, W)
    value : bool
        Which pixels are labelled.
    conn8 : bool
        8-connectivity instead of 4.
    labels : int32 (H, W)
        Out: component label per pixel, 0 elsewhere.
    parent : int32 (m,)
        Work space with m > :func:`count_runs` ``(mask, value)``.
    sizes : int64 (m,)
        Out: ``sizes[g]`` is the pixel count of component g (1..n); 0 in the rest.

    Returns
    -------
    int
        Number of components.
    """
    h, w = mask.shape
    k = 0
    for r in range(h):
        c = 0
        while c < w:
            if mask[r, c] != value:
                labels[r, c] = 0
                c += 1
                continue
            c0 = c
            while c < w and mask[r, c] == value:
                c += 1
            k += 1
            parent[k] = k
            sizes[k] = c - c0
            for cc in range(c0, c):
                labels[r, cc] = k
            if r > 0:
                lo = c0 - 1 if conn8 and c0 > 0 else c0
                hi = c + 1 if conn8 and c < w else c
                last = 0
                for cc in range(lo, hi):
                    p = labels[r - 1, cc]
                    if p > 0 and p != last:
                        last = p
                        ra = _find(parent, k)
                        rb = _find(parent, p)
                        if ra < rb:
                            parent[rb] = ra
                        elif rb < ra:
                            parent[ra] = rb
    # a parent always has a smaller provisional label than its child, so in increasing order
    # each parent is resolved before its children: parent[i] becomes -(final label), the
    # roots numbered in increasing order = components in the order of their first pixel
    # and the run lengths are summed into their final label (never above i, so sizes[i]
    # is read before anything is added to it)
    n = 0
    sizes[0] = 0
    for i in range(1, k + 1):
        p = parent[i]
        if p == i:
            n += 1
            parent[i] = -n
        else:
            parent[i] = parent[p]
        s = sizes[i]
        sizes[i] = 0
        sizes[-parent[i]] += s
    for i in range(k + 1, sizes.shape[0]):
        sizes[i] = 0
    for r in range(h):
        for c in range(w):
            p = labels[r, c]
            if p > 0:
                labels[r, c] = -parent[p]
    return n


@njit(cache=True)
def erode4(mask, value, out):
    """``out`` = pixels of ``mask`` equal to ``value`` whose 4 neighbours are too; outside
    the image counts as ``value`` (``scipy.ndimage.binary_erosion`` with its default
    cross and ``border_value=1``)."""
    h, w = mask.shape
    for r in range(h):
        for c in range(w):
            out[r, c] = (mask[r, c] == value
                         and (r == 0 or mask[r - 1, c] == value)
                         and (r == h - 1 or mask[r + 1, c] == value)
                         and (c == 0 or mask[r, c - 1] == value)
                         and (c == w - 1 or mask[r, c + 1] == value))


@njit(cache=True)
def overlay_indices(labels, line, cls, dark, out):
    """Palette index of every overlay pixel: ``cls[label]``, plus ``dark`` on line pixels
    (where the palette holds the darkened colours); ``out`` may be a view (a PNG row
    buffer behind its filter bytes)."""
    h, w = labels.shape
    for r in range(h):
        for c in range(w):
            v = cls[labels[r, c]]
            if line[r, c]:
                v += dark
            out[r, c] = v


@njit(cache=True)
def merge_close_points(x, y, radius, cell_key, order, ncols, parent):
    """Single-linkage groups of points closer than ``radius`` (distance <= radius).

    The points are binned in square cells of side ``radius`` (``cell_key`` = cell row *
    ``ncols`` + cell column, ``order`` sorts the points by it), so that every pair within
    ``radius`` lies in the same or neighbouring cells; such pairs are joined by union-find
    with the smaller index as root. ``parent`` (int64, n) gets each point's group number,
    0..m-1 in the order of the groups' smallest point (as
    ``scipy.sparse.csgraph.connected_components`` numbers them); returns m.
    """
    n = x.shape[0]
    for i in range(n):
        parent[i] = i
    r2 = radius * radius
    skeys = np.empty(n, dtype=cell_key.dtype)
    for i in range(n):
        skeys[i] = cell_key[order[i]]
    for i in range(n):
        ki = cell_key[i]
        cr = ki // ncols
        cc = ki - cr * ncols
        for dr in range(-1, 2):
            if cr + dr < 0:
                continue
            lo_key = (cr + dr) * ncols + max(cc - 1, 0)
            hi_key = (cr + dr) * ncols + min(cc + 1, ncols - 1)
            a = _bisect_left(skeys, lo_key)
            b = _bisect_right(skeys, hi_key)
            for t in range(a, b):
                j = order[t]
                if j <= i:
                    continue
                dx = x[i] - x[j]
                dy = y[i] - y[j]
                if dx * dx + dy * dy <= r2:
                    ra = _find(parent, i)
                    rb = _find(parent, j)
                    if ra < rb:
                        parent[rb] = ra
                    elif rb < ra:
                        parent[ra] = rb
    # parents precede their children: resolve in increasing order, numbering the roots
    m = 0
    for i in range(n):
        p = parent[i]
        if p == i:
            parent[i] = -(m + 1)
            m += 1
        else:
            parent[i] = parent[p]
    for i in range(n):
        parent[i] = -parent[i] - 1
    return m


@njit(cache=True)
def block_minmax(values, k, out_min, out_max):
    """Smallest and largest value of every k x k block of ``values`` (the last blocks of a
    row or column hold what is left); ``out_*`` have shape (ceil(H / k), ceil(W / k))."""
    h, w = values.shape
    bh, bw = out_min.shape
    for br in range(bh):
        for bc in range(bw):
            lo = values[br * k, bc * k]
            hi = lo
            for r in range(br * k, min(h, br * k + k)):
                for c in range(bc * k, min(w, bc * k + k)):
                    v = values[r, c]
                    if v < lo:
                        lo = v
                    if v > hi:
                        hi = v
            out_min[br, bc] = lo
            out_max[br, bc] = hi

"""Synthetic data with known answers, for tests and benchmarks (not used by the analysis).

- :func:`synthetic_network`: random planar contact networks with loops of 3 to 6+ sides
  and, optionally, bends (particles with 2 contacts).
- :func:`degrade` and :data:`VARIANTS`: the accuracy tests' variants of a rendered
  contact-network image (colour, inverted, JPEG with noise).
"""

import numpy as np

__all__ = ["synthetic_network", "colour_lines", "jpeg_with_noise", "VARIANTS", "degrade"]


def synthetic_network(rows, cols, *, spacing=1.0, jitter=0.2, merge=0.3, bends=0.0,
                      min_bend_angle=30.0, min_angle=30.0, seed=None):
    """A random planar contact network with loops of 3 to 6+ sides.

    Points on a jittered triangular lattice are joined by their Delaunay triangulation
    (triangles with an angle under ``min_angle`` degrees, the slivers of the hull, are left
    out); then random edges are removed, each merging the two loops beside it. Edges are
    only removed where both ends keep at least 3 contacts, except that with ``bends`` > 0 a
    removal may leave an end with 2 contacts (a bend) when its two remaining contacts turn
    by at least ``min_bend_angle`` degrees.

    Parameters
    ----------
    rows, cols : int
        Lattice size.
    spacing : float
        Lattice spacing (metres); radii are spacing / 2.
    jitter : float
        Uniform jitter of each point, in units of ``spacing`` (below 0.3 keeps the
        triangulation well shaped).
    merge : float
        Fraction of the interior edges to try to remove.
    bends : float
        Probability that a removal may create a bend.
    min_bend_angle : float
        Smallest turning angle (degrees) at a bend created.
    min_angle : float
        Smallest triangle angle kept from the triangulation.
    seed : int or numpy.random.Generator, optional

    Returns
    -------
    ContactNetwork
    """
    from .network import ContactNetwork

    rng = np.random.default_rng(seed)
    pts, tri = _lattice_triangles(rows, cols, spacing, jitter, min_angle, rng)
    e = np.sort(np.concatenate([tri[:, [0, 1]], tri[:, [1, 2]], tri[:, [0, 2]]]), axis=1)
    key, cnt = np.unique(e[:, 0] * len(pts) + e[:, 1], return_counts=True)
    edges = np.column_stack([key // len(pts), key % len(pts)])
    alive = _merge_loops(pts, edges, cnt == 2, merge, bends, min_bend_angle, rng)
    edges = edges[alive]
    used = np.unique(edges)
    remap = np.full(len(pts), -1)
    remap[used] = np.arange(len(used))
    return ContactNetwork(pts[used], np.full(len(used), spacing / 2), remap[edges])


def _lattice_triangles(rows, cols, spacing, jitter, min_angle, rng):
    """Jittered triangular lattice points (m) and their Delaunay triangles, slivers left out."""
    from scipy.spatial import Delaunay

    jj, ii = np.mgrid[0:rows, 0:cols]
    x = (ii + 0.5 * (jj % 2)).ravel().astype(float)
    y = (jj * np.sqrt(3) / 2).ravel()
    pts = np.column_stack([x, y]) + rng.uniform(-jitter, jitter, (rows * cols, 2))
    pts *= spacing
    tri = Delaunay(pts).simplices
    a = pts[tri]
    ok = np.ones(len(tri), bool)
    for k in range(3):
        u = a[:, (k + 1) % 3] - a[:, k]
        v = a[:, (k + 2) % 3] - a[:, k]
        cosv = (u * v).sum(1) / np.hypot(*u.T) / np.hypot(*v.T)
        ok &= np.degrees(np.arccos(np.clip(cosv, -1, 1))) >= min_angle
    return pts, tri[ok]


def _merge_loops(pts, edges, interior, merge, bends, min_bend_angle, rng):
    """Which edges stay after the random removals of :func:`synthetic_network`."""
    alive = np.ones(len(edges), bool)
    adj = [set() for _ in range(len(pts))]
    for k, (p, q) in enumerate(edges):
        adj[p].add(k)
        adj[q].add(k)
    n_try = int(merge * interior.sum())
    cand = rng.permutation(np.flatnonzero(interior))[:n_try]

    def turn_ok(v, removed):
        rest = [k for k in adj[v] if alive[k] and k != removed]
        if len(rest) != 2:
            return False
        d = [pts[edges[k][1] if edges[k][0] == v else edges[k][0]] - pts[v] for k in rest]
        norm = np.hypot(*d[0]) * np.hypot(*d[1])
        if not norm > 0:
            return False
        cosv = d[0] @ d[1] / norm
        inner = np.degrees(np.arccos(np.clip(cosv, -1, 1)))
        return 180.0 - inner >= min_bend_angle

    deg = np.zeros(len(pts), int)
    np.add.at(deg, edges.ravel(), 1)
    for k in cand:
        p, q = edges[k]
        allow_bend = rng.random() < bends
        good = True
        for v in (p, q):
            if deg[v] - 1 >= 3:
                continue
            if deg[v] - 1 == 2 and allow_bend and turn_ok(v, k):
                continue
            good = False
        if good:
            alive[k] = False
            deg[p] -= 1
            deg[q] -= 1
    return alive


def colour_lines(img):
    """A force-chain style colouring of a dark-on-white contact image (for accuracy tests).

    Parameters
    ----------
    img : ndarray of uint8, shape (H, W)

    Returns
    -------
    ndarray of uint8, shape (H, W, 3)
        The line colour varies from blue to yellow across the image; coverage (darkness)
        is kept, so antialiased edges blend into white as before.
    """
    h, w = img.shape
    x = np.linspace(0, 1, w)[None, :, None]
    col = np.concatenate([255 * x, 80 + 150 * x, 140 - 120 * x], axis=2) * np.ones((h, 1, 1))
    cov = (1 - img / 255.0)[..., None]
    return np.round(255 - cov * (255 - col)).astype(np.uint8)


def jpeg_with_noise(img, rng, *, quality=60, noise=0.05):
    """JPEG compression then Gaussian noise (``noise`` times the 0-255 range), clipped.

    Parameters
    ----------
    img : ndarray of uint8, shape (H, W) or (H, W, 3)
    rng : numpy.random.Generator
    quality : int, optional
        JPEG quality, 1-95.
    noise : float, optional
        Standard deviation of the noise as a fraction of 255.

    Returns
    -------
    ndarray of uint8
        The shape of ``img``.
    """
    import io

    from PIL import Image

    buf = io.BytesIO()
    Image.fromarray(img).save(buf, format="JPEG", quality=quality)
    out = np.asarray(Image.open(buf)).astype(float)
    out += rng.normal(0, noise * 255, out.shape)
    return np.clip(np.round(out), 0, 255).astype(np.uint8)


#: The image variants of the accuracy tests, for :func:`degrade`.
VARIANTS = ("plain", "colour", "inverted", "jpeg_noise")


def degrade(img, variant, seed=0):
    """One of the accuracy tests' variants of a rendered image.

    Parameters
    ----------
    img : ndarray of uint8, shape (H, W)
        A rendered contact-network image (dark lines on white).
    variant : str
        One of :data:`VARIANTS`: ``"plain"`` as it is, ``"colour"``
        (:func:`colour_lines`), ``"inverted"`` (light lines on dark) or ``"jpeg_noise"``
        (:func:`jpeg_with_noise`).
    seed : int, optional
        Seed of the noise of ``"jpeg_noise"``.

    Returns
    -------
    ndarray of uint8
        (H, W), or (H, W, 3) for ``"colour"``.
    """
    if variant == "plain":
        return img
    if variant == "colour":
        return colour_lines(img)
    if variant == "inverted":
        return 255 - img
    if variant == "jpeg_noise":
        return jpeg_with_noise(img, np.random.default_rng(seed))
    raise ValueError(f"unknown image variant {variant!r}; expected one of {VARIANTS}")

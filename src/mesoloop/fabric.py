"""Fabric of a 2D contact network: the tensor of contact normals and its anisotropies.

The fabric tensor of the contact normals ``n`` (unit vectors from the centre of i to the
centre of j, one per contact) is

.. math:: F_{ij} = \\frac{\\sum_c w_c\\, n_i n_j}{\\sum_c w_c},

a symmetric 2x2 tensor with trace 1: ``w_c = 1`` gives the contact fabric, ``w_c`` the
contact's normal force the force-weighted fabric. A direction ``theta`` and its opposite
give the same ``n n``, so the tensor describes orientations, not directions.

Anisotropy
----------
With ``F1 >= F2`` the principal values of a trace-1 tensor, its anisotropy is
``a = 2 (F1 - F2)``. This is the ``a`` of the second-order Fourier form of the density of
normals, ``E(theta) = (1 + a cos 2(theta - theta_a)) / (2 pi)``, whose tensor is
``F = I / 2 + (a / 4) [[cos 2 theta_a, sin 2 theta_a], [sin 2 theta_a, -cos 2 theta_a]]``:
0 for an isotropic network (a square or a triangular lattice, or random normals as their
number grows), at most 2 (every normal along one line). ``theta_a`` is the major principal
direction, counter-clockwise from x.

Normal-force anisotropy
-----------------------
With the mean normal force per orientation ``f(theta) = f0 (1 + a_n cos 2(theta -
theta_a))`` on the same principal axes as the contacts, the force-weighted fabric has the
anisotropy ``a_f = (a_c + a_n) / (1 + a_c a_n / 2)`` (the product of the two Fourier forms
adds ``a_c a_n / 2`` to the mean and a fourth harmonic, which a second-order tensor does not
see), so :func:`normal_force_anisotropy` returns ``a_n = (a_f - a_c) / (1 - a_c a_f / 2)``.
It is exact for coaxial forms; where the principal directions of the two tensors part, it is
an estimate (the fourth harmonics of real networks also count).

Conventions: x to the right, y up; angles in degrees counter-clockwise from x in
``[0, 180)`` (90: vertical, the loading direction); forces in N, compression positive.
"""

import math

import numpy as np

__all__ = [
    "anisotropy",
    "area_fraction",
    "contact_normals",
    "fabric_measures",
    "fabric_tensor",
    "mechanical_coordination_number",
    "mobilised_friction",
    "normal_force_anisotropy",
]


def contact_normals(position, contacts):
    """Unit normals of disk-disk contacts, from the centre of i to the centre of j.

    Parameters
    ----------
    position : (N, 2) array_like of float
        Disk centres, m.
    contacts : (M, 2) array_like of int
        Touching pairs ``(i, j)``, indices into ``position``.

    Returns
    -------
    (M, 2) numpy.ndarray of float
        ``(x_j - x_i) / |x_j - x_i|``; a pair with coincident centres (no direction) gets
        NaN, so that it cannot pass for a direction.
    """
    p = np.asarray(position, dtype=np.float64).reshape(-1, 2)
    c = np.asarray(contacts, dtype=np.int64).reshape(-1, 2)
    branch = p[c[:, 1]] - p[c[:, 0]]
    length = np.hypot(branch[:, 0], branch[:, 1])
    with np.errstate(invalid="ignore", divide="ignore"):
        return branch / length[:, None]


def fabric_tensor(normals, weights=None):
    """The fabric tensor ``sum w n n / sum w`` (2x2, symmetric, trace 1).

    Parameters
    ----------
    normals : (M, 2) array_like of float
        Unit contact normals (see :func:`contact_normals`); their sign does not matter.
    weights : (M,) array_like of float, optional
        One non-negative weight per contact (default 1: the contact fabric; the normal
        forces: the force-weighted fabric).

    Returns
    -------
    (2, 2) numpy.ndarray of float
        All NaN where there is no contact or the weights sum to 0 (no orientation is
        defined).
    """
    n = np.asarray(normals, dtype=np.float64).reshape(-1, 2)
    w = np.ones(len(n)) if weights is None else np.asarray(weights, dtype=np.float64)
    if w.shape != (len(n),):
        raise ValueError(f"weights must have shape ({len(n)},), got {w.shape}")
    total = w.sum()
    if len(n) == 0 or not total > 0:
        return np.full((2, 2), np.nan)
    return np.einsum("c,ci,cj->ij", w, n, n) / total


def anisotropy(tensor):
    """Anisotropy ``a = 2 (F1 - F2) / (F1 + F2)`` and major direction of a 2x2 tensor.

    Parameters
    ----------
    tensor : (2, 2) array_like of float
        A fabric tensor (trace 1, so ``a = 2 (F1 - F2)``) or any symmetric tensor with a
        positive trace; only its symmetric part is used.

    Returns
    -------
    a : float
        In ``[0, 2]`` for a fabric tensor; NaN for a NaN tensor or a zero trace.
    theta : float
        Direction of the major principal axis, degrees counter-clockwise from x, in
        ``[0, 180)``; 0 where the tensor is isotropic (no direction stands out).
    """
    t = np.asarray(tensor, dtype=np.float64)
    xx, yy, xy = t[0, 0], t[1, 1], 0.5 * (t[0, 1] + t[1, 0])
    trace = xx + yy
    if not (np.isfinite(trace) and np.isfinite(xy)) or trace == 0:
        return math.nan, math.nan
    # principal values of a 2x2 symmetric tensor: mean +- the radius of Mohr's circle
    radius = math.hypot(0.5 * (xx - yy), xy)
    theta = 0.5 * math.degrees(math.atan2(2.0 * xy, xx - yy)) if radius > 0 else 0.0
    # half of atan2 is in (-90, 90]; [0, 180) keeps the vertical, the major direction of a
    # sample loaded from the top, away from the jump
    if theta < 0.0:
        theta += 180.0
    return 2.0 * (2.0 * radius) / trace, theta


def normal_force_anisotropy(a_contacts, a_force_weighted):
    """Anisotropy ``a_n`` of the mean normal force per orientation (coaxial forms).

    Parameters
    ----------
    a_contacts : float
        Anisotropy of the contact fabric, ``a_c``.
    a_force_weighted : float
        Anisotropy of the force-weighted fabric, ``a_f``.

    Returns
    -------
    float
        ``(a_f - a_c) / (1 - a_c a_f / 2)`` (see the module notes); NaN where either is.
    """
    ac, af = float(a_contacts), float(a_force_weighted)
    return (af - ac) / (1.0 - 0.5 * ac * af)


def mobilised_friction(stress):
    """Mobilised friction ``sin phi = (s1 - s3) / (s1 + s3)`` of a 2D stress.

    Parameters
    ----------
    stress : (2, 2) array_like of float
        Compression positive (e.g. the Love stress); its symmetric part is used. Or a pair
        ``(sigma1, sigma3)`` of principal (or wall) stresses.

    Returns
    -------
    float
        NaN where ``s1 + s3`` is 0.
    """
    s = np.asarray(stress, dtype=np.float64)
    if s.shape == (2,):
        s1, s3 = float(s[0]), float(s[1])
    else:
        # principal values: the centre of Mohr's circle plus and minus its radius
        mean = 0.5 * (s[0, 0] + s[1, 1])
        radius = math.hypot(0.5 * (s[0, 0] - s[1, 1]), 0.5 * (s[0, 1] + s[1, 0]))
        s1, s3 = mean + radius, mean - radius
    total = s1 + s3
    return (s1 - s3) / total if total != 0 else math.nan


def area_fraction(radius, walls):
    """Solid area over box area: ``sum pi r^2 / ((x_right - x_left)(y_top - y_bottom))``.

    Overlaps of touching disks (of order 1e-3 of a radius under the paper's stresses) are
    not subtracted.

    Parameters
    ----------
    radius : (N,) array_like of float
        m.
    walls : (4,) array_like of float
        ``x_left, x_right, y_bottom, y_top``, m.

    Returns
    -------
    float
    """
    r = np.asarray(radius, dtype=np.float64)
    w = np.asarray(walls, dtype=np.float64)
    box = (w[1] - w[0]) * (w[3] - w[2])
    return float(np.pi * np.sum(r * r) / box) if box > 0 else math.nan


def mechanical_coordination_number(contacts, n_particles):
    """``Z_m = 2 M' / N'``: the coordination number without rattlers.

    Rattlers are the disks removed by peeling, repeatedly, those with fewer than 2 contacts
    (:func:`mesoloop.network.rattler_mask`); ``M'`` counts the contacts between the others.

    Parameters
    ----------
    contacts : (M, 2) array_like of int
    n_particles : int

    Returns
    -------
    float
        0 where every disk is a rattler.
    """
    from .network.core import rattler_mask

    c = np.ascontiguousarray(np.asarray(contacts, dtype=np.int64).reshape(-1, 2))
    removed = rattler_mask(c, int(n_particles))
    kept = ~(removed[c[:, 0]] | removed[c[:, 1]]) if len(c) else np.zeros(0, bool)
    n = int(n_particles) - int(removed.sum())
    return 2.0 * int(kept.sum()) / n if n else 0.0


def fabric_measures(position, contacts, normal_force):
    """The contact fabric and the force-weighted fabric of a network, with anisotropies.

    Parameters
    ----------
    position : (N, 2) array_like of float
    contacts : (M, 2) array_like of int
        Disk-disk contacts only (wall contacts have no branch between two centres).
    normal_force : (M,) array_like of float
        N, compression positive.

    Returns
    -------
    dict of str to float
        ``fabric_xx, fabric_yy, fabric_xy`` (the contact fabric, trace 1),
        ``fabric_anisotropy`` (``a_c``), ``fabric_angle`` (its major direction, degrees),
        ``force_fabric_anisotropy`` (``a_f``, of the force-weighted fabric) and
        ``force_anisotropy`` (``a_n``, :func:`normal_force_anisotropy`); NaN without
        contacts.
    """
    n = contact_normals(position, contacts)
    f = fabric_tensor(n)
    ac, theta = anisotropy(f)
    af, _ = anisotropy(fabric_tensor(n, np.asarray(normal_force, dtype=np.float64)))
    return {"fabric_xx": float(f[0, 0]), "fabric_yy": float(f[1, 1]),
            "fabric_xy": float(f[0, 1]), "fabric_anisotropy": ac, "fabric_angle": theta,
            "force_fabric_anisotropy": af, "force_anisotropy": normal_force_anisotropy(ac, af)}

"""The fabric tensor and its anisotropies on hand-built packings with known fabric."""

import math

import numpy as np
import pytest
from scipy.spatial import cKDTree

from mesoloop import fabric


def square_lattice(n, spacing=1.0, shear=0.0):
    """An n x n square lattice of touching disks (x' = x + shear y) and its contacts."""
    i, j = np.meshgrid(np.arange(n), np.arange(n), indexing="ij")
    pos = np.column_stack([(i + shear * j).ravel(), j.ravel()]).astype(float) * spacing
    idx = (i * n + j)
    pairs = [np.column_stack([idx[:-1, :].ravel(), idx[1:, :].ravel()]),   # along x
             np.column_stack([idx[:, :-1].ravel(), idx[:, 1:].ravel()])]   # along y
    return pos, np.vstack(pairs), [len(p) for p in pairs]


def triangular_lattice(n, rows, stretch=1.0):
    """Rows of n disks, odd rows shifted by half a spacing, row height stretched."""
    pos = {}
    for r in range(rows):
        for k in range(n):
            pos[(k, r)] = (k + 0.5 * (r % 2), stretch * r * math.sqrt(3) / 2)
    ids = {key: m for m, key in enumerate(pos)}
    horizontal, up_right, up_left = [], [], []
    for (k, r), m in ids.items():
        if (k + 1, r) in ids:
            horizontal.append((m, ids[(k + 1, r)]))
        right, left = ((k, r + 1), (k - 1, r + 1)) if r % 2 == 0 else ((k + 1, r + 1),
                                                                        (k, r + 1))
        if right in ids:
            up_right.append((m, ids[right]))
        if left in ids:
            up_left.append((m, ids[left]))
    return (np.array(list(pos.values())), np.array(horizontal + up_right + up_left),
            (len(horizontal), len(up_right), len(up_left)))


def test_square_lattice_is_isotropic():
    pos, contacts, _ = square_lattice(6)
    f = fabric.fabric_tensor(fabric.contact_normals(pos, contacts))
    np.testing.assert_allclose(f, np.eye(2) / 2, atol=1e-15)
    a, theta = fabric.anisotropy(f)
    assert a == 0.0 and theta == 0.0
    m = fabric.fabric_measures(pos, contacts, np.ones(len(contacts)))
    assert m["fabric_anisotropy"] == 0.0 and m["force_anisotropy"] == 0.0


@pytest.mark.parametrize("gamma", [0.25, 1.0, 2.0])
def test_sheared_square_lattice(gamma):
    # bonds (1, 0) and (gamma, 1) in equal numbers: F = (e_x e_x + n n) / 2 with
    # n = (gamma, 1) / sqrt(1 + gamma^2), so F_xx - F_yy = gamma^2 / (1 + gamma^2),
    # 2 F_xy = gamma / (1 + gamma^2): a = 2 gamma / sqrt(1 + gamma^2), tan 2 theta = 1 / gamma
    pos, contacts, counts = square_lattice(7, spacing=0.01, shear=gamma)
    assert counts[0] == counts[1]
    f = fabric.fabric_tensor(fabric.contact_normals(pos, contacts))
    g2 = 1 + gamma**2
    np.testing.assert_allclose(f, [[(1 + gamma**2 / g2) / 2, gamma / (2 * g2)],
                                   [gamma / (2 * g2), 1 / (2 * g2)]], rtol=1e-12)
    a, theta = fabric.anisotropy(f)
    assert a == pytest.approx(2 * gamma / math.sqrt(g2), rel=1e-12)
    assert theta == pytest.approx(0.5 * math.degrees(math.atan(1 / gamma)), rel=1e-12)
    assert np.trace(f) == pytest.approx(1.0, abs=1e-13)


@pytest.mark.parametrize("stretch", [1.0, 1.5, 0.6])
def test_stretched_triangular_lattice(stretch):
    # bond families: horizontal (1, 0) and the two diagonals (+-1/2, s sqrt(3)/2), whose
    # squared x component is (1/4) / (1/4 + 3 s^2 / 4) = 1 / (1 + 3 s^2)
    pos, contacts, (nh, nr, nl) = triangular_lattice(8, 7, stretch)
    assert nr == nl and len(contacts) == nh + nr + nl
    c2 = 1 / (1 + 3 * stretch**2)
    fxx = (nh + 2 * nr * c2) / (nh + 2 * nr)
    f = fabric.fabric_tensor(fabric.contact_normals(pos, contacts))
    np.testing.assert_allclose(f, [[fxx, 0], [0, 1 - fxx]], atol=1e-14)
    a, theta = fabric.anisotropy(f)
    assert a == pytest.approx(2 * abs(2 * fxx - 1), abs=1e-13)
    if stretch > 1.2:  # diagonals steeper than 60 degrees outweigh the horizontals
        assert theta == pytest.approx(90.0, abs=1e-9)
    if stretch == 1.0:
        # the unstretched lattice: a is set by the bond counts alone, a = 2 |nh - nr| /
        # (nh + 2 nr) (each family at 60 degrees from the others: isotropic per bond)
        assert a == pytest.approx(2 * abs(nh - nr) / (nh + 2 * nr), abs=1e-13)


def test_triangular_lattice_with_equal_families_is_isotropic():
    # three families of one bond each at 0, 60 and 120 degrees: F = I / 2 exactly
    n = np.array([[1, 0], [0.5, math.sqrt(3) / 2], [-0.5, math.sqrt(3) / 2]])
    f = fabric.fabric_tensor(n)
    np.testing.assert_allclose(f, np.eye(2) / 2, atol=1e-15)
    assert fabric.anisotropy(f)[0] == pytest.approx(0.0, abs=1e-15)


def test_random_isotropic_network():
    # points uniform in a square; contacts between those closer than d. The square's
    # symmetry makes the expected fabric I / 2; for M normals of independent uniform
    # orientations a = 2 |mean exp(2 i theta)| and P(a > t) = exp(-M t^2 / 4), so
    # t = sqrt(4 ln(1e6) / M) is exceeded once in a million networks
    rng = np.random.default_rng(20261216)
    pts = rng.random((4000, 2))
    contacts = np.array(sorted(cKDTree(pts).query_pairs(0.025)))
    m = len(contacts)
    assert m > 3000
    n = fabric.contact_normals(pts, contacts)
    a, _ = fabric.anisotropy(fabric.fabric_tensor(n))
    reference = 2 * abs(np.mean(np.exp(2j * np.arctan2(n[:, 1], n[:, 0]))))
    assert a == pytest.approx(reference, rel=1e-9)
    assert a < math.sqrt(4 * math.log(1e6) / m)


def test_force_weighted_fabric_of_a_square_lattice():
    # horizontal bonds carry fh, vertical fv: the force-weighted fabric is
    # diag(fh, fv) / (fh + fv); contacts isotropic, so a_n = a_f = 2 (fv - fh) / (fh + fv)
    pos, contacts, (nx, ny) = square_lattice(5)
    fh, fv = 1.0, 3.0
    force = np.r_[np.full(nx, fh), np.full(ny, fv)]
    m = fabric.fabric_measures(pos, contacts, force)
    n = fabric.contact_normals(pos, contacts)
    np.testing.assert_allclose(fabric.fabric_tensor(n, force),
                               np.diag([fh, fv]) / (fh + fv), atol=1e-15)
    assert m["fabric_anisotropy"] == 0.0
    assert m["force_fabric_anisotropy"] == pytest.approx(2 * (fv - fh) / (fh + fv))
    assert m["force_anisotropy"] == pytest.approx(2 * (fv - fh) / (fh + fv))


@pytest.mark.parametrize("ac, an, theta0", [(0.3, 0.5, 90.0), (0.2, -0.1, 30.0),
                                            (0.0, 0.4, 0.0)])
def test_fourier_forms(ac, an, theta0):
    # a density of normals (1 + ac cos 2(t - t0)) and a mean normal force
    # (1 + an cos 2(t - t0)) on a uniform grid of orientations (exact for these
    # trigonometric polynomials): the tensor is I/2 + (ac/4) R(2 t0), and a_n comes back
    k = 720
    t = (np.arange(k) + 0.5) * np.pi / k
    u = 2 * (t - math.radians(theta0))
    n = np.column_stack([np.cos(t), np.sin(t)])
    density = 1 + ac * np.cos(u)
    force = 1 + an * np.cos(u)
    f = fabric.fabric_tensor(n, density)
    c, s = math.cos(2 * math.radians(theta0)), math.sin(2 * math.radians(theta0))
    np.testing.assert_allclose(f, np.eye(2) / 2 + ac / 4 * np.array([[c, s], [s, -c]]),
                               atol=1e-14)
    a_c, theta = fabric.anisotropy(f)
    assert a_c == pytest.approx(ac, abs=1e-13)
    if ac:
        assert theta == pytest.approx(theta0, abs=1e-9)
    a_f, _ = fabric.anisotropy(fabric.fabric_tensor(n, density * force))
    assert a_f == pytest.approx(abs(ac + an) / (1 + ac * an / 2), abs=1e-13)
    if ac + an > 0:
        assert fabric.normal_force_anisotropy(a_c, a_f) == pytest.approx(an, abs=1e-12)


def test_no_contacts_is_nan_not_a_number_made_up():
    f = fabric.fabric_tensor(np.zeros((0, 2)))
    assert np.isnan(f).all()
    assert all(math.isnan(v) for v in fabric.anisotropy(f))
    m = fabric.fabric_measures(np.zeros((3, 2)), np.zeros((0, 2), int), np.zeros(0))
    assert all(math.isnan(v) for v in m.values())


def test_mobilised_friction():
    # principal stresses 3 and 1 (sin phi = 1/2), rotated by 30 degrees
    r = np.array([[math.cos(0.5), -math.sin(0.5)], [math.sin(0.5), math.cos(0.5)]])
    s = r @ np.diag([3.0, 1.0]) @ r.T
    assert fabric.mobilised_friction(s) == pytest.approx(0.5, rel=1e-12)
    assert fabric.mobilised_friction((3.0, 1.0)) == 0.5
    assert fabric.mobilised_friction(np.eye(2)) == 0.0


def test_area_fraction_of_a_square_lattice():
    # n x n disks of radius r touching in a box of side 2 r n: pi / 4
    n, r = 6, 0.002
    phi = fabric.area_fraction(np.full(n * n, r), [0, 2 * r * n, -1.0, -1.0 + 2 * r * n])
    assert phi == pytest.approx(math.pi / 4, rel=1e-12)


def test_mechanical_coordination_number():
    # a 3 x 3 lattice (9 disks, 12 contacts) with a chain of two disks hanging from a
    # corner and one loose disk: the chain and the loose disk are rattlers, Z_m = 24 / 9
    _, contacts, _ = square_lattice(3)
    contacts = np.vstack([contacts, [[0, 9], [9, 10]]])
    assert fabric.mechanical_coordination_number(contacts, 12) == pytest.approx(24 / 9)
    assert fabric.mechanical_coordination_number(np.zeros((0, 2), int), 4) == 0.0

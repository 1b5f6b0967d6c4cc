"""Force chains: a hand-built column, and a plain-Python reference of the same criterion."""

import math

import numpy as np
import pytest

from mesoloop import InputError
from mesoloop.chains import draw_chains, force_chains, particle_stress
from mesoloop.network import ContactNetwork
from mesoloop.network.examples import example_files
from mesoloop.network.readers import read_csv_network


def _lattice_column(rows=8, cols=5, column=2, heavy=10.0, light=1.0, side=0.5, walls=True):
    """A square lattice of touching disks (radius 1) whose column ``column`` carries
    ``heavy`` on its vertical contacts, the other columns ``light``, rows ``side``."""
    r = 1.0
    pos = np.array([[2 * r * c, 2 * r * k] for k in range(rows) for c in range(cols)], float)
    idx = lambda k, c: k * cols + c  # noqa: E731
    contacts, fn = [], []
    for k in range(rows):
        for c in range(cols):
            if c + 1 < cols:
                contacts.append((idx(k, c), idx(k, c + 1)))
                fn.append(side)
            if k + 1 < rows:
                contacts.append((idx(k, c), idx(k + 1, c)))
                fn.append(heavy if c == column else light)
    net = ContactNetwork(pos, np.full(len(pos), r), np.array(contacts),
                         normal_force=np.array(fn), shear_force=np.zeros(len(fn)))
    if walls:
        top = 2 * r * (rows - 1) + r
        wc, wf = [], []
        for c in range(cols):
            f = heavy if c == column else light
            wc += [(idx(0, c), 2), (idx(rows - 1, c), 3)]
            wf += [f, f]
        for k in range(rows):
            wc += [(idx(k, 0), 0), (idx(k, cols - 1), 1)]
            wf += [side, side]
        net.meta = {"wall_contacts": np.array(wc), "wall_normal_force": np.array(wf),
                    "wall_shear_force": np.zeros(len(wf)),
                    "walls": np.array([-r, 2 * r * (cols - 1) + r, -r, top])}
    return net


@pytest.mark.parametrize("walls", [True, False])
def test_column_is_one_chain_of_its_length(walls):
    rows, cols, column = 8, 5, 2
    net = _lattice_column(rows, cols, column, walls=walls)
    ch = force_chains(net)
    assert ch.n_chains == 1
    want = [k * cols + column for k in range(rows)]
    got = list(ch.particles[0])
    assert got in (want, want[::-1])
    assert ch.n_particles.tolist() == [rows]
    assert ch.path_length[0] == pytest.approx(2.0 * (rows - 1))
    assert ch.orientation[0] == pytest.approx(90.0)
    assert ch.angle_to_axis()[0] == pytest.approx(0.0)
    assert not ch.closed[0]
    s = ch.summary()
    assert s["n_chains"] == 1
    assert s["chain_particle_fraction"] == pytest.approx(rows / (rows * cols))
    assert s["chain_stress_ratio"] > 1.0


def test_column_stress_closed_form():
    # an inner particle of the heavy column: sigma_yy = 2 R F / (pi R^2), sigma_xx from the
    # two side contacts 2 R f / (pi R^2), compression positive
    net = _lattice_column()
    s = particle_stress(net)
    p = 3 * 5 + 2
    assert s[p, 1, 1] == pytest.approx(2 * 10.0 / math.pi)
    assert s[p, 0, 0] == pytest.approx(2 * 0.5 / math.pi)
    assert s[p, 0, 1] == pytest.approx(0.0, abs=1e-12)
    # walls add the bottom particle's support: with them it is stressed like the inner ones
    assert s[2, 1, 1] == pytest.approx(2 * 10.0 / math.pi)
    assert particle_stress(net, walls=False)[2, 1, 1] == pytest.approx(10.0 / math.pi)


def test_alpha_rule_on_a_zigzag():
    # branches alternate at +-35 degrees from y: each inner particle's major axis is y, so
    # every link is 35 degrees off it: one chain at alpha 45, none at 30
    theta = math.radians(35)
    n = 7
    pos = np.zeros((n, 2))
    for k in range(1, n):
        sign = 1 if k % 2 else -1
        pos[k] = pos[k - 1] + 2 * np.array([sign * math.sin(theta), math.cos(theta)])
    free = np.array([[40.0 + 3 * k, 0.0] for k in range(6)])  # no contacts: lower the mean
    contacts = np.array([[k, k + 1] for k in range(n - 1)])
    net = ContactNetwork(np.vstack([pos, free]), np.ones(n + len(free)), contacts,
                         normal_force=np.full(n - 1, 5.0))
    ch = force_chains(net, alpha=45)
    assert ch.n_particles.tolist() == [n]
    assert ch.angle_to_axis()[0] == pytest.approx(0.0, abs=1e-9)
    assert force_chains(net, alpha=30).n_chains == 0
    # and three particles at least: the same zigzag of two links is a chain, of one not
    assert force_chains(ContactNetwork(np.vstack([pos[:3], free]), np.ones(9), contacts[:2],
                                       normal_force=np.full(2, 5.0))).n_chains == 1
    assert force_chains(ContactNetwork(np.vstack([pos[:2], free]), np.ones(8), contacts[:1],
                                       normal_force=np.full(1, 5.0))).n_chains == 0
    with pytest.raises(InputError):
        force_chains(net, alpha=90)
    with pytest.raises(InputError):
        force_chains(ContactNetwork(pos, np.ones(n), contacts))


# -- a plain-Python reference of the same criterion ------------------------------------------

def _reference_chains(net, alpha=45.0):
    n = net.n_particles
    sig = [[[0.0, 0.0], [0.0, 0.0]] for _ in range(n)]
    for k in range(net.n_contacts):
        i, j = (int(v) for v in net.contacts[k])
        bx, by = net.branch_vectors[k]
        d = math.hypot(bx, by)
        nx, ny = bx / d, by / d
        fn = float(net.normal_force[k])
        fs = float(net.shear_force[k])
        fx, fy = -fn * nx - fs * ny, -fn * ny + fs * nx  # on i
        ov = net.radii[i] + net.radii[j] - d
        ai, aj = net.radii[i] - ov / 2, net.radii[j] - ov / 2
        for p, (rx, ry), (gx, gy) in ((i, (ai * nx, ai * ny), (fx, fy)),
                                      (j, (-aj * nx, -aj * ny), (-fx, -fy))):
            sig[p][0][0] -= rx * gx
            sig[p][0][1] -= 0.5 * (rx * gy + ry * gx)
            sig[p][1][0] -= 0.5 * (rx * gy + ry * gx)
            sig[p][1][1] -= ry * gy
    major, direction = [], []
    for p in range(n):
        a = math.pi * net.radii[p] ** 2
        m = np.array(sig[p]) / a
        w, v = np.linalg.eigh(m)
        major.append(w[1])
        direction.append(v[:, 1])
    mean = sum(major) / n
    high = [m > mean for m in major]
    lim = math.cos(math.radians(alpha))
    choice = {}  # (particle, side) -> (score, partner, contact)
    for k in range(net.n_contacts):
        i, j = (int(v) for v in net.contacts[k])
        if not (high[i] and high[j]):
            continue
        bx, by = net.branch_vectors[k]
        d = math.hypot(bx, by)
        ci = (bx * direction[i][0] + by * direction[i][1]) / d
        cj = -(bx * direction[j][0] + by * direction[j][1]) / d
        if abs(ci) < lim or abs(cj) < lim:
            continue
        for p, q, c in ((i, j, ci), (j, i, cj)):
            key = (p, c < 0)
            cand = (-abs(c), q, k)
            if key not in choice or cand < choice[key]:
                choice[key] = cand
    kept = {}
    for (p, side), (_, q, k) in choice.items():
        kept.setdefault(k, set()).add(p)
    adj = {p: [] for p in range(n)}
    for k, ends in kept.items():
        if len(ends) == 2:
            i, j = (int(v) for v in net.contacts[k])
            adj[i].append(j)
            adj[j].append(i)
    seen, chains = set(), set()
    for p in range(n):
        if p in seen or not adj[p]:
            continue
        comp, stack = set(), [p]
        while stack:
            x = stack.pop()
            if x in comp:
                continue
            comp.add(x)
            stack.extend(adj[x])
        seen |= comp
        if len(comp) >= 3:
            chains.add(frozenset(comp))
    return chains, major


def _random_snapshot(seed):
    particles, contacts = example_files()
    net = read_csv_network(particles, contacts)
    rng = np.random.default_rng(seed)
    keep = rng.random(net.n_contacts) < 0.9
    fn = rng.lognormal(0.0, 0.8, keep.sum())
    fs = rng.uniform(-0.4, 0.4, keep.sum()) * fn
    return ContactNetwork(net.positions, net.radii, net.contacts[keep], normal_force=fn,
                          shear_force=fs)


@pytest.mark.parametrize("seed", range(6))
def test_same_chains_as_plain_reference(seed):
    net = _random_snapshot(seed)
    ch = force_chains(net)
    want, major = _reference_chains(net)
    assert np.allclose(ch.major_stress, major, rtol=1e-9, atol=1e-12)
    got = {frozenset(p.tolist()) for p in ch.particles}
    assert len(got) == ch.n_chains  # no particle twice
    assert got == want
    assert len(want) > 5
    # paths: consecutive particles touch
    pairs = {tuple(sorted(map(int, c))) for c in net.contacts}
    for p in ch.particles:
        assert all(tuple(sorted((int(a), int(b)))) in pairs for a, b in zip(p[:-1], p[1:]))


def test_draw_chains_marks_the_chain():
    net = _lattice_column()
    ch = force_chains(net)
    img = draw_chains(net, ch, px_per_diameter=20)
    assert img.ndim == 3 and img.shape[2] == 3
    red = (img[..., 0] > 150) & (img[..., 1] < 120)
    assert red.sum() > 0
    cols = np.flatnonzero(red.any(axis=0))
    # the chain is the middle column: red only around its x
    from mesoloop.network import render_network

    rend = render_network(net, px_per_diameter=20)
    x = rend.world_to_pixel(net.positions[[2]])[0, 0]
    assert np.all(np.abs(cols - x) < 10)

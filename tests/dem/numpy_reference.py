"""The engine's model, one whole step, in plain numpy: the slow, obvious reference.

:class:`NumpyStep` holds its own copy of a :class:`mesoloop.dem.DEMSystem`'s state and
advances it exactly as the module notes of :mod:`mesoloop.dem.engine` describe, without any
of the engine's machinery (no cell list, no list of disks near the walls, no blocks, no
rebuild triggers): every disk is checked against every wall, the disk pairs are found by an
all-pairs search, forces are gathered with ``np.bincount``.

Conventions as in the engine: SI units, disks of thickness t; walls 0 left (x = walls[0]),
1 right, 2 bottom (y = walls[2]), 3 top, with outward normals n_w (from a disk towards the
wall) ``(-1, 0), (1, 0), (0, -1), (0, 1)``; shear forces are scalars along t = (-n_y, n_x), n
the unit normal from a disk to its partner (the other disk, or the wall).

The test suite compares the engine with it (``tests/dem/test_step_reference.py``), and the
benchmarks time it (``benchmarks/bench_dem.py``) and use its pair forces
(``benchmarks/bench_dem_lammps.py``).
"""

import numpy as np

__all__ = ["NumpyStep", "all_pairs_within", "numpy_pair_forces", "shear_of_pairs"]

WALL_NORMAL = np.array([[-1.0, 0.0], [1.0, 0.0], [0.0, -1.0], [0.0, 1.0]])


def all_pairs_within(pos, rad, reach):
    """Every pair i < j with |x_j - x_i| < R_i + R_j + reach, by an all-pairs search.

    Parameters
    ----------
    pos : (N, 2) float
        m.
    rad : (N,) float
        m.
    reach : float
        m.

    Returns
    -------
    i, j : (M,) int64
        Sorted by i, then j.
    """
    n = len(rad)
    out_i, out_j = [], []
    # rows in chunks, so that memory stays at a few N-long rows at a time
    for lo in range(0, n, 256):
        rows = np.arange(lo, min(n, lo + 256))
        d = np.hypot(pos[None, :, 0] - pos[rows, None, 0], pos[None, :, 1] - pos[rows, None, 1])
        later = np.arange(n)[None, :] > rows[:, None]
        near = (d < rad[rows, None] + rad[None, :] + reach) & later
        a, b = np.nonzero(near)
        out_i.append(rows[a])
        out_j.append(b)
    return np.concatenate(out_i).astype(np.int64), np.concatenate(out_j).astype(np.int64)


def pair_contact_forces(pos, vel, om, ri, rj, kn, shear, i, j, inv_kappa, mu, dt,
                        full_radius_lever=False):
    """The disk-disk law on the pairs ``(i, j)``, each pair at once.

    Parameters
    ----------
    pos, vel : (N, 2) float
    om : (N,) float
    ri, rj, kn : (M,) float
        Radii (m) and normal stiffness (N/m) of each pair.
    shear : (M,) float
        Shear history (N, along t); replaced by the new shear forces.
    i, j : (M,) int
    inv_kappa, mu, dt : float
        ks / kn, the Coulomb coefficient, s.
    full_radius_lever : bool
        Take the sliding velocity with the full radii instead of R - overlap/2 (LAMMPS's
        ``pair_style granular``; the torques keep R - overlap/2).

    Returns
    -------
    fx, fy : (M,) float
        Force of j on i, N.
    ti, tj : (M,) float
        Torque of the shear force on i and on j, N m.
    fn, fs : (M,) float
        Normal and shear force, N (zero for pairs apart).
    """
    d = pos[j] - pos[i]
    dist = np.sqrt(d[:, 0] ** 2 + d[:, 1] ** 2)
    touch = dist < ri + rj
    n = d / dist[:, None]
    ov = np.where(touch, ri + rj - dist, 0.0)
    fn = kn * ov
    ai, aj = ri - 0.5 * ov, rj - 0.5 * ov
    bi, bj = (ri, rj) if full_radius_lever else (ai, aj)
    dv = vel[j] - vel[i]
    # velocity of j's contact point relative to i's, along t = (-n_y, n_x)
    vs = dv[:, 1] * n[:, 0] - dv[:, 0] * n[:, 1] - om[j] * bj - om[i] * bi
    fs = np.where(touch, shear + kn * inv_kappa * vs * dt, 0.0)
    fs = np.clip(fs, -mu * fn, mu * fn)
    shear[:] = fs
    fx = -fn * n[:, 0] - fs * n[:, 1]
    fy = -fn * n[:, 1] + fs * n[:, 0]
    return fx, fy, ai * fs, aj * fs, fn, fs


def gather(i, j, fx, fy, ti, tj, n):
    """(3, N): force x, y and torque on each disk from the pair forces (j gets minus)."""
    return np.stack([np.bincount(i, fx, n) - np.bincount(j, fx, n),
                     np.bincount(i, fy, n) - np.bincount(j, fy, n),
                     np.bincount(i, ti, n) + np.bincount(j, tj, n)])


def numpy_pair_forces(s, full_radius_lever=False):
    """Pair forces of the engine's model on the neighbour list of a DEMSystem ``s``.

    Updates ``s.shear`` and returns (3, N): the force x, y and the torque on each disk from
    the disk-disk contacts. ``full_radius_lever``: see :func:`pair_contact_forces`.
    """
    i, j = s.nb_i, s.nb_j
    fx, fy, ti, tj, _, _ = pair_contact_forces(
        s.position, s.velocity, s.omega, s.radius[i], s.radius[j], s.pair_kn, s.shear, i, j,
        s.inv_kappa, s.friction, s.dt, full_radius_lever)
    return gather(i, j, fx, fy, ti, tj, s.n)


class NumpyStep:
    """A copy of an engine's state, advanced one step at a time in plain numpy.

    Parameters
    ----------
    s : mesoloop.dem.DEMSystem
        Copied (nothing of it is kept). Its walls must have been set with ``set_walls``
        (or left fixed).
    reach : float, optional
        Pairs closer than R_i + R_j + reach at the copy are the pairs the reference follows
        (m); it must stay above twice what a disk moves in the steps
        taken, which :meth:`check_pairs` asserts (default 4 skins of the engine: a
        dense packing pressed by moving walls has disks that cross a skin in 50 steps).

    Attributes
    ----------
    position, velocity : (N, 2) float
    omega : (N,) float
    i, j : (M,) int64
        The followed pairs, i < j.
    shear : (M,) float
        Their shear history, N (taken from the engine's list where it has the pair).
    walls, wall_velocity, wall_force, wall_stiffness, wall_integral_velocity : (4,) float
    wall_shear : (N, 4) float
    force : (3, N) float
        Contact force x, y and torque on each disk at the last step (before gravity and
        damping).
    """

    def __init__(self, s, reach=None):
        self.n = s.n
        self.position = s.position.copy()
        self.velocity = s.velocity.copy()
        self.omega = s.omega.copy()
        self.radius = s.radius.copy()
        self.mass = s.mass.copy()
        self.inertia = 0.5 * self.mass * self.radius**2
        self.start_position = self.position.copy()
        self.reach = 4.0 * s.skin if reach is None else float(reach)
        self.i, self.j = all_pairs_within(self.position, self.radius, self.reach)
        ri, rj = self.radius[self.i], self.radius[self.j]
        if s.mode == 0:
            # deformability mode: kn = A E* / L, A = 2 min(R) t, L = R_i + R_j
            self.kn = s.emod_t * 2.0 * np.minimum(ri, rj) / (ri + rj)
        else:
            self.kn = np.full(len(self.i), s.kn_const)
        self.kn_wall = 2.0 * s.emod_t if s.mode == 0 else s.kn_const
        self.shear = shear_of_pairs(s, self.i, self.j)
        self.walls = s.walls.copy()
        self.wall_velocity = s.wall_velocity.copy()
        self.wall_mode = s.wall_mode.copy()
        self.wall_target = s.wall_target.copy()
        self.wall_integral_steps = s.wall_integral_steps.copy()
        self.wall_integral_velocity = s.wall_integral_velocity.copy()
        self.wall_force = s.wall_force.copy()
        self.wall_stiffness = s.wall_stiffness.copy()
        self.wall_shear = s.wall_shear.copy()
        for name in ("inv_kappa", "friction", "wall_friction", "damping", "gravity", "dt",
                     "thickness", "servo_gain", "servo_max_velocity"):
            setattr(self, name, float(getattr(s, name)))
        self.force = np.zeros((3, self.n))
        self.step_count = s.step_count

    def check_pairs(self):
        """Assert that no disk has moved far enough to meet a pair that is not followed."""
        moved = np.hypot(*(self.position - self.start_position).T).max()
        assert 2.0 * moved < self.reach, "disks moved too far for the pairs followed"

    def wall_contacts(self):
        """Disk-wall forces on every disk and their sums on each wall.

        Updates ``wall_shear``. Returns (3, N) force x, y and torque on the disks, the
        normal force on each wall (4,) and the sum of the contact stiffnesses on it (4,).
        """
        pos, vel, om, r = self.position, self.velocity, self.omega, self.radius
        w = self.walls
        gap = np.stack([pos[:, 0] - w[0] - r, w[1] - pos[:, 0] - r,
                        pos[:, 1] - w[2] - r, w[3] - pos[:, 1] - r], axis=1)  # (N, 4)
        touch = gap < 0.0
        ov = np.where(touch, -gap, 0.0)
        fn = self.kn_wall * ov
        nwx, nwy = WALL_NORMAL[:, 0], WALL_NORMAL[:, 1]
        tx, ty = -nwy, nwx
        lever = r[:, None] - ov
        # the wall moves along its normal only: the contact point's velocity relative to
        # the disk's, along t, is minus the disk's (translation and spin)
        vs = -(vel[:, 0:1] * tx + vel[:, 1:2] * ty) - om[:, None] * lever
        ks = self.kn_wall * self.inv_kappa
        fs = np.where(touch, self.wall_shear + ks * vs * self.dt, 0.0)
        fs = np.clip(fs, -self.wall_friction * fn, self.wall_friction * fn)
        self.wall_shear = fs
        f = np.stack([(-fn * nwx + fs * tx).sum(axis=1), (-fn * nwy + fs * ty).sum(axis=1),
                      (lever * fs).sum(axis=1)])
        return f, fn.sum(axis=0), self.kn_wall * touch.sum(axis=0)

    def step(self):
        """One step: contact forces, damping, gravity, leapfrog, then the walls."""
        pos, vel, om = self.position, self.velocity, self.omega
        i, j = self.i, self.j
        fx, fy, ti, tj, _, _ = pair_contact_forces(
            pos, vel, om, self.radius[i], self.radius[j], self.kn, self.shear, i, j,
            self.inv_kappa, self.friction, self.dt)
        wall_f, self.wall_force, self.wall_stiffness = self.wall_contacts()
        self.force = gather(i, j, fx, fy, ti, tj, self.n) + wall_f
        F = self.force.copy()
        F[1] -= self.mass * self.gravity
        # local damping F - alpha |F| sign(v), np.sign(0) = 0
        V = np.stack([vel[:, 0], vel[:, 1], om])
        F -= self.damping * np.abs(F) * np.sign(V)
        vel[:, 0] += F[0] / self.mass * self.dt
        vel[:, 1] += F[1] / self.mass * self.dt
        om += F[2] / self.inertia * self.dt
        pos += vel * self.dt
        self.move_walls()
        self.step_count += 1

    def move_walls(self):
        """The walls' update from this step's wall forces (the law of ``set_walls``)."""
        w = self.walls
        height, width = w[3] - w[2], w[1] - w[0]
        vmax = self.servo_max_velocity
        for k in range(4):
            if self.wall_mode[k] == 0:
                self.wall_velocity[k] = self.wall_target[k]
                continue
            length = (height if k < 2 else width) * self.thickness
            err = self.wall_target[k] - self.wall_force[k] / length
            if self.wall_stiffness[k] > 0.0:
                # servo: inward speed G err, G = gain L t / (sum kn dt), and the PI part
                up = self.servo_gain * length / (self.wall_stiffness[k] * self.dt) * err
                if self.wall_integral_steps[k] > 0.0:
                    self.wall_integral_velocity[k] = np.clip(
                        self.wall_integral_velocity[k] + up / self.wall_integral_steps[k],
                        -vmax, vmax)
                inward = np.clip(up + self.wall_integral_velocity[k], -vmax, vmax)
            else:
                inward = vmax if err > 0.0 else -vmax
            # inward is +x for the left wall, -x right, +y bottom, -y top
            self.wall_velocity[k] = -inward * WALL_NORMAL[k].sum()
        self.walls += self.wall_velocity * self.dt


def shear_of_pairs(s, i, j):
    """The shear history the engine ``s`` stores for the pairs ``(i, j)`` (0 if unlisted)."""
    keys = s.nb_i * s.n + s.nb_j
    order = np.argsort(keys)
    want = i * s.n + j
    pos = np.clip(np.searchsorted(keys[order], want), 0, max(len(keys) - 1, 0))
    out = np.zeros(len(i))
    if len(keys):
        found = keys[order][pos] == want
        out[found] = s.shear[order][pos[found]]
    return out

"""Compiled kernels of the 2D DEM engine (private: call them through :mod:`mesoloop.dem`).

Conventions shared by every kernel
----------------------------------
- Particles are disks; ``pos`` (N, 2) and ``vel`` (N, 2) in m and m/s, ``omega`` (N,) in
  rad/s counter-clockwise. Forces are in N for a disk of thickness t.
- The neighbour list is a half list in CSR form: particle i owns the pairs
  ``k in range(nb_start[i], nb_start[i + 1])`` with partners ``nb_j[k] > i`` in ascending
  order. ``shear[k]`` is the shear force of pair k, a scalar along the contact tangent
  t = (-n_y, n_x), n the unit vector from i to j: storing it in the contact frame is what
  rotates it with the frame.
- Forces are never scattered: the pair pass writes each pair's force into its own slot
  and the particle pass gathers them in a fixed order (own pairs, then the pairs where the
  particle is j, listed by ``rv_start``/``rv_k`` in ascending k). Reductions over particles go
  through fixed blocks of ``BLOCK`` particles summed in block order. Results are therefore
  bitwise independent of the number of threads and of scheduling.
- Walls: index 0 left (x = walls[0]), 1 right, 2 bottom (y = walls[2]), 3 top. The outward
  normal of wall w (from a particle towards the wall) is ``WALL_NX[w], WALL_NY[w]``.
- The step kernels and :func:`measure` take the state as four named tuples of the engine's
  arrays and scalars: :class:`Disks`, :class:`PairList`, :class:`WallSet`, :class:`Params`.
- The contact laws (disk-disk and disk-wall) are written once, as small inlined functions
  (:func:`pair_normal`, :func:`wall_normal`, :func:`shear_update`, :func:`coulomb`,
  :func:`pair_force`) that the step kernels and :func:`measure` share.
"""

import math
from collections import namedtuple

import numpy as np
from numba import njit, prange

from .._jit import twin as _twin

BLOCK = 256
PAIR_BLOCK = 1024

# outward normals of the walls: left, right, bottom, top
WALL_NX = np.array([-1.0, 1.0, 0.0, 0.0])
WALL_NY = np.array([0.0, 0.0, -1.0, 1.0])

# status bits returned by run_steps
ST_REBUILD = 1
ST_HEIGHT = 2
ST_BAD = 4

# columns of the per-block output of the particle pass
_NCOL = 10  # 0-3 wall force, 4-7 wall stiffness sum, 8 max displacement^2, 9 bad flag

# The state the step kernels work on, in four objects (module level, so that numba's disk
# cache can name their types). They hold references to the engine's arrays, so a kernel
# writing into a field writes into the engine's state.
Disks = namedtuple("Disks", ["pos", "vel", "omega", "radius", "mass", "inertia", "inv_mass",
                             "inv_inertia", "ref_pos", "frc", "block_out"])
Disks.__doc__ = """The disks, N of them, in nblocks = ceil(N / BLOCK) blocks.

pos, vel : (N, 2) float
    Centres (m) and velocities (m/s) at the half step before.
omega : (N,) float
    rad/s, counter-clockwise.
radius, mass, inertia, inv_mass, inv_inertia : (N,) float
    m, kg, kg m^2 and their inverses.
ref_pos : (N, 2) float
    Centres at the last rebuild (for the rebuild trigger).
frc : (3, N) float
    Work array: force x, y and torque on each disk.
block_out : (nblocks, _NCOL) float
    Work array: what each block of disks reports to the step (see :func:`particle_pass`).
"""

PairList = namedtuple("PairList", ["start", "i", "j", "static", "rv_start", "rv_k", "shear",
                                   "force", "scratch"])
PairList.__doc__ = """The half neighbour list of M pairs (see the module notes).

start : (N + 1,) int64
    Particle i owns the pairs ``start[i]:start[i + 1]``.
i, j : (M,) int64
    The two disks of each pair, i < j.
static : (3, M) float
    R_i, R_j (m) and kn (N/m) of each pair, fixed while the list lives.
rv_start : (N + 1,) int64; rv_k : (M,) int64
    Reverse index: particle p is j in the pairs ``rv_k[rv_start[p]:rv_start[p + 1]]``.
shear : (M,) float
    Shear force history, N, along t = (-n_y, n_x).
force : (4, M) float
    Work array: ``(fx, fy, ti, tj)`` of each pair (force of j on i, torques on i and j).
scratch : (6, M) float
    Work array of the pair pass.
"""

WallSet = namedtuple("WallSet", ["coord", "vel", "mode", "target", "isteps", "vint", "force",
                                 "stiffness", "shear", "cand_start", "cand", "ref"])
WallSet.__doc__ = """The four walls (0 left, 1 right, 2 bottom, 3 top) and their contacts.

coord, vel : (4,) float
    Coordinates (m) and velocities along them (m/s).
mode : (4,) int64
    0 velocity, 1 servo (see :func:`run_steps`).
target : (4,) float
    m/s (velocity) or Pa (servo).
isteps, vint : (4,) float
    Integral time in steps of each servo's PI law, and its integral part (m/s).
force, stiffness : (4,) float
    Normal force on each wall (N) and the sum of its contact stiffnesses (N/m), last step.
shear : (N, 4) float
    Shear force history of each disk-wall contact, N, along t = (-n_wy, n_wx).
cand_start : (nblocks + 1,) int64; cand : (K,) int64
    The disks that may touch a wall before the next rebuild, per block.
ref : (4,) float
    Coordinates at the last rebuild.
"""

Params = namedtuple("Params", ["kn_wall", "inv_kappa", "mu", "mu_wall", "alpha", "gravity",
                               "dt", "thickness", "gain", "vmax", "half_skin2", "wall_reach"])
Params.__doc__ = """Scalar parameters of a run, all float.

kn_wall : N/m, the normal stiffness of a disk-wall contact; inv_kappa : ks / kn;
mu, mu_wall : Coulomb coefficients disk-disk and disk-wall; alpha : local damping;
gravity : m/s^2 along -y; dt : s; thickness : m; gain, vmax : the servo law's gain and
velocity cap (m/s); half_skin2 : (skin / 2)^2, m^2, and wall_reach : m, the rebuild
triggers of the disks and of the walls.
"""


# ------------------------------------------------------------------------ the contact law
# Each law is written once, here, and inlined where it is used: in the step kernels and in
# measure (which clips the stored shear without incrementing it), so the forces measured
# are those the step applies, to the last bit.

@njit(cache=True, error_model="numpy", inline="always")
def coulomb(fs, lim):
    """``fs`` clipped to [-lim, lim] (the Coulomb limit, lim = mu Fn >= 0), N."""
    return min(max(fs, -lim), lim)


@njit(cache=True, error_model="numpy", inline="always")
def pair_normal(dx, dy, ri, rj, kn):
    """Geometry and normal force of a disk-disk contact.

    Parameters
    ----------
    dx, dy : float
        Centre of j minus centre of i, m.
    ri, rj, kn : float
        Radii (m) and normal stiffness (N/m).

    Returns
    -------
    c : float
        1.0 if the disks overlap, else 0.0. Everything below is masked with it rather than
        branched on, so that a loop over random pairs stays vectorised.
    d : float
        Centre distance, m. The unit normal from i to j is (dx, dy) / d; the caller forms
        it: the step as ``dx * (1 / d)`` (one division, which vectorises), the records as
        ``dx / d`` (the exact quotient they have always used, so that history values stay
        bitwise what they were).
    fn : float
        Normal force, N (kn times the overlap; 0 when apart).
    ov, ai, aj : float
        Overlap (m, 0 when apart) and the lever arms R - overlap/2 of i and j (m).
    """
    rs = ri + rj
    d2 = dx * dx + dy * dy
    c = 1.0 if d2 < rs * rs else 0.0
    d = math.sqrt(d2)
    ov = (rs - d) * c
    fn = kn * ov
    return c, d, fn, ov, ri - 0.5 * ov, rj - 0.5 * ov


@njit(cache=True, error_model="numpy", inline="always")
def pair_force(fn, fs, nx, ny):
    """Force of j on i, N, from the normal and shear forces (fs along t = (-ny, nx))."""
    return -fn * nx - fs * ny, -fn * ny + fs * nx


@njit(cache=True, error_model="numpy", inline="always")
def wall_normal(x, y, r, walls, w, kn_wall):
    """Gap, normal force and lever arm of disk (x, y, r) against wall w.

    Parameters
    ----------
    x, y, r : float
        Centre and radius of the disk, m.
    walls : (4,) float
        Wall coordinates, m.
    w : int
        0 left, 1 right, 2 bottom, 3 top.
    kn_wall : float
        N/m.

    Returns
    -------
    gap : float
        m; the disk touches the wall when ``gap < 0``.
    fn, a : float
        Normal force (N) and lever arm R - overlap (m); meaningful only when touching.
    """
    if w == 0:
        gap = x - walls[0] - r
    elif w == 1:
        gap = walls[1] - x - r
    elif w == 2:
        gap = y - walls[2] - r
    else:
        gap = walls[3] - y - r
    ov = -gap
    return gap, kn_wall * ov, r - ov


@njit(cache=True, error_model="numpy", inline="always")
def shear_update(stored, kn, inv_kappa, vs, dt, c, mu, fn):
    """The incremental shear force with the Coulomb limit, N.

    ``(stored + ks vs dt) c`` (ks = kn inv_kappa; vs the tangential velocity of the contact
    point, m/s; c the touch mask, 1.0 or 0.0) clipped to mu fn.
    """
    return coulomb((stored + kn * inv_kappa * vs * dt) * c, mu * fn)


def _pair_forces(disks, pairs, prm):
    """Forces of every listed pair at the current positions; updates the shear history.

    Parameters
    ----------
    disks : Disks
        Read: ``pos``, ``vel``, ``omega``.
    pairs : PairList
        Writes, for pair k = (i, j), ``force[:, k] = (fx, fy, ti, tj)``: the force exerted by
        j on i and the torques the shear force puts on i and on j; updates ``shear``. Pairs
        not touching get zeros and lose their shear history.
    prm : Params
        Read: ``inv_kappa``, ``mu``, ``dt``.

    Notes
    -----
    In blocks of ``PAIR_BLOCK`` pairs (for the threads), two loops: the first gathers what
    the pair needs from its two disks into ``pairs.scratch`` (6, M) (indirect loads, which
    the compiler does not vectorise), the second does the contact law on contiguous arrays,
    which it vectorises; one loop doing both runs at about 1.3 times the time.
    """
    pos = disks.pos
    vel = disks.vel
    omega = disks.omega
    nb_i = pairs.i
    nb_j = pairs.j
    static = pairs.static
    shear = pairs.shear
    pf = pairs.force
    scratch = pairs.scratch
    inv_kappa = prm.inv_kappa
    mu = prm.mu
    dt = prm.dt
    m = nb_j.shape[0]
    nblocks = (m + PAIR_BLOCK - 1) // PAIR_BLOCK
    for b in prange(nblocks):
        lo = b * PAIR_BLOCK
        hi = min(m, lo + PAIR_BLOCK)
        for k in range(lo, hi):
            i = nb_i[k]
            j = nb_j[k]
            scratch[0, k] = pos[j, 0] - pos[i, 0]
            scratch[1, k] = pos[j, 1] - pos[i, 1]
            scratch[2, k] = vel[j, 0] - vel[i, 0]
            scratch[3, k] = vel[j, 1] - vel[i, 1]
            scratch[4, k] = omega[i]
            scratch[5, k] = omega[j]
        _contact_law(lo, hi, scratch, static, shear, pf, inv_kappa, mu, dt)


@njit(cache=True, error_model="numpy", inline="always")
def _contact_law(lo, hi, g, static, shear, pf, inv_kappa, mu, dt):
    """The disk-disk law on pairs ``lo:hi`` from the gathered ``g`` (no indirection)."""
    # an unsigned index: numba then emits no wraparound test for negative indices, which
    # would keep the loop from being vectorised
    for k in range(np.uint64(lo), np.uint64(hi)):
        kn = static[2, k]
        dx = g[0, k]
        dy = g[1, k]
        c, d, fn, _, ai, aj = pair_normal(dx, dy, static[0, k], static[1, k], kn)
        inv_d = 1.0 / d
        nx = dx * inv_d
        ny = dy * inv_d
        # tangent t = (-ny, nx); tangential velocity of j's contact point relative to i's
        vs = g[3, k] * nx - g[2, k] * ny - g[5, k] * aj - g[4, k] * ai
        fs = shear_update(shear[k], kn, inv_kappa, vs, dt, c, mu, fn)
        shear[k] = fs
        fx, fy = pair_force(fn, fs, nx, ny)
        pf[0, k] = fx
        pf[1, k] = fy
        pf[2, k] = ai * fs
        pf[3, k] = aj * fs


def _particle_pass(disks, pairs, walls, prm):
    """Gather forces, add wall contacts, damping and gravity, and advance one step.

    Parameters
    ----------
    disks : Disks
        Advanced in place (``pos``, ``vel``, ``omega``); ``frc`` is scratch and
        ``block_out`` receives each block's report (below).
    pairs : PairList
        Read: ``start``, ``rv_start``, ``rv_k`` and the pair forces ``force``.
    walls : WallSet
        Read: ``coord``, ``cand_start``, ``cand``; updates ``shear``.
    prm : Params
        Read: ``kn_wall``, ``inv_kappa``, ``mu_wall``, ``alpha``, ``gravity``, ``dt``.

    Notes
    -----
    Leapfrog as in PFC: v(t + dt/2) = v(t - dt/2) + (F + F_d)/m dt, x(t + dt) = x(t) +
    v(t + dt/2) dt, with the local damping F_d = -alpha |F| sign(v(t - dt/2)) on x, y and the
    rotation. The forces are gathered by :func:`_gather_block`. ``block_out[b]`` receives,
    for block b: the normal force each wall takes from the block's disks (cols 0-3), the sum
    of their wall-contact stiffness (4-7) (:func:`_wall_contacts`), the largest squared
    displacement since ``ref_pos`` (8) and 1.0 if a disk has a non-finite position or its
    centre crossed a wall (9) (:func:`_check_block`).
    """
    # taken here, outside the parallel loop, and handed to the helpers: written through
    # disks.block_out inside them (and its shape read here), the threaded loop's writes
    # were lost with numba 0.68 (the serial twin's were not)
    block_out = disks.block_out
    n = disks.pos.shape[0]
    nblocks = block_out.shape[0]
    for b in prange(nblocks):
        lo = b * BLOCK
        hi = min(n, lo + BLOCK)
        _gather_block(b, lo, hi, disks, pairs, walls, prm, block_out)
        # advancing and checking in two loops runs faster than in one
        _advance(lo, hi, disks.pos, disks.vel, disks.omega, disks.mass, disks.inv_mass,
                 disks.inv_inertia, disks.frc, prm.alpha, prm.gravity, prm.dt)
        _check_block(b, lo, hi, disks, walls.coord, block_out)


@njit(cache=True, error_model="numpy", inline="always")
def _gather_block(b, lo, hi, disks, pairs, walls, prm, block_out):
    """Force and torque on disks ``lo:hi`` (block b) into ``disks.frc``, walls included.

    Particle p gathers its own pairs ``force[:, start[p]:start[p + 1]]`` (the force on it,
    torque row 2), then the pairs where it is j, ``rv_k[rv_start[p]:rv_start[p + 1]]`` in
    ascending k (minus the force, torque row 3): a fixed order. Then the wall contacts
    (:func:`_wall_contacts`, which fills ``block_out[b, 0:8]``; ``block_out`` is
    ``disks.block_out``). Gravity is not in ``frc``.
    """
    frc = disks.frc
    nb_start = pairs.start
    rv_start = pairs.rv_start
    rv_k = pairs.rv_k
    pf = pairs.force
    for i in range(lo, hi):
        fx = 0.0
        fy = 0.0
        tq = 0.0
        for k in range(nb_start[i], nb_start[i + 1]):
            fx += pf[0, k]
            fy += pf[1, k]
            tq += pf[2, k]
        for q in range(rv_start[i], rv_start[i + 1]):
            k = rv_k[q]
            fx -= pf[0, k]
            fy -= pf[1, k]
            tq += pf[3, k]
        frc[0, i] = fx
        frc[1, i] = fy
        frc[2, i] = tq
    _wall_contacts(b, disks, walls, prm, block_out)


@njit(cache=True, error_model="numpy", inline="always")
def _wall_contacts(b, disks, walls, prm, block_out):
    """The wall contacts of block b's disks: forces and torques added to ``disks.frc``.

    Only the disks listed in ``walls.cand`` (those of block b at ``cand_start[b]:
    cand_start[b + 1]``) can touch a wall before the next rebuild; their wall contacts
    update ``walls.shear``. ``block_out[b, 0:4]`` (``disks.block_out``) receives the normal
    force each wall takes from them (N), ``[b, 4:8]`` the sum of their wall-contact
    stiffnesses (N/m).
    """
    pos = disks.pos
    vel = disks.vel
    omega = disks.omega
    radius = disks.radius
    frc = disks.frc
    coord = walls.coord
    wshear = walls.shear
    kn_wall = prm.kn_wall
    mu_wall = prm.mu_wall
    wf0 = 0.0
    wf1 = 0.0
    wf2 = 0.0
    wf3 = 0.0
    wk0 = 0.0
    wk1 = 0.0
    wk2 = 0.0
    wk3 = 0.0
    for c in range(walls.cand_start[b], walls.cand_start[b + 1]):
        i = walls.cand[c]
        x = pos[i, 0]
        y = pos[i, 1]
        r = radius[i]
        for w in range(4):
            gap, fn, a = wall_normal(x, y, r, coord, w, kn_wall)
            if gap >= 0.0:
                wshear[i, w] = 0.0
                continue
            nwx = WALL_NX[w]
            nwy = WALL_NY[w]
            frc[0, i] -= fn * nwx
            frc[1, i] -= fn * nwy
            if mu_wall > 0.0:
                tx = -nwy
                ty = nwx
                # the wall moves along its normal only: no tangential wall velocity
                vs = -(vel[i, 0] * tx + vel[i, 1] * ty) - omega[i] * a
                fs = shear_update(wshear[i, w], kn_wall, prm.inv_kappa, vs, prm.dt, 1.0,
                                  mu_wall, fn)
                wshear[i, w] = fs
                frc[0, i] += fs * tx
                frc[1, i] += fs * ty
                frc[2, i] += a * fs
            if w == 0:
                wf0 += fn
                wk0 += kn_wall
            elif w == 1:
                wf1 += fn
                wk1 += kn_wall
            elif w == 2:
                wf2 += fn
                wk2 += kn_wall
            else:
                wf3 += fn
                wk3 += kn_wall
    block_out[b, 0] = wf0
    block_out[b, 1] = wf1
    block_out[b, 2] = wf2
    block_out[b, 3] = wf3
    block_out[b, 4] = wk0
    block_out[b, 5] = wk1
    block_out[b, 6] = wk2
    block_out[b, 7] = wk3


@njit(cache=True, error_model="numpy", inline="always")
def _check_block(b, lo, hi, disks, coord, block_out):
    """Into ``block_out[b, 8:10]`` (``disks.block_out``): the largest squared displacement
    of disks ``lo:hi`` (block b) since ``disks.ref_pos`` (m^2), and 1.0 if one of them has
    a non-finite state or its centre outside the walls ``coord`` (else 0.0)."""
    pos = disks.pos
    omega = disks.omega
    ref_pos = disks.ref_pos
    xl = coord[0]
    xr = coord[1]
    yb = coord[2]
    yt = coord[3]
    maxd2 = 0.0
    bad = 0.0
    for i in range(lo, hi):
        x = pos[i, 0]
        y = pos[i, 1]
        ddx = x - ref_pos[i, 0]
        ddy = y - ref_pos[i, 1]
        d2 = ddx * ddx + ddy * ddy
        if d2 > maxd2:
            maxd2 = d2
        # written so that a NaN fails the test too
        if not (xl <= x <= xr and yb <= y <= yt and abs(omega[i]) < 1e300):
            bad = 1.0
    block_out[b, 8] = maxd2
    block_out[b, 9] = bad


@njit(cache=True, error_model="numpy", inline="always")
def _advance(lo, hi, pos, vel, omega, mass, inv_mass, inv_inertia, frc, alpha, gravity, dt):
    """Damping, gravity and the leapfrog update of disks ``lo:hi``."""
    for i in range(lo, hi):
        fx = frc[0, i]
        fy = frc[1, i] - mass[i] * gravity
        tq = frc[2, i]
        vx = vel[i, 0]
        vy = vel[i, 1]
        wz = omega[i]
        # F - alpha |F| sign(v) with sign(0) = 0, without branches: the signs of the
        # velocities are random, so branches would be mispredicted half the time
        fx -= alpha * abs(fx) * ((vx > 0.0) - (vx < 0.0))
        fy -= alpha * abs(fy) * ((vy > 0.0) - (vy < 0.0))
        tq -= alpha * abs(tq) * ((wz > 0.0) - (wz < 0.0))
        im = inv_mass[i] * dt
        vx += fx * im
        vy += fy * im
        wz += tq * inv_inertia[i] * dt
        vel[i, 0] = vx
        vel[i, 1] = vy
        omega[i] = wz
        pos[i, 0] += vx * dt
        pos[i, 1] += vy * dt


pair_forces = njit(parallel=True, cache=True, error_model="numpy")(_pair_forces)
pair_forces_serial = njit(cache=True, error_model="numpy")(_twin(_pair_forces, "_serial"))
particle_pass = njit(parallel=True, cache=True, error_model="numpy")(_particle_pass)
particle_pass_serial = njit(cache=True, error_model="numpy")(_twin(_particle_pass, "_serial"))


@njit(cache=True, error_model="numpy", inline="always")
def _wall_sums(block_out, force, stiffness):
    """The normal force on each wall and its stiffness sum, from the blocks in order."""
    for w in range(4):
        force[w] = 0.0
        stiffness[w] = 0.0
    for b in range(block_out.shape[0]):
        for w in range(4):
            force[w] += block_out[b, w]
            stiffness[w] += block_out[b, 4 + w]


@njit(cache=True, error_model="numpy", inline="always")
def _step_status(block_out, coord, ref_walls, prm):
    """The status bits ``ST_BAD`` and ``ST_REBUILD`` after a step (walls moved)."""
    maxd2 = 0.0
    bad = 0.0
    for b in range(block_out.shape[0]):
        if block_out[b, 8] > maxd2:
            maxd2 = block_out[b, 8]
        if block_out[b, 9] > bad:
            bad = block_out[b, 9]
    status = 0
    if bad > 0.0:
        status |= ST_BAD
    if maxd2 > prm.half_skin2:
        status |= ST_REBUILD
    for w in range(4):
        if abs(coord[w] - ref_walls[w]) > prm.wall_reach:
            status |= ST_REBUILD
    return status


@njit(cache=True, error_model="numpy", inline="always")
def servo_velocities(coord, mode, target, isteps, vint, force, stiffness, thickness, dt,
                     gain, vmax, every, vel):
    """The servo law: each wall's velocity from the forces of a step (both engines').

    Parameters
    ----------
    coord : (4,) float
        Wall coordinates, m (the lengths: height for walls 0 and 1, width for 2 and 3).
    mode : (4,) int
        0 velocity, 1 servo.
    target : (4,) float
        m/s along the coordinate (velocity) or the stress to reach, Pa (servo).
    isteps : (4,) float
        Integral time of each servo wall's PI law, in steps (0: proportional only).
    vint : (4,) float
        The integral parts, m/s inward; updated in place.
    force, stiffness : (4,) float
        Normal force on each wall (N) and the sum of its contacts' normal stiffness (N/m).
    thickness, dt : float
        m, s.
    gain, vmax : float
        alpha_g and the velocity cap, m/s.
    every : float
        Steps until the next update (1.0: every step); the integral part grows by that
        many steps' worth, so that its integral time stays in steps.
    vel : (4,) float
        Receives the velocity of each wall along its coordinate, m/s.

    Notes
    -----
    A servo wall moves inwards at G (sigma_target - sigma), sigma = force / (L t),
    G = gain L t / (stiffness dt), capped at ``vmax``; a wall that touches nothing
    (stiffness 0) moves at ``vmax``, inwards while its stress is below the target. Where
    ``isteps[w] > 0`` the integral part ``vint[w]`` grows at each update by ``every`` times
    the proportional speed over ``isteps[w]``, clamped to ``vmax`` against windup, and is
    added to it (a PI law), so a wall that must keep moving does so without a standing
    stress error. The integral part is kept as a velocity so that a change of G
    (contacts coming and going) does not make it jump.
    """
    height = coord[3] - coord[2]
    width = coord[1] - coord[0]
    for w in range(4):
        if mode[w] == 0:
            vel[w] = target[w]
            continue
        length = height if w < 2 else width
        sigma = force[w] / (length * thickness)
        err = target[w] - sigma
        if stiffness[w] > 0.0:
            up = gain * length * thickness / (stiffness[w] * dt) * err
            if isteps[w] > 0.0:
                vi = vint[w] + every * up / isteps[w]
                vint[w] = min(max(vi, -vmax), vmax)
            u = up + vint[w]
        else:
            u = vmax if err > 0.0 else -vmax
        if u > vmax:
            u = vmax
        elif u < -vmax:
            u = -vmax
        # inward is +x for the left wall, -x for the right, +y bottom, -y top
        vel[w] = -u * (WALL_NX[w] + WALL_NY[w])


def run_steps(disks, pairs, walls, prm, stop_height, max_steps, parallel):
    """Advance up to ``max_steps`` steps; stop early on an event.

    Parameters
    ----------
    disks : Disks
    pairs : PairList
    walls : WallSet
        Updated in place, as the rest of the state.
    prm : Params
    stop_height : float
        m; stop after the step at which ``walls.coord[3] - walls.coord[2] <= stop_height``.
    max_steps : int
    parallel : bool
        Threaded kernels, or their serial twins: the same numbers either way.

    Returns
    -------
    steps : int
        Steps done.
    status : int
        Bits: 1 the neighbour list must be rebuilt, 2 the height reached ``stop_height``,
        4 a disk went bad (non-finite or out of the box).

    Notes
    -----
    Each step: pair forces, particle pass, then the walls, moved by the velocities of
    :func:`servo_velocities` (a velocity wall at its ``target[w]``, a servo wall by the
    servo law, from the forces of this step) for one step.

    A rebuild is asked for when a disk has moved more than ``sqrt(half_skin2)`` or a wall
    more than ``wall_reach`` since the list was built (``disks.ref_pos``, ``walls.ref``):
    the lists of disk pairs and of disks near the walls (:func:`wall_candidates`) hold every
    contact until then.

    Two compiled builds of one loop, threaded and serial: a run compiles only the one it
    uses (a threaded kernel costs about three times its serial twin to compile).
    """
    kernel = _run_steps_threads if parallel else _run_steps_serial
    return kernel(disks, pairs, walls, prm, stop_height, max_steps)


def _run_steps(disks, pairs, walls, prm, stop_height, max_steps):
    block_out = disks.block_out
    coord = walls.coord
    wall_vel = walls.vel
    wall_force = walls.force
    wall_stiff = walls.stiffness
    ref_walls = walls.ref
    dt = prm.dt
    for s in range(max_steps):
        pair_forces(disks, pairs, prm)
        particle_pass(disks, pairs, walls, prm)
        _wall_sums(block_out, wall_force, wall_stiff)
        servo_velocities(coord, walls.mode, walls.target, walls.isteps, walls.vint,
                         wall_force, wall_stiff, prm.thickness, dt, prm.gain, prm.vmax, 1.0,
                         wall_vel)
        for w in range(4):
            coord[w] += wall_vel[w] * dt
        status = _step_status(block_out, coord, ref_walls, prm)
        if coord[3] - coord[2] <= stop_height:
            status |= ST_HEIGHT
        if status != 0:
            return s + 1, status
    return max_steps, 0


_run_steps_threads = njit(cache=True, error_model="numpy")(_twin(_run_steps, "_threads"))
_run_steps_serial = njit(cache=True, error_model="numpy")(
    _twin(_run_steps, "_serial", pair_forces=pair_forces_serial,
          particle_pass=particle_pass_serial))


# ------------------------------------------------------------------------------- FIRE
# The FIRE relaxation (Bitzek et al. 2006, "Structural relaxation made simple", PRL 97,
# 170201), with the back step of FIRE 2.0 (Guenole et al. 2020, Comput. Mater. Sci. 175,
# 109584) and the servo walls as degrees of freedom. The constants are Bitzek's:
FIRE_N_MIN = 5  # steps of positive power before the step grows
FIRE_F_INC = 1.1
FIRE_F_DEC = 0.5
# Bitzek's 0.1, not FIRE 2.0's 0.25: on 2,000 disks 0.25 gave packings 0.1 % denser than
# the damped way's (twice their seed-to-seed sd) and 0.5 four times the steps
FIRE_ALPHA_START = 0.1
FIRE_F_ALPHA = 0.99
FIRE_DT_MIN = 0.02  # the smallest step, in largest steps
# the FIRE state, one float array: step (s), mixing alpha, steps of positive power, the
# largest step (s), then the masses of the four walls (kg)
FIRE_DT, FIRE_ALPHA, FIRE_NPOS, FIRE_DT_MAX, FIRE_WALL_MASS = 0, 1, 2, 3, 4
FIRE_SIZE = 8


def _fire_gather(disks, pairs, walls, prm, fire_out):
    """The forces (as :func:`_particle_pass` gathers them, gravity added) without moving.

    ``disks.block_out[b, 0:8]`` receives the wall forces and stiffness sums of block b and
    ``fire_out[b]`` its power sum F.v, sum |F|^2 and sum |v|^2 over the translations.
    """
    block_out = disks.block_out
    frc = disks.frc
    vel = disks.vel
    mass = disks.mass
    gravity = prm.gravity
    n = disks.pos.shape[0]
    nblocks = block_out.shape[0]
    for b in prange(nblocks):
        lo = b * BLOCK
        hi = min(n, lo + BLOCK)
        _gather_block(b, lo, hi, disks, pairs, walls, prm, block_out)
        power = 0.0
        f2 = 0.0
        v2 = 0.0
        for i in range(lo, hi):
            fx = frc[0, i]
            fy = frc[1, i] - mass[i] * gravity
            frc[1, i] = fy
            vx = vel[i, 0]
            vy = vel[i, 1]
            power += fx * vx + fy * vy
            f2 += fx * fx + fy * fy
            v2 += vx * vx + vy * vy
        fire_out[b, 0] = power
        fire_out[b, 1] = f2
        fire_out[b, 2] = v2


def _fire_advance(disks, coord, prm, reset, old_dt, alpha, mix):
    """One FIRE move of the disks with the forces in ``disks.frc`` (gravity included).

    ``reset``: the power was not positive; every translation velocity is zeroed after a
    back step of half a step (``old_dt``). Otherwise v <- (1 - alpha) v + mix F, with mix =
    alpha |v| / |F|. Then v <- v + F/m dt, x <- x + v dt (dt = ``prm.dt``, the new step).
    The rotations are not FIRE's: they keep the local damping of the run. Fills
    ``block_out[b, 8:10]`` as :func:`_particle_pass` does.
    """
    block_out = disks.block_out
    pos = disks.pos
    vel = disks.vel
    omega = disks.omega
    frc = disks.frc
    inv_mass = disks.inv_mass
    inv_inertia = disks.inv_inertia
    dt = prm.dt
    alpha_rot = prm.alpha
    keep = 1.0 - alpha
    n = pos.shape[0]
    nblocks = block_out.shape[0]
    for b in prange(nblocks):
        lo = b * BLOCK
        hi = min(n, lo + BLOCK)
        for i in range(lo, hi):
            fx = frc[0, i]
            fy = frc[1, i]
            vx = vel[i, 0]
            vy = vel[i, 1]
            if reset:
                pos[i, 0] -= 0.5 * old_dt * vx
                pos[i, 1] -= 0.5 * old_dt * vy
                vx = 0.0
                vy = 0.0
            else:
                vx = keep * vx + mix * fx
                vy = keep * vy + mix * fy
            im = inv_mass[i] * dt
            vx += fx * im
            vy += fy * im
            vel[i, 0] = vx
            vel[i, 1] = vy
            pos[i, 0] += vx * dt
            pos[i, 1] += vy * dt
            tq = frc[2, i]
            wz = omega[i]
            tq -= alpha_rot * abs(tq) * ((wz > 0.0) - (wz < 0.0))
            omega[i] = wz + tq * inv_inertia[i] * dt
        _check_block(b, lo, hi, disks, coord, block_out)


fire_gather = njit(parallel=True, cache=True, error_model="numpy")(_fire_gather)
fire_gather_serial = njit(cache=True, error_model="numpy")(_twin(_fire_gather, "_serial"))
fire_advance = njit(parallel=True, cache=True, error_model="numpy")(_fire_advance)
fire_advance_serial = njit(cache=True, error_model="numpy")(_twin(_fire_advance, "_serial"))


@njit(cache=True, error_model="numpy", inline="always")
def _with_dt(prm, dt):
    """``prm`` with the time step ``dt`` (FIRE's, which changes from step to step)."""
    return Params(prm.kn_wall, prm.inv_kappa, prm.mu, prm.mu_wall, prm.alpha, prm.gravity, dt,
                  prm.thickness, prm.gain, prm.vmax, prm.half_skin2, prm.wall_reach)


@njit(cache=True, error_model="numpy", inline="always")
def _fire_power(fire_out, walls, thickness, fw):
    """The power P = F.v over every degree of freedom and the squared norms FIRE mixes by.

    The disks' sums come from the blocks of ``fire_out`` in order; each servo wall's
    force (its target stress times its length and t, minus its contacts' normal force)
    goes into ``fw`` (4,) (0 for a velocity wall).

    Returns
    -------
    power : float
        W, disks and servo walls.
    f2, v2 : float
        Sum |F|^2 and |v|^2 over the disks.
    wf2, wv2 : float
        The same over the servo walls.
    """
    coord = walls.coord
    power = 0.0
    f2 = 0.0
    v2 = 0.0
    for b in range(fire_out.shape[0]):
        power += fire_out[b, 0]
        f2 += fire_out[b, 1]
        v2 += fire_out[b, 2]
    height = coord[3] - coord[2]
    width = coord[1] - coord[0]
    wf2 = 0.0
    wv2 = 0.0
    for w in range(4):
        fw[w] = 0.0
        if walls.mode[w] == 1:
            length = height if w < 2 else width
            fw[w] = walls.target[w] * length * thickness - walls.force[w]
            inward = -walls.vel[w] * (WALL_NX[w] + WALL_NY[w])
            power += fw[w] * inward
            wf2 += fw[w] * fw[w]
            wv2 += inward * inward
    return power, f2, v2, wf2, wv2


@njit(cache=True, error_model="numpy", inline="always")
def _fire_rule(fire, power, old_dt):
    """FIRE's rule on its state ``fire`` after a step of power ``power`` taken with
    ``old_dt``: True (a reset: P <= 0, the step times ``FIRE_F_DEC``, alpha back to its
    start) or False (after ``FIRE_N_MIN`` steps of P > 0 the step grows by ``FIRE_F_INC``
    up to its largest and alpha shrinks by ``FIRE_F_ALPHA``)."""
    reset = not power > 0.0
    if reset:
        fire[FIRE_NPOS] = 0.0
        fire[FIRE_DT] = max(old_dt * FIRE_F_DEC, FIRE_DT_MIN * fire[FIRE_DT_MAX])
        fire[FIRE_ALPHA] = FIRE_ALPHA_START
    else:
        fire[FIRE_NPOS] += 1.0
        if fire[FIRE_NPOS] > FIRE_N_MIN:
            fire[FIRE_DT] = min(old_dt * FIRE_F_INC, fire[FIRE_DT_MAX])
            fire[FIRE_ALPHA] *= FIRE_F_ALPHA
    return reset


@njit(cache=True, error_model="numpy", inline="always")
def _fire_move_walls(walls, fire, fw, reset, old_dt, alpha, mix_w, dt):
    """One FIRE move of the walls: a velocity wall at its target; a servo wall, of mass
    ``fire[FIRE_WALL_MASS + w]`` and force ``fw[w]``, as the disks (:func:`_fire_advance`)
    with the walls' own mixing ``mix_w``."""
    coord = walls.coord
    wall_vel = walls.vel
    for w in range(4):
        if walls.mode[w] == 0:
            wall_vel[w] = walls.target[w]
            coord[w] += wall_vel[w] * dt
            continue
        sign = -(WALL_NX[w] + WALL_NY[w])  # +1 where inward is along the coordinate
        inward = sign * wall_vel[w]
        if reset:
            coord[w] -= 0.5 * old_dt * wall_vel[w]
            inward = 0.0
        else:
            inward = (1.0 - alpha) * inward + mix_w * fw[w]
        inward += fw[w] / fire[FIRE_WALL_MASS + w] * dt
        wall_vel[w] = sign * inward
        coord[w] += wall_vel[w] * dt


def fire_steps(disks, pairs, walls, prm, fire, fire_out, max_steps, parallel):
    """Up to ``max_steps`` steps of FIRE; stop early when the lists need a rebuild.

    Parameters
    ----------
    disks, pairs, walls, prm
        As :func:`run_steps` (``prm.dt`` is not used: the step is FIRE's).
    fire : (FIRE_SIZE,) float
        The FIRE state (module constants ``FIRE_*``), updated in place; its step must be
        positive and its wall masses positive.
    fire_out : (nblocks, 3) float
        Work array.
    max_steps : int
    parallel : bool

    Returns
    -------
    steps, status : int
        As :func:`run_steps` (bits 1 and 4).

    Notes
    -----
    The degrees of freedom are the disks' translations and the coordinates of the servo
    walls (``walls.mode == 1``): wall w of mass ``fire[FIRE_WALL_MASS + w]`` is pushed
    inwards by ``target[w] L t`` minus the normal force of its contacts, so the relaxed
    state has every servo wall at its stress. Velocity walls move at their velocity. Each
    step: the forces, the power P = F.v over all the degrees of freedom, FIRE's rule (P > 0
    for more than ``FIRE_N_MIN`` steps: the step grows by ``FIRE_F_INC`` up to
    ``fire[FIRE_DT_MAX]`` and alpha shrinks by ``FIRE_F_ALPHA``; P <= 0: half a step back,
    velocities zeroed, the step times ``FIRE_F_DEC``, alpha back to ``FIRE_ALPHA_START``),
    the mixing v <- (1 - alpha) v + alpha |v| F/|F|, with the norms of the disks and of the
    walls taken apart (a wall's force is that of a whole side of contacts: in one norm with
    the disks, the walls would steer the mixing of every disk), then a semi-implicit Euler
    step. The reductions go through the blocks in order: results are bitwise independent
    of the threads. Compiled twice, threaded and serial, as :func:`run_steps`.
    """
    kernel = _fire_steps_threads if parallel else _fire_steps_serial
    return kernel(disks, pairs, walls, prm, fire, fire_out, max_steps)


def _fire_steps(disks, pairs, walls, prm, fire, fire_out, max_steps):
    block_out = disks.block_out
    coord = walls.coord
    wall_force = walls.force
    wall_stiff = walls.stiffness
    fw = np.zeros(4)
    for s in range(max_steps):
        old_dt = fire[FIRE_DT]
        step_prm = _with_dt(prm, old_dt)
        pair_forces(disks, pairs, step_prm)
        fire_gather(disks, pairs, walls, step_prm, fire_out)
        _wall_sums(block_out, wall_force, wall_stiff)
        power, f2, v2, wf2, wv2 = _fire_power(fire_out, walls, prm.thickness, fw)
        reset = _fire_rule(fire, power, old_dt)
        alpha = fire[FIRE_ALPHA]
        dt = fire[FIRE_DT]
        mix = alpha * math.sqrt(v2 / f2) if f2 > 0.0 else 0.0
        mix_w = alpha * math.sqrt(wv2 / wf2) if wf2 > 0.0 else 0.0
        step_prm = _with_dt(prm, dt)
        fire_advance(disks, coord, step_prm, reset, old_dt, alpha, mix)
        _fire_move_walls(walls, fire, fw, reset, old_dt, alpha, mix_w, dt)
        status = _step_status(block_out, coord, walls.ref, prm)
        if status != 0:
            return s + 1, status
    return max_steps, 0


_fire_steps_threads = njit(cache=True, error_model="numpy")(_twin(_fire_steps, "_threads"))
_fire_steps_serial = njit(cache=True, error_model="numpy")(
    _twin(_fire_steps, "_serial", pair_forces=pair_forces_serial,
          fire_gather=fire_gather_serial, fire_advance=fire_advance_serial))


@njit(cache=True, error_model="numpy")
def counting_sort(keys, nbins):
    """Indices of ``keys`` grouped by key: bin b holds ``items[start[b]:start[b + 1]]``.

    ``keys`` (K,) int in [0, nbins). Within a bin the indices ascend (the sort is stable).
    Returns ``start`` (nbins + 1,) and ``items`` (K,), both int64.
    """
    k = keys.shape[0]
    start = np.zeros(nbins + 1, np.int64)
    for q in range(k):
        start[keys[q] + 1] += 1
    for b in range(nbins):
        start[b + 1] += start[b]
    fill = start[:-1].copy()
    items = np.empty(k, np.int64)
    for q in range(k):
        b = keys[q]
        items[fill[b]] = q
        fill[b] += 1
    return start, items


@njit(cache=True, error_model="numpy")
def bin_particles(pos, x0, y0, cell, ncx, ncy):
    """Counting sort of the particles into square cells (row-major from (x0, y0))."""
    n = pos.shape[0]
    cid = np.empty(n, np.int64)
    for i in range(n):
        cx = int((pos[i, 0] - x0) / cell)
        cy = int((pos[i, 1] - y0) / cell)
        cx = min(max(cx, 0), ncx - 1)
        cy = min(max(cy, 0), ncy - 1)
        cid[i] = cy * ncx + cx
    start, items = counting_sort(cid, ncx * ncy)
    return cid, start, items


def _pair_pass_src(pos, radius, cid, start, items, ncx, ncy, reach, counts, out_start, out_j, fill):
    n = pos.shape[0]
    for i in prange(n):
        c = cid[i]
        cx = c % ncx
        cy = c // ncx
        xi = pos[i, 0]
        yi = pos[i, 1]
        ri = radius[i]
        m = 0
        base = 0
        if fill:
            base = out_start[i]
        for oy in range(-1, 2):
            yy = cy + oy
            if yy < 0 or yy >= ncy:
                continue
            for ox in range(-1, 2):
                xx = cx + ox
                if xx < 0 or xx >= ncx:
                    continue
                cc = yy * ncx + xx
                for q in range(start[cc], start[cc + 1]):
                    j = items[q]
                    if j <= i:
                        continue
                    dx = pos[j, 0] - xi
                    dy = pos[j, 1] - yi
                    cut = ri + radius[j] + reach
                    if dx * dx + dy * dy < cut * cut:
                        if fill:
                            # insertion keeps each particle's partners in ascending order
                            p = base + m
                            while p > base and out_j[p - 1] > j:
                                out_j[p] = out_j[p - 1]
                                p -= 1
                            out_j[p] = j
                        m += 1
        counts[i] = m


_pair_pass = njit(parallel=True, cache=True, error_model="numpy")(_pair_pass_src)
_pair_pass_serial = njit(cache=True, error_model="numpy")(_twin(_pair_pass_src, "_serial"))


def build_pairs(pos, radius, x0, y0, cell, ncx, ncy, reach, parallel):
    """Half neighbour list: pairs i < j closer than R_i + R_j + reach, as CSR.

    The cell size must be at least 2 max(R) + reach.

    Returns
    -------
    nb_start : (N + 1,) int64
    nb_j : (M,) int64
    """
    kernel = _build_pairs_threads if parallel else _build_pairs_serial
    return kernel(pos, radius, x0, y0, cell, ncx, ncy, reach)


def _build_pairs(pos, radius, x0, y0, cell, ncx, ncy, reach):
    n = pos.shape[0]
    cid, start, items = bin_particles(pos, x0, y0, cell, ncx, ncy)
    counts = np.zeros(n, np.int64)
    nb_start = np.zeros(n + 1, np.int64)
    dummy = np.zeros(0, np.int64)
    # the count pass and the fill pass are one compiled function: a literal True or False
    # here would make them two (numba compiles once per literal value)
    fill = n < 0
    _pair_pass(pos, radius, cid, start, items, ncx, ncy, reach, counts, nb_start, dummy, fill)
    for i in range(n):
        nb_start[i + 1] = nb_start[i] + counts[i]
    nb_j = np.empty(nb_start[n], np.int64)
    _pair_pass(pos, radius, cid, start, items, ncx, ncy, reach, counts, nb_start, nb_j,
               not fill)
    return nb_start, nb_j


_build_pairs_threads = njit(cache=True, error_model="numpy")(_twin(_build_pairs, "_threads"))
_build_pairs_serial = njit(cache=True, error_model="numpy")(
    _twin(_build_pairs, "_serial", _pair_pass=_pair_pass_serial))


def _carry_shear(old_start, old_j, old_shear, new_start, new_j, new_shear):
    """Copy the shear history of the pairs present in both lists (both sorted per particle)."""
    n = new_start.shape[0] - 1
    for i in prange(n):
        p = old_start[i]
        pe = old_start[i + 1]
        for k in range(new_start[i], new_start[i + 1]):
            j = new_j[k]
            while p < pe and old_j[p] < j:
                p += 1
            if p < pe and old_j[p] == j:
                new_shear[k] = old_shear[p]
            else:
                new_shear[k] = 0.0


carry_shear = njit(parallel=True, cache=True, error_model="numpy")(_carry_shear)
carry_shear_serial = njit(cache=True, error_model="numpy")(_twin(_carry_shear, "_serial"))


@njit(cache=True, error_model="numpy")
def pair_arrays(nb_start, nb_j, radius, mode, emod_t, kn_const):
    """Per-pair owner, radii and normal stiffness, and the reverse index of the half list.

    Returns
    -------
    nb_i : (M,) int64
    pair_static : (3, M) float
        R_i, R_j (m) and kn (N/m): kn = A E*/L (``mode`` 0) or ``kn_const`` (``mode`` 1).
    rv_start : (N + 1,) int64
    rv_k : (M,) int64
        For particle p, the pairs ``rv_k[rv_start[p]:rv_start[p + 1]]`` where it is j, in
        ascending k.
    """
    n = nb_start.shape[0] - 1
    m = nb_j.shape[0]
    nb_i = np.empty(m, np.int64)
    pair_static = np.empty((3, m))
    for i in range(n):
        for k in range(nb_start[i], nb_start[i + 1]):
            j = nb_j[k]
            nb_i[k] = i
            pair_static[0, k] = radius[i]
            pair_static[1, k] = radius[j]
            if mode == 0:
                pair_static[2, k] = (emod_t * 2.0 * min(radius[i], radius[j])
                                     / (radius[i] + radius[j]))
            else:
                pair_static[2, k] = kn_const
    rv_start, rv_k = counting_sort(nb_j, n)
    return nb_i, pair_static, rv_start, rv_k


@njit(cache=True, error_model="numpy")
def wall_candidates(pos, radius, walls, reach, nblocks):
    """Disks whose gap to some wall is below ``reach``, in ascending order, per block.

    Returns
    -------
    start : (nblocks + 1,) int64
        The candidates of block b (disks ``b * BLOCK`` to ``(b + 1) * BLOCK - 1``) are
        ``cand[start[b]:start[b + 1]]``.
    cand : (K,) int64
    """
    n = pos.shape[0]
    near = np.zeros(n, np.bool_)
    for i in range(n):
        g = min(min(pos[i, 0] - walls[0], walls[1] - pos[i, 0]),
                min(pos[i, 1] - walls[2], walls[3] - pos[i, 1])) - radius[i]
        near[i] = g < reach
    # loops, not np.flatnonzero(near) and cand // BLOCK: those compile for half a second
    # on the first call after an install
    count = 0
    for i in range(n):
        if near[i]:
            count += 1
    cand = np.empty(count, np.int64)
    block = np.empty(count, np.int64)
    k = 0
    for i in range(n):
        if near[i]:
            cand[k] = i
            block[k] = i // BLOCK
            k += 1
    # the candidates ascend, so their blocks do too: only the block starts are needed
    start, _ = counting_sort(block, nblocks)
    return start, cand


@njit(cache=True, error_model="numpy")
def measure(disks, pairs, walls, prm):
    """Contact forces and sums at the current state (serial: called only for records).

    Parameters
    ----------
    disks : Disks
        Read: ``pos``, ``vel``, ``omega``, ``radius``, ``mass``, ``inertia``.
    pairs : PairList
        Read: ``start``, ``j``, ``static`` (radii and kn per pair, :func:`pair_arrays`),
        ``shear``.
    walls : WallSet
        Read: ``coord``, ``shear``.
    prm : Params
        Read: ``kn_wall``, ``inv_kappa``, ``mu``, ``mu_wall``, ``gravity``.

    Normal forces come from the current overlaps and shear forces from the stored history,
    clipped to the Coulomb limit of the current normal force, with the laws of the step
    (:func:`pair_normal`, :func:`wall_normal`, :func:`coulomb`). Every disk is checked
    against the walls (not only the disks near them).

    Returns
    -------
    pairs : (M, 2) int64, fn, fs : (M,)
        Touching disk-disk pairs and their forces (fs along t = (-n_y, n_x), force of j on i).
    wpairs : (K, 2) int64, wfn, wfs : (K,)
        Disk-wall contacts ``(particle, wall)`` and their forces.
    wall_force : (4,)
        Normal force on each wall.
    love : (2, 2)
        sum over contacts of l (x) f, l the branch (centre to centre, or centre to the wall)
        and f the force the particle exerts on its partner: divide by the area for stress.
    sums : (4,)
        kinetic energy, elastic energy, sum |net force| over particles, sum |contact force|
        over contacts (disk-disk and wall).
    """
    n = disks.pos.shape[0]
    net = np.zeros((n, 2))
    love = np.zeros((2, 2))
    pairs_out, fn_out, fs_out, elastic, sum_fc = _measure_pairs(disks, pairs, prm, net, love)
    # the walls' terms go on the pairs' sums
    wpairs, wfn, wfs, wall_force, elastic, sum_fc = _measure_walls(disks, walls, prm, net,
                                                                   love, elastic, sum_fc)
    kinetic, sum_net = _motion_sums(disks, net, prm.gravity)
    sums = np.array([kinetic, elastic, sum_net, sum_fc])
    return pairs_out, fn_out, fs_out, wpairs, wfn, wfs, wall_force, love, sums


@njit(cache=True, error_model="numpy", inline="always")
def _contact_sums(lx, ly, fx, fy, fn, fs, ov, kn, inv_kappa, love, elastic, sum_fc):
    """One contact's terms of :func:`measure`'s sums: l (x) f subtracted from ``love`` (the
    branch ``(lx, ly)`` and ``(fx, fy)`` the force on the particle, so minus the force it
    exerts), its spring energy added to ``elastic`` (J) and |contact force| to ``sum_fc``
    (N); returns the two sums."""
    love[0, 0] -= lx * fx
    love[0, 1] -= lx * fy
    love[1, 0] -= ly * fx
    love[1, 1] -= ly * fy
    elastic += 0.5 * kn * ov * ov
    if fs != 0.0:
        elastic += 0.5 * fs * fs / (kn * inv_kappa)
    sum_fc += math.sqrt(fn * fn + fs * fs)
    return elastic, sum_fc


@njit(cache=True, error_model="numpy", inline="always")
def _measure_pairs(disks, pairs, prm, net, love):
    """The touching disk-disk pairs of :func:`measure`, their forces and sums.

    Adds each pair's force to ``net`` (N, 2) and its l (x) f to ``love`` (2, 2).

    Returns
    -------
    pairs : (M, 2) int64, fn, fs : (M,)
    elastic, sum_fc : float
        Their spring energy (J) and sum of |contact force| (N).
    """
    pos = disks.pos
    nb_start = pairs.start
    nb_j = pairs.j
    static = pairs.static
    shear = pairs.shear
    inv_kappa = prm.inv_kappa
    mu = prm.mu
    n = pos.shape[0]
    m = nb_j.shape[0]
    flag = np.zeros(m, np.bool_)
    count = 0
    for i in range(n):
        for k in range(nb_start[i], nb_start[i + 1]):
            j = nb_j[k]
            touch, _, _, _, _, _ = pair_normal(pos[j, 0] - pos[i, 0], pos[j, 1] - pos[i, 1],
                                               static[0, k], static[1, k], static[2, k])
            if touch > 0.0:
                flag[k] = True
                count += 1
    pairs_out = np.empty((count, 2), np.int64)
    fn_out = np.empty(count)
    fs_out = np.empty(count)
    elastic = 0.0
    sum_fc = 0.0
    c = 0
    for i in range(n):
        for k in range(nb_start[i], nb_start[i + 1]):
            if not flag[k]:
                continue
            j = nb_j[k]
            dx = pos[j, 0] - pos[i, 0]
            dy = pos[j, 1] - pos[i, 1]
            kn = static[2, k]
            _, d, fn, ov, _, _ = pair_normal(dx, dy, static[0, k], static[1, k], kn)
            nx = dx / d
            ny = dy / d
            fs = coulomb(shear[k], mu * fn)
            fxi, fyi = pair_force(fn, fs, nx, ny)
            net[i, 0] += fxi
            net[i, 1] += fyi
            net[j, 0] -= fxi
            net[j, 1] -= fyi
            # force of i on j is (-fxi, -fyi); branch from i to j is (dx, dy)
            elastic, sum_fc = _contact_sums(dx, dy, fxi, fyi, fn, fs, ov, kn, inv_kappa, love,
                                            elastic, sum_fc)
            pairs_out[c, 0] = i
            pairs_out[c, 1] = j
            fn_out[c] = fn
            fs_out[c] = fs
            c += 1
    return pairs_out, fn_out, fs_out, elastic, sum_fc


@njit(cache=True, error_model="numpy", inline="always")
def _measure_walls(disks, walls, prm, net, love, elastic, sum_fc):
    """The disk-wall contacts of :func:`measure` (every disk against every wall).

    Adds each contact's force to ``net`` and its l (x) f (l from the centre to the wall)
    to ``love``, and its spring energy and |contact force| to ``elastic`` and ``sum_fc``.

    Returns
    -------
    wpairs : (K, 2) int64, wfn, wfs : (K,)
    wall_force : (4,)
    elastic, sum_fc : float
    """
    pos = disks.pos
    radius = disks.radius
    coord = walls.coord
    wshear = walls.shear
    kn_wall = prm.kn_wall
    inv_kappa = prm.inv_kappa
    mu_wall = prm.mu_wall
    n = pos.shape[0]
    wcount = 0
    for i in range(n):
        for w in range(4):
            gap, fn, a = wall_normal(pos[i, 0], pos[i, 1], radius[i], coord, w, kn_wall)
            if gap < 0.0:
                wcount += 1
    wpairs = np.empty((wcount, 2), np.int64)
    wfn = np.empty(wcount)
    wfs = np.empty(wcount)
    wall_force = np.zeros(4)
    c = 0
    for i in range(n):
        for w in range(4):
            gap, fn, a = wall_normal(pos[i, 0], pos[i, 1], radius[i], coord, w, kn_wall)
            if gap >= 0.0:
                continue
            ov = -gap
            nwx = WALL_NX[w]
            nwy = WALL_NY[w]
            fs = coulomb(wshear[i, w], mu_wall * fn)
            # the wall is the partner, along the outward normal (nwx, nwy)
            fxi, fyi = pair_force(fn, fs, nwx, nwy)
            net[i, 0] += fxi
            net[i, 1] += fyi
            elastic, sum_fc = _contact_sums(a * nwx, a * nwy, fxi, fyi, fn, fs, ov, kn_wall,
                                            inv_kappa, love, elastic, sum_fc)
            wall_force[w] += fn
            wpairs[c, 0] = i
            wpairs[c, 1] = w
            wfn[c] = fn
            wfs[c] = fs
            c += 1
    return wpairs, wfn, wfs, wall_force, elastic, sum_fc


@njit(cache=True, error_model="numpy", inline="always")
def _motion_sums(disks, net, gravity):
    """Kinetic energy (J, translation and rotation) and sum |net force| (N) over the disks,
    gravity added to ``net``."""
    vel = disks.vel
    omega = disks.omega
    mass = disks.mass
    inertia = disks.inertia
    kinetic = 0.0
    sum_net = 0.0
    for i in range(net.shape[0]):
        net[i, 1] -= mass[i] * gravity
        sum_net += math.sqrt(net[i, 0] ** 2 + net[i, 1] ** 2)
        kinetic += 0.5 * mass[i] * (vel[i, 0] ** 2 + vel[i, 1] ** 2)
        kinetic += 0.5 * inertia[i] * omega[i] ** 2
    return kinetic, sum_net


@njit(cache=True, error_model="numpy")
def place_disks(radius, width, height, uniforms, start_index, placed, pos, cell, ncx, ncy,
                head, nxt):
    """Random sequential placement without overlap (disks in the given order).

    Consumes candidate points from ``uniforms`` (K, 2) in [0, 1)^2 from ``start_index``; a
    cell grid (linked lists ``head``/``nxt``) finds the neighbours. Returns the number of disks
    placed so far and the index of the next unused candidate; the caller supplies more
    candidates when they run out.
    """
    n = radius.shape[0]
    u = start_index
    k = uniforms.shape[0]
    while placed < n and u < k:
        r = radius[placed]
        x = r + uniforms[u, 0] * (width - 2.0 * r)
        y = r + uniforms[u, 1] * (height - 2.0 * r)
        u += 1
        cx = min(int(x / cell), ncx - 1)
        cy = min(int(y / cell), ncy - 1)
        ok = True
        for oy in range(-1, 2):
            yy = cy + oy
            if yy < 0 or yy >= ncy or not ok:
                continue
            for ox in range(-1, 2):
                xx = cx + ox
                if xx < 0 or xx >= ncx:
                    continue
                q = head[yy * ncx + xx]
                while q >= 0:
                    dx = pos[q, 0] - x
                    dy = pos[q, 1] - y
                    rr = radius[q] + r
                    if dx * dx + dy * dy < rr * rr:
                        ok = False
                        break
                    q = nxt[q]
                if not ok:
                    break
        if ok:
            pos[placed, 0] = x
            pos[placed, 1] = y
            c = cy * ncx + cx
            nxt[placed] = head[c]
            head[c] = placed
            placed += 1
    return placed, u

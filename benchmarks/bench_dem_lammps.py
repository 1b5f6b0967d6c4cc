"""Our 2D DEM engine against LAMMPS: a physics cross-check and a speed peer, in one run.

LAMMPS is not a dependency of mesoloop; this script is optional. It needs a Python with
both packages, for instance a separate virtual environment::

    python -m venv /tmp/lmpvenv
    /tmp/lmpvenv/bin/pip install lammps mpich
    /tmp/lmpvenv/bin/pip install -e .
    /tmp/lmpvenv/bin/python benchmarks/bench_dem_lammps.py [--particles N] [--steps K]
        [--skip-physics] [--skip-speed] [--physics-steps 100 1000 5000] [--threads T]

(the ``lammps`` wheel, 2025.7.22 here, has the GRANULAR and OPENMP packages; its shared
library needs the MPI library of the ``mpich`` wheel, which is loaded first). Without a
usable ``lammps`` the script says how to get it and exits with status 2. Nothing is
asserted: it prints numbers. About 30 s on 2 cores with the defaults.

What it does
------------
1. **A single contact**, one step in each code: the shear force and the torques of two
   disks that slide and spin against each other, next to the contact law evaluated on each
   code's own state with the lever arm R - delta/2 and with R.
2. **Physics cross-check** on 300 disks (diameters 0.8-1.2 mm) placed at random at an area
   fraction of 0.5 and squeezed (positions times 0.93: 129 overlaps, 116 disks free),
   released from rest with no wall in reach; constant kn = 1e8 N/m, ks = kn / (4/3),
   density 2650 kg/m^3, t = 1 m, our dt, the same steps in both codes. Four cases: friction
   0.5 without damping and with local damping 0.7, and as controls friction 0 without and
   with damping (no shear force, so the lever arm plays no part). At 100, 1000 and 5000
   steps it prints the largest and the rms distance between the two codes' disk centres
   over d_min, the relative differences of kinetic and total energy, each code's total
   energy against the total at step 0, and the first step (checked every 10) at which the
   largest distance exceeds 1e-6 d_min. Two numpy replicas run alongside to tell the causes
   apart: our law (it must follow our engine), and our law with LAMMPS's two choices below
   (it must follow LAMMPS).
3. **Throughput**: the dense packing of ``bench_dem.dense_packing`` (10,000 disks by default)
   switched to one kn = 1e8 N/m for every contact, walls included (its deformability mode
   has a kn per pair, which a LAMMPS pair style by atom type cannot express), friction 0.5,
   wall friction 0, damping 0.7, walls fixed, our dt. From that one state, K steps (default
   2000) of: LAMMPS ``pair_style granular``, ``gran/hooke/history`` and
   ``gran/hooke/history/omp`` on 1 thread (1 MPI rank each), our engine on one core and on
   numba's threads, and ``gran/hooke/history/omp`` on as many OpenMP threads. Each after 200
   warm-up steps; particle-steps/s and ratios, and the load average before and after (the
   machine may be shared, and threads suffer most from that).

The LAMMPS model
----------------
``units si``, ``dimension 2``, ``atom_style sphere``, ``boundary m m p`` (cross-check:
shrink-wrapped, no wall) or ``f f p`` (speed); masses from ``set group all density/disc 2650``
(m = rho pi r^2, within 1 ulp of ours; printed), ``fix nve/sphere disc`` (I = m r^2 / 2),
``fix enforce2d``; the pair style

    pair_style granular
    pair_coeff * * hooke kn 0 tangential linear_history ks 0 mu damping velocity

(normal force kn delta, no normal or tangential damping, incremental linear shear spring
with history, Coulomb limit mu kn delta, no rolling or twisting resistance); walls as two
``fix wall/gran granular hooke kn 0 tangential linear_history ks 0 0 damping velocity``,
``xplane`` and ``yplane`` (frictionless, wall kn = ours); local damping ``fix damping/cundall
alpha alpha``, defined after every other force fix so that it acts on the total force.
Neighbours: ``neighbor <skin> bin`` with our skin (0.2 d_min, rebuilt at half of it in both
codes), ``neigh_modify delay 0 every 1 check yes``, ``comm_modify vel yes`` (ghost velocities,
needed by granular pair styles), default atom sorting, ``newton on`` (half lists).

What is the same, and what is not
---------------------------------
- **Integrator**: the same. LAMMPS's velocity Verlet and our leapfrog give the same positions
  for the same forces, and both take the shear increment with v(t - dt/2) (LAMMPS computes
  forces between its two half kicks). What differs is what a velocity means: ours is
  v(t - dt/2), LAMMPS's v(t). From rest our first step gives v(dt/2) = F0 dt / m and LAMMPS's
  F0 dt / (2m), so LAMMPS starts from v(0) = (1 + alpha) F0 dt / (2m) (LAMMPS damps F0 in its
  setup; F0 from our first step). LAMMPS does not update the shear history in its setup, so
  both start with no shear force. Energies use full-step velocities in both codes (ours: the
  mean of v(t - dt/2) and v(t + dt/2)) and the shear springs of the same step.
- **Shear history and Coulomb limit**: the same. ``linear_history`` turns the stored shear
  vector into the new tangent plane keeping its length, adds v_t dt, and at the limit scales
  it to mu Fn: in 2D our scalar in the contact frame, clipped. (``gran/hooke/history``
  projects instead, shortening the stored shear by the cosine of the frame's rotation each
  step, and puts the torques at R; it is timed, not matched.)
- **Lever arm of the contact velocity: differs**, and no keyword changes it. LAMMPS
  (``pair_style granular`` of this version; the single contact shows it) takes the sliding
  velocity with the full radii, v_t - (R_i w_i + R_j w_j), and applies the torques at
  R - delta/2; we use R - delta/2 for both (the contact point in the middle of the overlap,
  PFC's choice, which also makes the torques' work match the shear spring's). With friction
  the trajectories therefore part at first order in delta/R from the second step, when the
  disks first spin.
- **Damping at zero velocity: differs.** Ours is -alpha |F| sign(v) with sign(0) = 0 (PFC);
  ``damping/cundall`` multiplies F by 1 - alpha sign(F v) taking the sign as +1 where F v = 0,
  so it damps a force on a disk at rest where we do not: the spins at the first step with a
  torque, and disks that get their first contact later.
- **Round-off**: summation orders and LAMMPS's two half kicks differ in the last bits; the
  packing amplifies that chaotically, so even equal models part after some hundred steps.
  With friction and damping together far sooner: a disk whose spin is round-off noise
  (about 1e-12 rad/s, from a head-on contact) gets its first real torque, and that noise's
  sign decides whether the torque is damped or amplified; our engine and the numpy replica
  of its own law part that way within 20 steps.
- Energy: undamped and frictionless, both codes lose the same 1.4 % of the total energy in
  the first, violent steps (the integrator's error at dt = 0.5 sqrt(m_min/kn) with 129
  overlaps of up to 16 % of the smaller radius), and then keep it to about 4e-5.
- A LAMMPS pitfall met on the way: the classic ``fix wall/gran hooke/history kn kt 0 0 0 0``
  (no damping) divides gamma_t by gamma_n = 0 and gives NaN positions; the ``granular`` form
  above does not.
"""

import argparse
import ctypes
import glob
import math
import os
import sys
import tempfile
import time

import numpy as np

from bench_dem import dense_packing

# the numpy reference of the step lives with the tests (one copy), a package of the repo root
sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), os.pardir))
from tests.dem.numpy_reference import numpy_pair_forces

KN = 1.0e8          # N/m, for every contact (walls included)
KAPPA = 4.0 / 3.0   # kn / ks
DENSITY = 2650.0    # kg/m^3
THICKNESS = 1.0     # m


def load_lammps():
    """The ``lammps`` module, or exit with status 2 and a sentence saying how to get it."""
    # liblammps is linked against libmpi.so.12, which the mpich wheel puts under
    # sys.prefix/lib, outside the loader's search path: load it globally first
    for lib in glob.glob(os.path.join(sys.prefix, "lib", "libmpi.so.12")):
        try:
            ctypes.CDLL(lib, mode=ctypes.RTLD_GLOBAL)
        except OSError:
            pass
    try:
        import lammps
        lammps.lammps(cmdargs=["-log", "none", "-screen", "none", "-nocite"]).close()
    except Exception as exc:  # ImportError, or OSError from the shared library
        print(f"LAMMPS cannot be used from this Python ({type(exc).__name__}: {exc}); install "
              "it with `pip install lammps mpich` (and mesoloop with `pip install -e .`) in "
              "the environment you run this script with.")
        sys.exit(2)
    return lammps


# ----------------------------------------------------------------------------- LAMMPS side
def num(x):
    """A float for a LAMMPS command: repr round-trips, so LAMMPS reads the same double."""
    return repr(float(x))


def pair_commands(style, kn, ks, mu):
    if style == "granular":
        return ["pair_style granular",
                f"pair_coeff * * hooke {num(kn)} 0.0 tangential linear_history {num(ks)} 0.0 "
                f"{num(mu)} damping velocity"]
    if style == "gran/hooke/history":
        # Kn Kt gamma_n gamma_t mu dampflag (the old pair style itself has no 0/0 issue)
        return [f"pair_style gran/hooke/history {num(kn)} {num(ks)} 0.0 0.0 {num(mu)} 0",
                "pair_coeff * *"]
    raise ValueError(style)


def make_lammps(lammps, pos, rad, vel, omega, *, dt, skin, pair, kn, ks, mu, alpha,
                walls=None, extra_args=(), extra_commands=()):
    """A LAMMPS instance holding the disks, ready to run.

    ``walls`` (x_left, x_right, y_bottom, y_top) adds the four frictionless walls and a fixed
    box around them; without walls the box is shrink-wrapped. Velocities are LAMMPS's
    full-step ones. Returns the instance and the masses LAMMPS computed.
    """
    lmp = lammps.lammps(cmdargs=["-log", "none", "-screen", "none", "-nocite", *extra_args])
    n = pos.shape[0]
    margin = 2.0 * float(rad.max())
    if walls is None:
        lo, hi = pos.min(axis=0) - margin, pos.max(axis=0) + margin
        boundary = "m m p"
    else:
        lo = np.array([walls[0], walls[2]]) - margin
        hi = np.array([walls[1], walls[3]]) + margin
        boundary = "f f p"
    cmds = ["units si", "dimension 2", "atom_style sphere", "atom_modify map array",
            f"boundary {boundary}", "comm_modify vel yes",
            f"region box block {num(lo[0])} {num(hi[0])} {num(lo[1])} {num(hi[1])} -0.5 0.5",
            "create_box 1 box", *pair_commands(pair, kn, ks, mu),
            f"neighbor {num(skin)} bin", "neigh_modify delay 0 every 1 check yes",
            f"timestep {num(dt)}"]
    for c in cmds:
        lmp.command(c)
    x3 = np.zeros((n, 3))
    x3[:, :2] = pos
    lmp.create_atoms(n, list(range(1, n + 1)), [1] * n, x3.ravel().tolist())
    ids = lmp.numpy.extract_atom("id")[:n]
    order = ids - 1
    lmp.numpy.extract_atom("radius")[:n] = rad[order]
    # areal density: m = rho t pi r^2, the mass of our disk of thickness t
    lmp.command(f"set group all density/disc {num(DENSITY * THICKNESS)}")
    v = lmp.numpy.extract_atom("v")
    v[:n, :2] = vel[order]
    v[:n, 2] = 0.0
    w = lmp.numpy.extract_atom("omega")
    w[:n] = 0.0
    w[:n, 2] = omega[order]
    mass = np.empty(n)
    mass[order] = lmp.numpy.extract_atom("rmass")[:n]
    for c in ["fix nve all nve/sphere disc", "fix 2d all enforce2d"]:
        lmp.command(c)
    if walls is not None:
        wall = (f"granular hooke {num(kn)} 0.0 tangential linear_history {num(ks)} 0.0 0.0 "
                "damping velocity")
        lmp.command(f"fix wx all wall/gran {wall} xplane {num(walls[0])} {num(walls[1])}")
        lmp.command(f"fix wy all wall/gran {wall} yplane {num(walls[2])} {num(walls[3])}")
    for c in extra_commands:
        lmp.command(c)
    if alpha > 0:
        # last of the force fixes: it must see the total force
        lmp.command(f"fix damp all damping/cundall {num(alpha)} {num(alpha)}")
    return lmp, mass


def read_dump(path):
    """Frames of a LAMMPS text dump (custom or local): {step: (rows, cols) float array}."""
    frames = {}
    with open(path) as fh:
        lines = fh.read().splitlines()
    k = 0
    while k < len(lines):
        if lines[k].startswith("ITEM: TIMESTEP"):
            step = int(lines[k + 1])
            count = int(lines[k + 3])
            k += 4
            while not lines[k].startswith(("ITEM: ATOMS", "ITEM: ENTRIES")):
                k += 1
            rows = lines[k + 1:k + 1 + count]
            frames[step] = (np.array([r.split() for r in rows], float) if count
                            else np.zeros((0, 1)))
            k += 1 + count
        else:
            k += 1
    return frames


# ---------------------------------------------------------------------------- our side
def normal_energy(pos, rad, kn):
    """Sum of kn overlap^2 / 2 over touching pairs (all pairs found afresh)."""
    from scipy.spatial import cKDTree
    pairs = cKDTree(pos).query_pairs(2.0 * float(rad.max()), output_type="ndarray")
    i, j = pairs[:, 0], pairs[:, 1]
    ov = rad[i] + rad[j] - np.hypot(*(pos[j] - pos[i]).T)
    ov = ov[ov > 0]
    return 0.5 * kn * float(np.sum(ov * ov))


def kinetic_energy(mass, rad, vel, omega):
    return float(0.5 * np.sum(mass * np.sum(vel * vel, axis=1))
                 + 0.5 * np.sum(0.5 * mass * rad**2 * omega**2))


def our_energies(s):
    """Kinetic and total energy of our system at its current step, with full-step velocities.

    Our velocities are v(t - dt/2) and our stored shear forces those of the step before; one
    more step on a copy gives v(t + dt/2) and the shear forces at t.
    """
    from mesoloop.dem import DEMSystem
    ahead = DEMSystem.from_state_dict(s.state_dict())
    ahead.run(1)
    vel = 0.5 * (s.velocity + ahead.velocity)
    om = 0.5 * (s.omega + ahead.omega)
    ke = kinetic_energy(s.mass, s.radius, vel, om)
    ks = s.kn_const * s.inv_kappa
    shear = 0.5 * float(np.sum(ahead.shear**2)) / ks
    return ke, ke + normal_energy(s.position, s.radius, s.kn_const) + shear


# ------------------------------------------------------------------------ single contact
def single_contact(lammps):
    """One sliding, spinning contact: shear force and torques after one step in both codes."""
    from mesoloop.dem import DEMSystem
    rad = np.array([0.5e-3, 0.4e-3])
    delta = 0.1e-3
    pos = np.array([[0.0, 0.0], [rad.sum() - delta, 0.0]])
    # v(-dt/2) for us; j slides along +y, both spin
    vel = np.array([[0.0, 0.0], [0.0, 1.0]])
    om = np.array([100.0, -300.0])
    ks = KN / KAPPA
    walls = [-1.0, 1.0, -1.0, 1.0]
    s = DEMSystem(pos, rad, walls, density=DENSITY, thickness=THICKNESS, stiffness_mode="constant",
                  kn=KN, stiffness_ratio=KAPPA, friction=10.0, wall_friction=0.0, damping=0.0,
                  velocity=vel, omega=om, parallel=False)
    dt = s.dt
    s.run(1)
    ours_fs = float(s.shear[0])
    # torque on each disk from the change of spin: I dw / dt (no other torque)
    ours_tq = (s.omega - om) * s.inertia / dt
    # LAMMPS does not update the shear history in its setup, so its first increment comes
    # at x(dt) with v(dt/2): each code is compared with the law on its own state
    lmp, mass = make_lammps(lammps, pos, rad, vel, om, dt=dt, skin=s.skin, pair="granular",
                            kn=KN, ks=ks, mu=10.0, alpha=0.0)
    lmp.command("run 1")
    x = lmp.numpy.extract_atom("x")[:2, :2].copy()
    f = lmp.numpy.extract_atom("f")[:2, :2].copy()
    tq = lmp.numpy.extract_atom("torque")[:2, 2].copy()
    v1 = lmp.numpy.extract_atom("v")[:2, :2].copy()
    w1 = lmp.numpy.extract_atom("omega")[:2, 2].copy()
    lmp.close()
    inertia = 0.5 * mass * rad**2
    vh = v1 - f * dt / (2.0 * mass[:, None])      # the velocities its forces were computed with
    wh = w1 - tq * dt / (2.0 * inertia)
    d = x[1] - x[0]
    r = math.hypot(*d)
    n = d / r
    t = np.array([-n[1], n[0]])
    dl = rad.sum() - r
    lmp_fs = float(f[0] @ t)

    def law(vrel, w, arm):
        return ks * dt * (float(vrel @ t) - w[1] * arm[1] - w[0] * arm[0])

    # our state at our first force evaluation: x(0), v(-dt/2)
    t0 = np.array([0.0, 1.0])
    ours_pred = {name: ks * dt * (float((vel[1] - vel[0]) @ t0) - om[1] * a[1] - om[0] * a[0])
                 for name, a in (("R - delta/2", rad - delta / 2), ("R", rad))}
    lmp_pred = {name: law(vh[1] - vh[0], wh, a) for name, a in
                (("R - delta/2", rad - dl / 2), ("R", rad))}
    print("single contact (R = 0.5 and 0.4 mm, overlap 0.1 mm, sliding at 1 m/s, spins 100 and "
          "-300 rad/s), one step:")
    print("          shear force (N)  law, lever R - delta/2  law, lever R  "
          "torque / shear force (mm)  R - delta/2 (mm)")
    for name, fs, pred, torque, arm in (
            ("ours  ", ours_fs, ours_pred, ours_tq, rad - delta / 2),
            ("LAMMPS", lmp_fs, lmp_pred, tq, rad - dl / 2)):
        print(f"  {name}  {fs:15.10g}  {pred['R - delta/2']:22.10g}  {pred['R']:12.10g}  "
              f"{torque[0] / fs * 1e3:12.6g}, {torque[1] / fs * 1e3:.6g}  "
              f"{arm[0] * 1e3:14.6g}, {arm[1] * 1e3:.6g}")


# ------------------------------------------------------------------- physics cross-check
def replica_step(s, lammps_lever=False, lammps_damping=False):
    """One step of our model in plain numpy on the lists of ``s``, optionally with LAMMPS's
    choices: the radius as the lever arm of the contact velocity, and damping/cundall's
    sign convention (a force on a disk at rest is damped). No walls.

    It exists to tell the differences apart: with both switches off it must follow our
    engine, with both on LAMMPS, each to round-off for as long as chaos allows.
    """
    if s.needs_rebuild:
        s.rebuild()
    pos, vel, om = s.position, s.velocity, s.omega
    F = numpy_pair_forces(s, full_radius_lever=lammps_lever)
    V = np.stack([vel[:, 0], vel[:, 1], om])
    if lammps_damping and s.step_count > 0:
        F *= 1.0 - s.damping * np.where(F * V >= 0.0, 1.0, -1.0)
    else:
        F -= s.damping * np.abs(F) * np.sign(V)
    vel[:, 0] += F[0] * s.inv_mass * s.dt
    vel[:, 1] += F[1] * s.inv_mass * s.dt
    om += F[2] * s.inv_inertia * s.dt
    pos += vel * s.dt
    s.step_count += 1
    if np.max(np.sum((pos - s.ref_position) ** 2, axis=1)) > (0.5 * s.skin) ** 2:
        s.needs_rebuild = True


def squeezed_sample(n=300, seed=1, squeeze=0.93):
    from mesoloop.dem import make_sample
    pos, rad, _ = make_sample(n, 0.8e-3, 1.2e-3, packing_fraction=0.5, seed=seed)
    return pos * squeeze, rad


def physics_case(lammps, label, mu, alpha, checkpoints, *, every=10, pair="granular", seed=1):
    """One cross-check run of both codes and both replicas; prints its table."""
    from mesoloop.dem import DEMSystem
    pos, rad = squeezed_sample(seed=seed)
    # walls 1 m away: nothing gets there in a few thousand steps
    walls = [pos[:, 0].min() - 1.0, pos[:, 0].max() + 1.0, pos[:, 1].min() - 1.0,
             pos[:, 1].max() + 1.0]
    s = DEMSystem(pos, rad, walls, density=DENSITY, thickness=THICKNESS, stiffness_mode="constant",
                  kn=KN, stiffness_ratio=KAPPA, friction=mu, wall_friction=0.0, damping=alpha,
                  parallel=False)
    n, dt, d_min = s.n, s.dt, 2.0 * float(rad.min())
    ks = s.kn_const * s.inv_kappa  # the very number our kernels multiply by
    # our first step from rest gives v(dt/2) = F0 dt / m (sign(0) = 0: no damping); LAMMPS
    # reaches v(dt/2) = v(0) + (1 - alpha) F0 dt / (2m) from v(0) (its setup damps F0,
    # F0 v(0) > 0), so v(0) = (1 + alpha) F0 dt / (2m)
    first = DEMSystem.from_state_dict(s.state_dict())
    first.run(1)
    v0 = 0.5 * (1.0 + alpha) * first.velocity
    last = max(checkpoints)
    with tempfile.TemporaryDirectory() as tmp:
        atoms, local = os.path.join(tmp, "atoms.dump"), os.path.join(tmp, "pairs.dump")
        extra = [f"dump a all custom {every} {atoms} id x y vx vy omegaz",
                 "dump_modify a sort id format float %.17g",
                 # svector[3] of the granular pair styles: the magnitude of the shear force
                 "compute pl all pair/local p4",
                 f"dump b all local {every} {local} c_pl",
                 "dump_modify b format float %.17g"]
        lmp, lmass = make_lammps(lammps, pos, rad, v0, np.zeros(n), dt=dt, skin=s.skin, pair=pair,
                                 kn=KN, ks=ks, mu=mu, alpha=alpha, extra_commands=extra)
        lmp.command(f"run {last}")
        lmp.close()
        frames, pair_frames = read_dump(atoms), read_dump(local)
    mass_err = float(np.max(np.abs(lmass / s.mass - 1.0)))

    def lammps_energies(step):
        a = frames[step]
        x, v, w = a[:, 1:3], a[:, 3:5], a[:, 5]
        ke = kinetic_energy(lmass, rad, v, w)
        fs = pair_frames[step][:, 0] if pair_frames[step].size else np.zeros(0)
        return ke, ke + normal_energy(x, rad, KN) + 0.5 * float(np.sum(fs * fs)) / ks

    # the two numpy replicas: our law, and our law with LAMMPS's choices
    rep_ours = DEMSystem.from_state_dict(s.state_dict())
    rep_lmp = DEMSystem.from_state_dict(s.state_dict())
    ours = {0: our_energies(s)}
    dist, dist_rep_ours, dist_rep_lmp = {}, {}, {}

    def gap(a, b):
        dd = np.hypot(*(a - b).T) / d_min
        return float(dd.max()), float(np.sqrt(np.mean(dd * dd)))

    while s.step_count < last:
        s.run(every)
        for _ in range(every):
            replica_step(rep_ours)
            replica_step(rep_lmp, lammps_lever=True, lammps_damping=True)
        k = s.step_count
        x = frames[k][:, 1:3]
        dist[k] = gap(s.position, x)
        dist_rep_ours[k] = gap(s.position, rep_ours.position)
        dist_rep_lmp[k] = gap(rep_lmp.position, x)
        if k in checkpoints:
            ours[k] = our_energies(s)
    # one reference for both: our total energy at step 0 (with friction and damping
    # LAMMPS's v(0) carries the start's (1 + alpha) factor, so its own E(0) is not the
    # common trajectory's)
    e0 = ours[0][1]
    print(f"{label} (LAMMPS pair_style {pair}; dt = {dt:.4g} s, {n} disks; masses: "
          f"density/disc vs ours differ by {mass_err:.1e} at most)")
    print("    step  max|dx|/d_min  rms|dx|/d_min  |dKE|/KE    |dE|/E0   E/E0-1 ours  "
          "E/E0-1 LAMMPS   (E0: total energy at step 0)")
    for step in sorted(checkpoints):
        ko, eo = ours[step]
        kl, el = lammps_energies(step)
        mx, rms = dist[step]
        print(f"  {step:6d}  {mx:13.3e}  {rms:13.3e}  {abs(ko - kl) / kl:9.2e}  "
              f"{abs(eo - el) / e0:9.2e}  {eo / e0 - 1:11.3e}  {el / e0 - 1:13.3e}")

    def first_past(table):
        past = [k for k in sorted(table) if table[k][0] > 1e-6]
        return f"first at step {past[0]}" if past else f"not within {last} steps"

    print(f"    largest distance above 1e-6 d_min (checked every {every} steps): "
          f"{first_past(dist)}")
    marks = ", ".join(f"{dist_rep_ours[k][0]:.1e}" for k in sorted(checkpoints))
    print(f"    numpy replica of our law vs ours: above 1e-6 d_min {first_past(dist_rep_ours)} "
          f"(largest distance "
          f"{marks} at {', '.join(map(str, sorted(checkpoints)))})")
    marks = ", ".join(f"{dist_rep_lmp[k][0]:.1e}" for k in sorted(checkpoints))
    print(f"    replica with pair_style granular's lever arm (R) and damping/cundall's sign "
          f"vs LAMMPS: above 1e-6 d_min {first_past(dist_rep_lmp)} (largest distance {marks})")


def physics(lammps, steps, pair):
    single_contact(lammps)
    print()
    cases = [("friction 0.5, no damping", 0.5, 0.0), ("friction 0.5, damping 0.7", 0.5, 0.7),
             ("control: friction 0, no damping", 0.0, 0.0),
             ("control: friction 0, damping 0.7", 0.0, 0.7)]
    for label, mu, alpha in cases:
        physics_case(lammps, label, mu, alpha, steps, pair=pair)
        print()


# ---------------------------------------------------------------------------- throughput
def speed(lammps, n_particles, steps, threads):
    import numba

    from mesoloop.dem import DEMSystem

    t = time.perf_counter()
    dense = dense_packing(n_particles)
    s = DEMSystem(dense.position, dense.radius, dense.walls, density=DENSITY,
                  thickness=THICKNESS, stiffness_mode="constant", kn=KN, stiffness_ratio=KAPPA,
                  friction=0.5, wall_friction=0.0, damping=0.7, dt=dense.dt,
                  velocity=dense.velocity, omega=dense.omega, parallel=False)
    me = s.measure()
    print(f"dense packing of {s.n} disks in {time.perf_counter() - t:.1f} s, switched to "
          f"kn = {KN:.3g} N/m for every contact: Z = {me.coordination_number:.2f}, "
          f"{me.wall_contacts.shape[0]} wall contacts, {s.nb_j.size} listed pairs, "
          f"dt = {s.dt:.4g} s, skin = {s.skin:.3g} m; {steps} steps each after 200 to warm up")
    state = s.state_dict()
    ks = s.kn_const * s.inv_kappa
    n = s.n

    def ours(parallel):
        c = DEMSystem.from_state_dict(state)
        c.parallel = parallel
        c.run(200)  # compiled, neighbour list fresh
        t = time.perf_counter()
        c.run(steps)
        return steps * n / (time.perf_counter() - t)

    def theirs(pair, extra_args=()):
        lmp, _ = make_lammps(lammps, s.position, s.radius, s.velocity, s.omega, dt=s.dt,
                             skin=s.skin, pair=pair, kn=KN, ks=ks, mu=0.5, alpha=0.7,
                             walls=s.walls, extra_args=extra_args)
        lmp.command("run 200")
        t = time.perf_counter()
        lmp.command(f"run {steps}")
        rate = steps * n / (time.perf_counter() - t)
        lmp.close()
        return rate

    print(f"LAMMPS: 1 MPI rank, neighbor {s.skin:.4g} bin, neigh_modify delay 0 every 1 check "
          "yes, comm_modify vel yes, walls fix wall/gran granular hooke (frictionless), "
          f"fix damping/cundall 0.7 0.7; ours: the same skin, {threads} threads when threaded")
    omp = ["-sf", "omp", "-pk", "omp"]
    # one after the other, alone on the machine as far as this script goes; numba's idle
    # threads may spin for a moment after a parallel region, hence the pause after it
    runs = [("LAMMPS pair_style granular, 1 thread", lambda: theirs("granular")),
            ("LAMMPS gran/hooke/history, 1 thread", lambda: theirs("gran/hooke/history")),
            ("LAMMPS gran/hooke/history/omp, 1 thread",
             lambda: theirs("gran/hooke/history", omp + ["1"])),
            ("ours, 1 core (serial kernels)", lambda: ours(False))]
    rates = {}
    for name, fn in runs:
        rates[name] = fn()
    numba.set_num_threads(threads)
    name_t = f"ours, {threads} numba threads"
    rates[name_t] = ours(True)
    time.sleep(1.0)
    name_o = f"LAMMPS gran/hooke/history/omp, {threads} threads"
    rates[name_o] = theirs("gran/hooke/history", omp + [str(threads)])
    ref = rates["LAMMPS pair_style granular, 1 thread"]
    width = max(map(len, rates)) + 2
    for name, rate in rates.items():
        print(f"  {name:<{width}} {rate:9.3g} particle-steps/s  {rate / ref:5.2f}x "
              "LAMMPS granular")
    ours1 = rates["ours, 1 core (serial kernels)"]
    print(f"  ours on 1 core / LAMMPS gran/hooke/history on 1 thread: "
          f"{ours1 / rates['LAMMPS gran/hooke/history, 1 thread']:.2f}; ours on {threads} threads "
          f"/ LAMMPS omp on {threads}: {rates[name_t] / rates[name_o]:.2f}; threaded / serial: "
          f"ours {rates[name_t] / ours1:.2f}, LAMMPS omp "
          f"{rates[name_o] / rates['LAMMPS gran/hooke/history/omp, 1 thread']:.2f}")
    return rates


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--particles", type=int, default=10_000,
                    help="disks of the dense packing of the speed test (default 10,000)")
    ap.add_argument("--steps", type=int, default=2000, help="timed steps (default 2000)")
    ap.add_argument("--physics-steps", type=int, nargs="+", default=[100, 1000, 5000],
                    help="steps at which the cross-check is reported (default 100 1000 5000)")
    ap.add_argument("--physics-pair", choices=["granular", "gran/hooke/history"],
                    default="granular", help="LAMMPS pair style of the cross-check")
    ap.add_argument("--threads", type=int, default=None,
                    help="numba and OpenMP threads of the threaded runs (default: numba's)")
    ap.add_argument("--skip-physics", action="store_true")
    ap.add_argument("--skip-speed", action="store_true")
    args = ap.parse_args()
    lammps = load_lammps()
    try:
        import importlib

        import numba
        importlib.import_module("mesoloop.dem")
    except ImportError as exc:
        print(f"mesoloop cannot be imported here ({exc}); install it into this environment with "
              "`pip install -e .` from the repository.")
        sys.exit(2)
    threads = args.threads or numba.config.NUMBA_NUM_THREADS
    print(f"load average before: {os.getloadavg()[0]:.2f} on {os.cpu_count()} cores; "
          f"LAMMPS {lammps.__version__}, {time.strftime('%Y-%m-%d %H:%M %Z')}")
    if not args.skip_physics:
        if any(k % 10 for k in args.physics_steps):
            ap.error("--physics-steps must be multiples of 10")
        physics(lammps, sorted(args.physics_steps), args.physics_pair)
    if not args.skip_speed:
        speed(lammps, args.particles, args.steps, threads)
    print(f"load average after: {os.getloadavg()[0]:.2f}")


if __name__ == "__main__":
    main()

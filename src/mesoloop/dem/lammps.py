"""LAMMPS as an engine of the biaxial protocol (:class:`LammpsEngine`), for runs on many ranks.

The model is the built-in engine's (:mod:`mesoloop.dem.engine`), expressed with LAMMPS's own
commands; ``docs/lammps.md`` lists the commands, how to run on a cluster, the measured
agreement and speed.

- Disks: ``units si``, ``dimension 2``, ``atom_style sphere``, ``fix nve/sphere disc``
  (velocity Verlet; I = m r^2 / 2), ``fix enforce2d``; the masses are set to the built-in
  engine's, rho pi R^2 t, with the radii given to the constructor.
- Contacts: ``pair_style granular`` with ``hooke kn 0`` (normal force kn * overlap, no
  damping), ``tangential linear_history ks 0 mu`` (incremental shear spring turned with the
  contact frame, Coulomb limit) and ks = kn / kappa. In the constant stiffness mode kn is
  one number. In the deformability mode (kn = 2 E* t min(R1, R2) / (R1 + R2) between disks)
  the disks get atom types by radius, bins of equal width in log R, and each type pair the
  kn that makes the worst relative error over the disk pairs it holds smallest; the number
  of bins is the smallest whose worst error is below ``kn_tolerance`` (1 % by default).
  The error depends on radius ratios only, so the radius growth (a common factor) keeps it.
  A per-pair kn is not available: LAMMPS's linear normal model takes its coefficients per
  type pair.
- Walls: four ``fix wall/gran/region`` (the same contact model, kn = 2 E* t or the constant
  kn, friction ``wall_friction``) on four ``region plane``s that move by displacement
  variables (``move v_d0 NULL NULL``); their ``contacts`` arrays give the wall forces. Each
  wall's fix acts on a group of the disks near it (``mnear<w>``: within two of the largest
  radii of the wall, made again at the start of every run command), not on all of them;
  every 100 steps a ``fix halt`` looks for a disk outside a wall's group within half that
  margin of the wall, and if one is, the run stops at the end of that step and goes on with
  new groups (exact as long as no disk approaches a wall by more than a radius in 100
  steps).
- Local damping: ``fix damping/cundall alpha alpha``, the last force fix.
- The servo law runs inside LAMMPS, without Python in the step loop: ``compute reduce`` sums
  the wall fixes' contact arrays (each wall's force and number of contacts, over the ranks),
  ``fix ave/time`` keeps those sums of every ``servo_every``-th step, equal-style variables
  write the law of :func:`mesoloop.dem._kernels.servo_velocities` (the function the built-in
  engine's step calls: proportional part with G = gain L t / (sum kn dt), PI part, velocity
  cap, vmax for a wall that touches nothing) and ``fix controller``s hold the servo's state in
  internal variables: each wall's displacement (advanced by v dt every step), velocity and
  integral part (every ``servo_every`` steps). A ``fix controller`` adds ``-kp alpha tau (pv -
  setpoint)`` to its variable at the end of its steps; with kp = -1 and alpha tau = 1 it
  adds its process variable, here the change that the law makes. Python sets the walls only
  in :meth:`set_walls` and :meth:`set_radius` (between runs) and reads them after a run.
  With ``servo_every = 1`` (the default) the walls follow the built-in engine's every-step
  servo step for step; a coarser update multiplies the loop gain (10 steps with the gain
  0.5 made the walls oscillate).
- ``stop_height`` is exact to the step: ``fix halt`` tests at the end of every step the
  height at which the walls stood in that step (the very expression of the regions).

Known differences from the built-in engine (``docs/dem.md``, "Against LAMMPS"): the
sliding velocity's lever arm (LAMMPS takes R, we R - overlap/2), damping at zero velocity
(``damping/cundall`` damps a force on a disk at rest), and the velocities: LAMMPS holds
full-step velocities v(t), the built-in engine v(t - dt/2). Each :meth:`run` call starts with
LAMMPS's setup, which recomputes the forces of the current state and lets
``damping/cundall`` damp them with the sign of v(t) instead of v(t - dt/2); so the chunking of
a run into :meth:`run` calls changes the trajectory slightly (where a velocity changes sign
within the half step; a resumed run does the same at the same step, see :meth:`state_dict`).
"""

import ctypes
import logging
import math
import os
import shutil
import sys
import tempfile

import numpy as np

from ..errors import InputError
from . import _kernels as K
from . import _mpi
from .engine import check_disks, check_parameters
from .interface import BlowUpError, Engine, EngineParameters, Measurement, wall_settings

__all__ = ["LammpsEngine", "mpiexec_command", "mpiexec_mesoloop", "stiffness_types"]

_log = logging.getLogger(__name__)

# outward normals of the walls (from a disk towards the wall): left, right, bottom, top
_WALL_NX = np.array([-1.0, 1.0, 0.0, 0.0])
_WALL_NY = np.array([0.0, 0.0, -1.0, 1.0])
_WALL_FIX = ("mwall0", "mwall1", "mwall2", "mwall3")
_WALL_FIX_B = tuple(f.encode() for f in _WALL_FIX)
# the servo's state in LAMMPS internal variables: each wall's displacement from its origin,
# its velocity along its coordinate and its integral part (m/s inward)
_DISP = tuple(f"mD{w}" for w in range(4))
_VEL = tuple(f"mV{w}" for w in range(4))
_INT = tuple(f"mI{w}" for w in range(4))
# the columns of the wall fixes' contact arrays the servo sums (compute mwsum), per wall: in
# contact, and the component of the wall's force on the disk along the wall's normal axis
_SUM_COLUMNS = tuple((f"f_{_WALL_FIX[w]}[1]", f"f_{_WALL_FIX[w]}[{2 if w < 2 else 3}]")
                     for w in range(4))

# the disks each wall's fix sees: those within the groups' margin of it (2 of the largest
# radii of the start), made again at the start of every run command; the guard looks every
# _GUARD_EVERY steps for a disk from outside a group come within half the margin of its wall
_NEAR = tuple(f"mnear{w}" for w in range(4))
_GUARD_EVERY = 100

# LAMMPS library constants (lammps.constants); repeated so that they are known before import
_STYLE_ATOM, _STYLE_LOCAL = 1, 2
_TYPE_ARRAY = 2


def mpiexec_command(n_ranks, argv):
    """The command line that runs ``argv`` on ``n_ranks`` MPI ranks with the mpich wheel's mpiexec.

    For users without an MPI installation (the ``mpich`` wheel of the ``lammps`` extra brings
    its own launcher). On a cluster use the site's launcher instead (``docs/lammps.md``).

    Parameters
    ----------
    n_ranks : int
        Number of ranks, at least 1.
    argv : sequence of str
        The program and its arguments, e.g. ``[sys.executable, "script.py"]``.

    Returns
    -------
    list of str
        ``[".../bin/mpiexec", "-n", "<n_ranks>", *argv]``, for :func:`subprocess.run`.
    """
    if int(n_ranks) != n_ranks or n_ranks < 1:
        raise InputError(f"must be a positive integer, got {n_ranks!r}", "n_ranks")
    exe = _mpi.mpich_file("bin", "mpiexec")
    if exe is None:
        raise InputError(f"the mpich wheel's mpiexec is not installed; install it with "
                         f"`{_mpi.INSTALL_HINT}`", "mpiexec_command")
    return [exe, "-n", str(int(n_ranks)), *map(str, argv)]


def mpiexec_mesoloop(n_ranks, args):
    """The command line that runs ``mesoloop ARGS...`` on ``n_ranks`` MPI ranks
    (:func:`mpiexec_command` around this interpreter).

    Parameters
    ----------
    n_ranks : int
        Number of ranks, at least 1.
    args : sequence of str
        The command's arguments, e.g. ``["simulate", "--resume", "RUN"]``.

    Returns
    -------
    list of str
        For :func:`subprocess.run`.
    """
    # -P: the folder the user is in is not put on sys.path (a lammps.py there would shadow
    # the lammps module)
    return mpiexec_command(n_ranks, [sys.executable, "-P", "-m", "mesoloop", *args])


class _Buffer:
    """A numpy view of LAMMPS memory (np.ctypeslib.as_array makes a ctypes type per call,
    which costs more than the whole servo update)."""

    def __init__(self, address, shape):
        self.__array_interface__ = {"data": (address, False), "shape": shape,
                                    "typestr": "<f8", "version": 3}


def _view(address, shape):
    return np.asarray(_Buffer(address, shape))


def _num(x):
    """A float for a LAMMPS command: repr round-trips, so LAMMPS reads the very double."""
    return repr(float(x))


def _unit_gain(tau):
    """An alpha with ``(1.0 * alpha) * tau == 1.0`` in doubles, as ``fix controller`` forms it.

    Then a controller with kp = -1 adds its process variable to its control variable as it
    is (``control += -kp * alpha * tau * err``). 1 / tau, or a neighbour of it; where none
    hits 1.0 exactly, 1 / tau (the added change is then off by an ulp).
    """
    a = 1.0 / tau
    cand = [a]
    for direction in (math.inf, 0.0):
        b = a
        for _ in range(4):
            b = math.nextafter(b, direction)
            cand.append(b)
    for c in cand:
        if (1.0 * c) * tau == 1.0:
            return c
    return a


# ------------------------------------------------------------------ deformability binning
def _type_table(rmin, rmax, count):
    """Per-type-pair kn factors and their worst relative error.

    ``rmin``, ``rmax`` (T,): the smallest and largest radius of the disks of each type (bins
    ordered by radius), ``count`` (T,) how many. The deformability factor of a pair is
    f = 2 min(R1, R2) / (R1 + R2): for types a < b it lies between f(rmin_a, rmax_b) and
    f(rmax_a, rmin_b) (f grows with the smaller radius and falls with the larger), within a
    type between f(rmin_a, rmax_a) and 1. The harmonic mean of the two ends makes the largest
    relative error over the range smallest, (f_hi - f_lo) / (f_hi + f_lo).

    Returns
    -------
    table : (T, T) float
        Factor of each type pair (symmetric).
    worst : float
        Largest relative error over the type pairs that hold at least one disk pair.
    """
    t = rmin.shape[0]
    table = np.ones((t, t))
    worst = 0.0
    for a in range(t):
        for b in range(a, t):
            if a == b:
                f_lo = 2.0 * rmin[a] / (rmin[a] + rmax[a])
                f_hi = 1.0
                pairs = count[a] >= 2
            else:
                f_lo = 2.0 * rmin[a] / (rmin[a] + rmax[b])
                f_hi = 2.0 * rmax[a] / (rmax[a] + rmin[b])
                pairs = count[a] >= 1 and count[b] >= 1
            table[a, b] = table[b, a] = 2.0 * f_lo * f_hi / (f_lo + f_hi)
            if pairs:
                worst = max(worst, (f_hi - f_lo) / (f_hi + f_lo))
    return table, worst


def stiffness_types(radius, tolerance=0.01, n_types=None, max_types=256):
    """Atom types by radius whose per-type-pair kn is within ``tolerance`` of the deformability kn.

    Parameters
    ----------
    radius : (N,) float
        m.
    tolerance : float
        Largest relative error allowed for any pair of disks (the bins are refined until the
        worst error is below it).
    n_types : int, optional
        Use exactly this many bins (the tolerance is then not enforced).
    max_types : int

    Returns
    -------
    types : (N,) int
        0-based type of each disk (bins of equal width in log R, ascending).
    table : (T, T) float
        kn / (E* t) of each type pair.
    worst : float
        The largest relative error of kn over all disk pairs (see :func:`_type_table`).
    """
    r = np.asarray(radius, np.float64)
    lr = np.log(r)
    lo, span = float(lr.min()), float(lr.max() - lr.min())
    counts = [n_types] if n_types else range(1, max_types + 1)
    for nb in counts:
        if span > 0.0:
            types = np.minimum(((lr - lo) / span * nb).astype(np.int64), nb - 1)
        else:
            types = np.zeros(r.shape[0], np.int64)
        count = np.bincount(types, minlength=nb)
        rmin = np.full(nb, np.inf)
        rmax = np.full(nb, -np.inf)
        np.minimum.at(rmin, types, r)
        np.maximum.at(rmax, types, r)
        # an empty bin gets the radius of its middle (no pair uses it)
        empty = count == 0
        mid = np.exp(lo + span * (np.arange(nb) + 0.5) / nb)
        rmin[empty] = rmax[empty] = mid[empty]
        table, worst = _type_table(rmin, rmax, count)
        if n_types or worst < tolerance:
            return types, table, worst
    raise InputError(f"needs more than {max_types} stiffness types to keep kn within "
                     f"{tolerance:.2%} of the deformability value", "radius")


# ---------------------------------------------------------------------------- the engine
class LammpsEngine(Engine):
    """Disks between four rigid walls, advanced by LAMMPS (see the module notes).

    Parameters
    ----------
    position, radius, walls, params, velocity, omega, **changes
        As for :class:`mesoloop.dem.DEMSystem` (one :class:`EngineParameters`, the same
        checks, the same time step; ``params.threads`` and the FIRE parameters are not
        used: LAMMPS parallelises over MPI ranks and runs the damped isotropic stage).
        ``velocity`` and ``omega`` are taken as LAMMPS's full-step velocities.
    servo_every : int
        Steps between two updates of the servo walls (1: every step, as the built-in engine).
        Between updates a wall keeps its velocity; the integral part of the PI law grows by
        ``servo_every`` steps' worth at each update, so the integral time stays in steps.
        A coarser update delays the wall's response by up to ``servo_every`` steps and, as the
        wall moves ``servo_every`` times farther on one decision, multiplies the loop gain
        seen by the wall's own contact springs by ``servo_every``: keep ``servo_gain *
        servo_every`` well below 2 (the default gain 0.5 with 1 to 3).
    comm : mpi4py communicator, optional
        The ranks that share this LAMMPS instance (default ``MPI.COMM_WORLD``; every rank
        calls every method, SPMD).
    kn_tolerance : float
        Deformability mode: largest relative error of a pair's kn (default 0.01).

    Attributes
    ----------
    name : str
        ``"lammps"``.
    rank : int
        MPI rank of this process (0 writes the files).
    kn_max_error : float
        Largest relative error of kn over all disk pairs (0 in the constant mode).
    n_types : int
        Atom types (stiffness bins).
    position, velocity, omega, radius, walls, wall_velocity, wall_force, step_count, n, dt, \
thickness
        As in :class:`mesoloop.dem.interface.Engine`, on every rank, as of the end of the last
        :meth:`run`. ``wall_force`` is the force at the current positions (the built-in engine's
        is that of the step before); ``wall_velocity`` is the velocity the walls move at from
        the current step on.
    wall_disp : (4,) float
        Each wall's displacement from where it stood when LAMMPS's regions were made (m); the
        value LAMMPS holds (``walls`` is that origin plus it).
    """

    name = "lammps"

    def __init__(self, position, radius, walls, params=None, *, velocity=None, omega=None,
                 servo_every=1, comm=None, kn_tolerance=0.01, **changes):
        prm = EngineParameters.given(params, **changes)
        pos, rad, wl = check_disks(position, radius, walls)
        n = pos.shape[0]
        dt, tc, skin = check_parameters(rad, prm, source="LammpsEngine")
        if int(servo_every) != servo_every or servo_every < 1:
            raise InputError(f"must be a positive integer, got {servo_every!r}", "servo_every")
        if not (0.0 < kn_tolerance < 1.0):
            raise InputError(f"must be in (0, 1), got {kn_tolerance}", "kn_tolerance")
        vel = np.zeros((n, 2)) if velocity is None else np.array(velocity, np.float64).reshape(n, 2)
        om = np.zeros(n) if omega is None else np.array(omega, np.float64).reshape(n)
        stiffness_mode = prm.stiffness_mode
        # the names of the checkpoints' p_ entries (kept: a resumed run reads them)
        self._p = dict(
            n=n, density=prm.density, thickness=prm.thickness, mode=stiffness_mode,
            emod_t=prm.effective_modulus * prm.thickness, kn_const=prm.kn,
            kappa=prm.stiffness_ratio, friction=prm.friction, wall_friction=prm.wall_friction,
            damping=prm.damping, gravity=prm.gravity, dt=float(dt), critical_dt=tc,
            skin=skin, servo_gain=prm.servo_gain, servo_max_velocity=prm.servo_max_velocity,
            servo_every=int(servo_every), kn_tolerance=float(kn_tolerance),
            near_margin=2.0 * float(rad.max()))
        self._init_python_side()
        self.radius = rad.copy()
        self.mass = prm.density * math.pi * rad**2 * prm.thickness
        self.walls = wl.copy()
        self.wall_origin = wl.copy()
        if stiffness_mode == "deformability":
            types, table, worst = stiffness_types(rad, kn_tolerance)
        else:
            types, table, worst = np.zeros(n, np.int64), np.ones((1, 1)), 0.0
        self.types, self.kn_table, self.kn_max_error = types, table, float(worst)
        self.type_radius = rad.copy()
        if stiffness_mode == "deformability":
            _log.info("deformability stiffness: %d atom types by radius, largest kn error "
                      "%.3f %% over all disk pairs", table.shape[0], 100.0 * worst)
        # the box: the walls plus a margin, so that walls moving out keep the disks inside
        width, height = wl[1] - wl[0], wl[3] - wl[2]
        margin = max(0.5 * max(width, height), 20.0 * float(rad.max()))
        self.box = np.array([wl[0] - margin, wl[1] + margin, wl[2] - margin, wl[3] + margin])
        self._open(comm)
        self._create(pos, rad, vel, om)
        self._define_model()
        self._setup_run()

    # ------------------------------------------------------------------ set-up
    def _init_python_side(self):
        p = self._p
        self.n = p["n"]
        self.dt = p["dt"]
        self.thickness = p["thickness"]
        self.critical_dt = p["critical_dt"]
        self.step_count = 0
        self.mu = p["friction"]
        self._init_walls()
        # wall w sits at wall_origin[w] + wall_disp[w]: LAMMPS's internal variable mD<w>,
        # read back after each run, so that both sides hold the same bits
        self.wall_disp = np.zeros(4)
        self.wall_servo_speeds = np.zeros((2, 4))
        self.stop_height = -1.0
        self.generation = 0
        self._lmp = None
        self._servo_fixes = []
        self._needs_init = True
        # "yes": LAMMPS prints its timing breakdown after each run (to its log, if one is
        # opened with the log command; benchmarks/dem_vs_lammps.py does)
        self._post = "no"

    def agree(self, value):
        """``value`` as rank 0 has it, on every rank (see :meth:`Engine.agree`).

        Parameters
        ----------
        value : object
            Picklable; rank 0's is broadcast.

        Returns
        -------
        object
            Rank 0's ``value``.
        """
        if self.comm is None or self.n_ranks == 1:
            return value
        return self.comm.bcast(value, root=0)

    @classmethod
    def writes_files(cls):
        """Whether this process writes the run's files: only MPI rank 0 does."""
        return _mpi.world_rank_from_environment() == 0

    def _open(self, comm):
        lammps, MPI = _mpi.load()
        if comm is None and MPI is not None:
            comm = MPI.COMM_WORLD
        if comm is None and _mpi.world_size_from_environment() > 1:
            raise InputError("running on several MPI ranks needs mpi4py; install it with "
                             f"`{_mpi.INSTALL_HINT}`", "engine 'lammps'")
        self.comm = comm
        self.rank = 0 if comm is None else comm.Get_rank()
        self.n_ranks = 1 if comm is None else comm.Get_size()
        args = ["-log", "none", "-screen", "none", "-nocite"]
        try:
            self._lmp = (lammps.lammps(cmdargs=args, comm=comm) if self.n_ranks > 1
                         else lammps.lammps(cmdargs=args))
        except Exception as exc:
            raise InputError(f"LAMMPS could not be started ({exc}); reinstall it with "
                             f"`{_mpi.INSTALL_HINT}`", "engine 'lammps'") from None
        self.lammps_version = self._lmp.version()

    def _cmd(self, *lines):
        for line in lines:
            self._lmp.command(line)

    def _create(self, pos, rad, vel, om):
        """A new box with the disks (the part a restart file replaces)."""
        n, b = self.n, self.box
        ntypes = self.kn_table.shape[0]
        self._cmd("units si", "dimension 2", "atom_style sphere", "atom_modify map array",
                  "boundary f f p", "newton on",
                  f"region box block {_num(b[0])} {_num(b[1])} {_num(b[2])} {_num(b[3])} "
                  "-0.5 0.5 units box",
                  f"create_box {ntypes} box")
        x3 = np.zeros((n, 3))
        x3[:, :2] = pos
        self._lmp.create_atoms(n, list(range(1, n + 1)), (self.types + 1).tolist(),
                               x3.ravel().tolist())
        self._scatter("radius", rad)
        self._scatter("rmass", self.mass)
        v3 = np.zeros((n, 3))
        v3[:, :2] = vel
        self._scatter("v", v3, 3)
        w3 = np.zeros((n, 3))
        w3[:, 2] = om
        self._scatter("omega", w3, 3)
        self._cmd(f"timestep {_num(self.dt)}")

    def _scatter(self, name, values, count=1):
        """Set a per-atom property of every disk, by atom ID (1 + index), on every rank."""
        values = np.ascontiguousarray(values, np.float64).ravel()
        if name == "type":
            values = np.ascontiguousarray(values, np.int32)
            self._lmp.scatter_atoms(name, 0, count, np.ctypeslib.as_ctypes(values))
        else:
            self._lmp.scatter_atoms(name, 1, count, np.ctypeslib.as_ctypes(values))

    def _pair_coeff_commands(self, mu):
        p = self._p
        t = self.kn_table.shape[0]
        base = p["emod_t"] if p["mode"] == "deformability" else p["kn_const"]
        out = []
        for a in range(t):
            for b in range(a, t):
                k = base * self.kn_table[a, b]
                out.append(f"pair_coeff {a + 1} {b + 1} hooke {_num(k)} 0.0 tangential "
                           f"linear_history {_num(k / p['kappa'])} 0.0 {_num(mu)} "
                           "damping velocity")
        return out

    @property
    def n_types(self):
        """Number of LAMMPS atom types (stiffness bins; 1 in the constant mode)."""
        return int(self.kn_table.shape[0])

    @property
    def kn_wall(self):
        """Normal stiffness of a disk-wall contact, N/m."""
        p = self._p
        return 2.0 * p["emod_t"] if p["mode"] == "deformability" else p["kn_const"]

    def _define_model(self):
        """Everything a restart file does not hold: pair coefficients, fixes, variables."""
        p = self._p
        g = self.generation
        # after read_restart too: LAMMPS restores the pair style but not its global cutoff,
        # which only pair_style sets (left unset, init_one may read it as a cutoff and drop
        # contacts or refuse the box); the same style again keeps the pair and its history
        lines = ["pair_style granular"]
        lines += self._pair_coeff_commands(self.mu)
        # no spatial sorting of the atoms: a resumed run then holds them in the order the
        # uninterrupted one does, and sums over atoms (the wall forces) agree to the bit; a
        # packing barely rearranges, so the order of the start keeps its locality
        lines += ["atom_modify sort 0 0.0"]
        lines += [f"neighbor {_num(p['skin'])} bin", "neigh_modify delay 0 every 1 check yes",
                  "comm_modify vel yes", f"timestep {_num(self.dt)}",
                  "fix mnve all nve/sphere disc", "fix m2d all enforce2d"]
        dt = _num(self.dt)
        for w in range(4):
            lines += [f"variable {_DISP[w]} internal {_num(self.wall_disp[w])}",
                      f"variable {_VEL[w]} internal {_num(self.wall_velocity[w])}",
                      f"variable {_INT[w]} internal {_num(self.wall_integral_velocity[w])}",
                      # the law's proportional speed and speed of the last update (kept: the
                      # controllers add to them, so they are part of the state)
                      f"variable mP{w} internal {_num(self.wall_servo_speeds[0, w])}",
                      f"variable mU{w} internal {_num(self.wall_servo_speeds[1, w])}",
                      # the displacement at the current step: mD<w> holds that of the step
                      # mclk, the last one done; LAMMPS's setup (at step mclk) uses it as it
                      # is, a step (step mclk + 1) adds v dt, as mpos<w> will at its end
                      f"variable my{w} equal v_{_DISP[w]}+v_{_VEL[w]}*{dt}*(step>v_mclk+0.5)"]
        o = self.wall_origin
        lines += [f"variable mclk internal {_num(self.step_count)}",
                  f"variable mstop internal {_num(self.stop_height)}",
                  # the height of the walls in this step, as the regions have them
                  f"variable mhit equal ({_num(o[3])}+v_my3)-({_num(o[2])}+v_my2)<=v_mstop"]
        kw = self.kn_wall
        wall_model = (f"granular hooke {_num(kw)} 0.0 tangential linear_history "
                      f"{_num(kw / p['kappa'])} 0.0 {_num(p['wall_friction'])} damping velocity")
        # plane regions: the disks are on the side the normal points to; a new region ID
        # per restart makes the wall fixes keep their shear history but drop the region's
        # stored motion (the displacement variables carry it)
        planes = [(f"{_num(o[0])} 0 0 1 0 0", "v_my0 NULL NULL"),
                  (f"{_num(o[1])} 0 0 -1 0 0", "v_my1 NULL NULL"),
                  (f"0 {_num(o[2])} 0 0 1 0", "NULL v_my2 NULL"),
                  (f"0 {_num(o[3])} 0 0 -1 0", "NULL v_my3 NULL")]
        # each wall's fix sees only the disks near it (group mnear<w>, kept by _regroup):
        # a wall fix costs a region test per disk of its group at every step, four passes
        # over all the disks otherwise (1.0 of the 1.5 ms of a step's fixes at 10,000 disks)
        near = self._p["near_margin"]
        gaps = [f"x-radius-({_num(o[0])}+v_my0)", f"({_num(o[1])}+v_my1)-x-radius",
                f"y-radius-({_num(o[2])}+v_my2)", f"({_num(o[3])}+v_my3)-y-radius"]
        # the groups are filled by _regroup at the start of each run command ("empty" makes
        # a group that is not there yet, and leaves one from a restart file as it is)
        for w in range(4):
            lines += [f"variable mgap{w} atom {gaps[w]}",
                      f"variable mgin{w} atom v_mgap{w}<{_num(near)}",
                      f"group {_NEAR[w]} empty"]
        for w, (plane, move) in enumerate(planes):
            lines += [f"region mreg{w}g{g} plane {plane} side in move {move} units box",
                      (f"fix {_WALL_FIX[w]} {_NEAR[w]} wall/gran/region {wall_model} region "
                       f"mreg{w}g{g} contacts")]
        # the groups' guard: every _GUARD_EVERY steps, the smallest gap to a wall of a disk
        # outside that wall's group; below half the groups' margin the run stops (at the end
        # of that step, exactly as it would go on) and :meth:`run` makes the groups again
        # before the rest of its steps. A disk then meets a wall inside its group unless it
        # approaches it by more than half the margin in _GUARD_EVERY steps.
        half = _num(0.5 * near)
        lines += [f"variable mgout{w} atom v_mgap{w}+gmask({_NEAR[w]})*1e30" for w in range(4)]
        lines += ["compute mgmin all reduce min " + " ".join(f"v_mgout{w}" for w in range(4)),
                  "variable mgtrip equal " + "||".join(f"(c_mgmin[{w + 1}]<{half})"
                                                       for w in range(4))]
        if p["gravity"] != 0.0:
            lines.append(f"fix mgrav all gravity {_num(p['gravity'])} vector 0 -1 0")
        # before the servo's fixes: end_of_step runs in the order of definition, and the
        # test must see the walls of this step, before mpos<w> moves them on
        lines += ["fix mhalt all halt 1 v_mhit > 0.5 error continue message no",
                  f"fix mguard all halt {_GUARD_EVERY} v_mgtrip > 0.5 error continue "
                  "message no"]
        if p["damping"] > 0:
            # the last force fix: it must see the total force
            lines.append(f"fix mdamp all damping/cundall {_num(p['damping'])} "
                         f"{_num(p['damping'])}")
        lines += ["compute mpairs all property/local patom1 patom2 cutoff radius",
                  "compute mforces all pair/local force p1 p2 cutoff radius",
                  "thermo_modify lost error"]
        self._cmd(*lines)
        self._servo_fixes = []
        self._has_sums = False
        self._define_servo()

    def _define_servo(self):
        """The servo's fixes for the current wall modes (again whenever Python sets the walls).

        At the end of a step, in this order: ``mclock`` sets ``mclk`` to the step; each
        moving wall's ``mpos<w>`` adds v dt to its displacement (kp = -1, alpha = 1, every
        step: tau = dt, so it adds dt * v, the built-in engine's ``coord += v * dt``); at
        every ``servo_every``-th step ``mwf`` keeps the wall sums, and each servo wall's
        ``mprop<w>``, ``mint<w>``, ``mspeed<w>``, ``mvel<w>`` take the law's proportional
        speed, integral part, speed and capped velocity (each adds the change it makes to
        what its variable held: exact where the two are within a factor 2, else to an ulp of
        the larger). A controller holds its variable's value from its creation on, so the
        fixes are made again (and LAMMPS's full setup follows) whenever Python changes a
        velocity or an integral part.
        """
        p = self._p
        if self._servo_fixes:
            self._cmd(*[f"unfix {f}" for f in self._servo_fixes])
        dt = _num(self.dt)
        k = p["servo_every"]
        # the controller that adds its process variable as it is: (-kp alpha) tau == 1.0
        alpha = _unit_gain(k * self.dt)
        o = self.wall_origin
        t = _num(self.thickness)
        vmax = _num(p["servo_max_velocity"])
        every = _num(k)
        lines = [f"variable mclkerr equal (step-v_mclk)/{dt}",
                 "fix mclock all controller 1 1.0 -1.0 0.0 0.0 v_mclkerr 0.0 mclk"]
        fixes = ["mclock"]
        servo = [w for w in range(4) if self.wall_mode[w] == 1]
        for w in range(4):
            if w in servo or self.wall_velocity[w] != 0.0:
                lines.append(f"fix mpos{w} all controller 1 1.0 -1.0 0.0 0.0 v_{_VEL[w]} 0.0 "
                             f"{_DISP[w]}")
                fixes.append(f"mpos{w}")
        if self._has_sums:
            lines.append("uncompute mwsum")
            self._has_sums = False
        if servo:
            # the servo walls' columns only: compute reduce makes a pass over the disks for
            # each (in the biaxial stage 4 passes instead of 8)
            cols = " ".join(c for w in servo for c in _SUM_COLUMNS[w])
            lines += [f"compute mwsum all reduce sum {cols}",
                      f"fix mwf all ave/time {k} 1 {k} c_mwsum[*]"]
            fixes.append("mwf")
            self._has_sums = True
        height = f"(({_num(o[3])}+v_{_DISP[3]})-({_num(o[2])}+v_{_DISP[2]}))"
        width = f"(({_num(o[1])}+v_{_DISP[1]})-({_num(o[0])}+v_{_DISP[0]}))"
        # LAMMPS parses a variable's formula at each evaluation, the ones it refers to as
        # well: the law is cut into four steps, each kept by a controller, so that no part
        # is evaluated twice (together 4 times fewer characters parsed than one formula):
        # the proportional speed mP, the integral part mI, the speed mU, the velocity mV
        law = {"prop": [], "int": [], "speed": [], "vel": []}
        gain = _num(p["servo_gain"])
        for w in servo:
            length = height if w < 2 else width
            # the force on the wall: -(sum f . n_out); n_out is -x, +x, -y, +y
            col = 2 * servo.index(w) + 1
            force = f"f_mwf[{col + 1}]" if w in (0, 2) else f"-f_mwf[{col + 1}]"
            count = f"f_mwf[{col}]"
            stiff = f"{count}*{_num(self.kn_wall)}"
            err = f"({_num(self.wall_target[w])}-{force}/({length}*{t}))"
            P, I, U, V = f"v_mP{w}", f"v_{_INT[w]}", f"v_mU{w}", f"v_{_VEL[w]}"
            lines += [
                # G err, G = gain L t / (sum kn dt); the denominator is never 0 (a wall
                # without contacts takes vmax instead)
                f"variable mdp{w} equal {gain}*{length}*{t}/(({stiff}+({count}==0))*{dt})"
                f"*{err}-{P}",
                f"variable mdu{w} equal ternary({count}>0,{P}+{I},"
                f"ternary({err}>0,{vmax},-{vmax}))-{U}",
                # the capped speed, inward: +x, -x, +y, -y along the coordinate
                f"variable mdv{w} equal {'' if w in (0, 2) else '-'}ternary({U}>{vmax},"
                f"{vmax},ternary({U}<-{vmax},-{vmax},{U}))-{V}"]
            law["prop"].append((f"mprop{w}", f"v_mdp{w}", f"mP{w}"))
            law["speed"].append((f"mspeed{w}", f"v_mdu{w}", f"mU{w}"))
            law["vel"].append((f"mvel{w}", f"v_mdv{w}", _VEL[w]))
            isteps = float(self.wall_integral_steps[w])
            if isteps > 0.0:
                inc = f"{every}*{P}/{_num(isteps)}"
                # vint + inc, clamped to the cap (the change added: exactly inc unclamped)
                lines += [
                    f"variable mvi{w} equal {I}+{inc}",
                    f"variable mdi{w} equal ternary({count}>0,ternary(v_mvi{w}>{vmax},"
                    f"{vmax}-{I},ternary(v_mvi{w}<-{vmax},-{vmax}-{I},{inc})),0.0)"]
                law["int"].append((f"mint{w}", f"v_mdi{w}", _INT[w]))
        # in the law's order: the integral part takes the new proportional speed, the speed
        # the new integral part
        for key in ("prop", "int", "speed", "vel"):
            for fix, pv, var in law[key]:
                lines.append(f"fix {fix} all controller {k} {_num(alpha)} -1.0 0.0 0.0 {pv} "
                             f"0.0 {var}")
                fixes.append(fix)
        self._cmd(*lines)
        self._servo_fixes = fixes
        self._needs_init = True

    def _regroup(self):
        """Make each wall's group again: the disks within the margin of it, now."""
        self._cmd(*[c for w in range(4) for c in (f"group {_NEAR[w]} clear",
                                                  f"group {_NEAR[w]} variable mgin{w}")])

    def _setup_run(self):
        """``run 0``: LAMMPS's setup, so that forces, wall contacts and the servo are current."""
        self._run_command(0)

    # ------------------------------------------------------------------ walls
    def _set_internal(self, name, value):
        self._lmp.lib.lammps_set_internal_variable(self._lmp.lmp, name.encode(), float(value))

    def _read_walls(self):
        """The servo's state as LAMMPS holds it after a run: walls, velocities, integral parts."""
        get = self._lmp.extract_variable
        self.wall_disp = np.array([get(_DISP[w]) for w in range(4)], np.float64)
        self.wall_velocity = np.array([get(_VEL[w]) for w in range(4)], np.float64)
        self.wall_integral_velocity = np.array([get(_INT[w]) for w in range(4)], np.float64)
        self.wall_servo_speeds = np.array([[get(f"m{x}{w}") for w in range(4)] for x in "PU"],
                                          np.float64)
        self.walls = self.wall_origin + self.wall_disp
        self.wall_force, count = self._wall_sums()
        self.wall_stiffness = count * self.kn_wall

    def _wall_sums(self):
        """(4,) normal force on each wall and (4,) number of its contacts, over all ranks.

        Summed here from the wall fixes' contact arrays of this rank's disks (read through
        the C library), then over the ranks: for the records and :meth:`set_walls`; in the
        run LAMMPS's ``compute mwsum`` forms the same sums.
        """
        lib, handle = self._lmp.lib, self._lmp.lmp
        nlocal = lib.lammps_extract_setting(handle, b"nlocal")
        v = np.zeros((4, 3))
        if nlocal > 0:
            lib.lammps_extract_fix.restype = ctypes.POINTER(ctypes.POINTER(ctypes.c_double))
            for w in range(4):
                rows = lib.lammps_extract_fix(handle, _WALL_FIX_B[w], _STYLE_ATOM, _TYPE_ARRAY,
                                              0, 0)
                # LAMMPS's per-atom arrays are contiguous rows of 8: in contact, force of
                # the wall on the disk (x, y, z), contact point, radius
                a = _view(ctypes.cast(rows[0], ctypes.c_void_p).value, (nlocal, 8))
                v[w] = a[:, :3].sum(axis=0)
        if self.n_ranks > 1:
            from mpi4py import MPI
            total = np.zeros((4, 3))
            self.comm.Allreduce(v, total, op=MPI.SUM)
            v = total
        force = -(v[:, 1] * _WALL_NX + v[:, 2] * _WALL_NY)
        return force, v[:, 0].copy()

    def _servo_now(self, every):
        """The servo law applied here to the forces of the current state (LAMMPS set up).

        ``every``: the steps' worth the integral parts grow by. The walls move at the new
        velocities from the next step on.
        """
        p = self._p
        force, count = self._wall_sums()
        stiffness = count * self.kn_wall
        vint = self.wall_integral_velocity.copy()
        vel = np.empty(4)
        K.servo_velocities(self.walls, self.wall_mode, self.wall_target,
                           self.wall_integral_steps, vint, force, stiffness, self.thickness,
                           self.dt, p["servo_gain"], p["servo_max_velocity"], float(every), vel)
        self.wall_force, self.wall_stiffness = force, stiffness
        for w in range(4):
            self._set_internal(_VEL[w], vel[w])
            self._set_internal(_INT[w], vint[w])
        self.wall_velocity, self.wall_integral_velocity = vel, vint
        # the controllers hold the values they were made with: make them again
        self._define_servo()

    def set_walls(self, modes, targets, integral_steps=None):
        """Choose how each wall moves (as :meth:`mesoloop.dem.DEMSystem.set_walls`).

        The servo law is applied at once (here, in Python) to the forces of the current
        state, so the walls' next step follows the new modes, as in the built-in engine; from
        then on LAMMPS applies it itself.

        Parameters
        ----------
        modes : sequence of 4 str
            ``"velocity"`` or ``"servo"`` per wall (left, right, bottom, top).
        targets : sequence of 4 float
            The wall's speed (m/s) or target stress (Pa).
        integral_steps : sequence of 4 float, optional
            Integral time, in steps, of each servo wall's PI law (0: proportional only).
        """
        self.wall_mode, self.wall_target, self.wall_integral_steps = wall_settings(
            modes, targets, integral_steps)
        self.wall_integral_velocity = np.zeros(4)
        # the decision for the next step, from the forces of this one (then LAMMPS's own
        # servo fixes go on from the next step)
        self._servo_now(self._p["servo_every"])

    def set_radius(self, radius):
        """Give the disks new radii (masses stay; LAMMPS's moment of inertia follows the radius).

        In the deformability mode the stiffness types are kept when the radii are those of
        the types times one factor (the radius growth), and redrawn otherwise with the same
        number of types (an :class:`InputError` if the error then exceeds ``kn_tolerance``).
        Servo walls take their next step's velocity from the forces with the new radii (the
        integral parts as they are: the step's update is not counted twice).

        Parameters
        ----------
        radius : (N,) array_like
            The new radii (m), positive and finite.
        """
        rad = np.array(radius, dtype=np.float64)
        if rad.shape != (self.n,) or not np.all(np.isfinite(rad)) or np.any(rad <= 0):
            raise InputError(f"must be {self.n} positive finite radii", "radius")
        if self._p["mode"] == "deformability":
            ratio = rad / self.type_radius
            if np.ptp(ratio) > 1e-12 * ratio.mean():
                nt = self.kn_table.shape[0]
                types, table, worst = stiffness_types(rad, n_types=nt)
                if worst >= self._p["kn_tolerance"]:
                    raise InputError(f"these radii need more than the {nt} stiffness types made "
                                     f"at the start (error {worst:.2%})", "radius")
                self.types, self.kn_table, self.kn_max_error = types, table, float(worst)
                self.type_radius = rad.copy()
                self._scatter("type", self.types + 1)
                self._cmd(*self._pair_coeff_commands(self.mu))
        self._scatter("radius", rad)
        self.radius = rad
        # the neighbour cut-offs follow the radii: LAMMPS's full setup before the next step
        self._needs_init = True
        self._setup_run()
        if np.any(self.wall_mode == 1):
            self._servo_now(0.0)

    # ------------------------------------------------------------------ stepping
    def _run_command(self, n_steps):
        self._regroup()
        pre = "yes" if self._needs_init else "no"
        before = self._lmp.extract_global("ntimestep")
        try:
            self._lmp.command(f"run {int(n_steps)} pre {pre} post {self._post}")
        except Exception as exc:
            after = int(self._lmp.extract_global("ntimestep"))
            raise BlowUpError(f"LAMMPS stopped at step {after}: {exc}", after) from None
        self._needs_init = False
        after = int(self._lmp.extract_global("ntimestep"))
        self.step_count = after
        self._read_walls()
        self._gather_state()
        return after - int(before)

    def run(self, n_steps, *, friction=None, stop_height=-1.0):
        """Advance up to ``n_steps`` steps (see :meth:`mesoloop.dem.interface.Engine.run`).

        ``friction`` changes the disk-disk Coulomb coefficient through ``pair_coeff`` (the
        shear histories are kept). A blow-up is seen at the end of the call (a non-finite
        position, or a centre beyond a wall) or when LAMMPS loses a disk out of its box.

        Parameters
        ----------
        n_steps : int
            Most steps to do.
        friction : float, optional
            Disk-disk Coulomb coefficient of these steps (default: the engine's).
        stop_height : float, optional
            Stop once the box is this high or lower (m); negative: never.

        Returns
        -------
        int
            The number of steps done.
        """
        mu = self.mu if friction is None else float(friction)
        if mu != self.mu:
            self.mu = mu
            self._cmd(*self._pair_coeff_commands(mu))
            self._needs_init = True
        if float(stop_height) != self.stop_height:
            self.stop_height = float(stop_height)
            self._set_internal("mstop", self.stop_height)
        if int(n_steps) <= 0:
            return 0
        n_steps, done = int(n_steps), 0
        while True:
            k = self._run_command(n_steps - done)
            done += k
            w = self.walls
            if done >= n_steps or k == 0 or (self.stop_height >= 0.0
                                             and w[3] - w[2] <= self.stop_height):
                break
            # the groups' guard stopped the run: new groups, and on
        self._check_bad()
        self._keep_box()
        return done

    def _check_bad(self):
        pos, w = self.position, self.walls
        finite = np.isfinite(pos).all(axis=1) & np.isfinite(self.omega)
        if not finite.all():
            i = int(np.flatnonzero(~finite)[0])
            raise BlowUpError(f"disk {i} has a non-finite position or rotation at step "
                              f"{self.step_count}", self.step_count)
        out = (pos[:, 0] < w[0]) | (pos[:, 0] > w[1]) | (pos[:, 1] < w[2]) | (pos[:, 1] > w[3])
        if out.any():
            i = int(np.flatnonzero(out)[0])
            raise BlowUpError(f"disk {i} left the box at step {self.step_count} (centre "
                              f"{pos[i].tolist()}, walls {w.tolist()})", self.step_count)

    def _keep_box(self):
        """Widen LAMMPS's box when a wall has come within a quarter of the margin of it."""
        w, b = self.walls, self.box
        margin = max(0.5 * max(w[1] - w[0], w[3] - w[2]), 20.0 * float(self.radius.max()))
        near = min(w[0] - b[0], b[1] - w[1], w[2] - b[2], b[3] - w[3])
        if near > 0.25 * margin:
            return
        self.box = np.array([min(b[0], w[0] - margin), max(b[1], w[1] + margin),
                             min(b[2], w[2] - margin), max(b[3], w[3] + margin)])
        nb = self.box
        self._cmd(f"change_box all x final {_num(nb[0])} {_num(nb[1])} y final {_num(nb[2])} "
                  f"{_num(nb[3])} units box")
        self._needs_init = True

    # ------------------------------------------------------------------ gathering
    def _gather_local(self, arrays):
        """Concatenate per-rank arrays (a list of ndarrays) over the ranks, on every rank."""
        if self.n_ranks == 1:
            return arrays
        parts = self.comm.allgather(arrays)
        return [np.concatenate([p[k] for p in parts]) for k in range(len(arrays))]

    def _gather_state(self):
        """Positions, velocities and spins of every disk, by index, on every rank."""
        np_ = self._lmp.numpy
        nlocal = int(self._lmp.extract_global("nlocal"))
        tag = np.array(np_.extract_atom("id")[:nlocal], np.int64)
        x = np.array(np_.extract_atom("x")[:nlocal, :2])
        v = np.array(np_.extract_atom("v")[:nlocal, :2])
        w = np.array(np_.extract_atom("omega")[:nlocal, 2])
        tag, x, v, w = self._gather_local([tag, x, v, w])
        idx = tag - 1
        self.position = np.empty((self.n, 2))
        self.velocity = np.empty((self.n, 2))
        self.omega = np.empty(self.n)
        self.position[idx] = x
        self.velocity[idx] = v
        self.omega[idx] = w

    # ------------------------------------------------------------------ measuring
    def pair_kn(self, i, j):
        """The normal stiffness of disk pairs as LAMMPS uses it.

        Parameters
        ----------
        i, j : (M,) int array_like
            Disk indices of the pairs.

        Returns
        -------
        (M,) float64 ndarray
            kn of each pair, N/m (per the run's thickness).
        """
        p = self._p
        base = p["emod_t"] if p["mode"] == "deformability" else p["kn_const"]
        return base * self.kn_table[self.types[i], self.types[j]]

    def measure(self, friction=None):
        """A :class:`Measurement` of the current state, on every rank (collective).

        Disk-disk contacts come from ``compute property/local patom1 patom2`` and ``compute
        pair/local force p1 p2`` (normal force and the shear force vector of LAMMPS's own
        contact law, with the stored history), wall contacts from the wall fixes' contact
        arrays; sums and the Love stress as the built-in engine forms them.

        Parameters
        ----------
        friction : float, optional
            Clips the shear forces further (LAMMPS has clipped them to its own
            coefficient already); default the engine's.

        Returns
        -------
        Measurement
        """
        mu = self.mu if friction is None else float(friction)
        if self._needs_init:
            self._setup_run()
        np_ = self._lmp.numpy
        ids = np_.extract_compute("mpairs", _STYLE_LOCAL, _TYPE_ARRAY)
        frc = np_.extract_compute("mforces", _STYLE_LOCAL, _TYPE_ARRAY)
        ids = np.zeros((0, 2)) if ids is None else np.array(ids).reshape(-1, 2)
        frc = np.zeros((0, 3)) if frc is None else np.array(frc).reshape(-1, 3)
        nlocal = int(self._lmp.extract_global("nlocal"))
        tag = np.array(np_.extract_atom("id")[:nlocal], np.int64)
        wall = []
        for f in _WALL_FIX:
            a = np_.extract_fix(f, _STYLE_ATOM, _TYPE_ARRAY) if nlocal else None
            wall.append(np.zeros((0, 3)) if a is None else np.array(a[:nlocal, :3]))
        ids, frc, tag, *wall = self._gather_local([ids, frc, tag, *wall])
        net = np.zeros((self.n, 2))
        pairs, fn, fs, love, elastic, sum_fc = self._measure_pairs(ids, frc, mu, net)
        rows = np.zeros((4, self.n, 3))
        for w in range(4):
            rows[w, tag - 1] = wall[w]
        # the walls' terms go on the pairs' sums, in the order they always had
        wpairs, wfn, wfs, wall_force, elastic, sum_fc = self._measure_walls(
            rows, net, love, elastic, sum_fc)
        net[:, 1] -= self.mass * self._p["gravity"]
        vel, om, rad = self.velocity, self.omega, self.radius
        inertia = 0.5 * self.mass * rad**2
        kinetic = float(0.5 * np.sum(self.mass * np.sum(vel * vel, axis=1))
                        + 0.5 * np.sum(inertia * om * om))
        return Measurement.from_sums(
            contacts=pairs, normal_force=fn, shear_force=fs, wall_contacts=wpairs,
            wall_normal_force=wfn, wall_shear_force=wfs, wall_force=wall_force,
            love_sum=love, kinetic_energy=kinetic, elastic_energy=elastic,
            net_force_sum=float(np.sum(np.hypot(net[:, 0], net[:, 1]))),
            contact_force_sum=sum_fc, walls=self.walls, thickness=self.thickness,
            n=self.n)

    def _measure_pairs(self, ids, frc, mu, net):
        """The touching disk-disk pairs from LAMMPS's local computes (every rank's rows).

        ``ids`` (K, 2) atom IDs and ``frc`` (K, 3) normal force and shear force vector of
        each pair LAMMPS lists; adds the pairs' forces to ``net`` (N, 2).

        Returns
        -------
        pairs : (M, 2) int64
            i < j, touching (centre distance below the radius sum, as the built-in engine),
            in ascending order.
        fn, fs : (M,) float
            Normal and shear force (fs along t = (-n_y, n_x), clipped to ``mu`` fn), N.
        love : (2, 2) float
            Their sum of l (x) f, N m.
        elastic, sum_fc : float
            Their spring energy (J) and sum of |contact force| (N).
        """
        pos, rad = self.position, self.radius
        i = ids[:, 0].astype(np.int64) - 1
        j = ids[:, 1].astype(np.int64) - 1
        swap = i > j
        i, j = np.where(swap, j, i), np.where(swap, i, j)
        # the shear force vector is the force of atom patom2 on patom1; swapping i and j
        # flips both the force and the tangent, so the scalar along t is the same
        fsv = frc[:, 1:3] * np.where(swap, -1.0, 1.0)[:, None]
        d = pos[j] - pos[i]
        dist = np.hypot(d[:, 0], d[:, 1])
        touch = dist < rad[i] + rad[j]
        i, j, d, dist = i[touch], j[touch], d[touch], dist[touch]
        fn, fsv = frc[touch, 0], fsv[touch]
        order = np.lexsort((j, i))
        i, j, d, dist, fn, fsv = i[order], j[order], d[order], dist[order], fn[order], fsv[order]
        nx, ny = d[:, 0] / dist, d[:, 1] / dist
        fs = -fsv[:, 0] * ny + fsv[:, 1] * nx
        fs = np.clip(fs, -mu * fn, mu * fn)
        kn = self.pair_kn(i, j)
        ov = rad[i] + rad[j] - dist
        # force of j on i, and the Love stress's branch from i to j (compression positive)
        fxi = -fn * nx - fs * ny
        fyi = -fn * ny + fs * nx
        np.add.at(net[:, 0], i, fxi)
        np.add.at(net[:, 1], i, fyi)
        np.add.at(net[:, 0], j, -fxi)
        np.add.at(net[:, 1], j, -fyi)
        love = -np.array([[np.sum(d[:, 0] * fxi), np.sum(d[:, 0] * fyi)],
                          [np.sum(d[:, 1] * fxi), np.sum(d[:, 1] * fyi)]])
        ks = kn / self._p["kappa"]
        elastic = float(np.sum(0.5 * kn * ov * ov) + np.sum(0.5 * fs * fs / ks))
        sum_fc = float(np.sum(np.hypot(fn, fs)))
        return np.stack([i, j], axis=1).astype(np.int64), fn, fs, love, elastic, sum_fc

    def _measure_walls(self, rows, net, love, elastic, sum_fc):
        """The disk-wall contacts from the wall fixes' contact arrays.

        ``rows`` (4, N, 3): for wall w and disk i, whether it touches and the force of the
        wall on the disk (x, y). Adds the contacts' forces to ``net`` (N, 2) and their
        l (x) f to ``love`` (2, 2, N m; l from the centre to the wall), in place, and their
        spring energy and |contact force| to ``elastic`` and ``sum_fc``.

        Returns
        -------
        wpairs : (K, 2) int64
            ``(particle, wall)`` in ascending order.
        wfn, wfs : (K,) float
            Normal and shear force, N (shear clipped to the wall friction).
        wall_force : (4,) float
            Normal force on each wall, N.
        elastic, sum_fc : float
            J and N, with the walls' terms.
        """
        rad = self.radius
        kw = self.kn_wall
        ksw = kw / self._p["kappa"]
        w_rows, w_fn, w_fs = [], [], []
        wall_force = np.zeros(4)
        for w in range(4):
            a = rows[w]
            who = np.flatnonzero(a[:, 0] > 0.5)
            nwx, nwy = _WALL_NX[w], _WALL_NY[w]
            fx, fy = a[who, 1], a[who, 2]
            fnw = -(fx * nwx + fy * nwy)
            fsw = fx * (-nwy) + fy * nwx
            lim = self._p["wall_friction"] * fnw
            fsw = np.clip(fsw, -lim, lim)
            fxi = -fnw * nwx - fsw * nwy
            fyi = -fnw * nwy + fsw * nwx
            np.add.at(net[:, 0], who, fxi)
            np.add.at(net[:, 1], who, fyi)
            ovw = fnw / kw
            arm = rad[who] - ovw
            lx, ly = arm * nwx, arm * nwy
            love -= np.array([[np.sum(lx * fxi), np.sum(lx * fyi)],
                              [np.sum(ly * fxi), np.sum(ly * fyi)]])
            elastic += float(np.sum(0.5 * kw * ovw * ovw) + np.sum(0.5 * fsw * fsw / ksw))
            sum_fc += float(np.sum(np.hypot(fnw, fsw)))
            wall_force[w] = float(np.sum(fnw))
            w_rows.append(np.stack([who, np.full(who.size, w)], axis=1))
            w_fn.append(fnw)
            w_fs.append(fsw)
        wpairs = np.concatenate(w_rows).astype(np.int64)
        wfn, wfs = np.concatenate(w_fn), np.concatenate(w_fs)
        order = np.lexsort((wpairs[:, 1], wpairs[:, 0]))
        return wpairs[order], wfn[order], wfs[order], wall_force, elastic, sum_fc

    # ------------------------------------------------------------------ checkpoints
    _ARRAYS = ("radius", "mass", "walls", "wall_origin", "wall_mode", "wall_target",
               "wall_integral_steps", "wall_integral_velocity", "wall_velocity", "wall_force",
               "wall_stiffness", "wall_disp", "wall_servo_speeds",
               "types", "kn_table", "type_radius", "box")
    _SCALARS = ("step_count", "mu", "stop_height", "generation",
                "kn_max_error")

    def state_dict(self):
        """The run's state as numpy arrays: LAMMPS's restart file and the Python side.

        ``restart`` (uint8) holds the bytes of ``write_restart`` (disks, velocities, shear
        histories of the pairs and the walls, step); the rest is the servo, the walls'
        motion and the parameters. Collective: every rank calls it; the dict is complete on
        every rank. The run continues with LAMMPS's full setup after a checkpoint (as a
        resumed one does), so an uninterrupted run and a resumed one take the same steps.

        Returns
        -------
        dict of str to ndarray
            ``restart`` and the Python side's arrays and scalars; :meth:`from_state_dict`
            takes it back.
        """
        path = None
        tmp = None
        if self.rank == 0:
            tmp = tempfile.mkdtemp(prefix="mesoloop-lammps-")
            path = os.path.join(tmp, "state.restart")
        if self.n_ranks > 1:
            path = self.comm.bcast(path, root=0)
        try:
            self._cmd(f"write_restart {path}")
            data = None
            if self.rank == 0:
                with open(path, "rb") as fh:
                    data = np.frombuffer(fh.read(), np.uint8).copy()
            if self.n_ranks > 1:
                data = self.comm.bcast(data, root=0)
        finally:
            if tmp is not None:
                shutil.rmtree(tmp, ignore_errors=True)
        # write_restart redistributes the atoms: the next run starts with a full setup
        self._needs_init = True
        out = {"restart": data, "engine": np.array("lammps")}
        out.update({f"a_{k}": np.array(getattr(self, k)) for k in self._ARRAYS})
        out.update({f"s_{k}": np.array(getattr(self, k)) for k in self._SCALARS})
        out.update({f"p_{k}": np.array(v) for k, v in self._p.items()})
        return out

    @classmethod
    def from_state_dict(cls, state, comm=None):
        """The engine :meth:`state_dict` was taken from, on the ranks of ``comm``.

        Any number of ranks may resume a state written by any other number.

        Parameters
        ----------
        state : dict of str to ndarray
            A :meth:`state_dict`.
        comm : mpi4py.MPI.Comm, optional
            The ranks to run on (default ``COMM_WORLD`` where mpi4py is installed).

        Returns
        -------
        LammpsEngine
        """
        self = cls.__new__(cls)
        p = {}
        for key in state:
            if key.startswith("p_"):
                p[key[2:]] = state[key].item()
        self._p = p
        self._init_python_side()
        if "a_wall_disp" not in state and "a_wall_base" in state:
            # a checkpoint of the engine whose servo ran in Python: the walls' displacement
            # was base + (v dt) step
            state = dict(state)
            state["a_wall_disp"] = (np.asarray(state["a_wall_base"]) + np.asarray(
                state["a_wall_vdt"]) * float(state["s_step_count"]))
        if "a_wall_servo_speeds" not in state:
            # written before the law's speeds were kept: they are recomputed at the next
            # update (a resumed run is then the uninterrupted one to rounding)
            state = dict(state)
            state["a_wall_servo_speeds"] = np.zeros((2, 4))
        for k in cls._ARRAYS:
            setattr(self, k, np.array(state[f"a_{k}"]))
        for k in cls._SCALARS:
            setattr(self, k, state[f"s_{k}"].item())
        self.step_count = int(self.step_count)
        self.generation = int(self.generation) + 1
        # checkpoints of before the wall groups have no margin: 2 of the largest radii now
        self._p.setdefault("near_margin", 2.0 * float(np.max(self.radius)))
        self._open(comm)
        path = tmp = None
        if self.rank == 0:
            tmp = tempfile.mkdtemp(prefix="mesoloop-lammps-")
            path = os.path.join(tmp, "state.restart")
            with open(path, "wb") as fh:
                fh.write(np.asarray(state["restart"], np.uint8).tobytes())
        if self.n_ranks > 1:
            path = self.comm.bcast(path, root=0)
        try:
            self._cmd("atom_modify map array", f"read_restart {path}")
        finally:
            if tmp is not None:
                shutil.rmtree(tmp, ignore_errors=True)
        self._define_model()
        self._needs_init = True
        self._setup_run()
        return self

    def close(self):
        """Release the LAMMPS instance; idempotent."""
        if self._lmp is not None:
            self._lmp.close()
            self._lmp = None

    def __del__(self):
        try:
            self.close()
        except Exception:
            pass

"""The 2D DEM engine: disks in a box of four rigid walls.

Physics
-------
- PFC's linear contact model. Normal force ``Fn = kn * overlap`` (no tension). In the
  deformability mode kn = A E*/L with A = 2 r t, r = min(R1, R2), L = R1 + R2 between
  disks and r = R, L = R against a wall (so a wall contact has kn = 2 E* t whatever the
  radius); in the constant mode kn is one number for every contact. ks = kn / kappa.
- Shear force incremental: ``Fs += ks * v_s * dt`` with v_s the tangential velocity of the
  contact point, kept as a scalar in the contact frame (so it turns with the frame), limited
  to ``mu * Fn`` (Coulomb). The contact point is at the middle of the overlap, so the lever
  arms are R - overlap/2 (disk-disk) and R - overlap (disk-wall).
- Local non-viscous damping F_d = -alpha ``|F|`` sign(v) on x, y and the rotation.
- Leapfrog (PFC's centred differences). The time step is
  ``dt = safety_factor * sqrt(m_min / k_max)``: m_min the lightest disk and k_max the
  largest normal stiffness any contact can have (2 E* t, a wall contact, in the
  deformability mode). Measured on a dense packing of 10,000 disks of the paper preset
  (no damping, friction 0.5, every mode kicked with random velocities): over 20,000 steps
  the energy stays constant to 2e-4 for safety factors up to 0.9, grows by 2 % at 1.1, is
  no longer conserved at 1.3, and the run blows up at 1.6; a kicked, pressed square
  lattice (4 contacts a disk, the test suite's) keeps its energy to 2e-5 at 0.5 and 6e-5 at
  0.8 and goes unstable at 1.0. The default 0.5 keeps a factor of about two below the
  onset; factors above 0.8 are refused.

Everything that the state is made of lives in numpy arrays of a :class:`DEMSystem`, so a
checkpoint is exact and a resumed run repeats the uninterrupted one bit for bit.
"""

import math
import time

import numpy as np

from .. import _threads
from ..config import IntegrationConfig, ProtocolConfig, check_value, spec_of
from ..errors import InputError
from . import _kernels as K
from .interface import (WALL_NAMES, BlowUpError, Engine, EngineParameters, Measurement,
                        wall_settings)

__all__ = ["DEMSystem", "EngineParameters", "Measurement", "BlowUpError",
           "critical_time_step", "check_disks", "check_parameters", "WALL_NAMES",
           "PARALLEL_MIN", "MAX_SAFETY", "FIRE_MAX_DT"]

#: Largest accepted time step, in units of sqrt(m_min / k_max) (see the module notes):
#: the bound of ``integration.safety_factor``.
MAX_SAFETY = spec_of("integration.safety_factor")[0].le

#: From this many disks on, :class:`DEMSystem` may use threads by default (``"auto"``: it
#: times threads against one core and takes the faster, see :meth:`DEMSystem.run`).
PARALLEL_MIN = 2000
#: The default largest step of :meth:`DEMSystem.relax`, in units of
#: :func:`critical_time_step`: that of ``protocol.fire_max_time_step``.
FIRE_MAX_DT = ProtocolConfig.fire_max_time_step


def critical_time_step(radius, density, thickness, stiffness_mode, effective_modulus, kn):
    """sqrt(m_min / k_max): the time scale the time step is a fraction of.

    Parameters
    ----------
    radius : (N,) float
        m.
    density, thickness : float
        kg/m^3 and m.
    stiffness_mode : {"deformability", "constant"}
    effective_modulus : float
        E*, Pa (deformability mode).
    kn : float
        N/m (constant mode).

    Returns
    -------
    float
        s. In the deformability mode k_max = 2 E* t (a wall contact; disk-disk contacts
        are at most E* t).
    """
    radius = np.asarray(radius, float)
    m_min = density * math.pi * float(radius.min()) ** 2 * thickness
    k_max = 2.0 * effective_modulus * thickness if stiffness_mode == "deformability" else kn
    return math.sqrt(m_min / k_max)


def check_disks(position, radius, walls):
    """The disks and walls an engine is made with, as float arrays, or one InputError.

    Every engine takes its geometry through this one check (shapes, finiteness, positive
    radii, ordered walls, centres inside).

    Parameters
    ----------
    position : (N, 2) array_like
        Disk centres (m).
    radius : (N,) array_like
        Disk radii (m), positive.
    walls : (4,) array_like
        ``x_left, x_right, y_bottom, y_top`` (m), left below right, bottom below top.

    Returns
    -------
    position : (N, 2) float
    radius : (N,) float
    walls : (4,) float
    """
    pos = np.array(position, dtype=np.float64, order="C")
    rad = np.array(radius, dtype=np.float64)
    wl = np.array(walls, dtype=np.float64)
    if pos.ndim != 2 or pos.shape[1] != 2:
        raise InputError(f"must have shape (N, 2), got {pos.shape}", "position")
    n = pos.shape[0]
    if rad.shape != (n,):
        raise InputError(f"must have shape ({n},), got {rad.shape}", "radius")
    if n < 1:
        raise InputError("at least one disk is needed", "position")
    if not np.all(np.isfinite(pos)):
        raise InputError("has non-finite values", "position")
    if not np.all(np.isfinite(rad)) or np.any(rad <= 0):
        raise InputError("every radius must be positive and finite", "radius")
    if wl.shape != (4,) or not np.all(np.isfinite(wl)):
        raise InputError("must be 4 finite numbers x_left, x_right, y_bottom, y_top", "walls")
    if wl[1] <= wl[0] or wl[3] <= wl[2]:
        raise InputError(f"must have x_left < x_right and y_bottom < y_top, got {wl}", "walls")
    inside = ((pos[:, 0] > wl[0]) & (pos[:, 0] < wl[1])
              & (pos[:, 1] > wl[2]) & (pos[:, 1] < wl[3]))
    if not inside.all():
        first = int(np.flatnonzero(~inside)[0])
        raise InputError(f"disk {first} has its centre outside the walls", "position")
    return pos, rad, wl


def check_parameters(radius, params, source):
    """The time step and the skin of ``params`` for disks of these radii, or one InputError.

    The parameters themselves were judged by the configuration's specs when
    ``params`` was made (:class:`EngineParameters`); what depends on the disks is judged
    here. The skin, in metres, is judged in units of the smallest diameter, as the
    configuration gives it.

    Parameters
    ----------
    radius : (N,) float
        m.
    params : EngineParameters
    source : str
        Named in the messages (the engine's class).

    Returns
    -------
    dt : float
        The time step, s: ``safety_factor`` times :func:`critical_time_step`, or ``dt``.
    critical : float
        :func:`critical_time_step`, s.
    skin : float
        m (default: ``integration.skin``'s default times the smallest diameter).
    """
    p = params
    tc = critical_time_step(radius, p.density, p.thickness, p.stiffness_mode,
                            p.effective_modulus, p.kn)
    dt = p.dt
    if dt is None:
        dt = p.safety_factor * tc
    elif not (0 < dt <= MAX_SAFETY * tc):
        raise InputError(
            f"{dt:.3g} s is above {MAX_SAFETY} sqrt(m_min/k_max) = {MAX_SAFETY * tc:.3g} s, "
            "where a dense packing is unstable", "dt")
    d_min = 2.0 * float(np.min(radius))
    skin = p.skin if p.skin is not None else IntegrationConfig.skin * d_min
    check_value("integration.skin", skin / d_min,
                source=f"{source} skin (m) over the smallest diameter")
    return float(dt), tc, float(skin)


class DEMSystem(Engine):
    """Disks between four rigid walls, advanced by :meth:`run`.

    Parameters
    ----------
    position : (N, 2) array_like
        Disk centres, m.
    radius : (N,) array_like
        m, positive.
    walls : (4,) array_like
        ``x_left, x_right, y_bottom, y_top``, m; every centre must be inside.
    params : EngineParameters, optional
        The physical and numerical parameters (default: the configuration's defaults;
        ``EngineParameters.from_config(config)`` for a configuration's).
    velocity : (N, 2) array_like, optional
    omega : (N,) array_like, optional
        Initial velocities (m/s) and angular velocities (rad/s); zero by default.
    parallel : bool, optional
        Use numba's threads (True) or one core (False), fixed. Default: as
        ``params.threads`` says, its "auto" choosing by measurement from ``PARALLEL_MIN``
        disks on (:attr:`auto_threads`). Results are bitwise the same either way.
    **changes
        Fields of :class:`EngineParameters` that replace those of ``params``
        (``DEMSystem(p, r, w, friction=0.3, damping=0.0)``).

    Notes
    -----
    The walls are fixed until :meth:`set_walls` says otherwise. Wall w is moved either at a
    prescribed velocity of its coordinate or by the servo law towards a stress.

    The lists of pairs and of disks near the walls are rebuilt when a disk or a wall has
    moved far enough during :meth:`run`. Code that changes ``radius``, ``position`` or
    ``walls`` between runs must set ``needs_rebuild = True`` (as the radius growth of the
    biaxial test does): otherwise contacts may be missed, and the pair forces keep using the
    radii and stiffnesses stored per pair at the last rebuild.
    """

    name = "builtin"
    has_fire = True

    def __init__(self, position, radius, walls, params=None, *, velocity=None, omega=None,
                 parallel=None, **changes):
        prm = EngineParameters.given(params, **changes)
        pos, rad, wl = check_disks(position, radius, walls)
        n = pos.shape[0]
        dt, tc, skin = check_parameters(rad, prm, source="DEMSystem")
        self.n = n
        self.radius = rad
        self.position = pos
        self.velocity = (np.zeros((n, 2)) if velocity is None
                         else np.array(velocity, dtype=np.float64, order="C").reshape(n, 2))
        self.omega = np.zeros(n) if omega is None else np.array(omega, dtype=np.float64).reshape(n)
        self.walls = wl
        self.thickness = prm.thickness
        self.mass = prm.density * math.pi * rad**2 * prm.thickness
        self.inertia = 0.5 * self.mass * rad**2
        self.inv_mass = 1.0 / self.mass
        self.inv_inertia = 1.0 / self.inertia
        self.mode = 0 if prm.stiffness_mode == "deformability" else 1
        self.emod_t = prm.effective_modulus * prm.thickness
        self.kn_const = prm.kn
        self.kn_wall = 2.0 * self.emod_t if self.mode == 0 else self.kn_const
        self.inv_kappa = 1.0 / prm.stiffness_ratio
        self.friction = prm.friction
        self.wall_friction = prm.wall_friction
        self.damping = prm.damping
        self.gravity = prm.gravity
        self.servo_gain = prm.servo_gain
        self.servo_max_velocity = prm.servo_max_velocity
        self.critical_dt = tc
        self.dt = dt
        self.skin = skin
        self._init_walls()
        self.wall_shear = np.zeros((n, 4))
        auto = parallel is None and prm.threads == "auto"
        if parallel is None:
            parallel = {"auto": n >= PARALLEL_MIN, "yes": True, "no": False}[prm.threads]
        #: Threads allowed (with :attr:`auto_threads` False: always used).
        self.parallel = bool(parallel)
        #: Whether :meth:`run` and :meth:`relax` time threads against one core and take
        #: the faster (``threads = "auto"`` from ``PARALLEL_MIN`` disks on).
        self.auto_threads = bool(auto and self.parallel)
        self._chooser = None
        self._threaded = self.parallel
        self.fire_max_dt = prm.fire_max_time_step * tc
        self.fire_wall_mass = prm.fire_wall_mass
        # FIRE's state (step 0: not started; see _kernels.FIRE_*)
        self.fire = np.zeros(K.FIRE_SIZE)
        self.step_count = 0
        self.block_out = np.zeros(((n + K.BLOCK - 1) // K.BLOCK, K._NCOL))
        self.nb_start = np.zeros(n + 1, np.int64)
        self.nb_j = np.zeros(0, np.int64)
        self.shear = np.zeros(0)
        self.rebuild()

    # ------------------------------------------------------------------ walls
    def set_radius(self, radius):
        """Give the disks new radii (masses stay); the lists are rebuilt before the next step.

        Parameters
        ----------
        radius : (N,) array_like
            The new radii (m).
        """
        self.radius = np.array(radius, dtype=np.float64)
        self.needs_rebuild = True

    def set_walls(self, modes, targets, integral_steps=None):
        """Choose how each wall moves.

        Parameters
        ----------
        modes : sequence of 4 str
            ``"velocity"`` (the coordinate moves at ``targets[w]`` m/s; 0 = fixed) or
            ``"servo"`` (``targets[w]`` is the stress in Pa the servo law drives it to).
        targets : sequence of 4 float
        integral_steps : sequence of 4 float, optional
            Integral time, in steps, of each servo wall's PI law (0: PFC's proportional law,
            the default). The integral parts start from zero.
        """
        self.wall_mode, self.wall_target, self.wall_integral_steps = wall_settings(
            modes, targets, integral_steps)
        self.wall_integral_velocity = np.zeros(4)

    # --------------------------------------------------------- neighbour list
    def rebuild(self):
        """Rebuild the neighbour list, carrying the shear history of persisting pairs."""
        pos = self.position
        rmax = float(self.radius.max())
        cell = 2.0 * rmax + self.skin
        lo = pos.min(axis=0) - cell
        hi = pos.max(axis=0) + cell
        # cells no smaller than 'cell' (so 3 x 3 cells hold every listed pair) and no more
        # than about 4 per disk (a sparse system would otherwise get a huge grid)
        size = max(cell, math.sqrt((hi[0] - lo[0]) * (hi[1] - lo[1]) / (4.0 * self.n + 16)))
        ncx = max(1, int(math.ceil((hi[0] - lo[0]) / size)))
        ncy = max(1, int(math.ceil((hi[1] - lo[1]) / size)))
        _threads.prefer_openmp()  # loading a kernel with a threaded loop starts the threads
        nb_start, nb_j = K.build_pairs(pos, self.radius, lo[0], lo[1], size, ncx, ncy, self.skin,
                                       self._threaded)
        shear = np.empty(nb_j.shape[0])
        carry = K.carry_shear if self._threaded else K.carry_shear_serial
        carry(self.nb_start, self.nb_j, self.shear, nb_start, nb_j, shear)
        self.nb_start, self.nb_j, self.shear = nb_start, nb_j, shear
        self.nb_i, self.pair_static, self.rv_start, self.rv_k = K.pair_arrays(
            nb_start, nb_j, self.radius, self.mode, self.emod_t, self.kn_const)
        m = nb_j.shape[0]
        self.pair_force = np.zeros((4, m))
        # a disk farther than 2 skins from every wall cannot reach one before the next
        # rebuild: by then it has moved at most half a skin and each wall 1.5 skins
        self.wall_cand_start, self.wall_cand = K.wall_candidates(
            pos, self.radius, self.walls, 2.0 * self.skin, self.block_out.shape[0])
        far = np.ones(self.n, bool)
        far[self.wall_cand] = False
        self.wall_shear[far] = 0.0
        self.ref_position = pos.copy()
        self.ref_walls = self.walls.copy()
        self._allocate_work()
        self.needs_rebuild = False

    def _allocate_work(self):
        # work arrays of the kernels: no state lives in them between steps
        self._scratch = np.empty((6, self.nb_j.shape[0]))
        self._frc = np.empty((3, self.n))
        self._fire_out = np.empty((self.block_out.shape[0], 3))

    def _kernel_state(self, mu):
        """The kernels' view of the state: ``(Disks, PairList, WallSet, Params)``.

        Made afresh for every kernel call (a few microseconds, once per rebuild in a run),
        not kept: it holds the arrays themselves, and code outside may put new arrays in the
        attributes between runs (``radius``, ``position``, ...) or change a scalar (``dt``,
        ``damping``). The scalars are made floats so that the kernels' types never change.
        """
        disks = K.Disks(self.position, self.velocity, self.omega, self.radius, self.mass,
                        self.inertia, self.inv_mass, self.inv_inertia, self.ref_position,
                        self._frc, self.block_out)
        pairs = K.PairList(self.nb_start, self.nb_i, self.nb_j, self.pair_static, self.rv_start,
                           self.rv_k, self.shear, self.pair_force, self._scratch)
        walls = K.WallSet(self.walls, self.wall_velocity, self.wall_mode, self.wall_target,
                          self.wall_integral_steps, self.wall_integral_velocity, self.wall_force,
                          self.wall_stiffness, self.wall_shear, self.wall_cand_start,
                          self.wall_cand, self.ref_walls)
        prm = K.Params(float(self.kn_wall), float(self.inv_kappa), float(mu),
                       float(self.wall_friction), float(self.damping), float(self.gravity),
                       float(self.dt), float(self.thickness), float(self.servo_gain),
                       float(self.servo_max_velocity), (0.5 * float(self.skin)) ** 2,
                       1.5 * float(self.skin))
        return disks, pairs, walls, prm

    @property
    def pair_kn(self):
        """(M,) normal stiffness of each listed pair, N/m."""
        return self.pair_static[2]

    # -------------------------------------------------------------- stepping
    def run(self, n_steps, *, friction=None, stop_height=-1.0):
        """Advance up to ``n_steps`` steps, rebuilding the neighbour list when needed.

        Parameters
        ----------
        n_steps : int
        friction : float, optional
            Disk-disk friction for these steps (default: the system's).
        stop_height : float
            Stop after the step at which ``y_top - y_bottom <= stop_height`` (m).

        Returns
        -------
        steps : int
            Steps done (fewer than ``n_steps`` only when the height was reached).

        Raises
        ------
        BlowUpError
            If a disk gets a non-finite position or leaves the box; the state is then that
            of the bad step, so keep a checkpoint from before.
        """
        return self._drive(K.run_steps, (float(stop_height),), n_steps, friction)

    def _drive(self, kernel, extra, n_steps, friction):
        """Call ``kernel(*state, *extra, max_steps, parallel)`` (:func:`_kernels.run_steps`
        or :func:`_kernels.fire_steps`) until ``n_steps`` are done or it reports the
        height; rebuild the lists when it asks. Returns the steps done.

        With :attr:`auto_threads` the steps go in the windows of a
        :class:`mesoloop._threads.ThreadChooser`, each on threads or one core as it says
        (the kernels give the same numbers either way, so a window ends at any step)."""
        mu = self.friction if friction is None else float(friction)
        _threads.prefer_openmp()
        chooser = self._thread_chooser()
        done = 0
        while done < n_steps:
            want = n_steps - done
            if chooser is not None:
                self._threaded = chooser.threaded
                want = min(want, chooser.window_left)
                compiles = _threads.compile_count()
                start = time.perf_counter()
            else:
                self._threaded = self.parallel
            if self.needs_rebuild:
                self.rebuild()
            steps, status = kernel(*self._kernel_state(mu), *extra, int(want), self._threaded)
            done += steps
            self.step_count += steps
            if chooser is not None:
                chooser.record(steps, time.perf_counter() - start, self.step_count,
                               compiled=_threads.compile_count() != compiles)
            if status & K.ST_BAD:
                raise BlowUpError(self._bad_reason(), self.step_count)
            if status & K.ST_REBUILD:
                self.needs_rebuild = True
            if status & K.ST_HEIGHT:
                break
        return done

    def _thread_chooser(self):
        """The chooser of :attr:`auto_threads` (made at the first run), or None."""
        if not (self.auto_threads and self.parallel):
            return None
        if self._chooser is None:
            import numba

            if numba.get_num_threads() < 2:
                return None  # one thread: nothing to choose (an ensemble member's share)
            self._chooser = _threads.ThreadChooser()
        return self._chooser

    def thread_choices(self, earlier=None):
        """What ``threads = "auto"`` chose, and when (None where the choice is fixed).

        Parameters
        ----------
        earlier : dict, optional
            The same of the run's earlier sessions (from its checkpoint), continued.

        Returns
        -------
        dict or None
            :meth:`mesoloop._threads.ThreadChooser.summary`, with ``"setting": "auto"``.
        """
        if self._chooser is None:
            return earlier
        return {"setting": "auto", **self._chooser.summary(earlier)}

    def relax(self, n_steps, *, friction=None):
        """Up to ``n_steps`` steps of the FIRE minimiser towards mechanical equilibrium.

        The degrees of freedom are the disks' translations and the servo walls (pushed by
        their target stress times their length, held by their contacts), so the relaxed
        state has each servo wall at its stress; velocity walls keep their velocity. The
        rotations keep the run's local damping. FIRE's state (its step, which grows up to
        ``fire_max_dt``, and its mixing) carries over from one call to the next and is
        part of :meth:`state_dict`; :meth:`end_relaxation` ends it. The steps
        count in ``step_count`` like the others.

        Parameters
        ----------
        n_steps : int
        friction : float, optional
            Disk-disk friction for these steps (default: the system's).

        Returns
        -------
        steps : int

        Raises
        ------
        BlowUpError
            As :meth:`run`.

        Notes
        -----
        Bitzek et al., "Structural relaxation made simple", PRL 97, 170201 (2006), with the
        back step of FIRE 2.0 (Guenole et al., Comput. Mater. Sci. 175, 109584, 2020); the
        constants are Bitzek's (``_kernels.FIRE_*``). See :func:`_kernels.fire_steps`.
        """
        if self.fire[K.FIRE_DT] <= 0.0:
            self._start_relaxation()
        return self._drive(K.fire_steps, (self.fire, self._fire_out), n_steps, friction)

    def end_relaxation(self):
        """Leave the disks and walls at rest and FIRE's state cleared (the next
        :meth:`relax` starts afresh): the minimiser's velocities are not a motion."""
        self.fire[:] = 0.0
        self.velocity[:] = 0.0
        self.omega[:] = 0.0
        self.wall_velocity[:] = 0.0

    def _start_relaxation(self):
        w = self.walls
        lengths = np.array([w[3] - w[2]] * 2 + [w[1] - w[0]] * 2)
        wall_mass = self.fire_wall_mass * lengths / (2.0 * self.radius.mean()) * self.mass.mean()
        f = self.fire
        f[K.FIRE_DT_MAX] = self.fire_max_dt
        f[K.FIRE_DT] = min(self.dt, self.fire_max_dt)
        f[K.FIRE_ALPHA] = K.FIRE_ALPHA_START
        f[K.FIRE_NPOS] = 0.0
        f[K.FIRE_WALL_MASS:K.FIRE_WALL_MASS + 4] = wall_mass
        # FIRE's velocities are its own: it starts from rest
        self.velocity[:] = 0.0
        self.wall_velocity[:] = 0.0

    def _bad_reason(self):
        pos, w = self.position, self.walls
        finite = np.isfinite(pos).all(axis=1) & np.isfinite(self.omega)
        if not finite.all():
            i = int(np.flatnonzero(~finite)[0])
            return f"disk {i} has a non-finite position or rotation at step {self.step_count}"
        if not np.isfinite(w).all():
            return f"a wall has a non-finite position at step {self.step_count} ({w.tolist()})"
        # the kernel tested the disks against the walls of the start of the step; the walls
        # have moved since by wall_velocity * dt (far, with an extreme servo velocity cap)
        before = w - self.wall_velocity * self.dt
        for box in (w, before):
            out = ((pos[:, 0] < box[0]) | (pos[:, 0] > box[1]) | (pos[:, 1] < box[2])
                   | (pos[:, 1] > box[3]))
            if out.any():
                i = int(np.flatnonzero(out)[0])
                return (f"disk {i} left the box at step {self.step_count} (centre "
                        f"{pos[i].tolist()}, walls {w.tolist()})")
        # rounding put a disk on a wall's line: name the disk nearest to leaving
        gap = np.minimum(np.minimum(pos[:, 0] - before[0], before[1] - pos[:, 0]),
                         np.minimum(pos[:, 1] - before[2], before[3] - pos[:, 1]))
        i = int(np.argmin(gap))
        return (f"disk {i} reached a wall at step {self.step_count} (centre {pos[i].tolist()}, "
                f"walls {w.tolist()}, wall velocities {self.wall_velocity.tolist()} m/s)")

    # ------------------------------------------------------------ measuring
    def measure(self, friction=None):
        """A :class:`Measurement` of the current state (nothing is changed).

        Parameters
        ----------
        friction : float, optional
            Coulomb limit used to clip the stored shear forces (default: the system's).

        Returns
        -------
        Measurement
            Contacts, forces (N per unit thickness), wall stresses (Pa), the Love stress
            and the unbalanced-force ratio of the state.
        """
        mu = self.friction if friction is None else float(friction)
        if self.needs_rebuild:
            self.rebuild()
        pairs, fn, fs, wpairs, wfn, wfs, wall_force, love, sums = K.measure(
            *self._kernel_state(mu))
        return Measurement.from_sums(
            contacts=pairs, normal_force=fn, shear_force=fs, wall_contacts=wpairs,
            wall_normal_force=wfn, wall_shear_force=wfs, wall_force=wall_force,
            love_sum=love, kinetic_energy=sums[0], elastic_energy=sums[1],
            net_force_sum=sums[2], contact_force_sum=sums[3], walls=self.walls,
            thickness=self.thickness, n=self.n)

    # ---------------------------------------------------------- checkpoints
    _ARRAYS = ("radius", "position", "velocity", "omega", "walls", "wall_velocity", "mass",
               "inertia", "inv_mass", "inv_inertia", "wall_mode", "wall_target", "wall_force",
               "wall_integral_steps", "wall_integral_velocity",
               "wall_stiffness", "wall_shear", "nb_start", "nb_j", "shear", "nb_i", "pair_static",
               "rv_start", "rv_k", "wall_cand_start", "wall_cand",
               "pair_force", "ref_position", "ref_walls", "block_out", "fire")
    _SCALARS = ("n", "thickness", "mode", "emod_t", "kn_const", "kn_wall", "inv_kappa",
                "friction", "wall_friction", "damping", "gravity", "servo_gain",
                "servo_max_velocity", "critical_dt", "dt", "skin", "step_count",
                "needs_rebuild", "parallel", "auto_threads", "fire_max_dt", "fire_wall_mass")

    def state_dict(self):
        """Everything the future of the run depends on, as a dict of numpy arrays.

        Returns
        -------
        dict of str to ndarray
            ``a_<name>`` for the arrays (positions, velocities, shear springs, walls, ...)
            and ``s_<name>`` for the scalars (0-d arrays); :meth:`from_state_dict` takes it
            back.
        """
        out = {f"a_{k}": np.array(getattr(self, k)) for k in self._ARRAYS}
        out.update({f"s_{k}": np.array(getattr(self, k)) for k in self._SCALARS})
        return out

    @classmethod
    def from_state_dict(cls, state):
        """The system :meth:`state_dict` was taken from, exactly.

        Parameters
        ----------
        state : dict of str to ndarray
            A :meth:`state_dict` (e.g. read back from a checkpoint).

        Returns
        -------
        DEMSystem
            Its arrays copies of those in ``state``.
        """
        self = cls.__new__(cls)
        # absent from the states of versions before FIRE: a relaxation not started
        # (and before the choice of threads by measurement: the threads fixed)
        state = {"a_fire": np.zeros(K.FIRE_SIZE), "s_fire_max_dt": np.array(
            FIRE_MAX_DT * float(state["s_critical_dt"])), "s_fire_wall_mass": np.array(
            ProtocolConfig.fire_wall_mass), "s_auto_threads": np.array(False), **state}
        for k in cls._ARRAYS:
            # copies: two systems restored from one dict must not share their state
            setattr(self, k, np.array(state[f"a_{k}"], order="C"))
        for k in cls._SCALARS:
            value = state[f"s_{k}"].item()
            setattr(self, k, value)
        self.n = int(self.n)
        self.mode = int(self.mode)
        self.step_count = int(self.step_count)
        self.needs_rebuild = bool(self.needs_rebuild)
        self.parallel = bool(self.parallel)
        self.auto_threads = bool(self.auto_threads)
        self._chooser = None
        self._threaded = self.parallel
        self._allocate_work()
        return self

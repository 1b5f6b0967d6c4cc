"""What the biaxial protocol needs of a DEM engine: one small interface, two engines.

The protocol (:mod:`mesoloop.dem.biaxial`: radius growth, the isotropic servo stage to the
equilibrium criterion, biaxial loading, records, checkpoints, progress) drives an
:class:`Engine` and nothing else. Two engines implement it: the built-in numba engine
(:class:`mesoloop.dem.DEMSystem`, the default) and LAMMPS
(:class:`mesoloop.dem.lammps.LammpsEngine`, for runs that outgrow one machine). Every
engine writes the same run directory, so nothing downstream knows which one ran.

Conventions (as in the rest of :mod:`mesoloop.dem`)
---------------------------------------------------
- SI units; 2D quantities for a disk of thickness ``thickness`` (m).
- Walls are indexed 0 left (x = walls[0]), 1 right, 2 bottom (y = walls[2]), 3 top.
  ``wall_force[w]`` is the normal force the disks put on wall w (N, compression positive).
- A wall either moves at a prescribed velocity of its coordinate (mode ``"velocity"``) or
  follows the servo law towards a target stress (mode ``"servo"``), see
  :meth:`Engine.set_walls`; the law is one function that every engine applies
  (:func:`mesoloop.dem._kernels.servo_velocities`).
- An engine's parameters are one :class:`EngineParameters`, made from the configuration's
  specs; the engines differ only in how they advance the disks.
"""

import abc
import dataclasses
import math
from dataclasses import dataclass, field

import numpy as np

from ..config import SECTIONS, check_value
from ..errors import BlowUpError, InputError
from ..network.core import rattler_mask

__all__ = ["Engine", "EngineParameters", "Measurement", "BlowUpError", "WALL_NAMES",
           "wall_settings"]

WALL_NAMES = ("left", "right", "bottom", "top")


def _from_config(name):
    """A field that is the configuration's parameter ``"section.key"``: its default is the
    configuration's default and its spec judges it (nothing is stated again here)."""
    section, _, key = name.partition(".")
    return field(default=getattr(SECTIONS[section], key), metadata={"config": name})


@dataclass(frozen=True)
class EngineParameters:
    """The physical and numerical parameters of an engine, as the configuration states them.

    Every field but ``skin`` and ``dt`` is one parameter of :class:`mesoloop.config.DEMConfig`
    (named in parentheses), with its default and judged by its spec when made: a value the
    configuration refuses, an engine refuses with the same sentence. Both engines take one
    (:class:`mesoloop.dem.DEMSystem`, :class:`mesoloop.dem.lammps.LammpsEngine`); a run
    makes it with :meth:`from_config`.

    Attributes
    ----------
    density, thickness : float
        kg/m^3 and m (``sample.density``, ``sample.thickness``).
    stiffness_mode : {"deformability", "constant"}
        (``contact.stiffness_mode``).
    effective_modulus, kn, stiffness_ratio : float
        E* (Pa), the constant mode's kn (N/m), kappa = kn / ks (``contact.*``).
    friction, wall_friction : float
        Coulomb coefficients disk-disk and disk-wall (``contact.friction``,
        ``contact.wall_friction``).
    damping : float
        Local damping alpha in [0, 1) (``damping.alpha``).
    gravity : float
        m/s^2 along -y (``integration.gravity``).
    safety_factor : float
        dt = safety_factor * :func:`mesoloop.dem.critical_time_step` unless ``dt`` is given
        (``integration.safety_factor``).
    threads : {"auto", "yes", "no"}
        numba's threads for the built-in engine (``integration.threads``; "auto": from
        :data:`mesoloop.dem.engine.PARALLEL_MIN` disks on). LAMMPS runs on MPI ranks instead.
    servo_gain, servo_max_velocity : float
        The servo law's alpha_g and velocity cap, m/s (``servo.gain``, ``servo.max_velocity``).
    fire_max_time_step, fire_wall_mass : float
        The FIRE relaxation's largest step (in units of the critical time step) and the
        mass of a servo wall (in masses of the disks along it) (``protocol.*``); engines
        without FIRE ignore them.
    skin : float, optional
        Verlet skin, m. Default: ``integration.skin``'s default times the smallest diameter
        of the disks the engine is made with (the configuration gives it in units of
        ``sample.d_min``; :meth:`from_config` converts).
    dt : float, optional
        An explicit time step, s, instead of ``safety_factor``; refused above
        ``integration.safety_factor``'s bound times the critical time step.
    """

    density: float = _from_config("sample.density")
    thickness: float = _from_config("sample.thickness")
    stiffness_mode: str = _from_config("contact.stiffness_mode")
    effective_modulus: float = _from_config("contact.effective_modulus")
    kn: float = _from_config("contact.kn")
    stiffness_ratio: float = _from_config("contact.stiffness_ratio")
    friction: float = _from_config("contact.friction")
    wall_friction: float = _from_config("contact.wall_friction")
    damping: float = _from_config("damping.alpha")
    gravity: float = _from_config("integration.gravity")
    safety_factor: float = _from_config("integration.safety_factor")
    threads: str = _from_config("integration.threads")
    servo_gain: float = _from_config("servo.gain")
    servo_max_velocity: float = _from_config("servo.max_velocity")
    fire_max_time_step: float = _from_config("protocol.fire_max_time_step")
    fire_wall_mass: float = _from_config("protocol.fire_wall_mass")
    skin: float = None
    dt: float = None

    def __post_init__(self):
        for f in dataclasses.fields(self):
            name = f.metadata.get("config")
            value = getattr(self, f.name)
            if name is not None:
                # coerced to the parameter's type (an int friction becomes a float)
                value = check_value(name, value, source=f.name)
            elif value is not None:
                value = float(value)
                if not math.isfinite(value):
                    raise InputError(f"must be finite, got {value}", f.name)
            object.__setattr__(self, f.name, value)

    @classmethod
    def from_config(cls, config):
        """The engine parameters of a :class:`mesoloop.config.DEMConfig`.

        Parameters
        ----------
        config : DEMConfig

        Returns
        -------
        EngineParameters
            With the skin in metres (``integration.skin`` times ``sample.d_min``).
        """
        values = {}
        for f in dataclasses.fields(cls):
            name = f.metadata.get("config")
            if name is not None:
                section, _, key = name.partition(".")
                values[f.name] = getattr(getattr(config, section), key)
        return cls(skin=config.integration.skin * config.sample.d_min, **values)

    @classmethod
    def given(cls, params=None, **changes):
        """``params`` (default: every default) with the fields in ``changes`` replaced.

        What an engine's constructor does with its ``params`` and keyword arguments, so
        that ``DEMSystem(p, r, w, friction=0.3)`` reads as the configuration's parameter.

        Parameters
        ----------
        params : EngineParameters, optional
        **changes
            Field names and values; another name is a :class:`TypeError`, as for any
            unknown keyword argument.

        Returns
        -------
        EngineParameters
        """
        if params is None:
            params = cls()
        elif not isinstance(params, cls):
            raise InputError(f"must be an EngineParameters, got {type(params).__name__}",
                             "params")
        known = {f.name for f in dataclasses.fields(cls)}
        unknown = sorted(set(changes) - known)
        if unknown:
            raise TypeError(f"unexpected keyword argument {unknown[0]!r} (the parameters "
                            f"are those of EngineParameters: {', '.join(sorted(known))})")
        return dataclasses.replace(params, **changes) if changes else params


@dataclass
class Measurement:
    """Contacts, forces and sums of an engine at one instant.

    Attributes
    ----------
    contacts : (M, 2) int
        Touching disk-disk pairs (i < j), particle indices.
    normal_force, shear_force : (M,) float
        N. ``shear_force`` is the force of j on i along t = (-n_y, n_x), n from i to j.
    wall_contacts : (K, 2) int
        ``(particle, wall)`` with wall 0 left, 1 right, 2 bottom, 3 top.
    wall_normal_force, wall_shear_force : (K,) float
    wall_force : (4,) float
        Normal force on each wall, N.
    wall_stress : (4,) float
        Wall force over its length times the thickness, Pa (compression positive).
    love : (2, 2) float
        Love stress of the sample, Pa, compression positive: (1/A) sum_c l_c (x) f_c over
        disk-disk contacts (l centre to centre) and wall contacts (l centre to the wall),
        f the force the particle exerts on its partner; A the box area times t.
    kinetic_energy, elastic_energy : float
        J (translation and rotation; normal and shear springs).
    unbalanced_ratio : float
        Mean ``|net force|`` over the disks (contacts and gravity, no damping) over the mean
        ``|contact force|`` over all contacts; ``inf`` with no contact.
    coordination_number : float
        2 M / N (disk-disk contacts only).
    n_rattlers : int
        Disks left after removing, repeatedly, those with fewer than 2 disk-disk contacts
        (the definition of :mod:`mesoloop.network`).
    """

    contacts: np.ndarray
    normal_force: np.ndarray
    shear_force: np.ndarray
    wall_contacts: np.ndarray
    wall_normal_force: np.ndarray
    wall_shear_force: np.ndarray
    wall_force: np.ndarray
    wall_stress: np.ndarray
    love: np.ndarray
    kinetic_energy: float
    elastic_energy: float
    unbalanced_ratio: float
    coordination_number: float
    n_rattlers: int

    @classmethod
    def from_sums(cls, *, contacts, normal_force, shear_force, wall_contacts,
                  wall_normal_force, wall_shear_force, wall_force, love_sum, kinetic_energy,
                  elastic_energy, net_force_sum, contact_force_sum, walls, thickness, n):
        """The measurement of an engine from what it summed over its disks and contacts.

        Every engine gathers the contacts and these sums its own way; what follows from
        them (stresses, the unbalanced ratio, the coordination number, the rattlers) is
        formed here, once.

        Parameters
        ----------
        contacts, normal_force, shear_force, wall_contacts, wall_normal_force, \
wall_shear_force, wall_force
            As the attributes (disk-disk pairs i < j in ascending order, wall contacts by
            particle then wall).
        love_sum : (2, 2) float
            N m: sum over all contacts of l (x) f (as the attribute ``love``, before the
            division by the area and the symmetrisation).
        kinetic_energy, elastic_energy : float
            J.
        net_force_sum : float
            N: sum over the disks of ``|net force|`` (contacts and gravity, no damping).
        contact_force_sum : float
            N: sum over all contacts, disk-disk and wall, of ``|contact force|``.
        walls : (4,) float
            Wall coordinates, m (the box for the stresses).
        thickness : float
            m.
        n : int
            Number of disks.

        Returns
        -------
        Measurement
        """
        width, height = walls[1] - walls[0], walls[3] - walls[2]
        lengths = np.array([height, height, width, width]) * thickness
        love = love_sum / (width * height * thickness)
        love = 0.5 * (love + love.T)
        n_contacts = contacts.shape[0] + wall_contacts.shape[0]
        ratio = ((net_force_sum / n) / (contact_force_sum / n_contacts)
                 if n_contacts > 0 and contact_force_sum > 0 else math.inf)
        return cls(
            contacts=contacts, normal_force=normal_force, shear_force=shear_force,
            wall_contacts=wall_contacts, wall_normal_force=wall_normal_force,
            wall_shear_force=wall_shear_force, wall_force=wall_force,
            wall_stress=wall_force / lengths, love=love,
            kinetic_energy=float(kinetic_energy), elastic_energy=float(elastic_energy),
            unbalanced_ratio=float(ratio), coordination_number=2.0 * contacts.shape[0] / n,
            n_rattlers=int(rattler_mask(contacts, n).sum()))


def wall_settings(modes, targets, integral_steps=None):
    """The arguments of :meth:`Engine.set_walls` as arrays, or one InputError.

    Parameters
    ----------
    modes : sequence of 4 str
        ``"velocity"`` or ``"servo"``, walls left, right, bottom, top.
    targets : sequence of 4 float
        m/s along the coordinate (velocity) or Pa (servo).
    integral_steps : sequence of 4 float, optional
        Integral time of each servo wall's PI law, in steps, not negative (default 0).

    Returns
    -------
    mode : (4,) int64
        0 velocity, 1 servo.
    target : (4,) float
    integral_steps : (4,) float
    """
    if len(modes) != 4 or len(targets) != 4:
        raise InputError("need 4 modes and 4 targets (left, right, bottom, top)", "set_walls")
    for m in modes:
        if m not in ("velocity", "servo"):
            raise InputError(f"wall mode must be 'velocity' or 'servo', got {m!r}", "set_walls")
    steps = np.zeros(4) if integral_steps is None else np.array(integral_steps, np.float64)
    if steps.shape != (4,) or np.any(steps < 0) or not np.all(np.isfinite(steps)):
        raise InputError("need 4 non-negative integral times (steps)", "set_walls")
    mode = np.array([0 if m == "velocity" else 1 for m in modes], np.int64)
    return mode, np.array(targets, dtype=np.float64), steps


class Engine(abc.ABC):
    """Disks between four rigid walls, advanced in chunks of steps by the protocol.

    Every engine has the attributes below.

    Attributes
    ----------
    name : str
        ``"builtin"`` or ``"lammps"`` (recorded in checkpoints and the run's files).
    n : int
        Number of disks.
    dt : float
        Time step, s.
    thickness : float
        m.
    step_count : int
        Steps done since the engine was made (restored with the state).
    position, velocity : (N, 2) float
        m, m/s (arrays; an engine may hand out copies).
    omega, radius : (N,) float
        rad/s counter-clockwise, m.
    walls, wall_velocity, wall_force : (4,) float
        Wall coordinates (m), their velocities (m/s along the coordinate) and the normal
        force on each (N) at the end of the last step.
    """

    name = "abstract"
    #: Whether the engine has :meth:`relax` (the FIRE minimiser of the isotropic stage).
    has_fire = False

    @classmethod
    def writes_files(cls):
        """Whether this process writes the run's files (False on all MPI ranks but 0)."""
        return True

    def _init_walls(self):
        """The walls' state an engine starts with: fixed (velocity 0), no servo, no force."""
        self.wall_mode = np.zeros(4, np.int64)
        self.wall_target = np.zeros(4)
        self.wall_integral_steps = np.zeros(4)
        self.wall_integral_velocity = np.zeros(4)
        self.wall_velocity = np.zeros(4)
        self.wall_force = np.zeros(4)
        self.wall_stiffness = np.zeros(4)

    @property
    def time(self):
        """Simulated time, s (steps times dt)."""
        return self.step_count * self.dt

    @abc.abstractmethod
    def set_radius(self, radius):
        """Give the disks new radii (the radius growth of the isotropic stage); masses stay.

        Parameters
        ----------
        radius : (N,) array_like
            The new radii (m).
        """

    @abc.abstractmethod
    def set_walls(self, modes, targets, integral_steps=None):
        """Choose how each wall moves.

        Parameters
        ----------
        modes : sequence of 4 str
            ``"velocity"`` (the coordinate moves at ``targets[w]`` m/s; 0 = fixed) or
            ``"servo"`` (``targets[w]`` is the stress in Pa the servo law drives it to:
            inward speed G (sigma_target - sigma_measured), G = gain L t / (sum kn dt),
            capped at the servo's maximum velocity).
        targets : sequence of 4 float
        integral_steps : sequence of 4 float, optional
            Integral time, in steps, of each servo wall's PI law (0: proportional only).
        """

    @abc.abstractmethod
    def run(self, n_steps, *, friction=None, stop_height=-1.0):
        """Advance up to ``n_steps`` steps with disk-disk friction ``friction``.

        Stops after the step at which ``walls[3] - walls[2] <= stop_height``.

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

        Raises
        ------
        BlowUpError
            Naming the step and the disk, when a disk gets a non-finite position or
            leaves the box.
        """

    def relax(self, n_steps, *, friction=None):
        """Up to ``n_steps`` steps of the FIRE minimiser, the servo walls among its degrees
        of freedom (engines with ``has_fire``).

        Parameters
        ----------
        n_steps : int
            Most steps to do.
        friction : float, optional
            Disk-disk Coulomb coefficient (default: the engine's).

        Returns
        -------
        int
            The steps done.
        """
        raise NotImplementedError(f"the {self.name} engine has no FIRE relaxation")

    def end_relaxation(self):
        """End a FIRE relaxation: disks and walls at rest (engines with ``has_fire``)."""
        raise NotImplementedError(f"the {self.name} engine has no FIRE relaxation")

    @abc.abstractmethod
    def measure(self, friction=None):
        """A :class:`Measurement` of the current state (nothing is changed).

        Parameters
        ----------
        friction : float, optional
            Coulomb limit used to clip the stored shear forces (default: the engine's).

        Returns
        -------
        Measurement
        """

    @abc.abstractmethod
    def state_dict(self):
        """Everything the future of the run depends on, as a dict of numpy arrays.

        Returns
        -------
        dict of str to ndarray
            What :meth:`from_state_dict` takes back (a checkpoint holds it).
        """

    @classmethod
    @abc.abstractmethod
    def from_state_dict(cls, state):
        """The engine :meth:`state_dict` was taken from.

        Parameters
        ----------
        state : dict of str to ndarray
            A :meth:`state_dict`.

        Returns
        -------
        Engine
        """

    def agree(self, value):
        """``value`` as rank 0 has it, on every rank (a broadcast; the identity here).

        The protocol's decisions that do not come from the simulated state (the clock of
        the periodic checkpoint, a signal that reached one process) must be the same on
        every MPI rank, since what follows (a checkpoint, a stop) is collective.

        Parameters
        ----------
        value : object
            Picklable; rank 0's is kept.

        Returns
        -------
        object
            Rank 0's ``value``.
        """
        return value

    def close(self):
        """Release what the engine holds outside Python (a LAMMPS instance); idempotent."""

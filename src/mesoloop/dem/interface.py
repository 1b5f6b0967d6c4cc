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
  :meth:`Engine.set_walls`.
"""

import abc
from dataclasses import dataclass

import numpy as np

from ..errors import BlowUpError

__all__ = ["Engine", "Measurement", "BlowUpError", "WALL_NAMES"]

WALL_NAMES = ("left", "right", "bottom", "top")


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
        Mean |net force| over the disks (contacts and gravity, no damping) over the mean
        |contact force| over all contacts; ``inf`` with no contact.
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


class Engine(abc.ABC):
    """Disks between four rigid walls, advanced in chunks of steps by the protocol.

    Attributes every engine has
    ---------------------------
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

    @property
    def time(self):
        """Simulated time, s (steps times dt)."""
        return self.step_count * self.dt

    @abc.abstractmethod
    def set_radius(self, radius):
        """Give the disks new radii (the radius growth of the isotropic stage); masses stay."""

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

        Stops after the step at which ``walls[3] - walls[2] <= stop_height``. Returns the
        number of steps done. Raises :class:`BlowUpError` naming the step and the disk
        when a disk gets a non-finite position or leaves the box.
        """

    def relax(self, n_steps, *, friction=None):
        """Up to ``n_steps`` steps of the FIRE minimiser, the servo walls among its degrees
        of freedom (engines with ``has_fire``); returns the steps done."""
        raise NotImplementedError(f"the {self.name} engine has no FIRE relaxation")

    def end_relaxation(self):
        """End a FIRE relaxation: disks and walls at rest (engines with ``has_fire``)."""
        raise NotImplementedError(f"the {self.name} engine has no FIRE relaxation")

    @abc.abstractmethod
    def measure(self, friction=None):
        """A :class:`Measurement` of the current state (nothing is changed)."""

    @abc.abstractmethod
    def state_dict(self):
        """Everything the future of the run depends on, as a dict of numpy arrays."""

    @classmethod
    @abc.abstractmethod
    def from_state_dict(cls, state):
        """The engine :meth:`state_dict` was taken from."""

    def agree(self, value):
        """``value`` as rank 0 has it, on every rank (a broadcast; the identity here).

        The protocol's decisions that do not come from the simulated state (the clock of
        the periodic checkpoint, a signal that reached one process) must be the same on
        every MPI rank, since what follows (a checkpoint, a stop) is collective.
        """
        return value

    def close(self):
        """Release what the engine holds outside Python (a LAMMPS instance); idempotent."""

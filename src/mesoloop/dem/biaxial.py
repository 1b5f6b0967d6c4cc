"""The biaxial compression test of the paper's Section 3.1, writing a run directory.

This module is the protocol: the stage machine, the records, the checkpoints and the
progress bar. It drives an :class:`~mesoloop.dem.interface.Engine` (the built-in numba
engine or LAMMPS, see :func:`make_engine`) and knows nothing else of how disks move.

Stages
------
1. **isotropic**: the radii of the random loose sample grow between fixed walls, then the
   four walls, each under the servo law towards sigma0, compress it with the disk-disk
   friction ``contact.prep_friction`` (``protocol.isotropic_relaxation = "damped"``), or
   FIRE relaxes disks and walls together (``"fire"``, :meth:`DEMSystem.relax
   <mesoloop.dem.engine.DEMSystem.relax>`), until the mean unbalanced force over the mean
   contact force is below ``protocol.equilibrium_ratio`` and every wall stress is within
   ``protocol.stress_tolerance`` of sigma0 (checked every ``protocol.check_interval``
   steps). A run started from a given packing (``start_from``) skips the radius growth
   and only confirms this equilibrium.
2. **biaxial**: friction ``contact.friction``; the top wall moves down at
   ``protocol.loading_velocity``, the bottom wall up at ``protocol.bottom_velocity`` (0:
   fixed), the side walls servo at sigma0, until ``protocol.max_axial_strain``.

Measures (the history columns, :data:`mesoloop.rundir.HISTORY_COLUMNS`)
-----------------------------------------------------------------------
With H0, W0 the box at the end of the isotropic stage and H, W the current box:
axial strain (H0 - H)/H0 (compression positive); volumetric strain (W H - W0 H0)/(W0 H0)
(dilation positive); sigma1 the top wall's stress, sigma1_bottom the bottom wall's,
sigma3 the mean of the side walls', q = sigma1 - sigma3; love_* the sample-average (Love)
stress; coordination number and rattlers over disk-disk contacts.

Run directory
-------------
``config.toml``, ``history.csv``, ``snapshots/NNNNN.npz`` and ``snapshots/index.csv``,
``checkpoint/state.npz`` (names in :mod:`mesoloop.rundir`); every file is written
atomically, checkpoints flushed to the disk. The run holds the directory's lock
(:class:`mesoloop.rundir.RunLock`) while it runs. A checkpoint is written at the start,
every ``records.checkpoint_every_s`` seconds, at the end of each stage, at ``max_steps``
and on SIGINT/SIGTERM; :func:`run_biaxial` with ``resume=True`` carries on from it and
repeats the history of a run that was never stopped, bit for bit.
"""

import contextlib
import json
import math
import os
import signal
import threading
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd

from .. import _io, rundir
from .._progress import progress_bar
from ..config import DEMConfig, load_config, replace_values, save_config, to_toml, validate
from ..errors import InputError
from ..rundir import HISTORY_COLUMNS, HISTORY_INT_COLUMNS, STAGES
from .interface import BlowUpError, EngineParameters
from .sample import make_sample

__all__ = ["HISTORY_COLUMNS", "ENGINES", "BiaxialResult", "run_biaxial", "record_strains",
           "make_engine", "system_from_config", "run_engine"]

#: The engines by name: the class is imported when an engine is made.
ENGINES = ("builtin", "lammps")
_GROW_EVERY = 100  # steps between two radius updates of the growth
_CHUNK = 1000  # steps between two looks at signals, the clock and the progress bar


@dataclass
class BiaxialResult:
    """What :func:`run_biaxial` did.

    Attributes
    ----------
    run_dir : pathlib.Path
    status : str
        ``"finished"``, ``"interrupted"`` (a signal; checkpoint written) or ``"max_steps"``.
    steps : int
        Steps done in total (both stages, earlier sessions included).
    history : pandas.DataFrame
        The rows of ``history.csv``.
    wall_time : float
        Seconds spent in this call.
    signal : int or None
        The signal that interrupted the run (``signal.SIGINT`` or ``signal.SIGTERM``).
    engine : str
        The engine that ran.
    writes : bool
        Whether this process wrote the run's files (False on MPI ranks other than 0).
    """

    run_dir: Path
    status: str
    steps: int
    history: pd.DataFrame
    wall_time: float
    signal: int = None
    engine: str = "builtin"
    writes: bool = True


def record_strains(config):
    """Axial strains of the history rows and of the snapshots.

    Parameters
    ----------
    config : DEMConfig
        Its ``records`` intervals and ``protocol.max_axial_strain``.

    Returns
    -------
    history, snapshots : list of float
        Both start at 0 (the end of the isotropic stage) and end at the maximum strain.
    """
    r, emax = config.records, config.protocol.max_axial_strain

    def grid(step, lo, hi):
        k0 = math.ceil(lo / step - 1e-9)
        k1 = math.floor(hi / step + 1e-9)
        return [round(k * step, 12) for k in range(k0, k1 + 1)]

    hist = sorted(set(grid(r.history_every, 0.0, emax)) | {0.0, round(emax, 12)})
    fine_end = min(r.snapshot_fine_until, emax)
    snaps = set(grid(r.snapshot_every_fine, 0.0, fine_end))
    snaps |= set(grid(r.snapshot_every_coarse, fine_end, emax))
    snaps |= {0.0, round(emax, 12)}
    return hist, sorted(snaps)


def _engine_class(name):
    if name == "builtin":
        from .engine import DEMSystem

        return DEMSystem
    if name == "lammps":
        from .lammps import LammpsEngine

        return LammpsEngine
    raise InputError(f"unknown engine {name!r} (known: {', '.join(ENGINES)})", "engine")


def run_engine(engine=None, run_dir=None, resume=False):
    """The engine a run goes on with: the one named; else, resuming, the one that wrote the
    run's checkpoint; else the built-in one.

    Parameters
    ----------
    engine : {"builtin", "lammps"}, optional
    run_dir : path, optional
    resume : bool

    Returns
    -------
    str
        Where the checkpoint cannot be read, "builtin": the resume itself then says what
        is wrong with it.
    """
    if engine is not None:
        return engine
    if resume and run_dir is not None:
        import zipfile

        try:
            with np.load(Path(run_dir) / rundir.CHECKPOINT) as z:
                return str(z["d_engine"])
        except (OSError, KeyError, ValueError, EOFError, zipfile.BadZipFile):
            pass
    return "builtin"


def make_engine(config, position, radius, walls, engine="builtin", **options):
    """An engine with the disks and walls given and the parameters of ``config``.

    Parameters
    ----------
    config : DEMConfig
    position : (N, 2) float
    radius : (N,) float
        The radii that set the masses and the time step, m.
    walls : (4,) float
    engine : {"builtin", "lammps"}
    **options
        Passed on to the engine's class (e.g. ``servo_every`` for LAMMPS).

    Returns
    -------
    Engine
        :class:`mesoloop.dem.DEMSystem` or :class:`mesoloop.dem.lammps.LammpsEngine`.
    """
    return _engine_class(engine)(position, radius, walls, EngineParameters.from_config(config),
                                  **options)


def system_from_config(config, engine="builtin", **options):
    """A fresh engine with the random sample of ``config`` (walls fixed).

    The placement is shrunk to ``protocol.growth_packing_fraction`` (positions and radii
    scaled alike, so nothing overlaps); the masses and the time step are those of the full
    radii.

    Parameters
    ----------
    config : DEMConfig
        The sample (``sample.*``) and the growth's start (``protocol``).
    engine : {"builtin", "lammps"}, optional
    **options
        Passed on to the engine's class (as :func:`make_engine`).

    Returns
    -------
    system : Engine
        With the shrunk radii.
    final_radius : (N,) float
        The radii the growth ends with, m.
    """
    s = config.sample
    pos, rad, walls = make_sample(s.n_particles, s.d_min, s.d_max, aspect_ratio=s.aspect_ratio,
                                  packing_fraction=s.initial_packing_fraction, seed=s.seed)
    scale = math.sqrt(s.initial_packing_fraction / config.protocol.growth_packing_fraction)
    system = make_engine(config, pos * scale, rad, walls * scale, engine, **options)
    system.set_radius(rad * scale)
    return system, rad


#: Memory the built-in engine needs per disk (positions, velocities, forces, neighbour and
#: contact lists with their history): about 825 bytes measured at 100,000 disks (peak
#: resident size less that of the process before), rounded up.
BYTES_PER_DISK = 1024


def _available_memory():
    """Bytes of memory this machine has available now (None where it cannot tell)."""
    try:
        with open("/proc/meminfo", encoding="ascii") as fh:
            for line in fh:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except (OSError, ValueError, IndexError):
        pass
    try:
        return os.sysconf("SC_AVPHYS_PAGES") * os.sysconf("SC_PAGE_SIZE")
    except (ValueError, OSError, AttributeError):
        return None


def check_memory(n_particles, source="sample.n_particles"):
    """Refuse a run whose disks would not fit in the memory available (before any work).

    The estimate is :data:`BYTES_PER_DISK` per disk; a run that needs more than the
    machine has available now would end in a memory error (or in swapping) after a
    long placement.
    """
    need = int(n_particles) * BYTES_PER_DISK
    have = _available_memory()
    if have is not None and need > have:
        raise InputError(f"{int(n_particles):,} disks need about {need / 1e9:.3g} GB of memory "
                         f"(about {BYTES_PER_DISK} bytes per disk), more than the "
                         f"{have / 1e9:.3g} GB available here", source)


def _read_packing(path):
    """Positions, radii and walls of a snapshot to start the biaxial stage from."""
    arrays = rundir.read_snapshot_arrays(path)
    if "walls" not in arrays:
        raise InputError("has no walls: a packing to load needs x_left, x_right, y_bottom, "
                         "y_top", path)
    pos = np.asarray(arrays["position"], np.float64)
    rad = np.asarray(arrays["radius"], np.float64)
    walls = np.asarray(arrays["walls"], np.float64)
    _check_packing(pos, rad, walls, path)
    return pos, rad, walls


def _check_packing(pos, rad, walls, path):
    """Refuse a packing that no run can start from, naming the file (one sentence)."""
    from scipy.spatial import cKDTree

    if len(rad) < 2:
        raise InputError(f"holds {len(rad)} disk(s): a packing needs at least 2", path)
    if not (np.isfinite(pos).all() and np.isfinite(rad).all() and np.isfinite(walls).all()):
        raise InputError("holds a coordinate, radius or wall that is not a finite number",
                         path)
    if (rad <= 0).any():
        k = int(np.flatnonzero(rad <= 0)[0])
        raise InputError(f"disk {k} has radius {rad[k]:g}; radii must be positive", path)
    width, height = walls[1] - walls[0], walls[3] - walls[2]
    if not (width > 0 and height > 0):
        raise InputError(f"its walls (x {walls[0]:g} to {walls[1]:g}, y {walls[2]:g} to "
                         f"{walls[3]:g}) enclose no box", path)
    k = int(np.argmax(rad))
    if 2 * rad[k] >= min(width, height):
        raise InputError(f"disk {k} (diameter {2 * rad[k]:.4g} m) is larger than its box "
                         f"({width:.4g} x {height:.4g} m)", path)
    outside = ((pos[:, 0] < walls[0]) | (pos[:, 0] > walls[1]) | (pos[:, 1] < walls[2])
               | (pos[:, 1] > walls[3]))
    if outside.any():
        k = int(np.flatnonzero(outside)[0])
        raise InputError(f"disk {k} (centre {pos[k, 0]:.6g}, {pos[k, 1]:.6g}) lies outside "
                         f"its walls (x {walls[0]:.6g} to {walls[1]:.6g}, y {walls[2]:.6g} to "
                         f"{walls[3]:.6g})", path)
    # coincident centres (as the network refuses them): no contact normal between them,
    # and a blow-up at the first step
    pairs = cKDTree(pos).query_pairs(2e-6 * rad.max(), output_type="ndarray")
    if len(pairs):
        gap = np.hypot(*(pos[pairs[:, 0]] - pos[pairs[:, 1]]).T)
        hit = pairs[gap < 1e-6 * (rad[pairs[:, 0]] + rad[pairs[:, 1]])]
        if len(hit):
            i, j = (int(v) for v in hit[np.lexsort(hit.T[::-1])][0])
            d = float(np.hypot(*(pos[i] - pos[j])))
            raise InputError(f"disks {i} and {j} have centres {d:.3g} m apart (radii "
                             f"{rad[i]:.4g} and {rad[j]:.4g} m): coincident disks cannot "
                             "start a run", path)


class _Driver:
    """The stage machine around an engine, with its records (checkpointed)."""

    def __init__(self, config, run_dir, engine_name, writes=True):
        self.config = config
        self.run_dir = Path(run_dir)
        self.engine_name = engine_name
        self.writes = writes  # False on the MPI ranks other than 0
        self.hist_strains, self.snap_strains = record_strains(config)
        self.events = sorted(set(self.hist_strains) | set(self.snap_strains))
        self.system = None
        self.stage = 0
        self.next_event = 0
        self.h0 = self.w0 = 0.0
        self.rows = []
        self.snapshots = []
        self.final_radius = None
        self.scale = 1.0
        self.checkpoint_step = 0
        # steps and wall-clock seconds of each of rundir.DEM_PHASES, all sessions together
        self.phase_steps = np.zeros(3, np.int64)
        self.phase_wall = np.zeros(3)
        # what threads = "auto" chose in the earlier sessions (DEMSystem.thread_choices)
        self.threads_before = None
        # the MPI ranks of the earlier sessions that ran steps (LAMMPS), and whether this
        # session ran any
        self.ranks_before = []
        self.ran = False
        # the isotropic stage's relaxation after the growth (resolved: never "auto" here)
        self.fire = config.protocol.isotropic_relaxation == "fire"

    def grow(self):
        """Set the radii of the growth at the current step (a no-op once it is over)."""
        p = self.config.protocol
        sysm = self.system
        k = sysm.step_count
        if k > p.growth_steps or self.scale == 1.0:
            return
        if k % _GROW_EVERY and k != p.growth_steps:
            return  # radii change on a fixed grid of steps, whatever the chunks were
        f = 1.0
        if p.growth_steps:
            f = self.scale + (1.0 - self.scale) * min(1.0, k / p.growth_steps)
        sysm.set_radius(self.final_radius * f)
        if k >= p.growth_steps:
            s0 = p.confining_stress
            sysm.set_walls(["servo"] * 4, [s0] * 4)

    # ------------------------------------------------------------- state
    def checkpoint(self):
        st = self.system.state_dict()
        rows = np.array([[r[c] for c in HISTORY_COLUMNS if c != "stage"] for r in self.rows],
                        dtype=np.float64).reshape(len(self.rows), len(HISTORY_COLUMNS) - 1)
        st.update(
            d_stage=np.array(self.stage), d_next_event=np.array(self.next_event),
            d_h0=np.array(self.h0), d_w0=np.array(self.w0), d_rows=rows,
            d_row_stage=np.array([STAGES.index(r["stage"]) for r in self.rows], np.int64),
            d_snapshots=np.array(self.snapshots, dtype=np.float64).reshape(-1, 6),
            d_final_radius=self.final_radius, d_scale=np.array(self.scale),
            d_engine=np.array(self.engine_name),
            d_phase_steps=self.phase_steps.copy(), d_phase_wall=self.phase_wall.copy(),
            d_config=np.frombuffer(to_toml(self.config).encode(), np.uint8))
        threads = self.thread_choices()
        if threads is not None:
            st["d_threads"] = np.frombuffer(json.dumps(threads).encode(), np.uint8)
        ranks = self.ranks_record()
        if ranks is not None:
            st["d_ranks"] = np.array(ranks, np.int64)
        if self.writes:
            _io.write_npz(self.run_dir / rundir.CHECKPOINT, st, durable=True)
        self.checkpoint_step = self.system.step_count

    def restore(self, st):
        """Carry on from the checkpoint arrays ``st`` (see :func:`_read_checkpoint`)."""
        path = self.run_dir / rundir.CHECKPOINT
        try:
            self._restore(st)
        except KeyError as exc:
            raise InputError(f"the checkpoint lacks {exc}: it was written by another version "
                             "of mesoloop", path) from None
        self.checkpoint_step = self.system.step_count

    def _restore(self, st):
        name = str(st["d_engine"])
        if name != self.engine_name:
            raise InputError(f"the checkpoint was written by the {name!r} engine, not "
                             f"{self.engine_name!r}; resume with --engine {name} (or "
                             "without --engine)",
                             self.run_dir / rundir.CHECKPOINT)
        self.system = _engine_class(name).from_state_dict(st)
        self.stage = int(st["d_stage"])
        self.next_event = int(st["d_next_event"])
        self.h0 = float(st["d_h0"])
        self.w0 = float(st["d_w0"])
        cols = [c for c in HISTORY_COLUMNS if c != "stage"]
        self.rows = []
        for values, code in zip(st["d_rows"], st["d_row_stage"]):
            row = dict(zip(cols, values.tolist()))
            for c in HISTORY_INT_COLUMNS:
                row[c] = int(row[c])
            row["stage"] = STAGES[int(code)]
            self.rows.append(row)
        self.snapshots = [list(r) for r in st["d_snapshots"].tolist()]
        self.final_radius = st["d_final_radius"]
        self.scale = float(st["d_scale"])
        # absent from the checkpoints of earlier versions: their earlier sessions go untimed
        if "d_phase_steps" in st:
            self.phase_steps = np.array(st["d_phase_steps"], np.int64)
            self.phase_wall = np.array(st["d_phase_wall"], np.float64)
        if "d_ranks" in st:
            self.ranks_before = [int(r) for r in st["d_ranks"]]
        if "d_threads" in st:
            self.threads_before = json.loads(np.asarray(st["d_threads"]).tobytes().decode())

    def phase(self):
        """The index in ``rundir.DEM_PHASES`` of what the next steps do."""
        p = self.config.protocol
        if self.stage >= 1:
            return 2
        growing = self.scale != 1.0 and self.system.step_count < p.growth_steps
        return 0 if growing else 1

    def thread_choices(self):
        """What the engine's ``threads = "auto"`` chose over all sessions, or None."""
        choices = getattr(self.system, "thread_choices", None)
        return self.threads_before if choices is None else choices(self.threads_before)

    def ranks_record(self):
        """The MPI ranks of each session that ran steps, in order, a repeat counted once
        (``[2]``, ``[1, 2, 1]``); None for an engine without ranks."""
        n = getattr(self.system, "n_ranks", None)
        if n is None:
            return None
        ranks = list(self.ranks_before)
        if self.ran and (not ranks or ranks[-1] != int(n)):
            ranks.append(int(n))
        return ranks

    def write_meta(self, status):
        """``simulation.json``: the status, the steps and seconds of each stage, and what
        ``threads = "auto"`` chose (threads or one core) and when, where it chose."""
        if not self.writes:
            return
        phases = rundir.DEM_PHASES
        threads = self.thread_choices()
        ranks = self.ranks_record()
        _io.write_json(self.run_dir / rundir.SIMULATION_META, {
            "status": status, "engine": self.engine_name,
            "isotropic_relaxation": self.config.protocol.isotropic_relaxation,
            "steps": {**dict(zip(phases, self.phase_steps.tolist())),
                      "total": int(self.system.step_count)},
            "wall_time_s": {**dict(zip(phases, self.phase_wall.round(3).tolist())),
                            "total": round(float(self.phase_wall.sum()), 3)},
            **({} if threads is None else {"threads": threads}),
            **({} if ranks is None else {"ranks": ranks}),
            "provenance": _io.provenance(engine=self.engine_name)}, durable=True)

    # ----------------------------------------------------------- records
    def strains(self):
        w = self.system.walls
        height, width = w[3] - w[2], w[1] - w[0]
        if self.stage == 0:
            return 0.0, 0.0
        a0 = self.w0 * self.h0
        return (self.h0 - height) / self.h0, (width * height - a0) / a0

    def record(self, stage_name, history, snapshot, me):
        sysm = self.system
        ea, ev = self.strains()
        ws = me.wall_stress
        sigma1, sigma3 = ws[3], 0.5 * (ws[0] + ws[1])
        q = sigma1 - sigma3
        if history:
            from .. import fabric

            phi = fabric.area_fraction(sysm.radius, sysm.walls)
            self.rows.append({
                "time": sysm.time, "step": sysm.step_count, "axial_strain": ea,
                "volumetric_strain": ev, "sigma1": sigma1, "sigma3": sigma3, "q": q,
                "coordination_number": me.coordination_number,
                "n_contacts": int(me.contacts.shape[0]), "n_rattlers": me.n_rattlers,
                "stage": stage_name, "sigma1_bottom": ws[2], "love_xx": me.love[0, 0],
                "love_yy": me.love[1, 1], "love_xy": me.love[0, 1],
                "unbalanced_ratio": me.unbalanced_ratio,
                # what the field reports beside the paper's curves, from what every engine
                # measures, so that both engines write them
                "sin_phi_walls": fabric.mobilised_friction((sigma1, sigma3)),
                "sin_phi_love": fabric.mobilised_friction(me.love),
                "area_fraction": phi, "void_ratio": (1.0 - phi) / phi,
                "mechanical_coordination_number": fabric.mechanical_coordination_number(
                    me.contacts, sysm.n),
                **fabric.fabric_measures(sysm.position, me.contacts, me.normal_force),
                "kinetic_energy": me.kinetic_energy,
            })
            if self.writes:
                _io.write_csv(self.run_dir / rundir.HISTORY, self.history_frame())
        if snapshot:
            index = len(self.snapshots)
            if self.writes:
                rundir.write_snapshot(rundir.snapshot_path(self.run_dir, index), dict(
                    position=sysm.position, radius=sysm.radius, contacts=me.contacts,
                    normal_force=me.normal_force, shear_force=me.shear_force,
                    walls=np.array(sysm.walls, dtype=np.float64),
                    axial_strain=np.float64(ea), volumetric_strain=np.float64(ev),
                    q=np.float64(q), wall_contacts=me.wall_contacts,
                    wall_normal_force=me.wall_normal_force,
                    wall_shear_force=me.wall_shear_force, velocity=sysm.velocity,
                    omega=sysm.omega, step=np.int64(sysm.step_count),
                    time=np.float64(sysm.time), sigma1=np.float64(sigma1),
                    sigma3=np.float64(sigma3), sigma1_bottom=np.float64(ws[2])))
            self.snapshots.append([index, sysm.step_count, sysm.time, ea, ev, q])
            if self.writes:
                _io.write_csv(self.run_dir / rundir.SNAPSHOT_INDEX, self.snapshot_frame())

    def history_frame(self):
        frame = pd.DataFrame(self.rows, columns=list(HISTORY_COLUMNS))
        return frame.astype({c: np.int64 for c in HISTORY_INT_COLUMNS})

    def snapshot_frame(self):
        cols = list(rundir.SNAPSHOT_INDEX_COLUMNS)
        frame = pd.DataFrame(self.snapshots, columns=["index", *cols[1:]])
        frame.insert(0, "file", [rundir.snapshot_name(i) for i in frame["index"]])
        return frame.drop(columns="index").astype({"step": np.int64})

    # ------------------------------------------------------------ stages
    def start_biaxial(self):
        p = self.config.protocol
        w = self.system.walls
        self.h0, self.w0 = w[3] - w[2], w[1] - w[0]
        self.stage = 1
        if self.fire:
            self.system.end_relaxation()
        isteps = self.config.servo.integral_steps
        self.system.set_walls(["servo", "servo", "velocity", "velocity"],
                              [p.confining_stress, p.confining_stress, p.bottom_velocity,
                               -p.loading_velocity], integral_steps=[isteps, isteps, 0, 0])
        self.handle_events(force_first=True)

    def handle_events(self, force_first=False):
        """Write the records whose strain has been reached; True when the test is over."""
        ea, _ = self.strains()
        due = []
        while self.next_event < len(self.events):
            e = self.events[self.next_event]
            first = force_first and self.next_event == 0
            if not first and ea < e and not self._height_reached(e):
                break
            due.append(e)
            self.next_event += 1
        if due:
            c = self.config.contact
            me = self.system.measure(c.prep_friction if force_first else c.friction)
            hist = any(e in self.hist_strains for e in due)
            snap = any(e in self.snap_strains for e in due)
            self.record("isotropic" if force_first else "biaxial", hist, snap, me)
        if self.next_event >= len(self.events):
            self.stage = 2
        return self.stage == 2

    def _height_reached(self, e):
        w = self.system.walls
        return (w[3] - w[2]) <= self.h0 * (1.0 - e)


def _config_difference(saved_toml, config):
    """The parameters where the TOML text ``saved_toml`` and ``config`` differ, in words."""
    import tomllib

    from ..config import to_dict

    try:
        saved = tomllib.loads(saved_toml)
    except tomllib.TOMLDecodeError:
        return "the saved parameters cannot be read"
    now = to_dict(config)
    diff = [f"{s}.{k} = {saved.get(s, {}).get(k)!r} in the checkpoint, {v!r} now"
            for s, table in now.items() for k, v in table.items()
            if saved.get(s, {}).get(k) != v]
    return "; ".join(diff[:3]) + ("; ..." if len(diff) > 3 else "") if diff else "formatting"


def run_biaxial(config=None, run_dir=None, *, resume=False, max_steps=None, progress=False,
                engine=None, start_from=None, engine_options=None):
    """Run the biaxial test (or carry on with one) and write its run directory.

    Parameters
    ----------
    config : DEMConfig, optional
        Parameters of a new run (ignored with ``resume``, which reads
        ``run_dir/config.toml``).
    run_dir : str or os.PathLike
        The run directory: a new run needs a new or empty folder.
    resume : bool
        Carry on from ``run_dir/checkpoint``; its parameters must still be those of
        ``run_dir/config.toml``.
    max_steps : int, optional
        Stop (with a checkpoint) once the run has done this many steps in total.
    progress : bool
        Show progress bars on stderr: the isotropic stage's approach to the equilibrium
        criterion, then the axial strain with q and steps/s.
    engine : {"builtin", "lammps"}, optional
        The engine that moves the disks (default: the built-in one for a new run, the
        checkpoint's for a resumed one; see :func:`run_engine`).
    start_from : path, optional
        A snapshot (``.npz`` with positions, radii and walls) to start from instead of the
        random sample and its radius growth: the isotropic stage then only brings it to
        equilibrium under sigma0 (usually at once), and the biaxial stage follows. Its
        number of disks replaces ``sample.n_particles`` in the written parameters.
    engine_options : dict, optional
        Extra options of the engine's class.

    Returns
    -------
    BiaxialResult

    Raises
    ------
    InputError
        Bad parameters or run directory, before anything is written.
    BlowUpError
        The run went bad; its message names the step and the checkpoint that was kept.
    """
    t_start = time.perf_counter()
    if run_dir is None:
        raise InputError("a run directory is needed", "run_dir")
    run_dir = Path(run_dir)
    if max_steps is not None and max_steps < 0:
        raise InputError(f"must not be negative, got {max_steps}", "max_steps")
    options = dict(engine_options or {})
    engine = run_engine(engine, run_dir, resume)
    engine_cls = _engine_class(engine)  # an unknown or missing engine is refused first
    writes = engine_cls.writes_files()
    lock = rundir.RunLock(run_dir, "simulate") if writes else contextlib.nullcontext()
    if resume:
        if start_from is not None:
            raise InputError("a resumed run keeps its packing; start_from is for new runs",
                             "start_from")
        return _resume(run_dir, engine, writes, lock, max_steps, progress, t_start)
    if config is None:
        raise InputError("a configuration is needed for a new run", "config")
    # everything that may refuse the input comes before the first write
    driver = _new_run(config, run_dir, engine, writes, start_from, options)
    config = driver.config
    header = "mesoloop simulate: the full resolved parameters of this run"
    if start_from is not None:
        header += f"\nstarted from the packing of {Path(start_from).resolve()}"
    header += f"\nengine: {engine}"
    with lock:
        if writes:
            rundir.check_new_run(run_dir)
        # the checkpoint first: it holds the parameters too, so a run killed between the
        # two writes resumes (and gets its config.toml back)
        try:
            driver.checkpoint()
        except BaseException:
            # (a full disk) the folder as it was, so that the same command starts it again
            folder = run_dir / rundir.CHECKPOINT_DIR
            if writes and folder.is_dir() and not any(folder.iterdir()):
                folder.rmdir()
            raise
        if writes:
            save_config(config, run_dir / rundir.CONFIG, header=header)
        return _run(driver, config, max_steps, progress, t_start)


def _resume(run_dir, engine, writes, lock, max_steps, progress, t_start):
    """Carry on with the run of ``run_dir`` from its checkpoint (see :func:`run_biaxial`)."""
    if not (run_dir / rundir.CHECKPOINT).is_file():
        raise InputError(f"no {rundir.CHECKPOINT} to resume from", run_dir)
    with lock:
        rundir.clean_parts(run_dir)
        st, config = _read_checkpoint(run_dir, writes)
        driver = _Driver(config, run_dir, engine, writes)
        driver.restore(st)
        if writes:
            _io.write_csv(run_dir / rundir.HISTORY, driver.history_frame())
        return _run(driver, config, max_steps, progress, t_start)


def _new_run(config, run_dir, engine, writes, start_from, options):
    """The driver of a new run, its engine made and its walls set: on the random sample of
    ``config`` (the radius growth first) or on the packing of ``start_from``.

    ``driver.config`` is the configuration resolved: the isotropic relaxation stated, and
    the number of disks of ``start_from``'s packing.
    """
    validate(config)
    config = _resolve_relaxation(config, engine)
    p = config.protocol
    if start_from is None:
        check_memory(config.sample.n_particles)
    if start_from is not None:
        pos, rad, walls = _read_packing(start_from)
        check_memory(len(rad), start_from)
        if pos.shape[0] != config.sample.n_particles:
            config = replace_values(config, {"sample": {"n_particles": int(pos.shape[0])}},
                                    source=str(start_from))
        driver = _Driver(config, run_dir, engine, writes)
        try:
            driver.system = make_engine(config, pos, rad, walls, engine, **options)
        except InputError as exc:
            if exc.source == str(start_from):
                raise
            raise InputError(str(exc), start_from) from None  # the file named first
        driver.final_radius = rad.copy()
        driver.scale = 1.0
        driver.system.set_walls(["servo"] * 4, [p.confining_stress] * 4)
        return driver
    driver = _Driver(config, run_dir, engine, writes)
    driver.system, driver.final_radius = system_from_config(config, engine, **options)
    driver.scale = math.sqrt(config.sample.initial_packing_fraction
                             / p.growth_packing_fraction)
    driver.grow()
    if driver.scale == 1.0 or p.growth_steps == 0:
        driver.scale = 1.0
        driver.system.set_radius(driver.final_radius.copy())
        driver.system.set_walls(["servo"] * 4, [p.confining_stress] * 4)
    return driver


def _resolve_relaxation(config, engine):
    """``config`` with ``protocol.isotropic_relaxation`` stated: "auto" becomes what the
    engine does ("fire" where it has FIRE, else "damped"); "fire" on an engine without it
    is refused."""
    way = config.protocol.isotropic_relaxation
    has_fire = _engine_class(engine).has_fire
    if way == "fire" and not has_fire:
        raise InputError(f"the {engine} engine has no FIRE relaxation: set it to 'damped' or "
                         "'auto'", "protocol.isotropic_relaxation")
    if way != "auto":
        return config
    return replace_values(config, {"protocol": {
        "isotropic_relaxation": "fire" if has_fire else "damped"}}, source="engine")


def _read_checkpoint(run_dir, writes):
    """The checkpoint's arrays and the run's parameters, checked against each other.

    ``config.toml`` must hold the parameters the checkpoint was made with (an edited file
    is refused, naming what changed); where it is missing (a run killed before it was
    written) it is written again from the checkpoint.
    """
    path = run_dir / rundir.CHECKPOINT
    try:
        st = _io.read_npz(path, "checkpoint file")
    except InputError as exc:
        raise InputError(f"cannot read the checkpoint: {exc.reason}", path) from None
    if "d_config" not in st:
        raise InputError("the checkpoint lacks 'd_config': it was written by another version "
                         "of mesoloop", path)
    saved = bytes(st["d_config"]).decode("utf-8", "replace")
    config_path = run_dir / rundir.CONFIG
    if not config_path.is_file():
        import tomllib

        try:
            config = replace_values(DEMConfig(), tomllib.loads(saved), source=str(path))
        except tomllib.TOMLDecodeError:
            raise InputError("the checkpoint's parameters cannot be read", path) from None
        if writes:
            save_config(config, config_path, header="mesoloop simulate: the full resolved "
                        "parameters of this run (restored from its checkpoint)")
        return st, config
    config = load_config(config_path, base=DEMConfig())
    if saved != to_toml(config):
        raise InputError(
            f"no longer matches the parameters the checkpoint was made with "
            f"({_config_difference(saved, config)}); restore it or start a new run",
            config_path)
    return st, config


def _run(driver, config, max_steps, progress, t_start):
    flag = {"signal": None}
    old = {}
    if threading.current_thread() is threading.main_thread():
        def handler(signum, frame):
            flag["signal"] = signum
        for sig in (signal.SIGINT, signal.SIGTERM):
            old[sig] = signal.signal(sig, handler)
    bar = _Progress(driver, progress)
    status = "finished"
    try:
        status = _loop(driver, config, max_steps, flag, bar)
        driver.write_meta(status)
    except BlowUpError as exc:
        driver.write_meta("blew up")
        raise BlowUpError(
            f"{exc}; the run is stopped and its last checkpoint (step {driver.checkpoint_step}) "
            f"is kept in {driver.run_dir / rundir.CHECKPOINT_DIR}", exc.step) from None
    finally:
        bar.close()
        for sig, h in old.items():
            signal.signal(sig, h)
    return BiaxialResult(run_dir=driver.run_dir, status=status, steps=driver.system.step_count,
                         history=driver.history_frame(),
                         wall_time=time.perf_counter() - t_start, signal=flag["signal"],
                         engine=driver.engine_name, writes=driver.writes)


def _loop(driver, config, max_steps, flag, bar):
    p, c = config.protocol, config.contact
    sysm = driver.system
    last_ckpt = time.perf_counter()
    while driver.stage < 2:
        # decided on rank 0 for all ranks: what follows is collective under MPI
        stop, due = sysm.agree((flag["signal"],
                                time.perf_counter() - last_ckpt
                                > config.records.checkpoint_every_s))
        if stop is not None:
            flag["signal"] = stop
            driver.checkpoint()
            return "interrupted"
        if max_steps is not None and sysm.step_count >= max_steps:
            driver.checkpoint()
            return "max_steps"
        if due:
            driver.checkpoint()
            last_ckpt = time.perf_counter()
        budget = _CHUNK if max_steps is None else min(_CHUNK, max_steps - sysm.step_count)
        phase, k0, t0 = driver.phase(), sysm.step_count, time.perf_counter()
        stage = driver.stage
        _chunk(driver, phase, p, c, budget, bar)
        driver.ran = driver.ran or sysm.step_count > k0
        driver.phase_steps[phase] += sysm.step_count - k0
        driver.phase_wall[phase] += time.perf_counter() - t0
        if driver.stage != stage:
            # the isotropic stage reached equilibrium, or the test is over
            driver.checkpoint()
            last_ckpt = time.perf_counter()
        bar.update()
    return "finished"


def _chunk(driver, phase, p, c, budget, bar):
    """Up to ``budget`` steps of ``phase`` (``driver.phase()``), with its checks and records."""
    sysm = driver.system
    if phase == 0:
        n = min(budget, _GROW_EVERY - sysm.step_count % _GROW_EVERY,
                p.growth_steps - sysm.step_count)
        sysm.run(n, friction=c.prep_friction)
        driver.grow()
    elif phase == 1:
        to_check = p.check_interval - sysm.step_count % p.check_interval
        n = min(budget, to_check)
        advance = sysm.relax if driver.fire else sysm.run
        advance(n, friction=c.prep_friction)
        if sysm.step_count % p.check_interval == 0:
            me = sysm.measure(c.prep_friction)
            bar.ratio = me.unbalanced_ratio
            dev = np.abs(me.wall_stress - p.confining_stress) / p.confining_stress
            if me.unbalanced_ratio < p.equilibrium_ratio and dev.max() < p.stress_tolerance:
                driver.start_biaxial()
            elif sysm.step_count >= p.max_isotropic_steps:
                raise BlowUpError(
                    f"the isotropic stage did not reach equilibrium in {sysm.step_count} "
                    f"steps (unbalanced ratio {me.unbalanced_ratio:.3g}, wall stresses "
                    f"{me.wall_stress.round(1).tolist()} Pa)", sysm.step_count)
    else:
        e = driver.events[driver.next_event]
        sysm.run(budget, friction=c.friction, stop_height=driver.h0 * (1.0 - e))
        driver.handle_events()


class _Progress:
    """Progress of a run: the isotropic stage's approach to the equilibrium criterion, then
    the axial strain with q and steps/s (one :func:`mesoloop._progress.progress_bar` each).

    The approach is measured in decades of the unbalanced ratio: from the first ratio
    measured after the growth to ``protocol.equilibrium_ratio``, never moving back.
    """

    def __init__(self, driver, enabled):
        self.driver = driver
        self.enabled = enabled
        self.ratio = math.nan
        self.first_ratio = None
        self.bar = None
        self.bar_stage = None
        self.t0 = time.perf_counter()
        self.s0 = driver.system.step_count

    def _open(self, stage):
        if self.bar is not None:
            self.bar.close()
        self.bar_stage = stage
        if stage == 0:
            self.bar = progress_bar(total=100.0, desc="isotropic", unit="%",
                                    fmt="{desc} {percentage:3.0f}%|{bar}| of the way to "
                                        "equilibrium [{elapsed}] {postfix}")
        else:
            total = round(self.driver.config.protocol.max_axial_strain * 100, 6)
            self.bar = progress_bar(total=total, desc="biaxial", unit="%",
                                    fmt="{desc} {percentage:3.0f}%|{bar}| eps_a "
                                        "{n:.2f}/{total:.0f}% [{elapsed}<{remaining}] "
                                        "{postfix}")

    def update(self):
        if not self.enabled:
            return
        d, sysm = self.driver, self.driver.system
        stage = min(d.stage, 1)
        if stage != self.bar_stage:
            self._open(stage)
        w = np.asarray(sysm.walls)
        sig = np.asarray(sysm.wall_force) / (np.array([w[3] - w[2]] * 2 + [w[1] - w[0]] * 2)
                                             * sysm.thickness)
        rate = (sysm.step_count - self.s0) / max(time.perf_counter() - self.t0, 1e-9)
        if stage == 0:
            target = d.config.protocol.equilibrium_ratio
            done = 0.0
            if math.isfinite(self.ratio) and self.ratio > 0:
                if self.first_ratio is None:
                    self.first_ratio = max(self.ratio, 10 * target)
                span = math.log(self.first_ratio / target)
                done = min(1.0, max(0.0, math.log(self.first_ratio / self.ratio) / span))
            post = (f"unbalanced {self.ratio:.2e} (target {target:.0e}), sigma "
                    f"{sig.min():.4g}-{sig.max():.4g} Pa, {rate:.0f} steps/s")
            value = max(self.bar.n, round(100.0 * done, 6))
        else:
            ea, _ = d.strains()
            post = f"q {sig[3] - 0.5 * (sig[0] + sig[1]):.4g} Pa, {rate:.0f} steps/s"
            value = round(min(ea * 100, self.bar.total), 6)
        self.bar.set_postfix_str(post, refresh=False)
        self.bar.update(value - self.bar.n)

    def close(self):
        if self.bar is not None:
            self.bar.close()

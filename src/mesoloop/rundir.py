"""The run directory, the contract between the stages: its one owner.

Every stage that writes or reads a run directory takes the names from here: the file
names, the columns of ``history.csv``, ``snapshots/index.csv`` and ``indexes.csv``, the
loop-method names, and the snapshot schema with its one writer (:func:`write_snapshot`) and
its one reader (:func:`read_snapshot_arrays`). Nothing here imports a stage::

    RUN/
      config.toml           CONFIG            the full resolved parameters
      history.csv           HISTORY           HISTORY_COLUMNS, one row per record
      snapshots/NNNNN.npz   snapshot_path(k)  SNAPSHOT_FIELDS
      snapshots/index.csv   SNAPSHOT_INDEX    SNAPSHOT_INDEX_COLUMNS
      checkpoint/state.npz  CHECKPOINT        engine and protocol state for --resume
      simulation.json       SIMULATION_META   steps and wall-clock time of each DEM stage
      images/NNNNN.png      image_path(k)     rendered contact-network images
      loops/NNNNN_graph.csv, loops/NNNNN_image.csv   loop tables per snapshot and source
      indexes.csv           INDEXES           one row per snapshot and METHODS entry
      indexes.json          INDEXES_META      provenance of indexes.csv
      transitions.csv       TRANSITIONS_FILE  loop transitions between consecutive snapshots
      stats/                STATS_DIR         pca.json, regression.json, tables as CSV
      report.html, figures/ REPORT, FIGURES_DIR

Conventions (the project's design notes): SI units, compression positive, axial strain
positive in compression, volumetric strain positive for dilation, q = sigma1 - sigma3.
"""

import contextlib
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from . import _io
from ._tables import read_table
from .errors import InputError

__all__ = [
    "CONFIG", "HISTORY", "SNAPSHOTS_DIR", "SNAPSHOT_INDEX", "CHECKPOINT_DIR", "CHECKPOINT",
    "SIMULATION_META", "IMAGES_DIR", "LOOPS_DIR", "INDEXES", "INDEXES_META", "STATS_DIR", "PCA_FILE",
    "REGRESSION_FILE", "PCA", "REGRESSION", "GRAPH", "GRAPH_JUNCTIONS", "IMAGE", "IMAGE_BENDS",
    "REPORT", "FIGURES_DIR", "LOCK", "LOCK_OWNER", "DEM_PHASES",
    "HISTORY_COLUMNS", "HISTORY_INT_COLUMNS", "HISTORY_NUMERIC_COLUMNS", "HISTORY_BAND_COLUMNS", "STAGES", "SNAPSHOT_INDEX_COLUMNS",
    "LOOP_TYPES", "NUMBER_COLUMNS", "AREA_COLUMNS", "INDEX_COLUMNS", "MACRO_COLUMNS",
    "STRAIN_COLUMNS", "METHODS", "METHOD_DEFINITIONS", "LOOPS", "RIGIDITY", "CHAINS",
    "TRANSITIONS", "MEASURES", "DEFAULT_MEASURES", "RIGID_LOOP_COLUMNS", "RIGIDITY_COLUMNS",
    "CHAIN_COLUMNS", "TRANSITION_COLUMNS", "MEASURE_COLUMNS", "TRANSITIONS_FILE",
    "TRANSITION_MATRIX_COLUMNS", "TRANSITIONS_FILE_COLUMNS", "default_method",
    "SnapshotField", "SNAPSHOT_FIELDS", "snapshot_name", "snapshot_path", "image_path",
    "loops_path", "rows_path", "write_snapshot", "read_snapshot_arrays", "read_snapshot_index",
    "list_snapshots", "RunLock", "clean_parts", "check_new_run", "OWNED", "OutputFolder",
    "SERIES_META", "check_snapshots",
]

# -- file names (relative to the run directory) ---------------------------------------------
CONFIG = "config.toml"
HISTORY = "history.csv"
SNAPSHOTS_DIR = "snapshots"
SNAPSHOT_INDEX = f"{SNAPSHOTS_DIR}/index.csv"
CHECKPOINT_DIR = "checkpoint"
CHECKPOINT = f"{CHECKPOINT_DIR}/state.npz"
#: Written by ``simulate`` each time it stops: status, engine, and the steps and wall-clock
#: seconds of the growth, the isotropic stage and the loading (resumed sessions summed).
SIMULATION_META = "simulation.json"
#: The DEM stages that ``SIMULATION_META`` times, in order.
DEM_PHASES = ("growth", "isotropic", "biaxial")
IMAGES_DIR = "images"
LOOPS_DIR = "loops"
INDEXES = "indexes.csv"
INDEXES_META = "indexes.json"
#: Written first by ``analyse --format``: what its snapshots are made from, so that the
#: same command, run again after an interruption, carries on.
SERIES_META = "series.json"
STATS_DIR = "stats"
#: The statistics' summaries, in ``RUN/stats/`` or any folder ``mesoloop stats`` writes.
PCA_FILE = "pca.json"
REGRESSION_FILE = "regression.json"
PCA = f"{STATS_DIR}/{PCA_FILE}"
REGRESSION = f"{STATS_DIR}/{REGRESSION_FILE}"
REPORT = "report.html"
FIGURES_DIR = "figures"
#: The lock file a writing command holds for its whole life.
LOCK = ".mesoloop.lock"
#: Beside it while it is held: which command holds it (``mesoloop simulate, pid 123``),
#: for the message a second writer gets.
LOCK_OWNER = ".mesoloop.owner"
#: The list of the files mesoloop wrote into a folder of results (not a run directory),
#: and which command wrote each (:class:`OutputFolder`).
OWNED = ".mesoloop.owned.json"
#: The folders of a run directory that its own commands write.
RUN_FOLDERS = (SNAPSHOTS_DIR, CHECKPOINT_DIR, IMAGES_DIR, LOOPS_DIR, STATS_DIR, FIGURES_DIR)

# -- history.csv ------------------------------------------------------------------------
#: Columns of ``history.csv``, in order (see :mod:`mesoloop.dem.biaxial` for each measure).
HISTORY_COLUMNS = (
    "time", "step", "axial_strain", "volumetric_strain", "sigma1", "sigma3", "q",
    "coordination_number", "n_contacts", "n_rattlers", "stage", "sigma1_bottom",
    "love_xx", "love_yy", "love_xy", "unbalanced_ratio",
    # appended later; definitions in mesoloop.fabric and mesoloop.dem.biaxial
    "sin_phi_walls", "sin_phi_love", "area_fraction", "void_ratio",
    "mechanical_coordination_number", "fabric_xx", "fabric_yy", "fabric_xy",
    "fabric_anisotropy", "fabric_angle", "force_fabric_anisotropy", "force_anisotropy",
    "kinetic_energy",
)
#: The integer columns of ``history.csv``; ``stage`` is text, the others float.
HISTORY_INT_COLUMNS = ("step", "n_contacts", "n_rattlers")
#: The columns of ``history.csv`` that hold numbers (all but ``stage``).
HISTORY_NUMERIC_COLUMNS = tuple(c for c in HISTORY_COLUMNS if c != "stage")
#: Values of the ``stage`` column (``done``: the state after the last record).
STAGES = ("isotropic", "biaxial", "done")
#: The columns of ``history.csv`` that an ensemble's bands follow over strain (beside
#: q / sigma3, which is derived from two of them).
HISTORY_BAND_COLUMNS = ("volumetric_strain", "coordination_number", "fabric_anisotropy",
                        "sin_phi_walls")

#: Columns of ``snapshots/index.csv``.
SNAPSHOT_INDEX_COLUMNS = ("file", "step", "time", "axial_strain", "volumetric_strain", "q")

# -- indexes.csv ------------------------------------------------------------------------
#: The four loop types, in the paper's order.
LOOP_TYPES = ("L3", "L4", "L5", "L6+")
#: Number fractions omega_i = N_i / N_l of the loop types (columns of ``indexes.csv``).
NUMBER_COLUMNS = tuple(f"omega_{t[1:]}" for t in LOOP_TYPES)
#: Area fractions A_i = S_i / S_T of the loop types.
AREA_COLUMNS = tuple(f"A_{t[1:]}" for t in LOOP_TYPES)
#: The eight meso-structural indexes in the order of the paper's Table 2.
INDEX_COLUMNS = NUMBER_COLUMNS + AREA_COLUMNS
#: Macro-mechanical columns (SI; strains as fractions) regressed on the component scores.
MACRO_COLUMNS = ("axial_strain", "volumetric_strain", "q")
#: The macro columns that are strains.
STRAIN_COLUMNS = ("axial_strain", "volumetric_strain")

#: The loop methods of ``indexes.csv`` (column ``method``).
GRAPH, GRAPH_JUNCTIONS, IMAGE, IMAGE_BENDS = "graph", "graph_junctions", "image", "image_bends"
#: What each method's sides count.
METHOD_DEFINITIONS = {
    GRAPH: "exact loops from contact data; sides = particles around the loop",
    GRAPH_JUNCTIONS: "exact loops from contact data; sides = particles with 3 or more "
                     "contacts around the loop (what an image shows)",
    IMAGE: "loops recognised from the contact-network images (Q-Y junction corners)",
    IMAGE_BENDS: "loops recognised from the images, bends counted as corners",
}
METHODS = tuple(METHOD_DEFINITIONS)

#: The measures of a snapshot (``analyse --measures``): the loop indexes (always), the
#: rigid clusters, the force chains and the loop transitions from the snapshot before.
LOOPS, RIGIDITY, CHAINS, TRANSITIONS = "loops", "rigidity", "chains", "transitions"
MEASURES = (LOOPS, RIGIDITY, CHAINS, TRANSITIONS)
#: What ``analyse`` and ``run`` compute unless told otherwise: all but the rigidity, which
#: costs about a third of the loops' own time again (the demo run, benchmarks/
#: bench_measures.py), where the chains and transitions together cost under a fifth.
DEFAULT_MEASURES = (LOOPS, CHAINS, TRANSITIONS)
#: The rigid skeleton's loop types as number fractions (its L3 .. L6+).
RIGID_LOOP_COLUMNS = tuple(f"rigid_{c}" for c in NUMBER_COLUMNS)
#: Columns of the ``rigidity`` measure (:mod:`mesoloop.rigidity`): clusters, the fractions
#: of the counted contacts and particles in rigid clusters, the largest cluster's fraction
#: of the particles, floppy modes per particle, the rigid skeleton's loop types.
RIGIDITY_COLUMNS = ("rigid_clusters", "rigid_contact_fraction", "rigid_particle_fraction",
                    "rigid_largest_fraction", "floppy_modes_per_particle") + RIGID_LOOP_COLUMNS
#: Columns of the ``chains`` measure (:meth:`mesoloop.chains.ForceChains.summary`).
CHAIN_COLUMNS = ("n_chains", "chain_particle_fraction", "chain_mean_particles",
                 "chain_mean_length", "chain_stress_ratio", "chain_angle_to_axis")
#: Columns of the ``transitions`` measure, on the row of the later snapshot of each pair
#: (:meth:`mesoloop.transitions.LoopTransitions.summary`; NaN on the first snapshot).
TRANSITION_COLUMNS = ("tr_kept", "tr_merged", "tr_split", "tr_rearranged", "tr_born",
                      "tr_gone", "tr_kept_fraction", "tr_merge_rate", "tr_split_rate",
                      "tr_rearrange_rate", "tr_birth_rate", "tr_death_rate",
                      "tr_balance_holds")
#: ``RUN/transitions.csv``: one row a pair of consecutive snapshots (``snapshot`` the later,
#: its ``axial_strain`` and the ``strain_step`` from the one before), the transition matrix
#: as ``L3>L4``-style counts (before > after) and the loops ``born_L3`` .. and ``gone_L3`` ..
TRANSITIONS_FILE = "transitions.csv"
TRANSITION_MATRIX_COLUMNS = tuple(f"{a}>{b}" for a in LOOP_TYPES for b in LOOP_TYPES)
TRANSITIONS_FILE_COLUMNS = (("snapshot", "axial_strain", "strain_step")
                            + TRANSITION_MATRIX_COLUMNS
                            + tuple(f"born_{t}" for t in LOOP_TYPES)
                            + tuple(f"gone_{t}" for t in LOOP_TYPES))
#: The columns of each measure beside the loops.
MEASURE_COLUMNS = {RIGIDITY: RIGIDITY_COLUMNS, CHAINS: CHAIN_COLUMNS,
                   TRANSITIONS: TRANSITION_COLUMNS}


def default_method(methods):
    """The loop method that the statistics and the report use when none is named.

    Parameters
    ----------
    methods : iterable of str
        The methods a table of indexes holds.

    Returns
    -------
    str or None
        ``image`` (the paper's technique) where present, else ``graph_junctions`` (the
        exact loops counted as an image shows them), else the first of ``methods``; None
        when there is none.
    """
    methods = list(dict.fromkeys(methods))
    for method in (IMAGE, GRAPH_JUNCTIONS):
        if method in methods:
            return method
    return methods[0] if methods else None


# -- snapshots --------------------------------------------------------------------------
@dataclass(frozen=True)
class SnapshotField:
    """One array of a snapshot file.

    Attributes
    ----------
    name : str
    shape : tuple
        With ``"N"`` (particles), ``"M"`` (disk-disk contacts), ``"K"`` (wall contacts) or
        integers; ``()`` for a scalar.
    kind : {"f", "i"}
        Float or integer.
    required : bool
        Whether a reader needs it (user-made snapshots may hold only the required ones).
    doc : str
        Meaning and unit.
    """

    name: str
    shape: tuple
    kind: str
    required: bool
    doc: str


#: The arrays of ``snapshots/NNNNN.npz``, in the order they are written.
SNAPSHOT_FIELDS = (
    SnapshotField("position", ("N", 2), "f", True, "disk centres, m"),
    SnapshotField("radius", ("N",), "f", True, "radii, m"),
    SnapshotField("contacts", ("M", 2), "i", True, "touching disk pairs (i < j), indices"),
    SnapshotField("normal_force", ("M",), "f", False, "N, compression positive"),
    SnapshotField("shear_force", ("M",), "f", False,
                  "N, force of j on i along t = (-n_y, n_x), n from i to j"),
    SnapshotField("walls", (4,), "f", False, "x_left, x_right, y_bottom, y_top, m"),
    SnapshotField("axial_strain", (), "f", False, "(H0 - H) / H0"),
    SnapshotField("volumetric_strain", (), "f", False, "(A - A0) / A0, dilation positive"),
    SnapshotField("q", (), "f", False, "sigma1 - sigma3, Pa"),
    SnapshotField("wall_contacts", ("K", 2), "i", False, "(particle, wall 0-3) pairs"),
    SnapshotField("wall_normal_force", ("K",), "f", False, "N"),
    SnapshotField("wall_shear_force", ("K",), "f", False, "N"),
    SnapshotField("velocity", ("N", 2), "f", False, "m/s"),
    SnapshotField("omega", ("N",), "f", False, "rad/s, counter-clockwise"),
    SnapshotField("step", (), "i", False, "steps since the start of the run"),
    SnapshotField("time", (), "f", False, "s"),
    SnapshotField("sigma1", (), "f", False, "top wall stress, Pa"),
    SnapshotField("sigma3", (), "f", False, "mean side wall stress, Pa"),
    SnapshotField("sigma1_bottom", (), "f", False, "bottom wall stress, Pa"),
    SnapshotField("cell", (2,), "f", False, "periodic cell lengths Lx, Ly, m (absent: open)"),
    SnapshotField("shear_shift", (), "f", False,
                  "Lees-Edwards offset of the image above the periodic cell, m"),
)
_FIELDS = {f.name: f for f in SNAPSHOT_FIELDS}


def snapshot_name(index):
    """File name of snapshot number ``index``: ``NNNNN.npz``.

    Parameters
    ----------
    index : int
        The snapshot's number (0 for the first), at least 0.

    Returns
    -------
    str
        Five digits, zero-padded, and ``.npz`` (``"00012.npz"``).
    """
    return f"{int(index):05d}.npz"


def snapshot_path(run_dir, index):
    """``RUN/snapshots/NNNNN.npz``.

    Parameters
    ----------
    run_dir : str or os.PathLike
        The run directory.
    index : int
        The snapshot's number (:func:`snapshot_name`).

    Returns
    -------
    pathlib.Path
    """
    return Path(run_dir) / SNAPSHOTS_DIR / snapshot_name(index)


def image_path(run_dir, stem):
    """``RUN/images/<stem>.png``: the rendered image of the snapshot ``<stem>.npz``.

    Parameters
    ----------
    run_dir : str or os.PathLike
        The run directory.
    stem : str
        The snapshot's file name without ``.npz`` (``"00012"``).

    Returns
    -------
    pathlib.Path
    """
    return Path(run_dir) / IMAGES_DIR / f"{stem}.png"


def loops_path(run_dir, stem, source):
    """``RUN/loops/<stem>_<source>.csv``: source ``GRAPH`` (exact loops) or ``IMAGE``.

    Parameters
    ----------
    run_dir : str or os.PathLike
        The run directory.
    stem : str
        The snapshot's file name without ``.npz``.
    source : {"graph", "image"}
        Where the loops come from (:data:`GRAPH`, :data:`IMAGE`).

    Returns
    -------
    pathlib.Path
    """
    if source not in (GRAPH, IMAGE):
        raise ValueError(f"loop table source must be {GRAPH!r} or {IMAGE!r}, got {source!r}")
    return Path(run_dir) / LOOPS_DIR / f"{stem}_{source}.csv"


def rows_path(run_dir, stem):
    """``RUN/loops/<stem>_rows.json``: a snapshot's rows of ``indexes.csv``, written last.

    Parameters
    ----------
    run_dir : str or os.PathLike
        The run directory.
    stem : str
        The snapshot's file name without ``.npz``.

    Returns
    -------
    pathlib.Path
    """
    return Path(run_dir) / LOOPS_DIR / f"{stem}_rows.json"


def _check_arrays(arrays, source):
    """Refuse arrays that do not follow :data:`SNAPSHOT_FIELDS` (one sentence each)."""
    missing = [f.name for f in SNAPSHOT_FIELDS if f.required and f.name not in arrays]
    if missing:
        raise InputError(f"not a snapshot: it lacks {', '.join(missing)}", source)
    sizes = {}
    for name, value in arrays.items():
        field = _FIELDS.get(name)
        if field is None:
            continue  # extra arrays of other producers are kept and ignored
        if field.kind == "i" and not np.issubdtype(value.dtype, np.integer):
            raise InputError(f"snapshot array {name!r} must be integer, got {value.dtype}",
                             source)
        if field.kind == "f" and not (np.issubdtype(value.dtype, np.floating)
                                      or np.issubdtype(value.dtype, np.integer)):
            raise InputError(f"snapshot array {name!r} must be numeric, got {value.dtype}",
                             source)
        if value.ndim != len(field.shape):
            raise InputError(f"snapshot array {name!r} must have {len(field.shape)} "
                             f"dimension(s), got shape {value.shape}", source)
        for want, got in zip(field.shape, value.shape):
            if isinstance(want, int):
                if got != want:
                    raise InputError(f"snapshot array {name!r} must have shape "
                                     f"{field.shape}, got {value.shape}", source)
            elif sizes.setdefault(want, got) != got:
                raise InputError(f"snapshot array {name!r} has {got} rows where the "
                                 f"snapshot has {sizes[want]} ({want})", source)


def write_snapshot(path, arrays):
    """Write a snapshot file (the one writer), atomically.

    Parameters
    ----------
    path : path
        ``RUN/snapshots/NNNNN.npz`` (see :func:`snapshot_path`).
    arrays : dict of str to array_like
        Arrays of :data:`SNAPSHOT_FIELDS` (the required ones at least); written in that
        order. A name outside the schema is a bug of the caller.
    """
    unknown = [k for k in arrays if k not in _FIELDS]
    if unknown:
        raise ValueError(f"not snapshot fields: {unknown}")
    data = {f.name: np.asarray(arrays[f.name]) for f in SNAPSHOT_FIELDS if f.name in arrays}
    _check_arrays(data, path)
    _io.write_npz(path, data)


def read_snapshot_arrays(path):
    """Read a snapshot file (the one reader) and check it against :data:`SNAPSHOT_FIELDS`.

    Parameters
    ----------
    path : path
        A ``.npz`` with at least ``position``, ``radius`` and ``contacts``; the optional
        arrays are checked for shape where present, arrays outside the schema are kept.

    Returns
    -------
    dict of str to numpy.ndarray

    Raises
    ------
    InputError
        The file is missing, not a readable npz (truncated, corrupt), or does not follow
        the schema.
    """
    arrays = _io.read_npz(path, "snapshot")
    _check_arrays(arrays, path)
    return arrays


def read_snapshot_index(run_dir, numeric=()):
    """The table of ``RUN/snapshots/index.csv``, every file it lists checked to be there.

    Parameters
    ----------
    run_dir : path
    numeric : sequence of str
        Columns of :data:`SNAPSHOT_INDEX_COLUMNS` converted to finite float64 (those
        present); the others as read.

    Returns
    -------
    pandas.DataFrame or None
        One row per snapshot, in the run's order; None where the run has no index (a
        folder of snapshots made by hand).

    Raises
    ------
    InputError
        The index is not a readable table with a ``file`` column, or a file it lists is
        missing from ``snapshots/`` (the run is incomplete: an error, not a gap).
    """
    run = Path(run_dir)
    index = run / SNAPSHOT_INDEX
    if not index.is_file():
        return None
    frame = read_table(index, required=("file",), numeric=numeric, what="snapshot index")
    folder = run / SNAPSHOTS_DIR
    missing = [str(name) for name in frame["file"] if not (folder / str(name)).is_file()]
    if missing:
        more = f" and {len(missing) - 1} more" if len(missing) > 1 else ""
        raise InputError(f"lists {missing[0]}{more}, which is missing from {folder}; the "
                         "run is incomplete (restore the file or rerun the simulation)",
                         index)
    return frame


#: The scalars of a snapshot that ``snapshots/index.csv`` repeats, and how far they may
#: differ (relative): the index is written from the same numbers, so only by rounding.
_INDEX_SCALARS = ("step", "time", "axial_strain", "volumetric_strain", "q")
_INDEX_RTOL = 1e-9


def _snapshot_facts(path):
    """Disk count and scalars of a snapshot file, read cheaply; None where it is not
    readable (its analysis then names what is wrong with it)."""
    import zipfile

    try:
        with open(path, "rb") as fh, np.load(fh, allow_pickle=False) as data:
            facts = {"n": int(data["radius"].shape[0])}
            for key in _INDEX_SCALARS:
                if key in data.files and data[key].shape == ():
                    facts[key] = float(data[key])
        return facts
    except (OSError, ValueError, KeyError, EOFError, zipfile.BadZipFile, AttributeError,
            TypeError, IndexError):
        return None


def check_snapshots(run_dir, *, index=None):
    """Refuse a run whose snapshots are not those its ``snapshots/index.csv`` lists.

    Each listed snapshot's step, time and strains must be those of its row of the index,
    and its number of disks that of the run (``config.toml``'s ``sample.n_particles``, or
    else that of the first snapshot): a snapshot copied in from another run, or over
    another snapshot, contradicts one of them. A run without an index (snapshots made by
    hand) has nothing to check against. Unreadable snapshots are left to the reader
    that names them.

    Parameters
    ----------
    run_dir : str or os.PathLike
        The run directory.
    index : pandas.DataFrame, optional
        ``snapshots/index.csv`` as :func:`read_snapshot_index` gives it, where the caller
        has read it already (read here when None).

    Raises
    ------
    InputError
        One sentence naming the first snapshot that does not belong (and how many more).
    """
    import pandas as pd

    run = Path(run_dir)
    frame = read_snapshot_index(run) if index is None else index
    if frame is None or not len(frame):
        return
    expected_n = None
    config = run / CONFIG
    if config.is_file():
        import tomllib

        try:
            expected_n = int(tomllib.loads(config.read_text(encoding="utf-8"))
                             ["sample"]["n_particles"])
        except (OSError, ValueError, KeyError, TypeError, tomllib.TOMLDecodeError):
            expected_n = None
    columns = {c: pd.to_numeric(frame[c], errors="coerce").to_numpy(np.float64)
               for c in _INDEX_SCALARS if c in frame.columns}
    bad = []
    for k, name in enumerate(frame["file"]):
        path = run / SNAPSHOTS_DIR / str(name)
        facts = _snapshot_facts(path)
        if facts is None:
            continue
        if expected_n is None:
            expected_n = facts["n"]
        wrong = []
        if facts["n"] != expected_n:
            wrong.append(f"{facts['n']} disks where the run has {expected_n}")
        for key, values in columns.items():
            want, got = values[k], facts.get(key)
            if got is None or not (np.isfinite(want) and np.isfinite(got)):
                continue
            if abs(got - want) > _INDEX_RTOL * max(abs(want), abs(got), 1e-300):
                wrong.append(f"{key.replace('_', ' ')} {got:.6g} where the index has "
                             f"{want:.6g}")
        if wrong:
            bad.append((path, wrong))
    if bad:
        path, wrong = bad[0]
        more = f" ({len(bad) - 1} more snapshots do not either)" if len(bad) > 1 else ""
        raise InputError(f"is not the snapshot that {SNAPSHOT_INDEX} lists: it holds "
                         f"{', '.join(wrong[:2])}{more}; a file copied in from another run? "
                         "restore the run's own snapshot (or rerun the simulation)", path)


def list_snapshots(run_dir, *, empty_ok=False, index=None):
    """The snapshot files of a run, in order.

    ``snapshots/index.csv`` is the list where the run has one (see
    :func:`read_snapshot_index`: a listed file that is gone is an error, not a gap); a
    folder of snapshots made by hand has only the files, in the order of their names.

    Parameters
    ----------
    run_dir : path
    empty_ok : bool
        Whether a run without snapshots gives an empty list (default: an error).
    index : pandas.DataFrame, optional
        ``snapshots/index.csv`` as :func:`read_snapshot_index` gives it, where the caller
        has read it already (read here when None).

    Returns
    -------
    list of Path
    """
    run = Path(run_dir)
    folder = run / SNAPSHOTS_DIR
    frame = read_snapshot_index(run) if index is None else index
    if frame is not None:
        return [folder / str(name) for name in frame["file"]]
    paths = sorted(folder.glob("*.npz"))
    if not paths and not empty_ok:
        raise InputError(f"has no {SNAPSHOTS_DIR}/*.npz to analyse", run)
    return paths


# -- ownership ----------------------------------------------------------------------------
_HELD = {}  # resolved run folder -> [file lock, depth]: re-entrant within one process


def _file_lock(path):
    """A :class:`filelock.FileLock` on ``path``: ``flock`` on Linux and macOS, ``msvcrt``
    on Windows; a lock file's existence (filelock's soft lock) where neither exists."""
    import warnings

    with warnings.catch_warnings():
        # filelock says once, on import, that it has only its soft lock: the lock works
        # all the same, and a command's output is no place for the remark
        warnings.simplefilter("ignore")
        import filelock
    return filelock.FileLock(str(path)), filelock.Timeout


class RunLock:
    """An exclusive lock on a run directory for the life of a writing command.

    ``with RunLock(run_dir, "simulate"):`` creates the folder if needed and takes a lock on
    ``RUN/.mesoloop.lock`` (:mod:`filelock`: ``flock`` on Linux and macOS, ``msvcrt`` on
    Windows); a second process asking for it gets one :class:`InputError` naming the
    command that holds it (written in ``RUN/.mesoloop.owner`` while it is held). The lock
    is re-entrant within a process (``mesoloop run`` holds it while its stages take it
    again) and is released by the system when the process dies, so a killed run never
    leaves a stale lock (on a system with neither lock, filelock's soft lock, a file's
    existence, is what stays after a kill: remove ``RUN/.mesoloop.lock`` by hand).

    Parameters
    ----------
    run_dir : str or os.PathLike
        The run directory (created if missing).
    command : str
        The command that takes it (``"simulate"``, ``"analyse"``), named to a second
        writer.
    """

    def __init__(self, run_dir, command):
        self.run_dir = Path(run_dir)
        self.command = command
        self.created = False

    def __enter__(self):
        import os

        key = self.run_dir.resolve()
        held = _HELD.get(key)
        if held is not None:
            held[1] += 1
            return self
        if self.run_dir.exists() and not self.run_dir.is_dir():
            raise InputError("is a file, not a run directory", self.run_dir)
        self.created = not self.run_dir.exists()
        _io._mkdir(self.run_dir)
        self.lock_created = not (self.run_dir / LOCK).exists()
        lock, timeout = _file_lock(self.run_dir / LOCK)
        try:
            lock.acquire(timeout=0)
        except timeout:
            try:
                who = (self.run_dir / LOCK_OWNER).read_text(errors="replace").strip()
            except OSError:
                who = ""
            who = who or "another process"
            raise InputError(f"is in use by another mesoloop command ({who}); wait for it to "
                             "end or choose another folder", self.run_dir) from None
        # plain bytes, '\n' on every system: the message reads the same everywhere
        try:
            (self.run_dir / LOCK_OWNER).write_bytes(
                f"mesoloop {self.command}, pid {os.getpid()}\n".encode())
        except OSError as exc:
            lock.release()
            _io._raise_write_error(self.run_dir / LOCK_OWNER, exc)
        _HELD[key] = [lock, 1]
        return self

    def __exit__(self, exc_type, exc, tb):
        key = self.run_dir.resolve()
        held = _HELD[key]
        held[1] -= 1
        if held[1] == 0:
            del _HELD[key]
            # the owner's name goes first, so that the next holder's is never removed
            (self.run_dir / LOCK_OWNER).unlink(missing_ok=True)
            if exc_type is not None and self.lock_created and not _is_run(self.run_dir):
                # a refused command leaves a user's folder as it found it: the lock file
                # goes while still held where the system allows it (not on Windows, whose
                # lock filelock removes on release)
                with contextlib.suppress(OSError):
                    (self.run_dir / LOCK).unlink()
                held[0].release()
                with contextlib.suppress(OSError):
                    (self.run_dir / LOCK).unlink(missing_ok=True)
                if self.created and not any(self.run_dir.iterdir()):
                    self.run_dir.rmdir()
            else:
                held[0].release()
        return False


def _is_run(folder):
    return _holds_run(folder) or (folder / INDEXES).exists()


def _holds_run(folder):
    """Whether ``folder`` is a run directory (its own files: not a folder of results that
    holds an ``indexes.csv`` of images)."""
    return any((folder / name).exists() for name in (CONFIG, CHECKPOINT_DIR, SNAPSHOTS_DIR))


def _enclosing_run(folder):
    """The run directory that is ``folder`` or holds it, or None."""
    folder = Path(folder).absolute()
    for p in (folder, *folder.parents):
        if p.is_dir() and _holds_run(p):
            return p
    return None


class OutputFolder:
    """The folder a command writes its results into (not a run directory), owned.

    One mechanism for every command that writes results beside the user's files
    (``network``, ``render``, ``image``, ``stats``, ``export``)::

        with OutputFolder(out, "network") as folder:
            folder.claim(["loops.csv", "summary.json"])   # before the first write
            ... write them ...

    On entry the folder is refused if it is a run directory or one of a run's own
    folders (``RUN/stats``, ``RUN/images``, ...: the run's commands write those), and its
    :class:`RunLock` is taken (with the enclosing run's, for a folder of the user's inside
    a run), so two commands never write one folder at once. :meth:`claim` names the files
    the command will write: one that exists and is not listed as written by this command
    in ``OWNED`` (``.mesoloop.owned.json``) is the user's (or another command's), and is
    refused before anything is written. The claimed names are added to ``OWNED`` first, so
    a command killed half-way still owns what it wrote.

    Parameters
    ----------
    folder : path
        Created if needed (and removed again if the command is refused and it is empty).
    command : str
        The command's name (``"network"``), recorded beside each file it writes.
    """

    def __init__(self, folder, command):
        self.folder = Path(folder)
        self.command = command
        self._locks = []

    def __enter__(self):
        folder = self.folder
        if folder.exists() and not folder.is_dir():
            raise InputError("is a file, not a folder for results", folder)
        run = _enclosing_run(folder)
        if run is not None:
            inner = folder.absolute().relative_to(run).parts
            if not inner or inner[0] in RUN_FOLDERS:
                what = "is a mesoloop run directory" if not inner else \
                    f"is a folder of the run {run}"
                raise InputError(f"{what}, whose files belong to the run's own commands "
                                 f"(simulate, analyse, report); mesoloop {self.command} "
                                 "writes its results into a folder of their own", folder)
            self._locks.append(RunLock(run, self.command))
        self._locks.append(RunLock(folder, self.command))
        entered = []
        try:
            for lock in self._locks:
                lock.__enter__()
                entered.append(lock)
        except BaseException as exc:
            for lock in reversed(entered):
                lock.__exit__(type(exc), exc, None)
            raise
        return self

    def __exit__(self, exc_type, exc, tb):
        for lock in reversed(self._locks):
            lock.__exit__(exc_type, exc, tb)
        return False

    def owned(self):
        """``{relative path: command}`` of the files mesoloop wrote here.

        Returns
        -------
        dict of str to str
            Posix paths relative to the folder, to the name of the command that wrote
            each, as recorded in ``OWNED``; empty when it is missing or unreadable.
        """
        import json

        path = self.folder / OWNED
        try:
            data = json.loads(path.read_text(encoding="utf-8"))
            files = data["files"]
            return {str(k): str(v) for k, v in files.items()}
        except (OSError, ValueError, KeyError, TypeError, AttributeError):
            return {}

    def claim(self, names):
        """Refuse to overwrite what is not ours; then record ``names`` as ours.

        Parameters
        ----------
        names : iterable of str
            Paths relative to the folder (``"loops.csv"``, ``"n0/overlay.png"``).

        Raises
        ------
        InputError
            A named file exists and was not written here by this command (one sentence
            naming it); nothing is written.
        """
        names = self._relative(names)
        owned = self.owned()
        self._refuse_others(names, owned)
        new = {**owned, **{n: self.command for n in names}}
        if new != owned:
            self._write(new)

    def check(self, names):
        """What :meth:`claim` refuses, without recording anything (for a check before the
        work).

        Parameters
        ----------
        names : iterable of str
            Paths relative to the folder (or paths under it).

        Raises
        ------
        InputError
            A named file exists and was not written here by this command.
        """
        self._refuse_others(self._relative(names), self.owned())

    def _refuse_others(self, names, owned):
        """Raise for the first of ``names`` (relative) that exists and is not this
        command's in ``owned``."""
        for name in names:
            target = self.folder / name
            if not (target.exists() or target.is_symlink()):
                continue
            who = owned.get(name)
            if who == self.command:
                continue
            by = (f"was written by mesoloop {who}" if who is not None
                  else "was not written by mesoloop")
            raise InputError(f"exists and {by}; mesoloop {self.command} does not overwrite "
                             "it: remove it or write the results into another folder", target)

    def _relative(self, names):
        out = []
        base = self.folder.absolute()
        for n in names:
            p = Path(n)
            if p.is_absolute() or p.parts[:len(self.folder.parts)] == self.folder.parts:
                p = p.absolute().relative_to(base)
            out.append(p.as_posix())
        return list(dict.fromkeys(out))

    def release(self, names):
        """Remove files of ours that this command's results no longer include.

        Parameters
        ----------
        names : iterable of str
            Paths relative to the folder (or paths under it); only those recorded as
            written by this command are removed, and dropped from ``OWNED``.

        Returns
        -------
        list of str
            The relative paths removed.
        """
        owned = self.owned()
        gone = [n for n in self._relative(names) if owned.get(n) == self.command]
        for name in gone:
            (self.folder / name).unlink(missing_ok=True)
            del owned[name]
        if gone:
            self._write(owned)
        return gone

    def mine(self):
        """The files this command recorded here (relative paths).

        Returns
        -------
        list of str
            Posix paths relative to the folder, in the order of ``OWNED``.
        """
        return [n for n, who in self.owned().items() if who == self.command]

    def _write(self, owned):
        _io.write_json(self.folder / OWNED, {
            "about": "files that mesoloop wrote into this folder, and the command that "
                     "wrote each; mesoloop overwrites only these",
            "files": dict(sorted(owned.items()))})


def clean_parts(run_dir):
    """Remove the temporary ``.*.part`` files a killed process left in a run directory.

    Call it holding the :class:`RunLock`: then no other process is writing them.

    Parameters
    ----------
    run_dir : str or os.PathLike
        The run directory; nothing happens when it does not exist.

    Returns
    -------
    int
        How many were removed.
    """
    run = Path(run_dir)
    if not run.is_dir():
        return 0
    count = 0
    for part in run.rglob(f".*{_io.PART_SUFFIX}"):
        if part.is_file():
            part.unlink()
            count += 1
    return count


def check_new_run(run_dir):
    """Refuse to start a run in a folder that holds a run or anybody's files.

    A new run needs a folder that does not exist or is empty (but for the lock file).

    Parameters
    ----------
    run_dir : str or os.PathLike
        The folder the run is to be written in.

    Raises
    ------
    InputError
        The path is a file, the folder holds a run (``config.toml`` or ``checkpoint/``),
        or it holds other files (the first three named).
    """
    run = Path(run_dir)
    if not run.exists():
        return
    if not run.is_dir():
        raise InputError("is a file, not a folder for a run", run)
    if (run / CONFIG).exists() or (run / CHECKPOINT).exists():
        raise InputError("already holds a run; choose another directory or resume it "
                         "(--resume)", run)
    # what a start that failed before its first checkpoint left (a full disk): no run
    checkpoint = run / CHECKPOINT_DIR
    if checkpoint.is_dir() and not any(checkpoint.iterdir()):
        checkpoint.rmdir()
    others = sorted(p.name for p in run.iterdir() if p.name not in (LOCK, LOCK_OWNER))
    if others:
        shown = ", ".join(others[:3]) + (", ..." if len(others) > 3 else "")
        raise InputError(f"is not empty ({shown}) and holds no mesoloop run; a new run "
                         "needs a new or empty folder, so that nothing of yours is "
                         "overwritten", run)

"""The measures beside the loops, as columns of ``indexes.csv`` (used by the pipeline).

Each measure of :data:`mesoloop.rundir.MEASURES` other than ``loops`` adds its columns
(named in :mod:`mesoloop.rundir`) to every row of a snapshot: ``rigidity`` and ``chains``
from the snapshot alone (:func:`snapshot_columns`, in the worker that analyses it),
``transitions`` from the loops of the snapshot and of the one before it
(:func:`transition_columns`, once every snapshot's loops are written).
"""

from pathlib import Path

import numpy as np

from . import rundir
from .errors import InputError

__all__ = ["parse_measures", "snapshot_columns", "transition_columns"]


def parse_measures(value, source="--measures"):
    """The measures named by ``value`` (a comma-separated string or a sequence), in the
    order of :data:`mesoloop.rundir.MEASURES`, ``loops`` always among them."""
    if value is None:
        return rundir.DEFAULT_MEASURES
    names = value.split(",") if isinstance(value, str) else list(value)
    names = [str(n).strip() for n in names if str(n).strip()]
    if names == ["all"]:
        return rundir.MEASURES
    bad = [n for n in names if n not in rundir.MEASURES]
    if bad:
        raise InputError(f"unknown measure {bad[0]!r}; choose from "
                         f"{', '.join(rundir.MEASURES)} (comma separated) or all", source)
    return tuple(m for m in rundir.MEASURES if m in names or m == rundir.LOOPS)


def snapshot_columns(net, measures, friction=None):
    """The columns of the measures of one network (``rigidity``, ``chains``).

    Parameters
    ----------
    net : mesoloop.network.ContactNetwork
    measures : sequence of str
    friction : float, optional
        Coulomb coefficient of the contacts, for the rigidity's sliding test.

    Returns
    -------
    dict
        The columns of :data:`mesoloop.rundir.RIGIDITY_COLUMNS` and
        :data:`mesoloop.rundir.CHAIN_COLUMNS` for the measures asked; NaN where the
        network lacks what a measure needs (contact forces for the chains).
    """
    row = {}
    if rundir.RIGIDITY in measures:
        row.update(_rigidity_columns(net, friction))
    if rundir.CHAINS in measures:
        if net.normal_force is None or net.n_contacts == 0:
            row.update({c: np.nan for c in rundir.CHAIN_COLUMNS})
        else:
            from .chains import force_chains

            row.update(force_chains(net).summary())
    return row


def _rigidity_columns(net, friction):
    from .indexes import loop_indexes
    from .rigidity import rigid_clusters

    rc = rigid_clusters(net, friction=friction)
    if rc.n_clusters:
        skeleton = rc.skeleton_loops(net)
        ix = loop_indexes(skeleton.sides, skeleton.area)
    else:
        ix = None
    row = {"rigid_clusters": rc.n_clusters,
           "rigid_contact_fraction": rc.fraction_contacts,
           "rigid_particle_fraction": rc.fraction_particles,
           "rigid_largest_fraction": rc.largest_fraction,
           "floppy_modes_per_particle": rc.floppy_modes_per_particle}
    for t, col in zip(rundir.LOOP_TYPES, rundir.RIGID_LOOP_COLUMNS):
        row[col] = ix["number_fraction"][t] if ix is not None else np.nan
    return row


class _Walks:
    """The loops of a loop table as :func:`mesoloop.transitions.track_loops` needs them."""

    def __init__(self, sides, offsets, members, n_particles):
        self.sides = sides
        self.offsets = offsets
        self.members = members
        self.ids = np.arange(n_particles, dtype=np.int64)

    def __len__(self):
        return len(self.sides)


def read_walks(path, n_particles):
    """The loops of ``RUN/loops/NNNNN_graph.csv`` (their particles and sides)."""
    import pandas as pd

    try:
        t = pd.read_csv(path, usecols=["sides", "particles"], dtype={"particles": str})
    except (OSError, ValueError) as exc:
        raise InputError(f"cannot be read as a loop table ({exc})", path) from None
    sides = t["sides"].to_numpy(dtype=np.int64)
    text = t["particles"].fillna("").to_numpy(dtype=str)
    counts = np.array([s.count(" ") + 1 if s else 0 for s in text], dtype=np.int64)
    members = np.array(" ".join(text).split(), dtype=np.int64)
    if len(members) != counts.sum() or (len(members) and members.max() >= n_particles):
        raise InputError("has particle lists that do not match its snapshot", path)
    offsets = np.concatenate([[0], np.cumsum(counts)]).astype(np.int64)
    return _Walks(sides, offsets, members, n_particles)


def transition_columns(run, paths, strains):
    """The transition columns of every snapshot of a run (from the one before it).

    Parameters
    ----------
    run : path
        The run directory, whose ``loops/NNNNN_graph.csv`` are written.
    paths : sequence of path
        Its snapshots, in order.
    strains : sequence of float
        The axial strain of each snapshot (the rates are per unit of its step).

    Returns
    -------
    columns : dict of str to dict
        Snapshot stem -> the columns of :data:`mesoloop.rundir.TRANSITION_COLUMNS` (NaN
        for the first snapshot).
    pairs : list of dict
        One row of :data:`mesoloop.rundir.TRANSITIONS_FILE_COLUMNS` a pair.
    """
    from .rundir import read_snapshot_arrays
    from .transitions import track_loops

    out, pairs = {}, []
    prev = None
    for k, path in enumerate(paths):
        path = Path(path)
        arrays = read_snapshot_arrays(path)
        n = len(arrays["radius"])
        walks = read_walks(rundir.loops_path(run, path.stem, rundir.GRAPH), n)
        contacts = np.asarray(arrays["contacts"], dtype=np.int64)
        if prev is None:
            out[path.stem] = {c: np.nan for c in rundir.TRANSITION_COLUMNS}
        else:
            # the balance is flagged in tr_balance_holds, not raised mid-analysis
            tr = track_loops(prev[0], walks, prev[1], contacts, check=False)
            step = strains[k] - strains[k - 1]
            out[path.stem] = tr.summary(step)
            pair = {"snapshot": path.stem, "axial_strain": strains[k], "strain_step": step}
            pair.update(zip(rundir.TRANSITION_MATRIX_COLUMNS, tr.matrix.ravel().tolist()))
            for t, b, g in zip(rundir.LOOP_TYPES, tr.born_by_type, tr.gone_by_type):
                pair[f"born_{t}"], pair[f"gone_{t}"] = int(b), int(g)
            pairs.append(pair)
        prev = (walks, contacts)
    return out, pairs


def run_friction(run):
    """The contacts' Coulomb coefficient of a run (``contact.friction`` of its
    ``config.toml``), or None where it has none (a series of the user's frames)."""
    import tomllib

    path = Path(run) / rundir.CONFIG
    if not path.is_file():
        return None
    try:
        value = tomllib.loads(path.read_text()).get("contact", {}).get("friction")
    except (OSError, ValueError):
        return None
    return float(value) if isinstance(value, (int, float)) else None


def network_measures(net, measures, friction=None):
    """The measures of one network for ``mesoloop network --measures``.

    Returns
    -------
    summary : dict
        Keys for ``summary.json``: ``chains`` (the columns of :data:`rundir.CHAIN_COLUMNS`
        and the criterion's parameters), ``rigid_skeleton`` (the loops of the rigid-cluster
        contacts: ``n_loops``, ``counts``, ``number_fraction``, ``area_fraction``).
    write : callable
        ``write(out)`` writes ``OUT/chains.csv`` and ``OUT/rigidity.json`` and yields one
        line a file.
    """
    from ._csv import write_columns
    from ._io import provenance, write_json

    if rundir.TRANSITIONS in measures:
        raise InputError("transitions follow loops from one frame to the next; analyse a "
                         "series (mesoloop analyse --format FMT ...) for them", "--measures")
    summary, files = {}, []
    if rundir.CHAINS in measures:
        from .chains import force_chains

        ch = force_chains(net)
        summary["chains"] = {**ch.summary(), "alpha_deg": ch.alpha,
                             "threshold_stress": ch.threshold,
                             "orientation": "degrees from x, counter-clockwise; "
                                            "chain_angle_to_axis to y"}
        files.append(("chains.csv", lambda out: write_columns(out / "chains.csv",
                                                              ch.columns())))
    if rundir.RIGIDITY in measures:
        from .indexes import loop_indexes
        from .rigidity import rigid_clusters

        rc = rigid_clusters(net, friction=friction)
        sk = rc.skeleton_loops(net)
        ix = loop_indexes(sk.sides, sk.area)
        summary["rigid_skeleton"] = {"n_loops": ix["n_loops"], "counts": ix["counts"],
                                     "number_fraction": ix["number_fraction"],
                                     "area_fraction": ix["area_fraction"],
                                     "side_definition": "sides = particles around the loop"}
        doc = {**rc.to_dict(), **provenance(source=net.source)}
        files.append(("rigidity.json", lambda out: write_json(out / "rigidity.json", doc)))

    def write(out):
        out = Path(out)
        for name, fn in files:
            fn(out)
            yield f"wrote {out / name}"

    return summary, write

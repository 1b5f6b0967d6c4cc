"""The network stage's results: the loop table and the summary, as written by the CLI."""

from pathlib import Path

from .._csv import write_columns
from .._io import provenance, write_json
from ..indexes import loop_indexes
from .loops import euler_check
from .planarity import crossing_ids

__all__ = ["network_summary", "write_network_results"]


def network_summary(network, loops, **parameters):
    """Summary of a network and its loops, as a JSON-ready dict.

    Keys: ``n_particles, n_contacts, n_rattlers, coordination_number,
    mechanical_coordination_number, n_loops, euler`` (see :func:`euler_check`),
    ``number_fraction`` and ``area_fraction`` (keyed ``L3, L4, L5, L6+``, by ``sides``, the
    particles around each loop), the same by ``junction_sides`` under ``junction_*``, the
    counts behind them, ``n_wall_contacts``, ``n_merged_contacts``, ``rattlers`` (ids),
    ``crossings`` and provenance.

    ``crossings`` is ``{"count": K, "pairs": [[[i, j], [k, l]], ...]}``: the pairs of
    crossing branches by particle ids, each branch as its two particles. It is empty
    unless the loops were traced with ``find_loops(..., allow_crossings=True)``; with any
    crossing the loops are faces of the drawing, not loops of a packing.

    Parameters
    ----------
    network : ContactNetwork
    loops : Loops
        Its loops (:func:`mesoloop.network.find_loops`).
    **parameters
        Recorded in the provenance (the command's inputs and options).

    Returns
    -------
    dict
        The keys above; fractions in [0, 1].
    """
    by_sides = loop_indexes(loops.sides, loops.area)
    by_junctions = loop_indexes(loops.junction_sides, loops.area)
    return {
        "n_particles": network.n_particles,
        "n_contacts": network.n_contacts,
        "n_rattlers": network.n_rattlers,
        "coordination_number": network.coordination_number,
        "mechanical_coordination_number": network.mechanical_coordination_number,
        "n_loops": len(loops),
        "euler": euler_check(network, loops),
        "side_definition": "sides = particles (contacts) around the loop",
        "number_fraction": by_sides["number_fraction"],
        "area_fraction": by_sides["area_fraction"],
        "counts": by_sides["counts"],
        "n_small_loops": by_sides["n_small"],
        "junction_number_fraction": by_junctions["number_fraction"],
        "junction_area_fraction": by_junctions["area_fraction"],
        "junction_counts": by_junctions["counts"],
        "n_pinched_loops": int(loops.pinched.sum()),
        "n_loops_with_holes": int((loops.holes > 0).sum()),
        "total_loop_area": float(loops.area.sum()),
        "mean_sides": float(loops.sides.mean()) if len(loops) else float("nan"),
        "periodic_cell": None if network.cell is None else network.cell.tolist(),
        "shear_shift": network.shear_shift,
        "n_wall_contacts": network.n_wall_contacts,
        "n_merged_contacts": network.n_merged_contacts,
        "rattlers": network.rattlers.tolist(),
        "crossings": {"count": int(len(loops.crossings)),
                      "pairs": crossing_ids(network, loops.crossings).tolist()},
        **provenance(source=network.source, **parameters),
    }


def write_network_results(out, network, loops, measures=None, **parameters):
    """Write ``OUT/loops.csv`` and ``OUT/summary.json`` (atomically).

    Parameters
    ----------
    out : str or os.PathLike
        The output folder (created if missing).
    network : ContactNetwork
    loops : Loops
        Its loops (one row each in ``loops.csv``, :meth:`Loops.columns`).
    measures : dict, optional
        Adds its keys to the summary (the measures beside the loops: ``chains``,
        ``rigidity``, ``rigid_skeleton``).
    **parameters
        Recorded in the summary's provenance.

    Returns
    -------
    dict
        The summary written (:func:`network_summary`).
    """
    out = Path(out)
    summary = network_summary(network, loops, **parameters)
    if measures:
        summary.update(measures)
    write_columns(out / "loops.csv", loops.columns())
    write_json(out / "summary.json", summary)
    return summary

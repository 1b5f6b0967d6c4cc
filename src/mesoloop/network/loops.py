"""Exact contact loops: the bounded faces of the planar contact graph."""

from dataclasses import dataclass, field

import numpy as np

from .. import _threads
from ..errors import InputError
from ..indexes import loop_types
from . import _kernels, planarity

__all__ = ["Loops", "find_loops", "euler_check"]

#: Scan lines tried per loop when choosing a point inside it.
_INTERIOR_LEVELS = 7


@dataclass(frozen=True)
class Loops:
    """The contact loops of a network, one entry per loop.

    Attributes
    ----------
    sides : ndarray of int, shape (L,)
        Contacts around the loop = particles on its boundary walk (a particle visited twice
        by a pinched walk counts twice).
    junction_sides : ndarray of int, shape (L,)
        Particles on the walk with 3 or more backbone contacts: the corners an image of the
        network shows (a particle with 2 contacts is a bend, not a junction).
    area : ndarray of float, shape (L,)
        Polygon area of the loop (branch vectors between centres), minus any floating
        cluster inside it; unit of the positions squared.
    perimeter : ndarray of float, shape (L,)
        Sum of the branch lengths around the loop.
    point : ndarray of float, shape (L, 2)
        A point inside the loop, in the network's coordinates (wrapped into the cell for a
        periodic network).
    pinched : ndarray of bool, shape (L,)
        The boundary walk repeats a particle (a pinch point or a bridge inside the loop).
    holes : ndarray of int, shape (L,)
        Floating clusters enclosed by the loop (their outline is subtracted from ``area``).
    offsets : ndarray of int, shape (L+1,)
        ``members[offsets[k]:offsets[k+1]]`` are the particles around loop ``k``.
    members : ndarray of int
        Particle indices around every loop, counter-clockwise, loop after loop.
    ids : ndarray of int, shape (N,)
        The network's particle ids, to translate particle indices.
    n_outer : int
        Outer boundaries (one per cluster that is not enclosed by another).
    n_noncontractible : int
        Periodic networks only: face walks that wrap around the cell (not loops).
    crossings : ndarray of int, shape (K, 2)
        Pairs of crossing branches as rows of the network's ``contacts`` (see
        :func:`mesoloop.network.planarity.find_crossings`); empty unless
        :func:`find_loops` was told to allow crossings and found some, in which case the
        loops are those of the drawing, not of a packing.
    """

    sides: np.ndarray
    junction_sides: np.ndarray
    area: np.ndarray
    perimeter: np.ndarray
    point: np.ndarray
    pinched: np.ndarray
    holes: np.ndarray
    offsets: np.ndarray
    members: np.ndarray
    ids: np.ndarray
    n_outer: int = 0
    n_noncontractible: int = 0
    crossings: np.ndarray = field(default_factory=lambda: np.zeros((0, 2), dtype=np.int64))

    def __len__(self):
        return len(self.sides)

    @property
    def particles(self):
        """Particle indices around each loop (counter-clockwise), as a list of arrays."""
        return np.split(self.members, self.offsets[1:-1]) if len(self) else []

    @property
    def types(self):
        """Loop type per loop: ``"L3"``, ``"L4"``, ``"L5"``, ``"L6+"`` or ``"L<3"``."""
        return loop_types(self.sides)

    def columns(self):
        """The loop table as ``(name, values)`` pairs, particle ids as an id-list column.

        The same columns as :meth:`to_frame`, in a form that :mod:`mesoloop._csv` writes
        without building Python strings.

        Returns
        -------
        list of (str, ndarray)
            ``loop_id, sides, junction_sides, type, junction_type, area, perimeter, x, y,
            pinched, holes`` (one value per loop) and last ``particles`` (an id list per
            loop).
        """
        from .._csv import IdLists

        return [
            ("loop_id", np.arange(len(self), dtype=np.int64)),
            ("sides", self.sides),
            ("junction_sides", self.junction_sides),
            ("type", self.types),
            ("junction_type", loop_types(self.junction_sides)),
            ("area", self.area),
            ("perimeter", self.perimeter),
            ("x", self.point[:, 0]),
            ("y", self.point[:, 1]),
            ("pinched", self.pinched),
            ("holes", self.holes),
            ("particles", IdLists(self.offsets, self.ids[self.members])),
        ]

    def to_frame(self, particle_lists=True):
        """The loop table (one row per loop) as a :class:`pandas.DataFrame`.

        Columns: ``loop_id, sides, junction_sides, type, junction_type, area, perimeter,
        x, y, pinched, holes`` and, with ``particle_lists``, ``particles`` (the ids around
        the loop, space separated, counter-clockwise).

        Parameters
        ----------
        particle_lists : bool, optional
            Add the ``particles`` column (default True).

        Returns
        -------
        pandas.DataFrame
            One row per loop; ``area`` in the network's length unit squared, ``x, y`` the
            loop's centroid.
        """
        import pandas as pd  # here: the readers and the image command do without it

        frame = pd.DataFrame({name: values for name, values in self.columns()[:-1]})
        if particle_lists:
            frame["particles"] = _join_ids(self.ids[self.members], self.offsets)
        return frame


def _join_ids(flat_ids, offsets):
    """Space-separated id lists per loop, without a Python loop over array slices."""
    if len(offsets) < 2:
        return []
    text = flat_ids.astype(str).astype(object)
    sep = np.full(len(text), " ", dtype=object)
    sep[offsets[1:] - 1] = "\n"
    joined = "".join((text + sep).tolist())
    return joined.split("\n")[:-1]


def find_loops(network, allow_crossings=False):
    """The contact loops of ``network``: the bounded faces of its planar contact graph.

    Rattlers and dangling branches are pruned first (they bound no loop). Around each
    particle the branch vectors (centre to centre; minimum image or contact normals in a
    periodic cell) are sorted by angle and every half-edge is walked once, keeping the face
    on its left. Counter-clockwise walks are loops; the clockwise walk of each cluster is its
    outer boundary, which is not a loop unless that cluster floats inside a loop of another
    cluster, where it becomes a hole of that loop.

    Parameters
    ----------
    network : ContactNetwork
    allow_crossings : bool
        What to do with a network whose branches cross (not planar as drawn: the faces are
        then not the loops of a packing). False (default): refuse it. True: trace the faces
        anyway and list the crossing pairs in :attr:`Loops.crossings`.

    Returns
    -------
    Loops

    Raises
    ------
    InputError
        Two branches cross (one sentence naming the first pair by particle ids and the
        number of pairs), unless ``allow_crossings``.

    Notes
    -----
    The graph must be planar as drawn (no two branches with a common point other than a
    shared particle), which holds for disks that do not overlap by more than their radii.
    The traced faces certify it at little cost for a valid network; otherwise every
    crossing is found by :func:`mesoloop.network.planarity.find_crossings`.
    :func:`euler_check` tests the count of loops.
    """
    # the face tracing and the crossing checks run threaded kernels
    _threads.prefer_openmp()
    mask = network.backbone_contacts
    if len(mask) >= 2**30:
        raise InputError(f"{len(mask)} contacts: at most 2**30 are supported", network.source)
    # 32-bit indices: the kernels are bound by random memory access
    edges = network.contacts[mask].astype(np.int32)
    branch = np.ascontiguousarray(network.branch_vectors[mask])
    n = network.n_particles
    fstart, fvert, fxy, area, perim, closure, repeated = _kernels.trace_faces(
        n, edges, branch, network.positions)

    if network.cell is None:
        contractible = np.ones(len(area), dtype=bool)
    else:
        # A walk around a disc closes up to rounding of the data (normals are often
        # printed with 6 digits); one that wraps the torus is off by a cell length.
        contractible = closure <= 0.25 * float(network.cell.min())
    crossings = planarity.crossings_of_faces(network, mask, edges, fstart, fvert, fxy, area,
                                             perim, contractible)
    if len(crossings) and not allow_crossings:
        raise InputError(planarity.crossing_message(network, crossings), network.source)
    bounded = contractible & (area > 0)
    outer = contractible & (area <= 0)
    area = area.copy()
    holes = np.zeros(len(area), dtype=np.int64)
    if network.cell is None and outer.sum() > 1:
        _assign_holes(fstart, fvert, fxy, area, bounded, outer, holes, n, edges)

    faces = np.flatnonzero(bounded)
    deg = np.bincount(edges.ravel(), minlength=n)
    sides = np.diff(fstart)[faces]
    offsets, members, junction = _kernels.gather_faces(fstart, fvert, faces, deg)
    point = _kernels.interior_points(fstart, fxy, faces, _INTERIOR_LEVELS)
    if network.cell is not None:
        point = _wrap(point, network)
    return Loops(
        sides=sides.astype(np.int64),
        junction_sides=junction,
        area=area[faces],
        perimeter=perim[faces],
        point=point,
        pinched=repeated[faces],
        holes=holes[faces],
        offsets=offsets,
        members=members,
        ids=network.ids,
        n_outer=int(outer.sum() - holes.sum()),
        n_noncontractible=int((~contractible).sum()),
        crossings=crossings,
    )


def _wrap(point, network):
    """Wrap points into the cell spanned from the particles' lower-left corner."""
    lo = network.positions.min(axis=0)
    lx, ly = network.cell
    p = point.copy()
    ky = np.floor((p[:, 1] - lo[1]) / ly)
    p[:, 1] -= ky * ly
    p[:, 0] -= ky * network.shear_shift
    p[:, 0] -= np.floor((p[:, 0] - lo[0]) / lx) * lx
    return p


def _assign_holes(fstart, fvert, fxy, area, bounded, outer, holes, n, edges):
    """Subtract floating clusters from the loops that enclose them (in place).

    Each outer boundary that lies inside a loop of another cluster is a hole of the
    smallest such loop; its (negative) area is added to that loop's area.
    """
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    g = coo_matrix((np.ones(len(edges)), (edges[:, 0], edges[:, 1])), shape=(n, n))
    comp = connected_components(g, directed=False)[1]
    face_comp = comp[fvert[fstart[:-1]]]
    lo = np.minimum.reduceat(fxy[: fstart[-1]], fstart[:-1], axis=0)
    hi = np.maximum.reduceat(fxy[: fstart[-1]], fstart[:-1], axis=0)
    cand_all = np.flatnonzero(bounded)
    for o in np.flatnonzero(outer):
        px, py = fxy[fstart[o]]
        cand = cand_all[(face_comp[cand_all] != face_comp[o])
                        & (lo[cand_all, 0] <= px) & (hi[cand_all, 0] >= px)
                        & (lo[cand_all, 1] <= py) & (hi[cand_all, 1] >= py)]
        inside = [f for f in cand
                  if _kernels.point_in_polygon(px, py, fxy, fstart[f], fstart[f + 1])]
        if inside:
            f = min(inside, key=lambda f: area[f])
            area[f] += area[o]
            holes[f] += 1


def euler_check(network, loops):
    """Euler's relation for the contact graph, as a dict ready for a summary.

    An open network with C connected components (isolated particles included) has
    ``Nl = Nc - Np + C`` loops; a periodic network whose largest cluster spans the cell in
    both directions has ``Nl = Nc - Np + C - 1`` (on a torus, ``Nl = Nc - Np`` for one
    spanning cluster).

    Parameters
    ----------
    network : ContactNetwork
    loops : Loops
        Its loops (:func:`find_loops`).

    Returns
    -------
    dict
        ``n_loops``, ``expected``, ``holds`` (bool), ``n_components``, ``formula``,
        ``n_outer`` and ``n_noncontractible``.
    """
    c = network.n_components()
    if network.cell is None:
        expected = network.n_contacts - network.n_particles + c
        formula = "Nl = Nc - Np + C"
    else:
        expected = network.n_contacts - network.n_particles + c - 1
        formula = "Nl = Nc - Np + C - 1 (torus, one spanning cluster)"
    return {
        "n_loops": len(loops),
        "expected": int(expected),
        "holds": bool(len(loops) == expected),
        "n_components": c,
        "formula": formula,
        "n_outer": loops.n_outer,
        "n_noncontractible": loops.n_noncontractible,
    }

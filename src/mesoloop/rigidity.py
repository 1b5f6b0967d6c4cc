"""Rigid clusters of a contact network: the 2D pebble game and its cluster decomposition.

The constraint counting of the pebble game (Jacobs and Thorpe 1995; Jacobs and Hendrickson
1997) replaces the rank of the rigidity matrix of a generic framework. Two games are played:

* **frictional** (default; Henkes, Quint, Fily and Schwarz, PRL 116, 028301, 2016): each disk
  is a rigid body with 3 degrees of freedom (x, y, rotation); a contact that does not slide
  is 2 constraints (no relative normal motion, no relative tangential motion of the two
  surfaces at the contact point), a sliding contact (at the Coulomb limit) is 1 (normal).
  The (3, 3) game: a set of n' disks is rigid when its independent constraints are 3 n' - 3.
* **frictionless**: each disk is a point with 2 degrees of freedom and each contact one
  constraint (a bar between centres); the (2, 3) game of bar-joint frameworks.

The public API::

    rc = rigid_clusters(net, friction=0.5)      # or frictional=False
    rc.contact_label, rc.particle_label, rc.floppy_modes, rc.to_dict()
    loops = rc.skeleton_loops(net)             # faces of the rigid contacts alone
"""

from dataclasses import dataclass, field

import numpy as np

from .errors import InputError

__all__ = ["RigidClusters", "rigid_clusters", "rigid_skeleton", "rigid_skeleton_loops"]

#: Default relative tolerance of the sliding test |f_t| >= mu f_n (1 - tolerance).
SLIDING_TOLERANCE = 1e-6

_SPANNING_OPEN = ("an open sample's cluster spans x (y) when it holds a particle whose disk "
                  "reaches within one mean radius of each of the two opposite boundaries "
                  "(the walls where the network carries them, else the disks' bounding box)")
_SPANNING_PERIODIC = ("a periodic cell's cluster spans x (y) when its contacts close a path "
                      "that wraps the cell in x (y)")


@dataclass(frozen=True)
class RigidClusters:
    """Rigid clusters of one contact network (see :func:`rigid_clusters`).

    Clusters are labelled 0, 1, ... by decreasing number of particles (0 is the largest).

    Attributes
    ----------
    contact_label : ndarray of int, shape (M,)
        Rigid cluster of each contact of the network, -1 where the contact is in none.
    particle_label : ndarray of int, shape (N,)
        A rigid cluster of each particle, -1 for none. Frictional clusters share no
        particle; frictionless ones may meet at a particle (a hinge), which then gets the
        largest of its clusters (see ``particle_cluster_count``).
    particle_cluster_count : ndarray of int, shape (N,)
        Number of rigid clusters each particle belongs to.
    cluster_particles : ndarray of int, shape (C,)
        Particles of each cluster.
    cluster_contacts : ndarray of int, shape (C,)
        Contacts of each cluster (redundant ones included).
    spans_x, spans_y : ndarray of bool, shape (C,)
        Whether each cluster spans the sample in x and in y (``conventions['spanning']``).
    touches_walls : ndarray of bool, shape (C,)
        With ``walls='fixed'``: the cluster is rigidly held by the walls.
    sliding : ndarray of bool, shape (M,)
        The contacts taken as sliding (all False in the frictionless game).
    constraints : ndarray of int, shape (M,)
        Constraints per contact: 2 or 1 (frictional), 1 (frictionless), 0 (left out:
        a contact of a rattler removed).
    floppy_modes : int
        Degrees of freedom minus independent constraints: the zero modes of the linearised
        constraints, the rigid motions of the sample as a whole included (3 for an open
        sample, none when ``walls='fixed'``).
    n_dof, n_constraints, n_independent : int
        Degrees of freedom counted, constraints, and constraints the game accepted.
    n_particles_counted, n_contacts_counted : int
        The denominators of the fractions (rattlers left out with ``rattlers='remove'``).
    ids : ndarray of int, shape (N,)
        The network's particle ids.
    conventions : dict
        Every choice made (game, counts, sliding rule, rattlers, walls, spanning), as text
        and numbers, for the JSON output.
    """

    contact_label: np.ndarray
    particle_label: np.ndarray
    particle_cluster_count: np.ndarray
    cluster_particles: np.ndarray
    cluster_contacts: np.ndarray
    spans_x: np.ndarray
    spans_y: np.ndarray
    touches_walls: np.ndarray
    sliding: np.ndarray
    constraints: np.ndarray
    floppy_modes: int
    n_dof: int
    n_constraints: int
    n_independent: int
    n_particles_counted: int
    n_contacts_counted: int
    ids: np.ndarray
    conventions: dict = field(default_factory=dict)
    _members: tuple = field(default=(), repr=False)

    # -- per cluster ------------------------------------------------------------------------
    @property
    def n_clusters(self):
        """Number of rigid clusters C."""
        return len(self.cluster_particles)

    @property
    def spans(self):
        """Bool (C,): the cluster spans the sample in x or in y."""
        return self.spans_x | self.spans_y

    def particles_of(self, label):
        """Particle indices (sorted) of cluster ``label``.

        Parameters
        ----------
        label : int
            A cluster, in ``[0, n_clusters)``.

        Returns
        -------
        int64 ndarray
            A copy.
        """
        offsets, members = self._members
        return members[offsets[label]:offsets[label + 1]].copy()

    def contacts_of(self, label):
        """Contact indices (rows of the network's ``contacts``) of cluster ``label``.

        Parameters
        ----------
        label : int
            A cluster, in ``[0, n_clusters)``.

        Returns
        -------
        int64 ndarray
            Sorted.
        """
        return np.flatnonzero(self.contact_label == label)

    # -- whole sample -----------------------------------------------------------------------
    @property
    def n_redundant(self):
        """Constraints the game rejected (overconstraint)."""
        return self.n_constraints - self.n_independent

    @property
    def fraction_contacts(self):
        """Fraction of the counted contacts that are in a rigid cluster."""
        n = self.n_contacts_counted
        return float((self.contact_label >= 0).sum() / n) if n else 0.0

    @property
    def fraction_particles(self):
        """Fraction of the counted particles that are in a rigid cluster."""
        n = self.n_particles_counted
        return float((self.particle_cluster_count > 0).sum() / n) if n else 0.0

    @property
    def largest_fraction(self):
        """The largest cluster's particles over the counted particles (0 without one)."""
        n = self.n_particles_counted
        return float(self.cluster_particles[0] / n) if self.n_clusters and n else 0.0

    @property
    def floppy_modes_per_particle(self):
        """:attr:`floppy_modes` over the counted particles."""
        n = self.n_particles_counted
        return float(self.floppy_modes / n) if n else 0.0

    def to_dict(self):
        """The result as plain Python numbers and lists (``OUT/rigidity.json``).

        Returns
        -------
        dict
            ``n_clusters``; ``clusters`` (one dict a cluster, largest first: ``label``,
            ``particles`` and ``contacts`` counts, ``spans``, ``spans_x``, ``spans_y``,
            ``touches_walls``); ``floppy_modes`` and ``floppy_modes_per_particle``;
            ``fraction_contacts``, ``fraction_particles`` and ``largest_fraction`` (of the
            counted contacts / particles in rigid clusters); ``n_particles``,
            ``n_contacts``, ``n_sliding``, ``n_dof``, ``n_constraints``,
            ``n_independent_constraints``, ``n_redundant_constraints``; ``conventions``.
        """
        clusters = [
            {"label": c, "particles": int(self.cluster_particles[c]),
             "contacts": int(self.cluster_contacts[c]), "spans": bool(self.spans[c]),
             "spans_x": bool(self.spans_x[c]), "spans_y": bool(self.spans_y[c]),
             "touches_walls": bool(self.touches_walls[c])}
            for c in range(self.n_clusters)]
        return {
            "n_clusters": self.n_clusters,
            "clusters": clusters,
            "floppy_modes": int(self.floppy_modes),
            "floppy_modes_per_particle": self.floppy_modes_per_particle,
            "fraction_contacts": self.fraction_contacts,
            "fraction_particles": self.fraction_particles,
            "largest_fraction": self.largest_fraction,
            "n_particles": int(self.n_particles_counted),
            "n_contacts": int(self.n_contacts_counted),
            "n_sliding": int(self.sliding.sum()),
            "n_dof": int(self.n_dof),
            "n_constraints": int(self.n_constraints),
            "n_independent_constraints": int(self.n_independent),
            "n_redundant_constraints": int(self.n_redundant),
            "conventions": dict(self.conventions),
        }

    # -- the rigid skeleton -----------------------------------------------------------------
    def skeleton(self, network):
        """The network of the rigid-cluster contacts alone (see :func:`rigid_skeleton`).

        Parameters
        ----------
        network : mesoloop.network.ContactNetwork
            The network these clusters were found in.

        Returns
        -------
        mesoloop.network.ContactNetwork
        """
        return rigid_skeleton(network, self)

    def skeleton_loops(self, network):
        """The loops of the rigid skeleton (see :func:`rigid_skeleton_loops`).

        Parameters
        ----------
        network : mesoloop.network.ContactNetwork
            The network these clusters were found in.

        Returns
        -------
        mesoloop.network.Loops
        """
        return rigid_skeleton_loops(network, self)

    def skeleton_indexes(self, network):
        """L3..L6+ of the rigid skeleton's loops, as :func:`mesoloop.indexes.loop_indexes`.

        Side counts are ``sides`` (particles around the loop), as in the loop tables.

        Parameters
        ----------
        network : mesoloop.network.ContactNetwork
            The network these clusters were found in.

        Returns
        -------
        dict
            As :func:`mesoloop.indexes.loop_indexes`.
        """
        from .indexes import loop_indexes

        loops = self.skeleton_loops(network)
        return loop_indexes(loops.sides, loops.area)


def rigid_clusters(network, *, frictional=True, friction=None, sliding=None,
                   sliding_tolerance=SLIDING_TOLERANCE, rattlers="keep", walls="ignore",
                   min_particles=3):
    """Rigid clusters, floppy modes and redundant constraints of a contact network.

    Parameters
    ----------
    network : ContactNetwork
        Open or periodic (the game is played on the contacts as the network holds them:
        in a periodic cell the contacts across the boundary join the particles of the one
        cell, as RigidLibrary does).
    frictional : bool
        True (default): the (3, 3) game of Henkes et al. 2016, 3 degrees of freedom a disk,
        2 constraints a non-sliding contact and 1 a sliding one. False: the (2, 3) game,
        2 degrees of freedom a disk, 1 constraint a contact.
    friction : float, optional
        Coulomb coefficient mu of the contacts, for the sliding test from the forces.
    sliding : array_like of bool, shape (M,), optional
        Which contacts slide, given outright (it overrides ``friction``). Default: with
        ``friction``, from the forces: a contact slides when
        ``|shear_force| >= friction * normal_force * (1 - sliding_tolerance)``; without it,
        the network's own flags where its reader gave them (``network.meta['sliding']``,
        e.g. RigidLibrary's simulation files), else no contact slides.
    sliding_tolerance : float
        Relative tolerance of the sliding test (default 1e-6), so that a force written at
        the Coulomb limit and rounded counts as sliding.
    rattlers : {'keep', 'remove'}
        'keep' (default, as RigidLibrary): every disk counts its degrees of freedom, a
        rattler's free ones included. 'remove': the particles of the network's rattler
        pruning (iteratively fewer than 2 contacts) and their contacts are left out of
        every count and of the fractions' denominators.
    walls : {'ignore', 'fixed'}
        'ignore' (default): the network's particle-particle contacts only (readers leave
        wall contacts out). 'fixed': the walls of ``network.meta['walls']`` (x_left,
        x_right, y_bottom, y_top, as in DEM snapshots) are one fixed body; each disk that
        reaches a wall (overlap >= 0) is held by 1 constraint (frictionless walls, as the
        paper's), and the sample's rigid motions are no longer floppy modes.
    min_particles : int
        Rigid clusters with fewer particles are not reported (default 3: in the
        frictionless game every single contact is a rigid pair, which says nothing).

    Returns
    -------
    RigidClusters

    Raises
    ------
    InputError
        An option out of its range, a ``sliding`` array of the wrong shape, or
        ``walls='fixed'`` on a network without walls or with a periodic cell.

    Notes
    -----
    The game counts constraints of a generic framework: the floppy modes equal the
    nullity of the rigidity matrix for generic positions (tests compare with the SVD of
    the linearised constraints). A rigid cluster is a maximal set of at least
    ``min_particles`` particles whose contacts leave it no internal floppy mode; each
    contact between two of its particles belongs to it.
    """
    n, m = network.n_particles, network.n_contacts
    _check_options(network.source, rattlers, walls, friction, sliding_tolerance,
                   min_particles)
    k, l = (3, 3) if frictional else (2, 3)

    slide, how = _sliding(network, frictional, friction, sliding, sliding_tolerance)
    kept = np.ones(m, dtype=bool)
    counted = np.ones(n, dtype=bool)
    if rattlers == "remove":
        counted = ~network.rattler_mask
        kept = network.backbone_contacts
    constraints = np.where(kept, np.where(slide, 1, 2) if frictional else 1, 0)

    # edges of the game: one per constraint; the walls' vertices (if any) come after n
    contact_of_edge = np.repeat(np.arange(m), constraints)
    eu = network.contacts[contact_of_edge, 0]
    ev = network.contacts[contact_of_edge, 1]
    n_vertices = n
    constraint_edge = np.ones(len(eu), dtype=bool)  # edges that are constraints of the data
    if walls == "fixed":
        eu, ev, contact_of_edge, constraint_edge, n_vertices = _add_walls(
            network, counted, k, l, eu, ev, contact_of_edge, constraint_edge)
    eu = np.ascontiguousarray(eu, dtype=np.int64)
    ev = np.ascontiguousarray(ev, dtype=np.int64)

    independent, edge_label, n_found = _decompose(n_vertices, k, l, eu, ev)

    n_dof = k * int(counted.sum())
    n_independent = int(independent[constraint_edge].sum())
    result = _assemble(network, edge_label, n_found, contact_of_edge, eu, ev, n,
                       int(min_particles), slide if frictional else np.zeros(m, bool),
                       constraints)
    return RigidClusters(
        floppy_modes=n_dof - n_independent,
        n_dof=n_dof,
        n_constraints=int(constraint_edge.sum()),
        n_independent=n_independent,
        n_particles_counted=int(counted.sum()),
        n_contacts_counted=int(kept.sum()),
        ids=network.ids,
        conventions=_conventions(network, frictional, k, l, how, friction,
                                 sliding_tolerance, rattlers, walls, min_particles),
        **result,
    )


def _check_options(src, rattlers, walls, friction, sliding_tolerance, min_particles):
    """Raise InputError for an option of :func:`rigid_clusters` out of its range."""
    if rattlers not in ("keep", "remove"):
        raise InputError(f"rattlers must be 'keep' or 'remove', got {rattlers!r}", src)
    if walls not in ("ignore", "fixed"):
        raise InputError(f"walls must be 'ignore' or 'fixed', got {walls!r}", src)
    if friction is not None and not (np.isfinite(friction) and friction >= 0):
        raise InputError(f"friction must be a number >= 0, got {friction!r}", src)
    if not (np.isfinite(sliding_tolerance) and 0 <= sliding_tolerance < 1):
        raise InputError(f"sliding_tolerance must be in [0, 1), got {sliding_tolerance!r}",
                         src)
    if int(min_particles) != min_particles or min_particles < 2:
        raise InputError(f"min_particles must be an integer >= 2, got {min_particles!r}", src)


def _add_walls(network, counted, k, l, eu, ev, contact_of_edge, constraint_edge):
    """The game's edges with the fixed walls added: one body, 1 constraint a wall contact.

    Returns the edge ends, the contact of each edge (-1 for the walls' own), which edges
    are constraints of the data, and the number of vertices of the game.
    """
    n = network.n_particles
    wall_particles = _wall_contacts(network, counted)
    n_wall = len(wall_particles)
    if k == l:
        # the walls: one body of l = k degrees of freedom, one vertex of the game
        gu, gv = wall_particles, np.full(n_wall, n)
        n_vertices = n + 1
        frame = 0
    else:
        # A body of 3 degrees of freedom in the bar-joint game: two anchor joints A, B
        # and one joint a wall contact, each braced to A and B; bars to distinct joints
        # keep two wall contacts of one disk apart.
        a, b = n, n + 1
        g = n + 2 + np.arange(n_wall)
        gu = np.concatenate([[a], g, g, wall_particles])
        gv = np.concatenate([[b], np.full(n_wall, a), np.full(n_wall, b), g])
        n_vertices = n + 2 + n_wall
        frame = 1 + 2 * n_wall
    # the frame's bars go first: they are independent, and never counted below
    eu = np.concatenate([gu[:frame], eu, gu[frame:]])
    ev = np.concatenate([gv[:frame], ev, gv[frame:]])
    contact_of_edge = np.concatenate([np.full(frame, -1), contact_of_edge,
                                      np.full(n_wall, -1)])
    constraint_edge = np.concatenate([np.zeros(frame, bool), constraint_edge,
                                      np.ones(n_wall, bool)])
    return eu, ev, contact_of_edge, constraint_edge, n_vertices


def _conventions(network, frictional, k, l, how, friction, sliding_tolerance, rattlers,
                 walls, min_particles):
    """The choices behind a :class:`RigidClusters`, in words (its ``conventions``)."""
    return {
        "game": f"({k},{l})",
        "frictional": bool(frictional),
        "dof_per_particle": k,
        "constraints_per_contact": ("2 (not sliding) or 1 (sliding)" if frictional
                                    else "1"),
        "sliding": how,
        "friction": None if friction is None else float(friction),
        "sliding_tolerance": float(sliding_tolerance),
        "rattlers": rattlers,
        "walls": walls if walls == "ignore" else "fixed (one fixed body, 1 constraint per "
                                                 "disk reaching a wall)",
        "min_particles": int(min_particles),
        "floppy_modes": "degrees of freedom - independent constraints (rigid motions of "
                        "the whole sample included)",
        "periodic": ("game on the contacts of one cell (as RigidLibrary)"
                     if network.cell is not None else None),
        "spanning": _SPANNING_PERIODIC if network.cell is not None else _SPANNING_OPEN,
    }


def _decompose(n, k, l, eu, ev):
    """Independent edges and the rigid cluster of each edge (raw labels, -1 for none).

    For ``l <= k`` the game contracts rigid sets into vertices and the clusters are
    disjoint sets of them. For ``l > k`` the game with rigid bodies and pinned joints is
    played (:func:`_rigidity_kernels.pebble_game_bodies`) and decomposed as it stands; a
    contact between two vertices of the mixed graph is in the one cluster holding both.
    """
    from . import _rigidity_kernels as K

    if l <= k:
        out, independent, root = K.pebble_game(n, k, l, eu, ev, np.ones(len(eu), bool))
        ru, rv = root[eu], root[ev]
        adj_start, adj_edge = _incidence(n, ru, rv)
        _, vlabel, _, _, n_found = K.rigid_clusters(n, k, l, ru, rv, out, adj_start,
                                                    adj_edge, True)
        # a body that joined no larger cluster is a rigid cluster by itself
        alone = np.flatnonzero((vlabel < 0) & (np.bincount(root, minlength=n) >= 2))
        vlabel[alone] = n_found + np.arange(len(alone))
        n_found += len(alone)
        vc = vlabel[root]
        return independent, np.where(vc[eu] == vc[ev], vc[eu], -1), n_found

    ends = np.concatenate([eu, ev])
    other = np.concatenate([ev, eu])
    order = np.argsort(ends, kind="stable")
    start = np.zeros(n + 1, dtype=np.int64)
    np.cumsum(np.bincount(ends, minlength=n), out=start[1:])
    independent, out, big_u, big_v, root = K.pebble_game_bodies(
        n, k, l, eu, ev, start, np.ascontiguousarray(other[order]))
    nv = len(root)
    ru, rv = root[big_u], root[big_v]
    adj_start, adj_edge = _incidence(nv, ru, rv)
    _, vlabel, mv, mc, n_found = K.rigid_clusters(nv, l, l, ru, rv, out, adj_start, adj_edge,
                                                  False)
    bodies = np.arange(n, nv)
    alone = bodies[(vlabel[bodies] < 0) & (root[bodies] == bodies)]
    vlabel[alone] = n_found + np.arange(len(alone))
    mv = np.concatenate([mv, alone])
    mc = np.concatenate([mc, vlabel[alone]])
    n_found += len(alone)

    ri, rj = root[eu], root[ev]
    label = np.where(ri == rj, vlabel[ri], -1)  # inside one body: a body has one cluster
    cross = np.flatnonzero(ri != rj)
    if len(cross) and len(mv):
        # the clusters of ri, each checked for rj (two clusters share at most one vertex)
        width = n_found + 1
        keys = np.sort(mv * width + mc)
        by_v = np.argsort(mv, kind="stable")
        mstart = np.zeros(nv + 1, dtype=np.int64)
        np.cumsum(np.bincount(mv, minlength=nv), out=mstart[1:])
        count = mstart[ri[cross] + 1] - mstart[ri[cross]]
        which = np.repeat(cross, count)
        first = np.repeat(mstart[ri[cross]], count)
        step = np.arange(len(which)) - np.repeat(np.cumsum(count) - count, count)
        cand = mc[by_v[first + step]]
        want = rj[which] * width + cand
        pos = np.minimum(np.searchsorted(keys, want), len(keys) - 1)
        hit = keys[pos] == want
        label[which[hit]] = cand[hit]
    return independent, label, n_found


def _sliding(network, frictional, friction, sliding, tol):
    """Which contacts slide, and a sentence saying where that came from."""
    m = network.n_contacts
    if not frictional:
        return np.zeros(m, dtype=bool), "not used (frictionless game)"
    if sliding is not None:
        s = np.asarray(sliding)
        if s.shape != (m,):
            raise InputError(f"sliding must have one value per contact ({m}), got shape "
                             f"{s.shape}", network.source)
        return s.astype(bool), "given"
    flags = network.meta.get("sliding") if isinstance(network.meta, dict) else None
    if friction is None and flags is not None and np.shape(flags) == (m,):
        return np.asarray(flags, dtype=bool), "the data's own sliding flags"
    if friction is None or network.normal_force is None or network.shear_force is None:
        return np.zeros(m, dtype=bool), "none (no friction coefficient or no forces given)"
    fn, ft = network.normal_force, network.shear_force
    s = np.abs(ft) >= friction * fn * (1.0 - tol)
    return s, "|f_t| >= mu f_n (1 - tolerance)"


def _wall_contacts(network, counted):
    """Particles (indices) held by each wall they reach: one entry per disk-wall contact."""
    walls = network.meta.get("walls") if isinstance(network.meta, dict) else None
    if network.cell is not None:
        raise InputError("walls='fixed' needs an open sample, not a periodic cell",
                         network.source)
    if walls is None or np.shape(walls) != (4,):
        raise InputError("walls='fixed' needs the walls (x_left, x_right, y_bottom, y_top) "
                         "of the network (a DEM snapshot carries them)", network.source)
    x0, x1, y0, y1 = (float(w) for w in walls)
    x, y = network.positions[:, 0], network.positions[:, 1]
    r = network.radii
    hit = [(x - r <= x0), (x + r >= x1), (y - r <= y0), (y + r >= y1)]
    return np.concatenate([np.flatnonzero(h & counted) for h in hit]).astype(np.int64)


def _incidence(n, eu, ev):
    """Incident edges of each vertex, as CSR arrays (start (n+1,), edge)."""
    ends = np.concatenate([eu, ev])
    edge = np.concatenate([np.arange(len(eu)), np.arange(len(eu))])
    order = np.argsort(ends, kind="stable")
    start = np.zeros(n + 1, dtype=np.int64)
    np.cumsum(np.bincount(ends, minlength=n), out=start[1:])
    return start, np.ascontiguousarray(edge[order], dtype=np.int64)


def _assemble(network, edge_label, n_found, contact_of_edge, eu, ev, n, min_particles,
              slide, constraints):
    """Per contact / particle / cluster arrays from the kernel's edge labels."""
    m = network.n_contacts
    is_contact = contact_of_edge >= 0
    raw_contact = -np.ones(m, dtype=np.int64)
    # all edges of one contact join the same pair, so they share a cluster
    raw_contact[contact_of_edge[is_contact]] = edge_label[is_contact]
    wall_edge = ~is_contact & (edge_label >= 0)
    touches = np.zeros(n_found, dtype=bool)
    touches[edge_label[wall_edge]] = True

    # particles of each raw cluster: the ends of its contacts
    lab = raw_contact >= 0
    pairs = np.concatenate([raw_contact[lab], raw_contact[lab]]) * n + np.concatenate(
        [network.contacts[lab, 0], network.contacts[lab, 1]])
    pairs = np.unique(pairs)
    p_cluster, p_particle = pairs // max(n, 1), pairs % max(n, 1)
    size = np.bincount(p_cluster, minlength=n_found)
    n_cont = np.bincount(raw_contact[lab], minlength=n_found)

    # relabel: drop small clusters, order by size (then by first discovery)
    keep = np.flatnonzero(size >= min_particles)
    keep = keep[np.argsort(-size[keep], kind="stable")]
    new = -np.ones(n_found + 1, dtype=np.int64)
    new[keep] = np.arange(len(keep))
    contact_label = new[raw_contact]  # -1 maps to new[-1] = -1
    p_new = new[p_cluster]
    sel = p_new >= 0
    p_new, p_particle = p_new[sel], p_particle[sel]
    order = np.lexsort((p_particle, p_new))
    p_new, p_particle = p_new[order], p_particle[order]
    c = len(keep)
    offsets = np.zeros(c + 1, dtype=np.int64)
    np.cumsum(np.bincount(p_new, minlength=c), out=offsets[1:])

    count = np.bincount(p_particle, minlength=n)
    # a particle's label: the largest of its clusters = the smallest new label
    first = np.full(n, c, dtype=np.int64)
    np.minimum.at(first, p_particle, p_new)
    particle_label = np.where(first < c, first, -1)

    spans_x, spans_y = _spanning(network, contact_label, offsets, p_particle, c)
    return dict(
        contact_label=contact_label,
        particle_label=particle_label,
        particle_cluster_count=count.astype(np.int64),
        cluster_particles=np.diff(offsets),
        cluster_contacts=n_cont[keep].astype(np.int64),
        spans_x=spans_x,
        spans_y=spans_y,
        touches_walls=touches[keep],
        sliding=np.asarray(slide, dtype=bool),
        constraints=constraints.astype(np.int64),
        _members=(offsets, p_particle.astype(np.int64)),
    )


def _spanning(network, contact_label, offsets, members, c):
    """Bool (C,) x 2: each cluster spans the sample in x, in y (see the conventions)."""
    from . import _rigidity_kernels as K

    if c == 0:
        return np.zeros(0, dtype=bool), np.zeros(0, dtype=bool)
    if network.cell is not None:
        lab = np.flatnonzero(contact_label >= 0)
        order = lab[np.argsort(contact_label[lab], kind="stable")]
        start = np.zeros(c + 1, dtype=np.int64)
        np.cumsum(np.bincount(contact_label[lab], minlength=c), out=start[1:])
        w = K.windings(network.n_particles, start, order.astype(np.int64),
                       network.contacts, network.branch_vectors,
                       np.asarray(network.cell, dtype=np.float64), float(network.shear_shift))
        return w[:, 0].copy(), w[:, 1].copy()
    x, y = network.positions[:, 0], network.positions[:, 1]
    r = network.radii
    walls = network.meta.get("walls") if isinstance(network.meta, dict) else None
    if walls is not None and np.shape(walls) == (4,):
        x0, x1, y0, y1 = (float(v) for v in walls)
    else:
        x0, x1, y0, y1 = (x - r).min(), (x + r).max(), (y - r).min(), (y + r).max()
    gap = float(r.mean())
    near = np.column_stack([x - r <= x0 + gap, x + r >= x1 - gap,
                            y - r <= y0 + gap, y + r >= y1 - gap])
    cl = np.repeat(np.arange(c), np.diff(offsets))
    hit = np.zeros((c, 4), dtype=bool)
    for side in range(4):
        hit[cl[near[members, side]], side] = True
    return hit[:, 0] & hit[:, 1], hit[:, 2] & hit[:, 3]


def rigid_skeleton(network, clusters):
    """The network of the rigid-cluster contacts alone (all particles kept).

    Parameters
    ----------
    network : ContactNetwork
        The network that ``clusters`` was computed on.
    clusters : RigidClusters

    Returns
    -------
    ContactNetwork
        Same particles, ids and cell; the contacts (with their forces and normals) whose
        ``contact_label`` is not -1.
    """
    if len(clusters.contact_label) != network.n_contacts or \
            len(clusters.particle_label) != network.n_particles:
        raise InputError("the rigid clusters were computed on another network",
                         network.source)
    from .network import ContactNetwork

    keep = clusters.contact_label >= 0
    sub = ContactNetwork(
        network.positions, network.radii, network.contacts[keep],
        normal_force=None if network.normal_force is None else network.normal_force[keep],
        shear_force=None if network.shear_force is None else network.shear_force[keep],
        ids=network.ids, cell=network.cell, shear_shift=network.shear_shift,
        normals=None if network.normals is None else network.normals[keep],
        source=network.source)
    sub.meta = dict(network.meta) if isinstance(network.meta, dict) else {}
    sub.meta.pop("sliding", None)
    return sub


def rigid_skeleton_loops(network, clusters=None, **options):
    """The loops of the rigid skeleton: the faces of the rigid-cluster contacts alone.

    Parameters
    ----------
    network : ContactNetwork
    clusters : RigidClusters, optional
        Default: ``rigid_clusters(network, **options)``.
    **options
        Passed to :func:`rigid_clusters` when ``clusters`` is not given.

    Returns
    -------
    mesoloop.network.Loops
        As :func:`mesoloop.network.find_loops` on :func:`rigid_skeleton` (the paper's
        L3..L6+ by ``loops.types``; :func:`mesoloop.indexes.loop_indexes` for the indexes).
    """
    from .network import find_loops

    if clusters is None:
        clusters = rigid_clusters(network, **options)
    return find_loops(rigid_skeleton(network, clusters))

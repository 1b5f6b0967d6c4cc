"""Force chains: particle stresses and the quasi-linear paths of highly stressed particles.

The criterion is that of Peters, Muthuswamy, Wibowo and Tordesillas, Phys. Rev. E 72,
041307 (2005)::

    chains = force_chains(net)          # needs the network's contact forces
    chains.n_chains, chains.particles   # per chain: particle indices along the path
    image = draw_chains(net, chains)    # chains in red over the contact-network image

Particle stress (compression positive, the project's convention), for a disk p of area
``A_p = pi R_p^2`` and thickness ``t``::

    sigma_p = -(1 / (A_p t)) sum_c sym(r_c (x) f_c)

``r_c`` goes from the centre to the contact point (at ``R - overlap / 2`` along the branch
for two disks, at the wall for a wall contact), ``f_c`` is the force *on* p. A disk held
between two others along y has a positive ``sigma_yy``. The tensor is symmetrised: it is
symmetric for a particle in moment equilibrium, and the antisymmetric rest is the
unbalanced torque.

The chains
----------
1. A particle is *highly stressed* when its major principal stress (the larger eigenvalue
   of ``sigma_p``) exceeds the mean major principal stress of all the network's particles
   (those without contacts count, with zero stress).
2. A contact between two highly stressed particles i and j is a *candidate link* when the
   branch i -> j lies within ``alpha`` of i's major principal direction and of j's (both
   directions are axes: a branch on either side of the particle qualifies).
3. Each particle has two sides along its major axis. On each side it keeps the one
   candidate link best aligned with that axis (largest ``|cos|``; equal ones: the partner
   of the smaller index). A link is kept when both of its particles keep it. So a particle
   has at most two links, one on each side, and branching is resolved by alignment.
4. The chains are the connected sets of kept links with at least ``min_particles`` (3)
   particles. They share no particle. A set whose particles all have two links is a closed
   chain (``closed``); it needs turns of under 90 degrees at five or more particles and is
   rare.

Walls are never chain members: a chain ends at its last particle. Wall contacts enter the
stresses of the particles touching them where the network carries them (the ``meta`` of a
mesoloop snapshot: ``wall_contacts``, ``wall_normal_force``, ``wall_shear_force``,
``walls``); without them a particle at a wall is stressed by its disk contacts alone.

Per chain: its particles (ordered along the path), their number, the path length (sum of
the branch lengths, in the network's unit), the mean major principal stress of its
particles, and its orientation: the major axis of its branches' fabric (the leading
eigenvector of ``sum b (x) b`` over its unit branches), an angle in [0, 180) degrees
counter-clockwise from x. For a straight chain that is its direction.
"""

from dataclasses import dataclass

import numpy as np

from .config import AnalysisConfig
from .errors import InputError
from .rundir import CHAIN_COLUMNS

__all__ = ["ForceChains", "force_chains", "particle_stress", "principal_stresses",
           "draw_chains", "CHAIN_COLUMNS"]



def _wall_arrays(network):
    """The network's wall contacts as (particles, lever vectors, forces on the particles)."""
    meta = getattr(network, "meta", {}) or {}
    need = ("wall_contacts", "wall_normal_force", "walls")
    if not all(k in meta for k in need):
        return None
    pairs = np.asarray(meta["wall_contacts"], dtype=np.int64).reshape(-1, 2)
    if not len(pairs):
        return None
    fn = np.asarray(meta["wall_normal_force"], dtype=np.float64)
    fs = np.asarray(meta.get("wall_shear_force", np.zeros(len(pairs))), dtype=np.float64)
    walls = np.asarray(meta["walls"], dtype=np.float64)
    if fn.shape != (len(pairs),) or fs.shape != (len(pairs),) or walls.shape != (4,):
        raise InputError("the wall contacts and their forces have different lengths",
                         network.source)
    p, w = pairs[:, 0], pairs[:, 1]
    if (p < 0).any() or (p >= network.n_particles).any() or (w < 0).any() or (w > 3).any():
        raise InputError("a wall contact names a particle or wall out of range",
                         network.source)
    # outward normal of each wall as seen from the particle: 0 left, 1 right, 2 bottom, 3 top
    nrm = np.array([[-1.0, 0.0], [1.0, 0.0], [0.0, -1.0], [0.0, 1.0]])[w]
    pos = network.positions[p]
    gap = np.where(w == 0, pos[:, 0] - walls[0],
                   np.where(w == 1, walls[1] - pos[:, 0],
                            np.where(w == 2, pos[:, 1] - walls[2], walls[3] - pos[:, 1])))
    lever = nrm * gap[:, None]
    # the force of the wall on the particle: normal along -n, shear along t = (-n_y, n_x)
    t = np.column_stack([-nrm[:, 1], nrm[:, 0]])
    force = -fn[:, None] * nrm + fs[:, None] * t
    return p, lever, force


def particle_stress(network, *, walls=True, thickness=1.0):
    """Stress tensor of every particle from its contact forces (compression positive).

    Parameters
    ----------
    network : ContactNetwork
        With ``normal_force`` (N, compression positive) and optionally ``shear_force``
        (N, the force of j on i along ``t = (-n_y, n_x)``, ``n`` from i to j; zero when
        absent).
    walls : bool
        Add the wall contacts where the network carries them (see the module notes).
    thickness : float
        Thickness t of the disks, m (1 m: 2D forces per unit thickness).

    Returns
    -------
    ndarray, shape (N, 2, 2)
        ``sigma_p`` in Pa for forces in N and lengths in m, symmetric; zero for a particle
        without contacts.

    Raises
    ------
    InputError
        The network has no normal forces.
    """
    if network.normal_force is None:
        raise InputError("force chains need the contact forces (normal_force)",
                         network.source)
    if not thickness > 0:
        raise InputError(f"thickness must be positive, got {thickness}", "thickness")
    n = network.n_particles
    acc = np.zeros((n, 2, 2))
    if network.n_contacts:
        i, j = network.contacts[:, 0], network.contacts[:, 1]
        bv = network.branch_vectors
        d = np.hypot(bv[:, 0], bv[:, 1])
        u = bv / d[:, None]
        t = np.column_stack([-u[:, 1], u[:, 0]])
        fn = network.normal_force
        fs = network.shear_force if network.shear_force is not None else np.zeros_like(fn)
        f_i = -fn[:, None] * u + fs[:, None] * t  # force of j on i
        half_overlap = 0.5 * (network.radii[i] + network.radii[j] - d)
        r_i = u * (network.radii[i] - half_overlap)[:, None]
        r_j = -u * (network.radii[j] - half_overlap)[:, None]
        # on j: lever -r_j direction and force -f_i
        for k, (a, b) in enumerate(((0, 0), (0, 1), (1, 0), (1, 1))):
            acc[:, a, b] += np.bincount(i, weights=r_i[:, a] * f_i[:, b], minlength=n)
            acc[:, a, b] += np.bincount(j, weights=r_j[:, a] * -f_i[:, b], minlength=n)
    if walls:
        wall = _wall_arrays(network)
        if wall is not None:
            p, lever, force = wall
            for a in range(2):
                for b in range(2):
                    acc[:, a, b] += np.bincount(p, weights=lever[:, a] * force[:, b],
                                                minlength=n)
    area = np.pi * network.radii**2 * float(thickness)
    sigma = -acc / area[:, None, None]
    return 0.5 * (sigma + np.transpose(sigma, (0, 2, 1)))


def principal_stresses(stress):
    """Major and minor principal stresses and the major direction of 2x2 tensors.

    Parameters
    ----------
    stress : ndarray, shape (N, 2, 2)
        Symmetric tensors (compression positive).

    Returns
    -------
    major, minor : ndarray, shape (N,)
        The larger and the smaller eigenvalue, in the unit of ``stress``.
    angle : ndarray, shape (N,)
        Direction of the major principal stress, radians in [0, pi) counter-clockwise from
        x (0 where the tensor is isotropic).
    """
    s = np.asarray(stress, dtype=np.float64)
    sxx, syy, sxy = s[:, 0, 0], s[:, 1, 1], 0.5 * (s[:, 0, 1] + s[:, 1, 0])
    centre = 0.5 * (sxx + syy)
    radius = np.hypot(0.5 * (sxx - syy), sxy)
    angle = np.mod(0.5 * np.arctan2(2.0 * sxy, sxx - syy), np.pi)
    return centre + radius, centre - radius, angle


@dataclass(frozen=True)
class ForceChains:
    """The force chains of a network and the particle stresses they come from.

    Attributes
    ----------
    stress : ndarray, shape (N, 2, 2)
        Particle stress tensors, Pa, compression positive (:func:`particle_stress`).
    major_stress : ndarray, shape (N,)
        Major principal stress of each particle, Pa.
    major_angle : ndarray, shape (N,)
        Its direction, radians in [0, pi) counter-clockwise from x.
    threshold : float
        The mean major principal stress over all particles, Pa: particles above it are
        highly stressed.
    high : ndarray of bool, shape (N,)
    alpha : float
        Largest angle between a link and its particles' major directions, degrees.
    offsets : ndarray of int, shape (C+1,)
        ``members[offsets[k]:offsets[k+1]]`` are the particles of chain ``k`` along its path.
    members : ndarray of int
        Particle indices, chain after chain.
    path_length : ndarray, shape (C,)
        Sum of the branch lengths along each chain, unit of the positions.
    mean_stress : ndarray, shape (C,)
        Mean major principal stress of each chain's particles, Pa.
    orientation : ndarray, shape (C,)
        Major axis of each chain's branches, degrees in [0, 180) counter-clockwise from x.
    closed : ndarray of bool, shape (C,)
        The chain is a cycle (each particle has two links).
    ids : ndarray of int, shape (N,)
        The network's particle ids.
    """

    stress: np.ndarray
    major_stress: np.ndarray
    major_angle: np.ndarray
    threshold: float
    high: np.ndarray
    alpha: float
    offsets: np.ndarray
    members: np.ndarray
    path_length: np.ndarray
    mean_stress: np.ndarray
    orientation: np.ndarray
    closed: np.ndarray
    ids: np.ndarray

    def __len__(self):
        return len(self.path_length)

    @property
    def n_chains(self):
        """Number of chains."""
        return len(self)

    @property
    def n_particles(self):
        """Particles of each chain, shape (C,)."""
        return np.diff(self.offsets)

    @property
    def particles(self):
        """Particle indices of each chain, along its path, as a list of arrays."""
        return np.split(self.members, self.offsets[1:-1]) if len(self) else []

    @property
    def in_chain(self):
        """Boolean (N,): the particle belongs to a chain."""
        mask = np.zeros(len(self.major_stress), dtype=bool)
        mask[self.members] = True
        return mask

    def angle_to_axis(self, axis=90.0):
        """Angle of each chain to an axis, degrees in [0, 90].

        Parameters
        ----------
        axis : float
            The axis' direction in degrees from x (90: y, the loading axis of the biaxial
            test, whose top wall moves).

        Returns
        -------
        (n_chains,) float64 ndarray
            Degrees in [0, 90].
        """
        d = np.abs(np.mod(self.orientation - float(axis), 180.0))
        return np.minimum(d, 180.0 - d)

    def summary(self, axis=90.0):
        """The chain columns of ``indexes.csv`` (:data:`CHAIN_COLUMNS`).

        Parameters
        ----------
        axis : float
            The axis of ``chain_angle_to_axis``, degrees from x (90: the loading axis).

        Returns
        -------
        dict
            ``n_chains``; ``chain_particle_fraction`` (particles in chains over all
            particles); ``chain_mean_particles`` and ``chain_mean_length`` (mean number of
            particles and mean path length, unit of the positions); ``chain_stress_ratio``
            (mean major stress of the chain particles over that of all particles);
            ``chain_angle_to_axis`` (mean angle of the chains to ``axis``, degrees). NaN
            where there is no chain (or no stress).
        """
        n = len(self.major_stress)
        nan = float("nan")
        has = len(self) > 0
        mean_all = float(self.major_stress.mean()) if n else nan
        chain_stress = float(self.major_stress[self.members].mean()) if has else nan
        return {
            "n_chains": int(len(self)),
            "chain_particle_fraction": float(len(self.members) / n) if n else nan,
            "chain_mean_particles": float(self.n_particles.mean()) if has else nan,
            "chain_mean_length": float(self.path_length.mean()) if has else nan,
            "chain_stress_ratio": chain_stress / mean_all if has and mean_all > 0 else nan,
            "chain_angle_to_axis": float(self.angle_to_axis(axis).mean()) if has else nan,
        }

    def columns(self):
        """The chain table (one row a chain) as ``(name, values)`` pairs: ``chain_id,
        n_particles, path_length, mean_stress, orientation, closed, particles`` (the ids
        along the path), for :func:`mesoloop._csv.write_columns`.

        Returns
        -------
        list of (str, ndarray)
            One value per chain in each column; ``particles`` an id list per chain.
        """
        from ._csv import IdLists

        return [
            ("chain_id", np.arange(len(self), dtype=np.int64)),
            ("n_particles", self.n_particles.astype(np.int64)),
            ("path_length", self.path_length),
            ("mean_stress", self.mean_stress),
            ("orientation", self.orientation),
            ("closed", self.closed),
            ("particles", IdLists(self.offsets, self.ids[self.members])),
        ]


def _best_per_side(part, side, score, other, contact, n):
    """For each (particle, side), the contact of the best half-edge (or -1)."""
    best = np.full(2 * n, -1, dtype=np.int64)
    if not len(part):
        return best
    slot = 2 * part + side
    # best first within a slot: largest score, then smallest partner index
    order = np.lexsort((other, -score, slot))
    first = np.ones(len(order), dtype=bool)
    first[1:] = slot[order][1:] != slot[order][:-1]
    best[slot[order][first]] = contact[order][first]
    return best


def force_chains(network, *, alpha=45.0, min_particles=3, walls=True, thickness=1.0):
    """Force chains by the criterion of Peters et al. (2005); see the module notes.

    Parameters
    ----------
    network : ContactNetwork
        With contact forces (``normal_force``; ``shear_force`` where known).
    alpha : float
        Largest angle, in degrees (0 < alpha < 90), between a link and the major principal
        directions of its two particles. Peters et al. use 45.
    min_particles : int
        Fewest particles in a chain (at least 2; Peters et al.: 3).
    walls : bool
        Wall contacts in the particle stresses where the network carries them.
    thickness : float
        Disk thickness, m (the stresses' unit is Pa for N and m).

    Returns
    -------
    ForceChains

    Raises
    ------
    InputError
        No contact forces, or an option out of range.
    """
    alpha = float(alpha)
    if not 0.0 < alpha < 90.0:
        raise InputError(f"alpha must be between 0 and 90 degrees, got {alpha:g}", "alpha")
    if int(min_particles) != min_particles or min_particles < 2:
        raise InputError(f"min_particles must be an integer of at least 2, got "
                         f"{min_particles}", "min_particles")
    stress = particle_stress(network, walls=walls, thickness=thickness)
    major, _, angle = principal_stresses(stress)
    n = network.n_particles
    threshold = float(major.mean()) if n else float("nan")
    high = major > threshold
    axis = np.column_stack([np.cos(angle), np.sin(angle)])

    c = network.contacts
    keep_links = np.zeros(len(c), dtype=bool)
    if len(c):
        i, j = c[:, 0], c[:, 1]
        bv = network.branch_vectors
        u = bv / np.hypot(bv[:, 0], bv[:, 1])[:, None]
        cos_i = np.einsum("ij,ij->i", u, axis[i])
        cos_j = -np.einsum("ij,ij->i", u, axis[j])  # branch j -> i on j's axis
        lim = np.cos(np.radians(alpha))
        cand = high[i] & high[j] & (np.abs(cos_i) >= lim) & (np.abs(cos_j) >= lim)
        k = np.flatnonzero(cand)
        part = np.concatenate([i[k], j[k]])
        other = np.concatenate([j[k], i[k]])
        side = np.concatenate([cos_i[k] < 0, cos_j[k] < 0]).astype(np.int64)
        score = np.abs(np.concatenate([cos_i[k], cos_j[k]]))
        contact = np.concatenate([k, k])
        best = _best_per_side(part, side, score, other, contact, n)
        ok_i = best[2 * i[k] + (cos_i[k] < 0)] == k
        ok_j = best[2 * j[k] + (cos_j[k] < 0)] == k
        keep_links[k[ok_i & ok_j]] = True

    chains = _trace(network, np.flatnonzero(keep_links), int(min_particles))
    offsets, members, length, closed, fabric_angle = chains
    mean_stress = np.array([major[members[a:b]].mean()
                            for a, b in zip(offsets[:-1], offsets[1:])], dtype=np.float64)
    return ForceChains(stress=stress, major_stress=major, major_angle=angle,
                       threshold=threshold, high=high, alpha=alpha, offsets=offsets,
                       members=members, path_length=length, mean_stress=mean_stress,
                       orientation=fabric_angle, closed=closed, ids=network.ids.copy())


def _trace(network, links, min_particles):
    """Order the particles of each set of links (paths, or cycles) along the path."""
    n = network.n_particles
    c = network.contacts[links]
    bv = network.branch_vectors[links]
    # the (at most two) links of each particle
    nb = np.full((n, 2), -1, dtype=np.int64)
    deg = np.zeros(n, dtype=np.int64)
    for e, (a, b) in enumerate(c):
        nb[a, deg[a]] = e
        deg[a] += 1
        nb[b, deg[b]] = e
        deg[b] += 1
    seen = np.zeros(n, dtype=bool)
    offsets, members, lengths, closed, angles = [0], [], [], [], []
    # paths from their ends first (in index order), then what is left is cycles
    starts = [p for p in range(n) if deg[p] == 1] + [p for p in range(n) if deg[p] == 2]
    for s in starts:
        if seen[s]:
            continue
        path, edges = [s], []
        seen[s] = True
        p, came = s, -1
        while True:
            nxt = [e for e in nb[p][:deg[p]] if e != came]
            if not nxt:
                break
            e = nxt[0]
            q = c[e, 1] if c[e, 0] == p else c[e, 0]
            edges.append(e)
            if seen[q]:
                break  # back at the start of a cycle
            seen[q] = True
            path.append(q)
            p, came = q, e
        if len(path) < min_particles:
            continue
        is_closed = deg[s] == 2
        u = bv[edges] / np.hypot(bv[edges, 0], bv[edges, 1])[:, None]
        fab = u.T @ u
        w, v = np.linalg.eigh(fab)
        major = v[:, np.argmax(w)]
        members.extend(path)
        offsets.append(len(members))
        lengths.append(float(np.hypot(bv[edges, 0], bv[edges, 1]).sum()))
        closed.append(bool(is_closed))
        angles.append(float(np.degrees(np.mod(np.arctan2(major[1], major[0]), np.pi))))
    return (np.asarray(offsets, dtype=np.int64), np.asarray(members, dtype=np.int64),
            np.asarray(lengths, dtype=np.float64), np.asarray(closed, dtype=bool),
            np.asarray(angles, dtype=np.float64) % 180.0)


def draw_chains(network, chains, *, rendering=None,
                px_per_diameter=AnalysisConfig.px_per_diameter,
                line_width=AnalysisConfig.line_width, chain_width=None, colour=(214, 39, 40)):
    """The contact-network image with the force chains drawn over it.

    Parameters
    ----------
    network : ContactNetwork
    chains : ForceChains
        Of this network (:func:`force_chains`).
    rendering : mesoloop.network.Rendering, optional
        The network's image to draw on (default: :func:`mesoloop.network.render_network`
        with ``px_per_diameter`` and ``line_width``); its pixel mapping places the chains.
    px_per_diameter, line_width : float
        Scale and line width of the default rendering.
    chain_width : float, optional
        Width of the chain lines in pixels (default three times ``line_width``).
    colour : (int, int, int)
        RGB of the chains.

    Returns
    -------
    ndarray of uint8, shape (H, W, 3)
        RGB: the network in grey on white, the chains' branches in ``colour``.
    """
    from .network import render_network
    from .network._kernels import draw_segments

    if len(chains.major_stress) != network.n_particles:
        raise InputError("the chains are of another network (particle counts differ)",
                         network.source)
    if rendering is None:
        rendering = render_network(network, px_per_diameter=px_per_diameter,
                                   line_width=line_width)
    grey = 255.0 - 0.6 * (255.0 - rendering.image.astype(np.float64))
    width = 3.0 * float(line_width) if chain_width is None else float(chain_width)
    # the branches inside chains: consecutive particles of each chain (and the closing one)
    pairs = []
    for k, p in enumerate(chains.particles):
        pairs.extend(zip(p[:-1], p[1:]))
        if chains.closed[k]:
            pairs.append((p[-1], p[0]))
    h, w = rendering.image.shape
    cover = np.zeros((h, w), dtype=np.float32)
    if pairs:
        key = {(int(a), int(b)): e for e, (a, b) in enumerate(network.contacts)}
        rows = []
        for a, b in pairs:
            e = key.get((int(a), int(b)))
            if e is None:
                e = key[(int(b), int(a))]
            rows.append(e)
        rows = np.asarray(rows)
        start = network.positions[network.contacts[rows, 0]]
        p0 = rendering.world_to_pixel(start)
        p1 = rendering.world_to_pixel(start + network.branch_vectors[rows])
        draw_segments(cover, p0, p1, np.full(len(rows), width), True)
    rgb = np.empty((h, w, 3), dtype=np.float64)
    for ch in range(3):
        rgb[..., ch] = grey * (1.0 - cover) + colour[ch] * cover
    return np.round(rgb).astype(np.uint8)

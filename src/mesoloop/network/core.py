"""The contact network: particles, contacts, and what follows from them alone."""

import numpy as np

from ..errors import InputError

__all__ = ["ContactNetwork", "rattler_mask"]

#: Largest coordinate magnitude accepted: differences of coordinates, their squares and the
#: products in areas and orientation tests (up to about 8 x^2, summed over many branches)
#: must stay far inside the float range (1.8e308).
MAX_COORDINATE = 2.0**500
#: Smallest radius accepted: its square (and a branch's) must not underflow (2.2e-308).
MIN_LENGTH = 2.0**-500
#: Centres closer than this fraction of the two radii are one particle given twice (a
#: zero-length branch has no direction, so no angular order and no loops).
COINCIDENT = 1e-6


def _as_float_array(value, name, shape_tail, source):
    try:
        arr = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError):
        raise InputError(f"{name} must be numeric", source) from None
    if arr.ndim != 1 + len(shape_tail) or arr.shape[1:] != shape_tail:
        want = "(N, 2)" if shape_tail else "(N,)"
        raise InputError(f"{name} must have shape {want}, got {arr.shape}", source)
    if not np.all(np.isfinite(arr)):
        k = int(np.flatnonzero((~np.isfinite(arr.reshape(len(arr), -1))).any(axis=1))[0])
        raise InputError(f"{name} has a NaN or infinite value (row {k})", source)
    return np.ascontiguousarray(arr)


class ContactNetwork:
    """A 2D contact network: disks and the contacts between them.

    Parameters
    ----------
    positions : array_like, shape (N, 2)
        Particle centres (x to the right, y up), in metres or any consistent unit.
    radii : array_like, shape (N,)
        Particle radii, same unit as ``positions``; all > 0.
    contacts : array_like of int, shape (M, 2)
        Particle-particle contacts as pairs of *indices* into ``positions`` (0 .. N-1).
        Each contact is given once; order within a pair is free.
    normal_force, shear_force : array_like, shape (M,), optional
        Contact forces in N (per unit thickness in 2D), in the order of ``contacts``.
    ids : array_like of int, shape (N,), optional
        The user's particle ids (default ``0 .. N-1``); reported for rattlers and loops.
    cell : (float, float), optional
        Periodic cell lengths ``(Lx, Ly)``; the cell is ``[x0, x0+Lx) x [y0, y0+Ly)`` for any
        origin, since only differences are used. ``None`` for an open network.
    shear_shift : float, optional
        Lees-Edwards offset: the image above the cell is moved by ``+shear_shift`` in x.
    normals : array_like, shape (M, 2), optional
        Unit contact normals from ``contacts[:, 0]`` to ``contacts[:, 1]``. Where given, the
        branch *directions* come from them (needed across a sheared periodic boundary) and
        only the length from the (Lees-Edwards) minimum image.
    source : str, optional
        Where the data came from, named in error messages.

    Notes
    -----
    Validation is strict: NaN coordinates, non-positive radii, a particle in contact with
    itself, indices out of range, repeated contacts, coordinates or radii whose squares
    would leave the float range (magnitudes above :data:`MAX_COORDINATE`, radii below
    :data:`MIN_LENGTH`) and touching particles whose centres coincide (closer than
    :data:`COINCIDENT` times the sum of their radii) raise :class:`mesoloop.InputError`.
    """

    def __init__(self, positions, radii, contacts, *, normal_force=None, shear_force=None,
                 ids=None, cell=None, shear_shift=0.0, normals=None, source=None):
        self.source = source
        self.positions = _as_float_array(positions, "positions", (2,), source)
        n = len(self.positions)
        self.radii = _as_float_array(radii, "radii", (), source)
        if len(self.radii) != n:
            raise InputError(f"radii has {len(self.radii)} values for {n} particles", source)
        if n and self.radii.min() <= 0:
            k = int(np.argmin(self.radii))
            raise InputError(f"radius of particle {k} is {self.radii[k]:g}, must be > 0",
                             source)

        self.contacts = c = _checked_contacts(contacts, n, source)
        m = len(c)

        self.normal_force = None if normal_force is None else \
            _as_float_array(normal_force, "normal_force", (), source)
        self.shear_force = None if shear_force is None else \
            _as_float_array(shear_force, "shear_force", (), source)
        for name in ("normal_force", "shear_force"):
            arr = getattr(self, name)
            if arr is not None and len(arr) != m:
                raise InputError(f"{name} has {len(arr)} values for {m} contacts", source)

        self.ids = np.arange(n, dtype=np.int64) if ids is None else \
            _checked_ids(ids, n, source)
        self.cell = None if cell is None else _checked_cell(cell, source)
        self.shear_shift = float(shear_shift)
        self.normals = None if normals is None else _checked_normals(normals, m, source)

        self._check_magnitudes()
        self.branch_vectors = self._branch_vectors()
        self._check_branch_lengths()
        self._rattler_mask = None
        #: Set by the readers: wall contacts left out, contacts merged from both directions.
        self.n_wall_contacts = 0
        self.n_merged_contacts = 0
        #: Extra data of the source (e.g. a snapshot's strains), a dict.
        self.meta = {}

    # -- geometry -------------------------------------------------------------------------
    def _check_magnitudes(self):
        """Refuse numbers whose squares the geometry cannot hold in a float."""
        src = self.source
        if self.n_particles:
            big = np.abs(self.positions).max(axis=1)
            k = int(np.argmax(big))
            if big[k] > MAX_COORDINATE:
                raise InputError(f"particle id {self.ids[k]} has a coordinate of magnitude "
                                 f"{big[k]:.3g}, beyond {MAX_COORDINATE:.3g}, where squared "
                                 "distances leave the float range (rescale the data)", src)
            for name, bad in (("large", self.radii > MAX_COORDINATE),
                              ("small", self.radii < MIN_LENGTH)):
                if bad.any():
                    k = int(np.flatnonzero(bad)[0])
                    raise InputError(f"particle id {self.ids[k]} has radius "
                                     f"{self.radii[k]:.3g}, too {name} for its square to be a "
                                     "float (rescale the data)", src)
        if self.cell is not None and (self.cell.max() > MAX_COORDINATE
                                      or abs(self.shear_shift) > MAX_COORDINATE):
            raise InputError(f"the periodic cell {self.cell.tolist()} (shift "
                             f"{self.shear_shift:g}) is beyond {MAX_COORDINATE:.3g}, where "
                             "squared distances leave the float range", src)

    def _check_branch_lengths(self):
        """Refuse contacts between coincident centres (a branch of no length)."""
        if not self.n_contacts:
            return
        i, j = self.contacts[:, 0], self.contacts[:, 1]
        length = np.hypot(self.branch_vectors[:, 0], self.branch_vectors[:, 1])
        bad = np.flatnonzero(length <= COINCIDENT * (self.radii[i] + self.radii[j]))
        if len(bad):
            k = int(bad[0])
            raise InputError(f"particles {self.ids[i[k]]} and {self.ids[j[k]]} are in contact "
                             f"with centres {length[k]:.3g} apart (radii {self.radii[i[k]]:.3g} "
                             f"and {self.radii[j[k]]:.3g}): coincident particles have no "
                             "branch between them", self.source)

    def minimum_image(self, d):
        """Map separation vectors ``d`` (K, 2) to their (Lees-Edwards) minimum image.

        Parameters
        ----------
        d : (K, 2) array_like
            Separation vectors, in the network's length unit.

        Returns
        -------
        (K, 2) float64 ndarray
            A copy; in a periodic cell each vector is shifted by whole cell lengths (and
            the shear shift per y period) to the shortest image, in an open network as
            given.
        """
        d = np.array(d, dtype=np.float64, copy=True)
        if self.cell is None:
            return d
        lx, ly = self.cell
        ky = np.round(d[:, 1] / ly)
        d[:, 1] -= ky * ly
        d[:, 0] -= ky * self.shear_shift
        d[:, 0] -= np.round(d[:, 0] / lx) * lx
        return d

    def _branch_vectors(self):
        i, j = self.contacts[:, 0], self.contacts[:, 1]
        d = self.minimum_image(self.positions[j] - self.positions[i])
        if self.normals is None:
            return d
        # Direction from the normal; length from the separation along it. Across a sheared
        # boundary with an unknown or drifting offset the separation's direction is wrong,
        # but its projection on the true normal stays close to the true distance.
        length = np.abs(np.einsum("ij,ij->i", d, self.normals))
        fallback = self.radii[i] + self.radii[j]
        length = np.where((length > 0.25 * fallback) & (length < 2.0 * fallback), length,
                          fallback)
        return self.normals * length[:, None]

    # -- counts ---------------------------------------------------------------------------
    @property
    def n_particles(self):
        """Number of particles N."""
        return len(self.positions)

    @property
    def n_contacts(self):
        """Number of particle-particle contacts M."""
        return len(self.contacts)

    @property
    def degree(self):
        """Contacts per particle, shape (N,)."""
        return np.bincount(self.contacts.ravel(), minlength=self.n_particles)

    @property
    def coordination_number(self):
        """Z = 2 Nc / Np over all particles (rattlers included)."""
        return 2.0 * self.n_contacts / self.n_particles if self.n_particles else 0.0

    def _rattlers(self):
        if self._rattler_mask is None:
            self._rattler_mask = rattler_mask(self.contacts, self.n_particles)
        return self._rattler_mask

    @property
    def rattler_mask(self):
        """Boolean (N,): particles removed by iterative pruning of those with < 2 contacts."""
        return self._rattlers().copy()

    @property
    def rattlers(self):
        """Ids of the rattlers (see :attr:`rattler_mask`), sorted."""
        return np.sort(self.ids[self._rattlers()])

    @property
    def n_rattlers(self):
        """Number of rattlers."""
        return int(self._rattlers().sum())

    @property
    def backbone_contacts(self):
        """Boolean (M,): contacts between two non-rattlers."""
        r = self._rattlers()
        return ~(r[self.contacts[:, 0]] | r[self.contacts[:, 1]]) if self.n_contacts else \
            np.zeros(0, dtype=bool)

    @property
    def mechanical_coordination_number(self):
        """Z_m = 2 Nc' / Np' with rattlers (and the contacts they carry) removed."""
        n = self.n_particles - self.n_rattlers
        return 2.0 * int(self.backbone_contacts.sum()) / n if n else 0.0

    def n_components(self):
        """Connected components of the contact graph, isolated particles included.

        Returns
        -------
        int
            0 for a network without particles.
        """
        from scipy.sparse import coo_matrix
        from scipy.sparse.csgraph import connected_components

        n = self.n_particles
        g = coo_matrix((np.ones(self.n_contacts), (self.contacts[:, 0], self.contacts[:, 1])),
                       shape=(n, n))
        return int(connected_components(g, directed=False)[0]) if n else 0

    def __repr__(self):
        per = "" if self.cell is None else f", cell={tuple(self.cell.tolist())}"
        return f"ContactNetwork(n_particles={self.n_particles}, n_contacts={self.n_contacts}{per})"


def rattler_mask(contacts, n_particles):
    """Rattlers: particles removed by iteratively peeling those with fewer than 2 contacts.

    Parameters
    ----------
    contacts : ndarray of int, shape (M, 2)
        Contact pairs as particle indices (0 .. n_particles - 1), each contact once.
    n_particles : int

    Returns
    -------
    ndarray of bool, shape (n_particles,)
        True for the rattlers (dangling chains included).
    """
    from ._kernels import prune

    return prune(int(n_particles), np.ascontiguousarray(contacts))


# -- the constructor's checks ------------------------------------------------------------

def _checked_contacts(contacts, n, source):
    """Contacts as an (M, 2) int64 array of distinct pairs of distinct indices in 0..n-1."""
    c = np.asarray(contacts)
    if c.size == 0:
        c = np.zeros((0, 2), dtype=np.int64)
    if c.ndim != 2 or c.shape[1] != 2:
        raise InputError(f"contacts must have shape (M, 2), got {c.shape}", source)
    if not np.issubdtype(c.dtype, np.integer):
        if not np.all(np.isfinite(c)) or not np.all(c == np.round(c)):
            raise InputError("contacts must be integer particle indices", source)
    c = np.ascontiguousarray(c, dtype=np.int64)
    if not len(c):
        return c
    bad = np.flatnonzero((c < 0).any(axis=1) | (c >= n).any(axis=1))
    if len(bad):
        raise InputError(f"contact {bad[0]} refers to particle index "
                         f"{c[bad[0]].tolist()} outside 0..{n - 1}", source)
    selfc = np.flatnonzero(c[:, 0] == c[:, 1])
    if len(selfc):
        raise InputError(f"contact {selfc[0]}: particle {c[selfc[0], 0]} is in contact "
                         "with itself", source)
    key = np.sort(c, axis=1)
    _, first, counts = np.unique(key[:, 0] * n + key[:, 1], return_index=True,
                                 return_counts=True)
    if counts.max() > 1:
        k = int(np.sort(first[counts > 1])[0])
        raise InputError(f"contact {key[k].tolist()} is given more than once", source)
    return c


def _checked_ids(ids, n, source):
    ids = np.asarray(ids, dtype=np.int64)
    if ids.shape != (n,):
        raise InputError(f"ids must have shape ({n},), got {ids.shape}", source)
    uniq, counts = np.unique(ids, return_counts=True)
    if len(uniq) != n:
        raise InputError(f"particle id {uniq[counts > 1][0]} appears more than once", source)
    return ids


def _checked_cell(cell, source):
    cell = np.asarray(cell, dtype=np.float64)
    if cell.shape != (2,) or not np.all(np.isfinite(cell)) or cell.min() <= 0:
        raise InputError(f"periodic cell must be two positive lengths, got {cell}", source)
    return cell


def _checked_normals(normals, m, source):
    """Unit normals, one per contact (normalised again: the files keep a few digits)."""
    nrm = _as_float_array(normals, "normals", (2,), source)
    if len(nrm) != m:
        raise InputError(f"normals has {len(nrm)} rows for {m} contacts", source)
    norm = np.hypot(nrm[:, 0], nrm[:, 1])
    if m and np.abs(norm - 1).max() > 1e-3:
        raise InputError("normals must be unit vectors", source)
    return nrm / np.where(norm > 0, norm, 1)[:, None]

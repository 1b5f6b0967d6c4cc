"""PeGS2 ``contactDetect`` output: the ``*_contacts.mat`` file of one frame.

``contactDetect`` saves a MATLAB 5 file holding ``particle``, a 1 x N struct array with
(among others) the fields ``id``, ``x``, ``y`` (centre, image pixels, rows growing
downwards), ``r`` (radius, pixels) and ``neighbours`` (the ids of the particles it
touches; -1 is a wall). Every contact between two particles is listed by both; walls are
counted and left out, as by the other readers.
"""

from pathlib import Path

import numpy as np

from ..errors import InputError

__all__ = ["read_pegs_contacts"]


def read_pegs_contacts(path, *, scale=1.0):
    """Read a PeGS2 ``*_contacts.mat`` file (one frame) as a contact network.

    Parameters
    ----------
    path : str or os.PathLike
    scale : float
        Length per pixel of the result (default 1: pixels).

    Returns
    -------
    ContactNetwork
        Positions ``(x, -y) * scale`` (x right, y up: the mirror image of the photograph's
        rows, as the ``pegs`` tables are read), radii ``r * scale``;
        ``n_wall_contacts`` counts the contacts to walls.

    Raises
    ------
    InputError
        Not a MATLAB file, no ``particle`` struct with ``id, x, y, r, neighbours``, a
        neighbour that is not a particle, or a contact listed by one side only.
    """
    from scipy.io import loadmat

    from .core import ContactNetwork
    from .readers import _finish, _merge_contacts

    path = Path(path)
    scale = float(scale)
    if not np.isfinite(scale) or scale <= 0:
        raise InputError(f"scale must be a positive length per pixel, got {scale}", "scale")
    if not path.is_file():
        raise InputError("no such file", path)
    try:
        mat = loadmat(str(path), squeeze_me=True, struct_as_record=False)
    except (ValueError, TypeError, OSError, NotImplementedError) as exc:
        raise InputError(f"not a MATLAB file that can be read ({exc})", path) from None
    parts = np.atleast_1d(mat.get("particle", np.array([])))
    need = ("id", "x", "y", "r", "neighbours")
    if parts.size == 0 or not all(hasattr(parts[0], f) for f in need):
        raise InputError("holds no 'particle' struct with fields id, x, y, r, neighbours "
                         "(a PeGS2 contactDetect file)", path)
    try:
        pid = np.array([int(p.id) for p in parts], np.int64)
        xy = np.array([(float(p.x), float(p.y)) for p in parts], np.float64)
        rad = np.array([float(p.r) for p in parts], np.float64)
        nb = [np.atleast_1d(np.asarray(p.neighbours, dtype=np.float64)) for p in parts]
    except (TypeError, ValueError):
        raise InputError("a particle's id, x, y, r or neighbours is not a number", path) \
            from None
    if not (np.all(np.isfinite(xy)) and np.all(rad > 0)):
        k = int(np.flatnonzero(~(np.isfinite(xy).all(axis=1) & (rad > 0)))[0])
        raise InputError(f"particle id {pid[k]} has a centre or radius that is not a "
                         "positive finite number", path)
    ci = np.concatenate([np.full(len(n), i, np.int64) for i, n in zip(pid, nb)])
    cj = np.concatenate(nb).astype(np.int64) if len(ci) else np.zeros(0, np.int64)
    pairs, _, n_wall, n_merged = _merge_contacts(ci, cj, pid, path, path)
    # every contact between particles is listed by both: one listed once is a broken file
    listed = {(a, b) for a, b in zip(ci.tolist(), cj.tolist()) if b >= 0}
    one_sided = [(a, b) for a, b in listed if (b, a) not in listed]
    if one_sided:
        a, b = one_sided[0]
        raise InputError(f"particle {a} lists {b} as a neighbour but {b} does not list {a}",
                         path)
    pos = np.column_stack([xy[:, 0], -xy[:, 1]]) * scale
    net = ContactNetwork(pos, rad * scale, pairs, ids=pid, source=str(path))
    return _finish(net, n_wall, n_merged)

"""Meso-structural indexes: number and area fractions of loop types (the paper's 3.3).

A loop with ``i`` sides is ``L_i``; loops with 6 or more sides form one group ``L6+``. The
number fraction of a type is ``omega_i = N_i / N_l`` and the area fraction
``A_i = S_i / S_T``, where ``N_l`` and ``S_T`` are the count and the area of all loops of the
four types. Loops with fewer than 3 sides (possible from images, or from degenerate walks)
are counted apart (``n_small``, ``area_small``) and are in neither denominator.
"""

import numpy as np

from .rundir import AREA_COLUMNS, LOOP_TYPES, NUMBER_COLUMNS

__all__ = ["LOOP_TYPES", "loop_types", "loop_indexes", "index_columns"]

_NAMES = np.array(["L<3", "L3", "L4", "L5", "L6+"])


def loop_types(sides):
    """Type label per loop from its side count.

    Parameters
    ----------
    sides : array_like of int, shape (L,)

    Returns
    -------
    ndarray of str, shape (L,)
        ``"L3"``, ``"L4"``, ``"L5"``, ``"L6+"``, or ``"L<3"`` for fewer than 3 sides.
    """
    s = np.asarray(sides, dtype=np.int64)
    return _NAMES[np.clip(s - 2, 0, 4)]


def loop_indexes(sides, area, include=None):
    """Number and area fractions of L3, L4, L5 and L6+.

    Parameters
    ----------
    sides : array_like of int, shape (L,)
        Side count of each loop (either definition; the caller says which).
    area : array_like of float, shape (L,)
        Area of each loop, any unit.
    include : array_like of bool, shape (L,), optional
        Loops to count (e.g. to leave out loops cut by an image border). Default: all.

    Returns
    -------
    dict
        ``n_loops`` (loops with >= 3 sides), ``n_small``, ``area_total``, ``area_small``,
        ``counts`` and ``areas`` per type, and ``number_fraction`` and ``area_fraction``
        keyed ``L3, L4, L5, L6+`` as fractions in [0, 1] (NaN when there is no loop).
    """
    s = np.asarray(sides, dtype=np.int64)
    a = np.asarray(area, dtype=np.float64)
    if s.shape != a.shape or s.ndim != 1:
        raise ValueError(f"sides {s.shape} and area {a.shape} must be 1-D of equal length")
    if include is not None:
        keep = np.asarray(include, dtype=bool)
        s, a = s[keep], a[keep]
    group = np.clip(s - 3, -1, 3)  # -1: fewer than 3 sides; 0..3: L3..L6+
    big = group >= 0
    counts = np.bincount(group[big], minlength=4)
    areas = np.bincount(group[big], weights=a[big], minlength=4)
    n_loops = int(counts.sum())
    total = float(areas.sum())
    nan = float("nan")
    return {
        "n_loops": n_loops,
        "n_small": int((~big).sum()),
        "area_total": total,
        "area_small": float(a[~big].sum()),
        "counts": dict(zip(LOOP_TYPES, counts.tolist())),
        "areas": dict(zip(LOOP_TYPES, areas.tolist())),
        "number_fraction": {t: (c / n_loops if n_loops else nan)
                            for t, c in zip(LOOP_TYPES, counts.tolist())},
        "area_fraction": {t: (x / total if total > 0 else nan)
                          for t, x in zip(LOOP_TYPES, areas.tolist())},
    }


def index_columns(indexes):
    """Flatten :func:`loop_indexes` output into the table columns used by ``stats``.

    Parameters
    ----------
    indexes : dict
        What :func:`loop_indexes` returns.

    Returns
    -------
    dict
        ``n_loops, n_small, omega_3, omega_4, omega_5, omega_6+, A_3, A_4, A_5, A_6+``
        (fractions in [0, 1]).
    """
    row = {"n_loops": indexes["n_loops"], "n_small": indexes["n_small"]}
    for t, col in zip(LOOP_TYPES, NUMBER_COLUMNS):
        row[col] = indexes["number_fraction"][t]
    for t, col in zip(LOOP_TYPES, AREA_COLUMNS):
        row[col] = indexes["area_fraction"][t]
    return row

"""Correlations of the measures beside the loops with the macro-mechanics."""

import numpy as np
import pandas as pd

__all__ = ["measure_correlations"]


def measure_correlations(frame, columns, targets=("q", "volumetric_strain")):
    """Pearson's r of each column with each target, over the rows where both are finite.

    Parameters
    ----------
    frame : pandas.DataFrame
        One row a snapshot (e.g. the rows of one method of ``indexes.csv``).
    columns : sequence of str
        The measures' columns present in ``frame``.
    targets : sequence of str
        The macro columns to correlate with.

    Returns
    -------
    pandas.DataFrame
        Index ``columns``; for each target ``r(<target>)`` and the rows used ``n``; NaN
        where a column is constant or has fewer than 3 rows with the target.
    """
    out = {}
    n_used = {}
    for t in targets:
        r = []
        for c in columns:
            x = pd.to_numeric(frame[c], errors="coerce").to_numpy(dtype=float)
            y = pd.to_numeric(frame[t], errors="coerce").to_numpy(dtype=float) \
                if t in frame else np.full(len(frame), np.nan)
            ok = np.isfinite(x) & np.isfinite(y)
            n_used[c] = int(ok.sum())
            if ok.sum() < 3 or np.ptp(x[ok]) == 0 or np.ptp(y[ok]) == 0:
                r.append(np.nan)
            else:
                r.append(float(np.corrcoef(x[ok], y[ok])[0, 1]))
        out[f"r({t})"] = r
    res = pd.DataFrame(out, index=list(columns))
    res["n"] = [n_used.get(c, 0) for c in columns]
    return res

"""The paper's Section 4 in one call: Pearson matrix, PCA/varimax, scores, regressions."""

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd

from .._io import provenance, write_csv, write_json
from ..config import AnalysisConfig
from ..errors import InputError
from ..rundir import PCA_FILE, REGRESSION_FILE
from .pca import MULTICOLLINEAR_R, PCAResult, PearsonResult, pca, pearson_matrix
from .regression import regress
from .table import STRAIN_COLUMNS, IndexTable

__all__ = ["Analysis", "analyse_table", "write_analysis", "OUTPUT_FILES"]

#: Files that :func:`write_analysis` writes (regression files once per macro column).
OUTPUT_FILES = (
    PCA_FILE,
    REGRESSION_FILE,
    "correlation.csv",
    "total_variance.csv",
    "unrotated_loadings.csv",
    "rotated_loadings.csv",
    "score_coefficients.csv",
    "scores.csv",
    "regression_summary.csv",
    "regression_<column>.csv",
    "fit_<column>.csv",
)


@dataclass(frozen=True)
class Analysis:
    """Everything Section 4 of the paper reports, for one table.

    Attributes
    ----------
    table : IndexTable
        The rows analysed (after any selection).
    pearson : PearsonResult
        Correlations of the eight indexes (Figure 16).
    pca : PCAResult
        Tables 3-6.
    regressions : dict of str to RegressionResult
        One per macro column present (eqs. 13-15, Tables 7-9, Figure 18).
    strain_scale : float
        Factor the strain columns were multiplied by before the regression (100 reports
        them in percent, as the paper's eqs. 13-14 do).
    """

    table: IndexTable
    pearson: PearsonResult
    pca: PCAResult
    regressions: dict
    strain_scale: float

    def pca_dict(self):
        """Contents of ``pca.json`` (without provenance).

        Returns
        -------
        dict
            :meth:`PCAResult.to_dict` with the multicollinearity threshold and pairs,
            ``n_rows``, the index unit of the source and the row labels.
        """
        out = self.pca.to_dict()
        out["multicollinear_threshold"] = self.pearson.threshold
        out["multicollinear_pairs"] = self.pearson.to_dict()["multicollinear_pairs"]
        out["n_rows"] = int(self.table.n_rows)
        out["index_unit_in_source"] = self.table.index_unit
        out["source"] = self.table.source
        out["row_labels"] = {c: self.table.labels[c].tolist() for c in self.table.labels.columns}
        return out

    def regression_dict(self):
        """Contents of ``regression.json`` (without provenance): one entry per macro column.

        Returns
        -------
        dict
            Response name -> :meth:`RegressionResult.to_dict` with ``unit_scale`` (the
            factor the strains were multiplied by, 1 for q).
        """
        out = {}
        for name, res in self.regressions.items():
            d = res.to_dict()
            d["unit_scale"] = self.strain_scale if name in STRAIN_COLUMNS else 1.0
            out[name] = d
        return out

    def tables(self):
        """Every table as a DataFrame, keyed by its CSV file name.

        Returns
        -------
        dict of str to pandas.DataFrame
            ``correlation.csv``, ``total_variance.csv``, ``unrotated_loadings.csv``,
            ``rotated_loadings.csv``, ``score_coefficients.csv``, ``scores.csv``, and per
            response ``regression_<name>.csv`` (its coefficients) and ``fit_<name>.csv``
            (actual against fitted), and ``regression_summary.csv``.
        """
        p = self.pca
        comps = p.component_names
        tabs = {"correlation.csv": self.pearson.to_frame()}
        tv = pd.DataFrame(
            {
                "component": [f"F{k + 1}" for k in range(len(p.variables))],
                "eigenvalue": p.eigenvalues,
                "variance_pct": p.variance_pct,
                "cumulative_pct": p.cumulative_pct,
            }
        )
        for col, vals in (
            ("rotated_ss_loadings", p.rotated_ss_loadings),
            ("rotated_variance_pct", p.rotated_variance_pct),
            ("rotated_cumulative_pct", p.rotated_cumulative_pct),
        ):
            tv[col] = np.concatenate([vals, np.full(len(p.variables) - p.n_components, np.nan)])
        tabs["total_variance.csv"] = tv
        for fname, mat in (
            ("unrotated_loadings.csv", p.loadings),
            ("rotated_loadings.csv", p.rotated_loadings),
            ("score_coefficients.csv", p.score_coefficients),
        ):
            frame = pd.DataFrame(mat, columns=comps)
            frame.insert(0, "variable", p.variables)
            tabs[fname] = frame
        scores = pd.concat(
            [self.table.labels, pd.DataFrame(p.scores, columns=comps)], axis=1
        )
        tabs["scores.csv"] = scores
        summary = []
        for name, res in self.regressions.items():
            tabs[f"regression_{name}.csv"] = res.coefficient_table()
            tabs[f"fit_{name}.csv"] = res.fit_table()
            summary.append(
                {
                    "response": name,
                    "n": res.n,
                    "r2": res.r2,
                    "adj_r2": res.adj_r2,
                    "F": res.F,
                    "p_value": res.p_value,
                    "residual_std": res.residual_std,
                    "unit_scale": self.strain_scale if name in STRAIN_COLUMNS else 1.0,
                }
            )
        tabs["regression_summary.csv"] = pd.DataFrame(
            summary,
            columns=["response", "n", "r2", "adj_r2", "F", "p_value", "residual_std", "unit_scale"],
        )
        return tabs


def analyse_table(
    table,
    n_components=None,
    min_eigenvalue=None,
    cumulative_pct=None,
    strain_scale=1.0,
    max_iter=AnalysisConfig.varimax_max_iter,
    tol=AnalysisConfig.varimax_tol,
    threshold=MULTICOLLINEAR_R,
):
    """Run the paper's Section 4 on a table of indexes.

    Parameters
    ----------
    table : IndexTable
        From :func:`~mesoloop.stats.read_index_table` (and
        :func:`~mesoloop.stats.select_rows`).
    n_components, min_eigenvalue, cumulative_pct : optional
        At most one rule for the number of components (default: eigenvalue > 1, SPSS's
        default; the paper's three come from ``n_components=3`` or, e.g.,
        ``cumulative_pct=95``).
    strain_scale : float, optional
        Multiply the strain columns by this before regressing them (100: percent).
    max_iter, tol : optional
        Varimax limits (SPSS's 25 sweeps and 1e-5).
    threshold : float, optional
        ``|R|`` above which index pairs are flagged as multicollinear.

    Returns
    -------
    Analysis

    Raises
    ------
    InputError
        Fewer than 10 rows (the 8 indexes plus two), a constant or non-finite column, or a
        bad component rule; the message names the table's source.
    """
    if not np.isfinite(strain_scale) or strain_scale <= 0:
        raise InputError(f"strain_scale must be a positive number, not {strain_scale}")
    x = table.indexes  # the eight indexes, or the columns chosen (read_index_table)
    pear = pearson_matrix(x, threshold=threshold, source=table.source)
    res = pca(
        x,
        n_components=n_components,
        min_eigenvalue=min_eigenvalue,
        cumulative_pct=cumulative_pct,
        max_iter=max_iter,
        tol=tol,
        source=table.source,
    )
    scores = pd.DataFrame(res.scores, columns=res.component_names)
    regs = {}
    for name in table.macro.columns:
        y = table.macro[name].to_numpy(dtype="float64")
        if name in STRAIN_COLUMNS:
            y = y * float(strain_scale)
        try:
            regs[name] = regress(y, scores, response=name, source=table.source)
        except InputError as exc:
            raise InputError(f"column {name!r}: {exc.reason}", source=table.source) from None
    return Analysis(table, pear, res, regs, float(strain_scale))


def _stale_outputs(out, keep):
    """Files in ``out`` that an earlier :func:`write_analysis` wrote and this one does not.

    They are the files of :data:`OUTPUT_FILES` (the per-column patterns included): e.g. the
    regression of a macro column that the new table no longer has. Any other file of the
    folder is the user's and is left alone.
    """
    import fnmatch

    patterns = [f.replace("<column>", "*") for f in OUTPUT_FILES]
    return [p for p in out.iterdir() if p.is_file() and p.name not in keep
            and any(fnmatch.fnmatchcase(p.name, pat) for pat in patterns)]


def write_analysis(analysis, out_dir, owner=None, **parameters):
    """Write ``pca.json``, ``regression.json`` and every table as CSV into ``out_dir``.

    Parameters
    ----------
    analysis : Analysis
    out_dir : str or os.PathLike
        Created if missing; existing files of the same names are replaced (atomically),
        and the tables of an earlier analysis that this one does not have are removed, so
        the folder holds one analysis, complete.
    owner : mesoloop.rundir.OutputFolder, optional
        The folder's owner (the command line's): then only files that it lists as written
        by ``stats`` are replaced or removed, and a user's file of the same name is refused
        before anything is written.
    **parameters
        Recorded in the JSON files' ``provenance`` (e.g. the command-line options).

    Returns
    -------
    list of pathlib.Path
        The files written.
    """
    out = Path(out_dir)
    if out.exists() and not out.is_dir():
        raise InputError("exists and is not a folder", source=out)
    prov = provenance(**parameters)
    pca_json = analysis.pca_dict()
    pca_json["provenance"] = prov
    reg_json = analysis.regression_dict()
    reg_json["provenance"] = prov
    tables = analysis.tables()
    if owner is not None:
        names = [*tables, REGRESSION_FILE, PCA_FILE]
        owner.claim(names)
    written = []
    for fname, frame in tables.items():
        write_csv(out / fname, frame, durable=True)
        written.append(out / fname)
    write_json(out / REGRESSION_FILE, reg_json, durable=True)
    written.append(out / REGRESSION_FILE)
    write_json(out / PCA_FILE, pca_json, durable=True)
    written.append(out / PCA_FILE)
    if owner is not None:
        owner.release(sorted(set(owner.mine()) - set(names)))
        return written
    for stale in _stale_outputs(out, {p.name for p in written}):
        stale.unlink()
    return written

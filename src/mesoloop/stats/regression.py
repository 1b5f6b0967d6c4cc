"""Multiple linear regression of a macro quantity on component scores (eqs. 13-15).

The fit itself is statsmodels' ordinary least squares with an intercept; this module adds
what the paper's Tables 7-9 and Figure 18 report beside it: standardized coefficients
(beta), tolerance and VIF, and the line of actual on fitted values.
"""

from dataclasses import dataclass

import numpy as np
import pandas as pd
import statsmodels.api as sm

from ..errors import InputError

__all__ = ["RegressionResult", "regress", "tolerance_vif"]


def tolerance_vif(x):
    """Tolerance and variance inflation factor of each column of a design matrix.

    Parameters
    ----------
    x : array_like, shape (n, k)
        Regressors, without the constant column.

    Returns
    -------
    tolerance, vif : numpy.ndarray, shape (k,)
        ``tolerance[j] = 1 - R_j^2``, with ``R_j^2`` the coefficient of determination of
        column ``j`` regressed (with an intercept) on the other columns, and
        ``vif = 1 / tolerance``. With one regressor both are 1. A column that the others
        reproduce exactly has tolerance 0 and VIF ``inf``.
    """
    x = np.asarray(x, dtype="float64")
    n, k = x.shape
    tol = np.ones(k)
    for j in range(k):
        if k == 1:
            break
        others = np.column_stack([np.ones(n), np.delete(x, j, axis=1)])
        coef, *_ = np.linalg.lstsq(others, x[:, j], rcond=None)
        resid = x[:, j] - others @ coef
        centred = x[:, j] - x[:, j].mean()
        tol[j] = float(resid @ resid) / float(centred @ centred)
    with np.errstate(divide="ignore"):
        vif = np.where(tol > 0, 1.0 / np.where(tol > 0, tol, 1.0), np.inf)
    return tol, vif


@dataclass(frozen=True)
class RegressionResult:
    """An OLS fit ``y = intercept + x @ coefficients`` with the paper's statistics.

    Attributes
    ----------
    response : str
        Name of ``y``.
    predictors : list of str, length k
    n : int
        Rows fitted.
    coefficients, std_err, t, p_values, beta, tolerance, vif : numpy.ndarray, shape (k,)
        Per predictor: partial regression coefficient (units of ``y`` per unit of the
        predictor), its standard error, t statistic, two-sided p-value, standardized
        coefficient ``b sd(x) / sd(y)`` (``n - 1`` standard deviations), tolerance and VIF.
    ci95 : numpy.ndarray, shape (k, 2)
        95 % confidence interval of each coefficient (t distribution, ``n - k - 1`` df).
    intercept, intercept_std_err, intercept_t, intercept_p : float
    intercept_ci95 : numpy.ndarray, shape (2,)
    r2, adj_r2 : float
        Coefficient of determination and its adjusted value.
    F, p_value : float
        Overall F statistic (``k`` and ``n - k - 1`` df) and its p-value.
    df_model, df_resid : int
    residual_std : float
        Standard error of the estimate, ``sqrt(SSE / (n - k - 1))``.
    actual, fitted : numpy.ndarray, shape (n,)
        The observed ``y`` and the model's values (Figure 18's points).
    slope_actual_on_fitted, intercept_actual_on_fitted : float
        Least-squares line of actual on fitted values. For an OLS fit with an intercept on
        the same rows this is exactly slope 1, intercept 0 (up to rounding).
    slope_fitted_on_actual, intercept_fitted_on_actual : float
        Line of fitted on actual values: slope ``R^2`` and intercept
        ``(1 - R^2) mean(y)``; this is the line to draw when the fitted values are on the
        vertical axis.
    """

    response: str
    predictors: list
    n: int
    coefficients: np.ndarray
    std_err: np.ndarray
    t: np.ndarray
    p_values: np.ndarray
    ci95: np.ndarray
    beta: np.ndarray
    tolerance: np.ndarray
    vif: np.ndarray
    intercept: float
    intercept_std_err: float
    intercept_t: float
    intercept_p: float
    intercept_ci95: np.ndarray
    r2: float
    adj_r2: float
    F: float
    p_value: float
    df_model: int
    df_resid: int
    residual_std: float
    actual: np.ndarray
    fitted: np.ndarray
    slope_actual_on_fitted: float
    intercept_actual_on_fitted: float
    slope_fitted_on_actual: float
    intercept_fitted_on_actual: float

    def coefficient_table(self):
        """Tables 7-9 as a DataFrame: one row for the constant and one per predictor.

        Returns
        -------
        pandas.DataFrame
            ``term, coefficient, std_err, beta, t, p_value, ci95_low, ci95_high,
            tolerance, vif`` (coefficients in the response's unit per unit score; beta,
            tolerance and VIF empty for the constant).
        """
        rows = [
            {
                "term": "(constant)",
                "coefficient": self.intercept,
                "std_err": self.intercept_std_err,
                "beta": np.nan,
                "t": self.intercept_t,
                "p_value": self.intercept_p,
                "ci95_low": self.intercept_ci95[0],
                "ci95_high": self.intercept_ci95[1],
                "tolerance": np.nan,
                "vif": np.nan,
            }
        ]
        for j, name in enumerate(self.predictors):
            rows.append(
                {
                    "term": name,
                    "coefficient": self.coefficients[j],
                    "std_err": self.std_err[j],
                    "beta": self.beta[j],
                    "t": self.t[j],
                    "p_value": self.p_values[j],
                    "ci95_low": self.ci95[j, 0],
                    "ci95_high": self.ci95[j, 1],
                    "tolerance": self.tolerance[j],
                    "vif": self.vif[j],
                }
            )
        return pd.DataFrame(rows)

    def fit_table(self):
        """Figure 18's points as a DataFrame.

        Returns
        -------
        pandas.DataFrame
            ``actual, fitted, residual`` (n rows, in the response's unit).
        """
        return pd.DataFrame(
            {"actual": self.actual, "fitted": self.fitted, "residual": self.actual - self.fitted}
        )

    def to_dict(self):
        """Plain-Python form for JSON; per-predictor lists follow ``predictors``.

        Returns
        -------
        dict
            ``response, predictors, n, coefficients, intercept, r2, adj_r2, F, p_value,
            df_model, df_resid, std_err, t, p_values, ci95, beta, tolerance, vif``, the
            intercept's statistics, ``residual_std``, ``fit_line`` and the fitted values.
        """
        return {
            "response": self.response,
            "predictors": list(self.predictors),
            "n": int(self.n),
            "coefficients": self.coefficients.tolist(),
            "intercept": float(self.intercept),
            "r2": float(self.r2),
            "adj_r2": float(self.adj_r2),
            "F": float(self.F),
            "p_value": float(self.p_value),
            "df_model": int(self.df_model),
            "df_resid": int(self.df_resid),
            "std_err": self.std_err.tolist(),
            "t": self.t.tolist(),
            "p_values": self.p_values.tolist(),
            "ci95": self.ci95.tolist(),
            "beta": self.beta.tolist(),
            "tolerance": self.tolerance.tolist(),
            "vif": [float(v) if np.isfinite(v) else None for v in self.vif],
            "intercept_std_err": float(self.intercept_std_err),
            "intercept_t": float(self.intercept_t),
            "intercept_p": float(self.intercept_p),
            "intercept_ci95": self.intercept_ci95.tolist(),
            "residual_std": float(self.residual_std),
            "fit_line": {
                "actual_on_fitted": {
                    "slope": float(self.slope_actual_on_fitted),
                    "intercept": float(self.intercept_actual_on_fitted),
                },
                "fitted_on_actual": {
                    "slope": float(self.slope_fitted_on_actual),
                    "intercept": float(self.intercept_fitted_on_actual),
                },
            },
            "actual": self.actual.tolist(),
            "fitted": self.fitted.tolist(),
        }


def _line(x, y):
    """Least-squares slope and intercept of ``y`` on ``x``."""
    xc = x - x.mean()
    slope = float(xc @ (y - y.mean()) / (xc @ xc))
    return slope, float(y.mean() - slope * x.mean())


def _checked_design(y, x, predictors, response, src):
    """``y``, ``x``, the predictor names, the design matrix (a constant column first) and
    the standard deviations of ``y`` and of each predictor.

    Raises InputError where :func:`regress` cannot fit (see there).
    """
    if isinstance(x, pd.DataFrame):
        names = [str(c) for c in x.columns] if predictors is None else list(predictors)
        xa = x.to_numpy(dtype="float64")
    else:
        xa = np.asarray(x, dtype="float64")
        if xa.ndim == 1:
            xa = xa[:, None]
        names = (
            [f"F{j + 1}" for j in range(xa.shape[1])] if predictors is None else list(predictors)
        )
    ya = np.asarray(y, dtype="float64").ravel()
    if xa.ndim != 2 or xa.shape[0] != ya.shape[0] or len(names) != xa.shape[1]:
        raise InputError(
            f"shapes do not agree: y {ya.shape}, x {xa.shape}, {len(names)} predictor names",
            source=src,
        )
    n, k = xa.shape
    if n <= k + 1:
        raise InputError(
            f"has {n} rows; a regression on {k} predictors needs at least {k + 2}", source=src
        )
    if not (np.isfinite(ya).all() and np.isfinite(xa).all()):
        raise InputError("has a missing or non-finite value", source=src)
    sy = ya.std(ddof=1)
    if not sy > 1e-12 * max(np.abs(ya).max(), np.finfo(float).tiny):
        raise InputError(f"{response!r} is constant, so it cannot be regressed", source=src)
    sx = xa.std(axis=0, ddof=1)
    design = np.column_stack([np.ones(n), xa])
    if np.linalg.matrix_rank(design) < k + 1 or (sx <= 0).any():
        raise InputError("the predictors are constant or linearly dependent", source=src)
    return ya, xa, names, design, sy, sx


def regress(y, x, predictors=None, response="y", source=None):
    """Ordinary least squares of ``y`` on ``x`` with an intercept (statsmodels OLS).

    Parameters
    ----------
    y : array_like, shape (n,)
        The dependent variable (e.g. axial strain), in any unit; coefficients are in
        that unit per unit of the predictor.
    x : array_like, shape (n, k), or pandas.DataFrame
        Predictors (e.g. component scores), without a constant column.
    predictors : sequence of str, optional
        Names of the columns of ``x`` (default: the DataFrame's columns, or F1 ... Fk).
    response : str, optional
        Name of ``y``.
    source : str, optional
        Name used in error messages.

    Returns
    -------
    RegressionResult

    Raises
    ------
    InputError
        Shapes disagree, a value is not finite, ``y`` or a predictor is constant, the
        predictors are linearly dependent, or ``n <= k + 1`` (no residual degree of
        freedom).
    """
    src = source if source is not None else response
    ya, xa, names, design, sy, sx = _checked_design(y, x, predictors, response, src)
    n = xa.shape[0]

    fit = sm.OLS(ya, design).fit()
    params = np.asarray(fit.params)
    bse = np.asarray(fit.bse)
    tvals = np.asarray(fit.tvalues)
    pvals = np.asarray(fit.pvalues)
    ci = np.asarray(fit.conf_int(alpha=0.05))
    fitted = np.asarray(fit.fittedvalues)
    tol, vif = tolerance_vif(xa)
    r2 = float(fit.rsquared)
    s_af = _line(fitted, ya)
    s_fa = _line(ya, fitted)
    return RegressionResult(
        response=str(response),
        predictors=names,
        n=n,
        coefficients=params[1:],
        std_err=bse[1:],
        t=tvals[1:],
        p_values=pvals[1:],
        ci95=ci[1:],
        beta=params[1:] * sx / sy,
        tolerance=tol,
        vif=vif,
        intercept=float(params[0]),
        intercept_std_err=float(bse[0]),
        intercept_t=float(tvals[0]),
        intercept_p=float(pvals[0]),
        intercept_ci95=ci[0],
        r2=r2,
        adj_r2=float(fit.rsquared_adj),
        F=float(fit.fvalue),
        p_value=float(fit.f_pvalue),
        df_model=int(round(fit.df_model)),
        df_resid=int(round(fit.df_resid)),
        residual_std=float(np.sqrt(fit.scale)),
        actual=ya.copy(),
        fitted=fitted,
        slope_actual_on_fitted=s_af[0],
        intercept_actual_on_fitted=s_af[1],
        slope_fitted_on_actual=s_fa[0],
        intercept_fitted_on_actual=s_fa[1],
    )

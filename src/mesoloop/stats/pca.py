"""Pearson matrix, principal components, varimax rotation and component scores.

The conventions are those of SPSS's FACTOR procedure with principal-component
extraction, varimax rotation and regression-method scores, so that the numbers printed by
SPSS (and in the paper's Tables 3-6) come out:

* the analysis is of the correlation matrix ``R`` of the ``p`` variables;
* unrotated loadings are ``A = V sqrt(Lambda)`` (eigenvectors times the square root of
  their eigenvalues), the eigenvalues in descending order;
* varimax is Kaiser's pairwise planar rotation on Kaiser-normalized loadings (each row
  divided by the square root of its communality, and multiplied back afterwards),
  iterated until the varimax criterion changes by no more than ``tol`` = 1e-5, at most
  ``max_iter`` = 25 sweeps (SPSS's defaults);
* rotated components are reflected so that each column of loadings sums to a positive
  number, then ordered by their rotated sum of squared loadings, largest first;
* component score coefficients are ``B = R^-1 L`` (the regression method), and scores are
  ``Z B`` with ``Z`` the data standardized by the mean and the ``n - 1`` standard
  deviation, so each score column has mean 0 and variance 1.
"""

from dataclasses import dataclass

import numpy as np
import pandas as pd

from ..config import AnalysisConfig
from ..errors import InputError

__all__ = [
    "MULTICOLLINEAR_R",
    "PearsonResult",
    "VarimaxResult",
    "PCAResult",
    "pearson_matrix",
    "varimax",
    "n_components_by_rule",
    "pca",
    "component_scores",
]

#: ``|R|`` above this is flagged as multicollinear (the paper's threshold, its refs. 36-37).
MULTICOLLINEAR_R = 0.7


def _as_matrix(data, variables=None, source=None, min_rows=None):
    """``data`` as a float64 (n, p) array and the variable names; validated.

    ``min_rows=None`` asks for ``p + 2`` rows: a correlation matrix of full rank needs
    ``p + 1``, and the regression on the scores needs one more degree of freedom.
    """
    src = source if source is not None else "data"
    if isinstance(data, pd.DataFrame):
        names = [str(c) for c in data.columns] if variables is None else list(variables)
        x = data.to_numpy(dtype="float64", copy=True)
    else:
        x = np.array(data, dtype="float64", copy=True)
        if x.ndim != 2:
            raise InputError(f"expected a 2-D array (rows, variables), got {x.ndim}-D", source=src)
        names = (
            [f"x{j + 1}" for j in range(x.shape[1])] if variables is None else list(variables)
        )
    n, p = x.shape
    if len(names) != p:
        raise InputError(f"{len(names)} variable names for {p} columns", source=src)
    if p < 1:
        raise InputError("has no variables", source=src)
    need = p + 2 if min_rows is None else int(min_rows)
    if n < need:
        why = " (the number of variables plus two)" if min_rows is None else ""
        raise InputError(
            f"has {n} rows; at least {need} are needed for {p} variables{why}", source=src
        )
    bad = ~np.isfinite(x)
    if bad.any():
        r, c = np.argwhere(bad)[0]
        raise InputError(
            f"variable {names[c]!r} has a missing or non-finite value in row {r + 1}", source=src
        )
    sd = x.std(axis=0, ddof=1)
    scale = np.maximum(np.abs(x).max(axis=0), np.finfo(float).tiny)
    const = sd <= 1e-12 * scale
    if const.any():
        raise InputError(
            f"variable {names[int(np.flatnonzero(const)[0])]!r} is constant, so its "
            "correlations are undefined",
            source=src,
        )
    return x, names


def _correlation(x):
    z = (x - x.mean(axis=0)) / x.std(axis=0, ddof=1)
    r = (z.T @ z) / (x.shape[0] - 1)
    # Symmetric by construction, but rounding can leave the diagonal at 1 +- 1e-16 and
    # |r| a hair above 1; the exact values are known.
    r = 0.5 * (r + r.T)
    np.fill_diagonal(r, 1.0)
    return np.clip(r, -1.0, 1.0)


@dataclass(frozen=True)
class PearsonResult:
    """Pearson correlation matrix (the paper's eq. 7 and Figure 16).

    Attributes
    ----------
    variables : list of str, length p
    matrix : numpy.ndarray, shape (p, p)
        Pearson correlation coefficients; symmetric, unit diagonal.
    threshold : float
        ``|R|`` above which a pair is flagged as multicollinear.
    flagged : list of tuple (str, str, float)
        Every pair ``(a, b, R)`` with ``a`` before ``b`` and ``|R| > threshold``.
    """

    variables: list
    matrix: np.ndarray
    threshold: float
    flagged: list

    def to_frame(self):
        """The matrix as a DataFrame with a leading ``variable`` column.

        Returns
        -------
        pandas.DataFrame
            (p, p + 1): ``variable`` and one column per variable.
        """
        frame = pd.DataFrame(self.matrix, columns=self.variables)
        frame.insert(0, "variable", self.variables)
        return frame

    def to_dict(self):
        """Plain-Python form for JSON.

        Returns
        -------
        dict
            ``variables``, ``correlation`` (list of rows), ``threshold`` and
            ``multicollinear_pairs`` (``[a, b, R]`` each).
        """
        return {
            "variables": list(self.variables),
            "correlation": self.matrix.tolist(),
            "threshold": self.threshold,
            "multicollinear_pairs": [[a, b, float(r)] for a, b, r in self.flagged],
        }


def pearson_matrix(data, variables=None, threshold=MULTICOLLINEAR_R, source=None):
    """Pearson correlation matrix with multicollinear pairs flagged.

    Parameters
    ----------
    data : array_like, shape (n, p), or pandas.DataFrame
        One row per sample, one column per variable.
    variables : sequence of str, optional
        Names of the columns (default: the DataFrame's columns, or x1 ... xp).
    threshold : float, optional
        Pairs with ``|R| > threshold`` are flagged (default 0.7, the paper's).
    source : str, optional
        Name used in error messages.

    Returns
    -------
    PearsonResult

    Raises
    ------
    InputError
        Fewer than 3 rows, a non-finite value, or a constant column.
    """
    x, names = _as_matrix(data, variables, source, min_rows=3)
    r = _correlation(x)
    p = len(names)
    flagged = [
        (names[i], names[j], float(r[i, j]))
        for i in range(p)
        for j in range(i + 1, p)
        if abs(r[i, j]) > threshold
    ]
    return PearsonResult(list(names), r, float(threshold), flagged)


@dataclass(frozen=True)
class VarimaxResult:
    """A varimax rotation.

    Attributes
    ----------
    loadings : numpy.ndarray, shape (p, m)
        Rotated loadings, ``unrotated @ rotation``.
    rotation : numpy.ndarray, shape (m, m)
        Orthogonal matrix (columns reflected and permuted when SPSS order is asked for).
    n_iter : int
        Sweeps over all column pairs that were made.
    converged : bool
        Whether the criterion changed by no more than ``tol`` within ``max_iter`` sweeps.
    criterion : float
        Final varimax criterion of the (normalized) loadings.
    """

    loadings: np.ndarray
    rotation: np.ndarray
    n_iter: int
    converged: bool
    criterion: float


def _varimax_criterion(z):
    """Kaiser's varimax criterion: sum over columns of the variance of squared loadings."""
    p = z.shape[0]
    z2 = z * z
    return float(np.sum((p * np.sum(z2 * z2, axis=0) - np.sum(z2, axis=0) ** 2) / p**2))


def _reflect_and_order(loadings, rotation, sign_rule):
    """SPSS's presentation: reflect columns to a positive sign, order by sum of squares."""
    if sign_rule == "sum":
        key = loadings.sum(axis=0)
    elif sign_rule == "largest":
        key = loadings[np.argmax(np.abs(loadings), axis=0), np.arange(loadings.shape[1])]
    else:
        raise InputError(f"sign_rule must be 'sum' or 'largest', not {sign_rule!r}")
    signs = np.where(key < 0, -1.0, 1.0)
    loadings = loadings * signs
    rotation = rotation * signs
    order = np.argsort(-np.sum(loadings**2, axis=0), kind="stable")
    return loadings[:, order], rotation[:, order]


def varimax(loadings, normalize=True, max_iter=AnalysisConfig.varimax_max_iter,
            tol=AnalysisConfig.varimax_tol, spss_order=True, sign_rule="sum"):
    """Varimax rotation by Kaiser's pairwise planar rotations (SPSS's algorithm).

    Parameters
    ----------
    loadings : array_like, shape (p, m)
        Unrotated loadings (variables by components).
    normalize : bool, optional
        Kaiser normalization (SPSS's default): rotate the rows scaled to unit length and
        scale them back afterwards. Rows with zero communality are left unscaled.
    max_iter : int, optional
        Most sweeps over all ``m (m - 1) / 2`` column pairs (SPSS's default is 25).
    tol : float, optional
        Stop when the varimax criterion changes by no more than this between sweeps
        (SPSS's 1e-5).
    spss_order : bool, optional
        Reflect each column so that its loadings sum to a positive number and order the
        columns by sum of squared loadings, largest first, as SPSS prints them.
    sign_rule : {"sum", "largest"}, optional
        With ``spss_order``, the column sign is chosen so that the column sum (``"sum"``,
        default) or the loading of largest magnitude (``"largest"``) is positive.

    Returns
    -------
    VarimaxResult

    Notes
    -----
    For a pair of columns ``(j, k)`` with normalized loadings ``x, y`` the rotation angle
    is ``phi = atan2(D - 2 A B / p, C - (A^2 - B^2) / p) / 4`` with ``u = x^2 - y^2``,
    ``v = 2 x y``, ``A = sum u``, ``B = sum v``, ``C = sum(u^2 - v^2)``,
    ``D = sum 2 u v`` (Kaiser 1958); ``atan2`` puts ``4 phi`` in the quadrant that makes
    it a maximum of the criterion.
    """
    a = np.array(loadings, dtype="float64", copy=True)
    if a.ndim != 2:
        raise InputError(f"loadings must be 2-D (variables, components), got {a.ndim}-D")
    if not np.isfinite(a).all():
        raise InputError("loadings hold a non-finite value")
    if int(max_iter) < 1:
        raise InputError(f"max_iter must be at least 1, not {max_iter}")
    p, m = a.shape
    rot = np.eye(m)
    if normalize:
        h = np.sqrt(np.sum(a * a, axis=1))
        h = np.where(h > 1e-15, h, 1.0)
        z = a / h[:, None]
    else:
        h = np.ones(p)
        z = a
    crit = _varimax_criterion(z)
    n_iter, converged = 0, m < 2
    while not converged and n_iter < int(max_iter):
        for j in range(m - 1):
            for k in range(j + 1, m):
                x, y = z[:, j], z[:, k]
                u = x * x - y * y
                v = 2.0 * x * y
                sa, sb = u.sum(), v.sum()
                num = 2.0 * np.dot(u, v) - 2.0 * sa * sb / p
                den = np.dot(u, u) - np.dot(v, v) - (sa * sa - sb * sb) / p
                phi = 0.25 * np.arctan2(num, den)
                c, s = np.cos(phi), np.sin(phi)
                if abs(s) < 1e-15:
                    continue
                g = np.array([[c, -s], [s, c]])
                z[:, [j, k]] = z[:, [j, k]] @ g
                rot[:, [j, k]] = rot[:, [j, k]] @ g
        n_iter += 1
        new = _varimax_criterion(z)
        converged = abs(new - crit) <= tol
        crit = new
    out = z * h[:, None]
    if spss_order:
        out, rot = _reflect_and_order(out, rot, sign_rule)
    return VarimaxResult(out, rot, n_iter, bool(converged), crit)


def n_components_by_rule(eigenvalues, n_components=None, min_eigenvalue=None, cumulative_pct=None):
    """Number of components to keep, by one of three rules.

    Parameters
    ----------
    eigenvalues : array_like, shape (p,)
        Eigenvalues of the correlation matrix, descending.
    n_components : int, optional
        Keep exactly this many.
    min_eigenvalue : float, optional
        Keep those with eigenvalue greater than this (SPSS's default rule, with 1).
    cumulative_pct : float, optional
        Keep the fewest whose cumulative percent of variance reaches this.

    Returns
    -------
    m : int
    rule : str
        The rule used, for the record (e.g. ``"eigenvalue > 1"``).

    Raises
    ------
    InputError
        More than one rule is given, or the rule keeps no component or more components
        than the correlation matrix has non-zero eigenvalues.

    Notes
    -----
    With none given, SPSS's default (eigenvalue > 1) is used.
    """
    ev = np.asarray(eigenvalues, dtype="float64")
    p = ev.size
    given = [x is not None for x in (n_components, min_eigenvalue, cumulative_pct)]
    if sum(given) > 1:
        raise InputError(
            "give only one of n_components, min_eigenvalue and cumulative_pct "
            "(--components, --min-eigenvalue, --cumulative-pct)"
        )
    if not any(given):
        min_eigenvalue = 1.0
    rank = int(np.sum(ev > 1e-10 * max(p, 1)))
    if n_components is not None:
        m = int(n_components)
        if m != n_components or m < 1:
            raise InputError(
                f"the number of components must be a positive integer, not {n_components}"
            )
        rule = f"n_components = {m}"
    elif min_eigenvalue is not None:
        m = int(np.sum(ev > float(min_eigenvalue)))
        rule = f"eigenvalue > {float(min_eigenvalue):g}"
    else:
        target = float(cumulative_pct)
        if not 0.0 < target <= 100.0:
            raise InputError(f"the cumulative percent must be in (0, 100], not {cumulative_pct}")
        cum = np.cumsum(ev) / p * 100.0
        # A tolerance of 1e-9 % so that 100 is reached although rounding leaves 99.999...
        m = int(np.searchsorted(cum, target - 1e-9) + 1)
        rule = f"cumulative percent of variance >= {target:g}"
    if m < 1:
        raise InputError(f"the rule {rule!r} keeps no component")
    if m > rank:
        raise InputError(
            f"the rule {rule!r} keeps {m} components, but the correlation matrix has only "
            f"{rank} non-zero eigenvalues"
        )
    return m, rule


@dataclass(frozen=True)
class PCAResult:
    """Principal component analysis with varimax rotation, as SPSS reports it.

    Attributes
    ----------
    variables : list of str, length p
    correlation : numpy.ndarray, shape (p, p)
    eigenvalues : numpy.ndarray, shape (p,)
        All eigenvalues of the correlation matrix, descending (Table 3, "Total").
    variance_pct, cumulative_pct : numpy.ndarray, shape (p,)
        Eigenvalues as percent of ``p``, and their running sum.
    n_components : int
        Components kept, ``m``.
    rule : str
        How ``m`` was chosen.
    loadings : numpy.ndarray, shape (p, m)
        Unrotated component matrix ``V sqrt(Lambda)``, each column signed to a positive sum.
    rotated_loadings : numpy.ndarray, shape (p, m)
        Rotated component matrix (Table 4).
    rotation : numpy.ndarray, shape (m, m)
        ``rotated_loadings = loadings @ rotation``.
    rotated_ss_loadings, rotated_variance_pct, rotated_cumulative_pct : numpy.ndarray, shape (m,)
        Rotation sums of squared loadings (Table 3, right).
    communalities : numpy.ndarray, shape (p,)
        Row sums of squared loadings (the same before and after rotation).
    score_coefficients : numpy.ndarray, shape (p, m)
        Component score coefficient matrix ``R^-1 L`` (Table 5).
    mean, std : numpy.ndarray, shape (p,)
        Column means and ``n - 1`` standard deviations used to standardize.
    scores : numpy.ndarray, shape (n, m)
        Component scores of the rows analysed (Table 6).
    n_iter : int
        Varimax sweeps made.
    converged : bool
        Whether varimax converged within its sweep limit.
    """

    variables: list
    correlation: np.ndarray
    eigenvalues: np.ndarray
    variance_pct: np.ndarray
    cumulative_pct: np.ndarray
    n_components: int
    rule: str
    loadings: np.ndarray
    rotated_loadings: np.ndarray
    rotation: np.ndarray
    rotated_ss_loadings: np.ndarray
    rotated_variance_pct: np.ndarray
    rotated_cumulative_pct: np.ndarray
    communalities: np.ndarray
    score_coefficients: np.ndarray
    mean: np.ndarray
    std: np.ndarray
    scores: np.ndarray
    n_iter: int
    converged: bool

    @property
    def component_names(self):
        """``["F1", ..., "Fm"]``, the paper's names of the components."""
        return [f"F{k + 1}" for k in range(self.n_components)]

    def to_dict(self):
        """Plain-Python form for JSON (matrices as lists of rows).

        Returns
        -------
        dict
            ``variables, components, correlation, eigenvalues, variance_pct,
            cumulative_pct, n_components, n_components_rule, unrotated_loadings,
            rotated_ss_loadings, rotated_variance_pct, rotated_cumulative_pct,
            rotated_loadings, rotation_matrix, communalities, score_coefficients, mean,
            std, scores, varimax_iterations, varimax_converged``.
        """
        return {
            "variables": list(self.variables),
            "components": self.component_names,
            "correlation": self.correlation.tolist(),
            "eigenvalues": self.eigenvalues.tolist(),
            "variance_pct": self.variance_pct.tolist(),
            "cumulative_pct": self.cumulative_pct.tolist(),
            "n_components": int(self.n_components),
            "n_components_rule": self.rule,
            "unrotated_loadings": self.loadings.tolist(),
            "rotated_ss_loadings": self.rotated_ss_loadings.tolist(),
            "rotated_variance_pct": self.rotated_variance_pct.tolist(),
            "rotated_cumulative_pct": self.rotated_cumulative_pct.tolist(),
            "rotated_loadings": self.rotated_loadings.tolist(),
            "rotation_matrix": self.rotation.tolist(),
            "communalities": self.communalities.tolist(),
            "score_coefficients": self.score_coefficients.tolist(),
            "mean": self.mean.tolist(),
            "std": self.std.tolist(),
            "scores": self.scores.tolist(),
            "varimax_iterations": int(self.n_iter),
            "varimax_converged": bool(self.converged),
        }


def component_scores(data, coefficients, mean, std):
    """Component scores by the regression method: ``((X - mean) / std) @ coefficients``.

    Parameters
    ----------
    data : array_like, shape (n, p)
        Rows to score, variables in the order of ``coefficients``' rows.
    coefficients : array_like, shape (p, m)
        Component score coefficient matrix (:attr:`PCAResult.score_coefficients`).
    mean, std : array_like, shape (p,)
        Means and ``n - 1`` standard deviations of the data the analysis was made on
        (so new rows are scored on the same scale).

    Returns
    -------
    numpy.ndarray, shape (n, m)
    """
    x = np.asarray(data, dtype="float64")
    b = np.asarray(coefficients, dtype="float64")
    mu = np.asarray(mean, dtype="float64")
    sd = np.asarray(std, dtype="float64")
    p = b.shape[0] if b.ndim == 2 else -1
    if x.ndim != 2 or b.ndim != 2 or x.shape[1] != p or mu.shape != (p,) or sd.shape != (p,):
        raise InputError(
            f"shapes do not agree: data {x.shape}, coefficients {b.shape}, mean {mu.shape}, "
            f"std {sd.shape}"
        )
    if not np.isfinite(x).all():
        raise InputError("data to score hold a non-finite value")
    return ((x - mu) / sd) @ b


def _eigen_descending(r):
    """Eigenvalues (descending; those below 1e-13 p in size set to 0) and eigenvectors."""
    p = r.shape[0]
    w, v = np.linalg.eigh(r)
    order = np.argsort(-w, kind="stable")
    w, v = w[order], v[:, order]
    return np.where(np.abs(w) < 1e-13 * p, 0.0, w), v


def pca(
    data,
    variables=None,
    n_components=None,
    min_eigenvalue=None,
    cumulative_pct=None,
    max_iter=AnalysisConfig.varimax_max_iter,
    tol=AnalysisConfig.varimax_tol,
    sign_rule="sum",
    source=None,
):
    """Principal components of the correlation matrix, varimax-rotated, with scores.

    Parameters
    ----------
    data : array_like, shape (n, p), or pandas.DataFrame
        One row per sample (``n >= p + 2``), one column per variable; units do not matter
        (the analysis is of correlations).
    variables : sequence of str, optional
        Column names (default: the DataFrame's, or x1 ... xp).
    n_components, min_eigenvalue, cumulative_pct : optional
        At most one rule for the number of components, see :func:`n_components_by_rule`
        (default: eigenvalue > 1, SPSS's default).
    max_iter, tol : optional
        Varimax sweep limit and criterion tolerance (SPSS's 25 and 1e-5).
    sign_rule : {"sum", "largest"}, optional
        How rotated columns are signed (see :func:`varimax`).
    source : str, optional
        Name used in error messages.

    Returns
    -------
    PCAResult

    Raises
    ------
    InputError
        Fewer than ``p + 2`` rows, a non-finite value, a constant column, or a bad rule.

    Notes
    -----
    The score coefficients ``R^-1 L`` are computed as ``V_m Lambda_m^(-1/2) T`` (``T`` the
    rotation), which equals it exactly because ``R^-1 V = V Lambda^-1``; this needs no
    inverse of ``R``, which is singular for indexes that sum to 1 (the four number
    fractions, and the four area fractions, each sum to one).
    """
    x, names = _as_matrix(data, variables, source, min_rows=None)
    p = x.shape[1]
    r = _correlation(x)
    w, v = _eigen_descending(r)
    try:
        m, rule = n_components_by_rule(w, n_components, min_eigenvalue, cumulative_pct)
    except InputError as exc:
        if source is None:
            raise
        raise InputError(exc.reason, source=source) from None
    v = v[:, :m] * np.where(v[:, :m].sum(axis=0) < 0, -1.0, 1.0)
    lam = w[:m]
    loadings = v * np.sqrt(lam)
    rot = varimax(loadings, normalize=True, max_iter=max_iter, tol=tol, sign_rule=sign_rule)
    ss = np.sum(rot.loadings**2, axis=0)
    coef = (v / np.sqrt(lam)) @ rot.rotation
    mean = x.mean(axis=0)
    std = x.std(axis=0, ddof=1)
    scores = component_scores(x, coef, mean, std)
    return PCAResult(
        variables=list(names),
        correlation=r,
        eigenvalues=w,
        variance_pct=w / p * 100.0,
        cumulative_pct=np.cumsum(w) / p * 100.0,
        n_components=m,
        rule=rule,
        loadings=loadings,
        rotated_loadings=rot.loadings,
        rotation=rot.rotation,
        rotated_ss_loadings=ss,
        rotated_variance_pct=ss / p * 100.0,
        rotated_cumulative_pct=np.cumsum(ss) / p * 100.0,
        communalities=np.sum(loadings**2, axis=1),
        score_coefficients=coef,
        mean=mean,
        std=std,
        scores=scores,
        n_iter=rot.n_iter,
        converged=rot.converged,
    )

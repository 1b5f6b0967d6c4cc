"""The ensemble's HTML page, drawn from the files :func:`mesoloop.ensemble.aggregate` wrote.

Self-contained as a run's report is (figures embedded, every table downloadable from the
page); it computes nothing: bands, states, claims and statistics are read from
``ENS/bands.csv``, ``states.csv``, ``sweep_states.csv``, ``claims.csv``, ``stats/`` and
``ensemble.json``.
"""

import html
import json
import math
from pathlib import Path

import numpy as np
import pandas as pd
from matplotlib.figure import Figure

from .. import rundir
from .._io import write_bytes
from ..errors import InputError
from .html import _Page, _page_html

__all__ = ["write_ensemble_report", "band_figure", "sweep_figure"]

_COLOURS = ("tab:blue", "tab:orange", "tab:green", "tab:red", "tab:purple", "tab:brown",
            "tab:pink", "tab:gray", "tab:olive", "tab:cyan")

#: (source, quantity, label, factor) of the bands drawn, by panel.
_MACRO_PANELS = (("history", "q_over_sigma3", "q / sigma3", 1.0),
                 ("history", "volumetric_strain", "volumetric strain (%)", 100.0),
                 ("indexes", "n_loops", "loop number N_l", 1.0),
                 ("indexes", "coordination_number", "coordination number Z", 1.0))


def _groups(frame, keys):
    if not keys:
        return [("all members", frame)]
    return [(", ".join(f"{k}={v}" for k, v in zip(keys, g if isinstance(g, tuple) else (g,))),
             sub) for g, sub in frame.groupby(keys, sort=False)]


def _band(ax, sub, factor, colour, label):
    sub = sub.sort_values("axial_strain")
    e = 100 * sub["axial_strain"].to_numpy(float)
    ax.plot(e, factor * sub["mean"].to_numpy(float), color=colour, label=label)
    ax.fill_between(e, factor * sub["ci_t_low"].to_numpy(float),
                    factor * sub["ci_t_high"].to_numpy(float), color=colour, alpha=0.25,
                    lw=0)


def band_figure(bands, keys, panels, method, title):
    """Mean curves with their 95 % CI (t) bands against axial strain, one line per sweep
    value, one axis per ``(source, quantity, label, factor)`` of ``panels``.

    Parameters
    ----------
    bands : pandas.DataFrame
        ``bands.csv`` (:func:`mesoloop.ensemble.band_table`).
    keys : sequence of str
        The swept keys; one curve per combination of their values (none: one curve).
    panels : sequence of (str, str, str, float)
        ``(source, quantity, label, factor)`` per axis: the rows of ``bands`` drawn, the
        y label, and the factor the values are multiplied by (100 for per cent).
    method : str
        The loop method of the ``indexes`` rows drawn (history rows have none).
    title : str
        The figure's title.

    Returns
    -------
    matplotlib.figure.Figure
        Up to two axes a row; x in per cent axial strain.
    """
    n = len(panels)
    cols = min(n, 2)
    rows = math.ceil(n / cols)
    fig = Figure(figsize=(5.2 * cols, 3.4 * rows), layout="constrained")
    axes = np.atleast_1d(fig.subplots(rows, cols, squeeze=False)).ravel()
    for ax, (source, quantity, label, factor) in zip(axes, panels):
        sel = bands[(bands["source"] == source) & (bands["quantity"] == quantity)]
        if source == "indexes":
            sel = sel[sel["method"] == method]
        for k, (glabel, sub) in enumerate(_groups(sel, keys)):
            _band(ax, sub, factor, _COLOURS[k % len(_COLOURS)], glabel)
        ax.set_xlabel("axial strain (%)")
        ax.set_ylabel(label)
    for ax in axes[n:]:
        ax.set_visible(False)
    if len(_groups(bands, keys)) > 1:
        axes[0].legend(fontsize=8)
    fig.suptitle(title)
    return fig


def _index_panels(kind):
    cols = rundir.NUMBER_COLUMNS if kind == "omega" else rundir.AREA_COLUMNS
    word = "number" if kind == "omega" else "area"
    return tuple(("indexes", c, f"{c} ({word} %)", 100.0) for c in cols)


def sweep_figure(sweep_states, key, quantities):
    """Named-state quantities against one swept parameter, mean with 95 % CI (t) bars.

    Parameters
    ----------
    sweep_states : pandas.DataFrame
        ``sweep_states.csv`` (:func:`mesoloop.ensemble.sweep_state_table`).
    key : str
        The swept key on the x axis (numeric values at their value, others evenly spaced
        in the order they appear).
    quantities : sequence of (str, str, float)
        ``(column of states.csv, label, factor)`` per axis; the mean and CI are
        multiplied by ``factor`` (100 for per cent).

    Returns
    -------
    matplotlib.figure.Figure
        Up to three axes a row.
    """
    n = len(quantities)
    cols = min(n, 3)
    rows = math.ceil(n / cols)
    fig = Figure(figsize=(4.2 * cols, 3.2 * rows), layout="constrained")
    axes = np.atleast_1d(fig.subplots(rows, cols, squeeze=False)).ravel()
    values = list(dict.fromkeys(sweep_states[key]))
    numeric = all(isinstance(v, (int, float, np.integer, np.floating)) and
                  not isinstance(v, bool) for v in values)
    x = np.asarray(values, float) if numeric else np.arange(len(values))
    for ax, (col, label, factor) in zip(axes, quantities):
        sub = sweep_states[sweep_states["quantity"] == col].set_index(key).reindex(values)
        m = factor * sub["mean"].to_numpy(float)
        lo = factor * sub["ci_low"].to_numpy(float)
        hi = factor * sub["ci_high"].to_numpy(float)
        err = np.vstack([np.nan_to_num(m - lo), np.nan_to_num(hi - m)])
        ax.errorbar(x, m, yerr=err, fmt="o-", capsize=4)
        ax.set_xlabel(key)
        ax.set_ylabel(label)
        if not numeric:
            ax.set_xticks(x, [str(v) for v in values])
    for ax in axes[n:]:
        ax.set_visible(False)
    return fig


_W3, _W6 = rundir.NUMBER_COLUMNS[0], rundir.NUMBER_COLUMNS[-1]
_STATE_PLOTS = (("peak_q_over_sigma3", "peak q / sigma3", 1.0),
                ("peak_axial_strain", "axial strain at the peak (%)", 100.0),
                ("eps_v_end", "eps_v at the end (%)", 100.0),
                *((f"{w}_{state}", f"{w} {words} (%)", 100.0) for w in (_W3, _W6)
                  for state, words in (("start", "at the start"), ("peak", "at the peak"),
                                       ("residual", "residual"))),
                ("mean_junction_sides_peak", "mean loop order at the peak (junctions)", 1.0),
                ("mean_junction_sides_residual", "mean loop order residual (junctions)",
                 1.0),
                ("n_loops_peak", "N_l at the peak", 1.0),
                ("coordination_number_peak", "Z at the peak", 1.0),
                ("coordination_number_residual", "Z residual", 1.0))


def _read_csv(path):
    try:
        return pd.read_csv(path)
    except (OSError, pd.errors.EmptyDataError, pd.errors.ParserError) as exc:
        raise InputError(f"is not a readable table ({exc})", path) from None


def write_ensemble_report(ens_dir):
    """Write ``ENS/report.html`` (and ``ENS/figures/``) from an aggregated ensemble.

    Parameters
    ----------
    ens_dir : path
        An ensemble folder after :func:`mesoloop.ensemble.aggregate`.

    Returns
    -------
    Path
    """
    ens = Path(ens_dir)
    try:
        status = json.loads((ens / "ensemble.json").read_text())
    except (OSError, ValueError) as exc:
        raise InputError(f"has no readable ensemble.json ({exc})", ens) from None
    members = pd.DataFrame(status["members"])
    bands = _read_csv(ens / "bands.csv")
    states = _read_csv(ens / "states.csv")
    sweep_states = _read_csv(ens / "sweep_states.csv")
    claims = _read_csv(ens / "claims.csv")
    keys = [k for k in sweep_states.columns if k not in ("quantity", "n", "mean", "sd",
                                                          "ci_low", "ci_high")]
    stats_json = ens / "stats" / "stats.json"
    st = json.loads(stats_json.read_text()) if stats_json.is_file() else {}
    method = st.get("method") or (states["method"].iloc[0] if len(states) else "image")
    page = _Page(ens)

    page.section("members", "Members")
    n_failed = int((members["status"] == "failed").sum())
    page.add(f"<p>{len(members)} members ({status['n_finished']} finished, {n_failed} "
             f"failed); seeds {html.escape(str(status['parameters']['seeds']))}"
             + "".join(f"; {html.escape(k)} = {html.escape(str(v))}"
                       for k, v in status["parameters"]["sweeps"].items())
             + f". Indexes by method <b>{html.escape(str(method))}</b> "
             f"({html.escape(rundir.METHOD_DEFINITIONS.get(str(method), str(method)))}).</p>")
    table = members[["name", "status"]].copy()
    peak = states.set_index("member") if len(states) else None
    table["peak q/sigma3"] = [peak.loc[n, "peak_q_over_sigma3"] if peak is not None and n in
                              peak.index else np.nan for n in members["name"]]
    table["peak strain (%)"] = [100 * peak.loc[n, "peak_axial_strain"] if peak is not None
                                and n in peak.index else np.nan for n in members["name"]]
    table["steps"] = [("" if not isinstance(v, (int, float)) or not np.isfinite(v) else
                       f"{int(v)}") for v in members.get("steps", pd.Series([np.nan] *
                                                                            len(members)))]
    table["wall time (s)"] = members.get("wall_time_s", np.nan)
    table["reason"] = members["reason"].fillna("")
    page.table(table, "members.csv", text=False, digits=3)
    if n_failed:
        page.add("<p class=note>Failed members are left out of every band, table and "
                 "statistic below; their reasons are above.</p>")

    page.section("bands", "Bands over the members")
    page.add("<p class=note>Mean over the members with its 95 % confidence interval (t, "
             "shaded); bands.csv has n, sd and the bootstrap interval too. The common grid "
             "is the members' record strains (rounded to 0.01 %).</p>")
    page.figure("ens_macro", band_figure(bands, keys, _MACRO_PANELS, method,
                                         "q / sigma3, volumetric strain, N_l and Z (Figs 12-13)"),
                "Figures 12-13 over the members: q / sigma3, volumetric strain, loop number "
                "and coordination number.")
    page.figure("ens_omega", band_figure(bands, keys, _index_panels("omega"), method,
                                         "number percentages (Fig. 14)"),
                f"Figure 14 over the members: omega_3 .. omega_6+ ({html.escape(method)}).")
    page.figure("ens_area", band_figure(bands, keys, _index_panels("A"), method,
                                        "area percentages (Fig. 15)"),
                f"Figure 15 over the members: A_3 .. A_6+ ({html.escape(method)}).")
    page.add(f"<p class=csv>bands.csv: {len(bands)} rows.</p>")

    if keys:
        page.section("sweeps", "Sweeps")
        for key in keys:
            sub, fixed = sweep_states, []
            for other in keys:  # the other swept keys at their first value
                if other != key:
                    first = sub[other].iloc[0]
                    sub = sub[sub[other] == first]
                    fixed.append(f"{other}={first}")
            have = [q for q in _STATE_PLOTS if q[0] in set(sub["quantity"])]
            if sub[key].nunique() < 1 or not have:
                continue
            page.figure(f"sweep_{key.replace('.', '_')}", sweep_figure(sub, key, have),
                        f"The named states against {html.escape(key)}"
                        + (f" ({html.escape(', '.join(fixed))})" if fixed else "")
                        + ": mean over the seeds with its 95 % CI (t).")
        page.table(sweep_states[sweep_states["quantity"].isin([q for q, *_ in _STATE_PLOTS])],
                   "sweep_states.csv", csv_frame=sweep_states, digits=4)

    page.section("claims", "The paper's claims over the members")
    page.add("<p class=note>Each claim of the paper's Sections 3 and 5 as a measurable "
             "statement (docs/ensemble.md defines each): the fraction of members in which it "
             "holds, and the measured effect's mean with its 95 % CI over the members.</p>")
    show = claims[[*keys, "statement", "n", "fraction_holds", "effect", "unit", "mean",
                   "ci_low", "ci_high"]]
    page.table(show, "claims.csv", csv_frame=claims, digits=3, text=True)

    page.section("stats", "Statistics across members")
    if "error" in st:
        page.add(f"<p>The pooled statistics could not be computed: {html.escape(st['error'])}"
                 "</p>")
    elif st:
        page.add(f"<p>PCA (varimax, {st['components']} components) and regressions on the "
                 f"rows up to {100 * st['max_axial_strain']:g} % axial strain, per member and "
                 f"pooled ({st['pooled_rows']} rows of {st['n_clusters']} members). The "
                 "pooled standard errors are cluster-robust by member, since rows of one "
                 "member are not independent.</p>")
        cong = _read_csv(ens / "stats" / "congruence.csv")
        page.add("<h3>Stability of the components</h3><p class=note>Tucker's congruence of "
                 "each member's rotated loadings with the pooled ones, after matching order "
                 "and sign (0.95 and above: the same component).</p>")
        page.table(cong, "congruence.csv", digits=3)
        coef = _read_csv(ens / "stats" / "coefficients.csv")
        page.add("<h3>Regression coefficients</h3><p class=note>Pooled B with its "
                 "cluster-robust standard error and 95 % CI; the members' own B (on their "
                 "own components, matched to the pooled ones): mean, sd and 95 % CI over the "
                 "members. Strains in %, q in Pa.</p>")
        page.table(coef, "coefficients.csv", digits=4)
        if st.get("members_failed"):
            page.add("<p class=note>Members whose own statistics failed: " + "; ".join(
                f"{html.escape(k)}: {html.escape(v)}" for k, v in
                st["members_failed"].items()) + "</p>")
    page_html = _page_html(page, f"mesoloop ensemble: {ens.name}")
    write_bytes(ens / rundir.REPORT, page_html.encode())
    return ens / rundir.REPORT

"""One HTML page with the paper's figures and tables for a run directory.

The page is self-contained: every figure is embedded (a base64 ``data:`` URI; the PNGs are
also kept in ``RUN/figures/`` for reuse) and every table can be downloaded from the page as
CSV (a ``data:`` URI), so that the one file is the whole report. Stresses are printed in
kPa and strains in %, as the paper prints them; a print style sheet makes it print to PDF
cleanly.
"""

import base64
import html
import io
import json
import math
import tomllib
from pathlib import Path

import numpy as np
import pandas as pd

from .. import rundir
from .._io import atomic_path, write_bytes
from .._tables import read_table
from ..config import read_analysis
from ..errors import InputError
from . import figures, summary

__all__ = ["write_report"]

_CSS = """
body{font-family:system-ui,sans-serif;max-width:1100px;margin:2em auto;padding:0 1em;
color:#222;line-height:1.4} table{border-collapse:collapse;margin:0.3em 0 0.4em}
td,th{border:1px solid #bbb;padding:2px 8px;text-align:right;font-size:90%}
th{background:#f0f0f0} td:first-child,th:first-child,table.text td,table.text th{text-align:left}
img{max-width:100%}
.note{color:#555;font-size:90%} h2{border-bottom:1px solid #ccc;margin-top:1.6em}
.csv{font-size:80%;margin:0 0 1.4em} .csv a{color:#2a5db0}
figure{margin:1em 0} figcaption{font-size:90%;color:#333}
nav{font-size:90%;margin-bottom:1em} nav a{margin-right:0.8em}
.verdict{font-weight:600}
@media print{
  body{max-width:none;margin:0;padding:0;font-size:10pt}
  nav,.csv{display:none} a{color:inherit;text-decoration:none}
  figure,table,.keep{break-inside:avoid;page-break-inside:avoid}
  h2,h3{break-after:avoid;page-break-after:avoid}
  img{max-width:100%;max-height:24cm}
  @page{size:A4;margin:1.5cm}
}
"""

#: Stress columns of history.csv drawn and printed in kPa.
_KPA = 1e-3


def _png(fig, path):
    """Save ``fig`` as PNG at ``path`` (atomically) and return its bytes."""
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=110)
    data = buf.getvalue()
    with atomic_path(path) as tmp:
        tmp.write_bytes(data)
    return data


def _fmt(v, digits):
    if isinstance(v, (bool, np.bool_)):
        return str(bool(v))
    if isinstance(v, (int, np.integer)):
        return f"{int(v)}"
    if isinstance(v, (float, np.floating)):
        if not np.isfinite(v):
            return ""
        return f"{v:.{digits}f}"
    return str(v)


def _table(frame, digits=3, blank_below=None, header=None, suffix="", text=False):
    """An HTML table of ``frame``: floats to ``digits`` decimals (``suffix`` after them),
    ``header`` (HTML) in place of the escaped column names; the first column is aligned
    left, every column with ``text``."""
    def cell(v):
        if isinstance(v, (float, np.floating)) and not isinstance(v, bool):
            if not np.isfinite(v) or (blank_below is not None and abs(v) < blank_below):
                return ""
            return f"{v:.{digits}f}{suffix}"
        return html.escape(_fmt(v, digits))

    names = header or [html.escape(str(c)) for c in frame.columns]
    head = "".join(f"<th>{n}</th>" for n in names)
    rows = "".join("<tr>" + "".join(f"<td>{cell(v)}</td>" for v in row) + "</tr>"
                   for row in frame.itertuples(index=False))
    return f"<table{' class=text' if text else ''}><tr>{head}</tr>{rows}</table>"


def _csv_link(frame, name):
    """A link that downloads ``frame`` as ``name`` (CSV) from the page itself."""
    data = base64.b64encode(frame.to_csv(index=False).encode()).decode()
    return (f"<p class=csv><a download='{html.escape(name)}' "
            f"href='data:text/csv;base64,{data}'>download {html.escape(name)}</a></p>")


def _read_json(path):
    try:
        return json.loads(Path(path).read_text())
    except (OSError, json.JSONDecodeError) as exc:
        raise InputError(f"is not readable JSON ({exc})", path) from None


def _sigma0(run):
    """The confining stress of the run, from its config.toml if it names one."""
    path = run / rundir.CONFIG
    if not path.is_file():
        return None
    try:
        conf = tomllib.loads(path.read_text(encoding="utf-8"))
    except tomllib.TOMLDecodeError:
        return None
    stack = [conf]
    while stack:
        d = stack.pop()
        for k, v in d.items():
            if isinstance(v, dict):
                stack.append(v)
            elif k in ("sigma0", "confining_stress", "confining_pressure"):
                return float(v)
    return None


class _Page:
    """The parts of the page, its figures (saved and embedded) and its tables."""

    def __init__(self, run):
        self.run = run
        self.parts = []
        self.figdir = run / rundir.FIGURES_DIR
        self.sections = []

    def add(self, text):
        self.parts.append(text)

    def section(self, key, title):
        self.sections.append((key, title))
        self.add(f"<h2 id='{key}'>{html.escape(title)}</h2>")

    def figure(self, name, fig, caption):
        from matplotlib.figure import Figure

        data = _png(fig, self.figdir / f"{name}.png")
        if isinstance(fig, Figure):
            fig.clear()  # free the figure's memory at once (large samples)
        uri = base64.b64encode(data).decode()
        rel = f"{rundir.FIGURES_DIR}/{name}.png"
        self.add(f"<figure><img src='data:image/png;base64,{uri}' alt='{name}' "
                 f"data-file='{rel}'><figcaption>{caption} <span class=note>({rel})</span>"
                 "</figcaption></figure>")

    def table(self, frame, name, csv_frame=None, **kw):
        """An HTML table and, below it, its CSV (``csv_frame`` or the frame itself)."""
        self.add(_table(frame, **kw))
        self.add(_csv_link(frame if csv_frame is None else csv_frame, name))


# -- tables of the statistics ---------------------------------------------------------------
def _pca_section(pca, page):
    comps = [f"F{k + 1}" for k in range(pca["n_components"])]
    n = pca["n_components"]
    t3 = pd.DataFrame({
        "component": [f"F{k + 1}" for k in range(len(pca["eigenvalues"]))],
        "eigenvalue": pca["eigenvalues"],
        "variance (%)": pca["variance_pct"],
        "cumulative (%)": pca["cumulative_pct"],
    })
    rot = pd.DataFrame({"rotated SS loadings": pca["rotated_ss_loadings"],
                        "rotated variance (%)": pca["rotated_variance_pct"],
                        "rotated cumulative (%)": pca["rotated_cumulative_pct"]})
    t3 = pd.concat([t3, rot], axis=1)
    page.add(f"<h3>Table 3: total variance explained</h3><p class=note>"
             f"{n} components kept ({html.escape(str(pca.get('n_components_rule')))}).</p>")
    page.table(t3, "table3_total_variance.csv")
    t4 = pd.DataFrame(pca["rotated_loadings"], columns=comps)
    t4.insert(0, "variable", pca["variables"])
    page.add("<h3>Table 4: rotated component matrix (varimax, Kaiser normalization; "
             "|loading| &lt; 0.4 blank)</h3>")
    page.table(t4, "table4_rotated_loadings.csv", blank_below=0.4)
    t5 = pd.DataFrame(pca["score_coefficients"], columns=comps)
    t5.insert(0, "variable", pca["variables"])
    page.add("<h3>Table 5: component score coefficient matrix</h3>")
    page.table(t5, "table5_score_coefficients.csv")
    t6 = pd.DataFrame(pca["scores"], columns=comps)
    labels = pca.get("row_labels")
    if labels is not None and len(labels) == len(t6):
        t6.insert(0, "row", labels)
    page.add("<h3>Table 6: component scores</h3>")
    page.table(t6, "table6_scores.csv", digits=5)


def _response_units(name, r):
    """``(factor, unit, label)`` that print a regression's response as the paper does:
    strains in %, stresses in kPa."""
    scale = float(r.get("unit_scale", 1.0) or 1.0)
    if name in rundir.STRAIN_COLUMNS:
        return 100.0 / scale, "%", name.replace("_", " ")
    if name == "q":
        return _KPA, "kPa", "deviatoric stress q"
    return 1.0, "", name


def _regression_section(reg, page):
    units = {}
    for k, (name, r) in enumerate((n, r) for n, r in reg.items()
                                  if isinstance(r, dict) and "coefficients" in r):
        factor, unit, label = _response_units(name, r)
        units[name] = (factor, unit)
        b = [factor * c for c in r["coefficients"]]
        b0 = factor * r["intercept"]
        terms = " ".join(f"{c:+.4g} {p}" for c, p in zip(b, r["predictors"]))
        page.add(f"<h3>Table {7 + k}: {html.escape(name)} = {terms} {b0:+.4g}</h3>"
                 f"<p>{html.escape(label)}{f' in {unit}' if unit else ''}; "
                 f"R<sup>2</sup> = {r['r2']:.4f}, adjusted {r['adj_r2']:.4f}, "
                 f"F = {r['F']:.3f}, p {_p_relation(r['p_value'])} (n = {r['n']}; "
                 f"df = {r.get('df_model', '')}, {r.get('df_resid', '')})</p>")
        ci0 = r.get("intercept_ci95", [math.nan, math.nan])
        # the coefficients table as SPSS prints it: the constant first, its beta blank
        t = pd.DataFrame({
            "Model": ["(Constant)", *r["predictors"]],
            "B": [b0, *b],
            "Std. Error": [factor * r.get("intercept_std_err", math.nan),
                           *(factor * s for s in r["std_err"])],
            "Beta": [math.nan, *r["beta"]],
            "t": [r.get("intercept_t", math.nan), *r["t"]],
            "Sig.": [_p(r.get("intercept_p", math.nan)), *(_p(p) for p in r["p_values"])],
            "95% CI lower": [factor * ci0[0], *(factor * c[0] for c in r["ci95"])],
            "95% CI upper": [factor * ci0[1], *(factor * c[1] for c in r["ci95"])],
            "Tolerance": [math.nan, *r["tolerance"]],
            "VIF": [math.nan, *(math.nan if v is None else v for v in r["vif"])]})
        csv = t.copy()
        csv["Sig."] = [r.get("intercept_p", math.nan), *r["p_values"]]
        page.table(t, f"table{7 + k}_regression_{name}.csv", csv_frame=csv, digits=3)
    return units


def _p_relation(p):
    """``= 0.012`` or ``< 0.001``, for a p-value in a sentence."""
    text = _p(p)
    return f"&lt; {text[1:]}" if text.startswith("<") else f"= {text}"


def _p(p):
    """A p-value as SPSS prints it: three decimals, ``<0.001`` below."""
    if p is None or not np.isfinite(p):
        return ""
    return "<0.001" if p < 0.001 else f"{p:.3f}"


# -- reading the result files ------------------------------------------------------------------
def _history(run):
    path = run / rundir.HISTORY
    if not path.is_file():
        return None
    head = _header(path)
    # the paper's columns must be finite numbers; the ones appended later may be NaN
    # (a fabric with no contact) or infinite, and are only required to be numbers
    frame = read_table(path, required=("axial_strain",),
                       numeric=[c for c in rundir.HISTORY_NUMERIC_COLUMNS[:_PAPER_COLUMNS]
                                if c in head and c != "unbalanced_ratio"],
                       what="history table")
    for c in rundir.HISTORY_NUMERIC_COLUMNS[_PAPER_COLUMNS:] + ("unbalanced_ratio",):
        if c in frame:
            values = pd.to_numeric(frame[c], errors="coerce")
            # an empty cell or "nan" is NaN (pandas has read it so already); other text is
            # refused
            text = frame[c].map(lambda v: str(v).strip().lower(), na_action="ignore")
            bad = values.isna() & frame[c].notna() & ~text.isin(["nan", "inf", "-inf", ""])
            if bad.any():
                k = int(np.flatnonzero(bad.to_numpy())[0])
                raise InputError(f"column {c!r} has the non-numeric value "
                                 f"{frame[c].iloc[k]!r} in data row {k + 1}", path)
            frame[c] = values.astype(float)
    return frame


#: The history columns up to ``unbalanced_ratio`` (those written before the field's
#: measures were appended), less ``stage``.
_PAPER_COLUMNS = rundir.HISTORY_NUMERIC_COLUMNS.index("unbalanced_ratio") + 1


def _indexes(run):
    path = run / rundir.INDEXES
    if not path.is_file():
        return None
    head = _header(path)
    return read_table(path, required=("axial_strain",) + rundir.INDEX_COLUMNS,
                      numeric=[c for c in (*rundir.MACRO_COLUMNS, *rundir.INDEX_COLUMNS)
                               if c in head],
                      what="table of indexes")


def _header(path):
    with open(path, encoding="utf-8", errors="replace") as fh:
        return [c.strip() for c in fh.readline().rstrip("\r\n").split(",")]


def _snapshot_files(run):
    """``(stem, axial strain or NaN)`` of the run's snapshots, in order.

    The list is :func:`mesoloop.rundir.list_snapshots`: a file that ``snapshots/index.csv``
    lists and that is gone is the same error here as in ``analyse`` (a report drawn from
    the snapshots that are left would show another run than the one indexed).
    """
    paths = rundir.list_snapshots(run, empty_ok=True)
    index = rundir.read_snapshot_index(run, numeric=("axial_strain",))
    if index is not None and "axial_strain" in index:
        strain = index["axial_strain"].tolist()
    else:
        strain = [np.nan] * len(paths)
    return [(p.stem, float(e)) for p, e in zip(paths, strain)]


def _loops_table(run, stem, source, required):
    path = rundir.loops_path(run, stem, source)
    if not path.is_file():
        return None
    return read_table(path, required=required, numeric=(), what="loop table")


# -- the sections ----------------------------------------------------------------------------
def _summary_section(page, run, history, indexes, method, reg):
    page.section("summary", "Summary")
    conf = summary.run_config(run)
    rows = []
    if conf is None:
        rows.append(("parameters", "not known (no readable config.toml)"))
    else:
        v = conf["values"]
        if conf["preset"]:
            which = f"{conf['preset']} (the parameters are exactly the preset's)"
        else:
            n = conf["closest_differences"]
            which = (f"none exactly; closest: {' and '.join(conf['closest'])} ({n} "
                     f"parameter{'s' if n > 1 else ''} differ{'s' if n == 1 else ''}"
                     f"{' from each' if len(conf['closest']) > 1 else ''})")
        rows.append(("preset", which))
        rows.append(("engine", conf["engine"] or "not recorded"))
        s = v.get("sample", {})
        rows.append(("seed", str(s.get("seed", "not recorded"))))
        if conf["started_from"]:
            rows.append(("started from", conf["started_from"]))
        p = v.get("protocol", {})
        if "confining_stress" in p:
            rows.append(("confining stress sigma0", f"{p['confining_stress'] * _KPA:g} kPa"))
        if "loading_velocity" in p:
            rows.append(("loading velocity", f"{p['loading_velocity']:g} m/s"))
    made_by, installed = summary.versions(run)
    if made_by:
        rows.append(("results made by", "; ".join(f"{k}: mesoloop {v}"
                                                  for k, v in made_by.items())))
    rows.append(("installed now", ", ".join(f"{k} {v}" for k, v in installed.items())))
    for stage, text in summary.stage_times(run, history):
        rows.append((f"time: {stage}", text))
    page.add("<h3>What ran</h3>")
    frame = pd.DataFrame(rows, columns=["item", "value"])
    page.add(_table(frame, text=True))
    page.add(_csv_link(frame, "summary_run.csv"))
    if conf is not None:
        if conf["differences"]:
            d = pd.DataFrame([(n, _show(a), _show(b)) for n, a, b in conf["differences"]],
                             columns=["parameter", "this run", "paper preset"])
            page.add(f"<h3>Parameters that differ from the paper preset "
                     f"({len(d)})</h3>")
            page.table(d, "parameters_differing_from_paper.csv", text=True)
        else:
            page.add("<p>Every parameter is the paper preset's.</p>")
    _states(page, history, indexes, method)
    sentence, _, _ = summary.quasi_static_verdict(history) if history is not None else \
        (None, None, None)
    page.add("<h3>Quasi-static?</h3>")
    page.add(f"<p class=verdict>{html.escape(sentence)}</p>" if sentence else
             "<p class=note>Not known: the history has no bottom-wall stress.</p>")


def _show(v):
    return "(absent)" if v is None else str(v)


def _states(page, history, indexes, method):
    """The sample at the start of loading, at the peak and in the residual state."""
    page.add("<h3>Start of loading, peak and residual state</h3>")
    if history is None or not len(history):
        page.add("<p class=note>No DEM history: the states are not known.</p>")
        return
    h = summary.loading(history)
    first = h.iloc[0]
    pk = summary.peak(history)
    res = summary.residual(history)

    def val(row, col, factor=1.0):
        if row is None or col not in row.index:
            return math.nan
        return factor * float(row[col])

    # (label, history column, factor to the printed unit, decimals)
    items = [("axial strain (%)", "axial_strain", 100.0, 2),
             ("q (kPa)", "q", _KPA, 2), ("sigma3 (kPa)", "sigma3", _KPA, 2),
             ("volumetric strain (%)", "volumetric_strain", 100.0, 3),
             ("area fraction", "area_fraction", 1.0, 4), ("void ratio", "void_ratio", 1.0, 4),
             ("Z", "coordination_number", 1.0, 3),
             ("Z_m (rattlers removed)", "mechanical_coordination_number", 1.0, 3),
             ("rattlers", "n_rattlers", 1.0, 1), ("sin phi (walls)", "sin_phi_walls", 1.0, 3),
             ("sin phi (Love)", "sin_phi_love", 1.0, 3),
             ("fabric anisotropy a_c", "fabric_anisotropy", 1.0, 3),
             ("force-weighted anisotropy a_f", "force_fabric_anisotropy", 1.0, 3),
             ("normal-force anisotropy a_n", "force_anisotropy", 1.0, 3),
             ("unbalanced force ratio", "unbalanced_ratio", 1.0, 6),
             ("kinetic energy (J)", "kinetic_energy", 1.0, 9)]
    peak_row = pk[0] if pk else None
    res_mean = res[0].mean(numeric_only=True) if res else None
    heads = ["start of loading", "peak of q / sigma3", "residual (mean of the last rows)"]
    values = [[val(first, "q") / val(first, "sigma3"), pk[1] if pk else math.nan,
               float(np.mean(res[1])) if res else math.nan]]
    values += [[val(r, c, f) for r in (first, peak_row, res_mean)] for _, c, f, _ in items]
    digits = [3] + [d for *_, d in items]
    labels = ["q / sigma3"] + [i[0] for i in items]
    table = pd.DataFrame(values, columns=heads)
    table.insert(0, "quantity", labels)
    shown = pd.DataFrame([[lab] + ["" if not np.isfinite(v) else f"{v:.{d}f}" for v in row]
                          for lab, row, d in zip(labels, values, digits)],
                         columns=["quantity", *heads])
    n = None
    loops = ""
    if indexes is not None and len(indexes) and "snapshot" in indexes:
        first_snap = indexes.sort_values("axial_strain")["snapshot"].iloc[0]
        rows0 = indexes[indexes["snapshot"] == first_snap]
        if "n_particles" in rows0:
            n = int(rows0["n_particles"].iloc[0])
        if "n_loops" in rows0 and "method" in rows0:
            loops = ", ".join(f"{int(r.n_loops)} ({html.escape(str(r.method))})"
                              for r in rows0.itertuples())
    lines = []
    if n is not None:
        lines.append(f"N = {n} disks")
    if loops:
        lines.append(f"loops at the start: {loops}")
    if pk:
        lines.append(f"peak q / sigma3 = {pk[1]:.3f} at {100 * float(pk[0]['axial_strain']):.2f} "
                     f"% axial strain (q = {float(pk[0]['q']) * _KPA:.2f} kPa)")
    if res:
        e = 100 * np.asarray(res[0]["axial_strain"], float)
        lines.append(f"residual state: the {len(e)} rows from {e.min():.2f} to {e.max():.2f} "
                     f"% axial strain, q / sigma3 = {np.mean(res[1]):.3f}")
    page.add("<p>" + "; ".join(lines) + ".</p>")
    page.add("<p class=note>The start of loading is the last record of the isotropic stage "
             "(axial strain 0); the peak is the history row of largest q / sigma3 (rows every "
             "recorded strain step); blank: not in this run's history.</p>")
    page.table(shown, "states.csv", csv_frame=table)


def _table2_section(page, sel, method):
    page.section("table2", "Table 2 of this run: meso-structural indexes")
    cols = [*rundir.NUMBER_COLUMNS, *rundir.AREA_COLUMNS]
    t = pd.DataFrame({"Axial strain (%)": 100 * sel["axial_strain"].to_numpy()})
    for c in cols:
        t[c] = 100 * sel[c].to_numpy()
    header = ["Axial strain (%)"] + [_index_label(c) for c in cols]
    page.add(f"<p class=note>Every snapshot, in percent, by the method {html.escape(str(method))}"
             f" ({html.escape(_definition(method))}); the paper's Table 2 has the rows up to "
             "2 % axial strain, which the statistics use.</p>")
    # as the paper prints it: the strain as a plain number, each index with its % sign
    page.add(_table2_html(t, header))
    page.add(_csv_link(t.rename(columns={c: f"{c} (%)" for c in cols}), "table2_indexes.csv"))


def _table2_html(t, header):
    head = "".join(f"<th>{h}</th>" for h in header)
    rows = []
    for row in t.itertuples(index=False):
        cells = [f"<td>{row[0]:.1f}</td>"] + [f"<td>{v:.2f}%</td>" if np.isfinite(v)
                                              else "<td></td>" for v in row[1:]]
        rows.append("<tr>" + "".join(cells) + "</tr>")
    return f"<table><tr>{head}</tr>{''.join(rows)}</table>"


def _index_label(column):
    """``ω<sub>3</sub>`` for a number fraction, ``A<sub>3</sub>`` for an area fraction."""
    kind, _, loop = column.partition("_")
    symbol = "&omega;" if column in rundir.NUMBER_COLUMNS else html.escape(kind)
    return f"{symbol}<sub>{html.escape(loop)}</sub>"


def _snapshot_choice(snaps, history):
    """The first, the peak (nearest the history's peak strain) and the last snapshot."""
    if not snaps:
        return []
    chosen = [("first", 0), ("last", len(snaps) - 1)]
    pk = summary.peak(history) if history is not None else None
    strains = np.array([e for _, e in snaps], float)
    if pk is not None and np.isfinite(strains).any():
        k = int(np.nanargmin(np.abs(strains - float(pk[0]["axial_strain"]))))
        chosen.insert(1, ("peak", k))
    out, seen = [], set()
    for label, k in chosen:
        if k not in seen:
            seen.add(k)
            out.append((label, k))
    return sorted(out, key=lambda x: x[1])


def _figure11_section(page, run, history, method, snaps):
    page.section("figure11", "Figure 11 of this run: sample, contact network, loops")
    if not snaps:
        page.add("<p class=note>No snapshots in this folder.</p>")
        return None
    type_column = "type" if method in (rundir.GRAPH, rundir.IMAGE_BENDS) else "junction_type"
    peak_index = None
    for label, k in _snapshot_choice(snaps, history):
        stem, strain = snaps[k]
        arrays = rundir.read_snapshot_arrays(run / rundir.SNAPSHOTS_DIR / f"{stem}.npz")
        loops = _loops_table(run, stem, rundir.GRAPH, ("particles", type_column))
        if loops is not None and not _ids_fit(loops, len(arrays["position"])):
            loops = None  # a table of other particles (the snapshot was replaced)
        e = float(arrays.get("axial_strain", strain))
        q = arrays.get("q")
        title = (f"snapshot {stem} ({label}): axial strain {100 * e:.2f} %"
                 + (f", q = {float(q) * _KPA:.2f} kPa" if q is not None else ""))
        page.figure(f"fig11_{stem}", figures.sample_panels(arrays, loops, type_column, title),
                    f"Figure 11, {label} snapshot ({html.escape(stem)}): (a) the disks, (b) "
                    "the contact network (disk-disk contacts; line width by normal force), "
                    "(c) the exact loops from the contact data, coloured by type "
                    f"({'junction sides' if type_column == 'junction_type' else 'sides'}).")
        if label == "peak":
            peak_index = k
    return peak_index if peak_index is not None else 0


def _ids_fit(loops, n):
    """Whether every particle of a loop table is one of the snapshot's ``n`` disks."""
    ids = " ".join(map(str, loops["particles"])).split()
    return all(0 <= int(i) < n for i in ids) if ids else True


def _image_section(page, run, snaps, k):
    """The loops recognised from one snapshot's image beside its exact loops."""
    from PIL import Image

    from ..network import Rendering
    from ..network.render import RENDERING_KEY

    if not snaps:
        return
    stem = snaps[k][0]
    page.section("image", f"Loops from the image beside the exact loops (snapshot {stem})")
    img_path = rundir.image_path(run, stem)
    image_loops = _loops_table(run, stem, rundir.IMAGE, ("x", "y", "junction_type"))
    graph = _loops_table(run, stem, rundir.GRAPH, ("particles", "junction_type", "x", "y"))
    if not img_path.is_file() or image_loops is None or graph is None:
        page.add("<p class=note>Not drawn: the run has no image, image loop table or exact "
                 "loop table for this snapshot (analysed without images?).</p>")
        return
    with Image.open(img_path) as im:
        mapping = im.info.get(RENDERING_KEY)
        image = np.asarray(im.convert("L"))
    try:
        m = json.loads(mapping) if mapping else None
        rend = Rendering(np.empty((0, 0), np.uint8), float(m["px_per_m"]),
                         np.array(m["origin"], float), float(m["margin_px"]))
        if list(m.get("size", image.shape[::-1])) != [image.shape[1], image.shape[0]]:
            m = None
    except (TypeError, ValueError, KeyError):
        m = None
    if m is None:
        page.add("<p class=note>Not drawn: the image holds no pixel mapping of a mesoloop "
                 "rendering, so its loops cannot be set beside the contact data.</p>")
        return
    arrays = rundir.read_snapshot_arrays(run / rundir.SNAPSHOTS_DIR / f"{stem}.npz")
    pos = np.asarray(arrays["position"], float)
    if not _ids_fit(graph, len(pos)):
        page.add("<p class=note>Not drawn: the exact loop table names particles the "
                 "snapshot does not have.</p>")
        return
    if "border" in image_loops:
        image_loops = image_loops[~image_loops["border"].astype(str).str.lower().isin(
            ["true", "1"])]
    agree, counts = _agreement(rend, pos, graph, image_loops)
    page.figure(f"image_{stem}", figures.image_comparison(
        image, rend.world_to_pixel, pos, graph, "junction_type", image_loops, "junction_type",
        agree, f"snapshot {stem}: loops from the image (Q-Y) and from the contact data"),
        "Loops recognised from the rendered image (a) beside the exact loops of the contact "
        "data (b), both by junction sides (what an image shows); an exact loop is outlined "
        "where the image has no loop inside it, more than one, or one of another type.")
    t = pd.DataFrame([("exact loops", len(graph)), ("image loops", len(image_loops)),
                      ("exact loops with one image loop of the same type", counts["same"]),
                      ("... of another type", counts["other"]),
                      ("... with no image loop inside", counts["none"]),
                      ("... with more than one", counts["many"]),
                      ("image loops inside no exact loop", counts["stray"])],
                     columns=["loops", "count"])
    page.table(t, f"image_vs_exact_{stem}.csv")


def _agreement(rend, positions, graph, image_loops):
    """Which exact loops hold exactly one image loop point, of the same junction type.

    The image stage wrote each image loop as a point inside it (``x, y``, pixels); a point
    falls inside the exact loop polygons it belongs to (``matplotlib.path``).
    """
    from matplotlib.path import Path as MPath

    pts = image_loops[["x", "y"]].to_numpy(dtype=float)
    img_type = image_loops["junction_type"].astype(str).to_numpy()
    owner = np.full(len(pts), -1)
    agree = np.zeros(len(graph), bool)
    counts = {"same": 0, "other": 0, "none": 0, "many": 0}
    for k, (ids, t) in enumerate(zip(graph["particles"], graph["junction_type"].astype(str))):
        poly = rend.world_to_pixel(positions[np.array(str(ids).split(), dtype=np.int64)])
        if len(poly) < 3:
            counts["none"] += 1
            continue
        lo, hi = poly.min(axis=0), poly.max(axis=0)
        near = np.flatnonzero((pts[:, 0] >= lo[0]) & (pts[:, 0] <= hi[0])
                              & (pts[:, 1] >= lo[1]) & (pts[:, 1] <= hi[1]))
        inside = near[MPath(poly).contains_points(pts[near])] if len(near) else near
        owner[inside] = k
        if len(inside) == 0:
            counts["none"] += 1
        elif len(inside) > 1:
            counts["many"] += 1
        elif img_type[inside[0]] == t:
            counts["same"] += 1
            agree[k] = True
        else:
            counts["other"] += 1
    counts["stray"] = int((owner < 0).sum())
    return agree, counts


def _field_section(page, history):
    page.section("field", "What the field reports beside the paper's curves")
    if history is None:
        page.add("<p class=note>No history.csv: no DEM run in this folder.</p>")
        return
    have = set(history.columns)
    new = [c for c in rundir.HISTORY_COLUMNS[_PAPER_COLUMNS + 1:] if c not in have]
    if new:
        page.add(f"<p class=note>This run's history predates {len(new)} of these columns "
                 f"({html.escape(', '.join(new))}); their panels are empty.</p>")
    page.figure("field", figures.field_curves(history, have),
                "Mobilised friction sin phi = (sigma1 - sigma3) / (sigma1 + sigma3) from the "
                "walls (sigma1 the top wall, sigma3 the side walls' mean) and from the principal "
                "values of the Love stress; area fraction (disk area over box area) and void "
                "ratio (1 - area fraction) / area fraction; coordination number with and "
                "without rattlers; anisotropy a = 2 (F1 - F2) of the fabric tensor of contact "
                "normals (trace 1) and of the force-weighted fabric, and the normal-force "
                "anisotropy a_n; the fabric's major direction; the unbalanced force ratio and "
                "the kinetic energy. Definitions: mesoloop.fabric.")


def _definition(method):
    return rundir.METHOD_DEFINITIONS.get(str(method), str(method))


def write_report(run_dir, *, method=None, partial=False):
    """Write ``RUN/report.html`` and ``RUN/figures/*.png`` from a run's result files.

    Uses what is there: ``config.toml`` (what ran), ``history.csv`` (the DEM history),
    ``snapshots/`` with ``loops/`` and ``images/`` (Figure 11 and the image check),
    ``indexes.csv`` (indexes per snapshot and method) and ``stats/pca.json`` +
    ``stats/regression.json``. A study's report needs ``indexes.csv``; only with
    ``partial`` is a page drawn from what else is there (e.g. a DEM history alone), its
    missing sections noted. The page embeds its figures and tables, so it is complete on
    its own.

    Parameters
    ----------
    run_dir : path
    method : str, optional
        Which method's indexes to plot in Figures 12-15 and Table 2 (default: the one the
        statistics used, else the run's ``analysis.method``; ``"auto"`` is
        :func:`mesoloop.rundir.default_method`: ``image``, else ``graph_junctions``).
    partial : bool
        Draw the page without ``indexes.csv``.

    Returns
    -------
    Path
        The report's path.

    Raises
    ------
    InputError
        Not a folder, no ``indexes.csv`` (without ``partial``), or a result file that is
        empty, not a table or not numeric where numbers are needed.
    """
    run = Path(run_dir)
    if not run.is_dir():
        raise InputError("is not a run directory", run)
    history = _history(run)
    indexes = _indexes(run)
    pca = _read_json(run / rundir.PCA) if (run / rundir.PCA).is_file() else None
    reg = _read_json(run / rundir.REGRESSION) if (run / rundir.REGRESSION).is_file() else None
    if history is None and indexes is None and pca is None:
        raise InputError("has none of history.csv, indexes.csv, stats/pca.json", run)
    if indexes is None and not partial:
        raise InputError(f"has no {rundir.INDEXES}, so the report would lack every loop "
                         f"figure; analyse the run first (mesoloop analyse {run})", run)
    method, sel = _report_method(run, indexes, pca, method)
    page = _Page(run)
    _summary_section(page, run, history, indexes, method, reg)
    if sel is not None and len(sel):
        _table2_section(page, sel, method)
    snaps = _snapshot_files(run) if (run / rundir.SNAPSHOTS_DIR).is_dir() else []
    if snaps:
        k = _figure11_section(page, run, history, method, snaps)
        _image_section(page, run, snaps, k)
    # without a DEM history, the macro curves come from the snapshots' own scalars
    macro = history if history is not None else sel
    _macro_section(page, run, history, macro, sel, method)
    if sel is not None and len(sel):
        from .measures import beside_the_loops

        _indexes_section(page, sel, macro, indexes, method)
        beside_the_loops(page, run, sel, history, page.table)
    _statistics_sections(page, pca, reg)
    page_html = _page_html(page, f"mesoloop report: {run.name}")
    write_bytes(run / rundir.REPORT, page_html.encode())
    return run / rundir.REPORT


def _report_method(run, indexes, pca, method):
    """The method the figures show (asked, else the statistics', else the run's analysis
    parameters', else :func:`mesoloop.rundir.default_method` of the table's) and its rows
    by axial strain."""
    if method is None and pca is not None:
        method = (pca.get("provenance", {}).get("parameters", {}) or {}).get("method")
    if method is None:
        method = read_analysis(run).method
    if indexes is None or "method" not in indexes:
        return method, indexes
    methods = list(dict.fromkeys(indexes["method"]))
    method = method if method in methods else rundir.default_method(methods)
    return method, indexes[indexes["method"] == method].sort_values("axial_strain")


def _macro_section(page, run, history, macro, sel, method):
    page.section("macro", "Macro-mechanics and loop number")
    if macro is not None and {"q", "volumetric_strain"} <= set(macro.columns):
        page.figure("fig12", figures.macro_curves(macro, sel, method),
                    f"Figure 12: q, loop number ({html.escape(str(method))}) and volumetric "
                    "strain against axial strain.")
        s0 = _sigma0(run)
        if s0 and history is not None and "sigma1" in history:
            page.figure("quasi_static", figures.quasi_static(history, s0),
                        "How far from quasi-static the loading was: the axial stress at the "
                        "top (moving) and bottom wall and the sample-average (Love) stress; "
                        "sigma3 against its target.")
    if history is None:
        page.add("<p class=note>No history.csv: no DEM run in this folder.</p>")
    if sel is not None and len(sel) and "n_loops" in sel:
        page.figure("fig13", figures.loops_and_z(sel, method),
                    "Figure 13a: loop number and coordination number against axial strain.")
    if history is not None:
        _field_section(page, history)


def _indexes_section(page, sel, macro, indexes, method):
    page.section("indexes", "Meso-structural indexes")
    page.add("<p class=note>Side definition: " + html.escape(_definition(method)) + "</p>")
    page.figure("fig14", figures.index_curves(sel, macro, "omega", method),
                "Figure 14: number percentages of L3, L4, L5 and L6+.")
    page.figure("fig15", figures.index_curves(sel, macro, "A", method),
                "Figure 15: area percentages of L3, L4, L5 and L6+.")
    if "method" in indexes and indexes["method"].nunique() > 1:
        page.figure("methods", figures.method_comparison(indexes),
                    f"{rundir.NUMBER_COLUMNS[0]} and {rundir.NUMBER_COLUMNS[-1]} by every "
                    "method and side definition.")


def _statistics_sections(page, pca, reg):
    if pca is not None:
        page.section("pca", "Principal components")
        page.figure("fig16", figures.pearson_heatmap(pca), "Figure 16: Pearson matrix.")
        _pca_section(pca, page)
    if reg is not None:
        page.section("regression", "Multivariate models")
        page.add("<p class=note>The coefficients as SPSS prints them: the constant first, "
                 "B and its standard error and 95 % confidence interval in the response's "
                 "unit (strains in %, q in kPa), the standardized Beta, t and its two-sided "
                 "significance.</p>")
        units = _regression_section(reg, page)
        page.figure("fig18", figures.fit_plots(reg, units),
                    "Figure 18: actual against calculated values.")


def _page_html(page, title):
    """The whole page: its sections with a navigation bar, the style, the version, under
    ``title`` (text, escaped here)."""
    from .. import __version__

    nav = "".join(f"<a href='#{k}'>{html.escape(t)}</a>" for k, t in page.sections)
    title = html.escape(title)
    return (f"<!doctype html><html lang=en><head><meta charset='utf-8'>"
            f"<meta name=viewport content='width=device-width, initial-scale=1'>"
            f"<title>{title}</title>"
            f"<style>{_CSS}</style></head><body>"
            f"<h1>{title}</h1><nav>{nav}</nav>"
            f"{''.join(page.parts)}"
            f"<p class=note>mesoloop {__version__}</p></body></html>\n")

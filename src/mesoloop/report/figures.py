"""The paper's figures, drawn from a run's result files (no computation of results here).

Every function takes already-computed tables (pandas DataFrames or the dicts of
``pca.json``/``regression.json``) and returns a :class:`matplotlib.figure.Figure`. pyplot is
not used, so no global matplotlib state is touched.
"""

import numpy as np
from matplotlib.figure import Figure

from ..rundir import AREA_COLUMNS, LOOP_TYPES, NUMBER_COLUMNS

__all__ = [
    "field_curves",
    "fit_plots",
    "image_comparison",
    "index_curves",
    "loops_and_z",
    "macro_curves",
    "method_comparison",
    "pearson_heatmap",
    "quasi_static",
    "sample_panels",
]

_COLOURS = ("tab:blue", "tab:orange", "tab:green", "tab:red")


def _pct(x):
    return 100.0 * np.asarray(x, dtype=float)


def _loading(history):
    """The loading stage of a history: the last isotropic record (axial strain 0) and the
    biaxial records after it; a table without ``stage`` as it is."""
    if history is None or "stage" not in history:
        return history
    iso = np.flatnonzero((history["stage"] == "isotropic").to_numpy())
    start = iso[-1] if len(iso) else 0
    rest = history.iloc[start:]
    return rest[(rest["stage"] == "biaxial") | (np.arange(len(rest)) == 0)]


def macro_curves(history, indexes=None, method=None):
    """Figure 12: (a) loop number and deviatoric stress, (b) volumetric strain, vs axial strain.

    Parameters
    ----------
    history : pandas.DataFrame
        ``axial_strain, volumetric_strain, q`` (strains as fractions, q in Pa), e.g.
        ``history.csv`` (its loading stage is drawn) or a run's rows of one method.
    indexes : pandas.DataFrame, optional
        ``axial_strain, n_loops`` of one method, drawn against the second axis.
    method : str, optional
        The method's name, for the axis label.

    Returns
    -------
    matplotlib.figure.Figure
        Not attached to pyplot (nothing global changes); the report saves it as PNG.
    """
    fig = Figure(figsize=(10, 4), layout="constrained")
    ax, bx = fig.subplots(1, 2)
    h = _loading(history)
    ax.plot(_pct(h["axial_strain"]), h["q"] / 1e3, color="k", label="q")
    ax.set_xlabel("axial strain (%)")
    ax.set_ylabel("deviatoric stress q (kPa)")
    if indexes is not None and len(indexes) and "n_loops" in indexes:
        a2 = ax.twinx()
        a2.plot(_pct(indexes["axial_strain"]), indexes["n_loops"], "o-", ms=3,
                color="tab:blue", label="N_l")
        a2.set_ylabel(f"loop number N_l ({method})", color="tab:blue")
    ax.set_title("(a) deviatoric stress and loop number")
    bx.plot(_pct(h["axial_strain"]), _pct(h["volumetric_strain"]), color="k")
    bx.axhline(0, color="0.7", lw=0.8)
    bx.set_xlabel("axial strain (%)")
    bx.set_ylabel("volumetric strain (%, dilation > 0)")
    bx.set_title("(b) volumetric strain")
    return fig


def loops_and_z(indexes, method):
    """Figure 13a: loop number and coordination number vs axial strain, with Euler's
    estimate ``N_l ~ N_p (Z/2 - 1)`` where the table has ``n_particles``.

    Parameters
    ----------
    indexes : pandas.DataFrame
        Rows of one method of ``indexes.csv``: ``axial_strain, n_loops`` and, where
        present, ``coordination_number, n_particles``.
    method : str
        The method's name, for the axis label.

    Returns
    -------
    matplotlib.figure.Figure
        Not attached to pyplot (nothing global changes); the report saves it as PNG.
    """
    fig = Figure(figsize=(6, 4), layout="constrained")
    ax = fig.subplots()
    ax.plot(_pct(indexes["axial_strain"]), indexes["n_loops"], "o-", ms=3, label="N_l")
    if "n_particles" in indexes and "coordination_number" in indexes:
        est = indexes["n_particles"] * (indexes["coordination_number"] / 2 - 1)
        ax.plot(_pct(indexes["axial_strain"]), est, "--", color="0.4",
                label="N_p (Z/2 - 1)")
    ax.set_xlabel("axial strain (%)")
    ax.set_ylabel(f"loop number N_l ({method})")
    if "coordination_number" in indexes:
        a2 = ax.twinx()
        a2.plot(_pct(indexes["axial_strain"]), indexes["coordination_number"], "s-", ms=3,
                color="tab:red")
        a2.set_ylabel("coordination number Z", color="tab:red")
    ax.legend(loc="upper right")
    return fig


def index_curves(indexes, history, kind, method):
    """Figures 14 (``kind="omega"``) and 15 (``kind="A"``): the four indexes vs axial
    strain above q and the volumetric strain.

    Parameters
    ----------
    indexes : pandas.DataFrame
        Rows of one method of ``indexes.csv`` (fractions; drawn in percent).
    history : pandas.DataFrame or None
        ``axial_strain, q, volumetric_strain`` for the top panel (SI, fractions); no top
        curves without it.
    kind : {"omega", "A"}
        Number (``omega_3 .. omega_6+``) or area (``A_3 .. A_6+``) percentages.
    method : str
        The method's name, for the title.

    Returns
    -------
    matplotlib.figure.Figure
        Not attached to pyplot (nothing global changes); the report saves it as PNG.
    """
    fig = Figure(figsize=(10, 7), layout="constrained")
    top, bottom = fig.subplots(2, 1, sharex=True, height_ratios=[1, 1.4])
    h = _loading(history)
    if h is not None and {"q", "volumetric_strain"} <= set(h.columns):
        top.plot(_pct(h["axial_strain"]), h["q"] / 1e3, color="k")
        top.set_ylabel("q (kPa)")
        t2 = top.twinx()
        t2.plot(_pct(h["axial_strain"]), _pct(h["volumetric_strain"]), color="0.5")
        t2.set_ylabel("volumetric strain (%)", color="0.5")
    name = "number" if kind == "omega" else "area"
    columns = NUMBER_COLUMNS if kind == "omega" else AREA_COLUMNS
    for col, c in zip(columns, _COLOURS):
        bottom.plot(_pct(indexes["axial_strain"]), _pct(indexes[col]), "o-", ms=3, color=c,
                    label=col)
    bottom.set_xlabel("axial strain (%)")
    bottom.set_ylabel(f"{name} percentage (%)")
    bottom.legend(ncols=4)
    bottom.set_title(f"{name} percentages of L3, L4, L5, L6+ ({method})")
    return fig


def pearson_heatmap(pca):
    """Figure 16: the Pearson matrix of the eight indexes, ``|R| > 0.7`` outlined.

    Parameters
    ----------
    pca : dict
        ``stats/pca.json`` as read: ``correlation`` (8, 8), ``variables`` and optionally
        ``multicollinear_threshold`` (default 0.7).

    Returns
    -------
    matplotlib.figure.Figure
        Not attached to pyplot (nothing global changes); the report saves it as PNG.
    """
    r = np.asarray(pca["correlation"], dtype=float)
    names = pca["variables"]
    fig = Figure(figsize=(7, 6), layout="constrained")
    ax = fig.subplots()
    im = ax.imshow(r, vmin=-1, vmax=1, cmap="RdBu_r")
    ax.set_xticks(range(len(names)), names, rotation=45, ha="right")
    ax.set_yticks(range(len(names)), names)
    thr = pca.get("multicollinear_threshold", 0.7)
    for i in range(len(names)):
        for j in range(len(names)):
            bold = abs(r[i, j]) > thr and i != j
            ax.text(j, i, f"{r[i, j]:.3f}", ha="center", va="center", fontsize=7,
                    weight="bold" if bold else "normal",
                    color="w" if abs(r[i, j]) > 0.6 else "k")
    fig.colorbar(im, ax=ax, label="Pearson R")
    ax.set_title(f"Pearson matrix (bold: |R| > {thr})")
    return fig


def fit_plots(regression, units=None):
    """Figure 18: actual against fitted values of each regression, with the 1:1 line.

    Parameters
    ----------
    regression : dict
        ``stats/regression.json`` as read: a dict per response with ``actual`` and
        ``fitted`` (values in the regression's units); other entries are skipped.
    units : dict, optional
        A response's ``(factor, unit)``: the values are multiplied by the factor (e.g.
        1e-3 to draw a stress regressed in Pa in kPa) and the unit goes on the axes.

    Returns
    -------
    matplotlib.figure.Figure
        Not attached to pyplot (nothing global changes); the report saves it as PNG.
    """
    units = units or {}
    names = [k for k in regression if isinstance(regression[k], dict) and "fitted" in
             regression[k]]
    fig = Figure(figsize=(4.5 * max(1, len(names)), 4), layout="constrained")
    axes = np.atleast_1d(fig.subplots(1, max(1, len(names))))
    for ax, name in zip(axes, names):
        reg = regression[name]
        factor, unit = units.get(name, (1.0, ""))
        f = factor * np.asarray(reg["fitted"], dtype=float)
        a = factor * np.asarray(reg["actual"], dtype=float)
        ax.plot(f, a, "o", ms=4)
        lo, hi = min(f.min(), a.min()), max(f.max(), a.max())
        ax.plot([lo, hi], [lo, hi], color="0.5", lw=0.8)
        suffix = f" ({unit})" if unit else ""
        ax.set_xlabel(f"calculated {name}{suffix}")
        ax.set_ylabel(f"actual {name}{suffix}")
        ax.set_title(f"R2 = {reg['r2']:.4f}")
    return fig


def quasi_static(history, sigma0):
    """How far from quasi-static a run was: sigma1 at the top and bottom wall, the
    sample-average (Love) stress, and sigma3 against the confining target.

    Parameters
    ----------
    history : pandas.DataFrame
        ``history.csv``: ``axial_strain, sigma1, sigma3`` and, where present,
        ``sigma1_bottom, love_yy`` (Pa; drawn in kPa); its loading stage is drawn.
    sigma0 : float
        The confining stress (Pa), the side walls' target.

    Returns
    -------
    matplotlib.figure.Figure
        Not attached to pyplot (nothing global changes); the report saves it as PNG.
    """
    fig = Figure(figsize=(10, 4), layout="constrained")
    ax, bx = fig.subplots(1, 2)
    h = _loading(history)
    e = _pct(h["axial_strain"])
    ax.plot(e, h["sigma1"] / 1e3, label="sigma1 (top wall)")
    if "sigma1_bottom" in h:
        ax.plot(e, h["sigma1_bottom"] / 1e3, label="sigma1 (bottom wall)")
    if "love_yy" in h:
        ax.plot(e, h["love_yy"] / 1e3, label="Love stress yy")
    ax.set_xlabel("axial strain (%)")
    ax.set_ylabel("stress (kPa)")
    ax.legend()
    ax.set_title("axial stress at both ends and in the sample")
    bx.plot(e, 100 * (h["sigma3"] / sigma0 - 1), color="k")
    bx.axhspan(-2, 2, color="0.9")
    bx.set_xlabel("axial strain (%)")
    bx.set_ylabel("sigma3 / sigma0 - 1 (%)")
    bx.set_title("confining stress (grey: within 2 %)")
    return fig


def method_comparison(indexes):
    """omega_3 and omega_6+ of every method in the table, to compare side definitions.

    Parameters
    ----------
    indexes : pandas.DataFrame
        ``indexes.csv``: ``method, axial_strain`` and the number fractions.

    Returns
    -------
    matplotlib.figure.Figure
        Not attached to pyplot (nothing global changes); the report saves it as PNG.
    """
    fig = Figure(figsize=(10, 4), layout="constrained")
    axes = fig.subplots(1, 2)
    for ax, col in zip(axes, (NUMBER_COLUMNS[0], NUMBER_COLUMNS[-1])):
        for m, g in indexes.groupby("method"):
            ax.plot(_pct(g["axial_strain"]), _pct(g[col]), "o-", ms=3, label=m)
        ax.set_xlabel("axial strain (%)")
        ax.set_ylabel(f"{col} (%)")
        ax.legend()
    return fig


# -- the paper's Figure 11 for a run: the sample, the contact network and the loops ---------
#: Colours of the loop types (L3, L4, L5, L6+ in the order of LOOP_TYPES); other labels
#: (loops of fewer than 3 sides) are grey.
_LOOP_COLOURS = ("#d62728", "#ff7f0e", "#2ca02c", "#1f77b4")
_OTHER_LOOP = "#bbbbbb"


def _loop_colour(types):
    table = dict(zip(LOOP_TYPES, _LOOP_COLOURS))
    return [table.get(str(t), _OTHER_LOOP) for t in types]


def _polygons(positions, particle_lists):
    """Polygons of loops from their particle lists (ids around the loop, space separated)."""
    out = []
    for text in particle_lists:
        ids = np.array(str(text).split(), dtype=np.int64)
        out.append(positions[ids])
    return out


def _frame_sample(ax, walls, positions, radius):
    """The walls drawn and the view fitted to them; without walls (a snapshot made by
    other means, or walls that enclose nothing) the view fits the disks."""
    x0 = x1 = y0 = y1 = 0.0
    if walls is not None:
        x0, x1, y0, y1 = (float(v) for v in walls)
    if x1 > x0 and y1 > y0:
        ax.plot([x0, x1, x1, x0, x0], [y0, y0, y1, y1, y0], color="k", lw=1.2)
    elif len(positions):
        r = float(radius.max()) if len(radius) else 0.0
        (x0, y0), (x1, y1) = positions.min(axis=0) - r, positions.max(axis=0) + r
    pad = 0.02 * max(x1 - x0, y1 - y0) or 1.0
    ax.set_xlim(x0 - pad, x1 + pad)
    ax.set_ylim(y0 - pad, y1 + pad)
    ax.set_aspect("equal")
    ax.set_xticks([])
    ax.set_yticks([])


def sample_panels(snapshot, loops, type_column, title):
    """Figure 11 for one snapshot: (a) the disks, (b) the contact network with line width
    by normal force, (c) the exact loops coloured by type.

    Parameters
    ----------
    snapshot : dict of str to ndarray
        A snapshot's arrays (:func:`mesoloop.rundir.read_snapshot_arrays`).
    loops : pandas.DataFrame or None
        Its loop table (``RUN/loops/NNNNN_graph.csv``) with ``particles`` and
        ``type_column``.
    type_column : str
        ``type`` (sides = particles around the loop) or ``junction_type``.
    title : str

    Returns
    -------
    matplotlib.figure.Figure
        Not attached to pyplot (nothing global changes); the report saves it as PNG.
    """
    from matplotlib.collections import EllipseCollection, LineCollection, PolyCollection
    from matplotlib.patches import Patch

    pos = np.asarray(snapshot["position"], dtype=float)
    rad = np.asarray(snapshot["radius"], dtype=float)
    con = np.asarray(snapshot["contacts"], dtype=np.int64).reshape(-1, 2)
    walls = snapshot.get("walls")
    fig = Figure(figsize=(11, 7.2), layout="constrained")
    axes = fig.subplots(1, 3)
    d = 2 * rad
    axes[0].add_collection(EllipseCollection(d, d, np.zeros_like(d), units="xy",
                                             offsets=pos, offset_transform=axes[0].transData,
                                             facecolors="0.82", edgecolors="0.35",
                                             linewidths=0.3))
    axes[0].set_title(f"(a) sample: {len(pos)} disks")
    segments = np.stack([pos[con[:, 0]], pos[con[:, 1]]], axis=1)
    fn = np.asarray(snapshot.get("normal_force", np.ones(len(con))), dtype=float)
    mean = fn.mean() if len(fn) and fn.mean() > 0 else 1.0
    # line width proportional to the force (mean force: 0.8 pt), so force chains stand out
    widths = np.clip(0.8 * fn / mean, 0.05, 4.0)
    axes[1].add_collection(LineCollection(segments, linewidths=widths, colors="k"))
    axes[1].set_title(f"(b) contact network: {len(con)} contacts,\n"
                      f"line width by normal force (mean {mean:.3g} N)")
    if loops is not None and len(loops):
        polys = _polygons(pos, loops["particles"])
        axes[2].add_collection(PolyCollection(polys, facecolors=_loop_colour(loops[type_column]),
                                              edgecolors="0.25", linewidths=0.2))
        counts = loops[type_column].astype(str).value_counts()
        handles = [Patch(color=c, label=f"{t} ({counts.get(t, 0)})")
                   for t, c in zip(LOOP_TYPES, _LOOP_COLOURS)]
        handles.append(Patch(color=_OTHER_LOOP, label="fewer than 3 sides"))
        axes[2].legend(handles=handles, loc="upper center", bbox_to_anchor=(0.5, -0.01),
                       ncols=3, fontsize=8, frameon=False)
        side = "junction sides" if type_column == "junction_type" else "particles around it"
        axes[2].set_title(f"(c) {len(loops)} exact loops by type\n({side})")
    else:
        axes[2].set_title("(c) no loop table for this snapshot")
    for ax in axes:
        _frame_sample(ax, walls, pos, rad)
    fig.suptitle(title)
    return fig


def image_comparison(image, world_to_pixel, positions, graph_loops, graph_type, image_loops,
                     image_type, agree, title):
    """The loops recognised from a snapshot's image beside its exact loops.

    Parameters
    ----------
    image : (H, W) ndarray
        The rendered contact-network image (``RUN/images/NNNNN.png``).
    world_to_pixel : callable
        Network coordinates (K, 2) -> pixel ``(col, row)``, the image's stored mapping.
    positions : (N, 2) ndarray
    graph_loops : pandas.DataFrame
        Exact loops (``particles`` and ``graph_type``).
    image_loops : pandas.DataFrame
        Loops from the image (``x, y`` in pixels, ``image_type``).
    graph_type : str
        The column of ``graph_loops`` with the loop type (``junction_type`` to compare
        with the image's junction count).
    image_type : str
        The column of ``image_loops`` with the loop type.
    agree : (len(graph_loops),) bool ndarray
        Whether each exact loop has one image loop of its type inside it; the others are
        outlined in black.
    title : str

    Returns
    -------
    matplotlib.figure.Figure
        Not attached to pyplot (nothing global changes); the report saves it as PNG.
    """
    from matplotlib.collections import PolyCollection
    from matplotlib.patches import Patch

    fig = Figure(figsize=(11, 7.8), layout="constrained")
    ax, bx = fig.subplots(1, 2, sharex=True, sharey=True)
    ax.imshow(image, cmap="gray", vmin=0, vmax=255, interpolation="nearest")
    ax.scatter(image_loops["x"], image_loops["y"], s=6,
               c=_loop_colour(image_loops[image_type]), edgecolors="none")
    ax.set_title(f"(a) the image and its {len(image_loops)} loops\n(a dot per loop, "
                 "coloured by its Q-Y type)")
    pixel_polys = [world_to_pixel(p) for p in _polygons(positions, graph_loops["particles"])]
    bx.imshow(np.full_like(image, 255), cmap="gray", vmin=0, vmax=255)
    bx.add_collection(PolyCollection(pixel_polys, facecolors=_loop_colour(
        graph_loops[graph_type]), edgecolors="0.6", linewidths=0.2))
    bad = [p for p, ok in zip(pixel_polys, agree) if not ok]
    bx.add_collection(PolyCollection(bad, facecolors="none", edgecolors="k", linewidths=1.6))
    bx.set_title(f"(b) the {len(graph_loops)} exact loops by junction type;\n"
                 f"outlined: the {len(bad)} where the image differs")
    handles = [Patch(color=c, label=t) for t, c in zip(LOOP_TYPES, _LOOP_COLOURS)]
    handles.append(Patch(facecolor="none", edgecolor="k", label="image differs"))
    bx.legend(handles=handles, loc="upper center", bbox_to_anchor=(0.5, -0.01), ncols=5,
              fontsize=8, frameon=False)
    for a in (ax, bx):
        a.set_xticks([])
        a.set_yticks([])
    fig.suptitle(title)
    return fig


def field_curves(history, available):
    """What the field reports beside the paper's curves, against axial strain.

    Parameters
    ----------
    history : pandas.DataFrame
        ``history.csv`` (the loading stage is drawn).
    available : set of str
        The columns it has (older runs lack the later ones; their panels say so).

    Returns
    -------
    matplotlib.figure.Figure
        Not attached to pyplot (nothing global changes); the report saves it as PNG.
    """
    fig = Figure(figsize=(13, 7.5), layout="constrained")
    axes = fig.subplots(2, 3).ravel()
    h = _loading(history)
    e = _pct(h["axial_strain"])

    def draw(ax, columns, ylabel, title, log=False, twin=None):
        have = [(c, lab) for c, lab in columns if c in available]
        if not have:
            ax.text(0.5, 0.5, "not in this run's history", ha="center", va="center",
                    transform=ax.transAxes, color="0.4")
        for c, lab in have:
            ax.plot(e, h[c], label=lab)
        if twin is not None and twin[0] in available:
            t2 = ax.twinx()
            t2.plot(e, h[twin[0]], color="0.4", ls="--", label=twin[1])
            t2.set_ylabel(twin[1], color="0.4")
        if log:
            ax.set_yscale("log")
        ax.set_xlabel("axial strain (%)")
        ax.set_ylabel(ylabel)
        ax.set_title(title)
        if len(have) > 1:
            ax.legend(fontsize=8)

    draw(axes[0], [("sin_phi_walls", "walls: (sigma1 - sigma3) / (sigma1 + sigma3)"),
                   ("sin_phi_love", "Love stress, principal values")],
         "sin phi (mobilised)", "(a) mobilised friction")
    draw(axes[1], [("area_fraction", "area fraction")], "area fraction",
         "(b) area fraction and void ratio (dashed)", twin=("void_ratio", "void ratio"))
    draw(axes[2], [("coordination_number", "Z (all disks)"),
                   ("mechanical_coordination_number", "Z_m (rattlers removed)")],
         "coordination number", "(c) coordination number")
    draw(axes[3], [("fabric_anisotropy", "a_c (contact normals)"),
                   ("force_fabric_anisotropy", "a_f (force-weighted)"),
                   ("force_anisotropy", "a_n (normal forces)")],
         "anisotropy", "(d) fabric anisotropies")
    draw(axes[4], [("fabric_angle", "major direction of the contact fabric")],
         "degrees from x (90: vertical)", "(e) fabric direction")
    axes[4].set_ylim(0, 180)
    draw(axes[5], [("unbalanced_ratio", "unbalanced force ratio")], "unbalanced ratio",
         "(f) unbalanced force ratio and kinetic energy (dashed)", log=True,
         twin=("kinetic_energy", "kinetic energy (J)"))
    if "kinetic_energy" in available:
        fig.axes[-1].set_yscale("log")
    return fig

"""The report's section "Beside the loops": rigid clusters, force chains, loop transitions.

Drawn from ``indexes.csv`` (the measures' columns) and ``transitions.csv``; the snapshot
drawn at the peak has its chains and rigid clusters found again for the drawing (the run
keeps their counts, not their members).
"""

import html

import numpy as np
import pandas as pd
from matplotlib.figure import Figure

from .. import rundir

__all__ = ["beside_the_loops", "measure_curves", "measures_snapshot"]

#: Panels of :func:`measure_curves`: (title, columns, labels).
_PANELS = (
    ("rigid clusters", ("rigid_contact_fraction", "rigid_particle_fraction",
                        "rigid_largest_fraction", "floppy_modes_per_particle"),
     ("contacts in clusters", "particles in clusters", "largest cluster",
      "floppy modes / particle")),
    ("rigid skeleton's loops", rundir.RIGID_LOOP_COLUMNS, rundir.LOOP_TYPES),
    ("force chains", ("chain_particle_fraction", "chain_stress_ratio"),
     ("particles in chains", "chain stress / mean stress")),
    ("chain orientation", ("chain_angle_to_axis",), ("mean angle to the loading axis (deg)",)),
    ("loop transitions (events per unit strain)",
     ("tr_merge_rate", "tr_split_rate", "tr_birth_rate", "tr_death_rate",
      "tr_rearrange_rate"),
     ("merged", "split", "born", "gone", "rearranged")),
)


def measure_curves(sel):
    """Each measure against axial strain (one panel a group of :data:`_PANELS` present).

    Parameters
    ----------
    sel : pandas.DataFrame
        Rows of one method of ``indexes.csv``: ``axial_strain`` (a fraction, drawn in
        percent) and the measures' columns it has.

    Returns
    -------
    matplotlib.figure.Figure
        Not attached to pyplot; the report saves it as PNG.
    """
    panels = [p for p in _PANELS if any(c in sel for c in p[1])]
    fig = Figure(figsize=(11, 2.6 * ((len(panels) + 1) // 2)), layout="constrained")
    axes = np.atleast_1d(fig.subplots((len(panels) + 1) // 2, 2)).ravel()
    e = 100.0 * sel["axial_strain"].to_numpy(dtype=float)
    for ax, (title, cols, labels) in zip(axes, panels):
        for c, lab in zip(cols, labels):
            if c in sel:
                ax.plot(e, pd.to_numeric(sel[c], errors="coerce"), "o-", ms=2.5, label=lab)
        ax.set_title(title, fontsize=10)
        ax.set_xlabel("axial strain (%)")
        ax.legend(fontsize=7)
    for ax in axes[len(panels):]:
        ax.set_visible(False)
    return fig


def measures_snapshot(arrays, chains, clusters, title):
    """A snapshot's contact network with its rigid clusters and force chains drawn.

    Parameters
    ----------
    arrays : dict
        The snapshot's arrays (:func:`mesoloop.rundir.read_snapshot_arrays`).
    chains : mesoloop.chains.ForceChains or None
    clusters : mesoloop.rigidity.RigidClusters or None
    title : str

    Returns
    -------
    matplotlib.figure.Figure
        Not attached to pyplot; the report saves it as PNG.
    """
    from matplotlib.collections import LineCollection

    pos = np.asarray(arrays["position"], dtype=float)
    con = np.asarray(arrays["contacts"], dtype=np.int64).reshape(-1, 2)
    fig = Figure(figsize=(11, 7.2), layout="constrained")
    axes = fig.subplots(1, 2)
    seg = np.stack([pos[con[:, 0]], pos[con[:, 1]]], axis=1) if len(con) else \
        np.zeros((0, 2, 2))
    for ax in axes:
        ax.add_collection(LineCollection(seg, linewidths=0.4, colors="0.7"))
        ax.set_aspect("equal")
        ax.autoscale_view()
        ax.set_xticks([])
        ax.set_yticks([])
    if clusters is not None and clusters.n_clusters:
        lab = clusters.contact_label
        cmap = ["tab:blue", "tab:orange", "tab:green", "tab:purple", "tab:brown",
                "tab:pink", "tab:olive", "tab:cyan"]
        colours = [cmap[k % len(cmap)] for k in lab[lab >= 0]]
        axes[0].add_collection(LineCollection(seg[lab >= 0], linewidths=1.2, colors=colours))
        axes[0].set_title(f"(a) {clusters.n_clusters} rigid clusters (colours; largest "
                          f"{100 * clusters.largest_fraction:.0f} % of the particles)")
    else:
        axes[0].set_title("(a) no rigid cluster" if clusters is not None else
                          "(a) rigid clusters not computed")
    if chains is not None and chains.n_chains:
        pairs = []
        for k, p in enumerate(chains.particles):
            pairs.extend(zip(p[:-1], p[1:]))
            if chains.closed[k]:
                pairs.append((p[-1], p[0]))
        key = {(int(a), int(b)): e for e, (a, b) in enumerate(con)}
        rows = [key.get((int(a), int(b)), key.get((int(b), int(a)))) for a, b in pairs]
        rows = np.asarray([r for r in rows if r is not None], dtype=np.int64)
        axes[1].add_collection(LineCollection(seg[rows], linewidths=2.0, colors="tab:red"))
        axes[1].set_title(f"(b) {chains.n_chains} force chains (red), "
                          f"{100 * len(chains.members) / len(pos):.0f} % of the particles")
    else:
        axes[1].set_title("(b) no force chain" if chains is not None else
                          "(b) force chains not computed (no contact forces)")
    fig.suptitle(title)
    return fig


def _matrix_table(frame):
    """The summed transition counts of ``transitions.csv`` rows as a 4 x 4 frame."""
    m = np.array([[frame[f"{a}>{b}"].sum() for b in rundir.LOOP_TYPES]
                  for a in rundir.LOOP_TYPES], dtype=float)
    out = pd.DataFrame(m, columns=[f"to {t}" for t in rundir.LOOP_TYPES])
    out.insert(0, "from", list(rundir.LOOP_TYPES))
    out["born"] = [np.nan] * 4
    out["gone"] = [frame[f"gone_{t}"].sum() for t in rundir.LOOP_TYPES]
    out.loc[len(out)] = ["born"] + [frame[f"born_{t}"].sum() for t in rundir.LOOP_TYPES] + \
        [np.nan, np.nan]
    return out


def beside_the_loops(page, run, sel, macro, table):
    """Add the section to ``page`` (see the module notes).

    Parameters
    ----------
    page : the report's page
    run : Path
    sel : pandas.DataFrame
        The rows of one method of ``indexes.csv``, by axial strain.
    macro : pandas.DataFrame or None
        The history (for the peak of q), else ``sel``.
    table : callable
        ``table(frame, name, **kw)`` adds a table and its CSV to the page.
    """
    from ..stats.measures import measure_correlations

    cols = [c for m in (rundir.RIGIDITY, rundir.CHAINS, rundir.TRANSITIONS)
            for c in rundir.MEASURE_COLUMNS[m] if c in sel and c != "tr_balance_holds"]
    if not cols:
        return
    page.section("beside", "Beside the loops")
    page.add("<p class=note>Rigid clusters by the pebble game (mesoloop.rigidity), force "
             "chains by the criterion of Peters et al. (2005) (mesoloop.chains), and the "
             "loops' transitions from each snapshot to the next (mesoloop.transitions); "
             "definitions in docs/measures.md.</p>")
    page.figure("beside_curves", measure_curves(sel),
                "Each measure against axial strain (the rates: events between a snapshot "
                "and the one before, per unit of the axial-strain step).")
    corr = measure_correlations(sel, cols)
    corr.insert(0, "measure", corr.index)
    page.add("<p>Pearson's r of each measure with q and the volumetric strain over the "
             "snapshots (n: snapshots where both have a value):</p>")
    table(corr.reset_index(drop=True), "beside_correlations.csv")
    if "tr_balance_holds" in sel:
        held = sel["tr_balance_holds"].dropna()
        bad = int((held.astype(str) != "True").sum())
        page.add(f"<p>The loop balance (before + born - gone, merges and splits counted) "
                 f"held on {len(held) - bad} of {len(held)} pairs of snapshots"
                 f"{'' if not bad else ' <b>and failed on ' + str(bad) + '</b>'}.</p>")
    src = macro if macro is not None and "q" in macro else sel
    peak = float(src["axial_strain"].to_numpy(dtype=float)[np.nanargmax(
        src["q"].to_numpy(dtype=float))]) if "q" in src and len(src) else np.nan
    tpath = run / rundir.TRANSITIONS_FILE
    if tpath.is_file():
        tr = pd.read_csv(tpath)
        if len(tr):
            before = tr[tr["axial_strain"] <= peak + 1e-12]
            after = tr[tr["axial_strain"] > peak + 1e-12]
            for name, part in (("up to the peak", before), ("after the peak", after)):
                if not len(part):
                    continue
                step = float(part["strain_step"].abs().sum())
                page.add(f"<p>Loop transitions {name} of q (axial strain {100 * peak:.2f} "
                         f"%): counts over {len(part)} pairs of snapshots, "
                         f"{100 * step:.2f} % of axial strain; each pair of loops in one "
                         "event (kept on the diagonal), born and gone apart.</p>")
                m = _matrix_table(part)
                table(m, f"transitions_{'before' if name.startswith('up') else 'after'}"
                         "_peak.csv", digits=0)
    _peak_snapshot(page, run, sel, peak)


def _peak_snapshot(page, run, sel, peak):
    from ..network import read_snapshot

    stems = sel["snapshot"].astype(str).tolist()
    if not stems or not np.isfinite(peak):
        return
    e = sel["axial_strain"].to_numpy(dtype=float)
    k = int(np.argmin(np.abs(e - peak)))
    stem, peak_e = stems[k], e[k]
    path = run / rundir.SNAPSHOTS_DIR / f"{stem}.npz"
    if not path.is_file() and stem.isdigit():
        # the table's reader takes 00022 for a number
        stem = rundir.snapshot_name(int(stem))[:-4]
        path = run / rundir.SNAPSHOTS_DIR / f"{stem}.npz"
    if not path.is_file():
        return
    net = read_snapshot(path)
    chains = clusters = None
    if net.normal_force is not None and net.n_contacts:
        from ..chains import force_chains

        chains = force_chains(net)
    if "rigid_particle_fraction" in sel:
        from .._measures import run_friction
        from ..rigidity import rigid_clusters

        clusters = rigid_clusters(net, friction=run_friction(run))
    arrays = rundir.read_snapshot_arrays(path)
    page.figure(f"beside_{stem}", measures_snapshot(arrays, chains, clusters,
                                                    f"snapshot {stem}, axial strain "
                                                    f"{100 * float(peak_e):.2f} %"),
                f"The snapshot nearest the peak of q ({html.escape(stem)}): (a) its rigid "
                "clusters, each in one colour over the contact network, (b) its force "
                "chains in red.")

"""The whole study on one run directory: snapshots -> loops -> indexes -> statistics -> report.

This is the only module that knows every stage; each stage stays usable on its own, and
:func:`run_study` does what ``mesoloop run`` does. The run directory's names are those of
:mod:`mesoloop.rundir`::

    RUN/snapshots/NNNNN.npz  ->  RUN/loops/NNNNN_graph.csv   (exact loops, network module)
                             ->  RUN/images/NNNNN.png        (rendered contact network)
                             ->  RUN/loops/NNNNN_image.csv   (Q-Y loops from the image)
                             ->  RUN/loops/NNNNN_rows.json   (the snapshot's index rows,
                                                              written last: its results
                                                              are complete or absent)
    all snapshots            ->  RUN/indexes.csv             (one row per snapshot and method;
                                                              provenance in indexes.json)
    RUN/indexes.csv          ->  RUN/stats/                  (Pearson, PCA, regression)
    everything               ->  RUN/report.html

Methods in ``indexes.csv`` (column ``method``, :data:`mesoloop.rundir.METHODS`):

``graph``
    exact loops, sides = particles around the loop;
``graph_junctions``
    exact loops, sides = particles with 3 or more contacts (what an image shows);
``image``
    loops recognised from the rendered image, sides = Q-Y junction corners (the paper's);
``image_bends``
    the same loops with bends (2-contact particles) counted too.

Snapshots are analysed in ``jobs`` processes on this machine, or as tasks of a
``dask.distributed`` cluster (``dask``: the scheduler's address; the run directory must
then be on a file system that the workers share). The outputs are the same bytes whatever
the parallelism, and a rerun after a kill redoes only the snapshots whose results are
missing.

The parameters of the analysis are an :class:`mesoloop.config.AnalysisConfig`: a run is
analysed with those of its ``config.toml`` (``[analysis]``; the defaults where it has none),
a function's keyword arguments replace single ones, and what ran is recorded in
``config.toml`` again.
"""

import json
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd

from . import rundir
from ._csv import write_columns
from ._io import provenance, write_csv, write_json
from ._parallel import default_jobs
from ._progress import progress_bar, progress_write
from .config import AnalysisConfig, analysis_with, read_analysis, save_analysis
from .errors import InputError
from .indexes import index_columns, loop_indexes
from .rundir import list_snapshots  # noqa: F401  (its home is rundir; kept importable here)

__all__ = ["METHODS", "STRAIN_SLACK", "StudyResult", "analyse_snapshot", "analyse_network",
           "analyse_run", "run_statistics", "run_study", "default_jobs"]

METHODS = rundir.METHODS

#: Snapshots are taken at the first step past each strain mark (0.1 %, 0.2 %, ...), so a
#: row at 2.00004 % belongs to the 2 % mark: strain limits get this much slack.
STRAIN_SLACK = 1e-4

#: Scalars of a snapshot copied into its rows of ``indexes.csv``.
_MACRO = rundir.MACRO_COLUMNS


def analyse_snapshot(path, *, images=AnalysisConfig.images,
                     px_per_diameter=AnalysisConfig.px_per_diameter,
                     line_width=AnalysisConfig.line_width, min_area=AnalysisConfig.min_area,
                     probe=AnalysisConfig.probe, loops_dir=None, images_dir=None, scalars=(),
                     measures=(rundir.LOOPS,), friction=None):
    """Loops and indexes of one snapshot, by every method.

    Parameters
    ----------
    path : path
        A snapshot ``.npz`` (see :func:`mesoloop.network.read_snapshot`).
    images : bool
        Also render the contact network and recognise its loops from the image.
    px_per_diameter, line_width : float
        Rendering scale (pixels per mean diameter) and line width (pixels).
    min_area, probe : int
        Smallest loop interior (pixels) and Q-Y probe distance (pixels) of the image
        technique (:func:`mesoloop.image.recognize`).
    loops_dir, images_dir : path, optional
        Where to write the loop tables and the image (nothing is written when None).
    scalars : sequence of str
        Further scalars of the snapshot copied into its rows after the macro columns
        (e.g. ``step``, ``time`` for a series of the user's frames); NaN where absent.
    measures : sequence of str
        Measures of :data:`mesoloop.rundir.MEASURES` whose columns the rows get after the
        indexes (``rigidity``, ``chains``; ``transitions`` needs the snapshot before and is
        added by :func:`analyse_run`).
    friction : float, optional
        Coulomb coefficient of the contacts, for the rigidity's sliding test.

    Returns
    -------
    list of dict
        One row per method: ``snapshot, method`` and the snapshot's macro scalars, network
        counts, ``n_loops, n_small, omega_3 .. omega_6+, A_3 .. A_6+``, then the columns
        of the measures.
    """
    from .network import read_snapshot

    path = Path(path)
    return analyse_network(read_snapshot(path), path.stem, images=images,
                           px_per_diameter=px_per_diameter, line_width=line_width,
                           min_area=min_area, probe=probe, loops_dir=loops_dir,
                           images_dir=images_dir, scalars=scalars, measures=measures,
                           friction=friction)


def analyse_network(net, stem, *, images=AnalysisConfig.images,
                    px_per_diameter=AnalysisConfig.px_per_diameter,
                    line_width=AnalysisConfig.line_width, min_area=AnalysisConfig.min_area,
                    probe=AnalysisConfig.probe, loops_dir=None, images_dir=None, scalars=(),
                    measures=(rundir.LOOPS,), friction=None):
    """Loops and indexes of one network by every method.

    Parameters
    ----------
    net : mesoloop.network.ContactNetwork
        The network; its macro and other scalars come from ``net.meta``.
    stem : str
        Names the rows (column ``snapshot``) and the files written.
    images, px_per_diameter, line_width, min_area, probe, loops_dir, images_dir, scalars
        As for :func:`analyse_snapshot`.
    measures, friction
        As for :func:`analyse_snapshot`.

    Returns
    -------
    list of dict
        One row per method, as :func:`analyse_snapshot` returns.
    """
    from .network import euler_check, find_loops, render_network

    loops = find_loops(net)
    eu = euler_check(net, loops)
    base = {"snapshot": stem}
    for key in _MACRO:
        value = net.meta.get(key)
        base[key] = float(value) if value is not None else np.nan
    for key in scalars:
        value = net.meta.get(key)
        # a step stays an integer in the table; a missing scalar is NaN
        base[key] = (np.nan if value is None else
                     int(value) if isinstance(value, (int, np.integer)) else float(value))
    base.update(n_particles=net.n_particles, n_contacts=net.n_contacts,
                n_rattlers=net.n_rattlers, coordination_number=net.coordination_number,
                mechanical_coordination_number=net.mechanical_coordination_number,
                euler_holds=eu["holds"])
    from ._measures import snapshot_columns

    extra = snapshot_columns(net, measures, friction)
    rows = []
    for method, sides in ((rundir.GRAPH, loops.sides),
                          (rundir.GRAPH_JUNCTIONS, loops.junction_sides)):
        rows.append({**base, "method": method, **index_columns(loop_indexes(sides,
                                                                            loops.area)),
                     **extra})
    if loops_dir is not None:
        write_columns(Path(loops_dir) / f"{stem}_{rundir.GRAPH}.csv", loops.columns())
    if images:
        from .image import recognize

        rend = render_network(net, px_per_diameter=px_per_diameter, line_width=line_width)
        if images_dir is not None:
            rend.save(Path(images_dir) / f"{stem}.png")
        if net.n_contacts == 0:
            # a frame before the first contact (a loose packing) draws a blank image: it
            # has no loops, rather than being a bad image
            t = pd.DataFrame({"border": np.zeros(0, bool), "area": np.zeros(0),
                              "junction_sides": np.zeros(0, np.int64),
                              "sides": np.zeros(0, np.int64)})
        else:
            t = recognize(rend.image, bends=True, px_per_m=rend.px_per_m,
                          min_area=min_area, probe=probe).table
        keep = ~t["border"].to_numpy()
        area = t["area"].to_numpy(dtype=float)
        for method, col in ((rundir.IMAGE, "junction_sides"), (rundir.IMAGE_BENDS, "sides")):
            ix = loop_indexes(t[col].to_numpy(), area, include=keep)
            rows.append({**base, "method": method, **index_columns(ix), **extra})
        if loops_dir is not None:
            write_csv(Path(loops_dir) / f"{stem}_{rundir.IMAGE}.csv", t)
    return rows


def _source_stamp(path):
    st = path.stat()
    return {"file": path.name, "size": st.st_size, "mtime_ns": st.st_mtime_ns}


def _cached_rows(run, path, params):
    """The rows of a snapshot analysed before with the same parameters, or None."""
    rows_file = rundir.rows_path(run, path.stem)
    if not rows_file.is_file():
        return None
    try:
        saved = json.loads(rows_file.read_text())
    except (OSError, ValueError):
        return None  # unreadable: analysed again
    if saved.get("parameters") != params or saved.get("source") != _source_stamp(path):
        return None
    # NaN is written as null (JSON has none); no row value is legitimately null
    return [{k: (np.nan if v is None else v) for k, v in row.items()}
            for row in saved.get("rows", [])]


def _analyse_task(run, path, params):
    """One snapshot's analysis, its files written and its rows file last (worker side)."""
    run, path = Path(run), Path(path)
    try:
        rows = analyse_snapshot(path, images=params["images"],
                                px_per_diameter=params["px_per_diameter"],
                                line_width=params["line_width"],
                                min_area=params["min_area"], probe=params["probe"],
                                loops_dir=run / rundir.LOOPS_DIR,
                                images_dir=run / rundir.IMAGES_DIR if params["images"]
                                else None, scalars=params.get("scalars", ()),
                                measures=params.get("measures", (rundir.LOOPS,)),
                                friction=params.get("friction"))
    except InputError as exc:
        return path.name, None, str(exc)
    write_json(rundir.rows_path(run, path.stem), {"parameters": params,
                                            "source": _source_stamp(path), "rows": rows})
    return path.name, rows, None


@dataclass
class _Work:
    run: Path
    paths: list
    params: dict
    results: dict
    failures: dict


def _run_tasks(work, jobs, dask, progress):
    from ._parallel import map_tasks

    todo = [p for p in work.paths if p.name not in work.results]
    bar = progress_bar(total=len(work.paths), desc="loops", unit="snapshot", enabled=progress)
    bar.update(len(work.paths) - len(todo))

    def collect(k, result):
        name, rows, error = result
        if error is None:
            work.results[name] = rows
        else:
            work.failures[name] = error
            progress_write(f"mesoloop: error: {error}")
        bar.update(1)

    try:
        map_tasks(_analyse_task, [(str(work.run), str(p), work.params) for p in todo],
                  collect, jobs=jobs, dask=dask, first_here=True)
    finally:
        bar.close()


def analyse_run(run_dir, *, analysis=None, images=None, px_per_diameter=None,
                line_width=None, progress=False, jobs=None, dask=None, scalars=(),
                provenance_extra=None, measures=None):
    """Analyse every snapshot of a run and write ``RUN/indexes.csv``.

    The parameters used are recorded in ``RUN/config.toml`` (its ``[analysis]`` table).

    Parameters
    ----------
    run_dir : path
    analysis : mesoloop.config.AnalysisConfig, optional
        The parameters (default: the run's own, :func:`mesoloop.config.read_analysis`);
        this stage uses ``images``, ``px_per_diameter``, ``line_width``, ``min_area``,
        ``probe`` and ``measures``: those of :data:`mesoloop.rundir.MEASURES` (the loops
        always among them), each beside the loops adding its columns of
        :data:`mesoloop.rundir.MEASURE_COLUMNS` (the transitions also write
        ``RUN/transitions.csv``); the rigidity's sliding test uses the friction of the
        run's ``config.toml`` where it has one.
    images : bool, optional
        Replaces ``analysis.images``: also render each snapshot and recognise its loops
        from the image.
    px_per_diameter, line_width : float, optional
        Replace ``analysis.px_per_diameter`` and ``analysis.line_width``: rendering scale
        (pixels per mean diameter) and line width (pixels) of the images.
    progress : bool
        A progress bar on stderr.
    jobs : int, optional
        Processes on this machine (default :func:`default_jobs`).
    dask : str or distributed.Client, optional
        Send the snapshots to this ``dask.distributed`` scheduler instead.
    scalars : sequence of str
        Further snapshot scalars for the table, after the macro columns (a series of the
        user's frames adds ``step`` and ``time``).
    provenance_extra : dict, optional
        More to record in ``indexes.json`` (what the snapshots were made from).
    measures : str or sequence of str, optional
        Replaces ``analysis.measures`` (a comma-separated string, ``"all"``, or names).

    Returns
    -------
    pandas.DataFrame
        The indexes table (also written), sorted by snapshot then method.

    Raises
    ------
    InputError
        The run has no snapshots, or some failed: each is named (the others are analysed
        and kept, so that a rerun does only those), and ``indexes.csv`` is not written.
    """
    run = Path(run_dir)
    if not run.is_dir():
        raise InputError("is not a run directory", run)
    jobs = default_jobs() if jobs is None else int(jobs)
    if jobs < 1:
        raise InputError(f"must be at least 1, got {jobs}", "jobs")
    from ._measures import parse_measures, run_friction

    analysis = analysis_with(read_analysis(run) if analysis is None else analysis,
                             images=images, px_per_diameter=px_per_diameter,
                             line_width=line_width,
                             measures=None if measures is None else
                             parse_measures(measures, "measures="))
    measures = parse_measures(analysis.measures)  # in their order, the loops first
    params = {"images": analysis.images, "px_per_diameter": analysis.px_per_diameter,
              "line_width": analysis.line_width, "min_area": analysis.min_area,
              "probe": analysis.probe, "measures": list(measures)}
    if not scalars and (run / rundir.SERIES_META).is_file():
        # a series of the user's frames (analyse --format): its step and time columns too
        try:
            meta = json.loads((run / rundir.SERIES_META).read_text(encoding="utf-8"))
            scalars = tuple(meta["scalars"])
            provenance_extra = provenance_extra or {k: v for k, v in meta["request"].items()
                                                    if k != "steps"}
        except (OSError, ValueError, KeyError, TypeError):
            raise InputError("is not readable", run / rundir.SERIES_META) from None
    if scalars:
        params["scalars"] = list(scalars)
    if rundir.RIGIDITY in measures:
        params["friction"] = run_friction(run)
    with rundir.RunLock(run, "analyse"):
        t_start = time.perf_counter()
        rundir.clean_parts(run)
        index = rundir.read_snapshot_index(run)  # read once for both
        paths = list_snapshots(run, index=index)
        rundir.check_snapshots(run, index=index)
        work = _Work(run, paths, params, {}, {})
        for p in paths:
            rows = _cached_rows(run, p, params)
            if rows is not None:
                work.results[p.name] = rows
        n_cached = len(work.results)
        _run_tasks(work, jobs, dask, progress)
        if work.failures:
            names = list(work.failures)
            raise InputError(f"{len(names)} of {len(paths)} snapshots failed ("
                             f"{'; '.join(work.failures[n] for n in names[:3])}"
                             f"{'; ...' if len(names) > 3 else ''}); the others are analysed; "
                             "indexes.csv is written once every snapshot is", run)
        rows = [row for p in paths for row in work.results[p.name]]
        if rundir.TRANSITIONS in measures:
            from ._measures import transition_columns

            strains = [work.results[p.name][0]["axial_strain"] for p in paths]
            tr, pairs = transition_columns(run, paths, strains)
            rows = [{**row, **tr[row["snapshot"]]} for row in rows]
            write_csv(run / rundir.TRANSITIONS_FILE,
                      pd.DataFrame(pairs, columns=list(rundir.TRANSITIONS_FILE_COLUMNS)))
        table = pd.DataFrame(rows)
        first = ["snapshot", "method", *_MACRO, *scalars]
        table = table[first + [c for c in table.columns if c not in first]]
        write_csv(run / rundir.INDEXES, table, durable=True)
        write_json(run / rundir.INDEXES_META, {
            "table": rundir.INDEXES, "methods": list(dict.fromkeys(table["method"])),
            "n_snapshots": len(paths),
            # this call's: the snapshots whose rows were kept from an earlier call cost
            # nothing here
            "wall_time_s": round(time.perf_counter() - t_start, 3),
            "n_analysed": len(paths) - n_cached, "jobs": 0 if dask is not None else jobs,
            **provenance(run=str(run), **{k: v for k, v in params.items() if k != "scalars"},
                         **(provenance_extra or {}))})
        save_analysis(analysis, run)
    return table


def run_statistics(run_dir, *, analysis=None, method=None, max_axial_strain=None,
                   n_components=None, strain_percent=None):
    """The paper's Section 4 on a run's ``indexes.csv``; writes ``RUN/stats/``.

    The parameters used are recorded in ``RUN/config.toml`` (its ``[analysis]`` table).

    Parameters
    ----------
    run_dir : path
    analysis : mesoloop.config.AnalysisConfig, optional
        The parameters (default: the run's own, :func:`mesoloop.config.read_analysis`);
        this stage uses ``method``, ``max_axial_strain``, ``n_components``,
        ``strain_percent``, ``varimax_max_iter`` and ``varimax_tol``.
    method : str, optional
        Replaces ``analysis.method``: which method's rows (``"auto"``:
        :func:`mesoloop.rundir.default_method`, ``image`` when present, else
        ``graph_junctions``).
    max_axial_strain : float, optional
        Replaces ``analysis.max_axial_strain``: rows up to this axial strain (the paper's
        hardening stage, 2 %), with :data:`STRAIN_SLACK` for the overshoot of the
        snapshot steps.
    n_components : int, optional
        Replaces ``analysis.n_components``: components kept (the paper keeps 3).
    strain_percent : bool, optional
        Replaces ``analysis.strain_percent``: regress strains in percent, as the paper's
        eqs. 13-14.

    Returns
    -------
    mesoloop.stats.Analysis
        The statistics (also written).
    """
    from .stats import analyse_table, read_index_table, select_rows, write_analysis

    run = Path(run_dir)
    table_path = run / rundir.INDEXES
    if not table_path.is_file():
        raise InputError(f"has no {rundir.INDEXES}; analyse the run first (mesoloop analyse "
                         f"{run})", run)
    with rundir.RunLock(run, "stats"):
        analysis = analysis_with(read_analysis(run) if analysis is None else analysis,
                                 method=method, max_axial_strain=max_axial_strain,
                                 n_components=n_components, strain_percent=strain_percent)
        method = analysis.method
        if method == "auto":
            from ._tables import read_table

            method = rundir.default_method(read_table(
                table_path, required=("method",), numeric=(), what="table of indexes")["method"])
        data = select_rows(read_index_table(table_path, method=method),
                           max_axial_strain=analysis.max_axial_strain + STRAIN_SLACK)
        result = analyse_table(data, n_components=analysis.n_components,
                               strain_scale=100.0 if analysis.strain_percent else 1.0,
                               max_iter=analysis.varimax_max_iter, tol=analysis.varimax_tol)
        write_analysis(result, run / rundir.STATS_DIR, table=str(table_path), method=method,
                       max_axial_strain=analysis.max_axial_strain,
                       components=analysis.n_components,
                       strain_percent=analysis.strain_percent,
                       max_iter=analysis.varimax_max_iter, tol=analysis.varimax_tol)
        save_analysis(analysis, run)
    return result


@dataclass
class StudyResult:
    """What :func:`run_study` did.

    Attributes
    ----------
    run_dir : Path
    simulation : mesoloop.dem.BiaxialResult
    indexes : pandas.DataFrame or None
        ``None`` when the simulation did not finish (interrupted, ``max_steps``).
    statistics : mesoloop.stats.Analysis or None
    report : Path or None
    """

    run_dir: Path
    simulation: object
    indexes: object = None
    statistics: object = None
    report: Path = None


def run_study(config=None, run_dir=None, *, analysis=None, resume=False, images=None,
              method=None, progress=False, engine=None, jobs=None, dask=None, start_from=None,
              max_steps=None, engine_options=None, echo=None, measures=None, report=True):
    """The whole study: DEM biaxial test, loops, indexes, statistics and the report.

    What ``mesoloop run`` does, stage by stage, on one run directory (held locked
    throughout).

    Parameters
    ----------
    config : DEMConfig, optional
        Parameters of a new run (see :func:`mesoloop.config.resolve_config`); not with
        ``resume``.
    run_dir : path
    analysis : mesoloop.config.AnalysisConfig, optional
        Parameters of the analysis, the statistics and the report (default: the run's
        own, else the defaults).
    resume : bool
        Carry on with the simulation from its checkpoint, then analyse.
    images : bool, optional
        Replaces ``analysis.images``: also recognise the loops from rendered images (the
        paper's technique).
    method : str, optional
        Replaces ``analysis.method``: indexes used by the statistics and the report
        (default ``image``, else ``graph_junctions``).
    progress : bool
    engine : {"builtin", "lammps"}, optional
        Default: the built-in one for a new run, the checkpoint's for a resumed one.
    jobs, dask
        Parallelism of the analysis (:func:`analyse_run`).
    start_from : path, optional
        A packing to start the biaxial stage from (:func:`mesoloop.dem.run_biaxial`).
    max_steps : int, optional
        Stop the simulation (with a checkpoint) after this many steps in total.
    engine_options : dict, optional
    echo : callable, optional
        Receives one line per finished stage.
    measures : str or sequence of str, optional
        The measures of the snapshots (:func:`analyse_run`).
    report : bool
        Also write ``RUN/report.html`` (the last stage; an ensemble's members may skip it).

    Returns
    -------
    StudyResult

    Raises
    ------
    InputError, mesoloop.dem.BlowUpError
    """
    from .dem import run_biaxial
    from .report import write_report

    echo = echo or (lambda line: None)
    if run_dir is None:
        raise InputError("a run directory is needed", "run_dir")
    run = Path(run_dir)
    sim = run_biaxial(config, run, resume=resume, progress=progress, engine=engine,
                      start_from=start_from, max_steps=max_steps,
                      engine_options=engine_options)
    out = StudyResult(run, sim)
    if sim.status != "finished":
        return out
    if not sim.writes:
        return out  # an MPI rank other than 0: rank 0 does the rest
    echo(f"simulation {sim.status}: {sim.steps} steps, {sim.wall_time:.1f} s")
    with rundir.RunLock(run, "run"):
        analysis = analysis_with(read_analysis(run) if analysis is None else analysis,
                                 images=images, method=method)
        if measures is not None:
            from ._measures import parse_measures

            analysis = analysis_with(analysis, measures=parse_measures(measures,
                                                                       "measures="))
        out.indexes = analyse_run(run, analysis=analysis, progress=progress, jobs=jobs,
                                  dask=dask)
        echo(f"loops of {out.indexes['snapshot'].nunique()} snapshots: wrote "
             f"{run / rundir.INDEXES}")
        out.statistics = run_statistics(run, analysis=analysis)
        p = out.statistics.pca
        echo(f"statistics on {out.statistics.table.n_rows} rows: {p.n_components} "
             f"components, {p.cumulative_pct[p.n_components - 1]:.2f} % of the variance")
        if report:
            out.report = write_report(run, method=None if analysis.method == "auto"
                                      else analysis.method)
            echo(f"wrote {out.report}")
    return out

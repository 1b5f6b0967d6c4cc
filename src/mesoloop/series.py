"""The study on the user's own data: a time series of frames -> ``OUT/indexes.csv``.

:func:`analyse_series` takes the frames of any format of :mod:`mesoloop.network.formats`
(a multi-frame dump, one file per frame given as a glob, a step-indexed pair of tables),
and writes the same folder a mesoloop run has after ``mesoloop analyse``, so that
``mesoloop report OUT`` gives the statistics and the report without a DEM history::

    OUT/snapshots/NNNNN.npz    one snapshot per frame (rundir.write_snapshot), the frame's
                               step, time, macro values and periodic cell with it
    OUT/snapshots/index.csv    file, step, time, axial_strain, volumetric_strain, q
    OUT/loops/NNNNN_graph.csv, OUT/images/NNNNN.png, OUT/loops/NNNNN_image.csv
    OUT/indexes.csv            one row per frame and method, the columns of a run's
                               indexes.csv plus ``step`` and ``time``
    OUT/indexes.json           provenance (format, inputs, macro table)

The macro-mechanical columns (``axial_strain``, ``volumetric_strain``, ``q``, in the
project's conventions: fractions, compression positive, dilation positive, Pa) come from
the user's CSV, joined by ``step``.
"""

from pathlib import Path

import numpy as np
import pandas as pd

from . import _io, rundir
from ._io import write_csv
from ._progress import progress_bar
from .config import analysis_with
from .errors import InputError

__all__ = ["analyse_series", "read_macro_table"]

_MACRO = rundir.MACRO_COLUMNS


def read_macro_table(path):
    """Read the user's macro-mechanical table.

    Parameters
    ----------
    path : path
        CSV with a header, a ``step`` column (integers, each step once) and any of
        ``axial_strain``, ``volumetric_strain`` (fractions) and ``q`` (Pa); other columns
        are ignored.

    Returns
    -------
    dict of int to dict
        ``{step: {column: value}}`` for the macro columns present.
    """
    from ._tables import read_table

    frame = read_table(path, required=("step",), integer=("step",), numeric=_MACRO,
                       what="macro table")
    cols = [c for c in _MACRO if c in frame.columns]
    if not cols:
        raise InputError(f"has none of the macro columns {', '.join(_MACRO)}", path)
    steps = frame["step"].to_numpy(dtype=np.int64)
    uniq, counts = np.unique(steps, return_counts=True)
    if (counts > 1).any():
        raise InputError(f"step {uniq[counts > 1][0]} is given more than once", path)
    values = frame[cols].to_numpy(dtype=np.float64)
    return {int(s): dict(zip(cols, map(float, v))) for s, v in zip(steps, values)}


def _snapshot_arrays(net, macro_row):
    # the schema stores each contact as i < j; swapping a pair flips both n and the force
    # of one on the other, so the shear force keeps its sign
    arrays = {"position": net.positions, "radius": net.radii,
              "contacts": np.sort(net.contacts, axis=1),
              "step": np.int64(net.meta["step"])}
    if net.cell is not None:
        arrays["cell"] = np.asarray(net.cell, np.float64)
        arrays["shear_shift"] = np.float64(net.shear_shift)
    for name in ("normal_force", "shear_force"):
        if getattr(net, name) is not None:
            arrays[name] = getattr(net, name)
    if net.meta.get("time") is not None:
        arrays["time"] = np.float64(net.meta["time"])
    for key, value in macro_row.items():
        arrays[key] = np.float64(value)
    return arrays


def _macro_by_step(macro, frames):
    """The user's macro table by step, every frame's step in it once."""
    table = read_macro_table(macro)
    steps = [f.step for f in frames]
    dup = sorted({s for s in steps if steps.count(s) > 1})
    if dup:
        raise InputError(f"step {dup[0]} is on {steps.count(dup[0])} frames of the "
                         "inputs, so the macro table cannot be joined by step", macro)
    missing = [s for s in steps if s not in table]
    if missing:
        more = f" (and {len(missing) - 1} more steps)" if len(missing) > 1 else ""
        raise InputError(f"has no row for step {missing[0]}{more} of the frames", macro)
    return table


def _write_snapshots(out, nets, table, resumed=False):
    """The frames as a run's snapshots (``OUT/snapshots/``, with their index.csv); resumed,
    a snapshot that holds the same arrays is kept (and its file time, so its analysis)."""
    index_rows = []
    for k, net in enumerate(nets):
        row = table[net.meta["step"]] if table is not None else {}
        path = rundir.snapshot_path(out, k)
        arrays = _snapshot_arrays(net, row)
        if not (resumed and _same_snapshot(path, arrays)):
            rundir.write_snapshot(path, arrays)
        index_rows.append({"file": path.name, "step": net.meta["step"],
                           "time": np.nan if net.meta.get("time") is None
                           else net.meta["time"],
                           **{c: row.get(c, np.nan) for c in _MACRO}})
    write_csv(out / rundir.SNAPSHOT_INDEX,
              pd.DataFrame(index_rows, columns=list(rundir.SNAPSHOT_INDEX_COLUMNS)))


def _resumes(out, request):
    """Whether ``out`` holds an interrupted ``analyse --format`` of the same request (then
    it carries on); a folder of another request is refused."""
    import json

    path = Path(out) / rundir.SERIES_META
    if not path.is_file():
        return False
    try:
        saved = json.loads(path.read_text(encoding="utf-8"))["request"]
    except (OSError, ValueError, KeyError, TypeError):
        raise InputError("is not readable; the folder cannot be carried on (choose a new "
                         "folder)", path) from None
    if saved != request:
        what = next((k for k in request if saved.get(k) != request[k]), "request")
        raise InputError(f"holds the analysis of other inputs ({what} differs); run the "
                         "same command to carry it on, or choose a new folder", out)
    return True


def _same_snapshot(path, arrays):
    """Whether the snapshot file ``path`` holds exactly ``arrays``."""
    if not path.is_file():
        return False
    try:
        saved = rundir.read_snapshot_arrays(path)
    except InputError:
        return False
    return list(saved) == list(arrays) and all(
        np.asarray(arrays[k]).dtype == saved[k].dtype
        and np.array_equal(np.asarray(arrays[k]), saved[k]) for k in arrays)


def analyse_series(fmt, inputs, out, macro=None, jobs=None, dask=None, images=None,
                   progress=False, *, analysis=None, px_per_diameter=None, line_width=None,
                   measures=None, **options):
    """Loops and indexes of every frame of a time series; writes ``OUT/indexes.csv``.

    Parameters
    ----------
    fmt : str
        A format of :data:`mesoloop.network.formats.FORMATS`.
    inputs : sequence of path or glob pattern
        The format's inputs (see :func:`mesoloop.network.formats.read_frame`).
    out : path
        A new or empty folder.
    macro : path, optional
        The user's macro table (:func:`read_macro_table`), joined to the frames by step:
        every frame's step must be in it, and the frames' steps must then be distinct.
    jobs : int, optional
        Processes on this machine (default: all cores this process may use).
    dask : str or distributed.Client, optional
        Send the frames to this ``dask.distributed`` scheduler instead.
    images : bool, optional
        Replaces ``analysis.images``: also render each frame and recognise its loops from
        the image.
    progress : bool
        Progress bars on stderr.
    analysis : mesoloop.config.AnalysisConfig, optional
        The parameters of the analysis (default: the defaults); recorded in
        ``OUT/config.toml``.
    px_per_diameter, line_width : float, optional
        Replace ``analysis.px_per_diameter`` and ``analysis.line_width``: rendering scale
        (pixels per mean diameter) and line width (pixels) of the images.
    measures : str or sequence of str, optional
        Replaces ``analysis.measures`` (see :func:`mesoloop.pipeline.analyse_run`). The
        transitions follow the particles by their place in each frame (a snapshot keeps no
        ids), so they need frames that list the same particles in one order.
    **options
        The format's reader options (e.g. ``layout=`` for LIGGGHTS).

    Returns
    -------
    pandas.DataFrame
        The table written to ``OUT/indexes.csv``: the columns of a run's, with ``step``
        and ``time`` after the macro columns; sorted by frame, then method.

    Raises
    ------
    InputError
        A malformed input or macro table, a frame whose step the macro table lacks, an
        ``OUT`` that holds other files: nothing is written. An ``OUT`` left by the same
        call, interrupted, is carried on (the snapshots already written and analysed are
        kept). A frame whose analysis fails
        is named and ``indexes.csv`` is not written.
    """
    from ._measures import parse_measures
    from ._parallel import default_jobs
    from .network.formats import iter_frames, list_frames

    out = Path(out)
    # judged before anything is read or written
    analysis = analysis_with(analysis, images=images, px_per_diameter=px_per_diameter,
                             line_width=line_width,
                             measures=None if measures is None else
                             parse_measures(measures, "measures="))
    jobs = default_jobs() if jobs is None else int(jobs)
    if jobs < 1:
        raise InputError(f"must be at least 1, got {jobs}", "jobs")
    frames = list_frames(fmt, inputs, **options)
    if not frames:
        raise InputError("hold no frame", " ".join(map(str, inputs)))
    table = _macro_by_step(macro, frames) if macro is not None else None
    # every frame is read before anything is written, so that bad input leaves no files
    nets = []
    bar = progress_bar(total=len(frames), desc="frames", unit="frame", enabled=progress)
    try:
        for _, net in iter_frames(fmt, inputs, frames=frames, **options):
            nets.append(net)
            bar.update(1)
    finally:
        bar.close()
    from .pipeline import analyse_run

    request = {"format": str(fmt), "inputs": [str(p) for p in inputs],
               "macro": None if macro is None else str(macro),
               "options": {k: str(v) for k, v in options.items()},
               "steps": [int(net.meta["step"]) for net in nets]}
    with rundir.RunLock(out, "analyse"):
        resumed = _resumes(out, request)
        if not resumed:
            rundir.check_new_run(out)
            # first: the folder is then this command's, and the same command carries on
            _io.write_json(out / rundir.SERIES_META, {"request": request,
                                                      "scalars": ["step", "time"]})
        rundir.clean_parts(out)
        _write_snapshots(out, nets, table, resumed)
        # the frames are now a run's snapshots: the run's own analysis does the rest
        return analyse_run(out, analysis=analysis, progress=progress, jobs=jobs, dask=dask,
                           scalars=("step", "time"), provenance_extra=dict(
                               format=str(fmt), inputs=[str(p) for p in inputs],
                               macro=None if macro is None else str(macro),
                               options={k: str(v) for k, v in options.items()}))

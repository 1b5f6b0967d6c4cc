"""What the report's summary says about a run, read from its result files.

Each function takes what the other stages wrote (``config.toml``, ``history.csv``,
``indexes.csv``, the provenance in ``indexes.json`` and ``stats/*.json``, the files' times)
and returns plain values and sentences; nothing of a stage is redone here.
"""

import json
import math
import re
import tomllib
from importlib import metadata
from pathlib import Path

import numpy as np

from .. import rundir
from ..config import PRESETS, SECTIONS, preset, to_dict

__all__ = [
    "QUASI_STATIC_RATIO",
    "loading",
    "peak",
    "quasi_static_verdict",
    "residual",
    "run_config",
    "stage_times",
    "versions",
]

#: Bottom over top wall stress from which the loading counts as quasi-static: in a
#: quasi-static test both ends carry the same axial stress; the design notes report 0.39 at
#: the paper's 0.05 m/s and 0.86 at 0.005 m/s on 2,000 disks.
QUASI_STATIC_RATIO = 0.95
#: Below this the loading is called far from quasi-static.
FAR_RATIO = 0.8
#: The packages a run's numbers depend on, for the summary's list of versions.
_DEPENDENCIES = ("numpy", "scipy", "numba", "pandas", "statsmodels", "scikit-image",
                 "pillow", "matplotlib", "lammps")


def run_config(run):
    """The run's parameters, engine and preset, compared with the paper's preset.

    Parameters
    ----------
    run : str or os.PathLike
        The run directory.

    Returns
    -------
    dict or None
        ``None`` without a readable ``config.toml`` holding a simulation's parameters;
        else ``values`` (nested dicts),
        ``engine`` (from the file's header, or None), ``started_from`` (a packing's path, or
        None), ``preset`` (the preset the parameters equal, else None), ``closest`` (the
        presets with the fewest differences, ``closest_differences``) and ``differences``: ``(name, this run,
        paper)`` for each parameter that differs from the paper preset.
    """
    path = Path(run) / rundir.CONFIG
    if not path.is_file():
        return None
    try:
        text = path.read_text(encoding="utf-8")
        values = tomllib.loads(text)
    except (OSError, UnicodeDecodeError, tomllib.TOMLDecodeError):
        return None
    if not any(name in values for name in SECTIONS):
        return None  # the analysis' parameters alone: the folder holds no simulation
    engine = re.search(r"^#\s*engine:\s*(\S+)", text, re.MULTILINE)
    started = re.search(r"^#\s*started from the packing of (.+)$", text, re.MULTILINE)

    def diff(reference):
        return [(f"{s}.{k}", values.get(s, {}).get(k), v) for s, table in reference.items()
                for k, v in table.items() if values.get(s, {}).get(k) != v]

    by_preset = {name: diff(to_dict(preset(name))) for name in PRESETS}
    fewest = min(len(d) for d in by_preset.values())
    closest = [n for n in PRESETS if len(by_preset[n]) == fewest]
    return {"values": values, "engine": engine.group(1) if engine else None,
            "started_from": started.group(1).strip() if started else None,
            "preset": closest[0] if fewest == 0 else None, "closest": closest,
            "closest_differences": fewest, "differences": by_preset["paper"]}


def versions(run):
    """mesoloop's version that made each result, and the dependencies' versions now.

    Parameters
    ----------
    run : str or os.PathLike
        The run directory.

    Returns
    -------
    made_by : dict of str to str
        File -> the mesoloop version in its provenance (``indexes.json``, the statistics).
    installed : dict of str to str
        Package -> version installed where the report is drawn (mesoloop first).
    """
    from .. import __version__

    made_by = {}
    for name in (rundir.INDEXES_META, rundir.PCA, rundir.REGRESSION):
        doc = _json(Path(run) / name)
        doc = doc if isinstance(doc, dict) else {}
        prov = doc.get("provenance")
        v = doc.get("mesoloop_version") or (prov.get("mesoloop_version")
                                            if isinstance(prov, dict) else None)
        if v:
            made_by[name] = v
    installed = {"mesoloop": __version__}
    for dep in _DEPENDENCIES:
        try:
            installed[dep] = metadata.version(dep)
        except metadata.PackageNotFoundError:
            continue
    return made_by, installed


def _mtime(path):
    try:
        return path.stat().st_mtime
    except OSError:
        return None


def _json(path):
    try:
        return json.loads(Path(path).read_text())
    except (OSError, ValueError):
        return None


def stage_times(run, history):
    """How long each stage took.

    ``simulate`` records the steps and wall-clock seconds of the growth, the isotropic
    stage and the loading (``simulation.json``, resumed sessions summed) and ``analyse``
    its own time (``indexes.json``); where a record is missing (a run of an earlier
    version, a series of the user's frames), the files' modification times bound the stage
    (the simulation from the parameter file, written as it starts, to the last write of the
    history; the analysis to the index table; the statistics to their summaries), which the
    sentences say.

    Parameters
    ----------
    run : str or os.PathLike
        The run directory.
    history : pandas.DataFrame or None
        Its ``history.csv`` as read (for the steps of the stages when ``simulation.json``
        is missing).

    Returns
    -------
    list of (str, str)
        Stage and what is known of its duration.
    """
    run = Path(run)
    out = []
    t_conf, t_hist = _mtime(run / rundir.CONFIG), _mtime(run / rundir.HISTORY)
    t_index = _mtime(run / rundir.INDEXES)
    t_stats = max((t for t in (_mtime(run / rundir.PCA), _mtime(run / rundir.REGRESSION))
                   if t is not None), default=None)
    meta = _json(run / rundir.SIMULATION_META)
    # FIRE's steps are a minimiser's, not a motion: named, and not counted as simulated time
    fire = isinstance(meta, dict) and meta.get("isotropic_relaxation") == "fire"
    try:
        steps, wall = meta["steps"], meta["wall_time_s"]
        parts = [f"{name}{' (FIRE)' if fire and name == 'isotropic' else ''} "
                 f"{_duration(wall[name])} ({int(steps[name]):,} steps)"
                 for name in rundir.DEM_PHASES if steps.get(name)]
        sim = f"{_duration(wall['total'])}: " + ", ".join(parts)
        if meta.get("status") != "finished":
            sim += f" (status: {meta.get('status')})"
    except (TypeError, KeyError, ValueError, AttributeError):
        sim = "not known"
        if t_conf is not None and t_hist is not None and t_hist >= t_conf:
            sim = f"about {_duration(t_hist - t_conf)} (file times)"
        if history is not None and len(history) and {"step", "time"} <= set(history.columns):
            last = history.iloc[-1]
            sim += f"; {int(last['step']):,} steps"
    if history is not None and len(history) and "time" in history.columns:
        if fire:
            loading = float(history["time"].iloc[-1] - history["time"].iloc[0])
            sim += f"; {loading:.4g} s simulated in the loading"
        else:
            sim += f"; {float(history['time'].iloc[-1]):.4g} s simulated"
    out.append(("DEM simulation", sim))
    ana = "not known"
    imeta = _json(run / rundir.INDEXES_META)
    if isinstance(imeta, dict) and isinstance(imeta.get("wall_time_s"), (int, float)):
        n, done = imeta.get("n_snapshots"), imeta.get("n_analysed")
        ana = f"{_duration(imeta['wall_time_s'])}"
        if isinstance(n, int) and isinstance(done, int):
            ana += f" ({done} of {n} snapshots analysed in that call"
            jobs = imeta.get("jobs")
            ana += f", {jobs} processes)" if isinstance(jobs, int) and jobs > 0 else ")"
    elif t_index is not None and t_hist is not None and t_index >= t_hist:
        ana = f"at most {_duration(t_index - t_hist)} (file times)"
    out.append(("loops and indexes", ana))
    st = "not known"
    if t_stats is not None and t_index is not None and t_stats >= t_index:
        st = f"at most {_duration(t_stats - t_index)} (file times)"
    out.append(("statistics", st))
    return out


def _duration(seconds):
    seconds = float(seconds)
    if seconds < 120:
        return f"{seconds:.0f} s"
    return f"{int(seconds // 60)} min {seconds % 60:02.0f} s"


def loading(history):
    """The loading stage of a history: the last isotropic row (axial strain 0, the state the
    loading starts from) and the biaxial rows after it.

    Parameters
    ----------
    history : pandas.DataFrame or None
        ``history.csv`` as read (``stage``, ``axial_strain``, the stresses in Pa).

    Returns
    -------
    pandas.DataFrame or None
        Those rows; a table without ``stage`` as it is, None as None.
    """
    from .figures import _loading

    return _loading(history)


def _stress_ratio(h):
    return np.asarray(h["q"], float) / np.asarray(h["sigma3"], float)


def _loading_with_stresses(history):
    """:func:`loading`, or None where it has no rows or no ``q`` and ``sigma3``."""
    h = loading(history)
    if h is None or not len(h) or not {"q", "sigma3"} <= set(h.columns):
        return None
    return h


def peak(history):
    """The peak of q / sigma3 over the loading.

    Parameters
    ----------
    history : pandas.DataFrame or None
        ``history.csv`` as read (``stage``, ``axial_strain``, the stresses in Pa).

    Returns
    -------
    (pandas.Series, float) or None
        The history row of the peak and its q / sigma3 (dimensionless); None without
        ``q`` and ``sigma3`` or without a finite ratio.
    """
    h = _loading_with_stresses(history)
    if h is None:
        return None
    ratio = _stress_ratio(h)
    if not np.isfinite(ratio).any():
        return None
    k = int(np.nanargmax(ratio))
    return h.iloc[k], float(ratio[k])


#: Share of the loading's strain range, at its end, whose rows make the residual state.
RESIDUAL_SHARE = 0.1


def residual(history):
    """The residual state: the rows of the last :data:`RESIDUAL_SHARE` of the loading's
    strain range (at least the last row).

    Parameters
    ----------
    history : pandas.DataFrame or None
        ``history.csv`` as read (``stage``, ``axial_strain``, the stresses in Pa).

    Returns
    -------
    (pandas.DataFrame, ndarray) or None
        The rows and q / sigma3 of each (dimensionless); None without ``q`` and ``sigma3``.
    """
    h = _loading_with_stresses(history)
    if h is None:
        return None
    e = np.asarray(h["axial_strain"], float)
    rows = h[e >= residual_from(e)]
    return rows, _stress_ratio(rows)


def residual_from(axial_strain):
    """The axial strain from which the records make the residual state (:func:`residual`).

    Parameters
    ----------
    axial_strain : (K,) array_like
        The loading records' axial strains.

    Returns
    -------
    float
        ``max - RESIDUAL_SHARE * (max - min)``.
    """
    e = np.asarray(axial_strain, float)
    return e.max() - RESIDUAL_SHARE * (e.max() - e.min())


def quasi_static_verdict(history):
    """One sentence on how far from quasi-static the loading was, with its numbers.

    The numbers: over the loading rows past the first (at axial strain 0 both walls carry
    sigma0), the median of the bottom wall's axial stress over the top wall's, and of the
    sample-average (Love) axial stress over the top wall's.

    Parameters
    ----------
    history : pandas.DataFrame or None
        ``history.csv`` as read (``stage``, ``axial_strain``, the stresses in Pa).

    Returns
    -------
    sentence : str or None
        None where the history has no bottom-wall stress.
    ratio_bottom, ratio_love : float
    """
    h = loading(history)
    if h is None or len(h) < 2 or "sigma1_bottom" not in h or "sigma1" not in h:
        return None, math.nan, math.nan
    h = h.iloc[1:]
    top = np.asarray(h["sigma1"], float)
    ok = top > 0
    rb = float(np.median(np.asarray(h["sigma1_bottom"], float)[ok] / top[ok])) \
        if ok.any() else math.nan
    rl = math.nan
    if "love_yy" in h and ok.any():
        rl = float(np.median(np.asarray(h["love_yy"], float)[ok] / top[ok]))
    if not math.isfinite(rb):
        return None, rb, rl
    if abs(rb - 1) <= 1 - QUASI_STATIC_RATIO:
        word = "quasi-static"
    elif rb >= FAR_RATIO:
        word = "close to quasi-static, not quite"
    else:
        word = "far from quasi-static"
    love = (f", and the sample-average (Love) axial stress {rl:.2f} of it" if
            math.isfinite(rl) else "")
    sentence = (f"The loading was {word}: over the loading the bottom (fixed) wall carried a "
                f"median {rb:.2f} of the top (moving) wall's axial stress{love} "
                f"(1 in a quasi-static test; {QUASI_STATIC_RATIO} or more counts as one here).")
    return sentence, rb, rl

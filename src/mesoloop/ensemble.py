"""Many studies at once: seeds x parameter sweeps, their bands and the statistics across them.

An ensemble is a folder::

    ENS/ensemble.toml             the base parameters, the seeds and the sweeps (written first)
    ENS/members/<name>/           one complete run directory per member (run_study)
    ENS/ensemble.json             each member's status, one-line reason if it failed, steps,
                                  wall time; the parallelism of the last call
    ENS/indexes.csv               every member's indexes.csv rows, with its seed and swept
                                  values as the first columns
    ENS/states.csv                each member at named states (start, peak, residual, ...)
    ENS/bands.csv                 n, mean, sd and two 95 % CIs of the mean of every plotted
                                  quantity at every common axial strain, per sweep value
    ENS/sweep_states.csv          the named states over the seeds, per sweep value
    ENS/stats/                    PCA and regression per member and pooled; congruence of the
                                  components; the coefficients over the members
    ENS/claims.csv                the paper's claims as measurable statements, over members
    ENS/report.html               the ensemble's report (figures/ beside it)

A member is named by its values, ``key=value`` joined by commas, the swept keys in the
order given and the seed last (``contact.friction=0.3,seed=2``). The members are the
product of every swept key's values and the seeds.

Everything but ``ensemble.json`` and ``report.html`` (which record wall times and the
parallelism) is the same bytes whatever the parallelism: the members' results do not
depend on the engine's threads, and the aggregation reads the members in their order.
"""

import itertools
import json
import math
import shutil
import time
import tomllib
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pandas as pd

from . import rundir
from ._io import provenance, write_bytes, write_csv, write_json
from .errors import BlowUpError, InputError

__all__ = [
    "CLAIMS",
    "ENSEMBLE_FILE",
    "EXIT_SOME_FAILED",
    "EnsembleResult",
    "EnsembleSpec",
    "Member",
    "aggregate",
    "band_table",
    "bootstrap_ci",
    "claim_table",
    "ensemble_indexes",
    "ensemble_spec",
    "member_claims",
    "member_states",
    "members_of",
    "parse_seeds",
    "parse_sweep",
    "read_spec",
    "run_ensemble",
    "statistics_across",
    "sweep_state_table",
    "tucker_congruence",
]

ENSEMBLE_FILE = "ensemble.toml"
STATUS_FILE = "ensemble.json"
MEMBERS_DIR = "members"
STATS_DIR = "stats"

#: Exit code of ``mesoloop ensemble`` when some members failed (the others finished and
#: were aggregated): distinct from 2 (a user mistake, nothing run) and 3 (a blow-up of a
#: single ``run``).
EXIT_SOME_FAILED = 4

#: Confidence level of every interval.
LEVEL = 0.95
#: Bootstrap resamples and seed of the bootstrap CIs (``scipy.stats.bootstrap``,
#: percentile method). One seed for every cell: with the same n, every cell is resampled
#: with the same draws, so that a cell's interval does not depend on the other cells.
N_RESAMPLES = 9999
BOOTSTRAP_SEED = 20240617

#: The common grid of axial strain: a member's record is put at the nearest multiple of
#: this (records are taken at the first step past each mark, a few 1e-6 beyond it).
GRID = 1e-4


# ---------------------------------------------------------------------------------------
# the member set
# ---------------------------------------------------------------------------------------

def parse_seeds(text):
    """Seeds from ``"N"`` (0 .. N-1) or ``"A-B"`` (A .. B, both included).

    Parameters
    ----------
    text : str or int
        ``"N"`` with N >= 1, or ``"A-B"`` with 0 <= A <= B (surrounding blanks ignored).

    Returns
    -------
    tuple of int
        The seeds in increasing order.

    Raises
    ------
    InputError
        The text is neither form (named after ``--seeds``).
    """
    s = str(text).strip()
    try:
        if "-" in s:
            a, b = (int(x) for x in s.split("-", 1))
            if a < 0 or b < a:
                raise ValueError
            return tuple(range(a, b + 1))
        n = int(s)
        if n < 1:
            raise ValueError
        return tuple(range(n))
    except ValueError:
        raise InputError(f"expected N (seeds 0 to N-1) or A-B with 0 <= A <= B, got "
                         f"{text!r}", "--seeds") from None


def parse_sweep(item):
    """A sweep ``section.key=V1,V2,...`` as ``(key, values)``.

    Each value is read as a TOML value (``0.3``, ``true``) and as text where it is not
    one (``fire``), as ``--set`` reads it; whether the configuration accepts a value is
    decided per member (a refused value makes that member fail, not the ensemble).

    Parameters
    ----------
    item : str
        ``section.key=V1,V2,...``; the key must be one the configuration knows
        (``analysis.KEY`` too), not ``sample.seed`` (given with ``--seeds``).

    Returns
    -------
    key : str
        ``section.key``.
    values : tuple
        The values in the order given, none repeated.

    Raises
    ------
    InputError
        No ``=`` or no section, an unknown key, ``sample.seed``, an empty or repeated
        value (named after ``--sweep``).
    """
    from .config import spec_of

    name, eq, text = str(item).partition("=")
    name = name.strip()
    if not eq or "." not in name:
        raise InputError(f"expected section.key=V1,V2,..., got {item!r}", "--sweep")
    if name == "sample.seed":
        raise InputError("the seeds are given with --seeds, not swept", "--sweep")
    spec_of(name)  # an unknown section or key is named here
    values = []
    for part in text.split(","):
        part = part.strip()
        if not part or "/" in part or "," in part:
            raise InputError(f"{name}: empty value or '/' in {text!r}", "--sweep")
        try:
            values.append(tomllib.loads(f"v = {part}")["v"])
        except tomllib.TOMLDecodeError:
            values.append(part)
    if len(set(map(repr, values))) != len(values):
        raise InputError(f"{name}: a value is repeated in {text!r}", "--sweep")
    return name, tuple(values)


def _text(value):
    if isinstance(value, bool):
        return "true" if value else "false"
    return repr(value) if isinstance(value, float) else str(value)


@dataclass(frozen=True)
class EnsembleSpec:
    """What an ensemble is made of.

    Attributes
    ----------
    base : dict
        The base parameters of the simulation, ``{section: {key: value}}``
        (:func:`mesoloop.config.to_dict`).
    analysis : dict
        The base parameters of the analysis (the fields of
        :class:`mesoloop.config.AnalysisConfig`); they also set the ensemble's statistics.
    seeds : tuple of int
        Values of ``sample.seed``.
    sweeps : tuple of (str, tuple)
        ``(section.key, values)`` per swept parameter, in order (``analysis.KEY`` too).
    member_reports : bool
        Whether each member writes its own ``report.html`` (the default; without, a member
        is a complete study but for its page).
    engine : {"builtin", "lammps"}
        The DEM engine of every member (part of the member set: the engines' histories
        differ within their spread, not bit for bit).
    """

    base: dict
    analysis: dict
    seeds: tuple
    sweeps: tuple = ()
    member_reports: bool = True
    engine: str = "builtin"

    @property
    def sweep_keys(self):
        return [k for k, _ in self.sweeps]

    def configs(self):
        """The base :class:`~mesoloop.config.DEMConfig` and
        :class:`~mesoloop.config.AnalysisConfig`.

        Returns
        -------
        config : DEMConfig
            The defaults with :attr:`base` applied.
        analysis : AnalysisConfig
            The defaults with :attr:`analysis` applied.

        Raises
        ------
        InputError
            A value of :attr:`base` or :attr:`analysis` is refused (named after
            ``ensemble.toml``).
        """
        from .config import AnalysisConfig, DEMConfig, replace_analysis, replace_values

        return (replace_values(DEMConfig(), self.base, source=ENSEMBLE_FILE),
                replace_analysis(AnalysisConfig(), self.analysis, source=ENSEMBLE_FILE))

    def to_toml(self):
        from .config import _toml_value, analysis_toml, to_toml

        lines = ["# mesoloop ensemble: the base parameters, the seeds and the sweeps",
                 "[ensemble]", f"seeds = [{', '.join(map(str, self.seeds))}]",
                 f"member_reports = {'true' if self.member_reports else 'false'}"]
        if self.engine != "builtin":  # (the files of builtin ensembles stay as they were)
            lines.append(f'engine = "{self.engine}"')
        lines += ["", "[ensemble.sweeps]"]
        for key, values in self.sweeps:
            lines.append(f'"{key}" = [' + ", ".join(_toml_value(v) for v in values) + "]")
        lines.append("")
        cfg, ana = self.configs()
        lines.append(to_toml(cfg, header="the base parameters of every member"))
        lines.append(analysis_toml(ana))
        return "\n".join(lines)


def ensemble_spec(base, seeds, sweeps=(), analysis=None, member_reports=True,
                  engine="builtin"):
    """An :class:`EnsembleSpec` from a base configuration.

    Parameters
    ----------
    base : DEMConfig
        From :func:`mesoloop.config.resolve_config` (``--preset``, ``--config``, ``--set``).
    seeds : sequence of int or str
        The seeds, or their text for :func:`parse_seeds`.
    sweeps : sequence of str or (str, sequence)
        ``"section.key=V1,V2"`` items (:func:`parse_sweep`) or ``(key, values)``.
    analysis : AnalysisConfig, optional
        From :func:`mesoloop.config.resolve_analysis` (default: the defaults).
    member_reports : bool
    engine : {"builtin", "lammps"}
        The members' DEM engine (``--engine``).

    Returns
    -------
    EnsembleSpec
    """
    import dataclasses

    from .config import AnalysisConfig, to_dict

    if isinstance(seeds, str):
        seeds = parse_seeds(seeds)
    parsed = []
    for s in sweeps:
        key, values = parse_sweep(s) if isinstance(s, str) else (s[0], tuple(s[1]))
        if key in (k for k, _ in parsed):
            raise InputError(f"{key} is swept twice", "--sweep")
        parsed.append((key, tuple(values)))
    seeds = tuple(int(s) for s in seeds)
    if not seeds or len(set(seeds)) != len(seeds):
        raise InputError("needs at least one seed and no seed twice", "--seeds")
    analysis = dataclasses.asdict(analysis or AnalysisConfig())
    return EnsembleSpec(to_dict(base), analysis, seeds, tuple(parsed), bool(member_reports),
                        _engine_name(engine, "--engine"))


def _engine_name(name, source):
    from .dem.biaxial import ENGINES

    if name not in ENGINES:
        raise InputError(f"unknown engine {name!r} (known: {', '.join(ENGINES)})", source)
    return str(name)


def read_spec(ens_dir):
    """The :class:`EnsembleSpec` of ``ENS/ensemble.toml``.

    Parameters
    ----------
    ens_dir : str or os.PathLike
        The ensemble folder.

    Returns
    -------
    EnsembleSpec
        Its values read through the configuration's own readers, so that they compare
        equal to those of a spec made anew by :func:`ensemble_spec`.

    Raises
    ------
    InputError
        The file is missing, is not TOML, lacks ``[ensemble]`` or its ``seeds``, or holds
        a value the configuration refuses.
    """
    import dataclasses

    from .config import (ANALYSIS, AnalysisConfig, DEMConfig, replace_analysis,
                         replace_values, to_dict)

    path = Path(ens_dir) / ENSEMBLE_FILE
    try:
        data = tomllib.loads(path.read_text())
        head = data.pop("ensemble")
        ana = data.pop(ANALYSIS, {})
        sweeps = tuple((k, tuple(v)) for k, v in head.get("sweeps", {}).items())
        seeds = tuple(int(s) for s in head["seeds"])
        reports = bool(head.get("member_reports", True))
        engine = head.get("engine", "builtin")
    except (OSError, KeyError, TypeError, ValueError, tomllib.TOMLDecodeError) as exc:
        raise InputError(f"is not an ensemble file ({exc})", path) from None
    # through the configuration's own reader, so that values compare as a new spec's
    base = to_dict(replace_values(DEMConfig(), data, source=str(path)))
    ana = dataclasses.asdict(replace_analysis(AnalysisConfig(), ana, source=str(path)))
    return EnsembleSpec(base, ana, seeds, sweeps, reports,
                        _engine_name(engine, f"{path}: ensemble.engine"))


@dataclass
class Member:
    """One member: its name, its values and its parameters (or why it has none).

    Attributes
    ----------
    name : str
        ``key=value,...,seed=S``.
    values : dict
        The swept values and ``seed``.
    config : DEMConfig or None
        None when the configuration refuses the member's values.
    analysis : AnalysisConfig or None
    error : str or None
        Why, in one line.
    """

    name: str
    values: dict
    config: object = None
    analysis: object = None
    error: str = None


def members_of(spec):
    """The members of an ensemble, in order (swept values outermost, then the seeds).

    Parameters
    ----------
    spec : EnsembleSpec

    Returns
    -------
    list of Member
        One per combination of the swept values and seed; a member whose values the
        configuration refuses has ``config`` and ``analysis`` None and the reason in
        ``error`` (the others still run).
    """
    from .config import ANALYSIS, replace_analysis, replace_values

    base, base_analysis = spec.configs()
    out = []
    grids = [values for _, values in spec.sweeps]
    for combo in itertools.product(*grids):
        for seed in spec.seeds:
            values = dict(zip(spec.sweep_keys, combo))
            values["seed"] = seed
            name = ",".join(f"{k}={_text(v)}" for k, v in values.items())
            changes = {"sample": {"seed": seed}}
            for k, v in zip(spec.sweep_keys, combo):
                sec, _, key = k.partition(".")
                changes.setdefault(sec, {})[key] = v
            ana_changes = changes.pop(ANALYSIS, {})
            try:
                cfg = replace_values(base, changes, source=f"member {name}")
                ana = replace_analysis(base_analysis, ana_changes, source=f"member {name}")
                out.append(Member(name, values, cfg, ana))
            except InputError as exc:
                out.append(Member(name, values, None, None, exc.reason))
    return out


def _difference(old, new):
    """One phrase naming how two specs differ, or None."""
    if old.seeds != new.seeds:
        return f"seeds {_seeds_text(new.seeds)} here, {_seeds_text(old.seeds)} in it"
    if old.sweeps != new.sweeps:
        def show(s):
            return "; ".join(f"{k}={','.join(map(_text, v))}" for k, v in s) or "none"
        return f"sweeps {show(new.sweeps)} here, {show(old.sweeps)} in it"
    if old.engine != new.engine:
        return f"engine {new.engine} here, {old.engine} in it"
    if old.member_reports != new.member_reports:
        return f"member reports {new.member_reports} here, {old.member_reports} in it"
    both = ({**old.base, "analysis": old.analysis}, {**new.base, "analysis": new.analysis})
    for sec in sorted(set(both[0]) | set(both[1])):
        a, b = both[0].get(sec, {}), both[1].get(sec, {})
        for key in sorted(set(a) | set(b)):
            if a.get(key) != b.get(key):
                return f"{sec}.{key} = {b.get(key)!r} here, {a.get(key)!r} in it"
    return None


def _seeds_text(seeds):
    if len(seeds) > 1 and list(seeds) == list(range(seeds[0], seeds[-1] + 1)):
        return f"{seeds[0]}-{seeds[-1]}"
    return ",".join(map(str, seeds))


# ---------------------------------------------------------------------------------------
# running the members
# ---------------------------------------------------------------------------------------

def _member_task(ens, name, config_dict, analysis_dict, report, threads, analysis_jobs,
                 engine="builtin", ranks=None):
    """Run one member to its report (worker side): ``(name, status, reason, info)``.

    On LAMMPS with ``ranks``, the member's simulation runs first as its own ``mesoloop
    simulate`` under ``mpiexec -n ranks`` (:func:`_simulate_under_mpi`), then its analysis
    here."""
    from ._parallel import share_cores
    from .config import AnalysisConfig, DEMConfig, replace_analysis, replace_values
    from .pipeline import run_study

    t0 = time.perf_counter()
    share_cores(threads)
    run = Path(ens) / MEMBERS_DIR / name
    resume = (run / rundir.CHECKPOINT).is_file() and (run / rundir.CONFIG).is_file()
    if run.is_dir() and not resume:
        # killed before its start was written (the first checkpoint and config.toml, one
        # after the other): nothing of it to keep, and starting again gives the bytes of
        # an uninterrupted member (the folder is the ensemble's)
        shutil.rmtree(run)
    try:
        config = None if resume else replace_values(DEMConfig(), config_dict, source=name)
        analysis = replace_analysis(AnalysisConfig(), analysis_dict, source=name)
        if ranks:
            done = _simulate_under_mpi(run, config, resume, ranks)
            if done[0] != "finished":
                return (name, *done, {"wall_time_s": round(time.perf_counter() - t0, 3)})
            config, resume = None, True
        res = run_study(config, run, resume=resume, analysis=analysis, jobs=analysis_jobs,
                        progress=False, report=report, engine=None if resume else engine)
    except (InputError, BlowUpError) as exc:
        return name, "failed", " ".join(str(exc).split()), {
            "wall_time_s": round(time.perf_counter() - t0, 3)}
    sim = res.simulation
    if sim.status != "finished":
        return name, sim.status, None, {}
    return name, "finished", None, _member_info(run, time.perf_counter() - t0)


def _simulate_under_mpi(run, config, resume, ranks):
    """A member's simulation on LAMMPS on ``ranks`` MPI ranks: ``mesoloop simulate`` under
    the mpich wheel's ``mpiexec``. Returns ``(status, reason)``: ``("finished", None)``,
    ``("failed", its one-line message)`` or ``("interrupted", None)``."""
    import subprocess
    import tempfile

    from .config import to_toml
    from .dem.lammps import mpiexec_mesoloop

    with tempfile.TemporaryDirectory(prefix=".mpi-", dir=run.parent) as tmp:
        if resume:
            args = ["--resume", str(run)]
        else:
            cfg = Path(tmp) / "member.toml"
            cfg.write_text(to_toml(config))
            args = ["--config", str(cfg), "-o", str(run)]
        cmd = mpiexec_mesoloop(ranks, ["simulate", "--engine", "lammps", "--no-progress",
                                       *args])
        out = subprocess.run(cmd, capture_output=True, text=True, stdin=subprocess.DEVNULL)
    if out.returncode == 0:
        return "finished", None
    if out.returncode in (130, 143, -2, -15):
        return "interrupted", None
    lines = [ln.strip() for ln in out.stderr.splitlines() if ln.strip()]
    said = [ln for ln in lines if ln.startswith("mesoloop:")]
    reason = (said or lines or [f"exit code {out.returncode}"])[-1]
    return "failed", reason.removeprefix("mesoloop:").strip()


def _member_info(run, wall=None):
    info = {}
    try:
        sim = json.loads((run / "simulation.json").read_text())
        info["steps"] = int(sim["steps"]["total"])
        info["simulation_s"] = float(sim["wall_time_s"]["total"])
    except (OSError, KeyError, TypeError, ValueError):
        pass
    if wall is not None:
        info["wall_time_s"] = round(float(wall), 3)
    return info


def _finished(run, report=True):
    """A member whose study is complete: its report is written last (its statistics where
    it writes no report)."""
    last = rundir.REPORT if report else rundir.PCA
    return (run / last).is_file() and (run / rundir.INDEXES).is_file()


@dataclass
class EnsembleResult:
    """What :func:`run_ensemble` did.

    Attributes
    ----------
    ens_dir : Path
    members : list of Member
    status : dict
        Member name to ``{"status", "reason", ...}`` as in ``ensemble.json``.
    interrupted : bool
        A signal stopped the members (their checkpoints are written).
    outputs : dict
        Name to path of what the aggregation wrote (empty when nothing finished).
    """

    ens_dir: Path
    members: list
    status: dict
    interrupted: bool = False
    outputs: dict = field(default_factory=dict)

    @property
    def failed(self):
        return {k: v["reason"] for k, v in self.status.items() if v["status"] == "failed"}

    @property
    def finished(self):
        return [m.name for m in self.members if self.status[m.name]["status"] == "finished"]


def _write_status(ens, spec, members, status, jobs, dask, threads):
    write_json(ens / STATUS_FILE, {
        "members": [{"name": m.name, **m.values, **status[m.name]} for m in members],
        "n_members": len(members),
        "n_finished": sum(s["status"] == "finished" for s in status.values()),
        "n_failed": sum(s["status"] == "failed" for s in status.values()),
        "jobs": None if dask is not None else jobs, "dask": dask is not None,
        "threads_per_member": threads,
        **provenance(seeds=list(spec.seeds), sweeps={k: list(v) for k, v in spec.sweeps})})


def _threads_for(jobs):
    from ._parallel import default_jobs

    return max(1, default_jobs() // max(1, jobs))


def run_ensemble(ens_dir, spec=None, *, jobs=1, dask=None, ranks=None, progress=False,
                 retry_failed=False, aggregate_only=False, echo=None):
    """Run every member of an ensemble to its report, then aggregate.

    Parameters
    ----------
    ens_dir : path
        The ensemble folder: new or empty, or an ensemble to carry on.
    spec : EnsembleSpec, optional
        The member set (:func:`ensemble_spec`); None carries on with the folder's
        ``ensemble.toml``. For an existing ensemble it must be the same set.
    jobs : int
        Members run at a time, each in its own process with ``cores // jobs`` engine
        threads and as many analysis processes (no oversubscription).
    dask : str or distributed.Client, optional
        Send the members to this ``dask.distributed`` scheduler instead; its workers must
        see ``ens_dir`` on a shared file system. Each member then runs its analysis in
        the worker's process; size the workers' threads with ``NUMBA_NUM_THREADS``.
    ranks : int, optional
        With ``spec.engine == "lammps"``: each member's simulation runs on this many MPI
        ranks (``mpiexec -n ranks``, launched where the member runs: ``jobs`` members use
        ``jobs * ranks`` cores), its analysis then in the member's process.
    progress : bool
        One bar for the members on stderr (done / total, the members running); the
        members' own bars are off.
    retry_failed : bool
        Run again the members recorded as failed (by default they stay failed).
    aggregate_only : bool
        Run no member: aggregate those finished so far (the others are ``pending`` in
        ``ensemble.json`` and left out), e.g. while the rest still run elsewhere.
    echo : callable, optional
        Receives one line per member that ends.

    Returns
    -------
    EnsembleResult

    Raises
    ------
    InputError
        A different member set for an existing ensemble (one line naming the
        difference), a folder that holds something else, or no member that finished.
    """
    import dataclasses

    from ._parallel import map_tasks
    from ._progress import progress_bar

    echo = echo or (lambda line: None)
    ens = Path(ens_dir)
    jobs = int(jobs)
    if jobs < 1:
        raise InputError(f"must be at least 1, got {jobs}", "--jobs")
    if ranks is not None and (int(ranks) != ranks or ranks < 1):
        raise InputError(f"must be a positive integer, got {ranks!r}", "--ranks")
    toml_path = ens / ENSEMBLE_FILE
    with rundir.RunLock(ens, "ensemble"):
        if toml_path.is_file():
            old = read_spec(ens)
            if spec is not None:
                diff = _difference(old, spec)
                if diff is not None:
                    raise InputError(f"is an ensemble with another member set ({diff}); "
                                     "choose another folder to run this one", ens)
            spec = old
        else:
            if spec is None:
                raise InputError(f"has no {ENSEMBLE_FILE}: not an ensemble", ens)
            others = sorted(p.name for p in ens.iterdir()
                            if p.name not in (rundir.LOCK, rundir.LOCK_OWNER, MEMBERS_DIR))
            if others:
                raise InputError(f"is not empty ({', '.join(others[:3])}) and holds no "
                                 "ensemble; an ensemble needs a new or empty folder", ens)
            write_bytes(toml_path, spec.to_toml().encode(), durable=True)
        if ranks is not None:
            if spec.engine != "lammps":
                raise InputError("MPI ranks are for the LAMMPS engine; add --engine lammps",
                                 "--ranks")
            from .dem.lammps import mpiexec_command

            mpiexec_command(ranks, [])  # no mpiexec: said once, before any member
        members = members_of(spec)
        (ens / MEMBERS_DIR).mkdir(exist_ok=True)
        old_status = {}
        if (ens / STATUS_FILE).is_file():
            try:
                old_status = {m["name"]: m for m in
                              json.loads((ens / STATUS_FILE).read_text())["members"]}
            except (OSError, KeyError, TypeError, ValueError):
                old_status = {}
        status, todo = {}, []
        for m in members:
            run = ens / MEMBERS_DIR / m.name
            prev = old_status.get(m.name, {})
            if m.error is not None:
                status[m.name] = {"status": "failed", "reason": m.error}
            elif _finished(run, spec.member_reports):
                info = {k: prev[k] for k in ("steps", "simulation_s", "wall_time_s")
                        if k in prev} or _member_info(run)
                status[m.name] = {"status": "finished", "reason": None, **info}
            elif prev.get("status") == "failed" and not retry_failed:
                status[m.name] = {k: prev[k] for k in ("status", "reason", "wall_time_s")
                                  if k in prev}
            else:
                status[m.name] = {"status": "pending", "reason": None}
                todo.append(m)
        threads = None if dask is not None else _threads_for(jobs)
        _write_status(ens, spec, members, status, jobs, dask, threads)
        analysis_jobs = 1 if dask is not None else threads
        bar = progress_bar(total=len(members), desc="members", unit="member",
                           enabled=progress)
        bar.update(len(members) - len(todo))
        running = [m.name for m in todo[:1 if dask is None and jobs == 1 else jobs]]
        bar.set_postfix_str(_running_text(running), refresh=False)
        interrupted = False
        left = [m.name for m in todo]

        def collect(k, result):
            nonlocal interrupted
            name, st, reason, info = result
            if st in ("interrupted", "max_steps"):
                interrupted = True
                status[name] = {"status": "pending", "reason": None}
            else:
                status[name] = {"status": st, "reason": reason, **info}
            left.remove(name)
            _write_status(ens, spec, members, status, jobs, dask, threads)
            word = f"failed: {reason}" if st == "failed" else st
            bar.write(f"member {name}: {word}") if progress else echo(f"member {name}: "
                                                                      f"{word}")
            bar.update(1)
            bar.set_postfix_str(_running_text(left[:jobs]))

        tasks = [(str(ens), m.name, _dict(m.config), dataclasses.asdict(m.analysis),
                  spec.member_reports, threads, analysis_jobs, spec.engine, ranks)
                 for m in todo]
        if aggregate_only:
            tasks = []
        if tasks and (dask is not None or jobs > 1):
            _import_aggregation_meanwhile()
        try:
            map_tasks(_member_task, tasks, collect, jobs=jobs, dask=dask)
        finally:
            bar.close()
        result = EnsembleResult(ens, members, status, interrupted)
        if interrupted:
            return result
        if not result.finished:
            raise InputError(f"no member finished ({len(result.failed)} failed: "
                             f"{next(iter(result.failed.values()), '')})", ens)
        result.outputs = aggregate(ens, spec=spec, members=members, status=status)
        from .report.ensemble import write_ensemble_report

        result.outputs["report"] = write_ensemble_report(ens)
    return result


_AGGREGATION_MODULES = ("statsmodels.api", "scipy.stats", "matplotlib.figure",
                        "mesoloop.stats", "mesoloop.report.ensemble")


def _import_aggregation_meanwhile():
    """Import what the aggregation needs in a thread while the members run elsewhere.

    With the members in other processes, this one would otherwise import statsmodels,
    scipy.stats and matplotlib (about 3 s on 2 cores) only after the last member, on the
    critical path; with ``--jobs 1`` the members imported them here already."""
    import importlib
    import threading

    def work():
        for name in _AGGREGATION_MODULES:
            try:
                importlib.import_module(name)
            except ImportError:  # the aggregation says what is missing itself
                return

    threading.Thread(target=work, name="mesoloop-imports", daemon=True).start()


def _running_text(names):
    return ("running " + "; ".join(names)) if names else ""


def _dict(config):
    from .config import to_dict

    return to_dict(config)


# ---------------------------------------------------------------------------------------
# aggregation
# ---------------------------------------------------------------------------------------

def ensemble_indexes(ens_dir, spec, members, status=None):
    """Every finished member's ``indexes.csv`` in one long table.

    Parameters
    ----------
    ens_dir : str or os.PathLike
        The ensemble folder (members under ``members/<name>/``).
    spec : EnsembleSpec
    members : sequence of Member
        From :func:`members_of`.
    status : dict, optional
        Member name to its record of ``ensemble.json`` (a dict with ``"status"``); only
        members whose status is ``"finished"`` are read. Default: every member.

    Returns
    -------
    pandas.DataFrame
        ``member``, the swept keys, ``seed``, then the members' columns (in the first
        member's order; a column a member lacks is empty in its rows). Members in order.

    Raises
    ------
    InputError
        No member is finished.
    """
    frames = []
    for m in members:
        if status is not None and status[m.name]["status"] != "finished":
            continue
        run = Path(ens_dir) / MEMBERS_DIR / m.name
        t = pd.read_csv(run / rundir.INDEXES, dtype={"snapshot": str})
        head = pd.DataFrame({"member": m.name, **{k: [m.values[k]] * len(t)
                                                  for k in (*spec.sweep_keys, "seed")}})
        frames.append(pd.concat([head, t], axis=1))
    if not frames:
        raise InputError("has no finished member to aggregate", ens_dir)
    return pd.concat(frames, ignore_index=True)


def _history(run):
    """A member's loading rows with the derived columns the bands use."""
    from .report.summary import loading

    h = loading(pd.read_csv(Path(run) / rundir.HISTORY))
    h = h.copy()
    h["q_over_sigma3"] = h["q"] / h["sigma3"]
    return h


#: Columns of the members' ``indexes.csv`` with bands, by method.
INDEX_BAND_COLUMNS = (*rundir.NUMBER_COLUMNS, *rundir.AREA_COLUMNS, "n_loops",
                      "coordination_number")
#: Columns of the members' loading history with bands (those a member has).
HISTORY_BAND_COLUMNS = ("q_over_sigma3", *rundir.HISTORY_BAND_COLUMNS)


def _grid(strain):
    return np.round(np.asarray(strain, float) / GRID) * GRID


def _long_values(ens, spec, members, status):
    """Rows ``group keys, source, method, quantity, axial_strain (grid), member, value``."""
    rows = []
    for m in members:
        if status[m.name]["status"] != "finished":
            continue
        run = ens / MEMBERS_DIR / m.name
        t = pd.read_csv(run / rundir.INDEXES, dtype={"snapshot": str})
        for method in dict.fromkeys(t["method"]):
            s = t[t["method"] == method]
            g = _grid(s["axial_strain"])
            keep = ~pd.Series(g).duplicated().to_numpy()
            for col in INDEX_BAND_COLUMNS:
                if col in s:
                    rows.append(((m, "indexes", method, col), g[keep],
                                 s[col].to_numpy(float)[keep]))
        h = _history(run)
        g = _grid(h["axial_strain"])
        keep = ~pd.Series(g).duplicated().to_numpy()
        for col in HISTORY_BAND_COLUMNS:
            if col in h:
                rows.append(((m, "history", "", col), g[keep], h[col].to_numpy(float)[keep]))
    return rows


def _t_ci(x):
    from scipy import stats

    n = x.shape[0]
    mean = x.mean(axis=0)
    if n < 2:
        nan = np.full(mean.shape, np.nan)
        return mean, nan, nan, nan
    sd = x.std(axis=0, ddof=1)
    half = stats.t.ppf(0.5 + LEVEL / 2, n - 1) * sd / math.sqrt(n)
    return mean, sd, mean - half, mean + half


def bootstrap_ci(x):
    """Bootstrap 95 % CI of the mean of each column of ``x`` (shape (n, cells)).

    ``scipy.stats.bootstrap``, percentile method, :data:`N_RESAMPLES` resamples drawn from
    ``numpy.random.default_rng(BOOTSTRAP_SEED)``; NaN where n < 2. Every column gets the
    same draws, so a column's interval is the one it gets alone.

    Parameters
    ----------
    x : array_like, shape (n, ...)
        n samples (members) of each cell along the first axis.

    Returns
    -------
    low, high : numpy.ndarray, shape x.shape[1:]
        The interval's bounds per cell, in the unit of ``x``; NaN where n < 2.
    """
    from scipy import stats

    x = np.asarray(x, float)
    n = x.shape[0]
    if n < 2:
        nan = np.full(x.shape[1:], np.nan)
        return nan, nan
    with np.errstate(invalid="ignore", divide="ignore"):
        res = stats.bootstrap((x,), np.mean, axis=0, confidence_level=LEVEL,
                              n_resamples=N_RESAMPLES, method="percentile",
                              random_state=np.random.default_rng(BOOTSTRAP_SEED),
                              vectorized=True)
    return res.confidence_interval.low, res.confidence_interval.high


def band_table(ens_dir, spec, members, status):
    """``bands.csv``: each plotted quantity over the members, per sweep value.

    For every sweep value (the product of the swept keys' values), source (``indexes``:
    a member's ``indexes.csv``, per ``method``; ``history``: its loading history),
    quantity and axial strain of the common grid (the multiples of :data:`GRID` that the
    records fall on): ``n`` (members with a record there), ``mean``, ``sd`` (n - 1),
    ``ci_t_low/high`` (mean +- t sd / sqrt n) and ``ci_boot_low/high``
    (:func:`bootstrap_ci`). Quantities: omega_i, A_i, n_loops and coordination_number per
    method; q/sigma3 (``q_over_sigma3``), volumetric_strain, coordination_number,
    fabric_anisotropy and sin_phi_walls of the history.

    Parameters
    ----------
    ens_dir : str or os.PathLike
        The ensemble folder.
    spec : EnsembleSpec
    members : sequence of Member
        From :func:`members_of`; their order sets the order of the sweep values.
    status : dict
        Member name to its record of ``ensemble.json``; only ``"finished"`` members count.

    Returns
    -------
    pandas.DataFrame
        One row per cell: the swept keys, ``source``, ``method`` (empty for the history),
        ``quantity``, ``axial_strain`` (dimensionless, rounded to 1e-6), ``n``, ``mean``,
        ``sd``, ``ci_t_low``, ``ci_t_high``, ``ci_boot_low``, ``ci_boot_high`` (in the
        quantity's unit: fractions for omega_i, A_i and strains). Sorted by sweep value
        (in the members' order), source, method, quantity and strain; sd and CIs NaN
        where n < 2.
    """
    ens = Path(ens_dir)
    keys = spec.sweep_keys
    cells = {}
    for (m, source, method, col), g, v in _long_values(ens, spec, members, status):
        group = tuple(m.values[k] for k in keys)
        for strain, value in zip(g, v):
            cells.setdefault((group, source, method, col, float(strain)), []).append(value)
    index = list(cells)
    order = {}
    for k, key in enumerate(index):
        order.setdefault(len(cells[key]), []).append(k)
    out = {c: np.full(len(index), np.nan) for c in
           ("mean", "sd", "ci_t_low", "ci_t_high", "ci_boot_low", "ci_boot_high")}
    n = np.zeros(len(index), np.int64)
    for size, ks in order.items():
        x = np.array([cells[index[k]] for k in ks], float).T  # (n, cells)
        mean, sd, lo, hi = _t_ci(x)
        blo, bhi = bootstrap_ci(x)
        for c, vals in zip(out, (mean, sd, lo, hi, blo, bhi)):
            out[c][ks] = vals
        n[ks] = size
    frame = pd.DataFrame([dict(zip(keys, g)) for g, *_ in index], columns=keys)
    frame["source"] = [k[1] for k in index]
    frame["method"] = [k[2] for k in index]
    frame["quantity"] = [k[3] for k in index]
    frame["axial_strain"] = [round(k[4], 6) for k in index]
    frame["n"] = n
    for c, vals in out.items():
        frame[c] = vals
    sort = [*keys, "source", "method", "quantity", "axial_strain"]
    gorder = {g: i for i, g in enumerate(dict.fromkeys(tuple(m.values[k] for k in keys)
                                                        for m in members))}
    frame["_g"] = [gorder[g] for g, *_ in index]
    frame = frame.sort_values(["_g", *sort[len(keys):]], kind="stable").drop(columns="_g")
    return frame.reset_index(drop=True)


# -- named states ----------------------------------------------------------------------------

#: The named states of :func:`member_states` (see docs/ensemble.md).
STATE_NAMES = ("start", "peak", "residual")


def member_states(run, method=None):
    """One member at its named states.

    ``start``: the first loading record (axial strain 0); ``peak``: the record of the
    largest q / sigma3; ``residual``: the mean over the records of the last
    :data:`mesoloop.report.summary.RESIDUAL_SHARE` of the loading's strain range. Index
    values come from the member's ``indexes.csv`` rows of ``method`` at the snapshot
    nearest in axial strain to the state (the residual: the mean of the rows in its
    range).

    Parameters
    ----------
    run : str or os.PathLike
        The member's run directory (``history.csv``, ``indexes.csv``, ``loops/``).
    method : str, optional
        The loop method of the index rows; default ``image`` where the member has it,
        else ``graph_junctions``.

    Returns
    -------
    dict
        ``method`` (the one used), ``peak_q_over_sigma3``, ``peak_axial_strain``, ``eps_v_at_2pct``, ``eps_v_end``,
        ``eps_v_min``, ``eps_v_min_strain``, ``residual_q_over_sigma3``,
        ``<column>_<state>`` for omega_i, A_i, n_loops, coordination_number, and the mean
        loop order ``mean_sides_<state>`` / ``mean_junction_sides_<state>`` (the mean side
        count of the exact loops of 3 sides or more, by particles / by junctions; NaN
        where a snapshot's loop table is missing). Strains and omega_i / A_i are
        fractions, not per cent; ``eps_v_at_2pct`` is NaN when the loading stops before 2 %.
    """
    from .report.summary import peak, residual, residual_from

    run = Path(run)
    h = _history(run)
    t = pd.read_csv(run / rundir.INDEXES, dtype={"snapshot": str})
    method = method or rundir.default_method(t["method"])
    s = t[t["method"] == method].sort_values("axial_strain", kind="stable")
    e = h["axial_strain"].to_numpy(float)
    top, top_ratio = peak(h)
    e_peak = float(top["axial_strain"])
    ev = h["volumetric_strain"].to_numpy(float)
    lo = residual_from(e)
    out = {"method": method, "peak_q_over_sigma3": top_ratio,
           "peak_axial_strain": e_peak,
           "eps_v_at_2pct": float(np.interp(0.02, e, ev)) if e.max() >= 0.02 else math.nan,
           "eps_v_end": float(ev[-1]), "eps_v_min": float(ev.min()),
           "eps_v_min_strain": float(e[int(np.argmin(ev))]),
           "residual_q_over_sigma3": float(np.mean(residual(h)[1]))}
    se = s["axial_strain"].to_numpy(float)
    at = {"start": [int(np.argmin(np.abs(se - 0.0)))],
          "peak": [int(np.argmin(np.abs(se - e_peak)))],
          "residual": list(np.flatnonzero(se >= lo)) or [len(se) - 1]}
    for col in INDEX_BAND_COLUMNS:
        vals = s[col].to_numpy(float)
        for state in STATE_NAMES:
            out[f"{col}_{state}"] = float(np.mean(vals[at[state]]))
    stems = s["snapshot"].astype(str).to_numpy()
    for state in STATE_NAMES:
        order = _loop_order(run, stems[at[state]])
        out[f"mean_sides_{state}"], out[f"mean_junction_sides_{state}"] = order
    return out


def _loop_order(run, stems):
    """The mean loop order at some snapshots: the mean side count of their exact loops
    (``loops/<stem>_graph.csv``; loops of 3 sides or more), by particles and by junctions;
    NaN where a table is missing."""
    sides, junctions = [], []
    for stem in stems:
        path = Path(run) / rundir.LOOPS_DIR / f"{stem}_{rundir.GRAPH}.csv"
        if not path.is_file():
            return math.nan, math.nan
        t = pd.read_csv(path, usecols=["sides", "junction_sides"])
        sides.append(t.loc[t["sides"] >= 3, "sides"].mean())
        junctions.append(t.loc[t["junction_sides"] >= 3, "junction_sides"].mean())
    return float(np.mean(sides)), float(np.mean(junctions))


def _method(spec):
    method = spec.analysis.get("method", "auto")
    return None if method == "auto" else method


def _states_frame(ens, spec, members, status):
    rows = []
    for m in members:
        if status[m.name]["status"] != "finished":
            continue
        rows.append({"member": m.name, **m.values,
                     **member_states(ens / MEMBERS_DIR / m.name, _method(spec))})
    return pd.DataFrame(rows)


def _summary(x):
    """n, mean, sd and the t 95 % CI of the mean of a 1-D sample (NaNs left out)."""
    x = np.asarray(x, float)
    x = x[np.isfinite(x)]
    n = len(x)
    if n == 0:
        return {"n": 0, "mean": math.nan, "sd": math.nan, "ci_low": math.nan,
                "ci_high": math.nan}
    mean, sd, lo, hi = (float(np.asarray(v).ravel()[0]) for v in _t_ci(x[:, None]))
    return {"n": n, "mean": mean, "sd": sd, "ci_low": lo, "ci_high": hi}


def sweep_state_table(states, spec):
    """The named states over the seeds, per sweep value: ``n, mean, sd, ci_low, ci_high``
    of every numeric column of ``states.csv``.

    Parameters
    ----------
    states : pandas.DataFrame
        One row per finished member (``states.csv``): ``member``, the swept keys,
        ``seed``, ``method`` and the columns of :func:`member_states`.
    spec : EnsembleSpec
        Gives the swept keys to group by (none: one group of all members).

    Returns
    -------
    pandas.DataFrame
        One row per sweep value and quantity: the swept keys, ``quantity`` (the column),
        ``n`` (finite values), ``mean``, ``sd`` and the t 95 % CI ``ci_low``, ``ci_high``
        of the mean (NaN values left out; sd and CI NaN where n < 2), in the column's
        unit.
    """
    keys = spec.sweep_keys
    cols = [c for c in states.columns if c not in ("member", "method", "seed", *keys)
            and pd.api.types.is_numeric_dtype(states[c])]
    rows = []
    groups = states.groupby(keys, sort=False) if keys else [((), states)]
    for g, sub in groups:
        g = g if isinstance(g, tuple) else (g,)
        for c in cols:
            rows.append({**dict(zip(keys, g)), "quantity": c, **_summary(sub[c])})
    return pd.DataFrame(rows)


# -- statistics across members ---------------------------------------------------------------

def tucker_congruence(a, b):
    """Tucker's congruence coefficients between the columns of two loading matrices.

    Parameters
    ----------
    a : array_like, shape (p, k)
    b : array_like, shape (p, m)

    Returns
    -------
    numpy.ndarray, shape (k, m)
        ``phi[i, j] = sum(a[:, i] b[:, j]) / sqrt(sum(a[:, i]^2) sum(b[:, j]^2))``.
    """
    a = np.asarray(a, float)
    b = np.asarray(b, float)
    num = a.T @ b
    den = np.sqrt(np.outer((a * a).sum(axis=0), (b * b).sum(axis=0)))
    with np.errstate(invalid="ignore", divide="ignore"):
        return num / den


def _match(member_loadings, pooled_loadings):
    """For each pooled component j: the member's component and sign that match it best
    (the assignment maximising the summed |congruence|), and the congruence after it."""
    from scipy.optimize import linear_sum_assignment

    phi = tucker_congruence(member_loadings, pooled_loadings)
    rows, cols = linear_sum_assignment(-np.abs(np.nan_to_num(phi)))
    which = np.empty(pooled_loadings.shape[1], int)
    which[cols] = rows
    sign = np.sign(phi[which, np.arange(len(which))])
    sign[sign == 0] = 1
    return which, sign, np.abs(phi[which, np.arange(len(which))])


def _hardening(rows, max_axial_strain):
    """The rows the statistics use: axial strain up to ``max_axial_strain`` (with the
    pipeline's slack for the snapshot steps' overshoot)."""
    from .pipeline import STRAIN_SLACK

    e = rows["axial_strain"].to_numpy(float)
    return rows[e <= max_axial_strain + STRAIN_SLACK].reset_index(drop=True)


def _stats_rows(rows, method):
    from .stats import index_table_from_frame

    return index_table_from_frame(rows, source="ensemble indexes.csv", method=method)


def statistics_across(long, spec, method=None):
    """The paper's PCA and regression per member and on the pooled rows.

    Each member's hardening rows (axial strain up to ``analysis.max_axial_strain``, 2 % by
    default, with the components, strain unit and varimax limits of the ensemble's
    ``[analysis]``, as ``run_statistics``) are analysed alone and pooled. The pooled regressions are OLS on the pooled component
    scores with a cluster-robust covariance by member (statsmodels ``cov_type="cluster"``):
    the rows of one member are not independent samples, so the standard errors allow any
    correlation within a member and none between members. Each member's rotated loadings
    are matched to the pooled ones (order by the assignment of largest summed absolute
    Tucker congruence, sign by the congruence's sign) before the congruence and the
    coefficients are compared.

    Parameters
    ----------
    long : pandas.DataFrame
        The ensemble's indexes table (:func:`ensemble_indexes`).
    spec : EnsembleSpec
    method : str, optional
        Default: ``analysis.method``; for ``auto`` ``image`` where the table has it, else
        ``graph_junctions``.

    Returns
    -------
    dict
        ``pooled`` (:class:`mesoloop.stats.Analysis`), ``members`` (name to Analysis or
        the one-line reason it failed), ``congruence`` and ``member_congruence``
        (DataFrames), ``coefficients`` (DataFrame), ``method``.
    """
    import statsmodels.api as sm

    from .stats import analyse_table

    ana = spec.configs()[1]
    method = method or (ana.method if ana.method != "auto"
                        else rundir.default_method(long["method"]))
    kw = dict(n_components=ana.n_components, strain_scale=100.0 if ana.strain_percent
              else 1.0, max_iter=ana.varimax_max_iter, tol=ana.varimax_tol)
    rows = _hardening(long[long["method"] == method], ana.max_axial_strain)
    # a snapshot is one observation of its member: named by both, so that the pooled rows
    # of different members are not taken for repeats of one row
    rows["snapshot"] = rows["member"].astype(str) + "/" + rows["snapshot"].astype(str)
    pooled = analyse_table(_stats_rows(rows, method), **kw)
    groups = rows["member"].to_numpy()
    comps = pooled.pca.component_names
    per, congr, coefs = {}, [], []
    for name in dict.fromkeys(rows["member"]):
        try:
            a = analyse_table(_stats_rows(rows[rows["member"] == name], method), **kw)
        except InputError as exc:
            per[name] = exc.reason if hasattr(exc, "reason") else str(exc)
            continue
        per[name] = a
        which, sign, phi = _match(a.pca.rotated_loadings, pooled.pca.rotated_loadings)
        congr.append({"member": name, **{c: float(v) for c, v in zip(comps, phi)}})
        for resp, reg in a.regressions.items():
            coefs.append({"member": name, "response": resp, "term": "constant",
                          "B": float(reg.intercept)})
            for j, c in enumerate(comps):
                coefs.append({"member": name, "response": resp, "term": c,
                              "B": float(sign[j] * reg.coefficients[which[j]])})
    member_congruence = pd.DataFrame(congr, columns=["member", *comps])
    congruence = pd.DataFrame([{"component": c, "n": int(member_congruence[c].notna().sum()),
                                "mean": float(member_congruence[c].mean()),
                                "min": float(member_congruence[c].min())}
                               for c in comps])
    member_coefs = pd.DataFrame(coefs, columns=["member", "response", "term", "B"])
    table = []
    scores = pd.DataFrame(pooled.pca.scores, columns=comps)
    x = sm.add_constant(scores.to_numpy(float), has_constant="add")
    for resp, reg in pooled.regressions.items():
        y = reg.actual
        if len(set(groups)) >= 2:
            fit = sm.OLS(y, x).fit(cov_type="cluster",
                                   cov_kwds={"groups": pd.factorize(groups)[0]})
            se, ci = fit.bse, fit.conf_int(alpha=1 - LEVEL)
        else:  # one member: no between-member spread to estimate the covariance from
            fit = sm.OLS(y, x).fit()
            se, ci = np.full(x.shape[1], np.nan), np.full((x.shape[1], 2), np.nan)
        for j, term in enumerate(["constant", *comps]):
            sub = member_coefs[(member_coefs["response"] == resp)
                               & (member_coefs["term"] == term)]["B"]
            s = _summary(sub)
            table.append({"response": resp, "term": term, "pooled_B": float(fit.params[j]),
                          "pooled_se_cluster": float(se[j]),
                          "pooled_ci_low": float(ci[j, 0]), "pooled_ci_high": float(ci[j, 1]),
                          "pooled_se_ols": float(([reg.intercept_std_err]
                                                  + list(reg.std_err))[j]),
                          "members_n": s["n"], "members_mean": s["mean"],
                          "members_sd": s["sd"], "members_ci_low": s["ci_low"],
                          "members_ci_high": s["ci_high"]})
    return {"pooled": pooled, "members": per, "congruence": congruence,
            "member_congruence": member_congruence, "member_coefficients": member_coefs,
            "coefficients": pd.DataFrame(table), "method": method, "analysis": ana,
            "n_clusters": int(len(set(groups)))}


# -- the paper's claims ------------------------------------------------------------------------

#: The claims of the paper's Sections 3 and 5 as measurable statements: ``(key, statement,
#: effect, unit, holds)``; docs/ensemble.md defines each. D and E are their tolerances.
CONSTANT_POINTS = 3.0          # D: omega_4, omega_5 "basically constant", in points
CURVATURE_WINDOW = 0.005       # E: max curvature of omega_3 "coincides" with min eps_v
EULER_R = 0.9                  # N_l "highly similar" to Z
VOLUME_R = 0.8                 # A_6+ "similar" to eps_v

# the index names are rundir's (one owner): omega_3 .. omega_6+, A_3 .. A_6+
_W3, _W4, _W5, _W6 = rundir.NUMBER_COLUMNS
_A3, _A4, _A5, _A6 = rundir.AREA_COLUMNS

CLAIMS = (
    ("omega3_falls", f"{_W3} at the peak is below {_W3} at the start",
     f"{_W3}(peak) - {_W3}(start)", "points"),
    ("omega6_rises", f"{_W6} at the peak is above {_W6} at the start",
     f"{_W6}(peak) - {_W6}(start)", "points"),
    ("omega45_constant", f"{_W4} and {_W5} each move by less than {CONSTANT_POINTS:g} "
     "points over the test", "max over i=4,5 of (max - min of omega_i)", "points"),
    ("curvature_at_min_eps_v", f"the largest curvature of {_W3} lies within "
     f"{100 * CURVATURE_WINDOW:g} % axial strain of the minimum of eps_v",
     f"strain of max curvature of {_W3} - strain of min eps_v", "% strain"),
    ("nl_falls_faster_before_peak", "N_l falls faster before the peak than after it",
     "mean rate of fall of N_l / N_l(start) before the peak - after it", "% per % strain"),
    ("nl_tracks_z", f"N_l and Z are correlated over the test with r > {EULER_R:g}",
     "Pearson r(N_l, Z)", ""),
    ("loops_active_in_contraction", "N_l changes faster while the sample contracts "
     "(eps_v <= 0) than while it dilates",
     "mean |dN_l/de_a| / N_l(start) in contraction - in dilation", "% per % strain"),
    ("a6_rises_others_fall", f"{_A6} at the end is above its start value, {_A3}, {_A4} and "
     f"{_A5} each below theirs", f"{_A6}(end) - {_A6}(start)", "points"),
    ("a6_tracks_eps_v", f"{_A6} and eps_v are correlated over the test with r > {VOLUME_R:g}",
     "Pearson r(A_6+, eps_v)", ""),
)


def _curvature_argmax(e, y):
    """Axial strain of the largest curvature |y''| / (1 + y'^2)^1.5 of y(e) (e in %, y in
    points) over the interior records."""
    if len(e) < 3:
        return math.nan
    d1 = np.gradient(y, e)
    d2 = np.gradient(d1, e)
    kappa = np.abs(d2) / (1 + d1 ** 2) ** 1.5
    k = 1 + int(np.nanargmax(kappa[1:-1]))
    return float(e[k])


def _rate(e, n, a, b):
    """Mean rate of fall of n over [a, b] of e (n(a) - n(b)) / (b - a), NaN if empty."""
    if b <= a:
        return math.nan
    return float((np.interp(a, e, n) - np.interp(b, e, n)) / (b - a))


def member_claims(run, method=None):
    """The effect of every claim of :data:`CLAIMS` in one member, and whether it holds.

    Parameters
    ----------
    run : str or os.PathLike
        The member's run directory.
    method : str, optional
        The loop method of the index rows (as :func:`member_states`).

    Returns
    -------
    dict
        ``key -> (effect, holds)``: effect a float in the claim's unit of :data:`CLAIMS`
        (points, % strain, % per % strain, or a Pearson r), holds a bool; NaN and False
        where the member's records cannot say.
    """
    run = Path(run)
    st = member_states(run, method)
    h = _history(run)
    t = pd.read_csv(run / rundir.INDEXES, dtype={"snapshot": str})
    s = t[t["method"] == st["method"]].sort_values("axial_strain", kind="stable")
    e = 100 * s["axial_strain"].to_numpy(float)
    pts = {c: 100 * s[c].to_numpy(float) for c in (*rundir.NUMBER_COLUMNS,
                                                   *rundir.AREA_COLUMNS)}
    nl = s["n_loops"].to_numpy(float)
    z = s["coordination_number"].to_numpy(float)
    epk = 100 * st["peak_axial_strain"]
    out = {}
    d = 100 * (st[f"{_W3}_peak"] - st[f"{_W3}_start"])
    out["omega3_falls"] = (d, d < 0)
    d = 100 * (st[f"{_W6}_peak"] - st[f"{_W6}_start"])
    out["omega6_rises"] = (d, d > 0)
    d = max(np.ptp(pts[_W4]), np.ptp(pts[_W5]))
    out["omega45_constant"] = (float(d), d < CONSTANT_POINTS)
    d = _curvature_argmax(e, pts[_W3]) - 100 * st["eps_v_min_strain"]
    out["curvature_at_min_eps_v"] = (d, abs(d) <= 100 * CURVATURE_WINDOW)
    n0 = nl[0] if len(nl) and nl[0] > 0 else math.nan
    before = _rate(e, nl, e[0], epk)
    after = _rate(e, nl, epk, e[-1])
    d = 100 * (before - after) / n0
    out["nl_falls_faster_before_peak"] = (d, d > 0)
    r = float(np.corrcoef(nl, z)[0, 1]) if len(nl) > 2 else math.nan
    out["nl_tracks_z"] = (r, r > EULER_R)
    # eps_v at the snapshots, from the history
    he = 100 * h["axial_strain"].to_numpy(float)
    ev = np.interp(e, he, h["volumetric_strain"].to_numpy(float))
    rate = np.abs(np.diff(nl)) / np.diff(e)
    mid = ev[1:] <= 0
    d = (100 * (np.mean(rate[mid]) - np.mean(rate[~mid])) / n0
         if mid.any() and (~mid).any() else math.nan)
    out["loops_active_in_contraction"] = (d, d > 0)
    d = st[f"{_A6}_residual"] - st[f"{_A6}_start"]
    others = all(st[f"{c}_residual"] < st[f"{c}_start"] for c in (_A3, _A4, _A5))
    out["a6_rises_others_fall"] = (100 * d, bool(d > 0 and others))
    r = float(np.corrcoef(pts[_A6], ev)[0, 1]) if len(e) > 2 else math.nan
    out["a6_tracks_eps_v"] = (r, r > VOLUME_R)
    return {k: (float(v), bool(ok) and math.isfinite(float(v))) for k, (v, ok) in out.items()}


def claim_table(ens_dir, spec, members, status):
    """The claims over the members, per sweep value.

    Parameters
    ----------
    ens_dir : str or os.PathLike
        The ensemble folder.
    spec : EnsembleSpec
    members : sequence of Member
        From :func:`members_of`.
    status : dict
        Member name to its record of ``ensemble.json``; only ``"finished"`` members count.

    Returns
    -------
    summary : pandas.DataFrame
        Per sweep value and claim: the swept keys, ``claim``, ``statement``, ``effect``
        (what is measured), ``unit``, ``n``, ``fraction_holds``, and the effect's
        ``mean``, ``sd`` and t 95 % CI ``ci_low``, ``ci_high`` over the members.
    per_member : pandas.DataFrame
        ``member``, swept values, seed, claim, effect, holds.
    """
    keys = spec.sweep_keys
    per = []
    for m in members:
        if status[m.name]["status"] != "finished":
            continue
        run = Path(ens_dir) / MEMBERS_DIR / m.name
        for key, (effect, holds) in member_claims(run, _method(spec)).items():
            per.append({"member": m.name, **m.values, "claim": key, "effect": effect,
                        "holds": holds})
    per = pd.DataFrame(per)
    text = {k: (s, eff, unit) for k, s, eff, unit in CLAIMS}
    rows = []
    groups = per.groupby(keys, sort=False) if keys else [((), per)]
    for g, sub in groups:
        g = g if isinstance(g, tuple) else (g,)
        for key, *_ in CLAIMS:
            c = sub[sub["claim"] == key]
            s = _summary(c["effect"])
            rows.append({**dict(zip(keys, g)), "claim": key, "statement": text[key][0],
                         "effect": text[key][1], "unit": text[key][2], "n": len(c),
                         "fraction_holds": float(c["holds"].mean()) if len(c) else math.nan,
                         "mean": s["mean"], "sd": s["sd"], "ci_low": s["ci_low"],
                         "ci_high": s["ci_high"]})
    return pd.DataFrame(rows), per


# -- all of it -------------------------------------------------------------------------------

def aggregate(ens_dir, spec=None, members=None, status=None):
    """Write the ensemble's tables from its finished members.

    Writes ``indexes.csv``, ``states.csv``, ``sweep_states.csv``, ``bands.csv``,
    ``claims.csv``, ``claims_members.csv`` and ``stats/`` (``congruence.csv``,
    ``member_congruence.csv``, ``coefficients.csv``, ``member_coefficients.csv``,
    ``pooled/`` with the pooled analysis as ``mesoloop stats`` writes it, and
    ``stats.json``). Members that did not finish are left out of every table.

    Parameters
    ----------
    ens_dir : path
    spec, members, status : optional
        Default: from ``ensemble.toml`` and ``ensemble.json``.

    Returns
    -------
    dict
        Name to path of each file written.
    """
    from .stats import write_analysis

    ens = Path(ens_dir)
    spec = spec or read_spec(ens)
    members = members or members_of(spec)
    if status is None:
        saved = json.loads((ens / STATUS_FILE).read_text())
        status = {m["name"]: m for m in saved["members"]}
    out = {}
    long = ensemble_indexes(ens, spec, members, status)
    write_csv(ens / rundir.INDEXES, long)
    out["indexes"] = ens / rundir.INDEXES
    states = _states_frame(ens, spec, members, status)
    write_csv(ens / "states.csv", states)
    write_csv(ens / "sweep_states.csv", sweep_state_table(states, spec))
    write_csv(ens / "bands.csv", band_table(ens, spec, members, status))
    summary, per = claim_table(ens, spec, members, status)
    write_csv(ens / "claims.csv", summary)
    write_csv(ens / "claims_members.csv", per)
    for name in ("states", "sweep_states", "bands", "claims", "claims_members"):
        out[name] = ens / f"{name}.csv"
    sdir = ens / STATS_DIR
    try:
        st = statistics_across(long, spec)
    except InputError as exc:
        write_json(sdir / "stats.json", {"error": str(exc)})
        out["stats"] = sdir / "stats.json"
        return out
    ana = st["analysis"]
    write_analysis(st["pooled"], sdir / "pooled", table="ensemble indexes.csv",
                   method=st["method"], max_axial_strain=ana.max_axial_strain,
                   components=ana.n_components, strain_percent=ana.strain_percent,
                   pooled=True)
    for name in ("congruence", "member_congruence", "coefficients", "member_coefficients"):
        write_csv(sdir / f"{name}.csv", st[name])
    write_json(sdir / "stats.json", {
        "method": st["method"], "n_members": len(st["members"]),
        "n_clusters": st["n_clusters"],
        "members_failed": {k: v for k, v in st["members"].items() if isinstance(v, str)},
        "pooled_rows": int(st["pooled"].table.n_rows),
        "covariance": "cluster-robust by member (statsmodels OLS cov_type='cluster')",
        "max_axial_strain": ana.max_axial_strain, "components": ana.n_components})
    out["stats"] = sdir
    return out

"""Parameter sets of the DEM biaxial test and of its analysis: frozen dataclasses, presets,
TOML load and save.

Every number of the paper's Section 3.1 is a field here with the paper's value as its
default; the values the paper leaves out carry our documented defaults (see the project's
design notes, "What the paper leaves out"). Units are SI; 2D quantities are per unit
thickness ``t`` (1 m by default).

A configuration is a :class:`DEMConfig` made of seven sections, each a frozen dataclass:
``sample``, ``contact``, ``damping``, ``integration``, ``servo``, ``protocol``, ``records``.
The TOML file has one table per section with the field names as keys; a file may give only
some keys, the rest coming from a preset.

The analysis of a run (rendering scale, line width, minimum loop area, the measures, the
statistics' limits, ...) is an :class:`AnalysisConfig`, declared the same way and read from
the ``[analysis]`` table of the same TOML file (:func:`load_analysis`,
:func:`resolve_analysis`); :func:`read_analysis` gives the parameters a run directory was
analysed with, and :func:`save_analysis` writes them into its ``config.toml``. The default
of every analysis parameter is the class attribute, e.g. ``AnalysisConfig.px_per_diameter``.

Examples
--------
>>> from mesoloop.config import preset, replace_values
>>> cfg = replace_values(preset("demo"), {"sample": {"n_particles": 300}})
>>> cfg.sample.n_particles
300
>>> from mesoloop.config import resolve_analysis
>>> resolve_analysis(sets=["analysis.px_per_diameter=16"]).px_per_diameter
16.0
"""

import dataclasses
import math
import tomllib
import typing
from dataclasses import dataclass, field
from pathlib import Path

from . import rundir
from ._io import write_bytes
from .errors import InputError

__all__ = [
    "Spec",
    "SampleConfig",
    "ContactConfig",
    "DampingConfig",
    "IntegrationConfig",
    "ServoConfig",
    "ProtocolConfig",
    "RecordsConfig",
    "DEMConfig",
    "AnalysisConfig",
    "ANALYSIS",
    "MEASURES",
    "PRESETS",
    "SECTIONS",
    "preset",
    "replace_values",
    "validate",
    "check_value",
    "spec_of",
    "parse_set",
    "resolve_config",
    "load_config",
    "save_config",
    "to_toml",
    "to_dict",
    "parameter_table",
    "replace_analysis",
    "analysis_with",
    "load_analysis",
    "read_analysis",
    "resolve_analysis",
    "save_analysis",
    "analysis_toml",
]


@dataclass(frozen=True)
class Spec:
    """What one parameter may be: its meaning, unit, range and choices, stated once.

    Attributes
    ----------
    doc : str
        What the parameter is (one or more sentences, for the docs and the messages).
    unit : str
        SI unit ("" when dimensionless).
    ge, gt, le, lt : float, optional
        Bounds: at least, above, at most, below.
    choices : tuple of str, optional
        The values a text parameter may take.
    off : int or float, optional
        A value outside the bounds that is allowed all the same (it switches a feature
        off, e.g. ``servo.integral_steps = 0``).
    why : str, optional
        Why the bounds are what they are, added to the message of a refused value.
    stage : str, optional
        For an analysis parameter, the command stage that uses it: ``"analyse"`` (the
        loops and indexes of the snapshots) or ``"stats"`` (the statistics and the
        report).
    """

    doc: str
    unit: str = ""
    ge: float = None
    gt: float = None
    le: float = None
    lt: float = None
    choices: tuple = None
    off: float = None
    why: str = ""
    stage: str = ""

    def bounds_text(self):
        """The allowed range in words, e.g. ``"in (0, 0.8]"`` or ``"at least 10"``.

        Returns
        -------
        str
            ``""`` when the parameter has no bounds.
        """
        lo = self.ge if self.ge is not None else self.gt
        hi = self.le if self.le is not None else self.lt
        if lo is not None and hi is not None:
            return (f"in {'[' if self.ge is not None else '('}{_num(lo)}, {_num(hi)}"
                    f"{']' if self.le is not None else ')'}")
        if self.gt == 0:
            return "positive"
        if self.ge is not None:
            return "not below 0" if self.ge == 0 else f"at least {_num(self.ge)}"
        if self.gt is not None:
            return f"above {_num(self.gt)}"
        if self.le is not None:
            return f"at most {_num(self.le)}"
        if self.lt is not None:
            return f"below {_num(self.lt)}"
        return ""


def _num(x):
    return str(int(x)) if float(x).is_integer() and abs(x) < 1e15 else repr(float(x))


def param(default, doc, unit="", **bounds):
    """A dataclass field with its :class:`Spec` in the metadata.

    Parameters
    ----------
    default : int, float, str, bool or tuple
        The parameter's default value, stated here once.
    doc : str
        What the parameter is (:attr:`Spec.doc`).
    unit : str, optional
        Its unit ("" when dimensionless).
    **bounds
        The other fields of :class:`Spec` (``ge``, ``gt``, ``le``, ``lt``, ``choices``,
        ``off``, ``why``, ``stage``).

    Returns
    -------
    dataclasses.Field
    """
    return field(default=default, metadata={"spec": Spec(doc, unit, **bounds)})


def _document(cls):
    """Write the class's Attributes section from the specs of its fields (numpydoc)."""
    hints = typing.get_type_hints(cls)
    lines = ["", "    Attributes", "    ----------"]
    for f in dataclasses.fields(cls):
        s = f.metadata["spec"]
        kind = ("{" + ", ".join(repr(c) for c in s.choices) + "}") if s.choices \
            else hints[f.name].__name__
        lines.append(f"    {f.name} : {kind}")
        extra = ", ".join(x for x in (s.unit and f"unit {s.unit}", s.bounds_text(),
                                      s.off is not None and f"or {_num(s.off)} (off)")
                          if x)
        text = s.doc + (f" ({extra})" if extra else "")
        lines += [f"        {line}" for line in _wrap(text, 80)]
    cls.__doc__ = (cls.__doc__ or "").rstrip() + "\n" + "\n".join(lines) + "\n"
    return cls


def _wrap(text, width):
    import textwrap

    return textwrap.wrap(text, width) or [""]


@_document
@dataclass(frozen=True)
class SampleConfig:
    """The disk sample and its initial box."""

    n_particles: int = param(10_000, "Number of disks (the paper: 10,000).", ge=10)
    d_min: float = param(0.8e-3, "Smallest diameter; diameters are uniform in [d_min, d_max] "
                         "(0.8 and 1.2 mm).", "m", gt=0)
    d_max: float = param(1.2e-3, "Largest diameter, at least d_min.", "m", gt=0)
    density: float = param(2650.0, "Particle density. The paper gives none; 2650 (quartz) is "
                           "our default.", "kg/m^3", gt=0)
    aspect_ratio: float = param(2.0, "Height over width of the sample (2:1 by default).",
                                gt=0)
    initial_packing_fraction: float = param(
        0.45, "Area fraction of the loose random placement that the isotropic stage starts "
        "from.", ge=0.05, le=0.5, why="a random placement without overlap")
    thickness: float = param(1.0, "Out-of-plane thickness t used for masses, contact areas "
                             "and stresses.", "m", gt=0)
    seed: int = param(0, "Seed of the random placement (numpy default_rng).", ge=0)


@_document
@dataclass(frozen=True)
class ContactConfig:
    """PFC's linear contact model.

    In the ``"deformability"`` mode kn = A E*/L with A = 2 r t, r = min(R1, R2),
    L = R1 + R2 between disks and r = R, L = R against a wall; in the ``"constant"`` mode kn
    = ``kn`` for every contact (older PFC, LAMMPS ``hooke``). ks = kn / kappa.
    """

    stiffness_mode: str = param("deformability", "How kn is set: from E* and the radii, or "
                                "one constant.", choices=("deformability", "constant"))
    effective_modulus: float = param(1.0e8, "E* (the paper's Ec).", "Pa", gt=0)
    kn: float = param(1.0e8, "Normal stiffness of the constant mode (unused otherwise).",
                      "N/m", gt=0)
    stiffness_ratio: float = param(4.0 / 3.0, "kappa = kn / ks (the paper: 4/3).", gt=0)
    friction: float = param(0.5, "Disk-disk Coulomb friction of the biaxial stage (0.5).",
                            ge=0)
    wall_friction: float = param(0.0, "Disk-wall friction (0).", ge=0)
    prep_friction: float = param(0.0, "Disk-disk friction during the isotropic stage (0: "
                                 "gives the dense packing the paper's loops need; see the "
                                 "design notes).", ge=0)


@_document
@dataclass(frozen=True)
class DampingConfig:
    """PFC local non-viscous damping F_d = -alpha ``|F|`` sign(v) on every degree of freedom."""

    alpha: float = param(0.7, "Damping coefficient (the paper's beta = 0.7).", ge=0, lt=1)


@_document
@dataclass(frozen=True)
class IntegrationConfig:
    """Time integration and neighbour search.

    dt = safety_factor * sqrt(m_min / k_max), m_min the lightest disk, k_max the largest
    normal stiffness any contact can have (a wall contact in the deformability mode); see
    the integration notes of :mod:`mesoloop.dem.engine`. Threads give bitwise the same
    numbers; they pay off only on a machine whose cores are free (on a loaded one each
    step's barriers make them slower than one core).
    """

    safety_factor: float = param(0.5, "Time step in units of sqrt(m_min / k_max).", gt=0,
                                 le=0.8, why="a larger time step makes a dense packing "
                                 "unstable")
    skin: float = param(0.2, "Verlet skin in units of d_min: pairs closer than R1 + R2 + "
                        "skin * d_min are listed; the list is rebuilt when a disk has moved "
                        "more than half the skin.", gt=0, le=2)
    gravity: float = param(0.0, "Acceleration along -y (0 in the paper's test).", "m/s^2")
    threads: str = param("auto", "Run the kernels on numba's threads ('yes'), serially "
                         "('no'), or from 2000 disks on on whichever of the two the "
                         "engine times faster, timed again as the run goes ('auto').",
                         choices=("auto", "yes", "no"))


@_document
@dataclass(frozen=True)
class ServoConfig:
    """PFC's servo law for the walls: v = G (sigma_measured - sigma_target).

    G = gain * A / (sum of the normal stiffness of the wall's contacts * dt), A the wall's
    length times t, and ``|v| <= max_velocity``. The proportional law leaves a standing stress
    error proportional to the speed the wall must keep (v / G): at the paper's loading rate
    sigma3 stays 20-30 % above sigma0 on the 10,000-disk sample; the integral term removes
    it. Measured on that sample (biaxial stage, 200 records to 20 %, largest
    ``|sigma3 / sigma0 - 1|``): 1.2 % with 50 steps, 1.6 % with 100, 3.2 % with 300 (at 0.1 %:
    the integral part, which starts from zero, is too slow for the start of loading). The
    isotropic stage uses the proportional law alone.
    """

    gain: float = param(0.5, "The relaxation factor alpha_g.", gt=0, le=1)
    max_velocity: float = param(0.5, "Velocity cap (also the speed of a wall with no "
                                "contact).", "m/s", gt=0)
    integral_steps: float = param(50.0, "Integral time, in steps, of a PI term added to the "
                                  "side walls' law in the biaxial stage (0: PFC's "
                                  "proportional law alone).", ge=10, off=0)


@_document
@dataclass(frozen=True)
class ProtocolConfig:
    """The isotropic and biaxial stages.

    The isotropic stage starts by shrinking the random placement (positions and radii) to
    ``growth_packing_fraction`` and growing the radii back to their sizes in
    ``growth_steps`` steps between fixed walls (PFC's radius expansion); the servo walls
    then take the stress to sigma0. With ``growth_packing_fraction`` equal to
    ``sample.initial_packing_fraction`` there is no growth and the walls do all the
    compression (slow: local damping makes a loose sample resist as a plough). The stage
    ends when mean unbalanced force / mean contact force is below ``equilibrium_ratio``
    and every wall stress is within ``stress_tolerance`` of sigma0.

    After the growth the packing is brought to that equilibrium one of two ways
    (``isotropic_relaxation``): ``"damped"``, the run's dynamics (local damping, the servo
    law: PFC's way), or ``"fire"``, the FIRE minimiser (Bitzek et al. 2006) with the
    servo walls as its degrees of freedom, which reaches the same criterion in about 4
    times fewer steps with a packing of the same kind (docs/dem.md, "The isotropic
    stage"). Its steps are a minimiser's, not a motion: the simulated time of the stage
    means nothing. ``"auto"`` is FIRE on the engines that have it (the built-in one) and
    the damped way on the others (LAMMPS); ``config.toml`` records which one ran.
    """

    confining_stress: float = param(20.0e3, "sigma0 (20 kPa).", "Pa", gt=0)
    growth_packing_fraction: float = param(0.74, "Area fraction the radius growth starts "
                                           "from, in [sample.initial_packing_fraction, "
                                           "0.9].", le=0.9)
    growth_steps: int = param(20_000, "Steps of the radius growth.", ge=0)
    equilibrium_ratio: float = param(1.0e-5, "Mean unbalanced force over mean contact force "
                                     "that ends the isotropic stage (1e-5).", gt=0)
    stress_tolerance: float = param(0.005, "Relative tolerance of every wall stress on "
                                    "sigma0 at the end of the isotropic stage.", gt=0, lt=1)
    check_interval: int = param(200, "Steps between two equilibrium checks in the isotropic "
                                "stage.", ge=1)
    isotropic_relaxation: str = param("auto", "How the packing reaches equilibrium after "
                                      "the growth: 'fire' (FIRE, the servo walls among its "
                                      "degrees of freedom), 'damped' (local damping and the "
                                      "servo law) or 'auto' (FIRE where the engine has it).",
                                      choices=("auto", "fire", "damped"))
    fire_max_time_step: float = param(0.75, "FIRE's largest step, in units of sqrt(m_min / "
                                      "k_max) (the run's own step is "
                                      "integration.safety_factor of that).", gt=0, le=1.0)
    fire_wall_mass: float = param(3.0, "Mass of a servo wall under FIRE, in masses of the "
                                  "disks along it (its length over the mean diameter times "
                                  "the mean disk mass).", gt=0)
    max_isotropic_steps: int = param(5_000_000, "The isotropic stage gives up (error) after "
                                     "this many steps.", ge=1)
    loading_velocity: float = param(0.05, "Speed of the top wall, downwards (0.05).", "m/s",
                                    ge=0)
    bottom_velocity: float = param(0.0, "Speed of the bottom wall, upwards (0: fixed, the "
                                   "paper's setting).", "m/s", ge=0)
    max_axial_strain: float = param(0.2, "The biaxial stage stops at this axial strain "
                                    "(0.2).", gt=0, lt=1)


@_document
@dataclass(frozen=True)
class RecordsConfig:
    """What is written to the run directory, and when.

    A history row is also written at the end of the isotropic stage; a checkpoint is also
    written on SIGINT/SIGTERM and at the end of each stage.
    """

    history_every: float = param(0.001, "Axial-strain interval of the rows of history.csv "
                                 "(0.001).", gt=0)
    snapshot_every_fine: float = param(0.001, "Snapshot interval up to snapshot_fine_until "
                                       "(0.001).", gt=0)
    snapshot_fine_until: float = param(0.02, "Axial strain where the coarse interval takes "
                                       "over (0.02).", ge=0)
    snapshot_every_coarse: float = param(0.01, "Snapshot interval after that (0.01).", gt=0)
    checkpoint_every_s: float = param(60.0, "Wall-clock seconds between two checkpoints.",
                                      "s", gt=0)


@dataclass(frozen=True)
class DEMConfig:
    """All the parameters of one DEM biaxial test (see the section classes).

    Attributes
    ----------
    sample : SampleConfig
    contact : ContactConfig
    damping : DampingConfig
    integration : IntegrationConfig
    servo : ServoConfig
    protocol : ProtocolConfig
    records : RecordsConfig
    """

    sample: SampleConfig = field(default_factory=SampleConfig)
    contact: ContactConfig = field(default_factory=ContactConfig)
    damping: DampingConfig = field(default_factory=DampingConfig)
    integration: IntegrationConfig = field(default_factory=IntegrationConfig)
    servo: ServoConfig = field(default_factory=ServoConfig)
    protocol: ProtocolConfig = field(default_factory=ProtocolConfig)
    records: RecordsConfig = field(default_factory=RecordsConfig)


#: The measures of a network that ``analysis.measures`` may name (their names and columns
#: are the run directory's: :data:`mesoloop.rundir.MEASURES`).
MEASURES = rundir.MEASURES

#: The name of the analysis' table in a TOML file (``[analysis]``) and of its section in
#: ``--set analysis.KEY=VALUE``.
ANALYSIS = "analysis"


@_document
@dataclass(frozen=True)
class AnalysisConfig:
    """The analysis of a run: its measures, the contact-network images, the statistics.

    Read from the ``[analysis]`` table of a TOML file (``RUN/config.toml`` records what a
    run was analysed with). Each parameter belongs to a stage: ``analyse`` (the loops and
    indexes of the snapshots: ``mesoloop analyse``) or ``stats`` (the statistics and the
    report: ``mesoloop report``); ``mesoloop run`` does both. A class attribute is the
    parameter's default (``AnalysisConfig.px_per_diameter`` is 20.0).
    """

    measures: tuple = param(rundir.DEFAULT_MEASURES, "The measures of each snapshot "
                            "written to indexes.csv, 'loops' among them (the loop indexes "
                            "by every method); 'rigidity' is left out by default for its "
                            "cost, a third of the loops' time again (docs/measures.md).",
                            choices=MEASURES, stage="analyse")
    images: bool = param(True, "Also render each snapshot's contact network and recognise "
                         "its loops from the image (the methods image and image_bends).",
                         stage="analyse")
    px_per_diameter: float = param(20.0, "Rendering scale of the images: pixels per mean "
                                   "particle diameter.", "px", gt=0, stage="analyse")
    line_width: float = param(2.0, "Line width of the images.", "px", gt=0, stage="analyse")
    min_area: int = param(8, "Loop interiors of an image under this many pixels are noise "
                          "specks, not loops.", "px", ge=1, stage="analyse")
    probe: int = param(2, "The probe distance d of the Q-Y corner detection.", "px", ge=1,
                       stage="analyse")
    method: str = param("auto", "Which method's indexes the statistics and the report use "
                        "('auto': image where the run has it, else graph_junctions).",
                        choices=("auto",) + rundir.METHODS, stage="stats")
    max_axial_strain: float = param(0.02, "The statistics use the rows up to this axial "
                                    "strain (the paper's hardening stage: 0.02).", gt=0,
                                    stage="stats")
    n_components: int = param(3, "Principal components kept (the paper keeps 3).", ge=1,
                              stage="stats")
    strain_percent: bool = param(True, "Regress strains in percent, as the paper's eqs. "
                                 "13-14 do.", stage="stats")
    varimax_max_iter: int = param(25, "Most varimax sweeps (SPSS's 25).", ge=1,
                                  stage="stats")
    varimax_tol: float = param(1e-5, "Varimax convergence tolerance on the criterion "
                               "(SPSS's 1e-5).", gt=0, stage="stats")


#: The sections of a :class:`DEMConfig` by name, in the order of the TOML file.
SECTIONS = {f.name: f.default_factory for f in dataclasses.fields(DEMConfig)}

#: Presets by name: ``paper`` is Section 3.1 (10,000 disks to 20 % axial strain);
#: ``demo`` is a 500-disk sample to 5 % that runs in seconds.
PRESETS = {
    "paper": {},
    "demo": {
        "sample": {"n_particles": 500},
        "protocol": {"max_axial_strain": 0.05},
        "records": {"snapshot_every_coarse": 0.01},
    },
}

#: Records of at most this many snapshots or history rows are accepted: a run that asks
#: for more (a snapshot every 1e-9 of strain) is a mistake, not a study.
MAX_RECORDS = 100_000


def to_dict(config):
    """The configuration as nested plain dicts ``{section: {key: value}}``.

    Parameters
    ----------
    config : DEMConfig

    Returns
    -------
    dict
        One dict per section of :data:`SECTIONS`, in order, its values as the fields hold
        them (SI units).
    """
    return {name: dataclasses.asdict(getattr(config, name)) for name in SECTIONS}


def spec_of(name):
    """The :class:`Spec` and type of the parameter ``"section.key"``.

    Parameters
    ----------
    name : str
        ``"section.key"``, a section of :data:`SECTIONS` or ``"analysis"``.

    Returns
    -------
    spec : Spec
    kind : type
        ``int``, ``float``, ``str``, ``bool`` or ``tuple`` (of str; from the field's
        annotation).

    Raises
    ------
    InputError
        An unknown section or key.
    """
    section, _, key = name.partition(".")
    cls = AnalysisConfig if section == ANALYSIS else SECTIONS.get(section)
    if cls is None:
        raise InputError(f"unknown section [{section}] (known: "
                         f"{', '.join([*SECTIONS, ANALYSIS])})", name)
    fields = {f.name: f for f in dataclasses.fields(cls)}
    if key not in fields:
        raise InputError(f"unknown key '{key}' in [{section}] (known: {', '.join(fields)})",
                         name)
    return fields[key].metadata["spec"], typing.get_type_hints(cls)[key]


def _shown(value):
    """``value`` for a message: a numpy scalar as the number it is (``inf``, not
    ``np.float64(inf)``), text quoted."""
    if hasattr(value, "item") and getattr(value, "shape", None) == ():
        value = value.item()
    return repr(value) if isinstance(value, str) else str(value)


def _coerce(value, kind, name, source):
    """``value`` as the annotated type ``kind``: TOML integers stay integers."""
    if kind is int:
        if isinstance(value, bool) or not isinstance(value, int):
            # an integral float of a TOML file, where a float is still exact (2**53)
            if isinstance(value, float) and value.is_integer() and abs(value) <= 2.0 ** 53:
                return int(value)
            raise InputError(f"{name} must be an integer, got {_shown(value)}", source)
        return value
    if kind is float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise InputError(f"{name} must be a number, got {_shown(value)}", source)
        return float(value)
    if kind is str:
        if not isinstance(value, str):
            raise InputError(f"{name} must be a string, got {_shown(value)}", source)
        return value
    if kind is bool:
        if not isinstance(value, bool):
            raise InputError(f"{name} must be true or false, got {value!r}", source)
        return value
    if kind is tuple:
        # a list of names; on the command line also "a,b" (plain text)
        if isinstance(value, str):
            value = [v.strip() for v in value.split(",") if v.strip()]
        if not isinstance(value, (list, tuple)) or not all(isinstance(v, str)
                                                           for v in value):
            raise InputError(f"{name} must be a list of names, got {value!r}", source)
        return tuple(value)
    raise TypeError(kind)  # a field type this module does not know: a bug here


def check_value(name, value, source="config"):
    """Refuse a value outside the spec of parameter ``"section.key"`` (type, range, choice).

    The engines call it for the parameters they take, so that a value is judged by one
    rule wherever it enters.

    Parameters
    ----------
    name : str
        ``"section.key"`` (:func:`spec_of`).
    value : object
        The value to judge.
    source : str, optional
        Named in the error message (a file, an option, ``"config"``).

    Returns
    -------
    int, float, str, bool or tuple
        The value, coerced to the parameter's type.

    Raises
    ------
    InputError
        One sentence naming the parameter, the rule and the value.
    """
    spec, kind = spec_of(name)
    value = _coerce(value, kind, name, source)
    if kind is tuple:
        bad = [v for v in value if v not in spec.choices]
        if bad or not value or len(set(value)) != len(value):
            raise InputError(f"{name} must be distinct names among "
                             + ", ".join(repr(c) for c in spec.choices)
                             + f", got {list(value)!r}", source)
        return value
    if kind is bool:
        return value
    if spec.choices is not None:
        if value not in spec.choices:
            raise InputError(f"{name} must be " + " or ".join(repr(c) for c in spec.choices)
                             + f", got {_shown(value)}", source)
        return value
    if kind is str:
        return value
    if isinstance(value, float) and not math.isfinite(value):
        raise InputError(f"{name} must be finite, got {value}", source)
    if spec.off is not None and value == spec.off:
        return value
    ok = ((spec.ge is None or value >= spec.ge) and (spec.gt is None or value > spec.gt)
          and (spec.le is None or value <= spec.le) and (spec.lt is None or value < spec.lt))
    if not ok:
        rule = spec.bounds_text()
        rule = f"not be {rule[4:]}" if rule.startswith("not ") else f"be {rule}"
        if spec.off is not None:
            rule = f"be {_num(spec.off)} (off) or {rule[3:]}"
        why = f": {spec.why}" if spec.why else ""
        unit = f" ({spec.unit})" if spec.unit else ""
        raise InputError(f"{name}{unit} must {rule}{why}, got {value}", source)
    return value


def replace_values(config, values, source="config"):
    """A copy of ``config`` with ``values`` (``{section: {key: value}}``) replaced.

    Parameters
    ----------
    config : DEMConfig
    values : dict
        Nested dict as in the TOML file; unknown sections or keys and values of the wrong
        type raise :class:`InputError`.
    source : str
        Named in error messages (a file name or ``"config"``).

    Returns
    -------
    DEMConfig
        Validated with :func:`validate`.
    """
    if not isinstance(values, dict):
        raise InputError("expected a table of sections", source)
    sections = {}
    for name, table in values.items():
        if name in ("preset", ANALYSIS):
            continue  # the analysis' table is read by load_analysis
        if name not in SECTIONS:
            raise InputError(
                f"unknown section [{name}] (known: {', '.join(SECTIONS)})", source
            )
        if not isinstance(table, dict):
            raise InputError(f"[{name}] must be a table", source)
        current = getattr(config, name)
        known = [f.name for f in dataclasses.fields(current)]
        changes = {}
        for key, value in table.items():
            if key not in known:
                raise InputError(f"unknown key '{key}' in [{name}] (known: "
                                 f"{', '.join(known)})", source)
            _, kind = spec_of(f"{name}.{key}")
            changes[key] = _coerce(value, kind, f"{name}.{key}", source)
        sections[name] = dataclasses.replace(current, **changes)
    out = dataclasses.replace(config, **sections)
    validate(out, source)
    return out


def preset(name):
    """The named preset (``"paper"`` or ``"demo"``) as a validated :class:`DEMConfig`.

    Parameters
    ----------
    name : str
        A key of :data:`PRESETS`.

    Returns
    -------
    DEMConfig

    Raises
    ------
    InputError
        An unknown name.
    """
    if name not in PRESETS:
        raise InputError(f"unknown preset {name!r} (known: {', '.join(PRESETS)})", "preset")
    return replace_values(DEMConfig(), PRESETS[name], source=f"preset {name}")


def validate(config, source="config"):
    """Refuse parameters that cannot make a meaningful run, with one clear sentence.

    Every field is checked against its spec (:func:`check_value`: type, finiteness, range,
    choices); then the rules between fields, written out below: d_max >= d_min, the growth
    starts no looser than the placement, something loads the sample, and the records ask
    for at most :data:`MAX_RECORDS` rows and snapshots.

    Parameters
    ----------
    config : DEMConfig
    source : str, optional
        Named in the error message (a file name or ``"config"``).

    Returns
    -------
    DEMConfig
        ``config`` itself, when every rule holds.

    Raises
    ------
    InputError
        Naming ``source`` and the field.
    """
    for section in SECTIONS:
        for key, value in dataclasses.asdict(getattr(config, section)).items():
            check_value(f"{section}.{key}", value, source)
    s, p, r = config.sample, config.protocol, config.records
    if s.d_max < s.d_min:
        raise InputError(f"sample.d_max ({s.d_max}) must be at least sample.d_min "
                         f"({s.d_min})", source)
    if p.growth_packing_fraction < s.initial_packing_fraction:
        raise InputError("protocol.growth_packing_fraction must be in "
                         "[sample.initial_packing_fraction, 0.9], got "
                         f"{p.growth_packing_fraction}", source)
    if p.loading_velocity + p.bottom_velocity <= 0:
        raise InputError("protocol.loading_velocity and protocol.bottom_velocity are both 0: "
                         "the sample is never loaded", source)
    emax = p.max_axial_strain
    fine = min(r.snapshot_fine_until, emax)
    counts = {"records.history_every": emax / r.history_every,
              "records.snapshot_every_fine": fine / r.snapshot_every_fine,
              "records.snapshot_every_coarse": (emax - fine) / r.snapshot_every_coarse}
    for name, count in counts.items():
        if count > MAX_RECORDS:
            raise InputError(f"{name} = {getattr(r, name.split('.')[1])} asks for about "
                             f"{count:.3g} records up to {emax} axial strain; at most "
                             f"{MAX_RECORDS} are accepted", source)
    return config


def parse_set(items, source="--set"):
    """Overrides ``section.key=value`` (``--set``) as a nested dict for :func:`replace_values`.

    Each value is read as a TOML value (``200``, ``0.5``, ``1e-3``, ``true``, ``"text"``),
    and as plain text when it is not one (``contact.stiffness_mode=constant``); the
    parameter's type then applies as for a TOML file.

    Parameters
    ----------
    items : iterable of str
        ``section.key=value`` items; the sections of :data:`SECTIONS` and ``analysis``.
    source : str, optional
        Named in the error message.

    Returns
    -------
    dict
        ``{section: {key: value}}``.

    Raises
    ------
    InputError
        An item without ``=`` or ``.``, or an unknown section or key.
    """
    out = {}
    for item in items:
        name, eq, text = str(item).partition("=")
        name = name.strip()
        if not eq or "." not in name:
            raise InputError(f"expected section.key=value, got {item!r}", source)
        _, kind = spec_of(name)  # unknown sections and keys are named here
        try:
            value = tomllib.loads(f"v = {text.strip()}")["v"]
        except tomllib.TOMLDecodeError:
            value = text.strip()
        if kind is int and isinstance(value, float):
            # taken from the text, never through a float (1e30 is no integer of a run)
            raise InputError(f"{name} must be an integer, got {text.strip()} (integers are "
                             "written as digits, without a point or an exponent)", source)
        section, _, key = name.partition(".")
        out.setdefault(section, {})[key] = value
    return out


def resolve_config(preset_name=None, config_file=None, overrides=None, sets=()):
    """The parameters of a run from a preset, a TOML file and overrides, merged in that order.

    Parameters
    ----------
    preset_name : str, optional
        ``"paper"`` or ``"demo"``; default the file's ``preset``, else ``"paper"``.
    config_file : path, optional
        A TOML file with any subset of the sections (``RUN/config.toml`` is one).
    overrides : dict, optional
        ``{section: {key: value}}`` applied next.
    sets : sequence of str
        ``section.key=value`` items (:func:`parse_set`) applied last.

    Returns
    -------
    DEMConfig
    """
    base = preset(preset_name) if preset_name else None
    if preset_name and config_file:
        own = _file_preset(config_file)
        if own is not None and own != preset_name:
            # two presets named: neither may silently win
            raise InputError(f"names preset = {own!r}, and --preset {preset_name} was given "
                             "too; give one of them (remove the file's preset line or the "
                             "option)", config_file)
    config = load_config(config_file, base=base) if config_file else (base or preset("paper"))
    if overrides:
        config = replace_values(config, overrides, source="overrides")
    if sets:
        config = replace_values(config, parse_set(sets), source="--set")
    return config


def _file_preset(path):
    """The ``preset`` a TOML parameter file names (as written), or None."""
    try:
        values = tomllib.loads(Path(path).read_bytes().decode("utf-8"))
    except (OSError, tomllib.TOMLDecodeError, UnicodeDecodeError):
        return None  # load_config names what is wrong with the file
    name = values.get("preset")
    return None if name is None else str(name)


def parameter_table(which="dem"):
    """Every parameter as a Markdown table (section.key, type, unit, allowed, default, meaning).

    docs/dem.md holds the table of the DEM parameters and docs/pipeline.md that of the
    analysis; a test checks that they are current.

    Parameters
    ----------
    which : {"dem", "analysis"}
        The parameters of :class:`DEMConfig` (defaults of the ``paper`` preset) or of
        :class:`AnalysisConfig`.

    Returns
    -------
    str
        The table, one row per parameter, ending with a newline.
    """
    rows = [f"| parameter | type | unit | allowed | default{' (paper)' if which == 'dem' else ''}"
            " | meaning |", "| --- | --- | --- | --- | --- | --- |"]
    if which == "dem":
        paper = preset("paper")
        sections = {name: (cls, getattr(paper, name)) for name, cls in SECTIONS.items()}
    elif which == ANALYSIS:
        sections = {ANALYSIS: (AnalysisConfig, AnalysisConfig())}
    else:
        raise ValueError(f"which must be 'dem' or 'analysis', not {which!r}")
    for section, (cls, values) in sections.items():
        hints = typing.get_type_hints(cls)
        for f in dataclasses.fields(cls):
            s = f.metadata["spec"]
            allowed = (" or ".join(f"`{c}`" for c in s.choices) if s.choices
                       else s.bounds_text() or "any")
            if hints[f.name] is tuple:
                allowed = "names among " + ", ".join(f"`{c}`" for c in s.choices)
            elif hints[f.name] is bool:
                allowed = "`true` or `false`"
            if s.off is not None:
                allowed = f"{_num(s.off)} (off) or {allowed}"
            value = getattr(values, f.name)
            rows.append(f"| `{section}.{f.name}` | {hints[f.name].__name__} | {s.unit} | "
                        f"{allowed} | `{_toml_value(value)}` | {s.doc} |")
    return "\n".join(rows) + "\n"


def load_config(path, base=None):
    """Read a TOML parameter file.

    Parameters
    ----------
    path : str or os.PathLike
        The file. It may hold a top-level ``preset = "paper"|"demo"`` and any subset of the
        sections and keys; what it does not give comes from that preset (or ``base``).
    base : DEMConfig, optional
        The configuration the file's values replace (default: the file's ``preset``, else
        ``paper``).

    Returns
    -------
    DEMConfig

    Raises
    ------
    InputError
        If the file is missing, not TOML, or has an unknown or bad value.
    """
    path = Path(path)
    values = _read_toml(path)
    if base is None:
        name = values.get("preset", "paper")
        if not isinstance(name, str) or name not in PRESETS:
            raise InputError(f"unknown preset {name!r} (known: {', '.join(PRESETS)})", path)
        base = preset(name)
    return replace_values(base, values, source=str(path))


def _read_toml(path):
    """The tables of a TOML file, or an :class:`InputError` naming it."""
    try:
        text = path.read_bytes()
    except OSError as exc:
        raise InputError(f"cannot read the file ({exc.strerror})", path) from None
    try:
        return tomllib.loads(text.decode("utf-8"))
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as exc:
        raise InputError(f"not a valid TOML file ({exc})", path) from None


def _toml_value(value):
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        # repr round-trips a float exactly; TOML needs a '.' or exponent to read a float
        text = repr(value)
        if "inf" in text or "nan" in text:
            raise ValueError(f"cannot write {value} to TOML")
        return text if any(ch in text for ch in ".eE") else text + ".0"
    if isinstance(value, str):
        escaped = value.replace("\\", "\\\\").replace('"', '\\"')
        return f'"{escaped}"'
    if isinstance(value, tuple):
        return "[" + ", ".join(_toml_value(v) for v in value) + "]"
    raise TypeError(f"cannot write {type(value).__name__} to TOML")


def to_toml(config, header=None):
    """The configuration as TOML text (one table per section, floats exact).

    Parameters
    ----------
    config : DEMConfig
    header : str, optional
        Comment lines put at the top (each prefixed with "# ").

    Returns
    -------
    str
        The file's text, one ``[section]`` per section of :data:`SECTIONS`.
    """
    lines = []
    if header:
        lines += [f"# {line}" if line else "#" for line in header.splitlines()]
        lines.append("")
    for name, table in to_dict(config).items():
        lines.append(f"[{name}]")
        lines += [f"{key} = {_toml_value(value)}" for key, value in table.items()]
        lines.append("")
    return "\n".join(lines)


def save_config(config, path, header=None):
    """Write ``config`` to ``path`` as TOML, atomically; :func:`load_config` reads it back.

    Parameters
    ----------
    config : DEMConfig
    path : str or os.PathLike
        The file to write (replaced if it exists).
    header : str, optional
        Comment lines put at the top (:func:`to_toml`).
    """
    write_bytes(path, to_toml(config, header).encode("utf-8"))


# -- the analysis -----------------------------------------------------------------------

def _validate_analysis(analysis, source):
    for f in dataclasses.fields(AnalysisConfig):
        check_value(f"{ANALYSIS}.{f.name}", getattr(analysis, f.name), source)
    if "loops" not in analysis.measures:
        raise InputError(f"{ANALYSIS}.measures must include 'loops' (the rows of indexes.csv "
                         f"are its methods), got {list(analysis.measures)!r}", source)
    return analysis


def replace_analysis(analysis, values, source="config"):
    """A copy of ``analysis`` with ``values`` (``{key: value}``, the ``[analysis]`` table)
    replaced.

    Parameters
    ----------
    analysis : AnalysisConfig
    values : dict
        Keys of :class:`AnalysisConfig`; unknown keys and values of the wrong type or out
        of range raise :class:`InputError`.
    source : str
        Named in error messages (a file name, an option such as ``--px-per-diameter``).

    Returns
    -------
    AnalysisConfig
        Validated: every value against its spec.
    """
    if not isinstance(values, dict):
        raise InputError(f"[{ANALYSIS}] must be a table", source)
    known = [f.name for f in dataclasses.fields(AnalysisConfig)]
    changes = {}
    for key, value in values.items():
        if key not in known:
            raise InputError(f"unknown key '{key}' in [{ANALYSIS}] (known: "
                             f"{', '.join(known)})", source)
        changes[key] = check_value(f"{ANALYSIS}.{key}", value, source)
    return _validate_analysis(dataclasses.replace(analysis, **changes), source)


def analysis_with(analysis=None, **values):
    """``analysis`` with the keyword arguments that are given (not None) replaced.

    What a function with both an ``analysis=`` and single parameters (``px_per_diameter=``)
    does; each value is judged on its own, so that an error names its argument.

    Parameters
    ----------
    analysis : AnalysisConfig, optional
        Default: the defaults.
    **values
        Keys of :class:`AnalysisConfig`; None stands for an argument not given.

    Returns
    -------
    AnalysisConfig
    """
    analysis = AnalysisConfig() if analysis is None else analysis
    for key, value in values.items():
        if value is not None:
            analysis = replace_analysis(analysis, {key: value}, source=f"{key}=")
    return analysis


def load_analysis(path, base=None):
    """The ``[analysis]`` table of a TOML file as an :class:`AnalysisConfig`.

    Parameters
    ----------
    path : str or os.PathLike
        The file (a parameter file, or a run's ``config.toml``). Its other tables are the
        simulation's and are not read here; without an ``[analysis]`` table the result is
        ``base``.
    base : AnalysisConfig, optional
        The parameters the file's values replace (default: the defaults).

    Returns
    -------
    AnalysisConfig

    Raises
    ------
    InputError
        If the file is missing, not TOML, or its ``[analysis]`` has an unknown or bad value.
    """
    path = Path(path)
    table = _read_toml(path).get(ANALYSIS, {})
    return replace_analysis(base or AnalysisConfig(), table, source=str(path))


def read_analysis(run_dir):
    """The parameters a run directory was analysed with (its ``config.toml``'s ``[analysis]``).

    Parameters
    ----------
    run_dir : str or os.PathLike
        A run directory.

    Returns
    -------
    AnalysisConfig
        The defaults where the run has no ``config.toml`` or no ``[analysis]`` in it (a
        run not analysed yet).
    """
    path = Path(run_dir) / rundir.CONFIG
    return load_analysis(path) if path.is_file() else AnalysisConfig()


def resolve_analysis(base=None, config_file=None, options=None, sets=(), stage=None):
    """The analysis parameters from a base, a TOML file, options and ``--set`` items, merged
    in that order.

    What ``analyse``, ``report`` and ``run`` do with their options; a command of many runs
    does the same.

    Parameters
    ----------
    base : AnalysisConfig, optional
        Where to start (a run's :func:`read_analysis`); default the defaults.
    config_file : path, optional
        A TOML file whose ``[analysis]`` table applies next.
    options : dict, optional
        ``{option: (key, value)}``: shorthand options of a command (``"--px-per-diameter":
        ("px_per_diameter", 16.0)``), each judged on its own so that an error names the
        option; a value of None is an option not given.
    sets : sequence of str
        ``section.key=value`` items (:func:`parse_set`), applied last. Items of other
        sections are left to :func:`resolve_config` unless ``stage`` is given.
    stage : {"analyse", "stats"}, optional
        The one stage the caller runs: items of other sections, and analysis parameters of
        the other stage, are refused (they would be recorded without being used).

    Returns
    -------
    AnalysisConfig

    Raises
    ------
    InputError
        A bad value (naming the file, option or ``--set``), a parameter given both by an
        option and by ``--set``, or one of another stage.
    """
    analysis = base or AnalysisConfig()
    if config_file:
        analysis = load_analysis(config_file, base=analysis)
    given = {opt: kv for opt, kv in (options or {}).items() if kv[1] is not None}
    values = parse_set(sets)
    if stage is not None:
        others = [f"{s}.{k}" for s, table in values.items() if s != ANALYSIS for k in table]
        if others:
            raise InputError(f"{others[0]} is a simulation parameter; this command sets "
                             f"only {ANALYSIS}.KEY=VALUE", "--set")
    table = values.get(ANALYSIS, {})
    keys = [key for key, _ in given.values()] + list(table)
    if stage is not None:
        for key in keys:
            spec = spec_of(f"{ANALYSIS}.{key}")[0]
            if spec.stage != stage:
                where = "mesoloop analyse" if spec.stage == "analyse" else "mesoloop report"
                raise InputError(f"{ANALYSIS}.{key} is a parameter of the {spec.stage} stage "
                                 f"({where} or mesoloop run), not of this command", "--set")
    for opt, (key, value) in given.items():
        if key in table:
            raise InputError(f"{ANALYSIS}.{key} is also given with --set; give one of them",
                             opt)
        analysis = replace_analysis(analysis, {key: value}, source=opt)
    if table:
        analysis = replace_analysis(analysis, table, source="--set")
    return analysis


def analysis_toml(analysis):
    """The ``[analysis]`` table as TOML text (floats exact).

    Parameters
    ----------
    analysis : AnalysisConfig

    Returns
    -------
    str
        ``[analysis]`` and one ``key = value`` line per parameter, ending with a newline.
    """
    lines = [f"[{ANALYSIS}]"] + [f"{f.name} = {_toml_value(getattr(analysis, f.name))}"
                                 for f in dataclasses.fields(AnalysisConfig)]
    return "\n".join(lines) + "\n"


def save_analysis(analysis, run_dir):
    """Record ``analysis`` in the run's ``config.toml`` (its ``[analysis]`` table), atomically.

    The simulation's tables and the file's comments are kept as they are; an earlier
    ``[analysis]`` is replaced. A folder without ``config.toml`` (snapshots made by hand)
    gets one holding the ``[analysis]`` table alone.

    Parameters
    ----------
    analysis : AnalysisConfig
    run_dir : str or os.PathLike
        A run directory.

    Returns
    -------
    Path
        The file written.
    """
    path = Path(run_dir) / rundir.CONFIG
    if path.is_file():
        lines = path.read_text(encoding="utf-8").splitlines()
        keep, inside = [], False
        for line in lines:
            head = line.strip()
            if head.startswith("[") and not head.startswith("[["):
                inside = head == f"[{ANALYSIS}]"
            if not inside:
                keep.append(line)
        while keep and not keep[-1].strip():
            keep.pop()
        text = "\n".join(keep) + "\n\n" if keep else ""
    else:
        text = "# mesoloop analyse: the parameters this folder was analysed with\n\n"
    write_bytes(path, (text + analysis_toml(analysis)).encode("utf-8"))
    return path

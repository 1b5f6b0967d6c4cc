"""The ``mesoloop`` command line.

Thin by design: each command parses its options, calls the public API (the same functions
a Python user calls) and prints. Exit codes: 0 done; 2 a user mistake (an
:class:`mesoloop.InputError`, printed as one line on stderr) or a file that could not be
written (:class:`mesoloop.WriteError`: a full disk, a file size limit; the file and the
reason named, nothing half-written left, so that a rerun or ``--resume`` carries on); 3 a simulation that blew up
(:class:`mesoloop.dem.BlowUpError`, its step and disk named); 130 after SIGINT (Ctrl-C) and
143 after SIGTERM, whatever the command was doing (long commands first save what they
can: a checkpoint, the table of the images done). Anything else escaping is a bug in
mesoloop and keeps its traceback.
"""

import contextlib
import math
import os
import re
import signal
import sys

import click

from .config import AnalysisConfig
from .errors import BlowUpError, InputError, WriteError

__all__ = ["main"]


class _Terminated(BaseException):
    """SIGTERM, raised where the process is (as Ctrl-C raises KeyboardInterrupt)."""


def _on_sigterm(signum, frame):
    raise _Terminated()


class _Group(click.Group):
    """A click group that maps the library's outcomes to one line and an exit code."""

    def invoke(self, ctx):
        previous = signal.signal(signal.SIGTERM, _on_sigterm)
        try:
            return super().invoke(ctx)
        except (InputError, WriteError) as exc:
            click.echo(f"mesoloop: error: {exc}", err=True)
            sys.exit(2)
        except OSError as exc:
            from ._io import write_error

            # a write outside mesoloop's own writer (a library's): still one line
            err = write_error(exc.filename or "a file", exc)
            if err is None:
                raise
            click.echo(f"mesoloop: error: {err}", err=True)
            sys.exit(2)
        except BlowUpError as exc:
            click.echo(f"mesoloop: error: {exc}", err=True)
            sys.exit(3)
        except KeyboardInterrupt:
            click.echo("mesoloop: interrupted", err=True)
            sys.exit(130)
        except _Terminated:
            click.echo("mesoloop: terminated", err=True)
            sys.exit(143)
        finally:
            signal.signal(signal.SIGTERM, previous)


#: The library's parameters by the flags that give them here: an error names ``fmt=``
#: (a Python user's word), the command line says ``--format``.
_FLAGS = {"fmt": "--format", "inputs": "INPUT", "options": "--option", "items": "--option",
          "frame": "--frame", "step": "--step", "particles": "--particles",
          "contacts": "--contacts", "lammps_dump": "--lammps-dump",
          "lammps_contacts": "--lammps-contacts", "rigidlibrary": "--rigidlibrary",
          "snapshot": "--snapshot", "periodic": "--periodic"}
_PARAMETER = re.compile(r"(?<![\w-])(" + "|".join(_FLAGS) + r")=(?![\w(\[])")


@contextlib.contextmanager
def _in_flags():
    """An InputError that names the library's parameters (``fmt=``) names the flags."""
    try:
        yield
    except InputError as exc:
        def flags(text):
            return _PARAMETER.sub(lambda m: _FLAGS[m.group(1)], text)

        raise InputError(flags(exc.reason),
                         None if exc.source is None else flags(exc.source)) from None


def _default_jobs():
    from ._parallel import default_jobs

    return default_jobs()


def _checked(gt=None, ge=None, le=None, lt=None, spec=None):
    """A click callback that refuses a value outside its bounds before any work, naming
    the option: finite numbers only, within ``gt``/``ge``/``le``/``lt``, or within the
    spec of the configuration's parameter ``spec`` (``"section.key"``), the one rule."""

    def check(ctx, param, value):
        if value is None:
            return value
        name = max(param.opts, key=len)
        if spec is not None:
            from .config import check_value

            return check_value(spec, value, source=name)
        if isinstance(value, float) and not math.isfinite(value):
            raise InputError(f"must be a finite number, got {value}", name)
        if not ((gt is None or value > gt) and (ge is None or value >= ge)
                and (le is None or value <= le) and (lt is None or value < lt)):
            from .config import Spec

            raise InputError(f"must be {Spec('', ge=ge, gt=gt, le=le, lt=lt).bounds_text()}, "
                             f"got {value:g}", name)
        return value

    return check


def _jobs(ctx, param, value):
    """``--jobs``: at least 1; more processes than cores are capped, with a warning (6
    processes on 2 cores ran 6 times slower than one)."""
    if value is None:
        return value
    if value < 1:
        raise InputError(f"must be at least 1, got {value}", "--jobs")
    cores = _default_jobs()
    if value > cores:
        click.echo(f"mesoloop: warning: --jobs {value} is more than the {cores} cores this "
                   f"process may use; using {cores}", err=True)
        return cores
    return value


def _pct(value):
    """A fraction as a percentage for the console: ``n/a`` where it is undefined."""
    return f"{100 * value:.1f}%" if math.isfinite(value) else "n/a"


def _progress_option(func):
    """``--progress/--no-progress``, the same on every long command."""
    return click.option("--progress/--no-progress", default=True, show_default=True,
                        help="Progress bars on stderr (a line every 30 s into a file).")(func)


def _measures_option(func):
    """``--measures``: which measures of each snapshot go into indexes.csv."""
    return click.option("--measures", default=None, metavar="LIST",
                        help="Measures of each snapshot, comma separated: loops, rigidity, "
                             "chains, transitions, or all (analysis.measures; default: "
                             "loops,chains,transitions, since the rigidity costs about a "
                             "third of the loops' time again). The loops are always "
                             "computed.")(func)


def _measure_names(value):
    """``--measures`` as the tuple of analysis.measures (None: not given)."""
    if value is None:
        return None
    from ._measures import parse_measures

    return parse_measures(value)


def _jobs_options(func):
    """``--jobs`` and ``--dask``: where the analysis of many snapshots or images runs."""
    func = click.option("--dask", "dask_address", default=None, metavar="ADDRESS",
                        help="Send the work to this dask.distributed scheduler "
                             "(mesoloop[dask]); the folder must be shared with the "
                             "workers.")(func)
    return click.option("--jobs", "-j", type=int, default=None, callback=_jobs,
                        help="Processes on this machine (default: all cores; more than "
                             "the cores are capped).")(func)


@click.group(cls=_Group, context_settings={"help_option_names": ["-h", "--help"]})
@click.version_option(package_name="mesoloop", prog_name="mesoloop")
def main():
    """Contact loops and meso-structure of 2D granular assemblies.

    \b
    simulate  DEM biaxial compression test -> run directory
    network   contact data -> exact contact loops and indexes
    render    contact data -> contact-network image
    image     contact-network images -> loops by the Q-Y technique
    stats     table of indexes -> Pearson, PCA/varimax, regression
    """


# ---------------------------------------------------------------------------------------
# network, render (contact data)
# ---------------------------------------------------------------------------------------

def _network_inputs(func):
    """The options that name a contact-data source, shared by ``network`` and ``render``.

    ``--format FMT INPUT...`` names any format of :mod:`mesoloop.network.formats`; the
    older options stay as aliases of formats csv, lammps, rigidlibrary and snapshot.
    """
    opts = [
        click.argument("inputs", nargs=-1, type=click.Path()),
        click.option("--format", "fmt", default=None, metavar="FMT",
                     help="Format of INPUT...: csv, lammps, liggghts, mercurydpm, pegs, "
                          "yade, rigidlibrary, snapshot (docs/formats.md). Inputs may be "
                          "glob patterns (quote them)."),
        click.option("--frame", type=int, default=None,
                     help="Frame of a multi-frame input, 0-based (default: the last; a "
                          "RigidLibrary folder of several frames needs --frame or --step)."),
        click.option("--step", type=int, default=None,
                     help="Pick the frame by its timestep (not with --frame)."),
        click.option("--option", "format_options", multiple=True, metavar="KEY=VALUE",
                     help="A reader option of the format (repeatable), e.g. "
                          "--option 'layout=pos id force delta'."),
        click.option("--particles", type=click.Path(dir_okay=False),
                     help="CSV with columns id,x,y,radius."),
        click.option("--contacts", type=click.Path(dir_okay=False),
                     help="CSV with columns i,j[,normal_force,shear_force]."),
        click.option("--lammps-dump", type=click.Path(dir_okay=False),
                     help="LAMMPS text dump of atoms (id, x, y, radius)."),
        click.option("--lammps-contacts", type=click.Path(dir_okay=False),
                     help="LAMMPS local dump of contacts (patom1 patom2 ...)."),
        click.option("--rigidlibrary", type=click.Path(file_okay=False),
                     help="A RigidLibrary data folder (experiment or simulation)."),
        click.option("--snapshot", type=click.Path(dir_okay=False),
                     help="A mesoloop DEM snapshot (.npz)."),
        click.option("--example", is_flag=True,
                     help="The bundled example network (a dense packing of 1,000 disks)."),
        click.option("--periodic", nargs=2, type=float, default=None, metavar="LX LY",
                     help="Periodic cell lengths for CSV input."),
    ]
    for opt in reversed(opts):
        func = opt(func)
    return func


@_in_flags()
def _load_network(particles, contacts, lammps_dump, lammps_contacts, rigidlibrary, snapshot,
                  example, periodic, fmt=None, inputs=(), frame=None, step=None,
                  format_options=()):
    from .network import read_network
    from .network.examples import example_files

    if fmt is not None or inputs:
        if fmt is None:
            raise InputError("INPUT... needs --format FMT", "--format")
        if any(x is not None for x in (particles, contacts, lammps_dump, lammps_contacts,
                                       rigidlibrary, snapshot)) or example:
            raise InputError("--format takes its inputs as arguments; give no other input "
                             "option", "--format")
        from .network.formats import parse_options, read_frame

        options = parse_options(fmt, format_options)
        if periodic is not None:
            options["cell"] = tuple(periodic)
        # no --frame: the last frame, but a RigidLibrary folder of frames is not guessed
        return read_frame(fmt, list(inputs), frame=frame, step=step, **options)
    if format_options or (frame is not None or step is not None) and rigidlibrary is None:
        raise InputError("--frame, --step and --option go with --format (--frame and "
                         "--step with --rigidlibrary too)", "--format")
    if example:
        if any(x is not None for x in (particles, contacts, lammps_dump, rigidlibrary,
                                       snapshot)):
            raise InputError("--example takes no other input")
        particles, contacts = example_files()
    return read_network(particles=particles, contacts=contacts, lammps_dump=lammps_dump,
                        lammps_contacts=lammps_contacts, rigidlibrary=rigidlibrary,
                        snapshot=snapshot, periodic=periodic, frame=frame, step=step)


@main.command()
@_network_inputs
@click.option("-o", "--out", required=True, type=click.Path(file_okay=False),
              help="Output folder for loops.csv and summary.json.")
@click.option("--allow-crossings", is_flag=True,
              help="Trace a network whose branches cross and list the crossings in "
                   "summary.json instead of refusing it.")
@click.option("--measures", default="loops", show_default=True, metavar="LIST",
              help="Also: chains (OUT/chains.csv, needs contact forces), rigidity "
                   "(OUT/rigidity.json, the rigid skeleton's loops in summary.json); comma "
                   "separated, or all but transitions (which need two frames).")
def network(out, allow_crossings, measures, **inputs):
    """Exact contact loops of a contact network (faces of the planar contact graph)."""
    from ._measures import network_measures, parse_measures
    from .network import find_loops
    from .network.summary import write_network_results
    from .rundir import CHAINS, RIGIDITY, OutputFolder

    names = parse_measures(measures)
    if measures.strip() == "all":  # one frame: every measure that one frame has
        names = tuple(m for m in names if m != "transitions")
    files = ["loops.csv", "summary.json"] + (["chains.csv"] if CHAINS in names else []) \
        + (["rigidity.json"] if RIGIDITY in names else [])
    with OutputFolder(out, "network") as folder:
        folder.check(files)
        net = _load_network(**inputs)
        loops = find_loops(net, allow_crossings=allow_crossings)
        # every measure is computed before anything is written
        summary_extra, write_extra = network_measures(net, names)
        folder.claim(files)
        s = write_network_results(out, net, loops, measures=summary_extra,
                                  allow_crossings=allow_crossings,
                                  **{k: (list(v) if isinstance(v, tuple) else v)
                                     for k, v in inputs.items() if v not in (None, False, ())})
        for line in write_extra(out):
            click.echo(line)
    eu = s["euler"]
    nf = s["number_fraction"]
    click.echo(f"{s['n_particles']} particles, {s['n_contacts']} contacts, "
               f"{s['n_rattlers']} rattlers; Z = {s['coordination_number']:.3f} "
               f"(mechanical {s['mechanical_coordination_number']:.3f})")
    click.echo(f"{s['n_loops']} loops: " + ", ".join(f"{k} {_pct(v)}"
                                                      for k, v in nf.items()))
    click.echo(f"Euler {eu['formula']}: expected {eu['expected']}, "
               f"{'holds' if eu['holds'] else 'DOES NOT HOLD'}")
    if s["crossings"]["count"]:
        click.echo(f"warning: {s['crossings']['count']} pairs of crossing branches (listed in "
                   "summary.json): these loops are faces of the drawing, not of a packing",
                   err=True)
    click.echo(f"wrote {out}/loops.csv and {out}/summary.json")


@main.command()
@_network_inputs
@click.option("-o", "--out", required=True, type=click.Path(dir_okay=False),
              help="Image file (.png, .tif, .tiff).")
@click.option("--px-per-m", type=float, default=None, callback=_checked(gt=0),
              help="Scale in pixels per metre.")
@click.option("--px-per-diameter", type=float, default=None,
              callback=_checked(spec="analysis.px_per_diameter"),
              help="Scale in pixels per mean particle diameter (default "
                   f"{AnalysisConfig.px_per_diameter:g}).")
@click.option("--line-width", type=float, default=AnalysisConfig.line_width, show_default=True,
              callback=_checked(spec="analysis.line_width"),
              help="Line width in pixels (of the mean force with --width-by-force).")
@click.option("--width-by-force", is_flag=True, help="Line width proportional to normal force.")
@click.option("--antialias/--no-antialias", default=True, show_default=True)
@click.option("--margin", type=int, default=10, show_default=True, callback=_checked(ge=0),
              help="Border in pixels.")
def render(out, px_per_m, px_per_diameter, line_width, width_by_force, antialias, margin,
           **inputs):
    """Draw a contact-network image (lines between the centres of touching particles)."""
    from .network import render_network
    from .rundir import OutputFolder

    target = os.path.abspath(out)
    with OutputFolder(os.path.dirname(out) or ".", "render") as folder:
        folder.check([target])
        net = _load_network(**inputs)
        img = render_network(net, px_per_m=px_per_m, px_per_diameter=px_per_diameter,
                             line_width=line_width, width_by_force=width_by_force,
                             antialias=antialias, margin_px=margin)
        folder.claim([target])
        img.save(out)
    h, w = img.image.shape
    click.echo(f"wrote {out} ({w} x {h} px, {img.px_per_m:.6g} px per unit length)")


# ---------------------------------------------------------------------------------------
# stats
# ---------------------------------------------------------------------------------------

@main.command("stats")
@click.argument("table", type=str)
@click.option("-o", "--out", "out", required=True, type=str,
              help="Output folder for pca.json, regression.json and the tables as CSV.")
@click.option("--method", default=None,
              help="Use only rows whose 'method' column is this (e.g. graph or image).")
@click.option("--min-axial-strain", type=float, default=None, callback=_checked(),
              help="Keep rows with axial strain >= this (in the table's unit).")
@click.option("--max-axial-strain", type=float, default=None, callback=_checked(),
              help="Keep rows with axial strain <= this (the paper: 0.02, its hardening stage).")
@click.option("--components", type=int, default=None, callback=_checked(ge=1),
              help="Number of principal components to keep (the paper keeps 3).")
@click.option("--min-eigenvalue", type=float, default=None, callback=_checked(ge=0),
              help="Keep components with eigenvalue above this (the default rule, with 1).")
@click.option("--cumulative-pct", type=float, default=None, callback=_checked(gt=0, le=100),
              help="Keep the fewest components whose cumulative variance reaches this percent.")
@click.option("--strain-percent", is_flag=True,
              help="Regress strains in percent (x100), as the paper's eqs. 13-14 do.")
@click.option("--max-iter", type=int, default=AnalysisConfig.varimax_max_iter,
              show_default=True, callback=_checked(spec="analysis.varimax_max_iter"),
              help="Most varimax sweeps (SPSS's default is 25).")
@click.option("--tol", type=float, default=AnalysisConfig.varimax_tol, show_default=True,
              callback=_checked(spec="analysis.varimax_tol"),
              help="Varimax convergence tolerance on the criterion (SPSS's 1e-5).")
@click.option("--columns", default=None, metavar="LIST",
              help="Variables of the Pearson matrix, PCA and regression, comma separated "
                   "(default: the eight indexes), e.g. omega_3,A_3,n_chains,"
                   "rigid_particle_fraction.")
def stats_cmd(table, out, method, min_axial_strain, max_axial_strain, components,
              min_eigenvalue, cumulative_pct, strain_percent, max_iter, tol, columns):
    """Pearson matrix, PCA with varimax, component scores and regressions of TABLE.

    TABLE is a CSV with columns omega_3, omega_4, omega_5, omega_6+, A_3, A_4, A_5, A_6+
    (fractions or percent), or the columns of --columns, and any of axial_strain,
    volumetric_strain, q; other columns are ignored. Nothing is written unless the whole
    analysis succeeds.
    """
    from .rundir import OutputFolder
    from .stats import analyse_table, read_index_table, select_rows, write_analysis

    with OutputFolder(out, "stats") as folder:
        data = read_index_table(table, method=method, columns=columns)
        data = select_rows(data, min_axial_strain=min_axial_strain,
                           max_axial_strain=max_axial_strain)
        result = analyse_table(data, n_components=components, min_eigenvalue=min_eigenvalue,
                               cumulative_pct=cumulative_pct,
                               strain_scale=100.0 if strain_percent else 1.0,
                               max_iter=max_iter, tol=tol)
        write_analysis(result, out, owner=folder, table=str(table), method=method,
                       min_axial_strain=min_axial_strain, max_axial_strain=max_axial_strain,
                       components=components, min_eigenvalue=min_eigenvalue,
                       cumulative_pct=cumulative_pct, strain_percent=strain_percent,
                       max_iter=max_iter, tol=tol,
                       **({"columns": list(data.indexes.columns)} if columns else {}))
    p = result.pca
    click.echo(f"{data.n_rows} rows; {p.n_components} components ({p.rule}), "
               f"{p.cumulative_pct[p.n_components - 1]:.3f} % of the variance")
    click.echo("eigenvalues: " + ", ".join(f"{v:.3f}" for v in p.eigenvalues))
    if not p.converged:
        click.echo(f"warning: varimax did not converge in {p.n_iter} sweeps; "
                   "rerun with a larger --max-iter", err=True)
    for name, reg in result.regressions.items():
        terms = " ".join(f"{c:+.4g} {f}" for c, f in zip(reg.coefficients, reg.predictors))
        click.echo(f"{name} = {terms} {reg.intercept:+.4g}  (R2 = {reg.r2:.4f}, "
                   f"F = {reg.F:.3f}, p = {reg.p_value:.3g})")
    click.echo(f"written to {out}")

# ---------------------------------------------------------------------------------------
# image
# ---------------------------------------------------------------------------------------

def _image_summary_line(row, invert):
    """One line per image: its loops by type, and which lines were used; never 'nan%'."""
    from .rundir import LOOP_TYPES, NUMBER_COLUMNS

    lines = row.get("_lines", "")
    if row.get("_fallback"):
        lines += "; taking the dark lines found none"
    small = f" (+{row['n_small']} under 3 sides)" if row.get("n_small") else ""
    if row["n_loops"] == 0:
        hint = ("the line colour (--lines red, --lines '#rrggbb', --lines colormap or "
                "--lines auto)")
        if invert is None:
            hint += " or the polarity (--invert / --no-invert)"
        return (f"{row['stem']}: no loops found{small} (lines: {lines}); try {hint}")
    return (f"{row['stem']}: {row['n_loops']} loops{small} ({row['sides_definition']} "
            f"sides; lines: {lines}): " + ", ".join(
                f"{t} {100 * row[c]:.1f}%" for t, c in zip(LOOP_TYPES, NUMBER_COLUMNS)))


@main.command("image")
@click.argument("images", nargs=-1, required=True)
@click.option("-o", "--out", required=True, type=click.Path(file_okay=False),
              help="Output folder: OUT/<stem>/loops.csv, summary.json, overlay.png and "
                   "OUT/indexes.csv.")
@click.option("--invert/--no-invert", default=None,
              help="Lines are light on dark (--invert) or dark on light (--no-invert); "
                   "detected by default.")
@click.option("--px-per-m", type=float, default=None, callback=_checked(gt=0),
              help="Image scale, for areas in m^2 (default: the scale stored in images that "
                   "mesoloop rendered).")
@click.option("--bends", is_flag=True,
              help="Bend-aware count: sides = particles around the loop (2-contact "
                   "particles included), not only junctions.")
@click.option("--steps", is_flag=True, help="Also write the images I-VI of the technique.")
@click.option("--compare", is_flag=True,
              help="Also run FAST, Harris and SUSAN on Image III (compare.png).")
@click.option("--include-border", is_flag=True,
              help="Count loops cut by the image border in the statistics.")
@click.option("--min-area", type=int, default=AnalysisConfig.min_area, show_default=True,
              callback=_checked(spec="analysis.min_area"),
              help="Loop interiors under this many pixels are noise specks.")
@click.option("--probe", type=int, default=AnalysisConfig.probe, show_default=True,
              callback=_checked(spec="analysis.probe"),
              help="Q-Y probe distance d in pixels.")
@click.option("--flatten", type=int, default=None, metavar="PX", callback=_checked(ge=1),
              help="Even out uneven illumination first (background window in pixels, "
                   "more than twice the line width).")
@click.option("--lines", "line_colour", default=None, metavar="COLOUR",
              help="Take the lines by their colour: a name (red, tab:blue, ...), #rrggbb, "
                   "'colormap' (any saturated colour on grey or white) or 'auto' (the "
                   "colour whose pixels form the largest network of straight lines). "
                   "Default: by darkness, then 'auto' where that finds no loop.")
@click.option("--tolerance", type=float, default=None, metavar="DEG",
              help="Hue tolerance of --lines COLOUR in degrees (default 30).")
@click.option("--max-gap", type=float, default=None, metavar="PX",
              help="Longest gap bridged in lines taken by colour (default 4 line widths).")
@click.option("--crop", default=None, metavar="X0,Y0,X1,Y1",
              help="Only lines inside this box of pixels count (a figure's frame, axes "
                   "and margins left out). Lines taken by colour are cropped to the "
                   "network's own box by default.")
@click.option("--truth", default=None,
              help="Contact data of the image (a snapshot .npz, or a folder with "
                   "<stem>.npz; with --truth-format, that format's input, e.g. a PeGS2 "
                   "*_contacts.mat): adds evaluation.json/csv and corner scores.")
@click.option("--truth-format", default=None,
              help="Format of --truth (any of 'mesoloop formats', e.g. pegs): loop counts "
                   "are compared, and per loop through a similarity transform fitted "
                   "from the particle centres at the image's junctions.")
@click.option("--truth-px-per-m", type=float, default=None, callback=_checked(gt=0),
              help="Scale the image was rendered at (as for 'mesoloop render'); not needed "
                   "for images that mesoloop wrote, which hold their pixel mapping.")
@click.option("--truth-px-per-diameter", type=float, default=None,
              callback=_checked(spec="analysis.px_per_diameter"),
              help="Scale in px per mean diameter the image was rendered at (default "
                   f"{AnalysisConfig.px_per_diameter:g}; not needed for images that "
                   "mesoloop wrote).")
@click.option("--truth-margin", type=int, default=10, show_default=True,
              callback=_checked(ge=0),
              help="Margin in pixels the image was rendered with.")
@_progress_option
@_jobs_options
def image_cmd(images, out, invert, px_per_m, bends, steps, compare, include_border,
              min_area, probe, flatten, line_colour, tolerance, max_gap, crop, truth,
              truth_format, truth_px_per_m, truth_px_per_diameter, truth_margin, progress,
              jobs, dask_address):
    """Contact loops of contact-network IMAGES (files or glob patterns) by the Q-Y technique.

    A bad image gets one error line and is skipped; the exit code is 2 if any failed.
    """
    from .image.output import process_images

    from .image.colour import parse_lines

    truth_fn = None
    colour_opts = {}
    if line_colour is not None:
        parse_lines(line_colour)  # a bad colour is one error line before any image
        colour_opts["colour"] = line_colour
    if tolerance is not None:
        colour_opts["tolerance"] = tolerance
    if max_gap is not None:
        if not max_gap > 0:
            raise InputError(f"--max-gap must be a positive number of pixels, not "
                             f"{max_gap:g}", "--max-gap")
        colour_opts["max_gap"] = max_gap
    if crop is not None:
        try:
            colour_opts["crop"] = tuple(int(v) for v in crop.split(","))
        except ValueError:
            colour_opts["crop"] = None
        if colour_opts["crop"] is None or len(colour_opts["crop"]) != 4:
            raise InputError(f"--crop needs four whole numbers X0,Y0,X1,Y1, not {crop!r}",
                             "--crop")
    if truth is not None:
        import functools

        from .image.evaluate import truth_from_registry, truth_from_snapshot

        # a partial of a module-level function: picklable for --jobs and --dask
        if truth_format is not None:
            from .network.formats import format_names

            if truth_format.lower() not in format_names():
                raise InputError(f"unknown format {truth_format!r}; the formats are "
                                 f"{', '.join(format_names())}", "--truth-format")
            truth_fn = functools.partial(truth_from_registry, truth, fmt=truth_format,
                                         px_per_m=truth_px_per_m,
                                         px_per_diameter=truth_px_per_diameter,
                                         margin_px=truth_margin)
        else:
            from pathlib import Path

            if not Path(truth).exists():
                raise InputError(f"{truth}: no such file or folder", "--truth")
            truth_fn = functools.partial(truth_from_snapshot, truth,
                                         px_per_m=truth_px_per_m,
                                         px_per_diameter=truth_px_per_diameter,
                                         margin_px=truth_margin)
    elif truth_format is not None:
        raise InputError("--truth-format names the format of --truth, which is not given",
                         "--truth-format")

    from .rundir import OutputFolder

    lines = "auto" if invert is None else ("light" if invert else "dark")
    with OutputFolder(out, "image") as folder:
        rows, failures = process_images(
            images, out, truth=truth_fn, steps=steps, compare=compare,
            include_border=include_border, progress=progress, jobs=jobs or _default_jobs(),
            dask=dask_address, as_frame=False, lines=lines, claim=folder.claim,
            min_area=min_area, probe=probe, bends=bends, px_per_m=px_per_m, flatten=flatten,
            **colour_opts)
    for row in rows:
        click.echo(_image_summary_line(row, invert))
    if rows:
        click.echo(f"wrote {len(rows)} image(s) to {out} (indexes.csv)")
    if failures:
        click.echo(f"mesoloop: {len(failures)} of {len(failures) + len(rows)} input(s) "
                   "failed", err=True)
        sys.exit(2)


# ---------------------------------------------------------------------------------------
# simulate, run (the DEM parameters)
# ---------------------------------------------------------------------------------------


def _dem_options(func):
    """The options that choose the DEM parameters and engine, shared by ``simulate`` and
    ``run``."""
    opts = [
        click.option("--preset", "preset_name", type=click.Choice(["paper", "demo"]),
                     default=None,
                     help="Parameter set (default: paper, or the --config file's preset)."),
        click.option("--particles", type=int, default=None,
                     callback=_checked(spec="sample.n_particles"), help="Number of disks."),
        click.option("--max-axial-strain", type=float, default=None,
                     callback=_checked(spec="protocol.max_axial_strain"),
                     help="Stop at this axial strain."),
        click.option("--seed", type=int, default=None, callback=_checked(spec="sample.seed"),
                     help="Seed of the random sample."),
        click.option("--config", "config_file", type=click.Path(dir_okay=False),
                     default=None,
                     help="TOML parameter file (any subset of the sections of "
                          "RUN/config.toml)."),
        click.option("--set", "sets", multiple=True, metavar="SECTION.KEY=VALUE",
                     help="Set one parameter (repeatable), e.g. --set "
                          "contact.friction=0.3 (with run also analysis.KEY=VALUE); "
                          "applied after --config and the options above."),
        click.option("--engine", type=click.Choice(["builtin", "lammps"]), default=None,
                     help="The DEM engine: ours (builtin, the default), or LAMMPS "
                          "(mesoloop[lammps]; under MPI for runs that outgrow one "
                          "machine). A resumed run carries on with its checkpoint's."),
        click.option("--ranks", type=click.IntRange(min=1), default=None,
                     help="Run under the mpiexec of the mpich wheel with this many MPI "
                          "ranks (--engine lammps; for users without an MPI "
                          "installation)."),
        click.option("--start-from", type=click.Path(dir_okay=False), default=None,
                     help="Start the biaxial stage from this packing (a snapshot .npz with "
                          "positions, radii and walls) instead of a new sample."),
        click.option("--max-steps", type=click.IntRange(min=0), default=None,
                     help="Stop with a checkpoint after this many steps in total."),
    ]
    for opt in reversed(opts):
        func = opt(func)
    return func


def _dem_config(resume, preset_name, config_file, particles, seed, max_axial_strain, sets,
                start_from):
    """The parameters of a new run, or None for a resumed one (which keeps its own)."""
    from .config import resolve_config

    given = [preset_name, particles, max_axial_strain, seed, config_file, start_from]
    if resume:
        if any(v is not None for v in given) or _dem_sets(sets):
            raise InputError("a resumed run keeps its RUN/config.toml; give only "
                             "--max-steps", "--resume")
        return None
    if start_from is not None:
        _start_from_count(start_from, particles, config_file, sets)
    overrides = {}
    if particles is not None:
        overrides.setdefault("sample", {})["n_particles"] = particles
    if seed is not None:
        overrides.setdefault("sample", {})["seed"] = seed
    if max_axial_strain is not None:
        overrides.setdefault("protocol", {})["max_axial_strain"] = max_axial_strain
    return resolve_config(preset_name, config_file, overrides, sets)


def _start_from_count(start_from, particles, config_file, sets):
    """Refuse a number of disks given beside ``--start-from`` that its packing does not
    have (the packing's count would silently win)."""
    from .config import parse_set

    given = []
    if particles is not None:
        given.append((particles, "--particles"))
    n_set = parse_set(sets).get("sample", {}).get("n_particles")
    if n_set is not None:
        given.append((n_set, "--set sample.n_particles"))
    if config_file is not None:
        import tomllib

        try:
            text = open(config_file, "rb").read().decode("utf-8")
            n_file = tomllib.loads(text).get("sample", {}).get("n_particles")
        except (OSError, UnicodeDecodeError, tomllib.TOMLDecodeError, AttributeError):
            n_file = None  # the configuration's reader names the problem
        if n_file is not None:
            given.append((n_file, f"{config_file} (sample.n_particles)"))
    if not given:
        return
    from .rundir import read_snapshot_arrays

    n = len(read_snapshot_arrays(start_from)["radius"])
    for value, where in given:
        if value != n:
            raise InputError(f"holds {n} disks, but {where} asks for {value}; a run started "
                             "from a packing has its disks: give one of them", start_from)


def _dem_sets(sets):
    """The ``--set`` items that are the simulation's (not ``analysis.KEY=VALUE``)."""
    from .config import ANALYSIS

    return [item for item in sets if not str(item).strip().startswith(f"{ANALYSIS}.")]


def _analysis_options(func):
    """``--config`` and ``--set`` for the analysis' parameters (``[analysis]``), shared by
    the commands that analyse a run (``analyse``, ``report``)."""
    func = click.option("--set", "sets", multiple=True, metavar="analysis.KEY=VALUE",
                        help="Set one analysis parameter (repeatable), e.g. --set "
                             "analysis.px_per_diameter=16 on analyse, --set "
                             "analysis.n_components=4 on report; applied after --config and "
                             "the run's own RUN/config.toml (docs/pipeline.md lists "
                             "them).")(func)
    return click.option("--config", "config_file", type=click.Path(dir_okay=False),
                        default=None,
                        help="TOML file whose [analysis] table sets the analysis "
                             "parameters.")(func)


def _analysis(base, config_file, sets, stage=None, **options):
    """The analysis parameters of a command: ``options`` maps each shorthand option to its
    ``(key, value)``, None when not given."""
    from .config import resolve_analysis

    return resolve_analysis(base=base, config_file=config_file, options=options, sets=sets,
                            stage=stage)


def _check_lines(analysis):
    """Refuse a line width that closes the smallest loops of the images: a triangle of
    touching disks has an inradius of 0.29 diameters, so lines half a diameter wide leave
    no loop to recognise."""
    half = analysis.px_per_diameter / 2
    if analysis.images and analysis.line_width >= half:
        raise InputError(f"must be below half of the rendering scale (px_per_diameter "
                         f"{analysis.px_per_diameter:g} / 2 = {half:g} px), or lines close "
                         f"the smallest loops, got {analysis.line_width:g}",
                         "--line-width / analysis.line_width")


def _under_mpi(ranks, engine, run_dir, resume):
    """With ``--ranks N``: run this very command under the mpich wheel's mpiexec and exit."""
    if ranks is None:
        return
    from .dem.biaxial import run_engine

    if run_engine(engine, run_dir, resume) != "lammps":
        raise InputError("MPI ranks are for the LAMMPS engine; add --engine lammps", "--ranks")
    import subprocess

    from .dem.lammps import mpiexec_mesoloop

    argv, skip = [], False
    for arg in sys.argv[1:]:
        if skip:
            skip = False
            continue
        if arg == "--ranks":
            skip = True
            continue
        if arg.startswith("--ranks="):
            continue
        argv.append(arg)
    sys.exit(subprocess.call(mpiexec_mesoloop(ranks, argv)))


def _interrupted(res, again):
    """Exit 130 (SIGINT) or 143 (SIGTERM) after an interrupted simulation, saying how to
    carry on."""
    click.echo(f"interrupted; checkpoint written; carry on with: {again}")
    sys.exit(143 if res.signal == signal.SIGTERM else 130)


@main.command()
@_dem_options
@click.option("--resume", type=click.Path(file_okay=False), default=None,
              help="Carry on with the run in this directory from its checkpoint.")
@click.option("-o", "--out", type=click.Path(file_okay=False), default=None,
              help="Run directory to create (new or empty).")
@_progress_option
def simulate(preset_name, particles, max_axial_strain, seed, config_file, sets, engine, ranks,
             start_from, max_steps, resume, out, progress):
    """DEM biaxial compression test (the paper's Section 3.1) -> run directory."""
    from .dem import run_biaxial

    _under_mpi(ranks, engine, resume, resume is not None)
    if resume is not None and out is not None and out != resume:
        raise InputError("give either --resume RUN or -o RUN, not both", "--resume")
    run_dir = resume if resume is not None else out
    if run_dir is None:
        raise InputError("a run directory is needed", "-o")
    if len(_dem_sets(sets)) != len(sets):
        raise InputError("analysis parameters are set on analyse, report or run, not on "
                         "simulate", "--set")
    config = _dem_config(resume is not None, preset_name, config_file, particles, seed,
                         max_axial_strain, sets, start_from)
    res = run_biaxial(config, run_dir, resume=resume is not None, max_steps=max_steps,
                      progress=progress, engine=engine, start_from=start_from)
    if res.status == "interrupted":
        _interrupted(res, f"mesoloop simulate --resume {run_dir}")
    if not res.writes:
        return
    last = res.history.iloc[-1] if len(res.history) else None
    where = "" if last is None else f", axial strain {last['axial_strain']:.4f}, q {last['q']:.1f} Pa"
    click.echo(f"{res.status}: {res.steps} steps{where}, {res.wall_time:.1f} s; run in {run_dir}")


@main.command("export")
@click.argument("sources", nargs=-1, required=True, type=click.Path(), metavar="SNAPSHOT...")
@click.option("-o", "--out", type=click.Path(dir_okay=False), required=True,
              help="Output file: .dump (OVITO), .vtk (legacy VTK), .vtp (VTK XML: network + "
                   "NAME_loops.vtp) or .pvd (a series: ParaView collection of .vtp files).")
@click.option("--format", "fmt", type=click.Choice(["dump", "vtk", "vtp"]), default=None,
              help="Default: from the suffix of --out.")
def export_cmd(sources, out, fmt):
    """Write snapshots (RUN/snapshots/NNNNN.npz, or RUN itself) for OVITO or ParaView."""
    from .export import export_series, export_snapshot
    from .rundir import OutputFolder

    with OutputFolder(os.path.dirname(out) or ".", "export") as folder:
        if out.lower().endswith(".pvd"):
            if fmt not in (None, "vtp"):
                raise InputError("a .pvd collection holds .vtp files", "--format")
            source = sources[0] if len(sources) == 1 else list(sources)
            path = export_series(source, out, claim=folder.claim)
        else:
            if len(sources) != 1:
                raise InputError("one snapshot per file; write several to a .pvd "
                                 "collection", "-o")
            with _in_flags():
                path = export_snapshot(sources[0], out, fmt, claim=folder.claim)
    click.echo(f"wrote {path}")


# ---------------------------------------------------------------------------------------
# analyse, report, run (the whole study on a run directory)
# ---------------------------------------------------------------------------------------

@main.command()
@click.argument("inputs", nargs=-1, required=True, type=click.Path())
@click.option("--format", "fmt", default=None, metavar="FMT",
              help="Analyse a time series of your own data in this format (docs/formats.md) "
                   "instead of a run: INPUT... are its files (glob patterns allowed).")
@click.option("-o", "--out", type=click.Path(file_okay=False), default=None,
              help="With --format: the folder to write (new or empty).")
@click.option("--macro", type=click.Path(dir_okay=False), default=None,
              help="With --format: CSV with a step column and any of axial_strain, "
                   "volumetric_strain, q, joined to the frames by step.")
@click.option("--option", "format_options", multiple=True, metavar="KEY=VALUE",
              help="With --format: a reader option of the format (repeatable).")
@click.option("--images/--no-images", default=None,
              help="Also render each snapshot and recognise its loops from the image "
                   "(analysis.images; default: yes).")
@click.option("--px-per-diameter", type=float, default=None,
              help="Rendering scale of the images (analysis.px_per_diameter; default "
                   f"{AnalysisConfig.px_per_diameter:g}).")
@click.option("--line-width", type=float, default=None,
              help="Line width of the images in pixels (analysis.line_width; default "
                   f"{AnalysisConfig.line_width:g}).")
@_measures_option
@_analysis_options
@_jobs_options
@_progress_option
def analyse(inputs, fmt, out, macro, format_options, images, px_per_diameter, line_width,
            measures, config_file, sets, jobs, dask_address, progress):
    """Loops and indexes of every snapshot of RUN (writes RUN/indexes.csv), or of every
    frame of --format FMT INPUT... (writes OUT/indexes.csv; then mesoloop report OUT).

    A rerun after an interruption redoes only the snapshots whose results are missing. The
    parameters are the run's own (RUN/config.toml, [analysis]) with the options' changes;
    what ran is recorded there.
    """
    from .config import read_analysis

    options = {"--images": ("images", images),
               "--px-per-diameter": ("px_per_diameter", px_per_diameter),
               "--line-width": ("line_width", line_width),
               "--measures": ("measures", _measure_names(measures))}
    if fmt is not None:
        from .network.formats import parse_options
        from .series import analyse_series

        if out is None:
            raise InputError("--format needs -o OUT, the folder to write", "-o")
        analysis = _analysis(None, config_file, sets, "analyse", **options)
        _check_lines(analysis)
        with _in_flags():
            table = analyse_series(fmt, list(inputs), out, macro=macro, jobs=jobs,
                                   dask=dask_address, progress=progress, analysis=analysis,
                                   **parse_options(fmt, format_options))
        click.echo(f"{table['snapshot'].nunique()} frames, methods "
                   f"{', '.join(dict.fromkeys(table['method']))}: wrote {out}/indexes.csv")
        return
    if out is not None or macro is not None or format_options:
        raise InputError("-o, --macro and --option go with --format", "--format")
    if len(inputs) != 1:
        raise InputError("give one run directory (or --format FMT INPUT...)", "RUN")
    from .pipeline import analyse_run

    run = inputs[0]
    analysis = _analysis(read_analysis(run), config_file, sets, "analyse", **options)
    _check_lines(analysis)
    table = analyse_run(run, analysis=analysis, progress=progress, jobs=jobs,
                        dask=dask_address)
    click.echo(f"{table['snapshot'].nunique()} snapshots, methods "
               f"{', '.join(dict.fromkeys(table['method']))}: wrote {run}/indexes.csv")


@main.command()
@click.argument("run", type=click.Path(file_okay=False))
@click.option("--method", default=None,
              help="Indexes of this method in the statistics and figures (analysis.method; "
                   "default: image, else graph_junctions).")
@click.option("--max-axial-strain", type=float, default=None,
              help="Statistics on rows up to this axial strain, the hardening stage "
                   f"(analysis.max_axial_strain; default {AnalysisConfig.max_axial_strain:g}).")
@click.option("--components", type=int, default=None,
              help="Principal components kept (analysis.n_components; default "
                   f"{AnalysisConfig.n_components}).")
@click.option("--no-stats", is_flag=True, help="Only draw the report from existing files.")
@_analysis_options
def report(run, method, max_axial_strain, components, no_stats, config_file, sets):
    """Statistics (RUN/stats/) and the HTML report (RUN/report.html) of RUN.

    The parameters are the run's own (RUN/config.toml, [analysis]) with the options'
    changes; what ran is recorded there.
    """
    from .config import read_analysis
    from .pipeline import run_statistics
    from .report import write_report

    analysis = _analysis(read_analysis(run), config_file, sets, "stats",
                         **{"--method": ("method", method),
                            "--max-axial-strain": ("max_axial_strain", max_axial_strain),
                            "--components": ("n_components", components)})
    if no_stats and (max_axial_strain is not None or components is not None or sets
                     or config_file is not None):
        raise InputError("draws the report from the existing statistics; give only "
                         "--method with it", "--no-stats")
    method = None if analysis.method == "auto" else analysis.method
    if not no_stats:
        res = run_statistics(run, analysis=analysis)
        p = res.pca
        click.echo(f"statistics on {res.table.n_rows} rows, {p.n_components} components "
                   f"({p.cumulative_pct[p.n_components - 1]:.2f} % of the variance): "
                   f"wrote {run}/stats/")
    path = write_report(run, method=method)
    click.echo(f"wrote {path}")


@main.command("run")
@_dem_options
@click.option("--resume", is_flag=True,
              help="Carry on with the simulation in OUT from its checkpoint, then analyse.")
@click.option("--images/--no-images", default=None,
              help="Also recognise the loops from rendered images, the paper's technique "
                   "(analysis.images; default: yes).")
@click.option("--method", default=None,
              help="Indexes used by the statistics (analysis.method; default: image, else "
                   "graph_junctions).")
@click.option("-o", "--out", type=click.Path(file_okay=False), required=True,
              help="Run directory (new or empty, or the run to resume).")
@_measures_option
@_jobs_options
@_progress_option
def run_cmd(preset_name, particles, max_axial_strain, seed, config_file, sets, engine, ranks,
            start_from, max_steps, resume, images, method, out, measures, jobs, dask_address,
            progress):
    """The whole study: DEM biaxial test, loops, indexes, statistics and the report."""
    from .config import read_analysis
    from .pipeline import run_study

    _under_mpi(ranks, engine, out, resume)
    config = _dem_config(resume, preset_name, config_file, particles, seed, max_axial_strain,
                         sets, start_from)
    # judged before the simulation starts: a bad value costs no run
    analysis = _analysis(read_analysis(out) if resume else None, config_file, sets,
                         **{"--images": ("images", images), "--method": ("method", method),
                            "--measures": ("measures", _measure_names(measures))})
    res = run_study(config, out, resume=resume, analysis=analysis, progress=progress,
                    engine=engine, jobs=jobs, dask=dask_address,
                    start_from=start_from, max_steps=max_steps, echo=click.echo)
    sim = res.simulation
    if sim.status == "interrupted":
        _interrupted(sim, f"mesoloop run --resume -o {out}")
    if sim.status == "max_steps" and sim.writes:
        click.echo(f"stopped at {sim.steps} steps (--max-steps); carry on with: "
                   f"mesoloop run --resume -o {out}")


# ---------------------------------------------------------------------------------------
# ensemble (many studies: seeds x sweeps)
# ---------------------------------------------------------------------------------------

@main.command("ensemble")
@click.option("-o", "--out", type=click.Path(file_okay=False), required=True,
              help="Ensemble folder (new or empty, or the ensemble to carry on).")
@click.option("--preset", "preset_name", type=click.Choice(["paper", "demo"]), default=None,
              help="Base parameter set (default: paper, or the --config file's preset).")
@click.option("--config", "config_file", type=click.Path(dir_okay=False), default=None,
              help="TOML parameter file for the base parameters.")
@click.option("--set", "sets", multiple=True, metavar="SECTION.KEY=VALUE",
              help="Set one base parameter (repeatable), as for run.")
@click.option("--seeds", default=None, metavar="N|A-B",
              help="Seeds of the members: N (0 to N-1) or A-B (default 1 seed, 0).")
@click.option("--sweep", "sweeps", multiple=True, metavar="SECTION.KEY=V1,V2,...",
              help="Sweep a parameter (repeatable): the members are the product of the "
                   "seeds and every swept value.")
@click.option("--images/--no-images", default=None,
              help="Members also recognise their loops from rendered images "
                   "(analysis.images; default: yes).")
@click.option("--member-reports/--no-member-reports", default=True, show_default=True,
              help="Each member writes its own report.html.")
@click.option("--retry-failed", is_flag=True, help="Run the failed members again.")
@click.option("--aggregate-only", is_flag=True,
              help="Run no member: aggregate and report those finished so far.")
@click.option("--jobs", "-j", type=click.IntRange(min=1), default=1, show_default=True,
              help="Members at a time, in processes, each on cores/N engine threads.")
@click.option("--dask", "dask_address", default=None, metavar="ADDRESS",
              help="Send the members to this dask.distributed scheduler (mesoloop[dask]); "
                   "the folder must be shared with the workers.")
@click.option("--engine", type=click.Choice(["builtin", "lammps"]), default=None,
              help="The members' DEM engine (default: builtin; part of the member set).")
@click.option("--ranks", type=click.IntRange(min=1), default=None,
              help="Run each member's simulation on this many MPI ranks under the mpich "
                   "wheel's mpiexec (--engine lammps; --jobs J uses J x N cores).")
@_progress_option
def ensemble_cmd(out, preset_name, config_file, sets, seeds, sweeps, images, member_reports,
                 retry_failed, aggregate_only, jobs, dask_address, engine, ranks, progress):
    """Many studies: members = seeds x swept values, each a run directory
    (OUT/members/NAME/), then their bands, statistics, claims and OUT/report.html.

    The same command on the same folder carries on with the unfinished members. Exit
    code 4 when some members failed (the others are aggregated; OUT/ensemble.json and the
    report give each failure's reason).
    """
    from pathlib import Path

    from .ensemble import (ENSEMBLE_FILE, EXIT_SOME_FAILED, ensemble_spec, parse_seeds,
                           run_ensemble)

    given = (preset_name or config_file or sets or seeds or sweeps or images is not None
             or engine is not None)
    if given or not (Path(out) / ENSEMBLE_FILE).is_file():
        from .config import resolve_config

        analysis = _analysis(None, config_file, sets, **{"--images": ("images", images)})
        spec = ensemble_spec(resolve_config(preset_name, config_file, None, sets),
                             parse_seeds(seeds or "1"), sweeps, analysis=analysis,
                             member_reports=member_reports, engine=engine or "builtin")
    else:
        spec = None  # carry on with the folder's own member set
    res = run_ensemble(out, spec, jobs=jobs, dask=dask_address, ranks=ranks,
                       progress=progress,
                       retry_failed=retry_failed, aggregate_only=aggregate_only,
                       echo=click.echo)
    if res.interrupted:
        click.echo(f"interrupted; members checkpointed; carry on with the same command")
        sys.exit(130)
    click.echo(f"{len(res.finished)} of {len(res.members)} members finished: wrote "
               f"{res.outputs.get('report')}")
    if res.failed:
        for name, reason in res.failed.items():
            click.echo(f"mesoloop: member {name} failed: {reason}", err=True)
        sys.exit(EXIT_SOME_FAILED)

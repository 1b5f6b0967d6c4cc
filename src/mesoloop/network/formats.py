"""One way to name an input format: the registry of contact-data formats and their readers.

Every format is named by one word and read by one call::

    net = read_frame("liggghts", ["post/compress*.liggghts", "post/pair*.txt"], step=4000)
    frames = list_frames("mercurydpm", ["run.data", "run.fstat"])

``inputs`` are the format's files in the order of :data:`FORMATS` (``Format.inputs``);
each may be a glob pattern (``*``, ``?``, ``[``), whose matches are taken in natural order
(``pair500.txt`` before ``pair1000.txt``), so that a series written one file per frame is
one input. Formats whose files hold many frames (LAMMPS and LIGGGHTS dumps, MercuryDPM,
PeGS2 and YADE step-indexed tables) give one frame per frame of the files.

================  =============================================  ======================
format            inputs                                         frames
================  =============================================  ======================
``csv``           particles CSV, contacts CSV                    one per file (pair)
``lammps``        ``dump custom`` atoms, ``dump local`` pairs    every dump frame
``liggghts``      atoms dump, ``dump local`` of                  every dump frame
                  ``compute pair/gran/local``
``mercurydpm``    ``.data``, ``.fstat``                          every ``.fstat`` frame
``pegs``          ``particle_positions.txt``,                    every ``frame`` value
                  ``Adjacency_list.txt`` (or their folder)
``yade``          ``yade_particles.csv``, ``yade_contacts.csv``  every ``iter`` value
                  (or their folder; docs/yade_export.py)
``rigidlibrary``  a RigidLibrary data folder                     one per folder
``snapshot``      a mesoloop snapshot ``.npz``                   one per file
================  =============================================  ======================

Every reader returns a validated :class:`~mesoloop.network.core.ContactNetwork` whose
``meta`` holds the frame's ``step`` (and ``time`` where the format has one), and raises
:class:`~mesoloop.errors.InputError` naming the file and what is wrong. Conventions of the
networks: x right, y up, the producer's length unit; ``normal_force`` compression positive;
``shear_force`` the force of j on i along ``t = (-n_y, n_x)``, ``n`` the unit branch from i to
j (the snapshot schema's convention); contacts to walls are counted in
``n_wall_contacts`` and left out.
"""

import re
from collections import namedtuple
from dataclasses import dataclass
from glob import glob, has_magic
from pathlib import Path

import numpy as np

from .._tables import check_text, read_table
from ..errors import InputError
from .core import ContactNetwork
from .readers import (
    _atom_columns,
    _box,
    _finish,
    _frame_name,
    _ids_to_index,
    _lammps_frames,
    _lammps_rows,
    _merge_contacts,
    read_csv_network,
    read_rigidlibrary,
    read_snapshot,
)

__all__ = [
    "FORMATS",
    "LIGGGHTS_KEYWORDS",
    "Format",
    "Frame",
    "format_names",
    "iter_frames",
    "list_frames",
    "parse_options",
    "read_frame",
]

#: One frame of a format's inputs. ``step``: the producer's timestep (LAMMPS, LIGGGHTS),
#: frame number (PeGS2), iteration (YADE), the frame's number among the ``.fstat`` frames
#: (MercuryDPM, which counts no steps) or the number in the file name; ``time``: the
#: frame's time where the format has one, else None; ``index``: 0-based position among
#: the frames; ``files``: ``((path, frame within that file), ...)`` per input.
Frame = namedtuple("Frame", "step time index files")
Frame.__doc__ = """One frame of a format's inputs.

Attributes
----------
step : int
    The producer's timestep (LAMMPS, LIGGGHTS), frame number (PeGS2), iteration (YADE),
    the frame's number among the ``.fstat`` frames (MercuryDPM) or the number in the file
    name.
time : float or None
    The frame's time where the format has one.
index : int
    0-based position among the frames of the inputs.
files : tuple of (str, int)
    ``(path, frame within that file)`` per input.
"""


@dataclass(frozen=True)
class Format:
    """A contact-data format of the registry.

    Attributes
    ----------
    name : str
    inputs : tuple of str
        What each input is, in order.
    options : tuple of str
        Keyword options its reader takes (see :func:`read_frame`).
    doc : str
    """

    name: str
    inputs: tuple
    options: tuple
    doc: str
    frames: object = None
    read: object = None


# -- inputs ------------------------------------------------------------------------------

def _natural_key(path):
    parts = re.split(r"(\d+)", Path(path).name)
    return [int(p) if p.isdigit() else p for p in parts], str(path)


def _expand(pattern):
    """The files an input names: itself, or the natural-order matches of a glob."""
    text = str(pattern)
    if has_magic(text):
        found = sorted(glob(text), key=_natural_key)
        if not found:
            raise InputError("matches no file", text)
        return [Path(p) for p in found]
    return [Path(text)]


def _name_step(path, default):
    """The last number in a file's stem (``pair4000.txt`` -> 4000), else ``default``."""
    digits = re.findall(r"\d+", Path(path).stem)
    return int(digits[-1]) if digits else default


def _format(fmt):
    try:
        return FORMATS[str(fmt).lower()]
    except KeyError:
        raise InputError(f"unknown format {fmt!r}; the formats are "
                         f"{', '.join(FORMATS)}", "--format") from None


def _inputs(form, inputs):
    if isinstance(inputs, (str, Path)):
        inputs = [inputs]
    inputs = [str(p) for p in inputs]
    if form.name in ("pegs", "yade") and len(inputs) == 1 and Path(inputs[0]).is_dir():
        names = (("particle_positions.txt", "Adjacency_list.txt") if form.name == "pegs"
                 else ("yade_particles.csv", "yade_contacts.csv"))
        inputs = [str(Path(inputs[0]) / n) for n in names]
    if len(inputs) != len(form.inputs):
        raise InputError(f"format {form.name!r} takes {len(form.inputs)} input(s) "
                         f"({'; '.join(form.inputs)}), got {len(inputs)}", "INPUT")
    return inputs


def _options(form, options):
    unknown = sorted(set(options) - set(form.options))
    if unknown:
        allowed = ", ".join(form.options) or "none"
        raise InputError(f"format {form.name!r} has no option {unknown[0]!r} (its options: "
                         f"{allowed})", "--option")
    return options


def _paired(lists, what, sources):
    if len({len(x) for x in lists}) != 1:
        counts = " and ".join(f"{len(x)} {w}" for x, w in zip(lists, what))
        raise InputError(f"the inputs name {counts}; one of each is needed per frame",
                         sources[0])


def _one_file(files, pattern):
    if len(files) != 1:
        raise InputError(f"matches {len(files)} files; this format takes one", pattern)
    return files[0]


# -- picking a frame ---------------------------------------------------------------------

def _pick(frames, frame, step, source):
    if frame is not None and step is not None and frame != -1:
        raise InputError("give a frame or a step, not both", "--step")
    if not frames:
        raise InputError("holds no frame", source)
    if step is not None:
        hits = [f for f in frames if f.step == step]
        if not hits:
            steps = sorted({f.step for f in frames})
            shown = ", ".join(str(s) for s in steps[:12]) + (", ..." if len(steps) > 12
                                                             else "")
            raise InputError(f"has no frame at step {step} (steps present: {shown})", source)
        if len(hits) > 1:
            raise InputError(f"step {step} is on {len(hits)} frames (numbers "
                             f"{', '.join(str(f.index) for f in hits)}); pick one by frame",
                             source)
        return hits[0]
    k = -1 if frame is None else frame
    if not isinstance(k, (int, np.integer)) or not -len(frames) <= k < len(frames):
        raise InputError(f"has {len(frames)} frames (0 .. {len(frames) - 1}); frame {k} "
                         "does not exist", source)
    return frames[int(k)]


def format_names():
    """The names of the registered formats, in the registry's order.

    Returns
    -------
    list of str
        The keys of :data:`FORMATS`.
    """
    return list(FORMATS)


#: How a command-line option value (``KEY=VALUE``) becomes a reader option.
_OPTION_TYPES = {"cell": "floats", "shear_shift": "float", "scale": "float",
                 "pair_columns": "words", "force_column": "text", "layout": "text"}


def parse_options(fmt, items):
    """Reader options from ``KEY=VALUE`` texts (the command line's ``--option``).

    ``cell=LX,LY``, ``shear_shift=S``, ``scale=S`` (numbers), ``pair_columns=A,B``,
    ``force_column=NAME``, ``layout="pos id force delta"``.

    Parameters
    ----------
    fmt : str
        A format of :data:`FORMATS`.
    items : iterable of str
        ``KEY=VALUE`` texts.

    Returns
    -------
    dict
        For :func:`read_frame`; a key the format does not take is refused there.
    """
    form = _format(fmt)
    out = {}
    for item in items:
        key, sep, value = str(item).partition("=")
        key = key.strip()
        if not sep or not key:
            raise InputError(f"{item!r} is not KEY=VALUE", "--option")
        _options(form, {key: None})
        kind = _OPTION_TYPES[key]
        try:
            if kind == "float":
                out[key] = float(value)
            elif kind == "floats":
                out[key] = tuple(float(v) for v in value.split(","))
            elif kind == "words":
                out[key] = tuple(v.strip() for v in value.split(","))
            else:
                out[key] = value.strip()
        except ValueError:
            raise InputError(f"{key} needs numbers, got {value!r}", "--option") from None
    return out


def list_frames(fmt, inputs, **options):
    """The frames of a format's inputs, in order.

    Parameters
    ----------
    fmt : str
        A name of :data:`FORMATS`.
    inputs : sequence of path or glob pattern
        The format's inputs (``Format.inputs``).
    **options
        The format's options (they may change what is a frame, e.g. LIGGGHTS ``layout``).

    Returns
    -------
    list of Frame
        ``(step, time, index, files)`` per frame.
    """
    form = _format(fmt)
    inputs = _inputs(form, inputs)
    return form.frames(inputs, _options(form, options))


def read_frame(fmt, inputs, frame=-1, step=None, **options):
    """Read one frame of contact data in a named format.

    Parameters
    ----------
    fmt : str
        One of :data:`FORMATS`: ``csv``, ``lammps``, ``liggghts``, ``mercurydpm``,
        ``pegs``, ``yade``, ``rigidlibrary``, ``snapshot``.
    inputs : sequence of path or glob pattern
        The format's inputs, in the order of ``FORMATS[fmt].inputs``.
    frame : int
        Which frame, 0-based over all frames of the inputs; -1 (the default) the last.
    step : int, optional
        Pick the frame by its step instead (see :data:`Frame`); refused together with a
        ``frame`` other than the default, and when no frame or several have that step.
    **options
        ``csv``: ``cell=(Lx, Ly)``, ``shear_shift``. ``lammps``: ``pair_columns=(a, b)``,
        ``force_column``. ``liggghts``: ``layout`` (keywords of the compute, default
        ``("pos", "id", "force")``). ``pegs``: ``scale`` (length per pixel, default 1).

    Returns
    -------
    ContactNetwork
        ``meta["step"]``, ``meta["time"]`` (None where the format has none) and
        ``meta["frame"]`` (the 0-based frame number) are set.

    Raises
    ------
    InputError
        An unknown format or option, the wrong number of inputs, a frame or step that is
        not there, or a malformed file (one sentence naming it).
    """
    form = _format(fmt)
    inputs = _inputs(form, inputs)
    options = _options(form, options)
    frames = form.frames(inputs, options)
    fr = _pick(frames, frame, step, inputs[0])
    return _read(form, fr, options)


def iter_frames(fmt, inputs, **options):
    """Every frame of the inputs, in order, listing them once.

    Parameters
    ----------
    fmt : str
        A format of :data:`FORMATS`.
    inputs : sequence of path or glob pattern
        The format's inputs (:func:`read_frame`).
    **options
        The format's reader options (:func:`read_frame`).

    Yields
    ------
    (Frame, ContactNetwork)
        As :func:`read_frame` gives them; a series of many files is read in time linear
        in its length.
    """
    form = _format(fmt)
    inputs = _inputs(form, inputs)
    options = _options(form, options)
    for fr in form.frames(inputs, options):
        yield fr, _read(form, fr, options)


def _read(form, fr, options):
    net = form.read(fr, options)
    meta = dict(getattr(net, "meta", {}) or {})
    meta.update(step=fr.step, time=fr.time, frame=fr.index)
    net.meta = meta
    return net


# -- csv, rigidlibrary, snapshot: one frame per file -------------------------------------

def _csv_frames(inputs, options):
    parts = _expand(inputs[0])
    conts = _expand(inputs[1])
    _paired([parts, conts], ["particle files", "contact files"], inputs)
    return [Frame(_name_step(p, k) if len(parts) > 1 else _name_step(p, 0), None, k,
                  ((p, 0), (c, 0))) for k, (p, c) in enumerate(zip(parts, conts))]


def _csv_read(fr, options):
    (p, _), (c, _) = fr.files
    return read_csv_network(p, c, cell=options.get("cell"),
                            shear_shift=options.get("shear_shift", 0.0))


def _folder_frames(inputs, options):
    return [Frame(_name_step(p, k), None, k, ((p, 0),))
            for k, p in enumerate(_expand(inputs[0]))]


def _snapshot_frames(inputs, options):
    from ..rundir import read_snapshot_arrays

    out = []
    for k, p in enumerate(_expand(inputs[0])):
        a = read_snapshot_arrays(p)
        step = int(a["step"]) if "step" in a else _name_step(p, k)
        time = float(a["time"]) if "time" in a else None
        out.append(Frame(step, time, k, ((p, 0),)))
    return out


# -- LAMMPS and LIGGGHTS text dumps -----------------------------------------------------

_CACHE = {}


def _dump(path, rows_item):
    """``(items, frames)`` of a dump (see ``readers._lammps_frames``), parsed once per
    version of the file: a series reads every frame of a multi-frame dump."""
    path = Path(path)
    try:
        st = path.stat()
        key = (str(path.resolve()), rows_item, st.st_size, st.st_mtime_ns)
    except OSError:
        key = None
    if key is not None and key in _CACHE:
        return _CACHE[key]
    got = _lammps_frames(path, rows_item)
    if key is not None:
        if len(_CACHE) >= 4:
            _CACHE.pop(next(iter(_CACHE)))
        _CACHE[key] = got
    return got


def _dump_frames(inputs, options):
    """Frames of an atoms dump and a pairs dump (each one file or a glob of files),
    paired in order: equal counts and equal timesteps (a timestep may repeat, as after
    ``reset_timestep``)."""
    atoms, pairs = [], []
    for pattern, item, into in ((inputs[0], "ATOMS", atoms), (inputs[1], "ENTRIES", pairs)):
        for path in _expand(pattern):
            _, frames = _dump(path, item)
            into += [(path, fr["index"], fr["timestep"], fr["time"]) for fr in frames]
    if len(atoms) != len(pairs):
        raise InputError(f"has {len(atoms)} frames but the pair dump {inputs[1]} has "
                         f"{len(pairs)}; each atoms frame needs its pairs frame", inputs[0])
    out = []
    for k, (a, p) in enumerate(zip(atoms, pairs)):
        if a[2] != p[2]:
            raise InputError(f"frame {k} of the pairs (file {p[0]}, timestep {p[2]}) does "
                             f"not match frame {k} of the atoms (file {a[0]}, timestep "
                             f"{a[2]})", p[0])
        out.append(Frame(a[2], a[3], k, ((a[0], a[1]), (p[0], p[1]))))
    return out


def _dump_cell(fr, path):
    """Bounds, periodic cell and Lees-Edwards shift of a frame's box.

    An orthogonal box goes through ``readers._box``. ``cell`` has 0 for a direction that
    is not periodic (None when neither is). A triclinic box (``xy xz yz``) is how
    LAMMPS writes a sheared cell: its lines are ``xlo_bound xhi_bound xy`` etc., with the
    bounds widened by the tilt (``xlo_bound = xlo + min(0, xy)``, ``xhi_bound = xhi +
    max(0, xy)`` in 2D); the image above the cell is moved by ``xy`` in x, which is the
    network's ``shear_shift``.
    """
    flags = fr["box_key"][len("BOX BOUNDS"):].split()
    shift = 0.0
    if flags[:3] == ["xy", "xz", "yz"]:
        try:
            rows = np.array([ln.split()[:3] for ln in fr["box"][:3]], dtype=np.float64)
        except ValueError:
            rows = np.zeros((0, 3))
        if rows.shape != (3, 3) or not np.all(np.isfinite(rows)):
            raise InputError(f"{_frame_name(fr)}: the triclinic BOX BOUNDS lines are not "
                             "three numbers 'lo hi tilt' each", path)
        xy, xz, yz = rows[:, 2]
        if xz != 0 or yz != 0:
            raise InputError(f"{_frame_name(fr)}: the box is tilted in z (xz {xz:g}, yz "
                             f"{yz:g}), which a 2D network cannot hold", path)
        bounds = rows[:2, :2].copy()
        bounds[0] -= [min(0.0, xy), max(0.0, xy)]
        if np.any(bounds[:, 1] <= bounds[:, 0]):
            raise InputError(f"{_frame_name(fr)}: the BOX BOUNDS give an empty box", path)
        flags, shift = flags[3:], float(xy)
    else:
        flags, bounds = _box(fr, path)
    periodic = np.array([len(flags) > q and flags[q] == "pp" for q in (0, 1)])
    cell = np.where(periodic, bounds[:, 1] - bounds[:, 0], 0.0) if periodic.any() else None
    return bounds, cell, (shift if periodic.all() else 0.0)


def _dump_atoms(path, k):
    """Ids, positions (projected on xy), radii, cell and shift of frame ``k`` of an atoms
    dump; the columns are those of ``readers.read_lammps_dump``."""
    items, frames = _dump(path, "ATOMS")
    fr = frames[k]
    bounds, cell, shift = _dump_cell(fr, path)
    coords = ("x", "y", "xu", "yu", "xs", "ys", "radius", "diameter")
    cols, tab = _lammps_rows(items, fr, path, integer=("id",), numeric=coords)
    if "id" not in cols:
        raise InputError(f"{_frame_name(fr)}: the ATOMS section has no 'id' column", path)
    pid, pos, rad = _atom_columns(cols, tab, bounds, shift, fr, path)
    _ids_to_index(pid, path)
    if cell is not None and not np.all(cell > 0):
        # periodic in one direction only (``pp fm``, say): a period in the other direction
        # far beyond the sample, so that no image in it is ever the nearest one; loops
        # that wrap around the periodic direction are then not contractible, as on the
        # cylinder the box is
        span = (np.ptp(pos, axis=0) if len(pos) else np.zeros(2)) + \
            4 * (rad.max() if len(rad) else 0.0)
        far = 3.0 * np.maximum(span, bounds[:, 1] - bounds[:, 0])
        cell = np.where(cell > 0, cell, far)
    return pid, pos, rad, cell, shift


#: The keywords of LIGGGHTS's ``compute pair/gran/local`` with their number of columns, in
#: the order the compute writes them, whatever the order of the keywords in the input
#: script (``history`` has as many columns as the pair style keeps; give it as
#: ``"history:N"``). ``heatFlux`` is always the last column.
LIGGGHTS_KEYWORDS = (("pos", 6), ("vel", 6), ("id", 3), ("force", 3), ("force_normal", 3),
                     ("force_tangential", 3), ("torque", 3), ("history", None),
                     ("contactArea", 1), ("delta", 1), ("heatFlux", 1))
_DEFAULT_LAYOUT = ("pos", "id", "force")


def _liggghts_columns(layout, source):
    """Column offsets (0-based) of each keyword of ``layout`` in a pair/gran/local row."""
    if isinstance(layout, str):
        layout = layout.replace(",", " ").split()
    want = {}
    for word in layout:
        name, _, count = str(word).partition(":")
        want[name] = count
    known = dict(LIGGGHTS_KEYWORDS)
    bad = [w for w in want if w not in known]
    if bad:
        raise InputError(f"{bad[0]!r} is not a keyword of compute pair/gran/local (they are "
                         f"{', '.join(known)})", source)
    if "id" not in want:
        raise InputError("the layout must include 'id': without the particle ids the rows "
                         "name no contact", source)
    offsets, n = {}, 0
    for name, width in LIGGGHTS_KEYWORDS:
        if name not in want:
            continue
        if width is None:
            if not want[name].isdigit():
                raise InputError("give the history columns as 'history:N'", source)
            width = int(want[name])
        offsets[name] = (n, width)
        n += width
    return offsets, n


def _lammps_read(fr, options):
    return _dump_read(fr, options, "lammps")


def _liggghts_read(fr, options):
    return _dump_read(fr, options, "liggghts")


def _dump_read(fr, options, kind):
    (apath, ak), (ppath, pk) = fr.files
    pid, pos, rad, cell, shift = _dump_atoms(apath, ak)
    items, frames = _dump(ppath, "ENTRIES")
    pfr = frames[pk]
    columns = pfr["key"].split()[1:]
    extra = {}
    if kind == "lammps":
        names = list(options.get("pair_columns") or [c for c in columns if c != "index"][:2])
        force = options.get("force_column")
        if len(names) != 2 or any(c not in columns for c in names):
            raise InputError(f"the local dump has no atom-id columns {names} (columns: "
                             f"{' '.join(columns)})", ppath)
        if force is not None and force not in columns:
            raise InputError(f"the local dump has no column {force!r}", ppath)
        _, tab = _lammps_rows(items, pfr, ppath, integer=names,
                              numeric=[force] if force else [])
        ci, cj = (tab[c].to_numpy(dtype=np.int64) if len(tab) else np.zeros(0, np.int64)
                  for c in names)
        fl = [tab[force].to_numpy(dtype=np.float64) if len(tab) else np.zeros(0)] \
            if force else []
    else:
        offsets, width = _liggghts_columns(options.get("layout", _DEFAULT_LAYOUT), ppath)
        if len(columns) < width:
            raise InputError(f"{_frame_name(pfr)}: the rows have {len(columns)} columns but "
                             f"the layout {options.get('layout', _DEFAULT_LAYOUT)} of compute "
                             f"pair/gran/local needs {width} (give the compute's keywords "
                             "as layout=...)", ppath)
        # columns after the layout's are those of later keywords (delta, contactArea,
        # heatFlux ...), which LIGGGHTS always writes after force: they are not needed
        o = offsets["id"][0]
        id_cols = [columns[o], columns[o + 1]]
        flag_col = columns[o + 2]
        fkey = next((k for k in ("force", "force_normal") if k in offsets), None)
        fcols = [columns[offsets[fkey][0] + q] for q in (0, 1)] if fkey else []
        _, tab = _lammps_rows(items, pfr, ppath, integer=id_cols + [flag_col],
                              numeric=fcols)
        if len(tab):
            ci, cj = (tab[c].to_numpy(dtype=np.int64) for c in id_cols)
            flag = tab[flag_col].to_numpy(dtype=np.int64)
        else:
            ci = cj = flag = np.zeros(0, np.int64)
        bad = np.flatnonzero((flag != 0) & (flag != 1))
        if len(bad):
            raise InputError(f"{_frame_name(pfr)}: data row {bad[0] + 1} has periodic flag "
                             f"{flag[bad[0]]}; compute pair/gran/local writes 0 or 1", ppath)
        if cell is None and flag.any():
            raise InputError(f"{_frame_name(pfr)}: data row {np.flatnonzero(flag)[0] + 1} "
                             f"is a contact across a periodic boundary, but the box of "
                             f"{apath} is not periodic in x and y", ppath)
        fl = [tab[c].to_numpy(dtype=np.float64) for c in fcols] if fkey and len(tab) else \
            ([np.zeros(0), np.zeros(0)] if fkey else [])
    pairs, forces, n_wall, n_merged = _merge_contacts(ci, cj, pid, apath, ppath, fl)
    net = ContactNetwork(pos, rad, pairs, ids=pid, cell=cell, shear_shift=shift,
                         source=str(apath))
    if kind == "lammps" and forces:
        extra = {"normal_force": forces[0]}
    elif kind == "liggghts" and forces:
        # the compute's force is the force on i (of j on i); in the plane of the network
        f = np.column_stack(forces)
        n = net.branch_vectors / np.maximum(
            np.hypot(net.branch_vectors[:, 0], net.branch_vectors[:, 1]), 1e-300)[:, None]
        t = np.column_stack([-n[:, 1], n[:, 0]])
        extra = {"normal_force": -np.einsum("ij,ij->i", f, n),
                 "shear_force": np.einsum("ij,ij->i", f, t)}
    if extra:
        net = ContactNetwork(pos, rad, pairs, ids=pid, cell=cell, shear_shift=shift,
                             source=str(apath), **extra)
    return _finish(net, n_wall, n_merged)


# -- MercuryDPM --------------------------------------------------------------------------

def _text_lines(path, what):
    path = check_text(path, what)
    return path, path.read_text(encoding="utf-8").split("\n")


def _floats(tokens, path, no, what):
    try:
        vals = np.array(tokens, dtype=np.float64)
    except ValueError:
        raise InputError(f"line {no}: {what} is not all numbers", path) from None
    if not np.all(np.isfinite(vals)):
        raise InputError(f"line {no}: {what} has a value that is not finite", path)
    return vals


def _exact_int(token, path, no, what):
    m = re.fullmatch(r"[+-]?\d+(?:\.0*)?", token)
    if m is None:
        raise InputError(f"line {no}: {what} is {token!r}, not an integer", path)
    return int(float(token)) if "." in token else int(token)


def _mercury_data(path):
    """Frames of a MercuryDPM ``.data`` file: ``[(t, line, rows (N, k))]``.

    2D: header ``N t xmin ymin xmax ymax``, rows ``x y vx vy r theta omega_z info``;
    3D: header ``N t xmin ymin zmin xmax ymax zmax``, rows ``x y z vx vy vz r alpha beta
    gamma wx wy wz info`` (projected on xy).
    """
    path, lines = _text_lines(path, "MercuryDPM .data file")
    frames, k, dim = [], 0, None
    while k < len(lines):
        if not lines[k].strip():
            k += 1
            continue
        head = lines[k].split()
        if len(head) not in (6, 8):
            raise InputError(f"line {k + 1} should be a frame header 'N t xmin ymin xmax "
                             f"ymax' (2D) or with z (3D), but has {len(head)} fields", path)
        d = 2 if len(head) == 6 else 3
        if dim is None:
            dim = d
        elif d != dim:
            raise InputError(f"line {k + 1}: a {d}D frame header in a {dim}D file", path)
        n = _exact_int(head[0], path, k + 1, "the particle count N")
        if n < 0:
            raise InputError(f"line {k + 1}: the particle count is negative", path)
        t = float(_floats(head[1:2], path, k + 1, "the time")[0])
        width = 8 if dim == 2 else 14
        body = lines[k + 1:k + 1 + n]
        if len(body) < n or any(len(b.split()) != width for b in body):
            bad = next((q for q, b in enumerate(body) if len(b.split()) != width), len(body))
            where = "the file ends" if bad >= len(body) else \
                f"line {k + 2 + bad} has {len(body[bad].split())} fields, not {width}"
            raise InputError(f"the frame at line {k + 1} (t = {t:g}) announces {n} particles "
                             f"but {where}", path)
        rows = _floats(" ".join(body).split(), path, k + 2, "a particle row").reshape(n, width) \
            if n else np.zeros((0, width))
        frames.append((t, k + 1, rows))
        k += 1 + n
    if not frames:
        raise InputError("holds no frame", path)
    return frames, dim


def _mercury_fstat(path):
    """Frames of a MercuryDPM ``.fstat`` file: ``[(t, line, rows (K, 16), first row line)]``.

    Per frame 3 header lines starting with ``#`` (``# t ...``, the domain, the radii),
    then rows ``t i j cx cy cz delta deltat fn ft nx ny nz tx ty tz``.
    """
    path, lines = _text_lines(path, "MercuryDPM .fstat file")
    frames, k = [], 0
    while k < len(lines):
        if not lines[k].strip():
            k += 1
            continue
        if not lines[k].startswith("#"):
            raise InputError(f"line {k + 1} should begin a frame with its 3 '#' header "
                             "lines", path)
        head = lines[k:k + 3]
        if len(head) < 3 or not all(h.startswith("#") for h in head):
            raise InputError(f"the frame at line {k + 1} has fewer than 3 '#' header lines",
                             path)
        tok = head[0][1:].split()
        if not tok:
            raise InputError(f"line {k + 1}: the frame header names no time", path)
        t = float(_floats(tok[:1], path, k + 1, "the time")[0])
        q = k + 3
        while q < len(lines) and lines[q].strip() and not lines[q].startswith("#"):
            q += 1
        body = lines[k + 3:q]
        for r, b in enumerate(body):
            if len(b.split()) != 16:
                raise InputError(f"line {k + 4 + r} has {len(b.split())} fields; an .fstat "
                                 "row has 16 (t i j cx cy cz delta deltat fn ft nx ny nz "
                                 "tx ty tz)", path)
        rows = _floats(" ".join(body).split(), path, k + 4, "a contact row").reshape(-1, 16) \
            if body else np.zeros((0, 16))
        ij = rows[:, 1:3]
        if rows.size and not np.all(ij == np.round(ij)):
            r = int(np.flatnonzero((ij != np.round(ij)).any(axis=1))[0])
            raise InputError(f"line {k + 4 + r}: the particle indices i, j are not "
                             "integers", path)
        frames.append((t, k + 1, rows, k + 4))
        k = q
    if not frames:
        raise InputError("holds no frame", path)
    return frames


def _same_time(a, b):
    return abs(a - b) <= 1e-9 * max(1.0, abs(a), abs(b))


def _mercury_frames(inputs, options):
    data = _one_file(_expand(inputs[0]), inputs[0])
    fstat = _one_file(_expand(inputs[1]), inputs[1])
    dframes, _ = _mercury_data(data)
    out = []
    for k, (t, line, _, _) in enumerate(_mercury_fstat(fstat)):
        match = [q for q, d in enumerate(dframes) if _same_time(d[0], t)]
        if not match:
            raise InputError(f"the frame at line {line} has t = {t:g}, which is the time of "
                             f"no frame of {data}", fstat)
        out.append(Frame(k, t, k, ((data, match[0]), (fstat, k))))
    return out


def _mercury_read(fr, options):
    (data, dk), (fstat, fk) = fr.files
    dframes, dim = _mercury_data(data)
    prow = dframes[dk][2]
    _, _, crow, first = _mercury_fstat(fstat)[fk]
    pos = prow[:, :2]
    rad = prow[:, 4 if dim == 2 else 6]
    n = len(pos)
    # i, j are the 0-based order of the particles in the .data frame of the same time;
    # j < 0 is wall -(j+1), i.e. a negative id, the readers' wall convention
    pid = np.arange(n, dtype=np.int64)
    ci = crow[:, 1].astype(np.int64)
    cj = crow[:, 2].astype(np.int64)
    fn, ft = crow[:, 8], crow[:, 9]
    tan = crow[:, 13:15]
    pairs, (fn, ft, tx, ty), n_wall, n_merged = _merge_contacts(
        ci, cj, pid, data, fstat, [fn, ft, tan[:, 0], tan[:, 1]],
        rows=np.arange(len(crow)) + first)
    net = ContactNetwork(pos, rad, pairs, source=str(data))
    # The .fstat normal of row (i, j) points from j to i (checked on the positions) and
    # fn > 0 pushes i away from j: the force on i is fn n + ft t. The snapshot convention
    # takes the tangential part along t' = (-n'_y, n'_x), n' from i to j.
    b = net.branch_vectors
    nprime = b / np.maximum(np.hypot(b[:, 0], b[:, 1]), 1e-300)[:, None]
    tprime = np.column_stack([-nprime[:, 1], nprime[:, 0]])
    fs = ft * (tx * tprime[:, 0] + ty * tprime[:, 1])
    net = ContactNetwork(pos, rad, pairs, normal_force=fn, shear_force=fs, source=str(data))
    return _finish(net, n_wall, n_merged)


# -- step-indexed tables: PeGS2 / RigidLibrary and YADE ----------------------------------

_PEGS_P = ("frame", "id", "x", "y", "radius", "edge")
_PEGS_C = ("frame", "i", "j", "shear_force", "normal_force")


def _indexed_tables(fmt, inputs):
    """The particles and contacts tables of a step-indexed format, converted."""
    if fmt == "pegs":
        pf = read_table(inputs[0], what="PeGS2 particle_positions file", header=False,
                        names=_PEGS_P, required=_PEGS_P[:5], integer=("frame", "id"),
                        numeric=("x", "y", "radius"))
        cf = read_table(inputs[1], what="PeGS2 Adjacency_list file", header=False,
                        names=_PEGS_C, required=_PEGS_C, integer=("frame", "i", "j"),
                        numeric=("shear_force", "normal_force"), min_rows=0)
        return pf, cf
    pf = read_table(inputs[0], what="YADE particles table",
                    required=("iter", "id", "x", "y", "radius"), integer=("iter", "id"),
                    numeric=("x", "y", "radius"))
    cf = read_table(inputs[1], what="YADE contacts table",
                    required=("iter", "id1", "id2", "fn", "fs"), integer=("iter", "id1", "id2"),
                    numeric=("fn", "fs"), min_rows=0)
    pf = pf.rename(columns={"iter": "frame"})
    cf = cf.rename(columns={"iter": "frame", "id1": "i", "id2": "j", "fn": "normal_force",
                            "fs": "shear_force"})
    return pf, cf


def _indexed_frames(fmt, inputs):
    paths = [_one_file(_expand(p), p) for p in inputs]
    pf, cf = _indexed_tables(fmt, paths)
    steps = np.unique(pf["frame"].to_numpy(dtype=np.int64))
    extra = np.setdiff1d(np.unique(cf["frame"].to_numpy(dtype=np.int64)), steps)
    if len(extra):
        raise InputError(f"has contacts of frame {extra[0]}, which has no particles in "
                         f"{paths[0]}", paths[1])
    return [Frame(int(s), None, k, ((paths[0], int(s)), (paths[1], int(s))))
            for k, s in enumerate(steps)]


def _indexed_read(fmt, fr, options):
    (ppath, s), (cpath, _) = fr.files
    pf, cf = _indexed_tables(fmt, [ppath, cpath])
    pf = pf[pf["frame"].to_numpy() == s]
    crow = np.flatnonzero(cf["frame"].to_numpy() == s)
    cf = cf.iloc[crow]
    pid = pf["id"].to_numpy(dtype=np.int64)
    pos = pf[["x", "y"]].to_numpy(dtype=np.float64)
    rad = pf["radius"].to_numpy(dtype=np.float64)
    if len(rad) and rad.min() <= 0:
        k = int(np.argmin(rad))
        raise InputError(f"frame {s}: particle id {pid[k]} has radius {rad[k]:g}; radii "
                         "must be > 0", ppath)
    if fmt == "pegs":
        scale = float(options.get("scale", 1.0))
        if not np.isfinite(scale) or scale <= 0:
            raise InputError(f"scale must be a positive length per pixel, got {scale}",
                             "scale")
        # image rows grow downwards; y = -row (times the scale) turns the image into the
        # usual x right, y up frame (a mirror image: counts, sides and areas of the loops
        # are unchanged, and the picture is the one seen on the photograph)
        pos = np.column_stack([pos[:, 0], -pos[:, 1]]) * scale
        rad = rad * scale
    ci = cf["i"].to_numpy(dtype=np.int64)
    cj = cf["j"].to_numpy(dtype=np.int64)
    fn = cf["normal_force"].to_numpy(dtype=np.float64)
    fs = cf["shear_force"].to_numpy(dtype=np.float64)
    # data rows of the file (1-based, header not counted), for the messages
    rows = crow + 1
    pairs, (fn, fs), n_wall, n_merged = _merge_contacts(ci, cj, pid, ppath, cpath, [fn, fs],
                                                        rows=rows)
    net = ContactNetwork(pos, rad, pairs, ids=pid, normal_force=fn, shear_force=fs,
                         source=str(ppath))
    return _finish(net, n_wall, n_merged)


# -- the registry ------------------------------------------------------------------------

def _register(*formats):
    return {f.name: f for f in formats}


#: The formats by name, in the order the command line lists them.
FORMATS = _register(
    Format("csv", ("particles CSV (id,x,y,radius)",
                   "contacts CSV (i,j[,normal_force,shear_force])"),
           ("cell", "shear_shift"), "mesoloop's CSV pair; one frame per pair of files",
           _csv_frames, _csv_read),
    Format("lammps", ("LAMMPS dump custom of atoms", "LAMMPS dump local of pairs"),
           ("pair_columns", "force_column"),
           "LAMMPS text dumps: atoms (id, x y, radius) and compute property/local patom1 "
           "patom2 [+ pair/local]", _dump_frames, _lammps_read),
    Format("liggghts", ("LIGGGHTS dump custom of atoms",
                        "LIGGGHTS dump local of compute pair/gran/local"),
           ("layout",), "LIGGGHTS dumps: atoms and compute pair/gran/local pos id force",
           _dump_frames, _liggghts_read),
    Format("mercurydpm", ("MercuryDPM .data file", "MercuryDPM .fstat file"), (),
           "MercuryDPM .data (positions) + .fstat (contacts), frames matched by time",
           _mercury_frames, _mercury_read),
    Format("pegs", ("PeGS2 particle_positions.txt", "PeGS2 Adjacency_list.txt"), ("scale",),
           "PeGS2 / RigidLibrary step-indexed positions and adjacency lists",
           lambda inputs, options: _indexed_frames("pegs", inputs),
           lambda fr, options: _indexed_read("pegs", fr, options)),
    Format("yade", ("yade_particles.csv (iter,id,x,y,radius)",
                    "yade_contacts.csv (iter,id1,id2,fn,fs)"), (),
           "what docs/yade_export.py writes from a YADE simulation",
           lambda inputs, options: _indexed_frames("yade", inputs),
           lambda fr, options: _indexed_read("yade", fr, options)),
    Format("rigidlibrary", ("RigidLibrary data folder",), (),
           "RigidLibrary's experiment or simulation folder", _folder_frames,
           lambda fr, options: read_rigidlibrary(fr.files[0][0])),
    Format("snapshot", ("mesoloop snapshot .npz",), (), "mesoloop's snapshot files",
           _snapshot_frames, lambda fr, options: read_snapshot(fr.files[0][0])),
)

"""The readers of contact data: one registry of formats, one parser per format.

Every format is named by one word and read by one call::

    net = read_frame("liggghts", ["post/compress*.liggghts", "post/pair*.txt"], step=4000)
    frames = list_frames("mercurydpm", ["run.data", "run.fstat"])

``inputs`` are the format's files in the order of :data:`FORMATS` (``Format.inputs``);
each may be a glob pattern (``*``, ``?``, ``[``), whose matches are taken in natural order
(``pair500.txt`` before ``pair1000.txt``), so that a series written one file per frame is
one input. Formats whose files hold many frames (LAMMPS and LIGGGHTS dumps, MercuryDPM,
PeGS2 and YADE step-indexed tables) give one frame per frame of the files.

================  ==============================================  ===============================
format            inputs                                          frames
================  ==============================================  ===============================
``csv``           particles CSV, contacts CSV                     one per file (pair)
``lammps``        ``dump custom`` atoms, ``dump local`` pairs     every dump frame
``liggghts``      atoms dump, ``dump local`` of                   every dump frame
                  ``compute pair/gran/local``
``mercurydpm``    ``.data``, ``.fstat``                           every ``.fstat`` frame
``pegs``          ``particle_positions.txt``,                     every ``frame`` value
                  ``Adjacency_list.txt`` (or their folder);
                  or ``*_contacts.mat`` of ``contactDetect``      one per file
``yade``          ``yade_particles.csv``, ``yade_contacts.csv``   every ``iter`` value
                  (or their folder; docs/yade_export.py)
``rigidlibrary``  a RigidLibrary data folder                      every ``PosVel*.dat`` of a
                                                                  simulation, every ``frame``
                                                                  of an experiment
``snapshot``      a mesoloop snapshot ``.npz``                    one per file
================  ==============================================  ===============================

Every reader returns a validated :class:`~mesoloop.network.core.ContactNetwork` whose
``meta`` holds the frame's ``step`` (and ``time`` where the format has one), and raises
:class:`~mesoloop.errors.InputError` naming the file and what is wrong. Conventions of the
networks: x right, y up, the producer's length unit; ``normal_force`` compression positive;
``shear_force`` the force of j on i along ``t = (-n_y, n_x)``, ``n`` the unit branch from i to
j (the snapshot schema's convention); contacts to walls are counted in
``n_wall_contacts`` and left out.

The one-format readers (:func:`read_csv_network`, :func:`read_lammps_dump`,
:func:`read_rigidlibrary`, :func:`read_snapshot`) are the registry's parsers called
directly; :func:`read_network` is the keyword form of the same (the command line's older
options). Errors name the Python parameter where an argument is wrong (``fmt=``,
``options=``, ``particles=``); the command line shows its own flag instead.
"""

import re
from collections import namedtuple
from dataclasses import dataclass
from glob import glob, has_magic
from pathlib import Path

import numpy as np

from .._tables import check_text, key_float, parse_table, read_key_values, read_table
from ..errors import InputError
from ..rundir import read_snapshot_arrays
from .core import ContactNetwork

__all__ = [
    "FORMATS",
    "LIGGGHTS_KEYWORDS",
    "Format",
    "Frame",
    "format_names",
    "iter_frames",
    "list_frames",
    "parse_options",
    "read_csv_network",
    "read_frame",
    "read_lammps_dump",
    "read_network",
    "read_pegs_contacts",
    "read_rigidlibrary",
    "read_snapshot",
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
    frames : callable
        ``frames(inputs, options)``: the list of :data:`Frame` of the inputs.
    read : callable
        ``read(frame, options)``: the network of one of those frames (the format's one
        parser).
    choose : bool
        Whether a reader given several frames and no ``frame`` or ``step`` refuses to
        pick one itself (a folder of frames is read as a series, or one frame on request).
    """

    name: str
    inputs: tuple
    options: tuple
    doc: str
    frames: object = None
    read: object = None
    choose: bool = False


# -- shared helpers -----------------------------------------------------------------------

def _ids_to_index(ids, source):
    """Sorted lookup from arbitrary integer ids to indices; duplicate ids rejected."""
    order = np.argsort(ids, kind="stable")
    sid = ids[order]
    dup = np.flatnonzero(sid[1:] == sid[:-1])
    if len(dup):
        raise InputError(f"particle id {sid[dup[0]]} appears more than once", source)
    return sid, order


def _merge_contacts(i_ids, j_ids, pid, source, contacts_source, forces=(), rows=None):
    """Map contact ids to indices, drop wall contacts, merge the two directions.

    Returns ``(pairs (M, 2) index, [force arrays], n_wall, n_merged)``. A contact to a
    negative id is a wall contact; to any other id that is not a particle, an error.
    ``rows`` gives each contact's data row in its file (default 1, 2, ...), for the
    messages, where the contacts are a selection of the file's rows (one frame).
    """
    sid, order = _ids_to_index(pid, source)
    row = (lambda k: k + 1) if rows is None else (lambda k: int(rows[k]))

    def lookup(q):
        k = np.searchsorted(sid, q)
        k = np.minimum(k, len(sid) - 1)
        found = sid[k] == q
        return order[k], found

    ii, fi = lookup(i_ids)
    jj, fj = lookup(j_ids)
    bad = ((~fi) & (i_ids >= 0)) | ((~fj) & (j_ids >= 0))
    if bad.any():
        k = int(np.flatnonzero(bad)[0])
        q = i_ids[k] if not fi[k] else j_ids[k]
        raise InputError(f"contact in data row {row(k)} refers to particle id {q}, which is "
                         f"not among the particles of {source} (walls must have negative "
                         "ids)", contacts_source)
    unknown = ~(fi & fj)  # only negative ids are left: walls
    wall = unknown
    keep = ~unknown
    ii, jj = ii[keep], jj[keep]
    forces = [f[keep] for f in forces]
    selfc = np.flatnonzero(ii == jj)
    if len(selfc):
        k = int(np.flatnonzero(keep)[selfc[0]])
        raise InputError(f"contact in data row {row(k)}: particle {i_ids[k]} is in contact "
                         "with itself", contacts_source)
    lo = np.minimum(ii, jj)
    hi = np.maximum(ii, jj)
    key = lo * len(pid) + hi
    _, first = np.unique(key, return_index=True)
    first.sort()
    pairs = np.column_stack([ii[first], jj[first]])
    return pairs, [f[first] for f in forces], int(wall.sum()), int(len(ii) - len(first))


def _finish(net, n_wall, n_merged):
    """Record what the reader left out or merged on the network it returns."""
    net.n_wall_contacts = n_wall
    net.n_merged_contacts = n_merged
    return net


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
                         f"{', '.join(FORMATS)}", "fmt=") from None


def _inputs(form, inputs):
    if isinstance(inputs, (str, Path)):
        inputs = [inputs]
    inputs = [str(p) for p in inputs]
    if form.name in ("pegs", "yade") and len(inputs) == 1 and Path(inputs[0]).is_dir():
        names = (("particle_positions.txt", "Adjacency_list.txt") if form.name == "pegs"
                 else ("yade_particles.csv", "yade_contacts.csv"))
        inputs = [str(Path(inputs[0]) / n) for n in names]
    if form.name == "pegs" and len(inputs) == 1 and _is_mat(inputs[0]):
        return inputs  # contactDetect's *_contacts.mat files: one frame per file
    if len(inputs) != len(form.inputs):
        raise InputError(f"format {form.name!r} takes {len(form.inputs)} input(s) "
                         f"({'; '.join(form.inputs)}), got {len(inputs)}", "inputs=")
    return inputs


def _is_mat(pattern):
    return str(pattern).lower().endswith(".mat")


def _options(form, options):
    unknown = sorted(set(options) - set(form.options))
    if unknown:
        allowed = ", ".join(form.options) or "none"
        raise InputError(f"format {form.name!r} has no option {unknown[0]!r} (its options: "
                         f"{allowed})", "options=")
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

def _pick(form, frames, frame, step, source):
    """The frame asked for: by ``step``, else by ``frame`` (None: the last, except for a
    format whose frames must be chosen, ``Format.choose``, where several are an error)."""
    if frame is not None and step is not None and frame != -1:
        raise InputError("give a frame or a step, not both", "step=")
    if not frames:
        raise InputError("holds no frame", source)
    if frame is None and step is None and form.choose and len(frames) > 1:
        raise InputError(f"holds {len(frames)} frames (steps {frames[0].step} to "
                         f"{frames[-1].step}); choose one with frame= (0 to "
                         f"{len(frames) - 1}) or step=, or analyse them all as a series "
                         f"(mesoloop analyse --format {form.name})", source)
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
            raise InputError(f"{item!r} is not KEY=VALUE", "items=")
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
            raise InputError(f"{key} needs numbers, got {value!r}", "items=") from None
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
    frame : int or None
        Which frame, 0-based over all frames of the inputs; -1 (the default) the last.
        None is the last too, but for a format whose frames must be chosen
        (``rigidlibrary``: a folder of frames), where several frames are an error.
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
    fr = _pick(form, frames, frame, step, inputs[0])
    return _read(form, fr, options)


def iter_frames(fmt, inputs, *, frames=None, **options):
    """Every frame of the inputs, in order, listing them once.

    Parameters
    ----------
    fmt : str
        A format of :data:`FORMATS`.
    inputs : sequence of path or glob pattern
        The format's inputs (:func:`read_frame`).
    frames : sequence of Frame, optional
        The frames as :func:`list_frames` gave them for these inputs and options, where
        the caller has listed them already (listed here when None).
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
    for fr in form.frames(inputs, options) if frames is None else frames:
        yield fr, _read(form, fr, options)


def _read(form, fr, options):
    net = form.read(fr, options)
    meta = dict(getattr(net, "meta", {}) or {})
    meta.update(step=fr.step, time=fr.time, frame=fr.index)
    net.meta = meta
    return net


# -- CSV pair -----------------------------------------------------------------------------

def read_csv_network(particles, contacts, *, cell=None, shear_shift=0.0):
    """Read a network from a particles CSV and a contacts CSV.

    Parameters
    ----------
    particles : path
        CSV with header and columns ``id, x, y, radius`` (extra columns ignored; ids any
        distinct integers).
    contacts : path
        CSV with header and columns ``i, j`` (particle ids) and optionally
        ``normal_force, shear_force``. A contact may be given in both directions; a contact
        to a negative id is a wall contact and is left out.
    cell : (float, float), optional
        Periodic cell lengths.
    shear_shift : float
        Lees-Edwards offset of the periodic cell.

    Returns
    -------
    ContactNetwork
        With extra attributes ``n_wall_contacts`` and ``n_merged_contacts``.
    """
    pf = read_table(particles, what="table", required=("id", "x", "y", "radius"),
                     integer=("id",), numeric=("x", "y", "radius"))
    pid = pf["id"].to_numpy()
    pos = pf[["x", "y"]].to_numpy()
    rad = pf["radius"].to_numpy()
    if rad.min() <= 0:
        k = int(np.argmin(rad))
        raise InputError(f"particle id {pid[k]} has radius {rad[k]:g}; radii must be > 0",
                         particles)
    _ids_to_index(pid, particles)

    names = ["normal_force", "shear_force"]
    cf = read_table(contacts, what="table", required=("i", "j"), integer=("i", "j"),
                     numeric=names)
    ci = cf["i"].to_numpy()
    cj = cf["j"].to_numpy()
    names = [c for c in names if c in cf.columns]
    forces = [cf[c].to_numpy() for c in names]
    pairs, forces, n_wall, n_merged = _merge_contacts(ci, cj, pid, particles, contacts, forces)
    kw = dict(zip(names, forces))
    net = ContactNetwork(pos, rad, pairs, ids=pid, cell=cell, shear_shift=shear_shift,
                         source=str(particles), **kw)
    return _finish(net, n_wall, n_merged)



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


# -- LAMMPS text dumps --------------------------------------------------------------------

def _dump_value(items, k, key, path, kind):
    """The value line after ``ITEM: key`` at ``items[k - 1]``, parsed by ``kind``."""
    if k >= len(items) or items[k][1].startswith("ITEM:"):
        raise InputError(f"'ITEM: {key}' on line {items[k - 1][0]} is not followed by its "
                         "value", path)
    no, line = items[k]
    try:
        value = kind(line.strip())
    except ValueError:
        raise InputError(f"line {no}: the value of 'ITEM: {key}' is {line.strip()!r}, not "
                         f"{'an integer' if kind is int else 'a number'}", path) from None
    if kind is int and value < 0:
        raise InputError(f"line {no}: 'ITEM: {key}' is {value}, it cannot be negative", path)
    return value


def _frame_name(fr):
    return f"frame {fr['index'] + 1} (timestep {fr['timestep']})"


def _lammps_frames(path, rows_item):
    """Check the structure of every frame of a LAMMPS text dump and index its sections.

    Parameters
    ----------
    path : path
    rows_item : {"ATOMS", "ENTRIES"}
        The section that holds the rows (atom dump or local dump).

    Returns
    -------
    items : list of (int, str)
        The non-blank lines with their line numbers.
    frames : list of dict
        Per frame: ``index, timestep, time`` (or None), ``n`` (the count its
        ``NUMBER OF`` line gives), ``box_key, box`` (the ``BOX BOUNDS`` line and its value
        lines), ``key`` (the rows section's line) and ``rows`` (its slice of ``items``).

    Raises
    ------
    InputError
        One sentence for the first fault: not a text file (see
        :func:`mesoloop._tables.check_text`), a frame that does not begin with
        ``ITEM: TIMESTEP``, sections out of order or missing, a value that is not a number,
        or a rows section with fewer or more rows than its ``NUMBER OF`` line says (a dump
        cut at a line boundary).
    """
    path, items = _dump_items(path)
    frames, cur, k = [], None, 0
    pending_time = None  # an 'ITEM: TIME' before its frame's TIMESTEP, as LAMMPS writes it
    while k < len(items):
        no, line = items[k]
        if not line.startswith("ITEM:"):
            where = f" after the rows of {_frame_name(cur)}" if cur and "rows" in cur else ""
            count = f" (its 'NUMBER OF' line says {cur['n']})" if where else ""
            raise InputError(f"line {no} is not an 'ITEM:' line where one is expected"
                             f"{where}{count}", path)
        key = line[5:].strip()
        k += 1
        if key == "TIMESTEP":
            cur = {"index": len(frames), "timestep": _dump_value(items, k, key, path, int),
                   "time": pending_time, "line": no}
            if pending_time is not None:
                cur["seen"] = {"TIME"}
            pending_time = None
            frames.append(cur)
            k += 1
            continue
        if key == "TIME" and (cur is None or "rows" in cur):
            # dump_modify time yes: LAMMPS writes the time before the frame's TIMESTEP
            if pending_time is not None:
                raise InputError(f"line {no} is a second 'ITEM: TIME' before an 'ITEM: "
                                 "TIMESTEP'", path)
            pending_time = _dump_value(items, k, key, path, float)
            k += 1
            continue
        if key == "UNITS":  # dump_modify units yes: one line, before or in a frame
            _dump_value(items, k, key, path, str)
            k += 1
            continue
        if cur is None:
            raise InputError(f"the dump must begin with 'ITEM: TIMESTEP', but line {no} is "
                             f"'ITEM: {key}'", path)
        k = _frame_section(items, k, cur, (no, key), rows_item, path)
    if pending_time is not None:
        raise InputError("the dump ends with an 'ITEM: TIME' that no frame follows (the dump "
                         "looks cut off)", path)
    for fr in frames:
        for need, what in (("n", "'ITEM: NUMBER OF ...'"), ("box", "'ITEM: BOX BOUNDS'"),
                           ("rows", f"'ITEM: {rows_item}'")):
            if need not in fr:
                raise InputError(f"{_frame_name(fr)} has no {what} section (the dump looks "
                                 "cut off)", path)
    return items, frames


def _dump_items(path):
    """``(path, items)``: the non-blank lines of a LAMMPS text dump, with their numbers."""
    path = check_text(path, "LAMMPS text dump")
    text = path.read_text(encoding="utf-8")
    items = [(no, ln.rstrip("\r")) for no, ln in enumerate(text.split("\n"), 1)
             if ln.strip()]
    if not items[0][1].startswith("ITEM:"):
        raise InputError("is not a LAMMPS text dump (it must start with 'ITEM:')", path)
    return path, items


def _frame_section(items, k, cur, head_line, rows_item, path):
    """Index the section of frame ``cur`` whose ``ITEM:`` line ``(no, key)`` is just
    before ``items[k]``; returns the index of the line after the section."""
    no, key = head_line
    head = " ".join(key.split()[:3 if key.startswith("NUMBER OF") else 1])
    if head in cur.setdefault("seen", set()):
        # a frame whose 'ITEM: TIMESTEP' line is damaged would otherwise be read as
        # part of the frame before it
        raise InputError(f"{_frame_name(cur)} has a second 'ITEM: {head}' section on line "
                         f"{no} (is an 'ITEM: TIMESTEP' line missing or damaged?)", path)
    cur["seen"].add(head)
    other = "ENTRIES" if rows_item == "ATOMS" else "ATOMS"
    if key == "TIME":  # dump_modify time yes
        cur["time"] = _dump_value(items, k, key, path, float)
        return k + 1
    if key.startswith("NUMBER OF"):
        cur["n"] = _dump_value(items, k, key, path, int)
        cur["n_key"] = key
        return k + 1
    if key.startswith("BOX BOUNDS"):
        stop = k
        while stop < len(items) and stop - k < 3 and not items[stop][1].startswith("ITEM:"):
            stop += 1
        if stop - k < 2:
            raise InputError(f"{_frame_name(cur)}: 'ITEM: BOX BOUNDS' on line {no} is "
                             "not followed by its bounds", path)
        cur["box_key"], cur["box"] = key, [ln for _, ln in items[k:stop]]
        return stop
    if key.split()[:1] == [rows_item]:
        return _rows_section(items, k, cur, (no, key), rows_item, path)
    if key.split()[:1] == [other]:
        kind = "an atom" if other == "ATOMS" else "a local"
        raise InputError(f"line {no} is 'ITEM: {key}': this is {kind} dump, where "
                         f"'ITEM: {rows_item}' is needed", path)
    # another section of a newer LAMMPS: its lines run to the next ITEM line
    while k < len(items) and not items[k][1].startswith("ITEM:"):
        k += 1
    return k


def _rows_section(items, k, cur, head_line, rows_item, path):
    """The rows of frame ``cur``: as many as its ``NUMBER OF`` line says, none of them an
    ``ITEM:`` line (a dump cut at a line boundary is caught here)."""
    no, key = head_line
    if "n" not in cur:
        raise InputError(f"{_frame_name(cur)}: 'ITEM: {rows_item}' on line {no} comes "
                         "before its 'ITEM: NUMBER OF ...' line", path)
    stop = k + cur["n"]
    for q in range(k, min(stop, len(items))):
        if items[q][1].startswith("ITEM:"):
            stop = q
            break
    got = min(stop, len(items)) - k
    if got < cur["n"]:
        end = "the file ends" if k + got >= len(items) else \
            f"line {items[k + got][0]} is an 'ITEM:' line"
        raise InputError(f"{_frame_name(cur)}: '{cur['n_key']}' is {cur['n']} but "
                         f"only {got} rows follow 'ITEM: {rows_item}' ({end}; the "
                         "dump looks cut off or damaged)", path)
    cur["key"], cur["rows"], cur["rows_line"] = key, (k, stop), no
    return stop


def _lammps_rows(items, fr, path, integer=(), numeric=()):
    """The rows section of frame ``fr`` as a DataFrame named by its ITEM line's columns."""
    columns = fr["key"].split()[1:]
    if len(set(columns)) != len(columns):
        raise InputError(f"{_frame_name(fr)}: the columns of line {fr['rows_line']} repeat a "
                         "name", path)
    a, b = fr["rows"]
    text = "\n".join(ln for _, ln in items[a:b]) + "\n"
    first = items[a][0] if b > a else 0
    try:
        table = parse_table(text, path, header=False, sep=None, names=columns,
                            integer=[c for c in integer if c in columns],
                            numeric=[c for c in numeric if c in columns])
    except InputError as exc:
        raise InputError(f"{_frame_name(fr)} (rows from line {first}): {exc.reason}",
                         path) from None
    if len(table) and table.shape[1] != len(columns):
        raise InputError(f"{_frame_name(fr)}: the rows have {table.shape[1]} fields but "
                         f"line {fr['rows_line']} names {len(columns)} columns", path)
    if len(table) and table.isna().to_numpy().any():
        r = int(np.flatnonzero(table.isna().to_numpy().any(axis=1))[0])
        raise InputError(f"{_frame_name(fr)}: line {items[a + r][0]} has fewer than "
                         f"{len(columns)} fields", path)
    return columns, table


def _box(fr, path):
    """``(flags, bounds (2, 2))`` of an orthogonal box (see :func:`_dump_cell`)."""
    flags = fr["box_key"][len("BOX BOUNDS"):].split()
    try:
        bounds = np.array([ln.split()[:2] for ln in fr["box"][:2]], dtype=np.float64)
    except ValueError:
        bounds = np.zeros((0, 2))
    if bounds.shape != (2, 2) or not np.all(np.isfinite(bounds)) or \
            np.any(bounds[:, 1] <= bounds[:, 0]):
        raise InputError(f"{_frame_name(fr)}: the BOX BOUNDS lines are not two finite "
                         "numbers 'lo hi' with lo < hi", path)
    return flags, bounds


def _atom_columns(cols, tab, bounds, shift, fr, path):
    """Ids, positions (x y, xu yu, or scaled xs ys) and radii of a dump's ATOMS section.

    ``bounds`` (2, 2) are the box's lo/hi in x and y and ``shift`` its xy tilt (scaled
    coordinates of a triclinic box map to x = lo + s_x L_x + s_y xy). Radii come from
    ``radius`` or ``diameter`` and must be positive.

    Returns
    -------
    pid : (N,) int64
    pos : (N, 2) float
    rad : (N,) float
    """
    for xs, ys, scaled in (("x", "y", False), ("xu", "yu", False), ("xs", "ys", True)):
        if xs in cols and ys in cols:
            pos = tab[[xs, ys]].to_numpy(dtype=np.float64).reshape(-1, 2)
            if scaled:
                span = bounds[:, 1] - bounds[:, 0]
                pos = np.column_stack([bounds[0, 0] + pos[:, 0] * span[0] + pos[:, 1] * shift,
                                       bounds[1, 0] + pos[:, 1] * span[1]])
            break
    else:
        raise InputError(f"{_frame_name(fr)}: the ATOMS section has no x y (or xu yu, xs ys) "
                         "columns", path)
    if "radius" in cols:
        rad = tab["radius"].to_numpy(dtype=np.float64)
    elif "diameter" in cols:
        rad = 0.5 * tab["diameter"].to_numpy(dtype=np.float64)
    else:
        raise InputError(f"{_frame_name(fr)}: the ATOMS section has no 'radius' or "
                         "'diameter' column", path)
    pid = tab["id"].to_numpy(dtype=np.int64) if len(tab) else np.zeros(0, np.int64)
    if len(pid) and rad.min() <= 0:
        k = int(np.argmin(rad))
        raise InputError(f"{_frame_name(fr)}: atom id {pid[k]} has radius {rad[k]:g}; radii "
                         "must be > 0", path)
    return pid, pos, rad


_CACHE = {}  # the last few dumps parsed, by content: see _dump


def _dump(path, rows_item):
    """``(items, frames)`` of a dump (see :func:`_lammps_frames`), parsed once per content
    of the file: a series reads every frame of a multi-frame dump, and the frames of the
    atoms and the pairs are listed before they are read."""
    import hashlib

    path = Path(path)
    try:
        # by content, not by size and time: a file rewritten within the clock's
        # resolution (a bit flipped, the same size) is parsed again
        key = (str(path.resolve()), rows_item, hashlib.blake2b(path.read_bytes()).digest())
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

    An orthogonal box goes through :func:`_box`. ``cell`` has 0 for a direction that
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
    dump; the columns are those of :func:`read_lammps_dump`."""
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
    return _dump_read(fr.files, options, "lammps")


def _liggghts_read(fr, options):
    return _dump_read(fr.files, options, "liggghts")


def _lammps_pairs(items, pfr, ppath, options, cell, apath):
    """Atom ids and forces of a ``compute property/local patom1 patom2`` frame."""
    columns = pfr["key"].split()[1:]
    names = list(options.get("pair_columns") or [c for c in columns if c != "index"][:2])
    force = options.get("force_column")
    if len(names) != 2 or any(c not in columns for c in names):
        raise InputError(f"the local dump has no atom-id columns {names} (columns: "
                         f"{' '.join(columns)})", ppath)
    if force is not None and force not in columns:
        raise InputError(f"the local dump has no column {force!r}", ppath)
    _, tab = _lammps_rows(items, pfr, ppath, integer=names, numeric=[force] if force else [])
    ci, cj = (tab[c].to_numpy(dtype=np.int64) if len(tab) else np.zeros(0, np.int64)
              for c in names)
    fl = [tab[force].to_numpy(dtype=np.float64) if len(tab) else np.zeros(0)] \
        if force else []
    return ci, cj, fl


def _liggghts_pairs(items, pfr, ppath, options, cell, apath):
    """Atom ids and force components of a ``compute pair/gran/local`` frame."""
    columns = pfr["key"].split()[1:]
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
    _, tab = _lammps_rows(items, pfr, ppath, integer=id_cols + [flag_col], numeric=fcols)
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
    return ci, cj, fl


def _dump_read(files, options, kind):
    """The network of frame ``ak`` of an atoms dump and frame ``pk`` of its pairs dump
    (``files = ((atoms, ak), (pairs, pk) or None)``): the one parser of both formats."""
    (apath, ak), at = files
    pid, pos, rad, cell, shift = _dump_atoms(apath, ak)
    if at is None:
        pairs, forces, n_wall, n_merged = np.zeros((0, 2), dtype=np.int64), [], 0, 0
    else:
        ppath, pk = at
        items, frames = _dump(ppath, "ENTRIES")
        read_pairs = _lammps_pairs if kind == "lammps" else _liggghts_pairs
        ci, cj, fl = read_pairs(items, frames[pk], ppath, options, cell, apath)
        pairs, forces, n_wall, n_merged = _merge_contacts(ci, cj, pid, apath, ppath, fl)
    extra = {}
    if kind == "lammps" and forces:
        extra = {"normal_force": forces[0]}
    elif kind == "liggghts" and forces:
        # the compute's force is the force on i (of j on i); in the plane of the network
        net = ContactNetwork(pos, rad, pairs, ids=pid, cell=cell, shear_shift=shift,
                             source=str(apath))
        f = np.column_stack(forces)
        n = net.branch_vectors / np.maximum(
            np.hypot(net.branch_vectors[:, 0], net.branch_vectors[:, 1]), 1e-300)[:, None]
        t = np.column_stack([-n[:, 1], n[:, 0]])
        extra = {"normal_force": -np.einsum("ij,ij->i", f, n),
                 "shear_force": np.einsum("ij,ij->i", f, t)}
    net = ContactNetwork(pos, rad, pairs, ids=pid, cell=cell, shear_shift=shift,
                         source=str(apath), **extra)
    return _finish(net, n_wall, n_merged)


def _nth_frame(frames, frame, path):
    try:
        return frames[frame]
    except (IndexError, TypeError):
        raise InputError(f"has {len(frames)} frames; frame {frame} does not exist",
                         path) from None


def read_lammps_dump(atoms, contacts=None, *, frame=-1, pair_columns=None,
                     force_column=None):
    """Read a LAMMPS text dump of atoms and, optionally, a local dump of contacts.

    Format ``lammps`` of :data:`FORMATS`, one frame of each file (the registry pairs the
    frames of several files instead).

    Parameters
    ----------
    atoms : path
        ``dump atom/custom`` text with columns ``id``, ``x y`` (or ``xu yu``, or scaled
        ``xs ys``) and ``radius`` (or ``diameter``). A box with ``pp`` in x and y is a
        periodic cell (``pp`` in one of them, a cylinder: a period far beyond the sample
        in the other); a triclinic box is a Lees-Edwards cell. Frames may carry ``ITEM:
        TIME`` (``dump_modify time yes``) and ``ITEM: UNITS`` (before or after the
        frame's ``ITEM: TIMESTEP``).
    contacts : path, optional
        ``dump local`` text of ``compute property/local patom1 patom2`` (optionally with
        ``compute pair/local`` columns). Without it the network has no contacts.
    frame : int
        Which frame (timestep) of each file to read; default the last. Both files' frames
        must have the same timestep.
    pair_columns : (str, str), optional
        Names of the two atom-id columns in the local dump; default the first two columns
        that are not ``index``.
    force_column : str, optional
        Local-dump column holding the normal force (e.g. ``c_pair[3]`` for ``force``).

    Returns
    -------
    ContactNetwork
        With ``meta`` holding the frame's ``timestep`` and, where given, ``time``.

    Notes
    -----
    Every frame of both files is checked (a dump cut off in its last frame is refused,
    naming the frame and the counts); ids are read as exact integers, so an id written as
    a float (``1.23457e+06``, as ``%g`` prints it) is refused rather than guessed.
    """
    fr = _nth_frame(_dump(atoms, "ATOMS")[1], frame, atoms)
    at = None
    if contacts is not None:
        cfr = _nth_frame(_dump(contacts, "ENTRIES")[1], frame, contacts)
        if cfr["timestep"] != fr["timestep"]:
            raise InputError(f"{_frame_name(cfr)} does not match the atoms' "
                             f"{_frame_name(fr)} of {atoms}", contacts)
        at = (contacts, cfr["index"])
    options = {"pair_columns": pair_columns, "force_column": force_column}
    net = _dump_read(((atoms, fr["index"]), at), options, "lammps")
    net.meta = {"timestep": fr["timestep"]}
    if fr["time"] is not None:
        net.meta["time"] = fr["time"]
    return net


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


#: What the PeGS2 tables are called in the messages: PeGS2's own output, or the same files
#: in a RigidLibrary experiment folder.
_PEGS_WHAT = {"pegs": ("PeGS2 particle_positions file", "PeGS2 Adjacency_list file"),
              "rigidlibrary": ("RigidLibrary positions file", "RigidLibrary adjacency file")}


def _indexed_tables(fmt, inputs):
    """The particles and contacts tables of a step-indexed format, converted."""
    if fmt in _PEGS_WHAT:
        what_p, what_c = _PEGS_WHAT[fmt]
        pf = read_table(inputs[0], what=what_p, header=False,
                        names=_PEGS_P, required=_PEGS_P[:5], integer=("frame", "id"),
                        numeric=("x", "y", "radius"))
        cf = read_table(inputs[1], what=what_c, header=False,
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
    elif fmt == "rigidlibrary":
        # RigidLibrary's own reading of the same files: image coordinates as they are,
        # pixels to metres by the experiment's pixel_convert
        pos = pos * options["scale"]
        rad = rad * options["scale"]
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


def read_pegs_contacts(path, *, scale=1.0):
    """Read a PeGS2 ``*_contacts.mat`` file (one frame) as a contact network.

    Parameters
    ----------
    path : str or os.PathLike
    scale : float
        Length per pixel of the result (default 1: pixels).

    PeGS2's ``contactDetect`` saves a MATLAB 5 file holding ``particle``, a 1 x N struct
    array with (among others) the fields ``id``, ``x``, ``y`` (centre, image pixels, rows
    growing downwards), ``r`` (radius, pixels) and ``neighbours`` (the ids of the
    particles it touches; -1 is a wall). Every contact between two particles is listed by
    both; walls are counted and left out.

    Returns
    -------
    ContactNetwork
        Positions ``(x, -y) * scale`` (x right, y up: the mirror image of the photograph's
        rows, as the ``pegs`` tables are read), radii ``r * scale``;
        ``n_wall_contacts`` counts the contacts to walls.

    Raises
    ------
    InputError
        Not a MATLAB file, no ``particle`` struct with ``id, x, y, r, neighbours``, a
        neighbour that is not a particle, or a contact listed by one side only.
    """
    from scipy.io import loadmat

    path = Path(path)
    scale = float(scale)
    if not np.isfinite(scale) or scale <= 0:
        raise InputError(f"scale must be a positive length per pixel, got {scale}", "scale")
    if not path.is_file():
        raise InputError("no such file", path)
    try:
        mat = loadmat(str(path), squeeze_me=True, struct_as_record=False)
    except (ValueError, TypeError, OSError, NotImplementedError) as exc:
        raise InputError(f"not a MATLAB file that can be read ({exc})", path) from None
    parts = np.atleast_1d(mat.get("particle", np.array([])))
    need = ("id", "x", "y", "r", "neighbours")
    if parts.size == 0 or not all(hasattr(parts[0], f) for f in need):
        raise InputError("holds no 'particle' struct with fields id, x, y, r, neighbours "
                         "(a PeGS2 contactDetect file)", path)
    try:
        pid = np.array([int(p.id) for p in parts], np.int64)
        xy = np.array([(float(p.x), float(p.y)) for p in parts], np.float64)
        rad = np.array([float(p.r) for p in parts], np.float64)
        nb = [np.atleast_1d(np.asarray(p.neighbours, dtype=np.float64)) for p in parts]
    except (TypeError, ValueError):
        raise InputError("a particle's id, x, y, r or neighbours is not a number", path) \
            from None
    if not (np.all(np.isfinite(xy)) and np.all(rad > 0)):
        k = int(np.flatnonzero(~(np.isfinite(xy).all(axis=1) & (rad > 0)))[0])
        raise InputError(f"particle id {pid[k]} has a centre or radius that is not a "
                         "positive finite number", path)
    ci = np.concatenate([np.full(len(n), i, np.int64) for i, n in zip(pid, nb)])
    cj = np.concatenate(nb).astype(np.int64) if len(ci) else np.zeros(0, np.int64)
    pairs, _, n_wall, n_merged = _merge_contacts(ci, cj, pid, path, path)
    # every contact between particles is listed by both: one listed once is a broken file
    listed = {(a, b) for a, b in zip(ci.tolist(), cj.tolist()) if b >= 0}
    one_sided = [(a, b) for a, b in listed if (b, a) not in listed]
    if one_sided:
        a, b = one_sided[0]
        raise InputError(f"particle {a} lists {b} as a neighbour but {b} does not list {a}",
                         path)
    pos = np.column_stack([xy[:, 0], -xy[:, 1]]) * scale
    net = ContactNetwork(pos, rad * scale, pairs, ids=pid, source=str(path))
    return _finish(net, n_wall, n_merged)


def _pegs_frames(inputs, options):
    if len(inputs) == 1 and _is_mat(inputs[0]):
        files = _expand(inputs[0])
        return [Frame(_name_step(f, k), None, k, ((f, 0),)) for k, f in enumerate(files)]
    return _indexed_frames("pegs", inputs)


def _pegs_read(fr, options):
    if len(fr.files) == 1:
        return read_pegs_contacts(fr.files[0][0], scale=options.get("scale", 1.0))
    return _indexed_read("pegs", fr, options)


# -- RigidLibrary -------------------------------------------------------------------------

def _parameters_dat(path):
    """``Parameters_final.dat``: ``key value`` lines (and a bare ``outdir...`` line)."""
    out = read_key_values(path, None, "RigidLibrary parameter file")
    for line in path.read_text(encoding="utf-8").splitlines():
        parts = line.split()
        if len(parts) == 1 and re.match(r"^outdir", parts[0]):
            out["outdir"] = parts[0][6:]
    return out


def _least_squares_radii(n, pairs, length, nominal):
    """Radii that best explain the branch lengths: min sum (r_i + r_j - l_ij)^2.

    The data give no radii; this recovers them up to the contact overlaps (small in a
    frictional packing). Particles without contacts get the nominal radius.
    """
    from scipy.sparse import coo_matrix
    from scipy.sparse.linalg import lsqr

    m = len(pairs)
    a = coo_matrix((np.ones(2 * m), (np.repeat(np.arange(m), 2), pairs.ravel())),
                   shape=(m, n)).tocsr()
    r = lsqr(a, length, x0=np.full(n, nominal), atol=1e-12, btol=1e-12)[0]
    deg = np.bincount(pairs.ravel(), minlength=n)
    r[deg == 0] = nominal
    return np.where(r > 0, r, nominal)


def _read_datasim(ppath, cpath):
    """One frame of a RigidLibrary simulation: ``PosVel*.dat`` and its ``Contact*.dat``,
    with the folder's ``Parameters_final.dat``."""
    parf = ppath.parent / "Parameters_final.dat"
    params = _parameters_dat(parf) if parf.is_file() else {}
    pf = read_table(ppath, what="RigidLibrary positions file", header=False, sep=None,
                    numeric=(0, 1), integer=(6,))
    cf = read_table(cpath, what="RigidLibrary contacts file", header=False, sep=None,
                    integer=(0, 1), numeric=(2, 3, 4, 5, 6))
    if pf.shape[1] < 2:
        raise InputError("needs at least columns x, y", ppath)
    if cf.shape[1] < 6:
        raise InputError("needs columns i, j, nx, ny, sliding flag, normal force", cpath)
    n = len(pf)
    pos = pf[[0, 1]].to_numpy(dtype=np.float64)
    ci = cf[0].to_numpy(dtype=np.int64)
    cj = cf[1].to_numpy(dtype=np.int64)
    pid = np.arange(n, dtype=np.int64) + _datasim_base(pf, ci, cj)
    nrm = cf[[2, 3]].to_numpy(dtype=np.float64)
    fn = cf[5].to_numpy(dtype=np.float64)
    ft = cf[6].to_numpy(dtype=np.float64) if cf.shape[1] > 6 else np.zeros(len(cf))
    slide = cf[4].to_numpy(dtype=np.float64)
    pairs, (nx, ny, fn, ft, slide), n_wall, n_merged = _merge_contacts(
        ci, cj, pid, ppath, cpath, [nrm[:, 0], nrm[:, 1], fn, ft, slide])
    nrm = np.column_stack([nx, ny])
    if not parf.is_file():
        raise InputError("Parameters_final.dat with boxVec1x and boxVec2y is needed for the "
                         "periodic cell", parf)
    cell = np.array([key_float(params, "boxVec1x", parf, positive=True),
                     key_float(params, "boxVec2y", parf, positive=True)])
    sheared = params.get("BCtype", "").lower().endswith("edwards")
    shift = _infer_shear_shift(pos, pairs, nrm, cell) if sheared else 0.0
    probe = ContactNetwork(pos, np.ones(n), pairs, cell=cell, shear_shift=shift)
    d = probe.minimum_image(pos[pairs[:, 1]] - pos[pairs[:, 0]])
    length = np.abs(np.einsum("ij,ij->i", d, nrm))
    rad = _least_squares_radii(n, pairs, length,
                               key_float(params, "radius", parf, default=1.0, positive=True))
    net = ContactNetwork(pos, rad, pairs, ids=pid, normal_force=fn, shear_force=ft,
                         cell=cell, shear_shift=shift, normals=nrm, source=str(ppath))
    # the file's own sliding flag (at the Coulomb limit), which rigid_clusters uses
    net.meta = {"sliding": slide != 0}
    return _finish(net, n_wall, n_merged)


def _datasim_base(pf, ci, cj):
    """Whether a simulation's particle ids are 0- or 1-based: from the per-particle
    contact counts its positions file carries (column 7), not from a guess."""
    n = len(pf)
    base = 0 if ci.min() == 0 or cj.min() == 0 else 1
    if pf.shape[1] >= 7:
        count = pf[6].to_numpy(dtype=np.int64)
        for b in (0, 1):
            if min(ci.min(), cj.min()) - b >= 0 and max(ci.max(), cj.max()) - b < n:
                deg = np.bincount(np.concatenate([ci, cj]) - b, minlength=n)
                if np.array_equal(deg, count):
                    return b
    return base


def _infer_shear_shift(pos, pairs, nrm, cell):
    """Lees-Edwards offset from the contacts that cross the top/bottom boundary.

    For such a contact the normal gives the true branch direction; its length follows from
    the (unsheared) y separation, and the x mismatch of the positions is the offset.
    """
    lx, ly = cell
    d = pos[pairs[:, 1]] - pos[pairs[:, 0]]
    ky = np.round(d[:, 1] / ly)
    cross = (ky != 0) & (np.abs(nrm[:, 1]) > 0.5)
    if not cross.any():
        return 0.0
    dy = d[cross, 1] - ky[cross] * ly
    length = dy / nrm[cross, 1]
    true_dx = nrm[cross, 0] * length
    # true_dx = d_x - ky * shift (mod lx)  ->  shift = (d_x - true_dx) / ky (mod lx)
    s = ((d[cross, 0] - true_dx) * ky[cross]) % lx
    # circular median: rotate so the values do not straddle 0 / lx
    s = np.where(s > 0.5 * lx, s - lx, s) if np.ptp(s) > 0.5 * lx else s
    return float(np.median(s))


def _experiment_files(folder):
    return [folder / "particle_positions.txt", folder / "Adjacency_list.txt"]


def _folder_frames(folder):
    """The frames of one RigidLibrary folder: every ``frame`` of an experiment's tables,
    or every ``PosVel<N>.dat`` of a simulation with its ``Contact<N>.dat`` (step N)."""
    folder = Path(folder)
    if not folder.is_dir():
        raise InputError("is not a folder", folder)
    if (folder / "particle_positions.txt").is_file():
        return _indexed_frames("rigidlibrary", _experiment_files(folder))
    posf = sorted(folder.glob("PosVel*.dat"), key=_natural_key)
    if not posf:
        raise InputError("holds neither particle_positions.txt nor PosVel*.dat", folder)
    out = []
    for k, ppath in enumerate(posf):
        tag = ppath.stem[len("PosVel"):]
        cpath = folder / f"Contact{tag}.dat"
        if not cpath.is_file():
            raise InputError(f"has {ppath.name} but no {cpath.name} beside it (every "
                             "frame of a simulation is a PosVel and a Contact file)", folder)
        out.append(Frame(int(tag) if tag.isdigit() else k, None, k, ((ppath, 0), (cpath, 0))))
    return out


def _rigid_frames(inputs, options):
    out = []
    for folder in _expand(inputs[0]):
        out += [fr._replace(index=len(out) + q) for q, fr in enumerate(_folder_frames(folder))]
    return out


def _rigid_read(fr, options):
    (ppath, _), (cpath, _) = fr.files
    if ppath.name != "particle_positions.txt":
        return _read_datasim(ppath, cpath)
    params = ppath.parent / "params.csv"
    scale = 1.0
    if params.is_file():
        scale = key_float(read_key_values(params, ","), "pixel_convert", params,
                          default=1.0, positive=True)
    return _indexed_read("rigidlibrary", fr, {"scale": scale})


def read_rigidlibrary(folder, *, frame=None, step=None):
    """Read one frame of one of RigidLibrary's data sets (an experiment or a simulation).

    Format ``rigidlibrary`` of :data:`FORMATS`, whose frames are those of the folder:
    :func:`iter_frames` (or ``mesoloop analyse --format rigidlibrary``) reads them all.

    Parameters
    ----------
    folder : path
        A folder with ``particle_positions.txt`` and ``Adjacency_list.txt`` (experiment;
        pixel units converted to metres with ``pixel_convert`` from ``params.csv``; a
        frame per value of the tables' ``frame`` column), or with ``PosVel<N>.dat``,
        ``Contact<N>.dat`` and ``Parameters_final.dat`` (sheared periodic simulation; a
        frame per ``N``, its step; branch directions from the contact normals, the
        Lees-Edwards offset inferred from the contacts that cross the boundary, radii --
        not in the files -- fitted to the branch lengths by least squares).
    frame : int, optional
        Which frame, 0-based (-1 the last).
    step : int, optional
        The frame of this step (``N``, or the experiment's ``frame`` value) instead.

    Returns
    -------
    ContactNetwork

    Raises
    ------
    InputError
        Besides a malformed file: a simulation folder of several frames with neither
        ``frame`` nor ``step`` (which of them is meant is not guessed). An experiment
        folder without them gives its last frame, as RigidLibrary's own code reads it.
    """
    frames = _folder_frames(folder)
    if frame is None and step is None and frames[0].files[0][0].name == \
            "particle_positions.txt":
        frame = -1
    return _rigid_read(_pick(FORMATS["rigidlibrary"], frames, frame, step, folder), {})


# -- mesoloop snapshots -------------------------------------------------------------------

def read_snapshot(path):
    """Read a DEM snapshot (``RUN/snapshots/NNNNN.npz``) as a network.

    The file is read by :func:`mesoloop.rundir.read_snapshot_arrays` (the snapshot
    schema's one reader). Its ``contacts`` are particle-particle index pairs; the other
    arrays (``axial_strain``, ``volumetric_strain``, ``q``, ``walls``, ...) are attached as
    the attribute ``meta`` (a dict, scalars as Python numbers).

    Parameters
    ----------
    path : str or os.PathLike
        The snapshot ``.npz``.

    Returns
    -------
    ContactNetwork
        Positions (N, 2) in m, radii (N,) in m, contacts (M, 2), forces (M,) in N where
        the snapshot has them; ``meta`` as above.

    Raises
    ------
    InputError
        A missing, unreadable or malformed snapshot.
    """
    data = read_snapshot_arrays(path)
    kw = {k: data[k] for k in ("normal_force", "shear_force", "cell") if k in data}
    net = ContactNetwork(data["position"], data["radius"], data["contacts"], source=str(path),
                         shear_shift=float(data.get("shear_shift", 0.0)), **kw)
    net.meta = {k: (v.item() if v.ndim == 0 else v) for k, v in data.items()
                if k not in ("position", "radius", "contacts", "normal_force", "shear_force",
                             "cell", "shear_shift")}
    return _finish(net, 0, 0)


def _snapshot_frames(inputs, options):
    out = []
    for k, p in enumerate(_expand(inputs[0])):
        a = read_snapshot_arrays(p)
        step = int(a["step"]) if "step" in a else _name_step(p, k)
        time = float(a["time"]) if "time" in a else None
        out.append(Frame(step, time, k, ((p, 0),)))
    return out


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
           "PeGS2 / RigidLibrary step-indexed positions and adjacency lists, or PeGS2 "
           "contactDetect *_contacts.mat files (one input, one frame per file)",
           _pegs_frames, _pegs_read),
    Format("yade", ("yade_particles.csv (iter,id,x,y,radius)",
                    "yade_contacts.csv (iter,id1,id2,fn,fs)"), (),
           "what docs/yade_export.py writes from a YADE simulation",
           lambda inputs, options: _indexed_frames("yade", inputs),
           lambda fr, options: _indexed_read("yade", fr, options)),
    Format("rigidlibrary", ("RigidLibrary data folder",), (),
           "RigidLibrary's experiment or simulation folder: every frame of it",
           _rigid_frames, _rigid_read, choose=True),
    Format("snapshot", ("mesoloop snapshot .npz",), (), "mesoloop's snapshot files",
           _snapshot_frames, lambda fr, options: read_snapshot(fr.files[0][0])),
)


def read_network(*, particles=None, contacts=None, lammps_dump=None, lammps_contacts=None,
                 rigidlibrary=None, snapshot=None, periodic=None, frame=None, step=None):
    """Read a network from exactly one kind of source, named by keyword.

    The keyword form of the one-format readers (and the command line's older options):
    ``particles`` with ``contacts`` is :func:`read_csv_network` (``periodic`` its
    ``cell``), ``lammps_dump`` (with ``lammps_contacts``) :func:`read_lammps_dump`,
    ``rigidlibrary`` format ``rigidlibrary`` of :func:`read_frame` (a folder of several
    frames needs ``frame`` or ``step``), ``snapshot`` :func:`read_snapshot`; their errors
    are theirs.

    Parameters
    ----------
    particles, contacts : path, optional
        CSV files ``id,x,y,radius`` and ``i,j[,normal_force,shear_force]``, together.
    lammps_dump : path, optional
        A LAMMPS text dump of atoms.
    lammps_contacts : path, optional
        With ``lammps_dump``: a LAMMPS local dump of the contacts.
    rigidlibrary : path, optional
        A RigidLibrary data folder.
    snapshot : path, optional
        A mesoloop snapshot ``.npz``.
    periodic : (float, float), optional
        Periodic cell lengths (LX, LY) of CSV input.
    frame, step : int, optional
        The frame of a RigidLibrary folder of several (0-based, or by its step).

    Returns
    -------
    ContactNetwork

    Raises
    ------
    InputError
        Not exactly one source; ``particles`` without ``contacts`` (or the reverse);
        ``frame`` or ``step`` for a source other than ``rigidlibrary`` (read a frame of
        the others with :func:`read_frame`); or what the reader raises.
    """
    given = [particles is not None or contacts is not None, lammps_dump is not None,
             rigidlibrary is not None, snapshot is not None]
    if sum(given) != 1:
        raise InputError("give exactly one input: particles= with contacts=, lammps_dump=, "
                         "rigidlibrary= or snapshot=")
    if (frame is not None or step is not None) and not given[2]:
        raise InputError("frame= and step= pick a frame of rigidlibrary= here (or of any "
                         "format, with fmt=)", "frame=" if frame is not None else "step=")
    if given[0]:
        if particles is None or contacts is None:
            raise InputError("particles= and contacts= go together")
        return read_csv_network(particles, contacts, cell=periodic)
    if given[1]:
        return read_lammps_dump(lammps_dump, lammps_contacts)
    if given[2]:
        return read_frame("rigidlibrary", [rigidlibrary], frame=frame, step=step)
    return read_snapshot(snapshot)

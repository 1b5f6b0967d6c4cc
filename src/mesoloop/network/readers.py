"""Readers of contact data: CSV pairs, LAMMPS dumps, RigidLibrary data, mesoloop snapshots.

Every reader returns a validated :class:`ContactNetwork` and raises
:class:`mesoloop.InputError` naming the file and the problem for bad input. Contacts given
in both directions (``i, j`` and ``j, i``) are merged; contacts to ids that are not particles
(walls, by the usual convention of negative ids) are counted in ``network.n_wall_contacts``
and left out.
"""

import re
from pathlib import Path

import numpy as np

from .._tables import check_text, key_float, parse_table, read_key_values, read_table
from ..errors import InputError
from .core import ContactNetwork

__all__ = ["read_csv_network", "read_lammps_dump", "read_network", "read_rigidlibrary",
           "read_snapshot"]


# -- shared helpers -----------------------------------------------------------------------

def _read_table(path, what, **kwargs):
    """:func:`mesoloop._tables.read_table`: the one safe reader of text tables."""
    return read_table(path, what=what, **kwargs)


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
    pf = _read_table(particles, "table", required=("id", "x", "y", "radius"),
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
    cf = _read_table(contacts, "table", required=("i", "j"), integer=("i", "j"),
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
    path = check_text(path, "LAMMPS text dump")
    text = path.read_text(encoding="utf-8")
    items = [(no, ln.rstrip("\r")) for no, ln in enumerate(text.split("\n"), 1)
             if ln.strip()]
    if not items[0][1].startswith("ITEM:"):
        raise InputError("is not a LAMMPS text dump (it must start with 'ITEM:')", path)
    other = "ENTRIES" if rows_item == "ATOMS" else "ATOMS"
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
        head = " ".join(key.split()[:3 if key.startswith("NUMBER OF") else 1])
        if head in cur.setdefault("seen", set()):
            # a frame whose 'ITEM: TIMESTEP' line is damaged would otherwise be read as
            # part of the frame before it
            raise InputError(f"{_frame_name(cur)} has a second 'ITEM: {head}' section on line "
                             f"{no} (is an 'ITEM: TIMESTEP' line missing or damaged?)", path)
        cur["seen"].add(head)
        if key == "TIME":  # dump_modify time yes
            cur["time"] = _dump_value(items, k, key, path, float)
            k += 1
        elif key.startswith("NUMBER OF"):
            cur["n"] = _dump_value(items, k, key, path, int)
            cur["n_key"] = key
            k += 1
        elif key.startswith("BOX BOUNDS"):
            stop = k
            while stop < len(items) and stop - k < 3 and not items[stop][1].startswith("ITEM:"):
                stop += 1
            if stop - k < 2:
                raise InputError(f"{_frame_name(cur)}: 'ITEM: BOX BOUNDS' on line {no} is "
                                 "not followed by its bounds", path)
            cur["box_key"], cur["box"] = key, [ln for _, ln in items[k:stop]]
            k = stop
        elif key.split()[:1] == [rows_item]:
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
            k = stop
        elif key.split()[:1] == [other]:
            kind = "an atom" if other == "ATOMS" else "a local"
            raise InputError(f"line {no} is 'ITEM: {key}': this is {kind} dump, where "
                             f"'ITEM: {rows_item}' is needed", path)
        else:
            # another section of a newer LAMMPS: its lines run to the next ITEM line
            while k < len(items) and not items[k][1].startswith("ITEM:"):
                k += 1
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


def _lammps_frame(path, frame, rows_item):
    """``(items, frame dict)`` of frame number ``frame`` (Python indexing) of the dump."""
    items, frames = _lammps_frames(path, rows_item)
    try:
        return items, frames[frame]
    except (IndexError, TypeError):
        raise InputError(f"has {len(frames)} frames; frame {frame} does not exist",
                         path) from None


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
    flags = fr["box_key"][len("BOX BOUNDS"):].split()
    if flags[:3] == ["xy", "xz", "yz"]:
        raise InputError(f"{_frame_name(fr)}: the box is triclinic, which is not supported",
                         path)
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


def read_lammps_dump(atoms, contacts=None, *, frame=-1, pair_columns=None,
                     force_column=None):
    """Read a LAMMPS text dump of atoms and, optionally, a local dump of contacts.

    Parameters
    ----------
    atoms : path
        ``dump atom/custom`` text with columns ``id``, ``x y`` (or ``xu yu``, or scaled
        ``xs ys``) and ``radius`` (or ``diameter``). A box with ``pp`` in x and y is a
        periodic cell. Frames may carry ``ITEM: TIME`` (``dump_modify time yes``) and
        ``ITEM: UNITS`` (before or after the frame's ``ITEM: TIMESTEP``).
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
    items, fr = _lammps_frame(atoms, frame, "ATOMS")
    flags, bounds = _box(fr, atoms)
    coords = ("x", "y", "xu", "yu", "xs", "ys", "radius", "diameter")
    cols, tab = _lammps_rows(items, fr, atoms, integer=("id",), numeric=coords)
    if "id" not in cols:
        raise InputError(f"{_frame_name(fr)}: the ATOMS section has no 'id' column", atoms)
    pid, pos, rad = _atom_columns(cols, tab, bounds, 0.0, fr, atoms)
    _ids_to_index(pid, atoms)
    cell = None
    if len(flags) >= 2 and flags[0] == "pp" and flags[1] == "pp":
        cell = bounds[:, 1] - bounds[:, 0]

    pairs = np.zeros((0, 2), dtype=np.int64)
    forces, n_wall, n_merged = [], 0, 0
    if contacts is not None:
        citems, cfr = _lammps_frame(contacts, frame, "ENTRIES")
        if cfr["timestep"] != fr["timestep"]:
            raise InputError(f"{_frame_name(cfr)} does not match the atoms' "
                             f"{_frame_name(fr)} of {atoms}", contacts)
        ccols = cfr["key"].split()[1:]
        if pair_columns is None:
            names = [c for c in ccols if c != "index"][:2]
        else:
            names = list(pair_columns)
        if len(names) < 2 or any(c not in ccols for c in names):
            raise InputError(f"local dump has no atom-id columns {names} "
                             f"(columns: {' '.join(ccols)})", contacts)
        if force_column is not None and force_column not in ccols:
            raise InputError(f"local dump has no column {force_column!r}", contacts)
        ccols, ctab = _lammps_rows(citems, cfr, contacts, integer=names,
                                   numeric=[force_column] if force_column else [])
        if len(ctab):
            ci = ctab[names[0]].to_numpy(dtype=np.int64)
            cj = ctab[names[1]].to_numpy(dtype=np.int64)
        else:
            ci = cj = np.zeros(0, dtype=np.int64)
        fl = []
        if force_column is not None:
            fl = [ctab[force_column].to_numpy(dtype=np.float64) if len(ctab) else np.zeros(0)]
        pairs, forces, n_wall, n_merged = _merge_contacts(ci, cj, pid, atoms, contacts, fl)
    kw = {"normal_force": forces[0]} if forces else {}
    net = ContactNetwork(pos, rad, pairs, ids=pid, cell=cell, source=str(atoms), **kw)
    net = _finish(net, n_wall, n_merged)
    net.meta = {"timestep": fr["timestep"]}
    if fr["time"] is not None:
        net.meta["time"] = fr["time"]
    return net


# -- RigidLibrary -------------------------------------------------------------------------

def _read_prajima(folder):
    ppath = folder / "particle_positions.txt"
    apath = folder / "Adjacency_list.txt"
    # every row of the file is converted, so that a bad value is named by its file row
    pf = _read_table(ppath, "RigidLibrary positions file", header=False,
                     names=("frame", "id", "x", "y", "radius", "boundary"),
                     required=("frame", "id", "x", "y", "radius"), integer=("frame", "id"),
                     numeric=("x", "y", "radius"))
    af = _read_table(apath, "RigidLibrary adjacency file", header=False,
                     names=("frame", "i", "j", "shear_force", "normal_force"),
                     required=("frame", "i", "j", "shear_force", "normal_force"),
                     integer=("frame", "i", "j"), numeric=("shear_force", "normal_force"))
    last = pf["frame"].max()
    pf = pf[pf["frame"].to_numpy() == last]
    arow = np.flatnonzero(af["frame"].to_numpy() == last) + 1
    af = af.iloc[arow - 1]
    scale = 1.0
    params = folder / "params.csv"
    if params.is_file():
        scale = key_float(read_key_values(params, ","), "pixel_convert", params,
                          default=1.0, positive=True)
    pid = pf["id"].to_numpy(dtype=np.int64)
    pos = pf[["x", "y"]].to_numpy(dtype=np.float64) * scale
    rad = pf["radius"].to_numpy(dtype=np.float64) * scale
    ci = af["i"].to_numpy(dtype=np.int64)
    cj = af["j"].to_numpy(dtype=np.int64)
    fn = af["normal_force"].to_numpy(dtype=np.float64)
    ft = af["shear_force"].to_numpy(dtype=np.float64)
    pairs, (fn, ft), n_wall, n_merged = _merge_contacts(ci, cj, pid, ppath, apath, [fn, ft],
                                                        rows=arow)
    net = ContactNetwork(pos, rad, pairs, ids=pid, normal_force=fn, shear_force=ft,
                         source=str(ppath))
    return _finish(net, n_wall, n_merged)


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


def _read_datasim(folder):
    posf = sorted(folder.glob("PosVel*.dat"))
    conf = sorted(folder.glob("Contact*.dat"))
    parf = folder / "Parameters_final.dat"
    if not posf or not conf:
        raise InputError("has no PosVel*.dat and Contact*.dat files", folder)
    ppath, cpath = posf[-1], conf[-1]
    params = _parameters_dat(parf) if parf.is_file() else {}
    pf = _read_table(ppath, "RigidLibrary positions file", header=False, sep=None,
                     numeric=(0, 1), integer=(6,))
    cf = _read_table(cpath, "RigidLibrary contacts file", header=False, sep=None,
                     integer=(0, 1), numeric=(2, 3, 5, 6))
    if pf.shape[1] < 2:
        raise InputError("needs at least columns x, y", ppath)
    if cf.shape[1] < 6:
        raise InputError("needs columns i, j, nx, ny, sliding flag, normal force", cpath)
    n = len(pf)
    pos = pf[[0, 1]].to_numpy(dtype=np.float64)
    ci = cf[0].to_numpy(dtype=np.int64)
    cj = cf[1].to_numpy(dtype=np.int64)
    # Decide whether ids are 0- or 1-based from the per-particle contact counts the
    # positions file carries (column 7), not from a guess.
    base = 0 if ci.min() == 0 or cj.min() == 0 else 1
    if pf.shape[1] >= 7:
        count = pf[6].to_numpy(dtype=np.int64)
        for b in (0, 1):
            if min(ci.min(), cj.min()) - b >= 0 and max(ci.max(), cj.max()) - b < n:
                deg = np.bincount(np.concatenate([ci, cj]) - b, minlength=n)
                if np.array_equal(deg, count):
                    base = b
                    break
    pid = np.arange(n, dtype=np.int64) + base
    nrm = cf[[2, 3]].to_numpy(dtype=np.float64)
    fn = cf[5].to_numpy(dtype=np.float64)
    ft = cf[6].to_numpy(dtype=np.float64) if cf.shape[1] > 6 else np.zeros(len(cf))
    pairs, (nx, ny, fn, ft), n_wall, n_merged = _merge_contacts(
        ci, cj, pid, ppath, cpath, [nrm[:, 0], nrm[:, 1], fn, ft])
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
    return _finish(net, n_wall, n_merged)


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


def read_rigidlibrary(folder):
    """Read one of RigidLibrary's data sets (a photoelastic experiment or a simulation).

    Parameters
    ----------
    folder : path
        A folder with ``particle_positions.txt`` and ``Adjacency_list.txt`` (experiment;
        pixel units converted to metres with ``pixel_convert`` from ``params.csv``), or
        with ``PosVel*.dat``, ``Contact*.dat`` and ``Parameters_final.dat`` (sheared
        periodic simulation; branch directions from the contact normals, the Lees-Edwards
        offset inferred from the contacts that cross the boundary, radii -- not in the
        files -- fitted to the branch lengths by least squares).

    Returns
    -------
    ContactNetwork
    """
    folder = Path(folder)
    if not folder.is_dir():
        raise InputError("is not a folder", folder)
    if (folder / "particle_positions.txt").is_file():
        return _read_prajima(folder)
    if list(folder.glob("PosVel*.dat")):
        return _read_datasim(folder)
    raise InputError("holds neither particle_positions.txt nor PosVel*.dat", folder)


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
    from ..rundir import read_snapshot_arrays

    data = read_snapshot_arrays(path)
    kw = {k: data[k] for k in ("normal_force", "shear_force", "cell") if k in data}
    net = ContactNetwork(data["position"], data["radius"], data["contacts"], source=str(path),
                         shear_shift=float(data.get("shear_shift", 0.0)), **kw)
    net.meta = {k: (v.item() if v.ndim == 0 else v) for k, v in data.items()
                if k not in ("position", "radius", "contacts", "normal_force", "shear_force",
                             "cell", "shear_shift")}
    return _finish(net, 0, 0)


def read_network(*, particles=None, contacts=None, lammps_dump=None, lammps_contacts=None,
                 rigidlibrary=None, snapshot=None, periodic=None):
    """Read a network from exactly one kind of source (the command line's entry point).

    Parameters
    ----------
    particles, contacts : path, optional
        CSV files ``id,x,y,radius`` and ``i,j[,normal_force,shear_force]``, together
        (:func:`read_csv_network`).
    lammps_dump : path, optional
        A LAMMPS text dump of atoms (:func:`read_lammps_dump`).
    lammps_contacts : path, optional
        With ``lammps_dump``: a LAMMPS local dump of the contacts.
    rigidlibrary : path, optional
        A RigidLibrary data folder (:func:`read_rigidlibrary`).
    snapshot : path, optional
        A mesoloop snapshot ``.npz`` (:func:`read_snapshot`).
    periodic : (float, float), optional
        Periodic cell lengths (LX, LY) of CSV input.

    Returns
    -------
    ContactNetwork

    Raises
    ------
    InputError
        None or more than one kind of source, or a bad file.
    """
    given = [particles is not None or contacts is not None, lammps_dump is not None,
             rigidlibrary is not None, snapshot is not None]
    if sum(given) != 1:
        raise InputError("give exactly one input: --particles with --contacts, "
                         "--lammps-dump, --rigidlibrary or --snapshot")
    if given[0]:
        if particles is None or contacts is None:
            raise InputError("--particles and --contacts go together")
        return read_csv_network(particles, contacts, cell=periodic)
    if given[1]:
        return read_lammps_dump(lammps_dump, lammps_contacts)
    if given[2]:
        return read_rigidlibrary(rigidlibrary)
    return read_snapshot(snapshot)

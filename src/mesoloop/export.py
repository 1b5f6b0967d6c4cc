"""Snapshots written for OVITO and ParaView: LAMMPS dump text, legacy VTK and VTK XML.

(Formerly ``mesoloop.dem.export``: it reads the snapshots as networks, so it sits above
both :mod:`mesoloop.dem` and :mod:`mesoloop.network`, and the engine never loads it.)

The VTK XML output (``.vtp`` PolyData, ASCII, every float written with the digits that
read back to the same double) is two files per snapshot:

``NAME.vtp``
    the contact network: one point per disk (point data ``radius``, ``id``; in a periodic
    cell one more point per branch across the boundary, the image of its second disk with
    that disk's radius and id), one line per disk-disk contact (cell data
    ``normal_force``, ``shear_force``, N, the snapshot's
    conventions). No vertex cells: show the disks with ParaView's *Glyph* or *Point
    Gaussian* (scale by ``radius``).
``NAME_loops.vtp``
    the contact loops (:func:`mesoloop.network.find_loops`): one polygon per loop through
    the centres of its particles, counter-clockwise, with cell data ``sides``,
    ``junction_sides``, ``type`` (the loop type as an integer: 3 = L3, 4 = L4, 5 = L5,
    6 = L6+; 1 or 2 for a loop of fewer than 3 sides, which has no type), ``junction_type``
    (the same code of ``junction_sides``) and ``area`` (the loop's area, m^2).

A series is a ParaView collection (``.pvd``, :func:`export_series`): one ``DataSet`` per
snapshot and file, ``part`` 0 the network and 1 the loops, ``timestep`` the snapshot's
time (its step where it has no time).
"""

from pathlib import Path

import numpy as np

from . import _io
from .errors import InputError
from .network import find_loops, read_snapshot
from .rundir import list_snapshots, read_snapshot_arrays

__all__ = ["export_series", "export_snapshot", "loop_type_code"]


def _forces(a):
    """Normal and shear forces of the contacts (zeros where the snapshot has none)."""
    m = a["contacts"].shape[0]
    return (a.get("normal_force", np.zeros(m)), a.get("shear_force", np.zeros(m)))


def _box(a):
    """The walls, or the disks' extent where the snapshot has no walls."""
    if "walls" in a:
        return [float(v) for v in a["walls"]]
    pos, rad = a["position"], a["radius"]
    lo = (pos - rad[:, None]).min(axis=0)
    hi = (pos + rad[:, None]).max(axis=0)
    return [float(lo[0]), float(hi[0]), float(lo[1]), float(hi[1])]


def _dump_text(a):
    pos, rad = a["position"], a["radius"]
    n = pos.shape[0]
    vel = a.get("velocity", np.zeros((n, 2)))
    w = _box(a)
    step = int(a["step"]) if "step" in a else 0
    fx = np.zeros(n)
    fy = np.zeros(n)
    if a["contacts"].size:
        i, j = a["contacts"][:, 0], a["contacts"][:, 1]
        d = pos[j] - pos[i]
        nrm = d / np.linalg.norm(d, axis=1)[:, None]
        t = np.column_stack([-nrm[:, 1], nrm[:, 0]])
        fn, fs = _forces(a)
        f = -fn[:, None] * nrm + fs[:, None] * t  # j on i
        np.add.at(fx, i, f[:, 0])
        np.add.at(fy, i, f[:, 1])
        np.add.at(fx, j, -f[:, 0])
        np.add.at(fy, j, -f[:, 1])
    rmax = float(rad.max())
    lines = [
        "ITEM: TIMESTEP", str(step), "ITEM: NUMBER OF ATOMS", str(n),
        "ITEM: BOX BOUNDS ff ff ff",
        f"{w[0]!r} {w[1]!r}", f"{w[2]!r} {w[3]!r}", f"{-rmax!r} {rmax!r}",
        "ITEM: ATOMS id type x y z radius vx vy fx fy",
    ]
    # repr of a Python float round-trips exactly
    cols = zip(pos[:, 0].tolist(), pos[:, 1].tolist(), rad.tolist(), vel[:, 0].tolist(),
               vel[:, 1].tolist(), fx.tolist(), fy.tolist())
    body = "\n".join(f"{k + 1} 1 {x!r} {y!r} 0.0 {r!r} {vx!r} {vy!r} {gx!r} {gy!r}"
                     for k, (x, y, r, vx, vy, gx, gy) in enumerate(cols))
    return "\n".join(lines) + "\n" + body + "\n"


def _vtk_text(a):
    pos, rad, con = a["position"], a["radius"], a["contacts"]
    n, m = pos.shape[0], con.shape[0]
    out = ["# vtk DataFile Version 3.0", "mesoloop snapshot: disks (vertices) and contacts (lines)",
           "ASCII", "DATASET POLYDATA", f"POINTS {n} double"]
    out += [f"{x!r} {y!r} 0.0" for x, y in pos.tolist()]
    out.append(f"VERTICES {n} {2 * n}")
    out += [f"1 {k}" for k in range(n)]
    out.append(f"LINES {m} {3 * m}")
    out += [f"2 {i} {j}" for i, j in con.tolist()]
    out += [f"POINT_DATA {n}", "SCALARS radius double 1", "LOOKUP_TABLE default"]
    out += [repr(float(r)) for r in rad]
    out += [f"CELL_DATA {n + m}", "SCALARS normal_force double 1", "LOOKUP_TABLE default"]
    out += ["0.0"] * n + [repr(float(f)) for f in _forces(a)[0]]
    return "\n".join(out) + "\n"


def loop_type_code(sides):
    """The integer code of a loop type in the ``.vtp`` output: ``min(sides, 6)``.

    3, 4, 5 and 6 are L3, L4, L5 and L6+; 1 and 2 are loops of fewer than 3 sides (no type).

    Parameters
    ----------
    sides : array_like of int
        Side counts of the loops.

    Returns
    -------
    int64 ndarray
        The codes, the shape of ``sides``.
    """
    return np.minimum(np.asarray(sides, dtype=np.int64), 6)


def _numbers(values):
    values = np.asarray(values).ravel()
    if np.issubdtype(values.dtype, np.integer):
        return " ".join(map(str, values.tolist()))
    return " ".join(map(repr, values.astype(np.float64).tolist()))


def _array(name, values, kind="Float64", components=1):
    comp = f' NumberOfComponents="{components}"' if components != 1 else ""
    label = f' Name="{name}"' if name else ""
    return (f'<DataArray type="{kind}"{label}{comp} format="ascii">'
            f"{_numbers(values)}</DataArray>")


def _polydata(points, point_data, cells, cell_data):
    """A VTK XML PolyData document: ``cells`` is ``(section, offsets, connectivity)``."""
    n = len(points)
    xyz = np.column_stack([points, np.zeros(n)]) if n else np.zeros((0, 3))
    section, offsets, conn = cells
    counts = {"Verts": 0, "Lines": 0, "Strips": 0, "Polys": 0}
    counts[section] = len(offsets)
    piece = " ".join(f'NumberOf{k}="{v}"' for k, v in counts.items())
    parts = ['<?xml version="1.0"?>',
             ('<VTKFile type="PolyData" version="1.0" byte_order="LittleEndian" '
              'header_type="UInt64">'), "<PolyData>",
             f'<Piece NumberOfPoints="{n}" {piece}>', "<PointData>"]
    parts += [_array(k, v, "Int64" if np.issubdtype(np.asarray(v).dtype, np.integer)
                     else "Float64") for k, v in point_data]
    parts += ["</PointData>", "<CellData>"]
    parts += [_array(k, v, "Int64" if np.issubdtype(np.asarray(v).dtype, np.integer)
                     else "Float64") for k, v in cell_data]
    parts += ["</CellData>", "<Points>", _array(None, xyz, components=3), "</Points>",
              f"<{section}>", _array("connectivity", conn, "Int64"),
              _array("offsets", offsets, "Int64"), f"</{section}>",
              "</Piece>", "</PolyData>", "</VTKFile>"]
    return "\n".join(parts) + "\n"


def _network_vtp(net):
    """The network document; a branch that crosses a periodic boundary ends at an extra
    point, the image of its second particle, so that no line spans the cell."""
    m = net.n_contacts
    i, j = net.contacts[:, 0], net.contacts[:, 1]
    end = net.positions[i] + net.branch_vectors
    moved = np.flatnonzero(np.abs(end - net.positions[j]).max(axis=1) >
                           1e-9 * (net.radii[i] + net.radii[j])) if m else np.zeros(0, int)
    points = np.vstack([net.positions, end[moved]])
    owner = np.concatenate([np.arange(net.n_particles), j[moved]]).astype(np.int64)
    second = j.astype(np.int64).copy()
    second[moved] = net.n_particles + np.arange(len(moved))
    zeros = np.zeros(m)
    fn = zeros if net.normal_force is None else net.normal_force
    fs = zeros if net.shear_force is None else net.shear_force
    return _polydata(points, [("radius", net.radii[owner]), ("id", net.ids[owner])],
                     ("Lines", 2 * np.arange(1, m + 1, dtype=np.int64),
                      np.column_stack([i.astype(np.int64), second]).ravel()),
                     [("normal_force", fn), ("shear_force", fs)])


def _loops_vtp(net):
    loops = find_loops(net)
    # each loop's corners walked along its branches (the minimum image in a periodic
    # cell), so that a loop across the boundary stays one polygon
    pts = []
    for members in loops.particles:
        start = net.positions[members[0]]
        steps = net.minimum_image(net.positions[np.roll(members, -1)] - net.positions[members])
        pts.append(start + np.vstack([np.zeros((1, 2)), np.cumsum(steps[:-1], axis=0)]))
    points = np.vstack(pts) if pts else np.zeros((0, 2))
    sizes = np.diff(loops.offsets) if len(loops) else np.zeros(0, np.int64)
    return _polydata(points, [], ("Polys", np.cumsum(sizes).astype(np.int64),
                                  np.arange(len(points), dtype=np.int64)),
                     [("sides", loops.sides.astype(np.int64)),
                      ("junction_sides", loops.junction_sides.astype(np.int64)),
                      ("type", loop_type_code(loops.sides)),
                      ("junction_type", loop_type_code(loops.junction_sides)),
                      ("area", loops.area)])


def _vtp_pair(net):
    """The network's and its loops' .vtp documents, of a network read by
    :func:`read_snapshot` (with its periodic cell, where it has one)."""
    return _network_vtp(net), _loops_vtp(net)


def _loops_name(out):
    out = Path(out)
    return out.with_name(f"{out.stem}_loops.vtp")


def export_snapshot(snapshot, out, fmt=None, claim=None):
    """Write a snapshot as a LAMMPS dump (``.dump``), legacy VTK (``.vtk``) or VTK XML
    (``.vtp``).

    Parameters
    ----------
    snapshot : str or os.PathLike
        A ``snapshots/NNNNN.npz`` file of a run directory.
    out : str or os.PathLike
        The file to write (atomically); for ``vtp`` also ``<stem>_loops.vtp`` beside it.
    fmt : {"dump", "vtk", "vtp"}, optional
        Default: from the suffix of ``out``.
    claim : callable, optional
        Called with the paths about to be written, before the first write (the command
        line's :meth:`mesoloop.rundir.OutputFolder.claim`, which refuses a user's file).

    Returns
    -------
    Path
        ``out``.

    Notes
    -----
    The dump has one atom per disk (``id type x y z radius vx vy fx fy``, z = 0, the net
    disk-disk contact force) and the walls as box bounds; OVITO reads it directly (map
    ``radius`` to the particle radius). The VTK file is poly data: one vertex per disk
    (point data ``radius``) and one line per disk-disk contact (cell data
    ``normal_force``), for ParaView's glyph and tube filters. The ``.vtp`` pair is
    described in the module's docstring.
    """
    out = Path(out)
    if fmt is None:
        fmt = {".dump": "dump", ".lammpstrj": "dump", ".vtk": "vtk",
               ".vtp": "vtp"}.get(out.suffix.lower())
        if fmt is None:
            raise InputError("cannot tell the format from the suffix; use .dump, .vtk or "
                             ".vtp", out)
    if fmt not in ("dump", "vtk", "vtp"):
        raise InputError(f"format must be 'dump', 'vtk' or 'vtp', got {fmt!r}", "fmt=")
    if fmt == "vtp":
        network, loops = _vtp_pair(read_snapshot(snapshot))  # both first: bad input writes nothing
        if claim is not None:
            claim([out.absolute(), _loops_name(out).absolute()])
        _io.write_bytes(out, network.encode())
        _io.write_bytes(_loops_name(out), loops.encode())
        return out
    arrays = read_snapshot_arrays(snapshot)
    text = _dump_text(arrays) if fmt == "dump" else _vtk_text(arrays)
    if claim is not None:
        claim([out.absolute()])
    _io.write_bytes(out, text.encode())
    return out


def _snapshot_list(snapshots):
    from glob import glob, has_magic

    if isinstance(snapshots, (str, Path)):
        text = str(snapshots)
        if Path(text).is_dir():
            return list_snapshots(text)
        if has_magic(text):
            found = sorted(Path(p) for p in glob(text))
            if not found:
                raise InputError("matches no snapshot", text)
            return found
        return [Path(text)]
    return [Path(p) for p in snapshots]


def export_series(snapshots, out, claim=None):
    """Write snapshots as a ParaView collection: ``OUT.pvd`` and its ``.vtp`` files.

    Parameters
    ----------
    snapshots : path, glob pattern or sequence of paths
        A run directory (its snapshots, in order), a glob of ``.npz`` files or a list.
    out : str or os.PathLike
        The ``.pvd`` to write; the ``.vtp`` files go to the folder ``<stem>_vtp/`` beside
        it (``NNNNN.vtp`` and ``NNNNN_loops.vtp`` per snapshot, named as the snapshots).
    claim : callable, optional
        As for :func:`export_snapshot`.

    Returns
    -------
    Path
        ``out``.
    """
    from xml.sax.saxutils import quoteattr

    out = Path(out)
    if out.suffix.lower() != ".pvd":
        raise InputError("a series is written as a .pvd collection; end the name in .pvd",
                         out)
    paths = _snapshot_list(snapshots)
    if not paths:
        raise InputError("no snapshots to export", str(snapshots))
    folder = out.with_name(f"{out.stem}_vtp")
    docs, entries = [], []
    for k, path in enumerate(paths):
        net = read_snapshot(path)  # read once: its scalars are in meta
        when = float(net.meta["time"]) if "time" in net.meta else \
            float(net.meta["step"]) if "step" in net.meta else float(k)
        network, loops = _vtp_pair(net)
        docs.append((folder / f"{path.stem}.vtp", network))
        docs.append((folder / f"{path.stem}_loops.vtp", loops))
        for part, name in ((0, f"{path.stem}.vtp"), (1, f"{path.stem}_loops.vtp")):
            entries.append(f'<DataSet timestep="{when!r}" group="" part="{part}" '
                           f"file={quoteattr(f'{folder.name}/{name}')}/>")
    if claim is not None:
        claim([Path(t).absolute() for t, _ in docs] + [out.absolute()])
    for target, text in docs:  # everything was built first: a bad snapshot writes nothing
        _io.write_bytes(target, text.encode())
    pvd = ['<?xml version="1.0"?>',
           '<VTKFile type="Collection" version="0.1" byte_order="LittleEndian">',
           "<Collection>", *entries, "</Collection>", "</VTKFile>"]
    _io.write_bytes(out, ("\n".join(pvd) + "\n").encode())
    return out

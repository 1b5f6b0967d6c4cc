"""VTK XML output (.vtp, .pvd) read back through vtk's own readers."""

import itertools
import xml.etree.ElementTree as ET

import numpy as np
import pytest

from mesoloop.export import export_series, export_snapshot, loop_type_code
from mesoloop.errors import InputError
from mesoloop.network import find_loops, read_snapshot
from mesoloop.rundir import write_snapshot
from tests.network.test_formats import make_network

vtk = pytest.importorskip("vtk", reason="vtk (the test extra) reads the files back")
from vtk.util.numpy_support import vtk_to_numpy  # imported after the skip above


def snapshot(path, seed=3, step=10, time=None):
    pos, rad, con, fn, fs, _ = make_network(seed=seed)
    arrays = {"position": pos, "radius": rad, "contacts": np.sort(con, axis=1),
              "normal_force": fn, "shear_force": fs, "step": np.int64(step)}
    if time is not None:
        arrays["time"] = np.float64(time)
    write_snapshot(path, arrays)
    return path


def read_vtp(path):
    reader = vtk.vtkXMLPolyDataReader()
    reader.SetFileName(str(path))
    reader.Update()
    assert reader.GetErrorCode() == 0
    return reader.GetOutput()


def cell_array(poly, name):
    return vtk_to_numpy(poly.GetCellData().GetArray(name))


def polygons(poly):
    polys = poly.GetPolys()
    offsets = vtk_to_numpy(polys.GetOffsetsArray())
    conn = vtk_to_numpy(polys.GetConnectivityArray())
    return [conn[a:b] for a, b in itertools.pairwise(offsets)]


def test_vtp_network_and_loops(tmp_path):
    snap = snapshot(tmp_path / "00000.npz")
    net = read_snapshot(snap)
    loops = find_loops(net)
    out = export_snapshot(snap, tmp_path / "view" / "s.vtp")
    poly = read_vtp(out)
    assert poly.GetNumberOfPoints() == net.n_particles
    assert poly.GetNumberOfLines() == net.n_contacts
    assert poly.GetNumberOfPolys() == 0
    pts = vtk_to_numpy(poly.GetPoints().GetData())
    np.testing.assert_array_equal(pts[:, :2], net.positions)
    np.testing.assert_array_equal(vtk_to_numpy(poly.GetPointData().GetArray("radius")),
                                  net.radii)
    np.testing.assert_array_equal(cell_array(poly, "normal_force"), net.normal_force)
    np.testing.assert_array_equal(cell_array(poly, "shear_force"), net.shear_force)
    lines = vtk_to_numpy(poly.GetLines().GetConnectivityArray()).reshape(-1, 2)
    np.testing.assert_array_equal(lines, net.contacts)

    lp = read_vtp(tmp_path / "view" / "s_loops.vtp")
    assert lp.GetNumberOfPolys() == len(loops) and lp.GetNumberOfLines() == 0
    np.testing.assert_array_equal(cell_array(lp, "sides"), loops.sides)
    np.testing.assert_array_equal(cell_array(lp, "junction_sides"), loops.junction_sides)
    np.testing.assert_array_equal(cell_array(lp, "type"), np.minimum(loops.sides, 6))
    np.testing.assert_allclose(cell_array(lp, "area"), loops.area, rtol=1e-15)
    # each polygon runs through the centres of its loop's particles, in order, and its
    # shoelace area is the loop's
    pts = vtk_to_numpy(lp.GetPoints().GetData())[:, :2]
    for poly_ids, members, area in zip(polygons(lp), loops.particles, loops.area):
        xy = pts[poly_ids]
        np.testing.assert_allclose(xy, net.positions[members], atol=1e-12)
        shoelace = 0.5 * np.sum(xy[:, 0] * np.roll(xy[:, 1], -1) -
                                np.roll(xy[:, 0], -1) * xy[:, 1])
        assert shoelace == pytest.approx(area, rel=1e-9)
    assert set(loop_type_code([1, 2, 3, 4, 5, 6, 9]).tolist()) == {1, 2, 3, 4, 5, 6}


def test_pvd_series(tmp_path):
    folder = tmp_path / "snapshots"
    paths = [snapshot(folder / f"{k:05d}.npz", seed=k, step=100 * k,
                      time=None if k == 1 else 0.5 * k) for k in range(3)]
    out = export_series(str(folder / "*.npz"), tmp_path / "series.pvd")
    root = ET.parse(out).getroot()
    assert root.get("type") == "Collection"
    sets = root.find("Collection").findall("DataSet")
    assert len(sets) == 6
    assert [float(d.get("timestep")) for d in sets] == [0.0, 0.0, 100.0, 100.0, 1.0, 1.0]
    assert [d.get("part") for d in sets] == ["0", "1"] * 3
    for k, path in enumerate(paths):
        net = read_snapshot(path)
        network = read_vtp(tmp_path / sets[2 * k].get("file"))
        loops = read_vtp(tmp_path / sets[2 * k + 1].get("file"))
        assert network.GetNumberOfPoints() == net.n_particles
        assert network.GetNumberOfLines() == net.n_contacts
        assert loops.GetNumberOfPolys() == len(find_loops(net))


def test_periodic_snapshot_of_a_series(tmp_path):
    """A series' periodic frame (cells.csv beside it): branches across the boundary end
    at an image point, and the loops tile the cell."""
    pos, rad, con, _, _, cell = make_network(seed=5, periodic=True, drop=0.1)
    folder = tmp_path / "snapshots"
    # the snapshot schema carries the periodic cell
    write_snapshot(folder / "00000.npz", {"position": pos, "radius": rad,
                                          "contacts": np.sort(con, axis=1),
                                          "cell": np.asarray(cell, float),
                                          "shear_shift": np.float64(0.0)})
    out = export_snapshot(folder / "00000.npz", tmp_path / "p.vtp")
    poly = read_vtp(out)
    d = pos[np.sort(con, axis=1)[:, 1]] - pos[np.sort(con, axis=1)[:, 0]]
    crossing = int((np.abs(d) > 0.5 * cell).any(axis=1).sum())
    assert crossing > 0
    assert poly.GetNumberOfPoints() == len(pos) + crossing
    pts = vtk_to_numpy(poly.GetPoints().GetData())[:, :2]
    seg = vtk_to_numpy(poly.GetLines().GetConnectivityArray()).reshape(-1, 2)
    length = np.hypot(*(pts[seg[:, 1]] - pts[seg[:, 0]]).T)
    assert length.max() < 1.2  # no line spans the cell
    lp = read_vtp(tmp_path / "p_loops.vtp")
    assert cell_array(lp, "area").sum() == pytest.approx(cell[0] * cell[1], rel=1e-9)


def test_dump_and_legacy_vtk_still_written(tmp_path):
    snap = snapshot(tmp_path / "00000.npz")
    net = read_snapshot(snap)
    dump = export_snapshot(snap, tmp_path / "s.dump")
    assert dump.read_text().startswith("ITEM: TIMESTEP\n10\n")
    legacy = export_snapshot(snap, tmp_path / "s.vtk")
    reader = vtk.vtkPolyDataReader()
    reader.SetFileName(str(legacy))
    reader.Update()
    assert reader.GetOutput().GetNumberOfLines() == net.n_contacts


def test_bad_input_writes_nothing(tmp_path):
    bad = tmp_path / "bad.npz"
    np.savez(bad, position=np.zeros((2, 2)))
    with pytest.raises(InputError, match="lacks radius") as exc:
        export_snapshot(bad, tmp_path / "o.vtp")
    assert str(bad) in str(exc.value)
    good = snapshot(tmp_path / "00000.npz")
    with pytest.raises(InputError):
        export_series([good, bad], tmp_path / "s.pvd")
    with pytest.raises(InputError, match="end the name in .pvd"):
        export_series([good], tmp_path / "s.vtp")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["00000.npz", "bad.npz"]

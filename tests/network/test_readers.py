"""Readers: CSV pairs, LAMMPS dumps, RigidLibrary data, snapshots; and bad input."""

import numpy as np
import pytest

from mesoloop import InputError
from mesoloop.network import (ContactNetwork, euler_check, find_loops, read_csv_network,
                              read_lammps_dump, read_rigidlibrary, read_snapshot)


def _write(path, text):
    path.write_text(text)
    return path


@pytest.fixture
def csv_pair(tmp_path):
    # a square 10-20-30-40 with odd ids, a wall contact, both directions, extra columns
    p = _write(tmp_path / "p.csv", "id,x,y,radius,colour\n10,0,0,0.5,red\n20,1,0,0.5,red\n"
               "30,1,1,0.5,blue\n-7,0,1,0.5,blue\n")
    c = _write(tmp_path / "c.csv", "j,i,normal_force,shear_force,extra\n"
               "10,20,1.0,0.1,x\n20,10,1.0,0.1,x\n20,30,2.0,0.2,x\n30,-7,3.0,0.3,x\n"
               "-7,10,4.0,0.4,x\n10,-1,9.0,0.0,x\n30,-2,9.0,0.0,x\n")
    return p, c


def test_csv_pair(csv_pair):
    net = read_csv_network(*csv_pair)
    assert net.n_particles == 4 and net.n_contacts == 4
    assert net.n_wall_contacts == 2 and net.n_merged_contacts == 1
    assert net.ids.tolist() == [10, 20, 30, -7]
    np.testing.assert_allclose(np.sort(net.normal_force), [1, 2, 3, 4])
    loops = find_loops(net)
    assert len(loops) == 1 and loops.sides[0] == 4 and loops.area[0] == pytest.approx(1)


def test_csv_unknown_positive_id_is_an_error(tmp_path, csv_pair):
    p, _ = csv_pair
    c = _write(tmp_path / "c2.csv", "i,j\n10,20\n20,99\n")
    with pytest.raises(InputError, match=r"c2.csv: contact in data row 2 refers to particle "
                                         r"id 99"):
        read_csv_network(p, c)


def _dump_atoms(path, rows, box="pp pp pp", bounds=((0, 4), (0, 4), (-0.5, 0.5))):
    head = ["ITEM: TIMESTEP", "100", "ITEM: NUMBER OF ATOMS", str(len(rows)),
            f"ITEM: BOX BOUNDS {box}"] + [f"{a} {b}" for a, b in bounds]
    head.append("ITEM: ATOMS id type x y z radius")
    return _write(path, "\n".join(head + rows) + "\n")


def test_lammps_dump_periodic_square_lattice(tmp_path):
    n = 4
    rows, ids = [], {}
    for j in range(n):
        for i in range(n):
            k = 1 + j * n + i
            ids[(i, j)] = k
            rows.append(f"{k} 1 {i + 0.5} {j + 0.5} 0 0.5")
    atoms = _dump_atoms(tmp_path / "a.dump", rows)
    pairs = [(ids[(i, j)], ids[((i + 1) % n, j)]) for j in range(n) for i in range(n)]
    pairs += [(ids[(i, (j + 1) % n)], ids[(i, j)]) for j in range(n) for i in range(n)]
    local = ["ITEM: TIMESTEP", "100", "ITEM: NUMBER OF ENTRIES", str(len(pairs)),
             "ITEM: BOX BOUNDS pp pp pp", "0 4", "0 4", "-0.5 0.5",
             "ITEM: ENTRIES index c_p[1] c_p[2] c_f[1]"]
    local += [f"{k + 1} {a} {b} {0.5 + k}" for k, (a, b) in enumerate(pairs)]
    contacts = _write(tmp_path / "c.dump", "\n".join(local) + "\n")
    net = read_lammps_dump(atoms, contacts, force_column="c_f[1]")
    assert net.cell.tolist() == [4.0, 4.0]
    assert net.n_contacts == 2 * n * n
    loops = find_loops(net)
    assert len(loops) == n * n and np.all(loops.sides == 4)
    assert euler_check(net, loops)["holds"]
    assert net.normal_force[0] == pytest.approx(0.5)


def test_lammps_dump_scaled_coordinates_and_diameter(tmp_path):
    text = ("ITEM: TIMESTEP\n0\nITEM: NUMBER OF ATOMS\n2\nITEM: BOX BOUNDS ff ff pp\n"
            "0 10\n0 20\n-1 1\nITEM: ATOMS id xs ys diameter\n1 0.1 0.5 1\n2 0.2 0.5 1\n")
    net = read_lammps_dump(_write(tmp_path / "a.dump", text))
    assert net.cell is None
    np.testing.assert_allclose(net.positions, [[1, 10], [2, 10]])
    np.testing.assert_allclose(net.radii, 0.5)


def test_snapshot_round_trip(tmp_path):
    path = tmp_path / "00001.npz"
    np.savez(path, position=np.array([[0, 0], [1, 0], [0.5, 0.8]]), radius=np.full(3, 0.5),
             contacts=np.array([[0, 1], [1, 2], [2, 0]]), normal_force=np.ones(3),
             shear_force=np.zeros(3), walls=np.array([-1, 2, -1, 2.0]), axial_strain=0.01,
             volumetric_strain=-0.001, q=1234.0)
    net = read_snapshot(path)
    assert net.n_contacts == 3 and net.meta["q"] == 1234.0
    assert len(find_loops(net)) == 1


def test_prajima_experiment(shared_dir):
    net = read_rigidlibrary(shared_dir / "data/rigidlibrary/DataPrajima")
    assert net.n_particles == 535
    assert net.n_wall_contacts > 0
    # every particle-particle row appears in both directions, except a few one-sided ones
    assert net.n_merged_contacts >= 0.98 * net.n_contacts
    assert net.cell is None
    loops = find_loops(net)
    eu = euler_check(net, loops)
    assert eu["holds"], eu
    assert len(loops) == net.n_contacts - net.n_particles + eu["n_components"]
    # metres: disks of about 77 px at 0.00027 m per px
    assert 0.015 < np.median(net.radii) < 0.025


def test_datasim_sheared_periodic(shared_dir):
    folder = shared_dir / "data/rigidlibrary/DataSim"
    net = read_rigidlibrary(folder)
    assert net.n_particles == 1024 and net.n_contacts == 1928
    # the file's own per-particle contact counts agree with the contacts (0-based ids)
    counts = np.loadtxt(folder / "PosVel5000.dat", usecols=6).astype(int)
    assert np.array_equal(net.degree, counts)
    # the inferred Lees-Edwards offset makes every separation parallel to its normal
    d = net.minimum_image(net.positions[net.contacts[:, 1]] - net.positions[net.contacts[:, 0]])
    cos = np.einsum("ij,ij->i", d, net.normals) / np.hypot(d[:, 0], d[:, 1])
    assert cos.min() > 0.9999
    # fitted radii: polydispersity 0.2 about radius 1
    assert 0.75 < net.radii.min() and net.radii.max() < 1.25
    loops = find_loops(net)
    eu = euler_check(net, loops)
    assert eu["holds"], eu
    assert eu["n_noncontractible"] == 0
    # on a torus the loops tile the whole cell (up to the 6 digits of the normals)
    assert loops.area.sum() == pytest.approx(np.prod(net.cell), rel=1e-4)


def test_datasim_without_normals_wrong_shift_breaks_euler(shared_dir):
    """Control: minimum-image branches with no offset do not give a planar torus graph."""
    net = read_rigidlibrary(shared_dir / "data/rigidlibrary/DataSim")
    plain = ContactNetwork(net.positions, net.radii, net.contacts, cell=net.cell)
    # such branches cross: refused, and with the crossings allowed Euler fails as before
    with pytest.raises(InputError, match="cross"):
        find_loops(plain)
    loops = find_loops(plain, allow_crossings=True)
    assert len(loops.crossings) > 0 and not euler_check(plain, loops)["holds"]

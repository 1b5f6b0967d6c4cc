"""Rigid-cluster statistics of RigidLibrary's own data, with that library's conventions.

    python tools/rigidlibrary_clusters.py [--data ../shared/data/rigidlibrary]

RigidLibrary (github.com/silkehenkes/RigidLibrary) plays the (3, 3) game of Henkes et al.
2016 on these data as follows (read from its ``Configuration.py``), and so does this script:

* DataPrajima (photoelastic experiment, frame 100): each contact is listed once per
  direction with different forces; the row with i > j is kept (a contact listed only with
  i < j is left out), walls (negative ids) are left out, and a contact slides when
  |f_t| / f_n > mu with mu = 0.3 from ``params.csv``.
* DataSim and DataSimSeries (sheared periodic simulation): every contact of the file, the
  file's sliding flag (column 5), the game on the contacts of the one cell.

Printed per data set: particles, contacts, sliding contacts, constraints (RigidLibrary's
bonds), floppy modes (its free pebbles), redundant constraints (its failed bonds), the
clusters' particles and constraints, the fraction of constraints in rigid clusters and in
the largest one (its ``frac`` and ``fracmax``), our fractions of contacts and particles,
whether the largest cluster spans, and the rigid skeleton's loops; then the time of
``rigid_clusters``.
"""

import argparse
import time
from pathlib import Path

import numpy as np

from mesoloop.network import ContactNetwork, read_rigidlibrary
from mesoloop.rigidity import rigid_clusters


def prajima(folder):
    pos = np.loadtxt(folder / "particle_positions.txt", delimiter=",")
    adj = np.loadtxt(folder / "Adjacency_list.txt", delimiter=",")
    mu = 0.3
    for line in (folder / "params.csv").read_text().splitlines():
        key, _, rest = line.partition(",")
        if key.strip() == "mu":
            mu = float(rest.split(",")[0])
    pos = pos[pos[:, 0] == 100]
    adj = adj[adj[:, 0] == 100]
    ids = pos[:, 1].astype(int)
    index = {int(p): k for k, p in enumerate(ids)}
    keep = (adj[:, 1] > adj[:, 2]) & (adj[:, 2] > 0)
    rows = adj[keep]
    contacts = np.array([(index[int(i)], index[int(j)]) for i, j in rows[:, 1:3]])
    ft, fn = rows[:, 3], rows[:, 4]
    with np.errstate(divide="ignore", invalid="ignore"):
        sliding = np.abs(ft) / fn > mu
    net = ContactNetwork(pos[:, 2:4], pos[:, 4], contacts, ids=ids, normal_force=fn,
                         shear_force=ft, source=str(folder))
    return net, sliding


def datasim(folder, frame):
    net = read_rigidlibrary_frame(folder, frame)
    raw = np.loadtxt(folder / f"Contact{frame}.dat")
    flag = {tuple(sorted(p)): bool(f) for p, f in zip(raw[:, :2].astype(int), raw[:, 4])}
    sliding = np.array([flag[tuple(sorted(net.ids[p]))] for p in net.contacts])
    return net, sliding


def read_rigidlibrary_frame(folder, frame):
    """One frame of a DataSimSeries folder (the reader reads a folder's last frame)."""
    import shutil
    import tempfile

    tmp = Path(tempfile.mkdtemp())
    try:
        for name in (f"PosVel{frame}.dat", f"Contact{frame}.dat", "Parameters_final.dat",
                     "posinit.dat"):
            shutil.copy(folder / name, tmp / name)
        return read_rigidlibrary(tmp)
    finally:
        shutil.rmtree(tmp)


def report(name, net, sliding=None, **options):
    t = time.perf_counter()
    rc = rigid_clusters(net, sliding=sliding, **options)
    sliding = rc.sliding
    dt = time.perf_counter() - t
    bonds = np.bincount(np.maximum(rc.contact_label, 0), weights=rc.constraints
                        * (rc.contact_label >= 0), minlength=max(rc.n_clusters, 1))
    loops = rc.skeleton_indexes(net)
    print(f"{name}: N = {net.n_particles}, contacts = {net.n_contacts}, sliding = "
          f"{int(sliding.sum())}, constraints = {rc.n_constraints}")
    print(f"  floppy modes = {rc.floppy_modes}, redundant = {rc.n_redundant}, "
          f"clusters = {rc.n_clusters}")
    print(f"  cluster particles = {rc.cluster_particles[:10].tolist()}, "
          f"constraints = {bonds[:10].astype(int).tolist()}")
    print(f"  constraint fraction in clusters = {bonds.sum() / rc.n_constraints:.4f}, "
          f"in the largest = {bonds[0] / rc.n_constraints:.4f}")
    print(f"  contact fraction = {rc.fraction_contacts:.4f}, particle fraction = "
          f"{rc.fraction_particles:.4f} ({int((rc.particle_cluster_count > 0).sum())} "
          f"particles), largest = {rc.largest_fraction:.4f}, largest spans x/y = "
          f"{bool(rc.spans_x[0]) if rc.n_clusters else None}/"
          f"{bool(rc.spans_y[0]) if rc.n_clusters else None}")
    print(f"  rigid skeleton loops: {loops['counts']}  ({dt * 1e3:.1f} ms)")
    return rc


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--data", type=Path,
                    default=Path(__file__).resolve().parents[2] / "shared" / "data"
                    / "rigidlibrary")
    args = ap.parse_args()
    rigid_clusters(ContactNetwork(np.zeros((2, 2)) + [[0, 0], [1, 0]], [0.5, 0.5],
                                  [[0, 1]]))  # compile or load the kernels
    report("DataPrajima frame 100", *prajima(args.data / "DataPrajima"))
    net = read_rigidlibrary(args.data / "DataPrajima")
    report("DataPrajima frame 100, mesoloop's reader (both directions merged, the first "
           "row's forces, |f_t| >= 0.3 f_n)", net, friction=0.3)
    report("DataSim frame 5000", *datasim(args.data / "DataSim", 5000))
    series = args.data / "DataSimSeries"
    rows = []
    for frame in range(5000, 5011):
        net, sliding = datasim(series, frame)
        rc = rigid_clusters(net, sliding=sliding)
        rows.append((frame, net.n_contacts, int(sliding.sum()), rc.floppy_modes,
                     rc.n_clusters, int(rc.cluster_particles[0]) if rc.n_clusters else 0,
                     rc.fraction_contacts, rc.fraction_particles))
    print("DataSimSeries: frame, contacts, sliding, floppy modes, clusters, largest, "
          "contact fraction, particle fraction")
    for r in rows:
        print(f"  {r[0]} {r[1]:5d} {r[2]:4d} {r[3]:5d} {r[4]:3d} {r[5]:5d} {r[6]:.4f} "
              f"{r[7]:.4f}")


if __name__ == "__main__":
    main()

"""Rigid clusters of 10,000- and 100,000-disk networks, and the slow reference beside them.

    python benchmarks/bench_rigidity.py [--sizes 10000 100000] [--reference 300 600]

The networks are the Delaunay triangulation of a jittered triangular lattice (spacing 1,
radii 0.5) with a quarter of its contacts removed at random (Z near 4.5), with the particles
in random order (as a simulation's ids lie in space) and 10 % of the contacts sliding. For
each size and game (frictional (3, 3), frictionless (2, 3)) it times ``rigid_clusters``
(pebble game, cluster decomposition, spanning, result object) after a warm-up call that
compiles or loads the kernels, best of 3 (one run above 20,000 disks). The slow reference,
the rank of the dense rigidity matrix by numpy's SVD (the one the tests use), runs on the
smaller sizes in the same run, and the ratio reference / pebble game is printed with its
floppy modes.
"""

import argparse
import time

import numpy as np
from scipy.spatial import Delaunay

from mesoloop.network import ContactNetwork
from mesoloop.rigidity import rigid_clusters


def network(n_disks, seed=1):
    rng = np.random.default_rng(seed)
    cols = int(np.ceil(np.sqrt(n_disks)))
    jj, ii = np.divmod(np.arange(n_disks), cols)
    xy = np.column_stack([ii + 0.5 * (jj % 2), jj * np.sqrt(3) / 2])
    xy += rng.uniform(-0.2, 0.2, xy.shape)
    tri = Delaunay(xy).simplices
    edges = np.unique(np.sort(np.concatenate([tri[:, [0, 1]], tri[:, [1, 2]],
                                              tri[:, [2, 0]]]), axis=1), axis=0)
    # the hull's long slivers are not contacts; a quarter of the others opens at random
    d = xy[edges[:, 1]] - xy[edges[:, 0]]
    edges = edges[(np.hypot(d[:, 0], d[:, 1]) < 1.5) & (rng.uniform(size=len(edges)) > 0.25)]
    perm = rng.permutation(n_disks)  # particle order unrelated to space
    inv = np.argsort(perm)
    contacts = inv[edges][rng.permutation(len(edges))]
    net = ContactNetwork(xy[perm], np.full(n_disks, 0.5), contacts)
    sliding = rng.uniform(size=len(contacts)) < 0.1
    return net, sliding


def dense_reference(net, sliding, frictional, seed=0):
    """Nullity of the linearised constraints, by numpy's SVD (as the tests build them).

    Frictionless: a bar along each branch. Frictional: each non-sliding contact pins the
    two disks at a random point, each sliding one is a bar through a random point along a
    random direction (the generic framework that the game counts; the disks' own contact
    points are special, see docs/rigidity.md).
    """
    rng = np.random.default_rng(seed)
    n = net.n_particles
    k = 3 if frictional else 2
    d = net.branch_vectors
    nv = d / np.hypot(d[:, 0], d[:, 1])[:, None]
    rows = []
    for c, (i, j) in enumerate(net.contacts):
        if not frictional:
            row = np.zeros(k * n)
            row[k * i:k * i + 2] = -nv[c]
            row[k * j:k * j + 2] = nv[c]
            rows.append(row)
            continue
        p = net.positions[i] + rng.uniform(-1, 1, 2) * net.radii[i]
        dirs = [rng.normal(size=2)] if sliding[c] else [np.array([1.0, 0]), np.array([0, 1.0])]
        for u in dirs:
            row = np.zeros(k * n)
            for b, sign in ((i, -1.0), (j, 1.0)):
                r = p - net.positions[b]
                row[k * b:k * b + 2] = sign * u
                row[k * b + 2] = sign * (r[0] * u[1] - r[1] * u[0])
            rows.append(row)
    return k * n - np.linalg.matrix_rank(np.array(rows))


def best(fn, repeat):
    times = []
    for _ in range(repeat):
        t = time.perf_counter()
        out = fn()
        times.append(time.perf_counter() - t)
    return min(times), out


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", type=int, nargs="+", default=[10000, 100000])
    ap.add_argument("--reference", type=int, nargs="*", default=[300, 600])
    args = ap.parse_args()
    warm, s = network(200)
    for fr in (True, False):
        rigid_clusters(warm, frictional=fr, sliding=s)
    print(f"{'disks':>8} {'contacts':>9} {'game':>6} {'pebble s':>9} {'clusters':>8} "
          f"{'largest':>8} {'floppy':>7} {'SVD s':>8} {'SVD floppy':>10} {'ratio':>7}")
    for n in sorted(set(args.reference) | set(args.sizes)):
        net, sliding = network(n)
        for fr in (True, False):
            t, rc = best(lambda: rigid_clusters(net, frictional=fr, sliding=sliding),
                         3 if net.n_particles <= 20000 else 1)
            ref_t = ref = ratio = ""
            if n in args.reference:
                ref_t, ref = best(lambda: dense_reference(net, sliding, fr), 1)
                ratio = f"{ref_t / t:7.0f}"
                ref_t = f"{ref_t:8.2f}"
            print(f"{net.n_particles:8d} {net.n_contacts:9d} {'(3,3)' if fr else '(2,3)':>6} "
                  f"{t:9.3f} {rc.n_clusters:8d} {rc.largest_fraction:8.3f} "
                  f"{rc.floppy_modes:7d} {ref_t:>8} {ref!s:>10} {ratio:>7}", flush=True)


if __name__ == "__main__":
    main()

"""Throughput of the DEM engine in the dense biaxial stage, against a plain numpy step.

Prepares a dense packing of N disks (default 10,000, the paper's sample): a random loose
placement whose radii are grown to an area fraction of 0.84 between fixed walls, then
relaxed under servo walls at 20 kPa; switches to the biaxial settings (friction 0.5, top
wall down at 0.05 m/s, side walls servo) and times

- the engine on one core (serial kernels),
- the engine on numba's threads (``--threads``, default all),
- the plain numpy reference of the same step (``tests/dem/numpy_reference.py``: vectorised
  over a pair list found once, forces gathered with ``np.bincount``, every disk checked
  against every wall), over fewer steps.

It prints particle-steps per second for each, per core for the threaded run, and the
ratios. The machine's load average is printed too: the engine's threads synchronise twice
a step, so other work on the cores slows them far more than it slows one core.

Usage: ``python benchmarks/bench_dem.py [--particles N] [--steps K] [--threads T]``
"""

import argparse
import math
import os
import sys
import time

import numba

from mesoloop.dem import DEMSystem, make_sample

# the numpy reference of the step lives with the tests (one copy), a package of the repo root
sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), os.pardir))
from tests.dem.numpy_reference import NumpyStep


def dense_packing(n, seed=0):
    pos, rad, walls = make_sample(n, 0.8e-3, 1.2e-3, packing_fraction=0.45, seed=seed)
    scale = math.sqrt(0.45 / 0.84)
    s = DEMSystem(pos * scale, rad, walls * scale, damping=0.7, friction=0.0)
    for k in range(0, 10_000, 100):
        s.radius = rad * (scale + (1 - scale) * k / 10_000)
        s.needs_rebuild = True
        s.run(100)
    s.radius = rad.copy()
    s.needs_rebuild = True
    s.set_walls(["servo"] * 4, [2e4] * 4)
    s.run(10_000)
    s.set_walls(["servo", "servo", "velocity", "velocity"], [2e4, 2e4, 0.0, -0.05])
    s.friction = 0.5
    s.run(2000)
    return s


def rate(s, steps, parallel):
    s.parallel, s.auto_threads = parallel, False  # fixed, not chosen by timing
    s.run(200)  # warm: compiled, neighbour list fresh
    t = time.perf_counter()
    s.run(steps)
    return steps * s.n / (time.perf_counter() - t)


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--particles", type=int, default=10_000)
    ap.add_argument("--steps", type=int, default=5000)
    ap.add_argument("--numpy-steps", type=int, default=100)
    ap.add_argument("--threads", type=int, default=numba.config.NUMBA_NUM_THREADS)
    args = ap.parse_args()
    print(f"load average before: {os.getloadavg()[0]:.2f} on {os.cpu_count()} cores")
    t = time.perf_counter()
    s = dense_packing(args.particles)
    me = s.measure()
    print(f"dense packing of {s.n} disks in {time.perf_counter() - t:.1f} s: Z = "
          f"{me.coordination_number:.2f}, {s.nb_j.size} listed pairs, dt = {s.dt:.3g} s")
    serial = rate(s, args.steps, False)
    numba.set_num_threads(args.threads)
    threaded = rate(s, args.steps, True)
    ref = NumpyStep(s)
    ref.step()
    t = time.perf_counter()
    for _ in range(args.numpy_steps):
        ref.step()
    ref_rate = args.numpy_steps * ref.n / (time.perf_counter() - t)
    print(f"numpy reference          : {ref_rate:.3g} particle-steps/s")
    print(f"engine, 1 core           : {serial:.3g} particle-steps/s  "
          f"({serial / ref_rate:.1f}x numpy)")
    print(f"engine, {args.threads} threads        : {threaded:.3g} particle-steps/s  "
          f"({threaded / args.threads:.3g} per core, {threaded / ref_rate:.1f}x numpy, "
          f"{threaded / serial:.2f}x 1 core)")
    print(f"load average after: {os.getloadavg()[0]:.2f}")


if __name__ == "__main__":
    main()

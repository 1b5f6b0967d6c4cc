"""Threads against one core, on free cores and beside a busy process, side by side.

    python benchmarks/bench_threads.py [--particles 10000] [--steps 3000] [--reps 5]
                                       [--contacts 300000]

Times, in this one run and in turns (so that a change of the machine's load falls on all
of them alike), with medians over ``--reps``:

1. the DEM engine's damped biaxial step on a dense packing (``bench_dem.dense_packing``,
   the paper's 10,000 disks by default): one core (``parallel=False``), threads held
   (``parallel=True, auto_threads=False``) and ``threads = "auto"`` (the engine timing
   both and taking the faster, as a run does by default);
2. the same three for FIRE (``DEMSystem.relax``) from the same packing;
3. ``find_loops`` on a planar network (``bench_network.planar_network``) on numba's
   threads and on one (``numba.set_num_threads(1)``).

first on the cores as they are, then with one busy process beside (``python -c "while
True: pass"``, started for that half and stopped after). Prints each median, the ratios
to one core, and the load average; targets (2 cores): threads >= 1.8x one core when free,
>= 0.9x beside the busy process.
"""

import argparse
import os
import statistics
import subprocess
import sys
import time

import numba
import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, HERE)

from bench_dem import dense_packing  # noqa: E402
from bench_network import planar_network  # noqa: E402

from mesoloop import _threads  # noqa: E402
from mesoloop.dem import DEMSystem  # noqa: E402

MODES = {"one core": (False, False), "threads": (True, False), "auto": (True, True)}


def dem_times(state, steps, reps, relax):
    """Median seconds of ``steps`` steps for each of MODES, in turns."""
    systems = {}
    for name, (parallel, auto) in MODES.items():
        s = DEMSystem.from_state_dict(state)
        s.parallel, s.auto_threads = parallel, auto
        if relax:
            s.set_walls(["servo"] * 4, [2e4] * 4)
        # warm: loaded, lists fresh, and auto past its first choice (half a second)
        (s.relax if relax else s.run)(max(steps, 1000))
        systems[name] = s
    times = {name: [] for name in MODES}
    for _ in range(reps):
        for name, s in systems.items():
            t = time.perf_counter()
            (s.relax if relax else s.run)(steps)
            times[name].append(time.perf_counter() - t)
    chosen = systems["auto"].thread_choices()
    return {k: statistics.median(v) for k, v in times.items()}, chosen


def loops_times(net, reps):
    from mesoloop.network import ContactNetwork, find_loops

    full = numba.get_num_threads()
    times = {"one core": [], "threads": []}
    for _ in range(reps):
        for name, n in (("one core", 1), ("threads", full)):
            numba.set_num_threads(n)
            fresh = ContactNetwork(*net)
            t = time.perf_counter()
            find_loops(fresh)
            times[name].append(time.perf_counter() - t)
    numba.set_num_threads(full)
    return {k: statistics.median(v) for k, v in times.items()}


def show(label, times, chosen=None):
    base = times["one core"]
    parts = [f"{k} {v:.3f} s ({base / v:.2f}x)" for k, v in times.items()]
    print(f"  {label:<22} " + ", ".join(parts))
    if chosen:
        print(f"  {'':<22} auto: {chosen['steps_threaded']} steps on threads, "
              f"{chosen['steps_serial']} on one core, {len(chosen['choices'])} choices")


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--particles", type=int, default=10_000)
    ap.add_argument("--steps", type=int, default=3000)
    ap.add_argument("--reps", type=int, default=5)
    ap.add_argument("--contacts", type=int, default=300_000)
    ap.add_argument("--only", choices=("free", "busy"), default=None,
                    help="Time one half only (e.g. the free half under `chrt -f 10` where "
                         "other work on the machine cannot be stopped).")
    args = ap.parse_args()
    _threads.prefer_openmp()
    print(f"{os.cpu_count()} cores, numba {numba.__version__}, "
          f"{numba.get_num_threads()} threads; load average {os.getloadavg()[0]:.2f}")
    t = time.perf_counter()
    s = dense_packing(args.particles)
    state = s.state_dict()
    xy, e = planar_network(args.contacts)
    net = (xy, np.full(len(xy), 0.3e-3), e)
    loops_times(net, 1)  # warm
    print(f"dense packing of {s.n} disks and a network of {len(e)} contacts in "
          f"{time.perf_counter() - t:.0f} s; {numba.threading_layer()} threads")
    results = {}
    halves = {None: (False, True), "free": (False,), "busy": (True,)}[args.only]
    for busy in halves:
        proc = None
        if busy:
            proc = subprocess.Popen([sys.executable, "-c", "while True: pass"])
            time.sleep(0.5)
        try:
            print(f"{'beside one busy process' if busy else 'cores as they are'} "
                  f"(load average {os.getloadavg()[0]:.2f}):")
            damped, chosen = dem_times(state, args.steps, args.reps, relax=False)
            show(f"DEM, {args.steps} steps", damped, chosen)
            fire, chosen_f = dem_times(state, args.steps // 2, args.reps, relax=True)
            show(f"FIRE, {args.steps // 2} steps", fire, chosen_f)
            loops = loops_times(net, args.reps)
            show("find_loops", loops)
            results[busy] = damped, fire, loops
        finally:
            if proc is not None:
                proc.kill()
                proc.wait()
    print("ratios to one core (targets: >= 1.8x free, >= 0.9x beside a busy process):")
    for busy, (damped, fire, loops) in results.items():
        where = "busy" if busy else "free"
        print(f"  {where}: DEM threads {damped['one core'] / damped['threads']:.2f}x, "
              f"auto {damped['one core'] / damped['auto']:.2f}x; FIRE threads "
              f"{fire['one core'] / fire['threads']:.2f}x, auto "
              f"{fire['one core'] / fire['auto']:.2f}x; find_loops "
              f"{loops['one core'] / loops['threads']:.2f}x")
    print(f"load average after: {os.getloadavg()[0]:.2f}")


if __name__ == "__main__":
    main()

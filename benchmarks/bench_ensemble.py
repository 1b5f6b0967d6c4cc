"""Members at a time: ``mesoloop ensemble --jobs 2`` against ``--jobs 1``, side by side.

    python benchmarks/bench_ensemble.py [--seeds 4] [--set KEY=VALUE ...] [--keep DIR]

Runs the same ensemble (the demo preset, ``--seeds`` members, plus any ``--set``) twice in
this one run, each a fresh ``mesoloop ensemble`` command in its own folder: once with
``--jobs 1`` and once with ``--jobs 2``, and prints both wall times and their ratio. A
warm-up member first compiles (or loads) the numba kernels, so that neither timing pays
for it. The two ensembles' results are compared byte for byte as well.

The ratio is bounded by the cores that are free: on a machine shared with other work it
says less than on an idle one (say so with the numbers). It is bounded too by what two
busy cores give together on this machine (virtual cores share their host's caches, memory
and clock): the same CPU-bound loop run twice one after the other and then in two processes
at once gives that ceiling, printed beside the ratio.
"""

import argparse
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

SRC = Path(__file__).resolve().parents[1] / "src"
RESULTS = ("indexes.csv", "bands.csv", "states.csv", "claims.csv", "sweep_states.csv")


def ensemble(out, jobs, seeds, sets):
    cmd = [sys.executable, "-m", "mesoloop", "ensemble", "--preset", "demo", "--seeds",
           str(seeds), "--jobs", str(jobs), "--no-progress", "-o", str(out)]
    for s in sets:
        cmd += ["--set", s]
    env = {**os.environ, "PYTHONPATH": str(SRC)}
    t0 = time.perf_counter()
    subprocess.run(cmd, check=True, env=env, stdout=subprocess.DEVNULL)
    return time.perf_counter() - t0


BUSY = "x = 0\nfor i in range(25_000_000):\n    x += i\n"


def ceiling():
    """Two processes at once against the same two one after the other (a CPU-bound loop),
    the median of three rounds."""
    def timed(n_at_once):
        t0 = time.perf_counter()
        procs = [subprocess.Popen([sys.executable, "-c", BUSY]) for _ in range(n_at_once)]
        for p in procs:
            p.wait()
        return time.perf_counter() - t0
    # median of three rounds: one round of a few seconds moves with the machine
    rounds = sorted((timed(1) + timed(1)) / timed(2) for _ in range(3))
    return rounds[1]


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=4)
    ap.add_argument("--set", dest="sets", action="append", default=[])
    ap.add_argument("--keep", default=None, help="Keep the ensembles in this folder.")
    a = ap.parse_args()
    root = Path(a.keep) if a.keep else Path(tempfile.mkdtemp(prefix="bench-ensemble-"))
    root.mkdir(parents=True, exist_ok=True)
    print(f"cores: {len(os.sched_getaffinity(0))}, load average: "
          f"{', '.join(f'{x:.1f}' for x in os.getloadavg())}")
    ensemble(root / "warmup", 1, 1, a.sets)
    t1 = ensemble(root / "jobs1", 1, a.seeds, a.sets)
    print(f"--jobs 1: {t1:.1f} s for {a.seeds} members")
    t2 = ensemble(root / "jobs2", 2, a.seeds, a.sets)
    print(f"--jobs 2: {t2:.1f} s for {a.seeds} members")
    same = all((root / "jobs1" / f).read_bytes() == (root / "jobs2" / f).read_bytes()
               for f in RESULTS)
    print(f"ratio jobs1 / jobs2: {t1 / t2:.2f}x; results byte-identical: {same}")
    c = ceiling()
    print(f"this machine's ceiling (a CPU-bound loop, 2 processes at once against one after "
          f"the other): {c:.2f}x; the ensemble reaches {t1 / t2 / c:.0%} of it")
    print(f"load average after: {', '.join(f'{x:.1f}' for x in os.getloadavg())}")


if __name__ == "__main__":
    main()

"""What the measures beside the loops add to ``mesoloop analyse``, against the loops alone.

On the snapshots of a run directory (e.g. ``mesoloop simulate --preset demo -o RUN``) it
times, snapshot by snapshot and interleaved so that the machine's load falls on both alike,

- the loops alone: ``analyse_snapshot`` with the images (what ``--measures loops`` does),
- each measure on the same snapshot: ``rigidity``, ``chains`` (the snapshot read once more,
  as the worker has it already), and the ``transitions`` from the snapshot before (its
  loop table read back and tracked, as :func:`mesoloop.pipeline.analyse_run` does),

in CPU seconds of this process (``time.process_time``), repeated ``--repeats`` times (the
least of each kept). It prints each measure's time over the loops' time. Nothing is
written to the run directory: the loop tables go to a temporary folder.

Usage: ``python benchmarks/bench_measures.py RUN [--repeats 3] [--no-images]``
"""

import argparse
import os
import sys
import tempfile
import time
from pathlib import Path

import numpy as np


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("run", type=Path)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--no-images", action="store_true")
    args = ap.parse_args()

    from mesoloop import rundir
    from mesoloop._measures import read_walks, run_friction, snapshot_columns
    from mesoloop.network import read_snapshot
    from mesoloop.pipeline import analyse_snapshot, list_snapshots
    from mesoloop.transitions import track_loops

    paths = list_snapshots(args.run)
    friction = run_friction(args.run)
    have_rigidity = True
    try:
        import mesoloop.rigidity  # noqa: F401
    except ImportError:
        have_rigidity = False
    cost = {"loops": 0.0, "rigidity": 0.0, "chains": 0.0, "transitions": 0.0}
    with tempfile.TemporaryDirectory() as tmp:
        loops_dir = Path(tmp) / rundir.LOOPS_DIR
        loops_dir.mkdir()
        # warm-up: the kernels compile once, outside the timings
        net = read_snapshot(paths[0])
        analyse_snapshot(paths[0], images=not args.no_images, loops_dir=loops_dir)
        snapshot_columns(net, ("chains", "rigidity") if have_rigidity else ("chains",),
                         friction)
        for name in cost:
            best = []
            for _ in range(args.repeats):
                total = 0.0
                prev = None
                for p in paths:
                    t0 = time.process_time()
                    if name == "loops":
                        analyse_snapshot(p, images=not args.no_images, loops_dir=loops_dir)
                    elif name in ("chains", "rigidity"):
                        if name == "rigidity" and not have_rigidity:
                            break
                        snapshot_columns(read_snapshot(p), (name,), friction)
                    else:
                        arrays = rundir.read_snapshot_arrays(p)
                        walks = read_walks(loops_dir / f"{p.stem}_{rundir.GRAPH}.csv",
                                           len(arrays["radius"]))
                        if prev is not None:
                            track_loops(prev[0], walks, prev[1], arrays["contacts"],
                                        check=False)
                        prev = (walks, arrays["contacts"])
                    total += time.process_time() - t0
                best.append(total)
            cost[name] = min(best)
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    print(f"{len(paths)} snapshots of {args.run}, images {'off' if args.no_images else 'on'}; "
          f"load average {load:.1f} on {os.cpu_count()} cores; CPU s (least of "
          f"{args.repeats})")
    base = cost["loops"]
    print(f"  loops (the peer)   {base:8.3f} s")
    for name in ("rigidity", "chains", "transitions"):
        if name == "rigidity" and not have_rigidity:
            print("  rigidity           (mesoloop.rigidity not installed)")
            continue
        print(f"  {name:<18} {cost[name]:8.3f} s   {cost[name] / base:6.3f} x the loops")
    extra = sum(v for k, v in cost.items() if k != "loops")
    print(f"  all three          {extra:8.3f} s   {extra / base:6.3f} x the loops "
          f"(analyse {100 * extra / base:.1f} % slower)")
    return 0


if __name__ == "__main__":
    np.seterr(all="ignore")
    sys.exit(main())

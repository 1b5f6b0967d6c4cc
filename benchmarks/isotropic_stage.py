"""The isotropic stage two ways, damped (PFC's) and FIRE, on the same seeds.

For each seed, the paper preset's protocol at N disks (default 2,000) runs through its
isotropic stage once with ``protocol.isotropic_relaxation = "damped"`` and once with
``"fire"`` (then 0.05 % of biaxial strain, to close the run). From each run it takes the
steps of the stage after the radius growth (``simulation.json``), its wall time, and from
the packing at the end of the stage (snapshot 0): the area fraction, Z (2 contacts / N),
the mechanical Z (rattlers removed), the rattler fraction and the number fractions of L3,
L4, L5 and L6+ (faces of the contact graph, ``sides``).

It prints one row per run, then per preparation the mean and the seed-to-seed spread
(sd, min-max) of each measure, the ratio of the mean step counts, and for each measure
whether the FIRE packings' mean lies within the damped packings' seed-to-seed range and
within one sd of their mean (the test of "a packing of the same kind").

Each run is its own process on serial kernels; ``--jobs`` of them at a time.

Usage: ``python benchmarks/isotropic_stage.py [--particles N] [--seeds 1 2 3 4 5]
[--jobs 2] [--markdown FILE]``
"""

import argparse
import json
import os
import statistics
import sys
import tempfile
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

MEASURES = ("phi", "Z", "Zm", "rattlers", "L3", "L4", "L5", "L6+")
WAYS = ("damped", "fire")


def one_run(args):
    n, seed, way = args
    os.environ["NUMBA_NUM_THREADS"] = "1"
    from mesoloop import fabric
    from mesoloop.config import preset, replace_values
    from mesoloop.dem import run_biaxial
    from mesoloop.indexes import loop_indexes
    from mesoloop.network import find_loops, rattler_mask, read_snapshot

    strain = 0.0005
    cfg = replace_values(preset("paper"), {
        "sample": {"n_particles": n, "seed": seed},
        "integration": {"threads": "no"},
        "protocol": {"isotropic_relaxation": way, "max_axial_strain": strain},
        "records": {"history_every": strain, "snapshot_every_fine": strain,
                    "snapshot_fine_until": strain, "snapshot_every_coarse": strain}})
    with tempfile.TemporaryDirectory() as tmp:
        run = Path(tmp) / "run"
        run_biaxial(cfg, run)
        meta = json.loads((run / "simulation.json").read_text())
        net = read_snapshot(run / "snapshots" / "00000.npz")
        loops = find_loops(net)
    contacts, radius = net.contacts, net.radii
    frac = loop_indexes(loops.sides, loops.area)["number_fraction"]
    return {
        "seed": seed, "way": way, "steps": meta["steps"]["isotropic"],
        "seconds": meta["wall_time_s"]["isotropic"],
        "phi": fabric.area_fraction(radius, net.meta["walls"]),
        "Z": 2.0 * contacts.shape[0] / n,
        "Zm": fabric.mechanical_coordination_number(contacts, n),
        "rattlers": float(rattler_mask(contacts, n).mean()),
        **{k: frac[k] for k in ("L3", "L4", "L5", "L6+")},
    }


def spread(values):
    return (statistics.fmean(values), statistics.stdev(values) if len(values) > 1 else 0.0,
            min(values), max(values))


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--particles", type=int, default=2000)
    ap.add_argument("--seeds", type=int, nargs="+", default=[1, 2, 3, 4, 5])
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--markdown", help="also write the tables, as Markdown, to this file")
    args = ap.parse_args(argv)
    tasks = [(args.particles, s, w) for s in args.seeds for w in WAYS]
    lines = []

    def say(text=""):
        print(text, flush=True)
        lines.append(text)

    say(f"isotropic stage, paper preset, {args.particles} disks, seeds {args.seeds}, load "
        f"{os.getloadavg()[0]:.2f}")
    say()
    say("| preparation | seed | steps after growth | s | phi | Z | Z mech | rattlers | L3 | L4 "
        "| L5 | L6+ |")
    say("| --- | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: |")
    rows = []
    with ProcessPoolExecutor(args.jobs) as pool:
        for r in pool.map(one_run, tasks):
            rows.append(r)
            say(f"| {r['way']} | {r['seed']} | {r['steps']:,} | {r['seconds']:.0f} | "
                f"{r['phi']:.4f} | {r['Z']:.3f} | {r['Zm']:.3f} | {r['rattlers']:.3f} | "
                + " | ".join(f"{r[k]:.3f}" for k in ("L3", "L4", "L5", "L6+")) + " |")
    say()
    say("| measure | damped mean (sd) [min, max] | FIRE mean (sd) [min, max] | FIRE mean in the "
        "damped range | within 1 sd |")
    say("| --- | --- | --- | --- | --- |")
    by = {w: [r for r in rows if r["way"] == w] for w in WAYS}
    ok_all = True
    for m in ("steps",) + MEASURES:
        d = spread([r[m] for r in by["damped"]])
        f = spread([r[m] for r in by["fire"]])
        fmt = "{:,.0f}" if m == "steps" else "{:.4f}"

        def cell(x, fmt=fmt):
            return f"{fmt.format(x[0])} ({fmt.format(x[1])}) [{fmt.format(x[2])}, " \
                   f"{fmt.format(x[3])}]"

        if m == "steps":
            say(f"| {m} | {cell(d)} | {cell(f)} | | |")
            continue
        in_range = d[2] <= f[0] <= d[3]
        in_sd = abs(f[0] - d[0]) <= d[1]
        ok_all &= in_range and in_sd
        say(f"| {m} | {cell(d)} | {cell(f)} | {'yes' if in_range else 'NO'} | "
            f"{'yes' if in_sd else 'NO'} |")
    ds = statistics.fmean(r["steps"] for r in by["damped"])
    fs = statistics.fmean(r["steps"] for r in by["fire"])
    dt = statistics.fmean(r["seconds"] for r in by["damped"])
    ft = statistics.fmean(r["seconds"] for r in by["fire"])
    say()
    say(f"mean steps of the stage after the growth: damped {ds:,.0f}, FIRE {fs:,.0f}: "
        f"ratio {ds / fs:.2f}; wall time ratio {dt / ft:.2f}")
    say("every measure of the FIRE packings within the damped seed-to-seed spread: "
        + ("yes" if ok_all else "NO"))
    if args.markdown:
        Path(args.markdown).write_text("\n".join(lines) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())

"""The loading response after the two isotropic preparations, damped and FIRE, seed by seed.

For each seed, the paper preset's protocol at N disks (default 2,000) runs once with
``protocol.isotropic_relaxation = "damped"`` and once with ``"fire"``, each through the
biaxial stage up to ``--strain`` (default 2.5 %, past the peak; a history row every
0.05 %). From each run it takes:

- of the loading: the peak of q/sigma3 (the walls: top wall against the mean of the side
  walls) and its strain, the mean of q/sigma3 over the rows from 0.5 % on (the plateau, less
  at the mercy of one row's fluctuation than the peak), the peak of the Love stress ratio
  (love_yy - love_xx) / love_xx, q/sigma3 at 0.1 % and the volumetric strain at 2 %;
- of the state the isotropic stage leaves (just before the biaxial stage starts): the box
  (H, W) and the deviatoric strain of the stage ln(H/H_g) - ln(W/W_g) from the box of the
  end of the growth, the area fraction, Z, the normal forces' coefficient of variation and
  the fraction of contacts below 0.1 of the mean force, the contact fabric's yy component,
  the unbalanced ratio and the disks' kinetic energy.

It prints one row per seed (damped / FIRE), then for every quantity the mean of each
preparation and the paired difference FIRE - damped: its mean, its standard error and t
(mean over standard error; |t| above about 2 is a difference the seeds resolve).

Each run is its own process on serial kernels; ``--jobs`` of them at a time.

Usage: ``python benchmarks/isotropic_loading.py [--particles N] [--seeds 1 2 3 4 5]
[--strain 0.025] [--jobs 2] [--markdown FILE]``
"""

import argparse
import math
import os
import statistics
import sys
import tempfile
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

WAYS = ("damped", "fire")
LOADING = ("peak", "peak_at", "plateau", "love_peak", "q_0.1%", "eps_v_2%")
STATE = ("H", "W", "deviatoric", "phi", "Z", "fn_cv", "fn_weak", "fabric_yy", "unbalanced",
         "kinetic")


def one_run(args):
    n, seed, way, strain = args
    os.environ["NUMBA_NUM_THREADS"] = "1"
    import numpy as np

    from mesoloop import fabric
    from mesoloop.config import preset, replace_values
    from mesoloop.dem import biaxial
    from mesoloop.dem.sample import make_sample

    cfg = replace_values(preset("paper"), {
        "sample": {"n_particles": n, "seed": seed},
        "integration": {"threads": "no"},
        "protocol": {"isotropic_relaxation": way, "max_axial_strain": strain},
        "records": {"history_every": 0.0005, "snapshot_every_fine": strain,
                    "snapshot_fine_until": strain, "snapshot_every_coarse": strain}})
    state = {}
    start = biaxial._Driver.start_biaxial

    def look(driver):
        # the state the isotropic stage leaves, before the biaxial stage sets its walls
        sysm = driver.system
        me = sysm.measure(cfg.contact.prep_friction)
        fn, w = me.normal_force, sysm.walls
        state.update(
            H=w[3] - w[2], W=w[1] - w[0], phi=fabric.area_fraction(sysm.radius, w),
            Z=2.0 * me.contacts.shape[0] / n, fn_cv=float(fn.std() / fn.mean()),
            fn_weak=float((fn < 0.1 * fn.mean()).mean()),
            fabric_yy=fabric.fabric_measures(sysm.position, me.contacts, fn)["fabric_yy"],
            unbalanced=me.unbalanced_ratio,
            kinetic=float(0.5 * np.sum(sysm.mass * (sysm.velocity ** 2).sum(axis=1))))
        start(driver)

    biaxial._Driver.start_biaxial = look  # a pool process runs one task after another
    try:
        with tempfile.TemporaryDirectory() as tmp:
            h = biaxial.run_biaxial(cfg, Path(tmp) / "run").history
    finally:
        biaxial._Driver.start_biaxial = start
    b = h[h.stage == "biaxial"]
    e = b.axial_strain.to_numpy()
    r = (b.q / b.sigma3).to_numpy()
    love = ((b.love_yy - b.love_xx) / b.love_xx).to_numpy()
    s = cfg.sample
    _, _, walls = make_sample(n, s.d_min, s.d_max, aspect_ratio=s.aspect_ratio,
                              packing_fraction=s.initial_packing_fraction, seed=seed)
    grown = walls * math.sqrt(s.initial_packing_fraction / cfg.protocol.growth_packing_fraction)
    state["deviatoric"] = (math.log(state["H"] / (grown[3] - grown[2]))
                           - math.log(state["W"] / (grown[1] - grown[0])))
    i = int(np.argmax(r))
    return {"seed": seed, "way": way, "peak": float(r[i]), "peak_at": float(e[i]),
            "plateau": float(r[e >= 0.005].mean()), "love_peak": float(love.max()),
            "q_0.1%": float(np.interp(0.001, e, r)),
            "eps_v_2%": float(np.interp(0.02, e, b.volumetric_strain.to_numpy())), **state}


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--particles", type=int, default=2000)
    ap.add_argument("--seeds", type=int, nargs="+", default=[1, 2, 3, 4, 5])
    ap.add_argument("--strain", type=float, default=0.025)
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--markdown", help="also write the tables, as Markdown, to this file")
    args = ap.parse_args(argv)
    lines = []

    def say(text=""):
        print(text, flush=True)
        lines.append(text)

    tasks = [(args.particles, s, w, args.strain) for s in args.seeds for w in WAYS]
    with ProcessPoolExecutor(args.jobs) as pool:
        rows = list(pool.map(one_run, tasks))
    by = {(r["seed"], r["way"]): r for r in rows}
    say(f"loading after the isotropic stage, paper preset, {args.particles} disks, seeds "
        f"{args.seeds}, to {args.strain:.2%}; load {os.getloadavg()[0]:.2f}")
    say()
    cols = ("peak", "peak_at", "plateau", "love_peak", "deviatoric", "fn_cv", "fn_weak",
            "fabric_yy")
    say("| seed | " + " | ".join(f"{c} damped / FIRE" for c in cols) + " |")
    say("| ---: |" + " ---: |" * len(cols))
    for s in args.seeds:
        d, f = by[(s, "damped")], by[(s, "fire")]
        say(f"| {s} | " + " | ".join(f"{d[c]:.4g} / {f[c]:.4g}" for c in cols) + " |")
    say()
    say("| quantity | damped mean | FIRE mean | FIRE - damped: mean | se | t |")
    say("| --- | ---: | ---: | ---: | ---: | ---: |")
    for c in LOADING + STATE:
        diff = [by[(s, "fire")][c] - by[(s, "damped")][c] for s in args.seeds]
        m = statistics.fmean(diff)
        se = statistics.stdev(diff) / math.sqrt(len(diff)) if len(diff) > 1 else math.nan
        dm = statistics.fmean(by[(s, "damped")][c] for s in args.seeds)
        fm = statistics.fmean(by[(s, "fire")][c] for s in args.seeds)
        t = m / se if se > 0 else math.nan
        say(f"| {c} | {dm:.4g} | {fm:.4g} | {m:+.3g} | {se:.2g} | {t:+.2f} |")
    if args.markdown:
        Path(args.markdown).write_text("\n".join(lines) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())

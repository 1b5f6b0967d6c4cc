"""The built-in engine and the LAMMPS engine side by side: the same packing, the same steps.

::

    python benchmarks/dem_vs_lammps.py [--particles 10000] [--steps 2000] [--no-2rank]

Needs the ``lammps`` extra (``pip install "mesoloop[lammps]"``); without it the script says
so and exits with status 2. What it does:

1. a dense packing of ``--particles`` disks (``bench_dem.dense_packing``: diameters 0.8-1.2
   mm, radius growth and servo walls in the built-in engine), switched to one kn = 1e8 N/m
   for every contact (the constant stiffness mode, so both engines have exactly one model);
2. from that state, both engines with the biaxial settings (side walls servo at 20 kPa with
   the PI term, top wall down at 0.05 m/s, friction 0.5, damping 0.7, the same time step):
   200 steps to warm up, then ``--steps`` timed steps, for the built-in engine on one core
   (serial kernels), :class:`mesoloop.dem.lammps.LammpsEngine` on 1 MPI rank in this process,
   and on 2 ranks under the mpich wheel's mpiexec (this script again, in ``--worker`` mode);
3. prints particle-steps per second and, as its last line, JSON with
   ``mesoloop_particle_steps_per_s``, ``lammps_particle_steps_per_s`` (1 rank),
   ``lammps_2rank_particle_steps_per_s``, ``ratio`` (built-in over LAMMPS on 1 rank),
   ``n_particles``, ``steps``, and the load average before and after.

Nothing is asserted; the machine may be shared, so the load average is printed.

``--scaling [--particles 10000 100000] [--steps 1000] [--ranks 1 2] [--repeat 2]`` instead
times, for each size, the LAMMPS engine (biaxial settings as above, the servo inside LAMMPS)
against a plain LAMMPS input of the same model (:func:`plain_commands`: the same pair style
and coefficients, ``nve/sphere``, ``enforce2d``, ``damping/cundall``, two static ``fix
wall/gran`` plane pairs, LAMMPS's default neighbour and sorting settings, the same skin and
step) and against that input with the walls a user can move (:func:`region_walls`: four
``fix wall/gran/region``, the top one moving), each on every number of ``--ranks`` (the
latter on 1) under the mpich wheel's mpiexec, one after the
other, ``--repeat`` times in turn (so that a change of the load hits both alike). Every run
prints LAMMPS's own timing breakdown (Pair, Neigh, Comm, Modify, Other: min/avg/max over the
ranks) and its atom, ghost-atom and neighbour counts per rank; the JSON's ``engine_over_plain``
is the engine's rate over the plain input's on 1 rank, ``two_over_one`` the engine's 2-rank
rate over its 1-rank one. Sizes above ``--base`` disks (10,000) are tiles of the dense packing
of ``--base`` disks (the copies side by side; a dense packing of 100,000 disks of its own takes
the built-in engine ten times as long as one of 10,000). ``--sort-check`` adds the engine with LAMMPS's
atom sorting on (``atom_modify sort 1000``) on 1 rank. With more than one rank, each round
starts by timing what two CPU-bound processes get at once against one after the other
(``bench_ensemble.ceiling``; the JSON's ``two_process_ceiling``): the bound of the round's
2-rank speed-ups on this machine at that time.

``--validate [--velocity V] [--packing NPZ] [--plot PNG] [--perturbed 3]`` instead runs both
engines from one isotropic packing of ``--particles`` disks through the biaxial loading to
``--strain`` (top wall at ``V`` m/s, default the paper's 0.05), the built-in engine again from
the packing perturbed by 1e-9 d_min, ``--perturbed`` times (its spread: the noise floor) and LAMMPS also on 2 ranks (unless
``--no-2rank``), and prints the RMS differences of q/sigma3 (walls and Love stress) and of
the volumetric strain in % of their peaks, as JSON on its last line; ``--plot`` draws the
curves (the figures of docs/dem.md).
"""

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time

import numpy as np

KN = 1.0e8
SIGMA0 = 2.0e4
OPTIONS = dict(density=2650.0, thickness=1.0, stiffness_mode="constant", kn=KN,
               stiffness_ratio=4.0 / 3.0, friction=0.5, wall_friction=0.0, damping=0.7)
WALLS = (["servo", "servo", "velocity", "velocity"], [SIGMA0, SIGMA0, 0.0, -0.05], [50, 50, 0, 0])


def packing(n, path):
    """The dense packing of ``bench_dem`` in the constant mode, saved to ``path``."""
    sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
    from bench_dem import dense_packing
    s = dense_packing(n)
    np.savez(path, position=s.position, radius=s.radius, walls=s.walls, dt=s.dt)


def timed(engine, steps):
    """Particle-steps per second of wall-clock time and of this process's CPU time."""
    engine.set_walls(*WALLS)
    engine.run(200)
    t, c = time.perf_counter(), time.process_time()
    engine.run(steps)
    return (engine.n * steps / (time.perf_counter() - t),
            engine.n * steps / (time.process_time() - c))


def lammps_rate(path, steps):
    from mesoloop.dem.lammps import LammpsEngine
    d = np.load(path)
    e = LammpsEngine(d["position"], d["radius"], d["walls"], dt=float(d["dt"]), **OPTIONS)
    try:
        return timed(e, steps), e.n_ranks
    finally:
        e.close()


def tiled_packing(n, base, path):
    """``n`` disks as copies of the dense packing of ``base`` disks, side by side in a grid.

    The copies' walls are taken away: disks that leaned on a wall lean on the next copy's
    disks (the overlaps at the seams are the walls' own, about 2e-7 m here). The grid of
    n / base copies whose shape is nearest the base packing's is chosen.
    """
    copies = int(round(n / base))
    if copies * base != n:
        raise SystemExit(f"--particles {n} is not a multiple of --base {base}")
    sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
    from bench_dem import dense_packing
    s = dense_packing(base)
    w = s.walls
    width, height = w[1] - w[0], w[3] - w[2]
    grids = [(nx, copies // nx) for nx in range(1, copies + 1) if copies % nx == 0]
    nx, ny = min(grids, key=lambda g: abs(np.log(g[1] * height / (g[0] * width))
                                          - np.log(height / width)))
    pos = np.concatenate([s.position + [i * width, j * height]
                          for j in range(ny) for i in range(nx)])
    rad = np.tile(s.radius, copies)
    walls = np.array([w[0], w[0] + nx * width, w[2], w[2] + ny * height])
    np.savez(path, position=pos, radius=rad, walls=walls, dt=s.dt)


def plain_commands(d):
    """A plain LAMMPS input of the model, as a user would write it (the atoms come after).

    The same contact law and coefficients as the engine (constant kn), the same masses, skin
    and time step, ``damping/cundall``; the walls as two static ``fix wall/gran`` plane
    pairs (``fix wall/gran`` takes no moving plane: its ``wiggle`` and ``shear`` are the only
    motions); LAMMPS's default neighbour settings and atom sorting.
    """
    from mesoloop.dem.engine import check_parameters
    from mesoloop.dem.interface import EngineParameters
    rad, w = d["radius"], [float(x) for x in d["walls"]]
    prm = EngineParameters.given(None, dt=float(d["dt"]), **OPTIONS)
    _, _, skin = check_parameters(rad, prm, source="plain")
    width, height = w[1] - w[0], w[3] - w[2]
    margin = max(0.5 * max(width, height), 20.0 * float(rad.max()))
    box = [float(x) for x in (w[0] - margin, w[1] + margin, w[2] - margin, w[3] + margin)]
    kn, ks = KN, KN / OPTIONS["stiffness_ratio"]
    mu = OPTIONS["friction"]
    wall = (f"wall/gran granular hooke {kn!r} 0.0 tangential linear_history {ks!r} 0.0 0.0 "
            "damping velocity")
    head = ["units si", "dimension 2", "atom_style sphere", "atom_modify map array",
            "boundary f f p", "newton on",
            f"region box block {box[0]!r} {box[1]!r} {box[2]!r} {box[3]!r} -0.5 0.5 units box",
            "create_box 1 box"]
    model = ["pair_style granular",
             f"pair_coeff * * hooke {kn!r} 0.0 tangential linear_history {ks!r} 0.0 {mu!r} "
             "damping velocity",
             "comm_modify vel yes", f"neighbor {skin!r} bin", f"timestep {float(d['dt'])!r}",
             "fix 1 all nve/sphere disc", "fix 2 all enforce2d",
             f"fix 3 all {wall} xplane {w[0]!r} {w[1]!r}",
             f"fix 4 all {wall} yplane {w[2]!r} {w[3]!r}",
             f"fix 5 all damping/cundall {OPTIONS['damping']!r} {OPTIONS['damping']!r}"]
    return head, model


def region_walls(d):
    """The plain input's walls as a user moves them: four ``fix wall/gran/region`` on plane
    regions (the side walls still, the top one down at the loading speed), in place of the
    two static plane pairs; the commands after :func:`plain_commands`'s."""
    w = [float(x) for x in d["walls"]]
    kn, ks = KN, KN / OPTIONS["stiffness_ratio"]
    model = (f"granular hooke {kn!r} 0.0 tangential linear_history {ks!r} 0.0 0.0 "
             "damping velocity")
    speed = -WALLS[1][3]
    lines = ["unfix 5", "unfix 4", "unfix 3", "variable still equal 0.0",
             f"variable down equal -{speed!r}*step*{float(d['dt'])!r}"]
    planes = [(f"{w[0]!r} 0 0 1 0 0", "v_still NULL NULL"),
              (f"{w[1]!r} 0 0 -1 0 0", "v_still NULL NULL"),
              (f"0 {w[2]!r} 0 0 1 0", "NULL v_still NULL"),
              (f"0 {w[3]!r} 0 0 -1 0", "NULL v_down NULL")]
    for i, (plane, move) in enumerate(planes):
        lines += [f"region rw{i} plane {plane} side in move {move} units box",
                  f"fix w{i} all wall/gran/region {model} region rw{i} contacts"]
    return lines + [f"fix 5 all damping/cundall {OPTIONS['damping']!r} {OPTIONS['damping']!r}"]


def _plain(d, comm, regions=False):
    """The plain input in a LAMMPS instance of its own, the disks of ``d`` in it (with
    ``regions``, :func:`region_walls`)."""
    from mesoloop.dem import _mpi
    lammps, _ = _mpi.load()
    lmp = lammps.lammps(cmdargs=["-log", "none", "-screen", "none", "-nocite"], comm=comm)
    head, model = plain_commands(d)
    lmp.commands_list(head)
    n = d["radius"].size
    x3 = np.zeros((n, 3))
    x3[:, :2] = d["position"]
    lmp.create_atoms(n, list(range(1, n + 1)), [1] * n, x3.ravel().tolist())
    mass = OPTIONS["density"] * np.pi * d["radius"] ** 2 * OPTIONS["thickness"]
    for name, values in (("radius", d["radius"]), ("rmass", mass)):
        lmp.scatter_atoms(name, 1, 1, np.ctypeslib.as_ctypes(np.ascontiguousarray(values)))
    lmp.commands_list(model)
    if regions:
        lmp.commands_list(region_walls(d))
    return lmp


def parse_breakdown(text):
    """LAMMPS's timing breakdown and per-rank counts from a log (the last run's).

    Returns a dict: ``loop`` (s), for each of Pair, Neigh, Comm, Output, Modify, Other a list
    [min, avg, max, % of the loop] (s), and ``Nlocal``, ``Nghost``, ``Neighs`` as [ave, max,
    min] per rank.
    """
    out = {}
    lines = text.splitlines()
    for i, line in enumerate(lines):
        if line.startswith("Loop time of"):
            out = {"loop": float(line.split()[3])}
        parts = [p.strip() for p in line.split("|")]
        if len(parts) == 6 and parts[0] in ("Pair", "Neigh", "Comm", "Output", "Modify",
                                            "Other"):
            vals = [float(p) if p else None for p in parts[1:]]
            # the Other row has the average only
            out[parts[0]] = [vals[0] if vals[0] is not None else vals[1], vals[1],
                             vals[2] if vals[2] is not None else vals[1], vals[4]]
        for key in ("Nlocal", "Nghost", "Neighs"):
            if line.startswith(key + ":"):
                f = line.split()
                out[key] = [float(f[1]), float(f[3]), float(f[5])]
    return out


def scaling_worker(path, model, steps, log, sort_every=0):
    """``--worker --model``: one timed run on the ranks of this mpiexec; rank 0 prints JSON."""
    from mpi4py import MPI
    comm = MPI.COMM_WORLD
    d = np.load(path)
    if model in ("plain", "plain-regions"):
        lmp = _plain(d, comm, regions=model == "plain-regions")
        lmp.command("run 200 post no")
        lmp.command(f"log {log}")
        comm.Barrier()
        t, c = time.perf_counter(), time.process_time()
        lmp.command(f"run {steps} post yes")
        wall, cpu = time.perf_counter() - t, time.process_time() - c
        lmp.close()
    else:
        from mesoloop.dem.lammps import LammpsEngine
        e = LammpsEngine(d["position"], d["radius"], d["walls"], dt=float(d["dt"]), comm=comm,
                         **OPTIONS)
        if sort_every:
            e._cmd(f"atom_modify sort {int(sort_every)} 0.0")
        e.set_walls(*WALLS)
        e.run(200)
        e._cmd(f"log {log}")
        e._post = "yes"
        comm.Barrier()
        t, c = time.perf_counter(), time.process_time()
        e.run(steps)
        wall, cpu = time.perf_counter() - t, time.process_time() - c
        e.close()
    wall = comm.allreduce(wall, op=MPI.MAX)
    cpu = comm.allreduce(cpu, op=MPI.MAX)
    if comm.Get_rank() == 0:
        n = int(d["radius"].size)
        with open(log) as fh:
            breakdown = parse_breakdown(fh.read())
        print(json.dumps({"rate": n * steps / wall, "cpu_rate": n * steps / cpu,
                          "ranks": comm.Get_size(), "breakdown": breakdown}))


def scaling(sizes, steps, ranks, repeat, base, sort_check):
    """The engine and the plain input on each number of ``ranks``, for each size (see the
    module notes); returns the JSON's dict."""
    from mesoloop.dem.lammps import mpiexec_command
    sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
    from bench_ensemble import ceiling
    result = {"steps": steps, "sizes": {}}
    with tempfile.TemporaryDirectory() as tmp:
        for n in sizes:
            path = os.path.join(tmp, f"packing{n}.npz")
            t = time.perf_counter()
            if n <= base:
                packing(n, path)
            else:
                tiled_packing(n, base, path)
            print(f"packing of {n} disks in {time.perf_counter() - t:.0f} s")
            runs = [(m, r, 0) for r in ranks for m in ("plain", "engine")]
            runs.insert(1, ("plain-regions", 1, 0))
            if sort_check:
                runs.append(("engine", 1, 1000))
            rates = {}
            ceilings = []
            for k in range(repeat):
                if max(ranks) > 1:
                    # what two busy processes get from this machine now, against one after
                    # the other: the bound of any 2-rank speed-up in this round
                    ceilings.append(ceiling())
                    print(f"  round {k + 1}: two CPU-bound processes at once get "
                          f"{ceilings[-1]:.2f}x one after the other")
                for model, r, sort_every in runs:
                    log = os.path.join(tmp, "log.lammps")
                    cmd = mpiexec_command(r, [sys.executable, os.path.abspath(__file__),
                                              "--worker", path, "--model", model,
                                              "--steps", str(steps), "--log", log,
                                              "--sort-every", str(sort_every)])
                    load = os.getloadavg()[0]
                    res = subprocess.run(cmd, check=False, capture_output=True, text=True)
                    if res.returncode != 0:
                        raise SystemExit(f"{model} on {r} ranks failed:\n{res.stderr[-3000:]}")
                    out = json.loads(res.stdout.strip().splitlines()[-1])
                    out["load_before"] = load
                    name = f"{model}{' sorted' if sort_every else ''}, {r} rank{'s' * (r > 1)}"
                    rates.setdefault(name, []).append(out)
                    b = out["breakdown"]
                    parts = "  ".join(f"{s} {b[s][1]:.3g}/{b[s][2]:.3g}s {b[s][3]:.0f}%"
                                      for s in ("Pair", "Neigh", "Comm", "Modify", "Other")
                                      if s in b)
                    print(f"  {n} disks, {name:24s} {out['rate']:10.4g} particle-steps/s "
                          f"(load {load:.2f}); avg/max {parts}; per rank Nlocal "
                          f"{b['Nlocal'][0]:.0f}, Nghost {b['Nghost'][0]:.0f} (max "
                          f"{b['Nghost'][1]:.0f}), Neighs {b['Neighs'][0]:.0f}")
            summary = {name: {"rate": float(np.mean([o["rate"] for o in v])),
                              "rates": [o["rate"] for o in v],
                              "cpu_rate": float(np.mean([o["cpu_rate"] for o in v])),
                              "breakdown": v[-1]["breakdown"],
                              "load_before": [o["load_before"] for o in v]}
                       for name, v in rates.items()}
            one, plain = summary["engine, 1 rank"]["rate"], summary["plain, 1 rank"]["rate"]
            entry = {"runs": summary, "engine_over_plain": one / plain,
                     "engine_over_plain_regions": one / summary["plain-regions, 1 rank"]["rate"],
                     "engine_over_plain_cpu": summary["engine, 1 rank"]["cpu_rate"]
                     / summary["plain, 1 rank"]["cpu_rate"]}
            if ceilings:
                entry["two_process_ceiling"] = ceilings
            if "engine, 2 ranks" in summary:
                entry["two_over_one"] = summary["engine, 2 ranks"]["rate"] / one
                entry["plain_two_over_one"] = summary["plain, 2 ranks"]["rate"] / plain
            if sort_check:
                entry["sorted_over_unsorted"] = summary["engine sorted, 1 rank"]["rate"] / one
            print(f"  {n} disks: engine / plain on 1 rank {entry['engine_over_plain']:.3f} "
                  f"(per CPU second {entry['engine_over_plain_cpu']:.3f}), over the plain "
                  f"input with moving region walls {entry['engine_over_plain_regions']:.3f}"
                  + (f", engine 2 ranks / 1 rank {entry['two_over_one']:.3f} (plain "
                     f"{entry['plain_two_over_one']:.3f})" if "two_over_one" in entry else "")
                  + (f", sorted / unsorted {entry['sorted_over_unsorted']:.3f}"
                     if sort_check else ""))
            result["sizes"][str(n)] = entry
    return result


def isotropic_packing(n, path, seed=0):
    """A packing of ``n`` disks in the constant mode, frictionless, servoed to SIGMA0 on all
    four walls until at rest (unbalanced ratio below 1e-4 or 100,000 steps), velocities zeroed."""
    sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
    from bench_dem import dense_packing

    from mesoloop.dem import DEMSystem
    s = dense_packing(n, seed=seed)
    b = DEMSystem(s.position, s.radius, s.walls, dt=s.dt, parallel=False,
                  **{**OPTIONS, "friction": 0.0})
    b.set_walls(["servo"] * 4, [SIGMA0] * 4)
    for _ in range(100):
        b.run(1000)
        m = b.measure()
        if m.unbalanced_ratio < 1e-4 and np.abs(m.wall_stress / SIGMA0 - 1).max() < 0.005:
            break
    np.savez(path, position=b.position, radius=b.radius, walls=b.walls, dt=b.dt)
    return m


def biaxial_curve(engine, strain_max, every=0.001, velocity=0.05):
    """Drive ``engine`` (at rest, isotropic) through the biaxial loading; rows every ``every``.

    Side walls servo at SIGMA0 (PI law, 50 steps), bottom fixed, top down at ``velocity``,
    friction 0.5, damping 0.7 (the engine's). A row at the first step past each multiple of
    ``every`` of axial strain (``stop_height``): axial strain, volumetric strain, sigma1 (top
    wall), sigma3 (mean of the side walls), the Love stress's xx and yy.
    """
    modes, targets, isteps = WALLS
    engine.set_walls(modes, targets[:3] + [-velocity], isteps)
    w = np.array(engine.walls)
    h0, w0 = w[3] - w[2], w[1] - w[0]
    rows = []
    k = 1
    while k * every <= strain_max + 1e-12:
        engine.run(10**9, friction=0.5, stop_height=h0 * (1.0 - k * every))
        m = engine.measure(0.5)
        w = np.array(engine.walls)
        h, wd = w[3] - w[2], w[1] - w[0]
        s = m.wall_stress
        rows.append([(h0 - h) / h0, (wd * h - w0 * h0) / (w0 * h0), s[3], 0.5 * (s[0] + s[1]),
                     m.love[0, 0], m.love[1, 1], engine.step_count])
        k += 1
    return np.array(rows)


def lammps_curve(path, strain_max, velocity, out):
    """``--curve`` worker (under mpiexec): the LAMMPS engine's biaxial curve from the
    packing ``path``, saved by rank 0 to ``out``."""
    from mesoloop.dem.lammps import LammpsEngine
    d = np.load(path)
    e = LammpsEngine(d["position"], d["radius"], d["walls"], dt=float(d["dt"]), **OPTIONS)
    try:
        c = biaxial_curve(e, strain_max, velocity=velocity)
        if e.writes_files():
            np.save(out, c)
    finally:
        e.close()


def _compare(x, y):
    """RMS difference of two curves in % of the larger peak."""
    return float(100 * np.sqrt(np.mean((x - y) ** 2)) / max(np.abs(x).max(), np.abs(y).max()))


def validate(n, strain_max, packing_path=None, velocity=0.05, ranks2=True, plot=None,
             perturbed=3):
    """Both engines from one isotropic packing through the biaxial loading: the differences.

    As a yardstick for what chaos alone does, the built-in engine runs ``perturbed`` more
    times from the same packing with every centre moved by 1e-9 of the smallest diameter in
    a random direction (another one each run): the largest RMS difference between those runs
    and the unperturbed one is the noise floor (the engine's own spread).
    With ``ranks2`` the LAMMPS engine also runs on 2 MPI ranks (this script under the mpich
    wheel's mpiexec), compared with its 1-rank run: the same rows, and the differences.
    ``plot``: a PNG of the engines' curves.
    """
    from mesoloop.dem import DEMSystem
    from mesoloop.dem.lammps import LammpsEngine, mpiexec_command
    with tempfile.TemporaryDirectory() as tmp:
        path = packing_path or os.path.join(tmp, "iso.npz")
        t = time.perf_counter()
        if not os.path.exists(path):
            m = isotropic_packing(n, path)
            print(f"isotropic packing of {n} disks in {time.perf_counter() - t:.0f} s: "
                  f"unbalanced {m.unbalanced_ratio:.2g}, wall stresses "
                  f"{np.round(m.wall_stress).tolist()} Pa, Z = {m.coordination_number:.2f}")
        d = np.load(path)
        args = (d["position"], d["radius"], d["walls"])
        def kicked(seed):
            rng = np.random.default_rng(seed)
            angle = rng.uniform(0.0, 2.0 * np.pi, d["radius"].size)
            kick = 2e-9 * float(d["radius"].min()) * np.stack([np.cos(angle), np.sin(angle)],
                                                              axis=1)
            return lambda: DEMSystem(args[0] + kick, *args[1:], dt=float(d["dt"]),
                                     parallel=False, **OPTIONS)

        runs = [("builtin", lambda: DEMSystem(*args, dt=float(d["dt"]), parallel=False,
                                              **OPTIONS))]
        runs += [(f"builtin, perturbed {k}", kicked(k)) for k in range(1, perturbed + 1)]
        runs += [("lammps", lambda: LammpsEngine(*args, dt=float(d["dt"]), **OPTIONS))]
        curves = {}
        for name, make in runs:
            t = time.perf_counter()
            e = make()
            curves[name] = biaxial_curve(e, strain_max, velocity=velocity)
            if name == "lammps":
                e.close()
            print(f"  {name}: {curves[name][-1, 6]:.0f} steps in {time.perf_counter() - t:.0f} s")
        if ranks2:
            t = time.perf_counter()
            out = os.path.join(tmp, "curve2.npy")
            cmd = mpiexec_command(2, [sys.executable, os.path.abspath(__file__), "--curve", path,
                                      "--strain", str(strain_max), "--velocity", str(velocity),
                                      "--out", out])
            r = subprocess.run(cmd, check=False, capture_output=True, text=True)
            if r.returncode != 0:
                raise SystemExit(f"the 2-rank run failed:\n{r.stderr[-3000:]}")
            curves["lammps, 2 ranks"] = np.load(out)
            print(f"  lammps, 2 ranks: {curves['lammps, 2 ranks'][-1, 6]:.0f} steps in "
                  f"{time.perf_counter() - t:.0f} s")
    b, lm = curves["builtin"], curves["lammps"]
    # per run: q/sigma3 from the walls, from the Love stress, volumetric strain, sigma3
    out = {name: ((c[:, 2] - c[:, 3]) / c[:, 3], (c[:, 5] - c[:, 4]) / c[:, 4], c[:, 1], c[:, 3])
           for name, c in curves.items()}
    print("  strain %   q/s3 wall (ours, LAMMPS)   q/s3 Love (ours, LAMMPS)   ev % (ours, LAMMPS)"
          "   s3 kPa (ours, LAMMPS)")
    for r in range(0, b.shape[0], max(1, b.shape[0] // 10)):
        print(f"  {100 * b[r, 0]:7.2f}   {out['builtin'][0][r]:8.3f} {out['lammps'][0][r]:8.3f}"
              f"            {out['builtin'][1][r]:8.3f} {out['lammps'][1][r]:8.3f}"
              f"           {100 * b[r, 1]:7.3f} {100 * lm[r, 1]:7.3f}"
              f"        {b[r, 3] / 1e3:7.2f} {lm[r, 3] / 1e3:7.2f}")
    result = {"n_particles": n, "strain_max": strain_max, "velocity": velocity,
              "rows": int(b.shape[0]), "steps": {k: int(c[-1, 6]) for k, c in curves.items()}}
    for key, k in (("q_over_s3_wall", 0), ("q_over_s3_love", 1), ("volumetric_strain", 2)):
        x, y = out["builtin"][k], out["lammps"][k]
        spread = [_compare(x, out[f"builtin, perturbed {j}"][k])
                  for j in range(1, perturbed + 1)]
        result[f"{key}_rms_diff_pct_of_peak"] = _compare(x, y)
        result[f"{key}_noise_floor_pct_of_peak"] = max(spread)
        result[f"{key}_noise_floor_each_pct_of_peak"] = spread
        result[f"{key}_lammps_within_spread"] = bool(_compare(x, y) <= max(spread))
        result[f"{key}_peak_builtin"] = float(np.abs(x).max())
        result[f"{key}_peak_lammps"] = float(np.abs(y).max())
        if ranks2:
            result[f"{key}_rms_diff_1_vs_2_ranks_pct_of_peak"] = _compare(
                y, out["lammps, 2 ranks"][k])
    if ranks2:
        c2 = curves["lammps, 2 ranks"]
        # the rows are taken at the first step past each strain: the same steps, or not
        result["same_rows_1_vs_2_ranks"] = bool(c2.shape == lm.shape
                                                and np.array_equal(c2[:, 6], lm[:, 6]))
    for name in ("builtin", "lammps"):
        s3 = out[name][3]
        result[f"sigma3_max_dev_pct_{name}"] = float(100 * np.abs(s3 / SIGMA0 - 1).max())
        result[f"sigma3_rms_dev_pct_{name}"] = float(100 * np.sqrt(np.mean((s3 / SIGMA0 - 1) ** 2)))
    if plot:
        _plot(curves, out, n, velocity, plot)
    return result


def _plot(curves, out, n, velocity, path):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, axes = plt.subplots(1, 3, figsize=(12, 3.6), constrained_layout=True)
    style = {"builtin": ("C0", "-"),
             "lammps": ("C3", "--"), "lammps, 2 ranks": ("C2", "-.")}
    labels = ("q / $\\sigma_3$ (top wall, side walls)", "q / $\\sigma_3$ (Love stress)",
              "volumetric strain (%)")
    for name, c in curves.items():
        col, ls = style.get(name, ("0.6", ":"))
        ea = 100 * c[:, 0]
        for ax, k in zip(axes, range(3)):
            y = out[name][k] * (100 if k == 2 else 1)
            ax.plot(ea, y, ls, color=col, lw=1.4, label=name)
    for ax, lab in zip(axes, labels):
        ax.set_xlabel("axial strain (%)")
        ax.set_ylabel(lab)
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=8)
    fig.suptitle(f"{n} disks, one packing, top wall at {velocity} m/s: built-in engine and "
                 "LAMMPS", fontsize=10)
    fig.savefig(path, dpi=110)
    plt.close(fig)


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--particles", type=int, default=10_000)
    ap.add_argument("--steps", type=int, default=2000)
    ap.add_argument("--no-2rank", action="store_true", help="skip the run on 2 MPI ranks")
    ap.add_argument("--validate", action="store_true",
                    help="instead: both engines through a biaxial loading from one isotropic "
                         "packing of --particles disks to --strain; prints the differences")
    ap.add_argument("--strain", type=float, default=0.03, help="axial strain of --validate")
    ap.add_argument("--packing", help="--validate: the isotropic packing's npz (made and kept "
                                      "there if missing)")
    ap.add_argument("--velocity", type=float, default=0.05,
                    help="--validate: speed of the top wall, m/s (default 0.05, the paper's)")
    ap.add_argument("--plot", help="--validate: write a PNG of the curves there")
    ap.add_argument("--perturbed", type=int, default=3,
                    help="--validate: runs of the built-in engine from the perturbed packing")
    ap.add_argument("--scaling", action="store_true",
                    help="instead: the engine against a plain LAMMPS input on 1 and 2 ranks, "
                         "with LAMMPS's timing breakdown (sizes from --particles)")
    ap.add_argument("--sizes", type=int, nargs="+", help="--scaling: the sizes (default: "
                                                          "10000 100000)")
    ap.add_argument("--ranks", type=int, nargs="+", default=[1, 2], help="--scaling: ranks")
    ap.add_argument("--repeat", type=int, default=2, help="--scaling: rounds of the runs")
    ap.add_argument("--base", type=int, default=10_000,
                    help="--scaling: larger sizes are tiles of a packing of this many disks")
    ap.add_argument("--sort-check", action="store_true",
                    help="--scaling: also the engine with LAMMPS's atom sorting on, 1 rank")
    ap.add_argument("--model", help=argparse.SUPPRESS)
    ap.add_argument("--log", help=argparse.SUPPRESS)
    ap.add_argument("--sort-every", type=int, default=0, help=argparse.SUPPRESS)
    ap.add_argument("--worker", metavar="NPZ", help=argparse.SUPPRESS)
    ap.add_argument("--curve", metavar="NPZ", help=argparse.SUPPRESS)
    ap.add_argument("--out", help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.curve:
        lammps_curve(args.curve, args.strain, args.velocity, args.out)
        return
    if args.validate:
        print(json.dumps(validate(args.particles, args.strain, args.packing, args.velocity,
                                  not args.no_2rank, args.plot, args.perturbed)))
        return
    if args.worker and args.model:
        scaling_worker(args.worker, args.model, args.steps, args.log, args.sort_every)
        return
    if args.scaling:
        load0 = os.getloadavg()
        print(f"{time.strftime('%Y-%m-%d %H:%M:%S %Z')}, load average {load0[0]:.2f} "
              f"{load0[1]:.2f} {load0[2]:.2f} on {os.cpu_count()} cores")
        res = scaling(args.sizes or [10_000, 100_000], args.steps, args.ranks, args.repeat,
                      args.base, args.sort_check)
        res["load_before"], res["load_after"] = load0[0], os.getloadavg()[0]
        print(f"load average after {res['load_after']:.2f}")
        print(json.dumps(res))
        return
    if args.worker:
        (rate, cpu), ranks = lammps_rate(args.worker, args.steps)
        from mpi4py import MPI
        # CPU time: the busiest rank's
        cpu = MPI.COMM_WORLD.allreduce(cpu, op=MPI.MIN)
        if MPI.COMM_WORLD.Get_rank() == 0:
            print(json.dumps({"rate": rate, "cpu_rate": cpu, "ranks": ranks}))
        return
    from mesoloop.dem import _mpi
    from mesoloop.errors import InputError
    try:
        lammps, _ = _mpi.load()
    except InputError as exc:
        print(exc)
        sys.exit(2)
    from mesoloop.dem import DEMSystem
    from mesoloop.dem.lammps import mpiexec_command
    load0 = os.getloadavg()[0]
    print(f"{time.strftime('%Y-%m-%d %H:%M:%S %Z')}, load average {load0:.2f} on "
          f"{os.cpu_count()} cores")
    with tempfile.TemporaryDirectory() as tmp:
        path = os.path.join(tmp, "packing.npz")
        t = time.perf_counter()
        packing(args.particles, path)
        d = np.load(path)
        print(f"dense packing of {args.particles} disks in {time.perf_counter() - t:.0f} s; "
              f"dt = {float(d['dt']):.4g} s; {args.steps} timed steps after 200")
        b = DEMSystem(d["position"], d["radius"], d["walls"], dt=float(d["dt"]), parallel=False,
                      **OPTIONS)
        ours, ours_cpu = timed(b, args.steps)
        print("  particle-steps/s           wall clock   per CPU second")
        print(f"  built-in engine, 1 core:  {ours:10.4g}   {ours_cpu:10.4g}")
        (one, one_cpu), _ = lammps_rate(path, args.steps)
        print(f"  LAMMPS engine, 1 rank:    {one:10.4g}   {one_cpu:10.4g}")
        two = two_cpu = None
        if not args.no_2rank:
            cmd = mpiexec_command(2, [sys.executable, os.path.abspath(__file__), "--worker", path,
                                      "--steps", str(args.steps)])
            r = subprocess.run(cmd, check=False, capture_output=True, text=True)
            if r.returncode != 0:
                print(r.stderr[-2000:])
            else:
                res = json.loads(r.stdout.strip().splitlines()[-1])
                two, two_cpu = res["rate"], res["cpu_rate"]
                print(f"  LAMMPS engine, 2 ranks:   {two:10.4g}   {two_cpu:10.4g} (busiest rank)")
    load1 = os.getloadavg()[0]
    print(f"load average after {load1:.2f}; LAMMPS {lammps.__version__}")
    print(json.dumps({"mesoloop_particle_steps_per_s": ours, "lammps_particle_steps_per_s": one,
                      "lammps_2rank_particle_steps_per_s": two, "ratio": ours / one,
                      "n_particles": args.particles, "steps": args.steps,
                      "cpu_time_rates": {"mesoloop": ours_cpu, "lammps": one_cpu,
                                         "lammps_2rank_busiest_rank": two_cpu},
                      "load_before": load0, "load_after": load1}))


if __name__ == "__main__":
    main()

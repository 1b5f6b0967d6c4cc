"""Image recognition: whole-process speed and memory against scikit-image, accuracy, baselines.

    python benchmarks/bench_image.py              # whole processes on a 16-megapixel image
    python benchmarks/bench_image.py --in-process # recognize() alone against corner_harris
    python benchmarks/bench_image.py --accuracy   # accuracy sweep (widths, variants)
    python benchmarks/bench_image.py --compare    # Q-Y vs FAST / Harris / SUSAN corners

Speed (default): what a user waits for. ``python -m mesoloop image IMG -o OUT
--no-progress`` (reading the PNG, the whole recognition and the default outputs
``loops.csv``, ``summary.json``, ``overlay.png``, imports included) against a small script
that reads the same PNG and runs :func:`skimage.feature.corner_harris` with its default
arguments, each a fresh process, run alternately, best of ``--repeat`` each; wall time and
CPU time (user + system, from ``wait4``). The target is a wall-time ratio of at most 0.5.
``--peer-python`` adds a third process, the same command under another interpreter (an
install of other code), to the alternation. Memory: each process's own peak resident set
(``VmHWM`` at its exit, from a first run of the command under a small reporting wrapper)
minus that of an interpreter that only imports the modules that run had imported, in
bytes per pixel; the target is at most 40.

``--in-process`` keeps the older measurement of :func:`mesoloop.image.recognize` on the
image array against ``corner_harris`` in one process, with ``tracemalloc``.
"""

import argparse
import json
import subprocess
import sys
import time
from pathlib import Path

import numpy as np


def make_image(megapixels=16.0, line_width=2.0, seed=7):
    """A rendered random planar network of about ``megapixels`` (20 px lattice spacing)."""
    from mesoloop.network import find_loops, render_network
    from mesoloop.testing import synthetic_network

    side = int(np.sqrt(megapixels * 1e6))
    cols = max(4, (side - 20) // 20)
    rows = max(4, int((side - 20) / (20 * np.sqrt(3) / 2)))
    net = synthetic_network(rows, cols, merge=0.4, bends=0.3, seed=seed)
    rend = render_network(net, px_per_m=20.0, line_width=line_width)
    return net, find_loops, rend


def _best(fn, repeat):
    times = []
    for _ in range(repeat):
        t = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t)
    return min(times)


def _interleaved(fa, fb, repeat):
    """Best wall and CPU times of fa and fb, run alternately (so load hits both alike)."""
    wall = {"a": [], "b": []}
    cpu = {"a": [], "b": []}
    for _ in range(repeat):
        for key, fn in (("a", fa), ("b", fb)):
            t, c = time.perf_counter(), time.process_time()
            fn()
            wall[key].append(time.perf_counter() - t)
            cpu[key].append(time.process_time() - c)
    return ({k: min(v) for k, v in wall.items()}, {k: min(v) for k, v in cpu.items()})

_HARRIS_SCRIPT = r"""
import sys
import numpy as np
from PIL import Image
from skimage.feature import corner_harris
img = np.asarray(Image.open(sys.argv[1]).convert("L"))
corner_harris(img)
"""

# runs a command's Python entry point; at exit it writes the modules it imported and its
# own peak resident set (VmHWM of its own address space, fresh at exec; wait4's ru_maxrss
# would include this benchmark's own peak, which a child started by vfork and exec
# inherits)
_MEASURED = r"""
import atexit, json, runpy, sys
out = sys.argv.pop(1)
def report():
    hwm = None
    for line in open("/proc/self/status"):
        if line.startswith("VmHWM:"):
            hwm = int(line.split()[1]) * 1024
    with open(out, "w") as fh:
        json.dump({"modules": sorted(sys.modules), "peak": hwm}, fh)
atexit.register(report)
if sys.argv[1] == "-m":
    mod = sys.argv[2]
    sys.argv = [mod] + sys.argv[3:]
    runpy.run_module(mod, run_name="__main__", alter_sys=True)
else:
    code = sys.argv[2]
    sys.argv = ["-c"] + sys.argv[3:]
    exec(compile(code, "<script>", "exec"), {"__name__": "__main__"})
"""

# an interpreter that imports the given modules, does nothing else and prints its peak
_IMPORT_ONLY = r"""
import importlib, json, sys
for name in json.load(open(sys.argv[1]))["modules"]:
    if name == "__main__":
        continue
    try:
        importlib.import_module(name)
    except BaseException:
        pass
for line in open("/proc/self/status"):
    if line.startswith("VmHWM:"):
        print(int(line.split()[1]) * 1024)
"""


# The children run with Python's bytecode cache on, as a user's interpreter does: with
# PYTHONDONTWRITEBYTECODE set (as on some shared machines) an editable install's modules
# would be compiled from source at every start (0.15 s for mesoloop's), while the
# site-packages of the Harris script were compiled once at install.
_ENV = {k: v for k, v in __import__("os").environ.items() if k != "PYTHONDONTWRITEBYTECODE"}


def _run(cmd):
    """Run ``cmd``; (wall s, CPU s (user + system) of that child alone, its stdout)."""
    import os

    t = time.perf_counter()
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, env=_ENV)
    # wait4 gives this child's own CPU time (RUSAGE_CHILDREN would mix all children); its
    # ru_maxrss is not used: a child started by vfork and exec inherits our own peak. The
    # outputs are small (a line or two), so reading them after the wait cannot block.
    _, status, ru = os.wait4(proc.pid, 0)
    wall = time.perf_counter() - t
    out = proc.stdout.read().decode(errors="replace")
    err = proc.stderr.read().decode(errors="replace")
    proc.stdout.close()
    proc.stderr.close()
    code = os.waitstatus_to_exitcode(status)
    if code != 0:
        raise RuntimeError(f"{cmd[:4]}... failed ({code}):\n{err}")
    return wall, ru.ru_utime + ru.ru_stime, out


def _load():
    import os

    one, five, fifteen = os.getloadavg()
    return f"load average {one:.2f} {five:.2f} {fifteen:.2f}"


def bench_processes(image, repeat, peer_python=None):
    """Whole processes, alternating: mesoloop image (and a peer install) and Harris."""
    import tempfile

    from PIL import Image

    with Image.open(image) as im:
        w, h = im.size
    npx = w * h
    print(f"image: {image}: {w} x {h} = {npx / 1e6:.2f} Mpx")
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        cmds = {}
        pythons = {"mesoloop": sys.executable}
        if peer_python:
            pythons["peer"] = peer_python
        for key, py in pythons.items():
            cmds[key] = [py, "-m", "mesoloop", "image", str(image), "-o",
                         str(tmp / f"out_{key}"), "--no-progress"]
        cmds["harris"] = [sys.executable, "-c", _HARRIS_SCRIPT, str(image)]
        # first runs (which also fill the numba caches): the modules each command imports
        # and its peak memory; then an interpreter that only imports those modules
        measured = {}
        for key, cmd in cmds.items():
            rep = tmp / f"measured_{key}.json"
            _run([cmd[0], "-c", _MEASURED, str(rep)] + cmd[1:])
            peak = json.loads(rep.read_text())["peak"]
            empty = int(_run([cmd[0], "-c", _IMPORT_ONLY, str(rep)])[2].split()[-1])
            measured[key] = (peak, empty)
        wall = {k: [] for k in cmds}
        cpu = {k: [] for k in cmds}
        print(_load())
        for _ in range(repeat):
            for key, cmd in cmds.items():
                t, c, _ = _run(cmd)
                wall[key].append(t)
                cpu[key].append(c)
        print(_load())
    res = {}
    for key in cmds:
        peak, empty = measured[key]
        res[key] = {"wall": min(wall[key]), "cpu": min(cpu[key]),
                    "wall_median": float(np.median(wall[key])),
                    "cpu_median": float(np.median(cpu[key])), "rss_mb": peak / 2**20,
                    "empty_mb": empty / 2**20, "bytes_per_px": (peak - empty) / npx}
    label = {"mesoloop": "mesoloop image (this code)", "peer": f"mesoloop image ({peer_python})",
             "harris": "read + corner_harris"}
    print(f"{'process':<34}{'wall s':>8}{'cpu s':>8}{'peak MB':>9}{'imports MB':>11}"
          f"{'B/px':>7}   (times: best of {repeat}, alternating)")
    for key, r in res.items():
        print(f"{label[key][:33]:<34}{r['wall']:>8.3f}{r['cpu']:>8.3f}{r['rss_mb']:>9.1f}"
              f"{r['empty_mb']:>11.1f}{r['bytes_per_px']:>7.1f}")
    print(f"{'medians of ' + str(repeat):<34}" + "   ".join(
        f"{key} wall {r['wall_median']:.3f} cpu {r['cpu_median']:.3f}" for key, r in res.items()))
    if "peer" in res:
        m, p = res["mesoloop"], res["peer"]
        print(f"this code / peer: wall {m['wall_median'] / p['wall_median']:.3f}, cpu "
              f"{m['cpu_median'] / p['cpu_median']:.3f} (medians)")
    hw, hc = res["harris"]["wall"], res["harris"]["cpu"]
    for key in pythons:
        r = res[key]
        print(f"ratio {key} / harris: wall {r['wall'] / hw:.3f} (target <= 0.5), "
              f"cpu {r['cpu'] / hc:.3f}; peak memory {r['bytes_per_px']:.1f} bytes/pixel "
              "above its imports (target <= 40)")
    return res


_MEMORY_CHILD = r"""
import json, sys, tracemalloc, numpy as np
from mesoloop.image import recognize
img = np.load(sys.argv[1])
recognize(img[:400, :400])          # compile / load the kernels first
def hwm():
    for line in open('/proc/self/status'):
        if line.startswith('VmHWM'):
            return int(line.split()[1]) * 1024
    return None
def rss():
    for line in open('/proc/self/status'):
        if line.startswith('VmRSS'):
            return int(line.split()[1]) * 1024
    return None
reset = True
try:
    with open('/proc/self/clear_refs', 'w') as f:
        f.write('5')                # resets VmHWM to the current RSS
except OSError:
    reset = False
base = rss()
tracemalloc.start()
res = recognize(img)
cur, peak = tracemalloc.get_traced_memory()
tracemalloc.stop()
top = hwm()
print(json.dumps({"tracemalloc_peak": peak, "rss_before": base, "hwm_after": top,
                  "hwm_reset": reset, "n_loops": int(len(res.table))}))
"""


def bench_in_process(megapixels, repeat):
    import tempfile

    from skimage.feature import corner_harris

    from mesoloop.image import recognize

    _, _, rend = make_image(megapixels)
    img = rend.image
    npx = img.size
    print(f"image: {img.shape[1]} x {img.shape[0]} = {npx / 1e6:.2f} Mpx")
    recognize(img[:400, :400])
    wall, cpu = _interleaved(lambda: recognize(img), lambda: corner_harris(img), repeat)
    t_rec, t_har = wall["a"], wall["b"]
    with tempfile.TemporaryDirectory() as tmp:
        png = Path(tmp) / "img.png"
        rend.save(png)
        t_file = _best(lambda: recognize(png), repeat)
        t_bend = _best(lambda: recognize(img, bends=True), 1)
    print(f"recognize (whole Q-Y recognition): {t_rec:.3f} s (best of {repeat})")
    print(f"  from the PNG file, decoding included: {t_file:.3f} s; "
          f"with the bend-aware mode: {t_bend:.3f} s")
    print(f"skimage corner_harris alone:       {t_har:.3f} s (best of {repeat})")
    print(f"ratio recognize / corner_harris:   {t_rec / t_har:.3f}  (target < 0.5); "
          f"from the file {t_file / t_har:.3f}")
    print(f"CPU time (both single-threaded, less sensitive to other jobs): recognize "
          f"{cpu['a']:.3f} s, corner_harris {cpu['b']:.3f} s, ratio {cpu['a'] / cpu['b']:.3f}")
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "img.npy"
        np.save(path, img)
        out = subprocess.run([sys.executable, "-c", _MEMORY_CHILD, str(path)],
                             capture_output=True, text=True, check=True)
    m = json.loads(out.stdout.strip().splitlines()[-1])
    print(f"peak memory (tracemalloc):          {m['tracemalloc_peak'] / npx:.2f} bytes/pixel"
          "  (target < 40)")
    if m["hwm_after"] is not None and m["hwm_reset"]:
        extra = m["hwm_after"] - m["rss_before"]
        print(f"peak memory (RSS high-water mark): {extra / npx:.2f} bytes/pixel above the "
              "process before the run")
    return {"mpx": npx / 1e6, "t_recognize": t_rec, "t_harris": t_har,
            "ratio": t_rec / t_har, "bytes_per_px": m["tracemalloc_peak"] / npx}


def bench_accuracy(seeds, size):
    from mesoloop.image import recognize
    from mesoloop.image.evaluate import evaluate
    from mesoloop.network import find_loops, render_network
    from mesoloop.testing import VARIANTS, degrade, synthetic_network

    print(f"accuracy: {len(seeds)} random planar networks of {size} x {size} lattice points "
          "per cell; junction = Q-Y count vs particles with >= 3 contacts, "
          "sides = bend-aware count vs particles around the loop")
    print(f"{'variant':<11}{'width':>6}{'aa':>4}{'loops':>7}{'junction':>10}{'sides':>8}"
          f"{'area err':>10}{'missed':>7}{'merged':>7}{'split':>6}")
    rows = []
    for variant in VARIANTS:
        for width in (1.5, 2.0, 3.0, 4.5, 6.0):
            for aa in (True, False):
                tot = {"n": 0, "j": 0.0, "s": 0.0, "miss": 0, "merge": 0, "split": 0}
                errs = []
                for seed in seeds:
                    net = synthetic_network(size, size, merge=0.5, bends=0.5, seed=seed)
                    loops = find_loops(net)
                    scale = max(20.0, 7.0 * width)
                    rend = render_network(net, px_per_m=scale, line_width=width,
                                          antialias=aa)
                    img = degrade(rend.image, variant, seed)
                    res = recognize(img, bends=True, px_per_m=scale)
                    s, m = evaluate(res, loops, rend.world_to_pixel, scale)
                    n = s["n_evaluated"]
                    tot["n"] += n
                    tot["j"] += s["junction_accuracy"] * n
                    tot["s"] += s["sides_accuracy"] * n
                    tot["miss"] += s["n_missed"]
                    tot["merge"] += s["n_merged"]
                    tot["split"] += s["n_split"]
                    errs.append(np.abs(m["area_error"].dropna().to_numpy()))
                n = tot["n"]
                err = float(np.median(np.concatenate(errs)))
                print(f"{variant:<11}{width:>6.1f}{'y' if aa else 'n':>4}{n:>7}"
                      f"{tot['j'] / n:>10.4f}{tot['s'] / n:>8.4f}{err:>10.4f}"
                      f"{tot['miss']:>7}{tot['merge']:>7}{tot['split']:>6}", flush=True)
                rows.append((variant, width, aa, n, tot["j"] / n, tot["s"] / n))
    worst = min(r[4] for r in rows if r[0] != "jpeg_noise")
    worst_noise = min(r[4] for r in rows if r[0] == "jpeg_noise")
    worst_sides = min(r[5] for r in rows if r[0] != "jpeg_noise")
    print(f"worst junction accuracy: {worst:.4f} clean/colour/inverted (target 0.99), "
          f"{worst_noise:.4f} JPEG 60 + 5% noise (target 0.97); "
          f"worst bend-aware accuracy {worst_sides:.4f} (target 0.97)")


def bench_compare(seeds, size, width=2.0):
    from mesoloop.image import recognize
    from mesoloop.image.evaluate import true_corners
    from mesoloop.image.output import compare_corners
    from mesoloop.network import render_network
    from mesoloop.testing import synthetic_network

    tot = {}
    for seed in seeds:
        net = synthetic_network(size, size, merge=0.5, bends=0.5, seed=seed)
        rend = render_network(net, px_per_m=max(20.0, 7.0 * width), line_width=width)
        res = recognize(rend.image)
        truth = rend.world_to_pixel(true_corners(net))
        _, scores = compare_corners(res, truth)
        for k, s in scores.items():
            t = tot.setdefault(k, [0, 0, 0])
            t[0] += s["n_hit"]
            t[1] += s["n_true"]
            t[2] += s["n_detected"]
    print(f"corner detection on Image III ({len(seeds)} networks, line width {width} px; "
          "a hit is within line width + 2 probe distances of a junction, one-to-one)")
    print(f"{'method':<8}{'true':>7}{'found':>7}{'hits':>7}{'recall':>9}{'precision':>11}")
    for k, (hit, ntrue, ndet) in tot.items():
        print(f"{k:<8}{ntrue:>7}{ndet:>7}{hit:>7}{hit / ntrue:>9.3f}"
              f"{(hit / ndet if ndet else float('nan')):>11.3f}")


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--megapixels", type=float, default=16.0)
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--image", type=Path, default=None,
                    help="image for the whole-process runs (default: a rendered network of "
                         "--megapixels, written to a temporary folder)")
    ap.add_argument("--peer-python", default=None,
                    help="also run 'mesoloop image' under this interpreter (another install)")
    ap.add_argument("--in-process", action="store_true")
    ap.add_argument("--accuracy", action="store_true")
    ap.add_argument("--compare", action="store_true")
    ap.add_argument("--seeds", type=int, default=5)
    ap.add_argument("--size", type=int, default=24)
    ap.add_argument("--width", type=float, default=2.0, help="line width for --compare")
    a = ap.parse_args()
    seeds = list(range(1000, 1000 + a.seeds))
    if a.accuracy:
        bench_accuracy(seeds, a.size)
    elif a.compare:
        bench_compare(seeds, a.size, a.width)
    elif a.in_process:
        bench_in_process(a.megapixels, a.repeat)
    elif a.image is not None:
        bench_processes(a.image, a.repeat, a.peer_python)
    else:
        import tempfile

        _, _, rend = make_image(a.megapixels)
        with tempfile.TemporaryDirectory() as tmp:
            png = Path(tmp) / "network.png"
            rend.save(png)
            del rend
            bench_processes(png, a.repeat, a.peer_python)


if __name__ == "__main__":
    main()

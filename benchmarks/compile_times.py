"""What a mesoloop command compiles on its first call, kernel by kernel.

    python benchmarks/compile_times.py [--all] [--signatures] [--installed-cache] -- network --example -o OUT

Runs the command in this process with numba's cache sent to an empty temporary folder
(``NUMBA_CACHE_DIR``, set before numba is imported; worker processes inherit it), so
every kernel it calls is compiled as on the first call after an install, and listens to
numba's ``numba:compile`` events. Prints the command's wall time, the time spent
compiling (the compiles started from Python, each including what it compiled inside
it), then for each kernel:

- ``top``: the time of its compile when called from Python (callees included);
- ``own``: the time of its own compile with the compiles of numba's library functions it
  pulled in (``np.sort``, slice assignment, ...), without those of mesoloop's kernels it
  calls;
- ``n``: how many specialisations it got (a kernel called with other dtypes, layouts or
  literal values compiles again; ``--signatures`` lists them).

Then the costliest of numba's library functions, by the kernel that pulled them in.

``--installed-cache`` leaves numba's cache where the installed package has it (what its
wheel brought, ``build_backend/mesoloop_build.py``, and what earlier calls added): the
command then reports only what a first call after that install still compiles (numba
raises no compile event for a kernel it loads from its cache). Run it with the installed
environment's Python, from outside the checkout. The
numbers are seconds of wall time: on a busy machine they stretch with the load (printed).
"""

import argparse
import collections
import os
import shutil
import sys
import tempfile
import time


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--all", action="store_true", help="every kernel, not only the top 25")
    ap.add_argument("--signatures", action="store_true",
                    help="list the signatures of kernels compiled more than once")
    ap.add_argument("command", nargs=argparse.REMAINDER,
                    help="the mesoloop command line (after --)")
    ap.add_argument("--installed-cache", action="store_true",
                    help="use the installed package's cache as it is (what is left to compile)")
    args = ap.parse_args()
    argv = args.command[1:] if args.command[:1] == ["--"] else args.command
    if not argv:
        ap.error("give a mesoloop command after --")

    cache = None
    if not args.installed_cache:
        cache = tempfile.mkdtemp(prefix="numba-cache-")
        os.environ["NUMBA_CACHE_DIR"] = cache
    from numba.core import event

    stack = []
    top = collections.defaultdict(float)
    own = collections.defaultdict(float)
    sigs = collections.defaultdict(list)
    library = collections.defaultdict(float)

    def name_of(dispatcher):
        f = dispatcher.py_func
        return f"{f.__module__.replace('mesoloop.', '')}.{f.__name__}"

    def ours(name):
        return not name.startswith("numba.")

    class Listener(event.Listener):
        def on_start(self, ev):
            stack.append([ev.data["dispatcher"], time.perf_counter(), 0.0, ev.data["args"]])

        def on_end(self, ev):
            dispatcher, t0, inner, sig = stack.pop()
            dt = time.perf_counter() - t0
            name = name_of(dispatcher)
            if stack:
                stack[-1][2] += dt
            else:
                top[name] += dt
            if ours(name):
                sigs[name].append(str(sig))
                own[name] += dt - inner
            else:
                caller = next((name_of(s[0]) for s in reversed(stack) if ours(name_of(s[0]))),
                              name)
                own[caller] += dt - inner
                library[name, caller] += dt - inner

    event.register("numba:compile", Listener())
    load = os.getloadavg()
    t0 = time.perf_counter()
    from mesoloop.cli import main as cli

    code = 0
    try:
        cli(argv, standalone_mode=False)
    except SystemExit as exc:
        code = exc.code
    finally:
        if cache is not None:
            shutil.rmtree(cache, ignore_errors=True)
    wall = time.perf_counter() - t0
    total = sum(top.values())
    print(f"\nmesoloop {' '.join(argv)}: {wall:.1f} s, of which {total:.1f} s compiling "
          f"{len(own)} kernels (exit {code}; load average {load[0]:.2f} before, "
          f"{os.getloadavg()[0]:.2f} after, {os.cpu_count()} CPUs)", file=sys.stderr)
    print(f"{'top':>7} {'own':>7} {'n':>3}  kernel", file=sys.stderr)
    names = sorted(own, key=lambda k: (-top.get(k, 0.0), -own[k]))
    for name in names if args.all else names[:25]:
        t = f"{top[name]:7.2f}" if name in top else " " * 7
        print(f"{t} {own[name]:7.2f} {len(sigs[name]):3d}  {name}", file=sys.stderr)
        if args.signatures and len(sigs[name]) > 1:
            for s in sigs[name]:
                print(f"{'':20}{s}", file=sys.stderr)
    print("numba's library functions (exclusive), by the kernel that pulled them in:",
          file=sys.stderr)
    for (name, caller), t in sorted(library.items(), key=lambda kv: -kv[1])[:10]:
        print(f"{t:7.2f}  {name} <- {caller}", file=sys.stderr)


if __name__ == "__main__":
    main()

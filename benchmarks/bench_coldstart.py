"""The first call after a fresh install against the second: wall times of the commands.

    python benchmarks/bench_coldstart.py [--against REF] [--read-only] [--keep DIR]

Builds a fresh virtual environment, installs this checkout into it with ``pip install
--no-deps`` (the dependencies are those of the interpreter running this script, reached
through a ``.pth`` file, so nothing is downloaded but pip's build backend), renders the
bundled 1,000-disk example network as an image (with numba's cache sent elsewhere, so
that the installed package's cache stays as the wheel brought it), then times, for each
command, a first call and a second one (which loads what the first compiled):

- ``mesoloop network --example``
- ``mesoloop image`` of that image
- ``mesoloop simulate --preset demo``

The cache (numba's ``__pycache__/*.nbi``/``*.nbc`` files in the installed package: what
the wheel brought, :mod:`build_backend.mesoloop_build`) is put back as the install left it
before each command's first call, so each first call is that of a fresh install, whatever
ran before it. The install's time (with the wheel's build and its precompilation) is
printed. Outputs go to a temporary folder. Prints the times, the ratio
first / second and the first call against its target (issue 20: 8 s, 5 s, 12 s), with the
load average before and after (a first call that compiles does so on one core: a busy
machine stretches it).

``--against REF`` installs the git revision REF of this repository into a second
environment and times it in the same run, command by command, alternating with this
checkout. ``--read-only`` also times ``network --example`` with the installed package
made read-only, its cache emptied and ``HOME`` pointed at an empty folder: numba then
caches into the user-wide folder (``~/.cache/numba``), and the second call must load from
there.
"""

import argparse
import os
import shutil
import stat
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numba

ROOT = Path(__file__).resolve().parents[1]
TARGETS = {"network": 8.0, "image": 5.0, "simulate": 12.0}


def make_env(folder, source):
    """A venv in ``folder`` with ``source`` installed, the dependencies borrowed."""
    subprocess.run([sys.executable, "-m", "venv", "--without-pip", str(folder)], check=True)
    python = folder / "bin" / "python"
    site = subprocess.run([str(python), "-c", "import sysconfig; print(sysconfig.get_path('purelib'))"],
                          check=True, capture_output=True, text=True).stdout.strip()
    # the dependencies: where this interpreter finds numba (a plain path line, so that
    # no .pth file there, such as an editable install of mesoloop, takes effect)
    deps = Path(numba.__file__).resolve().parents[1]
    (Path(site) / "_bench_deps.pth").write_text(f"{deps}\n")
    t0 = time.perf_counter()
    subprocess.run([sys.executable, "-m", "pip", "--python", str(python), "install", "-q",
                    "--no-deps", str(source)], check=True)
    seconds = time.perf_counter() - t0
    package = Path(site) / "mesoloop"
    assert package.is_dir(), package
    shipped = cache_files(package)
    print(f"  installed {source} in {seconds:.0f} s (the wheel's build included), "
          f"{sum(p.suffix == '.nbi' for p in shipped)} kernels' cache in the wheel", flush=True)
    return folder / "bin" / "mesoloop", package, shipped


def cache_files(package):
    """numba's cache files in the installed package: {path: bytes}."""
    return {p: p.read_bytes() for p in package.rglob("__pycache__/*.nb[ic]")}


def reset_cache(package, shipped):
    """The package's cache as the install left it (``shipped``, from :func:`cache_files`):
    what calls added is deleted, what they changed is put back. Returns the number of
    files deleted."""
    n = 0
    for p in package.rglob("__pycache__/*.nb[ic]"):
        if p not in shipped:
            p.unlink()
            n += 1
    for p, data in shipped.items():
        if not p.is_file() or p.read_bytes() != data:
            p.write_bytes(data)
    return n


def timed(cmd, env, cwd):
    t0 = time.perf_counter()
    out = subprocess.run(cmd, env=env, cwd=cwd, capture_output=True, text=True)
    dt = time.perf_counter() - t0
    if out.returncode != 0:
        sys.exit(f"failed ({out.returncode}): {' '.join(map(str, cmd))}\n{out.stderr[-2000:]}")
    return dt


def load():
    return "load average %.2f %.2f %.2f" % os.getloadavg()


def read_only_calls(exe, package, argv, env, tmp):
    """First and second call with the installed package read-only to the caller.

    As root, permission bits do not stop writes: the calls then run as the user
    ``nobody`` (uid 65534), to whom the install is read-only, as site-packages is to a
    user of a system-wide install. Otherwise the package's folders lose their write bits
    for the calls. Returns the two times and the number of numba index files written
    under the caller's ``~/.cache/numba``.
    """
    home = tmp / "home"
    home.mkdir(exist_ok=True)
    ro_env = {**env, "HOME": str(home)}
    ro_env.pop("XDG_CACHE_HOME", None)
    outs = [tmp / "read-only-1", tmp / "read-only-2"]
    if os.geteuid() == 0:
        tmp.chmod(tmp.stat().st_mode | 0o055)  # nobody must reach the venv (mkdtemp: 0700)
        os.chown(home, 65534, 65534)
        run_as = ["setpriv", "--reuid=65534", "--regid=65534", "--clear-groups"]
        for out in outs:
            out.mkdir()
            os.chown(out, 65534, 65534)
        first = timed([*run_as, str(exe), *argv(str(outs[0]))], ro_env, home)
        second = timed([*run_as, str(exe), *argv(str(outs[1]))], ro_env, home)
    else:
        modes = {}
        for p in [package, *package.rglob("*")]:
            modes[p] = p.stat().st_mode
            p.chmod(modes[p] & ~(stat.S_IWUSR | stat.S_IWGRP | stat.S_IWOTH))
        try:
            first = timed([str(exe), *argv(str(outs[0]))], ro_env, tmp)
            second = timed([str(exe), *argv(str(outs[1]))], ro_env, tmp)
        finally:
            for p, mode in modes.items():
                p.chmod(mode)
    return first, second, len(list((home / ".cache" / "numba").rglob("*.nbi")))


def checkout(ref, folder):
    """The files of git revision ``ref`` of this repository in ``folder``."""
    folder.mkdir(parents=True)
    archive = subprocess.run(["git", "-C", str(ROOT), "archive", ref], check=True,
                             capture_output=True).stdout
    subprocess.run(["tar", "-x", "-C", str(folder)], input=archive, check=True)
    return folder


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--against", metavar="REF", help="also time this git revision")
    ap.add_argument("--read-only", action="store_true",
                    help="also time network --example from a read-only install")
    ap.add_argument("--keep", metavar="DIR", help="work in DIR and keep it")
    args = ap.parse_args()

    tmp = Path(args.keep or tempfile.mkdtemp(prefix="coldstart-"))
    tmp.mkdir(parents=True, exist_ok=True)
    env = {k: v for k, v in os.environ.items() if not k.startswith("NUMBA_CACHE")}
    env.pop("PYTHONPATH", None)
    try:
        envs = {"this checkout": make_env(tmp / "venv-new", ROOT)}
        if args.against:
            src = checkout(args.against, tmp / "src-old")
            envs[args.against] = make_env(tmp / "venv-old", src)

        # the image: rendered with the cache elsewhere, so the package's stays empty
        exe, package, _ = envs["this checkout"]
        image = tmp / "example.png"
        subprocess.run([str(exe), "render", "--example", "-o", str(image)],
                       env={**env, "NUMBA_CACHE_DIR": str(tmp / "render-cache")},
                       cwd=tmp, check=True, capture_output=True)

        commands = {
            "network": lambda out: ["network", "--example", "-o", out],
            "image": lambda out: ["image", str(image), "-o", out],
            "simulate": lambda out: ["simulate", "--preset", "demo", "-o", out],
        }
        print(f"numba {numba.__version__}, Python {sys.version.split()[0]}, "
              f"{os.cpu_count()} CPUs; {load()}")
        rows = []
        for name, argv in commands.items():
            for label, (exe, package, shipped) in envs.items():
                reset_cache(package, shipped)
                outs = [tmp / f"{label.replace(' ', '_')}-{name}-{k}" for k in (1, 2)]
                first = timed([str(exe), *argv(str(outs[0]))], env, tmp)
                second = timed([str(exe), *argv(str(outs[1]))], env, tmp)
                rows.append((name, label, first, second))
                print(f"  {name:9s} {label:14s} first {first:6.1f} s  second {second:5.1f} s  "
                      f"first/second {first / second:5.1f}  target {TARGETS[name]:4.1f} s: "
                      f"{'met' if first <= TARGETS[name] else 'NOT met'}", flush=True)
        if args.read_only:
            exe, package, shipped = envs["this checkout"]
            reset_cache(package, {})
            first, second, cached = read_only_calls(exe, package, commands["network"], env, tmp)
            print(f"  network   read-only      first {first:6.1f} s  second {second:5.1f} s  "
                  f"first/second {first / second:5.1f}  ({cached} index files under "
                  f"~/.cache/numba, {reset_cache(package, shipped)} in the package)")
        if args.against:
            for name in commands:
                new = next(r for r in rows if r[0] == name and r[1] == "this checkout")
                old = next(r for r in rows if r[0] == name and r[1] == args.against)
                print(f"  {name:9s} first call: {args.against} / this checkout "
                      f"{old[2] / new[2]:4.1f}x")
        print(load())
    finally:
        if not args.keep:
            shutil.rmtree(tmp, ignore_errors=True)


if __name__ == "__main__":
    main()

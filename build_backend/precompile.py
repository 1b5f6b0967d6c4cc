"""First calls of the commands a user starts with, so that numba writes their kernels' cache.

    python precompile.py WORKDIR

Run by the build backend (:mod:`mesoloop_build`) with ``PYTHONPATH`` at the wheel's
unpacked files: numba then writes the cache next to those files, and the backend adds it
to the wheel. Outputs go to WORKDIR, which the backend deletes. Two commands at a time on
machines with two cores or more (they compile mostly different kernels; numba's index of
a kernel both compile keeps one process's entry, and the last command, which runs alone,
compiles what is missing).

- the loops of the bundled example network; its image rendered and recognised, also at
  twice the scale (1.5 Mpx: the large images' path); the loops of a triangular lattice of
  10,000 disks (the large networks' path of the crossing test);
- the demo simulation on numba's threads with FIRE relaxation (the threaded engine that
  ``threads = "auto"`` times from 2,000 disks on);
- the demo study: simulation (serial engine), every measure, images, statistics, report.
"""

import subprocess
import sys
import time
from pathlib import Path


def mesoloop(*args):
    return [sys.executable, "-m", "mesoloop", *args]


def main(work):
    work = Path(work)
    work.mkdir(parents=True, exist_ok=True)
    lattice = triangular_lattice(work, 100)
    first = [
        [mesoloop("network", "--example", "-o", str(work / "net")),
         mesoloop("render", "--example", "-o", str(work / "example.png")),
         mesoloop("image", str(work / "example.png"), "-o", str(work / "img")),
         mesoloop("render", "--example", "--px-per-diameter", "40",
                  "-o", str(work / "example40.png")),
         mesoloop("image", str(work / "example40.png"), "-o", str(work / "img40")),
         mesoloop("network", "--particles", str(lattice[0]), "--contacts", str(lattice[1]),
                  "-o", str(work / "lattice"))],
        [mesoloop("simulate", "--preset", "demo", "--set", "integration.threads=yes",
                  "--set", "protocol.isotropic_relaxation=fire", "--no-progress",
                  "-o", str(work / "threads"))],
    ]
    last = [mesoloop("run", "--preset", "demo", "--measures", "all", "--no-progress",
                     "-o", str(work / "study"))]
    from mesoloop._parallel import default_jobs  # the wheel's own, on PYTHONPATH

    t0 = time.perf_counter()
    if default_jobs() >= 2:
        # each chain in a process of its own: a shell-free chain of commands per process
        procs = [subprocess.Popen([sys.executable, __file__, "--chain", repr(chain)],
                                  stdout=subprocess.DEVNULL) for chain in first]
        codes = [p.wait() for p in procs]
        if any(codes):
            sys.exit(f"precompile: a first command failed ({codes})")
    else:
        chain([c for ch in first for c in ch])
    chain(last)
    print(f"precompile: {time.perf_counter() - t0:.0f} s", file=sys.stderr)


def triangular_lattice(work, n):
    """An n x n triangular lattice of touching disks (1 mm), as the CSV files of
    ``network --particles --contacts``; returns their paths."""
    a = 1e-3
    particles, contacts = work / "lattice_particles.csv", work / "lattice_contacts.csv"
    with open(particles, "w") as fh:
        fh.write("id,x,y,radius\n")
        for j in range(n):
            for i in range(n):
                fh.write(f"{j * n + i},{(i + 0.5 * (j % 2)) * a!r},"
                         f"{j * a * 3**0.5 / 2!r},{0.5 * a!r}\n")
    with open(contacts, "w") as fh:
        fh.write("i,j\n")
        for j in range(n):
            for i in range(n):
                k = j * n + i
                if i + 1 < n:
                    fh.write(f"{k},{k + 1}\n")
                if j + 1 < n:
                    # the next row is shifted by half a spacing, left on even rows
                    for di in ((-1, 0) if j % 2 == 0 else (0, 1)):
                        if 0 <= i + di < n:
                            fh.write(f"{k},{k + n + di}\n")
    return particles, contacts


def chain(commands):
    for cmd in commands:
        t = time.perf_counter()
        out = subprocess.run(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
                             text=True, stdin=subprocess.DEVNULL)
        if out.returncode != 0:
            tail = out.stderr.strip().splitlines()[-1:] or [f"exit code {out.returncode}"]
            sys.exit(f"precompile: {' '.join(cmd[3:5])} failed: {tail[0]}")
        print(f"precompile: {' '.join(cmd[3:5])} {time.perf_counter() - t:.0f} s",
              file=sys.stderr)


if __name__ == "__main__":
    if sys.argv[1:2] == ["--chain"]:
        import ast

        chain(ast.literal_eval(sys.argv[2]))
    else:
        main(sys.argv[1])

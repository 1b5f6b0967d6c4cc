"""The run directory's lock where ``fcntl`` is missing (as on Windows): one writer at a time."""

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

from mesoloop import rundir

SRC = str(Path(rundir.__file__).resolve().parents[1])

#: ``python -c`` that runs the CLI with ``fcntl`` unimportable, as on Windows: a None in
#: sys.modules makes ``import fcntl`` raise ImportError before anything imports it.
WITHOUT_FCNTL = ("import sys; sys.modules['fcntl'] = None\n"
                 "from mesoloop.cli import main\n"
                 "sys.argv[0] = 'mesoloop'; main()")


def _env():
    env = dict(os.environ)
    env["PYTHONPATH"] = SRC + os.pathsep + env.get("PYTHONPATH", "")
    return env


def _mesoloop(*args):
    return [sys.executable, "-c", WITHOUT_FCNTL, *map(str, args)]


def test_fcntl_is_really_missing_in_the_wrapper():
    code = ("import sys; sys.modules['fcntl'] = None\n"
            "import mesoloop.rundir as r, filelock\n"
            "try:\n    import fcntl\nexcept ImportError:\n    print('no fcntl')\n"
            "print(filelock.FileLock is not filelock.UnixFileLock)")
    out = subprocess.run([sys.executable, "-c", code], env=_env(), capture_output=True,
                         text=True, timeout=120)
    assert out.stdout.split() == ["no", "fcntl", "True"], out.stderr


def test_simulate_without_fcntl_refuses_a_second_writer(tmp_path):
    run = tmp_path / "run"
    first = subprocess.Popen(_mesoloop("simulate", "--preset", "demo", "--particles", 50,
                                       "--max-steps", 20000, "--no-progress", "-o", run),
                             env=_env(), stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                             text=True)
    try:
        deadline = time.monotonic() + 240
        while not (run / rundir.CHECKPOINT).exists():
            assert first.poll() is None, first.communicate()
            assert time.monotonic() < deadline, "the first simulate never checkpointed"
            time.sleep(0.05)
        # paused while it holds the folder, so that the second surely meets the lock
        first.send_signal(signal.SIGSTOP)
        try:
            assert first.poll() is None
            second = subprocess.run(_mesoloop("simulate", "--preset", "demo", "--seed", 3,
                                              "--no-progress", "-o", run),
                                    env=_env(), capture_output=True, text=True, timeout=240)
            assert second.returncode == 2, second.stderr
            lines = second.stderr.strip().splitlines()
            assert len(lines) == 1, second.stderr  # one line: no warning, no traceback
            assert "in use by another mesoloop command (mesoloop simulate, pid " \
                f"{first.pid})" in lines[0]
        finally:
            first.send_signal(signal.SIGCONT)
        out, err = first.communicate(timeout=240)
    finally:
        if first.poll() is None:
            first.kill()
            first.communicate()
    assert first.returncode == 0, err
    assert "max_steps: 20000 steps" in out
    # the first run is whole and the lock is free again: nothing stale is left behind
    assert not (run / rundir.LOCK_OWNER).exists()
    third = subprocess.run([sys.executable, "-c", "import sys; sys.modules['fcntl'] = None\n"
                            "from mesoloop.rundir import RunLock\n"
                            f"with RunLock({str(run)!r}, 'analyse'): print('held')"],
                           env=_env(), capture_output=True, text=True, timeout=120)
    assert third.stdout.strip() == "held", third.stderr

"""numba's threading layer: OpenMP first, set where the engine first needs its threads,
and its threads started waiting passively.

A run from Python (no command line) gets OpenMP where it loads, its threads waiting
passively at the barriers; a user's own choice (the environment, or ``numba.config`` set
before) wins; importing mesoloop changes nothing.
"""

import os
import subprocess
import sys
import textwrap

import pytest

from mesoloop import _threads

NUMBA_DEFAULT = ["tbb", "omp", "workqueue"]

RUN = textwrap.dedent("""
    import os, sys
    import numba
    import mesoloop, mesoloop.cli, mesoloop.dem
    from mesoloop.dem import DEMSystem
    # nothing changed by importing mesoloop
    print(list(numba.config.THREADING_LAYER_PRIORITY),
          sorted(k for k in os.environ if k.startswith("NUMBA_THREADING")))
    exec(sys.argv[1])  # what the user does before the run
    s = DEMSystem([[0.0, 0.0], [2.1e-3, 0.0]], [1e-3, 1e-3], [-0.01, 0.01, -0.01, 0.01],
                  parallel=True)
    s.run(2)
    print(numba.threading_layer(), list(numba.config.THREADING_LAYER_PRIORITY))
""")


def _run(user="", script=RUN):
    """Run ``script`` in a fresh process with no NUMBA_THREADING variables; its last two lines.

    ``user`` is the code the script runs before it needs threads (the user's own setting).
    """
    environ = {k: v for k, v in os.environ.items() if not k.startswith("NUMBA_THREADING")}
    out = subprocess.run([sys.executable, "-c", script, user], env=environ,
                         capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr
    first, layer = out.stdout.strip().splitlines()[-2:]
    return first, layer


def _openmp_loads():
    try:
        from numba.np.ufunc import omppool  # noqa: F401
    except ImportError:
        return False
    return True


@pytest.mark.skipif(not _openmp_loads(), reason="numba's OpenMP layer does not load here")
def test_a_python_run_gets_openmp_and_a_user_setting_wins():
    first, layer = _run()
    assert first == f"{NUMBA_DEFAULT} []"
    # asked for by the engine (where TBB is missing numba would take OpenMP anyway)
    assert layer == "omp ['omp', 'tbb', 'workqueue']"
    # the user's numba.config, set before the run (the environment: the test below)
    assert _run("numba.config.THREADING_LAYER_PRIORITY = ['workqueue', 'omp', 'tbb']")[1] \
        == "workqueue ['workqueue', 'omp', 'tbb']"


@pytest.fixture
def fresh(monkeypatch):
    """numba's configuration as a process that has not started its threads has it."""
    from numba.core import config
    from numba.np.ufunc import parallel

    monkeypatch.setattr(_threads, "_asked", False)
    monkeypatch.setattr(parallel, "_is_initialized", False)
    monkeypatch.setattr(config, "THREADING_LAYER", "default")
    monkeypatch.setattr(config, "THREADING_LAYER_PRIORITY", list(NUMBA_DEFAULT))
    monkeypatch.delenv("NUMBA_THREADING_LAYER", raising=False)
    monkeypatch.delenv("NUMBA_THREADING_LAYER_PRIORITY", raising=False)
    monkeypatch.delenv("OMP_WAIT_POLICY", raising=False)
    monkeypatch.delenv("GOMP_SPINCOUNT", raising=False)
    # the threads of this process run already: a launch records the policy it would start
    config.launched = []
    monkeypatch.setattr(parallel, "_launch_threads", lambda: config.launched.append(
        (os.environ.get("OMP_WAIT_POLICY"), os.environ.get("GOMP_SPINCOUNT"))))
    yield config
    del config.launched


def test_openmp_is_put_first_once(fresh):
    assert _threads.prefer_openmp()
    assert fresh.THREADING_LAYER_PRIORITY == ["omp", "tbb", "workqueue"]
    # once: a later change by the user is not undone
    fresh.THREADING_LAYER_PRIORITY = list(NUMBA_DEFAULT)
    assert not _threads.prefer_openmp()
    assert fresh.THREADING_LAYER_PRIORITY == NUMBA_DEFAULT


@pytest.mark.parametrize("user", ["env layer", "env priority", "config layer",
                                  "config priority", "threads running"])
def test_a_user_setting_wins(fresh, monkeypatch, user):
    from numba.np.ufunc import parallel

    if user == "env layer":
        monkeypatch.setenv("NUMBA_THREADING_LAYER", "tbb")
    elif user == "env priority":
        monkeypatch.setenv("NUMBA_THREADING_LAYER_PRIORITY", "tbb omp workqueue")
    elif user == "config layer":
        monkeypatch.setattr(fresh, "THREADING_LAYER", "workqueue")
    elif user == "config priority":
        monkeypatch.setattr(fresh, "THREADING_LAYER_PRIORITY", ["workqueue", "tbb", "omp"])
    else:
        monkeypatch.setattr(parallel, "_is_initialized", True)
    before = list(fresh.THREADING_LAYER_PRIORITY)
    assert not _threads.prefer_openmp()
    assert fresh.THREADING_LAYER_PRIORITY == before


def test_the_threads_start_waiting_passively_and_the_environment_is_given_back(fresh):
    _threads.prefer_openmp()
    assert fresh.launched == [("PASSIVE", "1000")]
    assert "OMP_WAIT_POLICY" not in os.environ and "GOMP_SPINCOUNT" not in os.environ


@pytest.mark.parametrize("name, value", [("OMP_WAIT_POLICY", "ACTIVE"),
                                         ("GOMP_SPINCOUNT", "50")])
def test_a_users_wait_policy_wins(fresh, monkeypatch, name, value):
    monkeypatch.setenv(name, value)
    _threads.prefer_openmp()
    # not started here: numba starts them at its first threaded kernel, with the user's
    assert fresh.launched == [] and os.environ[name] == value
    assert {"OMP_WAIT_POLICY", "GOMP_SPINCOUNT"} & set(os.environ) == {name}


@pytest.mark.skipif(not _openmp_loads(), reason="numba's OpenMP layer does not load here")
def test_a_python_run_gets_openmp_threads_that_wait_passively():
    # libgomp prints the settings it started with where OMP_DISPLAY_ENV is set
    script = RUN + ("print('policy' if {'OMP_WAIT_POLICY', 'GOMP_SPINCOUNT'} & set(os.environ)"
                    " else 'none')\n")
    for policy, seen in [(None, "PASSIVE"), ("ACTIVE", "ACTIVE")]:
        environ = {k: v for k, v in os.environ.items() if not k.startswith("NUMBA_THREADING")
                   and k not in ("OMP_WAIT_POLICY", "GOMP_SPINCOUNT")}
        environ["OMP_DISPLAY_ENV"] = "verbose"
        if policy:
            environ["OMP_WAIT_POLICY"] = policy
        out = subprocess.run([sys.executable, "-c", script, ""], env=environ,
                             capture_output=True, text=True, timeout=300)
        assert out.returncode == 0, out.stderr
        assert f"OMP_WAIT_POLICY = '{seen}'" in out.stderr
        if policy is None:
            assert "GOMP_SPINCOUNT = '1000'" in out.stderr
        # the environment given back: only the user's own policy remains
        assert out.stdout.split()[-1] == ("policy" if policy else "none")

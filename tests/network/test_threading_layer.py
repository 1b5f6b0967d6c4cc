"""numba's threading layer for the contact-loop kernels: OpenMP first, as for the engine.

A Python user who traces loops (no engine, no command line) gets OpenMP where it loads; a
user's own choice wins; importing mesoloop changes nothing (the unit tests of
:func:`mesoloop._threads.prefer_openmp` itself are in tests/dem/test_threading_layer.py).
"""

import os
import subprocess
import sys
import textwrap

import pytest

NUMBA_DEFAULT = ["tbb", "omp", "workqueue"]

RUN = textwrap.dedent("""
    import os, sys
    import numba
    import mesoloop, mesoloop.network
    from mesoloop.network import find_loops
    from mesoloop.testing import synthetic_network
    print(list(numba.config.THREADING_LAYER_PRIORITY),
          sorted(k for k in os.environ if k.startswith("NUMBA_THREADING")))
    exec(sys.argv[1])  # what the user does before the call
    net = synthetic_network(4, 4, seed=1)
    assert len(find_loops(net).sides) > 0
    print(numba.threading_layer(), list(numba.config.THREADING_LAYER_PRIORITY))
""")


def _run(user=""):
    environ = {k: v for k, v in os.environ.items() if not k.startswith("NUMBA_THREADING")}
    out = subprocess.run([sys.executable, "-c", RUN, user], env=environ, capture_output=True,
                         text=True, timeout=300)
    assert out.returncode == 0, out.stderr
    return out.stdout.strip().splitlines()[-2:]


def _openmp_loads():
    try:
        from numba.np.ufunc import omppool  # noqa: F401
    except ImportError:
        return False
    return True


@pytest.mark.skipif(not _openmp_loads(), reason="numba's OpenMP layer does not load here")
def test_find_loops_gets_openmp_and_a_user_setting_wins():
    first, layer = _run()
    assert first == f"{NUMBA_DEFAULT} []"
    assert layer == "omp ['omp', 'tbb', 'workqueue']"
    assert _run("numba.config.THREADING_LAYER_PRIORITY = ['workqueue', 'omp', 'tbb']")[1] \
        == "workqueue ['workqueue', 'omp', 'tbb']"

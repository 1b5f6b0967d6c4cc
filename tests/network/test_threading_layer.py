"""numba's threading layer for the contact-loop kernels: OpenMP first, as for the engine.

A Python user who traces loops (no engine, no command line) gets OpenMP where it loads; a
user's own choice wins; importing mesoloop changes nothing (the unit tests of
:func:`mesoloop._threads.prefer_openmp` itself are in tests/dem/test_threading_layer.py).
"""

import textwrap

import pytest

from ..dem.test_threading_layer import NUMBA_DEFAULT, _openmp_loads, _run

RUN = textwrap.dedent("""
    import os, sys
    import numba
    import mesoloop, mesoloop.network
    from mesoloop.network import find_loops
    from mesoloop.testing import synthetic_network
    print(list(numba.config.THREADING_LAYER_PRIORITY),
          sorted(k for k in os.environ if k.startswith("NUMBA_THREADING")))
    exec(sys.argv[1])  # what the user does before the call
    # a network this small runs the serial builds: the threaded ones, from any size
    import mesoloop.network._kernels
    mesoloop.network._kernels.PARALLEL_MIN = 0
    net = synthetic_network(4, 4, seed=1)
    assert len(find_loops(net).sides) > 0
    print(numba.threading_layer(), list(numba.config.THREADING_LAYER_PRIORITY))
""")


@pytest.mark.skipif(not _openmp_loads(), reason="numba's OpenMP layer does not load here")
def test_find_loops_gets_openmp_and_a_user_setting_wins():
    first, layer = _run(script=RUN)
    assert first == f"{NUMBA_DEFAULT} []"
    assert layer == "omp ['omp', 'tbb', 'workqueue']"
    user = "numba.config.THREADING_LAYER_PRIORITY = ['workqueue', 'omp', 'tbb']"
    assert _run(user, script=RUN)[1] == "workqueue ['workqueue', 'omp', 'tbb']"

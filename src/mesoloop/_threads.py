"""numba's threading layer: OpenMP preferred, set when threaded kernels are first needed.

numba starts its threads once per process, with the first threaded kernel that runs, on
the first layer of ``numba.config.THREADING_LAYER_PRIORITY`` that loads (TBB first by
default). On 2 cores shared with other work the engine ran at 805 steps/s on OpenMP
against 511 on TBB (10,000 disks), and TBB's workers once fell to 12 steps/s after
contention and spun at exit; so mesoloop puts OpenMP first, before TBB (numba falls back to
the next layer where one is missing). Nothing is changed on import: :func:`prefer_openmp`
is called by the code about to run threaded kernels (the DEM engine, and
:func:`mesoloop.network.find_loops` and the crossing tests of
:mod:`mesoloop.network.planarity`; the image kernels are serial), and a user's own
choice (``NUMBA_THREADING_LAYER``, ``NUMBA_THREADING_LAYER_PRIORITY``, or the same set in
``numba.config`` before) wins.
"""

import os

__all__ = ["prefer_openmp", "PRIORITY"]

#: The order mesoloop asks for.
PRIORITY = ("omp", "tbb", "workqueue")
# numba's own default order: a priority other than this one was set by the user
_NUMBA_DEFAULT = ("tbb", "omp", "workqueue")

_asked = False


def prefer_openmp():
    """Put OpenMP first in numba's threading-layer priority, once, unless the user chose.

    Does nothing when numba's threads are already running (the layer is then fixed for
    the process), when ``NUMBA_THREADING_LAYER`` or ``NUMBA_THREADING_LAYER_PRIORITY`` is in
    the environment, or when ``numba.config`` holds a layer or a priority other than
    numba's defaults.

    Returns
    -------
    bool
        Whether the priority was set by this call.
    """
    global _asked
    if _asked:
        return False
    _asked = True
    from numba.core import config
    from numba.np.ufunc import parallel

    if getattr(parallel, "_is_initialized", False):
        return False
    if "NUMBA_THREADING_LAYER" in os.environ or "NUMBA_THREADING_LAYER_PRIORITY" in os.environ:
        return False
    if str(config.THREADING_LAYER).lower() != "default":
        return False
    if tuple(config.THREADING_LAYER_PRIORITY) != _NUMBA_DEFAULT:
        return False
    config.THREADING_LAYER_PRIORITY = list(PRIORITY)
    return True

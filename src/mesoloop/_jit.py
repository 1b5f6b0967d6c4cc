"""Helpers for compiling one kernel source more than once (private).

A threaded kernel (``parallel=True``) and its serial twin are two compilations of one
Python function. Numba's disk cache keys its entries by the function's qualified name and
source line, not by the compile options, so the twin needs a name of its own; and a driver
kernel that calls threaded kernels in one build and serial ones in the other needs its
globals rebound, so that each build types (and compiles) only the kernels it calls: a
runtime ``if parallel:`` inside one compiled driver compiles both sides, and a threaded
kernel costs about three times its serial twin to compile.
"""

import types

__all__ = []  # private


def twin(func, suffix, **rebind):
    """A copy of ``func`` named ``func.__name__ + suffix``.

    Parameters
    ----------
    func : function
        A plain Python function (a dispatcher's ``py_func``).
    suffix : str
        Appended to the name and qualified name (the disk cache's key).
    **rebind
        Globals the copy sees in place of the module's: ``name=object``. The copy's
        globals are a snapshot of the module's at this call plus these, so make it after
        everything the function refers to is defined.

    Returns
    -------
    function
    """
    if rebind:
        glob = dict(func.__globals__)
        glob.update(rebind)
    else:
        glob = func.__globals__
    copy = types.FunctionType(func.__code__, glob, func.__name__ + suffix, func.__defaults__,
                              func.__closure__)
    copy.__qualname__ = func.__qualname__ + suffix
    copy.__doc__ = func.__doc__
    copy.__module__ = func.__module__
    return copy

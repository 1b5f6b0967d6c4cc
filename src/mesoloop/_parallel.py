"""Many independent tasks on this machine's cores or on a dask.distributed cluster.

One mechanism for every stage that analyses many files (snapshots, images): processes of
this machine (``jobs``) or the workers of a running ``dask.distributed`` scheduler
(``dask``); no home-made distribution. Results come back to the caller in completion
order with their task's index, so that the caller can keep the input order in what it
writes (the outputs are then the same bytes whatever the parallelism).
"""

import importlib
import os

__all__ = ["default_jobs", "map_tasks", "share_cores"]


def default_jobs():
    """The number of processes analyses use by default: the cores this process may use.

    Returns
    -------
    int
        At least 1: the CPU affinity's size where the system has one, else the CPU count.
    """
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # not on every system
        return max(1, os.cpu_count() or 1)


def map_tasks(func, tasks, collect, *, jobs=1, dask=None, first_here=False):
    """Run ``func(*task)`` for every task and hand each result to ``collect(k, result)``.

    Parameters
    ----------
    func : callable
        A module-level function (it is pickled for other processes).
    tasks : list of tuple
        Its arguments, one tuple per task (picklable).
    collect : callable
        ``collect(k, result)`` is called in this process as each task ends, ``k`` the
        task's index in ``tasks``.
    jobs : int
        Processes on this machine; 1 runs the tasks here, in order.
    dask : str or distributed.Client, optional
        The address of a ``dask.distributed`` scheduler (or a client): the tasks are
        sent to its workers instead.
    first_here : bool
        With ``jobs`` > 1, run the first task in this process before the others go to
        the workers (which start meanwhile). For tasks that run numba kernels: the first
        call compiles them and writes numba's disk cache, which the workers then load;
        started together on a fresh install, every worker would compile every kernel
        (numba's cache takes no lock, so nothing stops them), each as slowly as one.

    Notes
    -----
    Exceptions raised by ``func`` other than what it returns are bugs and propagate; on
    an interruption the tasks not started are cancelled.
    """
    if dask is not None:
        return _with_dask(func, tasks, collect, dask)
    if jobs <= 1 or len(tasks) <= 1:
        for k, task in enumerate(tasks):
            collect(k, func(*task))
        return None
    import concurrent.futures as cf
    import multiprocessing as mp

    # spawn: a forked child of a process whose numba threads already ran (the simulation
    # before the analysis in 'mesoloop run') can hang; spawned workers start clean
    ctx = mp.get_context("spawn")
    first = 1 if first_here else 0
    workers = min(jobs, len(tasks) - first)
    # each worker's numba threads get its share of the cores: N workers of all the cores'
    # threads each would put N threads on every core in the threaded kernels
    share = max(1, default_jobs() // workers)
    with cf.ProcessPoolExecutor(max_workers=workers, mp_context=ctx,
                                initializer=share_cores, initargs=(share,)) as pool:
        if first:
            for _ in range(workers):  # start the workers: they import while this runs
                pool.submit(importlib.import_module, func.__module__)
            collect(0, func(*tasks[0]))
        futures = {pool.submit(func, *task): k for k, task in enumerate(tasks) if k >= first}
        try:
            for fut in cf.as_completed(futures):
                collect(futures[fut], fut.result())
        except BaseException:
            for fut in futures:
                fut.cancel()
            raise
    return None


def share_cores(threads):
    """This process's numba threads: its share of the cores, ``threads`` at most.

    numba's threads start here (``numba.set_num_threads`` starts them), so on OpenMP and
    waiting passively first (:func:`mesoloop._threads.prefer_openmp`).

    Parameters
    ----------
    threads : int or None
        The most threads the threaded kernels use in this process (None: all numba has).
    """
    if not threads:
        return
    import numba

    from ._threads import prefer_openmp

    prefer_openmp()
    numba.set_num_threads(max(1, min(int(threads), numba.config.NUMBA_NUM_THREADS)))


def _with_dask(func, tasks, collect, address):
    from .errors import InputError

    try:
        from distributed import Client, as_completed
    except ImportError:
        raise InputError('needs dask.distributed: pip install "mesoloop[dask]"',
                         "--dask") from None
    own = not isinstance(address, Client)
    try:
        client = Client(address, timeout=10) if own else address
    except (OSError, TimeoutError) as exc:
        raise InputError(f"cannot reach the dask scheduler ({exc})", address) from None
    try:
        futures = [client.submit(func, *task, pure=False) for task in tasks]
        index = {fut.key: k for k, fut in enumerate(futures)}
        try:
            for fut in as_completed(futures):
                collect(index[fut.key], fut.result())
        except BaseException:
            client.cancel(futures)
            raise
    finally:
        if own:
            client.close()
    return None

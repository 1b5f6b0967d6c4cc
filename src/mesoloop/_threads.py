"""numba's threads: OpenMP preferred and waiting passively, and a chooser that measures.

numba starts its threads once per process, with the first kernel that holds a threaded
loop (loading it is enough), on the first layer of ``numba.config.THREADING_LAYER_PRIORITY``
that loads (TBB first by default). On 2 cores shared with other work the engine ran at 805
steps/s on OpenMP against 511 on TBB (10,000 disks), and TBB's workers once fell to 12
steps/s after contention and spun at exit; so mesoloop puts OpenMP first, before TBB (numba
falls back to the next layer where one is missing).

OpenMP's threads spin at each barrier before they sleep (GNU libgomp: 300,000 turns). A
DEM step holds two barriers and lasts half a millisecond at 10,000 disks, so on a busy
machine the spinning threads took the cores from the thread doing the work: with one busy
process beside it the threaded engine ran at 0.14x one core (12.5 s against 1.8 s for
2,000 steps), 0.37x with 10,000 turns; waiting passively (no spin) it ran at 0.9x, but on
free cores at 1.65-1.75x instead of 1.9x (the sleeping threads wake late for the next
region). So the threads are started waiting passively after 1,000 turns
(``OMP_WAIT_POLICY=PASSIVE`` and ``GOMP_SPINCOUNT=1000`` while they start; libgomp reads
them then): 1.9-2.0x on free cores, about 0.9x beside a busy process, unless the user set
either. Two threads on a core shared with another process still lose to one thread:
:class:`ThreadChooser` measures and takes the faster.

Nothing is changed on import: :func:`prefer_openmp` is called by the code about to run
threaded kernels (the DEM engine, :func:`mesoloop.network.find_loops` and the crossing tests
of :mod:`mesoloop.network.planarity`; the image kernels are serial), and a user's own choice
(``NUMBA_THREADING_LAYER``, ``NUMBA_THREADING_LAYER_PRIORITY``, ``OMP_WAIT_POLICY``,
``GOMP_SPINCOUNT``, or the same set in ``numba.config`` before) wins.
"""

import os

__all__ = ["prefer_openmp", "PRIORITY", "WAIT_POLICY", "SPIN_COUNT", "ThreadChooser",
           "compile_count"]

#: The order mesoloop asks for.
PRIORITY = ("omp", "tbb", "workqueue")
#: OpenMP's wait policy the threads start with, unless ``OMP_WAIT_POLICY`` or
#: ``GOMP_SPINCOUNT`` is set,
WAIT_POLICY = "PASSIVE"
#: after spinning this many turns at a barrier (GNU libgomp's ``GOMP_SPINCOUNT``; its
#: default 300,000, ``PASSIVE`` alone 0).
SPIN_COUNT = 1000
# numba's own default order: a priority other than this one was set by the user
_NUMBA_DEFAULT = ("tbb", "omp", "workqueue")

#: The most choices :meth:`ThreadChooser.summary` keeps (the latest).
MAX_CHOICES = 2000

_asked = False


def prefer_openmp():
    """Put OpenMP first in numba's threading-layer priority and start the threads waiting
    passively, once, unless the user chose.

    The priority is left alone when ``NUMBA_THREADING_LAYER`` or
    ``NUMBA_THREADING_LAYER_PRIORITY`` is in the environment or ``numba.config`` holds a
    layer or a priority other than numba's defaults. The threads are then started with
    ``OMP_WAIT_POLICY`` set to :data:`WAIT_POLICY` and ``GOMP_SPINCOUNT`` to
    :data:`SPIN_COUNT`, unless the environment has either; the environment is given back
    as it was once they run. Nothing is done when numba's
    threads are already running (the layer and the policy are then fixed for the process).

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
    user_layer = ("NUMBA_THREADING_LAYER" in os.environ
                  or "NUMBA_THREADING_LAYER_PRIORITY" in os.environ
                  or str(config.THREADING_LAYER).lower() != "default"
                  or tuple(config.THREADING_LAYER_PRIORITY) != _NUMBA_DEFAULT)
    if not user_layer:
        config.THREADING_LAYER_PRIORITY = list(PRIORITY)
    _start_passive(parallel)
    return not user_layer


def _start_passive(parallel):
    """Start numba's threads with OpenMP's passive wait after a short spin, unless the user
    set a policy."""
    launch = getattr(parallel, "_launch_threads", None)
    if launch is None or "OMP_WAIT_POLICY" in os.environ or "GOMP_SPINCOUNT" in os.environ:
        return  # numba starts them itself at the first threaded kernel
    os.environ["OMP_WAIT_POLICY"] = WAIT_POLICY
    os.environ["GOMP_SPINCOUNT"] = str(SPIN_COUNT)
    try:
        launch()
    finally:
        del os.environ["OMP_WAIT_POLICY"], os.environ["GOMP_SPINCOUNT"]


_compiles = [0]
_listening = []


def compile_count():
    """How many compiles numba has started in this process since the first call.

    The first call installs a listener of numba's ``numba:compile`` events (a process-wide
    registration, made where a :class:`ThreadChooser` is first needed, not on import).

    Returns
    -------
    int
    """
    if not _listening:
        from numba.core import event

        class _Counter(event.Listener):
            def on_start(self, ev):
                _compiles[0] += 1

            def on_end(self, ev):
                pass

        event.register("numba:compile", _Counter())
        _listening.append(True)
    return _compiles[0]


class ThreadChooser:
    """Chooses between numba's threads and one core by timing both, again now and then.

    The caller runs its kernel in windows of :attr:`window_left` steps at most, on threads
    when :attr:`threaded` says so, and tells :meth:`record` how many steps it did and how
    long they took. The first window warms up (not counted), then one window on threads
    and one on a single core are timed and the faster goes on. Every ``every`` windows of
    the one going on (doubling up to ``max_every`` while the choice stands, back to
    ``every`` when it changes), and at once when a window of it runs below ``drop`` times
    its best since the last choice (the machine got busier), the other is timed for one
    window; it takes over when it was faster by ``margin``. Each window lasts about
    ``window_s`` seconds (sized from the latest rate; a timing over less than a third of
    that, or one during which numba compiled, is taken again before anything is chosen by
    it).

    Parameters
    ----------
    window_s : float
        Seconds a timed window aims at.
    every, max_every : int
        Windows between two timings of the other way, at first and at most.
    margin : float
        How much faster the other way must be to take over.
    drop : float
        A window this much slower than its way's best asks for a timing at once.

    Notes
    -----
    The choice never changes a result where the kernels give the same numbers either way
    (the DEM engine's do, bit for bit). With the other way timed one window in ``every``
    (16 to 64), a choice costs at most a few per cent against the better way held fixed.
    """

    def __init__(self, window_s=0.25, every=16, max_every=64, margin=1.05, drop=0.7):
        self.window_s = float(window_s)
        self.every = int(every)
        self.max_every = int(max_every)
        self.margin = float(margin)
        self.drop = float(drop)
        #: Whether the next window runs on threads.
        self.threaded = True
        #: Steps the current window still has.
        self.window_left = 20
        self._phase = "warm"
        self._window_steps = 20
        self._steps = 0
        self._seconds = 0.0
        self._compiled = False
        self._rate = {True: 0.0, False: 0.0}  # steps/s of each way's latest timed window
        self._best = 0.0
        self._interval = self.every
        self._runs = 0
        #: (step, threaded steps/s, serial steps/s, 1.0 if threads chosen) at each choice.
        self.decisions = []
        #: Steps run on threads and on one core.
        self.steps_threaded = 0
        self.steps_serial = 0

    def record(self, steps, seconds, step, compiled=False):
        """Account a kernel call of the current window.

        Parameters
        ----------
        steps : int
            Steps it did.
        seconds : float
            Wall-clock seconds it took (with any rebuild of its lists).
        step : int
            The caller's step count after it (for :attr:`decisions`).
        compiled : bool
            numba compiled something during the call (:func:`compile_count` moved): the
            window's time is not that of its steps, and it is timed again.
        """
        if self.threaded:
            self.steps_threaded += steps
        else:
            self.steps_serial += steps
        self._steps += steps
        self._seconds += seconds
        self._compiled = self._compiled or compiled
        self.window_left -= steps
        if self.window_left > 0:
            return
        if self._compiled and self._phase != "warm":
            # a first call's compile (e.g. the serial build, or FIRE's) is not a step's
            # cost: the same way is timed again
            self._steps, self._seconds, self._compiled = 0, 0.0, False
            self.window_left = self._window_steps
            return
        self._compiled = False
        seconds = self._seconds
        rate = self._steps / seconds if seconds > 0.0 else float("inf")
        self._steps, self._seconds = 0, 0.0
        if self._phase != "warm":
            self._rate[self.threaded] = rate
            if rate < float("inf"):
                self._window_steps = int(min(max(self.window_s * rate, 10), 1_000_000))
            if self._phase in ("first", "probe") and seconds < 0.3 * self.window_s:
                # too short to judge by (the first windows are sized in steps): again,
                # sized in time now
                self.window_left = self._window_steps
                return
        self._next(rate, step)
        self.window_left = self._window_steps

    def _next(self, rate, step):
        if self._phase == "warm":
            self._phase = "first"  # time the threads, then one core
        elif self._phase == "first":
            self._phase, self.threaded = "probe", False
        elif self._phase == "probe":
            self._choose(step)
        else:  # "run"
            self._runs += 1
            self._best = max(self._best, rate)
            if self._runs >= self._interval or rate < self.drop * self._best:
                self._phase, self.threaded = "probe", not self.threaded

    def _choose(self, step):
        probed = self.threaded
        held = not probed
        switch = self._rate[probed] > self.margin * self._rate[held]
        if self.decisions and not switch:
            self._interval = min(2 * self._interval, self.max_every)
        else:
            self._interval = self.every
        self.threaded = probed if switch else held
        self.decisions.append((float(step), self._rate[True], self._rate[False],
                               1.0 if self.threaded else 0.0))
        self._phase, self._runs, self._best = "run", 0, 0.0

    def summary(self, earlier=None):
        """What was chosen and when, for a run's record.

        Parameters
        ----------
        earlier : dict, optional
            The summary of an earlier session of the same run, continued here.

        Returns
        -------
        dict
            ``steps_threaded``, ``steps_serial`` and ``choices``: a list of
            ``[step, threaded steps/s, serial steps/s, "threads" or "serial"]``, the
            latest :data:`MAX_CHOICES`.
        """
        earlier = earlier or {"steps_threaded": 0, "steps_serial": 0, "choices": []}
        choices = list(earlier["choices"]) + [
            [int(s), round(t, 1), round(r, 1), "threads" if c else "serial"]
            for s, t, r, c in self.decisions]
        # a run of days keeps its latest choices, not a file of megabytes
        choices = choices[-MAX_CHOICES:]
        return {"steps_threaded": int(earlier["steps_threaded"]) + self.steps_threaded,
                "steps_serial": int(earlier["steps_serial"]) + self.steps_serial,
                "choices": choices}


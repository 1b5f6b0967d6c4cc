"""``threads = "auto"``: threads timed against one core, the faster taken, the same numbers.

The chooser is driven here by a model of the machine (seconds per step of each way, which
the test changes to make the machine busy or free), so what it chooses, how fast it
notices a change and what its timings cost are checked without timing anything; then the
engine switching between the two every few steps gives bit for bit the numbers of one
way, and a run records what was chosen in ``simulation.json``, across a resume.
"""

import functools
import json

import numpy as np
import pytest

from mesoloop import _threads, rundir
from mesoloop._threads import ThreadChooser
from mesoloop.config import preset, replace_values
from mesoloop.dem import DEMSystem, run_biaxial
from mesoloop.dem import engine as engine_module

from .test_engine import squeezed_sample
from .test_fire import SIGMA, loose_sample


def drive(chooser, per_step, steps, at=0):
    """Run ``steps`` steps as an engine would, a step taking ``per_step[threaded]`` s;
    returns the seconds taken and the step reached."""
    seconds = 0.0
    done = 0
    while done < steps:
        n = min(chooser.window_left, steps - done, 137)  # a rebuild ends a call early
        t = n * per_step[chooser.threaded]
        chooser.record(n, t, at + done + n)
        seconds += t
        done += n
    return seconds, at + done


FREE = {True: 0.5e-3, False: 1.0e-3}  # two free cores: threads twice as fast
BUSY = {True: 2.0e-3, False: 1.0e-3}  # a busy process beside: threads half as fast


def test_on_free_cores_the_threads_are_taken_and_their_timings_cost_little():
    c = ThreadChooser()
    seconds, _ = drive(c, FREE, 200_000)
    assert [d[3] for d in c.decisions] == [1.0] * len(c.decisions)
    assert c.decisions[0][1] == pytest.approx(2000.0) and c.decisions[0][2] == pytest.approx(1000.0)
    # the other way timed one window in 16 at first, then less often
    assert c.steps_threaded + c.steps_serial == 200_000
    assert seconds <= 1.03 * 200_000 * FREE[True]
    assert len(c.decisions) < 20


def test_a_busy_machine_is_noticed_within_a_few_windows_and_the_threads_come_back():
    c = ThreadChooser()
    _, at = drive(c, FREE, 50_000)
    assert c.threaded
    window = c.window_left
    seconds, at2 = drive(c, BUSY, 50_000, at)
    assert not c.threaded
    # the first busy window is slower than the best: one core timed at once, and taken
    first_serial = next(d for d in c.decisions if d[3] == 0.0)
    assert first_serial[0] - at <= 3 * window + 137
    # under load the choice costs at most a few per cent against one core held fixed
    assert seconds <= 1.1 * 50_000 * BUSY[False]
    n = len(c.decisions)
    drive(c, FREE, 100_000, at2)
    # timed again now and then: the freed cores are taken back
    assert [d[3] for d in c.decisions[n:]][-1] == 1.0
    # one core, timed while it runs, never loses much to the threads it is held against
    seconds, _ = drive(c, BUSY, 200_000, at2 + 100_000)
    assert seconds <= 1.06 * 200_000 * BUSY[False]


def test_the_summary_carries_on_the_earlier_sessions():
    c = ThreadChooser()
    drive(c, BUSY, 20_000)
    first = c.summary()
    assert first["steps_threaded"] + first["steps_serial"] == 20_000
    assert first["choices"][-1][3] == "serial"
    d = ThreadChooser()
    drive(d, FREE, 20_000, 20_000)
    both = d.summary(first)
    assert both["steps_threaded"] + both["steps_serial"] == 40_000
    assert both["choices"][:len(first["choices"])] == first["choices"]
    assert both["choices"][-1][3] == "threads" and both["choices"][-1][0] > 20_000


class Alternating(ThreadChooser):
    """Threads and one core in turn, every few steps (windows of 10 to 23 steps)."""

    def record(self, steps, seconds, step, compiled=False):
        super().record(steps, seconds, step, compiled)
        if self.window_left == self._window_steps:  # a window ended
            self.threaded = not self.threaded
            self.window_left = 10 + step % 14


@pytest.mark.parametrize("relax", [False, True])
def test_switching_between_threads_and_one_core_gives_the_numbers_of_one_core(relax):
    def system(auto):
        pos, rad, walls = (loose_sample(600, 5) if relax else squeezed_sample(600, 5, 0.85))
        if relax:
            pos, walls = pos * 0.9, walls * 0.9
        s = DEMSystem(pos, rad, walls, damping=0.7, parallel=auto)
        s.set_walls(["servo"] * 4, [SIGMA] * 4)
        if auto:
            s.auto_threads = True
            s._chooser = Alternating(window_s=0.0)
        return s

    one, auto = system(False), system(True)
    for s in (one, auto):
        for n in (150, 251):
            (s.relax if relax else s.run)(n)
    c = auto.thread_choices()
    assert c["steps_threaded"] > 100 and c["steps_serial"] > 100
    for k in ("position", "velocity", "omega", "walls", "shear", "wall_shear", "fire"):
        assert np.array_equal(getattr(one, k), getattr(auto, k)), k
    assert one.step_count == auto.step_count == 401


def test_auto_is_the_default_from_parallel_min_disks_and_a_fixed_choice_stays_fixed(
        monkeypatch):
    pos, rad, walls = squeezed_sample(600, 5, 0.85)
    # (parallel, auto_threads) of each setting, below PARALLEL_MIN disks and from it on
    below = {"auto": (False, False), "yes": (True, False), "no": (False, False)}
    above = {"auto": (True, True), "yes": (True, False), "no": (False, False)}
    for minimum, expected in [(engine_module.PARALLEL_MIN, below), (600, above)]:
        monkeypatch.setattr(engine_module, "PARALLEL_MIN", minimum)
        for threads, flags in expected.items():
            s = DEMSystem(pos, rad, walls, threads=threads)
            assert (s.parallel, s.auto_threads) == flags, (minimum, threads)
            copy = DEMSystem.from_state_dict(s.state_dict())
            assert (copy.parallel, copy.auto_threads) == flags
        # parallel given: fixed, whatever the setting
        assert not DEMSystem(pos, rad, walls, threads="auto", parallel=True).auto_threads
    s = DEMSystem(pos, rad, walls, parallel=True)
    s.run(50)
    assert s.thread_choices() is None
    # a state from before the choice by measurement resumes with its threads fixed
    old = {k: v for k, v in s.state_dict().items() if k != "s_auto_threads"}
    assert DEMSystem.from_state_dict(old).auto_threads is False


def test_a_run_says_what_auto_chose_and_when_across_a_resume(tmp_path, monkeypatch):
    monkeypatch.setattr(engine_module, "PARALLEL_MIN", 10)  # the tiny sample chooses too
    # and in windows of a few hundred steps (a quarter of a second is 10^4 of its steps)
    monkeypatch.setattr(_threads, "ThreadChooser", functools.partial(ThreadChooser,
                                                                     window_s=2e-3))
    config = replace_values(preset("demo"), {
        "sample": {"n_particles": 40, "seed": 3},
        "protocol": {"growth_steps": 2000, "max_axial_strain": 0.003, "check_interval": 100},
        "records": {"snapshot_fine_until": 0.003, "snapshot_every_coarse": 0.002}})
    run = tmp_path / "run"
    first = run_biaxial(config, run, max_steps=3000)
    meta = json.loads((run / rundir.SIMULATION_META).read_text())
    t = meta["threads"]
    assert t["setting"] == "auto" and t["steps_threaded"] + t["steps_serial"] == first.steps
    assert t["choices"] and all(c[3] in ("threads", "serial") and c[0] <= first.steps
                                for c in t["choices"])
    res = run_biaxial(run_dir=run, resume=True)
    assert res.status == "finished"
    again = json.loads((run / rundir.SIMULATION_META).read_text())["threads"]
    assert again["steps_threaded"] + again["steps_serial"] == res.steps
    assert again["choices"][:len(t["choices"])] == t["choices"]


def test_a_window_in_which_numba_compiled_is_timed_again():
    import numba

    c = ThreadChooser()
    drive(c, FREE, 20)  # past the warm-up: timing the threads
    assert c._phase == "first" and c.threaded
    # the serial build compiles during one way's window: 100 times slower, not chosen by
    window = c.window_left
    c.record(window, window * FREE[True] * 100, 20 + window, compiled=True)
    assert c._phase == "first" and c.threaded and not c.decisions
    drive(c, FREE, 5000, 20 + window)
    assert c.decisions[0][3] == 1.0 and c.decisions[0][1] == pytest.approx(2000.0)
    # and the count the engine asks moves with numba's compiles
    before = _threads.compile_count()
    numba.njit(lambda x: x + 1)(1)
    assert _threads.compile_count() == before + 1

"""The LAMMPS engine (mesoloop.dem.lammps) against closed forms and the built-in engine.

Skipped where the ``lammps`` module cannot be loaded (``pip install "mesoloop[lammps]"``),
except the test that the missing module gives the one-line InputError.
"""

import io
import json
import subprocess
import sys
import textwrap

import numpy as np
import pytest

from mesoloop.dem import _mpi
from mesoloop.errors import InputError


def _lammps_available():
    try:
        _mpi.load()
    except InputError:
        return False
    return True


needs_lammps = pytest.mark.skipif(not _lammps_available(),
                                  reason='the lammps module is not installed '
                                         '(pip install "mesoloop[lammps]")')

KN = 1.0e8
KAPPA = 4.0 / 3.0


def hex_packing(nx=12, ny=16, radius=0.5e-3, spread=0.05, squeeze=0.995, seed=0):
    """Disks on a triangular lattice, radii radius (1 +- spread), spacing squeeze * 2 radius.

    Neighbours overlap by about (1 - squeeze) of a diameter, so the packing is loaded from
    the start; the walls touch the outer rows.
    """
    rng = np.random.default_rng(seed)
    a = 2.0 * radius * squeeze
    pos = []
    for j in range(ny):
        for i in range(nx):
            pos.append(((i + 0.5 * (j % 2)) * a + radius, j * a * np.sqrt(3) / 2 + radius))
    pos = np.array(pos)
    rad = radius * (1.0 + spread * rng.uniform(-1.0, 1.0, len(pos)))
    walls = np.array([0.0, pos[:, 0].max() + radius * 0.99, 0.0, pos[:, 1].max() + radius * 0.99])
    walls[0] = radius * 0.01
    walls[2] = radius * 0.01
    return pos, rad, walls


def make(pos, rad, walls, **kw):
    from mesoloop.dem.lammps import LammpsEngine
    opts = dict(stiffness_mode="constant", kn=KN, stiffness_ratio=KAPPA, damping=0.0,
                friction=0.5)
    opts.update(kw)
    return LammpsEngine(pos, rad, walls, **opts)


# ------------------------------------------------------------------------------ no lammps
def test_missing_lammps_is_one_input_error(monkeypatch):
    from mesoloop.dem import lammps as L
    monkeypatch.setattr(_mpi, "_loaded", {})
    # a None entry makes `import lammps` raise ImportError
    monkeypatch.setitem(sys.modules, "lammps", None)
    pos, rad, walls = hex_packing(3, 3)
    with pytest.raises(InputError) as err:
        L.LammpsEngine(pos, rad, walls)
    text = str(err.value)
    assert 'pip install "mesoloop[lammps]"' in text
    assert "\n" not in text and text.count(". ") == 0


# ------------------------------------------------------------------------------ one contact
@needs_lammps
def test_single_contact_normal_force_closed_form():
    """kn * overlap at the start, and after one velocity-Verlet step from rest."""
    rad = np.array([0.5e-3, 0.4e-3])
    delta = 0.05e-3
    pos = np.array([[0.0, 0.0], [rad.sum() - delta, 0.0]])
    e = make(pos, rad, [-0.01, 0.01, -0.01, 0.01])
    try:
        m = e.measure()
        assert m.contacts.tolist() == [[0, 1]]
        assert m.normal_force[0] == pytest.approx(KN * delta, rel=1e-12)
        assert m.elastic_energy == pytest.approx(0.5 * KN * delta**2, rel=1e-12)
        assert m.wall_contacts.shape == (0, 2)
        e.run(1)
        # x(dt) = x(0) + F dt^2 / (2 m) for each disk, apart along the line of centres
        mass = 2650.0 * np.pi * rad**2
        d1 = delta - KN * delta * e.dt**2 / 2 * (1 / mass[0] + 1 / mass[1])
        m = e.measure()
        assert m.normal_force[0] == pytest.approx(KN * d1, rel=1e-9)
        # momentum: equal and opposite forces
        p = mass[:, None] * e.velocity
        assert np.abs(p.sum(axis=0)).max() < 1e-12 * np.abs(p).max()
    finally:
        e.close()


@needs_lammps
def test_wall_contact_and_shear_sign_like_the_builtin_engine():
    """A disk pressed into the left wall, and a sliding pair: signs and sizes of the forces."""
    r = 0.5e-3
    ov = 0.02e-3
    e = make(np.array([[r - ov, 0.0]]), np.array([r]), [0.0, 0.01, -0.01, 0.01])
    try:
        m = e.measure()
        assert m.wall_contacts.tolist() == [[0, 0]]
        assert m.wall_normal_force[0] == pytest.approx(KN * ov, rel=1e-9)
        assert m.wall_force[0] == pytest.approx(KN * ov, rel=1e-9)
        assert np.all(m.wall_force[1:] == 0)
        assert m.wall_stress[0] == pytest.approx(KN * ov / 0.02, rel=1e-9)
        # Love stress of one wall contact: l = (R - ov) n_out, force -kn ov n_out on the disk
        area = 0.01 * 0.02
        assert m.love[0, 0] == pytest.approx((r - ov) * KN * ov / area, rel=1e-9)
    finally:
        e.close()
    # j slides along +y past i (t = (-n_y, n_x) = +y, n from i to j): the shear force of j on
    # i (the built-in engine's sign convention) is +ks v dt after one step
    rad = np.array([0.5e-3, 0.5e-3])
    pos = np.array([[0.0, 0.0], [rad.sum() - 1e-6, 0.0]])
    vel = np.array([[0.0, 0.0], [0.0, 0.2]])
    e = make(pos, rad, [-0.01, 0.01, -0.01, 0.01], velocity=vel, friction=10.0)
    try:
        e.run(1)
        m = e.measure()
        expected = KN / KAPPA * 0.2 * e.dt
        # the frame turns by v dt / d = 3e-4 rad in the step and the disks separate at about
        # 0.04 m/s: the increment is ks v dt to about 1e-4
        assert m.shear_force[0] == pytest.approx(expected, rel=1e-3)
        # j is dragged back: the force on j is along -y
        assert e.velocity[1, 1] < 0.2
    finally:
        e.close()


# ------------------------------------------------------------------------------ stiffness
@needs_lammps
def test_deformability_binning_within_one_percent_for_every_pair():
    from mesoloop.dem.lammps import stiffness_types
    rng = np.random.default_rng(3)
    rad = rng.uniform(0.4e-3, 0.6e-3, 400)
    types, table, worst = stiffness_types(rad, 0.01)
    # every pair of disks, against kn / (E* t) = 2 min(R1, R2) / (R1 + R2)
    r1, r2 = np.meshgrid(rad, rad, indexing="ij")
    exact = 2.0 * np.minimum(r1, r2) / (r1 + r2)
    approx = table[types[:, None], types[None, :]]
    off = ~np.eye(rad.size, dtype=bool)
    err = np.abs(approx / exact - 1.0)[off]
    assert err.max() < 0.01
    assert err.max() <= worst + 1e-12
    assert table.shape[0] == types.max() + 1
    # fewer bins would not do (the smallest number is chosen)
    _, _, worse = stiffness_types(rad, n_types=table.shape[0] - 1)
    assert worse >= 0.01
    # LAMMPS applies the table: a contact's normal force over its overlap
    i, j = int(np.argmin(rad)), int(np.argmax(rad))
    delta = 0.01e-3
    pos = np.array([[0.0, 0.0], [rad[i] + rad[j] - delta, 0.0]])
    e = make(pos, rad[[i, j]], [-0.01, 0.01, -0.01, 0.01], stiffness_mode="deformability",
             effective_modulus=1e8)
    try:
        assert e.kn_max_error < 0.01
        kn = e.measure().normal_force[0] / delta
        assert kn == pytest.approx(2e8 * min(rad[i], rad[j]) / (rad[i] + rad[j]), rel=0.01)
    finally:
        e.close()


# ------------------------------------------------------------------------------ measure
@needs_lammps
def test_measure_matches_the_builtin_engine_on_a_static_packing():
    """Same disks, no history: the same contacts, forces, sums and Love stress.

    Both compute kn * overlap from the same positions, so the forces agree to rounding
    (1e-12 relative); shear forces are zero in both (no history yet).
    """
    from mesoloop.dem import DEMSystem
    pos, rad, walls = hex_packing()
    b = DEMSystem(pos, rad, walls, stiffness_mode="constant", kn=KN, stiffness_ratio=KAPPA,
                  damping=0.7, friction=0.5, parallel=False)
    e = make(pos, rad, walls, damping=0.7)
    try:
        mb, ml = b.measure(), e.measure()
    finally:
        e.close()
    assert mb.contacts.shape[0] > 300
    np.testing.assert_array_equal(ml.contacts, mb.contacts)
    np.testing.assert_allclose(ml.normal_force, mb.normal_force, rtol=1e-12)
    np.testing.assert_array_equal(ml.shear_force, 0.0)
    np.testing.assert_array_equal(ml.wall_contacts, mb.wall_contacts)
    np.testing.assert_allclose(ml.wall_normal_force, mb.wall_normal_force, rtol=1e-9)
    np.testing.assert_allclose(ml.wall_force, mb.wall_force, rtol=1e-9)
    np.testing.assert_allclose(ml.wall_stress, mb.wall_stress, rtol=1e-9)
    np.testing.assert_allclose(ml.love, mb.love, rtol=1e-9, atol=1e-9 * np.abs(mb.love).max())
    assert ml.elastic_energy == pytest.approx(mb.elastic_energy, rel=1e-9)
    assert ml.unbalanced_ratio == pytest.approx(mb.unbalanced_ratio, rel=1e-9)
    assert ml.coordination_number == mb.coordination_number
    assert ml.n_rattlers == mb.n_rattlers


@needs_lammps
def test_measure_in_the_deformability_mode_within_the_binning_error():
    """Per-type-pair kn: each normal force within kn_max_error (< 1 %) of the built-in's."""
    from mesoloop.dem import DEMSystem
    pos, rad, walls = hex_packing(spread=0.2, squeeze=0.9, seed=4)
    opts = dict(stiffness_mode="deformability", effective_modulus=1e8, damping=0.7)
    b = DEMSystem(pos, rad, walls, parallel=False, **opts)
    e = make(pos, rad, walls, **opts)
    try:
        mb, ml = b.measure(), e.measure()
        err = e.kn_max_error
    finally:
        e.close()
    assert 0 < err < 0.01
    np.testing.assert_array_equal(ml.contacts, mb.contacts)
    assert np.abs(ml.normal_force / mb.normal_force - 1).max() <= err * (1 + 1e-9)
    # walls: 2 E* t whatever the radius, exact
    np.testing.assert_allclose(ml.wall_normal_force, mb.wall_normal_force, rtol=1e-9)


# ------------------------------------------------------------------------------ servo
@needs_lammps
def test_servo_holds_the_target_stress_and_stop_height_is_exact():
    pos, rad, walls = hex_packing()
    e = make(pos, rad, walls, damping=0.7)
    try:
        target = 2.0e4
        e.set_walls(["servo"] * 4, [target] * 4)
        e.run(3000)
        stresses = []
        for _ in range(10):
            e.run(100)
            stresses.append(e.measure().wall_stress)
        stresses = np.array(stresses)
        assert np.abs(stresses.mean(axis=0) / target - 1).max() < 0.02
        # the top wall at 0.05 m/s down: the height falls by 0.05 dt a step
        e.set_walls(["servo", "servo", "velocity", "velocity"], [target, target, 0.0, -0.05])
        h0 = e.walls[3] - e.walls[2]
        stop = h0 - 0.05 * e.dt * 41.5
        done = e.run(10_000, stop_height=stop)
        assert done == 42
        assert e.walls[3] - e.walls[2] <= stop
        assert e.run(5) == 5  # a halted run does not stop the next one
    finally:
        e.close()


@needs_lammps
def test_a_disk_from_far_meets_the_wall_its_fix_did_not_see(monkeypatch):
    """Each wall's fix sees only the disks near it; a disk thrown at a wall from outside
    that group in one long run stops the run at the guard, joins the group and bounces
    (elastic: no damping, frictionless wall) as in runs of 50 steps, each with new groups."""
    from mesoloop.dem import lammps as L

    r = 0.5e-3
    walls = [0.0, 0.02, -0.01, 0.01]

    def thrown(chunks):
        e = make(np.array([[0.012, 0.0]]), np.array([r]), walls, friction=0.0)
        try:
            v0 = 0.4 * e._p["near_margin"] / (L._GUARD_EVERY * e.dt)  # 0.4 margin per guard interval
            e.close()
            e = make(np.array([[0.012, 0.0]]), np.array([r]), walls, friction=0.0,
                     velocity=[[-v0, 0.0]])
            steps = int(2.0 * (0.012 - r) / (v0 * e.dt)) + 200
            calls = []
            monkeypatch.setattr(e, "_run_command",
                                lambda n, f=e._run_command: calls.append(n) or f(n))
            done = sum(e.run(min(chunks, steps - k)) for k in range(0, steps, chunks))
            assert done == steps
            return e.position.copy(), e.velocity.copy(), v0, len(calls)
        finally:
            e.close()

    pos, vel, v0, calls = thrown(10**9)
    assert calls > 1  # the guard stopped the run: the disk came near the wall from outside
    # back from the wall at its speed (the contact lasts about 6 steps: a few % of energy
    # error of the step where the overlap starts)
    assert vel[0, 0] == pytest.approx(v0, rel=0.05)
    assert abs(vel[0, 1]) < 1e-12 * v0
    pos50, vel50, _, _ = thrown(50)
    assert np.array_equal(pos, pos50) and np.array_equal(vel, vel50)


# ------------------------------------------------------------------------------ checkpoint
@needs_lammps
def test_checkpoint_round_trip_continues_the_run():
    """state_dict -> npz -> from_state_dict: the same steps, bitwise, on every restore.

    On the same number of ranks the atoms stay in their order and the neighbour lists are
    built alike, so the resumed run repeats the uninterrupted one to the bit. The state is
    restored 30 times in one process: LAMMPS's restart does not hold the pair style's global
    cutoff, and a restore that left it to whatever its memory held ran with a wrong cutoff
    in some restores only (contacts dropped, the box refused, or other neighbour lists whose
    other order of summation parted the runs at the last bits).
    """
    from mesoloop.dem.lammps import LammpsEngine
    pos, rad, walls = hex_packing()
    e = make(pos, rad, walls, damping=0.7, stiffness_mode="deformability")
    try:
        e.set_walls(["servo", "servo", "velocity", "velocity"], [2e4, 2e4, 0.0, -0.05],
                    [50, 50, 0, 0])
        e.run(300, friction=0.3)
        buf = io.BytesIO()
        np.savez(buf, **e.state_dict())
        buf.seek(0)
        with np.load(buf) as z:
            state = {k: z[k] for k in z.files}
        e.run(20, friction=0.3)
        me = e.measure()
        for _ in range(30):
            f = LammpsEngine.from_state_dict(state)
            try:
                assert f.step_count == 300 and f.mu == 0.3
                f.run(20, friction=0.3)
                assert f.step_count == e.step_count == 320
                np.testing.assert_array_equal(f.position, e.position)
                np.testing.assert_array_equal(f.walls, e.walls)
                np.testing.assert_array_equal(f.wall_integral_velocity,
                                              e.wall_integral_velocity)
                mf = f.measure()
                np.testing.assert_array_equal(mf.contacts, me.contacts)
                np.testing.assert_array_equal(mf.shear_force, me.shear_force)
            finally:
                f.close()
    finally:
        e.close()


# ------------------------------------------------------------------------------ MPI
_SCRIPT = """
import json, sys
import numpy as np
from mesoloop.dem.lammps import LammpsEngine
d = np.load(sys.argv[1])
e = LammpsEngine(d["position"], d["radius"], d["walls"], stiffness_mode="constant",
                 kn=1e8, damping=0.7, friction=0.5)
e.set_walls(["servo", "servo", "velocity", "velocity"], [2e4, 2e4, 0.0, -0.05], [50] * 4)
e.run(100)
m = e.measure()
st = e.state_dict()
if e.rank == 0:
    print(json.dumps(dict(ranks=e.n_ranks, contacts=m.contacts.tolist(),
                          fn=m.normal_force.tolist(), stress=m.wall_stress.tolist(),
                          walls=e.walls.tolist(), love=m.love.tolist(),
                          restart=int(st["restart"].size))))
e.close()
"""


@needs_lammps
def test_two_ranks_give_the_one_rank_result(tmp_path):
    """The same script under mpiexec -n 1 and -n 2 (LAMMPS's domain decomposition).

    After 100 steps from a loaded packing the contacts are the same and the forces agree to
    1e-6 (the ranks sum forces in another order: round-off, slightly amplified).
    """
    from mesoloop.dem.lammps import mpiexec_command
    pos, rad, walls = hex_packing()
    np.savez(tmp_path / "p.npz", position=pos, radius=rad, walls=walls)
    script = tmp_path / "run.py"
    script.write_text(textwrap.dedent(_SCRIPT))
    out = {}
    for n in (1, 2):
        cmd = mpiexec_command(n, [sys.executable, str(script), str(tmp_path / "p.npz")])
        r = subprocess.run(cmd, check=False, capture_output=True, text=True, timeout=240)
        assert r.returncode == 0, r.stderr[-3000:]
        out[n] = json.loads(r.stdout.strip().splitlines()[-1])
    a, b = out[1], out[2]
    assert (a["ranks"], b["ranks"]) == (1, 2)
    assert a["contacts"] == b["contacts"]
    np.testing.assert_allclose(b["fn"], a["fn"], rtol=1e-6, atol=1e-6 * max(a["fn"]))
    np.testing.assert_allclose(b["stress"], a["stress"], rtol=1e-6)
    np.testing.assert_allclose(b["walls"], a["walls"], rtol=1e-9)
    np.testing.assert_allclose(b["love"], a["love"], rtol=1e-6, atol=1e-6 * np.abs(a["love"]).max())
    assert b["restart"] > 0


@needs_lammps
def test_mpiexec_command_and_bad_arguments():
    from mesoloop.dem.lammps import mpiexec_command
    cmd = mpiexec_command(3, ["python", "x.py"])
    assert cmd[1:] == ["-n", "3", "python", "x.py"] and cmd[0].endswith("mpiexec")
    with pytest.raises(InputError):
        mpiexec_command(0, ["python"])
    pos, rad, walls = hex_packing(3, 3)
    with pytest.raises(InputError, match="servo_every"):
        make(pos, rad, walls, servo_every=0)
    with pytest.raises(InputError, match="safety_factor"):
        make(pos, rad, walls, safety_factor=2.0)


_RESUME_SCRIPT = """
import json, sys
import numpy as np
from mesoloop.dem.lammps import LammpsEngine
mode, path, state_path = sys.argv[1:4]
if mode == "write":
    d = np.load(path)
    e = LammpsEngine(d["position"], d["radius"], d["walls"], stiffness_mode="deformability",
                     damping=0.7, friction=0.3)
    e.set_walls(["servo", "servo", "velocity", "velocity"], [2e4, 2e4, 0.0, -0.05],
                [50, 50, 0, 0])
    e.run(300)
    state = e.state_dict()
    if e.rank == 0:
        np.savez(state_path, **state)
else:
    with np.load(state_path) as z:
        e = LammpsEngine.from_state_dict({k: z[k] for k in z.files})
e.run(30)
m = e.measure()
if e.rank == 0:
    print(json.dumps(dict(ranks=e.n_ranks, step=e.step_count, position=e.position.tolist(),
                          walls=e.walls.tolist(), contacts=m.contacts.tolist())))
e.close()
"""


@needs_lammps
def test_a_state_written_on_two_ranks_resumes_on_one_and_on_two(tmp_path):
    """A checkpoint is not tied to the ranks that wrote it.

    Written on 2 ranks after 300 steps, then 30 steps: resumed on 2 ranks the run repeats
    the uninterrupted one bitwise; resumed on 1 rank the contacts are the same and the
    centres agree to 1e-9 d (another decomposition may sum forces in another order; here
    they came out bitwise the same too when measured).
    """
    from mesoloop.dem.lammps import mpiexec_command
    pos, rad, walls = hex_packing()
    np.savez(tmp_path / "p.npz", position=pos, radius=rad, walls=walls)
    script = tmp_path / "resume.py"
    script.write_text(textwrap.dedent(_RESUME_SCRIPT))
    state = tmp_path / "state.npz"
    out = {}
    for n, mode in ((2, "write"), (2, "read"), (1, "read")):
        cmd = mpiexec_command(n, [sys.executable, str(script), mode, str(tmp_path / "p.npz"),
                                  str(state)])
        r = subprocess.run(cmd, check=False, capture_output=True, text=True, timeout=240)
        assert r.returncode == 0, r.stderr[-3000:]
        out[n, mode] = json.loads(r.stdout.strip().splitlines()[-1])
    ref, same, one = out[2, "write"], out[2, "read"], out[1, "read"]
    assert (ref["ranks"], same["ranks"], one["ranks"]) == (2, 2, 1)
    assert ref["step"] == same["step"] == one["step"] == 330
    assert same["position"] == ref["position"] and same["walls"] == ref["walls"]
    assert one["contacts"] == ref["contacts"]
    d = 2 * rad.min()
    assert np.abs(np.array(one["position"]) - np.array(ref["position"])).max() < 1e-9 * d
    np.testing.assert_allclose(one["walls"], ref["walls"], rtol=1e-12)


def _mesoloop(*args):
    # a process of its own: --ranks starts mpiexec on this very command line
    return subprocess.run([sys.executable, "-m", "mesoloop", *map(str, args)], check=False,
                          capture_output=True, text=True, timeout=300)


@needs_lammps
def test_cli_run_stops_and_resumes_on_other_numbers_of_ranks(tmp_path):
    """``simulate --engine lammps``: 1 rank to 8,000 steps (the growth), ``--ranks 2`` to
    25,000 (the isotropic stage), 1 rank to the end; each stop's checkpoint holds its step
    and the run ends as a finished one whose isotropic stage met the criterion."""
    from mesoloop import rundir
    from mesoloop.config import preset
    run = tmp_path / "run"
    common = ["--engine", "lammps", "--no-progress"]
    res = _mesoloop("simulate", "--preset", "demo", "--particles", 60,
                    "--max-axial-strain", 0.001, "--max-steps", 8000, *common, "-o", run)
    assert res.returncode == 0, res.stderr
    for ranks, stop in ((2, 25000), (None, None)):
        with np.load(run / rundir.CHECKPOINT) as z:
            assert int(z["s_step_count"]) == (8000 if ranks else 25000)
        extra = (["--ranks", ranks] if ranks else []) + (["--max-steps", stop] if stop else [])
        # without --engine: the checkpoint's engine
        res = _mesoloop("simulate", "--resume", run, *extra, "--no-progress")
        assert res.returncode == 0, res.stderr
    before = (run / rundir.CHECKPOINT).read_bytes()
    res = _mesoloop("simulate", "--resume", run, "--engine", "builtin", "--no-progress")
    assert res.returncode == 2
    assert "written by the 'lammps' engine, not 'builtin'" in res.stderr
    assert (run / rundir.CHECKPOINT).read_bytes() == before
    sim = json.loads((run / rundir.SIMULATION_META).read_text())
    assert sim["status"] == "finished" and sim["engine"] == "lammps"
    assert sim["ranks"] == [1, 2, 1]  # the ranks of each session, in order
    assert sim["steps"]["total"] > 25000 and sim["steps"]["growth"] > 8000
    import pandas as pd
    history = pd.read_csv(run / rundir.HISTORY)
    iso = history[history["stage"] == "isotropic"].iloc[-1]
    protocol = preset("demo").protocol
    assert iso["unbalanced_ratio"] <= protocol.equilibrium_ratio
    assert abs(iso["sigma3"] / protocol.confining_stress - 1) <= protocol.stress_tolerance
    assert history["axial_strain"].iloc[-1] >= 0.001


def test_cli_ranks_need_the_lammps_engine(tmp_path):
    res = _mesoloop("simulate", "--ranks", 2, "--preset", "demo", "-o", tmp_path / "run")
    assert res.returncode == 2
    assert res.stderr.strip().splitlines() == [
        "mesoloop: error: --ranks: MPI ranks are for the LAMMPS engine; add --engine lammps"]
    assert not (tmp_path / "run").exists()


@needs_lammps
def test_a_checkpoint_of_the_python_servo_engine_resumes():
    """A state written before the servo moved into LAMMPS (walls as base + (v dt) step, no
    kept law speeds) resumes with the same walls and takes the same steps to rounding."""
    from mesoloop.dem.lammps import LammpsEngine
    pos, rad, walls = hex_packing()
    e = make(pos, rad, walls, damping=0.7)
    try:
        e.set_walls(["servo", "servo", "velocity", "velocity"], [2e4, 2e4, 0.0, -0.05],
                    [50, 50, 0, 0])
        e.run(100)
        state = e.state_dict()
        e.run(20)
        ref = e.position.copy()
    finally:
        e.close()
    old = {k: v for k, v in state.items() if k not in ("a_wall_disp", "a_wall_servo_speeds")}
    vdt = state["a_wall_velocity"] * float(state["p_dt"])
    old["a_wall_vdt"] = vdt
    old["a_wall_base"] = state["a_wall_disp"] - vdt * float(state["s_step_count"])
    f = LammpsEngine.from_state_dict(old)
    try:
        np.testing.assert_allclose(f.walls, state["a_walls"], rtol=0, atol=1e-15)
        f.run(20)
        assert np.abs(f.position - ref).max() < 1e-9 * rad.min()
    finally:
        f.close()

"""Engine invariants: neighbour search, momentum, rest, servo walls, bad input, blow-up."""

import math

import numpy as np
import pytest

from mesoloop.dem import BlowUpError, DEMSystem, make_sample
from mesoloop.dem import _kernels as K
from mesoloop.errors import InputError

R = 5e-4
E_STAR = 1e8


def brute_pairs(pos, rad, reach):
    out = set()
    n = len(rad)
    for i in range(n):
        for j in range(i + 1, n):
            if np.hypot(*(pos[j] - pos[i])) < rad[i] + rad[j] + reach:
                out.add((i, j))
    return out


def squeezed_sample(n, seed, factor=0.93):
    """A random placement squeezed so that many disks overlap (positions scaled)."""
    pos, rad, walls = make_sample(n, 0.8e-3, 1.2e-3, packing_fraction=0.5, seed=seed)
    return pos * factor, rad, walls * factor


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_cell_list_equals_all_pairs_search(seed):
    pos, rad, walls = squeezed_sample(300, seed, factor=0.8)
    reach = 1.7e-4
    s = DEMSystem(pos, rad, [walls[0] - 1, walls[1] + 1, walls[2] - 1, walls[3] + 1], skin=reach)
    listed = {(i, int(j)) for i in range(s.n)
              for j in s.nb_j[s.nb_start[i]:s.nb_start[i + 1]]}
    assert listed == brute_pairs(pos, rad, reach)
    # each particle's partners are ascending, and the reverse index lists each pair once
    for i in range(s.n):
        seg = s.nb_j[s.nb_start[i]:s.nb_start[i + 1]]
        assert np.all(np.diff(seg) > 0)
    assert sorted(s.rv_k.tolist()) == list(range(s.nb_j.size))
    for p in range(s.n):
        seg = s.rv_k[s.rv_start[p]:s.rv_start[p + 1]]
        assert np.all(s.nb_j[seg] == p) and np.all(np.diff(seg) > 0)
    touching = {tuple(c) for c in s.measure().contacts.tolist()}
    assert touching == brute_pairs(pos, rad, 0.0)
    assert len(touching) > 50


def test_contacts_stay_exact_through_rebuilds():
    # a moving, colliding gas: after every chunk the contacts found by the engine are those of
    # an all-pairs search, so no pair is ever missed between two rebuilds
    pos, rad, walls = squeezed_sample(120, 3, factor=0.6)
    rng = np.random.default_rng(0)
    s = DEMSystem(pos, rad, [walls[0] - 0.01, walls[1] + 0.01, walls[2] - 0.01, walls[3] + 0.01],
                  damping=0.0, velocity=rng.normal(0, 0.5, (120, 2)))
    rebuilds = 0
    for _ in range(10):
        before = s.ref_position.copy()
        s.run(300)
        rebuilds += not np.array_equal(before, s.ref_position)
        touching = {tuple(c) for c in s.measure().contacts.tolist()}
        assert touching == brute_pairs(s.position, s.radius, 0.0)
    assert rebuilds >= 3


def test_lists_rebuilt_on_triggers_give_the_trajectory_of_lists_rebuilt_every_step():
    # the pair list and the list of disks near the walls are kept until a disk moved half a
    # skin or a wall 1.5 skins; a contact missed in between would change the trajectory.
    # Rebuilding before every step is the obvious reference (a listed pair that does not
    # touch adds exact zeros, so the two must agree bit for bit). The walls move fast (servo
    # at a stress the loose packing cannot reach, and the top wall pushed down) and start
    # 3 mm (about 20 skins) away from disks at rest, so that only the wall trigger can bring
    # the disks they will meet into the list of disks near the walls.
    pos, rad, walls = squeezed_sample(200, 4, factor=1.0)
    walls = walls + np.array([-3e-3, 3e-3, 0.0, 3e-3])

    def system():
        s = DEMSystem(pos, rad, walls, damping=0.3, wall_friction=0.3, servo_max_velocity=2.0,
                      parallel=False)
        s.set_walls(["servo", "servo", "velocity", "velocity"], [5e5, 5e5, 0.0, -2.0])
        return s

    lazy, eager = system(), system()
    rebuilds = 0
    for _ in range(30):
        before = lazy.ref_walls.copy()
        lazy.run(100)
        rebuilds += not np.array_equal(before, lazy.ref_walls)
        for _ in range(100):
            eager.needs_rebuild = True
            eager.run(1)
    assert rebuilds >= 5
    assert np.array_equal(lazy.position, eager.position)
    assert np.array_equal(lazy.velocity, eager.velocity)
    assert np.array_equal(lazy.wall_shear, eager.wall_shear)
    assert np.array_equal(lazy.walls, eager.walls)
    # the walls did sweep into the packing: many disks touch them at the end
    assert lazy.measure().wall_contacts.shape[0] > 20


def test_no_wall_contact_is_missed_when_disk_and_wall_close_in_at_the_trigger_rates():
    # the tight case for the list of disks near the walls: a disk moves towards the top
    # wall at u and the wall comes down at 3u, so the disk trigger (half a skin) and the
    # wall trigger (1.5 skins) fire together and the gap closes by the whole 2-skin reach
    # between two rebuilds. One disk per system (a disk that has bounced would set the pace
    # of the rebuilds for all), started at gaps from 1 to 3 skins in steps of 0.05 skin;
    # against lists rebuilt before every step the trajectories must agree bit for bit, and
    # a reach or a disk trigger a little off lets some disk into the wall unseen
    skin, u, top = 1e-4, 0.05, 0.02
    for gap in np.linspace(1.0, 3.0, 41) * skin:

        def system():
            s = DEMSystem([[0.0, top - R - gap]], [R], [-0.01, 0.01, -0.05, top],
                          damping=0.0, skin=skin, velocity=[[0.0, u]], parallel=False)
            s.set_walls(["velocity"] * 4, [0.0, 0.0, 0.0, -3 * u])
            return s

        lazy, eager = system(), system()
        lazy.run(1200)
        for _ in range(1200):
            eager.needs_rebuild = True
            eager.run(1)
        assert eager.velocity[0, 1] < -u  # it met the wall and bounced off
        assert np.array_equal(lazy.position, eager.position), gap / skin
        assert np.array_equal(lazy.velocity, eager.velocity), gap / skin


def test_wall_shear_of_a_disk_taken_away_from_the_walls_is_cleared():
    # a disk sliding on the bottom wall (wall friction) carries a wall shear force; moved by
    # hand to the middle of the box (and the lists rebuilt, as the class asks), it must not
    # bring that force back when it meets a wall again
    s = DEMSystem([[0.0, 0.99 * R]], [R], [-0.01, 0.01, 0.0, 0.01], damping=0.0,
                  wall_friction=0.5, velocity=[[0.3, 0.0]], parallel=False)
    s.run(1)
    assert s.wall_shear[0, 2] != 0.0
    s.position[0] = [0.0, 0.005]
    s.needs_rebuild = True
    s.run(1)
    assert np.all(s.wall_shear == 0.0)


def test_momentum_and_angular_momentum_are_conserved():
    pos, rad, _ = squeezed_sample(150, 4, factor=0.9)
    rng = np.random.default_rng(1)
    vel = rng.normal(0, 0.05, (150, 2))
    s = DEMSystem(pos, rad, [-1, 1, -1, 1], damping=0.0, friction=0.5,
                  velocity=vel, omega=rng.normal(0, 100, 150))

    def momenta():
        p = (s.mass[:, None] * s.velocity).sum(axis=0)
        lz = np.sum(s.mass * (s.position[:, 0] * s.velocity[:, 1]
                              - s.position[:, 1] * s.velocity[:, 0]) + s.inertia * s.omega)
        scale = np.sum(s.mass * np.abs(s.velocity).sum(axis=1))
        lscale = np.sum(s.mass * np.hypot(*s.position.T) * np.hypot(*s.velocity.T))
        return p, lz, scale, lscale

    p0, l0, scale, lscale = momenta()
    s.run(100)
    me = s.measure()
    assert me.contacts.shape[0] > 10 and np.any(me.shear_force != 0)
    s.run(3000)
    p1, l1, _, _ = momenta()
    assert np.all(np.abs(p1 - p0) < 1e-12 * scale)
    # leapfrog keeps x(n) x v(n+1/2) + I w(n+1/2) exactly when the pair forces act at one
    # contact point for both disks: only rounding is left
    assert abs(l1 - l0) < 1e-10 * lscale


def square_lattice(nx, ny, overlap):
    """Equal disks on a square lattice, pressed by the walls: every force balances."""
    a = 2 * R - overlap
    xs, ys = np.meshgrid(np.arange(nx) * a, np.arange(ny) * a)
    pos = np.column_stack([xs.ravel(), ys.ravel()])
    dw = E_STAR * overlap / (2 * E_STAR)  # wall kn = 2 E* t, disk-disk kn = E* t
    walls = [-R + dw, (nx - 1) * a + R - dw, -R + dw, (ny - 1) * a + R - dw]
    return pos, walls


def test_no_drift_of_a_resting_packing():
    pos, walls = square_lattice(12, 12, 1e-7)
    s = DEMSystem(pos, np.full(144, R), walls, friction=0.5, damping=0.7)
    s.run(20000)
    assert np.abs(s.position - pos).max() < 1e-15
    me = s.measure()
    assert me.kinetic_energy < 1e-25
    assert me.contacts.shape[0] == 2 * 11 * 12
    side = walls[1] - walls[0]
    assert np.allclose(me.wall_stress, 12 * E_STAR * 1e-7 / side, rtol=1e-6)


def test_servo_wall_settles_on_its_target():
    # one disk on the floor, the top wall servo-controlled to sigma: in equilibrium the disk
    # carries F = sigma * width on both walls, so each overlap is F / (2 E* t)
    width = 0.004
    sigma = 5000.0
    s = DEMSystem([[0.0, R]], [R], [-width / 2, width / 2, 0.0, 2 * R + 2e-4], damping=0.7,
                  servo_max_velocity=0.05)
    s.set_walls(["velocity"] * 3 + ["servo"], [0.0, 0.0, 0.0, sigma])
    s.run(40000)
    me = s.measure()
    f = sigma * width
    assert me.wall_stress[3] == pytest.approx(sigma, rel=1e-6)
    assert me.wall_force[2] == pytest.approx(f, rel=1e-6)
    dw = f / (2 * E_STAR)
    assert s.walls[3] == pytest.approx(2 * R - 2 * dw, abs=1e-12)
    assert abs(s.wall_velocity[3]) < 1e-9


def test_time_step_and_bad_parameters_refused():
    pos, rad = [[0.0, 0.0], [2e-3, 0.0]], [R, R]
    walls = [-0.01, 0.01, -0.01, 0.01]
    s = DEMSystem(pos, rad, walls)
    tc = math.sqrt(2650 * math.pi * R * R / (2 * E_STAR))
    assert s.critical_dt == pytest.approx(tc)
    assert s.dt == pytest.approx(0.5 * tc)
    with pytest.raises(InputError, match="unstable"):
        DEMSystem(pos, rad, walls, dt=0.9 * tc)
    with pytest.raises(InputError, match="safety_factor"):
        DEMSystem(pos, rad, walls, safety_factor=0.9)
    with pytest.raises(InputError, match="radius"):
        DEMSystem(pos, [R, -R], walls)
    with pytest.raises(InputError, match="friction"):
        DEMSystem(pos, rad, walls, friction=-0.1)
    with pytest.raises(InputError, match="outside"):
        DEMSystem(pos, rad, [-0.01, 1e-3, -0.01, 0.01])


def test_blow_up_is_reported_with_its_step():
    # a time step far beyond the stability limit (set behind the validation's back)
    pos, walls = square_lattice(6, 6, 1e-6)
    s = DEMSystem(pos, np.full(36, R), walls, damping=0.0)
    s.dt = 5 * s.critical_dt
    with pytest.raises(BlowUpError, match=r"at step \d+") as info:
        s.run(100000)
    assert 0 < info.value.step < 100000


def test_kernels_are_deterministic_whatever_the_threads():
    import numba

    pos, rad, walls = squeezed_sample(600, 5, factor=0.85)

    def run(threads):
        old = numba.get_num_threads()
        numba.set_num_threads(max(threads, 1))
        try:
            s = DEMSystem(pos, rad, walls, damping=0.7, parallel=threads > 0)
            s.set_walls(["servo"] * 4, [2e4] * 4)
            s.run(200)
            return s.position.copy(), s.shear.copy(), s.walls.copy()
        finally:
            numba.set_num_threads(old)

    a, b, c = run(0), run(1), run(numba.config.NUMBA_NUM_THREADS)
    assert all(np.array_equal(x, y) for x, y in zip(a, b))
    assert all(np.array_equal(x, y) for x, y in zip(a, c))
    assert K.BLOCK < 600  # several blocks took part


def test_default_time_step_conserves_energy_in_a_dense_packing():
    # a pressed square lattice (4 contacts a disk, walls around), every mode kicked, friction
    # 0.5 without sliding and no damping: the default step keeps the energy, tangential
    # (rotation-coupled) springs included
    pos, walls = square_lattice(12, 12, 1e-6)
    rng = np.random.default_rng(2)
    s = DEMSystem(pos, np.full(144, R), walls, friction=0.5, damping=0.0,
                  velocity=rng.normal(0, 2e-3, (144, 2)), omega=rng.normal(0, 4.0, 144))
    e0 = s.measure().kinetic_energy + s.measure().elastic_energy
    worst = 0.0
    for _ in range(10):
        s.run(1000)
        me = s.measure()
        worst = max(worst, abs(me.kinetic_energy + me.elastic_energy - e0) / e0)
        assert np.all(np.abs(me.shear_force) < 0.5 * me.normal_force)  # no sliding
    assert np.any(me.shear_force != 0)
    assert worst < 2e-4  # 2e-5 measured; the lattice goes unstable near 1.0 sqrt(m/k_max)


def test_servo_wall_that_must_keep_moving_proportional_error_and_pi():
    # the floor rises at v: in steady state the servo top wall rises at v too. PFC's
    # proportional law then needs a standing error v / G (G = gain L t / (k dt), one contact
    # of stiffness k = 2 E* t); the PI law removes it.
    width, sigma, v = 0.004, 5000.0, 2e-3

    def run(isteps):
        s = DEMSystem([[0.0, R]], [R], [-width / 2, width / 2, 0.0, 2 * R + 1e-5], damping=0.7,
                      servo_max_velocity=0.05)
        s.set_walls(["velocity", "velocity", "velocity", "servo"], [0.0, 0.0, v, sigma],
                    integral_steps=[0, 0, 0, isteps])
        s.run(30000)
        return s, s.measure()

    s, me = run(0)
    g = 0.5 * width / (2 * E_STAR * s.dt)
    assert me.wall_stress[3] - sigma == pytest.approx(v / g, rel=1e-3)
    assert s.wall_velocity[3] == pytest.approx(v, rel=1e-6)
    s, me = run(200)
    assert abs(me.wall_stress[3] - sigma) < 1e-3 * v / g
    assert s.wall_velocity[3] == pytest.approx(v, rel=1e-6)


def test_blow_up_past_a_fast_wall_names_the_disk():
    # the kernel tests a disk against the walls at the start of the step; a wall that then
    # moves far in one step (an extreme servo cap) must not hide the disk from the report
    s = DEMSystem([[-0.01 + 2 * R, 0.0]], [R], [-0.01, 0.01, -0.01, 0.01], damping=0.0,
                  velocity=[[-2e3, 0.0]])
    s.set_walls(["velocity"] * 4, [-1e4, 0.0, 0.0, 0.0])
    with pytest.raises(BlowUpError, match=r"disk 0 left the box at step 1") as info:
        s.run(5)
    assert info.value.step == 1


def test_parameters_are_judged_as_the_configuration_judges_them():
    from mesoloop.config import replace_values
    from mesoloop.config import preset as get_preset

    pos, rad, walls = [[0.0, 0.0], [2e-3, 0.0]], [R, R], [-0.01, 0.01, -0.01, 0.01]
    # the skin: at most 2 smallest diameters, in both
    DEMSystem(pos, rad, walls, skin=2 * (2 * R))
    with pytest.raises(InputError, match="integration.skin must be in"):
        DEMSystem(pos, rad, walls, skin=2.5 * (2 * R))
    with pytest.raises(InputError, match="integration.skin must be in"):
        replace_values(get_preset("demo"), {"integration": {"skin": 2.5}})
    for name, kw, cfg in (("servo.gain", {"servo_gain": 1.5}, {"servo": {"gain": 1.5}}),
                          ("damping.alpha", {"damping": 1.0}, {"damping": {"alpha": 1.0}}),
                          ("contact.kn", {"kn": 0.0}, {"contact": {"kn": 0.0}})):
        with pytest.raises(InputError, match=name):
            DEMSystem(pos, rad, walls, **kw)
        with pytest.raises(InputError, match=name):
            replace_values(get_preset("demo"), cfg)


def test_engine_parameters_are_the_configuration_s():
    """Every field but skin and dt is a configuration parameter, with its default; a
    configuration's values reach the engine, the skin converted to metres."""
    import dataclasses

    from mesoloop.config import DEMConfig, replace_values
    from mesoloop.dem import EngineParameters

    default = DEMConfig()
    p = EngineParameters()
    named = [f for f in dataclasses.fields(EngineParameters) if "config" in f.metadata]
    assert {f.name for f in dataclasses.fields(EngineParameters)} - {f.name for f in named} \
        == {"skin", "dt"}
    for f in named:
        section, key = f.metadata["config"].split(".")
        assert getattr(p, f.name) == getattr(getattr(default, section), key), f.name
    cfg = replace_values(default, {"contact": {"friction": 0.3, "stiffness_mode": "constant"},
                                   "servo": {"gain": 0.25}, "integration": {"skin": 0.5},
                                   "damping": {"alpha": 0.1}})
    q = EngineParameters.from_config(cfg)
    assert (q.friction, q.stiffness_mode, q.servo_gain, q.damping) == (0.3, "constant", 0.25,
                                                                        0.1)
    assert q.skin == 0.5 * cfg.sample.d_min
    s = DEMSystem([[0.0, 0.0], [2e-3, 0.0]], [R, R], [-0.01, 0.01, -0.01, 0.01], q)
    assert (s.friction, s.mode, s.servo_gain, s.damping, s.skin) == (0.3, 1, 0.25, 0.1, q.skin)
    # keywords replace fields of the parameters given; an unknown one is a TypeError
    s = DEMSystem([[0.0, 0.0], [2e-3, 0.0]], [R, R], [-0.01, 0.01, -0.01, 0.01], q,
                  friction=0.1)
    assert (s.friction, s.servo_gain) == (0.1, 0.25)
    with pytest.raises(TypeError, match="frictoin"):
        DEMSystem([[0.0, 0.0], [2e-3, 0.0]], [R, R], [-0.01, 0.01, -0.01, 0.01], frictoin=0.1)
    with pytest.raises(InputError, match="contact.friction"):
        EngineParameters(friction=-1.0)

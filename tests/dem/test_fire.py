"""The FIRE relaxation of the isotropic stage: closed form, independent equilibrium checks,
determinism, checkpoints, and how the protocol chooses it."""

import math

import numpy as np
import pytest

from mesoloop.config import preset, replace_values
from mesoloop.dem import BlowUpError, DEMSystem, make_sample, run_biaxial
from mesoloop.dem import _kernels as K
from mesoloop.errors import InputError

R = 5e-4
E_STAR = 1e8
SIGMA = 2e4


def relax_to_equilibrium(s, ratio=1e-5, tolerance=5e-3, chunk=200, max_steps=200_000):
    """FIRE until the isotropic stage's criterion holds; the measurement at the end."""
    while s.step_count < max_steps:
        s.relax(chunk, friction=0.0)
        me = s.measure(0.0)
        dev = np.abs(me.wall_stress - SIGMA) / SIGMA
        if me.unbalanced_ratio < ratio and dev.max() < tolerance:
            return me
    raise AssertionError(f"no equilibrium in {max_steps} steps (ratio {me.unbalanced_ratio})")


def test_square_lattice_relaxes_to_the_closed_form_box():
    # equal disks on a loose square lattice, four servo walls at sigma: each row carries
    # f_x = sigma H t / ny, each column f_y = sigma W t / nx; a disk-disk contact
    # (kn = E* t) overlaps f / (E* t), a wall contact (2 E* t) half that, so
    # W = nx (2R - f_x / (E* t)) and H = ny (2R - f_y / (E* t)); for equal stresses
    # W / nx = H / ny = 2R / (1 + sigma / E*)
    nx, ny, gap = 6, 9, 2e-6
    a = 2 * R + gap
    xs, ys = np.meshgrid(np.arange(nx) * a, np.arange(ny) * a)
    pos = np.column_stack([xs.ravel(), ys.ravel()])
    walls = [-R - gap, (nx - 1) * a + R + gap, -R - gap, (ny - 1) * a + R + gap]
    s = DEMSystem(pos, np.full(nx * ny, R), walls, friction=0.0)
    s.set_walls(["servo"] * 4, [SIGMA] * 4)
    relax_to_equilibrium(s, ratio=1e-10, tolerance=1e-8, max_steps=100_000)
    spacing = 2 * R / (1 + SIGMA / E_STAR)
    w = s.walls
    assert (w[1] - w[0]) / nx == pytest.approx(spacing, rel=1e-9)
    assert (w[3] - w[2]) / ny == pytest.approx(spacing, rel=1e-9)
    me = s.measure(0.0)
    assert me.wall_stress == pytest.approx([SIGMA] * 4, rel=1e-8)
    # still the lattice: every row at one height, every column at one abscissa
    grid = s.position.reshape(ny, nx, 2)
    assert np.ptp(grid[:, :, 1], axis=1).max() < 1e-15
    assert np.ptp(grid[:, :, 0], axis=0).max() < 1e-15
    assert me.contacts.shape[0] == (nx - 1) * ny + nx * (ny - 1)


def net_forces(s, me):
    """The net force on each disk, summed in numpy from the measured contact forces."""
    i, j = me.contacts[:, 0], me.contacts[:, 1]
    d = s.position[j] - s.position[i]
    nrm = d / np.linalg.norm(d, axis=1)[:, None]
    f = -me.normal_force[:, None] * nrm  # on i; frictionless
    out = np.zeros((s.n, 2))
    np.add.at(out, i, f)
    np.add.at(out, j, -f)
    outward = np.array([[-1.0, 0.0], [1.0, 0.0], [0.0, -1.0], [0.0, 1.0]])
    wi, ww = me.wall_contacts[:, 0], me.wall_contacts[:, 1]
    np.add.at(out, wi, -me.wall_normal_force[:, None] * outward[ww])
    return out


def loose_sample(n, seed):
    pos, rad, walls = make_sample(n, 0.8e-3, 1.2e-3, packing_fraction=0.5, seed=seed)
    return pos, rad, walls


@pytest.mark.parametrize("seed", [0, 1])
def test_random_packing_reaches_an_equilibrium_checked_apart_from_the_engine(seed):
    pos, rad, walls = loose_sample(300, seed)
    s = DEMSystem(pos, rad, walls, friction=0.0)
    s.set_walls(["servo"] * 4, [SIGMA] * 4)
    me = relax_to_equilibrium(s)
    # the engine's own criterion, then the same balance summed here from the contacts
    fn = np.concatenate([me.normal_force, me.wall_normal_force])
    assert np.linalg.norm(net_forces(s, me), axis=1).mean() / fn.mean() < 1e-5
    # static equilibrium: the sample-average (Love) stress is the walls' stress (sum of
    # x f_x over the boundary = W times the side walls' force; the shear is not zero in
    # general: rigid walls carry a moment)
    assert me.love[0, 0] == pytest.approx(SIGMA, rel=1e-3)
    assert me.love[1, 1] == pytest.approx(SIGMA, rel=1e-3)
    # a jammed packing, not a few chains: most disks carry load
    assert me.coordination_number > 3.0


def test_fire_is_deterministic_whatever_the_threads_and_the_chunks():
    import numba

    pos, rad, walls = loose_sample(600, 5)
    pos, walls = pos * 0.9, walls * 0.9

    def run(threads, chunks):
        old = numba.get_num_threads()
        numba.set_num_threads(max(threads, 1))
        try:
            s = DEMSystem(pos, rad, walls, parallel=threads > 0)
            s.set_walls(["servo"] * 4, [SIGMA] * 4)
            for n in chunks:
                s.relax(n)
            return s.position.copy(), s.velocity.copy(), s.walls.copy(), s.fire.copy()
        finally:
            numba.set_num_threads(old)

    a = run(0, [400])
    for other in (run(1, [400]), run(numba.config.NUMBA_NUM_THREADS, [400]),
                  run(0, [1, 150, 249])):
        assert all(np.array_equal(x, y) for x, y in zip(a, other))
    assert K.BLOCK < 600  # several blocks took part


def test_relaxation_resumes_bitwise_from_its_state():
    pos, rad, walls = loose_sample(200, 2)
    s = DEMSystem(pos, rad, walls)
    s.set_walls(["servo"] * 4, [SIGMA] * 4)
    s.relax(700)
    copy = DEMSystem.from_state_dict(s.state_dict())
    assert copy.fire[K.FIRE_DT] > 0  # mid-relaxation: its step and mixing travel along
    s.relax(900)
    copy.relax(900)
    assert np.array_equal(s.position, copy.position)
    assert np.array_equal(s.walls, copy.walls)
    assert np.array_equal(s.fire, copy.fire)
    # a state from before FIRE existed (no FIRE fields) restores as not relaxing
    old = {k: v for k, v in s.state_dict().items()
           if k not in ("a_fire", "s_fire_max_dt", "s_fire_wall_mass")}
    restored = DEMSystem.from_state_dict(old)
    assert not restored.fire.any()
    assert restored.fire_max_dt == pytest.approx(0.75 * s.critical_dt)


def test_fire_step_bounds_and_the_end_of_a_relaxation():
    pos, rad, walls = loose_sample(200, 3)
    s = DEMSystem(pos, rad, walls, fire_max_time_step=0.6, fire_wall_mass=2.0)
    s.set_walls(["servo", "servo", "velocity", "servo"], [SIGMA, SIGMA, 0.0, SIGMA])
    s.relax(2000)
    f = s.fire
    assert f[K.FIRE_DT_MAX] == pytest.approx(0.6 * s.critical_dt)
    assert K.FIRE_DT_MIN * f[K.FIRE_DT_MAX] <= f[K.FIRE_DT] <= f[K.FIRE_DT_MAX]
    # wall masses: 2 disk masses per mean diameter of the wall's length at the start
    height, width = walls[3] - walls[2], walls[1] - walls[0]
    m = s.mass.mean() / (2 * rad.mean())
    assert f[K.FIRE_WALL_MASS:K.FIRE_WALL_MASS + 4] == pytest.approx(
        2.0 * m * np.array([height, height, width, width]))
    assert s.walls[2] == walls[2]  # a velocity wall at rest stays where it is
    s.end_relaxation()
    assert not s.fire.any() and not s.velocity.any() and not s.wall_velocity.any()
    with pytest.raises(InputError, match="fire_wall_mass"):
        DEMSystem(pos, rad, walls, fire_wall_mass=0.0)
    with pytest.raises(InputError, match="fire_max_time_step"):
        DEMSystem(pos, rad, walls, fire_max_time_step=math.nan)


def test_fire_blow_up_is_reported_with_the_disk():
    pos, rad, walls = loose_sample(100, 4)
    s = DEMSystem(pos, rad, walls)
    s.set_walls(["servo"] * 4, [SIGMA] * 4)
    s.relax(10)
    s.position[7] = np.nan
    with pytest.raises(BlowUpError, match="disk 7 has a non-finite position"):
        s.relax(10)


TINY = {"sample": {"n_particles": 40}, "protocol": {"growth_steps": 2000,
                                                    "max_axial_strain": 0.002},
        "records": {"snapshot_fine_until": 0.002}}


def test_the_protocol_states_the_relaxation_it_ran(tmp_path):
    import json
    import tomllib

    cfg = replace_values(preset("demo"), TINY)
    assert cfg.protocol.isotropic_relaxation == "auto"
    for way, engine in (("auto", "builtin"), ("damped", "builtin")):
        run = tmp_path / way
        res = run_biaxial(replace_values(cfg, {"protocol": {"isotropic_relaxation": way}}), run,
                          engine=engine)
        assert res.status == "finished"
        written = tomllib.loads((run / "config.toml").read_text())
        ran = {"auto": "fire", "damped": "damped"}[way]
        assert written["protocol"]["isotropic_relaxation"] == ran
        meta = json.loads((run / "simulation.json").read_text())
        assert meta["isotropic_relaxation"] == ran
        assert meta["steps"]["isotropic"] > 0
        first = res.history.iloc[0]
        assert first["unbalanced_ratio"] < 1e-5
        assert first["sigma3"] == pytest.approx(cfg.protocol.confining_stress, rel=5e-3)
    # LAMMPS has no FIRE: asked for, it is refused before anything is written
    never = tmp_path / "never"
    with pytest.raises(InputError, match="no FIRE relaxation") as info:
        run_biaxial(replace_values(cfg, {"protocol": {"isotropic_relaxation": "fire"}}), never,
                    engine="lammps")
    assert "protocol.isotropic_relaxation" in str(info.value)
    assert not never.exists()


def test_both_preparations_hand_the_loading_the_same_kind_of_state(tmp_path, monkeypatch):
    # what the isotropic stage leaves at the start of the biaxial stage, either way (docs/
    # dem.md, "Does the preparation change the loading?"): no tangential spring carried
    # into the loading (the stage is frictionless, the loading's friction starts from an
    # unstretched spring), no spin, the walls at sigma0 and the disks at rest or, damped,
    # nearly (their own motion, kept); FIRE's minimiser velocities are not handed on
    from mesoloop.dem import biaxial
    from mesoloop.network import rattler_mask

    handed = {}
    start = biaxial._Driver.start_biaxial

    def look(driver):
        sysm = driver.system
        me = sysm.measure(driver.config.contact.prep_friction)
        before = dict(shear=sysm.shear.copy(), wall_shear=sysm.wall_shear.copy(),
                      omega=sysm.omega.copy(), stress=me.wall_stress.copy(),
                      ratio=me.unbalanced_ratio, rattler=rattler_mask(me.contacts, sysm.n))
        start(driver)
        handed[driver.config.protocol.isotropic_relaxation] = dict(
            before, velocity=sysm.velocity.copy(), wall_velocity=sysm.wall_velocity.copy(),
            wall_integral=sysm.wall_integral_velocity.copy())

    monkeypatch.setattr(biaxial._Driver, "start_biaxial", look)
    cfg = replace_values(preset("demo"), TINY)
    for way in ("fire", "damped"):
        run_biaxial(replace_values(cfg, {"protocol": {"isotropic_relaxation": way}}),
                    tmp_path / way)
    assert set(handed) == {"fire", "damped"}
    s0 = cfg.protocol.confining_stress
    for way, st in handed.items():
        assert st["shear"].size > 0 and not st["shear"].any(), way
        assert not st["wall_shear"].any(), way
        assert not st["omega"].any(), way
        assert np.abs(st["stress"] - s0).max() < cfg.protocol.stress_tolerance * s0, way
        assert st["ratio"] < cfg.protocol.equilibrium_ratio, way
        assert not st["wall_integral"].any(), way  # the servo's PI term starts afresh
    fire, damped = handed["fire"], handed["damped"]
    assert not fire["velocity"].any()
    # the damped stage's residual motion, against the loading's top wall speed: the load
    # bearing disks creep; a rattler (no force, so no local damping) may keep flying
    v_top = cfg.protocol.loading_velocity
    carried = ~damped["rattler"]
    assert carried.sum() > damped["rattler"].sum()
    assert np.abs(damped["velocity"][carried]).max() < 1e-2 * v_top
    assert np.abs(damped["wall_velocity"][:2]).max() < 1e-2 * v_top

"""The engine against a plain numpy step of its model (``numpy_reference.NumpyStep``).

A dense packing with every part of the model switched on: friction (contacts at the Coulomb
limit among them), wall friction, local damping 0.7, gravity, walls touching the disks, two
servo walls (one with the PI law's integral part) and two velocity walls.

Tolerance. The reference does the same arithmetic in another order: it sums each disk's
contact forces with ``np.bincount`` and the wall forces separately (the engine: own pairs,
then the reverse pairs, then the walls, one after the other), divides by the distance where
the engine multiplies by its inverse, and divides by the mass where the engine multiplies by
its inverse. Each pair force is then within a few ulps, and a sum of n terms in another
order within (n - 1) eps sum |terms| (eps = 2.2e-16); no disk has more than about 10
contacts, so after one step the forces on disk p agree within ``64 eps S_p``, S_p the sum of
|fn| + |fs| over its contacts (times its radius for the torque), and the updated state within
1e-13 of each field's largest value (measured: 4e-15 of the largest force, 6e-16 for the
state). Over the following steps the dense contact network amplifies these differences, by
about 1.2 a step here (measured 1e-11 of the largest force and 5e-12 for the state after 50
steps): the tolerance after 50 steps is 1e-9 of each field's largest value, a factor of
about 100 above what is measured and many orders below what a wrong law gives (the tests
below break the engine on purpose and see the comparison fail).
"""

import math

import numpy as np
import pytest

from mesoloop.dem import DEMSystem, make_sample

from .numpy_reference import NumpyStep, shear_of_pairs

EPS = np.finfo(float).eps
STATE_TOL = {1: 1e-13, 50: 1e-9}


@pytest.fixture(scope="module")
def packing():
    """2000 disks grown to a dense packing, then pressed by servo walls (about 1.5 s)."""
    n = 2000
    pos, rad, walls = make_sample(n, 0.8e-3, 1.2e-3, packing_fraction=0.45, seed=1)
    scale = math.sqrt(0.45 / 0.84)
    s = DEMSystem(pos * scale, rad, walls * scale, damping=0.7, friction=0.5,
                  wall_friction=0.3, gravity=9.81, parallel=False)
    for k in range(0, 2000, 100):
        s.set_radius(rad * (scale + (1 - scale) * k / 2000))
        s.run(100)
    s.set_radius(rad.copy())
    s.set_walls(["servo"] * 4, [2e4] * 4)
    s.run(1000)
    # biaxial-like walls: servo sides (the left one PI), fixed floor, top pushed down
    s.set_walls(["servo", "servo", "velocity", "velocity"], [2e4, 2e4, 0.0, -0.05],
                integral_steps=[100, 0, 0, 0])
    s.run(20)
    s.rebuild()
    return s.state_dict()


def contact_scale(ref):
    """(3, N): sum over each disk's contacts of |fn| + |fs| (and times R for the torque)."""
    i, j, n = ref.i, ref.j, ref.n
    d = ref.position[j] - ref.position[i]
    dist = np.sqrt((d**2).sum(axis=1))
    ov = np.maximum(ref.radius[i] + ref.radius[j] - dist, 0.0)
    per_pair = ref.kn * ov + np.abs(ref.shear)
    r = ref.radius
    w = ref.walls
    gap = np.stack([ref.position[:, 0] - w[0] - r, w[1] - ref.position[:, 0] - r,
                    ref.position[:, 1] - w[2] - r, w[3] - ref.position[:, 1] - r], axis=1)
    wall = (ref.kn_wall * np.maximum(-gap, 0.0) + np.abs(ref.wall_shear)).sum(axis=1)
    s = np.bincount(i, per_pair, n) + np.bincount(j, per_pair, n) + wall
    return np.stack([s, s, s * r])


def compare(engine, ref, steps):
    """Assert that the engine and the reference agree after ``steps`` steps of each."""
    s = DEMSystem.from_state_dict(engine)
    assert s.run(steps) == steps
    for _ in range(steps):
        ref.step()
    ref.check_pairs()
    tol = STATE_TOL[steps]
    # forces of the last step: the kernels' work array holds the contact forces per disk
    forces = s._frc
    if steps == 1:
        bound = 64 * EPS * contact_scale(ref)
        assert np.all(np.abs(forces - ref.force) <= bound)
    for row in range(3):
        scale = np.abs(ref.force[row]).max()
        assert np.abs(forces[row] - ref.force[row]).max() <= tol * scale
    # every contact the engine sees is one of the pairs the reference follows
    followed = set(zip(ref.i.tolist(), ref.j.tolist()))
    assert {tuple(c) for c in s.measure().contacts.tolist()} <= followed
    fields = {
        "displacement": (s.position - ref.start_position, ref.position - ref.start_position),
        "velocity": (s.velocity, ref.velocity),
        "omega": (s.omega, ref.omega),
        "shear": (shear_of_pairs(s, ref.i, ref.j), ref.shear),
        "wall_shear": (s.wall_shear, ref.wall_shear),
        "walls": (s.walls - engine["a_walls"], ref.walls - engine["a_walls"]),
        "wall_velocity": (s.wall_velocity, ref.wall_velocity),
        "wall_force": (s.wall_force, ref.wall_force),
        "wall_integral_velocity": (s.wall_integral_velocity, ref.wall_integral_velocity),
    }
    for name, (a, b) in fields.items():
        scale = np.abs(b).max()
        assert scale > 0, f"{name}: the packing does not exercise it"
        err = np.abs(a - b).max()
        assert err <= tol * scale, f"{name}: {err:.3g} of {scale:.3g} after {steps} steps"
    return s


def test_packing_exercises_every_part_of_the_model(packing):
    s = DEMSystem.from_state_dict(packing)
    me = s.measure()
    assert s.n == 2000 and me.coordination_number > 2.5
    # contacts sliding at the Coulomb limit and others below it
    at_limit = np.abs(me.shear_force) >= 0.5 * me.normal_force * (1 - 1e-12)
    assert 50 < at_limit.sum() < 0.5 * len(at_limit)
    # every wall touched, with shear on its contacts; the PI wall carries an integral part
    assert set(me.wall_contacts[:, 1].tolist()) == {0, 1, 2, 3}
    assert np.count_nonzero(me.wall_shear_force) > 20
    assert s.wall_integral_velocity[0] != 0
    assert np.all(s.wall_mode == [1, 1, 0, 0])


@pytest.mark.parametrize("steps", [1, 50])
def test_engine_step_equals_the_numpy_reference(packing, steps):
    ref = NumpyStep(DEMSystem.from_state_dict(packing))
    compare(packing, ref, steps)


@pytest.mark.parametrize("broken", ["damping_sign", "no_wall_shear", "no_pi"])
def test_the_comparison_sees_a_wrong_law(packing, broken):
    # the reference with one part of the law changed must fail the comparison: it is
    # sensitive to each part, the engine's agreement is not an accident
    ref = NumpyStep(DEMSystem.from_state_dict(packing))
    if broken == "damping_sign":
        ref.damping = -ref.damping
    elif broken == "no_wall_shear":
        ref.wall_friction = 0.0
    else:
        ref.wall_integral_steps[:] = 0.0
    with pytest.raises(AssertionError):
        compare(packing, ref, 1)

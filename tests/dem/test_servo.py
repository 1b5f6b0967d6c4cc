"""The servo law, written once (mesoloop.dem._kernels.servo_velocities), against a step
worked out by hand, and both engines applying it to one state.

The numbers: walls x in [0, 0.1] m, y in [0, 0.2] m, thickness 1 m, the constant
stiffness kn = 1e6 N/m, dt = 1e-4 s, gain 0.5, velocity cap 0.5 m/s. A wall of length L
(the height 0.2 m for the side walls, the width 0.1 m for the others) with the summed
stiffness k has G = gain L t / (k dt):

- left: one contact, overlap 1e-4 m: F = 100 N, sigma = 100 / 0.2 = 500 Pa; target 600 Pa:
  error 100 Pa, G = 0.5 * 0.2 / (1e6 * 1e-4) = 1e-3 m/(s Pa): 0.1 m/s inwards (+x).
- right: overlap 2e-4 m: F = 200 N, sigma = 1000 Pa; target 1200 Pa: error 200 Pa, the
  proportional part 0.2 m/s; PI with an integral time of 4 steps: the integral part grows
  from 0 by 0.2 / 4 = 0.05 m/s, so 0.25 m/s inwards (-x).
- bottom: touches nothing: the cap, 0.5 m/s, inwards (+y) as its stress (0) is below 500 Pa.
- top: overlap 1e-4 m: F = 100 N, sigma = 100 / 0.1 = 1000 Pa; target 5e4 Pa: error 49,000
  Pa, G = 0.5 * 0.1 / 100 = 5e-4: 24.5 m/s, capped to 0.5 m/s inwards (-y).
"""

import numpy as np
import pytest

from mesoloop.dem import DEMSystem
from mesoloop.dem import _kernels as K

from .test_lammps import needs_lammps

WALLS = np.array([0.0, 0.1, 0.0, 0.2])
R = 0.01
# one disk on the left wall (overlap 1e-4 m), one on the right (2e-4 m), one on the top
# (1e-4 m); none on the bottom, none touching another
POSITION = np.array([[R - 1e-4, 0.1], [0.1 - R + 2e-4, 0.05], [0.05, 0.2 - R + 1e-4]])
TARGETS = [600.0, 1200.0, 500.0, 5.0e4]
ISTEPS = [0.0, 4.0, 0.0, 0.0]
OPTIONS = dict(stiffness_mode="constant", kn=1.0e6, dt=1.0e-4, servo_gain=0.5,
               servo_max_velocity=0.5, damping=0.0, friction=0.5)
# along each wall's coordinate: inward is +x, -x, +y, -y
VELOCITY = np.array([0.1, -0.25, 0.5, -0.5])
INTEGRAL = np.array([0.0, 0.05, 0.0, 0.0])


def law(force, stiffness, vint, every=1.0, mode=(1, 1, 1, 1)):
    vel = np.empty(4)
    K.servo_velocities(WALLS.copy(), np.array(mode, np.int64), np.array(TARGETS),
                       np.array(ISTEPS), vint, np.array(force, float),
                       np.array(stiffness, float), 1.0, 1.0e-4, 0.5, 0.5, every, vel)
    return vel


def test_the_law_on_the_step_worked_out_by_hand():
    vint = np.zeros(4)
    vel = law([100.0, 200.0, 0.0, 100.0], [1e6, 1e6, 0.0, 1e6], vint)
    np.testing.assert_allclose(vel, VELOCITY, rtol=1e-12)
    np.testing.assert_allclose(vint, INTEGRAL, rtol=1e-12)
    # the next update adds another 0.05 m/s to the integral part: 0.3 m/s
    vel = law([100.0, 200.0, 0.0, 100.0], [1e6, 1e6, 0.0, 1e6], vint)
    assert vel[1] == pytest.approx(-0.3, rel=1e-12)
    assert vint[1] == pytest.approx(0.1, rel=1e-12)
    # every 3 steps: the integral part grows by 3 steps' worth, 0.15 m/s
    vint = np.zeros(4)
    vel = law([100.0, 200.0, 0.0, 100.0], [1e6, 1e6, 0.0, 1e6], vint, every=3.0)
    assert vint[1] == pytest.approx(0.15, rel=1e-12)
    assert vel[1] == pytest.approx(-0.35, rel=1e-12)
    # a wall above its target moves outwards: left with 200 N on two contacts, 1000 Pa
    # against 600 Pa: error -400 Pa, G = 0.5 * 0.2 / (2e6 * 1e-4) = 5e-4: 0.2 m/s out (-x)
    vel = law([200.0, 200.0, 0.0, 100.0], [2e6, 1e6, 0.0, 1e6], np.zeros(4))
    assert vel[0] == pytest.approx(-0.2, rel=1e-12)
    # the integral part is clamped to the cap (windup)
    vint = np.array([0.0, 0.49, 0.0, 0.0])
    law([100.0, 200.0, 0.0, 100.0], [1e6, 1e6, 0.0, 1e6], vint)
    assert vint[1] == 0.5
    # a velocity wall moves at its target, whatever its forces
    vel = law([100.0, 200.0, 0.0, 100.0], [1e6, 1e6, 0.0, 1e6], np.zeros(4),
              mode=(0, 1, 1, 1))
    assert vel[0] == TARGETS[0]


def _builtin():
    s = DEMSystem(POSITION, np.full(3, R), WALLS, parallel=False, **OPTIONS)
    s.set_walls(["servo"] * 4, TARGETS, ISTEPS)
    # the walls' velocities come from the forces of the step, at the positions before it
    assert s.run(1) == 1
    return s


def _lammps():
    from mesoloop.dem.lammps import LammpsEngine

    e = LammpsEngine(POSITION, np.full(3, R), WALLS, **OPTIONS)
    # applied at once to the forces of the current state, for the next steps
    e.set_walls(["servo"] * 4, TARGETS, ISTEPS)
    return e


@pytest.mark.parametrize("make", [_builtin, pytest.param(_lammps, marks=needs_lammps)],
                         ids=["builtin", "lammps"])
def test_both_engines_apply_the_law_to_one_state(make):
    e = make()
    try:
        np.testing.assert_allclose(e.wall_force, [100.0, 200.0, 0.0, 100.0], rtol=1e-9)
        np.testing.assert_allclose(e.wall_velocity, VELOCITY, rtol=1e-9)
        np.testing.assert_allclose(e.wall_integral_velocity, INTEGRAL, rtol=1e-9)
    finally:
        e.close()


@needs_lammps
@pytest.mark.parametrize("every", [1, 3])
def test_lammps_applies_the_law_in_its_run(every):
    """The law inside LAMMPS's run (its variables and controllers, no Python in the loop)
    against the law applied here to LAMMPS's own wall forces of the same step.

    Each run() of ``every`` steps ends at an update: the velocities and integral parts LAMMPS
    took there must be those of servo_velocities from the integral parts of the update
    before, the forces and walls of that step (to rounding: the controllers add changes); in
    between a wall moves by its velocity times dt each step, bitwise. The bottom wall touches
    nothing and goes in at the cap; the top one is capped.
    """
    from mesoloop.dem.lammps import LammpsEngine

    e = LammpsEngine(POSITION, np.full(3, R), WALLS, servo_every=every, **OPTIONS)
    try:
        e.set_walls(["servo"] * 4, TARGETS, ISTEPS)
        for _ in range(5):
            vint = e.wall_integral_velocity.copy()
            disp, vel0 = e.wall_disp.copy(), e.wall_velocity.copy()
            assert e.run(every) == every
            for _ in range(every):
                disp = disp + vel0 * e.dt
            np.testing.assert_array_equal(e.wall_disp, disp)
            vel = np.empty(4)
            K.servo_velocities(e.walls.copy(), e.wall_mode, e.wall_target,
                               e.wall_integral_steps, vint, e.wall_force, e.wall_stiffness,
                               1.0, OPTIONS["dt"], 0.5, 0.5, float(every), vel)
            assert np.all(e.wall_stiffness[[0, 1, 3]] > 0) and e.wall_stiffness[2] == 0
            np.testing.assert_allclose(e.wall_velocity, vel, rtol=0, atol=1e-14)
            np.testing.assert_allclose(e.wall_integral_velocity, vint, rtol=0, atol=1e-14)
            assert e.wall_velocity[2] == 0.5 and e.wall_velocity[3] == -0.5
            assert e.wall_integral_velocity[1] != 0.0
    finally:
        e.close()

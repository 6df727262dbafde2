"""The leg follower's turn guard: the first step never takes sway or yaw rate past their limits."""

from pathlib import Path

import numpy as np
import pytest

from waterborne.control.fleet.leg_follower import TURN_GUARD_SHARE, LegPlanner
from waterborne.control.fleet.tracking import TrackingWeights
from waterborne.scenario import load_scenario
from waterborne.vessel import Integrator

ROOT = Path(__file__).resolve().parents[3]

#: a generated 12-vessel port (make-port ch7_itt --vessels 12 --requests 60 --horizon 3600
#: --seed 3), closed loop, V1 at t = 1271.7 s in an evasive swing on its lane, and the τ(0) the
#: fleet MPC applied: the plant's yaw rate went to −0.062749 rad/s, past r_max = 0.062582
SWING_STATE = np.array([205.4062, 50.75224, 0.6275246, 2.332816, -0.5727199, -0.04489569])
SWING_TAU = np.array([1519696.62, 1028367.89, -38445779.0])


@pytest.fixture(scope="module")
def setup():
    scn = load_scenario(ROOT / "scenarios" / "ch7_itt.toml")
    vt = scn.vessel_type
    pl = LegPlanner("V1", vt.params, vt.limits, scn.environment, scn.sampling_time_s, 20,
                    np.array([[0.0, 0.0], [500.0, 0.0]]), 0.0, None, 10.0, TrackingWeights(),
                    speed_cap_mps=6.79, brake_mps2=0.14, accel_mps2=0.17, turn_rate_radps=0.056,
                    corner_radius_m=150.0)
    return scn, pl, Integrator(vt.params, scn.environment, scn.sampling_time_s)


def test_turn_guard_keeps_the_yaw_rate_of_the_swing_inside_its_limit(setup):
    scn, pl, integ = setup
    lim = scn.vessel_type.limits
    assert abs(integ.step(SWING_STATE, SWING_TAU)[5]) > lim.nu_max[2]  # the case: past the limit unguarded
    g = pl.turn_guard(SWING_STATE, SWING_TAU)
    nxt = integ.step(SWING_STATE, g)
    assert abs(nxt[5]) <= TURN_GUARD_SHARE * lim.nu_max[2]
    assert abs(nxt[4]) <= lim.nu_max[1]
    assert g[0] == SWING_TAU[0] and g[1] == SWING_TAU[1]  # only the yaw moment moved
    assert 0.0 > g[2] > SWING_TAU[2]  # eased towards zero, same sign
    assert np.all(g <= lim.tau_max) and np.all(g >= lim.tau_min)


def test_turn_guard_leaves_a_step_inside_the_limits_alone(setup):
    _, pl, _ = setup
    tau = 0.5 * SWING_TAU
    assert np.array_equal(pl.turn_guard(SWING_STATE, tau), tau)


#: scenarios/ch7_itt_traffic.toml, closed loop, V1 at t = 338.8 s braking hard in a turn between the tug C1 and the
#: barge S1, and the τ(0) the fleet MPC applied: τ_v at its limit, and the plant's sway went to 1.763 m/s, past
#: v_max = 1.673
BRAKE_TURN_STATE = np.array([427.393572, 1166.59656, 2.6263736, 3.46623098, 1.39635809, -0.0440114189])
BRAKE_TURN_TAU = np.array([-1852751.08842073, -1029000.0, -25625088.86145861])


def test_turn_guard_eases_the_sway_through_the_yaw_moment_when_the_sway_force_is_spent(setup):
    scn, pl, integ = setup
    lim = scn.vessel_type.limits
    assert BRAKE_TURN_TAU[1] == lim.tau_min[1]  # the sway force is spent
    assert integ.step(BRAKE_TURN_STATE, BRAKE_TURN_TAU)[4] > lim.nu_max[1]  # the case: past the limit unguarded
    g = pl.turn_guard(BRAKE_TURN_STATE, BRAKE_TURN_TAU)
    nxt = integ.step(BRAKE_TURN_STATE, g)
    assert abs(nxt[4]) <= TURN_GUARD_SHARE * lim.nu_max[1] + 1e-3
    assert abs(nxt[5]) <= lim.nu_max[2]
    assert g[0] == BRAKE_TURN_TAU[0] and g[1] == BRAKE_TURN_TAU[1]  # only the yaw moment moved
    assert g[2] > BRAKE_TURN_TAU[2] and g[2] <= lim.tau_max[2]

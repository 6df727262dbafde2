"""The leg follower's surge guard: a hull braking and turning at low speed never goes astern."""

import math
from pathlib import Path

import numpy as np
import pytest

from waterborne.control.base import Leg
from waterborne.control.fleet.leg_follower import SURGE_GUARD_MPS, FleetLegFollower, LegPlanner
from waterborne.control.fleet.tracking import TrackingWeights
from waterborne.port import Route
from waterborne.scenario import load_scenario
from waterborne.vessel import Integrator

ROOT = Path(__file__).resolve().parents[3]
CH7 = ROOT / "scenarios" / "ch7_itt.toml"

#: ch7_busy_port, closed loop, t = 702.8 s: V1 under way at 2.6 m/s turns off its lane for a
#: holding point of berth 3 (a 17 m lead-in, then a 110° turn round berth 3's zone); without the
#: guard its surge went to −0.029 m/s at t = 715.3 s (the linearised surge row missed the
#: m₂₂ v r coupling of a sway and yaw force flipped end to end)
TURN_OFF_STATE = np.array([401.392, 204.366, 0.51367, 2.5855, 0.10308, -0.011049])
TURN_OFF_LEG = np.array([[401.392, 204.366], [416.187, 212.713], [402.204, 148.949], [436.304, 91.568],
                         [491.921, 54.663], [558.043, 45.540]])


@pytest.fixture(scope="module")
def scn():
    return load_scenario(CH7)


def _turn_off(scn, steps: int = 40):
    """Sail the turn-off leg from the state above (the other hulls moored far away); the plant
    states and the applied forces."""
    f = FleetLegFollower(scn, "fast")
    ids = [v.id for v in scn.vessels]
    f.reset(scn, ids)
    states = {ids[0]: TURN_OFF_STATE.copy()}
    for j, vid in enumerate(ids[1:]):
        states[vid] = np.array([5000.0 + 500.0 * j, 5000.0, 0.0, 0.0, 0.0, 0.0])
        f.hold(vid, states[vid][:2], 0.0)
    # under way (the executor's leg swap of a sailing hull): the leg starts at once, no pre-turn
    f._start(ids[0], Leg(route=Route(TURN_OFF_LEG), departure_s=0.0, preferred_arrival_s=None))
    plant = Integrator(scn.vessel_type.params, scn.environment, scn.sampling_time_s)
    xs, taus, t = [], [], 0.0
    try:
        for _ in range(steps):
            out = f.step(t, states)
            taus.append(out.tau[ids[0]].copy())
            states = {vid: plant.step(states[vid], out.tau[vid]) for vid in ids}
            xs.append(states[ids[0]].copy())
            t += scn.sampling_time_s
    finally:
        f.close()
    return np.array(xs), np.array(taus), f.planners[ids[0]]


def test_hull_turning_off_at_low_speed_never_goes_astern(scn):
    """A hull that brakes from 2.6 m/s and turns 110° off its lane within 20 m keeps u ≥ 0 at every
    step (and its sway within the box), while it still brakes to low speed; the guard acted."""
    xs, taus, pl = _turn_off(scn)
    lim = scn.vessel_type.limits
    assert xs[:, 3].min() >= 0.0, xs[:, 3].min()
    assert np.all(np.abs(xs[:, 4]) <= lim.nu_max[1])
    assert xs[:, 3].min() < 0.3  # the manoeuvre is the low-speed one the guard is for
    assert np.all(taus <= lim.tau_max + 1e-6) and np.all(taus >= lim.tau_min - 1e-6)
    assert pl.guarded_steps >= 1


def test_surge_guard_lifts_only_tau_u_to_a_surge_above_the_floor(scn):
    """Where the nominal model would take the surge below u_g one step ahead, the guard raises τ_u(0)
    alone and the nominal u(1) ends in [u_g, u_lo]; where it would not, τ(0) is returned unchanged."""
    vt = scn.vessel_type
    pl = LegPlanner("V1", vt.params, vt.limits, scn.environment, scn.sampling_time_s, 20, TURN_OFF_LEG, 0.0, None,
                    10.0, TrackingWeights(), speed_cap_mps=6.79, brake_mps2=0.14, accel_mps2=0.17,
                    turn_rate_radps=0.056, corner_radius_m=150.0)
    x = np.array([0.0, 0.0, 0.0, 0.645, -0.359, 0.0386])  # the state of t = 711.2 s
    tau = np.array([-1.24e6, -1.029e6, -1.31e7])
    integ = Integrator(vt.params, scn.environment, scn.sampling_time_s)
    assert integ.step(x, tau)[3] < 0.0  # the QP's τ(0) there: astern one step ahead
    g = pl.surge_guard(x, tau)
    assert g[0] > tau[0] and np.array_equal(g[1:], tau[1:])
    assert SURGE_GUARD_MPS <= integ.step(x, g)[3] <= pl.u_low
    cruise = np.array([0.0, 0.0, 0.0, 2.5, 0.0, 0.0])
    assert np.array_equal(pl.surge_guard(cruise, tau), tau)
    assert math.isclose(pl.u_low, 0.05)

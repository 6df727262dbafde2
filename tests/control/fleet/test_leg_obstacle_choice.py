"""Which stationary hulls get the leg planner's obstacle rows: those its seed comes nearest to."""

from pathlib import Path

import numpy as np

from waterborne.control.base import Leg
from waterborne.control.fleet.leg_follower import MAX_OBSTACLES, FleetLegFollower
from waterborne.port import Route
from waterborne.scenario import load_scenario

ROOT = Path(__file__).resolve().parents[3]
BUSY = ROOT / "scenarios" / "ch7_busy_port.toml"
START = np.array([3000.0, 3000.0])
BEHIND = {"V2": START + [-60.0, 36.0], "V3": START + [-75.0, -28.0]}  # 70 m and 80 m behind V1
LANE_OFF = 250.0  # V1 is this far south of its lane (as after an evasive manoeuvre)


def _set_off(still: dict):
    """The busy port's follower with V1 under way east at 6 m/s on open water 250 m south of its lane
    (its leg: that lane, eastwards) and the hulls of ``still`` (vessel -> position) held where they are,
    the other vessels held far off: (scenario, follower, states)."""
    scn = load_scenario(BUSY)
    f = FleetLegFollower(scn, "fast")
    ids = [v.id for v in scn.vessels]
    f.reset(scn, ids)
    states = {vid: np.array([9000.0 + 500 * k, 9000.0, 0.0, 0.0, 0.0, 0.0]) for k, vid in enumerate(ids)}
    states["V1"] = np.array([*START, 0.0, 6.0, 0.0, 0.0])
    for vid, p in still.items():
        states[vid][:2] = p
    for vid in ids[1:]:
        f.hold(vid, states[vid][:2], 0.0)
    f._start("V1", Leg(route=Route(np.array([START + [0.0, LANE_OFF], START + [3000.0, LANE_OFF]])), departure_s=0.0,
                       preferred_arrival_s=None))
    return scn, f, states


def _first_step(ahead):
    """V2 and V3 moored behind V1, V4 holding at ``ahead`` (:func:`_set_off`): V1's planner after the
    obstacles are set and after its first QP is prepared (seed and rows)."""
    _, f, states = _set_off({**BEHIND, "V4": ahead})
    try:
        pl = f.planners["V1"]
        f._set_obstacles(states)
        before = [o.copy() for o in pl.obstacles]
        qp = pl.prepare(0.0, states["V1"])
        return pl, before, qp.pos_off.reshape(pl.Np, 2)
    finally:
        f.close()


def test_rows_go_to_the_hulls_ahead_on_the_seed_not_to_the_nearest_behind():
    """With two hulls close behind V1 (70 and 80 m) and one ahead beside its seed, 30 m off it at step 10
    (more than 150 m off the lane: the reference does not bend round it), the rows (MAX_OBSTACLES = 2)
    are for the hull ahead and the nearer one behind. Picking the two nearest now, as before, left the one
    ahead without a row until it was nearer than both."""
    assert MAX_OBSTACLES == 2
    _, _, seed = _first_step(START + [0.0, -5000.0])
    ahead = seed[9] + [0.0, -30.0]
    pl, before, seed2 = _first_step(ahead)
    assert float(np.min(np.hypot(*(pl.lane_centre - ahead).T))) > 160.0  # the reference keeps the lane
    assert float(np.min(np.hypot(*(seed2 - ahead).T))) < 60.0  # the seed runs past it well inside D_s
    assert len(pl.obstacle_candidates) == 3
    assert not any(np.allclose(o, ahead) for o in before)  # nearest now: the two behind
    assert any(np.allclose(o, ahead) for o in pl.obstacles)
    assert any(np.allclose(o, BEHIND["V2"]) for o in pl.obstacles)


def test_a_vessel_steering_back_to_its_lane_keeps_clear_of_a_hull_in_its_way():
    """V1, 250 m south of its lane and under way east at 6 m/s, steers back to the lane; a hull holds 190 m
    ahead on the way it would take, 210 m off the lane (the reference does not bend round it: the obstacle
    rows alone must keep the distance). Closed loop on the nonlinear plant for 50 steps: V1 keeps D_s from
    it. With the rows' bound capped at a push of 0.05 m/s² beyond the seed, V1's QP was primal infeasible at
    every step near the hull, its previous plan was kept, and it passed the hull at 57 m; the rows are soft
    now (one slack each), and the QP always has a solution."""
    from waterborne.vessel import Environment, Integrator

    hull = START + [186.0, 38.0]
    scn, f, X = _set_off({"V4": hull})
    try:
        assert float(np.min(np.hypot(*(f.planners["V1"].lane_centre - hull).T))) > 150.0 + 50.0
        plant = Integrator(scn.vessel_type.params, Environment(), f.problem.sampling_time_s)
        least, recoveries = np.inf, []
        for k in range(50):
            out = f.step(k * f.problem.sampling_time_s, X)
            recoveries += [e for e in out.events if e.startswith("recovery")]
            X = {v: plant.step(X[v], out.tau[v]) for v in X}
            least = min(least, float(np.hypot(*(X["V1"][:2] - hull))))
        assert least >= scn.fleet.safety_distance_m, least
        assert not recoveries, recoveries[:3]
        assert X["V1"][1] > START[1] + 150.0  # and it is back on its lane (its starboard half)
    finally:
        f.close()

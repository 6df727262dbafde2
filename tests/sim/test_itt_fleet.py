"""The ch. 7 ITT closed loop with the fast-ADMM fleet MPC as leg follower (ch. 7.4.2)."""

import math
from pathlib import Path

import numpy as np
import pytest

from waterborne.control.fleet.leg_follower import LegPlanner, StationKeeper
from waterborne.guidance.lanes import RoundedPath
from waterborne.control.fleet.tracking import TrackingWeights
from waterborne.scenario import load_scenario
from waterborne.schedule import solve_milp
from waterborne.schedule.travel_times import itt_instance
from waterborne.sim.itt import itt_metrics, request_table, run_itt
from waterborne.vessel import Integrator
from zone_checks import zone_interval_floor, zone_occupancy

ROOT = Path(__file__).resolve().parents[2]
CH7 = ROOT / "scenarios" / "ch7_itt.toml"


@pytest.fixture(scope="module")
def scn():
    return load_scenario(CH7)


def test_rounded_path_is_tangent_and_keeps_the_ends(scn):
    """Rounded lanes start and end at the berths, have no heading jump, and stay near the polyline."""
    for route in scn.lanes.values():
        p = RoundedPath(route.waypoints, 150.0)
        assert np.allclose(p.xy[0], route.waypoints[0]) and np.allclose(p.xy[-1], route.waypoints[-1])
        steps = np.abs(np.diff(p.heading))
        assert steps.max() < 0.1  # ≤ 2 m samples: no corner left sharp
        # every sample lies within the corner cut of the polyline (tangent ≤ 0.9 · segment)
        d = np.array([abs(route.project(xy)[1]) for xy in p.xy])
        assert d.max() < 0.9 * route.segment_lengths.max()
        assert p.length <= route.length + 1e-6  # arcs shorten the path


def test_leg_planner_paces_to_the_arrival(scn):
    """The cruise speed covers the remaining path in the time left (7.43): later arrival, slower speed."""
    vt = scn.vessel_type
    route = scn.route_between("1", "5")
    kw = dict(speed_cap_mps=6.79, brake_mps2=0.14, accel_mps2=0.17, turn_rate_radps=0.056, corner_radius_m=150.0)
    pl = LegPlanner("V1", vt.params, vt.limits, scn.environment, scn.sampling_time_s, 20, route.waypoints, 0.0,
                    600.0, 10.0, TrackingWeights(), **kw)
    v600 = pl.cruise_speed(0.0, 0.0, 0.0)
    assert pl.time_to_go(0.0, 0.0, v600) == pytest.approx(600.0, rel=1e-3)
    pl.arrival_s = 900.0
    assert pl.cruise_speed(0.0, 0.0, 0.0) < v600
    pl.arrival_s = 100.0  # impossible: full speed
    assert pl.cruise_speed(0.0, 0.0, 0.0) == pytest.approx(6.79)
    # the reference never asks for more than the turn rate allows on an arc
    kap = np.abs(pl.path.curvature)
    assert np.all(pl.v_lim * kap <= 0.056 + 1e-9)


def test_station_keeper_holds_without_going_astern(scn):
    """A moored hull in the ch. 7 current stays within 10 m of its berth with u >= 0 for 15 min."""
    vt = scn.vessel_type
    keep = StationKeeper(vt.params, vt.limits, scn.sampling_time_s, current_xy=scn.environment.current_xy)
    integ = Integrator(vt.params, scn.environment, scn.sampling_time_s)
    x = np.zeros(6)
    x[2] = 0.4
    pos = np.zeros(2)
    us = []
    for _ in range(int(900 / scn.sampling_time_s)):
        x = integ.step(x, keep.force(x, pos, -1.2))
        us.append(x[3])
        assert np.hypot(x[0], x[1]) < 10.0
    assert min(us) >= 0.0
    assert abs(((x[2] + 1.2 + math.pi) % (2 * math.pi)) - math.pi) < 0.05  # turned to the next departure


@pytest.fixture(scope="module")
def fleet_runs(scn):
    import time

    # the scenario's travel-time model (lane-profile) and punctuality margin (30 s), as `waterborne run`
    inst, profiles = itt_instance(scn)
    initial = solve_milp(inst)
    runs = {}
    for mode in ("closed", "open"):
        t0 = time.perf_counter()
        out = run_itt(scn, mode, initial=initial, controller="dppf-ata-fast", instance=inst, profiles=profiles)
        runs[mode] = (out, itt_metrics(out), time.perf_counter() - t0)
    return inst, runs


@pytest.mark.slow
@pytest.mark.parametrize("mode", ["closed", "open"])
def test_ch7_fast_admm_delivers_safely(scn, fleet_runs, mode):
    """Fast-ADMM leg follower on ch. 7: every request delivered, no ν/τ limit violation (≥ 1 % margin), sailing vessels
    >= D_s apart, no recovery (no ADMM at j_max, no failed QP), berth interval >= the zones' exit and entry."""
    inst, runs = fleet_runs
    out, m, _ = runs[mode]
    assert all(r["delivered"] for r in request_table(out))
    assert all(v["constraint_violations"] == 0 for v in m["vessels"].values())
    # a margin, not luck: every speed stays at least 1 % inside its limit (planned at 91-98 %)
    assert all(max(v["speed_limit_use"].values()) <= 0.99 for v in m["vessels"].values())
    assert m["min_pairwise_distance_m"] >= scn.fleet.safety_distance_m
    assert m["recoveries"] == 0 and m["no_plan_steps"] == 0
    assert m["min_berth_interval_s"] >= zone_interval_floor(scn, inst)  # (the zones keep them apart, not T)
    # every service is counted once at its berth; nobody waited at a holding point on Table 7.1
    waits = m["berth_waiting"]
    assert sum(w["stays"] for w in waits.values()) == 2 * len(inst.request_ids)
    assert all(w["waited_s"] >= 0.0 and w["max_wait_s"] <= w["waited_s"] + 1e-9 for w in waits.values())
    # keep to the lanes: most lane steps in the starboard half, all but a few inside the lane
    for v in m["vessels"].values():
        keep = v["lane_keeping"]
        assert keep["steps"] > 0 and keep["inside_share"] >= 0.9


@pytest.mark.slow
@pytest.mark.parametrize("mode", ["closed", "open"])
def test_ch7_keeps_separation_from_sailing_and_moored_hulls(scn, fleet_runs, mode):
    """ch. 7 default job: no pair-step below D_s among hulls not both moored (a moored or holding hull is an
    obstacle; was 38 closed / 37 open before the berth approach protocol), so no breach event either; the
    least separation, a moored hull included, is >= D_s and never more than the sailing-only figure; lane
    cross-track is reported per vessel."""
    out, m, _ = fleet_runs[1][mode]
    assert m["separation_breaches"] == 0 and m["separation_episodes"] == 0
    assert out.separation_events == [] and not any(e.startswith("separation breach") for _, e in out.sim.events)
    least = m["least_separation"]
    assert scn.fleet.safety_distance_m <= least["distance_m"] <= m["min_pairwise_distance_m"] + 1e-9
    assert len(set(least["vessels"])) == 2 and 0.0 <= least["t_s"] <= out.sim.steps * out.sim.sampling_time_s
    for v in m["vessels"].values():
        lane = v["lane_cross_track_m"]
        assert 0.0 <= lane["mean"] <= lane["p95"] <= lane["max"]


@pytest.mark.slow
@pytest.mark.parametrize("mode", ["closed", "open"])
def test_ch7_never_two_hulls_in_one_berth_zone(scn, fleet_runs, mode):
    """The berth approach protocol: at no step are two hulls inside one berth's zone (radius D_s); the three
    vessels that share berth 1 start one at the berth and two at its holding points."""
    from waterborne.guidance.berth_zones import berth_zones
    from waterborne.schedule.travel_times import lane_settings

    out, _, _ = fleet_runs[1][mode]
    zones = berth_zones(scn, lane_settings(scn))
    assert zone_occupancy(out, zones) == 0
    starts = [np.array([out.sim.vessel(v)["x_m"][0], out.sim.vessel(v)["y_m"][0]]) for v in out.missions]
    at_berth = [np.hypot(*(p - zones["1"].position)) < 1.0 for p in starts]
    assert sum(at_berth) == 1
    holds = [h for h in zones["1"].holding_points]
    assert all(any(np.hypot(*(p - h)) < 1.0 for h in holds) for p, b in zip(starts, at_berth) if not b)


@pytest.mark.slow
def test_without_the_protocol_the_moored_hulls_are_passed_too_close(scn, fleet_runs):
    """Ablation: the same schedule with ``[berth_zones] enabled = false`` (the thesis's executor, all three
    vessels on berth 1's point, waiting at the berth point) breaks D_s near moored hulls: the protocol, not
    the schedule, keeps the separation."""
    from dataclasses import replace

    inst, runs = fleet_runs
    off = replace(scn, berth_zones=replace(scn.berth_zones, enabled=False))
    out = run_itt(off, "closed", initial=runs["closed"][0].initial, controller="dppf-ata-fast", instance=inst)
    assert itt_metrics(out)["separation_breaches"] > 0


@pytest.mark.slow
def test_ch7_fast_admm_closed_loop_no_worse(scn, fleet_runs):
    """Closed-loop non-performance is no worse than the open loop.

    (Its speed, real-time factor >= 10, is measured by bench/bench_run.py, not here.)"""
    _, runs = fleet_runs
    (out, closed, wall), (_, opened, _) = runs["closed"], runs["open"]
    assert closed["non_performance_rate"] <= opened["non_performance_rate"] + 1e-12


@pytest.mark.slow
def test_ch7_fast_admm_closed_loop_meets_every_window(fleet_runs):
    """Thesis 7.5.2: 0 % non-performance in closed loop with the fast-ADMM leg follower (lane-profile
    schedule, 30 s punctuality margin; with d/u legs request 6 is ~50 s late, docs/fleet_legs.md)."""
    inst, runs = fleet_runs
    assert runs["closed"][1]["non_performance_rate"] == 0.0
    rows = request_table(runs["closed"][0])
    assert all(r["delivered"] and r["actual_pickup_service_s"] >= r["release_s"] - 1e-6 for r in rows)
    assert all(r["actual_end_s"] <= r["due_s"] + 1e-6 for r in rows)


@pytest.mark.slow
def test_punctuality_margin_is_what_meets_the_windows(scn, fleet_runs):
    """Ablation: the same schedule without the 30 s margin leaves a request late (the hull lags its
    reference on the cornered legs), so the margin, not a loose schedule, makes the 0 %."""
    from dataclasses import replace

    inst, runs = fleet_runs
    assert scn.fleet.arrival_margin_s == 30.0
    no_margin = replace(scn, fleet=replace(scn.fleet, arrival_margin_s=0.0))
    out = run_itt(no_margin, "closed", initial=runs["closed"][0].initial, controller="dppf-ata-fast", instance=inst)
    assert itt_metrics(out)["non_performance_rate"] > 0.0


@pytest.mark.slow
def test_small_margin_closed_loop_no_worse_than_open(scn, fleet_runs):
    """With a 10 s margin the closed loop is no worse than the open loop: the real-time problem
    keeps the margin before each due time (with the margin in the follower only it spent the
    slack on energy and ended at 16.67 % against 0 % open loop). Since the berth protocol two of
    the three vessels start at berth 1's holding points, and 10 s no longer meets every window in
    either loop (30 s, the default job's margin, does: test above)."""
    from dataclasses import replace

    inst, runs = fleet_runs
    small = replace(scn, fleet=replace(scn.fleet, arrival_margin_s=10.0))
    initial = runs["closed"][0].initial
    m = {mode: itt_metrics(run_itt(small, mode, initial=initial, controller="dppf-ata-fast", instance=inst))
         for mode in ("closed", "open")}
    assert m["closed"]["non_performance_rate"] <= m["open"]["non_performance_rate"] + 1e-12


def _sail_one_leg(scn, a: str, b: str):
    """One vessel sails lane a -> b from rest as fast as it can (arrival time 'now'), the other two
    moored far away; returns the sailing time, the reference profile's time and the plant trace."""
    from waterborne.control.base import Leg
    from waterborne.control.fleet.leg_follower import FleetLegFollower

    f = FleetLegFollower(scn, "fast")
    ids = [v.id for v in scn.vessels]
    f.reset(scn, ids)
    route = scn.route_between(a, b)
    states = {}
    x = np.zeros(6)
    x[:2], x[2] = scn.berths[a].position, route.headings[0]
    states[ids[0]] = x
    for j, vid in enumerate(ids[1:]):
        states[vid] = np.array([5000.0 + 500.0 * j, 5000.0, 0.0, 0.0, 0.0, 0.0])
        f.hold(vid, states[vid][:2], 0.0)
    f.assign_leg(ids[0], Leg(route=route, departure_s=0.0, preferred_arrival_s=0.0))
    plant = Integrator(scn.vessel_type.params, scn.environment, scn.sampling_time_s)
    t, trace = 0.0, []
    try:
        while t < 400.0:
            out = f.step(t, states)
            if t > 0.0 and out.done[ids[0]]:
                break
            trace.append((states[ids[0]].copy(), out.tau[ids[0]].copy()))
            states = {vid: plant.step(states[vid], out.tau[vid]) for vid in ids}
            t += scn.sampling_time_s
    finally:
        f.close()
    t_ref = f.lane_profile(route.waypoints).time_to_go(0.0, 0.0, f.speed_cap_mps)
    return t, t_ref, states[ids[0]], trace


@pytest.mark.parametrize("lane", [("6", "2"), ("2", "3")])
def test_leg_follower_keeps_to_its_profile_on_short_cornered_legs(scn, lane):
    """A hull sailing a short cornered lane from rest arrives (3.7) within 15 s of its reference
    profile's time (the ch. 5 weights lost 34 and 42 s here; 2 -> 3 takes 150.6 s against 136.6 s
    with the 0.9 a_max braking ramp, under the 30 s punctuality margin), within the ν/τ box, and
    slow (< 1.7 m/s)."""
    t, t_ref, x_end, trace = _sail_one_leg(scn, *lane)
    assert t <= t_ref + 15.0, (t, t_ref)
    lim = scn.vessel_type.limits
    assert all(lim.violations(xk[3:6], tau, rtol=1e-3) == 0 for xk, tau in trace)
    assert np.hypot(*(x_end[:2] - scn.berths[lane[1]].position)) < scn.fleet.arrival_tolerance_m
    assert np.hypot(x_end[3], x_end[4]) < 1.7


def test_station_keeper_stops_a_hull_arriving_sideways_without_going_astern(scn):
    """A hull reaching its berth at u = 0.3, v = 0.7 m/s while turning (as the ch. 7 closed loop
    delivers it) is stopped by the station keeper with u >= 0 (the coupling m_v v r is cancelled at
    its mean over the step, not at its start value)."""
    vt = scn.vessel_type
    keep = StationKeeper(vt.params, vt.limits, scn.sampling_time_s, current_xy=scn.environment.current_xy)
    integ = Integrator(vt.params, scn.environment, scn.sampling_time_s)
    x = np.array([538.3, 195.6, math.radians(-83.8), 0.324, 0.686, 0.039])
    pos = np.array([545.0, 195.0])
    for _ in range(60):
        x = integ.step(x, keep.force(x, pos, math.radians(-71.7)))
        assert x[3] >= 0.0
    assert np.hypot(*(x[:2] - pos)) < 10.0

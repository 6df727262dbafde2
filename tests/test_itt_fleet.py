"""The ch. 7 ITT closed loop with the fast-ADMM fleet MPC as leg follower (ch. 7.4.2)."""

import math
from pathlib import Path

import numpy as np
import pytest

from waterborne.control.fleet_legs import LegPlanner, RoundedPath, StationKeeper
from waterborne.control.fleet_local import TrackingWeights
from waterborne.scenario import load_scenario
from waterborne.schedule import ITTInstance, solve_milp
from waterborne.sim.itt import itt_metrics, request_table, run_itt
from waterborne.vessel import Integrator

ROOT = Path(__file__).resolve().parents[1]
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

    inst = ITTInstance.from_scenario(scn)
    initial = solve_milp(inst)
    runs = {}
    for mode in ("closed", "open"):
        t0 = time.perf_counter()
        out = run_itt(scn, mode, initial=initial, controller="dppf-ata-fast")
        runs[mode] = (out, itt_metrics(out), time.perf_counter() - t0)
    return inst, runs


@pytest.mark.slow
@pytest.mark.parametrize("mode", ["closed", "open"])
def test_ch7_fast_admm_delivers_safely(scn, fleet_runs, mode):
    """Fast-ADMM leg follower on ch. 7: every request delivered, no ν/τ limit violation, sailing vessels
    >= D_s apart, no recovery (no ADMM at j_max, no failed QP), berth interval >= T."""
    inst, runs = fleet_runs
    out, m, _ = runs[mode]
    assert all(r["delivered"] for r in request_table(out))
    assert all(v["constraint_violations"] == 0 for v in m["vessels"].values())
    assert m["min_pairwise_distance_m"] >= scn.fleet.safety_distance_m
    assert m["recoveries"] == 0
    assert m["min_berth_interval_s"] >= inst.berth_interval_s - 1e-6


@pytest.mark.slow
def test_ch7_fast_admm_closed_loop_no_worse(scn, fleet_runs):
    """Closed-loop non-performance is no worse than the open loop and <= the LOS open loop (5/12).

    (Its speed, real-time factor >= 10, is measured by bench/bench_run.py, not here.)"""
    _, runs = fleet_runs
    (out, closed, wall), (_, opened, _) = runs["closed"], runs["open"]
    assert closed["non_performance_rate"] <= opened["non_performance_rate"] + 1e-12
    assert closed["non_performance_rate"] <= 5.0 / 12.0 + 1e-9

"""The leg follower keeps clear of a berth point that another vessel is cleared to moor at, before it is there."""

from pathlib import Path

import numpy as np
import pytest

from waterborne.control.base import Leg
from waterborne.control.fleet.leg_follower import OBSTACLE_CLEARANCE_M, FleetLegFollower
from waterborne.port import Route
from waterborne.scenario import load_scenario

ROOT = Path(__file__).resolve().parents[3]
CH7 = ROOT / "scenarios" / "ch7_itt.toml"


@pytest.mark.parametrize("reserved", [True, False])
def test_a_berth_another_vessel_is_cleared_to_moor_at_is_an_obstacle_row_before_the_hull_is_there(reserved):
    """V1 sails the Beerkanaal south past berth 6 (the lane 5 -> 3 runs through G6, 58 m from berth 6's
    point). With berth 6 reserved for V2 (cleared into its zone, still under way, not moored), the berth
    point is one of V1's obstacle rows at once, while its reference keeps the lane (a sudden bend swung a
    hull at 5.4 m/s past its sway limit); once V2 is moored there the reference bends out to pass it at
    D_s + the follower's clearance. Without the reservation V1 has no obstacle until V2 is moored (a
    generated 12-vessel port had a hull come within 72 m of one that moored there while it passed)."""
    scn = load_scenario(CH7)
    ds = scn.fleet.safety_distance_m
    berth6 = np.asarray(scn.berths["6"].position, float)
    wps = scn.route_between("5", "3").waypoints
    k = int(np.argmin([np.hypot(*(w - np.array([829.1, 852.1]))) for w in wps]))  # W2, north of berth 6
    leg = Route(wps[k:])
    f = FleetLegFollower(scn, "fast")
    ids = [v.id for v in scn.vessels]
    f.reset(scn, ids)
    try:
        states = {"V1": np.array([*leg.waypoints[0], -np.pi / 2, 3.0, 0.0, 0.0]),
                  "V2": np.array([*scn.berths["5"].position, 0.0, 3.0, 0.0, 0.0]),  # far off, under way to berth 6
                  "V3": np.array([5000.0, 5000.0, 0.0, 0.0, 0.0, 0.0])}
        f.hold("V3", states["V3"][:2], 0.0)
        f._start("V1", Leg(route=leg, departure_s=0.0, preferred_arrival_s=None))
        f._start("V2", Leg(route=scn.route_between("5", "6"), departure_s=0.0, preferred_arrival_s=None))
        lane_pass = float(np.min(np.hypot(*(f.planners["V1"].path.xy - berth6).T)))
        assert lane_pass < ds  # the lane itself passes the berth inside D_s
        f.reserve_berths({"V2": berth6} if reserved else {})
        f._set_obstacles(states)
        pl = f.planners["V1"]
        assert any(np.allclose(o, berth6) for o in pl.obstacles) == reserved
        assert float(np.min(np.hypot(*(pl.path.xy - berth6).T))) == pytest.approx(lane_pass)
        # V2 moored at berth 6: a stationary hull, the reference bends out
        states["V2"] = np.array([*berth6, 0.0, 0.0, 0.0, 0.0])
        f.hold("V2", berth6, 0.0)
        f._set_obstacles(states)
        assert any(np.allclose(o, berth6) for o in pl.obstacles)
        passes = float(np.min(np.hypot(*(pl.path.xy - berth6).T)))
        assert passes >= ds + OBSTACLE_CLEARANCE_M - 5.0, passes
    finally:
        f.close()

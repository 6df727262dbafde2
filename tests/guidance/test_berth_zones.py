"""Berth zones, holding points and lanes that pass stationary hulls on their water side (issue 13)."""

from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from waterborne.guidance.berth_zones import berth_zones, lane_paths, zone_lane_settings
from waterborne.guidance.lanes import RoundedPath
from waterborne.port.berth import Berth
from waterborne.scenario import load_scenario
from waterborne.schedule.travel_times import lane_settings

ROOT = Path(__file__).resolve().parents[2]


@pytest.fixture(scope="module")
def scn():
    return load_scenario(ROOT / "scenarios" / "ch7_itt.toml")


def test_holding_points_are_outside_the_zone_and_clear_of_lanes_berths_and_each_other(scn):
    """ch. 7 port: two holding points per berth, each >= 1.5 R_z from its berth and >= 1.15 D_s from every
    lane reference path (both directions), >= 1.15 D_s from every other berth's zone (R_z + 1.15 D_s from its
    point: berth 3's second point was 163 m from berth 4, where hulls sail in and out of berth 4's zone), and
    >= 2 x 1.15 D_s from every other holding point (a hull passes between two at 1.15 D_s)."""
    ls = lane_settings(scn)
    zones = berth_zones(scn, ls)
    ds = scn.fleet.safety_distance_m
    lanes = np.vstack(lane_paths(scn, ls))
    holds = [(b, h) for b, z in zones.items() for h in z.holding_points]
    assert set(zones) == set(scn.berths) and all(len(z.holding_points) == 2 for z in zones.values())
    for b, h in holds:
        z = zones[b]
        assert z.radius_m == ds and not z.inside(h)
        assert np.hypot(*(h - z.position)) >= 1.5 * z.radius_m - 1e-6
        assert np.min(np.hypot(*(lanes - h).T)) >= 1.15 * ds
        assert min(np.hypot(*(bb.position - h)) for bb in scn.berths.values()) >= 1.15 * ds
        assert min(zones[c].distance(h) for c in zones if c != b) >= zones[b].radius_m + 1.15 * ds
        others = [g for c, g in holds if g is not h]
        assert min(np.hypot(*(g - h)) for g in others) >= 2.0 * 1.15 * ds


def _to_segment(q, a, b):
    d = b - a
    u = np.clip((q - a) @ d / (d @ d), 0.0, 1.0)
    return float(np.hypot(*(a + u * d - q)))


@pytest.mark.parametrize("name", ["ch7_itt", "port_day_medium"])
def test_the_way_in_from_each_holding_point_keeps_clear_of_the_others(name):
    """The spoke of every holding point (the straight way in from it to its berth point) keeps 1.15 D_s from
    every other holding point, and every two are 2 x 1.15 D_s apart: a hull cleared in from one, or sailing
    between two, passes the hulls holding there at 1.15 D_s. (On the large port day berth 5's outer point
    lay behind two inner ones 221 m apart, and a hull cleared in from it crept 92-100 m from both for 300 s;
    on the 12-vessel day two spokes passed other points at 96 and 100 m.)"""
    s = load_scenario(ROOT / "scenarios" / f"{name}.toml")
    zones = berth_zones(s, lane_settings(s))
    c = 1.15 * s.fleet.safety_distance_m
    holds = [(b, h) for b, z in zones.items() for h in z.holding_points]
    assert len(holds) >= 12
    for b, h in holds:
        for _, g in holds:
            if g is not h:
                assert np.hypot(*(g - h)) >= 2.0 * c - 1e-6
                assert _to_segment(g, h, zones[b].position) >= c - 1e-6


def test_holding_points_a_berth_gives_are_kept_and_the_rest_derived(scn):
    given = np.array([-300.0, -300.0])
    b1 = scn.berths["1"]
    berths = dict(scn.berths)
    berths["1"] = Berth(b1.id, b1.name, b1.position, b1.lat, b1.lon, (given,))
    s2 = replace(scn, berths=berths, berth_zones=replace(scn.berth_zones, holding_points=3))
    zones = berth_zones(s2, lane_settings(s2))
    assert np.array_equal(zones["1"].holding_points[0], given)
    assert len(zones["1"].holding_points) == 3 and all(len(z.holding_points) == 3 for z in zones.values())


def test_a_lane_passes_a_stationary_hull_on_the_far_side_of_its_centre_line():
    """A straight lane with a hull 2 m to starboard of the centre line (the keep-right offset would run over
    it): the path passes it at the clearance on the port side, and far from it keeps its 60 m offset."""
    w = np.array([[0.0, 0.0], [2000.0, 0.0]])
    hull = np.array([1000.0, -2.0])  # heading east: starboard is south
    plain = RoundedPath(w, 150.0, keep_right_m=60.0)
    clear = RoundedPath(w, 150.0, keep_right_m=60.0, obstacles=[hull], obstacle_clearance_m=130.0)
    assert np.min(np.hypot(*(plain.xy - hull).T)) < 60.0
    d = np.hypot(*(clear.xy - hull).T)
    assert np.min(d) >= 130.0 - 1e-6
    j = int(np.argmin(np.abs(clear.xy[:, 0] - 1000.0)))
    assert clear.xy[j, 1] > 100.0  # across the centre line, away from the hull
    far = np.abs(clear.xy[:, 0] - 400.0) < 2.0
    assert np.allclose(clear.xy[far, 1], -60.0, atol=1.0)
    assert clear.length < plain.length + 120.0  # tapered, not a sharp detour


@pytest.mark.parametrize("radius", [30.0, 60.0, 100.0])
def test_a_hull_beside_a_corner_is_passed_on_one_side(radius):
    """A hull holding 12 m from a route near the corner where it turns (the large port day: V21 at a holding
    point, V3's route to a holding point of berth 3) lies to the right of some samples of the rounded corner
    and to the left of others; the path still passes it at the clearance, without the loop that an offset
    of 130 m to the inside of the corner makes. (Taking the side sample by sample squeezed the path between
    the hull and itself: 27–32 m; the loop had radii of 1–3 m, where the speed profile stops a vessel.)"""
    w = np.array([[539.0, 208.0], [510.0, 310.0], [506.0, 377.0], [474.0, 436.0], [418.0, 475.0], [352.0, 485.0],
                  [-388.0, 1650.0]])
    hull = np.array([295.0, 552.0])
    path = RoundedPath(w, radius, keep_right_m=60.0, obstacles=[hull], obstacle_clearance_m=130.0)
    assert float(np.min(np.hypot(*(path.centre - hull).T))) < 15.0
    assert float(np.min(np.hypot(*(path.xy - hull).T))) >= 129.0
    assert float(np.max(np.abs(path.curvature))) < 1.0 / 20.0  # no loop, no kink: radius > 20 m


def test_berth_clearance_of_the_lanes_never_moves_towards_a_berth():
    """``lane_clearance_m`` (cross=False): the starboard offset is only reduced near a berth on the
    starboard side, never beyond the centre line nor beyond the keep-right offset."""
    w = np.array([[0.0, 0.0], [2000.0, 0.0]])
    berth = np.array([1000.0, -58.0])
    path = RoundedPath(w, 150.0, keep_right_m=60.0, avoid_points=[berth], clearance_m=115.0)
    y = path.xy[:, 1]
    assert np.all(y <= 1e-6) and np.all(y >= -60.0 - 1e-6)
    j = int(np.argmin(np.abs(path.xy[:, 0] - 1000.0)))
    assert abs(y[j]) < 1.0  # on the centre line abeam the berth (58 m off: as close as it may go)


def test_zone_lane_settings_are_unchanged_without_a_clearance(scn):
    ls = lane_settings(scn)
    assert zone_lane_settings(scn, ls) == ls
    on = replace(scn, berth_zones=replace(scn.berth_zones, lane_clearance_m=115.0))
    assert zone_lane_settings(on, ls).clearance_m == 115.0 and len(zone_lane_settings(on, ls).avoid_points) == 6

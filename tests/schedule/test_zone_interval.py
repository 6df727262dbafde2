"""The berth interval T of the berth approach protocol (schedule.travel_times.zone_interval, issue 13)."""

from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from waterborne.guidance.berth_zones import request_distance, zone_crossing_times
from waterborne.scenario import load_scenario
from waterborne.schedule.travel_times import itt_instance

ROOT = Path(__file__).resolve().parents[2]


@pytest.fixture(scope="module")
def busy():
    scn = load_scenario(ROOT / "scenarios" / "ch7_busy_port.toml")
    inst, profiles = itt_instance(scn)
    return scn, inst, profiles


def test_a_vessel_on_plan_asks_for_the_zone_after_the_one_before_it_is_out(busy):
    """Vessel A leaves the berth at 0 and is out of the zone at t_exit; B's planned arrival is T later. B's
    follower aims ``arrival_margin_s`` early and B asks at its request distance (the executor's rule), then
    sails to the zone's edge and in (t_enter). At every cruise speed in the schedule's range B asks no sooner
    than A is out, so on plan nobody turns off. With T = t_exit + t_enter (before) B asked 69 s too soon at
    u_min and 59 s too soon at the top speed."""
    scn, inst, profiles = busy
    r_z = scn.berth_zones.radius(scn.fleet.safety_distance_m)
    t_exit, t_enter = zone_crossing_times(profiles.values(), r_z)
    prof = next(iter(profiles.values()))
    T, margin = inst.berth_interval_s, scn.fleet.arrival_margin_s
    for u in np.linspace(inst.speed_range_mps[0], prof.speed_cap, 9):
        to_edge = (request_distance(r_z, u, prof.brake) - r_z) / u
        asks_at = T - margin - t_enter - to_edge
        assert asks_at >= t_exit - 1e-6, (u, asks_at, t_exit)


def test_the_interval_grows_with_the_follower_margin_and_is_off_without_the_protocol(busy):
    scn, inst, _ = busy
    later, _ = itt_instance(replace(scn, fleet=replace(scn.fleet, arrival_margin_s=scn.fleet.arrival_margin_s + 20.0)))
    assert later.berth_interval_s == pytest.approx(inst.berth_interval_s + 20.0)
    plain, _ = itt_instance(replace(scn, berth_zones=replace(scn.berth_zones, enabled=False)))
    assert plain.berth_interval_s == scn.scheduling.berth_interval_s


def test_the_exit_length_is_set_with_the_zone_interval_and_is_at_least_the_zone_radius(busy):
    """ell (ITTInstance.zone_exit_m, with ``[berth_zones] exit_at_leaving_speed``): the path length from a
    berth point until the hull is R_z out, at least R_z (a path is no shorter than the straight line) and set
    only where the zones set T."""
    scn, inst, _ = busy
    assert inst.zone_exit_m == 0.0  # off by default: T alone
    scn = replace(scn, berth_zones=replace(scn.berth_zones, exit_at_leaving_speed=True))
    on, _ = itt_instance(scn)
    assert on.berth_interval_s == inst.berth_interval_s
    r_z = scn.berth_zones.radius(scn.fleet.safety_distance_m)
    assert r_z <= on.zone_exit_m <= 1.5 * r_z
    plain, _ = itt_instance(replace(scn, berth_zones=replace(scn.berth_zones, enabled=False)))
    assert plain.zone_exit_m == 0.0
    long_t, _ = itt_instance(replace(scn, scheduling=replace(scn.scheduling, berth_interval_s=1000.0)))
    assert long_t.berth_interval_s == 1000.0 and long_t.zone_exit_m == 0.0  # the file's T stands alone

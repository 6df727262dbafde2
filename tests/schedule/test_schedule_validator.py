"""The independent schedule validator: each rule broken on purpose gives its message."""

from __future__ import annotations

from dataclasses import replace

import pytest
from schedule_helpers import simulate_route, three_berth_instance, valid_three_berth_schedule

from waterborne.schedule import Schedule, VesselSchedule
from waterborne.schedule.validator import validate_schedule


@pytest.fixture
def inst():
    return three_berth_instance()


@pytest.fixture
def good(inst):
    return valid_three_berth_schedule(inst)


def _set_vessel(s: Schedule, k: int, vs: VesselSchedule) -> Schedule:
    v = list(s.vessels)
    v[k] = vs
    return Schedule(tuple(v))


def _set_visit(s: Schedule, k: int, pos: int, **changes) -> Schedule:
    visits = list(s.vessels[k].visits)
    visits[pos] = replace(visits[pos], **changes)
    return _set_vessel(s, k, VesselSchedule(s.vessels[k].vessel, tuple(visits)))


def test_hand_made_schedule_is_valid(inst, good):
    """A schedule built by the rules (wait for release, T = 60 s kept) has no violation."""
    assert validate_schedule(inst, good) == []
    assert validate_schedule(inst, good, hard_windows=True, discrete_speeds=True) == []


def test_missing_delivery_is_reported(inst, good):
    """A request whose delivery is never visited is named as never delivered."""
    vs = good.vessels[0]
    broken = _set_vessel(good, 0, VesselSchedule(0, vs.visits[:2]))
    msgs = validate_schedule(inst, broken)
    assert any("request r1 is never delivered (berth B)" in m for m in msgs), msgs


def test_transhipment_is_reported(inst):
    """Pickup by one vessel and delivery by another is reported as transhipment."""
    p1, d1, p2, d2 = inst.pickup(0), inst.delivery(0), inst.pickup(1), inst.delivery(1)
    v1 = simulate_route(inst, 0, [p1, p2, d2], 0.0, 5.0)
    v2 = simulate_route(inst, 1, [d1], 2000.0, 5.0)
    msgs = validate_schedule(inst, Schedule((v1, v2)))
    assert any("request r1 is picked up by vessel V1 but delivered by vessel V2" in m for m in msgs), msgs


def test_delivery_before_pickup_is_reported(inst):
    """A vessel delivering a request before picking it up is reported."""
    p1, d1, p2, d2 = inst.pickup(0), inst.delivery(0), inst.pickup(1), inst.delivery(1)
    v1 = simulate_route(inst, 0, [d1, p1], 0.0, 5.0)
    v2 = simulate_route(inst, 1, [p2, d2], 400.0, 5.0)
    msgs = validate_schedule(inst, Schedule((v1, v2)))
    assert any("request r1 is delivered by vessel V1 (visit 1) before it is picked up (visit 2)" in m for m in msgs), msgs


def test_capacity_is_reported(inst):
    """Carrying 3 TEU with Q = 2 TEU names the vessel, node and the load."""
    small = three_berth_instance(capacity_teu=2)
    p1, d1, p2, d2 = small.pickup(0), small.delivery(0), small.pickup(1), small.delivery(1)
    v1 = simulate_route(small, 0, [p1, p2, d1, d2], 0.0, 5.0)
    v2 = simulate_route(small, 1, [], 0.0, 5.0)
    msgs = validate_schedule(small, Schedule((v1, v2)))
    assert any(
        "vessel V1 at pickup r2 (berth A): 3 TEU on board after loading, over the capacity Q = 2 TEU" in m for m in msgs
    ), msgs


def test_wrong_stated_load_is_reported(inst, good):
    """A stated load on arrival that the route does not imply is reported."""
    broken = _set_visit(good, 0, 2, load_on_arrival_teu=1.0)
    msgs = validate_schedule(inst, broken)
    assert any("stated load on arrival 1 TEU, but the route implies 2 TEU" in m for m in msgs), msgs


def test_service_before_release_is_reported(inst, good):
    """Starting service before the request's release is reported with both times."""
    broken = _set_visit(good, 0, 1, arrival_s=0.0, service_start_s=50.0, departure_s=150.0)
    msgs = validate_schedule(inst, broken)
    assert any("service starts at 50.0 s, before the release of request r1 at 100.0 s" in m for m in msgs), msgs


def test_long_wait_is_reported(inst):
    """Waiting longer than w_max before service is reported."""
    tight = three_berth_instance(max_wait_s=50.0)
    s = valid_three_berth_schedule(tight)  # V1 waits 100 s at A
    msgs = validate_schedule(tight, s)
    assert any("waits 100.0 s before service, more than the maximum wait 50.0 s" in m for m in msgs), msgs


LATE_REQUESTS = [
    {"id": "r1", "origin": "A", "destination": "B", "volume_teu": 2, "release_s": 100, "due_s": 450},
    {"id": "r2", "origin": "A", "destination": "C", "volume_teu": 1, "release_s": 100, "due_s": 3000},
]


def test_delay_beyond_maximum_is_reported(inst):
    """A service ending after due + d_max is reported; with hard windows any lateness is."""
    late = three_berth_instance(requests=LATE_REQUESTS)
    s = valid_three_berth_schedule(late)  # delivery of r1 ends at 500 s: 50 s late
    assert validate_schedule(late, s) == []
    msgs = validate_schedule(late, s, hard_windows=True)
    assert any("service ends at 500.0 s, after the due time of request r1 450.0 s" in m for m in msgs), msgs
    later = three_berth_instance(max_delay_s=10.0, requests=LATE_REQUESTS)
    msgs = validate_schedule(later, s)
    assert any("plus the maximum delay 10.0 s" in m for m in msgs), msgs


def test_short_service_is_reported(inst, good):
    """A service shorter than s_i is reported."""
    v = good.vessels[0].visits[2]
    broken = _set_visit(good, 0, 2, departure_s=v.service_start_s + 30.0)
    msgs = validate_schedule(inst, broken)
    assert any("service lasts 30.0 s, expected the service time 100.0 s" in m for m in msgs), msgs


def test_travel_time_inconsistent_with_speed_is_reported(inst, good):
    """Arriving earlier than distance / speed allows is reported with both durations."""
    v = good.vessels[0].visits[2]
    broken = _set_visit(good, 0, 2, arrival_s=v.arrival_s - 50, service_start_s=v.service_start_s - 50,
                        departure_s=v.departure_s - 50)
    msgs = validate_schedule(inst, broken)
    assert any("1000.0 m at 5.000 m/s takes 200.0 s, but the schedule allows 150.0 s" in m for m in msgs), msgs


def test_speed_outside_range_is_reported(inst):
    """A leg sailed at 8 m/s (above the top level 5 m/s) is reported."""
    p1, d1, p2, d2 = inst.pickup(0), inst.delivery(0), inst.pickup(1), inst.delivery(1)
    v1 = simulate_route(inst, 0, [p1, d1], 0.0, 8.0)
    v2 = simulate_route(inst, 1, [p2, d2], 260.0, 5.0)
    msgs = validate_schedule(inst, Schedule((v1, v2)))
    assert any("speed 8.000 m/s outside the range [2.500, 5.000] m/s" in m for m in msgs), msgs


def test_speed_not_a_level_is_reported_when_discrete(inst):
    """4 m/s is inside the range but not a level: only a discrete check reports it."""
    p1, d1, p2, d2 = inst.pickup(0), inst.delivery(0), inst.pickup(1), inst.delivery(1)
    v1 = simulate_route(inst, 0, [p1, d1], 0.0, 4.0)
    v2 = simulate_route(inst, 1, [p2, d2], 260.0, 5.0)
    s = Schedule((v1, v2))
    assert validate_schedule(inst, s) == []
    assert any("is not one of the levels" in m for m in validate_schedule(inst, s, discrete_speeds=True))


def test_berth_interval_is_reported(inst):
    """Vessel V2 arriving at berth A 30 s after V1 left breaks T = 60 s and is named."""
    p1, d1, p2, d2 = inst.pickup(0), inst.delivery(0), inst.pickup(1), inst.delivery(1)
    v1 = simulate_route(inst, 0, [p1, d1], 0.0, 5.0)
    v2 = simulate_route(inst, 1, [p2, d2], 230.0, 5.0)
    msgs = validate_schedule(inst, Schedule((v1, v2)))
    assert any(
        "berth A: vessel V1 leaves at 200.0 s (pickup r1) and vessel V2 arrives at 230.0 s (start V2), "
        "30.0 s apart, less than the berth interval T = 60.0 s" in m
        for m in msgs
    ), msgs


def test_overlapping_stays_are_reported(inst):
    """Two vessels at one berth at the same time are reported as such."""
    p1, d1, p2, d2 = inst.pickup(0), inst.delivery(0), inst.pickup(1), inst.delivery(1)
    v1 = simulate_route(inst, 0, [p1, d1], 0.0, 5.0)
    v2 = simulate_route(inst, 1, [p2, d2], 150.0, 5.0)
    msgs = validate_schedule(inst, Schedule((v1, v2)))
    assert any("are at the berth at the same time" in m for m in msgs), msgs


def test_same_vessel_needs_no_interval(inst):
    """One vessel serving two nodes at one berth back to back needs no interval T."""
    p1, d1, p2, d2 = inst.pickup(0), inst.delivery(0), inst.pickup(1), inst.delivery(1)
    v1 = simulate_route(inst, 0, [p1, p2, d1, d2], 0.0, 5.0)
    v2 = simulate_route(inst, 1, [], 0.0, 5.0)
    assert validate_schedule(inst, Schedule((v1, v2))) == []

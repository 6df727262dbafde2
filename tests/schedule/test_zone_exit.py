"""The leaver's exit from a berth zone at its own speed (7.40'), issue 13: the berth interval T counts the
first vessel's exit at the top speed; a vessel that leaves slower holds the zone longer, and the next one
must not be planned in before it is out. The real-time problem, the MILP, the heuristic, the fallback plan
and the validator all count it."""

from __future__ import annotations

import pytest

from waterborne.schedule import ITTInstance
from waterborne.schedule.heuristic import solve_heuristic
from waterborne.schedule.milp import solve_milp
from waterborne.schedule.speed_assignment import VesselState, assign_speeds, fallback_plan
from waterborne.schedule.validator import validate_schedule

ELL = 150.0  # the exit length: metres from the berth point until the hull is out of the zone


def _port(ell: float = ELL, **kw) -> ITTInstance:
    """Berths A, B, C. r1 B -> C with a slack window (V1 leaves B slowly when it may), r2 B -> A due
    soon (V2 wants B as early as it can); T = 60 s, speeds 2.5-5 m/s."""
    req = [{"id": "r1", "origin": "B", "destination": "C", "volume_teu": 1, "release_s": 0.0, "due_s": 5000.0},
           {"id": "r2", "origin": "B", "destination": "A", "volume_teu": 1, "release_s": 0.0, "due_s": 1500.0}]
    args = dict(berths=["A", "B", "C"], distance_m=[[0, 600, 1200], [600, 0, 900], [1200, 900, 0]], requests=req,
                service_s=100.0, vessel_ids=["V1", "V2"], start_berth=["B", "A"], capacity_teu=4,
                speed_levels_mps=[2.5, 5.0], berth_interval_s=60.0, max_wait_s=600.0, max_delay_s=600.0)
    args.update(kw)
    inst = ITTInstance.from_arrays(**args)
    return inst.with_settings(zone_exit_m=ell)


def _at_berth_problem(inst):
    """V1 started its pickup at B at 1000 s (ends 1100 s); V2 is 300 m from B."""
    routes = [[inst.pickup(0), inst.delivery(0)], [inst.pickup(1), inst.delivery(1)]]
    states = [VesselState(time_s=1000.0, at_berth=True, arrival_s=990.0, service_elapsed_s=1e-3),
              VesselState(time_s=1000.0, remaining_distance_m=300.0)]
    return routes, states


def _exit_gap(inst, sched):
    """(V1's departure from B, its speed out, V2's arrival at B)."""
    v1, v2 = sched.vessels
    dep = next(v.departure_s for v in v1.visits[1:] if v.node == inst.pickup(0))
    out = next(v.speed_in_mps for v in v1.visits[1:] if v.node == inst.delivery(0))
    arr = next(v.arrival_s for v in v2.visits[1:] if v.node == inst.pickup(1))
    return dep, out, arr


def test_the_next_vessel_is_planned_in_only_after_the_leaver_is_out_at_its_speed():
    """Without the exit length V1 leaves B at u_min (slack) and V2 arrives exactly T after the departure,
    though V1 at 2.5 m/s is 30 s longer in the zone than T counts; with it the plan keeps
    a_2 >= delta_1 + T + ell / u_1 - ell / u_max, and the validator, told the exit length, rejects the first
    plan and accepts the second."""
    plain, zoned = _port(ell=0.0), _port()
    routes, states = _at_berth_problem(plain)
    need = {n for r in routes for n in r}
    before = assign_speeds(plain, routes, states).schedule
    dep, u, arr = _exit_gap(plain, before)
    assert u == pytest.approx(2.5) and arr == pytest.approx(dep + 60.0, abs=1e-4)
    bad = validate_schedule(zoned, before, states=states, nodes=need)
    assert any("exit from the zone" in v for v in bad), bad

    after = assign_speeds(zoned, routes, states)
    assert after.ok and after.relaxed == ()
    dep, u, arr = _exit_gap(zoned, after.schedule)
    assert arr >= dep + 60.0 + ELL / u - ELL / 5.0 - 1e-4
    assert arr > dep + 60.0 + 1.0  # the slower exit costs V2 time (or V1 leaves at the top speed)
    assert validate_schedule(zoned, after.schedule, states=states, nodes=need) == []


def test_a_vessel_still_inside_the_zone_it_left_keeps_the_others_out_until_it_is():
    """V1 left B and is 50 m out (100 m of the zone to go), 850 m from C; V2 150 m from B. V2's arrival waits
    for V1's exit at V1's planned speed: a_2 >= t + T - ell / u_max + e / u_1. Without the state's zone V2 is
    planned in at once, which the validator (given the zone state) rejects."""
    inst = _port()
    routes = [[inst.delivery(0)], [inst.pickup(1), inst.delivery(1)]]
    free = [VesselState(time_s=1000.0, remaining_distance_m=850.0, load_teu=1.0),
            VesselState(time_s=1000.0, remaining_distance_m=150.0)]
    leaving = [VesselState(time_s=1000.0, remaining_distance_m=850.0, load_teu=1.0, zone_berth=1, zone_exit_m=100.0),
               free[1]]
    need = {n for r in routes for n in r}
    early = assign_speeds(inst, routes, free).schedule
    assert any("keeps it until" in v for v in validate_schedule(inst, early, states=leaving, nodes=need))
    res = assign_speeds(inst, routes, leaving)
    assert res.ok
    v1, v2 = res.schedule.vessels
    u1 = v1.visits[1].speed_in_mps
    arr = next(v.arrival_s for v in v2.visits[1:] if v.node == inst.pickup(1))
    assert arr >= 1000.0 + 60.0 - ELL / 5.0 + 100.0 / u1 - 1e-4
    assert validate_schedule(inst, res.schedule, states=leaving, nodes=need) == []


def test_the_fallback_plan_counts_the_slowest_exit():
    """The fallback plan does not know the leavers' speeds when it places the next stay: it counts the
    slowest exit, and passes the validator for a vessel at the berth and for one still leaving the zone."""
    inst = _port()
    routes, states = _at_berth_problem(inst)
    need = {n for r in routes for n in r}
    assert validate_schedule(inst, fallback_plan(inst, routes, states), states=states, nodes=need) == []
    routes = [[inst.delivery(0)], [inst.pickup(1), inst.delivery(1)]]
    leaving = [VesselState(time_s=1000.0, remaining_distance_m=850.0, load_teu=1.0, zone_berth=1, zone_exit_m=100.0),
               VesselState(time_s=1000.0, remaining_distance_m=300.0)]
    need = {n for r in routes for n in r}
    assert validate_schedule(inst, fallback_plan(inst, routes, leaving), states=leaving, nodes=need) == []


@pytest.mark.parametrize("formulation", ["strong", "thesis"])
def test_the_milp_counts_the_exit_at_the_chosen_speed_level(formulation):
    """Both vessels start at B's neighbours: V1 from B itself takes r1, V2 comes to B for r2. The MILP with the
    exit length gives a schedule the validator (told the exit length) accepts, at a cost no lower than without."""
    zoned, plain = _port(start_berth=["B", "A"]), _port(ell=0.0, start_berth=["B", "A"])
    res = solve_milp(zoned, time_limit_s=60, formulation=formulation)
    ref = solve_milp(plain, time_limit_s=60, formulation=formulation)
    assert res.status == "optimal" and ref.status == "optimal"
    assert validate_schedule(zoned, res.schedule, discrete_speeds=True) == []
    assert res.objective >= ref.objective - 1e-6 * abs(ref.objective)


def test_the_heuristic_counts_it_too():
    zoned = _port()
    res = solve_heuristic(zoned, 10.0, seed=0, iterations=40, evaluations=2)
    assert res.ok and validate_schedule(zoned, res.schedule, discrete_speeds=True) == []

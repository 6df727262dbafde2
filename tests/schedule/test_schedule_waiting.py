"""Waiting is a decision (issue 13, item 2): departures after the service end, holding before a
berth, the berth interval from the departure, and a real-time problem that always has a schedule."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
from schedule_helpers import simulate_route, three_berth_instance

from waterborne.errors import WaterborneError
from waterborne.schedule import ITTInstance, Schedule, VesselSchedule, random_instance, schedule_cost
from waterborne.schedule import speed_assignment as sa
from waterborne.schedule.backends import MilpSolution
from waterborne.schedule.examples import table_7_1_instance
from waterborne.schedule.heuristic import solve_heuristic
from waterborne.schedule.milp import build_milp, encode, solve_milp
from waterborne.schedule.speed_assignment import VesselState, assign_speeds, fallback_plan, planned_state
from waterborne.schedule.validator import validate_schedule

INF = float("inf")


# ---------------------------------------------------------------- (a) the busy-port case
def _busy_berth(**kw) -> ITTInstance:
    """Berths A, B, C: three pickups at B (to C), all served by V1 in a row; V2 bound for B to pick up r4."""
    req = [{"id": f"r{k}", "origin": "B", "destination": "C", "volume_teu": 1, "release_s": 0.0, "due_s": 3000.0}
           for k in (1, 2, 3)]
    req.append({"id": "r4", "origin": "B", "destination": "A", "volume_teu": 1, "release_s": 0.0, "due_s": 3000.0})
    args = dict(berths=["A", "B", "C"], distance_m=[[0, 600, 1200], [600, 0, 900], [1200, 900, 0]], requests=req,
                service_s=100.0, vessel_ids=["V1", "V2"], start_berth=["B", "A"], capacity_teu=4,
                speed_levels_mps=[2.5, 5.0], berth_interval_s=60.0, max_wait_s=600.0, max_delay_s=600.0)
    args.update(kw)
    return ITTInstance.from_arrays(**args)


def _busy_problem(inst):
    """V1 arrived at B at t = 1000 s and starts the first of its three services there now; V2 is
    600 m from B: at 2.5-5 m/s it reaches B between 1120 and 1240 s, in the middle of V1's stay
    (until 1300 s at the earliest), and B is free again only at 1360 s."""
    p = [inst.pickup(r) for r in range(4)]
    d = [inst.delivery(r) for r in range(4)]
    routes = [[p[0], p[1], p[2], d[0], d[1], d[2]], [p[3], d[3]]]
    states = [VesselState(time_s=1000.0, at_berth=True, arrival_s=1000.0),
              VesselState(time_s=1000.0, remaining_distance_m=600.0)]
    return routes, states


def test_busy_berth_has_no_solution_when_the_vessel_can_wait_only_on_arrival():
    """With arrival-only waiting (the thesis's (7.9)) no speed lets V2 arrive late enough: the model is
    infeasible even with the windows relaxed, so assign_speeds ends in the fallback plan, which breaks T."""
    inst = _busy_berth(waiting="arrival-only")
    routes, states = _busy_problem(inst)
    for relax in (False, True):
        model = sa.build_speed_assignment(inst, routes, states, relax_windows=relax)
        assert sa.BACKEND.solve(model, 10.0).status == "infeasible"
    out = assign_speeds(inst, routes, states)
    assert out.relaxed == ("windows", "fallback")
    need = {n for r in routes for n in r}
    assert any("berth B" in m for m in validate_schedule(inst, out.schedule, states=states, nodes=need))


def test_busy_berth_is_solved_by_holding_before_the_berth():
    """With free waiting V2 sails at u_min and holds outside B: it arrives T after V1's departure
    (delta + T <= a), no relaxation is needed and the schedule passes the validator."""
    inst = _busy_berth()
    routes, states = _busy_problem(inst)
    out = assign_speeds(inst, routes, states)
    assert out.status == "optimal" and out.relaxed == ()
    need = {n for r in routes for n in r}
    assert validate_schedule(inst, out.schedule, states=states, nodes=need) == []
    v1, v2 = out.schedule.vessels
    at_b = [v for v in v1.visits[1:] if inst.node_berth[v.node] == 1]
    assert len(at_b) == 3 and at_b[-1].departure_s == pytest.approx(1300.0, abs=1e-6)
    arrive = v2.visits[1]
    assert arrive.arrival_s >= at_b[-1].departure_s + inst.berth_interval_s - 1e-6
    held = arrive.arrival_s - (1000.0 + 600.0 / arrive.speed_in_mps)
    assert arrive.speed_in_mps == pytest.approx(2.5) and held == pytest.approx(1360.0 - 1240.0, abs=1e-4)


def test_busy_berth_fallback_plan_holds_too():
    """The deterministic fallback plan of the same problem keeps the order and passes the validator."""
    inst = _busy_berth()
    routes, states = _busy_problem(inst)
    sched = fallback_plan(inst, routes, states)
    need = {n for r in routes for n in r}
    assert validate_schedule(inst, sched, states=states, nodes=need) == []
    assert sched.vessels[1].visits[1].arrival_s == pytest.approx(1360.0)


# ---------------------------------------------------------------- (a') the MILP and the heuristic
def _one_vessel(**kw) -> ITTInstance:
    """One vessel at A: r1 A -> B by 400 s, r2 C -> A released at 1500 s; w_max 100 s, no delay."""
    args = dict(berths=["A", "B", "C"], distance_m=[[0, 1000, 1500], [1000, 0, 500], [1500, 500, 0]],
                requests=[{"id": "r1", "origin": "A", "destination": "B", "volume_teu": 1, "release_s": 0, "due_s": 400},
                          {"id": "r2", "origin": "C", "destination": "A", "volume_teu": 1, "release_s": 1500,
                           "due_s": 2400}],
                service_s=100.0, vessel_ids=["V1"], start_berth=["A"], capacity_teu=4, speed_levels_mps=[2.5, 5.0],
                berth_interval_s=60.0, max_wait_s=100.0, max_delay_s=0.0)
    args.update(kw)
    return ITTInstance.from_arrays(**args)


@pytest.mark.parametrize("formulation", ["strong", "thesis"])
def test_milp_holds_where_the_thesis_model_has_no_schedule(formulation):
    """r2 is released ~900 s after the vessel can be at C: (7.9) would need a 900 s wait (> w_max), so
    arrival-only has no schedule; with free waiting both formulations hold before C (no wait, same optimum)."""
    only = solve_milp(_one_vessel(waiting="arrival-only"), time_limit_s=30, formulation=formulation)
    assert only.status == "infeasible" and only.schedule is None
    inst = _one_vessel()
    res = solve_milp(inst, time_limit_s=30, formulation=formulation)
    assert res.status == "optimal"
    assert validate_schedule(inst, res.schedule, discrete_speeds=True, hard_windows=True) == []
    visits = res.schedule.vessels[0].visits
    pc = next(v for v in visits if v.node == inst.pickup(1))
    assert pc.arrival_s == pytest.approx(1500.0) and pc.service_start_s == pytest.approx(1500.0)
    assert res.cost_terms["c5"] == 0.0
    assert res.objective == pytest.approx(schedule_cost(inst, res.schedule)["total"], rel=1e-9)


def test_milp_stays_at_the_berth_for_a_later_service_there():
    """r2 picked up at B (where r1 is delivered) 600 s after r1's delivery: the vessel stays at B after
    its service (departure > service end, a zero-length leg), which (7.9) would count as a 600 s wait."""
    reqs = [{"id": "r1", "origin": "A", "destination": "B", "volume_teu": 1, "release_s": 0, "due_s": 400},
            {"id": "r2", "origin": "B", "destination": "C", "volume_teu": 1, "release_s": 1000, "due_s": 2400}]
    assert solve_milp(_one_vessel(requests=reqs, waiting="arrival-only"), time_limit_s=30).status == "infeasible"
    inst = _one_vessel(requests=reqs)
    for formulation in ("strong", "thesis"):
        res = solve_milp(inst, time_limit_s=30, formulation=formulation)
        assert res.status == "optimal"
        assert validate_schedule(inst, res.schedule, discrete_speeds=True) == []
        d1 = next(v for v in res.schedule.vessels[0].visits if v.node == inst.delivery(0))
        assert d1.departure_s == pytest.approx(1000.0) and d1.departure_s > d1.service_start_s + 100.0


def test_heuristic_holds_where_the_thesis_model_has_no_schedule():
    """The heuristic's route layer (free-waiting RouteModel) and exact layer give the held schedule too."""
    inst = _one_vessel()
    res = solve_heuristic(inst, 10.0, seed=0, iterations=50, evaluations=2)
    assert res.ok and validate_schedule(inst, res.schedule, discrete_speeds=True) == []
    assert res.objective == pytest.approx(solve_milp(inst, time_limit_s=30).objective, rel=1e-9)


def test_encoded_held_schedule_is_feasible_in_the_strong_model():
    """A validated free-waiting schedule (with a hold) encodes into the strong model within every row."""
    inst = _one_vessel()
    res = solve_milp(inst, time_limit_s=30)
    model = build_milp(inst)
    x = encode(inst, model, res.schedule)
    assert x is not None and model.violations(x, tol=1e-5) == []
    assert model.objective(x) == pytest.approx(res.objective, rel=1e-9)


# ---------------------------------------------------------------- (b) the validator
@pytest.fixture
def two_at_a():
    """V1 serves r1 (A -> B), V2 r2 (A -> C) leaving A 60 s after V1's pickup, both at 5 m/s."""
    inst = three_berth_instance()
    p1, d1, p2, d2 = inst.pickup(0), inst.delivery(0), inst.pickup(1), inst.delivery(1)
    v1 = simulate_route(inst, 0, [p1, d1], 0.0, 5.0)
    v2 = simulate_route(inst, 1, [p2, d2], 260.0, 5.0)
    return inst, Schedule((v1, v2))


def _with_visit(s: Schedule, k: int, pos: int, **changes) -> Schedule:
    vs = list(s.vessels)
    visits = list(vs[k].visits)
    visits[pos] = replace(visits[pos], **changes)
    vs[k] = VesselSchedule(vs[k].vessel, tuple(visits))
    return Schedule(tuple(vs))


def test_validator_accepts_a_departure_after_the_service_end(two_at_a):
    """V1 stays 30 s at B after its delivery: valid with free waiting, a service 30 s too long with
    arrival-only waiting (the thesis's (7.9))."""
    inst, good = two_at_a
    d1 = good.vessels[0].visits[2]
    later = _with_visit(good, 0, 2, departure_s=d1.departure_s + 30.0)
    assert validate_schedule(inst, later) == []
    only = validate_schedule(inst.with_settings(waiting="arrival-only"), later)
    assert any("service lasts 130.0 s, expected the service time 100.0 s" in m for m in only), only
    early = _with_visit(good, 0, 2, departure_s=d1.departure_s - 30.0)
    assert any("service lasts 70.0 s" in m for m in validate_schedule(inst, early))


def test_validator_counts_the_berth_interval_from_the_departure(two_at_a):
    """A vessel that stays at berth A after its service until 230 s: V2's start at A at 260 s is 30 s
    after that departure, less than T = 60 s, and is rejected (delta_i + T <= a_j)."""
    inst, good = two_at_a
    p1 = good.vessels[0].visits[1]
    stays = _with_visit(good, 0, 1, departure_s=p1.departure_s + 30.0)
    d1 = stays.vessels[0].visits[2]
    stays = _with_visit(stays, 0, 2, arrival_s=d1.arrival_s + 30.0, service_start_s=d1.service_start_s + 30.0,
                        departure_s=d1.departure_s + 30.0)
    msgs = validate_schedule(inst, stays)
    assert any("berth A: vessel V1 leaves at 230.0 s (pickup r1) and vessel V2 arrives at 260.0 s" in m
               and "less than the berth interval T = 60.0 s" in m for m in msgs), msgs


def test_validator_accepts_a_hold_and_rejects_a_leg_too_short(two_at_a):
    """Arriving 40 s later than departure + d/u is a hold (free waiting), rejected with arrival-only;
    arriving earlier than d/u allows is rejected in both modes."""
    inst, good = two_at_a
    d1 = good.vessels[0].visits[2]
    held = _with_visit(good, 0, 2, arrival_s=d1.arrival_s + 40.0, service_start_s=d1.service_start_s + 40.0,
                       departure_s=d1.departure_s + 40.0)
    assert validate_schedule(inst, held) == []
    assert any("takes 200.0 s" in m for m in validate_schedule(inst.with_settings(waiting="arrival-only"), held))
    short = _with_visit(good, 0, 2, arrival_s=d1.arrival_s - 40.0, service_start_s=d1.service_start_s - 40.0,
                        departure_s=d1.departure_s - 40.0)
    assert any("allows 160.0 s" in m for m in validate_schedule(inst, short))


def test_validator_delay_counts_from_the_service_end():
    """A service that ends by the due time is on time even when the vessel leaves later."""
    inst = three_berth_instance(max_delay_s=0.0)
    p1, d1 = inst.pickup(0), inst.delivery(0)
    v1 = simulate_route(inst, 0, [p1, d1], 1400.0, 5.0)  # delivery ends at 1900 s, due 2000 s
    last = v1.visits[-1]
    v1 = VesselSchedule(0, v1.visits[:-1] + (replace(last, departure_s=2500.0),))
    s = Schedule((v1, simulate_route(inst, 1, [], 0.0, 5.0)))
    assert not any("due time" in m for m in validate_schedule(inst, s, hard_windows=True))
    assert schedule_cost(inst, s)["c6"] == 0.0


def test_waiting_mode_is_checked():
    """An unknown waiting mode is refused, naming the key and the choices."""
    with pytest.raises(WaterborneError, match="waiting.*free, arrival-only"):
        three_berth_instance(waiting="sometimes")
    with pytest.raises(WaterborneError, match="waiting"):
        three_berth_instance().with_settings(waiting="never")


# ---------------------------------------------------------------- (c) relaxation order and record
def _late_vessel(inst):
    """V1 1000 m from B at 2500 s: its delivery cannot end by due 2000 + d_max 100 s any more."""
    return [[inst.delivery(0)], []], [VesselState(time_s=2500.0, remaining_distance_m=1000.0, load_teu=2), None]


def test_windows_are_relaxed_and_recorded():
    """Without a hint a lost window is the first relaxation: relaxed == ("windows",), said in message."""
    inst = three_berth_instance()
    routes, states = _late_vessel(inst)
    out = assign_speeds(inst, routes, states)
    assert out.ok and out.relaxed == ("windows",)
    assert out.message.startswith("windows relaxed")


def test_hinted_orders_are_freed_before_the_windows_are_relaxed():
    """A hint that reverses the only possible berth order: freeing it suffices (windows kept);
    with a lost window as well, the orders are freed first, then the windows, in that order."""
    inst = _busy_berth()
    routes, states = _busy_problem(inst)
    wrong = {n: 0.0 for r in routes for n in r}
    wrong[inst.pickup(3)] = -100.0  # V2's stay at B hinted before V1's, which is there already
    out = assign_speeds(inst, routes, states, order_hint=wrong, order_window_s=10.0)
    assert out.status == "optimal" and out.relaxed == ("order_hint",)
    assert out.model_size["fixed_orders"] == 0 and "hinted berth orders freed" in out.message
    late = three_berth_instance()
    routes, states = _late_vessel(late)
    out = assign_speeds(late, routes, states, order_hint={}, order_window_s=60.0)
    assert out.relaxed == ("order_hint", "windows")
    assert out.message.index("hinted berth orders freed") < out.message.index("windows relaxed")


def test_skipping_the_search_over_every_order_relaxes_the_windows_with_the_hinted_orders():
    """free_orders=False (the real-time loop while that search keeps failing): a hint that admits no
    schedule goes to the windows at once, recorded as "order_hint_skipped"; the default frees
    the orders first and keeps the windows."""
    inst = _busy_berth()
    routes, states = _busy_problem(inst)
    wrong = {n: 0.0 for r in routes for n in r}
    wrong[inst.pickup(3)] = -100.0
    skipped = assign_speeds(inst, routes, states, order_hint=wrong, order_window_s=10.0, free_orders=False)
    assert skipped.ok and skipped.relaxed[:2] == ("order_hint_skipped", "windows")
    assert "search over every order" in skipped.message
    freed = assign_speeds(inst, routes, states, order_hint=wrong, order_window_s=10.0)
    assert freed.relaxed == ("order_hint",)


def test_node_limit_reaches_highs_as_mip_max_nodes(monkeypatch):
    """With more than 24 berth-order binaries the speed assignment goes to HiGHS; ``node_limit``
    is handed to it as ``mip_max_nodes`` (a deterministic work limit), and without one HiGHS
    gets none. Two calls with the limit give the same schedule."""
    from waterborne.schedule.backends import HighsBackend

    seen = []
    real = HighsBackend.solve

    def spy(self, model, *args, **kw):
        seen.append((model.n_integer, self.options.get("mip_max_nodes")))
        return real(self, model, *args, **kw)

    monkeypatch.setattr(HighsBackend, "solve", spy)
    inst = random_instance(np.random.default_rng(0), 12, 3, 2)
    routes = [[inst.pickup(r), inst.delivery(r)] for r in range(inst.n_requests)]
    routes = [sum(routes[k::3], []) for k in range(3)]
    a = assign_speeds(inst, routes, node_limit=7)
    assert a.ok and any(n > 24 and lim == 7 for n, lim in seen)
    seen.clear()
    b = assign_speeds(inst, routes, node_limit=7)
    assert b.schedule == a.schedule
    seen.clear()
    assign_speeds(inst, routes)
    assert seen and all(lim is None for _, lim in seen if _ > 24)


@pytest.mark.parametrize("failure", ["no_solution", "exception"])
def test_solver_without_answer_gives_the_fallback_plan(monkeypatch, failure):
    """When every solve returns nothing (time limit) or raises, the fallback plan is returned
    (status feasible, solver fallback) after the other relaxations, and passes the validator."""
    inst = three_berth_instance()
    p1, d1, p2, d2 = inst.pickup(0), inst.delivery(0), inst.pickup(1), inst.delivery(1)

    def nothing(model, time_limit_s, incumbent=None, node_limit=None):
        if failure == "exception":
            raise RuntimeError("HiGHS crashed")
        return MilpSolution("no_solution", None, None, None, None, 0.0, "highs", "time limit reached")

    monkeypatch.setattr(sa, "_solve", nothing)
    out = assign_speeds(inst, [[p1, d1], [p2, d2]], order_hint={p1: 0.0, p2: 1.0}, order_window_s=0.0)
    assert out.ok and out.status == "feasible" and out.solver == "fallback"
    assert out.relaxed == ("order_hint", "windows", "fallback") and "fallback plan" in out.message
    assert validate_schedule(inst, out.schedule) == []
    assert out.objective == pytest.approx(schedule_cost(inst, out.schedule)["total"])


# ---------------------------------------------------------------- (d) the fallback plan
@pytest.fixture(scope="module")
def milp_plan():
    inst = random_instance(np.random.default_rng(5), 5, 3, 4)
    res = solve_milp(inst, time_limit_s=60)
    assert res.status == "optimal"
    return inst, res.schedule


@pytest.mark.parametrize("speeds", ["continuous", "discrete"])
def test_fallback_plan_passes_the_validator_from_every_planned_state(milp_plan, speeds):
    """From the as-planned state at 12 instants of a MILP schedule, the fallback plan (no solver) passes
    the validator's real-time mode; with discrete speeds it sails the levels."""
    inst, sched = milp_plan
    t_end = max(vs.visits[-1].departure_s for vs in sched.vessels)
    checked = 0
    for t in np.linspace(inst.start_time_s, t_end, 12, endpoint=False):
        inst_t, routes, states, vessels = planned_state(inst, sched, float(t))
        plan = fallback_plan(inst_t, routes, states, vessels=vessels, order_hint=sa.order_hint(sched), speeds=speeds)
        full = [VesselState(time_s=float(t))] * inst.n_vessels
        for v, st in zip(vessels, states):
            full[v] = st
        need = {n for r in routes for n in r}
        assert validate_schedule(inst_t, plan, states=full, nodes=need, discrete_speeds=speeds == "discrete") == []
        checked += 1
    assert checked == 12


def test_fallback_plan_from_the_start_orders_by_earliest_times():
    """Without states and without a hint the fallback plan serves every request, keeps T at the
    shared start berth and passes the validator."""
    inst = random_instance(np.random.default_rng(2), 4, 2, 4)
    routes = solve_milp(inst, time_limit_s=60).schedule.routes()
    plan = fallback_plan(inst, routes)
    assert validate_schedule(inst, plan) == []
    assert plan.routes() == routes


# ---------------------------------------------------------------- (e) Table 7.1 unchanged
def test_table_7_1_optimum_is_the_same_with_free_waiting():
    """Waiting never saves energy (it means sailing faster), so the Table 7.1 optimum is the same in
    both modes (the stand-in network; tests/schedule/test_schedule_ch7.py checks the scenario's 1.0970e9)."""
    inst = table_7_1_instance()
    free = solve_milp(inst, time_limit_s=120)
    only = solve_milp(inst.with_settings(waiting="arrival-only"), time_limit_s=120)
    assert free.status == only.status == "optimal"
    assert free.objective == pytest.approx(only.objective, rel=1e-9)
    assert validate_schedule(inst, free.schedule, discrete_speeds=True) == []


def test_planned_state_on_a_hold_is_at_the_berth_approach():
    """During a hold the as-planned state has nothing left to sail, and its real-time problem is solved."""
    inst = _one_vessel()
    sched = solve_milp(inst, time_limit_s=30).schedule
    pc = next(v for v in sched.vessels[0].visits if v.node == inst.pickup(1))
    inst_t, routes, states, vessels = planned_state(inst, sched, pc.arrival_s - 10.0)
    assert states[0].remaining_distance_m == 0.0 and not states[0].at_berth
    out = assign_speeds(inst_t, routes, states, vessels=vessels)
    assert out.ok and out.relaxed == ()
    assert validate_schedule(inst_t, out.schedule, states=states, nodes=set(routes[0])) == []

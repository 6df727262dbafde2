"""solve_heuristic: schedules that pass the validator, same objective as the MILP."""

from __future__ import annotations

import numpy as np
import pytest

from waterborne.errors import WaterborneError
from waterborne.schedule.heuristic import solve_heuristic
from waterborne.schedule.heuristic_instances import planted_port_instance
from waterborne.schedule.instance import random_instance
from waterborne.schedule.result import schedule_cost
from waterborne.schedule.validator import validate_schedule


def test_small_random_instance_valid_and_costed():
    """On a 5-request random port the schedule passes the validator (discrete speeds) and its cost is (7.1)."""
    inst = random_instance(np.random.default_rng(4), n_requests=5, n_vessels=2, n_berths=4)
    res = solve_heuristic(inst, 3.0)
    assert res.ok and res.status == "feasible"
    assert validate_schedule(inst, res.schedule, discrete_speeds=True) == []
    assert res.objective == pytest.approx(schedule_cost(inst, res.schedule)["total"])
    assert res.solve_time_s < 3.0 + 2.0


def test_heuristic_matches_milp_on_tiny_instance():
    """On a 4-request instance the heuristic reaches the MILP optimum of (7.1) within 0.5 %."""
    from waterborne.schedule.milp import solve_milp

    inst = random_instance(np.random.default_rng(0), n_requests=4, n_vessels=2, n_berths=4)
    exact = solve_milp(inst, time_limit_s=60)
    assert exact.status == "optimal"
    res = solve_heuristic(inst, 3.0)
    assert res.ok
    opt = exact.cost_terms["total"]
    assert res.objective >= opt * (1 - 1e-6)  # cannot beat a proven optimum of the same model
    assert res.objective <= opt * 1.005


@pytest.mark.slow
def test_planted_instance_berth_intervals_kept():
    """A 40-request, 5-vessel planted port: the schedule is valid, berth intervals included.

    A deterministic budget (6000 iterations, 12 exact timings, ~8 s here; the 300 s cap is never
    reached): with a 12 s wall-clock limit a loaded CI machine stopped after 5 s without a
    timing that keeps every rule. How its cost compares with the planted plan is measured in
    bench/bench_heuristic.py, not here.
    """
    inst, plan = planted_port_instance(np.random.default_rng(4), 40, 5)
    res = solve_heuristic(inst, 300.0, iterations=6000, evaluations=12)
    assert res.stopped_by == "budget"
    assert res.ok, res.message
    assert validate_schedule(inst, res.schedule) == []
    assert validate_schedule(inst, plan) == []  # the planted plan is a valid upper bound
    T = inst.berth_interval_s
    stays = {}
    for vs in res.schedule.vessels:
        for v in vs.visits[1:]:
            stays.setdefault(int(inst.node_berth[v.node]), []).append((v.arrival_s, v.departure_s, vs.vessel))
    for slots in stays.values():
        slots.sort()
        for (s0, e0, k0), (s1, e1, k1) in zip(slots, slots[1:]):
            if k0 != k1:
                assert s1 >= e0 + T - 1e-6


def test_unservable_request_is_diagnosed():
    """A request larger than the capacity raises WaterborneError naming it."""
    inst = random_instance(np.random.default_rng(1), n_requests=3, n_vessels=2, n_berths=4)
    vol = inst.volume_teu.copy()
    vol[1] = inst.capacity_teu + 1
    bad = inst.with_settings(volume_teu=vol)
    with pytest.raises(WaterborneError, match=f"request {inst.request_ids[1]}"):
        solve_heuristic(bad, 1.0)


def test_fleet_too_small_reports_no_solution():
    """Two requests at the same time far apart with one vessel: no_solution naming the request, no crash."""
    from waterborne.schedule.instance import ITTInstance

    d = np.array([[0, 6000, 6000], [6000, 0, 8000], [6000, 8000, 0]], dtype=float)
    inst = ITTInstance.from_arrays(
        berths=("A", "B", "C"),
        distance_m=d,
        requests=[
            {"id": "r1", "origin": "A", "destination": "B", "volume_teu": 1, "release_s": 0.0, "due_s": 2400.0},
            {"id": "r2", "origin": "A", "destination": "C", "volume_teu": 1, "release_s": 0.0, "due_s": 2400.0},
        ],
        start_berth=["A"],
        max_wait_s=60.0,
        max_delay_s=60.0,
    )
    res = solve_heuristic(inst, 1.0)
    assert res.status == "no_solution" and res.schedule is None
    assert "r1" in res.message or "r2" in res.message


def test_service_intervals_contain_a_valid_schedule():
    """Every stay of the planted schedule lies inside the [earliest arrival, latest departure] bounds."""
    from waterborne.schedule.heuristic import RouteModel, service_intervals

    inst, plan = planted_port_instance(np.random.default_rng(8), 30, 4)
    rm = RouteModel(inst, allow_delay=True)
    for vs in plan.vessels:
        ints = service_intervals(rm, vs.vessel, vs.route)
        assert ints is not None and len(ints) == len(vs.visits)
        for (lo, hi), visit in zip(ints, vs.visits):
            assert lo - 1e-6 <= visit.arrival_s and visit.departure_s <= hi + 1e-6


def test_fixed_order_speed_assignment_same_optimum():
    """Fixing the implied berth orders leaves the optimum of (7.34)-(7.42) unchanged and removes binaries."""
    from waterborne.schedule.heuristic import _fixed_order_speed_assignment
    from waterborne.schedule.speed_assignment import assign_speeds

    inst, plan = planted_port_instance(np.random.default_rng(9), 24, 3, n_berths=5)
    routes = plan.routes()
    full = assign_speeds(inst, routes, speeds="continuous", time_limit_s=60)
    fast = _fixed_order_speed_assignment(inst, routes, "continuous", 60)
    assert full.status == "optimal" and fast is not None and fast.status == "optimal"
    assert fast.objective == pytest.approx(full.objective, rel=1e-6)
    assert fast.model_size["integers"] < full.model_size["integers"]
    assert validate_schedule(inst, fast.schedule) == []


def test_schedule_warm_starts_the_milp():
    """The heuristic's schedule (identical vessels in canonical order) encodes into the MILP without violations."""
    from waterborne.schedule.milp import build_milp, encode

    inst = random_instance(np.random.default_rng(1), n_requests=7, n_vessels=3, n_berths=5)
    res = solve_heuristic(inst, 60.0, speeds="discrete", iterations=3000, evaluations=20)  # a budget, not the load
    assert res.ok
    model = build_milp(inst)
    x = encode(inst, model, res.schedule)
    assert x is not None and model.violations(x) == []
    assert model.objective(x) == pytest.approx(res.objective, rel=1e-6)


# ---------------------------------------------------------------- reproducible schedules (issue 13, item 4)
def _fingerprint(res):
    """Routes, every visit's times and speeds, and the objective, exactly."""
    return (
        res.objective,
        tuple(
            (vs.vessel, tuple(vs.route), tuple((v.node, v.arrival_s, v.service_start_s, v.departure_s) for v in vs.visits))
            for vs in res.schedule.vessels
        ),
    )


def _repro_instance():
    return random_instance(np.random.default_rng(1), n_requests=7, n_vessels=3, n_berths=5)


def test_same_seed_same_schedule_on_a_slow_machine(monkeypatch):
    """Same instance and seed, solved normally and then with every exact timing slowed down
    and another (unreached) time cap: identical routes, times and objective; stopped by the
    budget. A wall-clock stop would do fewer iterations and timings in the slow run."""
    import time as _time

    from waterborne.schedule import heuristic as H

    inst = _repro_instance()
    budget = dict(seed=3, iterations=600, evaluations=12)
    first = solve_heuristic(inst, 120.0, **budget)
    assert first.ok and first.stopped_by == "budget" and "budget" in first.message
    real = H._exact_schedule

    def slow(*args, **kw):
        _time.sleep(0.05)
        return real(*args, **kw)

    monkeypatch.setattr(H, "_exact_schedule", slow)
    real_step = H.RouteModel.step

    def slow_step(self, *args):  # the route search too
        _time.sleep(2e-6)
        return real_step(self, *args)

    monkeypatch.setattr(H.RouteModel, "step", slow_step)
    second = solve_heuristic(inst, 300.0, **budget)
    assert second.stopped_by == "budget"
    assert second.solve_time_s > first.solve_time_s
    assert _fingerprint(second) == _fingerprint(first)
    assert second.cost_terms == first.cost_terms


def test_budget_is_respected(monkeypatch):
    """At most ``evaluations`` exact timings and ``iterations`` ruin-and-recreate iterations."""
    from waterborne.schedule import heuristic as H

    calls = {"exact": 0, "ruin": 0}
    real_exact, real_ruin = H._exact_schedule, H._ruin

    def counting_exact(*args, **kw):
        calls["exact"] += 1
        return real_exact(*args, **kw)

    def counting_ruin(*args, **kw):
        calls["ruin"] += 1
        return real_ruin(*args, **kw)

    monkeypatch.setattr(H, "_exact_schedule", counting_exact)
    monkeypatch.setattr(H, "_ruin", counting_ruin)
    res = solve_heuristic(_repro_instance(), 120.0, seed=0, iterations=400, evaluations=7)
    assert res.ok and res.stopped_by == "budget"
    assert 1 <= calls["exact"] <= 7
    assert 1 <= calls["ruin"] <= 400
    assert validate_schedule(_repro_instance(), res.schedule, discrete_speeds=True) == []


def test_tiny_time_cap_still_holds():
    """A time cap far below what the budget needs: a valid schedule, stopped_by time_limit, said in the message."""
    inst = random_instance(np.random.default_rng(4), n_requests=5, n_vessels=2, n_berths=4)
    res = solve_heuristic(inst, 0.2, seed=0, iterations=10**7, evaluations=10**6)
    assert res.ok, res.message
    assert res.stopped_by == "time_limit" and "time limit" in res.message
    assert validate_schedule(inst, res.schedule, discrete_speeds=True) == []
    # past the cap only: a route search with requests unserved (<= 1 s), the first exact timing (>= 1 s)
    assert res.solve_time_s < 0.2 + 3.0


def test_wall_clock_search_reports_time_limit():
    """Without a budget (iterations=None) the earlier search by time runs; stopped_by says so."""
    res = solve_heuristic(_repro_instance(), 2.0, seed=0, iterations=None)
    # what it found within the wall clock depends on the machine (CI under load found nothing in
    # 0.5 s); that it stopped by the time limit, and says so, does not
    assert res.stopped_by == "time_limit" and "time limit" in res.message
    assert res.ok or res.status == "no_solution"


def test_budget_must_be_positive_whole_number():
    """iterations=0 or a fraction is refused with WaterborneError."""
    with pytest.raises(WaterborneError, match="iterations"):
        solve_heuristic(_repro_instance(), 1.0, iterations=0)
    with pytest.raises(WaterborneError, match="evaluations"):
        solve_heuristic(_repro_instance(), 1.0, evaluations=2.5)

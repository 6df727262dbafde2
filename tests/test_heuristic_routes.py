"""Route layer of the ITT heuristic: timing intervals, insertion test, LNS, planted instances."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from waterborne.schedule.heuristic import (
    LNSState,
    RouteModel,
    _best_insertions,
    _RouteCache,
    lns_routes,
)
from waterborne.schedule.heuristic_instances import planted_port_instance
from waterborne.schedule.instance import ITTInstance
from waterborne.schedule.validator import validate_schedule


def _line_instance(**kw) -> ITTInstance:
    """Three berths on a line, 1000 m apart; one vessel at A; speeds 2..4 m/s."""
    d = np.array([[0, 1000, 2000], [1000, 0, 1000], [2000, 1000, 0]], dtype=float)
    args = dict(
        berths=("A", "B", "C"),
        distance_m=d,
        requests=[
            {"id": "1", "origin": "B", "destination": "C", "volume_teu": 2, "release_s": 0.0, "due_s": 2000.0},
            {"id": "2", "origin": "B", "destination": "C", "volume_teu": 2, "release_s": 0.0, "due_s": 2000.0},
        ],
        start_berth=["A"],
        capacity_teu=4,
        speed_levels_mps=[2.0, 4.0],
        service_s=100.0,
        max_wait_s=50.0,
        max_delay_s=0.0,
    )
    args.update(kw)
    return ITTInstance.from_arrays(**args)


def test_step_interval_by_hand():
    """A 1000 m leg at 2..4 m/s from departure [0, 10] gives service [250, 510] (+50 s wait) and departure +100 s."""
    inst = _line_instance()
    m = RouteModel(inst)
    p1 = inst.pickup(0)  # at B, release 0, latest start 2000 - 100
    lo, hi = m.step(0.0, 10.0, 0, p1)
    assert (lo, hi) == pytest.approx((250.0 + 100.0, 10.0 + 500.0 + 50.0 + 100.0))


def test_step_rejects_release_beyond_slow_steaming_and_wait():
    """A release later than the slowest arrival plus w_max cannot be met: no idle time in (7.9)."""
    inst = _line_instance(
        requests=[{"id": "1", "origin": "B", "destination": "C", "volume_teu": 1, "release_s": 900.0, "due_s": 3000.0}],
    )
    m = RouteModel(inst)
    p = inst.pickup(0)
    # departing A exactly at 0 (a mid-route situation): arrival at the latest 500 s, wait <= 50
    assert m.step(0.0, 0.0, 0, p) is None
    # from the start node the vessel may leave later: feasible
    assert m.forward(0, [p, inst.delivery(0)]) is not None


def test_capacity_blocks_third_request():
    """Two 2-TEU requests fill Q = 4; inserting a third 1-TEU request inside both is refused."""
    inst = _line_instance(
        requests=[
            {"id": str(k + 1), "origin": "B", "destination": "C", "volume_teu": v, "release_s": 0.0, "due_s": 5000.0}
            for k, v in enumerate((2, 2, 1))
        ],
        max_wait_s=5000.0,
    )
    m = RouteModel(inst)
    K, n = inst.n_vessels, inst.n_requests
    route = [K + 0, K + 1, K + n + 0, K + n + 1]
    assert m.route_feasible(0, route)
    ins = _best_insertions(m, 0, route, _RouteCache(m, 0, route), 2, keep=100)
    for c in ins:
        new = route[: c.i] + [K + 2] + route[c.i : c.j] + [K + n + 2] + route[c.j :]
        y, peak = 0.0, 0.0
        for nd in new:
            y += m.load[nd]
            peak = max(peak, y)
        assert peak <= 4.0
    assert ins, "inserting it before or after the pair must be possible"


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_insertion_test_matches_brute_force(seed):
    """The O(1)-per-position insertion test agrees with a full route check at every (i, j)."""
    inst, plan = planted_port_instance(np.random.default_rng(seed), 12, 2, n_berths=5, slack_s=(0.0, 400.0))
    m = RouteModel(inst)
    K, n = inst.n_vessels, inst.n_requests
    routes = plan.routes()
    for v, route in enumerate(routes):
        reqs = [nd - K for nd in route if K <= nd < K + n]
        for r in reqs[:4]:
            base = [nd for nd in route if nd not in (K + r, K + n + r)]
            if not m.route_feasible(v, base):
                continue
            cache = _RouteCache(m, v, base)
            fast = {(c.i, c.j) for c in _best_insertions(m, v, base, cache, r, keep=10**6)}
            slow = set()
            for i, j in itertools.combinations_with_replacement(range(len(base) + 1), 2):
                new = base[:i] + [K + r] + base[i:j] + [K + n + r] + base[j:]
                if m.route_feasible(v, new):
                    slow.add((i, j))
            assert fast == slow
            assert (route.index(K + r), route.index(K + n + r) - 1) in slow


def test_insertion_cost_delta_is_exact():
    """The proxy cost delta of an insertion equals the route cost after minus before."""
    inst, plan = planted_port_instance(np.random.default_rng(5), 10, 2, n_berths=5, slack_s=(200.0, 900.0))
    m = RouteModel(inst)
    K, n = inst.n_vessels, inst.n_requests
    route = plan.routes()[0]
    r = (route[0] - K)
    base = [nd for nd in route if nd not in (K + r, K + n + r)]
    cands = _best_insertions(m, 0, base, _RouteCache(m, 0, base), r, keep=50)
    assert cands
    for c in cands:
        new = base[: c.i] + [K + r] + base[c.i : c.j] + [K + n + r] + base[c.j :]
        assert c.cost == pytest.approx(m.route_cost(0, new) - m.route_cost(0, base), rel=1e-9, abs=1e-3)


def test_removal_keeps_routes_feasible():
    """Removing requests never leaves an infeasible route (gaps are cascaded out)."""
    inst, plan = planted_port_instance(np.random.default_rng(3), 40, 4, slack_s=(0.0, 300.0))
    m = RouteModel(inst)
    rng = np.random.default_rng(0)
    for _ in range(20):
        st = LNSState(m, plan.routes())
        st.remove([int(x) for x in rng.choice(inst.n_requests, size=8, replace=False)])
        assert all(m.route_feasible(v, r) for v, r in enumerate(st.routes))
        served = {nd for r in st.routes for nd in r}
        for r in range(inst.n_requests):
            assert (inst.pickup(r) in served) == (r not in st.unserved)
            assert (inst.delivery(r) in served) == (r not in st.unserved)


def test_planted_schedule_is_valid():
    """The planted schedule of a 60-request instance passes the validator, discrete speeds included."""
    inst, plan = planted_port_instance(np.random.default_rng(11), 60, 6)
    assert inst.n_requests == 60 and inst.n_vessels == 6
    assert validate_schedule(inst, plan, discrete_speeds=True) == []


def test_lns_serves_all_and_beats_plan():
    """LNS on a planted 30-request instance serves every request with feasible routes, proxy <= plan."""
    inst, plan = planted_port_instance(np.random.default_rng(7), 30, 4)
    m = RouteModel(inst)
    best, pool = lns_routes(m, 3.0, np.random.default_rng(0))
    assert best.unserved == []
    assert all(m.route_feasible(v, r) for v, r in enumerate(best.routes))
    plan_cost = sum(m.route_cost(v, r) for v, r in enumerate(plan.routes()))
    assert best.total() <= plan_cost
    assert pool and pool[0].total() == pytest.approx(best.total())

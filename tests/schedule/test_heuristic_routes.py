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
    """A 1000 m leg at 2..4 m/s from departures [0, 10] gives service starts [250, 560], the last 50 s waited
    (arrival-only waiting, the thesis's (7.9))."""
    inst = _line_instance(waiting="arrival-only")
    m = RouteModel(inst)
    p1 = inst.pickup(0)  # at B, release 0, latest start 2000 - 100
    lo, knee, hi, wait = m.step((0.0, 10.0, 10.0, 0.0), 0, p1)
    # departure = service start + 100 s; no wait up to 10 + 500 s (slowest), then waiting
    assert (lo, knee, hi, wait) == pytest.approx((350.0, 610.0, 660.0, 0.0))


def test_step_rejects_release_beyond_slow_steaming_and_wait():
    """A release later than the slowest arrival plus w_max cannot be met: no idle time in (7.9)
    (arrival-only waiting)."""
    inst = _line_instance(
        requests=[{"id": "1", "origin": "B", "destination": "C", "volume_teu": 1, "release_s": 900.0, "due_s": 3000.0}],
        waiting="arrival-only",
    )
    m = RouteModel(inst)
    p = inst.pickup(0)
    # departing A exactly at 0 (a mid-route situation): arrival at the latest 500 s, wait <= 50
    assert m.step((0.0, 0.0, 0.0, 0.0), 0, p) is None
    # departing at 0 but a release 520 s: arrive at 500 at the slowest, wait 20 s
    inst2 = _line_instance(
        requests=[{"id": "1", "origin": "B", "destination": "C", "volume_teu": 1, "release_s": 520.0, "due_s": 3000.0}],
        waiting="arrival-only",
    )
    assert RouteModel(inst2).step((0.0, 0.0, 0.0, 0.0), 0, p)[3] == pytest.approx(20.0)
    # from the start node the vessel may leave later: feasible without waiting
    assert m.route_wait(0, [p, inst.delivery(0)]) == pytest.approx(0.0)


def test_free_waiting_step_holds_instead_of_waiting():
    """With free waiting a vessel holds before the berth: the release 900 s that (7.9) cannot
    meet from a departure at 0 is met (service 900-1000 s), any later departure too, no wait."""
    inst = _line_instance(
        requests=[{"id": "1", "origin": "B", "destination": "C", "volume_teu": 1, "release_s": 900.0, "due_s": 3000.0}],
    )
    m = RouteModel(inst)
    p, d = inst.pickup(0), inst.delivery(0)
    assert m.step((0.0, 0.0, 0.0, 0.0), 0, p) == (1000.0, float("inf"), float("inf"), 0.0)
    assert m.step((0.0, 10.0, 10.0, 0.0), 0, inst.pickup(0)) == pytest.approx((1000.0, float("inf"), float("inf"), 0.0))
    # backward: the delivery must start by 3000 - 100, so the departure from B is at most 2900 - 250
    G = m.back_step((-float("inf"), -float("inf"), float("inf"), 0.0), 1, d)
    assert G[2] == pytest.approx(2900.0 - 250.0) and G[3] == 0.0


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


def _lp_least_wait(inst, v, route):
    """Least total wait of one route by an LP in (departure, gap) variables (scipy, independent);
    with free waiting a leg may take longer than d / u_min (a hold), so only its lower end binds."""
    from scipy.optimize import linprog

    u_lo, u_hi = inst.speed_range_mps
    L = inst.node_berth
    rel, due, srv = inst.node_release, inst.node_due, inst.node_service
    m = len(route)
    # variables: S_0 (start departure), then per node k: S_k (service start), w_k (wait)
    nv = 1 + 2 * m
    c = np.zeros(nv)
    A, b = [], []
    bounds = [(inst.start_time_s, None)]
    prev_b, prev_S, prev_s = L[v], 0, 0.0
    for k, node in enumerate(route):
        S, w = 1 + 2 * k, 2 + 2 * k
        c[w] = 1.0
        bounds += [(rel[node], due[node] - srv[node]), (0.0, inst.max_wait_s)]
        d = inst.distance_m[prev_b, L[node]]
        tmin, tmax = d / u_hi, d / u_lo
        # S_k - w_k - (S_prev + s_prev) in [tmin, tmax]
        row = np.zeros(nv); row[S] = 1; row[w] = -1; row[prev_S] = -1
        if not inst.free_waiting:
            A.append(row.copy()); b.append(tmax + prev_s)
        A.append(-row); b.append(-(tmin + prev_s))
        prev_b, prev_S, prev_s = L[node], S, srv[node]
    res = linprog(c, A_ub=np.array(A), b_ub=np.array(b), bounds=bounds, method="highs")
    return res.fun if res.status == 0 else None


@pytest.mark.parametrize("waiting", ["arrival-only", "free"])
def test_least_wait_matches_lp(waiting):
    """The O(n) two-slope recursion gives the LP's least total wait of a route (or both infeasible);
    with free waiting the least wait is 0 wherever the route is feasible."""
    checked = infeasible = 0
    for seed, trial in itertools.product(range(4), range(10)):
        base, plan = planted_port_instance(np.random.default_rng(seed), 16, 2, n_berths=5, slack_s=(0.0, 800.0),
                                           max_wait_s=400.0)
        rng = np.random.default_rng(100 * seed + trial)
        # later releases (kept inside the windows) force waiting, or make the plan's order infeasible
        shift = rng.uniform(0.0, 600.0, size=base.n_requests)
        rel = np.minimum(base.release_s + shift, base.due_s - 2 * base.service_s - 1.0)
        inst = base.with_settings(release_s=np.maximum(rel, base.release_s), waiting=waiting)
        m = RouteModel(inst)
        for v, route in enumerate(plan.routes()):
            mine = m.route_wait(v, route)
            lp = _lp_least_wait(inst, v, route)
            assert (mine is None) == (lp is None)
            if lp is None:
                infeasible += 1
            else:
                assert mine == pytest.approx(lp, abs=1e-5)
                checked += 1 if lp > 1.0 or waiting == "free" else 0
    assert checked >= 3 and infeasible >= 3

"""Centralized (5.1)–(5.5), ADMM (5.6)–(5.17) and fast ADMM (5.18)–(5.19) on coupled steps."""

from concurrent.futures import ThreadPoolExecutor

import numpy as np
import pytest

from fleet_fixtures import LIMITS, PARAMS, TS, head_on, problem, run, vessel
from waterborne.control.fleet.admm import Coordinator, VesselAgent, run_admm
from waterborne.control.fleet.messages import ADMMSettings, LocalUpdate, SeedMessage
from waterborne.control.fleet.central import CentralSolver, build_central_qp
from waterborne.control.fleet.controller import FleetController
from waterborne.control.fleet.tracking import TrackingPlanner
from waterborne.control.fleet.warm_qp import edge_directions
from waterborne.vessel import Environment

DS = 100.0
PLAN = DS + 3.0  # planned distance: D_s plus the controller's default safety margin


def _coupled_step(n=2):
    """Local QPs of a head-on pair (and a crossing third vessel) already on collision course."""
    states = {
        "A": np.array([0.0, 0.0, 0.0, 1.4, 0.0, 0.0]),
        "B": np.array([300.0, 0.0, np.pi, 1.4, 0.0, 0.0]),
        "C": np.array([150.0, -110.0, np.pi / 2, 1.3, 0.0, 0.0]),
    }
    ends = {"A": (900.0, 0.0), "B": (-600.0, 0.0), "C": (150.0, 700.0)}
    qps = {}
    for vid in list(states)[:n]:
        x = states[vid]
        pl = TrackingPlanner(vid, PARAMS, LIMITS, Environment(), TS, 20, np.vstack([x[:2], ends[vid]]), 0.0, None, 10.0)
        pl.u_plan = np.tile([1.2e5, 0.0, 0.0], (20, 1))  # a cruising seed
        qps[vid] = pl.prepare(0.0, x)
    ids = list(qps)
    edges = [(ids[i], ids[j]) for i in range(n) for j in range(i + 1, n)]
    return qps, edges


def _admm(qps, edges, fast, **kw):
    settings = ADMMSettings(parallel=False, **kw)
    agents = {p: VesselAgent(p, PLAN, settings.fast_relax_m, settings.fast_slack_weight) for p in qps}
    return run_admm(agents, Coordinator(settings, PLAN, DS), qps, edges, fast=fast)


def test_seeds_of_the_test_step_violate_the_safety_distance():
    """Precondition: the uncoordinated seeds collide, so the coupling is active."""
    qps, _ = _coupled_step()
    d = np.hypot(*(qps["A"].seed_positions - qps["B"].seed_positions).T)
    assert d.min() < DS


@pytest.mark.parametrize("n", [2, 3])
def test_central_plan_keeps_the_true_distance(n):
    """The centralized optimum meets (3.19), hence ‖r_p − r_q‖ ≥ D_s at every prediction step."""
    qps, edges = _coupled_step(n)
    res = CentralSolver(PLAN, 0.7).solve(qps, edges)
    assert res.ok
    for p, q in edges:
        d = np.hypot(*(qps[p].positions(res.z[p]) - qps[q].positions(res.z[q])).T)
        assert d.min() >= DS - 1e-2


def test_central_objective_matches_an_interior_point_oracle():
    """OSQP's centralized optimum equals Clarabel's on the same matrices (to 1e-3 relative)."""
    import clarabel
    import scipy.sparse as sp

    qps, edges = _coupled_step(3)
    cq = build_central_qp(qps, edges, PLAN, 0.7)
    osqp_cost = CentralSolver(PLAN, 0.7).solve(qps, edges).cost
    eq = cq.l == cq.u
    up = ~eq & np.isfinite(cq.u)
    lo = ~eq & np.isfinite(cq.l)
    A = sp.vstack([cq.A[eq], cq.A[up], -cq.A[lo]], format="csc")
    b = np.concatenate([cq.l[eq], cq.u[up], -cq.l[lo]])
    st = clarabel.DefaultSettings()
    st.verbose = False
    cones = [clarabel.ZeroConeT(int(eq.sum())), clarabel.NonnegativeConeT(int(up.sum() + lo.sum()))]
    sol = clarabel.DefaultSolver(sp.triu(cq.P, format="csc"), cq.q, A, b, cones, st).solve()
    assert str(sol.status) == "Solved"
    assert osqp_cost == pytest.approx(sol.obj_val + cq.const, rel=1e-3)


@pytest.mark.parametrize("fast", [False, True])
@pytest.mark.parametrize("n", [2, 3])
def test_admm_reaches_the_centralized_cost(fast, n):
    """Proposition 5.1: with tight tolerances the ADMM cost converges to the centralized optimum."""
    qps, edges = _coupled_step(n)
    central = CentralSolver(PLAN, 0.7).solve(qps, edges).cost
    out = _admm(qps, edges, fast, eps_abs_m=0.01, eps_rel=0.0, j_max=400)
    assert out.trace.converged
    assert out.trace.cost[-1] == pytest.approx(central, rel=5e-3)


@pytest.mark.parametrize("fast", [False, True])
def test_admm_stops_only_with_collision_free_local_plans(fast):
    """At the stop with the thesis tolerances the vessels' own plans keep D_s (3.19)."""
    qps, edges = _coupled_step(3)
    out = _admm(qps, edges, fast)
    assert out.trace.converged
    for p, q in edges:
        d = np.hypot(*(qps[p].positions(out.z[p]) - qps[q].positions(out.z[q])).T)
        assert d.min() >= DS - 1e-2
    for p, q in edges:
        d = np.hypot(*(out.coordinated[p] - out.coordinated[q]).T)
        assert d.min() >= DS - 1e-3  # the coordinator's copies lie in the coupling set


def test_thesis_fast_admm_needs_fewer_iterations_than_admm_from_a_cold_start():
    """Ch. 5.4: the local copies of the coupling (5.18) at the full D_s cut ADMM's iterations."""
    qps, edges = _coupled_step(3)
    slow = _admm(qps, edges, False, eps_abs_m=0.05, eps_rel=0.0)
    quick = _admm(qps, edges, True, eps_abs_m=0.05, eps_rel=0.0, fast_relax_m=0.0, fast_slack_weight=0.0)
    assert quick.trace.converged and slow.trace.converged
    assert quick.trace.iterations * 3 < slow.trace.iterations


def test_thesis_fast_admm_fixed_point_is_not_the_centralized_optimum():
    """With (5.18) at the full D_s both vessels of a pair enforce the whole separation: the
    limit is feasible but costlier than (5.1)–(5.5); relaxing the copies by β removes the gap."""
    qps, edges = _coupled_step(3)
    central = CentralSolver(PLAN, 0.7).solve(qps, edges).cost
    literal = _admm(qps, edges, True, eps_abs_m=0.01, eps_rel=0.0, fast_relax_m=0.0, fast_slack_weight=0.0, j_max=400)
    relaxed = _admm(qps, edges, True, eps_abs_m=0.01, eps_rel=0.0, fast_relax_m=10.0, j_max=400)
    assert literal.trace.cost[-1] > 1.03 * central
    assert relaxed.trace.cost[-1] == pytest.approx(central, rel=5e-3)


def test_parallel_and_sequential_exchanges_agree():
    """The thread pool changes the timing only: same iterations and the same solutions."""
    qps, edges = _coupled_step(3)
    seq = _admm(qps, edges, True)
    settings = ADMMSettings(parallel=True)
    agents = {p: VesselAgent(p, PLAN, settings.fast_relax_m, settings.fast_slack_weight) for p in qps}
    with ThreadPoolExecutor(3) as pool:
        par = run_admm(agents, Coordinator(settings, PLAN, DS), qps, edges, fast=True, pool=pool)
    assert par.trace.iterations == seq.trace.iterations
    for p in qps:
        assert par.z[p] == pytest.approx(seq.z[p], abs=1e-6)


def test_projection_is_the_closed_form_for_one_edge():
    """(5.11) for one pair: each copy moves half the violation along C, feasible points stay."""
    Np = 5
    rp = np.column_stack([np.linspace(0, 40, Np), np.zeros(Np)])
    rq = np.column_stack([np.linspace(150, 90, Np), np.zeros(Np)])
    co = Coordinator(ADMMSettings(pass_bias_rad=0.0), DS)
    co.begin(["p", "q"], [("p", "q")], {"p": SeedMessage("p", rp), "q": SeedMessage("q", rq)}, fast=False)
    upd = {
        v: LocalUpdate(v, 0, r, np.zeros((Np, 2)), 0.0, "solved") for v, r in (("p", rp), ("q", rq))
    }
    msg, _ = co.coordinate(upd)
    _, C = edge_directions(rp, rq)
    viol = np.maximum(DS - np.einsum("ij,ij->i", C, rp - rq), 0.0)
    assert msg.coordinated["p"] == pytest.approx(rp + 0.5 * viol[:, None] * C, abs=1e-3)
    assert msg.coordinated["q"] == pytest.approx(rq - 0.5 * viol[:, None] * C, abs=1e-3)


def _two_point_coordinator(rho0):
    Np = 4
    rp = np.column_stack([np.zeros(Np), np.zeros(Np)])
    rq = np.column_stack([np.full(Np, 300.0), np.zeros(Np)])
    co = Coordinator(ADMMSettings(rho0=rho0, pass_bias_rad=0.0), DS)
    co.begin(["p", "q"], [("p", "q")], {"p": SeedMessage("p", rp), "q": SeedMessage("q", rq)}, fast=False)
    return co, rp, rq


def test_rho_doubles_when_the_primal_residual_dominates():
    """(5.17): r > 10 s doubles ρ (local plans off their copies, copies unchanged)."""
    co, rp, rq = _two_point_coordinator(0.1)
    delta = np.array([0.0, 40.0])
    # v = r + λ/ρ equals the (feasible) copies, so they stay: s = 0 while r = ‖δ‖
    upd = {v: LocalUpdate(v, 0, r + delta, np.tile(-0.1 * delta, (4, 1)), 0.0, "") for v, r in (("p", rp), ("q", rq))}
    msg, info = co.coordinate(upd)
    assert info["r"] > 10 * info["s"] and msg.rho == pytest.approx(0.2)


def test_rho_halves_when_the_dual_residual_dominates():
    """(5.17): s > 10 r halves ρ (copies follow feasible local plans that moved)."""
    co, rp, rq = _two_point_coordinator(0.1)
    delta = np.array([0.0, 40.0])
    upd = {v: LocalUpdate(v, 0, r + delta, np.zeros((4, 2)), 0.0, "") for v, r in (("p", rp), ("q", rq))}
    msg, info = co.coordinate(upd)
    assert info["s"] > 10 * info["r"] and msg.rho == pytest.approx(0.05)


def test_safety_net_applies_the_centralized_plan_at_j_max():
    """No consensus by j_max: the step is logged as a recovery and the applied plan stays safe."""
    vs = head_on(L=420.0, arrival_s=300.0)
    pb = problem(vs, admm=ADMMSettings(parallel=False, j_max=1, eps_abs_m=1e-6, eps_rel=0.0))
    ctrl = FleetController(pb, "admm")
    ctrl.reset(None, ["A", "B"])
    hist, outs = run(ctrl, vs, 45)
    recs = [e for o in outs for e in o.events if e.startswith("recovery")]
    assert recs, "j_max = 1 with a tiny tolerance must trigger the safety net"
    d = [np.hypot(*(h["A"][:2] - h["B"][:2])) for h in hist]
    assert min(d) >= pb.safety_distance_m


def _too_close_step():
    """Local QPs of a head-on pair 60 m apart: (3.19) at the first prediction steps cannot be met."""
    states = {"A": np.array([0.0, 0.0, 0.0, 1.4, 0.0, 0.0]), "B": np.array([60.0, 5.0, np.pi, 1.4, 0.0, 0.0])}
    ends = {"A": (900.0, 0.0), "B": (-600.0, 0.0)}
    qps = {}
    for vid, x in states.items():
        pl = TrackingPlanner(vid, PARAMS, LIMITS, Environment(), TS, 20, np.vstack([x[:2], ends[vid]]), 0.0, None, 10.0)
        pl.u_plan = np.tile([1.2e5, 0.0, 0.0], (20, 1))
        qps[vid] = pl.prepare(0.0, x)
    return qps, [("A", "B")]


def test_softened_central_problem_is_one_plan_that_keeps_the_vessels_own_limits():
    """Where (5.1)–(5.5) is infeasible, the softened problem is solved, keeps every local row
    (5.3)–(5.4), and moves the pair apart at every step where the inputs can (the seeds close to 5 m)."""
    qps, edges = _too_close_step()
    solver = CentralSolver(PLAN, 0.7)
    assert not solver.solve(qps, edges).ok
    soft = solver.solve(qps, edges, soft=True)
    assert soft.ok and soft.max_slack_m > 10.0
    for p in qps:
        r = qps[p].A @ soft.z[p]
        assert np.all(r >= qps[p].l - 1e-2) and np.all(r <= qps[p].u + 1e-2)
    d = np.hypot(*(qps["A"].positions(soft.z["A"]) - qps["B"].positions(soft.z["B"])).T)
    d0 = np.hypot(*(qps["A"].seed_positions - qps["B"].seed_positions).T)
    assert np.all(d[3:] > d0[3:] + 5.0)
    assert d.min() > 20.0 and d[-1] >= DS


def test_safety_net_takes_the_softened_plan_when_the_centralized_qp_is_infeasible():
    """Two vessels 60 m apart, each bound for the other's start, no consensus (j_max = 1) and an
    infeasible centralized QP: the softened plan backs them off beyond D_s. (Applying the last
    local plans, which disagree, closed them to 20 m in 30 steps.)"""
    vs = head_on(L=60.0, arrival_s=300.0)
    pb = problem(vs, admm=ADMMSettings(parallel=False, j_max=1, eps_abs_m=1e-6, eps_rel=0.0))
    ctrl = FleetController(pb, "admm")
    ctrl.reset(None, ["A", "B"])
    hist, outs = run(ctrl, vs, 30)
    events = [e for o in outs for e in o.events]
    assert any("softened centralized solution applied" in e for e in events)
    d = [np.hypot(*(h["A"][:2] - h["B"][:2])) for h in hist]
    assert min(d) > 55.0 and d[-1] >= pb.safety_distance_m


@pytest.mark.parametrize("seed", [0, 1])
def test_exact_projection_agrees_with_the_osqp_projection(seed):
    """(5.11) per prediction step (active-set guesses + least distance) = one QP over the horizon."""
    qps, edges = _coupled_step(3)
    rng = np.random.default_rng(seed)
    seeds = {p: SeedMessage(p, qps[p].seed_positions) for p in qps}
    out = {}
    for proj in ("exact", "osqp"):
        co = Coordinator(ADMMSettings(projection=proj), PLAN, DS)
        co.begin(list(qps), edges, seeds, fast=False)
        V = np.stack([qps[p].seed_positions + rng.normal(scale=30.0, size=(20, 2)) for p in qps], axis=1)
        rng = np.random.default_rng(seed)  # the same V for both
        out[proj] = co.project(V)
    assert out["exact"] == pytest.approx(out["osqp"], abs=1e-3)
    co = Coordinator(ADMMSettings(), PLAN, DS)
    co.begin(list(qps), edges, seeds, fast=False)
    X = out["exact"]
    for p, q in edges:
        C = co.C[(p, q)]
        assert np.min(np.einsum("ij,ij->i", C, X[:, co.idx[p]] - X[:, co.idx[q]])) >= PLAN - 1e-7


def test_fast_admm_local_problem_stays_solvable_against_unreachable_copies():
    """A neighbour's copy on top of the vessel at step 1: hard (5.18) is infeasible, the
    softened copy gives a solved QP with a positive slack and the vessel's own constraints met."""
    from waterborne.control.fleet.admm import NeighbourInfo

    qps, edges = _coupled_step(2)
    qa = qps["A"]
    C = np.tile([1.0, 0.0], (20, 1))
    copy_b = qa.seed_positions.copy()  # B's copy at A's own seed: C·(r_A − r̂_B) ≥ D_s − β is out of reach
    nb = [NeighbourInfo("B", C, copy_b)]
    hard = VesselAgent("A", PLAN, 10.0, slack_weight=0.0)
    hard.begin(qa, 0.1, nb)
    soft = VesselAgent("A", PLAN, 10.0, slack_weight=30.0)
    soft.begin(qa, 0.1, nb)
    assert "infeasible" in hard.local_solve(0).status
    upd = soft.local_solve(0)
    assert upd.status == "solved" and soft.slack_m > 1.0
    z = soft.z
    assert np.all(qa.A @ z >= qa.l - 1e-2) and np.all(qa.A @ z <= qa.u + 1e-2)


def test_stacked_neighbour_rows_equal_the_coupling_rows_of_each_neighbour():
    """Fast ADMM's local A = [A_p; C_pq(i)·S_p(i) per neighbour q], whatever the directions."""
    import scipy.sparse as sp

    from waterborne.control.fleet.admm import _with_neighbour_rows
    from waterborne.control.fleet.warm_qp import coupling_rows

    qps, _ = _coupled_step(2)
    qa = qps["A"]
    rng = np.random.default_rng(3)
    for C in (rng.normal(size=(3, 20, 2)), np.tile([1.0, 0.0], (2, 20, 1))):
        got = _with_neighbour_rows(qa.A, qa.pos_sel, C)
        ref = sp.vstack([qa.A] + [coupling_rows(Cj, qa.pos_sel, None) for Cj in C])
        assert got.shape == ref.shape and abs(got - ref).max() == 0.0
        assert got.has_sorted_indices


def test_workspace_cache_keeps_the_most_recent_workspaces_only():
    """A port day meets thousands of subgraphs: the cache drops the least recently used one
    beyond its size, keeps the one just used, and a dropped key gets a new workspace."""
    from waterborne.control.fleet.warm_qp import WorkspaceCache

    cache = WorkspaceCache(3)
    first = cache.get("a")
    cache.get("b")
    cache.get("c")
    assert cache.get("a") is first  # a hit moves "a" to the recent end
    cache.get("d")  # drops "b", the least recently used
    assert len(cache) == 3 and "b" not in cache and "a" in cache
    assert cache.get("b") is not None and "c" not in cache
    with pytest.raises(ValueError, match="maxsize"):
        WorkspaceCache(0)


def test_centralized_solver_memory_is_bounded_over_many_subgraphs():
    """Solving many different memberships keeps at most WORKSPACES_KEPT warm workspaces, and a
    recurring subgraph still solves to the same plan after the others were met."""
    from waterborne.control.fleet.warm_qp import WORKSPACES_KEPT

    qps, edges = _coupled_step(3)
    solver = CentralSolver(PLAN, 0.7)
    ref = solver.solve(qps, edges)
    for k in range(WORKSPACES_KEPT + 5):
        ids = [f"{vid}{k}" for vid in qps]
        renamed = dict(zip(ids, qps.values()))
        solver.solve(renamed, [(f"{p}{k}", f"{q}{k}") for p, q in edges])
    assert len(solver._cache) == WORKSPACES_KEPT
    again = solver.solve(qps, edges)
    assert again.ok and abs(again.cost - ref.cost) <= 1e-3 * abs(ref.cost)

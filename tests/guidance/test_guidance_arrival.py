"""Higher level of the two-level double integrator: arrival-time selection (4.6)–(4.17)."""

import numpy as np
import pytest

from waterborne.guidance.arrival import (
    ArrivalPlanner,
    UpperLevelWeights,
    _solve_arrival_qp_osqp,
    build_arrival_qp,
    earliest_arrival_steps,
    reachable_interval,
    solve_arrival_qp,
)
from waterborne.vessel import CSII_SCALE

TS = CSII_SCALE.to_full(1.0, "time")
UMAX = CSII_SCALE.to_full(0.2, "speed")
L = 2844.6


@pytest.mark.parametrize("seed", range(5))
def test_active_set_solver_matches_osqp(seed):
    """The tridiagonal active-set solve of Q(T) gives OSQP's polished optimum (relative 1e-8)."""
    rng = np.random.default_rng(seed)
    W = UpperLevelWeights()
    for _ in range(40):
        T = int(rng.integers(1, 320))
        v0 = rng.uniform(0, 0.2)
        d = rng.uniform(0.0, T * 0.2)
        qp = build_arrival_qp(0.0, v0, d, T, 1.0, 0.2, W)
        a, b = solve_arrival_qp(qp), _solve_arrival_qp_osqp(qp)
        assert (a is None) == (b is None)
        if a is not None:
            assert a[1] == pytest.approx(b[1], rel=1e-8, abs=1e-10)
            assert np.all(a[0] >= 0) and np.all(a[0] <= 0.2 + 1e-12)
            assert qp.c @ a[0] == pytest.approx(qp.d, rel=1e-9, abs=1e-12)


def test_earliest_arrival_is_the_first_feasible_step():
    """Feasibility of (4.10), (4.11), (4.14) is monotone in T_f and starts at the closed-form step."""
    rng = np.random.default_rng(3)
    W = UpperLevelWeights()
    for _ in range(30):
        s0, v0 = rng.uniform(0, 2000), rng.uniform(0, UMAX)
        T = earliest_arrival_steps(s0, v0, L, TS, UMAX)
        lo, hi = reachable_interval(s0, v0, T, TS, UMAX)
        assert lo <= L <= hi + 1e-9
        assert reachable_interval(s0, v0, T - 1, TS, UMAX)[1] < L
        sc = CSII_SCALE
        args = (s0 / sc.factor("length"), v0 / sc.factor("speed"), L / sc.factor("length"))
        ts_m, u_m = 1.0, UMAX / sc.factor("speed")
        assert solve_arrival_qp(build_arrival_qp(*args, T, ts_m, u_m, W)) is not None
        if T > 1:
            assert solve_arrival_qp(build_arrival_qp(*args, T - 1, ts_m, u_m, W)) is None


def _brute_force(pl: ArrivalPlanner, k, s0, v0):
    """(4.16) by enumerating every binary b(n), n ∈ [N, N_max]: the exact MIQP optimum."""
    best = (np.inf, None)
    for Tf in range(max(pl.N, k + 1), pl.N_max + 1):
        sol = pl._solve_fixed(s0, v0, Tf - k)
        if sol is not None and pl.objective(Tf, sol[1]) < best[0]:
            best = (pl.objective(Tf, sol[1]), Tf)
    return best


@pytest.mark.parametrize("w3", [1000.0, 0.05])
def test_arrival_selection_equals_enumeration_of_the_binaries(w3):
    """The structured scan returns the MIQP (4.16) optimum over all T_f ∈ [N, N_max] (rel 1e-9)."""
    rng = np.random.default_rng(11)
    pl = ArrivalPlanner(TS, UMAX, L, 300, 320, 20, CSII_SCALE, UpperLevelWeights(w3=w3))
    checked = 0
    for _ in range(25):
        k = int(rng.integers(0, 280))
        s0 = rng.uniform(0, L - 50)
        v0 = rng.uniform(0, UMAX)
        J, Tf = _brute_force(pl, k, s0, v0)
        if Tf is None:
            continue
        plan = pl.plan(k, s0, v0)
        assert plan.cost == pytest.approx(J, rel=1e-9)
        checked += 1
    assert checked >= 10


def test_feasible_task_arrives_at_the_preferred_step():
    """Experiment 1 from rest: N = 300 is feasible, so T_f = N (t_r = 2510 s = 300 T_s)."""
    pl = ArrivalPlanner(TS, UMAX, L, 300, 320, 20, CSII_SCALE)
    assert pl.plan(0, 0.0, 0.0).arrival_step == 300


def test_infeasible_task_takes_the_earliest_step_the_speed_limit_allows():
    """Experiment 2 from rest: N = 200 needs 1.70 m/s > u_max; T_f = ⌈L/(T_s u_max) + ½⌉ = 204."""
    pl = ArrivalPlanner(TS, UMAX, L, 200, 220, 20, CSII_SCALE)
    plan = pl.plan(0, 0.0, 0.0)
    assert plan.arrival_step == 204 == earliest_arrival_steps(0.0, 0.0, L, TS, UMAX)
    assert np.all(np.diff(plan.s_ref) >= -1e-9)
    assert np.all(plan.v_ref <= UMAX + 1e-9)


def test_reference_is_padded_with_the_terminal_state_after_arrival():
    """(4.17): past T_f the Np-long reference stays at s_tf."""
    pl = ArrivalPlanner(TS, UMAX, L, 300, 320, 20, CSII_SCALE)
    plan = pl.plan(295, L - 40.0, 1.0)
    n = plan.arrival_step - 295
    assert 0 < n < 20
    assert plan.s_ref[n - 1] == pytest.approx(L)
    np.testing.assert_allclose(plan.s_ref[n:], L)


def test_window_extension_when_even_n_max_is_too_early():
    """No T_f ≤ N_max feasible: the earliest feasible step is taken and flagged."""
    pl = ArrivalPlanner(TS, UMAX, L, 10, 20, 20, CSII_SCALE)
    plan = pl.plan(0, 0.0, 0.0)
    assert plan.window_extended and plan.arrival_step == 204

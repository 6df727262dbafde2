"""SOS1 branch & bound (ch. 6.4.1) against SCIP and on hand-made structures."""

from __future__ import annotations

import math

import numpy as np
import pytest
import scipy.sparse as sp
from scipy.special import erf

from waterborne.control.robust.bnb import MIQP, QPRelaxation, SOS1Set, solve_sos1, solve_with_scip, sos1_branch_point


def sampled_problem(seed: int, n_x: int = 4, set_sizes=(6,), q_p: float = 5.0) -> MIQP:
    """A convex QP in x with constraint rows tightened linearly in z = a·Z, as Problem 2.

    min ½xᵀHx + gᵀx + Q_p Σ_k (1 − P_k·a_k)  s.t.  G x + (t ∘ (Z_k·a_k)) ≤ h, box on x.
    """
    rng = np.random.default_rng(seed)
    M = rng.normal(size=(n_x, n_x))
    H = M @ M.T + 0.5 * np.eye(n_x)
    g = rng.normal(size=n_x) * 2.0
    n_a = sum(set_sizes)
    n = n_x + n_a
    P = sp.block_diag([H, sp.csc_matrix((n_a, n_a))], format="csc")
    q = np.concatenate([g, np.zeros(n_a)])
    sets = []
    rows, lo, hi = [], [], []
    off = n_x
    const = 0.0
    for size in set_sizes:
        Z = np.concatenate([np.sort(rng.uniform(0.0, 3.0, size - 1)), [50.0]])
        Z[0] = 0.0
        Pk = erf(Z / math.sqrt(2.0))
        Pk[-1] = 1.0
        idx = np.arange(off, off + size)
        sets.append(SOS1Set(idx, Pk))
        q[idx] -= q_p * Pk
        const += q_p
        for _ in range(3):
            r = np.zeros(n)
            r[:n_x] = rng.normal(size=n_x)
            r[idx] = abs(rng.normal()) * 0.4 * Z
            rows.append(r)
            lo.append(-np.inf)
            hi.append(abs(rng.normal()) + 0.3)
        off += size
    rows += [np.eye(n)[i] for i in range(n_x)]
    lo += [-3.0] * n_x
    hi += [3.0] * n_x
    return MIQP(P, q, sp.csr_matrix(np.array(rows)), np.array(lo), np.array(hi), sets, const)


@pytest.mark.parametrize("seed", range(12))
def test_bnb_equals_scip_one_set(seed):
    """The SOS1 B&B optimum equals SCIP's MIQP optimum (relative 1e-6) with one probability set."""
    prob = sampled_problem(seed)
    res = solve_sos1(prob)
    st, obj, _ = solve_with_scip(prob, gap=1e-10, feastol=1e-9)
    assert res.status == "optimal" and st == "optimal"
    assert res.obj == pytest.approx(obj, rel=1e-6, abs=1e-7)
    assert res.branchings <= res.nodes


@pytest.mark.parametrize("seed", range(6))
def test_bnb_equals_scip_two_sets(seed):
    """With two SOS1 sets (one per constraint group) B&B and SCIP agree (relative 1e-6)."""
    prob = sampled_problem(100 + seed, n_x=5, set_sizes=(5, 7), q_p=3.0)
    res = solve_sos1(prob)
    st, obj, _ = solve_with_scip(prob, gap=1e-10, feastol=1e-9)
    assert res.status == "optimal" and st == "optimal"
    assert res.obj == pytest.approx(obj, rel=1e-6, abs=1e-7)


def test_bnb_solution_is_integral_and_feasible():
    """The incumbent selects exactly one element per set and meets every row."""
    prob = sampled_problem(3, set_sizes=(5, 4))
    res = solve_sos1(prob)
    x = res.x
    for s in prob.sets:
        a = x[s.indices]
        assert np.isclose(a.max(), 1.0, atol=1e-6) and np.isclose(a.sum(), 1.0, atol=1e-6)
    Ax = prob.A @ x
    assert np.all(Ax <= prob.u + 1e-6) and np.all(Ax >= prob.l - 1e-6)
    assert res.obj == pytest.approx(prob.objective(x), rel=1e-7)


def test_bnb_enumeration_agrees():
    """Fixing each element of the set in turn and taking the best QP gives the B&B optimum."""
    prob = sampled_problem(7)
    relax = QPRelaxation(prob)
    s = prob.sets[0]
    best = math.inf
    for i in range(s.indices.size):
        ub = np.zeros(s.indices.size)
        ub[i] = 1.0
        r = relax(ub)
        if r.status == "optimal":
            best = min(best, r.obj)
    assert solve_sos1(prob).obj == pytest.approx(best, rel=1e-7)


def test_bnb_infeasible_problem():
    """No element of the set is feasible → status infeasible, no incumbent."""
    prob = sampled_problem(1)
    # x_0 >= 5 contradicts the box |x_0| <= 3
    A = sp.vstack([prob.A, sp.csr_matrix(np.eye(prob.n)[:1])])
    bad = MIQP(prob.P, prob.q, A, np.append(prob.l, 5.0), np.append(prob.u, np.inf), prob.sets, prob.const)
    res = solve_sos1(bad)
    assert res.status == "infeasible" and res.x is None


def test_branch_point_rule():
    """(6.53)–(6.54): the split keeps {p_i ≤ Σ a_i p_i} on the left and both children non-empty."""
    ref = np.array([0.0, 0.2, 0.5, 0.9, 1.0])
    a = np.array([0.0, 0.5, 0.0, 0.5, 0.0])  # p̄ = 0.55
    assert sos1_branch_point(a, ref, 0, 4) == 2
    a = np.array([0.0, 0.0, 0.0, 1e-9, 1.0 - 1e-9])  # numerically at the top
    k = sos1_branch_point(a, ref, 0, 4)
    assert 0 <= k <= 3


def test_heavy_penalty_picks_largest_feasible_level():
    """A single tightened row x ≥ 1 + z with x ≤ 3 and heavy Q_p: the largest z ≤ 2 is chosen, in ≤ 2 branchings."""
    Z = np.array([0.0, 0.5, 1.0, 1.5, 2.0, 2.5, 3.0, 100.0])
    Pk = erf(Z / math.sqrt(2.0))
    Pk[-1] = 1.0
    n = 1 + Z.size
    P = sp.csc_matrix(([1.0], ([0], [0])), shape=(n, n))
    q = np.concatenate([[0.0], -1e4 * Pk])
    row = np.concatenate([[-1.0], Z])  # -x + Z·a <= -1
    A = sp.csr_matrix(np.vstack([row, np.eye(n)[0]]))
    prob = MIQP(P, q, A, np.array([-np.inf, -3.0]), np.array([-1.0, 3.0]), [SOS1Set(np.arange(1, n), Pk)], 1e4)
    res = solve_sos1(prob)
    assert res.selection == [4]
    assert res.branchings <= 2

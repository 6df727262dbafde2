"""Warm-started QP workspace, coupling rows and the linearised distance (3.19)."""

import numpy as np
import pytest
import scipy.sparse as sp

from waterborne.control.fleet.warm_qp import OSQP_SETTINGS, WarmQP, coupling_rows, edge_directions, project_least_distance


def _qp(rng, n=6, m=4):
    M = rng.normal(size=(n, n))
    P = sp.csc_matrix(M @ M.T + n * np.eye(n))
    A = sp.csc_matrix(rng.normal(size=(m, n)))
    return P, rng.normal(size=n), A, -np.ones(m), np.ones(m)


def test_warm_qp_reuses_workspace_and_matches_a_fresh_solve():
    """Same pattern, new values: one OSQP setup only, and the same optimum as a cold solve."""
    rng = np.random.default_rng(1)
    w = WarmQP()
    P, q, A, l, u = _qp(rng)
    w.load(P, q, A, l, u)
    w.solve()
    P2 = P.copy()
    P2.data = P2.data * 1.5
    q2 = rng.normal(size=q.size)
    w.load(P2, q2, A, l, u)
    warm = w.solve()
    cold = WarmQP()
    cold.load(P2, q2, A, l, u)
    ref = cold.solve()
    assert w.setups == 1
    assert warm.ok and np.allclose(warm.x, ref.x, atol=1e-3)


def test_coupling_rows_keep_their_pattern_when_a_direction_component_is_zero():
    """Explicit zeros are kept, so a due-east direction gives the same sparsity as a diagonal one."""
    sel = sp.csr_matrix(np.kron(np.eye(3), np.array([[1.0, 0, 0], [0, 1.0, 0]])))
    east = coupling_rows(np.tile([1.0, 0.0], (3, 1)), sel, sel).tocsc()
    diag = coupling_rows(np.tile([0.6, 0.8], (3, 1)), sel, sel).tocsc()
    assert east.nnz == diag.nnz
    assert np.array_equal(east.indices, diag.indices) and np.array_equal(east.indptr, diag.indptr)


def test_coupling_rows_evaluate_c_dot_position_difference():
    """Row i of the block is C(i)·(r_p(i) − r_q(i)) for the selected positions."""
    rng = np.random.default_rng(2)
    Np, n = 4, 9
    Sp = sp.csr_matrix(rng.normal(size=(2 * Np, n)))
    Sq = sp.csr_matrix(rng.normal(size=(2 * Np, n)))
    C = rng.normal(size=(Np, 2))
    zp, zq = rng.normal(size=n), rng.normal(size=n)
    rows = coupling_rows(C, Sp, Sq)
    expect = np.einsum("ij,ij->i", C, (Sp @ zp - Sq @ zq).reshape(-1, 2))
    assert rows @ np.concatenate([zp, zq]) == pytest.approx(expect)


@pytest.mark.parametrize("bias", [0.0, 0.7])
def test_linearised_constraint_is_a_conservative_inner_approximation(bias):
    """C·(r_p − r_q) ≥ D_s implies ‖r_p − r_q‖ ≥ D_s for every unit C, plain or turned."""
    rng = np.random.default_rng(3)
    rp0 = np.cumsum(rng.normal(size=(20, 2)), axis=0) * 20
    rq0 = rp0 + rng.normal(size=(20, 2)) * 150
    d0, C = edge_directions(rp0, rq0, 100.0, bias)
    assert np.allclose(np.hypot(C[:, 0], C[:, 1]), 1.0)
    rp = rp0 + rng.normal(size=(20, 2)) * 30
    rq = rq0 + rng.normal(size=(20, 2)) * 30
    lin = np.einsum("ij,ij->i", C, rp - rq)
    assert np.all(lin <= np.hypot(*(rp - rq).T) + 1e-9)


def test_plain_direction_is_the_gradient_of_the_distance():
    """(3.19): C = ∂d/∂r_p at the seed, d⁰ the seed distance (no turn)."""
    rp0 = np.array([[3.0, 4.0], [0.0, 10.0]])
    rq0 = np.zeros((2, 2))
    d0, C = edge_directions(rp0, rq0)
    assert d0 == pytest.approx([5.0, 10.0])
    assert C == pytest.approx(np.array([[0.6, 0.8], [0.0, 1.0]]))


def test_turned_direction_keeps_the_seed_feasible_without_reach():
    """With reach 0 the turn never exceeds arccos(D_s/d⁰): a seed at ≥ D_s still meets C·Δr ≥ D_s."""
    t = np.linspace(0, 1, 20)[:, None]
    rp0 = np.hstack([300 * t, 0 * t])  # head-on closing pair
    rq0 = np.hstack([700 - 300 * t, 0 * t])
    d0, C = edge_directions(rp0, rq0, 100.0, 0.7, reach_m=0.0)
    assert np.all(np.einsum("ij,ij->i", C, rp0 - rq0) >= 100.0 - 1e-9)
    plain = edge_directions(rp0, rq0)[1]
    assert np.max(np.abs(plain[:, 0] * C[:, 1] - plain[:, 1] * C[:, 0])) > 0.1  # and it does turn


def _osqp_projection(v, G, h):
    w = WarmQP({**OSQP_SETTINGS, "eps_abs": 1e-10, "eps_rel": 1e-10, "max_iter": 200000, "polishing": True})
    n = v.size
    w.load(sp.identity(n, format="csc"), -v, sp.csc_matrix(G), h, np.full(h.size, np.inf))
    return w.solve().x


@pytest.mark.parametrize("seed", [0, 1, 2, 3])
def test_least_distance_projection_matches_a_tight_qp_solve(seed):
    """(5.11) by the Lawson–Hanson least-distance reduction: the nearest point of {G x ≥ h}."""
    rng = np.random.default_rng(seed)
    n, m = 12, 18
    G = rng.normal(size=(m, n))
    x_in = rng.normal(size=n)
    h = G @ x_in - rng.uniform(0.0, 1.0, m)  # x_in is feasible: the set is not empty
    v = x_in + 3.0 * rng.normal(size=n)
    x = project_least_distance(v, G, h, active_tol=0.5)
    assert x is not None and np.all(G @ x >= h - 1e-8)
    assert x == pytest.approx(_osqp_projection(v, G, h), abs=1e-5)


def test_least_distance_projection_keeps_feasible_points_and_flags_empty_sets():
    """A point inside stays where it is; x ≥ 1 and x ≤ −1 together have no projection."""
    G = np.array([[1.0], [-1.0]])
    assert project_least_distance(np.array([0.5]), G, np.array([0.0, -1.0])) == pytest.approx([0.5])
    assert project_least_distance(np.array([0.0]), G, np.array([1.0, 1.0])) is None

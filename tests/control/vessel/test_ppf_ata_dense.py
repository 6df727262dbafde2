"""The condensed PPF-ATA QP and its dual active-set solver (control/vessel/ppf_ata_active_set.py)."""

import numpy as np
import osqp
import pytest
import scipy.sparse as sp

from ppf_ata_samples import exact_vessel, sample_problem
from waterborne.control.vessel.ppf_ata_active_set import (
    CUTOFF,
    INFEASIBLE,
    OPTIMAL,
    CondensedStep,
    WarmStart,
    dual_active_set,
)


@pytest.fixture(scope="module")
def ves():
    return exact_vessel("ch4_exp1", horizon=8)


def test_condensed_map_satisfies_the_equality_rows(ves):
    """z = Z_m w + z_m meets dynamics (3.18), lower level (4.7) and the selected frame's error rows (4.20)."""
    rng = np.random.default_rng(0)
    for kind in ("switch", "obstacle"):
        prob = sample_problem(ves, rng, kind)
        lay = ves.layout_obs
        cs = CondensedStep(lay, prob)
        for m in (0, 3, ves.Np):
            l, u = lay.bounds(cs.l0, cs.u0, m, {})
            dat = cs._switch_data(m, l, u)
            w = rng.normal(0.0, 0.3, cs.n)
            z = dat["Z"] @ w + dat["zc"]
            data, *_ = lay.assemble(prob)
            Az = lay.a_matrix(data) @ z
            eq = np.flatnonzero((l == u) & np.isfinite(l))
            assert eq.size == 6 * ves.Np + 2 * ves.Np + 3 * ves.Np
            np.testing.assert_allclose(Az[eq], l[eq], atol=1e-9)
            # the inequality rows are C w + c0 (before normalisation)
            np.testing.assert_allclose(Az[lay.r_tau :], (cs.C * cs._nrm[:, None]) @ w + cs._c0, atol=1e-9)


def _osqp(lay, prob, m, faces):
    """(status, cost) of the sparse QP by tightly set OSQP; status 1 solved, 3 primal infeasible."""
    data, q, l0, u0, _p, const = lay.assemble(prob)
    l, u = lay.bounds(l0, u0, m, faces)
    if np.any(l > u):  # contradictory bounds (a switch the trust region excludes)
        return 3, None
    s = osqp.OSQP()
    s.setup(lay.P, q, lay.a_matrix(data), l, u, verbose=False, eps_abs=1e-10, eps_rel=1e-10, polishing=True,
            max_iter=200000, eps_prim_inf=1e-7)
    r = s.solve(raise_error=False)
    return r.info.status_val, r.info.obj_val + const


def test_costs_equal_the_sparse_qp_solved_by_osqp(ves):
    """For sampled steps and binary choices the dense optimum is feasible for the sparse QP and has its cost
    (rel 1e-7) wherever OSQP solves it; where OSQP proves infeasibility the dense method does too."""
    rng = np.random.default_rng(1)
    lay = ves.layout_obs
    compared = infeasible = 0
    for trial in range(12):
        prob = sample_problem(ves, rng, "obstacle" if trial % 2 else "switch")
        cs = CondensedStep(lay, prob)
        data, _q, l0, u0, _p, _c = lay.assemble(prob)
        A = lay.a_matrix(data)
        choices = [(ves.Np, {}), (2, {})]
        if trial % 2:
            i = int(rng.integers(0, ves.Np))
            choices += [(ves.Np, {(0, i): int(f)}) for f in range(4)]
        for m, faces in choices:
            status, cost, z, _ = cs.solve(m, faces)
            ref_status, ref = _osqp(lay, prob, m, faces)
            if ref_status == 3:
                assert status == INFEASIBLE
                infeasible += 1
                continue
            assert status == OPTIMAL
            l, u = lay.bounds(l0, u0, m, faces)
            Az = A @ z
            assert np.all(Az >= l - 1e-8) and np.all(Az <= u + 1e-8)
            if ref_status == 1:
                assert cost == pytest.approx(ref, rel=1e-7, abs=1e-7)
                compared += 1
    assert compared >= 25 and infeasible >= 5


def _random_qp(rng, n, m):
    Mh = rng.normal(size=(n, n))
    H = Mh @ Mh.T + n * np.eye(n)
    g = rng.normal(size=n) * 5
    C = rng.normal(size=(m, n))
    C /= np.linalg.norm(C, axis=1)[:, None]
    x0 = rng.normal(size=n)  # feasible by construction: lo ≤ C x0 ≤ hi
    lo = C @ x0 - rng.uniform(0.0, 0.5, m)
    hi = C @ x0 + rng.uniform(0.0, 0.5, m)
    lo[rng.random(m) < 0.3] = -np.inf
    return H, g, C, lo, hi


def _das(Hm, g, C, lo, hi, **kw):
    L = np.linalg.cholesky(Hm)
    Linv = np.linalg.inv(L)
    x_free = -np.linalg.solve(Hm, g)
    return dual_active_set(Linv, x_free, C, C @ Linv.T, lo, hi, **kw), x_free


def test_dual_active_set_matches_osqp_on_random_qps():
    """Goldfarb–Idnani optimum = a tightly solved OSQP optimum on random strictly convex QPs with two-sided rows."""
    rng = np.random.default_rng(2)
    for _ in range(20):
        H, g, C, lo, hi = _random_qp(rng, 12, 30)
        res, _ = _das(H, g, C, lo, hi)
        s = osqp.OSQP()
        s.setup(sp.csc_matrix(np.triu(H)), g, sp.csc_matrix(C), lo, hi, verbose=False, eps_abs=1e-11, eps_rel=1e-11,
                polishing=True, max_iter=100000)
        r = s.solve(raise_error=False)
        if r.info.status_val not in (1, 2):
            assert res.status == INFEASIBLE
            continue
        assert res.status == OPTIMAL
        f = 0.5 * res.x @ H @ res.x + g @ res.x
        assert f == pytest.approx(r.info.obj_val, rel=1e-8, abs=1e-8)
        assert np.all(C @ res.x >= lo - 1e-8) and np.all(C @ res.x <= hi + 1e-8)


def test_infeasibility_and_cutoff_are_detected():
    """Contradictory rows give "infeasible"; a cutoff below the optimum gives "cutoff", one above it the optimum."""
    rng = np.random.default_rng(3)
    H, g, C, lo, hi = _random_qp(rng, 6, 8)
    C2 = np.vstack([C, C[0]])
    lo2 = np.append(lo, hi[0] + 0.5)  # C_0 x ≤ hi_0 and C_0 x ≥ hi_0 + 0.5
    hi2 = np.append(hi, np.inf)
    res, _ = _das(H, g, C2, lo2, hi2)
    assert res.status == INFEASIBLE
    res, x_free = _das(H, g, C, lo, hi)
    assert res.status == OPTIMAL
    d = res.x - x_free
    gap = 0.5 * d @ H @ d  # optimum above the unconstrained minimum
    assert gap > 1e-6
    assert _das(H, g, C, lo, hi, H=H, cutoff=0.9 * gap)[0].status == CUTOFF
    above = _das(H, g, C, lo, hi, H=H, cutoff=1.1 * gap)[0]
    assert above.status == OPTIMAL and np.allclose(above.x, res.x, atol=1e-9)


def test_resuming_a_parent_state_gives_the_cold_optimum(ves):
    """A child node (one more face row) resumed from its parent's active set has the cold-start optimum."""
    rng = np.random.default_rng(4)
    prob = sample_problem(ves, rng, "obstacle")
    cs = CondensedStep(ves.layout_obs, prob)
    st0, c0, z0, warm = cs.solve(ves.Np, {})
    assert st0 == OPTIMAL and isinstance(warm, WarmStart)
    checked = 0
    for i in range(ves.Np):
        for f in range(4):
            st_w, c_w, _, _ = cs.solve(ves.Np, {(0, i): f}, warm)
            st_c, c_c, _, _ = cs.solve(ves.Np, {(0, i): f})
            assert st_w == st_c
            if st_c == OPTIMAL:
                assert c_w == pytest.approx(c_c, rel=1e-9)
                assert c_w >= c0 - 1e-9  # a child's cost bounds its parent's from above
                checked += 1
    assert checked >= 10


def test_single_threaded_blas_sets_and_restores_the_thread_count():
    """Inside (nested too) every loaded OpenBLAS runs one thread; afterwards its previous count is back."""
    from waterborne.control.vessel.ppf_ata_active_set import _BlasThreads, single_threaded_blas

    funcs = _BlasThreads._find()
    if not funcs:
        pytest.skip("no OpenBLAS with a thread-count API loaded")
    before = [g() for g, _ in funcs]
    with single_threaded_blas():
        with single_threaded_blas():
            assert [g() for g, _ in funcs] == [1] * len(funcs)
        assert [g() for g, _ in funcs] == [1] * len(funcs)
    assert [g() for g, _ in funcs] == before

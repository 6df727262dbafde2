"""The traffic rows of the PPF-ATA QP (3.19): their matrices, and the dense and sparse solvers agreeing on them."""

import numpy as np
import osqp
import pytest
from traffic_fixtures import scenario

from waterborne.control.vessel.ppf_ata import PPFATAController
from waterborne.control.vessel.ppf_ata_active_set import OPTIMAL, CondensedStep
from waterborne.guidance.colregs import TrafficObservation


@pytest.fixture(scope="module")
def step():
    """One step of own-ship at 1.3 m/s eastbound with a vessel 500 m ahead on the reciprocal course (head-on)."""
    scn = scenario([{"id": "T1", "kind": "constant", "position": [500.0, 0.0], "course_deg": 270.0, "speed_mps": 1.5, "length_m": 80.0}])
    ctrl = PPFATAController()
    ctrl.reset(scn, ["A1"])
    ves = ctrl.vessels["A1"]
    x = np.array([0.0, 0.0, 0.0, 1.3, 0.0, 0.0])
    obs = [TrafficObservation("T1", np.array([500.0, 0.0]), np.array([-1.5, 0.0]), 80.0, 16.0, t_s=0.0)]
    ctrl.observe_traffic(0.0, obs)
    ctrl.tracker.update(0.0, "A1", x, np.array([1.3, 0.0]), obs[0])
    ves.traffic_obs = obs
    ves.advance_frame(x)
    ves.s_l, ves.v_l = 0.0, 1.3
    s_ref = ves.planner.plan(0, 0.0, 1.3).s_ref
    u_seed = np.tile([ves.layout.su[0] * 0.0, 0.0, 0.0], (ves.Np, 1))
    prob, _seed = ves.step_problem(x, s_ref, u_seed)
    return scn, ves, prob


def test_one_row_per_stage_with_the_linearised_normal(step):
    """The block r_trf holds C(i) on Δx(i+1)'s position entries and (rhs − C·r⁰)/L as its lower bound."""
    scn, ves, prob = step
    lay = ves.layout
    assert lay.n_traffic == 1 and len(prob.traffic) == 1
    C, rhs = prob.traffic[0]
    data, q, l, u, _p, _c = lay.assemble(prob)
    A = lay.a_matrix(data).tocsr()
    for i in range(ves.Np):
        r = lay.r_trf + i
        row = A[r].toarray().ravel()
        assert row[lay.dx(i, 0)] == pytest.approx(C[i, 0]) and row[lay.dx(i, 1)] == pytest.approx(C[i, 1])
        assert np.count_nonzero(row) <= 2
        assert l[r] == pytest.approx((rhs[i] - C[i] @ prob.seed_x[i + 1, :2]) / lay.L)
        assert u[r] == np.inf
    np.testing.assert_allclose(np.linalg.norm(C, axis=1), 1.0)
    # the domain grows with the look-ahead: D(i) = D + g i T_s
    D = rhs - np.einsum("ij,ij->i", C, np.array([[500.0 - 1.5 * ves.ts * k, 0.0] for k in range(1, ves.Np + 1)]))
    dom = scn.traffic.colregs.domain(scn.vessel_type.length_m, 80.0)
    np.testing.assert_allclose(D, dom + scn.traffic.colregs.uncertainty_growth_mps * ves.ts * np.arange(1, ves.Np + 1))


def test_give_way_turns_the_normal_counter_clockwise(step):
    """Head-on, give-way: the normals are turned counter-clockwise from the line of centres (a pass to starboard)."""
    _scn, ves, prob = step
    C, _rhs = prob.traffic[0]
    radial = np.array([-1.0, 0.0])  # own-ship west of the traffic
    cross = radial[0] * C[:, 1] - radial[1] * C[:, 0]  # > 0: C is radial turned counter-clockwise
    assert np.all(cross >= -1e-12) and np.any(cross > 1e-3)
    assert np.all(C[:, 1] <= 1e-12)  # (−1, 0) turned CCW points south: own-ship's starboard side


def test_dense_and_sparse_solvers_agree_and_keep_the_domain(step):
    """The exact active-set solution equals OSQP's on the QP with traffic rows, and its plan keeps C·(r − r_q) ≥ D."""
    _scn, ves, prob = step
    lay = ves.layout
    m = ves.Np
    cs = CondensedStep(lay, prob)
    status, cost, z, _act = cs.solve(m, {})
    assert status == OPTIMAL
    data, q, l0, u0, _p, const = lay.assemble(prob)
    l, u = lay.bounds(l0, u0, m, {})
    s = osqp.OSQP()
    s.setup(lay.P, q, lay.a_matrix(data), l, u, verbose=False, eps_abs=1e-10, eps_rel=1e-10, polishing=True, max_iter=200000)
    r = s.solve(raise_error=False)
    assert r.info.status_val == 1
    assert cost == pytest.approx(r.info.obj_val + const, rel=1e-6)
    C, rhs = prob.traffic[0]
    pos = lay.states(z, prob.seed_x)[:, :2]
    assert np.all(np.einsum("ij,ij->i", C, pos) >= rhs - 1e-6)
    # without the rows the plan would run into the domain: the rows are what keeps it
    free = type(prob)(**{**prob.__dict__, "traffic": []})
    st2, _c2, z2, _ = CondensedStep(lay, free).solve(m, {})
    pos2 = lay.states(z2, prob.seed_x)[:, :2]
    assert st2 == OPTIMAL and np.any(np.einsum("ij,ij->i", C, pos2) < rhs - 1.0)

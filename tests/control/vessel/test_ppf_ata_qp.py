"""The vessel-local PPF-ATA QP (4.27)–(4.29) with fixed binaries."""

import numpy as np
import pytest
import scipy.sparse as sp

from ppf_ata_samples import exact_vessel, sample_problem
from waterborne.control.vessel.ppf_ata import corner_margin
from waterborne.control.vessel.ppf_ata_qp import build_local_qp


@pytest.fixture(scope="module")
def ves():
    return exact_vessel("ch4_exp1", horizon=8)


def _consistent_z(ves, prob, rng):
    """A z that satisfies the equality rows: random Δu, a_l; Δx by (3.18); s_l, v_l by (4.7); e by (4.20) in frame j."""
    lay = ves.layout
    Np = lay.Np
    du = rng.normal(0, 0.3, (Np, 3)) * lay.su  # full scale
    dx = np.zeros((Np + 1, 6))
    for i in range(Np):
        dx[i + 1] = prob.A[i] @ dx[i] + prob.B[i] @ du[i]
    a = rng.normal(0, 0.01, Np)
    s, v = prob.s_l0, prob.v_l0
    sl, vl = np.zeros(Np), np.zeros(Np)
    for i in range(Np):
        s, v = s + lay.ts * lay.scale.factor("time") * v + 0.5 * (lay.ts * lay.scale.factor("time")) ** 2 * a[i], v + lay.ts * lay.scale.factor("time") * a[i]
        sl[i], vl[i] = s, v
    pose = prob.seed_x[1:, :3] + dx[1:, :3]
    G, h = prob.frame_a
    e = pose @ G.T + h
    e[:, 0] -= sl
    z = np.zeros(lay.nz)
    z[lay.o_du : lay.o_dx] = (du / lay.su).ravel()
    z[lay.o_dx : lay.o_sl] = (dx[1:] / lay.sx).ravel()
    z[lay.o_sl : lay.o_vl] = sl / lay.L
    z[lay.o_vl : lay.o_al] = vl / lay.V
    z[lay.o_al : lay.o_e] = a
    z[lay.o_e : lay.o_sg] = (e / np.array([lay.L, lay.L, 1.0])).ravel()
    return z, du, dx, sl, e


def test_equality_rows_hold_for_the_linear_model(ves):
    """Dynamics (3.18), lower level (4.7) and error rows (4.20) are exactly the QP's equality rows."""
    rng = np.random.default_rng(0)
    prob = sample_problem(ves, rng, "switch")
    qp = build_local_qp(ves.layout, prob)
    z, *_ = _consistent_z(ves, prob, rng)
    Az = qp.A @ z
    eq = np.flatnonzero(qp.l == qp.u)
    assert eq.size >= 6 * ves.Np + 2 * ves.Np + 3 * ves.Np
    np.testing.assert_allclose(Az[eq], qp.l[eq], atol=1e-7)


def test_cost_is_equation_4_28(ves):
    """½zᵀPz + qᵀz + const equals Σ ‖e‖²_w4 + ‖Δu‖²_w5 + ‖ν‖²_{w6 M/2} + w7 (s_l − s^r)² (model units)."""
    rng = np.random.default_rng(1)
    prob = sample_problem(ves, rng, "switch")
    lay = ves.layout
    qp = build_local_qp(lay, prob)
    z, du, dx, sl, e = _consistent_z(ves, prob, rng)
    Pf = (qp.P + qp.P.T - sp.diags(qp.P.diagonal())).tocsr()
    J_qp = 0.5 * z @ (Pf @ z) + qp.q @ z + qp.constant
    w = lay.weights
    em = e / np.array([lay.L, lay.L, 1.0])
    dum = du / lay.su
    nu = (prob.seed_x[1:, 3:] + dx[1:, 3:]) / lay.sx[3:]
    J = (np.sum(em**2 * np.array(w.w4)) + np.sum(dum**2 * np.array(w.w5))
         + sum(0.5 * n @ (np.diag(w.w6) @ lay.M) @ n for n in nu) + w.w7 * np.sum((sl - prob.s_ref) ** 2) / lay.L**2)
    assert J_qp == pytest.approx(J, rel=1e-9)


def test_position_selector_gives_predicted_positions(ves):
    """pos_sel @ z + pos_off = r⁰(i) + Δr(i), full-scale metres, stacked [x1, y1, x2, y2, …]."""
    rng = np.random.default_rng(2)
    prob = sample_problem(ves, rng, "obstacle")
    qp = build_local_qp(ves.layout, prob)
    z, du, dx, *_ = _consistent_z(ves, prob, rng)
    r = qp.pos_sel @ z + qp.pos_off
    np.testing.assert_allclose(r.reshape(-1, 2), prob.seed_x[1:, :2] + dx[1:, :2], atol=1e-6)
    np.testing.assert_allclose(qp.inputs(z, prob.seed_u), prob.seed_u + du, rtol=1e-12)


def test_binaries_move_bounds_only(ves):
    """Every switch index and face choice shares one A (values and pattern): no refactorisation per binary."""
    rng = np.random.default_rng(3)
    prob = sample_problem(ves, rng, "switch")
    lay = ves.layout_obs
    qa = build_local_qp(lay, prob, switch_index=ves.Np)
    qb = build_local_qp(lay, prob, switch_index=2, faces={(0, 3): 2, (0, 4): 1})
    assert (qa.A != qb.A).nnz == 0
    assert np.any(qa.l != qb.l) or np.any(qa.u != qb.u)
    assert qb.switch_index == 2 and qb.faces == {(0, 3): 2, (0, 4): 1}


def test_corner_margin_value():
    """d_s = u_max T_s / (2√2) = 4.95 m for the ch. 4 limits at full scale."""
    assert corner_margin(1.6733, 8.3666) == pytest.approx(1.6733 * 8.3666 / (2 * np.sqrt(2)))
    assert corner_margin(1.6733, 8.3666) == pytest.approx(4.95, abs=0.01)

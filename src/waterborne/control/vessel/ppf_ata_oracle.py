"""Exact MIQP oracle for one PPF-ATA step (SCIP via pyscipopt): a test and benchmark tool.

It states (4.27)–(4.29) with every binary of the thesis as a SCIP variable and big-M
rows, from the same :class:`~waterborne.control.vessel.ppf_ata_qp.QPLayout` values the
controller's structured search uses:

* switching (4.21)–(4.22): b_p(i) = 1 ⇔ x_pj(i) ≤ l_j, with b_p(i+1) ≤ b_p(i) (a switch is
  one event per horizon); the error rows of frame j hold where b_p = 1, those of frame
  j+1 where b_p = 0; when a switch is planned (b_p(Np) = 0) the along-track trust region
  |t_j·Δr(i)| ≤ R_tr holds;
* obstacles (4.29g)–(4.29k): per slot and stage four face binaries c_f with Σ_f c_f ≥ 1
  (the thesis's Σ b_obs ≤ 3 with b_obs = 1 − c) and A_f r ≥ b_f − M(1 − c_f);
* the outside-excursion rows of :mod:`~waterborne.control.vessel.ppf_ata_qp` hold for the stages of
  their frame (b_p = 1 for frame j, b_p = 0 for frame j+1) inside the window.

Not used in the control loop (DESIGN.md: SCIP is an oracle, about 40 ms and more per QP).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from waterborne.control.vessel.ppf_ata_qp import QPLayout, StepProblem

BIG_M = 100.0  # model-scale metres (7 km full scale): far above any error or position in a horizon


@dataclass
class OracleResult:
    """SCIP's answer: ``cost`` is (4.28) evaluated exactly at SCIP's z (its epigraph value can sit above it)."""

    status: str
    cost: float
    z: np.ndarray | None
    switch_index: int | None
    faces: dict[tuple[int, int], int]
    scip_objective: float = float("nan")


def solve_miqp(layout: QPLayout, prob: StepProblem, time_limit_s: float = 120.0) -> OracleResult:
    """Solve the step's MIQP to optimality with SCIP; the cost includes the constant of (4.28).

    The model is stated in steps (SCIP sees variables and rows in this order): the rows
    without binaries (:func:`_rows_without_binaries`), switching (:func:`_switching_rows`),
    outside excursions (:func:`_outside_rows`), obstacles (:func:`_obstacle_rows`) and
    the objective's epigraph (:func:`_epigraph_objective`); :func:`_oracle_result` reads
    the answer.
    """
    from pyscipopt import Model, quicksum

    lay = layout
    data, q, l, u, _pose0, const = lay.assemble(prob)
    A = lay.a_matrix(data).tocsr()
    mdl = Model("ppf_ata_step")
    mdl.hideOutput()
    mdl.setParam("limits/time", time_limit_s)
    # optimality gap 1e-8 (relative): tighter than the 1e-6 the tests compare at
    mdl.setParam("limits/gap", 1e-8)
    mdl.setParam("numerics/feastol", 1e-8)
    z = [mdl.addVar(lb=None, ub=None, name=f"z{k}") for k in range(lay.nz)]

    def row_expr(r: int):
        lo, hi = A.indptr[r], A.indptr[r + 1]
        return quicksum(A.data[k] * z[A.indices[k]] for k in range(lo, hi))

    _rows_without_binaries(mdl, lay, row_expr, l, u)
    bp = _switching_rows(mdl, lay, prob, row_expr)
    _outside_rows(mdl, lay, bp, row_expr)
    cvars = _obstacle_rows(mdl, lay, row_expr)
    _epigraph_objective(mdl, lay, z, q)
    mdl.optimize()
    return _oracle_result(mdl, lay, prob, z, bp, cvars, q, const)


def _rows_without_binaries(mdl, lay: QPLayout, row_expr, l: np.ndarray, u: np.ndarray) -> None:
    """l <= A z <= u for every row that no binary switches: dynamics (3.18), lower level
    (4.7), the τ, ν and v_l boxes (4.29e)-(4.29f)."""
    binary_rows = set(range(lay.r_ea, lay.r_tau)) | set(range(lay.r_sw, lay.nrows))
    for r in range(lay.nrows):
        if r in binary_rows:
            continue
        e = row_expr(r)
        if np.isfinite(l[r]) and np.isfinite(u[r]) and l[r] == u[r]:
            mdl.addCons(e == float(l[r]))
        else:
            if np.isfinite(l[r]):
                mdl.addCons(e >= float(l[r]))
            if np.isfinite(u[r]):
                mdl.addCons(e <= float(u[r]))


def _switching_rows(mdl, lay: QPLayout, prob: StepProblem, row_expr) -> list:
    """Switching (4.21)-(4.22) with binaries b_p(i) (1: stage i in frame j), b_p(i+1) <= b_p(i):
    the error rows (4.20) of frame j hold where b_p = 1 and those of frame j+1 where b_p = 0
    (big-M), x_pj(i) <= l_j where b_p = 1 and >= where 0, and when a switch is planned
    (b_p(Np) = 0) the trust region |t_j·Δr(i)| <= R_tr. On the last segment b_p = 1. Returns b_p."""
    Np = lay.Np
    has_b = prob.frame_b is not None
    bp = [mdl.addVar(vtype="B", name=f"bp{i}") for i in range(Np)]
    for i in range(Np - 1):
        mdl.addCons(bp[i + 1] <= bp[i])
    ra, rb = lay.err_rhs
    sw = lay.sw_rhs
    for i in range(Np):
        if not has_b:
            mdl.addCons(bp[i] == 1)
        for c in range(3):
            ea = row_expr(lay.r_ea + 3 * i + c)
            mdl.addCons(ea - float(ra[3 * i + c]) <= BIG_M * (1 - bp[i]))
            mdl.addCons(ea - float(ra[3 * i + c]) >= -BIG_M * (1 - bp[i]))
            if has_b:
                eb = row_expr(lay.r_eb + 3 * i + c)
                mdl.addCons(eb - float(rb[3 * i + c]) <= BIG_M * bp[i])
                mdl.addCons(eb - float(rb[3 * i + c]) >= -BIG_M * bp[i])
        s_row = row_expr(lay.r_sw + i)
        if has_b:
            mdl.addCons(s_row - float(sw[i]) <= BIG_M * (1 - bp[i]))
            mdl.addCons(s_row - float(sw[i]) >= -BIG_M * bp[i])
            R = lay.trust_radius
            mdl.addCons(s_row <= R + BIG_M * bp[Np - 1])
            mdl.addCons(s_row >= -R - BIG_M * bp[Np - 1])
    return bp


def _outside_rows(mdl, lay: QPLayout, bp: list, row_expr) -> None:
    """Outside excursions past a switch, o·r(i) + c <= σ inside the window: frame j rows
    where b_p = 1, frame j+1 rows where b_p = 0 (big-M otherwise)."""
    for f in range(2):
        rhs, window = lay.ov_rhs[f], lay.ov_window[f]
        if rhs is None:
            continue
        for i in np.flatnonzero(window):
            slack = BIG_M * ((1 - bp[i]) if f == 0 else bp[i])
            mdl.addCons(row_expr(lay.r_ov[f] + int(i)) <= float(rhs[i]) + slack)


def _obstacle_rows(mdl, lay: QPLayout, row_expr) -> dict[tuple[int, int, int], object]:
    """Obstacles (4.29g)-(4.29k): per slot and stage four face binaries c_f, Σ_f c_f >= 1,
    a_f·r(i) >= b_f - M (1 - c_f). Returns the binaries by (slot, stage, face)."""
    from pyscipopt import quicksum

    Np = lay.Np
    cvars: dict[tuple[int, int, int], object] = {}
    for s in range(lay.n_slots):
        rhs = lay.obs_rhs[s]
        for i in range(Np):
            cs = []
            for f in range(4):
                cv = mdl.addVar(vtype="B", name=f"c{s}_{i}_{f}")
                cvars[(s, i, f)] = cv
                cs.append(cv)
                mdl.addCons(row_expr(lay.r_obs + (4 * s + f) * Np + i) >= float(rhs[i, f]) - BIG_M * (1 - cv))
            mdl.addCons(quicksum(cs) >= 1)
    return cvars


def _epigraph_objective(mdl, lay: QPLayout, z: list, q: np.ndarray) -> None:
    """The objective ½ zᵀPz + qᵀz of (4.28) as an epigraph variable t >= ½ zᵀPz + qᵀz, min t."""
    from pyscipopt import quicksum

    P = lay.P.tocoo()
    tobj = mdl.addVar(lb=None, ub=None, name="obj")
    quad = quicksum((0.5 if i == j else 1.0) * v * z[i] * z[j] for i, j, v in zip(P.row, P.col, P.data))
    mdl.addCons(quad + quicksum(float(q[k]) * z[k] for k in range(lay.nz) if q[k] != 0.0) <= tobj)
    mdl.setObjective(tobj, "minimize")


def _oracle_result(mdl, lay: QPLayout, prob: StepProblem, z: list, bp: list, cvars: dict, q: np.ndarray,
                   const: float) -> OracleResult:
    """SCIP's best solution: z, the switch index m = Σ b_p (Np without a next frame), per slot
    and stage the selected face with the largest margin, and (4.28) evaluated exactly at z."""
    Np = lay.Np
    status = mdl.getStatus()
    if mdl.getNSols() == 0:
        return OracleResult(status, float("nan"), None, None, {})
    sol = mdl.getBestSol()
    zv = np.array([sol[v] for v in z])
    bpv = [round(sol[b]) for b in bp]
    m = int(sum(bpv)) if prob.frame_b is not None else Np
    # per stage the selected face with the largest margin (any selected one holds)
    faces: dict[tuple[int, int], int] = {}
    r = zv[lay.o_dx : lay.o_sl].reshape(Np, 6)[:, :2] * lay.L + prob.seed_x[1:, :2]
    for s in range(lay.n_slots):
        Ah, bh = prob.obstacles[s]
        for i in range(Np):
            sel = [f for f in range(4) if round(sol[cvars[(s, i, f)]]) == 1]
            inside = np.all(Ah @ r[i] < bh)
            if sel and (inside or len(sel) < 4):
                faces[(s, i)] = max(sel, key=lambda f: Ah[f] @ r[i] - bh[f])
    Pf = lay.P + lay.P.T - __import__("scipy.sparse", fromlist=["diags"]).diags(lay.P.diagonal())
    at_z = float(0.5 * zv @ (Pf @ zv) + q @ zv + const)
    return OracleResult(status, at_z, zv, m, faces, float(mdl.getObjVal()) + const)

"""Condensed PPF-ATA QP and an exact dual active-set solver for its binary search.

The QP of one step with fixed binaries, (4.27)–(4.29) in the OSQP form of
:mod:`waterborne.control.vessel.ppf_ata_qp`, has the decision vector z = (Δu, Δx, s_l, v_l, a_l, e, σ).
Its equality rows determine everything but w = (Δu, a_l, σ):

* dynamics (3.18) with Δx(0) = 0 and the lower level (4.7) from x_s,l(k) give
  (Δx, s_l, v_l) as an affine function of w (a square, invertible block: one row per state);
* the error rows (4.20) of the frame the switch selects (4.22) give e (coefficient 1 on e).

So z = Z_m w + z_m (Z_m depends on the switch index m through the error rows only), and the
step's problem for one binary choice is the dense strictly convex QP

    min ½ wᵀ H_m w + g_mᵀ w + c_m   s.t.  lo ≤ C w ≤ hi,
    H_m = Z_mᵀ P Z_m,  g_m = Z_mᵀ (P z_m + q),  c_m = ½ z_mᵀ P z_m + qᵀ z_m + const,

with C the τ, ν, v_l, switch/trust-region, outside-excursion and obstacle-face rows of A
mapped through Z (those rows do not involve e, so C is the same for every m). w has
4 N_p + 1 entries (81 for N_p = 20). H_m is positive definite when w5, w7 and w_o are
positive (Δu and σ are penalised directly; s_l = S a_l + … with S invertible).

A binary choice changes only ``lo``/``hi`` (and the switch index H_m), so the branch and
bound of :mod:`waterborne.control.vessel.ppf_ata` solves each node with the dual active-set method
of Goldfarb & Idnani (1983): it starts from a dual-feasible pair (the unconstrained minimiser,
or the parent node's active set: a child only adds a face row, so the parent's optimum stays
dual feasible) and adds violated constraints one at a time, dropping those whose multipliers
would turn negative. It is exact (the active set's KKT system is solved to machine
precision) and detects primal infeasibility exactly (a violated constraint that no step can
satisfy). A child node costs a few active-set iterations instead of a cold OSQP solve.
"""

from __future__ import annotations

import threading
from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp
from scipy.linalg import LinAlgError, cho_factor, cho_solve, solve_triangular
from scipy.linalg.lapack import dpotrf, dpotrs, dtrtrs

from waterborne.control.vessel.ppf_ata_qp import QPLayout, StepProblem

OPTIMAL, INFEASIBLE, FAILED, CUTOFF = "optimal", "infeasible", "failed", "cutoff"


@dataclass
class DASResult:
    """Result of :func:`dual_active_set`: status, primal w, active constraint ids and multipliers."""

    status: str
    x: np.ndarray | None
    active: list[int]
    lam: np.ndarray
    iterations: int
    #: (x, active, λ, R, Ñ rows, b rows) at the optimum: a start for a problem with the same
    #: H and C and more (or the same) constraints, e.g. a child node (``state=`` argument)
    state: tuple | None = None


def dual_active_set(
    Linv: np.ndarray,
    x_free: np.ndarray,
    C: np.ndarray,
    CL: np.ndarray,
    lo: np.ndarray,
    hi: np.ndarray,
    warm: list[int] | None = None,
    tol: float = 1e-9,
    max_iter: int = 600,
    H: np.ndarray | None = None,
    cutoff: float = np.inf,
    state: tuple | None = None,
) -> DASResult:
    """Goldfarb–Idnani dual active-set method for min ½xᵀHx + gᵀx s.t. lo ≤ Cx ≤ hi.

    ``Linv`` = L⁻¹ for the Cholesky factor H = LLᵀ, ``x_free`` = −H⁻¹g, ``CL`` = C L⁻ᵀ
    (row k is L⁻¹c_k). Rows of C should be normalised (``tol`` is then a distance).
    Constraint id 2k is ``C_k x ≥ lo_k``, 2k+1 is ``−C_k x ≥ −hi_k``.

    With Ñ = L⁻¹N for the active normals N and ñ = L⁻¹n_p for the constraint p being added,
    the primal step is z = L⁻ᵀ(I − Ñ(ÑᵀÑ)⁻¹Ñᵀ)ñ and the multipliers move by
    r = (ÑᵀÑ)⁻¹Ñᵀñ (Goldfarb & Idnani 1983, with J₁R = Ñ); ÑᵀÑ is kept as a Cholesky factor,
    extended by one row when a constraint is added (:func:`_das_add`) and refactorised when
    one is dropped (:func:`_das_drop`). Each outer iteration adds the most violated
    constraint (:func:`_das_most_violated`); the start is :func:`_das_start`.

    ``warm``: ids to start from (any list is a valid start); ``state``: the
    ``DASResult.state`` of a problem with the same H and C whose active constraints keep
    their bounds here (a parent node: a child adds a face row), taken as it is.

    ``cutoff`` (with ``H``): the objective ½(x − x_free)ᵀH(x − x_free) above the
    unconstrained minimum only grows along the iterations (each is the optimum of a
    relaxation with more constraints), so once it reaches ``cutoff`` the problem's optimum
    does too and the method stops with status "cutoff" (branch-and-bound pruning; a
    primal-infeasible problem's objective grows without bound, so it is usually cut off early).
    """
    n = x_free.shape[0]
    check = H is not None and np.isfinite(cutoff)
    LinvT = Linv.T
    x, a, Nt, b_act, Mg, Rb, lamb, ids = _das_start(LinvT, x_free, C, CL, lo, hi, warm, state, n)
    it = 0
    if check:
        d = x - x_free
        fval = 0.5 * float(d @ (H @ d))  # objective above the unconstrained minimum
        if fval >= cutoff:
            return _das_result(CUTOFF, x, a, ids, lamb, Rb, Nt, b_act, it)
    while it < max_iter:
        got = _das_most_violated(C, CL, x, lo, hi, ids, a, tol)
        if got is None:
            return _das_result(OPTIMAL, x, a, ids, lamb, Rb, Nt, b_act, it, True)
        p, b_p, nt, n_p = got
        nn = float(nt @ nt)
        lam_p = 0.0
        while True:
            it += 1
            if it > max_iter:
                return _das_result(FAILED, x, a, ids, lamb, Rb, Nt, b_act, it)
            if a:
                v = Nt[:a] @ nt
                R = Rb[:a, :a]
                rho, _ = dtrtrs(R, v, lower=0, trans=1)
                r, _ = dtrtrs(R, rho, lower=0)
                zt = nt - r @ Nt[:a]
                zn = float(zt @ zt)
            else:
                zt, zn, v, rho, r = nt, nn, None, None, None
            # full step t2 (p becomes active), partial step t1 (an active multiplier reaches 0)
            slack = float(n_p @ x - b_p)
            t2 = -slack / zn if (zn > 1e-12 * nn and a < n) else np.inf
            t1, k_drop = np.inf, -1
            if a:
                pos = np.flatnonzero(r > 1e-12)
                if pos.size:
                    ratios = np.maximum(lamb[pos], 0.0) / r[pos]
                    j = int(ratios.argmin())
                    t1, k_drop = float(ratios[j]), int(pos[j])
            if t1 == np.inf and t2 == np.inf:
                return _das_result(INFEASIBLE, x, a, ids, lamb, Rb, Nt, b_act, it)
            if t2 <= t1:
                x = x + t2 * (LinvT @ zt)
                a = _das_add(a, t2, r, rho, v, zn, nn, lam_p, nt, b_p, p, Nt, b_act, Mg, Rb, lamb, ids)
                if check:
                    # Goldfarb–Idnani: f grows by t zᵀn_p (t/2 + u_p) along a primal step
                    fval += t2 * zn * (0.5 * t2 + lam_p)
                    if fval >= cutoff:
                        return _das_result(CUTOFF, x, a, ids, lamb, Rb, Nt, b_act, it)
                break
            if t2 != np.inf:
                x = x + t1 * (LinvT @ zt)
                if check:
                    fval += t1 * zn * (0.5 * t1 + lam_p)
                    if fval >= cutoff:
                        return _das_result(CUTOFF, x, a, ids, lamb, Rb, Nt, b_act, it)
            lamb[:a] -= t1 * r
            lam_p += t1
            a, ok = _das_drop(k_drop, a, Nt, b_act, Mg, Rb, lamb, ids)
            if not ok:
                return _das_result(FAILED, x, a, ids, lamb, Rb, Nt, b_act, it)
    return _das_result(FAILED, x, a, ids, lamb, Rb, Nt, b_act, it)


def _das_start(LinvT, x_free, C, CL, lo, hi, warm, state, n):
    """The starting S-pair of :func:`dual_active_set` (Goldfarb–Idnani) in fixed-size storage.

    From ``state`` as it is; otherwise the equality-constrained minimiser on the ``warm``
    ids (those with a finite bound, at most n), dropping every id with a negative
    multiplier and re-solving until the start is dual feasible (an empty set if the Gram
    matrix is singular). Returns (x, a, Ñ rows, bounds, ÑᵀÑ, R, λ, ids) with a active: working
    storage of fixed size (at most n independent active constraints) whose leading rows or
    a×a blocks hold the rows ñ of the active normals, their bounds, the Gram matrix ÑᵀÑ
    (= RᵀR) and its upper Cholesky factor R, the multipliers and the ids.
    """
    Nt = np.zeros((n, n))  # rows: ñ of the active constraints
    b_act = np.zeros(n)
    if state is not None:
        x, act, lam, Rf = state[0].copy(), list(state[1]), state[2].copy(), state[3]
        a = len(act)
        Nt[:a] = state[4]
        b_act[:a] = state[5]
    else:
        ids = np.array(list(dict.fromkeys(warm or [])), dtype=np.int64)
        if ids.size:
            kk = ids >> 1
            bb = np.where(ids & 1 == 0, lo[kk], -hi[kk])
            ids = ids[np.isfinite(bb)][:n]
        act = [int(c) for c in ids]
        x, lam, Rf = x_free.copy(), np.zeros(0), np.zeros((0, 0))
        while act:
            ids = np.array(act, dtype=np.int64)
            kk = ids >> 1
            sg = 1.0 - 2.0 * (ids & 1)
            a = ids.size
            Nt[:a] = sg[:, None] * CL[kk]
            b_act[:a] = np.where(sg > 0, lo[kk], -hi[kk])
            Mg = Nt[:a] @ Nt[:a].T
            Rf, info = dpotrf(Mg, lower=0, clean=1)
            dR = np.abs(np.diag(Rf))
            if info != 0 or dR.min() <= 1e-7 * max(1.0, float(dR.max())):
                act = []
                break
            lam, _ = dpotrs(Rf, b_act[:a] - sg * (C[kk] @ x_free), lower=0)
            if lam.min() >= 0.0:
                x = x_free + LinvT @ (Nt[:a].T @ lam)
                break
            act = [c for c, lv in zip(act, lam) if lv >= 0.0]  # drop every negative one, re-solve
        if not act:
            x, lam, Rf = x_free.copy(), np.zeros(0), np.zeros((0, 0))
    a = len(act)
    Mg = np.zeros((n, n))
    Mg[:a, :a] = Nt[:a] @ Nt[:a].T
    Rb = np.zeros((n, n), order="F")
    Rb[:a, :a] = Rf
    lamb = np.zeros(n)
    lamb[:a] = lam
    ids = np.zeros(n, dtype=np.int64)
    ids[:a] = act
    return x, a, Nt, b_act, Mg, Rb, lamb, ids


def _das_result(status, x, a, ids, lamb, Rb, Nt, b_act, it, with_state=False) -> DASResult:
    """The :class:`DASResult` of the first ``a`` active constraints (with the state to resume from)."""
    act_l = [int(c) for c in ids[:a]]
    lam_a = lamb[:a].copy()
    st = (x, tuple(act_l), lam_a, Rb[:a, :a].copy(order="F"), Nt[:a].copy(), b_act[:a].copy()) if with_state else None
    return DASResult(status, x if status == OPTIMAL else None, act_l, lam_a, it, st)


def _das_most_violated(C, CL, x, lo, hi, ids, a, tol):
    """The most violated inactive bound at x, lo_k − C_k x or C_k x − hi_k (the lower side on
    a tie), as (id p, signed bound b_p, ñ_p = ±L⁻¹c_k, n_p = ±c_k); None when every inactive
    constraint holds to within ``tol`` (x is optimal)."""
    Cx = C @ x
    s_lo = Cx - lo
    s_hi = hi - Cx
    if a:
        ka = ids[:a] >> 1
        lo_side = (ids[:a] & 1) == 0
        s_lo[ka[lo_side]] = np.inf
        s_hi[ka[~lo_side]] = np.inf
    j_lo = int(s_lo.argmin())
    j_hi = int(s_hi.argmin())
    v_lo, v_hi = s_lo[j_lo], s_hi[j_hi]
    if not min(v_lo, v_hi) < -tol:
        return None
    if v_lo <= v_hi:
        return 2 * j_lo, lo[j_lo], CL[j_lo], C[j_lo]
    return 2 * j_hi + 1, -hi[j_hi], -CL[j_hi], -C[j_hi]


def _das_add(a, t, r, rho, v, zn, nn, lam_p, nt, b_p, p, Nt, b_act, Mg, Rb, lamb, ids) -> int:
    """Full step: constraint p joins the active set. The multipliers move by −t r, p's becomes
    u_p + t, and the Cholesky factor of ÑᵀÑ grows by the new row, [[R, ρ], [0, √zn]]
    (ρ = R⁻ᵀÑᵀñ, zn = ‖z̃‖²). Returns the new number of active constraints."""
    if a:
        lamb[:a] -= t * r
        Rb[:a, a] = rho
        Mg[:a, a] = v
        Mg[a, :a] = v
    Rb[a, a] = np.sqrt(zn)
    Rb[a, :a] = 0.0
    Mg[a, a] = nn
    lamb[a] = lam_p + t
    Nt[a] = nt
    b_act[a] = b_p
    ids[a] = p
    return a + 1


def _das_drop(k, a, Nt, b_act, Mg, Rb, lamb, ids) -> tuple[int, bool]:
    """Partial step: active constraint k (its multiplier reached zero) leaves; the working
    storage shifts up and the Gram block is refactorised. Returns (new count, factorised)."""
    lamb[k : a - 1] = lamb[k + 1 : a]
    ids[k : a - 1] = ids[k + 1 : a]
    Nt[k : a - 1] = Nt[k + 1 : a]
    b_act[k : a - 1] = b_act[k + 1 : a]
    Mg[k : a - 1, :a] = Mg[k + 1 : a, :a]
    Mg[:a, k : a - 1] = Mg[:a, k + 1 : a]
    a -= 1
    if a:
        Rf, info = dpotrf(Mg[:a, :a], lower=0, clean=1)
        if info != 0:
            return a, False
        Rb[:a, :a] = Rf
    return a, True


@dataclass
class WarmStart:
    """A solved binary choice as a start for the next one (see :meth:`CondensedStep.solve`)."""

    prob: StepProblem
    m: int
    state: tuple

    @property
    def active(self) -> list[int]:
        return list(self.state[1])


def shift_active(layout: QPLayout, ids: list[int]) -> list[int]:
    """Constraint ids of one step moved one stage earlier for the next step (receding horizon).

    Rows from ``r_tau`` on are stage blocks: τ and ν (3 rows per stage), v_l, switch, the two
    outside-excursion blocks and every obstacle face (1 row per stage); a stage-0 row is dropped.
    """
    Np = layout.Np
    out = []
    for cid in ids:
        k, side = cid >> 1, cid & 1
        per = 3 if k < 6 * Np else 1
        base = (k // (3 * Np)) * 3 * Np if k < 6 * Np else 6 * Np + ((k - 6 * Np) // Np) * Np
        if k - base >= per:
            out.append(2 * (k - per) + side)
    return out


_PFULL: dict[int, tuple[QPLayout, sp.csr_matrix]] = {}


def _full_hessian(layout: QPLayout) -> sp.csr_matrix:
    """The symmetric P of a layout (its ``P`` holds the upper triangle), cached per layout."""
    got = _PFULL.get(id(layout))
    if got is None or got[0] is not layout:
        Pu = layout.P
        got = (layout, (Pu + Pu.T - sp.diags(Pu.diagonal())).tocsr())
        _PFULL[id(layout)] = got
    return got[1]


class CondensedStep:
    """One step's QP condensed onto w = (Δu, a_l, σ); every binary choice solved exactly.

    Built from the layout's assembled values (``layout.assemble(prob)``) and the same
    scaled Jacobians, so the problem is the one OSQP solves in
    :class:`waterborne.control.vessel.ppf_ata.QPSolver` (``tests/control/vessel/test_ppf_ata_dense.py`` checks
    that z = Z w + z_c satisfies the layout's equality rows and that the costs agree); the
    cost returned is (4.28) including the constant, in model-scale units.

    Condensing, all in model units, stage i = 0 … N_p − 1 for Δx(i+1), s_l(i+1), v_l(i+1):

    * Δx(i+1) = A(i)Δx(i) + B(i)Δu(i), Δx(0) = 0 (3.18): Δx = Γ Δu, Γ block lower triangular;
    * s_l(i+1) = s₀ + (i+1)T_s v₀ + Σ_{k≤i} (½ + i − k) T_s² a_l(k),
      v_l(i+1) = v₀ + T_s Σ_{k≤i} a_l(k) (4.7);
    * e(i+1) = G_f pose⁰ + h_f + G_f Δpose(i+1) − [s_l(i+1), 0, 0] in the frame f the switch
      index selects (4.20), (4.22).
    """

    def __init__(self, layout: QPLayout, prob: StepProblem, assembled: tuple | None = None) -> None:
        lay = self.layout = layout
        self.prob = prob
        _data, q, l0, u0, _pose0, const = assembled if assembled is not None else lay.assemble(prob)
        self.l0, self.u0, self.q, self.const = l0, u0, q, const
        Np, nz = lay.Np, lay.nz
        nu_ = 3 * Np
        n = self.n = 4 * Np + 1
        isg = n - 1  # σ
        Am, Bm = lay.scaled_jacobians(prob.A, prob.B)
        G = np.zeros((Np, 6, nu_))
        for i in range(Np):
            if i:
                G[i, :, : 3 * i] = Am[i] @ G[i - 1, :, : 3 * i]
            G[i, :, 3 * i : 3 * i + 3] = Bm[i]
        ts = lay.ts
        ii, kk = np.meshgrid(np.arange(Np), np.arange(Np), indexing="ij")
        low = kk <= ii
        S = np.where(low, (0.5 + ii - kk) * ts * ts, 0.0)
        V = np.where(low, ts, 0.0)
        s0, v0 = prob.s_l0 / lay.L, prob.v_l0 / lay.V
        Z = np.zeros((nz, n))
        zc = np.zeros(nz)
        Z[lay.o_du : lay.o_dx, :nu_] = np.eye(nu_)
        Z[lay.o_dx : lay.o_sl, :nu_] = G.reshape(6 * Np, nu_)
        Z[lay.o_sl : lay.o_vl, nu_:isg] = S
        Z[lay.o_vl : lay.o_al, nu_:isg] = V
        Z[lay.o_al : lay.o_e, nu_:isg] = np.eye(Np)
        Z[lay.o_sg, isg] = 1.0
        zc[lay.o_sl : lay.o_vl] = s0 + (np.arange(Np) + 1) * ts * v0
        zc[lay.o_vl : lay.o_al] = v0
        # error rows of each frame: Ze w + ze (the rhs G pose⁰ + h comes from assemble)
        Gx, Gy, Gp = G[:, 0, :], G[:, 1, :], G[:, 2, :]
        self._frames = []
        for fr, rhs in zip((prob.frame_a, prob.frame_b), lay.err_rhs):
            if fr is None:
                self._frames.append(None)
                continue
            Gf = fr[0]
            Ze = np.zeros((Np, 3, n))
            Ze[:, 0, :nu_] = Gf[0, 0] * Gx + Gf[0, 1] * Gy
            Ze[:, 0, nu_:isg] = -S
            Ze[:, 1, :nu_] = Gf[1, 0] * Gx + Gf[1, 1] * Gy
            Ze[:, 2, :nu_] = Gp
            ze = rhs.reshape(Np, 3).copy()
            ze[:, 0] -= zc[lay.o_sl : lay.o_vl]
            self._frames.append((Ze.reshape(3 * Np, n), ze.ravel()))
        self.Z, self.zc = Z, zc
        # inequality rows r_tau…: τ (Δu), ν (Δν), v_l, switch/trust region (t·Δr),
        # outside excursions (o·Δr − σ, frames j and j+1), faces (A_f Δr)
        t = prob.switch_row[0]
        rows = [np.eye(nu_, n), np.zeros((3 * Np, n)), np.zeros((Np, n)), np.zeros((Np, n))]
        rows[1][:, :nu_] = G[:, 3:6, :].reshape(3 * Np, nu_)
        rows[2][:, nu_:isg] = V
        rows[3][:, :nu_] = t[0] * Gx + t[1] * Gy
        for od in prob.outside:
            blk = np.zeros((Np, n))
            if od is not None:
                blk[:, :nu_] = od[0][0] * Gx + od[0][1] * Gy
            blk[:, isg] = -1.0
            rows.append(blk)
        c0 = np.zeros(10 * Np + 4 * lay.n_slots * Np + lay.n_traffic * Np)
        c0[6 * Np : 7 * Np] = v0
        for Ah, _bh in prob.obstacles[: lay.n_slots]:
            for f in range(4):
                blk = np.zeros((Np, n))
                blk[:, :nu_] = Ah[f, 0] * Gx + Ah[f, 1] * Gy
                rows.append(blk)
        # traffic rows C(i)·Δr(i) (3.19), one per stage and slot; an unused slot is a zero row (free)
        trf = list(prob.traffic[: lay.n_traffic])
        for s in range(lay.n_traffic):
            blk = np.zeros((Np, n))
            if s < len(trf):
                Ct = np.asarray(trf[s][0], float)
                blk[:, :nu_] = Ct[:, 0:1] * Gx + Ct[:, 1:2] * Gy
            rows.append(blk)
        C = np.vstack(rows)
        nrm = np.linalg.norm(C, axis=1)
        nrm[nrm == 0.0] = 1.0
        self.C = C / nrm[:, None]
        self._c0, self._nrm = c0, nrm
        self.Pfull = _full_hessian(lay)
        self._per_m: dict[int, dict] = {}
        self.last_iter = 0

    # ------------------------------------------------------------------ per switch index
    def _switch_data(self, m: int, l: np.ndarray, u: np.ndarray) -> dict | None:
        """H_m, g_m, c_m, its Cholesky factor and x_free = −H_m⁻¹g_m for switch index m (cached)."""
        if m in self._per_m:
            return self._per_m[m]
        lay = self.layout
        Np = lay.Np
        Z = self.Z.copy()
        zc = self.zc.copy()
        e0 = lay.o_e
        fa, fb = self._frames
        stage_a = np.repeat(np.arange(Np) < (m if fb is not None else Np), 3)
        e1 = e0 + 3 * Np
        Z[e0:e1] = np.where(stage_a[:, None], fa[0], fb[0] if fb is not None else 0.0)
        zc[e0:e1] = np.where(stage_a, fa[1], fb[1] if fb is not None else 0.0)
        PZ = self.Pfull @ Z
        H = Z.T @ PZ
        H = 0.5 * (H + H.T)
        Pzc = self.Pfull @ zc
        g = Z.T @ (Pzc + self.q)
        cm = float(0.5 * zc @ Pzc + self.q @ zc + self.const)
        try:
            cf = cho_factor(H, lower=True)
        except LinAlgError:
            got = None
        else:
            x_free = -cho_solve(cf, g)
            got = {"L": np.tril(cf[0]), "x_free": x_free, "g": g, "H": H, "cm": cm, "Z": Z, "zc": zc}
        self._per_m[m] = got
        return got

    def solve(
        self, m: int, faces: dict[tuple[int, int], int], warm: "WarmStart | list[int] | None" = None,
        cutoff: float = np.inf,
    ) -> tuple[str, float, np.ndarray | None, "WarmStart | None"]:
        """(status, cost (4.28), z, warm start) for switch index m and the given faces.

        ``warm``: a :class:`WarmStart` of the same step and switch index whose active
        constraints keep their bounds (the parent node) is resumed as it is; any other (or a
        list of constraint ids) only seeds the active set.

        status "cutoff": the optimum is proven ≥ ``cutoff`` (or the problem is infeasible);
        "failed": the dense method could not be used (H not positive definite, iteration
        limit) and the caller falls back to OSQP.
        """
        lay = self.layout
        l, u = lay.bounds(self.l0, self.u0, m, faces)
        dat = self._switch_data(m, l, u)
        self.last_iter = 0
        if dat is None:
            return FAILED, np.nan, None, []
        r0 = lay.r_tau
        lo = (l[r0:] - self._c0) / self._nrm
        hi = (u[r0:] - self._c0) / self._nrm
        if np.any(lo > hi + 1e-12):
            return INFEASIBLE, np.inf, None, []
        x_free, g, H, cm = dat["x_free"], dat["g"], dat["H"], dat["cm"]
        f_free = float(0.5 * x_free @ g + cm)  # ½x_fᵀHx_f + gᵀx_f + c_m: a lower bound
        if f_free >= cutoff:
            return CUTOFF, np.inf, None, None
        Cx = self.C @ x_free
        if np.all(Cx >= lo - 1e-9) and np.all(Cx <= hi + 1e-9):
            # the unconstrained minimiser is feasible: optimal
            w = x_free
            state = (x_free, (), np.zeros(0), np.zeros((0, 0)), np.zeros((0, self.n)), np.zeros(0))
        else:
            if "Linv" not in dat:
                dat["Linv"] = solve_triangular(dat["L"], np.eye(self.n), lower=True)
                dat["CL"] = self.C @ dat["Linv"].T
            # only rows with a finite bound take part (free face rows are most of C)
            fin = np.flatnonzero(np.isfinite(lo) | np.isfinite(hi))
            g2l = np.full(lo.shape[0], -1, dtype=np.int64)
            g2l[fin] = np.arange(fin.size)
            lo_f, hi_f = lo[fin], hi[fin]

            def to_local(ids) -> np.ndarray:
                ids = np.asarray(ids, dtype=np.int64)
                if ids.size == 0:
                    return ids
                k = g2l[ids >> 1]
                keep = k >= 0
                loc = 2 * k[keep] + (ids[keep] & 1)
                b = np.where(loc & 1 == 0, lo_f[loc >> 1], -hi_f[loc >> 1])
                return loc[np.isfinite(b)]

            resume, ids = None, None
            if isinstance(warm, WarmStart):
                ids_g = np.asarray(warm.state[1], dtype=np.int64)
                loc = to_local(ids_g)
                if warm.prob is self.prob and warm.m == m and loc.size == ids_g.size:
                    st = warm.state
                    resume = (st[0], tuple(int(c) for c in loc), st[2], st[3], st[4], st[5])
                else:
                    ids = [int(c) for c in loc]
            elif warm is not None:
                ids = [int(c) for c in to_local(list(warm))]
            res = dual_active_set(dat["Linv"], x_free, self.C[fin], dat["CL"][fin], lo_f, hi_f, ids, H=H,
                                  cutoff=cutoff - f_free, state=resume)
            self.last_iter = res.iterations
            if res.status != OPTIMAL:
                return res.status, np.inf, None, None
            w, st = res.x, res.state
            la = np.asarray(st[1], dtype=np.int64)
            glob = tuple(int(c) for c in (2 * fin[la >> 1] + (la & 1))) if la.size else ()
            state = (st[0], glob, st[2], st[3], st[4], st[5])
        cost = float(0.5 * w @ (H @ w) + g @ w + cm)
        z = dat["Z"] @ w + dat["zc"]
        return OPTIMAL, cost, z, WarmStart(self.prob, m, state)


class _BlasThreads:
    """Set the OpenBLAS thread count of every loaded OpenBLAS for a block, then restore it.

    The dense algebra here works on 80-column matrices: OpenBLAS would start threads for
    each product above a few thousand entries, which on a shared 2-core machine is
    measured 3x slower than one thread. Linux only (libraries found in /proc/self/maps);
    elsewhere, or without OpenBLAS, this does nothing.
    """

    _funcs: list | None = None

    @classmethod
    def _find(cls) -> list:
        if cls._funcs is not None:
            return cls._funcs
        found = []
        try:
            import ctypes

            with open("/proc/self/maps") as fh:
                paths = sorted({ln.split()[-1] for ln in fh if "openblas" in ln.lower() and ln.split()[-1].startswith("/")})
            for path in paths:
                lib = ctypes.CDLL(path)
                for pre in ("scipy_openblas_", "openblas_"):
                    for suf in ("64_", ""):
                        set_name, get_name = f"{pre}set_num_threads{suf}", f"{pre}get_num_threads{suf}"
                        if hasattr(lib, set_name) and hasattr(lib, get_name):
                            getter = getattr(lib, get_name)
                            getter.restype = ctypes.c_int
                            setter = getattr(lib, set_name)
                            setter.argtypes = [ctypes.c_int]
                            found.append((getter, setter))
                            break
                    else:
                        continue
                    break
        except (OSError, AttributeError, ValueError):
            found = []
        cls._funcs = found
        return found

    _lock = threading.Lock()
    _depth = 0
    _saved: list[int] = []

    def __init__(self, n: int = 1) -> None:
        self.n = n

    def __enter__(self) -> "_BlasThreads":
        # re-entrant and thread safe: the first entrant saves and sets, the last one out restores
        with _BlasThreads._lock:
            if _BlasThreads._depth == 0:
                _BlasThreads._saved = []
                for getter, setter in self._find():
                    cur = int(getter())
                    _BlasThreads._saved.append(cur)
                    if cur != self.n:
                        setter(self.n)
            _BlasThreads._depth += 1
        return self

    def __exit__(self, *exc) -> None:
        with _BlasThreads._lock:
            _BlasThreads._depth -= 1
            if _BlasThreads._depth == 0:
                for (getter, setter), cur in zip(self._find(), _BlasThreads._saved):
                    if cur != self.n:
                        setter(cur)


def single_threaded_blas() -> _BlasThreads:
    """Context manager: one OpenBLAS thread inside (see :class:`_BlasThreads`)."""
    return _BlasThreads(1)

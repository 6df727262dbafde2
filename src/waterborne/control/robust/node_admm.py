"""Distributed node relaxations of the RDMPC branch & bound: ADMM of ch. 6.3 with Algorithm 6.3's rules.

At a B&B node (the SOS1 interval of the shared probability set a, :mod:`.bnb`) the
relaxed Problem 3 (6.36)–(6.43) is solved by ADMM between the vessels and the subgraph's
coordinator (the lowest-numbered vessel, as in ch. 5):

* each vessel p owns (Δū_p, â_p): its tightened local constraints (6.38)–(6.40) with its own
  copy â_p of a, the simplex Σâ_p = 1 and 0 ≤ â_p ≤ ub (the node);
* the coordinator owns (r̂_p for every p, a): the tightened coupling rows (6.41)
  C(i)·(r̂_p(i) − r̂_q(i)) − (b_p(i) + b_q(i)) Z·a ≥ D_s and the node's simplex;
* consensus (6.42)–(6.43): â_p = a, r̄_p = r̂_p, relaxed by the augmented Lagrangian (6.44).

Step 1 (6.45): vessel p minimises J_p + Q_p/n_v (1 − P·â_p) + λ_pᵀ(r_p − r̂_p) + μ_pᵀ(â_p − a)
+ ρ/2‖r_p − r̂_p‖² + ρ_a/2‖â_p − a‖² over its own variables. Step 2 (6.46): the coordinator
projects (r_p + λ_p/ρ, â_p + μ_p/ρ_a) onto its coupling set — **one joint projection over
(r̂, a)**, where the thesis splits Step 2 into the consensus average (6.48) and the
projection (6.49) with the coupling offsets of the *local* copies â_p; with a joint
projection the offsets move with the coordinated a, so the iteration is a plain two-block
ADMM of Problem 3 and converges to its optimum (Proposition 6.1) instead of a fixed point
that ignores how a tightens the coupling. Step 3 (6.47): λ_p += ρ(r_p − r̂_p),
μ_p += ρ_a(â_p − a). Stopping (6.50)–(6.51) with ε_pri, ε_dual as printed.

Algorithm 6.3's rules at a node:

* **lower bound for pruning** (Proposition 6.2, made rigorous): the sum of the vessels'
  minima without coupling and consensus — the dual function at λ = μ = 0 — is a valid
  lower bound of the node; an infeasible local problem proves the node infeasible;
* **fractional**: if after ``j_frac`` (j'_max) iterations the copies â_p are not one and
  the same vertex, the iteration stops and the averaged â goes to the B&B for SOS1
  branching (Case 3), its bound being the lower bound above;
* **integer agreement** (line 14): once every â_p is the same vertex e_i, a is fixed to
  e_i for the remaining iterations (the node becomes {i}) and ADMM runs to (6.50)–(6.51).

A node that reaches ``j_max`` without consensus is reported as failed; the controller then
solves the subgraph with the centralized B&B (a ``recovery:`` event).
"""

from __future__ import annotations

import math
import time
from concurrent.futures import ThreadPoolExecutor

import numpy as np
import scipy.sparse as sp

from waterborne.control.robust.group import build_group_problem
from waterborne.control.robust.bnb import ConicForm, QPRelaxation, RelaxResult, solve_qp_clarabel

#: â_p counts as the vertex e_i when â_p,i ≥ 1 − AGREE_TOL
AGREE_TOL = 1e-3
#: metres per unit of a in the residuals (6.50)–(6.51), so that a and positions are summed alike
A_RESIDUAL_SCALE_M = 10.0


class _Res:
    """Outcome of one local QP: ok flag, solver status, solution."""

    __slots__ = ("ok", "status", "x")

    def __init__(self, ok: bool, status: str, x) -> None:
        self.ok, self.status, self.x = ok, status, x


class RobustADMM:
    """Settings shared by the node relaxations of a controller (and the thread pool for Step 1)."""

    def __init__(self, settings, scale, pool: ThreadPoolExecutor | None = None) -> None:
        self.settings = settings
        self.eps_abs_m = float(scale.to_full(settings.eps_abs, "length"))
        self.eps_rel = float(settings.eps_rel)
        self.pool = pool

    def relaxation(self, gp, qps) -> "ADMMRelaxation":
        return ADMMRelaxation(self, gp, qps)


class ADMMRelaxation:
    """The :class:`~waterborne.control.robust.bnb.Relaxation` of one subgraph step (module docstring)."""

    def __init__(self, admm: RobustADMM, gp, qps) -> None:
        self.admm = admm
        self.st = admm.settings
        self.gp = gp
        self.qps = qps
        self.members = list(gp.members)
        self.nv = len(self.members)
        q0 = qps[self.members[0]]
        self.grid = q0.grid
        self.nb = self.grid.size
        self.Np = q0.horizon
        self.c = self.st.Q_p / self.nv  # Q_p / n_v of (6.37)
        self.rho = float(self.st.rho0)
        self.rho_a = max(self.c, 100.0 * self.rho)
        self.sa = math.sqrt(self.rho_a)  # ã = sa·â: unit curvature of the a block
        self.iterations = 0
        self.nodes = 0
        #: Σ over iterations of the slowest vessel's Step 1 + the coordinator's Step 2 (ch. 5.5.2 timing)
        self.thesis_time_s = 0.0
        # per vessel: fixed blocks
        self.loc = {}
        for p in self.members:
            Q = qps[p]
            nz = Q.n_z
            S = sp.csc_matrix(Q.pos_sel)[:, :nz]
            Pz = sp.csc_matrix(sp.triu(sp.csc_matrix(Q.P)[:nz, :nz]))
            StS = sp.csc_matrix(sp.triu(S.T @ S))
            self.loc[p] = dict(nz=nz, S=S, ST=sp.csr_matrix(S.T), Pz=Pz, StS=StS, o=Q.pos_off.copy(), qz=Q.q[:nz].copy())
            self.loc[p]["A"] = self._local_A(p)
        self.idx = {p: k for k, p in enumerate(self.members)}
        self.ny_r = 2 * self.Np * self.nv
        self.n_c = len(gp.C) * self.Np
        self.Ac = self._coord_A()
        self.Ds = float(gp.safety_distance_m)
        self.required_m = float(gp.required_distance_m)
        # duals and copies, carried from node to node within the step
        self.lam = {p: np.zeros(2 * self.Np) for p in self.members}
        self.mu = {p: np.zeros(self.nb) for p in self.members}
        self.r_hat = {p: qps[p].pos_off.copy() for p in self.members}
        self._lb_relax: dict = {}
        self._cform = ConicForm()

    def _local_A(self, p: str) -> sp.csc_matrix:
        """Rows of vessel p over (z_p, ã_p, z̄_p): tightened rows (t_rows on z̄_p), z̄_p = Z·ã_p/sa,
        Σã = sa, 0 ≤ ã ≤ sa·ub."""
        Q = self.qps[p]
        nz, nb = Q.n_z, self.nb
        link = np.concatenate([np.zeros(nz), -self.grid.Z / self.sa, [1.0]])
        return sp.vstack(
            [
                sp.hstack([Q.Az, sp.csr_matrix((Q.Az.shape[0], nb)), sp.csr_matrix(Q.t_rows[:, None])]),
                sp.csr_matrix(link[None, :]),
                sp.hstack([sp.csr_matrix((1, nz)), sp.csr_matrix(np.ones((1, nb))), sp.csr_matrix((1, 1))]),
                sp.hstack([sp.csr_matrix((nb, nz)), sp.identity(nb, format="csr"), sp.csr_matrix((nb, 1))]),
            ],
            format="csc",
        )

    def _coord_A(self) -> sp.csc_matrix:
        """Coordinator rows over y = (r̂_1, …, r̂_nv, ã, z̄): coupling (6.41) on z̄, z̄ = Z·ã/sa,
        then Σã = sa and the box."""
        ri, ci, vi = [], [], []
        r = 0
        iz = self.ny_r + self.nb
        for (p, q), C in self.gp.C.items():
            buf = self.gp.buffers[(p, q)]
            for i in range(self.Np):
                for v, sgn in ((p, 1.0), (q, -1.0)):
                    base = 2 * self.Np * self.idx[v] + 2 * i
                    ri += [r, r]
                    ci += [base, base + 1]
                    vi += [sgn * C[i, 0], sgn * C[i, 1]]
                ri.append(r)
                ci.append(iz)
                vi.append(-buf[i])
                r += 1
        ri += [r] * (self.nb + 1)
        ci += list(range(self.ny_r, self.ny_r + self.nb)) + [iz]
        vi += list(-self.grid.Z / self.sa) + [1.0]
        r += 1
        ri += [r] * self.nb + list(range(r + 1, r + 1 + self.nb))
        ci += list(range(self.ny_r, self.ny_r + self.nb)) * 2
        vi += [1.0] * (2 * self.nb)
        return sp.csc_matrix((vi, (ri, ci)), shape=(r + 1 + self.nb, self.ny_r + self.nb + 1))

    # ----- QPs -----
    def _local_P(self, p: str) -> sp.csc_matrix:
        """Upper triangle of the Step-1 Hessian, cached per ρ."""
        L = self.loc[p]
        if L.get("P_rho") == self.rho:
            return L["P"]
        L["P_rho"] = self.rho
        L["P"] = sp.csc_matrix(sp.triu(self._local_P_full(p)))
        return L["P"]

    def _local_P_full(self, p: str) -> sp.csc_matrix:
        L = self.loc[p]
        return sp.block_diag([L["Pz"] + self.rho * L["StS"], sp.identity(self.nb, format="csc"), sp.csc_matrix((1, 1))], format="csc")

    def _local_q(self, p: str, a: np.ndarray) -> np.ndarray:
        L = self.loc[p]
        qz = L["qz"] + L["ST"] @ (self.lam[p] + self.rho * (L["o"] - self.r_hat[p]))
        qa = (-self.c * self.grid.P + self.mu[p] - self.rho_a * a) / self.sa
        return np.concatenate([qz, qa, [0.0]])

    def _local_bounds(self, p: str, ub: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        Q = self.qps[p]
        l = np.concatenate([Q.l, [0.0, self.sa], np.zeros(self.nb)])
        u = np.concatenate([Q.u, [0.0, self.sa], self.sa * ub])
        return l, u

    def _local_solve(self, p: str, a: np.ndarray, ub: np.ndarray):
        """Step 1 of vessel p, solved with Clarabel (the â block needs vertex accuracy)."""
        L = self.loc[p]
        P, q = self._local_P(p), self._local_q(p, a)
        l, u = self._local_bounds(p, ub)
        t0 = time.perf_counter()
        status, x, _ = solve_qp_clarabel(P, q, L["A"], l, u, 1e-8, L.setdefault("form", ConicForm()))
        return _Res(status == "optimal", status, x), time.perf_counter() - t0

    # ----- one node -----
    def __call__(self, ub: np.ndarray) -> RelaxResult:
        """Relax the B&B node ``ub`` (upper bounds on a) by ADMM: the lower bound first, then
        Steps 1-3 (6.45)-(6.47) until (6.50)-(6.51) and safe local plans, the fractional
        early stop after ``j_frac`` or ``j_max`` (module docstring, Algorithm 6.3)."""
        self.nodes += 1
        st = self.st
        ub = np.asarray(ub, float).copy()
        members = self.members
        got = self._lower_bound(ub)
        if isinstance(got, RelaxResult):
            return got
        lower, zlb, alb = got
        if self.nv == 1 or not self.gp.C:
            raise RuntimeError("ADMMRelaxation needs a coupled subgraph")
        allowed = np.flatnonzero(ub > 0.5)
        # a⁰: the mean of the vessels' uncoupled choices (a vertex each, typically), in the node
        a = np.mean([alb[p] for p in members], axis=0) * (ub > 0.5)
        a = a / a.sum() if a.sum() > 0 else (ub > 0.5) / allowed.size
        fixed = None
        root = math.sqrt(2 * self.nv * self.Np + self.nb) * self.admm.eps_abs_m
        z = {p: zlb[p] for p in members}
        ahat = {p: a.copy() for p in members}
        for j in range(1, st.j_max + 1):
            self.iterations += 1
            t1 = self._step1(z, ahat, a, ub)
            if isinstance(t1, RelaxResult):
                return t1
            r_pos = {p: self.qps[p].pos_sel[:, : self.loc[p]["nz"]] @ z[p] + self.loc[p]["o"] for p in members}
            # integer agreement (Algorithm 6.3, line 14): fix a to the common vertex
            if fixed is None:
                tops = {int(np.argmax(ahat[p])) for p in members}
                if len(tops) == 1 and all(ahat[p].max() >= 1 - AGREE_TOL for p in members):
                    fixed = tops.pop()
                    ub = np.zeros(self.nb)
                    ub[fixed] = 1.0
            got = self._step2(r_pos, ahat, ub)
            if isinstance(got, RelaxResult):
                return got
            new_hat, a_new, t2 = got
            r_pri, s_dual = self._step3(r_pos, ahat, new_hat, a, a_new)
            a = a_new
            self.thesis_time_s += t1 + t2
            eps_pri, eps_dual = self._tolerances(r_pos, ahat, a, root)
            local_ok = self._local_plans_safe(r_pos, a)
            if fixed is None and j >= st.j_frac:
                # Case 3 with early termination: fractional copies go to SOS1 branching
                x = self._assemble(z, a if self.st.branch_on == "coordinator" else np.mean([ahat[p] for p in members], axis=0))
                obj = self._objective(z, x[self.gp.a_slice])
                return RelaxResult("optimal", obj, x, bound=lower, info={"iterations": j, "fractional": True})
            if r_pri <= eps_pri and s_dual <= eps_dual and local_ok:
                aa = a.copy()
                if fixed is not None:
                    aa = np.zeros(self.nb)
                    aa[fixed] = 1.0
                x = self._assemble(z, aa)
                obj = self._objective(z, aa)
                return RelaxResult("optimal", obj, x, bound=max(lower, obj) if fixed is not None else lower,
                                   info={"iterations": j, "fixed": fixed})  # fmt: skip
            # (5.17)-style residual balancing of ρ (both blocks alike)
            if r_pri > 10 * s_dual:
                self._scale_rho(2.0)
            elif s_dual > 10 * r_pri:
                self._scale_rho(0.5)
        return RelaxResult("failed", math.nan, None, bound=lower, info={"reason": "j_max"})

    def _lower_bound(self, ub: np.ndarray):
        """Rigorous lower bound of the node (Proposition 6.2): the sum of the vessels' uncoupled
        local minima, the dual function at λ = μ = 0, solved exactly (Clarabel; an LP in â that
        first-order methods handle poorly). Returns (bound, z per vessel, â per vessel), or the
        node's RelaxResult when a local problem is infeasible (so is the node) or fails."""
        lower = 0.0
        zlb, alb = {}, {}
        for p in self.members:
            rel = self._lb_relax.get(p)
            if rel is None:
                lb = build_group_problem({p: self.qps[p]}, [], 0.0, self.c)
                rel = self._lb_relax[p] = (QPRelaxation(lb.miqp), lb.slices[p], lb.a_slice)
            res = rel[0](ub)
            if res.status == "infeasible":
                return RelaxResult("infeasible", math.inf, None, bound=math.inf, info={"reason": f"{p} local"})
            if res.status != "optimal":
                return RelaxResult("failed", math.nan, None, info={"reason": f"{p} local {res.info}"})
            zlb[p] = res.x[rel[1]]
            alb[p] = np.clip(res.x[rel[2]], 0.0, 1.0)
            lower += res.obj
        return lower, zlb, alb

    def _step1(self, z: dict, ahat: dict, a: np.ndarray, ub: np.ndarray):
        """Step 1 (6.45), the vessels in parallel on board: each minimises its augmented
        Lagrangian term; ``z`` and ``ahat`` are updated in place. Returns the slowest
        vessel's solve time, or the node's RelaxResult when a local QP is infeasible or fails."""
        members = self.members
        t1 = 0.0
        if self.admm.pool is not None:
            futs = {p: self.admm.pool.submit(self._local_solve, p, a, ub) for p in members}
            outs = {p: f.result() for p, f in futs.items()}
        else:
            outs = {p: self._local_solve(p, a, ub) for p in members}
        for p, (res, dt) in outs.items():
            t1 = max(t1, dt)
            if not res.ok:
                if "infeasible" in res.status:
                    return RelaxResult("infeasible", math.inf, None, bound=math.inf, info={"reason": f"{p} step 1"})
                return RelaxResult("failed", math.nan, None, info={"reason": f"{p} step 1 {res.status}"})
            nz = self.loc[p]["nz"]
            z[p] = res.x[:nz]
            ahat[p] = res.x[nz : nz + self.nb] / self.sa
        return t1

    def _step2(self, r_pos: dict, ahat: dict, ub: np.ndarray):
        """Step 2 (6.46): the coordinator's joint projection of (r_p + λ_p/ρ, â_p + μ_p/ρ_a) onto
        the coupling set (6.41) over (r̂, ã), min ½‖r̂ − v‖² + ½ Σ_p (ρ_a/ρ)‖a − w_p‖² with
        ã = sa a (curvature n_v ρ_a/(ρ sa²) on ã). Returns (r̂ per vessel, a, solve time), or
        the node's RelaxResult when the coupling set is infeasible or the solve fails."""
        members = self.members
        t2 = time.perf_counter()
        v = np.concatenate([r_pos[p] + self.lam[p] / self.rho for p in members])
        w = sum(ahat[p] + self.mu[p] / self.rho_a for p in members)
        ka = self.nv * self.rho_a / (self.rho * self.sa**2)
        Pc = sp.diags(np.r_[np.ones(self.ny_r), np.full(self.nb, ka), 0.0], format="csc")
        qc = np.r_[-v, -(self.rho_a / self.rho) * w / self.sa, 0.0]
        lc = np.r_[self._coupling_rhs(), 0.0, self.sa, np.zeros(self.nb)]
        uc = np.r_[np.full(self.n_c, np.inf), 0.0, self.sa, self.sa * ub]
        cst, cx, _ = solve_qp_clarabel(sp.csc_matrix(Pc), qc, self.Ac, lc, uc, 1e-8, self._cform)
        cres = _Res(cst == "optimal", cst, cx)
        if not cres.ok:
            if "infeasible" in cres.status:
                return RelaxResult("infeasible", math.inf, None, bound=math.inf, info={"reason": "coupling set"})
            return RelaxResult("failed", math.nan, None, info={"reason": f"coordinator {cres.status}"})
        new_hat = {p: cres.x[2 * self.Np * k : 2 * self.Np * (k + 1)] for p, k in self.idx.items()}
        a_new = np.clip(cres.x[self.ny_r : self.ny_r + self.nb] / self.sa, 0.0, 1.0)
        return new_hat, a_new, time.perf_counter() - t2

    def _step3(self, r_pos: dict, ahat: dict, new_hat: dict, a: np.ndarray, a_new: np.ndarray) -> tuple[float, float]:
        """Step 3 (6.47): λ_p += ρ(r_p − r̂_p), μ_p += ρ_a(â_p − a), and r̂ ← the projection.
        Returns the primal and dual residuals of (6.50)-(6.51), a weighted by
        :data:`A_RESIDUAL_SCALE_M` (computed before the update, against the previous r̂, a)."""
        members = self.members
        sR = A_RESIDUAL_SCALE_M
        r_pri = sum(math.hypot(np.linalg.norm(r_pos[p] - new_hat[p]), sR * np.linalg.norm(ahat[p] - a_new)) for p in members)
        s_dual = sum(
            self.rho * math.hypot(np.linalg.norm(new_hat[p] - self.r_hat[p]), sR * np.linalg.norm(a_new - a)) for p in members
        )
        for p in members:
            self.lam[p] = self.lam[p] + self.rho * (r_pos[p] - new_hat[p])
            self.mu[p] = self.mu[p] + self.rho_a * (ahat[p] - a_new)
        self.r_hat = new_hat
        return r_pri, s_dual

    def _tolerances(self, r_pos: dict, ahat: dict, a: np.ndarray, root: float) -> tuple[float, float]:
        """ε_pri and ε_dual of (6.50)-(6.51) as printed: ``root`` = √(2 n_v N_p + n_b) ε_abs plus
        ε_rel times the larger of the local and coordinated norms (primal) or the duals' norm."""
        members = self.members
        sR = A_RESIDUAL_SCALE_M
        nrm_l = sum(math.hypot(np.linalg.norm(self.lam[p]), np.linalg.norm(self.mu[p]) / self.rho_a * self.rho) for p in members)
        eps_pri = root + self.admm.eps_rel * max(
            sum(math.hypot(np.linalg.norm(r_pos[p] - self.loc[p]["o"]), sR * np.linalg.norm(ahat[p])) for p in members),
            sum(math.hypot(np.linalg.norm(self.r_hat[p] - self.loc[p]["o"]), sR * np.linalg.norm(a)) for p in members),
        )
        eps_dual = root + self.admm.eps_rel * nrm_l
        return eps_pri, eps_dual

    def _scale_rho(self, f: float) -> None:
        """ρ, ρ_a ← f·ρ, f·ρ_a (unscaled duals λ, μ carry over unchanged); rebuild the ã scaling."""
        self.rho *= f
        self.rho_a *= f
        self.sa = math.sqrt(self.rho_a)
        for p in self.members:
            self.loc[p]["A"] = self._local_A(p)
        self.Ac = self._coord_A()

    def _coupling_rhs(self) -> np.ndarray:
        out = []
        for (p, q), C in self.gp.C.items():
            out.append(np.full(self.Np, self.Ds))
        return np.concatenate(out)

    def _local_plans_safe(self, r_pos, a) -> bool:
        """The vessels apply their own plans: they must meet (3.19) at D_s (the planning margin absorbs ε)."""
        zbar = float(self.grid.Z @ a) if a.max() < 1 - AGREE_TOL else float(self.grid.Z[int(np.argmax(a))])
        for (p, q), C in self.gp.C.items():
            d = np.einsum("ij,ij->i", C, (r_pos[p] - r_pos[q]).reshape(-1, 2))
            if np.any(d < self.required_m + self.gp.buffers[(p, q)] * zbar - 1e-6):
                return False
        return True

    def _assemble(self, z: dict, a: np.ndarray) -> np.ndarray:
        x = np.zeros(self.gp.miqp.n)
        for p in self.members:
            x[self.gp.slices[p]] = z[p]
        x[self.gp.a_slice] = a
        return x

    def _objective(self, z: dict, a: np.ndarray) -> float:
        J = sum(self.qps[p].cost(np.concatenate([z[p], np.zeros(self.nb)])) for p in self.members)
        return float(J + self.st.Q_p * (1.0 - self.grid.P @ a))

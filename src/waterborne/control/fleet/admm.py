"""ADMM and fast ADMM based distributed PPF-ATA, ch. 5.3–5.4, as message-passing agents.

Each vessel p of a coupled subgraph keeps a copy r̂_p of its predicted positions (5.6) and
a dual variable λ_p. One iteration j of Algorithms 5.1/5.2:

Step 1 (every vessel, in parallel, own data only), (5.8) — fast ADMM (5.19) adds (5.18):

    z_p^{j+1} = argmin J_p(z) + λ_pᵀ (r_p(z) − r̂_p^j) + ρ/2 ‖r_p(z) − r̂_p^j‖²
                s.t. own constraints (5.3)–(5.4)
                [fast:  C_pq(i)·(r_p(i) − r̂_q^j(i)) ≥ D_s  for every neighbour q    (5.18)]

Step 2 (the coordinator), (5.9)/(5.11): the Euclidean projection of v_p = r_p^{j+1} + λ_p^j/ρ
onto the coupling set C_pq(i)·(r̂_p(i) − r̂_q(i)) ≥ D_s, (p, q) ∈ E_s (3.19). (5.11) prints
λ^{j+1}; the argument of (5.9) has λ^j, which is what is used.

Step 3 (every vessel), (5.10): λ_p^{j+1} = λ_p^j + ρ (r_p^{j+1} − r̂_p^{j+1}).

Stopping (5.13)–(5.16) on the perturbations Δr = r − r⁰ (what the thesis's residuals and
tolerances are written in), both residuals in metres:

    r^j = Σ_p ‖Δr_p^{j+1} − Δr̂_p^{j+1}‖₂ ≤ ε_pri  = √(2 n_s Np) ε_abs + ε_rel max(Σ‖Δr_p‖, Σ‖Δr̂_p‖)
    s^j = Σ_p ‖Δr̂_p^{j+1} − Δr̂_p^j‖₂    ≤ ε_dual = √(2 n_s Np) ε_abs + ε_rel Σ‖λ_p‖

(5.14) is used as printed: without the factor ρ that the dual residual carries in [12]
(Boyd et al. 2011, (3.12)), so that r and s share ε_abs in metres and the balancing rule
(5.17) — ρ doubled when r > 10 s, halved when s > 10 r — compares lengths with lengths.
The iteration stops at j_max if the criteria are not met. One criterion is added for the
safety net of issue 4: the vessels' own plans (which they apply) must meet the linearised
constraints C·(r_p − r_q) ≥ D_s at every step, D_s without the planning margin.

The vessels and the coordinator are separate objects that only exchange the messages of
:mod:`waterborne.control.fleet.messages`; :func:`run_admm` is the bus that carries them and
runs the vessels' Step 1 concurrently on a thread pool (OSQP releases the GIL).
"""

from __future__ import annotations

import math
import time
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

from waterborne.control.fleet.messages import ADMMSettings, ADMMTrace, CoordinatorBroadcast, LocalQP, LocalUpdate, SeedMessage
from waterborne.control.fleet.warm_qp import OSQP_SETTINGS, QPResult, WarmQP, WorkspaceCache, selection_layout, edge_directions, project_least_distance

#: The projection (5.11) is tiny (P = I): solve it tightly, so that the copies
#: lie in the coupling set to the millimetre.
PROJECTION_SETTINGS = {**OSQP_SETTINGS, "eps_abs": 1e-7, "eps_rel": 1e-7}

#: rows of the projection slacker than this (metres) at the point projected are left out of
#: the first active-set solve and added back only if the result violates them
_ACTIVE_TOL_M = 60.0

#: rounds of the batched active-set guess of the projection before the exact method
_GUESS_ROUNDS = 3

#: steps whose guessed active set has more rows than this go straight to the active-set method
_GUESS_MAX_ROWS = 40

#: quadratic weight (cost per m²) of the fast-ADMM slack σ beside its linear weight
_SLACK_QUAD = 1.0


_PATTERN_CACHE: dict[tuple, tuple] = {}


def _upper_csc(P: sp.spmatrix) -> sp.csc_matrix:
    """P's upper triangle as CSC with sorted indices (P itself when it already is one)."""
    if sp.issparse(P) and P.format == "csc":
        cols = np.repeat(np.arange(P.shape[1]), np.diff(P.indptr))
        same_col = np.diff(cols) == 0
        if np.all(P.indices <= cols) and np.all(np.diff(P.indices)[same_col] > 0):
            return P
    Pu = sp.csc_matrix(sp.triu(P, format="csc"))
    Pu.sort_indices()
    return Pu


def _union_pattern(P: sp.spmatrix, M: sp.csc_matrix) -> tuple:
    """CSC pattern (upper triangle) of the union of P's and M's structural non-zeros, and
    where P's and M's entries sit in it; cached on both patterns (fixed per vessel from
    step to step). Returns ((rows, cols, indptr, shape), P's upper triangle, P positions,
    M's values on the pattern)."""
    Pu = _upper_csc(P)
    key = (Pu.shape, Pu.indptr.tobytes(), Pu.indices.tobytes(), id(M))
    hit = _PATTERN_CACHE.get(key)
    if hit is None or hit[0] is not M:
        Mu = sp.csc_matrix(sp.triu(M, format="csc"))
        Mu.sort_indices()
        P1 = Pu.copy()
        P1.data = np.ones_like(P1.data)
        M1 = Mu.copy()
        M1.data = np.ones_like(M1.data)
        acc = sp.csc_matrix(P1 + M1)  # all entries ≥ 1: no structural entry is lost
        acc.sort_indices()
        n = acc.shape[0]
        cols = np.repeat(np.arange(acc.shape[1]), np.diff(acc.indptr))
        lin = cols * n + acc.indices  # column-major linear index, increasing along the CSC order
        pcols = np.repeat(np.arange(Pu.shape[1]), np.diff(Pu.indptr))
        ppos = np.searchsorted(lin, pcols * n + Pu.indices)
        mcols = np.repeat(np.arange(Mu.shape[1]), np.diff(Mu.indptr))
        Mv = np.zeros(lin.size)
        Mv[np.searchsorted(lin, mcols * n + Mu.indices)] = Mu.data
        hit = (M, ((acc.indices.copy(), cols, acc.indptr.copy(), acc.shape), ppos, Mv))
        if len(_PATTERN_CACHE) > 256:
            _PATTERN_CACHE.clear()
        _PATTERN_CACHE[key] = hit
    pattern, ppos, Mv = hit[1]
    return pattern, Pu, ppos, Mv


_STACK_CACHE: dict[tuple, tuple] = {}


def _with_neighbour_rows(A: sp.csc_matrix, sel: sp.spmatrix, C: np.ndarray) -> sp.csc_matrix:
    """[A; R₁; …; R_k] as CSC (sorted, explicit zeros kept) with R_j(i) = C_j(i)·r(i), the
    rows of (5.18) for neighbour j on the positions r = sel z (+ off), C (k, Np, 2).

    The gather from (A's data, the rows' values) to the stacked CSC data is cached on A's
    pattern, the position map and k, so a recurring stack costs one gather.
    """
    indptr_s, cols_s, step_s, cx, cy = selection_layout(sel)
    k, Np, _ = C.shape
    vals = C[:, step_s, 0] * cx + C[:, step_s, 1] * cy  # (k, entries of one block), row-major
    if not (A.format == "csc" and A.has_sorted_indices):
        A = sp.csc_matrix(A)
        A.sort_indices()
    key = (A.shape, A.indptr.tobytes(), A.indices.tobytes(), id(sel), k)
    hit = _STACK_CACHE.get(key)
    if hit is None or hit[0] is not sel:
        m, n = A.shape
        a_cols = np.repeat(np.arange(n), np.diff(A.indptr))
        blk = np.arange(k)[:, None]
        r = np.concatenate([A.indices, (m + blk * Np + step_s[None, :]).ravel()])
        c = np.concatenate([a_cols, np.broadcast_to(cols_s, (k, cols_s.size)).ravel()])
        order = np.lexsort((r, c))
        ptr = np.concatenate([[0], np.cumsum(np.bincount(c, minlength=n))])
        hit = (sel, (order, r[order], ptr, (m + k * Np, n)))
        if len(_STACK_CACHE) > 256:
            _STACK_CACHE.clear()
        _STACK_CACHE[key] = hit
    order, indices, ptr, shape = hit[1]
    out = sp.csc_matrix((np.concatenate([A.data, vals.ravel()])[order], indices, ptr), shape=shape)
    out.has_sorted_indices = True
    return out


#: public name of the row stacker: the leg planner's obstacle rows use it too
with_position_rows = _with_neighbour_rows


def _kkt_guess(
    V: np.ndarray, G: np.ndarray, slack: np.ndarray, act: np.ndarray, Ds: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Projection of k points V (k, n) onto G_i x ≥ D_s with a guessed active set ``act``
    (k, m) per point: x = v + G_Aᵀ μ with G_A G_Aᵀ μ = D_s − G_A v. Returns which guesses are
    the projection (μ ≥ 0 and every row met: the KKT conditions), the next guess (rows with
    μ < 0 out, rows x violates in) and the candidate points."""
    kmax = max(1, int(act.sum(axis=1).max()))
    order = np.argsort(~act, axis=1, kind="stable")[:, :kmax]  # guessed rows first
    valid = np.take_along_axis(act, order, axis=1)  # (k, kmax)
    GA = np.take_along_axis(G, order[:, :, None], axis=1) * valid[:, :, None]
    # (a tiny ridge keeps dependent guesses solvable; the KKT check below decides anyway)
    M = np.einsum("kam,kbm->kab", GA, GA) + np.eye(kmax)[None] * ((~valid)[:, :, None] + 1e-10)
    rhs = -np.take_along_axis(slack, order, axis=1) * valid
    try:
        mu = np.linalg.solve(M, rhs[:, :, None])[:, :, 0]
    except np.linalg.LinAlgError:  # a singular guess (dependent rows): the exact method decides
        return np.zeros(len(V), bool), act, V
    Xc = V + np.einsum("ka,kam->km", mu, GA)
    rows = np.einsum("kem,km->ke", G, Xc) - Ds
    ok = (np.min(mu, axis=1) >= -1e-12) & (np.min(rows, axis=1) >= -1e-7)
    neg = np.zeros_like(act)
    np.put_along_axis(neg, order, (mu < 0) & valid, axis=1)
    return ok, (act & ~neg) | (rows < -1e-7), Xc


@dataclass(frozen=True)
class NeighbourInfo:
    """Fast-ADMM extra message (Fig. 5.1, green): q's coordinated positions and C_pq(i)."""

    vessel: str
    C: np.ndarray  # (Np, 2), oriented from q towards p (the receiver)
    coordinated: np.ndarray  # r̂_q^{j}(i), (Np, 2)


class VesselAgent:
    """Vessel p's side of Algorithms 5.1 (ADMM) and its fast variant (5.19): Steps 1 and 3."""

    def __init__(
        self, vessel_id: str, safety_distance_m: float, fast_relax_m: float = 0.0, slack_weight: float = 0.0
    ) -> None:
        self.vessel_id = vessel_id
        self.safety_distance_m = float(safety_distance_m)
        self.local_distance_m = float(safety_distance_m) - float(fast_relax_m)
        #: fast ADMM: weight (cost per metre) of the one slack σ ≥ 0 that softens the local
        #: copies (5.18) as C·(r_p − r̂_q) + σ ≥ D_s − β; 0 keeps them hard (see ADMMSettings)
        self.slack_weight = float(slack_weight)
        self._solvers = WorkspaceCache()
        self.qp: LocalQP | None = None
        self.z: np.ndarray | None = None
        self._S_src = None  # the position map the cached sparse copies below belong to

    # -- problem of this control step --
    def begin(
        self,
        qp: LocalQP,
        rho: float,
        neighbours: list[NeighbourInfo] | None = None,
        warm_dual: np.ndarray | None = None,
    ) -> SeedMessage:
        """Take the step's local QP; r̂⁰ = r⁰ (the seed), λ⁰ = ``warm_dual`` or 0."""
        self.qp = qp
        if self._S_src is not qp.pos_sel:  # the map is fixed per vessel
            S = sp.csc_matrix(qp.pos_sel)
            self._S_src = qp.pos_sel
            self._S = S
            self._ST = sp.csr_matrix(S.T)
            self._StS = sp.csc_matrix(S.T @ S)
        S = self._S
        self._pattern, Pu, ppos, self._Mv = _union_pattern(qp.P, self._StS)
        self._Pv = np.zeros(self._Mv.size)
        self._Pv[ppos] = Pu.data
        self.lam = np.zeros(S.shape[0])
        if warm_dual is not None and warm_dual.shape == self.lam.shape:
            self.lam = warm_dual.copy()
        self.r_hat = qp.pos_off.copy()
        self.rho = float(rho)
        self.neighbours = list(neighbours or [])
        # fast ADMM: one row C_pq(i)·r_p(i) per neighbour q and step i below the own rows
        self._C_rows = bool(self.neighbours)
        self._soft = self._C_rows and self.slack_weight > 0.0
        K = len(self.neighbours) * qp.horizon
        key = (qp.n, qp.A.shape[0], K, self._soft)
        self._qp_solver = self._solvers.get(key)
        if self._C_rows:
            A = _with_neighbour_rows(qp.A, qp.pos_sel, np.stack([nb.C for nb in self.neighbours]))
        else:
            A = qp.A
        if self._soft:
            # one more column (σ, +1 on the K rows of (5.18)) and one more row (σ ≥ 0)
            m = qp.A.shape[0]
            A = sp.csc_matrix(
                (
                    np.concatenate([A.data, np.ones(K + 1)]),
                    np.concatenate([A.indices, np.arange(m, m + K + 1)]),
                    np.concatenate([A.indptr, [A.indptr[-1] + K + 1]]),
                ),
                shape=(m + K + 1, qp.n + 1),
            )
            A.has_sorted_indices = True
        self._A_full = A
        l, u = self._bounds()
        self._qp_solver.load(self._P_aug(), self._q_aug(), A, l, u, upper=True)
        self._qp_solver.warm(np.zeros(A.shape[1]))
        self.z = np.zeros(qp.n)
        return SeedMessage(self.vessel_id, qp.seed_positions.copy())

    def _P_aug(self) -> sp.csc_matrix:
        rows, _, indptr, shape = self._pattern
        vals = self._Pv + self.rho * self._Mv
        if self._soft:  # σ's diagonal entry (a small quadratic term keeps P definite in σ)
            n = shape[0]
            return sp.csc_matrix(
                (np.append(vals, _SLACK_QUAD), np.append(rows, n), np.append(indptr, indptr[-1] + 1)), shape=(n + 1, n + 1)
            )
        return sp.csc_matrix((vals, rows, indptr), shape=shape)

    def _q_aug(self) -> np.ndarray:
        # λᵀ(Sz + o − r̂) + ρ/2‖Sz + o − r̂‖²  →  linear term Sᵀ(λ + ρ(o − r̂))
        q = self.qp.q + self._ST @ (self.lam + self.rho * (self.qp.pos_off - self.r_hat))
        return np.append(q, self.slack_weight) if self._soft else q

    def _bounds(self) -> tuple[np.ndarray, np.ndarray]:
        if not self._C_rows:
            return self.qp.l, self.qp.u
        # C·(S z + o − r̂_q) ≥ D_s − β for every neighbour q and step i, all at once
        C = np.stack([nb.C for nb in self.neighbours])  # (k, Np, 2)
        Rq = np.stack([nb.coordinated for nb in self.neighbours])
        el = (self.local_distance_m + np.einsum("kij,kij->ki", C, Rq - self.qp.seed_positions[None])).ravel()
        if self._soft:
            return np.concatenate([self.qp.l, el, [0.0]]), np.concatenate([self.qp.u, np.full(el.size + 1, np.inf)])
        return np.concatenate([self.qp.l, el]), np.concatenate([self.qp.u, np.full(el.shape, np.inf)])

    # -- Step 1 --
    def local_solve(self, iteration: int) -> LocalUpdate:
        """(5.8) / (5.19) with the current r̂_p^j, λ_p^j, ρ (and neighbours for fast ADMM)."""
        t0 = time.perf_counter()
        res: QPResult = self._qp_solver.solve()
        if res.ok:
            self.z = res.x[: self.qp.n]
            self.slack_m = float(res.x[-1]) if self._soft else 0.0
        pos = self.qp.positions(self.z)
        dt = time.perf_counter() - t0
        return LocalUpdate(
            vessel=self.vessel_id,
            iteration=iteration,
            positions=pos,
            dual=self.lam.reshape(-1, 2).copy(),
            solve_time_s=dt,
            status=res.status,
        )

    def shifted_dual(self) -> np.ndarray:
        """λ of the last iteration shifted one prediction step, like the seed (3.11)–(3.12)."""
        lam = self.lam.reshape(-1, 2)
        return np.vstack([lam[1:], lam[-1:]]).ravel()

    def local_cost(self) -> float:
        """J_p(z_p) of the latest local solution (without the augmented terms)."""
        return self.qp.cost(self.z)

    # -- Step 3 and the next iteration's data --
    def receive(self, msg: CoordinatorBroadcast) -> float:
        """(5.10) with ρ^j, then load r̂^{j+1}, ρ^{j+1}, neighbours for the next Step 1."""
        t0 = time.perf_counter()
        r = self.qp.pos_sel @ self.z + self.qp.pos_off
        r_hat = msg.coordinated[self.vessel_id].ravel()
        self.lam = self.lam + msg.rho_used * (r - r_hat)
        self.r_hat = r_hat.copy()
        rho_changed = msg.rho != self.rho
        self.rho = msg.rho
        if not msg.stop:
            nbs = msg.neighbours.get(self.vessel_id)
            if nbs is not None and self._C_rows:
                self.neighbours = nbs
            l, u = self._bounds()
            if rho_changed:  # new P values on the same pattern: an in-place update
                self._qp_solver.load(self._P_aug(), self._q_aug(), self._A_full, l, u, upper=True)
            elif self._C_rows:
                self._qp_solver.update_vectors(q=self._q_aug(), l=l)
            else:
                self._qp_solver.update_vectors(q=self._q_aug())
        return time.perf_counter() - t0

    def solve_alone(self, qp: LocalQP) -> tuple[np.ndarray | None, QPResult]:
        """A singleton subgraph: the plain local problem, no coupling."""
        key = ("alone", qp.n, qp.A.shape[0])
        s = self._solvers.get(key)
        s.load(qp.P, qp.q, qp.A, qp.l, qp.u)
        s.warm(np.zeros(qp.n))
        res = s.solve()
        return (res.x if res.ok else None), res


class Coordinator:
    """The coordinator of a subgraph, Algorithm 5.2: projection (5.11), residuals, ρ."""

    def __init__(self, settings: ADMMSettings, safety_distance_m: float, required_distance_m: float | None = None) -> None:
        self.settings = settings
        self.safety_distance_m = float(safety_distance_m)
        #: the local trajectories must keep this distance (3.19) before the iteration stops
        self.required_distance_m = float(safety_distance_m if required_distance_m is None else required_distance_m)
        self._solvers = WorkspaceCache()
        self._nb: tuple | None = None  # (the coupling rows C, neighbour lists) they were built from

    def begin(
        self, members: list[str], edges: list[tuple[str, str]], seeds: dict[str, SeedMessage], fast: bool
    ) -> CoordinatorBroadcast:
        """Linearise (3.19) at the seeds, r̂⁰ = r⁰, ρ = ρ₀; the j = 0 broadcast."""
        self.members = list(members)
        self.edges = list(edges)
        self.fast = fast
        self.seed = {p: seeds[p].seed_positions for p in members}
        self.Np = next(iter(self.seed.values())).shape[0]
        self.idx = {p: k for k, p in enumerate(members)}
        Np, ns = self.Np, len(members)
        self._pe = np.array([self.idx[p] for p, _ in edges], dtype=int)
        self._qe = np.array([self.idx[q] for _, q in edges], dtype=int)
        S0 = np.stack([self.seed[p] for p in members])  # (n_s, Np, 2)
        if edges:  # all edges linearised at once: C (|E|, Np, 2)
            _, Cst = edge_directions(S0[self._pe], S0[self._qe], self.safety_distance_m, self.settings.pass_bias_rad)
        else:
            Cst = np.zeros((0, Np, 2))
        self._Cst = Cst
        self.C = {e: Cst[k] for k, e in enumerate(edges)}
        self._proj = None  # the OSQP form, set up only if the exact projection fails
        # the coupling set decomposes by prediction step: the rows of step i act on the
        # members' positions at step i only, G_i (|E_s|, 2 n_s) dense
        G = np.zeros((Np, len(edges), ns, 2))
        e = np.arange(len(edges))
        G[:, e, self._pe, :] = Cst.transpose(1, 0, 2)
        G[:, e, self._qe, :] = -Cst.transpose(1, 0, 2)
        self._G = G.reshape(Np, len(edges), 2 * ns)
        self._active = np.zeros((Np, len(edges)), bool)  # rows active at the last projection
        self.r_hat = {p: self.seed[p].copy() for p in members}
        self.rho = self.settings.rho0
        self.iteration = 0
        return CoordinatorBroadcast(
            iteration=0,
            coordinated={p: v.copy() for p, v in self.r_hat.items()},
            rho=self.rho,
            rho_used=self.rho,
            stop=False,
            neighbours=self._neighbour_info() if fast else {},
        )

    def project(self, V: np.ndarray) -> np.ndarray | None:
        """(5.11): the Euclidean projection of V (Np, n_s, 2) onto the coupling set.

        ``settings.projection == "exact"``: per prediction step the least-distance problem
        of :func:`~waterborne.control.fleet.warm_qp.project_least_distance` (exact active set);
        a step whose rows it finds incompatible, or ``"osqp"``, uses one OSQP QP (P = I)
        over all steps at 1e-7. None when both fail.
        """
        Np, ns, _ = V.shape
        Ds = self.safety_distance_m
        if self.settings.projection == "exact":
            Vf = V.reshape(Np, 2 * ns)
            X = Vf.copy()
            # steps whose rows V already meets need no work (the common case near consensus)
            G = self._G
            slack = np.einsum("iem,im->ie", G, Vf) - Ds
            bad = np.flatnonzero(np.min(slack, axis=1) < 0.0)
            # first guess the active set: the rows V violates. With A those rows, the KKT
            # point is x = v + G_Aᵀ μ, G_A G_Aᵀ μ = D_s − G_A v; it is the projection wherever
            # μ ≥ 0 and x meets every row. All steps at once (padded systems); a second
            # round drops the rows with μ < 0 and adds those x violates. Steps with large
            # guesses, or unsolved, go to the exact active-set method.
            # The first guess is the set of rows active at the previous iteration's
            # projection where there is one (consecutive iterations share most of it).
            last = self._active
            self._active = np.zeros_like(last)
            viol, prev = slack[bad] < 0.0, last[bad]
            todo, act = bad, np.where(prev.any(axis=1)[:, None], prev, viol)
            for _ in range(_GUESS_ROUNDS):
                small = np.flatnonzero(act.sum(axis=1) <= _GUESS_MAX_ROWS)
                if not small.size:
                    break
                cand = todo[small]
                ok, act_next, Xc = _kkt_guess(Vf[cand], G[cand], slack[cand], act[small], Ds)
                X[cand[ok]] = Xc[ok]
                self._active[cand[ok]] = act[small[ok]]
                act[small[~ok]] = act_next[~ok]
                keep = np.ones(todo.size, bool)
                keep[small[ok]] = False
                todo, act = todo[keep], act[keep]
                if not todo.size:
                    break
            bad = todo
            h = np.full(G.shape[1], Ds)
            for i in bad:
                x = project_least_distance(Vf[i], G[i], h, active_tol=_ACTIVE_TOL_M)
                if x is None:
                    break
                X[i] = x
                self._active[i] = G[i] @ x - Ds < 1e-6
            else:
                return X.reshape(Np, ns, 2)
        if self._proj is None:
            n = 2 * Np * ns
            key = (tuple(self.members), tuple(self.edges))
            self._proj = self._solvers.get(key, lambda: WarmQP(PROJECTION_SETTINGS))
            # one row per edge and step: +C(i) on r̂_p(i), −C(i) on r̂_q(i), r̂ stacked per vessel
            E = len(self.edges)
            row = np.repeat(np.arange(E * Np), 2)
            steps = np.tile(np.repeat(np.arange(Np), 2), E)
            xy = np.tile([0, 1], E * Np)
            cp = (2 * Np * np.repeat(self._pe, 2 * Np)) + 2 * steps + xy
            cq = (2 * Np * np.repeat(self._qe, 2 * Np)) + 2 * steps + xy
            vals = self._Cst.reshape(-1)
            A = sp.csc_matrix(
                (np.concatenate([vals, -vals]), (np.concatenate([row, row]), np.concatenate([cp, cq]))), shape=(E * Np, n)
            )
            self._proj.load(sp.identity(n, format="csc"), np.zeros(n), A, np.full(A.shape[0], Ds), np.full(A.shape[0], np.inf))
        v = np.concatenate([V[:, k, :].ravel() for k in range(ns)])
        self._proj.update_vectors(q=-v)
        res = self._proj.solve()
        if not res.ok:
            return None
        return np.stack([res.x[2 * Np * k : 2 * Np * (k + 1)].reshape(-1, 2) for k in range(ns)], axis=1)

    def neighbours_of(self, p: str) -> list[tuple[str, np.ndarray]]:
        """(q, C oriented q → p) for every q adjacent to p in E_s (within D_c)."""
        nb = self._nb
        if nb is None or nb[0] is not self.C:
            lists: dict[str, list[tuple[str, np.ndarray]]] = {v: [] for v in self.members}
            for (a, b), C in self.C.items():
                lists[a].append((b, C))
                lists[b].append((a, -C))
            self._nb = nb = (self.C, lists)
        return nb[1].get(p, [])

    def _neighbour_info(self) -> dict[str, list[NeighbourInfo]]:
        return {
            p: [NeighbourInfo(q, C, self.r_hat[q]) for q, C in self.neighbours_of(p)] for p in self.members
        }

    def coordinate(self, updates: dict[str, LocalUpdate]) -> tuple[CoordinatorBroadcast, dict[str, float]]:
        """Step 2 (5.11), residuals (5.13)–(5.16), ρ update (5.17); returns the broadcast."""
        rho = self.rho
        V = np.stack([updates[p].positions + updates[p].dual / rho for p in self.members], axis=1)  # (Np, n_s, 2)
        X = self.project(V)
        if X is None:  # keep the previous copies; the iteration goes on
            new_hat = {p: self.r_hat[p].copy() for p in self.members}
        else:
            new_hat = {p: X[:, k, :].copy() for p, k in self.idx.items()}
        for h in new_hat.values():  # the copies go out in messages by reference: read-only
            h.flags.writeable = False
        r_pri = sum(np.linalg.norm(updates[p].positions - new_hat[p]) for p in self.members)
        s_dual = sum(np.linalg.norm(new_hat[p] - self.r_hat[p]) for p in self.members)
        if self.settings.dual_residual == "scaled":
            s_dual *= rho
        dr = sum(np.linalg.norm(updates[p].positions - self.seed[p]) for p in self.members)
        drh = sum(np.linalg.norm(new_hat[p] - self.seed[p]) for p in self.members)
        lam_next = {p: updates[p].dual + rho * (updates[p].positions - new_hat[p]) for p in self.members}
        root = math.sqrt(2 * len(self.members) * self.Np) * self.settings.eps_abs_m
        eps_pri = root + self.settings.eps_rel * max(dr, drh)
        eps_dual = root + self.settings.eps_rel * sum(np.linalg.norm(lam_next[p]) for p in self.members)
        # the local plans themselves must meet (3.19) at the required distance: the vessels
        # apply their own solutions, not the coordinator's copies
        P = np.stack([updates[p].positions for p in self.members])  # (n_s, Np, 2)
        worst = float(np.min(np.einsum("eik,eik->ei", self._Cst, P[self._pe] - P[self._qe])))
        self.iteration += 1
        converged = r_pri <= eps_pri and s_dual <= eps_dual and worst >= self.required_distance_m
        # a non-finite residual (a local QP or the projection blew up) ends the exchange
        # without consensus: the caller's recovery rule takes over
        diverged = not (math.isfinite(r_pri) and math.isfinite(s_dual))
        stop = converged or diverged or self.iteration >= self.settings.j_max
        if self.settings.adaptive_rho and not stop:
            if r_pri > self.settings.rho_balance * s_dual:
                self.rho = min(rho * self.settings.rho_factor, self.settings.rho_max)
            elif s_dual > self.settings.rho_balance * r_pri:
                self.rho = max(rho / self.settings.rho_factor, self.settings.rho_min)
        self.r_hat = new_hat
        msg = CoordinatorBroadcast(
            iteration=self.iteration,
            coordinated={p: h.copy() for p, h in new_hat.items()},
            rho=self.rho,
            rho_used=rho,
            stop=stop,
            neighbours=self._neighbour_info() if (self.fast and not stop) else {},
        )
        info = dict(r=r_pri, s=s_dual, eps_pri=eps_pri, eps_dual=eps_dual, converged=float(converged), rho=rho, local_min_m=worst)
        return msg, info


@dataclass
class ADMMOutcome:
    """Per-vessel solutions z_p to commit, the trace, and the coordinated positions."""

    z: dict[str, np.ndarray]
    trace: ADMMTrace
    coordinated: dict[str, np.ndarray]


def run_admm(
    agents: dict[str, VesselAgent],
    coordinator: Coordinator,
    qps: dict[str, LocalQP],
    edges: list[tuple[str, str]],
    fast: bool,
    pool: ThreadPoolExecutor | None = None,
    warm_duals: dict[str, np.ndarray] | None = None,
) -> ADMMOutcome:
    """Carry the messages of Algorithms 5.1/5.2 for one subgraph until the coordinator stops.

    Timing as ch. 5.5.2: per iteration the slowest vessel's Step 1, plus Step 2, plus the
    slowest Step 3; summed over iterations (``thesis_time_s``). ``wall_time_s`` is the
    elapsed time of the whole exchange as run here (thread pool or sequential).
    """
    members = list(qps)
    settings = coordinator.settings
    trace = ADMMTrace(members=members, variant="fast" if fast else "admm")
    t_wall = time.perf_counter()
    t_cpu = time.process_time()
    # j = 0: every vessel sends its seed, the coordinator linearises and initialises
    seeds = {p: SeedMessage(p, qps[p].seed_positions.copy()) for p in members}
    msg0 = coordinator.begin(members, edges, seeds, fast)
    for p in members:
        nbs = msg0.neighbours.get(p) if fast else None
        agents[p].begin(qps[p], msg0.rho, nbs, None if warm_duals is None else warm_duals.get(p))
    use_pool = pool is not None and settings.parallel and len(members) > 1
    trace.setup_time_s = time.perf_counter() - t_wall
    thesis_t = 0.0
    while True:
        it = coordinator.iteration
        if use_pool:
            futs = {p: pool.submit(agents[p].local_solve, it) for p in members}
            updates = {p: f.result() for p, f in futs.items()}
        else:
            updates = {p: agents[p].local_solve(it) for p in members}
        t_c = time.perf_counter()
        msg, info = coordinator.coordinate(updates)
        t_coord = time.perf_counter() - t_c
        t_dual = max(agents[p].receive(msg) for p in members)
        thesis_t += max(u.solve_time_s for u in updates.values()) + t_coord + t_dual
        trace.primal_residual.append(info["r"])
        trace.dual_residual.append(info["s"])
        trace.eps_pri.append(info["eps_pri"])
        trace.eps_dual.append(info["eps_dual"])
        trace.rho.append(info["rho"])
        trace.cost.append(float(sum(agents[p].local_cost() for p in members)))
        if msg.stop:
            trace.converged = bool(info["converged"])
            break
    trace.iterations = coordinator.iteration
    trace.thesis_time_s = thesis_t
    trace.wall_time_s = time.perf_counter() - t_wall
    trace.cpu_time_s = time.process_time() - t_cpu
    return ADMMOutcome(
        z={p: agents[p].z.copy() for p in members},
        trace=trace,
        coordinated={p: v.copy() for p, v in coordinator.r_hat.items()},
    )

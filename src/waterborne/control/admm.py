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
:mod:`waterborne.control.admm_types`; :func:`run_admm` is the bus that carries them and
runs the vessels' Step 1 concurrently on a thread pool (OSQP releases the GIL).
"""

from __future__ import annotations

import math
import time
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

from .admm_types import ADMMSettings, ADMMTrace, CoordinatorBroadcast, LocalQP, LocalUpdate, SeedMessage
from .fleet_qp import OSQP_SETTINGS, QPResult, WarmQP, coupling_rows, edge_directions

#: The projection (5.11) is tiny (P = I): solve it tightly, so that the copies
#: lie in the coupling set to the millimetre.
PROJECTION_SETTINGS = {**OSQP_SETTINGS, "eps_abs": 1e-7, "eps_rel": 1e-7}


_PATTERN_CACHE: dict[tuple, tuple] = {}


def _union_pattern(P: sp.spmatrix, M: sp.csc_matrix) -> tuple:
    """CSC pattern (upper triangle) of the union of P's and M's structural non-zeros,
    cached on P's pattern (fixed per vessel from step to step)."""
    Pu = sp.csc_matrix(sp.triu(P, format="csc"))
    Pu.sort_indices()
    key = (Pu.shape, hash(Pu.indptr.tobytes()), hash(Pu.indices.tobytes()), hash(M.indices.tobytes()))
    hit = _PATTERN_CACHE.get(key)
    if hit is None:
        P1 = Pu.copy()
        P1.data = np.ones_like(P1.data)
        M1 = sp.csc_matrix(sp.triu(M, format="csc"), copy=True)
        M1.data = np.ones_like(M1.data)
        acc = sp.csc_matrix(P1 + M1)  # all entries ≥ 1: no structural entry is lost
        acc.sort_indices()
        cols = np.repeat(np.arange(acc.shape[1]), np.diff(acc.indptr))
        hit = (acc.indices.copy(), cols, acc.indptr.copy(), acc.shape)
        if len(_PATTERN_CACHE) > 256:
            _PATTERN_CACHE.clear()
        _PATTERN_CACHE[key] = hit
    return hit


_STACK_CACHE: dict[tuple, tuple] = {}


def _stack_rows(A: sp.spmatrix, *Bs: sp.spmatrix) -> sp.csc_matrix:
    """[A; B₁; …] as CSC with sorted indices, explicit zeros kept (a fixed pattern for OSQP).

    The permutation from the blocks' CSR/CSC data to the stacked CSC data is cached on the
    blocks' patterns, so a recurring stack costs one gather.
    """
    mats = [A] + [sp.csr_matrix(B) for B in Bs]
    key = tuple(
        (M.format, M.shape, hash(M.indptr.tobytes()), hash(M.indices.tobytes())) for M in mats
    )
    hit = _STACK_CACHE.get(key)
    if hit is None:
        rows, cols, src = [], [], []
        off = 0
        base = 0
        for M in mats:
            C = sp.coo_matrix(M)  # same entry order as M.data for csr / csc
            rows.append(C.row + off)
            cols.append(C.col)
            src.append(base + np.arange(C.nnz))
            off += M.shape[0]
            base += C.nnz
        r, c, sidx = np.concatenate(rows), np.concatenate(cols), np.concatenate(src)
        order = np.lexsort((r, c))
        n = A.shape[1]
        indptr = np.concatenate([[0], np.cumsum(np.bincount(c, minlength=n))])
        hit = (sidx[order], r[order], indptr, (off, n))
        if len(_STACK_CACHE) > 256:
            _STACK_CACHE.clear()
        _STACK_CACHE[key] = hit
    perm, indices, indptr, shape = hit
    data = np.concatenate([M.data for M in mats])[perm]
    out = sp.csc_matrix((data, indices, indptr), shape=shape)
    out.has_sorted_indices = True
    return out


def _values_on(pattern, M: sp.spmatrix) -> np.ndarray:
    rows, cols, _, shape = pattern
    D = sp.csc_matrix(M).toarray()
    return D[rows, cols]


@dataclass(frozen=True)
class NeighbourInfo:
    """Fast-ADMM extra message (Fig. 5.1, green): q's coordinated positions and C_pq(i)."""

    vessel: str
    C: np.ndarray  # (Np, 2), oriented from q towards p (the receiver)
    coordinated: np.ndarray  # r̂_q^{j}(i), (Np, 2)


class VesselAgent:
    """Vessel p's side of Algorithms 5.1 (ADMM) and its fast variant (5.19): Steps 1 and 3."""

    def __init__(self, vessel_id: str, safety_distance_m: float, fast_relax_m: float = 0.0) -> None:
        self.vessel_id = vessel_id
        self.safety_distance_m = float(safety_distance_m)
        self.local_distance_m = float(safety_distance_m) - float(fast_relax_m)
        self._solvers: dict[tuple, WarmQP] = {}
        self.qp: LocalQP | None = None
        self.z: np.ndarray | None = None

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
        if getattr(self, "_S_src", None) is not qp.pos_sel:  # the map is fixed per vessel
            S = sp.csc_matrix(qp.pos_sel)
            self._S_src = qp.pos_sel
            self._S = S
            self._ST = sp.csr_matrix(S.T)
            self._StS = sp.csc_matrix(S.T @ S)
        S = self._S
        self._pattern = _union_pattern(qp.P, self._StS)
        self._Pv = _values_on(self._pattern, qp.P)
        self._Mv = _values_on(self._pattern, self._StS)
        self.lam = np.zeros(S.shape[0])
        if warm_dual is not None and warm_dual.shape == self.lam.shape:
            self.lam = warm_dual.copy()
        self.r_hat = qp.pos_off.copy()
        self.rho = float(rho)
        self.neighbours = list(neighbours or [])
        self._C_rows = None
        if self.neighbours:
            rows = [coupling_rows(nb.C, S, None) for nb in self.neighbours]
            self._C_rows = rows
        key = (qp.n, qp.A.shape[0], 0 if self._C_rows is None else sum(r.shape[0] for r in self._C_rows))
        self._qp_solver = self._solvers.setdefault(key, WarmQP())
        A = qp.A if self._C_rows is None else _stack_rows(qp.A, *self._C_rows)
        self._A_full = A
        l, u = self._bounds()
        self._qp_solver.load(self._P_aug(), self._q_aug(), A, l, u, upper=True)
        self._qp_solver.warm(np.zeros(qp.n))
        self.z = np.zeros(qp.n)
        return SeedMessage(self.vessel_id, qp.seed_positions.copy())

    def _P_aug(self) -> sp.csc_matrix:
        rows, _, indptr, shape = self._pattern
        return sp.csc_matrix((self._Pv + self.rho * self._Mv, rows, indptr), shape=shape)

    def _q_aug(self) -> np.ndarray:
        # λᵀ(Sz + o − r̂) + ρ/2‖Sz + o − r̂‖²  →  linear term Sᵀ(λ + ρ(o − r̂))
        return self.qp.q + self._ST @ (self.lam + self.rho * (self.qp.pos_off - self.r_hat))

    def _bounds(self) -> tuple[np.ndarray, np.ndarray]:
        if self._C_rows is None:
            return self.qp.l, self.qp.u
        extra_l = []
        for nb in self.neighbours:
            # C·(S z + o − r̂_q) ≥ D_s
            extra_l.append(
                self.local_distance_m
                + np.einsum("ij,ij->i", nb.C, nb.coordinated)
                - np.einsum("ij,ij->i", nb.C, self.qp.seed_positions)
            )
        el = np.concatenate(extra_l)
        return np.concatenate([self.qp.l, el]), np.concatenate([self.qp.u, np.full(el.shape, np.inf)])

    # -- Step 1 --
    def local_solve(self, iteration: int) -> LocalUpdate:
        """(5.8) / (5.19) with the current r̂_p^j, λ_p^j, ρ (and neighbours for fast ADMM)."""
        t0 = time.perf_counter()
        res: QPResult = self._qp_solver.solve()
        if res.ok:
            self.z = res.x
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
            if nbs is not None and self._C_rows is not None:
                self.neighbours = nbs
            l, u = self._bounds()
            if rho_changed:  # new P values on the same pattern: an in-place update
                self._qp_solver.load(self._P_aug(), self._q_aug(), self._A_full, l, u, upper=True)
            elif self._C_rows is not None:
                self._qp_solver.update_vectors(q=self._q_aug(), l=l)
            else:
                self._qp_solver.update_vectors(q=self._q_aug())
        return time.perf_counter() - t0

    def solve_alone(self, qp: LocalQP) -> tuple[np.ndarray | None, QPResult]:
        """A singleton subgraph: the plain local problem, no coupling."""
        key = ("alone", qp.n, qp.A.shape[0])
        s = self._solvers.setdefault(key, WarmQP())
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
        self._solvers: dict[tuple, WarmQP] = {}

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
        self.C = {}
        for p, q in edges:
            _, C = edge_directions(self.seed[p], self.seed[q], self.safety_distance_m, self.settings.pass_bias_rad)
            self.C[(p, q)] = C
        n = 2 * self.Np * len(members)
        # one row per edge and step: +C(i) on r̂_p(i), −C(i) on r̂_q(i)
        Np = self.Np
        ri, ci, vi = [], [], []
        for e, (p, q) in enumerate(edges):
            C = self.C[(p, q)]
            row = e * Np + np.arange(Np)
            for v, sign in ((p, 1.0), (q, -1.0)):
                base = 2 * Np * self.idx[v] + 2 * np.arange(Np)
                ri += [row, row]
                ci += [base, base + 1]
                vi += [sign * C[:, 0], sign * C[:, 1]]
        A = sp.csc_matrix(
            (np.concatenate(vi), (np.concatenate(ri), np.concatenate(ci))), shape=(len(edges) * Np, n)
        )
        l = np.full(A.shape[0], self.safety_distance_m)
        u = np.full(A.shape[0], np.inf)
        key = (tuple(members), tuple(edges))
        self._proj = self._solvers.setdefault(key, WarmQP(PROJECTION_SETTINGS))
        self._proj.load(sp.identity(n, format="csc"), np.zeros(n), A, l, u)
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

    def neighbours_of(self, p: str) -> list[tuple[str, np.ndarray]]:
        """(q, C oriented q → p) for every q adjacent to p in E_s (within D_c)."""
        out = []
        for (a, b), C in self.C.items():
            if a == p:
                out.append((b, C))
            elif b == p:
                out.append((a, -C))
        return out

    def _neighbour_info(self) -> dict[str, list[NeighbourInfo]]:
        return {
            p: [NeighbourInfo(q, C, self.r_hat[q].copy()) for q, C in self.neighbours_of(p)] for p in self.members
        }

    def coordinate(self, updates: dict[str, LocalUpdate]) -> tuple[CoordinatorBroadcast, dict[str, float]]:
        """Step 2 (5.11), residuals (5.13)–(5.16), ρ update (5.17); returns the broadcast."""
        rho = self.rho
        v = np.concatenate([(updates[p].positions + updates[p].dual / rho).ravel() for p in self.members])
        self._proj.update_vectors(q=-v)
        res = self._proj.solve()
        if not res.ok:  # keep the previous copies; the iteration goes on
            new_hat = {p: self.r_hat[p].copy() for p in self.members}
        else:
            new_hat = {p: res.x[2 * self.Np * k : 2 * self.Np * (k + 1)].reshape(-1, 2) for p, k in self.idx.items()}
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
        worst = min(
            float(np.min(np.einsum("ij,ij->i", C, updates[p].positions - updates[q].positions)))
            for (p, q), C in self.C.items()
        )
        self.iteration += 1
        converged = r_pri <= eps_pri and s_dual <= eps_dual and worst >= self.required_distance_m
        stop = converged or self.iteration >= self.settings.j_max
        if self.settings.adaptive_rho and not stop:
            if r_pri > self.settings.rho_balance * s_dual:
                self.rho = rho * self.settings.rho_factor
            elif s_dual > self.settings.rho_balance * r_pri:
                self.rho = rho / self.settings.rho_factor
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
    # j = 0: every vessel sends its seed, the coordinator linearises and initialises
    seeds = {p: SeedMessage(p, qps[p].seed_positions.copy()) for p in members}
    msg0 = coordinator.begin(members, edges, seeds, fast)
    for p in members:
        nbs = msg0.neighbours.get(p) if fast else None
        agents[p].begin(qps[p], msg0.rho, nbs, None if warm_duals is None else warm_duals.get(p))
    use_pool = pool is not None and settings.parallel and len(members) > 1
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
    return ADMMOutcome(
        z={p: agents[p].z.copy() for p in members},
        trace=trace,
        coordinated={p: v.copy() for p, v in coordinator.r_hat.items()},
    )

"""The higher level of the two-level double integrator: arrival-time selection, (4.6)–(4.17).

The along-track reference is a double integrator x_s = (s, v_s), u_s = a_s (4.6),

    s(n+1) = s(n) + T_s v_s(n) + T_s²/2 a_s(n),   v_s(n+1) = v_s(n) + T_s a_s(n).

At step k, from the lower level's state x_s,l(k) (distance- and time-to-go are fed back
from it, Figure 4.2), the higher level solves the MIQP (4.16): pick one arrival step
T_f ∈ [N, N_max] with the binaries b(·) of (4.12)–(4.13), minimise

    J_s = Σ_n ( w_1 a_s(n)² + w_2 v_s(n)² ) + w_3 T_f                    (4.8), (4.9), (4.12)

subject to (4.10)–(4.11) 0 ≤ v_s ≤ u_max before T_f, the terminal condition s(T_f) = s_tf
(4.14), relaxed constraints after T_f (logic C_1 of (4.15)) and the padding s = s_tf past
T_f (4.17). After T_f nothing constrains a_s, v_s, so they are zero at the optimum and the
sum runs over n = k … T_f − 1.

Exact structured solution (no binaries). With a_s free, the set of distances reachable in
T steps from (s₀, v₀) under 0 ≤ v_s ≤ u_max is the interval

    [s₀ + T_s v₀/2,  s₀ + T_s (v₀/2 + (T − ½) u_max)]

(s(n+1) − s(n) = T_s (v(n) + v(n+1))/2), so feasibility is monotone in T_f and the earliest
feasible step has a closed form (:func:`earliest_arrival_steps`). For each fixed T_f the
problem is a convex QP Q(T_f) in v_s(1…T) (a_s = Δv_s/T_s eliminated, a tridiagonal
Hessian). Since Q ≥ 0, scanning T_f upward from the earliest feasible one and stopping as
soon as w_3 T_f ≥ best J_s is an exact minimisation over the binaries; with the weights
(4.31) (w_3 = 1000 against Q of order 10) one QP decides it.

Weights are dimensionless numbers of the thesis, which worked at model scale: costs are
evaluated on Froude-scaled (model) quantities, so the weights of (4.31) carry over.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import osqp
import scipy.sparse as sp

from waterborne.scenario.settings import UpperLevelWeights  # the weights of [controller.ppf_ata]
from waterborne.vessel.scaling import FroudeScale

_EPS = 1e-9


def reachable_interval(s0: float, v0: float, steps: int, ts: float, u_max: float) -> tuple[float, float]:
    """Distances s(T) reachable in ``steps`` steps under 0 ≤ v_s ≤ u_max and free a_s, (4.10)–(4.11)."""
    lo = s0 + ts * v0 / 2.0
    hi = s0 + ts * (v0 / 2.0 + (steps - 0.5) * u_max) if steps >= 1 else s0
    return lo, hi


def earliest_arrival_steps(s0: float, v0: float, s_tf: float, ts: float, u_max: float) -> int | None:
    """Smallest T ≥ 1 with s_tf inside the reachable interval; None when s_tf < s₀ + T_s v₀/2 (cannot stop)."""
    remaining = s_tf - s0 - ts * v0 / 2.0
    if remaining < -1e-9 * max(1.0, abs(s_tf)):
        return None
    if u_max <= 0:
        return 1 if remaining <= 1e-9 else None
    return max(1, math.ceil(remaining / (ts * u_max) + 0.5 - 1e-9))


@dataclass(frozen=True)
class ArrivalPlan:
    """Result of the higher level at one step."""

    arrival_step: int  # T_f(k), absolute step index
    s_ref: np.ndarray  # s^r(i|k), i = 1..Np (full-scale metres), padded with s_tf (4.17)
    v_ref: np.ndarray  # v_s(i|k), i = 1..Np
    cost: float  # J_s at the optimum (model-scale units)
    qp_cost: float  # Q(T_f): the part without w_3 T_f
    window_extended: bool  # True when no T_f ≤ N_max was feasible and the earliest one was taken
    qps_solved: int


@dataclass(frozen=True)
class ArrivalQP:
    """QP Q(T) in v = v_s(1..T) (model-scale units): min ½vᵀPv + qᵀv + r, l ≤ Av ≤ u.

    P is tridiagonal (``diag``, ``off``); row 0 of A is the terminal condition (4.14)
    cᵀv = d, rows 1..T the speed box 0 ≤ v ≤ u_max (4.11). :attr:`P`, :attr:`A`,
    :attr:`l`, :attr:`u` give the OSQP-form sparse matrices for inspection and oracles.
    """

    diag: np.ndarray
    off: np.ndarray
    q: np.ndarray
    r: float
    c: np.ndarray
    d: float
    v_max: np.ndarray

    @property
    def P(self) -> sp.csc_matrix:
        return sp.diags([self.diag, self.off], [0, 1], format="csc")

    @property
    def A(self) -> sp.csc_matrix:
        T = self.q.shape[0]
        return sp.vstack([sp.csr_matrix(self.c[None, :]), sp.eye(T, format="csr")], format="csc")

    @property
    def l(self) -> np.ndarray:
        return np.concatenate([[self.d], np.zeros(self.q.shape[0])])

    @property
    def u(self) -> np.ndarray:
        return np.concatenate([[self.d], self.v_max])

    def hv(self, v: np.ndarray) -> np.ndarray:
        """P v for the full symmetric P."""
        out = self.diag * v
        if v.shape[0] > 1:
            out[:-1] += self.off * v[1:]
            out[1:] += self.off * v[:-1]
        return out

    def cost(self, v: np.ndarray) -> float:
        return float(0.5 * v @ self.hv(v) + self.q @ v + self.r)


def build_arrival_qp(
    s0: float, v0: float, s_tf: float, steps: int, ts: float, u_max: float, weights: UpperLevelWeights
) -> ArrivalQP:
    """Matrices of Q(T) for T = ``steps``, all in model-scale units (the caller scales).

    cost = Σ_{n=0}^{T−1} w_1 ((v(n+1) − v(n))/T_s)² + w_2 v(n)², v(0) = v₀ given;
    terminal row: T_s Σ_{n=0}^{T−1} (v(n) + v(n+1))/2 = s_tf − s₀.
    """
    T = int(steps)
    if T < 1:
        raise ValueError("steps must be >= 1")
    cw = weights.w1 / ts**2
    diag = np.full(T, 2.0 * cw)
    diag[-1] = cw  # v_T appears in one difference only
    diag[:-1] += weights.w2_v  # v_1..v_{T-1} carry the speed cost; v_T is the arrival state
    diag *= 2.0
    off = np.full(T - 1, -2.0 * cw)
    q = np.zeros(T)
    q[0] = -2.0 * cw * v0
    r = cw * v0**2 + weights.w2_v * v0**2
    crow = np.full(T, ts)
    crow[-1] = ts / 2.0
    rhs = s_tf - s0 - ts * v0 / 2.0
    return ArrivalQP(diag, off, q, float(r), crow, float(rhs), np.full(T, float(u_max)))


def solve_arrival_qp(qp: ArrivalQP, max_iter: int = 60) -> tuple[np.ndarray, float] | None:
    """Exact solve of Q(T) by a primal–dual active-set method on the tridiagonal KKT system.

    Stationarity Hv + g − λc = μ_lo − μ_hi with μ ≥ 0 complementary to the speed box.
    Each iteration fixes the guessed active bounds, solves the bordered tridiagonal system
    for the free speeds and λ, and updates the sets from the multipliers (Hintermüller, Ito
    & Kunisch 2002: finite convergence for M-matrix Hessians, which H is). Stops when the
    sets repeat and the KKT conditions hold; falls back to a polished OSQP solve otherwise.
    Returns (v, cost) or None when the problem is infeasible/unsolved.
    """
    from scipy.linalg import solve_banded

    T = qp.q.shape[0]
    diag, off, c, d, g, ub = qp.diag, qp.off, qp.c, qp.d, qp.q, qp.v_max
    if d < -1e-12 or d > float(c @ ub) + 1e-12:
        return None
    lo = np.zeros(T, bool)
    hi = np.zeros(T, bool)
    for _ in range(max_iter):
        free = ~(lo | hi)
        vfix = np.where(hi, ub, 0.0)
        idx = np.flatnonzero(free)
        if idx.size == 0:
            v = vfix
            lam = 0.0
        else:
            rhs = -(g + qp.hv(vfix))[idx]
            oo = np.zeros(idx.size)
            if idx.size > 1:
                adj = np.diff(idx) == 1
                oo[1:] = np.where(adj, off[idx[:-1]], 0.0)
            ab = np.zeros((3, idx.size))
            ab[0, 1:] = oo[1:]
            ab[1] = diag[idx]
            ab[2, :-1] = oo[1:]
            y = solve_banded((1, 1), ab, np.column_stack([rhs, c[idx]]), check_finite=False)
            cf = c[idx]
            denom = float(cf @ y[:, 1])
            resid = d - float(c[~free] @ vfix[~free]) - float(cf @ y[:, 0])
            lam = resid / denom if denom > 0 else 0.0
            v = vfix.copy()
            v[idx] = y[:, 0] + lam * y[:, 1]
        w = qp.hv(v) + g - lam * c  # = μ_lo − μ_hi
        new_lo = (lo & (w > 0)) | (~lo & ~hi & (v < 0))
        new_hi = (hi & (w < 0)) | (~lo & ~hi & (v > ub))
        if np.array_equal(new_lo, lo) and np.array_equal(new_hi, hi):
            tol = 1e-9 * max(1.0, float(np.max(np.abs(ub))))
            if np.all(v >= -tol) and np.all(v <= ub + tol):
                v = np.clip(v, 0.0, ub)
                return v, qp.cost(v)
            break
        lo, hi = new_lo, new_hi
    return _solve_arrival_qp_osqp(qp)


def _solve_arrival_qp_osqp(qp: ArrivalQP, eps: float = 1e-10) -> tuple[np.ndarray, float] | None:
    solver = osqp.OSQP()
    solver.setup(qp.P, qp.q, qp.A, qp.l, qp.u, verbose=False, eps_abs=eps, eps_rel=eps, polishing=True,
                 max_iter=50000)
    res = solver.solve(raise_error=False)
    if res.info.status_val not in (1, 2):
        return None
    v = np.clip(res.x, qp.l[1:], qp.u[1:])
    return v, qp.cost(v)


class ArrivalPlanner:
    """The higher level (4.16): exact arrival-step selection and the Np-long reference (4.17).

    All arguments are full scale SI; ``scale`` converts to the model-scale units the weights
    of (4.31) refer to.
    """

    def __init__(
        self,
        ts: float,
        u_max: float,
        s_tf: float,
        preferred_step: int,
        latest_step: int,
        horizon: int,
        scale: FroudeScale,
        weights: UpperLevelWeights = UpperLevelWeights(),
    ) -> None:
        if preferred_step > latest_step:
            raise ValueError("the preferred arrival step N must not exceed N_max")
        self.ts, self.u_max, self.s_tf = float(ts), float(u_max), float(s_tf)
        self.N, self.N_max, self.Np = int(preferred_step), int(latest_step), int(horizon)
        self.scale, self.weights = scale, weights
        self._L = scale.factor("length")
        self._V = scale.factor("speed")
        self._T = scale.factor("time")

    def objective(self, arrival_step: int, qp_cost: float) -> float:
        """J_s = Q(T_f) + w_3 T_f, (4.8)."""
        return qp_cost + self.weights.w3 * arrival_step

    def plan(self, k: int, s0: float, v0: float) -> ArrivalPlan:
        """Solve (4.16) at step k from the lower-level state (s₀, v₀) (full scale)."""
        Np = self.Np
        v0 = max(0.0, float(v0))
        t_min = earliest_arrival_steps(s0, v0, self.s_tf, self.ts, self.u_max)
        if t_min is None or self.s_tf - s0 <= 1e-6:
            # the reference has arrived (or cannot stop before s_tf): pad with s_tf (4.17)
            return ArrivalPlan(k, np.full(Np, self.s_tf), np.zeros(Np), 0.0, 0.0, False, 0)
        first = max(self.N, k + t_min)
        extended = first > self.N_max
        best: tuple[float, int, np.ndarray, float] | None = None
        solved = 0
        Tf = first
        while True:
            if best is not None and self.weights.w3 * Tf >= best[0]:
                break
            if not extended and Tf > self.N_max:
                break
            sol = self._solve_fixed(s0, v0, Tf - k)
            solved += 1
            if sol is not None:
                v, qcost = sol
                J = self.objective(Tf, qcost)
                if best is None or J < best[0]:
                    best = (J, Tf, v, qcost)
            if extended:
                if best is not None:
                    break
                if Tf > first + 5:
                    break
            Tf += 1
        if best is None:
            # numerical failure: constant-speed reference to s_tf at the earliest feasible step
            Tf = first
            v = np.full(Tf - k, min(self.u_max, (self.s_tf - s0) / max(self.ts * (Tf - k), 1e-9)))
            best = (float("nan"), Tf, v, float("nan"))
        J, Tf, v, qcost = best
        s_ref, v_ref = self._reference(s0, v0, v)
        return ArrivalPlan(Tf, s_ref, v_ref, J, qcost, extended, solved)

    def _solve_fixed(self, s0: float, v0: float, steps: int) -> tuple[np.ndarray, float] | None:
        L, V = self._L, self._V
        qp = build_arrival_qp(s0 / L, v0 / V, self.s_tf / L, steps, self.ts / self._T, self.u_max / V, self.weights)
        sol = solve_arrival_qp(qp)
        if sol is None:
            return None
        v_model, cost = sol
        return v_model * V, cost

    def _reference(self, s0: float, v0: float, v: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """s(1..Np) by s(n+1) = s(n) + T_s (v(n) + v(n+1))/2, padded with s_tf after T_f (4.17)."""
        Np = self.Np
        vv = np.concatenate([[v0], v])
        s = s0 + self.ts * np.cumsum((vv[:-1] + vv[1:]) / 2.0)
        s[-1] = self.s_tf  # the terminal condition holds exactly
        s_ref = np.full(Np, self.s_tf)
        v_ref = np.zeros(Np)
        n = min(Np, s.shape[0])
        s_ref[:n] = np.minimum(s[:n], self.s_tf)
        v_ref[:n] = v[:n]
        return s_ref, v_ref

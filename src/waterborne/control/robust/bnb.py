"""Branch & bound with SOS1 branching for QPs with special ordered sets, ch. 6.4.1.

The problem (Problem 2 of ch. 6.2.3 in general form)

    min ½ xᵀ P x + qᵀ x + c   s.t.  l ≤ A x ≤ u,
        Σ_{i∈S_k} x_i = 1,  x_i ∈ {0, 1}  for every special ordered set S_k       (6.35)

is solved exactly by a depth-first B&B whose node problems are the relaxations
0 ≤ x_i ≤ 1 (6.36) restricted to a contiguous sub-interval of each set in the order of
its reference row (P for the probability sets of ch. 6). At a node with relaxed optimum
J_LP and incumbent J*:

* Case 1: J_LP ≥ J* (or infeasible) → prune;
* Case 2: J_LP < J* and every set is integral → new incumbent, prune;
* Case 3: J_LP < J* and a set is fractional → SOS1 branching (6.52)–(6.54): with the
  reference row p of the set and the relaxed a*, the branching point is
  p̄ = Σ a_i* p_i; the child I' = {i : p_i ≤ p̄} gets Σ_{I'} a = 1, the other child
  Σ_{I∖I'} a = 1 (i.e. a_i = 0 outside each child's interval).

Node relaxations come from a :class:`Relaxation` (a callable on the per-variable upper
bounds of the SOS variables): :class:`QPRelaxation` solves them exactly with Clarabel
(or OSQP); the distributed controller plugs ADMM in (Algorithm 6.3). ``branchings``
counts Case-3 nodes — the "branching operations" of ch. 6.5.4.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from typing import Protocol

import numpy as np
import scipy.sparse as sp

#: a relaxed SOS variable counts as 1 (integral set) above 1 − INT_TOL
INT_TOL = 1e-6


@dataclass(frozen=True)
class SOS1Set:
    """One special ordered set: variable indices ordered by an ascending reference row."""

    indices: np.ndarray
    reference: np.ndarray

    def __post_init__(self) -> None:
        idx = np.asarray(self.indices, int)
        ref = np.asarray(self.reference, float)
        if idx.ndim != 1 or idx.shape != ref.shape or idx.size < 1:
            raise ValueError(f"SOS1Set: indices {idx.shape} and reference {ref.shape} must be equal 1-D shapes")
        if np.any(np.diff(ref) < 0):
            raise ValueError("SOS1Set: the reference row must be ascending")
        object.__setattr__(self, "indices", idx)
        object.__setattr__(self, "reference", ref)


@dataclass
class MIQP:
    """min ½xᵀPx + qᵀx + const s.t. l ≤ Ax ≤ u and the SOS1 sets (module docstring).

    ``P`` may be stored full or upper-triangular (its upper triangle is used).
    """

    P: sp.spmatrix
    q: np.ndarray
    A: sp.spmatrix
    l: np.ndarray
    u: np.ndarray
    sets: list[SOS1Set]
    const: float = 0.0

    def __post_init__(self) -> None:
        n = self.P.shape[0]
        self.P = sp.csc_matrix(self.P)
        self.A = sp.csc_matrix(self.A)
        self.q = np.asarray(self.q, float)
        self.l = np.asarray(self.l, float)
        self.u = np.asarray(self.u, float)
        m = self.A.shape[0]
        if self.P.shape != (n, n) or self.q.shape != (n,) or self.A.shape[1] != n or self.l.shape != (m,) or self.u.shape != (m,):
            raise ValueError(f"MIQP shapes disagree: P {self.P.shape}, q {self.q.shape}, A {self.A.shape}, l {self.l.shape}")
        seen: set[int] = set()
        for s in self.sets:
            if np.any(s.indices < 0) or np.any(s.indices >= n) or seen & set(s.indices.tolist()):
                raise ValueError("MIQP: SOS1 set indices out of range or overlapping")
            seen |= set(s.indices.tolist())

    @property
    def n(self) -> int:
        return self.P.shape[0]

    def sos_indices(self) -> np.ndarray:
        return np.concatenate([s.indices for s in self.sets]) if self.sets else np.zeros(0, int)

    def objective(self, x: np.ndarray) -> float:
        Pu = sp.triu(self.P)
        Pf = Pu + sp.triu(Pu, k=1).T
        return 0.5 * float(x @ (Pf @ x)) + float(self.q @ x) + self.const

    def relaxed(self) -> tuple[sp.csc_matrix, np.ndarray, np.ndarray, np.ndarray]:
        """(A, l, u, bound_rows) with the GUB rows Σ_S x = 1 and one row 0 ≤ x_i ≤ 1 per SOS variable."""
        n = self.n
        idx = self.sos_indices()
        gub = sp.csr_matrix(
            (np.ones(idx.size), (np.repeat(np.arange(len(self.sets)), [s.indices.size for s in self.sets]), idx)),
            shape=(len(self.sets), n),
        )
        box = sp.csr_matrix((np.ones(idx.size), (np.arange(idx.size), idx)), shape=(idx.size, n))
        A = sp.vstack([self.A, gub, box], format="csc")
        m0 = self.A.shape[0]
        l = np.concatenate([self.l, np.ones(len(self.sets)), np.zeros(idx.size)])
        u = np.concatenate([self.u, np.ones(len(self.sets)), np.ones(idx.size)])
        rows = m0 + len(self.sets) + np.arange(idx.size)
        return A, l, u, rows


@dataclass
class RelaxResult:
    """A node relaxation: status "optimal" | "infeasible" | "failed", objective, solution.

    ``bound`` is a valid lower bound of the node problem (= ``obj`` for an exact solve);
    B&B prunes on it. ``obj`` may come from an early-terminated solver (Algorithm 6.3).
    """

    status: str
    obj: float
    x: np.ndarray | None
    bound: float = -math.inf
    info: dict = field(default_factory=dict)


class Relaxation(Protocol):
    """Solves the relaxation of a node: ``ub`` holds the upper bound (0 or 1) per SOS variable."""

    def __call__(self, ub: np.ndarray) -> RelaxResult: ...


class QPRelaxation:
    """Exact node relaxations of an :class:`MIQP` with Clarabel (default) or OSQP."""

    def __init__(self, problem: MIQP, backend: str = "clarabel", tol: float = 1e-9) -> None:
        if backend not in ("clarabel", "osqp"):
            raise ValueError(f"QPRelaxation backend must be 'clarabel' or 'osqp', got {backend!r}")
        self.problem = problem
        self.backend = backend
        self.tol = float(tol)
        self.A, self.l, self.u, self.bound_rows = problem.relaxed()
        self.Pu = sp.csc_matrix(sp.triu(problem.P))
        self._form = ConicForm()
        self.solves = 0
        self.solve_time_s = 0.0

    def __call__(self, ub: np.ndarray) -> RelaxResult:
        u = self.u.copy()
        u[self.bound_rows] = ub
        t0 = time.perf_counter()
        res = self._clarabel(u) if self.backend == "clarabel" else self._osqp(u)
        self.solves += 1
        self.solve_time_s += time.perf_counter() - t0
        return res

    def _clarabel(self, u: np.ndarray) -> RelaxResult:
        status, x, obj = solve_qp_clarabel(self.Pu, self.problem.q, self.A, self.l, u, self.tol, self._form)
        if status == "optimal":
            obj += self.problem.const
            return RelaxResult("optimal", obj, x, bound=obj, info={"status": status})
        if status == "infeasible":
            return RelaxResult("infeasible", math.inf, None, bound=math.inf, info={"status": status})
        return RelaxResult("failed", math.nan, None, info={"status": status})

    def _osqp(self, u: np.ndarray) -> RelaxResult:
        import osqp

        s = osqp.OSQP()
        inf = osqp.constant("OSQP_INFTY")
        s.setup(self.Pu, self.problem.q, self.A, np.maximum(self.l, -inf), np.minimum(u, inf), verbose=False,
                eps_abs=1e-9, eps_rel=1e-9, polishing=True, max_iter=100000)  # fmt: skip
        r = s.solve(raise_error=False)
        st = r.info.status
        if r.info.status_val in (1, 2) and r.x is not None:
            obj = float(r.info.obj_val) + self.problem.const
            return RelaxResult("optimal", obj, np.asarray(r.x), bound=obj, info={"status": st})
        if "infeasible" in st:
            return RelaxResult("infeasible", math.inf, None, bound=math.inf, info={"status": st})
        return RelaxResult("failed", math.nan, None, info={"status": st})


class ConicForm:
    """Clarabel's (A, b, cones) of l ≤ Ax ≤ u, rebuilt only when A or the row partition changes.

    Rows with l = u become the zero cone, finite upper and lower bounds nonnegative-cone rows
    Ax ≤ u and −Ax ≤ −l (a repeated solve with new vectors on the same A reuses the split).
    """

    def __init__(self) -> None:
        self._key = None
        self._A = None

    def __call__(self, A: sp.spmatrix, l: np.ndarray, u: np.ndarray):
        import clarabel

        eq = np.isfinite(l) & np.isfinite(u) & (np.abs(u - l) <= 1e-12)
        up = np.isfinite(u) & ~eq
        lo = np.isfinite(l) & ~eq
        key = (id(A), eq.tobytes(), up.tobytes(), lo.tobytes())
        if key != self._key:
            Acsr = sp.csr_matrix(A)
            self._Ac = sp.vstack([Acsr[eq], Acsr[up], -Acsr[lo]], format="csc")
            cones = []
            if eq.any():
                cones.append(clarabel.ZeroConeT(int(eq.sum())))
            if up.any() or lo.any():
                cones.append(clarabel.NonnegativeConeT(int(up.sum() + lo.sum())))
            self._cones = cones
            self._key, self._A = key, A  # keep A alive so that its id stays unique
        b = np.concatenate([u[eq], u[up], -l[lo]])
        return self._Ac, b, self._cones


def solve_qp_clarabel(
    Pu: sp.csc_matrix, q: np.ndarray, A: sp.spmatrix, l: np.ndarray, u: np.ndarray, tol: float = 1e-9,
    form: ConicForm | None = None,
) -> tuple[str, np.ndarray | None, float]:
    """min ½xᵀPx + qᵀx s.t. l ≤ Ax ≤ u with Clarabel (interior point); ``Pu`` upper-triangular CSC.

    ``form`` caches the conic split of A between calls. Returns ("optimal" | "infeasible" |
    Clarabel's status, x, objective without constant).
    """
    import clarabel

    Ac, b, cones = (form or ConicForm())(A, np.asarray(l, float), np.asarray(u, float))
    st = clarabel.DefaultSettings()
    st.verbose = False
    st.tol_gap_abs = st.tol_gap_rel = tol
    st.tol_feas = tol
    st.max_iter = 400
    sol = clarabel.DefaultSolver(Pu, np.asarray(q, float), Ac, b, cones, st).solve()
    status = str(sol.status)
    if status in ("Solved", "AlmostSolved"):
        return "optimal", np.asarray(sol.x), float(sol.obj_val)
    if "Infeasible" in status:
        return "infeasible", None, math.inf
    return status, None, math.nan


@dataclass
class BnBNode:
    """Node of the search tree: the allowed interval [lo, hi] (positions in each set's order)."""

    intervals: list[tuple[int, int]]
    depth: int
    number: int = 0
    parent: int = -1
    lower: float = math.nan
    status: str = ""


@dataclass
class BnBResult:
    """Outcome of :func:`solve_sos1`: incumbent, its objective, the search statistics."""

    status: str  # "optimal" | "infeasible" | "failed"
    x: np.ndarray | None
    obj: float
    branchings: int
    nodes: int
    selection: list[int]  # chosen position per set (-1 if none)
    tree: list[BnBNode]
    solve_time_s: float


def sos1_branch_point(a: np.ndarray, ref: np.ndarray, lo: int, hi: int) -> int:
    """Last position of the child I' = {i ∈ [lo, hi] : p_i ≤ Σ a_i p_i} (6.53)–(6.54).

    Always leaves both children non-empty: the split lies in [lo, hi−1].
    """
    seg = a[lo : hi + 1]
    w = seg.sum()
    pbar = float(seg @ ref[lo : hi + 1] / w) if w > 0 else float(ref[lo : hi + 1].mean())
    inside = np.flatnonzero(ref[lo : hi + 1] <= pbar + 1e-15)
    k = lo + (int(inside[-1]) if inside.size else 0)
    if k >= hi:  # a* sits (numerically) at the top: split just below the largest support point
        support = lo + np.flatnonzero(seg > INT_TOL)
        k = max(lo, int(support[-1]) - 1) if support.size else hi - 1
    return min(max(k, lo), hi - 1)


def solve_sos1(
    problem: MIQP,
    relax: Relaxation | None = None,
    order: str = "left",
    max_nodes: int = 10_000,
    rel_gap: float = 1e-9,
) -> BnBResult:
    """Depth-first B&B with SOS1 branching (module docstring).

    ``order``: which child is explored first — "left" (the lower reference values, as in
    Fig. 6.15, which finds a feasible incumbent early) or "right".
    """
    if order not in ("left", "right"):
        raise ValueError(f"solve_sos1: order must be 'left' or 'right', got {order!r}")
    relax = relax or QPRelaxation(problem)
    t0 = time.perf_counter()
    sets = problem.sets
    offs = np.concatenate([[0], np.cumsum([s.indices.size for s in sets])]).astype(int)
    root = BnBNode([(0, s.indices.size - 1) for s in sets], depth=0, number=1)
    stack = [root]
    tree: list[BnBNode] = []
    best, best_x = math.inf, None
    branchings = 0
    failed = False
    while stack and len(tree) < max_nodes:
        node = stack.pop()
        node.number = len(tree) + 1
        tree.append(node)
        ub = np.zeros(offs[-1])
        for k, (lo, hi) in enumerate(node.intervals):
            ub[offs[k] + lo : offs[k] + hi + 1] = 1.0
        res = relax(ub)
        node.lower = res.bound
        if res.status == "infeasible":
            node.status = "infeasible"
            continue
        if res.status != "optimal" or res.x is None:
            node.status = "failed"
            failed = True
            continue
        if res.bound >= best - rel_gap * max(1.0, abs(best)):
            node.status = "pruned"
            continue
        frac = None
        for k, s in enumerate(sets):
            a = res.x[s.indices]
            if a.max() < 1.0 - INT_TOL:
                frac = k
                break
        if frac is None:
            if res.obj < best:
                best, best_x = res.obj, res.x.copy()
            node.status = "incumbent"
            continue
        # Case 3: SOS1 branching on the first fractional set
        branchings += 1
        node.status = "branched"
        s = sets[frac]
        lo, hi = node.intervals[frac]
        a = np.clip(res.x[s.indices], 0.0, None)
        k = sos1_branch_point(a, s.reference, lo, hi)
        left = list(node.intervals)
        right = list(node.intervals)
        left[frac] = (lo, k)
        right[frac] = (k + 1, hi)
        kids = [BnBNode(left, node.depth + 1, parent=node.number), BnBNode(right, node.depth + 1, parent=node.number)]
        if order == "left":
            kids.reverse()  # the stack pops the last: left first
        stack.extend(kids)
    selection = []
    if best_x is not None:
        for s in sets:
            selection.append(int(np.argmax(best_x[s.indices])))
    status = "optimal" if best_x is not None else ("failed" if failed else "infeasible")
    if best_x is not None and stack:
        status = "node_limit"
    return BnBResult(status, best_x, best, branchings, len(tree), selection, tree, time.perf_counter() - t0)


def solve_with_scip(
    problem: MIQP, time_limit_s: float = 60.0, gap: float = 1e-8, feastol: float | None = None, with_bound: bool = False
):
    """The same MIQP with binaries for the SOS variables, solved by SCIP (a test oracle).

    The convex quadratic objective goes into an epigraph constraint t ≥ ½xᵀPx + qᵀx.
    Returns (status, objective of SCIP's best solution, x) and, ``with_bound``, SCIP's dual bound.
    """
    from pyscipopt import Model, quicksum

    m = Model()
    m.hideOutput()
    m.setParam("limits/time", time_limit_s)
    m.setParam("limits/gap", gap)
    if feastol is not None:
        m.setParam("numerics/feastol", feastol)
    n = problem.n
    sos = set(problem.sos_indices().tolist())
    x = [m.addVar(vtype="B" if i in sos else "C", lb=None if i not in sos else 0, ub=None if i not in sos else 1) for i in range(n)]
    A = problem.A.tocsr()
    for r in range(A.shape[0]):
        a, b = A.indptr[r], A.indptr[r + 1]
        expr = quicksum(float(v) * x[int(j)] for j, v in zip(A.indices[a:b], A.data[a:b]))
        lo, hi = problem.l[r], problem.u[r]
        if np.isfinite(lo) and np.isfinite(hi) and abs(hi - lo) < 1e-12:
            m.addCons(expr == float(lo))
        else:
            if np.isfinite(lo):
                m.addCons(expr >= float(lo))
            if np.isfinite(hi):
                m.addCons(expr <= float(hi))
    for s in problem.sets:
        m.addCons(quicksum(x[int(i)] for i in s.indices) == 1)
    Pu = sp.triu(problem.P).tocoo()
    t = m.addVar(lb=None)
    quad = quicksum(
        (0.5 if i == j else 1.0) * float(v) * x[int(i)] * x[int(j)] for i, j, v in zip(Pu.row, Pu.col, Pu.data)
    )
    lin = quicksum(float(problem.q[i]) * x[i] for i in range(n) if problem.q[i] != 0)
    m.addCons(t >= quad + lin)
    m.setObjective(t, "minimize")
    m.optimize()
    st = m.getStatus()
    bound = float(m.getDualbound()) + problem.const
    if m.getNSols() == 0:
        return (st, math.inf, None, bound) if with_bound else (st, math.inf, None)
    sol = m.getBestSol()
    xv = np.array([m.getSolVal(sol, v) for v in x])
    return (st, problem.objective(xv), xv, bound) if with_bound else (st, problem.objective(xv), xv)


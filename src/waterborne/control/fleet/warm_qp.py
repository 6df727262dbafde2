"""One warm-started OSQP instance per recurring QP, and the rows of the coupling constraint.

Every fleet-MPC QP (a vessel's local problem, the coordinator's projection, a subgraph's
centralized problem) recurs at every iteration and every control step with the same
sparsity and new values. :class:`WarmQP` keeps one OSQP workspace, updates vectors and
matrix values in place when the pattern is unchanged, warm-starts from the last primal
and dual solution, and only sets up anew when the pattern changes.

The pairwise collision constraint (3.8), ‖r_p(i) − r_q(i)‖ ≥ D_s, linearised at the seed
positions as (3.19), d⁰ + C Δr_p + D Δr_q ≥ D_s with C = (r_p⁰ − r_q⁰)ᵀ/d⁰ = −D, reads in
absolute positions  C(i)·(r_p(i) − r_q(i)) ≥ D_s  (because C r_p⁰ + D r_q⁰ = d⁰). Since
C(i) is a unit vector, C·(r_p − r_q) ≤ ‖r_p − r_q‖: the linearised constraint is a
conservative inner approximation of (3.8), so a trajectory that meets it keeps the true
distance ≥ D_s at every prediction step.
"""

from __future__ import annotations

import time
from collections import OrderedDict
from collections.abc import Callable, Hashable
from dataclasses import dataclass

import numpy as np
import osqp
import scipy.sparse as sp
from scipy.optimize import nnls

#: OSQP settings for the fleet QPs. The variables are scaled to O(1) by the local problem,
#: so 1e-3 gives costs within ~1e-4 relative of a 1e-6 solve (measured on the coupled
#: three-vessel step of ch. 5.5), far below the 1 % level the ADMM comparison needs.
OSQP_SETTINGS: dict = dict(
    verbose=False,
    eps_abs=1e-3,
    eps_rel=1e-3,
    max_iter=20000,
    polishing=False,
    warm_starting=True,
    adaptive_rho=True,
    check_termination=10,
)

_OK = {osqp.SolverStatus.OSQP_SOLVED, osqp.SolverStatus.OSQP_SOLVED_INACCURATE}


@dataclass
class QPResult:
    """Primal/dual solution and status of one solve; ``ok`` when solved (maybe inaccurate)."""

    x: np.ndarray
    y: np.ndarray
    status: str
    ok: bool
    solve_time_s: float
    obj: float


def _same_pattern(a: sp.csc_matrix, b: sp.csc_matrix) -> bool:
    return (
        a.shape == b.shape
        and a.nnz == b.nnz
        and np.array_equal(a.indptr, b.indptr)
        and np.array_equal(a.indices, b.indices)
    )


class WarmQP:
    """A recurring QP min ½xᵀPx + qᵀx s.t. l ≤ Ax ≤ u with one persistent OSQP workspace."""

    def __init__(self, settings: dict | None = None) -> None:
        self.settings = dict(OSQP_SETTINGS if settings is None else settings)
        self._solver: osqp.OSQP | None = None
        self._P: sp.csc_matrix | None = None
        self._A: sp.csc_matrix | None = None
        self._x: np.ndarray | None = None
        self._y: np.ndarray | None = None
        self.setups = 0

    def load(
        self, P: sp.spmatrix, q: np.ndarray, A: sp.spmatrix, l: np.ndarray, u: np.ndarray, upper: bool = False
    ) -> None:
        """Set the problem data; reuses the workspace when P's and A's patterns are unchanged.

        ``upper``: P is already an upper-triangular CSC matrix with sorted indices.
        """
        if not upper:
            P = sp.csc_matrix(sp.triu(P, format="csc"))
            P.sort_indices()
        if not (sp.issparse(A) and A.format == "csc" and A.has_sorted_indices):
            A = sp.csc_matrix(A)
            A.sort_indices()
        l = np.maximum(np.asarray(l, float), -osqp.constant("OSQP_INFTY"))
        u = np.minimum(np.asarray(u, float), osqp.constant("OSQP_INFTY"))
        if self._solver is not None and _same_pattern(P, self._P) and _same_pattern(A, self._A):
            self._solver.update(q=np.asarray(q, float), l=l, u=u, Px=P.data, Ax=A.data)
        else:
            self._solver = osqp.OSQP()
            self._solver.setup(P, np.asarray(q, float), A, l, u, **self.settings)
            self.setups += 1
            self._x = self._y = None
        self._P, self._A = P, A

    def update_vectors(self, q: np.ndarray | None = None, l: np.ndarray | None = None, u: np.ndarray | None = None) -> None:
        """Change only q, l or u (ADMM iterations change q, fast ADMM also l)."""
        kw = {}
        if q is not None:
            kw["q"] = np.asarray(q, float)
        if l is not None:
            kw["l"] = np.maximum(np.asarray(l, float), -osqp.constant("OSQP_INFTY"))
        if u is not None:
            kw["u"] = np.minimum(np.asarray(u, float), osqp.constant("OSQP_INFTY"))
        self._solver.update(**kw)

    def warm(self, x: np.ndarray | None, y: np.ndarray | None = None) -> None:
        """Warm-start from a primal (and dual) guess, e.g. the shifted previous solution."""
        if x is not None and (y is None or len(y) == self._A.shape[0]):
            if y is None:
                self._solver.warm_start(x=np.asarray(x, float))
            else:
                self._solver.warm_start(x=np.asarray(x, float), y=np.asarray(y, float))

    def solve(self) -> QPResult:
        """One OSQP solve, warm-started from the previous solution of this workspace."""
        if self._solver is None:
            raise RuntimeError("WarmQP.solve before load")
        t0 = time.perf_counter()
        res = self._solver.solve(raise_error=False)
        dt = time.perf_counter() - t0
        ok = res.info.status_val in {int(s) for s in _OK} and res.x is not None and np.all(np.isfinite(res.x))
        if ok:
            self._x, self._y = res.x.copy(), res.y.copy()
        x = res.x.copy() if ok else np.full(self._P.shape[0], np.nan)
        y = res.y.copy() if ok else np.full(self._A.shape[0], np.nan)
        return QPResult(x=x, y=y, status=str(res.info.status), ok=bool(ok), solve_time_s=dt, obj=float(res.info.obj_val))


#: warm workspaces kept per cache (coordinator, centralized solver, vessel); a port day meets
#: thousands of different subgraphs, of which only the recent ones recur
WORKSPACES_KEPT = 32


class WorkspaceCache:
    """The ``maxsize`` most recently used :class:`WarmQP` workspaces by key (least recently
    used dropped first), so that a long run's memory stays bounded however many different
    subgraphs (memberships, edge sets) it meets."""

    def __init__(self, maxsize: int = WORKSPACES_KEPT) -> None:
        if maxsize < 1:
            raise ValueError(f"WorkspaceCache: maxsize must be at least 1, got {maxsize}")
        self.maxsize = int(maxsize)
        self._items: OrderedDict[Hashable, WarmQP] = OrderedDict()

    def get(self, key: Hashable, make: Callable[[], WarmQP] = lambda: WarmQP()) -> WarmQP:
        """The workspace kept under ``key``, or a new one from ``make()``."""
        wq = self._items.get(key)
        if wq is None:
            wq = self._items[key] = make()
            while len(self._items) > self.maxsize:
                self._items.popitem(last=False)
        else:
            self._items.move_to_end(key)
        return wq

    def __len__(self) -> int:
        return len(self._items)

    def __contains__(self, key: Hashable) -> bool:
        return key in self._items


_SEL_CACHE: dict[int, tuple] = {}


def selection_layout(sel: sp.spmatrix) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Pattern (indptr, cols) of the union of the x and y rows of a position map, and the
    x / y coefficients on it; cached per map object (the maps are fixed per vessel)."""
    key = id(sel)
    hit = _SEL_CACHE.get(key)
    if hit is not None and hit[0] is sel:
        return hit[1]
    D = sp.csr_matrix(sel).toarray()
    Sx, Sy = D[0::2], D[1::2]
    mask = (Sx != 0) | (Sy != 0)
    rows, cols = np.nonzero(mask)
    indptr = np.concatenate([[0], np.cumsum(mask.sum(axis=1))])
    layout = (indptr, cols, rows, Sx[rows, cols], Sy[rows, cols])
    if len(_SEL_CACHE) > 4096:
        _SEL_CACHE.clear()
    _SEL_CACHE[key] = (sel, layout)
    return layout


def coupling_rows(
    C: np.ndarray, sel_p: sp.spmatrix, sel_q: sp.spmatrix | None
) -> sp.csr_matrix:
    """Rows C(i)·(r_p(i) − r_q(i)) for i = 1..Np with r_p = sel_p z_p (+ off), r_q = sel_q z_q.

    ``sel_p`` (2Np, n_p), ``sel_q`` (2Np, n_q) or None for a fixed neighbour (5.18).
    Returns (Np, n_p [+ n_q]); explicit zeros are kept so the pattern does not depend on C.
    """
    Np = C.shape[0]
    blocks = []
    for sel, sign in ((sel_p, 1.0), (sel_q, -1.0)):
        if sel is None:
            continue
        indptr, cols, rows, cx, cy = selection_layout(sel)
        vals = sign * (C[rows, 0] * cx + C[rows, 1] * cy)
        blocks.append((vals, cols, indptr, sel.shape[1]))
    if len(blocks) == 1:
        vals, cols, indptr, n = blocks[0]
        return sp.csr_matrix((vals, cols.copy(), indptr.copy()), shape=(Np, n))
    (v1, c1, p1, n1), (v2, c2, p2, n2) = blocks
    # row-wise concatenation of the two blocks, the second shifted by n1 columns
    cnt = np.diff(p1) + np.diff(p2)
    indptr = np.concatenate([[0], np.cumsum(cnt)])
    vals = np.empty(indptr[-1])
    cols = np.empty(indptr[-1], dtype=np.int64)
    for i in range(Np):
        a, b = p1[i], p1[i + 1]
        c, d = p2[i], p2[i + 1]
        o = indptr[i]
        vals[o : o + b - a] = v1[a:b]
        cols[o : o + b - a] = c1[a:b]
        vals[o + b - a : indptr[i + 1]] = v2[c:d]
        cols[o + b - a : indptr[i + 1]] = c2[c:d] + n1
    return sp.csr_matrix((vals, cols, indptr), shape=(Np, n1 + n2))


def edge_directions(
    rp0: np.ndarray,
    rq0: np.ndarray,
    safety_distance_m: float | None = None,
    pass_bias_rad: float = 0.0,
    reach_m: float = 0.3,
) -> tuple[np.ndarray, np.ndarray]:
    """(d⁰(i), C(i)) of (3.19) along two seed position sequences (Np, 2) each.

    C(i) = (r_p⁰(i) − r_q⁰(i))/d⁰(i), optionally turned counter-clockwise by up to
    ``pass_bias_rad`` while the pair approaches (relative seed velocity against C). Any
    unit vector keeps C·(r_p − r_q) ≥ D_s a conservative inner approximation of (3.8),
    so the turn costs no safety; it breaks the symmetric stand-off of head-on and
    crossing encounters (the convex QP cannot see that sliding sideways turns its own
    half-plane) in the sense of a port-to-port passing, COLREG rule 14, for every pair
    alike. The turn is capped at arccos(D_s/d⁰(i)) so that the seed keeps meeting the
    turned constraint wherever it met the plain one, widened at step i by ``reach_m``·i²
    (what the pair can move apart by then).

    Batched: ``rp0``/``rq0`` of shape (…, Np, 2) give d⁰ (…, Np) and C (…, Np, 2), one
    pair per leading index (the coordinator linearises all its edges in one call).
    """
    rp0 = np.asarray(rp0, float)
    rq0 = np.asarray(rq0, float)
    diff = rp0 - rq0
    d0 = np.hypot(diff[..., 0], diff[..., 1])
    C = np.where(d0[..., None] > 1e-9, diff / np.maximum(d0, 1e-9)[..., None], np.array([1.0, 0.0]))
    Np = diff.shape[-2]
    if pass_bias_rad and Np > 1 and safety_distance_m is not None:
        vrel = np.gradient(diff, axis=-2)  # relative seed velocity per prediction step
        speed = np.hypot(vrel[..., 0], vrel[..., 1])
        # closing: 1 head-on, 0 abeam or receding; a pair at a stand-off (no relative
        # seed motion) counts as closing
        closing = np.where(speed > 0.5, -np.einsum("...ij,...ij->...i", vrel, C) / np.maximum(speed, 1e-9), 1.0)
        # room: the turn the seed separation allows at step i, widened by what the pair
        # can move apart by then (reach_m·i², well within the CSII's acceleration)
        i = np.arange(1, Np + 1)
        room = np.arccos(np.clip(safety_distance_m / np.maximum(d0 + reach_m * i * i, 1e-9), 0.0, 1.0))
        theta = np.minimum(pass_bias_rad * np.clip(closing, 0.0, 1.0), 0.9 * room)
        c, s = np.cos(theta), np.sin(theta)
        C = np.stack([c * C[..., 0] - s * C[..., 1], s * C[..., 0] + c * C[..., 1]], axis=-1)
    return d0, C


def project_least_distance(v: np.ndarray, G: np.ndarray, h: np.ndarray, active_tol: float = np.inf) -> np.ndarray | None:
    """Euclidean projection argmin_x ‖x − v‖² s.t. G x ≥ h, exactly (no iteration tolerance).

    With y = x − v this is the least-distance problem min ‖y‖ s.t. G y ≥ b, b = h − G v,
    solved by its reduction to non-negative least squares (Lawson & Hanson, *Solving Least
    Squares Problems*, 1974, ch. 23): u = argmin_{u ≥ 0} ‖E u − f‖ with E = [Gᵀ; bᵀ] and
    f = (0, …, 0, 1); the residual ρ = E u − f gives y = −ρ[:n]/ρ[n] (ρ = 0: infeasible).
    NNLS is the Lawson–Hanson active-set method (``scipy.optimize.nnls``), so the result
    lies in the polyhedron to rounding.

    ``active_tol``: rows with G v − h > ``active_tol`` are left out first; the result is
    checked against all rows and the violated ones added back until none is (the
    projection onto a superset that lands in the set is the projection onto the set).
    Returns None when the constraints are incompatible.
    """
    v = np.asarray(v, float)
    G = np.asarray(G, float)
    b = np.asarray(h, float) - G @ v
    if G.shape[0] == 0 or np.all(b <= 0.0):
        return v.copy()
    use = b >= -active_tol
    scale = max(1.0, float(np.max(np.abs(b))))
    for _ in range(G.shape[0] + 1):
        Gs, bs = G[use], b[use] / scale
        E = np.vstack([Gs.T, bs[None, :]])
        f = np.zeros(E.shape[0])
        f[-1] = 1.0
        try:
            u, _ = nnls(E, f, maxiter=50 * E.shape[1] + 100)
        except RuntimeError:
            return None
        res = E @ u - f
        if abs(res[-1]) < 1e-12:
            return None
        y = -res[:-1] / res[-1] * scale
        viol = (G @ y < b - 1e-9 * scale) & ~use
        if not np.any(viol):
            return v + y
        use |= viol
    return None

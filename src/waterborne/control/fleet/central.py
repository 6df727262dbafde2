"""Centralized fleet MPC of one coupled subgraph, (5.1)–(5.5): the reference for ADMM.

For a subgraph G_s(k) = (V_s, E_s) the problem is

    min Σ_{p∈V_s} J_p(z_p)                                                    (5.2)
    s.t. every vessel's own constraints (5.3)–(5.4)    l_p ≤ A_p z_p ≤ u_p
         C_pq(i)·(r_p(i) − r_q(i)) ≥ D_s,  i = 1..Np,  (p, q) ∈ E_s             (5.5), (3.19)

with r_p = pos_sel_p z_p + pos_off_p and C_pq(i) the unit direction between the seed
positions (see :mod:`waterborne.control.fleet.warm_qp`). One QP over the stacked z = (z_p)_p:
block-diagonal P and A plus one coupling row per edge and prediction step.

**Softened problem (the recovery's last resort).** When ADMM found no consensus and the
problem above is primal infeasible (the rows (3.19) of a crowded subgraph, linearised about
seeds that already run inside D_s, ask for more than the speed and force boxes allow), the
fleet does not apply local plans that disagree: it solves the same QP with one slack
σ_e(i) ≥ 0 per coupling row,

    min Σ_p J_p(z_p) + Σ_{e,i} (w₁ σ_e(i) + ½ w₂ σ_e(i)²)
    s.t. (5.3)–(5.4) as above,  C_pq(i)·(r_p(i) − r_q(i)) + σ_pq(i) ≥ D_s,  σ ≥ 0,

feasible whenever every vessel's own problem is (σ large enough meets every coupling row).
The weights (``SLACK_L1``, ``SLACK_L2``, per metre) dwarf the tracking cost, so the plan is the
one that falls short of D_s the least in the linearised model, agreed by the whole subgraph,
and it keeps every vessel's own limits. The largest σ is reported with the recovery.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

from waterborne.control.fleet.messages import LocalQP
from waterborne.control.fleet.warm_qp import QPResult, WorkspaceCache, selection_layout, edge_directions

#: linear weight w₁ of a coupling row's slack in the softened problem (cost units per metre)
SLACK_L1 = 1e4
#: quadratic weight w₂ of a coupling row's slack in the softened problem (cost units per m²)
SLACK_L2 = 1e2


@dataclass
class CentralQP:
    """Matrices of (5.1)–(5.5) for one subgraph, and where each vessel's z sits in z."""

    P: sp.csc_matrix
    q: np.ndarray
    A: sp.csc_matrix
    l: np.ndarray
    u: np.ndarray
    members: list[str]
    slices: dict[str, slice]
    n_local_rows: int
    const: float
    #: number of slack variables at the end of z (the softened problem; 0 otherwise)
    n_slack: int = 0


def build_central_qp(
    qps: dict[str, LocalQP], edges: list[tuple[str, str]], safety_distance_m: float, pass_bias_rad: float = 0.0,
    soft: bool = False,
) -> CentralQP:
    """Stack the local QPs of a subgraph and add the linearised coupling rows (3.19); with
    ``soft`` each coupling row gets its slack σ ≥ 0 (the softened problem of the module docstring)."""
    members = list(qps)
    slices: dict[str, slice] = {}
    off = 0
    for p in members:
        slices[p] = slice(off, off + qps[p].n)
        off += qps[p].n
    n = off
    P = sp.block_diag([qps[p].P for p in members], format="csc")
    A_loc = sp.block_diag([qps[p].A for p in members], format="csr")
    lo = [np.concatenate([qps[p].l for p in members])]
    hi = [np.concatenate([qps[p].u for p in members])]
    if edges:
        # all edges linearised at once, then one COO block of rows e·Np + i:
        # +C(i) on p's positions at step i, −C(i) on q's (explicit zeros kept)
        idx = {p: k for k, p in enumerate(members)}
        pe = np.array([idx[p] for p, _ in edges])
        qe = np.array([idx[q] for _, q in edges])
        S0 = np.stack([qps[p].seed_positions for p in members])
        _, C = edge_directions(S0[pe], S0[qe], safety_distance_m, pass_bias_rad)  # (|E|, Np, 2)
        Np = C.shape[1]
        layouts = [selection_layout(qps[p].pos_sel) for p in members]
        ri, ci, vi = [], [], []
        for e in range(len(edges)):
            for k, sign in ((pe[e], 1.0), (qe[e], -1.0)):
                _, cols, step, cx, cy = layouts[k]
                ri.append(e * Np + step)
                ci.append(slices[members[k]].start + cols)
                vi.append(sign * (C[e, step, 0] * cx + C[e, step, 1] * cy))
        coup = sp.csr_matrix(
            (np.concatenate(vi), (np.concatenate(ri), np.concatenate(ci))), shape=(len(edges) * Np, n)
        )
        rel = S0[pe] - S0[qe]
        lo.append((safety_distance_m - np.einsum("eij,eij->ei", C, rel)).ravel())
        hi.append(np.full(len(edges) * Np, np.inf))
        n_slack = len(edges) * Np if soft else 0
        if soft:  # [A_loc 0; coup I; 0 I] with σ ≥ 0
            eye = sp.identity(n_slack, format="csr")
            A = sp.bmat([[A_loc, None], [coup, eye], [None, eye]], format="csc")
            A_loc = sp.hstack([A_loc, sp.csr_matrix((A_loc.shape[0], n_slack))], format="csr")
            lo.append(np.zeros(n_slack))
            hi.append(np.full(n_slack, np.inf))
            P = sp.block_diag([P, SLACK_L2 * sp.identity(n_slack)], format="csc")
        else:
            A = sp.vstack([A_loc, coup], format="csc")
    else:
        A = A_loc.tocsc()
        n_slack = 0
    q = np.concatenate([qps[p].q for p in members] + [np.full(n_slack, SLACK_L1)])
    return CentralQP(
        P=P,
        q=q,
        A=A,
        l=np.concatenate(lo),
        u=np.concatenate(hi),
        members=members,
        slices=slices,
        n_local_rows=A_loc.shape[0],
        const=float(sum(qps[p].const for p in members)),
        n_slack=n_slack,
    )


@dataclass
class CentralResult:
    """Per-vessel solutions, the subgraph cost J_Gs of (5.2), status and solve time."""

    z: dict[str, np.ndarray]
    cost: float
    ok: bool
    status: str
    solve_time_s: float
    qp: QPResult
    #: the largest coupling-row slack σ of the softened problem (m; 0 for the exact problem)
    max_slack_m: float = 0.0


class CentralSolver:
    """Solves (5.1)–(5.5) per subgraph; one warm OSQP workspace per membership/edge set (the 32 most recent)."""

    def __init__(self, safety_distance_m: float, pass_bias_rad: float = 0.0) -> None:
        self.safety_distance_m = float(safety_distance_m)
        self.pass_bias_rad = float(pass_bias_rad)
        self._cache = WorkspaceCache()

    def solve(self, qps: dict[str, LocalQP], edges: list[tuple[str, str]], soft: bool = False) -> CentralResult:
        """Build and solve the subgraph QP; the cost is Σ_p J_p(z_p) (5.2) (without the slack
        penalty of the softened problem, ``soft``)."""
        t0 = time.perf_counter()
        cq = build_central_qp(qps, edges, self.safety_distance_m, self.pass_bias_rad, soft=soft)
        key = (tuple(cq.members), tuple(edges), soft)
        wq = self._cache.get(key)
        wq.load(cq.P, cq.q, cq.A, cq.l, cq.u)
        res = wq.solve()
        z = {p: res.x[cq.slices[p]] for p in cq.members}
        cost = float(sum(qps[p].cost(z[p]) for p in cq.members)) if res.ok else float("nan")
        slack = float(np.max(res.x[len(res.x) - cq.n_slack:], initial=0.0)) if res.ok and cq.n_slack else 0.0
        return CentralResult(z=z, cost=cost, ok=res.ok, status=res.status, solve_time_s=time.perf_counter() - t0, qp=res,
                             max_slack_m=max(slack, 0.0))

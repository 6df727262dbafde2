"""The subgraph problem of the RDMPC branch & bound, (6.29): tightened vessel QPs with one shared
bound-level vector a (SOS1 over the grid Z) and the tightened coupling rows.

Both the centralized node solve (:mod:`waterborne.control.robust.rdmpc`) and the distributed
node relaxations (:mod:`waterborne.control.robust.node_admm`) build on it.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

from waterborne.control.fleet.messages import LocalQP
from waterborne.control.fleet.tracking import STATE_SCALE
from waterborne.control.fleet.warm_qp import coupling_rows, edge_directions
from waterborne.control.robust.bnb import MIQP, SOS1Set
from waterborne.control.robust.tube import BoundGrid, TubeWidths
from waterborne.vessel import NU, NX, U

@dataclass
class RobustLocalQP(LocalQP):
    """A vessel's tightened QP over (z, â): the :class:`LocalQP` of its tracking problem with
    ``n_b`` bound-selection columns appended (module docstring, step 2).

    ``Az``/``Aa``: the row blocks acting on z and on a, Aa = t_rows Zᵀ (rank one: a enters
    only through z = Z·a); ``n_z``: the size of z; ``tube``: the
    widths per unit z; ``nominal``: the seed states x⁰(i), i = 0..Np.
    """

    Az: sp.csr_matrix = None
    Aa: sp.csr_matrix = None
    t_rows: np.ndarray | None = None
    n_z: int = 0
    tube: TubeWidths | None = None
    nominal: np.ndarray | None = None
    grid: BoundGrid | None = None
    penalty: float = 0.0


def tighten(qp: LocalQP, tw: TubeWidths, tau_scale: np.ndarray, grid: BoundGrid, Np: int) -> RobustLocalQP:
    """The tightened rows of a tracking QP (layout of :class:`TrackingPlanner`).

    Rows: the NX·Np dynamics equalities (unchanged), then per input row (i, j) the pair
    Δw_j(i) + (w_τ(i, j)/τ_max,j) Z·a ≤ hi and Δw_j(i) − (…) Z·a ≥ lo (6.26)–(6.27), then per
    speed row (i, k) the same with w_ν(i, k)/σ_k on the scaled Δν (6.25).
    """
    A = sp.csr_matrix(qp.A)
    nb = grid.size
    n0 = qp.n
    n_dyn = NX * Np
    n_in = NU * Np
    n_sp = 3 * Np
    if A.shape[0] != n_dyn + n_in + n_sp:
        raise ValueError(f"tighten: unexpected row layout {A.shape[0]} rows for Np = {Np}")
    t_in = (tw.input / tau_scale[None, :]).ravel()  # (Np·NU,) rows i = 0..Np−1
    t_sp = (tw.state[1:, U:] / STATE_SCALE[None, U:]).ravel()  # (Np·3,) rows i = 1..Np
    t = np.concatenate([t_in, t_sp])
    body = A[n_dyn:]
    Z = grid.Z
    Aa_t = sp.csr_matrix(np.outer(t, Z))
    Az = sp.vstack([A[:n_dyn], body, body], format="csr")
    Aa = sp.vstack([sp.csr_matrix((n_dyn, nb)), Aa_t, -Aa_t], format="csr")
    lo_b, hi_b = qp.l[n_dyn:], qp.u[n_dyn:]
    l = np.concatenate([qp.l[:n_dyn], np.full(lo_b.size, -np.inf), lo_b])
    u = np.concatenate([qp.u[:n_dyn], hi_b, np.full(hi_b.size, np.inf)])
    P = sp.block_diag([qp.P, sp.csc_matrix((nb, nb))], format="csc")
    sel = sp.hstack([qp.pos_sel, sp.csr_matrix((qp.pos_sel.shape[0], nb))], format="csr")
    return RobustLocalQP(
        P=P, q=np.concatenate([qp.q, np.zeros(nb)]), A=sp.hstack([Az, Aa], format="csc"), l=l, u=u,
        pos_sel=sel, pos_off=qp.pos_off.copy(), const=qp.const,
        Az=Az, Aa=Aa, t_rows=np.concatenate([np.zeros(n_dyn), t, -t]), n_z=n0, tube=tw, grid=grid,
    )  # fmt: skip


@dataclass
class GroupProblem:
    """Problem 2 of one subgraph as an :class:`MIQP` over (z_p for p in members, a, z̄).

    z̄ = Z·a is an auxiliary column (one equality row): every tightened row depends on a only
    through z̄, so each row carries one coefficient instead of n_b (a sparser KKT system).
    """

    miqp: MIQP
    members: list[str]
    slices: dict[str, slice]
    a_slice: slice
    edges: list[tuple[str, str]]
    C: dict[tuple[str, str], np.ndarray]
    buffers: dict[tuple[str, str], np.ndarray]  # (b_p + b_q)(i) per unit z, metres
    safety_distance_m: float = 0.0  # D_s as planned (with the planning margin)
    required_distance_m: float = 0.0  # D_s the applied plans must keep


def build_group_problem(
    qps: dict[str, RobustLocalQP],
    edges: list[tuple[str, str]],
    safety_distance_m: float,
    Q_p: float,
    pass_bias_rad: float = 0.0,
    required_distance_m: float | None = None,
) -> GroupProblem:
    """Stack the tightened vessel QPs with one shared a and the tightened coupling rows (6.29)."""
    members = list(qps)
    grid = qps[members[0]].grid
    nb = grid.size
    slices, off = {}, 0
    for p in members:
        slices[p] = slice(off, off + qps[p].n_z)
        off += qps[p].n_z
    a_sl = slice(off, off + nb)
    iz = off + nb  # the z̄ column
    n = iz + 1
    Pz = sp.block_diag([sp.csc_matrix(qps[p].P)[: qps[p].n_z, : qps[p].n_z] for p in members] + [sp.csc_matrix((nb + 1, nb + 1))], format="csc")
    q = np.concatenate([qps[p].q[: qps[p].n_z] for p in members] + [-Q_p * grid.P, [0.0]])
    rows = []
    lo, hi = [], []
    for p in members:
        Qp = qps[p]
        m = Qp.Az.shape[0]
        left = sp.csr_matrix((m, slices[p].start))
        right = sp.csr_matrix((m, off - slices[p].stop + nb))
        rows.append(sp.hstack([left, Qp.Az, right, sp.csr_matrix(Qp.t_rows[:, None])], format="csr"))
        lo.append(Qp.l)
        hi.append(Qp.u)
    Cs, bufs = {}, {}
    for p, qv in edges:
        Qp, Qq = qps[p], qps[qv]
        _, C = edge_directions(Qp.seed_positions, Qq.seed_positions, safety_distance_m, pass_bias_rad)
        Sp = sp.csr_matrix(Qp.pos_sel)[:, : Qp.n_z]
        Sq = sp.csr_matrix(Qq.pos_sel)[:, : Qq.n_z]
        blk = coupling_rows(C, Sp, Sq).tocoo()
        Np = C.shape[0]
        buf = Qp.tube.coupling(C) + Qq.tube.coupling(C)
        cols = np.where(blk.col < Qp.n_z, blk.col + slices[p].start, blk.col - Qp.n_z + slices[qv].start)
        r = np.concatenate([blk.row, np.arange(Np)])
        c = np.concatenate([cols, np.full(Np, iz)])
        v = np.concatenate([blk.data, -buf])
        rows.append(sp.csr_matrix((v, (r, c)), shape=(Np, n)))
        lo.append(safety_distance_m - np.einsum("ij,ij->i", C, Qp.seed_positions - Qq.seed_positions))
        hi.append(np.full(Np, np.inf))
        Cs[(p, qv)] = C
        bufs[(p, qv)] = buf
    link = np.zeros((1, n))
    link[0, a_sl] = -grid.Z
    link[0, iz] = 1.0
    rows.append(sp.csr_matrix(link))  # z̄ − Z·a = 0
    lo.append([0.0])
    hi.append([0.0])
    A = sp.vstack(rows, format="csc")
    const = float(sum(qps[p].const for p in members)) + Q_p
    miqp = MIQP(Pz, q, A, np.concatenate(lo), np.concatenate(hi), [SOS1Set(np.arange(a_sl.start, a_sl.stop), grid.P)], const)
    req = safety_distance_m if required_distance_m is None else float(required_distance_m)
    return GroupProblem(miqp, members, slices, a_sl, list(edges), Cs, bufs, float(safety_distance_m), req)



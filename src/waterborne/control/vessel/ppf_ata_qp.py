"""The vessel-local QP of PPF-ATA, (4.27)–(4.29), with every binary fixed.

For fixed binaries (the switching index of (4.21)–(4.22) and one obstacle face per stage
of (4.29g)–(4.29k)) the MPC problem of one step is a convex QP in OSQP form

    min ½ zᵀPz + qᵀz   s.t.  l ≤ Az ≤ u.

Decision vector z, per prediction stage (i = 0 … Np−1 for inputs, i+1 for states):

    Δu(i) (3)      input deviation from the seed, u = u⁰ + Δu (3.14)
    Δx(i+1) (6)    state deviation from the seed, x = x⁰ + Δx (3.13)
    s_l(i+1), v_l(i+1), a_l(i)   the lower-level double integrator (4.7)
    e(i+1) (3)     the tracking error vector (4.20) in the frame the switch selects (4.22)
    σ (1, last)    the largest planned excursion to the outside of a turn just past its
                   waypoint (our addition, below)

Cost (4.28): ‖e‖²_{w4} + ‖Δu‖²_{w5} + ‖ν‖²_{w6 M/2} + ‖s_l − s^r‖²_{w7}, with ν = ν⁰ + Δν,
plus w_o σ².
``Δu`` is the argmin variable of (4.27): the deviation from the seed, i.e. from the shifted
previous plan, which is how the thesis penalises changes of the input sequence.

Constraint rows (in this order):

    dynamics   Δx(i+1) = A(i)Δx(i) + B(i)Δu(i), Δx(0) = 0          (4.29a), (4.29d), (3.18)
    lower lvl  (4.7) from x_s,l(k)
    errors a   e(i) = G_j pose(i) + h_j − [s_l, 0, 0]  (frame j)     (4.20)
    errors b   e(i) = G_j+1 pose(i) + h_j+1 − [s_l, 0, 0]           (4.23)–(4.26)
    τ box      τ_min ≤ u⁰ + Δu ≤ τ_max                                (4.29e)
    ν box      ν_min ≤ ν⁰ + Δν ≤ ν_max                                (4.29f)
    v_l box    0 ≤ v_l ≤ u_max
    switch     x_pj(i) ≤ l_j (stages in frame j) or ≥ l_j (in j+1)   (4.21), and, when a
               switch is planned inside the horizon (m < Np), the along-track trust region
               |t_j·Δr(i)| ≤ R_tr of the linearisation (same row)
    outside a  o_j·r(i) + c_j ≤ σ for stages in frame j within the overshoot window of its
               first waypoint (the turn from segment j−1 into j)
    outside b  o_j+1·r(i) + c_j+1 ≤ σ for stages in frame j+1 within its window
    obstacles  4 rows per obstacle slot per stage, a_f·r(i) ≥ b_f + d_s for the chosen face (4.29g–k)
    traffic    1 row per traffic slot per stage, C(i)·(r(i) − r_q(i)) ≥ D(i): the distance to a
               predicted non-cooperative vessel q linearised at the seed as between AGVs (3.19),
               d⁰ + C Δr_p ≥ D with r_q known (Δr_q = 0); convex, not branched
               (:mod:`waterborne.guidance.colregs`, docs/traffic.md)

The "outside" rows are our addition to (4.27)–(4.29). With the symmetric cost ‖e_y‖² the
optimum of (4.28) spreads a turn around the predicted switch: the vessel swings wide before
the waypoint, cuts inside, and crosses the new segment to the outside of the turn (measured
1.4 m on the Table 4.1 route). o·r + c is the cross-track error y_pj towards the outside of
the turn into segment j (o = −sgn(ψ_j − ψ_j−1)·(−sin ψ_j, cos ψ_j)); bounding it by the
heavily weighted slack σ (σ ≥ 0 needs no row: a negative σ only tightens the rows and
costs w_o σ²) makes the planned trajectory approach each new segment from the inside, as
Figure 4.5c intends, while the QP stays feasible when the plant is already outside. The
window is the seed's along-track position x_pj ≤ L_o (``overshoot_window_m``).

A binary choice only moves bounds: the "errors a/b" rows of a stage are equalities for the
frame the switch selects and free (±∞) for the other; a face row is active or free. So the
sparsity and values of A are the same for every binary choice of a step, and the structured
search of :mod:`waterborne.control.vessel.ppf_ata` re-solves with new bounds only (no new
factorisation).

Units: z is in Froude model-scale units (the weights (4.31) are the thesis's model-scale
numbers); :attr:`LocalQP.z_scale` gives the full-scale value of one unit of each entry and
``pos_sel @ z + pos_off`` the predicted positions in full-scale metres.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import scipy.sparse as sp

from waterborne.scenario.settings import MPCWeights
from waterborne.vessel.model import NU, NX, PSI, U, X, Y
from waterborne.vessel.scaling import FroudeScale

INF = np.inf
#: Quantities of the state and input entries, for Froude scaling.
STATE_QUANTITIES = ("length", "length", "angle", "speed", "speed", "yaw_rate")
INPUT_QUANTITIES = ("force", "force", "moment")


@dataclass
class StepProblem:
    """Everything one step's QP depends on, full scale SI (the layout scales).

    ``frame_a`` / ``frame_b``: (G (3,3), h (3,)) error maps of (4.20) for segment j and
    j+1 (``frame_b`` None on the last segment); ``switch_row``: (t (2,), l_j − t·w_j) so
    that x_pj(i) − l_j = t·r(i) − bound; ``obstacles``: list of (A (4,2), b (4,)) half-planes
    of the enlarged rectangles (inside ⇔ A r < b) in the slots of the layout.
    ``outside``: per frame (j, j+1) None or (o (2,), c, window (Np,) bool): the outside
    excursion o·r + c of stage i+1 is bounded by σ where ``window[i]`` (and the stage is in
    that frame).
    """

    seed_x: np.ndarray  # (Np+1, 6)
    seed_u: np.ndarray  # (Np, 3)
    A: np.ndarray  # (Np, 6, 6)
    B: np.ndarray  # (Np, 6, 3)
    s_l0: float
    v_l0: float
    s_ref: np.ndarray  # (Np,)
    frame_a: tuple[np.ndarray, np.ndarray]
    frame_b: tuple[np.ndarray, np.ndarray] | None
    switch_row: tuple[np.ndarray, float]
    obstacles: list[tuple[np.ndarray, np.ndarray]] = field(default_factory=list)
    outside: tuple = (None, None)
    #: per traffic slot (C (Np, 2), rhs (Np,)): C(i)·r(i) ≥ rhs(i) in full-scale metres,
    #: rhs = D(i) + C(i)·r_q(i) (3.19) for a predicted traffic position r_q(i)
    traffic: list[tuple[np.ndarray, np.ndarray]] = field(default_factory=list)
    #: (3,) full-scale ν or None: the linearisation error e = ν_F(1) − ν_lin(1) of the first
    #: stage expected at the solution (the nonlinear map minus the linear prediction); the ν box
    #: of stage 1 is shifted by −e so that ν_lin(1) + e keeps the box (:meth:`PPFATAVessel._relinearize`)
    nu_error_1: np.ndarray | None = None


@dataclass
class LocalQP:
    """One vessel's QP with its binaries fixed, OSQP form (model-scale z)."""

    P: sp.csc_matrix  # upper triangle
    q: np.ndarray
    A: sp.csc_matrix
    l: np.ndarray
    u: np.ndarray
    pos_sel: sp.csc_matrix  # (2Np, nz)
    pos_off: np.ndarray  # (2Np,) full-scale metres: r = pos_sel @ z + pos_off, [x1, y1, x2, y2, ...]
    z_scale: np.ndarray  # (nz,)
    layout: "QPLayout"
    switch_index: int  # m: stages 1..m in frame j, m+1..Np in frame j+1 (Np: no switch)
    faces: dict[tuple[int, int], int]  # (slot, stage i-1) -> face index 0..3
    constant: float = 0.0  # cost terms independent of z

    def inputs(self, z: np.ndarray, seed_u: np.ndarray) -> np.ndarray:
        """Full-scale τ(i|k) = u⁰ + Δu, (Np, 3)."""
        return self.layout.inputs(z, seed_u)


class QPLayout:
    """Index arithmetic, the fixed sparsity pattern and the value assembly of the local QP.

    Build once per (horizon, obstacle slots, weights, mass matrix, limits); then
    :meth:`assemble` fills values for a step and :meth:`bounds` the bounds for a choice of
    binaries.
    """

    def __init__(
        self,
        horizon: int,
        ts: float,
        scale: FroudeScale,
        mass_matrix: np.ndarray,
        nu_min: np.ndarray,
        nu_max: np.ndarray,
        tau_min: np.ndarray,
        tau_max: np.ndarray,
        u_max: float,
        weights: MPCWeights = MPCWeights(),
        n_obstacle_slots: int = 0,
        trust_radius_m: float = INF,
        n_traffic_slots: int = 0,
    ) -> None:
        Np = self.Np = int(horizon)
        self.trust_radius = float(trust_radius_m) / scale.factor("length")
        self.n_slots = int(n_obstacle_slots)
        self.n_traffic = int(n_traffic_slots)
        self.scale = scale
        self.sx = np.array([scale.factor(q) for q in STATE_QUANTITIES])
        self.su = np.array([scale.factor(q) for q in INPUT_QUANTITIES])
        self.L = scale.factor("length")
        self.V = scale.factor("speed")
        self.ts = float(ts) / scale.factor("time")  # model-scale T_s
        self.M = np.asarray(mass_matrix, float) / scale.factor("mass")  # model-scale M (entries: mass, mass·length, inertia)
        # M = [[m11, 0, 0], [0, m22, m23], [0, m32, m33]]: m23 scales as mass·length, m33 as inertia
        self.M[1, 2] = mass_matrix[1, 2] / scale.factor("mass_length")
        self.M[2, 1] = mass_matrix[2, 1] / scale.factor("mass_length")
        self.M[2, 2] = mass_matrix[2, 2] / scale.factor("inertia")
        self.nu_min = np.asarray(nu_min, float) / self.sx[3:]
        self.nu_max = np.asarray(nu_max, float) / self.sx[3:]
        self.tau_min = np.asarray(tau_min, float) / self.su
        self.tau_max = np.asarray(tau_max, float) / self.su
        self.u_max = float(u_max) / self.V
        self.weights = weights
        # variable offsets
        self.o_du, self.o_dx = 0, 3 * Np
        self.o_sl, self.o_vl, self.o_al = 9 * Np, 10 * Np, 11 * Np
        self.o_e = 12 * Np
        self.o_sg = 15 * Np
        self.nz = 15 * Np + 1
        # row offsets
        self.r_dyn, self.r_di, self.r_ea, self.r_eb = 0, 6 * Np, 8 * Np, 11 * Np
        self.r_tau, self.r_nu, self.r_vl, self.r_sw = 14 * Np, 17 * Np, 20 * Np, 21 * Np
        self.r_ov = (22 * Np, 23 * Np)
        self.r_obs = 24 * Np
        self.r_trf = 24 * Np + 4 * self.n_slots * Np
        self.nrows = self.r_trf + self.n_traffic * Np
        self._build_pattern()
        self._build_cost()

    # ------------------------------------------------------------------ indices
    def du(self, i: int, c: int) -> int:
        return self.o_du + 3 * i + c

    def dx(self, i: int, c: int) -> int:
        """Δx(i+1) entry c."""
        return self.o_dx + 6 * i + c

    @property
    def z_scale(self) -> np.ndarray:
        Np = self.Np
        zs = np.ones(self.nz)
        zs[self.o_du : self.o_dx] = np.tile(self.su, Np)
        zs[self.o_dx : self.o_sl] = np.tile(self.sx, Np)
        zs[self.o_sl : self.o_vl] = self.L
        zs[self.o_vl : self.o_al] = self.V
        zs[self.o_al : self.o_e] = self.scale.factor("acceleration")
        zs[self.o_e : self.o_sg] = np.tile([self.L, self.L, 1.0], Np)
        zs[self.o_sg] = self.L
        return zs

    # ------------------------------------------------------------------ pattern
    def _build_pattern(self) -> None:
        """The fixed sparsity pattern of A as a CSC index, and the constant part of its values.

        Entries in the row order of the module docstring: the equality rows
        (:meth:`_equality_entries`), then the inequality rows (:meth:`_inequality_entries`);
        their values from :meth:`_constant_values` (A(i), B(i) and the frame and face
        coefficients are filled per step by :meth:`assemble`).
        """
        rows: list[np.ndarray] = []
        cols: list[np.ndarray] = []
        self._equality_entries(rows, cols)
        self._inequality_entries(rows, cols)
        r = np.concatenate(rows)
        c = np.concatenate(cols)
        order = np.lexsort((r, c))
        self._coo_rows, self._coo_cols = r, c
        self._order = order
        indptr = np.zeros(self.nz + 1, dtype=np.int64)
        np.add.at(indptr, c + 1, 1)
        self._indptr = np.cumsum(indptr)
        self._indices = r[order].astype(np.int64)
        if np.any((np.diff(c[order]) == 0) & (np.diff(r[order]) == 0)):
            raise AssertionError("duplicate entries in the QP pattern")
        self._vals0 = self._constant_values(r.shape[0])

    def _equality_entries(self, rows: list[np.ndarray], cols: list[np.ndarray]) -> None:
        """(row, column) of the equality rows, appended block by block:

        * dynamics (3.18), (4.29a): +I on Δx(i+1), −A(i) on Δx(i) (i ≥ 1), −B(i) on Δu(i);
        * lower level (4.7): row 2i s(i+1) − s(i) − T_s v(i) − T_s²/2 a(i), row 2i+1
          v(i+1) − v(i) − T_s a(i);
        * error rows (4.20) of frames j and j+1: e − G Δpose + s_l (3 rows per stage).
        """
        Np = self.Np
        ar = np.arange
        i6 = ar(Np)[:, None] * 6 + ar(6)[None, :]
        rows.append(self.r_dyn + i6.ravel())
        cols.append(self.o_dx + i6.ravel())
        self.k_dyn_I = (0, Np * 6)
        ii, rr, cc = np.meshgrid(ar(1, Np), ar(6), ar(6), indexing="ij")
        rows.append((self.r_dyn + 6 * ii + rr).ravel())
        cols.append((self.o_dx + 6 * (ii - 1) + cc).ravel())
        ii, rr, cc = np.meshgrid(ar(Np), ar(6), ar(3), indexing="ij")
        rows.append((self.r_dyn + 6 * ii + rr).ravel())
        cols.append((self.o_du + 3 * ii + cc).ravel())
        for i in range(Np):
            r0 = self.r_di + 2 * i
            rows.append(np.array([r0, r0, r0 + 1, r0 + 1]))
            cols.append(np.array([self.o_sl + i, self.o_al + i, self.o_vl + i, self.o_al + i]))
            if i >= 1:
                rows.append(np.array([r0, r0, r0 + 1]))
                cols.append(np.array([self.o_sl + i - 1, self.o_vl + i - 1, self.o_vl + i - 1]))
        for base in (self.r_ea, self.r_eb):
            for i in range(Np):
                r0 = base + 3 * i
                e0 = self.o_e + 3 * i
                dxx, dxy, dxp = self.dx(i, X), self.dx(i, Y), self.dx(i, PSI)
                rows.append(np.array([r0, r0, r0, r0, r0 + 1, r0 + 1, r0 + 1, r0 + 2, r0 + 2]))
                cols.append(np.array([e0, dxx, dxy, self.o_sl + i, e0 + 1, dxx, dxy, e0 + 2, dxp]))

    def _inequality_entries(self, rows: list[np.ndarray], cols: list[np.ndarray]) -> None:
        """(row, column) of the inequality rows, appended block by block: the τ box on Δu
        (4.29e), the ν box on Δν (4.29f), the v_l box, the switch / trust-region rows on
        Δr(i) (4.21), the two outside-excursion blocks o·Δr(i) − σ, and the four face rows
        a_f·Δr(i) per obstacle slot (4.29g)–(4.29k)."""
        Np = self.Np
        ar = np.arange
        rows.append(self.r_tau + ar(3 * Np))
        cols.append(self.o_du + ar(3 * Np))
        rows.append(self.r_nu + ar(3 * Np))
        cols.append(np.array([self.dx(i, U + c) for i in range(Np) for c in range(3)]))
        rows.append(self.r_vl + ar(Np))
        cols.append(self.o_vl + ar(Np))
        rows.append(np.repeat(self.r_sw + ar(Np), 2))
        cols.append(np.array([self.dx(i, c) for i in range(Np) for c in (X, Y)]))
        for base in self.r_ov:
            rows.append(np.repeat(base + ar(Np), 3))
            cols.append(np.array([k for i in range(Np) for k in (self.dx(i, X), self.dx(i, Y), self.o_sg)]))
        for s in range(self.n_slots):
            for f in range(4):
                base = self.r_obs + (4 * s + f) * Np
                rows.append(np.repeat(base + ar(Np), 2))
                cols.append(np.array([self.dx(i, c) for i in range(Np) for c in (X, Y)]))
        for s in range(self.n_traffic):
            rows.append(np.repeat(self.r_trf + s * Np + ar(Np), 2))
            cols.append(np.array([self.dx(i, c) for i in range(Np) for c in (X, Y)]))

    def _constant_values(self, n: int) -> np.ndarray:
        """The values of the ``n`` pattern entries that do not change between steps, in entry
        order, and the offsets (``_k_A``, ``_k_B``, ``_k_err``, ``_k_sw``, ``_k_ov``, ``_k_obs``)
        where :meth:`assemble` writes the rest: +1 on Δx(i+1); the lower level's −T_s, −T_s²/2
        and ±1 (4.7); in the error rows +1 on e, +1 on s_l, −1 on Δψ (the G entries per step);
        +1 in the τ, ν and v_l boxes; −1 on σ in the outside rows."""
        Np = self.Np
        vals = np.zeros(n)
        pos = 0
        vals[pos : pos + 6 * Np] = 1.0
        pos += 6 * Np
        self._k_A = (pos, pos + 36 * (Np - 1))
        pos += 36 * (Np - 1)
        self._k_B = (pos, pos + 18 * Np)
        pos += 18 * Np
        ts = self.ts
        for i in range(Np):
            vals[pos : pos + 4] = [1.0, -ts * ts / 2.0, 1.0, -ts]
            pos += 4
            if i >= 1:
                vals[pos : pos + 3] = [-1.0, -ts, -1.0]
                pos += 3
        self._k_err = []
        for _base in (0, 1):
            ks = []
            for _i in range(Np):
                # e_s, −G00, −G01, +1 (s_l), e_y, −G10, −G11, e_ψ, −1
                vals[pos : pos + 9] = [1.0, 0.0, 0.0, 1.0, 1.0, 0.0, 0.0, 1.0, -1.0]
                ks.append(pos)
                pos += 9
            self._k_err.append(np.array(ks))
        vals[pos : pos + 3 * Np] = 1.0
        pos += 3 * Np
        vals[pos : pos + 3 * Np] = 1.0
        pos += 3 * Np
        vals[pos : pos + Np] = 1.0
        pos += Np
        self._k_sw = pos
        pos += 2 * Np
        self._k_ov = []
        for _f in range(2):
            self._k_ov.append(pos)
            vals[pos + 2 : pos + 3 * Np : 3] = -1.0
            pos += 3 * Np
        self._k_obs = []
        for _s in range(self.n_slots):
            for _f in range(4):
                self._k_obs.append(pos)
                pos += 2 * Np
        self._k_trf = []
        for _s in range(self.n_traffic):
            self._k_trf.append(pos)
            pos += 2 * Np
        assert pos == n
        return vals

    def _build_cost(self) -> None:
        Np, w = self.Np, self.weights
        w6M = np.diag(w.w6) @ self.M  # ½νᵀ(w6 M)ν ⇒ Hessian w6 M (symmetrised)
        w6M = 0.5 * (w6M + w6M.T)
        self._w6M = w6M
        P = sp.lil_matrix((self.nz, self.nz))
        for i in range(Np):
            for c in range(3):
                P[self.du(i, c), self.du(i, c)] = 2.0 * w.w5[c]
                P[self.o_e + 3 * i + c, self.o_e + 3 * i + c] = 2.0 * w.w4[c]
            for a in range(3):
                for b in range(a, 3):
                    if w6M[a, b] != 0.0:
                        P[self.dx(i, U + a), self.dx(i, U + b)] = w6M[a, b]
            P[self.o_sl + i, self.o_sl + i] = 2.0 * w.w7
        P[self.o_sg, self.o_sg] = 2.0 * w.w_overshoot
        self.P = sp.csc_matrix(P)

    # ------------------------------------------------------------------ values
    def scaled_jacobians(self, A: np.ndarray, B: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """A_m = S_x⁻¹ A S_x, B_m = S_x⁻¹ B S_u: the incremental model (3.18) in model units."""
        Am = A * (self.sx[None, None, :] / self.sx[None, :, None])
        Bm = B * (self.su[None, None, :] / self.sx[None, :, None])
        return Am, Bm

    def assemble(self, prob: StepProblem) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray, float]:
        """Values for one step: (A data in CSC order, q, l_base, u_base, rhs info, constant).

        ``l_base``/``u_base`` have every binary-dependent row free; :meth:`bounds` fixes them.
        """
        Np, L = self.Np, self.L
        Am, Bm = self.scaled_jacobians(prob.A, prob.B)
        vals = self._vals0.copy()
        a0, a1 = self._k_A
        vals[a0:a1] = -Am[1:].ravel()
        b0, b1 = self._k_B
        vals[b0:b1] = -Bm.ravel()
        frames = [prob.frame_a, prob.frame_b]
        for f, fr in enumerate(frames):
            if fr is None:
                continue
            G = fr[0]
            ks = self._k_err[f]
            vals[ks + 1] = -G[0, 0]
            vals[ks + 2] = -G[0, 1]
            vals[ks + 5] = -G[1, 0]
            vals[ks + 6] = -G[1, 1]
        t = prob.switch_row[0]
        vals[self._k_sw : self._k_sw + 2 * Np] = np.tile(t, Np)
        for s, (Ah, _bh) in enumerate(prob.obstacles[: self.n_slots]):
            for f in range(4):
                k0 = self._k_obs[4 * s + f]
                # outside through face f ⇔ A_f r ≥ b_f (the row reversed): row −A_f r ≤ −b_f
                vals[k0 : k0 + 2 * Np] = np.tile(Ah[f], Np)
        for s, (Ct, _rhs) in enumerate(prob.traffic[: self.n_traffic]):
            k0 = self._k_trf[s]
            vals[k0 : k0 + 2 * Np] = np.asarray(Ct, float).ravel()
        self.ov_rhs, self.ov_window = [None, None], [None, None]
        for f, od in enumerate(prob.outside):
            if od is None:
                continue
            o, c, window = od
            k0 = self._k_ov[f]
            vals[k0 : k0 + 3 * Np : 3] = o[0]
            vals[k0 + 1 : k0 + 3 * Np : 3] = o[1]
            # o·(r⁰ + L Δr) + c ≤ L σ  ⇔  o·Δr − σ ≤ −(o·r⁰ + c)/L
            self.ov_rhs[f] = -(prob.seed_x[1:, :2] @ o + c) / L
            self.ov_window[f] = np.asarray(window, bool)
        data = vals[self._order]

        # linear cost and the seed quantities in model units
        xs = prob.seed_x[1:] / self.sx  # (Np, 6), states at stages 1..Np
        nu0 = xs[:, U : U + 3]
        q = np.zeros(self.nz)
        w = self.weights
        q[self.o_dx : self.o_sl].reshape(Np, NX)[:, U : U + 3] = nu0 @ self._w6M.T
        s_ref = np.asarray(prob.s_ref, float) / L
        q[self.o_sl : self.o_sl + Np] = -2.0 * w.w7 * s_ref
        const = float(np.sum(0.5 * np.einsum("ij,jk,ik->i", nu0, self._w6M, nu0)) + w.w7 * np.sum(s_ref**2))

        l = np.full(self.nrows, -INF)
        u = np.full(self.nrows, INF)
        l[self.r_dyn : self.r_dyn + 6 * Np] = 0.0
        u[self.r_dyn : self.r_dyn + 6 * Np] = 0.0
        s0, v0 = prob.s_l0 / L, prob.v_l0 / self.V
        di = np.zeros(2 * Np)
        di[0] = s0 + self.ts * v0
        di[1] = v0
        l[self.r_di : self.r_di + 2 * Np] = di
        u[self.r_di : self.r_di + 2 * Np] = di
        u0 = prob.seed_u / self.su
        l[self.r_tau : self.r_tau + 3 * Np] = (self.tau_min[None, :] - u0).ravel()
        u[self.r_tau : self.r_tau + 3 * Np] = (self.tau_max[None, :] - u0).ravel()
        l[self.r_nu : self.r_nu + 3 * Np] = (self.nu_min[None, :] - nu0).ravel()
        u[self.r_nu : self.r_nu + 3 * Np] = (self.nu_max[None, :] - nu0).ravel()
        if prob.nu_error_1 is not None:
            e1 = np.asarray(prob.nu_error_1, float) / self.sx[U:]
            l[self.r_nu : self.r_nu + 3] -= e1
            u[self.r_nu : self.r_nu + 3] -= e1
        l[self.r_vl : self.r_vl + Np] = 0.0
        u[self.r_vl : self.r_vl + Np] = self.u_max
        # traffic rows (3.19): C·(r⁰ + L Δr) ≥ rhs  ⇔  C·Δr ≥ (rhs − C·r⁰)/L (free in an unused slot)
        for s, (Ct, rhs) in enumerate(prob.traffic[: self.n_traffic]):
            Ct = np.asarray(Ct, float)
            r0 = self.r_trf + s * Np
            l[r0 : r0 + Np] = (np.asarray(rhs, float) - np.einsum("ij,ij->i", Ct, prob.seed_x[1:, :2])) / L
        # error-row right-hand sides per frame: e + (−G) Δpose + [s_l,0,0] = G pose⁰ + h
        pose0 = np.column_stack([xs[:, X], xs[:, Y], xs[:, PSI]])
        self.err_rhs = []
        for fr in frames:
            if fr is None:
                self.err_rhs.append(None)
                continue
            G, h = fr
            hm = np.array([h[0] / L, h[1] / L, h[2]])
            self.err_rhs.append((pose0 @ G.T + hm).ravel())
        t, bound = prob.switch_row
        self.sw_rhs = bound / L - xs[:, [X, Y]] @ t  # t·Δr(i) ≤ / ≥ this
        self._has_switch = prob.frame_b is not None
        self.obs_rhs = []
        for Ah, bh in prob.obstacles[: self.n_slots]:
            # face f active: A_f (r⁰ + Δr) ≥ b_f  ⇔  A_f Δr ≥ b_f − A_f r⁰ (outside through face f)
            self.obs_rhs.append(bh[None, :] / L - xs[:, [X, Y]] @ Ah.T)  # (Np, 4)
        return data, q, l, u, pose0, const

    def bounds(
        self, l: np.ndarray, u: np.ndarray, switch_index: int, faces: dict[tuple[int, int], int]
    ) -> tuple[np.ndarray, np.ndarray]:
        """Bounds for a binary choice (after :meth:`assemble` of the same step).

        ``switch_index`` m: stages 1..m use frame j (b_p = 1 of (4.21)), m+1..Np frame j+1.
        ``faces``: (slot, i) -> f, the face the stage-(i+1) position lies beyond.
        """
        Np = self.Np
        l = l.copy()
        u = u.copy()
        ra, rb = self.err_rhs
        m = Np if rb is None else int(switch_index)
        ka = slice(self.r_ea, self.r_ea + 3 * m)
        l[ka] = ra[: 3 * m]
        u[ka] = ra[: 3 * m]
        if m < Np:
            kb = slice(self.r_eb + 3 * m, self.r_eb + 3 * Np)
            l[kb] = rb[3 * m :]
            u[kb] = rb[3 * m :]
        if self.sw_rhs is not None:
            sw = self.sw_rhs
            lo = np.full(Np, -INF)
            hi = np.full(Np, INF)
            if self._has_switch:
                hi[:m] = sw[:m]
                lo[m:] = sw[m:]
                if m < Np:  # a switch planned inside the horizon: trust region of the linearisation
                    lo = np.maximum(lo, -self.trust_radius)
                    hi = np.minimum(hi, self.trust_radius)
            l[self.r_sw : self.r_sw + Np] = lo
            u[self.r_sw : self.r_sw + Np] = hi
        for f, (i0, i1) in enumerate(((0, m), (m, Np))):
            rhs, window = self.ov_rhs[f], self.ov_window[f]
            if rhs is None:
                continue
            idx = np.arange(i0, i1)
            idx = idx[window[idx]]
            u[self.r_ov[f] + idx] = rhs[idx]
        for (s, i), f in faces.items():
            r = self.r_obs + (4 * s + f) * Np + i
            l[r] = self.obs_rhs[s][i, f]
        return l, u

    # ------------------------------------------------------------------ outputs
    def a_matrix(self, data: np.ndarray) -> sp.csc_matrix:
        return sp.csc_matrix((data, self._indices.copy(), self._indptr.copy()), shape=(self.nrows, self.nz))

    def position_selector(self, seed_x: np.ndarray) -> tuple[sp.csc_matrix, np.ndarray]:
        """pos_sel (2Np, nz), pos_off (2Np,): full-scale r(i|k) = r⁰(i) + L·Δr_model(i), i = 1..Np."""
        Np = self.Np
        rows = np.arange(2 * Np)
        cols = np.array([self.dx(i, c) for i in range(Np) for c in (X, Y)])
        sel = sp.csc_matrix((np.full(2 * Np, self.L), (rows, cols)), shape=(2 * Np, self.nz))
        return sel, np.asarray(seed_x[1:, :2], float).ravel()

    def inputs(self, z: np.ndarray, seed_u: np.ndarray) -> np.ndarray:
        du = z[self.o_du : self.o_dx].reshape(self.Np, NU) * self.su
        return np.asarray(seed_u, float) + du

    def states(self, z: np.ndarray, seed_x: np.ndarray) -> np.ndarray:
        """Predicted x(i|k), i = 1..Np, full scale."""
        dx = z[self.o_dx : self.o_sl].reshape(self.Np, NX) * self.sx
        return np.asarray(seed_x[1:], float) + dx

    def lower_level(self, z: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(s_l(1..Np), v_l(1..Np)) full scale."""
        return z[self.o_sl : self.o_vl] * self.L, z[self.o_vl : self.o_al] * self.V

    def errors(self, z: np.ndarray) -> np.ndarray:
        """e(i|k), i = 1..Np, full scale (m, m, rad)."""
        return z[self.o_e : self.o_sg].reshape(self.Np, 3) * np.array([self.L, self.L, 1.0])

    def outside_excursion(self, z: np.ndarray) -> float:
        """σ full scale (m): the largest planned outside excursion past a switch."""
        return float(z[self.o_sg] * self.L)


def build_local_qp(
    layout: QPLayout,
    problem: StepProblem,
    switch_index: int | None = None,
    faces: dict[tuple[int, int], int] | None = None,
) -> LocalQP:
    """The QP (4.27)–(4.29) of one vessel and step with the binaries fixed (OSQP form).

    ``switch_index`` defaults to Np (no switch inside the horizon), ``faces`` to none.
    This is the local problem the fleet MPC (ch. 5) couples through ``pos_sel``/``pos_off``.
    """
    m = layout.Np if switch_index is None else int(switch_index)
    fc = {} if faces is None else dict(faces)
    data, q, l, u, _pose0, const = layout.assemble(problem)
    l, u = layout.bounds(l, u, m, fc)
    sel, off = layout.position_selector(problem.seed_x)
    return LocalQP(
        P=layout.P.copy(), q=q, A=layout.a_matrix(data), l=l, u=u, pos_sel=sel, pos_off=off,
        z_scale=layout.z_scale, layout=layout, switch_index=m, faces=fc, constant=const,
    )

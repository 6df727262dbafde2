"""A vessel-local MPC in the fleet's :class:`~waterborne.control.fleet.messages.LocalQP` form.

This is the fleet layer's own local problem: successive linearisation of the full 3-DOF
model along the shifted seed (ch. 3.2, (3.11)–(3.18)), path following of a polyline route
with an arrival-time-aware speed (the role of ch. 4's two-level double integrator, kept to
a closed-form speed rule here: the cruise speed that, followed by a braking ramp, covers
the remaining route length by the preferred arrival time), input limits and speed limits (3.3). It is what the ADMM
and centralized solvers are tested and run with; the PPF-ATA local QP of ch. 4.5 plugs
into the same interface (:class:`LocalPlanner`).

Decision vector (perturbations around the seed, inputs scaled by τ_max):

    z = [Δx(1|k), …, Δx(Np|k), Δw(0|k), …, Δw(Np−1|k)],   Δu = diag(τ_max) Δw,

subject to the incremental model (3.18) with Δx(0|k) = 0 (4.29d), τ_min ≤ u⁰ + Δu ≤ τ_max
and ν_min ≤ ν⁰ + Δν ≤ ν_max. The cost, in the spirit of (4.28) and (5.2), is

    J_p = Σ_i ‖e(i)‖²_W(i) + w_ψ (ψ−ψ_ref)² + w_u ((u−u_ref)/u_max)²
          + w_E νᵀMν/(m₁₁ u_max²) + w_Δ ‖(τ(i)−τ(i−1))/τ_max‖² + w_τ ‖τ(i)/τ_max‖²,

with e(i) = r(i) − r_ref(i) weighted along/across the route segment (W = R diag(w_al, w_ct) Rᵀ
per (10 m)²). The reference runs along the route from the vessel's projection at the
speed v_ref of :meth:`TrackingPlanner.reference`, capped at ``speed_cap`` and braked at
``brake_mps2`` ahead of the destination.
"""

from __future__ import annotations

import math
from typing import Protocol, runtime_checkable

import numpy as np
import scipy.sparse as sp

from waterborne.vessel import NU, NX, PSI, U, V, R, X, Y, Environment, Limits, Linearizer, VesselParams, shift_inputs

from waterborne.control.fleet.messages import LocalQP
# the local cost weights are the scenario table [controller.fleet_local], read by the loader
from waterborne.scenario.settings import TrackingWeights  # noqa: F401  (re-exported)


@runtime_checkable
class LocalPlanner(Protocol):
    """A vessel's own MPC: builds its QP around the current seed, turns a solution into τ."""

    vessel_id: str

    def prepare(self, t_s: float, x: np.ndarray) -> LocalQP:
        """Linearise along the shifted seed at the measured state and return the QP."""

    def commit(self, z: np.ndarray) -> np.ndarray:
        """Accept a solution z of the last QP; store it as the next seed; return τ(0|k)."""

    def fallback(self) -> np.ndarray:
        """No usable solution: keep the shifted seed (previous plan) and return its first τ."""

    def arrived(self, x: np.ndarray) -> bool:
        """(3.7): within the arrival tolerance of the destination."""


def first_step_speed_rows(lo: np.ndarray, hi: np.ndarray, B_nu: np.ndarray, w_lo: np.ndarray,
                          w_hi: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Bounds on Δν(1) that are always feasible and as tight as the inputs allow.

    With Δx(0) = 0, Δν(1) = B_ν Δw(0) (B_ν the ν rows of B_0 diag(τ_max)), Δw(0) ∈ [w_lo, w_hi].
    Each component's reachable interval is [Σ_k min(B_jk w_lo,k, B_jk w_hi,k), Σ_k max(…)].
    Where the planned box [lo, hi] lies beyond that interval (the hull already drifts out
    faster than the inputs can stop it), the row is moved only to the reachable edge, so the
    QP still pushes ν(1) as far back as the actuators can — rather than accepting whatever
    the seed does, which is how a sway excursion used to pass unopposed.
    """
    a, b = B_nu * w_lo[None, :], B_nu * w_hi[None, :]
    reach_lo = np.minimum(a, b).sum(axis=1)
    reach_hi = np.maximum(a, b).sum(axis=1)
    slack = 1e-6 * (1.0 + reach_hi - reach_lo)
    return np.minimum(lo, reach_hi - slack), np.maximum(hi, reach_lo + slack)


#: Scale of each state perturbation in the decision vector (x, y, ψ, u, v, r), full scale SI:
#: z holds Δx/σ so that all variables are O(1) and OSQP's iterations stay few.
STATE_SCALE = np.array([10.0, 10.0, 0.1, 0.2, 0.1, 0.005])


class Polyline:
    """A route as straight segments: length, point at arc length, projection."""

    def __init__(self, waypoints: np.ndarray) -> None:
        w = np.asarray(waypoints, float).reshape(-1, 2)
        if len(w) < 2:
            raise ValueError("a route needs at least two waypoints")
        d = np.diff(w, axis=0)
        seg = np.hypot(d[:, 0], d[:, 1])
        if np.any(seg <= 0):
            raise ValueError("route waypoints must be distinct")
        self.w = w
        self.seg = seg
        self.cum = np.concatenate([[0.0], np.cumsum(seg)])
        self.dirs = d / seg[:, None]
        self.headings = np.arctan2(d[:, 1], d[:, 0])
        self.length = float(self.cum[-1])

    def locate(self, s: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Points (n, 2) and segment headings (n,) at arc lengths ``s`` (clipped to the route)."""
        s = np.clip(np.asarray(s, float), 0.0, self.length)
        j = np.clip(np.searchsorted(self.cum, s, side="right") - 1, 0, len(self.seg) - 1)
        pts = self.w[j] + (s - self.cum[j])[:, None] * self.dirs[j]
        return pts, self.headings[j]

    def project(self, p: np.ndarray) -> float:
        """Arc length of the closest point of the route to ``p``."""
        p = np.asarray(p, float)[:2]
        rel = p - self.w[:-1]
        t = np.clip(np.einsum("ij,ij->i", rel, self.dirs), 0.0, self.seg)
        foot = self.w[:-1] + t[:, None] * self.dirs
        j = int(np.argmin(np.hypot(*(foot - p).T)))
        return float(self.cum[j] + t[j])


class TrackingPlanner:
    """Successively linearised path following with arrival-time-aware speed (module doc)."""

    def __init__(
        self,
        vessel_id: str,
        params: VesselParams,
        limits: Limits,
        env: Environment,
        sampling_time_s: float,
        horizon: int,
        waypoints: np.ndarray,
        departure_s: float,
        arrival_s: float | None,
        arrival_tolerance_m: float,
        weights: TrackingWeights = TrackingWeights(),
        speed_cap_mps: float | None = None,
        brake_mps2: float = 0.02,
        speed_box_fraction: float = 0.98,
    ) -> None:
        self.vessel_id = vessel_id
        self.params = params
        self.limits = limits
        self.env = env
        self.Ts = float(sampling_time_s)
        self.Np = int(horizon)
        self.route = Polyline(waypoints)
        self.departure_s = float(departure_s)
        self.arrival_s = None if arrival_s is None else float(arrival_s)
        self.arrival_tolerance_m = float(arrival_tolerance_m)
        self.weights = weights
        self.u_max = float(limits.nu_max[0])
        self.speed_cap = 0.97 * self.u_max if speed_cap_mps is None else float(speed_cap_mps)
        self.brake = float(brake_mps2)
        self.speed_box_fraction = float(speed_box_fraction)
        self.tau_scale = np.maximum(np.abs(limits.tau_max), np.abs(limits.tau_min))
        self.lin = Linearizer(params, env, self.Ts, self.Np)
        self.u_plan = np.zeros((self.Np, NU))
        self.tau_prev = np.zeros(NU)
        #: the seed inputs u⁰(i|k) of the last :meth:`prepare`, shifted from the previous plan (3.11)
        self.u_seed = self.u_plan
        self._s_prev = 0.0
        self._build_patterns()
        self.last_reference: np.ndarray | None = None

    # ----- structure (fixed once) -----
    def _build_patterns(self) -> None:
        Np = self.Np
        self.nxv = NX * Np
        self.n = self.nxv + NU * Np
        ix = lambda i: slice(NX * (i - 1), NX * i)  # noqa: E731  dx_i, i = 1..Np
        iw = lambda i: slice(self.nxv + NU * i, self.nxv + NU * (i + 1))  # noqa: E731  dw_i, i = 0..Np-1
        self._ix, self._iw = ix, iw
        Hm = np.zeros((self.n, self.n), bool)
        for i in range(1, Np + 1):
            Hm[ix(i), ix(i)] = True
        for i in range(Np):
            Hm[iw(i), iw(i)] |= np.eye(NU, dtype=bool)
            if i > 0:
                Hm[iw(i), iw(i - 1)] |= np.eye(NU, dtype=bool)
                Hm[iw(i - 1), iw(i)] |= np.eye(NU, dtype=bool)
        Hm = np.triu(Hm)
        self.m = NX * Np + NU * Np + 3 * Np
        Am = np.zeros((self.m, self.n), bool)
        for i in range(Np):  # row block i: dx_{i+1} - A_i dx_i - B_i S dw_i = 0
            r = slice(NX * i, NX * (i + 1))
            Am[r, ix(i + 1)] = True
            if i > 0:
                Am[r, ix(i)] = True
            Am[r, iw(i)] = True
        r0 = NX * Np
        for i in range(Np):
            Am[r0 + NU * i : r0 + NU * (i + 1), iw(i)] |= np.eye(NU, dtype=bool)
        r1 = r0 + NU * Np
        for i in range(1, Np + 1):
            c = NX * (i - 1)
            for k, comp in enumerate((U, V, R)):
                Am[r1 + 3 * (i - 1) + k, c + comp] = True
        self._Hmask = self._csc_pattern(Hm)
        self._Amask = self._csc_pattern(Am)
        rows = np.repeat(np.arange(Np), 1)
        sel = sp.lil_matrix((2 * Np, self.n))
        for i in range(1, Np + 1):
            sel[2 * (i - 1), NX * (i - 1) + X] = STATE_SCALE[X]
            sel[2 * (i - 1) + 1, NX * (i - 1) + Y] = STATE_SCALE[Y]
        del rows
        self.pos_sel = sp.csr_matrix(sel)

    @staticmethod
    def _csc_pattern(mask: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, tuple[int, int]]:
        cols_major = mask.T.nonzero()  # (col, row) ordered by column then row
        cols, rows = cols_major
        indptr = np.concatenate([[0], np.cumsum(np.bincount(cols, minlength=mask.shape[1]))])
        return rows, cols, indptr, mask.shape

    @staticmethod
    def _from_dense(D: np.ndarray, pat) -> sp.csc_matrix:
        rows, cols, indptr, shape = pat
        return sp.csc_matrix((D[rows, cols], rows.copy(), indptr.copy()), shape=shape)

    # ----- reference -----
    def reference(self, t_s: float, x: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """r_ref(i), ψ_ref(i), u_ref(i) for i = 1..Np (see module docstring)."""
        s0 = max(self.route.project(x[:2]), self._s_prev - 1.0)
        self._s_prev = s0
        remaining = self.route.length - s0
        if t_s < self.departure_s:
            v = 0.0
        elif self.arrival_s is None:
            v = self.speed_cap
        else:
            # cruise speed v that covers the remaining length in the remaining time T with
            # a braking ramp at the end: T = D/v + v/(2a)  →  v = a (T − √(T² − 2D/a))
            # (3.7) counts the arrival d_tol before the berth; the ramp covers those last
            # metres in √(2 d_tol / a), so aim the ramp's end that much later
            t_left = self.arrival_s - t_s + math.sqrt(2.0 * self.arrival_tolerance_m / self.brake)
            a = self.brake
            disc = t_left * t_left - 2.0 * remaining / a
            v = self.speed_cap if (t_left <= self.Ts or disc <= 0) else min(self.speed_cap, a * (t_left - math.sqrt(disc)))
        s = np.empty(self.Np)
        u_ref = np.empty(self.Np)
        cur = s0
        for i in range(self.Np):
            vi = min(v, math.sqrt(2.0 * self.brake * max(self.route.length - cur, 0.0)))
            cur = min(self.route.length, cur + vi * self.Ts)
            s[i] = cur
            u_ref[i] = vi
        pts, hdg = self.route.locate(s)
        return pts, hdg, u_ref

    # ----- the QP -----
    def _build_index(self) -> None:
        """Fancy-index arrays for the vectorised assembly of H and A (pattern fixed)."""
        Np = self.Np
        bx = (NX * np.arange(Np))[:, None, None]
        e6 = np.arange(NX)
        self._Hxr = np.broadcast_to(bx + e6[None, :, None], (Np, NX, NX))
        self._Hxc = np.broadcast_to(bx + e6[None, None, :], (Np, NX, NX))
        w = self.weights
        Hin = np.zeros((NU * Np, NU * Np))
        D = np.zeros((Np, Np))
        D[np.arange(Np), np.arange(Np)] = 1.0
        D[np.arange(1, Np), np.arange(Np - 1)] = -1.0
        Hin = 2 * w.input_rate * np.kron(D.T @ D, np.eye(NU)) + 2 * w.input * np.eye(NU * Np)
        self._Hin = Hin
        self._Drate = D
        # A: dynamics rows (i) act on dx_{i+1} (I), dx_i (-A_i, i >= 1), dw_i (-B_i S)
        rb = (NX * np.arange(Np))[:, None, None] + e6[None, :, None]
        self._Aar = np.broadcast_to(rb[1:], (Np - 1, NX, NX))
        self._Aac = np.broadcast_to((NX * np.arange(Np - 1))[:, None, None] + e6[None, None, :], (Np - 1, NX, NX))
        e3 = np.arange(NU)
        self._Abr = np.broadcast_to(rb, (Np, NX, NU))
        self._Abc = np.broadcast_to((self.nxv + NU * np.arange(Np))[:, None, None] + e3[None, None, :], (Np, NX, NU))
        A0 = np.zeros((self.m, self.n))
        A0[np.arange(self.nxv), np.arange(self.nxv)] = 1.0
        r0 = NX * Np
        A0[r0 + np.arange(NU * Np), self.nxv + np.arange(NU * Np)] = 1.0
        r1 = r0 + NU * Np
        cols = (NX * np.arange(Np))[:, None] + np.array([U, V, R])[None, :]
        A0[r1 + np.arange(3 * Np), cols.ravel()] = 1.0
        self._A0 = A0
        self._dscale = np.concatenate([np.tile(STATE_SCALE, Np), np.ones(NU * Np)])
        self._rscale = np.concatenate(
            [1.0 / np.tile(STATE_SCALE, Np), np.ones(NU * Np), 1.0 / np.tile(STATE_SCALE[U:], Np)]
        )

    def prepare(self, t_s: float, x: np.ndarray) -> LocalQP:
        """Seed (3.11)–(3.12), linearise (3.18), and build the local QP around the seed."""
        x = np.asarray(x, float)
        Np, w = self.Np, self.weights
        if not hasattr(self, "_A0"):
            self._build_index()
        u_seed = shift_inputs(self.u_plan)
        self.u_seed = u_seed
        seed = self.lin.seed(x, u_seed)
        r_ref, psi_ref, u_ref = self.reference(t_s, x)
        self.last_reference = r_ref
        S = self.tau_scale
        X0 = seed.x[1:]  # (Np, 6)
        Ls2 = w.length_scale_m**2
        ch, sh = np.cos(psi_ref), np.sin(psi_ref)
        # W = R diag(al, ct) Rᵀ per step
        al, ct = w.along / Ls2, w.cross / Ls2
        W = np.empty((Np, 2, 2))
        W[:, 0, 0] = al * ch * ch + ct * sh * sh
        W[:, 1, 1] = al * sh * sh + ct * ch * ch
        W[:, 0, 1] = W[:, 1, 0] = (al - ct) * ch * sh
        Mm = self.params.mass_matrix
        We = w.energy * 0.5 * (Mm + Mm.T) / (Mm[0, 0] * self.u_max**2)
        wp = w.heading / w.heading_scale_rad**2
        wu = w.surge / self.u_max**2
        Qx = np.zeros((Np, NX, NX))
        Qx[:, :2, :2] = W
        Qx[:, PSI, PSI] = wp
        Qx[:, U:, U:] = We
        Qx[:, U, U] += wu
        xr = X0.copy()  # the state reference the quadratic form is centred on
        xr[:, :2] = r_ref
        pr = psi_ref + 2 * np.pi * np.round((X0[:, PSI] - psi_ref) / (2 * np.pi))
        xr[:, PSI] = pr
        a = X0 - xr  # deviation of the seed from the reference
        a[:, U:] = X0[:, U:]  # the energy term is centred on zero velocity
        fx = np.einsum("kij,kj->ki", Qx, a)
        c = float(np.einsum("ki,ki->", a, fx))
        # surge term is centred on u_ref, not 0: add it separately
        du = X0[:, U] - u_ref
        fx[:, U] += wu * (du - X0[:, U])
        c += float(wu * (du @ du - X0[:, U] @ X0[:, U]))
        H = np.zeros((self.n, self.n))
        H[self._Hxr, self._Hxc] = 2 * Qx
        H[self.nxv :, self.nxv :] = self._Hin
        f = np.zeros(self.n)
        f[: self.nxv] = 2 * fx.ravel()
        # inputs: rates a_i = u0_i/S - u0_{i-1}/S with u0_{-1} = τ_prev
        u0s = u_seed / S
        prev = np.vstack([self.tau_prev / S, u0s[:-1]])
        ar = u0s - prev
        D = self._Drate
        f[self.nxv :] = (2 * w.input_rate * (D.T @ ar) + 2 * w.input * u0s).ravel()
        c += float(w.input_rate * np.sum(ar * ar) + w.input * np.sum(u0s * u0s))
        Ad = self._A0.copy()
        Ad[self._Aar, self._Aac] = -seed.A[1:]
        Ad[self._Abr, self._Abc] = -seed.B * S[None, None, :]
        lo = np.zeros(self.m)
        hi = np.zeros(self.m)
        r0 = NX * Np
        lo[r0 : r0 + NU * Np] = ((self.limits.tau_min - u_seed) / S).ravel()
        hi[r0 : r0 + NU * Np] = ((self.limits.tau_max - u_seed) / S).ravel()
        # speed box (3.3), planned at ``speed_box_fraction`` of the limits to absorb the
        # linearisation error; at i = 1 a seed already outside may stay where it is
        nu0 = X0[:, U:]
        mid = 0.5 * (self.limits.nu_max + self.limits.nu_min)
        half = 0.5 * (self.limits.nu_max - self.limits.nu_min) * self.speed_box_fraction
        nlo = np.tile(mid - half, (Np, 1)) - nu0
        nhi = np.tile(mid + half, (Np, 1)) - nu0
        nlo[0], nhi[0] = first_step_speed_rows(nlo[0], nhi[0], seed.B[0][U:] * S[None, :],
                                               lo[r0 : r0 + NU], hi[r0 : r0 + NU])
        lo[r0 + NU * Np :] = nlo.ravel()
        hi[r0 + NU * Np :] = nhi.ravel()
        # variable scaling z = D⁻¹ (Δx, Δw) and row scaling of the state rows
        dsc = self._dscale
        H = H * dsc[:, None] * dsc[None, :]
        f = f * dsc
        Ad = Ad * self._rscale[:, None] * dsc[None, :]
        lo = lo * self._rscale
        hi = hi * self._rscale
        return LocalQP(
            P=self._from_dense(H, self._Hmask),
            q=f,
            A=self._from_dense(Ad, self._Amask),
            l=lo,
            u=hi,
            pos_sel=self.pos_sel,
            pos_off=X0[:, :2].ravel().copy(),
            const=c,
        )

    def inputs(self, z: np.ndarray) -> np.ndarray:
        """The input sequence u⁰ + diag(τ_max) Δw of a solution, clipped to (3.3), (Np, 3)."""
        dw = np.asarray(z, float)[self.nxv :].reshape(self.Np, NU)  # inputs are not rescaled
        return np.clip(self.u_seed + dw * self.tau_scale, self.limits.tau_min, self.limits.tau_max)

    def commit(self, z: np.ndarray) -> np.ndarray:
        """Store the optimal sequence as the next seed and return its first element."""
        self.u_plan = self.inputs(z)
        self.tau_prev = self.u_plan[0].copy()
        return self.tau_prev.copy()

    def fallback(self) -> np.ndarray:
        """Keep the shifted previous plan (the seed) and apply its first element."""
        self.u_plan = self.u_seed.copy()
        self.tau_prev = self.u_plan[0].copy()
        return self.tau_prev.copy()

    def arrived(self, x: np.ndarray) -> bool:
        """(3.7): ‖r − d‖ < d_tol."""
        return bool(np.hypot(*(np.asarray(x[:2]) - self.route.w[-1])) < self.arrival_tolerance_m)

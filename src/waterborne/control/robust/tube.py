"""Tube MPC ingredients of ch. 6.2: bound grid, time-varying LQR, tightening offsets.

The stochastic environmental force b ~ N(b̄, Σ) of (3.6) enters the successively
linearised model (3.18) through E(i|k) = ∂x(i+1)/∂b. Its mean b̄ is part of the seed
(ch. 3.2, step 2), so only Δb = b − b̄ is uncertain. Tube MPC (ch. 6.2.2) splits the
perturbation into a nominal part and a deviation (6.5)–(6.6),

    Δx = Δx̄ + Δx̃,   Δu = Δū + Δũ,   Δũ(i|k) = K(i|k) Δx̃(i|k)                   (6.9)

with K from a finite-horizon time-varying LQR (6.10)–(6.11) on the seed's Jacobians, so
that the deviation evolves in closed loop as (6.12)

    Δx̃(i+1|k) = A_K(i|k) Δx̃(i|k) + E(i|k) Δb(i|k),   Δx̃(0|k) = 0.

Unrolled, Δx̃(i|k) = Θ(i|k) Φ(i|k) with Θ(i) = [A_K(i−1)…A_K(1)E(0), …, A_K(i−1)E(i−2), E(i−1)]
and Φ(i) the stacked Δb(0..i−1) (6.22). With every Δb(j) in the interval of (6.8),
|Δb(j)| ≤ √Σ z, the support function of a constraint row c over the tube cross-section is

    B(i) = max c Δx̃(i) = ‖c Θ(i) T(i)‖₁ = √Σ z ‖c Θ(i)‖₁                     (6.23)–(6.24)

which is *linear in z*. With z = a·Z selected by the SOS1 binaries a ((6.3), (6.35)) the
tightened constraints (6.25), (6.26)/(6.27) and (6.29)–(6.31) are linear in (Δx̄, Δū, a):
this module returns the per-unit-z offsets ``√Σ‖cΘ(i)‖₁`` ("tube widths"), the rdmpc layer
multiplies them with Z·a.

Units: the thesis's LQR weights (Table 6.1 text: Q = diag(100, 20, 20, 0, 0, 0),
Q_f = diag(10⁴, 10⁴, 10⁴, 0, 0, 0), R = I₃) are model-scale numbers — with full-scale
forces in newtons R = I would make the gain vanish. :func:`lqr_gains` therefore runs the
recursion on the Jacobians expressed in model-scale units (Froude scaling through
:class:`~waterborne.vessel.scaling.FroudeScale`, the one place a scale enters) and maps
the gain back to full scale: K_full = D_u K_model D_x⁻¹.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.linalg import solve_discrete_are
from scipy.special import erf

from waterborne.vessel.model import NU, NX
from waterborne.vessel.scaling import FroudeScale

#: Quantity of each state / input component, for the model-scale LQR (module docstring).
STATE_QUANTITIES = ("length", "length", "angle", "speed", "speed", "yaw_rate")
INPUT_QUANTITIES = ("force", "force", "moment")


@dataclass(frozen=True)
class BoundGrid:
    """Bound vector Z and probability vector P = erf(Z/√2) of (6.2)–(6.4).

    The last element is the big value M with probability 1, approximating z → ∞ (6.5).
    ``P`` is the SOS1 reference row (ch. 6.4.1): ascending.
    """

    Z: np.ndarray
    P: np.ndarray

    @property
    def size(self) -> int:
        return int(self.Z.size)

    def level_of(self, z: float) -> float:
        """p = erf(z/√2): the probability that |Δb| ≤ z √Σ (6.1)."""
        return float(erf(z / np.sqrt(2.0)))


def bound_grid(z_step: float = 0.2, z_max: float = 3.9, big_m: float = 1e4) -> BoundGrid:
    """Z = (0, z_step, …, < z_max) ∪ {M}, P = erf(Z/√2) with P(M) = 1 (ch. 6.5).

    The thesis samples Z "with interval 0.2 from [0, 3.9]" and adds M = 10⁴ with p = 1,
    n_b = 21: MATLAB's 0:0.2:3.9 is 0, 0.2, …, 3.8 (20 values), plus M.
    """
    if not (z_step > 0 and z_max > 0 and big_m > z_max):
        raise ValueError(f"bound_grid: need z_step > 0, z_max > 0, big_m > z_max; got {z_step}, {z_max}, {big_m}")
    n = int(np.floor(z_max / z_step + 1e-9)) + 1
    Z = np.round(np.arange(n) * z_step, 12)
    Z = Z[Z <= z_max + 1e-12]
    P = erf(Z / np.sqrt(2.0))
    return BoundGrid(Z=np.append(Z, big_m), P=np.append(P, 1.0))


def riccati_gains(A: np.ndarray, B: np.ndarray, Q: np.ndarray, Qf: np.ndarray, R: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Finite-horizon time-varying LQR (6.10)–(6.11) on (A(i), B(i)), i = 0..Np−1.

    P(Np) = Q_f;  P(i) = Q + A(i)ᵀP(i+1)A(i) − A(i)ᵀP(i+1)B(i)(R + B(i)ᵀP(i+1)B(i))⁻¹B(i)ᵀP(i+1)A(i);
    K(i) = −(R + B(i)ᵀP(i+1)B(i))⁻¹ B(i)ᵀ P(i+1) A(i).

    (6.10) as printed drops the minus sign of the standard recursion and indexes A, B at i
    where the step runs i−1 → i; this is the textbook form [111]. Returns K (Np, nu, nx)
    and P (Np+1, nx, nx).
    """
    A = np.asarray(A, float)
    B = np.asarray(B, float)
    N = A.shape[0]
    nx, nu = A.shape[1], B.shape[2]
    Pm = np.empty((N + 1, nx, nx))
    K = np.empty((N, nu, nx))
    Pm[N] = Qf
    for i in range(N - 1, -1, -1):
        Pn = Pm[i + 1]
        BtP = B[i].T @ Pn
        G = R + BtP @ B[i]
        Ki = -np.linalg.solve(G, BtP @ A[i])
        K[i] = Ki
        Pi = Q + A[i].T @ Pn @ (A[i] + B[i] @ Ki)
        Pm[i] = 0.5 * (Pi + Pi.T)
    return K, Pm


def stationary_gain(A: np.ndarray, B: np.ndarray, Q: np.ndarray, R: np.ndarray) -> np.ndarray:
    """Infinite-horizon LQR gain K = −(R + BᵀXB)⁻¹BᵀXA from scipy's DARE (a fixed ancillary law)."""
    X = solve_discrete_are(A, B, Q, R)
    return -np.linalg.solve(R + B.T @ X @ B, B.T @ X @ A)


def _scales(scale: FroudeScale) -> tuple[np.ndarray, np.ndarray]:
    dx = np.array([scale.factor(q) for q in STATE_QUANTITIES])
    du = np.array([scale.factor(q) for q in INPUT_QUANTITIES])
    return dx, du


def lqr_gains(
    A: np.ndarray,
    B: np.ndarray,
    Q: np.ndarray,
    Qf: np.ndarray,
    R: np.ndarray,
    scale: FroudeScale | None = None,
    kind: str = "tv",
) -> np.ndarray:
    """Full-scale ancillary gains K(i) (Np, 3, 6) for full-scale Jacobians (A, B).

    ``kind="tv"``: the time-varying recursion (6.10)–(6.11) (the thesis); ``"dare"``: one
    stationary gain from the DARE at the first linearisation point, for every i. With
    ``scale`` the weights are read in model-scale units (module docstring).
    """
    A = np.asarray(A, float)
    B = np.asarray(B, float)
    if scale is not None:
        dx, du = _scales(scale)
        Am = A * (1.0 / dx)[None, :, None] * dx[None, None, :]
        Bm = B * (1.0 / dx)[None, :, None] * du[None, None, :]
    else:
        dx, du = np.ones(A.shape[1]), np.ones(B.shape[2])
        Am, Bm = A, B
    if kind == "tv":
        Km, _ = riccati_gains(Am, Bm, Q, Qf, R)
    elif kind == "dare":
        Km = np.repeat(stationary_gain(Am[0], Bm[0], Q, R)[None], A.shape[0], axis=0)
    else:
        raise ValueError(f"lqr_gains: kind must be 'tv' or 'dare', got {kind!r}")
    return Km * du[None, :, None] / dx[None, None, :]


def disturbance_responses(A: np.ndarray, B: np.ndarray, E: np.ndarray, K: np.ndarray) -> list[np.ndarray]:
    """Θ(i), i = 0..Np, of (6.22): Δx̃(i) = Θ(i) [Δb(0); …; Δb(i−1)] under (6.12).

    Θ(0) is empty (nx × 0); Θ(i+1) = [A_K(i) Θ(i), E(i)] with A_K(i) = A(i) + B(i)K(i).
    """
    N = A.shape[0]
    E = np.asarray(E, float).reshape(N, A.shape[1], -1)
    theta = [np.zeros((A.shape[1], 0))]
    for i in range(N):
        AK = A[i] + B[i] @ K[i]
        theta.append(np.hstack([AK @ theta[-1], E[i]]))
    return theta


@dataclass(frozen=True)
class TubeWidths:
    """Per-unit-z tightening offsets of one vessel's tube over the horizon (module doc).

    ``state`` (Np+1, 6): √Σ‖e_j Θ(i)‖₁ — the half-width of the state tube per unit z, so the
    tightening of a box row on state j at step i is ``state[i, j]·z`` (6.25); i = 0 is 0.
    ``input`` (Np, 3): √Σ‖e_j K(i) Θ(i)‖₁ (6.27), zero at i = 0.
    ``theta_pos`` (Np+1, 2, Np): √Σ Θ(i) restricted to x, y, zero-padded to Np columns, so a
    coupling row with direction C has offset ‖C·theta_pos[i]‖₁·z (6.30)–(6.31).
    """

    state: np.ndarray
    input: np.ndarray
    theta_pos: np.ndarray
    K: np.ndarray

    def coupling(self, C: np.ndarray) -> np.ndarray:
        """‖C(i) √Σ Θ_r(i)‖₁ for i = 1..Np, C (Np, 2): the offsets (6.30)/(6.31) per unit z."""
        return np.abs(np.einsum("ij,ijk->ik", C, self.theta_pos[1:])).sum(axis=1)


def tube_widths(A: np.ndarray, B: np.ndarray, E: np.ndarray, K: np.ndarray, sigma: float) -> TubeWidths:
    """Tube half-widths per unit z for Jacobians (A, B, E), gains K and √Σ = ``sigma``."""
    N = A.shape[0]
    theta = disturbance_responses(A, B, E, K)
    state = np.zeros((N + 1, NX))
    inp = np.zeros((N, NU))
    pos = np.zeros((N + 1, 2, N))
    for i in range(N + 1):
        Th = theta[i] * sigma
        state[i] = np.abs(Th).sum(axis=1)
        pos[i, :, : Th.shape[1]] = Th[:2]
        if i < N:
            inp[i] = np.abs(K[i] @ Th).sum(axis=1)
    return TubeWidths(state=state, input=inp, theta_pos=pos, K=K)

"""The 3-DOF maneuvering model of a waterborne AGV, (3.1)–(3.6).

Kinematics (3.1): η̇ = R(ψ) ν with η = (x, y, ψ) in the local frame (x east, y north,
ψ from east counter-clockwise) and ν = (u, v, r) in the body frame.

Kinetics with a known constant current (3.4)–(3.5) and the environmental force of (3.2):

    ν_c = Rᵀ(ψ) (V_c cos β_c, V_c sin β_c, 0)ᵀ,          ν_r = ν − ν_c            (3.4)
    (M_RB + M_A) ν̇ = τ + Rᵀ(ψ) (b cos ψ_b, b sin ψ_b, 0)ᵀ − C_RB(ν) ν
                     − (C_A(ν_r) + D_L + D_NL(ν_r)) ν_r + M_A r Sᵀ ν_c         (3.5)

Damping opposes motion (THESIS_NOTES: the "+" before D in (3.2) is a typo). The force b
is the magnitude of a non-rotational force at angle ψ_b; in the stochastic case
b ~ N(b̄, Σ) (3.6), drawn per control step by :meth:`Environment.sample_force`.

The right-hand side is written once, in :func:`rhs`, over an "ops" namespace so the same
expression serves plain floats (simulation, reference solutions) and CasADi symbols
(exact automatic-differentiation Jacobians for successive linearisation).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .params import VesselParams

#: State indices: x = (x, y, ψ, u, v, r).
X, Y, PSI, U, V, R = range(6)
#: Input indices: τ = (τ_u, τ_v, τ_r).
TAU_U, TAU_V, TAU_R = range(3)
NX, NU = 6, 3
STATE_NAMES = ("x_m", "y_m", "psi_rad", "u_mps", "v_mps", "r_radps")
INPUT_NAMES = ("tau_u_N", "tau_v_N", "tau_r_Nm")


@dataclass(frozen=True)
class Environment:
    """Current (3.4) and environmental force (3.2), (3.6); angles from east, CCW, radians.

    ``force_N`` is the mean magnitude b̄, ``force_std_N`` is √Σ of (3.6).
    """

    current_speed_mps: float = 0.0
    current_direction_rad: float = 0.0
    force_N: float = 0.0
    force_direction_rad: float = 0.0
    force_std_N: float = 0.0

    def __post_init__(self) -> None:
        for name in ("current_speed_mps", "current_direction_rad", "force_N", "force_direction_rad", "force_std_N"):
            v = getattr(self, name)
            if not math.isfinite(v):
                raise ValueError(f"Environment.{name} must be finite, got {v!r}")
        if self.force_std_N < 0:
            raise ValueError("Environment.force_std_N must be non-negative")

    @property
    def current_xy(self) -> tuple[float, float]:
        """Current velocity (east, north) in m/s."""
        return (
            self.current_speed_mps * math.cos(self.current_direction_rad),
            self.current_speed_mps * math.sin(self.current_direction_rad),
        )

    @property
    def stochastic(self) -> bool:
        return self.force_std_N > 0

    def sample_force(self, rng: np.random.Generator | None) -> float:
        """One draw of b ~ N(b̄, Σ) (3.6); the mean when not stochastic or no generator."""
        if not self.stochastic or rng is None:
            return self.force_N
        return float(rng.normal(self.force_N, self.force_std_N))


class _FloatOps:
    sin = staticmethod(math.sin)
    cos = staticmethod(math.cos)
    fabs = staticmethod(abs)

    @staticmethod
    def vec(*items):
        return np.array(items, dtype=float)


def rhs(ops, x, tau, b, psi_b, m, cx, cy, p: VesselParams):
    """f(x, τ, b) of (3.9): (3.1) and (3.5) with total mass ``m`` and current (cx, cy)."""
    psi, u, v, r = x[2], x[3], x[4], x[5]
    c, s = ops.cos(psi), ops.sin(psi)
    # (3.1)
    xdot = c * u - s * v
    ydot = s * u + c * v
    # (3.4): current in the body frame, relative velocity
    uc = c * cx + s * cy
    vc = -s * cx + c * cy
    ur, vr = u - uc, v - vc
    # environmental force rotated into the body frame, (3.2)
    bx, by = b * ops.cos(psi_b), b * ops.sin(psi_b)
    fu_env = c * bx + s * by
    fv_env = -s * bx + c * by
    xg = p.x_g
    # C_RB(ν) ν
    crb_u = -m * (xg * r + v) * r
    crb_v = m * u * r
    crb_r = m * xg * r * u
    # C_A(ν_r) ν_r
    a13 = p.Y_vdot * vr + 0.5 * (p.N_vdot + p.Y_rdot) * r
    a23 = -p.X_udot * ur
    ca_u = a13 * r
    ca_v = a23 * r
    ca_r = -a13 * ur + p.X_udot * ur * vr
    # (D_L + D_NL(ν_r)) ν_r
    aur, avr, ar = ops.fabs(ur), ops.fabs(vr), ops.fabs(r)
    d_u = (-p.X_u - p.X_absu_u * aur - p.X_uuu * ur * ur) * ur
    d_v = (-p.Y_v - p.Y_absv_v * avr - p.Y_absr_v * ar) * vr + (-p.Y_r - p.Y_absv_r * avr - p.Y_absr_r * ar) * r
    d_r = (-p.N_v - p.N_absv_v * avr - p.N_absr_v * ar) * vr + (-p.N_r - p.N_absv_r * avr - p.N_absr_r * ar) * r
    # M_A r Sᵀ ν_c
    ma_u = -p.X_udot * vc * r
    ma_v = p.Y_vdot * uc * r
    ma_r = p.N_vdot * uc * r
    f_u = tau[0] + fu_env - crb_u - ca_u - d_u + ma_u
    f_v = tau[1] + fv_env - crb_v - ca_v - d_v + ma_v
    f_r = tau[2] - crb_r - ca_r - d_r + ma_r
    # ν̇ = M⁻¹ f with M = M_RB(m) + M_A (block structure: surge decoupled)
    m11 = m - p.X_udot
    m22, m23 = m - p.Y_vdot, m * xg - p.Y_rdot
    m32, m33 = m * xg - p.N_vdot, p.I_z - p.N_rdot
    det = m22 * m33 - m23 * m32
    udot = f_u / m11
    vdot = (m33 * f_v - m23 * f_r) / det
    rdot = (-m32 * f_v + m22 * f_r) / det
    return ops.vec(xdot, ydot, r, udot, vdot, rdot)


def dynamics(
    x: np.ndarray,
    tau: np.ndarray,
    params: VesselParams,
    env: Environment = Environment(),
    b: float | None = None,
) -> np.ndarray:
    """Continuous-time right-hand side ẋ = f(x, τ, b) of (3.9), full numpy floats.

    ``b`` is the magnitude of the environmental force; ``None`` takes the mean b̄.
    """
    cx, cy = env.current_xy
    bb = env.force_N if b is None else b
    return rhs(_FloatOps, x, tau, bb, env.force_direction_rad, params.m, cx, cy, params)


def mass_matrix(params: VesselParams) -> np.ndarray:
    """M = M_RB + M_A (with cargo when ``params`` came from ``with_cargo``), (7.47)."""
    return params.mass_matrix


def kinetic_energy(nu: np.ndarray, params: VesselParams) -> float:
    """½ νᵀ M ν, the energy figure of ch. 4 (4.28) and (7.46)."""
    nu = np.asarray(nu, dtype=float)
    return 0.5 * float(nu @ params.mass_matrix @ nu)


def rotation(psi: float) -> np.ndarray:
    """R(ψ) of (3.1)."""
    c, s = math.cos(psi), math.sin(psi)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])

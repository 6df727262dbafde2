"""Cybership II hull parameters, their Froude dimensions, and the physical limits (3.3).

Parameter set: R. Skjetne, Ø. N. Smogeli, T. I. Fossen, "Modeling, identification, and
adaptive maneuvering of CyberShip II: a complete design with experiments", Modeling,
Identification and Control 25(1):3–27, 2004, doi:10.4173/mic.2004.1.1 — the set the thesis
uses (ref. [121] there). Values are model scale (1:70), SI. Hydrodynamic derivatives follow
SNAME notation: X_udot = ∂X/∂u̇, X_absu_u = X_{|u|u}, and so on.
"""

from __future__ import annotations

from dataclasses import dataclass, fields, replace

import numpy as np

from .scaling import FroudeScale

#: (M, L, T) exponents of every parameter, used to Froude-scale them consistently.
PARAM_DIMENSIONS: dict[str, tuple[int, int, int]] = {
    "m": (1, 0, 0),
    "I_z": (1, 2, 0),
    "x_g": (0, 1, 0),
    "X_udot": (1, 0, 0),
    "Y_vdot": (1, 0, 0),
    "Y_rdot": (1, 1, 0),
    "N_vdot": (1, 1, 0),
    "N_rdot": (1, 2, 0),
    "X_u": (1, 0, -1),
    "Y_v": (1, 0, -1),
    "Y_r": (1, 1, -1),
    "N_v": (1, 1, -1),
    "N_r": (1, 2, -1),
    "X_absu_u": (1, -1, 0),
    "X_uuu": (1, -2, 1),
    "Y_absv_v": (1, -1, 0),
    "Y_absr_v": (1, 0, 0),
    "Y_absv_r": (1, 0, 0),
    "Y_absr_r": (1, 1, 0),
    "N_absv_v": (1, 0, 0),
    "N_absr_v": (1, 1, 0),
    "N_absv_r": (1, 1, 0),
    "N_absr_r": (1, 2, 0),
    "length": (0, 1, 0),
}


@dataclass(frozen=True)
class VesselParams:
    """Rigid-body, added-mass and damping coefficients of the 3-DOF model (3.1)–(3.5)."""

    m: float
    I_z: float
    x_g: float
    X_udot: float
    Y_vdot: float
    Y_rdot: float
    N_vdot: float
    N_rdot: float
    X_u: float
    Y_v: float
    Y_r: float
    N_v: float
    N_r: float
    X_absu_u: float
    X_uuu: float
    Y_absv_v: float
    Y_absr_v: float
    Y_absv_r: float
    Y_absr_r: float
    N_absv_v: float
    N_absr_v: float
    N_absv_r: float
    N_absr_r: float
    length: float = 1.255

    def __post_init__(self) -> None:
        for f in fields(self):
            v = getattr(self, f.name)
            if not np.isfinite(v):
                raise ValueError(f"VesselParams.{f.name} must be finite, got {v!r}")
        if self.m <= 0 or self.I_z <= 0:
            raise ValueError("VesselParams.m and I_z must be positive")

    def to_full_scale(self, scale: FroudeScale) -> "VesselParams":
        """Every coefficient scaled by ``scale.factor`` of its own dimension."""
        return replace(self, **{k: scale.to_full(getattr(self, k), d) for k, d in PARAM_DIMENSIONS.items()})

    def to_model_scale(self, scale: FroudeScale) -> "VesselParams":
        """Inverse of :meth:`to_full_scale`."""
        return replace(self, **{k: scale.to_model(getattr(self, k), d) for k, d in PARAM_DIMENSIONS.items()})

    def with_cargo(self, teu: float, container_mass_kg: float) -> "VesselParams":
        """Hull mass grown by the containers on board, m + m_c·TEU (7.47); I_z is kept."""
        if teu < 0:
            raise ValueError(f"cargo must be non-negative, got {teu} TEU")
        return replace(self, m=self.m + container_mass_kg * teu)

    @property
    def mass_matrix(self) -> np.ndarray:
        """M = M_RB + M_A of (3.2)."""
        m, xg = self.m, self.x_g
        return np.array(
            [
                [m - self.X_udot, 0.0, 0.0],
                [0.0, m - self.Y_vdot, m * xg - self.Y_rdot],
                [0.0, m * xg - self.N_vdot, self.I_z - self.N_rdot],
            ]
        )


#: Cybership II, model scale (Skjetne, Smogeli & Fossen 2004).
CYBERSHIP_II = VesselParams(
    m=23.8, I_z=1.76, x_g=0.046,
    X_udot=-2.0, Y_vdot=-10.0, Y_rdot=0.0, N_vdot=0.0, N_rdot=-1.0,
    X_u=-0.72253, Y_v=-0.88965, Y_r=-7.250, N_v=0.03130, N_r=-1.900,
    X_absu_u=-1.32742, X_uuu=-5.86643,
    Y_absv_v=-36.47287, Y_absr_v=-0.805, Y_absv_r=-0.845, Y_absr_r=-3.450,
    N_absv_v=3.95645, N_absr_v=0.130, N_absv_r=0.080, N_absr_r=-0.750,
    length=1.255,
)  # fmt: skip


@dataclass(frozen=True)
class Limits:
    """Box limits (3.3) on ν = (u, v, r) and τ = (τ_u, τ_v, τ_r), full scale SI."""

    nu_min: np.ndarray
    nu_max: np.ndarray
    tau_min: np.ndarray
    tau_max: np.ndarray

    def __post_init__(self) -> None:
        for name in ("nu_min", "nu_max", "tau_min", "tau_max"):
            arr = np.asarray(getattr(self, name), dtype=float).reshape(3)
            object.__setattr__(self, name, arr)
        if np.any(self.nu_min > self.nu_max) or np.any(self.tau_min > self.tau_max):
            raise ValueError("Limits: every minimum must be <= its maximum")

    def violations(self, nu: np.ndarray, tau: np.ndarray, rtol: float = 1e-6) -> int:
        """1 if ν or τ lies outside its box by more than ``rtol`` of the box size, else 0."""
        nu_tol = rtol * np.maximum(np.abs(self.nu_max - self.nu_min), 1e-12)
        tau_tol = rtol * np.maximum(np.abs(self.tau_max - self.tau_min), 1e-12)
        bad = (
            np.any(nu < self.nu_min - nu_tol)
            or np.any(nu > self.nu_max + nu_tol)
            or np.any(tau < self.tau_min - tau_tol)
            or np.any(tau > self.tau_max + tau_tol)
        )
        return int(bad)

"""Zero-order-hold discretisation (3.10) of the vessel model.

x(k+1) = x(k) + ∫_{kTs}^{(k+1)Ts} f(x(t), τ(k), b(k)) dt is integrated with the classical
fourth-order Runge–Kutta method over ``substeps`` equal sub-steps, τ and b held constant.
RK4's global error scales with h⁴; with the default sub-step of at most
:data:`DEFAULT_MAX_SUBSTEP_S` full-scale seconds the one-step error against a tight
reference solution (scipy DOP853, rtol 1e-11) stays below 1e-6 relative over the state
envelope of the thesis's scenarios (``tests/test_vessel_integrate.py`` measures it).

The step is built once as a CasADi expression graph (:func:`build_step_function`) so that
the same discrete map serves the plant and the exact Jacobians of
:mod:`waterborne.vessel.linearize`.
"""

from __future__ import annotations

import math
from functools import lru_cache

import casadi as ca
import numpy as np

from .model import NU, NX, Environment, rhs
from .params import VesselParams

#: Largest RK4 sub-step, full-scale seconds (≈ 0.12 s at model scale).
DEFAULT_MAX_SUBSTEP_S = 1.0
#: Layout of the parameter vector w of the CasADi step: (b, ψ_b, m, current_x, current_y).
NW = 5


class _CasadiOps:
    sin = staticmethod(ca.sin)
    cos = staticmethod(ca.cos)
    fabs = staticmethod(ca.fabs)

    @staticmethod
    def vec(*items):
        return ca.vertcat(*items)


def substeps_for(dt: float, max_substep_s: float = DEFAULT_MAX_SUBSTEP_S) -> int:
    """Number of RK4 sub-steps so that each is at most ``max_substep_s``."""
    if not (dt > 0 and math.isfinite(dt)):
        raise ValueError(f"sampling time must be positive and finite, got {dt!r}")
    return max(1, math.ceil(dt / max_substep_s - 1e-9))


@lru_cache(maxsize=64)
def build_step_function(params: VesselParams, dt: float, substeps: int) -> ca.Function:
    """CasADi function F(x, τ, w) → x⁺ of the ZOH step (3.10); w = (b, ψ_b, m, c_x, c_y)."""
    x = ca.SX.sym("x", NX)
    tau = ca.SX.sym("tau", NU)
    w = ca.SX.sym("w", NW)

    def f(xx):
        return rhs(_CasadiOps, xx, tau, w[0], w[1], w[2], w[3], w[4], params)

    h = dt / substeps
    xk = x
    for _ in range(substeps):
        k1 = f(xk)
        k2 = f(xk + 0.5 * h * k1)
        k3 = f(xk + 0.5 * h * k2)
        k4 = f(xk + h * k3)
        xk = xk + (h / 6.0) * (k1 + 2 * k2 + 2 * k3 + k4)
    return ca.Function("zoh_step", [x, tau, w], [xk], ["x", "tau", "w"], ["x_next"])


def env_vector(env: Environment, b: float | None, mass: float) -> np.ndarray:
    """The parameter vector w = (b, ψ_b, m, c_x, c_y) for one step."""
    cx, cy = env.current_xy
    return np.array([env.force_N if b is None else b, env.force_direction_rad, mass, cx, cy])


class Integrator:
    """The plant: x(k+1) = F(x(k), τ(k), b(k)) under zero-order hold (3.10)."""

    def __init__(
        self,
        params: VesselParams,
        env: Environment,
        dt: float,
        substeps: int | None = None,
    ) -> None:
        self.params = params
        self.env = env
        self.dt = float(dt)
        self.substeps = substeps_for(self.dt) if substeps is None else int(substeps)
        self._F = build_step_function(params, self.dt, self.substeps)

    def step(self, x: np.ndarray, tau: np.ndarray, b: float | None = None, mass: float | None = None) -> np.ndarray:
        """One sampling period with τ held; ``b`` the force magnitude (mean if None), ``mass`` the total mass."""
        w = env_vector(self.env, b, self.params.m if mass is None else mass)
        return np.asarray(self._F(np.asarray(x, float), np.asarray(tau, float), w)).reshape(NX)

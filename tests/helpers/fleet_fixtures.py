"""Shared hand-built fleet problems for the fleet-MPC tests (full-scale CSII, ch. 5 limits)."""

from __future__ import annotations

import numpy as np

from waterborne.control.fleet.messages import ADMMSettings
from waterborne.control.fleet.controller import FleetProblem, FleetVessel
from waterborne.vessel import CSII_SCALE, CYBERSHIP_II, Environment, Limits

PARAMS = CYBERSHIP_II.to_full_scale(CSII_SCALE)
TS = CSII_SCALE.to_full(0.5, "time")
TAU = np.array([686e3, 686e3, 36.015e6])
LIMITS = Limits(np.array([0.0, -0.84, -0.0313]), np.array([1.673, 0.84, 0.0313]), -TAU, TAU)


def vessel(vid: str, start, end, arrival_s: float | None, departure_s: float = 0.0) -> FleetVessel:
    """A vessel at rest at ``start`` heading for ``end`` along a straight route."""
    start = np.asarray(start, float)
    end = np.asarray(end, float)
    psi = float(np.arctan2(*(end - start)[::-1]))
    return FleetVessel(vid, np.array([start[0], start[1], psi, 0.0, 0.0, 0.0]), np.vstack([start, end]), departure_s, arrival_s)


def problem(vessels, **kw) -> FleetProblem:
    """A FleetProblem with the ch. 5 settings (D_s = 100 m, alpha = 50 m) unless overridden."""
    admm = kw.pop("admm", ADMMSettings(parallel=False))
    return FleetProblem(
        vessels=tuple(vessels), params=PARAMS, limits=LIMITS, environment=Environment(), sampling_time_s=TS, admm=admm, **kw
    )


def head_on(L: float = 800.0, arrival_s: float = 560.0):
    """Two vessels swapping ends of one straight line: the symmetric encounter."""
    return [vessel("A", (0.0, 0.0), (L, 0.0), arrival_s), vessel("B", (L, 0.0), (0.0, 0.0), arrival_s)]


def run(controller, vessels, steps: int, plant_env: Environment | None = None):
    """Closed loop of ``controller`` on the nonlinear plant; returns (states per step, outputs)."""
    from waterborne.vessel import Integrator

    plant = Integrator(PARAMS, plant_env or Environment(), TS)
    X = {v.id: v.initial_state.copy() for v in vessels}
    hist, outs = [], []
    for k in range(steps):
        out = controller.step(k * TS, X)
        hist.append({v: x.copy() for v, x in X.items()})
        outs.append(out)
        X = {v: plant.step(X[v], out.tau[v]) for v in X}
    hist.append(X)
    return hist, outs

"""Sampled single-step PPF-ATA problems near waypoints and obstacles (shared by the tests and the bench)."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np

from waterborne.control.vessel.ppf_ata import PPFATAVessel
from waterborne.scenario import load_scenario
from waterborne.vessel.model import PSI, U, X, Y


def exact_vessel(scenario_name: str = "ch4_exp1", horizon: int = 10) -> PPFATAVessel:
    """A PPF-ATA vessel controller with tight OSQP tolerances (for comparisons with SCIP)."""
    from pathlib import Path

    root = Path(__file__).resolve().parents[2]
    scn = load_scenario(root / "scenarios" / f"{scenario_name}.toml")
    st = replace(scn.controller.ppf_ata, horizon=horizon, osqp_eps=1e-9, polish=True, osqp_max_iter=200000, max_nodes=100000)
    return PPFATAVessel(scn, scn.vessels[0].id, st)


def surge_drag(p, u: float) -> float:
    """Steady surge force that holds speed u (no current): −(X_u u + X_|u|u |u|u + X_uuu u³)."""
    return -(p.X_u * u + p.X_absu_u * abs(u) * u + p.X_uuu * u**3)


def sample_problem(ves: PPFATAVessel, rng: np.random.Generator, kind: str):
    """A realistic step problem: vessel near a waypoint ("switch") or before obstacle 1 ("obstacle")."""
    fr = ves.frames
    Np = ves.Np
    speed = rng.uniform(0.6, 1.6)
    if kind == "switch":
        j = int(rng.integers(0, fr.n_segments - 1))
        ahead = rng.uniform(-5.0, 0.9 * Np * ves.ts * speed)  # distance to waypoint j+1
        along = fr.lengths[j] - ahead
    elif kind == "obstacle":
        j = 0
        ob = ves.obstacles[0]
        front = fr.to_frame(ob.center, 0)[0] - ob.length_m / 2.0
        along = front - rng.uniform(0.0, 1.0 * Np * ves.ts * speed)
    else:
        raise ValueError(kind)
    cross = rng.uniform(-4.0, 4.0)
    xy = fr.from_frame(np.array([along, cross]), j)
    psi = fr.headings[j] + rng.normal(0.0, 0.05)
    x = np.zeros(6)
    x[X], x[Y], x[PSI], x[U] = xy[0], xy[1], psi, speed
    x[U + 1] = rng.normal(0.0, 0.05)
    ves.reset_state()
    ves.j = j
    ves.psi_ref = fr.heading_reference(psi, j)
    ves.s_l = float(fr.along_track(along, j) + rng.normal(0.0, 2.0))
    ves.v_l = speed
    k = int(rng.integers(0, max(1, ves.N - int((fr.total_length - ves.s_l) / (1.67 * ves.ts)) - 5)))
    plan = ves.planner.plan(k, ves.s_l, ves.v_l)
    tau_u = surge_drag(ves.params, speed) * rng.uniform(0.9, 1.1)
    u_seed = np.tile([tau_u, 0.0, 0.0], (Np, 1))
    prob, _ = ves.step_problem(x, plan.s_ref, u_seed)
    return prob

"""Chapter 6.5 reproduced: the three-vessel scenario under the cost-effective RDMPC (slow: one full run).

The run uses the centralized node relaxations (``solver = "central"``, 3x faster here): the
distributed B&B + ADMM reaches the same optimum per step (tests/test_rdmpc.py) and, on this
seed, the same arrivals and distances (bench/bench_rdmpc.py, docs/robust_mpc.md).
"""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from waterborne.control.robust import rdmpc
from waterborne.scenario import load_scenario
from waterborne.sim.harness import simulate

SCENARIO = Path(__file__).resolve().parents[3] / "scenarios" / "ch6_three_vessels.toml"

pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def run():
    scn = load_scenario(SCENARIO)
    st = replace(scn.controller.rdmpc, solver="central")
    ctrl = rdmpc.RobustFleetController(None, st, scn.environment.force_std_N, scn.scale)
    ctrl.setup(rdmpc.robust_problem(scn, st))
    res = simulate(scn, ctrl)
    ctrl.close()
    return scn, ctrl, res, rdmpc.robustness_summary(res)


def test_no_pair_closer_than_safety_distance(run):
    """(3.8) on the plant: every pair stays at least D_s = 100 m apart over the whole run."""
    scn, _, _, rob = run
    assert rob["min_distance_m"] >= scn.fleet.safety_distance_m
    assert rob["pairs_ok"] == 1.0


def test_every_vessel_arrives_without_recovery(run):
    """All three tasks are completed (within d_tol of the destination) and no recovery rule was used."""
    _, ctrl, res, _ = run
    assert all(a is not None for a in res.arrival_time_s.values())
    assert res.recoveries == 0


def test_v1_v3_arrive_within_tolerance(run):
    """V1 and V3 arrive within N_p·T_s = 35 s of Table 6.1's 401 s."""
    scn, _, res, _ = run
    for t in scn.tasks:
        if t.vessel in ("V1", "V3"):
            assert res.arrival_time_s[t.vessel] <= t.preferred_arrival_s + t.delay_tolerance_s


def test_v2_arrives_within_tolerance(run):
    """V2 arrives within N_p·T_s = 35 s of 401 s (thesis: 401 s)."""
    scn, _, res, _ = run
    t = next(t for t in scn.tasks if t.vessel == "V2")
    assert res.arrival_time_s["V2"] <= t.preferred_arrival_s + t.delay_tolerance_s


def test_claimed_robustness_above_95_percent(run):
    """The selected levels p(k) average above 95 % (thesis: all > 95 %) and never drop below 90 %."""
    _, _, _, rob = run
    assert rob["claimed_level"] >= 0.95
    assert rob["min_claimed_level"] >= 0.90


def test_measured_robustness_at_least_claimed(run):
    """On the plant the constraints (speed box, D_s) hold on at least the claimed fraction of steps, and the
    realised disturbance falls in ±z√Σ about as often as erf(z/√2) says (within 3 binomial σ)."""
    _, _, _, rob = run
    assert rob["state_ok"] >= rob["claimed_level"]
    assert rob["pairs_ok"] >= rob["claimed_level"]
    sigma = np.sqrt(rob["claimed_level"] * (1 - rob["claimed_level"]) / rob["samples"])
    assert rob["coverage"] >= rob["claimed_level"] - 3 * sigma
    assert rob["tube_ok"] >= rob["claimed_level"] - 3 * sigma


def test_at_most_two_branchings_every_step(run):
    """Thesis 6.5.4: at most two SOS1 branching operations at every step; every subgraph solve optimal."""
    _, ctrl, _, _ = run
    assert ctrl.robust_records
    assert max(r.branchings for r in ctrl.robust_records) <= 2
    assert all(r.status == "optimal" for r in ctrl.robust_records)

"""Ch. 5.5 reproduced on scenarios/ch5_five_vessels.toml: the issue's "must hold" list."""

import numpy as np
import pytest

from waterborne.control.fleet.controller import make_controller
from waterborne.scenario import load_scenario
from waterborne.sim.harness import simulate
from waterborne.sim.metrics import run_metrics

SCENARIO = "scenarios/ch5_five_vessels.toml"
CHOSEN_T = 142.0  # the thesis's comparison step: V1, V2, V3 coupled


@pytest.fixture(scope="module")
def runs():
    scn = load_scenario(SCENARIO)
    out = {}
    for variant in ("central", "admm", "fast"):
        ctrl = make_controller(scn, variant)
        ctrl.compare_central = True
        res = simulate(scn, ctrl)
        res.controller = variant
        out[variant] = (scn, ctrl, res, run_metrics(res))
        ctrl.close()
    return out


@pytest.mark.slow
@pytest.mark.parametrize("variant", ["central", "admm", "fast"])
def test_every_vessel_arrives_within_the_delay_tolerance(runs, variant):
    """Arrival ≤ Table 5.1 time + Np·Ts (the ch. 4 acceptable delay) for all five vessels."""
    scn, _, _, m = runs[variant]
    for task in scn.tasks:
        arr = m["vessels"][task.vessel]["arrival_time_s"]
        assert arr is not None, f"{task.vessel} never arrived"
        assert arr <= task.preferred_arrival_s + task.delay_tolerance_s


@pytest.mark.slow
@pytest.mark.parametrize("variant", ["central", "admm", "fast"])
def test_true_distance_keeps_the_safety_distance(runs, variant):
    """The nonlinear plant's distance between every pair stays ≥ D_s at every step."""
    scn, _, _, m = runs[variant]
    assert m["min_pairwise_distance_m"] >= scn.fleet.safety_distance_m
    assert m["recoveries"] == 0


@pytest.mark.slow
@pytest.mark.parametrize("variant", ["admm", "fast"])
def test_admm_reaches_the_centralized_cost_at_the_chosen_step(runs, variant):
    """At t ≈ 142 s (three vessels coupled) the ADMM cost is within 1 % of the centralized one."""
    _, ctrl, _, _ = runs[variant]
    rec = min(ctrl.records, key=lambda r: abs(r.t_s - CHOSEN_T))
    assert abs(rec.t_s - CHOSEN_T) < 5.0 and sorted(rec.members) == ["V1", "V2", "V3"]
    assert rec.trace.converged and rec.central_cost is not None
    assert rec.cost == pytest.approx(rec.central_cost, rel=0.01)


@pytest.mark.slow
def test_graph_shows_two_conflict_areas(runs):
    """Fig. 5.5: {V1, V2, V3} couple in the first area, {V4, V5} in the second, never all five."""
    _, ctrl, _, _ = runs["fast"]
    groups = {tuple(sorted(r.members)) for r in ctrl.records}
    assert ("V1", "V2", "V3") in groups and ("V4", "V5") in groups
    assert all(len(g) <= 3 for g in groups)

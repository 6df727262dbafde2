"""The heuristic's budget at scale (issue 13, item 4): deterministic work, stopped by the budget."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from waterborne.schedule import heuristic as H
from waterborne.schedule.backends import HighsBackend
from waterborne.schedule.heuristic import scaled_budget, solve_heuristic
from waterborne.schedule.instance import random_instance

REPO = Path(__file__).resolve().parents[2]


@pytest.mark.parametrize("n", [1, 7, 24, 40, H.BUDGET_SCALED_FROM_REQUESTS - 1])
def test_budget_as_given_below_the_scaling_size(n):
    """Below BUDGET_SCALED_FROM_REQUESTS requests the budget is used as given."""
    assert scaled_budget(n, 16000, 24) == (16000, 24)


@pytest.mark.parametrize("n,expected", [(60, (8000, 3)), (90, (5333, 1 + 1)), (300, (1600, 2))])
def test_budget_scales_down_from_the_scaling_size(n, expected):
    """From there: iterations x n_ref / n, evaluations x (n_ref / n)^3, at least 2 timings."""
    assert scaled_budget(n, 16000, 24) == expected


def test_budget_scaling_keeps_a_budget_of_one():
    """A budget of one evaluation is not raised to two."""
    assert scaled_budget(100, 10, 1) == (3, 1)


def test_exact_timing_stops_on_a_node_limit(monkeypatch):
    """Every exact timing runs HiGHS with the deterministic node limit EXACT_NODE_LIMIT."""
    seen = []
    real = HighsBackend.solve

    def spy(self, *args, **kw):
        seen.append(self.options.get("mip_max_nodes"))
        return real(self, *args, **kw)

    monkeypatch.setattr(HighsBackend, "solve", spy)
    inst = random_instance(np.random.default_rng(1), n_requests=7, n_vessels=3, n_berths=5)
    res = solve_heuristic(inst, 120.0, seed=0, iterations=300, evaluations=3)
    assert res.ok and res.stopped_by == "budget"
    assert seen and all(v == H.EXACT_NODE_LIMIT for v in seen)


@pytest.mark.slow
def test_generated_60_request_port_stops_by_budget_and_repeats(tmp_path):
    """The generated 12-vessel, 60-request port (make-port ch7_itt, seed 3) stops by its budget,
    not its 150 s cap (the old exact timing ran into the cap), and twice gives the same schedule."""
    from waterborne.scenario.generate import generate_port_scenario
    from waterborne.scenario.loader import load_scenario
    from waterborne.schedule.summary import run_solver
    from waterborne.schedule.travel_times import itt_instance

    path = tmp_path / "p12.toml"
    path.write_text(generate_port_scenario(REPO / "scenarios" / "ch7_itt.toml", 12, 60, 3600.0, 3))
    scn = load_scenario(path)
    inst, _ = itt_instance(scn)
    st = scn.scheduling
    runs = [run_solver(inst, "heuristic", st.time_limit_s, st.mip_gap, seed=int(scn.seed or 0),
                       iterations=st.heuristic_iterations, evaluations=st.heuristic_evaluations) for _ in range(2)]
    for res in runs:
        assert res.ok and res.stopped_by == "budget", res.message
    a, b = (r.schedule for r in runs)
    assert a == b
    assert runs[0].objective == runs[1].objective

"""Figures of an RDMPC run draw without warnings (report.robust)."""

from __future__ import annotations

import logging
import warnings
from pathlib import Path

from waterborne.control.vessel.los import LOSController
from waterborne.report.robust import plot_robust_trajectories
from waterborne.scenario import load_scenario
from waterborne.sim.harness import simulate

CH6 = Path(__file__).resolve().parents[2] / "scenarios" / "ch6_three_vessels.toml"


def test_conflict_zoom_draws_without_the_fixed_limits_warning(tmp_path, caplog):
    """The zoom panel fixes both limits with an equal aspect and no 'Ignoring fixed ... limits' message."""
    scn = load_scenario(CH6)
    res = simulate(scn, LOSController(), duration_s=20 * scn.sampling_time_s)
    with warnings.catch_warnings(), caplog.at_level(logging.WARNING, logger="matplotlib"):
        warnings.simplefilter("error")
        path = plot_robust_trajectories(res, tmp_path / "robust_trajectories.png")
    assert not [r.getMessage() for r in caplog.records if r.levelno >= logging.WARNING]
    assert Path(path).stat().st_size > 10_000

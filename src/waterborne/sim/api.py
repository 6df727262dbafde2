"""Controllers by name, and one simulation of a scenario under a named controller.

>>> from waterborne.scenario import load_scenario
>>> from waterborne.sim.api import simulate_scenario
>>> scn = load_scenario("scenarios/ch4_route.toml")
>>> result, metrics = simulate_scenario(scn, "los")   # doctest: +SKIP
"""

from __future__ import annotations

from waterborne.control.registry import check_controller

from .harness import SimResult, simulate
from .metrics import run_metrics


def make_controller(scenario, name: str):
    """Build the controller called ``name`` for ``scenario`` (:data:`~waterborne.control.registry.CONTROLLERS`)."""
    return check_controller(name).build(scenario)


def simulate_scenario(
    scenario,
    controller: str = "los",
    progress: bool = False,
    duration_s: float | None = None,
) -> tuple[SimResult, dict]:
    """Simulate ``scenario`` under the named controller; returns the result and its metrics
    (the metrics.json object). Writing an output folder is the job's
    (:func:`waterborne.jobs.simulate.run_simulation`)."""
    ctrl = make_controller(scenario, controller)
    result = simulate(scenario, ctrl, progress=progress, duration_s=duration_s)
    result.controller = controller
    return result, run_metrics(result)


def never_arrived(scenario, metrics: dict, controller: str) -> list[str]:
    """Vessels with a task (a destination) that did not arrive; a replay has no destination."""
    if controller == "replay":
        return []
    return [vid for vid, m in metrics.get("vessels", {}).items()
            if m.get("arrival_time_s") is None and scenario.tasks_for(vid)]

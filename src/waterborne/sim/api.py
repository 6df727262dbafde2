"""Controllers by name, and one simulation of a scenario under a named controller.

>>> from waterborne.scenario import load_scenario
>>> from waterborne.sim.api import simulate_scenario
>>> scn = load_scenario("scenarios/ch4_route.toml")
>>> result, metrics = simulate_scenario(scn, "los")   # doctest: +SKIP
"""

from __future__ import annotations

from importlib import import_module
from typing import Callable

from waterborne.errors import WaterborneError

from .harness import SimResult, simulate
from .metrics import run_metrics


def _los(scn):
    from waterborne.control.los import LOSController

    return LOSController()


def _replay(scn):
    from waterborne.control.replay import ReplayController

    return ReplayController()


def _lazy(module: str, attr: str, *args) -> Callable:
    def factory(scn):
        try:
            fn = getattr(import_module(module), attr)
        except (ImportError, AttributeError) as exc:
            raise WaterborneError(f"controller not available in this build ({module}.{attr}: {exc})") from None
        return fn(scn, *args)

    return factory


#: Controller name -> factory(scenario) -> Controller.
CONTROLLERS: dict[str, Callable] = {
    "los": _los,
    "replay": _replay,
    "ppf-ata": _lazy("waterborne.control.ppf_ata", "make_controller"),
    "central": _lazy("waterborne.control.fleet", "make_controller", "central"),
    "dppf-ata-admm": _lazy("waterborne.control.fleet", "make_controller", "admm"),
    "dppf-ata-fast": _lazy("waterborne.control.fleet", "make_controller", "fast"),
    "rdmpc": _lazy("waterborne.control.rdmpc", "make_controller"),
}

def make_controller(scenario, name: str):
    """Build the controller called ``name`` for ``scenario``."""
    try:
        factory = CONTROLLERS[name]
    except KeyError:
        raise WaterborneError(f"unknown controller {name!r}; expected one of {', '.join(CONTROLLERS)}") from None
    return factory(scenario)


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


def check_controller(name: str, option: str = "--controller") -> None:
    """Refuse an unknown controller name before anything is computed, listing the valid ones."""
    if name not in CONTROLLERS:
        raise WaterborneError(f"{option} {name!r}: unknown controller; expected one of {', '.join(CONTROLLERS)}")


def never_arrived(scenario, metrics: dict, controller: str) -> list[str]:
    """Vessels with a task (a destination) that did not arrive; a replay has no destination."""
    if controller == "replay":
        return []
    return [vid for vid, m in metrics.get("vessels", {}).items()
            if m.get("arrival_time_s") is None and scenario.tasks_for(vid)]

"""waterborne: scheduling and predictive control of waterborne AGV fleets for inter-terminal transport.

The house, from the ground floor up (each layer imports only those below it; the map with
every equation's home is docs/architecture.md):

    vessel → port → fleet → scenario → guidance → control → schedule → sim → report → jobs → cli

The names a notebook needs are here, imported on first use (``import waterborne`` stays cheap
and loads no solver library):

>>> import waterborne as wb
>>> scn = wb.load_scenario("scenarios/ch4_route.toml")                 # doctest: +SKIP
>>> result, metrics = wb.run_simulation(scn, "los", out_dir="out/los")  # doctest: +SKIP
>>> inst, _ = wb.itt_instance(wb.load_scenario("scenarios/ch7_itt.toml"))  # doctest: +SKIP
>>> wb.solve_milp(inst).objective                                       # doctest: +SKIP
"""

from __future__ import annotations

from importlib import import_module

__version__ = "0.1.0"

#: public name -> the module that defines it
_EXPORTS = {
    # scenarios
    "load_scenario": "waterborne.scenario",
    "validate_file": "waterborne.scenario",
    "packaged_scenario": "waterborne.scenario",
    "default_scenario_path": "waterborne.scenario",
    "Scenario": "waterborne.scenario",
    # controllers by name
    "CONTROLLERS": "waterborne.control.registry",
    "LEG_FOLLOWERS": "waterborne.control.registry",
    "make_controller": "waterborne.sim.api",
    # one simulation, the ITT closed loop, schedules
    "simulate_scenario": "waterborne.sim.api",
    "SimResult": "waterborne.sim.harness",
    "run_itt": "waterborne.sim.itt",
    "ITTOutcome": "waterborne.sim.itt",
    "itt_metrics": "waterborne.sim.itt",
    "itt_instance": "waterborne.schedule.travel_times",
    "ITTInstance": "waterborne.schedule",
    "Schedule": "waterborne.schedule",
    "ScheduleResult": "waterborne.schedule",
    "solve_milp": "waterborne.schedule",
    "solve_heuristic": "waterborne.schedule",
    "validate_schedule": "waterborne.schedule",
    "assign_speeds": "waterborne.schedule",
    # jobs: output folders, reports
    "run_simulation": "waterborne.jobs",
    "simulate_job": "waterborne.jobs",
    "run_job": "waterborne.jobs",
    "run_main": "waterborne.jobs",
    "schedule_job": "waterborne.jobs",
    "sweep_job": "waterborne.jobs",
    "pdptw_job": "waterborne.jobs",
    # errors
    "WaterborneError": "waterborne.errors",
    "ScenarioError": "waterborne.errors",
}

__all__ = ["__version__", *_EXPORTS]


def __getattr__(name: str):
    try:
        module = _EXPORTS[name]
    except KeyError:
        raise AttributeError(f"module 'waterborne' has no attribute {name!r}") from None
    value = getattr(import_module(module), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted(__all__)

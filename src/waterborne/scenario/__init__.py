"""waterborne.scenario: reading and validating scenario files.

A scenario is a TOML file (docs/scenario_format.md) that names the port (berths, lanes,
obstacles, a lat/lon origin), the fleet (vessel type, vessels, tasks or requests), the
environment and the settings of the scheduler, the fleet coupling and the controllers.
``load_scenario`` turns it into a frozen :class:`Scenario` (its settings tables typed, see
:mod:`waterborne.scenario.settings`) or raises
``waterborne.errors.ScenarioError`` listing every problem.

The thesis's scenarios ship with the package (``packaged_scenario(name)``); the files in
the repository's ``scenarios/`` folder are the same files (a test keeps them identical).
"""

from __future__ import annotations

from importlib import resources
from pathlib import Path

from .loader import check_file, load_scenario, scenario_from_dict, validate_file, validate_main
from .model import Request, Scenario, Task, VesselSpec, VesselType
from .settings import (
    THESIS_WEIGHTS,
    ADMMSettings,
    ControllerSettings,
    FleetMPCSettings,
    FleetSettings,
    PPFATASettings,
    RobustSettings,
    SchedulingSettings,
    TrackingWeights,
)

#: The scenario the main job runs when none is named: ch. 7 (Table 7.1).
DEFAULT_SCENARIO = "ch7_itt"


def packaged_scenarios() -> list[str]:
    """Names (file stems) of the scenarios shipped inside the package."""
    folder = resources.files("waterborne") / "data" / "scenarios"
    return sorted(p.name[: -len(".toml")] for p in folder.iterdir() if p.name.endswith(".toml"))


def packaged_scenario(name: str) -> Path:
    """Path of the packaged scenario ``name`` (e.g. "ch4_exp1"); raises WaterborneError when unknown."""
    from waterborne.errors import WaterborneError

    stem = name[: -len(".toml")] if name.endswith(".toml") else name
    p = resources.files("waterborne") / "data" / "scenarios" / f"{stem}.toml"
    if not p.is_file():
        raise WaterborneError(f"scenario '{name}': not shipped with the package; expected one of {', '.join(packaged_scenarios())}")
    return Path(str(p))


def default_scenario_path() -> Path:
    """The ch. 7 ITT scenario (six berths, seven requests, three vessels) shipped inside the package."""
    return packaged_scenario(DEFAULT_SCENARIO)


__all__ = [
    "DEFAULT_SCENARIO",
    "THESIS_WEIGHTS",
    "ADMMSettings",
    "ControllerSettings",
    "FleetMPCSettings",
    "FleetSettings",
    "PPFATASettings",
    "Request",
    "RobustSettings",
    "Scenario",
    "SchedulingSettings",
    "TrackingWeights",
    "Task",
    "VesselSpec",
    "VesselType",
    "check_file",
    "default_scenario_path",
    "load_scenario",
    "packaged_scenario",
    "packaged_scenarios",
    "scenario_from_dict",
    "validate_file",
    "validate_main",
]

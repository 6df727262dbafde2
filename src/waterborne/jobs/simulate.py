"""The ``simulate`` job: one scenario under one controller, into an output folder.

>>> from waterborne.scenario import load_scenario
>>> from waterborne.jobs import run_simulation
>>> scn = load_scenario("scenarios/ch4_route.toml")
>>> result, metrics = run_simulation(scn, "los", out_dir="out/ch4_los")   # doctest: +SKIP

The folder holds ``results.csv``, ``metrics.json`` (DESIGN.md contract), ``events.json``,
``trajectory.png`` and the controller's own figures (:data:`FIGURES`); with traffic (issue 15)
also ``traffic/encounters.csv``, ``traffic/encounter_map.png``, ``traffic/encounters.png`` and ``report.html``.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

from waterborne.jobs.folders import OutputFolder
from waterborne.report import encounters as encounter_figures
from waterborne.report import fleet as fleet_figures
from waterborne.report import ppf_ata as ppf_ata_figures
from waterborne.report import robust as robust_figures
from waterborne.report.trajectory import plot_trajectories
from waterborne.scenario import load_scenario
from waterborne.control.registry import check_controller
from waterborne.sim.api import never_arrived, simulate_scenario
from waterborne.sim.encounters import evaluate_encounters
from waterborne.sim.harness import SimResult
from waterborne.sim.results import write_run

#: Controller name -> its extra figure writers, each ``f(result, out_dir)`` -> path(s) or None.
FIGURES = {
    "ppf-ata": [ppf_ata_figures.plot_ppf_ata],
    "central": [fleet_figures.plot_fleet],
    "dppf-ata-admm": [fleet_figures.plot_fleet],
    "dppf-ata-fast": [fleet_figures.plot_fleet],
    "rdmpc": [fleet_figures.plot_fleet, robust_figures.plot_robust],
}


def write_figures(result: SimResult, controller: str, out: Path) -> list[Path]:
    """The trajectory plot plus the controller's own figures."""
    paths = [plot_trajectories(result, out / "trajectory.png")]
    for fn in FIGURES.get(controller, []):
        made = fn(result, out)
        if made:
            paths.extend(made if isinstance(made, (list, tuple)) else [made])
    return paths


def run_simulation(
    scenario,
    controller: str = "los",
    out_dir: str | Path | None = None,
    progress: bool = False,
    duration_s: float | None = None,
) -> tuple[SimResult, dict]:
    """Simulate ``scenario`` under the named controller; write its outputs if ``out_dir`` is given.

    Returns the result and its metrics (the metrics.json object).
    """
    result, metrics = simulate_scenario(scenario, controller, progress=progress, duration_s=duration_s)
    if out_dir is None:
        return result, metrics
    out = Path(out_dir)
    metrics = write_run(result, out)
    paths = write_figures(result, controller, out)
    if result.scenario.traffic.vessels:
        # traffic (issue 15): the encounter figures and report.html
        records = evaluate_encounters(result)
        figs = [("Trajectories", paths[0]),
                ("Encounters at least distance", encounter_figures.plot_traffic_map(result, records, out / "traffic" / "encounter_map.png")),
                ("Distance to traffic", encounter_figures.plot_encounters(result, records, out / "traffic" / "encounters.png"))]
        encounter_figures.write_traffic_report(out, result, records, metrics, figs)
        _export_situation(result.scenario, out / "traffic" / "situation.json")
    return result, metrics


def _export_situation(scn, path: Path) -> Path | None:
    """The run's traffic situation as trafficgen JSON when trafficgen is installed and the scenario has an [origin]."""
    try:
        import trafficgen  # noqa: F401
    except ImportError:
        return None
    if scn.origin is None or not any(scn.tasks_for(v.id) for v in scn.vessels):
        return None
    from waterborne.scenario.trafficgen_io import scenario_to_situation, write_situation

    return write_situation(scenario_to_situation(scn), path)


def traffic_encounters_job(out_dir: str | Path, seed: int = 2, own_speed_kn: float = 3.0, vector_time_min: float = 10.0,
                           overwrite: bool = False) -> list[Path]:
    """The trafficgen standard encounter set as JSON files ``traffic_situation_XX.json`` in ``out_dir``
    (:func:`waterborne.scenario.trafficgen_io.standard_situations`); a scenario runs one with
    ``[traffic_situation] json = FILE``."""
    from waterborne.scenario.trafficgen_io import standard_situations, write_situation

    out = Path(out_dir)
    sits = standard_situations(own_speed_kn=own_speed_kn, vector_time_min=vector_time_min, seed=seed)
    paths = [out / f"traffic_situation_{i:02d}.json" for i in range(1, len(sits) + 1)]
    clash = [p for p in paths if p.exists()]
    if clash and not overwrite:
        from waterborne.errors import WaterborneError

        raise WaterborneError(f"{clash[0]} exists; expected a new folder or --overwrite")
    return [write_situation(s, p) for s, p in zip(sits, paths)]


@dataclass
class SimulateOutcome:
    """What the simulate job did: the scenario's name, the controller, the metrics written, and
    the vessels with a destination that never reached it."""

    scenario: str
    controller: str
    metrics: dict
    not_arrived: list[str] = field(default_factory=list)


def simulate_job(scenario_path: str | Path, controller: str = "los", out_dir: str | Path = "out/simulate",
                 duration_s: float | None = None, progress: bool = False, overwrite: bool = False,
                 log: Callable[[str], None] = print) -> SimulateOutcome:
    """Check the controller and the output folder, load, simulate, write the folder whole.

    The scenario's warnings (``waterborne validate`` prints the same) go to ``log`` before computing.
    """
    check_controller(controller)
    scn = load_scenario(scenario_path)
    for w in scn.warnings:
        log(f"warning: {w}")
    with OutputFolder(out_dir, job="simulate", scenario=scenario_path, overwrite=overwrite) as tmp:
        _, metrics = run_simulation(scn, controller, out_dir=tmp, progress=progress, duration_s=duration_s)
    return SimulateOutcome(scn.name, controller, metrics, never_arrived(scn, metrics, controller))

"""The ``schedule`` job: schedule a scenario's transport requests and write the folder.

Reads a ch. 7 scenario, builds the instance ``waterborne run`` schedules (travel times by
the scenario's ``[scheduling] travel_time_model``), solves it (MILP or heuristic), checks
the schedule with the independent validator and writes ``schedule.json``, ``metrics.json``
(DESIGN.md contract) and the figures timeline.png (Figure 7.4), berth_gantt.png
(Figure 7.12), cargo_on_board.png (Figure 7.6) and request_windows.png (Figure 7.10).
"""

from __future__ import annotations

import logging
import math
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from waterborne.errors import WaterborneError
from waterborne.io import software_versions, write_json
from waterborne.jobs.folders import OutputFolder
from waterborne.report import schedule as fg
from waterborne.scenario import load_scenario
from waterborne.schedule.diagnose import diagnose_conflicts, diagnose_instance
from waterborne.schedule.instance import ITTInstance
from waterborne.schedule.result import ScheduleResult
from waterborne.schedule.summary import min_berth_interval, request_rows, run_solver, travel_time_model_of
from waterborne.schedule.travel_times import itt_instance
from waterborne.schedule.validator import validate_schedule

log = logging.getLogger(__name__)


@dataclass
class ScheduleOutcome:
    """What the schedule job did: the scenario's name, the solver result and the metrics written."""

    scenario: str
    result: ScheduleResult
    metrics: dict[str, Any]

    @property
    def ok(self) -> bool:
        """A schedule that the independent validator accepts."""
        return bool(self.metrics["validator_ok"])


def write_outputs(
    inst: ITTInstance, res: ScheduleResult, out_dir: str | Path, scenario: str, solver: str, figures: bool = True
) -> dict[str, Any]:
    """Validate, write schedule.json, metrics.json and the figures; return the metrics."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    sched = res.schedule
    if sched is not None:
        violations = validate_schedule(inst, sched, discrete_speeds=(solver == "milp"))
    else:
        violations = [f"no schedule: solver status {res.status} ({res.message})"]
    rows = request_rows(inst, sched) if sched is not None else []
    metrics: dict[str, Any] = {
        "scenario": scenario,
        "solver": res.solver or solver,
        "travel_time_model": travel_time_model_of(inst),
        "objective": float(res.objective) if res.objective is not None else math.nan,
        "bound": res.bound,
        "solve_time_s": float(res.solve_time_s),
        "status": res.status,
        "mip_gap": res.mip_gap,
        "vessels_used": int(sched.vessels_used) if sched is not None else 0,
        "validator_ok": bool(sched is not None and not violations),
        "violations": violations,
        "software": software_versions(),
        "cost_terms": res.cost_terms,
        "n_requests": inst.n_requests,
        "n_vessels": inst.n_vessels,
        "time_windows_met": bool(rows and all(r["window_met"] for r in rows)),
        "min_berth_interval_s": min_berth_interval(inst, sched) if sched is not None else None,
        "berth_interval_s": inst.berth_interval_s,
        "max_load_teu": (
            max(
                (v.load_on_arrival_teu + float(inst.node_load[v.node]) for vs in sched.vessels for v in vs.visits),
                default=0.0,
            )
            if sched is not None
            else None
        ),
        "capacity_teu": inst.capacity_teu,
        "model_size": res.model_size,
        "message": res.message,
        "stopped_by": res.stopped_by,
        "requests": rows,
        "complete": True,  # written only when the solve ended (an interrupted one writes nothing)
    }
    doc = {
        "scenario": scenario,
        "solver": metrics["solver"],
        "status": res.status,
        "objective": metrics["objective"],
        "berths": list(inst.berths),
        "requests": rows,
        **(sched.to_dict(inst) if sched is not None else {"vessels": []}),
    }
    write_json(out / "schedule.json", doc)
    write_json(out / "metrics.json", metrics)
    if figures and sched is not None:
        fg.plot_vessel_timeline(inst, sched, out / "timeline.png")
        fg.plot_berth_gantt(inst, sched, out / "berth_gantt.png")
        fg.plot_cargo_on_board(inst, sched, out / "cargo_on_board.png")
        fg.plot_request_windows(inst, sched, out / "request_windows.png")
    return metrics


def schedule_job(scenario_path: str | Path, out_dir: str | Path, solver: str | None = None, time_limit_s: float | None = None,
                 travel_time_model: str | None = None, overwrite: bool = False) -> ScheduleOutcome:
    """Schedule a scenario's requests into ``out_dir``.

    The instance is the one ``waterborne run`` schedules: travel times by the scenario's
    ``[scheduling] travel_time_model`` (or ``travel_time_model`` when given), recorded in
    metrics.json as ``travel_time_model``. ``out_dir`` is checked before solving and
    replaced whole at the end (:class:`~waterborne.jobs.folders.OutputFolder`; ``overwrite``
    allows replacing a folder of another job or scenario). ``solver`` None: the scenario's
    ``[scheduling] solver``. Every request is scheduled, also those announced during the run
    (``announced_s``): the plan with the whole day known in advance. Requests that cannot be
    scheduled at all raise :class:`~waterborne.errors.WaterborneError` naming them.
    """
    scn = load_scenario(scenario_path)
    solver = solver or scn.scheduling.solver
    with OutputFolder(out_dir, job="schedule", scenario=scenario_path, overwrite=overwrite) as tmp:
        inst, _ = itt_instance(scn, travel_time_model)
        problems = diagnose_instance(inst)
        if problems:
            raise WaterborneError(f"{scenario_path}: the requests cannot be scheduled: " + "; ".join(problems))
        st = scn.scheduling
        tl = time_limit_s if time_limit_s is not None else st.time_limit_s
        t0 = time.perf_counter()
        res = run_solver(inst, solver, tl, st.mip_gap, seed=int(scn.seed or 0),
                         iterations=st.heuristic_iterations, evaluations=st.heuristic_evaluations)
        if res.status == "infeasible":
            raise WaterborneError(
                f"{scenario_path}: no schedule serves all requests: " + "; ".join(diagnose_conflicts(inst))
            )
        log.info("schedule %s with %s: %s in %.2f s", scn.name, solver, res.status, time.perf_counter() - t0)
        metrics = write_outputs(inst, res, tmp, scn.name, solver)
    return ScheduleOutcome(scn.name, res, metrics)

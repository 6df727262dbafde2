"""``waterborne schedule SCENARIO --out DIR [--solver milp|heuristic] [--time-limit S]``.

Reads a ch. 7 scenario, schedules its requests, checks the schedule with the independent
validator and writes ``schedule.json``, ``metrics.json`` (DESIGN.md contract) and the
figures timeline.png (Figure 7.4), berth_gantt.png (Figure 7.12), cargo_on_board.png
(Figure 7.6) and request_windows.png (Figure 7.10).
"""

from __future__ import annotations

import logging
import math
import time
from pathlib import Path
from typing import Any

from waterborne.errors import WaterborneError
from waterborne.io import software_versions, write_json
from waterborne.schedule.diagnose import diagnose_instance
from waterborne.schedule.instance import ITTInstance
from waterborne.schedule.result import Schedule, ScheduleResult
from waterborne.schedule.validator import validate_schedule

log = logging.getLogger(__name__)


def min_berth_interval(inst: ITTInstance, schedule: Schedule) -> float | None:
    """Smallest gap (s) between stays of different vessels at one berth; None if no berth is shared."""
    L = inst.node_berth
    stays: dict[int, list[tuple[float, float, int]]] = {}
    for vs in schedule.vessels:
        if not vs.used:
            continue
        for k, v in enumerate(vs.visits):
            start = v.departure_s if k == 0 else v.arrival_s
            stays.setdefault(int(L[v.node]), []).append((start, v.departure_s, vs.vessel))
    best = math.inf
    for items in stays.values():
        items.sort()
        for i in range(len(items)):
            for j in range(i + 1, len(items)):
                if items[i][2] != items[j][2]:
                    best = min(best, items[j][0] - items[i][1])
    return None if best == math.inf else float(best)


def travel_time_model_of(inst: ITTInstance) -> str:
    """The travel-time model ``inst`` was built with: "thesis" (d / u, 7.9) or "lane-profile"."""
    return "thesis" if inst.lane_loss_s is None else "lane-profile"


def request_rows(inst: ITTInstance, schedule: Schedule) -> list[dict[str, Any]]:
    """One row per request: vessel, pickup/delivery times, delay, whether the window is met."""
    where: dict[int, tuple[int, Any]] = {}
    for vs in schedule.vessels:
        for v in vs.visits[1:]:
            where[v.node] = (vs.vessel, v)
    rows = []
    for r, rid in enumerate(inst.request_ids):
        p = where.get(inst.pickup(r))
        d = where.get(inst.delivery(r))
        row: dict[str, Any] = {
            "request": rid,
            "origin": inst.berths[inst.origin[r]],
            "destination": inst.berths[inst.destination[r]],
            "volume_teu": float(inst.volume_teu[r]),
            "release_s": float(inst.release_s[r]),
            "due_s": float(inst.due_s[r]),
            "vessel": inst.vessel_ids[p[0]] if p else None,
        }
        if p and d:
            row.update(
                pickup_arrival_s=p[1].arrival_s,
                pickup_start_s=p[1].service_start_s,
                pickup_departure_s=p[1].departure_s,
                delivery_arrival_s=d[1].arrival_s,
                delivery_departure_s=d[1].departure_s,
                delay_s=max(0.0, d[1].departure_s - inst.due_s[r], p[1].departure_s - inst.due_s[r]),
            )
            row["window_met"] = bool(
                row["delay_s"] <= 1e-6 and p[1].service_start_s >= inst.release_s[r] - 1e-6
            )
        else:
            row["window_met"] = False
        rows.append(row)
    return rows


def run_solver(inst: ITTInstance, solver: str, time_limit_s: float | None, mip_gap: float | None) -> ScheduleResult:
    """Dispatch to the MILP or the heuristic (if installed)."""
    if solver == "milp":
        from waterborne.schedule.milp import solve_milp

        return solve_milp(inst, time_limit_s=time_limit_s, mip_gap=mip_gap)
    if solver == "heuristic":
        try:
            from waterborne.schedule.heuristic import solve_heuristic
        except ImportError as exc:
            raise WaterborneError(f"--solver heuristic: the heuristic is not available ({exc})") from exc
        return solve_heuristic(inst, 60.0 if time_limit_s is None else float(time_limit_s))
    raise WaterborneError(f"--solver {solver!r}: expected 'milp' or 'heuristic'")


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
        from waterborne.schedule import figures as fg

        fg.plot_vessel_timeline(inst, sched, out / "timeline.png")
        fg.plot_berth_gantt(inst, sched, out / "berth_gantt.png")
        fg.plot_cargo_on_board(inst, sched, out / "cargo_on_board.png")
        fg.plot_request_windows(inst, sched, out / "request_windows.png")
    return metrics


def schedule_cli(scenario_path: str | Path, out_dir: str | Path, solver: str = "milp", time_limit_s: float | None = None,
                 travel_time_model: str | None = None, overwrite: bool = False) -> int:
    """Schedule a scenario's requests; returns 0 with a valid schedule, 1 otherwise.

    The instance is the one ``waterborne run`` schedules: travel times by the scenario's
    ``[scheduling] travel_time_model`` (or ``travel_time_model`` when given), recorded in
    metrics.json as ``travel_time_model``. ``out_dir`` is checked before solving and
    replaced whole at the end (:class:`~waterborne.output_folder.OutputFolder`; ``overwrite``
    allows replacing a folder of another job or scenario).
    """
    from waterborne.scenario import load_scenario
    # the lane-profile instance builder lives in sim/itt.py for now (an architecture issue
    # moves it below schedule); calling it keeps one model per scenario in every command
    from waterborne.sim.itt import itt_instance

    from waterborne.output_folder import OutputFolder

    scn = load_scenario(scenario_path)
    with OutputFolder(out_dir, job="schedule", scenario=scenario_path, overwrite=overwrite) as tmp:
        inst, _ = itt_instance(scn, travel_time_model)
        problems = diagnose_instance(inst)
        if problems:
            raise WaterborneError(f"{scenario_path}: the requests cannot be scheduled: " + "; ".join(problems))
        st = scn.scheduling
        tl = time_limit_s if time_limit_s is not None else getattr(st, "time_limit_s", None)
        t0 = time.perf_counter()
        res = run_solver(inst, solver, tl, getattr(st, "mip_gap", None))
        if res.status == "infeasible":
            from waterborne.schedule.diagnose import diagnose_conflicts

            raise WaterborneError(
                f"{scenario_path}: no schedule serves all requests: " + "; ".join(diagnose_conflicts(inst))
            )
        log.info("schedule %s with %s: %s in %.2f s", scn.name, solver, res.status, time.perf_counter() - t0)
        metrics = write_outputs(inst, res, tmp, scn.name, solver)
    print(
        f"{scn.name}: {res.status}, objective {metrics['objective']:.6g}, {metrics['vessels_used']} vessels, "
        f"{res.solve_time_s:.2f} s, validator {'ok' if metrics['validator_ok'] else 'FAILED'}"
    )
    for v in metrics["violations"]:
        print(f"  violation: {v}")
    return 0 if metrics["validator_ok"] else 1

"""What a schedule amounts to, read off it: per-request rows, the least berth interval, the
travel-time model of its instance; and the solver dispatch (MILP or heuristic) the
``schedule`` job (:mod:`waterborne.jobs.schedule`) and the main job share.
"""

from __future__ import annotations

import math
from typing import Any

from waterborne.errors import WaterborneError
from waterborne.schedule.instance import ITTInstance
from waterborne.schedule.result import Schedule, ScheduleResult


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
                # the delay counts from the service end (the departure may be later with free waiting)
                delay_s=max(0.0, d[1].service_start_s + inst.service_s[r] - inst.due_s[r],
                            p[1].service_start_s + inst.service_s[r] - inst.due_s[r]),
            )
            row["window_met"] = bool(
                row["delay_s"] <= 1e-6 and p[1].service_start_s >= inst.release_s[r] - 1e-6
            )
        else:
            row["window_met"] = False
        rows.append(row)
    return rows


def run_solver(
    inst: ITTInstance,
    solver: str,
    time_limit_s: float | None,
    mip_gap: float | None,
    *,
    seed: int = 0,
    iterations: int | None = None,
    evaluations: int | None = None,
) -> ScheduleResult:
    """Dispatch to the MILP or the heuristic (if installed).

    The heuristic stops on its budget (``iterations``, ``evaluations``; None: its
    defaults, the ``[scheduling]`` defaults) with ``time_limit_s`` (60 s when None) as a
    safety cap, seeded by ``seed``."""
    if solver == "milp":
        from waterborne.schedule.milp import solve_milp

        return solve_milp(inst, time_limit_s=time_limit_s, mip_gap=mip_gap)
    if solver == "heuristic":
        try:
            from waterborne.schedule.heuristic import solve_heuristic
        except ImportError as exc:
            raise WaterborneError(f"--solver heuristic: the heuristic is not available ({exc})") from exc
        budget = {k: v for k, v in (("iterations", iterations), ("evaluations", evaluations)) if v is not None}
        return solve_heuristic(inst, 60.0 if time_limit_s is None else float(time_limit_s), seed=int(seed), **budget)
    raise WaterborneError(f"--solver {solver!r}: expected 'milp' or 'heuristic'")

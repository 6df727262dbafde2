"""waterborne.schedule: which vessel serves which request, when, and how fast (ch. 7.3, 7.4.1).

- :class:`ITTInstance` (instance.py): berths, distances, requests, fleet, settings.
- :class:`Schedule`, :class:`ScheduleResult` (result.py): what schedulers return.
- :func:`solve_milp` (milp.py): the scheduling MILP (7.1)-(7.29), HiGHS by default.
- :func:`validate_schedule` (validator.py): independent check of every rule.
- :func:`assign_speeds` (speed_assignment.py): real-time speed assignment (7.34)-(7.42),
  routes fixed; also the exact timing/speed/berth-interval repair for heuristics.
"""

from __future__ import annotations

from typing import Any

from waterborne.schedule.instance import ITTInstance, Weights, random_instance, speed_levels
from waterborne.schedule.result import (
    Schedule,
    ScheduleResult,
    VesselSchedule,
    Visit,
    schedule_cost,
)

_LAZY = {
    "solve_milp": "waterborne.schedule.milp",
    "validate_schedule": "waterborne.schedule.validator",
    "assign_speeds": "waterborne.schedule.speed_assignment",
    "VesselState": "waterborne.schedule.speed_assignment",
    "planned_state": "waterborne.schedule.speed_assignment",
    "solve_heuristic": "waterborne.schedule.heuristic",
}

__all__ = [
    "ITTInstance",
    "Weights",
    "random_instance",
    "speed_levels",
    "Schedule",
    "ScheduleResult",
    "VesselSchedule",
    "Visit",
    "schedule_cost",
    *_LAZY,
]


def __getattr__(name: str) -> Any:
    """Import solver modules on first use (they pull in highspy)."""
    if name in _LAZY:
        import importlib

        return getattr(importlib.import_module(_LAZY[name]), name)
    raise AttributeError(f"module 'waterborne.schedule' has no attribute {name!r}")

"""The fleet MPC of ch. 5 as a leg follower for the ITT closed loop of ch. 7.

:class:`FleetLegFollower` is a :class:`~waterborne.control.fleet.FleetController`
(centralized, ADMM or fast ADMM, coupling graph rebuilt every step) whose routes change
during the run: the schedule executor assigns each vessel the lane of its next leg with
the arrival time the real-time speed assignment planned, (7.32)–(7.33) and (7.43); the
local tracking MPC paces itself to that arrival time. A vessel at a berth has no leg: it
leaves the working set (3.7) and keeps station at the berth with its local MPC.
"""

from __future__ import annotations

import numpy as np

from waterborne.control.base import Leg
from waterborne.control.fleet import FleetController, FleetProblem, problem_from_scenario
from waterborne.control.fleet_local import TrackingPlanner
from waterborne.errors import WaterborneError


class FleetLegFollower(FleetController):
    """Fleet MPC with per-vessel legs that the ITT executor assigns and re-times."""

    def __init__(self, scenario, variant: str = "fast", brake_mps2: float | None = None) -> None:
        super().__init__(None, variant)
        self.name = f"{self.name}-legs"
        self._scenario = scenario
        vt = scenario.vessel_type
        m_u = vt.params.m - vt.params.X_udot
        # braking ramp of the local reference: a third of the surge force limit
        self.brake_mps2 = float(brake_mps2) if brake_mps2 is not None else float(vt.limits.tau_max[0]) / (3.0 * m_u)

    def _problem(self, scenario) -> FleetProblem:
        """The fleet problem with every vessel at its start on a stub route (legs come later)."""
        return problem_from_scenario(_with_stub_tasks(scenario), self.variant)

    def reset(self, scenario, vessel_ids: list[str]) -> None:
        self._setup(self._problem(scenario))
        for i, vid in enumerate(self.ids):
            self.done[vid] = True  # no leg yet: station keeping at the start berth
            self.departures[i] = 0.0
        self.planned_arrival: dict[str, float | None] = {vid: None for vid in self.ids}

    def _planner(self, vid: str, waypoints: np.ndarray, departure_s: float, arrival_s: float | None) -> TrackingPlanner:
        pb = self.problem
        return TrackingPlanner(
            vid, pb.params, pb.limits, pb.environment, pb.sampling_time_s, pb.horizon,
            np.asarray(waypoints, float), departure_s, arrival_s, pb.arrival_tolerance_m, pb.weights,
            brake_mps2=self.brake_mps2,
        )  # fmt: skip

    def assign_leg(self, vessel: str, leg: Leg | None) -> None:
        if vessel not in self.planners:
            raise WaterborneError(f"fleet leg follower: unknown vessel {vessel!r}")
        if leg is None:
            self.done[vessel] = True
            return
        i = self.ids.index(vessel)
        old = self.planners[vessel]
        new = self._planner(vessel, leg.route.waypoints, leg.departure_s, leg.preferred_arrival_s)
        new.u_plan = old.u_plan.copy()  # warm seed: the previous plan's inputs
        self.planners[vessel] = new
        self.departures[i] = leg.departure_s
        self.destinations[i] = np.asarray(leg.route.waypoints[-1], float)
        self.done[vessel] = False

    def set_reference(self, vessel: str, speed_mps: float | None = None, arrival_s: float | None = None) -> None:
        if arrival_s is not None and not self.done.get(vessel, True):
            self.planners[vessel].arrival_s = float(arrival_s)

    def hold(self, vessel: str, position, heading_rad: float | None = None) -> None:
        """Moored: keep station at ``position`` with the local MPC (heading is left as it is)."""
        i = self.ids.index(vessel)
        p = np.asarray(position, float).reshape(2)
        old = self.planners[vessel]
        psi = float(heading_rad) if heading_rad is not None else 0.0
        stub = np.array([p - 1.0 * np.array([np.cos(psi), np.sin(psi)]), p])
        new = self._planner(vessel, stub, 0.0, None)
        new.u_plan = old.u_plan.copy()
        self.planners[vessel] = new
        self.destinations[i] = p
        self.done[vessel] = True


def _with_stub_tasks(scenario):
    """A copy of ``scenario`` with one 1 m task per vessel at its start (fleet set-up only)."""
    from dataclasses import replace

    from waterborne.port import Route
    from waterborne.scenario.model import Task

    tasks = []
    for v in scenario.vessels:
        x = np.asarray(v.initial_state, float)
        end = x[:2] + np.array([np.cos(x[2]), np.sin(x[2])])
        tasks.append(Task(vessel=v.id, route=Route(np.array([x[:2], end])), departure_s=0.0,
                          preferred_arrival_s=None, delay_tolerance_s=None, final_heading_rad=None))
    return replace(scenario, tasks=tuple(tasks))


def make_leg_follower(scenario, variant: str = "fast") -> FleetLegFollower:
    """Factory used by the ITT loop (``controller="dppf-ata-fast"`` and friends)."""
    return FleetLegFollower(scenario, variant)

"""The controller protocol: what the simulation harness asks of every controller.

A controller receives the measured states of all vessels at time t and returns the
forces to hold over the next sampling period (zero-order hold, (3.10)), plus per-vessel
log columns and events (recoveries, waypoint switches, ...). It never sees the plant.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Protocol, runtime_checkable

import numpy as np

if TYPE_CHECKING:  # pragma: no cover
    from waterborne.scenario import Scenario


@dataclass
class ControlOutput:
    """One control step's decision.

    ``tau``: full-scale (τ_u, τ_v, τ_r) per vessel; ``log``: extra results-table columns per
    vessel (floats); ``events``: human-readable lines ("recovery: ..." counts as a recovery);
    ``done``: vessels that have finished their task (the harness stops when all are done).
    """

    tau: dict[str, np.ndarray]
    log: dict[str, dict[str, float]] = field(default_factory=dict)
    events: list[str] = field(default_factory=list)
    done: dict[str, bool] = field(default_factory=dict)


@runtime_checkable
class Controller(Protocol):
    """State in, force out: the one protocol every controller implements."""

    name: str

    def reset(self, scenario: "Scenario", vessel_ids: list[str]) -> None:
        """Prepare for a run of ``scenario`` controlling ``vessel_ids``."""

    def step(self, t_s: float, states: dict[str, np.ndarray]) -> ControlOutput:
        """Decide the forces for the period [t_s, t_s + Ts) from the measured states.

        A controller that avoids non-cooperative traffic also defines
        ``observe_traffic(t_s, observations)`` (not part of the protocol: optional); the harness
        calls it before ``step`` with :class:`waterborne.guidance.colregs.TrafficObservation` s.
        """


@dataclass
class Leg:
    """One route to follow: what a :class:`LegFollower` tracks for one vessel.

    ``speed_mps`` is an external speed reference (the upper level of ch. 7, (7.43)); when
    it is None the controller paces itself to ``preferred_arrival_s`` (ch. 4), or sails
    at its maximum speed when that is None too.
    """

    route: object  # waterborne.port.Route
    departure_s: float = 0.0
    preferred_arrival_s: float | None = None
    speed_mps: float | None = None
    final_heading_rad: float | None = None

    @classmethod
    def from_task(cls, task) -> "Leg":
        return cls(
            route=task.route,
            departure_s=float(task.departure_s),
            preferred_arrival_s=task.preferred_arrival_s,
            final_heading_rad=task.final_heading_rad,
        )


@runtime_checkable
class LegFollower(Controller, Protocol):
    """A controller whose routes and speed references can change during a run (ch. 7)."""

    def assign_leg(self, vessel: str, leg: Leg | None) -> None:
        """Follow ``leg`` from now on; ``None``: no leg (no thrust)."""

    def set_reference(self, vessel: str, speed_mps: float | None = None, arrival_s: float | None = None) -> None:
        """Re-time the current leg: a speed reference and/or a planned arrival time (7.43);
        each controller uses what it tracks (LOS the speed, the fleet MPC the arrival)."""

    def hold(self, vessel: str, position, heading_rad: float | None = None) -> None:
        """Keep the vessel at ``position`` (moored at a berth), optionally turning it to ``heading_rad``."""

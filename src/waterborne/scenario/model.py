"""Typed scenario objects: what a validated scenario file turns into.

Everything here is full scale SI in the scenario's local east/north frame; angles are
radians (degrees only in the file). See docs/scenario_format.md for the file format.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

from waterborne.port import Berth, RectObstacle, Route
from waterborne.vessel.model import Environment
from waterborne.vessel.params import Limits, VesselParams
from waterborne.vessel.scaling import FroudeScale

from .traffic import TrafficSetup
from .settings import THESIS_WEIGHTS, BerthZoneSettings, ControllerSettings, FleetSettings, SchedulingSettings

__all__ = [
    "THESIS_WEIGHTS", "ControllerSettings", "FleetSettings", "Request", "Scenario", "SchedulingSettings", "Task",
    "VesselSpec", "VesselType",
]  # fmt: skip


@dataclass(frozen=True)
class VesselType:
    """The homogeneous fleet's hull: full-scale parameters, limits (3.3), size and cargo figures."""

    params: VesselParams
    limits: Limits
    length_m: float
    capacity_teu: float = 0.0
    container_mass_kg: float = 0.0


@dataclass(frozen=True, eq=False)
class VesselSpec:
    """One vessel: id, initial state x0 = [x, y, psi, u, v, r] (6,) and the berth it starts at."""

    id: str
    initial_state: np.ndarray
    start_berth: str | None = None


@dataclass(frozen=True)
class Task:
    """An ITT task of chapters 4-6: one route for one vessel with a departure and arrival time.

    ``delay_tolerance_s`` is the acceptable delay Delta-t of ch. 4.6 (167 s there);
    ``final_heading_rad`` the berthing heading of the final pose (4.30).
    """

    vessel: str
    route: Route
    departure_s: float = 0.0
    preferred_arrival_s: float | None = None
    delay_tolerance_s: float | None = None
    final_heading_rad: float | None = None

    @property
    def destination(self) -> np.ndarray:
        return self.route.end


@dataclass(frozen=True)
class Request:
    """An ITT request of ch. 7.2 (Table 7.1): volume from origin berth to destination berth in a time window."""

    id: str
    origin: str
    destination: str
    volume_teu: float
    release_s: float
    due_s: float
    #: when the request becomes known to the dispatcher (issue 14; 0: known in advance, the thesis's case)
    announced_s: float = 0.0


@dataclass(frozen=True, eq=False)
class Scenario:
    """A validated scenario (see docs/scenario_format.md); build it with ``load_scenario``."""

    name: str
    source: Path | None
    description: str
    origin: tuple[float, float] | None
    sampling_time_s: float
    duration_s: float
    seed: int
    scale: FroudeScale
    environment: Environment
    vessel_type: VesselType
    vessels: tuple[VesselSpec, ...] = ()
    tasks: tuple[Task, ...] = ()
    obstacles: tuple[RectObstacle, ...] = ()
    berths: dict[str, Berth] = field(default_factory=dict)
    lanes: dict[tuple[str, str], Route] = field(default_factory=dict)
    requests: tuple[Request, ...] = ()
    scheduling: SchedulingSettings | None = None
    fleet: FleetSettings = field(default_factory=FleetSettings)
    #: the berth approach protocol ([berth_zones], beyond the thesis)
    berth_zones: BerthZoneSettings = field(default_factory=BerthZoneSettings)
    #: every [controller.*] table, typed (waterborne.scenario.settings)
    controller: ControllerSettings = field(default_factory=ControllerSettings)
    replay_csv: Path | None = None
    #: non-cooperative traffic ([[traffic]]) and the COLREGs settings ([colregs]), docs/traffic.md
    traffic: TrafficSetup = field(default_factory=TrafficSetup)
    replay_scale: str = "full"  # [replay] scale: the force table at "full" or "model" scale
    #: what the loader warns about without refusing the file (an arrival earlier than the
    #: speed limit allows, a request that must be late, sizes beyond those measured), each
    #: "FILE: KEY: message"; ``waterborne validate`` prints them as "warning: ..." lines
    warnings: tuple[str, ...] = ()

    # ------------------------------------------------------------------ derived facts
    @property
    def sampling_time_model_s(self) -> float:
        """T_s at model scale (the thesis quotes these: 1 s, 0.5 s, 0.6 s)."""
        return float(self.scale.to_model(self.sampling_time_s, "time"))

    def vessel(self, vessel_id: str) -> VesselSpec:
        for v in self.vessels:
            if v.id == vessel_id:
                return v
        raise KeyError(vessel_id)

    def tasks_for(self, vessel_id: str) -> tuple[Task, ...]:
        return tuple(t for t in self.tasks if t.vessel == vessel_id)

    def route_between(self, a: str, b: str) -> Route:
        """The lane from berth a to berth b (a lane b -> a is used reversed); else the straight line."""
        if (a, b) in self.lanes:
            return self.lanes[(a, b)]
        if (b, a) in self.lanes:
            return self.lanes[(b, a)].reversed()
        pa, pb = self.berths[a].position, self.berths[b].position
        names = (self.berths[a].name, self.berths[b].name)
        return Route(np.vstack([pa, pb]), names)

    def distance_matrix(self, ids: Sequence[str]) -> np.ndarray:
        """Route lengths d_ij (metres) between the berths ``ids``; zero on the diagonal."""
        n = len(ids)
        d = np.zeros((n, n))
        for i, a in enumerate(ids):
            for j, b in enumerate(ids):
                if i != j:
                    d[i, j] = self.route_between(a, b).length
        return d

    def transformed(self, angle_rad: float, offset=(0.0, 0.0)) -> "Scenario":
        """The same scenario rotated by ``angle_rad`` (CCW about the frame origin), then shifted by ``offset``.

        Positions, waypoints, berths, lanes, obstacles and initial states move; headings,
        final headings, obstacle headings and the current and force directions turn by
        the angle; body-frame velocities are unchanged. The rotated port is no longer on
        the globe, so ``origin`` and the berths' lat/lon become None. A physical run of
        the result is the rotated run of the original (a test of frame consistency).
        """
        c, s = np.cos(angle_rad), np.sin(angle_rad)
        rot = np.array([[c, -s], [s, c]])
        off = np.asarray(offset, dtype=float).reshape(2)

        def move(p: np.ndarray) -> np.ndarray:
            return rot @ np.asarray(p, dtype=float) + off

        vessels = []
        for v in self.vessels:
            x0 = np.array(v.initial_state, dtype=float)
            x0[:2] = move(x0[:2])
            x0[2] = x0[2] + angle_rad
            x0.setflags(write=False)
            vessels.append(VesselSpec(v.id, x0, v.start_berth))
        tasks = tuple(
            replace(
                t,
                route=t.route.transformed(angle_rad, off),
                final_heading_rad=None if t.final_heading_rad is None else t.final_heading_rad + angle_rad,
            )
            for t in self.tasks
        )
        obstacles = tuple(
            RectObstacle(move(o.center), o.length_m, o.width_m, o.heading_rad + angle_rad, o.name) for o in self.obstacles
        )
        berths = {k: Berth(b.id, b.name, move(b.position), None, None, tuple(move(h) for h in b.holding_points))
                  for k, b in self.berths.items()}
        lanes = {k: r.transformed(angle_rad, off) for k, r in self.lanes.items()}
        env = replace(
            self.environment,
            current_direction_rad=self.environment.current_direction_rad + angle_rad,
            force_direction_rad=self.environment.force_direction_rad + angle_rad,
        )
        return replace(
            self, origin=None, vessels=tuple(vessels), tasks=tasks, obstacles=obstacles, berths=berths, lanes=lanes,
            environment=env,
        )  # fmt: skip

    def communication_range(self, horizon: int) -> float:
        """D_c = 2 u_max T_s N_p + l + alpha (ch. 3.1.2) with u_max the surge limit of the vessel type."""
        from waterborne.fleet import communication_range

        u_max = float(self.vessel_type.limits.nu_max[0])
        return communication_range(u_max, self.sampling_time_s, horizon, self.vessel_type.length_m, self.fleet.comm_margin_m)

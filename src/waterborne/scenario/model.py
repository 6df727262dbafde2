"""Typed scenario objects: what a validated scenario file turns into.

Everything here is full scale SI in the scenario's local east/north frame; angles are
radians (degrees only in the file). See docs/scenario_format.md for the file format.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np

from waterborne.port import Berth, RectObstacle, Route
from waterborne.vessel.model import Environment
from waterborne.vessel.params import Limits, VesselParams
from waterborne.vessel.scaling import FroudeScale

#: The thesis's weights of (7.1), (7.34), (7.46) (ch. 7.5); defaults of [scheduling.weights].
THESIS_WEIGHTS: dict[str, float] = {
    "c1": 1e4, "c2": 1e-2, "c3": 1e2, "c4": 1e3, "c5": 1e8, "c6": 1e8, "c7": 100.0, "c8": 100.0, "c9": 1.0,
}  # fmt: skip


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


@dataclass(frozen=True)
class SchedulingSettings:
    """Settings of the ch. 7 scheduling problems (7.1)-(7.29) and (7.34)-(7.42).

    ``speed_levels_mps`` are the n_u mid-points u_r of the discretised speed range (7.3.3).
    """

    speed_levels_mps: tuple[float, ...]
    capacity_teu: float
    service_time_s: float
    berth_interval_s: float
    weights: dict[str, float]
    max_wait_s: float
    max_delay_s: float
    time_limit_s: float | None = None
    mip_gap: float | None = None
    speed_min_mps: float | None = None
    speed_max_mps: float | None = None
    #: "thesis": a leg takes d / u (7.9); "lane-profile": d / u + the lane's time loss
    travel_time_model: str = "thesis"
    #: initial schedule of the main job: "milp" (exact, (7.1)-(7.29)) or "heuristic" (many requests)
    solver: str = "milp"
    #: closed loop: berth orders of stays further apart than this (s) in the previous real-time
    #: schedule stay fixed in the next one (None: every order re-decided each step, as the thesis)
    realtime_order_window_s: float | None = None


@dataclass(frozen=True)
class FleetSettings:
    """Coupling of ch. 3.1.2: safety distance D_s (3.8), margin alpha of D_c, arrival tolerance d_tol (3.7);
    the ITT leg follower's punctuality margin (it aims to arrive this long before the schedule's arrival)."""

    safety_distance_m: float = 100.0
    comm_margin_m: float = 50.0
    arrival_tolerance_m: float = 10.0
    arrival_margin_s: float = 0.0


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
    controller: dict[str, dict[str, Any]] = field(default_factory=dict)
    replay_csv: Path | None = None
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
        berths = {k: Berth(b.id, b.name, move(b.position), None, None) for k, b in self.berths.items()}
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

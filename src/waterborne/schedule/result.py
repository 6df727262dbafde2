"""Schedules and scheduling results: what every scheduler returns, what the validator reads.

A :class:`Schedule` lists, for every vessel, the visits it makes in order. A visit is one
numbered node of the instance (start, pickup or delivery, see
:mod:`waterborne.schedule.instance`) with its arrival time a_i at the berth, service start
max(a_i, t_i,min) (or later, if the vessel waits), departure time delta_i (service start +
s_i; later when the vessel stays at the berth after its service, ``waiting = "free"``),
the load on board on arrival y_i and the speed u_ij sailed on the leg into the visit (a
vessel that arrives later than departure + d_ij / u_ij + loss held before the berth).
The first visit of each vessel is its start node; its departure time is the time the
vessel leaves its start berth. A vessel whose only visit is its start node is not used.

:func:`schedule_cost` evaluates the objective (7.1) of a schedule directly from its visits,
independently of any model, so that MILP, heuristics and speed assignment are compared on
the same figure.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from waterborne.schedule.instance import ITTInstance


@dataclass(frozen=True)
class Visit:
    """One node of a vessel's route with its times (s), speed in (m/s) and load (TEU)."""

    node: int
    arrival_s: float
    service_start_s: float
    departure_s: float
    load_on_arrival_teu: float = 0.0
    speed_in_mps: float | None = None  # None for the start visit and for zero-length legs


@dataclass(frozen=True)
class VesselSchedule:
    """The visits of vessel ``vessel`` (index into ``inst.vessel_ids``), start node first."""

    vessel: int
    visits: tuple[Visit, ...]

    @property
    def used(self) -> bool:
        """True when the vessel serves at least one pickup or delivery."""
        return len(self.visits) > 1

    @property
    def route(self) -> list[int]:
        """Pickup/delivery nodes in visiting order (the start node left out)."""
        return [v.node for v in self.visits[1:]]


@dataclass(frozen=True)
class Schedule:
    """One :class:`VesselSchedule` per vessel of the fleet, in fleet order."""

    vessels: tuple[VesselSchedule, ...]

    def routes(self) -> list[list[int]]:
        """Node lists per vessel (start node left out)."""
        return [vs.route for vs in self.vessels]

    @property
    def vessels_used(self) -> int:
        """Number of vessels that serve at least one request."""
        return sum(vs.used for vs in self.vessels)

    def visits_of(self, vessel: int) -> tuple[Visit, ...]:
        """Visits of one vessel."""
        return self.vessels[vessel].visits

    def to_dict(self, inst: ITTInstance) -> dict[str, Any]:
        """JSON-ready description: per vessel its visits with berth, request and action."""
        out = []
        L = inst.node_berth
        q = inst.node_load
        for vs in self.vessels:
            rows = []
            for v in vs.visits:
                r = inst.node_request(v.node)
                rows.append(
                    {
                        "node": int(v.node),
                        "kind": inst.node_kind(v.node),
                        "request": None if r is None else inst.request_ids[r],
                        "berth": inst.berths[L[v.node]],
                        "arrival_s": float(v.arrival_s),
                        "service_start_s": float(v.service_start_s),
                        "departure_s": float(v.departure_s),
                        "load_on_arrival_teu": float(v.load_on_arrival_teu),
                        "load_change_teu": float(q[v.node]),
                        "speed_in_mps": None if v.speed_in_mps is None else float(v.speed_in_mps),
                    }
                )
            out.append({"vessel": inst.vessel_ids[vs.vessel], "used": vs.used, "visits": rows})
        return {"vessels": out}

    @classmethod
    def from_dict(cls, inst: ITTInstance, data: dict[str, Any]) -> "Schedule":
        """Inverse of :meth:`to_dict`."""
        vid = {v: k for k, v in enumerate(inst.vessel_ids)}
        vessels = []
        for row in data["vessels"]:
            visits = tuple(
                Visit(
                    node=int(x["node"]),
                    arrival_s=float(x["arrival_s"]),
                    service_start_s=float(x["service_start_s"]),
                    departure_s=float(x["departure_s"]),
                    load_on_arrival_teu=float(x.get("load_on_arrival_teu", 0.0)),
                    speed_in_mps=None if x.get("speed_in_mps") is None else float(x["speed_in_mps"]),
                )
                for x in row["visits"]
            )
            vessels.append(VesselSchedule(vessel=vid[row["vessel"]], visits=visits))
        return cls(vessels=tuple(vessels))


@dataclass
class ScheduleResult:
    """What a scheduler returns.

    ``status``: "optimal" (proven within the MIP gap target), "feasible" (a schedule, not
    proven optimal), "infeasible" (proven: no schedule exists), "no_solution" (stopped
    without a schedule, e.g. time limit), "error" (the solver failed; see ``message``).
    ``objective`` is the model's objective; ``cost_terms`` the c1..c6 contributions.
    ``stopped_by`` (the heuristic): "budget" when it ran its iteration/evaluation budget
    (the schedule depends only on the instance and the seed), "time_limit" when the time
    cap stopped it first (the schedule depends on the machine's speed); None for the MILP.
    ``relaxed`` (the real-time speed assignment): the relaxations it needed to return a
    schedule, in the order they were applied: "order_hint" (the berth orders fixed by the
    order hint were freed), "windows" (w_max and d_max dropped), "fallback" (the solver
    returned nothing; the schedule is the deterministic forward plan); () when none.
    """

    status: str
    schedule: Schedule | None
    objective: float | None = None
    bound: float | None = None
    mip_gap: float | None = None
    solve_time_s: float = 0.0
    solver: str = ""
    cost_terms: dict[str, float] = field(default_factory=dict)
    message: str = ""
    model_size: dict[str, int] = field(default_factory=dict)
    stopped_by: str | None = None
    relaxed: tuple[str, ...] = ()

    @property
    def ok(self) -> bool:
        """True when a schedule is available."""
        return self.schedule is not None and self.status in ("optimal", "feasible")


def schedule_cost(inst: ITTInstance, schedule: Schedule) -> dict[str, float]:
    """Objective (7.1) of a schedule, term by term, computed from its visits.

    - c1: vessels that leave their start node for a request node;
    - c2: sum over legs of (m_c * y_j + m) * d_ij, y_j the load carried on the leg;
    - c3: sum over legs of u_ij^2 * d_ij (7.21);
    - c4: sojourn, sum over used vessels of (last departure - start departure);
    - c5: waiting, sum over request nodes of (service start - arrival);
    - c6: delay, sum over request nodes of max(0, service end - due), the service end
      being service start + s_i (the departure may be later, ``waiting = "free"``).

    Returns a dict with the weighted terms "c1".."c6" and their sum "total".
    """
    w = inst.weights
    L = inst.node_berth
    due = inst.node_due
    srv = inst.node_service
    used = 0
    mass_dist = speed_energy = sojourn = wait = delay = 0.0
    for vs in schedule.vessels:
        if not vs.used:
            continue
        used += 1
        visits = vs.visits
        sojourn += visits[-1].departure_s - visits[0].departure_s
        for prev, cur in zip(visits[:-1], visits[1:]):
            dij = float(inst.distance_m[L[prev.node], L[cur.node]])
            mass_dist += (inst.container_mass_kg * cur.load_on_arrival_teu + inst.empty_mass_kg) * dij
            if dij > 0:
                u = cur.speed_in_mps
                if u is None or u <= 0:
                    u = dij / max(cur.arrival_s - prev.departure_s, 1e-9)
                speed_energy += u * u * dij
            wait += max(0.0, cur.service_start_s - cur.arrival_s)
            delay += max(0.0, cur.service_start_s + srv[cur.node] - due[cur.node])
    terms = {
        "c1": w.c1 * used,
        "c2": w.c2 * mass_dist,
        "c3": w.c3 * speed_energy,
        "c4": w.c4 * sojourn,
        "c5": w.c5 * wait,
        "c6": w.c6 * delay,
    }
    terms["total"] = float(sum(terms.values()))
    return {k: float(v) for k, v in terms.items()}


def empty_schedule(inst: ITTInstance) -> Schedule:
    """Every vessel at its start berth, nothing served (the start of constructive methods)."""
    t0 = inst.start_time_s
    return Schedule(
        vessels=tuple(
            VesselSchedule(vessel=k, visits=(Visit(node=k, arrival_s=t0, service_start_s=t0, departure_s=t0),))
            for k in range(inst.n_vessels)
        )
    )


def node_array(schedule: Schedule, inst: ITTInstance) -> dict[str, np.ndarray]:
    """Arrival, service start, departure and vessel per node (NaN / -1 where unvisited)."""
    N = inst.n_nodes
    out = {
        "arrival_s": np.full(N, np.nan),
        "service_start_s": np.full(N, np.nan),
        "departure_s": np.full(N, np.nan),
        "vessel": np.full(N, -1, dtype=int),
    }
    for vs in schedule.vessels:
        for v in vs.visits:
            out["arrival_s"][v.node] = v.arrival_s
            out["service_start_s"][v.node] = v.service_start_s
            out["departure_s"][v.node] = v.departure_s
            out["vessel"][v.node] = vs.vessel
    return out

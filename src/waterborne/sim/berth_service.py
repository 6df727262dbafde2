"""The plant-side process of the ITT port (ch. 7.4.2): berths that serve, cargo on board.

What happens to a vessel at the quays, whatever the schedule intended: a vessel that has
reached a berth waits until the berth is free — no other vessel berthed there and the last
other vessel left at least T ago, (7.13)–(7.15) — and until the request is released, then is
served for s_i per node (quay cranes), its load changing by the node's TEU; it is ready to
leave when its last service at that berth ends. The hull's mass follows the cargo on board,
m + m_c y (7.47).

The decisions — when to leave the start berth, which lane and at what speed — are the
schedule executor's (:class:`waterborne.sim.itt.ITTController`); this module only reports
when a vessel is ready to sail (:meth:`BerthService.advance` calls ``depart``) and records
what happened (:class:`NodeRecord`, the berth log).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Callable

#: Phases of a vessel's mission. HOLDING: keeping station at a holding point for a berth zone
#: (stationary, like a moored hull); PARKING: sailing off a berth to a holding point to free its
#: zone (after the last service, or before a late first departure) — see
#: :mod:`waterborne.sim.berth_traffic`.
AT_START, SAILING, AT_BERTH, FINISHED = "at_start", "sailing", "at_berth", "finished"
HOLDING, PARKING = "holding", "parking"
#: phases in which the hull is under way (the results table's ``sailing`` = 1)
UNDER_WAY = (SAILING, PARKING)


@dataclass
class NodeRecord:
    """What actually happened at one request node."""

    node: int
    hold_s: float | None = None  # turned off to a holding point for the berth's zone (None: went straight in)
    arrival_s: float | None = None  # reached the berth
    berthing_s: float | None = None  # service start (berth free and request released)
    departure_s: float | None = None  # service end


@dataclass
class Mission:
    """A vessel's execution state: remaining node list, phase, load, the current leg."""

    vessel: str
    index: int
    nodes: list[int]
    berth: str  # current (or last) berth id
    phase: str = AT_START
    load_teu: float = 0.0
    leg_route: object | None = None
    leg_to: int | None = None
    arrived_s: float | None = None
    service_start_s: float | None = None
    records: dict[int, NodeRecord] = field(default_factory=dict)
    start_departure_s: float | None = None
    stay_start_s: float | None = None  # berthing time of the current stay
    leg_key: tuple[int, int] | None = None  # (from, to) berth indices of the current leg
    leg_s: float = 0.0  # arc length along the current leg's reference profile
    # --- berth approach protocol (waterborne.sim.berth_traffic)
    stage: str = "lane"  # while SAILING: "lane", "to_hold" (diverted), "approach" (cleared, from a hold)
    bound_for: str | None = None  # the berth of the current leg
    cleared: bool = False  # cleared into bound_for's zone
    hold_key: tuple[str, int] | None = None  # reserved holding point
    hold_xy: object | None = None  # its position, while reserved
    after_park: str | None = None  # the phase a PARKING vessel returns to
    stall_since_s: float | None = None  # turning off to a holding point, standing next to a sailing hull since


class BerthService:
    """Berth occupancy, service, cargo on board and the berth log of one run.

    ``missions`` are the vessels' execution states (shared with the executor, which moves
    them between berths); ``berth_interval_s`` is the wait between one vessel's departure and
    another's service start at a berth: T of (7.13)–(7.15) by default (the thesis's executor).
    With the berth approach protocol the executor passes 0: the zone keeps the two hulls apart
    (the next one enters only once the first is out, :mod:`waterborne.sim.berth_traffic`), and the
    schedule's T, which counts that exit, the ask and the entry, is the plan's
    (:func:`~waterborne.schedule.travel_times.zone_interval`). Holding a cleared vessel at the berth
    point for T after the departure as well counted the exit twice: a vessel cleared into the zone
    as soon as the leaver was out then waited up to 70 s at the berth (docs/berth_zones.md).
    """

    def __init__(self, inst, missions: dict[str, Mission], hull_mass_kg: float, container_mass_kg: float,
                 berth_interval_s: float | None = None) -> None:
        self.inst = inst
        self.berth_interval_s = float(inst.berth_interval_s if berth_interval_s is None else berth_interval_s)
        self.missions = missions
        self.hull_mass_kg = float(hull_mass_kg)
        self.container_mass_kg = float(container_mass_kg)
        self.berth_log: list[tuple[str, str, float, float]] = []  # (berth, vessel, start, end)
        self._last_departure: dict[str, tuple[str, float]] = {}  # berth -> (vessel, time)
        self._occupant: dict[str, str] = {}

    def mass(self, vid: str) -> float:
        """(7.47): hull mass plus the containers on board."""
        return self.hull_mass_kg + self.container_mass_kg * self.missions[vid].load_teu

    def berth_of(self, node: int) -> str:
        return self.inst.berths[self.inst.node_berth[node]]

    def free_for(self, berth: str, vid: str, t: float) -> bool:
        """(7.13)–(7.15): nobody else berthed, and the last other vessel left ≥ ``berth_interval_s`` ago."""
        occ = self._occupant.get(berth)
        if occ is not None and occ != vid:
            return False
        last = self._last_departure.get(berth)
        return last is None or last[0] == vid or t >= last[1] + self.berth_interval_s - 1e-9

    def give_up(self, m: Mission, t: float) -> None:
        """The vessel moves off its berth before its stay there is over (it yields the berth's zone
        to another vessel and waits at a holding point, :meth:`~waterborne.sim.itt.ITTController._vacate`):
        the berth is no longer its. Between two of its services there (the next one's request not
        yet released) the occupancy stayed its own, and the vessel it had made way for then
        arrived, could never start its service, and kept the zone, while the first one waited
        outside for that zone: on the medium port day V8 stood at berth 3 from 15,516 s to the end
        of the run, and nine vessels queued for it. The stay so far goes into the berth log."""
        if self._occupant.get(m.berth) == m.vessel:
            self._leave(m, t)

    def _leave(self, m: Mission, t: float) -> None:
        """The berth is free of ``m`` from ``t`` on: occupancy, last departure, the stay in the berth log."""
        self._occupant.pop(m.berth, None)
        self._last_departure[m.berth] = (m.vessel, t)
        if m.stay_start_s is not None:
            self.berth_log.append((m.berth, m.vessel, m.stay_start_s, t))
        m.stay_start_s = None

    def arrive(self, m: Mission, t: float) -> None:
        """The vessel reached the berth of its next node (at the start berth or after a leg)."""
        m.phase = AT_BERTH
        m.arrived_s = t
        rec = m.records[m.nodes[0]]
        rec.arrival_s = t if rec.arrival_s is None else rec.arrival_s  # the first time (it may yield and come back)

    def serve(self, m: Mission, t: float, depart: Callable[[Mission, float], None], events: list[str]) -> None:
        """Serve the nodes at the vessel's berth as far as time allows; ``depart(m, t)`` when it is
        ready to sail to another berth."""
        inst = self.inst
        release, service, load = inst.node_release, inst.node_service, inst.node_load
        vid = m.vessel
        while m.phase == AT_BERTH:
            node = m.nodes[0]
            if m.service_start_s is None:
                if t + 1e-9 >= release[node] and self.free_for(m.berth, vid, t):
                    m.service_start_s = t
                    m.records[node].berthing_s = t
                    if m.stay_start_s is None:
                        m.stay_start_s = t
                    self._occupant[m.berth] = vid
                return
            if t + 1e-9 < m.service_start_s + service[node]:
                return
            # service of this node done
            end = m.service_start_s + service[node]
            m.records[node].departure_s = end
            m.load_teu += float(load[node])
            m.nodes.pop(0)
            m.service_start_s = None
            if m.nodes and self.berth_of(m.nodes[0]) == m.berth:
                m.records[m.nodes[0]].arrival_s = end
                continue
            self._leave(m, end)
            if m.nodes:
                m.phase = SAILING
                depart(m, t)
            else:
                m.phase = FINISHED
                events.append(f"finished: vessel {vid} at berth {m.berth}")

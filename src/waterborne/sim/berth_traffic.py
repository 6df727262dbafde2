"""The berth approach protocol of the ITT closed loop: who may be inside a berth zone.

Beyond the thesis (issue 13; docs/berth_zones.md). A berth's zone
(:class:`~waterborne.guidance.berth_zones.BerthZone`) is held by at most one vessel:

* a vessel sailing for a berth asks to enter when its distance to go falls below the
  request distance (holding distance + a margin of braking distance, so that it can still
  turn off to a holding point); it is cleared when nobody holds the zone, and then holds it
  through its approach, its services and its departure until its hull is outside the zone;
* a vessel that is not cleared sails to a free holding point of that berth, keeps station
  there (not sailing: it is a stationary hull like a moored one) and asks again every step;
  cleared, it sails the straight approach from where it is to the berth point;
* a stationary holder that has no service there now (finished, or waiting for a later
  departure from its start berth) and is asked for its zone moves to a holding point; the
  executor asks ahead of time (a vessel that will ask within T + 20 s, and, for a hull with
  nothing left to do, any vessel with a service there), since parking from rest takes that long;
* vessels that start on one berth: the first of them (scenario order) is moored there, the
  others start at its holding points (:func:`start_layout`).

:class:`BerthTraffic` keeps the holders and the holding-point reservations; the decisions
about legs stay with the schedule executor (:class:`waterborne.sim.itt.ITTController`).
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np


class BerthTraffic:
    """Zone holders and holding-point reservations of one run (module docstring)."""

    def __init__(self, zones: dict) -> None:
        self.zones = zones
        self.holder: dict[str, str | None] = {b: None for b in zones}
        self._hold_owner: dict[tuple[str, int], str] = {}
        self._leaving: set[tuple[str, int]] = set()  # reserved points whose vessel is sailing off them
        #: berths whose zone a vessel asked for and did not get this step (stationary holders vacate)
        self.wanted: dict[str, str] = {}

    def enter(self, vid: str, berth: str) -> bool:
        """Clear ``vid`` into the zone of ``berth`` if nobody else holds it; whether it is cleared."""
        h = self.holder.get(berth)
        if h is None or h == vid:
            self.holder[berth] = vid
            self.wanted.pop(berth, None)
            return True
        self.wanted.setdefault(berth, vid)
        return False

    def take(self, vid: str, berth: str) -> None:
        """``vid`` holds ``berth`` from the start (moored there at t = 0)."""
        self.holder[berth] = vid

    def held_by(self, vid: str) -> list[str]:
        return [b for b, h in self.holder.items() if h == vid]

    def release_left(self, vid: str, xy, keep: set[str]) -> list[str]:
        """Release every zone ``vid`` holds but ``keep`` whose circle its hull ``xy`` has left."""
        out = []
        for b in self.held_by(vid):
            if b not in keep and self.zones[b].distance(xy) >= self.zones[b].radius_m:
                self.holder[b] = None
                out.append(b)
        return out

    def reserve_hold(self, vid: str, berth: str, xy, others=(), clear_m: float = 0.0
                     ) -> tuple[tuple[str, int], np.ndarray] | None:
        """A free holding point for ``vid``: of ``berth`` (nearest to ``xy``), else of the nearest berth
        that has one free; a point within ``clear_m`` of a hull at ``others`` (the other vessels'
        positions) is not free either. None when every holding point is taken."""
        self.free_hold(vid, leaving_too=False)
        xy = np.asarray(xy, float)[:2]
        near = [np.asarray(o, float)[:2] for o in others]
        order = sorted(self.zones, key=lambda b: (b != berth, float(np.hypot(*(self.zones[b].position - self.zones[berth].position)))))
        for b in order:
            free = [(k, h) for k, h in enumerate(self.zones[b].holding_points) if (b, k) not in self._hold_owner
                    and all(float(np.hypot(*(h - o))) >= clear_m for o in near)]
            if free:
                k, h = min(free, key=lambda kh: float(np.hypot(*(kh[1] - xy))))
                self._hold_owner[(b, k)] = vid
                return (b, k), np.asarray(h, float).copy()
        return None

    def claim_hold(self, vid: str, key: tuple[str, int]) -> np.ndarray:
        """Reserve the holding point ``key`` for ``vid`` (a vessel that starts there)."""
        self._hold_owner[key] = vid
        return np.asarray(self.zones[key[0]].holding_points[key[1]], float).copy()

    def leave_hold(self, vid: str) -> None:
        """``vid`` sails off its holding point: the point stays reserved until its hull is clear of it
        (:meth:`release_left_holds`; it may turn on the spot first, and the next vessel must not be
        sent there meanwhile)."""
        for key in [k for k, v in self._hold_owner.items() if v == vid]:
            self._leaving.add(key)

    def release_left_holds(self, vid: str, xy, clear_m: float) -> None:
        """Free the holding points ``vid`` is leaving once its hull at ``xy`` is ``clear_m`` from them."""
        xy = np.asarray(xy, float)[:2]
        for key in [k for k in self._leaving if self._hold_owner.get(k) == vid]:
            h = self.zones[key[0]].holding_points[key[1]]
            if float(np.hypot(*(np.asarray(h, float) - xy))) >= clear_m:
                self._leaving.discard(key)
                del self._hold_owner[key]

    def free_hold(self, vid: str, leaving_too: bool = True) -> None:
        for key in [k for k, v in self._hold_owner.items() if v == vid and (leaving_too or k not in self._leaving)]:
            del self._hold_owner[key]
            self._leaving.discard(key)


def start_layout(scn, zones: dict, priority: dict[str, float] | None = None) -> tuple[object, dict[str, tuple[str, int]]]:
    """Vessels that start on one berth: the one of highest ``priority`` (default: scenario order)
    stays moored at the berth point, each other one starts at a holding point of that berth
    facing the berth (at rest), in order of priority. Returns the
    scenario with those initial states and, per moved vessel, its holding point key. A berth with
    more starting vessels than holding points is refused (add ``[[berths]] holding_points`` or raise
    ``[berth_zones] holding_points``)."""
    from waterborne.errors import WaterborneError
    from waterborne.scenario.model import VesselSpec

    seen: dict[str, int] = {}
    moved: dict[str, tuple[str, int]] = {}
    vessels = []
    order = sorted(range(len(scn.vessels)), key=lambda i: (-(priority or {}).get(scn.vessels[i].id, 0.0), i))
    rank = {scn.vessels[i].id: r for r, i in enumerate(order)}
    for v in sorted(scn.vessels, key=lambda v: rank[v.id]):
        b = v.start_berth
        if b is None or b not in zones:
            vessels.append(v)
            continue
        k = seen.get(b, 0)
        seen[b] = k + 1
        if k == 0:
            vessels.append(v)
            continue
        holds = zones[b].holding_points
        if k - 1 >= len(holds):
            raise WaterborneError(
                f"{scn.source or scn.name}: vessels: {k + 1} vessels start at berth '{b}', which has {len(holds)} "
                f"holding point(s); expected at most {len(holds) + 1} (raise [berth_zones] holding_points)")
        h = np.asarray(holds[k - 1], float)
        p = zones[b].position
        x0 = np.zeros(6)
        x0[:2] = h
        x0[2] = math.atan2(p[1] - h[1], p[0] - h[0])
        x0.setflags(write=False)
        vessels.append(VesselSpec(v.id, x0, v.start_berth))
        moved[v.id] = (b, k - 1)
    by_id = {v.id: v for v in vessels}
    return replace(scn, vessels=tuple(by_id[v.id] for v in scn.vessels)), moved

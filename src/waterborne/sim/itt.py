"""Closed-loop scheduling and control of an ITT fleet (ch. 7.4–7.5), and its open-loop twin.

The decision hierarchy of Figure 7.3, run on the nonlinear plant:

1. **Scheduling, once** (7.1)–(7.29): the MILP assigns requests to vessels and fixes the
   node order, the speeds and the times.
2. **Real-time speed assignment, every control step** (7.34)–(7.42), closed loop only:
   from the measured states — remaining node lists N_v(k), the projected position on the
   current leg (distance left, (7.33)), the load on board y_v⁰(k), elapsed service — the
   speeds, arrival times and the berth order (I_ij) are re-decided; the current leg's
   speed u_{i(i+1)}(k) is the upper-level reference of (7.43). Open loop keeps the initial
   schedule's speeds (and departure times from the start berth).
3. **Control**: a :class:`~waterborne.control.base.LegFollower` sails each leg at the
   reference speed. Its hull mass follows the cargo on board, m + m_c y (7.47).
4. **Berth service**: a vessel that arrives waits until the berth is free (no other
   vessel berthed, and the last other vessel left at least T ago, (7.13)–(7.15); with the
   berth approach protocol the zone does that instead, :class:`BerthService`) and until
   the release time, then is served for s_i per node (quay cranes); it departs as soon as
   its last service at that berth ends.

A request is *non-performing* when its delivery service ends after its due time; the
non-performance rate is delayed TEU / total TEU (7.5.2).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field, replace

import numpy as np

from waterborne.control.base import ControlOutput, Leg
from waterborne.control.registry import check_controller
from waterborne.errors import WaterborneError
from waterborne.scenario.generate import SIMULATION_TAIL_S
from waterborne.schedule.travel_times import itt_instance, lane_profiles, lane_time_loss
from waterborne.sim.berth_service import (AT_BERTH, AT_START, FINISHED, HOLDING, PARKING, SAILING, UNDER_WAY, BerthService,
                                          Mission, NodeRecord)
from waterborne.sim.berth_traffic import BerthTraffic, start_layout
from waterborne.sim.metrics import (OVERSHOOT_WINDOW_M, breach_event_text, lane_cross_track, lane_keeping,
                                    separation_metrics)
from waterborne.vessel.model import U, X, Y

@dataclass
class ITTOutcome:
    """Everything an ITT run produced: the plant run, the execution records, schedules."""

    mode: str
    sim: object  # SimResult
    instance: object
    initial: object  # ScheduleResult of the MILP
    missions: dict[str, Mission]
    schedules: list[tuple[float, object]]  # (t, Schedule) real-time updates
    berth_log: list[tuple[str, str, float, float]]  # (berth, vessel, start, end)
    speed_times_ms: list[float]
    recoveries: int
    rt_validated: int = 0  # real-time schedules checked by the validator
    rt_violations: list = field(default_factory=list)  # (t, violations) of those that failed
    #: one dict per separation-breach episode (:func:`~waterborne.sim.metrics.separation_metrics`),
    #: its line also in ``sim.events``
    separation_events: list = field(default_factory=list)
    #: closed-loop control steps that had no validated real-time plan (the speed assignment found
    #: none, failed, or its schedule failed the validator); must be 0
    no_plan_steps: int = 0
    #: real-time problems that needed a relaxation: "order_hint", "windows", "fallback" -> steps
    relaxations: dict = field(default_factory=dict)
    #: online requests (issue 14): "plan" (insertion + speed assignment) or "rule" (the baseline),
    #: each request's announcement time, and (t, request ids, vessels whose route changed) per dispatch
    dispatcher: str = "plan"
    announced_s: object = None
    dispatches: list = field(default_factory=list)


#: the online dispatchers of :class:`ITTController` (waterborne.schedule.online)
DISPATCHERS = ("plan", "rule")
#: online, the "plan" dispatcher also relocates requests not yet begun this often (s) between
#: announcements, from the real-time schedule's times (a vessel that fell behind hands work on)
REPLAN_PERIOD_S = 300.0

#: a hull sailing to a holding point within this distance of it at under 1.5 m/s is handed to the
#: station keeper (metres)
HOLD_CAPTURE_M = 40.0
#: the real-time speed assignment's HiGHS MIPs (more than 24 berth-order binaries) stop after this
#: many branch-and-bound nodes, a deterministic work limit (the 5 s time limit stays a cap): on the
#: large port day's third hour a 105-178-binary problem with every order free ran into the 5 s limit
#: at every step, and what it found then depended on the machine; 100 nodes took 2-3.5 s there
REALTIME_NODE_LIMIT = 100
#: once the search over every berth order has found no schedule that keeps the windows (so they
#: were relaxed), the next FREE_ORDER_RETRY_CALLS - 1 real-time problems whose hinted orders admit
#: none relax the windows with the hinted orders at once; every FREE_ORDER_RETRY_CALLS-th tries
#: every order again (the large port day: the search failed at 21 steps in a row, 5 s each)
FREE_ORDER_RETRY_CALLS = 10
#: a vessel turning off to a holding point that stands (surge under STALL_SPEED_MPS) for STALL_S within
#: D_s + STALL_RANGE_M of a sailing vessel stops and keeps station where it is (:meth:`ITTController._unblock`)
STALL_SPEED_MPS, STALL_S, STALL_RANGE_M = 0.3, 30.0, 50.0
#: ... but not where the rest of the other vessel's leg passes within D_s + STAND_CLEAR_M (the leg
#: follower's reference clearance from a stationary hull, OBSTACLE_CLEARANCE_M) (metres)
STAND_CLEAR_M = 30.0
#: a vessel cleared into its berth's zone that stands (surge under STALL_SPEED_MPS) for BERTH_STALL_S
#: within BERTH_CAPTURE_M of the berth point is handed to the station keeper (:meth:`ITTController._berth_capture`)
BERTH_CAPTURE_M, BERTH_STALL_S = 50.0, 20.0


class ITTController:
    """The schedule executor of ch. 7.4 wrapped around a leg-following controller."""

    name = "itt"

    def __init__(self, scenario, instance, initial, inner, mode: str = "closed", snapshot_times=(750.0,),
                 profiles: dict | None = None, zones: dict | None = None, start_holds: dict | None = None,
                 announced_s=None, dispatcher: str = "plan", baseline_speed_mps: float | None = None):
        if mode not in ("closed", "open"):
            raise WaterborneError(f"ITT mode {mode!r}: expected 'closed' or 'open'")
        if dispatcher not in DISPATCHERS:
            raise WaterborneError(f"ITT dispatcher {dispatcher!r}: expected one of {', '.join(DISPATCHERS)}")
        self.scn, self.inst, self.initial, self.inner, self.mode = scenario, instance, initial, inner, mode
        # online requests (issue 14, waterborne.schedule.online): those announced after the start are
        # in no route until their announcement; ``dispatcher`` "plan" inserts them (and re-times by the
        # speed assignment), "rule" is the rule-based baseline (nearest vessel, fixed cruise speed)
        self.dispatcher = dispatcher
        self.announced_s = np.zeros(instance.n_requests) if announced_s is None else np.asarray(announced_s, float)
        self.pending = sorted((r for r in range(instance.n_requests) if self.announced_s[r] > instance.start_time_s + 1e-9),
                              key=lambda r: (self.announced_s[r], r))
        self.online = bool(self.pending)
        self._online: set[int] = set()  # requests dispatched during the run (relocation may move them)
        self._last_replan_s = float(instance.start_time_s)
        self.baseline_speed_mps = float(baseline_speed_mps or instance.speed_range_mps[1])
        #: where each vessel lies while it waits to leave (its start berth, then where it finished)
        self._start_berth = np.asarray(instance.start_berth, int).copy()
        #: (t, request ids, vessel ids whose route changed, routing ms) of each dispatch of announced requests
        self.dispatches: list[tuple[float, list[str], list[str], float]] = []
        self.snapshot_times = sorted(snapshot_times)
        self.schedules: list[tuple[float, object]] = []
        self.speed_times_ms: list[float] = []
        self.recoveries = 0
        #: every real-time schedule is checked by the independent validator (ch. 7.3 rules)
        self.validate = True
        self.rt_validated = 0
        self.rt_violations: list[tuple[float, list[str]]] = []
        self.current = initial.schedule
        # The real-time problem (7.34)-(7.42) reflects the lower level (ch. 7.4): its legs take
        # d / u + the lane's time loss of the leg follower's reference profile, whatever travel
        # model the initial schedule used; ``rt_instance`` is the instance its schedules
        # are made for (and validated against).
        # (the open loop never re-schedules: no profiles, no real-time instance)
        self.profiles = {} if mode == "open" else (
            # the leg followers differ: the fleet MPC one has its profile settings, LOS has none
            profiles if profiles is not None else lane_profiles(scenario, instance, getattr(inner, "lane_settings", None)))
        self.rt_instance = instance if mode == "open" or instance.lane_loss_s is not None else instance.with_lane_loss(
            lane_time_loss(instance, self.profiles))
        # punctuality margin ([fleet] arrival_margin_s): the real-time problem plans every
        # service to end that long before its due time, so that re-timing keeps the slack the
        # leg follower's own margin needs instead of spending it on energy (with the margin in
        # the follower only, 10-20 s gave 16.67 % closed against 0 % open loop on ch7_itt)
        margin = float(scenario.fleet.arrival_margin_s)
        if mode == "closed" and margin > 0.0:
            self.rt_instance = replace(self.rt_instance, due_s=self.rt_instance.due_s - margin)
        self._speed_of = self._speeds_by_node(initial.schedule)
        self._arrival_of = self._arrivals_by_node(initial.schedule)
        #: the berth approach protocol (None: the thesis's executor, vessels wait at the berth point)
        self.zones = zones
        self.start_holds = dict(start_holds or {})
        # t_enter of a zone at full cruise on the lanes (the schedule's T = t_exit + t_enter); without
        # lane profiles (the LOS follower) half the berth interval
        lanes = profiles if profiles is not None else self.profiles
        self.zone_enter_s = float(instance.berth_interval_s) / 2.0
        if zones and lanes:
            from waterborne.guidance.berth_zones import zone_crossing_times

            self.zone_enter_s = zone_crossing_times(lanes.values(), next(iter(zones.values())).radius_m)[1]
        self.no_plan_steps = 0
        #: real-time problems solved only after relaxing (schedule.speed_assignment.assign_speeds):
        #: the relaxations used -> how many steps
        self.relaxations: dict[tuple[str, ...], int] = {}
        #: real-time problems left that skip the search over every berth order (FREE_ORDER_RETRY_CALLS)
        self._free_order_skip = 0

    # ---------------------------------------------------------------- set-up
    def _speeds_by_node(self, schedule) -> dict[int, float]:
        return {v.node: v.speed_in_mps for vs in schedule.vessels for v in vs.visits[1:] if v.speed_in_mps}

    def _arrivals_by_node(self, schedule) -> dict[int, float]:
        return {v.node: v.arrival_s for vs in schedule.vessels for v in vs.visits[1:]}

    def reset(self, scenario, vessel_ids: list[str]) -> None:
        inst = self.inst
        self.missions: dict[str, Mission] = {}
        for k, vid in enumerate(inst.vessel_ids):
            vs = self.initial.schedule.vessels[k]
            m = Mission(vessel=vid, index=k, nodes=list(vs.route), berth=inst.berths[int(inst.start_berth[k])])
            m.start_departure_s = vs.visits[0].departure_s
            m.records = {n: NodeRecord(n) for n in m.nodes}
            if not m.nodes:
                m.phase = FINISHED
            self.missions[vid] = m
        vt = self.scn.vessel_type
        # with the berth zones and a follower on the lanes' reference profiles (whose zone crossing
        # times the schedule's T counts) the zone keeps a leaving and an arriving hull apart, not T
        # (BerthService); the LOS baseline keeps the thesis's T as well
        by_zone = self.zones is not None and getattr(self.inner, "lane_settings", None) is not None
        self.berths = BerthService(inst, self.missions, vt.params.m, vt.container_mass_kg,
                                   berth_interval_s=0.0 if by_zone else None)
        self.inner.reset(scenario, vessel_ids)
        self.traffic = None if self.zones is None else BerthTraffic(self.zones)
        for vid, m in self.missions.items():
            if self.traffic is not None and vid in self.start_holds:
                m.hold_key = self.start_holds[vid]
                m.hold_xy = self.traffic.claim_hold(vid, m.hold_key)
                self.inner.hold(vid, m.hold_xy, self._heading_to(m.hold_xy, self._berth_xy(m.berth)))
                continue
            if self.traffic is not None:
                self.traffic.take(vid, m.berth)
            self.inner.hold(vid, self._berth_xy(m.berth), self._next_heading(m))
        self._inner_done: dict[str, bool] = {}
        self._last_states: dict[str, np.ndarray] = {}

    @property
    def berth_log(self) -> list[tuple[str, str, float, float]]:
        """(berth, vessel, start, end) of every stay (:class:`~waterborne.sim.berth_service.BerthService`)."""
        return self.berths.berth_log

    def _next_heading(self, m: Mission) -> float | None:
        """Initial heading of the vessel's next leg (None when it stays or has finished)."""
        nxt = next((n for n in m.nodes if self.inst.berths[self.inst.node_berth[n]] != m.berth), None)
        if nxt is None:
            return None
        return float(self.scn.route_between(m.berth, self.inst.berths[self.inst.node_berth[nxt]]).headings[0])

    def _berth_xy(self, berth: str) -> np.ndarray:
        return np.asarray(self.scn.berths[berth].position, dtype=float)

    @staticmethod
    def _heading_to(a, b) -> float:
        return float(math.atan2(float(b[1]) - float(a[1]), float(b[0]) - float(a[0])))

    def mass(self, t: float, vid: str) -> float:
        """The plant's hull mass with the cargo on board (7.47)."""
        return self.berths.mass(vid)

    # ---------------------------------------------------------------- executing the schedule
    def _advance(self, t: float, states: dict[str, np.ndarray], events: list[str]) -> None:
        """Leave the start berth at the planned time, register arrivals the follower reported,
        and let the berth service serve; a vessel it releases sails its next leg."""
        berths = self.berths
        depart = lambda m, when: self._start_leg(m, when, events)  # noqa: E731
        for vid, m in self.missions.items():
            if m.phase == AT_START and t + 1e-9 >= self._planned_start_departure(m):
                if berths.berth_of(m.nodes[0]) != m.berth:
                    m.phase = SAILING
                    self._start_leg(m, t, events)
                elif m.hold_xy is None:
                    berths.arrive(m, t)
                else:  # its first service is at the start berth, and it starts at a holding point
                    self._hold_for(m, m.berth, t, states[vid], events)
            if self.traffic is not None:
                self._keep_zones(t, m, states[vid], events)
            if m.phase in UNDER_WAY and self._inner_done.get(vid, False) and m.leg_route is not None:
                self._reached(t, m, events)
            berths.serve(m, t, depart, events)
        if self.traffic is not None:
            self._vacate(t, states, events)

    def _reached(self, t: float, m: Mission, events: list[str]) -> None:
        """The leg follower found the vessel at the end of its leg: a berth, or a holding point."""
        vid = m.vessel
        if m.phase == PARKING:
            m.phase, m.after_park, m.leg_route = m.after_park or FINISHED, None, None
            if m.phase == AT_BERTH:  # it gave up the berth it waits for: it holds for it now
                m.phase, m.bound_for, m.cleared, m.stage = HOLDING, m.berth, False, "to_hold"
            self.inner.hold(vid, m.hold_xy, self._heading_to(m.hold_xy, self._berth_xy(m.berth)))
            events.append(f"parked: vessel {vid} at a holding point of berth {m.berth}")
            return
        if m.stage == "to_hold":
            m.phase, m.leg_route = HOLDING, None
            self.inner.hold(vid, m.hold_xy, self._heading_to(m.hold_xy, self._berth_xy(m.bound_for)))
            events.append(f"holding: vessel {vid} for berth {m.bound_for}")
            return
        m.berth = self.berths.berth_of(m.leg_to)
        m.leg_route = None
        m.stage, m.bound_for = "lane", None
        self.berths.arrive(m, t)
        self.inner.hold(vid, self._berth_xy(m.berth), self._next_heading(m))
        events.append(f"arrival: vessel {vid} at berth {m.berth}")

    def _assign(self, vid: str, leg: Leg) -> None:
        """Give ``vid`` a new leg. The follower's "done" of this step (``_inner_done``) was about the leg
        or the hold before, and is dropped, so that :meth:`_advance` does not read it as the end of the new
        one: a vessel cleared into its zone in the step its run to a holding point ended (:meth:`_approach`)
        was otherwise taken for arrived at the berth and served there, its hull at the holding point (a
        variant of the executor on a generated 6-vessel port, seed 7: V2 "arrived" at berth 3 293 m from it)."""
        self.inner.assign_leg(vid, leg)
        done = getattr(self, "_inner_done", None)
        if done is not None:
            done[vid] = False

    # ---------------------------------------------------------------- berth approach protocol
    def _request_distance(self, u: float) -> float:
        """Distance to go at which a vessel at surge ``u`` asks for its berth's zone
        (:func:`~waterborne.guidance.berth_zones.request_distance`; the schedule's T counts the time
        from there to the zone, :func:`~waterborne.schedule.travel_times.zone_interval`)."""
        from waterborne.guidance.berth_zones import request_distance

        zone = next(iter(self.zones.values()))
        return request_distance(zone.radius_m, u, float(getattr(self.inner, "brake_mps2", 0.2)))

    def _braking_distance(self, u: float) -> float:
        """u² / (2 a_b): the distance a hull at surge ``u`` needs to stop at the follower's braking
        rate a_b."""
        return u * u / (2.0 * float(getattr(self.inner, "brake_mps2", 0.2)))

    def _must_ask(self, m: Mission, x: np.ndarray) -> bool:
        """Whether a vessel on its lane asks for its berth's zone now: when its distance to go along
        the leg falls below the request distance (:meth:`_request_distance`), or its straight
        distance to the berth point below the zone radius plus its braking distance plus 30 m,
        the last point from which it can still stop short of the circle (a lane that ran past its
        berth before it turned in brought a hull inside the zone, 92 m from the one moored there,
        while the distance along the lane was still above the request distance)."""
        u = max(float(x[U]), 0.0)
        s, _, _ = m.leg_route.project((x[X], x[Y]))
        if m.leg_route.length - s <= self._request_distance(u):
            return True
        zone = self.zones[m.bound_for]
        return zone.distance(x[:2]) <= zone.radius_m + self._braking_distance(u) + 30.0

    def _keep_zones(self, t: float, m: Mission, x: np.ndarray, events: list[str]) -> None:
        """One step of the protocol for one vessel: release zones it has left, ask for the zone of
        the berth it sails for, turn off to a holding point or come in from one."""
        vid, tr = m.vessel, self.traffic
        tr.release_left_holds(vid, x[:2], self.scn.fleet.safety_distance_m)
        if (m.phase == PARKING or (m.phase == SAILING and m.stage == "to_hold")) and m.hold_xy is not None \
                and float(np.hypot(*(np.asarray(x[:2], float) - m.hold_xy))) < HOLD_CAPTURE_M and float(x[U]) < 1.5:
            # close to its holding point and slow: the station keeper (never astern) takes it the
            # rest of the way (the tracking MPC's last turn at walking pace dipped the surge below 0)
            self._reached(t, m, events)
        if m.phase == SAILING and m.cleared and m.stage in ("lane", "approach", "berthing"):
            self._berth_capture(t, m, x, events)
        keep = {m.berth} if m.phase in (AT_BERTH, AT_START, FINISHED, HOLDING) and m.hold_xy is None else set()
        if m.bound_for is not None and m.cleared:
            keep.add(m.bound_for)
        for b in tr.release_left(vid, x, keep):
            events.append(f"zone clear: vessel {vid} left berth {b}'s zone")
        if m.phase == HOLDING:
            if tr.enter(vid, m.bound_for):
                self._approach(t, m, x, events)
            elif m.hold_key is None:
                self._resume_hold(t, m, x, events)
            return
        if m.phase != SAILING or m.bound_for is None or m.cleared:
            return
        if m.stage == "to_hold":
            if tr.enter(vid, m.bound_for):
                self._approach(t, m, x, events)
            else:
                self._unblock(t, m, x, events)
            return
        if not self._must_ask(m, x):
            return
        if tr.enter(vid, m.bound_for):
            m.cleared = True
            return
        self._hold_for(m, m.bound_for, t, x, events)

    def _hold_for(self, m: Mission, berth: str, t: float, x: np.ndarray, events: list[str]) -> None:
        """Turn off to a holding point of ``berth`` (its zone is held by another vessel)."""
        from waterborne.port import Route

        m.bound_for, m.cleared = berth, False
        if m.nodes:
            rec = m.records[m.nodes[0]]
            rec.hold_s = t if rec.hold_s is None else rec.hold_s
        if m.hold_xy is None or m.hold_key is None or m.hold_key[0] != berth:
            got = self.traffic.reserve_hold(m.vessel, berth, x[:2], self._others(m.vessel), self.scn.fleet.safety_distance_m)
            if got is not None:
                m.hold_key, m.hold_xy = got
        if m.hold_xy is None or float(np.hypot(*(np.asarray(x[:2], float) - m.hold_xy))) < 2.0 * self.scn.fleet.arrival_tolerance_m:
            m.phase, m.leg_route, m.stage = HOLDING, None, "to_hold"
            self.inner.hold(m.vessel, m.hold_xy if m.hold_xy is not None else np.asarray(x[:2], float),
                            self._heading_to(x[:2], self._berth_xy(berth)))
            events.append(f"holding: vessel {m.vessel} for berth {berth}")
            return
        route = Route(self._around_zones(x[:2], m.hold_xy, lead=(x, berth)))
        m.phase, m.stage, m.leg_route, m.leg_key = SAILING, "to_hold", route, None
        self._assign(m.vessel, Leg(route=route, departure_s=t, speed_mps=None, preferred_arrival_s=None))
        events.append(f"to hold: vessel {m.vessel} turns off for berth {berth} (zone held by {self.traffic.holder[berth]})")

    def _unblock(self, t: float, m: Mission, x: np.ndarray, events: list[str]) -> None:
        """A vessel turning off to a holding point that has stood STALL_S next to a sailing vessel (its
        way to the holding point leads past the other, the other's way past it, and the fleet MPC keeps
        the two D_s apart: neither moves) stops where it is, outside every zone, and waits there for
        its zone instead: a stationary hull, which the other's reference passes at the lane clearance
        (the follower's obstacles). On a generated 6-vessel port V3, turning off for berth 4, and V1,
        leaving berth 4, stood 110 m apart for 420 s."""
        here = np.asarray(x[:2], float)
        turning = getattr(self.inner, "turning", lambda v: False)
        near = self._near_under_way(m.vessel, here)
        clear = float(self.scn.fleet.safety_distance_m) + STAND_CLEAR_M
        if float(x[U]) >= STALL_SPEED_MPS or not near or turning(m.vessel) or any(
                z.distance(here) < max(z.radius_m, clear) for z in self.zones.values()):
            # not within D_s + STAND_CLEAR_M of a berth point either: a vessel cleared in there
            # passes it (the follower leaves out hulls within D_s of its destination), and on the
            # large port day V14 came in at 5.5 m/s past V23, standing 99 m from berth 5, at 45.9 m
            m.stall_since_s = None
            return
        if self._in_the_way(here, near):
            # standing here would block the way the other vessel has to sail: it would pass a
            # stationary hull closer than its reference clearance (a generated 6-vessel port had V6
            # stand on the lane at F4 and V4, leaving berth 4 along it, pass it at 9.5 m); the two
            # stay under way, kept apart by the fleet MPC, and the stall is looked at again later
            m.stall_since_s = None
            return
        if m.stall_since_s is None:
            m.stall_since_s = t
        if t - m.stall_since_s < STALL_S:
            return
        berth = m.bound_for
        self.traffic.free_hold(m.vessel)
        m.hold_key, m.hold_xy, m.stall_since_s = None, here.copy(), None
        m.phase, m.leg_route = HOLDING, None
        self.inner.hold(m.vessel, here, float(x[2]))
        events.append(f"holding: vessel {m.vessel} for berth {berth} where it stands (it stood {STALL_S:.0f} s "
                      f"next to {', '.join(near)}, sailing)")

    def _near_under_way(self, vid: str, here: np.ndarray) -> list[str]:
        """The other vessels under way (not turning on the spot) within D_s + STALL_RANGE_M of ``here``."""
        reach = float(self.scn.fleet.safety_distance_m) + STALL_RANGE_M
        turning = getattr(self.inner, "turning", lambda v: False)
        return [v for v, mo in self.missions.items() if v != vid and mo.phase in UNDER_WAY and not turning(v)
                and float(np.hypot(*(np.asarray(self._last_states[v][:2], float) - here))) < reach]

    def _in_the_way(self, here: np.ndarray, vessels: list[str]) -> bool:
        """Whether a stationary hull at ``here`` would lie in the way of any of ``vessels``: the rest of
        its leg (from where it is now to the leg's end) passes within D_s + STAND_CLEAR_M of ``here``
        and closer than the vessel is now (one sailing away is not hindered)."""
        clear = float(self.scn.fleet.safety_distance_m) + STAND_CLEAR_M
        for v in vessels:
            route = self.missions[v].leg_route
            if route is None:
                continue
            xy = np.asarray(self._last_states[v][:2], float)
            s0, _, _ = route.project(tuple(xy))
            s = np.linspace(s0, route.length, max(int((route.length - s0) / 10.0), 2))
            pts = np.array([route.point_at(float(si)) for si in s])
            least = float(np.min(np.hypot(pts[:, 0] - here[0], pts[:, 1] - here[1])))
            if least < clear and least < float(np.hypot(*(xy - here))) - 5.0:
                return True
        return False

    def _resume_hold(self, t: float, m: Mission, x: np.ndarray, events: list[str]) -> None:
        """A vessel that holds where it stands (:meth:`_unblock`, or no holding point was free) sails on
        to a free holding point once it has stood STALL_S and no other vessel under way is within
        D_s + STALL_RANGE_M of it: where it stood is wherever it stalled, often on a lane. On the
        generated 12-vessel port V12 stalled next to V5 leaving berth 3, then held 35 m off the lane
        F4-F3 for 1500 s, long after V5 had gone; three hulls passed it at 17-62 m."""
        here = np.asarray(x[:2], float)
        if m.stall_since_s is None:
            m.stall_since_s = t
        if t - m.stall_since_s < STALL_S or self._near_under_way(m.vessel, here):
            return
        got = self.traffic.reserve_hold(m.vessel, m.bound_for, here, self._others(m.vessel),
                                        self.scn.fleet.safety_distance_m)
        if got is None:
            return
        from waterborne.port import Route

        m.hold_key, m.hold_xy = got
        m.stall_since_s = None
        route = Route(self._around_zones(here, m.hold_xy))
        m.phase, m.stage, m.leg_route, m.leg_key = SAILING, "to_hold", route, None
        self._assign(m.vessel, Leg(route=route, departure_s=t, speed_mps=None, preferred_arrival_s=None))
        events.append(f"to hold: vessel {m.vessel} sails on from where it stood to a holding point of berth {m.bound_for}")

    def _berth_capture(self, t: float, m: Mission, x: np.ndarray, events: list[str]) -> None:
        """The last metres to a berth when the leg follower cannot make them: a vessel cleared into its
        berth's zone that has stood BERTH_STALL_S within BERTH_CAPTURE_M of the berth point (not yet
        within the arrival tolerance) is taken in by the station keeper (never astern; stage
        "berthing"), and arrives when it is within the tolerance. On a generated 6-vessel port V1,
        come off its lane 4 → 3 from the side, crept at 0.05 m/s 15-45 m from berth 3's point for
        400 s: the tracking MPC, at the end of its path with the final speed of 0.3 m/s, found no
        way in at that heading."""
        berth = m.bound_for
        d = float(np.hypot(*(np.asarray(x[:2], float) - self._berth_xy(berth))))
        if m.stage == "berthing":
            if d <= float(self.scn.fleet.arrival_tolerance_m):
                m.stall_since_s = None
                self._reached(t, m, events)
            return
        if d >= BERTH_CAPTURE_M or float(x[U]) >= STALL_SPEED_MPS or m.leg_route is None:
            m.stall_since_s = None
            return
        m.stall_since_s = t if m.stall_since_s is None else m.stall_since_s
        if t - m.stall_since_s < BERTH_STALL_S:
            return
        m.stage, m.leg_route, m.stall_since_s = "berthing", None, None
        # facing the berth point: the keeper never goes astern, and V9 (12-vessel port) that had
        # crept past berth 3 stood 10.7 m beyond it for 170 s with the point behind it
        self.inner.hold(m.vessel, self._berth_xy(berth), self._heading_to(x[:2], self._berth_xy(berth)))
        events.append(f"berthing: vessel {m.vessel} stood {BERTH_STALL_S:.0f} s {d:.0f} m from berth {berth}; "
                      f"the station keeper takes it in")

    def _approach(self, t: float, m: Mission, x: np.ndarray, events: list[str]) -> None:
        """Cleared into the zone: sail straight from where the vessel is to the berth point, as fast
        as the approach allows (not paced to the schedule: the others wait for the zone)."""
        from waterborne.port import Route

        berth = m.bound_for
        self.traffic.leave_hold(m.vessel)
        m.hold_key = m.hold_xy = m.stall_since_s = None
        m.cleared, m.stage, m.phase = True, "approach", SAILING
        route = Route(self._around_zones(x[:2], self._berth_xy(berth), skip=berth, lead=(x, berth)))
        m.leg_route, m.leg_key, m.leg_s = route, None, 0.0
        if m.leg_to is None or self.berths.berth_of(m.leg_to) != berth:
            m.leg_to = m.nodes[0]
        # in as soon as it can: the zone is its own now, and the others wait for it
        self._assign(m.vessel, Leg(route=route, departure_s=t, speed_mps=None, preferred_arrival_s=None))
        events.append(f"approach: vessel {m.vessel} cleared into berth {berth}'s zone")

    def _berths_taken(self) -> dict[str, np.ndarray]:
        """Vessel -> berth point, for every vessel cleared into a zone and sailing in to moor there
        (the leg follower's others keep clear of the point before the hull is there)."""
        return {v: self._berth_xy(m.bound_for) for v, m in self.missions.items()
                if m.phase == SAILING and m.cleared and m.bound_for is not None and m.stage != "to_hold"}

    def _others(self, vid: str) -> list[np.ndarray]:
        """Where the other vessels are (their last measured positions)."""
        return [np.asarray(x[:2], float) for v, x in self._last_states.items() if v != vid]

    def _lead_in(self, x: np.ndarray, berth: str) -> list[np.ndarray]:
        """A straight run ahead along the heading of a hull under way before a new leg turns off:
        1.5 x its braking distance plus 20 m, kept 1.3 zone radii short of ``berth`` (a leg that
        turned at once from 4 m/s swung the sway past its limit, and from low speed the surge
        below 0); nothing for a hull at (near) rest."""
        u = float(x[U])
        if u < 0.5:
            return []
        here = np.asarray(x[:2], float)
        head = np.array([math.cos(float(x[2])), math.sin(float(x[2]))])
        zone = self.zones[berth]
        length = 1.5 * self._braking_distance(u) + 20.0
        # shorten so that the end stays 1.3 R_z from the berth point (ray-circle intersection)
        rel = here - zone.position
        r = 1.3 * zone.radius_m
        bq, cq = float(rel @ head), float(rel @ rel) - r * r
        disc = bq * bq - cq
        if disc > 0.0:
            t_in = -bq - math.sqrt(disc)
            if t_in > 0.0:
                length = min(length, t_in)
        return [here + max(length, 0.0) * head] if length > 5.0 else []

    def _around_zones(self, a, b, skip: str | None = None, lead: tuple | None = None) -> np.ndarray:
        """Waypoints from ``a`` to ``b`` (off the lanes: to and from holding points) that go round
        every berth zone the straight line would cut, except ``skip`` (the berth it leaves or is
        cleared into): on the shorter side, on a circle of 1.5 x the zone radius, in steps of at
        most 30°, so that a vessel on its way to a holding point does not cross a zone that
        another vessel holds. ``lead`` = (state, berth): start with :meth:`_lead_in`."""
        a, b = np.asarray(a, float).reshape(2), np.asarray(b, float).reshape(2)
        pts = [a] + (self._lead_in(*lead) if lead is not None else [])
        for bid, z in sorted(self.zones.items(), key=lambda kv: float(np.hypot(*(kv[1].position - a)))):
            if bid == skip or z.inside(a) or z.inside(b):
                continue
            p, r = z.position, 1.5 * z.radius_m
            d = b - pts[-1]
            seg = float(np.hypot(*d))
            if seg < 1e-9:
                continue
            u = np.clip(float((p - pts[-1]) @ d) / seg**2, 0.0, 1.0)
            if float(np.hypot(*(pts[-1] + u * d - p))) >= z.radius_m:
                continue
            a0 = math.atan2(pts[-1][1] - p[1], pts[-1][0] - p[0])
            a1 = math.atan2(b[1] - p[1], b[0] - p[0])
            turn = (a1 - a0 + math.pi) % (2 * math.pi) - math.pi  # the shorter way round
            n = max(int(math.ceil(abs(turn) / math.radians(30.0))), 1)
            for k in range(1, n):
                ang = a0 + turn * k / n
                pts.append(p + r * np.array([math.cos(ang), math.sin(ang)]))
        pts.append(b)
        out = [pts[0]]
        for q in pts[1:]:
            if float(np.hypot(*(q - out[-1]))) > 1.0:
                out.append(q)
        if len(out) == 1:
            out.append(b + np.array([1.0, 0.0]))
        return np.array(out)

    def _vacate(self, t: float, states: dict[str, np.ndarray], events: list[str]) -> None:
        """A stationary holder with no service there now (finished, or before a later first
        departure) that another vessel waits for moves off to a holding point of its berth."""
        from waterborne.port import Route

        self._soon_wanted(t, states)
        for berth, waiting in list(self.traffic.wanted.items()):
            vid = self.traffic.holder.get(berth)
            m = self.missions.get(vid) if vid is not None else None
            if m is None or m.hold_xy is not None or m.berth != berth or not self._yields(t, m, berth, waiting):
                continue
            got = self.traffic.reserve_hold(vid, berth, states[vid][:2], self._others(vid), self.scn.fleet.safety_distance_m)
            if got is None:
                continue
            m.hold_key, m.hold_xy = got
            self.berths.give_up(m, t)
            route = Route(self._around_zones(states[vid][:2], m.hold_xy, skip=berth))
            m.after_park, m.phase, m.leg_route, m.leg_key = m.phase, PARKING, route, None
            self._assign(vid, Leg(route=route, departure_s=t, speed_mps=None, preferred_arrival_s=None))
            events.append(f"parking: vessel {vid} frees berth {berth}'s zone for {waiting}")
        self.traffic.wanted.clear()

    def _soon_wanted(self, t: float, states: dict[str, np.ndarray]) -> None:
        """Add to the asked-for zones those a vessel on its lane will ask for within the time a
        stationary hull needs to park off a zone from rest (turn on the spot, then sail to a holding
        point: 87-110 s on the busy port; taken as T + 20 s), so that a holder that yields
        (:meth:`_yields`) is out of the zone when the other one asks, not just setting off."""
        lead = float(self.inst.berth_interval_s) + 20.0
        margin = float(getattr(self.inner, "arrival_margin_s", 0.0) or 0.0)
        for berth, h in self.traffic.holder.items():
            # a hull with nothing left to do (finished, or never used) parks as soon as any other
            # vessel still has a service at its berth: the schedules no longer see it there
            mh = self.missions.get(h) if h is not None else None
            if mh is not None and mh.phase == FINISHED and mh.hold_xy is None and mh.berth == berth:
                other = next((v for v, m in self.missions.items() if v != h and any(
                    self.berths.berth_of(n) == berth for n in m.nodes)), None)
                if other is not None:
                    self.traffic.wanted.setdefault(berth, other)
        for vid, m in self.missions.items():
            if m.phase == SAILING and m.stage == "lane" and m.bound_for is not None and not m.cleared and m.leg_route is not None:
                x = states[vid]
                s, _, _ = m.leg_route.project((x[X], x[Y]))
                u = max(float(x[U]), 0.5)
                if (m.leg_route.length - s - self._request_distance(u)) / u <= lead:
                    self.traffic.wanted.setdefault(m.bound_for, vid)
            elif m.phase in (AT_BERTH, AT_START) and m.hold_xy is None and m.nodes:
                # moored before a leg to another berth: it asks about t_enter + (d_ask - R_z) / u
                # before its planned arrival (less the follower's margin); a short leg asks at once
                nxt = next((n for n in m.nodes if self.berths.berth_of(n) != m.berth), None)
                arr = None if nxt is None else self._arrival_of.get(nxt)
                if arr is None:
                    continue
                u = max(float(self._speed_of.get(nxt) or self.inst.speed_range_mps[0]), 0.5)
                dest = self.berths.berth_of(nxt)
                ask = arr - margin - self.zone_enter_s - max(self._request_distance(u) - self.zones[dest].radius_m, 0.0) / u
                if ask - t <= lead:
                    self.traffic.wanted.setdefault(dest, vid)

    def _yields(self, t: float, m: Mission, berth: str, waiting: str) -> bool:
        """Whether the stationary holder ``m`` of ``berth``'s zone gives it up for ``waiting``: when
        it has finished, waits to leave for another berth, or waits for a service here that the
        current schedule puts after the other vessel's, or that cannot start (request not released)
        before the other vessel could be served and gone (its service plus two berth intervals);
        never while it is being served."""
        if m.phase == FINISHED:
            return True
        here = bool(m.nodes) and self.berths.berth_of(m.nodes[0]) == berth
        if m.phase == AT_START and not here:
            return True
        if m.phase not in (AT_START, AT_BERTH) or m.service_start_s is not None:
            return False
        other = self.missions[waiting]
        node = next((n for n in other.nodes if self.berths.berth_of(n) == berth), None)
        mine, theirs = self._arrival_of.get(m.nodes[0]), None if node is None else self._arrival_of.get(node)
        if mine is not None and theirs is not None and theirs < mine - 1e-6:
            return True  # the schedule serves the other one here first
        need = (float(self.inst.node_service[node]) if node is not None else 0.0) + 2.0 * self.inst.berth_interval_s
        start = max(t, float(self.inst.node_release[m.nodes[0]]))
        if m.phase == AT_START:
            start = max(start, self._planned_start_departure(m))
        return start - t > need

    def _planned_start_departure(self, m: Mission) -> float:
        if self.mode == "open":
            return m.start_departure_s
        vs = self.current.vessels[m.index]
        return vs.visits[0].departure_s if vs.visits else m.start_departure_s

    def _start_leg(self, m: Mission, t: float, events: list[str]) -> None:
        inst = self.inst
        to_node = m.nodes[0]
        dest = inst.berths[inst.node_berth[to_node]]
        route = self.scn.route_between(m.berth, dest)
        m.leg_key = (inst.berths.index(m.berth), int(inst.node_berth[to_node]))
        if m.hold_xy is not None:
            # leaving from a holding point: join the lane at its first waypoint outside every zone
            # but the destination's, round every zone between (the lane's second waypoint lay
            # inside the zone of berth 3, and the run from its holding point to it passed the hull
            # moored there at 49 m on the busy port)
            from waterborne.port import Route

            wps = route.waypoints
            k = next((i for i in range(1, len(wps) - 1)
                      if not any(z.inside(wps[i]) for b, z in self.zones.items() if b != dest)), len(wps) - 1)
            route = Route(np.vstack([self._around_zones(m.hold_xy, wps[k]), wps[k + 1:]]))
            m.leg_key = None
            self.traffic.leave_hold(m.vessel)
            m.hold_key = m.hold_xy = None
        m.leg_route, m.leg_to, m.leg_s = route, to_node, 0.0
        m.stage, m.bound_for, m.cleared = "lane", dest, False
        speed = self._speed_of.get(to_node)
        self._assign(m.vessel, Leg(route=route, departure_s=t, speed_mps=speed,
                                            preferred_arrival_s=self._arrival_of.get(to_node)))
        events.append(f"departure: vessel {m.vessel} {m.berth} -> {dest} at {speed or 0:.2f} m/s")

    # ---------------------------------------------------------------- real-time speed assignment
    def _vessel_states(self, t: float, states: dict[str, np.ndarray]):
        """Every vessel's route (its nodes to go) and state for the real-time problem, in vessel order."""
        pairs = [self._vessel_state(t, self.missions[vid], states) for vid in self.inst.vessel_ids]
        return [r for r, _ in pairs], [st for _, st in pairs]

    def _vessel_state(self, t: float, m: Mission, states: dict[str, np.ndarray]):
        """(route, state) of one vessel: None from its start, under way (a holding vessel, and one
        that gave up its berth for a while, count as sailing to its next berth), or at its berth."""
        from waterborne.schedule.speed_assignment import VesselState

        if m.phase == FINISHED or not m.nodes:
            return [], VesselState(time_s=t)
        if m.phase == AT_START or (m.phase == PARKING and m.after_park == AT_START):
            return list(m.nodes), None
        if m.phase in (SAILING, HOLDING) or self._gave_up(m):
            x = states[m.vessel]
            rem = self._distance_to_go(m, x)
            zb, ze = self._zone_left(m, x)
            return list(m.nodes), VesselState(time_s=t, remaining_distance_m=rem, remaining_loss_s=self._loss_ahead(m, x, rem),
                                              load_teu=m.load_teu, zone_berth=zb, zone_exit_m=ze)
        elapsed = 0.0 if m.service_start_s is None else t - m.service_start_s
        # elapsed 0 (service starting now) reads as "waiting", service start >= now: the same
        return list(m.nodes), VesselState(time_s=t, at_berth=True, arrival_s=m.arrived_s, service_elapsed_s=elapsed,
                                          load_teu=m.load_teu)

    @staticmethod
    def _gave_up(m: Mission) -> bool:
        """Whether ``m`` has given up its berth for a while and is on its way to a holding point,
        to come back for its next service there (:meth:`_vacate`): to the real-time problem it is
        sailing to that berth, by way of the holding point, not at the berth. (Taken for at the berth,
        it was there at the same time as the vessel it had made way for, once that one was in: a
        problem with no solution, whose fallback plan failed the validator; the large port day had
        27 such steps at 5,275-5,384 s.)"""
        return m.phase == PARKING and m.after_park == AT_BERTH

    def _zone_left(self, m: Mission, x: np.ndarray) -> tuple[int | None, float]:
        """(berth index, metres to go) of the zone a sailing vessel still holds after leaving its
        berth, r_z minus its distance from the berth point; (None, 0) when it holds none but the
        zone it is bound for."""
        for b in (self.traffic.held_by(m.vessel) if self.traffic is not None else ()):
            if b != m.bound_for:
                zone = self.zones[b]
                return self.inst.berths.index(b), max(zone.radius_m - zone.distance(x[:2]), 0.0)
        return None, 0.0

    def _distance_to_go(self, m: Mission, x: np.ndarray) -> float:
        """Distance to the berth of the vessel's next node: along its leg; via its holding point
        when it has turned off to one; straight in from a holding point."""
        if m.phase == HOLDING or m.leg_route is None:
            return float(np.hypot(*(np.asarray(x[:2], float) - self._berth_xy(m.bound_for or m.berth))))
        s, _, _ = m.leg_route.project((x[X], x[Y]))
        rem = max(m.leg_route.length - s, 0.0)
        if m.stage == "to_hold" or self._gave_up(m):
            rem += float(np.hypot(*(m.hold_xy - self._berth_xy(m.bound_for or m.berth))))
        return rem

    def _loss_ahead(self, m: Mission, x: np.ndarray, remaining_m: float) -> float:
        """The lane time loss still ahead of a sailing vessel: its profile's time to go at the
        top speed u_hi minus remaining / u_hi (0 in the thesis's model). Off the lanes (to and
        from a holding point) the loss of a straight run from rest to rest."""
        prof = self.profiles.get(m.leg_key)
        if prof is None:
            if self._gave_up(m):  # to the holding point, then back in from rest
                back = float(np.hypot(*(m.hold_xy - self._berth_xy(m.berth))))
                return self._straight_loss(remaining_m - back, float(x[U])) + self._straight_loss(back, 0.0)
            if m.phase == HOLDING or m.stage in ("to_hold", "approach"):
                return self._straight_loss(remaining_m, 0.0 if m.phase == HOLDING else float(x[U]))
            return 0.0
        u_hi = float(self.inst.speed_range_mps[1])
        reach = max(float(x[U]), 1.0) * self.scn.sampling_time_s * 3.0 + 30.0
        m.leg_s = max(prof.path.project(np.asarray(x[:2], float), m.leg_s - 5.0, m.leg_s + reach), m.leg_s - 5.0)
        return max(0.0, prof.time_to_go(m.leg_s, max(float(x[U]), 0.0), u_hi) - remaining_m / u_hi)

    def _straight_loss(self, d: float, u0: float) -> float:
        """Time loss of a straight run of ``d`` metres from speed ``u0`` to rest against d / u_hi:
        the ramps of the lane profile (accelerate at a_a, brake at a_b)."""
        ls = getattr(self.inner, "lane_settings", None)
        if ls is None or d <= 0.0:
            return 0.0
        u_hi = float(self.inst.speed_range_mps[1])
        a_a, a_b = ls.accel_mps2, ls.brake_mps2
        # time on a trapezoid (or triangle) profile u0 -> v -> 0 minus d / u_hi
        v = min(u_hi, math.sqrt(max((2.0 * a_a * a_b * d + a_b * u0 * u0) / (a_a + a_b), u0 * u0)))
        up, down = max(v - u0, 0.0) / a_a, v / a_b
        cruise = max(d - (v * v - u0 * u0) / (2.0 * a_a) - v * v / (2.0 * a_b), 0.0) / max(v, 1e-6)
        return max(0.0, up + down + cruise - d / u_hi)

    def _reassign(self, t: float, states: dict[str, np.ndarray], events: list[str]) -> None:
        routes, vstates = self._vessel_states(t, states)
        if not any(routes):
            return
        inst_now = self._instance_now(t)
        c0 = time.perf_counter()
        try:
            res = self._assign_speeds(inst_now, routes, vstates)
        except Exception as exc:  # a solver crash must not stop the run (recovery rule)
            res = None
            events.append(f"recovery: speed assignment failed at t={t:.0f}s ({exc}); previous speeds kept")
            self.recoveries += 1
        self.speed_times_ms.append((time.perf_counter() - c0) * 1e3)
        if res is None:
            self.no_plan_steps += 1
            return
        if not res.ok:
            events.append(f"recovery: speed assignment {res.status} at t={t:.0f}s; previous speeds kept")
            self.recoveries += 1
            self.no_plan_steps += 1
            return
        self.current = res.schedule
        relaxed = tuple(getattr(res, "relaxed", ()) or ())
        if relaxed:
            self.relaxations[relaxed] = self.relaxations.get(relaxed, 0) + 1
            events.append(f"real-time problem relaxed at t={t:.0f}s: {', '.join(relaxed)}")
        if self.validate:
            from waterborne.schedule import validate_schedule

            need = {n for r in routes for n in r}
            # a plan made with the windows relaxed (a vessel already too late) is checked against
            # those relaxed rules: it keeps every other rule
            inst_check = inst_now.with_settings(max_wait_s=math.inf, max_delay_s=math.inf) if "windows" in relaxed else inst_now
            viol = validate_schedule(inst_check, res.schedule, states=vstates, nodes=need)
            self.rt_validated += 1
            if viol:
                self.rt_violations.append((t, viol))
                self.no_plan_steps += 1
                events.append(f"real-time schedule at t={t:.0f}s fails the validator: {viol[0]}")
        self._speed_of.update(self._speeds_by_node(res.schedule))
        self._arrival_of.update(self._arrivals_by_node(res.schedule))
        u_hi = float(self.inst.speed_range_mps[1])
        for vid, m in self.missions.items():
            if m.phase == SAILING and m.stage == "lane" and m.leg_to in self._speed_of:
                arrival = self._arrival_of.get(m.leg_to)
                if self._speed_of[m.leg_to] >= u_hi * (1.0 - 1e-6):
                    arrival = t  # the schedule's fastest is not fast enough: as fast as the vessel can
                self.inner.set_reference(vid, self._speed_of[m.leg_to], arrival)
        if self.snapshot_times and t + 1e-9 >= self.snapshot_times[0]:
            self.snapshot_times.pop(0)
            self.schedules.append((t, res.schedule))

    def _assign_speeds(self, inst_now, routes, vstates):
        """The real-time speed assignment (7.34)-(7.42) of ``routes`` from ``vstates``, berth orders
        far apart in the current plan fixed to it (``[scheduling] realtime_order_window_s``), with
        a deterministic node limit (REALTIME_NODE_LIMIT) and the search over every order skipped
        while it keeps failing (FREE_ORDER_RETRY_CALLS)."""
        from waterborne.schedule.speed_assignment import assign_speeds, order_hint

        window = self.scn.scheduling.realtime_order_window_s
        hint = None if window is None else order_hint(self.current)
        res = assign_speeds(inst_now, routes, vstates, order_hint=hint, order_window_s=window,
                            node_limit=REALTIME_NODE_LIMIT, free_orders=self._free_order_skip == 0)
        relaxed = tuple(getattr(res, "relaxed", ()) or ())
        if "order_hint" in relaxed and "windows" in relaxed:  # every order tried, none kept the windows
            self._free_order_skip = FREE_ORDER_RETRY_CALLS - 1
        elif "order_hint_skipped" in relaxed:
            self._free_order_skip -= 1
        else:  # the hinted orders (or some order) kept the windows again
            self._free_order_skip = 0
        return res

    def _instance_now(self, t: float):
        """The real-time problem's instance at ``t``: planning from now, vessels waiting to leave
        where they lie (a vessel given new work after it finished starts from its last berth)."""
        return self.rt_instance.with_settings(start_time_s=max(t, self.inst.start_time_s), start_berth=self._start_berth.copy())

    # ---------------------------------------------------------------- online requests (issue 14)
    def _anchors(self, t: float) -> list:
        """Per vessel the :class:`~waterborne.schedule.online.Anchor` after which its route may change:
        the node it sails to, holds for or is served at is fixed; a vessel waiting to leave or done
        has nothing fixed and starts from where it lies."""
        from waterborne.schedule.online import Anchor

        inst = self.inst
        visit = {v.node: v for vs in self.current.vessels for v in vs.visits[1:]}
        out = []
        for k, vid in enumerate(inst.vessel_ids):
            m = self.missions[vid]
            waiting = m.phase in (AT_START, FINISHED) or (m.phase == PARKING and m.after_park in (AT_START, FINISHED))
            if waiting or not m.nodes:
                out.append(Anchor(int(self._start_berth[k]) if m.phase != FINISHED else inst.berths.index(m.berth), t, m.load_teu, 0))
                continue
            node = m.nodes[0]
            srv = float(inst.node_service[node])
            if m.service_start_s is not None:
                ready = m.service_start_s + srv
            elif node in visit:
                ready = float(visit[node].departure_s)
            else:
                ready = max(float(self._arrival_of.get(node, t)), float(inst.node_release[node])) + srv
            out.append(Anchor(int(inst.node_berth[node]), max(ready, t), m.load_teu + float(inst.node_load[node]), 1))
        return out

    def _dispatch(self, t: float, states: dict[str, np.ndarray], events: list[str]) -> None:
        """Requests announced by ``t`` join the routes (:mod:`waterborne.schedule.online`); a vessel
        that had finished is given work again; the new plan's speeds and times become the references."""
        from waterborne.schedule.online import fixed_speed_schedule, insert_requests, nearest_vessel_routes

        new = [r for r in self.pending if self.announced_s[r] <= t + 1e-9]
        periodic = (self.dispatcher == "plan" and self.online and t >= self._last_replan_s + REPLAN_PERIOD_S - 1e-9)
        if not new and not periodic:
            return
        self._last_replan_s = t
        c0 = time.perf_counter()
        self.pending = [r for r in self.pending if r not in new]
        inst = self.inst
        anchors = self._anchors(t)
        routes = [list(self.missions[vid].nodes) for vid in inst.vessel_ids]
        if self.dispatcher == "rule":
            routes2 = nearest_vessel_routes(inst, routes, anchors, new, self.baseline_speed_mps)
        else:
            self._online |= set(new)
            routes2 = insert_requests(self.rt_instance, routes, anchors, new, movable=sorted(self._online))
        if not new and routes2 == routes:
            return  # the periodic re-plan kept every route
        changed = []
        for k, vid in enumerate(inst.vessel_ids):
            m = self.missions[vid]
            if routes2[k] == m.nodes:
                continue
            changed.append(vid)
            m.nodes = list(routes2[k])
            for n in m.nodes:
                m.records.setdefault(n, NodeRecord(n))
            for n in [n for n in m.records if n not in m.nodes and m.records[n].departure_s is None]:
                del m.records[n]  # moved to another vessel before it began
            if m.phase == FINISHED and m.nodes:
                m.phase = AT_START
                self._start_berth[k] = inst.berths.index(m.berth)
            elif m.phase == PARKING and m.after_park == FINISHED and m.nodes:
                m.after_park = AT_START
                self._start_berth[k] = inst.berths.index(m.berth)
            elif m.phase == AT_START and not m.nodes:
                m.phase = FINISHED  # all its work moved to other vessels before it left
            elif m.phase == PARKING and m.after_park == AT_START and not m.nodes:
                m.after_park = FINISHED
        if not new:
            events.append(f"re-plan: requests relocated at t={t:.0f}s; routes of {', '.join(changed)} changed")
        self.dispatches.append((t, [inst.request_ids[r] for r in new], changed, (time.perf_counter() - c0) * 1e3))
        if new:
            events.append(f"dispatch: request{'s' if len(new) > 1 else ''} {', '.join(inst.request_ids[r] for r in new)} "
                      f"announced by t={t:.0f}s; routes of {', '.join(changed) or 'no vessel'} changed")
        if self.dispatcher == "rule":
            plan = fixed_speed_schedule(inst, routes2, anchors, self.baseline_speed_mps)
        else:
            plan = self._plan_once(t, states, events)
        if plan is None:
            return
        self._speed_of.update(self._speeds_by_node(plan))
        self._arrival_of.update(self._arrivals_by_node(plan))
        for k, vid in enumerate(inst.vessel_ids):
            m = self.missions[vid]
            vs = plan.vessels[k]
            if (m.phase == AT_START or (m.phase == PARKING and m.after_park == AT_START)) and vs.visits:
                m.start_departure_s = max(float(vs.visits[0].departure_s), t)
        self.current = plan

    def _plan_once(self, t: float, states: dict[str, np.ndarray], events: list[str]):
        """One real-time speed assignment on the routes as they are now (the plan of a dispatch);
        None when it finds no schedule (the new nodes then sail at the top speed until the next plan).
        The berth orders of nodes already planned are hinted by the plan before the dispatch, as at
        every step; the new nodes' are free."""
        routes, vstates = self._vessel_states(t, states)
        try:
            res = self._assign_speeds(self._instance_now(t), routes, vstates)
        except Exception as exc:  # the recovery rule: log, keep going
            res = None
            events.append(f"recovery: dispatch plan failed at t={t:.0f}s ({exc})")
        if res is None or not res.ok:
            self.recoveries += 1
            events.append(f"recovery: no plan for the dispatch at t={t:.0f}s; new legs at the top speed")
            return None
        return res.schedule

    # ---------------------------------------------------------------- the step
    def observe_traffic(self, t_s: float, observations) -> None:
        """Non-cooperative traffic (issue 15): handed on to the leg follower when it takes it."""
        hook = getattr(self.inner, "observe_traffic", None)
        if hook is not None:
            hook(t_s, observations)

    def step(self, t_s: float, states: dict[str, np.ndarray]) -> ControlOutput:
        events: list[str] = []
        self._last_states = states
        if self.online:
            self._dispatch(t_s, states, events)
        self._advance(t_s, states, events)
        if self.mode == "closed" and self.dispatcher == "plan":
            self._reassign(t_s, states, events)
        if self.traffic is not None and hasattr(self.inner, "reserve_berths"):
            self.inner.reserve_berths(self._berths_taken())
        out = self.inner.step(t_s, states)
        self._inner_done = {vid: bool(out.done.get(vid)) and self.missions[vid].phase in UNDER_WAY for vid in self.missions}
        if any(self._inner_done.values()):
            # the follower found (3.7) on the state measured at t_s: the vessel arrived at t_s
            # (berths, and service if the berth is free and the request released), not a step later
            self._advance(t_s, states, events)
        out.events = events + out.events
        for vid, m in self.missions.items():
            row = out.log.setdefault(vid, {})
            row["load_teu"] = m.load_teu
            row["mass_kg"] = self.mass(t_s, vid)
            row["sailing"] = 1.0 if m.phase in UNDER_WAY else 0.0
            row["holding"] = 1.0 if m.phase == HOLDING or (m.phase in UNDER_WAY and m.stage == "to_hold") else 0.0
            row["serving"] = 1.0 if m.phase == AT_BERTH and m.service_start_s is not None else 0.0
            row["working"] = 1.0 if m.nodes else 0.0  # has work left (else idle, finished or not used yet)
            row["u_ref_mps"] = float(self._speed_of.get(m.leg_to, math.nan)) if m.phase == SAILING else 0.0
            row["on_lane"] = 1.0 if m.phase == SAILING and m.stage == "lane" else 0.0
            if m.phase in UNDER_WAY and m.leg_route is not None:
                x = states[vid]
                s_leg, e_leg, _ = m.leg_route.project((x[X], x[Y]))
                after = np.any((s_leg >= m.leg_route.cumulative[1:-1]) & (s_leg <= m.leg_route.cumulative[1:-1] + OVERSHOOT_WINDOW_M))
                row["leg_cross_track_m"] = e_leg
                row["after_waypoint"] = 1.0 if after else 0.0
        out.done = {vid: m.phase == FINISHED and not self.pending for vid, m in self.missions.items()}
        return out

    def progress_info(self, t_s: float) -> dict:
        """For the progress bar (:func:`waterborne.sim.harness.simulate`): requests delivered so far
        (delivery service ended), of how many, and the non-performance so far: the TEU delivered
        late or already past their due time undelivered, over all TEU (ch. 7.5.2); it only grows and
        ends at the run's non-performance rate."""
        inst = self.inst
        ended = {n: r.departure_s for m in self.missions.values() for n, r in m.records.items() if r.departure_s is not None}
        done, late = 0, 0.0
        for r in range(inst.n_requests):
            end, due = ended.get(inst.delivery(r)), float(inst.due_s[r])
            done += end is not None
            if (end is not None and end > due + 1e-6) or (end is None and t_s > due + 1e-6):
                late += float(inst.volume_teu[r])
        total = float(np.sum(inst.volume_teu))
        return {"t_s": float(t_s), "requests_done": done, "requests": int(inst.n_requests),
                "non_performance": late / total if total else 0.0}


def _leg_follower(scn, name: str):
    """The leg follower called ``name`` (:data:`~waterborne.control.registry.LEG_FOLLOWERS`)."""
    return check_controller(name, "ITT leg follower", leg_follower=True).build_leg_follower(scn)


def run_itt(
    scenario,
    mode: str = "closed",
    initial=None,
    controller: str = "los",
    progress: bool = False,
    duration_s: float | None = None,
    time_limit_s: float | None = None,
    instance=None,
    travel_time_model: str | None = None,
    profiles: dict | None = None,
    dispatcher: str = "plan",
) -> ITTOutcome:
    """Schedule (unless ``initial`` is given) and execute ``scenario`` in ``mode`` ('closed'/'open').

    ``instance`` is the scheduling instance ``initial`` was solved on (default:
    :func:`itt_instance` with ``travel_time_model``); ``profiles`` its lane profiles
    (default: those of the leg follower). Requests announced after the start
    (``announced_s``, issue 14) join the routes when they are announced: ``dispatcher``
    "plan" inserts them and the speed assignment re-times (``initial``: the schedule of the
    requests known at the start, :func:`~waterborne.schedule.online.solve_known`); "rule" is
    the rule-based baseline (nearest vessel, ``[scheduling] baseline_speed_mps``), run open
    loop on its own plan (``initial`` is ignored).
    """
    from waterborne.schedule import solve_milp
    from waterborne.schedule.online import announcement_times, rule_initial, solve_known
    from waterborne.sim.harness import simulate

    if instance is None:
        instance, built = itt_instance(scenario, travel_time_model)
        profiles = built if profiles is None else profiles
    inst = instance
    announced = announcement_times(inst, scenario)
    u_rule = scenario.scheduling.baseline_speed_mps or float(inst.speed_range_mps[1])
    if dispatcher == "rule":
        initial, mode = rule_initial(inst, announced, u_rule), "open"
    elif initial is None:
        initial, _ = solve_known(inst, announced, lambda i: solve_milp(i, time_limit_s=time_limit_s))
    if not initial.ok:
        raise WaterborneError(f"{scenario.name}: no initial schedule ({initial.status}: {initial.message})")
    inner = _leg_follower(scenario, controller)
    zones, starts = None, {}
    if scenario.berth_zones.enabled:
        from waterborne.guidance.berth_zones import berth_zones
        from waterborne.schedule.travel_times import lane_settings

        zones = berth_zones(scenario, getattr(inner, "lane_settings", None) or lane_settings(scenario))
        scenario, starts = start_layout(scenario, zones, _start_priority(inst, initial.schedule))
    ctrl = ITTController(scenario, inst, initial, inner, mode=mode, profiles=profiles, zones=zones, start_holds=starts,
                         announced_s=announced, dispatcher=dispatcher, baseline_speed_mps=u_rule)
    end = itt_duration(scenario, initial.schedule) if duration_s is None else float(duration_s)
    if ctrl.pending and duration_s is None:
        end = max(end, inst.horizon_s + ITT_TAIL_S)  # the requests not known yet may end as late as that
    res = simulate(scenario, ctrl, progress=progress, duration_s=end, mass_fn=ctrl.mass)
    res.controller = f"itt-{'baseline' if dispatcher == 'rule' else mode}-{controller}"
    if res.steps * float(scenario.sampling_time_s) > float(scenario.duration_s) + 1e-9:
        # (in time order: every other event of the run after meta.duration_s comes after it)
        k = next((i for i, (te, _) in enumerate(res.events) if te > float(scenario.duration_s)), len(res.events))
        res.events.insert(k, (float(scenario.duration_s), (
            f"run extended: not every request delivered at meta.duration_s = {float(scenario.duration_s):g} s; "
            f"the run goes on to at most {end:g} s (the initial schedule's last service ends at {end - ITT_TAIL_S:g} s, "
            f"+ {ITT_TAIL_S:g} s)")))
    breaches = _log_separation_breaches(res, scenario.fleet.safety_distance_m)
    return ITTOutcome(
        mode=mode, sim=res, instance=inst, initial=initial, missions=ctrl.missions, schedules=ctrl.schedules,
        berth_log=ctrl.berth_log, speed_times_ms=ctrl.speed_times_ms, recoveries=ctrl.recoveries,
        rt_validated=ctrl.rt_validated, rt_violations=ctrl.rt_violations, separation_events=breaches,
        no_plan_steps=ctrl.no_plan_steps, relaxations={"+".join(k): v for k, v in ctrl.relaxations.items()},
        dispatcher=dispatcher, announced_s=announced, dispatches=ctrl.dispatches,
    )


#: an ITT run lasts at least until the initial schedule's last service ends plus this (s): the
#: scenario's ``meta.duration_s`` is the least it runs, not a cut-off before the plan is done
ITT_TAIL_S = SIMULATION_TAIL_S


def itt_duration(scenario, schedule) -> float:
    """How long an ITT run may go on: ``meta.duration_s``, or the initial ``schedule``'s last
    service end + :data:`ITT_TAIL_S` where that is later. The run ends earlier when every vessel
    has finished. On a port over its berth capacity the plan itself ends after the file's
    duration (a generated 12-vessel port's plan is late on two-thirds of its TEU, up to
    max_delay_s = 2100 s): cutting the run at the duration left requests undelivered."""
    last = max((float(v.departure_s) for vs in schedule.vessels for v in vs.visits[1:]), default=0.0)
    return max(float(scenario.duration_s), last + ITT_TAIL_S)


def _start_priority(inst, schedule) -> dict[str, float]:
    """Who of the vessels on one start berth stays moored there (:func:`start_layout`): the one whose
    first service there is the earliest, else (none is served there first) the one that leaves last."""
    out = {}
    for vs in schedule.vessels:
        vid = inst.vessel_ids[vs.vessel]
        first_here = bool(vs.route) and int(inst.node_berth[vs.route[0]]) == int(inst.start_berth[vs.vessel])
        dep = float(vs.visits[0].departure_s) if vs.visits else 0.0
        out[vid] = 2e12 - float(vs.visits[1].arrival_s) if first_here and len(vs.visits) > 1 else dep
    return out


def _log_separation_breaches(res, safety_distance_m) -> list[dict]:
    """Each separation-breach episode of the finished run (pair-steps < D_s among hulls not both
    moored, :func:`~waterborne.sim.metrics.separation_metrics`) as one event in ``res.events`` at its
    worst step, in time order; returns the episodes with both vessels' states. Measured on the
    logged table after the run: the controller does not see them."""
    breaches = separation_metrics(res, safety_distance_m)["breach_events"]
    for ev in breaches:
        ev["event"] = breach_event_text(ev)
    res.events = sorted(res.events + [(ev["t_s"], ev["event"]) for ev in breaches], key=lambda e: e[0])
    return breaches


def itt_events(out: ITTOutcome) -> list[dict]:
    """events.json of an ITT run: {"t_s", "event"} per event in time order; a separation breach
    also carries its pair, distance, episode and both vessels' states (``kind`` "separation_breach")."""
    detail = {(ev["t_s"], ev["event"]): ev for ev in out.separation_events}
    rows = []
    for t, e in out.sim.events:
        ev = detail.get((t, e))
        rows.append({"t_s": float(t), "event": e} if ev is None else {"kind": "separation_breach", **ev})
    return rows


def request_table(out: ITTOutcome) -> list[dict]:
    """Per request: window, scheduled and actual service intervals, delay (Figures 7.10–7.11)."""
    inst = out.instance
    sched_times = {}
    for vs in out.initial.schedule.vessels:
        for v in vs.visits[1:]:
            sched_times[v.node] = (v.arrival_s, v.departure_s, inst.vessel_ids[vs.vessel])
    records = {n: (vid, r) for vid, m in out.missions.items() for n, r in m.records.items()}
    rows = []
    for r, rid in enumerate(inst.request_ids):
        p, d = inst.pickup(r), inst.delivery(r)
        vid, rp = records.get(p, (None, NodeRecord(p)))
        _, rd = records.get(d, (None, NodeRecord(d)))
        done = rd.departure_s
        rows.append({
            "request": rid,
            "vessel": vid,
            "volume_teu": float(inst.volume_teu[r]),
            "release_s": float(inst.release_s[r]),
            "due_s": float(inst.due_s[r]),
            "announced_s": 0.0 if out.announced_s is None else float(out.announced_s[r]),
            "scheduled_start_s": sched_times.get(p, (None,))[0],
            "scheduled_end_s": sched_times.get(d, (None, None))[1],
            "actual_start_s": rp.arrival_s,
            "actual_pickup_service_s": rp.berthing_s,
            "actual_end_s": done,
            "delivered": done is not None,
            "delay_s": None if done is None else max(0.0, done - float(inst.due_s[r])),
        })
    return rows


def itt_metrics(out: ITTOutcome) -> dict:
    """The closed-loop metrics: non-performance, berth intervals, capacity, separation."""
    from waterborne.sim.metrics import run_metrics

    rows = request_table(out)
    total = sum(r["volume_teu"] for r in rows)
    late = sum(r["volume_teu"] for r in rows if (not r["delivered"]) or r["delay_s"] > 1e-6)
    gaps = []
    by_berth: dict[str, list[tuple[float, float, str]]] = {}
    for b, vid, s, e in out.berth_log:
        by_berth.setdefault(b, []).append((s, e, vid))
    for b, slots in by_berth.items():
        slots.sort()
        for (s0, e0, v0), (s1, e1, v1) in zip(slots, slots[1:]):
            if v0 != v1:
                gaps.append(s1 - e0)
    base = run_metrics(out.sim)
    # cross-track errors against the leg being sailed (the scenario has no fixed tasks)
    for vid, vm in base["vessels"].items():
        track = out.sim.vessel(vid)
        e = np.abs(track.get("leg_cross_track_m", np.array([])))
        ok = np.isfinite(e)
        vm["mean_cross_track_m"] = float(e[ok].mean()) if np.any(ok) else 0.0
        vm["max_cross_track_m"] = float(e[ok].max()) if np.any(ok) else 0.0
        aw = ok & (track.get("after_waypoint", np.zeros_like(e)) > 0)
        vm["max_overshoot_m"] = float(e[aw].max()) if np.any(aw) else 0.0
        vm["lane_cross_track_m"] = lane_cross_track(track)
        vm["lane_keeping"] = lane_keeping(track, out.sim.scenario.berth_zones.width(out.sim.scenario.fleet.safety_distance_m))
    # separation only between sailing vessels (moored vessels are not in the working set (3.7))
    sail = {vid: np.asarray(out.sim.columns["sailing"], float)[np.asarray(out.sim.columns["vessel"]) == vid] for vid in out.missions}
    tracks = {vid: out.sim.vessel(vid) for vid in out.missions}
    dmin = math.inf
    ids = list(out.missions)
    for i, a in enumerate(ids):
        for b in ids[i + 1:]:
            n = min(len(sail[a]), len(sail[b]))
            both = (sail[a][:n] > 0) & (sail[b][:n] > 0)
            if np.any(both):
                d = np.hypot(tracks[a]["x_m"][:n] - tracks[b]["x_m"][:n], tracks[a]["y_m"][:n] - tracks[b]["y_m"][:n])[both]
                dmin = min(dmin, float(d.min()))
    # ... and among all hulls not both moored: a moored hull is an obstacle to a sailing one
    sep = separation_metrics(out.sim, out.sim.scenario.fleet.safety_distance_m)
    loads = np.asarray(out.sim.columns["load_teu"], float)
    base.update({
        "mode": out.mode,
        "non_performance_rate": late / total if total else 0.0,
        # what the initial schedule itself plans late (the closed loop should do no worse)
        "planned_non_performance_rate": (sum(r["volume_teu"] for r in rows if r["scheduled_end_s"] is not None
                                             and r["scheduled_end_s"] > r["due_s"] + 1e-6) / total) if total else 0.0,
        "delayed_teu": late,
        "total_teu": total,
        "requests_delivered": sum(r["delivered"] for r in rows),
        "min_berth_interval_s": min(gaps) if gaps else None,
        "max_load_teu": float(loads.max()) if loads.size else 0.0,
        "capacity_teu": float(out.instance.capacity_teu),
        "min_pairwise_distance_m": dmin if math.isfinite(dmin) else None,
        "separation_breaches": sep["separation_breaches"],
        "separation_episodes": sep["separation_episodes"],
        "least_separation": sep["least_separation"],
        "no_plan_steps": int(out.no_plan_steps),
        "realtime_relaxations": dict(out.relaxations),
        "berth_waiting": berth_waiting(out),
        "realtime_schedules": {"validated": out.rt_validated, "failing": len(out.rt_violations),
                               "first_failure": (out.rt_violations[0][1][0] if out.rt_violations else None)},
        "speed_assignment_ms": {
            "median": float(np.median(out.speed_times_ms)) if out.speed_times_ms else None,
            "p99": float(np.percentile(out.speed_times_ms, 99)) if out.speed_times_ms else None,
            "calls": len(out.speed_times_ms),
        },
        "recoveries": int(base["recoveries"]),
        "port_day": port_day_metrics(out, rows, base),
        "requests": rows,
    })
    return base


def port_day_metrics(out: ITTOutcome, rows: list[dict], base: dict) -> dict:
    """The port-day figures of issue 14: TEU delivered per simulated hour, the lateness of the late
    requests (count, median, 90th percentile, max), the fleet's time shares (sailing / serving /
    waiting: holding, at a berth before service or before leaving / idle: no work left), energy
    per TEU·km carried (Σ energy_kJ of the vessels / Σ delivered TEU × the lane length origin to
    destination), each berth's share of the run with a vessel berthed, and the online dispatches (how many, requests announced during the run, routing
    time per dispatch)."""
    inst = out.instance
    sim_h = out.sim.steps * float(out.sim.sampling_time_s) / 3600.0
    done = [r for r in rows if r["delivered"]]
    teu = sum(r["volume_teu"] for r in done)
    late = sorted(r["delay_s"] for r in done if r["delay_s"] > 1e-6)
    c = out.sim.columns
    sailing = np.asarray(c["sailing"], float)
    serving = np.asarray(c.get("serving", np.zeros_like(sailing)), float)
    working = np.asarray(c.get("working", np.ones_like(sailing)), float)
    n = max(len(sailing), 1)
    waiting = (working > 0) & (sailing == 0) & (serving == 0)
    idle = (working == 0) & (sailing == 0) & (serving == 0)
    teu_km = 0.0
    index = {rid: k for k, rid in enumerate(inst.request_ids)}
    for r in done:
        k = index[r["request"]]
        teu_km += r["volume_teu"] * float(inst.distance_m[int(inst.origin[k]), int(inst.destination[k])]) / 1e3
    energy = sum(float(v.get("energy_kJ", 0.0)) for v in base["vessels"].values())
    disp_ms = [d[3] for d in out.dispatches]
    ann = np.zeros(inst.n_requests) if out.announced_s is None else np.asarray(out.announced_s, float)
    return {
        "teu_delivered": teu,
        "teu_per_hour": teu / sim_h if sim_h > 0 else 0.0,
        "late_requests": len(late),
        "delay_s": {"median": float(np.median(late)) if late else 0.0,
                    "p90": float(np.percentile(late, 90)) if late else 0.0, "max": float(late[-1]) if late else 0.0},
        "utilisation": {"sailing": float(np.sum(sailing > 0)) / n, "serving": float(np.sum(serving > 0)) / n,
                        "waiting": float(np.sum(waiting)) / n, "idle": float(np.sum(idle)) / n},
        # per berth: the share of the run a vessel was berthed there (its stays in the berth log)
        "berth_utilisation": {b: sum(e - s for bb, _, s, e in out.berth_log if bb == b) / (sim_h * 3600.0) if sim_h > 0 else 0.0
                              for b in inst.berths},
        "energy_kJ": energy,
        "teu_km": teu_km,
        "energy_kJ_per_teu_km": energy / teu_km if teu_km > 0 else None,
        "dispatcher": out.dispatcher,
        "announced_during_run": int(np.sum(ann > float(inst.start_time_s) + 1e-9)),
        "dispatches": sum(1 for d in out.dispatches if d[1]),
        "replans": sum(1 for d in out.dispatches if not d[1]),  # periodic relocations that changed a route
        "dispatch_ms": {"median": float(np.median(disp_ms)) if disp_ms else None,
                        "max": float(np.max(disp_ms)) if disp_ms else None},
    }


def berth_waiting(out: ITTOutcome) -> dict[str, dict]:
    """Per berth: how long vessels waited for it before their service started, counted from when
    they turned off to a holding point (or reached the berth, if earlier) to the service start;
    ``stays`` the services that started there, ``waited_s`` the summed wait, ``max_wait_s`` the
    longest, ``held`` how many of them waited at a holding point."""
    inst = out.instance
    rows: dict[str, dict] = {b: {"stays": 0, "waited_s": 0.0, "max_wait_s": 0.0, "held": 0} for b in inst.berths}
    for m in out.missions.values():
        for node, rec in m.records.items():
            if rec.berthing_s is None:
                continue
            row = rows[inst.berths[inst.node_berth[node]]]
            came = min(t for t in (rec.hold_s, rec.arrival_s, rec.berthing_s) if t is not None)
            wait = max(0.0, rec.berthing_s - came)
            row["stays"] += 1
            row["waited_s"] += wait
            row["max_wait_s"] = max(row["max_wait_s"], wait)
            row["held"] += int(rec.hold_s is not None)
    return rows


def limit_violations(metrics: dict) -> int:
    """Steps with ν or τ outside the box (3.3), summed over the vessels of a metrics object."""
    return sum(int(v["constraint_violations"]) for v in metrics["vessels"].values())


def undelivered(metrics: dict) -> dict[str, list[str]]:
    """Vessel -> its requests the closed loop did not deliver (the vessel never finished)."""
    out: dict[str, list[str]] = {}
    for r in metrics.get("requests", []):
        if not r.get("delivered"):
            out.setdefault(str(r.get("vessel")), []).append(str(r.get("request")))
    return out

"""Independent schedule validator: checks every rule of ch. 7.3 on a finished schedule.

Written from the problem statement (ch. 7.2, 7.3.2), not from any model: it recomputes
loads and travel times from the visits and the instance and reports each violation as one
sentence that names the vessel, request, berth and the numbers involved.

Rules checked (thesis constraint in brackets):

1. every request is served: its pickup and its delivery are each visited exactly once,
   every vessel's first visit is its own start node and no start node appears elsewhere
   [(7.2), (7.4), (7.6)];
2. pickup and delivery of a request by the same vessel, pickup first (no transhipment)
   [(7.3), (7.8)];
3. load on board never negative and never above Q, and the stated load on arrival matches
   the load the route implies [(7.16)-(7.18)];
4. time windows: service starts no earlier than release and no earlier than arrival; the
   wait before service is at most w_max; the service (service start + s_i) ends no later
   than due + d_max (with ``hard_windows=True``: no later than due) [(7.10)-(7.12)];
5. service times: departure = service start + s_i [(7.9)]; with ``inst.waiting = "free"``
   departure >= service start + s_i (the vessel may stay at the berth after its service);
6. travel: arrival = previous departure + d_ij / u_ij (+ the lane's time loss when the
   instance carries one) with u_ij within the speed range
   (and, with ``discrete_speeds=True``, one of the speed levels); with ``waiting = "free"``
   arrival >= that (the vessel may hold before the berth); zero-length legs take
   no time, arrival = departure, in either mode [(7.9), (7.19), (7.22), (7.23)];
7. berth intervals: at each berth, the stays [arrival, departure] of different vessels
   are separated by at least T: departure_i + T <= arrival_j for the stay i that comes
   first (a used vessel's start counts as an instant at its departure) [(7.13)-(7.15)];
   where the berth zones set T (``inst.zone_exit_m`` = ell > 0) the first one's exit at its
   leaving speed u counts too, departure_i + T + e / u - e / u_max <= arrival_j with
   e = min(ell, the leg's length), and a vessel still e metres inside the zone of a berth it
   has left (its state's ``zone_berth``, ``zone_exit_m``) keeps the others' stays there at
   t + T + e / u - ell / u_max or later [(7.40') of the real-time problem].
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Iterable, Sequence

import numpy as np

from waterborne.schedule.instance import START, ITTInstance
from waterborne.schedule.result import Schedule


def _fmt(t: float) -> str:
    return f"{t:.1f} s"


@dataclass(frozen=True)
class _Check:
    """What every rule reads: the instance's node data, the options and the vessel states."""

    inst: ITTInstance
    hard_windows: bool
    discrete_speeds: bool
    tol_s: float
    states: list
    required: set[int]
    L: np.ndarray
    q: np.ndarray
    s: np.ndarray
    rel: np.ndarray
    due: np.ndarray
    levels: np.ndarray
    u_lo: float
    u_hi: float

    def who(self, node: int) -> str:
        """The node's label (vessel start, request pickup or delivery)."""
        return self.inst.node_label(node)

    def state(self, vessel: int):
        """The vessel's state (real-time schedule) or None."""
        return self.states[vessel] if vessel < len(self.states) else None


def validate_schedule(
    inst: ITTInstance,
    schedule: Schedule,
    *,
    hard_windows: bool = False,
    discrete_speeds: bool = False,
    tol_s: float = 1e-3,
    states: Sequence | None = None,
    nodes: Iterable[int] | None = None,
) -> list[str]:
    """Check ``schedule`` against every rule of the instance; return the violations.

    Returns an empty list when the schedule is valid. ``tol_s`` is the tolerance on times
    (seconds); loads are compared to within 1e-6 TEU, speeds to within 1e-6 relative.

    A real-time schedule of (7.34)-(7.42) (from :func:`~waterborne.schedule.assign_speeds`
    with vessel states) is checked with its ``states`` (one
    :class:`~waterborne.schedule.speed_assignment.VesselState` or None per fleet vessel) and
    ``nodes``, the request nodes still to be served: the first visit of a vessel with a state
    stands for where it is at ``state.time_s`` (no berth stay), its load starts at
    ``state.load_teu``, a leg under way takes remaining / u + ``remaining_loss_s``, and the
    first node of a vessel already at that berth keeps its past arrival and service start.
    Only the given nodes must be covered, and a delivery whose pickup is in the past is fine.

    One check per rule of the module docstring; the violations come in rule order, rules
    3-6 vessel by vessel (3-5 visit by visit).
    """
    u_lo, u_hi = inst.speed_range_mps
    c = _Check(
        inst, hard_windows, discrete_speeds, tol_s,
        list(states) if states is not None else [None] * inst.n_vessels,
        set(range(inst.n_vessels, inst.n_nodes)) if nodes is None else {int(i) for i in nodes},
        inst.node_berth, inst.node_load, inst.node_service, inst.node_release, inst.node_due,
        np.asarray(inst.speed_levels_mps, dtype=float), u_lo, u_hi,
    )
    out: list[str] = []
    _check_coverage(c, schedule, out)
    _check_pickup_before_delivery(c, schedule, out)
    for vs in schedule.vessels:
        if not (0 <= vs.vessel < inst.n_vessels) or not vs.visits:
            continue
        _check_vessel(c, vs, out)
    _check_berth_intervals(c, schedule, out)
    return out


def _check_coverage(c: _Check, schedule: Schedule, out: list[str]) -> None:
    """Rule 1 [(7.2), (7.4), (7.6)]: one entry per fleet vessel, each beginning at its own
    start node; no start node in the middle of a route; every required pickup and delivery
    visited exactly once, and no node served already visited again."""
    inst = c.inst
    K = inst.n_vessels
    vname = inst.vessel_ids
    if len(schedule.vessels) != K:
        out.append(f"the schedule lists {len(schedule.vessels)} vessels but the fleet has {K}")
    seen: dict[int, int] = {}
    for vs in schedule.vessels:
        if not (0 <= vs.vessel < K):
            out.append(f"vessel index {vs.vessel} is not in the fleet of {K} vessels")
            continue
        name = vname[vs.vessel]
        if not vs.visits or vs.visits[0].node != vs.vessel:
            out.append(f"vessel {name} does not begin at its own start node (start {name})")
        for pos, v in enumerate(vs.visits):
            if not (0 <= v.node < inst.n_nodes):
                out.append(f"vessel {name} visits node {v.node}, which does not exist")
                continue
            if pos > 0 and inst.node_kind(v.node) == START:
                out.append(f"vessel {name} visits {c.who(v.node)} in the middle of its route")
                continue
            if pos == 0:
                continue
            if v.node in seen:
                out.append(
                    f"{c.who(v.node)} is visited more than once (vessels {vname[seen[v.node]]} and {name})"
                )
            seen[v.node] = vs.vessel
    for r in range(inst.n_requests):
        rid = inst.request_ids[r]
        for node, what in ((inst.pickup(r), "picked up"), (inst.delivery(r), "delivered")):
            if node not in seen and node in c.required:
                out.append(f"request {rid} is never {what} (berth {inst.berths[c.L[node]]})")
            elif node in seen and node not in c.required:
                out.append(f"{c.who(node)} is scheduled again although it was served already")


def _check_pickup_before_delivery(c: _Check, schedule: Schedule, out: list[str]) -> None:
    """Rule 2 [(7.3), (7.8)]: a request's pickup and delivery on the same vessel (no
    transhipment), the pickup first; a delivery without its pickup only where the pickup
    is in the past (not required)."""
    inst = c.inst
    vname = inst.vessel_ids
    position: dict[int, tuple[int, int]] = {}
    for vs in schedule.vessels:
        for pos, v in enumerate(vs.visits):
            position.setdefault(v.node, (vs.vessel, pos))
    for r in range(inst.n_requests):
        rid = inst.request_ids[r]
        p, d = inst.pickup(r), inst.delivery(r)
        if p not in position and d in position and p in c.required:
            out.append(f"request {rid} is delivered by vessel {vname[position[d][0]]} but never picked up")
        if p in position and d in position:
            (vp, ip), (vd, id_) = position[p], position[d]
            if vp != vd:
                out.append(
                    f"request {rid} is picked up by vessel {vname[vp]} but delivered by vessel "
                    f"{vname[vd]} (transhipment is not allowed)"
                )
            elif id_ < ip:
                out.append(
                    f"request {rid} is delivered by vessel {vname[vd]} (visit {id_}) before it is "
                    f"picked up (visit {ip})"
                )


def _check_vessel(c: _Check, vs, out: list[str]) -> None:
    """Rules 3-6 for one vessel: its departure from the start no earlier than the planning
    start, then visit by visit the load (rule 3), the window (rule 4) and the service
    time (rule 5), the load left at the end, and the legs (rule 6)."""
    inst = c.inst
    name = inst.vessel_ids[vs.vessel]
    visits = [v for v in vs.visits if 0 <= v.node < inst.n_nodes]
    st = c.state(vs.vessel)
    load = 0.0 if st is None else float(st.load_teu)
    first = visits[0]
    if st is None and vs.used and first.departure_s < inst.start_time_s - c.tol_s:
        out.append(
            f"vessel {name} leaves its start berth {inst.berths[c.L[first.node]]} at "
            f"{_fmt(first.departure_s)}, before the planning start {_fmt(inst.start_time_s)}"
        )
    for k, v in enumerate(visits):
        here = f"vessel {name} at {c.who(v.node)} (berth {inst.berths[c.L[v.node]]})"
        if k > 0:
            load = _check_load(c, v, load, here, out)
        if inst.node_kind(v.node) == START:
            continue
        # a vessel already at this berth waited before state.time_s: the real-time problem
        # does not re-decide that wait, so w_max is not checked there
        _check_window(c, v, here, k == 1 and st is not None and st.at_berth, out)
        _check_service_time(c, v, here, out)
    if abs(load) > 1e-6 and vs.used and len(visits) > 1:
        out.append(f"vessel {name} ends its route with {load:g} TEU still on board")
    _check_travel(c, name, visits, st, out)


def _check_load(c: _Check, v, load: float, here: str, out: list[str]) -> float:
    """Rule 3 [(7.16)-(7.18)]: the stated load on arrival is the load the route implies, and
    after the service 0 <= load + q_i <= Q. Returns the load after the service."""
    Q = c.inst.capacity_teu
    q = c.q[v.node]
    if abs(v.load_on_arrival_teu - load) > 1e-6:
        out.append(
            f"{here}: stated load on arrival {v.load_on_arrival_teu:g} TEU, but the route "
            f"implies {load:g} TEU"
        )
    load_after = load + q
    if load_after > Q + 1e-6:
        out.append(f"{here}: {load_after:g} TEU on board after loading, over the capacity Q = {Q:g} TEU")
    if load_after < -1e-6:
        out.append(
            f"{here}: unloading {-q:g} TEU leaves {load_after:g} TEU on board "
            f"(the containers are not on board)"
        )
    return load_after


def _check_window(c: _Check, v, here: str, waited_already: bool, out: list[str]) -> None:
    """Rule 4 [(7.10)-(7.12)]: service starts no earlier than the arrival and the release;
    the wait sigma_i - a_i is at most w_max (unless it happened before the state's time);
    the service, sigma_i + s_i, ends by due + d_max (by due with ``hard_windows``)."""
    inst, tol_s, node = c.inst, c.tol_s, v.node
    rid = inst.request_ids[inst.node_request(node)]
    if v.service_start_s < v.arrival_s - tol_s:
        out.append(
            f"{here}: service starts at {_fmt(v.service_start_s)}, before the arrival at "
            f"{_fmt(v.arrival_s)}"
        )
    if v.service_start_s < c.rel[node] - tol_s:
        out.append(
            f"{here}: service starts at {_fmt(v.service_start_s)}, before the release of "
            f"request {rid} at {_fmt(c.rel[node])}"
        )
    wait = v.service_start_s - v.arrival_s
    if wait > inst.max_wait_s + tol_s and not waited_already:
        out.append(
            f"{here}: waits {_fmt(wait)} before service, more than the maximum wait "
            f"{_fmt(inst.max_wait_s)}"
        )
    latest = c.due[node] + (0.0 if c.hard_windows else inst.max_delay_s)
    end = v.service_start_s + c.s[node]
    if end > latest + tol_s:
        allowed = "" if c.hard_windows else f" plus the maximum delay {_fmt(inst.max_delay_s)}"
        out.append(
            f"{here}: service ends at {_fmt(end)}, after the due time of request "
            f"{rid} {_fmt(c.due[node])}{allowed}"
        )


def _check_service_time(c: _Check, v, here: str, out: list[str]) -> None:
    """Rule 5 [(7.9)]: departure = service start + s_i; with free waiting departure >=
    service start + s_i (staying at the berth after the service is allowed)."""
    stay = v.departure_s - v.service_start_s - c.s[v.node]
    if stay < -c.tol_s or (stay > c.tol_s and not c.inst.free_waiting):
        out.append(
            f"{here}: service lasts {_fmt(v.departure_s - v.service_start_s)}, expected the "
            f"service time {_fmt(c.s[v.node])}"
        )


def _check_travel(c: _Check, name: str, visits: list, st, out: list[str]) -> None:
    """Rule 6 [(7.9), (7.19), (7.22), (7.23)]: on every leg, arrival = previous departure
    + d_ij / u_ij + the lane's time loss, with u_ij in [u_min, u_max] (one of the levels with
    ``discrete_speeds``); with free waiting arrival >= that (holding before the berth); a
    zero-length leg takes no time. A vessel with a state sails its first leg from where it
    is (remaining distance and loss; with nothing left to sail it arrives after the loss, or
    later when it holds) or has none (at the berth)."""
    inst, tol_s, L = c.inst, c.tol_s, c.L
    berth = inst.berths
    for k, (prev, cur) in enumerate(zip(visits[:-1], visits[1:])):
        dij = float(inst.distance_m[L[prev.node], L[cur.node]])
        loss = float(inst.lane_loss[L[prev.node], L[cur.node]])
        from_state = k == 0 and st is not None
        if from_state:
            if st.at_berth:
                continue  # the vessel is at that berth already
            dij, loss = float(st.remaining_distance_m), float(st.remaining_loss_s)
        leg = (
            f"vessel {name} on the leg {c.who(prev.node)} (berth {berth[L[prev.node]]}) -> "
            f"{c.who(cur.node)} (berth {berth[L[cur.node]]})"
        )
        travel = cur.arrival_s - prev.departure_s
        if dij == 0.0 and from_state:  # nothing left to sail: the loss still ahead, then a hold (free waiting)
            if travel < loss - tol_s or (travel > loss + tol_s and not inst.free_waiting):
                out.append(
                    f"{leg}: nothing left to sail at {_fmt(prev.departure_s)} (time loss ahead {_fmt(loss)}), "
                    f"but the schedule arrives at {_fmt(cur.arrival_s)}"
                )
            continue
        if dij == 0.0:
            if abs(travel) > tol_s:
                out.append(
                    f"{leg}: both at the same berth, so the arrival {_fmt(cur.arrival_s)} should "
                    f"equal the departure {_fmt(prev.departure_s)}"
                )
            continue
        u = cur.speed_in_mps
        if u is None or not np.isfinite(u) or u <= 0:
            out.append(f"{leg}: no speed given for a leg of {dij:.1f} m")
            continue
        if u < c.u_lo * (1 - 1e-6) or u > c.u_hi * (1 + 1e-6):
            out.append(f"{leg}: speed {u:.3f} m/s outside the range [{c.u_lo:.3f}, {c.u_hi:.3f}] m/s")
        elif c.discrete_speeds and np.min(np.abs(c.levels - u)) > 1e-6 * u:
            out.append(f"{leg}: speed {u:.3f} m/s is not one of the levels {np.round(c.levels, 3).tolist()}")
        expected = dij / u + loss
        held = travel - expected  # > 0: the vessel holds before the berth (free waiting only)
        if held < -(tol_s + 1e-9 * expected) or (held > tol_s + 1e-9 * expected and not inst.free_waiting):
            extra = f" (with the lane's time loss {_fmt(loss)})" if loss > 0 else ""
            out.append(
                f"{leg}: {dij:.1f} m at {u:.3f} m/s takes {_fmt(expected)}{extra}, but the schedule "
                f"allows {_fmt(travel)} (departure {_fmt(prev.departure_s)}, arrival "
                f"{_fmt(cur.arrival_s)})"
            )


def _check_berth_intervals(c: _Check, schedule: Schedule, out: list[str]) -> None:
    """Rule 7 [(7.13)-(7.15)]: at each berth the stays [arrival, departure] of different
    vessels do not overlap and are at least T apart, departure_i + T <= arrival_j (a stay
    occupies the berth until its departure, also when that is after the service end); a
    used vessel's start counts as an instant at its departure, the first visit of a vessel
    with a state as no stay."""
    inst, tol_s = c.inst, c.tol_s
    berth, vname, who = inst.berths, inst.vessel_ids, c.who
    T = inst.berth_interval_s
    stays: dict[int, list[tuple[float, float, int, int, float]]] = {}
    for vs in schedule.vessels:
        if not (0 <= vs.vessel < inst.n_vessels) or not vs.used:
            continue
        st = c.state(vs.vessel)
        for k, v in enumerate(vs.visits):
            if not (0 <= v.node < inst.n_nodes) or (k == 0 and st is not None):
                continue
            start = v.departure_s if k == 0 else v.arrival_s
            nxt = vs.visits[k + 1] if k + 1 < len(vs.visits) else None
            stays.setdefault(int(c.L[v.node]), []).append((start, v.departure_s, vs.vessel, v.node, _exit_extra(c, v, nxt)))
    _check_leaving_now(c, schedule, stays, out)
    for b, items in stays.items():
        items.sort()
        for i in range(len(items)):
            for j in range(i + 1, len(items)):
                a0, a1, va, na, xa = items[i]
                b0, b1, vb, nb, _ = items[j]
                if va == vb:
                    continue
                gap = b0 - a1  # items sorted by start, so a starts no later than b
                if gap < -tol_s:
                    out.append(
                        f"berth {berth[b]}: vessel {vname[va]} ({who(na)}, {_fmt(a0)}-{_fmt(a1)}) "
                        f"and vessel {vname[vb]} ({who(nb)}, {_fmt(b0)}-{_fmt(b1)}) are at the "
                        f"berth at the same time"
                    )
                elif gap < T + xa - tol_s:
                    slow = f" + {xa:.1f} s for its exit from the zone at its leaving speed" if xa > 0 else ""
                    out.append(
                        f"berth {berth[b]}: vessel {vname[va]} leaves at {_fmt(a1)} ({who(na)}) and "
                        f"vessel {vname[vb]} arrives at {_fmt(b0)} ({who(nb)}), {gap:.1f} s apart, "
                        f"less than the berth interval T = {_fmt(T)}{slow}"
                    )


def _exit_extra(c: _Check, visit, nxt) -> float:
    """e / u - e / u_max of rule 7 for the leg from ``visit`` to ``nxt`` (0 without one, on a leg of
    zero length, without the zones' exit length)."""
    ell = float(c.inst.zone_exit_m)
    if ell <= 0.0 or nxt is None or not (0 <= nxt.node < c.inst.n_nodes):
        return 0.0
    dist = float(c.inst.distance_m[int(c.L[visit.node]), int(c.L[nxt.node])])
    if dist <= 0.0:
        return 0.0
    u = float(nxt.speed_in_mps) if nxt.speed_in_mps else c.u_hi
    e = min(ell, dist)
    return max(e / u - e / c.u_hi, 0.0)


def _check_leaving_now(c: _Check, schedule: Schedule, stays: dict, out: list[str]) -> None:
    """Rule 7's second part: the stays of others at the berth whose zone a vessel is still leaving."""
    ell, T = float(c.inst.zone_exit_m), c.inst.berth_interval_s
    for vs in schedule.vessels:
        st = c.state(vs.vessel) if 0 <= vs.vessel < c.inst.n_vessels else None
        if ell <= 0.0 or st is None or getattr(st, "zone_berth", None) is None or len(vs.visits) < 2:
            continue
        u = float(vs.visits[1].speed_in_mps) if vs.visits[1].speed_in_mps else c.u_hi
        e = min(float(st.zone_exit_m), float(st.remaining_distance_m))
        earliest = float(st.time_s) + T + e / u - ell / c.u_hi
        for start, _, vb, nb, _ in stays.get(int(st.zone_berth), []):
            if vb != vs.vessel and start < earliest - c.tol_s:
                out.append(
                    f"berth {c.inst.berths[int(st.zone_berth)]}: vessel {c.inst.vessel_ids[vb]} arrives at {_fmt(start)} "
                    f"({c.who(nb)}) while vessel {c.inst.vessel_ids[vs.vessel]}, {e:.0f} m inside the zone at "
                    f"{u:.2f} m/s, keeps it until {_fmt(earliest)} (berth interval T = {_fmt(T)})"
                )


__all__ = ["validate_schedule"]

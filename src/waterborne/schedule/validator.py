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
   wait before service is at most w_max; the service ends no later than due + d_max
   (with ``hard_windows=True``: no later than due) [(7.10)-(7.12)];
5. service times: departure = service start + s_i [(7.9)];
6. travel: arrival = previous departure + d_ij / u_ij (+ the lane's time loss when the
   instance carries one) with u_ij within the speed range
   (and, with ``discrete_speeds=True``, one of the speed levels); zero-length legs take
   no time [(7.9), (7.19), (7.22), (7.23)];
7. berth intervals: at each berth, the stays [arrival, departure] of different vessels
   are separated by at least T (a used vessel's start counts as an instant at its
   departure) [(7.13)-(7.15)].
"""

from __future__ import annotations

from typing import Iterable, Sequence

import numpy as np

from waterborne.schedule.instance import START, ITTInstance
from waterborne.schedule.result import Schedule


def _fmt(t: float) -> str:
    return f"{t:.1f} s"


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
    """
    out: list[str] = []
    states = list(states) if states is not None else [None] * inst.n_vessels
    required = set(range(inst.n_vessels, inst.n_nodes)) if nodes is None else {int(i) for i in nodes}
    K, n = inst.n_vessels, inst.n_requests
    L = inst.node_berth
    q = inst.node_load
    s = inst.node_service
    rel = inst.node_release
    due = inst.node_due
    berth = inst.berths
    vname = inst.vessel_ids
    levels = np.asarray(inst.speed_levels_mps, dtype=float)
    u_lo, u_hi = inst.speed_range_mps

    def who(node: int) -> str:
        return inst.node_label(node)

    # ---- rule 1: coverage and start nodes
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
                out.append(f"vessel {name} visits {who(v.node)} in the middle of its route")
                continue
            if pos == 0:
                continue
            if v.node in seen:
                out.append(
                    f"{who(v.node)} is visited more than once (vessels {vname[seen[v.node]]} and {name})"
                )
            seen[v.node] = vs.vessel
    for r in range(n):
        rid = inst.request_ids[r]
        for node, what in ((inst.pickup(r), "picked up"), (inst.delivery(r), "delivered")):
            if node not in seen and node in required:
                out.append(f"request {rid} is never {what} (berth {berth[L[node]]})")
            elif node in seen and node not in required:
                out.append(f"{who(node)} is scheduled again although it was served already")

    # ---- rule 2: same vessel, pickup before delivery
    position: dict[int, tuple[int, int]] = {}
    for vs in schedule.vessels:
        for pos, v in enumerate(vs.visits):
            position.setdefault(v.node, (vs.vessel, pos))
    for r in range(n):
        rid = inst.request_ids[r]
        p, d = inst.pickup(r), inst.delivery(r)
        if p not in position and d in position and p in required:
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

    # ---- per vessel: loads, windows, service and travel
    for vs in schedule.vessels:
        if not (0 <= vs.vessel < K) or not vs.visits:
            continue
        name = vname[vs.vessel]
        visits = [v for v in vs.visits if 0 <= v.node < inst.n_nodes]
        st = states[vs.vessel] if vs.vessel < len(states) else None
        load = 0.0 if st is None else float(st.load_teu)
        first = visits[0]
        if st is None and vs.used and first.departure_s < inst.start_time_s - tol_s:
            out.append(
                f"vessel {name} leaves its start berth {berth[L[first.node]]} at "
                f"{_fmt(first.departure_s)}, before the planning start {_fmt(inst.start_time_s)}"
            )
        for k, v in enumerate(visits):
            node = v.node
            kind = inst.node_kind(node)
            here = f"vessel {name} at {who(node)} (berth {berth[L[node]]})"
            if k > 0:
                if abs(v.load_on_arrival_teu - load) > 1e-6:
                    out.append(
                        f"{here}: stated load on arrival {v.load_on_arrival_teu:g} TEU, but the route "
                        f"implies {load:g} TEU"
                    )
                load_after = load + q[node]
                if load_after > inst.capacity_teu + 1e-6:
                    out.append(
                        f"{here}: {load_after:g} TEU on board after loading, over the capacity "
                        f"Q = {inst.capacity_teu:g} TEU"
                    )
                if load_after < -1e-6:
                    out.append(
                        f"{here}: unloading {-q[node]:g} TEU leaves {load_after:g} TEU on board "
                        f"(the containers are not on board)"
                    )
                load = load_after
            if kind == START:
                continue
            # rule 4: windows (a vessel already at this berth waited before state.time_s: the
            # real-time problem does not re-decide that wait, so w_max is not checked there)
            waited_already = k == 1 and st is not None and st.at_berth
            rid = inst.request_ids[inst.node_request(node)]
            if v.service_start_s < v.arrival_s - tol_s:
                out.append(
                    f"{here}: service starts at {_fmt(v.service_start_s)}, before the arrival at "
                    f"{_fmt(v.arrival_s)}"
                )
            if v.service_start_s < rel[node] - tol_s:
                out.append(
                    f"{here}: service starts at {_fmt(v.service_start_s)}, before the release of "
                    f"request {rid} at {_fmt(rel[node])}"
                )
            wait = v.service_start_s - v.arrival_s
            if wait > inst.max_wait_s + tol_s and not waited_already:
                out.append(
                    f"{here}: waits {_fmt(wait)} before service, more than the maximum wait "
                    f"{_fmt(inst.max_wait_s)}"
                )
            latest = due[node] + (0.0 if hard_windows else inst.max_delay_s)
            if v.departure_s > latest + tol_s:
                allowed = "" if hard_windows else f" plus the maximum delay {_fmt(inst.max_delay_s)}"
                out.append(
                    f"{here}: service ends at {_fmt(v.departure_s)}, after the due time of request "
                    f"{rid} {_fmt(due[node])}{allowed}"
                )
            # rule 5: service time
            if abs(v.departure_s - v.service_start_s - s[node]) > tol_s:
                out.append(
                    f"{here}: service lasts {_fmt(v.departure_s - v.service_start_s)}, expected the "
                    f"service time {_fmt(s[node])}"
                )
        if abs(load) > 1e-6 and vs.used and len(visits) > 1:
            out.append(f"vessel {name} ends its route with {load:g} TEU still on board")
        # rule 6: travel times and speeds
        for k, (prev, cur) in enumerate(zip(visits[:-1], visits[1:])):
            dij = float(inst.distance_m[L[prev.node], L[cur.node]])
            loss = float(inst.lane_loss[L[prev.node], L[cur.node]])
            if k == 0 and st is not None:
                if st.at_berth:
                    continue  # the vessel is at that berth already
                dij, loss = float(st.remaining_distance_m), float(st.remaining_loss_s)
            leg = (
                f"vessel {name} on the leg {who(prev.node)} (berth {berth[L[prev.node]]}) -> "
                f"{who(cur.node)} (berth {berth[L[cur.node]]})"
            )
            travel = cur.arrival_s - prev.departure_s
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
            if u < u_lo * (1 - 1e-6) or u > u_hi * (1 + 1e-6):
                out.append(
                    f"{leg}: speed {u:.3f} m/s outside the range [{u_lo:.3f}, {u_hi:.3f}] m/s"
                )
            elif discrete_speeds and np.min(np.abs(levels - u)) > 1e-6 * u:
                out.append(f"{leg}: speed {u:.3f} m/s is not one of the levels {np.round(levels, 3).tolist()}")
            expected = dij / u + loss
            if abs(travel - expected) > tol_s + 1e-9 * expected:
                extra = f" (with the lane's time loss {_fmt(loss)})" if loss > 0 else ""
                out.append(
                    f"{leg}: {dij:.1f} m at {u:.3f} m/s takes {_fmt(expected)}{extra}, but the schedule "
                    f"allows {_fmt(travel)} (departure {_fmt(prev.departure_s)}, arrival "
                    f"{_fmt(cur.arrival_s)})"
                )

    # ---- rule 7: berth intervals between different vessels
    T = inst.berth_interval_s
    stays: dict[int, list[tuple[float, float, int, int]]] = {}
    for vs in schedule.vessels:
        if not (0 <= vs.vessel < K) or not vs.used:
            continue
        st = states[vs.vessel] if vs.vessel < len(states) else None
        for k, v in enumerate(vs.visits):
            if not (0 <= v.node < inst.n_nodes) or (k == 0 and st is not None):
                continue
            start = v.departure_s if k == 0 else v.arrival_s
            stays.setdefault(int(L[v.node]), []).append((start, v.departure_s, vs.vessel, v.node))
    for b, items in stays.items():
        items.sort()
        for i in range(len(items)):
            for j in range(i + 1, len(items)):
                a0, a1, va, na = items[i]
                b0, b1, vb, nb = items[j]
                if va == vb:
                    continue
                gap = b0 - a1  # items sorted by start, so a starts no later than b
                if gap < -tol_s:
                    out.append(
                        f"berth {berth[b]}: vessel {vname[va]} ({who(na)}, {_fmt(a0)}-{_fmt(a1)}) "
                        f"and vessel {vname[vb]} ({who(nb)}, {_fmt(b0)}-{_fmt(b1)}) are at the "
                        f"berth at the same time"
                    )
                elif gap < T - tol_s:
                    out.append(
                        f"berth {berth[b]}: vessel {vname[va]} leaves at {_fmt(a1)} ({who(na)}) and "
                        f"vessel {vname[vb]} arrives at {_fmt(b0)} ({who(nb)}), {gap:.1f} s apart, "
                        f"less than the berth interval T = {_fmt(T)}"
                    )
    return out


__all__ = ["validate_schedule"]

"""Online dispatching: requests that become known while the fleet sails (issue 14).

The thesis schedules requests known in advance (ch. 7) and names larger, dynamic scenarios
future work (8.2.1). Here a request may carry ``announced_s``, the time the dispatcher learns
of it. The dispatcher sees only announced requests:

* at the start it schedules those announced by then, with the scenario's solver, on the
  instance restricted to them (:func:`known_requests`, :func:`lift_schedule`);
* at each announcement it inserts the new requests into the vessels' remaining routes and
  improves the routes by relocation (:func:`insert_requests`), with what is already decided
  kept fixed: the node a vessel is sailing to, holding for or being served at, and every node
  before it (cargo on board stays with its vessel: its delivery stays in its route);
* every control step the real-time speed assignment (7.34)-(7.42) re-times the routes, as for
  requests known in advance.

**The insertion model.** A vessel's route after its fixed part starts from its *anchor*
(:class:`Anchor`): the berth of its last fixed node (or where it lies, when nothing is fixed),
the time it can leave it and the load on board there. A candidate route is timed at the top
speed of (7.19), legs d / u_max + the lane's loss, service starting at max(arrival, release)
and lasting s_i (berth conflicts are left to the speed assignment, which orders the stays);
its cost is that of (7.1) with the speeds at their least, as the route layer of the heuristic
prices them (:mod:`waterborne.schedule.heuristic`): c1 for a vessel that had no route,
c2 (m + m_c y) d + c3 u_min² d per leg, and c6 per second that a service ends after its due
time (the least delay at the top speed), all after a term per TEU that the estimate delivers
later than its due time less a margin of 2 T (:class:`InsertionModel`): late TEU first, then
(7.1). A route that breaks the capacity 0 <= y <= Q (7.16)-(7.18) is refused. A request is inserted where the cost rises least, over every
vessel and every pair of positions (pickup before delivery) after the fixed part; one that
cannot be on time anywhere goes where its delay is least: it is still delivered, as late as
it must be, and counted. Then *relocation*: each request not yet picked up is taken out and
put back at its best place while that lowers the total, for at most ``passes`` rounds over
them (a deterministic budget; same inputs, same routes).

**The rule-based baseline** (:func:`nearest_vessel_routes`), the kind of dispatcher in use
today: each new request, earliest due first, goes to the vessel that can reach its origin
first once the work already given to it is done; a vessel carries one request at a time
(pickup, then its delivery) and sails a fixed cruise speed.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Sequence

import numpy as np

from waterborne.schedule.instance import ITTInstance
from waterborne.schedule.result import Schedule, ScheduleResult, Visit, VesselSchedule

#: relocation rounds over the movable requests after an insertion (deterministic budget)
RELOCATE_PASSES = 2
#: insertion cost per TEU whose delivery the estimate ends after its due time less the margin
#: (:class:`InsertionModel`): above any energy or delay term of a port day, so that the dispatcher
#: minimises the late TEU (the non-performance of ch. 7.5.2) first and energy after
LATE_TEU_COST = 1e16


@dataclass(frozen=True)
class Anchor:
    """Where a vessel's route may change: after its first ``fixed`` nodes, from berth index
    ``berth``, leaving no earlier than ``ready_s``, with ``load_teu`` on board."""

    berth: int
    ready_s: float
    load_teu: float = 0.0
    fixed: int = 0


def announcement_times(inst: ITTInstance, scenario) -> np.ndarray:
    """``announced_s`` of every request of ``inst`` (by request id; 0 for one the scenario lacks)."""
    by_id = {q.id: float(getattr(q, "announced_s", 0.0)) for q in getattr(scenario, "requests", ())}
    return np.array([by_id.get(rid, 0.0) for rid in inst.request_ids], dtype=float)


def is_online(announced_s: np.ndarray, start_s: float = 0.0) -> bool:
    """True when some request is announced after the start (the dispatcher runs online)."""
    return bool(np.any(np.asarray(announced_s, float) > start_s + 1e-9))


def known_requests(announced_s: np.ndarray, t_s: float) -> list[int]:
    """Indices of the requests announced by ``t_s``."""
    return [int(r) for r in np.flatnonzero(np.asarray(announced_s, float) <= t_s + 1e-9)]


def lift_schedule(inst: ITTInstance, schedule: Schedule, requests: Sequence[int]) -> Schedule:
    """A schedule of ``inst.subset(requests)`` renumbered as nodes of ``inst`` (the requests left
    out are in no route)."""
    K, n, sub_n = inst.n_vessels, inst.n_requests, len(requests)
    idx = [int(r) for r in requests]

    def node(i: int) -> int:
        if i < K:
            return i
        if i < K + sub_n:
            return K + idx[i - K]
        return K + n + idx[i - K - sub_n]

    return Schedule(tuple(VesselSchedule(vs.vessel, tuple(Visit(node(v.node), v.arrival_s, v.service_start_s, v.departure_s,
                                                                 v.load_on_arrival_teu, v.speed_in_mps) for v in vs.visits))
                          for vs in schedule.vessels))


def lift_result(inst: ITTInstance, result: ScheduleResult, requests: Sequence[int]) -> ScheduleResult:
    """``result`` (solved on ``inst.subset(requests)``) with its schedule renumbered by :func:`lift_schedule`."""
    if result.schedule is None:
        return result
    from dataclasses import replace

    return replace(result, schedule=lift_schedule(inst, result.schedule, requests))


class InsertionModel:
    """Timing and cost of one vessel's route from its :class:`Anchor` (module docstring).

    ``margin_s`` (default 2 T, the heuristic's due-time margin): a delivery that ends later than
    its due time less the margin counts as late, at :data:`LATE_TEU_COST` per TEU, before any
    other term: the estimate sails at the top speed and leaves the berth order to the speed
    assignment, so a route planned to the second is late once two stays meet at a berth.
    """

    def __init__(self, inst: ITTInstance, margin_s: float | None = None) -> None:
        self.inst = inst
        self.K, self.n = inst.n_vessels, inst.n_requests
        D = np.asarray(inst.distance_m, float)
        u_lo, u_hi = inst.speed_range_mps
        loss = np.zeros_like(D) if inst.lane_loss_s is None else np.where(D > 0.0, np.asarray(inst.lane_loss_s, float), 0.0)
        self.dist = D.tolist()
        self.tmin = (D / u_hi + loss).tolist()
        self.berth = [int(b) for b in inst.node_berth]
        self.load = [float(x) for x in inst.node_load]
        self.service = [float(x) for x in inst.node_service]
        self.release = [float(x) for x in inst.node_release]
        self.due = [float(x) for x in inst.node_due]
        w = inst.weights
        self.per_m = float(w.c2 * inst.empty_mass_kg + w.c3 * u_lo ** 2)
        self.per_m_teu = float(w.c2 * inst.container_mass_kg)
        self.c1, self.c6 = float(w.c1), float(w.c6)
        self.Q = float(inst.capacity_teu)
        self.margin_s = 2.0 * float(inst.berth_interval_s) if margin_s is None else float(margin_s)
        self.volume = [0.0] * self.K + [0.0] * self.n + [float(q) for q in inst.volume_teu]  # at deliveries

    def times(self, anchor: Anchor, nodes: Sequence[int]) -> list[tuple[float, float]] | None:
        """(service start, service end) of each node at the top speed; None if the load leaves [0, Q]."""
        t, b, y = float(anchor.ready_s), anchor.berth, float(anchor.load_teu)
        out = []
        for node in nodes:
            y += self.load[node]
            if y > self.Q + 1e-9 or y < -1e-9:
                return None
            bn = self.berth[node]
            start = max(t + self.tmin[b][bn], self.release[node])
            t = start + self.service[node]
            out.append((start, t))
            b = bn
        return out

    def cost(self, anchor: Anchor, nodes: Sequence[int]) -> tuple[float, float] | None:
        """(cost, delay s) of the route after the anchor; None when it breaks the capacity."""
        if not nodes:
            return 0.0, 0.0
        tt = self.times(anchor, nodes)
        if tt is None:
            return None
        cost = 0.0 if anchor.fixed or anchor.load_teu > 0 else self.c1
        delay = late_teu = 0.0
        b, y = anchor.berth, float(anchor.load_teu)
        for node, (_, end) in zip(nodes, tt):
            bn = self.berth[node]
            cost += (self.per_m + self.per_m_teu * y) * self.dist[b][bn]
            y += self.load[node]
            b = bn
            delay += max(0.0, end - self.due[node])
            if end > self.due[node] - self.margin_s:
                late_teu += self.volume[node]
        return LATE_TEU_COST * late_teu + cost + self.c6 * delay, delay

    def best_insertion(self, anchor: Anchor, free: list[int], r: int, base: float | None = None):
        """(cost increase, new free part) of inserting request ``r`` (pickup and delivery) into
        ``free`` at its cheapest pair of positions; None when no position keeps the capacity."""
        p, d = self.K + r, self.K + self.n + r
        if base is None:
            c = self.cost(anchor, free)
            base = math.inf if c is None else c[0]
        best = None
        m = len(free)
        for i in range(m + 1):
            with_p = free[:i] + [p] + free[i:]
            for j in range(i + 1, m + 2):
                cand = with_p[:j] + [d] + with_p[j:]
                c = self.cost(anchor, cand)
                if c is not None and (best is None or c[0] < best[0] - 1e-9):
                    best = (c[0], cand)
        return None if best is None else (best[0] - base, best[1])


def _split(routes: Sequence[Sequence[int]], anchors: Sequence[Anchor]) -> tuple[list[list[int]], list[list[int]]]:
    return ([list(r[: a.fixed]) for r, a in zip(routes, anchors)], [list(r[a.fixed:]) for r, a in zip(routes, anchors)])


def insert_requests(inst: ITTInstance, routes: Sequence[Sequence[int]], anchors: Sequence[Anchor], new: Sequence[int],
                    passes: int = RELOCATE_PASSES, movable: Sequence[int] | None = None) -> list[list[int]]:
    """The vessels' routes with the requests ``new`` inserted and the movable requests relocated
    (module docstring). ``routes`` are the remaining node lists per vessel, their first
    ``anchors[v].fixed`` nodes fixed. ``movable``: the requests relocation may move (None: every
    request not yet begun); ``new`` ones always may. The executor passes those it dispatched
    online: the initial schedule, timed exactly with the berth intervals, is not undone on the
    insertion's top-speed estimate (on ch7_itt with three requests announced, moving a request of
    the initial schedule made it 458 s late, 58.33 % against 25.00 %)."""
    model = InsertionModel(inst)
    fixed, free = _split(routes, anchors)
    K, n = inst.n_vessels, inst.n_requests
    costs = [model.cost(a, f) for a, f in zip(anchors, free)]
    costs = [math.inf if c is None else c[0] for c in costs]
    order = sorted(new, key=lambda r: (float(inst.due_s[r]), float(inst.release_s[r]), r))

    def place(r: int) -> None:
        best = None
        for v, (a, f) in enumerate(zip(anchors, free)):
            got = model.best_insertion(a, f, r, costs[v])
            if got is not None and (best is None or got[0] < best[0] - 1e-9):
                best = (got[0], v, got[1])
        if best is None:
            raise ValueError(f"request {inst.request_ids[r]}: no vessel can take it (volume above the capacity?)")
        _, v, route = best
        free[v] = route
        c = model.cost(anchors[v], route)
        costs[v] = c[0]

    for r in order:
        place(r)
    # relocation: requests whose pickup is in a free part (not picked up yet)
    allowed = None if movable is None else set(movable) | set(new)
    for _ in range(max(int(passes), 0)):
        improved = False
        pick = sorted({node - K for f in free for node in f if K <= node < K + n and (allowed is None or node - K in allowed)})
        for r in pick:
            v = next(k for k, f in enumerate(free) if K + r in f)
            without = [x for x in free[v] if x not in (K + r, K + n + r)]
            c = model.cost(anchors[v], without)
            if c is None:
                continue
            saved = costs[v] - c[0]
            best = None
            for w, (a, f) in enumerate(zip(anchors, free)):
                got = model.best_insertion(a, without if w == v else f, r, c[0] if w == v else costs[w])
                if got is not None and (best is None or got[0] < best[0] - 1e-9):
                    best = (got[0], w, got[1])
            if best is None or best[0] >= saved - 1e-6 * max(abs(saved), 1.0):
                continue
            _, w, route = best
            free[v], costs[v] = without, c[0]
            free[w] = route
            costs[w] = model.cost(anchors[w], route)[0]
            improved = True
        if not improved:
            break
    return [f + g for f, g in zip(fixed, free)]


def nearest_vessel_routes(inst: ITTInstance, routes: Sequence[Sequence[int]], anchors: Sequence[Anchor],
                          new: Sequence[int], speed_mps: float) -> list[list[int]]:
    """The rule-based baseline (module docstring): each request of ``new``, earliest due first,
    appended (pickup, delivery) to the route of the vessel that reaches its origin first at
    ``speed_mps`` after its remaining route; ties to the lower vessel index."""
    D = np.asarray(inst.distance_m, float)
    K, n = inst.n_vessels, inst.n_requests
    out = [list(r) for r in routes]
    berth = [int(b) for b in inst.node_berth]
    free_at, where = [], []
    for v, (r, a) in enumerate(zip(out, anchors)):
        t, b = float(a.ready_s), a.berth
        for node in r[a.fixed:]:
            t = max(t + D[b, berth[node]] / speed_mps, float(inst.node_release[node])) + float(inst.node_service[node])
            b = berth[node]
        free_at.append(t)
        where.append(b)
    for r in sorted(new, key=lambda r: (float(inst.due_s[r]), float(inst.release_s[r]), r)):
        o, d = int(inst.origin[r]), int(inst.destination[r])
        reach = [free_at[v] + D[where[v], o] / speed_mps for v in range(K)]
        v = int(np.argmin(reach))
        out[v] += [K + r, K + n + r]
        start = max(reach[v], float(inst.release_s[r]))
        end_p = start + float(inst.service_s[r])
        free_at[v] = max(end_p + D[o, d] / speed_mps, float(inst.release_s[r])) + float(inst.service_s[r])
        where[v] = d
    return out


def fixed_speed_schedule(inst: ITTInstance, routes: Sequence[Sequence[int]], anchors: Sequence[Anchor],
                         speed_mps: float) -> Schedule:
    """The baseline's plan: each route's free part (after its anchor's fixed nodes) sailed at
    ``speed_mps`` from the anchor, every service as early as the berth arrival and the release
    allow (no berth conflicts resolved: the berth approach protocol of the executor does that)."""
    D = np.asarray(inst.distance_m, float)
    loss = None if inst.lane_loss_s is None else np.asarray(inst.lane_loss_s, float)
    berth = [int(b) for b in inst.node_berth]
    vessels = []
    for v, (r, a) in enumerate(zip(routes, anchors)):
        t, b, y = float(a.ready_s), a.berth, float(a.load_teu)
        visits = [Visit(v, t, t, t, y, None)]
        for node in r[a.fixed:]:
            bn = berth[node]
            leg = D[b, bn] / speed_mps + (0.0 if loss is None or b == bn else float(loss[b, bn]))
            arr = t + leg
            start = max(arr, float(inst.node_release[node]))
            t = start + float(inst.node_service[node])
            visits.append(Visit(int(node), arr, start, t, y, speed_mps if b != bn else None))
            y += float(inst.node_load[node])
            b = bn
        vessels.append(VesselSchedule(v, tuple(visits)))
    return Schedule(tuple(vessels))


def idle_schedule(inst: ITTInstance) -> Schedule:
    """Every vessel at its start berth with no route (nothing known yet)."""
    t = float(inst.start_time_s)
    return Schedule(tuple(VesselSchedule(v, (Visit(v, t, t, t, 0.0, None),)) for v in range(inst.n_vessels)))


def known_nodes(inst: ITTInstance, requests: Sequence[int]) -> set[int]:
    """The pickup and delivery nodes of ``requests``."""
    return {inst.pickup(r) for r in requests} | {inst.delivery(r) for r in requests}


def solve_known(inst: ITTInstance, announced_s: np.ndarray, solve) -> tuple[ScheduleResult, list[int]]:
    """The initial schedule of the requests announced by the start: ``solve(instance)`` on
    ``inst`` restricted to them, renumbered as nodes of ``inst``; all of ``inst`` when none is
    announced later. Returns (result, indices of the requests it schedules)."""
    known = known_requests(announced_s, float(inst.start_time_s))
    if len(known) == inst.n_requests:
        return solve(inst), known
    if not known:
        return ScheduleResult("optimal", idle_schedule(inst), objective=0.0, solver="none (no request known at the start)"), known
    return lift_result(inst, solve(inst.subset(known)), known), known


def rule_initial(inst: ITTInstance, announced_s: np.ndarray, speed_mps: float) -> ScheduleResult:
    """The rule-based baseline's plan at the start (:func:`nearest_vessel_routes` of the requests
    known then, :func:`fixed_speed_schedule`)."""
    t = float(inst.start_time_s)
    anchors = [Anchor(int(b), t) for b in inst.start_berth]
    routes = nearest_vessel_routes(inst, [[] for _ in anchors], anchors, known_requests(announced_s, t), speed_mps)
    return ScheduleResult("feasible", fixed_speed_schedule(inst, routes, anchors, speed_mps), solver="rule-based dispatcher")


def scenario_initial(inst: ITTInstance, scenario, time_limit_s: float | None = None) -> tuple[ScheduleResult, list[int]]:
    """:func:`solve_known` with the scenario's ``[scheduling]`` solver, budget and seed (the main job's
    initial schedule; ``time_limit_s`` None: the scenario's). Returns (result, the known requests)."""
    from waterborne.schedule.summary import run_solver

    st = scenario.scheduling
    limit = st.time_limit_s if time_limit_s is None else time_limit_s
    return solve_known(inst, announcement_times(inst, scenario), lambda i: run_solver(
        i, st.solver, limit, None, seed=int(scenario.seed or 0), iterations=st.heuristic_iterations,
        evaluations=st.heuristic_evaluations))

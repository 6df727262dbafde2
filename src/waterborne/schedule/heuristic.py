"""Large-neighbourhood search for ITT scheduling at scale (50-500 requests, 5-50 vessels).

Same problem and objective as the MILP (7.1)-(7.29), solved in two layers:

1. **Routes** (which vessel serves which request, in which order) by a ruin-and-recreate
   large-neighbourhood search of our own. A candidate route is judged by an exact test
   of one vessel's timing rules and a proxy cost:

   - timing: with speeds u in [u_min, u_max] (7.19), a leg of length d takes
     tau in [d/u_max, d/u_min] (zero for a zero-length leg, (7.23)); service starts
     S_j in [max(a_j, t_j,min), a_j + w_max] (7.10)-(7.11) and must end by
     t_j,max (+ d_max when delays are allowed) (7.12); departure S_j + s_j (7.9): no
     idle time except the wait (``waiting = "arrival-only"``). The least total wait of a
     route prefix as a function of the departure time is a two-slope convex function (see
     :class:`RouteModel`), and so is that of a suffix, so feasibility and the exact least
     wait cost O(length), and a pickup/delivery insertion is tested and costed in O(1) per
     position pair. With free waiting (the default) a vessel may hold before a berth and
     stay after a service, so it never needs to wait: a prefix is feasible from its
     earliest departure on with no wait, a suffix up to its latest departure;
   - capacity 0 <= y <= Q at every node (7.16)-(7.18), pickup before delivery on the same
     vessel (7.3), (7.8);
   - proxy cost: c1 per vessel used + c2 sum (m + m_c y_j) d_ij (exact for the route)
     + c3 sum u_min^2 d_ij (a lower bound of the speed term (7.21)) + c5 x least wait
     (+ c6 x a delay lower bound when delays are allowed). Due times are kept with a
     margin (default 2 T) so that layer 2 can separate stays at shared berths.

2. **Times, speeds and berth order** with the routes fixed: the real-time speed
   assignment (7.34)-(7.42) of :mod:`waterborne.schedule.speed_assignment` (an exact MILP
   over the berth-order binaries I_ij only, built by its builder), which enforces the
   berth safety interval T between different vessels (7.13)-(7.15). Orders implied by
   the single-vessel time bounds are fixed before the solve (same optimum, fewer
   binaries). The objective of a finished schedule is (7.1) evaluated by
   :func:`waterborne.schedule.result.schedule_cost`.

The LNS keeps a pool of the best distinct route sets by proxy cost; the exact layer
times them (best first, and every improvement on small instances), then a second phase
moves requests that wait or are late in the best exact schedule and keeps moves that
lower the exact (7.1) cost. Only schedules that pass
:func:`waterborne.schedule.validator.validate_schedule` are returned.
"""

from __future__ import annotations

import logging
import math
import time
from dataclasses import dataclass
from typing import Callable, Sequence

import numpy as np

from waterborne.errors import WaterborneError
from waterborne.scenario.settings import HEURISTIC_EVALUATIONS, HEURISTIC_ITERATIONS
from waterborne.schedule.backends import HighsBackend
from waterborne.schedule.instance import ITTInstance
from waterborne.schedule.result import Schedule, ScheduleResult, schedule_cost

log = logging.getLogger(__name__)

INF = math.inf
_EPS = 1e-7
#: proxy penalty per request left unserved (far above any real route cost)
UNSERVED_PENALTY = 1e15
#: the exact phase tries at most this many moves per exact timing of its budget
EXACT_TRIES_PER_EVALUATION = 5
#: a route search with requests still unserved may run this long (s) past the time cap
CAP_GRACE_S = 1.0
#: each exact timing stops after this many branch-and-bound nodes (HiGHS ``mip_max_nodes``),
#: a deterministic work limit, so that a timing never runs until the time cap on a large
#: instance (the 12-vessel, 60-request generated port: > 300 s to optimality; the shipped
#: scenarios' timings need a few nodes and stay optimal)
EXACT_NODE_LIMIT = 200
#: the budget ``iterations`` / ``evaluations`` is meant for instances up to this many requests;
#: above, the work of one iteration grows about linearly and that of one exact timing about
#: with the cube of the requests, so :func:`scaled_budget` scales the budget down
BUDGET_REFERENCE_REQUESTS = 30
#: ... from this many requests on (below, the budget is used as given: on a 40-request planted
#: port the scaled budget left only route sets without a valid timing)
BUDGET_SCALED_FROM_REQUESTS = 60


class _Cap:
    """A wall-clock deadline used as a safety cap: :meth:`expired` says whether it has
    passed and remembers (``hit``) that it cut something short, so that the result can say
    it depends on the machine's speed (``ScheduleResult.stopped_by = "time_limit"``)."""

    __slots__ = ("deadline", "hit")

    def __init__(self, deadline: float) -> None:
        self.deadline, self.hit = deadline, False

    def left(self) -> float:
        return self.deadline - time.perf_counter()

    def expired(self, margin_s: float = 0.0) -> bool:
        if time.perf_counter() > self.deadline - margin_s:
            self.hit = True
            return True
        return False


def _as_cap(deadline: "float | _Cap") -> _Cap:
    return deadline if isinstance(deadline, _Cap) else _Cap(float(deadline))


class RouteModel:
    """Per-node data of an instance and the single-vessel timing/capacity rules.

    Nodes are numbered as in :class:`ITTInstance` (starts 0..K-1, pickups K+r,
    deliveries K+n+r). ``allow_delay`` uses the soft latest end t_max + d_max of (7.12);
    otherwise the route must meet every due time. ``free`` (``inst.waiting == "free"``):
    departures and holds before a berth are free, so the states below carry no wait.
    """

    def __init__(
        self,
        inst: ITTInstance,
        allow_delay: bool = False,
        speed_range: tuple[float, float] | None = None,
        margin_s: float = 0.0,
    ):
        self.inst = inst
        self.K, self.n = inst.n_vessels, inst.n_requests
        self.berth = [int(b) for b in inst.node_berth]
        self.load = [float(x) for x in inst.node_load]
        self.service = [float(x) for x in inst.node_service]
        self.release = [float(x) for x in inst.node_release]
        due = inst.node_due
        extra = inst.max_delay_s if allow_delay else 0.0
        # latest service start so that service ends by due (+ d_max)
        # ``margin_s`` keeps routes that long ahead of their due times, room for the exact
        # layer to shift services apart at shared berths (7.13)-(7.15) without delays
        # (at most half of each node's window, so that no request is shut out by the margin)
        self.latest_start = [
            float(d + extra - s - min(margin_s, 0.5 * max(0.0, d + extra - s - rl)))
            for d, s, rl in zip(due, inst.node_service, inst.node_release)
        ]
        self.margin_s = float(margin_s)
        self.allow_delay = allow_delay
        u_lo, u_hi = speed_range if speed_range is not None else inst.speed_range_mps
        self.u_lo, self.u_hi = float(u_lo), float(u_hi)
        D = np.asarray(inst.distance_m, dtype=float)
        self.dist = D.tolist()
        loss = np.where(D > 0.0, inst.lane_loss, 0.0)
        self.tmin = (D / self.u_hi + loss).tolist()
        self.tmax = (D / self.u_lo + loss).tolist()
        self.wmax = float(inst.max_wait_s)
        self.free = inst.free_waiting
        self.Q = float(inst.capacity_teu)
        self.t0 = float(inst.start_time_s)
        w = inst.weights
        # proxy cost per metre: empty hull mass (c2) and the speed term at u_min (c3)
        self.per_m = float(w.c2 * inst.empty_mass_kg + w.c3 * self.u_lo**2)
        self.per_m_teu = float(w.c2 * inst.container_mass_kg)
        self.c1 = float(w.c1)
        self.c5 = float(w.c5)
        self.c6 = float(w.c6)

    def drop_margin(self, requests: Sequence[int]) -> None:
        """Give the nodes of these requests their full windows back (no margin)."""
        inst = self.inst
        extra = inst.max_delay_s if self.allow_delay else 0.0
        for r in requests:
            for node in (self.K + r, self.K + self.n + r):
                self.latest_start[node] = float(inst.node_due[node] + extra - self.service[node])

    # ------------------------------------------------------------------ single routes
    # A forward state F = (lo, knee, hi, v) describes the least total wait of a route prefix
    # as a function of the departure time D from its last node: D in [lo, hi], value v on
    # [lo, knee] and v + (D - knee) on [knee, hi] (waiting longer is the only way to leave
    # later, since (7.9) leaves no idle time). A backward state G = (lo, knee, hi, v) gives
    # the least wait of a route suffix as a function of the departure D from the node before
    # it: v + (knee - D) on [lo, knee], v on [knee, hi]. Both stay two-slope functions under
    # the leg/window recursion, so one step is O(1) and the pair (F, G) at a junction gives
    # the exact least wait of the whole route. With free waiting the vessel holds before a
    # berth (or stays at the previous one) instead of waiting, so F = (earliest departure,
    # inf, inf, 0): any later departure at no wait, and G = (-inf, -inf, latest departure, 0).
    def leg_times(self, b_from: int, b_to: int) -> tuple[float, float]:
        """(tau_min, tau_max) of a leg; (0, 0) between nodes at one berth (7.23)."""
        return self.tmin[b_from][b_to], self.tmax[b_from][b_to]

    def step(self, F: tuple[float, float, float, float], b_from: int, node: int):
        """Forward state after ``node`` reached from berth ``b_from``; None if infeasible.

        Convolution with the leg/wait cost (0 on [tau_min, tau_max], slope 1 on
        [tau_max, tau_max + w_max]) then restriction of the service start to
        [t_min, t_max (+ d_max) - s] (7.10)-(7.12) and the shift by the service time.
        """
        lo, knee, hi, v = F
        a, b = self.leg_times(b_from, self.berth[node])
        r, ls = self.release[node], self.latest_start[node]
        if self.free:  # earliest service start; later ones by holding, no wait
            lo = lo + a if lo + a > r else r
            return None if lo > ls + _EPS else (lo + self.service[node], INF, INF, v)
        lo, knee, hi = lo + a, knee + b, hi + b + self.wmax
        if r > lo:
            lo = r
        if ls < hi:
            hi = ls
        if lo > hi + _EPS:
            return None
        if lo > knee:
            v += lo - knee
            knee = lo
        if knee > hi:
            knee = hi
        sv = self.service[node]
        return (lo + sv, knee + sv, hi + sv, v)

    def back_step(self, G: tuple[float, float, float, float], b_from: int, node: int):
        """Backward state for a departure from berth ``b_from`` towards ``node``, whose own
        backward state (departure from ``node``) is ``G``; None if infeasible."""
        lo, knee, hi, v = G
        sv = self.service[node]
        lo, knee, hi = lo - sv, knee - sv, hi - sv
        r, ls = self.release[node], self.latest_start[node]
        if self.free:  # latest service start; the departure before it is at most that - tau_min
            hi = ls if ls < hi else hi
            return None if r > hi + _EPS else (-INF, -INF, hi - self.leg_times(b_from, self.berth[node])[0], v)
        if r > lo:
            lo = r
        if ls < hi:
            hi = ls
        if lo > hi + _EPS:
            return None
        if knee > hi:
            v += knee - hi
            knee = hi
        if knee < lo:
            knee = lo
        a, b = self.leg_times(b_from, self.berth[node])
        return (lo - b - self.wmax, knee - b, hi - a, v)

    @staticmethod
    def join(F, G) -> float | None:
        """Least total wait over departures D common to a prefix F and a suffix G; None if none."""
        lo = F[0] if F[0] > G[0] else G[0]
        hi = F[2] if F[2] < G[2] else G[2]
        if lo > hi + _EPS:
            return None
        best = INF
        for D in (lo, hi, F[1], G[1]):
            if D != D or D in (INF, -INF):
                continue
            D = lo if D < lo else (hi if D > hi else D)
            val = F[3] + max(0.0, D - F[1]) + G[3] + max(0.0, G[1] - D)
            if val < best:
                best = val
        if best == INF:  # no finite point: the suffix is empty (G = 0) and F is minimal at lo
            best = F[3] + G[3]
        return best

    def start_state(self) -> tuple[float, float, float, float]:
        """Forward state at a vessel's start: any departure >= start time, no wait."""
        return (self.t0, INF, INF, 0.0)

    def forward(self, v: int, route: Sequence[int]) -> list[tuple[float, float, float, float]] | None:
        """Forward states after the start and after each node; None if infeasible."""
        F = self.start_state()
        out = [F]
        b = self.berth[v]
        for node in route:
            F = self.step(F, b, node)
            if F is None:
                return None
            b = self.berth[node]
            out.append(F)
        return out

    def backward(self, route: Sequence[int]) -> list[tuple[float, float, float, float] | None]:
        """Backward state of the departure from each route[k] (the last node: zero, unbounded)."""
        m = len(route)
        out: list = [None] * m
        G = (-INF, -INF, INF, 0.0)
        if m:
            out[m - 1] = G
        for k in range(m - 2, -1, -1):
            if G is None:
                break
            G = self.back_step(G, self.berth[route[k]], route[k + 1])
            out[k] = G
        return out

    def route_wait(self, v: int, route: Sequence[int]) -> float | None:
        """Least total waiting (7.11) of a route with continuous speeds; None if infeasible."""
        fw = self.forward(v, route)
        return None if fw is None else fw[-1][3]

    def route_feasible(self, v: int, route: Sequence[int]) -> bool:
        """Timing, capacity and precedence feasibility of one vessel's route."""
        if self.forward(v, route) is None:
            return False
        y = 0.0
        seen = set()
        K, n = self.K, self.n
        for node in route:
            if node >= K + n and (node - n) not in seen:
                return False
            seen.add(node)
            y += self.load[node]
            if y > self.Q + 1e-9 or y < -1e-9:
                return False
        return abs(y) < 1e-9

    def route_cost(self, v: int, route: Sequence[int]) -> float:
        """Proxy cost of a route: c1 + sum over legs (c2 (m + m_c y) + c3 u_min^2) d + c5 least wait."""
        if not route:
            return 0.0
        cost = self.c1
        y = 0.0
        b = self.berth[v]
        for node in route:
            bn = self.berth[node]
            cost += (self.per_m + self.per_m_teu * y) * self.dist[b][bn]
            y += self.load[node]
            b = bn
        fw = self.forward(v, route)
        if fw is None:
            return cost + self.c5 * 1e9
        cost += self.c5 * fw[-1][3]
        if self.allow_delay:
            # delay lower bound: the earliest possible service end past the due time (7.12)
            due = self.inst.node_due
            late = sum(max(0.0, F[0] - due[node]) for F, node in zip(fw[1:], route))
            cost += self.c6 * late
        return cost


@dataclass
class _Insertion:
    cost: float
    vessel: int
    i: int
    j: int


class _RouteCache:
    """Forward/backward wait states, loads, least wait and distance prefix sums of one route."""

    __slots__ = ("fwd", "bwd", "load_after", "cum_leg", "wait")

    def __init__(self, model: RouteModel, v: int, route: list[int]):
        self.fwd = model.forward(v, route)
        self.bwd = model.backward(route)
        self.wait = None if self.fwd is None else self.fwd[-1][3]
        la = []
        y = 0.0
        for node in route:
            y += model.load[node]
            la.append(y)
        self.load_after = la
        # cum_leg[k]: sum of distances of legs route[0]->route[1] .. route[k-1]->route[k]
        cl = [0.0]
        for a, b in zip(route[:-1], route[1:]):
            cl.append(cl[-1] + model.dist[model.berth[a]][model.berth[b]])
        self.cum_leg = cl


def _best_insertions(
    model: RouteModel, v: int, route: list[int], cache: _RouteCache, r: int, keep: int = 1
) -> list[_Insertion]:
    """The cheapest feasible positions (proxy cost delta) of request r in vessel v's route.

    Pickup goes before route[i], delivery before route[j] (j >= i, in the original
    indexing); 0 <= i <= j <= len(route). The delta includes the change of the route's
    least total wait (times c5), computed exactly from the forward state after the
    delivery and the backward state of the rest of the route.
    """
    p, d = model.K + r, model.K + model.n + r
    q = model.load[p]
    if q > model.Q + 1e-9 or cache.fwd is None:
        return []
    m = len(route)
    berth = model.berth
    dist = model.dist
    per_m, per_teu = model.per_m, model.per_m_teu
    c5 = model.c5
    bp, bd = berth[p], berth[d]
    bv = berth[v]
    fwd, bwd, la, cl = cache.fwd, cache.bwd, cache.load_after, cache.cum_leg
    old_wait = cache.wait
    old_cost = model.route_cost(v, route) if model.allow_delay else 0.0
    Q = model.Q
    step, back_step, join = model.step, model.back_step, model.join
    found: list[_Insertion] = []
    worst_kept = INF
    base_c1 = model.c1 if m == 0 else 0.0
    for i in range(m + 1):
        b_prev = bv if i == 0 else berth[route[i - 1]]
        y_prev = 0.0 if i == 0 else la[i - 1]
        if y_prev + q > Q + 1e-9:
            continue
        F = step(fwd[i], b_prev, p)
        if F is None:
            continue
        # cost of the detour prev -> p (load y_prev)
        c_pick = (per_m + per_teu * y_prev) * dist[b_prev][bp]
        b_last = bp
        for j in range(i, m + 1):
            if j > i:
                # extend the p..d segment by route[j-1]
                node = route[j - 1]
                if la[j - 1] + q > Q + 1e-9:
                    break
                F = step(F, b_last, node)
                if F is None:
                    break
                b_last = berth[node]
            Fd = step(F, b_last, d)
            if Fd is None:
                continue
            if j < m:
                Gd = back_step(bwd[j], bd, route[j])
                if Gd is None:
                    continue
                wait = join(Fd, Gd)
                if wait is None:
                    continue
            else:
                wait = Fd[3]
            # proxy cost delta
            if j == i:
                # prev -> p -> d -> route[i]
                delta = c_pick + (per_m + per_teu * (y_prev + q)) * dist[bp][bd]
                if i < m:
                    bn = berth[route[i]]
                    delta += (per_m + per_teu * y_prev) * (dist[bd][bn] - dist[b_prev][bn])
            else:
                # prev -> p -> route[i] ... route[j-1] -> d -> route[j]
                bi = berth[route[i]]
                delta = c_pick + (per_m + per_teu * (y_prev + q)) * dist[bp][bi]
                delta -= (per_m + per_teu * y_prev) * dist[b_prev][bi]
                # the original legs inside the p..d segment carry q more
                delta += per_teu * q * (cl[j - 1] - cl[i])
                bl = berth[route[j - 1]]
                delta += (per_m + per_teu * (la[j - 1] + q)) * dist[bl][bd]
                if j < m:
                    bn = berth[route[j]]
                    delta += (per_m + per_teu * la[j - 1]) * (dist[bd][bn] - dist[bl][bn])
            delta += base_c1 + c5 * (wait - old_wait)
            if model.allow_delay:
                new = route[:i] + [p] + route[i:j] + [d] + route[j:]
                delta = model.route_cost(v, new) - old_cost
            if len(found) < keep or delta < worst_kept:
                found.append(_Insertion(delta, v, i, j))
                found.sort(key=lambda x: x.cost)
                if len(found) > keep:
                    found.pop()
                worst_kept = found[-1].cost if len(found) == keep else INF
    return found


class LNSState:
    """Routes of all vessels with their caches and proxy costs."""

    def __init__(self, model: RouteModel, routes: list[list[int]] | None = None):
        self.model = model
        K = model.K
        self.routes = [list(r) for r in routes] if routes is not None else [[] for _ in range(K)]
        self.cache = [_RouteCache(model, v, self.routes[v]) for v in range(K)]
        self.cost = [model.route_cost(v, self.routes[v]) for v in range(K)]
        served = {nd for r in self.routes for nd in r}
        self.unserved = [r for r in range(model.n) if model.K + r not in served]

    def copy(self) -> "LNSState":
        new = LNSState.__new__(LNSState)
        new.model = self.model
        new.routes = [list(r) for r in self.routes]
        new.cache = list(self.cache)
        new.cost = list(self.cost)
        new.unserved = list(self.unserved)
        return new

    def total(self) -> float:
        return float(sum(self.cost)) + UNSERVED_PENALTY * len(self.unserved)

    def key(self) -> tuple:
        return tuple(tuple(r) for r in self.routes)

    def _refresh(self, v: int) -> None:
        self.cache[v] = _RouteCache(self.model, v, self.routes[v])
        self.cost[v] = self.model.route_cost(v, self.routes[v])

    def remove(self, requests: Sequence[int]) -> None:
        m = self.model
        drop = set()
        for r in requests:
            drop.add(m.K + r)
            drop.add(m.K + m.n + r)
        touched = []  # in vessel order: the order of ``unserved`` feeds the seeded shuffles
        for v, route in enumerate(self.routes):
            if any(nd in drop for nd in route):
                self.routes[v] = [nd for nd in route if nd not in drop]
                touched.append(v)
        removed = list(requests)
        for v in touched:
            # removing a visit can leave a gap longer than slow steaming plus w_max can
            # fill (no idle time in (7.9)): drop requests at the first failing node until
            # the route is feasible again
            while self.routes[v]:
                bad = self._first_failure(v)
                if bad is None:
                    break
                r = (bad - m.K) % m.n
                p, d = m.K + r, m.K + m.n + r
                self.routes[v] = [nd for nd in self.routes[v] if nd != p and nd != d]
                removed.append(r)
            self._refresh(v)
        for r in removed:
            if r not in self.unserved:
                self.unserved.append(r)

    def _first_failure(self, v: int) -> int | None:
        """First node of vessel v's route whose timing cannot be met, None if feasible."""
        m = self.model
        F = m.start_state()
        b = m.berth[v]
        for node in self.routes[v]:
            F = m.step(F, b, node)
            if F is None:
                return node
            b = m.berth[node]
        return None

    def insert(self, ins: _Insertion, r: int) -> None:
        m = self.model
        p, d = m.K + r, m.K + m.n + r
        route = self.routes[ins.vessel]
        new = route[: ins.i] + [p] + route[ins.i : ins.j] + [d] + route[ins.j :]
        self.routes[ins.vessel] = new
        self._refresh(ins.vessel)
        self.unserved.remove(r)

    def request_of_route(self, v: int) -> list[int]:
        m = self.model
        return [nd - m.K for nd in self.routes[v] if m.K <= nd < m.K + m.n]


def _recreate(
    state: LNSState,
    rng: np.random.Generator,
    regret: bool,
    deadline: "float | _Cap",
    noise: float = 0.0,
    forbid: dict[int, int] | None = None,
) -> None:
    """Insert the unserved requests: greedy (random order) or regret-2, with cost noise.

    ``forbid`` maps a request to a vessel it must not go to (greedy mode only). Stops
    early (requests left unserved) only when the ``deadline`` (a time or a :class:`_Cap`) passes.
    """
    cap = _as_cap(deadline)
    m = state.model
    K = m.K
    order = list(state.unserved)
    rng.shuffle(order)
    # candidate table: best insertion per (request, vessel)
    table: dict[int, list[_Insertion | None]] = {}

    def cand(r: int, v: int) -> _Insertion | None:
        res = _best_insertions(m, v, state.routes[v], state.cache[v], r, keep=1)
        if not res:
            return None
        ins = res[0]
        if noise > 0.0:
            ins = _Insertion(ins.cost * (1.0 + noise * rng.uniform(-1, 1)), ins.vessel, ins.i, ins.j)
        return ins

    # vessels that start at the same berth and are empty are interchangeable: try one
    def vessels_to_try() -> list[int]:
        out, seen_empty = [], set()
        for v in range(K):
            if not state.routes[v]:
                b = m.berth[v]
                if b in seen_empty:
                    continue
                seen_empty.add(b)
            out.append(v)
        return out

    if not regret:
        for r in order:
            if cap.expired():
                break
            best = None
            for v in vessels_to_try():
                if forbid is not None and forbid.get(r) == v:
                    continue
                c = cand(r, v)
                if c is not None and (best is None or c.cost < best.cost):
                    best = c
            if best is not None:
                state.insert(best, r)
        return
    pending = list(order)
    for r in pending:
        table[r] = [None] * K
        for v in vessels_to_try():
            table[r][v] = cand(r, v)
    while pending and not cap.expired():
        best_r, best_ins, best_score = None, None, -INF
        for r in pending:
            opts = sorted((c for c in table[r] if c is not None), key=lambda c: c.cost)
            if not opts:
                continue
            second = opts[1].cost if len(opts) > 1 else opts[0].cost + 1e12
            score = second - opts[0].cost
            if score > best_score:
                best_r, best_ins, best_score = r, opts[0], score
        if best_r is None:
            break
        state.insert(best_ins, best_r)
        pending.remove(best_r)
        v = best_ins.vessel
        empties_changed = len(state.routes[v]) == 2  # was empty: another empty vessel may now be tried
        for r in pending:
            table[r][v] = cand(r, v)
            if empties_changed:
                for u in range(K):
                    if not state.routes[u] and table[r][u] is None and m.berth[u] == m.berth[v]:
                        table[r][u] = cand(r, u)
                        break


def _ruin(state: LNSState, rng: np.random.Generator, k: int) -> None:
    """Remove k requests: random, related (berth and time) or a whole route."""
    m = state.model
    served = [r for r in range(m.n) if r not in set(state.unserved)]
    if not served:
        return
    k = min(k, len(served))
    op = rng.random()
    if op < 0.35:
        pick = list(rng.choice(served, size=k, replace=False))
    elif op < 0.8:
        seed = int(rng.choice(served))
        inst = m.inst
        o, d = inst.origin, inst.destination
        D = inst.distance_m
        scale_d = float(np.max(D)) or 1.0
        scale_t = float(np.ptp(inst.release_s)) or 1.0
        rel = [
            (D[o[seed], o[r]] + D[d[seed], d[r]]) / scale_d
            + abs(inst.release_s[seed] - inst.release_s[r]) / scale_t
            + 0.3 * rng.random()
            for r in served
        ]
        idx = np.argsort(rel)[:k]
        pick = [served[i] for i in idx]
    else:
        used = [v for v in range(m.K) if state.routes[v]]
        v = int(rng.choice(used))
        pick = state.request_of_route(v)
        extra = k - len(pick)
        if extra > 0:
            rest = [r for r in served if r not in set(pick)]
            if rest:
                pick += list(rng.choice(rest, size=min(extra, len(rest)), replace=False))
    state.remove([int(r) for r in pick])


def lns_routes(
    model: RouteModel,
    time_limit_s: float,
    rng: np.random.Generator,
    *,
    pool_size: int = 8,
    on_improve: Callable[[LNSState], None] | None = None,
    max_iter: int | None = None,
    initial: list[list[int]] | None = None,
    cap: _Cap | None = None,
) -> tuple[LNSState, list[LNSState]]:
    """Ruin-and-recreate search over the routes by proxy cost, simulated-annealing acceptance.

    With ``max_iter`` it stops after that many iterations and the temperature falls with
    the iteration count, so the search depends only on the model and ``rng``; the time
    limit (``cap`` when given, else ``time_limit_s`` from now) then only cuts it short.
    Without ``max_iter`` it runs until the time limit, temperature falling with the time.
    Returns the best state and a pool of the best distinct states (best first).
    """
    t_start = time.perf_counter()
    cap = cap if cap is not None else _Cap(t_start + time_limit_s)
    # while some request is still unserved, the search may go on up to 1 s past the cap
    grace = _Cap(cap.deadline + CAP_GRACE_S)
    cur = LNSState(model, initial)
    _recreate(cur, rng, regret=True, deadline=INF)  # the start is built whole, whatever the time
    best = cur.copy()
    pool: dict[tuple, LNSState] = {best.key(): best}
    if on_improve is not None and not best.unserved:
        on_improve(best)
    n = model.n
    temp0 = 0.002 * max(cur.total(), 1.0) if not cur.unserved else 0.0
    it = 0
    while max_iter is None or it < max_iter:
        if cap.expired() and (not best.unserved or grace.expired()):
            break
        deadline = grace if best.unserved else cap
        it += 1
        if max_iter is not None:
            frac = (it - 1) / max(max_iter, 1)
        else:
            frac = (time.perf_counter() - t_start) / max(time_limit_s, 1e-9)
        temp = temp0 * max(1e-3, 1.0 - frac)
        cand = cur.copy()
        k = int(rng.integers(1, max(2, min(n, max(4, int(0.3 * n)))) + 1))
        _ruin(cand, rng, k)
        _recreate(cand, rng, regret=bool(rng.random() < 0.5), deadline=deadline, noise=0.05 * rng.random())
        if cand.unserved and not cur.unserved:
            continue
        delta = cand.total() - cur.total()
        if delta < 0 or (temp > 0 and rng.random() < math.exp(-delta / temp)):
            cur = cand
            key = cur.key()
            if key not in pool and not cur.unserved:
                pool[key] = cur.copy()
                if len(pool) > pool_size:
                    worst = max(pool, key=lambda k_: pool[k_].total())
                    del pool[worst]
            if cur.total() < best.total() - 1e-9:
                best = cur.copy()
                if temp0 == 0.0 and not best.unserved:
                    temp0 = 0.002 * best.total()
                if on_improve is not None and not best.unserved:
                    on_improve(best)
    ranked = sorted(pool.values(), key=lambda s: s.total())
    log.info("LNS %s: %d iterations, best proxy %.6g, %d unserved", model.inst.name, it, best.total(), len(best.unserved))
    return best, ranked


# ---------------------------------------------------------------------- exact layer
def service_intervals(model: RouteModel, v: int, route: Sequence[int]) -> list[tuple[float, float]] | None:
    """For the start and each node of a route: [earliest arrival, latest departure] over all
    feasible timings of this vessel alone (joined forward and backward states); None if the
    route is infeasible. With ``model.allow_delay`` these bound every schedule the speed
    assignment (7.34)-(7.42) can return for the route. With free waiting a node's departure
    is its service end where a leg to another berth or nothing follows (the speed
    assignment's delta_i = sigma_i + s_i there), so it is at most the latest start + s_i."""
    fw = model.forward(v, route)
    if fw is None:
        return None
    if not route:
        return [(model.t0, INF)]
    bw = model.backward(route)
    G0 = model.back_step(bw[0], model.berth[v], route[0])
    if G0 is None:
        return None
    out = [(max(model.t0, G0[0]), G0[2])]
    for k, node in enumerate(route):
        F, G = fw[k + 1], bw[k]
        lo, hi = max(F[0], G[0]), min(F[2], G[2])
        s_lo = lo - model.service[node]
        if model.free and (k + 1 == len(route) or model.berth[route[k + 1]] != model.berth[node]):
            hi = min(hi, model.latest_start[node] + model.service[node])
        out.append((s_lo - (0.0 if model.free else model.wmax), hi))
    return out


def _fixed_order_speed_assignment(
    inst: ITTInstance, routes: list[list[int]], speeds: str, time_limit_s: float | None
) -> ScheduleResult | None:
    """The speed assignment (7.34)-(7.42) with the berth order fixed where it is implied.

    For two stays of different vessels at one berth, if the latest departure of one plus T
    is before the earliest possible arrival of the other (bounds from
    :func:`service_intervals`, valid for every timing the model allows), the binary I_ij
    of (7.39)-(7.40) can only take one value and is fixed before the solve. Same model and
    optimum as :func:`assign_speeds` (built by its builder), fewer binaries.
    """
    from waterborne.schedule import speed_assignment as sa

    model = sa.build_speed_assignment(inst, routes, speeds=speeds)
    rm = RouteModel(inst, allow_delay=True, speed_range=(
        (float(inst.speed_levels_mps[0]), float(inst.speed_levels_mps[-1])) if speeds == "discrete" else None))
    iv = {}
    for v, route in enumerate(routes):
        ints = service_intervals(rm, v, route)
        if ints is None:
            return None
        iv[(v, v)] = ints[0]
        for node, x in zip(route, ints[1:]):
            iv[(v, node)] = x
    T = inst.berth_interval_s
    fixed = 0
    for I, ki, ni, kj, nj in model.index.pairs:
        a_i, d_i = iv[(ki, ni)]
        a_j, d_j = iv[(kj, nj)]
        if d_i + T <= a_j - 1e-6:
            model.col_lo[I] = model.col_hi[I] = 1.0
            fixed += 1
        elif d_j + T <= a_i - 1e-6:
            model.col_lo[I] = model.col_hi[I] = 0.0
            fixed += 1
    t0 = time.perf_counter()
    sol = _node_limited_solve(sa.BACKEND, model, time_limit_s)
    if sol.x is None:
        return None
    sched = sa.decode_schedule(inst, model, sol.x, routes, None)
    return ScheduleResult(
        status=sol.status,
        schedule=sched,
        objective=sol.objective,
        bound=sol.bound,
        mip_gap=sol.mip_gap,
        solve_time_s=time.perf_counter() - t0,
        solver=f"highs/speed-{speeds} (berth order fixed for {fixed}/{len(model.index.pairs)} pairs)",
        cost_terms=schedule_cost(inst, sched),
        message=sol.message,
        model_size={"columns": model.n_cols, "rows": model.n_rows, "integers": model.n_integer - fixed},
    )


def _node_limited_solve(backend, model, time_limit_s: float | None):
    """``backend.solve`` with a deterministic work limit: HiGHS stops after
    ``EXACT_NODE_LIMIT`` nodes; if it has no schedule by then (and has not proved there is
    none), again with 10 x the nodes, then without a node limit (the time cap only)."""
    if not isinstance(backend, HighsBackend):
        return backend.solve(model, time_limit_s, 1e-6)
    for nodes in (EXACT_NODE_LIMIT, 10 * EXACT_NODE_LIMIT, None):
        sol = (backend if nodes is None else backend.with_node_limit(nodes)).solve(model, time_limit_s, 1e-6)
        if sol.x is not None or sol.status == "infeasible":
            return sol
    return sol


def _exact_schedule(
    inst: ITTInstance, routes: list[list[int]], speeds: str = "discrete", time_limit_s: float | None = None
) -> tuple[ScheduleResult | None, str]:
    """Times, speeds and berth order for fixed routes by the speed assignment (7.34)-(7.42).

    Uses the fixed-order variant (same model, implied berth orders fixed); if that fails
    at run time, the plain :func:`assign_speeds`. Returns (result, "") when a schedule
    came back that passes the validator, else (None, reason). Solver failures are logged
    and reported, never raised.
    """
    from waterborne.schedule.speed_assignment import assign_speeds
    from waterborne.schedule.validator import validate_schedule

    routes = [list(r) for r in routes]
    try:
        res = _fixed_order_speed_assignment(inst, routes, speeds, time_limit_s)
        if res is None:
            return None, "no timing keeps w_max, d_max and the berth intervals for these routes"
    except WaterborneError as exc:
        return None, f"speed assignment rejected the routes: {exc}"
    except Exception as exc:  # solver failure at run time: log, retry with the plain model
        log.error("fixed-order speed assignment failed on %s: %s; trying assign_speeds", inst.name, exc)
        try:
            res = assign_speeds(inst, routes, speeds=speeds, time_limit_s=time_limit_s)
        except Exception as exc2:  # noqa: BLE001 - logged, the search goes on with other routes
            log.error("speed assignment failed on %s: %s", inst.name, exc2)
            return None, f"speed assignment failed: {exc2}"
    if not res.ok or res.schedule is None:
        return None, f"speed assignment returned {res.status}: {res.message}"
    problems = validate_schedule(inst, res.schedule, discrete_speeds=(speeds == "discrete"))
    if problems:
        log.info("speed assignment schedule for %s fails validation: %s", inst.name, problems[:3])
        return None, "schedule fails validation: " + "; ".join(problems[:3])
    return res, ""


def canonical_vessel_order(inst: ITTInstance, schedule: Schedule) -> Schedule:
    """The same schedule with routes re-assigned among identical vessels (same start berth)
    in order of their lowest request index, used vessels first.

    Vessels at one start berth are interchangeable in (7.1)-(7.29), so the cost and the
    validity do not change; the order matches the MILP's symmetry breaking ("request r
    rides a vessel of rank <= r"), so the schedule can warm-start the MILP.
    """
    from dataclasses import replace

    K = inst.n_vessels
    groups: dict[int, list[int]] = {}
    for v in range(K):
        groups.setdefault(int(inst.start_berth[v]), []).append(v)
    by_vessel = {vs.vessel: vs for vs in schedule.vessels}
    new_of: dict[int, int] = {}
    for members in groups.values():
        def key(v: int) -> tuple[int, int]:
            route = by_vessel[v].route if v in by_vessel else []
            reqs = [inst.node_request(nd) for nd in route]
            return (0, min(reqs)) if reqs else (1, v)

        for target, v in zip(members, sorted(members, key=key)):
            new_of[v] = target
    out = []
    for vs in schedule.vessels:
        t = new_of.get(vs.vessel, vs.vessel)
        visits = list(vs.visits)
        if visits and visits[0].node == vs.vessel:
            visits[0] = replace(visits[0], node=t)
        out.append(replace(vs, vessel=t, visits=tuple(visits)))
    out.sort(key=lambda vs: vs.vessel)
    return Schedule(vessels=tuple(out))


def _troubled_requests(inst: ITTInstance, schedule: Schedule, tol_s: float = 0.5) -> list[int]:
    """Requests with a node that waits or whose service ends after its due time in the schedule."""
    due, srv = inst.node_due, inst.node_service
    out = set()
    for vs in schedule.vessels:
        for v in vs.visits[1:]:
            if v.service_start_s - v.arrival_s > tol_s or v.service_start_s + srv[v.node] - due[v.node] > tol_s:
                out.add(inst.node_request(v.node))
    return sorted(out)


class _ExactTimer:
    """The exact layer as the search sees it: times a route set once (:func:`_exact_schedule`)
    and keeps the cheapest schedule by (7.1) (``best``, ``best_cost``).

    ``budget``: at most that many exact timings (``solves``: MILP solves; a route set
    already timed is looked up, not solved again); None: no budget.
    Once a schedule exists the time cap holds (no timing starts with < 0.05 s left; a
    timing the cap cuts short marks ``cap.hit``); before that the first exact timing gets
    at least 1 s even past the cap.
    """

    def __init__(self, inst: ITTInstance, speeds: str, cap: _Cap, budget: int | None = None) -> None:
        self.inst, self.speeds, self.cap, self.budget = inst, speeds, cap, budget
        self.evaluated: dict[tuple, tuple[float, ScheduleResult | None, str]] = {}
        self.best: ScheduleResult | None = None
        self.best_cost = INF
        self.solves = 0

    def spent(self) -> bool:
        """The evaluation budget is used up."""
        return self.budget is not None and self.solves >= self.budget

    def __call__(self, state: LNSState) -> None:
        """Time ``state``'s routes exactly (once per distinct route set)."""
        if self.spent():
            return
        if self.best is not None and self.cap.expired(0.05):
            return  # a schedule exists: the time cap holds
        key = state.key()
        if key in self.evaluated:
            return
        # the first exact timing gets at least 1 s even past the cap (else there is no schedule)
        left = max(self.cap.left(), 0.05 if self.best is not None else 1.0)
        left = None if math.isinf(left) else left
        te = time.perf_counter()
        self.solves += 1
        res, why = _exact_schedule(self.inst, state.routes, self.speeds, left)
        if (res is None or res.status != "optimal") and self.cap.left() <= 0.0:
            self.cap.hit = True  # the MILP ran into the cap: its answer depends on the machine
        cost = INF if res is None else schedule_cost(self.inst, res.schedule)["total"]
        self.evaluated[key] = (cost, res, why)
        log.debug("exact timing of a route set: %.2f s, cost %.6g (proxy %.6g) %s",
                  time.perf_counter() - te, cost, state.total(), why)
        if cost < self.best_cost:
            self.best, self.best_cost = res, cost


@dataclass(frozen=True)
class _Budget:
    """How far the search goes. ``iterations`` (ruin-and-recreate iterations of the route
    search) and ``evaluations`` (exact timings of distinct route sets) set, the search
    depends on the instance and the seed only; both None: by time, the route search for
    ``search_fraction`` of ``time_limit_s``, the exact phase until the limit."""

    iterations: int | None
    evaluations: int | None
    time_limit_s: float
    search_fraction: float

    @property
    def by_time(self) -> bool:
        return self.iterations is None

    def phase(self, share: float, used: int = 0, time_share: float | None = None) -> tuple[int | None, float]:
        """(iterations, seconds) of a route-search phase: up to ``share`` of the iterations
        (None by time) and ``time_share`` (default ``share``) of the search time, the
        search's slice of the cap."""
        secs = (share if time_share is None else time_share) * self.search_fraction * self.time_limit_s
        if self.by_time:
            return None, secs
        return max(0, int(round(share * self.iterations)) - used), secs


def _run_lns(model: RouteModel, secs: float, rng: np.random.Generator, n_it: int | None, cap: _Cap, **kw):
    """:func:`lns_routes` for ``n_it`` iterations (None: by time) within ``secs`` (its slice
    of the time cap; a slice that runs out marks ``cap.hit``)."""
    if n_it is None:
        return lns_routes(model, secs, rng, **kw)
    phase_cap = _Cap(min(time.perf_counter() + secs, cap.deadline))
    out = lns_routes(model, secs, rng, max_iter=n_it, cap=phase_cap, **kw)
    cap.hit = cap.hit or phase_cap.hit
    return out


def solve_heuristic(
    inst: ITTInstance,
    time_limit_s: float | None = None,
    *,
    seed: int = 0,
    iterations: int | None = HEURISTIC_ITERATIONS,
    evaluations: int | None = HEURISTIC_EVALUATIONS,
    search_fraction: float = 0.6,
    exact_during_search: bool | None = None,
    speeds: str | None = None,
    margin_s: float | None = None,
) -> ScheduleResult:
    """Schedule ``inst`` by LNS over routes plus the exact timing/speed/berth repair.

    Objective: (7.1), evaluated on the finished schedule (``cost_terms``, ``objective``).
    Steps: (1) LNS on routes with due times as hard limits, falling back to the soft limit
    due + d_max if some request cannot be placed (:func:`_search_routes`); (2)
    :func:`waterborne.schedule.assign_speeds` on the best distinct route sets (best proxy
    first), keeping the cheapest schedule that passes
    :func:`waterborne.schedule.validate_schedule` (:class:`_ExactTimer`), then moves
    around it (:func:`_exact_phase`). On small instances (<= 12 requests by default)
    every improvement found during the search is also evaluated exactly.

    **Budget.** The search stops after ``iterations`` ruin-and-recreate iterations of the
    route search in all (70 % with the margin, up to 85 % after unserved requests lose it,
    the rest with delays allowed: a restart if requests are still unserved, on small
    instances a second search) and ``evaluations`` exact timings of distinct route sets (the pool, the
    improvements on small instances and the exact phase's moves; the exact phase also
    stops after ``EXACT_TRIES_PER_EVALUATION x evaluations`` moves tried, since on small
    instances its moves soon lead only to route sets timed before).
    Everything random is drawn from ``np.random.default_rng(seed)``, so the same instance
    and seed give the same schedule on any machine (``stopped_by = "budget"``).
    ``time_limit_s`` (None: no cap) is a safety cap only: if it is reached first the
    search is cut short there and the result depends on the machine's speed
    (``stopped_by = "time_limit"``, said in ``message`` too); a route search that has not
    placed every request yet may run ``CAP_GRACE_S`` past it, the first exact timing 1 s. ``iterations=None`` or
    ``evaluations=None``: the earlier search by time (route search for
    ``search_fraction`` of the limit, the exact phase until the limit; always
    ``"time_limit"``).

    ``speeds="discrete"`` sails at the levels (7.21) like the MILP (default up to 20
    requests); ``"continuous"`` allows any speed in [u_min, u_max] (7.19) (default above,
    where the discrete repair is too slow). ``margin_s`` (default 2 T) is kept between a
    route's service ends and the due times during the route search, so that the exact
    layer can separate stays at shared berths without delays; requests that cannot keep
    it get their full window.

    Infeasible input (a request no vessel can serve) raises :class:`WaterborneError`
    naming the requests. Status ``"feasible"`` with a schedule, or ``"no_solution"``
    with the reason in ``message``.
    """
    from waterborne.schedule.diagnose import diagnose_instance

    by_time = _check_budget(time_limit_s, iterations, evaluations)
    problems = diagnose_instance(inst)
    if problems:
        raise WaterborneError(f"ITT instance {inst.name!r} cannot be scheduled: " + "; ".join(problems))
    t0 = time.perf_counter()
    limit = INF if time_limit_s is None else float(time_limit_s)
    cap = _Cap(t0 + limit)
    if not by_time:
        iterations, evaluations = scaled_budget(inst.n_requests, int(iterations), int(evaluations))
    budget = _Budget(None if by_time else int(iterations), None if by_time else int(evaluations), limit, search_fraction)
    rng = np.random.default_rng(seed)
    if speeds is None:
        speeds = "discrete" if inst.n_requests <= 20 else "continuous"
    if exact_during_search is None:
        exact_during_search = inst.n_requests <= 12
    timer = _ExactTimer(inst, speeds, cap, budget.evaluations)
    on_improve = timer if exact_during_search else None
    best, pool, mode, used = _search_routes(inst, budget, cap, rng, margin_s, on_improve)
    if best.unserved:
        names = [inst.request_ids[r] for r in sorted(best.unserved)]
        return ScheduleResult(
            status="no_solution",
            schedule=None,
            solve_time_s=time.perf_counter() - t0,
            solver="heuristic",
            message=(
                f"no route set serves requests {names} with the {inst.n_vessels} vessels "
                f"(waits <= w_max, capacity, {mode})"
            ),
            stopped_by=_stopped_by(budget, cap),
        )
    if exact_during_search and mode != "delays allowed":
        # small instances: the optimum may trade a delay for distance; search that side too
        dmodel = RouteModel(inst, allow_delay=True)
        n_it, secs = budget.phase(1.0, used)
        secs = max(0.05, secs - (time.perf_counter() - t0))
        _, dpool = _run_lns(dmodel, secs, rng, n_it, cap, on_improve=on_improve)
        pool = pool + dpool
    candidates = [best] + [s for s in pool if s.key() != best.key() and not s.unserved]
    for k, state in enumerate(candidates):
        if k > 0 and (timer.spent() or cap.expired()):
            break
        timer(state)
    n_exact_moves = _exact_phase(inst, timer, rng, cap)
    return _heuristic_result(inst, timer, best, mode, n_exact_moves, time.perf_counter() - t0, _stopped_by(budget, cap))


def scaled_budget(n_requests: int, iterations: int, evaluations: int) -> tuple[int, int]:
    """The (iterations, evaluations) :func:`solve_heuristic` spends on ``n_requests`` requests.

    The budget is meant for ``BUDGET_REFERENCE_REQUESTS`` (n_ref) requests and is used as
    given below ``BUDGET_SCALED_FROM_REQUESTS``. From there on, with f = n_ref / n: ``round(f x iterations)`` iterations (one
    iteration's insertions cost about n times as much) and ``max(min(2, evaluations), round(f^3 x
    evaluations))`` exact timings (at least 2, or the budget's own if it is smaller) (one timing's MILP has about n^2 berth-order binaries
    and its root solve grows faster still: 0.4 s for the busy port's 24 requests, ~8 s for
    60), so that the work, and with it the schedule, depends on the instance and seed
    only and fits well inside the default cap of a generated port
    (:func:`waterborne.scenario.generate.heuristic_time_cap`).
    """
    n_ref = BUDGET_REFERENCE_REQUESTS
    if n_requests < BUDGET_SCALED_FROM_REQUESTS:
        return iterations, evaluations
    f = n_ref / n_requests
    return max(1, int(round(f * iterations))), max(min(2, evaluations), int(round(f**3 * evaluations)))


def _check_budget(time_limit_s: float | None, iterations: int | None, evaluations: int | None) -> bool:
    """Refuse a bad limit or budget (WaterborneError); True when the search goes by time."""
    by_time = iterations is None or evaluations is None
    if by_time and time_limit_s is None:
        raise WaterborneError("solve_heuristic: without an iteration and evaluation budget a time limit is needed")
    if time_limit_s is not None and not (time_limit_s > 0):
        raise WaterborneError(f"time_limit_s: expected a positive number of seconds, got {time_limit_s}")
    for name, val in (("iterations", iterations), ("evaluations", evaluations)):
        if not by_time and (isinstance(val, bool) or int(val) != val or val < 1):
            raise WaterborneError(f"{name}: expected a positive whole number, got {val!r}")
    return by_time


def _stopped_by(budget: _Budget, cap: _Cap) -> str:
    return "time_limit" if budget.by_time or cap.hit else "budget"


def _search_routes(inst, budget: _Budget, cap: _Cap, rng, margin_s, on_improve):
    """Step (1): the LNS over routes (:func:`lns_routes`) with the due times hard.

    First with the margin kept before the due times, for 70 % of the search (iterations or
    time, ``budget``); requests left unserved then lose their margin and the search goes
    on (up to 85 % of the iterations; by time: to the end of the search time); if some are
    still unserved, delays up to d_max are allowed (7.12), a new search with the
    iterations left (by time: ``search_fraction`` of the time left). Returns (best state,
    pool of distinct route sets by proxy cost, mode in words, iterations used).
    """
    t0 = time.perf_counter()
    margin = margin_s if margin_s is not None else 2.0 * inst.berth_interval_s
    model = RouteModel(inst, allow_delay=False, margin_s=margin)
    n_it, secs = budget.phase(0.7)
    best, pool = _run_lns(model, secs, rng, n_it, cap, on_improve=on_improve)
    used = n_it or 0
    mode = f"due times hard, margin {margin:g} s"
    if best.unserved and margin > 0:
        # requests that cannot keep the margin get their full windows, the search goes on
        n_relaxed = len(best.unserved)
        model.drop_margin(best.unserved)
        n_it, secs = budget.phase(0.85, used, time_share=1.0)
        secs = max(0.05, secs - (time.perf_counter() - t0))
        best, pool2 = _run_lns(model, secs, rng, n_it, cap, on_improve=on_improve, initial=best.routes)
        used += n_it or 0
        pool = sorted({s_.key(): s_ for s_ in pool + pool2}.values(), key=lambda s_: s_.total())
        mode = f"due times hard, margin {margin:g} s ({n_relaxed} requests without margin)"
    if best.unserved:
        log.info("%s: %d requests cannot meet their due times; allowing delays up to d_max", inst.name, len(best.unserved))
        model = RouteModel(inst, allow_delay=True)
        n_it, _ = budget.phase(1.0, used)
        secs = max(0.05, budget.search_fraction * cap.left())
        best, pool = _run_lns(model, secs, rng, n_it, cap, on_improve=on_improve)
        mode = "delays allowed"
    return best, pool, mode, used


def _exact_phase(inst: ITTInstance, timer: _ExactTimer, rng: np.random.Generator, cap: _Cap) -> int:
    """Step (2), second phase: the berth intervals and the sojourn/speed terms are only seen
    by the exact layer, so search around the best exact schedule until the evaluation
    budget (at most ``EXACT_TRIES_PER_EVALUATION`` x the budget moves tried) or the time
    cap: remove 1-3 requests (those that wait or are late with probability 0.7), re-insert
    them (half of them away from their vessel) and time the result (once per distinct
    route set). Returns the moves timed."""
    n_exact_moves = 0
    tries = 0
    max_tries = None if timer.budget is None else EXACT_TRIES_PER_EVALUATION * timer.budget
    xmodel = RouteModel(inst, allow_delay=True)
    while timer.best is not None and not timer.spent() and not cap.expired(0.05):
        if max_tries is not None and tries >= max_tries:
            break
        tries += 1
        cur_res = timer.best
        cur_routes = cur_res.schedule.routes()
        trial = LNSState(xmodel, cur_routes)
        if trial.unserved or any(not xmodel.route_feasible(v, r) for v, r in enumerate(trial.routes)):
            break  # the exact schedule is outside the proxy's model: stop here
        bad = _troubled_requests(inst, cur_res.schedule)
        k = int(rng.integers(1, 4))
        if bad and rng.random() < 0.7:
            pick = [int(x) for x in rng.choice(bad, size=min(k, len(bad)), replace=False)]
        else:
            pick = [int(x) for x in rng.choice(inst.n_requests, size=min(k + 1, inst.n_requests), replace=False)]
        owner = {}
        for v, route in enumerate(trial.routes):
            for nd in route:
                if nd < inst.n_vessels + inst.n_requests:
                    owner[nd - inst.n_vessels] = v
        trial.remove(pick)
        forbid = {r: owner[r] for r in pick if rng.random() < 0.5 and r in owner}
        _recreate(trial, rng, regret=False, deadline=cap, noise=0.2 * rng.random(), forbid=forbid)
        if trial.unserved:
            continue
        n_exact_moves += 1
        timer(trial)
    return n_exact_moves


def _heuristic_result(
    inst: ITTInstance, timer: _ExactTimer, best: LNSState, mode: str, n_exact_moves: int, elapsed: float,
    stopped_by: str,
) -> ScheduleResult:
    """The cheapest exact schedule (vessels in canonical order) costed by (7.1), or
    "no_solution" with the reasons the exact layer gave."""
    how = ("stopped by its budget (depends on the instance and seed only)" if stopped_by == "budget"
           else "stopped by the time limit (the result depends on the machine's speed)")
    res = timer.best
    if res is None:
        reasons = sorted({why for _, r, why in timer.evaluated.values() if r is None})
        return ScheduleResult(
            status="no_solution",
            schedule=None,
            solve_time_s=elapsed,
            solver="heuristic",
            message="routes found, but no timing met every rule: " + " | ".join(reasons[:3]) + f"; {how}",
            stopped_by=stopped_by,
        )
    sched = canonical_vessel_order(inst, res.schedule)
    terms = schedule_cost(inst, sched)
    return ScheduleResult(
        status="feasible",
        schedule=sched,
        objective=terms["total"],
        solve_time_s=elapsed,
        solver="heuristic (LNS routes + speed assignment)",
        cost_terms=terms,
        message=(
            f"{len(timer.evaluated)} route sets timed exactly ({n_exact_moves} in the exact phase, "
            f"{timer.solves} exact timings); best proxy {best.total():.6g}; {mode}; {how}"
        ),
        stopped_by=stopped_by,
    )


__all__ = ["RouteModel", "LNSState", "lns_routes", "scaled_budget", "solve_heuristic"]

"""Real-time speed assignment (7.34)-(7.42): routes fixed, re-decide speeds, times, berth order.

Given each vessel's remaining node list N_v(k), where it stands now (distance left on its
current leg, or being served at a berth) and its load, solve

    min  c3 sum u_l^2 d_l + c4 sum_v (last departure_v - now_v) + c5 sum w + c6 sum d   (7.34)
    s.t. a_next = max(a_i, t_i,min) + s_i + d_l / u_l along every route              (7.35)
         t_min - w <= a,  service end <= t_max + d,  0 <= w <= w_max, 0 <= d <= d_max  (7.36)-(7.38)
         I_ij + I_ji = 1 for nodes i, j of different vessels at one berth             (7.39)
         I_ij = 1  =>  departure_i + T <= a_j                                         (7.40)
         u_min <= u_l <= u_max                                                        (7.41)

with the I_ij the only binaries (7.42). Speeds are continuous by default: the leg's travel
time tau_l = d_l / u_l is the variable and its energy u_l^2 d_l = d_l^3 / tau_l^2 (convex in
tau) is bounded from below by tangent cuts, so the model is an MILP; the reported energy is
evaluated at the chosen speed. ``speeds="discrete"`` instead picks one of the levels (7.21)
per leg with binaries, which makes the result consistent with the scheduling MILP; that is
the exact timing/speed/berth-interval repair of a heuristic's routes.

The matrices are assembled as coordinate arrays and passed to HiGHS in one ``passModel``.
"""

from __future__ import annotations

import logging
import math
import time
from dataclasses import dataclass
from typing import Mapping, NamedTuple, Sequence

import numpy as np

from waterborne.errors import WaterborneError
from waterborne.schedule.backends import HighsBackend, ModelBuilder, highs_lp, new_highs
from waterborne.schedule.instance import START, ITTInstance
from waterborne.schedule.result import Schedule, ScheduleResult, VesselSchedule, Visit, schedule_cost

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class VesselState:
    """Where a vessel stands at ``time_s`` with respect to the first node of its remaining route.

    - sailing (``at_berth=False``): ``remaining_distance_m`` left to that node's berth
      (projected position on the current leg, ch. 7.4.2) and ``remaining_loss_s``, the part
      of the lane's time loss still ahead (braking, corners; 0 in the thesis's model), so
      that the arrival is t + remaining / u + remaining loss;
    - at the berth (``at_berth=True``): it arrived at ``arrival_s``; if ``service_elapsed_s``
      > 0 its service started ``service_elapsed_s`` ago, otherwise it is waiting.
    ``load_teu`` is the load on board on arrival at that node (before its service).
    """

    time_s: float
    remaining_distance_m: float = 0.0
    remaining_loss_s: float = 0.0
    at_berth: bool = False
    arrival_s: float | None = None
    service_elapsed_s: float = 0.0
    load_teu: float = 0.0


def _tangent_points(u_lo: float, u_hi: float, n: int) -> np.ndarray:
    return np.linspace(u_lo, u_hi, n)


class RouteStay(NamedTuple):
    """One stay of a route in the speed-assignment model: ``kind`` "start" (a vessel's start
    node, one column, its departure, as both ``arrival`` and ``service_start``) or "node"."""

    kind: str
    node: int
    arrival: int
    service_start: int
    service_s: float


class LegColumns(NamedTuple):
    """The leg into a stay: ``kind`` "none" (zero length, no columns), "discrete" (``cols``:
    the speed-level binaries) or "continuous" (``cols``: the travel time tau)."""

    kind: str
    distance_m: float
    cols: tuple[int, ...]


@dataclass(frozen=True)
class VesselPlan:
    """One vessel's route in the model: its stays, the leg into each (None for a first stay
    the vessel is already at; a vessel from its start has no leg into the start stay) and
    the state it was built from."""

    vessel: int
    stays: tuple[RouteStay, ...]
    legs: tuple[LegColumns | None, ...]
    state: VesselState | None


class StayPair(NamedTuple):
    """Two stays of different vessels at one berth (7.39)-(7.40): the column of I_ij (``order``,
    1: stay i first), and for each stay the route position k and the node."""

    order: int
    k_i: int
    node_i: int
    k_j: int
    node_j: int


@dataclass(frozen=True)
class SpeedIndex:
    """Where the variables of the speed assignment (7.34)-(7.42) sit among the model's columns
    (:attr:`MilpModel.index`): one :class:`VesselPlan` per route (None for an empty route of a
    vessel under way), the berth-order binaries, and the speed model ("continuous"/"discrete")."""

    plans: tuple[VesselPlan | None, ...]
    pairs: tuple[StayPair, ...]
    speeds: str


@dataclass(frozen=True)
class _SpeedData:
    """What every part of the speed-assignment model reads: node berths, services and windows,
    the speed range [u_lo, u_hi]
    (the level range for discrete speeds), w_max and d_max (infinite with relaxed windows),
    the horizon H bounding every time and the tangent points of the energy cuts."""

    inst: ITTInstance
    speeds: str
    relax_windows: bool
    L: np.ndarray
    s_node: np.ndarray
    rel: np.ndarray
    due: np.ndarray
    lev: np.ndarray
    u_lo: float
    u_hi: float
    wmax: float
    dmax: float
    H: float
    ug: np.ndarray

    @classmethod
    def of(cls, inst: ITTInstance, speeds: str, n_tangents: int, relax_windows: bool) -> _SpeedData:
        """H = horizon + 10 T + (n_nodes + 1) slowest longest legs (x 4 with relaxed windows)."""
        lev = np.asarray(inst.speed_levels_mps, float)
        u_lo, u_hi = inst.speed_range_mps
        if speeds == "discrete":
            u_lo, u_hi = float(lev[0]), float(lev[-1])
        wmax = math.inf if relax_windows else inst.max_wait_s
        dmax = math.inf if relax_windows else inst.max_delay_s
        T = inst.berth_interval_s
        leg_max = float(np.max(inst.distance_m, initial=0.0)) / u_lo + float(np.max(inst.lane_loss, initial=0.0))
        H = inst.horizon_s + 10 * T + leg_max * (inst.n_nodes + 1)
        if relax_windows:
            H *= 4
        return cls(inst, speeds, relax_windows, inst.node_berth, inst.node_service, inst.node_release, inst.node_due,
                   lev, u_lo, u_hi, wmax, dmax, H, _tangent_points(u_lo, u_hi, n_tangents))


def build_speed_assignment(
    inst: ITTInstance,
    routes: Sequence[Sequence[int]],
    state: Sequence[VesselState | None] | None = None,
    *,
    speeds: str = "continuous",
    n_tangents: int = 12,
    relax_windows: bool = False,
    vessels: Sequence[int] | None = None,
):
    """Builder of (7.34)-(7.42): returns the MilpModel (its ``index``, a :class:`SpeedIndex`, maps the columns).

    ``routes[k]`` lists the remaining request nodes of vessel ``vessels[k]`` (default: k);
    ``state[k]`` is its :class:`VesselState`, or None for a vessel at its start berth with a
    free departure time (the initial schedule). ``relax_windows`` drops w_max and d_max.
    A leg between berths a, b takes d / u + ``inst.lane_loss[a, b]`` (the lane's time loss,
    zero in the thesis's model (7.35)); a leg under way takes remaining / u + the state's
    ``remaining_loss_s``. Each route is built by :func:`_route_plan`, then the berth order
    between vessels by :func:`_berth_order`.
    """
    if speeds not in ("continuous", "discrete"):
        raise WaterborneError(f"speeds={speeds!r}: expected 'continuous' or 'discrete'")
    Kr = len(routes)
    vessels = list(range(Kr)) if vessels is None else list(vessels)
    if len(vessels) != Kr:
        raise WaterborneError("assign_speeds: one vessel index per route expected")
    if state is None:
        state = [None] * Kr
    if len(state) != Kr:
        raise WaterborneError(f"assign_speeds: {Kr} routes but {len(state)} states")
    d = _SpeedData.of(inst, speeds, n_tangents, relax_windows)
    mb = ModelBuilder()
    stays: dict[int, list[tuple[int, int, int, float, int]]] = {}  # berth -> (vessel k, a, sig, s, node)
    plans = [_route_plan(d, mb, k, vessels[k], route, st, stays) for k, (route, st) in enumerate(zip(routes, state))]
    pairs = _berth_order(d, mb, stays, vessels)
    return mb.build(SpeedIndex(tuple(plans), tuple(pairs), speeds))


def _route_plan(
    d: _SpeedData, mb: ModelBuilder, k: int, v: int, route: Sequence[int], st: VesselState | None,
    stays: dict[int, list[tuple[int, int, int, float, int]]],
) -> VesselPlan | None:
    """One vessel's route: its stays (:func:`_stay_columns`) and legs (7.35), the sojourn term
    of (7.34), c4 (last departure - start), and the propagated time bounds (:func:`_tighten_chain`).

    From its start (``st`` None) the vessel has a free departure t_v >= t_0; with a state the
    first stay is reached from where the vessel is (:func:`_first_leg_from_state`). Every
    stay is recorded in ``stays`` by berth for the berth order. None for an empty route
    under way.
    """
    inst = d.inst
    w = inst.weights
    route = [int(i) for i in route]
    if not route and st is not None:
        return None
    entries: list[RouteStay] = []
    legs: list[LegColumns | None] = []
    now = inst.start_time_s if st is None else float(st.time_s)
    if st is None:
        t0 = mb.var(f"t[{v}]", inst.start_time_s, d.H)
        entries.append(RouteStay("start", v, t0, t0, 0.0))
        prev = (t0, 0.0, int(inst.start_berth[v]), v)  # sigma column, service, berth, node
        chain = [(t0, t0, 0.0, 0.0, None)]
    else:
        t0, prev, chain = None, None, []
    for node in route:
        if inst.node_kind(node) == START:
            raise WaterborneError(f"route of vessel {inst.vessel_ids[v]} contains a start node")
        a, sg, wait_row = _stay_columns(d, mb, v, node)
        sv = float(d.s_node[node])
        if prev is None:
            leg, link = _first_leg_from_state(d, mb, v, node, st, a, sg, wait_row)
        else:
            leg, link = _route_leg(d, mb, v, prev, node, a)
        legs.append(leg)
        chain.append((a, sg, sv) + link)
        entries.append(RouteStay("node", node, a, sg, sv))
        berth = int(d.L[node])
        stays.setdefault(berth, []).append((k, a, sg, sv, node))
        prev = (sg, sv, berth, node)
    if st is None and route:
        stays.setdefault(int(inst.start_berth[v]), []).append((k, t0, t0, 0.0, v))
    if route:
        mb.cost[prev[0]] += w.c4
        mb.offset += w.c4 * prev[1]
        if t0 is not None:
            mb.cost[t0] -= w.c4
        else:
            mb.offset -= w.c4 * now
    elif t0 is not None:
        mb.hi[t0] = inst.start_time_s
    _tighten_chain(mb, chain, d.wmax)
    return VesselPlan(v, tuple(entries), tuple(legs), st)


def _stay_columns(d: _SpeedData, mb: ModelBuilder, v: int, node: int) -> tuple[int, int, int]:
    """Arrival a, service start sigma and delay of one stay with its windows (7.36)-(7.38):
    a >= t_min - w_max, t_min <= sigma <= t_max + d_max - s, 0 <= w = sigma - a <= w_max
    (priced c5), delay >= sigma + s - t_max in [0, d_max] (priced c6).
    Returns (a, sigma, the wait row)."""
    inst = d.inst
    w = inst.weights
    rel, due, s = d.rel[node], d.due[node], d.s_node[node]
    lo_a = -math.inf if d.relax_windows else rel - d.wmax
    a = mb.var(f"a[{v},{node}]", lo_a, d.H)
    sg = mb.var(f"sigma[{v},{node}]", rel, min(d.H, due + d.dmax - s))
    dl = mb.var(f"delay[{v},{node}]", 0.0, d.dmax, cost=w.c6)
    wait_row = mb.row([(sg, 1.0), (a, -1.0)], 0.0, d.wmax, f"wait[{v},{node}]")
    mb.cost[sg] += w.c5
    mb.cost[a] -= w.c5
    mb.row([(dl, 1.0), (sg, -1.0)], s - due, math.inf, f"delay_def[{v},{node}]")
    return a, sg, wait_row


def _first_leg_from_state(
    d: _SpeedData, mb: ModelBuilder, v: int, node: int, fs: VesselState, a: int, sg: int, wait_row: int
) -> tuple[LegColumns | None, tuple[float, float]]:
    """The first stay of a vessel with a state (ch. 7.4.2).

    At the berth: the arrival is fixed to the state's, and the service start too once
    service began (otherwise sigma >= now); the wait already happened, so its row loses the
    w_max bound; no leg. Under way: a = now + remaining loss + remaining / u (7.35), a leg
    of the remaining distance. Returns (leg, (min travel, fixed lower bound on a)) for the
    time-bound chain.
    """
    if fs.at_berth:
        arr = fs.time_s if fs.arrival_s is None else float(fs.arrival_s)
        mb.lo[a] = mb.hi[a] = arr
        if fs.service_elapsed_s > 0:
            st0 = fs.time_s - fs.service_elapsed_s
            mb.lo[sg] = mb.hi[sg] = st0
        else:
            mb.lo[sg] = max(mb.lo[sg], fs.time_s)
        # already at the berth: windows on the past are not re-decided
        mb.lo[sg] = min(mb.lo[sg], mb.hi[sg])
        mb.r_hi[wait_row] = math.inf
        mb.hi[sg] = max(mb.hi[sg], mb.lo[sg])
        return None, (0.0, mb.lo[a])
    dist = float(fs.remaining_distance_m)
    dep = fs.time_s + float(fs.remaining_loss_s)
    leg = _leg(mb, d.inst, v, -1, node, dist, None, a, dep, 0.0, d.speeds, d.lev, d.ug, d.u_lo, d.u_hi)
    return leg, (0.0, dep + (dist / d.u_hi if dist > 0 else 0.0))


def _route_leg(
    d: _SpeedData, mb: ModelBuilder, v: int, prev: tuple[int, float, int, int], node: int, a: int
) -> tuple[LegColumns, tuple[float, None]]:
    """The leg from the previous stay ``prev`` = (sigma column, service, berth, node) into
    ``node``: a = sigma_prev + s_prev + loss + d / u (7.35), with the lane's time loss on a
    leg of positive length. Returns (leg, (min travel, None)) for the time-bound chain."""
    inst = d.inst
    p_sig, p_s, p_berth, p_node = prev
    b = int(d.L[node])
    dist = float(inst.distance_m[p_berth, b])
    oh = float(inst.lane_loss[p_berth, b]) if dist > 0.0 else 0.0
    leg = _leg(mb, inst, v, p_node, node, dist, p_sig, a, None, p_s + oh, d.speeds, d.lev, d.ug, d.u_lo, d.u_hi)
    return leg, ((dist / d.u_hi if dist > 0 else 0.0) + oh, None)


def _berth_order(
    d: _SpeedData, mb: ModelBuilder, stays: dict[int, list[tuple[int, int, int, float, int]]], vessels: list[int]
) -> list[StayPair]:
    """Berth order between stays of different vessels at one berth (7.39)-(7.40):

        I = 1:  sigma_i + s_i + T <= a_j,     I = 0:  sigma_j + s_j + T <= a_i

    with per-pair big-M from the propagated time bounds, M1 = max(hi(sigma_i) + s_i + T -
    lo(a_j), 0) and likewise M2; I fixed where the bounds allow one order only.
    """
    T = d.inst.berth_interval_s
    pairs = []
    for items in stays.values():
        for x_ in range(len(items)):
            for y_ in range(x_ + 1, len(items)):
                ki, ai, si, svi, ni = items[x_]
                kj, aj, sj, svj, nj = items[y_]
                if ki == kj:
                    continue
                I = mb.binary(f"I[{ni}@{vessels[ki]},{nj}@{vessels[kj]}]")
                M1 = max(mb.hi[si] + svi + T - mb.lo[aj], 0.0)
                M2 = max(mb.hi[sj] + svj + T - mb.lo[ai], 0.0)
                if mb.lo[si] + svi + T > mb.hi[aj] + 1e-9:
                    mb.hi[I] = 0.0  # i cannot come first
                if mb.lo[sj] + svj + T > mb.hi[ai] + 1e-9:
                    mb.lo[I] = 1.0  # j cannot come first
                mb.row([(si, 1.0), (aj, -1.0), (I, M1)], -math.inf, M1 - svi - T)
                mb.row([(sj, 1.0), (ai, -1.0), (I, -M2)], -math.inf, -svj - T)
                pairs.append(StayPair(I, ki, ni, kj, nj))
    return pairs


def _tighten_chain(mb: ModelBuilder, chain: list, wmax: float) -> None:
    """Propagate time bounds along one route: forward earliest, backward latest (valid bounds).

    ``chain`` entries: (a col, sigma col, service s, min travel into the node from the
    previous departure, fixed lower bound on the arrival or None). The start node has
    a col == sigma col.
    """
    prev = None
    for a, sg, s, mt, fixed in chain:
        lb = fixed if fixed is not None else (mb.lo[prev[1]] + prev[2] + mt if prev is not None else -math.inf)
        if a != sg:
            mb.lo[a] = max(mb.lo[a], lb)
            mb.lo[sg] = max(mb.lo[sg], mb.lo[a])
            mb.lo[a] = max(mb.lo[a], mb.lo[sg] - wmax)
            mb.hi[a] = min(mb.hi[a], mb.hi[sg])
        prev = (a, sg, s)
    for k in range(len(chain) - 2, -1, -1):
        a1, sg1, s1, mt1, fixed1 = chain[k + 1]
        if fixed1 is not None:
            continue
        a0, sg0, s0, _, _ = chain[k]
        mb.hi[sg0] = min(mb.hi[sg0], mb.hi[a1] - s0 - mt1)
        if a0 != sg0:
            mb.hi[a0] = min(mb.hi[a0], mb.hi[sg0])


def _leg(mb, inst, v, i, j, dist, prev_sig, a_col, fixed_dep, prev_s, speeds, lev, ug, u_lo, u_hi):
    """One leg into node j, a_j = departure + tau (7.35); returns its :class:`LegColumns` for decoding.

    Discrete speeds (7.21): one binary per level, tau = sum_r (d / u_r) b_r, energy
    c3 sum_r u_r^2 d b_r. Continuous (7.41): tau in [d / u_hi, d / u_lo] and the energy
    e >= d^3 / tau^2 (= u^2 d) by tangent cuts at the points ``ug``, priced c3.
    """
    w = inst.weights
    if dist <= 0.0:
        if prev_sig is None:
            mb.row([(a_col, 1.0)], fixed_dep, fixed_dep)
        else:
            mb.row([(a_col, 1.0), (prev_sig, -1.0)], prev_s, prev_s)
        return LegColumns("none", dist, ())
    if speeds == "discrete":
        cols = [mb.binary(f"b[{v},{j},{r}]", w.c3 * u * u * dist) for r, u in enumerate(lev)]
        mb.row([(c, 1.0) for c in cols], 1.0, 1.0)
        terms = [(a_col, 1.0)] + [(c, -dist / u) for c, u in zip(cols, lev)]
        if prev_sig is None:
            mb.row(terms, fixed_dep, fixed_dep)
        else:
            mb.row(terms + [(prev_sig, -1.0)], prev_s, prev_s)
        return LegColumns("discrete", dist, tuple(cols))
    tau = mb.var(f"tau[{v},{j}]", dist / u_hi, dist / u_lo)
    e = mb.var(f"energy[{v},{j}]", 0.0, math.inf, cost=w.c3)
    # tangents of g(tau) = d^3 / tau^2 at tau_k = d / u_k:  e >= g(tau_k) + g'(tau_k)(tau - tau_k)
    for u in ug:
        tk = dist / u
        g = dist ** 3 / tk ** 2
        gp = -2.0 * dist ** 3 / tk ** 3
        mb.row([(e, 1.0), (tau, -gp)], g - gp * tk, math.inf)
    if prev_sig is None:
        mb.row([(a_col, 1.0), (tau, -1.0)], fixed_dep, fixed_dep)
    else:
        mb.row([(a_col, 1.0), (tau, -1.0), (prev_sig, -1.0)], prev_s, prev_s)
    return LegColumns("continuous", dist, (tau,))


def decode_schedule(inst: ITTInstance, model, x: np.ndarray, routes, state) -> Schedule:
    """The :class:`Schedule` of a solution ``x`` of the speed-assignment ``model``.

    One entry per fleet vessel; a vessel without a plan stays at its start node.
    """
    lev = np.asarray(inst.speed_levels_mps, float)
    q = inst.node_load
    out = {}
    for p in model.index.plans:
        if p is None:
            continue
        v = p.vessel
        st = p.state
        visits = []
        if st is None:
            t0 = float(x[p.stays[0].arrival])
            visits.append(Visit(node=v, arrival_s=t0, service_start_s=t0, departure_s=t0))
            load = 0.0
            nodes = p.stays[1:]
        else:
            t = float(st.time_s)
            visits.append(Visit(node=v, arrival_s=t, service_start_s=t, departure_s=t))
            load = float(st.load_teu)
            nodes = p.stays
        for (_kind, node, a, sg, sv), leg in zip(nodes, p.legs):
            speed = None
            if leg is not None:
                kind, dist, cols = leg
                if kind == "discrete":
                    r = int(np.argmax([x[c] for c in cols]))
                    speed = float(lev[r])
                elif kind == "continuous":
                    speed = dist / float(x[cols[0]])
            arr, st_ = float(x[a]), float(x[sg])
            visits.append(Visit(node, arr, st_, st_ + sv, load, speed))
            load += float(q[node])
        out[v] = VesselSchedule(vessel=v, visits=tuple(visits))
    vs_all = []
    for v in range(inst.n_vessels):
        if v in out:
            vs_all.append(out[v])
        else:
            t0 = inst.start_time_s
            vs_all.append(VesselSchedule(v, (Visit(v, t0, t0, t0),)))
    return Schedule(vessels=tuple(vs_all))


#: The LP/MILP backend of the speed assignment (also used by the heuristic's fixed-order variant).
BACKEND = HighsBackend()


def solve_by_branching(
    model, node_limit: int = 4000, incumbent: tuple[float, np.ndarray] | None = None
) -> tuple[str, np.ndarray | None, float | None, int]:
    """Depth-first branch-and-bound over the model's binaries with one warm HiGHS LP.

    The speed assignment has few binaries (the berth orders I_ij) and its LP relaxation is
    often integral already, so re-solving one LP with changed column bounds (dual simplex
    hot start) is much cheaper than a general MIP solve. Returns
    (status, x, objective, nodes); status "optimal", "infeasible" or "node_limit".
    """
    import highspy

    h = new_highs()
    lp = highs_lp(model)
    h.passModel(lp)
    ints = np.flatnonzero(model.integrality).astype(np.int32)
    lo0, hi0 = model.col_lo[ints].copy(), model.col_hi[ints].copy()
    S = highspy.HighsModelStatus
    best, best_x = (math.inf, None) if incumbent is None else (float(incumbent[0]), incumbent[1])
    stack = [(lo0, hi0)]
    nodes = 0
    while stack:
        if nodes >= node_limit:
            return "node_limit", best_x, (best if best_x is not None else None), nodes
        lo, hi = stack.pop()
        nodes += 1
        if ints.size:
            h.changeColsBounds(int(ints.size), ints, lo, hi)
        h.run()
        if h.getModelStatus() != S.kOptimal:
            continue
        obj = float(h.getInfo().objective_function_value)
        if obj >= best - 1e-9 * max(1.0, abs(best)):
            continue
        x = np.asarray(h.getSolution().col_value, float)
        if not ints.size:
            return "optimal", x, obj, nodes
        xi = x[ints]
        frac = np.abs(xi - np.round(xi))
        k = int(np.argmax(frac))
        if frac[k] <= 1e-6:
            best, best_x = obj, x
            continue
        down_hi = hi.copy()
        down_hi[k] = 0.0
        up_lo = lo.copy()
        up_lo[k] = 1.0
        if xi[k] >= 0.5:  # explore the nearer side first (pushed last)
            stack.append((lo, down_hi))
            stack.append((up_lo, hi))
        else:
            stack.append((up_lo, hi))
            stack.append((lo, down_hi))
    if best_x is None:
        return "infeasible", None, None, nodes
    return "optimal", best_x, best, nodes


def _solve(model, time_limit_s, incumbent=None):
    """Own branching for few binaries (the I_ij); HiGHS MIP for many or past the node limit."""
    from waterborne.schedule.backends import MilpSolution

    t0 = time.perf_counter()
    if model.n_integer > 24:
        return BACKEND.solve(model, time_limit_s, 1e-6, None if incumbent is None else incumbent[1])
    status, x, obj, nodes = solve_by_branching(model, incumbent=incumbent)
    if status in ("optimal", "infeasible"):
        return MilpSolution(status, x, obj, obj, 0.0 if x is not None else None, time.perf_counter() - t0,
                            "highs-lp-bnb", f"{status}, {nodes} LP nodes")
    return BACKEND.solve(model, time_limit_s, 1e-6)


def order_hint(schedule: Schedule) -> dict[int, float]:
    """The ``order_hint`` of :func:`assign_speeds` from a schedule: per node the time of its stay
    (the arrival; a start node's departure)."""
    hint = {}
    for vs in schedule.vessels:
        if vs.visits:
            hint[vs.visits[0].node] = vs.visits[0].departure_s
        hint.update({v.node: v.arrival_s for v in vs.visits[1:]})
    return hint


def _fix_far_orders(model, hint: Mapping[int, float], window_s: float) -> int:
    """Fix I_ij (7.39)-(7.40) to the hinted order where the hinted times differ by > window_s
    (unless the model's bounds already exclude that order); returns how many were fixed."""
    n = 0
    for I, _ki, ni, _kj, nj in model.index.pairs:
        ti, tj = hint.get(ni), hint.get(nj)
        if ti is None or tj is None or abs(ti - tj) <= window_s:
            continue
        val = 1.0 if ti < tj else 0.0  # I = 1: stay i first
        if model.col_lo[I] <= val <= model.col_hi[I]:
            model.col_lo[I] = model.col_hi[I] = val
            n += 1
    return n


def assign_speeds(
    inst: ITTInstance,
    routes: Sequence[Sequence[int]],
    state: Sequence[VesselState | None] | None = None,
    *,
    speeds: str = "continuous",
    vessels: Sequence[int] | None = None,
    time_limit_s: float | None = 5.0,
    n_tangents: int = 12,
    tighten: bool = True,
    order_hint: Mapping[int, float] | None = None,
    order_window_s: float | None = None,
) -> ScheduleResult:
    """Solve (7.34)-(7.42) for fixed routes; see :func:`build_speed_assignment` for arguments.

    Returns a :class:`ScheduleResult`; its schedule has one entry per fleet vessel (vessels
    without a route stay at their start). With a ``state`` the first visit of a vessel
    stands for its position at ``state.time_s``, not for a berth stay. If the windows
    cannot be kept (a vessel already too late), the problem is solved again without
    w_max/d_max and the result says so in ``message`` (status stays "optimal"/"feasible").

    Rolling berth order (beyond the thesis, for many requests): with ``order_hint`` (a time
    per node, e.g. the arrivals of the previous real-time schedule; a start node's is its
    departure) and ``order_window_s``, the binary I_ij of (7.39)-(7.40) of two stays whose
    hinted times differ by more than the window is fixed to the hinted order; only the
    stays close in time are re-decided. Not exact; if the fixed problem has no solution it
    is solved again with every order free. The result's ``model_size["fixed_orders"]``
    counts the fixed binaries.
    """
    t0 = time.perf_counter()
    kw = dict(speeds=speeds, n_tangents=n_tangents, vessels=vessels)
    fixed = [0]

    def build(inst_x, **extra):
        model = build_speed_assignment(inst_x, routes, state, **kw, **extra)
        if order_hint is not None and order_window_s is not None:
            fixed[0] = _fix_far_orders(model, order_hint, float(order_window_s))
        return model

    model = sol = None
    if tighten and (inst.max_wait_s > 0 or inst.max_delay_s > 0):
        # exact window tightening as in solve_milp: (A) no wait / no delay gives UB; every
        # better schedule has c5 w_i, c6 d_i <= UB - LB (LB: LP with c5 = c6 = 0); (B) re-solve
        # with w_max, d_max cut to that, starting from (A)'s solution (same columns).
        from dataclasses import replace

        model_a = build(inst.with_settings(max_wait_s=0.0, max_delay_s=0.0))
        sol_a = _solve(model_a, time_limit_s)
        if sol_a.status == "optimal":
            w = inst.weights
            lp = build(inst.with_settings(weights=replace(w, c5=0.0, c6=0.0)))
            lp.integrality = np.zeros_like(lp.integrality)
            lb_sol = BACKEND.solve(lp)
            if lb_sol.status == "optimal":
                gap = max(float(sol_a.objective) - float(lb_sol.objective), 0.0)
                wcap = inst.max_wait_s if w.c5 <= 0 else min(inst.max_wait_s, gap / w.c5)
                dcap = inst.max_delay_s if w.c6 <= 0 else min(inst.max_delay_s, gap / w.c6)
                if wcap <= 1e-9 and dcap <= 1e-9:
                    model, sol = model_a, sol_a
                else:
                    model = build(inst.with_settings(max_wait_s=wcap, max_delay_s=dcap))
                    sol = _solve(model, time_limit_s, incumbent=(float(sol_a.objective), sol_a.x))
    if sol is None:
        model = build(inst)
        sol = _solve(model, time_limit_s)
    msg = ""
    if sol.x is None and sol.status in ("infeasible", "no_solution"):
        model = build(inst, relax_windows=True)
        sol = _solve(model, time_limit_s)
        msg = "windows relaxed: the maximum wait or delay cannot be kept"
        log.info("speed assignment: %s", msg)
    if sol.x is None and order_hint is not None and order_window_s is not None:
        # the hinted orders made it infeasible: every order free again
        return assign_speeds(inst, routes, state, speeds=speeds, vessels=vessels, time_limit_s=time_limit_s,
                             n_tangents=n_tangents, tighten=tighten)
    size = {"columns": model.n_cols, "rows": model.n_rows, "integers": model.n_integer}
    if order_hint is not None and order_window_s is not None:
        size["fixed_orders"] = fixed[0]
    if sol.x is None:
        return ScheduleResult(sol.status, None, None, None, None, time.perf_counter() - t0, "highs/speed", {}, sol.message, size)
    sched = decode_schedule(inst, model, sol.x, routes, state)
    terms = schedule_cost(inst, sched) if state is None or all(s is None for s in state) else {}
    return ScheduleResult(
        status=sol.status,
        schedule=sched,
        objective=sol.objective,
        bound=sol.bound,
        mip_gap=sol.mip_gap,
        solve_time_s=time.perf_counter() - t0,
        solver=f"highs/speed-{speeds}",
        cost_terms=terms,
        message=msg or sol.message,
        model_size=size,
    )


def planned_state(
    inst: ITTInstance, schedule: Schedule, t_s: float
) -> tuple[ITTInstance, list[list[int]], list[VesselState | None], list[int]]:
    """Where each vessel would be at ``t_s`` if ``schedule`` ran exactly as planned.

    Returns ``(inst_t, routes, states, vessels)`` ready for :func:`assign_speeds`: vessels
    that have not left their start yet get state None and ``inst_t.start_time_s = t_s``
    (free departure from then on); vessels on a leg get the remaining distance pro rata of
    the leg's time; vessels at a berth get their arrival and elapsed service. Vessels that
    have finished are left out. The closed loop replaces the "as planned" position by the
    measured projection onto the route (7.33).
    """
    L = inst.node_berth
    routes: list[list[int]] = []
    states: list[VesselState | None] = []
    vessels: list[int] = []
    for vs in schedule.vessels:
        if not vs.used or vs.visits[-1].departure_s <= t_s:
            continue
        visits = vs.visits
        if t_s < visits[0].departure_s:
            routes.append([v.node for v in visits[1:]])
            states.append(None)
            vessels.append(vs.vessel)
            continue
        load = 0.0
        for k in range(1, len(visits)):
            prev, cur = visits[k - 1], visits[k]
            if t_s < cur.arrival_s:  # on the leg prev -> cur
                d = float(inst.distance_m[L[prev.node], L[cur.node]])
                loss = float(inst.lane_loss[L[prev.node], L[cur.node]])
                frac = (cur.arrival_s - t_s) / max(cur.arrival_s - prev.departure_s, 1e-9)
                states.append(VesselState(time_s=t_s, remaining_distance_m=d * frac, remaining_loss_s=loss * frac,
                                          load_teu=load))
                routes.append([v.node for v in visits[k:]])
                vessels.append(vs.vessel)
                break
            if t_s < cur.departure_s:  # at the berth of cur
                elapsed = max(0.0, t_s - cur.service_start_s)
                states.append(
                    VesselState(time_s=t_s, at_berth=True, arrival_s=cur.arrival_s, service_elapsed_s=elapsed, load_teu=load)
                )
                routes.append([v.node for v in visits[k:]])
                vessels.append(vs.vessel)
                break
            load += float(inst.node_load[cur.node])
    return inst.with_settings(start_time_s=float(t_s)), routes, states, vessels

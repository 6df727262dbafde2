"""Real-time speed assignment (7.34)-(7.42): routes fixed, re-decide speeds, times, berth order.

Given each vessel's remaining node list N_v(k), where it stands now (distance left on its
current leg, or being served at a berth) and its load, solve

    min  c3 sum u_l^2 d_l + c4 sum_v (last departure_v - now_v) + c5 sum w + c6 sum d   (7.34)
    s.t. a_next = delta_i + d_l / u_l,  delta_i = max(a_i, t_i,min) + s_i             (7.35)
         t_min - w <= a,  service end <= t_max + d,  0 <= w <= w_max, 0 <= d <= d_max  (7.36)-(7.38)
         I_ij + I_ji = 1 for nodes i, j of different vessels at one berth             (7.39)
         I_ij = 1  =>  delta_i + T <= a_j                                             (7.40)
         u_min <= u_l <= u_max                                                        (7.41)

with the I_ij the only binaries (7.42). That is ``inst.waiting = "arrival-only"``, the
thesis. With ``"free"`` (default) waiting is a decision: delta_i >= sigma_i + s_i (the vessel
may stay at the berth after its service) and a_next >= delta_i + d_l / u_l (it may hold
before the berth, outside its zone); a leg between two stays at one berth still takes no
time, a_next = delta_i. Holding costs nothing but what it adds to the sojourn (c4), so a
vessel never waits on arrival (w = 0, a = sigma: the hold is no dearer and frees the berth)
except at the berth it is at now, where the wait keeps its price c5 (and w_max does not
apply, it happened already). A departure column delta_i exists only where
it can matter: before a zero-length leg and at the berth the vessel is at now (delta >=
now); elsewhere delta_i = sigma_i + s_i loses nothing, since an earlier departure only
loosens the next leg (the hold absorbs it) and the berth order rows, and c4 reads only the
last departure. Speeds are continuous by default: the leg's travel
time tau_l = d_l / u_l is the variable and its energy u_l^2 d_l = d_l^3 / tau_l^2 (convex in
tau) is bounded from below by tangent cuts, so the model is an MILP; the reported energy is
evaluated at the chosen speed. ``speeds="discrete"`` instead picks one of the levels (7.21)
per leg with binaries, which makes the result consistent with the scheduling MILP; that is
the exact timing/speed/berth-interval repair of a heuristic's routes.

Where the berth zones set T (``inst.zone_exit_m`` = ell > 0, the exit length along the lanes), T
counts the first vessel's exit from the zone at the top speed u_max; a leaver at u takes
ell / u - ell / u_max longer (an upper bound: it reaches the lower speed sooner), so (7.40) reads

    I_ij = 1  =>  delta_i + T + ell tau_l / d_l - ell / u_max <= a_j                  (7.40')

with tau_l, d_l the leg leaving stay i (linear in tau; per level for discrete speeds), and a vessel
that has left a berth and is still e metres inside its zone keeps every other vessel's stay there
behind it: a_j >= now + T - ell / u_max + e tau / d of its current leg (:func:`_leaving_now`).
Without it a slack leg left at 2.6 m/s, 84 s in the zone against the 48.5 s of T, and the next
vessel, on plan, found the zone held and turned off to a holding point.

The matrices are assembled as coordinate arrays and passed to HiGHS in one ``passModel``.

:func:`assign_speeds` always returns a schedule for valid input: when the problem has no
solution it frees the hinted berth orders, then drops w_max/d_max, and when the solver
still returns nothing it returns :func:`fallback_plan` (``ScheduleResult.relaxed`` says which).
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
    A sailing vessel still inside the zone of the berth it has just left (``zone_berth``, a berth
    index) has ``zone_exit_m`` to sail until it is out; the other vessels' stays at that berth
    wait for it (:func:`_leaving_now`).
    """

    time_s: float
    remaining_distance_m: float = 0.0
    remaining_loss_s: float = 0.0
    at_berth: bool = False
    arrival_s: float | None = None
    service_elapsed_s: float = 0.0
    load_teu: float = 0.0
    zone_berth: int | None = None
    zone_exit_m: float = 0.0


def _tangent_points(u_lo: float, u_hi: float, n: int) -> np.ndarray:
    return np.linspace(u_lo, u_hi, n)


class RouteStay(NamedTuple):
    """One stay of a route in the speed-assignment model: ``kind`` "start" (a vessel's start
    node, one column, its departure, as ``arrival``, ``service_start`` and ``departure``) or
    "node". ``departure`` is the column of delta_i (free waiting: before a zero-length leg or
    at the berth the vessel is at now), -1 where delta_i = sigma_i + s_i."""

    kind: str
    node: int
    arrival: int
    service_start: int
    service_s: float
    departure: int = -1

    @property
    def dep(self) -> tuple[int, float]:
        """(column, offset) of the departure: delta_i = x[column] + offset."""
        return (self.departure, 0.0) if self.departure >= 0 else (self.service_start, self.service_s)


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
    free: bool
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
        return cls(inst, speeds, relax_windows, inst.free_waiting, inst.node_berth, inst.node_service,
                   inst.node_release, inst.node_due, lev, u_lo, u_hi, wmax, dmax, H,
                   _tangent_points(u_lo, u_hi, n_tangents))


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
    ``remaining_loss_s``. With ``inst.waiting = "free"`` departures and holds are decisions
    (module docstring). Each route is built by :func:`_route_plan`, then the berth order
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
    stays: dict[int, list[tuple[int, int, int, float, int]]] = {}  # berth -> (vessel k, a, dep col, dep off, node)
    exits: dict[tuple[int, int], LegColumns] = {}  # (vessel k, node) -> the leg leaving that stay
    plans = [_route_plan(d, mb, k, vessels[k], route, st, stays, exits) for k, (route, st) in enumerate(zip(routes, state))]
    pairs = _berth_order(d, mb, stays, vessels, exits)
    _leaving_now(d, mb, plans, state, stays)
    return mb.build(SpeedIndex(tuple(plans), tuple(pairs), speeds))


def _exit_terms(d: _SpeedData, leg: LegColumns | None, length_m: float | None = None) -> tuple[list, float, float]:
    """The exit time of (7.40') beyond T on ``leg`` (None: no leg, no term): ell_e tau / d - ell / u_max
    as (terms, constant, largest value), ell_e = ``length_m`` (default ell) capped at the leg's length
    (by default ell itself is capped, so the term is never negative: a short leg adds nothing at u_max)."""
    ell = float(d.inst.zone_exit_m)
    if ell <= 0.0 or leg is None or leg.kind == "none" or leg.distance_m <= 0.0:
        return [], 0.0, 0.0
    e = min(ell if length_m is None else float(length_m), leg.distance_m)
    const = -(e if length_m is None else ell) / d.u_hi
    if leg.kind == "discrete":
        terms = [(c, e / float(u)) for c, u in zip(leg.cols, d.lev)]
    else:
        terms = [(leg.cols[0], e / leg.distance_m)]
    return terms, const, max(e / d.u_lo + const, 0.0)


def _leaving_now(d: _SpeedData, mb: ModelBuilder, plans, state, stays) -> None:
    """A vessel still ``zone_exit_m`` = e inside the zone of the berth it left (``zone_berth``) holds
    that zone until it is out: every other vessel's stay j there has
    a_j >= now + T - ell / u_max + e tau / d (its current leg, tau = d / u)."""
    T = d.inst.berth_interval_s
    for k, (p, st) in enumerate(zip(plans, state)):
        if p is None or st is None or st.zone_berth is None or st.zone_exit_m <= 0.0 or not p.legs:
            continue
        terms, const, _ = _exit_terms(d, p.legs[0], st.zone_exit_m)
        if not terms:
            continue
        for kj, aj, _, _, _ in stays.get(int(st.zone_berth), []):
            if kj != k:
                mb.row([(aj, 1.0)] + [(c, -x) for c, x in terms], float(st.time_s) + T + const, math.inf)


def _route_plan(
    d: _SpeedData, mb: ModelBuilder, k: int, v: int, route: Sequence[int], st: VesselState | None,
    stays: dict[int, list[tuple[int, int, int, float, int]]], exits: dict[tuple[int, int], LegColumns],
) -> VesselPlan | None:
    """One vessel's route: its stays (:func:`_stay_columns`) and legs (7.35), the sojourn term
    of (7.34), c4 (last departure - start), and the propagated time bounds (:func:`_tighten_chain`).

    From its start (``st`` None) the vessel has a free departure t_v >= t_0; with a state the
    first stay is reached from where the vessel is (:func:`_first_leg_from_state`). Every
    stay is recorded in ``stays`` by berth for the berth order, with its departure (column,
    offset), and the leg leaving it in ``exits`` ((k, node) -> leg). None for an empty route under way.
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
        entries.append(RouteStay("start", v, t0, t0, 0.0, t0))
        prev = (t0, 0.0, int(inst.start_berth[v]), v)  # departure column, offset, berth, node
        chain = [(t0, t0, 0.0, 0.0, None, t0, 0.0)]
    else:
        t0, prev, chain = None, None, []
    for pos, node in enumerate(route):
        if inst.node_kind(node) == START:
            raise WaterborneError(f"route of vessel {inst.vessel_ids[v]} contains a start node")
        berth = int(d.L[node])
        here_now = prev is None and st.at_berth
        # free waiting: a departure column where a zero-length leg follows or the vessel is at the berth now
        own_dep = d.free and (here_now or (pos + 1 < len(route) and int(d.L[route[pos + 1]]) == berth))
        a, sg, wait_row, dep_col = _stay_columns(d, mb, v, node, own_dep, not d.free or here_now)
        sv = float(d.s_node[node])
        if prev is None:
            leg, link = _first_leg_from_state(d, mb, v, node, st, a, sg, wait_row, dep_col)
        else:
            leg, link = _route_leg(d, mb, v, prev, node, a)
            exits[(k, prev[3])] = leg
        stay = RouteStay("node", node, a, sg, sv, dep_col)
        legs.append(leg)
        chain.append((a, sg, sv) + link + stay.dep)
        entries.append(stay)
        stays.setdefault(berth, []).append((k, a) + stay.dep + (node,))
        prev = stay.dep + (berth, node)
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


def _stay_columns(
    d: _SpeedData, mb: ModelBuilder, v: int, node: int, own_dep: bool = False, may_wait: bool = True
) -> tuple[int, int, int, int]:
    """Arrival a, service start sigma and delay of one stay with its windows (7.36)-(7.38):
    a >= t_min - w_max, t_min <= sigma <= t_max + d_max - s, 0 <= w = sigma - a <= w_max
    (priced c5), delay >= sigma + s - t_max in [0, d_max] (priced c6); with ``own_dep`` the
    departure delta >= sigma + s (free waiting). Without ``may_wait`` w = 0: with free
    waiting a vessel holds outside the berth rather than wait in it (holding costs nothing
    and frees the berth, so a = sigma loses nothing), except at the berth it is at now.
    Returns (a, sigma, the wait row, the departure column or -1)."""
    inst = d.inst
    w = inst.weights
    rel, due, s = d.rel[node], d.due[node], d.s_node[node]
    lo_a = -math.inf if d.relax_windows else rel - d.wmax
    a = mb.var(f"a[{v},{node}]", lo_a, d.H)
    sg = mb.var(f"sigma[{v},{node}]", rel, min(d.H, due + d.dmax - s))
    dl = mb.var(f"delay[{v},{node}]", 0.0, d.dmax, cost=w.c6)
    wait_row = mb.row([(sg, 1.0), (a, -1.0)], 0.0, d.wmax if may_wait else 0.0, f"wait[{v},{node}]")
    if may_wait:
        mb.cost[sg] += w.c5
        mb.cost[a] -= w.c5
    mb.row([(dl, 1.0), (sg, -1.0)], s - due, math.inf, f"delay_def[{v},{node}]")
    dep = -1
    if own_dep:
        dep = mb.var(f"delta[{v},{node}]", -math.inf, d.H)  # lower bounds: the row and _tighten_chain
        mb.row([(dep, 1.0), (sg, -1.0)], s, math.inf, f"departure[{v},{node}]")
    return a, sg, wait_row, dep


def _first_leg_from_state(
    d: _SpeedData, mb: ModelBuilder, v: int, node: int, fs: VesselState, a: int, sg: int, wait_row: int,
    dep: int = -1,
) -> tuple[LegColumns | None, tuple[float, float]]:
    """The first stay of a vessel with a state (ch. 7.4.2).

    At the berth: the arrival is fixed to the state's, and the service start too once
    service began (otherwise sigma >= now); the wait already happened, so its row loses the
    w_max bound; no leg; with free waiting the departure delta >= now (a service that has
    ended does not leave in the past). Under way: a = now + remaining loss + remaining / u
    (7.35) (a >= that with free waiting: the vessel may hold), a leg of the remaining
    distance. Returns (leg, (min travel, fixed lower bound on a)) for the time-bound chain.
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
        if dep >= 0:
            mb.lo[dep] = max(mb.lo[dep], fs.time_s)
        return None, (0.0, mb.lo[a])
    dist = float(fs.remaining_distance_m)
    depart = fs.time_s + float(fs.remaining_loss_s)
    leg = _leg(mb, d, v, -1, node, dist, None, a, depart, 0.0, d.free)
    return leg, (0.0, depart + (dist / d.u_hi if dist > 0 else 0.0))


def _route_leg(
    d: _SpeedData, mb: ModelBuilder, v: int, prev: tuple[int, float, int, int], node: int, a: int
) -> tuple[LegColumns, tuple[float, None]]:
    """The leg from the previous stay ``prev`` = (departure column, offset, berth, node) into
    ``node``: a = delta_prev + loss + d / u (7.35) (a >= that with free waiting), with the
    lane's time loss on a leg of positive length; a zero-length leg has a = delta_prev.
    Returns (leg, (min travel, None)) for the time-bound chain."""
    inst = d.inst
    p_dep, p_off, p_berth, p_node = prev
    b = int(d.L[node])
    dist = float(inst.distance_m[p_berth, b])
    oh = float(inst.lane_loss[p_berth, b]) if dist > 0.0 else 0.0
    leg = _leg(mb, d, v, p_node, node, dist, p_dep, a, None, p_off + oh, d.free and dist > 0.0)
    return leg, ((dist / d.u_hi if dist > 0 else 0.0) + oh, None)


def _berth_order(
    d: _SpeedData, mb: ModelBuilder, stays: dict[int, list[tuple[int, int, int, float, int]]], vessels: list[int],
    exits: dict[tuple[int, int], LegColumns],
) -> list[StayPair]:
    """Berth order between stays of different vessels at one berth (7.39)-(7.40):

        I = 1:  delta_i + T + x_i <= a_j,     I = 0:  delta_j + T + x_j <= a_i

    (delta_i = sigma_i + s_i where the stay has no departure column; x_i the slower exit of
    (7.40'), :func:`_exit_terms`, 0 without zones) with per-pair big-M from the propagated time
    bounds, M1 = max(hi(delta_i) + T + max x_i - lo(a_j), 0) and likewise M2; I fixed where the
    bounds allow one order only.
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
                xi, ci, mi = _exit_terms(d, exits.get((ki, ni)))
                xj, cj, mj = _exit_terms(d, exits.get((kj, nj)))
                M1 = max(mb.hi[si] + svi + T + mi - mb.lo[aj], 0.0)
                M2 = max(mb.hi[sj] + svj + T + mj - mb.lo[ai], 0.0)
                if mb.lo[si] + svi + T > mb.hi[aj] + 1e-9:
                    mb.hi[I] = 0.0  # i cannot come first
                if mb.lo[sj] + svj + T > mb.hi[ai] + 1e-9:
                    mb.lo[I] = 1.0  # j cannot come first
                mb.row([(si, 1.0), (aj, -1.0), (I, M1)] + xi, -math.inf, M1 - svi - T - ci)
                mb.row([(sj, 1.0), (ai, -1.0), (I, -M2)] + xj, -math.inf, -svj - T - cj)
                pairs.append(StayPair(I, ki, ni, kj, nj))
    return pairs


def _tighten_chain(mb: ModelBuilder, chain: list, wmax: float) -> None:
    """Propagate time bounds along one route: forward earliest, backward latest (valid bounds).

    ``chain`` entries: (a col, sigma col, service s, min travel into the node from the
    previous departure, fixed lower bound on the arrival or None, departure column, its
    offset), the departure delta = x[column] + offset (sigma col and s where the stay has no
    departure column). The start node has a col == sigma col == departure col.
    """
    prev = None
    for a, sg, s, mt, fixed, dc, do in chain:
        lb = fixed if fixed is not None else (mb.lo[prev[0]] + prev[1] + mt if prev is not None else -math.inf)
        if a != sg:
            mb.lo[a] = max(mb.lo[a], lb)
            mb.lo[sg] = max(mb.lo[sg], mb.lo[a])
            mb.lo[a] = max(mb.lo[a], mb.lo[sg] - wmax)
            mb.hi[a] = min(mb.hi[a], mb.hi[sg])
            if dc != sg:
                mb.lo[dc] = max(mb.lo[dc], mb.lo[sg] + s)
        prev = (dc, do)
    for k in range(len(chain) - 2, -1, -1):
        a1, sg1, s1, mt1, fixed1, _, _ = chain[k + 1]
        if fixed1 is not None:
            continue
        a0, sg0, s0, _, _, dc0, do0 = chain[k]
        mb.hi[dc0] = min(mb.hi[dc0], mb.hi[a1] - do0 - mt1)
        if dc0 != sg0:
            mb.hi[sg0] = min(mb.hi[sg0], mb.hi[dc0] - s0)
        if a0 != sg0:
            mb.hi[a0] = min(mb.hi[a0], mb.hi[sg0])


def _leg(mb, d: _SpeedData, v, i, j, dist, prev_dep, a_col, fixed_dep, prev_off, hold: bool = False):
    """One leg into node j, a_j = departure + tau (7.35), a_j >= departure + tau with ``hold``
    (free waiting); returns its :class:`LegColumns` for decoding. The departure is the
    column ``prev_dep`` plus ``prev_off`` (which carries the lane loss), or ``fixed_dep``.

    Discrete speeds (7.21): one binary per level, tau = sum_r (d / u_r) b_r, energy
    c3 sum_r u_r^2 d b_r. Continuous (7.41): tau in [d / u_hi, d / u_lo] and the energy
    e >= d^3 / tau^2 (= u^2 d) by tangent cuts at the points ``d.ug``, priced c3.
    """
    w = d.inst.weights

    def arrival_row(terms, rhs):
        mb.row(terms, rhs, math.inf if hold else rhs)

    if dist <= 0.0:
        if prev_dep is None:
            arrival_row([(a_col, 1.0)], fixed_dep)
        else:
            arrival_row([(a_col, 1.0), (prev_dep, -1.0)], prev_off)
        return LegColumns("none", dist, ())
    if d.speeds == "discrete":
        cols = [mb.binary(f"b[{v},{j},{r}]", w.c3 * u * u * dist) for r, u in enumerate(d.lev)]
        mb.row([(c, 1.0) for c in cols], 1.0, 1.0)
        terms = [(a_col, 1.0)] + [(c, -dist / u) for c, u in zip(cols, d.lev)]
        if prev_dep is None:
            arrival_row(terms, fixed_dep)
        else:
            arrival_row(terms + [(prev_dep, -1.0)], prev_off)
        return LegColumns("discrete", dist, tuple(cols))
    tau = mb.var(f"tau[{v},{j}]", dist / d.u_hi, dist / d.u_lo)
    e = mb.var(f"energy[{v},{j}]", 0.0, math.inf, cost=w.c3)
    # tangents of g(tau) = d^3 / tau^2 at tau_k = d / u_k:  e >= g(tau_k) + g'(tau_k)(tau - tau_k)
    for u in d.ug:
        tk = dist / u
        g = dist ** 3 / tk ** 2
        gp = -2.0 * dist ** 3 / tk ** 3
        mb.row([(e, 1.0), (tau, -gp)], g - gp * tk, math.inf)
    if prev_dep is None:
        arrival_row([(a_col, 1.0), (tau, -1.0)], fixed_dep)
    else:
        arrival_row([(a_col, 1.0), (tau, -1.0), (prev_dep, -1.0)], prev_off)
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
        for stay, leg in zip(nodes, p.legs):
            node, a, sg, sv = stay.node, stay.arrival, stay.service_start, stay.service_s
            speed = None
            if leg is not None:
                kind, dist, cols = leg
                if kind == "discrete":
                    r = int(np.argmax([x[c] for c in cols]))
                    speed = float(lev[r])
                elif kind == "continuous":
                    speed = dist / float(x[cols[0]])
            arr, st_ = float(x[a]), float(x[sg])
            dep = st_ + sv if stay.departure < 0 else max(float(x[stay.departure]), st_ + sv)
            visits.append(Visit(node, arr, st_, dep, load, speed))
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
    (status, x, objective, nodes); status "optimal", "infeasible", "node_limit" or
    "unknown" (some LP ended neither optimal nor infeasible, so nothing is proven).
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
    unsure = False
    while stack:
        if nodes >= node_limit:
            return "node_limit", best_x, (best if best_x is not None else None), nodes
        lo, hi = stack.pop()
        nodes += 1
        if ints.size:
            h.changeColsBounds(int(ints.size), ints, lo, hi)
        h.run()
        ms = h.getModelStatus()
        if ms != S.kOptimal:
            # an LP that ends neither optimal nor infeasible (numerical trouble) leaves its subtree
            # unexplored: optimality is no longer proven
            unsure = unsure or ms != S.kInfeasible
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
    if unsure:
        return "unknown", best_x, (best if best_x is not None else None), nodes
    if best_x is None:
        return "infeasible", None, None, nodes
    return "optimal", best_x, best, nodes


def _solve(model, time_limit_s, incumbent=None, node_limit=None):
    """Own branching for few binaries (the I_ij); HiGHS MIP for many or past the node limit.
    ``node_limit``: HiGHS stops after that many branch-and-bound nodes (``mip_max_nodes``), a
    deterministic work limit beside the time cap; None: the time cap only."""
    from waterborne.schedule.backends import HighsBackend, MilpSolution

    backend = BACKEND
    if node_limit is not None and isinstance(BACKEND, HighsBackend):
        backend = BACKEND.with_node_limit(node_limit)
    t0 = time.perf_counter()
    if model.n_integer > 24:
        return backend.solve(model, time_limit_s, 1e-6, None if incumbent is None else incumbent[1])
    status, x, obj, nodes = solve_by_branching(model, incumbent=incumbent)
    if status in ("optimal", "infeasible"):
        return MilpSolution(status, x, obj, obj, 0.0 if x is not None else None, time.perf_counter() - t0,
                            "highs-lp-bnb", f"{status}, {nodes} LP nodes")
    return backend.solve(model, time_limit_s, 1e-6, x)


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


#: The relaxations :func:`assign_speeds` applies in turn when the problem has no solution, as
#: recorded in ``ScheduleResult.relaxed``: the hinted berth orders freed (or, asked by the
#: caller, that search skipped: "order_hint_skipped"), w_max and d_max dropped, the
#: deterministic :func:`fallback_plan`.
RELAXATIONS = ("order_hint", "order_hint_skipped", "windows", "fallback")


def _safe_solve(model, time_limit_s, incumbent=None, node_limit=None):
    """:func:`_solve`, a solver exception reported as status "error" (the caller relaxes next)."""
    from waterborne.schedule.backends import MilpSolution

    try:
        return _solve(model, time_limit_s, incumbent, node_limit)
    except Exception as exc:  # noqa: BLE001 - solver trouble at run time: the next relaxation decides
        log.error("speed assignment: the solver failed (%s)", exc)
        return MilpSolution("error", None, None, None, None, 0.0, "highs/speed", f"solver failed: {exc}")


def _solve_windows_kept(inst: ITTInstance, build, time_limit_s, tighten: bool, node_limit=None):
    """(7.34)-(7.42) with w_max and d_max kept; returns (model, solution).

    With ``tighten``, exact window tightening as in :func:`~waterborne.schedule.milp.solve_milp`:
    (A) no wait / no delay gives UB; every better schedule has c5 w_i, c6 d_i <= UB - LB
    (LB: the LP with c5 = c6 = 0); (B) re-solve with w_max, d_max cut to that, starting from
    (A)'s solution (same columns). ``build(inst_x, **extra)`` builds the model of ``inst_x``.
    """
    from dataclasses import replace

    if tighten and (inst.max_wait_s > 0 or inst.max_delay_s > 0):
        model_a = build(inst.with_settings(max_wait_s=0.0, max_delay_s=0.0))
        sol_a = _safe_solve(model_a, time_limit_s, node_limit=node_limit)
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
                    return model_a, sol_a
                model = build(inst.with_settings(max_wait_s=wcap, max_delay_s=dcap))
                sol = _safe_solve(model, time_limit_s, incumbent=(float(sol_a.objective), sol_a.x), node_limit=node_limit)
                if sol.x is not None:
                    return model, sol
    model = build(inst)
    return model, _safe_solve(model, time_limit_s, node_limit=node_limit)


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
    node_limit: int | None = None,
    free_orders: bool = True,
) -> ScheduleResult:
    """Solve (7.34)-(7.42) for fixed routes; see :func:`build_speed_assignment` for arguments.

    Returns a :class:`ScheduleResult` with a schedule for every valid input; the schedule
    has one entry per fleet vessel (vessels without a route stay at their start). With a
    ``state`` the first visit of a vessel stands for its position at ``state.time_s``, not
    for a berth stay.

    Rolling berth order (beyond the thesis, for many requests): with ``order_hint`` (a time
    per node, e.g. the arrivals of the previous real-time schedule; a start node's is its
    departure) and ``order_window_s``, the binary I_ij of (7.39)-(7.40) of two stays whose
    hinted times differ by more than the window is fixed to the hinted order; only the
    stays close in time are re-decided. Not exact. ``model_size["fixed_orders"]`` counts the
    fixed binaries of the model that gave the schedule.

    When the problem has no solution, it is relaxed in the order of :data:`RELAXATIONS`,
    each step recorded in the result's ``relaxed`` (and ``message``, and logged):
    "order_hint", the hinted orders freed (every I_ij free again, windows kept);
    "windows", w_max and d_max dropped (the hinted orders fixed again where that has a solution:
    every order does without windows); "fallback", the solver still returned nothing (time
    limit, failure), so the schedule is :func:`fallback_plan` (status "feasible", solver
    "fallback"). The status of a relaxed solve stays "optimal"/"feasible".

    ``node_limit``: HiGHS stops after that many nodes (deterministic; the time limit stays a cap).
    ``free_orders=False``: hinted orders that admit no schedule go to the windows at once
    ("order_hint_skipped"; the ITT loop asks this while the search over every order fails).
    """
    t0 = time.perf_counter()
    kw = dict(speeds=speeds, n_tangents=n_tangents, vessels=vessels)
    hinted = order_hint is not None and order_window_s is not None
    fixed = [0]

    def builder(fix: bool):
        def build(inst_x, **extra):
            model = build_speed_assignment(inst_x, routes, state, **kw, **extra)
            fixed[0] = _fix_far_orders(model, order_hint, float(order_window_s)) if fix else 0
            return model

        return build

    relaxed: list[str] = []
    model, sol = _solve_windows_kept(inst, builder(hinted), time_limit_s, tighten, node_limit)
    if sol.x is None and hinted and not free_orders:
        relaxed.append("order_hint_skipped")
    elif sol.x is None and hinted:
        relaxed.append("order_hint")
        model, sol = _solve_windows_kept(inst, builder(False), time_limit_s, tighten, node_limit)
    if sol.x is None:
        relaxed.append("windows")
        # w_max and d_max dropped, with the hinted berth orders fixed again: without windows every
        # order admits a schedule, and the problem with every order free is a MIP of dozens of
        # binaries that ran into its time limit at every step of a congested hour (the medium port
        # day: 96 % of the run's time in that solve); every order free only if that has no solution
        model = builder(hinted)(inst, relax_windows=True)
        sol = _safe_solve(model, time_limit_s, node_limit=node_limit)
        if sol.x is None and hinted:
            model = builder(False)(inst, relax_windows=True)
            sol = _safe_solve(model, time_limit_s, node_limit=node_limit)
    size = {"columns": model.n_cols, "rows": model.n_rows, "integers": model.n_integer}
    if hinted:
        size["fixed_orders"] = fixed[0]
    if sol.x is None:
        relaxed.append("fallback")
        sched = fallback_plan(inst, routes, state, vessels=vessels, order_hint=order_hint, speeds=speeds)
        status, solver, bound, gap = "feasible", "fallback", None, None
    else:
        sched = decode_schedule(inst, model, sol.x, routes, state)
        status, solver, bound, gap = sol.status, f"highs/speed-{speeds}", sol.bound, sol.mip_gap
    msg = "; ".join(_RELAXED_MESSAGES[r] for r in relaxed)
    if relaxed:
        (log.warning if "fallback" in relaxed else log.info)("speed assignment at t = %.1f s: %s",
                                                             inst.start_time_s, msg)
    terms = schedule_cost(inst, sched) if state is None or all(s is None for s in state) else {}
    return ScheduleResult(
        status=status,
        schedule=sched,
        objective=sol.objective if sol.x is not None else terms.get("total"),
        bound=bound,
        mip_gap=gap,
        solve_time_s=time.perf_counter() - t0,
        solver=solver,
        cost_terms=terms,
        message=msg or sol.message,
        model_size=size,
        relaxed=tuple(relaxed),
    )


_RELAXED_MESSAGES = {
    "order_hint": "hinted berth orders freed: the fixed orders admit no schedule",
    "order_hint_skipped": "hinted berth orders kept: they admit no schedule, and the search over every order found none at the last tries",
    "windows": "windows relaxed: the maximum wait or delay cannot be kept",
    "fallback": "fallback plan: the solver returned no schedule; routes kept, earliest times in the hinted berth order",
}


def fallback_plan(
    inst: ITTInstance,
    routes: Sequence[Sequence[int]],
    state: Sequence[VesselState | None] | None = None,
    *,
    vessels: Sequence[int] | None = None,
    order_hint: Mapping[int, float] | None = None,
    speeds: str = "continuous",
) -> Schedule:
    """A deterministic schedule for fixed routes without a solver, the last resort of :func:`assign_speeds`.

    The routes are kept, each split into blocks (a vessel's consecutive stays at one berth,
    its start stay with them); blocks are placed one at a time, each time the vessel's next
    block with the smallest key: a block at the berth the vessel is at now first, then the
    ``order_hint`` time of its first node (the vessel's earliest arrival where the hint has
    none); ties by vessel. At every berth the stays of different vessels come in that
    order, and each block takes the earliest times forward: the arrival
    a = max(departure + loss + d / u_max, t_min, delta_prev + T) of the stays placed before
    it at that berth by other vessels (7.40); with free waiting the vessel sails the slowest
    speed that makes it and holds before the berth, and stays at a berth after a service
    until the next service there can start, so it never waits on arrival; every service
    starts as soon as it can. Such times always exist with free waiting (the order is
    acyclic: each vessel's blocks in route order, the berths in placement order), and the
    schedule passes :func:`~waterborne.schedule.validator.validate_schedule` with the
    states unless a window cannot be kept in that order. With ``waiting = "arrival-only"``
    the vessel cannot hold: it arrives as late as the slowest speed allows, so a berth
    interval may be broken (best effort).
    """
    Kr = len(routes)
    vessels = list(range(Kr)) if vessels is None else list(vessels)
    state = [None] * Kr if state is None else list(state)
    plan = _FallbackPlan(inst, speeds, order_hint or {})
    for k, (route, st) in enumerate(zip(routes, state)):
        plan.add_vessel(k, vessels[k], [int(i) for i in route], st)
    plan.place_all()
    t0 = inst.start_time_s
    by_vessel = {vessels[k]: VesselSchedule(vessels[k], tuple(vis)) for k, vis in plan.visits.items()}
    return Schedule(vessels=tuple(by_vessel.get(v, VesselSchedule(v, (Visit(v, t0, t0, t0),)))
                                  for v in range(inst.n_vessels)))


class _FallbackPlan:
    """The block placement of :func:`fallback_plan`: per vessel its pending blocks, where it
    is (departure time, berth, or the state's leg), its visits and load; per berth the last
    departure of each vessel there."""

    def __init__(self, inst: ITTInstance, speeds: str, hint: Mapping[int, float]):
        self.inst, self.hint, self.free = inst, hint, inst.free_waiting
        lev = np.asarray(inst.speed_levels_mps, float)
        self.lev = lev if speeds == "discrete" else None
        self.u_lo, self.u_hi = (float(lev[0]), float(lev[-1])) if speeds == "discrete" else inst.speed_range_mps
        self.L, self.s, self.rel = inst.node_berth, inst.node_service, inst.node_release
        self.blocks: dict[int, list[list[int]]] = {}
        self.where: dict[int, tuple] = {}  # k -> (departure time, berth, distance, loss) of the next leg
        self.visits: dict[int, list[Visit]] = {}
        self.load: dict[int, float] = {}
        self.at_berth: dict[int, VesselState] = {}
        self.berth_dep: dict[int, dict[int, float]] = {}  # berth -> {vessel k: last departure}

    def add_vessel(self, k: int, v: int, route: list[int], st: VesselState | None) -> None:
        """Vessel ``k`` (fleet index ``v``): its blocks, first visit and starting point."""
        inst = self.inst
        if not route and st is not None:
            return
        nodes = ([v] if st is None else []) + route
        blocks: list[list[int]] = []
        for node in nodes:
            if blocks and self.L[blocks[-1][-1]] == self.L[node]:
                blocks[-1].append(node)
            else:
                blocks.append([node])
        self.blocks[k] = blocks if route else []
        if st is None:
            t = inst.start_time_s
            self.visits[k], self.load[k] = [], 0.0
            self.where[k] = (t, int(self.L[v]), 0.0, 0.0)
            if not route:
                self.visits[k] = [Visit(v, t, t, t)]
            return
        t = float(st.time_s)
        self.visits[k], self.load[k] = [Visit(v, t, t, t)], float(st.load_teu)
        if st.at_berth:
            self.at_berth[k] = st
            self.where[k] = (t, int(self.L[route[0]]), 0.0, 0.0)
        else:
            self.where[k] = (t + float(st.remaining_loss_s), None, float(st.remaining_distance_m), 0.0)
            if st.zone_berth is not None and st.zone_exit_m > 0.0 and self.inst.zone_exit_m > 0.0:
                # still leaving that berth's zone: the others' stays there at t + T + e / u_lo - ell / u_hi
                # or later (:func:`_leaving_now` at the slowest speed), as a departure that _ready reads
                e = min(float(st.zone_exit_m), float(st.remaining_distance_m))
                self.berth_dep.setdefault(int(st.zone_berth), {})[k] = t + (e - float(self.inst.zone_exit_m)) / self.u_lo

    def _leg(self, k: int, node: int) -> tuple[float, float, float]:
        """(departure, distance, loss) of vessel k's leg into ``node``."""
        dep, b, dist, loss = self.where[k]
        if b is None:
            return dep, dist, loss
        bn = int(self.L[node])
        dist = float(self.inst.distance_m[b, bn])
        return dep, dist, float(self.inst.lane_loss[b, bn]) if dist > 0 else 0.0

    def _key(self, k: int) -> tuple:
        first = self.blocks[k][0][0]
        if k in self.at_berth:  # it is at that berth now
            return (0, -math.inf, k)
        if first in self.hint:
            return (1, float(self.hint[first]), k)
        dep, dist, loss = self._leg(k, first)
        return (1, dep + loss + dist / self.u_hi, k)

    def _exit_s(self) -> float:
        """The slowest exit's time beyond T, ell / u_lo - ell / u_hi (7.40'): the fallback plan does not
        know its leavers' speeds yet, so it counts the slowest (0 without the zones' exit length)."""
        ell = float(self.inst.zone_exit_m)
        return ell / self.u_lo - ell / self.u_hi if ell > 0.0 else 0.0

    def _ready(self, k: int, berth: int) -> float:
        T = self.inst.berth_interval_s + self._exit_s()
        return max((t + T for kk, t in self.berth_dep.get(berth, {}).items() if kk != k), default=-math.inf)

    def place_all(self) -> None:
        """Place every pending block, smallest key first (:meth:`_key`)."""
        while True:
            todo = [k for k, b in self.blocks.items() if b]
            if not todo:
                return
            k = min(todo, key=self._key)
            self._place(k, self.blocks[k].pop(0))

    def _speed(self, dist: float, travel: float) -> float:
        """The slowest speed that covers ``dist`` within ``travel`` (a level with discrete speeds)."""
        if self.lev is not None:
            ok = [u for u in self.lev if dist / u <= travel + 1e-9]
            return float(ok[0]) if ok else float(self.lev[-1])
        return float(min(max(dist / travel, self.u_lo), self.u_hi)) if travel > 0 else self.u_hi

    def _arrive(self, k: int, node: int, ready: float) -> tuple[float, float | None]:
        """Arrival and speed of the leg into the first node of a block."""
        dep, dist, loss = self._leg(k, node)
        if dist <= 0.0:  # under way with nothing left to sail: it may hold with free waiting
            return (max(dep, ready, self.rel[node]) if self.free else dep), None
        earliest = dep + loss + dist / self.u_hi
        target = max(earliest, ready, self.rel[node])
        if not self.free:
            target = min(target, dep + loss + dist / self.u_lo)
        u = self._speed(dist, target - dep - loss)
        return (target if self.free else max(earliest, dep + loss + dist / u)), u

    def _place(self, k: int, block: list[int]) -> None:
        """Times of one block (module maths in :func:`fallback_plan`), the berth's departures updated."""
        inst, s, rel = self.inst, self.s, self.rel
        berth = int(self.L[block[0]])
        ready = self._ready(k, berth)
        st = self.at_berth.pop(k, None)
        vis = self.visits[k]
        for pos, node in enumerate(block):
            if pos == 0 and inst.node_kind(node) == START:
                t = max(inst.start_time_s, ready)
                vis.append(Visit(node, t, t, t))
                continue
            if pos == 0 and st is not None:
                a = st.time_s if st.arrival_s is None else float(st.arrival_s)
                sg = st.time_s - st.service_elapsed_s if st.service_elapsed_s > 0 else max(st.time_s, rel[node])
                u = None
            elif pos == 0:  # reached by a leg from another berth or from where the vessel is
                a, u = self._arrive(k, node, ready)
                sg = max(a, rel[node])
            else:
                prev = vis[-1]
                a = prev.departure_s
                if self.free:  # stay at the berth after the previous service until this one can start
                    a = max(a, rel[node])
                    vis[-1] = Visit(prev.node, prev.arrival_s, prev.service_start_s, a, prev.load_on_arrival_teu,
                                    prev.speed_in_mps)
                sg, u = max(a, rel[node]), None
            dep = sg + float(s[node])
            if st is not None and pos == 0 and self.free:
                dep = max(dep, float(st.time_s))
            vis.append(Visit(node, a, sg, dep, self.load[k], u))
            self.load[k] += float(inst.node_load[node])
        last = vis[-1]
        self.where[k] = (last.departure_s, berth, 0.0, 0.0)
        self.berth_dep.setdefault(berth, {})[k] = last.departure_s


def planned_state(
    inst: ITTInstance, schedule: Schedule, t_s: float
) -> tuple[ITTInstance, list[list[int]], list[VesselState | None], list[int]]:
    """Where each vessel would be at ``t_s`` if ``schedule`` ran exactly as planned.

    Returns ``(inst_t, routes, states, vessels)`` ready for :func:`assign_speeds`: vessels
    that have not left their start yet get state None and ``inst_t.start_time_s = t_s``
    (free departure from then on); vessels on a leg get the remaining distance pro rata of
    the leg's sailing time (with free waiting the leg is sailed at its speed, d / u + loss,
    and the rest of it is a hold before the berth: remaining 0); vessels at a berth (until
    their departure, which may be after the service end) get their arrival and elapsed service. Vessels that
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
                if inst.free_waiting and d > 0 and cur.speed_in_mps:  # it sails d / u + loss, then holds
                    sail = d / cur.speed_in_mps + loss
                    frac = min(max(prev.departure_s + sail - t_s, 0.0) / max(sail, 1e-9), 1.0)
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

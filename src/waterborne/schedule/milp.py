"""The energy-efficient ITT scheduling MILP (7.1)-(7.29), in two formulations of one problem.

Problem (ch. 7.3, our reading, see docs/scheduling.md): each request r is picked up at its
origin and delivered at its destination by one vessel (no transhipment); vessels leave
their start berth at a time of their choosing and end where they last serve; on a leg
i -> j between different berths the vessel sails at one of the discrete speed levels
u_r of (7.21), so a_j = max(a_i, t_i,min) + s_i + d_ij / u_r (7.9), (7.22); waiting
before service w_i <= w_max and delay of the service end past due d_i <= d_max (7.10)-(7.12);
load y_i in [0, Q] (7.16)-(7.18); stays of different vessels at one berth are at least T
apart (7.13)-(7.15). Objective (7.1): c1 vessels used + c2 sum (m_c y_j + m) d_ij
+ c3 sum u_ij^2 d_ij + c4 total sojourn + c5 total wait + c6 total delay.

``formulation="thesis"`` builds (7.1)-(7.29) as written: three-index arcs x_ijv and speed
binaries b_ijrv per vessel, node-vessel binaries z_iv, the products Z_ijv = z_iv z_jv,
S_ij, Y_ij = I_ij S_ij and X_ijv = x_ijv y_j with (7.24)-(7.26), and big-M constants of
(7.27)-(7.29) form. Usable on tiny instances; kept as the reference.

``formulation="strong"`` (default) is the same problem, stated more tightly:

- two-index arcs; the speed binaries b_ijr *are* the arc variables (x_ij = sum_r b_ijr,
  (7.23)), zero-length arcs keep one binary; one common sink instead of K end nodes;
- vessel identity only through z_rv per *request* (pickup and delivery share it, (7.3)),
  linked along used arcs; symmetry between identical vessels (same start berth) broken by
  "request r rides a vessel of rank <= r, and a vessel is used only if the one before it
  carries a lower-numbered request";
- arcs and speed levels removed when the time windows (bounds propagated along
  pickup -> delivery at the fastest speed, :mod:`bounds`), the capacity (two requests
  that would be on board together) or the precedence (delivery -> own pickup) forbid them;
- per-arc big-M from the node time bounds; travel-time precedence
  sigma_d >= sigma_p + s + sp(o, d)/u_max as a valid inequality;
- load as an arc flow f_ij (so c2 needs no product variables), with lifted bounds
  max(q_i^+, q_j^-) x_ij <= f_ij <= (Q - ...) x_ij;
- the sojourn of all vessels written as the sum of the legs' travel times, waits and
  services (exact, since (7.9) leaves no idle time between nodes), and with free waiting
  the holds h_j and the stays after service (below);
- the berth interval with one binary per unordered pair and a continuous "different
  vessels" indicator S_ij >= z_r(i),v - z_r(j),v:  dep_i + T S_ij <= a_j + M (1 - I_ij).

Waiting (``inst.waiting``, :mod:`waterborne.schedule.instance`): "arrival-only" is the
thesis's (7.9), dep_i = sigma_i + s_i and a_j = dep_i + d_ij / u + loss on a used arc.
"free" (default) makes the departure delta_i >= sigma_i + s_i a column and lets a vessel
hold before a berth, a_j >= delta_i + d_ij / u + loss on an arc of positive length (a
zero-length arc keeps a_j = delta_i: the vessel stays at the berth); the berth interval
counts from delta_i. A vessel then never waits on arrival (w_i = 0, a_i = sigma_i): a hold
outside the berth costs nothing but sojourn and frees the berth, so a wait is never better.
The strong model prices the sojourn with one hold column h_j >= a_j - delta_i - tau per
request node (its predecessor's leg); the thesis model reads it off the end nodes.

Both formulations allow, for a vessel that serves nothing, the arc start -> end (the
thesis's arc set omits it, which would force every vessel into use and make c1 a
constant), and relax the berth interval for the start of an unused vessel.
"""

from __future__ import annotations

import logging
import math
import time
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import ClassVar, NamedTuple

import numpy as np

from waterborne.errors import WaterborneError
from waterborne.scenario.sizes import MILP_BUILD_S_PER_NONZERO, MILP_MAX_NONZEROS, milp_size
from waterborne.schedule.backends import MilpBackend, MilpModel, ModelBuilder, get_backend
from waterborne.schedule.bounds import node_bounds, shortest_paths
from waterborne.schedule.instance import DELIVERY, PICKUP, ITTInstance
from waterborne.schedule.result import Schedule, ScheduleResult, VesselSchedule, Visit, schedule_cost

log = logging.getLogger(__name__)

SINK = -1


def _identical_groups(inst: ITTInstance) -> list[list[int]]:
    """Vessels that differ only by name: same start berth (capacity is fleet-wide)."""
    groups: dict[int, list[int]] = {}
    for v in range(inst.n_vessels):
        groups.setdefault(int(inst.start_berth[v]), []).append(v)
    return list(groups.values())


def _arc_allowed_by_load(inst: ITTInstance, i: int, j: int) -> bool:
    """False when sailing i -> j would put two requests over capacity together."""
    ki, kj = inst.node_kind(i), inst.node_kind(j)
    ri, rj = inst.node_request(i), inst.node_request(j)
    Q = inst.capacity_teu + 1e-9
    q = inst.volume_teu
    if ki == DELIVERY and kj == PICKUP and ri == rj:
        return False
    if ki == PICKUP and kj == PICKUP and q[ri] + q[rj] > Q:
        return False
    if ki == PICKUP and kj == DELIVERY and ri != rj and q[ri] + q[rj] > Q:
        return False
    if ki == DELIVERY and kj == DELIVERY and q[ri] + q[rj] > Q:
        return False
    return True


def estimate_milp_size(inst: ITTInstance, formulation: str = "strong") -> dict[str, int]:
    """Upper bounds on the columns, rows and nonzeros of :func:`build_milp`, from the sizes only.

    O(K + n + berths), so it can guard a build that would take minutes and gigabytes
    (:func:`waterborne.scenario.sizes.milp_size`, which the scenario loader uses too).
    Arc elimination by the windows is ignored: loose by up to a few times on tight windows,
    tight where the berth pairs dominate (many vessels at one start berth: ~K^2 / 2 pairs).
    """
    return milp_size(
        inst.n_vessels,
        inst.n_requests,
        len(inst.speed_levels_mps),
        np.asarray(inst.start_berth, int),
        np.concatenate([np.asarray(inst.origin, int), np.asarray(inst.destination, int)]),
        formulation,
    )


def check_milp_size(inst: ITTInstance, time_limit_s: float | None = None, formulation: str = "strong") -> dict[str, int]:
    """Refuse (``WaterborneError``) an instance whose MILP would be too large to build in time.

    Deterministic: from :func:`estimate_milp_size`, before anything is built. Refused when
    the estimate exceeds :data:`MILP_MAX_NONZEROS`, or when its build time at
    :data:`MILP_BUILD_S_PER_NONZERO` would use more than half of ``time_limit_s``.
    Returns the estimate.
    """
    est = estimate_milp_size(inst, formulation)
    nnz = est["nonzeros"]
    what = (
        f"ITT instance {inst.name!r}: the scheduling MILP for {inst.n_vessels} vessels x "
        f"{inst.n_requests} requests would have about {nnz:,} nonzeros ({est['rows']:,} rows, "
        f"{est['columns']:,} columns)"
    )
    fix = (
        "; use [scheduling] solver = \"heuristic\" (or --solver heuristic), fewer vessels "
        "or fewer requests (docs/scenario_format.md, supported sizes)"
    )
    if nnz > MILP_MAX_NONZEROS:
        raise WaterborneError(f"{what}, more than the supported {MILP_MAX_NONZEROS:,} (memory and build time){fix}")
    if time_limit_s is not None and nnz * MILP_BUILD_S_PER_NONZERO > 0.5 * time_limit_s:
        raise WaterborneError(
            f"{what}: building it takes about {nnz * MILP_BUILD_S_PER_NONZERO:.1f} s, more than half of "
            f"time_limit_s = {time_limit_s:g} s{fix}"
        )
    return est


def build_milp(inst: ITTInstance, formulation: str = "strong") -> MilpModel:
    """Build the scheduling MILP; ``formulation`` is 'strong' (default) or 'thesis'."""
    if formulation == "strong":
        return _build_strong(inst)
    if formulation == "thesis":
        return _build_thesis(inst)
    raise WaterborneError(f"formulation {formulation!r}: expected 'strong' or 'thesis'")


# --------------------------------------------------------------------------- index
class Arc(NamedTuple):
    """Arc ``tail -> head`` of the strong model (``head`` = :data:`SINK` for the common sink)
    and its binaries: ``cols`` lists (column, speed level r) for b_ij,r of (7.21)-(7.23),
    x_ij = sum_r b_ij,r; a zero-length arc and an arc into the sink have one binary, r = -1."""

    tail: int
    head: int
    cols: tuple[tuple[int, int], ...]


class BerthPair(NamedTuple):
    """Two stays ``first`` < ``second`` at one berth (7.13)-(7.15): the columns of I_ij
    ("first is served before second", ``order``) and S_ij ("different vessels", ``different``)."""

    first: int
    second: int
    order: int
    different: int


@dataclass(frozen=True)
class MilpIndex:
    """Where the variable families of the strong scheduling MILP sit among its columns.

    Returned by the builder in :attr:`MilpModel.index`; :func:`decode` and :func:`encode`
    (the warm start) read it. Arrays are read-only; per node i (0 .. K + 2n - 1):
    ``arrival[i]`` is a_i and ``service_start[i]`` sigma_i (a start node has one column,
    its departure t_v, in both); ``delay[i]`` the delay d_i (7.12) of a request node;
    ``assign[r, v]`` is z_rv (7.2)-(7.4), request r rides vessel v; ``load_flow[i, j]`` the
    load f_ij on the arc i -> j between request nodes (7.16)-(7.18). With free waiting
    ``departure[i]`` is delta_i (a start node: t_v; -1 everywhere with arrival-only waiting,
    where delta_i = sigma_i + s_i) and ``hold[j]`` the hold h_j before request node j.
    """

    arrival: np.ndarray
    service_start: np.ndarray
    delay: Mapping[int, int]
    arcs: tuple[Arc, ...]
    load_flow: Mapping[tuple[int, int], int]
    assign: np.ndarray
    berth_pairs: tuple[BerthPair, ...]
    departure: np.ndarray | None = None
    hold: Mapping[int, int] | None = None

    formulation: ClassVar[str] = "strong"


@dataclass(frozen=True)
class ThesisIndex:
    """Where the variable families of the thesis formulation (7.1)-(7.29) sit among its columns.

    Node numbers as in :mod:`waterborne.schedule.instance`, plus the end node ``n_nodes + v``
    of vessel v. ``arrival[i]``: a_i (a start node: its departure t_v; an end node: the
    vessel's return A_end); ``service_start[i]``: sigma_i (start and request nodes);
    ``arcs``: the arc set (i, j) of ch. 7.3.1 plus start -> own end; ``x[i, j, v]``: the arc
    binary x_ijv; ``speed[i, j, v]``: (column, level r) of the speed binaries b_ijrv of
    (7.21)-(7.23) (empty for zero-length arcs); ``departure[i]``: delta_i of a request node
    with free waiting (empty with arrival-only waiting, where delta_i = sigma_i + s_i).
    """

    n_nodes: int
    arrival: Mapping[int, int]
    service_start: Mapping[int, int]
    arcs: tuple[tuple[int, int], ...]
    x: Mapping[tuple[int, int, int], int]
    speed: Mapping[tuple[int, int, int], tuple[tuple[int, int], ...]]
    departure: Mapping[int, int] = field(default_factory=dict)

    formulation: ClassVar[str] = "thesis"


def _frozen(a: np.ndarray) -> np.ndarray:
    """``a`` made read-only (index arrays are not to be written by a decoder)."""
    a.setflags(write=False)
    return a


# --------------------------------------------------------------------------- strong
@dataclass(frozen=True)
class _StrongData:
    """What the constraint families of the strong model read: sizes, node data per node
    (distance, lane loss, load, service, due), the speed levels and the node time bounds
    ES (earliest service start), LS (latest service start), EA (earliest arrival) of
    :func:`waterborne.schedule.bounds.node_bounds` at the fastest level."""

    inst: ITTInstance
    K: int
    n: int
    N: int
    D: np.ndarray
    DL: np.ndarray
    q: np.ndarray
    s: np.ndarray
    due: np.ndarray
    lev: np.ndarray
    ES: np.ndarray
    LS: np.ndarray
    EA: np.ndarray
    free: bool
    LD: np.ndarray

    @classmethod
    def of(cls, inst: ITTInstance) -> _StrongData:
        """The node data and propagated bounds of ``inst``; LD, the latest departure:
        LS_i + s_i, and with free waiting at least the latest service start LS_j of every
        other request node at the same berth (a vessel stays at the berth after a service
        only for a next one there; before a leg to another berth it holds instead)."""
        lev = np.asarray(inst.speed_levels_mps, float)
        nb = node_bounds(inst, float(lev[-1]))
        ES, LS = nb.earliest_start, nb.latest_start
        s = inst.node_service
        LD = LS + s
        EA = nb.earliest_arrival
        if inst.free_waiting:  # no wait on arrival: a_i = sigma_i >= ES_i
            L, K = inst.node_berth, inst.n_vessels
            EA = np.where(np.arange(inst.n_nodes) >= K, np.maximum(EA, ES), EA)
            for i in range(K, inst.n_nodes):
                same = [LS[j] for j in range(K, inst.n_nodes) if j != i and L[j] == L[i]]
                LD[i] = max([LD[i]] + same)
        return cls(
            inst, inst.n_vessels, inst.n_requests, inst.n_nodes, inst.node_distance(), inst.node_loss(),
            inst.node_load, s, inst.node_due, lev, ES, LS, EA, inst.free_waiting, LD,
        )


def _build_strong(inst: ITTInstance) -> MilpModel:
    """The strong formulation of (7.1)-(7.29) (module docstring), one builder per family.

    The families add their columns and rows in this order (the order fixes the model the
    solver sees): node times and windows, arcs with their speed binaries and load flows,
    degrees, load conservation, vessel assignment, symmetry breaking, time propagation,
    precedence, berth intervals.
    """
    d = _StrongData.of(inst)
    mb = ModelBuilder()
    a, sig, dly = _strong_node_times(d, mb)
    dep, hold = _strong_departures(d, mb, a, sig)
    arcs, flow = _strong_arcs(d, mb)
    _strong_degrees(d, mb, arcs)
    _strong_load_conservation(d, mb, flow)
    z = _strong_assignment(d, mb, arcs)
    _strong_symmetry(d, mb, z)
    _strong_time_propagation(d, mb, arcs, a, (sig, dep), hold)
    _strong_precedence(d, mb, a, sig)
    pairs = _strong_berth_intervals(d, mb, arcs, a, (sig, dep), z)
    index = MilpIndex(
        arrival=_frozen(a), service_start=_frozen(sig), delay=dly, arcs=tuple(arcs), load_flow=flow,
        assign=_frozen(z), berth_pairs=tuple(pairs), departure=_frozen(dep), hold=hold,
    )
    return mb.build(index)


def _dep(d, i: int, sig_dep: tuple[np.ndarray, np.ndarray]) -> tuple[int, float]:
    """(column, offset) of node i's departure delta_i: its own column (free waiting; a start
    node's t_v), or sigma_i with the offset s_i (arrival-only waiting, (7.9))."""
    sig, dep = sig_dep
    return (int(dep[i]), 0.0) if dep[i] >= 0 else (int(sig[i]), float(d.s[i]))


def _strong_node_times(d: _StrongData, mb: ModelBuilder) -> tuple[np.ndarray, np.ndarray, dict[int, int]]:
    """Node times with their windows (7.10)-(7.12) and the wait and service part of (7.1).

    A start node v has one column, its departure t_v in [t_0, LS_v]. A request node i has
    a_i in [EA_i, LS_i], sigma_i in [ES_i, LS_i] and the delay d_i in [0, d_max] priced c6;
    rows: 0 <= w_i = sigma_i - a_i <= w_max (7.10)-(7.11) and
    d_i >= sigma_i + s_i - t_i,max (7.12). The wait w_i is priced c5 and is part of the
    sojourn (c4), so sigma_i gets c5 + c4 and a_i -(c5 + c4); the services add the
    constant c4 sum_i s_i. With free waiting w_i = 0 (module docstring) and the sojourn
    is priced by :func:`_strong_departures` instead. Returns the columns (a, sigma, delay).
    """
    inst, K, N, s, due = d.inst, d.K, d.N, d.s, d.due
    w = inst.weights
    a = np.full(N, -1)
    sig = np.full(N, -1)
    for v in range(K):
        t = mb.var(f"t[{v}]", inst.start_time_s, d.LS[v])
        a[v] = sig[v] = t
    dly = {}
    for i in range(K, N):
        a[i] = mb.var(f"a[{i}]", d.EA[i], d.LS[i])
        sig[i] = mb.var(f"sigma[{i}]", d.ES[i], d.LS[i])
        dly[i] = mb.var(f"delay[{i}]", 0.0, inst.max_delay_s, cost=w.c6)
        mb.row([(sig[i], 1.0), (a[i], -1.0)], 0.0, 0.0 if d.free else inst.max_wait_s, f"wait[{i}]")
        mb.row([(dly[i], 1.0), (sig[i], -1.0)], s[i] - due[i], math.inf, f"delay_def[{i}]")
    if d.free:
        return a, sig, dly
    for i in range(K, N):
        mb.cost[sig[i]] += w.c5 + w.c4
        mb.cost[a[i]] -= w.c5 + w.c4
    mb.offset += w.c4 * float(np.sum(s[K:]))
    return a, sig, dly


def _strong_departures(
    d: _StrongData, mb: ModelBuilder, a: np.ndarray, sig: np.ndarray
) -> tuple[np.ndarray, dict[int, int] | None]:
    """Free waiting: departure delta_i in [ES_i + s_i, LD_i] with delta_i >= sigma_i + s_i, and
    the hold h_j in [0, LS_j - t_0] before each request node j; the sojourn of (7.1) as
    c4 sum_arcs tau + c4 sum_j (h_j + delta_j - a_j) (telescoping along each route to
    delta_last - t_v). Arrival-only waiting: no columns (delta_i = sigma_i + s_i).
    Returns (departure columns, a start node's t_v and -1 with arrival-only; holds or None).
    """
    K, N, s = d.K, d.N, d.s
    dep = np.full(N, -1)
    dep[:K] = a[:K]
    if not d.free:
        return dep, None
    c4 = d.inst.weights.c4
    t0 = d.inst.start_time_s
    hold = {}
    for i in range(K, N):
        dep[i] = mb.var(f"delta[{i}]", d.ES[i] + s[i], max(d.LD[i], d.ES[i] + s[i]), cost=c4)
        mb.row([(int(dep[i]), 1.0), (int(sig[i]), -1.0)], s[i], math.inf, f"departure[{i}]")
        hold[i] = mb.var(f"h[{i}]", 0.0, max(d.LS[i] - t0, 0.0), cost=c4)
        mb.cost[a[i]] -= c4
    return dep, hold


def _strong_arcs(d: _StrongData, mb: ModelBuilder) -> tuple[list[Arc], dict[tuple[int, int], int]]:
    """Every arc the windows, the capacity and the precedence allow, with its speed binaries
    and load flow (:func:`_strong_arc`): start -> pickup, start -> sink, request node ->
    request node (:func:`_arc_allowed_by_load`), delivery -> sink. Returns (arcs, flows)."""
    K, N, inst = d.K, d.N, d.inst
    arcs: list[Arc] = []
    flow: dict[tuple[int, int], int] = {}
    for v in range(K):
        for r in range(d.n):
            _strong_arc(d, mb, v, inst.pickup(r), arcs, flow)
        _strong_arc(d, mb, v, SINK, arcs, flow)
    for i in range(K, N):
        for j in range(K, N):
            if i == j or not _arc_allowed_by_load(inst, i, j):
                continue
            _strong_arc(d, mb, i, j, arcs, flow)
        if inst.node_kind(i) == DELIVERY:
            _strong_arc(d, mb, i, SINK, arcs, flow)
    return arcs, flow


def _strong_arc(
    d: _StrongData, mb: ModelBuilder, i: int, j: int, arcs: list[Arc], flow: dict[tuple[int, int], int]
) -> None:
    """Arc i -> j: its binaries (:func:`_strong_arc_binaries`) and, between request nodes, its
    load flow (:func:`_strong_arc_flow`); nothing when no binary survives the windows."""
    cols = _strong_arc_binaries(d, mb, i, j)
    if not cols:
        return
    arcs.append(Arc(i, j, tuple(cols)))
    if i >= d.K and j != SINK:
        flow[(i, j)] = _strong_arc_flow(d, mb, i, j, cols)


def _strong_arc_binaries(d: _StrongData, mb: ModelBuilder, i: int, j: int) -> list[tuple[int, int]]:
    """The binaries b_ij,r of arc i -> j, one per speed level u_r (7.21)-(7.23), priced
    c2 m d_ij + c3 u_r^2 d_ij + c4 tau_r with tau_r = d_ij / u_r + loss_ij (7.1), (7.9).

    A level is left out when the leg is too slow to reach j within its window,
    ES_i + s_i + tau_r > LS_j, or so fast that the wait would exceed w_max,
    LS_i + s_i + tau_r < EA_j; with free waiting the vessel holds instead of waiting, so of
    those too fast only the slowest is kept (a faster one sails at more cost into a longer
    hold). A zero-length arc (same berth) has one unpriced binary, kept when its windows
    overlap (the latest departure LD_i against EA_j); an arc into the sink one unpriced binary.
    """
    inst, D, s, ES, LS, EA = d.inst, d.D, d.s, d.ES, d.LS, d.EA
    w = inst.weights
    cols: list[tuple[int, int]] = []
    if j == SINK:
        cols.append((mb.binary(f"x[{i},sink]", 0.0), -1))
        return cols
    dij = float(D[i, j])
    if dij == 0.0:
        if ES[i] + s[i] > LS[j] + 1e-9 or d.LD[i] < EA[j] - 1e-9:
            return cols
        cols.append((mb.binary(f"x[{i},{j}]", 0.0), -1))
        return cols
    held = False  # free waiting: the slowest level that is too fast is kept (levels go slow to fast)
    for r, ur in enumerate(d.lev):
        tau = dij / ur + float(d.DL[i, j])
        if ES[i] + s[i] + tau > LS[j] + 1e-9:
            continue  # too slow to arrive in time
        if LS[i] + s[i] + tau < EA[j] - 1e-9:
            if not d.free or held:
                continue  # so fast that the wait would exceed w_max (free: a faster hold is dominated)
            held = True
        cost = w.c2 * inst.empty_mass_kg * dij + w.c3 * ur * ur * dij + w.c4 * tau
        cols.append((mb.binary(f"b[{i},{j},{r}]", cost), r))
    return cols


def _strong_arc_flow(d: _StrongData, mb: ModelBuilder, i: int, j: int, cols: list[tuple[int, int]]) -> int:
    """The load f_ij on arc i -> j between request nodes, priced c2 m_c d_ij (7.1), with the
    lifted bounds lo x_ij <= f_ij <= hi x_ij (x_ij = sum_r b_ij,r), in place of (7.16)-(7.18):

    lo = max(q_i^+, q_j^-), and q_i - q_j for a pickup -> other request's delivery (both on
    board), -q_j for delivery -> delivery; hi = Q - q_j^+, and at most Q + q_i after a delivery.
    """
    inst, q, Q = d.inst, d.q, d.inst.capacity_teu
    ri, rj = inst.node_request(i), inst.node_request(j)
    lo = max(q[i] if q[i] > 0 else 0.0, -q[j] if q[j] < 0 else 0.0)
    hi = Q - (q[j] if q[j] > 0 else 0.0)
    if q[i] < 0:
        hi = min(hi, Q + q[i])
    if inst.node_kind(i) == PICKUP and inst.node_kind(j) == DELIVERY and ri != rj:
        lo = max(lo, q[i] - q[j])  # both on board
    if inst.node_kind(i) == DELIVERY and inst.node_kind(j) == DELIVERY:
        lo = max(lo, -q[j])
    f = mb.var(f"f[{i},{j}]", 0.0, hi, cost=inst.weights.c2 * inst.container_mass_kg * float(d.D[i, j]))
    mb.row([(f, 1.0)] + [(c, -hi) for c, _ in cols], -math.inf, 0.0, f"flow_ub[{i},{j}]")
    if lo > 0:
        mb.row([(f, 1.0)] + [(c, -lo) for c, _ in cols], 0.0, math.inf, f"flow_lb[{i},{j}]")
    return f


def _strong_degrees(d: _StrongData, mb: ModelBuilder, arcs: list[Arc]) -> None:
    """Degrees (7.5)-(7.7): one arc out of every node (a start node's may go to the sink),
    one arc into every request node; and c1 of (7.1) per vessel used, i.e. on every arc
    start -> pickup."""
    K, N = d.K, d.N
    out_terms: dict[int, list[tuple[int, float]]] = {i: [] for i in range(N)}
    in_terms: dict[int, list[tuple[int, float]]] = {i: [] for i in range(N)}
    for i, j, cols in arcs:
        for c, _ in cols:
            out_terms[i].append((c, 1.0))
            if j != SINK:
                in_terms[j].append((c, 1.0))
    for i in range(N):
        mb.row(out_terms[i], 1.0, 1.0, f"out[{i}]")
    for i in range(K, N):
        mb.row(in_terms[i], 1.0, 1.0, f"in[{i}]")
    c1 = d.inst.weights.c1
    for i, j, cols in arcs:
        if i < K and j != SINK:
            for c, _ in cols:
                mb.cost[c] += c1


def _strong_load_conservation(d: _StrongData, mb: ModelBuilder, flow: dict[tuple[int, int], int]) -> None:
    """Load conservation at every request node, the flow form of (7.17):
    sum_j f_ij - sum_j f_ji = q_i."""
    q = d.q
    for i in range(d.K, d.N):
        terms = [(f, 1.0) for (a_, b_), f in flow.items() if a_ == i]
        terms += [(f, -1.0) for (a_, b_), f in flow.items() if b_ == i]
        mb.row(terms, q[i], q[i], f"load[{i}]")


def _strong_assignment(d: _StrongData, mb: ModelBuilder, arcs: list[Arc]) -> np.ndarray:
    """Vessel assignment per request (7.2)-(7.4): sum_v z_rv = 1, pickup and delivery share z_r.

    Linked along the used arcs: start o_v -> pickup p_r forces z_rv = 1, x_o,p <= z_rv; an arc
    between nodes of requests r != r' forces z_r'v = z_rv for every v,
    |z_r'v - z_rv| <= 1 - x_ij. Returns the columns z[r, v].
    """
    inst, K, n = d.inst, d.K, d.n
    z = np.array([[mb.binary(f"z[{r},{v}]") for v in range(K)] for r in range(n)]).reshape(n, K)
    for r in range(n):
        mb.row([(z[r, v], 1.0) for v in range(K)], 1.0, 1.0, f"assign[{r}]")
    for i, j, cols in arcs:
        if j == SINK:
            continue
        if i < K:
            for c, _ in cols:
                mb.row([(int(z[inst.node_request(j), i]), 1.0), (c, -1.0)], 0.0, math.inf, f"zstart[{i},{j}]")
            continue
        ri, rj = inst.node_request(i), inst.node_request(j)
        if ri == rj:
            continue
        for v in range(K):
            base = [(int(z[rj, v]), 1.0), (int(z[ri, v]), -1.0)]
            mb.row(base + [(c, 1.0) for c, _ in cols], -math.inf, 1.0, f"zlink+[{i},{j},{v}]")
            mb.row(base + [(c, -1.0) for c, _ in cols], -1.0, math.inf, f"zlink-[{i},{j},{v}]")
    return z


def _strong_symmetry(d: _StrongData, mb: ModelBuilder, z: np.ndarray) -> None:
    """Symmetry breaking between identical vessels (same start berth, :func:`_identical_groups`):
    the k-th vessel of a group carries no request r < k (z_rv = 0), and it carries request r
    only if the one before it carries a lower-numbered request, z_rv <= sum_{r' < r} z_r',prev."""
    n = d.n
    for grp in _identical_groups(d.inst):
        for k, v in enumerate(grp):
            for r in range(n):
                if r < k:
                    mb.hi[int(z[r, v])] = 0.0
            if k == 0:
                continue
            prev = grp[k - 1]
            for r in range(n):
                terms = [(int(z[r, v]), 1.0)] + [(int(z[rr, prev]), -1.0) for rr in range(r)]
                mb.row(terms, -math.inf, 0.0, f"sym[{r},{v}]")


def _strong_time_propagation(
    d: _StrongData, mb: ModelBuilder, arcs: list[Arc], a: np.ndarray, sig_dep: tuple, hold: dict[int, int] | None
) -> None:
    """Time propagation (7.9), (7.22), (7.27) on every arc i -> j, exact when the arc is used:

        -M_lo (1 - x_ij) <= a_j - delta_i - sum_r tau_r b_ij,r (- h_j) <= M_hi (1 - x_ij)

    (delta_i = sigma_i + s_i with arrival-only waiting; with free waiting the hold h_j >= 0
    on an arc of positive length, so a_j >= delta_i + tau) with the per-arc big-M
    M_lo = max(LD_i - EA_j, 0), M_hi = max(LS_j - ES_i - s_i, 0) from the node bounds,
    tau_r = d_ij / u_r + loss_ij (0 on a zero-length arc).
    """
    D, DL, s, lev, ES, LS, EA = d.D, d.DL, d.s, d.lev, d.ES, d.LS, d.EA
    for i, j, cols in arcs:
        if j == SINK:
            continue
        dc, do = _dep(d, i, sig_dep)
        Mlo = max(d.LD[i] - EA[j], 0.0)
        Mhi = max(LS[j] - ES[i] - s[i], 0.0)
        taus = [(c, (float(D[i, j]) / lev[r] + float(DL[i, j])) if r >= 0 else 0.0) for c, r in cols]
        terms = [(int(a[j]), 1.0), (dc, -1.0)] + [(c, -tau - Mlo) for c, tau in taus]
        mb.row(terms, do - Mlo, math.inf, f"time_lo[{i},{j}]")
        terms = [(int(a[j]), 1.0), (dc, -1.0)] + [(c, -tau + Mhi) for c, tau in taus]
        if hold is not None and float(D[i, j]) > 0.0:
            terms.append((hold[j], -1.0))
        mb.row(terms, -math.inf, do + Mhi, f"time_hi[{i},{j}]")


def _strong_precedence(d: _StrongData, mb: ModelBuilder, a: np.ndarray, sig: np.ndarray) -> None:
    """Pickup before delivery (7.8), strengthened by the shortest travel time as a valid
    inequality: a_d >= sigma_p + s_p + sp(o, d) / u_max."""
    inst, s, lev = d.inst, d.s, d.lev
    spd = shortest_paths(inst.distance_m)
    for r in range(d.n):
        p, dl = inst.pickup(r), inst.delivery(r)
        tt = spd[inst.origin[r], inst.destination[r]] / lev[-1]
        mb.row([(int(a[dl]), 1.0), (int(sig[p]), -1.0)], s[p] + tt, math.inf, f"prec[{r}]")


def _strong_berth_intervals(
    d: _StrongData, mb: ModelBuilder, arcs: list[Arc], a: np.ndarray, sig_dep: tuple, z: np.ndarray
) -> list[BerthPair]:
    """Berth intervals (7.13)-(7.15) for every pair i < j of stays at one berth.

    One binary I_ij ("i before j"; fixed where the windows allow one order only, an error
    where they allow none) and a continuous S_ij >= |z_r(i),v - z_r(j),v| for every v
    ("different vessels"; a start node's z is the constant [v = its vessel]):

        delta_i + T S_ij <= a_j + M1 (1 - I_ij) + M1 u,   M1 = max(LD_i + T - EA_j, 0)
        delta_j + T S_ij <= a_i + M2 I_ij + M2 u,         M2 = max(LD_j + T - EA_i, 0)

    (delta_i = sigma_i + s_i with arrival-only waiting, LD_i = LS_i + s_i), where u sums the
    "unused" arcs start -> sink of the start nodes among i, j (an unused vessel's start is
    no stay). Where the berth zones set T (``inst.zone_exit_m`` = ell > 0) the first row also
    counts i's exit from the zone at the speed it leaves with, sum over the arcs i -> h and
    levels r of (e / u_r - e / u_max) b_ih,r, e = min(ell, d_ih) (:func:`_exit_columns`; (7.40')
    of the real-time problem, M1 grown by its largest value), and likewise the second for j.
    """
    inst, K, N, s, ES, LS, EA = d.inst, d.K, d.N, d.s, d.ES, d.LS, d.EA
    L = inst.node_berth
    T = inst.berth_interval_s

    def zterm(i: int, v: int) -> tuple[int | None, float]:
        """(column, constant): z of node i for vessel v."""
        if i < K:
            return None, 1.0 if i == v else 0.0
        return int(z[inst.node_request(i), v]), 0.0

    unused = {i: cols[0][0] for i, j, cols in arcs if i < K and j == SINK}
    exits = _exit_columns(d, arcs)
    pairs = []
    for b in range(len(inst.berths)):
        nodes = [i for i in range(N) if L[i] == b]
        for x_ in range(len(nodes)):
            for y_ in range(x_ + 1, len(nodes)):
                pairs.append((nodes[x_], nodes[y_]))
    out = []
    for i, j in pairs:
        i_first_ok = ES[i] + s[i] <= LS[j] + 1e-9
        j_first_ok = ES[j] + s[j] <= LS[i] + 1e-9
        if not (i_first_ok or j_first_ok):
            raise WaterborneError(
                f"berth {inst.berths[L[i]]}: {inst.node_label(i)} and {inst.node_label(j)} cannot be "
                f"served one after the other within their windows"
            )
        I = mb.binary(f"I[{i},{j}]")
        if not i_first_ok:
            mb.hi[I] = 0.0
        if not j_first_ok:
            mb.lo[I] = 1.0
        S = mb.var(f"S[{i},{j}]", 0.0, 1.0)
        for v in range(K):
            ci, ki = zterm(i, v)
            cj, kj = zterm(j, v)
            for sign in (1.0, -1.0):  # S >= z_iv - z_jv and S >= z_jv - z_iv
                terms = [(S, 1.0)]
                const = sign * (ki - kj)
                if ci is not None:
                    terms.append((ci, -sign))
                if cj is not None:
                    terms.append((cj, sign))
                if len(terms) == 1 and const <= 0:
                    continue
                mb.row(terms, const, math.inf, f"S[{i},{j},{v},{sign:+.0f}]")
        relax = [unused[node] for node in (i, j) if node in unused]
        (xi, mi), (xj, mj) = exits.get(i, ([], 0.0)), exits.get(j, ([], 0.0))
        M1 = max(d.LD[i] + T + mi - EA[j], 0.0)
        M2 = max(d.LD[j] + T + mj - EA[i], 0.0)
        (di, oi), (dj, oj) = _dep(d, i, sig_dep), _dep(d, j, sig_dep)
        terms = [(di, 1.0), (S, T), (int(a[j]), -1.0), (I, M1)] + [(c, -M1) for c in relax] + xi
        mb.row(terms, -math.inf, M1 - oi, f"berth[{i}<{j}]")
        terms = [(dj, 1.0), (S, T), (int(a[i]), -1.0), (I, -M2)] + [(c, -M2) for c in relax] + xj
        mb.row(terms, -math.inf, -oj, f"berth[{j}<{i}]")
        out.append(BerthPair(i, j, I, S))
    return out


def _exit_columns(d: _StrongData, arcs: list[Arc]) -> dict[int, tuple[list[tuple[int, float]], float]]:
    """Node i -> (the terms (b_ih,r, e / u_r - e / u_max) over its arcs of positive length, their
    largest coefficient): the slower exit from a berth zone of (7.40'), e = min(ell, d_ih). Empty
    without the zones' exit length."""
    ell = float(d.inst.zone_exit_m)
    out: dict[int, tuple[list[tuple[int, float]], float]] = {}
    if ell <= 0.0:
        return out
    u_max = float(d.lev[-1])
    for i, h, cols in arcs:
        if h == SINK or float(d.D[i, h]) <= 0.0:
            continue
        terms, top = out.get(i, ([], 0.0))
        for c, r in cols:
            k = _exit_coefficient(ell, float(d.D[i, h]), float(d.lev[r]), u_max)
            if k > 0.0:
                terms.append((c, k))
                top = max(top, k)
        out[i] = (terms, top)
    return out


def _exit_coefficient(ell: float, dist: float, u: float, u_max: float) -> float:
    """e / u - e / u_max, e = min(ell, dist): the exit beyond T of a leaver at u on a leg of ``dist`` (7.40')."""
    e = min(ell, dist)
    return e / u - e / u_max


# --------------------------------------------------------------------------- thesis
@dataclass(frozen=True)
class _ThesisData:
    """What the constraint families of the thesis formulation read: sizes (end node of
    vessel v: N + v), node data, the horizon H bounding every time and the big-M = 2 H."""

    inst: ITTInstance
    K: int
    n: int
    N: int
    D: np.ndarray
    DL: np.ndarray
    q: np.ndarray
    s: np.ndarray
    lev: np.ndarray
    H: float

    @classmethod
    def of(cls, inst: ITTInstance) -> _ThesisData:
        """Node data of ``inst`` and H = horizon + the slowest longest leg + its loss + T + w_max."""
        lev = np.asarray(inst.speed_levels_mps, float)
        H = (inst.horizon_s + float(np.max(inst.distance_m)) / lev[0] + float(np.max(inst.lane_loss))
             + inst.berth_interval_s + inst.max_wait_s)
        return cls(inst, inst.n_vessels, inst.n_requests, inst.n_nodes, inst.node_distance(), inst.node_loss(),
                   inst.node_load, inst.node_service, lev, H)

    @property
    def M(self) -> float:
        """The big-M of (7.27)-(7.29)."""
        return 2 * self.H

    def dist(self, i: int, j: int) -> float:
        """d_ij, zero into and out of end nodes (they have no location)."""
        return 0.0 if (j >= self.N or i >= self.N) else float(self.D[i, j])


def _build_thesis(inst: ITTInstance) -> MilpModel:
    """(7.1)-(7.29) as written, three-index, loose big-M (reference for tiny instances).

    One builder per constraint family, in column/row order: node times (7.9)-(7.12), loads
    (7.16)-(7.18), arcs with speeds and load products (7.21)-(7.24), vessel assignment and
    degrees (7.2)-(7.7), precedence (7.8), time and load propagation (7.27)-(7.28), berth
    intervals (7.13)-(7.15), (7.25), (7.26), (7.29).
    """
    d = _ThesisData.of(inst)
    mb = ModelBuilder()
    a, sig, dep = _thesis_node_times(d, mb)
    y = _thesis_loads(d, mb)
    arc_set = _thesis_arc_set(d)
    x, bvars = _thesis_arcs(d, mb, arc_set, y)
    z = _thesis_assignment(d, mb, arc_set, x)
    _thesis_precedence(d, mb, a)
    _thesis_propagation(d, mb, arc_set, x, bvars, a, (sig, dep), y)
    _thesis_berth_intervals(d, mb, x, a, (sig, dep), z, bvars)
    index = ThesisIndex(
        n_nodes=d.N, arrival=a, service_start=sig, arcs=tuple(arc_set), x=x,
        speed={k: tuple(v) for k, v in bvars.items()}, departure=dep,
    )
    return mb.build(index)


def _thesis_node_times(d: _ThesisData, mb: ModelBuilder) -> tuple[dict[int, int], dict[int, int]]:
    """Node times, windows and the sojourn (7.1), (7.9)-(7.12).

    Start node v: departure t_v in [t_0, H]; end node N + v: return A_end,v in [t_0, H].
    Request node i: a_i in [t_i,min - w_max, t_i,max + d_max - s_i], sigma_i in
    [t_i,min, t_i,max + d_max - s_i], the wait w_i = sigma_i - a_i in [0, w_max] priced c5
    ((7.10) with the max() of (7.9) as sigma_i >= max(a_i, t_i,min)) and the delay
    d_i >= sigma_i + s_i - t_i,max in [0, d_max] priced c6. c4 prices the sojourn
    sum_v (A_end,v - t_v). With free waiting w_i = 0 (the vessel holds before the berth
    instead) and the departure delta_i >= sigma_i + s_i in [t_i,min + s_i, H] is a column.
    Returns the columns (a, sigma, delta) by node (delta: request nodes, free waiting only).
    """
    inst, K, N, s = d.inst, d.K, d.N, d.s
    w = inst.weights
    rel, due = inst.node_release, inst.node_due
    wmax, dmax, H = inst.max_wait_s, inst.max_delay_s, d.H
    a: dict[int, int] = {}
    sig: dict[int, int] = {}
    dep: dict[int, int] = {}
    free = inst.free_waiting
    for v in range(K):
        a[v] = sig[v] = mb.var(f"t[{v}]", inst.start_time_s, H)
        a[N + v] = mb.var(f"a_end[{v}]", inst.start_time_s, H)
    for i in range(K, N):
        a[i] = mb.var(f"a[{i}]", rel[i] - wmax, due[i] + dmax - s[i])
        sig[i] = mb.var(f"sigma[{i}]", rel[i], due[i] + dmax - s[i])
        wv = mb.var(f"w[{i}]", 0.0, 0.0 if free else wmax, cost=w.c5)
        dly = mb.var(f"d[{i}]", 0.0, dmax, cost=w.c6)
        mb.row([(wv, 1.0), (sig[i], -1.0), (a[i], 1.0)], 0.0, 0.0, f"wait[{i}]")
        mb.row([(dly, 1.0), (sig[i], -1.0)], s[i] - due[i], math.inf, f"delay[{i}]")
        if free:
            dep[i] = mb.var(f"delta[{i}]", rel[i] + s[i], H)
            mb.row([(dep[i], 1.0), (sig[i], -1.0)], s[i], math.inf, f"departure[{i}]")
    for v in range(K):
        mb.cost[a[N + v]] += w.c4
        mb.cost[a[v]] -= w.c4
    return a, sig, dep


def _thesis_loads(d: _ThesisData, mb: ModelBuilder) -> dict[int, int]:
    """Load on arrival y_i: zero at start and end nodes (7.16), in [0, Q] at request nodes
    (7.18), integer when every volume is."""
    inst, K, N = d.inst, d.K, d.N
    integer_y = bool(np.all(np.abs(inst.volume_teu - np.round(inst.volume_teu)) < 1e-12))
    y = {}
    for i in range(N + K):
        if i < K or i >= N:
            y[i] = mb.var(f"y[{i}]", 0.0, 0.0)
        else:
            y[i] = mb.var(f"y[{i}]", 0.0, inst.capacity_teu, integer=integer_y)
    return y


def _thesis_arc_set(d: _ThesisData) -> list[tuple[int, int]]:
    """The arc set A of ch. 7.3.1 (request -> request, start -> request, request -> end)
    plus start -> own end for an unused vessel."""
    K, N = d.K, d.N
    req = range(K, N)
    ends = [N + v for v in range(K)]
    arc_set = [(i, j) for i in req for j in req if i != j]
    arc_set += [(o, j) for o in range(K) for j in req]
    arc_set += [(i, e) for i in req for e in ends]
    arc_set += [(v, N + v) for v in range(K)]
    return arc_set


def _thesis_arcs(
    d: _ThesisData, mb: ModelBuilder, arc_set: list[tuple[int, int]], y: dict[int, int]
) -> tuple[dict[tuple[int, int, int], int], dict[tuple[int, int, int], list[tuple[int, int]]]]:
    """Arc binaries x_ijv priced c2 m d_ij (+ c1 on start -> request arcs), speed binaries
    b_ijrv priced c3 u_r^2 d_ij with sum_r b_ijrv = x_ijv (7.21)-(7.23), and the product
    X_ijv = x_ijv y_j priced c2 m_c d_ij, linearised by (7.24):
    X <= Q x, X <= y_j, X >= y_j - Q (1 - x). Returns (x, b)."""
    inst, K, N, lev = d.inst, d.K, d.N, d.lev
    w, Q = inst.weights, inst.capacity_teu
    x = {}
    bvars: dict[tuple[int, int, int], list[tuple[int, int]]] = {}
    for v in range(K):
        for i, j in arc_set:
            dij = d.dist(i, j)
            xc = mb.binary(f"x[{i},{j},{v}]", w.c2 * inst.empty_mass_kg * dij)
            x[i, j, v] = xc
            cols = []
            if dij > 0:
                for r, ur in enumerate(lev):
                    cols.append((mb.binary(f"b[{i},{j},{r},{v}]", w.c3 * ur * ur * dij), r))
                mb.row([(c, 1.0) for c, _ in cols] + [(xc, -1.0)], 0.0, 0.0, f"7.23[{i},{j},{v}]")
            bvars[i, j, v] = cols
            if i < K and K <= j < N:
                mb.cost[xc] += w.c1
            if dij > 0 and K <= j < N:
                X = mb.var(f"X[{i},{j},{v}]", 0.0, math.inf, cost=w.c2 * inst.container_mass_kg * dij)
                mb.row([(X, 1.0), (xc, -Q)], -math.inf, 0.0)
                mb.row([(X, 1.0), (y[j], -1.0)], -math.inf, 0.0)
                mb.row([(X, 1.0), (y[j], -1.0), (xc, -Q)], -Q, math.inf)
    return x, bvars


def _thesis_assignment(
    d: _ThesisData, mb: ModelBuilder, arc_set: list[tuple[int, int]], x: dict[tuple[int, int, int], int]
) -> dict[tuple[int, int], int]:
    """Node-vessel binaries and degrees (7.2)-(7.7): sum_v z_iv = 1 (7.2); pickup and
    delivery on one vessel (7.3); each vessel at its own start (7.4) and end; one arc in and
    one out of a request node on its vessel (7.5); one arc out of the start (7.6) and into
    the end (7.7); arcs out of other vessels' starts and into other vessels' ends fixed to 0.
    Returns z[i, v]."""
    inst, K, N = d.inst, d.K, d.N
    z = {(i, v): mb.binary(f"z[{i},{v}]") for i in range(N + K) for v in range(K)}
    for i in range(N + K):
        mb.row([(z[i, v], 1.0) for v in range(K)], 1.0, 1.0, f"7.2[{i}]")
    for r in range(d.n):
        for v in range(K):
            mb.row([(z[inst.pickup(r), v], 1.0), (z[inst.delivery(r), v], -1.0)], 0.0, 0.0)
    for v in range(K):
        mb.lo[z[v, v]] = 1.0
        mb.lo[z[N + v, v]] = 1.0
    for v in range(K):
        for i in range(K, N):
            mb.row([(x[i, j, v], 1.0) for (ii, j) in arc_set if ii == i] + [(z[i, v], -1.0)], 0.0, 0.0)
            mb.row([(x[j, i, v], 1.0) for (j, ii) in arc_set if ii == i] + [(z[i, v], -1.0)], 0.0, 0.0)
        mb.row([(x[i, j, v], 1.0) for (i, j) in arc_set if i == v], 1.0, 1.0, f"7.6[{v}]")
        mb.row([(x[i, j, v], 1.0) for (i, j) in arc_set if j == N + v], 1.0, 1.0, f"7.7[{v}]")
        for (i, j) in arc_set:
            if (i < K and i != v) or (j >= N and j != N + v):
                mb.hi[x[i, j, v]] = 0.0
    return z


def _thesis_precedence(d: _ThesisData, mb: ModelBuilder, a: dict[int, int]) -> None:
    """Pickup before delivery (7.8): a_p <= a_d."""
    inst = d.inst
    for r in range(d.n):
        mb.row([(a[inst.pickup(r)], 1.0), (a[inst.delivery(r)], -1.0)], -math.inf, 0.0)


def _thesis_propagation(
    d: _ThesisData, mb: ModelBuilder, arc_set: list[tuple[int, int]], x: dict, bvars: dict,
    a: dict[int, int], sig_dep: tuple[dict[int, int], dict[int, int]], y: dict[int, int],
) -> None:
    """Time and load along every used arc, big-M M = 2 H:

        |delta_i + sum_r tau_r b_ijrv - a_j| <= M (1 - x_ijv)                   (7.27)
        y_i + q_i - y_j <= M2 (1 - x_ijv),  y_i + q_i - y_j >= m2 (1 - x_ijv)    (7.28)

    with delta_i = sigma_i + s_i (arrival-only waiting; with free waiting the column, and on
    an arc of positive length only a_j >= delta_i + tau: the vessel may hold), tau_r =
    d_ij / u_r + loss_ij (loss only between request/start nodes), M2 = Q + q_i, m2 = q_i - Q
    (Q, -Q out of an end node).
    """
    K, N, DL, q, s, lev, M1 = d.K, d.N, d.DL, d.q, d.s, d.lev, d.M
    Q = d.inst.capacity_teu
    sig, dep = sig_dep
    for v in range(K):
        for (i, j) in arc_set:
            xc = x[i, j, v]
            dij = d.dist(i, j)
            di, oi = (dep[i], 0.0) if i in dep else (sig[i], s[i])
            taus = [(c, dij / lev[r] + (float(DL[i, j]) if (i < N and j < N) else 0.0)) for c, r in bvars[i, j, v]]
            terms = [(di, 1.0)] + [(c, tau) for c, tau in taus] + [(a[j], -1.0), (xc, M1)]
            mb.row(terms, -math.inf, M1 - oi)
            if not (d.inst.free_waiting and dij > 0):  # a_j <= delta_i + tau too: no hold
                terms = [(di, 1.0)] + [(c, tau) for c, tau in taus] + [(a[j], -1.0), (xc, -M1)]
                mb.row(terms, -M1 - oi, math.inf)
            M2, m2 = Q + q[i] if i < N else Q, q[i] - Q if i < N else -Q
            qi = q[i] if i < N else 0.0
            mb.row([(y[i], 1.0), (y[j], -1.0), (xc, M2)], -math.inf, M2 - qi)
            mb.row([(y[i], 1.0), (y[j], -1.0), (xc, m2)], m2 - qi, math.inf)


def _thesis_berth_intervals(
    d: _ThesisData, mb: ModelBuilder, x: dict, a: dict[int, int], sig_dep: tuple, z: dict[tuple[int, int], int],
    bvars: dict | None = None,
) -> None:
    """Berth intervals over each berth cluster C_b (start nodes included, ends have no location):

        I_ij + I_ji = 1                                           (7.13)
        S_ij + sum_v Z_ijv = 1,  Z_ijv = z_iv z_jv                 (7.14), (7.25)
        Y_fg = I_fg S_ij                                          (7.26)
        delta_f + T <= a_g + M (1 - Y_fg) (+ M per unused start)   (7.15), (7.29)

    (delta_f = sigma_f + s_f with arrival-only waiting), the products linearised by the
    usual three rows each; with the zones' exit length ell, f's slower exit (7.40') adds
    sum_{h,r,v} (e / u_r - e / u_max) b_fh,r,v, e = min(ell, d_fh), to the left of (7.29).
    """
    inst, K, N, s, M1 = d.inst, d.K, d.N, d.s, d.M
    ell, u_max = float(inst.zone_exit_m), float(d.lev[-1])
    exits: dict[int, list[tuple[int, float]]] = {}
    for (i, h, _v), cols in (bvars or {}).items() if ell > 0.0 else ():
        exits.setdefault(i, []).extend((c, _exit_coefficient(ell, d.dist(i, h), float(d.lev[r]), u_max))
                                       for c, r in cols if d.dist(i, h) > 0.0)
    sig, dep = sig_dep
    L = inst.node_berth
    T = inst.berth_interval_s
    unused = {v: x[v, N + v, v] for v in range(K)}
    for b in range(len(inst.berths)):
        C = [i for i in range(N) if L[i] == b]
        Ivar = {}
        for i in C:
            for j in C:
                if i != j:
                    Ivar[i, j] = mb.binary(f"I[{i},{j}]")
        for i in C:
            for j in C:
                if i >= j:
                    continue
                mb.row([(Ivar[i, j], 1.0), (Ivar[j, i], 1.0)], 1.0, 1.0)  # (7.13)
                Sij = mb.binary(f"S[{i},{j}]")
                Zs = []
                for v in range(K):  # (7.25)
                    Z = mb.binary(f"Z[{i},{j},{v}]")
                    Zs.append(Z)
                    mb.row([(Z, 1.0), (z[i, v], -1.0)], -math.inf, 0.0)
                    mb.row([(Z, 1.0), (z[j, v], -1.0)], -math.inf, 0.0)
                    mb.row([(z[i, v], 1.0), (z[j, v], 1.0), (Z, -1.0)], -math.inf, 1.0)
                mb.row([(Sij, 1.0)] + [(Z, 1.0) for Z in Zs], 1.0, 1.0)  # (7.14)
                for (f, g) in ((i, j), (j, i)):
                    Y = mb.binary(f"Y[{f},{g}]")  # (7.26)
                    mb.row([(Y, 1.0), (Ivar[f, g], -1.0)], -math.inf, 0.0)
                    mb.row([(Y, 1.0), (Sij, -1.0)], -math.inf, 0.0)
                    mb.row([(Ivar[f, g], 1.0), (Sij, 1.0), (Y, -1.0)], -math.inf, 1.0)
                    relax = [(unused[k], -M1) for k in (f, g) if k < K]
                    # (7.29): delta_f + T <= a_g + M (1 - Y_fg)
                    df, of = (dep[f], 0.0) if f in dep else (sig[f], s[f])
                    mb.row([(df, 1.0), (a[g], -1.0), (Y, M1)] + relax + exits.get(f, []), -math.inf, M1 - of - T)


# --------------------------------------------------------------------------- decode
def decode(inst: ITTInstance, model: MilpModel, xval: np.ndarray) -> Schedule:
    """Turn a solution vector into a :class:`Schedule` (routes, times, loads, speeds)."""
    index = model.index
    if isinstance(index, MilpIndex):
        succ = _strong_successors(inst, index, xval)
    elif isinstance(index, ThesisIndex):
        succ = _thesis_successors(inst, index, xval)
    else:
        raise WaterborneError("decode: the model was not built by build_milp (no MilpIndex)")
    a, sig = index.arrival, index.service_start
    L = inst.node_berth
    q = inst.node_load
    s = inst.node_service
    vessels = []
    for v in range(inst.n_vessels):
        key = -1 if index.formulation == "strong" else v
        t0 = float(xval[a[v]])
        visits = [Visit(node=v, arrival_s=t0, service_start_s=t0, departure_s=t0)]
        i = v
        load = 0.0
        guard = 0
        while (key, i) in succ and guard <= inst.n_nodes:
            guard += 1
            j, u = succ[key, i]
            if j == SINK:
                break
            arr = float(xval[a[j]])
            st = float(xval[sig[j]])
            if L[i] == L[j]:
                u = None
            visits.append(Visit(j, arr, st, st + float(s[j]), load, u))
            load += float(q[j])
            i = j
        if len(visits) == 1:
            # an unused vessel: its start time is meaningless in the model
            t0 = inst.start_time_s
            visits = [Visit(node=v, arrival_s=t0, service_start_s=t0, departure_s=t0)]
        elif inst.free_waiting:
            visits = settle_departures(inst, visits)
        vessels.append(VesselSchedule(vessel=v, visits=tuple(visits)))
    return Schedule(vessels=tuple(vessels))


def settle_departures(inst: ITTInstance, visits: list[Visit]) -> list[Visit]:
    """Free waiting: each request visit's departure as the model means it, where its value is
    not determined by the cost: the service end before a leg to another berth or at the end
    of the route (a later departure there is a hold before the next berth, same cost, or
    sojourn), the next visit's arrival before a visit at the same berth (the vessel stays)."""
    L, s = inst.node_berth, inst.node_service
    out = list(visits)
    for k in range(len(out) - 1, 0, -1):
        v = out[k]
        nxt = out[k + 1] if k + 1 < len(out) else None
        end = v.service_start_s + float(s[v.node])
        dep = max(nxt.arrival_s, end) if nxt is not None and L[nxt.node] == L[v.node] else end
        out[k] = Visit(v.node, v.arrival_s, v.service_start_s, dep, v.load_on_arrival_teu, v.speed_in_mps)
    return out


def _strong_successors(inst: ITTInstance, index: MilpIndex, xval: np.ndarray) -> dict:
    """{(-1, i): (j, speed or None)} for the used arcs i -> j of the strong model."""
    lev = inst.speed_levels_mps
    succ: dict[tuple[int, int], tuple[int, float | None]] = {}
    for i, j, cols in index.arcs:
        for c, r in cols:
            if xval[c] > 0.5:
                succ[-1, i] = (j, float(lev[r]) if r >= 0 else None)
    return succ


def _thesis_successors(inst: ITTInstance, index: ThesisIndex, xval: np.ndarray) -> dict:
    """{(v, i): (j, speed or None)} for the used arcs i -> j of vessel v (an end node as SINK)."""
    lev = inst.speed_levels_mps
    N = index.n_nodes
    succ: dict[tuple[int, int], tuple[int, float | None]] = {}
    for (i, j, v), c in index.x.items():
        if xval[c] > 0.5:
            sp_ = None
            for cb, r in index.speed[i, j, v]:
                if xval[cb] > 0.5:
                    sp_ = float(lev[r])
            succ[v, i] = (SINK if j >= N else j, sp_)
    return succ


def encode(inst: ITTInstance, model: MilpModel, schedule: Schedule) -> np.ndarray | None:
    """A solution vector of the strong model that represents ``schedule`` (warm start).

    Speeds are snapped to the nearest level; returns None when the schedule uses an arc or
    speed level the model eliminated. Routes, times and loads come from the visits
    (:func:`_encode_routes`), then z_rv, the delays and the berth-pair binaries
    (:func:`_encode_berth_pairs`).
    """
    index = model.index
    if not isinstance(index, MilpIndex):
        raise WaterborneError("encode: only the strong formulation can be warm-started")
    x = np.zeros(model.n_cols)
    got = _encode_routes(inst, index, schedule, x)
    if got is None:
        return None
    vessel_of, times = got
    for r in range(inst.n_requests):
        v = vessel_of.get(inst.pickup(r))
        if v is None:
            return None
        x[index.assign[r, v]] = 1.0
    for i, c in index.delay.items():
        x[c] = max(0.0, times[i][1] + inst.node_service[i] - inst.node_due[i])  # from the service end
    _encode_berth_pairs(inst, index, schedule, vessel_of, times, x)
    return x


def _encode_routes(
    inst: ITTInstance, index: MilpIndex, schedule: Schedule, x: np.ndarray
) -> tuple[dict[int, int], dict[int, tuple[float, float, float]]] | None:
    """Arc, speed, load-flow and time columns of every vessel's route written into ``x``.

    Returns ({node: vessel}, {node: (arrival, service start, departure)}), or None when a
    leg uses an arc or speed level the model does not have. With free waiting the departures
    and holds are written too, and a wait on arrival after a leg of positive length becomes
    a hold (the model has w = 0).
    """
    lev = inst.speed_levels_mps
    L = inst.node_berth
    q = inst.node_load
    colmap = {(i, j): cols for i, j, cols in index.arcs}
    a, sig, flow = index.arrival, index.service_start, index.load_flow
    vessel_of: dict[int, int] = {}
    times: dict[int, tuple[float, float, float]] = {}
    for vs in schedule.vessels:
        v = vs.vessel
        visits = vs.visits
        t0 = visits[0].departure_s
        x[a[v]] = t0
        times[v] = (t0, t0, t0)
        nodes = [vis.node for vis in visits] + [SINK]
        for k in range(len(nodes) - 1):
            i, j = nodes[k], nodes[k + 1]
            cols = colmap.get((i, j))
            if not cols:
                return None
            r = -1
            if j == SINK or L[i] == L[j]:
                col = cols[0][0]
            else:
                u = visits[k + 1].speed_in_mps
                r = int(np.argmin(np.abs(lev - u)))
                found = [c for c, rr in cols if rr == r]
                if not found:
                    return None
                col = found[0]
            x[col] = 1.0
            if (i, j) in flow:
                x[flow[(i, j)]] = visits[k].load_on_arrival_teu + q[i]
            if j != SINK:
                vis = visits[k + 1]
                arr = vis.arrival_s
                if index.hold is not None:
                    arr = _encode_hold(inst, index, visits[k], vis, r, x)
                x[a[j]] = arr
                x[sig[j]] = vis.service_start_s
                vessel_of[j] = v
                times[j] = (arr, vis.service_start_s, vis.departure_s)
    return vessel_of, times


def _encode_hold(inst: ITTInstance, index: MilpIndex, prev: Visit, vis: Visit, r: int, x: np.ndarray) -> float:
    """Free waiting: delta and h of ``vis`` written into ``x`` (the leg prev -> vis sailed at
    level ``r``, -1 for a zero-length leg); returns the arrival to encode (the service start
    after a leg of positive length, where the model has w = 0)."""
    j = vis.node
    x[index.departure[j]] = vis.departure_s
    L = inst.node_berth
    dist = float(inst.distance_m[L[prev.node], L[j]])
    if dist <= 0.0 or r < 0:
        return vis.arrival_s
    tau = dist / float(inst.speed_levels_mps[r]) + float(inst.lane_loss[L[prev.node], L[j]])
    x[index.hold[j]] = max(0.0, vis.service_start_s - prev.departure_s - tau)
    return vis.service_start_s


def _encode_berth_pairs(
    inst: ITTInstance, index: MilpIndex, schedule: Schedule, vessel_of: dict[int, int],
    times: dict[int, tuple[float, float, float]], x: np.ndarray,
) -> None:
    """I_ij and S_ij of every berth pair written into ``x``: S_ij = 1 for stays of different
    vessels; I_ij = 1 when i departs before j arrives, and for an unused vessel's start."""
    K = inst.n_vessels
    used = {vs.vessel for vs in schedule.vessels if vs.used}
    for i, j, Ic, Sc in index.berth_pairs:
        vi = i if i < K else vessel_of[i]
        vj = j if j < K else vessel_of[j]
        x[Sc] = 1.0 if vi != vj else 0.0
        ti, tj = times[i], times[j]
        if (i < K and i not in used) or (j < K and j not in used):
            x[Ic] = 1.0
            continue
        x[Ic] = 1.0 if ti[2] <= tj[0] + 1e-6 else 0.0


# --------------------------------------------------------------------------- solve
def rest_lower_bound(
    inst: ITTInstance, backend: str | MilpBackend = "highs", time_limit_s: float | None = None
) -> float | None:
    """A lower bound on (7.1) without the wait and delay terms: LP relaxation with c5 = c6 = 0.

    None when the LP is not solved to optimality (also when ``time_limit_s`` runs out).
    """
    from dataclasses import replace

    model = build_milp(inst.with_settings(weights=replace(inst.weights, c5=0.0, c6=0.0)), "strong")
    model.integrality = np.zeros_like(model.integrality)
    sol = get_backend(backend).solve(model, time_limit_s)
    return sol.objective if sol.status == "optimal" else None


#: Shortest time limit handed to the solver (s): a solve whose deadline is (nearly) spent
#: still gets this long to report the warm start or the status; it is the most a solve
#: call can overrun :func:`solve_milp`'s ``time_limit_s`` by.
MIN_SOLVE_S = 0.05


def _left(deadline: float | None) -> float | None:
    """Seconds left until ``deadline`` (perf_counter), at least MIN_SOLVE_S; None without one."""
    return None if deadline is None else max(deadline - time.perf_counter(), MIN_SOLVE_S)


def _solve_once(inst, deadline, mip_gap, backend, formulation, warm_start):
    """Build, encode the warm start and solve; the solver gets what is left until ``deadline``."""
    t0 = time.perf_counter()
    model = build_milp(inst, formulation)
    be = get_backend(backend)
    x0 = None
    if warm_start is not None and formulation == "strong":
        x0 = encode(inst, model, warm_start)
    sol = be.solve(model, _left(deadline), 1e-6 if mip_gap is None else mip_gap, x0)
    return model, sol, time.perf_counter() - t0


def _out_of_time(deadline: float | None) -> bool:
    """True once ``deadline`` (perf_counter) is (nearly) reached."""
    return deadline is not None and time.perf_counter() >= deadline - MIN_SOLVE_S


def _no_time_for(inst: ITTInstance, deadline: float | None, formulation: str) -> bool:
    """True when what is left until ``deadline`` would not cover building ``inst``'s model
    (its estimated build time, :data:`MILP_BUILD_S_PER_NONZERO`) and a short solve."""
    if deadline is None:
        return False
    build = estimate_milp_size(inst, formulation)["nonzeros"] * MILP_BUILD_S_PER_NONZERO
    return time.perf_counter() + build + MIN_SOLVE_S >= deadline


#: Wait/delay caps (s) of the stage-A solves of :func:`solve_milp`'s bound tightening, tried in
#: turn until one is feasible: 0 is the original stage A; the others give an upper bound when
#: some wait or delay cannot be avoided.
STAGE_A_CAPS_S = (0.0, 60.0, 300.0)

def solve_milp(
    inst: ITTInstance,
    time_limit_s: float | None = None,
    mip_gap: float | None = None,
    backend: str | MilpBackend = "highs",
    *,
    formulation: str = "strong",
    warm_start: Schedule | None = None,
    tighten: bool = True,
) -> ScheduleResult:
    """Solve the scheduling MILP; a schedule comes back whenever the solver found one.

    ``mip_gap`` is the relative gap target (default 1e-6). Infeasible input is diagnosed
    before the solve (:func:`waterborne.schedule.diagnose.diagnose_instance`) and raises
    :class:`WaterborneError` naming the requests; solver failures are reported in the
    result's ``status``/``message``, never raised.

    ``tighten`` (strong formulation only) applies exact optimality-based bound tightening
    of the soft windows: (A) solve with no waiting and no delay allowed; its optimum UB is
    an upper bound. Any schedule cheaper than UB has, for every node,
    c5 w_i <= UB - LB and c6 d_i <= UB - LB, where LB is the LP relaxation of the model
    with c5 = c6 = 0 (a lower bound on the other terms). (B) If those bounds exceed what
    (A) allowed, solve again with w_max, d_max cut to them, warm-started from (A). The
    optimum of (B) is the optimum of the original problem. When (A) is infeasible (some
    delay or wait is unavoidable, e.g. with lane time losses), (A) is retried with w_max and
    d_max capped at each of :data:`STAGE_A_CAPS_S` in turn: the first optimum is a feasible
    schedule of the original problem, so its cost is a valid UB for the same argument.
    """
    from waterborne.schedule.diagnose import diagnose_instance

    t_start = time.perf_counter()
    deadline = None if time_limit_s is None else t_start + float(time_limit_s)
    # deterministic size guard before anything is built: the time limit covers the build
    check_milp_size(inst, time_limit_s, formulation)
    problems = diagnose_instance(inst)
    if problems:
        raise WaterborneError(f"ITT instance {inst.name!r} cannot be scheduled: " + "; ".join(problems))
    notes: list[str] = []
    target, final, warm = inst, None, warm_start
    if tighten and formulation == "strong" and (inst.max_wait_s > 0 or inst.max_delay_s > 0):
        target, final, warm = _tighten_windows(inst, deadline, mip_gap, backend, formulation, warm_start, notes)
    if target is not None:
        model, sol, _ = _solve_once(target, deadline, mip_gap, backend, formulation, warm)
        final = (model, sol, target)
    return _milp_result(inst, final, formulation, notes, time.perf_counter() - t_start)


def _stage_a(inst, deadline, mip_gap, backend, formulation, notes):
    """Stage (A) of the window tightening: solve with w_max, d_max capped at each of
    :data:`STAGE_A_CAPS_S` in turn (0 first) until a solve is not infeasible or time is up.

    Caps that no longer restrict anything, or whose instance fails the diagnosis, are not
    solved. Returns (model, solution, capped instance) of the last solve, or None.
    """
    from waterborne.schedule.diagnose import diagnose_instance

    got = None
    for cap in STAGE_A_CAPS_S:
        wcap0, dcap0 = min(cap, inst.max_wait_s), min(cap, inst.max_delay_s)
        if cap > 0 and wcap0 >= inst.max_wait_s and dcap0 >= inst.max_delay_s:
            break  # the cap no longer restricts anything: solve the problem itself
        stage_a = inst.with_settings(max_wait_s=wcap0, max_delay_s=dcap0)
        if diagnose_instance(stage_a):
            continue
        if got is not None and _out_of_time(deadline):
            break
        model_a, sol_a, ta = _solve_once(stage_a, deadline, mip_gap, backend, formulation, None)
        got = (model_a, sol_a, stage_a)
        what = "no wait, no delay" if cap == 0 else f"wait, delay <= {cap:g} s"
        notes.append(f"stage A ({what}): {sol_a.status} in {ta:.2f} s")
        if sol_a.status != "infeasible" or _out_of_time(deadline):
            break
    return got


def _tighten_windows(inst, deadline, mip_gap, backend, formulation, warm, notes):
    """Optimality-based tightening of w_max and d_max (:func:`solve_milp`): (A), then the cuts.

    With (A)'s optimum UB and LB = :func:`rest_lower_bound`, w_max -> min(w_max, (UB - LB) / c5)
    and d_max -> min(d_max, (UB - LB) / c6). Returns (instance to solve next or None,
    final (model, solution, instance) or None, warm start): None to solve when (A) is
    already optimal for the original problem (the cuts are no wider than its caps) or the
    time is spent after (A) (its schedule is feasible; status "feasible").
    """
    got = _stage_a(inst, deadline, mip_gap, backend, formulation, notes)
    if got is None:
        return inst, None, warm
    model_a, sol_a, stage_a = got
    if sol_a.x is not None and _no_time_for(inst, deadline, formulation):
        # the time limit is (nearly) spent: (A)'s schedule is feasible for the original problem
        notes.append("time limit reached after stage A: its schedule is returned")
        if sol_a.status == "optimal":
            sol_a.status, sol_a.mip_gap = "feasible", None
        return None, got, warm
    lb = rest_lower_bound(inst, backend, _left(deadline)) if sol_a.status == "optimal" else None
    if sol_a.status != "optimal" or lb is None:
        return inst, None, warm
    ub = float(sol_a.objective)
    w = inst.weights
    wcap = inst.max_wait_s if w.c5 <= 0 else min(inst.max_wait_s, max(ub - lb, 0.0) / w.c5)
    dcap = inst.max_delay_s if w.c6 <= 0 else min(inst.max_delay_s, max(ub - lb, 0.0) / w.c6)
    notes.append(f"UB {ub:.10g}, LB without c5/c6 {lb:.10g}: w_max -> {wcap:.3f} s, d_max -> {dcap:.3f} s")
    warm = decode(stage_a, model_a, sol_a.x)
    if wcap <= stage_a.max_wait_s + 1e-9 and dcap <= stage_a.max_delay_s + 1e-9:
        # every schedule cheaper than (A)'s optimum is feasible for (A): it is optimal
        return None, got, warm
    return inst.with_settings(max_wait_s=wcap, max_delay_s=dcap), None, warm


def _milp_result(inst, final, formulation, notes, total) -> ScheduleResult:
    """The :class:`ScheduleResult` of the final (model, solution, solved instance): the decoded
    schedule priced by :func:`schedule_cost` on ``inst``, or the status and a message."""
    model, sol, solved_inst = final
    size = {"columns": model.n_cols, "rows": model.n_rows, "integers": model.n_integer}
    if sol.x is None:
        msg = sol.message
        if sol.status == "infeasible":
            msg = (
                f"no schedule satisfies all constraints ({sol.message}); the requests pass the "
                f"single-request checks, so the conflict is between requests (berth intervals, "
                f"capacity or fleet size)"
            )
        log.warning("MILP for %s: %s", inst.name, msg)
        return ScheduleResult(sol.status, None, None, sol.bound, None, total, sol.solver, {}, "; ".join(notes + [msg]), size)
    sched = decode(solved_inst, model, sol.x)
    terms = schedule_cost(inst, sched)
    return ScheduleResult(
        status=sol.status,
        schedule=sched,
        objective=sol.objective,
        bound=sol.bound,
        mip_gap=sol.mip_gap,
        solve_time_s=total,
        solver=f"{sol.solver}/{formulation}",
        cost_terms=terms,
        message="; ".join(notes + [sol.message]),
        model_size=size,
    )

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
  services (exact, since (7.9) leaves no idle time between nodes);
- the berth interval with one binary per unordered pair and a continuous "different
  vessels" indicator S_ij >= z_r(i),v - z_r(j),v:  dep_i + T S_ij <= a_j + M (1 - I_ij).

Both formulations allow, for a vessel that serves nothing, the arc start -> end (the
thesis's arc set omits it, which would force every vessel into use and make c1 a
constant), and relax the berth interval for the start of an unused vessel.
"""

from __future__ import annotations

import logging
import math
import time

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


# --------------------------------------------------------------------------- strong
def _build_strong(inst: ITTInstance) -> MilpModel:
    K, n = inst.n_vessels, inst.n_requests
    N = inst.n_nodes
    w = inst.weights
    L = inst.node_berth
    D = inst.node_distance()
    DL = inst.node_loss()
    q = inst.node_load
    s = inst.node_service
    rel = inst.node_release
    due = inst.node_due
    lev = np.asarray(inst.speed_levels_mps, float)
    Q = inst.capacity_teu
    T = inst.berth_interval_s
    wmax, dmax = inst.max_wait_s, inst.max_delay_s
    nb = node_bounds(inst, float(lev[-1]))
    ES, LS, EA = nb.earliest_start, nb.latest_start, nb.earliest_arrival
    spd = shortest_paths(inst.distance_m)
    mb = ModelBuilder()

    # node times: start nodes one variable (departure); request nodes a_i, sigma_i, d_i
    a = np.full(N, -1)
    sig = np.full(N, -1)
    for v in range(K):
        t = mb.var(f"t[{v}]", inst.start_time_s, LS[v])
        a[v] = sig[v] = t
    dly = {}
    for i in range(K, N):
        a[i] = mb.var(f"a[{i}]", EA[i], LS[i])
        sig[i] = mb.var(f"sigma[{i}]", ES[i], LS[i])
        dly[i] = mb.var(f"delay[{i}]", 0.0, dmax, cost=w.c6)
        # waiting w_i = sigma_i - a_i in [0, w_max], priced c5 (and it is sojourn: c4)
        mb.row([(sig[i], 1.0), (a[i], -1.0)], 0.0, wmax, f"wait[{i}]")
        mb.row([(dly[i], 1.0), (sig[i], -1.0)], s[i] - due[i], math.inf, f"delay_def[{i}]")
    # objective pieces for waits and the constant service part of the sojourn
    for i in range(K, N):
        mb.cost[sig[i]] += w.c5 + w.c4
        mb.cost[a[i]] -= w.c5 + w.c4
    mb.offset += w.c4 * float(np.sum(s[K:]))

    # arcs: (i, j, [(col, level)]) ; level -1 for zero-length arcs and arcs into the sink
    arcs: list[tuple[int, int, list[tuple[int, int]]]] = []
    out_terms: dict[int, list[tuple[int, float]]] = {i: [] for i in range(N)}
    in_terms: dict[int, list[tuple[int, float]]] = {i: [] for i in range(N)}
    flow: dict[tuple[int, int], int] = {}

    def add_arc(i: int, j: int) -> None:
        dij = float(D[i, j]) if j != SINK else 0.0
        cols: list[tuple[int, int]] = []
        if j == SINK:
            cost = 0.0
            c = mb.binary(f"x[{i},sink]", cost)
            cols.append((c, -1))
        elif dij == 0.0:
            if ES[i] + s[i] > LS[j] + 1e-9 or LS[i] + s[i] < EA[j] - 1e-9:
                return
            c = mb.binary(f"x[{i},{j}]", 0.0)
            cols.append((c, -1))
        else:
            for r, ur in enumerate(lev):
                tau = dij / ur + float(DL[i, j])
                if ES[i] + s[i] + tau > LS[j] + 1e-9:
                    continue  # too slow to arrive in time
                if LS[i] + s[i] + tau < EA[j] - 1e-9:
                    continue  # so fast that the wait would exceed w_max
                cost = w.c2 * inst.empty_mass_kg * dij + w.c3 * ur * ur * dij + w.c4 * tau
                c = mb.binary(f"b[{i},{j},{r}]", cost)
                cols.append((c, r))
        if not cols:
            return
        arcs.append((i, j, cols))
        for c, _ in cols:
            out_terms[i].append((c, 1.0))
            if j != SINK:
                in_terms[j].append((c, 1.0))
        # load flow on arcs between request nodes (start arcs carry nothing)
        if i >= K and j != SINK:
            ri, rj = inst.node_request(i), inst.node_request(j)
            lo = max(q[i] if q[i] > 0 else 0.0, -q[j] if q[j] < 0 else 0.0)
            hi = Q - (q[j] if q[j] > 0 else 0.0)
            if q[i] < 0:
                hi = min(hi, Q + q[i])
            if inst.node_kind(i) == PICKUP and inst.node_kind(j) == DELIVERY and ri != rj:
                lo = max(lo, q[i] - q[j])  # both on board
            if inst.node_kind(i) == DELIVERY and inst.node_kind(j) == DELIVERY:
                lo = max(lo, -q[j])
            f = mb.var(f"f[{i},{j}]", 0.0, hi, cost=w.c2 * inst.container_mass_kg * float(D[i, j]))
            flow[(i, j)] = f
            terms = [(f, 1.0)] + [(c, -hi) for c, _ in cols]
            mb.row(terms, -math.inf, 0.0, f"flow_ub[{i},{j}]")
            if lo > 0:
                terms = [(f, 1.0)] + [(c, -lo) for c, _ in cols]
                mb.row(terms, 0.0, math.inf, f"flow_lb[{i},{j}]")

    req_nodes = list(range(K, N))
    for v in range(K):
        for r in range(n):
            add_arc(v, inst.pickup(r))
        add_arc(v, SINK)
    for i in req_nodes:
        for j in req_nodes:
            if i == j or not _arc_allowed_by_load(inst, i, j):
                continue
            add_arc(i, j)
        if inst.node_kind(i) == DELIVERY:
            add_arc(i, SINK)

    # degree constraints
    for i in range(N):
        mb.row(out_terms[i], 1.0, 1.0, f"out[{i}]")
    for i in req_nodes:
        mb.row(in_terms[i], 1.0, 1.0, f"in[{i}]")
    # c1: vessels used = sum of arcs start -> pickup
    for i, j, cols in arcs:
        if i < K and j != SINK:
            for c, _ in cols:
                mb.cost[c] += w.c1

    # flow conservation: out - in = q_i at request nodes
    for i in req_nodes:
        terms = [(f, 1.0) for (a_, b_), f in flow.items() if a_ == i]
        terms += [(f, -1.0) for (a_, b_), f in flow.items() if b_ == i]
        mb.row(terms, q[i], q[i], f"load[{i}]")

    # vessel assignment per request, (7.2)-(7.4)
    z = np.array([[mb.binary(f"z[{r},{v}]") for v in range(K)] for r in range(n)]).reshape(n, K)
    for r in range(n):
        mb.row([(z[r, v], 1.0) for v in range(K)], 1.0, 1.0, f"assign[{r}]")

    def zterm(i: int, v: int) -> tuple[int | None, float]:
        """(column, constant): z of node i for vessel v."""
        if i < K:
            return None, 1.0 if i == v else 0.0
        return int(z[inst.node_request(i), v]), 0.0

    for i, j, cols in arcs:
        if j == SINK:
            continue
        if i < K:
            # start o_v -> pickup r  =>  z_rv = 1
            for c, _ in cols:
                mb.row([(int(z[inst.node_request(j), i]), 1.0), (c, -1.0)], 0.0, math.inf, f"zstart[{i},{j}]")
            continue
        ri, rj = inst.node_request(i), inst.node_request(j)
        if ri == rj:
            continue
        for v in range(K):
            # x_ij = 1  =>  z_rj,v = z_ri,v
            base = [(int(z[rj, v]), 1.0), (int(z[ri, v]), -1.0)]
            mb.row(base + [(c, 1.0) for c, _ in cols], -math.inf, 1.0, f"zlink+[{i},{j},{v}]")
            mb.row(base + [(c, -1.0) for c, _ in cols], -1.0, math.inf, f"zlink-[{i},{j},{v}]")

    # symmetry between identical vessels
    for grp in _identical_groups(inst):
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

    # time propagation (7.9) with per-arc big-M, exact when the arc is used
    for i, j, cols in arcs:
        if j == SINK:
            continue
        # a_j - sigma_i - s_i - sum tau_r b_r  in  [-Mlo (1 - x), Mhi (1 - x)]
        Mlo = max(LS[i] + s[i] - EA[j], 0.0)
        Mhi = max(LS[j] - ES[i] - s[i], 0.0)
        taus = [(c, (float(D[i, j]) / lev[r] + float(DL[i, j])) if r >= 0 else 0.0) for c, r in cols]
        terms = [(int(a[j]), 1.0), (int(sig[i]), -1.0)] + [(c, -tau - Mlo) for c, tau in taus]
        mb.row(terms, s[i] - Mlo, math.inf, f"time_lo[{i},{j}]")
        terms = [(int(a[j]), 1.0), (int(sig[i]), -1.0)] + [(c, -tau + Mhi) for c, tau in taus]
        mb.row(terms, -math.inf, s[i] + Mhi, f"time_hi[{i},{j}]")

    # pickup before delivery (7.8), strengthened by the shortest travel time
    for r in range(n):
        p, d = inst.pickup(r), inst.delivery(r)
        tt = spd[inst.origin[r], inst.destination[r]] / lev[-1]
        mb.row([(int(a[d]), 1.0), (int(sig[p]), -1.0)], s[p] + tt, math.inf, f"prec[{r}]")

    # berth intervals (7.13)-(7.15)
    unused = {i: cols[0][0] for i, j, cols in arcs if i < K and j == SINK}
    pairs = []
    for b in range(len(inst.berths)):
        nodes = [i for i in range(N) if L[i] == b]
        for x_ in range(len(nodes)):
            for y_ in range(x_ + 1, len(nodes)):
                i, j = nodes[x_], nodes[y_]
                pairs.append((i, j))
    for i, j in pairs:
        # can i come before j? needs dep_i <= a_j; can j come before i?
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
            # S >= z_iv - z_jv and S >= z_jv - z_iv
            for sign in (1.0, -1.0):
                terms = [(S, 1.0)]
                const = sign * (ki - kj)
                if ci is not None:
                    terms.append((ci, -sign))
                if cj is not None:
                    terms.append((cj, sign))
                if len(terms) == 1 and const <= 0:
                    continue
                mb.row(terms, const, math.inf, f"S[{i},{j},{v},{sign:+.0f}]")
        relax = []
        for node in (i, j):
            if node in unused:
                relax.append(unused[node])
        # i before j: sigma_i + s_i + T S <= a_j + M1 (1 - I) (+ M1 * unused)
        M1 = max(LS[i] + s[i] + T - EA[j], 0.0)
        M2 = max(LS[j] + s[j] + T - EA[i], 0.0)
        terms = [(int(sig[i]), 1.0), (S, T), (int(a[j]), -1.0), (I, M1)] + [(c, -M1) for c in relax]
        mb.row(terms, -math.inf, M1 - s[i], f"berth[{i}<{j}]")
        terms = [(int(sig[j]), 1.0), (S, T), (int(a[i]), -1.0), (I, -M2)] + [(c, -M2) for c in relax]
        mb.row(terms, -math.inf, -s[j], f"berth[{j}<{i}]")

    meta = {
        "formulation": "strong",
        "arcs": arcs,
        "a": a,
        "sigma": sig,
        "z": z,
        "flow": flow,
        "pairs": pairs,
    }
    return mb.build(meta)


# --------------------------------------------------------------------------- thesis
def _build_thesis(inst: ITTInstance) -> MilpModel:
    """(7.1)-(7.29) as written, three-index, loose big-M (reference for tiny instances)."""
    K, n = inst.n_vessels, inst.n_requests
    N = inst.n_nodes  # ends are N .. N+K-1
    w = inst.weights
    L = inst.node_berth
    D = inst.node_distance()
    DL = inst.node_loss()
    q = inst.node_load
    s = inst.node_service
    rel = inst.node_release
    due = inst.node_due
    lev = np.asarray(inst.speed_levels_mps, float)
    Q = inst.capacity_teu
    T = inst.berth_interval_s
    wmax, dmax = inst.max_wait_s, inst.max_delay_s
    H = inst.horizon_s + float(np.max(inst.distance_m)) / lev[0] + float(np.max(inst.lane_loss)) + T + wmax
    mb = ModelBuilder()
    ends = [N + v for v in range(K)]
    allnodes = list(range(N + K))
    req = list(range(K, N))
    integer_y = bool(np.all(np.abs(inst.volume_teu - np.round(inst.volume_teu)) < 1e-12))

    a = {}
    sig = {}
    for v in range(K):
        a[v] = sig[v] = mb.var(f"t[{v}]", inst.start_time_s, H)
        a[N + v] = mb.var(f"a_end[{v}]", inst.start_time_s, H)
    dly = {}
    for i in req:
        a[i] = mb.var(f"a[{i}]", rel[i] - wmax, due[i] + dmax - s[i])
        sig[i] = mb.var(f"sigma[{i}]", rel[i], due[i] + dmax - s[i])
        wv = mb.var(f"w[{i}]", 0.0, wmax, cost=w.c5)
        dly[i] = mb.var(f"d[{i}]", 0.0, dmax, cost=w.c6)
        # (7.10) with the max() of (7.9) as sigma_i >= max(a_i, t_min): w_i = sigma_i - a_i
        mb.row([(wv, 1.0), (sig[i], -1.0), (a[i], 1.0)], 0.0, 0.0, f"wait[{i}]")
        mb.row([(dly[i], 1.0), (sig[i], -1.0)], s[i] - due[i], math.inf, f"delay[{i}]")
    # c4: sojourn = sum_v (A_end - A_start)  (7.1)
    for v in range(K):
        mb.cost[a[N + v]] += w.c4
        mb.cost[a[v]] -= w.c4
    y = {}
    for i in allnodes:
        if i < K or i >= N:
            y[i] = mb.var(f"y[{i}]", 0.0, 0.0)  # (7.16)
        else:
            y[i] = mb.var(f"y[{i}]", 0.0, Q, integer=integer_y)  # (7.18)

    def dist(i: int, j: int) -> float:
        return 0.0 if (j >= N or i >= N) else float(D[i, j])

    # arc set A (ch. 7.3.1) plus start -> own end for an unused vessel
    arc_set = [(i, j) for i in req for j in req if i != j]
    arc_set += [(o, j) for o in range(K) for j in req]
    arc_set += [(i, e) for i in req for e in ends]
    arc_set += [(v, N + v) for v in range(K)]
    x = {}
    bvars: dict[tuple[int, int, int], list[tuple[int, int]]] = {}
    for v in range(K):
        for i, j in arc_set:
            dij = dist(i, j)
            xc = mb.binary(f"x[{i},{j},{v}]", w.c2 * inst.empty_mass_kg * dij)
            x[i, j, v] = xc
            cols = []
            if dij > 0:  # (7.21)-(7.23)
                for r, ur in enumerate(lev):
                    cols.append((mb.binary(f"b[{i},{j},{r},{v}]", w.c3 * ur * ur * dij), r))
                mb.row([(c, 1.0) for c, _ in cols] + [(xc, -1.0)], 0.0, 0.0, f"7.23[{i},{j},{v}]")
            bvars[i, j, v] = cols
            if i < K and K <= j < N:
                mb.cost[xc] += w.c1
            # (7.24): X_ijv = x_ijv y_j
            if dij > 0 and K <= j < N:
                X = mb.var(f"X[{i},{j},{v}]", 0.0, math.inf, cost=w.c2 * inst.container_mass_kg * dij)
                mb.row([(X, 1.0), (xc, -Q)], -math.inf, 0.0)
                mb.row([(X, 1.0), (y[j], -1.0)], -math.inf, 0.0)
                mb.row([(X, 1.0), (y[j], -1.0), (xc, -Q)], -Q, math.inf)
    z = {(i, v): mb.binary(f"z[{i},{v}]") for i in allnodes for v in range(K)}
    for i in allnodes:  # (7.2)
        mb.row([(z[i, v], 1.0) for v in range(K)], 1.0, 1.0, f"7.2[{i}]")
    for r in range(n):  # (7.3)
        for v in range(K):
            mb.row([(z[inst.pickup(r), v], 1.0), (z[inst.delivery(r), v], -1.0)], 0.0, 0.0)
    for v in range(K):  # (7.4), and each vessel its own end
        mb.lo[z[v, v]] = 1.0
        mb.lo[z[N + v, v]] = 1.0
    for v in range(K):
        for i in req:  # (7.5)
            mb.row([(x[i, j, v], 1.0) for (ii, j) in arc_set if ii == i] + [(z[i, v], -1.0)], 0.0, 0.0)
            mb.row([(x[j, i, v], 1.0) for (j, ii) in arc_set if ii == i] + [(z[i, v], -1.0)], 0.0, 0.0)
        mb.row([(x[i, j, v], 1.0) for (i, j) in arc_set if i == v], 1.0, 1.0, f"7.6[{v}]")
        mb.row([(x[i, j, v], 1.0) for (i, j) in arc_set if j == N + v], 1.0, 1.0, f"7.7[{v}]")
        for (i, j) in arc_set:  # arcs out of other vessels' starts / into other ends unused
            if (i < K and i != v) or (j >= N and j != N + v):
                mb.hi[x[i, j, v]] = 0.0
    for r in range(n):  # (7.8)
        mb.row([(a[inst.pickup(r)], 1.0), (a[inst.delivery(r)], -1.0)], -math.inf, 0.0)
    M1 = 2 * H
    for v in range(K):
        for (i, j) in arc_set:  # (7.27)
            xc = x[i, j, v]
            dij = dist(i, j)
            taus = [(c, dij / lev[r] + (float(DL[i, j]) if (i < N and j < N) else 0.0)) for c, r in bvars[i, j, v]]
            terms = [(sig[i], 1.0)] + [(c, tau) for c, tau in taus] + [(a[j], -1.0), (xc, M1)]
            mb.row(terms, -math.inf, M1 - s[i])
            terms = [(sig[i], 1.0)] + [(c, tau) for c, tau in taus] + [(a[j], -1.0), (xc, -M1)]
            mb.row(terms, -M1 - s[i], math.inf)
            # (7.28): y_j = y_i + q_i
            M2, m2 = Q + q[i] if i < N else Q, q[i] - Q if i < N else -Q
            qi = q[i] if i < N else 0.0
            mb.row([(y[i], 1.0), (y[j], -1.0), (xc, M2)], -math.inf, M2 - qi)
            mb.row([(y[i], 1.0), (y[j], -1.0), (xc, m2)], m2 - qi, math.inf)
    # berth clusters C_b (start nodes included, ends have no location)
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
                    # (7.29): sigma_f + s_f + T <= a_g + M3 (1 - Y_fg)
                    mb.row([(sig[f], 1.0), (a[g], -1.0), (Y, M1)] + relax, -math.inf, M1 - s[f] - T)
    meta = {"formulation": "thesis", "x": x, "b": bvars, "a": a, "sigma": sig, "arc_set": arc_set, "N": N}
    return mb.build(meta)


# --------------------------------------------------------------------------- decode
def decode(inst: ITTInstance, model: MilpModel, xval: np.ndarray) -> Schedule:
    """Turn a solution vector into a :class:`Schedule` (routes, times, loads, speeds)."""
    K = inst.n_vessels
    L = inst.node_berth
    lev = inst.speed_levels_mps
    a, sig = model.meta["a"], model.meta["sigma"]
    succ: dict[tuple[int, int], tuple[int, float | None]] = {}  # (vessel or -1, i) -> (j, speed)
    if model.meta["formulation"] == "strong":
        for i, j, cols in model.meta["arcs"]:
            for c, r in cols:
                if xval[c] > 0.5:
                    succ[-1, i] = (j, float(lev[r]) if r >= 0 else None)
    else:
        N = model.meta["N"]
        for (i, j, v), c in model.meta["x"].items():
            if xval[c] > 0.5:
                sp_ = None
                for cb, r in model.meta["b"][i, j, v]:
                    if xval[cb] > 0.5:
                        sp_ = float(lev[r])
                succ[v, i] = (SINK if j >= N else j, sp_)
    q = inst.node_load
    s = inst.node_service
    vessels = []
    for v in range(K):
        key = -1 if model.meta["formulation"] == "strong" else v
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
        vessels.append(VesselSchedule(vessel=v, visits=tuple(visits)))
    return Schedule(vessels=tuple(vessels))


def encode(inst: ITTInstance, model: MilpModel, schedule: Schedule) -> np.ndarray | None:
    """A solution vector of the strong model that represents ``schedule`` (warm start).

    Speeds are snapped to the nearest level; returns None when the schedule uses an arc or
    speed level the model eliminated.
    """
    if model.meta["formulation"] != "strong":
        raise WaterborneError("encode: only the strong formulation can be warm-started")
    x = np.zeros(model.n_cols)
    lev = inst.speed_levels_mps
    K = inst.n_vessels
    L = inst.node_berth
    colmap = {(i, j): cols for i, j, cols in model.meta["arcs"]}
    a, sig, z, flow = model.meta["a"], model.meta["sigma"], model.meta["z"], model.meta["flow"]
    vessel_of = {}
    times = {}
    q = inst.node_load
    for vs in schedule.vessels:
        v = vs.vessel
        visits = vs.visits
        t0 = visits[0].departure_s
        x[a[v]] = t0
        times[v] = (t0, t0, t0)
        nodes = [vis.node for vis in visits] + [SINK]
        load = 0.0
        for k in range(len(nodes) - 1):
            i, j = nodes[k], nodes[k + 1]
            cols = colmap.get((i, j))
            if not cols:
                return None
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
                x[a[j]] = vis.arrival_s
                x[sig[j]] = vis.service_start_s
                vessel_of[j] = v
                times[j] = (vis.arrival_s, vis.service_start_s, vis.departure_s)
    for r in range(inst.n_requests):
        v = vessel_of.get(inst.pickup(r))
        if v is None:
            return None
        x[z[r, v]] = 1.0
    for c, nm in enumerate(model.col_names):
        if nm.startswith("delay["):
            i = int(nm[6:-1])
            x[c] = max(0.0, times[i][2] - inst.node_due[i])
    used = {vs.vessel for vs in schedule.vessels if vs.used}
    for i, j in model.meta["pairs"]:
        Ic = model.col(f"I[{i},{j}]")
        Sc = model.col(f"S[{i},{j}]")
        vi = i if i < K else vessel_of[i]
        vj = j if j < K else vessel_of[j]
        x[Sc] = 1.0 if vi != vj else 0.0
        ti, tj = times[i], times[j]
        if (i < K and i not in used) or (j < K and j not in used):
            x[Ic] = 1.0
            continue
        x[Ic] = 1.0 if ti[2] <= tj[0] + 1e-6 else 0.0
    return x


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
    notes = []
    target = inst
    warm = warm_start
    if tighten and formulation == "strong" and (inst.max_wait_s > 0 or inst.max_delay_s > 0):
        sol_a = None
        for cap in STAGE_A_CAPS_S:
            wcap0, dcap0 = min(cap, inst.max_wait_s), min(cap, inst.max_delay_s)
            if cap > 0 and wcap0 >= inst.max_wait_s and dcap0 >= inst.max_delay_s:
                break  # the cap no longer restricts anything: solve the problem itself
            stage_a = inst.with_settings(max_wait_s=wcap0, max_delay_s=dcap0)
            if diagnose_instance(stage_a):
                continue
            if sol_a is not None and _out_of_time(deadline):
                break
            model_a, sol_a, ta = _solve_once(stage_a, deadline, mip_gap, backend, formulation, None)
            what = "no wait, no delay" if cap == 0 else f"wait, delay <= {cap:g} s"
            notes.append(f"stage A ({what}): {sol_a.status} in {ta:.2f} s")
            if sol_a.status != "infeasible" or _out_of_time(deadline):
                break
        if sol_a is not None and sol_a.x is not None and _no_time_for(inst, deadline, formulation):
            # the time limit is (nearly) spent: (A)'s schedule is feasible for the original problem
            notes.append("time limit reached after stage A: its schedule is returned")
            target = None
            final = (model_a, sol_a, stage_a)
            if sol_a.status == "optimal":
                sol_a.status, sol_a.mip_gap = "feasible", None
        elif sol_a is not None:
            lb = rest_lower_bound(inst, backend, _left(deadline)) if sol_a.status == "optimal" else None
            if sol_a.status == "optimal" and lb is not None:
                ub = float(sol_a.objective)
                w = inst.weights
                wcap = inst.max_wait_s if w.c5 <= 0 else min(inst.max_wait_s, max(ub - lb, 0.0) / w.c5)
                dcap = inst.max_delay_s if w.c6 <= 0 else min(inst.max_delay_s, max(ub - lb, 0.0) / w.c6)
                notes.append(f"UB {ub:.10g}, LB without c5/c6 {lb:.10g}: w_max -> {wcap:.3f} s, d_max -> {dcap:.3f} s")
                warm = decode(stage_a, model_a, sol_a.x)
                if wcap <= wcap0 + 1e-9 and dcap <= dcap0 + 1e-9:
                    # every schedule cheaper than (A)'s optimum is feasible for (A): it is optimal
                    target = None
                    final = (model_a, sol_a, stage_a)
                else:
                    target = inst.with_settings(max_wait_s=wcap, max_delay_s=dcap)
    if target is not None:
        model, sol, _ = _solve_once(target, deadline, mip_gap, backend, formulation, warm)
        final = (model, sol, target)
    model, sol, solved_inst = final
    total = time.perf_counter() - t_start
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

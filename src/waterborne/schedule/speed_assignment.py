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
from typing import Mapping, Sequence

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
    """Builder of (7.34)-(7.42): returns the MilpModel (``meta`` holds the decoding maps).

    ``routes[k]`` lists the remaining request nodes of vessel ``vessels[k]`` (default: k);
    ``state[k]`` is its :class:`VesselState`, or None for a vessel at its start berth with a
    free departure time (the initial schedule). ``relax_windows`` drops w_max and d_max.
    A leg between berths a, b takes d / u + ``inst.lane_loss[a, b]`` (the lane's time loss,
    zero in the thesis's model (7.35)); a leg under way takes remaining / u + the state's
    ``remaining_loss_s``.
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
    w = inst.weights
    L = inst.node_berth
    s_node = inst.node_service
    rel = inst.node_release
    due = inst.node_due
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
    ug = _tangent_points(u_lo, u_hi, n_tangents)
    mb = ModelBuilder()
    # per vessel: slots (node, a col, sigma col, s) and legs
    plan = []
    stays: dict[int, list[tuple[int, int, int, float, int]]] = {}  # berth -> (vessel k, a, sig, s, node)
    for k, (route, st) in enumerate(zip(routes, state)):
        v = vessels[k]
        route = [int(i) for i in route]
        if not route and st is not None:
            plan.append(None)
            continue
        entries = []
        now = inst.start_time_s if st is None else float(st.time_s)
        if st is None:
            # start node: free departure t_o >= start time
            t0 = mb.var(f"t[{v}]", inst.start_time_s, H)
            entries.append(("start", v, t0, t0, 0.0))
            prev_sig, prev_s, prev_berth = t0, 0.0, int(inst.start_berth[v])
            first_leg = None
            chain = [(t0, t0, 0.0, 0.0, None)]
        else:
            t0 = None
            prev_sig = prev_s = prev_berth = None
            first_leg = st
            chain = []
        legs = []
        for pos, node in enumerate(route):
            kind = inst.node_kind(node)
            if kind == START:
                raise WaterborneError(f"route of vessel {inst.vessel_ids[v]} contains a start node")
            lo_a = -math.inf if relax_windows else rel[node] - wmax
            a = mb.var(f"a[{v},{node}]", lo_a, H)
            sg = mb.var(f"sigma[{v},{node}]", rel[node], min(H, due[node] + dmax - s_node[node]))
            dl = mb.var(f"delay[{v},{node}]", 0.0, dmax, cost=w.c6)
            mb.row([(sg, 1.0), (a, -1.0)], 0.0, wmax, f"wait[{v},{node}]")
            mb.cost[sg] += w.c5
            mb.cost[a] -= w.c5
            mb.row([(dl, 1.0), (sg, -1.0)], s_node[node] - due[node], math.inf, f"delay_def[{v},{node}]")
            if pos == 0 and first_leg is not None:
                fs = first_leg
                if fs.at_berth:
                    arr = fs.time_s if fs.arrival_s is None else float(fs.arrival_s)
                    mb.lo[a] = mb.hi[a] = arr
                    mb.lo[a] = min(mb.lo[a], arr)
                    if fs.service_elapsed_s > 0:
                        st0 = fs.time_s - fs.service_elapsed_s
                        mb.lo[sg] = mb.hi[sg] = st0
                    else:
                        mb.lo[sg] = max(mb.lo[sg], fs.time_s)
                    # already at the berth: windows on the past are not re-decided
                    mb.lo[sg] = min(mb.lo[sg], mb.hi[sg])
                    mb.r_hi[-2] = math.inf  # wait row: the wait already happened
                    mb.hi[sg] = max(mb.hi[sg], mb.lo[sg])
                    legs.append(None)
                    chain.append((a, sg, float(s_node[node]), 0.0, mb.lo[a]))
                else:
                    dist = float(fs.remaining_distance_m)
                    dep = fs.time_s + float(fs.remaining_loss_s)
                    legs.append(_leg(mb, inst, v, -1, node, dist, None, a, dep, 0.0, speeds, lev, ug, u_lo, u_hi))
                    chain.append((a, sg, float(s_node[node]), 0.0, dep + (dist / u_hi if dist > 0 else 0.0)))
            else:
                dist = float(inst.distance_m[prev_berth, L[node]])
                oh = float(inst.lane_loss[prev_berth, L[node]]) if dist > 0.0 else 0.0
                legs.append(_leg(mb, inst, v, prev_node if pos else v, node, dist, prev_sig, a, None, prev_s + oh, speeds, lev, ug, u_lo, u_hi))
                chain.append((a, sg, float(s_node[node]), (dist / u_hi if dist > 0 else 0.0) + oh, None))
            entries.append(("node", node, a, sg, float(s_node[node])))
            stays.setdefault(int(L[node]), []).append((k, a, sg, float(s_node[node]), node))
            prev_sig, prev_s, prev_berth, prev_node = sg, float(s_node[node]), int(L[node]), node
        if st is None and route:
            stays.setdefault(int(inst.start_berth[v]), []).append((k, t0, t0, 0.0, v))
        # sojourn (7.34): c4 (last departure - start), last departure = sigma_last + s_last
        if route:
            mb.cost[prev_sig] += w.c4
            mb.offset += w.c4 * prev_s
            if t0 is not None:
                mb.cost[t0] -= w.c4
            else:
                mb.offset -= w.c4 * now
        elif t0 is not None:
            mb.hi[t0] = inst.start_time_s
        _tighten_chain(mb, chain, wmax)
        plan.append({"vessel": v, "entries": entries, "legs": legs, "state": st})
    # berth order between different vessels (7.39)-(7.40)
    pairs = []
    for b, items in stays.items():
        for x_ in range(len(items)):
            for y_ in range(x_ + 1, len(items)):
                ki, ai, si, svi, ni = items[x_]
                kj, aj, sj, svj, nj = items[y_]
                if ki == kj:
                    continue
                I = mb.binary(f"I[{ni}@{vessels[ki]},{nj}@{vessels[kj]}]")
                # per-pair big-M from the propagated time bounds
                M1 = max(mb.hi[si] + svi + T - mb.lo[aj], 0.0)
                M2 = max(mb.hi[sj] + svj + T - mb.lo[ai], 0.0)
                if mb.lo[si] + svi + T > mb.hi[aj] + 1e-9:
                    mb.hi[I] = 0.0  # i cannot come first
                if mb.lo[sj] + svj + T > mb.hi[ai] + 1e-9:
                    mb.lo[I] = 1.0  # j cannot come first
                # I = 1: sigma_i + s_i + T <= a_j ; I = 0: sigma_j + s_j + T <= a_i
                mb.row([(si, 1.0), (aj, -1.0), (I, M1)], -math.inf, M1 - svi - T)
                mb.row([(sj, 1.0), (ai, -1.0), (I, -M2)], -math.inf, -svj - T)
                pairs.append((I, ki, ni, kj, nj))
    model = mb.build({"plan": plan, "pairs": pairs, "speeds": speeds})
    return model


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
    """One leg into node j: a_j = departure + tau; returns (kind, columns) for decoding."""
    w = inst.weights
    if dist <= 0.0:
        if prev_sig is None:
            mb.row([(a_col, 1.0)], fixed_dep, fixed_dep)
        else:
            mb.row([(a_col, 1.0), (prev_sig, -1.0)], prev_s, prev_s)
        return ("none", dist, [])
    if speeds == "discrete":
        cols = [mb.binary(f"b[{v},{j},{r}]", w.c3 * u * u * dist) for r, u in enumerate(lev)]
        mb.row([(c, 1.0) for c in cols], 1.0, 1.0)
        terms = [(a_col, 1.0)] + [(c, -dist / u) for c, u in zip(cols, lev)]
        if prev_sig is None:
            mb.row(terms, fixed_dep, fixed_dep)
        else:
            mb.row(terms + [(prev_sig, -1.0)], prev_s, prev_s)
        return ("discrete", dist, cols)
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
    return ("continuous", dist, [tau])


def _decode(inst: ITTInstance, model, x: np.ndarray, routes, state) -> Schedule:
    lev = np.asarray(inst.speed_levels_mps, float)
    q = inst.node_load
    out = {}
    for k, p in enumerate(model.meta["plan"]):
        if p is None:
            continue
        v = p["vessel"]
        st = p["state"]
        visits = []
        if st is None:
            t0 = float(x[p["entries"][0][2]])
            visits.append(Visit(node=v, arrival_s=t0, service_start_s=t0, departure_s=t0))
            load = 0.0
            nodes = p["entries"][1:]
        else:
            t = float(st.time_s)
            visits.append(Visit(node=v, arrival_s=t, service_start_s=t, departure_s=t))
            load = float(st.load_teu)
            nodes = p["entries"]
        for (tag, node, a, sg, sv), leg in zip(nodes, p["legs"]):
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


_BACKEND = HighsBackend()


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
        return _BACKEND.solve(model, time_limit_s, 1e-6, None if incumbent is None else incumbent[1])
    status, x, obj, nodes = solve_by_branching(model, incumbent=incumbent)
    if status in ("optimal", "infeasible"):
        return MilpSolution(status, x, obj, obj, 0.0 if x is not None else None, time.perf_counter() - t0,
                            "highs-lp-bnb", f"{status}, {nodes} LP nodes")
    return _BACKEND.solve(model, time_limit_s, 1e-6)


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
    for I, _ki, ni, _kj, nj in model.meta["pairs"]:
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
            lb_sol = _BACKEND.solve(lp)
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
    sched = _decode(inst, model, sol.x, routes, state)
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

"""Plain pickup-and-delivery with hard time windows (PDPTW), Li & Lim benchmark format.

This module validates the core routing layer of the ITT heuristic (pairing, precedence,
capacity, hard windows) against the public Li & Lim (2001) instances, independently of the
vessel-specific parts of ch. 7 (speeds, energy, soft windows, berth intervals).

Problem (the literature's, not the thesis's): a depot 0 and ``n`` paired task nodes; each
vehicle route starts at the depot at time 0 and returns there by the depot's latest time.
With travel time ``t_ij = d_ij / S`` (``S`` the file's speed: 1 in the public set, or 0
where the field is unused, read as 1) and ``d_ij`` the unrounded Euclidean distance,
service at node ``j`` starts at

    b_j = max(b_i + s_i + t_ij, e_j)    and must satisfy   b_j <= l_j,

the load after each node stays in ``[0, Q]``, each request's pickup precedes its delivery
on the same route and every task node is served exactly once. The objective is
hierarchical: first the number of routes, then the total distance ``sum d_ij``.

Pieces:

- :func:`read_pdptw` reads a file (format in ``data/lilim/FORMAT.md``), raising
  :class:`~waterborne.errors.WaterborneError` naming the file and line of any problem;
- :func:`check_pdptw` is an independent feasibility checker listing every broken rule;
- :func:`solve_pdptw` solves with PyVRP (paired "shipments"), a fixed cost per vehicle
  larger than any total distance making the objective lexicographic;
- :func:`waterborne.jobs.pdptw.pdptw_job` backs ``waterborne pdptw INSTANCE_FILE --time-limit SECONDS``.
"""

from __future__ import annotations

import logging
import math
import os
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Sequence

import numpy as np

from waterborne.errors import WaterborneError

log = logging.getLogger(__name__)

#: Integer scaling of distances and times handed to PyVRP (which works in integers).
#: Durations are rounded up and latest times down, so a PyVRP-feasible route is feasible
#: for the unrounded data; the checker confirms it on the exact floats.
PYVRP_SCALE = 1000

#: Tolerance of the checker on times (s) and loads.
TIME_TOL = 1e-6


@dataclass(frozen=True, eq=False)
class PDPTWInstance:
    """A PDPTW instance in the Li & Lim layout; node 0 is the depot, arrays are (n+1,)."""

    name: str
    n_vehicles: int  # K, an upper bound on the routes
    capacity: float  # Q
    speed: float  # S: travel time = distance / S
    xy: np.ndarray  # (n+1, 2)
    demand: np.ndarray  # (n+1,) > 0 pickup, < 0 delivery, 0 depot
    earliest: np.ndarray  # (n+1,)
    latest: np.ndarray  # (n+1,)
    service: np.ndarray  # (n+1,)
    pickup_of: np.ndarray  # (n+1,) on a delivery node its pickup, else 0
    delivery_of: np.ndarray  # (n+1,) on a pickup node its delivery, else 0
    source: str = ""

    @property
    def n_nodes(self) -> int:
        """Task nodes (depot excluded)."""
        return len(self.demand) - 1

    @property
    def pickups(self) -> list[int]:
        """Pickup node ids in file order."""
        return [int(i) for i in np.flatnonzero(self.delivery_of) if i > 0]

    def distance_matrix(self) -> np.ndarray:
        """Unrounded Euclidean distances d_ij, shape (n+1, n+1)."""
        diff = self.xy[:, None, :] - self.xy[None, :, :]
        return np.sqrt(np.sum(diff * diff, axis=-1))


def _number(token: str, where: str, what: str) -> float:
    try:
        value = float(token)
    except ValueError:
        raise WaterborneError(f"{where}: field {what}: expected a number, got {token!r}") from None
    if not math.isfinite(value):
        raise WaterborneError(f"{where}: field {what}: expected a finite number, got {token!r}")
    return value


_NODE_FIELDS = ("id", "x", "y", "demand", "earliest", "latest", "service", "pickup", "delivery")


def read_pdptw(path: str | os.PathLike) -> PDPTWInstance:
    """Read a Li & Lim PDPTW file (header ``K Q S``, then one 9-field line per node).

    Blank lines are skipped, fields are split on any whitespace (TAB/CRLF in the public
    files). Checks: header with K >= 1 integer, Q > 0, S >= 0 (some published files have
    S = 0: the field is unused there, travel time equals distance, so S = 0 is read as 1
    with a logged warning); node ids 0..n in line order; depot first with demand 0; every
    other node a pickup (demand > 0, ``delivery`` link) or a delivery (demand < 0,
    ``pickup`` link) whose partner links back with the opposite demand; ``earliest <=
    latest``; ``service >= 0``; every request servable on its own (:func:`request_conflicts`).
    A last line with too few fields, or a pair link past the last line, is reported as a
    file that looks truncated. Raises :class:`WaterborneError` naming the file and line.
    """
    p = Path(path)
    if not p.is_file():
        raise WaterborneError(f"{p}: PDPTW instance file not found")
    try:
        text = p.read_text(encoding="utf-8", errors="strict")
    except (OSError, UnicodeDecodeError) as exc:
        raise WaterborneError(f"{p}: cannot read the PDPTW instance as text ({exc})") from None
    try:
        return _parse_pdptw(p, text)
    except WaterborneError as exc:
        # a file cut in the middle of a line ends without a line break (the published
        # files end every line in CRLF): say so beside whatever the cut line broke
        if text.strip() and not text.endswith(("\n", "\r")) and "truncated" not in str(exc):
            last = len(text.splitlines())
            raise WaterborneError(
                f"{exc} (the file looks truncated: its last line {p}:{last} ends without a line break)"
            ) from None
        raise


def _parse_pdptw(p: Path, text: str) -> PDPTWInstance:
    """The checks of :func:`read_pdptw` on the file's text, in file order: the header
    (:func:`_parse_header`), the node lines (:func:`_parse_nodes`), the pair links
    (:func:`_check_pairs`), then every request on its own (:func:`request_conflicts`)."""
    rows: list[tuple[int, list[str]]] = []
    for lineno, raw in enumerate(text.splitlines(), start=1):
        toks = raw.split()
        if toks:
            rows.append((lineno, toks))
    if not rows:
        raise WaterborneError(f"{p}: empty file, expected a header line 'K Q S' and node lines")
    K, Q, S = _parse_header(p, *rows[0])
    nodes = rows[1:]
    if len(nodes) < 3:
        raise WaterborneError(
            f"{p}: expected a depot line and at least one pickup and one delivery line, "
            f"got {len(nodes)} node line(s)"
        )
    table, lines = _parse_nodes(p, nodes)
    demand = table[:, 3]
    pick = table[:, 7].astype(int)
    deliv = table[:, 8].astype(int)
    _check_pairs(p, lines, demand, pick, deliv)
    inst = PDPTWInstance(
        name=p.stem,
        n_vehicles=int(K),
        capacity=float(Q),
        speed=float(S),
        xy=table[:, 1:3].copy(),
        demand=demand.copy(),
        earliest=table[:, 4].copy(),
        latest=table[:, 5].copy(),
        service=table[:, 6].copy(),
        pickup_of=pick,
        delivery_of=deliv,
        source=str(p),
    )
    conflicts = request_conflicts(inst, lines)
    if conflicts:
        more = f" (and {len(conflicts) - 5} more)" if len(conflicts) > 5 else ""
        raise WaterborneError(
            f"{p}: infeasible instance, expected every request to be servable on its own: "
            + "; ".join(conflicts[:5]) + more
        )
    return inst


def _parse_header(p: Path, hline: int, htoks: list[str]) -> tuple[float, float, float]:
    """The header 'K Q S': K >= 1 vehicles (an integer), capacity Q > 0, speed S >= 0
    (0, unused in published files, is read as 1: travel time = distance). Returns (K, Q, S)."""
    hw = f"{p}:{hline}"
    if len(htoks) < 3:
        raise WaterborneError(
            f"{hw}: header: expected 3 fields 'vehicles capacity speed', got {len(htoks)}"
        )
    K = _number(htoks[0], hw, "vehicles")
    Q = _number(htoks[1], hw, "capacity")
    S = _number(htoks[2], hw, "speed")
    if K < 1 or K != int(K):
        raise WaterborneError(f"{hw}: header field vehicles: expected an integer >= 1, got {htoks[0]}")
    if Q <= 0:
        raise WaterborneError(f"{hw}: header field capacity: expected > 0, got {htoks[1]}")
    if S < 0:
        raise WaterborneError(f"{hw}: header field speed: expected >= 0 (0: unused), got {htoks[2]}")
    if S == 0:
        # published Li & Lim files carry 0 where the field is unused: travel time = distance
        log.warning("%s: header field speed is 0: ignored, travel time = distance (speed 1)", hw)
        S = 1.0
    return K, Q, S


def _parse_nodes(p: Path, nodes: list[tuple[int, list[str]]]) -> tuple[np.ndarray, list[int]]:
    """The node lines: 9 numeric fields each, ids 0..n in line order, pair links that are
    node ids (a link past the last line: the file looks truncated), earliest <= latest,
    service >= 0. Returns the (n + 1, 9) table and the line number of each node."""
    table = np.zeros((len(nodes), 9))
    lines = []
    last_line = nodes[-1][0]
    for k, (lineno, toks) in enumerate(nodes):
        where = f"{p}:{lineno}"
        if len(toks) != 9:
            cut = " (the file looks truncated: cut in the middle of its last line)" if (
                len(toks) < 9 and lineno == last_line
            ) else ""
            raise WaterborneError(
                f"{where}: expected 9 fields ({' '.join(_NODE_FIELDS)}), got {len(toks)}{cut}"
            )
        vals = [_number(t, where, name) for t, name in zip(toks, _NODE_FIELDS)]
        if vals[0] != k:
            raise WaterborneError(f"{where}: field id: expected node {k} (ids in line order from 0), got {toks[0]}")
        for j in (7, 8):
            if vals[j] != int(vals[j]) or not (0 <= vals[j] < len(nodes)):
                cut = (
                    f" (the file looks truncated: it ends at line {last_line} after node {len(nodes) - 1})"
                    if vals[j] == int(vals[j]) and vals[j] >= len(nodes) else ""
                )
                raise WaterborneError(
                    f"{where}: field {_NODE_FIELDS[j]}: expected a node id in 0..{len(nodes) - 1}, got {toks[j]}{cut}"
                )
        if vals[4] > vals[5]:
            raise WaterborneError(f"{where}: time window: expected earliest <= latest, got {toks[4]} > {toks[5]}")
        if vals[6] < 0:
            raise WaterborneError(f"{where}: field service: expected >= 0, got {toks[6]}")
        table[k] = vals
        lines.append(lineno)
    return table, lines


def _check_pairs(p: Path, lines: list[int], demand: np.ndarray, pick: np.ndarray, deliv: np.ndarray) -> None:
    """The depot (node 0) has demand 0 and links 0 0; every other node is a pickup (demand
    > 0, a delivery link) or a delivery (demand < 0, a pickup link) whose partner links back,
    a pickup's delivery with the opposite demand."""
    if demand[0] != 0 or pick[0] != 0 or deliv[0] != 0:
        raise WaterborneError(f"{p}:{lines[0]}: depot (node 0): expected demand 0 and pair links 0 0")
    for i in range(1, len(lines)):
        where = f"{p}:{lines[i]}"
        if demand[i] > 0:
            j = deliv[i]
            if pick[i] != 0 or j == 0:
                raise WaterborneError(
                    f"{where}: pickup node {i} (demand > 0): expected pickup field 0 and a delivery node id"
                )
            if pick[j] != i or deliv[j] != 0:
                raise WaterborneError(
                    f"{where}: pickup node {i} names delivery {j}, but line {lines[j]} does not name {i} as its pickup"
                )
            if demand[j] != -demand[i]:
                raise WaterborneError(
                    f"{where}: pickup node {i} demand {demand[i]:g}: expected its delivery {j} "
                    f"(line {lines[j]}) to have demand {-demand[i]:g}, got {demand[j]:g}"
                )
        elif demand[i] < 0:
            j = pick[i]
            if deliv[i] != 0 or j == 0:
                raise WaterborneError(
                    f"{where}: delivery node {i} (demand < 0): expected a pickup node id and delivery field 0"
                )
            if deliv[j] != i:
                raise WaterborneError(
                    f"{where}: delivery node {i} names pickup {j}, but line {lines[j]} does not name {i} as its delivery"
                )
        else:
            raise WaterborneError(f"{where}: node {i}: expected a non-zero demand (pickup > 0 or delivery < 0)")


def request_conflicts(inst: PDPTWInstance, lines: Sequence[int] | None = None) -> list[str]:
    """Requests that no route can serve, even alone; ``[]`` when each could be.

    A pair whose demand exceeds the capacity Q is infeasible. For the pair (p, d), a vehicle leaving the depot at its earliest time ``e_0`` starts
    the pickup at ``b_p = max(e_p, e_0 + t_0p)`` at the earliest and the delivery at
    ``b_d = max(e_d, b_p + s_p + t_pd)``; the pair is infeasible when ``b_p > l_p``, when
    the delivery window closes before the pickup's opens (``l_d < e_p``), when
    ``b_d > l_d`` (window closes before pickup open + service + travel), or when the
    vehicle cannot be back at the depot by ``l_0`` (``b_d + s_d + t_d0 > l_0``). Each
    message names the pair (and their file lines when ``lines``, the line of each node,
    is given), so a user reads which request to fix instead of a solver's message.
    """
    dist = inst.distance_matrix()
    t = dist / inst.speed
    e, l, s = inst.earliest, inst.latest, inst.service
    out: list[str] = []

    def name(i: int) -> str:
        return f"node {i} (line {lines[i]})" if lines is not None else f"node {i}"

    for p in inst.pickups:
        d = int(inst.delivery_of[p])
        pair = f"request pickup {name(p)} -> delivery {name(d)}"
        if inst.demand[p] > inst.capacity + TIME_TOL:
            out.append(f"{pair}: demand {inst.demand[p]:g} exceeds the vehicle capacity {inst.capacity:g}")
            continue
        bp = max(float(e[p]), float(e[0]) + float(t[0, p]))
        if bp > l[p] + TIME_TOL:
            out.append(f"{pair}: pickup window closes at {l[p]:g}, before a vehicle from the depot "
                       f"can arrive at {bp:.4g}")
            continue
        if l[d] < e[p] - TIME_TOL:
            out.append(f"{pair}: delivery window closes at {l[d]:g}, before the pickup's opens at {e[p]:g}")
            continue
        bd = max(float(e[d]), bp + float(s[p]) + float(t[p, d]))
        if bd > l[d] + TIME_TOL:
            out.append(f"{pair}: delivery window closes at {l[d]:g}, before pickup open + service + "
                       f"travel = {bp:g} + {s[p]:g} + {t[p, d]:.4g} = {bp + s[p] + t[p, d]:.4g}")
            continue
        back = bd + float(s[d]) + float(t[d, 0])
        if back > l[0] + TIME_TOL:
            out.append(f"{pair}: a vehicle serving it cannot be back at the depot before its latest "
                       f"time {l[0]:g} (earliest return {back:.4g})")
    return out


def subinstance(inst: PDPTWInstance, n_requests: int) -> PDPTWInstance:
    """The depot and the first ``n_requests`` pickups of ``inst`` with their deliveries, renumbered."""
    keep_p = inst.pickups[:n_requests]
    keep = [0] + keep_p + [int(inst.delivery_of[i]) for i in keep_p]
    new = {old: k for k, old in enumerate(keep)}
    pick = np.array([new.get(int(inst.pickup_of[o]), 0) for o in keep])
    deliv = np.array([new.get(int(inst.delivery_of[o]), 0) for o in keep])
    idx = np.array(keep)
    return PDPTWInstance(
        name=f"{inst.name}[:{n_requests}]",
        n_vehicles=inst.n_vehicles,
        capacity=inst.capacity,
        speed=inst.speed,
        xy=inst.xy[idx],
        demand=inst.demand[idx],
        earliest=inst.earliest[idx],
        latest=inst.latest[idx],
        service=inst.service[idx],
        pickup_of=pick,
        delivery_of=deliv,
        source=inst.source,
    )


def route_distance(inst: PDPTWInstance, routes: Sequence[Sequence[int]]) -> float:
    """Total distance of the routes, depot legs included: sum of unrounded Euclidean arcs."""
    total = 0.0
    for route in routes:
        if not route:
            continue
        path = [0, *route, 0]
        for a, b in zip(path[:-1], path[1:]):
            total += math.hypot(inst.xy[a, 0] - inst.xy[b, 0], inst.xy[a, 1] - inst.xy[b, 1])
    return total


def check_pdptw(inst: PDPTWInstance, routes: Sequence[Sequence[int]]) -> list[str]:
    """Every violated rule of a PDPTW solution, in words; ``[]`` when feasible.

    ``routes`` lists task node ids per vehicle (depot left out; empty routes ignored).
    Rules: node ids valid; each task node served exactly once; at most K routes; pickup and
    delivery of a request on the same route, pickup first; load after every node within
    [0, Q]; service start ``b_j = max(b_i + s_i + d_ij/S, e_j) <= l_j`` at every node and
    the return to the depot by the depot's latest time. Written independently of the solver.
    """
    problems: list[str] = []
    n = inst.n_nodes
    used = [list(map(int, r)) for r in routes if len(r) > 0]
    if len(used) > inst.n_vehicles:
        problems.append(f"{len(used)} routes used, only {inst.n_vehicles} vehicles available")
    seen: dict[int, int] = {}
    for k, route in enumerate(used):
        for i in route:
            if not (1 <= i <= n):
                problems.append(f"route {k}: node {i} is not a task node (expected 1..{n})")
                continue
            if i in seen:
                problems.append(f"node {i} served more than once (routes {seen[i]} and {k})")
            else:
                seen[i] = k
    missing = [i for i in range(1, n + 1) if i not in seen]
    if missing:
        problems.append(f"{len(missing)} task node(s) not served: {missing[:20]}")
    for k, route in enumerate(used):
        pos = {i: t for t, i in enumerate(route)}
        load = 0.0
        time_now = 0.0
        prev = 0
        for t, i in enumerate(route):
            if not (1 <= i <= n):
                continue
            dij = math.hypot(inst.xy[prev, 0] - inst.xy[i, 0], inst.xy[prev, 1] - inst.xy[i, 1])
            arrive = time_now + (inst.service[prev] if prev else 0.0) + dij / inst.speed
            start = max(arrive, float(inst.earliest[i]))
            if start > inst.latest[i] + TIME_TOL:
                problems.append(
                    f"route {k}: node {i} service starts at {start:.4f}, after its latest time {inst.latest[i]:g}"
                )
            time_now = start
            prev = i
            load += inst.demand[i]
            if load > inst.capacity + TIME_TOL:
                problems.append(f"route {k}: load {load:g} after node {i} exceeds capacity {inst.capacity:g}")
            if inst.demand[i] > 0:
                d = int(inst.delivery_of[i])
                if d not in pos:
                    problems.append(f"route {k}: pickup {i} is on this route but its delivery {d} is not")
                elif pos[d] < t:
                    problems.append(f"route {k}: delivery {d} is visited before its pickup {i}")
            else:
                pk = int(inst.pickup_of[i])
                if pk not in pos:
                    problems.append(f"route {k}: delivery {i} is on this route but its pickup {pk} is not")
            if load < -TIME_TOL:
                problems.append(f"route {k}: load {load:g} after node {i} is negative")
        d0 = math.hypot(inst.xy[prev, 0] - inst.xy[0, 0], inst.xy[prev, 1] - inst.xy[0, 1])
        back = time_now + (inst.service[prev] if prev else 0.0) + d0 / inst.speed
        if back > inst.latest[0] + TIME_TOL:
            problems.append(f"route {k}: returns to the depot at {back:.4f}, after its latest time {inst.latest[0]:g}")
    return problems


@dataclass
class PDPTWSolution:
    """A solved PDPTW: routes (task node ids per vehicle), objective pair, check result."""

    instance: str
    routes: list[list[int]]
    vehicles: int
    distance: float
    feasible: bool
    time_s: float
    violations: list[str] = field(default_factory=list)

    def summary(self) -> dict[str, object]:
        """The JSON object printed by the CLI."""
        return {
            "instance": self.instance,
            "vehicles": int(self.vehicles),
            "distance": round(float(self.distance), 6),
            "feasible": bool(self.feasible),
            "time_s": round(float(self.time_s), 3),
        }


def _pyvrp_data(inst: PDPTWInstance):
    """PyVRP problem data: one depot, a homogeneous fleet, one shipment per request.

    Distances are ``round(d_ij * SCALE)``, durations ``ceil(d_ij / S * SCALE)``, earliest
    times ``ceil``, latest times ``floor`` (conservative). The fixed cost per vehicle
    exceeds the largest possible total distance so fewer vehicles always win (the
    lexicographic objective of the benchmark).
    """
    import pyvrp

    sc = PYVRP_SCALE
    dist = inst.distance_matrix()
    dist_i = np.rint(dist * sc).astype(np.int64)
    dur_i = np.ceil(dist / inst.speed * sc - 1e-9).astype(np.int64)
    np.fill_diagonal(dur_i, 0)
    early = np.ceil(inst.earliest * sc - 1e-9).astype(np.int64)
    late = np.floor(inst.latest * sc + 1e-9).astype(np.int64)
    serv = np.ceil(inst.service * sc - 1e-9).astype(np.int64)
    if np.all(inst.demand == np.round(inst.demand)) and inst.capacity == int(inst.capacity):
        load_scale = 1
    else:
        load_scale = 1000
    cap = int(math.floor(inst.capacity * load_scale + 1e-9))
    locations = [pyvrp.Location(float(x), float(y)) for x, y in inst.xy]
    depot = pyvrp.Depot(0, tw_early=int(early[0]), tw_late=int(late[0]))
    n_arcs = inst.n_nodes + inst.n_vehicles + 1
    fixed = int(n_arcs * (int(dist_i.max()) + 1))
    vtype = pyvrp.VehicleType(
        num_available=inst.n_vehicles,
        capacity=[cap],
        fixed_cost=fixed,
        tw_early=int(early[0]),
        tw_late=int(late[0]),
    )
    shipments = []
    for i in inst.pickups:
        d = int(inst.delivery_of[i])
        amount = int(math.ceil(inst.demand[i] * load_scale - 1e-9))
        shipments.append(
            pyvrp.Shipment(
                i,
                d,
                pickup_tw_early=int(early[i]),
                pickup_tw_late=int(late[i]),
                pickup_service_duration=int(serv[i]),
                delivery_tw_early=int(early[d]),
                delivery_tw_late=int(late[d]),
                delivery_service_duration=int(serv[d]),
                amount=[amount],
                name=str(i),
            )
        )
    data = pyvrp.ProblemData(locations, [], [depot], [vtype], [dist_i], [dur_i], [], shipments)
    return data, [int(i) for i in inst.pickups]


def _pyvrp_routes(solution, pickups: list[int], inst: PDPTWInstance) -> list[list[int]]:
    """Task node ids per route from a PyVRP solution (shipment index -> pickup/delivery)."""
    routes = []
    for route in solution.routes():
        nodes = []
        for act in route:
            if act.is_shipment():
                p = pickups[act.idx]
                nodes.append(p if act.is_pickup() else int(inst.delivery_of[p]))
        if nodes:
            routes.append(nodes)
    return routes


def solve_pdptw(inst: PDPTWInstance, time_limit_s: float, seed: int = 0) -> PDPTWSolution:
    """Solve a PDPTW (vehicles first, then distance) within ``time_limit_s`` seconds.

    PyVRP's iterated local search over paired shipments; its result is checked with
    :func:`check_pdptw` on the unrounded data. Solver failures are logged and reported
    as an infeasible, empty solution rather than raised.
    """
    if not (time_limit_s > 0):
        raise WaterborneError(f"time limit: expected a positive number of seconds, got {time_limit_s}")
    t0 = time.perf_counter()
    over = [i for i in inst.pickups if inst.demand[i] > inst.capacity]
    if over:
        log.warning("%s: requests at pickups %s exceed capacity %g", inst.name, over[:10], inst.capacity)
    conflicts = request_conflicts(inst)
    if conflicts:  # PyVRP would refuse with an internal message or find nothing: name the pairs
        return PDPTWSolution(
            instance=inst.name, routes=[], vehicles=0, distance=0.0, feasible=False,
            time_s=time.perf_counter() - t0, violations=conflicts,
        )
    routes: list[list[int]] = []
    try:
        import pyvrp
        from pyvrp.stop import MaxRuntime

        data, pickups = _pyvrp_data(inst)
        # leave a little room for extracting and checking the solution
        remaining = time_limit_s - (time.perf_counter() - t0)
        budget = max(0.05, 0.97 * remaining - 0.05)
        res = pyvrp.solve(data, stop=MaxRuntime(budget), seed=seed, collect_stats=False, display=False)
        routes = _pyvrp_routes(res.best, pickups, inst)
    except Exception as exc:  # solver failure at run time: log and go on
        log.error("%s: PyVRP failed: %s", inst.name, exc)
    violations = check_pdptw(inst, routes) if routes else ["no solution found"]
    return PDPTWSolution(
        instance=inst.name,
        routes=routes,
        vehicles=len(routes),
        distance=route_distance(inst, routes),
        feasible=not violations,
        time_s=time.perf_counter() - t0,
        violations=violations,
    )


def format_pdptw(inst: PDPTWInstance) -> str:
    """The instance as Li & Lim text (TAB-separated, the inverse of :func:`read_pdptw`)."""

    def num(v: float) -> str:
        return str(int(v)) if float(v) == int(v) else repr(float(v))

    out = ["\t".join((num(inst.n_vehicles), num(inst.capacity), num(inst.speed)))]
    for i in range(len(inst.demand)):
        row = (
            i,
            inst.xy[i, 0],
            inst.xy[i, 1],
            inst.demand[i],
            inst.earliest[i],
            inst.latest[i],
            inst.service[i],
            inst.pickup_of[i],
            inst.delivery_of[i],
        )
        out.append("\t".join(num(v) for v in row))
    return "\r\n".join(out) + "\r\n"

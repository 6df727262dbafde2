"""Diagnosis of ITT input that no schedule can satisfy, before any solver runs.

Checks one request at a time, so that the message names the request and the numbers:
volume over capacity Q (7.18), and time: even sailing at the fastest speed level from the
nearest vessel start, the delivery cannot end by due + d_max ((7.10), (7.12)).
"""

from __future__ import annotations

from waterborne.schedule.bounds import node_bounds, shortest_paths
from waterborne.schedule.instance import ITTInstance


def diagnose_instance(inst: ITTInstance) -> list[str]:
    """Sentences naming each request that cannot be served at all; [] when none is found."""
    out: list[str] = []
    nb = node_bounds(inst)
    spd = shortest_paths(inst.distance_m)
    for r, rid in enumerate(inst.request_ids):
        o, d = inst.berths[inst.origin[r]], inst.berths[inst.destination[r]]
        if inst.volume_teu[r] > inst.capacity_teu + 1e-9:
            out.append(
                f"request {rid} ({o} -> {d}): volume {inst.volume_teu[r]:g} TEU exceeds the vessel "
                f"capacity Q = {inst.capacity_teu:g} TEU"
            )
        p, q = inst.pickup(r), inst.delivery(r)
        end = nb.earliest_start[q] + inst.service_s[r]
        latest = inst.due_s[r] + inst.max_delay_s
        if end > latest + 1e-6:
            reach = min(spd[b, inst.origin[r]] for b in inst.start_berth)
            out.append(
                f"request {rid} ({o} -> {d}): cannot be delivered in time even at the maximum "
                f"delay: pickup can start at {nb.earliest_start[p]:.1f} s at the earliest "
                f"(release {inst.release_s[r]:.1f} s, nearest vessel {reach:.0f} m away), sailing "
                f"{spd[inst.origin[r], inst.destination[r]]:.0f} m at the fastest level "
                f"{nb.u_fast:.2f} m/s, the delivery ends at {end:.1f} s at the earliest, after due "
                f"{inst.due_s[r]:.1f} s + maximum delay {inst.max_delay_s:.1f} s = {latest:.1f} s"
            )
    return out


def diagnose_conflicts(inst: ITTInstance, time_limit_s: float = 5.0) -> list[str]:
    """After the MILP proved the whole set infeasible: name pairs of requests that conflict.

    Solves the two-request sub-problem (whole fleet) for every pair; a pair that is
    infeasible on its own is named with the reason classes the model covers. When every
    pair is feasible, says that only the full set conflicts (fleet size, berth intervals).
    """
    from itertools import combinations

    from waterborne.schedule.milp import solve_milp

    out: list[str] = []
    for r1, r2 in combinations(range(inst.n_requests), 2):
        sub = inst.subset([r1, r2])
        if diagnose_instance(sub):
            continue
        res = solve_milp(sub, time_limit_s=time_limit_s)
        if res.status == "infeasible":
            a, b = inst.request_ids[r1], inst.request_ids[r2]
            out.append(
                f"requests {a} and {b} cannot both be served by the fleet of {inst.n_vessels} vessel(s) "
                f"within their windows plus the maximum wait {inst.max_wait_s:g} s / delay "
                f"{inst.max_delay_s:g} s (capacity Q = {inst.capacity_teu:g} TEU, berth interval "
                f"T = {inst.berth_interval_s:g} s)"
            )
    if not out:
        ids = ", ".join(inst.request_ids)
        out.append(
            f"every request and every pair of requests can be served, but not all of {ids} together "
            f"with {inst.n_vessels} vessel(s): more vessels, wider windows or a larger maximum delay are needed"
        )
    return out


def berth_load(inst: ITTInstance) -> dict[str, dict[str, float]]:
    """How much of its time each berth must serve: per berth, the number of services there, the
    service time they need (Σ s), that plus the berth interval T between every two of them
    (Σ s + (n − 1) T: the need when no vessel serves two of them in one stay, (7.13)–(7.15)),
    and the span from the first release to the last due time plus d_max of the requests served
    there. ``share`` = (Σ s + (n − 1) T) / span; above 1 some request at that berth must be
    served late whatever the schedule, unless vessels combine services in one stay; well below
    it queues still grow (the generated 12-vessel port with 60 requests in 3600 s needs 83 % at
    its busiest berth, and its initial schedule plans 38.7 % non-performance; the busy port
    34 %, with none planned)."""
    out: dict[str, dict[str, float]] = {}
    T = float(inst.berth_interval_s)
    for b, bid in enumerate(inst.berths):
        reqs = [r for r in range(inst.n_requests) if inst.origin[r] == b or inst.destination[r] == b]
        if not reqs:
            continue
        n = sum((inst.origin[r] == b) + (inst.destination[r] == b) for r in reqs)
        service = float(sum(inst.service_s[r] * ((inst.origin[r] == b) + (inst.destination[r] == b)) for r in reqs))
        need = service + (n - 1) * T
        span = max(float(max(inst.due_s[r] for r in reqs)) + float(inst.max_delay_s) - float(min(inst.release_s[r] for r in reqs)), 1e-9)
        out[bid] = {"services": float(n), "service_s": service, "need_s": need, "span_s": span, "share": need / span}
    return out

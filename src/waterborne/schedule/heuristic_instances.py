"""Synthetic port instances of any size with a known feasible ("planted") schedule.

The thesis model leaves a vessel no idle time between services except a bounded wait
w_max before each service (7.9)-(7.11), so uniformly random requests over a long horizon
are mostly infeasible for a small fleet. :func:`planted_port_instance` therefore builds the
requests from a schedule: each vessel sails from its start berth from request to request
(pickup, sail loaded, deliver, sail empty to the next pickup) at random speed levels, with
no waiting; stays at a berth by different vessels are kept at least T apart (7.13)-(7.15)
by resampling the next request. Each request's window then contains its planted service
with random slack on both sides. The planted schedule satisfies every rule and is
returned with the instance, so it is also an upper bound on the optimal cost.
"""

from __future__ import annotations

import numpy as np

from waterborne.schedule.instance import ITTInstance, speed_levels
from waterborne.schedule.result import Schedule, VesselSchedule, Visit


def _conflict(stays: list[tuple[float, float, int]], a: float, b: float, vessel: int, T: float) -> bool:
    for s0, s1, v in stays:
        if v != vessel and a < s1 + T and s0 < b + T:
            return True
    return False


def planted_port_instance(
    rng: np.random.Generator,
    n_requests: int,
    n_vessels: int,
    n_berths: int | None = None,
    *,
    extent_m: float = 6000.0,
    n_speed_levels: int = 5,
    service_s: float = 120.0,
    berth_interval_s: float = 60.0,
    slack_s: tuple[float, float] = (0.0, 900.0),
    max_wait_s: float = 300.0,
    max_delay_s: float = 300.0,
    capacity_teu: float = 4.0,
    name: str | None = None,
) -> tuple[ITTInstance, Schedule]:
    """A seeded instance of ``n_requests`` requests and ``n_vessels`` vessels, and its planted schedule.

    Berths (default ``max(6, n_requests // 6)``) are scattered in a square of side
    ``extent_m`` at least 300 m apart, routes 1.2 x the straight line. Requests go to the
    vessels round-robin; release = planted pickup start - U(slack_s), due = planted
    delivery end + U(slack_s). Volumes 1 or 2 TEU, service ``service_s`` at both ends.
    Steps: :func:`_scatter_berths`, :func:`_plant_requests`, :func:`_planted_schedule`.
    """
    if n_berths is None:
        n_berths = max(6, n_requests // 6)
    dist = _scatter_berths(rng, n_berths, extent_m)
    berths = tuple(f"B{k + 1}" for k in range(n_berths))
    levels = speed_levels(2.57, 6.68, n_speed_levels)
    start_b = [int(b) for b in rng.integers(0, n_berths, size=n_vessels)]
    reqs, plan, departed = _plant_requests(
        rng, dist, berths, levels, start_b, n_requests, service_s, berth_interval_s, slack_s
    )
    inst = ITTInstance.from_arrays(
        name=name or f"planted-{n_requests}r-{n_vessels}v",
        berths=berths,
        distance_m=dist,
        requests=reqs,
        start_berth=[berths[b] for b in start_b],
        capacity_teu=capacity_teu,
        speed_levels_mps=levels,
        berth_interval_s=berth_interval_s,
        max_wait_s=max_wait_s,
        max_delay_s=max_delay_s,
        service_s=service_s,
    )
    return inst, _planted_schedule(n_vessels, n_requests, departed, plan, service_s)


def _scatter_berths(rng: np.random.Generator, n_berths: int, extent_m: float) -> np.ndarray:
    """Berth positions uniform in the square [0, extent_m]^2, the closest one redrawn until
    all are >= 300 m apart (at most 100 tries); returns the route lengths, 1.2 x the
    straight line."""
    xy = rng.uniform(0.0, extent_m, size=(n_berths, 2))
    for _ in range(100):
        dd = np.hypot(*(xy[:, None, :] - xy[None, :, :]).transpose(2, 0, 1))
        np.fill_diagonal(dd, np.inf)
        if dd.min() >= 300.0:
            break
        i = int(np.argmin(np.min(dd, axis=1)))
        xy[i] = rng.uniform(0.0, extent_m, size=2)
    dist = 1.2 * np.hypot(*(xy[:, None, :] - xy[None, :, :]).transpose(2, 0, 1))
    np.fill_diagonal(dist, 0.0)
    return dist


def _plant_requests(rng, dist, berths, levels, start_b, n_requests, s, T, slack_s):
    """The requests and the plan that serves them without waiting (7.9)-(7.11).

    Request r goes to vessel r mod K, which sails from where it is to a random origin at a
    random level, is served (s), sails loaded to a random destination and is served; a
    vessel's first departure from its start is delayed by U(0, 600) s. A draw whose stays
    would come closer than T to another vessel's stay at a berth (7.13)-(7.15) is redrawn
    (at most 200 times). Returns (requests, plan per vessel, departure from each start).
    """
    n_berths, n_vessels = len(berths), len(start_b)
    stays: dict[int, list[tuple[float, float, int]]] = {b: [] for b in range(n_berths)}
    pos = list(start_b)
    now = [0.0] * n_vessels
    departed = [None] * n_vessels  # departure time from the start berth
    plan: list[list[tuple[str, int, float, float, float]]] = [[] for _ in range(n_vessels)]
    reqs = []
    for r in range(n_requests):
        v = r % n_vessels
        b0, t = pos[v], now[v]
        choice = None
        for _attempt in range(200):
            o, e = (int(x) for x in rng.choice(n_berths, size=2, replace=False))
            u1, u2 = (float(x) for x in rng.choice(levels, size=2))
            dep = t
            if departed[v] is None and plan[v] == []:
                dep = t + float(rng.uniform(0.0, 600.0))  # vessels leave their start at different times
            a_o = dep + (dist[b0, o] / u1 if o != b0 else 0.0)
            d_o = a_o + s
            a_e = d_o + dist[o, e] / u2
            d_e = a_e + s
            if _conflict(stays[o], a_o, d_o, v, T) or _conflict(stays[e], a_e, d_e, v, T):
                continue
            if not plan[v] and _conflict(stays[b0], dep, dep, v, T):
                continue
            choice = (o, e, u1, u2, dep, a_o, d_o, a_e, d_e)
            break
        if choice is None:
            raise RuntimeError("planted_port_instance: could not place a request without berth conflicts")
        o, e, u1, u2, dep, a_o, d_o, a_e, d_e = choice
        if not plan[v]:
            departed[v] = dep
            stays[b0].append((dep, dep, v))
        stays[o].append((a_o, d_o, v))
        stays[e].append((a_e, d_e, v))
        q = float(rng.integers(1, 3))
        lo = float(rng.uniform(*slack_s))
        hi = float(rng.uniform(*slack_s))
        release = max(0.0, a_o - lo)
        due = d_e + hi
        reqs.append(
            {"id": str(r + 1), "origin": berths[o], "destination": berths[e], "volume_teu": q,
             "release_s": release, "due_s": due}
        )
        plan[v].append(("p", r, a_o, u1 if o != b0 else None, q))
        plan[v].append(("d", r, a_e, u2, q))
        pos[v], now[v] = e, d_e
    return reqs, plan, departed


def _planted_schedule(K: int, n: int, departed: list, plan: list, s: float) -> Schedule:
    """The planted plan as a :class:`Schedule`: each vessel leaves its start (at 0 when it
    serves nothing), then its stays with no wait, loads from the volumes."""
    vessels = []
    for v in range(K):
        t_dep = departed[v] if departed[v] is not None else 0.0
        visits = [Visit(node=v, arrival_s=t_dep, service_start_s=t_dep, departure_s=t_dep)]
        load = 0.0
        for kind, r, arr, u, q in plan[v]:
            node = K + r if kind == "p" else K + n + r
            visits.append(
                Visit(node=node, arrival_s=arr, service_start_s=arr, departure_s=arr + s,
                      load_on_arrival_teu=load, speed_in_mps=u)
            )
            load += q if kind == "p" else -q
        vessels.append(VesselSchedule(vessel=v, visits=tuple(visits)))
    return Schedule(vessels=tuple(vessels))

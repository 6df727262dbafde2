"""Small hand-made ITT instances and a schedule simulator for the schedule tests."""

from __future__ import annotations

import numpy as np

from waterborne.schedule import ITTInstance, Schedule, VesselSchedule, Visit


def three_berth_instance(**kw) -> ITTInstance:
    """Berths A, B, C; two requests out of A; two vessels at A; levels 2.5 and 5 m/s."""
    args = dict(
        name="three-berths",
        berths=["A", "B", "C"],
        distance_m=[[0, 1000, 2000], [1000, 0, 1500], [2000, 1500, 0]],
        requests=[
            {"id": "r1", "origin": "A", "destination": "B", "volume_teu": 2, "release_s": 100, "due_s": 2000},
            {"id": "r2", "origin": "A", "destination": "C", "volume_teu": 1, "release_s": 100, "due_s": 3000},
        ],
        service_s=100.0,
        vessel_ids=["V1", "V2"],
        start_berth=["A", "A"],
        capacity_teu=4,
        speed_levels_mps=[2.5, 5.0],
        berth_interval_s=60.0,
        max_wait_s=200.0,
        max_delay_s=100.0,
    )
    args.update(kw)
    return ITTInstance.from_arrays(**args)


def simulate_route(inst: ITTInstance, v: int, route: list[int], depart_s: float, speed: float) -> VesselSchedule:
    """Visits of vessel v leaving its start at depart_s, sailing every leg at ``speed``."""
    L = inst.node_berth
    visits = [Visit(v, depart_s, depart_s, depart_s)]
    t = depart_s
    prev = v
    load = 0.0
    for node in route:
        d = float(inst.distance_m[L[prev], L[node]])
        arr = t + (d / speed if d > 0 else 0.0)
        start = max(arr, float(inst.node_release[node]))
        dep = start + float(inst.node_service[node])
        visits.append(Visit(node, arr, start, dep, load, speed if d > 0 else None))
        load += float(inst.node_load[node])
        t = dep
        prev = node
    return VesselSchedule(v, tuple(visits))


def valid_three_berth_schedule(inst: ITTInstance) -> Schedule:
    """V1: r1 (wait 100 s at A for the release), V2: r2 leaving A 60 s after V1."""
    p1, d1, p2, d2 = inst.pickup(0), inst.delivery(0), inst.pickup(1), inst.delivery(1)
    v1 = simulate_route(inst, 0, [p1, d1], 0.0, 5.0)
    v2 = simulate_route(inst, 1, [p2, d2], 260.0, 5.0)
    return Schedule((v1, v2))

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

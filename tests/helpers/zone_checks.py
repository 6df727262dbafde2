"""Checks of the berth approach protocol on a finished ITT run (tests of issue 13)."""

import numpy as np


def zone_occupancy(out, zones) -> int:
    """Steps at which two hulls are inside one berth zone at once (1 m inside its edge), from the results table."""
    ids = list(out.missions)
    xy = {v: np.column_stack([out.sim.vessel(v)["x_m"], out.sim.vessel(v)["y_m"]]) for v in ids}
    n = min(len(a) for a in xy.values())
    worst = 0
    for z in zones.values():
        inside = np.array([np.hypot(*(xy[v][:n] - z.position).T) < z.radius_m - 1.0 for v in ids])
        worst += int(np.sum(inside.sum(axis=0) >= 2))
    return worst


def zone_interval_floor(scn, inst) -> float:
    """The least departure-to-next-service time the berth zones allow at one berth: the leaver is
    out of the zone before the next one is cleared in (t_exit from rest, then t_enter to rest, both
    on the lanes' reference profiles at full cruise), less 10 % for the hull's tracking error."""
    from waterborne.guidance.berth_zones import zone_crossing_times
    from waterborne.schedule.travel_times import lane_profiles

    t_exit, t_enter = zone_crossing_times(lane_profiles(scn, inst).values(), scn.berth_zones.radius(scn.fleet.safety_distance_m))
    return 0.9 * (t_exit + t_enter)

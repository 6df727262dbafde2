"""Leg travel times for the schedule: d / u (7.9), or d / u plus each lane's time loss.

The lane-profile model asks the lanes themselves (:class:`~waterborne.guidance.lanes.LaneProfile`,
the reference the ch. 7 leg follower tracks) how long a hull takes on each of them from rest
to rest; no controller is built for it. The scenario's ``[scheduling] travel_time_model``
chooses the model, in every command.
"""

from __future__ import annotations

import numpy as np

from waterborne.errors import WaterborneError
from waterborne.guidance.berth_zones import ask_lead_s, zone_crossing_times, zone_exit_length, zone_lane_settings
from waterborne.guidance.lanes import LaneProfile, LaneProfileSettings
from waterborne.scenario.loader import TRAVEL_TIME_MODELS
from waterborne.schedule.instance import ITTInstance


def lane_settings(scn) -> LaneProfileSettings:
    """The lane profile limits of ``scn``'s hull (those of the ch. 7 leg follower)."""
    vt = scn.vessel_type
    return zone_lane_settings(scn, LaneProfileSettings.for_hull(vt.params, vt.limits, scn.fleet.safety_distance_m))


def lane_profiles(scn, inst: ITTInstance, settings: LaneProfileSettings | None = None) -> dict[tuple[int, int], LaneProfile]:
    """The reference speed profile of every lane between two different berths of ``inst``,
    keyed by berth indices, with ``settings`` (default: :func:`lane_settings` of the scenario)."""
    settings = lane_settings(scn) if settings is None else settings
    out = {}
    for a, ba in enumerate(inst.berths):
        for b, bb in enumerate(inst.berths):
            if a != b:
                out[a, b] = settings.profile(scn.route_between(ba, bb).waypoints)
    return out


def lane_time_loss(inst, profiles) -> np.ndarray:
    """(B, B) time loss of each lane: max over the speed range of T(u) − d/u, at least 0.

    T(u) is the time the lane's reference profile takes from rest to rest with cruise speed u
    (speeding up at a_a, slowing for the corners to r_turn·R, braking at a_b, rounded
    corners), d the lane length the schedule uses. The maximum over the speed levels and
    the range ends makes d/u + loss an upper bound of T(u) at every speed the schedule may
    choose, so a vessel that tracks its profile is never later than planned.
    """
    B = len(inst.berths)
    loss = np.zeros((B, B))
    u_lo, u_hi = inst.speed_range_mps
    speeds = sorted({float(u_lo), float(u_hi), *map(float, inst.speed_levels_mps)})
    for (a, b), prof in profiles.items():
        d = float(inst.distance_m[a, b])
        if d > 0.0:
            loss[a, b] = max(0.0, max(prof.time_to_go(0.0, 0.0, u) - d / u for u in speeds))
    return loss


def zone_interval(scenario, inst: ITTInstance, profiles: dict) -> ITTInstance:
    """``inst`` with the berth interval T raised to what the berth approach protocol needs between
    two vessels' stays at a berth, where it is on ([berth_zones] enabled):

        T = max(T_file, t_exit + t_ask + t_enter + t_margin)

    - t_exit, t_enter: the zone crossing times on its lanes' ``profiles`` at full cruise
      (:func:`~waterborne.guidance.berth_zones.zone_crossing_times`);
    - t_ask: the next vessel asks for the zone at its request distance, before it reaches the
      zone, and turns off to a holding point if the one before it is not yet out
      (:func:`~waterborne.guidance.berth_zones.ask_lead_s`, the longest over the speed range);
    - t_margin: the leg follower aims to arrive ``[fleet] arrival_margin_s`` before the plan.

    So a schedule that keeps T has the first vessel out of the zone when the next one asks, on
    plan, if it leaves at full cruise; with ``[berth_zones] exit_at_leaving_speed`` the instance's
    ``zone_exit_m`` (the exit length ell along the lanes,
    :func:`~waterborne.guidance.berth_zones.zone_exit_length`) lets the real-time problem count the
    slower exit of a leaver at speed u, ell / u - ell / u_max more (a slack leg leaves at 2.6 m/s and
    takes 84 s to clear the zone, against the 48.5 s at cruise in T). With T = t_exit + t_enter
    only, every back-to-back pair on plan asked while the first was still leaving and turned off
    (50-190 s lost each time; docs/berth_zones.md). The
    thesis's T stands where it is already that long."""
    bz = scenario.berth_zones
    if not bz.enabled or not scenario.lanes:
        return inst
    r_z = bz.radius(scenario.fleet.safety_distance_m)
    t_exit, t_enter = zone_crossing_times(profiles.values(), r_z)
    prof = next(iter(profiles.values()), None)
    t_ask = 0.0
    if prof is not None:
        u_lo = float(inst.speed_range_mps[0])
        t_ask = ask_lead_s(r_z, (max(u_lo, 0.1), prof.speed_cap), prof.brake)
    need = t_exit + t_ask + t_enter + float(scenario.fleet.arrival_margin_s)
    if need <= inst.berth_interval_s:
        return inst
    ell = zone_exit_length(profiles.values(), r_z) if bz.exit_at_leaving_speed else 0.0
    return inst.with_settings(berth_interval_s=need, zone_exit_m=ell)


def itt_instance(scenario, travel_time_model: str | None = None):
    """The scheduling instance of ``scenario`` and its lane profiles (:func:`lane_profiles`; the
    closed loop's real-time problem needs them either way).

    ``travel_time_model`` (default: the scenario's ``[scheduling] travel_time_model``):
    "thesis", a leg takes d / u (7.9); "lane-profile", d / u + :func:`lane_time_loss` of the
    lanes' reference profiles.
    """
    model = travel_time_model or scenario.scheduling.travel_time_model
    if model not in TRAVEL_TIME_MODELS:
        raise WaterborneError(f"travel time model {model!r}: expected one of {', '.join(TRAVEL_TIME_MODELS)}")
    inst = ITTInstance.from_scenario(scenario)
    profiles = lane_profiles(scenario, inst)  # (the profiles do not depend on T)
    inst = zone_interval(scenario, inst, profiles)
    if model == "thesis":
        return inst, profiles
    return inst.with_lane_loss(lane_time_loss(inst, profiles)), profiles

"""Small scenarios with one waterborne AGV on a straight route and non-cooperative traffic (issue 15)."""

from __future__ import annotations

import copy

from waterborne.scenario import scenario_from_dict

#: the ch. 4 hull and limits (model scale, 4.6), T_s = 1 s model scale (8.37 s full scale)
BASE = {
    "meta": {"name": "traffic_test", "seed": 1, "duration_s": 1500.0, "sampling_time_model_s": 1.0},
    "scale": {"lambda": 70.0},
    "environment": {"current_speed_mps": 0.0, "force_std_N": 0.0},
    "vessel_type": {
        "params": "cybership2",
        "limits_model": {
            "nu_min": [0.0, -0.1, -0.2617993877991494], "nu_max": [0.2, 0.1, 0.2617993877991494],
            "tau_min": [-2.0, -2.0, -1.5], "tau_max": [2.0, 2.0, 1.5],
        },
    },
    "vessels": [{"id": "A1", "position": [0.0, 0.0], "heading_deg": 0.0, "surge_mps": 1.2}],
    "tasks": [{"vessel": "A1", "waypoints": [[0.0, 0.0], [2400.0, 0.0]], "preferred_arrival_s": 1800.0, "delay_tolerance_s": 400.0}],
}


def scenario(traffic: list[dict] | None = None, colregs: dict | None = None, duration_s: float = 1500.0, **meta):
    """The base scenario (own-ship sails east from the origin along y = 0) with ``traffic`` entries."""
    d = copy.deepcopy(BASE)
    d["meta"]["duration_s"] = duration_s
    d["meta"].update(meta)
    if traffic:
        d["traffic"] = traffic
    if colregs:
        d["colregs"] = colregs
    return scenario_from_dict(d)

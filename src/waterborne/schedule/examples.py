"""The ch. 7.5 request set (Table 7.1) on a stand-in six-berth network, for tests and benches.

Requests, fleet and settings are those of ch. 7.5: three vessels at berth 1, Q = 4 TEU,
m_c = 24,000 kg, service 120 s, T = 60 s, speeds 2.57-6.68 m/s, weights c1..c6 of 7.5.
The thesis gives the berths only as a picture (Figure 7.1); the positions below (metres
east/north of berth 1, routes 1.15 x the straight line) are a stand-in chosen so that
every request of Table 7.1 is feasible at the top speed level. The scenario file
``scenarios/ch7_itt.toml`` (scenario engineer) carries the project's real choice.
"""

from __future__ import annotations

import numpy as np

from waterborne.schedule.instance import ITTInstance, speed_levels

#: Table 7.1: (id, origin, destination, release s, due s, volume TEU)
TABLE_7_1 = (
    ("1", "5", "2", 125.0, 1865.0, 2.0),
    ("2", "1", "3", 690.0, 1155.0, 2.0),
    ("3", "1", "4", 700.0, 1485.0, 1.0),
    ("4", "6", "2", 725.0, 1535.0, 2.0),
    ("5", "6", "1", 1230.0, 1755.0, 2.0),
    ("6", "2", "3", 1345.0, 1750.0, 2.0),
    ("7", "1", "4", 1640.0, 2085.0, 1.0),
)

#: stand-in berth positions (east, north) in metres
STAND_IN_BERTHS = {
    "1": (0.0, 0.0),
    "2": (1020.0, 780.0),
    "3": (660.0, 360.0),
    "4": (-540.0, 420.0),
    "5": (1500.0, -360.0),
    "6": (360.0, -780.0),
}

#: full-scale CyberShip II hull mass: 23.8 kg x 70^3
CSII_FULL_SCALE_MASS_KG = 23.8 * 343000.0


def table_7_1_instance(n_speed_levels: int = 5, max_wait_s: float = 300.0, max_delay_s: float = 300.0) -> ITTInstance:
    """Table 7.1 on the stand-in network (see module docstring)."""
    ids = list(STAND_IN_BERTHS)
    xy = np.array([STAND_IN_BERTHS[b] for b in ids])
    dist = 1.15 * np.hypot(xy[:, None, 0] - xy[None, :, 0], xy[:, None, 1] - xy[None, :, 1])
    return ITTInstance.from_arrays(
        name="table-7.1-stand-in",
        berths=ids,
        distance_m=dist,
        requests=[
            {"id": r, "origin": o, "destination": d, "release_s": t0, "due_s": t1, "volume_teu": q}
            for r, o, d, t0, t1, q in TABLE_7_1
        ],
        service_s=120.0,
        vessel_ids=["V1", "V2", "V3"],
        start_berth=["1", "1", "1"],
        capacity_teu=4.0,
        empty_mass_kg=CSII_FULL_SCALE_MASS_KG,
        container_mass_kg=24000.0,
        speed_levels_mps=speed_levels(2.57, 6.68, n_speed_levels),
        speed_range_mps=(2.57, 6.68),
        berth_interval_s=60.0,
        max_wait_s=max_wait_s,
        max_delay_s=max_delay_s,
    )

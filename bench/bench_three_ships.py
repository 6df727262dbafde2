"""PPF-ATA on scenarios/traffic_three_ships.toml: limit steps, largest share of each speed limit,
compliance, least distance to traffic, arrival and the controller's step time (issue 15).

    python bench/bench_three_ships.py [scenarios/traffic_three_ships.toml]

Prints one JSON line; run it with ``PYTHONPATH=<worktree>/src`` on two versions, interleaved, to
compare them on one machine (``solve_cpu_ms`` is the controller's own step in CPU time).
"""
import sys, json, numpy as np
from waterborne.scenario import load_scenario
from waterborne.sim.api import simulate_scenario
scn = load_scenario(sys.argv[1] if len(sys.argv) > 1 else "scenarios/traffic_three_ships.toml")
res, m = simulate_scenario(scn, "ppf-ata")
A = res.vessel("A1")
cpu = np.asarray(A["solve_cpu_ms"], float); wall = np.asarray(A["solve_ms"], float)
cpu, wall = cpu[np.isfinite(cpu)], wall[np.isfinite(wall)]
print(json.dumps({"violations": m["vessels"]["A1"]["constraint_violations"], "arrival": m["vessels"]["A1"]["arrival_time_s"],
                  "compliant": m["encounters"]["compliant"], "total": m["encounters"]["total"], "least": m["min_traffic_distance_m"],
                  "cpu_median": float(np.median(cpu)), "cpu_p99": float(np.percentile(cpu, 99)), "wall_median": float(np.median(wall)),
                  "u_use": m["vessels"]["A1"]["speed_limit_use"]}))

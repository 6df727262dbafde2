"""Wall time of the ch. 7 closed loop alone (no scheduling, no figures), one JSON line.

For side-by-side comparisons of two code versions: run it from each worktree with
PYTHONPATH=<worktree>/src, interleaved, and compare medians. Usage:
    python bench/bench_closed_loop.py
"""
import sys, time, json
from waterborne.scenario import load_scenario
from waterborne.schedule import solve_milp
try:
    from waterborne.schedule.travel_times import itt_instance
except ImportError:
    from waterborne.sim.itt import itt_instance
from waterborne.sim.itt import run_itt
scn = load_scenario("scenarios/ch7_itt.toml")
inst, profiles = itt_instance(scn)
initial = solve_milp(inst)
t0 = time.perf_counter()
out = run_itt(scn, "closed", initial=initial, controller="dppf-ata-fast", instance=inst, profiles=profiles)
wall = time.perf_counter() - t0
ctrl = sum(out.sim.step_times_ms) / 1e3
print(json.dumps({"wall": wall, "controller_s": ctrl, "speed_s": sum(out.speed_times_ms) / 1e3}))

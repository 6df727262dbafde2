"""Wall time of the main job (`waterborne run` on the embedded ch. 7 scenario) and its split.

Real-time factor = simulated seconds of the closed loop / its wall seconds (goal >= 10).
Usage: python bench/bench_run.py [--repeats 3] [--travel-time thesis|lane-profile] [--no-append]
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).parent))
from _common import append_benchmarks  # noqa: E402

from waterborne.scenario import default_scenario_path, load_scenario  # noqa: E402
from waterborne.sim.itt import run_job  # noqa: E402


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--travel-time", choices=("thesis", "lane-profile"), default=None,
                    help="travel times of the initial schedule (waterborne run --travel-time; default: the scenario's)")
    ap.add_argument("--no-append", action="store_true")
    a = ap.parse_args()
    scn = load_scenario(default_scenario_path())
    a.travel_time = a.travel_time or scn.scheduling.travel_time_model
    rows, cli_walls = [], []
    for _ in range(a.repeats):
        with tempfile.TemporaryDirectory() as d:
            t0 = time.perf_counter()
            m = run_job(scn, d, progress=False, log=lambda s: None, travel_time_model=a.travel_time)
            rows.append((time.perf_counter() - t0, m))
        with tempfile.TemporaryDirectory() as d:
            t0 = time.perf_counter()
            subprocess.run(["waterborne", "run", "--out", d, "--quiet", "--travel-time", a.travel_time],
                           check=True, capture_output=True)
            cli_walls.append(time.perf_counter() - t0)
    med = lambda xs: float(np.median(xs))  # noqa: E731
    tim = {k: med([r[1]["timing_s"][k] for r in rows]) for k in rows[0][1]["timing_s"]}
    sim_s = rows[0][1]["steps"] * rows[0][1]["sampling_time_s"]
    lines = [
        "| part | median wall s |", "| --- | --- |",
        f"| whole `waterborne run` (CLI, incl. start-up, figures, report) | {med(cli_walls):.1f} |",
        f"| run_job (schedule + both loops + figures) | {med([r[0] for r in rows]):.1f} |",
        f"| scheduling MILP | {tim['scheduling']:.2f} |",
        f"| closed loop: total | {tim['closed_loop']:.2f} |",
        f"| closed loop: speed assignment (every step) | {tim['closed_speed_assignment']:.2f} |",
        f"| closed loop: control (leg following) | {tim['closed_control']:.2f} |",
        f"| closed loop: plant, berth logic, logging | {tim['closed_plant_and_logging']:.2f} |",
        f"| open loop: total | {tim['open_loop']:.2f} |",
        "",
        f"Closed loop: {sim_s:.0f} simulated s, real-time factor {sim_s / tim['closed_loop']:.0f} (goal >= 10); "
        f"non-performance closed {100 * rows[0][1]['non_performance_rate']:.2f} %, open "
        f"{100 * rows[0][1]['open_loop']['non_performance_rate']:.2f} %. Leg follower: {rows[0][1]['leg_follower']}; "
        f"travel time model {a.travel_time}; MILP {rows[0][1]['scheduling']['status']}, objective "
        f"{rows[0][1]['scheduling']['objective']:.5g}; real-time schedules passing the validator "
        f"{rows[0][1]['realtime_schedules']['validated'] - rows[0][1]['realtime_schedules']['failing']} of "
        f"{rows[0][1]['realtime_schedules']['validated']}.",
        "",
        "Delay per request (s), closed / open loop: " + ", ".join(
            f"{rc['request']}: {rc['delay_s']:.1f} / {ro['delay_s']:.1f}"
            for rc, ro in zip(rows[0][1]["requests"], rows[0][1]["open_loop"]["requests"])),
    ]
    print("\n".join(lines))
    if not a.no_append:
        append_benchmarks("Main job: waterborne run (ch. 7 closed and open loop)", f"python bench/bench_run.py --repeats {a.repeats} --travel-time {a.travel_time}", lines)


if __name__ == "__main__":
    main()

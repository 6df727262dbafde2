"""Wall time and real-time factor of a LOS run of scenarios/ch4_route.toml (median of repeats).

Usage: python bench/bench_los.py [--repeats 7] [--no-append]
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).parent))
from _common import ROOT, append_benchmarks  # noqa: E402

from waterborne.control.vessel.los import LOSController  # noqa: E402
from waterborne.scenario import load_scenario  # noqa: E402
from waterborne.sim.harness import simulate  # noqa: E402


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--repeats", type=int, default=7)
    ap.add_argument("--no-append", action="store_true")
    a = ap.parse_args()
    scn = load_scenario(ROOT / "scenarios" / "ch4_route.toml")
    walls, sim_s = [], 0.0
    for _ in range(a.repeats):
        t0 = time.perf_counter()
        res = simulate(scn, LOSController())
        walls.append(time.perf_counter() - t0)
        sim_s = res.steps * res.sampling_time_s
    w = float(np.median(walls))
    lines = [
        "| run | steps | simulated s | wall s (median) | real-time factor |",
        "| --- | --- | --- | --- | --- |",
        f"| LOS, ch4_route | {res.steps} | {sim_s:.0f} | {w:.3f} | {sim_s / w:.0f} |",
    ]
    print("\n".join(lines))
    if not a.no_append:
        append_benchmarks("LOS baseline run of ch4_route", f"python bench/bench_los.py --repeats {a.repeats}", lines)


if __name__ == "__main__":
    main()

"""How close the ch. 7 closed and open loops come to the speed limits (3.3), over a range of
punctuality margins ``[fleet] arrival_margin_s``.

For each margin: schedule (the scenario's solver and travel-time model), run both loops with
the fast-ADMM leg follower, and print the non-performance, the ν/τ violation steps, the largest
share of each speed limit used (metrics.json ``speed_limit_use``; 1 − it is the margin kept),
the least separation of sailing hulls and the recoveries. Usage:
    python bench/bench_limit_margin.py [--scenario FILE] [--margins 0,10,20,25,30,40,50] [--append]
"""

from __future__ import annotations

import argparse
import sys
from dataclasses import replace
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).parent))
from _common import append_benchmarks  # noqa: E402

from waterborne.scenario import load_scenario  # noqa: E402
from waterborne.schedule import solve_milp  # noqa: E402
from waterborne.schedule.travel_times import itt_instance  # noqa: E402
from waterborne.sim.itt import itt_metrics, limit_violations, run_itt  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenario", default=str(ROOT / "scenarios" / "ch7_itt.toml"))
    ap.add_argument("--margins", default="0,10,20,25,30,40,50")
    ap.add_argument("--append", action="store_true", help="append the table to BENCHMARKS.md")
    a = ap.parse_args()
    base = load_scenario(a.scenario)
    lines = ["| margin (s) | loop | non-performance | violation steps | largest share u / v / r | least separation | recoveries |",
             "| --- | --- | --- | --- | --- | --- | --- |"]
    print("\n".join(lines), flush=True)
    for margin in (float(x) for x in a.margins.split(",")):
        scn = replace(base, fleet=replace(base.fleet, arrival_margin_s=margin))
        inst, profiles = itt_instance(scn)
        initial = solve_milp(inst)
        for mode in ("closed", "open"):
            out = run_itt(scn, mode, initial=initial, controller="dppf-ata-fast", instance=inst, profiles=profiles)
            m = itt_metrics(out)
            use = [max(v["speed_limit_use"][c] for v in m["vessels"].values()) for c in "uvr"]
            d = m["min_pairwise_distance_m"]
            line = (f"| {margin:g} | {mode} | {100 * m['non_performance_rate']:.2f} % | {limit_violations(m)} | "
                    f"{' / '.join(f'{100 * x:.1f} %' for x in use)} | {'–' if d is None else f'{d:.1f} m'} | {m['recoveries']} |")
            lines.append(line)
            print(line, flush=True)
    if a.append:
        append_benchmarks("Speed-limit margin over the punctuality margin (ch. 7)",
                          "python bench/bench_limit_margin.py " + " ".join(sys.argv[1:]), lines)
    return 0


if __name__ == "__main__":
    sys.exit(main())

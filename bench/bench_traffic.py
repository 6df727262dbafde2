"""Mixed traffic (issue 15): the trafficgen standard encounter set against PPF-ATA, and the control
step time with 0, 3 and 10 traffic vessels in range.

1. The five situations of :func:`waterborne.scenario.trafficgen_io.standard_situations` (trafficgen
   0.9.1, its default encounter settings, seed 2), each simulated under PPF-ATA on the ch. 4 hull:
   encounter class, least distance, domain, compliant, reason, median step time.
2. Step time: own-ship on the straight test route with N traffic vessels sailing beside it in range
   (parallel courses 250–700 m abeam, no risk of collision, so every one gets distance rows each
   step and none changes the route), N = 0, 3, 10; with the default ``max_traffic_slots`` (4) and
   with one slot per vessel. Wall-clock and CPU medians of the controller step (the machine is shared:
   the CPU time is the steadier figure), the repeats interleaved.

Goal (issue 15): step time at 10 vessels ≤ 2× the step without traffic.

Usage: python bench/bench_traffic.py [--no-append] [--repeats R]
"""

from __future__ import annotations

import argparse
import logging
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).parent))
sys.path.insert(0, str(Path(__file__).parents[1] / "tests" / "helpers"))
from _common import append_benchmarks  # noqa: E402
from traffic_fixtures import BASE, scenario  # noqa: E402

from waterborne.scenario import scenario_from_dict  # noqa: E402
from waterborne.sim.api import simulate_scenario  # noqa: E402
from waterborne.sim.encounters import evaluate_encounters  # noqa: E402


def encounter_set() -> list[str]:
    from waterborne.scenario.trafficgen_io import standard_situations, situation_to_scenario_dict

    logging.getLogger("trafficgen").setLevel(logging.WARNING)
    lines = ["| trafficgen situation | class found | target speed m/s | least distance m | domain m | compliant | reason | step median ms |",
             "| --- | --- | ---: | ---: | ---: | --- | --- | ---: |"]
    for sit in standard_situations():
        scn = scenario_from_dict(situation_to_scenario_dict(sit, BASE), f"<{sit.title}>")
        res, m = simulate_scenario(scn, "ppf-ata")
        recs = evaluate_encounters(res)
        dom = scn.traffic.colregs.domain(scn.vessel_type.length_m, scn.traffic.vessels[0].length_m)
        cls = ", ".join(r.cls for r in recs)
        ok = all(r.compliant for r in recs) and bool(recs)
        why = "; ".join(r.reason for r in recs)
        lines.append(f"| {sit.title} | {cls} | {scn.traffic.vessels[0].speed_mps:.2f} | {m['min_traffic_distance_m']:.1f} | "
                     f"{dom:.1f} | {'yes' if ok else 'NO'} | {why} | {m['step_time_ms']['median']:.1f} |")
        print(lines[-1], flush=True)
    return lines


def _beside(n: int) -> list[dict]:
    """n vessels on parallel eastbound courses 250–700 m abeam, at own-ship's speed (always in range, never a risk)."""
    out = []
    for i in range(n):
        side = 1 if i % 2 == 0 else -1
        y = side * (250.0 + 90.0 * (i // 2))
        out.append({"id": f"T{i + 1}", "kind": "constant", "position": [100.0 * (i % 3), y], "course_deg": 90.0,
                    "speed_mps": 1.3, "length_m": 60.0})
    return out


def step_times(repeats: int) -> list[str]:
    """Median step times per configuration; the repeats are interleaved (every configuration once per
    round) so that a change of the machine's load hits all of them alike."""
    lines = ["| traffic in range | traffic slots | step wall median ms | step wall p99 ms | step CPU median ms | × no traffic (CPU) | rows/step |",
             "| ---: | ---: | ---: | ---: | ---: | ---: | ---: |"]
    configs = ((0, 4), (3, 4), (10, 4), (10, 10))
    got = {c: {"wall": [], "p99": [], "cpu": [], "rows": []} for c in configs}
    for _ in range(repeats):
        for n, slots in configs:
            scn = scenario(_beside(n) or None, colregs={"max_traffic_slots": slots}, duration_s=600.0)
            res, m = simulate_scenario(scn, "ppf-ata")
            tab = res.vessel("A1")
            g = got[(n, slots)]
            g["wall"].append(m["step_time_ms"]["median"])
            g["p99"].append(m["step_time_ms"]["p99"])
            g["cpu"].append(float(np.median(tab["solve_cpu_ms"])))
            g["rows"].append(float(np.nanmean(tab["traffic_rows"])) if "traffic_rows" in tab else 0.0)
    base_cpu = float(np.median(got[configs[0]]["cpu"]))
    for n, slots in configs:
        g = got[(n, slots)]
        c = float(np.median(g["cpu"]))
        lines.append(f"| {n} | {slots if n else '-'} | {np.median(g['wall']):.2f} | {np.median(g['p99']):.2f} | {c:.2f} | "
                     f"{c / base_cpu:.2f} | {np.median(g['rows']):.1f} |")
        print(lines[-1], flush=True)
    return lines


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--no-append", action="store_true")
    ap.add_argument("--repeats", type=int, default=3)
    args = ap.parse_args()
    lines = ["Standard encounter set (trafficgen 0.9.1, default encounter settings, seed 2; own-ship 3 kn on the ch. 4 hull):", ""]
    lines += encounter_set()
    lines += ["", f"Control step with traffic in range (600 s, medians of {args.repeats} runs):", ""]
    lines += step_times(args.repeats)
    if not args.no_append:
        append_benchmarks("Mixed traffic (issue 15)", f"python bench/bench_traffic.py --repeats {args.repeats}", lines)


if __name__ == "__main__":
    main()

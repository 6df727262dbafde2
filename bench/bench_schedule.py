"""Scheduling speed: Table 7.1 to proven optimality, and real-time speed assignment.

Goals (issue 5): Table 7.1 (scenarios/ch7_itt.toml) to proven optimality in <= 10 s
(thesis: 127 s with CPLEX); speed assignment (7.34)-(7.42) for three vessels <= 50 ms median.
Baselines run side by side: the thesis formulation (capped), the strong formulation without
the window tightening, and HiGHS's MIP on the speed-assignment model.

Usage: python bench/bench_schedule.py [--repeats 3] [--sa-repeats 200] [--cap 300] [--no-append]
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).parent))
from _common import ROOT, append_benchmarks, stats_ms  # noqa: E402

from waterborne.scenario import load_scenario  # noqa: E402
from waterborne.schedule import ITTInstance, random_instance  # noqa: E402
from waterborne.schedule.backends import HighsBackend  # noqa: E402
from waterborne.schedule.milp import solve_milp  # noqa: E402
from waterborne.schedule.speed_assignment import assign_speeds, build_speed_assignment, planned_state  # noqa: E402
from waterborne.schedule.validator import validate_schedule  # noqa: E402


def _fmt(res) -> tuple[str, str, str]:
    obj = "-" if res.objective is None else f"{res.objective:.10g}"
    gap = "-" if res.mip_gap is None else f"{100 * res.mip_gap:.3g} %"
    return res.status, obj, gap


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--sa-repeats", type=int, default=200)
    ap.add_argument("--cap", type=float, default=300.0, help="time cap (s) for the baseline formulations")
    ap.add_argument("--small-seeds", type=int, default=4)
    ap.add_argument("--no-append", action="store_true")
    a = ap.parse_args()
    inst = ITTInstance.from_scenario(load_scenario(ROOT / "scenarios" / "ch7_itt.toml"))
    lines = ["### Table 7.1 (scenarios/ch7_itt.toml, 7 requests, 3 vessels) to proven optimality", "",
             "| formulation | runs | wall s (median) | status | objective | gap | validator |",
             "| --- | --- | --- | --- | --- | --- | --- |"]
    times, best = [], None
    for _ in range(a.repeats):
        t = time.perf_counter()
        res = solve_milp(inst)
        times.append(time.perf_counter() - t)
        best = res
    ok = validate_schedule(inst, best.schedule, hard_windows=True, discrete_speeds=True) == []
    st, obj, gap = _fmt(best)
    lines.append(f"| strong + window tightening (default) | {a.repeats} | {np.median(times):.2f} | {st} | {obj} | {gap} | {ok} |")
    print(lines[-1], flush=True)
    t = time.perf_counter()
    res = solve_milp(inst, time_limit_s=a.cap, tighten=False)
    st, obj, gap = _fmt(res)
    lines.append(f"| strong, no tightening (cap {a.cap:g} s) | 1 | {time.perf_counter() - t:.2f} | {st} | {obj} | {gap} | - |")
    print(lines[-1], flush=True)
    t = time.perf_counter()
    res = solve_milp(inst, time_limit_s=a.cap, formulation="thesis")
    st, obj, gap = _fmt(res)
    lines.append(f"| thesis (7.1)-(7.29), 3-index big-M (cap {a.cap:g} s) | 1 | {time.perf_counter() - t:.2f} | {st} | {obj} | {gap} | - |")
    print(lines[-1], flush=True)
    from waterborne.schedule.milp import rest_lower_bound

    cap_w = (best.objective - rest_lower_bound(inst)) / min(inst.weights.c5, inst.weights.c6)
    t = time.perf_counter()
    res = solve_milp(inst.with_settings(max_wait_s=cap_w, max_delay_s=cap_w), time_limit_s=a.cap, formulation="thesis")
    st, obj, gap = _fmt(res)
    lines.append(f"| thesis, on the same exactly cut windows (w, d <= {cap_w:.2f} s; cap {a.cap:g} s) | 1 | "
                 f"{time.perf_counter() - t:.2f} | {st} | {obj} | {gap} | - |")
    print(lines[-1], flush=True)
    lines.append("")
    lines.append(f"Model sizes: strong {best.model_size}; cost terms of the optimum: "
                 + ", ".join(f"{k} {v:.6g}" for k, v in best.cost_terms.items()))
    lines += ["", "### Random small ports (3 requests, 2 vessels, 4 berths): strong vs thesis", "",
              "| seed | strong s | thesis s | strong objective | thesis objective | equal |", "| --- | --- | --- | --- | --- | --- |"]
    for seed in range(a.small_seeds):
        small = random_instance(np.random.default_rng(seed), 3, 2, 4)
        t = time.perf_counter()
        rs = solve_milp(small, time_limit_s=a.cap)
        ts = time.perf_counter() - t
        t = time.perf_counter()
        rt = solve_milp(small, time_limit_s=a.cap, formulation="thesis")
        tt = time.perf_counter() - t
        eq = rs.objective is not None and rt.objective is not None and abs(rs.objective - rt.objective) <= 1e-6 * abs(rt.objective)
        lines.append(f"| {seed} | {ts:.2f} | {tt:.2f} | {rs.objective:.10g} | {rt.objective:.10g} | {eq} |")
        print(lines[-1], flush=True)
    # speed assignment, three vessels
    lines += ["", f"### Speed assignment (7.34)-(7.42), three vessels, ch7 optimal routes ({a.sa_repeats} runs each)", "",
              "| case | solver | binaries | median ms | p99 ms |", "| --- | --- | --- | --- | --- |"]
    routes = best.schedule.routes()
    it, r750, s750, v750 = planned_state(inst, best.schedule, 750.0)
    cases = [
        ("initial (free departures), continuous speeds", inst, routes, None, None, "continuous"),
        ("t = 750 s as planned, continuous speeds", it, r750, s750, v750, "continuous"),
        ("initial, discrete levels (heuristic repair)", inst, routes, None, None, "discrete"),
    ]
    for label, ii, rr, ss, vv, sp in cases:
        samples = []
        for _ in range(a.sa_repeats):
            t = time.perf_counter()
            out = assign_speeds(ii, rr, ss, vessels=vv, speeds=sp)
            samples.append(time.perf_counter() - t)
        st_ = stats_ms(samples)
        how = "assign_speeds (own LP branch-and-bound)" if out.model_size["integers"] <= 24 else "assign_speeds (HiGHS MIP: > 24 binaries)"
        lines.append(f"| {label} | {how} | {out.model_size['integers']} | {st_['median']:.1f} | {st_['p99']:.1f} |")
        print(lines[-1], flush=True)
        model = build_speed_assignment(ii, rr, ss, vessels=vv, speeds=sp)
        samples = []
        for _ in range(max(a.sa_repeats // 4, 10)):
            t = time.perf_counter()
            HighsBackend().solve(model, 5.0, 1e-6)
            samples.append(time.perf_counter() - t)
        st_ = stats_ms(samples)
        lines.append(f"| {label} | HiGHS MIP (solve only) | {model.n_integer} | {st_['median']:.1f} | {st_['p99']:.1f} |")
        print(lines[-1], flush=True)
    lines += ["", "Goals: Table 7.1 <= 10 s to proven optimality (thesis 127 s, CPLEX); speed assignment <= 50 ms median."]
    print("\n".join(lines))
    if not a.no_append:
        cmd = "python bench/bench_schedule.py " + " ".join(sys.argv[1:])
        append_benchmarks("Scheduling MILP (Table 7.1) and real-time speed assignment", cmd.strip(), lines)


if __name__ == "__main__":
    main()

"""ITT heuristic benchmark: gap to the MILP on small instances, time and validity at scale.

Usage::

    python bench/bench_heuristic.py [--small 10] [--small-requests 6,7,8] [--heur-small 10]
                                    [--milp-limit 120] [--scale 100x10:60,300x30:180] [--no-append]

Part 1: random small ports (:func:`waterborne.schedule.random_instance`, 3 vessels, 5
berths, requests cycling through ``--small-requests``), seeds 0, 1, ... ; instances with
no schedule from either method (proven infeasible) are skipped and counted. The
heuristic runs first (discrete speed levels, like the MILP); the MILP then runs
warm-started with the heuristic's schedule, so it can only improve on it. Gap =
(heuristic - MILP) / MILP on (7.1) by ``schedule_cost``; exact where the MILP proved
optimality, otherwise the gap to the MILP's bound is the honest upper limit.

Part 2: planted port instances (:func:`planted_port_instance`) of N requests and K
vessels with the given heuristic time limits; prints time, validator result and the
cost relative to the planted schedule (a known feasible schedule, so an upper bound).
"""

from __future__ import annotations

import argparse
import platform
import statistics
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "src"))

from waterborne.schedule.heuristic import solve_heuristic  # noqa: E402
from waterborne.schedule.heuristic_instances import planted_port_instance  # noqa: E402
from waterborne.schedule.instance import random_instance  # noqa: E402
from waterborne.schedule.milp import solve_milp  # noqa: E402
from waterborne.schedule.result import schedule_cost  # noqa: E402
from waterborne.schedule.validator import validate_schedule  # noqa: E402


def part_small(args) -> tuple[list[str], list[str]]:
    sizes = [int(x) for x in args.small_requests.split(",")]
    header = (
        "| seed | requests | heuristic (7.1) | heur. s | valid | MILP status | MILP (7.1) | MILP bound | MILP s "
        "| gap to MILP % | gap to bound % |"
    )
    sep = "| ---: | ---: | ---: | ---: | --- | --- | ---: | ---: | ---: | ---: | ---: |"
    rows, gaps, gaps_opt, bound_gaps, skipped = [], [], [], [], 0
    print(header)
    print(sep)
    seed = 0
    while len(gaps) < args.small and seed < 10 * args.small:
        n = sizes[seed % len(sizes)]
        inst = random_instance(np.random.default_rng(seed), n_requests=n, n_vessels=3, n_berths=5)
        t = time.perf_counter()
        hr = solve_heuristic(inst, args.heur_small, seed=seed, speeds="discrete")
        th = time.perf_counter() - t
        t = time.perf_counter()
        try:
            mr = solve_milp(inst, time_limit_s=args.milp_limit, warm_start=hr.schedule)
        except Exception as exc:  # diagnosed infeasible input
            print(f"seed {seed}: MILP input rejected: {exc}")
            mr = None
        tm = time.perf_counter() - t
        if hr.schedule is None and (mr is None or mr.schedule is None):
            print(f"seed {seed}: skipped, no schedule from either ({hr.status}; {mr.status if mr else 'rejected'})")
            skipped += 1
            seed += 1
            continue
        if hr.schedule is None:
            line = f"| {seed} | {n} | none ({hr.status}) | {th:.1f} | - | {mr.status} | - | - | {tm:.1f} | - | - |"
            gaps.append(float("nan"))
        else:
            ho = schedule_cost(inst, hr.schedule)["total"]
            ok = validate_schedule(inst, hr.schedule, discrete_speeds=True) == []
            mo = schedule_cost(inst, mr.schedule)["total"] if mr is not None and mr.schedule is not None else None
            bd = mr.bound if mr is not None else None
            gap = None if mo is None else 100.0 * (ho - mo) / mo
            bgap = None if not bd or bd <= 0 else 100.0 * (ho - bd) / ho
            gaps.append(gap if gap is not None else float("nan"))
            if gap is not None and mr.status == "optimal":
                gaps_opt.append(gap)
            if bgap is not None:
                bound_gaps.append(bgap)
            line = (
                f"| {seed} | {n} | {ho:.6g} | {th:.1f} | {'yes' if ok else 'NO'} | {mr.status if mr else '-'} | "
                f"{'-' if mo is None else f'{mo:.6g}'} | {'-' if bd is None else f'{bd:.6g}'} | {tm:.1f} | "
                f"{'-' if gap is None else f'{gap:+.3f}'} | {'-' if bgap is None else f'{bgap:.2f}'} |"
            )
        print(line, flush=True)
        rows.append(line)
        seed += 1
    finite = [g for g in gaps if g == g]
    summary = [
        f"instances: {len(gaps)} (skipped {skipped} without any schedule: proven infeasible or none found)",
        f"MILP warm-started with the heuristic schedule; proven optimal on {len(gaps_opt)}/{len(gaps)}",
        f"mean gap to the MILP: {statistics.fmean(finite):+.3f} %, max {max(finite):+.3f} %" if finite else "no gaps",
        f"mean gap where the MILP proved optimality: {statistics.fmean(gaps_opt):+.3f} %" if gaps_opt else "",
        f"mean gap to the MILP's lower bound (upper bound on the true gap): {statistics.fmean(bound_gaps):.2f} %"
        if bound_gaps else "",
        f"heuristic schedules found: {len(finite)}/{len(gaps)}",
    ]
    summary = [s for s in summary if s]
    for s in summary:
        print(s)
    return [header, sep, *rows], summary


def part_scale(args) -> tuple[list[str], list[str]]:
    header = "| requests | vessels | berths | limit s | time s | status | valid | (7.1) | plan (7.1) | ratio | wait s | delay s |"
    sep = "| ---: | ---: | ---: | ---: | ---: | --- | --- | ---: | ---: | ---: | ---: | ---: |"
    rows = []
    print(header)
    print(sep)
    for spec in args.scale.split(","):
        size, limit = spec.split(":")
        n, k = (int(x) for x in size.split("x"))
        inst, plan = planted_port_instance(np.random.default_rng(n + k), n, k)
        t = time.perf_counter()
        res = solve_heuristic(inst, float(limit), seed=0)
        el = time.perf_counter() - t
        plan_cost = schedule_cost(inst, plan)["total"]
        if res.schedule is not None:
            problems = validate_schedule(inst, res.schedule)
            terms = schedule_cost(inst, res.schedule)
            w = inst.weights
            line = (
                f"| {n} | {k} | {len(inst.berths)} | {float(limit):g} | {el:.1f} | {res.status} | "
                f"{'yes' if not problems else 'NO (' + str(len(problems)) + ')'} | {terms['total']:.4g} | "
                f"{plan_cost:.4g} | {terms['total'] / plan_cost:.3f} | {terms['c5'] / w.c5:.1f} | {terms['c6'] / w.c6:.1f} |"
            )
        else:
            line = f"| {n} | {k} | {len(inst.berths)} | {float(limit):g} | {el:.1f} | {res.status} | - | - | {plan_cost:.4g} | - | - | - |"
        print(line, flush=True)
        print(f"    {res.message}")
        rows.append(line)
    return [header, sep, *rows], []


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--small", type=int, default=10)
    ap.add_argument("--small-requests", default="6,7,8")
    ap.add_argument("--heur-small", type=float, default=10.0)
    ap.add_argument("--milp-limit", type=float, default=120.0)
    ap.add_argument("--scale", default="100x10:60,300x30:180")
    ap.add_argument("--no-append", action="store_true")
    args = ap.parse_args(argv)
    sections = []
    if args.small > 0:
        sections.append(("Heuristic vs MILP, random small instances (3 vessels, 5 berths)", *part_small(args)))
    if args.scale:
        sections.append(("Heuristic at scale, planted port instances", *part_scale(args)))
    if not args.no_append:
        cmd = "python bench/bench_heuristic.py " + " ".join(argv if argv is not None else sys.argv[1:])
        lines = [
            "",
            f"## ITT heuristic (heuristics engineer), {time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime())}",
            "",
            f"Command: `{cmd.strip()}`  ",
            f"Machine: {platform.machine()} Python {platform.python_version()}, 2 shared cores (noisy); "
            f"MILP limit {args.milp_limit:g} s, heuristic {args.heur_small:g} s on the small instances. "
            "(7.1) evaluated by `schedule_cost` on schedules that passed `validate_schedule`.",
        ]
        for title, table, summary in sections:
            lines += ["", f"### {title}", "", *table]
            if summary:
                lines += ["", *(f"- {s}" for s in summary)]
        with (ROOT / "BENCHMARKS.md").open("a", encoding="utf-8") as fh:
            fh.write("\n".join(lines) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

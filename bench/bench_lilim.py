"""Li & Lim PDPTW benchmark: vehicles, distance, gap to best-known, time, per instance.

Usage::

    python bench/bench_lilim.py [--folder ../shared/data/lilim] [--time-limit 60] [--seed 0]

Every ``*.txt`` under ``FOLDER/instances`` is read with
:func:`waterborne.schedule.pdptw.read_pdptw`, solved with
:func:`~waterborne.schedule.pdptw.solve_pdptw` within the time limit and checked by the
independent :func:`~waterborne.schedule.pdptw.check_pdptw`. The gap is
``(distance - bks_distance) / bks_distance`` and is only meaningful where the vehicle
count equals the best-known one (the objective is vehicles first). The table is printed
and appended, with the exact command, to BENCHMARKS.md.
"""

from __future__ import annotations

import argparse
import csv
import platform
import statistics
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "src"))

from waterborne.schedule.pdptw import read_pdptw, solve_pdptw  # noqa: E402


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--folder", default=str(ROOT.parent / "shared" / "data" / "lilim"))
    ap.add_argument("--time-limit", type=float, default=60.0)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--no-append", action="store_true", help="print only, do not touch BENCHMARKS.md")
    args = ap.parse_args(argv)
    folder = Path(args.folder)
    bks: dict[str, tuple[int, float]] = {}
    bks_path = folder / "bks.csv"
    if bks_path.is_file():
        with bks_path.open() as fh:
            for row in csv.DictReader(fh):
                bks[row["instance"]] = (int(row["vehicles"]), float(row["distance"]))
    files = sorted((folder / "instances").glob("*.txt"))
    if not files:
        print(f"no instances under {folder / 'instances'}", file=sys.stderr)
        return 2
    rows = []
    header = "| instance | tasks | vehicles | BKS veh | distance | BKS dist | gap % | feasible | time s |"
    sep = "| --- | ---: | ---: | ---: | ---: | ---: | ---: | --- | ---: |"
    print(header)
    print(sep)
    for f in files:
        inst = read_pdptw(f)
        t0 = time.perf_counter()
        sol = solve_pdptw(inst, args.time_limit, seed=args.seed)
        wall = time.perf_counter() - t0
        bv, bd = bks.get(inst.name, (None, None))
        gap = None if bd is None else 100.0 * (sol.distance - bd) / bd
        row = {
            "instance": inst.name,
            "tasks": inst.n_nodes,
            "vehicles": sol.vehicles,
            "bks_vehicles": bv,
            "distance": sol.distance,
            "bks_distance": bd,
            "gap": gap,
            "feasible": sol.feasible,
            "time": wall,
        }
        rows.append(row)
        line = (
            f"| {inst.name} | {inst.n_nodes} | {sol.vehicles} | {bv if bv is not None else '-'} | "
            f"{sol.distance:.4f} | {bd if bd is not None else '-'} | "
            f"{'-' if gap is None else f'{gap:+.3f}'} | {'yes' if sol.feasible else 'NO'} | {wall:.1f} |"
        )
        print(line, flush=True)
        if sol.violations:
            for v in sol.violations[:5]:
                print(f"    violation: {v}", flush=True)
    with_bks = [r for r in rows if r["bks_vehicles"] is not None]
    same_veh = [r for r in with_bks if r["vehicles"] == r["bks_vehicles"]]
    gaps = [r["gap"] for r in with_bks]
    gaps_same = [r["gap"] for r in same_veh]
    summary = [
        f"instances: {len(rows)}, feasible: {sum(r['feasible'] for r in rows)}",
        f"best-known vehicle count reached: {len(same_veh)}/{len(with_bks)}; "
        f"fewer than best-known: {sum(r['vehicles'] < r['bks_vehicles'] for r in with_bks)}",
        f"mean distance gap, all with BKS: {statistics.fmean(gaps):+.3f} %" if gaps else "no BKS",
        f"mean distance gap, where vehicles = BKS: {statistics.fmean(gaps_same):+.3f} %" if gaps_same else "",
        f"max time: {max(r['time'] for r in rows):.1f} s (limit {args.time_limit:g} s)",
    ]
    for s in summary:
        if s:
            print(s)
    if not args.no_append:
        cmd = "python bench/bench_lilim.py " + " ".join(argv if argv is not None else sys.argv[1:])
        lines = [
            "",
            f"## Li & Lim PDPTW (heuristics engineer), {time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime())}",
            "",
            f"Command: `{cmd.strip()}`  ",
            f"Machine: {platform.machine()} {platform.python_implementation()} {platform.python_version()}, "
            "2 shared cores (noisy). Solver: PyVRP ILS over paired shipments, fixed cost per vehicle "
            "above any total distance (vehicles first), one run per instance, seed "
            f"{args.seed}. Distance: unrounded Euclidean from the routes, recomputed by "
            "`check_pdptw`, which also checked feasibility.",
            "",
            header,
            sep,
        ]
        for r in rows:
            lines.append(
                f"| {r['instance']} | {r['tasks']} | {r['vehicles']} | {r['bks_vehicles'] if r['bks_vehicles'] is not None else '-'} | "
                f"{r['distance']:.4f} | {r['bks_distance'] if r['bks_distance'] is not None else '-'} | "
                f"{'-' if r['gap'] is None else format(r['gap'], '+.3f')} | {'yes' if r['feasible'] else 'NO'} | {r['time']:.1f} |"
            )
        lines.append("")
        lines.extend(f"- {s}" for s in summary if s)
        # append (not rewrite): other benchmarks add their own sections to the same file
        with (ROOT / "BENCHMARKS.md").open("a", encoding="utf-8") as fh:
            fh.write("\n".join(lines) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

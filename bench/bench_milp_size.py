"""Supported sizes of the schedulers: the ch. 7 requests with many vessels, MILP and heuristic.

    python bench/bench_milp_size.py --vessels 3 50 100 200 230 --heuristic-vessels 10003
    python bench/bench_milp_size.py --vessels 300 --no-guard      # beyond the MILP's size guard

Each row is scenarios/ch7_itt.toml (Table 7.1, 7 requests, d/u travel times as
``ITTInstance.from_scenario`` builds them) with vessels added at berth 1, run in
a fresh subprocess so that its peak memory (ru_maxrss) is its own. For the MILP: the size
estimate (waterborne.scenario.sizes.milp_size, what the loader and solve_milp's guard use),
the built model (stage A of the tightening), the build time of one model, the whole
solve_milp wall time under the time limit, the status and the peak memory. For the
heuristic: wall time under its limit and peak memory. The table is what
docs/scenario_format.md quotes under "Supported sizes"; MILP_MAX_NONZEROS and
MILP_BUILD_S_PER_NONZERO in waterborne.scenario.sizes come from it.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tomllib

from _common import ROOT, append_benchmarks


def scenario(n_vessels: int, solver: str) -> dict:
    d = tomllib.loads((ROOT / "scenarios" / "ch7_itt.toml").read_text())
    d["vessels"] += [{"id": f"X{k}", "start_berth": "1"} for k in range(n_vessels - len(d["vessels"]))]
    d["scheduling"]["solver"] = solver
    return d


def one(n_vessels: int, solver: str, time_limit: float, no_guard: bool) -> dict:
    import resource
    import time

    from waterborne.scenario import scenario_from_dict
    from waterborne.schedule import ITTInstance, milp, solve_heuristic

    scn = scenario_from_dict(scenario(n_vessels, "heuristic"), ROOT / "scenarios" / "ch7_itt.toml")
    inst = ITTInstance.from_scenario(scn)
    row: dict = {"vessels": inst.n_vessels, "requests": inst.n_requests, "solver": solver, "limit_s": time_limit}
    if solver == "milp":
        if no_guard:
            milp.MILP_MAX_NONZEROS = 10**15
            milp.MILP_BUILD_S_PER_NONZERO = 0.0
        est = milp.estimate_milp_size(inst)
        row["estimated_nnz"] = est["nonzeros"]
        t = time.perf_counter()
        model = milp.build_milp(inst.with_settings(max_wait_s=0.0, max_delay_s=0.0))
        row["build_s"] = time.perf_counter() - t
        row["built_nnz"] = int(model.A.nnz)
        del model
        t = time.perf_counter()
        try:
            res = milp.solve_milp(inst, time_limit_s=time_limit)
            row.update(status=res.status, objective=res.objective)
        except Exception as exc:  # the guard's refusal is a result here
            row.update(status=f"refused: {type(exc).__name__}", objective=None)
        row["wall_s"] = time.perf_counter() - t
    else:
        t = time.perf_counter()
        res = solve_heuristic(inst, time_limit)
        row.update(status=res.status, objective=res.objective, wall_s=time.perf_counter() - t)
    row["peak_mb"] = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    return row


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--vessels", type=int, nargs="*", default=[3, 50, 100, 200, 230])
    ap.add_argument("--heuristic-vessels", type=int, nargs="*", default=[10_003])
    ap.add_argument("--time-limit", type=float, default=300.0)
    ap.add_argument("--heuristic-limit", type=float, default=20.0)
    ap.add_argument("--no-guard", action="store_true", help="build and solve beyond the MILP's size guard")
    ap.add_argument("--no-append", action="store_true")
    ap.add_argument("--one", nargs=4, help=argparse.SUPPRESS)
    a = ap.parse_args()
    if a.one:
        k, solver, limit, ng = a.one
        print(json.dumps(one(int(k), solver, float(limit), ng == "1")))
        return
    rows = []
    jobs = [(k, "milp", a.time_limit) for k in a.vessels] + [(k, "heuristic", a.heuristic_limit) for k in a.heuristic_vessels]
    for k, solver, limit in jobs:
        out = subprocess.run(
            [sys.executable, __file__, "--one", str(k), solver, str(limit), "1" if a.no_guard else "0"],
            capture_output=True, text=True, check=True,
        )
        rows.append(json.loads(out.stdout.strip().splitlines()[-1]))
        print(rows[-1], flush=True)
    lines = [
        "| vessels | requests | solver | estimated nonzeros | built nonzeros (stage A) | one build s | time limit s | wall s | status | peak MB |",
        "| ---: | ---: | --- | ---: | ---: | ---: | ---: | ---: | --- | ---: |",
    ]
    for r in rows:
        est = f"{r['estimated_nnz']:,}" if "estimated_nnz" in r else "-"
        built = f"{r['built_nnz']:,}" if "built_nnz" in r else "-"
        build = f"{r['build_s']:.2f}" if "build_s" in r else "-"
        lines.append(f"| {r['vessels']} | {r['requests']} | {r['solver']} | {est} | {built} | {build} | "
                     f"{r['limit_s']:g} | {r['wall_s']:.1f} | {r['status']} | {r['peak_mb']:.0f} |")
    lines.append("")
    lines.append("scenarios/ch7_itt.toml (Table 7.1) with vessels added at berth 1; one subprocess per row. "
                 "The MILP's guard (waterborne.scenario.sizes.MILP_MAX_NONZEROS = 2,500,000 estimated "
                 "nonzeros) admits up to 233 vessels here.")
    print("\n".join(lines))
    if not a.no_append:
        cmd = "python bench/bench_milp_size.py " + " ".join(sys.argv[1:])
        append_benchmarks("Supported sizes: schedulers with many vessels (issue 11)", cmd, lines)


if __name__ == "__main__":
    main()

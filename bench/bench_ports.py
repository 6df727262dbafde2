"""The busy-port must-hold list (issue 13) on generated ports of many seeds: which ports pass which item.

    python bench/bench_ports.py [--port scenarios/ch7_itt.toml] [--vessels 6] [--requests 24]
                                [--horizon 3600] [--seeds 1:6] [--jobs 2] [--no-append]

For each seed the port generator (``waterborne make-port``, docs/port_generator.md) writes the
port with that fleet and demand; the heuristic's wall-clock cap is raised to 900 s so that every
schedule stops on its iteration budget (the same schedule on any machine and load: the row's
``stop`` column says ``budget``). The main job (schedule, closed and open loop, ``run_job``) runs
on each, ``--jobs`` at a time (one BLAS thread each). One row per port: non-performance closed /
open / planned, separation breach pair-steps and least separation closed / open, ν/τ limit steps,
steps without a validated plan, recoveries, requests delivered, and the items of the must-hold
list it fails. The closed loop's behaviour on these ports is chaotic (a 40 s delay at one berth
reorders who meets whom at the next), so one seed says little: read the counts over the seeds.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

sys.path.insert(0, str(Path(__file__).parent))
from _common import ROOT, append_benchmarks  # noqa: E402


def _one(args: tuple) -> dict:
    port, vessels, requests, horizon, seed = args
    for var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
        os.environ[var] = "1"
    from waterborne.jobs import run_job
    from waterborne.scenario import load_scenario
    from waterborne.scenario.generate import SchedulingOverrides, generate_port_scenario

    text = generate_port_scenario(port, vessels, requests, horizon, seed, scheduling=SchedulingOverrides(time_limit_s=900.0),
                                  name=f"gen_{vessels}v_{requests}r_s{seed}")
    with tempfile.TemporaryDirectory() as tmp:
        f = Path(tmp) / "port.toml"
        f.write_text(text, encoding="utf-8")
        run_job(load_scenario(f), Path(tmp) / "out", progress=False)
        m = json.loads((Path(tmp) / "out" / "metrics.json").read_text(encoding="utf-8"))
    op = m["open_loop"]
    row = {
        "seed": seed, "closed": m["non_performance_rate"], "open": op["non_performance_rate"],
        "plan": m["planned_non_performance_rate"], "breaches": (m["separation_breaches"], op["separation_breaches"]),
        "least": (m["least_separation"]["distance_m"], op["least_separation"]["distance_m"]),
        "limits": (m["constraint_violations"], op["constraint_violations"]), "no_plan": m["no_plan_steps"],
        "failing": m["realtime_schedules"]["failing"], "recoveries": (m["recoveries"], op["recoveries"]),
        "delivered": (m["requests_delivered"], len(m["requests"])), "stop": m["scheduling"]["stopped_by"],
        "rtf": m.get("real_time_factor_closed"),
    }
    row["fails"] = _fails(row)
    return row


def _fails(r: dict) -> list[str]:
    """The must-hold items of issue 13 a port's run breaks."""
    out = []
    if any(r["breaches"]):
        out.append("separation")
    if any(r["limits"]):
        out.append("limits")
    if r["no_plan"] or r["failing"]:
        out.append("no-plan/validator")
    if r["delivered"][0] < r["delivered"][1]:
        out.append("delivered")
    if r["closed"] > r["plan"] + 1e-9:
        out.append("closed > plan")
    if r["closed"] > r["open"] + 1e-9:
        out.append("closed > open")
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--port", default=str(ROOT / "scenarios" / "ch7_itt.toml"))
    ap.add_argument("--vessels", type=int, default=6)
    ap.add_argument("--requests", type=int, default=24)
    ap.add_argument("--horizon", type=float, default=3600.0)
    ap.add_argument("--seeds", default="1:6")
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--no-append", action="store_true")
    a = ap.parse_args()
    lo, _, hi = a.seeds.partition(":")
    seeds = range(int(lo), int(hi or lo) + 1)
    tasks = [(a.port, a.vessels, a.requests, a.horizon, s) for s in seeds]
    with ProcessPoolExecutor(max_workers=a.jobs) as pool:
        rows = sorted(pool.map(_one, tasks), key=lambda r: r["seed"])
    pct = lambda v: f"{100 * v:.2f}"  # noqa: E731
    lines = ["| seed | non-performance closed / open (plan) | breach pair-steps | least separation m | limit steps | "
             "no-plan steps | recoveries | delivered | schedule stop | fails |",
             "| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |"]
    for r in rows:
        lines.append(f"| {r['seed']} | {pct(r['closed'])} / {pct(r['open'])} % ({pct(r['plan'])} %) | {r['breaches'][0]} / {r['breaches'][1]} | "
                     f"{r['least'][0]:.1f} / {r['least'][1]:.1f} | {r['limits'][0]} / {r['limits'][1]} | {r['no_plan']} | "
                     f"{r['recoveries'][0]} / {r['recoveries'][1]} | {r['delivered'][0]} / {r['delivered'][1]} | {r['stop']} | "
                     f"{', '.join(r['fails']) or '-'} |")
    items = ["separation", "limits", "no-plan/validator", "delivered", "closed > plan", "closed > open"]
    n = len(rows)
    lines += ["", "Ports that pass each item: " + "; ".join(f"{k.replace('closed > ', 'closed <= ')} {sum(k not in r['fails'] for r in rows)} / {n}"
                                                        for k in items) + "."]
    print("\n".join(lines))
    if not a.no_append:
        cmd = (f"python bench/bench_ports.py --port {Path(a.port).relative_to(ROOT) if Path(a.port).is_relative_to(ROOT) else a.port} "
               f"--vessels {a.vessels} --requests {a.requests} --horizon {a.horizon:g} --seeds {a.seeds} --jobs {a.jobs}")
        append_benchmarks(f"Generated ports, {a.vessels} vessels, {a.requests} requests, {a.horizon:g} s: the must-hold list (issue 13)",
                          cmd, lines)


if __name__ == "__main__":
    main()

"""Initial MILP of the ch. 7 main job under both travel-time models, current code vs a baseline.

    python bench/bench_milp_lanes.py --repeats 3 --baseline-src /tmp/base/src --baseline-repeats 1

The instances (`itt_instance(scn, "thesis" | "lane-profile")` of scenarios/ch7_itt.toml) are
built once with the current code and pickled; each solve runs in a fresh subprocess with
PYTHONPATH set to the code under test, so the baseline solves the very same instance.
Reports median wall time, status, objective and the solver's message (the tightening stages).
"""

from __future__ import annotations

import argparse
import json
import os
import pickle
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path

from _common import ROOT, append_benchmarks


def solve_one(path: str, time_limit: float) -> None:
    import time

    from waterborne.schedule import solve_milp

    inst = pickle.loads(Path(path).read_bytes())
    t = time.perf_counter()
    res = solve_milp(inst, time_limit_s=time_limit, mip_gap=1e-4)
    print(json.dumps({"wall_s": time.perf_counter() - t, "status": res.status, "objective": res.objective,
                      "gap": res.mip_gap, "message": res.message}))


def run(src: str, path: str, time_limit: float) -> dict:
    env = dict(os.environ, PYTHONPATH=f"{src}{os.pathsep}{ROOT / 'bench'}")
    out = subprocess.run([sys.executable, __file__, "--solve-only", path, "--time-limit", str(time_limit)],
                         env=env, capture_output=True, text=True, check=True)
    return json.loads(out.stdout.strip().splitlines()[-1])


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--baseline-src", default=None)
    ap.add_argument("--baseline-repeats", type=int, default=1)
    ap.add_argument("--time-limit", type=float, default=300.0)
    ap.add_argument("--solve-only", default=None, help=argparse.SUPPRESS)
    ap.add_argument("--no-append", action="store_true")
    args = ap.parse_args()
    if args.solve_only:
        solve_one(args.solve_only, args.time_limit)
        return
    from waterborne.scenario import load_scenario
    from waterborne.sim.itt import itt_instance

    scn = load_scenario(ROOT / "scenarios" / "ch7_itt.toml")
    tmp = Path(tempfile.mkdtemp(prefix="milp_lanes_"))
    lines = ["| travel times | code | runs | median wall s | status | objective | stages (solver message) |",
             "| --- | --- | ---: | ---: | --- | ---: | --- |"]
    for model in ("thesis", "lane-profile"):
        inst, _ = itt_instance(scn, model)
        path = tmp / f"{model}.pkl"
        path.write_bytes(pickle.dumps(inst))
        codes = [("current", str(ROOT / "src"), args.repeats)]
        if args.baseline_src:
            codes.append(("baseline", args.baseline_src, args.baseline_repeats))
        for name, src, reps in codes:
            rs = [run(src, str(path), args.time_limit) for _ in range(reps)]
            med = statistics.median(r["wall_s"] for r in rs)
            last = rs[-1]
            row = (f"| {model} | {name} | {reps} | {med:.1f} | {last['status']} | {last['objective']:.6g} | "
                   f"{last['message'][:160]} |")
            print(row, flush=True)
            lines.append(row)
    print("\n".join(lines))
    if not args.no_append:
        cmd = " ".join(["python", "bench/bench_milp_lanes.py", *sys.argv[1:]])
        append_benchmarks("Initial MILP of the main job: thesis vs lane-profile travel times", cmd,
                          lines + ["", f"Load average at the end: {os.getloadavg()[0]:.1f}."])


if __name__ == "__main__":
    main()

"""Initial MILP of the ch. 7 main job under both travel-time models, current code vs a baseline.

    python bench/bench_milp_lanes.py --repeats 3 --baseline-src /tmp/base/src --baseline-repeats 1

The instances (`itt_instance(scn, "thesis" | "lane-profile")` of scenarios/ch7_itt.toml) are
built once with the current code and pickled; each solve runs in a fresh subprocess with
PYTHONPATH set to the code under test, so the baseline solves the very same instance.
Reports median wall time, status, objective and the solver's message (the tightening stages).

``--physical-limit`` adds the MILP on the lane losses of the fastest sailing physics allows a
point mass on the leg follower's rounded path (keep-to-starboard offset 0): full thrust less
the hull's surge resistance to speed up, full reverse thrust plus resistance to brake,
a(u) = (τ_u,max − R(u))/m_u, b(u) = (τ_u,max + R(u))/m_u, R(u) = −(X_u u + X_|u|u |u|u + X_uuu u³),
and the yaw-rate bound r_max/|κ| on the arcs. Its optimum tells whether Table 7.1 can be met
at all by a hull of our limits on our lanes (no delay), against the leg follower's own, more
cautious profile (0.75 / 0.9 of τ_u,max/m_u, 0.9 r_max, lanes offset to starboard).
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
    w = inst.weights
    terms = res.cost_terms or {}
    print(json.dumps({"wall_s": time.perf_counter() - t, "status": res.status, "objective": res.objective,
                      "gap": res.mip_gap, "message": res.message,
                      "delay_s": terms["c6"] / w.c6 if "c6" in terms and w.c6 > 0 else None,
                      "wait_s": terms["c5"] / w.c5 if "c5" in terms and w.c5 > 0 else None}))


def run(src: str, path: str, time_limit: float) -> dict:
    env = dict(os.environ, PYTHONPATH=f"{src}{os.pathsep}{ROOT / 'bench'}")
    out = subprocess.run([sys.executable, __file__, "--solve-only", path, "--time-limit", str(time_limit)],
                         env=env, capture_output=True, text=True, check=True)
    return json.loads(out.stdout.strip().splitlines()[-1])


def physical_limit_loss(scn, inst):
    """(B, B) lane time loss of the point-mass bound described in the module docstring."""
    import math

    import numpy as np

    from waterborne.control.fleet.leg_follower import FleetLegFollower
    from waterborne.guidance.lanes import RoundedPath

    vt = scn.vessel_type
    p = vt.params
    m_u, t_max, r_max = p.m - p.X_udot, float(vt.limits.tau_max[0]), float(vt.limits.nu_max[2])

    def resistance(u: float) -> float:
        return -(p.X_u * u + p.X_absu_u * abs(u) * u + p.X_uuu * u**3)

    def sail_time(s, v_lim, u_c):
        v = np.minimum(v_lim, u_c)
        v[0] = v[-1] = 0.0
        ds = np.diff(s)
        for j in range(1, len(v)):
            v[j] = min(v[j], math.sqrt(v[j - 1] ** 2 + 2.0 * max(t_max - resistance(v[j - 1]), 0.0) / m_u * ds[j - 1]))
        for j in range(len(v) - 2, -1, -1):
            v[j] = min(v[j], math.sqrt(v[j + 1] ** 2 + 2.0 * (t_max + resistance(v[j + 1])) / m_u * ds[j]))
        return float(np.sum(ds / np.maximum(0.5 * (v[1:] + v[:-1]), 1e-3)))

    radius = FleetLegFollower(scn).corner_radius_m
    speeds = sorted({*map(float, inst.speed_levels_mps), *inst.speed_range_mps})
    loss = np.zeros_like(inst.distance_m)
    for a, ba in enumerate(inst.berths):
        for b, bb in enumerate(inst.berths):
            if a != b:
                path = RoundedPath(np.asarray(scn.route_between(ba, bb).waypoints, float), radius, 0.0)
                kap = np.abs(path.curvature)
                v_lim = np.where(kap > 1e-9, r_max / np.maximum(kap, 1e-9), np.inf)
                d = float(inst.distance_m[a, b])
                loss[a, b] = max(0.0, max(sail_time(path.s, v_lim, u) - d / u for u in speeds))
    return loss


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--baseline-src", default=None)
    ap.add_argument("--baseline-repeats", type=int, default=1)
    ap.add_argument("--time-limit", type=float, default=300.0)
    ap.add_argument("--solve-only", default=None, help=argparse.SUPPRESS)
    ap.add_argument("--physical-limit", action="store_true", help="also the point-mass physical-limit lane losses")
    ap.add_argument("--no-append", action="store_true")
    args = ap.parse_args()
    if args.solve_only:
        solve_one(args.solve_only, args.time_limit)
        return
    from waterborne.scenario import load_scenario
    from waterborne.schedule.travel_times import itt_instance

    scn = load_scenario(ROOT / "scenarios" / "ch7_itt.toml")
    tmp = Path(tempfile.mkdtemp(prefix="milp_lanes_"))
    lines = ["| travel times | code | runs | median wall s | status | objective | stages (solver message) |",
             "| --- | --- | ---: | ---: | --- | ---: | --- |"]
    models = ["thesis", "lane-profile"] + (["physical-limit"] if args.physical_limit else [])
    for model in models:
        if model == "physical-limit":
            base, _ = itt_instance(scn, "thesis")
            inst = base.with_lane_loss(physical_limit_loss(scn, base))
        else:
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
            delay = ""
            if last.get("delay_s") is not None:
                delay = f" (total delay {last['delay_s']:.1f} s, wait {last['wait_s']:.1f} s)"
            row = (f"| {model} | {name} | {reps} | {med:.1f} | {last['status']} | {last['objective']:.6g}{delay} | "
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

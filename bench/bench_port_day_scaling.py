"""How the online closed loop's step time grows with the fleet (issue 14): 6 to 30+ vessels.

For each fleet size V a port day is drawn on the ch. 7 port (``waterborne make-port ... --port-day``,
the committed days' terminals, seed and daily volume, 1500 TEU a day, over 6 h), and its online closed
loop runs for the first ``--until`` simulated seconds. Per size: the controller step (median and
p99 ms) split into dispatch, speed assignment and leg following (the fleet MPC), the plant and
logging, the real-time factor, and the must-hold figures of the window (breaches, limit steps,
steps without a plan). A figure of the split against V goes to ``--plot``.

Usage: python bench/bench_port_day_scaling.py [--sizes 6,12,18,24,30] [--until 1800] [--plot PNG] [--append]
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).parent))
from _common import ROOT, append_benchmarks  # noqa: E402

from waterborne.jobs.make_port import make_port_job  # noqa: E402
from waterborne.scenario import load_scenario  # noqa: E402
from waterborne.scenario.generate import PortDay, SchedulingOverrides  # noqa: E402
from waterborne.schedule.online import scenario_initial  # noqa: E402
from waterborne.schedule.travel_times import itt_instance  # noqa: E402
from waterborne.sim.itt import itt_metrics, limit_violations, run_itt  # noqa: E402

TERMINALS = "APM=1:1600,ECT=2+6:3600,HPD=3:1600,AMZ=4:1600,EMX=5:1500"
TEU_PER_DAY = 1500.0
HORIZON_S = 21600.0
#: w_max as the committed medium day sets it (horizon + longest window: sparse requests wait long)
MAX_WAIT_S = 25200.0


def one_size(v: int, until: float, folder: Path) -> dict:
    out = folder / f"day_{v}.toml"
    demand = PortDay(teu_per_day=TEU_PER_DAY, terminals=TERMINALS)
    make_port_job(ROOT / "scenarios" / "ch7_itt.toml", out, v, None, HORIZON_S, 14, demand=demand, overwrite=True,
                  scheduling=SchedulingOverrides(max_wait_s=MAX_WAIT_S))
    scn = load_scenario(out)
    inst, prof = itt_instance(scn)
    initial, known = scenario_initial(inst, scn)
    t0 = time.perf_counter()
    res = run_itt(scn, "closed", initial=initial, controller="dppf-ata-fast", instance=inst, profiles=prof, duration_s=until)
    wall = time.perf_counter() - t0
    m = itt_metrics(res)
    steps = np.asarray(res.sim.step_times_ms, float)
    n = max(res.sim.steps, 1)
    speed = sum(res.speed_times_ms) / 1e3
    disp = sum(d[3] for d in res.dispatches) / 1e3
    return {"vessels": v, "requests": inst.n_requests, "steps": res.sim.steps, "step_median_ms": float(np.median(steps)),
            "step_p99_ms": float(np.percentile(steps, 99)), "dispatch_ms": 1e3 * disp / n, "speed_ms": 1e3 * speed / n,
            "leg_ms": (steps.sum() / 1e3 - speed - disp) * 1e3 / n, "plant_ms": (wall - steps.sum() / 1e3) * 1e3 / n,
            "rtf": res.sim.steps * res.sim.sampling_time_s / wall, "breaches": m["separation_breaches"],
            "limits": limit_violations(m), "no_plan": m["no_plan_steps"], "recoveries": m["recoveries"]}


def plot(rows: list[dict], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    v = [r["vessels"] for r in rows]
    fig, ax = plt.subplots(figsize=(7, 4))
    bottom = np.zeros(len(rows))
    for key, label in (("leg_ms", "leg following (fleet MPC)"), ("speed_ms", "speed assignment"),
                       ("dispatch_ms", "dispatch"), ("plant_ms", "plant and logging")):
        vals = np.array([r[key] for r in rows])
        ax.bar(v, vals, bottom=bottom, width=3.0, label=label)
        bottom += vals
    ax.set_xlabel("vessels")
    ax.set_ylabel("mean wall time per control step [ms]")
    ax.set_title("online closed loop: time per step against fleet size")
    ax.legend()
    ax.grid(True, axis="y", alpha=0.3)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--sizes", default="6,12,18,24,30")
    ap.add_argument("--until", type=float, default=1800.0)
    ap.add_argument("--plot", default=None)
    ap.add_argument("--append", action="store_true")
    a = ap.parse_args()
    rows = []
    with tempfile.TemporaryDirectory() as d:
        for v in [int(x) for x in a.sizes.split(",")]:
            rows.append(one_size(v, a.until, Path(d)))
            print(rows[-1], flush=True)
    lines = ["| vessels | requests (day) | steps | step median / p99 ms | dispatch / speed assignment / leg following / plant ms per step "
             "| RTF | breach pair-steps | limit steps | no-plan steps | recoveries |",
             "| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |"]
    for r in rows:
        lines.append(f"| {r['vessels']} | {r['requests']} | {r['steps']} | {r['step_median_ms']:.0f} / {r['step_p99_ms']:.0f} "
                     f"| {r['dispatch_ms']:.2f} / {r['speed_ms']:.1f} / {r['leg_ms']:.1f} / {r['plant_ms']:.1f} | {r['rtf']:.1f} "
                     f"| {r['breaches']} | {r['limits']} | {r['no_plan']} | {r['recoveries']} |")
    print("\n".join(lines))
    if a.plot:
        plot(rows, Path(a.plot))
    if a.append:
        cmd = "python bench/bench_port_day_scaling.py " + " ".join(x for x in sys.argv[1:] if x != "--append")
        append_benchmarks("Port day: step time against fleet size (online closed loop)", cmd, lines)


if __name__ == "__main__":
    main()

"""The online closed loop of a port day against the rule-based dispatcher (issue 14).

For one scenario: the initial schedule of the requests known at the start, then the closed loop
(insertion + relocation at each announcement, real-time speed assignment every step) and the
rule-based baseline (nearest vessel, earliest due first, fixed cruise speed). Per loop it prints
the must-hold figures (separation breaches, least distance, ν/τ limit steps, steps without a plan,
delivered), non-performance, TEU per hour, energy per TEU·km, and for the closed loop the
real-time factor and the time per step split into dispatch, speed assignment, leg following
(the fleet MPC) and plant/logging, and the peak RSS of the process.

``--until S`` stops both loops at S simulated seconds (a window of a long day; requests not yet
delivered then are counted undelivered, so figures of a cut run are not the day's).
``--admm-stats`` prints, per loop, what the fleet MPC's coupled subgraphs did, read from the
results table (one solve per subgraph and step: its size, ADMM iterations, whether it needed the
recovery, its wall time). ``--episodes`` prints every separation episode (the pair, when, how
near, and both vessels' states at the least distance).

Usage: python bench/bench_port_day.py SCENARIO [--until S] [--no-baseline] [--admm-stats] [--episodes] [--progress] [--append]
"""

from __future__ import annotations

import argparse
import resource
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).parent))
from _common import append_benchmarks  # noqa: E402

from waterborne.scenario import load_scenario  # noqa: E402
from waterborne.schedule.online import scenario_initial  # noqa: E402
from waterborne.schedule.travel_times import itt_instance  # noqa: E402
from waterborne.sim.itt import itt_metrics, limit_violations, run_itt  # noqa: E402


def loop_figures(name: str, out, wall_s: float) -> dict:
    m = itt_metrics(out)
    pd = m["port_day"]
    sim_s = out.sim.steps * float(out.sim.sampling_time_s)
    step_s = sum(out.sim.step_times_ms) / 1e3
    speed_s = sum(out.speed_times_ms) / 1e3
    disp_s = sum(d[3] for d in out.dispatches) / 1e3
    least = m["least_separation"]
    return {
        "loop": name, "np": 100 * m["non_performance_rate"], "delivered": m["requests_delivered"], "n": len(m["requests"]),
        "breaches": m["separation_breaches"], "least": None if least is None else least["distance_m"],
        "limits": limit_violations(m), "no_plan": m["no_plan_steps"], "rt_failing": m["realtime_schedules"]["failing"],
        "recoveries": m["recoveries"], "teu_h": pd["teu_per_hour"], "e_teukm": pd["energy_kJ_per_teu_km"],
        "util": pd["utilisation"], "sim_s": sim_s, "wall_s": wall_s, "rtf": sim_s / max(wall_s, 1e-9),
        "split": {"dispatch": disp_s, "speed assignment": speed_s, "leg following": step_s - speed_s - disp_s,
                  "plant and logging": wall_s - step_s},
        "steps": out.sim.steps, "step_ms_median": float(np.median(out.sim.step_times_ms)) if out.sim.step_times_ms else 0.0,
    }


def admm_stats(out) -> list[str]:
    """The coupled subgraph solves of a loop, from its results table (module docstring)."""
    c = out.sim.columns
    size = np.asarray(c["subgraph_size"], float) if "subgraph_size" in c else np.zeros(0)
    keep = size > 1.5
    if not np.any(keep):
        return ["no coupled subgraph solves"]
    t = np.asarray(c["t_s"], float)[keep]
    label = np.asarray(c["subgraph"], float)[keep]
    it = np.asarray(c["admm_iterations"], float)[keep]
    wall = np.asarray(c["admm_wall_ms"], float)[keep] if "admm_wall_ms" in c else np.full(len(t), np.nan)
    rec = np.asarray(c["recovery"], float)[keep] if "recovery" in c else np.zeros(len(t))
    _, first = np.unique(np.stack([t, label], axis=1), axis=0, return_index=True)  # one row per (step, subgraph)
    size, it, wall, rec = size[keep][first], it[first], wall[first], np.nan_to_num(rec[first]) > 0.5
    sizes = np.bincount(size.astype(int))
    return [f"coupled subgraph solves {len(it)}; iterations median / p90 / p99 / max "
            + " / ".join(f"{v:.0f}" for v in np.percentile(it, [50, 90, 99, 100]))
            + f"; recovered (no consensus) {int(rec.sum())} ({100 * rec.mean():.1f} %); ADMM wall {np.nansum(wall) / 1e3:.1f} s, "
            f"of it recovered solves {np.nansum(wall[rec]) / 1e3:.1f} s",
            "solves by subgraph size: " + ", ".join(f"{k}: {int(n)}" for k, n in enumerate(sizes) if n)]


def episode_lines(out) -> list[str]:
    """Every separation episode of a loop: pair, start–end, steps, least distance, both states."""
    lines = []
    for e in out.separation_events:
        states = "; ".join(f"{v} ({s['x_m']:.0f}, {s['y_m']:.0f}) u {s['u_mps']:.2f} m/s"
                           + (" sailing" if s.get("sailing") else " stationary") for v, s in e["states"].items())
        lines.append(f"{'–'.join(e['vessels'])} {e['start_s']:.0f}–{e['end_s']:.0f} s, {e['steps']} steps, "
                     f"least {e['distance_m']:.1f} m: {states}")
    return lines or ["no separation episode"]


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("scenario")
    ap.add_argument("--until", type=float, default=None, help="stop both loops at this simulated time (s)")
    ap.add_argument("--no-baseline", action="store_true")
    ap.add_argument("--admm-stats", action="store_true", help="print the coupled subgraph solves of each loop")
    ap.add_argument("--episodes", action="store_true", help="print every separation episode of each loop")
    ap.add_argument("--append", action="store_true", help="append the table to BENCHMARKS.md")
    ap.add_argument("--progress", action="store_true", help="print each loop's progress (simulated time, requests done)")
    a = ap.parse_args()
    scn = load_scenario(a.scenario)
    inst, prof = itt_instance(scn)
    st = scn.scheduling
    t0 = time.perf_counter()
    initial, known = scenario_initial(inst, scn)
    t_sched = time.perf_counter() - t0
    print(f"{scn.name}: {len(scn.vessels)} vessels, {inst.n_requests} requests ({inst.n_requests - len(known)} announced "
          f"during the run); initial schedule of {len(known)}: {initial.status} in {t_sched:.1f} s", flush=True)
    rows = []
    for name, disp in (("closed loop", "plan"),) + ((() if a.no_baseline else (("rule-based", "rule"),))):
        t0 = time.perf_counter()
        out = run_itt(scn, "closed" if disp == "plan" else "open", initial=initial, controller="dppf-ata-fast", instance=inst,
                      profiles=prof, dispatcher=disp, duration_s=a.until, progress=a.progress)
        rows.append(loop_figures(name, out, time.perf_counter() - t0))
        print(rows[-1], flush=True)
        for flag, lines in ((a.admm_stats, admm_stats), (a.episodes, episode_lines)):
            if flag:
                print("\n".join(f"{name}: {line}" for line in lines(out)), flush=True)
    rss = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0
    lines = [f"`{scn.name}`: {len(scn.vessels)} vessels, {inst.n_requests} requests, {inst.n_requests - len(known)} announced "
             f"during the run; initial schedule ({st.solver}) {t_sched:.1f} s" + (f"; both loops cut at {a.until:g} s" if a.until else ""),
             "",
             "| loop | non-performance | delivered | breach pair-steps | least m | limit steps | no-plan steps | recoveries "
             "| TEU/h | energy kJ per TEU·km | sim s | wall s | RTF |",
             "| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |"]
    for r in rows:
        e = "–" if r["e_teukm"] is None else f"{r['e_teukm']:.4g}"
        least = "–" if r["least"] is None else f"{r['least']:.1f}"
        lines.append(f"| {r['loop']} | {r['np']:.2f} % | {r['delivered']} / {r['n']} | {r['breaches']} | {least} | {r['limits']} "
                     f"| {r['no_plan']} | {r['recoveries']} | {r['teu_h']:.1f} | {e} | {r['sim_s']:.0f} | {r['wall_s']:.0f} | {r['rtf']:.1f} |")
    c = rows[0]
    lines += ["", "Closed loop per step (" + f"{c['steps']} steps, median {c['step_ms_median']:.1f} ms controller step): "
              + ", ".join(f"{k} {v:.1f} s" for k, v in c["split"].items()) + f"; peak RSS {rss:.0f} MB"]
    print("\n".join(lines))
    if a.append:
        cmd = "python bench/bench_port_day.py " + " ".join(sys.argv[1:]).replace(" --append", "")
        append_benchmarks(f"Port day: online closed loop vs the rule-based dispatcher ({scn.name})", cmd, lines)


if __name__ == "__main__":
    main()

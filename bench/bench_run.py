"""Wall time of the main job (`waterborne run` on the embedded ch. 7 scenario) and its split.

Real-time factor = simulated seconds of the closed loop / its wall seconds (goal >= 10).
Usage: python bench/bench_run.py [--repeats 3] [--travel-time thesis|lane-profile] [--scenario PATH]
                                 [--skip-cli] [--no-append]
(``--scenario``: another scenario than the embedded default, e.g. scenarios/ch7_busy_port.toml;
``--skip-cli``: time run_job only, not also the CLI.)
"""

from __future__ import annotations

import argparse
import json
import re
import subprocess
import sys
import tempfile
import time
from collections import Counter
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).parent))
from _common import append_benchmarks  # noqa: E402

from waterborne.scenario import default_scenario_path, load_scenario  # noqa: E402
from waterborne.jobs import run_job  # noqa: E402


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--travel-time", choices=("thesis", "lane-profile"), default=None,
                    help="travel times of the initial schedule (waterborne run --travel-time; default: the scenario's)")
    ap.add_argument("--scenario", default=None, help="scenario file (default: the embedded ch7_itt)")
    ap.add_argument("--skip-cli", action="store_true", help="do not also time the CLI")
    ap.add_argument("--no-append", action="store_true")
    a = ap.parse_args()
    scn = load_scenario(a.scenario or default_scenario_path())
    a.travel_time = a.travel_time or scn.scheduling.travel_time_model
    rows, cli_walls, causes = [], [], None
    for _ in range(a.repeats):
        with tempfile.TemporaryDirectory() as d:
            t0 = time.perf_counter()
            m = run_job(scn, d, progress=False, log=lambda s: None, travel_time_model=a.travel_time)
            rows.append((time.perf_counter() - t0, m))
            causes = causes or recovery_causes(Path(d) / "events.json")
        if a.skip_cli:
            continue
        with tempfile.TemporaryDirectory() as d:
            t0 = time.perf_counter()
            cmd = ["waterborne", "run", *([a.scenario] if a.scenario else []), "--out", d, "--quiet", "--travel-time", a.travel_time]
            subprocess.run(cmd, check=True, capture_output=True)
            cli_walls.append(time.perf_counter() - t0)
    med = lambda xs: float(np.median(xs))  # noqa: E731
    tim = {k: med([r[1]["timing_s"][k] for r in rows]) for k in rows[0][1]["timing_s"]}
    sim_s = rows[0][1]["steps"] * rows[0][1]["sampling_time_s"]
    m0 = rows[0][1]
    lines = [
        f"Scenario {scn.name}: {len(scn.vessels)} vessels, {len(scn.requests)} requests.", "",
        "| part | median wall s |", "| --- | --- |",
        *([f"| whole `waterborne run` (CLI, incl. start-up, figures, report) | {med(cli_walls):.1f} |"] if cli_walls else []),
        f"| run_job (schedule + both loops + figures) | {med([r[0] for r in rows]):.1f} |",
        f"| scheduling ({m0['scheduling']['solver']}) | {tim['scheduling']:.2f} |",
        f"| closed loop: total | {tim['closed_loop']:.2f} |",
        f"| closed loop: speed assignment (every step) | {tim['closed_speed_assignment']:.2f} |",
        f"| closed loop: control (leg following) | {tim['closed_control']:.2f} |",
        f"| closed loop: plant, berth logic, logging | {tim['closed_plant_and_logging']:.2f} |",
        f"| open loop: total | {tim['open_loop']:.2f} |",
        "",
        f"Closed loop: {sim_s:.0f} simulated s, real-time factor {sim_s / tim['closed_loop']:.0f} (goal >= 10); "
        f"non-performance closed {100 * rows[0][1]['non_performance_rate']:.2f} %, open "
        f"{100 * rows[0][1]['open_loop']['non_performance_rate']:.2f} %. Leg follower: {rows[0][1]['leg_follower']}; "
        f"travel time model {a.travel_time}; punctuality margin {m0['arrival_margin_s']:g} s; recoveries closed "
        f"{m0['recoveries']}, open {m0['open_loop']['recoveries']}; min distance between sailing vessels closed "
        f"{m0['min_pairwise_distance_m']:.1f} m, open {m0['open_loop']['min_pairwise_distance_m']:.1f} m; "
        f"initial schedule {rows[0][1]['scheduling']['status']}, objective "
        f"{rows[0][1]['scheduling']['objective']:.5g}; real-time schedules passing the validator "
        f"{rows[0][1]['realtime_schedules']['validated'] - rows[0][1]['realtime_schedules']['failing']} of "
        f"{rows[0][1]['realtime_schedules']['validated']}.",
        "",
        f"Safety and plans (closed / open): separation breaches {m0['separation_breaches']} / "
        f"{m0['open_loop']['separation_breaches']} pair-steps; least separation {_least(m0)} / {_least(m0['open_loop'])}; "
        f"ν/τ limit violations {m0['constraint_violations']} / {m0['open_loop']['constraint_violations']} steps; "
        f"control steps without a validated plan {m0['no_plan_steps']}; the initial schedule plans "
        f"{100 * m0['planned_non_performance_rate']:.2f} % late; waiting for berths "
        f"{sum(w['waited_s'] for w in m0['berth_waiting'].values()):.0f} s "
        f"({sum(w['held'] for w in m0['berth_waiting'].values())} stays held at a holding point).",
        "",
        "Closed-loop recoveries by cause: " + (", ".join(f"{k}: {v}" for k, v in causes.most_common()) or "none") + ".",
        "",
        "Delay per request (s), closed / open loop: " + ", ".join(
            f"{rc['request']}: {_s(rc['delay_s'])} / {_s(ro['delay_s'])}"
            for rc, ro in zip(rows[0][1]["requests"], rows[0][1]["open_loop"]["requests"])),
    ]
    print("\n".join(lines))
    if not a.no_append:
        extra = (f" --scenario {a.scenario}" if a.scenario else "") + (" --skip-cli" if a.skip_cli else "")
        append_benchmarks("Main job: waterborne run (ch. 7 closed and open loop)",
                          f"python bench/bench_run.py --repeats {a.repeats} --travel-time {a.travel_time}{extra}", lines)


def recovery_causes(events_json: Path) -> Counter:
    """Recovery events of a run's events.json by cause (their text without the time, vessel names
    and numbers)."""
    out: Counter = Counter()
    for e in json.loads(events_json.read_text(encoding="utf-8")):
        text = e.get("event", "")
        if text.startswith("recovery:"):
            text = re.sub(r" at t=[0-9.]+s", "", text)
            out[re.sub(r"\[[^\]]*\]|\bV\d+\b|[0-9.]+", "#", text)] += 1
        elif "fails the validator" in text:
            out["real-time schedule fails the validator"] += 1
    return out


def _least(m: dict) -> str:
    least = m.get("least_separation")
    return "–" if not least else f"{least['distance_m']:.1f} m ({'–'.join(least['vessels'])}, t = {least['t_s']:.0f} s)"


def _s(delay) -> str:
    return "not delivered" if delay is None else f"{delay:.1f}"


if __name__ == "__main__":
    main()

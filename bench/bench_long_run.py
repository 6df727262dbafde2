"""Long runs hold up (issue 14, item 5): peak memory, step time early against late, file sizes.

Runs ``waterborne run`` (in this process, so that ``ru_maxrss`` is the job's) on a long scenario
and prints, per loop: rows, the table's size in memory and on disk (results.parquet or
results.csv), the median wall time of a whole step (controller, plant, logging, streaming) in
the first and the last tenth of the run and their ratio; then the process's peak RSS, the size
of report.html and of its replay.

Usage: python bench/bench_long_run.py SCENARIO [--controller los] [--format auto|csv|parquet]
                                      [--out DIR] [--no-append]
       python bench/bench_long_run.py SCENARIO --synthetic HOURS   (the harness alone: a controller
              that costs nothing and logs 20 columns, the scenario's fleet, HOURS simulated; runs on
              an older checkout too, for the before figure: PYTHONPATH=that/src)
A port day to run it on: ``waterborne make-port scenarios/ch7_itt.toml --vessels 12 --requests 80
--horizon 21600 --seed 1 --time-limit 60 --max-delay 100000 --out /tmp/long/p.toml``.
"""

from __future__ import annotations

import argparse
import json
import math
import resource
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).parent))
from _common import append_benchmarks  # noqa: E402

import numpy as np  # noqa: E402



def _mb(n_bytes: float | None) -> str:
    return "–" if n_bytes is None else f"{n_bytes / 2**20:.1f}"


#: the columns an ITT closed loop logs beside the plant's (the synthetic run logs as many)
ITT_LIKE_COLUMNS = 20


class LoggingStub:
    """A controller that costs nothing and logs like the ITT executor: a constant surge force and
    ``ITT_LIKE_COLUMNS`` float columns per vessel per step (the harness and its table are what is timed)."""

    name = "logging-stub"

    def reset(self, scenario, ids):
        self.ids = list(ids)
        self.stamps: list[float] = []  # wall clock at each step: their differences are whole steps

    def step(self, t, states):
        from waterborne.control.base import ControlOutput

        self.stamps.append(time.perf_counter())

        log = {vid: {f"col_{j}": t + j for j in range(ITT_LIKE_COLUMNS)} for vid in self.ids}
        return ControlOutput(tau={vid: np.array([2.0e5, 0.0, 0.0]) for vid in self.ids}, log=log)


def synthetic(a) -> list[str]:
    """``--synthetic HOURS``: the harness alone over a long run of the scenario's fleet (LoggingStub),
    the table streamed to Parquet where this version can (on an older checkout: lists, no file)."""
    from waterborne.scenario import load_scenario
    from waterborne.sim.harness import simulate

    scn = load_scenario(a.scenario)
    folder = Path(tempfile.mkdtemp(prefix="bench_long_syn_"))
    try:
        from waterborne.sim.results import ParquetSink

        kw = {"sink": ParquetSink(folder, label="synthetic")}
    except ImportError:
        kw = {}
    t0 = time.perf_counter()
    stub = LoggingStub()
    res = simulate(scn, stub, duration_s=a.synthetic * 3600.0, **kw)
    wall = time.perf_counter() - t0
    rss_mb = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0
    steps = np.diff(np.asarray(stub.stamps)) * 1e3  # the same clock on any checkout
    parts = np.array_split(steps, 10) if steps.size >= 10 else []
    first, last = (float(np.median(parts[0])), float(np.median(parts[-1]))) if len(parts) else (math.nan, math.nan)
    rows = len(res.columns["t_s"])
    file = folder / "results.parquet"
    size = file.stat().st_size if file.exists() else None
    kind = type(res.columns).__name__
    return [f"Synthetic run: {len(scn.vessels)} vessels of {Path(a.scenario).name}, {a.synthetic:g} h simulated "
            f"({res.steps:,} steps, {rows:,} rows x {len(res.columns)} columns), controller LoggingStub "
            f"({ITT_LIKE_COLUMNS} logged columns); table: {kind}; wall {wall:.0f} s.", "",
            "| peak RSS MB | results.parquet MB | step wall ms, first tenth (median) | last tenth | last / first |",
            "| --- | --- | --- | --- | --- |",
            f"| {rss_mb:.0f} | {_mb(size)} | {first:.3f} | {last:.3f} | {last / first:.2f} |"]


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("scenario")
    ap.add_argument("--controller", default="los", help="leg follower (default los: the cheapest, so the run is long in steps)")
    ap.add_argument("--format", default="auto", choices=("auto", "csv", "parquet"))
    ap.add_argument("--out", default=None, help="output folder (default: a temporary one)")
    ap.add_argument("--synthetic", type=float, default=None, metavar="HOURS",
                    help="the harness alone for HOURS simulated on the scenario's fleet (no job, no schedule)")
    ap.add_argument("--label", default="", help="a note for the BENCHMARKS.md section (e.g. the checkout)")
    ap.add_argument("--no-append", action="store_true")
    a = ap.parse_args()
    if a.synthetic is not None:
        lines = synthetic(a)
        print("\n".join(lines))
        if not a.no_append:
            cmd = f"python bench/bench_long_run.py {a.scenario} --synthetic {a.synthetic:g}"
            append_benchmarks(f"Long runs, the harness alone{(' (' + a.label + ')') if a.label else ''} (issue 14, item 5)",
                              cmd, lines)
        return
    out = Path(a.out) if a.out else Path(tempfile.mkdtemp(prefix="bench_long_")) / "run"
    from waterborne.jobs.run import run_main

    t0 = time.perf_counter()
    done = run_main(a.scenario, out, controller=a.controller, overwrite=True, table_format=a.format, log=lambda s: None)
    wall = time.perf_counter() - t0
    rss_mb = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0
    m = done.metrics
    res = m["resources"]
    report = (out / "report.html").read_text(encoding="utf-8")
    replay = report.split("const REPLAY_DATA = ", 1)[1].split("</script>", 1)[0] if "REPLAY_DATA" in report else ""
    stride = json.JSONDecoder().raw_decode(replay)[0].get("stride", 1) if replay else None
    lines = [f"Scenario {m['scenario']}: {len(m['vessels'])} vessels, {len(m['requests'])} requests, "
             f"{m['steps']} closed-loop steps ({m['steps'] * m['sampling_time_s'] / 3600:.1f} h simulated); "
             f"leg follower {a.controller}; --format {a.format}; job wall {wall:.0f} s.", "",
             "| loop | rows | columns | table in memory MB | file | file MB | step wall ms, first tenth (median) | last tenth | last / first |",
             "| --- | --- | --- | --- | --- | --- | --- | --- | --- |"]
    for name, t in res["tables"].items():
        tenths = t.get("step_wall_ms_by_tenth") or [float("nan")] * 10
        lines.append(f"| {name} | {t['rows']:,} | {t['columns']} | {t['memory_mb']:.1f} | {t['file']} | {t['file_mb']:.1f} | "
                     f"{tenths[0]:.2f} | {tenths[-1]:.2f} | {tenths[-1] / tenths[0]:.2f} |")
    lines += ["", f"Peak RSS of the job (ru_maxrss): **{rss_mb:.0f} MB**; report.html {_mb(len(report.encode()))} MB, "
              f"its replay {_mb(len(replay.encode()))} MB (every {stride} steps)."]
    print("\n".join(lines))
    if not a.no_append:
        cmd = f"python bench/bench_long_run.py {a.scenario} --controller {a.controller} --format {a.format}"
        append_benchmarks("Long runs: peak memory, step time early vs late, file sizes (issue 14, item 5)", cmd, lines)


if __name__ == "__main__":
    main()

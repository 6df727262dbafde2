"""Sweep throughput (issue 16): variants per minute on the local engine (1 and 2 workers) and on Ray
(2 workers), Ray's start-up and per-task overhead, and the memory of each engine's process tree.

    python bench/bench_sweep.py [--variants 8] [--repeats 3] [--scenario scenarios/ch4_route.toml]

The workload is ``waterborne sweep SCENARIO --job simulate --controller los --set
environment.current_speed_mps=0:0.35:N --summary-only`` (the ch. 4 route: a few seconds a variant,
so the engines' overheads show). Each repeat runs the four configurations one after the other
(interleaved, so a noisy neighbour hits them alike); the table gives medians over repeats. ``ray``
includes starting and stopping the local Ray, as the command does; ``ray-warm`` runs on a Ray
started before the clock (a running cluster); the start-up alone is
measured separately, as is the round trip of an empty task (one at a time, so it is latency, not
throughput) with and without a scenario text as its argument. Memory: the peak of the summed RSS
of this process and all its descendants (pool workers; Ray's GCS, raylet and workers), sampled
every 0.2 s from /proc. Prints a markdown table (``--append`` adds it to BENCHMARKS.md).
"""

from __future__ import annotations

import argparse
import statistics
import sys
import tempfile
import threading
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _common import ROOT, append_benchmarks  # noqa: E402

from waterborne.jobs.sweep import parse_axis, run_sweep  # noqa: E402


def _rss_kb(pid: int) -> int:
    try:
        with open(f"/proc/{pid}/status") as fh:
            for line in fh:
                if line.startswith("VmRSS:"):
                    return int(line.split()[1])
    except OSError:
        pass
    return 0


def _descendants(pid: int) -> list[int]:
    out, todo = [], [pid]
    while todo:
        p = todo.pop()
        out.append(p)
        try:
            for task in Path(f"/proc/{p}/task").iterdir():
                todo += [int(c) for c in (task / "children").read_text().split()]
        except OSError:
            pass
    return out


class PeakMemory:
    """The peak summed RSS (MiB) of this process tree while the block runs."""

    def __enter__(self):
        import os

        self.peak, self._stop = 0, threading.Event()
        pid = os.getpid()

        def sample():
            while not self._stop.is_set():
                self.peak = max(self.peak, sum(_rss_kb(p) for p in set(_descendants(pid))))
                self._stop.wait(0.2)

        self._t = threading.Thread(target=sample, daemon=True)
        self._t.start()
        return self

    def __exit__(self, *exc):
        self._stop.set()
        self._t.join()
        self.mib = self.peak / 1024.0
        return False


def one_sweep(scenario: Path, n: int, engine: str, jobs: int) -> tuple[float, float, list[dict]]:
    """(wall s, peak MiB, rows) of one sweep of n variants. ``ray-warm``: Ray started before the clock
    (and stopped after it), i.e. the throughput on a running cluster without the start-up."""
    axis = parse_axis(f"environment.current_speed_mps=0:0.35:{n}")
    warm = engine == "ray-warm"
    if warm:
        import ray

        ray.init(num_cpus=jobs, include_dashboard=False, log_to_driver=False, _system_config={"worker_niceness": 0})
    try:
        with tempfile.TemporaryDirectory(prefix="bench_sweep_") as tmp, PeakMemory() as mem:
            t0 = time.perf_counter()
            rows = run_sweep(scenario, [axis], tmp, job="simulate", controller="los", jobs=jobs, summary_only=True,
                             engine="ray" if warm else engine)
            wall = time.perf_counter() - t0
    finally:
        if warm:
            ray.shutdown()
    return wall, mem.mib, rows


def cli_sweep(args_set: list[str], scenario: Path, job: str, engine: str, jobs: int) -> tuple[float, float, list[dict]]:
    """(wall s, peak MiB, rows) of ``waterborne sweep`` run as a user runs it: a fresh process (its
    imports, its pool or its own local Ray started and stopped), ``--summary-only``."""
    import csv
    import subprocess

    with tempfile.TemporaryDirectory(prefix="bench_sweep_cli_") as tmp, PeakMemory() as mem:
        out = Path(tmp) / "out"
        cmd = [sys.executable, "-m", "waterborne.cli", "sweep", str(scenario), "--job", job, "--engine", engine,
               "--jobs", str(jobs), "--summary-only", "--out", str(out)]
        for a in args_set:
            cmd += ["--set", a]
        t0 = time.perf_counter()
        subprocess.run(cmd, check=True, capture_output=True, text=True)
        wall = time.perf_counter() - t0
        with open(out / "sweep.csv", newline="") as fh:
            rows = list(csv.DictReader(fh))
    return wall, mem.mib, rows


def ray_overheads(scenario: Path, tasks: int) -> dict:
    """Ray start + stop (s), and the round trip of an empty task with and without the scenario text (ms)."""
    import ray

    t0 = time.perf_counter()
    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False)
    start = time.perf_counter() - t0
    text = scenario.read_text()

    @ray.remote(num_cpus=1)
    def echo(x):
        return len(x) if isinstance(x, str) else x

    ray.get([echo.remote(0) for _ in range(4)])  # workers up
    t0 = time.perf_counter()
    for k in range(tasks):
        ray.get(echo.remote(k))
    empty = (time.perf_counter() - t0) / tasks
    t0 = time.perf_counter()
    for _ in range(tasks):
        ray.get(echo.remote(text))
    with_text = (time.perf_counter() - t0) / tasks
    t0 = time.perf_counter()
    ray.shutdown()
    stop = time.perf_counter() - t0
    return {"start_s": start, "stop_s": stop, "empty_ms": 1e3 * empty, "text_ms": 1e3 * with_text,
            "text_kib": len(text.encode()) / 1024}


def pool_overhead(tasks: int) -> float:
    """Round trip (ms) of an empty task through a 2-process pool, one at a time (the local engine's cost)."""
    from concurrent.futures import ProcessPoolExecutor

    with ProcessPoolExecutor(2) as pool:
        list(pool.map(abs, range(4)))
        t0 = time.perf_counter()
        for k in range(tasks):
            pool.submit(abs, k).result()
        return 1e3 * (time.perf_counter() - t0) / tasks


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenario", default=str(ROOT / "scenarios" / "ch4_route.toml"))
    ap.add_argument("--variants", type=int, default=8)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--tasks", type=int, default=200, help="empty tasks for the overhead figures")
    ap.add_argument("--append", action="store_true", help="append the table to BENCHMARKS.md")
    ap.add_argument("--cli", action="store_true",
                    help="each configuration as a fresh `waterborne sweep` process (imports and Ray start-up "
                         "included, as a user runs it); the workload is --job/--set on --scenario")
    ap.add_argument("--job", default="run", help="with --cli: the sweep's --job (default run)")
    ap.add_argument("--set", dest="sets", action="append", default=None,
                    help="with --cli: the sweep's --set (default meta.seed=1:VARIANTS)")
    args = ap.parse_args()
    scenario = Path(args.scenario)
    if args.cli:
        configs = [("local", 1), ("local", 2), ("ray", 2)]
        sets = args.sets or [f"meta.seed=1:{args.variants}"]
    else:
        configs = [("local", 1), ("local", 2), ("ray", 2), ("ray-warm", 2)]
    walls: dict = {c: [] for c in configs}
    mems: dict = {c: [] for c in configs}
    answers = {}
    for rep in range(args.repeats):
        for c in configs:
            if args.cli:
                wall, mib, rows = cli_sweep(sets, scenario, args.job, *c)
            else:
                wall, mib, rows = one_sweep(scenario, args.variants, *c)
            walls[c].append(wall)
            mems[c].append(mib)
            answers.setdefault(c, [{k: v for k, v in r.items() if k not in ("wall_s", "step_median_ms",
                                                                              "real_time_factor")} for r in rows])
            print(f"repeat {rep + 1}: {c[0]} x{c[1]}: {wall:.1f} s, {60 * args.variants / wall:.1f} variants/min, "
                  f"peak {mib:.0f} MiB", flush=True)
    same = all(a == answers[configs[0]] for a in answers.values())
    base = statistics.median(walls[("local", 2)])
    name = scenario.relative_to(ROOT) if scenario.is_relative_to(ROOT) else scenario
    what = (f"`waterborne sweep {name} --job {args.job} {' '.join('--set ' + x for x in sets)} --summary-only`, "
            "each configuration a fresh process" if args.cli else f"`{name}` (LOS, current 0-0.35 m/s), in-process")
    lines = [f"{args.variants} variants of {what}, {args.repeats} repeats interleaved; medians (min-max). "
             f"Rows identical across the configurations (timings aside): {same}.", "",
             "| engine | workers | wall s | variants/min | vs local x2 | peak RSS of the process tree MiB |",
             "| --- | --- | --- | --- | --- | --- |"]
    for c in configs:
        w = walls[c]
        med = statistics.median(w)
        lines.append(f"| {c[0]} | {c[1]} | {med:.1f} ({min(w):.1f}-{max(w):.1f}) | {60 * args.variants / med:.1f} | "
                     f"{med / base:.2f} | {statistics.median(mems[c]):.0f} |")
    print("\n".join(lines), flush=True)
    if args.cli:
        if args.append:
            append_benchmarks("Sweeps: local engine and Ray (issue 16)", "python bench/bench_sweep.py --cli "
                              f"--scenario {name} --variants {args.variants} --repeats {args.repeats}", lines)
        return 0
    over = ray_overheads(scenario, args.tasks)
    pool_ms = pool_overhead(args.tasks)
    lines += ["", f"Ray start-up (ray.init, 2 CPUs, no dashboard) {over['start_s']:.1f} s, shutdown {over['stop_s']:.1f} s; "
              f"round trip of an empty Ray task {over['empty_ms']:.2f} ms, with the scenario text as its argument "
              f"({over['text_kib']:.1f} KiB) {over['text_ms']:.2f} ms; an empty task through the local 2-process pool "
              f"{pool_ms:.2f} ms ({args.tasks} tasks one at a time)."]
    print("\n".join(lines))
    if args.append:
        append_benchmarks("Sweeps: local engine and Ray (issue 16)",
                          f"python bench/bench_sweep.py --variants {args.variants} --repeats {args.repeats}", lines)
    return 0


if __name__ == "__main__":
    sys.exit(main())

"""The main job with its loops one after the other against the loops in worker processes at once.

Runs :func:`waterborne.jobs.run.run_job` on one scenario with ``jobs=1`` and ``jobs=N``, alternating
(1, N, 1, N, ...) so that both meet the same machine load, ``--repeats`` times each, and prints the
median job wall time of each, their ratio, and whether the two gave the same figures (every entry
of metrics.json but the timings).

Usage: python bench/bench_run_jobs.py [--scenario PATH] [--jobs N] [--repeats 3] [--controller NAME] [--append]
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).parent))
from _common import append_benchmarks  # noqa: E402

from waterborne.jobs import run_job  # noqa: E402
from waterborne.jobs.run import wall_clock_free  # noqa: E402
from waterborne.scenario import default_scenario_path, load_scenario  # noqa: E402


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--scenario", default=None, help="scenario file (default: the embedded ch7_itt)")
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--controller", default="dppf-ata-fast")
    ap.add_argument("--append", action="store_true")
    a = ap.parse_args()
    scn = load_scenario(a.scenario or default_scenario_path())
    walls: dict[int, list[float]] = {1: [], a.jobs: []}
    figures: dict[int, object] = {}
    for _ in range(a.repeats):
        for jobs in (1, a.jobs):
            with tempfile.TemporaryDirectory() as d:
                t0 = time.perf_counter()
                m = run_job(scn, d, progress=False, controller=a.controller, log=lambda s: None, jobs=jobs)
                walls[jobs].append(time.perf_counter() - t0)
                figures.setdefault(jobs, wall_clock_free(m))
            print(f"jobs={jobs}: {walls[jobs][-1]:.1f} s", flush=True)
    med = {j: float(np.median(w)) for j, w in walls.items()}
    same = figures[1] == figures[a.jobs]
    loops = 3 if "baseline" in figures[1] else 2
    lines = [f"`{scn.name}`, {loops} loops, leg follower {a.controller}, {a.repeats} repeats each, alternating:", "",
             "| loops | job wall s (median) | runs |", "| --- | --- | --- |",
             f"| one after the other (`--jobs 1`) | {med[1]:.1f} | {', '.join(f'{w:.1f}' for w in walls[1])} |",
             f"| in {a.jobs} worker processes (`--jobs {a.jobs}`) | {med[a.jobs]:.1f} | {', '.join(f'{w:.1f}' for w in walls[a.jobs])} |",
             "", f"Ratio {med[1] / med[a.jobs]:.2f}x; the figures of metrics.json (all but timings) "
             + ("identical." if same else "DIFFER.")]
    print("\n".join(lines))
    if a.append:
        cmd = "python bench/bench_run_jobs.py " + " ".join(sys.argv[1:]).replace(" --append", "").replace("--append", "")
        append_benchmarks("The main job's loops in worker processes (`--jobs`)", cmd.strip(), lines)


if __name__ == "__main__":
    main()

"""Vessel-layer speed: one plant step, one full-horizon seed simulation + linearisation.

Goal (issue 2): seed + linearisation for Np = 20 in <= 2 ms (median of 1000).
Usage: python bench/bench_vessel.py [--repeats 1000] [--no-append]
"""

from __future__ import annotations

import argparse
import math
import sys
import time

import numpy as np

sys.path.insert(0, str(__import__("pathlib").Path(__file__).parent))
from _common import append_benchmarks, stats_ms  # noqa: E402

from waterborne.vessel import CSII_SCALE, CYBERSHIP_II, Environment, Integrator, Linearizer, shift_inputs  # noqa: E402


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--repeats", type=int, default=1000)
    ap.add_argument("--no-append", action="store_true")
    a = ap.parse_args()
    p = CYBERSHIP_II.to_full_scale(CSII_SCALE)
    env = Environment(0.2, 1.0)
    ts = CSII_SCALE.to_full(1.0, "time")
    plant = Integrator(p, env, ts)
    from waterborne.vessel.linearize import _build_seed_function

    lin = Linearizer(p, env, ts, 20)
    lin._fn = _build_seed_function(p, ts, lin.substeps, 20)  # interpreted baseline (WATERBORNE_COMPILE=0)
    rng = np.random.default_rng(0)
    x = np.array([10.0, 20.0, 0.3, 1.5, 0.1, 0.005])
    u = rng.uniform(-1, 1, (20, 3)) * np.array([6.86e5, 6.86e5, 3.6e7])
    for _ in range(20):
        plant.step(x, u[0]); lin.seed(x, u)
    from waterborne.vessel.linearize import compile_function

    lin_c = Linearizer(p, env, ts, 20)
    lin_c._fn = compile_function(_build_seed_function(p, ts, lin_c.substeps, 20))  # the default
    lin_c.seed(x, u)
    t_step, t_seed, t_shift_seed, t_comp = [], [], [], []
    for _ in range(a.repeats):  # interleaved, so both variants see the same machine load
        t0 = time.perf_counter(); plant.step(x, u[0]); t_step.append(time.perf_counter() - t0)
        t0 = time.perf_counter(); lin.seed(x, u); t_seed.append(time.perf_counter() - t0)
        t0 = time.perf_counter(); lin.seed(x, shift_inputs(u)); t_shift_seed.append(time.perf_counter() - t0)
        t0 = time.perf_counter(); lin_c.seed(x, shift_inputs(u)); t_comp.append(time.perf_counter() - t0)
    rows = [
        ("plant step (RK4, %d sub-steps)" % plant.substeps, stats_ms(t_step)),
        ("seed sim + Jacobians, Np=20 (%d sub-steps), interpreted" % lin.substeps, stats_ms(t_seed)),
        ("shift + seed sim + Jacobians, Np=20, interpreted", stats_ms(t_shift_seed)),
        ("shift + seed sim + Jacobians, Np=20, compiled (default)", stats_ms(t_comp)),
    ]
    lines = ["| what | median ms | p99 ms | n |", "| --- | --- | --- | --- |"]
    for name, s in rows:
        lines.append(f"| {name} | {s['median']:.3f} | {s['p99']:.3f} | {s['n']} |")
    ratio = np.median(t_shift_seed) / np.median(t_comp)
    lines.append(f"\nGoal: seed + linearisation <= 2 ms median. Ts = {ts:.3f} s full scale. "
                 f"Compiled / interpreted speed-up {ratio:.1f}x (same run, interleaved). "
                 "Other sessions were using the 2 cores while this ran.")
    print("\n".join(lines))
    if not a.no_append:
        append_benchmarks("Vessel model: plant step and horizon linearisation", f"python bench/bench_vessel.py --repeats {a.repeats}", lines)


if __name__ == "__main__":
    main()

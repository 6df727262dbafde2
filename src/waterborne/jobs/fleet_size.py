"""Fleet sizing, ``waterborne fleet-size``: how many vessels a port day's demand needs (thesis 8.2.2).

    waterborne fleet-size SCENARIO --vessels A:B [--seeds 1:K] [--requests R] [--horizon H]
                          [--target 0.05] [--confidence 0.9] [--engine local|ray] [--jobs N]

A sweep underneath (:func:`waterborne.jobs.sweep.run_plan`, either engine, ``--resume``):
for each fleet size V in A..B and each seed s, the port generator
(:func:`~waterborne.scenario.generate.generate_port_scenario`, as ``make-port``) writes the
scenario text with the SCENARIO's berths, lanes and settings, V vessels and R requests over H
seconds drawn from seed s, and ``meta.seed = s`` (so a scenario with a stochastic force also
draws its disturbance from s). The generator places vessel k at berth k mod B whatever V is and
draws the requests after the fleet, so one seed gives the *same* demand to every fleet size
(common random numbers: differences between sizes are the fleet's, not the draw's). With a
generated port file (``scenarios/ch7_busy_port.toml`` is make-port's seed-11 output) seed 11 and
its fleet size reproduce the file's fleet and requests exactly.

Each variant is the main job (schedule, closed and open loop); its row holds the figures of
:func:`waterborne.jobs.sweep._summary_fleet`. Per fleet size, over the seeds: mean, standard
deviation, min and max of each figure, and the one-sided upper confidence bound of the mean
non-performance, ``mean + t(confidence, K-1) s / sqrt(K)`` (Student t over the K days, which
assumes the days' rates are roughly normal: with a few seeds a coarse bound, and it says so).
The recommended fleet is the smallest size whose bound is at most the target (with K = 1 the
bound is the one day's rate). Writes ``fleet_size.csv`` (one row per size), ``fleet_size.json``
and ``fleet_size.png`` (:mod:`waterborne.report.fleet_size`) beside the sweep's ``sweep.csv``.
"""

from __future__ import annotations

import csv
import io
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Callable

from waterborne import interrupt
from waterborne.control.registry import check_controller
from waterborne.errors import WaterborneError
from waterborne.io import atomic_write_text, write_json
from waterborne.jobs.engines import VariantTask, make_engine
from waterborne.jobs.sweep import (SweepProgress, check_workers, finish_folder, prepare_folder,
                                   read_scenario_text, run_plan, scenario_digest, table_columns)

#: the figures summarised per fleet size (columns of the sweep's rows)
FIGURES = ("non_performance_rate", "teu_per_hour", "energy_per_teu_MJ", "utilisation", "open_loop_non_performance_rate",
           "min_pairwise_distance_m", "constraint_violations")


def parse_range(text: str, option: str, lowest: int) -> tuple[int, int]:
    """``A:B`` (or one integer ``A``) with ``lowest <= A <= B`` -> (A, B), else a WaterborneError naming ``option``."""
    lo, sep, hi = str(text).strip().partition(":")
    try:
        a, b = int(lo), int(hi if sep else lo)
    except ValueError:
        a = b = None
    if a is None or a < lowest or b < a:
        raise WaterborneError(f"{option} {text!r}: expected A:B with integers {lowest} <= A <= B (e.g. 3:7)")
    return a, b


def upper_bound(values: list[float], confidence: float) -> float | None:
    """One-sided upper confidence bound of the mean: ``mean + t(confidence, K-1) s / sqrt(K)`` (K = 1: the value)."""
    if not values:
        return None
    k = len(values)
    mean = sum(values) / k
    if k == 1:
        return mean
    from scipy.stats import t

    s = math.sqrt(sum((v - mean) ** 2 for v in values) / (k - 1))
    return mean + float(t.ppf(confidence, k - 1)) * s / math.sqrt(k)


def summarise(rows: list[dict], target: float, confidence: float) -> list[dict]:
    """Per fleet size: each of :data:`FIGURES` as mean / std / min / max over the seeds that ran,
    the days that met the target, and the upper bound of the mean non-performance."""
    sizes = sorted({int(r["fleet_vessels"]) for r in rows})
    out = []
    for v in sizes:
        rs = [r for r in rows if int(r["fleet_vessels"]) == v]
        ok = [r for r in rs if not r.get("error")]
        entry: dict = {"vessels": v, "seeds": len(rs), "seeds_ran": len(ok)}
        for f in FIGURES:
            vals = [float(r[f]) for r in ok if isinstance(r.get(f), (int, float)) and not isinstance(r.get(f), bool)]
            mean = sum(vals) / len(vals) if vals else None
            std = math.sqrt(sum((x - mean) ** 2 for x in vals) / (len(vals) - 1)) if len(vals) > 1 else (0.0 if vals else None)
            entry.update({f"{f}_mean": mean, f"{f}_std": std, f"{f}_min": min(vals) if vals else None,
                          f"{f}_max": max(vals) if vals else None})
        npr = [float(r["non_performance_rate"]) for r in ok if r.get("non_performance_rate") is not None]
        entry["days_meeting_target"] = sum(1 for x in npr if x <= target + 1e-12)
        # a size where some day failed to run cannot be recommended on the days that did
        entry["npr_upper_bound"] = upper_bound(npr, confidence) if len(ok) == len(rs) else None
        out.append(entry)
    return out


def recommend(summary: list[dict], target: float) -> int | None:
    """The smallest fleet size whose bound on the mean non-performance is at most ``target``."""
    for e in summary:
        if e["npr_upper_bound"] is not None and e["npr_upper_bound"] <= target + 1e-12:
            return int(e["vessels"])
    return None


@dataclass
class FleetSizeOutcome:
    """The study: every variant's row, the per-size summary, the recommended size (None: none met the target)."""

    rows: list[dict]
    summary: list[dict]
    recommended: int | None
    target: float
    confidence: float
    seeds: tuple[int, int]
    out: Path

    @property
    def failed(self) -> int:
        """Variants that ended in an error."""
        return sum(1 for r in self.rows if r.get("error"))

    def table_lines(self) -> list[str]:
        """One line per fleet size: mean ± std over the seeds of the four planning figures."""
        def f(e, k, scale=1.0, fmt=".2f"):
            m, s = e[f"{k}_mean"], e[f"{k}_std"]
            return "-" if m is None else f"{m * scale:{fmt}} ± {s * scale:{fmt}}"

        lines = ["vessels | non-performance % | TEU/h | MJ/TEU | utilisation % | bound %"]
        for e in self.summary:
            b = e["npr_upper_bound"]
            lines.append(f"{e['vessels']:7d} | {f(e, 'non_performance_rate', 100, '.1f')} | {f(e, 'teu_per_hour', 1, '.1f')} | "
                         f"{f(e, 'energy_per_teu_MJ', 1, '.1f')} | {f(e, 'utilisation', 100, '.0f')} | "
                         f"{'-' if b is None else f'{100 * b:.1f}'}")
        return lines

    def verdict(self) -> str:
        """The answer in one line, with the confidence it holds at."""
        k = self.seeds[1] - self.seeds[0] + 1
        how = (f"mean non-performance over {k} seeds at most {100 * self.target:g} % with {100 * self.confidence:g} % "
               "one-sided confidence (Student t)" if k > 1 else
               f"non-performance at most {100 * self.target:g} % on the one seed (no spread measured)")
        if self.recommended is None:
            return f"no fleet size in the range meets the target ({how})"
        return f"smallest fleet: {self.recommended} vessels ({how})"


def fleet_size_job(scenario_path: str | Path, vessels: str, seeds: str = "1:3", requests: int | None = None,
                   horizon_s: float | None = None, target: float = 0.05, confidence: float = 0.9,
                   controller: str | None = None, jobs: int | None = None, engine: str = "local",
                   address: str | None = None, resume: bool = False, out_dir: str | Path = "out/fleet_size",
                   overwrite: bool = False, log: Callable[[str], None] = print,
                   bar: bool | None = None) -> FleetSizeOutcome:
    """``waterborne fleet-size``: check the options, generate each (size, seed) scenario text, run, summarise, draw."""
    from waterborne.scenario import load_scenario
    from waterborne.scenario.generate import SIMULATION_TAIL_S, generate_port_scenario

    a, b = parse_range(vessels, "--vessels", 1)
    s0, s1 = parse_range(seeds, "--seeds", 0)
    if not (0.0 <= target < 1.0):
        raise WaterborneError(f"--target {target}: expected a non-performance rate in [0, 1), e.g. 0.05")
    if not (0.5 <= confidence < 1.0):
        raise WaterborneError(f"--confidence {confidence}: expected a probability in [0.5, 1), e.g. 0.9")
    ctrl = controller or "dppf-ata-fast"
    check_controller(ctrl, leg_follower=True)
    workers = check_workers(jobs, engine)
    path = Path(scenario_path)
    if not path.is_file():
        raise WaterborneError(f"{scenario_path}: no such scenario file")
    scn = load_scenario(path)
    text, _ = read_scenario_text(path)
    n_req = requests or len(scn.requests)
    if n_req < 1:
        raise WaterborneError(f"{path}: the scenario has no requests; give --requests R")
    horizon = horizon_s or float(scn.duration_s) - SIMULATION_TAIL_S
    if horizon <= 0:
        raise WaterborneError(f"{path}: duration {scn.duration_s:g} s leaves no horizon after the generator's "
                              f"{SIMULATION_TAIL_S:g} s tail; give --horizon H")
    tasks = []
    for v in range(a, b + 1):
        for s in range(s0, s1 + 1):
            body = generate_port_scenario(path, v, n_req, horizon, s, name=f"{scn.name}_{v}v_seed{s}")
            tasks.append(VariantTask(index=len(tasks), text=body, source=f"{path} ({v} vessels, seed {s})", job="run",
                                     controller=ctrl, labels={"fleet_vessels": v, "seed": s}, summary="fleet"))
    eng = make_engine(engine, workers if engine == "ray" else max(1, min(workers or 1, len(tasks))), address)
    target_dir = prepare_folder(out_dir, "fleet-size", path, overwrite, resume)
    plan = {"scenario": str(path), "scenario_sha256": scenario_digest(text), "job": "run", "controller": ctrl,
            "vessels": [a, b], "seeds": [s0, s1], "requests": n_req, "horizon_s": horizon,
            "variants_sha256": scenario_digest("".join(t.text for t in tasks))}
    log(f"fleet-size: {b - a + 1} fleet sizes x {s1 - s0 + 1} seeds = {len(tasks)} runs of {path} "
        f"({n_req} requests over {horizon:g} s; {eng.name}, {eng.workers or 'cluster'} workers)" + (", resuming" if resume else ""))
    prog = SweepProgress(log, lambda r: f"{r['fleet_vessels']} vessels, seed {r['seed']}", bar)
    try:
        rows = run_plan(tasks, target_dir, table_columns("run", "fleet", ["fleet_vessels", "seed"]), plan, eng,
                        resume=resume, progress=prog)
    finally:
        prog.close()
    summary = summarise(rows, target, confidence)
    best = recommend(summary, target)
    done = FleetSizeOutcome(rows, summary, best, target, confidence, (s0, s1), Path(out_dir))
    _write(target_dir, done, plan)
    finish_folder(target_dir, "fleet-size", path)
    interrupt.set_note(f"output in {out_dir} is complete")
    return done


def _write(out: Path, done: FleetSizeOutcome, plan: dict) -> None:
    """fleet_size.csv (one row per size), fleet_size.json (summary, verdict, plan) and fleet_size.png."""
    from waterborne.report.fleet_size import plot_fleet_size

    cols = list(done.summary[0]) if done.summary else []
    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=cols, lineterminator="\n")
    w.writeheader()
    for e in done.summary:
        w.writerow({c: "" if e[c] is None else e[c] for c in cols})
    atomic_write_text(out / "fleet_size.csv", buf.getvalue())
    write_json(out / "fleet_size.json", {"plan": plan, "target": done.target, "confidence": done.confidence,
                                         "recommended_vessels": done.recommended, "verdict": done.verdict(),
                                         "sizes": done.summary})
    plot_fleet_size(done.summary, out / "fleet_size.png", done.target, done.recommended,
                    title=f"{Path(plan['scenario']).stem}: {plan['requests']} requests, seeds "
                          f"{done.seeds[0]}-{done.seeds[1]}", rows=done.rows)


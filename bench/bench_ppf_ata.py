"""PPF-ATA speed: one full control step (higher level + linearisation + MPC) and whole experiments.

Goals (issue 3): median step ≤ 10 ms, p99 ≤ 100 ms, a whole experiment < 1 min. Also the
same MPC step built through a general modelling layer (CVXPY, same OSQP solver) on the
problems recorded from the run, against the hand-built matrices of ppf_ata_qp.

Usage: python bench/bench_ppf_ata.py [--scenarios ch4_exp1 ch4_exp2 ch4_route] [--cvxpy-steps 60] [--no-append]
       [--repeats R] [--baseline-src DIR]

``--repeats`` runs every closed loop R times and reports medians (wall, CPU, step median, step
p99). ``--baseline-src DIR`` (a ``src`` folder of an earlier commit, e.g. made by
``git archive <rev> src | tar -x -C /tmp/base``) times the same closed loops with that code in a
subprocess and prints both side by side with the ratio baseline / current.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).parent))
from _common import ROOT, append_benchmarks, stats_ms  # noqa: E402

from waterborne.control.vessel.ppf_ata import make_controller  # noqa: E402
from waterborne.control.vessel.ppf_ata_qp import build_local_qp  # noqa: E402
from waterborne.scenario import load_scenario  # noqa: E402
from waterborne.sim.harness import simulate  # noqa: E402
from waterborne.sim.metrics import run_metrics  # noqa: E402


def run_experiment(name: str, record: list | None = None):
    """Closed loop of one scenario; ``record`` collects (vessel controller, step problem) pairs."""
    scn = load_scenario(ROOT / "scenarios" / f"{name}.toml")
    ctrl = make_controller(scn)
    if record is not None:
        reset = ctrl.reset

        def reset_and_record(scenario, ids):
            reset(scenario, ids)
            for ves in ctrl.vessels.values():
                inner = ves.step_problem

                def step_problem(x, s_ref, u_seed, _inner=inner, _ves=ves):
                    prob, seed = _inner(x, s_ref, u_seed)
                    record.append((_ves, prob))
                    return prob, seed

                ves.step_problem = step_problem

        ctrl.reset = reset_and_record
    t0 = time.perf_counter()
    res = simulate(scn, ctrl)
    return scn, res, time.perf_counter() - t0


def time_loops(names: list[str], repeats: int) -> dict:
    """{scenario: {wall_s, cpu_s, step_median_ms, step_p99_ms, step_max_ms, steps}} as medians over repeats."""
    out = {}
    for name in names:
        runs = []
        for _ in range(repeats):
            c0 = time.process_time()
            scn, res, wall = run_experiment(name)
            cpu = time.process_time() - c0
            st = np.asarray(res.step_times_ms)
            rows = res.vessel(scn.vessels[0].id)
            sc = np.asarray(rows["solve_cpu_ms"]) if "solve_cpu_ms" in rows else np.full(1, np.nan)
            runs.append((wall, cpu, float(np.median(st)), float(np.percentile(st, 99)), float(st.max()), res.steps,
                         float(np.median(sc)), float(np.percentile(sc, 99)), float(np.max(sc))))
        a = np.median(np.array(runs), axis=0)
        keys = ("wall_s", "cpu_s", "step_median_ms", "step_p99_ms", "step_max_ms", "steps",
                "step_cpu_median_ms", "step_cpu_p99_ms", "step_cpu_max_ms")
        out[name] = dict(zip(keys, map(float, a)))
        print(name, out[name], flush=True)
    return out


def time_hand_built(problems) -> list[float]:
    """assemble + OSQP update + warm solve of the root QP, per recorded problem."""
    out = []
    for ves, prob in problems:
        m = ves.Np
        t0 = time.perf_counter()
        ves.solver.load(prob)
        ves.solver.solve(m, {})
        out.append(time.perf_counter() - t0)
    return out


def time_condensed(problems) -> list[float]:
    """assemble + condense + dual active-set solve of the root QP (what the controller runs), per problem."""
    from waterborne.control.vessel.ppf_ata_active_set import CondensedStep, single_threaded_blas

    out = []
    with single_threaded_blas():
        for ves, prob in problems:
            t0 = time.perf_counter()
            CondensedStep(ves.layout, prob).solve(ves.Np, {})
            out.append(time.perf_counter() - t0)
    return out


def time_cvxpy(problems) -> tuple[list[float], list[float], float]:
    """The same QP modelled in CVXPY each step (variables, objective, constraints) and solved with OSQP."""
    import cvxpy as cp

    out, build_only, max_rel = [], [], 0.0
    for ves, prob in problems:
        qp = build_local_qp(ves.layout, prob)
        t0 = time.perf_counter()
        z = cp.Variable(qp.P.shape[0])
        Pf = (qp.P + qp.P.T - __import__("scipy.sparse", fromlist=["diags"]).diags(qp.P.diagonal())).tocsc()
        fin_l = np.isfinite(qp.l)
        fin_u = np.isfinite(qp.u)
        cons = [qp.A[fin_l] @ z >= qp.l[fin_l], qp.A[fin_u] @ z <= qp.u[fin_u]]
        problem = cp.Problem(cp.Minimize(0.5 * cp.quad_form(z, cp.psd_wrap(Pf)) + qp.q @ z), cons)
        t1 = time.perf_counter()
        problem.solve(solver=cp.OSQP, eps_abs=ves.settings.osqp_eps, eps_rel=ves.settings.osqp_eps, warm_start=True)
        t2 = time.perf_counter()
        out.append(t2 - t0)
        build_only.append(t1 - t0)
        ours = ves.solver
        ours.load(prob)
        mine = ours.solve(ves.Np, {})
        if mine is not None and problem.value is not None:
            max_rel = max(max_rel, abs(mine[0] - (problem.value + qp.constant)) / max(1.0, abs(mine[0])))
    return out, build_only, max_rel


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--scenarios", nargs="+", default=["ch4_exp1", "ch4_exp2", "ch4_route"])
    ap.add_argument("--cvxpy-steps", type=int, default=60)
    ap.add_argument("--los", action="store_true", help="also run the LOS baseline and append the comparison table")
    ap.add_argument("--no-append", action="store_true")
    ap.add_argument("--repeats", type=int, default=1, help="closed loops per scenario for the median timing table")
    ap.add_argument("--baseline-src", default=None, help="src folder of the baseline code: timed side by side")
    ap.add_argument("--baseline-repeats", type=int, default=1, help="closed loops per scenario with the baseline code")
    ap.add_argument("--loops-json", default=None, help=argparse.SUPPRESS)  # internal: baseline subprocess
    a = ap.parse_args()
    if a.loops_json:
        Path(a.loops_json).write_text(json.dumps(time_loops(a.scenarios, a.repeats)))
        return
    compare_lines: list[str] = []
    if a.baseline_src or a.repeats > 1:
        cur = time_loops(a.scenarios, a.repeats)
        base = None
        if a.baseline_src:
            tmp = ROOT / ".bench_ppf_ata_baseline.json"
            env = dict(os.environ, PYTHONPATH=str(Path(a.baseline_src).resolve()))
            subprocess.run([sys.executable, __file__, "--scenarios", *a.scenarios, "--repeats", str(a.baseline_repeats),
                            "--loops-json", str(tmp)], env=env, check=True)
            base = json.loads(tmp.read_text())
            tmp.unlink()
        compare_lines = [f"Closed loops, medians over {a.repeats} run(s) each" + (f"; baseline = code in `{a.baseline_src}`, "
                         f"{a.baseline_repeats} run(s)" if base else "") + f"; load average at the end {os.getloadavg()[0]:.1f}:", "",
                         "| scenario | what | " + ("baseline | current | baseline / current |" if base else "current |"),
                         "| --- | --- | " + ("---: | ---: | ---: |" if base else "---: |")]
        for name in a.scenarios:
            for key, label in (("wall_s", "whole experiment wall s"), ("cpu_s", "whole experiment CPU s"),
                               ("step_median_ms", "step median ms (harness wall)"), ("step_p99_ms", "step p99 ms (harness wall)"),
                               ("step_max_ms", "step max ms (harness wall)"), ("step_cpu_median_ms", "controller step median CPU ms"),
                               ("step_cpu_p99_ms", "controller step p99 CPU ms"), ("step_cpu_max_ms", "controller step max CPU ms")):
                c = cur[name][key]
                if base:
                    b = base[name].get(key, float("nan"))
                    ratio = f"{b / c:.1f}x" if np.isfinite(b) else "-"
                    compare_lines.append(f"| {name} | {label} | {'-' if not np.isfinite(b) else f'{b:.1f}'} | {c:.1f} | {ratio} |")
                else:
                    compare_lines.append(f"| {name} | {label} | {c:.1f} |")
        compare_lines.append("")
    metrics: dict = {}
    lines = ["| scenario | steps | wall s | step median ms | step p99 ms | step max ms | median / T_s | arrival s | recoveries |",
             "| --- | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: |"]
    recorded: list = []
    for name in a.scenarios:
        rec = recorded if not recorded else None
        scn, res, wall = run_experiment(name, rec)
        s = stats_ms(np.asarray(res.step_times_ms) / 1e3)
        m = run_metrics(res)
        metrics[(name, "PPF-ATA")] = (scn, m)
        arr = next(iter(m["vessels"].values()))["arrival_time_s"]
        lines.append(f"| {name} | {res.steps} | {wall:.1f} | {s['median']:.2f} | {s['p99']:.1f} | {s['max']:.0f} | "
                     f"{s['median'] / 1e3 / scn.sampling_time_s:.1e} | {'-' if arr is None else f'{arr:.0f}'} | {res.recoveries} |")
        print(lines[-1], flush=True)
    probs = recorded[: a.cvxpy_steps]
    mine = time_hand_built(probs)
    lines += ["", "MPC root QP of the first %d steps of %s (same OSQP tolerances):" % (len(probs), a.scenarios[0]), "",
              "| build + solve | median ms | p99 ms |", "| --- | ---: | ---: |"]
    sm = stats_ms(mine)
    lines.append(f"| hand-built matrices (assemble, update values, warm OSQP solve) | {sm['median']:.2f} | {sm['p99']:.1f} |")
    sd = stats_ms(time_condensed(probs))
    lines.append(f"| hand-built, condensed + dual active set (the controller's path) | {sd['median']:.2f} | {sd['p99']:.1f} |")
    try:
        cv, cv_build, rel = time_cvxpy(probs)
        sc, sb = stats_ms(cv), stats_ms(cv_build)
        lines.append(f"| CVXPY model + OSQP (per step) | {sc['median']:.2f} | {sc['p99']:.1f} |")
        lines.append(f"| of which CVXPY modelling only | {sb['median']:.2f} | {sb['p99']:.1f} |")
        lines.append("")
        lines.append(f"CVXPY / hand-built median: {sc['median'] / sm['median']:.1f}x; largest relative cost difference {rel:.1e}.")
    except ImportError:
        lines.append("| CVXPY | not installed (`pip install waterborne[bench]`) | |")
    lines.append("")
    lines += compare_lines
    lines.append("Goals: step median <= 10 ms, p99 <= 100 ms, whole experiment < 60 s. Full-scale T_s = 8.367 s.")
    if a.los:
        from waterborne.control.vessel.los import LOSController

        for name in a.scenarios:
            scn = load_scenario(ROOT / "scenarios" / f"{name}.toml")
            metrics[(name, "LOS")] = (scn, run_metrics(simulate(scn, LOSController())))
        lines += ["", "PPF-ATA against the LOS baseline (same scenario, same plant; metrics.json figures):", "",
                  "| scenario | controller | mean cross-track m | max cross-track m | worst overshoot at switches m | "
                  "arrival s | arrival - t_r s | energy kJ (Σ½νᵀMν) | min obstacle clearance m | violations |",
                  "| --- | --- | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: |"]
        for name in a.scenarios:
            for ctl in ("PPF-ATA", "LOS"):
                scn, m = metrics[(name, ctl)]
                v = next(iter(m["vessels"].values()))
                arr, tr = v["arrival_time_s"], v["preferred_arrival_s"]
                err = "-" if arr is None or tr is None else f"{arr - tr:+.0f}"
                clr = v.get("min_obstacle_clearance_m")
                lines.append(f"| {name} | {ctl} | {v['mean_cross_track_m']:.2f} | {v['max_cross_track_m']:.1f} | "
                             f"{v['max_overshoot_m']:.2f} | {'-' if arr is None else f'{arr:.0f}'} | {err} | "
                             f"{v['energy_kJ']:.3g} | {'-' if clr is None else f'{clr:.1f}'} | {v['constraint_violations']} |")
    print("\n".join(lines))
    if not a.no_append:
        cmd = "python bench/bench_ppf_ata.py " + " ".join(sys.argv[1:])
        append_benchmarks("PPF-ATA control step and experiments (PPF-ATA engineer)", cmd.strip(), lines)


if __name__ == "__main__":
    main()

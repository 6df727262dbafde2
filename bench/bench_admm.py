"""ADMM, fast ADMM and centralized MPC at the thesis's coupled step (ch. 5.5.2, Fig. 5.7).

Runs ``scenarios/ch5_five_vessels.toml`` under fast ADMM up to t ≈ 142 s, keeps the local QPs
of the three coupled vessels V1, V2, V3 at that step, and solves that one step repeatedly:

* centralized QP (5.1)–(5.5);
* ADMM (5.6)–(5.17) and fast ADMM (5.18)–(5.19) from a cold start (λ⁰ = 0, r̂⁰ = seed, as
  the thesis's comparison) and warm-started (λ⁰ = previous step's λ, shifted, as in the loop);
* fast ADMM in the thesis's literal form (copies at the full D_s, β = 0) and relaxed (β).

Per variant: iterations, the thesis's timing (Σ_j of the slowest vessel's solve plus the
coordinator), the wall time with the thread pool and with the local solves run inline
(sequential), the process CPU time of the sequential run (what the step costs to compute
whatever else the shared machine runs), the part of the pool run spent setting the step
up (linearising (3.19), loading the QPs), the cost gap to the centralized optimum.
Medians over ``--repeats``. Writes the convergence figure (Fig. 5.7) and appends the table
to BENCHMARKS.md.

    python bench/bench_admm.py --repeats 15
"""

from __future__ import annotations

import argparse
import sys
import time
from concurrent.futures import ThreadPoolExecutor
from dataclasses import replace
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _common import ROOT, append_benchmarks  # noqa: E402

from waterborne.control.fleet.admm import Coordinator, VesselAgent, run_admm  # noqa: E402
from waterborne.control.fleet.central import CentralSolver  # noqa: E402
from waterborne.control.fleet.controller import make_controller  # noqa: E402
from waterborne.report.fleet import plot_convergence  # noqa: E402
from waterborne.scenario import load_scenario  # noqa: E402
from waterborne.sim.harness import simulate  # noqa: E402


def capture(scn_path: Path, t_s: float):
    """The coupled subgraph's local QPs at the step closest to ``t_s`` of a fast-ADMM run."""
    scn = load_scenario(scn_path)
    ctrl = make_controller(scn, "fast")
    ctrl.capture_times = [t_s]
    simulate(scn, ctrl, duration_s=t_s + scn.sampling_time_s)
    ctrl.close()
    big = max(ctrl.captured, key=lambda c: len(c["members"]))
    return scn, ctrl.problem, big


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenario", default=str(ROOT / "scenarios" / "ch5_five_vessels.toml"))
    ap.add_argument("--t", type=float, default=142.0, help="the step to study (s)")
    ap.add_argument("--repeats", type=int, default=15)
    ap.add_argument("--figure", default=str(ROOT / "docs" / "figures" / "fleet_convergence_t142.png"))
    ap.add_argument("--tight-eps", type=float, default=0.05, help="eps_abs (m) of the convergence-figure runs")
    ap.add_argument("--no-append", action="store_true")
    args = ap.parse_args(argv)

    scn, pb, cap = capture(Path(args.scenario), args.t)
    qps, edges, duals = cap["qps"], cap["edges"], cap["duals"]
    Dplan = pb.safety_distance_m + pb.safety_margin_m
    base = replace(pb.admm, parallel=True)
    central = CentralSolver(Dplan, base.pass_bias_rad)
    c_times, c_cpu, c_cost = [], [], None
    for _ in range(args.repeats):
        t_cpu = time.process_time()
        r = central.solve(qps, edges)
        c_cpu.append(time.process_time() - t_cpu)
        c_times.append(r.solve_time_s)
        c_cost = r.cost
    variants = {
        "ADMM, cold start": (False, base, None),
        "fast ADMM (thesis, beta=0), cold": (True, replace(base, fast_relax_m=0.0, fast_slack_weight=0.0), None),
        f"fast ADMM (beta={base.fast_relax_m:g} m), cold": (True, base, None),
        "ADMM, warm start": (False, base, duals),
        f"fast ADMM (beta={base.fast_relax_m:g} m), warm": (True, base, duals),
    }
    rows = []
    traces = {}
    with ThreadPoolExecutor(max_workers=len(qps)) as pool:
        for label, (fast, settings, warm) in variants.items():
            # the same agents run with the thread pool and sequentially (Step 1 inline),
            # alternating, so that both see the same machine load
            runs = {}
            for par in (True, False):
                st = replace(settings, parallel=par)
                agents = {p: VesselAgent(p, Dplan, st.fast_relax_m, st.fast_slack_weight) for p in qps}
                runs[par] = (agents, Coordinator(st, Dplan, pb.safety_distance_m))
            th, wa, ws, su, its, gap, cpu = [], [], [], [], [], [], []
            for _ in range(args.repeats):
                for par, (agents, coord) in runs.items():
                    tr = run_admm(agents, coord, qps, edges, fast=fast, pool=pool, warm_duals=warm).trace
                    if par:
                        th.append(tr.thesis_time_s)
                        wa.append(tr.wall_time_s)
                        su.append(tr.setup_time_s)
                        its.append(tr.iterations)
                        gap.append((tr.cost[-1] - c_cost) / abs(c_cost) * 100)
                    else:
                        ws.append(tr.wall_time_s)
                        cpu.append(tr.cpu_time_s)
            traces[label] = tr
            rows.append(
                (label, int(np.median(its)), np.median(th) * 1e3, np.median(wa) * 1e3, np.median(ws) * 1e3,
                 np.median(cpu) * 1e3, np.median(su) * 1e3, float(np.median(gap)), tr.converged)
            )  # fmt: skip
    lines = [
        f"Step t = {cap['t_s']:.1f} s of ch5_five_vessels, subgraph {cap['members']}, edges {len(edges)}; "
        f"eps_abs = {base.eps_abs_m:g} m (1e-2 model), eps_rel = {base.eps_rel:g}, rho0 = {base.rho0:g}, "
        f"D_s = {pb.safety_distance_m:g} m (+{pb.safety_margin_m:g} m planning margin), alpha = {pb.comm_margin_m:g} m. "
        f"Centralized cost {c_cost:.2f}.",
        "",
        "| solver | iterations | thesis timing ms | wall ms (thread pool) | wall ms (sequential) | CPU ms (sequential) | set-up ms (pool run) | cost gap to central % | converged |",
        "| --- | ---: | ---: | ---: | ---: | ---: | ---: | ---: | --- |",
        f"| centralized QP (OSQP) | 1 | {np.median(c_times) * 1e3:.2f} | {np.median(c_times) * 1e3:.2f} | | {np.median(c_cpu) * 1e3:.2f} | | 0 | yes |",
    ]
    for label, it, th, wa, ws, cp, su, gap, conv in rows:
        lines.append(f"| {label} | {it} | {th:.2f} | {wa:.2f} | {ws:.2f} | {cp:.2f} | {su:.2f} | {gap:+.2f} | {'yes' if conv else 'no'} |")
    lines += [
        "",
        "Thesis (MATLAB + CPLEX, Xeon E5-1620): ADMM 108 iterations / 4.65 s, fast ADMM 6 / 0.27 s.",
        "Goal: fast ADMM <= 10 iterations, <= 25 ms per step, cost within 1 % of centralized.",
        f"Figure: `{Path(args.figure).relative_to(ROOT) if Path(args.figure).is_relative_to(ROOT) else args.figure}`.",
    ]
    print("\n".join(lines))
    # Fig. 5.7 over more iterations: the cold starts again with a tight tolerance
    tight = {}
    for label, (fast, settings, warm) in variants.items():
        if "cold" not in label:
            continue
        st = replace(settings, eps_abs_m=args.tight_eps, eps_rel=0.0, j_max=400, parallel=False)
        agents = {p: VesselAgent(p, Dplan, st.fast_relax_m, st.fast_slack_weight) for p in qps}
        tr = run_admm(agents, Coordinator(st, Dplan, pb.safety_distance_m), qps, edges, fast=fast).trace
        tight[label] = tr
        lines.append(
            f"- with eps_abs = {args.tight_eps:g} m, eps_rel = 0 (figure): {label}: {tr.iterations} iterations, "
            f"gap {(tr.cost[-1] - c_cost) / abs(c_cost) * 100:+.2f} %"
        )
    print("\n".join(lines[-len(tight):]))
    plot_convergence(
        tight, c_cost, args.figure,
        title=f"convergence at t = {cap['t_s']:.0f} s, {'/'.join(cap['members'])}: cold start, eps_abs = {args.tight_eps:g} m",
    )  # fmt: skip
    if not args.no_append:
        cmd = "python bench/bench_admm.py" + "".join(f" {a}" for a in (argv if argv is not None else sys.argv[1:]))
        append_benchmarks("Fleet MPC: ADMM / fast ADMM / centralized at the coupled step (ch. 5.5.2)", cmd, lines)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

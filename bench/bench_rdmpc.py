"""Cost-effective RDMPC (ch. 6.5) on scenarios/ch6_three_vessels.toml: timing, branchings, MC robustness.

Part 1 (timing): one run on the scenario's seed with the distributed B&B + ADMM (the
``rdmpc`` default) and one with the centralized B&B; time per control step (median/p99),
B&B time per subgraph solve, branchings per step, arrivals.

Part 2 (Monte Carlo): ``--runs`` seeds of the stochastic force b ~ N(b̄, Σ) (the scenario's
seed + 1000 + i), each controller on the same draws:

* ``rdmpc`` (centralized node relaxations by default, ``--mc-solver``: the same optimum as
  the distributed B&B, three times faster here — tests/control/robust/test_rdmpc.py compares the two);
* ``nominal Np=7``: the same planner and horizon with the grid {0, M} and Q_p = 0 (the B&B
  then selects z = 0: no tightening) — the non-robust fleet MPC of the same problem;
* ``dppf-ata-admm``: the ch. 5 fleet controller as shipped (N_p = 20).

Robustness figures per :func:`waterborne.control.robust.rdmpc.robustness_summary`.

    python bench/bench_rdmpc.py --runs 50
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _common import ROOT, append_benchmarks, stats_ms  # noqa: E402

from waterborne.control.robust import rdmpc  # noqa: E402
from waterborne.control.fleet.controller import make_controller as fleet_controller  # noqa: E402
from waterborne.scenario import load_scenario  # noqa: E402
from waterborne.sim.harness import simulate  # noqa: E402

SCENARIO = ROOT / "scenarios" / "ch6_three_vessels.toml"


def robust_controller(scn, **over):
    st = replace(scn.controller.rdmpc, **over)
    ctrl = rdmpc.RobustFleetController(None, st, scn.environment.force_std_N, scn.scale)
    ctrl.setup(rdmpc.robust_problem(scn, st))
    return ctrl


def one_run(scn, kind: str, solver: str = "central", tube_figure: str | None = None) -> dict:
    if kind == "rdmpc":
        ctrl = robust_controller(scn, solver=solver)
    elif kind == "nominal7":
        ctrl = robust_controller(scn, solver="central", Q_p=0.0, z_step=1.0, z_max=0.5)  # grid {0, M}: z = 0
    else:
        ctrl = fleet_controller(scn, "admm")
    t0 = time.perf_counter()
    res = simulate(scn, ctrl)
    wall = time.perf_counter() - t0
    row = rdmpc.robustness_summary(res)
    row.update(kind=kind, seed=int(scn.seed), wall_s=wall, steps=res.steps, arrivals=res.arrival_time_s)
    recs = getattr(ctrl, "robust_records", [])
    coupled = [r for r in recs if len(r.members) > 1]
    if tube_figure and coupled:
        from waterborne.report.robust import plot_predicted_tubes

        rec = min(coupled, key=lambda r: abs(r.t_s - 209.0))
        plot_predicted_tubes(rec, scn.vessel_type.limits, tube_figure, scn.sampling_time_s, "V1")
    row["branchings_max"] = max((r.branchings for r in recs), default=0)
    row["branchings_coupled_max"] = max((r.branchings for r in coupled), default=0)
    row["branchings_mean"] = float(np.mean([r.branchings for r in recs])) if recs else 0.0
    row["step_ms"] = res.step_times_ms
    row["bnb_s"] = [r.solve_time_s for r in coupled]
    row["admm_iterations"] = [r.admm_iterations for r in coupled]
    if hasattr(ctrl, "close"):
        ctrl.close()
    return row


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=50)
    ap.add_argument("--mc-solver", default="central", choices=["central", "admm"])
    ap.add_argument("--skip-timing", action="store_true")
    ap.add_argument("--json", default=None, help="write all rows here (JSON lines)")
    ap.add_argument("--no-append", action="store_true")
    ap.add_argument("--fleet-local", default=None,
                    help='JSON object of [controller.fleet_local] weights for every controller, e.g. \'{"surge": 150}\'')
    ap.add_argument("--tube-figure", default=None, help="write Figs. 6.12/6.13 (predicted tubes at the coupled step nearest 209 s) here")
    args = ap.parse_args()
    scn0 = load_scenario(SCENARIO)
    if args.fleet_local:
        ctl = scn0.controller
        scn0 = replace(scn0, controller=replace(ctl, fleet_local=replace(ctl.fleet_local, **json.loads(args.fleet_local))))
    load0 = os.getloadavg()[0]
    lines = []
    rows = []
    if not args.skip_timing:
        lines += ["Part 1 — the scenario's seed (%d):" % scn0.seed, "",
                  "| controller | step ms median / p99 | subgraph B&B ms median / p99 | ADMM iterations per coupled step median / max | branchings per step max (coupled) | arrivals V1/V2/V3 s | min distance m | speed-box violations |",
                  "| --- | --- | --- | --- | --- | --- | ---: | ---: |"]  # fmt: skip
        for kind, solver in (("rdmpc", "admm"), ("rdmpc", "central"), ("nominal7", "central"), ("dppf", "")):
            r = one_run(scn0, kind, solver, args.tube_figure if (kind, solver) == ("rdmpc", "admm") else None)
            r["solver"] = solver
            rows.append(r)
            sm = stats_ms(np.asarray(r["step_ms"]) / 1e3)
            bb = stats_ms(r["bnb_s"]) if r["bnb_s"] else None
            it = r["admm_iterations"]
            arr = "/".join("-" if v is None else f"{v:.0f}" for v in r["arrivals"].values())
            name = {"rdmpc": f"rdmpc ({solver} B&B)", "nominal7": "nominal Np=7 (Q_p = 0)", "dppf": "dppf-ata-admm (ch. 5)"}[kind]
            lines.append(
                f"| {name} | {sm['median']:.0f} / {sm['p99']:.0f} | "
                + (f"{bb['median']:.0f} / {bb['p99']:.0f}" if bb else "—") + " | "
                + (f"{np.median(it):.0f} / {max(it)}" if it and max(it) > 0 else "—") + " | "
                + (f"{r['branchings_max']} ({r['branchings_coupled_max']})" if kind == "rdmpc" else "—")
                + f" | {arr} | {r['min_distance_m']:.1f} | {r['violations']} |"
            )  # fmt: skip
            print(lines[-1], flush=True)
        lines.append("")
    if args.runs > 0:
        mc = {k: [] for k in ("rdmpc", "nominal7", "dppf")}
        for i in range(args.runs):
            scn = replace(scn0, seed=int(scn0.seed) + 1000 + i)
            for kind in mc:
                r = one_run(scn, kind, args.mc_solver)
                mc[kind].append(r)
                rows.append(r)
            print(f"seed {scn.seed}: " + ", ".join(
                f"{k} p={v[-1]['claimed_level']:.3f} cov={v[-1]['coverage']:.3f} pairs={v[-1]['pairs_ok']:.3f} "
                f"state={v[-1]['state_ok']:.3f} dmin={v[-1]['min_distance_m']:.1f}" for k, v in mc.items()), flush=True)  # fmt: skip
        lines += [f"Part 2 — Monte Carlo, {args.runs} seeds of b ~ N(b̄, Σ) (rdmpc node relaxations: {args.mc_solver}):", "",
                  "| controller | claimed level p (mean / min) | coverage P(\\|Δb\\| ≤ z√Σ) | steps in one-step tube | samples keeping the speed box | pair-steps ≥ D_s | runs without D_s breach | min distance m (worst run) | runs all arrived within tolerance | max branchings per step |",
                  "| --- | --- | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: |"]  # fmt: skip
        tol = {t.vessel: (t.preferred_arrival_s, t.delay_tolerance_s) for t in scn0.tasks}
        for kind, rs in mc.items():
            def ontime(r):
                return all(a is not None and a <= tol[v][0] + tol[v][1] for v, a in r["arrivals"].items())

            name = {"rdmpc": "rdmpc", "nominal7": "nominal Np=7 (Q_p = 0)", "dppf": "dppf-ata-admm (ch. 5)"}[kind]
            cl = np.array([r["claimed_level"] for r in rs])
            w = np.array([r["samples"] for r in rs], float)
            agg = lambda key: float(np.nansum([r[key] * r["samples"] for r in rs]) / w.sum())  # noqa: E731
            lines.append(
                f"| {name} | " + (f"{np.average(cl, weights=w):.4f} / {min(r['min_claimed_level'] for r in rs):.4f}" if kind == "rdmpc" else "0 (none)")
                + " | " + (f"{agg('coverage'):.4f}" if kind == "rdmpc" else "—")
                + " | " + (f"{agg('tube_ok'):.4f}" if kind == "rdmpc" else "—")
                + f" | {agg('state_ok'):.4f} | {np.mean([r['pairs_ok'] for r in rs]):.4f} | "
                f"{sum(not r['collision'] for r in rs)}/{len(rs)} | {min(r['min_distance_m'] for r in rs):.1f} | "
                f"{sum(ontime(r) for r in rs)}/{len(rs)} | " + (f"{max(r['branchings_max'] for r in rs)}" if kind == "rdmpc" else "—") + " |"
            )  # fmt: skip
        print("\n".join(lines[-5:]))
    if args.json:
        with open(args.json, "w", encoding="utf-8") as fh:
            for r in rows:
                r = dict(r)
                r.pop("step_ms", None)
                fh.write(json.dumps(r, default=float) + "\n")
    lines.append("Thesis (ch. 6.5): arrivals 397/401/401 s, robustness levels > 95 %, at most 2 branchings per step.")
    if args.fleet_local:
        lines.append(f"Local tracking weights overridden for every controller: [controller.fleet_local] = {args.fleet_local}.")
    lines.append(f"Load average (1 min) at start / end: {load0:.1f} / {os.getloadavg()[0]:.1f} on 2 shared cores.")
    cmd = "python bench/bench_rdmpc.py " + " ".join(sys.argv[1:])
    print("\n".join(lines))
    if not args.no_append:
        append_benchmarks("Cost-effective RDMPC, ch. 6.5 (three vessels, stochastic force)", cmd.strip(), lines)


if __name__ == "__main__":
    main()

"""RDMPC of ch. 6: tightened vessel QPs, the group problem (Problem 2), B&B against SCIP, ADMM against central."""

from __future__ import annotations

import tomllib
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from waterborne.control.robust import rdmpc
from waterborne.control.robust.bnb import QPRelaxation, solve_sos1, solve_with_scip
from waterborne.control.robust.node_admm import RobustADMM
from waterborne.errors import WaterborneError
from waterborne.scenario import load_scenario, scenario_from_dict
from waterborne.sim.harness import simulate
from waterborne.vessel import NU, NX, Integrator

SCENARIO = Path(__file__).resolve().parents[3] / "scenarios" / "ch6_three_vessels.toml"


@pytest.fixture(scope="module")
def scn():
    return load_scenario(SCENARIO)


def controller(scn, **over):
    st = replace(scn.controller.rdmpc, **over)
    ctrl = rdmpc.RobustFleetController(None, st, scn.environment.force_std_N, scn.scale)
    ctrl.setup(rdmpc.robust_problem(scn, st))
    return ctrl


@pytest.fixture(scope="module")
def captured(scn):
    """Group problems met in the first 150 s of the scenario (centralized B&B in the loop)."""
    ctrl = controller(scn, solver="central")
    got = []
    orig = ctrl._solve_group

    def grab(t, qps, edges):
        got.append((t, qps, edges))
        return orig(t, qps, edges)

    ctrl._solve_group = grab
    simulate(scn, ctrl, duration_s=150.0)
    return ctrl, got


def group(ctrl, qps, edges):
    pb = ctrl.problem
    return rdmpc.build_group_problem(qps, edges, pb.safety_distance_m + pb.safety_margin_m, ctrl.settings.Q_p,
                                     pb.admm.pass_bias_rad, pb.safety_distance_m)  # fmt: skip


def test_settings_of_section_6_5(scn):
    """[controller.rdmpc] gives N_p = 7, Q_p = 1e7, the LQR weights and a 21-point bound grid."""
    st = scn.controller.rdmpc
    assert st.horizon == 7 and st.Q_p == 1e7 and st.lqr_Q[0] == 100.0 and st.lqr_Qf[0] == 1e4
    ctrl = controller(scn)
    assert ctrl.grid.size == 21 and ctrl.problem.horizon == 7


def test_unknown_key_and_deterministic_force_are_user_errors(scn):
    """A misspelt key, a bad value (the loader: file and key path) and a deterministic force raise WaterborneError naming the key."""
    for table, key in (({"Qp": 1.0}, "Qp"), ({"feedback": "pid"}, "feedback"), ({"lqr_Q": 5.0}, "lqr_Q")):
        data = tomllib.loads(SCENARIO.read_text())
        data["controller"]["rdmpc"].update(table)
        with pytest.raises(WaterborneError, match=rf"ch6_three_vessels\.toml: controller\.rdmpc\.{key}"):
            scenario_from_dict(data, SCENARIO)
    calm = replace(scn, environment=replace(scn.environment, force_std_N=0.0))
    with pytest.raises(WaterborneError, match="force_std_N"):
        rdmpc.make_controller(calm)


def test_tightened_rows_shift_by_tube_width(captured):
    """(6.25)–(6.27): each input/speed row appears twice with ±width·Z on a; no input offset at i = 0."""
    _, got = captured
    t, qps, _ = got[0]
    Q = next(iter(qps.values()))
    Np = Q.horizon
    n_dyn, n_body = NX * Np, (NU + 3) * Np
    Aa = Q.Aa.toarray()
    assert np.all(Aa[:n_dyn] == 0)
    up, lo = Aa[n_dyn : n_dyn + n_body], Aa[n_dyn + n_body :]
    assert np.allclose(up, -lo)
    t_row = up[:, 0 : 1] if Q.grid.Z[0] != 0 else up[:, 1:2] / Q.grid.Z[1]
    assert np.allclose(up, t_row @ Q.grid.Z[None, :])
    assert np.all(t_row[:NU] == 0)  # input rows at i = 0: Δx̃(0) = 0
    assert np.all(t_row[NU:] > 0)
    assert np.allclose((Q.Az[n_dyn : n_dyn + n_body] - Q.Az[n_dyn + n_body :]).toarray(), 0)


def test_singleton_bnb_equals_scip(captured):
    """One vessel's Problem 2 (85 variables, 21 binaries): B&B optimum = SCIP's (relative 1e-6)."""
    ctrl, got = captured
    t, qps, edges = got[0]
    vid = next(iter(qps))
    gp = group(ctrl, {vid: qps[vid]}, [])
    res = solve_sos1(gp.miqp, QPRelaxation(gp.miqp))
    st, obj, _ = solve_with_scip(gp.miqp)
    assert res.status == "optimal" and st in ("optimal", "gaplimit")  # gaplimit: proven within 1e-8
    assert res.obj == pytest.approx(obj, rel=1e-6)
    assert res.branchings <= 2


@pytest.mark.slow
def test_coupled_bnb_equals_scip(captured):
    """A two-vessel coupled step (148 variables, 21 binaries): B&B optimum = SCIP's best (relative 1e-6), below its dual bound."""
    ctrl, got = captured
    t, qps, edges = next(g for g in got if len(g[1]) == 2)
    gp = group(ctrl, qps, edges)
    res = solve_sos1(gp.miqp, QPRelaxation(gp.miqp))
    st, obj, _, bound = solve_with_scip(gp.miqp, time_limit_s=30.0, with_bound=True)
    # SCIP may stop at its time limit before closing the gap: its best solution must then
    # still equal ours, and its dual bound must not exceed ours
    assert res.status == "optimal" and st in ("optimal", "gaplimit", "timelimit")
    assert res.obj == pytest.approx(obj, rel=1e-6)
    assert bound <= res.obj * (1 + 1e-6)


def test_selected_level_is_the_largest_feasible_under_heavy_Q_p(captured):
    """With Q_p = 1e7 the optimum takes the highest bound level whose tightened problem is feasible."""
    ctrl, got = captured
    t, qps, edges = next(g for g in reversed(got) if len(g[1]) == 3)
    gp = group(ctrl, qps, edges)
    res = solve_sos1(gp.miqp, QPRelaxation(gp.miqp))
    k = res.selection[0]
    relax = QPRelaxation(gp.miqp)
    ub = np.zeros(gp.miqp.sets[0].indices.size)
    ub[k + 1 :] = 1.0
    assert relax(ub).status == "infeasible"


def test_plan_keeps_the_tightened_distance(captured):
    """(6.29): the planned positions meet C(i)·(r_p − r_q) ≥ D_s + (b_p + b_q)(i)·z at every step."""
    ctrl, got = captured
    t, qps, edges = next(g for g in reversed(got) if len(g[1]) == 3)
    gp = group(ctrl, qps, edges)
    res = solve_sos1(gp.miqp, QPRelaxation(gp.miqp))
    z = ctrl.grid.Z[res.selection[0]]
    for (p, q), C in gp.C.items():
        rp = (qps[p].pos_sel[:, : qps[p].n_z] @ res.x[gp.slices[p]] + qps[p].pos_off).reshape(-1, 2)
        rq = (qps[q].pos_sel[:, : qps[q].n_z] @ res.x[gp.slices[q]] + qps[q].pos_off).reshape(-1, 2)
        d = np.einsum("ij,ij->i", C, rp - rq)
        assert np.all(d >= gp.safety_distance_m + gp.buffers[(p, q)] * z - 1e-5)
        assert np.all(np.hypot(*(rp - rq).T) >= gp.safety_distance_m - 1e-5)


def test_distributed_bnb_matches_central(captured, scn):
    """Algorithm 6.3 (B&B with ADMM node relaxations) selects the central optimum's level, cost within 1e-4, in ≤ 2 branchings."""
    ctrl, got = captured
    t, qps, edges = next(g for g in reversed(got) if len(g[1]) == 3)
    gp = group(ctrl, qps, edges)
    central = solve_sos1(gp.miqp, QPRelaxation(gp.miqp))
    admm = RobustADMM(ctrl.settings, scn.scale)
    relax = admm.relaxation(gp, qps)
    dist = solve_sos1(gp.miqp, relax)
    assert dist.status == "optimal"
    assert dist.selection == central.selection
    assert dist.obj == pytest.approx(central.obj, rel=1e-4)
    assert dist.branchings <= 2 and relax.iterations > 0


def test_one_step_tube_contains_the_plant(captured, scn):
    """For |Δb| ≤ z√Σ the plant's next position lies in x̄(1|k) ± z√Σ‖Θ(1)‖₁ (+ the linearisation error)."""
    ctrl, got = captured
    t, qps, edges = got[0]
    vid = next(iter(qps))
    Q = qps[vid]
    gp = group(ctrl, {vid: Q}, [])
    res = solve_sos1(gp.miqp, QPRelaxation(gp.miqp))
    z = ctrl.grid.Z[res.selection[0]]
    planner = ctrl.planners[vid]
    tau0 = planner.inputs(np.concatenate([res.x[gp.slices[vid]], res.x[gp.a_slice]]))[0]
    x0 = Q.nominal[0]
    nom = (Q.pos_sel[:, : Q.n_z] @ res.x[gp.slices[vid]] + Q.pos_off).reshape(-1, 2)[0]
    env = scn.environment
    plant = Integrator(scn.vessel_type.params, env, scn.sampling_time_s)
    lin_err = np.abs(plant.step(x0, tau0, b=env.force_N)[:2] - nom)
    half = z * Q.tube.state[1, :2]
    for db in np.linspace(-1.0, 1.0, 9) * z * env.force_std_N:
        x1 = plant.step(x0, tau0, b=env.force_N + db)
        assert np.all(np.abs(x1[:2] - nom) <= half + lin_err + 1e-3 * (1 + half))
    # just outside the bound the tube is left in the direction of the force (y, north)
    x1 = plant.step(x0, tau0, b=env.force_N + 1.5 * z * env.force_std_N)
    assert abs(x1[1] - nom[1]) > half[1]


def test_cli_short_run_writes_metrics_and_figures(tmp_path, scn):
    """`simulate --controller rdmpc` writes a metrics.json the acceptance checker accepts, and the ch. 6 figures."""
    import subprocess
    import sys

    from waterborne.jobs import run_simulation

    result, metrics = run_simulation(scn, "rdmpc", out_dir=tmp_path, duration_s=40.0)
    assert metrics["controller"] == "rdmpc"
    for name in ("robust_trajectories", "robust_distances", "robust_levels", "robust_speeds", "robust_branchings"):
        assert (tmp_path / f"{name}.png").stat().st_size > 10_000
    checker = Path("/work/shared/acceptance/check_outputs.py")
    if checker.exists():
        out = subprocess.run([sys.executable, str(checker), str(tmp_path), "--kind", "simulate"], capture_output=True, text=True)
        assert out.returncode == 0, out.stdout + out.stderr
    d = result.vessel("V1")
    assert np.all((d["robust_p"] >= 0.5) & (d["robust_p"] <= 1.0))

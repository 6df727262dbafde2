"""Simulation harness, LOS baseline, input replay, metrics.json and the simulate CLI."""

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from waterborne.cli import main as cli_main
from waterborne.control.vessel.los import LOSController
from waterborne.control.vessel.replay import ReplayController, read_force_table
from waterborne.errors import WaterborneError
from waterborne.scenario import load_scenario
from waterborne.jobs import run_simulation
from waterborne.sim.harness import simulate
from waterborne.sim.metrics import run_metrics
from waterborne.vessel import Integrator

ROOT = Path(__file__).resolve().parents[2]
CH4 = ROOT / "scenarios" / "ch4_route.toml"
CHECK = ROOT.parent / "shared" / "acceptance" / "check_outputs.py"


@pytest.fixture(scope="module")
def ch4():
    return load_scenario(CH4)


@pytest.fixture(scope="module")
def los_run(ch4):
    return simulate(ch4, LOSController())


def test_los_completes_ch4_route_within_limits(ch4, los_run):
    """LOS reaches Euromax within limits, close to the preferred arrival time."""
    m = run_metrics(los_run)["vessels"]["V1"]
    task = ch4.tasks[0]
    assert m["arrival_time_s"] is not None
    assert abs(m["arrival_time_s"] - task.preferred_arrival_s) <= task.delay_tolerance_s
    assert m["constraint_violations"] == 0
    end = los_run.vessel("V1")
    assert np.hypot(end["x_m"][-1] - task.route.end[0], end["y_m"][-1] - task.route.end[1]) < 0.6 * ch4.vessel_type.length_m
    assert m["mean_cross_track_m"] < 30.0


def test_plant_saturates_commanded_forces(ch4):
    """A controller asking for more than the actuator box gets the box; the metric counts it."""

    class Greedy:
        name = "greedy"

        def reset(self, scenario, ids):
            pass

        def step(self, t, states):
            from waterborne.control.base import ControlOutput

            return ControlOutput(tau={v: np.array([1e9, 0.0, 0.0]) for v in states})

    res = simulate(ch4, Greedy(), duration_s=5 * ch4.sampling_time_s)
    assert np.all(np.asarray(res.columns["tau_u_N"]) == ch4.vessel_type.limits.tau_max[0])
    assert run_metrics(res)["vessels"]["V1"]["constraint_violations"] == 5


def test_run_goes_on_while_a_done_vessel_has_new_work():
    """A vessel done at step 2 and given work again (not done on steps 3-7, as an ITT vessel that an
    announced request reactivates) keeps the run going after the others are done (step 5) until it
    is done again (step 8)."""
    from waterborne.control.base import ControlOutput

    scn = load_scenario(ROOT / "scenarios" / "ch5_five_vessels.toml")

    class Flip:
        name = "flip"

        def reset(self, scenario, ids):
            self.k, self.first = 0, ids[0]

        def step(self, t, states):
            self.k += 1
            done = {v: (self.k == 2 or self.k >= 8) if v == self.first else self.k >= 5 for v in states}
            return ControlOutput(tau={v: np.zeros(3) for v in states}, done=done)

    res = simulate(scn, Flip(), duration_s=20 * scn.sampling_time_s)
    assert res.steps == 8


def test_results_table_is_one_row_per_vessel_per_step(los_run):
    """The tidy table has the contract columns and one row per vessel per step."""
    cols = los_run.columns
    for c in ("t_s", "vessel", "x_m", "y_m", "psi_rad", "u_mps", "v_mps", "r_radps", "tau_u_N", "tau_v_N", "tau_r_Nm"):
        assert c in cols and len(cols[c]) == los_run.steps


def test_energy_metric_is_the_sum_of_kinetic_energy_over_steps(ch4, los_run):
    """energy_kJ equals Σ ½ νᵀMν over the working steps, in kJ."""
    rows = los_run.vessel("V1")
    M = ch4.vessel_type.params.mass_matrix
    nu = np.column_stack([rows["u_mps"], rows["v_mps"], rows["r_radps"]])
    arrival = los_run.arrival_time_s["V1"]
    e = sum(0.5 * n @ M @ n for n, t in zip(nu, rows["t_s"]) if t <= arrival + 1e-9) / 1e3
    assert run_metrics(los_run)["vessels"]["V1"]["energy_kJ"] == pytest.approx(e, rel=1e-9)


def test_replay_reproduces_a_recorded_run(tmp_path, ch4, los_run):
    """Replaying the LOS run's logged forces through the plant gives back the same track."""
    rows = los_run.vessel("V1")
    lines = ["t_s,tau_u_N,tau_v_N,tau_r_Nm"] + [
        f"{float(t)!r},{float(a)!r},{float(b)!r},{float(c)!r}" for t, a, b, c in zip(rows["t_s"], rows["tau_u_N"], rows["tau_v_N"], rows["tau_r_Nm"])
    ]
    table = tmp_path / "forces.csv"
    table.write_text("\n".join(lines) + "\n")
    res = simulate(ch4, ReplayController(table), duration_s=rows["t_s"][-1] + 1e-6)
    rep = res.vessel("V1")
    n = len(rows["t_s"])
    assert rep["x_m"][:n] == pytest.approx(rows["x_m"], abs=1e-6)
    assert rep["psi_rad"][:n] == pytest.approx(rows["psi_rad"], abs=1e-9)


def test_replay_holds_the_last_row(tmp_path, ch4):
    """Zero-order hold: a row holds from its nearest step until the next row's; before the first, zero."""
    table = tmp_path / "f.csv"
    table.write_text("t_s,tau_u_N,tau_v_N,tau_r_Nm\n10,1000,0,0\n30,2000,0,5\n")
    ctrl = ReplayController(table)
    ctrl.reset(ch4, ["V1"])
    x = {"V1": np.zeros(6)}
    ts = ch4.sampling_time_s  # 8.37 s: row 10 s is nearest step 1, row 30 s step 4
    assert ctrl.step(0.0, x).tau["V1"] == pytest.approx([0, 0, 0])
    assert ctrl.step(1 * ts, x).tau["V1"] == pytest.approx([1000, 0, 0])
    assert ctrl.step(3 * ts, x).tau["V1"] == pytest.approx([1000, 0, 0])
    assert ctrl.step(4 * ts, x).tau["V1"] == pytest.approx([2000, 0, 5])


@pytest.mark.parametrize(
    "text, message",
    [
        ("t_s,tau_u_N,tau_v_N\n0,1,2\n", "missing column(s) tau_r_Nm"),
        ("t_s,tau_u_N,tau_v_N,tau_r_Nm\n0,1,x,3\n", "line 2: expected numbers"),
        ("t_s,tau_u_N,tau_v_N,tau_r_Nm\n0,1,2,nan\n", "line 2: NaN"),
        ("t_s,tau_u_N,tau_v_N,tau_r_Nm\n5,1,2,3\n4,1,2,3\n", "line 3: t_s must increase"),
        ("t_s,tau_u_N,tau_v_N,tau_r_Nm\n", "no rows"),
    ],
)
def test_bad_force_table_is_named(tmp_path, text, message):
    """Each kind of bad force table gives its own message naming the file and line."""
    f = tmp_path / "bad.csv"
    f.write_text(text)
    with pytest.raises(WaterborneError) as exc:
        read_force_table(f)
    assert message in str(exc.value) and "bad.csv" in str(exc.value)


def test_simulate_cli_writes_contract_outputs(tmp_path):
    """`waterborne simulate ... --controller los` writes results.csv, metrics.json and a PNG that pass the acceptance check."""
    out = tmp_path / "los"
    assert cli_main(["simulate", str(CH4), "--controller", "los", "--out", str(out), "--quiet"]) == 0
    assert (out / "results.csv").exists() and (out / "trajectory.png").stat().st_size > 10_000
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["controller"] == "los" and metrics["vessels"]["V1"]["arrival_time_s"] > 0
    if CHECK.exists():
        proc = subprocess.run([sys.executable, str(CHECK), str(out), "--kind", "simulate"], capture_output=True, text=True)
        assert proc.returncode == 0, proc.stdout + proc.stderr


def test_unknown_controller_is_a_clear_error(ch4):
    """An unknown controller name lists the valid ones."""
    with pytest.raises(WaterborneError, match="unknown controller 'lso'.*los"):
        run_simulation(ch4, "lso")


def test_cli_reports_user_errors_without_traceback(tmp_path, capsys):
    """A missing scenario file is a one-line error and exit code 1."""
    assert cli_main(["simulate", str(tmp_path / "nope.toml"), "--out", str(tmp_path / "o"), "--quiet"]) == 1
    assert "error:" in capsys.readouterr().err

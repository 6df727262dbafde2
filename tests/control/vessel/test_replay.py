"""Input replay for model validation: frames (NED mapping), model-scale keys, step matching, no arrival."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from waterborne.control.vessel.replay import ReplayController, rows_to_steps
from waterborne.errors import WaterborneError
from waterborne.scenario import load_scenario, validate_file
from waterborne.sim.harness import simulate
from waterborne.sim.metrics import run_metrics
from waterborne.vessel import CSII_SCALE, Environment, Integrator
from waterborne.vessel.frames import from_ned, tau_from_ned, tau_to_ned, to_ned

TS = float(CSII_SCALE.to_full(1.0, "time"))  # 1 s model = 8.3666 s full scale

SCENARIO = """
[meta]
name = "replay_mini"
{duration}
sampling_time_model_s = 1.0

[vessel_type]
params = "cybership2"

[vessel_type.limits]
nu_min = [-2.0, -2.0, -0.1]
nu_max = [8.0, 2.0, 0.1]
tau_min = [-3e6, -2e6, -1e8]
tau_max = [3e6, 2e6, 1e8]

[[vessels]]
id = "V1"
position = [0.0, 0.0]
heading_deg = 90.0
surge_mps = 3.0

[replay]
csv = "forces.csv"
{replay_scale}
"""


def scenario(tmp_path: Path, table: str, duration: str = "duration_s = 100.0", replay_scale: str = "") -> Path:
    (tmp_path / "forces.csv").write_text(table)
    p = tmp_path / "replay.toml"
    p.write_text(SCENARIO.format(duration=duration, replay_scale=replay_scale))
    return p


# ----------------------------------------------------------------------------- frames


def test_ned_mapping_is_its_own_inverse():
    """from_ned/to_ned and tau_from_ned/tau_to_ned are mutual inverses, component by component as documented."""
    ned = np.array([100.0, 50.0, 0.3, 4.0, 0.2, 0.01])
    ours = from_ned(ned)
    assert ours == pytest.approx([50.0, 100.0, math.pi / 2 - 0.3, 4.0, -0.2, -0.01])
    assert to_ned(ours) == pytest.approx(ned)
    tau = np.array([[1e5, 2e4, 3e6], [-1.0, 2.0, -3.0]])
    assert tau_from_ned(tau).ravel() == pytest.approx([1e5, -2e4, -3e6, -1.0, -2.0, 3.0])
    assert tau_to_ned(tau_from_ned(tau)).ravel() == pytest.approx(tau.ravel())
    with pytest.raises(ValueError):
        from_ned([1.0, 2.0, 3.0])


def _full_scale_params():
    """Cybership II at full scale, as the loader scales it (params = "cybership2")."""
    from waterborne.scenario import packaged_scenario

    return load_scenario(packaged_scenario("ch4_route")).vessel_type.params


def _simulate_ned_turn(tau_n: float, steps: int = 40, ts: float = 1.0) -> np.ndarray:
    """A NED manoeuvre (north at 3 m/s, yaw moment τ_N) mapped in, simulated, mapped back: (steps+1, 6) NED."""
    plant = Integrator(_full_scale_params(), Environment(), ts)
    x = from_ned([0.0, 0.0, 0.0, 3.0, 0.0, 0.0])
    tau = tau_from_ned([3e5, 0.0, tau_n])
    track = [to_ned(x)]
    for _ in range(steps):
        x = plant.step(x, tau)
        track.append(to_ned(x))
    return np.array(track)


def test_ned_turn_to_starboard_stays_a_starboard_turn():
    """A clockwise NED yaw moment, mapped in and simulated, is a starboard turn in NED terms.

    ψ_NED and r_NED grow, the track bends east, and the sway is to port (v_NED < 0), the
    outward sideslip of a hull turning to starboard.
    """
    ned = _simulate_ned_turn(+5e6, steps=120)
    psi, r, v, y_e = ned[:, 2], ned[:, 5], ned[:, 4], ned[:, 1]
    assert psi[-1] > 1.5 and np.all(np.diff(psi) > 0)
    assert np.all(r[1:] > 0) and np.all(v[1:] < 0)
    assert y_e[-1] > 30.0 and ned[-1, 0] > 200.0  # bent east (starboard of the northward start)


def test_ned_turn_track_obeys_ned_kinematics():
    """The simulated track mapped to NED obeys NED kinematics: ẋ_n = u cosψ − v sinψ, ẏ_e = u sinψ + v cosψ, ψ̇ = r."""
    ts = 0.5
    ned = _simulate_ned_turn(+5e6, steps=240, ts=ts)
    x_n, y_e, psi, u, v, r = ned.T
    xd = u * np.cos(psi) - v * np.sin(psi)
    yd = u * np.sin(psi) + v * np.cos(psi)
    trap = lambda f: np.concatenate([[0.0], np.cumsum(0.5 * (f[1:] + f[:-1]) * ts)])  # noqa: E731
    assert x_n == pytest.approx(trap(xd), abs=0.05 + 1e-3 * np.abs(x_n).max())
    assert y_e == pytest.approx(trap(yd), abs=0.05 + 1e-3 * np.abs(y_e).max())
    assert psi == pytest.approx(trap(r), abs=1e-3)


def test_port_and_starboard_turns_are_mirror_images():
    """The hull is port/starboard symmetric, so opposite NED yaw moments give tracks mirrored about the start heading."""
    star = _simulate_ned_turn(+5e6)
    port = _simulate_ned_turn(-5e6)
    assert port[:, 0] == pytest.approx(star[:, 0], abs=1e-6)  # north
    assert port[:, 1] == pytest.approx(-star[:, 1], abs=1e-6)  # east mirrored
    assert port[:, 2] == pytest.approx(-star[:, 2], abs=1e-9)
    assert port[:, 4:] == pytest.approx(-star[:, 4:], abs=1e-9)


# ----------------------------------------------------------------------------- model scale


def test_model_scale_duration_and_table_are_converted(tmp_path):
    """duration_model_s and [replay] scale = "model" convert time, force and moment through FroudeScale."""
    table = "t_s,tau_u_N,tau_v_N,tau_r_Nm\n0,1,0.5,0.25\n2,2,0,0\n"
    scn = load_scenario(scenario(tmp_path, table, "duration_model_s = 10.0", 'scale = "model"'))
    assert scn.duration_s == pytest.approx(float(CSII_SCALE.to_full(10.0, "time")))
    assert scn.replay_scale == "model"
    ctrl = ReplayController()
    ctrl.reset(scn, ["V1"])
    x = {"V1": np.zeros(6)}
    f, m = CSII_SCALE.factor("force"), CSII_SCALE.factor("moment")
    assert ctrl.step(0.0, x).tau["V1"] == pytest.approx([1 * f, 0.5 * f, 0.25 * m])
    assert ctrl.step(1 * TS, x).tau["V1"] == pytest.approx([1 * f, 0.5 * f, 0.25 * m])
    assert ctrl.step(2 * TS, x).tau["V1"] == pytest.approx([2 * f, 0.0, 0.0])  # 2 s model = step 2


def test_full_scale_table_is_the_default(tmp_path):
    """Without scale the table is full scale SI, read as it stands."""
    scn = load_scenario(scenario(tmp_path, "t_s,tau_u_N,tau_v_N,tau_r_Nm\n0,1000,0,7\n"))
    assert scn.replay_scale == "full"
    ctrl = ReplayController()
    ctrl.reset(scn, ["V1"])
    assert ctrl.step(0.0, {"V1": np.zeros(6)}).tau["V1"] == pytest.approx([1000, 0, 7])


@pytest.mark.parametrize(
    "duration, replay_scale, needle",
    [
        ("duration_s = 10.0\nduration_model_s = 1.0", "", "meta.duration_s: give either duration_s (full scale) or duration_model_s"),
        ("", "", "meta.duration_s: missing; expected a positive simulated time"),
        ("duration_model_s = -1.0", "", "meta.duration_model_s: expected a positive number"),
        ("duration_s = 10.0", 'scale = "basin"', "replay.scale: expected one of 'full', 'model'"),
    ],
)
def test_model_scale_keys_are_validated(tmp_path, duration, replay_scale, needle):
    """Conflicting, missing or bad duration / replay-scale keys get a message naming file and key."""
    path = scenario(tmp_path, "t_s,tau_u_N,tau_v_N,tau_r_Nm\n0,1,0,0\n", duration, replay_scale)
    problems = validate_file(path)
    assert any(needle in p and str(path) in p for p in problems), problems


# ----------------------------------------------------------------------------- step matching


def test_rounded_row_times_match_the_nearest_step(tmp_path):
    """Rows stamped at step times rounded to 0.1 s each take effect at their own step, none a step late."""
    rows = "\n".join(f"{round(j * TS, 1)},{1000.0 * (j + 1)},0,0" for j in range(8))
    scn = load_scenario(scenario(tmp_path, "t_s,tau_u_N,tau_v_N,tau_r_Nm\n" + rows + "\n"))
    assert any(round(j * TS, 1) > j * TS + 1e-9 for j in range(8))  # some are rounded up (the old rule's delay)
    ctrl = ReplayController()
    ctrl.reset(scn, ["V1"])
    for j in range(8):
        assert ctrl.step(j * TS, {"V1": np.zeros(6)}).tau["V1"][0] == pytest.approx(1000.0 * (j + 1)), j


def test_finer_table_uses_the_row_nearest_each_step():
    """A table at twice the control rate: each step takes the row at its own time; a half-step tie goes to the later step."""
    times = np.arange(10) * TS / 2
    forces = np.column_stack([np.arange(10.0), np.zeros(10), np.zeros(10)])
    steps, kept = rows_to_steps(times, forces, TS)
    assert list(steps) == [0, 1, 2, 3, 4, 5]
    assert list(kept[:, 0]) == [0.0, 2.0, 4.0, 6.0, 8.0, 9.0]  # row 9 (t = 4.5 Ts) is alone on step 5


# ----------------------------------------------------------------------------- end of table, no arrival


def test_replay_holds_last_row_to_the_end_says_so_and_reports_no_arrival(tmp_path):
    """After the last row its force holds to duration_s with one event; a replay's arrival is null."""
    table = "t_s,tau_u_N,tau_v_N,tau_r_Nm\n0,2e5,0,0\n" + f"{2 * TS!r},5e5,0,1e6\n"
    scn = load_scenario(scenario(tmp_path, table, f"duration_s = {6 * TS!r}"))
    res = simulate(scn, ReplayController())
    assert res.steps == 6  # not cut at the table's end
    tau_u = np.asarray(res.columns["tau_u_N"], dtype=float)
    assert list(tau_u) == pytest.approx([2e5, 2e5, 5e5, 5e5, 5e5, 5e5])
    ends = [(t, e) for t, e in res.events if "ends for vessel V1" in e]
    assert len(ends) == 1 and ends[0][0] == pytest.approx(3 * TS) and "held to the end" in ends[0][1]
    m = run_metrics(res)["vessels"]["V1"]
    assert m["arrival_time_s"] is None and m["preferred_arrival_s"] is None


def test_replay_without_a_table_names_the_key(tmp_path):
    """The replay controller on a scenario without [replay] raises naming replay.csv."""
    from waterborne.scenario import packaged_scenario

    scn = load_scenario(packaged_scenario("ch4_route"))
    with pytest.raises(WaterborneError, match=r"replay\.csv"):
        ReplayController().reset(scn, ["V1"])

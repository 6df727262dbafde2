"""Ch. 7.5 scenario (scenarios/ch7_itt.toml, Table 7.1) scheduled through the CLI entry point."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from waterborne.errors import WaterborneError
from waterborne.schedule import ITTInstance
from waterborne.jobs import schedule_job
from waterborne.schedule.validator import validate_schedule
from waterborne.schedule.result import Schedule

ROOT = Path(__file__).resolve().parents[2]
CH7 = ROOT / "scenarios" / "ch7_itt.toml"
CHECK = Path("/work/shared/acceptance/check_outputs.py")


@pytest.fixture(scope="module")
def ch7_out(tmp_path_factory):
    out = tmp_path_factory.mktemp("ch7")
    rc = 0 if schedule_job(CH7, out, "milp", 120.0).ok else 1
    return rc, out


def test_ch7_is_solved_to_proven_optimality(ch7_out):
    """Table 7.1 with three vessels: status optimal within the scenario's mip_gap (1e-4), validator passes (rc 0)."""
    rc, out = ch7_out
    m = json.loads((out / "metrics.json").read_text())
    assert rc == 0
    assert m["status"] == "optimal" and m["mip_gap"] <= 1e-4
    assert m["validator_ok"] is True and m["violations"] == []


def test_ch7_schedule_meets_the_thesis_requirements(ch7_out):
    """Every window met, berth intervals >= 60 s between vessels, at most Q = 4 TEU on board."""
    rc, out = ch7_out
    m = json.loads((out / "metrics.json").read_text())
    assert m["time_windows_met"] is True
    assert all(r["window_met"] for r in m["requests"]) and len(m["requests"]) == 7
    assert m["min_berth_interval_s"] >= 60.0 - 1e-6
    assert m["max_load_teu"] <= 4.0 + 1e-9
    from waterborne.scenario import load_scenario
    from waterborne.schedule.travel_times import itt_instance

    inst, _ = itt_instance(load_scenario(CH7))
    sched = Schedule.from_dict(inst, json.loads((out / "schedule.json").read_text()))
    assert validate_schedule(inst, sched, hard_windows=True, discrete_speeds=True) == []


def test_ch7_outputs_pass_the_acceptance_check(ch7_out):
    """metrics.json/schedule.json have the contract shape; the four figures exist."""
    rc, out = ch7_out
    for name in ("timeline.png", "berth_gantt.png", "cargo_on_board.png", "request_windows.png"):
        assert (out / name).stat().st_size > 10_000
    if CHECK.is_file():
        res = subprocess.run([sys.executable, str(CHECK), str(out), "--kind", "schedule"], capture_output=True, text=True)
        assert res.returncode == 0, res.stdout + res.stderr


def test_ch7_schedule_uses_the_scenarios_travel_time_model_as_run_does(ch7_out):
    """schedule on ch7_itt uses its lane-profile model, records it, and gets the main job's objective."""
    from waterborne.scenario import load_scenario
    from waterborne.schedule.milp import solve_milp
    from waterborne.schedule.travel_times import itt_instance

    rc, out = ch7_out
    m = json.loads((out / "metrics.json").read_text())
    scn = load_scenario(CH7)
    assert scn.scheduling.travel_time_model == "lane-profile"
    assert m["travel_time_model"] == "lane-profile"
    inst, _ = itt_instance(scn)  # the instance run_job schedules
    run_objective = solve_milp(inst, time_limit_s=120.0).objective
    assert m["objective"] == pytest.approx(run_objective, rel=1e-4)
    assert m["objective"] == pytest.approx(1.0970e9, rel=1e-3)  # not the thesis model's 8.2129e8


def test_schedule_travel_time_override_is_recorded(tmp_path):
    """An explicit travel_time_model='thesis' schedules with d/u (8.2129e8; 8.1458e8 before berth 4 moved 40 m
    up its spur, docs/berth_zones.md) and says so in metrics.json."""
    rc = 0 if schedule_job(CH7, tmp_path, "milp", 120.0, travel_time_model="thesis").ok else 1
    m = json.loads((tmp_path / "metrics.json").read_text())
    assert rc == 0 and m["travel_time_model"] == "thesis"
    assert m["objective"] == pytest.approx(8.2129e8, rel=1e-3)


def test_unservable_request_is_named_by_the_cli(tmp_path):
    """A request that cannot be delivered even at d_max makes the schedule job raise, naming it."""
    text = CH7.read_text()
    block = 'id = "2"\norigin = "1"\ndestination = "3"\nrelease_s = 690.0\ndue_s = 1155.0'
    assert block in text
    text = text.replace(block, block.replace("due_s = 1155.0", "due_s = 1000.0"))
    text = text.replace("max_delay_s = 2100.0", "max_delay_s = 0.0")
    bad = tmp_path / "bad.toml"
    bad.write_text(text)
    with pytest.raises(WaterborneError, match=r"request 2 \(1 -> 3\): cannot be delivered in time"):
        schedule_job(bad, tmp_path / "out", "milp", 30.0)


def test_heuristic_solver_path_writes_a_validated_schedule(tmp_path):
    """--solver heuristic goes through solve_heuristic and the same validator and outputs."""
    pytest.importorskip("waterborne.schedule.heuristic")
    rc = 0 if schedule_job(CH7, tmp_path, "heuristic", 3.0).ok else 1
    m = json.loads((tmp_path / "metrics.json").read_text())
    assert m["solver"].startswith("heuristic")
    assert (rc == 0) == m["validator_ok"]
    assert m["status"] in ("optimal", "feasible")


def test_unknown_solver_is_rejected(tmp_path):
    """A solver name other than milp/heuristic raises WaterborneError naming the choices."""
    with pytest.raises(WaterborneError, match="expected 'milp' or 'heuristic'"):
        schedule_job(CH7, tmp_path, "cplex-please", 1.0)


@pytest.mark.slow
def test_thesis_formulation_reaches_the_same_optimum_on_ch7():
    """The thesis model (7.1)-(7.29) on Table 7.1 proves the strong model's optimum.

    Both are solved on the exactly cut windows: every schedule at most as costly as the
    optimum has c5 w_i, c6 d_i <= optimum - LB (LB: LP bound without c5, c6), so the cut
    loses no optimal schedule of either formulation.
    """
    from waterborne.scenario import load_scenario
    from waterborne.schedule.milp import rest_lower_bound, solve_milp

    inst = ITTInstance.from_scenario(load_scenario(CH7))
    strong = solve_milp(inst)
    lb = rest_lower_bound(inst)
    cap = (strong.objective - lb) / min(inst.weights.c5, inst.weights.c6)
    assert 0 < cap < inst.max_delay_s
    cut = inst.with_settings(max_wait_s=cap, max_delay_s=cap)
    thesis = solve_milp(cut, time_limit_s=900, formulation="thesis")
    assert thesis.status == "optimal"
    assert thesis.objective == pytest.approx(strong.objective, rel=1e-6)


def test_schedule_metrics_record_the_solver_versions(ch7_out):
    """metrics.json names the library versions behind the schedule (HiGHS, Python, numpy)."""
    from importlib.metadata import version

    _, out = ch7_out
    sw = json.loads((out / "metrics.json").read_text())["software"]
    assert sw["highspy"] == version("highspy") and sw["numpy"] == version("numpy") and sw["python"]

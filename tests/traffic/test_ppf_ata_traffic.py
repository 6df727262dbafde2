"""PPF-ATA among non-cooperative traffic: the ship domain through (3.19) rows, COLREGs roles, recovery, evaluation."""

import numpy as np
import pytest
from traffic_fixtures import scenario

from waterborne.sim.api import simulate_scenario
from waterborne.sim.encounters import evaluate_encounters


def _run(traffic, **kw):
    scn = scenario(traffic, **kw)
    res, m = simulate_scenario(scn, "ppf-ata")
    return scn, res, m


def _aligned(res, a, b):
    A, B = res.vessel(a), res.vessel(b)
    ka = {int(round(t / res.sampling_time_s)): i for i, t in enumerate(A["t_s"])}
    kb = {int(round(t / res.sampling_time_s)): i for i, t in enumerate(B["t_s"])}
    ks = sorted(set(ka) & set(kb))
    ia, ib = [ka[k] for k in ks], [kb[k] for k in ks]
    return {k: v[ia] for k, v in A.items()}, {k: v[ib] for k, v in B.items()}


@pytest.fixture(scope="module")
def head_on():
    return _run([{"id": "T1", "kind": "constant", "position": [2000.0, 0.0], "course_deg": 270.0, "speed_mps": 1.5, "length_m": 80.0}])


def test_head_on_give_way_passes_port_to_port_outside_the_domain(head_on):
    """Rule 14: own-ship alters to starboard, the traffic passes on its port side, never inside the domain."""
    scn, res, m = head_on
    A, T = _aligned(res, "A1", "T1")
    d = np.hypot(A["x_m"] - T["x_m"], A["y_m"] - T["y_m"])
    k = int(np.argmin(d))
    dom = scn.traffic.colregs.domain(scn.vessel_type.length_m, 80.0)
    assert d[k] >= dom
    assert A["y_m"][k] < T["y_m"][k] - 0.5 * dom  # own-ship south of the westbound traffic: to starboard
    assert m["traffic_collisions"] == 0 and m["min_traffic_distance_m"] >= dom
    assert m["recoveries"] == 0


def test_head_on_is_classified_and_judged_compliant(head_on):
    """encounters: one head-on encounter, own-ship acted (to starboard), compliant with a reason."""
    _scn, res, m = head_on
    (rec,) = evaluate_encounters(res)
    assert rec.cls == "head-on" and rec.role == "give-way" and rec.acted and rec.action_side == "starboard"
    assert rec.compliant, rec.reason
    assert m["encounters"]["total"] == 1 and m["encounters"]["compliant"] == 1
    assert list(res.columns["kind"]).count("traffic") > 0 and set(res.columns["kind"]) == {"agv", "traffic"}


def test_crossing_give_way_passes_astern():
    """Rule 15: a vessel crossing from starboard; own-ship keeps out of its way and crosses its track astern of it."""
    scn, res, m = _run([{"id": "T1", "kind": "constant", "position": [1100.0, -1200.0], "course_deg": 0.0, "speed_mps": 1.5, "length_m": 80.0}])
    (rec,) = evaluate_encounters(res)
    assert rec.cls == "crossing-give-way"
    A, T = _aligned(res, "A1", "T1")
    cross = int(np.flatnonzero(A["x_m"] >= T["x_m"])[0])  # own-ship reaches the traffic's track line
    assert T["y_m"][cross] > A["y_m"][cross]  # the traffic is already past: own-ship is astern of it
    assert rec.least_distance_m >= rec.domain_m and rec.compliant, rec.reason


def test_crossing_stand_on_keeps_course_and_speed_until_the_give_way_fails():
    """Rule 17: with the traffic on its port side own-ship stands on; it leaves its route only after the give-way failed."""
    scn, res, m = _run([{"id": "T1", "kind": "constant", "position": [1100.0, 1200.0], "course_deg": 180.0, "speed_mps": 1.5, "length_m": 80.0}])
    (rec,) = evaluate_encounters(res)
    assert rec.cls == "crossing-stand-on" and rec.role == "stand-on"
    A, _T = _aligned(res, "A1", "T1")
    before = (A["t_s"] >= rec.t_start_s) & (A["t_s"] < rec.t_give_way_failed_s)
    assert before.sum() > 10 and np.abs(A["y_m"][before]).max() < 5.0  # on its route while standing on
    assert rec.least_distance_m >= rec.collision_m and m["traffic_collisions"] == 0
    assert rec.compliant, rec.reason


def test_traffic_inside_the_domain_is_a_logged_event_not_a_crash():
    """A vessel that appears already inside the domain: the step is retried with the seed's distance, logged, the run goes on."""
    scn, res, m = _run([{"id": "T1", "kind": "constant", "position": [150.0, 30.0], "course_deg": 270.0, "speed_mps": 1.0, "length_m": 80.0}],
                       duration_s=400.0)
    ev = [e for _, e in res.events]
    assert any(e.startswith("traffic:") or e.startswith("recovery:") for e in ev)
    assert res.steps == int(np.ceil(400.0 / res.sampling_time_s - 1e-9))


def test_no_traffic_leaves_the_controller_unchanged():
    """Without [[traffic]] the QP has no traffic rows and the table no traffic columns."""
    scn, res, m = _run(None, duration_s=100.0)
    assert "traffic_rows" not in res.columns and "encounters" not in m
    assert set(res.columns["kind"]) == {"agv"}


def test_simulate_folder_with_traffic_passes_the_contract_and_has_encounters(tmp_path):
    """run_simulation writes traffic/encounters.csv (boolean compliant, reason), report.html, and metrics.json passes check_outputs."""
    import csv
    import subprocess
    import sys
    from pathlib import Path

    from waterborne.jobs.simulate import run_simulation

    scn = scenario([{"id": "T1", "kind": "constant", "position": [2000.0, 0.0], "course_deg": 270.0, "speed_mps": 1.5, "length_m": 80.0},
                    {"id": "T2", "kind": "constant", "position": [1100.0, 1200.0], "course_deg": 180.0, "speed_mps": 1.5, "length_m": 60.0}])
    _res, m = run_simulation(scn, "ppf-ata", out_dir=tmp_path)
    rows = list(csv.DictReader(open(tmp_path / "traffic" / "encounters.csv")))
    assert rows and {r["compliant"] for r in rows} <= {"true", "false"} and all(r["reason"] for r in rows)
    assert {r["traffic"] for r in rows} == {"T1", "T2"}
    assert m["traffic_collisions"] == 0 and m["encounters"]["total"] == len(rows)
    assert (tmp_path / "report.html").is_file() and "Encounters" in (tmp_path / "report.html").read_text()
    header = open(tmp_path / "results.csv").readline().strip().split(",")
    assert "kind" in header
    checker = Path("/work/shared/acceptance/check_outputs.py")
    if checker.is_file():
        out = subprocess.run([sys.executable, str(checker), str(tmp_path), "--kind", "simulate"], capture_output=True, text=True)
        assert out.returncode == 0, out.stdout


def test_three_ships_at_once_scenario_is_clear_and_compliant():
    """scenarios/traffic_three_ships.toml: overtaking, head-on and crossing at once; no collision, every domain kept, all compliant, arrival."""
    from waterborne.scenario import load_scenario, packaged_scenario

    scn = load_scenario(packaged_scenario("traffic_three_ships"))
    res, m = simulate_scenario(scn, "ppf-ata")
    recs = evaluate_encounters(res)
    assert {"overtaking", "head-on", "crossing-stand-on"} <= {r.cls for r in recs}
    assert {r.traffic for r in recs} == {"O1", "H1", "C1"}
    assert m["traffic_collisions"] == 0 and m["recoveries"] == 0
    assert all(r.least_distance_m >= r.domain_m for r in recs), [(r.traffic, r.least_distance_m, r.domain_m) for r in recs]
    assert all(r.compliant for r in recs), [r.reason for r in recs]
    assert m["vessels"]["A1"]["arrival_time_s"] is not None
    # limits are never traded: the avoidance swings the AGV round (sway and yaw at their bounds),
    # where the linear prediction of the first step alone let surge reach 101.9 % (4 steps)
    assert m["vessels"]["A1"]["constraint_violations"] == 0
    lim = scn.vessel_type.limits
    A = res.vessel("A1")
    nu = np.column_stack([A["u_mps"], A["v_mps"], A["r_radps"]])
    tol = 1e-3 * (lim.nu_max - lim.nu_min)
    assert np.all(nu <= lim.nu_max + tol) and np.all(nu >= lim.nu_min - tol)


def test_relinearization_keeps_the_first_step_inside_the_box():
    """A plan far from its seed: the nonlinear map of the applied input must stay inside the ν box.

    From a state swinging at full sway with yaw the other way (the round turn of traffic_three_ships),
    a seed of zero inputs is far from the plan the QP wants; the step re-linearises until
    F(x(k), τ(0|k)) keeps the box (3.3)."""
    from dataclasses import replace

    from waterborne.control.vessel.ppf_ata import PPFATAVessel
    from waterborne.scenario import load_scenario, packaged_scenario

    scn = load_scenario(packaged_scenario("traffic_three_ships"))
    lim = scn.vessel_type.limits
    x = np.array([900.0, -110.0, 0.8, 0.995 * lim.nu_max[0], 0.99 * lim.nu_max[1], -0.5 * lim.nu_max[2]])
    one_shot = PPFATAVessel(scn, "A1", replace(scn.controller.ppf_ata, relinearize_max=0))
    assert one_shot.box_excess(x[3:]) == 0.0
    tau, _log, _events = one_shot.step(0, x)
    assert one_shot.box_excess(one_shot.predict_next(x, tau)[3:]) > 0.0  # the linear prediction alone breaks the box
    v = PPFATAVessel(scn, "A1", scn.controller.ppf_ata)
    tau, log, _events = v.step(0, x)
    assert v.box_excess(v.predict_next(x, tau)[3:]) == 0.0
    assert log["relinearizations"] >= 1


def test_route_and_track_traffic_are_avoided(tmp_path):
    """A LOS-piloted tug on a route across own-ship's path and a replayed track head-on: both kept outside their domains."""
    import copy

    from traffic_fixtures import BASE

    from waterborne.scenario import scenario_from_dict

    # a feeder coming head-on, recorded every 60 s (AIS-like), known to the controller as a track
    rows = ["t_s,x_m,y_m,sog_mps,cog_deg"] + [f"{t},{2300.0 - 1.4 * t},{-15.0},1.4,270" for t in range(0, 1801, 60)]
    (tmp_path / "feeder.csv").write_text("\n".join(rows) + "\n")
    d = copy.deepcopy(BASE)
    d["meta"]["duration_s"] = 1500.0
    d["traffic"] = [
        {"id": "F1", "kind": "track", "csv": "feeder.csv", "length_m": 80.0},
        {"id": "G1", "kind": "route", "waypoints": [[1700.0, -1400.0], [1700.0, 1400.0]], "speed_mps": 1.0, "length_m": 50.0},
    ]
    scn = scenario_from_dict(d, tmp_path / "s.toml")
    res, m = simulate_scenario(scn, "ppf-ata")
    recs = evaluate_encounters(res)
    assert "F1" in {r.traffic for r in recs}
    assert m["traffic_collisions"] == 0
    assert all(r.least_distance_m >= r.domain_m - 1.0 for r in recs), [(r.traffic, r.cls, r.least_distance_m) for r in recs]
    assert len(res.vessel("G1")["t_s"]) == res.steps  # the route vessel is logged every step


def test_fleet_arrays_leave_the_traffic_out(head_on):
    """The fleet's separation arrays (ITT metrics) hold the AGVs only, never a traffic vessel."""
    from waterborne.sim.metrics import fleet_arrays

    _scn, res, _m = head_on
    ids, _t, arrays = fleet_arrays(res)
    assert ids == ["A1"] and arrays["x_m"].shape[0] == 1


def test_report_marks_each_verdict_and_draws_the_encounters(head_on, tmp_path):
    """report.html lists every encounter with its verdict (a non-compliant row marked), the figures are written."""
    from dataclasses import replace

    from waterborne.report.encounters import plot_encounters, plot_traffic_map, write_traffic_report

    _scn, res, m = head_on
    recs = evaluate_encounters(res)
    bad = replace(recs[0], compliant=False, reason="give-way vessel turned to port (rule 14)")
    figs = [("map", plot_traffic_map(res, recs, tmp_path / "map.png")), ("distance", plot_encounters(res, recs, tmp_path / "d.png"))]
    assert all(p.is_file() and p.stat().st_size > 10_000 for _, p in figs)
    html = write_traffic_report(tmp_path, res, [recs[0], bad], m, figs).read_text()
    assert html.count("<tr class='ok'>") == 1 and html.count("<tr class='bad'>") == 1
    assert "turned to port (rule 14)" in html and html.count("data:image/png;base64") == 2

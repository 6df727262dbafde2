"""The two experiments of ch. 4.6 and the LOS comparison, end to end (issue 3 "must hold" list)."""

import math
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from waterborne.control.vessel.los import LOSController
from waterborne.control.vessel.ppf_ata import PPFATAController, corner_margin, make_controller
from waterborne.guidance.arrival import earliest_arrival_steps
from waterborne.guidance.path import PathFrames, wrap_angle
from waterborne.scenario import load_scenario
from waterborne.sim.harness import simulate
from waterborne.sim.metrics import run_metrics

pytestmark = pytest.mark.slow
ROOT = Path(__file__).resolve().parents[3]
_CACHE: dict = {}


def run(name: str, controller: str = "ppf-ata"):
    key = (name, controller)
    if key not in _CACHE:
        scn = load_scenario(ROOT / "scenarios" / f"{name}.toml")
        ctrl = make_controller(scn) if controller == "ppf-ata" else LOSController()
        res = simulate(scn, ctrl)
        _CACHE[key] = (scn, res, run_metrics(res))
    return _CACHE[key]


def _arrival(m):
    return m["vessels"]["V1"]["arrival_time_s"]


def test_experiment_1_arrives_inside_the_window():
    """Exp. 1 (t_r = 2510 s feasible): arrival in [t_r, t_r + Δt] = [2510, 2677] s (thesis 2518 s)."""
    scn, res, m = run("ch4_exp1")
    task = scn.tasks[0]
    arr = _arrival(m)
    assert arr is not None
    assert task.preferred_arrival_s - scn.sampling_time_s <= arr <= task.preferred_arrival_s + task.delay_tolerance_s


def test_experiment_2_arrives_as_early_as_the_speed_limit_allows():
    """Exp. 2 (t_r = 1673 s infeasible): not before the earliest step u_max allows, not after t_r + Δt (thesis 1774 s).

    The higher level's reference covers at most T_s(v₀/2 + (T − ½) u_max) in T steps
    (guidance.arrival), so from rest it cannot reach s_tf = 2844.6 m before T = 204 steps.
    """
    scn, res, m = run("ch4_exp2")
    task = scn.tasks[0]
    ts = scn.sampling_time_s
    u_max = float(scn.vessel_type.limits.nu_max[0])
    t_min = earliest_arrival_steps(0.0, 0.0, 2844.6, ts, u_max) * ts
    arr = _arrival(m)
    assert arr is not None
    rows = res.vessel("V1")
    assert rows["arrival_time_planned_s"][0] == pytest.approx(t_min)
    # within the arrival tolerance of the end the vessel may be up to tol / u_max ahead of the reference
    tol = scn.fleet.arrival_tolerance_m
    assert t_min - tol / u_max - ts <= arr <= task.preferred_arrival_s + task.delay_tolerance_s
    # the planned arrival is never earlier than the closed-form bound from the lower level's state
    assert np.all(rows["arrival_time_planned_s"] >= t_min - 1e-6)


@pytest.mark.parametrize("name", ["ch4_exp1", "ch4_exp2"])
def test_hull_centre_stays_outside_the_enlarged_obstacles(name):
    """At every step the hull centre is outside each obstacle enlarged by d_s = u_max T_s/(2√2)."""
    scn, res, m = run(name)
    d_s = corner_margin(float(scn.vessel_type.limits.nu_max[0]), scn.sampling_time_s)
    rows = res.vessel("V1")
    pts = np.column_stack([rows["x_m"], rows["y_m"]])
    for ob in scn.obstacles:
        assert np.min(ob.inflated(d_s).signed_distance(pts)) >= 0.0


@pytest.mark.parametrize("name", ["ch4_exp1", "ch4_exp2"])
def test_no_limit_is_violated(name):
    """ν and the commanded τ stay in their boxes (3.3), (4.29e)–(4.29f) at every step."""
    scn, res, m = run(name)
    assert m["vessels"]["V1"]["constraint_violations"] == 0


@pytest.mark.parametrize("name", ["ch4_exp1", "ch4_exp2"])
def test_every_step_is_solved_exactly(name):
    """No step ends in recovery or at the obstacle search's node limit, and none falls back to OSQP:
    every applied plan is the proven optimum of its step's MIQP (issue item 5)."""
    scn, res, m = run(name)
    texts = [e for _, e in res.events]
    assert res.recoveries == 0
    assert not any("node limit" in e for e in texts)
    rows = res.vessel("V1")
    assert np.all(rows["qp_fallbacks"] == 0)
    assert np.max(rows["qps"]) > 20  # the obstacle search did branch (the runs pass two obstacles)


@pytest.mark.parametrize("name", ["ch4_exp1", "ch4_exp2"])
def test_berthing_heading_is_reached(name):
    """At arrival the heading is the last segment's (waypoint 3 → Euromax) within 2°, and the vessel is slow."""
    scn, res, m = run(name)
    rows = res.vessel("V1")
    last = float(scn.tasks[0].route.headings[-1])
    assert abs(wrap_angle(rows["psi_rad"][-1] - last)) < math.radians(2.0)
    assert math.hypot(rows["u_mps"][-1], rows["v_mps"][-1]) <= 0.25


def outside_overshoots(scn, rows) -> list[float]:
    """Largest excursion to the outside of each turn within 100 m after each intermediate waypoint, metres."""
    fr = PathFrames.from_route(scn.tasks[0].route)
    xy = np.column_stack([rows["x_m"], rows["y_m"]])
    out = []
    for j in range(1, fr.n_segments):
        turn = wrap_angle(fr.headings[j] - fr.headings[j - 1])
        p = fr.to_frame(xy, j)
        near = (p[:, 0] >= 0.0) & (p[:, 0] <= 100.0) & (np.abs(p[:, 1]) < 200.0)
        out.append(float(max(0.0, np.max(-np.sign(turn) * p[near, 1])) if np.any(near) else np.nan))
    return out


@pytest.mark.parametrize("name", ["ch4_route", "ch4_exp1", "ch4_exp2"])
def test_no_overshoot_at_the_switches(name):
    """Outside overshoot within 100 m after each of the three waypoints ≤ the run's mean |cross-track|
    and ≤ 5 cm (measured 0–1 cm; 1.4–3.4 m without the outside-excursion rows)."""
    scn, res, m = run(name)
    over = outside_overshoots(scn, res.vessel("V1"))
    assert len(over) == 3 and not any(np.isnan(over))
    assert max(over) <= m["vessels"]["V1"]["mean_cross_track_m"]
    assert max(over) <= 0.05


def test_without_the_outside_rows_the_printed_formulation_overshoots():
    """With overshoot_window_m = 0 ((4.27)–(4.29) as printed) the vessel crosses to the outside of the
    59° turn at waypoint 1 by more than a metre: the rows, not the weights, remove the overshoot."""
    scn = load_scenario(ROOT / "scenarios" / "ch4_route.toml")
    ctrl = PPFATAController(replace(scn.controller.ppf_ata, overshoot_window_m=0.0))
    res = simulate(scn, ctrl)
    over = outside_overshoots(scn, res.vessel("V1"))
    assert over[0] > 1.0


def test_ppf_ata_beats_los_on_overshoot_and_arrival():
    """ch4_route (no obstacles, t_r = 2510 s): smaller worst deviation after the switches (metrics.json
    max_overshoot_m, either side) and an arrival closer to t_r than LOS."""
    _, _, mp = run("ch4_route")
    _, _, ml = run("ch4_route", "los")
    p, l = mp["vessels"]["V1"], ml["vessels"]["V1"]
    assert p["max_overshoot_m"] < l["max_overshoot_m"]
    assert abs(p["arrival_time_s"] - 2510.0) <= abs(l["arrival_time_s"] - 2510.0)

"""The thesis's scenarios shipped as data files: they load, carry the thesis's numbers, and the packaged copies match."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from scipy.optimize import brentq

from waterborne.scenario import default_scenario_path, load_scenario, packaged_scenario, packaged_scenarios, validate_file

REPO = Path(__file__).resolve().parents[2]
SCENARIOS = REPO / "scenarios"
NAMES = ["ch4_route", "ch4_exp1", "ch4_exp2", "ch5_five_vessels", "ch6_three_vessels", "ch7_itt"]


@pytest.mark.parametrize("name", NAMES)
def test_shipped_scenario_validates(name):
    """Each scenario in scenarios/ validates with no problem and loads."""
    path = SCENARIOS / f"{name}.toml"
    assert validate_file(path) == []
    assert load_scenario(path).name == name


def test_packaged_copies_are_identical():
    """scenarios/*.toml (the source) and the packaged copies under src/waterborne/data/scenarios are byte-identical."""
    repo_files = sorted(p.name for p in SCENARIOS.glob("*.toml"))
    assert sorted(f"{n}.toml" for n in packaged_scenarios()) == repo_files
    for n in repo_files:
        assert packaged_scenario(n).read_bytes() == (SCENARIOS / n).read_bytes(), n


def test_default_scenario_is_ch7():
    """default_scenario_path() is the packaged ch. 7 scenario and it loads."""
    p = default_scenario_path()
    assert p.name == "ch7_itt.toml" and p.is_file()
    assert load_scenario(p).requests


def test_ch4_route_numbers():
    """ch4: Table 4.1 route 2844.6 m, x0 = (70, 0, pi) at rest, T_s = sqrt(70) s, 4.6 limits scaled, t_r and delta_t."""
    scn = load_scenario(SCENARIOS / "ch4_route.toml")
    (task,) = scn.tasks
    assert task.route.length == pytest.approx(2844.6, abs=0.5)
    np.testing.assert_allclose(scn.vessels[0].initial_state, [70.0, 0.0, math.pi, 0.0, 0.0, 0.0])
    assert scn.sampling_time_s == pytest.approx(8.3666, abs=1e-4)
    lim = scn.vessel_type.limits
    np.testing.assert_allclose(lim.tau_max, [686_000.0, 686_000.0, 36_015_000.0])
    np.testing.assert_allclose(-lim.tau_min, [686_000.0, 686_000.0, 36_015_000.0])
    assert lim.nu_max[0] == pytest.approx(1.67, abs=0.005) and lim.nu_max[1] == pytest.approx(0.84, abs=0.005)
    assert (task.preferred_arrival_s, task.delay_tolerance_s) == (2510.0, 167.0)
    assert task.final_heading_rad == pytest.approx(3.04, abs=1e-5)
    assert scn.obstacles == ()
    assert scn.vessel_type.length_m == pytest.approx(1.255 * 70)


@pytest.mark.parametrize("name,t_r", [("ch4_exp1", 2510.0), ("ch4_exp2", 1673.0)])
def test_ch4_obstacles_half_way_along_segments_1_and_3(name, t_r):
    """ch4 experiments: the two obstacles sit at the mid-points of segments 1 and 3, on the path and aligned with it."""
    scn = load_scenario(SCENARIOS / f"{name}.toml")
    route = scn.tasks[0].route
    assert scn.tasks[0].preferred_arrival_s == t_r
    assert len(scn.obstacles) == 2
    for obs, seg in zip(scn.obstacles, (0, 2)):
        s, e, j = route.project(obs.center)
        assert j == seg
        assert s - route.cumulative[seg] == pytest.approx(route.segment_lengths[seg] / 2, abs=0.5)
        assert abs(e) < 0.5
        assert obs.heading_rad == pytest.approx(route.headings[seg], abs=1e-5)
        # the path passes through the obstacle: the vessel must leave it
        assert obs.contains(route.point_at(route.cumulative[seg] + route.segment_lengths[seg] / 2))


def test_ch5_table_5_1():
    """ch5: five straight tasks of Table 5.1 with their arrival times, T_s = 0.5 s model, vessels at their origin berths."""
    scn = load_scenario(SCENARIOS / "ch5_five_vessels.toml")
    table = {
        "V1": ((0, 0), (411, 417), 460.0),
        "V2": ((411, 417), (0, 0), 418.0),
        "V3": ((-50, 359), (420, 52), 376.0),
        "V4": ((1665, 236), (441, 732), 920.0),
        "V5": ((1121, 1144), (1095, 149), 627.0),
    }
    assert scn.sampling_time_model_s == pytest.approx(0.5)
    for t in scn.tasks:
        a, b, arr = table[t.vessel]
        np.testing.assert_allclose(t.route.waypoints, [a, b])
        assert t.preferred_arrival_s == arr and t.departure_s == 0.0
        x0 = scn.vessel(t.vessel).initial_state
        np.testing.assert_allclose(x0[:2], a)
        assert x0[2] == pytest.approx(t.route.headings[0])
        # feasible at the surge limit
        assert t.route.length / (arr - t.departure_s) < scn.vessel_type.limits.nu_max[0]
    assert scn.controller.fast_admm.admm.j_max == 1000


def test_ch6_table_6_1_and_disturbance():
    """ch6: Table 6.1 (all arrive at 401 s), b_bar = 343,000 N with a positive std, T_s = 0.6 s model, 6.5 limits."""
    scn = load_scenario(SCENARIOS / "ch6_three_vessels.toml")
    assert [t.preferred_arrival_s for t in scn.tasks] == [401.0, 401.0, 401.0]
    assert scn.environment.force_N == 343_000.0 and scn.environment.force_std_N > 0
    assert scn.sampling_time_model_s == pytest.approx(0.6)
    lim = scn.vessel_type.limits
    assert (lim.nu_min[0], lim.nu_max[0]) == (-0.5, 1.8)
    np.testing.assert_allclose(lim.tau_max, [1_372_000.0, 1_372_000.0, 72_030_000.0])
    assert scn.controller.rdmpc.horizon == 7


TABLE_7_1 = [
    ("1", "5", "2", 125, 1865, 2),
    ("2", "1", "3", 690, 1155, 2),
    ("3", "1", "4", 700, 1485, 1),
    ("4", "6", "2", 725, 1535, 2),
    ("5", "6", "1", 1230, 1755, 2),
    ("6", "2", "3", 1345, 1750, 2),
    ("7", "1", "4", 1640, 2085, 1),
]


def test_ch7_table_7_1_exactly():
    """ch7: the seven requests of Table 7.1, 12 TEU in all, Q = 4, m_c = 24 t, t_s = 120 s, T = 60 s, c1..c9 of 7.5."""
    scn = load_scenario(SCENARIOS / "ch7_itt.toml")
    got = [(r.id, r.origin, r.destination, r.release_s, r.due_s, r.volume_teu) for r in scn.requests]
    assert got == TABLE_7_1
    assert sum(r.volume_teu for r in scn.requests) == 12
    st = scn.scheduling
    assert (st.capacity_teu, st.service_time_s, st.berth_interval_s) == (4.0, 120.0, 60.0)
    assert scn.vessel_type.container_mass_kg == 24_000.0
    assert (st.speed_min_mps, st.speed_max_mps) == (2.57, 6.68)
    assert all(2.57 <= u <= 6.68 for u in st.speed_levels_mps)
    assert st.weights == {"c1": 1e4, "c2": 1e-2, "c3": 1e2, "c4": 1e3, "c5": 1e8, "c6": 1e8, "c7": 100.0, "c8": 100.0, "c9": 1.0}
    assert [v.start_berth for v in scn.vessels] == ["1", "1", "1"]
    assert sorted(scn.berths) == ["1", "2", "3", "4", "5", "6"]
    np.testing.assert_allclose(scn.berths["1"].position, [0.0, 0.0], atol=1e-9)


def test_ch7_network_lanes_and_windows():
    """ch7: a lane joins every berth pair, starting and ending at the berths, and each request alone fits its window at u_max."""
    scn = load_scenario(SCENARIOS / "ch7_itt.toml")
    ids = sorted(scn.berths)
    assert len(scn.lanes) == 15
    for (a, b), lane in scn.lanes.items():
        np.testing.assert_allclose(lane.start, scn.berths[a].position)
        np.testing.assert_allclose(lane.end, scn.berths[b].position)
        # a lane is never shorter than the straight line
        assert lane.length >= np.hypot(*(scn.berths[a].position - scn.berths[b].position)) - 1e-9
    d = scn.distance_matrix(ids)
    np.testing.assert_allclose(d, d.T)
    u_max = scn.scheduling.speed_max_mps
    s = scn.scheduling.service_time_s
    for r in scn.requests:
        travel = d[ids.index(r.origin), ids.index(r.destination)] / u_max
        assert r.release_s + 2 * s + travel <= r.due_s, r.id


def test_ch7_top_speed_reachable():
    """ch7: the surge force limit drives the full-scale hull past 6.68 m/s (root of the surge damping polynomial)."""
    scn = load_scenario(SCENARIOS / "ch7_itt.toml")
    p = scn.vessel_type.params.with_cargo(4, scn.vessel_type.container_mass_kg)
    tau = scn.vessel_type.limits.tau_max[0]

    def surge_balance(u):
        return tau + p.X_u * u + p.X_absu_u * abs(u) * u + p.X_uuu * u**3

    u_top = brentq(surge_balance, 0.0, 50.0)
    assert u_top > 6.68
    assert scn.vessel_type.limits.nu_max[0] >= 6.68


@pytest.mark.parametrize("name", ["ch4_exp1", "ch7_itt"])
def test_transformed_scenario_moves_everything(name):
    """Scenario.transformed rotates and shifts positions, routes, berths, lanes and obstacles, and turns every direction."""
    scn = load_scenario(SCENARIOS / f"{name}.toml")
    a, off = 0.7, np.array([100.0, -50.0])
    rot = np.array([[math.cos(a), -math.sin(a)], [math.sin(a), math.cos(a)]])
    t = scn.transformed(a, off)
    for v0, v1 in zip(scn.vessels, t.vessels):
        np.testing.assert_allclose(v1.initial_state[:2], rot @ v0.initial_state[:2] + off)
        assert v1.initial_state[2] == pytest.approx(v0.initial_state[2] + a)
        np.testing.assert_allclose(v1.initial_state[3:], v0.initial_state[3:])
    for t0, t1 in zip(scn.tasks, t.tasks):
        np.testing.assert_allclose(t1.route.waypoints, t0.route.waypoints @ rot.T + off)
        assert t1.route.length == pytest.approx(t0.route.length)
    for o0, o1 in zip(scn.obstacles, t.obstacles):
        np.testing.assert_allclose(o1.corners(), o0.corners() @ rot.T + off, atol=1e-9)
    for k in scn.berths:
        np.testing.assert_allclose(t.berths[k].position, rot @ scn.berths[k].position + off)
    ids = sorted(scn.berths)
    if ids:
        np.testing.assert_allclose(t.distance_matrix(ids), scn.distance_matrix(ids))
    assert t.environment.current_direction_rad == pytest.approx(scn.environment.current_direction_rad + a)
    assert t.origin is None


def test_los_run_of_rotated_scenario_is_the_rotated_run():
    """Whole stack frame check: the LOS run of ch4_route rotated by 1.1 rad and shifted is the rotated, shifted run."""
    from waterborne.sim.api import simulate_scenario

    scn = load_scenario(SCENARIOS / "ch4_route.toml")
    a, off = 1.1, np.array([500.0, -200.0])
    rot = np.array([[math.cos(a), -math.sin(a)], [math.sin(a), math.cos(a)]])
    r0, _ = simulate_scenario(scn, "los", duration_s=600.0)
    r1, _ = simulate_scenario(scn.transformed(a, off), "los", duration_s=600.0)
    v0, v1 = r0.vessel("V1"), r1.vessel("V1")
    p0 = np.column_stack([v0["x_m"], v0["y_m"]])
    p1 = np.column_stack([v1["x_m"], v1["y_m"]])
    assert len(p0) > 50
    assert np.max(np.hypot(*(p1 - (p0 @ rot.T + off)).T)) < 1e-6
    np.testing.assert_allclose(np.angle(np.exp(1j * (v1["psi_rad"] - v0["psi_rad"] - a))), 0.0, atol=1e-9)
    np.testing.assert_allclose(v1["u_mps"], v0["u_mps"], atol=1e-9)
    # and the vessel did move: the check is not trivially met at rest
    assert np.hypot(*(p0[-1] - p0[0])) > 300.0


def test_busy_port_is_what_its_generator_writes(tmp_path):
    """scenarios/ch7_busy_port.toml is exactly the output of the command in its header (so it can
    be regenerated), validates, and has the fleet and requests that header names."""
    import subprocess
    import sys

    path = SCENARIOS / "ch7_busy_port.toml"
    out = tmp_path / "busy.toml"
    subprocess.run([sys.executable, str(REPO / "bench" / "make_busy_port.py"), "--out", str(out)], check=True,
                   capture_output=True)
    assert out.read_text(encoding="utf-8") == path.read_text(encoding="utf-8")
    assert validate_file(path) == []
    scn = load_scenario(path)
    assert (len(scn.vessels), len(scn.requests)) == (6, 24)
    assert scn.scheduling.solver == "heuristic"

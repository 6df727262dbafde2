"""[[traffic]] entries and [colregs] (waterborne.scenario.traffic): reading, defaults, errors that name file, key and what was expected."""

import math

import numpy as np
import pytest
from traffic_fixtures import BASE, scenario

from waterborne.errors import ScenarioError
from waterborne.scenario import scenario_from_dict
from waterborne.scenario.traffic import ColregsSettings, traffic_hull
from waterborne.sim.traffic import TrafficPlant


def _problems(traffic, colregs=None, source="s.toml"):
    d = dict(BASE, traffic=traffic)
    if colregs is not None:
        d["colregs"] = colregs
    with pytest.raises(ScenarioError) as ei:
        scenario_from_dict(d, source)
    return str(ei.value)


def test_constant_entry_is_read_in_si_with_nautical_course():
    """course_deg 270 (west, nautical) becomes π rad from east; the length defaults to the AGV's hull."""
    scn = scenario([{"id": "T1", "kind": "constant", "position": [500.0, 10.0], "course_deg": 270.0, "speed_mps": 2.0}])
    (tv,) = scn.traffic.vessels
    assert tv.kind == "constant" and tv.speed_mps == 2.0
    assert math.isclose(abs(tv.course_rad), math.pi, abs_tol=1e-12)
    assert tv.length_m == pytest.approx(scn.vessel_type.length_m)
    assert scn.traffic.colregs == ColregsSettings()


def test_colregs_table_overrides_defaults():
    """A [colregs] key sets its field, the others keep their documented defaults."""
    scn = scenario([{"id": "T1", "kind": "constant", "position": [500.0, 0.0], "course_deg": 270.0, "speed_mps": 1.0}],
                   colregs={"domain_m": 250.0, "action_range_m": 900.0})
    c = scn.traffic.colregs
    assert c.domain(88, 80) == 250.0 and c.action_range_m == 900.0 and c.head_on_deg == ColregsSettings().head_on_deg
    assert ColregsSettings().domain(88.0, 80.0) == pytest.approx(168.0)


@pytest.mark.parametrize("entry,key,expected", [
    ({"id": "T1", "position": [0, 0], "course_deg": 0, "speed_mps": 1}, "traffic[0] (id 'T1').kind", "expected one of"),
    ({"id": "T1", "kind": "ferry", "position": [0, 0]}, "traffic[0] (id 'T1').kind", "'constant', 'route', 'track'"),
    ({"id": "T1", "kind": "constant", "course_deg": 0, "speed_mps": 1}, "traffic[0] (id 'T1').position", "position = [x, y]"),
    ({"id": "T1", "kind": "constant", "position": [0, 0], "speed_mps": 1}, "traffic[0] (id 'T1').course_deg", "expected a number"),
    ({"id": "T1", "kind": "route", "waypoints": [[0, 0]], "speed_mps": 1}, "traffic[0] (id 'T1').waypoints", "at least two"),
    ({"id": "T1", "kind": "route", "speed_mps": 1}, "traffic[0] (id 'T1').waypoints", "expected waypoints"),
    ({"id": "T1", "kind": "constant", "position": [0, 0], "course_deg": 0, "speed_mps": -1}, "traffic[0] (id 'T1').speed_mps", ">= 0"),
    ({"id": "T1", "kind": "constant", "position": [0, 0], "course_deg": 0, "speed_mps": 1, "csv": "a.csv"}, "traffic[0] (id 'T1').csv", "not used by kind 'constant'"),
    ({"id": "A1", "kind": "constant", "position": [0, 0], "course_deg": 0, "speed_mps": 1}, "traffic[0].id", "duplicate id 'A1'"),
    ({"id": "T1", "kind": "constant", "position": [0, 0], "course_deg": 0, "speed_mps": 1, "colour": 2}, "traffic[0].colour", "unknown key"),
])
def test_bad_entries_name_file_key_and_expectation(entry, key, expected):
    """Each bad [[traffic]] entry is refused with 'FILE: KEY: ... expected ...'."""
    msg = _problems([entry])
    assert f"s.toml: {key}:" in msg and expected in msg, msg


def test_bad_colregs_value_is_reported():
    """A negative domain in [colregs] names the table and the expectation."""
    msg = _problems([], colregs={"domain_m": -5.0})
    assert "s.toml: colregs.domain_m:" in msg and ">= 0" in msg


def _write(tmp_path, text, name="track.csv"):
    p = tmp_path / name
    p.write_text(text)
    (tmp_path / "s.toml").write_text("")
    return p


def test_track_csv_is_read_and_interpolated(tmp_path):
    """x/y, sog in knots and nautical cog: the midpoint is interpolated, speed in m/s, course from east."""
    _write(tmp_path, "t_s,x_m,y_m,sog_kn,cog_deg\n0,0,0,2,90\n100,200,0,4,90\n200,200,200,4,0\n")
    scn = scenario_from_dict(dict(BASE, traffic=[{"id": "T1", "kind": "track", "csv": "track.csv"}]), tmp_path / "s.toml")
    tr = scn.traffic.vessels[0].track
    p, u, chi = tr.state_at(50.0)
    assert np.allclose(p, [100.0, 0.0]) and u == pytest.approx(3 * 0.514444) and chi == pytest.approx(0.0)
    p, u, chi = tr.state_at(150.0)
    assert np.allclose(p, [200.0, 100.0]) and chi == pytest.approx(math.pi / 4)  # halfway through the turn east → north
    p, _, _ = tr.state_at(300.0)  # dead reckoning after the last record: north at 4 kn
    assert np.allclose(p, [200.0, 200.0 + 100 * 4 * 0.514444])


def test_track_csv_in_lat_lon_needs_an_origin_and_is_placed_in_the_local_frame(tmp_path):
    """lat/lon records go through the scenario's [origin]; 0.001° north is about 111 m."""
    _write(tmp_path, "t_s,lat_deg,lon_deg,sog_mps,cog_deg\n0,51.95,4.04,1,0\n60,51.951,4.04,1,0\n")
    d = dict(BASE, origin={"lat_deg": 51.95, "lon_deg": 4.04}, traffic=[{"id": "T1", "kind": "track", "csv": "track.csv"}])
    tr = scenario_from_dict(d, tmp_path / "s.toml").traffic.vessels[0].track
    assert tr.xy[1, 0] == pytest.approx(0.0, abs=0.5) and tr.xy[1, 1] == pytest.approx(111.2, abs=1.0)


@pytest.mark.parametrize("text,expected", [
    ("t_s,x_m,y_m,cog_deg\n0,0,0,0\n1,1,1,0\n", "missing column(s) sog_mps or sog_kn"),
    ("t_s,x_m,y_m,sog_mps,cog_deg\n0,0,0,1,0\n", "1 record(s)"),
    ("t_s,x_m,y_m,sog_mps,cog_deg\n0,0,0,1,0\n0,1,1,1,0\n", "expected increasing times"),
    ("t_s,x_m,y_m,sog_mps,cog_deg\n0,0,0,1,0\n1,abc,1,1,0\n", "column x_m: 'abc'; expected a number"),
])
def test_bad_track_csv_names_file_and_column(tmp_path, text, expected):
    """A broken track file is refused naming the entry's csv key, the file and what was expected."""
    _write(tmp_path, text)
    with pytest.raises(ScenarioError) as ei:
        scenario_from_dict(dict(BASE, traffic=[{"id": "T1", "kind": "track", "csv": "track.csv"}]), tmp_path / "s.toml")
    msg = str(ei.value)
    assert "traffic[0] (id 'T1').csv" in msg and "track.csv" in msg and expected in msg, msg


def test_missing_track_file(tmp_path):
    """A csv that does not exist: 'not found' with the expected columns."""
    (tmp_path / "s.toml").write_text("")
    with pytest.raises(ScenarioError, match="not found; expected a CSV with columns t_s"):
        scenario_from_dict(dict(BASE, traffic=[{"id": "T1", "kind": "track", "csv": "nope.csv"}]), tmp_path / "s.toml")


def test_traffic_hull_is_the_csii_at_its_own_length():
    """A 2× longer hull is the same ship Froude-scaled: speed limit × √2, force limits × 8."""
    scn = scenario()
    vt = scn.vessel_type
    big = traffic_hull(2 * vt.length_m, vt.limits, scn.scale)
    assert big.params.length == pytest.approx(2 * vt.length_m)
    assert big.limits.nu_max[0] == pytest.approx(math.sqrt(2) * vt.limits.nu_max[0])
    assert big.limits.tau_max[0] == pytest.approx(8 * vt.limits.tau_max[0])
    assert big.params.m == pytest.approx(8 * vt.params.m)


def test_plant_moves_constant_and_route_traffic():
    """Constant: p₀ + U t (cos χ, sin χ); route: its LOS pilot brings it along the polyline to the end."""
    scn = scenario([
        {"id": "C", "kind": "constant", "position": [0.0, 500.0], "course_deg": 90.0, "speed_mps": 2.0, "departure_s": 100.0},
        {"id": "R", "kind": "route", "waypoints": [[0.0, -300.0], [600.0, -300.0], [600.0, 300.0]], "speed_mps": 1.2, "length_m": 60.0},
    ])
    plant = TrafficPlant(scn)
    c, r = scn.traffic.vessels
    assert not plant.present(c, 50.0) and plant.present(c, 100.0)
    assert np.allclose(plant.state(c, 300.0)[:2], [400.0, 500.0])
    t = 0.0
    worst = 0.0
    while t < 1800.0:
        plant.step(t)
        t += plant.ts
        x = plant.state(r, t)
        worst = max(worst, abs(r.route.project(x[:2])[1]))
    assert np.hypot(*(x[:2] - [600.0, 300.0])) < 150.0  # reached the last leg's end
    assert worst < 60.0  # followed its route (LOS on its own 60 m hull)

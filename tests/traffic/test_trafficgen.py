"""DNV's trafficgen as a library: the standard encounter set run against PPF-ATA, and situations in and out of its JSON."""

import logging

import numpy as np
import pytest
from traffic_fixtures import BASE

trafficgen = pytest.importorskip("trafficgen")

from waterborne.scenario import scenario_from_dict  # noqa: E402
from waterborne.scenario.trafficgen_io import (  # noqa: E402
    ENCOUNTER_TYPES, read_situation, scenario_to_situation, situation_to_scenario_dict, standard_situations, write_situation,
)
from waterborne.sim.api import simulate_scenario  # noqa: E402
from waterborne.sim.encounters import evaluate_encounters  # noqa: E402

logging.getLogger("trafficgen").setLevel(logging.WARNING)

#: trafficgen's type → the class our classifier must find for own-ship
EXPECTED_CLASS = {"head-on": "head-on", "overtaking-give-way": "overtaking", "overtaking-stand-on": "overtaken",
                  "crossing-give-way": "crossing-give-way", "crossing-stand-on": "crossing-stand-on"}


@pytest.fixture(scope="module")
def situations():
    return standard_situations()


def test_the_standard_set_has_one_target_per_type_and_is_reproducible(situations):
    """Five situations, one per trafficgen encounter type, the same for the same seed."""
    assert [s.title for s in situations] == list(ENCOUNTER_TYPES)
    assert all(len(s.target_ships) == 1 for s in situations)
    again = standard_situations()
    a = [(t.initial.position.lat, t.initial.position.lon, t.initial.sog) for s in situations for t in s.target_ships]
    b = [(t.initial.position.lat, t.initial.position.lon, t.initial.sog) for s in again for t in s.target_ships]
    assert a == b


@pytest.mark.parametrize("i", range(len(ENCOUNTER_TYPES)))
def test_ppf_ata_passes_clear_and_compliant_on_each_standard_encounter(situations, i):
    """On each trafficgen situation own-ship classifies the type trafficgen made, passes outside the domain, is compliant."""
    sit = situations[i]
    scn = scenario_from_dict(situation_to_scenario_dict(sit, BASE), f"<trafficgen {sit.title}>")
    res, m = simulate_scenario(scn, "ppf-ata")
    recs = evaluate_encounters(res)
    assert recs, "no encounter found"
    assert recs[0].cls == EXPECTED_CLASS[sit.title]
    assert m["traffic_collisions"] == 0
    dom = scn.traffic.colregs.domain(scn.vessel_type.length_m, scn.traffic.vessels[0].length_m)
    assert m["min_traffic_distance_m"] >= dom - 1.0  # the domain, within the plant's linearisation error
    assert all(r.compliant for r in recs), [r.reason for r in recs]


def test_json_round_trip_keeps_the_traffic(tmp_path, situations):
    """scenario → trafficgen JSON → scenario: positions within 1 m, course within 0.01°, speed within 1 mm/s."""
    scn = scenario_from_dict(situation_to_scenario_dict(situations[0], BASE), "<head-on>")
    p = write_situation(scenario_to_situation(scn), tmp_path / "situation.json")
    back = scenario_from_dict(situation_to_scenario_dict(read_situation(p), BASE), "<back>")
    a, b = scn.traffic.vessels[0], back.traffic.vessels[0]
    assert np.allclose(a.start, b.start, atol=1.0)
    assert abs(a.course_rad - b.course_rad) < np.radians(0.01)
    assert abs(a.speed_mps - b.speed_mps) < 1e-3 and a.length_m == b.length_m
    assert np.allclose(scn.tasks[0].route.waypoints, back.tasks[0].route.waypoints, atol=1.0)


def test_trafficgen_own_writer_output_is_read(tmp_path, situations):
    """A file written by trafficgen itself (initial fields dropped, waypoints kept) gives the same traffic."""
    import copy

    from trafficgen.write_traffic_situation_to_file import write_traffic_situations_to_json_file
    from waterborne.scenario.trafficgen_io import KNOT

    # trafficgen's writer converts SI → maritime itself: hand it an SI copy (radians, m/s)
    si = copy.deepcopy(situations[3])
    for ship in [si.own_ship, *si.target_ships]:
        for pos in [ship.initial.position] + [w.position for w in ship.waypoints]:
            pos.lat, pos.lon = np.radians(pos.lat), np.radians(pos.lon)
        ship.initial.cog, ship.initial.heading = np.radians(ship.initial.cog), np.radians(ship.initial.heading)
        ship.initial.sog = ship.initial.sog * KNOT
        for w in ship.waypoints:
            if w.leg is not None and w.leg.sog is not None:
                w.leg.sog = w.leg.sog * KNOT
    write_traffic_situations_to_json_file([si], tmp_path)
    got = read_situation(tmp_path / "traffic_situation_01.json")
    a = scenario_from_dict(situation_to_scenario_dict(situations[3], BASE), "<a>").traffic.vessels[0]
    b = scenario_from_dict(situation_to_scenario_dict(got, BASE), "<b>").traffic.vessels[0]
    assert np.allclose(a.start, b.start, atol=2.0)
    assert abs(a.course_rad - b.course_rad) < np.radians(0.5)
    assert abs(a.speed_mps - b.speed_mps) < 0.06  # trafficgen writes speeds to 0.1 kn


def test_bad_json_names_the_file(tmp_path):
    """A file that is not a situation: the error names it and what was expected."""
    from waterborne.errors import WaterborneError

    p = tmp_path / "x.json"
    p.write_text('{"title": 3}')
    with pytest.raises(WaterborneError, match=r"x\.json: cannot read a traffic situation .*maritime-schema"):
        read_situation(p)


def test_cli_writes_the_set_and_a_scenario_runs_one_through_traffic_situation(tmp_path):
    """`waterborne traffic-encounters` writes five JSONs; [traffic_situation] json = FILE loads the target as traffic."""
    import copy

    from waterborne.cli import main

    assert main(["traffic-encounters", "--out", str(tmp_path / "enc")]) == 0
    files = sorted((tmp_path / "enc").glob("traffic_situation_*.json"))
    assert len(files) == 5
    d = copy.deepcopy(BASE)
    d["origin"] = {"lat_deg": 51.95, "lon_deg": 4.04}
    d["traffic_situation"] = {"json": str(files[0])}
    scn = scenario_from_dict(d, tmp_path / "s.toml")
    (tv,) = scn.traffic.vessels
    sit = read_situation(files[0])
    assert tv.kind == "constant" and tv.id == "TS1"
    assert tv.speed_mps == pytest.approx(sit.target_ships[0].initial.sog * 1852 / 3600)
    assert 1000.0 < float(np.hypot(*tv.start)) < 3000.0  # the head-on target starts ahead, 1–3 km off


def test_traffic_situation_needs_an_origin_and_a_file(tmp_path):
    """[traffic_situation] without [origin], or with a missing file: refused naming the key and what was expected."""
    from waterborne.errors import ScenarioError

    (tmp_path / "x.json").write_text("{}")
    d = dict(BASE, traffic_situation={"json": "x.json"})
    with pytest.raises(ScenarioError, match=r"traffic_situation\.json: .*expected \[origin\]"):
        scenario_from_dict(d, tmp_path / "s.toml")
    d = dict(BASE, origin={"lat_deg": 51.95, "lon_deg": 4.04}, traffic_situation={"json": "nope.json"})
    with pytest.raises(ScenarioError, match=r"traffic_situation\.json: file .*nope\.json' not found"):
        scenario_from_dict(d, tmp_path / "s.toml")


def test_simulate_exports_the_situation(tmp_path, situations):
    """A simulate run with traffic and an [origin] writes traffic/situation.json that reads back with the same target."""
    from waterborne.jobs.simulate import run_simulation

    scn = scenario_from_dict(situation_to_scenario_dict(situations[1], BASE), "<overtaking>")
    run_simulation(scn, "ppf-ata", out_dir=tmp_path, duration_s=100.0)
    back = read_situation(tmp_path / "traffic" / "situation.json")
    assert len(back.target_ships) == 1
    assert back.target_ships[0].initial.sog == pytest.approx(situations[1].target_ships[0].initial.sog, abs=1e-6)

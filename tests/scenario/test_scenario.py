"""Tests of waterborne.scenario: every kind of bad input gets its own clear message (file, key, expectation)."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from waterborne.errors import ScenarioError, WaterborneError
from waterborne.scenario import load_scenario, validate_file, validate_main

BASE = """
[meta]
name = "mini"
seed = 3
duration_s = 1000.0
sampling_time_model_s = 1.0

[origin]
lat_deg = 51.9578
lon_deg = 4.0417

[vessel_type]
capacity_teu = 4.0
container_mass_kg = 24000.0

[vessel_type.limits]
nu_min = [0.0, -1.0, -0.05]
nu_max = [5.0, 1.0, 0.05]
tau_min = [-1e6, -1e6, -5e7]
tau_max = [1e6, 1e6, 5e7]

[[berths]]
id = "A"
position = [0.0, 0.0]
[[berths]]
id = "B"
lat_deg = 51.9614
lon_deg = 4.0533

[[lanes]]
from = "A"
to = "B"
via = [[400.0, 300.0]]

[[vessels]]
id = "V1"
start_berth = "A"

[[tasks]]
vessel = "V1"
waypoints = [[0.0, 0.0], [100.0, 0.0], [100.0, 100.0]]
preferred_arrival_s = 500.0

[[requests]]
id = "1"
origin = "A"
destination = "B"
volume_teu = 2
release_s = 100.0
due_s = 900.0

[scheduling]
speed_levels_mps = [3.0, 5.0]
service_time_s = 120.0
"""


def write(tmp_path: Path, text: str, name: str = "s.toml") -> Path:
    p = tmp_path / name
    p.write_text(text)
    return p


def problems_of(tmp_path: Path, text: str) -> list[str]:
    return validate_file(write(tmp_path, text))


def only_problem(tmp_path: Path, text: str) -> str:
    probs = problems_of(tmp_path, text)
    assert len(probs) == 1, probs
    return probs[0]


def test_base_is_valid(tmp_path):
    """The hand-written minimal scenario loads, with Froude-scaled T_s, lat/lon berths and the lane."""
    scn = load_scenario(write(tmp_path, BASE))
    assert scn.sampling_time_s == pytest.approx(math.sqrt(70.0))
    assert scn.berths["B"].position == pytest.approx([797.35, 400.62], abs=0.05)
    assert scn.route_between("A", "B").length == pytest.approx(500.0 + math.hypot(397.35, 100.62), abs=0.1)
    assert scn.route_between("B", "A").waypoints[0] == pytest.approx(scn.berths["B"].position)
    np.testing.assert_allclose(scn.vessels[0].initial_state, [0.0, 0.0, 0.0, 0.0, 0.0, 0.0])
    assert scn.requests[0].origin == "A" and scn.scheduling.capacity_teu == 4.0


def test_announced_s(tmp_path):
    """A request's announcement time (issue 14): default 0, read when given, refused at or after
    its due time and below 0, with the key path."""
    assert load_scenario(write(tmp_path, BASE)).requests[0].announced_s == 0.0
    scn = load_scenario(write(tmp_path, BASE.replace("due_s = 900.0", "due_s = 900.0\nannounced_s = 250.0")))
    assert scn.requests[0].announced_s == 250.0
    msg = only_problem(tmp_path, BASE.replace("due_s = 900.0", "due_s = 900.0\nannounced_s = 900.0"))
    assert "requests[0] (id '1').announced_s" in msg and "expected announced_s < due_s" in msg
    msg = only_problem(tmp_path, BASE.replace("due_s = 900.0", "due_s = 900.0\nannounced_s = -5.0"))
    assert "requests[0] (id '1').announced_s" in msg


def test_unknown_berth(tmp_path):
    """A request naming a berth that does not exist: key path, the unknown id and the valid ones."""
    msg = only_problem(tmp_path, BASE.replace('destination = "B"', 'destination = "C"'))
    assert "requests[0] (id '1').destination" in msg and "unknown berth 'C'" in msg and "A, B" in msg
    assert str(tmp_path / "s.toml") in msg


def test_due_before_release(tmp_path):
    """A due time before the release time is named with its key and both times."""
    msg = only_problem(tmp_path, BASE.replace("due_s = 900.0", "due_s = 50.0"))
    assert "requests[0] (id '1').due_s" in msg
    assert "50 s is not after the release time 100 s" in msg and "expected due_s > release_s" in msg


def test_negative_volume(tmp_path):
    """A negative container volume is refused with the expectation of a positive TEU count."""
    msg = only_problem(tmp_path, BASE.replace("volume_teu = 2", "volume_teu = -1"))
    assert "requests[0] (id '1').volume_teu" in msg and "expected a positive number of TEU" in msg


def test_volume_over_capacity(tmp_path):
    """A request larger than the vessel capacity is refused (requests are not split)."""
    msg = only_problem(tmp_path, BASE.replace("volume_teu = 2", "volume_teu = 5"))
    assert "volume_teu" in msg and "exceeds the vessel capacity of 4 TEU" in msg


def test_nan_coordinates(tmp_path):
    """NaN in a berth position is reported as non-finite coordinates at that key."""
    msg = only_problem(tmp_path, BASE.replace("position = [0.0, 0.0]", "position = [nan, 0.0]"))
    assert "berths[0] (id 'A').position" in msg and "NaN or infinite coordinates" in msg


def test_missing_coordinates(tmp_path):
    """A berth with neither position nor lat/lon is reported as missing coordinates."""
    msg = only_problem(tmp_path, BASE.replace('id = "A"\nposition = [0.0, 0.0]', 'id = "A"'))
    assert "berths[0] (id 'A').position" in msg and "missing coordinates" in msg


def test_route_with_one_point(tmp_path):
    """A task route of a single waypoint: the route key and 'at least two waypoints'."""
    msg = only_problem(tmp_path, BASE.replace("waypoints = [[0.0, 0.0], [100.0, 0.0], [100.0, 100.0]]", "waypoints = [[0.0, 0.0]]"))
    assert "tasks[0].waypoints" in msg and "expected at least two waypoints" in msg


def test_non_positive_sampling_time(tmp_path):
    """A zero sampling time is refused at meta.sampling_time_model_s."""
    msg = only_problem(tmp_path, BASE.replace("sampling_time_model_s = 1.0", "sampling_time_model_s = 0.0"))
    assert "meta.sampling_time_model_s" in msg and "expected a positive number, got 0" in msg


def test_missing_sampling_time(tmp_path):
    """No sampling time at all is reported under meta."""
    msg = only_problem(tmp_path, BASE.replace("sampling_time_model_s = 1.0\n", ""))
    assert "meta.sampling_time_s" in msg and "missing" in msg


def test_unknown_key_suggests_closest(tmp_path):
    """A typo in a key is reported with the closest valid key (difflib)."""
    msg = only_problem(tmp_path, BASE.replace("release_s = 100.0", "relase_s = 100.0\nrelease_s = 100.0"))
    assert "requests[0] (id '1').relase_s" in msg and "did you mean 'release_s'?" in msg


def test_unknown_section_suggests_closest(tmp_path):
    """A typo in a section name is reported with the closest section."""
    msg = only_problem(tmp_path, BASE + "\n[enviroment]\ncurrent_speed_mps = 0.1\n")
    assert "unknown section 'enviroment'" in msg and "did you mean 'environment'?" in msg


def test_wrong_type(tmp_path):
    """A string where a number belongs names the key, the expected type and what was found."""
    msg = only_problem(tmp_path, BASE.replace("service_time_s = 120.0", 'service_time_s = "120"'))
    assert "scheduling.service_time_s" in msg and "expected a number, got string '120'" in msg


def test_boolean_is_not_a_number(tmp_path):
    """TOML true is not accepted as a number (Python bool is an int)."""
    msg = only_problem(tmp_path, BASE.replace("duration_s = 1000.0", "duration_s = true"))
    assert "meta.duration_s" in msg and "expected a number, got boolean True" in msg


def test_all_problems_are_collected(tmp_path):
    """Several independent mistakes are all listed in one ScenarioError, each naming the file."""
    text = (
        BASE.replace("due_s = 900.0", "due_s = 50.0")
        .replace('destination = "B"', 'destination = "Z"')
        .replace("sampling_time_model_s = 1.0", "sampling_time_model_s = -2.0")
        .replace("waypoints = [[0.0, 0.0], [100.0, 0.0], [100.0, 100.0]]", "waypoints = [[0.0, 0.0]]")
    )
    p = write(tmp_path, text)
    with pytest.raises(ScenarioError) as info:
        load_scenario(p)
    err = info.value
    assert isinstance(err, WaterborneError)
    assert len(err.problems) == 4
    assert all(p.name in m for m in err.problems)
    keys = ["due_s", "destination", "sampling_time_model_s", "tasks[0].waypoints"]
    for k in keys:
        assert any(k in m for m in err.problems), k


def test_latlon_without_origin(tmp_path):
    """A berth given in lat/lon in a file without [origin] asks for the origin."""
    text = BASE.replace("[origin]\nlat_deg = 51.9578\nlon_deg = 4.0417\n", "")
    msg = only_problem(tmp_path, text)
    assert "berths[1] (id 'B').lat_deg" in msg and "expected [origin]" in msg


def test_unknown_vessel_in_task(tmp_path):
    """A task for a vessel that is not declared is reported with the closest id."""
    msg = only_problem(tmp_path, BASE.replace('vessel = "V1"', 'vessel = "V2"'))
    assert "tasks[0].vessel" in msg and "unknown vessel 'V2'" in msg and "did you mean 'V1'?" in msg


def test_unknown_junction_in_lane(tmp_path):
    """A lane passing a junction name that is not defined is reported."""
    msg = only_problem(tmp_path, BASE.replace("via = [[400.0, 300.0]]", 'via = ["J9"]'))
    assert "lanes[0].via[0]" in msg and "unknown junction 'J9'" in msg


def test_limits_min_above_max(tmp_path):
    """A lower limit above the upper one is named with its component."""
    msg = only_problem(tmp_path, BASE.replace("nu_min = [0.0, -1.0, -0.05]", "nu_min = [6.0, -1.0, -0.05]"))
    assert "vessel_type.limits.nu_min" in msg and "expected nu_min <= nu_max" in msg


def test_duplicate_ids(tmp_path):
    """Two berths with the same id are refused."""
    text = BASE + '\n[[berths]]\nid = "A"\nposition = [5.0, 5.0]\n'
    msg = only_problem(tmp_path, text)
    assert "berths[2].id" in msg and "duplicate berth id 'A'" in msg


def test_not_toml(tmp_path):
    """A file that is not TOML gives one problem naming the file and the parse error."""
    probs = problems_of(tmp_path, "[meta\nname = 1")
    assert len(probs) == 1 and "not valid TOML" in probs[0]


def test_missing_file(tmp_path):
    """A missing file is a ScenarioError, not an OSError."""
    with pytest.raises(ScenarioError, match="cannot read"):
        load_scenario(tmp_path / "nope.toml")


def test_model_scale_limits_are_froude_scaled(tmp_path):
    """limits_model is converted with FroudeScale: 2 N -> 686,000 N, 1.5 N m -> 36,015,000 N m, 0.2 m/s -> 1.673 m/s."""
    text = BASE.replace("[vessel_type.limits]", "[vessel_type.limits_model]").replace(
        "nu_min = [0.0, -1.0, -0.05]\nnu_max = [5.0, 1.0, 0.05]\ntau_min = [-1e6, -1e6, -5e7]\ntau_max = [1e6, 1e6, 5e7]",
        "nu_min = [0.0, -0.1, -0.2]\nnu_max = [0.2, 0.1, 0.2]\ntau_min = [-2.0, -2.0, -1.5]\ntau_max = [2.0, 2.0, 1.5]",
    )
    lim = load_scenario(write(tmp_path, text)).vessel_type.limits
    np.testing.assert_allclose(lim.tau_max, [686_000.0, 686_000.0, 36_015_000.0])
    np.testing.assert_allclose(lim.nu_max, [0.2 * math.sqrt(70), 0.1 * math.sqrt(70), 0.2 / math.sqrt(70)])


def test_overrides_unknown_parameter(tmp_path):
    """An override of a parameter that VesselParams does not have suggests the right name."""
    text = BASE.replace("[vessel_type.limits]", "[vessel_type.overrides]\nX_udott = -5.0\n\n[vessel_type.limits]")
    msg = only_problem(tmp_path, text)
    assert "vessel_type.overrides.X_udott" in msg and "did you mean 'X_udot'?" in msg


def test_overrides_apply_at_full_scale(tmp_path):
    """A full-scale override replaces that coefficient of the scaled Cybership II set."""
    text = BASE.replace("[vessel_type.limits]", "[vessel_type.overrides]\nm = 9.0e6\n\n[vessel_type.limits]")
    p = load_scenario(write(tmp_path, text)).vessel_type.params
    assert p.m == 9.0e6 and p.I_z == pytest.approx(1.76 * 70.0**5)


def test_validate_main_ok_and_problems(tmp_path, capsys):
    """validate_main prints 'ok' and returns 0 for a good file, lists problems and returns 1 for a bad one."""
    good = write(tmp_path, BASE, "good.toml")
    assert validate_main(good) == 0
    assert capsys.readouterr().out.strip() == "ok"
    bad = write(tmp_path, BASE.replace("due_s = 900.0", "due_s = 50.0"), "bad.toml")
    assert validate_main(bad) == 1
    out = capsys.readouterr().out
    assert "1 problem(s)" in out and "due_s" in out


def test_speed_levels_are_interval_midpoints(tmp_path):
    """speed_levels = n_u gives the mid-points of n_u equal intervals of [u_min, u_max] (7.3.3)."""
    text = BASE.replace("speed_levels_mps = [3.0, 5.0]", "speed_min_mps = 2.0\nspeed_max_mps = 6.0\nspeed_levels = 4")
    st = load_scenario(write(tmp_path, text)).scheduling
    assert st.speed_levels_mps == pytest.approx((2.5, 3.5, 4.5, 5.5))


def test_route_between_falls_back_to_straight_line(tmp_path):
    """Without a lane between two berths route_between is the straight line, and distance_matrix uses lane lengths."""
    text = BASE.replace('[[lanes]]\nfrom = "A"\nto = "B"\nvia = [[400.0, 300.0]]\n', "")
    scn = load_scenario(write(tmp_path, text))
    r = scn.route_between("A", "B")
    assert r.n_segments == 1 and r.length == pytest.approx(float(np.hypot(*scn.berths["B"].position)))
    with_lane = load_scenario(write(tmp_path, BASE, "lane.toml"))
    d = with_lane.distance_matrix(["A", "B"])
    assert d[0, 0] == 0.0 and d[0, 1] == d[1, 0] == pytest.approx(with_lane.lanes[("A", "B")].length)
    assert d[0, 1] > r.length


# ---------------------------------------------------------------------- robustness (hypothesis)
import copy  # noqa: E402
import tomllib  # noqa: E402

from hypothesis import HealthCheck, given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402

from waterborne.scenario import Scenario, scenario_from_dict  # noqa: E402

_leaf = st.one_of(
    st.integers(-10**6, 10**6),
    st.floats(allow_nan=True, allow_infinity=True),
    st.text(max_size=5),
    st.booleans(),
)
_value = st.recursive(_leaf, lambda kids: st.lists(kids, max_size=3) | st.dictionaries(st.text(max_size=4), kids, max_size=3), max_leaves=6)


def _paths(obj, prefix=()):
    yield prefix
    if isinstance(obj, dict):
        for k, v in obj.items():
            yield from _paths(v, prefix + (k,))
    elif isinstance(obj, list):
        for i, v in enumerate(obj):
            yield from _paths(v, prefix + (i,))


BASE_DICT = tomllib.loads(BASE)
BASE_PATHS = [p for p in _paths(BASE_DICT) if p]


@settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    edits=st.lists(st.tuples(st.sampled_from(BASE_PATHS), st.one_of(st.none(), _value)), min_size=1, max_size=3)
)
def test_any_mutation_gives_a_scenario_or_a_scenario_error(edits):
    """Replacing or deleting any entries of a valid scenario yields a Scenario or a ScenarioError naming the source, never a crash."""
    data = copy.deepcopy(BASE_DICT)
    for path, value in edits:
        node = data
        try:
            for k in path[:-1]:
                node = node[k]
            if value is None:
                del node[path[-1]]
            else:
                node[path[-1]] = value
        except (KeyError, IndexError, TypeError):
            continue  # an earlier edit removed or retyped this path
    try:
        scn = scenario_from_dict(data, "fuzz.toml")
    except ScenarioError as exc:
        assert exc.problems and all(p.startswith("fuzz.toml: ") for p in exc.problems)
    else:
        assert isinstance(scn, Scenario)


def test_travel_time_model_is_checked(tmp_path):
    """[scheduling] travel_time_model takes "thesis" (default) or "lane-profile"; anything else is named."""
    assert load_scenario(write(tmp_path, BASE)).scheduling.travel_time_model == "thesis"
    text = BASE.replace("[scheduling]\n", '[scheduling]\ntravel_time_model = "lane-profile"\n')
    assert load_scenario(write(tmp_path, text)).scheduling.travel_time_model == "lane-profile"
    msg = only_problem(tmp_path, BASE.replace("[scheduling]\n", '[scheduling]\ntravel_time_model = "fast"\n'))
    assert "scheduling.travel_time_model" in msg and "'lane-profile'" in msg


def test_scheduling_solver_is_checked(tmp_path):
    """[scheduling] solver takes "milp" (default) or "heuristic"; anything else is named."""
    assert load_scenario(write(tmp_path, BASE)).scheduling.solver == "milp"
    text = BASE.replace("[scheduling]\n", '[scheduling]\nsolver = "heuristic"\n')
    assert load_scenario(write(tmp_path, text)).scheduling.solver == "heuristic"
    msg = only_problem(tmp_path, BASE.replace("[scheduling]\n", '[scheduling]\nsolver = "cplex"\n'))
    assert "scheduling.solver" in msg and "'heuristic'" in msg and "cplex" in msg


def test_realtime_order_window_and_arrival_margin_are_checked(tmp_path):
    """[scheduling] realtime_order_window_s (> 0, default none) and [fleet] arrival_margin_s (>= 0,
    default 0) load; a bad value names its key."""
    scn = load_scenario(write(tmp_path, BASE))
    assert scn.scheduling.realtime_order_window_s is None and scn.fleet.arrival_margin_s == 0.0
    text = BASE.replace("[scheduling]\n", "[scheduling]\nrealtime_order_window_s = 180.0\n")
    assert load_scenario(write(tmp_path, text)).scheduling.realtime_order_window_s == 180.0
    msg = only_problem(tmp_path, BASE.replace("[scheduling]\n", "[scheduling]\nrealtime_order_window_s = -5\n"))
    assert "scheduling.realtime_order_window_s" in msg
    if "[fleet]" in BASE:
        text = BASE.replace("[fleet]\n", "[fleet]\narrival_margin_s = -1.0\n")
    else:
        text = BASE + "\n[fleet]\narrival_margin_s = -1.0\n"
    assert "fleet.arrival_margin_s" in only_problem(tmp_path, text)

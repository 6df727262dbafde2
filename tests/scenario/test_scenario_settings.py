"""Typed settings tables (waterborne.scenario.settings): defaults stated once, read and checked by the loader."""

from __future__ import annotations

import re
import tomllib
from dataclasses import MISSING, fields
from pathlib import Path

import pytest

from waterborne.errors import ScenarioError
from waterborne.scenario import load_scenario, scenario_from_dict
from waterborne.scenario import loader
from waterborne.scenario.settings import (
    CONTROLLER_TABLES,
    TABLE_CLASSES,
    TABLE_KEYS,
    ControllerSettings,
    FleetSettings,
    SchedulingSettings,
    documented_default,
    field_default,
    format_value,
    key_default,
)

ROOT = Path(__file__).resolve().parents[2]
DOC = ROOT / "docs" / "scenario_format.md"
CH4 = ROOT / "scenarios" / "ch4_route.toml"
CH7 = ROOT / "scenarios" / "ch7_itt.toml"


def _doc_tables() -> dict[str, dict[str, str]]:
    """{table: {key: default column}} of every ``<!-- defaults: TABLE -->`` table of the doc."""
    out: dict[str, dict[str, str]] = {}
    lines = DOC.read_text(encoding="utf-8").splitlines()
    for i, line in enumerate(lines):
        m = re.fullmatch(r"<!-- defaults: (\S+) -->", line.strip())
        if not m:
            continue
        rows: dict[str, str] = {}
        for row in lines[i + 3 :]:  # after the header and the --- line
            if not row.startswith("|"):
                break
            cells = [c.strip() for c in re.split(r"(?<!\\)\|", row)[1:-1]]
            rows[cells[0].strip("`")] = cells[1]
        out[m.group(1)] = rows
    return out


def _without(path: Path, *sections: str) -> dict:
    data = tomllib.loads(path.read_text(encoding="utf-8"))
    for s in sections:
        data.pop(s, None)
    return data


def test_every_settings_table_is_documented_with_the_dataclass_defaults():
    """docs/scenario_format.md lists every key of every settings table, in order, with the dataclass's default."""
    doc = _doc_tables()
    assert set(doc) == set(TABLE_KEYS)
    for table, keys in TABLE_KEYS.items():
        assert list(doc[table]) == list(keys), table
        for key in keys:
            assert doc[table][key] == documented_default(table, key), f"{table}.{key}"


@pytest.mark.parametrize("table", sorted(TABLE_KEYS))
def test_keys_map_to_fields_and_words_stand_only_where_no_default_is(table):
    """Each key's field exists; a default in words only where the dataclass has none (None or required)."""
    for key, k in TABLE_KEYS[table].items():
        if k.field is None:
            assert k.default is not None, f"{table}.{key}: say what stands in"
            continue
        value = key_default(table, key)  # raises on a field path that does not exist
        if k.default is not None:
            assert value is None or value is MISSING, f"{table}.{key}: the dataclass states {value!r}"


@pytest.mark.parametrize("table", sorted(loader.TABLE_READERS))
def test_the_loader_reads_exactly_the_keys_of_each_table(table):
    """Every key of a generic table has a reader and every reader a key (one list of keys, in settings)."""
    assert set(loader.TABLE_READERS[table]) == set(TABLE_KEYS[table])
    assert set(TABLE_CLASSES) == set(loader.TABLE_READERS)


def test_a_file_without_settings_tables_gets_the_dataclass_defaults():
    """No [fleet] and no [controller.*]: the typed settings equal the dataclasses' defaults."""
    scn = scenario_from_dict(_without(CH4, "fleet", "controller"), CH4)
    assert scn.fleet == FleetSettings()
    assert scn.controller == ControllerSettings()


def test_scheduling_defaults_come_from_the_dataclass():
    """[scheduling] without berth interval, travel model, solver or weights takes SchedulingSettings' defaults."""
    data = tomllib.loads(CH7.read_text(encoding="utf-8"))
    st = data["scheduling"]
    for key in ("berth_interval_s", "travel_time_model", "solver", "weights", "time_limit_s", "mip_gap", "max_wait_s"):
        st.pop(key, None)
    scn = scenario_from_dict(data, CH7)
    for name in ("berth_interval_s", "travel_time_model", "solver", "weights", "time_limit_s", "mip_gap"):
        assert getattr(scn.scheduling, name) == field_default(SchedulingSettings, name), name
    assert scn.scheduling.max_wait_s == scn.duration_s  # the documented default: meta.duration_s


@pytest.mark.parametrize("name", sorted(CONTROLLER_TABLES))
def test_writing_the_documented_defaults_changes_nothing(name):
    """A table that spells out every default (as the doc prints them) reads as the table left out."""
    table = CONTROLLER_TABLES[name]
    written = {}
    for key in TABLE_KEYS[table]:
        value = key_default(table, key)
        if value is not MISSING and value is not None:
            written[key] = list(value) if isinstance(value, tuple) else value
    if table == "controller.ppf_ata":
        written["w2"] = [0.0, TABLE_CLASSES[table]().upper.w2_v]
    data = _without(CH4, "controller")
    data["controller"] = {name: written}
    scn = scenario_from_dict(data, CH4)
    assert scn.controller == ControllerSettings()


def test_model_scale_eps_abs_is_converted_once():
    """[controller.admm] eps_abs = 1e-2 (model-scale metres, ch. 5.5) is eps_abs_m = 0.7 m at 1:70."""
    data = _without(CH4, "controller")
    data["controller"] = {"admm": {"eps_abs": 1e-2}}
    assert scenario_from_dict(data, CH4).controller.admm.admm.eps_abs_m == pytest.approx(0.7)


@pytest.mark.parametrize(
    "name, table, key, expected",
    [
        ("admm", {"horizon": 1}, "horizon", "expected an integer >= 2, got 1"),
        ("fast_admm", {"parallel": "yes"}, "parallel", "expected true or false"),
        ("central", {"local": "mpc"}, "local", "expected one of 'tracking', 'ppf_ata'"),
        ("fleet_local", {"surge": -1.0}, "surge", "expected a number >= 0"),
        ("fleet_local", {"surg": 1.0}, "surg", "unknown key 'surg'; did you mean 'surge'?"),
        ("rdmpc", {"lqr_R": [1.0, 1.0]}, "lqr_R", "expected an array of 3 finite numbers >= 0"),
        ("ppf_ata", {"w2": [1.0, 1.0]}, "w2", "the position weight (first entry) must be 0"),
    ],
)
def test_bad_values_name_the_file_and_key_path(name, table, key, expected):
    """Every settings key is checked by the loader: the message names the file, controller.NAME.KEY and what was expected."""
    data = _without(CH4, "controller")
    data["controller"] = {name: table}
    with pytest.raises(ScenarioError) as exc:
        scenario_from_dict(data, "my.toml")
    assert any(p.startswith(f"my.toml: controller.{name}.{key}: ") and expected in p for p in exc.value.problems), exc.value.problems


def test_an_inconsistent_table_is_reported_at_the_table():
    """A combination the dataclass refuses (rho0 above rho_max is impossible from the file; j_frac > j_max is) names the table."""
    data = _without(CH4, "controller")
    data["controller"] = {"rdmpc": {"j_frac": 50, "j_max": 10}}
    with pytest.raises(ScenarioError) as exc:
        scenario_from_dict(data, "my.toml")
    assert any(p.startswith("my.toml: controller.rdmpc: ") and "j_frac" in p for p in exc.value.problems)


def test_unknown_controller_table_is_an_error_with_a_hint():
    """[controller.ppfata] is not silently ignored: the message suggests the closest table."""
    data = _without(CH4, "controller")
    data["controller"] = {"ppfata": {"horizon": 10}}
    with pytest.raises(ScenarioError) as exc:
        scenario_from_dict(data, "my.toml")
    assert exc.value.problems == ["my.toml: controller.ppfata: unknown controller table [controller.ppfata]; did you mean 'ppf_ata'?"]


def test_fleet_keys_are_checked_as_before():
    """[fleet] safety_distance_m must be positive, unknown keys are named (the generic table reader)."""
    data = _without(CH4)
    data["fleet"] = {"safety_distance_m": 0.0, "comm_margin": 5.0}
    with pytest.raises(ScenarioError) as exc:
        scenario_from_dict(data, "my.toml")
    msgs = exc.value.problems
    assert any(p.startswith("my.toml: fleet.safety_distance_m: expected a positive number") for p in msgs), msgs
    assert any(p.startswith("my.toml: fleet.comm_margin: unknown key 'comm_margin'; did you mean 'comm_margin_m'?") for p in msgs)


def test_shipped_scenarios_read_their_tables():
    """The committed files' tables reach the typed settings (ch. 5 ADMM, ch. 6 RDMPC and local weights, ch. 7 margin)."""
    ch5 = load_scenario(ROOT / "scenarios" / "ch5_five_vessels.toml")
    assert ch5.controller.fast_admm.admm.j_max == 1000 and ch5.controller.ppf_ata.horizon == 20
    ch6 = load_scenario(ROOT / "scenarios" / "ch6_three_vessels.toml")
    assert ch6.controller.rdmpc.horizon == 7 and ch6.controller.fleet_local.surge == 150.0
    ch7 = load_scenario(CH7)
    assert ch7.fleet.arrival_margin_s == 30.0 and ch7.controller.fast_admm.safety_margin_m == 8.0


@pytest.mark.parametrize("v, text", [(True, "true"), ("thesis", '"thesis"'), (1e7, "1e7"), (1e-5, "1e-5"), (0.7, "0.7"),
                                     (1000.0, "1000"), ((1.0, 2.5), "[1, 2.5]"), (20, "20")])
def test_defaults_are_written_as_in_a_scenario_file(v, text):
    """format_value writes a default TOML-like, as the doc prints it."""
    assert format_value(v) == text


def test_settings_dataclasses_are_frozen():
    """Every settings object is immutable (a scenario is shared by the jobs that read it)."""
    for cls in (*TABLE_CLASSES.values(), SchedulingSettings, ControllerSettings):
        assert cls.__dataclass_params__.frozen, cls
        assert fields(cls)


def test_waiting_mode_reaches_the_scheduling_instance_and_a_bad_one_is_named():
    """[scheduling] waiting: "free" by default, "arrival-only" (the thesis's (7.9)) reaches ITTInstance.waiting;
    another word is an error naming the file, the key and the choices."""
    from waterborne.schedule import ITTInstance

    data = tomllib.loads(CH7.read_text(encoding="utf-8"))
    assert ITTInstance.from_scenario(scenario_from_dict(data, CH7)).waiting == "free"
    data["scheduling"]["waiting"] = "arrival-only"
    assert ITTInstance.from_scenario(scenario_from_dict(data, CH7)).waiting == "arrival-only"
    data["scheduling"]["waiting"] = "never"
    with pytest.raises(ScenarioError) as exc:
        scenario_from_dict(data, "my.toml")
    assert any(p.startswith("my.toml: scheduling.waiting: ") and "'arrival-only'" in p for p in exc.value.problems)


@pytest.mark.parametrize("table, expected", [
    ({"holding_points": 0}, "berth_zones.holding_points: expected an integer >= 1"),
    ({"radius_m": -5.0}, "berth_zones.radius_m: expected a positive number, got -5"),
    ({"radius_m": 200.0, "holding_distance_m": 150.0}, "berth_zones: holding_distance_m = 150 inside the zone"),
    ({"radius": 100.0}, "unknown key 'radius'; did you mean 'radius_m'?"),
])
def test_berth_zone_settings_are_checked(table, expected):
    data = tomllib.loads(CH7.read_text(encoding="utf-8"))
    data["berth_zones"] = table
    with pytest.raises(ScenarioError) as exc:
        scenario_from_dict(data, "my.toml")
    assert any(p.startswith("my.toml: ") and expected in p for p in exc.value.problems), exc.value.problems


def test_berth_holding_points_are_read_in_local_metres_and_checked():
    data = tomllib.loads(CH7.read_text(encoding="utf-8"))
    data["berths"][0]["holding_points"] = [[-200.0, -50.0], [-150.0, 120.0]]
    scn = scenario_from_dict(data, CH7)
    assert [h.tolist() for h in scn.berths["1"].holding_points] == [[-200.0, -50.0], [-150.0, 120.0]]
    data["berths"][0]["holding_points"] = [[-200.0]]
    with pytest.raises(ScenarioError) as exc:
        scenario_from_dict(data, "my.toml")
    assert any("berths[0] (id '1').holding_points[0]" in p for p in exc.value.problems), exc.value.problems

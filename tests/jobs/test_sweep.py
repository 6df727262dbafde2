"""Parameter sweeps (`waterborne sweep`): axis parsing, key setting, variants run and reported."""

import csv
import json
from pathlib import Path

import pytest

from waterborne.cli import main
from waterborne.errors import WaterborneError
from waterborne.jobs.sweep import Axis, parse_axis, run_sweep, set_key, variants

ROOT = Path(__file__).resolve().parents[2]
ROUTE = ROOT / "scenarios" / "ch4_route.toml"


def test_axis_values_lists_ranges_and_linspace():
    """Comma lists are TOML literals (bare words strings), a:b an inclusive integer range, a:b:n n floats."""
    assert parse_axis("environment.force_std_N=0,2.5e5").values == (0, 2.5e5)
    assert parse_axis("controller.ppf_ata.corner_margin=true,false").values == (True, False)
    assert parse_axis('meta.name="a b",c').values == ("a b", "c")
    assert parse_axis("vessels[0].position=[1.0, 2.0],[3, 4]").values == ([1.0, 2.0], [3, 4])
    assert parse_axis("meta.seed=3:5").values == (3, 4, 5)
    assert parse_axis("environment.current_speed_mps=0:1:3").values == (0.0, 0.5, 1.0)


@pytest.mark.parametrize("text", ["no_equals", "a..b=1", "meta.seed=5:3", "x=1:2:0", "x=", "x=1,,2"])
def test_bad_axis_names_the_option(text):
    """A malformed --set raises WaterborneError quoting the option."""
    with pytest.raises(WaterborneError, match="--set"):
        parse_axis(text)


def test_set_key_tables_and_array_entries():
    """Dotted keys reach nested tables (created when missing) and existing entries of arrays of tables."""
    data = {"meta": {"seed": 1}, "vessels": [{"id": "V1"}, {"id": "V2"}]}
    set_key(data, "meta.seed", 7)
    set_key(data, "vessels[1].heading_deg", 90.0)
    set_key(data, "controller.ppf_ata.horizon", 12)
    assert data["meta"]["seed"] == 7 and data["vessels"][1]["heading_deg"] == 90.0
    assert data["controller"] == {"ppf_ata": {"horizon": 12}}
    with pytest.raises(WaterborneError, match=r"'vessels' has 2 entries, no \[5\]"):
        set_key(data, "vessels[5].heading_deg", 0.0, "f.toml")


def test_variants_are_the_cartesian_product_first_axis_slowest():
    """Two axes of 2 and 3 values give 6 variants in row-major order."""
    v = variants([Axis("a", (1, 2)), Axis("b", ("x", "y", "z"))])
    assert len(v) == 6 and v[0] == {"a": 1, "b": "x"} and v[3] == {"a": 2, "b": "x"}


def test_sweep_runs_each_variant_and_reports_a_bad_one(tmp_path):
    """The current changes the LOS run (cross-track grows with it); an invalid value becomes an error row
    naming the key while the other variants run; sweep.csv/json/png are written."""
    axis = parse_axis("environment.current_speed_mps=0.0,0.4,-1.0")
    rows = run_sweep(ROUTE, [axis], tmp_path, job="simulate", controller="los", jobs=2, summary_only=True)
    assert [r["environment.current_speed_mps"] for r in rows] == [0.0, 0.4, -1.0]
    ok, bad = rows[:2], rows[2]
    assert all(not r["error"] and r["vessels_arrived"] == 1 for r in ok)
    assert ok[1]["mean_cross_track_m"] > ok[0]["mean_cross_track_m"] + 1.0
    assert "current_speed_mps" in bad["error"] and bad.get("vessels_arrived") is None
    with open(tmp_path / "sweep.csv") as fh:
        table = list(csv.DictReader(fh))
    assert len(table) == 3 and table[2]["error"]
    saved = json.loads((tmp_path / "sweep.json").read_text())
    assert saved["axes"] == {"environment.current_speed_mps": [0.0, 0.4, -1.0]}
    assert (tmp_path / "sweep.png").stat().st_size > 1000
    assert not (tmp_path / "variants").exists()


def test_cli_sweep_writes_variant_outputs_and_fails_on_an_error(tmp_path, capsys):
    """`waterborne sweep` exits 0 when every variant ran (each with its own outputs), 1 when one failed."""
    out = tmp_path / "ok"
    assert main(["sweep", str(ROUTE), "--set", "environment.current_speed_mps=0.1", "--jobs", "1", "--out", str(out)]) == 0
    assert (out / "variants" / "000" / "metrics.json").exists()
    bad = tmp_path / "bad"
    assert main(["sweep", str(ROUTE), "--set", "environment.no_such_key=1", "--jobs", "1", "--out", str(bad),
                 "--summary-only"]) == 1
    assert "no_such_key" in capsys.readouterr().out
    assert main(["sweep", str(ROUTE), "--out", str(tmp_path / "none")]) == 1  # no --set: a clear error

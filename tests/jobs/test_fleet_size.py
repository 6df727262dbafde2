"""Fleet sizing (`waterborne fleet-size`) and the Monte Carlo figure: ranges, bounds, the choice, common demand."""

import math
import tomllib
from pathlib import Path

import pytest

from waterborne.cli import main
from waterborne.errors import WaterborneError
from waterborne.jobs.fleet_size import parse_range, recommend, summarise, upper_bound
from waterborne.report.montecarlo import distribution_summary, plot_monte_carlo
from waterborne.scenario.generate import generate_port_scenario

ROOT = Path(__file__).resolve().parents[2]
BUSY = ROOT / "scenarios" / "ch7_busy_port.toml"


@pytest.mark.parametrize("text, lowest, expected", [("3:7", 1, (3, 7)), ("4", 1, (4, 4)), ("0:2", 0, (0, 2))])
def test_ranges_are_inclusive_integer_pairs(text, lowest, expected):
    """A:B is inclusive; one integer is a range of one."""
    assert parse_range(text, "--vessels", lowest) == expected


@pytest.mark.parametrize("text", ["7:3", "0:2", "a:b", "3-7", "", "2.5:4"])
def test_a_bad_vessel_range_names_the_option(text):
    """Reversed, below 1, not integers, the wrong separator: a WaterborneError naming --vessels and the form."""
    with pytest.raises(WaterborneError, match=r"--vessels .*expected A:B with integers 1 <= A <= B"):
        parse_range(text, "--vessels", 1)


def test_cli_fleet_size_refuses_a_bad_range(tmp_path, capsys):
    """`waterborne fleet-size --vessels 5:2` exits 1 with the message, before any run or folder."""
    assert main(["fleet-size", str(BUSY), "--vessels", "5:2", "--out", str(tmp_path / "o")]) == 1
    assert "--vessels '5:2'" in capsys.readouterr().err and not (tmp_path / "o").exists()


def test_upper_bound_is_the_student_t_bound():
    """mean + t(0.9, 2) s / sqrt(3) for three days; one day is its own bound; a constant sample has no spread."""
    vals = [0.0, 0.05, 0.10]
    assert upper_bound(vals, 0.9) == pytest.approx(0.05 + 1.8856180831641267 * 0.05 / math.sqrt(3))
    assert upper_bound([0.2], 0.9) == 0.2
    assert upper_bound([0.03] * 4, 0.95) == pytest.approx(0.03)


def _rows(table):
    """Rows as the sweep writes them from {vessels: [non-performance per seed]}."""
    out = []
    for v, rates in table.items():
        for s, r in enumerate(rates):
            out.append({"fleet_vessels": v, "seed": s, "error": "" if r is not None else "boom",
                        "non_performance_rate": r, "teu_per_hour": 10.0 * v, "energy_per_teu_MJ": 100.0,
                        "utilisation": 1.0 / v})
    return out


def test_the_smallest_fleet_whose_bound_meets_the_target():
    """4 vessels average 4 % but spread to 12 %: its bound is over 5 %; 5 vessels (1-3 %) is chosen."""
    s = summarise(_rows({3: [0.3, 0.2, 0.25], 4: [0.0, 0.0, 0.12], 5: [0.01, 0.03, 0.02], 6: [0.0, 0.0, 0.0]}), 0.05, 0.9)
    assert [e["vessels"] for e in s] == [3, 4, 5, 6]
    assert s[1]["non_performance_rate_mean"] == pytest.approx(0.04) and s[1]["npr_upper_bound"] > 0.05
    assert s[1]["days_meeting_target"] == 2
    assert recommend(s, 0.05) == 5
    assert recommend(s, 0.0) == 6 and recommend(s[:2], 0.05) is None


def test_a_size_with_a_failed_day_is_not_recommended():
    """A fleet size where one seed did not run has no bound: the choice goes to the next size."""
    s = summarise(_rows({4: [0.0, None, 0.0], 5: [0.0, 0.0, 0.0]}), 0.05, 0.9)
    assert s[0]["npr_upper_bound"] is None and s[0]["seeds_ran"] == 2
    assert recommend(s, 0.05) == 5


def test_every_fleet_size_gets_the_same_demand():
    """The generator places vessels before drawing requests: one seed gives 3 and 7 vessels the same requests,
    and another seed other requests (fleet sizes are compared on common random numbers)."""
    three = tomllib.loads(generate_port_scenario(BUSY, 3, 24, 3600.0, 12))
    seven = tomllib.loads(generate_port_scenario(BUSY, 7, 24, 3600.0, 12))
    other = tomllib.loads(generate_port_scenario(BUSY, 3, 24, 3600.0, 13))
    assert three["requests"] == seven["requests"] != other["requests"]
    assert len(three["vessels"]) == 3 and len(seven["vessels"]) == 7 and seven["vessels"][:3] == three["vessels"]


def test_seed_11_with_six_vessels_is_the_busy_port():
    """The busy port is make-port's seed-11, 6-vessel output: the study's (6, 11) variant is that very port day."""
    mine = tomllib.loads(generate_port_scenario(BUSY, 6, 24, 3600.0, 11))
    busy = tomllib.loads(BUSY.read_text())
    assert {k: v for k, v in mine.items() if k != "meta"} == {k: v for k, v in busy.items() if k != "meta"}


def test_monte_carlo_summary_and_figure(tmp_path):
    """The distribution summary counts only seeds that ran; the figure is written for closed and open loop."""
    rows = [{"error": "", "non_performance_rate": k / 10, "open_loop_non_performance_rate": 0.5,
             "min_pairwise_distance_m": 100.0 + k, "open_loop_min_pairwise_distance_m": 50.0 + k,
             "constraint_violations": k, "open_loop_constraint_violations": 2 * k} for k in range(5)]
    rows.append({"error": "failed", "non_performance_rate": 9.0})
    d = distribution_summary(rows)
    assert d["non_performance_rate"]["n"] == 5 and d["non_performance_rate"]["max"] == pytest.approx(0.4)
    assert d["open_loop_constraint_violations"]["median"] == 4.0
    assert plot_monte_carlo(rows, tmp_path / "mc.png", title="t") is not None
    assert (tmp_path / "mc.png").stat().st_size > 5000


@pytest.mark.slow
def test_fleet_size_end_to_end(tmp_path):
    """A tiny study (the ch. 7 port, 3 requests, 1 and 2 vessels, one seed) writes its table, summary and figure,
    and its verdict is the summary's: the recommended size is the smallest whose bound meets the target."""
    from waterborne.jobs.fleet_size import fleet_size_job

    done = fleet_size_job(ROOT / "scenarios" / "ch7_itt.toml", "1:2", "5:5", requests=3, horizon_s=900.0, jobs=2,
                          out_dir=tmp_path / "fs", log=lambda s: None, bar=False)
    assert done.failed == 0 and [e["vessels"] for e in done.summary] == [1, 2]
    assert all(r["delivered_teu"] > 0 and 0 < r["utilisation"] <= 1.0 for r in done.rows)
    ok = [e["vessels"] for e in done.summary if e["npr_upper_bound"] <= 0.05]
    assert done.recommended == (min(ok) if ok else None)
    for f in ("fleet_size.csv", "fleet_size.json", "fleet_size.png", "sweep.csv"):
        assert (tmp_path / "fs" / f).is_file()

"""The port-day demand model of the port generator (issue 14 item 3; waterborne.scenario.generate.PortDay,
``waterborne make-port --teu-per-day/--terminals/--sizes/--lead-time/--window``): deterministic, pairs
follow the terminal sizes, sizes within 1..Q, announcements before the due time with lead times in
their range, the daily volume gives the documented request count, bad values are named; the three
committed port days are the generator's output and within their berths' capacity."""

from __future__ import annotations

import importlib.util
import math
import tomllib
from pathlib import Path

import numpy as np
import pytest

from waterborne.cli import main
from waterborne.errors import WaterborneError
from waterborne.scenario import load_scenario
from waterborne.scenario.generate import PortDay, draw_port_day, generate_port_scenario, parse_terminals

REPO = Path(__file__).resolve().parents[2]
ITT = REPO / "scenarios" / "ch7_itt.toml"
BERTHS = ["1", "2", "3", "4", "5", "6"]
TERMINALS = "APM=1:1600,ECT=2+6:3600,HPD=3:1600,AMZ=4:1600,EMX=5:1500"


def _day(**kw) -> PortDay:
    return PortDay(**{"teu_per_day": 1500.0, "terminals": TERMINALS, **kw})


def _requests(text: str) -> list[dict]:
    return tomllib.loads(text)["requests"]


def test_same_seed_same_text_other_seed_other_text():
    """The same inputs give the same text byte for byte; another seed other requests."""
    a = generate_port_scenario(ITT, 6, None, 3600.0, 5, _day())
    assert a == generate_port_scenario(ITT, 6, None, 3600.0, 5, _day())
    assert _requests(a) != _requests(generate_port_scenario(ITT, 6, None, 3600.0, 6, _day()))


def test_pair_probabilities_are_the_product_of_the_terminal_sizes():
    """P(o, d) ~ a_o a_d with a = terminal size / its berth count; zero within a terminal and on the diagonal."""
    p = _day().pair_probabilities(BERTHS)
    a = np.array([1600, 1800, 1600, 1600, 1500, 1800], dtype=float)
    m = np.outer(a, a)
    np.fill_diagonal(m, 0.0)
    m[1, 5] = m[5, 1] = 0.0  # berths 2 and 6 are both ECT
    np.testing.assert_allclose(p, m / m.sum(), rtol=1e-12)


def test_od_shares_follow_the_weights_on_a_large_draw():
    """200,000 draws: every pair's share is within 5 standard errors of its probability (about 1 in
    1.7 million per cell by chance), and a chi-square over the 28 possible pairs stays below its 1e-6
    quantile; the draw never pairs two berths of one terminal."""
    day = _day(origin_weights={"3": 2.0})
    p = day.pair_probabilities(BERTHS)
    n = 200_000
    d = draw_port_day(BERTHS, n, 3600.0, 4.0, day, np.random.default_rng(0))
    counts = np.zeros((6, 6))
    np.add.at(counts, (d["origin"], d["destination"]), 1)
    assert counts[p == 0].sum() == 0
    share = counts / n
    sigma = np.sqrt(p * (1 - p) / n)
    assert np.all(np.abs(share - p) <= 5 * sigma + 1e-12)
    cells = p > 0
    chi2 = float((((counts - n * p) ** 2)[cells] / (n * p[cells])).sum())
    assert chi2 < 80.0  # chi-square, 27 degrees of freedom: P(> 80) < 1e-6


def test_terminals_by_berth_name_when_none_are_given():
    """Without --terminals, berths whose names agree up to a trailing "(...)" are one terminal of size 2."""
    names = {"1": "ECT Delta (north)", "2": "ECT Delta (south)", "3": "Euromax"}
    p = PortDay().pair_probabilities(["1", "2", "3"], names)
    assert p[0, 1] == p[1, 0] == 0.0
    # sizes 2 (ECT, two berths: 1 each) and 1 (Euromax): P(1 -> 3) = P(3 -> 1) = ... = 1/4
    np.testing.assert_allclose(p[[0, 1, 2, 2], [2, 2, 0, 1]], 0.25)


@pytest.mark.parametrize("sizes, expected", [("uniform", [0.25] * 4), ("geometric:0.5", [8 / 15, 4 / 15, 2 / 15, 1 / 15]),
                                             ("1:4,2:3,3:2,4:1", [0.4, 0.3, 0.2, 0.1]), ("2:1", [0, 1, 0, 0])])
def test_size_distributions(sizes, expected):
    """Each --sizes form gives its stated probabilities on 1..Q (Q = 4)."""
    np.testing.assert_allclose(PortDay(sizes=sizes).size_probabilities(4.0), expected)


def test_sizes_announcements_and_windows_keep_their_ranges():
    """In a generated day: sizes integers in 1..Q, every size drawn; 0 <= announced_s < release <= ... <
    due_s; release - announced_s is in the lead-time range, or announced_s is 0 (not written) and the
    release earlier than the longest lead; due - release in the window range; releases in [0, horizon)."""
    day = _day(lead_time_s=(300.0, 1200.0), window_s=(1000.0, 2000.0))
    text = generate_port_scenario(ITT, 6, None, 4 * 3600.0, 2, day)
    reqs = _requests(text)
    q = 4
    assert {r["volume_teu"] for r in reqs} == set(range(1, q + 1))
    announced_later = 0
    for r in reqs:
        ann = r.get("announced_s", 0.0)
        assert "announced_s" not in r or ann > 0
        assert 0.0 <= ann <= r["release_s"] < r["due_s"] and 0.0 <= r["release_s"] < 4 * 3600.0
        lead = r["release_s"] - ann
        if ann > 0:
            announced_later += 1
            assert 300.0 - 0.11 <= lead <= 1200.0 + 0.11
        else:
            assert lead <= 1200.0 + 0.05
        assert 1000.0 - 0.11 <= r["due_s"] - r["release_s"] <= 2000.0 + 0.11
    assert announced_later > len(reqs) // 2
    scn = load_scenario_text(text)
    assert all(r.announced_s < r.due_s for r in scn.requests)


def load_scenario_text(text: str):
    from waterborne.scenario import scenario_from_dict

    return scenario_from_dict(tomllib.loads(text), "<generated>")


@pytest.mark.parametrize("teu, horizon, sizes, expected", [
    (1500.0, 3600.0, "uniform", 25),        # 1500 / 24 / 2.5
    (1130.0, 3600.0, "uniform", 19),        # 18.83 rounds to 19, not down to 18
    (1500.0, 86400.0, "uniform", 600),
    (5500.0, 86400.0, "uniform", 2200),     # the low Maasvlakte estimate: 5500 / 2.5
    (1000.0, 3600.0, "geometric:0.5", 24),  # 1000 / 24 / (26 / 15) = 24.04
    (10.0, 3600.0, "uniform", 1),           # 0.17 rounds up to the least, 1
])  # fmt: skip
def test_daily_volume_gives_the_request_count(teu, horizon, sizes, expected):
    """requests = round(teu_per_day * horizon / 86400 / E[size]), at least 1; the file holds as many."""
    day = PortDay(teu_per_day=teu, sizes=sizes)
    assert day.request_count(horizon, 4.0) == expected
    if expected <= 25:
        assert len(_requests(generate_port_scenario(ITT, 2, None, horizon, 1, day))) == expected


@pytest.mark.parametrize("kw, expected", [
    (dict(teu_per_day=-5.0), ["--teu-per-day", "expected a daily volume > 0 TEU"]),
    (dict(terminals="X=1+9:3"), ["--terminals", "unknown berth '9'", "expected one of 1, 2, 3, 4, 5, 6"]),
    (dict(terminals="A=1+2:3,B=2:1"), ["--terminals", "berth '2' is in terminals 'A' and 'B'"]),
    (dict(terminals="A=1:3,B=2"), ["--terminals", "give a size to every terminal"]),
    (dict(terminals="A=1:3,B=2:1"), ["--terminals", "berth(s) 3, 4, 5, 6 in no terminal"]),
    (dict(terminals="A=1+2+3+4+5+6"), ["no origin and destination with weight > 0 in different terminals"]),
    (dict(sizes="5:1"), ["--sizes 5:1", "size 5 TEU outside 1..4", "capacity_teu"]),
    (dict(sizes="geometric:0"), ["--sizes geometric:0", "0 < P <= 1"]),
    (dict(sizes="normal"), ["--sizes normal", "expected uniform, geometric:P"]),
    (dict(lead_time_s=(600.0, 300.0)), ["--lead-time 600:300", "0 <= MIN <= MAX"]),
    (dict(window_s=(300.0, 3600.0)), ["--window 300:3600", "MIN below 666 s", "expected MIN >= that"]),
    (dict(origin_weights={"8": 1.0}), ["--origin-weights", "unknown berth '8'"]),
])  # fmt: skip
def test_bad_values_name_the_option_and_what_was_expected(kw, expected):
    """Each bad value raises WaterborneError naming its make-port option and what it expected."""
    with pytest.raises(WaterborneError) as exc:
        generate_port_scenario(ITT, 2, None if "teu_per_day" in kw else 5, 3600.0, 0, PortDay(**kw))
    for part in expected:
        assert part in str(exc.value), (part, str(exc.value))


def test_requests_and_daily_volume_exclude_each_other():
    """--requests with --teu-per-day is refused, naming both."""
    with pytest.raises(WaterborneError, match=r"--requests or --teu-per-day"):
        generate_port_scenario(ITT, 2, 10, 3600.0, 0, PortDay(teu_per_day=100.0))


@pytest.mark.parametrize("text", ["ECT=", "=2:3", "2:x", "ECT=2+:1", ""])
def test_bad_terminal_text_names_the_option(text):
    with pytest.raises(WaterborneError, match="--terminals"):
        parse_terminals(text)


def test_cli_port_day_writes_and_regenerates_from_its_header(tmp_path, capsys):
    """make-port with the port-day options writes the file, prints its berth load, and the command in
    its header (with --overwrite) writes the same text again; mixing in --slack is refused naming it."""
    import shlex

    out = tmp_path / "day.toml"
    args = ["make-port", str(ITT), "--vessels", "3", "--horizon", "1800", "--seed", "4", "--teu-per-day", "960",
            "--terminals", TERMINALS, "--sizes", "geometric:0.5", "--lead-time", "60:900", "--window", "1500:2400",
            "--out", str(out)]
    assert main(args) == 0
    printed = capsys.readouterr().out
    assert "12 requests" in printed and "berth load" in printed  # 960 / 48 / (26 / 15) = 11.5 -> 12
    first = out.read_text(encoding="utf-8")
    cmd = shlex.split(first.splitlines()[0].split("`")[1])
    assert cmd[0] == "waterborne" and "--requests" not in cmd
    assert main(cmd[1:] + ["--overwrite"]) == 0
    assert out.read_text(encoding="utf-8") == first
    assert main(args[:-2] + ["--slack", "1:2", "--out", str(tmp_path / "x.toml")]) == 1
    assert "--slack" in capsys.readouterr().err and not (tmp_path / "x.toml").exists()


def test_cli_port_day_flag_alone_uses_the_defaults(tmp_path):
    """--port-day with --requests: the model's defaults, announced_s on some requests, the header says --port-day."""
    out = tmp_path / "d.toml"
    assert main(["make-port", str(ITT), "--port-day", "--requests", "10", "--vessels", "2", "--out", str(out)]) == 0
    text = out.read_text(encoding="utf-8")
    assert "--port-day" in text.splitlines()[0] and "--requests 10" in text.splitlines()[0]
    reqs = _requests(text)
    assert len(reqs) == 10 and all(1800.0 - 0.11 <= r["due_s"] - r["release_s"] <= 3600.0 + 0.11 for r in reqs)


def _bench():
    spec = importlib.util.spec_from_file_location("make_port_days", REPO / "bench" / "make_port_days.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


@pytest.mark.parametrize("size, vessels, requests", [("small", 6, 25), ("medium", 12, 150), ("large", 30, 600)])
def test_committed_port_days_are_the_generator_output_within_berth_capacity(size, vessels, requests):
    """scenarios/port_day_<size>.toml is bench/make_port_days.py's text byte for byte; it loads with its
    fleet and requests, most requests are announced during the run, and every berth's load is < 1."""
    from waterborne.schedule.diagnose import berth_load
    from waterborne.schedule.travel_times import itt_instance

    path = REPO / "scenarios" / f"port_day_{size}.toml"
    assert path.read_text(encoding="utf-8") == _bench().port_day_text(size)
    scn = load_scenario(path)
    assert (len(scn.vessels), len(scn.requests)) == (vessels, requests)
    assert sum(r.announced_s > 0 for r in scn.requests) > requests // 2
    load = berth_load(itt_instance(scn)[0])
    assert set(load) == set(BERTHS) and max(v["share"] for v in load.values()) < 0.8
    assert math.isclose(sum(r.volume_teu for r in scn.requests) / requests, 2.5, abs_tol=0.25)


@pytest.mark.parametrize("bad, code, words", [
    (["--teu-per-day", "0"], 1, ["--teu-per-day", "expected a daily volume > 0 TEU"]),
    (["--teu-per-day", "100", "--requests", "5"], 1, ["--requests or --teu-per-day"]),
    (["--port-day", "--terminals", "ECT=2+9"], 1, ["--terminals", "unknown berth '9'"]),
    (["--port-day", "--sizes", "0:1"], 1, ["--sizes 0:1", "outside 1..4"]),
    (["--port-day", "--window", "4000:3000"], 1, ["--window 4000:3000", "0 <= MIN <= MAX"]),
    (["--port-day", "--teu", "1,2"], 1, ["--teu", "options of the uniform demand mix"]),
    (["--port-day", "--lead-time", "soon"], 2, ["--lead-time", "expected MIN:MAX seconds"]),
])  # fmt: skip
def test_cli_bad_port_day_values_exit_naming_the_option(bad, code, words, tmp_path, capsys):
    """A bad port-day value exits 1 (2 for text argparse cannot read) naming its option and what was expected;
    nothing is written."""
    out = tmp_path / "p.toml"
    args = ["make-port", str(ITT), "--vessels", "2", "--out", str(out), *bad]
    if code == 2:
        with pytest.raises(SystemExit) as exc:
            main(args)
        assert exc.value.code == 2
    else:
        assert main(args) == 1
    err = capsys.readouterr().err
    for w in words:
        assert w in err, (w, err)
    assert not out.exists()


def test_a_fleet_larger_than_the_holding_points_gets_enough_of_them():
    """24 vessels on the 6 berths of ch7_itt: 4 start at each berth, one moored and 3 at holding points,
    so the file asks for 3 + 2 spare holding points (HOLDING_SPARE) and the run's start layout places every
    vessel, leaving 2 free at each berth; 6 vessels (one per berth: 0 + 2 needed, the port file's 2) leave
    the port file's settings alone."""
    from waterborne.guidance.berth_zones import berth_zones
    from waterborne.schedule.travel_times import lane_settings
    from waterborne.scenario.generate import generate_port_scenario
    from waterborne.sim.berth_traffic import start_layout

    port = Path(__file__).resolve().parents[2] / "scenarios" / "ch7_itt.toml"
    big = generate_port_scenario(port, 24, 30, 3600.0, 1)
    assert "[berth_zones]\nholding_points = 5\n" in big
    from waterborne.scenario.loader import scenario_from_dict

    scn = scenario_from_dict(tomllib.loads(big), "<big>")
    zones = berth_zones(scn, lane_settings(scn))
    _, starts = start_layout(scn, zones, {v.id: 0.0 for v in scn.vessels})
    assert len(starts) == 18
    assert all(len(z.holding_points) - sum(k[0] == b for k in starts.values()) == 2 for b, z in zones.items())
    assert "[berth_zones]" not in generate_port_scenario(port, 6, 10, 3600.0, 1)

"""The port generator (waterborne.scenario.generate, ``waterborne make-port``): it reproduces the busy
port byte for byte, draws what its demand mix says, refuses bad input naming the file or option,
and what it writes loads and schedules."""

from __future__ import annotations

import re
import shlex
import shutil
import tomllib
from collections import Counter
from pathlib import Path

import pytest

from waterborne.cli import main
from waterborne.errors import WaterborneError
from waterborne.scenario import load_scenario, scenario_from_dict, validate_file
from waterborne.scenario.generate import ControllerOverrides, DemandMix, SchedulingOverrides, _sections, generate_port_scenario

REPO = Path(__file__).resolve().parents[2]
SCENARIOS = REPO / "scenarios"
ITT = SCENARIOS / "ch7_itt.toml"


def _gen(vessels=3, requests=8, seed=3, horizon=3600.0, **kw) -> str:
    return generate_port_scenario(ITT, vessels, requests, horizon, seed, **kw)


def _requests(text: str) -> list[dict]:
    return tomllib.loads(text)["requests"]


def load_scenario_text(text: str):
    return scenario_from_dict(tomllib.loads(text), "<generated>")


def test_busy_port_is_the_seed_11_output():
    """scenarios/ch7_busy_port.toml is exactly generate_port_scenario(ch7_itt, 6, 24, 3600, 11), byte for byte."""
    text = generate_port_scenario(ITT, 6, 24, 3600.0, 11, port_label="scenarios/ch7_itt.toml",
                                  out_label="scenarios/ch7_busy_port.toml")
    assert text == (SCENARIOS / "ch7_busy_port.toml").read_text(encoding="utf-8")


def test_header_command_regenerates_the_busy_port(tmp_path, monkeypatch, capsys):
    """The command in the busy port's first line, run where its paths resolve, writes the committed file again."""
    committed = (SCENARIOS / "ch7_busy_port.toml").read_text(encoding="utf-8")
    cmd = re.search(r"`([^`]+)`", committed.splitlines()[0]).group(1)
    (tmp_path / "scenarios").mkdir()
    shutil.copy(ITT, tmp_path / "scenarios" / "ch7_itt.toml")
    monkeypatch.chdir(tmp_path)
    args = shlex.split(cmd)
    assert args[:2] == ["waterborne", "make-port"]
    assert main(args[1:]) == 0
    assert (tmp_path / "scenarios" / "ch7_busy_port.toml").read_text(encoding="utf-8") == committed
    assert "6 vessels, 24 requests" in capsys.readouterr().out


def test_same_inputs_same_text_and_the_seed_matters():
    """The text is a function of the inputs: the same twice, other requests under another seed."""
    assert _gen(seed=3) == _gen(seed=3)
    assert _requests(_gen(seed=3)) != _requests(_gen(seed=4))


@pytest.mark.parametrize("vessels", [1, 6, 13])
def test_vessels_spread_over_the_berths(vessels):
    """Vessel k starts at berth k mod B (file order), ids V1..Vn."""
    scn = load_scenario_text(_gen(vessels=vessels))
    berths = list(scn.berths)
    assert [v.id for v in scn.vessels] == [f"V{k + 1}" for k in range(vessels)]
    assert [v.start_berth for v in scn.vessels] == [berths[k % len(berths)] for k in range(vessels)]


def test_default_draws_respect_the_documented_rules():
    """Defaults: origin != destination, 1 or 2 TEU, release in [0, 0.75 H], due - release - 2 s - d/4 - 120 in [600, 1500]."""
    text = _gen(requests=200, horizon=3600.0)
    scn = load_scenario_text(text)
    s = scn.scheduling.service_time_s
    for q in scn.requests:
        assert q.origin != q.destination
        assert q.volume_teu in (1.0, 2.0)
        assert 0.0 <= q.release_s <= 0.75 * 3600.0 + 0.05
        slack = q.due_s - q.release_s - 2 * s - scn.route_between(q.origin, q.destination).length / 4.0 - 120.0
        assert 600.0 - 0.1 <= slack <= 1500.0 + 0.1
    assert {q.volume_teu for q in scn.requests} == {1.0, 2.0}


def test_equal_weights_draw_exactly_as_uniform():
    """Per-berth weights that are all equal give the uniform draw, request for request."""
    equal = {b: 2.0 for b in "123456"}
    assert _requests(_gen(demand=DemandMix(origin_weights=equal, destination_weights=equal, teu_weights=(3, 3)))) == \
        _requests(_gen())


def test_weights_shape_the_demand():
    """A heavy origin dominates, a zero-weight destination never appears, TEU sizes follow their weights."""
    mix = DemandMix(teu_sizes=(1, 4), teu_weights=(0, 1), origin_weights={"5": 30.0}, destination_weights={"1": 0.0})
    reqs = _requests(_gen(requests=300, demand=mix))
    origins = Counter(q["origin"] for q in reqs)
    assert origins["5"] > 0.6 * len(reqs)
    assert all(q["destination"] != "1" and q["destination"] != q["origin"] for q in reqs)
    assert {q["volume_teu"] for q in reqs} == {4}


def test_header_names_non_default_options():
    """The header's command carries every non-default demand and scheduling option, so it reproduces the file."""
    mix = DemandMix(teu_sizes=(1, 2, 4), teu_weights=(1, 2, 1), origin_weights={"5": 3.0}, slack_s=(300, 900))
    text = _gen(demand=mix, scheduling=SchedulingOverrides(time_limit_s=30.0, max_wait_s=4000.0), out_label="x.toml")
    line = text.splitlines()[0]
    for flag in ("--teu 1:1,2:2,4:1", "--origin-weights 5:3", "--slack 300:900", "--time-limit 30", "--max-wait 4000",
                 "--out x.toml"):
        assert flag in line, flag
    st = tomllib.loads(text)["scheduling"]
    assert (st["time_limit_s"], st["max_wait_s"], st["solver"]) == (30.0, 4000.0, "heuristic")


def test_controller_override_sets_j_max_and_is_in_the_header():
    """--admm-max-iterations sets max_iterations of the ADMM table(s) the port file has, the
    loaded fleet MPC runs with that j_max, and the header's command names the option."""
    base = load_scenario_text(_gen())
    text = _gen(controller=ControllerOverrides(admm_max_iterations=150))
    assert "--admm-max-iterations 150" in text.splitlines()[0]
    assert tomllib.loads(text)["controller"]["fast_admm"]["max_iterations"] == 150
    scn = load_scenario_text(text)
    assert scn.controller.fast_admm.admm.j_max == 150 != base.controller.fast_admm.admm.j_max
    assert _gen() == _gen(controller=ControllerOverrides())
    with pytest.raises(WaterborneError, match="--admm-max-iterations"):
        _gen(controller=ControllerOverrides(admm_max_iterations=0))


def test_default_time_cap_grows_with_the_requests():
    """The heuristic's cap is 60 s up to 24 requests and 2.5 s per request beyond."""
    assert tomllib.loads(_gen(requests=8))["scheduling"]["time_limit_s"] == 60.0
    assert tomllib.loads(_gen(requests=60))["scheduling"]["time_limit_s"] == 150.0


def test_a_generated_file_is_a_port_file_too():
    """The busy port (solver and window already set) as port file: one solver key, and it loads."""
    text = generate_port_scenario(SCENARIOS / "ch7_busy_port.toml", 2, 3, 1800.0, 1)
    assert len(re.findall(r"^solver\s*=", text, flags=re.M)) == 1
    assert len(load_scenario_text(text).requests) == 3


def test_sections_ignore_brackets_inside_arrays_and_strings():
    """Table headers are found only at depth 0 outside strings; comments right above a header go with it."""
    text = ('# preamble\n\n[meta]\nname = "x"\ns = """\n[fake]\n"""\n\n# about b\n[[berths]]\nid = "1"\n'
            'pts = [\n  [5],\n  [1, 2],\n]\n[vessel_type.limits] # trailing\nnu_max = [1, 2, 3]\n')
    secs = _sections(text)
    assert [(s.key, s.root) for s in secs] == [("meta", "meta"), ("berths", "berths"), ("vessel_type.limits", "vessel_type")]
    assert secs[1].text.startswith("# about b\n[[berths]]") and "[5]" in secs[1].text
    assert "[fake]" in secs[0].text and "preamble" not in "".join(s.text for s in secs)


def _port_without_scheduling(tmp_path: Path) -> Path:
    keep = ("meta", "origin", "scale", "environment", "vessel_type", "berths", "junctions", "lanes")
    p = tmp_path / "bare_port.toml"
    p.write_text("".join(s.text for s in _sections(ITT.read_text(encoding="utf-8")) if s.root in keep), encoding="utf-8")
    assert validate_file(p) == []
    return p


@pytest.mark.parametrize("case, expected", [
    ("no berths", ["ch4_route.toml", "[[berths]]"]),
    ("no lanes", ["ch5_five_vessels.toml", "[[lanes]]"]),
    ("no scheduling", ["bare_port.toml", "[scheduling]"]),
    ("vessels 0", ["vessels = 0", "--vessels"]),
    ("requests 0", ["requests = 0", "--requests"]),
    ("horizon 0", ["horizon_s = 0", "--horizon"]),
    ("seed -1", ["seed = -1"]),
    ("teu above capacity", ["--teu", "5 TEU exceeds the vessel capacity of 4 TEU", "ch7_itt.toml"]),
    ("unknown berth weight", ["--origin-weights", "unknown berth '9'"]),
    ("no destination", ["--destination-weights", "berth '1'"]),
])  # fmt: skip
def test_bad_input_names_the_file_or_option(case, expected, tmp_path):
    """Each user error raises WaterborneError naming the port file and key, or the argument and its option."""
    args = dict(port=ITT, vessels=2, requests=3, horizon=1800.0, seed=0, demand=None)
    if case == "no berths":
        args["port"] = SCENARIOS / "ch4_route.toml"
    elif case == "no lanes":
        args["port"] = SCENARIOS / "ch5_five_vessels.toml"
    elif case == "no scheduling":
        args["port"] = _port_without_scheduling(tmp_path)
    elif case.startswith(("vessels", "requests", "horizon", "seed")):
        key, v = case.split()
        args[key] = float(v) if key == "horizon" else int(v)
    elif case == "teu above capacity":
        args["demand"] = DemandMix(teu_sizes=(1, 5))
    elif case == "unknown berth weight":
        args["demand"] = DemandMix(origin_weights={"9": 1.0})
    else:
        args["demand"] = DemandMix(origin_weights={b: float(b == "1") for b in "123456"},
                                   destination_weights={b: float(b == "1") for b in "123456"})
    with pytest.raises(WaterborneError) as exc:
        generate_port_scenario(args["port"], args["vessels"], args["requests"], args["horizon"], args["seed"], args["demand"])
    for part in expected:
        assert part in str(exc.value), (part, str(exc.value))


def test_cli_refuses_to_overwrite(tmp_path, capsys):
    """make-port writes a new file, refuses an existing one naming --out (exit 1), replaces it with --overwrite."""
    out = tmp_path / "p.toml"
    base = ["make-port", str(ITT), "--vessels", "2", "--requests", "3", "--out", str(out)]
    assert main(base) == 0
    first = out.read_text(encoding="utf-8")
    assert main(base + ["--seed", "5"]) == 1
    assert "--out" in capsys.readouterr().err and out.read_text(encoding="utf-8") == first
    assert main(base + ["--seed", "5", "--overwrite"]) == 0
    assert out.read_text(encoding="utf-8") != first


@pytest.mark.parametrize("bad", [["--vessels", "0"], ["--requests", "-2"], ["--horizon", "0"], ["--teu", "1:"]])
def test_cli_rejects_bad_arguments(bad, tmp_path):
    """Bad numbers are argument errors (exit 2) before anything is read."""
    with pytest.raises(SystemExit) as exc:
        main(["make-port", str(ITT), "--out", str(tmp_path / "p.toml"), *bad])
    assert exc.value.code == 2
    assert not (tmp_path / "p.toml").exists()


def test_small_port_validates_and_schedules_end_to_end(tmp_path, capsys):
    """3 vessels, 8 requests: make-port, then `waterborne validate` says ok and `waterborne schedule` (the file's
    heuristic) returns a schedule the validator accepts."""
    port = tmp_path / "small.toml"
    assert main(["make-port", str(ITT), "--vessels", "3", "--requests", "8", "--seed", "3", "--out", str(port)]) == 0
    assert main(["validate", str(port)]) == 0
    assert capsys.readouterr().out.strip().endswith("ok")
    assert main(["schedule", str(port), "--solver", "heuristic", "--out", str(tmp_path / "sched")]) == 0
    assert "validator ok" in capsys.readouterr().out


@pytest.mark.slow
def test_twelve_vessels_sixty_requests_load_and_schedule(tmp_path):
    """12 vessels, 60 requests (horizon 3600 s, seed 3): the file validates and the heuristic, within the
    generated cap, returns a schedule that passes the validator."""
    from waterborne.jobs import schedule_job

    port = tmp_path / "big.toml"
    assert main(["make-port", str(ITT), "--vessels", "12", "--requests", "60", "--seed", "3", "--out", str(port)]) == 0
    assert validate_file(port) == []
    scn = load_scenario(port)
    assert (len(scn.vessels), len(scn.requests)) == (12, 60)
    done = schedule_job(port, tmp_path / "sched", solver="heuristic")
    assert done.ok, done.metrics["violations"]

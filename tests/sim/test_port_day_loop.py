"""The small port day (issue 14): 6 vessels, 25 requests over 1 h, 23 announced during the run.

Must hold: 0 separation breaches and 0 ν/τ limit steps in both loops, 0 control steps without a
validated plan, every real-time schedule valid, every request delivered, no vessel acting on a
request before its announcement, the online closed loop no worse than the rule-based dispatcher on
non-performance, and the same file giving the same dispatches and figures twice.
"""

from pathlib import Path

import pytest

from waterborne.scenario import load_scenario
from waterborne.schedule.online import scenario_initial
from waterborne.schedule.travel_times import itt_instance
from waterborne.sim.itt import itt_metrics, limit_violations, run_itt

SMALL = Path(__file__).resolve().parents[2] / "scenarios" / "port_day_small.toml"


@pytest.fixture(scope="module")
def day():
    scn = load_scenario(SMALL)
    inst, prof = itt_instance(scn)
    initial, known = scenario_initial(inst, scn)
    return scn, inst, prof, initial, known


def run(day, dispatcher, duration_s=None):
    scn, inst, prof, initial, _ = day
    return run_itt(scn, "closed" if dispatcher == "plan" else "open", initial=initial, controller="dppf-ata-fast",
                   instance=inst, profiles=prof, dispatcher=dispatcher, duration_s=duration_s)


@pytest.fixture(scope="module")
def loops(day):
    return {d: run(day, d) for d in ("plan", "rule")}


@pytest.mark.slow
def test_small_port_day_must_hold(day, loops):
    scn, inst, *_ = day
    announced = {q.id: q.announced_s for q in scn.requests}
    assert sum(a > 0 for a in announced.values()) == 23
    m = {d: itt_metrics(out) for d, out in loops.items()}
    for d, mm in m.items():
        assert mm["requests_delivered"] == inst.n_requests, d
        assert mm["separation_breaches"] == 0, d
        assert limit_violations(mm) == 0, d
        assert mm["port_day"]["dispatches"] >= 1, d
        for r in mm["requests"]:
            assert r["actual_start_s"] >= announced[r["request"]] - 1e-6, (d, r["request"])
    assert m["plan"]["no_plan_steps"] == 0
    assert m["plan"]["realtime_schedules"]["failing"] == 0
    assert m["plan"]["non_performance_rate"] <= m["rule"]["non_performance_rate"] + 1e-9
    for d in m:
        assert m[d]["port_day"]["energy_kJ_per_teu_km"] > 0, d


@pytest.mark.slow
def test_small_port_day_is_reproducible(day):
    """Two closed loops of the first 1200 s: the same dispatches (times, requests, vessels) and figures."""
    a, b = run(day, "plan", 1200.0), run(day, "plan", 1200.0)
    assert [d[:3] for d in a.dispatches] == [d[:3] for d in b.dispatches]
    assert len(a.dispatches) >= 3
    ma, mb = itt_metrics(a), itt_metrics(b)
    for k in ("non_performance_rate", "separation_breaches", "least_separation", "requests_delivered", "no_plan_steps"):
        assert ma[k] == mb[k], k

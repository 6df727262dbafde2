"""The ITT closed loop with requests announced during the run (issue 14), against the rule-based baseline.

ch7_itt.toml with requests 5, 6 and 7 announced at 600, 900 and 1200 s (445-1155 s before their
due times): no vessel may act on a request before its announcement, every request is delivered,
the safety figures hold, and the online closed loop is no worse than the rule-based dispatcher.
"""

from pathlib import Path

import pytest

from waterborne.scenario import load_scenario
from waterborne.sim.itt import itt_metrics, limit_violations, run_itt

ROOT = Path(__file__).resolve().parents[2]
ANNOUNCED = {"5": 600.0, "6": 900.0, "7": 1200.0}


def online_scenario(tmp_path):
    text = (ROOT / "scenarios" / "ch7_itt.toml").read_text(encoding="utf-8")
    for rid, t in ANNOUNCED.items():
        key = f'id = "{rid}"\norigin'
        assert key in text
        text = text.replace(key, f'id = "{rid}"\nannounced_s = {t}\norigin', 1)
    p = tmp_path / "itt_online.toml"
    p.write_text(text, encoding="utf-8")
    return load_scenario(p)


@pytest.fixture(scope="module")
def loops(tmp_path_factory):
    scn = online_scenario(tmp_path_factory.mktemp("online"))
    return {name: run_itt(scn, "closed" if name == "closed" else "open", controller="dppf-ata-fast",
                          dispatcher="rule" if name == "baseline" else "plan")
            for name in ("closed", "baseline")}


@pytest.mark.slow
def test_online_closed_loop_safe_complete_and_no_worse_than_the_rule(loops):
    m = {k: itt_metrics(v) for k, v in loops.items()}
    for name, mm in m.items():
        assert mm["requests_delivered"] == 7, name
        assert mm["separation_breaches"] == 0, name
        assert limit_violations(mm) == 0, name
        assert mm["port_day"]["announced_during_run"] == 3 and mm["port_day"]["dispatches"] == 3, name
        for r in mm["requests"]:
            # nobody came for a request before it was announced
            if r["request"] in ANNOUNCED:
                assert r["actual_start_s"] >= ANNOUNCED[r["request"]] - 1e-6, (name, r)
    assert m["closed"]["no_plan_steps"] == 0
    assert m["closed"]["realtime_schedules"]["failing"] == 0
    assert m["closed"]["non_performance_rate"] <= m["baseline"]["non_performance_rate"] + 1e-9
    # the initial schedule held only the four requests known at the start
    closed = loops["closed"]
    assert sum(len(vs.route) for vs in closed.initial.schedule.vessels) == 8

"""PPF-ATA controller: settings, recovery, a short closed loop."""

import tomllib
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from waterborne.control.base import Controller
from waterborne.control.vessel.ppf_ata import PPFATAController, PPFATASettings, make_controller
from waterborne.errors import WaterborneError
from waterborne.scenario import load_scenario, scenario_from_dict
from waterborne.sim.harness import simulate

ROOT = Path(__file__).resolve().parents[3]


@pytest.fixture(scope="module")
def route_scn():
    return load_scenario(ROOT / "scenarios" / "ch4_route.toml")


def test_settings_read_the_thesis_weights(route_scn):
    """[controller.ppf_ata] of the ch. 4 scenarios gives N_p = 20 and the weights (4.31)."""
    st = route_scn.controller.ppf_ata
    assert isinstance(st, PPFATASettings) and st.horizon == 20
    assert st.upper.w3 == 1000.0 and st.upper.w2_v == 1.0
    assert st.mpc.w4 == (1000.0, 1000.0, 100.0) and st.mpc.w7 == 100.0


@pytest.mark.parametrize(
    "raw, key",
    [({"horizon": 1}, "horizon"), ({"w4": [1, 2]}, "w4"), ({"w2": [1.0, 1.0]}, "w2"), ({"w7": -1}, "w7"),
     ({"bogus": 1}, "bogus"), ({"corner_margin": "yes"}, "corner_margin")],
)
def test_bad_settings_name_the_file_and_key(raw, key):
    """A bad [controller.ppf_ata] entry raises WaterborneError (the loader's) naming the file and the key."""
    data = tomllib.loads((ROOT / "scenarios" / "ch4_route.toml").read_text())
    data["controller"]["ppf_ata"] = raw
    with pytest.raises(WaterborneError, match=rf"my\.toml: controller\.ppf_ata\.{key}:"):
        scenario_from_dict(data, "my.toml")


def test_factory_returns_a_controller(route_scn):
    """make_controller(scenario) implements the harness's Controller protocol."""
    assert isinstance(make_controller(route_scn), Controller)


def test_closed_loop_turns_onto_the_path(route_scn):
    """From (70, 0), ψ = π at rest the vessel turns around and converges to the first segment."""
    res = simulate(route_scn, make_controller(route_scn), duration_s=130 * route_scn.sampling_time_s)
    rows = res.vessel("V1")
    assert abs(rows["cross_track_m"][0]) > 30.0
    assert np.max(np.abs(rows["cross_track_m"][-20:])) < 1.0
    assert np.max(np.abs(rows["heading_err_rad"][-20:])) < 0.05
    assert rows["u_mps"][-1] > 0.8
    assert res.recoveries == 0


def test_recovery_applies_the_shifted_tail(route_scn, monkeypatch):
    """When no QP is solved the previous plan's second input is applied and a 'recovery:' event logged."""
    ctrl = make_controller(route_scn)
    ctrl.reset(route_scn, ["V1"])
    ves = ctrl.vessels["V1"]
    x = np.asarray(route_scn.vessels[0].initial_state, float)
    out0 = ctrl.step(0.0, {"V1": x})
    plan_u = ves.plan.u.copy()
    monkeypatch.setattr(ves, "solve_step", lambda prob, *a, **k: None)
    out1 = ctrl.step(route_scn.sampling_time_s, {"V1": x})
    assert any(e.startswith("recovery:") for e in out1.events)
    np.testing.assert_allclose(out1.tau["V1"], plan_u[1])
    assert out1.log["V1"]["recovery"] == 1.0
    assert out0.log["V1"]["recovery"] == 0.0

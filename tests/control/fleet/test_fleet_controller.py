"""Fleet controllers: time-varying graphs, singletons, the controller protocol, settings."""

from pathlib import Path

import numpy as np
import pytest

from fleet_fixtures import head_on, problem, run, vessel
from waterborne.control.base import Controller
from waterborne.control.fleet.controller import FleetController, make_controller, problem_from_scenario
from waterborne.errors import WaterborneError

CH5 = Path(__file__).resolve().parents[3] / "scenarios" / "ch5_five_vessels.toml"


def test_fleet_controller_implements_the_protocol():
    """The harness's Controller protocol: name, reset, step."""
    ctrl = FleetController(problem(head_on()), "fast")
    assert isinstance(ctrl, Controller) and ctrl.name == "dppf-ata-fast"


def test_far_apart_vessels_are_singletons_and_close_ones_coupled():
    """(3.1.2): beyond D_c every vessel solves alone (no iterations); within D_c they form a subgraph."""
    far = [vessel("A", (0, 0), (500, 0), 400.0), vessel("B", (0, 2000), (500, 2000), 400.0)]
    ctrl = FleetController(problem(far), "admm")
    ctrl.reset(None, ["A", "B"])
    out = ctrl.step(0.0, {v.id: v.initial_state for v in far})
    assert out.log["A"]["subgraph_size"] == 1 and out.log["A"]["admm_iterations"] == 0
    near = [vessel("A", (0, 0), (500, 0), 400.0), vessel("B", (0, 300), (500, 300), 400.0)]
    ctrl = FleetController(problem(near), "admm")
    ctrl.reset(None, ["A", "B"])
    out = ctrl.step(0.0, {v.id: v.initial_state for v in near})
    assert out.log["A"]["subgraph_size"] == 2 and out.log["A"]["admm_iterations"] >= 1
    assert out.log["A"]["subgraph"] == out.log["B"]["subgraph"]


def test_graph_is_rebuilt_as_vessels_separate():
    """A head-on pair is coupled while within D_c and decoupled again once it has passed."""
    vs = head_on(L=800.0, arrival_s=560.0)
    ctrl = FleetController(problem(vs), "fast")
    ctrl.reset(None, ["A", "B"])
    hist, outs = run(ctrl, vs, 130)
    sizes = [o.log["A"].get("subgraph_size", 0) for o in outs]
    first = sizes.index(2.0)
    assert 1.0 in sizes[:first] or first == 0
    assert sizes[-1] == 1.0 and max(sizes) == 2.0  # coupled, then apart again


@pytest.mark.parametrize("variant", ["central", "admm", "fast"])
def test_head_on_pair_passes_safely_and_on_time(variant):
    """The symmetric encounter is resolved (no stand-off): D_s kept, arrival within Np·Ts."""
    vs = head_on(L=800.0, arrival_s=560.0)
    pb = problem(vs)
    ctrl = FleetController(pb, variant)
    ctrl.reset(None, ["A", "B"])
    hist, outs = run(ctrl, vs, 160)
    d = [np.hypot(*(h["A"][:2] - h["B"][:2])) for h in hist]
    assert min(d) >= pb.safety_distance_m
    arrived = [k for k, o in enumerate(outs) if o.done["A"] and o.done["B"]]
    assert arrived and arrived[0] * pb.sampling_time_s <= 560.0 + pb.horizon * pb.sampling_time_s


def _ch5_with(table: str, **keys):
    """The ch. 5 scenario file as a dict, with ``keys`` written into ``[controller.<table>]``."""
    import tomllib

    data = tomllib.loads(CH5.read_text())
    data.setdefault("controller", {}).setdefault(table, {}).update(keys)
    return data


def test_unknown_controller_key_names_file_and_key(tmp_path):
    """A misspelt [controller.admm] key raises WaterborneError (the loader's) naming the file, section and key."""
    from waterborne.scenario import scenario_from_dict

    with pytest.raises(WaterborneError, match=r"ch5_five_vessels\.toml: controller\.admm\.max_iteration: unknown key"):
        scenario_from_dict(_ch5_with("admm", max_iteration=10), CH5)


def test_scenario_eps_abs_is_read_at_model_scale():
    """ε_abs = 1e-2 of ch. 5.5 (model-scale metres) becomes 0.7 m at 1:70."""
    from waterborne.scenario import load_scenario

    pb = problem_from_scenario(load_scenario("scenarios/ch5_five_vessels.toml"), "fast")
    assert pb.admm.eps_abs_m == pytest.approx(0.7)
    assert pb.admm.j_max == 1000 and pb.admm.eps_rel == pytest.approx(5e-4)


def test_factory_rejects_unknown_variant():
    """make_controller with a variant other than central/admm/fast is a user error."""
    with pytest.raises(WaterborneError, match="variant"):
        make_controller(None, "gossip")


def test_projection_and_slack_keys_are_read_and_checked():
    """[controller.fast_admm] projection / fast_slack_weight reach ADMMSettings; a bad value names the section."""
    from waterborne.scenario import scenario_from_dict

    scn = scenario_from_dict(_ch5_with("fast_admm", projection="osqp", fast_slack_weight=0.0), CH5)
    pb = problem_from_scenario(scn, "fast")
    assert pb.admm.projection == "osqp" and pb.admm.fast_slack_weight == 0.0
    with pytest.raises(WaterborneError, match=r"controller\.fast_admm.*projection"):
        scenario_from_dict(_ch5_with("fast_admm", projection="dual"), CH5)

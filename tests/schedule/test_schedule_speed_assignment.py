"""Real-time speed assignment (7.34)-(7.42): routes fixed, speeds/times/berth order decided."""

from __future__ import annotations

import numpy as np
import pytest
from schedule_helpers import three_berth_instance

from waterborne.schedule import random_instance, schedule_cost
from waterborne.schedule.milp import solve_milp
from waterborne.schedule.speed_assignment import VesselState, assign_speeds, build_speed_assignment, order_hint
from waterborne.schedule.validator import validate_schedule


@pytest.fixture(scope="module")
def solved():
    inst = random_instance(np.random.default_rng(7), 5, 3, 5)
    return inst, solve_milp(inst, time_limit_s=60)


def test_discrete_speeds_reproduce_the_milp_optimum(solved):
    """With the MILP's optimal routes, discrete speed assignment finds the same total cost."""
    inst, res = solved
    assert res.status == "optimal"
    out = assign_speeds(inst, res.schedule.routes(), speeds="discrete")
    assert out.status == "optimal"
    assert validate_schedule(inst, out.schedule, discrete_speeds=True) == []
    assert out.cost_terms["total"] == pytest.approx(res.objective, rel=1e-7)


def test_continuous_speeds_cost_no_more_than_levels(solved):
    """Continuous speeds (7.41) can only help: true cost <= the discrete optimum (+0.1 %)."""
    inst, res = solved
    cont = assign_speeds(inst, res.schedule.routes())
    assert validate_schedule(inst, cont.schedule) == []
    assert cont.cost_terms["total"] <= res.objective * 1.001


def test_only_berth_order_binaries_in_continuous_mode(solved):
    """In continuous mode the only integer columns are the berth-order binaries I_ij (7.42)."""
    inst, res = solved
    model = build_speed_assignment(inst, res.schedule.routes())
    names = [n for n, b in zip(model.col_names, model.integrality) if b]
    assert names and all(n.startswith("I[") for n in names)


def test_sailing_state_bounds_the_arrival():
    """A vessel 1500 m from its next berth at t = 1000 s arrives no earlier than 1000 + 1500/u_max."""
    inst = three_berth_instance()
    d1 = inst.delivery(0)
    st = [VesselState(time_s=1000.0, remaining_distance_m=1500.0, load_teu=2.0), None]
    out = assign_speeds(inst, [[d1], []], st)
    assert out.status == "optimal"
    vis = out.schedule.vessels[0].visits[1]
    u_lo, u_hi = inst.speed_range_mps
    assert vis.arrival_s >= 1000.0 + 1500.0 / u_hi - 1e-6
    assert vis.arrival_s == pytest.approx(1000.0 + 1500.0 / vis.speed_in_mps, abs=1e-6)
    assert vis.load_on_arrival_teu == 2.0


def test_late_vessel_slows_down_when_it_can():
    """With slack before the due time the vessel sails slower than the top speed (slow steaming)."""
    inst = three_berth_instance()
    d1 = inst.delivery(0)
    out = assign_speeds(inst, [[d1], []], [VesselState(time_s=500.0, remaining_distance_m=1000.0, load_teu=2), None])
    assert out.schedule.vessels[0].visits[1].speed_in_mps < inst.speed_range_mps[1] - 1e-6


def test_at_berth_service_in_progress_keeps_its_end():
    """A service that started 30 s ago ends at now - 30 + s_i."""
    inst = three_berth_instance()
    p1, d1 = inst.pickup(0), inst.delivery(0)
    st = [VesselState(time_s=150.0, at_berth=True, arrival_s=90.0, service_elapsed_s=30.0), None]
    out = assign_speeds(inst, [[p1, d1], []], st)
    vis = out.schedule.vessels[0].visits[1]
    assert vis.departure_s == pytest.approx(150.0 - 30.0 + 100.0)


def test_berth_order_keeps_interval_between_vessels():
    """Two vessels both picking up at berth A are kept T apart by the order binaries."""
    inst = three_berth_instance()
    p1, d1, p2, d2 = inst.pickup(0), inst.delivery(0), inst.pickup(1), inst.delivery(1)
    out = assign_speeds(inst, [[p1, d1], [p2, d2]])
    assert out.status == "optimal"
    assert validate_schedule(inst, out.schedule) == []


def test_too_late_vessel_is_relaxed_not_failed():
    """A vessel that cannot make due + d_max any more still gets a schedule, flagged in the message."""
    inst = three_berth_instance()
    d1 = inst.delivery(0)
    out = assign_speeds(inst, [[d1], []], [VesselState(time_s=2500.0, remaining_distance_m=1000.0, load_teu=2), None])
    assert out.schedule is not None
    assert "relaxed" in out.message


@pytest.mark.parametrize("seed", [1, 2, 3])
def test_own_branching_matches_highs_mip(seed):
    """The LP branch-and-bound over I_ij reaches the HiGHS MIP optimum (continuous and discrete)."""
    from waterborne.schedule.backends import HighsBackend
    from waterborne.schedule.speed_assignment import solve_by_branching

    for n_req, speeds in ((5, "continuous"), (4, "discrete")):
        inst = random_instance(np.random.default_rng(seed), n_req, 3, 4)
        res = solve_milp(inst, time_limit_s=120, mip_gap=0.5)  # any good routes will do: stop at the first decent incumbent
        model = build_speed_assignment(inst, res.schedule.routes(), speeds=speeds)
        status, x, obj, nodes = solve_by_branching(model)
        ref = HighsBackend().solve(model, 30, 1e-9)
        assert status == ref.status == "optimal"
        assert obj == pytest.approx(ref.objective, rel=1e-7)
        assert model.violations(x, tol=1e-6) == []


# seeds 3 and 11 take 10-27 s each (almost all of it the MILP for the routes); seed 19 (~8 s)
# keeps the rolling order in the fast tier
@pytest.mark.parametrize("seed", [pytest.param(3, marks=pytest.mark.slow), pytest.param(11, marks=pytest.mark.slow), 19])
def test_rolling_berth_order_keeps_the_optimum_of_its_own_schedule(seed):
    """Orders fixed from the exact speed assignment's own schedule (stays > 180 s apart) give the
    same optimum with fewer free binaries; the schedule passes the validator."""
    inst = random_instance(np.random.default_rng(seed), 6, 3, 5)
    routes = solve_milp(inst, time_limit_s=60).schedule.routes()
    exact = assign_speeds(inst, routes)
    rolled = assign_speeds(inst, routes, order_hint=order_hint(exact.schedule), order_window_s=180.0)
    assert rolled.model_size["fixed_orders"] > 0
    assert rolled.objective == pytest.approx(exact.objective, rel=1e-6)
    assert validate_schedule(inst, rolled.schedule) == []


@pytest.mark.slow
def test_rolling_berth_order_falls_back_when_the_hint_is_infeasible():
    """A hint whose orders cannot be kept (every stay reversed in time) does not fail the solve:
    it is solved again with every order free (recorded as the "order_hint" relaxation), to the
    exact optimum."""
    inst = random_instance(np.random.default_rng(11), 6, 3, 5)
    routes = solve_milp(inst, time_limit_s=60).schedule.routes()
    exact = assign_speeds(inst, routes)
    reversed_hint = {n: -t for n, t in order_hint(exact.schedule).items()}
    out = assign_speeds(inst, routes, order_hint=reversed_hint, order_window_s=0.0)
    assert out.relaxed == ("order_hint",) and out.model_size["fixed_orders"] == 0  # every order free
    assert out.ok and out.objective == pytest.approx(exact.objective, rel=1e-6)
    assert validate_schedule(inst, out.schedule) == []

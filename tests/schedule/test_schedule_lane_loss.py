"""Lane time loss in the schedule: a leg takes d / u + loss (speeding up, corners, braking),
and the validator's real-time mode for schedules made from vessel states."""

from __future__ import annotations

import numpy as np
import pytest
from schedule_helpers import three_berth_instance

from waterborne.errors import WaterborneError
from waterborne.schedule import random_instance
from waterborne.schedule.milp import solve_milp
from waterborne.schedule.speed_assignment import VesselState, assign_speeds, planned_state
from waterborne.schedule.validator import validate_schedule
from waterborne.schedule.result import Schedule, VesselSchedule


def lossy(inst, seconds=30.0):
    B = len(inst.berths)
    return inst.with_lane_loss(np.full((B, B), seconds))


def legs(inst, schedule):
    """(distance, speed, travel time) of every leg between different berths."""
    L = inst.node_berth
    out = []
    for vs in schedule.vessels:
        for a, b in zip(vs.visits[:-1], vs.visits[1:]):
            d = float(inst.distance_m[L[a.node], L[b.node]])
            if d > 0:
                out.append((d, b.speed_in_mps, b.arrival_s - a.departure_s))
    return out


@pytest.fixture(scope="module")
def small():
    inst = random_instance(np.random.default_rng(3), 4, 2, 4)
    return inst, lossy(inst)


def test_milp_legs_take_distance_over_speed_plus_loss(small):
    """Every MILP leg on the lossy instance lasts d/u + 30 s; the validator agrees, and with
    arrival-only waiting rejects the same schedule on the loss-free instance (its legs are 30 s
    too long there); with free waiting the 30 s read as a hold before the berth."""
    inst, inst_l = small
    res = solve_milp(inst_l, time_limit_s=60)
    assert res.ok
    for d, u, tt in legs(inst_l, res.schedule):
        assert tt == pytest.approx(d / u + 30.0, abs=1e-5)
    assert validate_schedule(inst_l, res.schedule) == []
    bad = validate_schedule(inst.with_settings(waiting="arrival-only"), res.schedule)
    assert bad and all("takes" in m for m in bad)
    assert validate_schedule(inst, res.schedule) == []


@pytest.mark.slow
def test_loss_costs_sojourn_time_and_both_formulations_agree(small):
    """With a loss the optimum is no cheaper than without, and the thesis formulation (7.1)-(7.29)
    reaches the strong formulation's optimum on the lossy instance."""
    inst, inst_l = small
    a = solve_milp(inst, time_limit_s=60)
    b = solve_milp(inst_l, time_limit_s=60)
    c = solve_milp(inst_l, time_limit_s=120, formulation="thesis")
    assert a.status == b.status == c.status == "optimal"
    assert b.objective >= a.objective - 1e-6 * abs(a.objective)
    assert c.objective == pytest.approx(b.objective, rel=1e-6)


def test_speed_assignment_adds_the_loss_to_every_leg(small):
    """The real-time problem on fixed routes keeps d/u + loss, and a sailing vessel's remaining loss."""
    _, inst_l = small
    res = solve_milp(inst_l, time_limit_s=60)
    out = assign_speeds(inst_l, res.schedule.routes())
    assert validate_schedule(inst_l, out.schedule) == []
    for d, u, tt in legs(inst_l, out.schedule):
        assert tt == pytest.approx(d / u + 30.0, abs=1e-5)
    inst3 = lossy(three_berth_instance(), 30.0)
    d1 = inst3.delivery(0)
    st = [VesselState(time_s=1000.0, remaining_distance_m=1500.0, remaining_loss_s=12.0, load_teu=2.0), None]
    vis = assign_speeds(inst3, [[d1], []], st).schedule.vessels[0].visits[1]
    assert vis.arrival_s == pytest.approx(1000.0 + 1500.0 / vis.speed_in_mps + 12.0, abs=1e-6)


def test_lane_loss_must_be_a_non_negative_matrix(small):
    """A wrong shape or a negative loss is refused with the key named."""
    inst, _ = small
    B = len(inst.berths)
    with pytest.raises(WaterborneError, match="lane_loss_s"):
        inst.with_lane_loss(np.zeros((B + 1, B)))
    with pytest.raises(WaterborneError, match="lane_loss_s"):
        inst.with_lane_loss(-np.ones((B, B)))


# ---------------------------------------------------------------- real-time validation
@pytest.fixture(scope="module")
def realtime(small):
    """A real-time schedule made from the planned state at the middle of the MILP schedule."""
    _, inst_l = small
    res = solve_milp(inst_l, time_limit_s=60)
    ends = [vs.visits[-1].departure_s for vs in res.schedule.vessels if vs.used]
    t = 0.5 * (min(v.visits[1].arrival_s for v in res.schedule.vessels if v.used) + min(ends))
    inst_t, routes, states, vessels = planned_state(inst_l, res.schedule, t)
    full_routes, full_states = [[] for _ in range(inst_l.n_vessels)], [VesselState(time_s=t) for _ in range(inst_l.n_vessels)]
    for v, r, s in zip(vessels, routes, states):
        full_routes[v], full_states[v] = r, s
    out = assign_speeds(inst_t, full_routes, full_states)
    assert out.ok
    return inst_t, out.schedule, full_states, {n for r in full_routes for n in r}


def test_realtime_schedule_passes_the_validator(realtime):
    """A schedule from measured states passes the rules in the validator's real-time mode."""
    inst_t, sched, states, nodes = realtime
    # the mid-schedule instant has at least one vessel under way or at a berth (not only starts)
    assert any(s is not None and (s.at_berth or s.remaining_distance_m > 0) for s in states)
    assert validate_schedule(inst_t, sched, states=states, nodes=nodes) == []


def _replace_visit(sched, k, pos, **kw):
    vs = sched.vessels[k]
    visits = list(vs.visits)
    from dataclasses import replace

    visits[pos] = replace(visits[pos], **kw)
    out = list(sched.vessels)
    out[k] = VesselSchedule(vs.vessel, tuple(visits))
    return Schedule(vessels=tuple(out))


def test_realtime_validator_catches_tampering(realtime):
    """Moving an arrival, dropping a node still to serve, or re-serving a past node is reported."""
    inst_t, sched, states, nodes = realtime
    k = next(i for i, vs in enumerate(sched.vessels) if len(vs.visits) > 2)
    late = _replace_visit(sched, k, 2, arrival_s=sched.vessels[k].visits[2].arrival_s + 50.0)
    assert validate_schedule(inst_t, late, states=states, nodes=nodes)
    vs = sched.vessels[k]
    dropped = Schedule(vessels=tuple(VesselSchedule(v.vessel, v.visits[:-1]) if i == k else v
                                     for i, v in enumerate(sched.vessels)))
    assert any("never" in m for m in validate_schedule(inst_t, dropped, states=states, nodes=nodes))
    last = vs.visits[-1].node
    assert any("served already" in m for m in validate_schedule(inst_t, sched, states=states, nodes=nodes - {last}))

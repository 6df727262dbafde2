"""The scheduling MILP (7.1)-(7.29): strong vs thesis formulation, model structure, validity."""

from __future__ import annotations

import numpy as np
import pytest
from schedule_helpers import three_berth_instance

from waterborne.errors import WaterborneError
from waterborne.schedule import Weights, random_instance, schedule_cost
from waterborne.schedule.examples import table_7_1_instance
from waterborne.schedule.milp import build_milp, encode, solve_milp
from waterborne.schedule.validator import validate_schedule


@pytest.mark.parametrize("seed", [0, 3])
def test_strong_optimum_equals_thesis_optimum(seed):
    """On random 3-request, 2-vessel ports the strong and the thesis model agree on the optimum."""
    inst = random_instance(np.random.default_rng(seed), 3, 2, 4)
    strong = solve_milp(inst, time_limit_s=60)
    thesis = solve_milp(inst, time_limit_s=60, formulation="thesis")
    assert strong.status == thesis.status == "optimal"
    assert strong.objective == pytest.approx(thesis.objective, rel=1e-6)
    assert validate_schedule(inst, strong.schedule, discrete_speeds=True) == []
    assert validate_schedule(inst, thesis.schedule, discrete_speeds=True) == []


@pytest.mark.slow
@pytest.mark.parametrize("seed", [1, 2, 4, 5, 6, 7])
def test_strong_optimum_equals_thesis_optimum_more_seeds(seed):
    """Same agreement on more random ports, including different start berths."""
    inst = random_instance(np.random.default_rng(seed), 3, 2, 4, same_start=seed % 2 == 0)
    strong = solve_milp(inst, time_limit_s=120)
    thesis = solve_milp(inst, time_limit_s=120, formulation="thesis")
    assert strong.status == thesis.status == "optimal"
    assert strong.objective == pytest.approx(thesis.objective, rel=1e-6)


def test_model_objective_equals_schedule_cost():
    """The solver's objective equals (7.1) recomputed from the decoded visits."""
    inst = random_instance(np.random.default_rng(11), 4, 2, 5)
    res = solve_milp(inst, time_limit_s=60)
    assert res.status == "optimal"
    assert res.objective == pytest.approx(schedule_cost(inst, res.schedule)["total"], rel=1e-7)


def test_encoded_valid_schedule_is_feasible_in_the_model():
    """A validator-approved schedule, encoded, satisfies every row of the strong model."""
    inst = random_instance(np.random.default_rng(5), 4, 2, 5)
    res = solve_milp(inst, time_limit_s=60)
    model = build_milp(inst)
    x = encode(inst, model, res.schedule)
    assert x is not None
    assert model.violations(x, tol=1e-5) == []
    assert model.objective(x) == pytest.approx(res.objective, rel=1e-7)


def test_strong_model_eliminates_impossible_arcs():
    """No arc delivery -> own pickup, start -> delivery, or pickup -> sink in the strong model."""
    inst = random_instance(np.random.default_rng(2), 4, 2, 5)
    model = build_milp(inst)
    arcs = {(i, j) for i, j, _ in model.index.arcs}
    K = inst.n_vessels
    for r in range(inst.n_requests):
        assert (inst.delivery(r), inst.pickup(r)) not in arcs
        assert (inst.pickup(r), -1) not in arcs
        for v in range(K):
            assert (v, inst.delivery(r)) not in arcs
    assert all((v, -1) in arcs for v in range(K))


def test_symmetry_breaking_puts_first_request_on_first_vessel():
    """With identical vessels request 1 may only ride the first vessel (bound fixed to 0)."""
    inst = random_instance(np.random.default_rng(2), 4, 3, 5)
    model = build_milp(inst)
    z = model.index.assign
    assert model.col_hi[z[0, 1]] == 0.0 and model.col_hi[z[0, 2]] == 0.0
    assert model.col_hi[z[1, 2]] == 0.0 and model.col_hi[z[1, 1]] == 1.0


@pytest.mark.parametrize("formulation", ["strong", "thesis"])
def test_model_index_points_at_the_named_columns(formulation):
    """The builder's frozen index (MilpIndex / ThesisIndex) gives for every family the column its name says."""
    import dataclasses

    from waterborne.schedule.milp import MilpIndex, ThesisIndex

    inst = random_instance(np.random.default_rng(2), 3, 2, 4)
    model = build_milp(inst, formulation)
    idx, names, K = model.index, model.col_names, inst.n_vessels
    assert isinstance(idx, MilpIndex if formulation == "strong" else ThesisIndex)
    with pytest.raises(dataclasses.FrozenInstanceError):
        idx.arcs = ()
    for i in range(inst.n_nodes):
        a, sg = idx.arrival[i], idx.service_start[i]
        assert names[a] == (f"t[{i}]" if i < K else f"a[{i}]")
        assert names[sg] == (f"t[{i}]" if i < K else f"sigma[{i}]")
    if formulation == "thesis":
        for (i, j, v), c in idx.x.items():
            assert names[c] == f"x[{i},{j},{v}]"
            assert [names[b] for b, _ in idx.speed[i, j, v]] == [f"b[{i},{j},{r},{v}]" for _, r in idx.speed[i, j, v]]
        return
    assert all(names[c] == f"delay[{i}]" for i, c in idx.delay.items())
    for r in range(inst.n_requests):
        assert [names[c] for c in idx.assign[r]] == [f"z[{r},{v}]" for v in range(K)]
    for i, j, cols in idx.arcs:
        for c, r in cols:
            assert names[c] == (f"b[{i},{j},{r}]" if r >= 0 else (f"x[{i},sink]" if j == -1 else f"x[{i},{j}]"))
    assert all(names[f] == f"f[{i},{j}]" for (i, j), f in idx.load_flow.items())
    for i, j, order, different in idx.berth_pairs:
        assert (names[order], names[different]) == (f"I[{i},{j}]", f"S[{i},{j}]")
    assert not idx.arrival.flags.writeable and not idx.assign.flags.writeable


def test_berth_interval_binding_changes_schedule():
    """Raising T from 60 s to 400 s at berth A forces a delay (priced c6) on a tight port."""
    reqs = [
        {"id": "r1", "origin": "A", "destination": "B", "volume_teu": 2, "release_s": 100, "due_s": 900},
        {"id": "r2", "origin": "A", "destination": "C", "volume_teu": 1, "release_s": 100, "due_s": 800},
    ]
    inst = three_berth_instance(requests=reqs, capacity_teu=2)
    base = solve_milp(inst, time_limit_s=30)
    assert base.status == "optimal"
    assert validate_schedule(inst, base.schedule, hard_windows=True) == []
    assert base.cost_terms["c6"] == 0.0
    wide = three_berth_instance(requests=reqs, capacity_teu=2, berth_interval_s=400.0)
    res = solve_milp(wide, time_limit_s=30)
    assert res.status == "optimal"
    assert validate_schedule(wide, res.schedule) == []
    assert res.cost_terms["c6"] == pytest.approx(100.0 * wide.weights.c6, rel=1e-6)
    assert validate_schedule(inst, res.schedule) == []  # also valid for the looser T


def test_scip_backend_matches_highs():
    """SCIP and HiGHS reach the same optimum on a small instance."""
    inst = random_instance(np.random.default_rng(0), 3, 2, 4)
    a = solve_milp(inst, time_limit_s=60)
    b = solve_milp(inst, time_limit_s=60, backend="scip")
    assert a.status == b.status == "optimal"
    assert a.objective == pytest.approx(b.objective, rel=1e-5)


def test_volume_over_capacity_is_diagnosed():
    """A request larger than Q raises WaterborneError naming the request and both numbers."""
    inst = three_berth_instance(capacity_teu=1.5)
    with pytest.raises(WaterborneError, match=r"request r1 \(A -> B\): volume 2 TEU exceeds the vessel capacity Q = 1.5 TEU"):
        solve_milp(inst)


def test_unreachable_due_time_is_diagnosed():
    """A request that cannot be delivered even at the maximum delay is named with its times."""
    inst = three_berth_instance(
        requests=[
            {"id": "r1", "origin": "A", "destination": "B", "volume_teu": 2, "release_s": 100, "due_s": 300},
            {"id": "r2", "origin": "A", "destination": "C", "volume_teu": 1, "release_s": 100, "due_s": 3000},
        ],
        max_delay_s=50.0,
    )
    with pytest.raises(WaterborneError, match=r"request r1 \(A -> B\): cannot be delivered in time even at the maximum delay"):
        solve_milp(inst)


def test_unknown_backend_is_rejected():
    """Asking for a solver that is not registered names the known ones."""
    with pytest.raises(WaterborneError, match="expected one of"):
        solve_milp(three_berth_instance(), backend="nosuchsolver")


def test_table_7_1_stand_in_is_solved_to_optimality():
    """Table 7.1 (stand-in network): optimal, valid, windows met, T >= 60 s, load <= 4 TEU."""
    inst = table_7_1_instance()
    res = solve_milp(inst, time_limit_s=120)
    assert res.status == "optimal"
    assert validate_schedule(inst, res.schedule, hard_windows=True, discrete_speeds=True) == []
    for vs in res.schedule.vessels:
        for v in vs.visits:
            assert v.load_on_arrival_teu + inst.node_load[v.node] <= inst.capacity_teu + 1e-9
    assert res.cost_terms["c5"] == 0.0 and res.cost_terms["c6"] == 0.0


@pytest.mark.parametrize("seed, c56", [(8, 1e8), (9, 1e8), (8, 1e3)])
def test_window_tightening_is_exact(seed, c56):
    """Bound tightening of w_max/d_max (stages A, B) gives the optimum of the untightened model."""
    inst = random_instance(np.random.default_rng(seed), 4, 2, 4, max_wait_s=900, max_delay_s=900,
                           window_slack=(1.0, 1.6))
    inst = inst.with_settings(weights=Weights(c5=c56, c6=c56))
    a = solve_milp(inst, time_limit_s=120)
    b = solve_milp(inst, time_limit_s=120, tighten=False)
    assert a.status == b.status == "optimal"
    assert a.objective == pytest.approx(b.objective, rel=1e-6)


@pytest.mark.parametrize("due_r2, delay_s, cap", [(1250, 50.0, "60"), (1100, 200.0, "300")])
def test_window_tightening_is_exact_when_a_delay_is_unavoidable(due_r2, delay_s, cap):
    """One vessel, two requests: r2 must end late. Stage A (no wait, no delay) is infeasible, the capped
    stage A gives the bound, and the tightened optimum equals the untightened one (delay included)."""
    reqs = [
        {"id": "r1", "origin": "A", "destination": "B", "volume_teu": 2, "release_s": 100, "due_s": 900},
        {"id": "r2", "origin": "A", "destination": "C", "volume_teu": 1, "release_s": 100, "due_s": due_r2},
    ]
    inst = three_berth_instance(requests=reqs, capacity_teu=2, vessel_ids=["V1"], start_berth=["A"])
    inst = inst.with_settings(max_wait_s=600, max_delay_s=600)
    a = solve_milp(inst, time_limit_s=60)
    b = solve_milp(inst, time_limit_s=60, tighten=False)
    assert a.status == b.status == "optimal"
    assert a.objective == pytest.approx(b.objective, rel=1e-9)
    assert a.cost_terms["c6"] == pytest.approx(inst.weights.c6 * delay_s, rel=1e-6)
    assert "stage A (no wait, no delay): infeasible" in a.message
    assert f"stage A (wait, delay <= {cap} s): optimal" in a.message


def test_conflicting_pair_is_named():
    """One vessel cannot serve two tight requests: the diagnosis names the pair."""
    from waterborne.schedule.diagnose import diagnose_conflicts

    reqs = [
        {"id": "r1", "origin": "A", "destination": "B", "volume_teu": 2, "release_s": 100, "due_s": 900},
        {"id": "r2", "origin": "A", "destination": "C", "volume_teu": 1, "release_s": 100, "due_s": 800},
    ]
    inst = three_berth_instance(requests=reqs, capacity_teu=2, vessel_ids=["V1"], start_berth=["A"])
    assert solve_milp(inst, time_limit_s=30).status == "infeasible"
    msgs = diagnose_conflicts(inst)
    assert len(msgs) == 1 and msgs[0].startswith("requests r1 and r2 cannot both be served by the fleet of 1 vessel(s)")

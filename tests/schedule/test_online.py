"""Online dispatching (issue 14): insertion with fixed route heads, relocation, the rule-based baseline."""

import numpy as np
import pytest

from waterborne.schedule.instance import ITTInstance
from waterborne.schedule.online import (Anchor, InsertionModel, insert_requests, known_requests, lift_schedule,
                                        nearest_vessel_routes, solve_known)
from waterborne.schedule.result import Schedule, Visit, VesselSchedule


def line_port(requests, vessels=("A", "A"), capacity=4.0):
    """Berths A, B, C, D on a line 1000 m apart (distances along it), two vessels, speed 2-5 m/s."""
    xs = np.array([0.0, 1000.0, 2000.0, 3000.0])
    return ITTInstance.from_arrays(
        berths=("A", "B", "C", "D"), distance_m=np.abs(xs[:, None] - xs[None, :]), requests=requests,
        start_berth=list(vessels), capacity_teu=capacity, speed_levels_mps=[2.0, 5.0], service_s=60.0,
        berth_interval_s=0.0, max_wait_s=1e4, max_delay_s=1e4)


def req(i, o, d, rel=0.0, due=3000.0, q=1.0):
    return {"id": str(i), "origin": o, "destination": d, "volume_teu": q, "release_s": rel, "due_s": due}


def test_known_requests_and_lift():
    """Only requests announced by t are known; a subset schedule's nodes map onto the full instance."""
    inst = line_port([req(1, "A", "B"), req(2, "B", "C"), req(3, "C", "D")])
    assert known_requests(np.array([0.0, 500.0, 0.0]), 0.0) == [0, 2]
    sub = inst.subset([0, 2])  # K = 2, sub n = 2: pickups 2, 3, deliveries 4, 5
    sched = Schedule((VesselSchedule(0, (Visit(0, 0, 0, 0), Visit(3, 1, 1, 2), Visit(5, 3, 3, 4))),
                      VesselSchedule(1, (Visit(1, 0, 0, 0), Visit(2, 1, 1, 2), Visit(4, 3, 3, 4)))))
    lifted = lift_schedule(inst, sched, [0, 2])
    assert lifted.routes() == [[inst.pickup(2), inst.delivery(2)], [inst.pickup(0), inst.delivery(0)]]
    assert sub.n_requests == 2


def test_solve_known_uses_only_the_known_requests():
    """The initial schedule is solved on the known requests only and numbered as the full instance."""
    inst = line_port([req(1, "A", "B"), req(2, "B", "C"), req(3, "C", "D")])
    seen = []

    def solve(i):
        seen.append(i.request_ids)
        from waterborne.schedule.result import ScheduleResult
        return ScheduleResult("optimal", Schedule((VesselSchedule(0, (Visit(0, 0, 0, 0), Visit(2, 1, 1, 2), Visit(3, 3, 3, 4))),
                                                   VesselSchedule(1, (Visit(1, 0, 0, 0),)))))

    res, known = solve_known(inst, np.array([0.0, 900.0, 900.0]), solve)
    assert seen == [("1",)] and known == [0]
    assert res.schedule.routes() == [[inst.pickup(0), inst.delivery(0)], []]


def test_insertion_keeps_the_fixed_head_and_picks_the_near_vessel():
    """A vessel sailing to a fixed node keeps it first; the new request goes to the vessel whose
    anchor is at its origin (less distance, on time) and pickup precedes delivery."""
    inst = line_port([req(1, "A", "D"), req(2, "C", "D")], vessels=("A", "C"))
    K, n = 2, 2
    routes = [[K + 0, K + n + 0], []]  # V1 carries request 1 from A: its pickup is fixed (being served)
    anchors = [Anchor(0, 100.0, 1.0, 1), Anchor(2, 100.0, 0.0, 0)]
    out = insert_requests(inst, routes, anchors, [1])
    assert out[0][0] == K + 0  # fixed head kept
    v = next(k for k, r in enumerate(out) if K + 1 in r)
    r = out[v]
    assert r.index(K + 1) < r.index(K + n + 1)
    # V1 would sail A->C->D with request 1 on board anyway: inserting there costs no extra
    # distance, V2 would start a route (c1): either is fine, but never a route that breaks capacity
    model = InsertionModel(inst)
    for k in range(2):
        assert model.cost(anchors[k], out[k][anchors[k].fixed:]) is not None


def test_insertion_respects_capacity():
    """With Q = 2 and 2 TEU on board, a 1-TEU request may only be picked up after the delivery."""
    inst = line_port([req(1, "A", "D", q=2.0), req(2, "B", "C", q=1.0)], vessels=("A",), capacity=2.0)
    K, n = 1, 2
    out = insert_requests(inst, [[K + 0, K + n + 0]], [Anchor(0, 0.0, 2.0, 1)], [1])
    r = out[0]
    assert r.index(K + 1) > r.index(K + n + 0)


def test_late_request_still_inserted_with_least_delay():
    """A request that cannot be on time anywhere is still inserted (delivered late, not dropped)."""
    inst = line_port([req(1, "A", "D", due=300.0)], vessels=("A",))
    out = insert_requests(inst, [[]], [Anchor(0, 0.0)], [0])
    assert out == [[1, 2]]
    t = InsertionModel(inst).times(Anchor(0, 0.0), out[0])
    assert t[-1][1] > 300.0  # the delivery ends after the due time: late, but in the route


def test_relocation_moves_a_request_to_a_better_vessel():
    """A request first put on a far vessel moves when a later insertion makes another vessel better,
    but a request whose pickup is fixed (cargo on board) never moves."""
    inst = line_port([req(1, "D", "C", due=2000.0), req(2, "A", "B", due=900.0)], vessels=("A", "D"))
    K, n = 2, 2
    # request 1 wrongly on V1 (at A, 3000 m away); V2 lies at D, its origin
    routes = [[K + 0, K + n + 0], []]
    out = insert_requests(inst, routes, [Anchor(0, 0.0), Anchor(3, 0.0)], [1])
    assert K + 0 in out[1]  # relocated to the vessel at its origin
    fixed = insert_requests(inst, routes, [Anchor(3, 0.0, 1.0, 1), Anchor(3, 0.0)], [1])
    assert fixed[0][:1] == [K + 0] and K + n + 0 in fixed[0]


def test_nearest_vessel_rule():
    """The baseline gives each request, earliest due first, to the vessel that reaches its origin first."""
    inst = line_port([req(1, "D", "C", due=2000.0), req(2, "A", "B", due=900.0)], vessels=("A", "D"))
    K, n = 2, 2
    out = nearest_vessel_routes(inst, [[], []], [Anchor(0, 0.0), Anchor(3, 0.0)], [0, 1], 4.0)
    assert out == [[K + 1, K + n + 1], [K + 0, K + n + 0]]
    # both at A: request 2 (due first) to V1, then request 1 to V2 (V1 is busy until later)
    out = nearest_vessel_routes(inst, [[], []], [Anchor(0, 0.0), Anchor(0, 0.0)], [0, 1], 4.0)
    assert out == [[K + 1, K + n + 1], [K + 0, K + n + 0]]


@pytest.mark.parametrize("passes", [0, 2])
def test_insertion_is_deterministic(passes):
    """Same inputs, same routes (deterministic budget)."""
    rng = np.random.default_rng(4)
    b = ["A", "B", "C", "D"]
    reqs = []
    for i in range(8):
        o, d = rng.choice(4, 2, replace=False)
        reqs.append(req(i + 1, b[o], b[d], rel=float(i * 100), due=float(i * 100 + 2500)))
    inst = line_port(reqs, vessels=("A", "C"))
    anchors = [Anchor(0, 0.0), Anchor(2, 0.0)]
    a = insert_requests(inst, [[], []], anchors, list(range(8)), passes=passes)
    assert a == insert_requests(inst, [[], []], anchors, list(range(8)), passes=passes)
    assert sorted(x for r in a for x in r) == list(range(2, 2 + 16))


def test_relocation_leaves_requests_that_are_not_movable():
    """Only the requests in ``movable`` (and the new ones) are relocated: a request of the initial
    schedule on the far vessel stays there."""
    inst = line_port([req(1, "D", "C", due=2000.0), req(2, "A", "B", due=900.0)], vessels=("A", "D"))
    K, n = 2, 2
    routes = [[K + 0, K + n + 0], []]
    out = insert_requests(inst, routes, [Anchor(0, 0.0), Anchor(3, 0.0)], [1], movable=[])
    assert out[0][out[0].index(K + 0):].count(K + n + 0) == 1 and K + 0 in out[0]
    assert K + 0 in insert_requests(inst, routes, [Anchor(0, 0.0), Anchor(3, 0.0)], [1], movable=[0])[1]

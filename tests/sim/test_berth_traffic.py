"""The berth approach protocol's bookkeeping: zone holders, holding points, the start layout (issue 13)."""

from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from waterborne.errors import WaterborneError
from waterborne.guidance.berth_zones import BerthZone, berth_zones
from waterborne.scenario import load_scenario
from waterborne.schedule.travel_times import lane_settings
from waterborne.sim.berth_traffic import BerthTraffic, start_layout

ROOT = Path(__file__).resolve().parents[2]


def _zones():
    a = BerthZone("A", np.array([0.0, 0.0]), 100.0, (np.array([0.0, 150.0]), np.array([0.0, -150.0])))
    b = BerthZone("B", np.array([1000.0, 0.0]), 100.0, (np.array([1000.0, 150.0]),))
    return {"A": a, "B": b}


def _bare_controller(scn, inst, inner):
    """An ITT executor with only what the berth protocol's methods read: no schedule, no simulation."""
    from waterborne.sim.itt import ITTController

    ctrl = ITTController.__new__(ITTController)
    ctrl.inst, ctrl.scn, ctrl.inner = inst, scn, inner
    ctrl.zones = berth_zones(scn, lane_settings(scn))
    ctrl.traffic = BerthTraffic(ctrl.zones)
    ctrl._speed_of, ctrl._arrival_of = {}, {}
    return ctrl


def test_one_vessel_per_zone_until_it_has_left_the_circle():
    tr = BerthTraffic(_zones())
    assert tr.enter("V1", "A") and tr.enter("V1", "A")  # asking again keeps it
    assert not tr.enter("V2", "A") and tr.wanted == {"A": "V2"}
    assert tr.release_left("V1", (50.0, 0.0), keep=set()) == []  # still inside
    assert tr.release_left("V1", (300.0, 0.0), keep={"A"}) == []  # kept while bound there
    assert tr.release_left("V1", (300.0, 0.0), keep=set()) == ["A"]
    assert tr.enter("V2", "A") and tr.holder["A"] == "V2" and "A" not in tr.wanted


def test_holding_points_are_reserved_nearest_first_then_at_the_nearest_other_berth():
    tr = BerthTraffic(_zones())
    (k1, p1), (k2, p2) = tr.reserve_hold("V1", "A", (0.0, 400.0)), tr.reserve_hold("V2", "A", (0.0, 400.0))
    assert k1 == ("A", 0) and np.allclose(p1, [0, 150]) and k2 == ("A", 1)
    k3, p3 = tr.reserve_hold("V3", "A", (0.0, 0.0))
    assert k3 == ("B", 0)
    assert tr.reserve_hold("V4", "A", (0.0, 0.0)) is None
    tr.free_hold("V1")
    assert tr.reserve_hold("V4", "A", (0.0, 0.0))[0] == ("A", 0)


def test_start_layout_keeps_one_hull_on_a_shared_start_berth():
    """ch7_itt: V1-V3 all start on berth 1. The one of highest priority stays on the berth point, the others
    start at rest at its holding points facing the berth; the scenario's vessel order is kept."""
    scn = load_scenario(ROOT / "scenarios" / "ch7_itt.toml")
    zones = berth_zones(scn, lane_settings(scn))
    moved_scn, moved = start_layout(scn, zones, {"V1": 0.0, "V2": 5.0, "V3": 1.0})
    assert [v.id for v in moved_scn.vessels] == ["V1", "V2", "V3"]
    assert sorted(moved) == ["V1", "V3"] and moved["V3"] == ("1", 0) and moved["V1"] == ("1", 1)
    x = {v.id: np.asarray(v.initial_state) for v in moved_scn.vessels}
    assert np.allclose(x["V2"][:2], zones["1"].position)
    for vid, (b, k) in moved.items():
        assert np.allclose(x[vid][:2], zones[b].holding_points[k]) and np.allclose(x[vid][3:], 0.0)
        to_berth = zones[b].position - x[vid][:2]
        assert abs(np.arctan2(to_berth[1], to_berth[0]) - x[vid][2]) < 1e-9


def test_more_vessels_on_a_start_berth_than_holding_points_is_refused():
    scn = load_scenario(ROOT / "scenarios" / "ch7_itt.toml")
    zones = {b: BerthZone(b, z.position, z.radius_m, z.holding_points[:1])
             for b, z in berth_zones(scn, lane_settings(scn)).items()}
    with pytest.raises(WaterborneError, match=r"ch7_itt.toml: vessels: 3 vessels start at berth '1'.*holding_points"):
        start_layout(scn, zones)


def test_a_holding_point_being_left_is_not_given_away_until_its_hull_is_clear():
    """A vessel cleared out of a holding point may turn on the spot first: its point stays reserved until its
    hull is D_s from it, and a point with another hull on it is never handed out."""
    tr = BerthTraffic(_zones())
    (k1, p1) = tr.reserve_hold("V1", "A", (0.0, 400.0))
    tr.leave_hold("V1")
    k2, _ = tr.reserve_hold("V2", "A", (0.0, 400.0))
    assert k2 == ("A", 1)  # not V1's point
    tr.release_left_holds("V1", p1 + np.array([30.0, 0.0]), 100.0)  # still turning there
    assert tr.reserve_hold("V3", "A", (0.0, 400.0))[0] == ("B", 0)
    tr.free_hold("V3")
    tr.release_left_holds("V1", p1 + np.array([150.0, 0.0]), 100.0)
    assert tr.reserve_hold("V3", "A", (0.0, 400.0))[0] == ("A", 0)
    tr.free_hold("V3")
    # a hull sitting on a free point (a parked vessel, say): that point is skipped
    assert tr.reserve_hold("V4", "A", (0.0, 400.0), others=[p1 + np.array([5.0, 0.0])], clear_m=100.0)[0] == ("B", 0)


def test_a_leg_from_a_holding_point_goes_round_the_zone_it_waited_by():
    """A vessel that waited at a holding point of berth 3 and sails for berth 4 (231 m away on the busy port)
    joins the lane outside every zone but berth 4's: the lane's second waypoint lies inside berth 3's zone,
    and the straight run to it passed the hull moored at berth 3 at 49 m (open loop, one schedule)."""
    from waterborne.port import Route
    from waterborne.sim.berth_service import Mission
    from waterborne.schedule.travel_times import itt_instance

    scn = load_scenario(ROOT / "scenarios" / "ch7_busy_port.toml")
    inst, _ = itt_instance(scn)
    legs = []

    class Inner:
        def assign_leg(self, vid, leg):
            legs.append(leg)

    ctrl = _bare_controller(scn, inst, Inner())
    node = next(n for n in range(inst.n_vessels, inst.n_nodes) if inst.berths[inst.node_berth[n]] == "4")
    m = Mission(vessel="V3", index=2, nodes=[node], berth="3")
    m.hold_key = ("3", 0)
    m.hold_xy = ctrl.traffic.claim_hold("V3", m.hold_key)
    start = m.hold_xy.copy()
    ctrl._start_leg(m, 0.0, [])
    route: Route = legs[0].route
    pts = np.array([route.point_at(s) for s in np.arange(0.0, route.length, 2.0)])
    b3 = ctrl.zones["3"]
    assert np.allclose(route.waypoints[0], start)
    assert min(b3.distance(p) for p in pts) >= b3.radius_m
    assert np.allclose(route.waypoints[-1], scn.berths["4"].position)


def test_a_vessel_asks_by_its_straight_distance_where_its_lane_runs_past_the_berth_first():
    """A lane that passes its berth before it turns in (along the lane 440 m to go, 103 m from the berth
    point) asks for the zone once the straight distance falls to the zone radius plus its braking distance
    plus 30 m: with the zone held by a moored hull, the vessel turns off there. By the distance along the lane alone it sailed on inside the zone, 92 m from the
    hull moored there (a generated 12-vessel port, open loop)."""
    from waterborne.port import Route
    from waterborne.sim.berth_service import SAILING, Mission
    from waterborne.schedule.travel_times import itt_instance

    scn = load_scenario(ROOT / "scenarios" / "ch7_busy_port.toml")
    inst, _ = itt_instance(scn)
    legs = []

    class Inner:
        brake_mps2 = 0.14

        def assign_leg(self, vid, leg):
            legs.append((vid, leg))

        def hold(self, vid, xy, heading):
            pass

    ctrl = _bare_controller(scn, inst, Inner())
    p = scn.berths["4"].position
    ctrl.traffic.take("V2", "4")  # moored at berth 4
    route = Route(np.array([p + [300.0, -90.0], p + [-150.0, -90.0], p + [-150.0, 0.0], p]))
    m = Mission(vessel="V1", index=0, nodes=[], berth="1", phase=SAILING, leg_route=route)
    m.stage, m.bound_for = "lane", "4"
    x = np.array([p[0] + 50.0, p[1] - 90.0, np.pi, 3.0, 0.0, 0.0])
    ctrl.missions = {"V1": m, "V2": Mission(vessel="V2", index=1, nodes=[], berth="4")}
    ctrl._last_states = {"V1": x, "V2": np.array([p[0], p[1], 0.0, 0.0, 0.0, 0.0])}
    assert route.length - route.project((x[0], x[1]))[0] > 400.0
    assert ctrl._must_ask(m, x)
    far = x.copy()
    far[0] += 250.0  # 277 m from the berth point: beyond the last point it can stop short of the zone
    assert not ctrl._must_ask(m, far)
    ctrl._keep_zones(0.0, m, x, [])
    assert m.stage == "to_hold" and not m.cleared
    assert legs and legs[-1][0] == "V1"


def _busy_port_controller():
    """A bare executor on the busy port whose follower records where it is told to hold each vessel:
    (scenario, instance, controller, {vessel: hold position})."""
    from waterborne.schedule.travel_times import itt_instance

    scn = load_scenario(ROOT / "scenarios" / "ch7_busy_port.toml")
    inst, _ = itt_instance(scn)
    held = {}

    class Inner:
        legs = {}  # vessel -> the last leg it was given

        def hold(self, vid, xy, heading):
            held[vid] = np.asarray(xy, float).copy()

        def assign_leg(self, vid, leg):
            held.pop(vid, None)
            self.legs[vid] = leg

        def turning(self, vid):
            return False

    return scn, inst, _bare_controller(scn, inst, Inner()), held


def _stall_controller():
    from waterborne.sim.berth_service import SAILING, Mission

    scn, inst, ctrl, held = _busy_port_controller()
    p = scn.berths["4"].position
    ctrl.traffic.take("V1", "4")  # V1 leaving berth 4, still inside its zone
    key, hold_xy = ctrl.traffic.reserve_hold("V3", "4", p)
    m = Mission(vessel="V3", index=2, nodes=[], berth="1", phase=SAILING)
    m.stage, m.bound_for, m.hold_key, m.hold_xy = "to_hold", "4", key, hold_xy
    v1 = Mission(vessel="V1", index=0, nodes=[], berth="4", phase=SAILING)
    ctrl.missions = {"V1": v1, "V3": m}
    return ctrl, m, p, held


@pytest.mark.parametrize("case", ["blocked", "moving", "alone", "in_the_way", "by_the_berth"])
def test_a_vessel_turning_off_that_stands_next_to_a_sailing_one_waits_where_it_stands(case):
    """V3 turns off for berth 4 while V1 leaves it; V3 stands (u < 0.3 m/s) 110 m from V1, which sails: after
    30 s it stops where it is and waits for its zone there, a stationary hull the other's reference passes
    (a generated 6-vessel port had the two stand 110 m apart for 420 s). Not while it moves, nor with no sailing
    vessel near it, nor where V1's leg passes within D_s + 30 m of it (a 6-vessel port had V6 stand on the lane
    at F4 and V4, leaving berth 4 along that lane, pass it at 9.5 m)."""
    from waterborne.port import Route
    from waterborne.sim.berth_service import HOLDING, SAILING

    ctrl, m, p, held = _stall_controller()
    x3 = np.array([p[0] + 40.0, p[1] - (205.0 if case != "by_the_berth" else 110.0), 0.0,
                   0.0 if case != "moving" else 2.0, 0.0, 0.0])  # by_the_berth: outside the zone, within D_s + 30 m
    x1 = np.array([p[0] + 40.0, p[1] - 95.0 if case != "alone" else p[1] + 60.0, 0.0, 0.5, 0.0, 0.0])
    # V1's leg: away from V3 (north-east), or (in_the_way) on past V3 at 60 m
    end = x3[:2] + np.array([60.0, -300.0]) if case == "in_the_way" else x1[:2] + np.array([300.0, 300.0])
    ctrl.missions["V1"].leg_route = Route(np.array([x1[:2], end]))
    assert not any(z.inside(x3[:2]) for z in ctrl.zones.values())
    ctrl._last_states = {"V1": x1, "V3": x3}
    events = []
    for t in np.arange(0.0, 36.0, 4.0):
        ctrl._keep_zones(float(t), m, x3, events)
    if case == "blocked":
        assert m.phase == HOLDING and np.allclose(m.hold_xy, x3[:2]) and np.allclose(held["V3"], x3[:2])
        assert m.hold_key is None and not any(v == "V3" for v in ctrl.traffic._hold_owner.values())
        assert any("where it stands" in e for e in events)
    else:
        assert m.phase == SAILING and m.stage == "to_hold" and "V3" not in held


@pytest.mark.parametrize("case", ["gone", "near", "soon"])
def test_a_vessel_waiting_where_it_stands_sails_on_to_a_holding_point_once_the_other_has_gone(case):
    """V3 waits where it stood next to V1 (as above). Once V1 is more than D_s + 50 m away and V3 has stood
    30 s, V3 reserves a free holding point of berth 4 and sails to it, round the zones (a 12-vessel port had
    V12 wait 35 m off a lane for 1500 s, long after the other had gone, and three hulls passed it at 17-62 m).
    Not while V1 is still near, nor before it has stood 30 s."""
    from waterborne.sim.berth_service import HOLDING, SAILING

    ctrl, m, p, held = _stall_controller()
    x3 = np.array([p[0] + 40.0, p[1] - 205.0, 0.0, 0.0, 0.0, 0.0])
    x1 = np.array([p[0] + 40.0, p[1] - 95.0, 0.0, 0.5, 0.0, 0.0])
    ctrl._last_states = {"V1": x1, "V3": x3}
    events = []
    for t in np.arange(0.0, 36.0, 4.0):
        ctrl._keep_zones(float(t), m, x3, events)
    assert m.phase == HOLDING and m.hold_key is None  # waiting where it stands
    if case != "near":
        x1[:2] = p + np.array([40.0, 400.0])  # V1 has sailed off
    stop = 60.0 if case == "soon" else 120.0
    for t in np.arange(36.0, stop, 4.0):
        ctrl._keep_zones(float(t), m, x3, events)
    if case == "gone":
        assert m.phase == SAILING and m.stage == "to_hold" and m.hold_key is not None and m.hold_key[0] == "4"
        assert ctrl.traffic._hold_owner[m.hold_key] == "V3"
        leg = ctrl.inner.legs["V3"]
        assert np.allclose(leg.route.waypoints[0], x3[:2]) and np.allclose(leg.route.waypoints[-1], m.hold_xy)
        assert float(np.hypot(*(m.hold_xy - x3[:2]))) > 50.0
        assert any("sails on from where it stood" in e for e in events)
    else:
        assert m.phase == HOLDING and m.hold_key is None and "V3" not in ctrl.inner.legs


@pytest.mark.parametrize("case", ["stuck", "moving", "far"])
def test_a_vessel_stuck_short_of_its_berth_is_taken_in_by_the_station_keeper(case):
    """V1, cleared into berth 3's zone, creeps (u < 0.3 m/s) 29 m from the berth point: after 20 s the
    station keeper takes it in (stage "berthing"), and it arrives once within the arrival tolerance, not
    before (a generated 6-vessel port had V1 creep 15-45 m from berth 3 for 400 s). Not while it moves,
    nor 80 m out."""
    from waterborne.port import Route
    from waterborne.sim.berth_service import AT_BERTH, SAILING, BerthService, Mission, NodeRecord

    scn, inst, ctrl, held = _busy_port_controller()
    node = next(n for n in range(len(inst.node_berth)) if inst.berths[inst.node_berth[n]] == "3" and n >= inst.n_vessels)
    p = np.asarray(scn.berths["3"].position, float)
    m = Mission(vessel="V1", index=0, nodes=[node], berth="4", phase=SAILING)
    m.records = {node: NodeRecord(node)}
    m.stage, m.bound_for, m.cleared, m.leg_to = "lane", "3", True, node
    m.leg_route = Route(np.array([p + [-300.0, 0.0], p]))
    ctrl.missions = {"V1": m}
    ctrl.berths = BerthService(inst, ctrl.missions, 1.0, 1.0)
    ctrl.traffic.take("V1", "3")
    off = {"stuck": 29.0, "moving": 29.0, "far": 80.0}[case]
    x = np.array([p[0] - off, p[1], 0.0, 1.0 if case == "moving" else 0.05, 0.0, 0.0])
    events = []
    for t in np.arange(0.0, 25.0, 4.0):
        ctrl._berth_capture(float(t), m, x, events)
    if case != "stuck":
        assert m.stage == "lane" and m.leg_route is not None and not held and not events
        return
    assert m.stage == "berthing" and np.allclose(held["V1"], p) and m.phase == SAILING
    assert any(e.startswith("berthing: vessel V1") for e in events)
    ctrl._berth_capture(28.0, m, x, events)  # still 29 m out: not arrived yet
    assert m.phase == SAILING
    ctrl._berth_capture(60.0, m, np.array([p[0] - 5.0, p[1], 0.0, 0.1, 0.0, 0.0]), events)
    assert m.phase == AT_BERTH and m.berth == "3" and m.records[node].arrival_s == 60.0


def test_a_vessel_cleared_in_the_step_its_run_to_a_holding_point_ends_is_not_taken_for_arrived():
    """V2 sails to a holding point of berth 3 and is cleared into the zone in the step the follower reports
    that run done: the approach is a new leg, and that "done" must not read as its end (a variant of the
    executor on a generated 6-vessel port, seed 7, had V2 arrive at berth 3 and be served there while its
    hull lay at the holding point, 293 m away)."""
    from waterborne.sim.berth_service import SAILING, BerthService, Mission, NodeRecord

    scn, inst, ctrl, held = _busy_port_controller()
    node = next(n for n in range(inst.n_vessels, len(inst.node_berth)) if inst.berths[inst.node_berth[n]] == "3")
    key, hold_xy = ctrl.traffic.reserve_hold("V2", "3", scn.berths["3"].position)
    m = Mission(vessel="V2", index=1, nodes=[node], berth="1", phase=SAILING, leg_to=node)
    m.records = {node: NodeRecord(node)}
    m.stage, m.bound_for, m.hold_key, m.hold_xy = "to_hold", "3", key, hold_xy
    ctrl.missions = {"V2": m}
    ctrl.berths = BerthService(inst, ctrl.missions, 1.0, 1.0)
    x = np.array([hold_xy[0] + 60.0, hold_xy[1], np.pi, 2.0, 0.0, 0.0])  # 60 m short of it, under way
    ctrl._last_states = {"V2": x}
    ctrl._inner_done = {"V2": True}  # the follower found the run to the holding point ended in this step
    events = []
    ctrl._advance(10.0, {"V2": x}, events)
    assert m.stage == "approach" and m.cleared and "V2" in ctrl.inner.legs
    assert m.phase == SAILING and m.arrived_s is None and not any(e.startswith("arrival") for e in events)


def test_a_vessel_that_yields_its_zone_between_two_services_gives_up_the_berth():
    """V7, served at berth 3, waits there for its next request at the same berth (not released for
    5000 s) and yields the zone to V8: it parks at a holding point, and the berth is no longer its, so
    V8, once in, is served. (The occupancy stayed V7's: on the medium port day V8 then stood at
    berth 3 from 15,516 s to the end of the run, holding the zone, and nine vessels queued for it.)"""
    from waterborne.sim.berth_service import AT_BERTH, PARKING, BerthService, Mission, NodeRecord

    scn, inst, ctrl, held = _busy_port_controller()
    at3 = [n for n in range(inst.n_vessels, len(inst.node_berth)) if inst.berths[inst.node_berth[n]] == "3"]
    a, b, c = at3[:3]
    req = lambda node: (node - inst.n_vessels) % inst.n_requests  # noqa: E731
    release = np.zeros(inst.n_requests)
    release[req(b)] = 5000.0
    inst = ctrl.inst = replace(inst, release_s=release)
    p = np.asarray(scn.berths["3"].position, float)
    v7 = Mission(vessel="V7", index=6, nodes=[a, b], berth="3", phase=AT_BERTH, arrived_s=0.0)
    v8 = Mission(vessel="V8", index=7, nodes=[c], berth="1", phase=AT_BERTH, arrived_s=0.0)
    v7.records = {a: NodeRecord(a), b: NodeRecord(b)}
    v8.records = {c: NodeRecord(c)}
    ctrl.missions = {"V7": v7, "V8": v8}
    ctrl.berths = BerthService(inst, ctrl.missions, 1.0, 1.0, berth_interval_s=0.0)
    ctrl.mode = "closed"
    states = {"V7": np.array([p[0], p[1], 0.0, 0.0, 0.0, 0.0]), "V8": np.array([p[0] + 900.0, p[1], 0.0, 0.0, 0.0, 0.0])}
    ctrl._last_states = states
    ctrl.traffic.take("V7", "3")
    events = []
    ctrl.berths.serve(v7, 0.0, lambda m, t: None, events)
    t_end = float(inst.node_service[a]) + 1.0
    ctrl.berths.serve(v7, t_end, lambda m, t: None, events)
    assert v7.nodes == [b] and v7.service_start_s is None and v7.phase == AT_BERTH  # waits at the berth
    v8.berth = "3"  # (as if V8 were in the zone at the berth point)
    assert not ctrl.berths.free_for("3", "V8", t_end)
    v8.berth = "1"
    ctrl.traffic.wanted["3"] = "V8"
    ctrl._vacate(t_end, states, events)
    assert v7.phase == PARKING and any(e.startswith("parking: vessel V7 frees berth 3") for e in events)
    assert ctrl.berths.free_for("3", "V8", t_end)
    assert ("3", "V7", 0.0, t_end) in ctrl.berths.berth_log
    # to the real-time problem V7 now sails to berth 3 by way of its holding point, not at the berth
    # (taken for at the berth, it was there at the same time as V8 once V8 was in: no schedule)
    from waterborne.schedule.travel_times import lane_settings

    ctrl.profiles = {}  # (no lane profiles: the leg to the holding point is off the lanes)
    ctrl.inner.lane_settings = lane_settings(scn)  # the ramps of a run from rest to rest
    route, st7 = ctrl._vessel_state(t_end, v7, states)
    back = float(np.hypot(*(v7.hold_xy - p)))
    assert route == [b]
    assert not st7.at_berth and st7.remaining_distance_m >= 2.0 * back - 1.0 and st7.remaining_loss_s > 0.0
    v8.berth = "3"
    ctrl.berths.serve(v8, t_end + 50.0, lambda m, t: None, events)
    assert v8.service_start_s == t_end + 50.0

"""COLREGs geometry (waterborne.guidance.colregs): CPA, relative bearing, and the classes of rules 13–15."""

import math

import numpy as np
import pytest

from waterborne.guidance.colregs import (
    CROSSING_GIVE_WAY, CROSSING_STAND_ON, HEAD_ON, OVERTAKEN, OVERTAKING, EncounterTracker, TrafficObservation, classify,
    cpa, predict, relative_bearing_deg,
)
from waterborne.scenario.traffic import ColregsSettings, math_to_nautical, nautical_to_math

#: Hand-labelled geometries: own-ship at the origin with nautical heading ``own``; the traffic at
#: nautical bearing ``brg`` (true, from own-ship) and range 1000 m with nautical heading ``hdg``.
#: Labels from the rules' text (13: > 22.5° abaft the beam, 14: ahead on reciprocal courses,
#: 15: the vessel with the other on her starboard side gives way).
TABLE = [
    # own, brg, hdg, label
    (0, 0, 180, HEAD_ON),            # dead ahead, reciprocal
    (90, 90, 270, HEAD_ON),          # the same turned east
    (0, 3, 182, HEAD_ON),            # nearly ahead, nearly reciprocal
    (0, 357, 178, HEAD_ON),
    (0, 45, 270, CROSSING_GIVE_WAY),  # on the starboard bow, crossing westward
    (0, 90, 270, CROSSING_GIVE_WAY),  # abeam to starboard heading west (towards own-ship)
    (0, 60, 300, CROSSING_GIVE_WAY),
    (0, 100, 0 + 315, CROSSING_GIVE_WAY),
    (0, 20, 200, CROSSING_GIVE_WAY),  # ahead to starboard, beyond the head-on window
    (0, 315, 90, CROSSING_STAND_ON),  # on the port bow crossing eastward
    (0, 270, 90, CROSSING_STAND_ON),  # abeam to port
    (0, 300, 60, CROSSING_STAND_ON),
    (0, 340, 160, CROSSING_STAND_ON),
    (90, 45, 180, CROSSING_STAND_ON),  # own east, traffic to the north-east heading south: on own port bow
    (90, 135, 0, CROSSING_GIVE_WAY),   # own east, traffic south-east heading north: starboard
    (0, 180, 0, OVERTAKEN),           # dead astern on the same course
    (0, 150, 10, OVERTAKEN),          # abaft the beam, starboard quarter
    (0, 210, 350, OVERTAKEN),         # port quarter
    (0, 0, 0, OVERTAKING),            # dead ahead on the same course: own-ship comes up astern of it
    (0, 10, 5, OVERTAKING),
    (0, 350, 355, OVERTAKING),
    (270, 270, 270, OVERTAKING),      # heading west behind a westbound vessel
    (0, 30, 0, OVERTAKING),           # ahead on the starboard bow, same course: own is abaft its beam
]


def _geometry(own, brg, hdg, rng=1000.0):
    b = nautical_to_math(brg)
    r_q = rng * np.array([math.cos(b), math.sin(b)])
    return np.zeros(2), float(nautical_to_math(own)), r_q, float(nautical_to_math(hdg))


@pytest.mark.parametrize("own,brg,hdg,label", TABLE)
def test_classification_agrees_with_the_hand_labelled_table(own, brg, hdg, label):
    """Each of the 23 hand-labelled geometries gets the class rules 13–15 give it."""
    r_o, psi_o, r_q, psi_q = _geometry(own, brg, hdg)
    assert classify(r_o, psi_o, r_q, psi_q) == label


def test_the_table_has_at_least_twenty_geometries_and_every_class():
    """The issue's must-hold: at least 20 labelled geometries covering all five classes."""
    assert len(TABLE) >= 20 and {t[3] for t in TABLE} == {HEAD_ON, CROSSING_GIVE_WAY, CROSSING_STAND_ON, OVERTAKEN, OVERTAKING}


def test_relative_bearing_is_clockwise_from_the_bow():
    """A vessel to the east of a north-heading own-ship is at 090 (starboard beam), west at 270."""
    psi_north = math.pi / 2
    assert relative_bearing_deg([0, 0], psi_north, [100, 0]) == pytest.approx(90.0)
    assert relative_bearing_deg([0, 0], psi_north, [-100, 0]) == pytest.approx(270.0)
    assert relative_bearing_deg([0, 0], 0.0, [0, -50]) == pytest.approx(90.0)  # heading east, south is starboard


def test_cpa_of_known_geometries():
    """Head-on with 100 m offset: DCPA 100 m at TCPA = range / closing speed; parallel courses: TCPA 0."""
    d, t = cpa([0, 0], [2, 0], [1000, 100], [-3, 0])
    assert d == pytest.approx(100.0) and t == pytest.approx(200.0)
    d, t = cpa([0, 0], [1, 0], [0, 50], [1, 0])
    assert d == pytest.approx(50.0) and t == 0.0
    d, t = cpa([0, 0], [1, 0], [-100, 0], [-1, 0])  # opening
    assert t < 0


def test_nautical_angles_round_trip():
    """cog 0 is north (π/2 from east), 90 east (0); the conversion is its own inverse."""
    assert float(nautical_to_math(0.0)) == pytest.approx(math.pi / 2)
    assert float(nautical_to_math(90.0)) == pytest.approx(0.0)
    assert float(math_to_nautical(nautical_to_math(237.0))) == pytest.approx(237.0)


def test_constant_velocity_prediction():
    """r(t) = r₀ + v (t − t_obs)."""
    o = TrafficObservation("T", np.array([10.0, 0.0]), np.array([1.0, -2.0]), 50.0, 10.0, t_s=100.0)
    p = predict(o, np.array([100.0, 110.0]))
    assert np.allclose(p, [[10, 0], [20, -20]])


def test_tracker_holds_the_class_and_clears():
    """A head-on encounter starts inside the action range, keeps its class while the bearing moves, clears when opening."""
    st = ColregsSettings(action_range_m=1500.0)
    tr = EncounterTracker(st, 88.0)
    own_v = np.array([1.5, 0.0])
    first = None
    for k in range(0, 800, 10):
        t = float(k)
        x_own = np.array([1.5 * t, 0.0, 0.0])
        q = TrafficObservation("T", np.array([2000.0 - 1.5 * t, 30.0]), np.array([-1.5, 0.0]), 80.0, 16.0, t_s=t)
        enc = tr.update(t, "A", x_own, own_v, q)
        if enc is not None and first is None:
            first = enc
        if first is not None and enc is not None:
            assert enc.cls == HEAD_ON
    assert first is not None and first.range_start_m <= 1500.0
    assert tr.closed and tr.closed[0].t_end_s is not None

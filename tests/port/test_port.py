"""Tests of waterborne.port: frames, routes, obstacles (Table 4.1 of the thesis)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from waterborne.port import Berth, RectObstacle, Route, geodetic_to_local, local_to_geodetic

# Table 4.1: lat/lon from Google Earth and the thesis's (x_n, y_n) with APM Terminal as origin.
TABLE_4_1 = [
    ("APM Terminal", (51.9578, 4.0417), (0.0, 0.0)),
    ("Waypoint 1", (51.9614, 4.0533), (798.0, 404.7)),
    ("Waypoint 2", (51.9655, 4.0538), (829.1, 852.1)),
    ("Waypoint 3", (51.9734, 4.0390), (-187.5, 1731.5)),
    ("Euromax Terminal", (51.9739, 4.0368), (-334.7, 1786.5)),
]
ORIGIN = TABLE_4_1[0][1]


def table_route() -> Route:
    return Route(np.array([xy for _, _, xy in TABLE_4_1]), tuple(n for n, _, _ in TABLE_4_1))


def test_table_4_1_route_length():
    """The Table 4.1 reference path is 2844.6 m long (ch. 4.6.1) to within 0.5 m."""
    assert table_route().length == pytest.approx(2844.6, abs=0.5)


def test_table_4_1_latlon_matches_local_coordinates():
    """Table 4.1's lat/lon, converted about APM Terminal, land within 5 m of its (x_n, y_n) on each axis.

    The lat/lon are rounded to 1e-4 deg (up to 5.6 m north, 3.4 m east at 52 N), so
    this is as close as the table allows.
    """
    for name, (lat, lon), (x, y) in TABLE_4_1:
        e, n = geodetic_to_local(lat, lon, *ORIGIN)
        assert abs(e - x) < 5.0, name
        assert abs(n - y) < 5.0, name


def test_geodetic_axes_point_east_and_north():
    """A point north of the origin has positive y and ~zero x; east of it positive x: ENU, not NED."""
    e, n = geodetic_to_local(ORIGIN[0] + 0.01, ORIGIN[1], *ORIGIN)
    assert n == pytest.approx(1112.0, rel=0.01) and abs(e) < 1e-6
    e, n = geodetic_to_local(ORIGIN[0], ORIGIN[1] + 0.01, *ORIGIN)
    assert e == pytest.approx(686.0, rel=0.01) and abs(n) < 1.0


@settings(max_examples=200, deadline=None)
@given(
    lat0=st.floats(-70.0, 70.0),
    lon0=st.floats(-179.0, 179.0),
    east=st.floats(-20_000.0, 20_000.0),
    north=st.floats(-20_000.0, 20_000.0),
)
def test_local_geodetic_round_trip_below_1cm(lat0, lon0, east, north):
    """local -> lat/lon -> local returns the same point to better than 1 cm within 20 km."""
    lat, lon = local_to_geodetic(east, north, lat0, lon0)
    e2, n2 = geodetic_to_local(lat, lon, lat0, lon0)
    assert math.hypot(e2 - east, n2 - north) < 0.01


@settings(max_examples=100, deadline=None)
@given(dlat=st.floats(-0.1, 0.1), dlon=st.floats(-0.1, 0.1))
def test_geodetic_local_round_trip_below_1cm(dlat, dlon):
    """lat/lon -> local -> lat/lon returns the same point to better than 1 cm (in metres)."""
    lat, lon = ORIGIN[0] + dlat, ORIGIN[1] + dlon
    e, n = geodetic_to_local(lat, lon, *ORIGIN)
    lat2, lon2 = local_to_geodetic(e, n, *ORIGIN)
    err_n = (lat2 - lat) * 111_200.0
    err_e = (lon2 - lon) * 111_200.0 * math.cos(math.radians(lat))
    assert math.hypot(err_e, err_n) < 0.01


def test_route_segments_headings_cumulative():
    """Segment lengths, path angles (from east, CCW) and cumulative lengths of a hand-made L route."""
    r = Route(np.array([[0.0, 0.0], [3.0, 4.0], [3.0, 10.0], [-2.0, 10.0]]))
    np.testing.assert_allclose(r.segment_lengths, [5.0, 6.0, 5.0])
    np.testing.assert_allclose(r.headings, [math.atan2(4, 3), math.pi / 2, math.pi])
    np.testing.assert_allclose(r.cumulative, [0.0, 5.0, 11.0, 16.0])
    assert r.length == 16.0
    assert r.point_at(2.5) == pytest.approx((1.5, 2.0))
    assert r.point_at(8.0) == pytest.approx((3.0, 7.0))
    assert r.point_at(-1.0) == pytest.approx((0.0, 0.0))
    assert r.point_at(99.0) == pytest.approx((-2.0, 10.0))
    assert r.segment_at(5.0) == 1 and r.segment_at(16.0) == 2


def test_route_project_signs_and_segments():
    """project gives along-track s, cross-track positive to the left of travel, and the segment."""
    r = Route(np.array([[0.0, 0.0], [10.0, 0.0], [10.0, 10.0]]))
    s, e, j = r.project((4.0, 2.0))
    assert (s, e, j) == (pytest.approx(4.0), pytest.approx(2.0), 0)
    s, e, j = r.project((4.0, -3.0))
    assert (s, e, j) == (pytest.approx(4.0), pytest.approx(-3.0), 0)
    s, e, j = r.project((12.0, 6.0))  # right of the northbound leg
    assert (s, e, j) == (pytest.approx(16.0), pytest.approx(-2.0), 1)
    s, e, j = r.project((-3.0, -4.0))  # before the start: distance to the first waypoint
    assert s == 0.0 and abs(e) == pytest.approx(5.0) and j == 0


def test_route_rejects_bad_input():
    """Fewer than two waypoints, coinciding waypoints, NaN and a wrong name count are refused."""
    with pytest.raises(ValueError, match="at least two"):
        Route(np.array([[0.0, 0.0]]))
    with pytest.raises(ValueError, match="zero length"):
        Route(np.array([[0.0, 0.0], [0.0, 0.0], [1.0, 1.0]]))
    with pytest.raises(ValueError, match="finite"):
        Route(np.array([[0.0, 0.0], [np.nan, 1.0]]))
    with pytest.raises(ValueError, match="names"):
        Route(np.array([[0.0, 0.0], [1.0, 1.0]]), ("a",))


def test_route_reversed():
    """A reversed route has the same length and headings turned by pi, in reverse order."""
    r = table_route()
    rr = r.reversed()
    assert rr.length == pytest.approx(r.length)
    np.testing.assert_allclose(np.cos(rr.headings), -np.cos(r.headings[::-1]), atol=1e-12)
    np.testing.assert_allclose(np.sin(rr.headings), -np.sin(r.headings[::-1]), atol=1e-12)
    assert rr.names[0] == "Euromax Terminal"


coords = st.floats(-2000.0, 2000.0)


@settings(max_examples=100, deadline=None)
@given(
    pts=st.lists(st.tuples(coords, coords), min_size=2, max_size=6),
    angle=st.floats(-math.pi, math.pi),
    dx=coords,
    dy=coords,
    s_frac=st.floats(0.0, 1.0),
    probe=st.tuples(coords, coords),
)
def test_route_geometry_is_rotation_invariant(pts, angle, dx, dy, s_frac, probe):
    """Rotating and shifting a route keeps lengths, turns headings by the angle, and moves points and projections with it."""
    w = np.array(pts)
    if np.any(np.hypot(*np.diff(w, axis=0).T) < 1e-3):
        return
    r = Route(w)
    rt = r.transformed(angle, (dx, dy))
    np.testing.assert_allclose(rt.segment_lengths, r.segment_lengths, rtol=1e-9, atol=1e-9)
    dpsi = np.angle(np.exp(1j * (rt.headings - r.headings - angle)))
    np.testing.assert_allclose(dpsi, 0.0, atol=1e-6)
    c, s = math.cos(angle), math.sin(angle)

    def move(p):
        return np.array([c * p[0] - s * p[1] + dx, s * p[0] + c * p[1] + dy])

    sq = s_frac * r.length
    np.testing.assert_allclose(rt.point_at(sq), move(r.point_at(sq)), atol=1e-6)
    s0, e0, _ = r.project(probe)
    s1, e1, _ = rt.project(move(probe))
    assert abs(e1) == pytest.approx(abs(e0), abs=1e-6)
    # the projected foot lies at the reported distance from the moved probe
    foot = np.array(rt.point_at(s1))
    assert float(np.hypot(*(foot - move(probe)))) == pytest.approx(abs(e1), abs=1e-6)


def test_obstacle_corners_and_halfplanes():
    """A 4 x 2 box turned by 90 deg has the expected corners, and A p < b holds exactly inside."""
    o = RectObstacle(np.array([10.0, 5.0]), 4.0, 2.0, math.pi / 2)
    np.testing.assert_allclose(
        o.corners(), [[11.0, 3.0], [11.0, 7.0], [9.0, 7.0], [9.0, 3.0]], atol=1e-12
    )
    A, b = o.halfplanes()
    assert A.shape == (4, 2) and b.shape == (4,)
    assert np.all(A @ np.array([10.5, 6.9]) < b)
    assert not np.all(A @ np.array([11.5, 5.0]) < b)
    assert not np.all(A @ np.array([10.0, 7.5]) < b)
    assert o.contains((10.0, 5.0)) and not o.contains((12.0, 5.0))


@settings(max_examples=200, deadline=None)
@given(
    cx=coords, cy=coords, L=st.floats(1.0, 300.0), W=st.floats(1.0, 300.0),
    h=st.floats(-math.pi, math.pi), px=coords, py=coords,
)
def test_obstacle_signed_distance_agrees_with_halfplanes(cx, cy, L, W, h, px, py):
    """signed_distance < 0 exactly where the half-planes say inside, and equals the distance to the corners' polygon outside."""
    o = RectObstacle(np.array([cx, cy]), L, W, h)
    p = np.array([px, py])
    d = o.signed_distance(p)
    A, b = o.halfplanes()
    margin = np.max(A @ p - b)  # > 0 outside, < 0 inside
    if abs(margin) > 1e-6:
        assert (d < 0) == (margin < 0)
    # inside: the distance to the nearest edge is -max(A p - b)
    if margin < 0:
        assert d == pytest.approx(margin, abs=1e-6)
    else:
        cs = o.corners()
        dist = min(_point_segment(p, cs[i], cs[(i + 1) % 4]) for i in range(4))
        assert d == pytest.approx(dist, abs=1e-6)


def _point_segment(p, a, b):
    ab = b - a
    t = np.clip(np.dot(p - a, ab) / np.dot(ab, ab), 0.0, 1.0)
    return float(np.hypot(*(p - (a + t * ab))))


def test_obstacle_inflated():
    """Inflating by m grows length and width by 2m and moves every edge outward by m."""
    o = RectObstacle(np.array([0.0, 0.0]), 60.0, 20.0, 0.4, name="o1")
    big = o.inflated(5.0)
    assert (big.length_m, big.width_m, big.heading_rad, big.name) == (70.0, 30.0, 0.4, "o1")
    a, n = o.axes
    assert big.signed_distance(o.center + 35.0 * a) == pytest.approx(0.0, abs=1e-9)
    assert o.signed_distance(o.center + 15.0 * n) == pytest.approx(5.0)


def test_obstacle_rejects_bad_sizes():
    """Non-positive or NaN sizes and a malformed centre are refused."""
    with pytest.raises(ValueError):
        RectObstacle(np.array([0.0, 0.0]), 0.0, 1.0)
    with pytest.raises(ValueError):
        RectObstacle(np.array([0.0, 0.0]), 1.0, float("nan"))
    with pytest.raises(ValueError):
        RectObstacle(np.array([0.0]), 1.0, 1.0)


def test_berth_position_is_read_only_and_checked():
    """A berth keeps a read-only 2-vector position and refuses NaN."""
    b = Berth("1", "APM", np.array([1.0, 2.0]))
    with pytest.raises(ValueError):
        b.position[0] = 3.0
    with pytest.raises(ValueError):
        Berth("2", "x", np.array([np.nan, 0.0]))

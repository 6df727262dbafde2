"""Path frames (4.1)–(4.5), (4.19)–(4.20)."""

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from waterborne.guidance.path import PathFrames, wrap_angle

TABLE_4_1 = np.array([[0.0, 0.0], [798.0, 404.7], [829.1, 852.1], [-187.5, 1731.5], [-334.7, 1786.5]])
FR = PathFrames.from_waypoints(TABLE_4_1)
coord = st.floats(-3000, 3000, allow_nan=False)


def test_total_length_is_the_thesis_figure():
    """The Table 4.1 route is 2844.6 m long (4.6.1)."""
    assert FR.total_length == pytest.approx(2844.6, abs=0.1)


@settings(max_examples=200, deadline=None)
@given(coord, coord, st.integers(0, 2))
def test_frame_to_next_frame_matches_direct_transform(x, y, j):
    """(4.2) applied to {p_j} coordinates equals (4.5) into {p_j+1} directly."""
    p = np.array([x, y])
    via = FR.to_next_frame(FR.to_frame(p, j), j)
    direct = FR.to_frame(p, j + 1)
    np.testing.assert_allclose(via, direct, atol=1e-8)


@settings(max_examples=200, deadline=None)
@given(coord, coord, st.integers(0, 3))
def test_from_frame_inverts_to_frame(x, y, j):
    """The inverse of (4.5) returns the inertial point."""
    p = np.array([x, y])
    np.testing.assert_allclose(FR.from_frame(FR.to_frame(p, j), j), p, atol=1e-8)


@settings(max_examples=200, deadline=None)
@given(st.floats(0, 1), st.floats(-50, 50), st.integers(0, 3), st.floats(-math.pi, math.pi))
def test_tracking_errors_are_along_track_cross_track_heading(frac, offset, j, dpsi):
    """(4.20): a point at fraction f of segment j, offset d to the left, has s_j = Σl + f·l_j, y = d."""
    along = frac * FR.lengths[j]
    n = np.array([-math.sin(FR.headings[j]), math.cos(FR.headings[j])])
    t = np.array([math.cos(FR.headings[j]), math.sin(FR.headings[j])])
    p = TABLE_4_1[j] + along * t + offset * n
    psi = FR.headings[j] + dpsi
    e = FR.tracking_errors(np.array([p[0], p[1], psi]), j, s_l=10.0)
    assert e[0] == pytest.approx(FR.starts[j] + along - 10.0, abs=1e-7)
    assert e[1] == pytest.approx(offset, abs=1e-7)
    assert e[2] == pytest.approx(dpsi, abs=1e-9)


def test_error_map_is_affine_in_the_pose():
    """error_map gives (G, h) with [s_j, y_pj, ψ_pj] = G·pose + h for any pose (linearity used by the QP)."""
    rng = np.random.default_rng(0)
    for j in range(4):
        ref = FR.heading_reference(0.3, j)
        G, h = FR.error_map(j, ref)
        for _ in range(20):
            pose = rng.uniform([-500, -500, -3], [500, 500, 3])
            xp = FR.to_frame(pose[:2], j)
            np.testing.assert_allclose(G @ pose + h, [FR.along_track(xp[0], j), xp[1], pose[2] - ref], atol=1e-9)


def test_locate_advances_only_past_the_segment_end():
    """Definition 4.1: the frame index moves to j+1 once x_pj > l_j, never back."""
    just_before = FR.from_frame(np.array([FR.lengths[0] - 0.5, 3.0]), 0)
    just_after = FR.from_frame(np.array([FR.lengths[0] + 0.5, 3.0]), 0)
    assert FR.locate(just_before, 0) == 0
    assert FR.locate(just_after, 0) == 1
    assert FR.locate(just_before, 1) == 1  # no way back


def test_heading_references_are_continuous_across_switches():
    """(4.3)–(4.4): the next reference continues the current one through the smaller turn."""
    ref0 = FR.heading_reference(math.pi, 0)  # the start of 4.6: ψ = π
    assert abs(ref0 - math.pi) <= math.pi
    ref = ref0
    for j in range(3):
        nxt = FR.next_heading_reference(ref, j)
        assert abs(nxt - ref) <= math.pi
        assert wrap_angle(nxt - FR.headings[j + 1]) == pytest.approx(0.0, abs=1e-12)
        ref = nxt

"""Tests of waterborne.fleet: working set (3.7), communication range and coupling subgraphs (ch. 3.1.2)."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from waterborne.fleet import communication_range, coupling_edges, subgraphs, working_set


def test_communication_range_formula():
    """D_c = 2 u_max Ts Np + l + alpha, e.g. ch. 5: 2*1.67*4.0*20 + 88 + 50 = 405.2 m."""
    assert communication_range(1.67, 4.0, 20, 88.0, 50.0) == pytest.approx(405.2)
    assert communication_range(0.0, 1.0, 1, 10.0, 0.0) == 10.0
    with pytest.raises(ValueError):
        communication_range(1.0, 1.0, 0, 1.0, 0.0)
    with pytest.raises(ValueError):
        communication_range(-1.0, 1.0, 5, 1.0, 0.0)


def test_working_set_departure_and_arrival():
    """(3.7): not yet departed and already arrived vessels are out; exactly d_tol away is still in."""
    pos = np.array([[0.0, 0.0], [10.0, 0.0], [100.0, 0.0], [0.0, 50.0]])
    dest = np.array([[500.0, 0.0], [10.0, 3.0], [100.0, 5.0], [0.0, 0.0]])
    dep = [0.0, 0.0, 0.0, 30.0]
    # vessel 1 is 3 m from its destination (< d_tol = 5): arrived; vessel 2 is exactly 5 m away
    assert working_set(10.0, pos, dep, dest, 5.0) == [0, 2]
    assert working_set(30.0, pos, dep, dest, 5.0) == [0, 2, 3]
    assert working_set(29.999, pos, dep, dest, 5.0) == [0, 2]


def test_chain_is_one_subgraph():
    """Vessels 90 m apart in a line with D_c = 100 m: edges only between neighbours, one component."""
    pos = np.array([[90.0 * i, 0.0] for i in range(5)])
    members = list(range(5))
    edges = coupling_edges(pos, members, 100.0)
    assert edges == [(0, 1), (1, 2), (2, 3), (3, 4)]
    assert subgraphs(members, edges) == [[0, 1, 2, 3, 4]]


def test_two_clusters_and_a_singleton():
    """Two triangles 5 km apart and a lone vessel give three components, edges never cross clusters."""
    a = np.array([[0.0, 0.0], [50.0, 0.0], [25.0, 40.0]])
    pos = np.vstack([a, a + [5000.0, 0.0], [[-3000.0, 3000.0]]])
    members = list(range(7))
    edges = coupling_edges(pos, members, 100.0)
    assert edges == [(0, 1), (0, 2), (1, 2), (3, 4), (3, 5), (4, 5)]
    assert subgraphs(members, edges) == [[0, 1, 2], [3, 4, 5], [6]]


def test_boundary_distance_equal_to_range_couples():
    """d = D_c exactly couples (e = 1 iff d <= D_c); a millimetre further does not."""
    pos = np.array([[0.0, 0.0], [300.0, 400.0], [0.0, -500.001]])
    assert coupling_edges(pos, [0, 1, 2], 500.0) == [(0, 1)]
    assert coupling_edges(pos, [0, 2], 500.0) == []


def test_only_working_vessels_are_coupled():
    """A vessel outside the working set gets no edge even when it is close."""
    pos = np.array([[0.0, 0.0], [10.0, 0.0], [20.0, 0.0]])
    assert coupling_edges(pos, [0, 2], 15.0) == []
    assert subgraphs([0, 2], []) == [[0], [2]]
    assert subgraphs([], []) == []


def test_subgraphs_rejects_foreign_edge():
    """An edge to a vessel that is not a member is a programming error, reported."""
    with pytest.raises(ValueError, match="not a member"):
        subgraphs([0, 1], [(0, 5)])


@settings(max_examples=100, deadline=None)
@given(
    pts=st.lists(st.tuples(st.floats(0, 1000), st.floats(0, 1000)), min_size=1, max_size=12),
    D_c=st.floats(1.0, 600.0),
)
def test_subgraphs_partition_and_separation(pts, D_c):
    """Components partition the members, and vessels in different components are farther than D_c apart."""
    pos = np.array(pts)
    members = list(range(len(pts)))
    comps = subgraphs(members, coupling_edges(pos, members, D_c))
    flat = sorted(p for c in comps for p in c)
    assert flat == members
    label = {p: i for i, c in enumerate(comps) for p in c}
    for p in members:
        for q in members:
            if label[p] != label[q]:
                assert np.hypot(*(pos[p] - pos[q])) > D_c

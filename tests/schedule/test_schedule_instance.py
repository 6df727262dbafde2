"""ITTInstance construction, validation and the objective (7.1) evaluation."""

from __future__ import annotations

import numpy as np
import pytest
from schedule_helpers import three_berth_instance, valid_three_berth_schedule

from waterborne.errors import WaterborneError
from waterborne.schedule import ITTInstance, random_instance, schedule_cost, speed_levels


def test_speed_levels_are_interval_midpoints():
    """(7.21): levels are the midpoints of n equal sub-intervals of [u_min, u_max]."""
    lev = speed_levels(2.0, 6.0, 4)
    assert lev.tolist() == pytest.approx([2.5, 3.5, 4.5, 5.5])


def test_node_numbering_follows_the_thesis():
    """Starts 0..K-1, pickups K..K+n-1, deliveries K+n..K+2n-1 with loads +q / -q."""
    inst = three_berth_instance()
    assert inst.n_nodes == 2 + 4
    assert inst.pickup(1) == 3 and inst.delivery(1) == 5
    assert inst.node_load.tolist() == [0, 0, 2, 1, -2, -1]
    assert [inst.berths[b] for b in inst.node_berth] == ["A", "A", "A", "A", "B", "C"]


def test_bad_input_names_every_problem():
    """Unknown berths, a wrong matrix and a non-positive volume are all named in one error."""
    with pytest.raises(WaterborneError) as err:
        ITTInstance.from_arrays(
            berths=["A", "B"],
            distance_m=[[0, 1], [1, 0], [0, 0]],
            requests=[{"id": "1", "origin": "A", "destination": "Z", "volume_teu": 0, "release_s": 0, "due_s": 900}],
            start_berth=["A"],
        )
    msg = str(err.value)
    assert "berth 'Z' is not one of" in msg
    assert "distance_m: expected a 2x2 matrix" in msg
    assert "request 1: volume_teu must be > 0" in msg


def test_random_instance_is_reproducible():
    """The same seed gives the same port, a different seed a different one."""
    a = random_instance(np.random.default_rng(4), 5, 2)
    b = random_instance(np.random.default_rng(4), 5, 2)
    c = random_instance(np.random.default_rng(5), 5, 2)
    assert np.array_equal(a.distance_m, b.distance_m) and np.array_equal(a.release_s, b.release_s)
    assert not np.array_equal(a.distance_m, c.distance_m)


def test_schedule_cost_by_hand():
    """(7.1) on the hand-made schedule equals the terms worked out by hand."""
    inst = three_berth_instance()
    s = valid_three_berth_schedule(inst)
    c = schedule_cost(inst, s)
    w = inst.weights
    m, mc = inst.empty_mass_kg, inst.container_mass_kg
    assert c["c1"] == pytest.approx(2 * w.c1)
    assert c["c2"] == pytest.approx(w.c2 * ((m + 2 * mc) * 1000 + (m + 1 * mc) * 2000))
    assert c["c3"] == pytest.approx(w.c3 * 25.0 * 3000)
    # sojourn: V1 0 -> 500 s, V2 260 -> 860 s
    assert c["c4"] == pytest.approx(w.c4 * (500 + 600))
    assert c["c5"] == pytest.approx(w.c5 * 100)  # V1 waits 100 s at A for the release
    assert c["c6"] == 0.0

"""Separation metrics of a run (issue 13, item 3): breaches among hulls not both moored, the least
separation with its pair and time, one event per breach episode, cross-track against the lane."""

from types import SimpleNamespace

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from waterborne.sim.harness import SimResult
from waterborne.sim.itt import _log_separation_breaches, itt_events
from waterborne.sim.metrics import lane_cross_track, separation, separation_metrics

D_S = 100.0


def _result(tracks: dict[str, dict[str, list[float]]], ts: float = 1.0) -> SimResult:
    """A results table of the harness's shape (one row per vessel per step) from per-vessel columns."""
    cols: dict[str, list] = {"t_s": [], "vessel": []}
    n = len(next(iter(tracks.values()))["x_m"])
    names = sorted({k for tr in tracks.values() for k in tr})
    for k in range(n):
        for vid, tr in tracks.items():
            cols["t_s"].append(k * ts)
            cols["vessel"].append(vid)
            for name in names:
                cols.setdefault(name, []).append(float(tr[name][k]) if name in tr else np.nan)
    return SimResult(scenario=None, controller="test", sampling_time_s=ts, columns=cols)


def _hull(x, y, sailing, **extra):
    n = len(x)
    return {"x_m": list(x), "y_m": list(y), "sailing": list(sailing), "psi_rad": [0.1] * n, "u_mps": [2.0] * n,
            "v_mps": [0.0] * n, **extra}


def _passing_at_80m():
    """Two sailing hulls meeting on parallel tracks 80 m apart: below 100 m on exactly steps 2, 3, 4."""
    dx = np.array([300.0, 150.0, 40.0, 0.0, -40.0, -150.0, -300.0])
    return _result({"A": _hull(np.zeros(7), np.zeros(7), np.ones(7)), "B": _hull(dx, np.full(7, 80.0), np.ones(7))})


def test_two_hulls_passing_at_80m_breach_three_pair_steps_in_one_episode():
    """Passing at 80 m for 3 steps with D_s = 100: 3 pair-steps, one episode, least 80 m at the middle step."""
    m = separation_metrics(_passing_at_80m(), D_S)
    assert m["separation_breaches"] == 3
    assert m["separation_episodes"] == 1
    assert m["least_separation"] == {"distance_m": pytest.approx(80.0), "vessels": ["A", "B"], "t_s": 3.0}
    (ev,) = m["breach_events"]
    assert (ev["t_s"], ev["start_s"], ev["end_s"], ev["steps"]) == (3.0, 2.0, 4.0, 3)
    assert ev["vessels"] == ["A", "B"] and ev["distance_m"] == pytest.approx(80.0)
    assert ev["states"]["B"] == {"x_m": 0.0, "y_m": 80.0, "psi_rad": 0.1, "u_mps": 2.0, "v_mps": 0.0, "sailing": True}
    assert set(ev["states"]) == {"A", "B"}


def test_two_moored_hulls_at_50m_are_no_breach():
    """Two hulls moored at neighbouring berths 50 m apart: no pair-step counts, no least separation."""
    res = _result({"A": _hull([0.0] * 4, [0.0] * 4, [0] * 4), "B": _hull([50.0] * 4, [0.0] * 4, [0] * 4)})
    m = separation_metrics(res, D_S)
    assert m["separation_breaches"] == 0 and m["separation_episodes"] == 0
    assert m["least_separation"] is None and m["breach_events"] == []


def test_a_sailing_hull_near_a_moored_one_counts():
    """One moored, one sailing 60 m from it: every such step is a breach, in one episode."""
    res = _result({"A": _hull([0.0] * 4, [0.0] * 4, [0] * 4), "B": _hull([60.0] * 4, [0.0] * 4, [1, 1, 0, 1])})
    m = separation_metrics(res, D_S)
    assert m["separation_breaches"] == 3  # step 2: both moored
    assert m["separation_episodes"] == 2  # steps 0-1 and step 3
    assert m["least_separation"]["distance_m"] == pytest.approx(60.0)
    assert [e["states"]["A"]["sailing"] for e in m["breach_events"]] == [False, False]


def test_no_safety_distance_counts_no_breach_but_the_least_separation():
    """D_s None: no breach, the least separation is still measured."""
    m = separation_metrics(_passing_at_80m(), None)
    assert m["separation_breaches"] == 0 and m["least_separation"]["distance_m"] == pytest.approx(80.0)


def test_three_vessels_name_the_right_pair():
    """With three hulls the least separation and the episodes name the pair that came close."""
    far = _hull([5000.0] * 7, [0.0] * 7, [1] * 7)
    base = _passing_at_80m()
    tracks = {"A": _hull(np.zeros(7), np.zeros(7), np.ones(7)), "C": far,
              "B": _hull([300.0, 150.0, 40.0, 0.0, -40.0, -150.0, -300.0], [80.0] * 7, [1] * 7)}
    m = separation_metrics(_result(tracks), D_S)
    assert m["separation_breaches"] == separation_metrics(base, D_S)["separation_breaches"] == 3
    assert m["least_separation"]["vessels"] == ["A", "B"]
    assert [e["vessels"] for e in m["breach_events"]] == [["A", "B"]]


@settings(max_examples=40, deadline=None)
@given(seed=st.integers(0, 10_000), n_v=st.integers(1, 6), n_t=st.integers(1, 30))
def test_vectorised_separation_matches_a_loop_over_pairs_and_steps(seed, n_v, n_t):
    """Breach count, least separation and episodes equal those of a plain loop over pairs and steps."""
    rng = np.random.default_rng(seed)
    x, y = rng.uniform(0, 300, (n_v, n_t)), rng.uniform(0, 300, (n_v, n_t))
    sail = rng.integers(0, 2, (n_v, n_t))
    rep = separation(x, y, sail, D_S)
    count, least, eps = 0, None, []
    for i in range(n_v):
        for j in range(i + 1, n_v):
            run = []
            for k in range(n_t):
                if sail[i, k] == 0 and sail[j, k] == 0:
                    d = None
                else:
                    d = float(np.hypot(x[i, k] - x[j, k], y[i, k] - y[j, k]))
                    if least is None or d < least[0]:
                        least = (d, i, j, k)
                if d is not None and d < D_S:
                    count += 1
                    run.append((d, k))
                elif run:
                    eps.append((i, j, run[0][1], run[-1][1], min(run)[1]))
                    run = []
            if run:
                eps.append((i, j, run[0][1], run[-1][1], min(run)[1]))
    assert rep.breaches == count
    assert sorted(rep.episodes) == sorted(eps)
    if least is None:
        assert rep.least is None
    else:
        assert rep.least[0] == pytest.approx(least[0])


def test_breach_episodes_become_events_with_both_states():
    """After a run each episode is one line in the events, in time order, and one events.json row with states."""
    res = _passing_at_80m()
    res.events = [(0.0, "departure: vessel A"), (5.0, "arrival: vessel B")]
    breaches = _log_separation_breaches(res, D_S)
    assert [t for t, _ in res.events] == [0.0, 3.0, 5.0]
    assert res.events[1][1].startswith("separation breach: A-B 80.0 m < D_s = 100 m at t=3s (3 steps")
    rows = itt_events(SimpleNamespace(sim=res, separation_events=breaches))
    assert [r["t_s"] for r in rows] == [0.0, 3.0, 5.0] and all("event" in r for r in rows)
    assert rows[1]["kind"] == "separation_breach" and set(rows[1]["states"]) == {"A", "B"}
    assert rows[0] == {"t_s": 0.0, "event": "departure: vessel A"}


def test_lane_cross_track_counts_sailing_steps_only():
    """mean / p95 / max of |leg cross-track| over the sailing steps; moored steps and NaN rows are left out."""
    track = {"leg_cross_track_m": np.array([np.nan, -10.0, 20.0, 30.0, 500.0]), "sailing": np.array([0, 1, 1, 1, 0.0])}
    lane = lane_cross_track(track)
    assert lane["mean"] == pytest.approx(20.0) and lane["max"] == pytest.approx(30.0)
    assert lane["p95"] == pytest.approx(np.percentile([10.0, 20.0, 30.0], 95))
    assert lane_cross_track({"sailing": np.zeros(3)}) == {"mean": 0.0, "p95": 0.0, "max": 0.0}


def test_lane_keeping_counts_lane_steps_in_the_starboard_half_and_inside():
    """Signed cross-track (+ to port): with W = 240 m the starboard half is [-120, 0] m; steps off a lane
    leg (to or from a holding point) are not counted."""
    from waterborne.sim.metrics import lane_keeping

    e = np.array([-60.0, -10.0, 5.0, -130.0, 200.0, -60.0])
    on = np.array([1, 1, 1, 1, 1, 0], float)
    k = lane_keeping({"leg_cross_track_m": e, "on_lane": on}, 240.0)
    assert k["steps"] == 5
    assert k["starboard_share"] == pytest.approx(2 / 5)  # -60, -10
    assert k["inside_share"] == pytest.approx(3 / 5)  # -60, -10, 5
    assert k["max_outside_m"] == pytest.approx(80.0)
    assert lane_keeping({"leg_cross_track_m": e, "on_lane": 0 * on}, 240.0)["steps"] == 0

"""The ITT figures at 24, 100 and 500 requests: each runs, writes a PNG, and every kind of mark it
draws has a legend entry (and every legend entry was drawn); the separation and waiting figures
measure what they say."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from matplotlib.colors import to_rgb
from matplotlib.lines import Line2D

from fake_itt import fake_run
from waterborne.report import berths, fleet_gantt, itt, port_day, requests, scale, traffic
from waterborne.report import schedule as sched_figs
from waterborne.sim.berth_service import Mission, NodeRecord
from waterborne.sim.harness import SimResult
from waterborne.sim.itt import itt_metrics
from waterborne.sim.metrics import separation_metrics

#: (requests, vessels, horizon s) of the synthetic runs
SIZES = {24: (24, 6, 3600.0), 100: (100, 12, 10800.0), 500: (500, 40, 36000.0)}


@pytest.fixture(scope="module")
def runs():
    """Synthetic runs by size, built once per module."""
    cache: dict = {}

    def get(n: int):
        if n not in cache:
            cache[n] = fake_run(*SIZES[n])
        return cache[n]

    return get


@pytest.fixture
def captured(monkeypatch):
    """Figures handed to save_figure by the report modules (still open, for inspection)."""
    figs = []
    for mod, name in ((berths, "save_figure"), (requests, "save_figure"), (traffic, "save_figure"),
                      (fleet_gantt, "save_figure"), (itt, "save_figure"), (port_day, "save_figure"),
                      (sched_figs, "_save")):
        original = getattr(mod, name)

        def keep(fig, path, _original=original, **kw):
            figs.append(fig)  # closed when saved, its artists stay readable
            return _original(fig, path, **kw)

        monkeypatch.setattr(mod, name, keep)
    return figs


def _rgb(c) -> tuple:
    return tuple(round(v, 2) for v in to_rgb(c))


def _marks(fig) -> tuple[set, set, set]:
    """(colours, hatches, markers) of the bars, lines and dots drawn in the figure's axes (not the legends)."""
    colours, hatches, markers = set(), set(), set()
    for ax in fig.axes:
        if ax.get_label() == "<colorbar>":
            continue
        for p in ax.patches:
            if p.get_hatch():
                hatches.add(p.get_hatch())
            elif p.get_visible() and p.get_facecolor()[3] > 0:
                colours.add(_rgb(p.get_facecolor()))
        for ln in ax.lines:
            if ln.get_marker() not in (None, "None", "", " "):
                markers.add(ln.get_marker())
            colours.add(_rgb(ln.get_color()))
        for c in ax.collections:
            if type(c).__name__ == "PathCollection":
                colours.add(_rgb(c.get_facecolor()[0]))
                markers.add("o")
    return colours, hatches, markers


def _legend(fig) -> tuple[set, set, set, int]:
    """(colours, hatches, markers, entries) of every legend of the figure."""
    colours, hatches, markers, n = set(), set(), set(), 0
    legends = list(fig.legends) + [ax.get_legend() for ax in fig.axes if ax.get_legend() is not None]
    for lg in legends:
        for h in lg.legend_handles:
            n += 1
            if isinstance(h, Line2D):
                colours.add(_rgb(h.get_color()))
                if h.get_marker() not in (None, "None", "", " "):
                    markers.add(h.get_marker())
            elif h.get_hatch():
                hatches.add(h.get_hatch())
            else:
                colours.add(_rgb(h.get_facecolor()))
    return colours, hatches, markers, n


def _check_legend(fig) -> None:
    """Every drawn colour, hatch and marker has a legend entry, and every legend colour was drawn."""
    colours, hatches, markers = _marks(fig)
    lc, lh, lm, n = _legend(fig)
    assert n > 0
    assert colours <= lc, f"colours drawn but not in the legend: {colours - lc}"
    assert hatches <= lh, f"hatches drawn but not in the legend: {hatches - lh}"
    assert markers <= lm, f"markers drawn but not in the legend: {markers - lm}"
    assert lc <= colours, f"legend colours never drawn: {lc - colours}"


FIGURES = {
    "fleet_map": lambda inst, initial, outs, p: itt.plot_fleet_map(outs["closed"], p),
    "requests": lambda inst, initial, outs, p: itt.plot_request_execution(outs, p),
    "berths_actual": lambda inst, initial, outs, p: itt.plot_actual_berths(outs["closed"], p),
    "berths_actual_open": lambda inst, initial, outs, p: itt.plot_actual_berths(outs["open"], p),
    "berths_initial": lambda inst, initial, outs, p: sched_figs.plot_berth_gantt(inst, initial.schedule, p),
    "separation": lambda inst, initial, outs, p: itt.plot_separation(outs, p),
    "waiting": lambda inst, initial, outs, p: itt.plot_berth_waiting(outs, p),
    "timeline": lambda inst, initial, outs, p: sched_figs.plot_vessel_timeline(inst, initial.schedule, p),
    "windows": lambda inst, initial, outs, p: sched_figs.plot_request_windows(inst, initial.schedule, p),
    "cargo_scheduled": lambda inst, initial, outs, p: sched_figs.plot_cargo_on_board(inst, initial.schedule, p),
    "cargo_actual": lambda inst, initial, outs, p: itt.plot_cargo(outs["closed"], p),
    "port_day": lambda inst, initial, outs, p: port_day.plot_port_day({m: itt_metrics(o) for m, o in outs.items()}, p,
                                                                      float(inst.start_time_s)),
}
#: figures that say what a colour means with a colour bar, not a legend (beyond a few vessels)
COLOUR_BAR = {"cargo_scheduled", "cargo_actual"}


@pytest.mark.parametrize("size", sorted(SIZES))
@pytest.mark.parametrize("name", sorted(FIGURES))
def test_figure_scales_and_lists_every_mark(name, size, runs, captured, tmp_path):
    """Each figure draws at 24, 100 and 500 requests, writes a PNG, and its legend lists every kind of mark."""
    inst, initial, outs = runs(size)
    path = FIGURES[name](inst, initial, outs, tmp_path / f"{name}.png")
    assert Path(path).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert len(captured) == 1
    fig = captured[0]
    assert fig.get_figheight() <= scale.MAX_HEIGHT_IN + 1e-9
    if name in COLOUR_BAR and inst.n_vessels > fleet_gantt.FEW_VESSELS:
        assert any(ax.get_label() == "<colorbar>" for ax in fig.axes)
    else:
        _check_legend(fig)


@pytest.mark.parametrize("size, detail", [(24, True), (100, False), (500, False)])
def test_requests_switch_to_a_summary_beyond_the_detail_limit(size, detail, runs, captured, tmp_path):
    """Up to 60 requests one row per request (a tick each); beyond, a histogram and per-vessel bars."""
    inst, initial, outs = runs(size)
    itt.plot_request_execution(outs, tmp_path / "r.png")
    ax = captured[0].axes[0]
    if detail:
        assert len(ax.get_yticks()) == size
    else:
        assert len(captured[0].axes) == 4 and ax.get_ylabel() == "requests"


@pytest.mark.parametrize("vessels, panels", [(3, 1), (6, 6), (40, 1)])
def test_fleet_map_layout_follows_the_fleet_size(vessels, panels, captured, tmp_path):
    """One panel up to 4 vessels, one per vessel up to 16, a density map (with a colour bar) beyond."""
    _, _, outs = fake_run(12, vessels, 1800.0)
    itt.plot_fleet_map(outs["closed"], tmp_path / "m.png")
    fig = captured[0]
    drawn = [ax for ax in fig.axes if ax.get_visible() and ax.axison and ax.get_label() != "<colorbar>"]
    assert len(drawn) == panels
    assert (vessels > scale.MAP_PANELS_MAX_VESSELS) == any(ax.get_label() == "<colorbar>" for ax in fig.axes)


# ---------------------------------------------------------------- what the new figures measure
def _sim(xy: dict[str, list[tuple[float, float, float]]], ts: float = 1.0) -> SimResult:
    """A results table: per vessel a list of (x, y, sailing) per step."""
    cols = {"t_s": [], "vessel": [], "x_m": [], "y_m": [], "sailing": []}
    for vid, rows in xy.items():
        for k, (x, y, s) in enumerate(rows):
            cols["t_s"].append(k * ts)
            cols["vessel"].append(vid)
            cols["x_m"].append(x)
            cols["y_m"].append(y)
            cols["sailing"].append(s)
    return SimResult(scenario=None, controller="test", sampling_time_s=ts, columns=cols, steps=len(next(iter(xy.values()))))


def test_separation_over_time_is_the_least_counted_distance_per_step():
    """Per step the least distance among pairs not both moored (NaN when none counts); pair-steps
    below D_s as metrics.json counts them."""
    sim = _sim({"A": [(0, 0, 0), (0, 0, 1), (0, 0, 0), (0, 0, 0)],
                "B": [(5, 0, 0), (50, 0, 0), (0, 30, 0), (0, 300, 1)],
                "C": [(0, 9, 1), (0, 80, 1), (0, 200, 0), (400, 0, 0)]})
    t, d, pairs, below = traffic.separation_over_time(sim, 60.0)
    np.testing.assert_allclose(t, [0, 1, 2, 3])
    # step 0: A-B both moored (5 m) not counted, A-C 9 m; step 1: A-B 50 m; step 2: all moored; step 3: B-C
    assert d[0] == pytest.approx(9.0) and pairs[0] == ("A", "C")
    assert d[1] == pytest.approx(50.0) and pairs[1] == ("A", "B")
    assert np.isnan(d[2]) and pairs[2] is None
    assert d[3] == pytest.approx(300.0)
    assert below == separation_metrics(sim, 60.0)["separation_breaches"] == 3  # A-C, B-C at 0; A-B at 1


def test_separation_over_time_in_windows_keeps_the_lower_envelope():
    """Beyond max_points steps each window shows its least distance, at the step where it occurs."""
    rng = np.random.default_rng(3)
    rows = {v: [(float(x), float(y), 1.0) for x, y in rng.uniform(0, 500, (40, 2))] for v in "ABC"}
    sim = _sim(rows)
    t1, d1, _, b1 = traffic.separation_over_time(sim, 100.0)
    t5, d5, _, b5 = traffic.separation_over_time(sim, 100.0, max_points=8)
    assert len(d5) == 8 and b5 == b1
    for j in range(8):
        assert d5[j] == pytest.approx(np.nanmin(d1[5 * j : 5 * j + 5]))
        assert d1[int(t5[j])] == pytest.approx(d5[j])


class _Inst:
    berths = ("1", "2")
    node_berth = np.array([0, 0, 1, 0, 1])
    node_release = np.array([0.0, 0.0, 150.0, 0.0, 0.0])


class _Out:
    def __init__(self, records):
        self.instance = _Inst()
        self.missions = {"V1": Mission("V1", 0, [], "1", records=records)}

        class _S:
            steps, sampling_time_s = 1000, 1.0

        self.sim = _S()


def test_waits_split_into_berth_and_release():
    """A node reached at 100 s, released at 150 s and served from 200 s waited 50 s for its release and
    50 s for the berth; a hold before arrival counts from the hold."""
    recs = {2: NodeRecord(2, arrival_s=100.0, berthing_s=200.0, departure_s=320.0),
            4: NodeRecord(4, hold_s=400.0, arrival_s=450.0, berthing_s=470.0, departure_s=590.0),
            3: NodeRecord(3, arrival_s=700.0)}
    waits = berths.visit_waits(_Out(recs))
    assert waits["2"] == [(50.0, 50.0), (70.0, 0.0)]
    assert waits["1"] == []


def test_stays_merge_services_one_after_another():
    """Two services of one vessel back to back at one berth are one stay; a later visit is another."""
    recs = {1: NodeRecord(1, arrival_s=10.0, berthing_s=30.0, departure_s=150.0),
            0: NodeRecord(0, arrival_s=150.0, berthing_s=150.0, departure_s=270.0),
            3: NodeRecord(3, arrival_s=600.0, berthing_s=600.0, departure_s=720.0)}
    stays = berths.outcome_stays(_Out(recs))
    assert [(s.berth, s.came_s, s.start_s, s.end_s) for s in stays] == [("1", 10.0, 30.0, 270.0), ("1", 600.0, 600.0, 720.0)]


def test_heights_grow_with_rows_up_to_the_cap():
    """Figure height grows by a row height per row and stops at the cap; colours stay distinct up to 20 vessels."""
    assert scale.height_for(10) < scale.height_for(40) <= scale.MAX_HEIGHT_IN
    assert scale.height_for(10_000) == scale.MAX_HEIGHT_IN
    assert len({scale.vessel_colour(k, 20) for k in range(20)}) == 20

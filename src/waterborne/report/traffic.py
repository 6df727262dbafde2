"""The fleet over the port at any fleet size, and its separation over time (ch. 3.1.2, (3.8)).

Fleet tracks: every track in one panel up to
:data:`~waterborne.report.scale.MAP_ONE_PANEL_MAX_VESSELS` vessels, one small panel per vessel
(the others' tracks in light grey behind it) up to
:data:`~waterborne.report.scale.MAP_PANELS_MAX_VESSELS`, and beyond that a density map of where
the hulls sailed. Separation over time: per control step the least distance among pairs of hulls
that are not both moored (the rule of :func:`waterborne.sim.metrics.separation`, which computes
it), against the safety distance D_s.
"""

from __future__ import annotations

import math
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.lines import Line2D  # noqa: E402
from matplotlib.patches import Patch  # noqa: E402
from matplotlib.ticker import FuncFormatter  # noqa: E402

from waterborne.report import loop_title, save_figure  # noqa: E402
from waterborne.report.scale import (  # noqa: E402
    MAP_ONE_PANEL_MAX_VESSELS, MAP_PANELS_MAX_VESSELS, legend_columns, legend_outside, vessel_colour,
)
from waterborne.sim.metrics import fleet_arrays, separation  # noqa: E402

LANE_COLOUR = "0.82"
PANEL_COLOUR = "#1f4e9c"
LOOP_COLOURS = {"closed": "#1f77b4", "open": "#ff7f0e"}


# ---------------------------------------------------------------- the port and the tracks
def _port_extent(scn, tracks=None) -> tuple[float, float, float, float]:
    """(x0, x1, y0, y1) around the berths, the lanes and the tracks (when given), with a margin."""
    pts = [b.position for b in scn.berths.values()] + [p for r in scn.lanes.values() for p in r.waypoints]
    xy = np.asarray(pts, float).reshape(-1, 2)
    for x, y, *_ in (tracks or {}).values():
        ok = np.isfinite(x) & np.isfinite(y)
        if np.any(ok):
            xy = np.vstack([xy, [[x[ok].min(), y[ok].min()], [x[ok].max(), y[ok].max()]]])
    (x0, y0), (x1, y1) = xy.min(axis=0), xy.max(axis=0)
    pad = 0.06 * max(x1 - x0, y1 - y0, 1.0)
    return x0 - pad, x1 + pad, y0 - pad, y1 + pad


def _draw_port(ax, scn, tracks=None, labels: bool = True, lane_colour: str = LANE_COLOUR) -> list:
    """Lanes, berths (and their ids), the view around them and the ``tracks``; returns their legend handles."""
    for route in scn.lanes.values():
        w = route.waypoints
        ax.plot(w[:, 0], w[:, 1], "-", color=lane_colour, lw=3.5, solid_capstyle="round", zorder=0)
    for bid, berth in scn.berths.items():
        ax.plot(*berth.position, "ks", ms=5, zorder=4)
        if labels:
            ax.annotate(f" {bid}", berth.position, fontsize=8, zorder=4)
    x0, x1, y0, y1 = _port_extent(scn, tracks)
    ax.set_xlim(x0, x1)
    ax.set_ylim(y0, y1)
    ax.set_aspect("equal", adjustable="box")
    return [Line2D([], [], color=lane_colour, lw=3.5, label="lane"),
            Line2D([], [], ls="", marker="s", ms=5, color="k", label="berth (id)")]


def _tracks(out) -> dict[str, tuple[np.ndarray, np.ndarray, np.ndarray]]:
    """Per vessel (x, y, sailing) over the steps (one pass over the results table)."""
    ids, _, a = fleet_arrays(out.sim, ("x_m", "y_m", "sailing"))
    sail = a["sailing"] if "sailing" in out.sim.columns else np.ones_like(a["x_m"])
    return {vid: (a["x_m"][i], a["y_m"][i], sail[i]) for i, vid in enumerate(ids) if vid in out.missions}


def _one_panel(out, tracks) -> tuple:
    scn = out.sim.scenario
    fig, ax = plt.subplots(figsize=(7.5, 8), layout="constrained")
    handles = _draw_port(ax, scn, tracks)
    for k, (vid, (x, y, _)) in enumerate(tracks.items()):
        col = vessel_colour(k, len(tracks))
        ax.plot(x, y, "-", color=col, lw=1.1, alpha=0.9)
        ax.plot(x[:1], y[:1], "o", color=col, mec="k", mew=0.5, ms=6, zorder=5)
        handles.append(Line2D([], [], color=col, lw=1.5, label=f"vessel {vid}"))
    handles.append(Line2D([], [], ls="", marker="o", color="k", mec="k", mfc="w", ms=6, label="start of a track"))
    ax.set_xlabel("x (east) [m]")
    ax.set_ylabel("y (north) [m]")
    ax.grid(True, alpha=0.3)
    return fig, ax, handles


def _panels(out, tracks) -> tuple:
    scn = out.sim.scenario
    n = len(tracks)
    cols = min(4, math.ceil(math.sqrt(n)))
    rows = math.ceil(n / cols)
    x0, x1, y0, y1 = _port_extent(scn, tracks)
    w = 3.0
    h = w * (y1 - y0) / max(x1 - x0, 1e-9)
    fig, axes = plt.subplots(rows, cols, figsize=(w * cols + 1.8, h * rows + 0.8), squeeze=False, layout="constrained")
    for ax in axes.flat[n:]:
        ax.set_axis_off()
    for k, (ax, (vid, (x, y, _))) in enumerate(zip(axes.flat, tracks.items())):
        handles = _draw_port(ax, scn, tracks, labels=(k == 0))
        for other, (xo, yo, _) in tracks.items():
            if other != vid:
                ax.plot(xo, yo, "-", color="0.65", lw=0.5, alpha=0.5, zorder=1)
        col = PANEL_COLOUR  # one vessel per panel: no colour needed to tell it apart
        ax.plot(x, y, "-", color=col, lw=1.2, zorder=3)
        ax.plot(x[:1], y[:1], "o", color=col, mec="k", mew=0.5, ms=5, zorder=5)
        ax.set_title(f"vessel {vid}", fontsize=9)
        ax.tick_params(labelsize=6)
    handles += [Line2D([], [], color=PANEL_COLOUR, lw=1.5, label="the panel's vessel"),
                Line2D([], [], color="0.65", lw=0.8, label="the other vessels"),
                Line2D([], [], ls="", marker="o", color="k", mec="k", mfc="w", ms=5, label="start of a track")]
    return fig, axes.flat[cols - 1], handles


def _density(out, tracks) -> tuple:
    scn = out.sim.scenario
    fig, ax = plt.subplots(figsize=(8.5, 8), layout="constrained")
    handles = _draw_port(ax, scn, tracks, lane_colour="0.9")
    on = {v: (sail > 0) & np.isfinite(x) & np.isfinite(y) for v, (x, y, sail) in tracks.items()}
    xs = np.concatenate([x[on[v]] for v, (x, _, _) in tracks.items()] + [np.zeros(0)])
    ys = np.concatenate([y[on[v]] for v, (_, y, _) in tracks.items()] + [np.zeros(0)])
    if xs.size:
        x0, x1, y0, y1 = _port_extent(scn, tracks)
        hb = ax.hexbin(xs, ys, gridsize=70, extent=(x0, x1, y0, y1), mincnt=1, bins="log", cmap="viridis", zorder=2)
        fig.colorbar(hb, ax=ax, shrink=0.6, pad=0.02, label=f"sailing hull-steps per cell ({len(tracks)} vessels, log)")
    for bid, berth in scn.berths.items():
        ax.plot(*berth.position, "ks", ms=5, zorder=4)
    ax.set_xlabel("x (east) [m]")
    ax.set_ylabel("y (north) [m]")
    return fig, ax, handles


def plot_fleet_map(out, path) -> Path:
    """Tracks of the fleet over the port: one panel, one panel per vessel, or a density map (module doc)."""
    tracks = _tracks(out)
    if len(tracks) <= MAP_ONE_PANEL_MAX_VESSELS:
        fig, ax, handles = _one_panel(out, tracks)
    elif len(tracks) <= MAP_PANELS_MAX_VESSELS:
        fig, ax, handles = _panels(out, tracks)
    else:
        fig, ax, handles = _density(out, tracks)
    legend_outside(ax, handles, [h.get_label() for h in handles], ncol=legend_columns(len(handles), 24))
    fig.suptitle(f"{out.sim.scenario.name}: fleet tracks ({out.mode} loop)", fontsize=11)
    return save_figure(fig, path)


# ---------------------------------------------------------------- separation over time
#: separation over time: at most this many points; a longer run is cut into windows of steps and
#: each window shows its least distance at the step where it occurs (the lower envelope, exact)
SEPARATION_POINTS = 2000


def separation_over_time(sim, safety_distance_m: float | None = None, max_points: int = SEPARATION_POINTS):
    """Least distance among hulls not both moored, per control step (per window of steps beyond
    ``max_points`` steps), through :func:`waterborne.sim.metrics.separation` (its rule, its code).

    Returns (times, least distances, pairs, pair-steps below D_s): the time of each step's (window's)
    least distance, the distance (NaN where fewer than two hulls count), the pair of vessel ids (or
    None) and the number of pair-steps closer than ``safety_distance_m`` over the run (the
    ``separation_breaches`` of metrics.json).
    """
    ids, t, a = fleet_arrays(sim, ("x_m", "y_m", "sailing"))
    sail = a["sailing"] if "sailing" in sim.columns else np.ones_like(a["x_m"])
    w = max(1, math.ceil(len(t) / max_points))
    starts = range(0, len(t), w)
    times, least = np.full(len(starts), np.nan), np.full(len(starts), np.nan)
    pairs: list[tuple[str, str] | None] = [None] * len(starts)
    breaches = 0
    for n, k in enumerate(starts):
        cut = slice(k, k + w)
        rep = separation(a["x_m"][:, cut], a["y_m"][:, cut], sail[:, cut], safety_distance_m)
        breaches += rep.breaches
        times[n] = t[min(k, len(t) - 1)]
        if rep.least is not None:
            d, i, j, kk = rep.least
            times[n], least[n], pairs[n] = t[k + kk], d, (ids[i], ids[j])
    return times, least, pairs, breaches


def plot_separation(outcomes: dict, path, safety_distance_m: float | None = None) -> Path:
    """Least separation per control step (hulls not both moored), one line per loop, against D_s (log scale)."""
    first = next(iter(outcomes.values()))
    ds = first.sim.scenario.fleet.safety_distance_m if safety_distance_m is None else safety_distance_m
    fig, ax = plt.subplots(figsize=(11, 4.2))
    handles, lows = [], []
    for m, (mode, out) in enumerate(outcomes.items()):
        t, d, pairs, below = separation_over_time(out.sim, ds)
        col = LOOP_COLOURS.get(mode, "C2")
        ax.plot(t, np.maximum(d, 0.1), "-", color=col, lw=0.9)
        handles.append(Line2D([], [], color=col, lw=1.2, label=f"{loop_title(mode)} ({below} pair-steps < D_s)"))
        if np.any(np.isfinite(d)):
            k = int(np.nanargmin(d))
            lows.append(d[k])
            ax.plot(t[k], max(d[k], 0.1), "*", color=col, mec="k", ms=11, zorder=5)
            ax.annotate(f"{d[k]:.1f} m, {pairs[k][0]}–{pairs[k][1]}, t = {t[k]:.0f} s", (t[k], max(d[k], 0.1)),
                        xytext=(8, 6 + 11 * m), textcoords="offset points", fontsize=7, color=col,
                        bbox={"facecolor": "white", "alpha": 0.8, "lw": 0, "pad": 1})
    ax.set_yscale("log")
    ax.yaxis.set_major_formatter(FuncFormatter(lambda v, _: f"{v:g}"))
    ax.yaxis.set_minor_formatter(FuncFormatter(lambda v, _: f"{v:g}" if f"{v:g}"[0] in "25" else ""))
    lo = max(0.1, 0.5 * min(lows + ([ds] if ds else [1.0])))
    ax.set_ylim(lo, None)
    if ds is not None:
        ax.axhline(ds, color="r", ls="--", lw=1.1)
        ax.axhspan(lo, ds, color="r", alpha=0.07, lw=0)
        handles += [Line2D([], [], color="r", ls="--", lw=1.1, label=f"safety distance D_s = {ds:g} m"),
                    Patch(color="r", alpha=0.15, label="below D_s")]
    handles.append(Line2D([], [], ls="", marker="*", ms=10, color=LOOP_COLOURS.get(next(iter(outcomes)), "C2"), mec="k",
                          label="least over the run (pair, time), the loop's colour"))
    ax.set_xlabel("t [s]")
    ax.set_ylabel("least distance [m] (log)")
    ax.grid(True, which="both", alpha=0.25)
    per = "per control step" if len(t) >= first.sim.steps else f"least per {math.ceil(first.sim.steps / len(t))} steps"
    ax.set_title(f"separation over time: least distance among hulls not both moored, {per}")
    legend_outside(ax, handles, [h.get_label() for h in handles])
    return save_figure(fig, path)

"""Berth figures of ch. 7 that stay legible at hundreds of requests: occupation (Figures 7.12–7.14)
and the time vessels waited before their service, per berth.

A *stay* is one vessel at one berth: it came (reached the berth, or turned off to its holding
point), waited, and was served from ``start_s`` to ``end_s`` (consecutive services of one vessel
at one berth are one stay). Occupation draws each stay as a bar in its berth's row, service solid
and the wait hatched in a band below it (waits that overlap in time get their own sub-bands);
vessels are told apart by colour and by their id written in the bar up to
:data:`~waterborne.report.scale.DETAIL_MAX_VESSELS` vessels and
:data:`~waterborne.report.scale.DETAIL_MAX_REQUESTS` requests, beyond which the bars share one
colour and a side panel sums each berth up (busy share, stays, mean wait).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.lines import Line2D  # noqa: E402
from matplotlib.patches import Patch  # noqa: E402

from waterborne.report import loop_title, save_figure  # noqa: E402
from waterborne.report.scale import (  # noqa: E402
    DETAIL_MAX_REQUESTS, DETAIL_MAX_VESSELS, legend_columns, legend_outside, lighter, vessel_colour,
)
from waterborne.schedule.instance import START  # noqa: E402

#: colour of service bars in the summary view, and of waits in both views
SERVICE_COLOUR = "#4c72b0"
BUSY_COLOUR = "#8da0cb"
WAIT_COLOUR = "0.55"
#: causes of a wait before service, and their colours (waiting figure)
WAIT_CAUSES = (("berth", "berth occupied or within T of another vessel", "#c44e52"),
               ("release", "request not yet released", "#dd8452"))


@dataclass(frozen=True)
class Stay:
    """One vessel at one berth: came (reached it, or its holding point), service from start_s to end_s."""

    berth: str
    vessel: str
    came_s: float
    start_s: float
    end_s: float


# ---------------------------------------------------------------- stays from a schedule or a run
def schedule_stays(inst, schedule) -> tuple[list[Stay], list[tuple[str, str, float]]]:
    """Stays of a :class:`~waterborne.schedule.result.Schedule` (arrival, service start, last departure)
    and each used vessel's departure from its start berth (berth, vessel, time)."""
    stays, starts = [], []
    for vs in schedule.vessels:
        if not vs.used:
            continue
        vid = inst.vessel_ids[vs.vessel]
        group: list = []
        for v in vs.visits:
            b = inst.berths[inst.node_berth[v.node]]
            if inst.node_kind(v.node) == START:
                starts.append((b, vid, float(v.departure_s)))
                continue
            if group and inst.berths[inst.node_berth[group[-1].node]] != b:
                stays.append(_stay_of(inst, vid, group))
                group = []
            group.append(v)
        if group:
            stays.append(_stay_of(inst, vid, group))
    return stays, starts


def _stay_of(inst, vid: str, visits: list) -> Stay:
    b = inst.berths[inst.node_berth[visits[0].node]]
    return Stay(b, vid, float(visits[0].arrival_s), float(visits[0].service_start_s), float(visits[-1].departure_s))


def _came(rec) -> float | None:
    """When the vessel came for the node: reached the berth, or turned off to its holding point if earlier."""
    times = [t for t in (rec.hold_s, rec.arrival_s, rec.berthing_s) if t is not None]
    return min(times) if times else None


def outcome_stays(out) -> list[Stay]:
    """Actual stays of an ITT run, from each vessel's node records (services one after another at one
    berth are one stay); a service still running at the end of the run ends there."""
    inst, t_end = out.instance, float(out.sim.steps) * float(out.sim.sampling_time_s)
    stays = []
    for vid, m in out.missions.items():
        recs = sorted((r for r in m.records.values() if r.berthing_s is not None), key=lambda r: r.berthing_s)
        cur = None
        for r in recs:
            b = inst.berths[inst.node_berth[r.node]]
            end = float(r.departure_s) if r.departure_s is not None else t_end
            if cur is not None and cur.berth == b and r.arrival_s is not None and abs(r.arrival_s - cur.end_s) < 1e-6:
                cur = Stay(b, vid, cur.came_s, cur.start_s, end)
                continue
            if cur is not None:
                stays.append(cur)
            cur = Stay(b, vid, float(_came(r)), float(r.berthing_s), end)
        if cur is not None:
            stays.append(cur)
    return stays


def visit_waits(out) -> dict[str, list[tuple[float, float]]]:
    """Per berth, each served node's wait before its service as (waiting for the berth, waiting for the
    release) in s: from when the vessel came (:func:`_came`) to its service start, the part before the
    node's release time counted as waiting for the release (ch. 7.4.2: a vessel is served once the
    berth is free and the request released)."""
    inst = out.instance
    release = inst.node_release
    waits: dict[str, list[tuple[float, float]]] = {b: [] for b in inst.berths}
    for m in out.missions.values():
        for node, rec in m.records.items():
            if rec.berthing_s is None:
                continue
            came = _came(rec)
            total = max(0.0, float(rec.berthing_s) - came)
            for_release = float(np.clip(min(float(rec.berthing_s), float(release[node])) - came, 0.0, total))
            waits[inst.berths[inst.node_berth[node]]].append((total - for_release, for_release))
    return waits


# ---------------------------------------------------------------- occupation
def _lanes(intervals: list[tuple[float, float]]) -> list[int]:
    """Sub-band of each interval so that intervals in one sub-band do not overlap (greedy, by start)."""
    order = sorted(range(len(intervals)), key=lambda i: intervals[i][0])
    ends: list[float] = []
    lane = [0] * len(intervals)
    for i in order:
        a, b = intervals[i]
        k = next((j for j, e in enumerate(ends) if e <= a + 1e-9), len(ends))
        if k == len(ends):
            ends.append(b)
        else:
            ends[k] = b
        lane[i] = k
    return lane


def _draw_waits(ax, rows: dict[str, int], stays: list[Stay], colour_of) -> int:
    """Hatched wait bars in the band below each berth's service bars; returns how many were drawn."""
    drawn = 0
    for b, y in rows.items():
        mine = [s for s in stays if s.berth == b and s.start_s - s.came_s > 1e-6]
        lanes = _lanes([(s.came_s, s.start_s) for s in mine])
        n = max(lanes, default=0) + 1
        h = 0.26 / n
        for s, k in zip(mine, lanes):
            ax.barh(y + 0.18 + (k + 0.5) * h, s.start_s - s.came_s, left=s.came_s, height=h * 0.9,
                    color=lighter(colour_of(s.vessel), 0.6), hatch="////", edgecolor=WAIT_COLOUR, lw=0.0)
            drawn += 1
    return drawn


def draw_occupation(ax, berths: list[str], vessel_ids: list[str], stays: list[Stay], starts=(),
                    detail: bool = True) -> list:
    """Draw the stays into ``ax`` (one row per berth, first berth on top); returns the legend handles
    of every mark drawn: a patch per vessel (detail) or "service" (summary), "waiting", "leaves its start berth"."""
    rows = {b: i for i, b in enumerate(berths)}
    k_of = {v: k for k, v in enumerate(vessel_ids)}

    def colour_of(vid: str):
        return vessel_colour(k_of[vid], len(vessel_ids)) if detail else SERVICE_COLOUR

    span = max([s.end_s for s in stays] + [1.0]) - min([s.came_s for s in stays] + [0.0])
    for s in stays:
        ax.barh(rows[s.berth] - 0.08, s.end_s - s.start_s, left=s.start_s, height=0.46, color=colour_of(s.vessel),
                edgecolor="white", lw=0.6)
        if detail and s.end_s - s.start_s > 0.022 * span:
            ax.text(0.5 * (s.start_s + s.end_s), rows[s.berth] - 0.08, s.vessel, ha="center", va="center",
                    fontsize=6.5, color="white", fontweight="bold")
    handles = ([Patch(color=colour_of(v), label=v) for v in vessel_ids if any(s.vessel == v for s in stays)]
               if detail else [Patch(color=SERVICE_COLOUR, label="service")])
    if _draw_waits(ax, rows, stays, colour_of):
        handles.append(Patch(facecolor="white", hatch="////", edgecolor=WAIT_COLOUR, label="waiting before service"))
    if starts:
        for b, vid, t in starts:
            ax.plot([t, t], [rows[b] - 0.36, rows[b] + 0.2], color=colour_of(vid), lw=1.6)
        handles.append(Line2D([], [], color=colour_of(starts[0][1]), lw=1.6,
                              label="leaves its start berth" + (" (vessel's colour)" if detail else "")))
    ax.set_yticks(range(len(berths)), [f"berth {b}" for b in berths])
    ax.set_ylim(len(berths) - 0.5, -0.5)
    ax.set_xlim(left=0.0)
    ax.set_xlabel("t [s]")
    ax.grid(True, axis="x", alpha=0.3)
    return handles


def _summary_panel(ax, berths: list[str], stays: list[Stay]) -> list:
    """Per berth: share of the occupied span that it was serving, with the number of stays and the mean wait."""
    t0 = min([s.came_s for s in stays] + [0.0])
    t1 = max([s.end_s for s in stays] + [1.0])
    for i, b in enumerate(berths):
        mine = [s for s in stays if s.berth == b]
        busy = sum(s.end_s - s.start_s for s in mine) / max(t1 - t0, 1e-9)
        wait = np.mean([s.start_s - s.came_s for s in mine]) if mine else 0.0
        ax.barh(i, 100 * busy, height=0.5, color=BUSY_COLOUR)
        ax.text(100 * busy + 2, i, f"{len(mine)} stays\nwait ∅ {wait:.0f} s", va="center", fontsize=7)
    ax.set_xlim(0, 140)
    ax.set_xticks([0, 50, 100])
    ax.set_xlabel("serving [% of the span]")
    ax.grid(True, axis="x", alpha=0.3)
    return [Patch(color=BUSY_COLOUR, label="share of the span serving (right)")]


def plot_occupation(berths: list[str], vessel_ids: list[str], stays: list[Stay], path, title: str,
                    starts=(), n_requests: int = 0) -> Path:
    """Berth occupation figure: detail (one colour and label per vessel) up to the limits of
    :mod:`waterborne.report.scale`, else one colour with a per-berth summary panel beside it."""
    detail = n_requests <= DETAIL_MAX_REQUESTS and len(vessel_ids) <= DETAIL_MAX_VESSELS
    h = 1.6 + 0.62 * len(berths)
    if detail:
        fig, ax = plt.subplots(figsize=(11, max(3.2, h)))
        handles = draw_occupation(ax, berths, vessel_ids, stays, starts, detail=True)
        ax.set_title(title, fontsize=11)
    else:
        fig, (ax, side) = plt.subplots(1, 2, figsize=(13, max(3.2, h)), sharey=True,
                                       gridspec_kw={"width_ratios": [5, 1.1], "wspace": 0.04})
        handles = draw_occupation(ax, berths, vessel_ids, stays, starts, detail=False)
        handles += _summary_panel(side, berths, stays)
        ax.set_title(f"{title}: {len(vessel_ids)} vessels, {len(stays)} stays", fontsize=11)
        ax = side
    legend_outside(ax, handles, [h.get_label() for h in handles], ncol=legend_columns(len(handles)))
    return save_figure(fig, path)


# ---------------------------------------------------------------- waiting per berth
def plot_berth_waiting(outcomes: dict, path) -> Path:
    """Per berth and loop: the mean wait per served node before its service, split into waiting for the
    berth and for the release (stacked bars), and every node's wait (dots)."""
    modes = list(outcomes)
    berths = list(next(iter(outcomes.values())).instance.berths)
    fig, axes = plt.subplots(1, len(modes), figsize=(6.2 * len(modes), 1.9 + 0.55 * len(berths)), sharey=True,
                             sharex=True, squeeze=False)
    rng = np.random.default_rng(0)  # jitter of the dots only
    for ax, mode in zip(axes[0], modes):
        waits = visit_waits(outcomes[mode])
        for i, b in enumerate(berths):
            w = np.asarray(waits[b], float).reshape(-1, 2)
            left = 0.0
            for j, (_, _, col) in enumerate(WAIT_CAUSES):
                mean = float(w[:, j].mean()) if len(w) else 0.0
                ax.barh(i, mean, left=left, height=0.55, color=col)
                left += mean
            total = w.sum(axis=1)
            ax.scatter(total, i + rng.uniform(-0.22, 0.22, len(total)), s=9, color="k", alpha=0.45, lw=0, zorder=3)
            ax.text(0.99, i, f"{len(w)} nodes, mean {left:.0f} s, Σ {total.sum() / 60:.0f} min",
                    transform=ax.get_yaxis_transform(), va="center", ha="right", fontsize=7,
                    bbox={"facecolor": "white", "alpha": 0.8, "lw": 0, "pad": 1})
        ax.set_yticks(range(len(berths)), [f"berth {b}" for b in berths])
        ax.set_ylim(len(berths) - 0.5, -0.5)
        ax.set_xlim(left=0.0)
        ax.set_xlabel("wait before service [s]")
        ax.grid(True, axis="x", alpha=0.3)
        ax.set_title(loop_title(mode))
    handles = [Patch(color=col, label=f"mean wait: {text}") for _, text, col in WAIT_CAUSES]
    handles.append(Line2D([], [], ls="", marker="o", ms=4, color="k", alpha=0.45, label="one served node (its whole wait)"))
    fig.suptitle("waiting per berth: from reaching the berth (or its holding point) to the service start", fontsize=11)
    fig.tight_layout(rect=(0, 0.07, 1, 1))
    fig.legend(handles=handles, loc="lower center", ncol=3, fontsize=8, frameon=False)
    return save_figure(fig, path)

"""Request execution of an ITT run (Figures 7.10–7.11) at any number of requests.

Up to :data:`~waterborne.report.scale.DETAIL_MAX_REQUESTS` requests: one row per request, grouped
by the vessel the initial schedule gives it (shaded bands, the vessel's id at the right) and
sorted by scheduled pickup within a vessel; each row shows the time window, the scheduled span
(pickup arrival to delivery end) and the actual one, on time or late, or a cross at the due time
when it was never delivered. Beyond, per loop: the distribution of delivery end − due time (a
histogram, late in red) and per vessel the TEU delivered on time, late or not at all.
"""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.lines import Line2D  # noqa: E402
from matplotlib.patches import Patch  # noqa: E402
from matplotlib.transforms import blended_transform_factory  # noqa: E402

from waterborne.report import loop_title, save_figure  # noqa: E402
from waterborne.report.scale import DETAIL_MAX_REQUESTS, height_for, label_size  # noqa: E402

WINDOW_COLOUR = "#f2b8b5"
SCHEDULED_COLOUR = "#e6b800"
ON_TIME_COLOUR = "#3a923a"
LATE_COLOUR = "#c0392b"
UNDELIVERED_COLOUR = "0.25"
#: a delivery ending this many s after its due time is late (as the non-performance rate counts it)
LATE_TOL_S = 1e-6


def _status(r: dict) -> str:
    if not r["delivered"]:
        return "undelivered"
    return "late" if (r["delay_s"] or 0.0) > LATE_TOL_S else "on time"


def _non_performance(rows: list[dict]) -> float:
    tot = sum(r["volume_teu"] for r in rows)
    return sum(r["volume_teu"] for r in rows if _status(r) != "on time") / tot if tot else 0.0


def vessel_groups(out, rows: list[dict]) -> list[tuple[str, list[int]]]:
    """(vessel id, row indices) in the fleet's order, each vessel's requests by scheduled pickup.
    The vessel is the one that served the request (the initial schedule's assignment unless an
    online dispatch moved it, docs/online.md); requests no schedule had (announced during the run)
    follow by actual start; those no vessel took come last ("none"), by release."""
    inst = out.instance
    sched: dict[str, tuple[str, float]] = {}
    for vs in out.initial.schedule.vessels:
        for v in vs.visits[1:]:
            r = inst.node_request(v.node)
            if r is not None and v.node == inst.pickup(r):
                sched[inst.request_ids[r]] = (inst.vessel_ids[vs.vessel], float(v.arrival_s))
    def who(r):
        return r.get("vessel") or sched.get(r["request"], (None,))[0]

    def when(r):
        got = sched.get(r["request"])
        if got is not None:
            return (0, got[1])
        start = r.get("actual_start_s")
        return (1, float(r["release_s"] if start is None else start))

    groups = []
    for vid in inst.vessel_ids:
        mine = [i for i, r in enumerate(rows) if who(r) == vid]
        if mine:
            groups.append((vid, sorted(mine, key=lambda i: when(rows[i]))))
    rest = [i for i, r in enumerate(rows) if who(r) is None]
    if rest:
        groups.append(("none", sorted(rest, key=lambda i: rows[i]["release_s"])))
    return groups


def _draw_detail(ax, out, rows: list[dict], t_end: float) -> set[str]:
    """One row per request (first on top); returns the kinds of marks drawn."""
    drawn: set[str] = set()
    y, ticks, labels = 0.0, [], []
    side = blended_transform_factory(ax.transAxes, ax.transData)
    for g, (vid, idx) in enumerate(vessel_groups(out, rows)):
        y0 = y
        for i in idx:
            r = rows[i]
            ax.barh(y, r["due_s"] - r["release_s"], left=r["release_s"], height=0.84, color=WINDOW_COLOUR, lw=0)
            drawn.add("window")
            if r["scheduled_start_s"] is not None and r["scheduled_end_s"] is not None:
                ax.barh(y - 0.19, r["scheduled_end_s"] - r["scheduled_start_s"], left=r["scheduled_start_s"],
                        height=0.3, color=SCHEDULED_COLOUR, lw=0)
                drawn.add("scheduled")
            st = _status(r)
            if st != "undelivered" and r["actual_start_s"] is not None:
                ax.barh(y + 0.19, r["actual_end_s"] - r["actual_start_s"], left=r["actual_start_s"], height=0.3,
                        color=ON_TIME_COLOUR if st == "on time" else LATE_COLOUR, lw=0)
                drawn.add(st)
            elif st == "undelivered":
                ax.plot(r["due_s"], y, "x", color=UNDELIVERED_COLOUR, ms=6, mew=1.6)
                drawn.add(st)
            ticks.append(y)
            labels.append(str(r["request"]))
            y += 1.0
        if g % 2 == 0:
            ax.axhspan(y0 - 0.5, y - 0.5, color="0.92", zorder=-1, lw=0)
        ax.text(1.005, 0.5 * (y0 + y - 1.0), vid, transform=side, va="center", ha="left", fontsize=8, clip_on=False)
        y += 0.5
    ax.set_yticks(ticks, labels, fontsize=label_size(len(rows)))
    ax.set_ylim(y - 0.5, -0.7)
    ax.set_ylabel("request (grouped by vessel, id at right)")
    ax.set_xlim(0, t_end)
    ax.set_xlabel("t [s]")
    ax.grid(True, axis="x", alpha=0.3)
    return drawn


def _detail_handles(drawn: set[str]) -> list:
    marks = [("window", Patch(color=WINDOW_COLOUR, label="time window [release, due]")),
             ("scheduled", Patch(color=SCHEDULED_COLOUR, label="scheduled (initial schedule)")),
             ("on time", Patch(color=ON_TIME_COLOUR, label="actual, on time")),
             ("late", Patch(color=LATE_COLOUR, label="actual, late (ends after due)")),
             ("undelivered", Line2D([], [], ls="", marker="x", ms=6, mew=1.6, color=UNDELIVERED_COLOUR,
                                    label="not delivered (at its due time)"))]
    return [h for k, h in marks if k in drawn] + [Patch(color="0.92", label="one vessel's requests (shaded bands)")]


def _draw_summary(ax_hist, ax_vessels, out, rows: list[dict]) -> set[str]:
    """Histogram of delivery end − due, and TEU per vessel on time / late / not delivered."""
    drawn: set[str] = set()
    lateness = np.array([r["actual_end_s"] - r["due_s"] for r in rows if r["delivered"]], float)
    if lateness.size:
        lo, hi = float(min(lateness.min(), -1.0)), float(max(lateness.max(), 1.0))
        width = (hi - lo) / 30.0
        bins = np.arange(np.floor(lo / width), np.ceil(hi / width) + 1.0) * width  # one bin edge at 0
        for part, col, kind in ((lateness[lateness <= LATE_TOL_S], ON_TIME_COLOUR, "on time"),
                                (lateness[lateness > LATE_TOL_S], LATE_COLOUR, "late")):
            if part.size:
                ax_hist.hist(part, bins=bins, color=col, edgecolor="white", lw=0.4)
                drawn.add(kind)
    ax_hist.axvline(0.0, color="k", lw=0.8)
    ax_hist.set_xlabel("delivery end − due time [s] (< 0: early)")
    ax_hist.set_ylabel("requests")
    ax_hist.grid(True, alpha=0.3)
    vids = list(out.instance.vessel_ids)
    teu = {v: {"on time": 0.0, "late": 0.0, "undelivered": 0.0} for v in vids + ["none"]}
    groups = dict(vessel_groups(out, rows))
    for vid, idx in groups.items():
        for i in idx:
            teu[vid][_status(rows[i])] += rows[i]["volume_teu"]
    shown = [v for v in vids if v in groups] + (["none"] if "none" in groups else [])
    idle = len(vids) - len([v for v in vids if v in groups])
    left = np.zeros(len(shown))
    for kind, col in (("on time", ON_TIME_COLOUR), ("late", LATE_COLOUR), ("undelivered", UNDELIVERED_COLOUR)):
        vals = np.array([teu[v][kind] for v in shown])
        if vals.any():
            ax_vessels.barh(range(len(shown)), vals, left=left, height=0.7, color=col, lw=0)
            drawn.add(kind)
        left += vals
    ax_vessels.set_yticks(range(len(shown)), shown, fontsize=label_size(len(shown)))
    ax_vessels.set_ylim(len(shown) - 0.5, -0.5)
    ax_vessels.set_xlabel("TEU of the vessel's requests" + (f" ({idle} vessel{'s' if idle > 1 else ''} without a request not shown)" if idle else ""))
    ax_vessels.grid(True, axis="x", alpha=0.3)
    return drawn


def plot_request_execution(outcomes: dict, path) -> Path:
    """Per loop (one column each): request execution, one row per request up to
    :data:`DETAIL_MAX_REQUESTS` requests, else a lateness histogram and TEU per vessel."""
    from waterborne.sim.itt import request_table

    modes = list(outcomes)
    tables = {m: request_table(outcomes[m]) for m in modes}
    n = len(next(iter(tables.values())))
    t_end = max(float(o.sim.steps) * float(o.sim.sampling_time_s) for o in outcomes.values())
    drawn: set[str] = set()
    if n <= DETAIL_MAX_REQUESTS:
        groups = len(vessel_groups(outcomes[modes[0]], tables[modes[0]]))
        fig, axes = plt.subplots(1, len(modes), figsize=(6.3 * len(modes), height_for(n + 0.5 * groups)),
                                 sharey=True, squeeze=False)
        for ax, m in zip(axes[0], modes):
            drawn |= _draw_detail(ax, outcomes[m], tables[m], t_end)
            ax.set_title(f"{loop_title(m)}: non-performance {100 * _non_performance(tables[m]):.2f} %")
        handles = _detail_handles(drawn)
    else:
        nv = len(vessel_groups(outcomes[modes[0]], tables[modes[0]]))
        fig, axes = plt.subplots(2, len(modes), figsize=(6.3 * len(modes), 3.0 + height_for(nv, base_in=0.8)),
                                 squeeze=False, gridspec_kw={"height_ratios": [3.0, max(1.0, height_for(nv, base_in=0.8) - 0.8)]})
        for j, m in enumerate(modes):
            drawn |= _draw_summary(axes[0][j], axes[1][j], outcomes[m], tables[m])
            undelivered = sum(1 for r in tables[m] if not r["delivered"])
            axes[0][j].set_title(f"{loop_title(m)}: {n} requests, non-performance {100 * _non_performance(tables[m]):.2f} %, "
                                 f"{undelivered} not delivered", fontsize=9)
        kinds = [("on time", ON_TIME_COLOUR, "on time"), ("late", LATE_COLOUR, "late (ends after due)"),
                 ("undelivered", UNDELIVERED_COLOUR, "not delivered")]
        handles = [Patch(color=c, label=t) for k, c, t in kinds if k in drawn]
        handles.append(Line2D([], [], color="k", lw=0.8, label="due time (histograms)"))
    fig.tight_layout(rect=(0, 0.45 / fig.get_figheight(), 1, 1))
    fig.legend(handles=handles, loc="lower center", ncol=min(len(handles), 3), fontsize=8, frameon=False)
    return save_figure(fig, path)

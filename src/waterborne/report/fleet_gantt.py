"""Per-vessel views of a large ITT fleet: what each vessel does when (services by berth, waits,
legs) and how many TEU it carries over time, one row per vessel.

The thesis's Figures 7.4 and 7.6 draw every vessel in one axes (berth against time; load
against time); beyond :data:`FEW_VESSELS` vessels those lines cross into a tangle, so
:mod:`waterborne.report.schedule` and :mod:`waterborne.report.itt` draw these instead: a row
per vessel (height growing with the fleet up to the cap of :mod:`waterborne.report.scale`).
"""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.lines import Line2D  # noqa: E402
from matplotlib.patches import Patch  # noqa: E402

from waterborne.report import save_figure  # noqa: E402
from waterborne.report.berths import WAIT_COLOUR  # noqa: E402
from waterborne.report.scale import height_for, label_size, legend_outside  # noqa: E402
from waterborne.schedule.instance import START  # noqa: E402

#: the thesis's one-axes figures up to this many vessels (and, for the timeline, 12 requests)
FEW_VESSELS = 6
FEW_REQUESTS = 12
LEG_COLOUR = "0.55"


def berth_colour(i: int):
    """Colour of berth index ``i`` (services are coloured by the berth they are at)."""
    return plt.get_cmap("tab10")(i % 10)


def plot_vessel_rows(inst, schedule, path, title: str) -> Path:
    """One row per used vessel: services as bars coloured by berth, the wait before them hatched,
    legs as thin lines between (the schedule's arrival, service start and departure times)."""
    used = [vs for vs in schedule.vessels if vs.used]
    fig, ax = plt.subplots(figsize=(12, height_for(len(used), row_in=0.3)))
    berths_seen: set[int] = set()
    waited = False
    for y, vs in enumerate(used):
        prev = None
        for v in vs.visits:
            b = int(inst.node_berth[v.node])
            if inst.node_kind(v.node) == START:
                prev = v
                continue
            if prev is not None and v.arrival_s > prev.departure_s:
                ax.plot([prev.departure_s, v.arrival_s], [y, y], "-", color=LEG_COLOUR, lw=0.8, zorder=1)
            if v.service_start_s > v.arrival_s + 1e-6:
                ax.barh(y, v.service_start_s - v.arrival_s, left=v.arrival_s, height=0.3, color="white",
                        hatch="////", edgecolor=WAIT_COLOUR, lw=0)
                waited = True
            ax.barh(y, v.departure_s - v.service_start_s, left=v.service_start_s, height=0.62, color=berth_colour(b),
                    lw=0)
            berths_seen.add(b)
            prev = v
    ax.set_yticks(range(len(used)), [inst.vessel_ids[vs.vessel] for vs in used], fontsize=label_size(len(used)))
    ax.set_ylim(len(used) - 0.5, -0.5)
    ax.set_xlim(left=0.0)
    ax.set_xlabel("t [s]")
    ax.grid(True, axis="x", alpha=0.3)
    idle = len(schedule.vessels) - len(used)
    ax.set_title(title + (f" ({idle} vessel{'s' if idle > 1 else ''} unused)" if idle else ""), fontsize=11)
    handles = [Patch(color=berth_colour(b), label=f"service at berth {inst.berths[b]}") for b in sorted(berths_seen)]
    handles.append(Line2D([], [], color=LEG_COLOUR, lw=0.8, label="sailing a leg"))
    if waited:
        handles.append(Patch(facecolor="white", hatch="////", edgecolor=WAIT_COLOUR, label="waiting before service"))
    legend_outside(ax, handles, [h.get_label() for h in handles])
    return save_figure(fig, path)


def plot_load_rows(vessel_ids: list[str], profiles: dict[str, tuple[np.ndarray, np.ndarray]], capacity_teu: float,
                   t_end: float, path, title: str) -> Path:
    """TEU on board as a colour per vessel row over time (``profiles``: vessel -> (times, TEU) steps,
    each value holding until the next time); the colour scale ends at the capacity Q."""
    rows = [v for v in vessel_ids if v in profiles]
    fig, ax = plt.subplots(figsize=(12, height_for(len(rows), row_in=0.28)))
    cmap = plt.get_cmap("YlOrRd", max(int(np.ceil(capacity_teu)), 1) + 1)
    mesh = None
    for y, vid in enumerate(rows):
        t, load = (np.asarray(a, float) for a in profiles[vid])
        if t.size == 0:
            continue
        edges = np.append(t, max(t_end, t[-1]))
        mesh = ax.pcolormesh(edges, [y - 0.4, y + 0.4], load[None, :], cmap=cmap, vmin=-0.5,
                             vmax=max(int(np.ceil(capacity_teu)), 1) + 0.5, shading="flat")
    if mesh is not None:
        bar = fig.colorbar(mesh, ax=ax, pad=0.01, label=f"TEU on board (capacity Q = {capacity_teu:g})")
        bar.set_ticks(range(max(int(np.ceil(capacity_teu)), 1) + 1))
    ax.set_yticks(range(len(rows)), rows, fontsize=label_size(len(rows)))
    ax.set_ylim(len(rows) - 0.5, -0.5)
    ax.set_xlim(0.0, t_end)
    ax.set_xlabel("t [s]")
    ax.set_title(title, fontsize=11)
    return save_figure(fig, path)

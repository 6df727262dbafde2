"""Trajectory figure: routes, obstacles, hull outlines along the track, per vessel; traffic (issue 15) grey,
its outlines at the times of the first vessel's."""

from __future__ import annotations

import math
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.patches import Polygon  # noqa: E402

from waterborne.report import save_figure  # noqa: E402


def hull_outline(x: float, y: float, psi: float, length: float, beam: float | None = None) -> np.ndarray:
    """A pointed-bow hull polygon (5 corners) at pose (x, y, ψ)."""
    beam = length / 5.0 if beam is None else beam
    L, B = length / 2.0, beam / 2.0
    pts = np.array([[L, 0.0], [0.6 * L, B], [-L, B], [-L, -B], [0.6 * L, -B]])
    c, s = math.cos(psi), math.sin(psi)
    return pts @ np.array([[c, s], [-s, c]]) + np.array([x, y])


def plot_trajectories(result, path: str | Path, title: str | None = None, hull_every_s: float | None = None) -> Path:
    """Plot every vessel's track on its route with obstacles and hull outlines; save a PNG."""
    scn = result.scenario
    fig, ax = plt.subplots(figsize=(8, 7))
    colors = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    for ob in scn.obstacles:
        ax.add_patch(Polygon(ob.corners(), closed=True, fc="0.6", ec="k", lw=0.8, alpha=0.8))
    length = scn.vessel_type.length_m
    marks: list[float] = []  # times of the hull outlines (the traffic is drawn at the same times)
    for i, vid in enumerate(result.arrival_time_s):
        col = colors[i % len(colors)]
        task = next((t for t in scn.tasks if t.vessel == vid), None)
        if task is not None:
            w = task.route.waypoints
            ax.plot(w[:, 0], w[:, 1], "--", color=col, lw=0.8, alpha=0.7)
            ax.plot(w[:, 0], w[:, 1], "o", color=col, ms=3, alpha=0.7)
        rows = result.vessel(vid)
        ax.plot(rows["x_m"], rows["y_m"], "-", color=col, lw=1.5, label=f"vessel {vid}")
        t = rows["t_s"]
        every = hull_every_s or max((t[-1] - t[0]) / 12.0, result.sampling_time_s) if len(t) else 1.0
        next_t = t[0] if len(t) else 0.0
        for k in range(len(t)):
            if t[k] + 1e-9 >= next_t or k == len(t) - 1:
                ax.add_patch(Polygon(hull_outline(rows["x_m"][k], rows["y_m"][k], rows["psi_rad"][k], length), closed=True, fc=col, ec="k", lw=0.4, alpha=0.6))
                next_t = t[k] + every
                if i == 0:
                    marks.append(float(t[k]))
    from waterborne.report.encounters import draw_traffic

    draw_traffic(ax, result, marks)
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_xlabel("x (east) [m]")
    ax.set_ylabel("y (north) [m]")
    ax.grid(True, alpha=0.3)
    ax.legend(loc="best", fontsize=8)
    ax.set_title(title or f"{scn.name}: {result.controller}")
    return save_figure(fig, path, dpi=120)

"""Monte Carlo of the disturbance (3.6): what a port day's figures look like over many seeds.

One figure, three panels, closed loop against open loop over the seeds of a sweep of
``meta.seed`` (``waterborne sweep SCENARIO --job run --set meta.seed=1:N``): the share of TEU
delivered late (non-performance, ch. 7.5.2), the least distance between two hulls (the
separation the fleet kept) and the control steps that broke a ν/τ limit. Each panel is a
histogram on bins shared by both loops (paired bars where there are few distinct values), with the median and the 95th percentile in the
legend; :func:`distribution_summary` gives the same numbers as data.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

#: (closed-loop column, open-loop column, panel title, unit label, scale to display)
PANELS = (
    ("non_performance_rate", "open_loop_non_performance_rate", "non-performance (late TEU / TEU)", "%", 100.0),
    ("min_pairwise_distance_m", "open_loop_min_pairwise_distance_m", "least separation of two hulls", "m", 1.0),
    ("constraint_violations", "open_loop_constraint_violations", "steps breaking a ν/τ limit", "steps", 1.0),
)


def _values(rows: list[dict], col: str) -> np.ndarray:
    vals = [r.get(col) for r in rows if not r.get("error")]
    return np.array([float(v) for v in vals if isinstance(v, (int, float)) and not isinstance(v, bool)
                     and math.isfinite(float(v))])


def distribution_summary(rows: list[dict]) -> dict:
    """Per panel column: count, mean, median, 5th / 95th percentile, min, max over the seeds that ran."""
    out = {}
    for closed, opened, *_ in PANELS:
        for col in (closed, opened):
            v = _values(rows, col)
            out[col] = None if v.size == 0 else {
                "n": int(v.size), "mean": float(v.mean()), "median": float(np.median(v)),
                "p5": float(np.percentile(v, 5)), "p95": float(np.percentile(v, 95)),
                "min": float(v.min()), "max": float(v.max())}
    return out


def plot_monte_carlo(rows: list[dict], path: str | Path, title: str = "", safety_distance_m: float | None = None):
    """Histograms of :data:`PANELS`, closed against open loop; returns the path written (None without data)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from waterborne.report import save_figure

    if not any(_values(rows, c).size for c, *_ in PANELS):
        return None
    fig, axs = plt.subplots(1, len(PANELS), figsize=(13.5, 3.6))
    for ax, (closed, opened, name, unit, scale) in zip(axs, PANELS):
        c, o = _values(rows, closed) * scale, _values(rows, opened) * scale
        both = np.concatenate([c, o])
        if both.size == 0:
            ax.set_visible(False)
            continue
        lo, hi = float(both.min()), float(both.max())
        distinct = np.unique(both)
        loops = ((c, "closed loop", "tab:blue", -1), (o, "open loop", "tab:orange", 1))
        if distinct.size <= 12:  # few distinct values (late TEU come in whole requests): paired bars per value
            step = float(np.min(np.diff(distinct))) if distinct.size > 1 else 1.0
            for v, label, colour, side in loops:
                if v.size:
                    counts = [int(np.sum(np.isclose(v, x))) for x in distinct]
                    ax.bar(distinct + side * 0.2 * step, counts, width=0.4 * step, color=colour, alpha=0.8,
                           label=f"{label}: median {np.median(v):.3g}, p95 {np.percentile(v, 95):.3g} {unit}")
            ax.set_xticks(distinct)
            ax.set_xticklabels([f"{x:.3g}" for x in distinct], rotation=0)
        else:
            edges = np.linspace(lo, hi if hi > lo else lo + 1.0, 21)
            for v, label, colour, _ in loops:
                if v.size:
                    ax.hist(v, bins=edges, alpha=0.55, color=colour, edgecolor=colour,
                            label=f"{label}: median {np.median(v):.3g}, p95 {np.percentile(v, 95):.3g} {unit}")
        if safety_distance_m is not None and closed == "min_pairwise_distance_m":
            ax.axvline(safety_distance_m, color="k", ls="--", lw=1, label=f"safety distance {safety_distance_m:g} m")
        ax.set_title(name, fontsize=10)
        ax.set_xlabel(unit, fontsize=9)
        ax.set_ylabel("seeds", fontsize=9)
        ax.grid(alpha=0.3)
        ax.tick_params(labelsize=8)
        ax.legend(fontsize=7)
    n = sum(1 for r in rows if not r.get("error"))
    fig.suptitle(f"{title or 'Monte Carlo'} ({n} seeds ran)", fontsize=11)
    fig.tight_layout()
    return save_figure(fig, path)

"""The fleet-sizing figure: what each fleet size delivers, over the seeds of a port day (thesis 8.2.2).

Four panels against the number of vessels: non-performance (with the target and the upper
confidence bound of its mean), delivered TEU per hour, propulsion energy per TEU and vessel
utilisation. Each shows every seed as a dot, the mean over seeds as a line and its standard
deviation as error bars; the recommended fleet (the smallest that meets the target) is a
vertical line.
"""

from __future__ import annotations

from pathlib import Path

#: (figure, panel title, display scale, unit)
PANELS = (
    ("non_performance_rate", "non-performance (late TEU / TEU)", 100.0, "%"),
    ("teu_per_hour", "delivered TEU per hour", 1.0, "TEU/h"),
    ("energy_per_teu_MJ", "propulsion energy per TEU", 1.0, "MJ/TEU"),
    ("utilisation", "vessel utilisation (under way + service)", 100.0, "%"),
)


def plot_fleet_size(summary: list[dict], path: str | Path, target: float, recommended: int | None, title: str = "",
                    rows: list[dict] | None = None):
    """Draw :data:`PANELS` from :func:`waterborne.jobs.fleet_size.summarise` (and each seed's ``rows``); returns the path."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from waterborne.report import save_figure

    if not summary:
        return None
    fig, axs = plt.subplots(1, len(PANELS), figsize=(15, 3.7))
    sizes = [e["vessels"] for e in summary]
    for ax, (key, name, scale, unit) in zip(axs, PANELS):
        for r in rows or []:
            v = r.get(key)
            if not r.get("error") and isinstance(v, (int, float)):
                ax.plot(r["fleet_vessels"], v * scale, "o", color="0.6", ms=3.5, alpha=0.8, zorder=1)
        pts = [(e["vessels"], e[f"{key}_mean"] * scale, (e[f"{key}_std"] or 0.0) * scale)
               for e in summary if e[f"{key}_mean"] is not None]
        if pts:
            ax.errorbar([p[0] for p in pts], [p[1] for p in pts], yerr=[p[2] for p in pts], color="tab:blue",
                        marker="s", ms=5, lw=1.5, capsize=3, label="mean ± std over seeds", zorder=3)
        if key == "non_performance_rate":
            ax.axhline(100 * target, color="tab:red", ls="--", lw=1, label=f"target {100 * target:g} %")
            # a bound on a mean rate above 100 % says only "no confidence": drawn at 100 %
            ub = [(e["vessels"], min(100.0, 100 * e["npr_upper_bound"])) for e in summary
                  if e["npr_upper_bound"] is not None]
            if ub:
                ax.plot([u[0] for u in ub], [u[1] for u in ub], "v", color="tab:red", ms=6,
                        label="upper bound of the mean (at most 100 %)", zorder=4)
        if recommended is not None:
            ax.axvline(recommended, color="tab:green", lw=1.2, alpha=0.8,
                       label=f"smallest fleet meeting the target: {recommended}")
        ax.set_xticks(sizes)
        ax.set_xlabel("vessels", fontsize=9)
        ax.set_ylabel(unit, fontsize=9)
        ax.set_title(name, fontsize=10)
        ax.grid(alpha=0.3)
        ax.tick_params(labelsize=8)
        if key == "non_performance_rate":
            ax.legend(fontsize=7)
    fig.suptitle(f"fleet sizing: {title}" if title else "fleet sizing", fontsize=11)
    fig.tight_layout()
    return save_figure(fig, path)

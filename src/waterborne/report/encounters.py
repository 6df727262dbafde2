"""Traffic in the figures, the encounter figure and the traffic section of report.html (issue 15).

* :func:`draw_traffic`: every traffic vessel's track (grey, dotted) with hull outlines at the
  times the AGVs' outlines are drawn, so that positions at one time can be compared;
* :func:`plot_encounters`: per encounter, the distance between own-ship and the traffic
  vessel over time, with the ship domain, the collision distance, the first risk of
  collision, own-ship's first action and the give-way-failed time of rule 17;
* :func:`write_traffic_report`: ``report.html`` of a simulate run with traffic: the encounter
  table (class, CPA, least distance, verdict and reason) and the figures.
"""

from __future__ import annotations

import html
import json
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.patches import Circle, Polygon  # noqa: E402

from waterborne.io import atomic_write_text  # noqa: E402
from waterborne.report import save_figure  # noqa: E402


def _hull(x, y, psi, length, beam):
    L, B = length / 2.0, beam / 2.0
    pts = np.array([[L, 0.0], [0.6 * L, B], [-L, B], [-L, -B], [0.6 * L, -B]])
    c, s = np.cos(psi), np.sin(psi)
    return pts @ np.array([[c, s], [-s, c]]) + np.array([x, y])


def draw_traffic(ax, result, times_s=None) -> None:
    """Traffic tracks (grey dotted), their ids, and hull outlines at ``times_s`` (default: 12 over the run)."""
    ids = result.traffic_ids() if hasattr(result, "traffic_ids") else []
    if not ids:
        return
    size = {tv.id: tv for tv in result.scenario.traffic.vessels}
    for n, tid in enumerate(ids):
        rows = result.vessel(tid)
        t = rows["t_s"]
        ax.plot(rows["x_m"], rows["y_m"], ":", color="0.35", lw=1.2, label="traffic" if n == 0 else None)
        ax.annotate(tid, (rows["x_m"][0], rows["y_m"][0]), fontsize=7, color="0.25")
        marks = times_s if times_s is not None else np.linspace(t[0], t[-1], 12)
        for tm in marks:
            k = int(np.argmin(np.abs(t - tm)))
            if abs(t[k] - tm) <= result.sampling_time_s:
                tv = size[tid]
                ax.add_patch(Polygon(_hull(rows["x_m"][k], rows["y_m"][k], rows["psi_rad"][k], tv.length_m, tv.beam_m),
                                     closed=True, fc="0.75", ec="0.2", lw=0.4, alpha=0.8))


def plot_encounters(result, records, path) -> Path | None:
    """Distance own-ship–traffic over time per encounter (module docstring); None without encounters."""
    if not records:
        return None
    fig, axes = plt.subplots(len(records), 1, figsize=(8, 2.4 * len(records)), squeeze=False)
    ts = result.sampling_time_s
    for ax, r in zip(axes[:, 0], records):
        A, T = result.vessel(r.own), result.vessel(r.traffic)
        ka = {int(round(t / ts)): i for i, t in enumerate(A["t_s"])}
        kt = {int(round(t / ts)): i for i, t in enumerate(T["t_s"])}
        ks = sorted(set(ka) & set(kt))
        t = np.array([k * ts for k in ks])
        d = np.array([np.hypot(A["x_m"][ka[k]] - T["x_m"][kt[k]], A["y_m"][ka[k]] - T["y_m"][kt[k]]) for k in ks])
        ax.plot(t, d, "-", color="C0", lw=1.3)
        ax.axhline(r.domain_m, color="C2", ls="--", lw=0.9, label=f"domain {r.domain_m:.0f} m")
        ax.axhline(r.collision_m, color="C3", ls=":", lw=0.9, label=f"collision {r.collision_m:.0f} m")
        ax.axvline(r.t_start_s, color="0.5", lw=0.8, label="risk of collision")
        if r.t_action_s is not None:
            ax.axvline(r.t_action_s, color="C1", lw=0.9, label=f"own-ship acts ({r.action_side})")
        if r.t_give_way_failed_s is not None and r.role == "stand-on":
            ax.axvline(r.t_give_way_failed_s, color="C4", ls="-.", lw=0.9, label="give-way failed (rule 17)")
        ax.plot([r.t_least_s], [r.least_distance_m], "v", color="k", ms=5)
        ax.set_ylim(0, min(float(np.nanmax(d)) if len(d) else 1.0, 4 * r.domain_m))
        verdict = "compliant" if r.compliant else "NOT compliant"
        ax.set_title(f"{r.own} vs {r.traffic}: {r.cls} ({r.role}) — {verdict}", fontsize=9)
        ax.set_ylabel("distance [m]")
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=7, loc="upper right")
    axes[-1, 0].set_xlabel("t [s]")
    fig.tight_layout()
    return save_figure(fig, path, dpi=110)


def plot_traffic_map(result, records, path) -> Path:
    """The AGVs' and traffic tracks with the ship domain drawn about each traffic vessel at each encounter's least distance."""
    from waterborne.report.trajectory import plot_trajectories

    fig_path = plot_trajectories(result, path)
    if not records:
        return fig_path
    # re-open as a fresh figure with the domain circles (plot_trajectories saves and closes its own)
    fig, ax = plt.subplots(figsize=(8, 7))
    for i, vid in enumerate(result.arrival_time_s):
        rows = result.vessel(vid)
        ax.plot(rows["x_m"], rows["y_m"], "-", color=f"C{i % 10}", lw=1.5, label=f"vessel {vid}")
    draw_traffic(ax, result)
    for r in records:
        A, T = result.vessel(r.own), result.vessel(r.traffic)
        ia = int(np.argmin(np.abs(A["t_s"] - r.t_least_s)))
        it = int(np.argmin(np.abs(T["t_s"] - r.t_least_s)))
        ax.add_patch(Circle((T["x_m"][it], T["y_m"][it]), r.domain_m, fill=False, ec="C2", ls="--", lw=0.8))
        ax.plot([A["x_m"][ia], T["x_m"][it]], [A["y_m"][ia], T["y_m"][it]], "-", color="C3", lw=0.8)
        ax.annotate(f"{r.cls}: {r.least_distance_m:.0f} m", (T["x_m"][it], T["y_m"][it]), fontsize=7, color="C3")
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_xlabel("x (east) [m]")
    ax.set_ylabel("y (north) [m]")
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=8, loc="best")
    ax.set_title(f"{result.scenario.name}: encounters at least distance (domain dashed)")
    return save_figure(fig, path, dpi=120)


def _img(p: Path) -> str:
    import base64

    return f"<img src='data:image/png;base64,{base64.b64encode(Path(p).read_bytes()).decode()}'>"


def write_traffic_report(out_dir, result, records, metrics: dict, figures: list[tuple[str, Path]]) -> Path:
    """``report.html`` of a simulate run with traffic: encounter table, figures, metrics (self-contained)."""
    out_dir = Path(out_dir)
    css = ("body{font-family:system-ui,sans-serif;max-width:1100px;margin:2em auto;color:#222}"
           "table{border-collapse:collapse;margin:1em 0;font-size:0.85em}td,th{border:1px solid #bbb;padding:3px 6px}"
           "th{background:#eee}img{max-width:100%;border:1px solid #ddd;margin:0.5em 0}.bad{background:#fdd}.ok{background:#dfd}"
           "pre{background:#f6f6f6;padding:1em;overflow:auto;font-size:0.8em;max-height:30em}")
    title = f"{result.scenario.name}: {result.controller} among traffic"
    keys = ["own", "traffic", "class", "role", "range_start_m", "dcpa_start_m", "tcpa_start_s", "least_distance_m",
            "domain_m", "acted", "t_action_s", "action_side", "compliant", "reason"]

    def fmt(v):
        if isinstance(v, float):
            return f"{v:.1f}"
        return html.escape("" if v is None else str(v))

    rows = "".join(
        f"<tr class='{'ok' if r.compliant else 'bad'}'>" + "".join(f"<td>{fmt(r.row()[k])}</td>" for k in keys) + "</tr>"
        for r in records)
    enc = metrics.get("encounters", {})
    parts = [f"<!doctype html><html><head><meta charset='utf-8'><title>{html.escape(title)}</title><style>{css}</style></head><body>",
             f"<h1>{html.escape(title)}</h1>",
             f"<p>{enc.get('compliant', 0)} of {enc.get('total', 0)} encounters compliant; traffic collisions: "
             f"{metrics.get('traffic_collisions', 0)}; least distance to traffic: {fmt(metrics.get('min_traffic_distance_m'))} m. "
             "Verdicts in the spirit of Woerner et al. (2019), rules in docs/traffic.md.</p>",
             "<h2>Encounters</h2><table><tr>" + "".join(f"<th>{k}</th>" for k in keys) + f"</tr>{rows}</table>"]
    for name, p in figures:
        if p is not None and Path(p).exists():
            parts.append(f"<h2>{html.escape(name)}</h2>{_img(Path(p))}")
    parts.append("<h2>metrics.json</h2><pre>" + html.escape(json.dumps(metrics, indent=1, default=str)) + "</pre></body></html>")
    return atomic_write_text(out_dir / "report.html", "\n".join(parts))

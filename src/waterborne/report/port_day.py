"""The port-day figure of an ITT run (issue 14): how each loop coped with a day of demand.

Four panels, one colour per loop (closed loop, rule-based dispatcher, open loop), drawn from the
loops' metrics objects alone (:func:`~waterborne.sim.itt.itt_metrics`, the same numbers as
metrics.json):

1. **TEU delivered over the day**: each loop's cumulative delivered TEU against simulated time, with
   the demand beside it (cumulative TEU announced, and cumulative TEU due: a loop on time for every
   request runs on or above the "due" curve).
2. **Lateness**: the share of requests delivered no later than x minutes after their due time
   (an empirical distribution; the value at 0 is the share on time). Undelivered requests never
   reach the curve, so a loop that left some stops below 1.
3. **Fleet time**: the fleet's vessel-steps split into sailing / serving / waiting / idle
   (``port_day.utilisation``).
4. **Berths**: each berth's share of the run with a vessel berthed (``port_day.berth_utilisation``),
   and over each bar how many services started after a wait at the berth's holding point
   (``berth_waiting.held``: the queue there).
"""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from waterborne.report import loop_title, save_figure  # noqa: E402

#: each loop's colour in the figure (closed first: the loop the figure is about)
LOOP_COLOURS = {"closed": "#1f77b4", "baseline": "#d62728", "open": "#7f7f7f"}
#: the fleet-time shares and their colours (panel 3)
SHARES = (("sailing", "#4c72b0"), ("serving", "#55a868"), ("waiting", "#dd8452"), ("idle", "0.8"))


def _cumulative(times: list[float], teu: list[float], t0: float) -> tuple[np.ndarray, np.ndarray]:
    """A step curve of cumulative TEU at the given times (hours after t0), starting at 0."""
    order = np.argsort(times)
    t = (np.asarray(times, float)[order] - t0) / 3600.0
    c = np.cumsum(np.asarray(teu, float)[order])
    return np.concatenate(([0.0], t)), np.concatenate(([0.0], c))


def plot_port_day(loops: dict[str, dict], path, start_s: float = 0.0) -> Path:
    """The four panels of the module docstring for ``loops`` ({"closed" | "baseline" | "open":
    its metrics object}); ``start_s`` the scenario's start (time axis in hours after it)."""
    modes = [m for m in ("closed", "baseline", "open") if m in loops]
    fig, axes = plt.subplots(2, 2, figsize=(13, 8.5))
    ax_teu, ax_late, ax_use, ax_berth = axes.ravel()

    reqs = loops[modes[0]]["requests"]
    for key, style, label in (("announced_s", "--", "demand: TEU announced"), ("due_s", ":", "demand: TEU due")):
        t, c = _cumulative([r[key] for r in reqs], [r["volume_teu"] for r in reqs], start_s)
        ax_teu.step(t, c, where="post", color="k", ls=style, lw=1.0, label=label)
    for m in modes:
        done = [r for r in loops[m]["requests"] if r["delivered"]]
        t, c = _cumulative([r["actual_end_s"] for r in done], [r["volume_teu"] for r in done], start_s)
        pd = loops[m]["port_day"]
        ax_teu.step(t, c, where="post", color=LOOP_COLOURS[m], lw=1.6,
                    label=f"{loop_title(m)}: {pd['teu_delivered']:.0f} TEU, {pd['teu_per_hour']:.1f} TEU/h")
    ax_teu.set_xlabel("time [h]")
    ax_teu.set_ylabel("cumulative TEU")
    ax_teu.set_title("TEU delivered over the day")
    ax_teu.legend(fontsize=8, loc="upper left")
    ax_teu.grid(alpha=0.3)

    n_req = len(reqs)
    xmax = 1.0
    for m in modes:
        done = [r["delay_s"] / 60.0 for r in loops[m]["requests"] if r["delivered"]]
        late = np.sort([d for d in done if d > 1e-6 / 60.0])
        xmax = max(xmax, float(late[-1]) if len(late) else 0.0)
        on_time = (len(done) - len(late)) / max(n_req, 1)
        np_rate = 100.0 * loops[m]["non_performance_rate"]
        ax_late.step(np.concatenate(([0.0], late)), on_time + np.arange(len(late) + 1) / max(n_req, 1),
                     where="post", color=LOOP_COLOURS[m], lw=1.6,
                     label=f"{loop_title(m)}: {100 * on_time:.0f} % of requests on time, non-performance {np_rate:.1f} % of TEU")
    ax_late.set_xlim(-0.02 * xmax, 1.05 * xmax)
    ax_late.set_ylim(0.0, 1.02)
    ax_late.set_xlabel("delivered at most x min after the due time")
    ax_late.set_ylabel("share of requests")
    ax_late.set_title("Lateness")
    ax_late.legend(fontsize=8, loc="lower right")
    ax_late.grid(alpha=0.3)

    y = np.arange(len(modes))
    left = np.zeros(len(modes))
    for share, colour in SHARES:
        w = np.array([100.0 * loops[m]["port_day"]["utilisation"][share] for m in modes])
        ax_use.barh(y, w, left=left, color=colour, label=share, height=0.6)
        for k, (x0, wk) in enumerate(zip(left, w)):
            if wk >= 6.0:
                ax_use.text(x0 + wk / 2, y[k], f"{wk:.0f} %", ha="center", va="center", fontsize=8)
        left += w
    ax_use.set_yticks(y, [loop_title(m) for m in modes])
    ax_use.invert_yaxis()
    ax_use.set_xlim(0, 100)
    ax_use.set_xlabel("share of vessel time [%]")
    ax_use.set_title("Fleet time: sailing / serving / waiting (holding, at a berth) / idle")
    ax_use.legend(fontsize=8, ncol=4, loc="upper center", bbox_to_anchor=(0.5, -0.14))

    berths = list(loops[modes[0]]["port_day"]["berth_utilisation"])
    x = np.arange(len(berths))
    width = 0.8 / len(modes)
    top = 0.0
    for k, m in enumerate(modes):
        use = [100.0 * loops[m]["port_day"]["berth_utilisation"][b] for b in berths]
        held = [loops[m].get("berth_waiting", {}).get(b, {}).get("held", 0) for b in berths]
        xs = x - 0.4 + width * (k + 0.5)
        ax_berth.bar(xs, use, width=width, color=LOOP_COLOURS[m], label=loop_title(m))
        top = max(top, max(use, default=0.0))
        for xk, uk, hk in zip(xs, use, held):
            if hk:
                ax_berth.text(xk, uk + 0.5, str(hk), ha="center", va="bottom", fontsize=7)
    ax_berth.set_xticks(x, berths, rotation=45 if len(berths) > 8 else 0, ha="right" if len(berths) > 8 else "center")
    ax_berth.set_ylim(0.0, 1.3 * top + 1.0)  # room for the legend above the bars
    ax_berth.set_ylabel("share of the run with a vessel berthed [%]")
    ax_berth.set_title("Berths (number over a bar: services after a wait at a holding point)")
    ax_berth.legend(fontsize=8)
    ax_berth.grid(alpha=0.3, axis="y")
    fig.tight_layout()
    return save_figure(fig, path)

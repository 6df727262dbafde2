"""Figures of a schedule, after ch. 7.5: vessel timeline (Figure 7.4), berth occupation
(Figure 7.12), containers on board (Figure 7.6) and request windows (Figure 7.10).

Each function draws one PNG with matplotlib's Agg backend and returns the path.
"""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from matplotlib.patches import Patch  # noqa: E402

from waterborne.report.berths import plot_occupation, schedule_stays  # noqa: E402
from waterborne.report.fleet_gantt import FEW_REQUESTS, FEW_VESSELS, plot_load_rows, plot_vessel_rows  # noqa: E402
from waterborne.report.scale import DETAIL_MAX_REQUESTS, ROW_IN, height_for, label_size, legend_outside  # noqa: E402
from waterborne.schedule.instance import PICKUP, START, ITTInstance  # noqa: E402
from waterborne.schedule.result import Schedule  # noqa: E402

_MARKERS = ["o", "h", "s", "^", "D", "v", "P", "X", "*", "<", ">"]


def _colour(k: int):
    return plt.get_cmap("tab10")(k % 10)


def _save(fig, path: Path) -> Path:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.stem}.tmp.png")
    fig.savefig(tmp, dpi=130, bbox_inches="tight")
    plt.close(fig)
    tmp.replace(path)
    return path


def _cargo_after(inst: ITTInstance, visits) -> list[list[str]]:
    """Request ids (one per TEU, rounded up) on board after each visit's service."""
    on: dict[int, float] = {}
    out = []
    for v in visits:
        r = inst.node_request(v.node)
        if r is not None:
            if inst.node_kind(v.node) == PICKUP:
                on[r] = inst.volume_teu[r]
            else:
                on.pop(r, None)
        labels = []
        for rr in sorted(on):
            labels += [inst.request_ids[rr]] * int(np.ceil(on[rr] - 1e-9))
        out.append(labels)
    return out


def plot_vessel_timeline(inst: ITTInstance, schedule: Schedule, path: str | Path) -> Path:
    """Figure 7.4: berth visited against time per vessel, cargo on board when departing; beyond
    6 vessels or 12 requests one row per vessel instead (:func:`waterborne.report.fleet_gantt.plot_vessel_rows`)."""
    if inst.n_requests > FEW_REQUESTS or schedule.vessels_used > FEW_VESSELS:
        return plot_vessel_rows(inst, schedule, path, f"Vessel schedules ({inst.name}): one row per vessel")
    return _thesis_timeline(inst, schedule, path)


def _thesis_timeline(inst: ITTInstance, schedule: Schedule, path: str | Path) -> Path:
    """Figure 7.4 as the thesis draws it: every vessel's berth against time in one axes."""
    fig, ax = plt.subplots(figsize=(11, 5.5))
    L = inst.node_berth
    nb = len(inst.berths)
    box_h = 0.13
    for k, vs in enumerate(schedule.vessels):
        if not vs.used:
            continue
        col = _colour(k)
        xs, ys = [], []
        for v in vs.visits:
            y = L[v.node] + 1
            t_in = v.departure_s if inst.node_kind(v.node) == START else v.arrival_s
            xs += [t_in, v.departure_s]
            ys += [y, y]
        ax.plot(xs, ys, "-", color=col, lw=1.6, label=inst.vessel_ids[vs.vessel])
        arr = [(v.arrival_s, L[v.node] + 1) for v in vs.visits[1:]]
        ax.plot([a for a, _ in arr], [b for _, b in arr], _MARKERS[k % len(_MARKERS)], color=col, ms=7, mfc="white")
        cargo = _cargo_after(inst, vs.visits)
        for v, labels, nxt in zip(vs.visits, cargo, list(vs.visits[1:]) + [None]):
            if not labels or nxt is None or L[nxt.node] == L[v.node]:
                continue
            span = max(v.departure_s for vv in schedule.vessels for v in vv.visits) or 1.0
            wbox = span / 70.0
            y0 = L[v.node] + 1 + 0.08
            for m, lab in enumerate(labels):
                x0 = v.departure_s + 0.3 * wbox + m * 1.1 * wbox
                ax.add_patch(plt.Rectangle((x0, y0), wbox, box_h, fc=col, ec="black", lw=0.5, alpha=0.9))
                ax.text(x0 + wbox / 2, y0 + box_h / 2, lab, ha="center", va="center", fontsize=7, color="white",
                        fontweight="bold")
    ax.set_yticks(range(1, nb + 1))
    ax.set_yticklabels([f"Berth {b}" for b in inst.berths])
    ax.set_ylim(0.5, nb + 0.8)
    ax.set_xlabel("time (s)")
    ax.set_title(f"Vessel schedules ({inst.name}); boxes: TEU on board on departure, request id")
    ax.grid(True, alpha=0.3)
    ax.legend(loc="lower right")
    return _save(fig, path)


def plot_berth_gantt(inst: ITTInstance, schedule: Schedule, path: str | Path) -> Path:
    """Figure 7.12: berth occupation over time, one bar per stay (service solid, the wait from arrival
    hatched), one colour per vessel, departures from the start berths as ticks; a per-berth summary
    for large schedules (:func:`waterborne.report.berths.plot_occupation`)."""
    stays, starts = schedule_stays(inst, schedule)
    return plot_occupation(list(inst.berths), list(inst.vessel_ids), stays, path,
                           f"Berth occupation ({inst.name}), interval T = {inst.berth_interval_s:.0f} s between vessels",
                           starts=starts, n_requests=inst.n_requests)


def load_profile(inst: ITTInstance, vs) -> tuple[np.ndarray, np.ndarray]:
    """(times, TEU on board) step profile: the load changes at the end of each service."""
    t = [vs.visits[0].departure_s]
    y = [0.0]
    load = 0.0
    for v in vs.visits[1:]:
        load += float(inst.node_load[v.node])
        t.append(v.departure_s)
        y.append(load)
    return np.asarray(t), np.asarray(y)


def plot_cargo_on_board(inst: ITTInstance, schedule: Schedule, path: str | Path) -> Path:
    """Figure 7.6: containers on board of each vessel over time, with the capacity Q; beyond 6 vessels
    one colour-coded row per vessel (:func:`waterborne.report.fleet_gantt.plot_load_rows`)."""
    tmax = max([vs.visits[-1].departure_s for vs in schedule.vessels] + [1.0])
    if schedule.vessels_used > FEW_VESSELS:
        profiles = {inst.vessel_ids[vs.vessel]: load_profile(inst, vs) for vs in schedule.vessels if vs.used}
        return plot_load_rows(list(inst.vessel_ids), profiles, inst.capacity_teu, tmax, path,
                              f"Containers on board ({inst.name}), one row per used vessel")
    fig, ax = plt.subplots(figsize=(10, 4))
    for k, vs in enumerate(schedule.vessels):
        if not vs.used:
            continue
        t, y = load_profile(inst, vs)
        t = np.append(t, tmax)
        y = np.append(y, y[-1])
        ax.step(t, y + 0.04 * k, where="post", color=_colour(k), lw=1.8, label=inst.vessel_ids[vs.vessel])
    ax.axhline(inst.capacity_teu, color="red", ls="--", lw=1, label=f"capacity Q = {inst.capacity_teu:g} TEU")
    ax.set_ylim(-0.3, inst.capacity_teu + 1)
    ax.set_xlabel("time (s)")
    ax.set_ylabel("TEU on board")
    ax.set_title("Containers on board")
    ax.grid(True, alpha=0.3)
    ax.legend(loc="upper left")
    return _save(fig, path)


def plot_request_windows(inst: ITTInstance, schedule: Schedule, path: str | Path) -> Path:
    """Figure 7.10: each request's window [release, due] and its scheduled pickup-to-delivery span,
    sorted by release; request ids on the axis up to 60 requests, beyond that thin rows without labels
    (the height grows with the requests up to a cap)."""
    n = inst.n_requests
    detail = n <= DETAIL_MAX_REQUESTS
    fig, ax = plt.subplots(figsize=(10, height_for(n, row_in=ROW_IN if detail else 12.0 / max(n, 1))))
    span = {}
    for vs in schedule.vessels:
        for v in vs.visits[1:]:
            span.setdefault(inst.node_request(v.node), {})[inst.node_kind(v.node)] = v
    late = False
    for y, r in enumerate(np.argsort(inst.release_s, kind="stable")):
        ax.barh(y, inst.due_s[r] - inst.release_s[r], left=inst.release_s[r], height=0.85, color="#f2b8b5", lw=0)
        sp = span.get(int(r), {})
        if "pickup" in sp and "delivery" in sp:
            a, b = sp["pickup"].arrival_s, sp["delivery"].departure_s
            over = b > inst.due_s[r] + 1e-6
            late |= over
            ax.barh(y, b - a, left=a, height=0.4, color="#c0392b" if over else "#e6b800", lw=0)
    if detail:
        ax.set_yticks(range(n), [inst.request_ids[r] for r in np.argsort(inst.release_s, kind="stable")],
                      fontsize=label_size(n))
        ax.set_ylabel("request (by release)")
    else:
        ax.set_yticks([])
        ax.set_ylabel(f"{n} requests, by release time")
    ax.set_ylim(n - 0.5, -0.5)
    ax.set_xlabel("time (s)")
    ax.set_title("Request windows and scheduled service")
    ax.grid(True, axis="x", alpha=0.3)
    handles = [Patch(color="#f2b8b5", label="window [release, due]"), Patch(color="#e6b800", label="scheduled, on time")]
    if late:
        handles.append(Patch(color="#c0392b", label="scheduled, ends after due"))
    legend_outside(ax, handles, [h.get_label() for h in handles])
    return _save(fig, path)

"""Figures of ch. 5.5 for a fleet-MPC run (Figures 5.3–5.7).

* ``fleet_trajectories.png`` — tracks on their routes, positions at common instants marked
  with one marker shape per instant (Fig. 5.3);
* ``fleet_distances.png`` — distance of every pair that comes within the communication
  range, against D_s (Fig. 5.4);
* ``fleet_subgraphs.png`` — which vessels share a subgraph at every step (Fig. 5.5);
* ``fleet_iterations.png`` — iterations and computation time per step (Fig. 5.6), the
  thesis's timing (Σ over iterations of the slowest vessel's solve + coordinator) and
  the wall time here;
* :func:`plot_convergence` — primal/dual residuals and the cost gap to the centralized
  optimum over the iterations of one step (Fig. 5.7), used by ``bench/bench_admm.py``.
"""

from __future__ import annotations

from itertools import combinations
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from waterborne.report import save_figure  # noqa: E402

MARKERS = ("o", "s", "^", "D", "v", "P", "*", "X")


def _tracks(result) -> dict[str, dict[str, np.ndarray]]:
    return {vid: result.vessel(vid) for vid in result.arrival_time_s}


def plot_fleet_trajectories(result, path: str | Path, instants_s: list[float] | None = None) -> Path:
    """Fig. 5.3: tracks, routes (dashed) and positions at common instants (one marker each)."""
    scn = result.scenario
    tr = _tracks(result)
    t_end = max((d["t_s"][-1] for d in tr.values() if len(d["t_s"])), default=0.0)
    if instants_s is None:
        instants_s = list(np.linspace(0.2 * t_end, 0.8 * t_end, 4).round(-1))
    fig, ax = plt.subplots(figsize=(8, 7))
    colors = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    for i, (vid, d) in enumerate(tr.items()):
        col = colors[i % len(colors)]
        task = next((t for t in scn.tasks if t.vessel == vid), None)
        if task is not None:
            w = task.route.waypoints
            ax.plot(w[:, 0], w[:, 1], "--", color=col, lw=0.8, alpha=0.6)
        ax.plot(d["x_m"], d["y_m"], "-", color=col, lw=1.5, label=f"{vid}")
        for j, tm in enumerate(instants_s):
            k = int(np.argmin(np.abs(d["t_s"] - tm)))
            if abs(d["t_s"][k] - tm) <= result.sampling_time_s:
                ax.plot(d["x_m"][k], d["y_m"][k], MARKERS[j % len(MARKERS)], color=col, mec="k", ms=8)
    for j, tm in enumerate(instants_s):
        ax.plot([], [], MARKERS[j % len(MARKERS)], color="w", mec="k", label=f"t = {tm:.0f} s")
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_xlabel("x (east) [m]")
    ax.set_ylabel("y (north) [m]")
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=8, loc="best")
    ax.set_title(f"{scn.name}: {result.controller}")
    return save_figure(fig, path, dpi=120)


def plot_fleet_distances(result, path: str | Path, max_pairs: int = 12) -> Path:
    """Fig. 5.4: distance of every pair that ever comes within D_c (else the closest pairs)."""
    scn = result.scenario
    tr = _tracks(result)
    Ds = scn.fleet.safety_distance_m
    rows = []
    for a, b in combinations(tr, 2):
        n = min(len(tr[a]["t_s"]), len(tr[b]["t_s"]))
        if n == 0:
            continue
        d = np.hypot(tr[a]["x_m"][:n] - tr[b]["x_m"][:n], tr[a]["y_m"][:n] - tr[b]["y_m"][:n])
        rows.append((float(d.min()), a, b, tr[a]["t_s"][:n], d))
    rows.sort()
    fig, ax = plt.subplots(figsize=(8, 4.5))
    for dmin, a, b, t, d in rows[:max_pairs]:
        ax.plot(t, d, lw=1.2, label=f"{a}–{b} (min {dmin:.1f} m)")
    ax.axhline(Ds, color="r", ls="--", lw=1.2, label=f"D_s = {Ds:.0f} m")
    top = 4 * Ds if rows else 1.0
    ax.set_ylim(0, top)
    ax.set_xlabel("t [s]")
    ax.set_ylabel("distance [m]")
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=7, ncol=2, loc="upper right")
    ax.set_title("pairwise distances (plant)")
    return save_figure(fig, path, dpi=120)


def plot_fleet_subgraphs(result, path: str | Path) -> Path:
    """Fig. 5.5: subgraph membership over time (colour = subgraph, grey = singleton / idle)."""
    tab = result.table()
    ids = list(result.arrival_time_s)
    t_all = np.unique(tab["t_s"].astype(float))
    fig, ax = plt.subplots(figsize=(9, 0.5 * len(ids) + 1.5))
    cmap = plt.get_cmap("tab10")
    if "subgraph" in tab:
        for row, vid in enumerate(ids):
            m = tab["vessel"] == vid
            t = tab["t_s"][m].astype(float)
            lab = tab["subgraph"][m].astype(float)
            size = tab["subgraph_size"][m].astype(float)
            coupled = size > 1
            ax.scatter(t[~coupled], np.full((~coupled).sum(), row), s=6, c="0.8", marker="s")
            ax.scatter(t[coupled], np.full(coupled.sum(), row), s=10, c=[cmap(int(v) % 10) for v in lab[coupled]], marker="s")
    ax.set_yticks(range(len(ids)), ids)
    ax.set_xlabel("t [s]")
    ax.set_xlim(t_all.min() if len(t_all) else 0, t_all.max() if len(t_all) else 1)
    ax.set_title("time-varying subgraphs (same colour = coupled in one subgraph; grey = singleton)")
    ax.grid(True, axis="x", alpha=0.3)
    return save_figure(fig, path, dpi=120)


def plot_fleet_iterations(result, path: str | Path) -> Path:
    """Fig. 5.6: per step the most iterations over subgraphs and the computation times."""
    tab = result.table()
    fig, (a1, a2) = plt.subplots(2, 1, figsize=(9, 6), sharex=True)
    if "admm_iterations" in tab:
        t = tab["t_s"].astype(float)
        steps = np.unique(t)
        it = np.array([np.nanmax(np.append(tab["admm_iterations"][t == s].astype(float), 0)) for s in steps])
        def per_step(col):
            if col not in tab:
                return np.zeros(len(steps))
            v = tab[col].astype(float)
            return np.array([np.nanmax(np.append(v[t == s], 0.0)) for s in steps])
        a1.bar(steps, it, width=result.sampling_time_s, color="C0")
        a2.plot(steps, per_step("admm_time_ms"), "-", lw=1.2, label="thesis timing: Σ_j (max_p local + coordinator)")
        a2.plot(steps, per_step("admm_wall_ms"), "-", lw=1.0, alpha=0.7, label="wall time here")
        a2.axhline(result.sampling_time_s * 1e3 / np.sqrt(70.0), color="r", ls=":", lw=1, label="T_s at model scale")
    a1.set_ylabel("iterations (max over subgraphs)")
    a2.set_ylabel("time per step [ms]")
    a2.set_yscale("symlog", linthresh=1.0)
    a2.set_xlabel("t [s]")
    a2.legend(fontsize=8)
    for a in (a1, a2):
        a.grid(True, alpha=0.3)
    a1.set_title(f"{result.controller}: iterations and computation time per step")
    return save_figure(fig, path, dpi=120)


def plot_fleet(result, out_dir: str | Path) -> list[Path]:
    """All run figures of ch. 5.5 into ``out_dir`` (the CLI calls this after a fleet run)."""
    out = Path(out_dir)
    return [
        plot_fleet_trajectories(result, out / "fleet_trajectories.png"),
        plot_fleet_distances(result, out / "fleet_distances.png"),
        plot_fleet_subgraphs(result, out / "fleet_subgraphs.png"),
        plot_fleet_iterations(result, out / "fleet_iterations.png"),
    ]


def plot_convergence(traces: dict[str, object], central_cost: float, path: str | Path, title: str = "") -> Path:
    """Fig. 5.7: primal residual, dual residual and cost gap to the centralized optimum.

    ``traces`` maps a label to an :class:`~waterborne.control.fleet.messages.ADMMTrace`.
    """
    fig, axes = plt.subplots(1, 3, figsize=(13, 3.8))
    for label, tr in traces.items():
        j = np.arange(1, len(tr.primal_residual) + 1)
        axes[0].semilogy(j, np.maximum(tr.primal_residual, 1e-6), label=label)
        axes[0].semilogy(j, tr.eps_pri, ":", lw=0.8, color=axes[0].lines[-1].get_color())
        axes[1].semilogy(j, np.maximum(tr.dual_residual, 1e-6), label=label)
        axes[1].semilogy(j, tr.eps_dual, ":", lw=0.8, color=axes[1].lines[-1].get_color())
        gap = (np.asarray(tr.cost) - central_cost) / abs(central_cost) * 100
        axes[2].plot(j, gap, label=label)
    axes[0].set_title("primal residual r^j [m] (dotted: ε_pri)")
    axes[1].set_title("dual residual s^j [m] (dotted: ε_dual)")
    axes[2].set_title("cost − centralized cost [%]")
    axes[2].axhline(0, color="k", lw=0.8)
    axes[2].axhspan(-1, 1, color="g", alpha=0.1)
    for a in axes:
        a.set_xlabel("iteration j")
        a.grid(True, alpha=0.3)
        a.legend(fontsize=7)
    if title:
        fig.suptitle(title)
    return save_figure(fig, path, dpi=120)

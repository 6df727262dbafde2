"""Figures of ch. 6.5 for an RDMPC run (``--controller rdmpc``), read from the results table.

* ``robust_trajectories.png`` — tracks with the one-step tube boxes around the nominal
  predictions and the horizon-end tubes, and a zoom on the conflict area (Fig. 6.4);
* ``robust_distances.png`` — pairwise plant distances against D_s and D_s plus the
  coupling buffer of the tightened constraint (Figs. 6.5, 6.6);
* ``robust_levels.png`` — the selected robustness level p and the bound ±z√Σ over time,
  with the realised disturbance b − b̄ of every step (Fig. 6.9);
* ``robust_speeds.png`` — surge and sway speeds against their limits and the limits
  tightened by the horizon-end tube (Fig. 6.10);
* ``robust_branchings.png`` — branchings and B&B nodes per step, solve time (ch. 6.5.4);
* :func:`plot_predicted_tubes` — one step's nominal speed and input plans over the horizon
  with their tubes (Figs. 6.12/6.13), from a controller's :class:`StepRecord` (benches).
"""

from __future__ import annotations

from itertools import combinations
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.patches import Rectangle  # noqa: E402

from waterborne.report import save_figure  # noqa: E402

COLORS = plt.rcParams["axes.prop_cycle"].by_key()["color"]


def _tracks(result) -> dict[str, dict[str, np.ndarray]]:
    return {vid: result.vessel(vid) for vid in result.arrival_time_s}


def _working(d: dict[str, np.ndarray]) -> np.ndarray:
    return np.isfinite(d.get("robust_p", np.full(len(d["t_s"]), np.nan)))


def plot_robust_trajectories(result, path: str | Path) -> Path:
    """Fig. 6.4: tracks, one-step tubes (boxes ±z√Σ‖Θ(1)‖₁ around x̄(1|k)), horizon-end tubes."""
    scn = result.scenario
    tr = _tracks(result)
    fig, axes = plt.subplots(1, 2, figsize=(13, 6))
    for ax, zoom in zip(axes, (False, True)):
        for i, (vid, d) in enumerate(tr.items()):
            col = COLORS[i % len(COLORS)]
            task = next((t for t in scn.tasks if t.vessel == vid), None)
            if task is not None:
                w = task.route.waypoints
                ax.plot(w[:, 0], w[:, 1], "--", color=col, lw=0.8, alpha=0.6)
            ax.plot(d["x_m"], d["y_m"], "-", color=col, lw=1.4, label=vid)
            if "tube_x1_m" not in d:
                continue
            ok = _working(d)
            for k in np.flatnonzero(ok):
                for cx, cy, hx, hy, alpha, fill in (
                    (d["nominal_xN_m"][k], d["nominal_yN_m"][k], d["tube_xN_m"][k], d["tube_yN_m"][k], 0.5, False),
                    (d["nominal_x1_m"][k], d["nominal_y1_m"][k], d["tube_x1_m"][k], d["tube_y1_m"][k], 0.6, True),
                ):
                    if np.isfinite(cx) and np.isfinite(hx):
                        ax.add_patch(Rectangle((cx - hx, cy - hy), 2 * hx, 2 * hy, fill=fill, fc=col, ec=col, alpha=alpha, lw=0.6))
        ax.set_aspect("equal", adjustable="datalim")
        ax.set_xlabel("x (east) [m]")
        ax.set_ylabel("y (north) [m]")
        ax.grid(True, alpha=0.3)
    # zoom: where the pairs come closest
    best = None
    for a, b in combinations(tr, 2):
        n = min(len(tr[a]["t_s"]), len(tr[b]["t_s"]))
        if n == 0:
            continue
        dd = np.hypot(tr[a]["x_m"][:n] - tr[b]["x_m"][:n], tr[a]["y_m"][:n] - tr[b]["y_m"][:n])
        k = int(np.argmin(dd))
        if best is None or dd[k] < best[0]:
            best = (dd[k], 0.5 * (tr[a]["x_m"][k] + tr[b]["x_m"][k]), 0.5 * (tr[a]["y_m"][k] + tr[b]["y_m"][k]))
    if best is not None:
        # both limits fixed: keep the aspect equal by the axes box, not by the data limits
        # (adjustable="datalim" would have to ignore the fixed y limits, with a warning)
        axes[1].set_aspect("equal", adjustable="box")
        axes[1].set_xlim(best[1] - 130, best[1] + 130)
        axes[1].set_ylim(best[2] - 130, best[2] + 130)
        axes[1].set_title("conflict area (zoom)")
    axes[0].set_title("tracks; tubes around the nominal plan: filled x̄(1|k), outlined x̄(Np|k)")
    axes[0].legend(fontsize=8)
    return save_figure(fig, path, dpi=120)


def plot_robust_distances(result, path: str | Path) -> Path:
    """Figs. 6.5/6.6: plant distances of each pair; D_s and D_s + the coupling buffer (b_p + b_q)z."""
    scn = result.scenario
    tr = _tracks(result)
    Ds = scn.fleet.safety_distance_m
    fig, ax = plt.subplots(figsize=(8, 4.5))
    for j, (a, b) in enumerate(combinations(tr, 2)):
        n = min(len(tr[a]["t_s"]), len(tr[b]["t_s"]))
        if n == 0:
            continue
        t = tr[a]["t_s"][:n]
        d = np.hypot(tr[a]["x_m"][:n] - tr[b]["x_m"][:n], tr[a]["y_m"][:n] - tr[b]["y_m"][:n])
        col = COLORS[j % len(COLORS)]
        ax.plot(t, d, color=col, lw=1.3, label=f"{a}–{b} (min {d.min():.1f} m)")
        if "coupling_buffer_m" in tr[a]:
            buf = np.fmin(tr[a]["coupling_buffer_m"][:n], tr[b]["coupling_buffer_m"][:n])
            ax.plot(t, Ds + np.nan_to_num(buf), ":", color=col, lw=1.0)
    ax.axhline(Ds, color="r", ls="--", lw=1.2, label=f"D_s = {Ds:.0f} m")
    ax.plot([], [], "k:", label="D_s + buffer (tightened, horizon max)")
    ax.set_ylim(0, 4 * Ds)
    ax.set_xlabel("t [s]")
    ax.set_ylabel("distance [m]")
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=7, loc="upper right")
    ax.set_title("pairwise distances (plant)")
    return save_figure(fig, path, dpi=120)


def plot_robust_levels(result, path: str | Path) -> Path:
    """Fig. 6.9: selected level p(k) per vessel; bound ±z√Σ and the realised b(k) − b̄."""
    scn = result.scenario
    env = scn.environment
    tr = _tracks(result)
    fig, (a1, a2) = plt.subplots(2, 1, figsize=(8, 6.5), sharex=True)
    for i, (vid, d) in enumerate(tr.items()):
        if "robust_p" not in d:
            continue
        col = COLORS[i % len(COLORS)]
        a1.step(d["t_s"], 100 * d["robust_p"], where="post", color=col, lw=1.2, label=vid)
        bound = d["robust_z"] * env.force_std_N
        a2.step(d["t_s"], bound, where="post", color=col, lw=1.0, label=f"{vid} ±z√Σ")
        a2.step(d["t_s"], -bound, where="post", color=col, lw=1.0)
    d0 = next(iter(tr.values()))
    db = d0["env_force_N"] - env.force_N
    a2.plot(d0["t_s"], db, "k.", ms=3, label="b(k) − b̄ (plant)")
    a1.axhline(95, color="r", ls="--", lw=1.0, label="95 %")
    a1.set_ylabel("robustness level p [%]")
    a1.set_ylim(max(0, np.nanmin([100 * np.nanmin(d.get("robust_p", [1])) for d in tr.values()]) - 5), 100.5)
    a1.grid(True, alpha=0.3)
    a1.legend(fontsize=8, loc="lower right")
    a2.set_ylabel("disturbance [N]")
    a2.set_xlabel("t [s]")
    a2.grid(True, alpha=0.3)
    a2.legend(fontsize=7, loc="upper right", ncol=2)
    return save_figure(fig, path, dpi=120)


def plot_robust_speeds(result, path: str | Path) -> Path:
    """Fig. 6.10: surge and sway speed of every vessel against (3.3), and the tightened limits at i = Np."""
    scn = result.scenario
    lim = scn.vessel_type.limits
    tr = _tracks(result)
    fig, axes = plt.subplots(2, 1, figsize=(8, 6), sharex=True)
    for ax, key, tube, j, name in ((axes[0], "u_mps", "tube_uN_mps", 0, "u"), (axes[1], "v_mps", "tube_vN_mps", 1, "v")):
        for i, (vid, d) in enumerate(tr.items()):
            col = COLORS[i % len(COLORS)]
            ax.plot(d["t_s"], d[key], color=col, lw=1.2, label=vid)
            if tube in d:
                ax.plot(d["t_s"], lim.nu_max[j] - d[tube], ":", color=col, lw=0.8)
                ax.plot(d["t_s"], lim.nu_min[j] + d[tube], ":", color=col, lw=0.8)
        ax.axhline(lim.nu_max[j], color="r", lw=1.0)
        ax.axhline(lim.nu_min[j], color="r", lw=1.0)
        ax.set_ylabel(f"{name} [m/s]")
        ax.grid(True, alpha=0.3)
    axes[0].legend(fontsize=8, loc="lower right")
    axes[0].set_title("speeds (solid), limits (red), limits tightened by the horizon-end tube (dotted)")
    axes[1].set_xlabel("t [s]")
    return save_figure(fig, path, dpi=120)


def plot_robust_branchings(result, path: str | Path) -> Path:
    """Ch. 6.5.4: SOS1 branchings and B&B nodes per step (one subgraph's value per vessel), solve time."""
    tr = _tracks(result)
    fig, (a1, a2) = plt.subplots(2, 1, figsize=(8, 5), sharex=True)
    for i, (vid, d) in enumerate(tr.items()):
        if "bnb_branchings" not in d:
            continue
        col = COLORS[i % len(COLORS)]
        a1.step(d["t_s"], d["bnb_branchings"] + 0.05 * i, where="post", color=col, lw=1.2, label=f"{vid} branchings")
        a1.plot(d["t_s"], d["bnb_nodes"], ".", color=col, ms=3)
        a2.plot(d["t_s"], d["bnb_ms"], ".", color=col, ms=3, label=vid)
    a1.plot([], [], "k.", label="B&B nodes")
    a1.set_ylabel("per step")
    a1.grid(True, alpha=0.3)
    a1.legend(fontsize=7, ncol=2)
    a2.set_ylabel("B&B time [ms]")
    a2.set_yscale("log")
    a2.set_xlabel("t [s]")
    a2.grid(True, alpha=0.3)
    return save_figure(fig, path, dpi=120)


def plot_robust(result, out_dir: str | Path) -> list[Path]:
    """All RDMPC figures into ``out_dir``."""
    out = Path(out_dir)
    return [
        plot_robust_trajectories(result, out / "robust_trajectories.png"),
        plot_robust_distances(result, out / "robust_distances.png"),
        plot_robust_levels(result, out / "robust_levels.png"),
        plot_robust_speeds(result, out / "robust_speeds.png"),
        plot_robust_branchings(result, out / "robust_branchings.png"),
    ]


def plot_predicted_tubes(record, limits, path: str | Path, time_step_s: float, vessel: str | None = None) -> Path:
    """Figs. 6.12/6.13: nominal u, v and τ over the horizon at one step, tubes (6.14)/(6.15), limits (3.3).

    ``record`` is a :class:`waterborne.control.robust.rdmpc.StepRecord` with ``plans``; ``limits``
    the vessel type's :class:`~waterborne.vessel.Limits`.
    """
    vid = vessel or next(iter(record.plans))
    pl = record.plans[vid]
    x, u, xw, uw = pl["x"], pl["u"], pl["x_width"], pl["u_width"]
    Np = u.shape[0]
    ti = record.t_s + time_step_s * np.arange(Np + 1)
    fig, axes = plt.subplots(2, 3, figsize=(13, 6.5))
    fig.subplots_adjust(wspace=0.35, hspace=0.25)
    for j, (name, unit) in enumerate((("u", "m/s"), ("v", "m/s"), ("r", "rad/s"))):
        ax = axes[0, j]
        c = x[:, 3 + j]
        ax.plot(ti, c, "o-", color="C0", lw=1.2, ms=3, label="nominal")
        ax.fill_between(ti, c - xw[:, 3 + j], c + xw[:, 3 + j], color="C0", alpha=0.25, label="tube (6.14)")
        ax.axhline(limits.nu_max[j], color="r", lw=1.0)
        ax.axhline(limits.nu_min[j], color="r", lw=1.0)
        ax.set_ylabel(f"{name} [{unit}]")
        ax.grid(True, alpha=0.3)
    for j, name in enumerate(("τ_u [kN]", "τ_v [kN]", "τ_r [MN·m]")):
        ax = axes[1, j]
        f = 1e-3 if j < 2 else 1e-6
        c = u[:, j] * f
        ax.step(ti[:-1], c, where="post", color="C1", lw=1.2, label="nominal")
        lo, hi = (u[:, j] - uw[:, j]) * f, (u[:, j] + uw[:, j]) * f
        ax.fill_between(ti[:-1], lo, hi, step="post", color="C1", alpha=0.25, label="tube (6.15)")
        ax.axhline(limits.tau_max[j] * f, color="r", lw=1.0)
        ax.axhline(limits.tau_min[j] * f, color="r", lw=1.0)
        ax.set_ylabel(name)
        ax.set_xlabel("predicted time [s]")
        ax.grid(True, alpha=0.3)
    axes[0, 0].legend(fontsize=7)
    axes[1, 0].legend(fontsize=7)
    fig.suptitle(f"{vid} at t = {record.t_s:.0f} s: predicted speeds and inputs with tubes (z = {record.z:.1f}, p = {100 * record.p:.1f} %)")
    return save_figure(fig, path, dpi=120)

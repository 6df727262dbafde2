"""Figures of a PPF-ATA run, matching the thesis's Figures 4.8–4.22.

``plot_ppf_ata(result, out_dir)`` writes, per vessel:

* ``ppf_ata_track.png``      trajectory on the route with obstacles, their d_s-enlarged
                              outlines and hull outlines, plus zooms at the waypoint switches
                              (Figures 4.8, 4.14)
* ``ppf_ata_errors.png``     cross-track and heading errors (4.9, 4.15)
* ``ppf_ata_along.png``      along-track errors s_j − s_l and s_l − s^r (4.11, 4.18)
* ``ppf_ata_nu.png``         u, v, r against their limits (4.12, 4.21), heading ψ (4.17)
* ``ppf_ata_tau.png``        τ_u, τ_v, τ_r against their limits (4.13, 4.22)
* ``ppf_ata_energy.png``     cumulative Σ ½ νᵀMν (4.20)
* ``ppf_ata_arrival.png``    arrival time planned by the higher level at every step (4.19)
"""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.patches import Polygon  # noqa: E402

from waterborne.report import save_figure  # noqa: E402
from waterborne.report.trajectory import hull_outline  # noqa: E402

#: Cybership II beam/length (0.296 m / 1.255 m), for the hull outlines.
BEAM_RATIO = 0.296 / 1.255


def _limits_of(scn):
    lim = scn.vessel_type.limits
    return lim.nu_min, lim.nu_max, lim.tau_min, lim.tau_max


def _track(ax, scn, rows, route, d_s, length, every_s, ts, window=None):
    for ob in scn.obstacles:
        ax.add_patch(Polygon(ob.corners(), closed=True, fc="0.55", ec="k", lw=0.8, alpha=0.9))
        if d_s > 0:
            ax.add_patch(Polygon(ob.inflated(d_s).corners(), closed=True, fill=False, ec="k", ls=":", lw=0.8))
    w = route.waypoints
    ax.plot(w[:, 0], w[:, 1], "--", color="tab:red", lw=1.0, label="reference path")
    ax.plot(w[:, 0], w[:, 1], "o", color="tab:red", ms=3)
    ax.plot(rows["x_m"], rows["y_m"], "-", color="tab:blue", lw=1.3, label="vessel centre")
    ax.grid(True, alpha=0.3)
    if window is not None:
        # zoom: the centre at every sampling instant (hulls of ~88 m would hide the detail)
        ax.plot(rows["x_m"], rows["y_m"], ".", color="tab:blue", ms=3)
        ax.set_xlim(window[0], window[1])
        ax.set_ylim(window[2], window[3])
        ax.set_aspect("equal", adjustable="box")
        return
    t = rows["t_s"]
    nxt = -np.inf
    for k in range(len(t)):
        if t[k] >= nxt or k == len(t) - 1:
            x, y = rows["x_m"][k], rows["y_m"][k]
            ax.add_patch(Polygon(hull_outline(x, y, rows["psi_rad"][k], length, BEAM_RATIO * length), closed=True,
                                 fc="gold", ec="k", lw=0.4, alpha=0.7))
            nxt = t[k] + every_s
    ax.set_aspect("equal", adjustable="datalim")


def plot_ppf_ata(result, out_dir: str | Path) -> list[Path]:
    """Write the PPF-ATA figures of ``result`` (a :class:`waterborne.sim.harness.SimResult`) into ``out_dir``.

    Per vessel with PPF-ATA columns, one function per figure of the module docstring.
    """
    from waterborne.control.vessel.ppf_ata import corner_margin

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    scn = result.scenario
    ts = float(result.sampling_time_s)
    nu_min, nu_max, tau_min, tau_max = _limits_of(scn)
    d_s = corner_margin(float(nu_max[0]), ts)
    length = float(scn.vessel_type.length_m)
    M = scn.vessel_type.params.mass_matrix
    paths: list[Path] = []
    vids = list(result.arrival_time_s)
    for vid in vids:
        rows = result.vessel(vid)
        if "cross_track_m" not in rows:
            continue
        task = next(t for t in scn.tasks if t.vessel == vid)
        suffix = "" if len(vids) == 1 else f"_{vid}"
        arr = result.arrival_time_s.get(vid)
        paths.append(_track_figure(scn, rows, task.route, arr, d_s, length, ts, out / f"ppf_ata_track{suffix}.png"))
        paths.append(_errors_figure(rows, out / f"ppf_ata_errors{suffix}.png"))
        paths.append(_along_figure(rows, out / f"ppf_ata_along{suffix}.png"))
        paths.append(_nu_figure(rows, task.route, nu_min, nu_max, out / f"ppf_ata_nu{suffix}.png"))
        paths.append(_tau_figure(rows, tau_min, tau_max, out / f"ppf_ata_tau{suffix}.png"))
        paths.append(_energy_figure(rows, M, out / f"ppf_ata_energy{suffix}.png"))
        paths.append(_arrival_figure(rows, task, out / f"ppf_ata_arrival{suffix}.png"))
    return paths


def _track_figure(scn, rows, route, arr, d_s: float, length: float, ts: float, path: Path) -> Path:
    """Figures 4.8, 4.14: the track on the route with obstacles, hulls every ~1/25 of the run,
    and zooms (±90 m) at the intermediate waypoints and the obstacles (at most six)."""
    t = rows["t_s"]
    wp = route.waypoints[1:-1]
    fig = plt.figure(figsize=(12, 8))
    ax = fig.add_axes([0.05, 0.08, 0.55, 0.86])
    _track(ax, scn, rows, route, d_s, length, max(60.0, (t[-1] - t[0]) / 25.0), ts)
    ax.set_xlabel("x (east) [m]")
    ax.set_ylabel("y (north) [m]")
    ax.legend(loc="lower left", fontsize=8)
    ax.set_title(f"{scn.name}: PPF-ATA track (arrival {'-' if arr is None else f'{arr:.0f} s'})")
    zooms = [(w, f"waypoint {i + 1}") for i, w in enumerate(wp)] + [(ob.center, ob.name or "obstacle") for ob in scn.obstacles]
    zooms = zooms[:6]
    for n, (c, name) in enumerate(zooms):
        zx = fig.add_axes([0.64 + 0.18 * (n % 2), 0.70 - 0.31 * (n // 2), 0.16, 0.26])
        half = 90.0
        _track(zx, scn, rows, route, d_s, length, ts, ts, window=(c[0] - half, c[0] + half, c[1] - half, c[1] + half))
        zx.set_title(name, fontsize=8)
        zx.tick_params(labelsize=6)
    return save_figure(fig, path)


def _errors_figure(rows, path: Path) -> Path:
    """Figures 4.9, 4.15: cross-track error y_pj and heading error ψ_pj (4.20)."""
    t = rows["t_s"]
    fig, axs = plt.subplots(2, 1, figsize=(9, 6), sharex=True)
    axs[0].plot(t, rows["cross_track_m"], lw=1.0)
    axs[0].set_ylabel("cross-track error y_pj [m]")
    axs[1].plot(t, np.degrees(rows["heading_err_rad"]), lw=1.0, color="tab:orange")
    axs[1].set_ylabel("heading error ψ_pj [deg]")
    axs[1].set_xlabel("t [s]")
    for a in axs:
        a.grid(True, alpha=0.3)
    axs[0].set_title(f"cross-track (mean |y| {np.mean(np.abs(rows['cross_track_m'])):.2f} m) and heading errors")
    return save_figure(fig, path)


def _along_figure(rows, path: Path) -> Path:
    """Figures 4.11, 4.18: along-track errors of both levels, s_j − s_l and s_l − s^r."""
    t = rows["t_s"]
    fig, axs = plt.subplots(2, 1, figsize=(9, 6), sharex=True)
    axs[0].plot(t, rows["along_track_err_m"], lw=1.0)
    axs[0].set_ylabel("s_j − s_l [m]")
    axs[0].set_title("along-track error (vessel vs lower level) and lower vs higher level")
    axs[1].plot(t, rows["lower_upper_err_m"], lw=1.0, color="tab:green")
    axs[1].set_ylabel("s_l − s^r [m]")
    axs[1].set_xlabel("t [s]")
    for a in axs:
        a.grid(True, alpha=0.3)
    return save_figure(fig, path)


def _nu_figure(rows, route, nu_min, nu_max, path: Path) -> Path:
    """Figures 4.12, 4.21, 4.17: u, v, r against their limits (4.29f), and the heading ψ with
    the berthing (last segment) heading."""
    t = rows["t_s"]
    fig, axs = plt.subplots(4, 1, figsize=(9, 9), sharex=True)
    for a, key, k, unit in zip(axs, ("u_mps", "v_mps", "r_radps"), range(3), ("u [m/s]", "v [m/s]", "r [rad/s]")):
        a.plot(t, rows[key], lw=1.0)
        a.axhline(nu_min[k], color="r", ls="--", lw=0.8)
        a.axhline(nu_max[k], color="r", ls="--", lw=0.8)
        a.set_ylabel(unit)
        a.grid(True, alpha=0.3)
    axs[3].plot(t, np.degrees(np.unwrap(rows["psi_rad"])), lw=1.0, color="tab:purple")
    last = float(route.headings[-1])
    axs[3].axhline(np.degrees(np.unwrap(np.r_[rows["psi_rad"][-1], last])[1]), color="k", ls=":", lw=0.8,
                   label="berthing (last segment) heading")
    axs[3].set_ylabel("ψ [deg]")
    axs[3].legend(fontsize=8)
    axs[3].grid(True, alpha=0.3)
    axs[3].set_xlabel("t [s]")
    axs[0].set_title("velocities against their limits (dashed) and heading")
    return save_figure(fig, path)


def _tau_figure(rows, tau_min, tau_max, path: Path) -> Path:
    """Figures 4.13, 4.22: τ_u, τ_v, τ_r against their limits (4.29e)."""
    t = rows["t_s"]
    fig, axs = plt.subplots(3, 1, figsize=(9, 7), sharex=True)
    for a, key, k in zip(axs, ("tau_u_N", "tau_v_N", "tau_r_Nm"), range(3)):
        a.plot(t, rows[key], lw=1.0)
        a.axhline(tau_min[k], color="r", ls="--", lw=0.8)
        a.axhline(tau_max[k], color="r", ls="--", lw=0.8)
        a.set_ylabel(key)
        a.grid(True, alpha=0.3)
    axs[-1].set_xlabel("t [s]")
    axs[0].set_title("forces and moment against their limits (dashed)")
    return save_figure(fig, path)


def _energy_figure(rows, M, path: Path) -> Path:
    """Figure 4.20: the cumulative energy figure Σ_k ½ ν(k)ᵀ M ν(k) over the steps, in kJ."""
    t = rows["t_s"]
    nu = np.column_stack([rows["u_mps"], rows["v_mps"], rows["r_radps"]])
    ke = 0.5 * np.einsum("ki,ij,kj->k", nu, M, nu) / 1e3
    fig, ax = plt.subplots(figsize=(9, 4))
    ax.plot(t, np.cumsum(ke), lw=1.2)
    ax.set_xlabel("t [s]")
    ax.set_ylabel("Σ ½ νᵀMν [kJ]")
    ax.set_title(f"cumulative kinetic-energy figure (total {np.sum(ke):.3g} kJ)")
    ax.grid(True, alpha=0.3)
    return save_figure(fig, path)


def _arrival_figure(rows, task, path: Path) -> Path:
    """Figure 4.19: the arrival time T_f(k)·T_s the higher level plans at every step, with the
    preferred arrival t_r and t_r + Δt."""
    t = rows["t_s"]
    fig, ax = plt.subplots(figsize=(9, 4))
    ax.step(t, rows["arrival_time_planned_s"], where="post", lw=1.2, label="T_f(k)·T_s planned")
    if task.preferred_arrival_s is not None:
        ax.axhline(task.preferred_arrival_s, color="g", ls="--", lw=0.8, label="t_r")
        if task.delay_tolerance_s:
            ax.axhline(task.preferred_arrival_s + task.delay_tolerance_s, color="r", ls="--", lw=0.8, label="t_r + Δt")
    ax.set_xlabel("t [s]")
    ax.set_ylabel("arrival time [s]")
    ax.legend(fontsize=8)
    ax.grid(True, alpha=0.3)
    ax.set_title("arrival time calculated by the higher level at each step")
    return save_figure(fig, path)

"""Run metrics per the metrics.json contract of DESIGN.md, computed from the results table.

All figures are full scale, SI, computed here from the logged states — independently of
what a controller believes about itself:

* ``energy_kJ``: Σ_k ½ ν(k)ᵀ M ν(k) over the control steps while the vessel works (the
  thesis's figure of ch. 4.6, a sum over steps; THESIS_NOTES), in kJ;
* ``propulsion_work_kJ``: ∫ max(τᵀν, 0) dt, with ν averaged over each hold period;
* cross-track errors: distance from the hull centre to the vessel's route polyline;
* ``max_overshoot_m``: worst cross-track error within 100 m (along track) after each
  intermediate waypoint;
* ``min_obstacle_clearance_m``: least signed distance from the hull centre to an obstacle;
* ``constraint_violations``: steps where the commanded τ or the state ν left the box (3.3)
  by more than :data:`VIOLATION_RTOL` of its width;
* ``speed_limit_use``: for each of u, v, r the largest fraction of its speed limit reached
  while working, ν_j/ν_max,j (or ν_j/ν_min,j on the negative side); 1 − this is the margin
  the controller kept to the box (3.3) — a figure that shows how close a run came to a
  violation, not only whether it had one;
* separation (:func:`separation_metrics`, the ITT run's metrics): ``separation_breaches``, the
  (pair, step)s with distance < D_s among hulls not both moored (a sailing hull near a moored
  one counts), their episodes (runs of consecutive breach steps of one pair, each an event with
  both vessels' states at its worst step) and ``least_separation`` with its pair and time;
* traffic (issue 15, :mod:`waterborne.sim.encounters`): ``encounters`` (total, compliant, per
  COLREGs class), ``traffic_collisions`` and ``min_traffic_distance_m`` when the scenario has traffic;
* ``lane_cross_track_m`` (ITT run): mean / p95 / max distance to the current leg's lane
  polyline while sailing (:func:`lane_cross_track`); ``lane_keeping``: the share of the lane
  steps in the lane's starboard half and inside the lane (:func:`lane_keeping`).

``software`` (:func:`waterborne.io.software_versions`) records the library versions that produced a run:
solver results, and so the closed loop, depend on them.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from itertools import combinations

import numpy as np

from waterborne.io import software_versions
from waterborne.scenario.settings import OVERSHOOT_WINDOW_M  # noqa: F401  (re-exported for sim.itt)
from waterborne.vessel.model import INPUT_NAMES, kinetic_energy

#: A step violates (3.3) when ν or the commanded τ leaves its box by more than this
#: fraction of the box's width (7 mm/s on a 0–7 m/s surge box): numerical noise and a
#: moored hull drifting with the current at a few mm/s are not violations.
VIOLATION_RTOL = 1e-3


def speed_limit_use(nu: np.ndarray, limits) -> list[float]:
    """Largest fraction of each speed limit (u, v, r) reached over the rows of ``nu`` (n, 3).

    Per component j and row: ν_j/ν_max,j where ν_max,j > 0, ν_j/ν_min,j where ν_min,j < 0, the
    larger of the two; a bound at 0 (u ≥ 0) counts no use (leaving it is a violation).
    """
    nu = np.asarray(nu, float).reshape(-1, 3)
    if nu.shape[0] == 0:
        return [0.0, 0.0, 0.0]
    with np.errstate(divide="ignore", invalid="ignore"):
        hi = np.where(limits.nu_max > 0, nu / limits.nu_max, -np.inf)
        lo = np.where(limits.nu_min < 0, nu / limits.nu_min, -np.inf)
    use = np.maximum(np.maximum(hi, lo).max(axis=0), 0.0)
    return [float(x) for x in use]


def _task_for(scenario, vid):
    for task in scenario.tasks:
        if task.vessel == vid:
            return task
    return None


def vessel_metrics(result, vid: str) -> dict:
    """The per-vessel block of metrics.json."""
    scn = result.scenario
    vt = scn.vessel_type
    rows = result.vessel(vid)
    t = rows["t_s"]
    nu = np.column_stack([rows["u_mps"], rows["v_mps"], rows["r_radps"]])
    tau = np.column_stack([rows[n] for n in INPUT_NAMES])
    tau_cmd = np.asarray(result.commanded_tau.get(vid, tau), dtype=float).reshape(-1, 3)[: len(t)]
    task = _task_for(scn, vid)
    arrival = result.arrival_time_s.get(vid)
    dep = task.departure_s if task is not None else 0.0
    working = (t >= dep - 1e-9) & (t <= (arrival if arrival is not None else np.inf) + 1e-9)
    if "mass_kg" in rows and np.all(np.isfinite(rows["mass_kg"])):
        masses = rows["mass_kg"]
    else:
        masses = np.full(len(t), vt.params.m)
    energy_J = 0.0
    for k in np.flatnonzero(working):
        energy_J += kinetic_energy(nu[k], replace(vt.params, m=float(masses[k])))
    ts = result.sampling_time_s
    work_J = 0.0
    for k in range(len(t) - 1):
        if working[k]:
            nu_mid = 0.5 * (nu[k] + nu[k + 1])
            work_J += max(float(tau[k] @ nu_mid), 0.0) * ts
    out = {
        "arrival_time_s": arrival,
        "preferred_arrival_s": None if task is None else task.preferred_arrival_s,
        "mean_cross_track_m": math.nan,
        "max_cross_track_m": math.nan,
        "energy_kJ": energy_J / 1e3,
        "propulsion_work_kJ": work_J / 1e3,
        "max_overshoot_m": math.nan,
        "min_obstacle_clearance_m": None,
        "constraint_violations": int(
            sum(vt.limits.violations(nu[k], tau_cmd[k], rtol=VIOLATION_RTOL) for k in range(len(t)) if working[k])
        ),
        "speed_limit_use": dict(zip(("u", "v", "r"), speed_limit_use(nu[working], vt.limits))),
    }
    if task is not None and np.any(working):
        route = task.route
        proj = [route.project((x, y)) for x, y in zip(rows["x_m"][working], rows["y_m"][working])]
        s = np.array([p[0] for p in proj])
        e = np.abs(np.array([p[1] for p in proj]))
        out["mean_cross_track_m"] = float(e.mean())
        out["max_cross_track_m"] = float(e.max())
        over = 0.0
        for j in range(1, route.n_segments):
            s_wp = route.cumulative[j]
            window = (s >= s_wp) & (s <= s_wp + OVERSHOOT_WINDOW_M)
            if np.any(window):
                over = max(over, float(e[window].max()))
        out["max_overshoot_m"] = over
    obstacles = scn.obstacles
    if obstacles and np.any(working):
        pts = np.column_stack([rows["x_m"][working], rows["y_m"][working]])
        out["min_obstacle_clearance_m"] = float(
            min(np.min(np.atleast_1d(ob.signed_distance(pts))) for ob in obstacles)
        )
    return out


def min_pairwise_distance(result) -> float | None:
    """Least distance between any two vessels over the run (both present at the step)."""
    ids = list(result.arrival_time_s)
    if len(ids) < 2:
        return None
    tracks = {vid: result.vessel(vid) for vid in ids}
    best = math.inf
    for a, b in combinations(ids, 2):
        n = min(len(tracks[a]["t_s"]), len(tracks[b]["t_s"]))
        d = np.hypot(tracks[a]["x_m"][:n] - tracks[b]["x_m"][:n], tracks[a]["y_m"][:n] - tracks[b]["y_m"][:n])
        if n:
            best = min(best, float(d.min()))
    return best if math.isfinite(best) else None


def run_metrics(result) -> dict:
    """The whole metrics.json object (DESIGN.md contract)."""
    scn = result.scenario
    st = np.asarray(result.step_times_ms) if result.step_times_ms else np.zeros(1)
    cols = result.columns
    admm = None
    if "admm_iterations" in cols:
        it = np.asarray(cols["admm_iterations"], dtype=float)
        coupled = np.isfinite(it) & (it > 0)
        if np.any(coupled):
            admm = {
                "iterations_median": float(np.median(it[coupled])),
                "iterations_max": int(it[coupled].max()),
                "coupled_steps": int(np.unique(np.asarray(cols["t_s"], dtype=float)[coupled]).size),
            }
    return {
        "scenario": scn.name,
        "controller": result.controller,
        "sampling_time_s": float(result.sampling_time_s),
        "steps": int(result.steps),
        "wall_time_s": float(result.wall_time_s),
        "real_time_factor": float(result.steps * result.sampling_time_s / max(result.wall_time_s, 1e-9)),
        "step_time_ms": {
            "median": float(np.median(st)),
            "p99": float(np.percentile(st, 99)),
            "max": float(st.max()),
        },
        "vessels": {vid: vessel_metrics(result, vid) for vid in result.arrival_time_s},
        "min_pairwise_distance_m": min_pairwise_distance(result),
        "safety_distance_m": scn.fleet.safety_distance_m,
        "admm": admm,
        "recoveries": int(result.recoveries),
        "events": [f"t={t:.1f}s: {e}" for t, e in result.events[:200]],
        "software": software_versions(),
        **_traffic_metrics(result),
    }


def _traffic_metrics(result) -> dict:
    """``encounters``, ``traffic_collisions``, ``min_traffic_distance_m`` when the scenario has traffic
    (:mod:`waterborne.sim.encounters`); nothing otherwise."""
    traffic = getattr(result.scenario, "traffic", None)
    if traffic is None or not traffic.vessels:
        return {}
    from .encounters import encounter_metrics

    return encounter_metrics(result)


# ---------------------------------------------------------------- separation (ch. 3.1.2, (3.8))
#: The hull states a separation-breach event records for both vessels, at the breach's worst step.
BREACH_STATE_NAMES = ("x_m", "y_m", "psi_rad", "u_mps", "v_mps")


def fleet_arrays(result, names=("x_m", "y_m")) -> tuple[list[str], np.ndarray, dict[str, np.ndarray]]:
    """The results table as (vessel ids, step times (T,), {column: (V, T) array}).

    Rows are placed by their step k = round(t / t_s); a (vessel, step) the table lacks, or a
    column it lacks, is NaN. Rows of kind "traffic" are left out (the fleet only).
    """
    tab = result.table()
    if "kind" in tab and np.any(tab["kind"] == "traffic"):
        # non-cooperative traffic (issue 15) is not part of the fleet: its separation is sim.encounters'
        keep = tab["kind"] != "traffic"
        tab = {k: v[keep] for k, v in tab.items()}
    ids = list(dict.fromkeys(str(v) for v in tab["vessel"]))
    ts = float(result.sampling_time_s)
    k = np.rint(tab["t_s"] / ts).astype(int) if len(tab["t_s"]) else np.zeros(0, int)
    n = int(k.max()) + 1 if k.size else 0
    index = {vid: i for i, vid in enumerate(ids)}
    row = np.array([index[str(v)] for v in tab["vessel"]], dtype=int)
    out = {}
    for name in names:
        a = np.full((len(ids), n), np.nan)
        if name in tab:
            a[row, k] = tab[name]
        out[name] = a
    return ids, np.arange(n) * ts, out


@dataclass(frozen=True)
class SeparationReport:
    """Separation of a fleet over a run, among hulls not both moored.

    ``breaches``: pair-steps with distance < D_s; ``least``: (distance, i, j, k) of the least
    such distance or None; ``episodes``: (i, j, k_first, k_last, k_worst) per run of
    consecutive breach steps of one pair (vessel indices i < j, step indices).
    """

    breaches: int
    least: tuple[float, int, int, int] | None
    episodes: list[tuple[int, int, int, int, int]]


def separation(x: np.ndarray, y: np.ndarray, sailing: np.ndarray, safety_distance_m: float | None) -> SeparationReport:
    """Pairwise separation on (V, T) arrays of positions and the ``sailing`` flag (1 sailing, 0 moored).

    A pair-step counts when the two hulls are not both moored and both positions are known: a
    sailing hull near a moored one counts (a moored hull is an obstacle), two moored hulls at
    neighbouring berths do not. A breach is a counted pair-step with distance < D_s (none when
    D_s is None). Vectorised over the later vessels and all steps for each first vessel, so
    memory stays O(V T).
    """
    x, y = np.atleast_2d(np.asarray(x, float)), np.atleast_2d(np.asarray(y, float))
    moored = ~(np.nan_to_num(np.atleast_2d(np.asarray(sailing, float)), nan=0.0) > 0)
    n_v = x.shape[0]
    ds = -math.inf if safety_distance_m is None else float(safety_distance_m)
    breaches, least, episodes = 0, None, []
    for i in range(n_v - 1):
        d = np.hypot(x[i + 1:] - x[i], y[i + 1:] - y[i])  # (V-i-1, T)
        counted = ~(moored[i] & moored[i + 1:]) & np.isfinite(d)
        if not np.any(counted):
            continue
        dc = np.where(counted, d, np.inf)
        p, k = np.unravel_index(int(np.argmin(dc)), dc.shape)
        if least is None or dc[p, k] < least[0]:
            least = (float(dc[p, k]), i, i + 1 + int(p), int(k))
        bad = dc < ds
        breaches += int(bad.sum())
        if not np.any(bad):
            continue
        edges = np.diff(np.pad(bad.astype(np.int8), ((0, 0), (1, 1))), axis=1)
        (p0, k0), (_, k1) = np.nonzero(edges == 1), np.nonzero(edges == -1)  # row-major: starts and ends pair up
        for q, a, b in zip(p0, k0, k1):
            episodes.append((i, i + 1 + int(q), int(a), int(b) - 1, int(a) + int(np.argmin(dc[q, a:b]))))
    episodes.sort(key=lambda e: (e[4], e[0], e[1]))
    return SeparationReport(breaches, least, episodes)


def separation_metrics(result, safety_distance_m: float | None) -> dict:
    """``separation_breaches``, ``separation_episodes`` and ``least_separation`` of a run, and its
    breach events (:func:`separation`; without a ``sailing`` column every hull counts as sailing).

    ``least_separation`` is {"distance_m", "vessels": [a, b], "t_s"} or None; ``breach_events``
    one dict per episode: the worst step's time, the pair, the distance, the episode's first and
    last step times, its length in steps and both vessels' states (:data:`BREACH_STATE_NAMES`,
    and whether each was sailing) at the worst step.
    """
    ids, t, a = fleet_arrays(result, BREACH_STATE_NAMES + ("sailing",))
    sail = a["sailing"] if "sailing" in result.columns else np.ones_like(a["x_m"])
    rep = separation(a["x_m"], a["y_m"], sail, safety_distance_m)
    least = None
    if rep.least is not None:
        d, i, j, k = rep.least
        least = {"distance_m": d, "vessels": [ids[i], ids[j]], "t_s": float(t[k])}
    events = []
    for i, j, k0, k1, kw in rep.episodes:
        states = {ids[v]: {**{n: float(a[n][v, kw]) for n in BREACH_STATE_NAMES}, "sailing": bool(sail[v, kw] > 0)}
                  for v in (i, j)}
        events.append({"t_s": float(t[kw]), "vessels": [ids[i], ids[j]],
                       "distance_m": float(np.hypot(a["x_m"][i, kw] - a["x_m"][j, kw], a["y_m"][i, kw] - a["y_m"][j, kw])),
                       "safety_distance_m": safety_distance_m, "start_s": float(t[k0]), "end_s": float(t[k1]),
                       "steps": k1 - k0 + 1, "states": states})
    return {"separation_breaches": rep.breaches, "separation_episodes": len(rep.episodes), "least_separation": least,
            "breach_events": events}


def breach_event_text(ev: dict) -> str:
    """One line for a breach event of :func:`separation_metrics` (events.json, metrics "events")."""
    a, b = ev["vessels"]

    def st(v):
        s = ev["states"][v]
        return (f"{v} {'sailing' if s['sailing'] else 'moored'} (x, y, psi, u, v) = ({s['x_m']:.1f} m, {s['y_m']:.1f} m, "
                f"{s['psi_rad']:.3f} rad, {s['u_mps']:.2f} m/s, {s['v_mps']:.2f} m/s)")

    return (f"separation breach: {a}-{b} {ev['distance_m']:.1f} m < D_s = {ev['safety_distance_m']:g} m at "
            f"t={ev['t_s']:.0f}s ({ev['steps']} steps, t={ev['start_s']:.0f}-{ev['end_s']:.0f}s); {st(a)}; {st(b)}")


def lane_cross_track(track: dict[str, np.ndarray]) -> dict:
    """{"mean", "p95", "max"} of |leg_cross_track_m| (distance to the current leg's lane polyline)
    over the vessel's sailing steps; zeros when it never sailed."""
    sail = np.asarray(track.get("sailing", np.ones(len(track.get("leg_cross_track_m", ())))), float) > 0
    e = np.abs(np.asarray(track.get("leg_cross_track_m", np.full(sail.shape, np.nan)), float))
    e = e[sail & np.isfinite(e)]
    if e.size == 0:
        return {"mean": 0.0, "p95": 0.0, "max": 0.0}
    return {"mean": float(e.mean()), "p95": float(np.percentile(e, 95)), "max": float(e.max())}


def lane_keeping(track: dict[str, np.ndarray], lane_width_m: float) -> dict:
    """How a vessel keeps to its lanes (COLREG rule 9), over its steps on a lane leg (``on_lane``;
    legs to and from holding points are not lanes): ``starboard_share``, the share of those steps
    in the starboard half of the lane (signed cross-track e, + to port, in [−W/2, 0]);
    ``inside_share``, within the lane (|e| ≤ W/2); ``max_outside_m``, the furthest beyond its
    edge (0 when always inside); ``steps``, how many steps were counted."""
    e = np.asarray(track.get("leg_cross_track_m", ()), float)
    on = np.asarray(track.get("on_lane", np.zeros(e.shape)), float) > 0
    e = e[on & np.isfinite(e)]
    half = 0.5 * float(lane_width_m)
    if e.size == 0:
        return {"starboard_share": 1.0, "inside_share": 1.0, "max_outside_m": 0.0, "steps": 0}
    return {
        "starboard_share": float(np.mean((e <= 0.0) & (e >= -half))),
        "inside_share": float(np.mean(np.abs(e) <= half)),
        "max_outside_m": float(max(np.abs(e).max() - half, 0.0)),
        "steps": int(e.size),
    }
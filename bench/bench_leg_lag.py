"""Where the fleet-MPC leg follower loses time against its own reference profile (ch. 7 closed loop).

For every leg sailed in the closed loop of ``scenarios/ch7_itt.toml`` (fast ADMM, thesis
schedule) the lag of the hull behind the leg planner's reference, the rest-to-rest
``LaneProfile`` at the speed cap (the profile the lane time loss of the schedule comes from), is

    lag(t) = (t − t_dep) − t_ref(s(t)),   t_ref(s) = ∫₀ˢ ds' / v_ref(s'),

with s(t) the hull's projection on the rounded reference path (the planner's ``path_s_m``).
The lag at the executor's arrival, (t_arr − t_dep) − T_ref, is split into the lag accrued
between phase boundaries crossed by s(t):

* departure: s < 50 m (turning away from the berth and speeding up);
* corner k: every stretch where v_lim(s) < u_cap for a turn (its braking ramp included);
* straights: the rest with v_lim = u_cap;
* final approach: the braking ramp into the berth, up to s = L − d_tol (d_tol = arrival tolerance);
* arrival detection: from s ≥ L − d_tol until the executor counts the arrival
  (‖r − berth‖ < d_tol, seen one step later), against t_ref(L) − t_ref(L − d_tol).

It also prints the seconds the vessel sailed coupled to another one (ADMM subgraph > 1)
and the lag accrued in those steps, the seconds it was paced to a later planned arrival
(cruise speed < u_cap: lag by design, not by the follower), and |ν| when the arrival is counted. Usage:
    python bench/bench_leg_lag.py [--legs V1:6-2,V1:2-3,V2:1-3,V2:3-6 | --legs all]
                                  [--travel-time thesis|lane-profile] [--steps] [--append]
                                  [--schedule-cache FILE]
"""

from __future__ import annotations

import argparse
import math
import pickle
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).parent))
from _common import append_benchmarks  # noqa: E402

from waterborne.scenario import default_scenario_path, load_scenario  # noqa: E402
from waterborne.schedule import solve_milp  # noqa: E402
from waterborne.schedule.travel_times import itt_instance  # noqa: E402
from waterborne.sim.itt import itt_metrics, run_itt  # noqa: E402

DEFAULT_LEGS = "V1:6-2,V1:2-3,V2:1-3,V2:3-6"
DEPARTURE_M = 50.0


def _legs_of(scn, inst, out) -> list[dict]:
    """Every leg sailed: vessel, berths, the sailing rows, departure/arrival times."""
    cols = out.sim.columns
    V = np.asarray(cols["vessel"])
    legs = []
    for vid, m in out.missions.items():
        rows = np.flatnonzero(V == vid)
        sail = np.asarray(cols["sailing"], float)[rows] > 0
        idx = rows[sail]
        if idx.size == 0:
            continue
        runs = np.split(idx, np.flatnonzero(np.diff(np.flatnonzero(sail)) > 1) + 1)
        recs = sorted((r for r in m.records.values() if r.arrival_s is not None), key=lambda r: r.arrival_s)
        t = np.asarray(cols["t_s"], float)
        for run in runs:
            t0, t1 = t[run[0]], t[run[-1]]
            # the arrival recorded right after the last sailing row
            arr = next((r for r in recs if r.arrival_s >= t1 - 1e-6), None)
            prev = [r for r in recs if r.departure_s is not None and r.departure_s <= t0 + 1e-6]
            dep_end = prev[-1].departure_s if prev else None
            to_b = inst.berths[int(inst.node_berth[arr.node])]
            frm = inst.berths[int(inst.node_berth[prev[-1].node])] if prev else inst.berths[int(inst.start_berth[m.index])]
            legs.append(dict(vessel=vid, frm=frm, to=to_b, rows=run, t_dep=t0, t_arr=float(arr.arrival_s),
                             service_end=dep_end))
    return legs


def _phases(prof, u_cap: float, d_tol: float) -> list[tuple[str, float, float]]:
    """(name, s_start, s_end) of the phases of the module docstring along the profile."""
    s, vl, L = prof.path.s, prof.v_lim, prof.path.length
    slow = vl < u_cap - 1e-6
    # the final braking ramp: the slow stretch ending at L
    j = len(s) - 1
    while j > 0 and slow[j - 1]:
        j -= 1
    s_final = float(s[j])
    bounds = [("departure", 0.0, min(DEPARTURE_M, s_final))]
    cur, k = bounds[0][2], 0
    i = int(np.searchsorted(s, cur))
    while i < j:
        if slow[i]:
            i1 = i
            while i1 < j and slow[i1]:
                i1 += 1
            k += 1
            bounds.append((f"corner {k} (v≥{vl[i:i1].min():.1f})", float(s[i]), float(s[i1])))
            i = i1
        else:
            i1 = i
            while i1 < j and not slow[i1]:
                i1 += 1
            bounds.append(("straight", float(s[i]), float(s[i1])))
            i = i1
    bounds.append(("final approach", s_final, L - d_tol))
    # merge a first phase that starts before the end of the departure stretch
    out = [bounds[0]]
    for name, a, b in bounds[1:]:
        a = max(a, out[-1][2])
        if b > a + 1e-6:
            out.append((name, a, b))
    return out


def leg_lag(scn, inst, out, profiles, leg: dict, d_tol: float) -> dict:
    """The lag decomposition of one leg (module docstring)."""
    cols = out.sim.columns
    a, b = inst.berths.index(leg["frm"]), inst.berths.index(leg["to"])
    prof = profiles[a, b]
    u_cap = prof.speed_cap
    sg, vr = prof.speeds(0.0, 0.0, u_cap)
    tr = np.concatenate([[0.0], np.cumsum(np.diff(sg) / np.maximum(0.5 * (vr[1:] + vr[:-1]), 0.05))])
    T_ref = float(tr[-1])
    rows = leg["rows"]
    t = np.asarray(cols["t_s"], float)[rows] - leg["t_dep"]
    s = np.asarray(cols["path_s_m"], float)[rows]
    s = np.maximum.accumulate(np.nan_to_num(s, nan=0.0))
    lag = t - np.interp(s, sg, tr)
    sub = np.asarray(cols["subgraph_size"], float)[rows]
    T = leg["t_arr"] - leg["t_dep"]
    phases = []

    def lag_at(sb: float) -> float:
        k = np.flatnonzero(s >= sb - 1e-9)
        return float(lag[k[0]]) if k.size else float(T - T_ref)

    prev = 0.0
    for name, s0, s1 in _phases(prof, u_cap, d_tol):
        lg = lag_at(s1) if s1 < prof.path.length - d_tol - 1e-9 else lag_at(prof.path.length - d_tol)
        phases.append((name, s0, s1, lg - prev))
        prev = lg
    phases.append(("arrival detection", prof.path.length - d_tol, prof.path.length, (T - T_ref) - prev))
    dl = np.diff(np.concatenate([lag, [T - T_ref]]))
    coupled = sub > 1.5
    ts = float(scn.sampling_time_s)
    k_in = np.flatnonzero(s >= prof.path.length - d_tol)
    V = np.asarray(cols["vessel"])
    at = np.flatnonzero((V == leg["vessel"]) & (np.abs(np.asarray(cols["t_s"], float) - leg["t_arr"]) < 1e-6))
    arr_speed = float(np.hypot(cols["u_mps"][at[0]], cols["v_mps"][at[0]])) if at.size else math.nan
    paced = np.asarray(cols["cruise_ref_mps"], float)[rows] < 0.99 * u_cap
    return dict(leg=f"{leg['vessel']} {leg['frm']}->{leg['to']}", T=T, T_ref=T_ref, lag=T - T_ref, phases=phases,
                coupled_s=float(coupled.sum() * ts), coupled_lag=float(dl[coupled].sum()),
                berth_wait=(leg["t_dep"] - leg["service_end"]) if leg["service_end"] is not None else None,
                creep_s=float(leg["t_arr"] - leg["t_dep"] - t[k_in[0]]) if k_in.size else None,
                arrival_speed=arr_speed, paced_s=float(paced.sum() * ts),
                t=t, s=s, lag_t=lag, rows=rows)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--legs", default=DEFAULT_LEGS, help="V:a-b,... or 'all'")
    ap.add_argument("--travel-time", choices=("thesis", "lane-profile"), default=None,
                    help="travel times of the initial MILP (default: the scenario's)")
    ap.add_argument("--steps", action="store_true", help="also print the per-step log of each leg")
    ap.add_argument("--append", action="store_true", help="append the table to BENCHMARKS.md")
    ap.add_argument("--schedule-cache", default=None,
                    help="pickle of the initial MILP schedule: read when it exists, else written (the lane-profile MILP takes minutes)")
    a = ap.parse_args()
    scn = load_scenario(default_scenario_path())
    a.travel_time = a.travel_time or scn.scheduling.travel_time_model
    inst, profiles = itt_instance(scn, a.travel_time)
    cache = Path(a.schedule_cache) if a.schedule_cache else None
    if cache is not None and cache.exists():
        initial = pickle.loads(cache.read_bytes())
    else:
        initial = solve_milp(inst)
        if cache is not None:
            cache.write_bytes(pickle.dumps(initial))
    t0 = time.perf_counter()
    out = run_itt(scn, "closed", initial=initial, controller="dppf-ata-fast", instance=inst, profiles=profiles)
    wall = time.perf_counter() - t0
    met = itt_metrics(out)
    d_tol = float(scn.fleet.arrival_tolerance_m)
    want = None if a.legs == "all" else {tuple(x.replace(":", "-").split("-")) for x in a.legs.split(",")}
    lines = [f"Closed loop, fast ADMM, travel time {a.travel_time}, "
             f"punctuality margin {scn.fleet.arrival_margin_s:g} s: non-performance "
             f"{100 * met['non_performance_rate']:.2f} %, delays " +
             ", ".join(f"{r['request']}: {r['delay_s']:.0f} s" for r in met["requests"]) + f" (wall {wall:.0f} s).", ""]
    lines += ["| leg | sailed s | reference s | lag s | departure | corners | straights | final approach | "
              "arrival detection (creep s) | coupled s (lag there) | paced s | arrival speed m/s |",
              "| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |"]
    details = []
    cols = out.sim.columns
    for leg in _legs_of(scn, inst, out):
        if want is not None and (leg["vessel"], leg["frm"], leg["to"]) not in want:
            continue
        r = leg_lag(scn, inst, out, profiles, leg, d_tol)
        ph = {k: 0.0 for k in ("departure", "corner", "straight", "final approach", "arrival detection")}
        for name, _, _, d in r["phases"]:
            ph[name.split(" (")[0].rstrip(" 0123456789") if name.startswith("corner") else name] += d
        lines.append(f"| {r['leg']} (t={leg['t_dep']:.0f}) | {r['T']:.1f} | {r['T_ref']:.1f} | {r['lag']:+.1f} | "
                     f"{ph['departure']:+.1f} | {ph['corner']:+.1f} | {ph['straight']:+.1f} | {ph['final approach']:+.1f} | "
                     f"{ph['arrival detection']:+.1f} ({'-' if r['creep_s'] is None else format(r['creep_s'], '.0f')}) | {r['coupled_s']:.0f} ({r['coupled_lag']:+.1f}) | "
                     f"{r['paced_s']:.0f} | {r['arrival_speed']:.2f} |")
        details.append(f"{r['leg']}: " + "; ".join(f"{n} [{s0:.0f}, {s1:.0f}] m {d:+.1f} s" for n, s0, s1, d in r["phases"]))
        if a.steps:
            prof = profiles[inst.berths.index(leg["frm"]), inst.berths.index(leg["to"])]
            details.append("   t      s     u  v_lim(s)  u_ref   lag  tau_u/max  sub  e_path  psi_err_deg")
            tmax = float(scn.vessel_type.limits.tau_max[0])
            for k, row in enumerate(r["rows"]):
                pt, hd = prof.path.at(np.array([r["s"][k]]))
                dx, dy = cols["x_m"][row] - pt[0, 0], cols["y_m"][row] - pt[0, 1]
                e_path = -np.sin(hd[0]) * dx + np.cos(hd[0]) * dy  # left of the path positive
                dpsi = np.degrees((cols["psi_rad"][row] - hd[0] + np.pi) % (2 * np.pi) - np.pi)
                details.append(
                    f"{r['t'][k]:6.1f} {r['s'][k]:6.1f} {cols['u_mps'][row]:5.2f} {np.interp(r['s'][k], prof.path.s, prof.v_lim):6.2f} "
                    f"{cols['u_ref_mpc_mps'][row]:6.2f} {r['lag_t'][k]:6.1f} {cols['tau_u_N'][row] / tmax:6.2f} "
                    f"{cols['subgraph_size'][row]:4.0f} {e_path:6.1f} {dpsi:6.1f}")
    print("\n".join(lines))
    print("\n".join(details))
    if a.append:
        append_benchmarks("ch. 7 leg lag of the fleet-MPC leg follower",
                          f"python bench/bench_leg_lag.py --legs {a.legs} --travel-time {a.travel_time} --append",
                          lines + [""] + [f"- {d}" for d in details if not d.startswith(" ")])


if __name__ == "__main__":
    main()

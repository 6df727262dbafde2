"""Synthetic ITT runs of any size for the figure tests: a generated port, a greedy schedule and a
kinematic execution of it (no MPC, no MILP), shaped like :class:`waterborne.sim.itt.ITTOutcome`.

``fake_run(n_requests, n_vessels, horizon_s)`` -> (instance, ScheduleResult, {"closed": outcome,
"open": outcome}); "open" sails 35 % slower than planned, so it has late and undelivered requests.
"""

from __future__ import annotations

import tomllib
from pathlib import Path

import numpy as np

from waterborne.scenario import scenario_from_dict
from waterborne.scenario.generate import generate_port_scenario
from waterborne.schedule.instance import ITTInstance
from waterborne.schedule.result import Schedule, ScheduleResult, VesselSchedule, Visit
from waterborne.sim.berth_service import Mission, NodeRecord
from waterborne.sim.harness import SimResult
from waterborne.sim.itt import ITTOutcome

ITT = Path(__file__).resolve().parents[2] / "scenarios" / "ch7_itt.toml"
SPEED_MPS = 5.0
#: results-table columns the figures read but a kinematic run does not have (zeros)
ZERO_COLUMNS = ("v_mps", "r_radps", "tau_u_N", "tau_v_N", "tau_r_Nm")
#: at most this many logged steps (the fake logs coarser than the scenario's T_s on long runs)
MAX_STEPS = 2500


def fake_scenario(n_requests: int, n_vessels: int, horizon_s: float, seed: int = 1):
    """The ch. 7 port with a generated fleet and demand (waterborne.scenario.generate)."""
    text = generate_port_scenario(ITT, n_vessels, n_requests, horizon_s, seed)
    return scenario_from_dict(tomllib.loads(text), f"fake_{n_requests}.toml")


def _earliest(booked: list[tuple[float, float]], t: float, dur: float, gap: float) -> float:
    """Earliest start >= t of a service of ``dur`` s at a berth with ``booked`` services, ``gap`` s apart."""
    for a, b in sorted(booked):
        if t + dur + gap <= a:
            break
        t = max(t, b + gap)
    return t


def greedy_schedule(inst: ITTInstance) -> Schedule:
    """Requests by release, each to the vessel that delivers it first (one request on board at a time;
    services at a berth T apart)."""
    K, s, T = inst.n_vessels, inst.service_s, inst.berth_interval_s
    D = inst.distance_m
    at, free = list(map(int, inst.start_berth)), [0.0] * K
    booked: list[list[tuple[float, float]]] = [[] for _ in inst.berths]
    visits: list[list[Visit]] = [[] for _ in range(K)]
    first_departure = [None] * K
    for r in np.argsort(inst.release_s, kind="stable"):
        o, d = int(inst.origin[r]), int(inst.destination[r])
        best = None
        for k in range(K):
            travel = D[at[k], o] / SPEED_MPS
            depart = max(free[k], float(inst.release_s[r]) - travel)
            arr_p = depart + travel
            start_p = _earliest(booked[o], max(arr_p, float(inst.release_s[r])), s[r], T)
            arr_d = start_p + s[r] + D[o, d] / SPEED_MPS
            start_d = _earliest(booked[d], arr_d, s[r], T)
            if best is None or start_d + s[r] < best[0]:
                best = (start_d + s[r], k, depart, arr_p, start_p, arr_d, start_d)
        end, k, depart, arr_p, start_p, arr_d, start_d = best
        if first_departure[k] is None:
            first_departure[k] = depart
        visits[k] += [Visit(inst.pickup(r), arr_p, start_p, start_p + s[r], 0.0, SPEED_MPS),
                      Visit(inst.delivery(r), arr_d, start_d, end, float(inst.volume_teu[r]), SPEED_MPS)]
        booked[o].append((start_p, start_p + s[r]))
        booked[d].append((start_d, end))
        at[k], free[k] = d, end
    vessels = []
    for k in range(K):
        t0 = first_departure[k] if first_departure[k] is not None else 0.0
        vessels.append(VesselSchedule(k, (Visit(k, 0.0, 0.0, t0), *visits[k])))
    return Schedule(tuple(vessels))


def _execute(scn, inst: ITTInstance, schedule: Schedule, slow: float, rng, t_end: float):
    """Node records per vessel from sailing the schedule's routes ``slow`` times slower (berths exclusive)."""
    order = sorted((v.service_start_s, k, j) for k, vs in enumerate(schedule.vessels) for j, v in enumerate(vs.visits) if j)
    ready = {k: vs.visits[0].departure_s for k, vs in enumerate(schedule.vessels)}
    where = {k: int(inst.start_berth[k]) for k in range(inst.n_vessels)}
    berth_free = np.zeros(len(inst.berths))
    records: dict[int, dict[int, NodeRecord]] = {k: {} for k in range(inst.n_vessels)}
    for _, k, j in order:
        v = schedule.vessels[k].visits[j]
        b = int(inst.node_berth[v.node])
        leg = inst.distance_m[where[k], b] / SPEED_MPS * slow * (1.0 + 0.03 * rng.standard_normal())
        arr = ready[k] + max(leg, 0.0)
        start = max(arr, float(inst.node_release[v.node]), berth_free[b] if where[k] != b else 0.0)
        end = start + float(inst.node_service[v.node])
        if end > t_end:
            records[k][v.node] = NodeRecord(v.node, arrival_s=arr if arr <= t_end else None)
            ready[k] = np.inf
            continue
        records[k][v.node] = NodeRecord(v.node, arrival_s=arr, berthing_s=start, departure_s=end)
        berth_free[b] = end + inst.berth_interval_s
        ready[k], where[k] = end, b
    return records


def _tracks(scn, inst: ITTInstance, records, t: np.ndarray) -> dict[str, list]:
    """Results-table columns: each hull moored at its berth or on the lane between two berths."""
    cols: dict[str, list] = {"t_s": [], "vessel": [], "x_m": [], "y_m": [], "psi_rad": [], "u_mps": [], "sailing": [],
                             "load_teu": [], **{c: [] for c in ZERO_COLUMNS}}
    for k, vid in enumerate(inst.vessel_ids):
        x, y, sail = np.empty(len(t)), np.empty(len(t)), np.zeros(len(t))
        b0 = inst.berths[int(inst.start_berth[k])]
        x[:], y[:] = scn.berths[b0].position
        prev_b, prev_end = b0, None
        for node, rec in sorted(records[k].items(), key=lambda kv: (kv[1].arrival_s or np.inf)):
            if rec.arrival_s is None:
                break
            b = inst.berths[int(inst.node_berth[node])]
            if b != prev_b:
                route = scn.route_between(prev_b, b)
                t0 = rec.arrival_s - route.length / SPEED_MPS if prev_end is None else prev_end
                on = (t >= t0) & (t < rec.arrival_s)
                frac = (t[on] - t0) / max(rec.arrival_s - t0, 1e-9)
                pts = np.array([route.point_at(f * route.length) for f in frac]).reshape(-1, 2)
                x[on], y[on], sail[on] = pts[:, 0], pts[:, 1], 1.0
            after = t >= rec.arrival_s
            x[after], y[after] = scn.berths[b].position
            prev_b, prev_end = b, rec.departure_s
        n = len(t)
        cols["t_s"] += list(t)
        cols["vessel"] += [vid] * n
        cols["x_m"] += list(x)
        cols["y_m"] += list(y)
        cols["psi_rad"] += [0.0] * n
        cols["u_mps"] += list(sail * SPEED_MPS)
        cols["sailing"] += list(sail)
        cols["load_teu"] += [0.0] * n
        for c in ZERO_COLUMNS:
            cols[c] += [0.0] * n
    return cols


def _outcome(scn, inst, initial, mode: str, slow: float, seed: int) -> ITTOutcome:
    rng = np.random.default_rng(seed)
    t_end = float(scn.duration_s)
    records = _execute(scn, inst, initial.schedule, slow, rng, t_end)
    ts = max(float(scn.sampling_time_s), t_end / MAX_STEPS)
    t = np.arange(0.0, t_end, ts)
    sim = SimResult(scenario=scn, controller="fake", sampling_time_s=ts, columns=_tracks(scn, inst, records, t),
                    steps=len(t))
    missions, berth_log = {}, []
    for k, vid in enumerate(inst.vessel_ids):
        nodes = [v.node for v in initial.schedule.vessels[k].visits[1:]]
        missions[vid] = Mission(vid, k, nodes, inst.berths[int(inst.start_berth[k])], records=records[k])
        for rec in records[k].values():
            if rec.berthing_s is not None:
                berth_log.append((inst.berths[int(inst.node_berth[rec.node])], vid, rec.berthing_s, rec.departure_s))
    return ITTOutcome(mode=mode, sim=sim, instance=inst, initial=initial, missions=missions, schedules=[],
                      berth_log=berth_log, speed_times_ms=[], recoveries=0)


def fake_run(n_requests: int, n_vessels: int, horizon_s: float, seed: int = 1):
    """(instance, initial ScheduleResult, {"closed", "open"} outcomes) of a synthetic run."""
    scn = fake_scenario(n_requests, n_vessels, horizon_s, seed)
    inst = ITTInstance.from_scenario(scn)
    initial = ScheduleResult(status="feasible", schedule=greedy_schedule(inst), objective=0.0, solver="greedy")
    return inst, initial, {"closed": _outcome(scn, inst, initial, "closed", 1.0, seed),
                           "open": _outcome(scn, inst, initial, "open", 1.35, seed + 1)}

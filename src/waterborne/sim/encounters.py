"""Encounter evaluation: every own-ship × traffic encounter of a run, judged against COLREGs.

Computed from the results table alone (the logged states of the AGVs and of the traffic),
independently of what the controller believed, in the spirit of the protocol metrics of
Woerner, Benjamin, Novitzky and Leonard, "Quantifying protocol evaluation for autonomous
collision avoidance", Autonomous Robots 43 (2019): the geometry at the first risk of
collision fixes the class and the role, then what own-ship did and when, and how close it
came, give the verdict. The code is ours.

Per encounter (one row of ``encounters.csv``):

* class and role at the first risk of collision (:class:`waterborne.guidance.colregs.EncounterTracker`
  replayed on the logged states); range, relative bearing, DCPA and TCPA then (constant velocity);
* ``least_distance_m`` over the encounter and its time (the actual closest point of approach);
* own-ship acted: the first step from the encounter's start at which own-ship left its
  route by more than ``ACT_CROSS_TRACK_M`` or changed its speed by more than ``ACT_SPEED_FRAC``
  of its surge limit from the speed at the start; the side of the first deviation
  (``starboard``: to the right of its route, cross-track error negative; ``speed``: only the
  speed changed), the TCPA at the first action;
* ``compliant`` and ``reason``, the first rule broken in this order:

  1. collision: least distance below the collision distance;
  2. give-way (head-on, crossing give-way, overtaking) did not act, or acted to port in a
     head-on or crossing encounter (rules 14, 15: alter to starboard), or head-on by speed
     alone (rule 14: each alters her course to starboard), or acted late
     (TCPA at action below ``stand_on_last_tcpa_s``: rule 16 asks for early action);
  3. stand-on (crossing stand-on, overtaken) manoeuvred before the give-way vessel failed
     (rule 17(a)(i): the first step with DCPA inside the domain and TCPA below
     ``stand_on_last_tcpa_s`` or the range below ``stand_on_range``) — unless own-ship was then giving way to another vessel (the
     duties of rules 13–16 towards that one remain) — or, crossing, turned to port (rule 17(c));
  4. least distance below the ship domain;

  otherwise compliant ("kept clear ...").
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from itertools import groupby

import numpy as np

from waterborne.guidance.colregs import (
    CLASSES, CROSSING_GIVE_WAY, CROSSING_STAND_ON, GIVE_WAY, HEAD_ON, STAND_ON, EncounterTracker, TrafficObservation, cpa,
)

#: own-ship "acted" once it is this far off its route (m) ...
ACT_CROSS_TRACK_M = 15.0
#: ... or its speed changed by this fraction of the surge limit from the speed at the encounter's start
ACT_SPEED_FRAC = 0.3

ENCOUNTER_COLUMNS = (
    "own", "traffic", "class", "role", "t_start_s", "range_start_m", "bearing_start_deg", "dcpa_start_m",
    "tcpa_start_s", "t_end_s", "least_distance_m", "t_least_s", "domain_m", "collision_m", "acted", "t_action_s",
    "action_side", "tcpa_at_action_s", "t_give_way_failed_s", "compliant", "reason",
)  # fmt: skip


@dataclass
class EncounterRecord:
    """One row of ``encounters.csv`` (module docstring)."""

    own: str
    traffic: str
    cls: str
    role: str
    t_start_s: float
    range_start_m: float
    bearing_start_deg: float
    dcpa_start_m: float
    tcpa_start_s: float
    t_end_s: float | None
    least_distance_m: float
    t_least_s: float
    domain_m: float
    collision_m: float
    acted: bool
    t_action_s: float | None
    action_side: str
    tcpa_at_action_s: float | None
    t_give_way_failed_s: float | None
    compliant: bool
    reason: str

    def row(self) -> dict:
        d = asdict(self)
        d["class"] = d.pop("cls")
        return {k: d[k] for k in ENCOUNTER_COLUMNS}


def _velocity(x: dict[str, np.ndarray], k) -> np.ndarray:
    c, s = np.cos(x["psi_rad"][k]), np.sin(x["psi_rad"][k])
    return np.array([c * x["u_mps"][k] - s * x["v_mps"][k], s * x["u_mps"][k] + c * x["v_mps"][k]])


def _by_step(rows: dict[str, np.ndarray], ts: float) -> dict[int, int]:
    return {int(round(t / ts)): i for i, t in enumerate(rows["t_s"])}


def evaluate_encounters(result) -> list[EncounterRecord]:
    """Every encounter between an AGV and a traffic vessel of ``result`` (module docstring)."""
    scn = result.scenario
    traffic = getattr(scn, "traffic", None)
    ids_t = result.traffic_ids() if hasattr(result, "traffic_ids") else []
    if traffic is None or not ids_t:
        return []
    st = traffic.colregs
    ts = float(result.sampling_time_s)
    vt = scn.vessel_type
    u_max = float(vt.limits.nu_max[0])
    size = {tv.id: tv for tv in traffic.vessels}
    out: list[EncounterRecord] = []
    for own in result.arrival_time_s:
        xo = result.vessel(own)
        if not len(xo["t_s"]):
            continue
        ko = _by_step(xo, ts)
        task = next((t for t in scn.tasks if t.vessel == own), None)
        if task is not None:
            e_own = np.array([task.route.project((a, b))[1] for a, b in zip(xo["x_m"], xo["y_m"])])
        else:
            e_own = np.zeros(len(xo["t_s"]))
        found: list[tuple] = []
        for tid in ids_t:
            xt = result.vessel(tid)
            kt = _by_step(xt, ts)
            steps = sorted(set(ko) & set(kt))
            tracker = EncounterTracker(st, vt.length_m)
            tv = size[tid]
            spans: list[list] = []  # [enc, k_first, k_last]
            for k in steps:
                i, j = ko[k], kt[k]
                x_own = np.array([xo["x_m"][i], xo["y_m"][i], xo["psi_rad"][i]])
                obs = TrafficObservation(tid, np.array([xt["x_m"][j], xt["y_m"][j]]), _velocity(xt, j), tv.length_m, tv.beam_m, tv.kind, None, k * ts)
                n_closed = len(tracker.closed)
                enc = tracker.update(k * ts, own, x_own, _velocity(xo, i), obs)
                if len(tracker.closed) > n_closed:
                    spans[-1][2] = k
                elif enc is not None:
                    if not spans or spans[-1][0] is not enc:
                        spans.append([enc, k, k])
                    else:
                        spans[-1][2] = k
            found += [(enc, k0, k1, steps, xt, kt, tv) for enc, k0, k1 in spans]
        # a manoeuvre made while giving way to another vessel is no stand-on fault (rule 17 keeps other duties)
        duties = [(k0 * ts, k1 * ts, enc.traffic) for enc, k0, k1, *_ in found if enc.role == GIVE_WAY]
        for enc, k0, k1, steps, xt, kt, tv in found:
            other = [(a, b) for a, b, tid in duties if tid != enc.traffic]
            out.append(_judge(enc, k0, k1, steps, xo, ko, xt, kt, e_own, ts, st, vt.length_m, tv.length_m, u_max, other))
    return out


def _judge(enc, k0, k1, steps, xo, ko, xt, kt, e_own, ts, st, own_len, t_len, u_max, duties=()) -> EncounterRecord:
    """The record of one encounter from step k0 to k1 (module docstring)."""
    dom, col = st.domain(own_len, t_len), st.collision(own_len, t_len)
    ks = [k for k in steps if k0 <= k <= k1]
    d = np.array([math.hypot(xo["x_m"][ko[k]] - xt["x_m"][kt[k]], xo["y_m"][ko[k]] - xt["y_m"][kt[k]]) for k in ks])
    il = int(np.argmin(d))
    least, t_least = float(d[il]), ks[il] * ts
    u0 = xo["u_mps"][ko[k0]]
    e0 = e_own[ko[k0]]
    t_act, side, tcpa_act = None, "", None
    t_fail = None
    for k in ks:
        i, j = ko[k], kt[k]
        dc, tc = cpa(np.array([xo["x_m"][i], xo["y_m"][i]]), _velocity(xo, i), np.array([xt["x_m"][j], xt["y_m"][j]]), _velocity(xt, j))
        rng = math.hypot(xo["x_m"][i] - xt["x_m"][j], xo["y_m"][i] - xt["y_m"][j])
        if t_fail is None and dc < dom and tc > 0 and (tc < st.stand_on_last_tcpa_s or rng < st.stand_on_range(own_len, t_len)):
            t_fail = k * ts
        de = e_own[i] - e0
        if not side and abs(de) >= ACT_CROSS_TRACK_M:
            side = "starboard" if de < 0 else "port"
        if t_act is None and (abs(de) >= ACT_CROSS_TRACK_M or abs(xo["u_mps"][i] - u0) >= ACT_SPEED_FRAC * u_max):
            t_act, tcpa_act = k * ts, tc
    acted = t_act is not None
    side = side or ("speed" if acted else "")
    cls, role = enc.cls, enc.role
    if least < col:
        ok, why = False, f"collision: least distance {least:.0f} m < {col:.0f} m"
    elif role == GIVE_WAY and not acted:
        ok, why = False, "give-way vessel did not act (rules 15, 16)"
    elif role == GIVE_WAY and cls in (HEAD_ON, CROSSING_GIVE_WAY) and side == "port":
        ok, why = False, f"give-way vessel turned to port (rule {14 if cls == HEAD_ON else 15})"
    elif role == GIVE_WAY and cls == HEAD_ON and side == "speed":
        ok, why = False, "head-on: speed changed but no alteration to starboard (rule 14)"
    elif role == GIVE_WAY and tcpa_act is not None and 0 < tcpa_act < st.stand_on_last_tcpa_s:
        ok, why = False, f"give-way vessel acted late: TCPA {tcpa_act:.0f} s at action (rule 16)"
    elif (role == STAND_ON and acted and (t_fail is None or t_act < t_fail - 1e-6)
          and not any(a - 1e-6 <= t_act <= b + 1e-6 for a, b in duties)):
        ok, why = False, "stand-on vessel manoeuvred before the give-way vessel failed to act (rule 17(a)(i))"
    elif (role == STAND_ON and cls == CROSSING_STAND_ON and side == "port" and t_fail is not None
          and t_act >= t_fail - 1e-6 and not any(a - 1e-6 <= t_act <= b + 1e-6 for a, b in duties)):
        ok, why = False, "stand-on vessel turned to port for a vessel on her port side (rule 17(c))"
    elif least < dom:
        ok, why = False, f"ship domain breached: least distance {least:.0f} m < {dom:.0f} m"
    else:
        how = {GIVE_WAY: f"gave way ({side}) at TCPA {tcpa_act:.0f} s" if acted else "",
               STAND_ON: "stood on" + ((f", acted ({side}) once the give-way vessel failed" if t_fail is not None and t_act >= t_fail - 1e-6
                                        else f", manoeuvred ({side}) giving way to another vessel") if acted else "")}[role]
        ok, why = True, f"kept clear: {how}, least distance {least:.0f} m >= {dom:.0f} m"
    return EncounterRecord(
        own=enc.own, traffic=enc.traffic, cls=cls, role=role, t_start_s=enc.t_start_s, range_start_m=enc.range_start_m,
        bearing_start_deg=enc.bearing_start_deg, dcpa_start_m=enc.dcpa_start_m, tcpa_start_s=enc.tcpa_start_s,
        t_end_s=enc.t_end_s, least_distance_m=least, t_least_s=t_least, domain_m=dom, collision_m=col, acted=acted,
        t_action_s=t_act, action_side=side, tcpa_at_action_s=tcpa_act, t_give_way_failed_s=t_fail, compliant=ok, reason=why,
    )


def traffic_distances(result) -> tuple[float | None, int]:
    """(least AGV–traffic distance over the run, collisions: episodes below the collision distance)."""
    scn = result.scenario
    ids_t = result.traffic_ids() if hasattr(result, "traffic_ids") else []
    if not ids_t:
        return None, 0
    ts = float(result.sampling_time_s)
    st = scn.traffic.colregs
    size = {tv.id: tv.length_m for tv in scn.traffic.vessels}
    least, collisions = math.inf, 0
    for own in result.arrival_time_s:
        xo = result.vessel(own)
        ko = _by_step(xo, ts)
        for tid in ids_t:
            xt = result.vessel(tid)
            kt = _by_step(xt, ts)
            steps = sorted(set(ko) & set(kt))
            if not steps:
                continue
            d = np.array([math.hypot(xo["x_m"][ko[k]] - xt["x_m"][kt[k]], xo["y_m"][ko[k]] - xt["y_m"][kt[k]]) for k in steps])
            least = min(least, float(d.min()))
            below = d < st.collision(scn.vessel_type.length_m, size[tid])
            collisions += sum(1 for flag, _ in groupby(below) if flag)
    return (least if math.isfinite(least) else None), collisions


#: the keys :func:`encounter_metrics` adds to a loop's metrics.json block (only when the scenario has traffic)
TRAFFIC_METRIC_KEYS = ("encounters", "traffic_collisions", "min_traffic_distance_m")


def encounter_metrics(result, records: list[EncounterRecord] | None = None) -> dict:
    """The traffic block of metrics.json: ``encounters`` (per class: count, compliant), ``traffic_collisions``,
    ``min_traffic_distance_m``."""
    recs = evaluate_encounters(result) if records is None else records
    least, collisions = traffic_distances(result)
    by = {c: {"n": 0, "compliant": 0} for c in CLASSES}
    for r in recs:
        by[r.cls]["n"] += 1
        by[r.cls]["compliant"] += int(r.compliant)
    return {
        "encounters": {"total": len(recs), "compliant": sum(int(r.compliant) for r in recs),
                       "by_class": {c: v for c, v in by.items() if v["n"]},
                       "least_distance_m": min((r.least_distance_m for r in recs), default=None)},
        "traffic_collisions": collisions,
        "min_traffic_distance_m": least,
    }

"""Line-of-sight (LOS) guidance with PID heading and PI surge-speed loops: the baseline.

The textbook scheme (Fossen, *Handbook of Marine Craft Hydrodynamics and Motion Control*,
2011, ch. 10.3) that users of the field know:

* waypoint switching by acceptance circle: segment j → j+1 once ‖p − w_{j+1}‖ ≤ R_acc;
* lookahead-based LOS steering: ψ_d = χ_j + atan(−e/Δ), e the cross-track error of
  segment j (positive to the left), Δ the lookahead distance;
* heading autopilot as a cascade: the heading error ψ̃ = wrap(ψ_d − ψ) asks for a yaw
  rate r_d = sat(ψ̃/T_ψ, ±u/R_turn) (turn no tighter than radius R_turn), and a yaw-rate
  PI loop with damping feedforward tracks it: τ_r = d_r(r_d) + K_r (r_d − r) + K_ir ∫(r_d − r),
  d_r(r) = −(N_r + N_|r|r |r|) r, clamped anti-windup (a PID on ψ with the rate loop inside);
* surge PI with damping feedforward: τ_u = d_u(u_d) + K_pu (u_d − u) + K_iu ∫(u_d − u),
  where d_u(u) = −(X_u + X_|u|u |u| + X_uuu u²) u is the steady surge resistance;
* the desired speed is arrival-time aware (a fair comparison with PPF-ATA):
  u_d = remaining path length / remaining time to the preferred arrival, clipped to
  [0, u_max], and limited by a braking profile √(2 a_b d) near the final waypoint;
* corners: the speed demand brakes (profile √(u_c² + 2 a_b d)) to the corner speed
  u_c = r_c·R at the next acceptance circle, R the radius of the circle tangent to both
  segments there and r_c = 0.6 r_max;
* the speed demand shrinks with cos ψ̃ while the heading is far off (turn, then go);
* the hull is fully actuated (as in the thesis), so a sway loop holds v_d = 0:
  τ_v = (m − X_u̇) u r − (Y_r + Y_|r|r |r|) r − K_v v (feedforward of the turn's coupling) (without it, the strong sway–yaw coupling of the CSII model, Y_r, lets the
  hull crab at drift angles beyond the sway limit of (3.3) in every turn).

Every output saturates at the τ limits (3.3). Gains are chosen by pole placement on the
linearised yaw and surge dynamics (see :func:`default_gains`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from waterborne.control.base import ControlOutput, Leg
from waterborne.vessel.model import PSI, R, TAU_R, TAU_U, TAU_V, U, V, X, Y


def wrap(a: float) -> float:
    """Angle wrapped to (−π, π]."""
    return (a + math.pi) % (2 * math.pi) - math.pi


@dataclass
class LOSGains:
    lookahead_m: float
    lookahead_time_s: float
    acceptance_m: float
    heading_time_s: float
    turn_radius_m: float
    kp_r: float
    ki_r: float
    kp_v: float
    min_turn_rate_radps: float
    corner_rate_radps: float
    kp_u: float
    ki_u: float
    brake_mps2: float
    arrival_tol_m: float


def default_gains(params, limits, ts: float, length_m: float) -> LOSGains:
    """Pole placement on the rate loops m_r ṙ = −N_r r + τ_r and m_u u̇ = −X_u u + τ_u.

    Rate and surge loops get bandwidth 0.3/Ts (the sampling rate bounds a discrete PI);
    the heading loop is slower, T_ψ = 4 Ts. Lookahead 3 hull lengths, acceptance circle
    2 hull lengths, tightest turn radius 5 hull lengths; the sway loop is three times
    faster than the rate loops (sway–yaw coupling of CSII is strong at speed).
    """
    m_r = params.I_z - params.N_rdot
    m_u = params.m - params.X_udot
    w = 0.3 / ts
    return LOSGains(
        lookahead_m=3.0 * length_m,
        lookahead_time_s=90.0,
        acceptance_m=2.0 * length_m,
        heading_time_s=4.0 * ts,
        turn_radius_m=5.0 * length_m,
        kp_r=m_r * w,
        ki_r=m_r * w * w / 4.0,
        kp_v=(params.m - params.Y_vdot) * w,
        min_turn_rate_radps=0.3 * float(limits.nu_max[2]),
        corner_rate_radps=0.6 * float(limits.nu_max[2]),
        kp_u=m_u * w,
        ki_u=m_u * w * w / 4.0,
        brake_mps2=0.5 * float(limits.tau_max[TAU_U]) / m_u,
        arrival_tol_m=0.5 * length_m,
    )


class LOSController:
    """LOS guidance + PID autopilot for every vessel with a task (one route each)."""

    name = "los"

    def __init__(self, gains: LOSGains | None = None):
        self._gains_override = gains

    def reset(self, scenario, vessel_ids: list[str]) -> None:
        vt = scenario.vessel_type
        self.params, self.limits, self.ts = vt.params, vt.limits, float(scenario.sampling_time_s)
        self.gains = self._gains_override or default_gains(vt.params, vt.limits, self.ts, vt.length_m)
        self.legs: dict[str, Leg | None] = {vid: None for vid in vessel_ids}
        self.segment = {vid: 0 for vid in vessel_ids}
        self.int_r = {vid: 0.0 for vid in vessel_ids}
        self.int_u = {vid: 0.0 for vid in vessel_ids}
        self.done = {vid: True for vid in vessel_ids}
        self.hold_at: dict[str, np.ndarray] = {}
        for task in scenario.tasks:
            if task.vessel in vessel_ids:
                self.assign_leg(task.vessel, Leg.from_task(task))
        # cruise a little below the box so that transients and current stay inside it
        self.u_max = 0.98 * float(vt.limits.nu_max[0])

    def assign_leg(self, vessel: str, leg: Leg | None) -> None:
        """Follow ``leg`` from its first segment (``None``: no leg, no thrust)."""
        self.legs[vessel] = leg
        self.hold_at.pop(vessel, None)
        self.segment[vessel] = 0
        self.int_r[vessel] = self.int_u[vessel] = 0.0
        self.done[vessel] = leg is None

    def hold(self, vessel: str, position, heading_rad: float | None = None) -> None:
        """Keep the vessel at ``position`` (moored or waiting at a berth): a PD position loop.

        With ``heading_rad`` the vessel is also turned to that heading (at a berth: warped
        round to face its next departure while it is served).
        """
        self.legs[vessel] = None
        self.done[vessel] = True
        self.hold_at[vessel] = (np.asarray(position, dtype=float).reshape(2), heading_rad)

    def _hold_force(self, x: np.ndarray, target) -> np.ndarray:
        """Station keeping: body-frame PD on the position error; heading turned at a bounded rate."""
        g = self.gains
        pos, heading = target
        c, s = math.cos(x[PSI]), math.sin(x[PSI])
        ex, ey = pos[0] - x[X], pos[1] - x[Y]
        eu, ev = c * ex + s * ey, -s * ex + c * ey
        w = g.kp_u / (self.params.m - self.params.X_udot)
        u_min = float(self.limits.nu_min[0])
        tau = np.array([
            max(g.kp_u * (w / 2.0 * eu - x[U]), g.kp_u * (u_min - x[U])),
            g.kp_v * (w / 2.0 * ev - x[V]),
            0.0,
        ])
        r_d = 0.0
        if heading is not None:
            r_d = float(np.clip(wrap(heading - x[PSI]) / g.heading_time_s, -g.min_turn_rate_radps, g.min_turn_rate_radps))
        tau[2] = self._yaw_resistance(r_d) + g.kp_r * (r_d - x[R])
        return np.clip(tau, self.limits.tau_min, self.limits.tau_max)

    def set_reference(self, vessel: str, speed_mps: float | None = None, arrival_s: float | None = None) -> None:
        """Re-time the current leg (LOS tracks the speed; the arrival is kept for pacing without one)."""
        leg = self.legs.get(vessel)
        if leg is not None:
            if speed_mps is not None:
                leg.speed_mps = speed_mps
            if arrival_s is not None:
                leg.preferred_arrival_s = arrival_s

    def _sway_feedforward(self, u: float, r: float) -> float:
        """Sway force that holds v = 0 in a turn: the centripetal and damping coupling of (3.5),
        (m − X_u̇) u r − (Y_r + Y_|r|r |r|) r."""
        p = self.params
        return (p.m - p.X_udot) * u * r - (p.Y_r + p.Y_absr_r * abs(r)) * r

    def _yaw_resistance(self, r: float) -> float:
        p = self.params
        return -(p.N_r + p.N_absr_r * abs(r)) * r

    def _surge_resistance(self, u: float) -> float:
        p = self.params
        return -(p.X_u + p.X_absu_u * abs(u) + p.X_uuu * u * u) * u

    def step(self, t_s: float, states: dict[str, np.ndarray]) -> ControlOutput:
        g = self.gains
        out = ControlOutput(tau={}, log={}, events=[], done={})
        for vid, x in states.items():
            task = self.legs.get(vid)
            if vid in self.hold_at:
                out.tau[vid] = self._hold_force(x, self.hold_at[vid])
                out.done[vid] = True
                continue
            if task is None or t_s < task.departure_s - 1e-9 or self.done[vid]:
                out.tau[vid] = np.zeros(3)
                out.done[vid] = task is None or self.done[vid]
                continue
            route = task.route
            p = np.array([x[X], x[Y]])
            j = self.segment[vid]
            # acceptance-circle switching
            while j < route.n_segments - 1 and np.hypot(*(p - route.waypoints[j + 1])) <= g.acceptance_m:
                j += 1
                out.events.append(f"waypoint: vessel {vid} switched to segment {j}")
            self.segment[vid] = j
            w0 = route.waypoints[j]
            chi = float(route.headings[j])
            rel = p - w0
            along = math.cos(chi) * rel[0] + math.sin(chi) * rel[1]
            e = -math.sin(chi) * rel[0] + math.cos(chi) * rel[1]
            d_end = float(np.hypot(*(p - route.end)))
            if j == route.n_segments - 1 and (d_end <= g.arrival_tol_m or along >= route.segment_lengths[j]):
                self.done[vid] = True
                out.tau[vid] = np.zeros(3)
                out.done[vid] = True
                out.log[vid] = {"segment": j, "cross_track_m": e, "u_ref_mps": 0.0}
                continue
            # speed-dependent lookahead: a fixed look-ahead time at speed, at least Δ at low speed
            delta = max(g.lookahead_m, g.lookahead_time_s * x[U])
            psi_d = chi + math.atan2(-e, delta)
            psi_err = wrap(psi_d - x[PSI])
            # remaining path length along the route from the projection on segment j
            s_here = route.cumulative[j] + min(max(along, 0.0), route.segment_lengths[j])
            remaining = route.length - s_here
            if task.speed_mps is not None:
                u_d = min(self.u_max, max(task.speed_mps, 0.0))
            elif task.preferred_arrival_s is not None:
                t_left = max(task.preferred_arrival_s - t_s, self.ts)
                u_d = min(self.u_max, remaining / t_left)
            else:
                u_d = self.u_max
            u_d = min(u_d, math.sqrt(2.0 * g.brake_mps2 * max(min(d_end, remaining), 0.0)))
            # corner speed: reach the next waypoint's acceptance circle slow enough to make the
            # turn of Δχ on the circle tangent to both segments there, at the turn-rate bound
            if j + 1 < route.n_segments:
                dchi = abs(wrap(float(route.headings[j + 1]) - chi))
                if dchi > 1e-3:
                    radius = g.acceptance_m / math.tan(min(dchi, 3.0) / 2.0)
                    u_corner = max(g.corner_rate_radps * radius, 0.2 * self.u_max)
                    d_c = max(float(np.hypot(*(p - route.waypoints[j + 1]))) - g.acceptance_m, 0.0)
                    u_d = min(u_d, math.sqrt(u_corner**2 + 2.0 * g.brake_mps2 * d_c))
            # slow down while the heading is far off (turn first, then go)
            # (keeping steerage way: a little headway while turning on the spot)
            u_d = min(max(u_d * math.cos(psi_err), 0.1 * self.u_max), u_d)
            # heading -> yaw-rate demand (turn radius bound) -> yaw-rate PI with clamped integrator
            r_turn = min(max(x[U] / g.turn_radius_m, g.min_turn_rate_radps), 0.8 * float(self.limits.nu_max[2]))
            r_d = float(np.clip(psi_err / g.heading_time_s, -r_turn, r_turn))
            r_err = r_d - x[R]
            tau_r_unsat = self._yaw_resistance(r_d) + g.kp_r * r_err + g.ki_r * self.int_r[vid]
            tau_r = float(np.clip(tau_r_unsat, self.limits.tau_min[TAU_R], self.limits.tau_max[TAU_R]))
            if tau_r == tau_r_unsat:
                self.int_r[vid] += r_err * self.ts
            # surge PI + feedforward with clamped integrator
            u_err = u_d - x[U]
            tau_u_unsat = self._surge_resistance(u_d) + g.kp_u * u_err + g.ki_u * self.int_u[vid]
            tau_u = float(np.clip(tau_u_unsat, self.limits.tau_min[TAU_U], self.limits.tau_max[TAU_U]))
            # speed-limit loop: never ask for more than holding u_max needs
            tau_u = min(tau_u, self._surge_resistance(self.u_max) + g.kp_u * (self.u_max - x[U]))
            u_min = float(self.limits.nu_min[0])
            tau_u = max(tau_u, self._surge_resistance(u_min) + g.kp_u * (u_min - x[U]))
            if tau_u == tau_u_unsat:
                self.int_u[vid] += u_err * self.ts
            tau_v = float(np.clip(self._sway_feedforward(x[U], x[R]) - g.kp_v * x[V],
                                  self.limits.tau_min[TAU_V], self.limits.tau_max[TAU_V]))
            tau = np.array([tau_u, tau_v, tau_r])
            out.tau[vid] = tau
            out.done[vid] = False
            out.log[vid] = {"segment": j, "cross_track_m": e, "heading_err_rad": psi_err, "u_ref_mps": u_d}
        return out


def make_controller(scenario) -> LOSController:
    """Factory of the registry (:mod:`waterborne.control.registry`): LOS with its default gains."""
    return LOSController()

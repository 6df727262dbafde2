"""The plant side of non-cooperative traffic: each ``[[traffic]]`` vessel moved one step at a time.

* ``constant``: p(t) = p₀ + U (t − t_dep)(cos χ, sin χ), ψ = χ (a kinematic vessel);
* ``route``: the 3-DOF model (3.5) of its own hull (:func:`waterborne.scenario.traffic.traffic_hull`)
  integrated under zero-order hold (3.10) and steered by its own LOS pilot
  (:class:`waterborne.control.vessel.los.LOSController`), starting at its first waypoint under
  way at its speed demand (capped at the hull's surge limit), heading along the first leg, and
  stopping at its last waypoint (the pilot's station keeping);
* ``track``: the recorded track interpolated at t (:meth:`TrafficTrack.state_at`).

The plant hands the controllers :class:`waterborne.guidance.colregs.TrafficObservation` s: what an
AIS receiver would show (position, course and speed over ground, size, kind), and, for a
recorded track, the track itself (a "known track" prediction).
"""

from __future__ import annotations

import math
from types import SimpleNamespace

import numpy as np

from waterborne.control.base import Leg
from waterborne.control.vessel.los import LOSController
from waterborne.guidance.colregs import TrafficObservation
from waterborne.scenario.traffic import TrafficVessel, traffic_hull
from waterborne.vessel.integrate import Integrator
from waterborne.vessel.model import NX, PSI, U, V, X, Y


class TrafficPlant:
    """Every traffic vessel of a scenario, stepped with the AGVs' sampling time."""

    def __init__(self, scenario) -> None:
        self.ts = float(scenario.sampling_time_s)
        self.vessels: tuple[TrafficVessel, ...] = tuple(scenario.traffic.vessels)
        self.env = scenario.environment
        self.states: dict[str, np.ndarray] = {}
        self._plants: dict[str, Integrator] = {}
        self._pilots: dict[str, LOSController] = {}
        self._route_end: dict[str, np.ndarray] = {}
        self._departure: dict[str, float] = {}
        for tv in self.vessels:
            if tv.kind == "route":
                hull = traffic_hull(tv.length_m, scenario.vessel_type.limits, scenario.scale)
                self._plants[tv.id] = Integrator(hull.params, self.env, self.ts)
                pilot = LOSController()
                vt = SimpleNamespace(params=hull.params, limits=hull.limits, length_m=hull.length_m)
                pilot.reset(SimpleNamespace(vessel_type=vt, sampling_time_s=self.ts, tasks=()), [tv.id])
                pilot.assign_leg(tv.id, Leg(route=tv.route, departure_s=tv.departure_s, speed_mps=tv.speed_mps))
                self._pilots[tv.id] = pilot
                self._route_end[tv.id] = tv.route.end
                self._departure[tv.id] = tv.departure_s
                x0 = np.zeros(NX)
                x0[[X, Y]] = tv.route.start
                x0[PSI] = float(tv.route.headings[0])
                x0[U] = min(tv.speed_mps, 0.98 * float(hull.limits.nu_max[0]))
                self.states[tv.id] = x0
        self.t = 0.0

    def present(self, tv: TrafficVessel, t: float) -> bool:
        """On the water at t: after its departure (a track: from its first record on)."""
        if tv.kind == "track":
            return t >= float(tv.track.t_s[0]) - 1e-9
        return t >= tv.departure_s - 1e-9

    def state(self, tv: TrafficVessel, t: float) -> np.ndarray:
        """x = [x, y, ψ, u, v, r] of a traffic vessel at t (kinematic kinds: ψ = χ, u = U, v = r = 0)."""
        x = np.zeros(NX)
        if tv.kind == "constant":
            dt = max(t - tv.departure_s, 0.0)
            x[[X, Y]] = tv.start + tv.speed_mps * dt * np.array([math.cos(tv.course_rad), math.sin(tv.course_rad)])
            x[PSI], x[U] = tv.course_rad, tv.speed_mps
        elif tv.kind == "track":
            p, u, chi = tv.track.state_at(t)
            x[[X, Y]] = p
            x[PSI], x[U] = chi, u
        else:
            x = self.states[tv.id].copy()
        return x

    def observe(self, t: float) -> list[TrafficObservation]:
        """What the AGVs see at t: every traffic vessel on the water (course and speed over ground)."""
        out = []
        for tv in self.vessels:
            if not self.present(tv, t):
                continue
            x = self.state(tv, t)
            c, s = math.cos(x[PSI]), math.sin(x[PSI])
            vel = np.array([c * x[U] - s * x[V], s * x[U] + c * x[V]])
            out.append(TrafficObservation(
                id=tv.id, position=np.array([x[X], x[Y]]), velocity=vel, length_m=tv.length_m, beam_m=tv.beam_m,
                kind=tv.kind, track=tv.track if tv.kind == "track" else None, t_s=t,
            ))
        return out

    def step(self, t: float) -> None:
        """Advance the simulated (route) vessels from t to t + T_s; the others are functions of time."""
        for tid, pilot in self._pilots.items():
            if t < self._departure[tid] - 1e-9:
                continue  # not on the water yet
            x = self.states[tid]
            if pilot.done[tid] and tid not in pilot.hold_at and t >= self._departure[tid]:
                pilot.hold(tid, self._route_end[tid])  # at the end of its route: stops there
            tau = pilot.step(t, {tid: x.copy()}).tau[tid]
            self.states[tid] = self._plants[tid].step(x, np.asarray(tau, float))
        self.t = t + self.ts

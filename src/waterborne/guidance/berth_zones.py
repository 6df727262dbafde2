"""Berth zones and holding points: where a vessel waits for a berth that another one holds.

Beyond the thesis (issue 13; docs/berth_zones.md). The berth interval T of (7.13)–(7.15)
keeps two stays at a berth apart in time, not a leaving hull from an arriving one, nor a
waiting hull from the one being served. The approach protocol gives each berth

* a **zone**, the circle of radius R_z about its berth point (default D_s): at most one
  vessel holds it, from the moment it is cleared to enter until it has left the circle,
  so a hull outside every zone but its own is ≥ R_z ≥ D_s from every moored hull;
* **holding points** outside the zone, at the holding distance R_h (default 1.5 R_z) or
  further out, off the lanes: a vessel bound for a held zone keeps station at one.

Holding points not given in the scenario (``[[berths]] holding_points``) are chosen here:
candidates on rings of radius R_h, 1.25 R_h, …, 4 R_h every 5° about the berth point; a
candidate's clearance is the least of its distance to every lane reference path (both directions,
as the leg follower sails them), to its berth point and to every other berth's zone (another berth
point's distance less R_z), half its distance to the holding points chosen so far (so those are
2c apart), the distance of every chosen point to its spoke (the straight way in from it to its
berth point) and its distance to every chosen point's spoke; the first candidate (smallest ring,
then largest clearance) whose clearance reaches the lane clearance c (default 1.15 D_s) is taken,
preferring the side the berth's lanes leave by (a vessel cleared from there, or leaving from there,
does not cross the berth), else the one with the largest clearance. So two holding vessels, a
holding and a moored one, a holding and a passing one, and a holding one and one sailing in from
or between other holding points are c apart
wherever the port leaves room for it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from waterborne.guidance.lanes import LaneProfileSettings, RoundedPath

#: ring radii of the holding-point search, as multiples of the holding distance R_h
HOLDING_RINGS = (1.0, 1.25, 1.5, 2.0, 2.5, 3.0, 3.5, 4.0)
#: angular step of the holding-point search (degrees)
HOLDING_STEP_DEG = 5.0
#: holding points are this many lane clearances c apart where the port leaves room: a vessel sailing
#: in or out between two occupied ones passes both at c (with 2 D_s, berth 5's two inner points on
#: the large port day lay 221 m apart, and a hull cleared in from the outer ring between their
#: holding hulls crept at 0.04 m/s 92-100 m from them for 300 s, its obstacle rows asking 110 m)
HOLD_SPACING = 2.0


@dataclass(frozen=True)
class BerthZone:
    """One berth's zone (radius about ``position``) and its holding points, full scale SI."""

    berth: str
    position: np.ndarray
    radius_m: float
    holding_points: tuple[np.ndarray, ...]

    def inside(self, xy) -> bool:
        """Whether a hull at ``xy`` is inside the zone."""
        return bool(math.hypot(float(xy[0]) - self.position[0], float(xy[1]) - self.position[1]) < self.radius_m)

    def distance(self, xy) -> float:
        return float(math.hypot(float(xy[0]) - self.position[0], float(xy[1]) - self.position[1]))


def zone_lane_settings(scn, settings: LaneProfileSettings) -> LaneProfileSettings:
    """``settings`` with lanes that keep the lane clearance from the berth points they pass
    (``[berth_zones] lane_clearance_m``), when the protocol is on; else unchanged."""
    bz = scn.berth_zones
    if not bz.enabled or bz.clearance(scn.fleet.safety_distance_m) <= 0.0:
        return settings
    ds = scn.fleet.safety_distance_m
    return settings.clear_of([b.position for b in scn.berths.values()], bz.clearance(ds))


def zone_crossing_times(profiles, radius_m: float) -> tuple[float, float]:
    """(t_exit, t_enter): the longest time a hull takes, on any of the lane ``profiles`` (one per
    lane and direction, :class:`~waterborne.guidance.lanes.LaneProfile`) at full cruise, from rest
    at a berth until it is ``radius_m`` from the berth point, and from ``radius_m`` out until it
    stops at the berth. A berth interval T ≥ t_exit + t_enter between two vessels' stays
    (departure → next arrival) has the first out of the zone before the next comes in
    (docs/berth_zones.md)."""
    t_exit = t_enter = 0.0
    for prof in profiles:
        s, v = prof.speeds(0.0, 0.0, prof.speed_cap)
        vm = np.maximum(0.5 * (v[1:] + v[:-1]), 0.05)
        t = np.concatenate([[0.0], np.cumsum(np.diff(s) / vm)])
        xy, _ = prof.path.at(s)
        d0 = np.hypot(*(xy - prof.path.xy[0]).T)
        d1 = np.hypot(*(xy - prof.path.xy[-1]).T)
        if np.any(d0 >= radius_m):
            t_exit = max(t_exit, float(t[int(np.argmax(d0 >= radius_m))]))
        if np.any(d1 >= radius_m):
            t_enter = max(t_enter, float(t[-1] - t[len(d1) - 1 - int(np.argmax(d1[::-1] >= radius_m))]))
    return t_exit, t_enter


def zone_exit_length(profiles, radius_m: float) -> float:
    """The longest path length ell, over the lane ``profiles``, from a berth point until the hull is
    ``radius_m`` from it (out of the zone; 0 when no profile leaves the circle)."""
    ell = 0.0
    for prof in profiles:
        s = np.linspace(0.0, prof.path.length, max(int(prof.path.length / 2.0), 2))
        xy, _ = prof.path.at(s)
        d0 = np.hypot(*(xy - prof.path.xy[0]).T)
        if np.any(d0 >= radius_m):
            ell = max(ell, float(s[int(np.argmax(d0 >= radius_m))]))
    return ell


def request_distance(radius_m: float, u_mps: float, brake_mps2: float) -> float:
    """Distance to go at which a vessel at surge ``u_mps`` asks for its berth's zone: the zone
    radius plus 1.5 × its braking distance u² / (2 a_b) plus 30 m, so that a vessel not cleared can
    still stop and turn off to a holding point before the zone, and at least twice the zone radius
    (a slow vessel would otherwise ask at the zone's edge, with no room left to turn off)."""
    return max(radius_m + 1.5 * u_mps * u_mps / (2.0 * brake_mps2) + 30.0, 2.0 * radius_m)


def ask_lead_s(radius_m: float, speeds_mps, brake_mps2: float) -> float:
    """The longest time, over the cruise ``speeds_mps`` a vessel may approach at, from the point it
    asks for a zone (:func:`request_distance`) to the zone's edge: the part of the berth interval T
    that the next vessel spends asking while the one before it is still leaving."""
    return max((request_distance(radius_m, u, brake_mps2) - radius_m) / u for u in speeds_mps if u > 0.0)


def lane_paths(scn, settings: LaneProfileSettings) -> list[np.ndarray]:
    """The reference path (n, 2) of every lane in both directions, as the leg follower sails them."""
    out = []
    for (a, b), route in scn.lanes.items():
        for w in (route.waypoints, route.waypoints[::-1]):
            out.append(RoundedPath(w, settings.corner_radius_m, settings.keep_right_m, avoid_points=settings.avoid_points,
                                   clearance_m=settings.clearance_m).xy)
    return out


def _clearance(cands: np.ndarray, obstacles: np.ndarray) -> np.ndarray:
    """Least distance of each candidate (k, 2) to a set of points (n, 2)."""
    if obstacles.size == 0:
        return np.full(len(cands), np.inf)
    d = np.full(len(cands), np.inf)
    for lo in range(0, len(obstacles), 4096):  # bounded memory for long lanes
        chunk = obstacles[lo:lo + 4096]
        dd = np.hypot(cands[:, None, 0] - chunk[None, :, 0], cands[:, None, 1] - chunk[None, :, 1])
        d = np.minimum(d, dd.min(axis=1))
    return d


def berth_zones(scn, settings: LaneProfileSettings) -> dict[str, BerthZone]:
    """Every berth's zone and holding points (module docstring); ``settings`` are the lane
    settings the vessels sail by (with the berth clearance of :func:`zone_lane_settings`)."""
    bz = scn.berth_zones
    ds = float(scn.fleet.safety_distance_m)
    r_z, r_h, want = bz.radius(ds), bz.holding_distance(ds), bz.holding_clearance(ds)
    lanes = lane_paths(scn, settings)
    lane_pts = np.vstack(lanes) if lanes else np.zeros((0, 2))
    # (holding point, its berth point) of every point chosen so far, the given ones first
    spokes = [(np.asarray(h, float), np.asarray(b.position, float)) for b in scn.berths.values() for h in b.holding_points]
    angles = np.deg2rad(np.arange(0.0, 360.0, HOLDING_STEP_DEG))
    out = {}
    for bid, b in scn.berths.items():
        holds = [np.asarray(h, float) for h in b.holding_points]
        p = np.asarray(b.position, float)
        cands = _rings(p, r_h, angles)
        others = np.array([q.position for q_id, q in scn.berths.items() if q_id != bid]).reshape(-1, 2)
        # another berth's zone counts as an obstacle of its radius: a hull holding just outside it
        # sat where vessels sail in and out of that zone (berth 3's point 163 m from berth 4 on the
        # ch. 7 port: 66-81 m breaches with hulls passing on a generated 6-vessel port)
        base = np.minimum.reduce([_clearance(cands, lane_pts), _clearance(cands, p[None, :]),
                                  _clearance(cands, others) - r_z])
        ahead = (cands - p[None, :]) @ _lanes_out(scn, bid) > 0.0
        while len(holds) < bz.holding_points:
            # other holding points count at HOLD_SPACING c (a vessel passes between two at c), and the
            # way in from a holding point to its berth (its spoke) keeps c from the others both ways
            pts = np.array([h for h, _ in spokes]).reshape(-1, 2)
            score = np.minimum.reduce([base, _clearance(cands, pts) / HOLD_SPACING,
                                       _spoke_clearance(cands, p, pts), _to_spokes(cands, spokes)])
            ring = np.repeat(np.arange(len(HOLDING_RINGS)), len(angles))
            ok = score >= want
            if np.any(ok):
                first = ring[ok].min()
                pick = np.flatnonzero(ok & (ring == first))
                fore = pick[ahead[pick]]  # on the side the lanes leave by, if any
                pick = fore if fore.size else pick
                k = int(pick[np.argmax(score[pick])])
            else:
                k = int(np.argmax(score))
            holds.append(cands[k].copy())
            spokes.append((cands[k].copy(), p.copy()))
        out[bid] = BerthZone(bid, p.copy(), r_z, tuple(holds))
    return out


def _lanes_out(scn, bid: str) -> np.ndarray:
    """Mean direction in which the lanes leave berth ``bid`` (unit vector; zero without lanes)."""
    dirs = []
    for (a, b), route in scn.lanes.items():
        if bid in (a, b):
            w = route.waypoints if a == bid else route.waypoints[::-1]
            d = w[1] - w[0]
            dirs.append(d / max(float(np.hypot(*d)), 1e-9))
    if not dirs:
        return np.zeros(2)
    m = np.mean(dirs, axis=0)
    return m / max(float(np.hypot(*m)), 1e-9)


def _segment_distance(q: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Least distance of points ``q`` (..., 2) to the segments from ``a`` to ``b`` (broadcast, ..., 2)."""
    d = b - a
    den = np.maximum(np.einsum("...i,...i->...", d, d), 1e-12)
    u = np.clip(np.einsum("...i,...i->...", q - a, d) / den, 0.0, 1.0)
    return np.hypot(*np.moveaxis(a + u[..., None] * d - q, -1, 0))


def _spoke_clearance(cands: np.ndarray, p: np.ndarray, pts: np.ndarray) -> np.ndarray:
    """For each candidate (k, 2), the least distance of the points ``pts`` (n, 2) to its spoke, the
    segment from the candidate to its berth point ``p`` (the way in from there)."""
    if pts.size == 0:
        return np.full(len(cands), np.inf)
    return _segment_distance(pts[None, :, :], cands[:, None, :], p[None, None, :]).min(axis=1)


def _to_spokes(cands: np.ndarray, spokes) -> np.ndarray:
    """For each candidate (k, 2), its least distance to the spokes (holding point, berth point) chosen so far."""
    if not spokes:
        return np.full(len(cands), np.inf)
    a = np.array([h for h, _ in spokes])[None, :, :]
    b = np.array([q for _, q in spokes])[None, :, :]
    return _segment_distance(cands[:, None, :], a, b).min(axis=1)


def _rings(p: np.ndarray, r_h: float, angles: np.ndarray) -> np.ndarray:
    """Candidate holding points: rings ``HOLDING_RINGS`` × ``r_h`` about ``p``, (rings × angles, 2)."""
    r = np.repeat(np.asarray(HOLDING_RINGS) * r_h, len(angles))
    a = np.tile(angles, len(HOLDING_RINGS))
    return np.column_stack([p[0] + r * np.cos(a), p[1] + r * np.sin(a)])

"""Lanes as a hull sails them: rounded corners, the admissible speed along them, their times.

The ch. 7 lanes are polylines with corners of up to 116° between short berth spurs and
fairway pieces. :class:`RoundedPath` rounds every corner with a circular arc tangent to both
segments and (optionally) moves the path to starboard away from the berths;
:class:`LaneProfile` is the admissible reference speed along it,

    v_lim(s) = min(u_cap, r_turn/|κ(s)|, √(v_f² + 2 a_b (L − s)))   (propagated backwards),

and the time a hull takes on it from a start (s0, u0) at a cruise speed v_c. The leg
follower of ch. 7 tracks this profile (:mod:`waterborne.control.fleet.leg_follower`); the schedule
reads each lane's time loss against d / v_c from it (:mod:`waterborne.schedule.travel_times`)
— neither needs the other. :class:`LaneProfileSettings` holds the profile's limits, derived
once from the hull (:meth:`LaneProfileSettings.for_hull`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

#: sample spacing of the rounded reference path (metres)
PATH_DS_M = 2.0
#: how fast the starboard offset may return after a berth it keeps clear of (metres per metre)
CLEARANCE_TAPER = 0.15
#: ... and after a stationary hull it passes (a manoeuvre while the hull is there: steeper, ~19°)
OBSTACLE_TAPER = 0.35
#: half width (samples) of the moving average that rounds the cut where a loop was taken out of a path
UNTANGLE_HALF = 10

def _untangled(xy: np.ndarray, along: np.ndarray) -> np.ndarray:
    """The offset path ``xy`` without its loops: an offset to the inside of a corner larger than the
    corner's radius runs the path backwards (a swallowtail), where the turn-rate bound of the speed
    profile stops a vessel. Samples that do not advance along the centre line's direction ``along``
    past the last one kept are dropped, and the samples kept are averaged over ±``UNTANGLE_HALF``
    neighbours (the ends stay), which rounds the corner that the cut leaves. A path without a loop
    is returned as it is."""
    if not np.any(np.einsum("ij,ij->i", np.diff(xy, axis=0), along[1:]) <= 0.0):
        return xy
    keep = [0]
    for j in range(1, len(xy)):
        if float((xy[j] - xy[keep[-1]]) @ along[j]) > 0.0:
            keep.append(j)
    pts = xy[keep]
    h = UNTANGLE_HALF
    if len(pts) > 2 * h + 2:
        win = np.ones(2 * h + 1) / (2 * h + 1)
        inner = np.column_stack([np.convolve(np.pad(pts[:, i], h, mode="edge"), win, mode="valid") for i in range(2)])
        inner[0], inner[-1] = pts[0], pts[-1]
        pts = inner
    return pts


class RoundedPath:
    """A polyline whose corners are rounded by tangent circular arcs, sampled every ~2 m.

    For a corner of deflection Δχ between segments of lengths l₁, l₂ the tangent length is
    t = min(R tan(Δχ/2), f₁ l₁, f₂ l₂) (f = 0.5 on segments shared by two corners, 0.9 on
    the first/last segment) and the arc radius R' = t / tan(Δχ/2); curvature κ = ±1/R' on
    the arc, 0 on the straights. Arc length s is measured along the rounded path. With
    ``keep_right_m`` the path is moved to starboard away from the berths (see the code).
    """

    def __init__(self, waypoints: np.ndarray, radius_m: float, keep_right_m: float = 0.0, ramp_m: float = 300.0,
                 avoid_points=(), clearance_m: float = 0.0, obstacles=(), obstacle_clearance_m: float = 0.0) -> None:
        w = _merge_collinear(np.asarray(waypoints, float).reshape(-1, 2))
        self.waypoints = w
        d = np.diff(w, axis=0)
        seg = np.hypot(d[:, 0], d[:, 1])
        dirs = d / seg[:, None]
        n = len(seg)
        tan_len = np.zeros(n + 1)  # tangent length at waypoint j (0 at the ends)
        defl = np.zeros(n + 1)
        for j in range(1, n):
            a = math.atan2(dirs[j - 1, 0] * dirs[j, 1] - dirs[j - 1, 1] * dirs[j, 0], float(dirs[j - 1] @ dirs[j]))
            defl[j] = a
            f1 = 0.9 if j - 1 == 0 else 0.5
            f2 = 0.9 if j == n - 1 else 0.5
            tan_len[j] = min(radius_m * math.tan(min(abs(a), 3.0) / 2.0), f1 * seg[j - 1], f2 * seg[j])
        pts, kap = [w[0][None, :]], [np.zeros(1)]
        for j in range(n):
            p0 = w[j] + tan_len[j] * dirs[j]
            p1 = w[j + 1] - tan_len[j + 1] * dirs[j]
            ln = float(np.hypot(*(p1 - p0)))
            if ln > 1e-6:  # two corners may use up a segment between them
                k = max(int(math.ceil(ln / PATH_DS_M)), 1)
                tt = np.linspace(0.0, 1.0, k + 1)[1:]
                pts.append(p0 + tt[:, None] * (p1 - p0))
                kap.append(np.zeros(k))
            if j + 1 < n and tan_len[j + 1] > 1e-6:
                a = defl[j + 1]
                R = tan_len[j + 1] / math.tan(abs(a) / 2.0)
                sign = 1.0 if a > 0 else -1.0
                h0 = math.atan2(dirs[j, 1], dirs[j, 0])
                centre = p1 + sign * R * np.array([-math.sin(h0), math.cos(h0)])
                arc = R * abs(a)
                k = max(int(math.ceil(arc / PATH_DS_M)), 2)
                ang = h0 + sign * np.linspace(0.0, abs(a), k + 1)[1:]
                pts.append(centre + sign * R * np.column_stack([np.sin(ang), -np.cos(ang)]))
                kap.append(np.full(k, sign / R))
        self.xy = np.vstack(pts)
        self.curvature = np.concatenate(kap)
        self._arc_length()
        #: the rounded centre line, before any starboard offset
        self.centre = self.xy.copy()
        obstacles = [np.asarray(p, float).reshape(2) for p in obstacles] if obstacle_clearance_m > 0.0 else []
        if (keep_right_m > 0.0 or obstacles) and self.length > 0.0:
            # keep to starboard (COLREG rule 9, narrow channels): shift the path to the right
            # by d(s) = d_r sin²(π/2 · min(1, (δ(s) − 45 m)⁺/L_r)), L_r = ramp_m, δ the distance
            # to the nearer berth, zero at both berths, then averaged over ±20 samples, so that
            # two vessels meeting head-on on one lane pass 2 d_r apart
            dist = np.minimum(self.s, self.length - self.s)
            # ... and zero around right turns tighter than 2 d_r (the shift is to their inside)
            tight = self.s[(self.curvature < 0) & (np.abs(self.curvature) > 0.5 / keep_right_m)]
            if tight.size:
                j = np.clip(np.searchsorted(tight, self.s), 1, tight.size - 1) if tight.size > 1 else np.zeros(len(self.s), int)
                near = np.abs(self.s - tight[j])
                if tight.size > 1:
                    near = np.minimum(near, np.abs(self.s - tight[j - 1]))
                dist = np.minimum(dist, np.maximum(near - 20.0, 0.0))
            # (zero within 45 m of a berth, so that the ±20-sample average below is zero there too)
            ramp = np.clip((dist - 45.0) / max(ramp_m, 1e-9), 0.0, 1.0)
            off = keep_right_m * np.sin(0.5 * np.pi * ramp) ** 2
            win = np.ones(41) / 41.0  # ±40 m moving average: no kink where a ramp starts
            off = np.convolve(np.pad(off, 20, mode="edge"), win, mode="valid")
            off = self._clear_of(off, avoid_points, clearance_m)
            # stationary hulls beside the lane (moored, holding): passed on the far side, either way
            off = self._clear_of(off, obstacles, obstacle_clearance_m, cross=True)
            right = np.column_stack([np.sin(self.heading), -np.cos(self.heading)])
            along = np.column_stack([np.cos(self.heading), np.sin(self.heading)])
            self.xy = _untangled(self.xy + off[:, None] * right, along)
            self._arc_length()
            # curvature of the shifted path dψ/ds, smoothed over ±5 samples
            k = np.gradient(self.heading, self.s)
            w = np.ones(11) / 11.0
            self.curvature = np.convolve(np.pad(k, 5, mode="edge"), w, mode="valid")

    def _clear_of(self, off: np.ndarray, points, clearance_m: float, cross: bool = False) -> np.ndarray:
        """The starboard offset ``off`` (per sample) bounded so that the path keeps ``clearance_m``
        from the points of ``points`` that it does not start or end at.

        ``cross=False`` (berth points a lane passes, ``[berth_zones] lane_clearance_m``): only
        reduced where it would bring the path within the clearance of a point on the starboard
        side — there the path keeps to the centre line, or as far to starboard as leaves the
        clearance; it never moves towards a berth, nor beyond the keep-right offset, so the lane
        lengths (and the schedule's times) hardly change. For a point at (along a, right l > 0)
        of sample j with |a| < c: o_j ≤ max(l − √(c² − a²), 0).

        ``cross=True`` (hulls moored or holding beside the lane, the leg follower's obstacles):
        the path passes each point on the side of the centre line away from it, across the
        centre line if need be: o_j ≤ l − √(c² − a²) for a point on the right, o_j ≥ l + √(c² − a²)
        for one on the left; squeezed between two, midway. Where the point lies within c of a
        sample sideways (|l| < c), the side is one per point, the side of the centre line's nearest
        sample it lies on: near a corner the point lies to the right of some samples and to the
        left of others, and a side per sample squeezed the path between the point and itself,
        through it (a hull holding 12 m from a corner of a route was passed at 27 m with a
        clearance of 130 m asked); farther sideways, the side it lies on of that sample. An offset that large to the inside of a corner
        makes a loop, which :func:`_untangled` takes out. The path reaches its end on the centre
        line: within c / ``OBSTACLE_TAPER`` of the end the bounds give way to |o_j| ≤
        ``OBSTACLE_TAPER`` · (distance to the end), so a hull holding beside a berth's approach is
        passed as near as that allows (the QP's obstacle rows keep the distance there) rather than
        the path ending beside the berth (a vessel bound for berth 1, with three hulls holding 150 m
        round it, had its path end 350 m from the berth). Its start may lie off the vessel (the
        tracking MPC steers onto it from where the vessel is), except beside a hull within c of
        the start, which the path leaves at the taper too (a vessel that sets off beside a hull
        cannot put the clearance between them at once).

        The bounds taper at ``CLEARANCE_TAPER`` (``OBSTACLE_TAPER`` for hulls) per metre either side (the path leaves and
        rejoins its offset gently: a sharp S-bend has a curvature the turn rate limits the speed
        on); the offset is bounded, averaged over ±20 samples (no kinks) and bounded again.
        """
        pts = [np.asarray(p, float) for p in points]
        ends = (self.xy[0], self.xy[-1])
        pts = [p for p in pts if min(np.hypot(*(p - e)) for e in ends) > 1.0]
        if clearance_m <= 0.0 or not pts:
            return off
        t = np.column_stack([np.cos(self.heading), np.sin(self.heading)])
        n = np.column_stack([np.sin(self.heading), -np.cos(self.heading)])
        lo = np.full(len(off), -np.inf)
        hi = np.full(len(off), np.inf)
        for p in pts:
            rel = p[None, :] - self.xy
            a, lat = np.einsum("ij,ij->i", rel, t), np.einsum("ij,ij->i", rel, n)
            half = np.sqrt(np.maximum(clearance_m**2 - a**2, 0.0))
            near = np.abs(a) < clearance_m
            if cross:  # inside the clearance band, one side per point: the nearest sample's
                on_right = bool(lat[int(np.argmin(rel[:, 0] ** 2 + rel[:, 1] ** 2))] > 0.0)
                right = np.where(np.abs(lat) < clearance_m, on_right, lat > 0.0)
                # a hull the vessel sets off beside (within c of the start) is left at the taper
                give = OBSTACLE_TAPER * self.s if np.hypot(*(p - self.xy[0])) < clearance_m else np.inf
                hi = np.where(near & right, np.minimum(hi, np.maximum(lat - half, -give)), hi)
                lo = np.where(near & ~right, np.maximum(lo, np.minimum(lat + half, give)), lo)
            else:
                hi = np.where(near & (lat > 0.0), np.minimum(hi, np.maximum(lat - half, 0.0)), hi)
        ds = np.diff(self.s) * (OBSTACLE_TAPER if cross else CLEARANCE_TAPER)
        if cross:  # the path ends on the centre line (at the berth, the holding point), rejoining it at the taper
            reach = OBSTACLE_TAPER * (self.length - self.s)
            hi, lo = np.maximum(hi, -reach), np.minimum(lo, reach)
        for j in range(1, len(hi)):  # forward taper, then backward
            hi[j] = min(hi[j], hi[j - 1] + ds[j - 1])
            lo[j] = max(lo[j], lo[j - 1] - ds[j - 1])
        for j in range(len(hi) - 2, -1, -1):
            hi[j] = min(hi[j], hi[j + 1] + ds[j])
            lo[j] = max(lo[j], lo[j + 1] - ds[j])
        squeezed = lo > hi
        mid = 0.5 * (np.where(squeezed, lo, 0.0) + np.where(squeezed, hi, 0.0))

        def bound(o: np.ndarray) -> np.ndarray:
            return np.where(squeezed, mid, np.clip(o, lo, np.where(squeezed, lo, hi)))

        win = np.ones(41) / 41.0
        o = np.convolve(np.pad(bound(off), 20, mode="edge"), win, mode="valid")
        return bound(o)

    def _arc_length(self) -> None:
        dd = np.diff(self.xy, axis=0)
        step = np.hypot(dd[:, 0], dd[:, 1])
        keep = np.concatenate([[True], step > 1e-9])
        if not np.all(keep):
            self.xy, self.curvature = self.xy[keep], self.curvature[keep]
            dd = np.diff(self.xy, axis=0)
            step = np.hypot(dd[:, 0], dd[:, 1])
        self.s = np.concatenate([[0.0], np.cumsum(step)])
        self.length = float(self.s[-1])
        hd = np.arctan2(dd[:, 1], dd[:, 0])
        self.heading = np.unwrap(np.concatenate([hd[:1], hd]))  # heading of the piece ending at sample j

    def project(self, p: np.ndarray, s_lo: float, s_hi: float) -> float:
        """Arc length of the nearest sample to ``p`` with s in [s_lo, s_hi] (a window keeps the
        projection on the current part of the lane where spurs and fairway run close)."""
        i0 = int(np.searchsorted(self.s, max(s_lo, 0.0), side="left"))
        i1 = int(np.searchsorted(self.s, min(s_hi, self.length), side="right"))
        i0 = min(i0, len(self.s) - 1)
        i1 = max(i1, i0 + 1)
        q = self.xy[i0:i1]
        j = int(np.argmin((q[:, 0] - p[0]) ** 2 + (q[:, 1] - p[1]) ** 2))
        return float(self.s[i0 + j])

    def at(self, s: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Points (n, 2) and path headings (n,) at arc lengths ``s`` (linear interpolation)."""
        s = np.clip(np.asarray(s, float), 0.0, self.length)
        x = np.interp(s, self.s, self.xy[:, 0])
        y = np.interp(s, self.s, self.xy[:, 1])
        return np.column_stack([x, y]), np.interp(s, self.s, self.heading)


def _merge_collinear(w: np.ndarray, tol_rad: float = 1e-2) -> np.ndarray:
    """Drop interior waypoints where the route does not turn (fairway junction feet)."""
    keep = [w[0]]
    for j in range(1, len(w) - 1):
        a, b = w[j] - keep[-1], w[j + 1] - w[j]
        if np.hypot(*a) < 1e-9:
            continue
        ang = abs(math.atan2(a[0] * b[1] - a[1] * b[0], float(a @ b)))
        if ang > tol_rad:
            keep.append(w[j])
    keep.append(w[-1])
    return np.asarray(keep)


class LaneProfile:
    """The admissible reference speed along one lane and the time it takes to sail.

    v_lim(s) = min(u_cap, r_turn/|κ(s)|, √(v_f² + 2 a_b (L − s)), …) on the rounded path,
    propagated backwards with the braking deceleration a_b from v_f at the berth; a cruise
    speed v_c and a start (s0, u0) give the profile min(v_c, v_lim(s), √(u0² + 2 a_a (s − s0)))
    and its time to go ∫ ds / v (trapezoidal in 1/v). The leg follower tracks this profile;
    the schedule reads its time loss against d / v_c (:func:`waterborne.schedule.travel_times.lane_time_loss`).
    """

    def __init__(self, waypoints: np.ndarray, *, speed_cap_mps: float, brake_mps2: float, accel_mps2: float,
                 turn_rate_radps: float, corner_radius_m: float, keep_right_m: float = 0.0,
                 final_speed_mps: float = 0.3, avoid_points=(), clearance_m: float = 0.0, obstacles=(),
                 obstacle_clearance_m: float = 0.0) -> None:
        self.path = RoundedPath(waypoints, corner_radius_m, keep_right_m, avoid_points=avoid_points,
                                clearance_m=clearance_m, obstacles=obstacles, obstacle_clearance_m=obstacle_clearance_m)
        self.speed_cap, self.brake, self.accel = float(speed_cap_mps), float(brake_mps2), float(accel_mps2)
        self.turn_rate, self.v_final = float(turn_rate_radps), float(final_speed_mps)
        kap = np.abs(self.path.curvature)
        v = np.minimum(self.speed_cap, np.where(kap > 1e-9, self.turn_rate / np.maximum(kap, 1e-9), np.inf))
        v[-1] = min(v[-1], self.v_final)
        ds = np.diff(self.path.s)
        for j in range(len(v) - 2, -1, -1):
            v[j] = min(v[j], math.sqrt(v[j + 1] ** 2 + 2.0 * self.brake * ds[j]))
        self.v_lim = v

    def speeds(self, s0: float, u0: float, v_c: float) -> tuple[np.ndarray, np.ndarray]:
        """Speeds on the samples from s0 on: min(v_c, v_lim, √(u0² + 2 a_a (s − s0)))."""
        j0 = int(np.searchsorted(self.path.s, s0, side="right"))
        s = np.concatenate([[s0], self.path.s[j0:]])
        vl = np.concatenate([[np.interp(s0, self.path.s, self.v_lim)], self.v_lim[j0:]])
        acc = np.sqrt(max(u0, 0.0) ** 2 + 2.0 * self.accel * (s - s0))
        return s, np.minimum(np.minimum(vl, v_c), acc)

    def time_to_go(self, s0: float, u0: float, v_c: float) -> float:
        """Time to sail the rest of the path from (s0, u0) with cruise speed v_c."""
        s, v = self.speeds(s0, u0, v_c)
        if len(s) < 2:
            return 0.0
        vm = np.maximum(0.5 * (v[1:] + v[:-1]), 0.05)
        return float(np.sum(np.diff(s) / vm))


@dataclass(frozen=True)
class LaneProfileSettings:
    """The limits of a :class:`LaneProfile`: cruise cap, ramps, turn rate, corner radius,
    starboard offset and the speed at the berth (full scale SI)."""

    speed_cap_mps: float
    brake_mps2: float
    accel_mps2: float
    turn_rate_radps: float
    corner_radius_m: float = 150.0
    keep_right_m: float = 0.0
    final_speed_mps: float = 0.3
    #: points the lanes keep ``clearance_m`` from where they do not start or end there (the
    #: berth points: a moored hull is an obstacle to a passing one)
    avoid_points: tuple = ()
    clearance_m: float = 0.0

    def clear_of(self, points, clearance_m: float) -> "LaneProfileSettings":
        """These settings with lanes that keep ``clearance_m`` from ``points`` (:meth:`RoundedPath._clear_of`)."""
        return replace(self, avoid_points=tuple(tuple(float(c) for c in np.asarray(p, float).reshape(2)) for p in points),
                       clearance_m=float(clearance_m))

    @classmethod
    def for_hull(cls, params, limits, safety_distance_m: float, *, brake_fraction: float = 0.9,
                 accel_fraction: float = 0.75, turn_rate_fraction: float = 0.9, speed_cap_fraction: float = 0.97,
                 corner_radius_m: float = 150.0, keep_right_fraction: float = 0.6,
                 final_speed_mps: float = 0.3) -> "LaneProfileSettings":
        """The profile of the ch. 7 leg follower for a hull with ``params`` and box ``limits`` (3.3).

        Braking and accelerating ramps at 90 % / 75 % of what the surge force limit gives the
        empty hull, a_max = τ_u,max / m_u. Braking has the resistance R(u) = −(X_u + X_|u|u |u| +
        X_uuu u²) u on its side, so full astern force decelerates by (τ_max + R(u)) / m_u > a_max
        even with 4 TEU (+1.2 % mass) on board; 0.9 a_max leaves the MPC 10 % to correct (with
        0.6 a_max the lane-profile MILP of Table 7.1 has no schedule without delay: request 7 is
        6.3 s late, ``bench/bench_milp_lanes.py``). Near top speed the hull cannot accelerate at
        75 % (R(u) takes most of the force), but a reference that runs ahead of it makes the MPC
        push harder: with ramps from the resistance every ch. 7 leg took 5–40 s longer. The
        turn rate is 0.9 r_max, the cruise cap 0.97 u_max, and the lanes are moved 0.6 D_s to
        starboard (head-on pairs pass 1.2 D_s apart, COLREG rule 9).
        """
        m_u = params.m - params.X_udot
        a_max = float(limits.tau_max[0]) / m_u
        return cls(
            speed_cap_mps=speed_cap_fraction * float(limits.nu_max[0]),
            brake_mps2=brake_fraction * a_max,
            accel_mps2=accel_fraction * a_max,
            turn_rate_radps=turn_rate_fraction * float(limits.nu_max[2]),
            corner_radius_m=float(corner_radius_m),
            keep_right_m=keep_right_fraction * float(safety_distance_m),
            final_speed_mps=float(final_speed_mps),
        )

    def profile(self, waypoints) -> "LaneProfile":
        """The reference speed profile of the lane through ``waypoints`` (from rest to rest)."""
        return LaneProfile(np.asarray(waypoints, float), speed_cap_mps=self.speed_cap_mps, brake_mps2=self.brake_mps2,
                           accel_mps2=self.accel_mps2, turn_rate_radps=self.turn_rate_radps,
                           corner_radius_m=self.corner_radius_m, keep_right_m=self.keep_right_m,
                           final_speed_mps=self.final_speed_mps, avoid_points=self.avoid_points,
                           clearance_m=self.clearance_m)

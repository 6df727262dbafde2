"""Non-cooperative traffic of a scenario: the ``[[traffic]]`` entries and the ``[colregs]`` table.

A traffic vessel shares the water with the waterborne AGVs but neither shares its plan nor
yields to an optimiser (thesis 8.2.1, "coordination between waterborne AGVs and manned
marine vehicles"). Three kinds (docs/traffic.md):

* ``constant``: a constant course over ground and speed from a start position, ṗ = U (cos χ, sin χ);
* ``route``: a waypoint polyline sailed by its own line-of-sight pilot
  (:mod:`waterborne.control.vessel.los`) on a hull of its own length (the CSII model Froude
  scaled to ``length_m``, :func:`traffic_hull`);
* ``track``: a recorded track (AIS-like CSV: ``t_s``, ``x_m``/``y_m`` or ``lat_deg``/``lon_deg``,
  ``sog_mps`` or ``sog_kn``, ``cog_deg``) replayed and interpolated in time.

Everything here is full scale SI in the scenario's local east/north frame; angles are radians
from east, counter-clockwise (the file's ``course_deg`` and a track's ``cog_deg`` are nautical:
degrees clockwise from north, as AIS gives them, χ = π/2 − cog).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

import numpy as np

from waterborne.port import Route
from waterborne.vessel.params import CYBERSHIP_II, Limits, VesselParams
from waterborne.vessel.scaling import FroudeScale

TRAFFIC_KINDS = ("constant", "route", "track")


def nautical_to_math(cog_deg):
    """Course over ground, degrees clockwise from north (AIS) → radians from east, counter-clockwise."""
    return np.radians(90.0 - np.asarray(cog_deg, dtype=float))


def math_to_nautical(chi_rad):
    """Radians from east, counter-clockwise → degrees clockwise from north in [0, 360)."""
    return np.mod(90.0 - np.degrees(np.asarray(chi_rad, dtype=float)), 360.0)


@dataclass(frozen=True, eq=False)
class TrafficTrack:
    """A recorded track: times (n,), positions (n, 2), speed over ground (n,) m/s, course over ground (n,) rad."""

    t_s: np.ndarray
    xy: np.ndarray
    sog_mps: np.ndarray
    cog_rad: np.ndarray

    def state_at(self, t: float) -> tuple[np.ndarray, float, float]:
        """(position, speed, course) at time ``t``, linear interpolation between records.

        Positions are interpolated linearly; the course by the shortest turn between two
        records; before the first record the vessel is held at it, after the last one it
        sails on at the last speed and course (dead reckoning, as a plotter extrapolates AIS).
        """
        ts = self.t_s
        if t <= ts[0]:
            return self.xy[0].copy(), float(self.sog_mps[0]), float(self.cog_rad[0])
        if t >= ts[-1]:
            chi, u = float(self.cog_rad[-1]), float(self.sog_mps[-1])
            dt = t - ts[-1]
            return self.xy[-1] + u * dt * np.array([math.cos(chi), math.sin(chi)]), u, chi
        j = int(np.searchsorted(ts, t, side="right") - 1)
        a = (t - ts[j]) / (ts[j + 1] - ts[j])
        p = (1 - a) * self.xy[j] + a * self.xy[j + 1]
        u = (1 - a) * self.sog_mps[j] + a * self.sog_mps[j + 1]
        d = (self.cog_rad[j + 1] - self.cog_rad[j] + math.pi) % (2 * math.pi) - math.pi
        return p, float(u), float(self.cog_rad[j] + a * d)


@dataclass(frozen=True, eq=False)
class TrafficVessel:
    """One non-cooperative vessel (``[[traffic]]`` entry).

    ``kind`` "constant": ``start``, ``course_rad``, ``speed_mps``; "route": ``route`` and
    ``speed_mps`` (the pilot's speed demand); "track": ``track``. ``departure_s``: before it the
    vessel is not on the water (constant and route kinds). ``length_m``/``beam_m`` size its hull
    and its ship domain (:class:`ColregsSettings`).
    """

    id: str
    kind: str
    length_m: float
    beam_m: float
    speed_mps: float = 0.0
    start: np.ndarray | None = None
    course_rad: float = 0.0
    route: Route | None = None
    track: TrafficTrack | None = None
    departure_s: float = 0.0
    source: str = "scenario"

    def __post_init__(self) -> None:
        if self.kind not in TRAFFIC_KINDS:
            raise ValueError(f"traffic kind must be one of {TRAFFIC_KINDS}, got {self.kind!r}")
        if not (self.length_m > 0 and self.beam_m > 0):
            raise ValueError(f"traffic vessel {self.id!r}: length and beam must be positive")
        need = {"constant": self.start is not None, "route": self.route is not None, "track": self.track is not None}
        if not need[self.kind]:
            raise ValueError(f"traffic vessel {self.id!r} of kind {self.kind!r} lacks its {dict(constant='start', route='route', track='track')[self.kind]}")


@dataclass(frozen=True)
class ColregsSettings:
    """The ``[colregs]`` table: prediction, ship domain and the COLREGs thresholds (docs/traffic.md).

    Defaults (our choices, stated once here):

    * ``domain_m``: the ship domain, a circle about the traffic vessel's centre that the
      own-ship centre must keep out of; None → L_own + L_traffic (one hull length of each
      between the centres, about three times the distance at which two hulls touch end on);
    * ``collision_m``: None → (L_own + L_traffic)/2, the distance counted as a collision;
    * ``uncertainty_growth_mps``: the prediction's position uncertainty grows by this much per
      second of look-ahead, D(i) = D_domain + g·i·T_s (the domain widens along the horizon);
    * ``action_range_m``: an encounter is acted on (give-way) when the traffic vessel is within
      this range and its closest point of approach under constant velocity is inside the domain;
    * ``stand_on_last_tcpa_s``, ``stand_on_last_range_m``: a stand-on own-ship keeps its course
      and speed (rule 17(a)(i)) until the predicted CPA is still inside the domain with less than
      this time to go or the range below this (None → 3 D_domain: a slow overtaker is close long
      before its TCPA is short); the give-way vessel has then not acted (17(a)(ii)/(b)) and
      own-ship avoids as well;
    * ``starboard_bias_deg``: the linearised distance row's normal is turned by up to this
      angle counter-clockwise for a give-way own-ship, which makes the convex QP pass the
      traffic on the side that a turn to starboard gives (rules 14, 15, 16);
    * ``head_on_deg``: relative bearing and reciprocal-course window of rule 14 (±6° in the
      thesis-free practice; we take 6°); ``overtaking_deg``: more than 22.5° abaft the beam,
      i.e. relative bearings beyond 112.5° (rule 13);
    * ``clear_range_m``: an encounter ends when the range opens (TCPA < 0) beyond this range;
    * ``max_traffic_slots``: traffic vessels the QP holds rows for (nearest first).
    """

    domain_m: float | None = None
    collision_m: float | None = None
    uncertainty_growth_mps: float = 0.05
    action_range_m: float = 1500.0
    stand_on_last_tcpa_s: float = 150.0
    stand_on_last_range_m: float | None = None
    starboard_bias_deg: float = 60.0
    head_on_deg: float = 6.0
    overtaking_deg: float = 112.5
    clear_range_m: float | None = None
    max_traffic_slots: int = 4
    enabled: bool = True

    def __post_init__(self) -> None:
        for k in ("domain_m", "collision_m", "clear_range_m", "stand_on_last_range_m"):
            v = getattr(self, k)
            if v is not None and not v > 0:
                raise ValueError(f"colregs.{k} must be positive, got {v}")
        if not self.action_range_m > 0:
            raise ValueError(f"colregs.action_range_m must be positive, got {self.action_range_m}")
        if not 0 <= self.head_on_deg < 45:
            raise ValueError(f"colregs.head_on_deg must be in [0, 45), got {self.head_on_deg}")
        if not 90 <= self.overtaking_deg < 180:
            raise ValueError(f"colregs.overtaking_deg must be in [90, 180), got {self.overtaking_deg}")
        if self.max_traffic_slots < 1:
            raise ValueError(f"colregs.max_traffic_slots must be >= 1, got {self.max_traffic_slots}")

    def domain(self, own_length_m: float, traffic_length_m: float) -> float:
        """The ship domain radius D_domain (m) between an own-ship and a traffic vessel."""
        return float(self.domain_m) if self.domain_m is not None else float(own_length_m + traffic_length_m)

    def collision(self, own_length_m: float, traffic_length_m: float) -> float:
        """The centre distance counted as a collision (m)."""
        return float(self.collision_m) if self.collision_m is not None else 0.5 * float(own_length_m + traffic_length_m)

    def stand_on_range(self, own_length_m: float, traffic_length_m: float) -> float:
        """The range below which a stand-on own-ship acts when the CPA is still inside the domain (m)."""
        if self.stand_on_last_range_m is not None:
            return float(self.stand_on_last_range_m)
        return 3.0 * self.domain(own_length_m, traffic_length_m)

    def clear_range(self, own_length_m: float, traffic_length_m: float) -> float:
        return float(self.clear_range_m) if self.clear_range_m is not None else 1.5 * self.domain(own_length_m, traffic_length_m)


#: The keys of ``[colregs]`` (the loader reads these, docs/traffic.md lists them).
COLREGS_KEYS = tuple(f for f in ColregsSettings.__dataclass_fields__)


@dataclass(frozen=True)
class TrafficHull:
    """A traffic vessel's own hull for the route kind: parameters and limits at its length."""

    params: VesselParams
    limits: Limits
    length_m: float


def traffic_hull(length_m: float, agv_limits: Limits, agv_scale: FroudeScale) -> TrafficHull:
    """The CSII model Froude-scaled to a hull of ``length_m`` (λ_t = length / L_model).

    The limits (3.3) are the AGV's limits taken back to model scale through the scenario's
    scale and forward to the traffic hull's scale, so that the hull is the same ship at its size.
    """
    lam = float(length_m) / float(CYBERSHIP_II.length)
    sc = FroudeScale(lam=lam, density_ratio=agv_scale.density_ratio)
    params = replace(CYBERSHIP_II.to_full_scale(sc), length=float(length_m))
    fac_nu = np.array([sc.factor(q) / agv_scale.factor(q) for q in ("speed", "speed", "yaw_rate")])
    fac_tau = np.array([sc.factor(q) / agv_scale.factor(q) for q in ("force", "force", "moment")])
    lim = Limits(agv_limits.nu_min * fac_nu, agv_limits.nu_max * fac_nu, agv_limits.tau_min * fac_tau, agv_limits.tau_max * fac_tau)
    return TrafficHull(params, lim, float(length_m))


@dataclass(frozen=True)
class TrafficSetup:
    """What a scenario says about traffic: the vessels and the rules settings."""

    vessels: tuple[TrafficVessel, ...] = ()
    colregs: ColregsSettings = field(default_factory=ColregsSettings)

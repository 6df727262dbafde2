"""COLREGs geometry: traffic prediction, closest point of approach, encounter classes, roles.

What an own-ship (a waterborne AGV) needs to know about a non-cooperative vessel, all
full scale SI in the local east/north frame, angles in radians from east counter-clockwise
unless a name says ``_deg``:

* prediction (:func:`predict`): constant velocity, r_q(t + τ) = r_q(t) + v_q τ, or the known
  track when the vessel replays one; the ship domain grows with the look-ahead,
  D(τ) = D_domain + g τ (``uncertainty_growth_mps`` g);
* closest point of approach (:func:`cpa`): with relative position Δr = r_q − r_o and relative
  velocity Δv = v_q − v_o, TCPA = −Δr·Δv/‖Δv‖² and DCPA = ‖Δr + TCPA Δv‖ (TCPA = 0 when
  ‖Δv‖ = 0);
* relative bearing (:func:`relative_bearing_deg`): the bearing of the other vessel from the
  bow, degrees clockwise in [0, 360) (starboard 0–180), as a bridge watch reads it;
* encounter classes (:func:`classify`), rules 13–15 of the COLREGs:

  - rule 13, overtaking: a vessel coming up from more than 22.5° abaft the other's beam
    (relative bearing of the overtaker from the overtaken in (112.5°, 247.5°)); the
    overtaking vessel keeps out of the way: own-ship ``overtaking`` (give-way) or
    ``overtaken`` (stand-on);
  - rule 14, head-on: each sees the other ahead (relative bearing within ±θ₁₄) on reciprocal
    courses (course difference within 180° ± θ₁₄): both alter to starboard, ``head-on``;
  - rule 15, crossing: the vessel that has the other on her starboard side keeps out of the
    way (``crossing-give-way``), the other stands on (``crossing-stand-on``, rule 17);

  checked in the order 13, 14, 15 (an overtaking vessel stays one, rule 13(d));
* roles: give-way (rules 15, 16: early and substantial action, to starboard), stand-on
  (rule 17(a)(i): keep course and speed; 17(a)(ii)/(b): act once the give-way vessel is not
  acting and collision cannot be avoided by her action alone), and the tracker
  :class:`EncounterTracker` that holds a class from the first risk of collision until the
  encounter clears.

The protocol view follows Woerner, Benjamin, Novitzky and Leonard, "Quantifying protocol
evaluation for autonomous collision avoidance", Autonomous Robots 43 (2019): an encounter
is judged from its geometry at first detection, what own-ship did and when, and the closest
approach; the code here is ours.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

#: encounter classes from own-ship's view, and own-ship's role in each
HEAD_ON = "head-on"
CROSSING_GIVE_WAY = "crossing-give-way"
CROSSING_STAND_ON = "crossing-stand-on"
OVERTAKING = "overtaking"  # own-ship overtakes: give-way (rule 13)
OVERTAKEN = "overtaken"  # own-ship is overtaken: stand-on (rules 13, 17)
SAFE = "safe"  # no risk of collision
CLASSES = (HEAD_ON, CROSSING_GIVE_WAY, CROSSING_STAND_ON, OVERTAKING, OVERTAKEN)
GIVE_WAY, STAND_ON = "give-way", "stand-on"
ROLE = {HEAD_ON: GIVE_WAY, CROSSING_GIVE_WAY: GIVE_WAY, OVERTAKING: GIVE_WAY, CROSSING_STAND_ON: STAND_ON, OVERTAKEN: STAND_ON}


@dataclass(frozen=True, eq=False)
class TrafficObservation:
    """One traffic vessel as an AIS receiver shows it at ``t_s``: position, velocity over ground, size."""

    id: str
    position: np.ndarray
    velocity: np.ndarray
    length_m: float
    beam_m: float
    kind: str = "constant"
    track: object | None = None  # a TrafficTrack: the known future (a replayed recording)
    t_s: float = 0.0

    @property
    def course_rad(self) -> float:
        return float(math.atan2(self.velocity[1], self.velocity[0]))

    @property
    def speed_mps(self) -> float:
        return float(np.hypot(*self.velocity))


def predict(obs: TrafficObservation, times_s: np.ndarray) -> np.ndarray:
    """Predicted positions (n, 2) at absolute ``times_s``: the known track, else constant velocity."""
    times_s = np.asarray(times_s, float)
    if obs.track is not None:
        return np.array([obs.track.state_at(float(t))[0] for t in times_s])
    return obs.position[None, :] + (times_s - obs.t_s)[:, None] * obs.velocity[None, :]


def cpa(r_own, v_own, r_q, v_q) -> tuple[float, float]:
    """(DCPA m, TCPA s) of two constant-velocity vessels (module docstring); TCPA < 0: opening."""
    dr = np.asarray(r_q, float) - np.asarray(r_own, float)
    dv = np.asarray(v_q, float) - np.asarray(v_own, float)
    vv = float(dv @ dv)
    if vv < 1e-12:
        return float(np.hypot(*dr)), 0.0
    tcpa = -float(dr @ dv) / vv
    return float(np.hypot(*(dr + tcpa * dv))), tcpa


def relative_bearing_deg(r_from, heading_rad: float, r_to) -> float:
    """Bearing of ``r_to`` from a vessel at ``r_from`` heading ``heading_rad``: degrees clockwise from the bow, [0, 360)."""
    d = np.asarray(r_to, float) - np.asarray(r_from, float)
    ang = math.atan2(d[1], d[0]) - heading_rad  # counter-clockwise from the bow
    return float((-math.degrees(ang)) % 360.0)


def _signed(deg: float) -> float:
    """[0, 360) → (−180, 180]."""
    return (deg + 180.0) % 360.0 - 180.0


def classify(r_own, psi_own: float, r_q, psi_q: float, head_on_deg: float = 6.0, overtaking_deg: float = 112.5) -> str:
    """The encounter class of own-ship (rules 13–15) from positions and headings (module docstring).

    Only the geometry: whether there is a risk of collision is for the caller (:func:`cpa`).
    """
    beta = relative_bearing_deg(r_own, psi_own, r_q)  # traffic seen from own-ship
    alpha = relative_bearing_deg(r_q, psi_q, r_own)  # own-ship seen from the traffic
    aft = (overtaking_deg, 360.0 - overtaking_deg)
    if aft[0] < alpha < aft[1]:
        return OVERTAKING  # own-ship comes up from abaft the traffic's beam
    if aft[0] < beta < aft[1]:
        return OVERTAKEN
    recip = abs(_signed(math.degrees(psi_q - psi_own) - 180.0))
    if abs(_signed(beta)) <= head_on_deg and abs(_signed(alpha)) <= head_on_deg and recip <= 2 * head_on_deg:
        return HEAD_ON
    return CROSSING_GIVE_WAY if 0.0 <= beta < 180.0 else CROSSING_STAND_ON


@dataclass
class Encounter:
    """One own-ship × traffic encounter as the tracker holds it (times in s, distances in m)."""

    own: str
    traffic: str
    cls: str
    t_start_s: float
    range_start_m: float
    bearing_start_deg: float
    dcpa_start_m: float
    tcpa_start_s: float
    stand_on_acting: bool = False
    t_stand_on_act_s: float | None = None
    t_end_s: float | None = None
    events: list[str] = field(default_factory=list)

    @property
    def role(self) -> str:
        return ROLE[self.cls]


class EncounterTracker:
    """Per own-ship and traffic vessel: when a risk of collision starts, its class, when it clears.

    A risk starts when the traffic is within ``action_range_m`` with TCPA > 0 and DCPA below the
    domain; the class then found is held (rule 13(d): "any subsequent alteration of the bearing
    ... shall not make the overtaking vessel a crossing vessel") until the range opens (TCPA < 0)
    beyond the clear range, or the traffic leaves the action range. A stand-on own-ship switches
    to acting (rule 17(a)(ii), (b)) once the predicted DCPA is still inside the domain and TCPA
    is below ``stand_on_last_tcpa_s`` or the range below ``stand_on_range``: the give-way vessel
    has not done enough.
    """

    def __init__(self, settings, own_length_m: float) -> None:
        self.st = settings
        self.own_length = float(own_length_m)
        self.active: dict[tuple[str, str], Encounter] = {}
        self.closed: list[Encounter] = []

    def update(self, t: float, own: str, x_own: np.ndarray, v_own: np.ndarray, obs: TrafficObservation) -> Encounter | None:
        """The encounter after this observation (None: no encounter), with its state advanced."""
        st = self.st
        key = (own, obs.id)
        r_o = np.asarray(x_own[:2], float)
        rng = float(np.hypot(*(obs.position - r_o)))
        dcpa, tcpa = cpa(r_o, v_own, obs.position, obs.velocity)
        dom = st.domain(self.own_length, obs.length_m)
        enc = self.active.get(key)
        if enc is None:
            if rng <= st.action_range_m and tcpa > 0 and dcpa < dom:
                cls = classify(r_o, float(x_own[2]), obs.position, _heading(obs), st.head_on_deg, st.overtaking_deg)
                enc = Encounter(own, obs.id, cls, t, rng, relative_bearing_deg(r_o, float(x_own[2]), obs.position), dcpa, tcpa)
                enc.events.append(f"encounter: vessel {own} with {obs.id} {cls} ({ROLE[cls]}) at {rng:.0f} m, DCPA {dcpa:.0f} m, TCPA {tcpa:.0f} s")
                self.active[key] = enc
            return enc
        if (tcpa < 0 and rng > st.clear_range(self.own_length, obs.length_m)) or rng > 1.2 * st.action_range_m:
            enc.t_end_s = t
            enc.events.append(f"encounter: vessel {own} with {obs.id} cleared at {rng:.0f} m")
            self.closed.append(self.active.pop(key))
            return None
        if (enc.role == STAND_ON and not enc.stand_on_acting and dcpa < dom and tcpa > 0
                and (tcpa < st.stand_on_last_tcpa_s or rng < st.stand_on_range(self.own_length, obs.length_m))):
            enc.stand_on_acting = True
            enc.t_stand_on_act_s = t
            enc.events.append(f"encounter: vessel {own} stand-on acts on {obs.id} (rule 17: DCPA {dcpa:.0f} m, TCPA {tcpa:.0f} s)")
        return enc

    def all(self) -> list[Encounter]:
        return self.closed + list(self.active.values())


def _heading(obs: TrafficObservation) -> float:
    """A traffic vessel's heading as own-ship sees it: its course over ground (AIS COG)."""
    return obs.course_rad

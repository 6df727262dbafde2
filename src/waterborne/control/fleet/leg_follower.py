"""The fleet MPC of ch. 5 as a leg follower for the ITT closed loop of ch. 7.

:class:`FleetLegFollower` is a :class:`~waterborne.control.fleet.controller.FleetController`
(centralized, ADMM or fast ADMM, coupling graph rebuilt every step) whose routes change
during the run: the schedule executor assigns each vessel the lane of its next leg with
the arrival time the real-time speed assignment planned, (7.32)–(7.33) and (7.43); the
local tracking MPC paces itself to that arrival time.

What the ch. 7 legs need beyond the ch. 5 planner (:class:`LegPlanner`):

* **Corners.** The lanes are polylines with corners of up to 116° between short berth spurs
  and fairway pieces. The reference path rounds every corner with a circular arc tangent
  to both segments (radius ``corner_radius_m``, shrunk so that the tangent points stay on
  the segments), and the speed on an arc is bounded by the turn-rate reference,
  u ≤ r_turn R: the ψ reference then turns continuously at no more than r_turn.
* **Speed profile.** The admissible reference speed along the path is
  v_lim(s) = min(u_cap, r_turn/|κ(s)|, √(v_f² + 2 a_b (L − s)), …) propagated backwards with
  the braking deceleration a_b (every corner and the berth are reached slow enough), and
  forwards from the measured speed with the acceleration a_a.
* **Arrival-time pacing (7.43).** The cruise speed v_c is the one whose profile
  min(v_c, v_lim(s)) covers the remaining path in the time left to the planned arrival
  (the closed loop re-times it every step), found by bisection; v_c = u_cap when late.
* **Speed box.** The surge speed is planned in [u_lo, f·u_max] with u_lo > 0: the ch. 5
  box (3.3) planned at a fraction of the symmetric range would otherwise forbid u < 0.07
  m/s or, with a seed outside it, allow astern speeds; sway is planned 3 % further inside.
* **Keep to starboard.** Away from the berths the reference is shifted 0.6 D_s to the
  right of the lane (:class:`~waterborne.guidance.lanes.RoundedPath`): vessels meeting head-on on one fairway pass
  1.2 D_s apart instead of linearising (3.19) about seeds that run through each other
  (which made the centralized QP infeasible and ADMM stop at j_max in the open loop).
* **Seed safeguard.** A shifted seed whose trajectory leaves the speed box is replaced by
  a tame pursuit plan before linearising (:meth:`LegPlanner.prepare`); without it the
  repeated tail of a turn spun the seed and the box became infeasible at 6.7 m/s.
* **Moored vessels** leave the working set (3.7) and keep station with the same PD hold as
  the LOS baseline (and turn to face their next departure), not with the tracking MPC.
* **Moored and holding hulls are obstacles** (issue 13, docs/berth_zones.md): a sailing vessel's
  reference is rebuilt to pass each within reach at D_s + 30 m on the water side of its lane,
  and QP rows keep D_s + 10 m from the two the seed comes nearest to, each row with a priced
  slack (:meth:`LegPlanner.set_obstacles`, :meth:`LegPlanner._soft_obstacle_rows`).
* **Non-cooperative traffic** (issue 15, docs/traffic.md): every traffic vessel that can come
  within its ship domain inside the horizon is predicted at constant velocity (or along its known
  track) and kept at the domain by linearised distance rows (3.19) about the predicted positions,
  the three nearest per vessel (:meth:`LegPlanner.set_traffic`); the traffic takes no part in ADMM.
* **Pre-turn:** a leg given to a vessel at rest starts once it has turned to within 30° of the
  leg's first heading (:meth:`FleetLegFollower.assign_leg`).
* **Seed after a leg swap:** the held force, shifted (3.11)–(3.12).
* **Surge guard:** the QP's first-step surge row is linear in Δw(0) and misses the second-order
  m₂₂ Δv Δr of (3.5) when a hull braking at low speed flips its sway and yaw forces to turn off
  its lane; τ_u(0) alone is raised where the nominal model would take u(1) below 0.01 m/s
  (:meth:`LegPlanner.surge_guard`); likewise τ_v(0) / τ_r(0) are eased where sway or yaw rate
  would pass 0.98 of their limits (:meth:`LegPlanner.turn_guard`).
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import scipy.sparse as sp

from waterborne.control.base import ControlOutput, Leg
from waterborne.control.fleet.controller import FleetController, FleetProblem, problem_from_scenario
from waterborne.control.fleet.tracking import TrackingPlanner, TrackingWeights
from waterborne.errors import WaterborneError
from waterborne.guidance.berth_zones import zone_lane_settings
from waterborne.guidance.lanes import LaneProfile, LaneProfileSettings
from waterborne.vessel import NU, U, Environment, Integrator, Limits
from waterborne.vessel.linearize import shift_inputs

#: The local cost weights of the ch. 7 leg planner: those of the ch. 5 tracking MPC with
#: the heading weight w_ψ 0.5 → 0.03 and the input-rate weight w_Δ 20 → 5. On the ch. 7 lanes
#: (rounded corners, the keep-to-starboard S-bend, a corner at the end of a 60–160 m berth
#: spur) a heading pinned to the path tangent made the MPC follow the lateral offsets with
#: the sway force (τ_v at its limit for ~80 s of the 1 → 4 leg, v near its box, which the
#: u·r coupling of (3.5) then relieved by slowing the surge 1–1.5 m/s below the profile) and
#: drift 15–20 m outside the last corner, then creep into the 10 m arrival circle (3.7).
#: With the bow free to lead the turn the hull steers by yaw; on a single leg from rest the
#: five short cornered legs lost 147 s against their profiles with the ch. 5 weights, 30 s with
#: these (``bench/bench_leg_lag.py``, docs/fleet_legs.md).
LEG_WEIGHTS = TrackingWeights(heading=0.03, input_rate=5.0)
#: stationary hulls (moored, holding) a leg planner keeps clear of at once, the nearest first
MAX_OBSTACLES = 2
#: a leg assigned to a vessel at rest starts once its heading is this close to the leg's first one
PRE_TURN_DEG = 30.0
#: outward acceleration the traffic rows ask for at least where the seed is already too close (m/s²)
OBSTACLE_PUSH_MPS2 = 0.05
#: price of an obstacle row's slack (:meth:`LegPlanner._soft_obstacle_rows`): per metre, and ½ the second per m².
#: 10³ per metre made the detours round moored hulls wide enough to leave Table 7.1's request 6 1.5 s late
#: in open loop (ch7_itt, 16.67 %); with 10² it is 0 % / 0 % again and the hull in the way of
#: ``tests/control/fleet/test_leg_obstacle_choice.py`` is still passed beyond D_s (106.6 m; 107 m with 10³)
OBSTACLE_SLACK_L1 = 1e2
OBSTACLE_SLACK_L2 = 1e1
#: distance the QP rows keep from a stationary hull beyond D_s: linearisation error (metres)
OBSTACLE_MARGIN_M = 10.0
#: distance the reference passes a stationary hull at beyond D_s: tracking error (metres)
OBSTACLE_CLEARANCE_M = 30.0
#: non-cooperative traffic vessels a leg planner keeps its domain from at once, the nearest first
MAX_TRAFFIC = 3
#: distance the QP rows keep beyond a traffic vessel's (look-ahead-widened) domain: linearisation error (metres)
TRAFFIC_MARGIN_M = 10.0
#: successive linearisations of a step while traffic rows are active (:meth:`LegPlanner.refine_seed`)
TRAFFIC_SQP_ITERATIONS = 3
#: step lengths tried along the QP's input step in :meth:`LegPlanner.refine_seed`, longest first
TRAFFIC_SQP_STEPS = (1.0, 0.5, 0.25)
#: the refined seed is taken as good when it keeps every traffic row to within this (metres)
TRAFFIC_SEED_TOLERANCE_M = 5.0
#: least surge the nominal model may reach one step ahead under the applied τ(0) before
#: :meth:`LegPlanner.surge_guard` raises τ_u(0) (m/s): above the box u ≥ 0 of (3.3) by the
#: plant-model mismatch (cargo mass, ≤ 6 mm/s measured on ch7_busy_port)
SURGE_GUARD_MPS = 0.01
#: share of the sway and yaw-rate limits of (3.3) that the nominal model may reach one step
#: ahead under the applied τ(0) before :meth:`LegPlanner.turn_guard` eases τ_v(0) or τ_r(0)
TURN_GUARD_SHARE = 0.98


#: below this relative speed (m/s) the seed does not pass the traffic vessel: radial normals
PASSING_SPEED_MPS = 0.3


def passing_normals(rel: np.ndarray, dist: np.ndarray, ts: float) -> np.ndarray:
    """Unit normals n̂(i) (Np, 2) of the rows n̂(i)·ρ(i) ≥ D(i) about a moving vessel, ρ = r − r_q.

    ``rel`` is the seed's relative path ρ⁰(i) = r⁰(i) − r_q(i), i = 1..Np, ``dist`` the distances
    D(i). Any unit n̂ makes the row an inner approximation of ‖ρ‖ ≥ D (a half-plane outside the
    disc); the radial n̂ = ρ⁰/‖ρ⁰‖ is the tightest at the seed but, where the seed runs through the
    disc, points back at the stages before the passing and ahead at those after it: rows that ask
    to stay short of the vessel and beyond it at once, which no plan meets. Here every stage takes
    the same side. With ê the direction of the seed's mean relative velocity
    v_rel = (ρ⁰(N_p) − ρ⁰(1)) / ((N_p − 1) T_s) and ŝ = σ (ê_y, −ê_x) the normal to its right
    (σ = +1) or left (σ = −1), a stage at along-track a(i) = ê·ρ⁰(i), lateral l(i) = ŝ·ρ⁰(i) gets

        n̂(i) = (a(i) ê + max(l(i), D(i)) ŝ) / ‖·‖,

    the radial normal where the seed already passes on side σ outside the disc, turning through
    ŝ abeam otherwise: continuous from "stay behind" to "pass abeam at D" to "stay ahead". The side
    is the one the seed passes on at its closest approach (σ = +1, the right of the relative path,
    when it runs exactly through the vessel): the seed is the last plan, so the side is held from
    step to step. (Sending a seed that passes within 0.3 D of the track to the right instead, the
    side of rule 14, left an AGV crossed from port by a tug with no feasible QP for 22 steps and a
    10 m pass on ch7_itt_traffic; the seed's own side kept 122.5 m.) Below ``PASSING_SPEED_MPS`` of
    relative speed nothing is passed: radial normals.
    """
    rel = np.asarray(rel, float)
    dist = np.asarray(dist, float)
    rng = np.maximum(np.hypot(rel[:, 0], rel[:, 1]), 1e-6)
    n = rel.shape[0]
    v_rel = (rel[-1] - rel[0]) / max((n - 1) * ts, 1e-9)
    speed = float(np.hypot(*v_rel))
    if n < 2 or speed < PASSING_SPEED_MPS:
        return rel / rng[:, None]
    e = v_rel / speed
    right = np.array([e[1], -e[0]])
    closest = int(np.argmin(rng))
    lat = float(right @ rel[closest])
    side = -1.0 if lat < 0.0 else 1.0
    s_hat = side * right
    a = rel @ e
    lateral = np.maximum(rel @ s_hat, dist)
    normal = a[:, None] * e[None, :] + lateral[:, None] * s_hat[None, :]
    return normal / np.hypot(normal[:, 0], normal[:, 1])[:, None]


def _with_lower_rows(qp, C: np.ndarray, lo: np.ndarray):
    """``qp`` with the rows C_k(i)·r(i) ≥ lo_k(i) appended (C (k, Np, 2), lo (k, Np); no upper bound),
    on the positions r = pos_sel z + pos_off: the traffic and obstacle rows of :class:`LegPlanner`."""
    from waterborne.control.fleet.admm import with_position_rows

    qp.A = with_position_rows(qp.A, qp.pos_sel, C)
    qp.l = np.concatenate([qp.l, lo.ravel()])
    qp.u = np.concatenate([qp.u, np.full(lo.size, np.inf)])
    return qp


class _SeedOnce:
    """The planner's :class:`~waterborne.vessel.Linearizer` with a one-entry memo: the seed
    that :meth:`LegPlanner.prepare` already computed to check is not computed twice."""

    def __init__(self, lin) -> None:
        self._lin = lin
        self._memo = None

    def keep(self, x, u, seed) -> None:
        self._memo = (x.copy(), u.copy(), seed)

    def seed(self, x, u_seed, *args, **kw):
        m, self._memo = self._memo, None
        if m is not None and not args and not kw and np.array_equal(m[0], x) and np.array_equal(m[1], u_seed):
            return m[2]
        return self._lin.seed(x, u_seed, *args, **kw)

    def __getattr__(self, name):
        return getattr(self._lin, name)


class LegPlanner(TrackingPlanner):
    """The ch. 5 tracking MPC with the ch. 7 reference of the module docstring.

    Only the reference (r_ref, ψ_ref, u_ref over the horizon) and the planned speed box
    differ from :class:`~waterborne.control.fleet.tracking.TrackingPlanner`; the QP, its
    linearisation and the coupling interface are the fleet engineer's.
    """

    def __init__(self, vessel_id, params, limits: Limits, env, sampling_time_s, horizon, waypoints, departure_s,
                 arrival_s, arrival_tolerance_m, weights: TrackingWeights, *, speed_cap_mps: float,
                 brake_mps2: float, accel_mps2: float, turn_rate_radps: float, corner_radius_m: float, keep_right_m: float = 0.0,
                 u_low_mps: float = 0.05, speed_box_fraction: float = 0.98, final_speed_mps: float = 0.3,
                 sway_margin: float = 0.93, avoid_points=(), clearance_m: float = 0.0) -> None:
        f = speed_box_fraction
        lo, hi = float(u_low_mps), f * float(limits.nu_max[0])
        # (3.3) planned as mid ± f·half of the box: choose the surge range so that the planned
        # interval is exactly [u_lo, f·u_max] (the true limits stay in ``true_limits``)
        mid, half = 0.5 * (lo + hi), 0.5 * (hi - lo) / f
        nu_min, nu_max = limits.nu_min.copy(), limits.nu_max.copy()
        nu_min[0], nu_max[0] = mid - half, mid + half  # surge is ν component 0
        # sway: plan a further 3 % inside (the crabbing sway of a fast turn overshot by ~1 %)
        nu_min[1], nu_max[1] = sway_margin * nu_min[1], sway_margin * nu_max[1]
        planned = Limits(nu_min, nu_max, limits.tau_min.copy(), limits.tau_max.copy())
        super().__init__(vessel_id, params, planned, env, sampling_time_s, horizon, waypoints, departure_s,
                         arrival_s, arrival_tolerance_m, weights, speed_cap_mps=speed_cap_mps,
                         brake_mps2=brake_mps2, speed_box_fraction=f)
        self.true_limits = limits
        self.u_max = float(limits.nu_max[0])  # weight scaling as in the ch. 5 planner
        self.u_low = lo  # the planned surge floor u_lo (:meth:`surge_guard`)
        self.m_u = params.m - params.X_udot  # m₁₁ of (3.5)
        self.m_v, self.m_r = params.m - params.Y_vdot, params.I_z - params.N_rdot  # m₂₂, m₃₃
        self.guarded_steps = 0  # steps where :meth:`surge_guard` or :meth:`turn_guard` moved τ(0)
        self.turn_rate = float(turn_rate_radps)
        self._profile_args = dict(speed_cap_mps=self.speed_cap, brake_mps2=brake_mps2, accel_mps2=accel_mps2,
                                  turn_rate_radps=self.turn_rate, corner_radius_m=corner_radius_m,
                                  keep_right_m=keep_right_m, final_speed_mps=final_speed_mps,
                                  avoid_points=avoid_points, clearance_m=clearance_m)
        self.waypoints = np.asarray(waypoints, float)
        self.profile = LaneProfile(self.waypoints, **self._profile_args)
        self.path, self.v_lim = self.profile.path, self.profile.v_lim
        self.lane_centre = self.path.centre  # the rounded centre line (the lane without offsets)
        self._s_prev = 0.0
        self.last_cruise_mps = math.nan
        self.last_u_ref = math.nan  # u_ref(1) of the last reference (logged)
        self._box_mid = 0.5 * (planned.nu_max + planned.nu_min)
        self._box_half = 0.5 * (planned.nu_max - planned.nu_min) * f
        self._integrator = Integrator(params, env, self.Ts)
        self.lin = _SeedOnce(self.lin)
        self.seed_repairs = 0
        self._last_state: np.ndarray | None = None
        self._last_t = 0.0
        #: stationary hulls to keep clear of: (position, water-side unit vector), set every step
        #: by the follower (:meth:`set_obstacles`); ``obstacle_distance_m`` the distance kept
        self.obstacles: list[tuple[np.ndarray, np.ndarray]] = []
        #: every stationary hull within reach (:meth:`set_obstacles`), of which ``obstacles`` are the rows
        self.obstacle_candidates: list[np.ndarray] = []
        self.obstacle_distance_m = 0.0
        #: non-cooperative traffic to keep clear of: (predicted positions (Np, 2) at t + i T_s,
        #: distances D(i) (Np,)), set every step by the follower (:meth:`set_traffic`)
        self.traffic: list[tuple[np.ndarray, np.ndarray]] = []
        #: the scenario has traffic the follower avoids: the QP carries the traffic rows (a fixed
        #: pattern, free when none is near); without, the QP is the one of a port without traffic
        self.traffic_enabled = False

    def set_traffic(self, predictions) -> None:
        """Keep clear of moving traffic: ``predictions`` is a list of (r_q (Np, 2), D (Np,)), the
        predicted positions of a traffic vessel at t + i T_s, i = 1..Np, and the distance to keep
        from each, nearest vessel first; the first ``MAX_TRAFFIC`` become QP rows
        (:meth:`_traffic_rows`)."""
        self.traffic = [(np.asarray(r, float).reshape(self.Np, 2), np.asarray(d, float).reshape(self.Np))
                        for r, d in list(predictions)[:MAX_TRAFFIC]]

    def _traffic_rows(self, qp):
        """Append the traffic rows to ``qp``: n̂(i)·(r(i) − r_q(i)) ≥ D(i) for each traffic vessel q.

        r_q(i) is q's predicted position at stage i and n̂(i) a unit vector from it towards the
        seed, chosen by :func:`passing_normals` so that the stages agree on the side the vessel
        passes on: the linearisation (3.19) of the coupling rows between two AGVs,
        d⁰ + C Δr_p + D Δr_q ≥ D_s, with Δr_q = 0 because the traffic's motion is given and takes
        no part in the exchange (ADMM). n̂ is a unit vector, so the row implies
        ‖r(i) − r_q(i)‖ ≥ D(i): an inner approximation of the outside of the domain at every stage.
        Where the seed is already inside D(i) the bound is lowered as for a stationary hull
        (:meth:`_obstacle_rows`) to the outward push ½ a ((i − 2)⁺ T_s)² beyond the seed, so that
        the rows do not make the QP infeasible by themselves, but with the acceleration a hull under
        way can give: a = max(``OBSTACLE_PUSH_MPS2``, ½ u(0) r_turn), half the centripetal
        acceleration of a turn at the turn-rate reference (0.19 m/s² at 6.8 m/s on the ch. 7 hull).
        A conflict enters the horizon N_p T_s ahead, where the push already asks for all of D(i);
        as it comes nearer, the seed (the last plan) has moved away. With the stationary hulls'
        0.05 m/s² the ask shrank with the look-ahead while the conflict came nearer, and a hull
        overtaking a barge at 6.8 m/s passed it at 6 m (ch7_itt_traffic). Unused rows (fewer vessels than
        ``MAX_TRAFFIC``) have infinite bounds: the sparsity pattern stays.
        """
        if not self.traffic_enabled:
            return qp
        Np = self.Np
        r0 = qp.pos_off.reshape(Np, 2)
        C = np.zeros((MAX_TRAFFIC, Np, 2))
        C[:, :, 0] = 1.0
        lo = np.full((MAX_TRAFFIC, Np), -np.inf)
        # the outward acceleration a turn at the turn-rate reference gives at the present speed, halved
        u0 = max(float(self._x_prepared[U]), 0.0) if getattr(self, "_x_prepared", None) is not None else 0.0
        a_push = max(OBSTACLE_PUSH_MPS2, 0.5 * u0 * self.turn_rate)
        push = 0.5 * a_push * (self.Ts * np.maximum(np.arange(Np) - 1, 0)) ** 2
        for k, (r_q, dist) in enumerate(self.traffic[:MAX_TRAFFIC]):
            C[k] = passing_normals(r0 - r_q, dist, self.Ts)
            need = dist - np.einsum("ij,ij->i", C[k], r0 - r_q)
            lo[k] = np.where(need > 0.0, np.minimum(need, push), need)
        return _with_lower_rows(qp, C, lo)

    def set_obstacles(self, points, distance_m: float, clearance_m: float, rows_only=()) -> None:
        """Keep clear of the stationary hulls (moored, holding) at ``points``.

        The reference is rebuilt (:class:`~waterborne.guidance.lanes.RoundedPath` with
        ``obstacles``) to pass every hull within ``clearance_m`` of the lane's centre line at
        ``clearance_m``, on the side of the centre line away from it (a berth lies on the quay:
        the lane runs on the water beside it), whenever that set of hulls changes; of all of them,
        the ``MAX_OBSTACLES`` that the step's seed comes nearest to become rows of the QP that keep
        ``distance_m`` (:meth:`_obstacle_rows`).
        ``rows_only``: indices into ``points`` that are rows only and leave the reference as it is
        (berth points another vessel is about to moor at, :meth:`FleetLegFollower.reserve_berths`).
        """
        pts = [np.asarray(p, float).reshape(2) for p in points]
        c = self.lane_centre
        skip = set(rows_only)
        beside = [p for k, p in enumerate(pts) if k not in skip
                  and float(np.min(np.hypot(c[:, 0] - p[0], c[:, 1] - p[1]))) < clearance_m + 20.0]
        key = tuple(sorted((round(float(p[0]) / 5.0), round(float(p[1]) / 5.0)) for p in beside))
        if key != getattr(self, "_obstacle_key", ()):
            self._obstacle_key = key
            s_old = self._s_prev
            self.profile = LaneProfile(self.waypoints, obstacles=beside, obstacle_clearance_m=clearance_m,
                                       **self._profile_args)
            self.path, self.v_lim = self.profile.path, self.profile.v_lim
            if self._last_state is not None:  # the same place on the new path
                self._s_prev = self.path.project(self._last_state[:2], s_old - 100.0, s_old + 100.0)
        self.obstacle_candidates = pts
        self.obstacles = pts[:MAX_OBSTACLES]  # until :meth:`_obstacle_rows` picks them by the seed
        self.obstacle_distance_m = float(distance_m)

    def _obstacle_rows(self, qp):
        """Append the obstacle rows to ``qp``: n̂(i)·(r(i) − p) ≥ D for each stationary hull p.

        n̂(i) = (r⁰(i) − p)/‖r⁰(i) − p‖, the direction from the hull to the seed position: the
        linearisation (3.19) of the coupling rows with a neighbour that stands still, and as
        there an inner approximation (n̂ is a unit vector, so n̂·(r − p) ≥ D implies ‖r − p‖ ≥ D at
        every prediction step). The reference already passes the hull at the clearance
        (:meth:`set_obstacles`), so the seed does too and the rows are the safety net for the
        tracking error. The rows ask for the whole distance D at every step, and each has a slack
        (:meth:`_soft_obstacle_rows`), so that they never make the QP infeasible. (Until session
        15 the bound was lowered, where the seed was inside D, to what an outward push of
        ``OBSTACLE_PUSH_MPS2`` reaches by step i, ½ a ((i − 2)⁺ T_s)² beyond the seed; that still
        made the QP infeasible where the hull was near, and the vessel then kept its previous plan.)
        Unused rows (fewer hulls than ``MAX_OBSTACLES``) have infinite bounds: the pattern stays.

        The hulls that get rows are the ``MAX_OBSTACLES`` candidates (:meth:`set_obstacles`) with
        the least distance min_i ‖r⁰(i) − p‖ to the seed over the horizon, not the nearest to the
        hull now: a vessel leaving a berth with a hull moored beside it and another one holding
        ahead on its way needs the rows for the one ahead. (On the large port day's first hour,
        V3 had rows, nearest-now, for two hulls 104 and 132 m from it while it sailed at 6.4 m/s
        towards a third, holding 234 m ahead, which it passed at 29.8 m.)
        """
        Np = self.Np
        r0 = qp.pos_off.reshape(Np, 2)
        cands = self.obstacle_candidates
        if len(cands) > MAX_OBSTACLES:
            reach = [float(np.min(np.hypot(r0[:, 0] - p[0], r0[:, 1] - p[1]))) for p in cands]
            self.obstacles = [cands[k] for k in np.argsort(reach, kind="stable")[:MAX_OBSTACLES]]
        else:
            self.obstacles = list(cands)
        C = np.zeros((MAX_OBSTACLES, Np, 2))
        C[:, :, 0] = 1.0
        lo = np.full((MAX_OBSTACLES, Np), -np.inf)
        for k, p in enumerate(self.obstacles):
            rel = r0 - p[None, :]
            d = np.maximum(np.hypot(rel[:, 0], rel[:, 1]), 1e-6)
            C[k] = rel / d[:, None]
            need = self.obstacle_distance_m - d
            lo[k] = need  # the full distance: the rows are soft (:meth:`_soft_obstacle_rows`)
        self._obstacle_row0 = qp.A.shape[0]
        return _with_lower_rows(qp, C, lo)

    def _soft_obstacle_rows(self, qp):
        """One slack σ ≥ 0 per obstacle row (:meth:`_obstacle_rows`): n̂·Δr(i) + σ(i) ≥ lo(i), priced at
        ``OBSTACLE_SLACK_L1`` per metre plus ½ ``OBSTACLE_SLACK_L2`` per m².
        The rows keep their bounds, but a row the boxes and the dynamics cannot meet no longer makes
        the vessel's QP infeasible (the vessel then kept its previous plan, ``fallback``): it falls
        short by the least it can. (A vessel steering back to its lane at 6 m/s towards a hull 190 m
        ahead had a primal infeasible QP at every step and passed the hull at 57 m.) The slacks are
        the last variables of z; :meth:`inputs` reads the inputs before them, and they take no part
        in the positions, so the coupling rows and ADMM see the QP as before."""
        m0, ns = self._obstacle_row0, MAX_OBSTACLES * self.Np
        m = qp.A.shape[0]
        S = sp.csr_matrix((np.ones(ns), (np.arange(m0, m0 + ns), np.arange(ns))), shape=(m, ns))
        qp.A = sp.bmat([[qp.A, S], [None, sp.identity(ns, format="csr")]], format="csc")
        qp.l = np.concatenate([qp.l, np.zeros(ns)])
        qp.u = np.concatenate([qp.u, np.full(ns, np.inf)])
        qp.P = sp.block_diag([qp.P, OBSTACLE_SLACK_L2 * sp.identity(ns)], format="csc")
        qp.q = np.concatenate([qp.q, np.full(ns, OBSTACLE_SLACK_L1)])
        qp.pos_sel = sp.hstack([qp.pos_sel, sp.csr_matrix((qp.pos_sel.shape[0], ns))], format="csr")
        return qp

    def _with_hull_rows(self, qp):
        """The tracking QP with the obstacle rows, the traffic rows and the obstacle rows' slacks."""
        return self._soft_obstacle_rows(self._traffic_rows(self._obstacle_rows(qp)))

    def inputs(self, z: np.ndarray) -> np.ndarray:
        """The input sequence of a solution (without the obstacle rows' slacks at its end)."""
        return super().inputs(np.asarray(z, float)[: self.nxv + NU * self.Np])

    def time_to_go(self, s0: float, u0: float, v_c: float) -> float:
        """Time to sail the rest of the path with cruise speed v_c (:class:`LaneProfile`)."""
        return self.profile.time_to_go(s0, u0, v_c)

    def cruise_speed(self, t_s: float, s0: float, u0: float) -> float:
        """(7.43): the cruise speed that arrives at the planned time (u_cap when late)."""
        if self.arrival_s is None:
            return self.speed_cap
        t_left = self.arrival_s - t_s
        hi, lo = self.speed_cap, 1.0
        if t_left <= 0 or self.time_to_go(s0, u0, hi) >= t_left:
            return hi
        if self.time_to_go(s0, u0, lo) <= t_left:
            return lo
        for _ in range(20):
            mid = 0.5 * (lo + hi)
            if self.time_to_go(s0, u0, mid) > t_left:
                lo = mid
            else:
                hi = mid
        return hi

    def reference(self, t_s: float, x: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """r_ref(i), ψ_ref(i), u_ref(i), i = 1..Np, along the rounded path (module docstring)."""
        self._last_state, self._last_t = np.asarray(x, float).copy(), float(t_s)
        u0 = max(float(x[U]), 0.0)
        reach = max(u0, 1.0) * self.Ts * 3.0 + 30.0
        s0 = self.path.project(np.asarray(x[:2], float), self._s_prev - 5.0, self._s_prev + reach)
        s0 = max(s0, self._s_prev - 5.0)
        self._s_prev = s0
        if t_s < self.departure_s:
            v_c = 0.0
        else:
            v_c = self.cruise_speed(t_s, s0, u0)
        self.last_cruise_mps = v_c
        s = np.empty(self.Np)
        u_ref = np.empty(self.Np)
        cur, v_prev = s0, u0
        for i in range(self.Np):
            vl = float(np.interp(cur, self.path.s, self.v_lim))
            vi = min(v_c, vl, v_prev + self.profile.accel * self.Ts)
            # advance with the mean of the two speeds, then respect the limit ahead
            nxt = min(self.path.length, cur + 0.5 * (v_prev + vi) * self.Ts)
            vi = min(vi, float(np.interp(nxt, self.path.s, self.v_lim)))
            cur = nxt
            s[i] = cur
            u_ref[i] = vi
            v_prev = vi
        pts, hdg = self.path.at(s)
        self.last_u_ref = float(u_ref[0])
        return pts, hdg, u_ref

    # ----- seed safeguard -----
    def _seed_outside_box(self, xs: np.ndarray) -> bool:
        """True when the seed trajectory leaves the planned speed box (3.3) at some i ≥ 2."""
        nu = xs[2:, U:U + 3]
        lo = self._box_mid - self._box_half
        hi = self._box_mid + self._box_half
        return bool(np.any(nu < lo) or np.any(nu > hi))

    def benign_inputs(self, t_s: float, x: np.ndarray) -> np.ndarray:
        """A tame input sequence (Np, 3): the nonlinear model (RK4, nominal mass) driven by
        pursuit of the reference (ψ_d towards r_ref(i+2), r_d = wrap(ψ_d − ψ)/(3 T_s) within
        0.8 r_max), surge to u_ref, sway to 0, each through its own damping plus
        m (ν_d − ν)/(2 T_s) (the ν-form of the surge/sway/yaw equations of (3.5))."""
        p, ts = self.params, self.Ts
        pts, hdg, u_ref = self.reference(t_s, x)
        m_u, m_v, m_r = p.m - p.X_udot, p.m - p.Y_vdot, p.I_z - p.N_rdot
        r_lim = 0.8 * float(self.true_limits.nu_max[2])
        xi = np.asarray(x, float).copy()
        out = np.empty((self.Np, NU))
        for i in range(self.Np):
            tgt = pts[min(i + 2, self.Np - 1)]
            d = tgt - xi[:2]
            psi_d = math.atan2(d[1], d[0]) if np.hypot(*d) > 20.0 else float(hdg[i])
            err = (psi_d - xi[2] + math.pi) % (2 * math.pi) - math.pi
            r_d = min(max(err / (3.0 * ts), -r_lim), r_lim)
            u, v, r = float(xi[U]), float(xi[U + 1]), float(xi[U + 2])
            u_d = float(u_ref[i]) * max(math.cos(err), 0.3)
            tau = np.array([
                -(p.X_u + p.X_absu_u * abs(u_d) + p.X_uuu * u_d * u_d) * u_d + m_u * (u_d - u) / (2 * ts),
                m_u * u * r - (p.Y_r + p.Y_absr_r * abs(r)) * r - m_v * v / (2 * ts),
                -(p.N_r + p.N_absr_r * abs(r_d)) * r_d + m_r * (r_d - r) / (2 * ts),
            ])
            tau = np.clip(tau, self.limits.tau_min, self.limits.tau_max)
            out[i] = tau
            xi = self._integrator.step(xi, tau)
        return out

    def prepare(self, t_s: float, x: np.ndarray):
        """As the ch. 5 planner, but a shifted seed (3.11)–(3.12) whose trajectory leaves the
        speed box is first replaced by :meth:`benign_inputs`: the linearisation (3.18) about a
        wild seed (a turn repeated in the tail) can make the box constraints infeasible."""
        x = np.asarray(x, float)
        self._x_prepared = x.copy()
        u_seed = shift_inputs(self.u_plan)
        seed = self.lin.seed(x, u_seed)
        if self._seed_outside_box(seed.x):
            benign = self.benign_inputs(t_s, x)
            self.u_plan = np.vstack([benign[:1], benign[:-1]])  # its shift is the benign plan
            self.seed_repairs += 1
        else:
            self.lin.keep(x, u_seed, seed)
        qp = self._with_hull_rows(super().prepare(t_s, x))
        return self.refine_seed(t_s, x, qp) if self.traffic else qp

    def _traffic_shortfall(self, qp) -> float:
        """The most any traffic row misses its distance D(i) at the QP's seed positions (m; ≤ 0: kept)."""
        r0 = qp.pos_off.reshape(self.Np, 2)
        short = [float(np.max(dist - np.hypot(*(r0 - r_q).T))) for r_q, dist in self.traffic[:MAX_TRAFFIC]]
        return max(short) if short else -math.inf

    def refine_seed(self, t_s: float, x: np.ndarray, qp):
        """Successive linearisation (ch. 3.2) of a step with traffic rows, before the fleet's solve.

        The rows keep the domain in the linear model (3.18), whose positions are linear in the
        heading's deviation from the seed, ṙ ≈ R(ψ⁰)ν + R'(ψ⁰)ν Δψ. To clear a barge the plan swings
        its heading 40–80° from the seed, and the nonlinear model then puts it 50–300 m from where
        the QP did (measured on ch7_itt_traffic): the rows were met on paper only, and a hull passed
        a barge at 6 m. So while the seed misses a traffic row by more than
        ``TRAFFIC_SEED_TOLERANCE_M``, the local QP is solved alone, its inputs become the seed,
        and the QP is linearised again about their nonlinear simulation (at most
        ``TRAFFIC_SQP_ITERATIONS`` times; an iterate without a solution ends it). The new seed is
        u⁰ + α (u* − u⁰) with the first step length α of ``TRAFFIC_SQP_STEPS`` whose nonlinear
        simulation stays inside the speed box (3.3): the full QP step asks for sway and yaw forces
        whose true effect went to 3 times the sway limit; none inside ends the iteration. The QP handed on to
        the fleet's solve (alone, ADMM or centralised, with the coupling rows) is linearised about
        the last seed: one that already keeps the traffic's domain in the nonlinear model.
        """
        from waterborne.control.fleet.warm_qp import WarmQP

        solver = getattr(self, "_refine_qp", None)
        if solver is None:
            solver = self._refine_qp = WarmQP()
        x = np.asarray(x, float)
        for _ in range(TRAFFIC_SQP_ITERATIONS):
            if self._traffic_shortfall(qp) <= TRAFFIC_SEED_TOLERANCE_M:
                break
            solver.load(qp.P, qp.q, qp.A, qp.l, qp.u)
            solver.warm(np.zeros(qp.n))
            res = solver.solve()
            if not res.ok:
                break
            u_qp, u_old = self.inputs(res.x), self.u_seed
            for step in TRAFFIC_SQP_STEPS:
                u_new = u_old + step * (u_qp - u_old)
                plan = np.vstack([u_new[:1], u_new[:-1]])  # its shift (3.11)–(3.12) is u_new (last input repeated)
                u_seed = shift_inputs(plan)
                seed = self.lin.seed(x, u_seed)
                if not self._seed_outside_box(seed.x):
                    break
            else:
                break  # every step leaves the speed box: the box rows could become infeasible (:meth:`prepare`)
            self.lin.keep(x, u_seed, seed)
            self.u_plan = plan
            self.seed_refinements = getattr(self, "seed_refinements", 0) + 1
            qp = self._with_hull_rows(TrackingPlanner.prepare(self, t_s, x))
        return qp

    def surge_guard(self, x: np.ndarray, tau: np.ndarray) -> np.ndarray:
        """τ(0), with τ_u raised where the nominal model would take the surge u(1) below u_g.

        Why the QP's own first-step row is not enough: with M block-diagonal in surge, (3.5) gives

            m₁₁ u̇ = τ_u + m₂₂ v r + (m x_g − ½(N_v̇ + Y_ṙ)) r² − d(u − u_c) + …,

        and the row (:func:`~waterborne.control.fleet.tracking.first_step_speed_rows`) bounds
        u⁰(1) + B_u Δw(0), the linearisation (3.18) about the seed. The bilinear m₂₂ v r is
        exact only to first order: with Δv(t), Δr(t) growing from 0 at t = 0 to Δv(1), Δr(1)
        over the step, the true surge is

            u(1) ≈ u⁰(1) + B_u Δw(0) + (m₂₂/m₁₁) ∫₀^{T_s} Δv Δr dt
                 ≈ u⁰(1) + B_u Δw(0) + (m₂₂/m₁₁) (T_s/3) Δv(1) Δr(1).

        When a hull brakes to low speed and turns off its lane (to a holding point, or in from
        one), the QP flips τ_v and τ_r end to end against the seed: Δv(1) ≈ −1.1 m/s,
        Δr(1) ≈ +0.05 rad/s, so the missed term is ≈ −0.10 m/s at T_s = 4.18 s (m₂₂/m₁₁ = 1.31),
        twice the floor u_lo = 0.05 m/s the row keeps: the plant went 2–6 cm/s astern
        (ch7_busy_port, 4 closed-loop and 2 open-loop limit violations, all of this kind; the
        nominal model's u(1) was within 6 mm of the plant's there).

        The guard evaluates the first step exactly (the nominal nonlinear model, RK4, that the
        seed uses) and moves τ_u(0) alone, the one input that acts on the surge row of M⁻¹
        only: ∂u(1)/∂τ_u ≈ T_s/m₁₁, while v(1), r(1) change only through the m u r terms, at
        second order. While u(1) < u_g (``SURGE_GUARD_MPS``, 0.01 m/s: the box u ≥ 0 plus the
        plant-model mismatch), τ_u ← min(τ_u + m₁₁ (½ u_lo − u(1))/T_s, τ_u,max), at most three
        times: the surge is lifted to the middle of the band [0, u_lo] the floor leaves, and
        only where the linear row failed (21 of ~3400 leg-planner steps of ch7_busy_port's two loops), so the QP
        and the ADMM coupling (τ_u(0) moves r(1) by a few decimetres at most) are unchanged
        elsewhere. (Lifting to u_lo whenever u(1) < ½ u_lo, as :class:`StationKeeper` does at
        the berth, also removed the violations but acted far more often and moved that run's
        closed-loop non-performance from 28.6 % to 40 %.)
        """
        tau = np.array(tau, float)
        x = np.asarray(x, float)
        hi = float(self.limits.tau_max[0])
        for _ in range(3):
            u_next = float(self._integrator.step(x, tau)[U])
            if u_next >= SURGE_GUARD_MPS or tau[0] >= hi:
                break
            tau[0] = min(tau[0] + self.m_u * (0.5 * self.u_low - u_next) / self.Ts, hi)
        return tau

    def turn_guard(self, x: np.ndarray, tau: np.ndarray) -> np.ndarray:
        """τ(0), with τ_v and τ_r eased where the nominal model would take |v(1)| or |r(1)| past
        ``TURN_GUARD_SHARE`` of their limits (3.3).

        The same repair as :meth:`surge_guard` for the other two rows of the box: the sway and yaw
        rows of the QP are linear about the seed, and the coupled terms of (3.5) (m₁₁ u r in the
        sway equation, (m₁₁ − m₂₂) u v in the yaw equation) move at second order. A hull of a
        generated 12-vessel port swinging from v = −1.5 to +1.5 m/s on its lane at 2-3 m/s
        reached r = 1.0027 r_max. While the one-step model is past s·ν_max (s = 0.98), the input of
        that row alone moves by m_kk (|ν_k(1)| − s²·ν_max,k)/T_s towards zero (∂ν_k(1)/∂τ_k ≈
        T_s/m_kk), within the force limits, at most four times.

        Where the sway force is already at its limit the sway is eased through the yaw moment
        instead (:meth:`_sway_by_yaw`): braking hard from 6.8 m/s in a turn between a tug and a barge
        (ch7_itt_traffic), a hull's sway rose to 1.763 m/s, 105 % of its limit, with τ_v at −τ_v,max
        all the while: the turn's m₁₁ u r and the yaw acceleration through M⁻¹ drove it.
        """
        tau = np.array(tau, float)
        x = np.asarray(x, float)
        lo, hi = self.true_limits.tau_min, self.true_limits.tau_max
        for _ in range(4):
            nxt = self._integrator.step(x, tau)
            moved = False
            for k, m_k in ((1, self.m_v), (2, self.m_r)):
                nu_k, cap = float(nxt[U + k]), TURN_GUARD_SHARE * float(self.true_limits.nu_max[k])
                if abs(nu_k) > cap:
                    ease = m_k * (abs(nu_k) - TURN_GUARD_SHARE * cap) / self.Ts
                    new = float(np.clip(tau[k] - math.copysign(ease, nu_k), lo[k], hi[k]))
                    if new == tau[k] and k == 1:
                        new_r = self._sway_by_yaw(x, tau, nu_k, math.copysign(TURN_GUARD_SHARE * cap, nu_k))
                        moved = moved or new_r != tau[2]
                        tau[2] = new_r
                        continue
                    moved = moved or new != tau[k]
                    tau[k] = new
            if not moved:
                break
        return tau

    def _sway_by_yaw(self, x: np.ndarray, tau: np.ndarray, v_next: float, target: float) -> float:
        """The yaw moment τ_r that takes the one-step sway v(1) from ``v_next`` to ``target`` (the
        sway force being at its limit), by the secant ∂v(1)/∂τ_r of the nominal model (linear to
        within a few per cent over the moment's range on the case above), within the moment's limits."""
        h = 0.01 * float(self.true_limits.tau_max[2])
        probe = tau.copy()
        probe[2] += h if probe[2] + h <= float(self.true_limits.tau_max[2]) else -h
        dv = float(self._integrator.step(x, probe)[U + 1]) - v_next
        if abs(dv) < 1e-12:
            return float(tau[2])
        slope = dv / (probe[2] - tau[2])
        return float(np.clip(tau[2] + (target - v_next) / slope,
                             self.true_limits.tau_min[2], self.true_limits.tau_max[2]))

    def _guarded(self, tau: np.ndarray) -> np.ndarray:
        """Apply :meth:`surge_guard` and :meth:`turn_guard` to τ(0) of the stored plan (the seed and
        the rate term follow)."""
        x = getattr(self, "_x_prepared", None)
        if x is None:
            return tau
        g = self.turn_guard(x, self.surge_guard(x, tau))
        if np.any(g != tau):
            self.guarded_steps += 1
            self.u_plan[0] = g
            self.tau_prev = g.copy()
        return g.copy()

    def commit(self, z: np.ndarray) -> np.ndarray:
        """As the ch. 5 planner, with τ(0) checked on the nominal model one step ahead (:meth:`_guarded`)."""
        return self._guarded(super().commit(z))

    def fallback(self) -> np.ndarray:
        """No usable solution: apply the first input of the tame plan (and seed from it)."""
        if self._last_state is not None:
            benign = self.benign_inputs(self._last_t, self._last_state)
            self.u_plan = benign
            self.tau_prev = benign[0].copy()
            return self._guarded(benign[0].copy())
        return self._guarded(super().fallback())

    @property
    def path_s_m(self) -> float:
        """Arc length of the vessel's last projection on the reference path."""
        return self._s_prev

    def remaining_m(self) -> float:
        """Path length left from the last projection."""
        return self.path.length - self._s_prev


class StationKeeper:
    """Holding a moored vessel at its berth point without ever going astern.

    Body-frame position errors (e_u, e_v) become speed demands u_d = clip(e_u / T_p, u_f, u_h),
    v_d = clip(e_v / T_p, ±v_h) with T_p = 8 T_s; the surge floor u_f > 0 keeps the box
    u ≥ 0 of (3.3) (a vessel ahead of its point creeps at u_f instead of backing). The heading
    turns to ψ_d at |r_d| ≤ 0.6 r_max, r_d = wrap(ψ_d − ψ)/(4 T_s) (a 180° turn to the next
    departure in 84 s, within the 120 s service; at 0.3 r_max a hull that turned round at berth 6
    or 2 left 40–45° off its lane and lost 20 s at the departure). Each rate follows its demand
    through the model's own damping at the velocity relative to the known current (3.4)
    plus a proportional term: for surge τ_u = −X(ū − u_c) + m_u (u_d − u)/T_s with
    ū = max(u_d, u) (a hull arriving under way is not braked past u_d by its own drag), likewise
    sway (m_v, at v_d) and yaw (m_r, at r_d), clipped to the τ limits; the surge also cancels the
    coupling m_v v r at its mean over the step. τ_u is then raised until the surge that the
    nominal model (``env``, default: the known current) reaches one step ahead stays ≥ u_f / 2
    (the guard against going astern).
    """

    def __init__(self, params, limits: Limits, ts: float, u_floor_mps: float = 0.005, current_xy=(0.0, 0.0),
                 env=None) -> None:
        self.p, self.limits, self.ts = params, limits, float(ts)
        self.current_xy = np.asarray(current_xy, float)
        self.m_u = params.m - params.X_udot
        self.m_v = params.m - params.Y_vdot
        self.m_r = params.I_z - params.N_rdot
        self.u_floor = float(u_floor_mps)
        self.r_hold = 0.6 * float(limits.nu_max[2])
        # the nominal model (3.5) one step ahead: the surge guard of :meth:`force` (without
        # ``env``: the known current only)
        if env is None:
            cx, cy = (float(c) for c in self.current_xy)
            env = Environment(current_speed_mps=math.hypot(cx, cy), current_direction_rad=math.atan2(cy, cx))
        self._integ = Integrator(params, env, self.ts)

    def force(self, x: np.ndarray, pos: np.ndarray, heading_rad: float | None) -> np.ndarray:
        """τ that holds the vessel at ``pos`` (and turns it to ``heading_rad``), full scale."""
        p, ts = self.p, self.ts
        c, s = math.cos(x[2]), math.sin(x[2])
        ex, ey = pos[0] - x[0], pos[1] - x[1]
        e_u, e_v = c * ex + s * ey, -s * ex + c * ey
        tp = 8.0 * ts
        u, v, r = float(x[U]), float(x[U + 1]), float(x[U + 2])
        u_d = min(max(e_u / tp, self.u_floor), 0.5)
        v_d = min(max(e_v / tp, -0.3), 0.3)
        r_d = 0.0
        if heading_rad is not None:
            err = (heading_rad - x[2] + math.pi) % (2 * math.pi) - math.pi
            r_d = min(max(err / (4.0 * ts), -self.r_hold), self.r_hold)
        # damping acts on the velocity relative to the known current (3.4)
        uc = c * self.current_xy[0] + s * self.current_xy[1]
        vc = -s * self.current_xy[0] + c * self.current_xy[1]
        ur, vr = u_d - uc, v_d - vc
        # slowing down (u > u_d, a hull that reaches its berth under way): the damping is fed
        # forward at the measured speed, so that the proportional term alone brakes it to u_d in
        # one step; fed forward at u_d, the hull's own larger drag braked it past u_d to astern
        ur = max(ur, u - uc)
        # cancels the sway-yaw coupling m_v v r of (3.5) while turning at the berth, at its mean
        # over the step in which v and r ramp to v_d and r_d (at its start value it over-braked a
        # hull that arrived sliding sideways, to astern)
        vr_mean = (2.0 * v * r + v * r_d + v_d * r + 2.0 * v_d * r_d) / 6.0
        tau_u = (-(p.X_u + p.X_absu_u * abs(ur) + p.X_uuu * ur * ur) * ur + self.m_u * (u_d - u) / ts
                 - self.m_v * vr_mean)
        tau_v = -(p.Y_v + p.Y_absv_v * abs(vr)) * vr + self.m_v * (v_d - v) / ts
        tau_r = -(p.N_r + p.N_absr_r * abs(r_d)) * r_d + self.m_r * (r_d - r) / ts
        tau = np.clip(np.array([tau_u, tau_v, tau_r]), self.limits.tau_min, self.limits.tau_max)
        # guard: the surge the nominal model reaches in one step stays >= u_f / 2 (the
        # sway-yaw coupling of a hull turning at its berth otherwise pushed it astern)
        for _ in range(2):
            u_next = float(self._integ.step(np.asarray(x, float), tau)[U])
            if u_next >= 0.5 * self.u_floor:
                break
            tau[0] = min(tau[0] + self.m_u * (self.u_floor - u_next) / ts, float(self.limits.tau_max[0]))
        return tau


class FleetLegFollower(FleetController):
    """Fleet MPC with per-vessel legs that the ITT executor assigns and re-times."""

    def __init__(self, scenario, variant: str = "fast", brake_mps2: float | None = None,
                 accel_mps2: float | None = None, turn_rate_fraction: float = 0.9,
                 corner_radius_m: float = 150.0, keep_right_m: float | None = None,
                 final_speed_mps: float = 0.3, weights: TrackingWeights | None = None,
                 arrival_margin_s: float | None = None) -> None:
        super().__init__(None, variant)
        self.name = f"{self.name}-legs"
        self._scenario = scenario
        #: berth points vessels under way are cleared to moor at (:meth:`reserve_berths`)
        self.reserved: dict[str, np.ndarray] = {}
        vt = scenario.vessel_type
        base = LaneProfileSettings.for_hull(vt.params, vt.limits, scenario.fleet.safety_distance_m,
                                            turn_rate_fraction=turn_rate_fraction, corner_radius_m=corner_radius_m,
                                            final_speed_mps=final_speed_mps)
        # the reference profile of every leg (docstring of LaneProfileSettings.for_hull: 0.9 / 0.75
        # of a_max for the ramps, 0.9 r_max, 0.97 u_max, lanes 0.6 D_s to starboard)
        self.lane_settings = replace(
            base,
            brake_mps2=base.brake_mps2 if brake_mps2 is None else float(brake_mps2),
            accel_mps2=base.accel_mps2 if accel_mps2 is None else float(accel_mps2),
            keep_right_m=base.keep_right_m if keep_right_m is None else float(keep_right_m),
        )
        # lanes keep clear of the berths they pass ([berth_zones] lane_clearance_m)
        self.lane_settings = zone_lane_settings(scenario, self.lane_settings)
        ls = self.lane_settings
        self.brake_mps2, self.accel_mps2, self.turn_rate = ls.brake_mps2, ls.accel_mps2, ls.turn_rate_radps
        self.corner_radius_m, self.keep_right_m, self.final_speed_mps = ls.corner_radius_m, ls.keep_right_m, ls.final_speed_mps
        self.speed_cap_mps = ls.speed_cap_mps
        self._weights = LEG_WEIGHTS if weights is None else weights
        # punctuality margin: every leg is planned to end this long before the schedule's arrival
        # (the schedule plans zero slack, so any lag of the hull would otherwise be lateness)
        self.arrival_margin_s = float(scenario.fleet.arrival_margin_s if arrival_margin_s is None else arrival_margin_s)
        #: a leg assigned to a vessel at rest waits until it has turned to the leg (``PRE_TURN_DEG``)
        self._pre_turn = True

    def lane_profile(self, waypoints) -> LaneProfile:
        """The reference speed profile this follower would track on a lane (from rest to rest)."""
        return self.lane_settings.profile(waypoints)

    def _problem(self, scenario) -> FleetProblem:
        """The fleet problem with every vessel at its start on a stub route (legs come later)."""
        return problem_from_scenario(_with_stub_tasks(scenario), self.variant)

    def reset(self, scenario, vessel_ids: list[str]) -> None:
        self.setup(self._problem(scenario))
        if self._weights is not None:
            self.problem = replace(self.problem, weights=self._weights)
        vt = scenario.vessel_type
        self._keeper = StationKeeper(vt.params, vt.limits, float(scenario.sampling_time_s),
                                     current_xy=scenario.environment.current_xy, env=scenario.environment)
        self.held: dict[str, tuple[np.ndarray, float | None]] = {}
        #: legs assigned to a held vessel, waiting for it to turn to their first heading
        self._pending: dict[str, Leg] = {}
        self.last_hold_tau = {vid: np.zeros(NU) for vid in self.ids}
        for vid in self.ids:
            x = np.asarray(next(v.initial_state for v in scenario.vessels if v.id == vid), float)
            self.hold(vid, x[:2], float(x[2]))

    def _planner(self, vid: str, waypoints: np.ndarray, departure_s: float, arrival_s: float | None) -> LegPlanner:
        pb = self.problem
        return LegPlanner(
            vid, pb.params, pb.limits, pb.environment, pb.sampling_time_s, pb.horizon,
            np.asarray(waypoints, float), departure_s, arrival_s, pb.arrival_tolerance_m, pb.weights,
            speed_cap_mps=self.speed_cap_mps, brake_mps2=self.brake_mps2,
            accel_mps2=self.accel_mps2, turn_rate_radps=self.turn_rate, corner_radius_m=self.corner_radius_m,
            keep_right_m=self.keep_right_m, final_speed_mps=self.final_speed_mps,
            avoid_points=self.lane_settings.avoid_points, clearance_m=self.lane_settings.clearance_m,
        )  # fmt: skip

    def assign_leg(self, vessel: str, leg: Leg | None) -> None:
        if vessel not in self.planners:
            raise WaterborneError(f"fleet leg follower: unknown vessel {vessel!r}")
        i = self.ids.index(vessel)
        if leg is None:
            self.done[vessel] = True
            self.departures[i] = math.inf
            return
        if vessel in self.held and self._pre_turn:
            # from rest: turn on the spot to the leg's first heading before sailing it (starting a
            # leg 90-180° off it from rest dipped the surge below 0 while the hull swung round)
            pos, _ = self.held[vessel]
            self.held[vessel] = (pos, float(leg.route.headings[0]))
            self._pending[vessel] = leg
            return
        self._start(vessel, leg)

    def _start(self, vessel: str, leg: Leg) -> None:
        """Sail ``leg`` from now on (its planner replaces the station keeping)."""
        self._pending.pop(vessel, None)
        i = self.ids.index(vessel)
        arr = None if leg.preferred_arrival_s is None else float(leg.preferred_arrival_s) - self.arrival_margin_s
        new = self._planner(vessel, leg.route.waypoints, leg.departure_s, arr)
        # seed (3.11)-(3.12) from the force that held the vessel at the berth
        tau0 = self.last_hold_tau.get(vessel, np.zeros(NU))
        new.u_plan = np.tile(tau0, (new.Np, 1))
        new.tau_prev = tau0.copy()
        self.planners[vessel] = new
        self.departures[i] = leg.departure_s
        self.destinations[i] = np.asarray(leg.route.waypoints[-1], float)
        self.done[vessel] = False
        self.held.pop(vessel, None)

    def turning(self, vessel: str) -> bool:
        """Whether ``vessel`` is turning on the spot before it sails the leg it was given (:meth:`assign_leg`)."""
        return vessel in self._pending

    def set_reference(self, vessel: str, speed_mps: float | None = None, arrival_s: float | None = None) -> None:
        if arrival_s is not None and vessel in self._pending:
            leg = self._pending[vessel]
            self._pending[vessel] = Leg(route=leg.route, departure_s=leg.departure_s, speed_mps=leg.speed_mps,
                                        preferred_arrival_s=float(arrival_s))
        elif arrival_s is not None and vessel not in self.held:
            self.planners[vessel].arrival_s = float(arrival_s) - self.arrival_margin_s

    def _start_turned(self, states: dict[str, np.ndarray]) -> None:
        """Legs waiting for their hull to turn (:meth:`assign_leg`) start once it heads within
        ``PRE_TURN_DEG`` of the leg's first heading."""
        for vid, leg in list(self._pending.items()):
            err = (float(leg.route.headings[0]) - float(states[vid][2]) + math.pi) % (2 * math.pi) - math.pi
            if abs(err) <= math.radians(PRE_TURN_DEG):
                self._start(vid, leg)

    def hold(self, vessel: str, position, heading_rad: float | None = None) -> None:
        """Moored: out of the working set (3.7), PD station keeping at ``position`` (turning to
        ``heading_rad`` when given), as the LOS baseline holds at a berth."""
        i = self.ids.index(vessel)
        self._pending.pop(vessel, None)
        self.held[vessel] = (np.asarray(position, float).reshape(2).copy(), heading_rad)
        self.destinations[i] = np.asarray(position, float).reshape(2)
        self.departures[i] = math.inf  # not working: the fleet MPC gives no force
        self.done[vessel] = True

    def reserve_berths(self, taken: dict[str, tuple[float, float]]) -> None:
        """Berth points that a vessel under way is about to moor at: vessel -> (x, y). Until it is
        held there, the others' QPs keep D_s + ``OBSTACLE_MARGIN_M`` from that point as from a
        moored hull (:meth:`_set_obstacles`; rows only, the reference bends once the hull is
        moored), so that a vessel passing the berth is already on its way out when the hull arrives.
        On a generated 12-vessel port the lane 5 -> 3 passes berth 6 at 58 m; V6 sailing it was 125
        m from berth 6 when V2 moored there, its reference bent out only then, and it came within
        72 m of V2. (Bending the reference at once as well swung a hull at 5.4 m/s, 160 m from berth
        3 when another was cleared in, through a turn that took its sway to 112 % of the limit.)"""
        self.reserved = {v: np.asarray(p, float).reshape(2) for v, p in taken.items()}

    def _set_obstacles(self, states: dict[str, np.ndarray]) -> None:
        """Each sailing vessel keeps D_s + ``OBSTACLE_MARGIN_M`` from the stationary hulls (moored
        or holding: the vessels this follower holds) and from the berth points others are cleared
        to moor at (:meth:`reserve_berths`) within reach of its horizon, nearest first; a hull
        within D_s of the leg's destination is left out (it cannot be avoided there)."""
        pb = self.problem
        ds = float(self._scenario.fleet.safety_distance_m)
        reach = ds + float(pb.limits.nu_max[0]) * pb.sampling_time_s * pb.horizon + 50.0
        still = {vid: np.asarray(states[vid][:2], float) for vid in self.held}
        for vid, p in self.reserved.items():
            if vid not in self.held:
                still[vid] = p
        for vid, pl in self.planners.items():
            if vid in self.held or not isinstance(pl, LegPlanner):
                continue
            here = np.asarray(states[vid][:2], float)
            dest = pl.path.xy[-1]
            near = sorted((float(np.hypot(*(p - here))), o) for o, p in still.items()
                          if o != vid and np.hypot(*(p - here)) < reach and np.hypot(*(p - dest)) >= ds)
            pl.set_obstacles([still[o] for _, o in near], ds + OBSTACLE_MARGIN_M, ds + OBSTACLE_CLEARANCE_M,
                             rows_only=[k for k, (_, o) in enumerate(near) if o not in self.held])

    def observe_traffic(self, t_s: float, observations) -> None:
        """What the AGVs observe of the non-cooperative traffic at t (the harness calls this
        before :meth:`step`; :class:`~waterborne.guidance.colregs.TrafficObservation` each)."""
        self._traffic_obs = list(observations)

    def _set_traffic(self, t_s: float, states: dict[str, np.ndarray]) -> None:
        """Each sailing vessel keeps the ship domain from the traffic within reach of its horizon.

        For traffic vessel q (``[colregs]``, docs/traffic.md): D(i) = D_domain + g i T_s +
        ``TRAFFIC_MARGIN_M`` (the domain widened by the prediction's uncertainty growth g, plus the
        linearisation margin) and r_q(i) its prediction at t + i T_s (constant velocity, or the known
        track: :func:`~waterborne.guidance.colregs.predict`). A vessel farther than
        D(N_p) + (‖v_q‖ + u_max) N_p T_s cannot come within the domain inside the horizon and is left
        out; of the others the nearest ``MAX_TRAFFIC`` are rows (:meth:`LegPlanner.set_traffic`).
        """
        obs = getattr(self, "_traffic_obs", None) or []
        setup = getattr(self._scenario, "traffic", None)
        if setup is None or not setup.vessels or not setup.colregs.enabled:
            return
        from waterborne.guidance.colregs import predict

        cr = setup.colregs
        pb = self.problem
        ts, Np = float(pb.sampling_time_s), int(pb.horizon)
        i = np.arange(1, Np + 1)
        times = t_s + i * ts
        own_len = float(self._scenario.vessel_type.length_m)
        u_max = float(pb.limits.nu_max[0])
        preds = []
        for o in obs:
            dist = cr.domain(own_len, o.length_m) + cr.uncertainty_growth_mps * i * ts + TRAFFIC_MARGIN_M
            preds.append((o, predict(o, times), dist, float(dist[-1]) + (o.speed_mps + u_max) * Np * ts))
        for vid, pl in self.planners.items():
            if vid in self.held or not isinstance(pl, LegPlanner):
                continue
            pl.traffic_enabled = True
            here = np.asarray(states[vid][:2], float)
            near = sorted((float(np.hypot(*(o.position - here))), n) for n, (o, _r, _d, reach) in enumerate(preds)
                          if np.hypot(*(o.position - here)) < reach)
            pl.set_traffic([(preds[n][1], preds[n][2]) for _, n in near])

    def step(self, t_s: float, states: dict[str, np.ndarray]) -> ControlOutput:
        self._start_turned(states)
        self._set_obstacles(states)
        self._set_traffic(t_s, states)
        out = super().step(t_s, states)
        for vid, (pos, heading) in self.held.items():
            tau = self._keeper.force(np.asarray(states[vid], float), pos, heading)
            out.tau[vid] = tau
            self.last_hold_tau[vid] = tau.copy()
            out.done[vid] = vid not in self._pending  # turning to start a leg: not arrived anywhere
        for vid in self.ids:
            pl = self.planners[vid]
            if vid not in self.held and isinstance(pl, LegPlanner):
                row = out.log.setdefault(vid, {})
                row["cruise_ref_mps"] = float(pl.last_cruise_mps)
                row["u_ref_mpc_mps"] = float(pl.last_u_ref)
                row["path_s_m"] = float(pl.path_s_m)
        return out


def _with_stub_tasks(scenario):
    """A copy of ``scenario`` with one 1 m task per vessel at its start (fleet set-up only)."""
    from waterborne.port import Route
    from waterborne.scenario.model import Task

    out = []
    for v in scenario.vessels:
        x = np.asarray(v.initial_state, float)
        end = x[:2] + np.array([np.cos(x[2]), np.sin(x[2])])
        out.append(Task(vessel=v.id, route=Route(np.array([x[:2], end])), departure_s=0.0,
                        preferred_arrival_s=None, delay_tolerance_s=None, final_heading_rad=None))
    return replace(scenario, tasks=tuple(out))


def make_leg_follower(scenario, variant: str = "fast") -> FleetLegFollower:
    """Factory used by the ITT loop (``controller="dppf-ata-fast"`` and friends)."""
    return FleetLegFollower(scenario, variant)

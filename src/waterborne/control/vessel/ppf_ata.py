"""PPF-ATA: predictive path following with arrival-time awareness, Algorithm 4.1 (ch. 4.5).

Per control step k and vessel:

1. locate the path frame {p_j} of Definition 4.1 (advance j while x_pj > l_j);
2. higher level: exact arrival-step selection (4.16) from the lower level's state
   x_s,l(k) → along-track reference s^r(i|k), i = 1..Np, padded (4.17)
   (:class:`waterborne.guidance.arrival.ArrivalPlanner`);
3. successive linearisation (ch. 3.2, Figure 4.4) along the shifted previous inputs;
4. the MPC (4.27)–(4.29) with its binaries solved exactly by structure:

   * switching (4.21)–(4.22): a predicted along-track state that has passed l_j stays
     past it (b_p(i+1) ≤ b_p(i), the switch is one event per horizon), so b_p is fixed by
     one index m ∈ {0..Np}; every m the τ-box reach bound cannot exclude is solved;
   * obstacles (4.29g)–(4.29k): best-first branch and bound over the face each stage lies
     beyond, rooted at the problem without obstacle rows; a node whose predicted positions
     are all outside the enlarged rectangles is feasible for the MIQP, a violated stage
     branches into its four faces. Dropping constraints only lowers a QP's optimum, so
     node costs are valid bounds and the search is exact. With no obstacle in reach the
     root is already feasible and nothing is branched;

   each QP has the same matrices for every binary choice of a step (only bounds move,
   :mod:`waterborne.control.vessel.ppf_ata_qp`), solved by one warm-started OSQP instance;
5. apply τ(0|k), keep the plan as the next seed; the lower level moves to x_s,l(1|k).

Recovery (ch. 8.2.1 "decision recovery"): when no candidate QP is solved, the shifted tail
of the last plan is applied, the lower level advances along its last plan, and the step is
logged as an event starting with "recovery:".

Non-cooperative traffic (issue 15, docs/traffic.md): the harness hands the controller what
it observes (:meth:`PPFATAController.observe_traffic`); each vessel predicts every traffic
vessel in range over its horizon (constant velocity or the known track,
:func:`waterborne.guidance.colregs.predict`) and keeps the ship domain, widened with the
look-ahead, through one linearised distance row per stage (3.19) — convex rows, not
branched. COLREGs (rules 13–17, :mod:`waterborne.guidance.colregs`): as give-way vessel
(head-on, crossing give-way) the row's normal is turned counter-clockwise by up to
``starboard_bias_deg`` from the first risk of collision until the encounter clears, which
makes the QP pass on the side a turn to starboard gives; overtaking keeps plain rows; as
stand-on vessel the rows are left out (course and speed kept, rule 17(a)(i)) until the
tracker finds the give-way vessel failing (17(a)(ii), (b)). A step whose QP is infeasible
with the domain is retried asking no more distance than the seed keeps (but at least the
collision distance; logged "traffic: ..."), and then falls back on the recovery rule above.
"""

from __future__ import annotations

import heapq
import math
import time
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np
import osqp

from waterborne.control.base import ControlOutput
from waterborne.control.vessel.ppf_ata_active_set import FAILED, OPTIMAL, CondensedStep, WarmStart, shift_active, single_threaded_blas
from waterborne.control.vessel.ppf_ata_qp import QPLayout, StepProblem
from waterborne.errors import WaterborneError
from waterborne.control.fleet.warm_qp import edge_directions
from waterborne.guidance.arrival import ArrivalPlanner
from waterborne.guidance.colregs import GIVE_WAY, OVERTAKEN, OVERTAKING, STAND_ON, EncounterTracker, TrafficObservation, predict
from waterborne.guidance.path import PathFrames, wrap_angle
from waterborne.scenario.traffic import TrafficSetup
from waterborne.scenario.settings import PPFATASettings  # [controller.ppf_ata], read by the loader
from waterborne.vessel.linearize import Linearizer, shift_inputs
from waterborne.vessel.model import NU, PSI, U, V, X, Y

_REL_TOL = 1e-7
#: Objective cap of the heuristic incumbent QPs of the obstacle search,
#: factor·|root cost| + offset (model-scale cost units): speed only, not exactness.
_HEURISTIC_CAP_FACTOR = 50.0
_HEURISTIC_CAP_OFFSET = 10000.0
_BRANCH = "deepest"


def corner_margin(u_max: float, ts: float) -> float:
    """d_s = u_max T_s / (2√2): the corner-cutting margin of (4.29g)–(4.29j)."""
    return u_max * ts / (2.0 * math.sqrt(2.0))


@dataclass
class StepSolution:
    """The solved MPC of one step (what the tests and the bench inspect)."""

    cost: float  # J(k) of (4.28) at the optimum, model-scale units
    z: np.ndarray
    switch_index: int
    faces: dict[tuple[int, int], int]
    qps: int
    nodes: int
    node_limit_hit: bool = False


@dataclass
class Plan:
    """One step's plan of a vessel: inputs, states and the lower level (the next step's seed)."""

    u: np.ndarray  # (Np, 3) τ(i|k)
    x: np.ndarray  # (Np, 6) x(i|k), i = 1..Np
    s_l: np.ndarray  # (Np,)
    v_l: np.ndarray
    faces: dict = field(default_factory=dict)


class QPSolver:
    """One OSQP instance with the fixed sparsity of a :class:`QPLayout`; values/bounds updated per solve."""

    def __init__(self, layout: QPLayout, eps: float, max_iter: int, polish: bool) -> None:
        self.layout = layout
        self.eps, self.max_iter, self.polish = eps, max_iter, polish
        self._solver: osqp.OSQP | None = None
        self.data: np.ndarray | None = None
        self.q: np.ndarray | None = None
        self.l0 = self.u0 = None
        self.const = 0.0

    def load(self, prob: StepProblem) -> None:
        """New step: assemble values, push them into OSQP (one refactorisation)."""
        lay = self.layout
        data, q, l, u, _pose0, const = lay.assemble(prob)
        self.data, self.q, self.l0, self.u0, self.const = data, q, l, u, const
        if self._solver is None:
            s = osqp.OSQP()
            s.setup(lay.P, q, lay.a_matrix(data), l, u, verbose=False, eps_abs=self.eps, eps_rel=self.eps,
                    max_iter=self.max_iter, polishing=self.polish, warm_starting=True, check_termination=10,
                    eps_prim_inf=1e-4, eps_dual_inf=1e-4)
            self._solver = s
        else:
            self._solver.update(q=q, Ax=data, l=l, u=u)

    def solve(
        self, switch_index: int, faces: dict[tuple[int, int], int], warm: tuple[np.ndarray, np.ndarray] | None = None
    ) -> tuple[float, np.ndarray] | None:
        """(cost (4.28), z) for one binary choice, or None when infeasible / unsolved.

        ``warm``: (x, y) start; rho is reset each solve so that one candidate's adaptation
        (an infeasible one drives it far) does not carry over to the next.
        """
        lay = self.layout
        l, u = lay.bounds(self.l0, self.u0, switch_index, faces)
        s = self._solver
        s.update(l=l, u=u)
        s.update_settings(rho=0.1)
        if warm is not None:
            s.warm_start(x=warm[0], y=warm[1])
        res = s.solve(raise_error=False)
        self.last_iter = res.info.iter
        self.last_y = res.y
        if res.info.status_val not in (1, 2):
            return None
        z = res.x
        if res.info.status_val == 2:
            Az = lay.a_matrix(self.data) @ z
            if np.any(Az < l - 1e-3) or np.any(Az > u + 1e-3):
                return None
        return float(res.info.obj_val + self.const), z


class PPFATAVessel:
    """The PPF-ATA controller of one vessel (Algorithm 4.1)."""

    def __init__(self, scenario, vessel_id: str, settings: PPFATASettings) -> None:
        tasks = scenario.tasks_for(vessel_id)
        if not tasks:
            raise WaterborneError(f"{scenario.source or scenario.name}: vessel {vessel_id!r} has no task (ppf-ata needs a route)")
        task = tasks[0]
        self.id = vessel_id
        self.settings = st = settings
        vt = scenario.vessel_type
        self.params = vt.params
        self.limits = vt.limits
        self.ts = float(scenario.sampling_time_s)
        self.u_max = float(vt.limits.nu_max[0])  # surge bound of ν = (u, v, r)
        self.frames = PathFrames.from_route(task.route)
        self.s_tf = self.frames.total_length
        self.Np = st.horizon
        t_r = task.preferred_arrival_s
        dt = task.delay_tolerance_s or 0.0
        dep = task.departure_s
        if t_r is None:
            # no preferred time: earliest arrival the speed limit allows
            N = 0
            N_max = 0
        else:
            N = int(round((t_r - dep) / self.ts))
            N_max = int(round((t_r + dt - dep) / self.ts))
        self.N, self.N_max = N, N_max
        self.departure_step = int(round(dep / self.ts))
        self.planner = ArrivalPlanner(self.ts, self.u_max, self.s_tf, N, max(N, N_max), self.Np, scenario.scale, st.upper)
        self.linearizer = Linearizer(vt.params, scenario.environment, self.ts, self.Np)
        self.d_s = corner_margin(self.u_max, self.ts) if st.corner_margin else 0.0
        grow = self.d_s + st.obstacle_buffer_m
        self.obstacles = [o.inflated(grow) if grow > 0 else o for o in scenario.obstacles]
        width = vt.limits.nu_max - vt.limits.nu_min
        nu_lo = vt.limits.nu_min + st.nu_margin_frac * width
        nu_hi = vt.limits.nu_max - st.nu_margin_frac * width
        self.n_slots = min(len(self.obstacles), st.max_obstacle_slots)
        traffic = getattr(scenario, "traffic", None) or TrafficSetup()
        self.colregs = traffic.colregs
        self.length_m = float(vt.length_m)
        self.n_traffic = min(len(traffic.vessels), self.colregs.max_traffic_slots) if self.colregs.enabled else 0
        self.traffic_obs: list[TrafficObservation] = []
        self.tracker: EncounterTracker | None = None
        self.trust_radius = st.trust_radius_m if st.trust_radius_m is not None else self.u_max * self.ts

        def layout(slots: int) -> QPLayout:
            return QPLayout(self.Np, self.ts, scenario.scale, vt.params.mass_matrix, nu_lo, nu_hi,
                            vt.limits.tau_min, vt.limits.tau_max, self.u_max, st.mpc, slots, self.trust_radius,
                            self.n_traffic)

        # the obstacle-free layout solves every root; the one with obstacle rows only the B&B nodes
        self.layout = layout(0)
        self.solver = QPSolver(self.layout, st.osqp_eps, st.osqp_max_iter, st.polish)
        self.layout_obs = layout(self.n_slots) if self.n_slots else None
        self.solver_obs = QPSolver(self.layout_obs, st.osqp_eps, st.osqp_max_iter, st.polish) if self.n_slots else None
        self.tol_m = st.arrival_tolerance_m if st.arrival_tolerance_m is not None else scenario.fleet.arrival_tolerance_m
        self.reach_per_stage = None
        self.reset_state()

    def reset_state(self) -> None:
        self.j = 0
        self.psi_ref: float | None = None
        self.plan: Plan | None = None
        self.s_l: float | None = None
        self.v_l = 0.0
        self.k = 0
        self.done = False
        self.last: StepSolution | None = None
        self.arrival_step: int | None = None
        self._warm = None
        self.last_iters = 0
        self.last_fallbacks = 0
        self._prev_faces: dict = {}
        self._slots: list[int] = []

    # ------------------------------------------------------------------ problem data
    def _obstacle_slots(self, x: np.ndarray) -> list[int]:
        """Obstacles nearest to the vessel, at most the layout's slot count."""
        if not self.obstacles:
            return []
        d = [o.signed_distance(x[:2]) for o in self.obstacles]
        return list(np.argsort(d)[: self.n_slots])

    def step_problem(self, x: np.ndarray, s_ref: np.ndarray, u_seed: np.ndarray) -> tuple[StepProblem, Any]:
        """Linearise along the seed and gather the step's QP data (items 3–4 of Algorithm 4.1)."""
        fr, j = self.frames, self.j
        seed = self.linearizer.seed(x, u_seed)
        frame_a = fr.error_map(j, self.psi_ref)
        t = np.array([math.cos(fr.headings[j]), math.sin(fr.headings[j])])
        switch_row = (t, float(fr.lengths[j] + t @ fr.waypoints[j]))
        if j + 1 < fr.n_segments:
            psi_b = fr.next_heading_reference(self.psi_ref, j)
            frame_b = fr.error_map(j + 1, psi_b)
        else:
            frame_b = None
        slots = self._obstacle_slots(x)
        obstacles = [self.obstacles[i].halfplanes() for i in slots]
        # pad unused slots with the first obstacle (their rows stay free)
        while obstacles and len(obstacles) < self.n_slots:
            obstacles.append(obstacles[0])
        r_seed = seed.x[1:, :2]
        outside = (self.outside_rows(j, r_seed), self.outside_rows(j + 1, r_seed) if frame_b is not None else None)
        prob = StepProblem(seed.x, seed.u, seed.A, seed.B, float(self.s_l), float(self.v_l), np.asarray(s_ref),
                           frame_a, frame_b, switch_row, obstacles, outside)
        prob.traffic = self.traffic_rows(x, seed.x)
        self._slots = slots
        return prob, seed

    def traffic_rows(self, x: np.ndarray, seed_x: np.ndarray, degraded: bool = False) -> list[tuple[np.ndarray, np.ndarray]]:
        """Rows (C (Np, 2), rhs (Np,)) of C(i)·r(i) ≥ rhs(i) for the traffic in range (module docstring).

        r_q(i) is the prediction at t + i T_s, D(i) = D_domain + g i T_s the domain widened by the
        look-ahead (``degraded``: no more than the seed keeps, C(i)·(r⁰(i) − r_q(i)), and no less
        than the collision distance), C(i) the unit vector of
        (3.19) at the seed, turned counter-clockwise for a give-way own-ship
        (:func:`waterborne.control.fleet.warm_qp.edge_directions`); rhs = D + C·r_q. Nearest first,
        at most the layout's traffic slots; a stand-on own-ship not yet acting gets no row.
        """
        self.traffic_roles: dict[str, str] = {}
        if not self.n_traffic or not self.traffic_obs:
            return []
        cr = self.colregs
        ts = self.ts
        i = np.arange(1, self.Np + 1)
        t_now = self.traffic_obs[0].t_s
        r_seed = seed_x[1:, :2]
        rows = []
        obs = sorted(self.traffic_obs, key=lambda o: float(np.hypot(*(o.position - x[:2]))))
        for o in obs:
            if len(rows) >= self.n_traffic:
                break
            rng = float(np.hypot(*(o.position - x[:2])))
            reach = rng - o.speed_mps * self.Np * ts - self.u_max * self.Np * ts
            enc = self.tracker.active.get((self.id, o.id)) if self.tracker is not None else None
            if enc is None and reach > cr.domain(self.length_m, o.length_m):
                continue  # cannot come within the domain inside the horizon
            bias = 0.0
            if enc is not None:
                if enc.role == STAND_ON and not enc.stand_on_acting:
                    self.traffic_roles[o.id] = "stand-on"
                    continue
                if (enc.role == GIVE_WAY and enc.cls != OVERTAKING) or enc.role == STAND_ON:
                    bias = math.radians(cr.starboard_bias_deg)

                self.traffic_roles[o.id] = "give-way" if enc.role == GIVE_WAY else "stand-on acting"
            D0 = cr.domain(self.length_m, o.length_m)
            D = D0 + cr.uncertainty_growth_mps * i * ts
            r_q = predict(o, t_now + i * ts)
            _d0, C = edge_directions(r_seed, r_q, D0, pass_bias_rad=bias)
            if enc is not None and enc.cls == OVERTAKEN and (enc.role != STAND_ON or enc.stand_on_acting):
                # a faster vessel from astern cannot be outrun: the row's normal leans to the side of
                # its relative path own-ship is on (any unit normal keeps the row a safe inner
                # approximation of the domain's exterior), so the QP steps aside instead
                v_rel = o.velocity - (seed_x[1, :2] - x[:2]) / ts
                nrm = np.array([-v_rel[1], v_rel[0]]) / max(float(np.hypot(*v_rel)), 1e-9)
                side = 1.0 if nrm @ (x[:2] - o.position) >= 0 else -1.0
                C = C + 2.0 * side * nrm[None, :]
                C = C / np.linalg.norm(C, axis=1, keepdims=True)
            if degraded:
                # what the seed keeps, never less than the collision distance
                kept = np.einsum("ij,ij->i", C, r_seed - r_q)
                D = np.minimum(D, np.maximum(kept, cr.collision(self.length_m, o.length_m)))
            rows.append((C, D + np.einsum("ij,ij->i", C, r_q)))
        return rows

    def outside_rows(self, j: int, r_seed: np.ndarray) -> tuple[np.ndarray, float, np.ndarray] | None:
        """(o, c, window) of the outside-excursion rows of frame j (:mod:`~waterborne.control.vessel.ppf_ata_qp`).

        The cross-track error y_pj = −sin ψ_j (x − x_j) + cos ψ_j (y − y_j) of (4.5) is
        positive to the left; towards the outside of the turn from segment j−1 into j it is
        o·r + c = −sgn(ψ_j − ψ_j−1)·y_pj. ``window``: stages whose seed lies at most
        ``overshoot_window_m`` along segment j. None on the first segment, for a straight
        continuation, or when the window is 0.
        """
        fr = self.frames
        L_o = self.settings.overshoot_window_m
        if j < 1 or L_o <= 0.0:
            return None
        turn = wrap_angle(float(fr.headings[j] - fr.headings[j - 1]))
        if abs(turn) < 1e-9:
            return None
        sg = math.copysign(1.0, turn)
        G, h = fr.error_map(j, 0.0)  # row 1: y_pj = G[1]·(x, y, ψ) + h[1], independent of ψ
        window = fr.to_frame(r_seed, j)[:, 0] <= L_o
        return -sg * G[1, :2], float(-sg * h[1]), window

    def switch_candidates(self, prob: StepProblem) -> list[int]:
        """Every switch index m the problem admits, the seed's first, then by distance from it.

        m = Np (no switch inside the horizon) is always a candidate. A planned switch
        (m < Np) carries the trust region |t_j·Δr(i)| ≤ R_tr, so stage i can lie past l_j
        only if its seed is within R_tr of it, and before it only if its seed is at most
        R_tr past it; every other m is infeasible for the MIQP, so the list is exhaustive.
        """
        Np = self.Np
        if prob.frame_b is None:
            return [Np]
        t, bound = prob.switch_row
        xs = prob.seed_x[1:, :2] @ t - bound  # x_pj(i) − l_j of the seed, i = 1..Np
        R = self.trust_radius
        can_a = xs - R <= 0.0
        can_b = xs + R >= 0.0
        cands = [m for m in range(Np) if np.all(can_a[:m]) and np.all(can_b[m:])] + [Np]
        m_seed = int(np.argmax(xs > 0)) if np.any(xs > 0) else Np
        cands.sort(key=lambda m: (abs(m - m_seed), m))
        return cands

    def _face_reachable(self, prob: StepProblem, s: int, i: int, f: int, m: int) -> bool:
        """Can stage i+1 lie beyond face f of slot s? Only the trust region (m < Np) can exclude it.

        The trust region bounds t_j·Δr only; a face whose normal has a component across
        the path is always reachable, one parallel to t_j only within R_tr of the seed.
        """
        if m >= self.Np:
            return True
        Ah, bh = prob.obstacles[s]
        t = prob.switch_row[0]
        nrm = np.array([-t[1], t[0]])
        if abs(Ah[f] @ nrm) > 1e-6:
            return True
        r0 = prob.seed_x[i + 1, :2]
        return bool(Ah[f] @ r0 + self.trust_radius * abs(Ah[f] @ t) >= bh[f] - 1e-9)

    def _side_faces(self, prob: StepProblem, z: np.ndarray, faces: dict, side: int, m: int) -> dict:
        """Faces for every stage inside an enlarged obstacle for one way of meeting it.

        ``side`` 2 / 3: pass on the left / right — a stage within the obstacle's length goes
        beyond that side, one nearer an end beyond the front or back face. ``side`` 1: stop
        in front — every such stage stays before the front face. These give incumbents
        quickly; the branch and bound then proves or improves them.
        """
        lay = self.layout
        r = z[lay.o_dx : lay.o_sl].reshape(self.Np, 6)[:, [X, Y]] * lay.L + prob.seed_x[1:, :2]
        out = dict(faces)
        for s, (Ah, bh) in enumerate(prob.obstacles[: self.n_slots]):
            gap = Ah @ r.T - bh[:, None]  # (4, Np): ≥ 0 beyond face f
            inside = np.all(gap < 0, axis=0)
            for i in np.flatnonzero(inside):
                if (s, int(i)) in out:
                    continue
                if side in (0, 1):
                    out[(s, int(i))] = side
                    continue
                # along-axis faces 0 (after) and 1 (before): the nearer one if the stage is near an end
                f_along = 0 if gap[0, i] > gap[1, i] else 1
                depth_along = -gap[f_along, i]
                depth_side = -gap[side, i]
                reach = self._face_reachable(prob, s, int(i), f_along, m)
                out[(s, int(i))] = f_along if (depth_along < depth_side and reach) else side
        return out

    def _shifted_faces(self) -> dict:
        """The previous step's obstacle faces one stage earlier, in this step's slots."""
        prev = self._prev_faces
        if not prev:
            return {}
        slot_of = {ob: s for s, ob in enumerate(self._slots)}
        return {(slot_of[ob], i - 1): f for (ob, i), f in prev.items() if i >= 1 and ob in slot_of}

    def _first_violation(self, prob: StepProblem, z: np.ndarray, faces: dict) -> tuple[int, int] | None:
        """(slot, stage) of a predicted position inside an enlarged obstacle, not yet branched.

        Rule ``_BRANCH``: "deepest" inside, "earliest" or "latest" stage.
        """
        lay = self.layout
        r = z[lay.o_dx : lay.o_sl].reshape(self.Np, 6)[:, [X, Y]] * lay.L + prob.seed_x[1:, :2]
        best_key, viol = None, None
        for s, (Ah, bh) in enumerate(prob.obstacles[: self.n_slots]):
            depth = np.min(bh[None, :] - r @ Ah.T, axis=1)  # > 0 strictly inside
            for i in np.flatnonzero(depth > 1e-6):
                if (s, int(i)) in faces:
                    continue
                key = {"deepest": -float(depth[i]), "earliest": int(i), "latest": -int(i)}[_BRANCH]
                if best_key is None or key < best_key:
                    best_key, viol = key, (s, int(i))
        return viol

    def solve_step(self, prob: StepProblem, candidates: list[int] | None = None, max_nodes: int | None = None) -> StepSolution | None:
        """Minimisation of (4.27) over the binaries by the structured search (module docstring).

        Switching: exhaustive over the trust-region-admissible indices. Obstacles: an
        incumbent from passing each obstacle on either side, then best-first branch and
        bound over single-stage faces; exact unless the node limit stops it (reported in
        ``node_limit_hit``). Every QP is solved on the condensed problem by the dual
        active-set method of :mod:`waterborne.control.vessel.ppf_ata_active_set`, warm-started from the
        parent node and cut off once its objective reaches the incumbent (an exact prune);
        OSQP is the fallback when the dense method fails.
        """
        with single_threaded_blas():
            return self._solve_step(prob, candidates, max_nodes)

    def _qp(self, which: int, prob: StepProblem, m: int, faces: dict, warm: list[int] | None, cutoff: float):
        """One binary choice: (cost, z, active ids) or None when infeasible or proven ≥ ``cutoff``.

        ``which`` 0: the layout without obstacle rows (roots), 1: with them (nodes).
        """
        ctx = self._ctx
        cs = ctx["cs"][which]
        if cs is None:
            lay = self.layout if which == 0 else self.layout_obs
            cs = ctx["cs"][which] = CondensedStep(lay, prob, lay.assemble(prob))
        status, cost, z, act = cs.solve(m, faces, warm, cutoff)
        ctx["iters"] += cs.last_iter
        ctx["qps"] += 1
        if status == OPTIMAL:
            return cost, z, act
        if status != FAILED:
            return None
        # dense method failed (numerics, iteration limit): the sparse QP through OSQP
        ctx["fallbacks"] += 1
        solver = self.solver if which == 0 else self.solver_obs
        if not ctx["osqp"][which]:
            solver.load(prob)
            ctx["osqp"][which] = True
        sol = solver.solve(m, faces)
        ctx["iters"] += solver.last_iter
        if sol is None:
            return None
        return sol[0], sol[1], None

    def _incumbent_by_sides(self, prob: StepProblem, m: int, root_cost: float, root_z: np.ndarray, root_act,
                            best: StepSolution | None) -> StepSolution | None:
        """Incumbents for the obstacle search of one switching candidate m (a heuristic).

        Seeds: the previous step's faces shifted by one stage (receding horizon), then passing
        each obstacle on the left / right / stopping in front; the faces of (4.29g)–(4.29k) are
        refined until no stage is inside. Their QPs are cut off at a generous cap, which only
        saves time: the branch and bound of :meth:`_solve_step` is what proves optimality.
        Returns the better of ``best`` and what was found.
        """
        hcap = _HEURISTIC_CAP_FACTOR * abs(root_cost) + _HEURISTIC_CAP_OFFSET

        def better(c: float) -> bool:
            return best is None or c < best.cost * (1 - _REL_TOL) - 1e-12

        def hcut() -> float:
            return min(np.inf if best is None else best.cost * (1 - _REL_TOL) - 1e-12, hcap)

        seeds: list[tuple[dict, int]] = []
        shifted = self._shifted_faces()
        if shifted:
            sides = [f for f in shifted.values() if f in (2, 3)]
            seeds.append((shifted, max(set(sides), key=sides.count) if sides else 2))
        seeds += [({}, 2), ({}, 3), ({}, 1)]
        for faces, side in seeds:
            zz, ww = root_z, root_act
            for _ in range(6):
                faces = self._side_faces(prob, zz, faces, side, m)
                sol = self._qp(1, prob, m, faces, ww, hcut())
                if sol is None:
                    # infeasible or above the cut: when the side is out of reach for the
                    # first stages, keep the earliest one in front
                    first_side = sorted(k for k, f in faces.items() if f == side)
                    if side == 1 or not first_side or best is not None:
                        break
                    faces = dict(faces)
                    faces[first_side[0]] = 1
                    continue
                if self._first_violation(prob, sol[1], faces) is None:
                    if better(sol[0]):
                        best = StepSolution(sol[0], sol[1].copy(), m, dict(faces), 0, 0)
                    break
                zz, ww = sol[1], sol[2]
        return best

    def _solve_step(self, prob: StepProblem, candidates: list[int] | None, max_nodes: int | None) -> StepSolution | None:
        st = self.settings
        node_cap = st.max_nodes if max_nodes is None else max_nodes
        self._ctx = {"cs": [None, None], "osqp": [False, False], "iters": 0, "qps": 0, "fallbacks": 0}
        cands = self.switch_candidates(prob) if candidates is None else candidates
        best: StepSolution | None = None
        nodes = 0
        limit_hit = False
        has_obs = bool(prob.obstacles) and self.n_slots > 0
        warm = self._warm

        def better(c: float) -> bool:
            return best is None or c < best.cost * (1 - _REL_TOL) - 1e-12

        def cutoff() -> float:
            return np.inf if best is None else best.cost * (1 - _REL_TOL) - 1e-12

        for m in cands:
            # root: no obstacle rows (a relaxation of every node below it)
            sol = self._qp(0, prob, m, {}, warm, cutoff())
            if sol is None or not better(sol[0]):
                continue
            cost, z, act = sol
            if act is not None:
                warm = act
            viol = self._first_violation(prob, z, {}) if has_obs else None
            if viol is None:
                best = StepSolution(cost, z.copy(), m, {}, 0, 0)
                continue
            root_cost, root_z, root_act = cost, z, act
            best = self._incumbent_by_sides(prob, m, root_cost, root_z, root_act, best)
            # exact search: best-first over the faces of violated stages; a node is cut off
            # once its objective reaches the incumbent (a valid bound: it only grows below it)
            heap: list[tuple[float, int, dict, list | None]] = [(root_cost, 0, {}, root_act)]
            counter = 1
            first = True
            while heap:
                bound, _, faces, wact = heapq.heappop(heap)
                if not better(bound):
                    continue
                if first:
                    cost, z, act = root_cost, root_z, root_act
                    first = False
                else:
                    if nodes >= node_cap:
                        limit_hit = True
                        break
                    sol = self._qp(1, prob, m, faces, wact, cutoff())
                    nodes += 1
                    if sol is None or not better(sol[0]):
                        continue
                    cost, z, act = sol
                viol = self._first_violation(prob, z, faces)
                if viol is None:
                    best = StepSolution(cost, z.copy(), m, dict(faces), 0, 0)
                    continue
                for f in range(4):
                    if not self._face_reachable(prob, viol[0], viol[1], f, m):
                        continue
                    child = dict(faces)
                    child[viol] = f
                    heapq.heappush(heap, (cost, counter, child, act))
                    counter += 1
        ctx = self._ctx
        self.last_iters = ctx["iters"]
        self.last_fallbacks = ctx["fallbacks"]
        if best is None:
            return None
        if warm is not None:
            self._warm = shift_active(self.layout, warm.active if isinstance(warm, WarmStart) else list(warm))
        best.qps, best.nodes, best.node_limit_hit = ctx["qps"], nodes, limit_hit
        return best

    def advance_frame(self, x: np.ndarray) -> list[int]:
        """The path frame (Definition 4.1) of the measured position and the heading
        representative (4.4) carried along each switch; returns the segments switched to."""
        fr = self.frames
        j_new = fr.locate(x[:2], self.j)
        switched: list[int] = []
        if self.psi_ref is None:
            self.psi_ref = fr.heading_reference(x[PSI], j_new)
        else:
            while self.j < j_new:
                self.psi_ref = fr.next_heading_reference(self.psi_ref, self.j)
                self.j += 1
                switched.append(self.j)
        self.j = j_new
        return switched

    # ------------------------------------------------------------------ control step
    def _solve_keeping_domain(self, prob: StepProblem, x: np.ndarray, k: int, events: list[str]) -> StepSolution | None:
        """The MPC of the step; with traffic and no plan keeping the domain, the degraded rows
        (the seed's distance, at least the collision distance; module docstring)."""
        sol = self.solve_step(prob)
        if sol is None and prob.traffic:
            # no plan keeps the ship domain: keep the collision distance only, then recovery
            prob.traffic = self.traffic_rows(x, prob.seed_x, degraded=True)
            self._warm = None
            sol = self.solve_step(prob)
            events.append(f"traffic: vessel {self.id} step {k} domain infeasible, the seed's distance kept (at least the collision distance)"
                          + ("" if sol is not None else "; no plan"))
        return sol

    def box_excess(self, nu: np.ndarray) -> float:
        """How far ν lies outside the box (3.3) ν_min ≤ ν ≤ ν_max, as the largest fraction of
        a component's box width (0 inside)."""
        lim = self.limits
        width = np.maximum(lim.nu_max - lim.nu_min, 1e-12)
        over = np.maximum(np.maximum(lim.nu_min - nu, nu - lim.nu_max), 0.0) / width
        return float(np.max(over))

    def _relinearize(self, prob: StepProblem, sol: StepSolution | None, x: np.ndarray, k: int,
                     s_ref: np.ndarray, events: list[str]) -> tuple[StepProblem, StepSolution | None, int]:
        """Successive linearisation (ch. 3.2) carried on while the plan's first input breaks the ν box.

        The QP keeps the linear prediction ν_lin(1) = ν⁰(1) + Δν(1), Δx(1) = B(0)Δu(0), inside
        [ν_min + m, ν_max − m] (m = ``nu_margin_frac`` of the width). The plant follows the
        nonlinear map x(k+1) = F(x(k), u⁰(0) + Δu(0)), whose Coriolis and damping terms
        (the surge row carries (m − Y_v̇) v r) are bilinear in ν: when the plan departs far
        from its seed (a manoeuvre swung round, τ_r from one bound to the other) the error
        e = ν_F(1) − ν_lin(1) is second order in Δu and outgrows the margin. Here
        ν_F(1) = F(x(k), τ(0|k)) is evaluated with the prediction model, and while it leaves
        the box (at most ``relinearize_max`` times):

        1. first, the QP is linearised again along the plan's own inputs (u⁰ ← τ(·|k)): the
           new Δu is small and e with it;
        2. then, as iterates along a fresh seed can swing between two manoeuvres, the
           linearisation is kept and the stage-1 box is shifted by the error measured at the
           last iterate, ν_min + m − e ≤ ν_lin(1) ≤ ν_max − m − e (a fixed point on e, which
           varies slowly once the linearisation is kept).

        The iterate with the least excess is applied (an iterate without a plan ends the
        loop). Returns (problem, solution, iterations done).
        """
        n_max = self.settings.relinearize_max
        lay = self.layout
        done = 0
        best = None  # (excess, prob, sol, slots)
        while sol is not None:
            u_plan = np.clip(lay.inputs(sol.z, prob.seed_u), self.limits.tau_min, self.limits.tau_max)
            nu_f = self.predict_next(x, u_plan[0])[U:]  # ν = (u, v, r) of F(x(k), τ(0|k))
            excess = self.box_excess(nu_f)
            if best is None or excess < best[0]:
                best = (excess, prob, sol, list(self._slots))
            if excess <= 0.0 or done >= n_max:
                break
            done += 1
            if done == 1:
                prob_n, _seed = self.step_problem(x, s_ref, u_plan)
            else:
                nu_lin = lay.states(sol.z, prob.seed_x)[0, U:]
                prob_n = replace(prob, nu_error_1=nu_f - nu_lin)
            sol = self._solve_keeping_domain(prob_n, x, k, events)
            prob = prob_n
        if best is None:
            return prob, sol, done
        excess, prob, sol, self._slots = best
        if excess > 0.0:
            events.append(f"relinearize: vessel {self.id} step {k} the plan's first input still takes nu "
                          f"{100 * excess:.2f} % of its box width outside after {done} iteration(s)")
        return prob, sol, done

    def predict_next(self, x: np.ndarray, tau: np.ndarray) -> np.ndarray:
        """x(k+1) = F(x(k), τ) through the prediction model's discrete map (the seed's RK4)."""
        return self.linearizer.step(x, tau)

    def step(self, k: int, x: np.ndarray) -> tuple[np.ndarray, dict[str, float], list[str]]:
        events: list[str] = []
        t0 = time.perf_counter()
        c0 = time.process_time()
        fr = self.frames
        x = np.asarray(x, float)
        if k < self.departure_step:
            return np.zeros(NU), {"recovery": 0.0}, events
        # 1. path frame (Definition 4.1) and heading representative (4.4)
        for j in self.advance_frame(x):
            events.append(f"switch: vessel {self.id} step {k} to segment {j}")
        # lower level initial state: the start of the path at rest (4.6: the task covers the
        # whole path length s_tf from the origin terminal, whatever the vessel's offset)
        if self.s_l is None:
            self.s_l = 0.0
            self.v_l = 0.0
        # 2. higher level
        kk = k - self.departure_step
        plan_up = self.planner.plan(kk, self.s_l, self.v_l)
        if plan_up.window_extended:
            events.append(f"arrival window: vessel {self.id} step {k} cannot arrive by N_max, earliest step {plan_up.arrival_step} taken")
        # 3. seed
        u_seed = np.zeros((self.Np, NU)) if self.plan is None else shift_inputs(self.plan.u)
        u_seed = np.clip(u_seed, self.limits.tau_min, self.limits.tau_max)
        prob, _seed = self.step_problem(x, plan_up.s_ref, u_seed)
        # 4. MPC
        sol = self._solve_keeping_domain(prob, x, k, events)
        prob, sol, relin = self._relinearize(prob, sol, x, k, plan_up.s_ref, events)
        recovery = 0.0
        lay = self.layout
        if sol is not None:
            u_plan = lay.inputs(sol.z, prob.seed_u)
            x_plan = lay.states(sol.z, prob.seed_x)
            s_pl, v_pl = lay.lower_level(sol.z)
            self.plan = Plan(np.clip(u_plan, self.limits.tau_min, self.limits.tau_max), x_plan, s_pl, v_pl, sol.faces)
            self.last = sol
            self._prev_faces = {(self._slots[sl], i): f for (sl, i), f in sol.faces.items()}
            if sol.node_limit_hit:
                events.append(f"obstacle search: vessel {self.id} step {k} node limit {self.settings.max_nodes} reached, best found applied")
        else:
            recovery = 1.0
            if self.plan is None:
                self.plan = Plan(u_seed, prob.seed_x[1:], np.full(self.Np, self.s_l), np.zeros(self.Np))
            else:
                p = self.plan
                self.plan = Plan(shift_inputs(p.u), np.vstack([p.x[1:], p.x[-1:]]), np.append(p.s_l[1:], p.s_l[-1]),
                                  np.append(p.v_l[1:], p.v_l[-1]), {})
            events.append(f"recovery: vessel {self.id} step {k} infeasible, shifted tail applied")
        tau = self.plan.u[0].copy()
        # 5. lower level moves along its plan
        s_l_k = float(self.s_l)
        self.s_l, self.v_l = float(self.plan.s_l[0]), float(max(0.0, self.plan.v_l[0]))
        # errors of the measured state (4.20) and arrival
        e = fr.tracking_errors(x, self.j, 0.0, self.psi_ref)
        s_vessel = e[0]
        dist_end = float(np.hypot(*(x[:2] - fr.end)))
        speed = float(np.hypot(x[U], x[V]))
        if not self.done and dist_end <= self.tol_m and speed <= self.settings.arrival_speed_mps:
            self.done = True
            self.arrival_step = k
        log = {
            "segment": float(self.j),
            "cross_track_m": float(e[1]),
            "heading_err_rad": float(e[2]),
            "along_track_m": float(s_vessel),
            "along_track_err_m": float(s_vessel - s_l_k),
            "s_lower_m": s_l_k,
            "s_upper_next_m": float(plan_up.s_ref[0]),
            "lower_upper_err_m": float(self.s_l - plan_up.s_ref[0]),
            "arrival_step_planned": float(plan_up.arrival_step + self.departure_step),
            "arrival_time_planned_s": float((plan_up.arrival_step + self.departure_step) * self.ts),
            "solve_ms": (time.perf_counter() - t0) * 1e3,
            "solve_cpu_ms": (time.process_time() - c0) * 1e3,  # the same step in CPU time (load-independent)
            "qps": float(sol.qps if sol else 0),
            "osqp_iter": float(self.last_iters),  # active-set iterations (+ OSQP iterations of fallbacks)
            "qp_fallbacks": float(self.last_fallbacks),
            "switch_index": float(sol.switch_index if sol else -1),
            "recovery": recovery,
            "relinearizations": float(relin),
        }
        if self.n_traffic:
            log["traffic_rows"] = float(len(prob.traffic))
            log["colregs_give_way"] = float(any(r != "stand-on" for r in getattr(self, "traffic_roles", {}).values()))
        self.k = k
        return tau, log, events


class PPFATAController:
    """PPF-ATA for every vessel of a scenario, each with its own task (ch. 4: one vessel)."""

    name = "ppf-ata"

    def __init__(self, settings: PPFATASettings | None = None) -> None:
        self._settings = settings
        self.vessels: dict[str, PPFATAVessel] = {}
        self.ts = 1.0

    def reset(self, scenario, vessel_ids: list[str]) -> None:
        st = self._settings or scenario.controller.ppf_ata
        self.ts = float(scenario.sampling_time_s)
        self.vessels = {vid: PPFATAVessel(scenario, vid, st) for vid in vessel_ids}
        traffic = getattr(scenario, "traffic", None) or TrafficSetup()
        self.tracker = EncounterTracker(traffic.colregs, scenario.vessel_type.length_m)
        self._traffic: list[TrafficObservation] = []
        for v in self.vessels.values():
            v.tracker = self.tracker

    def observe_traffic(self, t_s: float, observations: list[TrafficObservation]) -> None:
        """What the AGVs observe of the non-cooperative traffic at t (called by the harness before :meth:`step`)."""
        self._traffic = list(observations)

    def step(self, t_s: float, states: dict[str, np.ndarray]) -> ControlOutput:
        k = int(round(t_s / self.ts))
        out = ControlOutput(tau={}, log={}, events=[], done={})
        for vid, ctrl in self.vessels.items():
            if ctrl.done:
                out.tau[vid] = np.zeros(NU)
                out.done[vid] = True
                continue
            if self._traffic and ctrl.n_traffic:
                x = states[vid]
                c, s = math.cos(x[PSI]), math.sin(x[PSI])
                v_own = np.array([c * x[U] - s * x[V], s * x[U] + c * x[V]])
                for o in self._traffic:
                    n_before = len(self.tracker.closed)
                    enc = self.tracker.update(t_s, vid, x, v_own, o)
                    if enc is not None and enc.events:
                        out.events.extend(enc.events)
                        enc.events = []
                    if len(self.tracker.closed) > n_before:
                        out.events.extend(self.tracker.closed[-1].events)
                        self.tracker.closed[-1].events = []
            ctrl.traffic_obs = self._traffic
            tau, log, ev = ctrl.step(k, states[vid])
            out.tau[vid] = tau
            out.log[vid] = log
            out.events.extend(ev)
            out.done[vid] = ctrl.done
        return out


def make_controller(scenario) -> PPFATAController:
    """Factory used by ``waterborne simulate --controller ppf-ata``; settings from ``[controller.ppf_ata]``."""
    return PPFATAController(scenario.controller.ppf_ata)

"""The PPF-ATA vessel (ch. 4.5) as the fleet's local problem: DPPF-ATA of ch. 5 proper.

:class:`PPFATAPlanner` adapts :class:`waterborne.control.vessel.ppf_ata.PPFATAVessel` to the
:class:`~waterborne.control.fleet.tracking.LocalPlanner` protocol by splitting its step
(Algorithm 4.1) in two halves around the coupled solve:

* ``prepare``: path frame (Definition 4.1), higher-level arrival planning (4.16), shifted
  seed and linearisation (3.11)–(3.18), then the vessel's own MIQP (4.27)–(4.29) to fix its
  binaries (switch index of (4.21)–(4.22), obstacle faces of (4.29g)–(4.29k)); the QP with
  those binaries fixed (:func:`~waterborne.control.vessel.ppf_ata_qp.build_local_qp`) is the local
  problem ADMM couples — its positions are ``pos_sel z + pos_off``, full-scale metres;
* ``commit``: the plan of the coupled solution z (inputs, states, lower-level double
  integrator), τ(0|k) applied, the lower level advanced, arrival (4.30) checked.

The binaries are those of the uncoupled optimum of the step; the coupling moves the
continuous plan only. Selected with ``local = "ppf_ata"`` in the scenario's
``[controller.admm]`` / ``[controller.fast_admm]`` / ``[controller.central]``.
"""

from __future__ import annotations

import math

import numpy as np

from waterborne.control.fleet.messages import LocalQP
from waterborne.control.vessel.ppf_ata import PPFATASettings, PPFATAVessel, Plan
from waterborne.control.vessel.ppf_ata_qp import build_local_qp
from waterborne.vessel import NU
from waterborne.vessel.linearize import shift_inputs


class PPFATAPlanner:
    """One vessel's PPF-ATA problem behind the fleet's prepare/commit protocol."""

    def __init__(self, scenario, vessel_id: str, settings: PPFATASettings | None = None) -> None:
        st = settings or scenario.controller.ppf_ata
        self.vessel_id = vessel_id
        self.v = PPFATAVessel(scenario, vessel_id, st)
        self.u_plan = np.zeros((self.v.Np, NU))
        self._ctx: tuple | None = None

    def prepare(self, t_s: float, x: np.ndarray) -> LocalQP:
        """Items 1–4 of Algorithm 4.1 up to the QP with the step's binaries fixed."""
        v = self.v
        x = np.asarray(x, float)
        k = int(round(t_s / v.ts))
        fr = v.frames
        v.advance_frame(x)
        if v.s_l is None:
            xp = fr.to_frame(x[:2], v.j)
            v.s_l = float(np.clip(fr.along_track(xp[0], v.j), 0.0, v.s_tf))
            v.v_l = 0.0
        plan_up = v.planner.plan(max(k - v.departure_step, 0), v.s_l, v.v_l)
        u_seed = np.zeros((v.Np, NU)) if v.plan is None else shift_inputs(v.plan.u)
        u_seed = np.clip(u_seed, v.limits.tau_min, v.limits.tau_max)
        prob, _ = v.step_problem(x, plan_up.s_ref, u_seed)
        cands = v.switch_candidates(prob)
        if len(cands) == 1 and not (prob.obstacles and v.n_slots):
            m, faces = cands[0], {}  # nothing to choose: no switch in reach, no obstacle
        else:
            sol = v.solve_step(prob)
            m = sol.switch_index if sol is not None else v.Np
            faces = dict(sol.faces) if sol is not None else {}
        layout = v.layout_obs if (faces and v.layout_obs is not None) else v.layout
        qp = build_local_qp(layout, prob, m, faces)
        self._ctx = (k, prob, qp, x)
        return LocalQP(P=qp.P, q=qp.q, A=qp.A, l=qp.l, u=qp.u, pos_sel=qp.pos_sel, pos_off=qp.pos_off, const=qp.constant)

    def _apply(self, plan: Plan) -> np.ndarray:
        v = self.v
        k, _, _, x = self._ctx
        v.plan = plan
        v.s_l, v.v_l = float(plan.s_l[0]), float(max(0.0, plan.v_l[0]))
        v.k = k
        self.u_plan = plan.u.copy()
        return plan.u[0].copy()

    def commit(self, z: np.ndarray) -> np.ndarray:
        """Item 5: the coupled solution becomes the plan (and the next seed); τ(0|k)."""
        _, prob, qp, _ = self._ctx
        lay = qp.layout
        u = np.clip(lay.inputs(z, prob.seed_u), self.v.limits.tau_min, self.v.limits.tau_max)
        s_pl, v_pl = lay.lower_level(z)
        return self._apply(Plan(u, lay.states(z, prob.seed_x), s_pl, v_pl, dict(qp.faces)))

    def fallback(self) -> np.ndarray:
        """Recovery of ch. 4: the shifted tail of the last plan (or the seed)."""
        v = self.v
        _, prob, _, _ = self._ctx
        if v.plan is None:
            plan = Plan(prob.seed_u.copy(), prob.seed_x[1:], np.full(v.Np, v.s_l), np.zeros(v.Np))
        else:
            p = v.plan
            plan = Plan(shift_inputs(p.u), np.vstack([p.x[1:], p.x[-1:]]), np.append(p.s_l[1:], p.s_l[-1]),
                         np.append(p.v_l[1:], p.v_l[-1]), {})  # fmt: skip
        return self._apply(plan)

    def arrived(self, x: np.ndarray) -> bool:
        """(4.30)/(3.7): within the arrival tolerance of the final waypoint and slow enough."""
        v = self.v
        dist = float(np.hypot(*(np.asarray(x[:2]) - v.frames.end)))
        speed = float(math.hypot(x[3], x[4]))
        return dist <= v.tol_m and speed <= v.settings.arrival_speed_mps

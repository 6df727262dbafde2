"""Cost-effective robust distributed MPC (RDMPC) of ch. 6: ``waterborne simulate --controller rdmpc``.

Per control step and coupled subgraph G(k) (graph, working set, seeds: the ch. 5 fleet
controller, :class:`~waterborne.control.fleet.controller.FleetController`, which this subclasses):

1. every vessel linearises along its shifted seed with the disturbance at its mean b̄
   (ch. 3.2), computes the time-varying LQR gains (6.10)–(6.11) and its tube widths per
   unit bound z (6.22)–(6.27) (:mod:`waterborne.control.robust.tube`);
2. the tightened nominal problem (Problem 2, (6.16) with (6.32)–(6.35)) is built with one
   SOS1 probability set a(k) over the bound grid Z (6.2)–(6.4), shared by the subgraph:

       min Σ_p J_p(Δū_p) + Q_p (1 − a·P)
       s.t. speed rows   ν_min + w_ν(i) Z·a ≤ ν⁰(i) + Δν̄(i) ≤ ν_max − w_ν(i) Z·a    (6.25)
            input rows   τ_min + w_τ(i) Z·a ≤ u⁰(i) + Δū(i) ≤ τ_max − w_τ(i) Z·a     (6.26)–(6.27)
            coupling     C(i)·(r̄_p(i) − r̄_q(i)) − (b_p(i) + b_q(i)) Z·a ≥ D_s       (6.29)–(6.31)
            Σ a = 1, a ∈ {0, 1}^{n_b}                                                 (6.35)

   The tightening is linear in z = Z·a because the offsets (6.23) are √Σ z‖cΘ(i)‖₁;
3. the problem is solved exactly by the SOS1 branch & bound of :mod:`waterborne.control.robust.bnb`
   with, at each node, the relaxation (6.36) solved either centrally (``solver =
   "central"``, Clarabel) or distributedly by ADMM over the vessels (``solver = "admm"``,
   the default, Algorithms 6.1–6.3, :mod:`waterborne.control.robust.node_admm`);
4. each vessel applies the first nominal input (6.6) — Δx̃(0|k) = 0, so the ancillary
   feedback K(0)Δx̃(0) is zero (6.9) and the tube enters only through the tightening.

A singleton subgraph solves the same problem for itself (its own SOS1 set). When no
level is feasible (not even z = 0) the vessel keeps its previous plan (a ``recovery:``
event, as in ch. 5). Reported per vessel and step: the selected level p and bound z,
branchings and B&B nodes, the tube half-widths, the coupling buffer.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field, replace

import numpy as np

from waterborne.errors import WaterborneError
from waterborne.scenario.settings import RobustSettings  # [controller.rdmpc], read by the loader
from waterborne.vessel import NU, NX

from waterborne.control.base import ControlOutput
from waterborne.control.robust.bnb import BnBResult, QPRelaxation, solve_sos1
from waterborne.control.fleet.controller import FleetController, FleetProblem, problem_from_scenario
from waterborne.control.fleet.tracking import STATE_SCALE, TrackingPlanner
from waterborne.control.robust.group import GroupProblem, RobustLocalQP, build_group_problem, tighten
from waterborne.control.robust.tube import BoundGrid, bound_grid, lqr_gains, tube_widths


class _RecordingLinearizer:
    """Passes calls to a :class:`~waterborne.vessel.Linearizer` and keeps the last seed (A, B, E)."""

    def __init__(self, lin) -> None:
        self._lin = lin
        self.last = None

    def seed(self, *args, **kw):
        s = self._lin.seed(*args, **kw)
        self.last = s
        return s

    def __getattr__(self, name):
        return getattr(self._lin, name)


class RobustPlanner:
    """A :class:`TrackingPlanner` whose QP carries the tube tightening of ch. 6.2.3."""

    def __init__(self, base: TrackingPlanner, settings: RobustSettings, grid: BoundGrid, sigma: float, scale) -> None:
        self.base = base
        self.vessel_id = base.vessel_id
        self.settings = settings
        self.grid = grid
        self.sigma = float(sigma)
        self.scale = scale
        base.lin = _RecordingLinearizer(base.lin)
        self.Q = np.diag(settings.lqr_Q)
        self.Qf = np.diag(settings.lqr_Qf)
        self.R = np.diag(settings.lqr_R)
        self.last_qp: RobustLocalQP | None = None

    def prepare(self, t_s: float, x: np.ndarray) -> RobustLocalQP:
        """Linearise (3.18), LQR (6.10)–(6.11), widths (6.22)–(6.27), tightened rows (6.25)–(6.27)."""
        qp = self.base.prepare(t_s, x)
        seed = self.base.lin.last
        K = lqr_gains(seed.A, seed.B, self.Q, self.Qf, self.R, scale=self.scale, kind=self.settings.feedback)
        tw = tube_widths(seed.A, seed.B, seed.E, K, self.sigma)
        rq = tighten(qp, tw, self.base.tau_scale, self.grid, self.base.Np)
        rq.nominal = seed.x.copy()
        self.last_qp = rq
        return rq

    def commit(self, z: np.ndarray) -> np.ndarray:
        return self.base.commit(np.asarray(z, float)[: self.last_qp.n_z])

    def fallback(self) -> np.ndarray:
        return self.base.fallback()

    def arrived(self, x: np.ndarray) -> bool:
        return self.base.arrived(x)

    def inputs(self, z: np.ndarray) -> np.ndarray:
        return self.base.inputs(np.asarray(z, float)[: self.last_qp.n_z])


@dataclass
class StepRecord:
    """What the robust solve of one subgraph did at one step (figures, benches, tests)."""

    t_s: float
    members: list[str]
    level: int | None
    z: float
    p: float
    branchings: int
    nodes: int
    obj: float
    solve_time_s: float
    status: str
    solver: str
    admm_iterations: int = 0
    tree: list = field(default_factory=list)
    buffers: dict = field(default_factory=dict)
    #: per vessel: nominal plan over the horizon and its tube half-widths (Figs. 6.12/6.13):
    #: x (Np+1, 6), u (Np, 3), x_width (Np+1, 6) = z√Σ‖e_jΘ(i)‖₁, u_width (Np, 3) = z√Σ‖e_jK(i)Θ(i)‖₁
    plans: dict = field(default_factory=dict)


class RobustFleetController(FleetController):
    """Cost-effective RDMPC on the ch. 5 fleet controller (module docstring)."""

    def __init__(self, problem: FleetProblem | None, settings: RobustSettings, sigma: float, scale) -> None:
        self.settings = settings
        self.sigma = float(sigma)
        self.scale = scale
        self.grid = bound_grid(settings.z_step, settings.z_max, settings.big_m)
        self.robust_records: list[StepRecord] = []
        self._t = math.nan  # time of the step being solved (for the records of singleton subgraphs)
        super().__init__(problem, "admm")
        self.name = "rdmpc"

    # ----- set-up -----
    def _tracking_planners(self, problem: FleetProblem):
        base = super()._tracking_planners(problem)
        return {vid: RobustPlanner(p, self.settings, self.grid, self.sigma, self.scale) for vid, p in base.items()}

    def _finish_setup(self, problem: FleetProblem) -> None:
        super()._finish_setup(problem)
        self.agents = {vid: _SingletonSolver(self, vid) for vid in self.ids}
        self.robust_records = []
        self._info: dict[str, dict[str, float]] = {}
        if self.settings.solver == "admm":
            from waterborne.control.robust.node_admm import RobustADMM

            self._admm = RobustADMM(self.settings, self.scale, pool=self._pool)

    def scenario_problem(self, scenario):
        """The tightened fleet problem of the scenario (:func:`robust_problem`)."""
        return robust_problem(scenario, self.settings)

    # ----- the step -----
    def step(self, t_s: float, states: dict[str, np.ndarray]) -> ControlOutput:
        self._info = {}
        self._t = float(t_s)
        out = super().step(t_s, states)
        for vid, extra in self._info.items():
            out.log.setdefault(vid, {}).update(extra)
        return out

    def _solve_group(self, t_s: float, qps: dict[str, RobustLocalQP], edges: list[tuple[str, str]]) -> tuple[GroupProblem, BnBResult, int]:
        pb = self.problem
        Ds = pb.safety_distance_m + pb.safety_margin_m
        gp = build_group_problem(qps, edges, Ds, self.settings.Q_p, pb.admm.pass_bias_rad, pb.safety_distance_m)
        iters = 0
        if self.settings.solver == "admm" and len(qps) > 1:
            relax = self._admm.relaxation(gp, qps)
            res = solve_sos1(gp.miqp, relax, order=self.settings.order)
            iters = relax.iterations
            if res.status != "optimal":  # safety net: the centralized B&B
                res = solve_sos1(gp.miqp, QPRelaxation(gp.miqp), order=self.settings.order)
                res.status = res.status + "(central)" if res.status != "optimal" else "central-recovery"
        else:
            res = solve_sos1(gp.miqp, QPRelaxation(gp.miqp), order=self.settings.order)
        return gp, res, iters

    def _record(self, t_s, gp: GroupProblem, res: BnBResult, qps, dt: float, iters: int) -> StepRecord:
        level = res.selection[0] if res.selection else None
        z = float(self.grid.Z[level]) if level is not None else math.nan
        p = float(self.grid.P[level]) if level is not None else math.nan
        rec = StepRecord(
            t_s=t_s, members=gp.members, level=level, z=z, p=p, branchings=res.branchings, nodes=res.nodes,
            obj=res.obj, solve_time_s=dt, status=res.status, solver=self.settings.solver if len(gp.members) > 1 else "local",
            admm_iterations=iters, tree=[(nd.number, nd.parent, nd.intervals, nd.lower, nd.status) for nd in res.tree],
            buffers={e: b * (z if level is not None else 0.0) for e, b in gp.buffers.items()},
        )  # fmt: skip
        self.robust_records.append(rec)
        if res.x is not None:
            zz = z if level is not None else 0.0
            for vid in gp.members:
                Q = qps[vid]
                zv = res.x[gp.slices[vid]]
                Np = Q.horizon
                dx = zv[: NX * Np].reshape(Np, NX) * STATE_SCALE[None, :]
                xs = Q.nominal.copy()
                xs[1:] += dx
                us = self.planners[vid].base.u_seed + zv[NX * Np : Q.n_z].reshape(Np, NU) * self.planners[vid].base.tau_scale
                rec.plans[vid] = dict(x=xs, u=us, x_width=Q.tube.state * zz, u_width=Q.tube.input * zz)
        for vid in gp.members:
            Q = qps[vid]
            tw = Q.tube
            zz = z if level is not None else 0.0
            zv = res.x[gp.slices[vid]] if res.x is not None else np.zeros(Q.n_z)
            nom = (Q.pos_sel[:, : Q.n_z] @ zv + Q.pos_off).reshape(-1, 2)
            buf = max((float(np.max(b)) * zz for e, b in gp.buffers.items() if vid in e), default=0.0)
            self._info[vid] = dict(
                robust_p=p, robust_z=z, bnb_branchings=float(res.branchings), bnb_nodes=float(res.nodes),
                bnb_ms=dt * 1e3, rdmpc_admm_iterations=float(iters),
                tube_x1_m=tw.state[1, 0] * zz, tube_y1_m=tw.state[1, 1] * zz,
                tube_xN_m=tw.state[-1, 0] * zz, tube_yN_m=tw.state[-1, 1] * zz,
                tube_uN_mps=tw.state[-1, 3] * zz, tube_vN_mps=tw.state[-1, 4] * zz,
                nominal_x1_m=float(nom[0, 0]), nominal_y1_m=float(nom[0, 1]),
                nominal_xN_m=float(nom[-1, 0]), nominal_yN_m=float(nom[-1, 1]),
                coupling_buffer_m=buf,
            )  # fmt: skip
        return rec

    def _solve_coupled(self, t_s, members, edges, qps, events):
        """Problem 2 of a coupled subgraph by B&B (+ ADMM), then commit as the ch. 5 controller."""
        from waterborne.control.fleet.controller import SubgraphRecord

        self._last_tau = {}
        t0 = time.perf_counter()
        gp, res, iters = self._solve_group(t_s, qps, edges)
        dt = time.perf_counter() - t0
        self._record(t_s, gp, res, qps, dt, iters)
        recovery = None
        if res.x is None:
            recovery = f"RDMPC B&B {res.status}: no bound level feasible"
            for p in members:
                self._last_tau[p] = self.planners[p].fallback()
            events.append(f"recovery: subgraph {members} at t={t_s:.1f}s: {recovery}; previous plans kept")
            cost = math.nan
        else:
            for p in members:
                self._last_tau[p] = self.planners[p].commit(res.x[gp.slices[p]])
            cost = res.obj
            if "recovery" in res.status:
                events.append(f"recovery: subgraph {members} at t={t_s:.1f}s: distributed B&B failed; centralized B&B applied")
        rec = SubgraphRecord(t_s=t_s, members=members, edges=edges, trace=None, cost=cost, central_cost=None,
                             solve_time_s=dt, recovery=recovery)  # fmt: skip
        self.records.append(rec)
        return rec


class _SingletonSolver:
    """Stands in for a ch. 5 :class:`VesselAgent` of a singleton subgraph: its own B&B."""

    def __init__(self, ctrl: RobustFleetController, vid: str) -> None:
        self.ctrl = ctrl
        self.vid = vid

    def solve_alone(self, qp: RobustLocalQP):
        t0 = time.perf_counter()
        gp, res, _ = self.ctrl._solve_group(0.0, {self.vid: qp}, [])
        dt = time.perf_counter() - t0
        self.ctrl._record(self.ctrl._t, gp, res, {self.vid: qp}, dt, 0)
        status = type("S", (), {"status": res.status})()
        if res.x is None:
            return None, status
        z = np.concatenate([res.x[gp.slices[self.vid]], res.x[gp.a_slice]])
        return z, status


def robust_problem(scn, settings: RobustSettings) -> FleetProblem:
    """The fleet problem of a scenario at the RDMPC horizon and tolerances."""
    base = problem_from_scenario(scn, "admm")
    eps = float(scn.scale.to_full(settings.eps_abs, "length"))
    return replace(base, horizon=int(settings.horizon), admm=replace(base.admm, eps_abs_m=eps, eps_rel=settings.eps_rel))


def make_controller(scenario) -> RobustFleetController:
    """Factory for ``waterborne simulate SCENARIO --controller rdmpc``; settings from ``[controller.rdmpc]``."""
    settings = scenario.controller.rdmpc
    env = scenario.environment
    if env.force_std_N <= 0:
        raise WaterborneError(f"{scenario.source or scenario.name}: [environment] force_std_N: rdmpc needs a stochastic force (expected > 0)")
    ctrl = RobustFleetController(None, settings, env.force_std_N, scenario.scale)
    ctrl.setup(robust_problem(scenario, settings))
    return ctrl


def robustness_summary(result) -> dict:
    """Measured robustness of one run on the true plant (docs/robust_mpc.md, "measuring").

    Over the (vessel, step) samples where the vessel works (p logged):

    * ``claimed_level``: mean selected p(k) — the level the controller claims (Definition 6.1);
    * ``coverage``: fraction with |b(k) − b̄| ≤ z(k)√Σ, i.e. the realised disturbance inside
      the bounded set W(k) of (6.8) that the tube was built for;
    * ``state_ok``: fraction whose next plant state keeps the speed box (3.3);
    * ``pairs_ok``: fraction of (pair, step) samples with plant distance ≥ D_s (3.8);
    * ``tube_ok``: fraction whose next plant position lies in the one-step tube
      x̄(1|k) ± z√Σ‖Θ(1)‖₁ (plus 1 m for the linearisation error of (3.18));
    * ``min_distance_m``, ``collision`` (any pair below D_s), ``violations`` (speed-box samples).

    For a non-robust controller (no ``robust_p`` column) the claimed level is 0 and only the
    plant-side figures are filled.
    """
    from itertools import combinations

    scn = result.scenario
    env = scn.environment
    lim = scn.vessel_type.limits
    tol = 1e-3 * (lim.nu_max - lim.nu_min)
    tr = {vid: result.vessel(vid) for vid in result.arrival_time_s}
    claimed, covered, state_ok, tube_ok = [], [], [], []
    for vid, d in tr.items():
        nu = np.column_stack([d["u_mps"], d["v_mps"], d["r_radps"]])
        inside = np.all((nu >= lim.nu_min - tol) & (nu <= lim.nu_max + tol), axis=1)
        p = d.get("robust_p")
        work = np.isfinite(p) if p is not None else np.ones(len(d["t_s"]), bool)
        arr = result.arrival_time_s.get(vid)
        if arr is not None:
            work &= d["t_s"] <= arr + 1e-9
        for k in np.flatnonzero(work[:-1]):
            state_ok.append(bool(inside[k + 1]))
            if p is None:
                continue
            claimed.append(float(p[k]))
            db = abs(d["env_force_N"][k] - env.force_N)
            covered.append(bool(db <= d["robust_z"][k] * env.force_std_N))
            ex = abs(d["x_m"][k + 1] - d["nominal_x1_m"][k])
            ey = abs(d["y_m"][k + 1] - d["nominal_y1_m"][k])
            tube_ok.append(bool(ex <= d["tube_x1_m"][k] + 1.0 and ey <= d["tube_y1_m"][k] + 1.0))
    Ds = float(scn.fleet.safety_distance_m)
    pair_ok, dmin = [], math.inf
    for a, b in combinations(tr, 2):
        n = min(len(tr[a]["t_s"]), len(tr[b]["t_s"]))
        dd = np.hypot(tr[a]["x_m"][:n] - tr[b]["x_m"][:n], tr[a]["y_m"][:n] - tr[b]["y_m"][:n])
        pair_ok.extend((dd >= Ds).tolist())
        if n:
            dmin = min(dmin, float(dd.min()))
    frac = lambda xs: float(np.mean(xs)) if xs else math.nan  # noqa: E731
    return dict(
        claimed_level=frac(claimed) if claimed else 0.0,
        min_claimed_level=float(min(claimed)) if claimed else 0.0,
        coverage=frac(covered),
        state_ok=frac(state_ok),
        pairs_ok=frac(pair_ok),
        tube_ok=frac(tube_ok),
        samples=len(state_ok),
        min_distance_m=dmin,
        collision=bool(dmin < Ds),
        violations=int(len(state_ok) - sum(state_ok)),
    )

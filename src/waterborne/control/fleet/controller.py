"""Fleet MPC controllers of ch. 5: ``central``, ``dppf-ata-admm`` and ``dppf-ata-fast``.

Every control step k, (ch. 3.1.2 and 5.3):

1. the working set V_w(k) (3.7), the communication range D_c = 2 u_max Ts Np + l + α, the
   coupling edges E(k) (d_pq ≤ D_c) and the connected subgraphs G_s(k) are rebuilt from
   the measured positions (:mod:`waterborne.fleet`);
2. every vessel builds its own local QP around its shifted seed (ch. 3.2);
3. a singleton subgraph solves its local problem directly (ch. 4); a coupled subgraph is
   solved by the centralized QP (5.1)–(5.5), by ADMM (5.6)–(5.17) or by fast ADMM
   (5.18)–(5.19) with the vessel that has the smallest index as the coordinator;
4. safety net: when ADMM stops at j_max without consensus, the subgraph is solved by the
   centralized QP (``recovery = "central"``); should that be infeasible, by the softened
   centralized QP (one slack per coupling row, :mod:`waterborne.control.fleet.central`): one
   plan the whole subgraph agrees on, short of D_s by the least it can be in the linearised
   model, instead of local plans that disagree. Only when that fails too does every vessel
   keep its previous plan. Each such step is logged as a ``recovery:`` event.

The collision constraints are planned at D_s + ``safety_margin_m``: the ADMM tolerance
lets the local trajectories differ from the coordinated (collision-free) copies by up to
ε_pri, and the margin keeps the applied plan clear of D_s by that much.
"""

from __future__ import annotations

import math
import time
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass

import numpy as np

from waterborne.errors import WaterborneError
from waterborne.scenario.settings import FleetMPCSettings, FleetSettings
from waterborne.fleet import communication_range, coupling_edges, subgraphs, working_set
from waterborne.vessel import NU, Environment, Limits, VesselParams

from waterborne.control.fleet.admm import Coordinator, VesselAgent, run_admm
from waterborne.control.fleet.messages import ADMMSettings, ADMMTrace, LocalQP
from waterborne.control.base import ControlOutput
from waterborne.control.fleet.central import CentralSolver
from waterborne.control.fleet.tracking import LocalPlanner, TrackingPlanner, TrackingWeights

VARIANTS = {"central": "central", "admm": "dppf-ata-admm", "fast": "dppf-ata-fast"}


@dataclass(frozen=True)
class FleetVessel:
    """One vessel's task: start state, route, departure and preferred arrival."""

    id: str
    initial_state: np.ndarray
    waypoints: np.ndarray
    departure_s: float = 0.0
    arrival_s: float | None = None
    delay_tolerance_s: float | None = None


#: the defaults of a fleet problem built by hand: those of the scenario tables (stated once, in
#: :mod:`waterborne.scenario.settings`)
_MPC, _FLEET = FleetMPCSettings(), FleetSettings()


@dataclass(frozen=True)
class FleetProblem:
    """Everything the fleet controllers need, as plain data (built from a Scenario or by hand).

    The settings default to those of ``[controller.admm]`` (horizon, safety margin, ADMM,
    local problem), ``[controller.fleet_local]`` (weights) and ``[fleet]`` (D_s, alpha, d_tol).
    """

    vessels: tuple[FleetVessel, ...]
    params: VesselParams
    limits: Limits
    environment: Environment
    sampling_time_s: float
    horizon: int = _MPC.horizon
    hull_length_m: float = 87.85
    safety_distance_m: float = _FLEET.safety_distance_m
    comm_margin_m: float = _FLEET.comm_margin_m
    arrival_tolerance_m: float = _FLEET.arrival_tolerance_m
    safety_margin_m: float = _MPC.safety_margin_m
    admm: ADMMSettings = _MPC.admm
    weights: TrackingWeights = TrackingWeights()
    compare_central: bool = False
    name: str = "fleet"
    #: the vessel-local problem: "tracking" (:mod:`.tracking`) or "ppf_ata" (:mod:`.ppf_planner`)
    local: str = _MPC.local
    #: the scenario (needed by the PPF-ATA local problem)
    scenario: object = None

    @property
    def communication_range_m(self) -> float:
        """D_c = 2 u_max Ts Np + l + α (ch. 3.1.2)."""
        return communication_range(
            float(self.limits.nu_max[0]), self.sampling_time_s, self.horizon, self.hull_length_m, self.comm_margin_m
        )


def problem_from_scenario(scn, variant: str) -> FleetProblem:
    """A :class:`FleetProblem` from a loaded scenario.

    Its settings are the scenario's typed tables (read and checked by the loader):
    ``[controller.admm]`` (ADMM), ``[controller.fast_admm]`` (fast ADMM) or
    ``[controller.central]`` (:class:`~waterborne.scenario.settings.FleetMPCSettings`),
    ``[controller.fleet_local]`` (:class:`~waterborne.scenario.settings.TrackingWeights`) and
    ``[fleet]``. Every vessel needs a task (its route).
    """
    mpc = scn.controller.fleet_mpc(variant)
    tasks = {t.vessel: t for t in scn.tasks}
    vessels = []
    for v in scn.vessels:
        if v.id not in tasks:
            raise WaterborneError(f"{scn.source or scn.name}: vessel {v.id} has no [[tasks]] entry; the fleet controllers need one route per vessel")
        t = tasks[v.id]
        vessels.append(
            FleetVessel(
                id=v.id,
                initial_state=np.asarray(v.initial_state, float),
                waypoints=np.asarray(t.route.waypoints, float),
                departure_s=float(t.departure_s),
                arrival_s=None if t.preferred_arrival_s is None else float(t.preferred_arrival_s),
                delay_tolerance_s=None if t.delay_tolerance_s is None else float(t.delay_tolerance_s),
            )
        )
    fl = scn.fleet
    return FleetProblem(
        vessels=tuple(vessels),
        params=scn.vessel_type.params,
        limits=scn.vessel_type.limits,
        environment=scn.environment,
        sampling_time_s=float(scn.sampling_time_s),
        horizon=mpc.horizon,
        hull_length_m=float(scn.vessel_type.length_m),
        safety_distance_m=float(fl.safety_distance_m),
        comm_margin_m=float(fl.comm_margin_m),
        arrival_tolerance_m=float(fl.arrival_tolerance_m),
        safety_margin_m=float(mpc.safety_margin_m),
        admm=mpc.admm,
        weights=scn.controller.fleet_local,
        name=scn.name,
        local=mpc.local,
        scenario=scn,
    )


@dataclass
class SubgraphRecord:
    """One coupled subgraph at one step: members, edges, trace, costs (for figures/benches)."""

    t_s: float
    members: list[str]
    edges: list[tuple[str, str]]
    trace: ADMMTrace | None
    cost: float
    central_cost: float | None
    solve_time_s: float
    recovery: str | None = None


class FleetController:
    """Centralized, ADMM or fast-ADMM fleet MPC implementing the controller protocol."""

    def __init__(self, problem: FleetProblem | None, variant: str, scenario_variant_source=None) -> None:
        if variant not in VARIANTS:
            raise WaterborneError(f"unknown fleet MPC variant {variant!r}; expected one of {', '.join(VARIANTS)}")
        self.variant = variant
        self.name = VARIANTS[variant]
        self.problem = problem
        self.records: list[SubgraphRecord] = []
        #: also solve the centralized QP at every coupled ADMM step (cost comparison, figures)
        self.compare_central = False
        #: times (s) at which the coupled subgraphs' QPs are kept in ``captured`` (benches)
        self.capture_times: list[float] = []
        self.captured: list[dict] = []
        self._pool: ThreadPoolExecutor | None = None
        if problem is not None:
            self.setup(problem)

    def setup(self, problem: FleetProblem) -> None:
        """Build the planners, agents and coordinators of ``problem`` (before a run)."""
        self.problem = problem
        if problem.local == "ppf_ata":
            from waterborne.control.fleet.ppf_planner import PPFATAPlanner

            if problem.scenario is None:
                raise WaterborneError("fleet MPC: the PPF-ATA local problem needs the scenario")
            self.planners: dict[str, LocalPlanner] = {v.id: PPFATAPlanner(problem.scenario, v.id) for v in problem.vessels}
        else:
            self.planners = self._tracking_planners(problem)
        self._finish_setup(problem)

    def _tracking_planners(self, problem: FleetProblem) -> dict[str, LocalPlanner]:
        return {
            v.id: TrackingPlanner(
                v.id,
                problem.params,
                problem.limits,
                problem.environment,
                problem.sampling_time_s,
                problem.horizon,
                v.waypoints,
                v.departure_s,
                v.arrival_s,
                problem.arrival_tolerance_m,
                problem.weights,
            )
            for v in problem.vessels
        }

    def _finish_setup(self, problem: FleetProblem) -> None:
        Ds = problem.safety_distance_m + problem.safety_margin_m
        self.ids = [v.id for v in problem.vessels]
        self.departures = np.array([v.departure_s for v in problem.vessels])
        self.destinations = np.array([v.waypoints[-1] for v in problem.vessels])
        self.agents = {vid: VesselAgent(vid, Ds, problem.admm.fast_relax_m, problem.admm.fast_slack_weight) for vid in self.ids}
        self.coordinators: dict[str, Coordinator] = {
            vid: Coordinator(problem.admm, Ds, problem.safety_distance_m) for vid in self.ids
        }
        self.central = CentralSolver(Ds, problem.admm.pass_bias_rad)
        self.done = {vid: False for vid in self.ids}
        self.records = []
        self._duals: dict[str, np.ndarray] = {}
        if self._pool is None and problem.admm.parallel:
            self._pool = ThreadPoolExecutor(max_workers=max(2, min(8, len(self.ids))))

    # ----- controller protocol -----
    def scenario_problem(self, scenario) -> FleetProblem:
        """The fleet problem of a scenario (subclasses build their own variant of it)."""
        return problem_from_scenario(scenario, self.variant)

    def reset(self, scenario, vessel_ids: list[str]) -> None:
        """Prepare for a run; a scenario given here replaces the problem."""
        if scenario is not None:
            self.setup(self.scenario_problem(scenario))
        elif self.problem is not None:
            self.setup(self.problem)
        missing = [v for v in vessel_ids if v not in self.planners]
        if missing:
            raise WaterborneError(f"{self.name}: no task for vessel(s) {', '.join(missing)}")

    def step(self, t_s: float, states: dict[str, np.ndarray]) -> ControlOutput:
        """One control step (module docstring)."""
        pb = self.problem
        ids = self.ids
        X = {vid: np.asarray(states[vid], float) for vid in ids}
        pos = np.array([X[v][:2] for v in ids])
        for vid in ids:
            if not self.done[vid] and t_s >= self.departures[ids.index(vid)] and self.planners[vid].arrived(X[vid]):
                self.done[vid] = True
        work = [
            i
            for i in working_set(t_s, pos, self.departures, self.destinations, pb.arrival_tolerance_m)
            if not self.done[ids[i]]
        ]
        edges_i = coupling_edges(pos, work, pb.communication_range_m)
        comps = subgraphs(work, edges_i)
        tau: dict[str, np.ndarray] = {}
        self._next_duals: dict[str, np.ndarray] = {}
        log: dict[str, dict[str, float]] = {vid: {} for vid in ids}
        events: list[str] = []
        # vessels not working: before departure hold still; after arrival keep station locally
        for i, vid in enumerate(ids):
            if i in work:
                continue
            if t_s < self.departures[i]:
                tau[vid] = np.zeros(NU)
                log[vid].update(subgraph=0.0, subgraph_size=0.0, admm_iterations=0.0)
            else:
                comps.append([i])
        qps: dict[str, LocalQP] = {}
        for comp in comps:
            for i in comp:
                vid = ids[i]
                qps[vid] = self.planners[vid].prepare(t_s, X[vid])
        for comp in comps:
            members = [ids[i] for i in comp]
            edges = [(ids[a], ids[b]) for a, b in edges_i if a in comp and b in comp]
            label = float(comp[0] + 1)
            t0 = time.perf_counter()
            if len(members) == 1:
                vid = members[0]
                z, res = self.agents[vid].solve_alone(qps[vid])
                if z is None:
                    tau[vid] = self.planners[vid].fallback()
                    events.append(f"recovery: {vid} local QP {res.status} at t={t_s:.1f}s, previous plan kept")
                else:
                    tau[vid] = self.planners[vid].commit(z)
                cost = qps[vid].cost(z) if z is not None else math.nan
                log[vid].update(
                    subgraph=label, subgraph_size=1.0, admm_iterations=0.0,
                    solve_ms=(time.perf_counter() - t0) * 1e3, cost=cost,
                )  # fmt: skip
                continue
            sub_q = {p: qps[p] for p in members}
            if any(abs(t_s - tc) <= 0.5 * pb.sampling_time_s for tc in self.capture_times):
                self.captured.append(
                    dict(t_s=t_s, members=members, edges=edges, qps=sub_q, duals={p: self._duals.get(p) for p in members})
                )
            rec = self._solve_coupled(t_s, members, edges, sub_q, events)
            for p in members:
                log[p].update(
                    subgraph=label,
                    subgraph_size=float(len(members)),
                    admm_iterations=float(rec.trace.iterations) if rec.trace else 1.0,
                    admm_time_ms=(rec.trace.thesis_time_s if rec.trace else rec.solve_time_s) * 1e3,
                    admm_wall_ms=(rec.trace.wall_time_s if rec.trace else rec.solve_time_s) * 1e3,
                    solve_ms=(time.perf_counter() - t0) * 1e3,
                    cost=rec.cost,
                    recovery=1.0 if rec.recovery else 0.0,
                )
            for p, tp in self._last_tau.items():
                tau[p] = tp
        self._duals = self._next_duals
        done = {vid: bool(self.done[vid]) for vid in ids}
        return ControlOutput(tau=tau, log=log, events=events, done=done)

    def _solve_coupled(
        self, t_s: float, members: list[str], edges: list[tuple[str, str]], qps: dict[str, LocalQP], events: list[str]
    ) -> SubgraphRecord:
        """Central / ADMM / fast ADMM on one coupled subgraph, with the safety net."""
        self._last_tau = {}
        t0 = time.perf_counter()
        trace = None
        recovery = None
        central_cost = None
        z: dict[str, np.ndarray] | None = None
        if self.variant == "central":
            cr = self.central.solve(qps, edges)
            if cr.ok:
                z = cr.z
                central_cost = cr.cost
            else:
                z, recovery = self._softened(qps, edges, f"central QP {cr.status}")
        else:
            warm = None
            if self.problem.admm.warm_start_dual:
                warm = {p: self._duals[p] for p in members if p in self._duals}
            out = run_admm(
                self.agents, self.coordinators[members[0]], qps, edges, fast=self.variant == "fast",
                pool=self._pool, warm_duals=warm,
            )  # fmt: skip
            trace = out.trace
            if trace.converged:
                self._next_duals.update({p: self.agents[p].shifted_dual() for p in members})
            else:  # the multipliers of an exchange without consensus grew without bound: start afresh
                for p in members:
                    self._next_duals.pop(p, None)
            z = out.z
            if self.compare_central or self.problem.compare_central or not trace.converged:
                cr = self.central.solve(qps, edges)
                central_cost = cr.cost if cr.ok else None
                if not trace.converged:
                    if self.problem.admm.recovery == "central" and cr.ok:
                        z = cr.z
                        recovery = f"ADMM stopped at j_max={trace.iterations} without consensus; centralized solution applied"
                    elif self.problem.admm.recovery == "central":
                        z, recovery = self._softened(qps, edges, f"ADMM stopped at j_max={trace.iterations}; centralized {cr.status}")
                    else:
                        recovery = f"ADMM stopped at j_max={trace.iterations}; centralized {cr.status}; last local solutions applied"
            trace.recovery = recovery
        if z is None:
            for p in members:
                self._last_tau[p] = self.planners[p].fallback()
            events.append(f"recovery: subgraph {members} at t={t_s:.1f}s: {recovery}; previous plans kept")
            cost = math.nan
        else:
            for p in members:
                self._last_tau[p] = self.planners[p].commit(z[p])
            cost = float(sum(qps[p].cost(z[p]) for p in members))
            if recovery:
                events.append(f"recovery: subgraph {members} at t={t_s:.1f}s: {recovery}")
        rec = SubgraphRecord(
            t_s=t_s, members=members, edges=edges, trace=trace, cost=cost, central_cost=central_cost,
            solve_time_s=time.perf_counter() - t0, recovery=recovery,
        )  # fmt: skip
        self.records.append(rec)
        return rec

    def _softened(self, qps: dict[str, LocalQP], edges: list[tuple[str, str]], why: str):
        """The softened centralized QP of the subgraph (module docstring, step 4): its plans and
        the recovery text, or (None, text) when it fails too (previous plans kept)."""
        sr = self.central.solve(qps, edges, soft=True)
        if sr.ok:
            return sr.z, f"{why}; softened centralized solution applied (coupling rows short by up to {sr.max_slack_m:.1f} m)"
        return None, f"{why}; softened centralized {sr.status}"

    def close(self) -> None:
        """Stop the worker threads."""
        if self._pool is not None:
            self._pool.shutdown(wait=False)
            self._pool = None

    def __del__(self) -> None:  # pragma: no cover - best effort
        try:
            self.close()
        except Exception:
            pass


def make_controller(scenario, variant: str) -> FleetController:
    """Factory for ``waterborne simulate --controller central|dppf-ata-admm|dppf-ata-fast``."""
    ctrl = FleetController(None, variant)
    if scenario is not None:
        ctrl.setup(problem_from_scenario(scenario, variant))
    return ctrl

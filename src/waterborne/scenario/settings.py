"""Typed settings of a scenario: one frozen dataclass per settings table, each default stated once.

| file table | dataclass |
| --- | --- |
| ``[scheduling]`` (and ``[scheduling.weights]``) | :class:`SchedulingSettings` |
| ``[fleet]`` | :class:`FleetSettings` |
| ``[controller.ppf_ata]`` | :class:`PPFATASettings` (with :class:`UpperLevelWeights`, :class:`MPCWeights`) |
| ``[controller.admm]``, ``[controller.fast_admm]``, ``[controller.central]`` | :class:`FleetMPCSettings` (with :class:`ADMMSettings`) |
| ``[controller.fleet_local]`` | :class:`TrackingWeights` |
| ``[controller.rdmpc]`` | :class:`RobustSettings` |
| every ``[controller.*]`` table | :class:`ControllerSettings` (``Scenario.controller``) |

The loader (:mod:`waterborne.scenario.loader`) reads each table into its dataclass; a key
the file leaves out takes the field's default here, so these fields are the only place a
default is written (``docs/scenario_format.md`` lists them; ``tests/scenario/test_scenario_settings.py``
checks that the doc and these dataclasses agree). The controllers import these classes and
read ``scenario.controller.<table>``; none of them parses a raw table.

:data:`TABLE_KEYS` names every key a table accepts and the field it sets.
"""

from __future__ import annotations

import math
from dataclasses import MISSING, dataclass, field, fields
from typing import Any, Callable

import numpy as np

from waterborne.vessel.model import NU, NX

#: N_p of ch. 4.6 and 5.5 (and of the ch. 7 leg follower, "as in [150]"): the horizon of
#: ``[controller.ppf_ata]`` and of the fleet MPC tables
HORIZON = 20

#: Along-track distance after an intermediate waypoint that counts as "at the switch": the
#: window of the overshoot figures (metrics.json ``max_overshoot_m``) and of the PPF-ATA
#: outside-excursion rows (``[controller.ppf_ata] overshoot_window_m``).
OVERSHOOT_WINDOW_M = 100.0

#: The thesis's weights of (7.1), (7.34), (7.46) (ch. 7.5); defaults of [scheduling.weights].
THESIS_WEIGHTS: dict[str, float] = {
    "c1": 1e4, "c2": 1e-2, "c3": 1e2, "c4": 1e3, "c5": 1e8, "c6": 1e8, "c7": 100.0, "c8": 100.0, "c9": 1.0,
}  # fmt: skip

#: [scheduling] travel_time_model: "thesis" = d / u (7.9); "lane-profile" = d / u + the
#: lane's time loss (speeding up, corners, braking) from the leg follower's speed profile
TRAVEL_TIME_MODELS = ("thesis", "lane-profile")
#: [scheduling] waiting: "free" (beyond the thesis: a departure may follow the end of service,
#: and a vessel may hold before a berth) or "arrival-only" (the thesis's (7.9): wait on arrival only)
WAITING_MODES = ("free", "arrival-only")
#: [scheduling] solver of the main job's initial schedule: the exact MILP (7.1)-(7.29), or the
#: large-neighbourhood heuristic for many requests (``waterborne.schedule.heuristic``)
SCHEDULING_SOLVERS = ("milp", "heuristic")
#: [controller.admm|fast_admm|central] local: the vessel-local problem of the fleet MPC
LOCAL_PROBLEMS = ("tracking", "ppf_ata")
#: ... recovery when ADMM stops at j_max without consensus, and the coordinator's projection (5.11)
ADMM_RECOVERIES = ("central", "projected")
ADMM_PROJECTIONS = ("exact", "osqp")
#: [controller.rdmpc] feedback, node solver, B&B child explored first, what the B&B branches on
RDMPC_FEEDBACKS = ("tv", "dare")
RDMPC_SOLVERS = ("admm", "central")
RDMPC_ORDERS = ("left", "right")
RDMPC_BRANCH_ON = ("coordinator", "average")


# ====================================================================== ch. 7: [scheduling]
#: Default budget of the large-neighbourhood heuristic (schedule/heuristic.py): ruin-and-recreate
#: iterations of the route search and route sets handed to the exact timing layer. Sized so
#: that ch7_busy_port.toml and ch7_itt.toml get schedules as good as the earlier wall-clock
#: search (60 s and 10 s) in about that time here (BENCHMARKS.md, "Reproducible heuristic").
HEURISTIC_ITERATIONS = 16000
HEURISTIC_EVALUATIONS = 24

@dataclass(frozen=True)
class SchedulingSettings:
    """Settings of the ch. 7 scheduling problems (7.1)-(7.29) and (7.34)-(7.42).

    ``speed_levels_mps`` are the n_u mid-points u_r of the discretised speed range (7.3.3);
    ``max_wait_s`` and ``max_delay_s`` (w_max, d_max of (7.11)-(7.12)) default to the
    scenario's ``meta.duration_s`` (the loader fills them in).
    """

    speed_levels_mps: tuple[float, ...]
    capacity_teu: float
    service_time_s: float
    max_wait_s: float
    max_delay_s: float
    #: T between different vessels at one berth (7.15)
    berth_interval_s: float = 0.0
    weights: dict[str, float] = field(default_factory=lambda: dict(THESIS_WEIGHTS))
    time_limit_s: float | None = None
    mip_gap: float | None = None
    speed_min_mps: float | None = None
    speed_max_mps: float | None = None
    #: "thesis": a leg takes d / u (7.9); "lane-profile": d / u + the lane's time loss
    travel_time_model: str = "thesis"
    #: initial schedule of the main job: "milp" (exact, (7.1)-(7.29)) or "heuristic" (many requests)
    solver: str = "milp"
    #: "free": departures and holding before a berth are decisions; "arrival-only": (7.9)
    waiting: str = "free"
    #: closed loop: berth orders of stays further apart than this (s) in the previous real-time
    #: schedule stay fixed in the next one (None: every order re-decided each step, as the thesis)
    realtime_order_window_s: float | None = None
    #: heuristic solver: ruin-and-recreate iterations of the route search; with
    #: ``heuristic_evaluations`` the budget it stops on (``time_limit_s`` is then only a cap)
    heuristic_iterations: int = HEURISTIC_ITERATIONS
    #: heuristic solver: route sets handed to the exact timing layer (7.34)-(7.42)
    heuristic_evaluations: int = HEURISTIC_EVALUATIONS
    #: the rule-based baseline dispatcher (issue 14) sails this fixed cruise speed (None: u_max)
    baseline_speed_mps: float | None = None


# ====================================================================== ch. 3.1.2: [fleet]
@dataclass(frozen=True)
class FleetSettings:
    """Coupling of ch. 3.1.2: safety distance D_s (3.8), margin alpha of D_c, arrival tolerance d_tol (3.7);
    the ITT leg follower's punctuality margin (it aims to arrive this long before the schedule's arrival)."""

    safety_distance_m: float = 100.0
    comm_margin_m: float = 50.0
    arrival_tolerance_m: float = 10.0
    arrival_margin_s: float = 0.0


# ====================================================================== beyond the thesis: [berth_zones]
@dataclass(frozen=True)
class BerthZoneSettings:
    """The berth approach protocol of the ITT closed loop (beyond the thesis, docs/berth_zones.md).

    Each berth has a zone, a circle of ``radius_m`` about its berth point, that at most one
    vessel holds at a time (arriving, being served, leaving), and ``holding_points`` holding
    points ``holding_distance_m`` from the berth, off the lanes, where a vessel bound for a
    held zone keeps station until the zone is clear. With ``lane_clearance_m`` > 0 the lane
    references reduce their starboard offset near the berth points they pass; a lane is
    ``lane_width_m`` wide and vessels keep to its starboard half (COLREG rule 9). With
    ``exit_at_leaving_speed`` the schedule counts each leaver's exit at its own speed. None stands
    for a default derived from D_s (``[fleet] safety_distance_m``, see the methods).
    """

    enabled: bool = True
    radius_m: float | None = None
    holding_distance_m: float | None = None
    holding_points: int = 2
    lane_clearance_m: float = 0.0
    lane_width_m: float | None = None
    #: the schedule counts a leaver's exit from the zone at its own leg speed, not at full cruise
    #: ((7.40'), docs/berth_zones.md); off by default: on six generated ports it made every closed
    #: loop as punctual as planned but brought two hulls to 72 m on one (BENCHMARKS.md, session 12)
    exit_at_leaving_speed: bool = False

    def __post_init__(self) -> None:
        if self.holding_points < 1:
            raise ValueError(f"holding_points = {self.holding_points}: at least one holding point per berth")
        if self.radius_m is not None and self.holding_distance_m is not None and self.holding_distance_m <= self.radius_m:
            raise ValueError(f"holding_distance_m = {self.holding_distance_m:g} inside the zone radius_m = {self.radius_m:g}")

    def radius(self, safety_distance_m: float) -> float:
        """Zone radius: D_s by default (a hull outside the zone is >= D_s from a moored one)."""
        return float(safety_distance_m if self.radius_m is None else self.radius_m)

    def holding_distance(self, safety_distance_m: float) -> float:
        """Distance of the holding points from the berth point: 1.5 x the zone radius by default."""
        return float(1.5 * self.radius(safety_distance_m) if self.holding_distance_m is None else self.holding_distance_m)

    def clearance(self, safety_distance_m: float) -> float:
        """Lane reference clearance from berth points the lane does not end at (0: the lanes keep
        their starboard offset; the fleet MPC's obstacle rows keep D_s from a moored hull)."""
        return float(self.lane_clearance_m)

    def holding_clearance(self, safety_distance_m: float) -> float:
        """Clearance a holding point should have from the lanes, berths and other holding points: 1.15 D_s."""
        return float(1.15 * safety_distance_m)

    def width(self, safety_distance_m: float) -> float:
        """Lane width: 2.4 D_s by default (the starboard half holds the 0.6 D_s keep-right offset
        with D_s / 2 either side of it)."""
        return float(2.4 * safety_distance_m if self.lane_width_m is None else self.lane_width_m)


# ====================================================================== ch. 4: [controller.ppf_ata]
@dataclass(frozen=True)
class UpperLevelWeights:
    """w_1 (acceleration), w_2 = diag(0, w2_v) (speed), w_3 (arrival step), (4.9), (4.12), (4.31)."""

    w1: float = 1.0
    w2_v: float = 1.0
    w3: float = 1000.0


@dataclass(frozen=True)
class MPCWeights:
    """w4 (3,), w5 (3,), w6 (3,), w7 of (4.28); defaults (4.31). Model-scale units."""

    w4: tuple[float, float, float] = (1000.0, 1000.0, 100.0)
    w5: tuple[float, float, float] = (1.0, 1.0, 1.0)
    w6: tuple[float, float, float] = (1.0, 1.0, 1.0)
    w7: float = 100.0
    #: Weight of σ², the planned outside excursion past a switch (our addition; model-scale
    #: units, 1000× the cross-track weight: σ acts as a soft constraint).
    w_overshoot: float = 1.0e6


@dataclass(frozen=True)
class PPFATASettings:
    """Controller settings (``[controller.ppf_ata]`` of a scenario); defaults of ch. 4.6.

    ``corner_margin`` applies d_s = u_max T_s / (2√2) around every obstacle (4.29g–j);
    ``arrival_tolerance_m`` (None: the scenario's ``fleet.arrival_tolerance_m``) and
    ``arrival_speed_mps`` define arrival: x(k) ≈ x(t_f) of (4.30), within the distance of
    the final waypoint and slower than the speed.
    """

    horizon: int = HORIZON
    upper: UpperLevelWeights = UpperLevelWeights()
    mpc: MPCWeights = MPCWeights()
    corner_margin: bool = True
    arrival_tolerance_m: float | None = None
    arrival_speed_mps: float = 0.2
    osqp_eps: float = 1e-5
    osqp_max_iter: int = 4000
    polish: bool = False
    max_nodes: int = 400
    max_obstacle_slots: int = 4
    trust_radius_m: float | None = None
    #: Linearisation margins: the plant (nonlinear) deviates from the linear prediction by
    #: millimetres to centimetres per step, so the QP keeps ν this fraction of each box's
    #: width inside its limits and obstacles this far beyond their d_s-enlarged outline.
    nu_margin_frac: float = 0.005
    obstacle_buffer_m: float = 0.25
    #: Re-linearisations per step (successive linearisation, ch. 3.2) while the nonlinear
    #: map predicts the applied input to take ν(k+1) out of its box: a plan far from its
    #: seed (traffic rows swinging a manoeuvre round) outgrows the linear model's validity.
    relinearize_max: int = 3
    #: Along-track window after each intermediate waypoint in which the planned excursion
    #: to the outside of the turn is bounded by the slack σ (weight ``mpc.w_overshoot``);
    #: 0 switches the rows off (the thesis's (4.27)–(4.29) as printed).
    overshoot_window_m: float = OVERSHOOT_WINDOW_M

    def __post_init__(self) -> None:
        if self.horizon < 2:
            raise ValueError(f"horizon must be >= 2, got {self.horizon}")
        if self.max_nodes < 1:
            raise ValueError(f"max_nodes must be >= 1, got {self.max_nodes}")


# ====================================================================== ch. 5: fleet MPC tables
@dataclass(frozen=True)
class ADMMSettings:
    """Iteration parameters of ch. 5.3.3 (defaults: the values of ch. 5.5, made full scale).

    ``eps_abs_m`` is ε_abs of (5.15)–(5.16) in full-scale metres: the thesis's 1e-2 m at
    model scale is 0.7 m at 1:70. ``rho0`` is the initial augmented-Lagrangian parameter in
    the units of the local cost per square metre; (5.17) adapts it when ``adaptive_rho``.
    """

    j_max: int = 1000
    eps_abs_m: float = 0.7
    eps_rel: float = 5e-4
    rho0: float = 0.1
    adaptive_rho: bool = True
    rho_factor: float = 2.0
    rho_balance: float = 10.0
    #: bounds of the adaptive ρ (5.17). When the local plans cannot meet the coupling (the
    #: subgraph's problem is infeasible, e.g. a hull pushed off its plan by a disturbance)
    #: r_pri never falls and (5.17) doubles ρ every iteration: unbounded, ρ and λ overflow
    #: within 1000 iterations (measured on the disturbed ch. 7 open loop)
    rho_min: float = 1e-6
    rho_max: float = 1e4
    parallel: bool = True
    #: recovery when j_max is reached without consensus: "central" or "projected"
    recovery: str = "central"
    #: fast ADMM: the local copies (5.18) of the coupling constraint use D_s − β (metres),
    #: so that they are slack at consensus and the fixed point is the centralized optimum
    fast_relax_m: float = 10.0
    #: fast ADMM: weight (local cost per metre) of one slack σ ≥ 0 per vessel that softens
    #: its copies (5.18), C·(r_p − r̂_q) + σ ≥ D_s − β. Copies that the vessel cannot meet
    #: (a neighbour's copy pushed within reach at the first prediction steps) otherwise
    #: make the local QP infeasible; OSQP then spends up to max_iter proving it. The weight
    #: is far above the constraints' multipliers, so σ = 0 whenever (5.18) can be met (an
    #: exact penalty). 0: hard (5.18) as printed.
    fast_slack_weight: float = 30.0
    #: counter-clockwise turn of the linearisation direction of approaching pairs (radians),
    #: see :func:`waterborne.control.fleet.warm_qp.edge_directions`; 0 gives plain (3.19)
    pass_bias_rad: float = 0.7
    #: dual residual (5.14): "thesis" Σ‖Δr̂^{j+1} − Δr̂^j‖ as printed, or "scaled" ρ·Σ‖…‖ as in [12]
    dual_residual: str = "thesis"
    #: λ⁰ from the previous step's final λ, shifted (see :mod:`waterborne.control.fleet.admm`)
    warm_start_dual: bool = True
    #: the coordinator's projection (5.11): "exact" (least-distance active set per prediction
    #: step) or "osqp" (one QP over the horizon at 1e-7)
    projection: str = "exact"

    def __post_init__(self) -> None:
        if self.j_max < 1:
            raise ValueError(f"ADMMSettings.j_max must be >= 1, got {self.j_max}")
        if not (self.eps_abs_m > 0 and self.eps_rel >= 0 and self.rho0 > 0):
            raise ValueError("ADMMSettings: eps_abs_m and rho0 must be positive, eps_rel non-negative")
        if not (0 < self.rho_min <= self.rho0 <= self.rho_max):
            raise ValueError(f"ADMMSettings: expected 0 < rho_min <= rho0 <= rho_max, got {self.rho_min}, {self.rho0}, {self.rho_max}")
        if self.dual_residual not in ("thesis", "scaled"):
            raise ValueError(f"ADMMSettings.dual_residual must be 'thesis' or 'scaled', got {self.dual_residual!r}")
        if self.projection not in ADMM_PROJECTIONS:
            raise ValueError(f"ADMMSettings.projection must be 'exact' or 'osqp', got {self.projection!r}")
        if self.recovery not in ADMM_RECOVERIES:
            raise ValueError(f"ADMMSettings.recovery must be 'central' or 'projected', got {self.recovery!r}")


@dataclass(frozen=True)
class FleetMPCSettings:
    """``[controller.admm]``, ``[controller.fast_admm]`` or ``[controller.central]``: the fleet MPC of ch. 5.

    ``safety_margin_m``: the collision rows are planned at D_s + this margin (the ADMM
    tolerance lets local plans differ from the coordinated copies by up to ε_pri);
    ``local``: the vessel-local problem, "tracking" (the fleet's own tracking MPC) or
    "ppf_ata" (the PPF-ATA vessel of ch. 4.5, DPPF-ATA proper).
    """

    horizon: int = HORIZON
    admm: ADMMSettings = ADMMSettings()
    safety_margin_m: float = 3.0
    local: str = "tracking"

    def __post_init__(self) -> None:
        if self.horizon < 2:
            raise ValueError(f"horizon must be >= 2, got {self.horizon}")
        if self.local not in LOCAL_PROBLEMS:
            raise ValueError(f"local must be one of {', '.join(LOCAL_PROBLEMS)}, got {self.local!r}")


@dataclass(frozen=True)
class TrackingWeights:
    """``[controller.fleet_local]``: weights of the fleet's local tracking cost
    (:mod:`waterborne.control.fleet.tracking`); all terms are dimensionless."""

    along: float = 1.0
    cross: float = 1.0
    heading: float = 0.5
    surge: float = 20.0
    energy: float = 1.0
    input_rate: float = 20.0
    input: float = 0.1
    length_scale_m: float = 10.0
    heading_scale_rad: float = 0.1


# ====================================================================== ch. 6: [controller.rdmpc]
@dataclass(frozen=True)
class RobustSettings:
    """``[controller.rdmpc]`` of a scenario (ch. 6.5 values as defaults).

    ``Q_p`` weighs 1 − p in the cost units of the local tracking cost. ``feedback``: "tv"
    (the thesis's time-varying LQR) or "dare" (one stationary gain). ``solver``: "admm"
    (distributed node relaxations) or "central". ``j_frac`` is j'_max of ch. 6.4.2,
    ``j_max`` the ADMM iteration limit per node, ``eps_abs`` in model-scale metres (as the
    thesis prints it; converted with the scenario's Froude scale), ``order`` the B&B child
    explored first. ``w1``, ``w2``, ``w3`` (the thesis's PPF-ATA path-frame weights) are
    read for completeness; the local cost is the fleet tracking cost of ch. 5
    (``[controller.fleet_local]``), see docs/robust_mpc.md.
    """

    horizon: int = 7
    Q_p: float = 1e7
    lqr_Q: tuple = (100.0, 20.0, 20.0, 0.0, 0.0, 0.0)
    lqr_Qf: tuple = (1e4, 1e4, 1e4, 0.0, 0.0, 0.0)
    lqr_R: tuple = (1.0, 1.0, 1.0)
    z_step: float = 0.2
    z_max: float = 3.9
    big_m: float = 1e4
    eps_abs: float = 2e-3
    eps_rel: float = 1e-4
    feedback: str = "tv"
    solver: str = "admm"
    j_frac: int = 20
    j_max: int = 400
    rho0: float = 0.1
    order: str = "left"
    branch_on: str = "coordinator"
    w1: tuple = (100.0, 50.0, 10.0)
    w2: tuple = (1.0, 1.0, 1.0)
    w3: float = 1.0

    def __post_init__(self) -> None:
        if self.horizon < 2:
            raise ValueError(f"horizon must be >= 2, got {self.horizon}")
        if not self.Q_p >= 0:
            raise ValueError(f"Q_p must be non-negative, got {self.Q_p}")
        if self.feedback not in RDMPC_FEEDBACKS:
            raise ValueError(f"feedback must be 'tv' or 'dare', got {self.feedback!r}")
        if self.solver not in RDMPC_SOLVERS:
            raise ValueError(f"solver must be 'admm' or 'central', got {self.solver!r}")
        if self.branch_on not in RDMPC_BRANCH_ON:
            raise ValueError(f"branch_on must be 'coordinator' or 'average', got {self.branch_on!r}")
        if self.order not in RDMPC_ORDERS:
            raise ValueError(f"order must be 'left' or 'right', got {self.order!r}")
        for name, n in (("lqr_Q", NX), ("lqr_Qf", NX), ("lqr_R", NU)):
            v = np.asarray(getattr(self, name), float)  # each diagonal by its field name
            if v.shape != (n,) or np.any(v < 0):
                raise ValueError(f"{name} must be {n} non-negative diagonal entries, got {getattr(self, name)!r}")
        if np.any(np.asarray(self.lqr_R, float) <= 0):
            raise ValueError("lqr_R must be positive")
        if self.j_frac < 1 or self.j_max < self.j_frac:
            raise ValueError(f"need 1 <= j_frac <= j_max, got {self.j_frac}, {self.j_max}")


# ====================================================================== every [controller.*] table
@dataclass(frozen=True)
class ControllerSettings:
    """Every ``[controller.*]`` table of a scenario, typed; a table the file leaves out has its defaults."""

    ppf_ata: PPFATASettings = PPFATASettings()
    admm: FleetMPCSettings = FleetMPCSettings()
    fast_admm: FleetMPCSettings = FleetMPCSettings()
    central: FleetMPCSettings = FleetMPCSettings()
    fleet_local: TrackingWeights = TrackingWeights()
    rdmpc: RobustSettings = RobustSettings()

    def fleet_mpc(self, variant: str) -> FleetMPCSettings:
        """The table of a fleet MPC variant: "admm" → admm, "fast" → fast_admm, "central" → central."""
        return {"admm": self.admm, "fast": self.fast_admm, "central": self.central}[variant]


# ====================================================================== the keys of each table
@dataclass(frozen=True)
class Key:
    """One key of a settings table: the field it sets (a dotted path into the settings object,
    ``weights.c1`` into a dict; None for a key its table's reader maps itself), and, where
    the field has no default of its own (None or required), ``default`` saying what stands
    in: words, or a function of the table's default settings object."""

    field: str | None
    default: str | Callable[[Any], str] | None = None


def _same(cls) -> dict[str, Key]:
    """Keys named as the fields of ``cls``."""
    return {f.name: Key(f.name) for f in fields(cls)}


#: Every key a settings table accepts (in the order the docs list them) and what it sets.
TABLE_KEYS: dict[str, dict[str, Key]] = {
    "scheduling": {
        "speed_min_mps": Key("speed_min_mps", "— (the lowest speed level)"),
        "speed_max_mps": Key("speed_max_mps", "— (the highest speed level)"),
        "speed_levels": Key(None, "— (required unless speed_levels_mps)"),
        "speed_levels_mps": Key("speed_levels_mps", "— (from speed_levels)"),
        "capacity_teu": Key("capacity_teu", "`vessel_type.capacity_teu`"),
        "service_time_s": Key("service_time_s", "required"),
        "berth_interval_s": Key("berth_interval_s"),
        "max_wait_s": Key("max_wait_s", "`meta.duration_s`"),
        "max_delay_s": Key("max_delay_s", "`meta.duration_s`"),
        "time_limit_s": Key("time_limit_s", "none (no limit)"),
        "heuristic_iterations": Key("heuristic_iterations"),
        "heuristic_evaluations": Key("heuristic_evaluations"),
        "mip_gap": Key("mip_gap", "none (the solver's)"),
        "realtime_order_window_s": Key("realtime_order_window_s", "none (every order re-decided)"),
        "baseline_speed_mps": Key("baseline_speed_mps", "none (u_max)"),
        "travel_time_model": Key("travel_time_model"),
        "solver": Key("solver"),
        "waiting": Key("waiting"),
        "weights": Key(None, "the table below"),
    },
    "scheduling.weights": {c: Key(f"weights.{c}") for c in THESIS_WEIGHTS},
    "fleet": _same(FleetSettings),
    "berth_zones": {
        "enabled": Key("enabled"),
        "radius_m": Key("radius_m", "`fleet.safety_distance_m`"),
        "holding_distance_m": Key("holding_distance_m", "1.5 × `radius_m`"),
        "holding_points": Key("holding_points"),
        "lane_clearance_m": Key("lane_clearance_m"),
        "lane_width_m": Key("lane_width_m", "2.4 × `fleet.safety_distance_m`"),
        "exit_at_leaving_speed": Key("exit_at_leaving_speed"),
    },
    "controller.ppf_ata": {
        "horizon": Key("horizon"),
        "w1": Key("upper.w1"),
        # w2 = diag(0, w2_v): (4.31) fixes the position weight at 0, the file gives both entries
        "w2": Key(None, lambda st: f"`[0, {format_value(st.upper.w2_v)}]`"),
        "w3": Key("upper.w3"),
        "w4": Key("mpc.w4"),
        "w5": Key("mpc.w5"),
        "w6": Key("mpc.w6"),
        "w7": Key("mpc.w7"),
        "w_overshoot": Key("mpc.w_overshoot"),
        "corner_margin": Key("corner_margin"),
        "arrival_tolerance_m": Key("arrival_tolerance_m", "`fleet.arrival_tolerance_m`"),
        "arrival_speed_mps": Key("arrival_speed_mps"),
        "osqp_eps": Key("osqp_eps"),
        "max_nodes": Key("max_nodes"),
        "trust_radius_m": Key("trust_radius_m", "none (u_max T_s)"),
        "overshoot_window_m": Key("overshoot_window_m"),
    },
    "controller.fleet_mpc": {
        "horizon": Key("horizon"),
        "max_iterations": Key("admm.j_max"),
        "eps_abs": Key(None, "— (eps_abs_m at model scale)"),
        "eps_abs_m": Key("admm.eps_abs_m"),
        "eps_rel": Key("admm.eps_rel"),
        "rho0": Key("admm.rho0"),
        "adaptive_rho": Key("admm.adaptive_rho"),
        "parallel": Key("admm.parallel"),
        "recovery": Key("admm.recovery"),
        "safety_margin_m": Key("safety_margin_m"),
        "fast_relax_m": Key("admm.fast_relax_m"),
        "fast_slack_weight": Key("admm.fast_slack_weight"),
        "projection": Key("admm.projection"),
        "pass_bias_rad": Key("admm.pass_bias_rad"),
        "local": Key("local"),
    },
    "controller.fleet_local": _same(TrackingWeights),
    "controller.rdmpc": _same(RobustSettings),
}

#: [controller.NAME] -> its table of keys in :data:`TABLE_KEYS` (the three fleet MPC tables share one)
CONTROLLER_TABLES: dict[str, str] = {
    "ppf_ata": "controller.ppf_ata",
    "admm": "controller.fleet_mpc",
    "fast_admm": "controller.fleet_mpc",
    "central": "controller.fleet_mpc",
    "fleet_local": "controller.fleet_local",
    "rdmpc": "controller.rdmpc",
}

#: the dataclass each table is read into (its defaults are the table's); [scheduling] needs the
#: file's speeds and service time and is read by its own reader
TABLE_CLASSES: dict[str, type] = {
    "fleet": FleetSettings,
    "berth_zones": BerthZoneSettings,
    "controller.ppf_ata": PPFATASettings,
    "controller.fleet_mpc": FleetMPCSettings,
    "controller.fleet_local": TrackingWeights,
    "controller.rdmpc": RobustSettings,
}


def field_default(cls, name: str) -> Any:
    """The default of field ``name`` of dataclass ``cls`` (MISSING when it has none)."""
    for f in fields(cls):
        if f.name == name:
            if f.default is not MISSING:
                return f.default
            if f.default_factory is not MISSING:
                return f.default_factory()
            return MISSING
    raise KeyError(f"{cls.__name__} has no field {name!r}")


def key_default(table: str, key: str) -> Any:
    """The value ``key`` of ``table`` takes when the file leaves it out (MISSING: see ``Key.default``)."""
    k = TABLE_KEYS[table][key]
    if k.field is None:
        return MISSING
    head, _, rest = k.field.partition(".")
    if table not in TABLE_CLASSES:  # [scheduling]: the dataclass's field defaults
        value = field_default(SchedulingSettings, head)
        return value if value is MISSING or not rest else value[rest]
    value = getattr(TABLE_CLASSES[table](), head)
    for part in rest.split(".") if rest else ():
        value = value[part] if isinstance(value, dict) else getattr(value, part)
    return value


def format_value(v: Any) -> str:
    """A default as the docs write it: TOML-like (``true``, ``"thesis"``, ``[1000, 1000, 100]``, ``1e7``)."""
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, str):
        return f'"{v}"'
    if isinstance(v, (tuple, list)):
        return "[" + ", ".join(format_value(x) for x in v) + "]"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        if not math.isfinite(v):
            return str(v)
        text = f"{v:g}"
        mant, e, exp = text.partition("e")
        return f"{mant}e{int(exp)}" if e else text
    return str(v)


def documented_default(table: str, key: str) -> str:
    """The default column of ``key`` in the table of ``table`` in docs/scenario_format.md."""
    k = TABLE_KEYS[table][key]
    if callable(k.default):
        return k.default(TABLE_CLASSES[table]())
    if k.default is not None:
        return k.default
    return f"`{format_value(key_default(table, key))}`"

"""Oversized and impossible scenarios: sizes each method handles, obstacles over starts, arrivals no
hull can make, follow-up errors suppressed, and a loader that only ever raises ScenarioError."""

from __future__ import annotations

import copy
import math
import time
import tomllib
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from waterborne.errors import ScenarioError, WaterborneError
from waterborne.scenario import load_scenario, scenario_from_dict, validate_main
from waterborne.scenario.loader import check_file
from waterborne.scenario.sizes import FLEET_MPC_MEASURED_VESSELS, MILP_MAX_NONZEROS
from waterborne.schedule import ITTInstance, milp
from waterborne.schedule.backends import HighsBackend, MilpModel
from waterborne.schedule.instance import random_instance

REPO = Path(__file__).resolve().parents[2]
SCENARIOS = REPO / "scenarios"
FILES = sorted(SCENARIOS.glob("*.toml"))


def raw(name: str) -> dict:
    """The parsed TOML of a committed scenario (a fresh copy)."""
    return tomllib.loads((SCENARIOS / f"{name}.toml").read_text())


def source(name: str) -> Path:
    return SCENARIOS / f"{name}.toml"


def problems(data: dict, name: str) -> list[str]:
    """The problems scenario_from_dict reports for ``data`` ([] when it loads)."""
    try:
        scenario_from_dict(data, source(name))
    except ScenarioError as exc:
        return exc.problems
    return []


def with_vessels(name: str, extra: int, solver: str | None = None) -> dict:
    d = raw(name)
    d["vessels"] += [{"id": f"X{k}", "start_berth": "1"} for k in range(extra)]
    if solver is not None:
        d["scheduling"]["solver"] = solver
    return d


# ---------------------------------------------------------------------- sizes
def test_ten_thousand_vessels_are_refused_for_the_milp_before_anything_runs():
    """10,003 vessels x 7 requests (the hang of issue 11) with the default MILP: validate names the
    key, the estimated size and the limit, and says what to use instead; in well under a second."""
    t0 = time.perf_counter()
    probs = problems(with_vessels("ch7_itt", 10_000), "ch7_itt")
    assert time.perf_counter() - t0 < 5.0
    assert len(probs) == 1, probs
    msg = probs[0]
    assert "scheduling.solver" in msg and "10003 vessels x 7 requests" in msg
    assert f"{MILP_MAX_NONZEROS:,}" in msg and "heuristic" in msg


def test_ten_thousand_vessels_with_the_heuristic_load_with_a_fleet_mpc_warning():
    """With solver = "heuristic" the same file loads; it warns that the fleet MPC is measured up to 32 vessels."""
    scn = scenario_from_dict(with_vessels("ch7_itt", 10_000, "heuristic"), source("ch7_itt"))
    assert len(scn.vessels) == 10_003
    (w,) = scn.warnings
    assert "vessels: 10003 vessels" in w and f"up to {FLEET_MPC_MEASURED_VESSELS} vessels" in w


def test_milp_guard_refuses_before_building(monkeypatch):
    """solve_milp estimates the size from the instance and refuses before build_milp is called."""
    scn = scenario_from_dict(with_vessels("ch7_itt", 10_000, "heuristic"), source("ch7_itt"))
    inst = ITTInstance.from_scenario(scn)

    def no_build(*a, **k):
        raise AssertionError("build_milp must not be called")

    monkeypatch.setattr(milp, "build_milp", no_build)
    t0 = time.perf_counter()
    with pytest.raises(WaterborneError, match="nonzeros") as info:
        milp.solve_milp(inst, time_limit_s=300.0)
    assert time.perf_counter() - t0 < 5.0
    assert "10003 vessels x 7 requests" in str(info.value) and "heuristic" in str(info.value)


def test_time_limit_too_short_for_the_build_is_refused():
    """A build estimated to take more than half of time_limit_s is refused, by the loader
    (key scheduling.time_limit_s) and by solve_milp, deterministically from the size."""
    d = with_vessels("ch7_itt", 97)  # 100 vessels: ~0.63 M nonzeros, ~1.6 s to build
    d["scheduling"]["time_limit_s"] = 2.0
    (msg,) = problems(d, "ch7_itt")
    assert "scheduling.time_limit_s" in msg and "half of time_limit_s = 2 s" in msg
    d["scheduling"]["time_limit_s"] = 300.0
    inst = ITTInstance.from_scenario(scenario_from_dict(d, source("ch7_itt")))
    with pytest.raises(WaterborneError, match="time_limit_s = 2 s"):
        milp.solve_milp(inst, time_limit_s=2.0)


def _instances():
    rng = np.random.default_rng(3)
    out = [ITTInstance.from_scenario(load_scenario(source(n))) for n in ("ch7_itt", "ch7_busy_port")]
    out.append(ITTInstance.from_scenario(scenario_from_dict(with_vessels("ch7_itt", 37), source("ch7_itt"))))
    out += [random_instance(rng, n_requests=5, n_vessels=3, same_start=s) for s in (True, False)]
    return out


@pytest.mark.parametrize("k", range(5))
def test_size_estimate_bounds_the_built_model(k):
    """estimate_milp_size is an upper bound on the columns, rows and nonzeros build_milp makes (both formulations)."""
    inst = _instances()[k]
    for formulation in ("strong", "thesis") if inst.n_vessels <= 6 else ("strong",):
        model = milp.build_milp(inst, formulation)
        est = milp.estimate_milp_size(inst, formulation)
        assert est["columns"] >= model.n_cols and est["rows"] >= model.n_rows, formulation
        assert est["nonzeros"] >= model.A.nnz, formulation
        assert est["nonzeros"] <= 3 * model.A.nnz, formulation  # and not uselessly loose


class _SlowHighs:
    """HiGHS that first 'thinks' for half of the time it is given (a slow machine), recording each limit."""

    def __init__(self):
        self.calls: list[tuple[float, float | None]] = []
        self.inner = HighsBackend()

    def solve(self, model, time_limit_s=None, mip_gap=None, warm_start=None):
        self.calls.append((time.perf_counter(), time_limit_s))
        wait = 0.3 if time_limit_s is None else 0.5 * time_limit_s
        time.sleep(wait)
        left = None if time_limit_s is None else max(time_limit_s - wait, 0.05)
        return self.inner.solve(model, left, mip_gap, warm_start)


def test_milp_time_limit_covers_every_stage():
    """Every solve (stage A, the LP bound, stage B) gets only what is left of time_limit_s, so the
    whole solve_milp call ends within the limit (plus the last solve's minimum of 0.05 s)."""
    inst = ITTInstance.from_scenario(load_scenario(source("ch7_itt")))
    be = _SlowHighs()
    t0 = time.perf_counter()
    res = milp.solve_milp(inst, time_limit_s=1.0, backend=be)
    wall = time.perf_counter() - t0
    assert res.schedule is not None
    assert all(limit is not None for _, limit in be.calls)
    for t_call, limit in be.calls:
        assert t_call + limit <= t0 + 1.0 + milp.MIN_SOLVE_S + 0.05
    assert wall < 1.0 + 0.3


def test_model_column_index_is_built_once():
    """MilpModel.col builds its name index once (it was rebuilt on every call: 280 s of encode at 200 vessels)."""

    class CountingNames(list):
        iterations = 0

        def __iter__(self):
            CountingNames.iterations += 1
            return super().__iter__()

    inst = ITTInstance.from_scenario(load_scenario(source("ch7_itt")))
    model = milp.build_milp(inst)
    model = MilpModel(**{**model.__dict__, "col_names": CountingNames(model.col_names)})
    for name in model.col_names[:50]:
        model.col(name)
    assert CountingNames.iterations <= 2


def test_heuristic_time_limit_holds():
    """The heuristic stops at its time limit once it has a schedule (it used to give each exact timing >= 1 s)."""
    from waterborne.schedule import solve_heuristic

    inst = ITTInstance.from_scenario(load_scenario(source("ch7_busy_port")))
    t0 = time.perf_counter()
    res = solve_heuristic(inst, 3.0)
    assert res.schedule is not None
    assert time.perf_counter() - t0 < 3.0 + 0.3


# ---------------------------------------------------------------------- obstacles
def test_start_position_inside_an_obstacle_is_an_error():
    """An obstacle covering a vessel's given start position is an error naming the position key and the obstacle."""
    d = raw("ch4_exp1")
    d["vessels"][0]["position"] = [399.0, 202.35]  # the centre of obstacle 1
    (msg,) = problems(d, "ch4_exp1")
    assert "vessels[0] (id 'V1').position" in msg and "inside obstacle 'obstacle 1" in msg
    assert "obstacles[0]" in msg and "expected a point outside every obstacle" in msg


def test_obstacle_over_the_first_waypoint_is_reported_once():
    """An obstacle moved over the route's start (where the vessel also starts by default) gives one
    error, at the waypoint; the default start position is not reported again."""
    d = raw("ch4_exp1")
    del d["vessels"][0]["position"]
    d["obstacles"][1]["center"] = [0.0, 0.0]
    (msg,) = problems(d, "ch4_exp1")
    assert "tasks[0].waypoints[0]" in msg and "obstacles[1]" in msg


def test_berth_inside_an_obstacle_is_an_error_once():
    """A berth inside an obstacle is an error at the berth; vessels starting there are not reported again."""
    d = raw("ch7_itt")
    d["obstacles"] = [{"name": "dredger", "center": [0.0, 0.0], "length_m": 50.0, "width_m": 50.0}]
    (msg,) = problems(d, "ch7_itt")
    assert "berths[0] (id '1').lat_deg" in msg and "inside obstacle 'dredger'" in msg


def test_lane_point_inside_an_obstacle_is_an_error():
    """A lane junction inside an obstacle is an error at the junction."""
    d = raw("ch7_itt")
    d["obstacles"] = [{"name": "wreck", "center": [423.3, 214.7], "length_m": 30.0, "width_m": 30.0}]
    (msg,) = problems(d, "ch7_itt")
    assert "junctions.F4" in msg and "inside obstacle 'wreck'" in msg


# ---------------------------------------------------------------------- arrivals
def test_ch4_exp2_is_a_warning_not_an_error(capsys):
    """ch4_exp2's t_r = 1673 s is earlier than route length / u_max (1700 s): validate prints a
    "warning:" line and "ok", exit 0 (the scenario is infeasible in time on purpose)."""
    assert validate_main(source("ch4_exp2")) == 0
    out = capsys.readouterr().out.strip().splitlines()
    assert out[-1] == "ok" and len(out) == 2
    assert out[0].startswith("warning: ") and "tasks[0].preferred_arrival_s" in out[0]
    assert "1673 s" in out[0] and "1699.9 s at the earliest" in out[0]


def test_only_ch4_exp2_of_the_committed_scenarios_warns():
    """Every committed scenario validates; only ch4_exp2 carries a warning, and port_day_large (600
    requests, 30 vessels) the size warning of the heuristic, measured up to 300 requests."""
    warned = set()
    for f in FILES:
        probs, warns = check_file(f)
        assert probs == [], f
        if warns:
            warned.add(f.stem)
            if f.stem == "port_day_large":
                assert len(warns) == 1 and "measured up to 300 requests" in warns[0], warns
    assert warned == {"ch4_exp2", "port_day_large"}


def test_unreachable_task_arrival_warns_with_the_numbers():
    """A preferred arrival before departure + length / u_max is a warning with the route length and the limit."""
    d = raw("ch4_exp1")
    d["tasks"][0]["preferred_arrival_s"] = 600.0
    scn = scenario_from_dict(d, source("ch4_exp1"))
    (w,) = scn.warnings
    assert "preferred arrival 600 s" in w and "2844.6 m" in w and "1.673 m/s" in w


def test_request_that_must_be_late_warns():
    """A due time earlier than the fastest possible delivery (two services and the sailing at the
    fastest level) is a warning at the request's due_s; beyond due + max_delay it says no schedule exists."""
    d = raw("ch7_itt")
    d["requests"][0]["due_s"] = 300.0  # release 125 s, two services of 120 s alone end at 365 s
    (w,) = scenario_from_dict(d, source("ch7_itt")).warnings
    assert "requests[0] (id '1').due_s" in w and "will be at least" in w
    d["scheduling"]["max_delay_s"] = 10.0
    (w,) = scenario_from_dict(d, source("ch7_itt")).warnings
    assert "no schedule can serve it" in w


# ---------------------------------------------------------------------- follow-up errors
FOLLOW_UPS = {
    "NaN junction": ("ch7_itt", lambda d: d["junctions"].__setitem__("F4", [math.nan, 0.0]), "junctions.F4"),
    "string capacity": ("ch7_itt", lambda d: d["vessel_type"].__setitem__("capacity_teu", "4"), "vessel_type.capacity_teu"),
    "negative capacity": ("ch7_itt", lambda d: d["vessel_type"].__setitem__("capacity_teu", -4), "vessel_type.capacity_teu"),
    "NaN berth id": ("ch5_five_vessels", lambda d: d["berths"][0].__setitem__("id", math.nan), "berths[0].id"),
    "berth not a table": ("ch5_five_vessels", lambda d: d["berths"].__setitem__(0, "x"), "berths"),
    "vessel without id": ("ch4_exp1", lambda d: d["vessels"][0].pop("id"), "vessels[0].id"),
    "vessels not tables": ("ch4_exp1", lambda d: d.__setitem__("vessels", "x"), "vessels"),
    "junctions not a table": ("ch7_itt", lambda d: d.__setitem__("junctions", 5), "junctions"),
    "speed_min_mps string": ("ch7_busy_port", lambda d: d["scheduling"].__setitem__("speed_min_mps", "x"), "scheduling.speed_min_mps"),
    "meta not a table": ("ch4_exp1", lambda d: d.__setitem__("meta", 5), "meta"),
    "origin not a table": ("ch7_itt", lambda d: d.__setitem__("origin", []), "origin"),
    "scheduling not a table": ("ch7_itt", lambda d: d.__setitem__("scheduling", "x"), "scheduling"),
    "vessel_type not a table": ("ch7_itt", lambda d: d.__setitem__("vessel_type", 1), "vessel_type"),
    "empty waypoints": ("ch4_exp1", lambda d: d["tasks"][0].__setitem__("waypoints", []), "tasks[0].waypoints"),
    "negative surge limit": ("ch7_itt", lambda d: d["vessel_type"]["limits"]["nu_max"].__setitem__(0, -1.0), "vessel_type.limits.nu_max"),
}


@pytest.mark.parametrize("case", sorted(FOLLOW_UPS))
def test_only_the_root_error_is_reported(case):
    """One broken value gives one problem, at its own key: references to it and checks that need it stay silent."""
    name, mutate, key = FOLLOW_UPS[case]
    d = raw(name)
    mutate(d)
    probs = problems(d, name)
    assert len(probs) == 1, probs
    assert f": {key}:" in probs[0] or f": {key} " in probs[0]


# ---------------------------------------------------------------------- crashes found by mutation
CRASHES = {
    "huge lambda": ("ch4_exp1", lambda d: d["scale"].__setitem__("lambda", 1e300), "scale.lambda"),
    "huge density ratio": ("ch4_exp1", lambda d: d["scale"].__setitem__("density_ratio", 1e300), "scale.density_ratio"),
    "huge speed_levels": ("ch7_busy_port", lambda d: d["scheduling"].__setitem__("speed_levels", 10**30), "scheduling.speed_levels"),
    "integer beyond float": ("ch7_itt", lambda d: d["vessel_type"].__setitem__("capacity_teu", 10**400), "vessel_type.capacity_teu"),
    "vector beyond float": ("ch4_exp1", lambda d: d["vessels"][0].__setitem__("position", [10**400, 0]), "vessels[0] (id 'V1').position"),
}


@pytest.mark.parametrize("case", sorted(CRASHES))
def test_former_crashes_are_scenario_errors(case):
    """Values that used to raise OverflowError/ValueError deep in the code are one ScenarioError at their key."""
    name, mutate, key = CRASHES[case]
    d = raw(name)
    mutate(d)
    probs = problems(d, name)
    assert len(probs) == 1 and f": {key}:" in probs[0], probs


# ---------------------------------------------------------------------- property: only ScenarioError
BASES = {f.stem: tomllib.loads(f.read_text()) for f in FILES}

WEIRD = st.one_of(
    st.just(math.nan),
    st.sampled_from([math.inf, -math.inf, -1.0, -1, 0, 0.0, 1e300, -1e300, 10**30, 2**63, 10**400, True, "", "x", [], {}]),
    st.floats(allow_nan=True, allow_infinity=True),
    st.integers(min_value=-(2**70), max_value=2**70),
    st.text(max_size=8),
    st.lists(st.one_of(st.floats(allow_nan=True), st.integers(-10, 10), st.text(max_size=3)), max_size=4),
    st.dictionaries(st.text(max_size=5), st.integers(-3, 3), max_size=2),
)


def _paths(d, pre=()):
    if isinstance(d, dict):
        for k, v in d.items():
            yield pre + (k,)
            yield from _paths(v, pre + (k,))
    elif isinstance(d, list):
        for i, v in enumerate(d):
            yield pre + (i,)
            yield from _paths(v, pre + (i,))


@settings(max_examples=200, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(name=st.sampled_from(sorted(BASES)), data=st.data())
def test_loader_raises_only_scenario_errors(name, data):
    """Any mutation of a committed scenario (keys deleted, wrong types, NaN, negative, huge, empty
    lists, strings; up to three at once) loads or raises ScenarioError, never another exception."""
    d = copy.deepcopy(BASES[name])
    for _ in range(data.draw(st.integers(1, 3), label="mutations")):
        paths = list(_paths(d))
        if not paths:
            break
        path = data.draw(st.sampled_from(paths), label="path")
        parent = d
        for p in path[:-1]:
            parent = parent[p]
        if data.draw(st.booleans(), label="delete"):
            del parent[path[-1]]
        else:
            parent[path[-1]] = data.draw(WEIRD, label="value")
    try:
        scenario_from_dict(d, source(name))
    except ScenarioError as exc:
        assert exc.problems and all(p.startswith(str(source(name))) for p in exc.problems)

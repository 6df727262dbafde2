"""Reading and validating scenario files (TOML, stdlib ``tomllib``).

``load_scenario(path)`` parses the file, checks every section and returns a
:class:`~waterborne.scenario.model.Scenario`; on bad input it raises
``ScenarioError(path, problems)`` listing *every* problem found, each naming the file,
the key path (``requests[2].due_s``) and what was expected. ``validate_file`` returns
that list (empty when the file is fine). The format is documented in
docs/scenario_format.md.
"""

from __future__ import annotations

import difflib
import math
import tomllib
from dataclasses import dataclass, fields, replace
from pathlib import Path
from typing import Any

import numpy as np

from waterborne.errors import ScenarioError
from waterborne.port import Berth, RectObstacle, Route, geodetic_to_local, local_to_geodetic
from waterborne.vessel.model import NU, NX, Environment
from waterborne.vessel.params import CYBERSHIP_II, Limits, VesselParams
from waterborne.vessel.scaling import FroudeScale

from .model import Request, Scenario, Task, VesselSpec, VesselType
from .traffic import COLREGS_KEYS, TRAFFIC_KINDS, ColregsSettings, TrafficSetup, TrafficTrack, TrafficVessel, nautical_to_math
from .settings import (
    ADMM_PROJECTIONS,
    ADMM_RECOVERIES,
    CONTROLLER_TABLES,
    LOCAL_PROBLEMS,
    RDMPC_BRANCH_ON,
    RDMPC_FEEDBACKS,
    RDMPC_ORDERS,
    RDMPC_SOLVERS,
    SCHEDULING_SOLVERS,
    WAITING_MODES,
    TABLE_CLASSES,
    TABLE_KEYS,
    TRAVEL_TIME_MODELS,
    ControllerSettings,
    BerthZoneSettings,
    FleetSettings,
    PPFATASettings,
    SchedulingSettings,
    field_default,
)
from .sizes import (
    FLEET_MPC_MEASURED_VESSELS,
    HEURISTIC_MEASURED_REQUESTS,
    HEURISTIC_MEASURED_VESSELS,
    MILP_BUILD_S_PER_NONZERO,
    MILP_MAX_NONZEROS,
    milp_size,
)

__all__ = ["TRAVEL_TIME_MODELS", "check_file", "load_scenario", "scenario_from_dict", "validate_file", "validate_main"]

#: Hull parameter sets a scenario can name in ``vessel_type.params`` (all model scale).
PARAM_SETS: dict[str, VesselParams] = {"cybership2": CYBERSHIP_II}

# Allowed keys of every table (the values say what is expected, used in messages).
SECTIONS = {
    "meta": "table",
    "origin": "table",
    "scale": "table",
    "environment": "table",
    "vessel_type": "table",
    "vessels": "array of tables",
    "tasks": "array of tables",
    "obstacles": "array of tables",
    "berths": "array of tables",
    "junctions": "table",
    "lanes": "array of tables",
    "requests": "array of tables",
    "scheduling": "table",
    "fleet": "table",
    "berth_zones": "table",
    "controller": "table",
    "replay": "table",
    "traffic": "array of tables",
    "traffic_situation": "table",
    "colregs": "table",
}
KEYS: dict[str, tuple[str, ...]] = {
    "meta": ("name", "description", "seed", "duration_s", "duration_model_s", "sampling_time_s", "sampling_time_model_s"),
    "origin": ("lat_deg", "lon_deg"),
    "scale": ("lambda", "density_ratio"),
    "environment": (
        "current_speed_mps", "current_direction_deg", "force_mean_N", "force_direction_deg", "force_std_N",
    ),
    "vessel_type": ("params", "overrides", "limits", "limits_model", "length_m", "capacity_teu", "container_mass_kg"),
    "limits": ("nu_min", "nu_max", "tau_min", "tau_max"),
    "vessels": (
        "id", "start_berth", "position", "position_latlon", "heading_deg", "surge_mps", "sway_mps", "yaw_rate_degps",
    ),
    "tasks": (
        "vessel", "waypoints", "waypoints_latlon", "waypoint_names", "departure_s", "preferred_arrival_s",
        "delay_tolerance_s", "final_heading_deg",
    ),
    "obstacles": ("name", "center", "center_latlon", "length_m", "width_m", "heading_deg"),
    "berths": ("id", "name", "position", "lat_deg", "lon_deg", "holding_points"),
    "junction": ("position", "lat_deg", "lon_deg"),
    "lanes": ("from", "to", "via"),
    "requests": ("id", "origin", "destination", "volume_teu", "release_s", "due_s", "announced_s"),
    # the settings tables: their keys are stated with their dataclasses (waterborne.scenario.settings)
    "scheduling": tuple(TABLE_KEYS["scheduling"]),
    "weights": tuple(TABLE_KEYS["scheduling.weights"]),
    "fleet": tuple(TABLE_KEYS["fleet"]),
    "berth_zones": tuple(TABLE_KEYS["berth_zones"]),
    "replay": ("csv", "scale"),
}  # fmt: skip

#: [replay] scale: the force table's t_s, tau_u_N, tau_v_N, tau_r_Nm at full scale (SI) or at
#: model scale (the basin's seconds, N and N·m), converted through the scenario's [scale]
REPLAY_SCALES = ("full", "model")

#: [scale] lambda and density_ratio are kept in this range, so that every Froude factor
#: (up to lambda^5.5, a moment of inertia) is a finite, non-zero float
SCALE_RANGE = (1e-3, 1e4)
#: [scheduling] speed_levels: at most this many levels (one binary per level and arc)
MAX_SPEED_LEVELS = 100

_MISSING = object()


class _Reader:
    """Collects problems while reading one file; every accessor returns None on a problem."""

    def __init__(self, path: Path | str):
        self.path = str(path)
        self.problems: list[str] = []
        #: findings that do not stop a run (an arrival earlier than the speed limit allows,
        #: sizes beyond what was measured): ``validate`` prints them as "warning: ..." lines
        self.warnings: list[str] = []

    # -------------------------------------------------------------- reporting
    def problem(self, key: str, message: str) -> None:
        self.problems.append(f"{self.path}: {key}: {message}")

    def warning(self, key: str, message: str) -> None:
        self.warnings.append(f"{self.path}: {key}: {message}")

    def check_keys(self, table: dict, where: str, allowed: tuple[str, ...]) -> None:
        for k in table:
            if k not in allowed:
                near = difflib.get_close_matches(k, allowed, n=1, cutoff=0.6)
                hint = f"; did you mean '{near[0]}'?" if near else f"; expected one of {', '.join(allowed)}"
                self.problem(_join(where, k), f"unknown key '{k}'{hint}")

    # -------------------------------------------------------------- scalar accessors
    def number(
        self,
        tbl: dict,
        key: str,
        where: str,
        *,
        required: bool = False,
        default: Any = None,
        minimum: float | None = None,
        positive: bool = False,
        maximum: float | None = None,
    ) -> float | None:
        kp = _join(where, key)
        v = tbl.get(key, _MISSING)
        if v is _MISSING:
            if required:
                self.problem(kp, "missing; expected a number")
            return default
        if isinstance(v, bool) or not isinstance(v, (int, float)):
            self.problem(kp, f"expected a number, got {_describe(v)}")
            return None
        try:
            v = float(v)
        except OverflowError:  # an integer beyond the float range
            v = math.inf
        if not math.isfinite(v):
            self.problem(kp, f"expected a finite number, got {v}")
            return None
        if positive and v <= 0:
            self.problem(kp, f"expected a positive number, got {_fmt(v)}")
            return None
        if minimum is not None and v < minimum:
            self.problem(kp, f"expected a number >= {_fmt(minimum)}, got {_fmt(v)}")
            return None
        if maximum is not None and v > maximum:
            self.problem(kp, f"expected a number <= {_fmt(maximum)}, got {_fmt(v)}")
            return None
        return v

    def integer(
        self, tbl: dict, key: str, where: str, *, default: Any = None, minimum: int | None = None, maximum: int | None = None
    ) -> int | None:
        kp = _join(where, key)
        v = tbl.get(key, _MISSING)
        if v is _MISSING:
            return default
        if isinstance(v, bool) or not isinstance(v, int):
            self.problem(kp, f"expected an integer, got {_describe(v)}")
            return None
        if minimum is not None and v < minimum:
            self.problem(kp, f"expected an integer >= {minimum}, got {v}")
            return None
        if maximum is not None and v > maximum:
            self.problem(kp, f"expected an integer <= {maximum}, got {_describe(v)}")
            return None
        return int(v)

    def string(self, tbl: dict, key: str, where: str, *, required: bool = False, default: Any = None) -> str | None:
        kp = _join(where, key)
        v = tbl.get(key, _MISSING)
        if v is _MISSING:
            if required:
                self.problem(kp, "missing; expected a string")
            return default
        if not isinstance(v, str):
            self.problem(kp, f"expected a string, got {_describe(v)}")
            return None
        return v

    def ident(self, tbl: dict, key: str, where: str, *, required: bool = False) -> str | None:
        """An id or a reference to one: a string, or an integer (Table 7.1 numbers berths) taken as its decimal text."""
        kp = _join(where, key)
        v = tbl.get(key, _MISSING)
        if v is _MISSING:
            if required:
                self.problem(kp, "missing; expected an id (string or integer)")
            return None
        if isinstance(v, bool) or not isinstance(v, (str, int)) or (isinstance(v, str) and not v.strip()):
            self.problem(kp, f"expected an id (non-empty string or integer), got {_describe(v)}")
            return None
        return str(v)

    def table(self, tbl: dict, key: str, where: str) -> dict | None:
        v = tbl.get(key, _MISSING)
        if v is _MISSING:
            return None
        if not isinstance(v, dict):
            self.problem(_join(where, key), f"expected a table, got {_describe(v)}")
            return None
        return v

    def boolean(self, tbl: dict, key: str, where: str, *, default: Any = None) -> bool | None:
        v = tbl.get(key, _MISSING)
        if v is _MISSING:
            return default
        if not isinstance(v, bool):
            self.problem(_join(where, key), f"expected true or false, got {_describe(v)}")
            return None
        return v

    def choice(self, tbl: dict, key: str, where: str, options: tuple[str, ...], *, default: Any = None) -> str | None:
        v = tbl.get(key, _MISSING)
        if v is _MISSING:
            return default
        if v not in options:
            self.problem(_join(where, key), f"expected one of {', '.join(repr(m) for m in options)}, got {_describe(v)}")
            return None
        return v

    def numbers(
        self, tbl: dict, key: str, where: str, n: int | None = None, *, default: Any = None, scalar: bool = False,
        minimum: float | None = None,
    ) -> tuple[float, ...] | None:
        """An array of finite numbers (``n`` of them when given; a single number stands for ``n`` equal
        ones when ``scalar``), each >= ``minimum`` when given: a diagonal of weights."""
        kp = _join(where, key)
        v = tbl.get(key, _MISSING)
        if v is _MISSING:
            return default
        if scalar and n is not None and isinstance(v, (int, float)) and not isinstance(v, bool):
            v = [v] * n
        count = "" if n is None else f"{n} "
        lower = "" if minimum is None else f" >= {_fmt(minimum)}"
        what = f"an array of {count}finite numbers{lower}" + (" (or one number)" if scalar else "")
        if not isinstance(v, list) or (n is not None and len(v) != n) or not all(
            isinstance(x, (int, float)) and not isinstance(x, bool) and _finite_or_none(x) is not None for x in v
        ):
            self.problem(kp, f"expected {what}, got {_describe(v)}")
            return None
        out = tuple(float(x) for x in v)
        if minimum is not None and any(x < minimum for x in out):
            self.problem(kp, f"expected {what}, got {list(out)}")
            return None
        return out

    def array_of_tables(self, tbl: dict, key: str) -> list[dict]:
        v = tbl.get(key, _MISSING)
        if v is _MISSING:
            return []
        if not isinstance(v, list) or not all(isinstance(x, dict) for x in v):
            self.problem(key, f"expected an array of tables ([[{key}]] entries), got {_describe(v)}")
            return []
        return v

    # -------------------------------------------------------------- vectors and points
    def vector(self, tbl: dict, key: str, where: str, n: int, *, required: bool = False) -> np.ndarray | None:
        kp = _join(where, key)
        v = tbl.get(key, _MISSING)
        if v is _MISSING:
            if required:
                self.problem(kp, f"missing; expected an array of {n} numbers")
            return None
        return self.vector_value(v, kp, n)

    def vector_value(self, v: Any, kp: str, n: int) -> np.ndarray | None:
        if not isinstance(v, list) or len(v) != n:
            self.problem(kp, f"expected an array of {n} numbers, got {_describe(v)}")
            return None
        if any(isinstance(x, bool) or not isinstance(x, (int, float)) for x in v):
            self.problem(kp, f"expected an array of {n} numbers, got {_describe(v)}")
            return None
        try:
            a = np.array(v, dtype=float)
        except OverflowError:  # an integer beyond the float range
            a = np.full(n, np.inf)
        if not np.all(np.isfinite(a)):
            self.problem(kp, f"expected finite numbers, got {v} (NaN or infinite coordinates)")
            return None
        return a

    def latlon(self, v: Any, kp: str) -> tuple[float, float] | None:
        a = self.vector_value(v, kp, 2)
        if a is None:
            return None
        return self.check_latlon(a[0], a[1], kp)

    def check_latlon(self, lat: float, lon: float, kp: str) -> tuple[float, float] | None:
        if not (-90.0 <= lat <= 90.0 and -180.0 <= lon <= 180.0):
            self.problem(kp, f"expected latitude in [-90, 90] and longitude in [-180, 180] degrees, got ({lat}, {lon})")
            return None
        return float(lat), float(lon)

    def points(self, v: Any, kp: str) -> np.ndarray | None:
        if not isinstance(v, list) or not all(isinstance(p, list) for p in v):
            self.problem(kp, f"expected an array of [x, y] pairs, got {_describe(v)}")
            return None
        out = []
        ok = True
        for i, p in enumerate(v):
            a = self.vector_value(p, f"{kp}[{i}]", 2)
            if a is None:
                ok = False
            else:
                out.append(a)
        return np.array(out).reshape(-1, 2) if ok else None


def _join(where: str, key: str) -> str:
    return f"{where}.{key}" if where else key


def _tables(v: Any) -> bool:
    """True for an array of tables (what [[name]] entries parse to)."""
    return isinstance(v, list) and all(isinstance(x, dict) for x in v)


def _is_ident(v: Any) -> bool:
    """True for what ``_Reader.ident`` accepts: a non-empty string or an integer."""
    return (isinstance(v, str) and bool(v.strip())) or (isinstance(v, int) and not isinstance(v, bool))


def _fmt(v: float) -> str:
    return f"{v:g}"


def _describe(v: Any) -> str:
    kind = {bool: "boolean", int: "integer", float: "number", str: "string", list: "array", dict: "table"}.get(type(v))
    if kind is None:
        kind = type(v).__name__
    text = repr(v)
    if len(text) > 40:
        text = text[:37] + "..."
    return f"{kind} {text}"


# ====================================================================== public API
def load_scenario(path: str | Path) -> Scenario:
    """Read, validate and build the scenario in ``path``; raise ``ScenarioError`` listing every problem."""
    path = Path(path)
    try:
        raw = path.read_bytes()
    except OSError as exc:
        raise ScenarioError(str(path), [f"{path}: cannot read the file ({exc.strerror or exc})"]) from None
    try:
        data = tomllib.loads(raw.decode("utf-8"))
    except UnicodeDecodeError as exc:
        raise ScenarioError(str(path), [f"{path}: not UTF-8 text ({exc.reason} at byte {exc.start})"]) from None
    except tomllib.TOMLDecodeError as exc:
        raise ScenarioError(str(path), [f"{path}: not valid TOML: {exc}"]) from None
    return _build(data, path)


def scenario_from_dict(data: dict, source: str | Path = "<dict>") -> Scenario:
    """Validate and build a scenario from the dict a TOML file would parse to (for notebooks and tests).

    ``source`` names the input in messages; relative paths (``replay.csv``) are resolved
    against its folder.
    """
    if not isinstance(data, dict):
        raise ScenarioError(str(source), [f"{source}: expected a table of sections, got {_describe(data)}"])
    return _build(data, Path(source))


def validate_file(path: str | Path) -> list[str]:
    """Every problem of the scenario file ``path`` (file, key path, what was expected); [] when it is valid."""
    return check_file(path)[0]


def check_file(path: str | Path) -> tuple[list[str], list[str]]:
    """(problems, warnings) of the scenario file ``path``; a file with only warnings is valid."""
    try:
        scn = load_scenario(path)
    except ScenarioError as exc:
        return list(exc.problems), list(exc.warnings)
    return [], list(scn.warnings)


def validate_main(path: str | Path) -> int:
    """``waterborne validate FILE``: print "ok" or the problems, one per line; return 0 or 1.

    Warnings (a file that loads but asks for something no hull can do, or a size beyond
    those measured) come first as "warning: ..." lines and do not change the exit status.
    """
    problems, warnings = check_file(path)
    for w in warnings:
        print(f"warning: {w}")
    if not problems:
        print("ok")
        return 0
    print(f"{path}: {len(problems)} problem(s)")
    for p in problems:
        print(f"  - {p}")
    return 1


# ====================================================================== building
def _build(data: dict, path: Path) -> Scenario:
    """Every section read by its reader (below, in file order), then the checks across sections."""
    rd = _Reader(path)
    f = _File(rd, data, path)
    _check_sections(rd, data)
    meta = _read_meta(rd, f)
    frame = _read_origin(rd, f)
    env = _read_environment(rd, f)
    vessel_type = _vessel_type(rd, f.section("vessel_type"), "vessel_type" in data, meta.scale) if (
        f.given("vessel_type") or "vessel_type" not in data) else None  # fmt: skip
    berths = _read_berths(rd, f, frame)
    junctions = _read_junctions(rd, f, frame)
    lanes, via_points = _read_lanes(rd, f, berths, junctions)
    task_tables, vessel_tables = rd.array_of_tables(data, "tasks"), rd.array_of_tables(data, "vessels")
    tasks = _read_tasks(rd, f, frame, task_tables, vessel_tables)
    vessels, vessel_starts = _read_vessels(rd, frame, berths, tasks, vessel_tables)
    obstacles, obstacle_index = _read_obstacles(rd, f, frame)
    requests, capacity, cap_broken = _read_requests(rd, f, berths)
    scheduling = None
    if f.given("scheduling"):
        scheduling = _scheduling(rd, f.section("scheduling"), capacity, meta.duration, cap_broken)
    elif requests and "scheduling" not in data:
        rd.problem("scheduling", "requests given but no [scheduling] section; expected speeds, service time, berth interval")
    fleet = _read_fleet(rd, f)
    berth_zones = _read_berth_zones(rd, f)
    controller = _read_controller(rd, f, meta.scale)
    replay, replay_scale = _read_replay(rd, f)
    traffic = _read_traffic(rd, f, frame, vessel_type)

    # --- what can be checked across sections: obstacles over starts, berths and waypoints
    # (errors), arrivals earlier than the speed limit allows and sizes (warnings or errors)
    points: list[tuple[str, str, np.ndarray]] = [("berth", berths.where[b], berths.berths[b].position) for b in berths.berths]
    points += [("junction", f"junctions.{n}", p) for n, p in junctions.points.items()]
    points += [("via point", kp, p) for kp, p in via_points]
    points += [("start position", kp, p) for kp, p in vessel_starts]
    for (where, kp), task in zip(tasks.keys, tasks.tasks):
        points += [("waypoint", f"{kp}[{j}]", p) for j, p in enumerate(task.route.waypoints)]
    _check_obstacles(rd, obstacles, obstacle_index, points)
    _check_arrivals(rd, vessel_type, tasks.tasks, tasks.keys)
    _check_request_windows(rd, scheduling, requests, vessels, berths.berths, lanes)
    _check_sizes(rd, scheduling, requests, vessels)

    if rd.problems:
        raise ScenarioError(str(path), rd.problems, rd.warnings)
    return Scenario(
        name=meta.name,
        source=path,
        description=meta.description,
        origin=frame.origin,
        sampling_time_s=float(meta.sampling_time),  # type: ignore[arg-type]
        duration_s=float(meta.duration),  # type: ignore[arg-type]
        seed=int(meta.seed),  # type: ignore[arg-type]
        scale=meta.scale,
        environment=env,
        vessel_type=vessel_type,  # type: ignore[arg-type]
        vessels=tuple(vessels),
        tasks=tuple(tasks.tasks),
        obstacles=tuple(obstacles),
        berths=berths.berths,
        lanes=lanes,
        requests=tuple(requests),
        scheduling=scheduling,
        fleet=fleet,
        berth_zones=berth_zones,
        controller=controller,
        replay_csv=replay,
        replay_scale=replay_scale,
        traffic=traffic,
        warnings=tuple(rd.warnings),
    )


class _File:
    """The parsed file as the section readers see it."""

    def __init__(self, rd: _Reader, data: dict, path: Path) -> None:
        self.rd, self.data, self.path = rd, data, path

    def given(self, name: str) -> bool:
        """The section is in the file and is a table (a non-table one is reported by ``_check_sections``)."""
        return isinstance(self.data.get(name), dict)

    def section(self, name: str) -> dict:
        """The table ``name`` ({} when absent or not a table), its unknown keys reported (call once per section)."""
        v = self.data.get(name, {})
        if isinstance(v, dict):
            if name in KEYS:
                self.rd.check_keys(v, name, KEYS[name])
            return v
        return {}

    def raw_table(self, name: str) -> dict:
        """The table ``name`` as written ({} when absent or not a table), nothing reported."""
        v = self.data.get(name)
        return v if isinstance(v, dict) else {}


def _check_sections(rd: _Reader, data: dict) -> None:
    """Unknown sections, and sections that must be tables but are not."""
    for k, v in data.items():
        if k not in SECTIONS:
            near = difflib.get_close_matches(k, list(SECTIONS), n=1, cutoff=0.6)
            hint = f"; did you mean '{near[0]}'?" if near else f"; expected one of {', '.join(SECTIONS)}"
            rd.problem(k, f"unknown section '{k}'{hint}")
        elif SECTIONS[k] == "table" and not isinstance(v, dict):
            rd.problem(k, f"expected a table [{k}], got {_describe(v)}")


@dataclass(frozen=True)
class _Meta:
    """[meta] with the [scale] its model-scale times need (None where a problem was reported)."""

    name: str
    description: str
    seed: int | None
    duration: float | None
    sampling_time: float | None
    scale: FroudeScale


def _read_meta(rd: _Reader, f: _File) -> _Meta:
    """[meta] and [scale]: name, seed, the simulated time and T_s (full or model scale)."""
    data = f.data
    meta = f.section("meta")
    if "meta" not in data:
        rd.problem("meta", "missing section; expected [meta] with name, duration_s and a sampling time")
    name = rd.string(meta, "name", "meta", required=f.given("meta")) or f.path.stem
    description = rd.string(meta, "description", "meta", default="") or ""
    seed = rd.integer(meta, "seed", "meta", default=0, minimum=0)
    duration = rd.number(meta, "duration_s", "meta", positive=True)  # or duration_model_s, below

    sc = f.section("scale")
    # bounded so that the scale factors (up to lambda^5.5) stay finite numbers
    lam = rd.number(sc, "lambda", "scale", default=70.0, minimum=SCALE_RANGE[0], maximum=SCALE_RANGE[1])
    rho = rd.number(sc, "density_ratio", "scale", default=1.0, minimum=SCALE_RANGE[0], maximum=SCALE_RANGE[1])
    scale = FroudeScale(lam=lam or 70.0, density_ratio=rho or 1.0)

    ts_full = rd.number(meta, "sampling_time_s", "meta", positive=True)
    ts_model = rd.number(meta, "sampling_time_model_s", "meta", positive=True)
    sampling_time = None
    if "sampling_time_s" in meta and "sampling_time_model_s" in meta:
        rd.problem("meta.sampling_time_s", "give either sampling_time_s (full scale) or sampling_time_model_s, not both")
    elif ts_full is not None:
        sampling_time = ts_full
    elif ts_model is not None:
        sampling_time = float(scale.to_full(ts_model, "time"))
    elif "sampling_time_s" not in meta and "sampling_time_model_s" not in meta and f.given("meta"):
        rd.problem("meta.sampling_time_s", "missing; expected a positive sampling time (sampling_time_s at full scale or sampling_time_model_s)")
    dur_model = rd.number(meta, "duration_model_s", "meta", positive=True)
    if "duration_s" in meta and "duration_model_s" in meta:
        rd.problem("meta.duration_s", "give either duration_s (full scale) or duration_model_s, not both")
    elif dur_model is not None:
        duration = float(scale.to_full(dur_model, "time"))
    elif "duration_s" not in meta and "duration_model_s" not in meta and f.given("meta"):
        rd.problem("meta.duration_s", "missing; expected a positive simulated time (duration_s at full scale or duration_model_s)")
    return _Meta(name, description, seed, duration, sampling_time, scale)


class _Frame:
    """The file's local frame: [origin] and the conversion of lat/lon points to local metres."""

    def __init__(self, rd: _Reader, origin: tuple[float, float] | None, origin_given: bool) -> None:
        self.rd, self.origin, self.origin_given = rd, origin, origin_given

    def to_local(self, latlon: tuple[float, float] | None, kp: str) -> np.ndarray | None:
        if latlon is None:
            return None
        if self.origin is None:
            if not self.origin_given:
                self.rd.problem(kp, "lat/lon given but the file has no [origin]; expected [origin] lat_deg/lon_deg")
            return None
        e, n = geodetic_to_local(latlon[0], latlon[1], self.origin[0], self.origin[1])
        return np.array([float(e), float(n)])

    def point_or_latlon(self, tbl: dict, local_key: str, latlon_key: str, where: str) -> np.ndarray | None:
        """The point under ``local_key`` ([x, y]) or ``latlon_key``; ``_MISSING`` when neither is written."""
        rd = self.rd
        has_l, has_g = local_key in tbl, latlon_key in tbl
        if has_l and has_g:
            rd.problem(_join(where, local_key), f"give either {local_key} or {latlon_key}, not both")
            return None
        if has_l:
            return rd.vector(tbl, local_key, where, 2)
        if has_g:
            return self.to_local(rd.latlon(tbl[latlon_key], _join(where, latlon_key)), _join(where, latlon_key))
        return _MISSING  # type: ignore[return-value]

    def position(self, b: dict, where: str):
        """(position, lat, lon) of a berth or junction table (:func:`_berth_position`)."""
        return _berth_position(self.rd, b, where, self.origin, self.origin_given)


def _read_origin(rd: _Reader, f: _File) -> _Frame:
    """[origin]: the WGS-84 origin of the local frame (both coordinates required when given)."""
    origin = None
    if f.given("origin"):
        o = f.section("origin")
        lat = rd.number(o, "lat_deg", "origin", required=True, minimum=-90.0, maximum=90.0)
        lon = rd.number(o, "lon_deg", "origin", required=True, minimum=-180.0, maximum=180.0)
        if lat is not None and lon is not None:
            origin = (lat, lon)
    return _Frame(rd, origin, "origin" in f.data)


def _read_environment(rd: _Reader, f: _File) -> Environment:
    """[environment]: known current (3.4) and the environmental force b ~ N(b̄, Σ) (3.2), (3.6)."""
    env_t = f.section("environment")
    return Environment(
        current_speed_mps=rd.number(env_t, "current_speed_mps", "environment", default=0.0, minimum=0.0) or 0.0,
        current_direction_rad=math.radians(rd.number(env_t, "current_direction_deg", "environment", default=0.0) or 0.0),
        force_N=rd.number(env_t, "force_mean_N", "environment", default=0.0) or 0.0,
        force_direction_rad=math.radians(rd.number(env_t, "force_direction_deg", "environment", default=0.0) or 0.0),
        force_std_N=rd.number(env_t, "force_std_N", "environment", default=0.0, minimum=0.0) or 0.0,
    )


@dataclass
class _Berths:
    """The [[berths]] read so far, and what a reference to an unknown one may mean."""

    berths: dict[str, Berth]
    where: dict[str, str]  # id -> key path of its coordinates (for the obstacle check)
    declared: set[str]  # ids written in the file, valid or not (no follow-up errors)
    #: a [[berths]] section that cannot be read, or an entry without a readable id: any
    #: unknown berth may be that one, so references to unknown berths are not reported
    opaque: bool
    in_file: bool

    def ref(self, rd: _Reader, tbl: dict, key: str, where: str, *, required: bool) -> str | None:
        """The berth id under ``key``: None when missing, unknown (reported) or broken (reported there)."""
        ref = rd.ident(tbl, key, where, required=required)
        if ref is not None and ref not in self.berths and (ref in self.declared or self.opaque):
            return None  # the berth itself is broken and already reported
        if ref is not None and ref not in self.berths and self.in_file:
            near = difflib.get_close_matches(ref, sorted(self.declared), n=1, cutoff=0.5)
            hint = f" (did you mean '{near[0]}'?)" if near else ""
            rd.problem(_join(where, key), f"unknown berth '{ref}'{hint}; expected one of {', '.join(sorted(self.declared)) or '(none defined)'}")
            return None
        if ref is not None and not self.in_file:
            rd.problem(_join(where, key), f"unknown berth '{ref}'; the file defines no [[berths]]")
            return None
        return ref


def _read_berths(rd: _Reader, f: _File, frame: _Frame) -> _Berths:
    """[[berths]]: unique ids, a name, a position in local metres or lat/lon."""
    data = f.data
    out = _Berths({}, {}, set(), "berths" in data and not _tables(data["berths"]), "berths" in data)
    for i, b in enumerate(rd.array_of_tables(data, "berths")):
        where = f"berths[{i}]"
        bid = rd.ident(b, "id", where, required=True)
        if bid is None:
            out.opaque = True
        else:
            if bid in out.declared:
                rd.problem(f"berths[{i}].id", f"duplicate berth id '{bid}'; expected unique ids")
                continue
            out.declared.add(bid)
            where = f"berths[{i}] (id '{bid}')"
        rd.check_keys(b, where, KEYS["berths"])
        bname = rd.string(b, "name", where, default=bid or "") or (bid or "")
        pos, lat, lon = frame.position(b, where)
        if bid is None or pos is None:
            continue
        holds = ()
        if "holding_points" in b:
            pts = rd.points(b["holding_points"], f"{where}.holding_points")
            holds = () if pts is None else tuple(pts)
        out.berths[bid] = Berth(bid, bname, pos, lat, lon, holds)
        out.where[bid] = f"{where}.{'position' if 'position' in b else 'lat_deg'}"
    return out


@dataclass(frozen=True)
class _Junctions:
    """[junctions]: the named fairway points read, and the names written (valid or not)."""

    points: dict[str, np.ndarray]
    declared: set[str]
    opaque: bool  # the section is not a table (reported as such): any name may be meant


def _read_junctions(rd: _Reader, f: _File, frame: _Frame) -> _Junctions:
    """[junctions]: NAME = [x, y] or NAME = { lat_deg = .., lon_deg = .. }."""
    jt = f.data.get("junctions", {})
    if not isinstance(jt, dict):  # reported as "expected a table [junctions]"
        return _Junctions({}, set(), True)
    points: dict[str, np.ndarray] = {}
    for jname, jv in jt.items():
        kp = f"junctions.{jname}"
        if isinstance(jv, list):
            p = rd.vector_value(jv, kp, 2)
        elif isinstance(jv, dict):
            rd.check_keys(jv, kp, KEYS["junction"])
            p, _, _ = frame.position(jv, kp)
        else:
            rd.problem(kp, f"expected [x, y] or a table with lat_deg/lon_deg, got {_describe(jv)}")
            p = None
        if p is not None:
            points[jname] = p
    return _Junctions(points, set(jt), False)


def _read_lanes(rd: _Reader, f: _File, berths: _Berths, junctions: _Junctions):
    """[[lanes]]: berth to berth through junctions or [x, y] points, at most one per pair.

    Returns the lanes by (from, to) and the [x, y] via points with their key paths (for the
    obstacle check).
    """
    lanes: dict[tuple[str, str], Route] = {}
    via_points: list[tuple[str, np.ndarray]] = []
    for i, ln in enumerate(rd.array_of_tables(f.data, "lanes")):
        where = f"lanes[{i}]"
        rd.check_keys(ln, where, KEYS["lanes"])
        a = berths.ref(rd, ln, "from", where, required=True)
        b = berths.ref(rd, ln, "to", where, required=True)
        via = _lane_via(rd, ln, where, junctions, via_points)
        if a is None or b is None or via is None:
            continue
        if a == b:
            rd.problem(f"{where}.to", f"lane joins berth '{a}' to itself; expected two different berths")
            continue
        if (a, b) in lanes or (b, a) in lanes:
            rd.problem(where, f"second lane between berths '{a}' and '{b}'; expected at most one per pair (lanes are used both ways)")
            continue
        pts, names = via
        ba, bb = berths.berths[a], berths.berths[b]
        route = _route(rd, np.vstack([ba.position, *pts, bb.position]), where, (ba.name, *names, bb.name))
        if route is not None:
            lanes[(a, b)] = route
    return lanes, via_points


def _lane_via(rd: _Reader, ln: dict, where: str, junctions: _Junctions, via_points: list):
    """(points, names) of a lane's ``via`` list, or None when one of them is unusable (reported)."""
    via = ln.get("via", [])
    if not isinstance(via, list):
        rd.problem(f"{where}.via", f"expected an array of junction names or [x, y] points, got {_describe(via)}")
        return None
    pts: list[np.ndarray] = []
    names: list[str] = []
    ok = True
    for j, v in enumerate(via):
        kp = f"{where}.via[{j}]"
        if isinstance(v, str):
            if v not in junctions.points and (v in junctions.declared or junctions.opaque):
                ok = False  # the junction itself is broken and already reported
            elif v not in junctions.points:
                near = difflib.get_close_matches(v, list(junctions.points), n=1, cutoff=0.5)
                hint = f" (did you mean '{near[0]}'?)" if near else ""
                rd.problem(kp, f"unknown junction '{v}'{hint}; expected a name under [junctions]")
                ok = False
            else:
                pts.append(junctions.points[v])
                names.append(v)
        else:
            p = rd.vector_value(v, kp, 2)
            if p is None:
                ok = False
            else:
                pts.append(p)
                names.append(f"via {j}")
                via_points.append((kp, p))
    return (pts, names) if ok else None


@dataclass
class _Tasks:
    """The [[tasks]] read: the tasks, (entry, waypoints key) per task, each vessel's first task."""

    tasks: list[Task]
    keys: list[tuple[str, str]]
    first: dict[str, Task]


def _read_tasks(rd: _Reader, f: _File, frame: _Frame, task_tables: list[dict], vessel_tables: list[dict]) -> _Tasks:
    """[[tasks]] of chapters 4-6: a vessel of [[vessels]], a route, departure and arrival times."""
    data = f.data
    vessel_ids = [v.get("id") for v in vessel_tables]
    known = {str(v) for v in vessel_ids if _is_ident(v)}
    # a [[vessels]] section that cannot be read or an entry without a readable id: a task
    # naming an unknown vessel may mean that one (no follow-up problem)
    opaque = ("vessels" in data and not _tables(data["vessels"])) or not all(_is_ident(v) for v in vessel_ids)
    out = _Tasks([], [], {})
    for i, t in enumerate(task_tables):
        where = f"tasks[{i}]"
        rd.check_keys(t, where, KEYS["tasks"])
        vid = rd.ident(t, "vessel", where, required=True)
        if vid is not None and vid not in known and opaque:
            vid = None
        elif vid is not None and vid not in known:
            near = difflib.get_close_matches(vid, sorted(known), n=1, cutoff=0.5)
            hint = f" (did you mean '{near[0]}'?)" if near else ""
            rd.problem(f"{where}.vessel", f"unknown vessel '{vid}'{hint}; expected an id from [[vessels]]")
            vid = None
        route, kp_route = _task_route(rd, t, where, frame)
        dep = rd.number(t, "departure_s", where, default=0.0, minimum=0.0)
        arr = rd.number(t, "preferred_arrival_s", where)
        if arr is not None and dep is not None and arr <= dep:
            rd.problem(f"{where}.preferred_arrival_s", f"arrival {_fmt(arr)} s is not after the departure {_fmt(dep)} s; expected preferred_arrival_s > departure_s")
            arr = None
        tol = rd.number(t, "delay_tolerance_s", where, minimum=0.0)
        fh = rd.number(t, "final_heading_deg", where)
        if vid is None or route is None or dep is None:
            continue
        task = Task(vid, route, dep, arr, tol, None if fh is None else math.radians(fh))
        out.tasks.append(task)
        out.keys.append((where, kp_route))
        out.first.setdefault(vid, task)
    return out


def _task_route(rd: _Reader, t: dict, where: str, frame: _Frame) -> tuple[Route | None, str]:
    """A task's route from ``waypoints`` or ``waypoints_latlon`` (and ``waypoint_names``), with its key path."""
    wp = None
    has_l, has_g = "waypoints" in t, "waypoints_latlon" in t
    if has_l and has_g:
        rd.problem(f"{where}.waypoints", "give either waypoints (local metres) or waypoints_latlon, not both")
    elif has_l:
        wp = rd.points(t["waypoints"], f"{where}.waypoints")
    elif has_g:
        ll = rd.points(t["waypoints_latlon"], f"{where}.waypoints_latlon")
        if ll is not None:
            conv = [frame.to_local(rd.check_latlon(la, lo, f"{where}.waypoints_latlon[{j}]"), f"{where}.waypoints_latlon[{j}]")
                    for j, (la, lo) in enumerate(ll)]  # fmt: skip
            wp = None if any(c is None for c in conv) else np.array(conv)
    else:
        rd.problem(f"{where}.waypoints", "missing route; expected waypoints = [[x, y], ...] (at least two) or waypoints_latlon")
    names = None
    if "waypoint_names" in t:
        wn = t["waypoint_names"]
        if not isinstance(wn, list) or not all(isinstance(s, str) for s in wn):
            rd.problem(f"{where}.waypoint_names", f"expected an array of strings, got {_describe(wn)}")
        elif wp is not None and len(wp) >= 2 and len(wn) != len(wp):
            rd.problem(f"{where}.waypoint_names", f"{len(wn)} names for {len(wp)} waypoints; expected one name per waypoint")
        else:
            names = tuple(wn)
    kp_route = f"{where}.waypoints" if not has_g else f"{where}.waypoints_latlon"
    return (_route(rd, wp, kp_route, names) if wp is not None else None), kp_route


def _read_vessels(rd: _Reader, frame: _Frame, berths: _Berths, tasks: _Tasks, vessel_tables: list[dict]):
    """[[vessels]]: unique ids and start states; a start defaults to the start berth, else the first waypoint.

    Returns the vessels and the start positions written in the file with their key paths
    (a default start is checked where it comes from).
    """
    vessels: list[VesselSpec] = []
    starts: list[tuple[str, np.ndarray]] = []
    seen: set[str] = set()
    for i, v in enumerate(vessel_tables):
        where = f"vessels[{i}]"
        vid = rd.ident(v, "id", where, required=True)
        if vid is not None:
            if vid in seen:
                rd.problem(f"{where}.id", f"duplicate vessel id '{vid}'; expected unique ids")
                continue
            seen.add(vid)
            where = f"vessels[{i}] (id '{vid}')"
        rd.check_keys(v, where, KEYS["vessels"])
        sb = berths.ref(rd, v, "start_berth", where, required=False)
        pos = frame.point_or_latlon(v, "position", "position_latlon", where)
        task = tasks.first.get(vid) if vid is not None else None
        if pos is _MISSING:
            if sb is not None:
                pos = berths.berths[sb].position.copy()
            elif task is not None:
                pos = task.route.start.copy()
            elif "start_berth" not in v and vid is not None:
                rd.problem(f"{where}.position", "missing coordinates; expected position = [x, y], position_latlon, start_berth or a task whose first waypoint is the start")
                pos = None
            else:
                pos = None
        heading = rd.number(v, "heading_deg", where)
        if heading is None and "heading_deg" not in v:
            heading_rad = float(task.route.headings[0]) if task is not None else 0.0
        else:
            heading_rad = math.radians(heading) if heading is not None else None
        u = rd.number(v, "surge_mps", where, default=0.0)
        vv = rd.number(v, "sway_mps", where, default=0.0)
        r = rd.number(v, "yaw_rate_degps", where, default=0.0)
        if vid is None or pos is None or heading_rad is None or None in (u, vv, r):
            continue
        x0 = np.array([pos[0], pos[1], heading_rad, u, vv, math.radians(r)], dtype=float)
        x0.setflags(write=False)
        vessels.append(VesselSpec(vid, x0, sb))
        if "position" in v or "position_latlon" in v:
            starts.append((_join(where, "position" if "position" in v else "position_latlon"), x0[:2]))
    return vessels, starts


def _read_obstacles(rd: _Reader, f: _File, frame: _Frame):
    """[[obstacles]]: rectangles the vessel's centre must avoid (ch. 4.5); with the file index of each."""
    obstacles: list[RectObstacle] = []
    index: list[int] = []
    for i, o in enumerate(rd.array_of_tables(f.data, "obstacles")):
        where = f"obstacles[{i}]"
        rd.check_keys(o, where, KEYS["obstacles"])
        oname = rd.string(o, "name", where, default=f"obstacle {i + 1}")
        c = frame.point_or_latlon(o, "center", "center_latlon", where)
        if c is _MISSING:
            rd.problem(f"{where}.center", "missing coordinates; expected center = [x, y] or center_latlon = [lat, lon]")
            c = None
        L = rd.number(o, "length_m", where, required=True, positive=True)
        W = rd.number(o, "width_m", where, required=True, positive=True)
        h = rd.number(o, "heading_deg", where, default=0.0)
        if c is None or L is None or W is None or h is None:
            continue
        obstacles.append(RectObstacle(c, L, W, math.radians(h), oname or ""))
        index.append(i)
    return obstacles, index


def _read_requests(rd: _Reader, f: _File, berths: _Berths):
    """[[requests]] of ch. 7 (Table 7.1); returns them, the vessel capacity and whether a written
    capacity is unreadable (reported where it is written, not again as missing)."""
    vt_raw, sched_t = f.raw_table("vessel_type"), f.raw_table("scheduling")
    cap = _finite_or_none(vt_raw.get("capacity_teu"))
    cap_s = _finite_or_none(sched_t.get("capacity_teu"))
    capacity = float(cap_s) if cap_s is not None else cap
    requests: list[Request] = []
    rids: set[str] = set()
    for i, q in enumerate(rd.array_of_tables(f.data, "requests")):
        where = f"requests[{i}]"
        rid = rd.ident(q, "id", where, required=True)
        if rid is not None:
            if rid in rids:
                rd.problem(f"{where}.id", f"duplicate request id '{rid}'; expected unique ids")
            rids.add(rid)
            where = f"requests[{i}] (id '{rid}')"
        rd.check_keys(q, where, KEYS["requests"])
        a = berths.ref(rd, q, "origin", where, required=True)
        b = berths.ref(rd, q, "destination", where, required=True)
        if a is not None and a == b:
            rd.problem(f"{where}.destination", f"destination equals origin '{a}'; expected two different berths")
            b = None
        vol = rd.number(q, "volume_teu", where, required=True)
        if vol is not None:
            if vol <= 0:
                rd.problem(f"{where}.volume_teu", f"volume {_fmt(vol)} TEU; expected a positive number of TEU")
                vol = None
            elif capacity is not None and capacity > 0 and vol > capacity:
                rd.problem(f"{where}.volume_teu", f"volume {_fmt(vol)} TEU exceeds the vessel capacity of {_fmt(capacity)} TEU; expected volume_teu <= capacity_teu (requests are not split, ch. 7.2)")
                vol = None
        rel = rd.number(q, "release_s", where, required=True, minimum=0.0)
        due = rd.number(q, "due_s", where, required=True)
        if rel is not None and due is not None and due <= rel:
            rd.problem(f"{where}.due_s", f"due time {_fmt(due)} s is not after the release time {_fmt(rel)} s; expected due_s > release_s")
            due = None
        ann = rd.number(q, "announced_s", where, default=0.0, minimum=0.0)
        if ann is not None and due is not None and ann >= due:
            rd.problem(f"{where}.announced_s", f"announced at {_fmt(ann)} s, not before the due time {_fmt(due)} s; "
                       "expected announced_s < due_s")
            ann = None
        if None in (rid, a, b, vol, rel, due, ann):
            continue
        requests.append(Request(rid, a, b, vol, rel, due, ann))  # type: ignore[arg-type]
    if requests and "capacity_teu" not in vt_raw and not (capacity and capacity > 0) and not f.given("scheduling"):
        rd.problem("vessel_type.capacity_teu", "requests need a vessel capacity; expected capacity_teu > 0")
    cap_broken = (
        not f.given("vessel_type")  # missing or not a table: reported as such
        or "capacity_teu" in vt_raw and (cap is None or cap < 0)
        or "capacity_teu" in sched_t and cap_s is None
    )
    return requests, capacity, cap_broken


def _read_replay(rd: _Reader, f: _File) -> tuple[Path | None, str]:
    """[replay]: the force table (relative to the scenario file, must exist) and its scale."""
    replay = None
    replay_scale = field_default(Scenario, "replay_scale")
    if not f.given("replay"):
        return replay, replay_scale
    rp = f.section("replay")
    csv = rd.string(rp, "csv", "replay", required=True)
    rs = rd.string(rp, "scale", "replay", default=replay_scale)
    if rs is not None and rs not in REPLAY_SCALES:
        rd.problem("replay.scale", f"expected one of {', '.join(repr(m) for m in REPLAY_SCALES)}, got {_describe(rs)}")
    elif rs is not None:
        replay_scale = rs
    if csv is not None:
        p = Path(csv)
        replay = p if p.is_absolute() else (f.path.parent / p)
        if not replay.is_file():
            rd.problem("replay.csv", f"file '{replay}' not found; expected a CSV with columns t_s, tau_u_N, tau_v_N, tau_r_Nm (paths are relative to the scenario file)")
    return replay, replay_scale


# ---------------------------------------------------------------------- traffic (docs/traffic.md)
TRAFFIC_KEYS = ("id", "kind", "length_m", "beam_m", "position", "position_latlon", "course_deg", "speed_mps",
                "waypoints", "waypoints_latlon", "csv", "departure_s")
#: what each kind needs besides id (the message names them)
_TRAFFIC_NEEDS = {"constant": "position (or position_latlon), course_deg, speed_mps",
                  "route": "waypoints (or waypoints_latlon), speed_mps", "track": "csv"}


def _read_traffic(rd: _Reader, f: _File, frame: _Frame, vessel_type) -> TrafficSetup:
    """[[traffic]] entries and the [colregs] table (:mod:`waterborne.scenario.traffic`)."""
    colregs = ColregsSettings()
    if f.given("colregs"):
        ct = f.section("colregs")
        rd.check_keys(ct, "colregs", COLREGS_KEYS)
        vals: dict[str, Any] = {}
        for k in COLREGS_KEYS:
            if k not in ct:
                continue
            if k == "enabled":
                v = rd.boolean(ct, k, "colregs")
            elif k == "max_traffic_slots":
                v = rd.integer(ct, k, "colregs", minimum=1, maximum=16)
            else:
                v = rd.number(ct, k, "colregs", minimum=0.0)
            if v is not None:
                vals[k] = v
        try:
            colregs = replace(colregs, **vals)
        except ValueError as exc:
            rd.problem("colregs", f"{exc}; expected consistent settings")
    vessels: list[TrafficVessel] = []
    ids: set[str] = set()
    raw_vessels = f.data.get("vessels")
    agv_ids = {str(v.get("id")) for v in raw_vessels if isinstance(v, dict)} if isinstance(raw_vessels, list) else set()
    for i, tt in enumerate(rd.array_of_tables(f.data, "traffic")):
        where = f"traffic[{i}]"
        rd.check_keys(tt, where, TRAFFIC_KEYS)
        tid = rd.ident(tt, "id", where, required=True)
        if tid is not None:
            if tid in ids or tid in agv_ids:
                rd.problem(f"{where}.id", f"duplicate id '{tid}'; expected an id no vessel or other traffic entry has")
                tid = None
            else:
                ids.add(tid)
                where = f"traffic[{i}] (id '{tid}')"
        kind = rd.choice(tt, "kind", where, TRAFFIC_KINDS)
        if "kind" not in tt:
            rd.problem(f"{where}.kind", f"missing; expected one of {', '.join(repr(k) for k in TRAFFIC_KINDS)}")
        default_len = vessel_type.length_m if vessel_type is not None else 80.0
        length = rd.number(tt, "length_m", where, default=default_len, positive=True)
        beam = rd.number(tt, "beam_m", where, default=(length or default_len) / 5.0, positive=True)
        dep = rd.number(tt, "departure_s", where, default=0.0, minimum=0.0)
        if kind is None:
            continue
        present = [k for k in ("position", "position_latlon", "course_deg", "waypoints", "waypoints_latlon", "csv")
                   if k in tt]
        allowed = {"constant": ("position", "position_latlon", "course_deg"), "route": ("waypoints", "waypoints_latlon"),
                   "track": ("csv",)}[kind]
        for k in present:
            if k not in allowed:
                rd.problem(f"{where}.{k}", f"not used by kind '{kind}'; expected {_TRAFFIC_NEEDS[kind]}")
        kw: dict[str, Any] = {}
        if kind in ("constant", "route"):
            speed = rd.number(tt, "speed_mps", where, required=True, minimum=0.0)
            kw["speed_mps"] = speed
        if kind == "constant":
            p = frame.point_or_latlon(tt, "position", "position_latlon", where)
            if p is _MISSING:
                rd.problem(f"{where}.position", "missing coordinates; expected position = [x, y] or position_latlon = [lat, lon]")
                p = None
            crs = rd.number(tt, "course_deg", where, required=True)
            kw["start"] = p
            kw["course_rad"] = None if crs is None else float(nautical_to_math(crs))
        elif kind == "route":
            wp = None
            if "waypoints" in tt and "waypoints_latlon" in tt:
                rd.problem(f"{where}.waypoints", "give either waypoints or waypoints_latlon, not both")
            elif "waypoints" in tt:
                wp = rd.points(tt["waypoints"], f"{where}.waypoints")
            elif "waypoints_latlon" in tt:
                pts = rd.points(tt["waypoints_latlon"], f"{where}.waypoints_latlon")
                if pts is not None:
                    loc = [frame.to_local(rd.check_latlon(a, b, f"{where}.waypoints_latlon[{j}]"), f"{where}.waypoints_latlon")
                           for j, (a, b) in enumerate(pts)]
                    wp = None if any(x is None for x in loc) else np.array(loc)
            else:
                rd.problem(f"{where}.waypoints", "missing; expected waypoints = [[x, y], ...] (at least two) or waypoints_latlon")
            kw["route"] = _route(rd, wp, f"{where}.waypoints", None) if wp is not None else None
        else:
            csv = rd.string(tt, "csv", where, required=True)
            kw["track"] = _read_track_csv(rd, f, frame, csv, f"{where}.csv") if csv is not None else None
        need = {"constant": ("start", "course_rad", "speed_mps"), "route": ("route", "speed_mps"), "track": ("track",)}[kind]
        if tid is None or length is None or beam is None or dep is None or any(kw.get(k) is None for k in need):
            continue
        vessels.append(TrafficVessel(id=tid, kind=kind, length_m=length, beam_m=beam, departure_s=dep, **kw))
    if f.given("traffic_situation"):
        vessels += _read_traffic_situation(rd, f, frame, ids | agv_ids)
    return TrafficSetup(tuple(vessels), colregs)


def _read_traffic_situation(rd: _Reader, f: _File, frame: _Frame, taken: set[str]) -> list[TrafficVessel]:
    """[traffic_situation] json = FILE: the target ships of a trafficgen / maritime-schema situation as
    ``constant`` traffic (initial position, course and speed over ground); its own-ship is not used."""
    ts = f.section("traffic_situation")
    rd.check_keys(ts, "traffic_situation", ("json",))
    name = rd.string(ts, "json", "traffic_situation", required=True)
    if name is None:
        return []
    p = Path(name)
    path = p if p.is_absolute() else (f.path.parent / p)
    kp = "traffic_situation.json"
    if not path.is_file():
        rd.problem(kp, f"file '{path}' not found; expected a traffic situation JSON (trafficgen, maritime-schema 0.2.0)")
        return []
    if frame.origin is None:
        rd.problem(kp, "a traffic situation is in lat/lon; expected [origin] lat_deg/lon_deg")
        return []
    from waterborne.errors import WaterborneError

    from .trafficgen_io import KNOT, read_situation, ship_initial

    try:
        sit = read_situation(path)
        out = []
        for n, ship in enumerate(sit.target_ships or [], start=1):
            la, lo, sog_kn, cog = ship_initial(ship)
            dims = ship.static.dimensions if ship.static is not None else None
            length = float(dims.length) if dims is not None and dims.length else 80.0
            beam = float(dims.width) if dims is not None and dims.width else length / 5.0
            tid = f"TS{n}"
            if tid in taken:
                rd.problem(kp, f"target ship {n} would take id '{tid}', which the file already uses; expected ids other than TS<n>")
                continue
            pos = frame.to_local((la, lo), kp)
            out.append(TrafficVessel(id=tid, kind="constant", length_m=length, beam_m=beam, speed_mps=sog_kn * KNOT,
                                     start=pos, course_rad=float(nautical_to_math(cog)), source=str(path)))
        return out
    except WaterborneError as exc:
        rd.problem(kp, str(exc))
        return []


def _read_track_csv(rd: _Reader, f: _File, frame: _Frame, csv_name: str, kp: str) -> TrafficTrack | None:
    """A recorded track: columns t_s, x_m/y_m or lat_deg/lon_deg, sog_mps or sog_kn, cog_deg (AIS-like)."""
    import csv as _csv

    p = Path(csv_name)
    path = p if p.is_absolute() else (f.path.parent / p)
    expected = ("expected a CSV with columns t_s, x_m and y_m (or lat_deg and lon_deg), sog_mps (or sog_kn), "
                "cog_deg (paths are relative to the scenario file)")
    if not path.is_file():
        rd.problem(kp, f"file '{path}' not found; {expected}")
        return None
    try:
        with open(path, newline="", encoding="utf-8") as fh:
            rows = list(_csv.DictReader(fh))
    except (OSError, UnicodeDecodeError, _csv.Error) as exc:
        rd.problem(kp, f"file '{path}' cannot be read ({exc}); {expected}")
        return None
    cols = set(rows[0]) if rows else set()
    xy_cols = ("x_m", "y_m") if {"x_m", "y_m"} <= cols else ("lat_deg", "lon_deg") if {"lat_deg", "lon_deg"} <= cols else None
    sog_col = "sog_mps" if "sog_mps" in cols else "sog_kn" if "sog_kn" in cols else None
    missing = [c for c, ok in (("t_s", "t_s" in cols), ("x_m/y_m or lat_deg/lon_deg", xy_cols is not None),
                               ("sog_mps or sog_kn", sog_col is not None), ("cog_deg", "cog_deg" in cols)) if not ok]
    if len(rows) < 2 or missing:
        what = f"missing column(s) {', '.join(missing)}" if missing else f"{len(rows)} record(s)"
        rd.problem(kp, f"file '{path}': {what}; {expected}, at least two records")
        return None
    names = ["t_s", *xy_cols, sog_col, "cog_deg"]
    data = np.zeros((len(rows), 5))
    for r, row in enumerate(rows):
        for c, name in enumerate(names):
            try:
                data[r, c] = float(row[name])
            except (TypeError, ValueError):
                rd.problem(kp, f"file '{path}' line {r + 2} column {name}: {row[name]!r}; expected a number")
                return None
    if not np.all(np.isfinite(data)):
        rd.problem(kp, f"file '{path}': non-finite numbers; expected finite numbers")
        return None
    t = data[:, 0]
    if np.any(np.diff(t) <= 0):
        j = int(np.flatnonzero(np.diff(t) <= 0)[0])
        rd.problem(kp, f"file '{path}' line {j + 3}: t_s {t[j + 1]} is not after {t[j]}; expected increasing times")
        return None
    if xy_cols[0] == "lat_deg":
        loc = []
        for r in range(len(rows)):
            ll = rd.check_latlon(data[r, 1], data[r, 2], f"{kp} (line {r + 2})")
            q = frame.to_local(ll, kp) if ll is not None else None
            if q is None:
                return None
            loc.append(q)
        xy = np.array(loc)
    else:
        xy = data[:, 1:3]
    sog = data[:, 3] * (0.514444 if sog_col == "sog_kn" else 1.0)
    if np.any(sog < 0):
        rd.problem(kp, f"file '{path}': negative speed over ground; expected {sog_col} >= 0")
        return None
    return TrafficTrack(t, xy, sog, nautical_to_math(data[:, 4]))


# ---------------------------------------------------------------------- settings tables
#: How each key of a settings table is read: key -> reader(rd, table, key, where), which returns
#: the value, ``_MISSING`` when the key is absent (the dataclass default then holds) or None
#: after reporting a problem. The keys are those of ``TABLE_KEYS`` (tests check both agree).
def _num(**kw):
    return lambda rd, t, k, w: rd.number(t, k, w, default=_MISSING, **kw)


def _int(**kw):
    return lambda rd, t, k, w: rd.integer(t, k, w, default=_MISSING, **kw)


def _bool():
    return lambda rd, t, k, w: rd.boolean(t, k, w, default=_MISSING)


def _pick(options: tuple[str, ...]):
    return lambda rd, t, k, w: rd.choice(t, k, w, options, default=_MISSING)


def _diag(n: int | None, scalar: bool = False, minimum: float | None = 0.0):
    return lambda rd, t, k, w: rd.numbers(t, k, w, n, default=_MISSING, scalar=scalar, minimum=minimum)


_NONNEG, _POS = _num(minimum=0.0), _num(positive=True)
TABLE_READERS: dict[str, dict[str, Any]] = {
    "fleet": {"safety_distance_m": _POS, "comm_margin_m": _NONNEG, "arrival_tolerance_m": _POS, "arrival_margin_s": _NONNEG},
    "controller.ppf_ata": {
        "horizon": _int(minimum=2), "w1": _NONNEG, "w2": _diag(2, scalar=True), "w3": _NONNEG,
        "w4": _diag(3, scalar=True), "w5": _diag(3, scalar=True), "w6": _diag(3, scalar=True), "w7": _NONNEG,
        "w_overshoot": _POS, "corner_margin": _bool(), "arrival_tolerance_m": _POS, "arrival_speed_mps": _POS,
        "osqp_eps": _POS, "max_nodes": _int(minimum=1), "trust_radius_m": _POS, "overshoot_window_m": _NONNEG,
    },
    "berth_zones": {
        "enabled": _bool(), "radius_m": _POS, "holding_distance_m": _POS, "holding_points": _int(minimum=1),
        "lane_clearance_m": _NONNEG, "lane_width_m": _POS, "exit_at_leaving_speed": _bool(),
    },
    "controller.fleet_mpc": {
        "horizon": _int(minimum=2), "max_iterations": _int(minimum=1), "eps_abs": _POS, "eps_abs_m": _POS,
        "eps_rel": _NONNEG, "rho0": _POS, "adaptive_rho": _bool(), "parallel": _bool(),
        "recovery": _pick(ADMM_RECOVERIES), "safety_margin_m": _NONNEG, "fast_relax_m": _NONNEG,
        "fast_slack_weight": _NONNEG, "projection": _pick(ADMM_PROJECTIONS), "pass_bias_rad": _num(),
        "local": _pick(LOCAL_PROBLEMS),
    },
    "controller.fleet_local": {
        **{k: _NONNEG for k in ("along", "cross", "heading", "surge", "energy", "input_rate", "input")},
        "length_scale_m": _POS, "heading_scale_rad": _POS,
    },
    "controller.rdmpc": {
        "horizon": _int(minimum=2), "Q_p": _NONNEG, "lqr_Q": _diag(NX), "lqr_Qf": _diag(NX), "lqr_R": _diag(NU),
        "z_step": _POS, "z_max": _POS, "big_m": _POS, "eps_abs": _POS, "eps_rel": _NONNEG,
        "feedback": _pick(RDMPC_FEEDBACKS), "solver": _pick(RDMPC_SOLVERS), "j_frac": _int(minimum=1),
        "j_max": _int(minimum=1), "rho0": _POS, "order": _pick(RDMPC_ORDERS), "branch_on": _pick(RDMPC_BRANCH_ON),
        "w1": _diag(None, minimum=None), "w2": _diag(None, minimum=None), "w3": _num(),
    },
}  # fmt: skip


def _read_table(rd: _Reader, tbl: dict, where: str, table: str) -> dict[str, Any] | None:
    """The keys ``tbl`` gives, read by ``TABLE_READERS[table]`` (unknown keys reported); None after a problem."""
    rd.check_keys(tbl, where, tuple(TABLE_KEYS[table]))
    readers = TABLE_READERS[table]
    values: dict[str, Any] = {}
    ok = True
    for key in tbl:
        if key in readers:
            v = readers[key](rd, tbl, key, where)
            if v is None:
                ok = False
            elif v is not _MISSING:
                values[key] = v
    return values if ok else None


def _settings(rd: _Reader, where: str, table: str, values: dict[str, Any], base=None):
    """The settings object of ``table`` with the fields the file ``values`` set (``TABLE_KEYS``),
    every other field at its default; None when the dataclass refuses the combination (reported)."""
    base = TABLE_CLASSES[table]() if base is None else base
    top: dict[str, Any] = {}
    nested: dict[str, dict[str, Any]] = {}
    for key, v in values.items():
        path = TABLE_KEYS[table][key].field
        if path is None:
            continue  # read by the table's own reader
        head, _, rest = path.partition(".")
        if rest:
            nested.setdefault(head, {})[rest] = v
        else:
            top[head] = v
    try:
        for head, sub in nested.items():
            top[head] = replace(getattr(base, head), **sub)
        return replace(base, **top)
    except ValueError as exc:
        rd.problem(where, f"{exc}; expected consistent settings")
        return None


def _read_fleet(rd: _Reader, f: _File) -> FleetSettings:
    """[fleet]: D_s, alpha, d_tol of ch. 3.1.2 and the ITT punctuality margin."""
    values = _read_table(rd, f.raw_table("fleet"), "fleet", "fleet")
    fleet = _settings(rd, "fleet", "fleet", values) if values is not None else None
    return fleet or FleetSettings()  # on a problem the file is refused anyway


def _read_berth_zones(rd: _Reader, f: _File) -> BerthZoneSettings:
    """[berth_zones]: the berth approach protocol (zones, holding points, lane clearance and width)."""
    values = _read_table(rd, f.raw_table("berth_zones"), "berth_zones", "berth_zones")
    zones = _settings(rd, "berth_zones", "berth_zones", values) if values is not None else None
    return zones or BerthZoneSettings()


def _read_controller(rd: _Reader, f: _File, scale: FroudeScale) -> ControllerSettings:
    """Every [controller.NAME] table into its settings (waterborne.scenario.settings)."""
    ct = f.data.get("controller", {})
    if not isinstance(ct, dict):
        return ControllerSettings()  # reported as "expected a table [controller]"
    out: dict[str, Any] = {}
    for name, tbl in ct.items():
        where = f"controller.{name}"
        if name not in CONTROLLER_TABLES:
            near = difflib.get_close_matches(name, list(CONTROLLER_TABLES), n=1, cutoff=0.6)
            hint = f"; did you mean '{near[0]}'?" if near else f"; expected one of {', '.join(CONTROLLER_TABLES)}"
            rd.problem(where, f"unknown controller table [controller.{name}]{hint}")
            continue
        if not isinstance(tbl, dict):
            rd.problem(where, f"expected a table [controller.{name}], got {_describe(tbl)}")
            continue
        table = CONTROLLER_TABLES[name]
        values = _read_table(rd, tbl, where, table)
        if values is None:
            continue
        base = None
        if table == "controller.ppf_ata" and "w2" in values:
            base = _ppf_ata_w2(rd, values["w2"], where)
            if base is None:
                continue
        if table == "controller.fleet_mpc" and "eps_abs" in values and "eps_abs_m" not in values:
            # the thesis prints eps_abs in model-scale metres (ch. 5.5): converted by [scale]
            values["eps_abs_m"] = float(scale.to_full(values["eps_abs"], "length"))
            if not math.isfinite(values["eps_abs_m"]):
                rd.problem(f"{where}.eps_abs", f"{_fmt(values['eps_abs'])} m at model scale overflows at full scale; expected a smaller number")
                continue
        settings = _settings(rd, where, table, values, base)
        if settings is not None:
            out[name] = settings
    return ControllerSettings(**out)


def _ppf_ata_w2(rd: _Reader, w2: tuple[float, float], where: str) -> PPFATASettings | None:
    """w2 = diag(0, w2_v) of (4.31): the position weight must be 0; the speed weight sets upper.w2_v."""
    if w2[0] != 0.0:
        rd.problem(f"{where}.w2", f"the position weight (first entry) must be 0 as in (4.31), got {_fmt(w2[0])}; expected [0, w2_v]")
        return None
    base = PPFATASettings()
    return replace(base, upper=replace(base.upper, w2_v=w2[1]))


def _finite_or_none(v: Any) -> float | None:
    """A raw TOML value as a finite float, or None (not a number, NaN, infinite, too large)."""
    if isinstance(v, bool) or not isinstance(v, (int, float)):
        return None
    try:
        f = float(v)
    except OverflowError:
        return None
    return f if math.isfinite(f) else None


def _check_obstacles(rd: _Reader, obstacles, obstacle_index, points) -> None:
    """Berths, junctions, lane and task waypoints and start positions must lie outside every obstacle.

    An obstacle is the area the vessel's centre must avoid, hull included (ch. 4.5), so a
    point strictly inside one can never be reached (start inside: no feasible first step).
    """
    if not obstacles:
        return
    for what, kp, p in points:
        for j, ob in zip(obstacle_index, obstacles):
            if ob.contains(p):
                c = ob.center
                rd.problem(kp, (
                    f"{what} ({p[0]:.1f}, {p[1]:.1f}) m lies inside obstacle '{ob.name}' (obstacles[{j}], "
                    f"{ob.length_m:g} m x {ob.width_m:g} m about ({c[0]:.1f}, {c[1]:.1f})); expected a point "
                    f"outside every obstacle (the obstacle area already includes the hull, ch. 4.5)"
                ))
                break


def _check_arrivals(rd: _Reader, vessel_type: VesselType | None, tasks, task_keys) -> None:
    """Warn where a task's preferred arrival is earlier than the surge limit allows.

    The earliest arrival is departure + route length / nu_max[0]: the vessel cannot sail
    its route faster than its surge limit (the current and sway are neglected, as in the
    thesis's arrival-time selection, ch. 4.4). Such a task is infeasible in time
    (ch4_exp2 is, on purpose): the run goes on, the vessel arrives late.
    """
    if vessel_type is None or not tasks:
        return
    u_max = float(vessel_type.limits.nu_max[0])
    for (where, _), t in zip(task_keys, tasks):
        if t.preferred_arrival_s is None:
            continue
        earliest = t.departure_s + t.route.length / u_max
        if t.preferred_arrival_s < earliest - 1e-6:
            late = earliest - t.preferred_arrival_s
            tol = "" if t.delay_tolerance_s is None else f", delay tolerance {_fmt(t.delay_tolerance_s)} s"
            rd.warning(f"{where}.preferred_arrival_s", (
                f"preferred arrival {_fmt(t.preferred_arrival_s)} s is earlier than the speed limit allows: "
                f"the route is {t.route.length:.1f} m, at nu_max[0] = {u_max:.4g} m/s from departure "
                f"{_fmt(t.departure_s)} s it takes until {earliest:.1f} s at the earliest; the vessel will "
                f"be at least {late:.1f} s late{tol}"
            ))


#: The request-window check computes shortest paths over at most this many berths.
_MAX_BERTHS_FOR_WINDOW_CHECK = 300


def _check_request_windows(rd: _Reader, scheduling, requests, vessels, berths, lanes) -> None:
    """Warn where a request cannot be delivered by its due time even at the fastest speed level.

    Earliest delivery end = max(release, nearest vessel start / u_fast) + s + sp(o, d) / u_fast + s
    (7.9)-(7.10): sailing the shortest path over the lanes (straight lines between berths
    without a lane) at the fastest level u_fast, vessels leaving their start berths at 0 s.
    A lower bound (lane time losses neglected); beyond due + max_delay_s no schedule exists
    and the scheduler refuses the instance.
    """
    if scheduling is None or not requests:
        return
    starts = sorted({v.start_berth for v in vessels if v.start_berth in berths})
    ids = sorted({b for q in requests for b in (q.origin, q.destination)} | set(starts))
    if not starts or len(ids) > _MAX_BERTHS_FOR_WINDOW_CHECK or any(b not in berths for b in ids):
        return
    k = {b: i for i, b in enumerate(ids)}
    d = np.zeros((len(ids), len(ids)))
    for a in ids:
        for b in ids:
            if a == b:
                continue
            if (a, b) in lanes:
                d[k[a], k[b]] = lanes[(a, b)].length
            elif (b, a) in lanes:
                d[k[a], k[b]] = lanes[(b, a)].length
            else:
                d[k[a], k[b]] = float(np.hypot(*(berths[a].position - berths[b].position)))
    for m in range(len(ids)):  # Floyd-Warshall
        d = np.minimum(d, d[:, [m]] + d[[m], :])
    u = float(max(scheduling.speed_levels_mps))
    s = float(scheduling.service_time_s)
    for i, q in enumerate(requests):
        o, e = k[q.origin], k[q.destination]
        reach = min(d[k[b], o] for b in starts)
        pickup = max(q.release_s, reach / u)
        end = pickup + s + d[o, e] / u + s
        if end > q.due_s + 1e-6:
            beyond = end > q.due_s + scheduling.max_delay_s + 1e-6
            tail = (
                f"; that is beyond due + max_delay_s = {_fmt(q.due_s + scheduling.max_delay_s)} s, so no "
                f"schedule can serve it (the scheduler refuses it)"
                if beyond
                else f"; the request will be at least {end - q.due_s:.1f} s late"
            )
            rd.warning(f"requests[{i}] (id '{q.id}').due_s", (
                f"due time {_fmt(q.due_s)} s is earlier than the delivery can end, {end:.1f} s at the earliest: "
                f"pickup at berth '{q.origin}' from {pickup:.1f} s (release {_fmt(q.release_s)} s, nearest "
                f"vessel start {reach:.0f} m away), {_fmt(s)} s service, {d[o, e]:.0f} m to berth "
                f"'{q.destination}' at the fastest speed level {u:.4g} m/s, {_fmt(s)} s service{tail}"
            ))


def _check_sizes(rd: _Reader, scheduling, requests, vessels) -> None:
    """Sizes beyond what the chosen method handles (waterborne.scenario.sizes, measured).

    The MILP (solver = "milp", the default) is refused beyond MILP_MAX_NONZEROS estimated
    nonzeros, or when its estimated build time exceeds half of time_limit_s; the heuristic
    and the fleet MPC only warn beyond the sizes measured.
    """
    K = len(vessels)
    if K > FLEET_MPC_MEASURED_VESSELS:
        rd.warning("vessels", (
            f"{K} vessels; the fleet MPC controllers (central, dppf-ata-admm, dppf-ata-fast, the leg "
            f"follower of waterborne run) are measured up to {FLEET_MPC_MEASURED_VESSELS} vessels "
            f"(bench/bench_scale.py: at 32 one step takes ~1.7 s median); with more a run may be far "
            f"slower than real time (los and replay have no such limit)"
        ))
    if scheduling is None or not requests:
        return
    n = len(requests)
    if scheduling.solver == "heuristic":
        if n > HEURISTIC_MEASURED_REQUESTS or K > HEURISTIC_MEASURED_VESSELS:
            rd.warning("scheduling.solver", (
                f"{K} vessels x {n} requests; the heuristic is measured up to {HEURISTIC_MEASURED_REQUESTS} "
                f"requests (30 vessels) and {HEURISTIC_MEASURED_VESSELS:,} vessels (7 requests): its time "
                f"limit holds, but it may find a poor schedule or none"
            ))
        return
    ids: dict[str, int] = {}
    sb = [ids.setdefault(v.start_berth, len(ids)) for v in vessels if v.start_berth is not None]
    rb = [ids.setdefault(b, len(ids)) for b in [q.origin for q in requests] + [q.destination for q in requests]]
    est = milp_size(K, n, len(scheduling.speed_levels_mps), sb, rb)
    nnz = est["nonzeros"]
    what = (
        f"the scheduling MILP (solver = 'milp', the default) for {K} vessels x {n} requests would have "
        f"about {nnz:,} nonzeros ({est['rows']:,} rows)"
    )
    fix = (
        "; expected solver = \"heuristic\" (measured up to 10,003 vessels x 7 requests and 30 x 300), "
        "fewer vessels or fewer requests (docs/scenario_format.md, supported sizes)"
    )
    if nnz > MILP_MAX_NONZEROS:
        rd.problem("scheduling.solver", (
            f"{what}, more than the {MILP_MAX_NONZEROS:,} it is supported for (e.g. the Table 7.1 "
            f"requests with up to 230 vessels at one start berth, or 6 vessels x 24 requests){fix}"
        ))
    elif scheduling.time_limit_s is not None and nnz * MILP_BUILD_S_PER_NONZERO > 0.5 * scheduling.time_limit_s:
        rd.problem("scheduling.time_limit_s", (
            f"{what}: building it takes about {nnz * MILP_BUILD_S_PER_NONZERO:.1f} s, more than half of "
            f"time_limit_s = {_fmt(scheduling.time_limit_s)} s; expected a longer time limit{fix}"
        ))


def _route(rd: _Reader, wp: np.ndarray | None, kp: str, names) -> Route | None:
    if wp is None:
        return None
    if len(wp) < 2:
        rd.problem(kp, f"route has {len(wp)} point(s); expected at least two waypoints")
        return None
    d = np.hypot(*np.diff(wp, axis=0).T)
    if np.any(d <= 0):
        j = int(np.flatnonzero(d <= 0)[0])
        rd.problem(kp, f"points {j} and {j + 1} coincide; expected consecutive waypoints to differ")
        return None
    return Route(wp, names)


def _berth_position(rd: _Reader, b: dict, where: str, origin, origin_given: bool):
    """(position, lat, lon) of a berth or junction table: position = [x, y] or lat_deg + lon_deg."""
    has_l = "position" in b
    has_g = "lat_deg" in b or "lon_deg" in b
    if has_l and has_g:
        rd.problem(f"{where}.position", "give either position (local metres) or lat_deg/lon_deg, not both")
        return None, None, None
    if has_l:
        p = rd.vector(b, "position", where, 2)
        if p is None:
            return None, None, None
        lat = lon = None
        if origin is not None:
            la, lo = local_to_geodetic(p[0], p[1], origin[0], origin[1])
            lat, lon = float(la), float(lo)
        return p, lat, lon
    if has_g:
        lat = rd.number(b, "lat_deg", where, required=True, minimum=-90.0, maximum=90.0)
        lon = rd.number(b, "lon_deg", where, required=True, minimum=-180.0, maximum=180.0)
        if lat is None or lon is None:
            return None, None, None
        if origin is None:
            if not origin_given:
                rd.problem(f"{where}.lat_deg", "lat/lon given but the file has no [origin]; expected [origin] lat_deg/lon_deg")
            return None, None, None
        e, n = geodetic_to_local(lat, lon, origin[0], origin[1])
        return np.array([float(e), float(n)]), lat, lon
    rd.problem(f"{where}.position", "missing coordinates; expected position = [x, y] or lat_deg and lon_deg")
    return None, None, None


def _vessel_type(rd: _Reader, vt: dict, present: bool, scale: FroudeScale) -> VesselType | None:
    where = "vessel_type"
    if not present:
        rd.problem(where, "missing section; expected [vessel_type] with limits")
        return None
    pname = rd.string(vt, "params", where, default="cybership2")
    base = None
    if pname is not None:
        if pname not in PARAM_SETS:
            near = difflib.get_close_matches(pname, list(PARAM_SETS), n=1, cutoff=0.5)
            hint = f" (did you mean '{near[0]}'?)" if near else ""
            rd.problem(f"{where}.params", f"unknown parameter set '{pname}'{hint}; expected one of {', '.join(PARAM_SETS)}")
        else:
            try:
                base = PARAM_SETS[pname].to_full_scale(scale)
            except (ValueError, OverflowError, ZeroDivisionError) as exc:
                rd.problem("scale", f"the parameter set '{pname}' cannot be scaled ({exc}); expected a physical lambda and density_ratio")
    ov = rd.table(vt, "overrides", where)
    if ov and base is not None:
        names = tuple(f.name for f in fields(VesselParams))
        rd.check_keys(ov, f"{where}.overrides", names)
        changes = {}
        for k in ov:
            if k in names:
                v = rd.number(ov, k, f"{where}.overrides")
                if v is not None:
                    changes[k] = v
        try:
            base = replace(base, **changes)
        except ValueError as exc:
            rd.problem(f"{where}.overrides", f"{exc}; expected a physical parameter set")
            base = None
    length = rd.number(vt, "length_m", where, positive=True)
    if base is not None and length is not None:
        base = replace(base, length=length)
    cap = rd.number(vt, "capacity_teu", where, default=0.0, minimum=0.0)
    mc = rd.number(vt, "container_mass_kg", where, default=0.0, minimum=0.0)

    limits = None
    has_full, has_model = "limits" in vt, "limits_model" in vt
    if has_full and has_model:
        rd.problem(f"{where}.limits", "give either limits (full scale) or limits_model (model scale), not both")
    elif not has_full and not has_model:
        rd.problem(f"{where}.limits", "missing; expected [vessel_type.limits] with nu_min, nu_max, tau_min, tau_max (full scale SI)")
    else:
        key = "limits" if has_full else "limits_model"
        lt = rd.table(vt, key, where)
        if lt is not None:
            kp = f"{where}.{key}"
            rd.check_keys(lt, kp, KEYS["limits"])
            vecs = {k: rd.vector(lt, k, kp, 3, required=True) for k in KEYS["limits"]}
            if all(v is not None for v in vecs.values()):
                if has_model:
                    nu_f = np.array([scale.factor("speed"), scale.factor("speed"), scale.factor("yaw_rate")])
                    tau_f = np.array([scale.factor("force"), scale.factor("force"), scale.factor("moment")])
                    with np.errstate(over="ignore"):  # an overflow is reported just below
                        vecs = {k: v * (nu_f if k.startswith("nu") else tau_f) for k, v in vecs.items()}
                bad = False
                for k, v in vecs.items():
                    if not np.all(np.isfinite(v)):
                        rd.problem(f"{kp}.{k}", f"{[float(x) for x in v]} at full scale; expected finite numbers (the model-scale values overflow)")
                        bad = True
                for lo, hi in (("nu_min", "nu_max"), ("tau_min", "tau_max")):
                    for c in range(3):
                        if c == 0 and vecs[hi][0] <= 0:
                            continue  # reported below as a non-positive surge limit
                        if vecs[lo][c] > vecs[hi][c]:
                            rd.problem(f"{kp}.{lo}", f"component {c} ({_fmt(vecs[lo][c])}) is above {hi} ({_fmt(vecs[hi][c])}); expected {lo} <= {hi}")
                            bad = True
                if vecs["tau_max"][0] <= 0:
                    rd.problem(f"{kp}.tau_max", "surge force limit must be positive; expected tau_max[0] > 0")
                    bad = True
                if vecs["nu_max"][0] <= 0:
                    rd.problem(f"{kp}.nu_max", "surge speed limit must be positive; expected nu_max[0] > 0")
                    bad = True
                if not bad:
                    limits = Limits(vecs["nu_min"], vecs["nu_max"], vecs["tau_min"], vecs["tau_max"])
    if base is None or limits is None or cap is None or mc is None:
        return None
    return VesselType(params=base, limits=limits, length_m=float(base.length), capacity_teu=cap, container_mass_kg=mc)


def _scheduling(
    rd: _Reader, st: dict, capacity: float | None, duration: float | None, capacity_broken: bool = False
) -> SchedulingSettings | None:
    """[scheduling]; ``capacity_broken``: a capacity_teu is written but unreadable (already reported).

    A key the file leaves out takes the default of :class:`SchedulingSettings`, except
    ``max_wait_s`` and ``max_delay_s``, which default to ``meta.duration_s``.
    """
    where = "scheduling"
    umin = rd.number(st, "speed_min_mps", where, positive=True)
    umax = rd.number(st, "speed_max_mps", where, positive=True)
    levels = _speed_levels(rd, st, umin, umax)
    cap = rd.number(st, "capacity_teu", where, positive=True)
    cap = cap if cap is not None else capacity
    if (cap is None or cap <= 0) and not capacity_broken:
        rd.problem(f"{where}.capacity_teu", "no vessel capacity; expected capacity_teu > 0 here or in [vessel_type]")
    horizon = duration if duration is not None else float("inf")
    kw: dict[str, Any] = {
        "service_time_s": rd.number(st, "service_time_s", where, required=True, minimum=0.0),
        "max_wait_s": rd.number(st, "max_wait_s", where, default=horizon, minimum=0.0),
        "max_delay_s": rd.number(st, "max_delay_s", where, default=horizon, minimum=0.0),
        "berth_interval_s": rd.number(st, "berth_interval_s", where, default=_MISSING, minimum=0.0),
        "time_limit_s": rd.number(st, "time_limit_s", where, default=_MISSING, positive=True),
        "heuristic_iterations": rd.integer(st, "heuristic_iterations", where, default=_MISSING, minimum=1),
        "heuristic_evaluations": rd.integer(st, "heuristic_evaluations", where, default=_MISSING, minimum=1),
        "realtime_order_window_s": rd.number(st, "realtime_order_window_s", where, default=_MISSING, positive=True),
        "baseline_speed_mps": rd.number(st, "baseline_speed_mps", where, default=_MISSING, positive=True),
        "mip_gap": rd.number(st, "mip_gap", where, default=_MISSING, minimum=0.0),
        "travel_time_model": rd.choice(st, "travel_time_model", where, TRAVEL_TIME_MODELS, default=_MISSING),
        "solver": rd.choice(st, "solver", where, SCHEDULING_SOLVERS, default=_MISSING),
        "waiting": rd.choice(st, "waiting", where, WAITING_MODES, default=_MISSING),
    }
    for k in ("travel_time_model", "solver", "waiting"):
        if kw[k] is None:  # reported; its default stands in, so that the checks across sections still run
            kw[k] = _MISSING
    weights = field_default(SchedulingSettings, "weights")
    wt = rd.table(st, "weights", where)
    if wt is not None:
        rd.check_keys(wt, f"{where}.weights", KEYS["weights"])
        for k in wt:
            if k in weights:
                v = rd.number(wt, k, f"{where}.weights", minimum=0.0)
                if v is not None:
                    weights[k] = v
    if levels is None or cap is None or cap <= 0 or any(v is None for v in kw.values()):
        return None
    return SchedulingSettings(
        speed_levels_mps=levels,
        capacity_teu=float(cap),
        weights=weights,
        speed_min_mps=umin if umin is not None else levels[0],
        speed_max_mps=umax if umax is not None else levels[-1],
        **{k: v for k, v in kw.items() if v is not _MISSING},
    )


def _speed_levels(rd: _Reader, st: dict, umin: float | None, umax: float | None) -> tuple[float, ...] | None:
    """The n_u speed levels of (7.3.3): ``speed_levels_mps`` as written, or the mid-points of
    ``speed_levels`` equal intervals of [speed_min_mps, speed_max_mps]."""
    where = "scheduling"
    if "speed_levels_mps" in st and "speed_levels" in st:
        rd.problem(f"{where}.speed_levels", "give either speed_levels (a count n_u) or speed_levels_mps (the speeds), not both")
        return None
    if "speed_levels_mps" in st:
        sl = st["speed_levels_mps"]
        if not isinstance(sl, list) or not sl or any(isinstance(x, bool) or not isinstance(x, (int, float)) for x in sl):
            rd.problem(f"{where}.speed_levels_mps", f"expected a non-empty array of speeds in m/s, got {_describe(sl)}")
            return None
        if any(not math.isfinite(x) or x <= 0 for x in sl):
            rd.problem(f"{where}.speed_levels_mps", f"expected positive finite speeds, got {sl}")
            return None
        levels = tuple(sorted(float(x) for x in sl))
        if umin is not None and levels[0] < umin - 1e-9 or umax is not None and levels[-1] > umax + 1e-9:
            rd.problem(f"{where}.speed_levels_mps", f"speeds {list(levels)} leave [speed_min_mps, speed_max_mps]; expected them inside")
        return levels
    n_u = rd.integer(st, "speed_levels", where, minimum=1, maximum=MAX_SPEED_LEVELS)
    if n_u is None and "speed_levels" not in st:
        rd.problem(f"{where}.speed_levels", "missing; expected speed_levels = n_u (with speed_min_mps, speed_max_mps) or speed_levels_mps = [...]")
        return None
    if n_u is None:
        return None
    if "speed_min_mps" not in st or "speed_max_mps" not in st:
        rd.problem(f"{where}.speed_min_mps", "speed_levels needs speed_min_mps and speed_max_mps; expected both")
        return None
    if umin is None or umax is None:
        return None  # reported where it is written
    if umax <= umin:
        rd.problem(f"{where}.speed_max_mps", f"{_fmt(umax)} m/s is not above speed_min_mps {_fmt(umin)} m/s; expected speed_max_mps > speed_min_mps")
        return None
    # (7.3.3): n_u equal intervals of [u_min, u_max], each represented by its mid-point
    edges = np.linspace(umin, umax, n_u + 1)
    return tuple(float(x) for x in 0.5 * (edges[:-1] + edges[1:]))

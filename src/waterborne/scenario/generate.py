"""Port scenarios of any size: a port file's berths and lanes with a generated fleet and demand.

``generate_port_scenario(port_file, vessels, requests, horizon_s, seed)`` returns the TOML
text of a ch. 7 scenario beyond the thesis's Table 7.1: the port of ``port_file`` (any
scenario with ``[[berths]]`` and ``[[lanes]]``: its origin, scale, environment, vessel type
and limits, berths, junctions, lanes and obstacles copied as written, comments included),
its settings tables (``[scheduling]``, ``[fleet]``, ``[controller.*]``, ...) without their
comments, ``vessels`` vessels spread over the berths and ``requests`` requests drawn from
a :class:`DemandMix` with a ``numpy.random.Generator`` seeded by ``seed``. The initial
schedule of the file is the large-neighbourhood heuristic's (``[scheduling] solver =
"heuristic"``, a 60 s safety cap). ``waterborne make-port`` writes it to a file
(:mod:`waterborne.jobs.make_port`); docs/port_generator.md describes the draws.

The draws, request by request in this order (defaults of :class:`DemandMix`):

* origin o and destination d != o: uniform over the berths (or per-berth weights);
* volume: one of ``teu_sizes`` (1 or 2 TEU, equally likely, or weighted);
* release r uniform in [0, ``release_fraction`` * horizon] (0.75);
* due = r + 2 s + d_od / u_plan + ``margin_s`` + slack, slack uniform in ``slack_s``
  ([600, 1500] s), s the service time, d_od the lane length, u_plan = 4 m/s: a request
  alone is feasible well below the top speed level (6.68 m/s on the ch. 7 port).

Vessel k (k = 0, 1, ...) starts at berth k mod B of the file's berth order, facing its lane
to the first other berth. The same inputs give the same text, byte for byte
(``scenarios/ch7_busy_port.toml`` is ``scenarios/ch7_itt.toml`` with 6 vessels, 24
requests, horizon 3600 s, seed 11; a test regenerates it).
"""

from __future__ import annotations

import math
import re
import tomllib
from dataclasses import dataclass
from pathlib import Path
from typing import Mapping, Sequence

import numpy as np

from waterborne.errors import ScenarioError, WaterborneError

from .loader import load_scenario, scenario_from_dict
from .model import Scenario

__all__ = ["DemandMix", "SchedulingOverrides", "generate_port_scenario", "heuristic_time_cap", "SIMULATION_TAIL_S"]

#: meta.duration_s = horizon + this: time for the last deliveries to end (s)
SIMULATION_TAIL_S = 1800.0
#: [scheduling] time_limit_s of a generated file unless one is given: the heuristic stops on its
#: iteration budget and this caps it, max(60 s, 2.5 s per request) (its budget takes ~12 s for 8
#: requests and a feasible schedule of 60 congested requests takes ~120 s here, docs/port_generator.md)
HEURISTIC_TIME_CAP_S = 60.0
HEURISTIC_TIME_CAP_PER_REQUEST_S = 2.5


def heuristic_time_cap(requests: int) -> float:
    """The default safety cap (s) of the heuristic in a generated file with ``requests`` requests."""
    return max(HEURISTIC_TIME_CAP_S, HEURISTIC_TIME_CAP_PER_REQUEST_S * requests)
#: sections of the port file that are copied as written (comments kept)
PORT_SECTIONS = ("origin", "scale", "environment", "vessel_type", "berths", "junctions", "lanes", "obstacles")
#: sections of the port file that the generator writes anew ([[tasks]] and [replay] belong to its own vessels)
REGENERATED_SECTIONS = ("meta", "vessels", "requests", "tasks", "replay")


# ====================================================================== the demand mix
#: DemandMix field -> the ``waterborne make-port`` option that sets it
CLI_OPTIONS = {"teu_sizes": "--teu", "teu_weights": "--teu", "origin_weights": "--origin-weights",
               "destination_weights": "--destination-weights", "release_fraction": "--release-fraction",
               "slack_s": "--slack", "planning_speed_mps": "--planning-speed", "margin_s": "--margin"}

def _pairs(value: Mapping[str, float] | Sequence[tuple[str, float]] | None) -> tuple[tuple[str, float], ...] | None:
    if value is None:
        return None
    items = value.items() if isinstance(value, Mapping) else value
    return tuple((str(k), float(w)) for k, w in items)


@dataclass(frozen=True)
class DemandMix:
    """What the generated requests look like (module docstring: the draws).

    ``teu_sizes`` with ``teu_weights`` (None: equally likely) is the volume distribution;
    ``origin_weights`` / ``destination_weights`` map berth ids to relative weights (None:
    uniform; a berth not named keeps weight 1, weight 0 excludes it as an origin or a
    destination); equal weights draw exactly as uniform. ``release_fraction`` of the horizon
    holds the release times; ``slack_s`` (min, max), ``planning_speed_mps`` and ``margin_s``
    set the due times.
    """

    teu_sizes: tuple[float, ...] = (1.0, 2.0)
    teu_weights: tuple[float, ...] | None = None
    origin_weights: tuple[tuple[str, float], ...] | None = None
    destination_weights: tuple[tuple[str, float], ...] | None = None
    release_fraction: float = 0.75
    slack_s: tuple[float, float] = (600.0, 1500.0)
    planning_speed_mps: float = 4.0
    margin_s: float = 120.0

    def __post_init__(self) -> None:
        """Normalise to tuples of floats (a dict of weights becomes (berth, weight) pairs)."""
        object.__setattr__(self, "teu_sizes", tuple(float(s) for s in self.teu_sizes))
        if self.teu_weights is not None:
            object.__setattr__(self, "teu_weights", tuple(float(w) for w in self.teu_weights))
        object.__setattr__(self, "origin_weights", _pairs(self.origin_weights))
        object.__setattr__(self, "destination_weights", _pairs(self.destination_weights))
        object.__setattr__(self, "slack_s", tuple(float(s) for s in self.slack_s))

    def problems(self, berths: Sequence[str], capacity_teu: float | None) -> list[str]:
        """Every problem of this mix on a port with ``berths`` and vessels of ``capacity_teu``, each naming its
        field and the ``waterborne make-port`` option that sets it."""
        return [re.sub(r"^demand\.(\w+)", lambda m: f"{m.group(0)} ({CLI_OPTIONS[m.group(1)]})", p)
                for p in self._problems(berths, capacity_teu)]

    def _problems(self, berths: Sequence[str], capacity_teu: float | None) -> list[str]:
        out = []
        if not self.teu_sizes:
            out.append("demand.teu_sizes: empty; expected at least one container volume in TEU")
        for s in self.teu_sizes:
            if not (math.isfinite(s) and s > 0):
                out.append(f"demand.teu_sizes: {s:g}; expected volumes > 0 TEU")
            elif capacity_teu is not None and s > capacity_teu:
                out.append(f"demand.teu_sizes: {s:g} TEU exceeds the vessel capacity of {capacity_teu:g} TEU "
                           "(vessel_type.capacity_teu of the port file); expected volumes <= capacity")
        if self.teu_weights is not None:
            out += _weight_problems("demand.teu_weights", self.teu_weights)
            if len(self.teu_weights) != len(self.teu_sizes):
                out.append(f"demand.teu_weights: {len(self.teu_weights)} weights for {len(self.teu_sizes)} sizes; "
                           "expected one weight per size")
        for key, pairs in (("origin_weights", self.origin_weights), ("destination_weights", self.destination_weights)):
            for b, _ in pairs or ():
                if b not in berths:
                    out.append(f"demand.{key}: unknown berth '{b}'; expected one of {', '.join(berths)}")
            out += _weight_problems(f"demand.{key}", [w for _, w in pairs or ()], allow_empty=True)
        if not (0.0 < self.release_fraction <= 1.0):
            out.append(f"demand.release_fraction: {self.release_fraction:g}; expected a fraction in (0, 1]")
        lo, hi = self.slack_s
        if not (math.isfinite(lo) and math.isfinite(hi) and 0.0 <= lo <= hi):
            out.append(f"demand.slack_s: ({lo:g}, {hi:g}); expected 0 <= min <= max seconds")
        if not (math.isfinite(self.planning_speed_mps) and self.planning_speed_mps > 0):
            out.append(f"demand.planning_speed_mps: {self.planning_speed_mps:g}; expected a speed > 0 m/s")
        if not (math.isfinite(self.margin_s) and self.margin_s >= 0):
            out.append(f"demand.margin_s: {self.margin_s:g}; expected seconds >= 0")
        return out

    def berth_weights(self, berths: Sequence[str], which: str) -> np.ndarray | None:
        """Weights of ``berths`` as origins (``which`` "origin") or destinations; None when uniform."""
        pairs = self.origin_weights if which == "origin" else self.destination_weights
        if not pairs:
            return None
        given = dict(pairs)
        w = np.array([given.get(b, 1.0) for b in berths], dtype=float)
        return None if np.all(w == w[0]) and w[0] > 0 else w

    def cli_flags(self) -> str:
        """The ``waterborne make-port`` options that differ from the defaults (for the file header)."""
        d = DemandMix()
        flags = []
        if self.teu_sizes != d.teu_sizes or (self.teu_weights is not None and len(set(self.teu_weights)) > 1):
            if self.teu_weights is None or len(set(self.teu_weights)) == 1:
                flags.append("--teu " + ",".join(_num(s) for s in self.teu_sizes))
            else:
                flags.append("--teu " + ",".join(f"{_num(s)}:{_num(w)}" for s, w in zip(self.teu_sizes, self.teu_weights)))
        for opt, pairs in (("--origin-weights", self.origin_weights), ("--destination-weights", self.destination_weights)):
            if pairs:
                flags.append(f"{opt} " + ",".join(f"{b}:{_num(w)}" for b, w in pairs))
        if self.release_fraction != d.release_fraction:
            flags.append(f"--release-fraction {_num(self.release_fraction)}")
        if self.slack_s != d.slack_s:
            flags.append(f"--slack {_num(self.slack_s[0])}:{_num(self.slack_s[1])}")
        if self.planning_speed_mps != d.planning_speed_mps:
            flags.append(f"--planning-speed {_num(self.planning_speed_mps)}")
        if self.margin_s != d.margin_s:
            flags.append(f"--margin {_num(self.margin_s)}")
        return "".join(" " + f for f in flags)

    def describe(self, horizon_s: float) -> list[str]:
        """Two lines for the file header: how the requests were drawn."""
        od = "uniform over the berths" if self.origin_weights is None and self.destination_weights is None else "weighted per berth"
        if self.teu_weights is None or len(set(self.teu_weights)) == 1:
            teu = " or ".join(_num(s) for s in self.teu_sizes) + " TEU equally likely"
        else:
            teu = ", ".join(f"{_num(s)} TEU ({_num(w)})" for s, w in zip(self.teu_sizes, self.teu_weights))
        return [f"origin != destination {od}; {teu}; release uniform in [0, {_num(self.release_fraction * horizon_s)}] s;",
                f"due = release + 2 service + d_od / {_num(self.planning_speed_mps)} m/s + {_num(self.margin_s)} s "
                f"+ U[{_num(self.slack_s[0])}, {_num(self.slack_s[1])}] s."]


def _weight_problems(key: str, weights: Sequence[float], allow_empty: bool = False) -> list[str]:
    out = [f"{key}: {w:g}; expected finite weights >= 0" for w in weights if not (math.isfinite(w) and w >= 0)]
    if not out and weights and not any(w > 0 for w in weights) and not allow_empty:
        out.append(f"{key}: all zero; expected at least one weight > 0")
    return out


def _num(v: float) -> str:
    """A number as the generated file and its header write it: 5400, 0.75, 1e-05."""
    v = float(v)
    return str(int(v)) if v.is_integer() and abs(v) < 1e15 else repr(v)


@dataclass(frozen=True)
class SchedulingOverrides:
    """[scheduling] keys a generated file sets instead of copying them (None: the default rule).

    ``time_limit_s``: the heuristic's safety cap (default :func:`heuristic_time_cap`);
    ``max_wait_s`` / ``max_delay_s``: w_max and d_max of (7.11)-(7.12) (default: the port
    file's; a horizon much longer than the port file's w_max may leave vessels no timing
    between sparse requests, give the horizon then).
    """

    time_limit_s: float | None = None
    max_wait_s: float | None = None
    max_delay_s: float | None = None

    def problems(self) -> list[str]:
        """Each value that is not a finite number of seconds > 0 (0 allowed for w_max, d_max)."""
        out = []
        for key, opt, v, lo in (("time_limit_s", "--time-limit", self.time_limit_s, 0.0),
                                ("max_wait_s", "--max-wait", self.max_wait_s, None),
                                ("max_delay_s", "--max-delay", self.max_delay_s, None)):
            if v is not None and not (math.isfinite(v) and (v > lo if lo is not None else v >= 0)):
                out.append(f"scheduling.{key} ({opt}) = {v:g}: expected a finite number of seconds "
                           f"{'> 0' if lo is not None else '>= 0'}")
        return out

    def cli_flags(self) -> str:
        """The ``waterborne make-port`` options for the values given (for the file header)."""
        pairs = (("--time-limit", self.time_limit_s), ("--max-wait", self.max_wait_s), ("--max-delay", self.max_delay_s))
        return "".join(f" {opt} {_num(v)}" for opt, v in pairs if v is not None)

    def values(self, requests: int) -> dict[str, float]:
        """The [scheduling] keys to write: the cap always, w_max and d_max when given."""
        out = {"time_limit_s": float(self.time_limit_s if self.time_limit_s is not None else heuristic_time_cap(requests))}
        out.update({k: float(v) for k, v in (("max_wait_s", self.max_wait_s), ("max_delay_s", self.max_delay_s))
                    if v is not None})
        return out


# ====================================================================== the port file's sections
_HEADER = re.compile(r"\s*\[(\[?)\s*([^\[\]#]+?)\s*\]\]?\s*(#.*)?$")
_KEY = re.compile(r"""\s*("([^"]*)"|'([^']*)'|[A-Za-z0-9_-]+)""")


@dataclass(frozen=True)
class _Section:
    """One table header of the port file with its lines (the comment lines right above it included)."""

    key: str  # the header's key as written, e.g. "vessel_type.limits"
    root: str  # its first component, e.g. "vessel_type"
    text: str


def _scan(line: str, depth: int, state: str | None) -> tuple[int, str | None]:
    """Bracket depth and open multi-line string after ``line`` (TOML strings and comments skipped)."""
    i, n = 0, len(line)
    while i < n:
        c = line[i]
        if state in ('"""', "'''"):
            if c == "\\" and state == '"""':
                i += 2
                continue
            if line.startswith(state, i):
                state, i = None, i + 3
                continue
        elif state in ('"', "'"):
            if c == "\\" and state == '"':
                i += 2
                continue
            if c == state:
                state = None
        elif c == "#":
            break
        elif line.startswith('"""', i) or line.startswith("'''", i):
            state, i = line[i : i + 3], i + 3
            continue
        elif c in "\"'":
            state = c
        elif c in "[{":
            depth += 1
        elif c in "]}":
            depth -= 1
        i += 1
    return depth, (state if state in ('"""', "'''") else None)


def _sections(text: str) -> list[_Section]:
    """The port file cut at its table headers: each piece runs from the comment lines right above its
    header to the next piece (the blank lines after its last key included); the text before the first
    header (the file's own preamble) is left out."""
    lines = text.splitlines(keepends=True)
    heads: list[tuple[int, str, str]] = []
    depth, state = 0, None
    for i, line in enumerate(lines):
        m = _HEADER.match(line) if depth == 0 and state is None else None
        k = _KEY.match(m.group(2)) if m else None
        if m and k:
            heads.append((i, m.group(2), k.group(2) or k.group(3) or k.group(1)))
            continue
        depth, state = _scan(line, depth, state)
    starts = []
    for n, (i, _, _) in enumerate(heads):
        first = heads[n - 1][0] + 1 if n else 0
        while i > first and lines[i - 1].lstrip().startswith("#"):
            i -= 1
        starts.append(i)
    ends = starts[1:] + [len(lines)]
    return [_Section(key, root, "".join(lines[a:b])) for (_, key, root), a, b in zip(heads, starts, ends)]


def _settings_text(sections: list[_Section], port_label: str, values: dict[str, float]) -> str:
    """The settings tables without their comment lines, [scheduling] set up for the heuristic."""
    roots = list(dict.fromkeys(s.root for s in sections))
    names = ", ".join(f"[{r}]" for r in roots[:-1]) + (" and " if len(roots) > 1 else "") + f"[{roots[-1]}]"
    out = [f"# {names} as in {port_label} (its comments say why)\n"]
    scheduling_header = any(s.key == "scheduling" for s in sections)
    for s in sections:
        body = "".join(line for line in s.text.splitlines(keepends=True) if not line.lstrip().startswith("#"))
        if s.key == "scheduling":
            body = _heuristic_scheduling(body, values)
        elif s.root == "scheduling" and not scheduling_header:
            body = _heuristic_scheduling("[scheduling]\n\n", values) + body
            scheduling_header = True
        out.append(body)
    text = "".join(out)
    return text if text.endswith("\n") else text + "\n"


def _heuristic_scheduling(body: str, values: dict[str, float]) -> str:
    """The [scheduling] table for many requests: the heuristic solver, its cap, a rolling berth order;
    ``values`` (time_limit_s and any w_max / d_max given) replace the port file's or are added."""
    lines = body.splitlines(keepends=True)
    rest = "".join(ln for ln in lines[1:] if not re.match(r"\s*(solver|realtime_order_window_s)\s*=", ln))
    extra = ""
    for key, v in values.items():
        line = f"{key} = {v!r}"
        if re.search(rf"^\s*{key}\s*=", rest, flags=re.M):
            rest = re.sub(rf"^(\s*){key}\s*=\s*[^\s#]+", lambda m: m.group(1) + line, rest, flags=re.M)
        else:
            extra += ("# the heuristic stops on its iteration budget; this caps it\n" if key == "time_limit_s" else "") + line + "\n"
    return ("[scheduling]\n# many requests: the large-neighbourhood heuristic, not the MILP\nsolver = \"heuristic\"\n"
            "# closed loop: berth orders of stays > 180 s (a service plus T) apart stay as planned\n"
            "realtime_order_window_s = 180.0\n" + extra + rest)


# ====================================================================== fleet and requests
def _vessel_lines(scn: Scenario, n: int) -> list[str]:
    """Vessel k at berth k mod B, bow along its lane to the first other berth."""
    berths = list(scn.berths)
    lines = []
    for k in range(n):
        b = berths[k % len(berths)]
        other = next(o for o in berths if o != b)
        wp = scn.route_between(b, other).waypoints
        heading = math.degrees(math.atan2(wp[1][1] - wp[0][1], wp[1][0] - wp[0][0]))
        lines += ["[[vessels]]", f'id = "V{k + 1}"', f'start_berth = "{b}"', f"heading_deg = {heading:.6f}"]
    return lines


def _draw_pair(rng: np.random.Generator, berths: list[str], p_o: np.ndarray | None, p_d: np.ndarray | None) -> tuple[str, str]:
    """(origin, destination != origin): one uniform draw of two berths, or origin then destination by weight."""
    if p_o is None and p_d is None:
        o, d = rng.choice(berths, size=2, replace=False)
        return str(o), str(d)
    w_o = np.ones(len(berths)) if p_o is None else p_o
    w_d = np.ones(len(berths)) if p_d is None else p_d
    i = int(rng.choice(len(berths), p=w_o / w_o.sum()))
    w = w_d.copy()
    w[i] = 0.0
    j = int(rng.choice(len(berths), p=w / w.sum()))
    return berths[i], berths[j]


def _request_lines(scn: Scenario, n: int, horizon_s: float, rng: np.random.Generator, demand: DemandMix) -> list[str]:
    """``n`` requests drawn in order (pair, volume, release, slack per request; module docstring)."""
    berths = list(scn.berths)
    p_o, p_d = demand.berth_weights(berths, "origin"), demand.berth_weights(berths, "destination")
    sizes, weights = demand.teu_sizes, demand.teu_weights
    uniform_teu = weights is None or len(set(weights)) == 1
    p_teu = None if uniform_teu else np.asarray(weights) / sum(weights)
    service = float(scn.scheduling.service_time_s)
    lines = []
    for r in range(n):
        o, d = _draw_pair(rng, berths, p_o, p_d)
        k = int(rng.integers(0, len(sizes))) if uniform_teu else int(rng.choice(len(sizes), p=p_teu))
        rel = float(rng.uniform(0.0, demand.release_fraction * horizon_s))
        travel = scn.route_between(o, d).length / demand.planning_speed_mps
        due = rel + 2 * service + travel + demand.margin_s + float(rng.uniform(*demand.slack_s))
        lines += ["[[requests]]", f'id = "{r + 1}"', f'origin = "{o}"', f'destination = "{d}"',
                  f"release_s = {rel:.1f}", f"due_s = {due:.1f}", f"volume_teu = {_num(sizes[k])}"]
    return lines


# ====================================================================== the API
def _check_inputs(path: Path, scn: Scenario, sections: list[_Section], sizes: tuple, demand: DemandMix,
                  scheduling: SchedulingOverrides) -> None:
    """Every user error of the inputs (``sizes``: vessels, requests, horizon, seed) in one WaterborneError,
    each naming the file and key or the argument."""
    vessels, requests, horizon_s, seed = sizes
    problems = scheduling.problems()
    for key, v, lo in (("vessels", vessels, 1), ("requests", requests, 1), ("seed", seed, 0)):
        if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v < lo:
            problems.append(f"{key} = {v!r}: expected an integer >= {lo} (--{key})")
    if not (isinstance(horizon_s, (int, float)) and math.isfinite(horizon_s) and horizon_s > 0):
        problems.append(f"horizon_s = {horizon_s!r}: expected a finite number of seconds > 0 (--horizon)")
    if len(scn.berths) < 2:
        problems.append(f"{path}: [[berths]]: {len(scn.berths)} berth(s); expected a port file with at least two berths "
                        "(a request sails from one to another), e.g. scenarios/ch7_itt.toml")
    if not scn.lanes:
        problems.append(f"{path}: [[lanes]]: none; expected a port file with lanes between its berths, e.g. scenarios/ch7_itt.toml")
    if scn.scheduling is None or not any(s.root == "scheduling" for s in sections):
        problems.append(f"{path}: [scheduling]: missing; expected a [scheduling] table (speeds, service time, berth "
                        "interval) for the generated requests, as in scenarios/ch7_itt.toml")
    capacity = None if scn.scheduling is None else float(scn.scheduling.capacity_teu)
    problems += [f"{path}: {p}" if "port file" in p else p for p in demand.problems(list(scn.berths), capacity)]
    if not problems and (demand.origin_weights or demand.destination_weights):
        problems += _pair_problems(list(scn.berths), demand)
    if problems:
        raise WaterborneError("cannot generate a port scenario:\n" + "\n".join(f"  - {p}" for p in problems))


def _pair_problems(berths: list[str], demand: DemandMix) -> list[str]:
    """Origin and destination weights must leave a destination != origin for every possible origin."""
    ones = np.ones(len(berths))
    p_o = demand.berth_weights(berths, "origin")
    p_d = demand.berth_weights(berths, "destination")
    w_o, w_d = (ones if p_o is None else p_o), (ones if p_d is None else p_d)
    if not np.any(w_o > 0):
        return ["demand.origin_weights (--origin-weights): every berth has weight 0; expected at least one origin"]
    bad = [berths[i] for i in np.flatnonzero(w_o > 0) if w_d.sum() - w_d[i] <= 0]
    return [f"demand.destination_weights (--destination-weights): no destination other than berth '{b}' has a weight > 0, but '{b}' can be "
            "an origin; expected weight > 0 on another berth" for b in bad]


def generate_port_scenario(port_file: str | Path, vessels: int, requests: int, horizon_s: float, seed: int,
                           demand: DemandMix | None = None, *, scheduling: SchedulingOverrides | None = None,
                           name: str | None = None, port_label: str | None = None, out_label: str | None = None) -> str:
    """The TOML text of the port of ``port_file`` with ``vessels`` vessels and ``requests`` requests.

    Parameters
    ----------
    port_file
        Any scenario file with ``[[berths]]`` (at least two), ``[[lanes]]`` and ``[scheduling]``.
    vessels, requests
        Fleet size and number of requests, each >= 1.
    horizon_s
        Scheduling horizon (s): releases lie in its first ``demand.release_fraction``; the file
        simulates ``horizon_s + SIMULATION_TAIL_S``.
    seed
        Seeds the draws and is the file's ``meta.seed`` (>= 0).
    demand
        The :class:`DemandMix` (default: uniform pairs, 1 or 2 TEU).
    scheduling
        :class:`SchedulingOverrides` (default: the heuristic's cap by :func:`heuristic_time_cap`,
        w_max and d_max of the port file).
    name
        ``meta.name`` (default: the stem of ``out_label``, else "<port name>_<V>v_<R>r").
    port_label, out_label
        How the header's regeneration command names the port file (default: ``port_file`` as
        given) and the output file (default: omitted).

    Returns
    -------
    str
        The scenario text; it loads (checked here), and the same inputs give the same text.

    Raises
    ------
    WaterborneError
        A bad argument or port file, naming the argument or the file and key.
    """
    path = Path(port_file)
    demand, scheduling = demand or DemandMix(), scheduling or SchedulingOverrides()
    scn = load_scenario(path)
    text = path.read_text(encoding="utf-8")
    sections = _sections(text)
    _check_inputs(path, scn, sections, (vessels, requests, horizon_s, seed), demand, scheduling)
    port_label = port_label or path.as_posix()
    name = name or (Path(out_label).stem if out_label else f"{scn.name}_{vessels}v_{requests}r")
    cmd = f"waterborne make-port {port_label} --vessels {vessels} --requests {requests} --horizon {_num(horizon_s)} --seed {seed}"
    cmd += demand.cli_flags() + scheduling.cli_flags()
    if out_label is None or Path(out_label).stem != name:
        cmd += f" --name {name}"
    cmd += f" --out {out_label or 'FILE'}"
    header = [
        f"# Generated by `{cmd}`;",
        "# do not edit by hand (add --overwrite to regenerate it in place).",
        f"# The port of {port_label} (berths, lanes, vessel type, limits; its settings without comments)",
        f"# with {vessels} vessels and {requests} requests beyond the thesis's Table 7.1, drawn as docs/port_generator.md says:",
        *(f"# {line}" for line in demand.describe(horizon_s)),
        "# The initial schedule comes from the heuristic; the closed loop re-solves (7.34)-(7.42) every step and",
        "# realtime_order_window_s fixes the berth orders of stays far apart in time (docs/scheduling.md).",
    ]
    meta = ["[meta]", f'name = "{name}"',
            f'description = "{scn.name} port, {vessels} vessels, {requests} requests over {_num(horizon_s)} s (generated)"',
            f"seed = {seed}", f"duration_s = {_num(horizon_s + SIMULATION_TAIL_S)}", _sampling_line(scn, text), ""]
    port = "".join(s.text for s in sections if s.root in PORT_SECTIONS).rstrip("\n") + "\n\n"
    settings = _settings_text([s for s in sections if s.root not in PORT_SECTIONS + REGENERATED_SECTIONS], port_label,
                              scheduling.values(requests))
    rng = np.random.default_rng(seed)
    body = "\n".join(_vessel_lines(scn, vessels)) + "\n\n" + "\n".join(_request_lines(scn, requests, horizon_s, rng, demand))
    out = "\n".join(header + meta) + "\n" + port + body + "\n\n" + settings
    _check_output(out, out_label or f"<{name}>")
    return out


def _sampling_line(scn: Scenario, text: str) -> str:
    """The port file's sampling time, in the key it uses (model or full scale)."""
    meta = tomllib.loads(text).get("meta", {})
    if "sampling_time_model_s" in meta:
        return f"sampling_time_model_s = {float(meta['sampling_time_model_s'])!r}"
    return f"sampling_time_s = {float(scn.sampling_time_s)!r}"


def _check_output(text: str, source: str) -> None:
    """The generated text must load; a problem here is the generator's, said with the file's own words."""
    try:
        scenario_from_dict(tomllib.loads(text), source)
    except ScenarioError as exc:
        raise WaterborneError(f"the generated scenario does not load (a bug of waterborne.scenario.generate):\n{exc}") from None

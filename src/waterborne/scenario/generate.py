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

A :class:`PortDay` instead of a :class:`DemandMix` draws a port day (:func:`draw_port_day`): a
daily TEU volume (``teu_per_day``; the request count follows from the mean size), origin and
destination in different terminals with P proportional to the product of the terminals' sizes,
sizes 1..Q TEU, releases uniform over the horizon, announcement lead times and window lengths
uniform in stated ranges; ``announced_s`` is written where it is > 0.

Vessel k (k = 0, 1, ...) starts at berth k mod B of the file's berth order, facing its lane
to the first other berth. The same inputs give the same text, byte for byte
(``scenarios/ch7_busy_port.toml`` is ``scenarios/ch7_itt.toml`` with 6 vessels, 24
requests, horizon 3600 s, seed 11; a test regenerates it).
"""

from __future__ import annotations

import math
import re
import tomllib
from collections import Counter
from dataclasses import dataclass
from pathlib import Path
from typing import Mapping, Sequence

import numpy as np

from waterborne.errors import ScenarioError, WaterborneError

from .loader import load_scenario, scenario_from_dict
from .model import Scenario

__all__ = ["DemandMix", "PortDay", "draw_port_day", "parse_terminals", "SchedulingOverrides", "ControllerOverrides", "generate_port_scenario", "heuristic_time_cap", "SIMULATION_TAIL_S"]

#: holding points per berth beyond those the start layout fills: where a vessel bound for a held zone
#: waits. With none spare (30 vessels, 6 berths, 4 holding points each: every point filled at the start),
#: vessels found every point of their berth taken and held where they stood, on the lanes: on the large
#: port day's first hour one stopped 22 m from another doing so, and later sailed past it at 7.6 m.
HOLDING_SPARE = 2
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
        flags += _weight_flags(self.origin_weights, self.destination_weights)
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


def _weight_flags(origin, destination) -> list[str]:
    """The ``--origin-weights`` / ``--destination-weights`` options of a demand model's (berth, weight) pairs."""
    return [f"{opt} " + ",".join(f"{b}:{_num(w)}" for b, w in pairs)
            for opt, pairs in (("--origin-weights", origin), ("--destination-weights", destination)) if pairs]


def _num(v: float) -> str:
    """A number as the generated file and its header write it: 5400, 0.75, 1e-05."""
    v = float(v)
    return str(int(v)) if v.is_integer() and abs(v) < 1e15 else repr(v)


# ====================================================================== the port-day demand model
#: seconds in a day: --teu-per-day is a volume per 86400 s
DAY_S = 86400.0
#: PortDay field -> the ``waterborne make-port`` option that sets it
DAY_OPTIONS = {"teu_per_day": "--teu-per-day", "terminals": "--terminals", "sizes": "--sizes",
               "lead_time_s": "--lead-time", "window_s": "--window", "origin_weights": "--origin-weights",
               "destination_weights": "--destination-weights"}
_SIZE_SPEC = re.compile(r"^(uniform|geometric:([^,]+)|(\s*\d+\s*:\s*[^,]+)(,\s*\d+\s*:\s*[^,]+)*)$")


def parse_terminals(text: str) -> tuple[tuple[str, tuple[str, ...], float | None], ...]:
    """``--terminals`` text -> ((name, berths, size or None), ...).

    Items are separated by commas, each ``[NAME=]BERTH[+BERTH...][:SIZE]``: ``ECT=2+4:3600``
    is terminal ECT with berths 2 and 4 and size 3600; ``5:1500`` is berth 5 alone (named "5")
    with size 1500; ``APM=1+6`` is a terminal of two berths without a size (its size is then
    its number of berths). Raises WaterborneError naming ``--terminals`` on bad text."""
    out = []
    for item in text.split(","):
        item = item.strip()
        head, sep, size = item.partition(":")
        name, eq, members = head.partition("=")
        if not eq:
            name, members = "", name
        berths = tuple(b.strip() for b in members.split("+"))
        if not item or not all(berths) or (eq and not name.strip()) or (sep and not size.strip()):
            raise WaterborneError(f"--terminals: bad item {item!r} in {text!r}; expected [NAME=]BERTH[+BERTH...][:SIZE] "
                                  "items separated by commas, e.g. ECT=2+4:3600,HPD=3:1600")
        try:
            value = float(size) if sep else None
        except ValueError:
            raise WaterborneError(f"--terminals: size {size!r} of {item!r} is not a number; expected a size > 0 "
                                  "(quay length, area, TEU a year: only ratios matter)") from None
        out.append((name.strip() or "+".join(berths), berths, value))
    return tuple(out)


def terminals_text(terminals) -> str:
    """The ``--terminals`` text of parsed terminals (the inverse of :func:`parse_terminals`)."""
    items = []
    for name, berths, size in terminals:
        members = "+".join(berths)
        items.append(("" if name == members else f"{name}=") + members + ("" if size is None else f":{_num(size)}"))
    return ",".join(items)


@dataclass(frozen=True)
class PortDay:
    """The port-day demand model (docs/port_generator.md, "The port-day demand model").

    ``teu_per_day``: the daily TEU volume; the request count over a horizon H is
    round(teu_per_day * H / 86400 / E[size]) (None: the count is given). ``terminals``:
    ((name, berths, size or None), ...) as :func:`parse_terminals` reads ``--terminals``
    (None: terminals from the berth names, :meth:`terminal_of`); a berth in no terminal is a
    terminal of its own, size 1. ``sizes``: the request size distribution on 1..Q TEU (Q: the vessel
    capacity): "uniform", "geometric:P" (P(k) proportional to (1 - P)^(k - 1)) or weights
    "1:4,2:3,3:2,4:1". ``lead_time_s`` (min, max): release - announced uniform in it;
    ``window_s`` (min, max): due - release uniform in it. ``origin_weights`` /
    ``destination_weights``: per-berth factors as in :class:`DemandMix`.
    """

    teu_per_day: float | None = None
    terminals: tuple[tuple[str, tuple[str, ...], float | None], ...] | None = None
    sizes: str = "uniform"
    lead_time_s: tuple[float, float] = (0.0, 1800.0)
    window_s: tuple[float, float] = (1800.0, 3600.0)
    origin_weights: tuple[tuple[str, float], ...] | None = None
    destination_weights: tuple[tuple[str, float], ...] | None = None

    def __post_init__(self) -> None:
        """Normalise: terminals, weights and ranges to tuples of floats, the size text without blanks."""
        if isinstance(self.terminals, str):
            object.__setattr__(self, "terminals", parse_terminals(self.terminals))
        elif self.terminals is not None:
            object.__setattr__(self, "terminals", tuple((str(n), tuple(str(b) for b in bs), None if s is None else float(s))
                                                        for n, bs, s in self.terminals))
        object.__setattr__(self, "sizes", re.sub(r"\s+", "", str(self.sizes)))
        object.__setattr__(self, "lead_time_s", tuple(float(v) for v in self.lead_time_s))
        object.__setattr__(self, "window_s", tuple(float(v) for v in self.window_s))
        object.__setattr__(self, "origin_weights", _pairs(self.origin_weights))
        object.__setattr__(self, "destination_weights", _pairs(self.destination_weights))
        if self.teu_per_day is not None:
            object.__setattr__(self, "teu_per_day", float(self.teu_per_day))

    # ---------------------------------------------------------------- the distributions
    def size_probabilities(self, capacity_teu: float) -> np.ndarray:
        """P(size = k TEU), k = 1..Q with Q = floor(capacity_teu) (call :meth:`problems` first)."""
        q = int(math.floor(capacity_teu + 1e-9))
        k = np.arange(1, q + 1, dtype=float)
        if self.sizes == "uniform":
            w = np.ones(q)
        elif self.sizes.startswith("geometric:"):
            w = (1.0 - float(self.sizes.split(":", 1)[1])) ** (k - 1)
        else:
            given = {int(a): float(b) for a, b in (item.split(":") for item in self.sizes.split(","))}
            w = np.array([given.get(int(s), 0.0) for s in k])
        return w / w.sum()

    def mean_size(self, capacity_teu: float) -> float:
        """E[size] in TEU."""
        p = self.size_probabilities(capacity_teu)
        return float(np.dot(np.arange(1, len(p) + 1), p))

    def request_count(self, horizon_s: float, capacity_teu: float) -> int:
        """round(teu_per_day * horizon / 86400 / E[size]), at least 1 (needs ``teu_per_day``)."""
        return max(1, int(math.floor(self.teu_per_day * horizon_s / DAY_S / self.mean_size(capacity_teu) + 0.5)))

    def terminal_of(self, berths: Sequence[str], berth_names: Mapping[str, str] | None = None) -> tuple[list[str], np.ndarray]:
        """Per berth (in ``berths`` order): its terminal's name, and the terminal's size.

        With ``terminals`` given, as they say (a berth in none is a terminal of its own, size 1).
        Without: berths whose ``berth_names`` agree once a trailing "(...)" is cut off form one
        terminal ("ECT Delta (north)" and "ECT Delta (south)": terminal "ECT Delta"), of size its
        number of berths; without names every berth is a terminal of size 1."""
        if self.terminals is None:
            name = {b: _terminal_name(b, (berth_names or {}).get(b)) for b in berths}
            count = Counter(name.values())
            return [name[b] for b in berths], np.array([float(count[name[b]]) for b in berths])
        name = {b: b for b in berths}
        size = {b: 1.0 for b in berths}
        for t, members, s in self.terminals:
            for b in members:
                name[b], size[b] = t, (float(len(members)) if s is None else s)
        return [name[b] for b in berths], np.array([size[b] for b in berths])

    def pair_probabilities(self, berths: Sequence[str], berth_names: Mapping[str, str] | None = None) -> np.ndarray:
        """P(origin = berths[i], destination = berths[j]) as a B x B matrix (call :meth:`problems` first).

        a_i = size(terminal of i) / (its number of berths) x origin weight of i, b_j alike with
        the destination weight; P(i, j) proportional to a_i b_j for i, j in different terminals, 0 within
        one (moves inside a terminal are not inter-terminal transport); terminals by :meth:`terminal_of`."""
        names, size = self.terminal_of(berths, berth_names)
        count = Counter(names)
        share = size / np.array([count[n] for n in names], dtype=float)
        a = share * _factor(berths, self.origin_weights)
        b = share * _factor(berths, self.destination_weights)
        m = np.outer(a, b)
        same = np.array([[x == y for y in names] for x in names])
        m[same] = 0.0
        return m / m.sum()

    # ---------------------------------------------------------------- checks and words
    def problems(self, berths: Sequence[str], capacity_teu: float | None, min_window_s: float | None,
                 berth_names: Mapping[str, str] | None = None) -> list[str]:
        """Every problem of this model on a port with ``berths``, vessels of ``capacity_teu`` and requests
        that need ``min_window_s`` alone on the longest lane; each names its ``waterborne make-port`` option."""
        out = []
        v = self.teu_per_day
        if v is not None and not (math.isfinite(v) and v > 0):
            out.append(f"--teu-per-day = {v:g}: expected a daily volume > 0 TEU")
        seen: dict[str, str] = {}
        for t, members, s in self.terminals or ():
            for b in members:
                if b not in berths:
                    out.append(f"--terminals: terminal '{t}' names unknown berth '{b}'; expected one of {', '.join(berths)}")
                elif b in seen:
                    out.append(f"--terminals: berth '{b}' is in terminals '{seen[b]}' and '{t}'; expected each berth in one terminal")
                seen.setdefault(b, t)
            if s is not None and not (math.isfinite(s) and s > 0):
                out.append(f"--terminals: terminal '{t}' has size {s:g}; expected a size > 0")
        if self.terminals and any(s is not None for *_, s in self.terminals):
            if any(s is None for *_, s in self.terminals):
                out.append("--terminals: give a size to every terminal (ECT=2+4:3600,HPD=3:1600) or to none (ECT=2+4,HPD=3)")
            missing = [b for b in berths if b not in seen]
            if missing:
                out.append(f"--terminals: berth(s) {', '.join(missing)} in no terminal; with sizes given, expected every "
                           "berth in a terminal (sizes of different terminals must be in one unit)")
        out += [p.replace(f"demand.{k} ({DAY_OPTIONS[k]})", DAY_OPTIONS[k]) for k in ("origin_weights", "destination_weights")
                for p in DemandMix(**{k: getattr(self, k)}).problems(berths, None)]
        q = None if capacity_teu is None else int(math.floor(capacity_teu + 1e-9))
        if q is not None and q < 1:
            out.append(f"vessel_type.capacity_teu = {capacity_teu:g} of the port file: expected >= 1 TEU for requests of 1..Q TEU")
        out += self._size_problems(q)
        for opt, (lo, hi), what in (("--lead-time", self.lead_time_s, "lead times (release - announced)"),
                                    ("--window", self.window_s, "windows (due - release)")):
            if not (math.isfinite(lo) and math.isfinite(hi) and 0.0 <= lo <= hi):
                out.append(f"{opt} {_num(lo)}:{_num(hi)}: expected MIN:MAX seconds with 0 <= MIN <= MAX ({what})")
        lo = self.window_s[0]
        if min_window_s is not None and math.isfinite(lo) and 0.0 <= lo < min_window_s:
            out.append(f"--window {_num(lo)}:{_num(self.window_s[1])}: MIN below {min_window_s:.0f} s, the time a request "
                       "alone needs on the longest lane (two services + its length at speed_max_mps); expected MIN >= that")
        if not out and not self.pair_possible(berths, berth_names):
            out.append("--terminals / --origin-weights / --destination-weights: no origin and destination with weight > 0 "
                       "in different terminals; expected at least one such pair")
        return out

    def pair_possible(self, berths: Sequence[str], berth_names: Mapping[str, str] | None = None) -> bool:
        """Whether some pair of berths in different terminals has origin and destination weight > 0."""
        names, size = self.terminal_of(berths, berth_names)
        a, b = size * _factor(berths, self.origin_weights), size * _factor(berths, self.destination_weights)
        return any(a[i] > 0 and b[j] > 0 and names[i] != names[j] for i in range(len(berths)) for j in range(len(berths)))

    def _size_problems(self, q: int | None) -> list[str]:
        s = self.sizes
        expected = "expected uniform, geometric:P with 0 < P <= 1, or SIZE:WEIGHT items (1:4,2:3,3:2,4:1)"
        if not _SIZE_SPEC.match(s):
            return [f"--sizes {s}: {expected}"]
        if s.startswith("geometric:"):
            try:
                p = float(s.split(":", 1)[1])
            except ValueError:
                return [f"--sizes {s}: {expected}"]
            return [] if 0.0 < p <= 1.0 else [f"--sizes {s}: P = {p:g}; {expected}"]
        if s == "uniform":
            return []
        out, weights = [], {}
        for item in s.split(","):
            a, b = item.split(":")
            try:
                weights[int(a)] = float(b)
            except ValueError:
                return [f"--sizes {s}: weight {b!r} is not a number; {expected}"]
        for k, w in weights.items():
            if k < 1 or (q is not None and k > q):
                out.append(f"--sizes {s}: size {k} TEU outside 1..{q if q is not None else 'Q'} "
                           "(Q = vessel_type.capacity_teu of the port file); expected sizes 1..Q")
            if not (math.isfinite(w) and w >= 0):
                out.append(f"--sizes {s}: weight {w:g} of size {k}; expected weights >= 0")
        if not out and not any(w > 0 for w in weights.values()):
            out.append(f"--sizes {s}: all weights zero; expected at least one weight > 0")
        return out

    def cli_flags(self) -> str:
        """The ``waterborne make-port`` options of this model (for the file header; --requests is the caller's)."""
        d = PortDay()
        flags = [] if self.teu_per_day is None else [f"--teu-per-day {_num(self.teu_per_day)}"]
        if self.terminals:
            flags.append(f"--terminals {terminals_text(self.terminals)}")
        if self.sizes != d.sizes:
            flags.append(f"--sizes {self.sizes}")
        if self.lead_time_s != d.lead_time_s:
            flags.append(f"--lead-time {_num(self.lead_time_s[0])}:{_num(self.lead_time_s[1])}")
        if self.window_s != d.window_s:
            flags.append(f"--window {_num(self.window_s[0])}:{_num(self.window_s[1])}")
        flags += _weight_flags(self.origin_weights, self.destination_weights)
        if len(flags) == (self.teu_per_day is not None):
            flags.append("--port-day")
        return "".join(" " + f for f in flags)

    def describe(self, horizon_s: float, capacity_teu: float, requests: int) -> list[str]:
        """Header lines: how the port day was drawn."""
        q = int(math.floor(capacity_teu + 1e-9))
        sizes = {"uniform": f"uniform on 1..{q} TEU"}.get(self.sizes, f"{self.sizes} on 1..{q} TEU")
        volume = (f"{_num(self.teu_per_day)} TEU/day -> {requests} requests of mean {self.mean_size(capacity_teu):.3g} TEU"
                  if self.teu_per_day is not None else f"{requests} requests (mean size {self.mean_size(capacity_teu):.3g} TEU)")
        terminals = ("terminals by berth name, size = number of berths" if self.terminals is None
                     else f"terminals {terminals_text(self.terminals)}")
        return [f"port day: {volume}; releases uniform in [0, {_num(horizon_s)}] s; sizes {sizes};",
                f"origin -> destination in different terminals, P ~ size x size ({terminals});",
                f"announced = max(0, release - U[{_num(self.lead_time_s[0])}, {_num(self.lead_time_s[1])}] s), written where > 0; "
                f"due = release + U[{_num(self.window_s[0])}, {_num(self.window_s[1])}] s."]


def _terminal_name(berth: str, name: str | None) -> str:
    """The terminal a berth's name says: the name without a trailing "(...)"; the berth id without a name."""
    t = re.sub(r"\s*\([^()]*\)\s*$", "", name or "").strip()
    return t or berth


def _factor(berths: Sequence[str], pairs: tuple[tuple[str, float], ...] | None) -> np.ndarray:
    """Per-berth weights (a berth not named: 1)."""
    given = dict(pairs or ())
    return np.array([given.get(b, 1.0) for b in berths], dtype=float)


def draw_port_day(berths: Sequence[str], n: int, horizon_s: float, capacity_teu: float, day: PortDay,
                  rng: np.random.Generator, berth_names: Mapping[str, str] | None = None) -> dict[str, np.ndarray]:
    """``n`` port-day requests, sorted by release: arrays ``origin``, ``destination`` (indices into
    ``berths``), ``size`` (TEU), ``release``, ``lead``, ``window`` (s), in this order of draws from ``rng``:
    n releases uniform in [0, horizon_s), n (origin, destination) pairs, n sizes, n lead times, n windows."""
    release = np.sort(rng.uniform(0.0, horizon_s, n))
    p = day.pair_probabilities(berths, berth_names).ravel()
    pair = rng.choice(p.size, size=n, p=p)
    p_size = day.size_probabilities(capacity_teu)
    size = rng.choice(p_size.size, size=n, p=p_size) + 1
    lead = rng.uniform(*day.lead_time_s, n)
    window = rng.uniform(*day.window_s, n)
    return {"origin": pair // len(berths), "destination": pair % len(berths), "size": size,
            "release": release, "lead": lead, "window": window}


def _port_day_lines(scn: Scenario, n: int, horizon_s: float, rng: np.random.Generator, day: PortDay) -> list[str]:
    """The [[requests]] of a port day (:func:`draw_port_day`); announced_s only where > 0."""
    berths = list(scn.berths)
    d = draw_port_day(berths, n, horizon_s, float(scn.scheduling.capacity_teu), day, rng, _berth_names(scn))
    lines = []
    for r in range(n):
        rel = round(float(d["release"][r]), 1)
        ann = round(max(0.0, rel - float(d["lead"][r])), 1)
        due = round(rel + float(d["window"][r]), 1)
        lines += ["[[requests]]", f'id = "{r + 1}"', f'origin = "{berths[d["origin"][r]]}"',
                  f'destination = "{berths[d["destination"][r]]}"']
        if ann > 0.0:
            lines.append(f"announced_s = {ann:.1f}")
        lines += [f"release_s = {rel:.1f}", f"due_s = {due:.1f}", f"volume_teu = {int(d['size'][r])}"]
    return lines


def _berth_names(scn: Scenario) -> dict[str, str]:
    return {b: scn.berths[b].name for b in scn.berths}


def _min_window_s(scn: Scenario) -> float | None:
    """Two services plus the longest lane at speed_max_mps: the shortest window every request can meet alone."""
    if scn.scheduling is None or len(scn.berths) < 2 or not scn.lanes:
        return None
    berths = list(scn.berths)
    longest = max(scn.route_between(a, b).length for a in berths for b in berths if a != b)
    top = scn.scheduling.speed_max_mps or max(scn.scheduling.speed_levels_mps)
    return 2.0 * float(scn.scheduling.service_time_s) + longest / float(top)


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


@dataclass(frozen=True)
class ControllerOverrides:
    """[controller.*] keys a generated file sets instead of copying them (None: the port file's).

    ``admm_max_iterations``: j_max of the ADMM exchange, ``max_iterations`` of
    [controller.admm] and [controller.fast_admm]. The thesis's j_max = 1000 suits a few
    vessels; on a port day a crowded subgraph of 7–10 vessels that finds no consensus runs all
    1000 iterations (7–10 local QPs each, about 2 min of wall time a step) before the
    recovery's centralized QP is tried (BENCHMARKS.md, "The medium day end to end").
    """

    admm_max_iterations: int | None = None

    def problems(self) -> list[str]:
        v = self.admm_max_iterations
        return [] if v is None or (isinstance(v, int) and v >= 1) else [
            f"controller.fast_admm.max_iterations (--admm-max-iterations) = {v}: expected a whole number >= 1"]

    def cli_flags(self) -> str:
        """The ``waterborne make-port`` options for the values given (for the file header)."""
        return "" if self.admm_max_iterations is None else f" --admm-max-iterations {self.admm_max_iterations}"

    def apply(self, key: str, body: str) -> str:
        """The body of table ``key`` with the overridden keys set (a comment says why)."""
        if self.admm_max_iterations is None or key not in ("controller.admm", "controller.fast_admm"):
            return body
        line = f"max_iterations = {self.admm_max_iterations}"
        why = "# j_max set by make-port: a crowded subgraph without consensus goes to the recovery sooner (docs/port_generator.md)\n"
        if re.search(r"^\s*max_iterations\s*=", body, flags=re.M):
            return re.sub(r"^(\s*)max_iterations\s*=\s*[^\s#]+[^\n]*\n", lambda m: why + m.group(1) + line + "\n", body,
                          count=1, flags=re.M)
        head, _, rest = body.partition("\n")
        return head + "\n" + why + line + "\n" + rest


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


def _settings_text(sections: list[_Section], port_label: str, values: dict[str, float],
                   controller: ControllerOverrides | None = None) -> str:
    """The settings tables without their comment lines, [scheduling] set up for the heuristic,
    the [controller.*] keys of ``controller`` set."""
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
        elif controller is not None:
            body = controller.apply(s.key, body)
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
    by_volume = isinstance(demand, PortDay) and demand.teu_per_day is not None
    if by_volume and requests is not None:
        problems.append(f"requests = {requests!r} and teu_per_day = {demand.teu_per_day:g}: expected one of them "
                        "(--requests or --teu-per-day; the daily volume sets the request count)")
    checks = [("vessels", vessels, 1), ("seed", seed, 0)] + ([] if by_volume else [("requests", requests, 1)])
    for key, v, lo in checks:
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
    if isinstance(demand, PortDay):
        found = demand.problems(list(scn.berths), capacity, _min_window_s(scn), _berth_names(scn))
        problems += [f"{path}: {p}" if "port file" in p else p for p in found]
        if problems:
            raise WaterborneError("cannot generate a port scenario:\n" + "\n".join(f"  - {p}" for p in problems))
        return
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


def generate_port_scenario(port_file: str | Path, vessels: int, requests: int | None, horizon_s: float, seed: int,
                           demand: DemandMix | PortDay | None = None, *, scheduling: SchedulingOverrides | None = None,
                           controller: ControllerOverrides | None = None,
                           name: str | None = None, port_label: str | None = None, out_label: str | None = None) -> str:
    """The TOML text of the port of ``port_file`` with ``vessels`` vessels and ``requests`` requests.

    Parameters
    ----------
    port_file
        Any scenario file with ``[[berths]]`` (at least two), ``[[lanes]]`` and ``[scheduling]``.
    vessels, requests
        Fleet size and number of requests, each >= 1 (``requests`` None with a :class:`PortDay`
        of a ``teu_per_day``: the daily volume sets the count).
    horizon_s
        Scheduling horizon (s): releases lie in its first ``demand.release_fraction`` (a port
        day: all of it); the file simulates ``horizon_s + SIMULATION_TAIL_S`` (a port day:
        plus the longest window, ``window_s[1]``).
    seed
        Seeds the draws and is the file's ``meta.seed`` (>= 0).
    demand
        The :class:`DemandMix` (default: uniform pairs, 1 or 2 TEU), or a :class:`PortDay`:
        the port-day demand model (terminal-weighted pairs, sizes 1..Q, announcements).
    scheduling
        :class:`SchedulingOverrides` (default: the heuristic's cap by :func:`heuristic_time_cap`,
        w_max and d_max of the port file).
    controller
        :class:`ControllerOverrides` (default: the port file's [controller.*] keys).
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
    controller = controller or ControllerOverrides()
    bad = controller.problems()
    if bad:
        raise WaterborneError("; ".join(bad))
    scn = load_scenario(path)
    text = path.read_text(encoding="utf-8")
    sections = _sections(text)
    _check_inputs(path, scn, sections, (vessels, requests, horizon_s, seed), demand, scheduling)
    day = demand if isinstance(demand, PortDay) else None
    by_volume = day is not None and day.teu_per_day is not None
    if by_volume:
        requests = day.request_count(horizon_s, float(scn.scheduling.capacity_teu))
    port_label = port_label or path.as_posix()
    name = name or (Path(out_label).stem if out_label else f"{scn.name}_{vessels}v_{requests}r")
    count = "" if by_volume else f" --requests {requests}"
    cmd = f"waterborne make-port {port_label} --vessels {vessels}{count} --horizon {_num(horizon_s)} --seed {seed}"
    cmd += demand.cli_flags() + scheduling.cli_flags() + controller.cli_flags()
    if out_label is None or Path(out_label).stem != name:
        cmd += f" --name {name}"
    cmd += f" --out {out_label or 'FILE'}"
    header = [
        f"# Generated by `{cmd}`;",
        "# do not edit by hand (add --overwrite to regenerate it in place).",
        f"# The port of {port_label} (berths, lanes, vessel type, limits; its settings without comments)",
        f"# with {vessels} vessels and {requests} requests beyond the thesis's Table 7.1, drawn as docs/port_generator.md says:",
        *(f"# {line}" for line in (demand.describe(horizon_s) if day is None else
                                    day.describe(horizon_s, float(scn.scheduling.capacity_teu), requests))),
        "# The initial schedule comes from the heuristic; the closed loop re-solves (7.34)-(7.42) every step and",
        "# realtime_order_window_s fixes the berth orders of stays far apart in time (docs/scheduling.md).",
    ]
    meta = ["[meta]", f'name = "{name}"',
            f'description = "{scn.name} port, {vessels} vessels, {requests} requests over {_num(horizon_s)} s (generated)"',
            f"seed = {seed}", f"duration_s = {_num(horizon_s + (0.0 if day is None else day.window_s[1]) + SIMULATION_TAIL_S)}",
            _sampling_line(scn, text), ""]
    port = "".join(s.text for s in sections if s.root in PORT_SECTIONS).rstrip("\n") + "\n\n"
    settings = _settings_text([s for s in sections if s.root not in PORT_SECTIONS + REGENERATED_SECTIONS], port_label,
                              scheduling.values(requests), controller)
    rng = np.random.default_rng(seed)
    draws = _request_lines(scn, requests, horizon_s, rng, demand) if day is None else _port_day_lines(scn, requests, horizon_s, rng, day)
    body = "\n".join(_vessel_lines(scn, vessels)) + "\n\n" + "\n".join(draws)
    out = "\n".join(header + meta) + "\n" + port + body + "\n\n" + settings + _holding_text(scn, vessels, sections)
    _check_output(out, out_label or f"<{name}>")
    return out


def _holding_text(scn: Scenario, vessels: int, sections: list[_Section]) -> str:
    """A ``[berth_zones]`` table with enough holding points per berth for the start layout (one vessel
    moored at each berth, the others of that berth at its holding points: ceil(V / B) - 1) and
    ``HOLDING_SPARE`` more for vessels that wait for a held zone, where the port file's are too few;
    "" otherwise (the file is then as before). A port file with its own ``[berth_zones]`` table keeps
    it (the generator refuses nothing there: the run's start layout says what is missing)."""
    start = -(-vessels // len(scn.berths)) - 1
    need = start + HOLDING_SPARE
    if need <= scn.berth_zones.holding_points or any(s.root == "berth_zones" for s in sections):
        return ""
    return (f"\n# {vessels} vessels on {len(scn.berths)} berths: up to {start + 1} start at one berth, one moored and the others at\n"
            f"# its holding points, and {HOLDING_SPARE} more for vessels waiting for a zone (docs/berth_zones.md)\n"
            f"[berth_zones]\nholding_points = {need}\n")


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

"""The simulation harness: the nonlinear plant stepped under any :class:`Controller`.

Per control step k (t = k·Ts):
  1. the controller reads the measured states and returns τ(k) for every vessel;
  2. the environmental force b(k) is drawn once for the whole port (3.6) — the mean
     when the scenario's environment is deterministic;
  3. each vessel's plant integrates (3.10) with τ(k) saturated at the actuator box (3.3)
     (actuators cannot exceed their limits; a commanded τ outside the box is counted as a
     constraint violation in the metrics);
  4. one row per vessel is logged.

Non-cooperative traffic (``[[traffic]]``, :mod:`waterborne.sim.traffic`) is stepped beside the
AGVs: before the controller's step a controller with ``observe_traffic`` is handed what is
observed of it; each traffic vessel on the water logs a row too. The ``kind`` column tells
the rows apart: "agv" for a waterborne AGV, "traffic" for a traffic vessel (its inputs and
controller columns empty).

The run ends when every vessel is done or at the scenario's duration.
"""

from __future__ import annotations

import contextvars
import sys
import time
from collections.abc import Mapping
from contextlib import contextmanager
from dataclasses import dataclass, field
from typing import Callable, Iterator, Protocol

import numpy as np

from waterborne.control.base import Controller, ControlOutput
from waterborne.sim.table import TEXT_COLUMNS, ResultsTable, Rows3
from waterborne.sim.traffic import TrafficPlant
from waterborne.vessel.integrate import Integrator
from waterborne.vessel.model import INPUT_NAMES, NU, STATE_NAMES

BASE_COLUMNS = ("t_s", "vessel", "kind") + STATE_NAMES + INPUT_NAMES + ("env_force_N",)


#: the harness samples its process's resident memory every this many simulated seconds
MEMORY_SAMPLE_S = 3600.0


def peak_memory_mb(children: bool = False) -> float:
    """Peak resident memory (MB, ``ru_maxrss``) of this process, or of its largest child process."""
    import resource

    rss = resource.getrusage(resource.RUSAGE_CHILDREN if children else resource.RUSAGE_SELF).ru_maxrss
    return rss / 2**20 if sys.platform == "darwin" else rss / 1024.0  # bytes on macOS, KiB elsewhere


def resident_memory_mb() -> float:
    """The process's resident memory now (MB): /proc/self/statm where there is one (Linux), else
    the peak so far (:func:`peak_memory_mb`), which can only be an upper bound of it."""
    try:
        with open("/proc/self/statm", encoding="ascii") as f:
            pages = int(f.read().split()[1])
        import os

        return pages * os.sysconf("SC_PAGE_SIZE") / 2**20
    except (OSError, ValueError, IndexError, AttributeError):
        return peak_memory_mb()


@dataclass
class SimResult:
    """Everything a run produced: the tidy table, events, timings.

    ``columns`` is the results table: a :class:`~waterborne.sim.table.ResultsTable` (numpy
    chunks) from :func:`simulate`, or any mapping column -> sequence (tests build one from
    lists); ``columns[name]`` is a sequence either way.
    """

    scenario: object
    controller: str
    sampling_time_s: float
    columns: Mapping = field(default_factory=dict)
    events: list[tuple[float, str]] = field(default_factory=list)
    step_times_ms: list[float] = field(default_factory=list)
    #: wall time of each whole step (controller, plant, logging, streaming), ms
    step_wall_ms: list[float] = field(default_factory=list)
    #: (simulated time s, resident memory MB) at the start and every simulated hour
    #: (:data:`MEMORY_SAMPLE_S`): whether a long run's memory stays bounded
    memory_mb: list[tuple[float, float]] = field(default_factory=list)
    wall_time_s: float = 0.0
    steps: int = 0
    arrival_time_s: dict[str, float | None] = field(default_factory=dict)
    commanded_tau: dict[str, list] = field(default_factory=dict)
    #: where the table was streamed to while the run went on (``results.parquet``), None when not
    results_file: object = None

    def table(self) -> dict[str, np.ndarray]:
        """Columns as numpy arrays (``vessel`` as an object array)."""
        if isinstance(self.columns, ResultsTable):
            return {k: self.columns[k] for k in self.columns}
        out = {}
        for k, v in self.columns.items():
            out[k] = np.asarray(v, dtype=object if k in TEXT_COLUMNS else float)
        return out

    def _rows_of(self, vid: str) -> np.ndarray:
        """Row indices of vessel ``vid`` (cached per table size: a finished run's table does not change)."""
        cols = self.columns
        n = len(cols["t_s"]) if "t_s" in cols else 0
        cache = self.__dict__.setdefault("_row_index", {})
        if cache.get("_n") != n:
            cache.clear()
            cache["_n"] = n
            if isinstance(cols, ResultsTable):
                codes = cols.codes("vessel")
                cats = cols.categories("vessel")
                order = np.argsort(codes, kind="stable")
                bounds = np.searchsorted(codes[order], np.arange(len(cats) + 1))
                cache.update({c: order[bounds[i]:bounds[i + 1]] for i, c in enumerate(cats)})
            else:
                vessel = np.asarray(cols.get("vessel", []), dtype=object)
                for c in dict.fromkeys(vessel.tolist()):
                    cache[c] = np.flatnonzero(vessel == c)
        return cache.get(vid, np.zeros(0, dtype=np.intp))

    def vessel(self, vid: str) -> dict[str, np.ndarray]:
        """The rows of one vessel, as float columns in time order."""
        rows = self._rows_of(vid)
        if isinstance(self.columns, ResultsTable):
            return {k: self.columns[k][rows] for k in self.columns if k not in TEXT_COLUMNS}
        tab = self.table()
        return {k: v[rows].astype(float) for k, v in tab.items() if k not in TEXT_COLUMNS}

    def traffic_ids(self) -> list[str]:
        """Ids of the traffic vessels logged (rows of kind "traffic"), in first-seen order."""
        ids: dict[str, None] = {}
        for vid, kind in zip(self.columns.get("vessel", []), self.columns.get("kind", [])):
            if kind == "traffic":
                ids.setdefault(vid, None)
        return list(ids)

    @property
    def recoveries(self) -> int:
        return sum(1 for _, e in self.events if e.lower().startswith("recovery"))


class PlainProgress:
    """Progress for a log file or pipe: one plain line per tenth of the run, no ``\\r``.

    The same ``update``/``set_postfix_str``/``close``/``n`` interface as the tqdm bar it
    stands in for; the postfix (requests done, non-performance) ends each line.
    """

    def __init__(self, total: float, desc: str, stream=None, parts: int = 10):
        self.total, self.desc, self.parts, self.n = float(total), desc, parts, 0
        self.stream = stream if stream is not None else sys.stderr
        self._shown = 0
        self._t0 = time.perf_counter()
        self.postfix = ""

    def set_postfix_str(self, s: str, refresh: bool = True) -> None:
        self.postfix = s

    def update(self, k: float) -> None:
        self.n += k
        if self.total <= 0:
            return
        part = min(self.parts, int(self.n * self.parts / self.total + 1e-9))
        if part > self._shown:
            self._shown = part
            tail = f", {self.postfix}" if self.postfix else ""
            print(f"{self.desc}: {100 * part // self.parts} % ({self.n:.0f} of {self.total:.0f} simulated s, "
                  f"{time.perf_counter() - self._t0:.1f} s wall{tail})", file=self.stream, flush=True)

    def close(self) -> None:
        pass


def _log_traffic(table: ResultsTable, traffic: TrafficPlant, t: float, b: float) -> None:
    """One row per traffic vessel on the water at t (kind "traffic"; no inputs, no controller columns)."""
    for tv in traffic.vessels:
        if not traffic.present(tv, t):
            continue
        x = traffic.state(tv, t)
        row = {"t_s": t, "vessel": tv.id, "kind": "traffic"}
        for i, name in enumerate(STATE_NAMES):
            row[name] = float(x[i])
        row["env_force_N"] = b
        table.append(row)  # inputs and controller columns stay NaN


def progress_bar(total: float, desc: str):
    """A tqdm bar on a terminal, :class:`PlainProgress` lines when stderr is a file or pipe."""
    isatty = getattr(sys.stderr, "isatty", None)  # stderr may be replaced by any file-like object
    if isatty is not None and isatty():
        from tqdm import tqdm

        return tqdm(total=total, unit="sim s", delay=2.0, desc=desc, leave=False)
    return PlainProgress(total, desc)


def progress_text(info: dict) -> str:
    """The bar's postfix from a controller's ``progress_info()``: requests done, non-performance so far."""
    parts = []
    if "requests_done" in info and "requests" in info:
        parts.append(f"requests {info['requests_done']}/{info['requests']}")
    if info.get("non_performance") is not None:
        parts.append(f"non-performance {100 * float(info['non_performance']):.1f} %")
    return ", ".join(parts)


#: wall seconds between two refreshes of the bar's postfix (``progress_info`` walks the requests)
PROGRESS_INFO_EVERY_S = 0.5


class ResultsSink(Protocol):
    """Where a run's table goes while it runs (:func:`stream_results`): each closed chunk, then
    ``close`` once, ``complete`` False when the run stopped early (an exception, Ctrl-C), with the
    simulated time of the last step whose rows are all in the table."""

    def write(self, table: ResultsTable, chunk) -> None: ...

    def close(self, table: ResultsTable, complete: bool, t_s: float | None) -> object: ...


#: factory(scenario, controller, vessel ids, steps) -> a sink or None, set by :func:`stream_results`
_SINK_FACTORY: contextvars.ContextVar = contextvars.ContextVar("waterborne_results_sink", default=None)


@contextmanager
def stream_results(factory: Callable[..., ResultsSink | None]) -> Iterator[None]:
    """Every :func:`simulate` in the body asks ``factory(scenario, controller, ids, n_steps)`` for a
    sink and streams its table there (the jobs layer writes ``results.parquet`` this way without
    the loops in between knowing)."""
    token = _SINK_FACTORY.set(factory)
    try:
        yield
    finally:
        _SINK_FACTORY.reset(token)


def simulate(
    scenario,
    controller: Controller,
    *,
    duration_s: float | None = None,
    progress: bool = False,
    mass_fn: Callable[[float, str], float] | None = None,
    on_step: Callable[[float, dict[str, np.ndarray], ControlOutput], None] | None = None,
    sink: ResultsSink | None = None,
) -> SimResult:
    """Run ``controller`` on ``scenario``'s plant; see the module docstring for the cadence.

    ``mass_fn(t, vessel)`` gives the vessel's total mass (cargo, (7.47)); ``on_step`` is
    called after every step with the states before the step and the controller output.
    ``sink`` (or the one :func:`stream_results` provides) receives the table chunk by chunk;
    it is closed however the run ends, as partial when it did not end normally.
    """
    ts = float(scenario.sampling_time_s)
    ids = [v.id for v in scenario.vessels]
    end = float(scenario.duration_s if duration_s is None else duration_s)
    n_steps = int(np.ceil(end / ts - 1e-9))
    if sink is None and _SINK_FACTORY.get() is not None:
        sink = _SINK_FACTORY.get()(scenario, controller, ids, n_steps)
    # any object with reset/step is driven (tests pass small stubs); the protocol's name when it has one
    res = SimResult(scenario=scenario, controller=getattr(controller, "name", type(controller).__name__), sampling_time_s=ts)
    res.arrival_time_s = {vid: None for vid in ids}
    res.commanded_tau = {vid: Rows3() for vid in ids}
    table = ResultsTable(BASE_COLUMNS, sink=None if sink is None else sink.write)
    res.columns = table
    state = {"k": 0, "t_done": None}
    t_wall0 = time.perf_counter()
    complete = False
    try:
        _run_steps(scenario, controller, res, table, n_steps, end, progress, mass_fn, on_step, state)
        complete = True
    finally:
        if not complete:
            table.drop_open_step()  # the rows of a step cut short
        table.finish()
        if sink is not None:
            res.results_file = sink.close(table, complete, state["t_done"])
    res.steps = state["k"] + 1 if n_steps else 0
    res.wall_time_s = time.perf_counter() - t_wall0
    return res


def _run_steps(scenario, controller, res: SimResult, table: ResultsTable, n_steps: int, end: float, progress: bool,
               mass_fn, on_step, state: dict) -> None:
    """The step loop of :func:`simulate` (the module docstring's cadence); ``state`` keeps the step
    index ``k`` and ``t_done``, the time of the last step logged whole."""
    ts = float(scenario.sampling_time_s)
    vt = scenario.vessel_type
    env = scenario.environment
    rng = np.random.default_rng(scenario.seed)
    ids = list(res.arrival_time_s)
    plants = {vid: Integrator(vt.params, env, ts) for vid in ids}
    states = {v.id: np.asarray(v.initial_state, dtype=float).copy() for v in scenario.vessels}
    base = frozenset(BASE_COLUMNS)
    controller.reset(scenario, ids)
    traffic = TrafficPlant(scenario) if getattr(scenario, "traffic", None) is not None and scenario.traffic.vessels else None
    observe = getattr(controller, "observe_traffic", None)
    info = getattr(controller, "progress_info", None)
    bar = progress_bar(round(n_steps * ts), res.controller) if progress else None
    t_info = -np.inf
    try:
        for k in range(n_steps):
            state["k"] = k
            t = k * ts
            w0 = time.perf_counter()
            if traffic is not None and observe is not None:
                observe(t, traffic.observe(t))
            if t >= len(res.memory_mb) * MEMORY_SAMPLE_S:
                res.memory_mb.append((t, resident_memory_mb()))
            c0 = time.perf_counter()
            out = controller.step(t, {vid: s.copy() for vid, s in states.items()})
            res.step_times_ms.append((time.perf_counter() - c0) * 1e3)
            for e in out.events:
                res.events.append((t, e))
            b = float(env.sample_force(rng))
            for vid in ids:
                tau_cmd = np.asarray(out.tau.get(vid, np.zeros(NU)), dtype=float).reshape(NU)
                res.commanded_tau[vid].append(tau_cmd)
                tau = np.clip(tau_cmd, vt.limits.tau_min, vt.limits.tau_max)
                x = states[vid]
                row = {"t_s": t, "vessel": vid, "kind": "agv"}
                for i, name in enumerate(STATE_NAMES):
                    row[name] = float(x[i])
                for i, name in enumerate(INPUT_NAMES):
                    row[name] = float(tau[i])
                row["env_force_N"] = b
                for key, v in out.log.get(vid, {}).items():
                    if key not in base:  # a controller cannot overwrite a column of the plant's
                        row[key] = float(v)
                table.append(row)
                mass = None if mass_fn is None else mass_fn(t, vid)
                states[vid] = plants[vid].step(x, tau, b=b, mass=mass)
                if out.done.get(vid) and res.arrival_time_s[vid] is None:
                    res.arrival_time_s[vid] = t
            if traffic is not None:
                _log_traffic(table, traffic, t, b)
                traffic.step(t)
            table.end_step()
            state["t_done"] = t
            res.step_wall_ms.append((time.perf_counter() - w0) * 1e3)
            if on_step is not None:
                on_step(t, states, out)
            if bar is not None:
                if info is not None and time.perf_counter() - t_info >= PROGRESS_INFO_EVERY_S:
                    t_info = time.perf_counter()
                    bar.set_postfix_str(progress_text(info(t)), refresh=False)
                bar.update(round((k + 1) * ts) - bar.n)
            # every vessel arrived and is done now (an ITT vessel that finished may be given new work
            # when a request is announced, docs/online.md: the run goes on until it is done again)
            if ids and all(res.arrival_time_s[v] is not None and out.done.get(v) for v in ids):
                break
    finally:
        if bar is not None:
            bar.close()

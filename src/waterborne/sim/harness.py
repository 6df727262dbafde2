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

import sys
import time
from dataclasses import dataclass, field
from typing import Callable

import numpy as np

from waterborne.control.base import Controller, ControlOutput
from waterborne.sim.traffic import TrafficPlant
from waterborne.vessel.integrate import Integrator
from waterborne.vessel.model import INPUT_NAMES, NU, STATE_NAMES

BASE_COLUMNS = ("t_s", "vessel", "kind") + STATE_NAMES + INPUT_NAMES + ("env_force_N",)
#: the results table's text columns (the others are floats)
TEXT_COLUMNS = ("vessel", "kind")


@dataclass
class SimResult:
    """Everything a run produced: the tidy table, events, timings."""

    scenario: object
    controller: str
    sampling_time_s: float
    columns: dict[str, list] = field(default_factory=dict)
    events: list[tuple[float, str]] = field(default_factory=list)
    step_times_ms: list[float] = field(default_factory=list)
    wall_time_s: float = 0.0
    steps: int = 0
    arrival_time_s: dict[str, float | None] = field(default_factory=dict)
    commanded_tau: dict[str, list] = field(default_factory=dict)

    def table(self) -> dict[str, np.ndarray]:
        """Columns as numpy arrays (``vessel`` as an object array)."""
        out = {}
        for k, v in self.columns.items():
            out[k] = np.asarray(v, dtype=object if k in TEXT_COLUMNS else float)
        return out

    def vessel(self, vid: str) -> dict[str, np.ndarray]:
        """The rows of one vessel, as float columns in time order."""
        tab = self.table()
        mask = tab["vessel"] == vid
        return {k: v[mask].astype(float) for k, v in tab.items() if k not in TEXT_COLUMNS}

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

    The same ``update``/``close``/``n`` interface as the tqdm bar it stands in for.
    """

    def __init__(self, total: float, desc: str, stream=None, parts: int = 10):
        self.total, self.desc, self.parts, self.n = float(total), desc, parts, 0
        self.stream = stream if stream is not None else sys.stderr
        self._shown = 0
        self._t0 = time.perf_counter()

    def update(self, k: float) -> None:
        self.n += k
        if self.total <= 0:
            return
        part = min(self.parts, int(self.n * self.parts / self.total + 1e-9))
        if part > self._shown:
            self._shown = part
            print(f"{self.desc}: {100 * part // self.parts} % ({self.n:.0f} of {self.total:.0f} simulated s, "
                  f"{time.perf_counter() - self._t0:.1f} s wall)", file=self.stream, flush=True)

    def close(self) -> None:
        pass


def _log_traffic(cols: dict[str, list], extra_keys: list[str], traffic: TrafficPlant, t: float, b: float) -> int:
    """One row per traffic vessel on the water at t (kind "traffic"; no inputs, no controller columns)."""
    for tv in traffic.vessels:
        if not traffic.present(tv, t):
            continue
        x = traffic.state(tv, t)
        cols["t_s"].append(t)
        cols["vessel"].append(tv.id)
        cols["kind"].append("traffic")
        for i, name in enumerate(STATE_NAMES):
            cols[name].append(float(x[i]))
        for name in INPUT_NAMES:
            cols[name].append(np.nan)
        cols["env_force_N"].append(b)
        for key in extra_keys:
            cols[key].append(np.nan)
    return len(cols["t_s"])


def progress_bar(total: float, desc: str):
    """A tqdm bar on a terminal, :class:`PlainProgress` lines when stderr is a file or pipe."""
    isatty = getattr(sys.stderr, "isatty", None)  # stderr may be replaced by any file-like object
    if isatty is not None and isatty():
        from tqdm import tqdm

        return tqdm(total=total, unit="sim s", delay=2.0, desc=desc, leave=False)
    return PlainProgress(total, desc)


def simulate(
    scenario,
    controller: Controller,
    *,
    duration_s: float | None = None,
    progress: bool = False,
    mass_fn: Callable[[float, str], float] | None = None,
    on_step: Callable[[float, dict[str, np.ndarray], ControlOutput], None] | None = None,
) -> SimResult:
    """Run ``controller`` on ``scenario``'s plant; see the module docstring for the cadence.

    ``mass_fn(t, vessel)`` gives the vessel's total mass (cargo, (7.47)); ``on_step`` is
    called after every step with the states before the step and the controller output.
    """
    ts = float(scenario.sampling_time_s)
    vt = scenario.vessel_type
    env = scenario.environment
    rng = np.random.default_rng(scenario.seed)
    ids = [v.id for v in scenario.vessels]
    plants = {vid: Integrator(vt.params, env, ts) for vid in ids}
    states = {v.id: np.asarray(v.initial_state, dtype=float).copy() for v in scenario.vessels}
    end = float(scenario.duration_s if duration_s is None else duration_s)
    n_steps = int(np.ceil(end / ts - 1e-9))

    # any object with reset/step is driven (tests pass small stubs); the protocol's name when it has one
    res = SimResult(scenario=scenario, controller=getattr(controller, "name", type(controller).__name__), sampling_time_s=ts)
    res.arrival_time_s = {vid: None for vid in ids}
    res.commanded_tau = {vid: [] for vid in ids}
    cols: dict[str, list] = {c: [] for c in BASE_COLUMNS}
    extra_keys: list[str] = []

    controller.reset(scenario, ids)
    traffic = TrafficPlant(scenario) if getattr(scenario, "traffic", None) is not None and scenario.traffic.vessels else None
    observe = getattr(controller, "observe_traffic", None)
    bar = progress_bar(round(n_steps * ts), res.controller) if progress else None
    t_wall0 = time.perf_counter()
    k = 0
    try:
        for k in range(n_steps):
            t = k * ts
            if traffic is not None and observe is not None:
                observe(t, traffic.observe(t))
            c0 = time.perf_counter()
            out = controller.step(t, {vid: s.copy() for vid, s in states.items()})
            res.step_times_ms.append((time.perf_counter() - c0) * 1e3)
            for e in out.events:
                res.events.append((t, e))
            b = env.sample_force(rng)
            n_rows = len(cols["t_s"])
            for vid in ids:
                tau_cmd = np.asarray(out.tau.get(vid, np.zeros(NU)), dtype=float).reshape(NU)
                res.commanded_tau[vid].append(tau_cmd)
                tau = np.clip(tau_cmd, vt.limits.tau_min, vt.limits.tau_max)
                x = states[vid]
                cols["t_s"].append(t)
                cols["vessel"].append(vid)
                cols["kind"].append("agv")
                for i, name in enumerate(STATE_NAMES):
                    cols[name].append(float(x[i]))
                for i, name in enumerate(INPUT_NAMES):
                    cols[name].append(float(tau[i]))
                cols["env_force_N"].append(float(b))
                row_log = out.log.get(vid, {})
                for key in row_log:
                    if key not in cols:
                        cols[key] = [np.nan] * n_rows
                        extra_keys.append(key)
                for key in extra_keys:
                    cols[key].append(float(row_log.get(key, np.nan)))
                n_rows += 1
                mass = None if mass_fn is None else mass_fn(t, vid)
                states[vid] = plants[vid].step(x, tau, b=b, mass=mass)
                if out.done.get(vid) and res.arrival_time_s[vid] is None:
                    res.arrival_time_s[vid] = t
            if traffic is not None:
                n_rows = _log_traffic(cols, extra_keys, traffic, t, float(b))
                traffic.step(t)
            if on_step is not None:
                on_step(t, states, out)
            if bar is not None:
                bar.update(round((k + 1) * ts) - bar.n)
            # every vessel arrived and is done now (an ITT vessel that finished may be given new work
            # when a request is announced, docs/online.md: the run goes on until it is done again)
            if ids and all(res.arrival_time_s[v] is not None and out.done.get(v) for v in ids):
                break
    finally:
        if bar is not None:
            bar.close()
    res.steps = k + 1 if n_steps else 0
    res.wall_time_s = time.perf_counter() - t_wall0
    res.columns = cols
    return res

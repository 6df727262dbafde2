"""Input replay: apply a recorded force table to the plant, for model validation.

Users replay basin or sea-trial inputs through the plant and compare the simulated
track with the measured one. The table is a CSV file with the columns ``t_s, tau_u_N,
tau_v_N, tau_r_Nm`` and optionally ``vessel`` (rows without it apply to every vessel).

* **Frames**: the project's body frame (:mod:`waterborne.vessel.frames`): τ_u forward,
  τ_v to port, τ_r counter-clockwise. NED data (τ_Y to starboard, τ_N clockwise) must be
  mapped first: τ_v = −τ_Y, τ_r = −τ_N (:func:`~waterborne.vessel.frames.tau_from_ned`).
* **Scale**: full scale SI by default; ``[replay] scale = "model"`` reads the table at
  model scale (seconds, N, N·m of the basin) and converts time, force and moment through
  the scenario's :class:`~waterborne.vessel.scaling.FroudeScale`.
* **Matching rows to steps**: the plant holds each step's force over [t_j, t_j + T_s)
  (zero-order hold, (3.10)). Each row takes effect at the control step *nearest* its time,
  j = floor(t_s / T_s + ½) (a row exactly half way goes to the later step), so rounded
  time stamps do not delay rows by a step; when several rows fall on one step, the one
  nearest the step time is used. From then on it holds until a later row takes effect;
  before the first row the force is zero.
* **Second-order accuracy**: holding the value at t_j approximates a continuous record
  τ(t) to first order in T_s; holding τ(t_j + T_s/2), the record sampled at the half
  steps, is second-order accurate. So resample a continuous record at (j + ½)·T_s and
  stamp each value with t_j = j·T_s, the step it applies from.
* **After the last row** its force is held to the end of the run (``duration_s``), and an
  event says so once per vessel at the first step past the table.
* A replay has no destination: it never reports an arrival (``arrival_time_s`` null).
"""

from __future__ import annotations

import csv
import math
from pathlib import Path

import numpy as np

from waterborne.control.base import ControlOutput
from waterborne.errors import WaterborneError

REQUIRED = ("t_s", "tau_u_N", "tau_v_N", "tau_r_Nm")


def read_force_table(path: str | Path) -> dict[str | None, tuple[np.ndarray, np.ndarray]]:
    """Parse the CSV into {vessel or None: (times (n,), forces (n, 3))}, validating every row."""
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except OSError as exc:
        raise WaterborneError(f"{path}: cannot read the force table ({exc.strerror})") from None
    reader = csv.DictReader(text.splitlines())
    header = reader.fieldnames or []
    missing = [c for c in REQUIRED if c not in header]
    if missing:
        raise WaterborneError(f"{path}: missing column(s) {', '.join(missing)}; expected {', '.join(REQUIRED)} (and optionally vessel)")
    rows: dict[str | None, list[tuple[float, list[float]]]] = {}
    for lineno, row in enumerate(reader, start=2):
        try:
            vals = [float(row[c]) for c in REQUIRED]
        except (TypeError, ValueError):
            raise WaterborneError(f"{path}, line {lineno}: expected numbers in {', '.join(REQUIRED)}, got {[row.get(c) for c in REQUIRED]}") from None
        if not all(math.isfinite(v) for v in vals):
            raise WaterborneError(f"{path}, line {lineno}: NaN or infinite value in {', '.join(REQUIRED)}")
        key = (row.get("vessel") or None) if "vessel" in header else None
        series = rows.setdefault(key, [])
        if series and vals[0] <= series[-1][0]:
            raise WaterborneError(f"{path}, line {lineno}: t_s must increase (got {vals[0]} after {series[-1][0]})")
        series.append((vals[0], vals[1:]))
    if not rows:
        raise WaterborneError(f"{path}: the force table has no rows")
    return {k: (np.array([r[0] for r in v]), np.array([r[1] for r in v])) for k, v in rows.items()}


def force_table_to_full(table: dict, scale) -> dict:
    """A model-scale force table converted to full scale through ``scale`` (a FroudeScale).

    Times scale as "time", τ_u and τ_v as "force", τ_r as "moment".
    """
    f = np.array([scale.factor("force"), scale.factor("force"), scale.factor("moment")])
    return {k: (np.asarray(t, float) * scale.factor("time"), np.asarray(F, float) * f) for k, (t, F) in table.items()}


def rows_to_steps(times: np.ndarray, forces: np.ndarray, ts: float) -> tuple[np.ndarray, np.ndarray]:
    """The step each row takes effect at and its force: (steps (m,) increasing, forces (m, 3)).

    Row k takes effect at j_k = floor(t_k / T_s + 1/2), the nearest step (ties to the later
    one); of several rows on one step the one nearest j·T_s is kept (the first on a tie).
    """
    times = np.asarray(times, dtype=float)
    steps = np.floor(times / ts + 0.5).astype(np.int64)
    keep_steps: list[int] = []
    keep_rows: list[int] = []
    for k, j in enumerate(steps):
        if keep_steps and keep_steps[-1] == j:
            best = keep_rows[-1]
            if abs(times[k] - j * ts) < abs(times[best] - j * ts):
                keep_rows[-1] = k
        else:
            keep_steps.append(int(j))
            keep_rows.append(k)
    return np.array(keep_steps, dtype=np.int64), np.asarray(forces, dtype=float)[keep_rows]


class ReplayController:
    """Zero-order-hold replay of a recorded force table (rules in the module docstring)."""

    name = "replay"

    def __init__(self, table_path: str | Path | None = None, scale: str | None = None):
        self.table_path = table_path
        self.scale = scale  # "full" | "model"; None: the scenario's [replay] scale

    def reset(self, scenario, vessel_ids: list[str]) -> None:
        path = self.table_path or scenario.replay_csv
        where = scenario.source or scenario.name
        if path is None:
            raise WaterborneError(f"{where}: replay.csv: the replay controller needs a force table; expected [replay] csv = FILE")
        scale = self.scale or scenario.replay_scale
        table = read_force_table(path)
        if scale == "model":
            table = force_table_to_full(table, scenario.scale)
        elif scale != "full":
            raise WaterborneError(f"{where}: replay.scale: expected 'full' or 'model', got {scale!r}")
        self.path = Path(path)
        self.ts = float(scenario.sampling_time_s)
        self.table = table
        self.steps = {k: (rows_to_steps(t, F, self.ts), float(t[-1])) for k, (t, F) in table.items()}
        self.ids = vessel_ids
        self._told: set[str] = set()

    def _series(self, vid):
        return self.steps.get(vid, self.steps.get(None))

    def step(self, t_s: float, states: dict[str, np.ndarray]) -> ControlOutput:
        out = ControlOutput(tau={})
        j = int(math.floor(t_s / self.ts + 0.5))
        for vid in states:
            series = self._series(vid)
            if series is None:
                out.tau[vid] = np.zeros(3)
                if vid not in self._told:
                    self._told.add(vid)
                    out.events.append(f"replay: {self.path.name} has no rows for vessel {vid}; zero force")
                continue
            (steps, forces), t_last = series
            k = int(np.searchsorted(steps, j, side="right")) - 1
            out.tau[vid] = np.zeros(3) if k < 0 else forces[k].copy()
            if j > steps[-1] and vid not in self._told:
                self._told.add(vid)
                out.events.append(
                    f"replay: {self.path.name} ends for vessel {vid} at t_s = {t_last:g} s (its last row); "
                    f"that row's force is held to the end of the run"
                )
        return out


def make_controller(scenario) -> ReplayController:
    """Factory of the registry (:mod:`waterborne.control.registry`): the scenario's ``[replay]`` table."""
    return ReplayController()

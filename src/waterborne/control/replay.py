"""Input replay: apply a recorded force table under zero-order hold.

Users replay basin or sea-trial inputs through the plant and compare the simulated
track with the measured one, to validate the model. The table is a CSV file with the
columns ``t_s, tau_u_N, tau_v_N, tau_r_Nm`` (full scale, SI) and optionally ``vessel``
(rows without it apply to every vessel). At time t the last row with t_s ≤ t holds;
before the first row the force is zero. A vessel is done after its last row.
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


class ReplayController:
    """Zero-order-hold replay of a recorded force table."""

    name = "replay"

    def __init__(self, table_path: str | Path | None = None):
        self.table_path = table_path

    def reset(self, scenario, vessel_ids: list[str]) -> None:
        path = self.table_path or getattr(scenario, "replay_csv", None)
        if path is None:
            raise WaterborneError(f"{getattr(scenario, 'source', scenario.name)}: the replay controller needs a force table (key replay_csv)")
        self.table = read_force_table(path)
        self.ids = vessel_ids

    def _series(self, vid):
        return self.table.get(vid, self.table.get(None))

    def step(self, t_s: float, states: dict[str, np.ndarray]) -> ControlOutput:
        out = ControlOutput(tau={})
        for vid in states:
            series = self._series(vid)
            if series is None:
                out.tau[vid], out.done[vid] = np.zeros(3), True
                continue
            times, forces = series
            k = int(np.searchsorted(times, t_s + 1e-9, side="right")) - 1
            out.tau[vid] = np.zeros(3) if k < 0 else forces[k].copy()
            out.done[vid] = t_s > times[-1]
        return out

"""Writing a run's outputs: the tidy results table (CSV), events, metrics.json — atomically."""

from __future__ import annotations

import csv
import io
from pathlib import Path

from waterborne.io import atomic_write_text, write_json

from .encounters import ENCOUNTER_COLUMNS, evaluate_encounters
from .metrics import run_metrics


def encounters_csv(records) -> str:
    """``encounters.csv``: one row per encounter (:data:`~waterborne.sim.encounters.ENCOUNTER_COLUMNS`)."""
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(ENCOUNTER_COLUMNS)
    for r in records:
        row = r.row()
        w.writerow(["" if row[c] is None else (str(row[c]).lower() if isinstance(row[c], bool) else _fmt(row[c])) for c in ENCOUNTER_COLUMNS])
    return buf.getvalue()


def table_csv(result) -> str:
    """The results table as CSV text: one row per vessel per control step."""
    cols = result.columns
    names = list(cols)
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(names)
    for i in range(len(cols["t_s"])):
        w.writerow([_fmt(cols[n][i]) for n in names])
    return buf.getvalue()


def _fmt(v):
    if isinstance(v, float):
        return "" if v != v else repr(v)
    return v


def write_run(result, out_dir: str | Path, extra_metrics: dict | None = None) -> dict:
    """Write ``results.csv``, ``events.json`` and ``metrics.json`` into ``out_dir``; return the metrics.

    With traffic, also ``traffic/encounters.csv`` (:mod:`waterborne.sim.encounters`).

    The results table is the folder's only CSV, so tools that look for "the" table find it.
    """
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    atomic_write_text(out / "results.csv", table_csv(result))
    write_json(out / "events.json", [{"t_s": float(t), "event": e} for t, e in result.events])
    metrics = run_metrics(result)
    traffic = getattr(result.scenario, "traffic", None)
    if traffic is not None and traffic.vessels:
        # traffic/encounters.csv: a subfolder, so that results.csv stays the folder's only CSV
        atomic_write_text(out / "traffic" / "encounters.csv", encounters_csv(evaluate_encounters(result)))
    if extra_metrics:
        metrics.update(extra_metrics)
    metrics["complete"] = True  # written only for a run that ended (an interrupted one writes nothing)
    write_json(out / "metrics.json", metrics)
    return metrics

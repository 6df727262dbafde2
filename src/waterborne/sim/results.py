"""Writing a run's outputs: the tidy results table (CSV or Parquet), events, metrics.json, atomically.

Two formats for the table (docs/outputs.md):

* ``results.csv``, written whole at the end (small runs; the format every earlier output has);
* ``results.parquet``, streamed while the run goes (:class:`ParquetSink`): each closed chunk of
  the :class:`~waterborne.sim.table.ResultsTable` is appended as one Parquet row group. The
  writer writes into a hidden ``.results.parquet.inprogress`` and renames it to
  ``results.parquet`` only once its footer is written, so a file of that name is always a
  valid Parquet file. A run that stops early (an exception, Ctrl-C) still closes the file,
  up to the last whole step, and writes ``results.partial.json`` beside it
  (``"complete": false``, the simulated time reached).
"""

from __future__ import annotations

import csv
import io
import json
import os
import threading
from pathlib import Path

from waterborne import interrupt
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
    """The results table as CSV text: one row per vessel per control step (floats by ``repr``, NaN empty)."""
    cols = result.columns
    names = list(cols)
    # Python values column by column (a numpy scalar would print as np.float64(...))
    values = [cols[n].tolist() if hasattr(cols[n], "tolist") else list(cols[n]) for n in names]
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(names)
    for row in zip(*values):
        w.writerow([_fmt(v) for v in row])
    return buf.getvalue()


def _fmt(v):
    if isinstance(v, float):
        return "" if v != v else repr(float(v))
    return "" if v is None else v


#: a run that may log more rows than this (steps x hulls, an upper bound known at its start) streams
#: its table to ``results.parquet`` under ``--format auto``; below it ``results.csv`` as before.
#: ch7_itt logs about 2,000 rows and ch7_busy_port about 15,000; a 6 h port day of 12 vessels about
#: 62,000 and a 24 h day of 30 vessels about 620,000 (Ts = 4.18 s)
PARQUET_MIN_ROWS = 50_000
#: the table formats of ``waterborne run --format``
TABLE_FORMATS = ("auto", "csv", "parquet")
#: file names inside a loop's folder
PARQUET_NAME, PARTIAL_NAME = "results.parquet", "results.partial.json"


def parquet_wanted(fmt: str, n_rows: int) -> bool:
    """Whether a table of at most ``n_rows`` rows is streamed to Parquet under ``--format fmt``."""
    if fmt not in TABLE_FORMATS:
        raise ValueError(f"table format {fmt!r}: expected one of {', '.join(TABLE_FORMATS)}")
    if fmt == "auto" and n_rows > PARQUET_MIN_ROWS:
        import importlib.util

        return importlib.util.find_spec("pyarrow") is not None  # (a core dependency; CSV where it is missing)
    return fmt == "parquet"


class ParquetSink:
    """Streams a :class:`~waterborne.sim.table.ResultsTable` into ``folder/results.parquet``, one row
    group per chunk (module docstring). A column that appears after the first row group (a
    controller that logs a key only from some phase on) rewrites the file from the table's chunks,
    which are all in memory, with the wider schema: rare (a few times early in a run), and then
    every row group has every column."""

    def __init__(self, folder, label: str = ""):
        import pyarrow  # noqa: F401 - fail at the start of a run, not at its first chunk

        self.folder = Path(folder)
        self.label = label
        self.path = self.folder / PARQUET_NAME
        self.tmp = self.folder / f".{PARQUET_NAME}.inprogress"
        self._writer = None
        self._names: list[str] = []
        self.rows = 0
        self.row_groups = 0
        self.t_s: float | None = None  # simulated time of the last row written
        self._lock = threading.Lock()
        self._remove = interrupt.on_hard_exit(self._hard_close)

    def _batch(self, table, chunk):
        import pyarrow as pa

        arrays = []
        for n in self._names:
            col = table.chunk_column(chunk, n)
            if n in table.text:
                arrays.append(pa.array(table.decode(n, col).tolist(), type=pa.string()))
            else:
                arrays.append(pa.array(col, type=pa.float64()))
        return pa.Table.from_arrays(arrays, names=self._names)

    def _open(self, table, names) -> None:
        import pyarrow as pa
        import pyarrow.parquet as pq

        self.folder.mkdir(parents=True, exist_ok=True)
        schema = pa.schema([(n, pa.string() if n in table.text else pa.float64()) for n in names])
        self._writer = pq.ParquetWriter(str(self.tmp), schema, compression="zstd")
        self._names = list(names)
        self.rows, self.row_groups, self.t_s = 0, 0, None

    def _write_chunk(self, table, chunk) -> None:
        self._writer.write_table(self._batch(table, chunk))
        self.rows += chunk.n
        self.row_groups += 1
        self.t_s = float(table.chunk_column(chunk, "t_s")[chunk.n - 1])

    def write(self, table, chunk) -> None:
        """Append ``chunk`` as one row group (the whole file again when its columns are new)."""
        with self._lock:
            if self._writer is not None and chunk.names == self._names:
                self._write_chunk(table, chunk)
                return
            if self._writer is not None:
                self._writer.close()
            self._open(table, chunk.names)
            for c in table.chunks:
                self._write_chunk(table, c)

    def close(self, table, complete: bool, t_s: float | None):
        """Finish the file (footer, renamed to ``results.parquet``); when not ``complete`` also
        ``results.partial.json``. Returns the file's path (None when nothing was logged)."""
        with self._lock:
            self._remove()
            if self._writer is None and table.chunks:
                self._open(table, table.chunks[-1].names)
                for c in table.chunks:
                    self._write_chunk(table, c)
            return self._finish(complete, t_s)

    def _finish(self, complete: bool, t_s: float | None):
        if self._writer is None:
            return None
        self._writer.close()
        self._writer = None
        os.replace(self.tmp, self.path)
        if not complete:
            write_json(self.folder / PARTIAL_NAME, self.partial_marker(t_s))
        return self.path

    def partial_marker(self, t_s: float | None) -> dict:
        """What ``results.partial.json`` says: not complete, up to which simulated time, how many rows."""
        return {"complete": False, "loop": self.label, "simulated_until_s": self.t_s if t_s is None else t_s,
                "rows": self.rows, "row_groups": self.row_groups, "file": PARQUET_NAME,
                "note": "the run stopped before its end; the table holds every row up to simulated_until_s"}

    def _hard_close(self) -> None:
        """The Ctrl-C watcher exits the process (:mod:`waterborne.interrupt`): close what was written
        (the row groups so far), or remove the unfinished file when the writer is busy."""
        if not self._lock.acquire(timeout=0.5):
            try:
                os.unlink(self.tmp)
            except OSError:
                pass
            return
        try:
            self._finish(False, None)
        finally:
            self._lock.release()


def read_partial(folder) -> dict | None:
    """``results.partial.json`` of a loop's folder, or None (its table is complete, or absent)."""
    try:
        return json.loads((Path(folder) / PARTIAL_NAME).read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return None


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

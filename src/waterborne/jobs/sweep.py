"""Parameter sweeps: one scenario file, many variants, one summary table that survives.

    waterborne sweep SCENARIO --set KEY=VALUES [--set ...] [--job simulate|run]
                     [--controller NAME] [--jobs N] [--engine local|ray [--address ADDR]]
                     [--out DIR] [--summary-only] [--resume]

``KEY`` is a dotted path into the scenario's TOML tables, with ``[i]`` for an entry of an
array of tables: ``environment.force_std_N``, ``meta.seed``, ``vessels[1].heading_deg``,
``scheduling.service_time_s``. ``VALUES`` is a comma list of TOML literals (``0,2.5e5``,
``true,false``, ``"ch7",other``: bare words are strings), an integer range ``a:b``
(inclusive) or ``a:b:n`` (n evenly spaced floats from a to b). Several ``--set`` options span
their Cartesian product. Every variant is validated by the scenario loader exactly like a
file, so a bad value is reported with the key the loader names; a variant that fails (bad
value, solver error) becomes a row with its ``error`` and the sweep goes on.

``--job simulate`` runs one controller (``waterborne simulate``), ``--job run`` the main job
(schedule, closed and open loop, ``waterborne run``). Each variant is a self-contained task
(the scenario text and its overrides, :mod:`waterborne.jobs.engines`) run by the local process
pool or by Ray; unless ``--summary-only`` it sends its output folder back as an archive,
unpacked to ``DIR/variants/NNN``.

What survives an interruption (:class:`SweepTable`): ``DIR/sweep.csv`` gets one complete line
per variant as it finishes (completion order while running, variant order at the end), the
Parquet copy ``DIR/sweep.parquet`` is rewritten atomically after each row (when pyarrow is
installed), and ``DIR/sweep.json`` holds the plan (scenario digest, axes, job) from the start.
``--resume`` checks the plan, keeps the rows that ran without an error and runs the others.
At the end ``sweep.json`` gets the rows and ``sweep.png`` each summary figure against the
first swept key; a sweep of ``meta.seed`` alone with ``--job run`` also draws the Monte Carlo
distributions (``montecarlo.png``, :mod:`waterborne.report.montecarlo`).
"""

from __future__ import annotations

import csv
import hashlib
import io
import itertools
import json
import math
import os
import re
import shutil
import sys
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable

from waterborne import interrupt
from waterborne.control.registry import check_controller
from waterborne.errors import WaterborneError
from waterborne.io import atomic_write_bytes, atomic_write_text, write_json
from waterborne.jobs.engines import Engine, VariantResult, VariantTask, make_engine, unpack_archive
from waterborne.jobs.folders import MARKER, OutputFolder
from waterborne.report import save_figure

JOBS = ("simulate", "run")
_SEGMENT = re.compile(r"^([A-Za-z_][A-Za-z0-9_\-]*)(?:\[(\d+)\])?$")


@dataclass(frozen=True)
class Axis:
    """One swept key and its values, in the order given."""

    key: str
    values: tuple

    @property
    def column(self) -> str:
        return self.key


def _literal(text: str, where: str) -> Any:
    """One TOML literal (number, boolean, quoted string, array); a bare word is a string."""
    text = text.strip()
    if not text:
        raise WaterborneError(f"{where}: empty value")
    try:
        return tomllib.loads(f"v = {text}")["v"]
    except tomllib.TOMLDecodeError:
        if re.fullmatch(r"[A-Za-z0-9_.\-]+", text):
            return text
        raise WaterborneError(f"{where}: {text!r} is not a TOML value (quote strings that contain spaces)") from None


def parse_axis(text: str) -> Axis:
    """``KEY=V1,V2,...`` | ``KEY=a:b`` (integers, inclusive) | ``KEY=a:b:n`` (n floats) → :class:`Axis`."""
    where = f"--set {text!r}"
    if "=" not in text:
        raise WaterborneError(f"{where}: expected KEY=VALUES, e.g. environment.force_std_N=0,1e5")
    key, _, spec = text.partition("=")
    key, spec = key.strip(), spec.strip()
    for seg in key.split("."):
        if not _SEGMENT.match(seg):
            raise WaterborneError(f"{where}: key {key!r}: expected dotted names with optional [index], e.g. vessels[0].heading_deg")
    if not spec:
        raise WaterborneError(f"{where}: no values after '='")
    if re.fullmatch(r"[^,\[\]\"']*:[^,\[\]\"']*(:[^,\[\]\"']*)?", spec):
        parts = spec.split(":")
        try:
            if len(parts) == 2:
                a, b = int(parts[0]), int(parts[1])
                if b < a:
                    raise ValueError
                values: tuple = tuple(range(a, b + 1))
            else:
                a, b, n = float(parts[0]), float(parts[1]), int(parts[2])
                if n < 1 or not (math.isfinite(a) and math.isfinite(b)):
                    raise ValueError
                values = tuple(float(f"{a + (b - a) * k / (n - 1):.12g}") for k in range(n)) if n > 1 else (a,)
        except ValueError:
            raise WaterborneError(f"{where}: range {spec!r}: expected a:b with integers a <= b, or a:b:n "
                                  "with numbers a, b and a count n >= 1") from None
    else:
        values = tuple(_literal(v, f"{where}: value {k + 1}") for k, v in enumerate(_split_values(spec)))
    return Axis(key, values)


def _split_values(spec: str) -> list[str]:
    """Split a comma list at top level (not inside brackets or quotes)."""
    out, depth, quote, cur = [], 0, None, []
    for ch in spec:
        if quote:
            quote = None if ch == quote else quote
        elif ch in "\"'":
            quote = ch
        elif ch == "[":
            depth += 1
        elif ch == "]":
            depth -= 1
        elif ch == "," and depth == 0:
            out.append("".join(cur))
            cur = []
            continue
        cur.append(ch)
    out.append("".join(cur))
    return out


def set_key(data: dict, key: str, value: Any, source: str = "scenario") -> None:
    """Set the dotted ``key`` of the parsed TOML ``data`` to ``value`` in place.

    Missing tables along the way are created (the loader then judges the key); an index into
    an array of tables must exist.
    """
    node: Any = data
    segs = key.split(".")
    for depth, seg in enumerate(segs):
        m = _SEGMENT.match(seg)
        if m is None:
            raise WaterborneError(f"{source}: key {key!r}: bad segment {seg!r}")
        name, idx = m.group(1), m.group(2)
        last = depth == len(segs) - 1
        if not isinstance(node, dict):
            raise WaterborneError(f"{source}: key {key!r}: {'.'.join(segs[:depth])!r} is not a table")
        if idx is None:
            if last:
                node[name] = value
                return
            node = node.setdefault(name, {})
            continue
        arr = node.get(name)
        i = int(idx)
        if not isinstance(arr, list) or i >= len(arr):
            n = len(arr) if isinstance(arr, list) else 0
            raise WaterborneError(f"{source}: key {key!r}: {name!r} has {n} entr{'y' if n == 1 else 'ies'}, no [{i}]")
        if last:
            arr[i] = value
            return
        node = arr[i]


def variants(axes: list[Axis]) -> list[dict[str, Any]]:
    """The Cartesian product of the axes' values, first axis slowest."""
    if not axes:
        return [{}]
    return [dict(zip((a.key for a in axes), combo)) for combo in itertools.product(*(a.values for a in axes))]



# ------------------------------------------------------------------ summaries (one row per variant)
#: columns that measure time, not the answer: they differ between runs, engines and workers
TIMING_COLUMNS = ("wall_s", "step_median_ms", "real_time_factor")

SIMULATE_COLUMNS = ("vessels_arrived", "vessels", "max_arrival_error_s", "mean_cross_track_m", "energy_kJ",
                    "constraint_violations", "min_pairwise_distance_m", "recoveries", "step_median_ms",
                    "real_time_factor")
RUN_COLUMNS = ("non_performance_rate", "open_loop_non_performance_rate", "requests_delivered",
               "min_berth_interval_s", "min_pairwise_distance_m", "open_loop_min_pairwise_distance_m",
               "separation_breaches", "open_loop_separation_breaches", "constraint_violations",
               "open_loop_constraint_violations", "max_load_teu", "recoveries", "realtime_schedules_failing",
               "scheduling_status", "scheduling_stopped_by", "real_time_factor")
FLEET_COLUMNS = ("vessels", "non_performance_rate", "open_loop_non_performance_rate", "total_teu", "delivered_teu",
                 "makespan_s", "teu_per_hour", "propulsion_work_MJ", "energy_per_teu_MJ", "utilisation",
                 "min_pairwise_distance_m", "separation_breaches", "constraint_violations", "scheduling_status",
                 "scheduling_stopped_by", "real_time_factor")


def _summary_simulate(metrics: dict, out: Path | None = None, scn=None) -> dict:
    vs = metrics.get("vessels", {})
    arrived = [m for m in vs.values() if m.get("arrival_time_s") is not None]
    errs = [abs(m["arrival_time_s"] - m["preferred_arrival_s"]) for m in arrived if m.get("preferred_arrival_s") is not None]
    xt = [m["mean_cross_track_m"] for m in vs.values() if m.get("mean_cross_track_m") is not None
          and math.isfinite(m["mean_cross_track_m"])]
    return {
        "vessels_arrived": len(arrived),
        "vessels": len(vs),
        "max_arrival_error_s": max(errs) if errs else None,
        "mean_cross_track_m": sum(xt) / len(xt) if xt else None,
        "energy_kJ": sum(m.get("energy_kJ", 0.0) for m in vs.values()),
        "constraint_violations": sum(int(m.get("constraint_violations", 0)) for m in vs.values()),
        "min_pairwise_distance_m": metrics.get("min_pairwise_distance_m"),
        "recoveries": metrics.get("recoveries"),
        "step_median_ms": (metrics.get("step_time_ms") or {}).get("median"),
        "real_time_factor": metrics.get("real_time_factor"),
    }


def _summary_run(metrics: dict, out: Path | None = None, scn=None) -> dict:
    rt = metrics.get("realtime_schedules") or {}
    op = metrics.get("open_loop") or {}
    return {
        "non_performance_rate": metrics.get("non_performance_rate"),
        "open_loop_non_performance_rate": op.get("non_performance_rate"),
        "requests_delivered": metrics.get("requests_delivered"),
        "min_berth_interval_s": metrics.get("min_berth_interval_s"),
        "min_pairwise_distance_m": metrics.get("min_pairwise_distance_m"),
        "open_loop_min_pairwise_distance_m": op.get("min_pairwise_distance_m"),
        "separation_breaches": metrics.get("separation_breaches"),
        "open_loop_separation_breaches": op.get("separation_breaches"),
        "constraint_violations": metrics.get("constraint_violations"),
        "open_loop_constraint_violations": op.get("constraint_violations"),
        "max_load_teu": metrics.get("max_load_teu"),
        "recoveries": metrics.get("recoveries"),
        "realtime_schedules_failing": rt.get("failing"),
        **_schedule_columns(metrics),
    }


def _schedule_columns(metrics: dict) -> dict:
    """The columns every main-job row ends with: how the initial schedule came out, and the RTF."""
    sched = metrics.get("scheduling") or {}
    return {
        "scheduling_status": sched.get("status"),
        # "time_limit": the heuristic's wall-clock cap cut its search short, so this row depends
        # on the machine's speed and load (docs/sweeps.md, "Same answers everywhere")
        "scheduling_stopped_by": sched.get("stopped_by"),
        "real_time_factor": metrics.get("real_time_factor"),
    }


def _summary_fleet(metrics: dict, out: Path, scn) -> dict:
    """The fleet-sizing figures of one closed-loop port day (ch. 7.5.2 and 8.2.2).

    * delivered TEU per hour: TEU delivered / the time of the last delivery (the makespan);
    * energy per TEU: the fleet's propulsion work (metrics ``propulsion_work_kJ``) / TEU delivered;
    * utilisation: the fleet's busy share of the makespan, (time under way + 2 services per
      delivered request) / (vessels x makespan); "under way" is the executor's ``sailing`` flag
      of the closed loop's results.csv (sailing, manoeuvring to hold or park).
    """
    reqs = metrics.get("requests") or []
    total = sum(float(r["volume_teu"]) for r in reqs)
    delivered = [r for r in reqs if r.get("delivered")]
    teu = sum(float(r["volume_teu"]) for r in delivered)
    makespan = max((float(r["actual_end_s"]) for r in delivered), default=None)
    work = sum(float(v.get("propulsion_work_kJ", 0.0)) for v in metrics.get("vessels", {}).values()) / 1e3
    n = len(metrics.get("vessels", {}))
    util = None
    if makespan and n:
        under_way = 0.0
        dt = float(scn.sampling_time_s)
        with open(out / "results.csv", newline="", encoding="utf-8") as fh:
            for rec in csv.DictReader(fh):
                if float(rec["t_s"]) < makespan and float(rec.get("sailing") or 0.0) > 0:
                    under_way += dt
        util = (under_way + 2.0 * float(scn.scheduling.service_time_s) * len(delivered)) / (n * makespan)
    return {
        "vessels": n,
        "non_performance_rate": metrics.get("non_performance_rate"),
        "open_loop_non_performance_rate": (metrics.get("open_loop") or {}).get("non_performance_rate"),
        "total_teu": total,
        "delivered_teu": teu,
        "makespan_s": makespan,
        "teu_per_hour": teu / (makespan / 3600.0) if makespan else None,
        "propulsion_work_MJ": work,
        "energy_per_teu_MJ": work / teu if teu else None,
        "utilisation": util,
        "min_pairwise_distance_m": metrics.get("min_pairwise_distance_m"),
        "separation_breaches": metrics.get("separation_breaches"),
        "constraint_violations": metrics.get("constraint_violations"),
        **_schedule_columns(metrics),
    }


#: (job, summary) -> (function(metrics, output folder, scenario) -> row figures, its columns)
SUMMARIES: dict[tuple[str, str], Callable] = {
    ("simulate", "default"): _summary_simulate,
    ("run", "default"): _summary_run,
    ("run", "fleet"): _summary_fleet,
}
SUMMARY_COLUMNS = {("simulate", "default"): SIMULATE_COLUMNS, ("run", "default"): RUN_COLUMNS,
                   ("run", "fleet"): FLEET_COLUMNS}


def table_columns(job: str, summary: str, keys: list[str]) -> list[str]:
    """The table's columns: variant, the label and swept keys, the summary figures, attempts, wall_s, error."""
    return ["variant", *keys, *(c for c in SUMMARY_COLUMNS[(job, summary)] if c not in keys), "attempts", "wall_s",
            "error"]


# ------------------------------------------------------------------ the table that survives
def _cell(value: Any) -> str:
    """A row value as the CSV writes it (None as empty; lists as JSON)."""
    if value is None:
        return ""
    if isinstance(value, (list, dict)):
        return json.dumps(value)
    return str(value)


def _parse_cell(text: str) -> Any:
    """The inverse of :func:`_cell` for summary figures: empty -> None, numbers, booleans, else the text."""
    if text == "":
        return None
    if text in ("True", "False"):
        return text == "True"
    for kind in (int, float):
        try:
            return kind(text)
        except ValueError:
            pass
    return text


def scenario_digest(text: str) -> str:
    """SHA-256 of the scenario text: a resumed sweep must run the very same scenario."""
    return hashlib.sha256(text.encode("utf-8")).hexdigest()


class SweepTable:
    """sweep.csv (+ sweep.parquet) in ``out``, written as variants finish, readable after any interruption.

    The header is written first; each finished variant is appended as one complete line
    (one ``write`` of the encoded line, then ``fsync``), so a killed sweep leaves only whole
    rows (a torn last line, should the OS tear one, is dropped when read back). The Parquet
    copy is rewritten atomically (temporary file + rename) after each row when pyarrow is
    installed; :attr:`parquet` says whether it is.
    """

    def __init__(self, out: Path, columns: list[str]):
        self.out = Path(out)
        self.columns = columns
        self.csv = self.out / "sweep.csv"
        self.rows: dict[int, dict] = {}
        try:
            import pyarrow  # noqa: F401

            self.parquet = True
        except ImportError:
            self.parquet = False

    def start(self, keep: list[dict]) -> None:
        """A fresh sweep.csv: the header and the rows kept from an earlier, interrupted run."""
        self.rows = {int(r["variant"]): r for r in keep}
        buf = io.StringIO()
        w = csv.writer(buf, lineterminator="\n")
        w.writerow(self.columns)
        for r in sorted(self.rows.values(), key=lambda r: r["variant"]):
            w.writerow([_cell(r.get(c)) for c in self.columns])
        atomic_write_text(self.csv, buf.getvalue())
        self._write_parquet()

    def append(self, row: dict) -> None:
        """One finished variant: one complete line at the end of sweep.csv, then the Parquet copy."""
        extra = set(row) - set(self.columns)
        if extra:
            raise WaterborneError(f"sweep: row of variant {row.get('variant')} has columns {sorted(extra)} "
                                  "the table does not know")
        buf = io.StringIO()
        csv.writer(buf, lineterminator="\n").writerow([_cell(row.get(c)) for c in self.columns])
        fd = os.open(self.csv, os.O_WRONLY | os.O_APPEND)
        try:
            os.write(fd, buf.getvalue().encode("utf-8"))
            os.fsync(fd)
        finally:
            os.close(fd)
        self.rows[int(row["variant"])] = {c: row.get(c) for c in self.columns}  # every row has every column
        self._write_parquet()

    def read(self, plan_rows: list[dict]) -> list[dict]:
        """The complete rows of an existing sweep.csv, typed: swept values from the plan, figures parsed."""
        try:
            text = self.csv.read_text(encoding="utf-8")
        except OSError:
            return []
        if not text.endswith("\n"):
            text = text[: text.rfind("\n") + 1]  # a torn last line is not a row
        reader = csv.reader(io.StringIO(text))
        header = next(reader, None)
        if header != self.columns:
            raise WaterborneError(f"--resume: {self.csv} has columns {header}, expected {self.columns} "
                                  "(a sweep of another kind); run without --resume")
        rows = {}
        for cells in reader:
            if len(cells) != len(self.columns):
                continue
            rec = {c: _parse_cell(v) for c, v in zip(self.columns, cells)}
            rec["error"] = cells[self.columns.index("error")]
            k = rec["variant"]
            if not isinstance(k, int) or not 0 <= k < len(plan_rows):
                continue
            rec.update(plan_rows[k])  # the swept values exactly as planned
            rows[k] = rec
        return [rows[k] for k in sorted(rows)]

    def finish(self) -> list[dict]:
        """Rewrite sweep.csv (and Parquet) in variant order, atomically; returns the rows in that order."""
        ordered = [self.rows[k] for k in sorted(self.rows)]
        buf = io.StringIO()
        w = csv.writer(buf, lineterminator="\n")
        w.writerow(self.columns)
        for r in ordered:
            w.writerow([_cell(r.get(c)) for c in self.columns])
        atomic_write_text(self.csv, buf.getvalue())
        self._write_parquet()
        return ordered

    def _write_parquet(self) -> None:
        if not self.parquet:
            return
        import pyarrow as pa
        import pyarrow.parquet as pq

        ordered = [self.rows[k] for k in sorted(self.rows)]
        arrays = []
        for c in self.columns:
            vals = [r.get(c) for r in ordered]
            try:
                arrays.append(pa.array(vals))
            except (pa.ArrowInvalid, pa.ArrowTypeError):  # mixed kinds in one column: keep it as text
                arrays.append(pa.array([None if v is None else _cell(v) for v in vals], pa.string()))
        buf = pa.BufferOutputStream()
        pq.write_table(pa.table(arrays, names=self.columns), buf)
        atomic_write_bytes(self.out / "sweep.parquet", buf.getvalue().to_pybytes())


# ------------------------------------------------------------------ running a plan
@dataclass
class SweepStatus:
    """Progress of a sweep: variants finished (with or without error), failed, running, in all."""

    total: int
    finished: int = 0
    failed: int = 0
    running: set = field(default_factory=set)
    resumed: int = 0

    def line(self) -> str:
        return f"finished {self.finished}/{self.total}, failed {self.failed}, running {len(self.running)}"


def run_plan(tasks: list[VariantTask], out: Path, columns: list[str], plan: dict, engine: Engine,
             resume: bool = False, progress: Callable[[SweepStatus, dict | None], None] | None = None) -> list[dict]:
    """Run ``tasks`` on ``engine`` into ``out`` (sweep.csv/parquet/json as :class:`SweepTable` says).

    ``plan`` (JSON-able, it identifies the sweep) goes into sweep.json first; with ``resume``
    the plan there must be the same, the rows that ran without error are kept and only the
    other tasks run. ``progress(status, row)`` is called as variants start (row None) and end.
    Returns every row in variant order.
    """
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    table = SweepTable(out, columns)
    plan_rows = [{**t.labels, **t.values} for t in tasks]
    keep: list[dict] = []
    if resume:
        try:
            old = json.loads((out / "sweep.json").read_text(encoding="utf-8"))
        except (OSError, ValueError):
            old = None
        if old is not None:
            if old.get("plan") != plan:
                diff = sorted(k for k in set(plan) | set(old.get("plan") or {})
                              if (old.get("plan") or {}).get(k) != plan.get(k))
                raise WaterborneError(f"--resume: {out} holds a different sweep (its {', '.join(diff)} differ); "
                                      "run without --resume to start it afresh, or choose another --out")
            keep = [r for r in table.read(plan_rows) if not r.get("error")]
    done = {int(r["variant"]) for r in keep}
    write_json(out / "sweep.json", {**plan, "plan": plan, "complete": False})
    table.start(keep)
    status = SweepStatus(total=len(tasks), finished=len(keep), resumed=len(keep))
    interrupt.set_note(f"the finished variants are in {out / 'sweep.csv'}; run again with --resume for the rest")

    def on_start(t: VariantTask) -> None:
        status.running.add(t.index)
        if progress:
            progress(status, None)

    def on_result(t: VariantTask, res: VariantResult) -> None:
        if res.archive is not None:
            unpack_archive(res.archive, out / "variants" / f"{t.index:03d}")
        table.append(res.row)
        status.running.discard(t.index)
        status.finished += 1
        status.failed += bool(res.row.get("error"))
        if progress:
            progress(status, res.row)

    engine.run([t for t in tasks if t.index not in done], on_result, on_start)
    rows = table.finish()
    write_json(out / "sweep.json", {**plan, "plan": plan, "engine": engine.name, "workers": engine.workers,
                                    "parquet": table.parquet, "rows": rows, "complete": True})
    return rows


def read_scenario_text(path: Path) -> tuple[str, dict]:
    """The scenario file's text and its parsed TOML, or a WaterborneError naming the file."""
    try:
        text = path.read_text(encoding="utf-8")
        return text, tomllib.loads(text)
    except OSError as exc:
        raise WaterborneError(f"{path}: cannot read the file ({exc.strerror or exc})") from None
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as exc:
        raise WaterborneError(f"{path}: not a valid TOML file: {exc}") from None


def run_sweep(
    scenario_path: str | Path,
    axes: list[Axis],
    out_dir: str | Path,
    job: str = "simulate",
    controller: str | None = None,
    jobs: int = 1,
    summary_only: bool = False,
    progress=None,
    engine: str | Engine = "local",
    address: str | None = None,
    resume: bool = False,
) -> list[dict]:
    """Run every variant on the engine and write sweep.csv / .parquet / .json / .png into ``out_dir``.

    ``engine`` is ``"local"`` (``jobs`` processes), ``"ray"`` (``jobs`` Ray tasks in flight,
    ``address`` of a cluster or a local Ray) or an :class:`~waterborne.jobs.engines.Engine`.
    Returns the rows in variant order; ``progress(status, row)`` as in :func:`run_plan`.
    """
    if job not in JOBS:
        raise WaterborneError(f"sweep job {job!r}: expected one of {', '.join(JOBS)}")
    path = Path(scenario_path)
    text, _ = read_scenario_text(path)
    keys = [a.key for a in axes]
    if len(set(keys)) != len(keys):
        raise WaterborneError(f"sweep: a key is swept twice in {keys}")
    ctrl = controller or ("dppf-ata-fast" if job == "run" else "los")
    if job == "simulate":
        check_controller(ctrl)
    plan_vs = variants(axes)
    eng = engine if not isinstance(engine, str) else make_engine(engine, max(1, min(int(jobs), len(plan_vs)))
                                                                 if engine == "local" else jobs, address)
    tasks = [VariantTask(index=k, text=text, source=str(path), job=job, controller=ctrl, values=v,
                         archive=not summary_only) for k, v in enumerate(plan_vs)]
    plan = {"scenario": str(path), "scenario_sha256": scenario_digest(text), "job": job, "controller": ctrl,
            "axes": {a.key: list(a.values) for a in axes}, "summary_only": summary_only}
    out = Path(out_dir)
    rows = run_plan(tasks, out, table_columns(job, "default", keys), plan, eng, resume=resume, progress=progress)
    if axes and rows:
        plot_sweep(rows, axes, out / "sweep.png", job)
        if job == "run" and keys == ["meta.seed"] and len(rows) >= 3:
            from waterborne.report.montecarlo import plot_monte_carlo

            plot_monte_carlo(rows, out / "montecarlo.png", title=f"{path.stem}: {len(rows)} seeds")
    return rows


def plot_sweep(rows: list[dict], axes: list[Axis], path: Path, job: str) -> Path | None:
    """Each numeric summary figure against the first swept key; one line per combination of the others."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    first = axes[0].key
    if not all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in axes[0].values):
        return None
    skip = {"variant", "error", "wall_s", "attempts", "vessels", *(a.key for a in axes)}

    def numeric(c: str) -> list[float]:
        return [r[c] for r in rows if isinstance(r.get(c), (int, float)) and not isinstance(r.get(c), bool)]

    # figures that vary across the variants (a constant one says nothing against the key)
    cols = []
    for r in rows:
        cols += [c for c in r if c not in cols]
    metrics = [c for c in cols if c not in skip and len(set(numeric(c))) > 1]
    if not metrics:
        return None
    ncol = min(3, len(metrics))
    nrow = math.ceil(len(metrics) / ncol)
    fig, axs = plt.subplots(nrow, ncol, figsize=(4.2 * ncol, 2.9 * nrow), squeeze=False)
    others = [a.key for a in axes[1:]]
    groups: dict[tuple, list[dict]] = {}
    for r in rows:
        groups.setdefault(tuple(_cell(r.get(k)) for k in others), []).append(r)
    for ax, m in zip(axs.ravel(), metrics):
        for g, rs in groups.items():
            pts = sorted((r[first], r[m]) for r in rs if isinstance(r.get(m), (int, float)) and not r.get("error"))
            if pts:
                lab = ", ".join(f"{k}={v}" for k, v in zip(others, g)) if others else None
                ax.plot([p[0] for p in pts], [p[1] for p in pts], marker="o", ms=3, lw=1, label=lab)
        ax.set_title(m, fontsize=9)
        ax.set_xlabel(first, fontsize=8)
        ax.grid(alpha=0.3)
        ax.tick_params(labelsize=7)
    for ax in axs.ravel()[len(metrics):]:
        ax.set_visible(False)
    if others and len(groups) <= 8:
        axs.ravel()[0].legend(fontsize=6)
    fig.suptitle(f"sweep ({job}): {len(rows)} variants", fontsize=10)
    fig.tight_layout()
    return save_figure(fig, path)


# ------------------------------------------------------------------ the command
@dataclass
class SweepOutcome:
    """What the sweep did: one row per variant (in variant order) and the folder written."""

    rows: list[dict]
    out: Path

    @property
    def failed(self) -> int:
        """Variants that ended in an error (reported in their rows)."""
        return sum(1 for r in self.rows if r.get("error"))


class SweepProgress:
    """finished / failed / running: a tqdm bar on a terminal, else (and always for a finished variant) one line."""

    def __init__(self, log: Callable[[str], None], describe: Callable[[dict], str], bar: bool | None = None):
        self.log, self.describe = log, describe
        self.bar = None
        if bar if bar is not None else sys.stderr.isatty():
            from tqdm import tqdm

            self.bar = tqdm(total=0, unit="variant", leave=False)

    def __call__(self, status: SweepStatus, row: dict | None) -> None:
        if self.bar is not None:
            self.bar.total = status.total
            self.bar.n = status.finished
            self.bar.set_postfix_str(f"failed {status.failed}, running {len(status.running)}", refresh=True)
        if row is None:
            return
        state = f"error: {row['error']}" if row.get("error") else f"{row['wall_s']:.1f} s"
        if (row.get("attempts") or 1) > 1:
            state += f" (attempt {row['attempts']})"
        line = f"  [{status.line()}] {self.describe(row)}: {state}"
        if self.bar is not None:
            self.bar.write(line)
        else:
            self.log(line)

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()


def prepare_folder(out_dir: str | Path, job: str, scenario: str | Path, overwrite: bool, resume: bool) -> Path:
    """The sweep's folder, written in place (so that it survives): checked as every --out is
    (:meth:`OutputFolder.check`), then emptied unless ``resume``; its marker says ``complete: false``
    until the sweep ends (:func:`finish_folder`)."""
    folder = OutputFolder(out_dir, job=job, scenario=scenario, overwrite=overwrite or resume)
    folder.check()
    target = folder.target
    if resume and target.exists() and any(target.iterdir()):
        marker = OutputFolder.read_marker(target)
        if marker is None or marker.get("job") != job:
            raise WaterborneError(f"--out {out_dir}: --resume needs the folder of an earlier 'waterborne {job}' "
                                  "(its marker is missing or names another job)")
        if marker.get("scenario") != folder.scenario:
            raise WaterborneError(f"--resume: {out_dir} holds a sweep of {marker.get('scenario')}, not of {folder.scenario}")
    elif target.exists():
        shutil.rmtree(target)
    target.mkdir(parents=True, exist_ok=True)
    write_json(target / MARKER, folder._marker(False))
    return target


def finish_folder(target: Path, job: str, scenario: str | Path) -> None:
    """Mark the sweep's folder complete."""
    folder = OutputFolder(target, job=job, scenario=scenario)
    write_json(Path(target) / MARKER, folder._marker(True))


def check_workers(jobs: int | None, engine: str) -> int | None:
    """``--jobs``: None (the engine's default) or >= 1."""
    if jobs is not None and jobs < 1:
        raise WaterborneError(f"--jobs {jobs}: expected a number of workers >= 1")
    if jobs is None and engine == "local":
        return min(2, os.cpu_count() or 1)
    return jobs


def sweep_job(scenario_path: str | Path, sets: list[str], job: str = "simulate", controller: str | None = None,
              jobs: int | None = None, out_dir: str | Path = "out/sweep", summary_only: bool = False,
              overwrite: bool = False, log: Callable[[str], None] = print, engine: str = "local",
              address: str | None = None, resume: bool = False, bar: bool | None = None) -> SweepOutcome:
    """``waterborne sweep``: parse the ``--set KEY=VALUES`` axes, check everything, run, write.

    Prints (``log``) one line when it starts and one per variant as it finishes (with the
    finished / failed / running counts; a tqdm bar as well on a terminal).
    """
    axes = [parse_axis(s) for s in (sets or [])]
    if not axes:
        raise WaterborneError("sweep: give at least one --set KEY=VALUES (e.g. --set meta.seed=1:5)")
    if controller is not None:
        if job == "run":
            check_controller(controller, leg_follower=True)
        else:
            check_controller(controller)
    workers = check_workers(jobs, engine)
    if not Path(scenario_path).is_file():
        raise WaterborneError(f"{scenario_path}: no such scenario file")
    n = math.prod(len(a.values) for a in axes)
    eng = make_engine(engine, workers if engine == "ray" else max(1, min(workers or 1, n)), address)
    target = prepare_folder(out_dir, "sweep", scenario_path, overwrite, resume)
    where = f"Ray at {address}" if address else ("a local Ray" if engine == "ray" else "local processes")
    shown = eng.workers if eng.workers else "the cluster's CPUs as"
    log(f"sweep: {n} variants of {scenario_path} ({job}, {where}, {shown} worker{'s' if eng.workers != 1 else ''})"
        + (", resuming" if resume else ""))
    prog = SweepProgress(log, lambda row: ", ".join(f"{a.key}={row.get(a.key)!r}" for a in axes), bar)
    try:
        rows = run_sweep(scenario_path, axes, target, job=job, controller=controller, jobs=workers or 1,
                         summary_only=summary_only, progress=prog, engine=eng, resume=resume)
    finally:
        prog.close()
    finish_folder(target, "sweep", scenario_path)
    interrupt.set_note(f"output in {out_dir} is complete")
    return SweepOutcome(rows, Path(out_dir))

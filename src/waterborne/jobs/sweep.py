"""Parameter sweeps: one scenario file, many variants run in parallel, one summary table.

    waterborne sweep SCENARIO --set KEY=VALUES [--set ...] [--job simulate|run]
                     [--controller NAME] [--jobs N] [--out DIR] [--summary-only]

``KEY`` is a dotted path into the scenario's TOML tables, with ``[i]`` for an entry of an
array of tables: ``environment.force_std_N``, ``meta.seed``, ``vessels[1].heading_deg``,
``scheduling.service_time_s``. ``VALUES`` is a comma list of TOML literals (``0,2.5e5``,
``true,false``, ``"ch7",other``: bare words are strings), an integer range ``a:b``
(inclusive) or ``a:b:n`` (n evenly spaced floats from a to b). Several ``--set`` options span
their Cartesian product. Every variant is validated by the scenario loader exactly like a
file, so a bad value is reported with the key the loader names; a variant that fails (bad
value, solver error) becomes a row with its ``error`` and the sweep goes on.

``--job simulate`` runs one controller (``waterborne simulate``), ``--job run`` the main job
(schedule, closed and open loop, ``waterborne run``). Each variant writes its usual outputs to
``DIR/variants/NNN`` (unless ``--summary-only``); the sweep writes ``DIR/sweep.csv`` (one row
per variant: the swept values, then the summary figures below), ``DIR/sweep.json`` and
``DIR/sweep.png`` (each summary figure against the first swept key).
"""

from __future__ import annotations

import copy
import csv
import io
import itertools
import math
import os
import re
import time
import tomllib
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable

from waterborne import interrupt
from waterborne.errors import WaterborneError
from waterborne.io import atomic_write_text, write_json
from waterborne.jobs.folders import OutputFolder
from waterborne.jobs.run import run_job
from waterborne.jobs.simulate import run_simulation
from waterborne.report import save_figure
from waterborne.scenario.loader import scenario_from_dict
from waterborne.control.registry import check_controller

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


# ------------------------------------------------------------------ one variant
def _summary_simulate(metrics: dict) -> dict:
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


def _summary_run(metrics: dict) -> dict:
    rt = metrics.get("realtime_schedules") or {}
    return {
        "non_performance_rate": metrics.get("non_performance_rate"),
        "open_loop_non_performance_rate": (metrics.get("open_loop") or {}).get("non_performance_rate"),
        "requests_delivered": metrics.get("requests_delivered"),
        "min_berth_interval_s": metrics.get("min_berth_interval_s"),
        "min_pairwise_distance_m": metrics.get("min_pairwise_distance_m"),
        "max_load_teu": metrics.get("max_load_teu"),
        "recoveries": metrics.get("recoveries"),
        "realtime_schedules_failing": rt.get("failing"),
        "scheduling_status": (metrics.get("scheduling") or {}).get("status"),
        "real_time_factor": metrics.get("real_time_factor"),
    }


def run_variant(task: dict) -> dict:
    """Build and run one variant (a top-level function: it runs in a worker process)."""
    values, index = task["values"], task["index"]
    row: dict[str, Any] = {"variant": index, **values, "error": ""}
    t0 = time.perf_counter()
    label = ", ".join(f"{k}={v!r}" for k, v in values.items()) or "base"
    try:
        data = copy.deepcopy(task["data"])
        for key, val in values.items():
            set_key(data, key, val, task["source"])
        scn = scenario_from_dict(data, task["source"])
        out = None if task["summary_only"] else Path(task["out"]) / "variants" / f"{index:03d}"
        if task["job"] == "run":
            import tempfile

            with tempfile.TemporaryDirectory(prefix="sweep_") as tmp:
                metrics = run_job(scn, out if out is not None else tmp, progress=False, controller=task["controller"],
                                  log=lambda s: None)
            row.update(_summary_run(metrics))
        else:
            _, metrics = run_simulation(scn, task["controller"], out_dir=out)
            row.update(_summary_simulate(metrics))
    except WaterborneError as exc:
        row["error"] = f"[{label}] {exc}"
    except Exception as exc:  # noqa: BLE001 - a failing variant is reported, the sweep goes on
        row["error"] = f"[{label}] {type(exc).__name__}: {exc}"
    row["wall_s"] = time.perf_counter() - t0
    return row


# ------------------------------------------------------------------ the sweep
def run_sweep(
    scenario_path: str | Path,
    axes: list[Axis],
    out_dir: str | Path,
    job: str = "simulate",
    controller: str | None = None,
    jobs: int = 1,
    summary_only: bool = False,
    progress=None,
) -> list[dict]:
    """Run every variant (``jobs`` worker processes), write sweep.csv / sweep.json / sweep.png.

    Returns the rows in variant order. ``progress(done, total, row)`` is called as rows arrive.
    """
    if job not in JOBS:
        raise WaterborneError(f"sweep job {job!r}: expected one of {', '.join(JOBS)}")
    path = Path(scenario_path)
    try:
        data = tomllib.loads(path.read_text(encoding="utf-8"))
    except OSError as exc:
        raise WaterborneError(f"{path}: cannot read the file ({exc.strerror or exc})") from None
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as exc:
        raise WaterborneError(f"{path}: not a valid TOML file: {exc}") from None
    keys = [a.key for a in axes]
    if len(set(keys)) != len(keys):
        raise WaterborneError(f"sweep: a key is swept twice in {keys}")
    ctrl = controller or ("dppf-ata-fast" if job == "run" else "los")
    if job == "simulate":
        check_controller(ctrl)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    tasks = [{"values": v, "index": k, "data": data, "source": str(path), "job": job, "controller": ctrl,
              "out": str(out), "summary_only": summary_only} for k, v in enumerate(variants(axes))]
    rows: list[dict | None] = [None] * len(tasks)
    jobs = max(1, min(int(jobs), len(tasks)))
    if jobs == 1:
        for k, t in enumerate(tasks):
            rows[k] = run_variant(t)
            if progress:
                progress(k + 1, len(tasks), rows[k])
    else:
        _run_pool(tasks, rows, jobs, progress)
    final = [r for r in rows if r is not None]
    write_sweep(final, axes, out, job, ctrl, path)
    return final


def _run_pool(tasks: list[dict], rows: list, jobs: int, progress) -> None:
    """Run the tasks in ``jobs`` worker processes, filling ``rows`` as results arrive.

    The main thread waits in short slices so that Ctrl-C (:mod:`waterborne.interrupt`)
    reaches it; on Ctrl-C or an error the workers are terminated, not waited for.
    """
    from concurrent.futures import FIRST_COMPLETED, wait


    pool = ProcessPoolExecutor(max_workers=jobs)
    remove = interrupt.on_hard_exit(lambda: _terminate_workers(pool))
    try:
        futures = {pool.submit(run_variant, t): t["index"] for t in tasks}
        pending, done_count = set(futures), 0
        while pending:
            finished, pending = wait(pending, timeout=0.2, return_when=FIRST_COMPLETED)
            for fut in finished:
                done_count += 1
                rows[futures[fut]] = fut.result()
                if progress:
                    progress(done_count, len(tasks), rows[futures[fut]])
    except BaseException:
        _terminate_workers(pool)
        pool.shutdown(wait=False, cancel_futures=True)
        raise
    else:
        pool.shutdown()
    finally:
        remove()


def _terminate_workers(pool: ProcessPoolExecutor) -> None:
    # the standard library offers no public way to stop a pool's running workers (Ctrl-C):
    # its private process table, where this Python version has one
    for proc in list((getattr(pool, "_processes", None) or {}).values()):
        if proc.is_alive():
            proc.terminate()


def _columns(rows: list[dict], axes: list[Axis]) -> list[str]:
    cols = ["variant", *(a.key for a in axes)]
    for r in rows:
        for c in r:
            if c not in cols and c != "error":
                cols.append(c)
    return cols + ["error"]


def write_sweep(rows: list[dict], axes: list[Axis], out: Path, job: str, controller: str, source: Path) -> None:
    """sweep.csv, sweep.json (rows + what was swept) and sweep.png, each written atomically."""

    cols = _columns(rows, axes)
    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=cols, lineterminator="\n")
    w.writeheader()
    for r in rows:
        w.writerow({c: ("" if r.get(c) is None else r.get(c)) for c in cols})
    atomic_write_text(out / "sweep.csv", buf.getvalue())
    write_json(out / "sweep.json", {"scenario": str(source), "job": job, "controller": controller,
                                    "axes": {a.key: list(a.values) for a in axes}, "rows": rows, "complete": True})
    if axes and rows:
        plot_sweep(rows, axes, out / "sweep.png", job)


def plot_sweep(rows: list[dict], axes: list[Axis], path: Path, job: str) -> Path | None:
    """Each numeric summary figure against the first swept key; one line per combination of the others."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt


    first = axes[0].key
    if not all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in axes[0].values):
        return None
    skip = {"variant", "error", "wall_s", "vessels", *(a.key for a in axes)}

    def numeric(c: str) -> list[float]:
        return [r[c] for r in rows if isinstance(r.get(c), (int, float)) and not isinstance(r.get(c), bool)]

    # figures that vary across the variants (a constant one says nothing against the key)
    metrics = [c for c in _columns(rows, axes) if c not in skip and len(set(numeric(c))) > 1]
    if not metrics:
        return None
    ncol = min(3, len(metrics))
    nrow = math.ceil(len(metrics) / ncol)
    fig, axs = plt.subplots(nrow, ncol, figsize=(4.2 * ncol, 2.9 * nrow), squeeze=False)
    others = [a.key for a in axes[1:]]
    groups: dict[tuple, list[dict]] = {}
    for r in rows:
        groups.setdefault(tuple(r.get(k) for k in others), []).append(r)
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


@dataclass
class SweepOutcome:
    """What the sweep did: one row per variant (in variant order) and the folder written."""

    rows: list[dict]
    out: Path

    @property
    def failed(self) -> int:
        """Variants that ended in an error (reported in their rows)."""
        return sum(1 for r in self.rows if r.get("error"))


def sweep_job(scenario_path: str | Path, sets: list[str], job: str = "simulate", controller: str | None = None,
              jobs: int | None = None, out_dir: str | Path = "out/sweep", summary_only: bool = False,
              overwrite: bool = False, log: Callable[[str], None] = print) -> SweepOutcome:
    """``waterborne sweep``: parse the ``--set KEY=VALUES`` axes, check everything, run, write.

    Prints (``log``) one line when it starts and one per variant as it finishes.
    """
    axes = [parse_axis(s) for s in (sets or [])]
    if not axes:
        raise WaterborneError("sweep: give at least one --set KEY=VALUES (e.g. --set meta.seed=1:5)")
    if controller is not None:
        if job == "run":
            check_controller(controller, leg_follower=True)
        else:
            check_controller(controller)
    if jobs is not None and jobs < 1:
        raise WaterborneError(f"--jobs {jobs}: expected a number of worker processes >= 1")
    if not Path(scenario_path).is_file():
        raise WaterborneError(f"{scenario_path}: no such scenario file")
    n = math.prod(len(a.values) for a in axes)
    workers = jobs if jobs else min(2, os.cpu_count() or 1)
    folder = OutputFolder(out_dir, job="sweep", scenario=scenario_path, overwrite=overwrite)
    folder.check()
    log(f"sweep: {n} variants of {scenario_path} ({job}, {workers} worker{'s' if workers > 1 else ''})")

    def report(done: int, total: int, row: dict) -> None:
        vals = ", ".join(f"{a.key}={row.get(a.key)!r}" for a in axes)
        status = f"error: {row['error']}" if row.get("error") else f"{row['wall_s']:.1f} s"
        log(f"  [{done}/{total}] {vals}: {status}")

    with folder as tmp:
        rows = run_sweep(scenario_path, axes, tmp, job=job, controller=controller, jobs=workers,
                         summary_only=summary_only, progress=report)
    return SweepOutcome(rows, Path(out_dir))

"""Where a sweep's variants run: a local process pool (the default) or Ray tasks.

A sweep is a list of self-contained *tasks* (:class:`VariantTask`): each carries the scenario
TEXT, the overrides of its variant and the job to run, never a path, so a worker on another
machine needs no shared file system, only an installed ``waterborne``. A task returns a
:class:`VariantResult`: the summary row and, if asked, its output folder as a tar.gz archive
(bytes) that the driver unpacks under ``DIR/variants/NNN``.

An engine runs tasks and hands each result back as it arrives (``on_result``); it also says
which tasks are running (``on_start``). Both engines follow one rule for failures
(:data:`RETRIES`): a task whose job raised something other than a
:class:`~waterborne.errors.WaterborneError` (a solver or library error, a lost worker) is
submitted once more (the pool gives it to whichever worker is free; Ray may place it on
another node); a WaterborneError is the variant's input at fault and is not retried. The
result keeps the last attempt's error and the number of ``attempts``.

* :class:`LocalEngine` — ``workers`` processes of :class:`concurrent.futures.ProcessPoolExecutor`
  (one worker: in this process, no pool);
* :class:`RayEngine` — one Ray task per variant (``num_cpus=1`` each) on a local Ray started
  and stopped here, or on the cluster at ``address`` (``ray start --head``, ``ray://host:10001``).
  Ray is optional (``pip install ".[ray]"``).
"""

from __future__ import annotations

import copy
import io
import re
import tarfile
import tempfile
import time
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Protocol

from waterborne import interrupt
from waterborne.errors import WaterborneError

ENGINES = ("local", "ray")
#: extra attempts for a variant whose job raised an unexpected error or whose worker was lost
RETRIES = 1
#: install hint given when ``--engine ray`` is asked for without Ray
RAY_HINT = 'Ray is not installed: pip install "waterborne[ray]" (in a checkout: pip install -e ".[ray]")'

_ADDRESS = re.compile(r"^(auto|(ray://)?[A-Za-z0-9_.\-]+:\d{1,5})$")


@dataclass(frozen=True)
class VariantTask:
    """One variant, complete in itself: the scenario text, the overrides, the job and its options.

    ``values`` are the swept ``KEY -> value`` pairs (:func:`waterborne.jobs.sweep.set_key`
    paths), ``labels`` extra columns a caller adds to the row (e.g. the fleet size of a
    study whose scenario text already holds it). ``archive`` asks for the output folder.
    """

    index: int
    text: str
    source: str
    job: str
    controller: str
    values: dict = field(default_factory=dict)
    labels: dict = field(default_factory=dict)
    archive: bool = False
    summary: str = "default"  # which summary of the run's metrics makes the row (jobs.sweep.SUMMARIES)


@dataclass
class VariantResult:
    """A finished variant: its row (``variant``, the values, the summary figures, ``error``,
    ``attempts``, ``wall_s``) and the tar.gz of its output folder when asked (else None)."""

    row: dict
    archive: bytes | None = None
    retry: bool = False  # the error is worth one more attempt (not the variant's input at fault)


def run_task(task: VariantTask) -> VariantResult:
    """Build and run one variant; a top-level function, so pool workers and Ray workers can call it.

    The scenario is read from ``task.text`` (TOML), the overrides applied, then loaded by
    the scenario loader exactly like a file. Nothing escapes: an error becomes the row's
    ``error`` (prefixed by the variant's values), and ``retry`` says whether it is worth
    one more attempt.
    """
    from waterborne.jobs.sweep import SUMMARIES, set_key  # the sweep's key paths and summaries

    row: dict[str, Any] = {"variant": task.index, **task.labels, **task.values, "error": ""}
    label = ", ".join(f"{k}={v!r}" for k, v in {**task.labels, **task.values}.items()) or "base"
    t0 = time.perf_counter()
    archive, retry = None, False
    try:
        data = tomllib.loads(task.text)
        for key, val in task.values.items():
            set_key(data, key, copy.deepcopy(val), task.source)
        from waterborne.scenario.loader import scenario_from_dict

        scn = scenario_from_dict(data, task.source)
        with tempfile.TemporaryDirectory(prefix="wb_variant_") as tmp:
            out = Path(tmp) / "out"
            if task.job == "run":
                from waterborne.jobs.run import run_job

                metrics = run_job(scn, out, progress=False, controller=task.controller, log=lambda s: None)
            else:
                from waterborne.jobs.simulate import run_simulation

                _, metrics = run_simulation(scn, task.controller, out_dir=out if task.archive else None)
            row.update(SUMMARIES[(task.job, task.summary)](metrics, out, scn))
            if task.archive:
                archive = pack_folder(out)
    except WaterborneError as exc:
        row["error"] = f"[{label}] {exc}"
    except Exception as exc:  # noqa: BLE001 - a failing variant is reported, the sweep goes on
        row["error"] = f"[{label}] {type(exc).__name__}: {exc}"
        retry = True
    row["wall_s"] = time.perf_counter() - t0
    return VariantResult(row, archive, retry)


def pack_folder(folder: Path) -> bytes:
    """The folder's files as a tar.gz archive (paths relative to it), in memory."""
    buf = io.BytesIO()
    with tarfile.open(fileobj=buf, mode="w:gz") as tar:
        for p in sorted(Path(folder).rglob("*")):
            if p.is_file():
                tar.add(p, arcname=p.relative_to(folder).as_posix(), recursive=False)
    return buf.getvalue()


def unpack_archive(data: bytes, target: Path) -> None:
    """Unpack a :func:`pack_folder` archive into ``target`` whole: a temporary sibling, then a rename."""
    import os
    import shutil

    target.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{target.name}.tmp-", dir=target.parent))
    try:
        with tarfile.open(fileobj=io.BytesIO(data), mode="r:gz") as tar:
            tar.extractall(tmp, filter="data")
        if target.exists():
            shutil.rmtree(target)
        os.rename(tmp, target)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise


def _lost(task: VariantTask, exc: BaseException, attempt: int) -> VariantResult:
    """The row of a task whose worker died or whose result never came back."""
    label = ", ".join(f"{k}={v!r}" for k, v in {**task.labels, **task.values}.items()) or "base"
    row = {"variant": task.index, **task.labels, **task.values,
           "error": f"[{label}] worker lost: {type(exc).__name__}: {str(exc).splitlines()[0] if str(exc) else ''}",
           "wall_s": None}
    return VariantResult(row, None, True)


class Engine(Protocol):
    """Runs tasks; calls ``on_start(task)`` when one is handed to a worker and
    ``on_result(task, result)`` (in the calling thread) as each one ends for good."""

    name: str
    workers: int

    def run(self, tasks: list[VariantTask], on_result: Callable[[VariantTask, VariantResult], None],
            on_start: Callable[[VariantTask], None] | None = None) -> None:
        """Run every task (each at most 1 + :data:`RETRIES` times)."""
        ...


def _finish(task: VariantTask, res: VariantResult, attempt: int) -> VariantResult:
    res.row["attempts"] = attempt
    return res


class LocalEngine:
    """``workers`` local processes (a :class:`~concurrent.futures.ProcessPoolExecutor`); one worker runs in-process."""

    name = "local"

    def __init__(self, workers: int = 1):
        if int(workers) < 1:
            raise WaterborneError(f"--jobs {workers}: expected a number of worker processes >= 1")
        self.workers = int(workers)

    def run(self, tasks, on_result, on_start=None) -> None:
        if self.workers == 1 or len(tasks) <= 1:
            for t in tasks:
                for attempt in range(1, RETRIES + 2):
                    if on_start:
                        on_start(t)
                    res = run_task(t)
                    if not res.retry or attempt == RETRIES + 1:
                        on_result(t, _finish(t, res, attempt))
                        break
            return
        self._run_pool(tasks, on_result, on_start)

    def _run_pool(self, tasks, on_result, on_start) -> None:
        """The pool waits in short slices so that Ctrl-C (:mod:`waterborne.interrupt`) reaches the
        main thread; on Ctrl-C or an error the workers are terminated, not waited for. A pool
        broken by a dead worker is replaced and the lost tasks resubmitted (once)."""
        from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
        from concurrent.futures.process import BrokenProcessPool

        workers = min(self.workers, len(tasks))
        pool = ProcessPoolExecutor(max_workers=workers)
        remove = interrupt.on_hard_exit(lambda: _terminate_workers(pool))
        queue = [(t, 1) for t in tasks]
        running: dict = {}
        try:
            while queue or running:
                # keep at most `workers` tasks in flight: 'running' then means running
                while queue and len(running) < workers:
                    t, attempt = queue.pop(0)
                    running[pool.submit(run_task, t)] = (t, attempt)
                    if on_start:
                        on_start(t)
                finished, _ = wait(set(running), timeout=0.2, return_when=FIRST_COMPLETED)
                broken = False
                for fut in finished:
                    t, attempt = running.pop(fut)
                    try:
                        res = fut.result()
                    except BrokenProcessPool as exc:
                        res, broken = _lost(t, exc, attempt), True
                    if res.retry and attempt <= RETRIES:
                        queue.insert(0, (t, attempt + 1))
                    else:
                        on_result(t, _finish(t, res, attempt))
                if broken:
                    # every other future of a broken pool fails too: requeue them as they were
                    for fut, (t, attempt) in list(running.items()):
                        queue.insert(0, (t, attempt))
                    running.clear()
                    pool.shutdown(wait=False, cancel_futures=True)
                    pool = ProcessPoolExecutor(max_workers=workers)
        except BaseException:
            _terminate_workers(pool)
            pool.shutdown(wait=False, cancel_futures=True)
            raise
        else:
            pool.shutdown()
        finally:
            remove()


def _terminate_workers(pool, kill: bool = False) -> None:
    """SIGTERM (``kill``: SIGKILL) to each live worker of ``pool``."""
    # the standard library offers no public way to stop a pool's running workers (Ctrl-C):
    # its private process table, where this Python version has one
    for proc in list((getattr(pool, "_processes", None) or {}).values()):
        if proc.is_alive():
            proc.kill() if kill else proc.terminate()


def import_ray():
    """``import ray``, or a WaterborneError that says how to install it."""
    try:
        import ray
    except ImportError:
        raise WaterborneError(f"--engine ray: {RAY_HINT}") from None
    return ray


def check_address(address: str | None) -> None:
    """``auto``, ``HOST:PORT`` or ``ray://HOST:PORT``, else a WaterborneError naming ``--address``."""
    if address is None:
        return
    m = _ADDRESS.match(address.strip())
    if m is None or (":" in address and not 0 < int(address.rsplit(":", 1)[1]) < 65536):
        raise WaterborneError(f"--address {address!r}: expected the address of a running Ray cluster: auto, "
                              "HOST:PORT (the head's GCS port, as 'ray start --head' prints) or ray://HOST:PORT "
                              "(Ray Client, port 10001 by default)")


class RayEngine:
    """One Ray task per variant.

    Without ``address`` a local Ray is started with ``num_cpus=workers`` (no dashboard, workers
    at the caller's priority rather than Ray's default nice 15) and stopped when :meth:`run` returns; with ``address`` the tasks go to that cluster (it stays
    up) and at most ``workers`` tasks are in flight (None: the cluster's CPUs). Each task asks
    for one CPU; Ray's own retries are off (``max_retries=0``): a lost worker comes back as an
    error here and is resubmitted by the rule every engine shares (:data:`RETRIES`).
    """

    name = "ray"

    def __init__(self, workers: int | None = None, address: str | None = None):
        check_address(address)
        if workers is not None and int(workers) < 1:
            raise WaterborneError(f"--jobs {workers}: expected a number of Ray tasks in flight >= 1")
        self.ray = import_ray()
        self.address = address.strip() if address else None
        self.workers = int(workers) if workers else None

    def _init(self) -> bool:
        """Connect (address) or start a local Ray; True when this engine started it."""
        ray = self.ray
        if ray.is_initialized():
            return False
        kwargs = dict(include_dashboard=False, log_to_driver=False, configure_logging=False)
        if self.address is None:
            # Ray runs its workers at nice 15 (RayConfig worker_niceness) so that its raylet keeps
            # the CPU; on a machine shared with other work that starves the variants (measured
            # here under load: a 0.2 s LOS run took 1.6 s in a nice-15 worker). The local pool's
            # workers run at the caller's priority, and so do these.
            ray.init(num_cpus=self.workers or 2, _system_config={"worker_niceness": 0}, **kwargs)
            return True
        try:
            ray.init(address=self.address, **({} if self.address.startswith("ray://") else kwargs))
        except Exception as exc:  # noqa: BLE001 - Ray raises ConnectionError, RuntimeError, ... by version
            raise WaterborneError(f"--address {self.address}: cannot connect to a Ray cluster there "
                                  f"({type(exc).__name__}: {str(exc).splitlines()[0] if str(exc) else ''})") from None
        return True

    def run(self, tasks, on_result, on_start=None) -> None:
        ray = self.ray
        started = self._init()
        remote = ray.remote(num_cpus=1, max_retries=0)(run_task)
        limit = self.workers or max(1, int(ray.cluster_resources().get("CPU", 1)))
        if self.workers is None:
            self.workers = limit
        queue = [(t, 1) for t in tasks]
        running: dict = {}
        remove = interrupt.on_hard_exit(lambda: ray.shutdown() if started else None)
        try:
            while queue or running:
                while queue and len(running) < limit:
                    t, attempt = queue.pop(0)
                    running[remote.remote(t)] = (t, attempt)
                    if on_start:
                        on_start(t)
                ready, _ = ray.wait(list(running), num_returns=1, timeout=0.2)
                for ref in ready:
                    t, attempt = running.pop(ref)
                    try:
                        res = ray.get(ref)
                    except (ray.exceptions.RayError, OSError) as exc:  # worker or node died, object lost
                        res = _lost(t, exc, attempt)
                    if res.retry and attempt <= RETRIES:
                        queue.insert(0, (t, attempt + 1))
                    else:
                        on_result(t, _finish(t, res, attempt))
        except BaseException:
            for ref in running:
                ray.cancel(ref, force=True)
            raise
        finally:
            remove()
            if started:
                ray.shutdown()


def make_engine(engine: str, workers: int | None, address: str | None = None) -> Engine:
    """The engine named by ``--engine`` (``local`` needs ``workers``; ``--address`` only with ray)."""
    if engine not in ENGINES:
        raise WaterborneError(f"--engine {engine!r}: expected one of {', '.join(ENGINES)}")
    if engine == "local":
        if address is not None:
            raise WaterborneError(f"--address {address}: only with --engine ray (the local engine runs on this machine)")
        return LocalEngine(workers or 1)
    return RayEngine(workers, address)


def ray_overhead_s(n: int = 200) -> float:  # pragma: no cover - a bench helper
    """Mean round trip of ``n`` empty Ray tasks on an initialised Ray (s per task, one at a time)."""
    ray = import_ray()
    noop = ray.remote(num_cpus=1)(_noop)
    ray.get(noop.remote(0))
    t0 = time.perf_counter()
    for k in range(n):
        ray.get(noop.remote(k))
    return (time.perf_counter() - t0) / n


def _noop(x: int) -> int:
    return x


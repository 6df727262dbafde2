"""The main job, ``run``: schedule once, run the closed and the open loop, write the report.

The ch. 7 decision hierarchy end to end (:mod:`waterborne.sim.itt` runs each loop): the
initial schedule (MILP or heuristic, the scenario's travel-time model), the closed loop
(real-time speed assignment every step) and the open loop (the initial schedule's speeds)
on the nonlinear plant, their metrics side by side, and ``report.html`` with every figure.
A scenario with ``[[traffic]]`` (issue 15) also gets each loop's encounter evaluation
(:func:`_write_traffic`). A scenario without transport requests runs the LOS baseline on its
tasks instead.
"""

from __future__ import annotations

import os
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

from waterborne import interrupt
from waterborne.errors import WaterborneError
from waterborne.io import atomic_write_text, write_json
from waterborne.jobs.folders import OutputFolder
from waterborne.jobs.simulate import run_simulation
from waterborne.report import encounters as encounter_figures
from waterborne.report import itt as rep
from waterborne.report.port_day import plot_port_day
from waterborne.report.schedule import plot_berth_gantt, plot_cargo_on_board, plot_vessel_timeline
from waterborne.scenario import default_scenario_path, load_scenario
from waterborne.schedule import validate_schedule
from waterborne.schedule.online import announcement_times, is_online, known_nodes, scenario_initial
from waterborne.sim.api import never_arrived
from waterborne.schedule.travel_times import itt_instance
from waterborne.control.registry import LEG_FOLLOWERS, check_controller
from waterborne.sim.encounters import TRAFFIC_METRIC_KEYS, evaluate_encounters
from waterborne.sim.itt import itt_events, itt_metrics, limit_violations, run_itt, undelivered
from waterborne.sim.harness import peak_memory_mb, stream_results
from waterborne.sim.results import ParquetSink, encounters_csv, parquet_wanted, table_csv


def run_job(scenario, out_dir: str | Path, progress: bool = True, controller: str = "dppf-ata-fast",
            time_limit_s: float | None = None, log: Callable[[str], None] = print,
            travel_time_model: str | None = None, table_format: str = "csv", jobs: int = 1) -> dict:
    """The main job: schedule once, run the closed and the open loop, write the report folder.

    Folder layout: ``results.csv`` (closed loop), ``open_loop/results.csv``,
    ``metrics.json`` (closed loop, with the open loop's figures under ``open_loop``),
    ``schedule.json`` (initial schedule), ``requests.json``, PNG figures and
    ``report.html`` (with an interactive replay); with traffic also ``traffic/encounters.csv``
    and ``open_loop/traffic/encounters.csv`` and the encounter figures. Returns the metrics.

    ``table_format`` ("auto", "csv", "parquet"; docs/outputs.md): each loop's table as
    ``results.csv`` written at the end, or ``results.parquet`` streamed while the loop runs
    (:func:`_table_sinks`); "auto" streams a loop that may log more than
    :data:`~waterborne.sim.results.PARQUET_MIN_ROWS` rows. "csv" by default: the sweeps' summaries
    read ``results.csv`` (:mod:`waterborne.jobs.sweep`); ``waterborne run`` passes "auto".
    ``jobs``: worker processes for the loops (1: one after the other in this process; the loops
    share nothing, so their figures do not depend on it).

    Steps: :func:`_initial_schedule`, :func:`_run_loops`, :func:`_job_metrics`,
    :func:`_write_outputs`.
    """
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    t_job = time.perf_counter()
    inst, profiles = itt_instance(scenario, travel_time_model)
    initial, t_sched, violations = _initial_schedule(scenario, inst, time_limit_s, log)
    outcomes, timings = _run_loops(scenario, inst, profiles, initial, controller, progress, log,
                                   sinks=_table_sinks(out, table_format), jobs=jobs)
    metrics, m_closed, m_open = _job_metrics(scenario, inst, initial, t_sched, violations, outcomes, timings, controller, t_job)
    _write_outputs(out, scenario, inst, initial, t_sched, outcomes, timings, (metrics, m_closed, m_open), controller)
    return metrics


#: each loop's folder inside the output folder, by (ITT mode, dispatcher)
LOOP_FOLDERS = {"closed": "", "open": "open_loop", "baseline": "baseline"}


def _loop_name(ctrl) -> str:
    """"closed", "open" or "baseline" for the ITT controller of a loop (its mode and dispatcher)."""
    return "baseline" if getattr(ctrl, "dispatcher", "plan") == "rule" else getattr(ctrl, "mode", "closed")


def _table_sinks(out: Path, table_format: str):
    """The factory :func:`~waterborne.sim.harness.stream_results` asks at the start of each loop: a
    :class:`~waterborne.sim.results.ParquetSink` into the loop's folder when its table is to be
    Parquet (:func:`~waterborne.sim.results.parquet_wanted` on steps x hulls), else None (CSV at the end)."""
    parquet_wanted(table_format, 0)  # a bad format fails before anything runs
    return _TableSinks(Path(out), table_format)


@dataclass(frozen=True)
class _TableSinks:
    """:func:`_table_sinks`'s factory; a plain object, so that a loop run in a worker process takes it along."""

    out: Path
    table_format: str

    def __call__(self, scenario, ctrl, ids, n_steps):
        traffic = getattr(scenario, "traffic", None)
        hulls = len(ids) + (len(traffic.vessels) if traffic is not None else 0)
        if not parquet_wanted(self.table_format, n_steps * hulls):
            return None
        name = _loop_name(ctrl)
        return ParquetSink(self.out / LOOP_FOLDERS[name], label=name)


def _initial_schedule(scenario, inst, time_limit_s: float | None, log: Callable[[str], None]):
    """The initial schedule by the scenario's ``[scheduling] solver``: the MILP (7.1)-(7.29)
    (HiGHS, the scenario's or the given time limit) or the large-neighbourhood heuristic
    (60 s by default, seeded by the scenario), checked by the independent validator.
    Returns (result, solve time s, violations); raises when no schedule came back."""
    st = scenario.scheduling
    limit = time_limit_s if time_limit_s is not None else st.time_limit_s
    if st.solver == "heuristic":
        log(f"scheduling {inst.n_requests} requests for {inst.n_vessels} vessels (large-neighbourhood heuristic, "
            f"{60.0 if limit is None else limit:g} s) ...")
    else:
        log(f"scheduling {inst.n_requests} requests for {inst.n_vessels} vessels (MILP, HiGHS) ...")
    t0 = time.perf_counter()
    # the schedule job's dispatch; the main job solves the MILP to its default gap (mip_gap None);
    # with requests announced during the run, only those known at the start (issue 14)
    initial, known = scenario_initial(inst, scenario, limit)
    t_sched = time.perf_counter() - t0
    if not initial.ok:
        raise WaterborneError(f"{scenario.name}: no initial schedule ({initial.status}: {initial.message})")
    if len(known) < inst.n_requests:
        log(f"  {inst.n_requests - len(known)} of {inst.n_requests} requests are announced during the run: "
            f"the initial schedule has the {len(known)} known at the start")
    violations = validate_schedule(inst, initial.schedule, nodes=known_nodes(inst, known))
    log(f"  {initial.status}, objective {initial.objective:.6g}, {t_sched:.1f} s, validator: {'ok' if not violations else violations}")
    return initial, t_sched, violations


def _run_loops(scenario, inst, profiles, initial, controller: str, progress: bool, log: Callable[[str], None],
               sinks=None, jobs: int = 1):
    """The closed loop (real-time speed assignment (7.34)-(7.42) every step), the open loop (the
    initial schedule's speeds) and, when requests are announced during the run, the rule-based
    dispatcher, each on the plant (:func:`waterborne.sim.itt.run_itt`), their tables streamed by
    ``sinks`` (:func:`_table_sinks`). With ``jobs`` > 1 the loops run in that many worker processes
    at once (:func:`_run_loops_parallel`): the loops share nothing, so each gives what it gives
    alone. Returns ({mode: outcome}, {mode: wall s})."""
    # with requests announced during the run, the rule-based dispatcher runs beside (issue 14)
    online = is_online(announcement_times(inst, scenario), float(inst.start_time_s))
    modes = ("closed", "open") + (("baseline",) if online else ())
    tasks = [_LoopTask(scenario, mode, initial, controller, progress, inst, profiles, sinks) for mode in modes]
    if jobs > 1:
        return _run_loops_parallel(tasks, min(jobs, len(tasks)), log)
    outcomes, timings = {}, {}
    for task in tasks:
        log(f"{_LOOP_NAMES[task.mode]} ...")
        outcomes[task.mode], timings[task.mode] = task()
    return outcomes, timings


_LOOP_NAMES = {"closed": "closed-loop simulation", "open": "open-loop simulation",
               "baseline": "rule-based dispatcher (baseline)"}
#: seconds the workers of an interrupted job get to close their streamed tables before they are killed
WORKER_CLOSE_S = 20.0


@dataclass(frozen=True)
class _LoopTask:
    """One loop of the main job, complete in itself (a worker process gets it pickled)."""

    scenario: object
    mode: str  # "closed", "open" or "baseline" (the rule-based dispatcher on the open loop's speeds)
    initial: object
    controller: str
    progress: bool
    inst: object
    profiles: object
    sinks: object = None

    def __call__(self):
        """(outcome, wall s) of the loop, its table streamed by ``sinks``."""
        global _LOOP_RUNNING
        t0 = time.perf_counter()
        _LOOP_RUNNING = True
        try:
            with stream_results(self.sinks):
                out = run_itt(self.scenario, "open" if self.mode == "baseline" else self.mode, initial=self.initial,
                              controller=self.controller, progress=self.progress, instance=self.inst,
                              profiles=self.profiles, dispatcher="rule" if self.mode == "baseline" else "plan")
        finally:
            _LOOP_RUNNING = False
        return out, time.perf_counter() - t0


#: in a worker process: a loop is running (SIGTERM then unwinds it; an idle worker just exits)
_LOOP_RUNNING = False


def _worker_start() -> None:
    """A loop's worker process: SIGTERM (sent by the job when it is interrupted) unwinds a running
    loop as Ctrl-C would, so that its streamed table is closed as partial; an idle worker exits
    quietly. (SIGINT itself stays blocked in workers, :mod:`waterborne.interrupt`.)"""
    import signal

    def stop(signum, frame):
        if not _LOOP_RUNNING:
            os._exit(0)
        raise KeyboardInterrupt

    signal.signal(signal.SIGTERM, stop)


def _run_loops_parallel(tasks: list, jobs: int, log: Callable[[str], None]):
    """The loops in ``jobs`` worker processes; the closed loop alone shows a progress bar. The pool
    waits in short slices so that Ctrl-C reaches the main thread; on Ctrl-C or an error each worker
    gets SIGTERM (:func:`_worker_start`) and up to :data:`WORKER_CLOSE_S` to close its table."""
    from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
    from dataclasses import replace

    from waterborne.jobs.engines import _terminate_workers

    log(f"{', '.join(_LOOP_NAMES[t.mode] for t in tasks)}: {jobs} processes at once ...")
    pool = ProcessPoolExecutor(max_workers=jobs, initializer=_worker_start)
    futures = {pool.submit(replace(t, progress=t.progress and t.mode == "closed")): t.mode for t in tasks}
    results = {}
    try:
        pending = set(futures)
        while pending:
            done, pending = wait(pending, timeout=0.2, return_when=FIRST_COMPLETED)
            for fut in done:
                results[futures[fut]] = fut.result()
    except BaseException as exc:
        if isinstance(exc, KeyboardInterrupt):
            interrupt.acknowledge()  # the workers' tables are closed next, then the job unwinds
        _terminate_workers(pool)  # SIGTERM: each loop unwinds and closes its table
        wait(set(futures), timeout=WORKER_CLOSE_S)
        _terminate_workers(pool, kill=True)  # those still running after that
        pool.shutdown(wait=False, cancel_futures=True)
        raise
    pool.shutdown()
    modes = [t.mode for t in tasks]
    return {m: results[m][0] for m in modes}, {m: results[m][1] for m in modes}


def _job_metrics(scenario, inst, initial, t_sched: float, violations: list[str], outcomes: dict, timings: dict,
                 controller: str, t_job: float) -> tuple[dict, dict, dict]:
    """metrics.json: the closed loop's :func:`itt_metrics` (non-performance rate, ch. 7.5.2),
    the schedule's figures, the open loop's figures under ``open_loop``, the timings (the
    control step without the speed assignment; plant and logging the rest) and the
    real-time factor (simulated / wall time of the closed loop). Returns (metrics, closed
    loop's :func:`itt_metrics`, open loop's)."""
    closed, opened = outcomes["closed"], outcomes["open"]
    m_closed, m_open = itt_metrics(closed), itt_metrics(opened)
    m_base = itt_metrics(outcomes["baseline"]) if "baseline" in outcomes else None
    sim_s = closed.sim.steps * closed.sim.sampling_time_s
    speed_s = sum(closed.speed_times_ms) / 1e3
    ctrl_s = sum(closed.sim.step_times_ms) / 1e3 - speed_s
    metrics = dict(m_closed)
    metrics.update({
        "leg_follower": controller,
        "travel_time_model": "thesis" if inst.lane_loss_s is None else "lane-profile",
        "arrival_margin_s": float(scenario.fleet.arrival_margin_s),
        "scheduling": {"solver": scenario.scheduling.solver, "status": initial.status, "objective": initial.objective,
                       "solve_time_s": t_sched, "mip_gap": initial.mip_gap, "vessels_used": initial.schedule.vessels_used,
                       "validator_ok": not violations, "violations": violations,
                       "stopped_by": initial.stopped_by},
        "constraint_violations": limit_violations(m_closed),
        "open_loop": _loop_block(m_open),
        "timing_s": {"total": time.perf_counter() - t_job, "scheduling": t_sched, "closed_loop": timings["closed"],
                     "open_loop": timings["open"], "closed_speed_assignment": speed_s,
                     "closed_control": ctrl_s, "closed_plant_and_logging": timings["closed"] - speed_s - ctrl_s},
        "real_time_factor_closed": sim_s / max(timings["closed"], 1e-9),
        "complete": True,  # written only when both loops ended (an interrupted job writes nothing)
    })
    if m_base is not None:
        metrics["baseline"] = {**_loop_block(m_base), "dispatcher": "rule-based (nearest vessel, earliest due first, fixed cruise speed)"}
        metrics["timing_s"]["baseline"] = timings["baseline"]
    return metrics, m_closed, m_open


def wall_clock_free(metrics):
    """A metrics object (or any part of one) without the entries that depend on the wall clock:
    ``timing_s``, ``resources``, ``solve_time_s``, real-time factors and every key ending in ``_ms``
    or naming ``wall``. Two runs of one file must agree on the rest, however they were run
    (``--jobs``, the machine's load)."""
    if isinstance(metrics, dict):
        return {k: wall_clock_free(v) for k, v in metrics.items()
                if k not in ("timing_s", "resources", "solve_time_s") and not k.startswith("real_time_factor")
                and not k.endswith("_ms") and "wall" not in k}
    if isinstance(metrics, list):
        return [wall_clock_free(v) for v in metrics]
    return metrics


#: the figures of a loop other than the closed one that metrics.json keeps (``open_loop``, ``baseline``)
LOOP_KEYS = ("non_performance_rate", "delayed_teu", "min_berth_interval_s", "max_load_teu", "min_pairwise_distance_m",
             "separation_breaches", "separation_episodes", "least_separation", "recoveries", "berth_waiting",
             "requests_delivered", "port_day", "requests")


def _loop_block(m: dict) -> dict:
    """metrics.json's block of a loop beside the closed one: :data:`LOOP_KEYS`, traffic, limit steps."""
    return {**{k: m[k] for k in LOOP_KEYS if k in m}, **{k: m[k] for k in TRAFFIC_METRIC_KEYS if k in m},
            "constraint_violations": limit_violations(m)}


def _write_outputs(out: Path, scenario, inst, initial, t_sched: float, outcomes: dict, timings: dict,
                   all_metrics: tuple[dict, dict, dict], controller: str) -> None:
    """The folder: both results tables and events.json (separation breaches with both vessels'
    states, :func:`~waterborne.sim.itt.itt_events`), schedule.json, requests.json, the figures
    (:func:`_figures`), with traffic each loop's encounters (:func:`_write_traffic`), metrics.json,
    then report.html with the summary table (:func:`_summary_rows`), the schedule and an
    interactive replay."""
    closed, opened = outcomes["closed"], outcomes["open"]
    metrics, m_closed, m_open = all_metrics
    for name, outcome in outcomes.items():
        _write_table(out / LOOP_FOLDERS[name], outcome.sim)
    metrics["resources"] = _resources(out, outcomes)
    write_json(out / "schedule.json", {"status": initial.status, "objective": initial.objective,
                                       **initial.schedule.to_dict(inst)})
    base = outcomes.get("baseline")
    loops = {"closed": m_closed["requests"], "open": m_open["requests"]}
    if base is not None:
        loops["baseline"] = metrics["baseline"]["requests"]
        write_json(out / "baseline" / "events.json", itt_events(base))
    write_json(out / "requests.json", loops)
    write_json(out / "events.json", itt_events(closed))
    write_json(out / "open_loop" / "events.json", itt_events(opened))
    loop_metrics = {"closed": m_closed, "open": m_open, **({"baseline": metrics["baseline"]} if base is not None else {})}
    figs = _figures(out, inst, initial, outcomes, loop_metrics)
    records = _write_traffic(out, outcomes)
    if records:
        figs += _encounter_figures(out, closed, records["closed"])
    write_json(out / "metrics.json", metrics)
    summary = _summary_rows(scenario, inst, initial, t_sched, timings, all_metrics, controller)
    if base is not None:
        summary += _baseline_rows(m_closed, metrics["baseline"])
    if records:
        summary += _traffic_summary_rows(m_closed, m_open)
    sched_rows = [dict(visit, vessel=v["vessel"]) for v in initial.schedule.to_dict(inst)["vessels"] for visit in v["visits"]]
    rep.write_report(out, f"waterborne: {scenario.name}", summary, metrics, figs, sched_rows,
                     {"closed": m_closed["requests"], "open": m_open["requests"]}, replay=rep.replay_html(closed))


def _write_table(folder: Path, sim) -> None:
    """A loop's results table: already streamed to ``results.parquet`` (nothing left to do), or
    ``results.csv`` now."""
    if sim.results_file is None:
        atomic_write_text(folder / "results.csv", table_csv(sim))


def _resources(out: Path, outcomes: dict) -> dict:
    """metrics.json's ``resources``: the process's peak resident memory so far (``ru_maxrss``, every
    loop held in memory) and the largest child process's (``peak_rss_mb_worker``: the loops'
    workers when they ran in worker processes; absent when the process never had a child); per
    loop its table's rows, in-memory size, file and file size, the median step wall time of each
    tenth of the loop and the resident memory of the loop's process at the start of each simulated
    hour (``rss_mb_by_hour``, :data:`~waterborne.sim.harness.MEMORY_SAMPLE_S`)."""
    rss_mb, worker_mb = peak_memory_mb(), peak_memory_mb(children=True)
    tables = {}
    for name, o in outcomes.items():
        cols = o.sim.columns
        nbytes = cols.nbytes() if hasattr(cols, "nbytes") else None
        file = "results.parquet" if o.sim.results_file is not None else "results.csv"
        path = out / LOOP_FOLDERS[name] / file
        tables[name] = {"rows": len(cols["t_s"]), "columns": len(cols),
                        "memory_mb": None if nbytes is None else nbytes / 2**20, "file": file,
                        "file_mb": path.stat().st_size / 2**20 if path.exists() else None,
                        "step_wall_ms_by_tenth": _tenths(o.sim.step_wall_ms),
                        "rss_mb_by_hour": [round(mb, 1) for _, mb in o.sim.memory_mb]}
    return {"peak_rss_mb": rss_mb, **({"peak_rss_mb_worker": worker_mb} if worker_mb > 0 else {}), "tables": tables}


def _tenths(samples: list[float]) -> list[float] | None:
    """Median of each tenth of a loop's steps, in order (step time against simulated time)."""
    if len(samples) < 10:
        return None
    import numpy as np

    return [float(np.median(part)) for part in np.array_split(np.asarray(samples, float), 10)]


def _figures(out: Path, inst, initial, outcomes: dict, loop_metrics: dict | None = None) -> list[tuple[str, Path]]:
    """The report's figures of ch. 7 (7.4, 7.6-7.8, 7.10-7.14), written into ``out``, with their captions;
    given the loops' metrics ({mode: metrics object}), the port-day figure too (issue 14,
    :func:`~waterborne.report.port_day.plot_port_day`)."""
    closed, opened = outcomes["closed"], outcomes["open"]
    figs = [
        ("Fleet tracks (closed loop)", rep.plot_fleet_map(closed, out / "fleet_map.png")),
        ("Request execution: closed vs open loop (Figures 7.10–7.11)", rep.plot_request_execution(outcomes, out / "requests.png")),
        ("Initial schedule (Figure 7.4)", plot_vessel_timeline(inst, initial.schedule, out / "schedule_timeline.png")),
        ("Berth occupation, initial schedule (Figure 7.12)", plot_berth_gantt(inst, initial.schedule, out / "berths_initial.png")),
    ]
    if closed.schedules:
        t_snap, snap = closed.schedules[0]
        figs.append((f"Berth occupation, schedule at t = {t_snap:.0f} s (Figure 7.13)", plot_berth_gantt(inst, snap, out / "berths_realtime.png")))
    figs += [
        ("Actual berth occupation, closed loop (Figure 7.14)", rep.plot_actual_berths(closed, out / "berths_actual.png")),
        ("Actual berth occupation, open loop", rep.plot_actual_berths(opened, out / "berths_actual_open.png")),
        ("Cargo on board, initial schedule (Figure 7.6)", plot_cargo_on_board(inst, initial.schedule, out / "cargo_scheduled.png")),
        ("Cargo on board, actual (closed loop)", rep.plot_cargo(closed, out / "cargo_actual.png")),
        ("Velocities and forces (Figures 7.7–7.8)", rep.plot_fleet_states(closed, out / "states.png")),
        ("Separation over time (hulls not both moored) against D_s", rep.plot_separation(outcomes, out / "separation.png")),
        ("Waiting per berth before service", rep.plot_berth_waiting(outcomes, out / "berth_waiting.png")),
    ]
    if loop_metrics:
        figs.append(("Port day: TEU delivered, lateness, fleet time and berths, per loop",
                     plot_port_day(loop_metrics, out / "port_day.png", start_s=float(inst.start_time_s))))
    return figs


def _write_traffic(out: Path, outcomes: dict) -> dict[str, list]:
    """With ``[[traffic]]`` (issue 15): every AGV–traffic encounter of each loop, judged from its
    results table (:func:`~waterborne.sim.encounters.evaluate_encounters`, as the simulate job does),
    written to ``traffic/encounters.csv`` (closed loop) and ``open_loop/traffic/encounters.csv``.
    The subfolder keeps ``results.csv`` the only CSV at the top of each loop's folder. Returns
    {"closed": records, "open": records}; {} (and nothing written) without traffic."""
    if not outcomes["closed"].sim.scenario.traffic.vessels:
        return {}
    records = {}
    for mode, folder in (("closed", out), ("open", out / "open_loop")):
        records[mode] = evaluate_encounters(outcomes[mode].sim)
        atomic_write_text(folder / "traffic" / "encounters.csv", encounters_csv(records[mode]))
    return records


#: the report's encounter figures show an encounter that came within this many ship domains (or was judged
#: not compliant); an ITT run has dozens that never came near (46 on ch7_itt_traffic, 5 within two domains)
SHOWN_DOMAINS = 2.0


def _encounter_figures(out: Path, closed, records: list) -> list[tuple[str, Path]]:
    """The simulate job's two encounter figures of the closed loop, under ``traffic/``, for the
    encounters that came within ``SHOWN_DOMAINS`` domains or were judged not compliant (every one is
    in ``traffic/encounters.csv``)."""
    shown = [r for r in records if r.least_distance_m < SHOWN_DOMAINS * r.domain_m or not r.compliant]
    which = f"closed loop; {len(shown)} of {len(records)}: within {SHOWN_DOMAINS:g} domains or not compliant"
    return [(f"Encounters at least distance ({which})",
             encounter_figures.plot_traffic_map(closed.sim, shown, out / "traffic" / "encounter_map.png")),
            (f"Distance to traffic per encounter ({which})",
             encounter_figures.plot_encounters(closed.sim, shown, out / "traffic" / "encounters.png"))]


def _traffic_summary_rows(m_closed: dict, m_open: dict) -> list[dict]:
    """The summary table's traffic rows (encounters judged compliant, collisions, least distance)."""
    def enc(m):
        return f"{m['encounters']['compliant']} of {m['encounters']['total']}"

    return [
        {"figure": "traffic encounters judged compliant (COLREGs, docs/traffic.md)", "closed loop": enc(m_closed),
         "open loop": enc(m_open), "thesis": "–"},
        {"figure": "traffic collisions", "closed loop": str(m_closed["traffic_collisions"]),
         "open loop": str(m_open["traffic_collisions"]), "thesis": "–"},
        {"figure": "least distance to traffic", "closed loop": _fmt_m1(m_closed["min_traffic_distance_m"]),
         "open loop": _fmt_m1(m_open["min_traffic_distance_m"]), "thesis": "–"},
    ]


def _summary_rows(scenario, inst, initial, t_sched: float, timings: dict, all_metrics: tuple[dict, dict, dict],
                  controller: str) -> list[dict]:
    """The report's summary table: closed loop, open loop and the thesis's figure side by side."""
    metrics, m_closed, m_open = all_metrics
    rt = m_closed["realtime_schedules"]
    travel = "d / u (thesis)" if inst.lane_loss_s is None else "d / u + lane time loss"
    return [
        {"figure": "non-performance rate", "closed loop": f"{100 * m_closed['non_performance_rate']:.2f} %",
         "open loop": f"{100 * m_open['non_performance_rate']:.2f} %", "thesis": "0 % / 41.67 %"},
        {"figure": "non-performance the initial schedule plans", "closed loop": f"{100 * m_closed['planned_non_performance_rate']:.2f} %",
         "open loop": "same schedule", "thesis": "0 %"},
        {"figure": "MILP solve time", "closed loop": f"{t_sched:.1f} s ({initial.status})", "open loop": "same schedule",
         "thesis": "127 s (CPLEX)"},
        {"figure": "min berth interval (different vessels)", "closed loop": _fmt_s(m_closed["min_berth_interval_s"]),
         "open loop": _fmt_s(m_open["min_berth_interval_s"]), "thesis": "60 s ≥ T"},
        {"figure": "max load", "closed loop": f"{m_closed['max_load_teu']:.0f} TEU", "open loop": f"{m_open['max_load_teu']:.0f} TEU",
         "thesis": "≤ 4 TEU"},
        {"figure": "least distance between sailing vessels", "closed loop": _fmt_m(m_closed["min_pairwise_distance_m"]),
         "open loop": _fmt_m(m_open["min_pairwise_distance_m"]), "thesis": f"≥ D_s = {scenario.fleet.safety_distance_m:g} m"},
        {"figure": "separation breaches (pair-steps < D_s, hulls not both moored; episodes)",
         "closed loop": _fmt_breaches(m_closed), "open loop": _fmt_breaches(m_open), "thesis": "0"},
        {"figure": "least separation, a moored hull included (pair, time)", "closed loop": _fmt_least(m_closed),
         "open loop": _fmt_least(m_open), "thesis": f"≥ D_s = {scenario.fleet.safety_distance_m:g} m"},
        {"figure": "largest cross-track off the lane centreline (mean / max)", "closed loop": _fmt_lane(m_closed),
         "open loop": _fmt_lane(m_open), "thesis": "–"},
        {"figure": "lane keeping: lane steps in the starboard half / inside the lane (worst vessel)",
         "closed loop": _fmt_keeping(m_closed), "open loop": _fmt_keeping(m_open), "thesis": "–"},
        {"figure": "waiting for a berth (total; stays that held at a holding point)", "closed loop": _fmt_wait(m_closed),
         "open loop": _fmt_wait(m_open), "thesis": "–"},
        {"figure": "control steps without a validated real-time plan", "closed loop": str(m_closed["no_plan_steps"]),
         "open loop": "– (initial schedule)", "thesis": "–"},
        {"figure": "limit violations (steps with ν or τ outside (3.3))", "closed loop": str(limit_violations(m_closed)),
         "open loop": str(limit_violations(m_open)), "thesis": "none"},
        {"figure": "largest share of a speed limit used (u / v / r)", "closed loop": _fmt_use(m_closed),
         "open loop": _fmt_use(m_open), "thesis": "≤ 100 %"},
        {"figure": "wall time / real-time factor", "closed loop": f"{timings['closed']:.1f} s / {metrics['real_time_factor_closed']:.0f}",
         "open loop": f"{timings['open']:.1f} s", "thesis": "–"},
        {"figure": "leg follower", "closed loop": controller, "open loop": controller, "thesis": "fast ADMM (ch. 5)"},
        {"figure": "real-time schedules passing the validator",
         "closed loop": f"{rt['validated'] - rt['failing']} of {rt['validated']}", "open loop": "none made", "thesis": "–"},
        {"figure": "travel time model of the initial schedule", "closed loop": travel, "open loop": travel,
         "thesis": "d / u"},
    ]


def _baseline_rows(m_closed: dict, m_base: dict) -> list[dict]:
    """Summary rows of the rule-based dispatcher beside the closed loop (issue 14): its figure in the
    'open loop' column, the closed loop's beside it."""
    def day(m, key):
        return m["port_day"][key]

    def epk(m):
        v = day(m, "energy_kJ_per_teu_km")
        return "–" if v is None else f"{v:.4g} kJ"

    return [
        {"figure": "rule-based dispatcher (baseline) vs closed loop: non-performance", "closed loop": f"{100 * m_closed['non_performance_rate']:.2f} %",
         "open loop": f"baseline {100 * m_base['non_performance_rate']:.2f} %", "thesis": "–"},
        {"figure": "... separation breaches / limit steps", "closed loop": f"{m_closed['separation_breaches']} / {limit_violations(m_closed)}",
         "open loop": f"baseline {m_base['separation_breaches']} / {m_base['constraint_violations']}", "thesis": "–"},
        {"figure": "... TEU delivered per hour", "closed loop": f"{day(m_closed, 'teu_per_hour'):.1f}",
         "open loop": f"baseline {day(m_base, 'teu_per_hour'):.1f}", "thesis": "–"},
        {"figure": "... energy per TEU·km (Σ ½νᵀMν)", "closed loop": epk(m_closed), "open loop": f"baseline {epk(m_base)}", "thesis": "–"},
    ]


def _fmt_use(metrics: dict) -> str:
    use = [max(v["speed_limit_use"][c] for v in metrics["vessels"].values()) for c in ("u", "v", "r")]
    return " / ".join(f"{100 * x:.1f} %" for x in use)


def _fmt_breaches(metrics: dict) -> str:
    return f"{metrics['separation_breaches']} ({metrics['separation_episodes']} episodes)"


def _fmt_least(metrics: dict) -> str:
    least = metrics.get("least_separation")
    if least is None:
        return "–"
    a, b = least["vessels"]
    return f"{least['distance_m']:.1f} m, {a}–{b} at t = {least['t_s']:.0f} s"


def _per_vessel(metrics: dict, key: str) -> dict[str, dict]:
    """Vessel -> its ``key`` figures, for the vessels that have them."""
    return {vid: v[key] for vid, v in metrics["vessels"].items() if key in v}


def _fmt_lane(metrics: dict) -> str:
    """The largest per-vessel mean and the largest per-vessel max of ``lane_cross_track_m``, with their vessels."""
    lanes = _per_vessel(metrics, "lane_cross_track_m")
    if not lanes:
        return "–"
    vm, vx = max(lanes, key=lambda v: lanes[v]["mean"]), max(lanes, key=lambda v: lanes[v]["max"])
    return f"{lanes[vm]['mean']:.1f} m ({vm}) / {lanes[vx]['max']:.1f} m ({vx})"


def _fmt_keeping(metrics: dict) -> str:
    """The smallest per-vessel shares of lane steps in the starboard half and inside the lane, with their vessels."""
    keep = _per_vessel(metrics, "lane_keeping")
    if not keep:
        return "–"
    vs, vi = min(keep, key=lambda v: keep[v]["starboard_share"]), min(keep, key=lambda v: keep[v]["inside_share"])
    return f"{100 * keep[vs]['starboard_share']:.0f} % ({vs}) / {100 * keep[vi]['inside_share']:.0f} % ({vi})"


def _fmt_wait(metrics: dict) -> str:
    rows = metrics.get("berth_waiting") or {}
    total = sum(r["waited_s"] for r in rows.values())
    held = sum(r["held"] for r in rows.values())
    stays = sum(r["stays"] for r in rows.values())
    return f"{total:.0f} s; {held} of {stays} stays"


def _fmt_s(v):
    return "–" if v is None else f"{v:.0f} s"


def _fmt_m(v):
    return "–" if v is None else f"{v:.0f} m"


def _fmt_m1(v):
    return "–" if v is None else f"{v:.1f} m"


@dataclass
class RunOutcome:
    """What the main job did: the scenario's name, the metrics written (closed loop, the open
    loop's under ``open_loop``; None-free), whether it was the LOS fallback of a scenario without
    requests, and what never arrived (vessel -> undelivered requests, or vessels without a
    request that missed their destination)."""

    scenario: str
    metrics: dict
    baseline_only: bool = False
    not_arrived: dict[str, list[str]] = field(default_factory=dict)


def default_jobs() -> int:
    """Worker processes of ``waterborne run`` by default: one per loop (at most three: closed, open,
    baseline), at most one per CPU of this process."""
    try:
        cpus = len(os.sched_getaffinity(0))
    except (AttributeError, OSError):
        cpus = os.cpu_count() or 1
    return max(1, min(3, cpus))


def run_main(scenario_path: str | Path | None = None, out_dir: str | Path = "out/run", controller: str | None = None,
             travel_time_model: str | None = None, progress: bool = False, overwrite: bool = False,
             log: Callable[[str], None] = print, table_format: str = "auto", jobs: int | None = 1) -> RunOutcome:
    """``waterborne run``: the main job on a scenario file (default: the embedded ch. 7 scenario).

    The leg follower, the table format and the output folder are checked before anything is
    computed; ``jobs`` worker processes run the loops (:func:`run_job`; None: one per loop, at most
    one per CPU, :func:`default_jobs`). A run that streamed its tables to Parquet and stopped early (Ctrl-C, an error)
    leaves what it wrote in ``OUT.partial`` (:func:`keep_partial`); ``OUT`` itself stays as it was.
    """
    controller = controller or LEG_FOLLOWERS[0]
    check_controller(controller, leg_follower=True)
    jobs = default_jobs() if jobs is None else jobs
    if int(jobs) < 1:
        raise WaterborneError(f"--jobs {jobs}: expected a number of worker processes >= 1")
    path = scenario_path or default_scenario_path()
    scn = load_scenario(path)
    for w in scn.warnings:
        log(f"warning: {w}")
    parquet_wanted(table_format, 0)
    folder = OutputFolder(out_dir, job="run", scenario=path, overwrite=overwrite)
    if not scn.requests:
        log(f"{scn.name}: no transport requests, running the LOS baseline on its tasks")
        with folder as tmp:
            _, metrics = run_simulation(scn, "los", out_dir=tmp, progress=progress)
        return RunOutcome(scn.name, metrics, True, {v: [] for v in never_arrived(scn, metrics, "los")})
    with folder as tmp:
        remove = interrupt.on_hard_exit(lambda: keep_partial(tmp, folder.target))
        try:
            metrics = run_job(scn, tmp, progress=progress, controller=controller, travel_time_model=travel_time_model,
                              log=log, table_format=table_format, jobs=jobs)
        except BaseException as exc:
            if isinstance(exc, KeyboardInterrupt):
                interrupt.acknowledge()
            where = keep_partial(tmp, folder.target)
            if where is not None:
                interrupt.set_note(f"partial results in {where} (results.partial.json says up to which simulated time); "
                                   + ("previous output in " + folder.shown + " kept" if folder.previous else f"nothing in {folder.shown}"))
            raise
        finally:
            remove()
    return RunOutcome(scn.name, metrics, False, undelivered(metrics))


#: the marker of a folder of partial results (``OUT.partial``)
PARTIAL_MARKER = ".waterborne-partial.json"


def keep_partial(tmp: Path, target: Path) -> Path | None:
    """Move the streamed tables of a run that stopped early out of its temporary folder (which the
    output folder then removes, :mod:`waterborne.jobs.folders`) into ``TARGET.partial``: each
    loop's ``results.parquet`` (complete, or partial with its ``results.partial.json``) and a
    ``metrics.json`` with ``"complete": false`` and, per loop, up to which simulated time its table
    goes. An older ``TARGET.partial`` of this project is replaced; a folder of that name that this
    project did not write is left alone (and nothing is kept). Returns the folder, or None when
    no table had been streamed."""
    import shutil

    from waterborne.sim.results import PARQUET_NAME, read_partial

    tmp, target = Path(tmp), Path(target)
    found = {name: tmp / sub for name, sub in LOOP_FOLDERS.items() if (tmp / sub / PARQUET_NAME).is_file()}
    if not found:
        return None
    dest = target.with_name(target.name + ".partial")
    if dest.exists():
        if not (dest / PARTIAL_MARKER).is_file():
            return None
        shutil.rmtree(dest)
    loops = {}
    for name, folder in found.items():
        marker = read_partial(folder) or {"complete": True, "loop": name, "file": PARQUET_NAME}
        (dest / LOOP_FOLDERS[name]).mkdir(parents=True, exist_ok=True)
        os.replace(folder / PARQUET_NAME, dest / LOOP_FOLDERS[name] / PARQUET_NAME)
        if not marker.get("complete", False):
            write_json(dest / LOOP_FOLDERS[name] / "results.partial.json", marker)
        loops[name] = marker
    write_json(dest / PARTIAL_MARKER, {"job": "run", "complete": False})
    write_json(dest / "metrics.json", {"complete": False, "loops": loops,
                                       "note": "a run stopped before its end: only the streamed results tables are here"})
    return dest

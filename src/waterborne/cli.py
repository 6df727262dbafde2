"""The ``waterborne`` command: argument parsing and printing over :mod:`waterborne.jobs`.

    waterborne validate FILE                         check a scenario file
    waterborne simulate SCENARIO --controller NAME   simulate a scenario under a controller
    waterborne schedule SCENARIO                     solve the ITT scheduling problem
    waterborne run [SCENARIO]                        the main job: schedule + closed loop + report
    waterborne pdptw INSTANCE --time-limit S         solve a Li & Lim PDPTW instance
    waterborne sweep SCENARIO --set KEY=VALUES       run many variants of a scenario in parallel
    waterborne make-port PORT --out FILE             a port file's berths with a generated fleet and requests
    waterborne fleet-size PORT --vessels A:B         how many vessels a port day needs (a sweep of fleets and seeds)

Exit status: 0 done, 1 an error (the message names the file, key or option), 2 bad
arguments, 3 simulate/run ended with a vessel that never arrived (said on the last line),
130 interrupted (Ctrl-C; one line says what was left).
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path

from waterborne import __version__
from waterborne.errors import WaterborneError

#: exit status of simulate/run when a vessel never arrived (the last line says which)
EXIT_NOT_ARRIVED = 3

EPILOG = ("exit status: 0 done, 1 error, 2 bad arguments, 3 a vessel never arrived (simulate, run), "
          "130 interrupted. Output folders (--out) are written whole or not at all; a folder holding "
          "another job's or scenario's output, or foreign files, is refused unless --overwrite is given.")
OVERWRITE_HELP = ("replace an --out folder that holds another job's or scenario's output or files waterborne "
                  "did not write (the same job on the same scenario replaces its own folder anyway)")


def _positive_seconds(text: str) -> float:
    """argparse type: a finite number of seconds > 0."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number of seconds > 0, got {text!r}") from None
    if not (math.isfinite(value) and value > 0):
        raise argparse.ArgumentTypeError(f"expected a finite number of seconds > 0, got {text}")
    return value


def _int_at_least(lo: int):
    """argparse type: an integer >= ``lo``."""
    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected an integer >= {lo}, got {text!r}") from None
        if value < lo:
            raise argparse.ArgumentTypeError(f"expected an integer >= {lo}, got {value}")
        return value
    return parse


def _number_list(text: str) -> list[tuple[str, float | None]]:
    """argparse type: ``a,b`` or ``a:w,b:w`` -> [(a, w or None), ...] (labels kept as written)."""
    out: list[tuple[str, float | None]] = []
    for item in text.split(","):
        label, sep, weight = item.strip().partition(":")
        if not label or (sep and not weight):
            raise argparse.ArgumentTypeError(f"expected LABEL or LABEL:WEIGHT items separated by commas, got {text!r}")
        try:
            out.append((label, float(weight) if sep else None))
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected a number after ':' in {item!r}") from None
    return out


def _range_pair(text: str) -> tuple[float, float]:
    """argparse type: ``MIN:MAX`` seconds."""
    lo, sep, hi = text.partition(":")
    try:
        return float(lo), float(hi if sep else lo)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected MIN:MAX seconds, got {text!r}") from None


def _add_make_port(sub) -> None:
    """The make-port subcommand's options (defaults: the busy port, scenarios/ch7_busy_port.toml)."""
    g = sub.add_parser("make-port", help="write a scenario: a port file's berths and lanes with a generated fleet and "
                                         "requests (docs/port_generator.md)")
    g.add_argument("port", help="port file: any scenario TOML with [[berths]], [[lanes]] and [scheduling]")
    g.add_argument("--out", required=True, help="scenario file to write (.toml)")
    g.add_argument("--vessels", type=_int_at_least(1), default=6, help="fleet size >= 1 (default 6)")
    g.add_argument("--requests", type=_int_at_least(1), default=None,
                   help="number of requests >= 1 (default 24; not with --teu-per-day)")
    g.add_argument("--horizon", type=_positive_seconds, default=3600.0, help="scheduling horizon in s (default 3600)")
    g.add_argument("--seed", type=_int_at_least(0), default=11, help="seed of the draws and meta.seed (default 11)")
    g.add_argument("--name", default=None, help="meta.name (default: the stem of --out)")
    g.add_argument("--teu", type=_number_list, default=None,
                   help="volumes in TEU, optionally weighted: 1,2 (default, equally likely) or 1:3,2:1")
    g.add_argument("--origin-weights", type=_number_list, default=None, metavar="BERTH:W,...",
                   help="relative weight of berths as origins (unnamed berths 1, 0 excludes; default uniform)")
    g.add_argument("--destination-weights", type=_number_list, default=None, metavar="BERTH:W,...",
                   help="relative weight of berths as destinations (as --origin-weights)")
    g.add_argument("--release-fraction", type=float, default=None,
                   help="releases uniform in [0, FRACTION * horizon] (default 0.75)")
    g.add_argument("--slack", type=_range_pair, default=None, metavar="MIN:MAX",
                   help="due-time slack uniform in [MIN, MAX] s (default 600:1500)")
    g.add_argument("--planning-speed", type=float, default=None,
                   help="due times allow d_od / this speed in m/s of sailing (default 4)")
    g.add_argument("--margin", type=float, default=None, help="due times add this many s (default 120)")
    d = g.add_argument_group("port-day demand model (docs/port_generator.md; any of these options selects it, "
                             "instead of --teu, --release-fraction, --slack, --planning-speed, --margin)")
    d.add_argument("--port-day", action="store_true", help="the port-day model with the defaults below")
    d.add_argument("--teu-per-day", type=float, default=None, metavar="TEU",
                   help="daily TEU volume: requests = round(TEU * horizon / 86400 s / mean size) (instead of --requests)")
    d.add_argument("--terminals", default=None, metavar="[NAME=]B[+B...][:SIZE],...",
                   help="berths grouped into terminals with sizes (quay m, ha, TEU/year: only ratios matter), e.g. "
                        "ECT=2+4:3600,HPD=3:1600; P(origin, destination) ~ size x size, never within one terminal "
                        "(default: berths named alike up to a trailing '(...)' are one terminal, its size its number of "
                        "berths; a size left out is the terminal's berth count)")
    d.add_argument("--sizes", default=None, metavar="DIST",
                   help="request sizes on 1..Q TEU (Q: vessel capacity): uniform (default), geometric:P "
                        "(P(k) ~ (1-P)^(k-1)) or SIZE:WEIGHT,... e.g. 1:4,2:3,3:2,4:1")
    d.add_argument("--lead-time", type=_range_pair, default=None, metavar="MIN:MAX",
                   help="release - announced uniform in [MIN, MAX] s; announced_s = max(0, release - lead) (default 0:1800)")
    d.add_argument("--window", type=_range_pair, default=None, metavar="MIN:MAX",
                   help="due - release uniform in [MIN, MAX] s (default 1800:3600)")
    g.add_argument("--time-limit", type=_positive_seconds, default=None,
                   help="[scheduling] time_limit_s, the heuristic's safety cap (default max(60, 2.5 s per request))")
    g.add_argument("--max-wait", type=float, default=None, help="[scheduling] max_wait_s, w_max (default: the port file's)")
    g.add_argument("--max-delay", type=float, default=None, help="[scheduling] max_delay_s, d_max (default: the port file's)")
    g.add_argument("--admm-max-iterations", type=int, default=None, metavar="J",
                   help="[controller.admm] and [controller.fast_admm] max_iterations, j_max (default: the port file's)")
    g.add_argument("--overwrite", action="store_true", help="replace --out when it exists")


def _add_engine_options(p) -> None:
    """--engine, --address, --resume: where a sweep's variants run and how it survives (docs/sweeps.md)."""
    p.add_argument("--engine", default="local", help="local (a process pool on this machine, the default) or ray "
                                                      "(one Ray task per variant; pip install \".[ray]\")")
    p.add_argument("--address", default=None, help="with --engine ray: a running cluster (auto, HOST:PORT of "
                                                   "'ray start --head', or ray://HOST:10001); default: a local Ray "
                                                   "started and stopped by the command")
    p.add_argument("--resume", action="store_true", help="continue the sweep in --out: keep the variants that ran "
                                                         "without error, run the others")


def _add_fleet_size(sub) -> None:
    """The fleet-size subcommand (a sweep of generated fleets underneath, docs/sweeps.md)."""
    f = sub.add_parser("fleet-size", help="how many vessels a port day needs: non-performance, TEU/h, energy/TEU and "
                                          "utilisation per fleet size over seeds; writes fleet_size.csv/json/png")
    f.add_argument("scenario", help="port scenario (its berths, lanes and settings; the fleet and requests are "
                                    "generated as make-port does)")
    f.add_argument("--vessels", required=True, metavar="A:B", help="fleet sizes A to B (integers, 1 <= A <= B)")
    f.add_argument("--seeds", default="1:3", metavar="A:B", help="demand and disturbance seeds A to B (default 1:3)")
    f.add_argument("--requests", type=_int_at_least(1), default=None,
                   help="requests per day (default: as many as the scenario has)")
    f.add_argument("--horizon", type=_positive_seconds, default=None,
                   help="scheduling horizon in s (default: the scenario's duration less the generator's tail)")
    f.add_argument("--target", type=float, default=0.05, help="target non-performance rate (default 0.05)")
    f.add_argument("--confidence", type=float, default=0.9,
                   help="one-sided confidence that the mean non-performance over days meets the target (default 0.9)")
    f.add_argument("--controller", default=None, help="the leg follower (default dppf-ata-fast)")
    f.add_argument("--jobs", type=int, default=None, help="workers (as for sweep)")
    _add_engine_options(f)
    f.add_argument("--out", default="out/fleet_size", help="output folder (default: out/fleet_size)")
    f.add_argument("--overwrite", action="store_true", help=OVERWRITE_HELP)


def _parser() -> argparse.ArgumentParser:
    from waterborne.control import registry  # names only: imports no solver library

    p = argparse.ArgumentParser(
        prog="waterborne",
        description="Plan and control fleets of waterborne AGVs for inter-terminal transport "
        "(scheduling, predictive path following, distributed MPC). Scenarios are TOML files; "
        "see docs/scenario_format.md.",
        epilog=EPILOG,
    )
    p.add_argument("--version", action="version", version=f"waterborne {__version__}")
    sub = p.add_subparsers(dest="command", metavar="COMMAND")

    v = sub.add_parser("validate", help="check a scenario file; prints 'ok' or every problem (exit 1)")
    v.add_argument("file", help="scenario TOML file")

    s = sub.add_parser("simulate", help="simulate a scenario under one controller; writes results.csv, metrics.json, PNGs")
    s.add_argument("scenario", help="scenario TOML file")
    s.add_argument("--controller", default="los", help=f"{registry.help_text()} (default: los)")
    s.add_argument("--out", default="out/simulate", help="output folder (default: out/simulate)")
    s.add_argument("--duration", type=_positive_seconds, default=None, help="simulated seconds > 0 (default: the scenario's)")
    s.add_argument("--quiet", action="store_true", help="no progress bar")
    s.add_argument("--overwrite", action="store_true", help=OVERWRITE_HELP)

    te = sub.add_parser("traffic-encounters", help="write trafficgen's standard COLREGs encounter set as JSON "
                        "(needs the 'traffic' extra); a scenario runs one with [traffic_situation] json = FILE")
    te.add_argument("--out", default="out/encounters", help="output folder (default: out/encounters)")
    te.add_argument("--seed", type=int, default=2, help="seed of trafficgen's draws (default: 2)")
    te.add_argument("--overwrite", action="store_true", help=OVERWRITE_HELP)

    c = sub.add_parser("schedule", help="schedule the scenario's transport requests; writes schedule.json, metrics.json, PNGs")
    c.add_argument("scenario", help="scenario TOML file")
    c.add_argument("--out", default="out/schedule", help="output folder (default: out/schedule)")
    c.add_argument("--solver", choices=["milp", "heuristic"], default=None,
                   help="exact MILP (HiGHS) or the large-scale heuristic (default: the scenario's [scheduling] solver)")
    c.add_argument("--time-limit", type=_positive_seconds, default=None, help="solver time limit in seconds (the heuristic: a safety cap on its iteration budget)")
    c.add_argument("--overwrite", action="store_true", help=OVERWRITE_HELP)

    r = sub.add_parser("run", help="the main job: schedule, closed-loop simulation, open-loop comparison, report.html")
    r.add_argument("scenario", nargs="?", default=None, help="scenario TOML file (default: the embedded ch. 7 port scenario)")
    r.add_argument("--out", default="out/run", help="report folder (default: out/run)")
    r.add_argument("--controller", default=registry.LEG_FOLLOWERS[0],
                   help=f"leg follower: {registry.help_text(leg_follower=True)} (default: {registry.LEG_FOLLOWERS[0]}, "
                        "the fast-ADMM fleet MPC)")
    r.add_argument("--travel-time", choices=("thesis", "lane-profile"), default=None,
                   help="travel times of the initial schedule: d/u (thesis) or d/u + each lane's time loss "
                        "(default: the scenario's [scheduling] travel_time_model)")
    r.add_argument("--quiet", action="store_true", help="no progress bar")
    r.add_argument("--format", choices=("auto", "csv", "parquet"), default="auto",
                   help="results tables: csv (written at the end), parquet (written as the run goes), or auto: "
                        "parquet for a loop that may log over 50,000 rows, else csv (default; docs/outputs.md)")
    r.add_argument("--overwrite", action="store_true", help=OVERWRITE_HELP)
    r.add_argument("--jobs", type=int, default=None,
                   help="worker processes for the loops (closed, open, baseline) at once; 1: one after the other "
                        "(default: one per loop, at most one per CPU)")

    w = sub.add_parser("sweep", help="run many variants of a scenario (--set KEY=VALUES) in parallel; writes sweep.csv, sweep.png")
    w.add_argument("scenario", help="scenario TOML file")
    w.add_argument("--set", action="append", metavar="KEY=VALUES",
                   help="a dotted scenario key and its values: comma list of TOML literals, a:b (integers) or "
                        "a:b:n (n floats); repeat for a Cartesian product, e.g. --set meta.seed=1:5 "
                        "--set environment.force_std_N=0,2e5")
    w.add_argument("--job", choices=("simulate", "run"), default="simulate",
                   help="simulate: one controller per variant; run: the main job (schedule, closed and open loop)")
    w.add_argument("--controller", default=None,
                   help="simulate: the controller (default los); run: the leg follower (default dppf-ata-fast)")
    w.add_argument("--jobs", type=int, default=None,
                   help="workers: local processes (default: min(2, CPUs)) or Ray tasks in flight (default: 2 on a "
                        "local Ray, the cluster's CPUs with --address)")
    _add_engine_options(w)
    w.add_argument("--out", default="out/sweep", help="output folder (default: out/sweep)")
    w.add_argument("--summary-only", action="store_true", help="write only the sweep table and figure, not each variant's outputs")
    w.add_argument("--overwrite", action="store_true", help=OVERWRITE_HELP)

    _add_fleet_size(sub)

    _add_make_port(sub)

    d = sub.add_parser("pdptw", help="solve a Li & Lim PDPTW instance; last line is a JSON summary")
    d.add_argument("instance", help="instance file in the Li & Lim format")
    d.add_argument("--time-limit", type=_positive_seconds, default=60.0, help="seconds > 0 (default 60)")
    return p


def main(argv: list[str] | None = None) -> int:
    """Run one command; Ctrl-C stops it within about a second with one line and exit 130."""
    from waterborne import interrupt

    # SIGINT is blocked and watched before any solver library is imported (waterborne.interrupt)
    with interrupt.sigint_guard():
        try:
            return _main(argv)
        except (KeyboardInterrupt, Exception) as exc:
            # a Ctrl-C raised inside a C extension can come back wrapped (CasADi: "SystemError:
            # ... returned a result with an exception set"): after a Ctrl-C, any error is the interrupt
            if not (isinstance(exc, KeyboardInterrupt) or interrupt.requested()):
                raise
            interrupt.acknowledge()
            if interrupt.finish():
                sys.stdout.flush()
                print(interrupt.message(), file=sys.stderr, flush=True)
            return interrupt.EXIT_CODE


def _main(argv: list[str] | None) -> int:
    parser = _parser()
    args = parser.parse_args(argv)
    if args.command is None:
        parser.print_help()
        return 0
    try:
        if args.command == "validate":
            from waterborne.scenario import validate_main

            return validate_main(args.file)
        return COMMANDS[args.command](args)
    except WaterborneError as exc:
        from waterborne import interrupt

        if interrupt.requested():  # an error on the way out of a Ctrl-C is the Ctrl-C
            raise KeyboardInterrupt from exc
        print(f"error: {exc}", file=sys.stderr)
        return 1


def _simulate(args) -> int:
    from waterborne.jobs import simulate_job

    done = simulate_job(args.scenario, args.controller, args.out, duration_s=args.duration, progress=not args.quiet,
                        overwrite=args.overwrite)
    m = done.metrics
    print(f"{done.scenario}: {done.controller}, {m['steps']} steps, {m['wall_time_s']:.2f} s wall "
          f"(real-time factor {m['real_time_factor']:.0f})")
    for vid, vm in m["vessels"].items():
        arr = vm["arrival_time_s"]
        print(f"  vessel {vid}: arrival {'-' if arr is None else f'{arr:.0f} s'}, mean cross-track "
              f"{vm['mean_cross_track_m']:.2f} m, energy {vm['energy_kJ']:.3g} kJ, violations {vm['constraint_violations']}")
    if m.get("min_pairwise_distance_m") is not None:
        print(f"  min pairwise distance {m['min_pairwise_distance_m']:.1f} m")
    if "encounters" in m:
        print(f"  {_traffic_line(m)}")
    print(f"outputs in {Path(args.out).resolve()}")
    if done.not_arrived:
        many = len(done.not_arrived) > 1
        end = m["steps"] * m["sampling_time_s"]
        print(f"not arrived: vessel{'s' if many else ''} {', '.join(done.not_arrived)} never reached "
              f"{'their destinations' if many else 'its destination'} in {end:.0f} simulated s "
              f"(exit status {EXIT_NOT_ARRIVED})")
        return EXIT_NOT_ARRIVED
    return 0


def _traffic_line(m: dict, label: str = "traffic") -> str:
    """The summary line of a metrics block with traffic (issue 15): encounters, collisions, least distance."""
    enc, least = m["encounters"], m["min_traffic_distance_m"]
    return (f"{label}: {enc['compliant']} of {enc['total']} encounters compliant, {m['traffic_collisions']} collisions, "
            f"least distance {'-' if least is None else f'{least:.1f} m'}")


def _traffic_encounters(args) -> int:
    from waterborne.jobs.simulate import traffic_encounters_job

    for p in traffic_encounters_job(args.out, seed=args.seed, overwrite=args.overwrite):
        print(p)
    return 0


def _schedule(args) -> int:
    from waterborne.jobs import schedule_job

    done = schedule_job(args.scenario, args.out, args.solver, args.time_limit, overwrite=args.overwrite)
    m = done.metrics
    print(f"{done.scenario}: {done.result.status}, objective {m['objective']:.6g}, {m['vessels_used']} vessels, "
          f"{done.result.solve_time_s:.2f} s, validator {'ok' if done.ok else 'FAILED'}")
    for v in m["violations"]:
        print(f"  violation: {v}")
    return 0 if done.ok else 1


def _run(args) -> int:
    if args.jobs is None or args.jobs > 1:
        _one_blas_thread()
    from waterborne.jobs import run_main

    done = run_main(args.scenario, args.out, controller=args.controller, travel_time_model=args.travel_time,
                    progress=not args.quiet, overwrite=args.overwrite, table_format=args.format, jobs=args.jobs)
    m = done.metrics
    if done.baseline_only:
        if "encounters" in m:
            print(f"  {_traffic_line(m)}")
        print(f"outputs in {Path(args.out).resolve()}")
        if done.not_arrived:
            print(f"not arrived: vessel(s) {', '.join(done.not_arrived)} never reached the destination "
                  f"(exit status {EXIT_NOT_ARRIVED})")
            return EXIT_NOT_ARRIVED
        return 0
    print(f"non-performance: closed loop {100 * m['non_performance_rate']:.2f} %, "
          f"open loop {100 * m['open_loop']['non_performance_rate']:.2f} % (thesis: 0 % vs 41.67 %); "
          f"limit violations {m['constraint_violations']} / {m['open_loop']['constraint_violations']}")
    if "baseline" in m:
        b = m["baseline"]
        print(f"rule-based dispatcher (baseline, {m['port_day']['announced_during_run']} requests announced during the run): "
              f"non-performance {100 * b['non_performance_rate']:.2f} %, separation breaches {b['separation_breaches']}, "
              f"limit violations {b['constraint_violations']}, {b['requests_delivered']} delivered")
    if "encounters" in m:
        print(_traffic_line(m, "traffic, closed loop"))
        print(_traffic_line(m["open_loop"], "traffic, open loop"))
    print(f"total {m['timing_s']['total']:.1f} s wall; report: {(Path(args.out) / 'report.html').resolve()}")
    if done.not_arrived:
        what = "; ".join(f"vessel {v}: {', '.join(rs)}" for v, rs in done.not_arrived.items())
        print(f"not arrived: the closed loop ended before these requests were delivered ({what}) "
              f"(exit status {EXIT_NOT_ARRIVED})")
        return EXIT_NOT_ARRIVED
    return 0


#: BLAS/OpenMP thread counts a worker of a parallel sweep gets (one core per variant, as Ray's tasks)
_ONE_THREAD = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS")


def _one_thread_per_worker(args) -> None:
    """Local pool with several workers: one BLAS thread each, unless the user set the variables.

    Set here, before numpy is first imported, because the pool's forked workers inherit the
    parent's BLAS thread pool. Measured (BENCHMARKS.md, "Sweeps"): 6 main jobs of ch7_itt on 2
    workers took 102 s with OpenBLAS's default threads (two workers x two spinning threads on
    2 cores, no faster than 1 worker) and 53 s with one thread each; Ray's tasks already run
    with OMP_NUM_THREADS=1.
    """
    if args.engine == "local" and (args.jobs is None or args.jobs > 1):
        _one_blas_thread()


def _one_blas_thread() -> None:
    """:data:`_ONE_THREAD` set to 1 unless the user set them (before numpy is first imported)."""
    import os

    for var in _ONE_THREAD:
        os.environ.setdefault(var, "1")


def _sweep(args) -> int:
    _one_thread_per_worker(args)
    from waterborne.jobs import sweep_job

    done = sweep_job(args.scenario, args.set, job=args.job, controller=args.controller, jobs=args.jobs, out_dir=args.out,
                     summary_only=args.summary_only, overwrite=args.overwrite, log=lambda s: print(s, flush=True),
                     engine=args.engine, address=args.address, resume=args.resume)
    print(f"{len(done.rows) - done.failed} of {len(done.rows)} variants ran; table: {(Path(args.out) / 'sweep.csv').resolve()}")
    return 0 if done.failed == 0 else 1


def _fleet_size(args) -> int:
    _one_thread_per_worker(args)
    from waterborne.jobs.fleet_size import fleet_size_job

    done = fleet_size_job(args.scenario, args.vessels, args.seeds, requests=args.requests, horizon_s=args.horizon,
                          target=args.target, confidence=args.confidence, controller=args.controller, jobs=args.jobs,
                          engine=args.engine, address=args.address, resume=args.resume, out_dir=args.out,
                          overwrite=args.overwrite, log=lambda s: print(s, flush=True))
    for line in done.table_lines():
        print(line)
    print(done.verdict())
    print(f"table: {(Path(args.out) / 'fleet_size.csv').resolve()}; figure: {(Path(args.out) / 'fleet_size.png').resolve()}")
    return 0 if done.failed == 0 else 1


def _pdptw(args) -> int:
    from waterborne.jobs import pdptw_job

    sol = pdptw_job(args.instance, args.time_limit)
    for k, route in enumerate(sol.routes):
        print(f"route {k + 1}: {' '.join(map(str, route))}")
    for v in sol.violations:
        print(f"violation: {v}")
    print(json.dumps(sol.summary()), flush=True)
    return 0 if sol.feasible else 1


def _weights(items, option: str) -> dict[str, float] | None:
    if items is None:
        return None
    missing = [label for label, w in items if w is None]
    if missing:
        raise WaterborneError(f"{option}: berth '{missing[0]}' has no weight; expected BERTH:WEIGHT items, e.g. 1:2,5:0.5")
    return {label: w for label, w in items}


#: make-port options of the uniform demand mix only, with their defaults
MIX_ONLY = {"teu": None, "release_fraction": 0.75, "slack": (600.0, 1500.0), "planning_speed": 4.0, "margin": 120.0}


def _port_day(args):
    """The PortDay of make-port's port-day options, or None when none was given."""
    from waterborne.scenario.generate import PortDay, parse_terminals

    chosen = (args.port_day or args.teu_per_day is not None or args.terminals is not None or args.sizes is not None
              or args.lead_time is not None or args.window is not None)
    if not chosen:
        return None
    mixed = [f"--{k.replace('_', '-')}" for k in MIX_ONLY if getattr(args, k) is not None]
    if mixed:
        raise WaterborneError(f"{', '.join(mixed)}: options of the uniform demand mix; the port-day model (--port-day, "
                              "--teu-per-day, --terminals, --sizes, --lead-time, --window) draws sizes with --sizes and "
                              "windows with --window; expected one model's options")
    default = PortDay()
    return PortDay(teu_per_day=args.teu_per_day,
                   terminals=None if args.terminals is None else parse_terminals(args.terminals),
                   sizes=args.sizes or default.sizes,
                   lead_time_s=args.lead_time or default.lead_time_s, window_s=args.window or default.window_s,
                   origin_weights=_weights(args.origin_weights, "--origin-weights"),
                   destination_weights=_weights(args.destination_weights, "--destination-weights"))


def _make_port(args) -> int:
    from waterborne.scenario.generate import DemandMix, SchedulingOverrides

    day = _port_day(args)
    if day is not None:
        requests = args.requests if args.requests is not None or day.teu_per_day is not None else 24
        return _write_port(args, requests, day, SchedulingOverrides(args.time_limit, args.max_wait, args.max_delay))
    for k, v in MIX_ONLY.items():
        if getattr(args, k) is None:
            setattr(args, k, v)
    teu = {}
    if args.teu is not None:
        try:
            sizes = tuple(float(label) for label, _ in args.teu)
        except ValueError:
            raise WaterborneError(f"--teu: expected numbers of TEU, got {','.join(lb for lb, _ in args.teu)}") from None
        weights = [w for _, w in args.teu]
        if any(w is not None for w in weights) and any(w is None for w in weights):
            raise WaterborneError("--teu: give a weight to every size (1:3,2:1) or to none (1,2)")
        teu = {"teu_sizes": sizes, "teu_weights": None if weights[0] is None else tuple(weights)}
    demand = DemandMix(**teu, origin_weights=_weights(args.origin_weights, "--origin-weights"),
                       destination_weights=_weights(args.destination_weights, "--destination-weights"),
                       release_fraction=args.release_fraction, slack_s=args.slack,
                       planning_speed_mps=args.planning_speed, margin_s=args.margin)
    overrides = SchedulingOverrides(args.time_limit, args.max_wait, args.max_delay)
    return _write_port(args, 24 if args.requests is None else args.requests, demand, overrides)


def _write_port(args, requests, demand, overrides) -> int:
    from waterborne.jobs.make_port import make_port_job

    from waterborne.scenario.generate import ControllerOverrides

    done = make_port_job(args.port, args.out, args.vessels, requests, args.horizon, args.seed, demand,
                         scheduling=overrides, name=args.name, overwrite=args.overwrite,
                         controller=ControllerOverrides(args.admm_max_iterations))
    for w in done.warnings:
        print(f"warning: {w}")
    print(f"wrote {done.path}: {done.name}, {done.vessels} vessels, {done.requests} requests")
    print(done.load_line())
    return 0


#: command -> its handler (validate is answered before any solver library is imported)
COMMANDS = {"simulate": _simulate, "schedule": _schedule, "run": _run, "sweep": _sweep, "pdptw": _pdptw,
            "make-port": _make_port, "fleet-size": _fleet_size, "traffic-encounters": _traffic_encounters}


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())

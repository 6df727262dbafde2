"""The ``waterborne`` command: a thin layer over the Python API.

    waterborne validate FILE                         check a scenario file
    waterborne simulate SCENARIO --controller NAME   simulate a scenario under a controller
    waterborne schedule SCENARIO                     solve the ITT scheduling problem
    waterborne run [SCENARIO]                        the main job: schedule + closed loop + report
    waterborne pdptw INSTANCE --time-limit S         solve a Li & Lim PDPTW instance
    waterborne sweep SCENARIO --set KEY=VALUES       run many variants of a scenario in parallel

Exit status: 0 done, 1 an error (the message names the file, key or option), 2 bad
arguments, 3 simulate/run ended with a vessel that never arrived (said on the last line),
130 interrupted (Ctrl-C; one line says what was left).
"""

from __future__ import annotations

import argparse
import math
import sys

from waterborne import __version__
from waterborne.errors import WaterborneError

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


def _parser() -> argparse.ArgumentParser:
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
    s.add_argument("--controller", default="los",
                   help="los | replay | ppf-ata | central | dppf-ata-admm | dppf-ata-fast | rdmpc (default: los)")
    s.add_argument("--out", default="out/simulate", help="output folder (default: out/simulate)")
    s.add_argument("--duration", type=_positive_seconds, default=None, help="simulated seconds > 0 (default: the scenario's)")
    s.add_argument("--quiet", action="store_true", help="no progress bar")
    s.add_argument("--overwrite", action="store_true", help=OVERWRITE_HELP)

    c = sub.add_parser("schedule", help="schedule the scenario's transport requests; writes schedule.json, metrics.json, PNGs")
    c.add_argument("scenario", help="scenario TOML file")
    c.add_argument("--out", default="out/schedule", help="output folder (default: out/schedule)")
    c.add_argument("--solver", choices=["milp", "heuristic"], default="milp", help="exact MILP (HiGHS) or the large-scale heuristic")
    c.add_argument("--time-limit", type=_positive_seconds, default=None, help="solver time limit in seconds")
    c.add_argument("--overwrite", action="store_true", help=OVERWRITE_HELP)

    r = sub.add_parser("run", help="the main job: schedule, closed-loop simulation, open-loop comparison, report.html")
    r.add_argument("scenario", nargs="?", default=None, help="scenario TOML file (default: the embedded ch. 7 port scenario)")
    r.add_argument("--out", default="out/run", help="report folder (default: out/run)")
    r.add_argument("--controller", default="dppf-ata-fast",
                   help="leg follower: dppf-ata-fast (default: fast-ADMM fleet MPC, collision-free), central, los")
    r.add_argument("--travel-time", choices=("thesis", "lane-profile"), default=None,
                   help="travel times of the initial schedule: d/u (thesis) or d/u + each lane's time loss "
                        "(default: the scenario's [scheduling] travel_time_model)")
    r.add_argument("--quiet", action="store_true", help="no progress bar")
    r.add_argument("--overwrite", action="store_true", help=OVERWRITE_HELP)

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
    w.add_argument("--jobs", type=int, default=None, help="worker processes (default: min(2, CPUs))")
    w.add_argument("--out", default="out/sweep", help="output folder (default: out/sweep)")
    w.add_argument("--summary-only", action="store_true", help="write only the sweep table and figure, not each variant's outputs")
    w.add_argument("--overwrite", action="store_true", help=OVERWRITE_HELP)

    d = sub.add_parser("pdptw", help="solve a Li & Lim PDPTW instance; last line is a JSON summary")
    d.add_argument("instance", help="instance file in the Li & Lim format")
    d.add_argument("--time-limit", type=float, default=60.0, help="seconds (default 60)")
    return p


def main(argv: list[str] | None = None) -> int:
    """Run one command; Ctrl-C stops it within about a second with one line and exit 130."""
    from waterborne import interrupt

    # SIGINT is blocked and watched before any solver library is imported (waterborne.interrupt)
    with interrupt.sigint_guard():
        try:
            return _main(argv)
        except KeyboardInterrupt:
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
        if args.command == "simulate":
            from waterborne.sim.api import simulate_cli

            return simulate_cli(args)
        if args.command == "schedule":
            from waterborne.schedule.cli import schedule_cli

            return schedule_cli(args.scenario, args.out, args.solver, args.time_limit, overwrite=args.overwrite)
        if args.command == "run":
            from waterborne.sim.itt import run_cli

            return run_cli(args)
        if args.command == "sweep":
            from waterborne.sim.sweep import sweep_cli

            return sweep_cli(args)
        if args.command == "pdptw":
            from waterborne.schedule.pdptw import pdptw_cli

            return pdptw_cli(args.instance, args.time_limit)
    except WaterborneError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 1
    parser.error(f"unknown command {args.command}")
    return 2


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())

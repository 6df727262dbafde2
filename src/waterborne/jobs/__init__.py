"""waterborne.jobs: the user's jobs end to end — the top of the house below the CLI.

Each job takes plain inputs (a scenario file or object, options), returns a typed outcome,
and is the only place that loads scenario files, calls :mod:`waterborne.report` and writes
output folders (:class:`~waterborne.jobs.folders.OutputFolder`):

* :func:`simulate_job` / :func:`run_simulation` — one scenario under one controller;
* :func:`run_main` / :func:`run_job` — the ch. 7 main job (schedule, closed and open loop, report);
* :func:`schedule_job` — the scheduling problem alone;
* :func:`sweep_job` — many variants of one scenario, on a local process pool or on Ray
  (:mod:`waterborne.jobs.engines`), into a table that survives an interruption (``--resume``);
* :func:`fleet_size_job` — how many vessels a port day needs: a sweep of generated fleets and seeds;
* :func:`pdptw_job` — a Li & Lim PDPTW instance.
"""

from waterborne.jobs.fleet_size import FleetSizeOutcome, fleet_size_job
from waterborne.jobs.folders import OutputFolder
from waterborne.jobs.pdptw import pdptw_job
from waterborne.jobs.run import RunOutcome, run_job, run_main
from waterborne.jobs.schedule import ScheduleOutcome, schedule_job
from waterborne.jobs.simulate import SimulateOutcome, run_simulation, simulate_job
from waterborne.jobs.sweep import SweepOutcome, sweep_job

__all__ = [
    "FleetSizeOutcome",
    "OutputFolder",
    "RunOutcome",
    "ScheduleOutcome",
    "SimulateOutcome",
    "SweepOutcome",
    "fleet_size_job",
    "pdptw_job",
    "run_job",
    "run_main",
    "run_simulation",
    "schedule_job",
    "simulate_job",
    "sweep_job",
]

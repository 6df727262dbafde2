"""The ``pdptw`` job: solve one Li & Lim PDPTW instance file within a time limit.

Reading, solving and checking are :mod:`waterborne.schedule.pdptw`'s; the job adds the
time limit over the whole (reading included) and the wall time of the result.
"""

from __future__ import annotations

import math
import os
import time

from waterborne.errors import WaterborneError
from waterborne.schedule.pdptw import PDPTWSolution, read_pdptw, solve_pdptw


def pdptw_job(instance_path: str | os.PathLike, time_limit_s: float) -> PDPTWSolution:
    """Read, solve within ``time_limit_s`` (from reading to checking), check; ``time_s`` is that wall time.

    A malformed file or a bad limit raises :class:`~waterborne.errors.WaterborneError`.
    """
    t0 = time.perf_counter()
    try:
        limit = float(time_limit_s)
    except (TypeError, ValueError):
        raise WaterborneError(f"--time-limit: expected a number of seconds, got {time_limit_s!r}") from None
    if not (limit > 0) or not math.isfinite(limit):
        raise WaterborneError(f"--time-limit: expected a positive number of seconds, got {time_limit_s!r}")
    inst = read_pdptw(instance_path)
    sol = solve_pdptw(inst, max(0.05, limit - (time.perf_counter() - t0)))
    sol.time_s = time.perf_counter() - t0
    return sol

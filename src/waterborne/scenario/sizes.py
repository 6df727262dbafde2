"""Supported sizes: how large a scenario each method handles, and the MILP's size estimate.

The loader checks a scenario against these before anything runs (an error where a method
cannot cope, a warning where it is beyond what was measured), and
:func:`waterborne.schedule.milp.solve_milp` applies the same MILP estimate as a
deterministic guard before it builds a model. The numbers are measurements on the
development machine (2 shared cores, BENCHMARKS.md "Supported sizes"); the table in
docs/scenario_format.md ("Supported sizes") quotes them.

The MILP's size is dominated by two terms (``formulation="strong"``, milp.py):

- the berth-interval pairs (7.13)-(7.15): every pair of nodes at one berth, with two rows
  per vessel when one of them is a request node; K vessels starting at one berth give
  K^2 / 2 pairs, so the ch. 7 requests with 10,000 vessels would need ~3e9 nonzeros;
- the vessel-identity links z_rv along arcs between request nodes: 2 K (2n)^2 rows.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

#: Largest scheduling MILP that is built, in estimated constraint-matrix nonzeros
#: (:func:`milp_size`, an upper bound). Building costs about 2 us and 0.35 kB per estimated
#: nonzero (Python lists, the sparse matrix, HiGHS's copy), so this keeps one build under
#: ~6 s and ~1 GB. Measured (``python bench/bench_milp_size.py``): the Table 7.1 requests
#: with 200 vessels (1.9 M estimated nonzeros) solve to optimality in 19 s, 0.7 GB.
MILP_MAX_NONZEROS = 2_500_000
#: Build time per estimated nonzero (s): a build must fit in half of ``time_limit_s``.
MILP_BUILD_S_PER_NONZERO = 2.5e-6
#: The heuristic (``solver = "heuristic"``) was measured up to these sizes: 300 requests
#: with 30 vessels (180 s), 7 requests with 10,003 vessels (20 s); beyond, a warning.
HEURISTIC_MEASURED_REQUESTS = 300
HEURISTIC_MEASURED_VESSELS = 10_003
#: The fleet MPC controllers (central, dppf-ata-admm, dppf-ata-fast, the main job's leg
#: follower) were measured up to 32 vessels in one coupled subgraph (bench/bench_scale.py,
#: BENCHMARKS.md: fast ADMM 1.7 s per step median at N = 32); beyond, a warning.
FLEET_MPC_MEASURED_VESSELS = 32


def milp_size(
    n_vessels: int,
    n_requests: int,
    n_speed_levels: int,
    start_berths: Sequence[int],
    request_berths: Sequence[int],
    formulation: str = "strong",
) -> dict[str, int]:
    """Upper bounds on the columns, rows and nonzeros of the scheduling MILP, from sizes only.

    ``start_berths`` holds a berth index per vessel, ``request_berths`` one per request
    node (origins and destinations); O(K + n + berths). With R = 2n request nodes, n_u
    speed levels and P = sum over berths of C(c_b, 2) pairs of nodes at berth b (P_ss of
    them two start nodes). Arc elimination by the windows is ignored: the bound is
    1.2-2.5 times the built size on the committed scenarios and random instances.
    """
    K, n = int(n_vessels), int(n_requests)
    R = 2 * n
    nu = max(int(n_speed_levels), 1)
    sb = np.asarray(start_berths, dtype=np.int64).reshape(-1)
    rb = np.asarray(request_berths, dtype=np.int64).reshape(-1)
    B = int(max(sb.max(initial=-1), rb.max(initial=-1))) + 1
    starts = np.bincount(sb, minlength=B).astype(np.int64) if sb.size else np.zeros(B, np.int64)
    reqs = np.bincount(rb, minlength=B).astype(np.int64) if rb.size else np.zeros(B, np.int64)
    tot = starts + reqs
    P = int(np.sum(tot * (tot - 1) // 2))
    P_ss = int(np.sum(starts * (starts - 1) // 2))
    P_r = P - P_ss  # pairs with at least one request node
    if formulation == "thesis":
        # three-index arcs x_ijv with n_u speed binaries and X_ijv per vessel; berth-cluster
        # pairs with Z_ijv per vessel (7.25)
        A = R * (R - 1) + K * R + R * K + K
        cols = K * A * (nu + 2) + (2 * K + R) * (K + 2) + 2 * K + 3 * R + 4 * P + 2 * P * K
        rows = K * A * 8 + (2 * K + R) + n * K + 2 * K * R + 3 * P * K + 8 * P
        nnz = K * A * (8 * nu + 24) + (2 * K + R) * K + 2 * n * K + 4 * K * R * (K + R) + 9 * P * K + 30 * P
        return {"columns": int(cols), "rows": int(rows), "nonzeros": int(nnz)}
    start_arcs = K * n * nu  # start -> pickup, one binary per speed level
    req_arcs = R * (R - 1) * nu
    arc_cols = start_arcs + K + req_arcs + n
    cols = K + 3 * R + arc_cols + R * (R - 1) + n * K + 2 * P
    rows = (
        2 * R + 2 * R * (R - 1) + (K + R) + R + R + n  # wait, delay, flow bounds, degrees, load, assign
        + start_arcs + 2 * K * R * (R - 1) + K * n + n  # zstart, zlink, symmetry, precedence
        + 2 * (K * n + R * (R - 1))  # time propagation
        + 2 * P_ss + 2 * K * P_r + 2 * P  # "different vessels" rows S, berth-interval rows
    )
    nnz = (
        4 * R + 2 * R * (R - 1) * (1 + nu) + 2 * arc_cols + 2 * R * (R - 1) + n * K
        + 2 * start_arcs + 2 * K * R * (R - 1) * (2 + nu) + K * (n + n * (n - 1) // 2) + 2 * n
        + 2 * (K * n + R * (R - 1)) * (2 + nu)
        + 3 * (2 * P_ss + 2 * K * P_r) + 12 * P
    )
    return {"columns": int(cols), "rows": int(rows), "nonzeros": int(nnz)}


__all__ = [
    "FLEET_MPC_MEASURED_VESSELS",
    "HEURISTIC_MEASURED_REQUESTS",
    "HEURISTIC_MEASURED_VESSELS",
    "MILP_BUILD_S_PER_NONZERO",
    "MILP_MAX_NONZEROS",
    "milp_size",
]

"""Time bounds per node implied by the windows, the speeds and the precedence of a request.

Used to tighten the MILP (bounds, per-arc big-M, arc elimination) and to diagnose
infeasible input before any solver runs.

For node i: ``earliest_start[i]`` is a lower bound on the service start max(a_i, t_i,min),
``latest_start[i]`` an upper bound (service must end by due + d_max, (7.10), (7.12)),
``earliest_arrival[i]`` a lower bound on a_i. Travel times are the shortest paths
(Floyd-Warshall) over the lane times d_ab / u + loss_ab at the fastest speed u, so the bounds
stay valid when the distances or the lane time losses (``ITTInstance.lane_loss``) do not obey
the triangle inequality; with the losses the windows propagate tighter, which tightens every
big-M of the MILP built from these bounds.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from waterborne.schedule.instance import ITTInstance


def shortest_paths(dist: np.ndarray) -> np.ndarray:
    """All-pairs shortest path lengths (Floyd-Warshall) of a berth distance matrix."""
    d = np.array(dist, dtype=float)
    for k in range(d.shape[0]):
        d = np.minimum(d, d[:, [k]] + d[[k], :])
    return d


@dataclass(frozen=True)
class NodeBounds:
    """Per-node time bounds (arrays of length K + 2n)."""

    earliest_start: np.ndarray
    latest_start: np.ndarray
    earliest_arrival: np.ndarray
    u_fast: float  # fastest speed used for the bounds


def node_bounds(inst: ITTInstance, u_fast: float | None = None) -> NodeBounds:
    """Bounds of ch. 7.3 windows propagated along pickup -> delivery at speed ``u_fast``."""
    K, n = inst.n_vessels, inst.n_requests
    u = float(u_fast if u_fast is not None else inst.speed_levels_mps[-1])
    # fastest lane times (a leg takes d / u + loss, zero between nodes at one berth)
    tt = shortest_paths(np.asarray(inst.distance_m, float) / u + inst.lane_loss)
    s = inst.service_s
    wmax, dmax = inst.max_wait_s, inst.max_delay_s
    es = np.zeros(K + 2 * n)
    ls = np.zeros(K + 2 * n)
    ea = np.zeros(K + 2 * n)
    t0 = inst.start_time_s
    es[:K] = t0
    ea[:K] = t0
    for r in range(n):
        p, d = inst.pickup(r), inst.delivery(r)
        o, e = inst.origin[r], inst.destination[r]
        reach = t0 + min(tt[b, o] for b in inst.start_berth)
        ea[p] = max(reach, inst.release_s[r] - wmax)
        es[p] = max(inst.release_s[r], ea[p])
        ea[d] = max(es[p] + s[r] + tt[o, e], inst.release_s[r] - wmax)
        es[d] = max(inst.release_s[r], ea[d])
        ls[d] = inst.due_s[r] + dmax - s[r]
        ls[p] = min(inst.due_s[r] + dmax - s[r], ls[d] - s[r] - tt[o, e])
    for v in range(K):
        b = inst.start_berth[v]
        cand = [ls[inst.pickup(r)] - tt[b, inst.origin[r]] for r in range(n)]
        ls[v] = max(max(cand) if cand else t0, t0)
    return NodeBounds(es, ls, ea, u)

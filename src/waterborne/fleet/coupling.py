"""The fleet's coupling graph G(k) = (V(k), E(k)) of ch. 3.1.2.

* Working set (3.7): vessel p works at time t iff its departure time has come and it
  has not reached its destination,  t >= t_p  and  ||r_p(k) - d_p||_2 >= d_tol.
* Communication range:  D_c = 2 u_max T_s N_p + l + alpha  (two vessels sailing towards
  each other at full speed for a whole horizon, one hull length, a margin).
* Edges: e_pq(k) = 1 for working p < q with d_pq(k) = ||r_p - r_q||_2 <= D_c.
* Subgraphs: the connected components of (V_w(k), E(k)); every working vessel lies in
  exactly one of them (singletons included), the control layer solves one coupled
  problem per component.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components
from scipy.spatial.distance import pdist


def communication_range(u_max: float, Ts: float, Np: int, hull_length: float, alpha: float) -> float:
    """D_c = 2 u_max T_s N_p + l + alpha (ch. 3.1.2), all full scale SI (m/s, s, m)."""
    for name, v in (("u_max", u_max), ("Ts", Ts), ("hull_length", hull_length), ("alpha", alpha)):
        if not np.isfinite(v) or v < 0:
            raise ValueError(f"{name} must be a non-negative number, got {v}")
    if int(Np) != Np or Np < 1:
        raise ValueError(f"Np must be a positive integer, got {Np}")
    return float(2.0 * u_max * Ts * Np + hull_length + alpha)


def working_set(
    t: float,
    positions: np.ndarray,
    departures: Sequence[float] | np.ndarray,
    destinations: np.ndarray,
    d_tol: float,
) -> list[int]:
    """Indices p of the working vessels V_w (3.7): t >= t_p and ||r_p - d_p|| >= d_tol.

    ``positions`` and ``destinations`` are (n, 2) arrays (metres), ``departures`` (n,)
    seconds. A vessel exactly d_tol from its destination is still working, as in (3.7).
    """
    r = np.asarray(positions, dtype=float).reshape(-1, 2)
    d = np.asarray(destinations, dtype=float).reshape(-1, 2)
    tp = np.asarray(departures, dtype=float).reshape(-1)
    if not (r.shape[0] == d.shape[0] == tp.shape[0]):
        raise ValueError(f"positions ({r.shape[0]}), departures ({tp.shape[0]}) and destinations ({d.shape[0]}) differ in length")
    dist = np.hypot(*(r - d).T) if r.shape[0] else np.zeros(0)
    mask = (t >= tp) & (dist >= d_tol)
    return [int(p) for p in np.flatnonzero(mask)]


def coupling_edges(positions: np.ndarray, members: Sequence[int], D_c: float) -> list[tuple[int, int]]:
    """Edges E(k): pairs (p, q), p < q, of ``members`` with ||r_p - r_q||_2 <= D_c.

    ``positions`` is indexed by vessel number (all vessels, (n, 2)); ``members`` are the
    working vessels. Pairs come sorted.
    """
    r = np.asarray(positions, dtype=float).reshape(-1, 2)
    m = sorted(int(p) for p in members)
    if len(m) < 2:
        return []
    dist = pdist(r[m])
    iu, ju = np.triu_indices(len(m), k=1)
    close = dist <= D_c
    return [(m[i], m[j]) for i, j in zip(iu[close], ju[close])]


def subgraphs(members: Sequence[int], edges: Sequence[tuple[int, int]]) -> list[list[int]]:
    """Connected components of the graph (members, edges), each sorted, ordered by smallest member.

    Every member appears in exactly one component; an isolated vessel is a singleton.
    Edges must join members.
    """
    m = sorted(int(p) for p in members)
    if not m:
        return []
    index = {p: i for i, p in enumerate(m)}
    try:
        rows = [index[p] for p, _ in edges]
        cols = [index[q] for _, q in edges]
    except KeyError as exc:
        raise ValueError(f"edge endpoint {exc.args[0]} is not a member") from None
    adj = coo_matrix((np.ones(len(rows)), (rows, cols)), shape=(len(m), len(m)))
    n_comp, labels = connected_components(adj, directed=False)
    comps: list[list[int]] = [[] for _ in range(n_comp)]
    for p, lab in zip(m, labels):
        comps[lab].append(p)
    return sorted(comps, key=lambda c: c[0])

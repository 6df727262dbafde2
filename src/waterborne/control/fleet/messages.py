"""Plain data exchanged by the fleet MPC: a vessel's local QP, ADMM settings, messages.

A vessel-local MPC problem is handed to the fleet layer in OSQP form

    min ½ zᵀ P z + qᵀ z   s.t.  l ≤ A z ≤ u,

with the predicted positions over the horizon as an affine map of z,

    r = [x(1|k), y(1|k), …, x(Np|k), y(Np|k)] = pos_sel · z + pos_off.

``pos_off`` is r at z = 0, i.e. the seed positions r⁰(i|k) of the successive linearisation
(ch. 3.2) whenever z holds perturbations (Δx, Δu) around the seed; the pairwise collision
constraints (3.19) are linearised there. This is the only thing the coupling layer needs
to know of a vessel's problem: its own data stay on board (5.8).

The messages are the fields of Figure 5.1: a vessel sends its updated positions and dual
variables (Algorithm 5.1, line 3), the coordinator broadcasts the coordinated (projected)
positions, the penalty ρ and, for fast ADMM, the neighbours' coordinated positions and the
linearised distance terms of (5.18) (the green arrows of Figure 5.1).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import scipy.sparse as sp

# the ADMM settings are a scenario table ([controller.admm] and friends), read by the loader
from waterborne.scenario.settings import ADMMSettings

__all__ = [
    "ADMMSettings", "ADMMTrace", "CoordinatorBroadcast", "EdgeLinearization", "LocalQP", "LocalUpdate", "SeedMessage",
]  # fmt: skip


@dataclass
class LocalQP:
    """A vessel's local MPC problem in OSQP form plus its position map (see module doc)."""

    P: sp.csc_matrix
    q: np.ndarray
    A: sp.csc_matrix
    l: np.ndarray
    u: np.ndarray
    pos_sel: sp.csr_matrix
    pos_off: np.ndarray
    #: constant part of the cost, so that ½zᵀPz + qᵀz + const is the true cost J_p
    const: float = 0.0

    def __post_init__(self) -> None:
        n = self.P.shape[0]
        if self.P.shape != (n, n):
            raise ValueError(f"LocalQP.P must be square, got {self.P.shape}")
        m = self.A.shape[0]
        if self.A.shape[1] != n or self.q.shape != (n,) or self.l.shape != (m,) or self.u.shape != (m,):
            raise ValueError(
                f"LocalQP shapes disagree: P {self.P.shape}, q {self.q.shape}, A {self.A.shape}, "
                f"l {self.l.shape}, u {self.u.shape}"
            )
        if self.pos_sel.shape[1] != n or self.pos_sel.shape[0] % 2 or self.pos_off.shape != (self.pos_sel.shape[0],):
            raise ValueError(f"LocalQP.pos_sel {self.pos_sel.shape} / pos_off {self.pos_off.shape} do not match n={n}")

    @property
    def n(self) -> int:
        return self.P.shape[0]

    @property
    def horizon(self) -> int:
        return self.pos_sel.shape[0] // 2

    @property
    def seed_positions(self) -> np.ndarray:
        """r⁰(i|k), i = 1..Np, shape (Np, 2): the positions at z = 0."""
        return self.pos_off.reshape(-1, 2)

    def positions(self, z: np.ndarray) -> np.ndarray:
        """Predicted positions r(i|k) = pos_sel z + pos_off, shape (Np, 2)."""
        return (self.pos_sel @ z + self.pos_off).reshape(-1, 2)

    def cost(self, z: np.ndarray) -> float:
        """J_p(z) = ½ zᵀ P z + qᵀ z + const, with P stored full or upper-triangular."""
        Pf = self.__dict__.get("_P_full")
        if Pf is None:
            Pu = sp.triu(self.P, format="csr")
            Pf = (Pu + sp.triu(Pu, k=1, format="csr").T).tocsr()
            self.__dict__["_P_full"] = Pf
        return 0.5 * float(z @ (Pf @ z)) + float(self.q @ z) + self.const


@dataclass(frozen=True)
class EdgeLinearization:
    """(3.19) for one pair at every prediction step: d⁰(i), C(i) (Np, 2), D(i) = −C(i)."""

    p: str
    q: str
    d0: np.ndarray  # (Np,)
    C: np.ndarray  # (Np, 2)
    D: np.ndarray  # (Np, 2)


@dataclass(frozen=True)
class SeedMessage:
    """Vessel → coordinator at j = 0: the vessel's seed positions r⁰(i|k), (Np, 2)."""

    vessel: str
    seed_positions: np.ndarray


@dataclass(frozen=True)
class LocalUpdate:
    """Vessel → coordinator (Algorithm 5.1, line 3): Δr_p^{j+1} as positions, and λ_p^j."""

    vessel: str
    iteration: int
    positions: np.ndarray  # r_p^{j+1}(i|k), (Np, 2)
    dual: np.ndarray  # λ_p^j(i|k), (Np, 2)
    solve_time_s: float
    status: str


@dataclass(frozen=True)
class CoordinatorBroadcast:
    """Coordinator → vessels (Algorithm 5.2, line 6), with the fast-ADMM extras of Fig. 5.1.

    ``coordinated``: r̂_p^{j+1} for every member; ``rho``: the penalty for the next
    iteration (5.17); ``stop``: the stopping criteria (5.13)–(5.14) are met or j = j_max;
    ``neighbours``: for fast ADMM, per vessel the list of (q, C(i), D(i), d⁰(i)) of (5.18)
    for every q within the communication range (C is the row acting on the receiver).
    """

    iteration: int
    coordinated: dict[str, np.ndarray]
    rho: float
    rho_used: float
    stop: bool
    neighbours: dict[str, list[tuple[str, np.ndarray]]] = field(default_factory=dict)


@dataclass
class ADMMTrace:
    """What one subgraph's ADMM run did, per iteration and in total."""

    members: list[str]
    variant: str
    iterations: int = 0
    converged: bool = False
    primal_residual: list[float] = field(default_factory=list)
    dual_residual: list[float] = field(default_factory=list)
    eps_pri: list[float] = field(default_factory=list)
    eps_dual: list[float] = field(default_factory=list)
    rho: list[float] = field(default_factory=list)
    cost: list[float] = field(default_factory=list)
    #: Σ_j (max_p local solve time + coordinator time + dual update time), as ch. 5.5.2
    thesis_time_s: float = 0.0
    wall_time_s: float = 0.0
    #: part of ``wall_time_s`` before the first iteration: linearising (3.19), loading the QPs
    setup_time_s: float = 0.0
    #: CPU time of the process over the exchange (all threads): what the step costs to
    #: compute, whatever else the machine runs; with Step 1 inline ≈ the wall time on an idle core
    cpu_time_s: float = 0.0
    recovery: str | None = None

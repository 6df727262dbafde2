"""waterborne.control: what force to apply, in rooms by kind.

* :mod:`waterborne.control.base` — the protocols the harness and the ITT executor call
  (:class:`~waterborne.control.base.Controller`, :class:`~waterborne.control.base.LegFollower`).
* :mod:`waterborne.control.vessel` — one vessel: LOS guidance (the baseline), input replay,
  PPF-ATA (ch. 4.5) with its QP (4.27)–(4.29), its exact active-set solver and a SCIP oracle.
* :mod:`waterborne.control.fleet` — many vessels (ch. 5): the fleet controller (coupling graph
  every step), centralized MPC, ADMM and fast ADMM agents and their messages, the local
  tracking and PPF-ATA planners, warm-started OSQP, and the ch. 7 leg follower.
* :mod:`waterborne.control.robust` — cost-effective robust distributed MPC (ch. 6): tube
  ingredients, the subgraph MIQP (6.29), SOS1 branch & bound and its ADMM node relaxations.
"""

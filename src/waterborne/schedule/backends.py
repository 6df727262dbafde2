"""MILP solver backends behind one small Protocol.

A :class:`MilpModel` is plain matrices (min c^T x + offset, row_lo <= A x <= row_hi,
col_lo <= x <= col_hi, some x integer). A backend solves it and returns a
:class:`MilpSolution`. HiGHS (highspy, ``passModel``) is the default; SCIP (pyscipopt) is a
second implementation. Other solvers (Gurobi, CPLEX) plug in through
:func:`register_backend` with any object that has the :class:`MilpBackend` ``solve``
method; nothing outside this module touches a solver object.
"""

from __future__ import annotations

import logging
import math
import time
from dataclasses import dataclass, field
from typing import Any, Callable, Protocol

import numpy as np
import scipy.sparse as sp

from waterborne.errors import WaterborneError

log = logging.getLogger(__name__)


@dataclass
class MilpModel:
    """min c^T x + offset  s.t.  row_lo <= A x <= row_hi,  col_lo <= x <= col_hi, x_k integer.

    ``index`` is the builder's typed map of its variable families onto the columns, what a
    decoder reads (a frozen dataclass: :class:`waterborne.schedule.milp.MilpIndex` or
    ``ThesisIndex``, :class:`waterborne.schedule.speed_assignment.SpeedIndex`; None for a
    model made by hand); ``col_names``/``row_names`` are for inspection in tests and for
    debugging.
    """

    c: np.ndarray
    A: sp.csr_matrix
    row_lo: np.ndarray
    row_hi: np.ndarray
    col_lo: np.ndarray
    col_hi: np.ndarray
    integrality: np.ndarray  # bool per column
    offset: float = 0.0
    col_names: list[str] = field(default_factory=list)
    row_names: list[str] = field(default_factory=list)
    index: Any = None

    @property
    def n_cols(self) -> int:
        """Number of variables."""
        return int(self.c.size)

    @property
    def n_rows(self) -> int:
        """Number of constraints."""
        return int(self.row_lo.size)

    @property
    def n_integer(self) -> int:
        """Number of integer (binary) variables."""
        return int(np.count_nonzero(self.integrality))

    def col(self, name: str) -> int:
        """Column index of a named variable."""
        idx = self.__dict__.get("_col_index")
        if idx is None:  # built once (a cache beside the fields, not one of them)
            idx = self.__dict__["_col_index"] = {n: k for k, n in enumerate(self.col_names)}
        return idx[name]

    def objective(self, x: np.ndarray) -> float:
        """c^T x + offset."""
        return float(self.c @ x + self.offset)

    def violations(self, x: np.ndarray, tol: float = 1e-6) -> list[str]:
        """Rows and bounds that ``x`` breaks (by more than ``tol``), named; [] when feasible."""
        out = []
        ax = self.A @ x
        for k in np.flatnonzero((ax < self.row_lo - tol) | (ax > self.row_hi + tol)):
            nm = self.row_names[k] if self.row_names else str(k)
            out.append(f"row {nm}: {ax[k]:.6g} not in [{self.row_lo[k]:.6g}, {self.row_hi[k]:.6g}]")
        for k in np.flatnonzero((x < self.col_lo - tol) | (x > self.col_hi + tol)):
            nm = self.col_names[k] if self.col_names else str(k)
            out.append(f"column {nm}: {x[k]:.6g} not in [{self.col_lo[k]:.6g}, {self.col_hi[k]:.6g}]")
        frac = np.abs(x - np.round(x)) > tol
        for k in np.flatnonzero(frac & self.integrality):
            nm = self.col_names[k] if self.col_names else str(k)
            out.append(f"column {nm}: {x[k]:.6g} is not integer")
        return out


class ModelBuilder:
    """Collects columns and rows as coordinate lists; :meth:`build` returns a MilpModel."""

    def __init__(self) -> None:
        self.lo: list[float] = []
        self.hi: list[float] = []
        self.cost: list[float] = []
        self.integer: list[bool] = []
        self.names: list[str] = []
        self.r_lo: list[float] = []
        self.r_hi: list[float] = []
        self.r_names: list[str] = []
        self._ri: list[int] = []
        self._ci: list[int] = []
        self._v: list[float] = []
        self.offset = 0.0

    def var(self, name: str, lo: float = 0.0, hi: float = math.inf, cost: float = 0.0, integer: bool = False) -> int:
        """Add a column; return its index."""
        self.lo.append(float(lo))
        self.hi.append(float(hi))
        self.cost.append(float(cost))
        self.integer.append(bool(integer))
        self.names.append(name)
        return len(self.names) - 1

    def binary(self, name: str, cost: float = 0.0) -> int:
        """Add a 0/1 column."""
        return self.var(name, 0.0, 1.0, cost, True)

    def row(self, terms: list[tuple[int, float]] | dict[int, float], lo: float, hi: float, name: str = "") -> int:
        """Add lo <= sum coef * x[col] <= hi; repeated columns are summed."""
        k = len(self.r_lo)
        items = terms.items() if isinstance(terms, dict) else terms
        for col, coef in items:
            if coef != 0.0:
                self._ri.append(k)
                self._ci.append(col)
                self._v.append(float(coef))
        self.r_lo.append(float(lo))
        self.r_hi.append(float(hi))
        self.r_names.append(name)
        return k

    def build(self, index: Any = None) -> MilpModel:
        """Freeze into a :class:`MilpModel` (duplicate entries summed) carrying the builder's ``index``."""
        A = sp.csr_matrix(
            (np.asarray(self._v, float), (np.asarray(self._ri, int), np.asarray(self._ci, int))),
            shape=(len(self.r_lo), len(self.names)),
        )
        A.sum_duplicates()
        return MilpModel(
            c=np.asarray(self.cost, float),
            A=A,
            row_lo=np.asarray(self.r_lo, float),
            row_hi=np.asarray(self.r_hi, float),
            col_lo=np.asarray(self.lo, float),
            col_hi=np.asarray(self.hi, float),
            integrality=np.asarray(self.integer, bool),
            offset=self.offset,
            col_names=self.names,
            row_names=self.r_names,
            index=index,
        )


@dataclass
class MilpSolution:
    """What a backend returns. ``status``: optimal | feasible | infeasible | no_solution | error."""

    status: str
    x: np.ndarray | None
    objective: float | None
    bound: float | None
    mip_gap: float | None
    solve_time_s: float
    solver: str
    message: str = ""


class MilpBackend(Protocol):
    """A MILP solver: ``solve(model, time_limit_s, mip_gap, warm_start) -> MilpSolution``."""

    name: str

    def solve(
        self,
        model: MilpModel,
        time_limit_s: float | None = None,
        mip_gap: float | None = None,
        warm_start: np.ndarray | None = None,
    ) -> MilpSolution:  # pragma: no cover - protocol
        """Solve ``model``; never raise for solver trouble, report it in the status."""
        ...


def _gap(obj: float | None, bound: float | None) -> float | None:
    if obj is None or bound is None or not np.isfinite(obj) or not np.isfinite(bound):
        return None
    return abs(obj - bound) / max(abs(obj), 1e-9)


_HIGHS_BANNER_SHOWN = False


def highs_lp(model: "MilpModel"):
    """The model's matrices as a ``highspy.HighsLp`` (column-wise; integrality not set)."""
    import highspy

    lp = highspy.HighsLp()
    inf = highspy.kHighsInf
    lp.num_col_ = model.n_cols
    lp.num_row_ = model.n_rows
    lp.col_cost_ = model.c
    lp.col_lower_ = np.where(np.isfinite(model.col_lo), model.col_lo, -inf)
    lp.col_upper_ = np.where(np.isfinite(model.col_hi), model.col_hi, inf)
    lp.row_lower_ = np.where(np.isfinite(model.row_lo), model.row_lo, -inf)
    lp.row_upper_ = np.where(np.isfinite(model.row_hi), model.row_hi, inf)
    lp.offset_ = float(model.offset)
    Ac = model.A.tocsc()
    lp.a_matrix_.format_ = highspy.MatrixFormat.kColwise
    lp.a_matrix_.start_ = Ac.indptr.astype(np.int32)
    lp.a_matrix_.index_ = Ac.indices.astype(np.int32)
    lp.a_matrix_.value_ = Ac.data.astype(float)
    return lp


def new_highs():
    """A silent ``highspy.Highs`` instance.

    HiGHS prints its start-up banner on the C-level stdout when the first instance of a
    process is made, before any option can be set; that first construction happens with
    file descriptor 1 pointed at /dev/null, so CLI output stays clean.
    """
    import highspy

    global _HIGHS_BANNER_SHOWN
    if _HIGHS_BANNER_SHOWN:
        h = highspy.Highs()
    else:
        import os
        import sys

        sys.stdout.flush()
        saved, devnull = os.dup(1), os.open(os.devnull, os.O_WRONLY)
        try:
            os.dup2(devnull, 1)
            h = highspy.Highs()
        finally:
            os.dup2(saved, 1)
            os.close(saved)
            os.close(devnull)
        _HIGHS_BANNER_SHOWN = True
    h.setOptionValue("output_flag", False)
    return h


class HighsBackend:
    """HiGHS through highspy: the model is passed as one column-wise sparse matrix."""

    name = "highs"

    def __init__(self, threads: int | None = None, options: dict[str, Any] | None = None):
        self.threads = threads
        self.options = dict(options or {})

    def with_node_limit(self, nodes: int) -> "HighsBackend":
        """A copy that stops after ``nodes`` branch-and-bound nodes (``mip_max_nodes``, a deterministic
        work limit); options set on this backend take precedence."""
        return HighsBackend(threads=self.threads, options={"mip_max_nodes": int(nodes), **self.options})

    def solve(
        self,
        model: MilpModel,
        time_limit_s: float | None = None,
        mip_gap: float | None = None,
        warm_start: np.ndarray | None = None,
    ) -> MilpSolution:
        """Solve with HiGHS; integrality only set when the model has integer columns."""
        import highspy

        t0 = time.perf_counter()
        h = new_highs()
        if self.threads:
            h.setOptionValue("threads", int(self.threads))
        if time_limit_s is not None:
            h.setOptionValue("time_limit", float(time_limit_s))
        if mip_gap is not None:
            h.setOptionValue("mip_rel_gap", float(mip_gap))
            h.setOptionValue("mip_abs_gap", 0.0)
        for k, v in self.options.items():
            h.setOptionValue(k, v)
        lp = highs_lp(model)
        mip = model.n_integer > 0
        if mip:
            lp.integrality_ = [
                highspy.HighsVarType.kInteger if b else highspy.HighsVarType.kContinuous
                for b in model.integrality
            ]
        st = h.passModel(lp)
        if st == highspy.HighsStatus.kError:
            return MilpSolution("error", None, None, None, None, time.perf_counter() - t0, self.name, "passModel failed")
        if warm_start is not None and mip:
            sol = highspy.HighsSolution()
            sol.col_value = list(map(float, warm_start))
            sol.value_valid = True
            h.setSolution(sol)
        try:
            h.run()
        except Exception as exc:  # solver trouble is reported, not raised
            log.warning("HiGHS failed: %s", exc)
            return MilpSolution("error", None, None, None, None, time.perf_counter() - t0, self.name, str(exc))
        ms = h.getModelStatus()
        info = h.getInfo()
        elapsed = time.perf_counter() - t0
        S = highspy.HighsModelStatus
        has_x = info.primal_solution_status == 2  # kSolutionStatusFeasible
        x = np.asarray(h.getSolution().col_value, float) if has_x else None
        obj = float(info.objective_function_value) if has_x else None
        bound = float(info.mip_dual_bound) if mip else obj
        if ms == S.kOptimal:
            status = "optimal"
        elif ms in (S.kInfeasible,):
            status = "infeasible"
        elif ms == S.kUnboundedOrInfeasible:
            status = "infeasible"
        elif has_x:
            status = "feasible"
        else:
            status = "no_solution"
        gap = (float(info.mip_gap) if mip and has_x else (0.0 if has_x else None))
        if gap is not None and not np.isfinite(gap):
            gap = _gap(obj, bound)
        return MilpSolution(status, x, obj, bound, gap, elapsed, self.name, h.modelStatusToString(ms))


class ScipBackend:
    """SCIP through pyscipopt (rows added one by one; meant as a cross-check, not for speed)."""

    name = "scip"

    def solve(
        self,
        model: MilpModel,
        time_limit_s: float | None = None,
        mip_gap: float | None = None,
        warm_start: np.ndarray | None = None,
    ) -> MilpSolution:
        """Solve with SCIP."""
        import pyscipopt

        t0 = time.perf_counter()
        m = pyscipopt.Model()
        m.hideOutput()
        if time_limit_s is not None:
            m.setParam("limits/time", float(time_limit_s))
        if mip_gap is not None:
            m.setParam("limits/gap", float(mip_gap))
        xs = []
        for k in range(model.n_cols):
            lo = model.col_lo[k] if np.isfinite(model.col_lo[k]) else None
            hi = model.col_hi[k] if np.isfinite(model.col_hi[k]) else None
            vt = "I" if model.integrality[k] else "C"
            if vt == "I" and lo == 0 and hi == 1:
                vt = "B"
            xs.append(m.addVar(lb=lo, ub=hi, vtype=vt, obj=float(model.c[k])))
        A = model.A.tocsr()
        for r in range(model.n_rows):
            cols = A.indices[A.indptr[r] : A.indptr[r + 1]]
            vals = A.data[A.indptr[r] : A.indptr[r + 1]]
            expr = pyscipopt.quicksum(float(v) * xs[c] for c, v in zip(cols, vals))
            lo, hi = model.row_lo[r], model.row_hi[r]
            if np.isfinite(lo) and np.isfinite(hi) and lo == hi:
                m.addCons(expr == float(lo))
            else:
                if np.isfinite(lo):
                    m.addCons(expr >= float(lo))
                if np.isfinite(hi):
                    m.addCons(expr <= float(hi))
        m.addObjoffset(float(model.offset))
        if warm_start is not None:
            sol = m.createSol()
            for k, v in enumerate(warm_start):
                m.setSolVal(sol, xs[k], float(v))
            m.addSol(sol, free=True)
        try:
            m.optimize()
        except Exception as exc:
            return MilpSolution("error", None, None, None, None, time.perf_counter() - t0, self.name, str(exc))
        st = m.getStatus()
        nsols = m.getNSols()
        x = obj = None
        if nsols > 0:
            best = m.getBestSol()
            x = np.array([m.getSolVal(best, v) for v in xs])
            obj = float(m.getSolObjVal(best))
        bound = float(m.getDualbound()) if nsols > 0 or st == "optimal" else None
        if st == "optimal":
            status = "optimal"
        elif st == "infeasible":
            status = "infeasible"
        elif x is not None:
            status = "feasible"
        else:
            status = "no_solution"
        return MilpSolution(status, x, obj, bound, _gap(obj, bound), time.perf_counter() - t0, self.name, st)


_BACKENDS: dict[str, Callable[[], MilpBackend]] = {"highs": HighsBackend, "scip": ScipBackend}


def register_backend(name: str, factory: Callable[[], MilpBackend]) -> None:
    """Make a solver available under ``name`` (e.g. a Gurobi or CPLEX wrapper)."""
    _BACKENDS[name] = factory


def get_backend(backend: str | MilpBackend) -> MilpBackend:
    """A backend by name ('highs', 'scip', or a registered one) or pass an object through."""
    if not isinstance(backend, str):
        return backend
    if backend not in _BACKENDS:
        raise WaterborneError(f"solver backend {backend!r}: expected one of {sorted(_BACKENDS)}")
    return _BACKENDS[backend]()

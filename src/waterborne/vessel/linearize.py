"""Successive linearisation along shifted seed trajectories (ch. 3.2).

At every control step k and for every vessel:

1. seed inputs by shifting the previous optimal sequence, (3.11)–(3.12):
   u⁰(i|k) = u(i+1|k−1) for i = 0 … Np−2 and u⁰(Np−1|k) = u(Np−1|k−1);
2. seed states by simulating them through the ZOH map (3.10) from the measured x(k),
   with the disturbance at its predicted mean b⁰ = b̄;
3. linearise the discrete map at every seed point: the exact Jacobians of the RK4 step,
   obtained by automatic differentiation (CasADi), give the incremental model (3.18)

       Δx(i+1|k) = A_d(i|k) Δx(i|k) + B_d(i|k) Δu(i|k) + E_d(i|k) Δb(i|k).

The pairwise distance constraint (3.8) is linearised at the seed positions, (3.19):
d⁰ + C Δr_p + D Δr_q ≥ D_s with C = ∂d/∂r_p = (r_p⁰ − r_q⁰)ᵀ/d⁰ and D = −C.

Note on (3.11): printed as u⁰(i|k) = u(i|k−1), which would not shift; the text calls it
the shifted tail, so the index is i+1 (the first element was already applied).
"""

from __future__ import annotations

import hashlib
import logging
import os
import shutil
import subprocess
import tempfile
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path

import casadi as ca
import numpy as np

from .integrate import NW, build_step_function, env_vector, substeps_for

#: Largest RK4 sub-step of the prediction model, full-scale seconds. Coarser than the
#: plant's (:data:`~waterborne.vessel.integrate.DEFAULT_MAX_SUBSTEP_S`): the Jacobians are
#: exact for this discrete map, its one-step error at Ts = 8.37 s is a few mm, and the
#: linearisation of a whole horizon stays within the 2 ms budget (bench/bench_vessel.py).
PREDICTION_MAX_SUBSTEP_S = 4.5
from .model import NU, NX, Environment
from .params import VesselParams


@dataclass(frozen=True)
class SeedTrajectory:
    """Seed states/inputs and the discrete Jacobians of (3.18) along them."""

    x: np.ndarray  # (Np+1, 6)
    u: np.ndarray  # (Np, 3)
    A: np.ndarray  # (Np, 6, 6)
    B: np.ndarray  # (Np, 6, 3)
    E: np.ndarray  # (Np, 6, 1)
    b: np.ndarray  # (Np,) seed disturbance magnitudes

    @property
    def horizon(self) -> int:
        return self.u.shape[0]

    def offsets(self) -> np.ndarray:
        """Affine terms c(i) = x⁰(i+1) − A x⁰(i) − B u⁰(i), so x(i+1) ≈ A x(i) + B u(i) + c(i)."""
        return (
            self.x[1:]
            - np.einsum("kij,kj->ki", self.A, self.x[:-1])
            - np.einsum("kij,kj->ki", self.B, self.u)
        )


def shift_inputs(u_prev: np.ndarray) -> np.ndarray:
    """Shifted tail (3.11)–(3.12): drop the applied first input, repeat the last one."""
    u_prev = np.asarray(u_prev, dtype=float)
    return np.vstack([u_prev[1:], u_prev[-1:]])


log = logging.getLogger(__name__)

#: The seed/Jacobian functions are compiled to C with CasADi's code generator and gcc once
#: per (hull, Ts, Np) and cached under ~/.cache/waterborne (or $WATERBORNE_CACHE): 5-20x
#: faster than CasADi's virtual machine (bench/bench_vessel.py), at a one-off compile of a
#: few seconds. WATERBORNE_COMPILE=0 keeps them interpreted; without gcc they stay so.
COMPILE_ENV = "WATERBORNE_COMPILE"


def _cache_dir() -> Path:
    return Path(os.environ.get("WATERBORNE_CACHE", Path.home() / ".cache" / "waterborne")) / "casadi"


def compile_function(fn: ca.Function, flags: tuple[str, ...] = ("-O1",)) -> ca.Function:
    """``fn`` compiled to a shared library with gcc and loaded back (cached by content hash).

    Falls back to ``fn`` itself (with a log line) when no C compiler is available or the
    build fails, so callers never depend on a toolchain.
    """
    cc = shutil.which(os.environ.get("CC", "gcc"))
    if cc is None:
        log.info("no C compiler found; CasADi functions stay interpreted")
        return fn
    key = hashlib.sha1((fn.serialize() + ca.__version__ + " ".join(flags)).encode()).hexdigest()[:20]
    lib = _cache_dir() / f"{fn.name()}_{key}.so"
    try:
        if not lib.exists():
            _build_library(fn, cc, flags, lib)
        return ca.external(fn.name(), str(lib))
    except (OSError, RuntimeError) as exc:
        log.warning("compiling %s failed, staying interpreted: %s", fn.name(), exc)
        return fn


def _build_library(fn: ca.Function, cc: str, flags: tuple[str, ...], lib: Path) -> None:
    """Generate C for ``fn``, compile it with ``cc`` and move the library into place atomically."""
    lib.parent.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(dir=lib.parent) as tmp:
        src = Path(tmp) / f"{fn.name()}.c"
        cg = ca.CodeGenerator(src.name, {"with_header": False})
        cg.add(fn)
        cg.generate(str(Path(tmp)) + os.sep)
        out = Path(tmp) / "lib.so"
        proc = subprocess.run([cc, *flags, "-shared", "-fPIC", str(src), "-o", str(out)], capture_output=True, text=True)
        if proc.returncode != 0:
            raise RuntimeError(proc.stderr[-500:])
        os.replace(out, lib)  # atomic: concurrent builders race harmlessly


@lru_cache(maxsize=64)
def _seed_function(params: VesselParams, dt: float, substeps: int, horizon: int) -> ca.Function:
    fn = _build_seed_function(params, dt, substeps, horizon)
    if os.environ.get(COMPILE_ENV, "1") != "0":
        return compile_function(fn)
    return fn


def _build_seed_function(params: VesselParams, dt: float, substeps: int, horizon: int) -> ca.Function:
    F = build_step_function(params, dt, substeps)
    x = ca.SX.sym("x", NX)
    u = ca.SX.sym("u", NU)
    w = ca.SX.sym("w", NW)
    xn = F(x, u, w)
    jac = ca.Function(
        "step_jacobians", [x, u, w], [xn, ca.jacobian(xn, x), ca.jacobian(xn, u), ca.jacobian(xn, w[0])]
    )
    roll = F.mapaccum("roll", horizon)
    jmap = jac.map(horizon)
    x0 = ca.MX.sym("x0", NX)
    U = ca.MX.sym("U", NU, horizon)
    W = ca.MX.sym("W", NW, horizon)
    Xn = roll(x0, U, W)
    Xs = ca.horzcat(x0, Xn[:, : horizon - 1]) if horizon > 1 else x0
    _, A, B, E = jmap(Xs, U, W)
    return ca.Function("seed", [x0, U, W], [Xn, A, B, E])


class Linearizer:
    """Seed simulation and exact discrete Jacobians over a horizon of ``horizon`` steps."""

    def __init__(
        self,
        params: VesselParams,
        env: Environment,
        dt: float,
        horizon: int,
        substeps: int | None = None,
    ) -> None:
        if horizon < 1:
            raise ValueError(f"horizon must be >= 1, got {horizon}")
        self.params = params
        self.env = env
        self.dt = float(dt)
        self.horizon = int(horizon)
        self.substeps = substeps_for(self.dt, PREDICTION_MAX_SUBSTEP_S) if substeps is None else int(substeps)
        self._fn = _seed_function(params, self.dt, self.substeps, self.horizon)
        self._step = None

    def step(self, x0: np.ndarray, u: np.ndarray, b0: float | None = None, mass: float | None = None) -> np.ndarray:
        """One step of the prediction model's discrete map, x(1) = F(x(0), u, b): the seed's first state."""
        if self._step is None:
            self._step = build_step_function(self.params, self.dt, self.substeps)
        w = env_vector(self.env, b0, self.params.m if mass is None else mass)
        return np.asarray(self._step(np.asarray(x0, float), np.asarray(u, float), w)).reshape(NX)

    def seed(
        self,
        x0: np.ndarray,
        u_seed: np.ndarray,
        b0: np.ndarray | float | None = None,
        mass: float | None = None,
    ) -> SeedTrajectory:
        """Simulate ``u_seed`` (Np, 3) from ``x0`` and linearise along it (steps 2–3 of ch. 3.2)."""
        N = self.horizon
        u_seed = np.asarray(u_seed, dtype=float).reshape(N, NU)
        w = env_vector(self.env, None, self.params.m if mass is None else mass)
        W = np.repeat(w[:, None], N, axis=1)
        if b0 is not None:
            W[0, :] = np.broadcast_to(np.asarray(b0, dtype=float), (N,))
        Xn, A, B, E = self._fn(np.asarray(x0, float), u_seed.T, W)
        Xn = np.asarray(Xn)
        x = np.vstack([np.asarray(x0, float).reshape(1, NX), Xn.T])
        A = np.asarray(A).reshape(NX, N, NX).transpose(1, 0, 2)
        B = np.asarray(B).reshape(NX, N, NU).transpose(1, 0, 2)
        E = np.asarray(E).reshape(NX, N, 1).transpose(1, 0, 2)
        return SeedTrajectory(x=x, u=u_seed.copy(), A=A, B=B, E=E, b=W[0].copy())


def distance_linearization(rp0: np.ndarray, rq0: np.ndarray) -> tuple[float, np.ndarray, np.ndarray]:
    """(d⁰, C, D) of (3.19): d(r_p, r_q) ≈ d⁰ + C Δr_p + D Δr_q at the seed positions."""
    diff = np.asarray(rp0, float)[:2] - np.asarray(rq0, float)[:2]
    d0 = float(np.hypot(diff[0], diff[1]))
    if d0 < 1e-9:
        # coincident seeds: any unit direction is a valid sub-gradient; pick east
        C = np.array([1.0, 0.0])
    else:
        C = diff / d0
    return d0, C, -C

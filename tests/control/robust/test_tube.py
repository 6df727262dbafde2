"""Tube MPC pieces of ch. 6.2: bound grid (6.1)–(6.4), LQR (6.10)–(6.11), offsets (6.22)–(6.27)."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.special import erfinv

from waterborne.control.robust.tube import (
    bound_grid,
    disturbance_responses,
    lqr_gains,
    riccati_gains,
    stationary_gain,
    tube_widths,
)
from waterborne.vessel import CSII_SCALE, CYBERSHIP_II, Environment, Linearizer

PARAMS = CYBERSHIP_II.to_full_scale(CSII_SCALE)
TS = CSII_SCALE.to_full(0.6, "time")
ENV = Environment(force_N=343e3, force_direction_rad=np.pi / 2, force_std_N=274.4e3)
Q = np.diag([100.0, 20.0, 20.0, 0.0, 0.0, 0.0])
QF = np.diag([1e4, 1e4, 1e4, 0.0, 0.0, 0.0])
R = np.eye(3)


@pytest.fixture(scope="module")
def seed():
    lin = Linearizer(PARAMS, ENV, TS, 7)
    return lin.seed(np.array([0.0, 0.0, np.pi / 4, 1.4, 0.0, 0.0]), np.tile([4e5, -2e5, 0.0], (7, 1)))


def test_bound_grid_of_section_6_5():
    """n_b = 21: Z = 0, 0.2, …, 3.8 and M = 1e4; P = erf(Z/√2), P(M) = 1, ascending."""
    g = bound_grid(0.2, 3.9, 1e4)
    assert g.size == 21
    assert g.Z[0] == 0.0 and g.Z[-2] == pytest.approx(3.8) and g.Z[-1] == 1e4
    assert g.P[-1] == 1.0 and np.all(np.diff(g.P) > 0)
    # (6.1) with b̄ = 0, Σ = 1: z = √2 erf⁻¹(p)
    assert g.Z[10] == pytest.approx(np.sqrt(2) * erfinv(g.P[10]), rel=1e-9)
    assert g.P[10] == pytest.approx(0.9545, abs=1e-4)  # z = 2: the "95 %" level


def test_bound_grid_rejects_bad_input():
    """A big value M below z_max is not a valid grid."""
    with pytest.raises(ValueError):
        bound_grid(0.2, 3.9, 3.0)


def test_time_varying_lqr_tends_to_dare(seed):
    """With constant (A, B) and a long horizon the recursion (6.10)–(6.11) reaches the DARE gain."""
    A = np.repeat(seed.A[:1], 200, axis=0)
    B = np.repeat(seed.B[:1], 200, axis=0)
    sc = np.array([CSII_SCALE.factor(q) for q in ("length", "length", "angle", "speed", "speed", "yaw_rate")])
    su = np.array([CSII_SCALE.factor(q) for q in ("force", "force", "moment")])
    Am = A[0] / sc[:, None] * sc[None, :]
    Bm = B[0] / sc[:, None] * su[None, :]
    Km, _ = riccati_gains(np.repeat(Am[None], 200, 0), np.repeat(Bm[None], 200, 0), Q + 1e-6 * np.eye(6), QF, R)
    Kd = stationary_gain(Am, Bm, Q + 1e-6 * np.eye(6), R)
    assert np.allclose(Km[0], Kd, rtol=1e-5, atol=1e-8 * np.abs(Kd).max())


def test_lqr_stabilises_the_deviation(seed):
    """The closed-loop tube grows slower than the open-loop one (A_K is stabilising, ch. 6.2.2)."""
    K = lqr_gains(seed.A, seed.B, Q, QF, R, scale=CSII_SCALE)
    closed = tube_widths(seed.A, seed.B, seed.E, K, ENV.force_std_N)
    opened = tube_widths(seed.A, seed.B, seed.E, np.zeros_like(K), ENV.force_std_N)
    assert closed.state[-1, 1] < 0.5 * opened.state[-1, 1]  # north position, across the force
    assert np.all(closed.state[0] == 0) and np.all(closed.input[0] == 0)  # Δx̃(0) = 0: no offset at i = 0


def test_offsets_bound_every_disturbance_and_are_attained(seed):
    """(6.23): c·Δx̃(i) ≤ z√Σ‖cΘ(i)‖₁ for sampled |Δb| ≤ z√Σ, with equality at Δb = z√Σ·sign(cΘ)."""
    K = lqr_gains(seed.A, seed.B, Q, QF, R, scale=CSII_SCALE)
    tw = tube_widths(seed.A, seed.B, seed.E, K, ENV.force_std_N)
    theta = disturbance_responses(seed.A, seed.B, seed.E, K)
    rng = np.random.default_rng(0)
    z, sig = 2.0, ENV.force_std_N
    for _ in range(200):
        db = rng.uniform(-1, 1, 7) * z * sig
        x = np.zeros(6)
        for i in range(7):  # (6.12) simulated step by step
            u = K[i] @ x
            x = seed.A[i] @ x + seed.B[i] @ u + seed.E[i][:, 0] * db[i]
            assert np.all(np.abs(x) <= z * tw.state[i + 1] + 1e-9)
            assert np.allclose(x, theta[i + 1] @ db[: i + 1])
    c = np.array([0.0, 0.0, 0.0, 0.0, 1.0, 0.0])  # sway speed row
    worst = z * sig * np.sign(c @ theta[7])
    assert c @ theta[7] @ worst == pytest.approx(z * tw.state[7, 4], rel=1e-12)
    # input offsets (6.27) bound K(i)Δx̃(i)
    assert np.allclose(tw.input[3], np.abs(K[3] @ theta[3] * sig).sum(axis=1))


def test_coupling_offset_is_the_position_norm(seed):
    """(6.30): ‖C Θ_r(i)‖₁ with C = (1, 0) is the x-width of the tube."""
    K = lqr_gains(seed.A, seed.B, Q, QF, R, scale=CSII_SCALE)
    tw = tube_widths(seed.A, seed.B, seed.E, K, ENV.force_std_N)
    C = np.tile([1.0, 0.0], (7, 1))
    assert np.allclose(tw.coupling(C), tw.state[1:, 0])

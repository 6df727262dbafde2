"""Vessel layer: Froude scaling, the 3-DOF model (3.1)–(3.6), integration (3.10)."""

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.integrate import solve_ivp
from scipy.optimize import brentq

from waterborne.vessel import (
    CSII_SCALE,
    CYBERSHIP_II,
    Environment,
    FroudeScale,
    Integrator,
    dynamics,
    kinetic_energy,
)
from waterborne.vessel.model import PSI, U, V, X, Y

FULL = CYBERSHIP_II.to_full_scale(CSII_SCALE)
TS = CSII_SCALE.to_full(1.0, "time")


@given(
    value=st.floats(-1e9, 1e9, allow_nan=False),
    lam=st.floats(1.0, 200.0),
    rho=st.floats(0.9, 1.1),
    quantity=st.sampled_from(["length", "time", "speed", "force", "moment", "energy", "inertia", "yaw_rate"]),
)
def test_froude_round_trip(value, lam, rho, quantity):
    """to_model(to_full(v)) == v for every quantity and scale."""
    s = FroudeScale(lam, rho)
    assert s.to_model(s.to_full(value, quantity), quantity) == pytest.approx(value, rel=1e-12, abs=1e-300)


def test_froude_factors_match_thesis_limits():
    """Ch. 4 limits: 2 N -> 686,000 N, 1.5 N·m -> 36,015,000 N·m, 0.2 m/s -> 1.67 m/s, 1 s -> 8.367 s."""
    assert CSII_SCALE.to_full(2.0, "force") == pytest.approx(686_000.0)
    assert CSII_SCALE.to_full(1.5, "moment") == pytest.approx(36_015_000.0)
    assert CSII_SCALE.to_full(0.2, "speed") == pytest.approx(1.673, abs=1e-3)
    assert CSII_SCALE.to_full(1.0, "time") == pytest.approx(8.3666, abs=1e-4)
    assert CSII_SCALE.to_full(1.0, "mass") == pytest.approx(343_000.0)
    assert FroudeScale(70.0, 1.025).to_full(1.0, "force") == pytest.approx(343_000.0 * 1.025)


def test_unknown_quantity_is_rejected():
    """A misspelt quantity name raises with the list of valid names."""
    with pytest.raises(ValueError, match="unknown quantity"):
        CSII_SCALE.to_full(1.0, "forse")


def _surge_root(p, tau_u):
    # steady surge: tau = -(X_u + X_|u|u |u| + X_uuu u^2) u
    return brentq(lambda u: tau_u + (p.X_u + p.X_absu_u * abs(u) + p.X_uuu * u * u) * u, 0.0, 100.0)


@pytest.mark.parametrize("tau_model", [0.5, 1.0, 2.0])
def test_constant_surge_force_converges_to_damping_root(tau_model):
    """From rest under constant surge force, u converges to the root of the surge damping polynomial."""
    tau_u = CSII_SCALE.to_full(tau_model, "force")
    integ = Integrator(FULL, Environment(), TS)
    x = np.zeros(6)
    for _ in range(600):
        x = integ.step(x, np.array([tau_u, 0.0, 0.0]))
    assert x[U] == pytest.approx(_surge_root(FULL, tau_u), rel=1e-6)
    assert abs(x[V]) < 1e-9 and abs(x[PSI]) < 1e-9


def test_surge_check_value_from_thesis_notes():
    """tau_X = 2 N (model) gives about 0.579 m/s model, 4.84 m/s full scale."""
    u_full = _surge_root(FULL, CSII_SCALE.to_full(2.0, "force"))
    assert u_full == pytest.approx(4.84, abs=0.01)
    assert CSII_SCALE.to_model(u_full, "speed") == pytest.approx(0.579, abs=0.001)


@pytest.mark.parametrize("direction", [0.0, 1.0, -2.5])
def test_current_only_hull_drifts_with_current(direction):
    """No force, current only: the hull ends up drifting at the current velocity (3.4)."""
    env = Environment(current_speed_mps=0.5, current_direction_rad=direction)
    integ = Integrator(FULL, env, TS)
    x = np.array([0.0, 0.0, 0.3, 0.0, 0.0, 0.0])
    for _ in range(800):
        x_prev, x = x, integ.step(x, np.zeros(3))
    vel = (x[[X, Y]] - x_prev[[X, Y]]) / TS
    assert vel == pytest.approx(np.array(env.current_xy), abs=1e-4)


@settings(max_examples=15, deadline=None)
@given(theta=st.floats(-math.pi, math.pi), seed=st.integers(0, 1000))
def test_rotating_the_scenario_rotates_the_trajectory(theta, seed):
    """Rotating positions, headings, current and force by theta rotates the trajectory by theta."""
    rng = np.random.default_rng(seed)
    env = Environment(0.3, 0.7, 2e5, -0.4)
    env_rot = Environment(0.3, 0.7 + theta, 2e5, -0.4 + theta)
    x0 = np.array([100.0, -50.0, 0.2, 3.0, 0.2, 0.01])
    c, s = math.cos(theta), math.sin(theta)
    x0r = x0.copy()
    x0r[[X, Y]] = [c * x0[X] - s * x0[Y], s * x0[X] + c * x0[Y]]
    x0r[PSI] += theta
    taus = rng.uniform(-1, 1, (10, 3)) * np.array([6e5, 6e5, 3e7])
    a, b = Integrator(FULL, env, TS), Integrator(FULL, env_rot, TS)
    xa, xb = x0, x0r
    for tau in taus:
        xa, xb = a.step(xa, tau), b.step(xb, tau)
    expect = xa.copy()
    expect[[X, Y]] = [c * xa[X] - s * xa[Y], s * xa[X] + c * xa[Y]]
    expect[PSI] += theta
    assert xb == pytest.approx(expect, abs=1e-6)


def test_full_scale_simulation_is_froude_scaled_model_simulation():
    """Simulating the full-scale hull equals scaling up the model-scale simulation."""
    env_m = Environment(current_speed_mps=0.02, current_direction_rad=0.5, force_N=0.5, force_direction_rad=1.0)
    env_f = Environment(
        current_speed_mps=CSII_SCALE.to_full(0.02, "speed"), current_direction_rad=0.5,
        force_N=CSII_SCALE.to_full(0.5, "force"), force_direction_rad=1.0,
    )
    xm = np.array([1.0, 2.0, 0.3, 0.2, 0.01, 0.02])
    xf = xm * np.array([70.0, 70.0, 1.0, math.sqrt(70), math.sqrt(70), 1 / math.sqrt(70)])
    tau_m = np.array([1.5, 0.3, 0.4])
    tau_f = np.array([CSII_SCALE.to_full(1.5, "force"), CSII_SCALE.to_full(0.3, "force"), CSII_SCALE.to_full(0.4, "moment")])
    im = Integrator(CYBERSHIP_II, env_m, 1.0, substeps=8)
    i_f = Integrator(FULL, env_f, TS, substeps=8)
    for _ in range(20):
        xm, xf = im.step(xm, tau_m), i_f.step(xf, tau_f)
    scaled = xm * np.array([70.0, 70.0, 1.0, math.sqrt(70), math.sqrt(70), 1 / math.sqrt(70)])
    assert xf == pytest.approx(scaled, rel=1e-9, abs=1e-9)


def test_integrator_error_against_fine_reference():
    """Default RK4 sub-stepping stays within 2e-4 m / 5e-5 m/s of a DOP853 reference over one Ts.

    RK4 is fourth order where f is smooth; the |u_r|, |v_r|, |r| terms of D_NL are kinks that
    cost accuracy when a sub-step straddles a sign change, which sets these bounds.
    """
    rng = np.random.default_rng(7)
    env = Environment(0.3, 1.0, 1e5, 2.0)
    integ = Integrator(FULL, env, TS)
    worst_pos = worst_vel = 0.0
    for _ in range(20):
        x0 = np.concatenate([rng.uniform(-500, 500, 2), rng.uniform(-3, 3, 1), rng.uniform([0, -1, -0.05], [5, 1, 0.05])])
        tau = rng.uniform(-1, 1, 3) * np.array([6.86e5, 6.86e5, 3.6e7])
        ref = solve_ivp(lambda t, x: dynamics(x, tau, FULL, env), (0, TS), x0, method="DOP853", rtol=1e-12, atol=1e-10).y[:, -1]
        err = np.abs(integ.step(x0, tau) - ref)
        worst_pos = max(worst_pos, err[:2].max())
        worst_vel = max(worst_vel, err[3:5].max())
    assert worst_pos < 2e-4 and worst_vel < 5e-5


def test_cargo_increases_mass_and_slows_acceleration():
    """m + m_c·TEU (7.47): a loaded hull accelerates less under the same force."""
    loaded = FULL.with_cargo(4, 24_000.0)
    assert loaded.m == pytest.approx(FULL.m + 96_000.0)
    assert loaded.mass_matrix[0, 0] - FULL.mass_matrix[0, 0] == pytest.approx(96_000.0)
    tau = np.array([6e5, 0, 0])
    a_empty = dynamics(np.zeros(6), tau, FULL)[U]
    a_loaded = dynamics(np.zeros(6), tau, loaded)[U]
    assert a_loaded < a_empty
    assert kinetic_energy(np.array([3.0, 0, 0]), loaded) > kinetic_energy(np.array([3.0, 0, 0]), FULL)


def test_stochastic_force_is_seeded():
    """b ~ N(b̄, Σ) (3.6): same seed, same draws; no spread gives the mean."""
    env = Environment(force_N=3e5, force_std_N=5e4)
    a = [env.sample_force(np.random.default_rng(3)) for _ in range(3)]
    b = [env.sample_force(np.random.default_rng(3)) for _ in range(3)]
    assert a == b and a[0] != 3e5
    draws = np.array([env.sample_force(r) for r in [np.random.default_rng(1)] for _ in range(4000)])
    assert draws.mean() == pytest.approx(3e5, rel=0.01) and draws.std() == pytest.approx(5e4, rel=0.05)
    assert Environment(force_N=3e5).sample_force(np.random.default_rng(0)) == 3e5

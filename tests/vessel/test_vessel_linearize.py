"""Successive linearisation (ch. 3.2): shifted seeds, exact discrete Jacobians, (3.19)."""

import numpy as np
import pytest

from waterborne.vessel import CSII_SCALE, CYBERSHIP_II, Environment, Integrator, Linearizer
from waterborne.vessel import distance_linearization, shift_inputs

FULL = CYBERSHIP_II.to_full_scale(CSII_SCALE)
TS = CSII_SCALE.to_full(1.0, "time")
ENV = Environment(0.25, 0.8, 1.5e5, -1.2)
TAU_SCALE = np.array([6.86e5, 6.86e5, 3.6e7])


def _random_state(rng):
    return np.concatenate([rng.uniform(-500, 500, 2), rng.uniform(-3, 3, 1), rng.uniform([0.5, -0.8, -0.04], [5, 0.8, 0.04])])


def test_shift_inputs_drops_first_and_repeats_last():
    """(3.11)–(3.12): u0(i|k) = u(i+1|k-1), u0(Np-1|k) = u(Np-1|k-1)."""
    u = np.arange(12.0).reshape(4, 3)
    s = shift_inputs(u)
    assert np.array_equal(s[:3], u[1:]) and np.array_equal(s[3], u[3])


def test_seed_states_follow_the_plant_map():
    """Seed states are the ZOH simulation of the seed inputs with the mean disturbance."""
    rng = np.random.default_rng(0)
    lin = Linearizer(FULL, ENV, TS, 10)
    integ = Integrator(FULL, ENV, TS, substeps=lin.substeps)
    x0 = _random_state(rng)
    u = rng.uniform(-1, 1, (10, 3)) * TAU_SCALE
    seed = lin.seed(x0, u)
    x = x0
    for i in range(10):
        x = integ.step(x, u[i])
        assert seed.x[i + 1] == pytest.approx(x, rel=1e-10, abs=1e-8)


@pytest.mark.parametrize("seed_value", range(6))
def test_jacobians_match_central_finite_differences(seed_value):
    """A_d, B_d, E_d equal central finite differences of the discrete map (relative error < 1e-5)."""
    rng = np.random.default_rng(seed_value)
    N = 5
    lin = Linearizer(FULL, ENV, TS, N)
    integ = Integrator(FULL, ENV, TS, substeps=lin.substeps)
    x0 = _random_state(rng)
    u = rng.uniform(-1, 1, (N, 3)) * TAU_SCALE
    seed = lin.seed(x0, u)
    for i in range(N):
        xi, ui = seed.x[i], seed.u[i]
        hx = 1e-6 * np.maximum(np.abs(xi), 1.0)
        A_fd = np.column_stack([(integ.step(xi + hx[j] * e, ui) - integ.step(xi - hx[j] * e, ui)) / (2 * hx[j]) for j, e in enumerate(np.eye(6))])
        hu = 1e-6 * TAU_SCALE
        B_fd = np.column_stack([(integ.step(xi, ui + hu[j] * e) - integ.step(xi, ui - hu[j] * e)) / (2 * hu[j]) for j, e in enumerate(np.eye(3))])
        hb = 10.0
        E_fd = (integ.step(xi, ui, b=ENV.force_N + hb) - integ.step(xi, ui, b=ENV.force_N - hb)) / (2 * hb)
        for J, J_fd in ((seed.A[i], A_fd), (seed.B[i], B_fd), (seed.E[i][:, 0], E_fd)):
            scale = np.abs(J_fd).max()
            assert np.abs(J - J_fd).max() / scale < 1e-5


def test_linear_model_predicts_small_perturbations():
    """The incremental model (3.18) predicts a perturbed rollout to second order."""
    rng = np.random.default_rng(11)
    N = 8
    lin = Linearizer(FULL, ENV, TS, N)
    integ = Integrator(FULL, ENV, TS, substeps=lin.substeps)
    # away from the kinks of |u_r|, |v_r|, |r| (the model is only piecewise smooth there)
    x0 = np.array([10.0, 20.0, 0.3, 3.0, 0.5, -0.02])
    u = np.array([3e5, 2e5, -1e7]) * (1 + 0.1 * rng.uniform(-1, 1, (N, 3)))
    seed = lin.seed(x0, u)
    assert np.all(seed.x[:, 4] > 0.1) and np.all(seed.x[:, 5] < -0.005)
    errs = []
    for eps in (1e-2, 5e-3):
        du = eps * rng.uniform(-1, 1, (N, 3)) * TAU_SCALE
        x, dx = x0, np.zeros(6)
        for i in range(N):
            x = integ.step(x, u[i] + du[i])
            dx = seed.A[i] @ dx + seed.B[i] @ du[i]
        errs.append(np.abs(x - (seed.x[N] + dx)).max())
    assert errs[1] < errs[0] / 3  # quadratic: halving eps quarters the error


def test_distance_linearization_matches_gradient():
    """(3.19): d0 is the seed distance; C, D are the gradients of |r_p - r_q|."""
    rp, rq = np.array([3.0, 4.0]), np.array([0.0, 0.0])
    d0, C, D = distance_linearization(rp, rq)
    assert d0 == pytest.approx(5.0)
    assert C == pytest.approx([0.6, 0.8]) and D == pytest.approx([-0.6, -0.8])
    dp = np.array([0.01, -0.02])
    assert np.hypot(*(rp + dp - rq)) == pytest.approx(d0 + C @ dp, abs=1e-4)


@pytest.mark.slow
def test_compiled_seed_function_equals_interpreted(tmp_path, monkeypatch):
    """The gcc-compiled seed/Jacobian function gives the interpreted one's numbers."""
    import shutil

    from waterborne.vessel import linearize as L

    if shutil.which("gcc") is None:
        pytest.skip("no C compiler")
    monkeypatch.setenv("WATERBORNE_CACHE", str(tmp_path))
    fn = L._build_seed_function(FULL, TS, 1, 4)
    cfn = L.compile_function(fn, flags=("-O0",))
    assert cfn is not fn and any(tmp_path.rglob("*.so"))
    rng = np.random.default_rng(5)
    x0 = _random_state(rng)
    U = (rng.uniform(-1, 1, (4, 3)) * TAU_SCALE).T
    W = np.tile(np.array([ENV.force_N, ENV.force_direction_rad, FULL.m, *ENV.current_xy])[:, None], (1, 4))
    for a, b in zip(fn(x0, U, W), cfn(x0, U, W)):
        assert np.asarray(a) == pytest.approx(np.asarray(b), rel=1e-12, abs=1e-12)

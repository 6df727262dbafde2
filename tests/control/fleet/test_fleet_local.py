"""The fleet's vessel-local QP (successive linearisation, ch. 3.2) in LocalQP form."""

import numpy as np
import pytest
import scipy.sparse as sp

from fleet_fixtures import LIMITS, PARAMS, TS, vessel
from waterborne.control.fleet.tracking import TrackingPlanner
from waterborne.control.fleet.warm_qp import WarmQP
from waterborne.vessel import Environment, Integrator

ENV = Environment(0.1, 3.9)


def _planner(arrival=460.0):
    v = vessel("V1", (0.0, 0.0), (411.0, 417.0), arrival)
    return v, TrackingPlanner("V1", PARAMS, LIMITS, ENV, TS, 20, v.waypoints, 0.0, arrival, 10.0)


def _moving_state():
    return np.array([20.0, 25.0, 0.8, 1.2, 0.05, 0.002])


def test_zero_perturbation_is_feasible_and_maps_to_the_seed():
    """z = 0 (stay on the shifted seed) meets every row, and pos_sel·0 + pos_off is the seed path."""
    _, pl = _planner()
    qp = pl.prepare(10.0, _moving_state())
    Az = qp.A @ np.zeros(qp.n)
    assert np.all(qp.l <= Az + 1e-12) and np.all(Az <= qp.u + 1e-12)
    seed = pl.lin.seed(_moving_state(), pl.u_seed)
    assert qp.positions(np.zeros(qp.n)) == pytest.approx(seed.x[1:, :2])


def test_cost_helper_equals_the_solver_objective():
    """LocalQP.cost(z) = ½zᵀPz + qᵀz + const is what OSQP minimised (plus the constant)."""
    _, pl = _planner()
    qp = pl.prepare(10.0, _moving_state())
    w = WarmQP()
    w.load(qp.P, qp.q, qp.A, qp.l, qp.u)
    res = w.solve()
    assert res.ok
    assert qp.cost(res.x) == pytest.approx(res.obj + qp.const, rel=1e-9, abs=1e-9)


def test_predicted_positions_match_the_plant_under_the_planned_inputs():
    """The linearised prediction (3.18) of the optimal plan tracks the nonlinear plant to < 1 m."""
    _, pl = _planner()
    x = _moving_state()
    qp = pl.prepare(10.0, x)
    w = WarmQP()
    w.load(qp.P, qp.q, qp.A, qp.l, qp.u)
    z = w.solve().x
    pred = qp.positions(z)
    u = pl.inputs(z)
    plant = Integrator(PARAMS, ENV, TS)
    xs = x
    err = []
    for i in range(20):
        xs = plant.step(xs, u[i])
        err.append(np.hypot(*(xs[:2] - pred[i])))
    assert max(err) < 1.0


def test_inputs_respect_the_actuator_box():
    """(3.3): every planned τ lies within [τ_min, τ_max]."""
    _, pl = _planner()
    qp = pl.prepare(0.0, np.array([0.0, 0.0, 0.79, 0.0, 0.0, 0.0]))
    w = WarmQP()
    w.load(qp.P, qp.q, qp.A, qp.l, qp.u)
    u = pl.inputs(w.solve().x)
    assert np.all(u <= LIMITS.tau_max + 1e-6) and np.all(u >= LIMITS.tau_min - 1e-6)


def test_matrix_pattern_is_fixed_from_step_to_step():
    """P and A keep one sparsity pattern, so the OSQP workspace is set up once per vessel."""
    _, pl = _planner()
    a = pl.prepare(0.0, np.array([0.0, 0.0, 0.79, 0.0, 0.0, 0.0]))
    b = pl.prepare(4.0, _moving_state())
    for M, N in ((a.P, b.P), (a.A, b.A)):
        M, N = sp.csc_matrix(M), sp.csc_matrix(N)
        assert np.array_equal(M.indptr, N.indptr) and np.array_equal(M.indices, N.indices)


def test_lone_vessel_arrives_close_to_its_preferred_time():
    """Path following with the arrival-aware speed reaches the berth within ±Np·Ts of t_r."""
    v, pl = _planner(arrival=460.0)
    plant = Integrator(PARAMS, ENV, TS)
    x = v.initial_state.copy()
    w = WarmQP()
    t_arr = None
    for k in range(200):
        qp = pl.prepare(k * TS, x)
        w.load(qp.P, qp.q, qp.A, qp.l, qp.u)
        r = w.solve()
        tau = pl.commit(r.x) if r.ok else pl.fallback()
        if pl.arrived(x):
            t_arr = k * TS
            break
        x = plant.step(x, tau)
    assert t_arr is not None and abs(t_arr - 460.0) <= 20 * TS


def test_a_hull_outside_the_speed_box_is_pushed_back_as_hard_as_the_inputs_allow():
    """(3.3) at i = 1: a hull already drifting beyond the sway limit, with a seed that pushes it
    further out, gets ν(1) pulled to the planned box or, where the actuators cannot reach it, to
    the reachable edge — never left at the seed's excursion (the hole of a fresh-install failure)."""
    _, pl = _planner()
    v_hi = pl.limits.nu_max[1] * pl.speed_box_fraction
    x = np.array([20.0, 25.0, 0.8, 1.2, 1.1 * LIMITS.nu_max[1], 0.002])
    pl.u_plan = np.tile([0.0, LIMITS.tau_max[1], 0.0], (20, 1))  # the seed pushes outward
    qp = pl.prepare(10.0, x)
    row = (6 + 3) * pl.Np + 1  # the sway row of ν(1): after the model and the input rows
    assert qp.u[row] < 0.0  # staying on the seed (Δν(1) = 0) is not allowed
    w = WarmQP()
    w.load(qp.P, qp.q, qp.A, qp.l, qp.u)
    res = w.solve()
    assert res.ok
    tau0 = pl.commit(res.x)
    plant = Integrator(PARAMS, ENV, TS)
    v_seed = plant.step(x, np.array([0.0, LIMITS.tau_max[1], 0.0]))[4]
    v_qp = plant.step(x, tau0)[4]
    v_best = plant.step(x, np.array([0.0, LIMITS.tau_min[1], 0.0]))[4]
    assert v_seed > v_hi and v_qp < v_seed - 0.5 * (v_seed - v_best)
    assert v_qp <= max(v_hi, v_best) + 0.02 * LIMITS.nu_max[1]

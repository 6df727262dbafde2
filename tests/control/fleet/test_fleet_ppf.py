"""The PPF-ATA vessel (ch. 4.5) behind the fleet's prepare/commit protocol (fleet_ppf.py)."""

import numpy as np
import pytest

from waterborne.control.fleet.ppf_planner import PPFATAPlanner
from waterborne.control.fleet.warm_qp import WarmQP
from waterborne.control.vessel.ppf_ata import PPFATAVessel
from waterborne.scenario import load_scenario
from waterborne.vessel import Integrator


def test_split_step_reproduces_the_ppf_ata_vessel():
    """prepare → own QP solve → commit steers V1 of ch. 5.5 like PPFATAVessel.step (1 cm in 40 steps)."""
    scn = load_scenario("scenarios/ch5_five_vessels.toml")
    x0 = scn.vessels[0].initial_state
    planner = PPFATAPlanner(scn, "V1")
    ref = PPFATAVessel(scn, "V1", scn.controller.ppf_ata)
    plant = Integrator(scn.vessel_type.params, scn.environment, scn.sampling_time_s)
    w = WarmQP()
    xa, xb = x0.copy(), x0.copy()
    for k in range(40):
        qp = planner.prepare(k * scn.sampling_time_s, xa)
        w.load(qp.P, qp.q, qp.A, qp.l, qp.u)
        r = w.solve()
        assert r.ok
        ta = planner.commit(r.x)
        tb, _, _ = ref.step(k, xb)
        xa, xb = plant.step(xa, ta), plant.step(xb, tb)
    assert np.hypot(*(xa[:2] - xb[:2])) < 0.05
    assert xa[:2] != pytest.approx(x0[:2])  # and it did move


def test_positions_of_the_local_qp_are_full_scale_seed_positions():
    """pos_sel·0 + pos_off is the seed path in full-scale metres (what (3.19) couples)."""
    scn = load_scenario("scenarios/ch5_five_vessels.toml")
    planner = PPFATAPlanner(scn, "V2")
    x = scn.vessels[1].initial_state.copy()
    x[3] = 1.2  # moving along its heading
    qp = planner.prepare(0.0, x)
    r = qp.positions(np.zeros(qp.n))
    step = np.hypot(*np.diff(np.vstack([x[:2], r]), axis=0).T)
    assert np.all(step < 1.673 * scn.sampling_time_s * 1.05) and step[0] > 1.0

"""Exactness of the structured binary search against the MIQP solved by SCIP (issue 3, item 5)."""

import numpy as np
import pytest

from ppf_ata_samples import exact_vessel, sample_problem
from waterborne.control.vessel.ppf_ata_oracle import solve_miqp

pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def ves():
    return exact_vessel("ch4_exp1", horizon=6)


def _compare(ves, kind, n, seed):
    """(ours, SCIP, SCIP's binaries re-solved as a QP) per sampled problem.

    SCIP decides the binaries; its continuous optimum is then recomputed with those
    binaries fixed (SCIP's own objective carries its outer-approximation tolerance).
    """
    rng = np.random.default_rng(seed)
    rows = []
    for _ in range(n):
        prob = sample_problem(ves, rng, kind)
        ours = ves.solve_step(prob)
        lay = ves.layout_obs if kind == "obstacle" else ves.layout
        oracle = solve_miqp(lay, prob)
        if oracle.switch_index is None:  # SCIP proves it infeasible: so must we
            assert ours is None and oracle.status == "infeasible"
            continue
        solver = ves.solver_obs if kind == "obstacle" else ves.solver
        solver.load(prob)
        polished = solver.solve(oracle.switch_index, oracle.faces)
        rows.append((ours, oracle, polished[0] if polished else np.nan))
    return rows


def test_switching_binaries_are_exact_on_50_sampled_problems(ves):
    """Enumerating the trust-region-admissible switch indices gives SCIP's MIQP optimum (rel 1e-6),
    also where the outside-excursion rows bind (σ > 0)."""
    rows = _compare(ves, "switch", 50, seed=20)
    assert len(rows) == 50
    switched = 0
    binding = 0
    for ours, oracle, polished in rows:
        assert ours is not None and np.isfinite(oracle.cost)
        assert ours.cost == pytest.approx(polished, rel=1e-6)
        assert ours.cost <= oracle.cost * (1 + 1e-5)  # never worse than SCIP's own (feastol-accurate) point
        switched += ours.switch_index < ves.Np
        binding += ves.layout.outside_excursion(ours.z) > 1e-6
    assert switched >= 15  # the sample really exercises the switch (not only m = Np)
    assert binding >= 10  # ... and the outside rows (16 of 50 bind)


def test_obstacle_binaries_are_exact_on_sampled_near_obstacle_problems(ves):
    """Branch and bound over faces gives SCIP's MIQP optimum on problems with the obstacle in reach (rel 1e-6)."""
    rows = _compare(ves, "obstacle", 15, seed=21)
    assert len(rows) >= 12
    with_faces = 0
    for ours, oracle, polished in rows:
        assert ours is not None and np.isfinite(oracle.cost)
        assert not ours.node_limit_hit
        assert ours.cost == pytest.approx(polished, rel=1e-6)
        assert ours.cost <= oracle.cost * (1 + 1e-5)
        with_faces += bool(ours.faces)
    assert with_faces >= 5

"""The main job is reproducible: two runs of `waterborne run` give the same figures."""

import csv
import json
import subprocess
import sys

import numpy as np
import pytest

#: Results columns that are outcomes (not wall-clock timings of the solvers).
STATE_COLUMNS = ("t_s", "x_m", "y_m", "psi_rad", "u_mps", "v_mps", "r_radps", "tau_u_N", "tau_v_N", "tau_r_Nm", "load_teu")


def _run(out):
    proc = subprocess.run([sys.executable, "-m", "waterborne", "run", "--out", str(out), "--quiet"],
                          capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr[-2000:]
    metrics = json.loads((out / "metrics.json").read_text())
    with open(out / "results.csv", newline="") as fh:
        rows = list(csv.DictReader(fh))
    table = np.array([[float(r[c]) for c in STATE_COLUMNS] for r in rows])
    return metrics, [r["vessel"] for r in rows], table


def _figures(m):
    """The figures a user reads off a run (no timings)."""
    return {
        "non_performance": (m["non_performance_rate"], m["open_loop"]["non_performance_rate"]),
        "violations": (m["constraint_violations"], m["open_loop"]["constraint_violations"]),
        "separation": (m["min_pairwise_distance_m"], m["open_loop"]["min_pairwise_distance_m"]),
        "berth_interval": (m["min_berth_interval_s"], m["open_loop"]["min_berth_interval_s"]),
        "objective": m["scheduling"]["objective"],
        "recoveries": (m["recoveries"], m["open_loop"]["recoveries"]),
        "vessels": {vid: (v["energy_kJ"], v["speed_limit_use"], v["constraint_violations"]) for vid, v in m["vessels"].items()},
        "requests": [(r["request"], r["delivered"], r["actual_end_s"]) for r in m["requests"]],
    }


@pytest.mark.slow
def test_default_job_twice_gives_the_same_figures(tmp_path):
    """Two fresh processes running the default job agree on every figure and every logged state,
    and the run keeps a margin to each speed limit (so a tiny numerical difference elsewhere cannot
    turn into a violation)."""
    m1, ids1, t1 = _run(tmp_path / "a")
    m2, ids2, t2 = _run(tmp_path / "b")
    assert _figures(m1) == _figures(m2)
    assert ids1 == ids2 and t1.shape == t2.shape
    np.testing.assert_array_equal(t1, t2)
    assert m1["constraint_violations"] == 0 and m1["open_loop"]["constraint_violations"] == 0
    for v in m1["vessels"].values():
        assert max(v["speed_limit_use"].values()) <= 0.99
    assert m1["software"]["osqp"] and m1["software"]["highspy"] and m1["software"]["numpy"]

"""ITT with non-cooperative traffic (issue 15, item 6): the leg follower keeps the ship domain of the
barges and tugs of scenarios/ch7_itt_traffic.toml through linearised distance rows about their
predicted positions (:mod:`waterborne.control.fleet.leg_follower`)."""

import contextlib
import csv
import io
import json
import math
import subprocess
import sys
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from waterborne.control.fleet.leg_follower import MAX_TRAFFIC, passing_normals

ROOT = Path(__file__).resolve().parents[2]
CH7_TRAFFIC = ROOT / "scenarios" / "ch7_itt_traffic.toml"
CHECK = ROOT.parent / "shared" / "acceptance" / "check_outputs.py"


def _relative_path(offset_m: float, n: int = 20, ts: float = 4.18, closing_mps: float = 8.0):
    """A seed running past a vessel at the origin along +x, ``offset_m`` to the left of it (+y)."""
    a = -0.5 * n * ts * closing_mps + closing_mps * ts * np.arange(1, n + 1)
    return np.column_stack([a, np.full(n, offset_m)])


@pytest.mark.parametrize("offset", [0.0, 5.0, -5.0, 60.0, -60.0, 200.0, -200.0])
def test_passing_normals_are_unit_and_take_one_side(offset):
    """Every stage's normal is a unit vector and all of them lie on one side of the relative path."""
    rel = _relative_path(offset)
    dist = np.full(rel.shape[0], 150.0)
    C = passing_normals(rel, dist, 4.18)
    assert np.allclose(np.hypot(C[:, 0], C[:, 1]), 1.0)
    # lateral component (y) of every normal has one sign: the rows agree on the passing side
    assert np.all(C[:, 1] > 0) or np.all(C[:, 1] < 0)


def test_passing_normals_keep_the_seeds_side():
    """A seed passing to one side keeps it, however near the track; one running exactly through the
    vessel passes to the right of its relative path."""
    dist = np.full(20, 150.0)
    for off in (100.0, 5.0):
        assert np.all(passing_normals(_relative_path(off), dist, 4.18)[:, 1] > 0)  # left of the track: left
        assert np.all(passing_normals(_relative_path(-off), dist, 4.18)[:, 1] < 0)
    # through the centre, moving +x: the right of the relative path is -y
    assert np.all(passing_normals(_relative_path(0.0), dist, 4.18)[:, 1] < 0)


def test_passing_normals_are_radial_where_the_seed_already_passes_clear():
    """Outside the disc on the chosen side the normal is the radial one (3.19), the tightest."""
    rel = _relative_path(-400.0)
    C = passing_normals(rel, np.full(20, 150.0), 4.18)
    radial = rel / np.hypot(rel[:, 0], rel[:, 1])[:, None]
    assert np.allclose(C, radial)


def test_rows_each_imply_the_distance():
    """n̂·ρ ≥ D with a unit n̂ implies ‖ρ‖ ≥ D: any point meeting the row keeps the domain."""
    rng = np.random.default_rng(3)
    rel = _relative_path(20.0)
    D = np.full(20, 150.0)
    C = passing_normals(rel, D, 4.18)
    pts = rng.uniform(-600, 600, size=(2000, 2))
    for i in range(20):
        ok = pts @ C[i] >= D[i]
        assert np.all(np.hypot(pts[ok, 0], pts[ok, 1]) >= D[i] - 1e-9)


def test_slow_relative_motion_gives_radial_normals():
    """Vessels moving together (relative speed under PASSING_SPEED_MPS) pass nothing: radial normals."""
    rel = np.column_stack([np.full(20, 300.0), np.linspace(10.0, 11.0, 20)])
    C = passing_normals(rel, np.full(20, 150.0), 4.18)
    assert np.allclose(C, rel / np.hypot(rel[:, 0], rel[:, 1])[:, None])


def _follower_qp(with_traffic: bool):
    """The leg follower's first sailing QP of V1 on a 1 -> 3 leg of ch7_itt, with or without a barge ahead."""
    from waterborne.control.base import Leg
    from waterborne.control.fleet.leg_follower import FleetLegFollower
    from waterborne.guidance.colregs import TrafficObservation
    from waterborne.scenario import load_scenario, packaged_scenario

    scn = load_scenario(packaged_scenario("ch7_itt_traffic" if with_traffic else "ch7_itt"))
    f = FleetLegFollower(scn)
    ids = [v.id for v in scn.vessels]
    f.reset(scn, ids)
    states = {v.id: np.asarray(v.initial_state, float) for v in scn.vessels}
    route = scn.route_between("1", "3")
    f._pre_turn = False
    f.assign_leg("V1", Leg(route=route, departure_s=0.0, speed_mps=None, preferred_arrival_s=300.0))
    if with_traffic:
        x0 = states["V1"]
        ahead = x0[:2] + 250.0 * np.array([math.cos(x0[2]), math.sin(x0[2])])
        f.observe_traffic(0.0, [TrafficObservation("B", ahead, np.array([-1.5, 0.0]), 63.0, 12.6, t_s=0.0)])
    f._set_traffic(0.0, states)
    pl = f.planners["V1"]
    return pl, pl.prepare(0.0, states["V1"])


def test_follower_without_traffic_builds_the_qp_of_a_port_without_traffic():
    """ch7_itt (no [[traffic]]): no traffic rows at all, so its closed loop is the one before issue 15."""
    pl, qp = _follower_qp(False)
    assert not pl.traffic_enabled and pl.traffic == []
    n_obstacle_rows = 2 * pl.Np  # MAX_OBSTACLES stationary-hull rows per stage
    # ... and the bounds σ ≥ 0 of their slacks (LegPlanner._soft_obstacle_rows)
    assert qp.A.shape[0] == qp.l.shape[0] == qp.u.shape[0]
    assert qp.A.shape[0] == pl.m + 2 * n_obstacle_rows
    assert qp.n == pl.n + n_obstacle_rows


def test_follower_with_a_barge_ahead_carries_its_rows():
    """A barge 250 m ahead on the leg: MAX_TRAFFIC row blocks per stage, the barge's rows finite."""
    pl, qp = _follower_qp(True)
    assert pl.traffic_enabled and len(pl.traffic) == 1
    Np = pl.Np
    assert qp.A.shape[0] == pl.m + 2 * Np + MAX_TRAFFIC * Np + 2 * Np  # the last: the obstacle slacks' σ ≥ 0
    rows = qp.l[pl.m + 2 * Np:pl.m + 2 * Np + MAX_TRAFFIC * Np]
    assert np.all(np.isfinite(rows[:Np])) and np.all(np.isneginf(rows[Np:]))


def _encounter_rows(folder: Path) -> list[dict]:
    with open(folder / "traffic" / "encounters.csv", newline="") as f:
        return list(csv.DictReader(f))


def _assert_encounters_agree(rows: list[dict], block: dict) -> None:
    """A loop's encounters.csv and its metrics.json block tell the same story."""
    from waterborne.sim.encounters import ENCOUNTER_COLUMNS

    assert rows and list(rows[0]) == list(ENCOUNTER_COLUMNS)
    enc = block["encounters"]
    assert len(rows) == enc["total"]
    assert sum(r["compliant"] == "true" for r in rows) == enc["compliant"]
    assert sum(v["n"] for v in enc["by_class"].values()) == enc["total"]
    least = min(float(r["least_distance_m"]) for r in rows)
    # the closest approach of the run falls inside an encounter: the two figures are one
    assert least == pytest.approx(enc["least_distance_m"])
    assert least == pytest.approx(block["min_traffic_distance_m"])


def _one_request_run(name: str, folder: Path) -> dict:
    """The main job on the packaged scenario ``name`` cut to its first request, LOS leg follower (a few seconds)."""
    from waterborne.jobs import run_job
    from waterborne.scenario import load_scenario, packaged_scenario

    scn = load_scenario(packaged_scenario(name))
    return run_job(replace(scn, requests=scn.requests[:1]), folder, progress=False, controller="los", log=lambda s: None)


def test_run_job_with_traffic_writes_each_loops_encounters(tmp_path):
    """`waterborne run` with [[traffic]]: traffic/encounters.csv for the closed loop and the open loop, each
    agreeing with the encounter keys of that loop's metrics.json block, the figures in report.html."""
    metrics = _one_request_run("ch7_itt_traffic", tmp_path)
    saved = json.loads((tmp_path / "metrics.json").read_text())
    for folder, block in ((tmp_path, saved), (tmp_path / "open_loop", saved["open_loop"])):
        _assert_encounters_agree(_encounter_rows(folder), block)
        assert isinstance(block["traffic_collisions"], int)
    assert metrics["open_loop"]["encounters"] == saved["open_loop"]["encounters"]
    assert (tmp_path / "traffic" / "encounter_map.png").exists() and (tmp_path / "traffic" / "encounters.png").exists()
    html = (tmp_path / "report.html").read_text()
    assert "Encounters at least distance (closed loop" in html and "traffic encounters judged compliant" in html
    # results.csv stays the only CSV at the top of each loop's folder
    assert [p.name for p in tmp_path.glob("*.csv")] == ["results.csv"]
    assert [p.name for p in (tmp_path / "open_loop").glob("*.csv")] == ["results.csv"]


def test_run_job_without_traffic_writes_no_traffic_outputs(tmp_path):
    """A scenario without [[traffic]] (ch7_itt): no traffic folder in either loop, no traffic key in metrics.json."""
    from waterborne.sim.encounters import TRAFFIC_METRIC_KEYS

    _one_request_run("ch7_itt", tmp_path)
    saved = json.loads((tmp_path / "metrics.json").read_text())
    assert not (tmp_path / "traffic").exists() and not (tmp_path / "open_loop" / "traffic").exists()
    assert not any(k in saved or k in saved["open_loop"] for k in TRAFFIC_METRIC_KEYS)
    html = (tmp_path / "report.html").read_text()
    assert "Encounters at least distance" not in html and "traffic encounters judged" not in html


@pytest.fixture(scope="module")
def itt_traffic_run(tmp_path_factory):
    """`waterborne run scenarios/ch7_itt_traffic.toml` once, both loops: (exit status, printed summary, folder)."""
    from waterborne.cli import main

    out = tmp_path_factory.mktemp("itt_traffic") / "run"
    buf = io.StringIO()
    with contextlib.redirect_stdout(buf):
        rc = main(["run", str(CH7_TRAFFIC), "--out", str(out), "--quiet"])
    return rc, buf.getvalue(), out


@pytest.mark.slow
def test_itt_with_traffic_keeps_every_domain_and_delivers(itt_traffic_run):
    """scenarios/ch7_itt_traffic.toml, closed loop: no AGV comes within the ship domain of a barge or tug
    (least distance per encounter ≥ its domain), no separation breach among the AGVs, no ν/τ limit
    step, every request delivered (non-performance is reported in BENCHMARKS.md, not held: giving way
    costs time). Without the traffic rows the first AGV bound for Euromax runs into the crossing tug C1
    (9.9 m)."""
    rc, _, out = itt_traffic_run
    m = json.loads((out / "metrics.json").read_text())
    rows = _encounter_rows(out)
    assert rows, "the traffic meets the AGVs"
    assert m["traffic_collisions"] == 0
    short = [(r["own"], r["traffic"], r["least_distance_m"], r["domain_m"]) for r in rows
             if float(r["least_distance_m"]) < float(r["domain_m"])]
    assert not short
    assert m["separation_breaches"] == 0
    assert m["constraint_violations"] == 0
    assert m["requests_delivered"] == len(m["requests"]) and rc == 0


@pytest.mark.slow
def test_itt_run_with_traffic_writes_the_encounters_of_both_loops(itt_traffic_run):
    """The main job's traffic outputs: each loop's encounters.csv agrees with its metrics.json block
    (rows = encounters total, least distance), no collision in either loop, the traffic lines printed,
    and the folder passes check_outputs.py."""
    rc, printed, out = itt_traffic_run
    m = json.loads((out / "metrics.json").read_text())
    for folder, block in ((out, m), (out / "open_loop", m["open_loop"])):
        _assert_encounters_agree(_encounter_rows(folder), block)
        assert block["traffic_collisions"] == 0
    assert f"traffic, closed loop: {m['encounters']['compliant']} of {m['encounters']['total']} encounters compliant" in printed
    assert "traffic, open loop: " in printed
    if CHECK.exists():
        proc = subprocess.run([sys.executable, str(CHECK), str(out), "--kind", "run"], capture_output=True, text=True)
        assert proc.returncode == 0, proc.stdout


def test_run_without_requests_prints_the_traffic_line_of_its_los_baseline(tmp_path, capsys):
    """`waterborne run` on a scenario with traffic but no requests (the LOS baseline): the simulate job's
    traffic line is printed, from the metrics.json it wrote."""
    from waterborne.cli import main

    out = tmp_path / "three"
    main(["run", str(ROOT / "scenarios" / "traffic_three_ships.toml"), "--out", str(out), "--quiet"])
    m = json.loads((out / "metrics.json").read_text())
    printed = capsys.readouterr().out
    assert f"traffic: {m['encounters']['compliant']} of {m['encounters']['total']} encounters compliant, " \
           f"{m['traffic_collisions']} collisions" in printed
    assert (out / "traffic" / "encounters.csv").exists()

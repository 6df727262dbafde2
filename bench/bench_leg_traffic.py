"""What traffic costs the ITT leg follower's control step (issue 15): 0, 3 and 10 vessels in reach.

    python bench/bench_leg_traffic.py [--repeats 2] [--duration S] [--profile] [--append]

The closed loop of ``scenarios/ch7_itt_traffic.toml`` (the ch. 7 port, three AGVs, seven
requests, leg follower "dppf-ata-fast", one MILP schedule for every variant) with its
``[[traffic]]`` replaced by generated ``constant`` vessels (63 m barges at 0.3 m/s), variants run
one after the other in each repeat:

* ``none``: no ``[[traffic]]`` at all (the QPs of a port without traffic); run once more before
  the others (a warm-up, not in the table), its AGV positions place the generated vessels;
* ``far``: 10 vessels 6 km away, outside every AGV's reach (the traffic rows are in every QP but
  have infinite bounds: what carrying the pattern costs);
* ``3`` and ``10``: vessels in reach of the sailing AGVs for most of the run;
* ``shipped 8``: the scenario's own eight barges and tugs, whose routes cross the AGVs' lanes
  (the rows bind, the seed refinement runs): what avoiding costs, beside what watching costs.

A generated vessel sails a straight track t ↦ p + v t over the run. Candidates are a 100 m grid of
start points × 8 courses; a track is kept when every point of it keeps ``CLEAR_M`` from every lane
axis and berth (the barges of ch7_itt_traffic keep 170 m to the AGVs' 60 m: here 250 m, so that the
domain of 150.85 m binds only where an AGV leaves its lane) and stays within ``NEAR_M`` of a lane.
Each kept track is scored by the share of the sailing AGV positions of the ``none`` run (one per
vessel and step) within ``REACH_M`` of where the track is at that time — inside the follower's
reach, range < D(N_p) + (‖v_q‖ + u_max) N_p T_s ≈ 790 m, with room to spare — and the best are
taken in score order, each midpoint at least ``SPREAD_M`` from those already taken: the 3-vessel
set is the first three of the 10-vessel set.

Measured per variant: the wall-clock time of ``FleetLegFollower.step`` (the whole fleet's step:
traffic selection and prediction, the local QPs with their seed refinement, ADMM, the station
keeper; not the plant, not the speed assignment), its CPU time (``time.thread_time``, less
sensitive to the other job on the machine), how many traffic vessels were in reach per sailing
AGV and step (what ``LegPlanner.set_traffic`` was handed before the cut to ``MAX_TRAFFIC``), and
what the run kept: least distance to traffic, traffic collisions, separation breaches among the
AGVs, recoveries, ν/τ limit steps, requests delivered. ``--profile`` runs the 10-vessel variant
once more under cProfile, the variant whose wall-clock p99 grew the most, and prints the largest
cumulative entries of the leg follower, its traffic handling and its solvers.
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).parent))
from _common import ROOT, append_benchmarks  # noqa: E402

from waterborne.control.fleet import leg_follower as lf  # noqa: E402
from waterborne.scenario import load_scenario  # noqa: E402
from waterborne.scenario.traffic import TrafficVessel  # noqa: E402
from waterborne.schedule import solve_milp  # noqa: E402
from waterborne.sim.itt import itt_instance, itt_metrics, limit_violations, run_itt  # noqa: E402

SCENARIO = ROOT / "scenarios" / "ch7_itt_traffic.toml"
#: every point of a generated track keeps this from every lane axis and berth (m)
CLEAR_M = 250.0
#: ... and stays within this of some lane axis (m)
NEAR_M = 600.0
#: a sailing AGV this near a generated vessel counts as having it in reach (m)
REACH_M = 650.0
#: least distance between the midpoints of two generated tracks (m)
SPREAD_M = 250.0
SPEED_MPS = 0.3
LENGTH_M, BEAM_M = 63.0, 12.6


def _lane_points(scn, step_m: float = 10.0) -> np.ndarray:
    """Points every ``step_m`` along every lane axis, plus the berths."""
    pts = [np.asarray(b.position, float)[None, :] for b in scn.berths.values()]
    for route in scn.lanes.values():
        wp = np.asarray(route.waypoints, float)
        for a, b in zip(wp[:-1], wp[1:]):
            n = max(2, int(math.ceil(np.hypot(*(b - a)) / step_m)) + 1)
            pts.append(a + np.linspace(0.0, 1.0, n)[:, None] * (b - a))
    return np.vstack(pts)


def _min_dist(points: np.ndarray, cloud: np.ndarray) -> np.ndarray:
    """Distance from each of ``points`` (n, 2) to the nearest of ``cloud`` (m, 2)."""
    return np.sqrt(((points[:, None, :] - cloud[None, :, :]) ** 2).sum(-1)).min(axis=1)


def generated_tracks(scn, n: int, duration_s: float, agv_t: np.ndarray, agv_xy: np.ndarray) -> list[tuple[np.ndarray, float]]:
    """``n`` (start point, course in radians, mathematical) constant-course tracks (module docstring);
    ``agv_t``, ``agv_xy``: the sailing AGV samples (times, positions) they are scored on."""
    cloud = _lane_points(scn)
    lo, hi = cloud.min(axis=0) - NEAR_M, cloud.max(axis=0) + NEAR_M
    gx, gy = np.meshgrid(np.arange(lo[0], hi[0], 100.0), np.arange(lo[1], hi[1], 100.0))
    starts = np.column_stack([gx.ravel(), gy.ravel()])
    starts = starts[_min_dist(starts, cloud) >= CLEAR_M]
    frac = np.linspace(0.0, 1.0, 9)
    cands, scores = [], []
    for course in np.arange(8) * math.pi / 4:
        v = SPEED_MPS * np.array([math.cos(course), math.sin(course)])
        d = np.stack([_min_dist(starts + f * duration_s * v, cloud) for f in frac])
        for p in starts[(d.min(axis=0) >= CLEAR_M) & (d.max(axis=0) <= NEAR_M)]:
            where = p + agv_t[:, None] * v
            cands.append((p, float(course), p + 0.5 * duration_s * v))
            scores.append(float(np.mean(np.hypot(*(agv_xy - where).T) < REACH_M)))
    chosen: list[int] = []
    for k in np.argsort(scores)[::-1]:
        if all(np.hypot(*(cands[k][2] - cands[c][2])) >= SPREAD_M for c in chosen):
            chosen.append(int(k))
        if len(chosen) == n:
            break
    return [(cands[c][0], cands[c][1]) for c in chosen]


def sailing_samples(out) -> tuple[np.ndarray, np.ndarray]:
    """(times, positions) of every sailing AGV row of an ITT outcome's results table."""
    cols = out.sim.columns
    keep = (np.asarray(cols["sailing"], float) > 0) & (np.asarray(cols["kind"]) != "traffic")
    xy = np.column_stack([np.asarray(cols["x_m"], float), np.asarray(cols["y_m"], float)])
    return np.asarray(cols["t_s"], float)[keep], xy[keep]


def with_traffic(scn, tracks, offset=(0.0, 0.0)):
    """``scn`` with its ``[[traffic]]`` replaced by constant vessels on ``tracks`` (shifted by ``offset``)."""
    vessels = tuple(TrafficVessel(id=f"G{i + 1}", kind="constant", length_m=LENGTH_M, beam_m=BEAM_M, speed_mps=SPEED_MPS,
                                  start=np.asarray(p, float) + np.asarray(offset, float), course_rad=c)
                    for i, (p, c) in enumerate(tracks))
    return replace(scn, traffic=replace(scn.traffic, vessels=vessels))


class StepClock:
    """Times ``FleetLegFollower.step`` and counts what ``LegPlanner.set_traffic`` is handed, while installed."""

    def __init__(self):
        self.wall, self.cpu, self.in_reach = [], [], []

    def __enter__(self):
        self._step, self._set = lf.FleetLegFollower.step, lf.LegPlanner.set_traffic
        clock, step, set_traffic = self, self._step, self._set

        def timed_step(follower, t_s, states):
            t0, c0 = time.perf_counter(), time.thread_time()
            out = step(follower, t_s, states)
            clock.wall.append(time.perf_counter() - t0)
            clock.cpu.append(time.thread_time() - c0)
            return out

        def counted_set(planner, predictions):
            predictions = list(predictions)
            clock.in_reach.append(len(predictions))
            return set_traffic(planner, predictions)

        lf.FleetLegFollower.step, lf.LegPlanner.set_traffic = timed_step, counted_set
        return self

    def __exit__(self, *exc):
        lf.FleetLegFollower.step, lf.LegPlanner.set_traffic = self._step, self._set


def run_variant(scn, inst, prof, initial, duration_s):
    """One closed loop; (step clock, metrics, outcome)."""
    with StepClock() as clock:
        out = run_itt(scn, "closed", initial=initial, instance=inst, profiles=prof, controller="dppf-ata-fast",
                      duration_s=duration_s)
    return clock, itt_metrics(out), out


def _fmt(v, spec=".1f"):
    return "–" if v is None else format(v, spec)


def table(results: dict, names: list[str]) -> list[str]:
    """The markdown table: per variant the medians over the repeats of the step statistics."""
    lines = ["| traffic vessels | in reach per sailing AGV-step (mean / max) | step wall median / p99 / max ms | step CPU median / p99 ms "
             "| ratio to none (wall median / p99; CPU median / p99) | least distance to traffic m | traffic collisions "
             "| separation breaches (AGVs) | recoveries | limit steps | delivered |",
             "| --- | --- | --- | --- | --- | ---: | ---: | ---: | ---: | ---: | ---: |"]

    def stat(name, key, q):
        return float(np.median([np.percentile(np.asarray(getattr(c, key)) * 1e3, q) for c, _ in results[name]]))

    base = {(k, q): stat("none", k, q) for k in ("wall", "cpu") for q in (50, 99, 100)}
    for name in names:
        clock, m = results[name][-1]
        reach = np.concatenate([np.asarray(c.in_reach, float) for c, _ in results[name]]) if clock.in_reach else np.zeros(1)
        score = f" ({100 * np.mean(reach >= int(name)):.0f} % with all {name})" if name.isdigit() else ""
        s = {(k, q): stat(name, k, q) for k in ("wall", "cpu") for q in (50, 99, 100)}
        ratio = "; ".join(" / ".join(f"{s[(k, q)] / base[(k, q)]:.2f}" for q in (50, 99)) for k in ("wall", "cpu"))
        lines.append(
            f"| {name} | {reach.mean():.2f} / {reach.max():.0f}{score} | {s[('wall', 50)]:.1f} / {s[('wall', 99)]:.0f} / {s[('wall', 100)]:.0f} "
            f"| {s[('cpu', 50)]:.1f} / {s[('cpu', 99)]:.0f} | {ratio} | {_fmt(m.get('min_traffic_distance_m'))} "
            f"| {m.get('traffic_collisions', '–')} | {m['separation_breaches']} | {m['recoveries']} | {limit_violations(m)} "
            f"| {m['requests_delivered']} / {len(m['requests'])} |")
    return lines


def profile(results: dict, variants: dict, inst, prof, initial, duration_s) -> None:
    """cProfile one more closed loop of the traffic variant whose median wall-clock p99 over its repeats
    grew the most against ``none``; print the follower's largest cumulative entries."""
    import cProfile
    import pstats

    def p99(name):
        return float(np.median([np.percentile(c.wall, 99) for c, _ in results[name]]))

    name = max((n for n in variants if n != "none"), key=p99)
    print(f"\ncProfile of variant {name!r} (wall p99 {1e3 * p99(name):.0f} ms against {1e3 * p99('none'):.0f} ms):")
    pr = cProfile.Profile()
    pr.enable()
    run_variant(variants[name], inst, prof, initial, duration_s)
    pr.disable()
    pstats.Stats(pr).sort_stats("cumulative").print_stats(r"leg_follower|colregs|admm|warm_qp|osqp|ppf_ata|tracking", 30)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=2)
    ap.add_argument("--duration", type=float, default=None, help="simulated seconds (default: the whole run)")
    ap.add_argument("--profile", action="store_true", help="cProfile the 10-vessel variant once more")
    ap.add_argument("--append", action="store_true", help="append the table to BENCHMARKS.md")
    args = ap.parse_args()
    scn = load_scenario(SCENARIO)
    inst, prof = itt_instance(scn, None)
    initial = solve_milp(inst)
    horizon = args.duration or float(scn.duration_s)
    none = replace(scn, traffic=replace(scn.traffic, vessels=()))
    results: dict[str, list] = {}

    def one(name, variant, rep):
        t0 = time.perf_counter()
        clock, m, out = run_variant(variant, inst, prof, initial, args.duration)
        results.setdefault(name, []).append((clock, m))
        print(f"repeat {rep + 1} {name}: {len(clock.wall)} steps, median {1e3 * np.median(clock.wall):.1f} ms, "
              f"{time.perf_counter() - t0:.0f} s", flush=True)
        return out

    # the placement run doubles as the warm-up (the first closed loop of a process is slower: imports,
    # CasADi's code generation) and is not in the table
    agv_t, agv_xy = sailing_samples(one("none", none, -1))
    results.clear()
    tracks = generated_tracks(scn, 10, horizon, agv_t, agv_xy)
    for i, (p, c) in enumerate(tracks):
        print(f"G{i + 1}: start ({p[0]:.0f}, {p[1]:.0f}) m, course {math.degrees(c):.0f} deg (math), {SPEED_MPS} m/s")
    variants = {"none": none, "far (10, 6 km off)": with_traffic(scn, tracks, offset=(6000.0, 6000.0)),
                "3": with_traffic(scn, tracks[:3]), "10": with_traffic(scn, tracks), "shipped 8": scn}
    for rep in range(args.repeats):
        for name, v in variants.items():
            one(name, v, rep)
    lines = table(results, list(variants))
    print("\n".join(lines))
    if args.profile:
        profile(results, variants, inst, prof, initial, args.duration)
    if args.append:
        cmd = "nice -n 19 python bench/bench_leg_traffic.py " + " ".join(sys.argv[1:])
        append_benchmarks("Traffic and the leg follower's step time (issue 15)", cmd, lines)


if __name__ == "__main__":
    main()

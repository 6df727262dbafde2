"""Li & Lim PDPTW reader, independent checker and PyVRP-based solver."""

from __future__ import annotations

import json
import math
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from waterborne.cli import main
from waterborne.errors import WaterborneError
from waterborne.jobs import pdptw_job
from waterborne.schedule.pdptw import (
    check_pdptw,
    format_pdptw,
    read_pdptw,
    route_distance,
    solve_pdptw,
    subinstance,
)

LC101 = Path(__file__).resolve().parents[1] / "data" / "lilim" / "lc101.txt"


@pytest.fixture(scope="module")
def lc101():
    return read_pdptw(LC101)


@pytest.fixture(scope="module")
def small(lc101):
    """The first 8 requests of lc101 and a solution found in 2 s."""
    inst = subinstance(lc101, 8)
    sol = solve_pdptw(inst, 2.0)
    return inst, sol


def test_reader_real_instance(lc101):
    """lc101 reads as 25 vehicles of capacity 200, 106 task nodes in 53 consistent pairs."""
    assert (lc101.n_vehicles, lc101.capacity, lc101.speed) == (25, 200.0, 1.0)
    assert lc101.n_nodes == 106
    assert len(lc101.pickups) == 53
    assert lc101.latest[0] == 1236
    # node 1 is the delivery of pickup 11 (line "1 45 68 -10 912 967 90 11 0")
    assert tuple(lc101.xy[1]) == (45.0, 68.0)
    assert lc101.demand[1] == -10 and lc101.pickup_of[1] == 11 and lc101.delivery_of[11] == 1
    assert (lc101.earliest[1], lc101.latest[1], lc101.service[1]) == (912, 967, 90)
    for p in lc101.pickups:
        d = lc101.delivery_of[p]
        assert lc101.pickup_of[d] == p and lc101.demand[d] == -lc101.demand[p]


def test_format_roundtrip(lc101, tmp_path):
    """format_pdptw writes a file that read_pdptw reads back to identical arrays."""
    path = tmp_path / "copy.txt"
    path.write_text(format_pdptw(lc101))
    again = read_pdptw(path)
    for name in ("xy", "demand", "earliest", "latest", "service", "pickup_of", "delivery_of"):
        assert np.array_equal(getattr(again, name), getattr(lc101, name)), name
    assert (again.n_vehicles, again.capacity) == (lc101.n_vehicles, lc101.capacity)


@pytest.mark.parametrize(
    "edit, needle",
    [
        (lambda L: L[:3] + [L[3].rsplit("\t", 1)[0]] + L[4:], ":4: expected 9 fields"),
        (lambda L: L[:2] + [L[2].replace("-10", "abc", 1)] + L[3:], ":3: field demand: expected a number"),
        (lambda L: L[:2] + [L[2].replace("\t11\t0", "\t12\t0")] + L[3:], ":3: delivery node 1 names pickup 12"),
        (lambda L: L[:2] + L[3:], ":3: field id: expected node 1"),
        (lambda L: ["25\t200"] + L[1:], ":1: header: expected 3 fields"),
        (lambda L: L[:2] + [L[2].replace("912\t967", "967\t912")] + L[3:], ":3: time window"),
    ],
)
def test_reader_rejects_malformed(tmp_path, edit, needle):
    """A malformed file raises WaterborneError naming the file and the offending line."""
    lines = LC101.read_text().splitlines()
    bad = tmp_path / "bad.txt"
    bad.write_text("\n".join(edit(lines)) + "\n")
    with pytest.raises(WaterborneError) as info:
        read_pdptw(bad)
    assert str(bad) in str(info.value)
    assert needle in str(info.value)


def test_reader_missing_file(tmp_path):
    """A missing file is a WaterborneError naming the path."""
    with pytest.raises(WaterborneError, match="not found"):
        read_pdptw(tmp_path / "nope.txt")


def test_solver_small_instance_feasible(small):
    """The solver returns a checker-feasible solution of 8 lc101 requests within its 2 s limit."""
    inst, sol = small
    assert sol.feasible, sol.violations
    assert check_pdptw(inst, sol.routes) == []
    assert sol.time_s < 2.5
    served = sorted(i for r in sol.routes for i in r)
    assert served == list(range(1, inst.n_nodes + 1))
    assert sol.distance == pytest.approx(route_distance(inst, sol.routes))
    assert sol.vehicles == len(sol.routes) >= 1


def test_route_distance_by_hand(lc101):
    """route_distance sums unrounded Euclidean arcs depot -> 3 -> 75 -> depot."""
    xy = lc101.xy
    expect = sum(math.dist(xy[a], xy[b]) for a, b in ((0, 3), (3, 75), (75, 0)))
    assert route_distance(lc101, [[3, 75], []]) == pytest.approx(expect, abs=1e-12)


def _first_route_with_two_requests(routes, inst):
    for k, r in enumerate(routes):
        if sum(inst.demand[i] > 0 for i in r) >= 2:
            return k
    raise AssertionError("expected a route with two requests")


def test_checker_catches_each_rule(small):
    """Each broken rule (coverage, duplicates, pairing, order, capacity, windows, fleet) is named."""
    inst, sol = small
    routes = [list(r) for r in sol.routes]
    assert check_pdptw(inst, routes) == []
    k = _first_route_with_two_requests(routes, inst)
    r = routes[k]
    p = next(i for i in r if inst.demand[i] > 0)
    d = int(inst.delivery_of[p])

    dropped = [list(x) for x in routes]
    dropped[k] = [i for i in r if i not in (p, d)]
    assert any("not served" in m for m in check_pdptw(inst, dropped))

    dup = [list(x) for x in routes] + [[p, d]]
    msgs = check_pdptw(inst, dup)
    assert any("more than once" in m for m in msgs)

    order = [list(x) for x in routes]
    ip, idd = order[k].index(p), order[k].index(d)
    order[k][ip], order[k][idd] = d, p
    assert any(f"delivery {d} is visited before its pickup {p}" in m for m in check_pdptw(inst, order))

    split = [list(x) for x in routes]
    split[k] = [i for i in r if i != d]
    split.append([d])
    msgs = check_pdptw(inst, split)
    assert any(f"pickup {p} is on this route but its delivery {d} is not" in m for m in msgs)

    small_cap = replace(inst, capacity=float(inst.demand[p]) - 1)
    assert any("exceeds capacity" in m for m in check_pdptw(small_cap, routes))

    first = routes[k][0]
    travel = math.dist(inst.xy[0], inst.xy[first])
    assert travel > 0
    # close the first node's window before a vehicle can reach it from the depot
    is_first = np.arange(len(inst.latest)) == first
    late_inst = replace(inst, latest=np.where(is_first, travel / 2, inst.latest),
                        earliest=np.where(is_first, 0.0, inst.earliest))
    assert any(f"node {first} service starts" in m for m in check_pdptw(late_inst, routes))

    short_day = inst.latest.copy()
    short_day[0] = float(max(inst.earliest[i] for i in routes[k]))
    assert any("returns to the depot" in m for m in check_pdptw(replace(inst, latest=short_day), routes))

    if len(routes) >= 2:
        few = replace(inst, n_vehicles=len(routes) - 1)
        assert any("vehicles available" in m for m in check_pdptw(few, routes))
    one_route = [[i for x in routes for i in x]]
    assert not any("vehicles available" in m for m in check_pdptw(replace(inst, n_vehicles=1), one_route))


def test_cli_prints_json_last_line(lc101, tmp_path, capsys):
    """`waterborne pdptw` prints the result as one JSON object on its last line, feasible, within the limit."""
    path = tmp_path / "lc101_6.txt"
    path.write_text(format_pdptw(subinstance(lc101, 6)))
    rc = main(["pdptw", str(path), "--time-limit", "1.5"])
    out = capsys.readouterr().out.strip().splitlines()
    res = json.loads(out[-1])
    assert set(res) == {"instance", "vehicles", "distance", "feasible", "time_s"}
    assert res["instance"] == "lc101_6" and res["feasible"] is True and rc == 0
    assert isinstance(res["vehicles"], int) and res["vehicles"] >= 1
    assert res["time_s"] <= 1.5 + 0.3
    routes = [list(map(int, line.split(":")[1].split())) for line in out if line.startswith("route ")]
    inst = read_pdptw(path)
    assert check_pdptw(inst, routes) == []
    assert res["distance"] == pytest.approx(route_distance(inst, routes), abs=1e-5)


def test_cli_rejects_bad_time_limit(tmp_path):
    """A non-positive --time-limit is a WaterborneError naming the option."""
    with pytest.raises(WaterborneError, match="--time-limit"):
        pdptw_job(LC101, 0)


def test_solver_reports_infeasible_capacity(lc101):
    """A request heavier than the capacity gives feasible=False with a capacity violation, no crash."""
    inst = subinstance(lc101, 3)
    p = inst.pickups[0]
    heavy = replace(inst, capacity=float(inst.demand[p]) - 1)
    sol = solve_pdptw(heavy, 0.5)
    assert not sol.feasible
    assert any("capacity" in m or "not served" in m for m in sol.violations)


def _lines_with_header(header: str) -> str:
    lines = LC101.read_text().splitlines()
    return "\r\n".join([header] + lines[1:]) + "\r\n"


def test_reader_accepts_published_speed_zero(tmp_path, caplog):
    """A header speed of 0 (published files: field unused) reads as speed 1, with a warning naming it."""
    path = tmp_path / "speed0.txt"
    path.write_text(_lines_with_header("25\t200\t0"))
    with caplog.at_level("WARNING", logger="waterborne.schedule.pdptw"):
        inst = read_pdptw(path)
    assert inst.speed == 1.0
    assert any(f"{path}:1" in r.getMessage() and "speed is 0: ignored" in r.getMessage() for r in caplog.records)
    ref = read_pdptw(LC101)
    route = [[3, 75]]
    assert check_pdptw(inst, route) == check_pdptw(ref, route)


def test_reader_rejects_negative_speed(tmp_path):
    """A negative header speed is still an error naming the file, line and field."""
    path = tmp_path / "neg.txt"
    path.write_text(_lines_with_header("25\t200\t-1"))
    with pytest.raises(WaterborneError, match=r":1: header field speed: expected >= 0"):
        read_pdptw(path)


@pytest.mark.parametrize("cut", [7, 15, 25])
def test_reader_says_truncated_mid_line(tmp_path, cut):
    """A file cut in the middle of its last line says it looks truncated and names file and line."""
    text = LC101.read_text()
    n_lines = len(text.splitlines())
    path = tmp_path / "cut.txt"
    path.write_text(text.rstrip("\r\n")[:-cut])
    with pytest.raises(WaterborneError) as info:
        read_pdptw(path)
    msg = str(info.value)
    assert "looks truncated" in msg
    assert f"{path}:{n_lines}" in msg


def test_reader_says_truncated_at_line_end(tmp_path):
    """A file missing its last lines says it looks truncated where a pair link points past the end."""
    lines = LC101.read_text().splitlines()
    path = tmp_path / "short.txt"
    path.write_text("\r\n".join(lines[:-10]) + "\r\n")
    with pytest.raises(WaterborneError, match=r"looks truncated: it ends at line \d+"):
        read_pdptw(path)


def _infeasible_lines(kind: str) -> tuple[list[str], int, int]:
    """lc101's lines with the delivery window of node 1 (pickup 11) made impossible."""
    lines = LC101.read_text().splitlines()
    pick = lines[12].split("\t")  # node 11, the pickup of node 1
    assert pick[0] == "11" and pick[8] == "1"
    e_p = int(pick[4])
    deliv = lines[2].split("\t")
    if kind == "before-open":
        deliv[4], deliv[5] = "0", str(e_p - 1)
    else:  # opens after the pickup but closes before pickup open + service + travel
        deliv[4], deliv[5] = str(e_p), str(e_p + int(pick[6]))
    lines[2] = "\t".join(deliv)
    return lines, 11, 1


@pytest.mark.parametrize("kind", ["before-open", "before-service-and-travel"])
def test_reader_names_infeasible_pair(tmp_path, kind):
    """An instance whose delivery window closes too early names the pair and lines, not a solver message."""
    lines, p, d = _infeasible_lines(kind)
    path = tmp_path / "infeasible.txt"
    path.write_text("\r\n".join(lines) + "\r\n")
    with pytest.raises(WaterborneError) as info:
        read_pdptw(path)
    msg = str(info.value)
    assert str(path) in msg and "infeasible instance" in msg
    assert f"pickup node {p} (line {p + 2}) -> delivery node {d} (line {d + 2})" in msg
    assert "delivery window closes" in msg
    assert "tw_" not in msg  # not PyVRP's field names


def test_solver_names_infeasible_pair(lc101):
    """solve_pdptw on an instance built in code reports the impossible pair as its violation."""
    inst = subinstance(lc101, 3)
    p = inst.pickups[0]
    d = int(inst.delivery_of[p])
    late = inst.latest.copy()
    early = inst.earliest.copy()
    early[d], late[d] = 0.0, inst.earliest[p] - 1
    sol = solve_pdptw(replace(inst, earliest=early, latest=late), 0.5)
    assert not sol.feasible
    assert sol.violations == [
        f"request pickup node {p} -> delivery node {d}: delivery window closes at {late[d]:g}, "
        f"before the pickup's opens at {inst.earliest[p]:g}"
    ]


def test_shared_published_instances_read(tmp_path):
    """Every Li & Lim file in the shared data set reads without error (no false conflicts)."""
    folder = Path(__file__).resolve().parents[3] / "shared" / "data" / "lilim" / "instances"
    files = sorted(folder.glob("*.txt")) if folder.is_dir() else [LC101]
    for f in files:
        inst = read_pdptw(f)
        assert inst.speed == 1.0 and inst.n_nodes > 0


def test_reader_names_request_over_capacity(tmp_path):
    """A request heavier than the capacity is named by pair in the reader's error, not left to the solver."""
    lines = LC101.read_text().splitlines()
    lines[0] = "25\t5\t1"  # lc101's demands are 10..40
    path = tmp_path / "small_q.txt"
    path.write_text("\r\n".join(lines) + "\r\n")
    with pytest.raises(WaterborneError, match=r"infeasible instance.*pickup node \d+ \(line \d+\).*exceeds the vehicle capacity 5"):
        read_pdptw(path)

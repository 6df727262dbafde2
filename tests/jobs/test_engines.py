"""Sweep engines (local pool, Ray): the same rows everywhere, resume after an interruption, one retry."""

import builtins
import csv
import json
from pathlib import Path

import pytest

from waterborne.cli import main
from waterborne.errors import WaterborneError
from waterborne.jobs import engines, sweep
from waterborne.jobs.engines import LocalEngine, VariantTask, check_address, make_engine, run_task
from waterborne.jobs.sweep import TIMING_COLUMNS, parse_axis, run_sweep

ROOT = Path(__file__).resolve().parents[2]
ROUTE = ROOT / "scenarios" / "ch4_route.toml"
#: three LOS runs of the ch. 4 route (a few seconds each) and one value the loader refuses
AXIS = "environment.current_speed_mps=0.0,0.3,-1.0"


def answers(rows: list[dict]) -> list[dict]:
    """The rows without the columns that measure time."""
    return [{k: v for k, v in r.items() if k not in TIMING_COLUMNS} for r in rows]


def table(path: Path) -> list[dict]:
    """sweep.csv as dicts without the timing columns."""
    with open(path / "sweep.csv", newline="") as fh:
        return [{k: v for k, v in r.items() if k not in TIMING_COLUMNS} for r in csv.DictReader(fh)]


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    """The sweep on one local worker: the answer every other engine and worker count must give."""
    out = tmp_path_factory.mktemp("ref")
    rows = run_sweep(ROUTE, [parse_axis(AXIS)], out, job="simulate", controller="los", jobs=1, summary_only=True)
    return rows, out


def test_reference_sweep_has_a_result_and_an_error(reference):
    """The reference sweep is not trivially equal: the currents give different figures, -1 is an error row."""
    rows, _ = reference
    assert [bool(r["error"]) for r in rows] == [False, False, True]
    assert rows[0]["mean_cross_track_m"] != rows[1]["mean_cross_track_m"]
    assert all(r["attempts"] == 1 for r in rows)  # a loader error is the input's fault: not retried


def test_two_local_workers_give_the_same_rows(reference, tmp_path):
    """1 and 2 local worker processes give identical rows and sweep.csv apart from timings."""
    rows, ref_out = reference
    two = run_sweep(ROUTE, [parse_axis(AXIS)], tmp_path, job="simulate", controller="los", jobs=2, summary_only=True)
    assert answers(two) == answers(rows)
    assert table(tmp_path) == table(ref_out)


def test_parquet_copy_holds_the_same_rows(reference):
    """sweep.parquet (when pyarrow is installed) has the rows of sweep.csv, typed."""
    pq = pytest.importorskip("pyarrow.parquet")
    rows, out = reference
    got = pq.read_table(out / "sweep.parquet").to_pylist()
    assert answers(got) == answers(rows)


class StopAfter(LocalEngine):
    """A local engine whose driver is 'killed' (KeyboardInterrupt) right after ``k`` rows were written."""

    def __init__(self, k: int):
        super().__init__(1)
        self.k = k
        self.given: list[int] = []

    def run(self, tasks, on_result, on_start=None):
        self.given += [t.index for t in tasks]
        count = 0

        def counted(t, res):
            nonlocal count
            on_result(t, res)
            count += 1
            if count >= self.k:
                raise KeyboardInterrupt

        super().run(tasks, counted if self.k else on_result, on_start)


def test_resume_runs_only_the_missing_variants(reference, tmp_path):
    """Interrupted after 1 of 3 variants, sweep.csv holds that row; --resume runs only the other two
    (a torn last line is dropped) and the final table equals the uninterrupted run's."""
    rows, ref_out = reference
    axes = [parse_axis(AXIS)]
    with pytest.raises(KeyboardInterrupt):
        run_sweep(ROUTE, axes, tmp_path, job="simulate", controller="los", summary_only=True, engine=StopAfter(1))
    assert len(table(tmp_path)) == 1 and json.loads((tmp_path / "sweep.json").read_text())["complete"] is False
    with open(tmp_path / "sweep.csv", "a") as fh:
        fh.write("2,-1.0,1,1")  # a row cut short by the kill
    again = StopAfter(0)
    resumed = run_sweep(ROUTE, axes, tmp_path, job="simulate", controller="los", summary_only=True, engine=again,
                        resume=True)
    assert sorted(again.given) == [1, 2]
    assert answers(resumed) == answers(rows)
    assert table(tmp_path) == table(ref_out)


def test_resume_refuses_another_sweep(reference, tmp_path):
    """--resume on a folder holding a sweep of other values names what differs instead of mixing tables."""
    run_sweep(ROUTE, [parse_axis("environment.current_speed_mps=-1.0")], tmp_path, summary_only=True)
    with pytest.raises(WaterborneError, match="--resume.*axes"):
        run_sweep(ROUTE, [parse_axis(AXIS)], tmp_path, summary_only=True, resume=True)


def _task(**kw) -> VariantTask:
    return VariantTask(index=0, text=ROUTE.read_text(), source=str(ROUTE), job="simulate", controller="los", **kw)


def test_a_failing_variant_is_retried_once_and_keeps_its_error(monkeypatch):
    """An unexpected error is retried once: flaky once -> a good row after 2 attempts; always -> the error, 2 attempts."""
    calls = {"n": 0}
    real = sweep.SUMMARIES[("simulate", "default")]

    def flaky(metrics, out, scn):
        calls["n"] += 1
        if calls["n"] == 1:
            raise RuntimeError("solver library crashed")
        return real(metrics, out, scn)

    monkeypatch.setitem(sweep.SUMMARIES, ("simulate", "default"), flaky)
    got = []
    LocalEngine(1).run([_task(values={"environment.current_speed_mps": 0.0})], lambda t, r: got.append(r.row))
    assert got[0]["attempts"] == 2 and got[0]["error"] == "" and got[0]["vessels_arrived"] == 1

    def broken(metrics, out, scn):
        raise RuntimeError("always")

    monkeypatch.setitem(sweep.SUMMARIES, ("simulate", "default"), broken)
    got.clear()
    LocalEngine(1).run([_task()], lambda t, r: got.append(r.row))
    assert got[0]["attempts"] == 2 and "RuntimeError: always" in got[0]["error"]


def test_a_lost_worker_is_replaced_and_its_variant_retried(monkeypatch, tmp_path):
    """A pool worker that dies (os._exit) breaks the pool: a new pool runs the lost variants again, once."""
    import os

    flag = tmp_path / "died"
    real = sweep.SUMMARIES[("simulate", "default")]

    def die_once(metrics, out, scn):
        if not flag.exists():
            flag.write_text("x")
            os._exit(3)
        return real(metrics, out, scn)

    monkeypatch.setitem(sweep.SUMMARIES, ("simulate", "default"), die_once)  # forked workers inherit it
    tasks = [VariantTask(index=k, text=ROUTE.read_text(), source=str(ROUTE), job="simulate", controller="los",
                         values={"environment.current_speed_mps": v}) for k, v in enumerate((0.0, 0.3))]
    got = {}
    LocalEngine(2).run(tasks, lambda t, r: got.__setitem__(t.index, r.row))
    assert flag.exists() and sorted(got) == [0, 1]
    assert all(not r["error"] for r in got.values()) and max(r["attempts"] for r in got.values()) == 2


def test_run_task_sends_the_output_folder_back_as_an_archive(tmp_path):
    """With archive=True the task returns its output folder as tar.gz bytes; unpacked, it holds metrics.json."""
    res = run_task(_task(archive=True))
    assert res.archive and not res.row["error"]
    engines.unpack_archive(res.archive, tmp_path / "v")
    assert json.loads((tmp_path / "v" / "metrics.json").read_text())["vessels"]


def test_without_ray_the_engine_says_how_to_install_it(monkeypatch, tmp_path, capsys):
    """--engine ray without Ray installed: exit 1 and a message with the pip command, nothing run."""
    real_import = builtins.__import__

    def no_ray(name, *args, **kwargs):
        if name == "ray" or name.startswith("ray."):
            raise ImportError("No module named 'ray'")
        return real_import(name, *args, **kwargs)

    monkeypatch.setattr(builtins, "__import__", no_ray)
    with pytest.raises(WaterborneError, match=r'pip install .*\[ray\]'):
        make_engine("ray", 2)
    assert main(["sweep", str(ROUTE), "--set", AXIS, "--engine", "ray", "--out", str(tmp_path / "o")]) == 1
    assert "--engine ray" in capsys.readouterr().err and not (tmp_path / "o").exists()


@pytest.mark.parametrize("argv, expected", [
    (["--engine", "dask"], "--engine 'dask': expected one of local, ray"),
    (["--engine", "ray", "--address", "not an address"], "--address 'not an address': expected"),
    (["--address", "localhost:6379"], "--address localhost:6379: only with --engine ray"),
    (["--jobs", "0"], "--jobs 0: expected"),
])
def test_bad_engine_options_name_the_option(argv, expected, tmp_path, capsys):
    """An unknown engine, a malformed address, --address without ray, --jobs 0: exit 1 naming the option."""
    assert main(["sweep", str(ROUTE), "--set", AXIS, "--out", str(tmp_path / "o"), *argv]) == 1
    assert expected in capsys.readouterr().err


@pytest.mark.parametrize("address", ["auto", "10.0.0.5:6379", "ray://head.example:10001"])
def test_cluster_addresses_are_accepted(address):
    """The three address forms Ray documents pass the check."""
    check_address(address)


def test_cli_resume_finishes_an_interrupted_sweep(tmp_path, capsys):
    """`waterborne sweep --resume` on a finished folder runs nothing again and keeps the table."""
    out = tmp_path / "s"
    argv = ["sweep", str(ROUTE), "--set", "environment.current_speed_mps=0.0", "--jobs", "1", "--out", str(out),
            "--summary-only"]
    assert main(argv) == 0
    before = table(out)
    assert main([*argv, "--resume"]) == 0
    assert table(out) == before and "resuming" in capsys.readouterr().out


# ---------------------------------------------------------------- Ray (skipped only where it is not installed)
@pytest.fixture(scope="module")
def ray_cluster():
    """One local Ray for the module (2 CPUs, no dashboard), stopped at the end."""
    ray = pytest.importorskip("ray")
    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False)
    yield ray
    ray.shutdown()


def test_ray_gives_the_rows_of_the_local_engine(reference, ray_cluster, tmp_path):
    """The same sweep as Ray tasks (2 in flight) gives the local engine's rows and sweep.csv apart from timings."""
    rows, ref_out = reference
    got = run_sweep(ROUTE, [parse_axis(AXIS)], tmp_path, job="simulate", controller="los", jobs=2, summary_only=False,
                    engine="ray")
    assert answers(got) == answers(rows)
    assert table(tmp_path) == table(ref_out)
    assert (tmp_path / "variants" / "001" / "metrics.json").exists()  # the archive came back and was unpacked
    assert ray_cluster.is_initialized()  # an engine that did not start Ray leaves it running


def test_ray_resume_after_an_interruption(reference, ray_cluster, tmp_path):
    """Interrupted locally after one variant, the sweep resumes on Ray and ends with the same table."""
    rows, ref_out = reference
    axes = [parse_axis(AXIS)]
    with pytest.raises(KeyboardInterrupt):
        run_sweep(ROUTE, axes, tmp_path, summary_only=True, engine=StopAfter(1))
    resumed = run_sweep(ROUTE, axes, tmp_path, summary_only=True, engine="ray", jobs=2, resume=True)
    assert answers(resumed) == answers(rows) and table(tmp_path) == table(ref_out)


def test_ray_retries_a_failing_task_once(ray_cluster):
    """An unexpected error inside a Ray worker (here: an unknown summary) is retried once, then its row keeps the error."""
    from waterborne.jobs.engines import RayEngine

    got = []
    RayEngine(2).run([_task(summary="no-such-summary")], lambda t, r: got.append(r.row))
    assert got[0]["attempts"] == 2 and "KeyError" in got[0]["error"]

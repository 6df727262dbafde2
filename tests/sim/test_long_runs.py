"""Long runs (issue 14, item 5): the chunked results table, Parquet written as the run goes and
left readable when it stops early, the progress hook, the replay's size on a 24 h table."""

from __future__ import annotations

import io
import json
import math
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

from waterborne.control.base import ControlOutput
from waterborne.control.vessel.los import LOSController
from waterborne.scenario import load_scenario
from waterborne.sim import harness, table as table_mod
from waterborne.sim.harness import PlainProgress, SimResult, simulate
from waterborne.sim.results import PARQUET_NAME, PARTIAL_NAME, ParquetSink, parquet_wanted, table_csv
from waterborne.sim.table import ResultsTable

ROOT = Path(__file__).resolve().parents[2]
CH4 = ROOT / "scenarios" / "ch4_route.toml"
ITT = ROOT / "scenarios" / "ch7_itt.toml"


@pytest.fixture(scope="module")
def ch4():
    return load_scenario(CH4)


class LateLogger:
    """LOS that logs a key from step ``late_from`` on only (a column appearing mid-run), and raises
    ``error`` at step ``fail_at``."""

    name = "late-logger"

    def __init__(self, late_from: int = 10, fail_at: int | None = None, error=RuntimeError):
        self.inner, self.late_from, self.fail_at, self.error, self.k = LOSController(), late_from, fail_at, error, 0

    def reset(self, scenario, ids):
        self.inner.reset(scenario, ids)
        self.k = 0

    def step(self, t, states):
        if self.fail_at is not None and self.k == self.fail_at:
            raise self.error("stopped by the test")
        out = self.inner.step(t, states)
        if self.k >= self.late_from:
            for vid in states:
                out.log.setdefault(vid, {})["late_key"] = float(self.k)
        self.k += 1
        return out


class Recording(ResultsTable):
    """A ResultsTable that also keeps every appended row in a list (the reference)."""

    rows: list = []

    def append(self, row):
        Recording.rows.append(dict(row))
        super().append(row)


def _list_version(rows: list[dict], base) -> dict[str, list]:
    """The table as the list-based harness built it: base columns first, a new column NaN before it."""
    cols = {c: [] for c in base}
    for n, row in enumerate(rows):
        for key in row:
            if key not in cols:
                cols[key] = [math.nan] * n
        for key in cols:
            cols[key].append(row.get(key, math.nan))
    return cols


def test_chunked_table_equals_the_list_version(ch4, monkeypatch):
    """Small chunks (7 rows, a column appearing mid-run): columns, vessel() and the CSV equal the list-built table."""
    monkeypatch.setattr(table_mod, "CHUNK_ROWS", 7)
    monkeypatch.setattr(harness, "ResultsTable", Recording)
    Recording.rows = []
    seen = SimpleNamespace(chunks=0, closed=None)
    counting = SimpleNamespace(write=lambda table, chunk: setattr(seen, "chunks", seen.chunks + 1),
                               close=lambda table, complete, t_s: setattr(seen, "closed", complete))
    res = simulate(ch4, LateLogger(late_from=10), duration_s=60 * ch4.sampling_time_s, sink=counting)
    assert seen.chunks > 5 and seen.closed is True and len(res.columns.chunks) == 1  # joined at the end
    ref = SimResult(scenario=ch4, controller=res.controller, sampling_time_s=res.sampling_time_s,
                    columns=_list_version(Recording.rows, harness.BASE_COLUMNS), steps=res.steps)
    assert list(res.columns) == list(ref.columns)
    for name in ref.columns:
        got, want = res.columns[name], np.asarray(ref.columns[name], dtype=object if name in ("vessel", "kind") else float)
        assert len(got) == len(want)
        if name in ("vessel", "kind"):
            assert got.tolist() == want.tolist()
        else:
            np.testing.assert_array_equal(got, want)
    assert np.isnan(res.columns["late_key"][:10]).all() and res.columns["late_key"][10] == 10.0
    for k, v in ref.vessel("V1").items():
        np.testing.assert_array_equal(res.vessel("V1")[k], v)
    assert table_csv(res) == table_csv(ref)


def test_table_is_compact():
    """A float cell takes 8 bytes and a text cell 4 (Python lists took about 32)."""
    t = ResultsTable(["t_s", "vessel", "x_m"], chunk_rows=1000)
    for k in range(5000):
        t.append({"t_s": float(k), "vessel": "V1", "x_m": 1.0})
        t.end_step()
    t.flush()
    assert t.n_rows == 5000 and t.nbytes() <= 5000 * (8 + 4 + 8) + 3 * 1000 * 8
    assert t["vessel"].tolist() == ["V1"] * 5000


def test_parquet_after_an_interruption_is_readable_and_marked_partial(ch4, tmp_path, monkeypatch):
    """A run stopped at step 40 leaves a valid results.parquet (several row groups, every column, the
    steps before 40) and results.partial.json with complete false and the time reached."""
    pq = pytest.importorskip("pyarrow.parquet")
    monkeypatch.setattr(table_mod, "CHUNK_ROWS", 8)
    sink = ParquetSink(tmp_path, label="closed")
    with pytest.raises(KeyboardInterrupt):
        simulate(ch4, LateLogger(late_from=20, fail_at=40, error=KeyboardInterrupt), sink=sink)
    f = pq.ParquetFile(tmp_path / PARQUET_NAME)
    assert f.metadata.num_row_groups >= 4
    tab = f.read()
    assert tab.num_rows == 40 and "late_key" in tab.column_names  # the late column rewrote the file
    t = np.asarray(tab.column("t_s"))
    np.testing.assert_allclose(t, np.arange(40) * ch4.sampling_time_s)
    assert np.isnan(np.asarray(tab.column("late_key"))[:20]).all()
    marker = json.loads((tmp_path / PARTIAL_NAME).read_text())
    assert marker["complete"] is False and marker["simulated_until_s"] == pytest.approx(39 * ch4.sampling_time_s)
    assert marker["rows"] == 40
    assert not list(tmp_path.glob(".*inprogress"))


def test_parquet_of_a_finished_run_equals_the_table(ch4, tmp_path, monkeypatch):
    """A run that ends: results.parquet holds the in-memory table exactly, and no partial marker."""
    pq = pytest.importorskip("pyarrow.parquet")
    monkeypatch.setattr(table_mod, "CHUNK_ROWS", 16)
    res = simulate(ch4, LateLogger(late_from=5), duration_s=50 * ch4.sampling_time_s, sink=ParquetSink(tmp_path))
    assert res.results_file == tmp_path / PARQUET_NAME and not (tmp_path / PARTIAL_NAME).exists()
    tab = pq.read_table(res.results_file)
    assert tab.column_names == list(res.columns)
    for name in res.columns:
        got = np.asarray(tab.column(name).to_pylist(), dtype=object if name in ("vessel", "kind") else float)
        if name in ("vessel", "kind"):
            assert got.tolist() == res.columns[name].tolist()
        else:
            np.testing.assert_array_equal(got, res.columns[name])


def test_format_choice():
    """auto streams Parquet only above the row threshold; csv never; parquet always; others are refused."""
    assert not parquet_wanted("auto", 15_000) and parquet_wanted("auto", 600_000)
    assert parquet_wanted("parquet", 10) and not parquet_wanted("csv", 10**7)
    with pytest.raises(ValueError):
        parquet_wanted("xlsx", 1)


def test_run_job_interrupted_leaves_out_partial(tmp_path, monkeypatch):
    """waterborne run --format parquet stopped in the closed loop: OUT is not written, OUT.partial holds a
    readable partial results.parquet and metrics.json with complete false."""
    pq = pytest.importorskip("pyarrow.parquet")
    from waterborne.jobs.run import run_main
    from waterborne.sim.itt import ITTController

    monkeypatch.setattr(table_mod, "CHUNK_ROWS", 30)
    real = ITTController.step
    calls = {"n": 0}

    def step(self, t, states):
        calls["n"] += 1
        if calls["n"] > 60:
            raise KeyboardInterrupt
        return real(self, t, states)

    monkeypatch.setattr(ITTController, "step", step)
    out = tmp_path / "run"
    with pytest.raises(KeyboardInterrupt):
        run_main(ITT, out, controller="los", table_format="parquet", log=lambda s: None)
    assert not out.exists()
    part = tmp_path / "run.partial"
    tab = pq.read_table(part / PARQUET_NAME)
    assert tab.num_rows > 0 and set(tab.column("vessel").to_pylist()) >= {"V1"}
    m = json.loads((part / "metrics.json").read_text())
    assert m["complete"] is False and m["loops"]["closed"]["complete"] is False
    assert m["loops"]["closed"]["simulated_until_s"] == pytest.approx(float(np.max(np.asarray(tab.column("t_s")))))


def test_progress_info_counts_requests_and_lateness():
    """progress_info: a request is done once its delivery ends; late TEU are those delivered late or
    overdue undelivered, over all TEU."""
    from waterborne.schedule.travel_times import itt_instance
    from waterborne.sim.berth_service import NodeRecord
    from waterborne.sim.itt import ITTController

    inst, _ = itt_instance(load_scenario(ITT))
    rec = {inst.delivery(r): NodeRecord(inst.delivery(r)) for r in range(inst.n_requests)}
    me = SimpleNamespace(inst=inst, missions={"V1": SimpleNamespace(records=rec)})
    info = ITTController.progress_info(me, 0.0)
    assert info["requests_done"] == 0 and info["requests"] == inst.n_requests and info["non_performance"] == 0.0
    total = float(np.sum(inst.volume_teu))
    rec[inst.delivery(0)].departure_s = float(inst.due_s[0]) - 1.0  # on time
    rec[inst.delivery(1)].departure_s = float(inst.due_s[1]) + 5.0  # late
    info = ITTController.progress_info(me, 0.0)
    assert info["requests_done"] == 2
    assert info["non_performance"] == pytest.approx(float(inst.volume_teu[1]) / total)
    later = float(np.max(inst.due_s)) + 1.0  # every other request is overdue now
    expect = (total - float(inst.volume_teu[0])) / total
    assert ITTController.progress_info(me, later)["non_performance"] == pytest.approx(expect)


def test_harness_shows_the_progress_hook(ch4, monkeypatch):
    """simulate(progress=True) puts the controller's progress_info into the bar's lines."""
    lines = io.StringIO()
    monkeypatch.setattr(harness, "progress_bar", lambda total, desc: PlainProgress(total, desc, stream=lines))
    monkeypatch.setattr(harness, "PROGRESS_INFO_EVERY_S", 0.0)

    class WithInfo(LateLogger):
        def progress_info(self, t):
            return {"requests_done": 1, "requests": 3, "non_performance": 0.25}

    simulate(ch4, WithInfo(), duration_s=20 * ch4.sampling_time_s, progress=True)
    text = lines.getvalue()
    assert "requests 1/3" in text and "non-performance 25.0 %" in text and "100 %" in text


def _day_outcome(hours: float = 24.0, n_vessels: int = 30, ts: float = 4.18):
    """A synthetic 24 h, 30-vessel results table shaped like an ITT run (circles around a port)."""
    n = int(hours * 3600 / ts)
    ids = [f"V{i + 1}" for i in range(n_vessels)]
    t = np.repeat(np.arange(n) * ts, n_vessels)
    phase = np.tile(np.arange(n_vessels), n) * 0.3 + t / 600.0
    cols = {"t_s": t, "vessel": np.tile(np.asarray(ids, dtype=object), n),
            "x_m": 1234.567 * np.cos(phase) + 0.001, "y_m": 987.654 * np.sin(phase) + 0.001,
            "psi_rad": np.mod(phase, 2 * np.pi) + 1e-3, "load_teu": np.floor(np.mod(t / 900.0, 5.0))}
    sim = SimResult(scenario=SimpleNamespace(lanes={}, berths={}, vessel_type=SimpleNamespace(length_m=60.0)),
                    controller="fake", sampling_time_s=ts, columns=cols, steps=n)
    return SimpleNamespace(sim=sim, missions={v: None for v in ids}), n


def test_replay_of_a_24h_run_stays_under_20_mb():
    """The replay of a 24 h, 30-vessel day is decimated to at most REPLAY_MAX_FRAMES frames and stays
    under 20 MB (every step would be over four times larger)."""
    from waterborne.report.itt import REPLAY_MAX_FRAMES, replay_html

    out, n = _day_outcome()
    html = replay_html(out)
    size = len(html.encode())
    assert size <= 20 * 2**20
    data, _ = json.JSONDecoder().raw_decode(html.split("const REPLAY_DATA = ", 1)[1])
    assert len(data["t"]) <= REPLAY_MAX_FRAMES + 1 and data["t"][-1] == pytest.approx(round((n - 1) * 4.18, 1))
    assert data["stride"] == -(-n // REPLAY_MAX_FRAMES)
    assert len(replay_html(out, max_frames=n).encode()) > 4 * size  # every step: over 4 times larger


def test_hard_exit_closes_the_file_or_removes_it(ch4, tmp_path, monkeypatch):
    """The Ctrl-C watcher's clean-up: the row groups written so far become a valid, partial
    results.parquet; with the writer busy (its lock held) the unfinished file is removed instead."""
    pq = pytest.importorskip("pyarrow.parquet")
    monkeypatch.setattr(table_mod, "CHUNK_ROWS", 8)
    for busy in (False, True):
        folder = tmp_path / str(busy)
        sink = ParquetSink(folder)
        tab = ResultsTable(harness.BASE_COLUMNS, sink=sink.write)
        for k in range(20):
            tab.append({"t_s": float(k), "vessel": "V1", "kind": "agv", "x_m": 1.0})
            tab.end_step()
        if busy:
            sink._lock.acquire()
        sink._hard_close()
        sink._remove()  # (a real hard exit ends the process; here the clean-up list is left as it was)
        if busy:
            sink._lock.release()
            assert not (folder / PARQUET_NAME).exists() and not list(folder.glob(".*inprogress"))
            continue
        assert pq.read_table(folder / PARQUET_NAME).num_rows == 16  # two closed chunks of 8
        assert json.loads((folder / PARTIAL_NAME).read_text())["simulated_until_s"] == 15.0


def test_keep_partial_replaces_its_own_folder_only(tmp_path):
    """OUT.partial of an earlier interrupted run is replaced; a folder of that name this project did
    not write is left alone and nothing is kept."""
    from waterborne.jobs.run import PARTIAL_MARKER, keep_partial

    def tmp_run():
        tmp = tmp_path / ".run.tmp"
        tmp.mkdir(exist_ok=True)
        (tmp / PARQUET_NAME).write_bytes(b"PAR1")
        return tmp

    target = tmp_path / "run"
    dest = keep_partial(tmp_run(), target)
    assert dest == tmp_path / "run.partial" and (dest / PARTIAL_MARKER).is_file()
    (dest / "stale.txt").write_text("old")
    assert keep_partial(tmp_run(), target) == dest and not (dest / "stale.txt").exists()
    foreign = tmp_path / "other.partial"
    foreign.mkdir()
    (foreign / "mine.txt").write_text("keep")
    assert keep_partial(tmp_run(), tmp_path / "other") is None and (foreign / "mine.txt").read_text() == "keep"


def test_harness_samples_its_memory_every_sampling_period(ch4, monkeypatch):
    """The harness records its resident memory at t = 0 and every MEMORY_SAMPLE_S of simulated
    time (an hour; here 10 steps): metrics.json's ``resources.tables.<loop>.rss_mb_by_hour``."""
    ts = ch4.sampling_time_s
    monkeypatch.setattr(harness, "MEMORY_SAMPLE_S", 10 * ts)
    res = simulate(ch4, LOSController(), duration_s=45 * ts)
    times = [t for t, _ in res.memory_mb]
    np.testing.assert_allclose(times, [0.0, 10 * ts, 20 * ts, 30 * ts, 40 * ts])
    assert all(20.0 < mb < 1e5 for _, mb in res.memory_mb)  # a Python process with numpy: tens of MB at least

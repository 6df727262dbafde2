"""Output folders, Ctrl-C and argument checks of the ``waterborne`` commands (issue 11, items 2-4).

Output folders are one job's complete output or left as they were; Ctrl-C stops a command
with one line and exit 130; bad arguments fail before anything is computed.
"""

from __future__ import annotations

import errno
import io
import json
import os
import signal
import stat
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest

from waterborne.cli import main
from waterborne.errors import WaterborneError
from waterborne.jobs.folders import MARKER, OutputFolder

REPO = Path(__file__).resolve().parents[2]
ROUTE = REPO / "scenarios" / "ch4_route.toml"
EXP1 = REPO / "scenarios" / "ch4_exp1.toml"
FIVE = REPO / "scenarios" / "ch5_five_vessels.toml"
CHECK = REPO.parent / "shared" / "acceptance" / "check_outputs.py"


def _siblings(out: Path) -> list[str]:
    """Temporary or backup folders a job left beside ``out``."""
    return [p.name for p in out.parent.iterdir() if p.name.startswith(f".{out.name}.")]


def _simulate(out: Path, *extra: str, scenario: Path = ROUTE) -> int:
    return main(["simulate", str(scenario), "--controller", "los", "--out", str(out), "--quiet", *extra])


# ------------------------------------------------------------------ output folders
def test_same_job_rerun_replaces_its_folder_whole(tmp_path):
    """Re-running the same job on the same scenario leaves no file of the earlier run behind."""
    out = tmp_path / "sim"
    assert _simulate(out) == 0
    (out / "stale_from_an_earlier_run.png").write_bytes(b"old")
    first = json.loads((out / "metrics.json").read_text())
    assert first["complete"] is True
    assert _simulate(out) == 0
    assert not (out / "stale_from_an_earlier_run.png").exists()
    assert (out / "results.csv").exists() and (out / "trajectory.png").exists()
    marker = json.loads((out / MARKER).read_text())
    assert (marker["job"], marker["scenario"], marker["complete"]) == ("simulate", str(ROUTE), True)
    assert _siblings(out) == []
    if CHECK.exists():
        proc = subprocess.run([sys.executable, str(CHECK), str(out), "--kind", "simulate"], capture_output=True, text=True)
        assert proc.returncode == 0, proc.stdout + proc.stderr


def test_another_scenarios_folder_is_refused_unless_overwrite(tmp_path, capsys):
    """A folder with another scenario's output is refused (untouched) and replaced with --overwrite."""
    out = tmp_path / "sim"
    assert _simulate(out) == 0
    before = (out / "metrics.json").read_bytes()
    capsys.readouterr()
    assert _simulate(out, scenario=EXP1) == 1
    err = capsys.readouterr().err
    assert "ch4_route.toml" in err and "ch4_exp1.toml" in err and "--overwrite" in err
    assert (out / "metrics.json").read_bytes() == before and _siblings(out) == []
    assert _simulate(out, "--overwrite", scenario=EXP1) == 0
    assert json.loads((out / MARKER).read_text())["scenario"] == str(EXP1)
    assert json.loads((out / "metrics.json").read_text())["scenario"] == "ch4_exp1"


def test_another_jobs_folder_is_refused(tmp_path, capsys):
    """`waterborne run` does not write into a folder that holds `waterborne simulate` output."""
    out = tmp_path / "sim"
    assert _simulate(out) == 0
    capsys.readouterr()
    assert main(["run", str(ROUTE), "--out", str(out), "--quiet"]) == 1
    err = capsys.readouterr().err
    assert "'waterborne simulate'" in err and "'waterborne run'" in err
    assert json.loads((out / MARKER).read_text())["job"] == "simulate"


def test_foreign_files_are_refused(tmp_path, capsys):
    """A folder with files waterborne did not write is refused, and its files stay."""
    out = tmp_path / "mine"
    out.mkdir()
    (out / "notes.txt").write_text("keep me")
    assert _simulate(out) == 1
    err = capsys.readouterr().err
    assert "notes.txt" in err and "--overwrite" in err
    assert sorted(p.name for p in out.iterdir()) == ["notes.txt"] and _siblings(out) == []


def test_empty_existing_folder_is_accepted(tmp_path):
    """An empty folder (e.g. a fresh temporary directory) is a valid --out."""
    out = tmp_path / "empty"
    out.mkdir()
    assert _simulate(out) == 0 and (out / "metrics.json").exists()


def test_out_that_is_a_file_fails_before_computing(tmp_path, capsys):
    """--out naming a file is one clear error, printed before any computation starts."""
    target = tmp_path / "afile"
    target.write_text("x")
    assert main(["simulate", str(ROUTE), "--controller", "los", "--out", str(target)]) == 1
    cap = capsys.readouterr()
    assert "is a file" in cap.err and str(target) in cap.err and "Traceback" not in cap.err
    assert "%" not in cap.err  # no progress line: nothing was simulated
    assert main(["run", "--out", str(target)]) == 1
    cap = capsys.readouterr()
    assert "is a file" in cap.err and "scheduling" not in cap.out
    assert main(["run", "--out", str(target / "sub")]) == 1
    assert "is a file" in capsys.readouterr().err
    assert target.read_text() == "x"


def _read_only(path: Path) -> bool:
    path.chmod(stat.S_IRUSR | stat.S_IXUSR)
    return not os.access(path, os.W_OK)


def test_read_only_folders_are_clear_errors(tmp_path, capsys):
    """A read-only --out, or a read-only folder to create it in, is a clear error, not a traceback."""
    ro = tmp_path / "ro"
    ro.mkdir()
    try:
        if not _read_only(ro):
            pytest.skip("running as root: chmod does not stop writing")
        assert _simulate(ro) == 1
        assert "not writable" in capsys.readouterr().err
        assert _simulate(ro / "new") == 1
        assert "permission denied" in capsys.readouterr().err
        assert not (ro / "new").exists()
    finally:
        ro.chmod(stat.S_IRWXU)


def test_unwritable_folders_are_refused_before_computing(tmp_path, capsys, monkeypatch):
    """The same checks where chmod cannot be used (root): folders the OS says are not writable."""
    real_access = os.access
    ro = tmp_path / "ro"
    ro.mkdir()
    monkeypatch.setattr(os, "access", lambda p, mode: False if Path(p) == ro else real_access(p, mode))
    assert _simulate(ro) == 1
    cap = capsys.readouterr()
    assert "not writable" in cap.err and "%" not in cap.err
    assert _simulate(ro / "new") == 1
    assert "permission denied" in capsys.readouterr().err
    assert list(ro.iterdir()) == []


def test_os_error_while_writing_is_a_clear_error_and_keeps_the_previous_output(tmp_path):
    """A full disk while writing: one WaterborneError naming the path; the previous output stays."""
    out = tmp_path / "o"
    with OutputFolder(out, job="simulate", scenario=ROUTE) as tmp:
        (tmp / "metrics.json").write_text("{}")
    with pytest.raises(WaterborneError, match="no space left"):
        with OutputFolder(out, job="simulate", scenario=ROUTE) as tmp:
            (tmp / "partial.csv").write_text("half")
            raise OSError(errno.ENOSPC, "No space left on device", str(tmp / "results.csv"))
    assert sorted(p.name for p in out.iterdir()) == [MARKER, "metrics.json"] and _siblings(out) == []


def test_interrupt_inside_a_folder_keeps_the_previous_output(tmp_path):
    """KeyboardInterrupt while a job writes: the previous folder is untouched, no temporary folder stays."""
    out = tmp_path / "o"
    with OutputFolder(out, job="run", scenario=ROUTE) as tmp:
        (tmp / "a.txt").write_text("1")
    with pytest.raises(KeyboardInterrupt):
        with OutputFolder(out, job="run", scenario=ROUTE) as tmp:
            (tmp / "a.txt").write_text("2")
            raise KeyboardInterrupt
    assert (out / "a.txt").read_text() == "1" and _siblings(out) == []
    fresh = tmp_path / "deep" / "new"
    with pytest.raises(KeyboardInterrupt):
        with OutputFolder(fresh, job="run", scenario=ROUTE):
            raise KeyboardInterrupt
    assert not (tmp_path / "deep").exists()  # parents it made are removed again


def test_folders_holding_the_working_directory_are_never_replaced(tmp_path, monkeypatch):
    """Even with --overwrite, --out may not be the current folder or one above it."""
    monkeypatch.chdir(tmp_path)
    (tmp_path / "mine.txt").write_text("x")
    for target in (".", str(tmp_path.parent)):
        with pytest.raises(WaterborneError, match="refusing to replace"):
            OutputFolder(target, job="simulate", scenario=ROUTE, overwrite=True).check()
    assert (tmp_path / "mine.txt").exists()


def test_second_sweep_replaces_the_first(tmp_path):
    """Two sweeps into one folder: the second's folder has none of the first's variants."""
    out = tmp_path / "sw"
    assert main(["sweep", str(ROUTE), "--set", "meta.seed=1:2", "--jobs", "1", "--out", str(out)]) == 0
    assert (out / "variants" / "001" / "metrics.json").exists()
    assert main(["sweep", str(ROUTE), "--set", "environment.current_speed_mps=0.1", "--jobs", "1", "--out", str(out),
                 "--summary-only"]) == 0
    assert not (out / "variants").exists()
    saved = json.loads((out / "sweep.json").read_text())
    assert saved["complete"] is True and list(saved["axes"]) == ["environment.current_speed_mps"]


# ------------------------------------------------------------------ arguments
@pytest.mark.parametrize("value", ["-5", "0", "nan", "inf", "abc"])
def test_bad_duration_is_refused(tmp_path, capsys, value):
    """--duration must be a finite number of seconds > 0; nothing is written otherwise."""
    with pytest.raises(SystemExit) as exc:
        main(["simulate", str(ROUTE), f"--duration={value}", "--out", str(tmp_path / "o")])
    assert exc.value.code == 2
    assert "--duration" in capsys.readouterr().err
    assert not (tmp_path / "o").exists()


@pytest.mark.parametrize(
    "argv, names",
    [
        (["simulate", str(ROUTE), "--controller", "foo"], "los, replay, ppf-ata"),
        (["run", "--controller", "foo"], "dppf-ata-fast, dppf-ata-admm, central, los"),
        (["sweep", str(ROUTE), "--set", "meta.seed=1:2", "--controller", "foo"], "los, replay, ppf-ata"),
        (["sweep", str(ROUTE), "--set", "meta.seed=1:2", "--job", "run", "--controller", "foo"], "dppf-ata-fast"),
    ],
)
def test_unknown_controller_fails_before_computing_and_leaves_no_folder(tmp_path, capsys, argv, names):
    """An unknown --controller is refused at once, listing the valid names, and no folder is made."""
    out = tmp_path / "deep" / "o"
    assert main([*argv, "--out", str(out)]) == 1
    cap = capsys.readouterr()
    assert "'foo'" in cap.err and names in cap.err
    assert "scheduling" not in cap.out and "%" not in cap.err
    assert not (tmp_path / "deep").exists()


def test_vessel_that_never_arrives_sets_exit_3(tmp_path, capsys):
    """A simulation that ends before a vessel reaches its destination says so on its last line, exit 3."""
    assert _simulate(tmp_path / "o", "--duration", "100") == 3
    last = capsys.readouterr().out.strip().splitlines()[-1]
    assert last.startswith("not arrived:") and "V1" in last and "exit status 3" in last


def test_undelivered_requests_name_their_vessels():
    """The main job's exit-3 check: requests the closed loop did not deliver, grouped by vessel."""
    from waterborne.sim.itt import undelivered

    metrics = {"requests": [{"request": "R1", "vessel": "V1", "delivered": True},
                            {"request": "R2", "vessel": "V2", "delivered": False},
                            {"request": "R3", "vessel": "V2", "delivered": False}]}
    assert undelivered(metrics) == {"V2": ["R2", "R3"]}
    assert undelivered({"requests": []}) == {}


# ------------------------------------------------------------------ progress
def test_progress_without_a_terminal_is_plain_lines():
    """Without a terminal the progress is one plain line per tenth, never a carriage return."""
    from waterborne.sim.harness import PlainProgress

    buf = io.StringIO()
    bar = PlainProgress(1000, "los", stream=buf)
    for _ in range(100):
        bar.update(10)
    bar.close()
    text = buf.getvalue()
    assert "\r" not in text
    assert text.count("\n") == 10 and "los: 10 %" in text and "los: 100 %" in text


# ------------------------------------------------------------------ Ctrl-C
def _start(args: list[str]) -> subprocess.Popen:
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    return subprocess.Popen([sys.executable, "-m", "waterborne", *args], cwd=REPO, env=env,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def _interrupt_when(proc: subprocess.Popen, ready: str, timeout_s: float = 120.0) -> tuple[float, str, str]:
    """Send SIGINT once a stderr line contains ``ready``; return (seconds to exit, stdout, stderr)."""
    seen = []
    t_end = time.monotonic() + timeout_s
    while time.monotonic() < t_end:
        line = proc.stderr.readline()
        if not line:
            break
        seen.append(line)
        if ready in line:
            break
    assert any(ready in s for s in seen), "".join(seen)
    t0 = time.monotonic()
    proc.send_signal(signal.SIGINT)
    try:
        out, err = proc.communicate(timeout=15)
    except subprocess.TimeoutExpired:
        proc.kill()
        out, err = proc.communicate()
        pytest.fail(f"Ctrl-C ignored: still running 15 s later\n{out}\n{''.join(seen)}{err}")
    return time.monotonic() - t0, out, "".join(seen) + err


def test_ctrl_c_during_the_main_jobs_closed_loop(tmp_path):
    """Ctrl-C while `waterborne run` is in the closed loop (OSQP solving): exit 130 within seconds,
    one line, no traceback, no folder (there was none before)."""
    out = tmp_path / "run"
    proc = _start(["run", "--out", str(out)])
    took, stdout, stderr = _interrupt_when(proc, "itt: 10 %")
    assert proc.returncode == 130, stdout + stderr
    assert took < 5.0
    assert "Traceback" not in stderr and "\r" not in stderr
    assert stderr.strip().splitlines()[-1] == "interrupted: no output written"
    assert not out.exists() and _siblings(out) == []


def test_ctrl_c_with_the_loops_in_worker_processes_keeps_their_partial_tables(tmp_path):
    """`waterborne run --jobs 2 --format parquet`: the closed and the open loop run in two worker
    processes at once; Ctrl-C in the closed loop stops both within seconds (exit 130, one line, no
    traceback), OUT is not written, and OUT.partial holds each loop's results.parquet, readable and
    marked partial at the time its worker stopped. The open loop, which re-plans nothing, may have
    ended before the Ctrl-C (in a `.ci/run` on a quiet machine it was complete, 1,491 rows, when the
    closed loop printed 10 %): it is then marked complete, its table whole."""
    pq = pytest.importorskip("pyarrow.parquet")
    out = tmp_path / "run"
    proc = _start(["run", "--out", str(out), "--jobs", "2", "--format", "parquet"])
    took, stdout, stderr = _interrupt_when(proc, "itt: 10 %")
    assert proc.returncode == 130, stdout + stderr
    assert took < 10.0
    assert "2 processes at once" in stdout
    assert "Traceback" not in stderr
    assert stderr.strip().splitlines()[-1].startswith("interrupted: partial results in")
    assert not out.exists()
    part = tmp_path / "run.partial"
    m = json.loads((part / "metrics.json").read_text())
    assert m["complete"] is False and set(m["loops"]) == {"closed", "open"}
    assert m["loops"]["closed"]["complete"] is False
    for loop, sub in (("closed", part), ("open", part / "open_loop")):
        tab = pq.read_table(sub / "results.parquet")
        assert tab.num_rows > 0
        if not m["loops"][loop]["complete"]:
            assert m["loops"][loop]["simulated_until_s"] == pytest.approx(max(tab.column("t_s").to_pylist()))


def test_ctrl_c_during_simulate_keeps_the_previous_output(tmp_path):
    """Ctrl-C during `waterborne simulate` into a folder with an earlier complete run: that run stays whole."""
    out = tmp_path / "sim"
    assert main(["simulate", str(FIVE), "--controller", "dppf-ata-fast", "--duration", "10", "--out", str(out),
                 "--quiet"]) == 3
    before = {p.name: p.read_bytes() for p in out.iterdir()}
    proc = _start(["simulate", str(FIVE), "--controller", "dppf-ata-fast", "--out", str(out)])
    took, stdout, stderr = _interrupt_when(proc, "dppf-ata-fast: 10 %")
    assert proc.returncode == 130, stdout + stderr
    assert took < 5.0
    assert "Traceback" not in stderr and "\r" not in stderr
    assert stderr.strip().splitlines()[-1] == f"interrupted: no output written; previous output in {out} kept"
    assert {p.name: p.read_bytes() for p in out.iterdir()} == before and _siblings(out) == []


def test_ctrl_c_during_a_long_c_call_still_exits(tmp_path):
    """When the main thread is stuck in one long call, the watcher runs the cleanups and exits 130 itself."""
    flag = tmp_path / "cleaned"
    code = textwrap.dedent(f"""
        import time
        from waterborne import interrupt
        with interrupt.sigint_guard():
            interrupt.on_hard_exit(lambda: open({str(flag)!r}, "w").close())
            ready = False
            while True:      # stands for a solver's C loop that never returns to Python: a
                try:         # KeyboardInterrupt raised around the sleep is swallowed too
                    if not ready:
                        ready = True
                        print("ready", file=__import__("sys").stderr, flush=True)
                    time.sleep(60)
                except KeyboardInterrupt:
                    pass
    """)
    proc = subprocess.Popen([sys.executable, "-c", code], cwd=REPO, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True)
    took, _, stderr = _interrupt_when(proc, "ready")
    assert proc.returncode == 130 and took < 5.0
    assert stderr.strip().splitlines()[-1] == "interrupted: no output written"
    assert flag.exists()


def test_guard_restores_the_signal_state():
    """After a command, SIGINT is unblocked and handled as before (a test process keeps its Ctrl-C)."""
    before = signal.getsignal(signal.SIGINT)
    assert main(["validate", str(ROUTE)]) == 0
    assert signal.getsignal(signal.SIGINT) is before
    if hasattr(signal, "pthread_sigmask"):
        assert signal.SIGINT not in signal.pthread_sigmask(signal.SIG_BLOCK, set())


def test_simulate_prints_the_scenarios_warnings_before_computing(tmp_path, capsys):
    """A scenario whose preferred arrival no hull can make (ch4_exp2) is run, but says so first."""
    scn = Path(__file__).resolve().parents[2] / "scenarios" / "ch4_exp2.toml"
    rc = main(["simulate", str(scn), "--controller", "los", "--duration", "20", "--quiet", "--out", str(tmp_path / "o")])
    out = capsys.readouterr().out.splitlines()
    assert out[0].startswith("warning: ") and "earlier than the speed limit allows" in out[0]
    assert rc == 3  # 20 s is not enough to arrive: said on the last line


def test_ctrl_c_that_a_c_extension_wraps_is_still_an_interrupt(monkeypatch, capsys):
    """A Ctrl-C raised inside CasADi comes back as SystemError ("returned a result with an exception
    set"): after a Ctrl-C any error is the interrupt — exit 130, one line, no traceback."""
    from waterborne import cli, interrupt

    def wrapped(args):
        interrupt._requested.set()  # what the watcher does when SIGINT arrives
        raise SystemError("<function DM.__array__> returned a result with an exception set")

    monkeypatch.setitem(cli.COMMANDS, "pdptw", wrapped)
    assert cli.main(["pdptw", "any.txt"]) == 130
    err = capsys.readouterr().err.strip().splitlines()
    assert err == ["interrupted: no output written"]


def test_an_error_without_ctrl_c_is_not_taken_for_one(monkeypatch):
    """The other side: the same SystemError with no Ctrl-C is a real bug and propagates."""
    from waterborne import cli

    def broken(args):
        raise SystemError("a real bug")

    monkeypatch.setitem(cli.COMMANDS, "pdptw", broken)
    with pytest.raises(SystemError, match="a real bug"):
        cli.main(["pdptw", "any.txt"])

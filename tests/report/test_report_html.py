"""report.html of the main job carries the separation-over-time, waiting-per-berth and port-day figures."""

from __future__ import annotations

from fake_itt import fake_run
from waterborne.jobs.run import _figures
from waterborne.report.itt import write_report
from waterborne.sim.itt import itt_metrics


def test_report_has_separation_and_waiting_figures(tmp_path):
    """The main job's figure list includes separation over time and waiting per berth, both written
    as PNGs and embedded in report.html."""
    inst, initial, outs = fake_run(24, 6, 3600.0)
    figs = _figures(tmp_path, inst, initial, outs)
    names = {name: path for name, path in figs}
    sep = next(p for n, p in names.items() if n.startswith("Separation over time"))
    wait = next(p for n, p in names.items() if n.startswith("Waiting per berth"))
    assert sep.name == "separation.png" and sep.stat().st_size > 0
    assert wait.name == "berth_waiting.png" and wait.stat().st_size > 0
    html = write_report(tmp_path, "t", [{"figure": "x"}], {}, figs, [], {}).read_text(encoding="utf-8")
    assert "<h2>Separation over time" in html and "<h2>Waiting per berth" in html
    assert html.count("data:image/png;base64") == len(figs)


def test_report_has_the_port_day_figure_given_the_loops_metrics(tmp_path):
    """With the loops' metrics (as the main job passes them) the figure list ends with the port-day
    figure, written as port_day.png; without them it is not drawn."""
    inst, initial, outs = fake_run(24, 6, 3600.0)
    assert not any(n.startswith("Port day") for n, _ in _figures(tmp_path / "a", inst, initial, outs))
    figs = _figures(tmp_path / "b", inst, initial, outs, {m: itt_metrics(o) for m, o in outs.items()})
    name, path = figs[-1]
    assert name.startswith("Port day") and path.name == "port_day.png"
    assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"

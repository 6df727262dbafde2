"""report.html of the main job carries the separation-over-time and waiting-per-berth figures."""

from __future__ import annotations

from fake_itt import fake_run
from waterborne.jobs.run import _figures
from waterborne.report.itt import write_report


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

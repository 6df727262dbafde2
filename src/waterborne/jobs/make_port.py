"""The port generator job, ``waterborne make-port``: a port file's berths and lanes with a generated
fleet and demand, written as a scenario file (:mod:`waterborne.scenario.generate` draws it).

The output file is checked before anything is drawn: an existing file is replaced only with
``overwrite``, a folder or an unwritable place is refused with a message naming the path; the
file is written atomically and loaded back (its warnings, e.g. a request that must be late,
come back with the outcome).
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from pathlib import Path

from waterborne.errors import WaterborneError
from waterborne.io import atomic_write_text
from waterborne.scenario import load_scenario
from waterborne.scenario.generate import ControllerOverrides, DemandMix, PortDay, SchedulingOverrides, generate_port_scenario


@dataclass(frozen=True)
class MakePortOutcome:
    """What ``make-port`` wrote: the file, its scenario name, fleet and request counts, and the
    loader's warnings about it (the file is valid; warnings say what may be late or unmeasured)."""

    path: Path
    name: str
    vessels: int
    requests: int
    warnings: tuple[str, ...]
    #: per berth, :func:`~waterborne.schedule.diagnose.berth_load` of the written scenario
    berth_load: dict = field(default_factory=dict)

    def load_line(self) -> str:
        """One line: each berth's share of its span that its services and berth intervals need."""
        if not self.berth_load:
            return "berth load: no services"
        busiest = max(self.berth_load, key=lambda b: self.berth_load[b]["share"])
        parts = ", ".join(f"{b} {100.0 * v['share']:.0f} %" for b, v in self.berth_load.items())
        return (f"berth load (services + T between them / first release to last due + d_max): {parts}; "
                f"busiest {busiest}")


def _label(p: str | os.PathLike) -> str:
    """A path as the file header names it: normalised, forward slashes (``./a/b.toml`` -> ``a/b.toml``)."""
    return Path(os.path.normpath(str(p))).as_posix()


def _check_target(out: Path, overwrite: bool) -> None:
    if out.is_dir():
        raise WaterborneError(f"--out {out}: is a folder; expected a scenario file name (e.g. {out / 'port.toml'})")
    if out.exists() and not overwrite:
        raise WaterborneError(f"--out {out}: the file exists; pass --overwrite to replace it")
    if out.suffix != ".toml":
        raise WaterborneError(f"--out {out}: expected a .toml file name (scenarios are TOML files)")


def make_port_job(port_file: str | os.PathLike, out: str | os.PathLike, vessels: int, requests: int | None,
                  horizon_s: float, seed: int, demand: DemandMix | PortDay | None = None,
                  scheduling: SchedulingOverrides | None = None, name: str | None = None,
                  overwrite: bool = False, controller: ControllerOverrides | None = None) -> MakePortOutcome:
    """Generate the scenario (:func:`~waterborne.scenario.generate.generate_port_scenario`) and write it to ``out``.

    The header's regeneration command names ``port_file`` and ``out`` as given (normalised);
    ``name`` defaults to the stem of ``out``. ``demand`` a :class:`~waterborne.scenario.generate.PortDay`
    draws a port day (``requests`` None when it gives ``teu_per_day``). Raises WaterborneError on a bad argument, port
    file or output path, before anything is written.
    """
    target = Path(out)
    _check_target(target, overwrite)
    text = generate_port_scenario(port_file, vessels, requests, horizon_s, seed, demand, scheduling=scheduling,
                                  controller=controller, name=name, port_label=_label(port_file), out_label=_label(out))
    try:
        atomic_write_text(target, text)
    except OSError as exc:
        raise WaterborneError(f"--out {target}: cannot write the file ({exc.strerror or exc})") from None
    scn = load_scenario(target)
    from waterborne.schedule.diagnose import berth_load
    from waterborne.schedule.travel_times import itt_instance

    inst, _ = itt_instance(scn)
    load = berth_load(inst)
    warnings = list(scn.warnings)
    warnings += [f"berth {b}: its {int(v['services'])} services and the berth interval T = {inst.berth_interval_s:.0f} s "
                 f"between them need {v['need_s']:.0f} s, {100.0 * v['share']:.0f} % of the {v['span_s']:.0f} s from its "
                 f"first release to its last due time + d_max: unless vessels combine services in one stay, some request there is late"
                 for b, v in load.items() if v["share"] > 1.0]
    return MakePortOutcome(target, scn.name, len(scn.vessels), len(scn.requests), tuple(warnings), load)

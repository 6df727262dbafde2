"""The public simulation API that the CLI and notebooks share.

>>> from waterborne.scenario import load_scenario
>>> from waterborne.sim.api import run_simulation
>>> scn = load_scenario("scenarios/ch4_route.toml")
>>> result, metrics = run_simulation(scn, "los", out_dir="out/ch4_los")   # doctest: +SKIP
"""

from __future__ import annotations

from importlib import import_module
from pathlib import Path
from typing import Callable

from waterborne.errors import WaterborneError

from .harness import SimResult, simulate
from .results import write_run


def _los(scn):
    from waterborne.control.los import LOSController

    return LOSController()


def _replay(scn):
    from waterborne.control.replay import ReplayController

    return ReplayController()


def _lazy(module: str, attr: str, *args) -> Callable:
    def factory(scn):
        try:
            fn = getattr(import_module(module), attr)
        except (ImportError, AttributeError) as exc:
            raise WaterborneError(f"controller not available in this build ({module}.{attr}: {exc})") from None
        return fn(scn, *args)

    return factory


#: Controller name -> factory(scenario) -> Controller.
CONTROLLERS: dict[str, Callable] = {
    "los": _los,
    "replay": _replay,
    "ppf-ata": _lazy("waterborne.control.ppf_ata", "make_controller"),
    "central": _lazy("waterborne.control.fleet", "make_controller", "central"),
    "dppf-ata-admm": _lazy("waterborne.control.fleet", "make_controller", "admm"),
    "dppf-ata-fast": _lazy("waterborne.control.fleet", "make_controller", "fast"),
    "rdmpc": _lazy("waterborne.control.rdmpc", "make_controller"),
}

#: Controller name -> extra figure writers (module, function(result, out_dir)).
FIGURES: dict[str, list[tuple[str, str]]] = {
    "ppf-ata": [("waterborne.report.ppf_ata", "plot_ppf_ata")],
    "central": [("waterborne.report.fleet", "plot_fleet")],
    "dppf-ata-admm": [("waterborne.report.fleet", "plot_fleet")],
    "dppf-ata-fast": [("waterborne.report.fleet", "plot_fleet")],
    "rdmpc": [("waterborne.report.fleet", "plot_fleet"), ("waterborne.report.robust", "plot_robust")],
}


def make_controller(scenario, name: str):
    """Build the controller called ``name`` for ``scenario``."""
    try:
        factory = CONTROLLERS[name]
    except KeyError:
        raise WaterborneError(f"unknown controller {name!r}; expected one of {', '.join(CONTROLLERS)}") from None
    return factory(scenario)


def run_simulation(
    scenario,
    controller: str = "los",
    out_dir: str | Path | None = None,
    progress: bool = False,
    duration_s: float | None = None,
) -> tuple[SimResult, dict]:
    """Simulate ``scenario`` under the named controller; write outputs if ``out_dir`` is given.

    Returns the result and its metrics (the metrics.json object).
    """
    ctrl = make_controller(scenario, controller)
    result = simulate(scenario, ctrl, progress=progress, duration_s=duration_s)
    result.controller = controller
    if out_dir is None:
        from .metrics import run_metrics

        return result, run_metrics(result)
    out = Path(out_dir)
    metrics = write_run(result, out)
    write_figures(result, controller, out)
    return result, metrics


def write_figures(result: SimResult, controller: str, out: Path) -> list[Path]:
    """The trajectory plot plus the controller's own figures (failures become events, not crashes)."""
    from waterborne.report.trajectory import plot_trajectories

    paths = [plot_trajectories(result, out / "trajectory.png")]
    for module, attr in FIGURES.get(controller, []):
        try:
            fn = getattr(import_module(module), attr)
        except (ImportError, AttributeError):
            continue
        made = fn(result, out)
        if made:
            paths.extend(made if isinstance(made, (list, tuple)) else [made])
    return paths


def check_controller(name: str, option: str = "--controller") -> None:
    """Refuse an unknown controller name before anything is computed, listing the valid ones."""
    if name not in CONTROLLERS:
        raise WaterborneError(f"{option} {name!r}: unknown controller; expected one of {', '.join(CONTROLLERS)}")


def never_arrived(scenario, metrics: dict, controller: str) -> list[str]:
    """Vessels with a task (a destination) that did not arrive; a replay has no destination."""
    if controller == "replay":
        return []
    return [vid for vid, m in metrics.get("vessels", {}).items()
            if m.get("arrival_time_s") is None and scenario.tasks_for(vid)]


#: exit status of simulate/run when a vessel never arrived (the last line says which)
EXIT_NOT_ARRIVED = 3


def simulate_cli(args) -> int:
    """``waterborne simulate SCENARIO --controller NAME --out DIR``.

    Exit 0, or :data:`EXIT_NOT_ARRIVED` when a vessel with a destination never arrived.
    """
    from waterborne.output_folder import OutputFolder
    from waterborne.scenario import load_scenario

    check_controller(args.controller)
    scn = load_scenario(args.scenario)
    with OutputFolder(args.out, job="simulate", scenario=args.scenario, overwrite=getattr(args, "overwrite", False)) as tmp:
        result, metrics = run_simulation(scn, args.controller, out_dir=tmp, progress=not args.quiet, duration_s=args.duration)
    print(f"{scn.name}: {args.controller}, {metrics['steps']} steps, {metrics['wall_time_s']:.2f} s wall "
          f"(real-time factor {metrics['real_time_factor']:.0f})")
    for vid, m in metrics["vessels"].items():
        arr = m["arrival_time_s"]
        print(f"  vessel {vid}: arrival {'-' if arr is None else f'{arr:.0f} s'}, mean cross-track "
              f"{m['mean_cross_track_m']:.2f} m, energy {m['energy_kJ']:.3g} kJ, violations {m['constraint_violations']}")
    if metrics.get("min_pairwise_distance_m") is not None:
        print(f"  min pairwise distance {metrics['min_pairwise_distance_m']:.1f} m")
    print(f"outputs in {Path(args.out).resolve()}")
    missing = never_arrived(scn, metrics, args.controller)
    if missing:
        end = metrics["steps"] * metrics["sampling_time_s"]
        print(f"not arrived: vessel{'s' if len(missing) > 1 else ''} {', '.join(missing)} never reached "
              f"{'their destinations' if len(missing) > 1 else 'its destination'} in {end:.0f} simulated s "
              f"(exit status {EXIT_NOT_ARRIVED})")
        return EXIT_NOT_ARRIVED
    return 0

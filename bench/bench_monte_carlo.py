"""Monte Carlo of the disturbance (issue 16, item 5): N seeds of ch7_itt_disturbed.toml, closed vs open loop.

    python bench/bench_monte_carlo.py --seeds 100 --jobs 2 --out /tmp/mc100      # runs the sweep
    python bench/bench_monte_carlo.py --from /tmp/mc100                           # summarises a finished one

Running: ``waterborne sweep scenarios/ch7_itt_disturbed.toml --job run --set meta.seed=1:N`` with the
variants' outputs kept. ``--from DIR`` re-reads each ``DIR/variants/NNN/metrics.json`` with the sweep's
current summary (:func:`waterborne.jobs.sweep._summary_run`), so a folder written by an older sweep
(fewer columns) gets the open loop's separation and limit figures too. Prints the distribution table
(:func:`waterborne.report.montecarlo.distribution_summary`), the time per variant, and writes
``DIR/montecarlo.png``.
"""

from __future__ import annotations

import argparse
import csv
import json
import statistics
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _common import ROOT  # noqa: E402

from waterborne.jobs.sweep import _summary_run, sweep_job  # noqa: E402
from waterborne.report.montecarlo import PANELS, distribution_summary, plot_monte_carlo  # noqa: E402

SCENARIO = ROOT / "scenarios" / "ch7_itt_disturbed.toml"


def rows_from_folder(out: Path) -> list[dict]:
    """One row per variant of a sweep of meta.seed: the seed and wall time from sweep.csv, the figures from metrics.json."""
    with open(out / "sweep.csv", newline="", encoding="utf-8") as fh:
        table = list(csv.DictReader(fh))
    rows = []
    for rec in table:
        k = int(rec["variant"])
        row = {"variant": k, "meta.seed": int(rec["meta.seed"]), "error": rec.get("error", ""),
               "wall_s": float(rec["wall_s"]) if rec.get("wall_s") else None}
        m = out / "variants" / f"{k:03d}" / "metrics.json"
        if not row["error"] and m.exists():
            row.update(_summary_run(json.loads(m.read_text(encoding="utf-8"))))
        rows.append(row)
    return rows


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=100)
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--engine", default="local")
    ap.add_argument("--out", default="/tmp/mc")
    ap.add_argument("--from", dest="source", default=None, help="summarise this finished sweep folder instead")
    args = ap.parse_args()
    if args.source is None:
        sweep_job(SCENARIO, [f"meta.seed=1:{args.seeds}"], job="run", jobs=args.jobs, out_dir=args.out,
                  engine=args.engine, log=lambda s: print(s, flush=True))
    out = Path(args.source or args.out)
    rows = rows_from_folder(out)
    ok = [r for r in rows if not r["error"]]
    d = distribution_summary(rows)
    print(f"{len(rows)} seeds, {len(ok)} ran; wall per variant median {statistics.median(r['wall_s'] for r in ok):.1f} s")
    print("| figure | loop | mean | median | p5 | p95 | min | max |")
    print("| --- | --- | --- | --- | --- | --- | --- | --- |")
    for closed, opened, name, unit, scale in PANELS:
        for col, loop in ((closed, "closed"), (opened, "open")):
            s = d[col]
            if s:
                print(f"| {name} ({unit}) | {loop} | " + " | ".join(f"{scale * s[k]:.3g}" for k in
                                                               ("mean", "median", "p5", "p95", "min", "max")) + " |")
    late = {col: sum(1 for r in ok if (r.get(col) or 0) > 0) for col in ("non_performance_rate",
                                                                        "open_loop_non_performance_rate")}
    print(f"seeds with any late TEU: closed {late['non_performance_rate']}, open {late['open_loop_non_performance_rate']}")
    plot_monte_carlo(rows, out / "montecarlo.png", title=f"{SCENARIO.stem}: seeds 1-{len(rows)}",
                     safety_distance_m=_safety(SCENARIO))
    print(f"figure: {out / 'montecarlo.png'}")
    return 0


def _safety(path: Path) -> float | None:
    from waterborne.scenario import load_scenario

    return float(load_scenario(path).fleet.safety_distance_m)


if __name__ == "__main__":
    sys.exit(main())

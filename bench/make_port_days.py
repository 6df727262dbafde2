"""Regenerate the three port-day scenarios (issue 14) and their packaged copies.

    python bench/make_port_days.py [--only small|medium|large] [--out-dir DIR]

A thin wrapper over the port generator's port-day demand model (``waterborne make-port``,
docs/port_generator.md, "The port-day demand model"): the ch. 7 port of
``scenarios/ch7_itt.toml`` at one daily volume, 1500 TEU a day, over three horizons:

    port_day_small   6 vessels,  1 h:  25 requests
    port_day_medium 12 vessels,  6 h: 150 requests
    port_day_large  30 vessels, 24 h: 600 requests

each the same text as the command in its header, e.g.

    waterborne make-port scenarios/ch7_itt.toml --vessels 6 --horizon 3600 --seed 14 --teu-per-day 1500 \\
        --terminals APM=1:1600,ECT=2+6:3600,HPD=3:1600,AMZ=4:1600,EMX=5:1500 \\
        --out scenarios/port_day_small.toml --overwrite

For scale: the Port of Rotterdam has estimated Maasvlakte ITT volumes of 2-5 million TEU a
year, about 5,500-13,700 TEU a day (issue 14); 1500 TEU a day is about a quarter of the low
end, and more than half of what the six berths of the ch. 7 port can serve at all
(~2,300 TEU a day at 100 % berth load, docs/port_generator.md).

Terminal sizes are quay lengths (m): ECT Delta 3600, HPD-II 1600 and Euromax 1500 from
../shared/data/ports/maasvlakte_terminals.csv (berths 2, 3 and 5 of ch7_itt.toml sit on their
quays); berths 1 and 4 are quays the CSV does not list, given its median, 1600 m (our
choice). Berth 6, an unnamed Beerkanaal quay like berth 2, is ECT Delta's second berth (our
choice): with ECT Delta on berth 2 alone, 53 % of the requests would use that one berth, 98 %
of its capacity on the large day. The medium and large days raise w_max (``--max-wait``) to
the horizon plus the longest window: vessels wait long between sparse requests. The medium and
large days cap the fleet MPC's ADMM at j_max = 150 (``--admm-max-iterations``; the thesis's 1000
elsewhere): on the medium day 99.6 % of the coupled solves that converge do so within 150
iterations (median 6), and one crowded subgraph without consensus took about 2 min a step at
j_max = 1000 before its recovery (BENCHMARKS.md, "The medium day end to end").

Writes ``scenarios/port_day_*.toml`` and ``src/waterborne/data/scenarios/port_day_*.toml``
(the copies a test keeps identical), or only into ``--out-dir``. Run it after
``scenarios/ch7_itt.toml`` changes: the port days copy its port part.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from waterborne.io import atomic_write_text
from waterborne.scenario.generate import ControllerOverrides, PortDay, SchedulingOverrides, generate_port_scenario

ROOT = Path(__file__).resolve().parents[1]
PORT, SEED, TEU_PER_DAY = "scenarios/ch7_itt.toml", 14, 1500.0
TERMINALS = "APM=1:1600,ECT=2+6:3600,HPD=3:1600,AMZ=4:1600,EMX=5:1500"
PACKAGED = "src/waterborne/data/scenarios"
#: name -> (vessels, horizon_s, w_max or None for the port file's, ADMM j_max or None for the port file's)
DAYS = {"small": (6, 3600.0, None, None), "medium": (12, 21600.0, 25200.0, 150), "large": (30, 86400.0, 90000.0, 150)}


def port_day_text(size: str) -> str:
    """The text of scenarios/port_day_<size>.toml, generated from the repository's scenarios/ch7_itt.toml."""
    vessels, horizon_s, max_wait, j_max = DAYS[size]
    out = f"scenarios/port_day_{size}.toml"
    return generate_port_scenario(ROOT / PORT, vessels, None, horizon_s, SEED,
                                  PortDay(teu_per_day=TEU_PER_DAY, terminals=TERMINALS),
                                  scheduling=SchedulingOverrides(max_wait_s=max_wait),
                                  controller=ControllerOverrides(admm_max_iterations=j_max), port_label=PORT, out_label=out)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--only", choices=sorted(DAYS), default=None, help="one of the three (default: all)")
    ap.add_argument("--out-dir", default=None, help="write only into this folder (default: both repository copies)")
    args = ap.parse_args()
    for size in [args.only] if args.only else list(DAYS):
        text = port_day_text(size)
        name = f"port_day_{size}.toml"
        targets = [Path(args.out_dir) / name] if args.out_dir else [ROOT / "scenarios" / name, ROOT / PACKAGED / name]
        for t in targets:
            atomic_write_text(t, text)
            print(f"wrote {t}: {DAYS[size][0]} vessels, {text.count('[[requests]]')} requests")


if __name__ == "__main__":
    main()

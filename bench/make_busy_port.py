"""Regenerate scenarios/ch7_busy_port.toml and its packaged copy: the ch. 7 port with 6 vessels and 24 requests.

    python bench/make_busy_port.py [--out FILE]

A thin wrapper over the port generator (``waterborne make-port``, docs/port_generator.md):
the same text as

    waterborne make-port scenarios/ch7_itt.toml --vessels 6 --requests 24 --horizon 3600 --seed 11 \\
        --out scenarios/ch7_busy_port.toml --overwrite

written to both ``scenarios/ch7_busy_port.toml`` and ``src/waterborne/data/scenarios/ch7_busy_port.toml``
(the two copies a test keeps identical), or to ``--out FILE`` alone. Run it after
``scenarios/ch7_itt.toml`` changes: the busy port copies its port part.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from waterborne.io import atomic_write_text
from waterborne.scenario.generate import generate_port_scenario

ROOT = Path(__file__).resolve().parents[1]
#: the busy port's command line, as its header names it
PORT, OUT, VESSELS, REQUESTS, HORIZON_S, SEED = "scenarios/ch7_itt.toml", "scenarios/ch7_busy_port.toml", 6, 24, 3600.0, 11
PACKAGED = "src/waterborne/data/scenarios/ch7_busy_port.toml"


def busy_port_text() -> str:
    """The text of scenarios/ch7_busy_port.toml, generated from the repository's scenarios/ch7_itt.toml."""
    return generate_port_scenario(ROOT / PORT, VESSELS, REQUESTS, HORIZON_S, SEED, port_label=PORT, out_label=OUT)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default=None, help="write only this file (default: both repository copies)")
    args = ap.parse_args()
    text = busy_port_text()
    targets = [Path(args.out)] if args.out else [ROOT / OUT, ROOT / PACKAGED]
    for t in targets:
        atomic_write_text(t, text)
        print(f"wrote {t}: {VESSELS} vessels, {REQUESTS} requests")


if __name__ == "__main__":
    main()

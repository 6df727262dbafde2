"""Shared helpers for the bench scripts: timing statistics and BENCHMARKS.md appending."""

from __future__ import annotations

import datetime as _dt
import platform
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]


def stats_ms(samples_s) -> dict:
    a = np.asarray(samples_s, dtype=float) * 1e3
    return {"median": float(np.median(a)), "p99": float(np.percentile(a, 99)), "max": float(a.max()), "n": int(a.size)}


def append_benchmarks(title: str, command: str, lines: list[str]) -> None:
    """Append a dated section with the exact command and its table to BENCHMARKS.md."""
    path = ROOT / "BENCHMARKS.md"
    if not path.exists():
        path.write_text("# Benchmarks\n\nEvery figure below was appended by a script in `bench/`, "
                        "with the command that produced it. Machine: 2 shared cores, noisy; "
                        "medians over repeats.\n", encoding="utf-8")
    stamp = _dt.datetime.now(_dt.timezone.utc).strftime("%Y-%m-%d %H:%M UTC")
    body = "\n".join(lines)
    with path.open("a", encoding="utf-8") as fh:
        fh.write(f"\n## {title}\n\n{stamp}, Python {sys.version.split()[0]}, {platform.machine()}\n\n"
                 f"```\n{command}\n```\n\n{body}\n")

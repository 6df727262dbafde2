"""waterborne.report: figures of every chapter, and the HTML report of a run."""

from __future__ import annotations

import io
from pathlib import Path


#: how figures name the loops of an ITT run (the baseline is the rule-based dispatcher, docs/online.md)
LOOP_TITLES = {"closed": "closed loop", "open": "open loop", "baseline": "rule-based dispatcher"}


def loop_title(mode: str) -> str:
    """A loop's name in figures: :data:`LOOP_TITLES`, else ``MODE loop``."""
    return LOOP_TITLES.get(mode, f"{mode} loop")


def save_figure(fig, path: str | Path, dpi: int = 110) -> Path:
    """Render ``fig`` to PNG, write it atomically to ``path`` and close the figure."""
    import matplotlib.pyplot as plt

    from waterborne.io import atomic_write_bytes

    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=dpi, bbox_inches="tight")
    plt.close(fig)
    return atomic_write_bytes(path, buf.getvalue())

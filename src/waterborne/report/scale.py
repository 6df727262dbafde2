"""How the ITT figures scale from the thesis's 7 requests to hundreds: one table of the limits, and
the few helpers every figure shares (row heights, vessel colours, legends that list every mark).

A figure draws one row per request (or per vessel) while the rows stay legible and switches to a
summary beyond that: :data:`DETAIL_MAX_REQUESTS` requests, :data:`DETAIL_MAX_VESSELS` vessels
coloured one by one. Heights grow with the rows, :data:`ROW_IN` inches each, up to
:data:`MAX_HEIGHT_IN`.
"""

from __future__ import annotations

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
from matplotlib.colors import to_rgba  # noqa: E402

#: one bar per request up to this many requests; beyond, per-vessel summaries and a delay histogram
DETAIL_MAX_REQUESTS = 60
#: vessels told apart by colour up to this many (tab10, then tab20); beyond, one colour and summaries
DETAIL_MAX_VESSELS = 20
#: fleet tracks: all in one panel up to this many vessels, one small panel per vessel up to
#: :data:`MAP_PANELS_MAX_VESSELS`, a density map of the sailing hulls beyond
MAP_ONE_PANEL_MAX_VESSELS = 4
MAP_PANELS_MAX_VESSELS = 16
#: figure height per row (inches), the height of the rest of the figure, and the cap
ROW_IN = 0.24
BASE_IN = 1.6
MAX_HEIGHT_IN = 16.0


def height_for(rows: int, row_in: float = ROW_IN, base_in: float = BASE_IN, cap_in: float = MAX_HEIGHT_IN) -> float:
    """Figure height (inches) for ``rows`` rows: base + rows x row height, at most ``cap_in``."""
    return float(min(cap_in, base_in + row_in * max(int(rows), 1)))


def label_size(rows: int) -> float:
    """Tick-label font size for ``rows`` rows in a figure of :func:`height_for` (9 pt down to 5 pt)."""
    per_row_pt = 72.0 * height_for(rows) / max(rows, 1) * 0.8
    return float(max(5.0, min(9.0, per_row_pt)))


def vessel_colour(k: int, n_vessels: int):
    """Colour of vessel ``k`` of ``n_vessels``: tab10 up to 10, tab20 up to :data:`DETAIL_MAX_VESSELS`,
    then a continuous map (told apart by position, not colour)."""
    if n_vessels <= 10:
        return plt.get_cmap("tab10")(k % 10)
    if n_vessels <= DETAIL_MAX_VESSELS:
        return plt.get_cmap("tab20")(k % 20)
    return plt.get_cmap("viridis")(k / max(n_vessels - 1, 1))


def lighter(colour, amount: float = 0.55):
    """``colour`` blended towards white by ``amount`` (0: unchanged, 1: white)."""
    r, g, b, a = to_rgba(colour)
    return (r + (1 - r) * amount, g + (1 - g) * amount, b + (1 - b) * amount, a)


def legend_outside(ax, handles=None, labels=None, ncol: int = 1, fontsize: float = 8, title: str | None = None):
    """A legend to the right of ``ax`` (never over the data); ``handles``/``labels`` default to the axes'."""
    if handles is None:
        handles, labels = ax.get_legend_handles_labels()
    if not handles:
        return None
    return ax.legend(handles, labels, loc="upper left", bbox_to_anchor=(1.01, 1.0), borderaxespad=0.0,
                     fontsize=fontsize, ncol=ncol, title=title, title_fontsize=fontsize, frameon=False)


def legend_columns(n_entries: int, rows_per_column: int = 18) -> int:
    """Legend columns for ``n_entries`` entries (at most ``rows_per_column`` per column)."""
    return max(1, -(-int(n_entries) // rows_per_column))

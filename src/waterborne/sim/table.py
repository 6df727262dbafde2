"""The results table in chunks of numpy arrays: compact in memory, written out as the run goes.

A long run logs one row per vessel per control step: a 24 h port day with 30 vessels at
Ts = 4.2 s is about 620,000 rows of some 30 columns. As Python lists of floats that is
about 32 bytes a cell (the pointer and the float object); here a float cell is 8 bytes
(float64) and a text cell 4 (an int32 code into the column's categories), so the table
takes about a quarter of the memory and grows by whole chunks, never by copying.

:class:`ResultsTable` is a read-only mapping column name -> numpy array (floats as
float64, the text columns :data:`TEXT_COLUMNS` as object arrays of ``str``), so readers
index it as they did the dict of lists (``columns["x_m"]``, ``"sailing" in columns``,
``columns.get(...)``, ``len(columns["t_s"])``). Rows are added with :meth:`append`; a
column first seen in a later row holds NaN in the rows before it. Each full chunk
(:data:`CHUNK_ROWS` rows) is handed to the table's ``sink`` (the Parquet writer of
:mod:`waterborne.sim.results`), so the file on disk follows the run chunk by chunk.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Callable, Iterator

import numpy as np

#: the results table's text columns (the others are floats)
TEXT_COLUMNS = ("vessel", "kind")
#: rows per chunk (a Parquet row group when the table is streamed)
CHUNK_ROWS = 8192


class Chunk:
    """One chunk of rows: float columns as float64 arrays, text columns as int32 codes.

    ``names`` are the columns known when the chunk was closed (in table order); a column
    missing from ``data`` is all NaN in this chunk (it appeared in a later chunk).
    """

    __slots__ = ("data", "n", "names")

    def __init__(self, data: dict[str, np.ndarray], n: int, names: list[str]):
        self.data, self.n, self.names = data, n, names


class ResultsTable(Mapping):
    """The tidy results table of a run, built row by row in chunks (module docstring)."""

    def __init__(self, names=(), text_columns=TEXT_COLUMNS, chunk_rows: int | None = None,
                 sink: Callable[["ResultsTable", Chunk], None] | None = None):
        self.text = frozenset(text_columns)
        self.chunk_rows = int(CHUNK_ROWS if chunk_rows is None else chunk_rows)
        self.sink = sink
        self._names: list[str] = []
        self._chunks: list[Chunk] = []
        self._categories: dict[str, list[str]] = {c: [] for c in self.text}
        self._codes: dict[str, dict[str, int]] = {c: {} for c in self.text}
        self._buf: dict[str, np.ndarray] = {}
        self._n = 0  # rows in the open chunk
        self._cap = self.chunk_rows  # rows the open buffers hold
        self._step0 = 0  # first row of the open step in the open chunk
        self._step_rows = 0  # rows of the last whole step
        self._cache: dict[str, np.ndarray] = {}
        for name in names:
            self.add_column(name)

    # ---------------------------------------------------------------- building
    def add_column(self, name: str) -> None:
        """A new column (NaN, or no text, in every row so far)."""
        if name in self._buf:
            return
        self._names.append(name)
        self._buf[name] = self._empty(name, self._cap)
        self._cache.clear()

    def _empty(self, name: str, n: int) -> np.ndarray:
        if name in self.text:
            return np.full(n, -1, dtype=np.int32)
        return np.full(n, np.nan)

    def append(self, row: dict) -> None:
        """One row: column -> value (float, or str for a text column); columns left out are NaN."""
        if self._n == self._cap:
            self._grow()
        i, buf = self._n, self._buf
        for key, value in row.items():
            col = buf.get(key)
            if col is None:
                self.add_column(key)
                col = buf[key]
            if key in self.text:
                codes = self._codes[key]
                code = codes.get(value)
                if code is None:
                    code = codes[value] = len(self._categories[key])
                    self._categories[key].append(value)
                col[i] = code
            else:
                col[i] = value
        self._n += 1
        self._cache.clear()

    def _grow(self) -> None:
        """Room for one more step in the open chunk (a step that does not fit the chunk's rows)."""
        extra = max(self._step_rows, 64)
        for k, v in self._buf.items():
            self._buf[k] = np.concatenate([v, self._empty(k, extra)])
        self._cap += extra

    def end_step(self) -> None:
        """The rows of one step are in; a chunk closes only here, so chunks hold whole steps."""
        self._step_rows = self._n - self._step0
        if self._n + self._step_rows > self.chunk_rows:
            self.flush()
        self._step0 = self._n

    def drop_open_step(self) -> None:
        """Forget the rows since the last :meth:`end_step` (a step cut short by an exception)."""
        for v in self._buf.values():
            v[self._step0:self._n] = -1 if v.dtype == np.int32 else np.nan
        self._n = self._step0
        self._cache.clear()

    def flush(self) -> None:
        """Close the open chunk (if it has rows) and hand it to the sink."""
        if self._n == 0:
            return
        n = self._n
        data = {k: v[:n].copy() for k, v in self._buf.items()}
        chunk = Chunk(data, n, list(self._names))
        self._chunks.append(chunk)
        self._cap = self.chunk_rows
        self._buf = {k: self._empty(k, self._cap) for k in self._names}
        self._n = self._step0 = 0
        self._cache.clear()
        if self.sink is not None:
            self.sink(self, chunk)

    def finish(self) -> None:
        """The run is over: close the open chunk, give back the open buffers' room and join the
        chunks into one, column by column (so reading a column later copies nothing and the
        table is never held twice). The joined columns are read-only: a reader that wants to
        change one works on a copy."""
        self.flush()
        self._cap = 0
        self._buf = {k: self._empty(k, 0) for k in self._names}
        if len(self._chunks) <= 1:
            for c in self._chunks:
                for a in c.data.values():
                    a.flags.writeable = False
            return
        n = self.n_rows
        data = {}
        for name in self._names:
            parts = [c.data.pop(name, None) for c in self._chunks]
            col = np.concatenate([p if p is not None else self._empty(name, c.n) for p, c in zip(parts, self._chunks)])
            col.flags.writeable = False
            data[name] = col
            del parts
        self._chunks = [Chunk(data, n, list(self._names))]
        self._cache.clear()

    # ---------------------------------------------------------------- reading
    @property
    def n_rows(self) -> int:
        return sum(c.n for c in self._chunks) + self._n

    @property
    def chunks(self) -> list[Chunk]:
        """The closed chunks (the open one is not among them until :meth:`flush`)."""
        return list(self._chunks)

    def categories(self, name: str) -> list[str]:
        """The values of text column ``name``, in first-seen order (code i is ``categories[i]``)."""
        return list(self._categories[name])

    def chunk_column(self, chunk: Chunk, name: str) -> np.ndarray:
        """Column ``name`` of one chunk, raw (text as codes; NaN or -1 where the chunk lacks it)."""
        col = chunk.data.get(name)
        return col if col is not None else self._empty(name, chunk.n)

    def decode(self, name: str, codes: np.ndarray) -> np.ndarray:
        """Text codes of column ``name`` as an object array of str (None for a row without one)."""
        cats = np.asarray(self._categories[name] + [None], dtype=object)
        return cats[codes]  # code -1 picks the trailing None

    def __getitem__(self, name: str) -> np.ndarray:
        col = self._cache.get(name)
        if col is not None:
            return col
        if name not in self._buf:
            raise KeyError(name)
        if len(self._chunks) == 1 and self._n == 0 and name not in self.text and name in self._chunks[0].data:
            return self._chunks[0].data[name]  # a finished table: the column itself
        parts = [self.chunk_column(c, name) for c in self._chunks] + [self._buf[name][: self._n]]
        raw = np.concatenate(parts) if len(parts) > 1 else parts[0].copy()
        col = self.decode(name, raw) if name in self.text else raw
        col.flags.writeable = False
        self._cache[name] = col
        return col

    def codes(self, name: str) -> np.ndarray:
        """Text column ``name`` as int32 codes into :meth:`categories` (cheap comparisons)."""
        parts = [self.chunk_column(c, name) for c in self._chunks] + [self._buf[name][: self._n]]
        return np.concatenate(parts)

    def __iter__(self) -> Iterator[str]:
        return iter(list(self._names))

    def __len__(self) -> int:
        return len(self._names)

    def __contains__(self, name: object) -> bool:
        return name in self._buf

    def nbytes(self) -> int:
        """Bytes held by the table's arrays (closed chunks and the open buffer)."""
        return sum(a.nbytes for c in self._chunks for a in c.data.values()) + sum(a.nbytes for a in self._buf.values())


class Rows3:
    """A growing (n, 3) float array (a vessel's commanded τ per step), doubling its capacity."""

    __slots__ = ("_a", "_n")

    def __init__(self, capacity: int = 256):
        self._a = np.empty((capacity, 3))
        self._n = 0

    def append(self, row) -> None:
        if self._n == len(self._a):
            grown = np.empty((2 * len(self._a), 3))
            grown[: self._n] = self._a
            self._a = grown
        self._a[self._n] = row
        self._n += 1

    def __len__(self) -> int:
        return self._n

    def __getitem__(self, k):
        return self._a[: self._n][k]

    def __array__(self, dtype=None, copy=None):
        a = self._a[: self._n]
        return a.astype(dtype) if dtype is not None else a

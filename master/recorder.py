"""The recorder: every output of every slot and every external input, per communication point.

Row k holds the values at ``t_k = start + k * step``: external inputs at t_k and each slot's
outputs after the step that ended at t_k (row 0: after initialization), as an FMI observer
sees them. The result is a numpy structured array with named columns ``time``,
``input.<name>`` and ``<slot>.<output>``.

With a ``stream`` file the rows also go to a CSV file as the run goes, flushed every
``flush_every`` rows, so a run that dies keeps everything up to that point.
"""

from __future__ import annotations

import csv
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO

import numpy as np


@dataclass
class Result:
    """A recorded run: the data, the unit of each column, and free-form metadata."""

    data: np.ndarray
    units: Mapping[str, str]
    metadata: dict[str, object] = field(default_factory=dict)

    @property
    def columns(self) -> tuple[str, ...]:
        return tuple(self.data.dtype.names or ())

    def __getitem__(self, column: str) -> np.ndarray:
        return self.data[column]

    def to_csv(self, path: Path) -> Path:
        """Write the result as CSV; the header row is ``name [unit]``."""
        path.parent.mkdir(parents=True, exist_ok=True)
        with path.open("w", newline="") as f:
            _write_header(f, self.columns, self.units)
            np.savetxt(f, _as_matrix(self.data), delimiter=",", fmt="%.10g")
        return path


def _write_header(f: IO[str], columns: Sequence[str], units: Mapping[str, str]) -> None:
    csv.writer(f).writerow([f"{c} [{units[c]}]" if units.get(c) else c for c in columns])


def _as_matrix(data: np.ndarray) -> np.ndarray:
    return np.column_stack([data[c] for c in data.dtype.names or ()]) if len(data) else np.zeros((0, 0))


class Recorder:
    """Preallocated storage for ``n_rows`` rows of the given columns.

    The rows live in one structured array (one float64 field per column), which
    :attr:`matrix` views as an ``(n_rows, n_columns)`` float matrix for the writers;
    :meth:`result` hands out a view of the recorded rows, not a copy.
    """

    def __init__(self, columns: Sequence[str], units: Mapping[str, str], n_rows: int,
                 stream: Path | None = None, flush_every: int = 100) -> None:
        self.columns = tuple(columns)
        self.units = dict(units)
        self._data = np.empty(n_rows, dtype=np.dtype([(c, np.float64) for c in self.columns]))
        self.matrix = self._data.view(np.float64).reshape(n_rows, len(self.columns))
        self.matrix.fill(np.nan)
        self.rows = 0
        self._stream: IO[str] | None = None
        self._flushed = 0
        self._flush_every = flush_every
        if stream is not None:
            stream.parent.mkdir(parents=True, exist_ok=True)
            self._stream = stream.open("w", newline="")
            _write_header(self._stream, self.columns, self.units)
            self._stream.flush()

    def record(self, row: np.ndarray) -> None:
        """Append one row (values in ``columns`` order)."""
        self.matrix[self.rows] = row
        self.commit(1)

    def column_block(self, start: int, stop: int) -> np.ndarray:
        """A writable view of columns ``start .. stop - 1`` of every row, recorded or not: a
        writer fills a row in place, and the row counts as recorded once :meth:`commit` says so."""
        return self.matrix[:, start:stop]

    def reserve(self, n: int) -> np.ndarray:
        """A writable, C-contiguous view of the next ``n`` rows, for a writer outside Python
        (the C step loop). The rows count as recorded once :meth:`commit` says so."""
        if not 0 <= n <= len(self.matrix) - self.rows:
            raise ValueError(f"cannot reserve {n} rows: {len(self.matrix) - self.rows} of {len(self.matrix)} are left")
        return self.matrix[self.rows:self.rows + n]

    def commit(self, n: int) -> None:
        """Count the next ``n`` rows, written into the view of :meth:`reserve`, as recorded."""
        if not 0 <= n <= len(self.matrix) - self.rows:
            raise ValueError(f"cannot commit {n} rows: {len(self.matrix) - self.rows} of {len(self.matrix)} are left")
        self.rows += n
        if self._stream is not None and self.rows - self._flushed >= self._flush_every:
            self.flush()

    @property
    def flush_every(self) -> int | None:
        """Rows between two writes of the stream file; None without one."""
        return self._flush_every if self._stream is not None else None

    def flush(self) -> None:
        if self._stream is None:
            return
        np.savetxt(self._stream, self.matrix[self._flushed:self.rows], delimiter=",", fmt="%.10g")
        self._stream.flush()
        self._flushed = self.rows

    def close(self) -> None:
        self.flush()
        if self._stream is not None:
            self._stream.close()
            self._stream = None

    def result(self, metadata: dict[str, object] | None = None) -> Result:
        """The rows recorded so far as a :class:`Result` (a view of the recorder's rows)."""
        return Result(self._data[: self.rows], self.units, dict(metadata or {}))

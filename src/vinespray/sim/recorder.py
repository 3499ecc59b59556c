"""A growing table of float columns, filled one row per control step.

Rows are gathered in a small list and copied into the table in blocks (one numpy conversion per
block is far cheaper than one per row), so appending costs little more than a list append.
"""

from __future__ import annotations

import numpy as np

from vinespray.controller.types import FloatArray
from vinespray.errors import VinesprayError


class RecordError(VinesprayError, ValueError):
    """A row that does not fit the recorder's layout."""


#: rows gathered before they are copied into the table
_BLOCK = 256


class Recorder:
    """Columns named by ``layout`` (name -> width); ``append`` takes one flat row of values."""

    def __init__(self, layout: dict[str, int], *, capacity: int = 4096) -> None:
        self.layout = dict(layout)
        self._slices: dict[str, slice] = {}
        start = 0
        for name, width in self.layout.items():
            self._slices[name] = slice(start, start + width)
            start += width
        self.width = start
        self._data = np.empty((max(capacity, 16), self.width))
        self._stored = 0  # rows in _data
        self._pending: list[list[float]] = []

    @property
    def n(self) -> int:
        """Rows recorded."""
        return self._stored + len(self._pending)

    def append(self, values: list[float]) -> None:
        """Add one row; ``values`` has ``self.width`` numbers in layout order (it is kept until
        the next block is stored: do not modify it)."""
        if len(values) != self.width:
            raise RecordError(f"recorder: a row of {len(values)} values, expected {self.width}")
        pending = self._pending
        pending.append(values)
        if len(pending) >= _BLOCK:
            self._store()

    def _store(self) -> None:
        pending = self._pending
        if not pending:
            return
        bad: list[tuple[int, Exception]] = []
        try:
            block = np.array(pending, dtype=float)
        except (TypeError, ValueError):  # a value that is not a number: keep every other row
            good = []
            for i, values in enumerate(pending):
                try:
                    good.append(np.array(values, dtype=float))
                except (TypeError, ValueError) as exc:
                    bad.append((self._stored + i, exc))
            block = np.array(good).reshape(len(good), self.width)
        n, k = self._stored, block.shape[0]
        if n + k > self._data.shape[0]:
            grown = np.empty((max(2 * self._data.shape[0], n + k), self.width))
            grown[:n] = self._data[:n]
            self._data = grown
        self._data[n : n + k] = block
        self._stored = n + k
        pending.clear()
        if bad:
            row, error = bad[0]
            raise RecordError(f"recorder: row {row} dropped, a value is not a number ({error})")

    def column(self, name: str) -> FloatArray:
        """The recorded values of ``name``: (n,) for width 1, else (n, width) (a view)."""
        self._store()
        s = self._slices[name]
        block = self._data[: self._stored, s]
        return block[:, 0] if self.layout[name] == 1 else block

    def columns(self) -> dict[str, FloatArray]:
        """Every column, as copies."""
        return {name: self.column(name).copy() for name in self.layout}

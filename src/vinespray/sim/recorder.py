"""A growing table of float columns, filled one row per control step (no per-step allocation
beyond one small list)."""

from __future__ import annotations

import numpy as np

from vinespray.controller.types import FloatArray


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
        self.n = 0

    def append(self, values: list[float]) -> None:
        """Add one row; ``values`` has ``self.width`` numbers in layout order."""
        if self.n == self._data.shape[0]:
            grown = np.empty((2 * self.n, self.width))
            grown[: self.n] = self._data
            self._data = grown
        self._data[self.n] = values
        self.n += 1

    def column(self, name: str) -> FloatArray:
        """The recorded values of ``name``: (n,) for width 1, else (n, width) (a view)."""
        s = self._slices[name]
        block = self._data[: self.n, s]
        return block[:, 0] if self.layout[name] == 1 else block

    def columns(self) -> dict[str, FloatArray]:
        """Every column, as copies."""
        return {name: self.column(name).copy() for name in self.layout}

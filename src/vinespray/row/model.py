"""The row description: foliage boundaries along a vineyard row, with gaps between segments.

Frames: ``x`` [m] is the distance along the row in the world (ground) frame, heights ``z`` [m] are
above the ground. A :class:`Segment` is a stretch of vines whose lower and upper foliage
boundaries are piecewise linear in ``x``; between segments there are no vines (gaps).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike, NDArray

from vinespray.errors import RowError

FloatArray = NDArray[np.float64]


def _where(source: str | None) -> str:
    return f"{source}: " if source else ""


@dataclass(frozen=True, eq=False)
class Segment:
    """A stretch of vines. Arrays have shape ``(n,)``, ``n >= 2``, ``x`` strictly increasing."""

    x: FloatArray  # [m] along the row
    lower: FloatArray  # [m] lower foliage boundary above the ground
    upper: FloatArray  # [m] upper foliage boundary above the ground

    @property
    def start(self) -> float:
        """[m] first point along the row."""
        return float(self.x[0])

    @property
    def end(self) -> float:
        """[m] last point along the row."""
        return float(self.x[-1])

    @property
    def length(self) -> float:
        """[m]"""
        return self.end - self.start

    def lower_at(self, x: ArrayLike) -> FloatArray:
        """[m] lower boundary at ``x`` (clamped to the segment's ends)."""
        return np.interp(np.asarray(x, dtype=float), self.x, self.lower)

    def upper_at(self, x: ArrayLike) -> FloatArray:
        """[m] upper boundary at ``x`` (clamped to the segment's ends)."""
        return np.interp(np.asarray(x, dtype=float), self.x, self.upper)

    @property
    def area(self) -> float:
        """[m^2] foliage area (boundaries linear between points)."""
        return float(np.trapezoid(self.upper - self.lower, self.x))

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, Segment):
            return NotImplemented
        return all(
            np.array_equal(a, b)
            for a, b in zip(
                (self.x, self.lower, self.upper), (other.x, other.lower, other.upper), strict=True
            )
        )

    __hash__ = None  # type: ignore[assignment]


def make_segment(
    x: ArrayLike, lower: ArrayLike, upper: ArrayLike, *, index: int = 0, source: str | None = None
) -> Segment:
    """Validate and build a :class:`Segment`; errors name the segment, the field and the index."""
    where = f"{_where(source)}segments[{index}]"
    arrays: dict[str, FloatArray] = {}
    for name, values in (("x", x), ("lower", lower), ("upper", upper)):
        try:
            arr = np.array(values, dtype=float)
        except (TypeError, ValueError):
            raise RowError(f"{where}.{name} = {values!r}: expected a list of numbers") from None
        if arr.ndim != 1:
            raise RowError(f"{where}.{name}: expected a flat list of numbers")
        for j, v in enumerate(arr):
            if not math.isfinite(v):
                raise RowError(f"{where}.{name}[{j}] = {v}: must be a finite number")
        arrays[name] = arr
    n = arrays["x"].size
    if n < 2:
        raise RowError(f"{where}.x: has {n} point(s), at least 2 are needed")
    for name in ("lower", "upper"):
        if arrays[name].size != n:
            raise RowError(f"{where}.{name}: has {arrays[name].size} values, x has {n}")
    xs, lo, up = arrays["x"], arrays["lower"], arrays["upper"]
    for j in range(n):
        if xs[j] < 0.0:
            raise RowError(f"{where}.x[{j}] = {xs[j]}: must be >= 0")
        if j and xs[j] <= xs[j - 1]:
            raise RowError(
                f"{where}.x[{j}] = {xs[j]}: must be greater than x[{j - 1}] = {xs[j - 1]}"
            )
        if lo[j] < 0.0:
            raise RowError(f"{where}.lower[{j}] = {lo[j]}: must be >= 0 (height above ground)")
        if up[j] <= lo[j]:
            raise RowError(f"{where}.upper[{j}] = {up[j]}: must be greater than lower = {lo[j]}")
    for arr in (xs, lo, up):
        arr.setflags(write=False)
    return Segment(x=xs, lower=lo, upper=up)


@dataclass(frozen=True)
class Row:
    """A vineyard row: segments of vines in order along ``x``, not overlapping."""

    segments: tuple[Segment, ...]
    name: str = ""
    source: str | None = field(default=None, compare=False)

    def __post_init__(self) -> None:
        where = _where(self.source)
        if not self.segments:
            raise RowError(f"{where}segments: at least one segment is needed")
        for i in range(1, len(self.segments)):
            prev, cur = self.segments[i - 1], self.segments[i]
            if cur.start <= prev.end:
                raise RowError(
                    f"{where}segments[{i}].x[0] = {cur.start}: overlaps segment {i - 1}, "
                    f"which ends at x = {prev.end}"
                )

    @property
    def start(self) -> float:
        """[m] where the first segment begins."""
        return self.segments[0].start

    @property
    def end(self) -> float:
        """[m] where the last segment ends."""
        return self.segments[-1].end

    @property
    def length(self) -> float:
        """[m] from the start of the first segment to the end of the last."""
        return self.end - self.start

    @property
    def foliage_area(self) -> float:
        """[m^2] total foliage area of all segments."""
        return sum(s.area for s in self.segments)

    @property
    def z_min(self) -> float:
        """[m] lowest lower boundary."""
        return min(float(s.lower.min()) for s in self.segments)

    @property
    def z_max(self) -> float:
        """[m] highest upper boundary."""
        return max(float(s.upper.max()) for s in self.segments)

    def gaps(self) -> list[tuple[float, float]]:
        """[m] the ``(start, end)`` of each gap between consecutive segments."""
        return [(a.end, b.start) for a, b in zip(self.segments, self.segments[1:])]

    def segment_index(self, x: ArrayLike) -> NDArray[np.intp]:
        """Index of the segment containing each ``x`` (ends included), ``-1`` where there are no
        vines. Shape of ``x``."""
        xs = np.asarray(x, dtype=float)
        starts = np.array([s.start for s in self.segments])
        ends = np.array([s.end for s in self.segments])
        idx = np.searchsorted(starts, xs, side="right") - 1
        safe = np.clip(idx, 0, len(self.segments) - 1)
        inside = (idx >= 0) & (xs <= ends[safe])
        return np.where(inside, safe, -1)

    def band(self, x: ArrayLike) -> tuple[FloatArray, FloatArray]:
        """``(lower, upper)`` [m] foliage boundaries at each ``x``; NaN where there are no vines."""
        xs = np.asarray(x, dtype=float)
        idx = self.segment_index(xs)
        lower = np.full(xs.shape, np.nan)
        upper = np.full(xs.shape, np.nan)
        for i, seg in enumerate(self.segments):
            m = idx == i
            if np.any(m):
                lower[m] = seg.lower_at(xs[m])
                upper[m] = seg.upper_at(xs[m])
        return lower, upper

    def contains(self, x: ArrayLike, z: ArrayLike) -> NDArray[np.bool_]:
        """True where the point ``(x, z)`` [m] lies inside the foliage band (boundaries
        included)."""
        lower, upper = self.band(x)
        zs = np.asarray(z, dtype=float)
        with np.errstate(invalid="ignore"):
            return (zs >= lower) & (zs <= upper)

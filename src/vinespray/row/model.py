"""The row description: foliage boundaries along a vineyard row, with gaps between segments.

Frames: ``x`` [m] is the distance along the row in the world (ground) frame, heights ``z`` [m] are
above the ground. A :class:`Segment` is a stretch of vines whose lower and upper foliage
boundaries are piecewise linear in ``x``; between segments there are no vines (gaps).
"""

from __future__ import annotations

import bisect
import math
from dataclasses import dataclass, field
from functools import cached_property
from itertools import pairwise
from pathlib import Path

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
        thickness = self.upper - self.lower
        return float(np.sum(0.5 * (thickness[1:] + thickness[:-1]) * np.diff(self.x)))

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


X_MAX = 10_000.0  # [m] the farthest point along the row a row file may name (longer: another unit)


def point_problem(
    x: FloatArray, lower: FloatArray, upper: FloatArray
) -> tuple[str, int, str] | None:
    """The first point of a segment that breaks a rule, as ``(field, index, what)``, else None.

    ``x``, ``lower`` and ``upper`` have the same shape ``(n,)``. ``what`` starts with the offending
    value, e.g. ``("upper", 2, "0.4: must be greater than lower = 0.5")``. Shared by
    :func:`make_segment` and the row file readers, which add the place (segment, file line).
    """
    for j in range(x.size):
        for name, arr in (("x", x), ("lower", lower), ("upper", upper)):
            if not math.isfinite(arr[j]):
                return name, j, f"{float(arr[j])}: must be a finite number"
        xj, lo, up = float(x[j]), float(lower[j]), float(upper[j])
        if xj < 0.0:
            return "x", j, f"{xj}: must be >= 0"
        if xj > X_MAX:
            return "x", j, f"{xj}: must be <= {X_MAX:g} m (a row is in metres along it)"
        if j and xj <= x[j - 1]:
            return "x", j, f"{xj}: must be greater than x[{j - 1}] = {float(x[j - 1])}"
        if lo < 0.0:
            return "lower", j, f"{lo}: must be >= 0 (height above ground)"
        if up <= lo:
            return "upper", j, f"{up}: must be greater than lower = {lo}"
    return None


def make_segment(
    x: ArrayLike, lower: ArrayLike, upper: ArrayLike, *, index: int = 0, source: str | None = None
) -> Segment:
    """Validate and build a :class:`Segment`; errors name the segment, the field and the index.

    The arrays are copied and made read-only.
    """
    where = f"{_where(source)}segments[{index}]"
    arrays: dict[str, FloatArray] = {}
    for name, values in (("x", x), ("lower", lower), ("upper", upper)):
        try:
            arr = np.array(values, dtype=float)
        except (TypeError, ValueError, OverflowError):
            raise RowError(f"{where}.{name}: expected a list of numbers") from None
        if arr.ndim != 1:
            raise RowError(f"{where}.{name}: expected a flat list of numbers")
        arrays[name] = arr
    n = arrays["x"].size
    if n < 2:
        raise RowError(f"{where}.x: has {n} point(s), at least 2 are needed")
    for name in ("lower", "upper"):
        if arrays[name].size != n:
            raise RowError(f"{where}.{name}: has {arrays[name].size} values, x has {n}")
    xs, lo, up = arrays["x"], arrays["lower"], arrays["upper"]
    problem = point_problem(xs, lo, up)
    if problem is not None:
        name, j, what = problem
        raise RowError(f"{where}.{name}[{j}] = {what}")
    for arr in (xs, lo, up):
        arr.setflags(write=False)
    return Segment(x=xs, lower=lo, upper=up)


def overlap_problem(segments: tuple[Segment, ...], i: int) -> str:
    """What is wrong with segment ``i`` found by :func:`first_overlap`, starting with its x[0]."""
    start, end = segments[i].start, segments[i - 1].end
    if start == end:
        return f"{start}: touches segment {i - 1}, which ends there: merge them or leave a gap"
    return f"{start}: overlaps segment {i - 1}, which ends at x = {end}"


def first_overlap(segments: tuple[Segment, ...]) -> int | None:
    """Index ``i`` of the first segment that starts at or before the end of segment ``i - 1``."""
    for i in range(1, len(segments)):
        if segments[i].start <= segments[i - 1].end:
            return i
    return None


CANOPY_Y_MAX = 10.0  # [m] the farthest canopy a row file may name


def canopy_y_problem(value: object) -> str | None:
    """What is wrong with a row's ``canopy_y`` (starting with the value), else None (also for
    None: not given)."""
    if value is None:
        return None
    if isinstance(value, bool) or not isinstance(value, int | float | np.integer | np.floating):
        return f"{value!r}: expected a number [m]"
    y = float(value)
    if not math.isfinite(y) or not 0.0 < y <= CANOPY_Y_MAX:
        return f"{y}: must be a distance in (0, {CANOPY_Y_MAX}] m from the path"
    return None


@dataclass(frozen=True)
class Row:
    """A vineyard row: segments of vines in order along ``x``, not overlapping.

    ``canopy_y`` [m], optional: the canopy's distance from the vehicle's path (the path is
    y = 0, +y toward the canopy), e.g. as measured by :mod:`vinespray.perception`; ``None`` when
    the row does not say (the run configuration's ``robot.canopy_y`` applies).
    """

    segments: tuple[Segment, ...]
    name: str = ""
    source: str | None = field(default=None, compare=False)
    canopy_y: float | None = None

    def __post_init__(self) -> None:
        where = _where(self.source)
        object.__setattr__(self, "segments", tuple(self.segments))
        problem = canopy_y_problem(self.canopy_y)
        if problem is not None:
            raise RowError(f"{where}canopy_y = {problem}")
        if self.canopy_y is not None:
            object.__setattr__(self, "canopy_y", float(self.canopy_y))
        if not self.segments:
            raise RowError(f"{where}segments: at least one segment is needed")
        i = first_overlap(self.segments)
        if i is not None:
            raise RowError(f"{where}segments[{i}].x[0] = {overlap_problem(self.segments, i)}")

    @property
    def display_name(self) -> str:
        """The row's name, else its file's name without the suffix, else ``"row"``."""
        if self.name:
            return self.name
        return Path(self.source).stem if self.source else "row"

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
        return [(a.end, b.start) for a, b in pairwise(self.segments)]

    @cached_property
    def _starts(self) -> FloatArray:
        return np.array([s.start for s in self.segments])

    @cached_property
    def _ends(self) -> FloatArray:
        return np.array([s.end for s in self.segments])

    @cached_property
    def _points(self) -> tuple[FloatArray, FloatArray, FloatArray]:
        """All segments' ``(x, lower, upper)`` concatenated; ``x`` is strictly increasing because
        segments do not overlap, so one ``np.interp`` serves every segment."""
        segs = self.segments
        return (
            np.concatenate([s.x for s in segs]),
            np.concatenate([s.lower for s in segs]),
            np.concatenate([s.upper for s in segs]),
        )

    def segment_index(self, x: ArrayLike) -> NDArray[np.intp]:
        """Index of the segment containing each ``x`` (ends included), ``-1`` where there are no
        vines. Shape of ``x``."""
        xs = np.asarray(x, dtype=float)
        idx = np.searchsorted(self._starts, xs, side="right") - 1
        safe = np.clip(idx, 0, len(self.segments) - 1)
        inside = (idx >= 0) & (xs <= self._ends[safe])
        return np.where(inside, safe, -1)

    def band(self, x: ArrayLike) -> tuple[FloatArray, FloatArray]:
        """``(lower, upper)`` [m] foliage boundaries at each ``x``; NaN where there are no vines.
        Both have the shape of ``x``."""
        xs = np.asarray(x, dtype=float)
        gap = self.segment_index(xs) < 0
        x_all, lower_all, upper_all = self._points
        lower = np.where(gap, np.nan, np.interp(xs, x_all, lower_all))
        upper = np.where(gap, np.nan, np.interp(xs, x_all, upper_all))
        return lower, upper

    def contains_point(self, x: float, z: float) -> bool:
        """True if the one point ``(x, z)`` [m] lies inside the foliage band (boundaries
        included): :meth:`contains` for a scalar, as the controller asks every step."""
        i = bisect.bisect_right(self._start_list, x) - 1
        if i < 0 or x > self.segments[i].end:
            return False
        seg = self.segments[i]
        return float(np.interp(x, seg.x, seg.lower)) <= z <= float(np.interp(x, seg.x, seg.upper))

    @cached_property
    def _start_list(self) -> list[float]:
        return [s.start for s in self.segments]

    def contains(self, x: ArrayLike, z: ArrayLike) -> NDArray[np.bool_]:
        """True where the point ``(x, z)`` [m] lies inside the foliage band (boundaries
        included). ``x`` and ``z`` broadcast together."""
        lower, upper = self.band(x)
        zs = np.asarray(z, dtype=float)
        with np.errstate(invalid="ignore"):
            return (zs >= lower) & (zs <= upper)

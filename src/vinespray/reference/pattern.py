"""Vertices of the lawnmower pattern for the spray frame in the row plane (paper section 2.1).

Coordinates are ``(p_Sx, p_Sz)`` [m]: ``x`` along the row, ``z`` height above the ground.

Within each segment of vines:

- Vertical strokes sit at ``n`` evenly spaced positions, the first at the segment's start and the
  last at its end, with ``n`` the smallest number (at least 2) that keeps neighbouring strokes at
  most ``spray_width`` apart (up to rounding, see :func:`stroke_positions`).
- A stroke runs between the *offset band*: ``lower(x) + height_offset`` and
  ``upper(x) - height_offset``. Where the band is thinner than ``2 * height_offset`` both offset
  boundaries become the middle of the band, so a stroke there shrinks to a single point and the
  pattern becomes a pass along mid-band; this is never an error.
- Strokes alternate up and down; after a stroke the path follows the offset boundary it ended on
  to the next stroke, with a vertex at every breakpoint of that boundary in between, so the join
  stays inside the band.

The alternation runs on across the whole row (the first stroke of the row goes up; a segment's
first stroke goes the other way than the previous segment's last). Between segments the path
crosses the gap in a straight line, pump off. An optional start point is joined to the first
vertex by a straight lead-in, pump off. Vertices closer than :data:`MERGE_DISTANCE` are merged,
so no edge has (near) zero length.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from vinespray.reference.config import ReferenceConfig
from vinespray.row.model import Row, Segment

FloatArray = NDArray[np.float64]

MERGE_DISTANCE = 1e-9  # [m] consecutive vertices closer than this are merged
STROKE_ROUNDING = 1e-9  # a length within this many spray widths of a whole number is one
GAP = -1  # segment_of_edge for gap crossings and the lead-in


@dataclass(frozen=True, eq=False)
class OffsetBand:
    """The offset foliage band of one segment, piecewise linear between the breakpoints ``x``.

    All arrays have shape ``(B,)``. ``lower <= upper`` everywhere; they are equal (mid-band)
    where the foliage is thinner than twice the offset. ``x`` holds the segment's own points
    plus the places where the foliage thickness crosses ``2 * height_offset``.
    """

    x: FloatArray  # [m] breakpoints along the row, strictly increasing
    lower: FloatArray  # [m] lower(x) + height_offset, or mid-band where thin
    upper: FloatArray  # [m] upper(x) - height_offset, or mid-band where thin

    def lower_at(self, x: FloatArray) -> FloatArray:
        """[m] offset lower boundary at ``x``, same shape."""
        return np.interp(x, self.x, self.lower)

    def upper_at(self, x: FloatArray) -> FloatArray:
        """[m] offset upper boundary at ``x``, same shape."""
        return np.interp(x, self.x, self.upper)


def offset_band(segment: Segment, height_offset: float) -> OffsetBand:
    """The band ``height_offset`` [m] inside the segment's foliage boundaries (see module doc)."""
    x, lower, upper = segment.x, segment.lower, segment.upper
    excess = upper - lower - 2.0 * height_offset  # > 0 where a stroke has room
    crosses = excess[:-1] * excess[1:] < 0.0
    x0, dx = x[:-1][crosses], np.diff(x)[crosses]
    e0, e1 = excess[:-1][crosses], excess[1:][crosses]
    x_cross = x0 + dx * (e0 / (e0 - e1))
    xb = np.union1d(x, x_cross)
    lower_b = np.interp(xb, x, lower)
    upper_b = np.interp(xb, x, upper)
    mid = 0.5 * (lower_b + upper_b)
    return OffsetBand(
        x=xb,
        lower=np.minimum(lower_b + height_offset, mid),
        upper=np.maximum(upper_b - height_offset, mid),
    )


def stroke_positions(segment: Segment, spray_width: float) -> FloatArray:
    """[m] ``(n,)`` evenly spaced stroke positions from the segment's start to its end, the
    fewest (``n >= 2``) whose spacing is at most ``spray_width`` [m].

    A length that is a whole number of spray widths up to rounding (relative 1e-9) gets exactly
    that many intervals, so the spacing may exceed ``spray_width`` by that much.
    """
    intervals = max(1, math.ceil(segment.length / spray_width - STROKE_ROUNDING))
    return np.linspace(segment.start, segment.end, intervals + 1)


def segment_vertices(
    segment: Segment, config: ReferenceConfig, *, first_up: bool
) -> tuple[FloatArray, bool]:
    """Vertices ``(K, 2)`` [m] of the pattern over one segment, and whether its last stroke
    went up. ``first_up``: the first stroke goes from the offset lower to the upper boundary."""
    band = offset_band(segment, config.height_offset)
    xs = stroke_positions(segment, config.spray_width)
    z_low, z_high = band.lower_at(xs), band.upper_at(xs)
    pieces: list[FloatArray] = []
    up = first_up
    for k, x in enumerate(xs):
        z_from, z_to = (z_low[k], z_high[k]) if up else (z_high[k], z_low[k])
        pieces.append(np.array([[x, z_from], [x, z_to]]))
        if k + 1 < xs.size:
            # breakpoints within the merge distance of a stroke are left out: the stroke is there
            inside = (band.x > x + MERGE_DISTANCE) & (band.x < xs[k + 1] - MERGE_DISTANCE)
            boundary = band.upper if up else band.lower
            pieces.append(np.column_stack([band.x[inside], boundary[inside]]))
        up = not up
    return np.concatenate(pieces), not up


@dataclass(frozen=True, eq=False)
class SprayPath:
    """A piecewise-linear path of the spray frame with the pump state of each edge.

    ``vertices`` ``(M, 2)`` [m] ``[p_Sx, p_Sz]``, ``M >= 2``; ``pump_on_edge`` ``(M-1,)`` bool;
    ``segment_of_edge`` ``(M-1,)`` int, the row segment an edge sprays, :data:`GAP` (-1) for
    gap crossings and the lead-in.
    """

    vertices: FloatArray
    pump_on_edge: NDArray[np.bool_]
    segment_of_edge: NDArray[np.intp]


def _merge_close(
    vertices: FloatArray, segment_of_edge: NDArray[np.intp]
) -> tuple[FloatArray, NDArray[np.intp]]:
    """Drop each vertex closer than :data:`MERGE_DISTANCE` to the last kept one, with the edge
    that led to it. The last vertex stays if it would otherwise be the only one left (a segment
    shorter than the merge distance: its strokes still differ in ``x``)."""
    keep_v = [0]
    keep_e: list[int] = []
    for j in range(1, len(vertices)):
        if np.hypot(*(vertices[j] - vertices[keep_v[-1]])) >= MERGE_DISTANCE:
            keep_v.append(j)
            keep_e.append(j - 1)
    if len(keep_v) == 1:
        keep_v.append(len(vertices) - 1)
        keep_e.append(len(vertices) - 2)
    return vertices[keep_v], segment_of_edge[np.array(keep_e, dtype=np.intp)]


def lawnmower_path(
    row: Row, config: ReferenceConfig, *, start: tuple[float, float] | None = None
) -> SprayPath:
    """The lawnmower path over ``row`` (see the module docstring), optionally from ``start``
    ``(x, z)`` [m]."""
    pieces: list[FloatArray] = []
    seg_of_edge: list[NDArray[np.intp]] = []
    if start is not None:
        pieces.append(np.array([start], dtype=float))
    up = True
    for i, segment in enumerate(row.segments):
        verts, last_up = segment_vertices(segment, config, first_up=up)
        if pieces:  # the gap crossing or the lead-in that leads here
            seg_of_edge.append(np.array([GAP], dtype=np.intp))
        pieces.append(verts)
        seg_of_edge.append(np.full(len(verts) - 1, i, dtype=np.intp))
        up = not last_up
    vertices, segment_of_edge = _merge_close(np.concatenate(pieces), np.concatenate(seg_of_edge))
    for arr in (vertices, segment_of_edge):
        arr.setflags(write=False)
    pump_on_edge = segment_of_edge != GAP
    pump_on_edge.setflags(write=False)
    return SprayPath(vertices=vertices, pump_on_edge=pump_on_edge, segment_of_edge=segment_of_edge)

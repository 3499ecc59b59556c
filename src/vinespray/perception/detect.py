"""Foliage detection: from a point cloud of one side of a row to the row's foliage boundaries.

Input: (n, 3) points [m] in the row frame (x along the row from its start, y across it from the
vehicle's path toward the canopy, z up). The steps, each with the setting that drives it
(:class:`DetectConfig`):

1. **Ground.** The cloud is cut into ``ground_cell`` squares in (x, y); each square's low
   height (its 5th percentile of z) is a ground candidate. A plane is fitted to them, trimming
   squares that lie above it ever more tightly (foliage, trunks and the vehicle hide the ground
   in some squares), and the plane's residual along the row near the canopy follows uneven
   ground. Heights ``h`` are then above the ground under each point, also on sloped ground.
2. **The nearest row.** Among the points higher than ``weed_height`` (grass, weeds, ground
   noise below) and farther than ``path_clearance`` from the path (the vehicle's own points),
   the histogram of y is cut into clusters; the first cluster holding a fair share of the
   points is this row (the next row, 1.8-3 m behind, is a later cluster), at most ``max_depth``
   thick.
3. **Foliage, not the trellis.** The row's points fill an occupancy grid in (x, h) (cells sized
   to the cloud's density). Wires go first: in each column, runs of cells at most
   ``wire_thickness`` tall with empty cells above and below them (wherever the wire sags). A
   morphological closing (``close_size``) joins leaves across small holes and sparse sampling;
   holes enclosed by solid foliage are filled (up to ``max_hole`` tall, shorter than
   ``min_gap``); an opening with a ``open_width`` x ``open_height`` rectangle removes what is
   narrower along the row (trunks, posts) or thinner in height, and isolated outliers; and
   what stands on the ground narrower than ``stem_width`` goes too (a trunk and a post side by
   side under the foliage).
4. **Segments and boundaries.** Columns of the grid holding foliage form segments, split where
   there is no foliage over at least ``min_gap`` [m] and dropped when shorter than
   ``min_length`` (pieces with less than ``min_area`` of foliage are dropped first). Per column,
   the ``extreme_rank``-th lowest and highest foliage points are the boundaries (columns with
   few points, at a segment's ragged ends, are left out); a running median (``smooth``) takes
   off single leaves, and the profiles are simplified to breakpoints where they bend
   (Douglas-Peucker with ``tolerance``), their heights fitted by least squares.

Per slice of ``slice_width`` along the row the detection also reports the foliage ``density``
(the share of grid cells between the boundaries that returned points: 1 is dense, lower has
holes; 0 in gaps) and ``depth`` (the foliage's thickness across the row, 5th to 95th percentile
of y, [m]; 0 in gaps). ``canopy_y`` is the near face of the foliage: the median over slices of
the 5th percentile of y.
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass, field, replace

import numpy as np
from numpy.typing import NDArray
from scipy import ndimage

from vinespray.errors import VinesprayError
from vinespray.perception.cloud import MAX_EXTENT_M, check_points
from vinespray.perception.defaults import DEFAULT_MIN_GAP
from vinespray.row.model import Row, make_segment
from vinespray.schema import require

log = logging.getLogger(__name__)

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.intp]
BoolArray = NDArray[np.bool_]

#: [m] the ground's surface is the median of the points up to this far above a square's low
GROUND_SURFACE = 0.03


class DetectionError(VinesprayError):
    """No row could be found in a cloud (or a setting is out of range)."""


def _points(n: int) -> str:
    """``n`` points, in words: "1 point", "0 points"."""
    return f"{n} point" if n == 1 else f"{n} points"


@dataclass(frozen=True)
class DetectConfig:
    """Settings of :func:`detect_row` (lengths [m]; see the module docstring for each step)."""

    min_gap: float = DEFAULT_MIN_GAP  # foliage gaps at least this long split segments
    min_length: float = 0.2  # shorter stretches of foliage are dropped
    min_area: float = 0.02  # [m^2] so are pieces of foliage smaller than this (side view)
    path_clearance: float = 0.3  # points nearer the path than this are the vehicle's own
    weed_height: float = 0.25  # lower points are ground, grass and weeds
    max_height: float = 2.5  # higher points are ignored
    max_depth: float = 1.0  # the row's thickness across (y) at most
    ground_cell: float = 0.25  # ground squares' side
    close_size: float = 0.06  # closing: joins foliage across holes smaller than this
    open_width: float = 0.16  # opening: narrower structures along x are not foliage
    open_height: float = 0.10  # opening: thinner structures in height are not foliage
    wire_thickness: float = 0.02  # wires: lines at most this thick, all along the row
    stem_width: float = 0.35  # narrower things standing on the ground are trunks and posts
    max_hole: float = 0.5  # holes in the foliage up to this tall (and shorter than min_gap)
    extreme_rank: int = 3  # a column's boundary is its rank-th lowest / highest point
    smooth: float = 0.07  # running median of the column boundaries over this length
    tolerance: float = 0.012  # breakpoints: the simplified profile stays this close
    slice_width: float = 0.05  # spacing of the per-slice x, density, depth

    def __post_init__(self) -> None:
        for name in (
            "min_gap",
            "min_length",
            "min_area",
            "weed_height",
            "max_height",
            "max_depth",
            "ground_cell",
            "close_size",
            "open_width",
            "open_height",
            "max_hole",
            "stem_width",
            "wire_thickness",
            "smooth",
            "tolerance",
            "slice_width",
        ):
            value = getattr(self, name)
            require(math.isfinite(value) and value > 0, name, value, "must be > 0 [m]")
        for name in ("min_gap", "min_length"):  # (a scan spans less, MAX_EXTENT_M)
            value = getattr(self, name)
            require(value <= MAX_EXTENT_M, name, value, f"must be <= {MAX_EXTENT_M:g} m")
        require(
            math.isfinite(self.path_clearance) and self.path_clearance >= 0,
            "path_clearance",
            self.path_clearance,
            "must be >= 0 [m]",
        )
        require(
            isinstance(self.extreme_rank, int) and self.extreme_rank >= 1,
            "extreme_rank",
            self.extreme_rank,
            "must be an integer >= 1",
        )
        require(
            self.max_height > self.weed_height,
            "max_height",
            self.max_height,
            f"must be above weed_height = {self.weed_height} m",
        )
        require(
            self.close_size < self.min_gap,
            "close_size",
            self.close_size,
            f"must be below min_gap = {self.min_gap} m (else gaps would be closed)",
        )


@dataclass(frozen=True, eq=False)
class Ground:
    """The ground under the cloud: ``z = a + b x + c y + r(x)`` with the along-row residual
    ``r`` linear between ``x_knots`` (values ``r_knots``) and constant beyond them."""

    plane: tuple[float, float, float]  # (a [m], b, c)
    x_knots: FloatArray  # (K,) [m]
    r_knots: FloatArray  # (K,) [m]

    def z_at(self, x: FloatArray, y: FloatArray) -> FloatArray:
        """[m] ground height at ``x``, ``y`` (same shapes)."""
        a, b, c = self.plane
        r = np.interp(x, self.x_knots, self.r_knots) if self.x_knots.size else 0.0
        return a + b * x + c * y + r

    def height(self, points: FloatArray) -> FloatArray:
        """(n,) [m] height of (n, 3) ``points`` above the ground under them."""
        return points[:, 2] - self.z_at(points[:, 0], points[:, 1])


@dataclass(frozen=True, eq=False)
class Detection:
    """What :func:`detect_row` found. Per-slice arrays have shape ``(S,)``."""

    row: Row  # the foliage boundaries, heights above the ground; row.canopy_y is set
    x: FloatArray  # [m] slice centres along the row
    density: FloatArray  # share of the band that returned points (0 in gaps)
    depth: FloatArray  # [m] foliage thickness across the row (0 in gaps)
    ground: Ground
    y_window: tuple[float, float]  # [m] the row's points lie between these y
    n_points: int  # points in the cloud
    n_foliage: int  # of which foliage of this row
    config: DetectConfig = field(default_factory=DetectConfig)

    @property
    def canopy_y(self) -> float:
        """[m] the foliage's near face, distance from the path: the detected row's
        ``canopy_y``."""
        if self.row.canopy_y is None:
            raise ValueError("Detection.row has no canopy_y")  # detect_row always sets it
        return self.row.canopy_y


# ------------------------------------------------------------------------------------ ground


@dataclass(frozen=True, eq=False)
class GroundCells:
    """The (cell x cell) squares in (x, y) holding at least 3 points: centres ``xc``, ``yc``,
    ``low`` (the 5th percentile of z) and ``surface`` (the median of the points from the low
    to ``GROUND_SURFACE`` above it: the low itself sits below the ground by the sensor noise).
    Each has shape (C,) [m]."""

    xc: FloatArray
    yc: FloatArray
    low: FloatArray
    surface: FloatArray


def ground_cells(points: FloatArray, cell: float, *, quantile: float = 0.05) -> GroundCells:
    """The :class:`GroundCells` of (n, 3) ``points`` for squares of side ``cell`` [m]."""
    x, y, z = points[:, 0], points[:, 1], points[:, 2]
    y0 = float(y.min())
    ix = np.floor(x / cell).astype(np.int64)
    iy = np.floor((y - y0) / cell).astype(np.int64)
    key = ix * (int(iy.max()) + 1) + iy
    # one argsort by square, then height (z scaled into [0, 0.5) below the next square's key)
    z0, span = float(z.min()), float(np.ptp(z)) or 1.0
    order = np.argsort(key + 0.5 * (z - z0) / span, kind="stable")
    key_sorted = key[order]
    z_sorted = z[order]
    starts = np.flatnonzero(np.r_[True, key_sorted[1:] != key_sorted[:-1]])
    counts = np.diff(np.r_[starts, key_sorted.size])
    cell_of = np.repeat(np.arange(starts.size), counts)
    lo_idx = np.floor(quantile * (counts - 1)).astype(np.int64)
    low = z_sorted[starts + lo_idx]
    # points from the square's low up to GROUND_SURFACE above it: their median is the surface
    below = np.bincount(cell_of, weights=z_sorted <= low[cell_of] + GROUND_SURFACE)
    stop = np.maximum(below.astype(np.int64), lo_idx + 1)
    surface = z_sorted[starts + (lo_idx + stop - 1) // 2]
    keep = counts >= 3
    first = order[starts[keep]]
    return GroundCells(
        xc=(ix[first] + 0.5) * cell,
        yc=(iy[first] + 0.5) * cell + y0,
        low=low[keep],
        surface=surface[keep],
    )


def fit_ground_cells(cells: GroundCells, config: DetectConfig) -> Ground:
    """The ground plane fitted to the squares' lows, with the residual along the row."""
    xc, yc, low = cells.xc, cells.yc, cells.low
    if low.size < 3:
        z0 = float(np.min(low)) if low.size else 0.0
        log.warning("too few points to fit the ground; taking it flat at z = %.3f m", z0)
        return Ground((z0, 0.0, 0.0), np.empty(0), np.empty(0))
    # start from the squares at most 0.2 m above their 1 m stretch's median low
    band = np.floor(xc).astype(np.int64)
    med = np.zeros(low.size)
    for b in np.unique(band):
        sel = band == b
        med[sel] = np.median(low[sel])
    use = low <= med + 0.2
    a = np.column_stack((np.ones(low.size), xc, yc))
    coef = np.zeros(3)
    for limit in (0.4, 0.2, 0.12, 0.08, 0.06):
        if use.sum() < 3:
            break
        coef = np.asarray(np.linalg.lstsq(a[use], low[use], rcond=None)[0], dtype=np.float64)
        res = low - a @ coef
        use = (res < limit) & (res > -0.3)
    plane = (float(coef[0]), float(coef[1]), float(coef[2]))
    ground = Ground(plane, np.empty(0), np.empty(0))
    return _residual(ground, xc, yc, low, config, y_range=None)


def _residual(
    ground: Ground,
    xc: FloatArray,
    yc: FloatArray,
    low: FloatArray,
    config: DetectConfig,
    *,
    y_range: tuple[float, float] | None,
) -> Ground:
    res = low - ground.z_at(xc, yc)
    sel = np.abs(res) < 0.08
    if y_range is not None:
        sel &= (yc >= y_range[0]) & (yc <= y_range[1])
    if sel.sum() < 2:
        return ground
    cell = config.ground_cell
    bins = np.floor(xc[sel] / cell).astype(np.int64)
    r = res[sel]
    knots = np.unique(bins)
    values = np.array([np.median(r[bins == k]) for k in knots])
    if values.size >= 3:
        values = ndimage.median_filter(values, size=3, mode="nearest")
    x_knots = (knots.astype(np.float64) + 0.5) * cell
    return Ground(ground.plane, x_knots, np.asarray(values, dtype=np.float64))


def refine_ground(
    cells: GroundCells, ground: Ground, config: DetectConfig, y_range: tuple[float, float]
) -> Ground:
    """``ground`` with its along-row residual taken from the squares' surfaces in front of and
    under the row (y within ``y_range`` [m]), where the foliage's heights are measured from."""
    base = Ground(ground.plane, np.empty(0), np.empty(0))
    return _residual(base, cells.xc, cells.yc, cells.surface, config, y_range=y_range)


# ---------------------------------------------------------------------------- the nearest row


def find_row_window(y: FloatArray, config: DetectConfig) -> tuple[float, float]:
    """[m] the y range of the nearest row from the y (m,) of the points above the weeds and
    clear of the vehicle (step 2 of the module docstring)."""
    if y.size < 20:
        raise DetectionError(
            f"no row found: only {_points(y.size)} higher than {config.weed_height} m above the "
            f"ground and farther than {config.path_clearance} m from the path"
        )
    bin_w = 0.02
    y0 = float(y.min())
    idx = np.floor((y - y0) / bin_w).astype(np.int64)
    counts = np.bincount(idx).astype(float)
    smooth = ndimage.uniform_filter1d(counts, size=5, mode="constant")
    occupied = smooth >= max(0.02 * smooth.max(), 3.0 / 5.0)
    labels, n = ndimage.label(occupied)
    if n == 0:
        raise DetectionError("no row found: the points above the weeds form no cluster")
    # clusters separated by less than 0.3 m are one
    spans = ndimage.find_objects(labels)
    groups: list[list[int]] = []
    for sl in spans:
        start, stop = sl[0].start, sl[0].stop
        if groups and (start - groups[-1][1]) * bin_w < 0.3:
            groups[-1][1] = stop
        else:
            groups.append([start, stop])
    masses = np.array([counts[a:b].sum() for a, b in groups])
    first = int(np.flatnonzero(masses >= 0.15 * masses.max())[0])
    start, stop = groups[first]
    lo = y0 + start * bin_w - 0.05
    hi = min(y0 + stop * bin_w + 0.05, lo + 0.05 + config.max_depth)
    return lo, hi


# ----------------------------------------------------------------------------- the foliage grid


def _grid_step(x: FloatArray, h: FloatArray) -> tuple[float, float]:
    """[m] grid cell size from the points' density, and the spacing of scan lines along x of a
    line scanner (0 for an area sensor)."""
    coarse = 0.05
    keys = np.unique(np.floor(x / coarse).astype(np.int64) * 100_000 + np.floor(h / coarse))
    density = x.size / (keys.size * coarse * coarse)
    step = float(np.clip(math.sqrt(4.0 / density), 0.01, 0.05))
    lines = np.unique(np.round(x, 3))
    spacing = float(np.median(np.diff(lines))) if 2 < lines.size < x.size / 20 else 0.0
    return step, spacing


def _without_wires(raw: BoolArray, *, thickness: int, gap: int = 2) -> BoolArray:
    """``raw`` (nx, nz) without the thin lines: in each column, runs of occupied cells at most
    ``thickness`` cells tall with at least ``gap`` empty cells above and below them (wires
    crossing gaps or the sky, wherever they sag; isolated returns). Foliage is thick, and a wire
    in front of it is part of a thick run and stays (the foliage covers it anyway)."""
    vertical = np.zeros((3, 3), dtype=bool)
    vertical[1, :] = True  # neighbours along z only
    grown = ndimage.binary_dilation(raw, structure=np.ones((1, 2 * gap + 1), dtype=bool))
    labels, _ = ndimage.label(grown, structure=vertical)
    sizes = np.bincount(labels.ravel())
    thin = (sizes[labels] <= thickness + 2 * gap) & (labels > 0)
    return raw & ~thin


def _rect(nx: int, nz: int) -> BoolArray:
    return np.ones((max(nx, 1), max(nz, 1)), dtype=bool)


def _fill_small_holes(mask: BoolArray, solid: BoolArray, max_x: int, max_z: int) -> BoolArray:
    """``mask`` with its holes (empty regions enclosed by it) filled where they span less than
    ``max_x`` cells along x and ``max_z`` in height and at least half of the cells around them
    are ``solid`` (foliage that survives the opening): holes in the foliage, not the spaces
    that posts and wires enclose beside a vine."""
    holes, n = ndimage.label(ndimage.binary_fill_holes(mask) & ~mask)
    if n == 0:
        return mask
    out = mask.copy()
    for i, sl in enumerate(ndimage.find_objects(holes), start=1):
        if sl[0].stop - sl[0].start >= max_x or sl[1].stop - sl[1].start >= max_z:
            continue
        box = tuple(slice(max(s.start - 1, 0), s.stop + 1) for s in sl)
        hole = holes[box] == i
        ring = ndimage.binary_dilation(hole) & ~hole
        if solid[box][ring].mean() >= 0.5:
            out[box] |= hole
    return out


def _without_stems(mask: BoolArray, *, width: int) -> BoolArray:
    """``mask`` (nx, nz) without what stands on the ground narrower than ``width`` cells along
    x: trunks and posts under the foliage, even where two of them side by side survive the
    opening. Cells in horizontal runs narrower than ``width``, connected through such cells
    to the grid's bottom row, go."""
    along_x = np.zeros((3, 3), dtype=bool)
    along_x[:, 1] = True
    runs, _ = ndimage.label(mask, structure=along_x)
    narrow = mask & (np.bincount(runs.ravel())[runs] < width)
    stems, _ = ndimage.label(narrow)
    grounded = np.unique(stems[:, 0])
    grounded = grounded[grounded > 0]
    return mask & ~np.isin(stems, grounded)


def _foliage_mask(
    raw: BoolArray,
    close: BoolArray,
    opening: BoolArray,
    *,
    max_hole: tuple[int, int],
    stem_width: int,
) -> BoolArray:
    """Closing, hole filling and opening of the occupancy grid (step 3)."""
    pad = max(close.shape + opening.shape)
    padded = np.pad(raw, pad)
    closed = ndimage.binary_closing(padded, structure=close)
    solid = ndimage.binary_opening(closed, structure=opening)
    filled = _fill_small_holes(closed, solid, *max_hole)
    opened = ndimage.binary_opening(filled, structure=opening)
    return _without_stems(opened[pad:-pad, pad:-pad], width=stem_width)


def _column_extremes(
    col: IntArray, h: FloatArray, n: int, *, rank: int
) -> tuple[FloatArray, FloatArray]:
    """(n,) [m] the ``rank``-th lowest and highest ``h`` of the points in each column ``col``
    (the extreme itself where a column has fewer points; inf / -inf where none): one stray
    leaf or a noisy return does not move a boundary."""
    order = np.lexsort((h, col))
    cs, hs = col[order], h[order]
    starts = np.searchsorted(cs, np.arange(n), side="left")
    stops = np.searchsorted(cs, np.arange(n), side="right")
    count = stops - starts
    present = count > 0
    k = np.minimum(rank - 1, np.maximum(count - 1, 0) // 2)
    lo = np.full(n, np.inf)
    hi = np.full(n, -np.inf)
    lo[present] = hs[(starts + k)[present]]
    hi[present] = hs[(stops - 1 - k)[present]]
    return lo, hi


def _runs(mask: BoolArray) -> list[tuple[int, int]]:
    """(start, stop) index pairs of the runs of True in a 1-D mask."""
    labels, n = ndimage.label(mask)
    return [(sl[0].start, sl[0].stop) for sl in ndimage.find_objects(labels)] if n else []


# -------------------------------------------------------------------------- simplified profiles


def _douglas_peucker(x: FloatArray, v: FloatArray, tol: float) -> list[int]:
    """Indices of the points kept by Douglas-Peucker simplification of the polyline (x, v)
    (vertical distance; endpoints always kept). A few lines of numpy: no library in the
    project's dependencies does it for 1-D profiles."""
    keep = {0, x.size - 1}
    stack = [(0, x.size - 1)]
    while stack:
        a, b = stack.pop()
        if b - a < 2:
            continue
        t = (x[a + 1 : b] - x[a]) / (x[b] - x[a])
        line = v[a] + t * (v[b] - v[a])
        err = np.abs(v[a + 1 : b] - line)
        j = int(np.argmax(err))
        if err[j] > tol:
            k = a + 1 + j
            keep.add(k)
            stack.extend(((a, k), (k, b)))
    return sorted(keep)


def _fit_knots(x: FloatArray, v: FloatArray, knots: FloatArray) -> FloatArray:
    """Least-squares heights at ``knots`` (K,) of the piecewise-linear fit of (x, v) (n,)."""
    k = knots.size
    idx = np.clip(np.searchsorted(knots, x, side="right") - 1, 0, k - 2)
    t = np.clip((x - knots[idx]) / (knots[idx + 1] - knots[idx]), 0.0, 1.0)
    basis = np.zeros((x.size, k))
    rows = np.arange(x.size)
    basis[rows, idx] = 1.0 - t
    basis[rows, idx + 1] = t
    return np.asarray(np.linalg.lstsq(basis, v, rcond=None)[0], dtype=np.float64)


def _profile(
    xc: FloatArray,
    lower: FloatArray,
    upper: FloatArray,
    counts: IntArray,
    start: float,
    end: float,
    cfg: DetectConfig,
    *,
    smooth: float,
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Simplified (x, lower, upper) of one segment from its columns' centres, boundaries and
    point counts (n,). Columns with few points (the segment's ragged ends) are left out."""
    full = counts >= 0.3 * np.median(counts)
    if full.sum() >= 2:
        xc, lower, upper = xc[full], lower[full], upper[full]
    step = float(np.median(np.diff(xc))) if xc.size > 1 else smooth
    size = max(1, round(smooth / max(step, 1e-6))) | 1
    lo = ndimage.median_filter(lower, size=size, mode="nearest")
    up = ndimage.median_filter(upper, size=size, mode="nearest")
    inner = (xc > start) & (xc < end)
    xs = np.concatenate(([start], xc[inner], [end]))
    lo = np.concatenate(([lo[0]], lo[inner], [lo[-1]]))
    up = np.concatenate(([up[0]], up[inner], [up[-1]]))
    chosen = sorted(
        set(_douglas_peucker(xs, lo, cfg.tolerance)) | set(_douglas_peucker(xs, up, cfg.tolerance))
    )
    # knots closer than a grid step merge (the segment's ends stay)
    gap = max(step, 1e-3)
    knots = [start]
    for value in xs[chosen][1:-1]:
        if value - knots[-1] > gap and end - value > gap:
            knots.append(float(value))
    knots.append(end)
    knots_arr = np.array(knots)
    lo_k = np.maximum(_fit_knots(xs, lo, knots_arr), 0.0)
    up_k = np.maximum(_fit_knots(xs, up, knots_arr), lo_k + 0.01)
    return knots_arr, lo_k, up_k


# ------------------------------------------------------------------------------------- detect


def detect_row(
    points: FloatArray,
    *,
    min_gap: float | None = None,
    name: str = "",
    config: DetectConfig | None = None,
) -> Detection:
    """Detect the nearest row's foliage in (n, 3) row-frame ``points`` [m] (module docstring).

    ``min_gap`` [m]: foliage gaps at least this long split segments (given: overrides
    ``config.min_gap``). Raises :class:`DetectionError` when no row is found and
    :class:`~vinespray.perception.cloud.CloudError` on an empty cloud, NaN coordinates or a
    cloud that is not in metres.
    """
    pts = np.asarray(points, dtype=np.float64)
    check_points(pts, source="cloud")
    cfg = config or DetectConfig()
    if min_gap is not None:
        cfg = replace(cfg, min_gap=min_gap)
    n_points = pts.shape[0]
    pts = pts[pts[:, 0] >= 0.0]
    if pts.shape[0] == 0:
        raise DetectionError("no row found: no points at x >= 0 (the row starts at x = 0)")

    cells = ground_cells(pts, cfg.ground_cell)
    ground = fit_ground_cells(cells, cfg)
    h = ground.height(pts)
    y = pts[:, 1]
    above = (y >= cfg.path_clearance) & (h >= cfg.weed_height) & (h <= cfg.max_height)
    y_lo, y_hi = find_row_window(y[above], cfg)
    ground = refine_ground(cells, ground, cfg, (y_lo - 0.35, y_hi))
    h = ground.height(pts)
    inside = (y >= y_lo) & (y <= y_hi) & (h >= cfg.weed_height) & (h <= cfg.max_height)
    rx, rh, ry = pts[inside, 0], h[inside], y[inside]
    if rx.size < 20:
        raise DetectionError(f"no row found: only {_points(rx.size)} in the nearest row")

    step, spacing = _grid_step(rx, rh)
    if spacing:
        step = max(step, 0.5 * spacing)
    close_x = max(cfg.close_size, 2.2 * spacing)
    if close_x >= cfg.min_gap:
        raise DetectionError(
            f"the scan lines are {spacing:.3f} m apart: too far for min_gap = {cfg.min_gap} m"
        )
    nx = math.floor(float(rx.max()) / step) + 1
    nz = math.ceil((cfg.max_height - cfg.weed_height) / step) + 1
    ix = np.floor(rx / step).astype(np.intp)
    iz = np.floor((rh - cfg.weed_height) / step).astype(np.intp)
    flat = ix * nz + iz
    raw = (np.bincount(flat, minlength=nx * nz) > 0).reshape(nx, nz)
    raw = _without_wires(raw, thickness=math.ceil(cfg.wire_thickness / step))
    mask = _foliage_mask(
        raw,
        _rect(math.ceil(close_x / step), math.ceil(cfg.close_size / step)),
        _rect(math.ceil(max(cfg.open_width, close_x) / step), math.ceil(cfg.open_height / step)),
        max_hole=(int(cfg.min_gap / step), int(cfg.max_hole / step)),
        stem_width=math.ceil(cfg.stem_width / step),
    )
    kept = mask.reshape(-1)[flat]
    fx, fh, fy = rx[kept], rh[kept], ry[kept]
    fix = ix[kept]
    col_lo, col_hi = _column_extremes(fix, fh, nx, rank=cfg.extreme_rank)
    col_count = np.bincount(fix, minlength=nx)
    has = np.isfinite(col_lo)

    # segments: runs of foliage columns, joined across gaps shorter than min_gap
    # runs with less foliage than min_area are remnants of clutter (a post with a wire stub),
    # not vines: they neither make a segment nor stretch one across a short gap
    col_area = mask.sum(axis=1) * step * step
    runs = [(a, b) for a, b in _runs(has) if col_area[a:b].sum() >= cfg.min_area]
    merged: list[list[int]] = []
    for a, b in runs:
        if merged and (a - merged[-1][1]) * step < cfg.min_gap:
            merged[-1][1] = b
        else:
            merged.append([a, b])
    segments = []
    col_x = (np.arange(nx, dtype=np.float64) + 0.5) * step
    for a, b in merged:
        sel = (fix >= a) & (fix < b)
        start, end = float(fx[sel].min()), float(fx[sel].max())
        if end - start < cfg.min_length:
            continue
        cols = np.arange(a, b)[has[a:b]]
        xk, lo, up = _profile(
            col_x[cols],
            col_lo[cols],
            col_hi[cols],
            col_count[cols],
            start,
            end,
            cfg,
            smooth=max(cfg.smooth, 5.0 * spacing),
        )
        segments.append((xk, lo, up))
    if not segments:
        raise DetectionError(
            f"no row found: no foliage at least {cfg.min_length} m long in the nearest row "
            f"(y {y_lo:.2f} to {y_hi:.2f} m)"
        )

    # per-slice extras
    x_end = float(pts[:, 0].max())
    n_slices = max(1, math.ceil(x_end / cfg.slice_width))
    xs = (np.arange(n_slices, dtype=np.float64) + 0.5) * cfg.slice_width
    density = np.zeros(n_slices)
    depth = np.zeros(n_slices)
    near = np.full(n_slices, np.nan)
    col_density = np.zeros(nx)
    for c in np.flatnonzero(has):
        a = int((col_lo[c] - cfg.weed_height) // step)
        b = int((col_hi[c] - cfg.weed_height) // step) + 1
        col_density[c] = raw[c, a:b].mean()
    col_slice = np.minimum((col_x // cfg.slice_width).astype(np.intp), n_slices - 1)
    counts = np.bincount(col_slice[has], minlength=n_slices)
    sums = np.bincount(col_slice[has], weights=col_density[has], minlength=n_slices)
    in_seg = np.zeros(n_slices, dtype=bool)
    for xk, _, _ in segments:
        in_seg |= (xs >= xk[0]) & (xs <= xk[-1])
    with np.errstate(invalid="ignore", divide="ignore"):
        density = np.where(in_seg & (counts > 0), sums / np.maximum(counts, 1), 0.0)
    pt_slice = np.minimum((fx // cfg.slice_width).astype(np.intp), n_slices - 1)
    # 5th and 95th percentile of y per slice (nearest rank), from one sort by (slice, y)
    y_span = float(np.ptp(fy)) or 1.0
    order = np.argsort(pt_slice + 0.5 * (fy - fy.min()) / y_span)
    y_sorted = fy[order]
    bounds = np.searchsorted(pt_slice[order], np.arange(n_slices + 1))
    count = np.diff(bounds)
    enough = in_seg & (count >= 5)
    first = bounds[:-1][enough]
    span = count[enough] - 1
    near[enough] = y_sorted[first + np.round(0.05 * span).astype(np.intp)]
    depth[enough] = y_sorted[first + np.round(0.95 * span).astype(np.intp)] - near[enough]
    # slices inside a segment without enough points (between a line scanner's scan lines)
    # take their neighbours' values
    for arr in (density, depth):
        empty = in_seg & (arr == 0.0)
        full = in_seg & ~empty
        if empty.any() and full.any():
            arr[empty] = np.interp(xs[empty], xs[full], arr[full])
    canopy_y = (
        round(float(np.nanmedian(near)), 4) if np.isfinite(near).any() else 0.5 * (y_lo + y_hi)
    )

    row = Row(
        segments=tuple(
            # millimetres are more than enough (and keep the row file readable)
            make_segment(np.round(xk, 4), np.round(lo, 4), np.round(up, 4), index=i)
            for i, (xk, lo, up) in enumerate(segments)
        ),
        name=name,
        canopy_y=canopy_y,
    )
    log.info(
        "detected %d segment(s) in %d of %d points, canopy at y = %.3f m (cells %.3f m)",
        len(row.segments),
        int(kept.sum()),
        n_points,
        canopy_y,
        step,
    )
    return Detection(
        row=row,
        x=xs,
        density=density,
        depth=depth,
        ground=ground,
        y_window=(y_lo, y_hi),
        n_points=n_points,
        n_foliage=int(kept.sum()),
        config=cfg,
    )


__all__ = [
    "DEFAULT_MIN_GAP",
    "DetectConfig",
    "Detection",
    "DetectionError",
    "Ground",
    "detect_row",
    "find_row_window",
]

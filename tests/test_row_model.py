"""The row model: segment validation, lookups along the row, areas (hand-worked numbers)."""

from __future__ import annotations

import numpy as np
import pytest

from vinespray.errors import RowError
from vinespray.row import Row, Segment, make_segment
from vinespray.row.model import first_overlap, point_problem


def demo_row() -> Row:
    """The demo row of the file-format description."""
    return Row(
        segments=(
            make_segment([0.0, 0.6, 1.2, 1.8], [0.50, 0.45, 0.45, 0.50], [1.20, 1.45, 1.60, 1.30]),
            make_segment([3.2, 3.8, 4.4], [0.5, 0.5, 0.5], [1.0, 1.1, 1.0], index=1),
        ),
        name="demo-row",
    )


# ------------------------------------------------------------------------------ make_segment


@pytest.mark.parametrize(
    ("x", "lower", "upper", "message"),
    [
        ([0.0], [0.5], [1.0], "segments[3].x: has 1 point(s), at least 2 are needed"),
        ([0.0, 1.0], [0.5], [1.0, 1.0], "segments[3].lower: has 1 values, x has 2"),
        ([0.0, 1.0], [0.5, 0.5], [1.0, 1.0, 1.0], "segments[3].upper: has 3 values, x has 2"),
        ([-0.1, 1.0], [0.5, 0.5], [1.0, 1.0], "segments[3].x[0] = -0.1: must be >= 0"),
        (
            [0.0, 1.0, 1.0],
            [0.5, 0.5, 0.5],
            [1.0, 1.0, 1.0],
            "segments[3].x[2] = 1.0: must be greater than x[1] = 1.0",
        ),
        (
            [0.0, 2.0, 1.0],
            [0.5, 0.5, 0.5],
            [1.0, 1.0, 1.0],
            "segments[3].x[2] = 1.0: must be greater than x[1] = 2.0",
        ),
        (
            [0.0, 1.0],
            [0.5, -0.2],
            [1.0, 1.0],
            "segments[3].lower[1] = -0.2: must be >= 0 (height above ground)",
        ),
        (
            [0.0, 1.0],
            [0.5, 0.5],
            [1.0, 0.5],
            "segments[3].upper[1] = 0.5: must be greater than lower = 0.5",
        ),
        (
            [0.0, 1.0],
            [0.5, 0.5],
            [1.0, 0.4],
            "segments[3].upper[1] = 0.4: must be greater than lower = 0.5",
        ),
        ([0.0, np.nan], [0.5, 0.5], [1.0, 1.0], "segments[3].x[1] = nan: must be a finite number"),
        (
            [0.0, 1.0],
            [0.5, 0.5],
            [np.inf, 1.0],
            "segments[3].upper[0] = inf: must be a finite number",
        ),
        ([[0.0, 1.0]], [0.5, 0.5], [1.0, 1.0], "segments[3].x: expected a flat list of numbers"),
        ([0.0, "a"], [0.5, 0.5], [1.0, 1.0], "segments[3].x: expected a list of numbers"),
    ],
)
def test_make_segment_rejects_with_place_and_value(x, lower, upper, message):
    with pytest.raises(RowError) as info:
        make_segment(x, lower, upper, index=3, source="rows/a.yaml")
    assert str(info.value) == f"rows/a.yaml: {message}"


def test_make_segment_copies_and_freezes():
    x = np.array([0.0, 1.0])
    seg = make_segment(x, [0.5, 0.5], [1.0, 1.2])
    x[1] = 5.0  # the caller's array is not shared
    assert seg.end == 1.0
    with pytest.raises(ValueError, match="read-only"):
        seg.upper[0] = 3.0
    assert seg.x.dtype == np.float64


def test_point_problem_none_for_valid_and_first_problem_otherwise():
    x = np.array([0.0, 1.0, 0.5])
    lower = np.array([0.5, 0.5, 0.5])
    upper = np.array([1.0, 0.2, 1.0])
    # point 1 has upper < lower, point 2 goes backwards: the first point in order is reported
    assert point_problem(x, lower, upper) == ("upper", 1, "0.2: must be greater than lower = 0.5")
    assert point_problem(x[:1], lower[:1], upper[:1]) is None


# --------------------------------------------------------------------------- Segment, lookups


def test_segment_ends_length_and_area_by_hand():
    row = demo_row()
    seg0, seg1 = row.segments
    assert (seg0.start, seg0.end, seg0.length) == (0.0, 1.8, 1.8)
    # trapezoids of thickness [0.70, 1.00, 1.15, 0.80] over 0.6 m each
    assert seg0.area == pytest.approx(0.6 * ((0.7 + 1.0) + (1.0 + 1.15) + (1.15 + 0.8)) / 2)
    assert seg1.area == pytest.approx(0.6 * ((0.5 + 0.6) + (0.6 + 0.5)) / 2)
    assert row.foliage_area == pytest.approx(1.74 + 0.66)


def test_segment_boundaries_interpolate_linearly_and_clamp():
    seg = demo_row().segments[0]
    assert seg.lower_at(0.3) == pytest.approx(0.475)
    assert seg.upper_at(0.9) == pytest.approx(1.525)
    np.testing.assert_allclose(seg.upper_at([-1.0, 5.0]), [1.2, 1.3])


def test_row_extent_gaps_and_heights():
    row = demo_row()
    assert (row.start, row.end, row.length) == (0.0, 4.4, 4.4)
    assert row.gaps() == [(1.8, 3.2)]
    assert (row.z_min, row.z_max) == (0.45, 1.6)


def test_segment_index_ends_included_gaps_and_outside():
    row = demo_row()
    x = np.array([-0.1, 0.0, 0.9, 1.8, 1.80001, 2.5, 3.2, 4.4, 4.41, np.nan])
    expected = [-1, 0, 0, 0, -1, -1, 1, 1, -1, -1]
    np.testing.assert_array_equal(row.segment_index(x), expected)
    grid = x.reshape(2, 5)
    assert row.segment_index(grid).shape == (2, 5)
    assert int(row.segment_index(3.5)) == 1


def test_band_by_hand_and_nan_in_gaps():
    row = demo_row()
    lower, upper = row.band([0.3, 0.9, 2.0, 3.5, 4.1])
    np.testing.assert_allclose(lower[[0, 1, 3, 4]], [0.475, 0.45, 0.5, 0.5])
    np.testing.assert_allclose(upper[[0, 1, 3, 4]], [1.325, 1.525, 1.05, 1.05])
    assert np.isnan(lower[2]) and np.isnan(upper[2])


def test_band_agrees_with_per_segment_interpolation():
    rng = np.random.default_rng(1)
    row = demo_row()
    x = rng.uniform(-0.5, 5.0, 500)
    lower, upper = row.band(x)
    for xi, lo, up in zip(x, lower, upper, strict=True):
        hits = [s for s in row.segments if s.start <= xi <= s.end]
        if not hits:
            assert np.isnan(lo) and np.isnan(up)
            continue
        (seg,) = hits
        assert lo == pytest.approx(np.interp(xi, seg.x, seg.lower))
        assert up == pytest.approx(np.interp(xi, seg.x, seg.upper))


def test_contains_boundaries_included_gap_excluded_broadcasts():
    row = demo_row()
    assert row.contains(0.3, 0.475) and row.contains(0.3, 1.325)
    assert not row.contains(0.3, 0.47) and not row.contains(0.3, 1.33)
    assert not row.contains(2.5, 0.8)  # gap
    inside = row.contains(np.array([[0.3], [3.5]]), np.array([0.4, 0.8, 1.2]))
    np.testing.assert_array_equal(inside, [[False, True, True], [False, True, False]])


# -------------------------------------------------------------------------------------- Row


@pytest.mark.parametrize("second_start", [1.8, 1.5, 0.0])
def test_overlapping_or_touching_segments_rejected(second_start):
    a = make_segment([0.0, 1.8], [0.5, 0.5], [1.0, 1.0])
    b = make_segment([second_start, 3.0], [0.5, 0.5], [1.0, 1.0])
    with pytest.raises(RowError) as info:
        Row(segments=(a, b), source="r.yaml")
    what = (
        "touches segment 0, which ends there: merge them or leave a gap"
        if second_start == 1.8
        else "overlaps segment 0, which ends at x = 1.8"
    )
    assert str(info.value) == f"r.yaml: segments[1].x[0] = {second_start}: {what}"
    assert first_overlap((a, b)) == 1


def test_row_needs_a_segment_and_keeps_a_tuple():
    with pytest.raises(RowError, match="at least one segment"):
        Row(segments=())
    row = Row(segments=list(demo_row().segments))  # type: ignore[arg-type]
    assert isinstance(row.segments, tuple)
    assert row == Row(segments=demo_row().segments)


def test_equality_compares_points_and_name_not_source():
    a, b = demo_row(), demo_row()
    assert a == b
    assert Row(segments=a.segments, name="x", source="p") == Row(segments=a.segments, name="x")
    assert Row(segments=a.segments, name="x") != Row(segments=a.segments, name="y")
    moved = make_segment([3.2, 3.8, 4.5], [0.5, 0.5, 0.5], [1.0, 1.1, 1.0])
    assert Row(segments=(a.segments[0], moved), name="demo-row") != a
    assert isinstance(a.segments[0], Segment)

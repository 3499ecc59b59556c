"""The controller's per-step foliage test (cached, scalar) against the row's own band."""

from __future__ import annotations

from pathlib import Path

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from vinespray.controller.core import _BandLookup
from vinespray.row.io import load_row

ROW = load_row(Path(__file__).resolve().parents[1] / "examples" / "rows" / "paper_row.yaml")
KNOTS = sorted({float(x) for s in ROW.segments for x in s.x})


@given(
    st.lists(
        st.tuples(
            st.floats(-0.5, ROW.end + 0.5) | st.sampled_from(KNOTS),
            st.floats(0.0, 2.0),
        ),
        min_size=1,
        max_size=60,
    )
)
@settings(max_examples=200, deadline=None)
def test_lookup_agrees_with_the_row_in_any_order(points: list[tuple[float, float]]) -> None:
    lookup = _BandLookup(ROW)  # one lookup for the whole walk: its cache must never mislead it
    for x, z in points:
        assert lookup.contains(x, z) == bool(ROW.contains(np.array(x), np.array(z)))


def test_a_walk_along_the_row_matches_the_row() -> None:
    lookup = _BandLookup(ROW)
    xs = np.linspace(ROW.start - 0.2, ROW.end + 0.2, 4001)
    zs = 0.9 + 0.5 * np.sin(7.0 * xs)
    got = [lookup.contains(float(x), float(z)) for x, z in zip(xs, zs, strict=True)]
    np.testing.assert_array_equal(got, ROW.contains(xs, zs))
    assert any(got) and not all(got)

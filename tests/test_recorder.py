"""Run-log rows into columns: the same numbers out by column, in order, with their widths."""

from __future__ import annotations

import numpy as np
import pytest

from vinespray.runlog import RecordError, split_columns


@pytest.mark.parametrize("rows", [0, 1, 257])
def test_columns_hold_every_row_in_order(rows: int) -> None:
    table = np.random.default_rng(rows).normal(size=(rows, 5))
    cols = split_columns(table.tolist(), {"t": 1, "q": 3, "pump": 1})
    np.testing.assert_array_equal(cols["t"], table[:, 0])
    np.testing.assert_array_equal(cols["q"], table[:, 1:4])
    np.testing.assert_array_equal(cols["pump"], table[:, 4])
    assert cols["t"].shape == (rows,) and cols["q"].shape == (rows, 3)


def test_a_row_of_the_wrong_width_is_named() -> None:
    with pytest.raises(RecordError, match="row 1 has 3 values, expected 4"):
        split_columns([[0.0, 1.0, 2.0, 3.0], [0.0, 1.0, 2.0]], {"t": 1, "q": 3})

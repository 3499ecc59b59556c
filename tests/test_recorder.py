"""The trajectory recorder: rows in, the same numbers out by column, across blocks and growth."""

from __future__ import annotations

import numpy as np
import pytest

from vinespray.sim.recorder import Recorder


@pytest.mark.parametrize("rows", [0, 1, 255, 256, 257, 1000])
def test_columns_hold_every_row_in_order(rows: int) -> None:
    rec = Recorder({"t": 1, "q": 3, "pump": 1}, capacity=16)  # grows several times
    rng = np.random.default_rng(rows)
    table = rng.normal(size=(rows, 5))
    for i, r in enumerate(table):
        rec.append(r.tolist())
        assert rec.n == i + 1
    if rows:
        assert rec.column("t")[-1] == table[-1, 0]  # readable while recording
    rec.append([1.0, 2.0, 3.0, 4.0, 5.0])  # and recording goes on after a read
    table = np.vstack((table, [1.0, 2.0, 3.0, 4.0, 5.0]))
    cols = rec.columns()
    np.testing.assert_array_equal(cols["t"], table[:, 0])
    np.testing.assert_array_equal(cols["q"], table[:, 1:4])
    np.testing.assert_array_equal(cols["pump"], table[:, 4])
    assert cols["t"].shape == (rows + 1,) and cols["q"].shape == (rows + 1, 3)


def test_a_row_of_the_wrong_width_is_refused_at_once() -> None:
    rec = Recorder({"t": 1, "q": 3}, capacity=16)
    rec.append([0.0, 1.0, 2.0, 3.0])
    with pytest.raises(ValueError, match="3 values, expected 4"):
        rec.append([0.0, 1.0, 2.0])
    np.testing.assert_array_equal(rec.columns()["q"], [[1.0, 2.0, 3.0]])


def test_a_row_with_a_value_that_is_not_a_number_is_dropped_alone() -> None:
    rec = Recorder({"t": 1, "x": 1}, capacity=16)
    raised = 0
    for i in range(600):
        try:
            rec.append([float(i), "oops" if i == 3 else 2.0 * i])  # type: ignore[list-item]
        except ValueError as exc:
            raised += 1
            assert "row 3 dropped" in str(exc)
    assert raised == 1  # said once, when its block was stored; recording went on
    t = rec.columns()["t"]
    assert t.size == 599 and 3.0 not in t
    np.testing.assert_array_equal(rec.columns()["x"], 2.0 * t)

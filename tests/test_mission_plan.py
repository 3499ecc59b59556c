"""Mission planning against hand-computed cases: sides, directions, order, turns, refills,
totals."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest

from vinespray.mission.block import Block, BlockRow, Refill, Vehicle
from vinespray.mission.mission import mission_result, pass_tasks
from vinespray.mission.plan import (
    block_passes,
    mirror_row,
    place_refills,
    plan,
    route,
    transit,
    turn_length,
)
from vinespray.row.model import Row, make_segment

R = 1.5  # [m] turn radius
TURN_2_5 = math.pi * R + 0.5  # a turn between neighbouring alleys 2.5 m apart (< 2 r)
TURN_0 = math.pi * R + 2 * R  # back into the same alley


def canopy(length: float = 2.0) -> Row:
    return Row(segments=(make_segment([0.0, length], [0.5, 0.5], [1.0, 1.2]),))


def make_block(
    sides: list[tuple[bool, bool]], *, arm_side: str = "right", tank_l: float = 1.0
) -> Block:
    """Rows r0, r1, ... with (left, right) canopies where given, all 2.0 m long."""
    rows = tuple(
        BlockRow(
            name=f"r{i}",
            index=i,
            left=canopy() if left else None,
            right=canopy() if right else None,
        )
        for i, (left, right) in enumerate(sides)
    )
    return Block(
        name="hand",
        row_spacing=2.5,
        headland=4.0,
        rows=rows,
        refill=Refill(x=-4.0, y=0.0, time_s=60.0),
        vehicle=Vehicle(speed=1.0, turn_radius=R),
        arm_side=arm_side,  # type: ignore[arg-type]
        tank_l=tank_l,
    )


def test_every_side_once_from_its_alley_in_the_arms_direction() -> None:
    for arm_side, left_dir in (("right", 1), ("left", -1)):
        block = make_block(
            [(True, True), (True, False), (False, True), (True, True)], arm_side=arm_side
        )
        passes = plan(block)
        sprayed = [(p.row, p.side) for p in passes]
        expected = [("r0", "left"), ("r0", "right"), ("r1", "left"), ("r2", "right")]
        assert sorted(sprayed) == sorted([*expected, ("r3", "left"), ("r3", "right")])
        assert len(set(sprayed)) == len(sprayed)
        for p in passes:
            # the left side faces +y: sprayed from the alley above the row, which has the row on
            # its -y side: +x with the arm on the right
            assert p.alley == (p.row_index + 1 if p.side == "left" else p.row_index)
            assert p.direction == (left_dir if p.side == "left" else -left_dir)
            assert p.y_m == pytest.approx((p.alley - 0.5) * 2.5)
            assert (p.x_start_m, p.x_end_m) == ((0.0, 2.0) if p.direction > 0 else (2.0, 0.0))


def test_order_and_route_hand_computed() -> None:
    block = make_block([(True, True)] * 3)
    passes = plan(block)
    # ascending sweep: 7.25 + 3 x 5.212 + 2 x 7.712 + 12.25 = 50.56 m; descending (below): 46.56 m
    assert [p.label for p in passes] == [
        "r2/left",
        "r2/right",
        "r1/left",
        "r1/right",
        "r0/left",
        "r0/right",
    ]
    legs = route(block, passes, [])
    expected = [
        ("approach", 6.25 + 4.0),  # y along the headland, then x to the alley's start
        ("turn", TURN_2_5),  # far end, alley 3 -> 2
        ("turn", TURN_0),  # start end, back into alley 2
        ("turn", TURN_2_5),
        ("turn", TURN_0),
        ("turn", TURN_2_5),
        ("return", 4.0 + 1.25),
    ]
    assert [(leg.kind, round(leg.distance_m, 9)) for leg in legs] == [
        (k, round(d, 9)) for k, d in expected
    ]
    assert sum(leg.distance_m for leg in legs) == pytest.approx(46.56, abs=0.01)
    assert all(leg.time_s == pytest.approx(leg.distance_m / 1.0) for leg in legs)


def test_deadhead_when_the_next_pass_starts_at_the_other_end() -> None:
    block = make_block([(False, True), (False, True)])  # two -x passes in neighbouring alleys
    passes = plan(block)
    legs = route(block, passes, [])
    assert [leg.kind for leg in legs] == ["approach", "deadhead", "return"]
    # turn into the next alley, drive it empty (2.0 m), turn back into it
    assert legs[1].distance_m == pytest.approx(TURN_2_5 + 2.0 + TURN_0)


def test_turn_length_is_the_drawn_path() -> None:
    block = make_block([(True, True)] * 4)
    by = {p.label: p for p in block_passes(block)}
    first = by["r0/left"]  # alley 1, +x: ends at the far end
    for label, dy in (("r1/right", 0.0), ("r2/right", 2.5), ("r3/right", 5.0)):
        kind, dist, path = transit(block, first, by[label])  # -x passes start at the far end
        assert kind == "turn"
        assert dist == pytest.approx(turn_length(block, dy))
        drawn = sum(math.dist(p, q) for p, q in itertools.pairwise(path))
        assert drawn == pytest.approx(dist, rel=0.01)  # 8 chords per quarter circle
        assert path[0] == (2.0, first.y_m) and path[-1] == (2.0, by[label].y_m)
    assert turn_length(block, 5.0) == pytest.approx(math.pi * R + 5.0 - 2 * R)
    assert turn_length(block, 1.0) == pytest.approx(math.pi * R + 2 * R - 1.0)


def test_refills_before_the_pass_the_tank_would_not_last() -> None:
    assert place_refills([0.4, 0.4, 0.4, 0.7, 0.2, 0.5], tank_l=1.0) == [2, 3, 5]
    assert place_refills([0.5, 0.5, 0.5], tank_l=1.0) == [2]  # exactly empty after two
    assert place_refills([1.5, 0.2], tank_l=1.0) == [1]  # more than a tank: started full
    assert place_refills([], tank_l=1.0) == []


def test_refill_leg_and_totals_add_up() -> None:
    block = make_block([(True, True)] * 3)
    passes = plan(block)
    results = [
        {"time_s": t, "liquid_l": v, "coverage": 0.99, "waste": 0.1, "finished": True}
        for t, v in zip(
            [10.0, 20.0, 30.0, 40.0, 50.0, 60.0], [0.4, 0.4, 0.4, 0.7, 0.2, 0.5], strict=True
        )
    ]
    mission = mission_result(block, passes, pass_tasks(block, passes), results)
    doc = mission.doc
    assert [p["refill_before"] for p in doc["passes"]] == [False, False, True, True, False, True]
    legs = doc["legs"]
    # the result carries the plan and the route the document was added up on (the report's map
    # draws them): the same as planning and routing again with the document's refills
    assert mission.passes == tuple(passes) and mission.block is block
    refills = [p["order"] for p in doc["passes"] if p["refill_before"]]
    assert mission.legs == tuple(route(block, passes, refills))
    assert [(leg.kind, leg.before, leg.distance_m, leg.time_s) for leg in mission.legs] == [
        (x["kind"], x["before"], x["distance_m"], x["time_s"]) for x in legs
    ]
    # before pass 2 (r1/left, +x from (0, 3.75)): from r2/right's end (0, 3.75) to the station
    # (-4, 0) and back, 7.75 m each way, and 60 s of refilling
    assert legs[2]["kind"] == "refill"
    assert legs[2]["distance_m"] == pytest.approx(15.5)
    assert legs[2]["time_s"] == pytest.approx(15.5 + 60.0)
    t = doc["totals"]
    assert t["refills"] == 3
    assert t["spray_time_s"] == pytest.approx(210.0)
    assert t["liquid_l"] == pytest.approx(2.6)
    assert t["time_s"] == pytest.approx(210.0 + sum(leg["time_s"] for leg in legs))
    assert t["time_s"] == pytest.approx(
        t["spray_time_s"] + t["turn_time_s"] + t["refill_time_s"] + t["transit_time_s"]
    )
    assert t["refill_time_s"] == pytest.approx(
        sum(x["time_s"] for x in legs if x["kind"] == "refill")
    )
    lwa = 6 * canopy().foliage_area
    assert t["l_per_ha_lwa"] == pytest.approx(2.6 / (lwa / 1e4))


def test_failed_pass_is_left_out_of_the_totals() -> None:
    block = make_block([(True, False)])
    passes = plan(block)
    doc = mission_result(block, passes, pass_tasks(block, passes), [{"error": "boom"}]).doc
    assert doc["complete"] is False
    assert doc["failed"] == [{"row": "r0", "side": "left", "error": "boom"}]
    assert doc["totals"]["spray_time_s"] == 0.0


def test_mirror_row() -> None:
    row = Row(
        segments=(
            make_segment([0.3, 0.8, 1.3], [0.55, 0.5, 0.6], [1.1, 1.3, 1.15]),
            make_segment([1.9, 2.8], [0.5, 0.55], [1.0, 1.05]),
        )
    )
    m = mirror_row(row, length=3.0)
    assert [(s.start, s.end) for s in m.segments] == [
        pytest.approx((0.2, 1.1)),
        pytest.approx((1.7, 2.7)),
    ]
    xs = np.linspace(0.0, 3.0, 301)
    lo, up = row.band(xs)
    lo_m, up_m = m.band(3.0 - xs)
    np.testing.assert_allclose(lo_m, lo, equal_nan=True, atol=1e-12)
    np.testing.assert_allclose(up_m, up, equal_nan=True, atol=1e-12)
    back = mirror_row(m, length=3.0)
    for a, b in zip(back.segments, row.segments, strict=True):
        np.testing.assert_allclose(a.x, b.x, atol=1e-12)
        np.testing.assert_array_equal(a.lower, b.lower)

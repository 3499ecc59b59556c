"""The passes of a block, their order, the headland route between them and the refills.

Geometry (block frame: x along the rows, y across): row ``i`` lies at ``y = i * row_spacing``;
alley ``a`` runs between rows ``a - 1`` and ``a`` at ``y = (a - 1/2) * row_spacing`` (alley 0
below the first row, alley ``n`` above the last). Each side of each row is sprayed once, from the
alley next to it: the left side (facing +y) of row ``i`` from alley ``i + 1``, its right side
from alley ``i``. The arm is fixed on one side of the vehicle, so the direction follows: with the
arm on the right, driving +x sprays the row on the -y side of the alley and driving -x the row
on its +y side (with the arm on the left, the other way round). An alley with a side to spray on
both of its rows is driven in both directions. A pass driving -x sprays its row mirrored
(``x' = length - x``), so the simulator always drives +x.

The route (all at the vehicle's headland speed):

- a *turn* joins two passes that end and start at the same end of the block: the vehicle leaves
  the alley to the headland line (x = 0 at the start, the longest row's end at the far end),
  makes a quarter turn of ``turn_radius`` r, drives along the headland, and makes a second
  quarter turn into the next alley; when the alleys are less than 2 r apart the run between the
  quarter turns is driven backwards (a three-point turn). Its length is ``pi r + |dy - 2 r|``
  plus the straight runs between the rows' ends and the headland line.
- a *deadhead* joins passes at opposite ends: a turn into the next pass's alley, the alley driven
  empty, and a turn back into it.
- a *refill* replaces the turn or deadhead before a pass when the tank will not last it (the
  tank starts full; passes are independent, so the refills are placed after the simulation, from
  each pass's liquid): the vehicle drives to the station and back to the next pass's start,
  along the alleys and headlands (Manhattan distance), and refills for ``refill.time_s``.
- the *approach* from the station to the first pass and the *return* from the last pass to it,
  also Manhattan.

Order: the alleys are swept from one side of the block to the other (both sweeps are tried), and
inside each alley the order of its two passes is chosen, by dynamic programming, for the least
headland driving (approach and return included).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Literal

from vinespray.mission.block import SIDES, Block, Side
from vinespray.row.model import Row, make_segment

End = Literal["start", "far"]
LegKind = Literal["approach", "turn", "deadhead", "refill", "return"]
Point = tuple[float, float]
_ARC_POINTS = 9  # points per quarter turn in a leg's drawn path


@dataclass(frozen=True)
class Pass:
    """One side of one row, sprayed from its alley driving ``direction`` (+1: +x, -1: -x)."""

    row: str
    row_index: int
    side: Side
    alley: int
    direction: int
    y_m: float  # [m] the alley's y
    length_m: float  # [m] the row's length (both sides): a -x pass sprays x' = length - x
    canopy: Row = field(repr=False, compare=False)  # the side's canopy, block frame x

    @property
    def start(self) -> End:
        return "start" if self.direction > 0 else "far"

    @property
    def finish(self) -> End:
        return "far" if self.direction > 0 else "start"

    @property
    def x_start_m(self) -> float:
        return 0.0 if self.direction > 0 else self.length_m

    @property
    def x_end_m(self) -> float:
        return self.length_m if self.direction > 0 else 0.0

    @property
    def label(self) -> str:
        return f"{self.row}/{self.side}"

    def sim_row(self) -> Row:
        """The canopy as the robot meets it, driving +x from x = 0 (mirrored for a -x pass)."""
        if self.direction > 0:
            return self.canopy
        return mirror_row(self.canopy, length=self.length_m)


@dataclass(frozen=True)
class Leg:
    """Driving before pass ``before`` (``before == len(passes)``: the return to the station)."""

    kind: LegKind
    before: int
    distance_m: float  # [m]
    time_s: float  # [s] driving, plus the refill itself for a refill leg
    path: tuple[Point, ...] = field(repr=False)  # [m] block frame, for the map


def mirror_row(row: Row, *, length: float) -> Row:
    """``row`` seen driving -x: ``x' = length - x`` [m], segments in the new order."""
    segments = tuple(
        make_segment(length - seg.x[::-1], seg.lower[::-1], seg.upper[::-1], index=i)
        for i, seg in enumerate(reversed(row.segments))
    )
    return Row(segments=segments, name=row.name, source=row.source)


def block_passes(block: Block) -> list[Pass]:
    """Every side of every row that has a canopy, in row order, with its alley and direction."""
    out: list[Pass] = []
    arm_right = block.arm_side == "right"
    for row in block.rows:
        for side in SIDES:
            canopy = row.side(side)
            if canopy is None:
                continue
            # the left side faces +y: the row is on the -y side of the alley above it
            alley = row.index + 1 if side == "left" else row.index
            row_below_alley = side == "left"
            direction = 1 if row_below_alley == arm_right else -1
            out.append(
                Pass(
                    row=row.name,
                    row_index=row.index,
                    side=side,
                    alley=alley,
                    direction=direction,
                    y_m=block.alley_y(alley),
                    length_m=row.length_m,
                    canopy=canopy,
                )
            )
    return out


# ------------------------------------------------------------------------------------ driving


def _line_x(block: Block, end: End) -> float:
    """[m] x of the headland line at ``end``."""
    return 0.0 if end == "start" else block.length_m


def turn_length(block: Block, dy: float) -> float:
    """[m] a headland turn between alleys ``|dy|`` [m] apart: ``pi r + ||dy| - 2 r|``."""
    r = block.vehicle.turn_radius
    return math.pi * r + abs(abs(dy) - 2.0 * r)


def _turn_path(block: Block, end: End, y_from: float, y_to: float) -> list[Point]:
    """The turn at the headland line of ``end`` from alley ``y_from`` to ``y_to``."""
    r = block.vehicle.turn_radius
    x0 = _line_x(block, end)
    out = 1.0 if end == "far" else -1.0  # into the headland
    sy = 1.0 if y_to >= y_from else -1.0
    theta = [0.5 * math.pi * k / (_ARC_POINTS - 1) for k in range(_ARC_POINTS)]
    first = [(x0 + out * r * math.sin(t), y_from + sy * r * (1.0 - math.cos(t))) for t in theta]
    second = [(x0 + out * r * math.cos(t), y_to - sy * r * (1.0 - math.sin(t))) for t in theta]
    return first + second


def _same_end(block: Block, a: Pass, b: Pass) -> tuple[float, list[Point]]:
    end = a.finish
    x0 = _line_x(block, end)
    dist = abs(x0 - a.x_end_m) + turn_length(block, b.y_m - a.y_m) + abs(x0 - b.x_start_m)
    path = [(a.x_end_m, a.y_m), *_turn_path(block, end, a.y_m, b.y_m), (b.x_start_m, b.y_m)]
    return dist, path


def _deadhead(block: Block, a: Pass, b: Pass) -> tuple[float, list[Point]]:
    """From ``a``'s end into ``b``'s alley, along it empty, and turned back into it."""
    x_from, x_to = _line_x(block, a.finish), _line_x(block, b.start)
    dist = (
        abs(x_from - a.x_end_m)
        + turn_length(block, b.y_m - a.y_m)
        + abs(x_to - x_from)
        + turn_length(block, 0.0)
        + abs(x_to - b.x_start_m)
    )
    path = [
        (a.x_end_m, a.y_m),
        *_turn_path(block, a.finish, a.y_m, b.y_m),
        *_turn_path(block, b.start, b.y_m, b.y_m),
        (b.x_start_m, b.y_m),
    ]
    return dist, path


def transit(block: Block, a: Pass, b: Pass) -> tuple[LegKind, float, list[Point]]:
    """The kind, length [m] and path of the drive from the end of ``a`` to the start of ``b``."""
    if a.finish == b.start:
        return ("turn", *_same_end(block, a, b))
    return ("deadhead", *_deadhead(block, a, b))


def manhattan(p: Point, q: Point, *, x_first: bool = True) -> tuple[float, list[Point]]:
    """[m] from ``p`` to ``q`` along x (an alley) and along y (a headland), and that path:
    x first from an alley out to the headland, y first from the headland into an alley."""
    corner = (q[0], p[1]) if x_first else (p[0], q[1])
    return abs(q[0] - p[0]) + abs(q[1] - p[1]), [p, corner, q]


def _station(block: Block) -> Point:
    return (block.refill.x, block.refill.y)


# -------------------------------------------------------------------------------------- order


def plan(block: Block) -> list[Pass]:
    """The passes of ``block`` in the order they are driven (see the module docstring)."""
    by_alley: dict[int, list[Pass]] = {}
    for p in block_passes(block):
        by_alley.setdefault(p.alley, []).append(p)
    alleys = sorted(by_alley)
    best: tuple[float, list[Pass]] | None = None
    for sweep in (alleys, alleys[::-1]):
        found = _best_order(block, [by_alley[a] for a in sweep])
        if best is None or found[0] < best[0] - 1e-9:
            best = found
    return best[1] if best else []


def _best_order(block: Block, groups: list[list[Pass]]) -> tuple[float, list[Pass]]:
    """Least driving [m] over the orders of the passes inside each group (groups in order)."""
    station = _station(block)
    # state: the last pass's finish end -> (driving so far [m], order so far)
    states: dict[End | None, tuple[float, list[Pass]]] = {None: (0.0, [])}
    for group in groups:
        options = [group] if len(group) == 1 else [group, group[::-1]]
        nxt: dict[End | None, tuple[float, list[Pass]]] = {}
        for cost, order in states.values():
            for option in options:
                c = cost
                prev = order[-1] if order else None
                for p in option:
                    if prev is None:
                        c += manhattan(station, (p.x_start_m, p.y_m), x_first=False)[0]
                    else:
                        c += transit(block, prev, p)[1]
                    prev = p
                end = option[-1].finish
                if end not in nxt or c < nxt[end][0] - 1e-9:
                    nxt[end] = (c, [*order, *option])
        states = nxt
    finals = [
        (cost + manhattan((order[-1].x_end_m, order[-1].y_m), station)[0], order)
        for cost, order in states.values()
        if order
    ]
    return min(finals, key=lambda f: f[0]) if finals else (0.0, [])


# ------------------------------------------------------------------------- refills and route


def place_refills(liquid_l: list[float], *, tank_l: float) -> list[int]:
    """Indices of the passes before which the tank is refilled: the tank starts full, and is
    refilled before a pass whose liquid [L] is more than what is left (unless it is full)."""
    left = tank_l
    out = []
    for i, need in enumerate(liquid_l):
        if need > left + 1e-12 and left < tank_l:
            out.append(i)
            left = tank_l
        left -= need
    return out


def route(block: Block, passes: list[Pass], refills: list[int]) -> list[Leg]:
    """The legs of the route: approach, one leg before each later pass, return."""
    speed = block.vehicle.speed
    station = _station(block)
    legs: list[Leg] = []
    before_refill = set(refills)
    for i, p in enumerate(passes):
        start = (p.x_start_m, p.y_m)
        kind: LegKind
        if i == 0:
            kind = "approach"
            dist, path = manhattan(station, start, x_first=False)
        elif i in before_refill:
            prev = passes[i - 1]
            d1, path1 = manhattan((prev.x_end_m, prev.y_m), station)
            d2, path2 = manhattan(station, start, x_first=False)
            kind, dist, path = "refill", d1 + d2, path1 + path2[1:]
        else:
            kind, dist, path = transit(block, passes[i - 1], p)
        extra = block.refill.time_s if kind == "refill" else 0.0
        legs.append(Leg(kind, i, dist, dist / speed + extra, tuple(path)))
    if passes:
        last = passes[-1]
        dist, path = manhattan((last.x_end_m, last.y_m), station)
        legs.append(Leg("return", len(passes), dist, dist / speed, tuple(path)))
    return legs


def totals(
    block: Block, passes: list[Pass], legs: list[Leg], *, time_s: list[float], liquid_l: list[float]
) -> dict[str, float]:
    """The mission's totals from each pass's time [s] and liquid [L] and the route's legs:
    ``time_s = spray_time_s + turn_time_s + refill_time_s + transit_time_s`` (turns include
    deadheads; transit is the approach and the return). ``l_per_ha_lwa``: litres per hectare of
    leaf wall area, the foliage area of every sprayed side."""

    def leg_time(*kinds: str) -> float:
        return float(sum(leg.time_s for leg in legs if leg.kind in kinds))

    spray = float(sum(time_s))
    turn = leg_time("turn", "deadhead")
    refill = leg_time("refill")
    transit_s = leg_time("approach", "return")
    liquid = float(sum(liquid_l))
    lwa_m2 = float(sum(p.canopy.foliage_area for p in passes))
    return {
        "time_s": spray + turn + refill + transit_s,
        "spray_time_s": spray,
        "turn_time_s": turn,
        "refill_time_s": refill,
        "transit_time_s": transit_s,
        "liquid_l": liquid,
        "refills": sum(1 for leg in legs if leg.kind == "refill"),
        "headland_m": float(sum(leg.distance_m for leg in legs)),
        "leaf_wall_area_m2": lwa_m2,
        "l_per_ha_lwa": liquid / (lwa_m2 / 1e4) if lwa_m2 > 0 else 0.0,
    }

"""The order of cells and lanes: the greedy default visits every cell once, nearest first, and
any other strategy swapped in still makes a valid plan."""

from __future__ import annotations

import math

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from planner import GreedyOrder, Route, Visit, local_polygon, plan_mission
from planner.headland import LaneEnds
from planner.lanes import Layout, Point
from protocol.potentials import LinePotential
from tests.helpers.plans import check_plan, crop

# a hole in the middle: cells below, beside (two) and above it
HOLED = local_polygon(
    [(0, 0), (120, 0), (120, 80), (0, 80)], holes=[[(50, 30), (70, 30), (70, 50), (50, 50)]]
)


class CellsInIndexOrder:
    """Another strategy: the cells as the layout numbers them, each from its first lane, along
    the rows."""

    def __init__(self) -> None:
        self.calls = 0

    def __call__(self, layout: Layout, ends: LaneEnds, start: Point) -> Route:
        self.calls += 1
        return Route([Visit(ci) for ci in range(len(layout.cells))])


@settings(max_examples=6, deadline=None)
@given(direction=st.floats(0, 180))
def test_the_greedy_order_visits_every_cell_once_nearest_first(direction: float) -> None:
    seen: list[tuple[Layout, LaneEnds, Point, Route]] = []

    def greedy(layout: Layout, ends: LaneEnds, start: Point) -> Route:
        route = GreedyOrder()(layout, ends, start)
        seen.append((layout, ends, start, route))
        return route

    plan = plan_mission(HOLED, crop(direction=direction, spacing=1.0), order=greedy)
    ((lay, ends, start, route),) = seen
    assert sorted(v.cell for v in route.visits) == list(range(len(lay.cells)))
    assert len(lay.cells) >= 3
    # the first cell is entered at the way on nearest the start of those reachable through
    # the headland (the ends by the hole open onto its own ring of headland)
    ways_on = [
        ends.of(lanes[k], forward=fwd)[0]
        for lanes in (c.lanes for c in lay.cells)
        for k in (0, -1)
        for fwd in (True, False)
    ]
    reachable = [p for p in ways_on if ends.joined(start, p)]
    assert 0 < len(reachable) < len(ways_on)
    lane, fwd = route.visits[0].lanes(lay)[0]
    d = math.dist(start, ends.of(lane, forward=fwd)[0])
    assert d == pytest.approx(min(math.dist(start, p) for p in reachable))
    assert plan.mission.stats.transitions == len(lay.cells)


def test_a_visit_drives_its_cell_as_a_snake() -> None:
    lay = plan_mission(HOLED, crop(direction=90.0, spacing=1.0)).layout
    cell = max(lay.cells, key=lambda c: len(c.lanes))
    forward = Visit(cell.index).lanes(lay)
    assert [lane for lane, _ in forward] == cell.lanes
    assert [fwd for _, fwd in forward] == [k % 2 == 0 for k in range(len(cell.lanes))]
    back = Visit(cell.index, reversed=True, forward=False).lanes(lay)
    assert [lane for lane, _ in back] == cell.lanes[::-1]
    assert [fwd for _, fwd in back] == [k % 2 == 1 for k in range(len(cell.lanes))]


def test_a_strategy_swapped_in_still_makes_a_valid_plan() -> None:
    other = CellsInIndexOrder()
    plan = plan_mission(HOLED, crop(direction=90.0, spacing=1.0), order=other)
    greedy = plan_mission(HOLED, crop(direction=90.0, spacing=1.0))
    assert other.calls == 1
    stats = check_plan(plan)
    assert stats.cells == greedy.mission.stats.cells and stats.lanes == greedy.mission.stats.lanes
    assert stats.coverage == pytest.approx(greedy.mission.stats.coverage)
    # the greedy order reaches each next cell through the headland; this one cannot always
    assert stats.wheel_crossings_in_crop > greedy.mission.stats.wheel_crossings_in_crop == 0
    # driven in the other order: the lanes come cell by cell, in index order, as snakes
    lay = plan.layout
    driven = [
        lay.frame.across(pot.origin.x, pot.origin.y)
        for pot in (leg.potential for leg in plan.mission.legs)
        if isinstance(pot, LinePotential)
    ]
    want = [lane.across for ci in range(len(lay.cells)) for lane, _ in Visit(ci).lanes(lay)]
    assert driven == pytest.approx(want)
    assert plan.mission.mission_id != greedy.mission.mission_id


def test_a_route_that_misses_or_repeats_a_cell_is_refused() -> None:
    def skips(layout: Layout, ends: LaneEnds, start: Point) -> Route:
        return Route([Visit(0), Visit(0)])

    with pytest.raises(ValueError, match=r"each of the \d+ cells once, not \[0, 0\]"):
        plan_mission(HOLED, crop(direction=90.0, spacing=1.0), order=skips)

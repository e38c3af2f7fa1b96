"""The order of cells and lanes: the greedy order visits every cell once nearest first, the
fastest order is exact where it is small and never slower than the greedy one, any other
strategy swapped in still makes a valid plan, and a sampling route drives its lanes only."""

from __future__ import annotations

import dataclasses
import itertools
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from planner import (
    FastestOrder,
    GreedyOrder,
    LaneVisit,
    Order,
    Plan,
    Route,
    Task,
    Visit,
    local_polygon,
    plan_mission,
    read_field,
)
from planner.lanes import Layout
from planner.order import held_karp
from protocol.plan import PlanOptions, SamplingSpec
from protocol.potentials import LinePotential
from tests.helpers.golden import FIELDS
from tests.helpers.plans import check_plan, crop

# a hole in the middle: cells below, beside (two) and above it
HOLED = local_polygon(
    [(0, 0), (120, 0), (120, 80), (0, 80)], holes=[[(50, 30), (70, 30), (70, 50), (50, 50)]]
)
COVERAGE = PlanOptions(mode="coverage")


class CellsInIndexOrder:
    """Another strategy: the cells as the layout numbers them, each from its first lane, along
    the rows."""

    def __init__(self) -> None:
        self.calls = 0

    def __call__(self, task: Task) -> Route:
        self.calls += 1
        return Route([Visit(ci) for ci in range(len(task.layout.cells))])


@settings(max_examples=6, deadline=None)
@given(direction=st.floats(0, 180))
def test_the_greedy_order_visits_every_cell_once_nearest_first(direction: float) -> None:
    seen: list[tuple[Task, Route]] = []

    def greedy(task: Task) -> Route:
        route = GreedyOrder()(task)
        seen.append((task, route))
        return route

    plan = plan_mission(HOLED, crop(direction=direction, spacing=1.0), order=greedy)
    ((task, route),) = seen
    lay, ends, start = task.layout, task.ends, task.start
    assert task.lanes is None  # coverage: no samples asked for
    assert sorted(v.cell for v in route.visits if isinstance(v, Visit)) == list(
        range(len(lay.cells))
    )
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
    fastest = plan_mission(HOLED, crop(direction=90.0, spacing=1.0))
    assert other.calls == 1
    stats = check_plan(plan)
    assert stats.cells == fastest.mission.stats.cells
    assert stats.lanes == fastest.mission.stats.lanes
    assert stats.coverage == pytest.approx(fastest.mission.stats.coverage)
    assert stats.estimated_time_s > fastest.mission.stats.estimated_time_s
    # driven in the other order: the lanes come cell by cell, in index order, as snakes
    lay = plan.layout
    driven = [
        lay.frame.across(pot.origin.x, pot.origin.y)
        for pot in (leg.potential for leg in plan.mission.legs)
        if isinstance(pot, LinePotential)
    ]
    want = [lane.across for ci in range(len(lay.cells)) for lane, _ in Visit(ci).lanes(lay)]
    assert driven == pytest.approx(want)
    assert plan.mission.mission_id != fastest.mission.mission_id


def test_a_route_that_misses_or_repeats_a_cell_is_refused() -> None:
    def skips(task: Task) -> Route:
        return Route([Visit(0), Visit(0)])

    with pytest.raises(ValueError, match=r"each of the \d+ cells once, not \[0, 0\]"):
        plan_mission(HOLED, crop(direction=90.0, spacing=1.0), order=skips)

    def misses(task: Task) -> Route:
        assert task.lanes is not None
        return Route([LaneVisit(li) for li in task.lanes[1:]])

    with pytest.raises(ValueError, match="every lane with samples"):
        plan_mission(HOLED, crop(direction=90.0), sampling=SamplingSpec(), order=misses)


def _brute_force(first: np.ndarray, between: np.ndarray, item: list[int], items: int) -> float:
    by_item = [[k for k, i in enumerate(item) if i == it] for it in range(items)]
    best = math.inf
    for perm in itertools.permutations(range(items)):
        for pick in itertools.product(*(by_item[i] for i in perm)):
            cost = first[pick[0]] + sum(between[a, b] for a, b in itertools.pairwise(pick))
            best = min(best, cost)
    return best


@settings(max_examples=20, deadline=None)
@given(items=st.integers(1, 5), variants=st.sampled_from([2, 4]), seed=st.integers(0, 10**6))
def test_held_karp_finds_the_cheapest_route(items: int, variants: int, seed: int) -> None:
    rng = np.random.default_rng(seed)
    item = [i for i in range(items) for _ in range(variants)]
    first = rng.uniform(0, 100, len(item))
    between = rng.uniform(0, 100, (len(item), len(item)))
    order = held_karp(first, between, item, items)
    assert sorted(item[k] for k in order) == list(range(items))  # each item once
    cost = first[order[0]] + sum(between[a, b] for a, b in itertools.pairwise(order))
    assert cost == pytest.approx(_brute_force(first, between, item, items))


def _sampled(order: Order) -> Plan:
    spec = SamplingSpec(spacing_m=10.0, every_lanes=8)
    return plan_mission(HOLED, crop(direction=90.0, spacing=1.0), sampling=spec, order=order)


@pytest.mark.parametrize("exact_up_to", [0, 12])
def test_the_fastest_sampling_route_drives_only_sampled_lanes_and_beats_the_greedy(
    exact_up_to: int,
) -> None:
    """Both solvers (OR-tools with exact_up_to 0): every sampled lane once, end to end,
    through the headland and the ring around the hole only, no slower than nearest first."""
    fast = _sampled(FastestOrder(exact_up_to=exact_up_to))
    greedy = _sampled(GreedyOrder())
    stats = check_plan(fast)
    assert stats.mode == "sampling" and stats.wheel_crossings_in_crop == 0
    sampled = {s.lane for s in fast.samples}
    lay: Layout = fast.layout
    driven = [
        lay.frame.across(p.origin.x, p.origin.y)
        for p in (leg.potential for leg in fast.mission.legs)
        if isinstance(p, LinePotential)
    ]
    assert {round(lay.lanes[li].across, 6) for li in sampled} <= {round(c, 6) for c in driven}
    assert stats.lanes_driven is not None
    assert len(sampled) <= stats.lanes_driven < stats.lanes / 4
    assert stats.estimated_time_s <= greedy.mission.stats.estimated_time_s + 1e-6


def test_the_fastest_order_is_reproducible() -> None:
    a = _sampled(FastestOrder(exact_up_to=0))
    b = _sampled(FastestOrder(exact_up_to=0))
    assert a.mission.mission_id == b.mission.mission_id


def test_coverage_drives_every_lane_in_either_order() -> None:
    fast = plan_mission(HOLED, crop(direction=90.0, spacing=1.0), options=COVERAGE)
    greedy = plan_mission(
        HOLED, crop(direction=90.0, spacing=1.0), options=COVERAGE, order=GreedyOrder()
    )
    for plan in (fast, greedy):
        stats = check_plan(plan)
        assert stats.lanes_driven == stats.lanes and stats.coverage > 0.99
    assert fast.mission.stats.estimated_time_s <= greedy.mission.stats.estimated_time_s + 1e-6


def test_a_ring_entered_once_is_left_by_another_lane_not_across_the_crop() -> None:
    """One sampled lane piece ends at the ring around each of two holes: the route can end in
    one, but to get out of the other without crossing rows the fastest route drives an
    unsampled piece from that ring back (a connector)."""
    seen: list[Task] = []

    def capture(task: Task) -> Route:
        seen.append(task)
        return GreedyOrder()(task)

    two_holes = local_polygon(
        [(0, 0), (160, 0), (160, 80), (0, 80)],
        holes=[
            [(40, 30), (60, 30), (60, 50), (40, 50)],
            [(100, 30), (120, 30), (120, 50), (100, 50)],
        ],
    )
    plan_mission(
        two_holes, crop(direction=90.0, spacing=1.0), sampling=SamplingSpec(), order=capture
    )
    task = seen[0]
    lay, ends = task.layout, task.ends
    zones = [tuple(ends.zone(p) for p in ends.of(lane, forward=True)) for lane in lay.lanes]
    outer = ends.zone(task.start)
    rings = sorted({z for pair in zones for z in pair if z is not None and z != outer})
    assert len(rings) == 2
    to_ring = [next(li for li, pair in enumerate(zones) if set(pair) == {outer, r}) for r in rings]
    far = [li for li, (a, b) in enumerate(zones) if a == b == outer][:3]
    odd = dataclasses.replace(task, lanes=tuple(sorted([*far, *to_ring])))

    def moves_through_headland(route: Route) -> list[bool]:
        pos, out = task.start, []
        for visit in route.visits:
            for lane, fwd in visit.lanes(lay):
                on, off = ends.of(lane, forward=fwd)
                out.append(ends.joined(pos, on))
                pos = off
        return out

    fast = FastestOrder()(odd)
    assert odd.lanes is not None
    fast.check(lay, odd.lanes)
    assert all(moves_through_headland(fast))
    assert len(fast.driven(lay)) > len(odd.lanes)  # a connector or two
    assert not all(moves_through_headland(GreedyOrder()(odd)))


def test_over_its_largest_problem_the_fastest_order_drives_nearest_first() -> None:
    seen: list[Task] = []

    def capture(task: Task) -> Route:
        seen.append(task)
        return GreedyOrder()(task)

    fld = read_field(FIELDS / "nl_field_188.wkt")
    plan_mission(fld, crop(direction=30.0), sampling=SamplingSpec(), order=capture)
    (task,) = seen
    assert task.lanes is not None and len(task.lanes) > 2
    assert FastestOrder()(task) != GreedyOrder()(task)  # 4 % faster (bench.ordering)
    assert FastestOrder(largest=2)(task) == GreedyOrder()(task)

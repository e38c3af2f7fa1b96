"""The order in which cells and lanes are driven: a replaceable strategy.

An `Order` takes the layout, the lanes' ends and where the vehicle sets off, and returns a
`Route`: each cell once, driven as a snake from one of its end lanes, the first lane along the
rows or against them (the vehicle keeps one body heading, the sowing direction, all mission
long: a 4WS vehicle drives a lane forwards or backwards and never turns round).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Protocol

from planner.headland import LaneEnds
from planner.lanes import Lane, Layout, Point

# added to the distance to a cell reachable only across the crop: the last resort
_ACROSS_THE_CROP_M = 1e6


@dataclass(frozen=True)
class Visit:
    """One cell driven as a snake: from its last lane to its first when `reversed`, the first
    lane driven along the rows (+u) when `forward`, each next one the other way."""

    cell: int
    reversed: bool = False
    forward: bool = True

    def lanes(self, layout: Layout) -> list[tuple[Lane, bool]]:
        """The cell's lanes in driving order, each with whether it is driven along the rows."""
        lanes = layout.cells[self.cell].lanes
        ordered = lanes[::-1] if self.reversed else lanes
        return [(lane, self.forward == (k % 2 == 0)) for k, lane in enumerate(ordered)]


@dataclass(frozen=True)
class Route:
    """The cells in the order they are driven."""

    visits: list[Visit]

    def check(self, layout: Layout) -> None:
        """ValueError unless every cell of `layout` is visited exactly once."""
        cells = sorted(v.cell for v in self.visits)
        if cells != list(range(len(layout.cells))):
            raise ValueError(
                f"a route must visit each of the {len(layout.cells)} cells once, not {cells}"
            )


class Order(Protocol):
    """A strategy for the order of cells and lanes."""

    def __call__(self, layout: Layout, ends: LaneEnds, start: Point) -> Route: ...


@dataclass(frozen=True)
class GreedyOrder:
    """Nearest first: from where the vehicle is, the cell whose way on (either end lane,
    either direction) is nearest, preferring those it reaches through the headland."""

    def __call__(self, layout: Layout, ends: LaneEnds, start: Point) -> Route:
        todo = list(range(len(layout.cells)))
        visits: list[Visit] = []
        pos = start
        while todo:
            best: tuple[float, Visit] | None = None
            for ci in todo:
                lanes = layout.cells[ci].lanes
                for rev in (False, True):
                    first = lanes[-1] if rev else lanes[0]
                    for fwd in (True, False):
                        go, _ = ends.of(first, forward=fwd)
                        d = math.dist(pos, go)
                        if not ends.joined(pos, go):
                            d += _ACROSS_THE_CROP_M
                        if best is None or d < best[0]:
                            best = (d, Visit(ci, rev, fwd))
            assert best is not None
            visit = best[1]
            todo.remove(visit.cell)
            visits.append(visit)
            last, forward = visit.lanes(layout)[-1]
            _, pos = ends.of(last, forward=forward)
        return Route(visits)

"""The order in which cells and lanes are driven: a replaceable strategy.

An `Order` takes a `Task` (the layout, the lanes' ends, where the vehicle sets off, and which
lanes it must drive) and returns a `Route`. In coverage every cell is driven once as a snake
from one of its end lanes (`Visit`); in sampling every lane that holds samples is driven once
end to end (`LaneVisit`), and other lanes only where they are the way out of a part of the
headland the vehicle would otherwise be shut in (a ring around a hole). The vehicle keeps one
body heading, the sowing direction, all mission long: a 4WS vehicle drives a lane forwards or
backwards and never turns round, so each visit is also a choice of the end it starts from.

`GreedyOrder` goes to the nearest way on; `FastestOrder` minimises the estimated time of the
whole route: exactly (Held-Karp) for a dozen visits or fewer, else with OR-tools' routing
library under a solution limit, so the same field gives the same plan on any machine.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Literal, Protocol

import numpy as np

from planner.headland import LaneEnds
from planner.lanes import Lane, Layout, Point
from planner.timing import TimeModel

# added to a move's cost when it can only go across the crop: the last resort [s]
ACROSS_THE_CROP_S = 1e6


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
class LaneVisit:
    """One lane piece (its position in `layout.lanes`) driven end to end, along the rows when
    `forward`."""

    lane: int
    forward: bool = True

    def lanes(self, layout: Layout) -> list[tuple[Lane, bool]]:
        return [(layout.lanes[self.lane], self.forward)]


@dataclass(frozen=True)
class Route:
    """The visits in the order they are driven."""

    visits: Sequence[Visit | LaneVisit]

    def driven(self, layout: Layout) -> list[int]:
        """The positions (in `layout.lanes`) of the lanes driven, in order."""
        return [layout.position(lane) for v in self.visits for lane, _ in v.lanes(layout)]

    def moves(self, layout: Layout) -> list[Literal["turn", "transition"]]:
        """The kind of the move onto each lane driven: a turn from the lane before in the same
        cell, a transition into another cell (or onto the first lane)."""
        out: list[Literal["turn", "transition"]] = []
        cell = None
        for v in self.visits:
            for lane, _ in v.lanes(layout):
                out.append("turn" if lane.cell == cell else "transition")
                cell = lane.cell
        return out

    def check(self, layout: Layout, lanes: Sequence[int] | None = None) -> None:
        """ValueError unless the route drives what was asked: with `lanes` (sampling) each of
        them, and no lane twice; without (coverage) each cell of `layout` exactly once."""
        if lanes is None:
            cells = sorted(v.cell if isinstance(v, Visit) else -1 for v in self.visits)
            if cells != list(range(len(layout.cells))):
                raise ValueError(
                    f"a route must visit each of the {len(layout.cells)} cells once, not {cells}"
                )
            return
        driven = self.driven(layout)
        if len(set(driven)) != len(driven):
            raise ValueError("a route must not drive a lane twice")
        missed = sorted(set(lanes) - set(driven))
        if missed:
            raise ValueError(f"a route must drive every lane with samples; it misses {missed}")


@dataclass(frozen=True)
class Task:
    """What an order is asked: drive `lanes` (positions in `layout.lanes`; None: every cell,
    coverage) from `start`, moves costed by `times`."""

    layout: Layout
    ends: LaneEnds
    start: Point
    lanes: tuple[int, ...] | None
    times: TimeModel
    # where the samples are along each lane (by position in `layout.lanes`): a lane's legs stop
    # at each, so its time depends on the end it is driven from
    stops: Mapping[int, Sequence[float]] = field(default_factory=dict)
    _lane_s: dict[tuple[int, bool], float] = field(default_factory=dict, compare=False, repr=False)

    def lane_s(self, lane: Lane, forward: bool) -> float:
        """How long driving `lane` takes from its way on to its way off, begun at rest."""
        key = (self.layout.position(lane), forward)
        if key not in self._lane_s:  # asked for again and again by the search
            self._lane_s[key] = self._time_lane(lane, forward)
        return self._lane_s[key]

    def _time_lane(self, lane: Lane, forward: bool) -> float:
        fr = self.layout.frame
        on, off = self.ends.of(lane, forward=forward)
        a, b = fr.along(*on), fr.along(*off)
        at = sorted(self.stops.get(self.layout.position(lane), ()), reverse=not forward)
        total, pos, rest = 0.0, a, True
        for x in at:
            total += self.times.leg_s("lane", abs(x - pos), stops=True, from_rest=rest)
            pos, rest = x, True
        return total + self.times.leg_s("lane", abs(b - pos), stops=False, from_rest=rest)


class Order(Protocol):
    """A strategy for the order of cells and lanes."""

    def __call__(self, task: Task) -> Route: ...


# --- the choices: each visit's ways of being driven ----------------------------------------


@dataclass
class _Choices:
    """Every way of driving each item (a cell or a lane): where it is got on and off and how
    long it takes, flattened: variant k drives item `item[k]` as `visit[k]`."""

    visit: list[Visit | LaneVisit] = field(default_factory=list)
    item: list[int] = field(default_factory=list)
    on: list[Point] = field(default_factory=list)
    off: list[Point] = field(default_factory=list)
    inner_s: list[float] = field(default_factory=list)
    required: list[bool] = field(default_factory=list)  # per item

    def add(self, options: list[Visit | LaneVisit], task: Task, *, required: bool) -> None:
        item = len(self.required)
        self.required.append(required)
        for v in options:
            lanes = v.lanes(task.layout)
            self.visit.append(v)
            self.item.append(item)
            self.on.append(task.ends.of(lanes[0][0], forward=lanes[0][1])[0])
            self.off.append(task.ends.of(lanes[-1][0], forward=lanes[-1][1])[1])
            self.inner_s.append(sum(task.lane_s(lane, fwd) for lane, fwd in lanes))

    @property
    def items(self) -> int:
        return len(self.required)


def _cell_options(ci: int) -> list[Visit | LaneVisit]:
    return [Visit(ci, rev, fwd) for rev in (False, True) for fwd in (True, False)]


def _lane_options(li: int) -> list[Visit | LaneVisit]:
    return [LaneVisit(li, True), LaneVisit(li, False)]


def _choices(task: Task, connectors: Sequence[int] = ()) -> _Choices:
    ch = _Choices()
    if task.lanes is None:
        for ci in range(len(task.layout.cells)):
            ch.add(_cell_options(ci), task, required=True)
        return ch
    for li in task.lanes:
        ch.add(_lane_options(li), task, required=True)
    for li in connectors:
        ch.add(_lane_options(li), task, required=False)
    return ch


# at most this many unsampled lanes offered as the way between two parts of the headland
_CONNECTORS_PER_LINK = 3


def _connectors(task: Task) -> list[int]:
    """Unsampled lanes that join two parts of the headland (a ring around a hole and the outer
    headland), the shortest few per pair of parts that the sampled lanes reach: the way out of
    a ring entered by an odd number of sampled lanes."""
    assert task.lanes is not None
    lanes = task.layout.lanes
    on_off = np.array([task.ends.of(lane, forward=True) for lane in lanes]).reshape(-1, 2)
    zone = task.ends.headland.zones(on_off).reshape(-1, 2)
    wanted = {int(z) for li in task.lanes for z in zone[li]}
    if len(wanted) < 2:
        return []
    sampled = set(task.lanes)
    by_link: dict[tuple[int, int], list[tuple[float, int]]] = {}
    for li, (za, zb) in enumerate(zone.tolist()):
        if li in sampled or za == zb or za not in wanted or zb not in wanted:
            continue
        by_link.setdefault((min(za, zb), max(za, zb)), []).append((lanes[li].length, li))
    out: list[int] = []
    for key in sorted(by_link):
        out.extend(li for _, li in sorted(by_link[key])[:_CONNECTORS_PER_LINK])
    return out


def _costs(task: Task, ch: _Choices) -> tuple[np.ndarray, np.ndarray]:
    """(from the start to each variant, from each variant to each) [s]: the move through the
    headland (or, where there is none, across the crop at ACROSS_THE_CROP_S more, and more
    the more rows it crosses), then the variant itself."""
    n = len(ch.visit)
    pts = np.array([task.start, *ch.on, *ch.off], dtype=float).reshape(-1, 2)
    length, joined = task.ends.headland.transits(pts)
    move = task.times.transits_s(length)
    across = pts @ np.array(task.layout.frame.n)
    rows_crossed = np.abs(across[:, None] - across[None, :])  # [m] of rows, not their count
    move = np.where(joined, move, move + ACROSS_THE_CROP_S * (1.0 + rows_crossed))
    inner = np.array(ch.inner_s)
    on = slice(1, 1 + n)
    off = slice(1 + n, 1 + 2 * n)
    first = move[0, on] + inner
    between = move[off, on] + inner[None, :]
    return first, between


# --- strategies -----------------------------------------------------------------------------


@dataclass(frozen=True)
class GreedyOrder:
    """Nearest first: from where the vehicle is, the visit whose way on is nearest, preferring
    those it reaches through the headland."""

    def __call__(self, task: Task) -> Route:
        ch = _choices(task)
        todo = set(range(ch.items))
        visits: list[Visit | LaneVisit] = []
        pos = task.start
        while todo:
            best: tuple[float, int] | None = None
            for k, item in enumerate(ch.item):
                if item not in todo:
                    continue
                d = math.dist(pos, ch.on[k])
                if not task.ends.joined(pos, ch.on[k]):
                    d += ACROSS_THE_CROP_S
                if best is None or d < best[0]:
                    best = (d, k)
            assert best is not None
            k = best[1]
            todo.discard(ch.item[k])
            visits.append(ch.visit[k])
            pos = ch.off[k]
        return Route(visits)


@dataclass(frozen=True)
class FastestOrder:
    """The route of least estimated time (each move through the headland and each visit's
    own time, from `Task.times`): exact by Held-Karp for at most `exact_up_to` visits, else
    OR-tools' routing: the cheapest-arc start improved by local search (moves, swaps, 2-opt,
    a visit's other way round) for at most `descent` improving moves (on the 50 ha U-field's
    59 lanes 30 come within 0.01 % of the local optimum in a fifth of the time), then by
    `improve` solutions of guided local search (0: none; about 4 ms each for 40 lanes), or
    `rescue` of them when the local optimum still has to cross the crop (unsampled lanes are
    offered then as ways out of a ring of headland round a hole, and the descent does not
    always take them). Both stop at a solution count, not at a wall time, so the same task
    gives the same route on any machine; `time_limit_s` only caps a pathological case. Over
    `largest` visits (the costs are a square matrix, their shortest paths cubic) it drives
    them nearest first."""

    exact_up_to: int = 12
    descent: int = 30  # improving moves at most, the local search's bound
    improve: int = 0
    rescue: int = 40  # guided solutions when the descent still crosses the crop
    # far beyond what the solution limits take (a second on a loaded machine): a route must
    # not depend on the machine's speed
    time_limit_s: float = 10.0
    largest: int = 300

    def __call__(self, task: Task) -> Route:
        if len(task.layout.cells if task.lanes is None else task.lanes) > self.largest:
            return GreedyOrder()(task)
        best: tuple[float, list[Visit | LaneVisit]] | None = None
        within: dict[Visit | LaneVisit, float] = {}
        # connectors only where the sampled lanes alone would have to cross the crop
        extra = _connectors(task) if task.lanes is not None else []
        for connectors in ([], extra):
            ch = _choices(task, connectors)
            if ch.items == 0:
                return Route([])
            first, between = _costs(task, ch)
            if ch.items <= self.exact_up_to and all(ch.required):
                order = held_karp(first, between, ch.item, ch.items)
            else:
                order = self._routing(first, between, ch, self.improve)
                # and from nearest first, when that is the cheaper start
                seed = _greedy(first, between, ch)
                if _route_cost(first, between, seed) < _route_cost(first, between, order):
                    order = self._routing(first, between, ch, self.improve, seed)
                if connectors and _route_cost(first, between, order) >= ACROSS_THE_CROP_S:
                    # the descent kept a move across the crop: search on, past local optima
                    order = self._routing(first, between, ch, max(self.improve, self.rescue))
            # nearest first as a floor, both timed on their real ways through the headland (the
            # costs above are the search's estimates): never worse than the greedy route
            near = _greedy(first, between, ch)
            searched = [order]
            # nearest first by the costs, unless it crosses the crop where the search does not
            if (
                not _route_cost(first, between, order)
                < ACROSS_THE_CROP_S
                <= _route_cost(first, between, near)
            ):
                searched.append(near)
            candidates = [[ch.visit[k] for k in ks] for ks in searched]
            candidates.append(list(GreedyOrder()(task).visits))
            for i, visits in enumerate(candidates):
                if visits in candidates[:i]:
                    continue
                cost = _route_time(task, visits, within)
                if best is None or cost < best[0] - 1e-9:
                    best = (cost, visits)
            assert best is not None
            if best[0] < ACROSS_THE_CROP_S or not extra:
                break
        assert best is not None
        return Route(best[1])

    def _routing(
        self,
        first: np.ndarray,
        between: np.ndarray,
        ch: _Choices,
        improve: int,
        start: Sequence[int] = (),
    ) -> list[int]:
        """OR-tools' route over the variants; from `start` (variant indices) when it is
        given, a route the search then only improves on, else from the cheapest arc."""
        from ortools.constraint_solver import pywrapcp, routing_enums_pb2

        n = len(ch.visit)
        # integer costs [0.01 s]; node 0 is the start, ending anywhere costs nothing
        cost = np.zeros((n + 1, n + 1), dtype=np.int64)
        cost[0, 1:] = np.rint(first * 100.0)
        cost[1:, 1:] = np.rint(between * 100.0)
        manager = pywrapcp.RoutingIndexManager(n + 1, 1, 0)
        model = pywrapcp.RoutingModel(manager)
        # a matrix, not a Python callback: the search reads it without calling back
        model.SetArcCostEvaluatorOfAllVehicles(model.RegisterTransitMatrix(cost.tolist()))
        by_item: dict[int, list[int]] = {}
        for k, item in enumerate(ch.item):
            by_item.setdefault(item, []).append(manager.NodeToIndex(k + 1))
        for item, nodes in by_item.items():
            if ch.required[item]:
                model.AddDisjunction(nodes)  # exactly one way of driving it
            else:
                model.AddDisjunction(nodes, 0)  # a connector: free to leave out
        params = pywrapcp.DefaultRoutingSearchParameters()
        params.first_solution_strategy = routing_enums_pb2.FirstSolutionStrategy.PATH_CHEAPEST_ARC
        meta = routing_enums_pb2.LocalSearchMetaheuristic
        if improve > 0:
            params.local_search_metaheuristic = meta.GUIDED_LOCAL_SEARCH
            params.solution_limit = improve
        else:
            params.local_search_metaheuristic = meta.GREEDY_DESCENT
            params.solution_limit = self.descent
        params.time_limit.FromMilliseconds(round(self.time_limit_s * 1000))
        if start:
            model.CloseModelWithParameters(params)
            seed = model.ReadAssignmentFromRoutes(
                [[manager.NodeToIndex(k + 1) for k in start]], True
            )
            sol = model.SolveFromAssignmentWithParameters(seed, params)
        else:
            sol = model.SolveWithParameters(params)
        if sol is None:
            raise RuntimeError("OR-tools found no route")  # cannot happen: every arc is allowed
        out = []
        idx = sol.Value(model.NextVar(model.Start(0)))
        while not model.IsEnd(idx):
            out.append(manager.IndexToNode(idx) - 1)
            idx = sol.Value(model.NextVar(idx))
        return out


def _route_time(
    task: Task, visits: Sequence[Visit | LaneVisit], within: dict[Visit | LaneVisit, float]
) -> float:
    """The estimated time of driving `visits` [s]: each move on the headland's own route
    (its corners passed, at rest at its end; ACROSS_THE_CROP_S more for one across the crop)
    and each lane with its stops. `within`: each visit's own time (its lanes and the turns
    between them), kept across the routes compared."""
    todo = [v for v in dict.fromkeys(visits) if v not in within]
    for v in todo:
        lanes = v.lanes(task.layout)
        on_off = [task.ends.of(lane, forward=fwd) for lane, fwd in lanes]
        turns = [(off, on) for (_, off), (on, _) in itertools.pairwise(on_off)]
        within[v] = _moves_s(task, turns) + sum(task.lane_s(lane, fwd) for lane, fwd in lanes)
    ways = [v.lanes(task.layout) for v in visits]
    ons = [task.ends.of(w[0][0], forward=w[0][1])[0] for w in ways]
    offs = [task.ends.of(w[-1][0], forward=w[-1][1])[1] for w in ways]
    moves = list(zip([task.start, *offs[:-1]], ons, strict=True))
    return _moves_s(task, moves) + sum(within[v] for v in visits)


def _moves_s(task: Task, moves: list[tuple[Point, Point]]) -> float:
    if not moves:
        return 0.0
    total = 0.0
    fr = task.layout.frame
    headland = task.ends.headland
    # which part of the headland each end opens onto, all at once (a point at a time is
    # most of a big field's ordering time)
    ends = np.array(moves, dtype=float).reshape(-1, 4)
    joined = headland.zones(ends[:, :2]) == headland.zones(ends[:, 2:])
    for (a, b), way, through in zip(moves, headland.routes(moves), joined, strict=True):
        for k in range(1, len(way)):
            last = k == len(way) - 1
            total += task.times.leg_s("turn", math.dist(way[k - 1], way[k]), stops=last,
                                      from_rest=False)  # fmt: skip
        if not through:  # as `_costs` weighs it
            total += ACROSS_THE_CROP_S * (1.0 + abs(fr.across(*a) - fr.across(*b)))
    return total


def _route_cost(first: np.ndarray, between: np.ndarray, ks: Sequence[int]) -> float:
    if not ks:
        return 0.0
    total = float(first[ks[0]])
    for a, b in itertools.pairwise(ks):
        total += float(between[a, b])
    return total


def _greedy(first: np.ndarray, between: np.ndarray, ch: _Choices) -> list[int]:
    """Cheapest next first, over the required items only."""
    todo = {i for i in range(ch.items) if ch.required[i]}
    item = np.array(ch.item)
    out: list[int] = []
    cost = first
    while todo:
        allowed = np.isin(item, list(todo))
        k = int(np.argmin(np.where(allowed, cost, np.inf)))
        out.append(k)
        todo.discard(int(item[k]))
        cost = between[k]
    return out


def held_karp(first: np.ndarray, between: np.ndarray, item: Sequence[int], items: int) -> list[int]:
    """The cheapest order of variants visiting each of `items` items once through exactly one
    of its variants (`item[k]`: variant k's item): `first[k]` from the start, `between[j, k]`
    from variant j to k. Dynamic programming over the sets of items visited, vectorised over
    variants: 2^items x variants states."""
    if items > 16:
        raise ValueError(f"Held-Karp is for small problems, not {items} items")
    v = len(item)
    bit = np.array([1 << i for i in item], dtype=np.int64)
    full = (1 << items) - 1
    best = np.full((full + 1, v), np.inf)
    back = np.full((full + 1, v), -1, dtype=np.int32)
    best[bit, np.arange(v)] = first
    masks_by_size: list[list[int]] = [[] for _ in range(items + 1)]
    for m in range(1, full + 1):
        masks_by_size[m.bit_count()].append(m)
    for size in range(1, items):
        ms = np.array(masks_by_size[size], dtype=np.int64)
        cur = best[ms]  # (masks, v)
        # the best way to each variant k from any variant of the set (masks, v)
        via = cur[:, :, None] + between[None, :, :]
        arg = np.argmin(via, axis=1)
        val = np.take_along_axis(via, arg[:, None, :], axis=1)[:, 0, :]
        for k in range(v):
            free = (ms & bit[k]) == 0
            to = ms[free] | bit[k]
            better = val[free, k] < best[to, k]
            best[to[better], k] = val[free, k][better]
            back[to[better], k] = arg[free, k][better]
    k = int(np.argmin(best[full]))
    out = [k]
    mask = full
    while True:
        j = int(back[mask, k])
        if j < 0:
            break
        mask ^= int(bit[k])
        out.append(j)
        k = j
    return out[::-1]

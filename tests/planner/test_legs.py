"""From a route to legs: one leg per path piece, seq 0..n-1, consecutive legs joined, lanes cut
at their samples, mirrored lane offsets against the body heading."""

from __future__ import annotations

import math

import pytest

from planner import Footprint, GreedyOrder, Route, Task, TimeModel, Visit, local_polygon
from planner.headland import Clearance, Headland, LaneEnds, lane_ends
from planner.lanes import Layout, cropped_area, layout
from planner.legs import PASS_TOLERANCE, Legs, build_legs
from planner.sampling import Sample, grid_samples
from protocol.mission import AtRest
from protocol.plan import PlanOptions, SamplingSpec
from protocol.potentials import LinePotential, PointPotential
from tests.helpers.plans import P

FIELD = local_polygon([(0, 0), (60, 0), (60, 40), (0, 40)])
OPTIONS = PlanOptions(speed=0.8)


def _stages(
    route: Route | None = None,
) -> tuple[Legs, Layout, LaneEnds, list[Sample], tuple[float, float]]:
    gap = Clearance.of(Footprint.of(P), margin_m=OPTIONS.margin_m)
    cropped = cropped_area(FIELD.boundary, headland=4.0, hole_padding=gap.hole_padding)
    hl = Headland(FIELD.boundary, cropped, gap)
    lay = layout(cropped, heading=0.3, row_spacing=0.5, track=P.track, can_join=hl.free.clear)
    samples = grid_samples(lay, SamplingSpec(spacing_m=10, every_lanes=3))
    start = hl.set_off((0.0, 0.0))
    ends = lane_ends(lay, hl, reach=40.0)
    times = TimeModel.of(P, speed=OPTIONS.speed)
    route = route or GreedyOrder()(Task(lay, ends, start, None, times))
    legs = build_legs(
        route,
        layout=lay,
        ends=ends,
        paths=hl.routes,
        samples=samples,
        start=start,
        params=P,
        options=OPTIONS,
    )
    return legs, lay, ends, samples, start


def test_legs_run_from_0_and_join_end_to_start() -> None:
    legs, _, _, _, start = _stages()
    seqs = [leg.seq for leg in legs.legs]
    assert seqs == list(range(len(legs.legs))) == [p.seq for p in legs.pieces]
    assert [leg.kind for leg in legs.legs] == [p.kind for p in legs.pieces]
    assert legs.pieces[0].path[0] == start
    for a, b in zip(legs.pieces, legs.pieces[1:], strict=False):
        assert math.dist(a.path[-1], b.path[0]) < 1e-9
    # every point leg's target is the end of its piece; every lane leg runs along its piece
    for leg, piece in zip(legs.legs, legs.pieces, strict=True):
        pot = leg.potential
        if isinstance(pot, PointPotential):
            assert (pot.target.x, pot.target.y) == piece.path[-1]
        else:
            assert isinstance(pot, LinePotential)
            assert (pot.origin.x, pot.origin.y) == piece.path[0]
            assert pot.length == pytest.approx(math.dist(*piece.path))


def test_lanes_against_the_body_heading_mirror_their_offsets() -> None:
    legs, lay, _, _, _ = _stages()
    t2 = P.track / 2
    headings = set()
    for leg in legs.legs:
        pot = leg.potential
        if not isinstance(pot, LinePotential):
            continue
        along = math.remainder(pot.heading - lay.frame.heading, 2 * math.pi)
        forward = abs(along) < 1e-9
        assert forward or abs(abs(along) - math.pi) < 1e-9
        headings.add(forward)
        assert pot.lane_offsets == ((t2, t2, -t2, -t2) if forward else (-t2, -t2, t2, t2))
    assert headings == {True, False}  # a snake drives both ways
    # and every point leg keeps the one body heading
    assert {
        leg.potential.target.theta for leg in legs.legs if isinstance(leg.potential, PointPotential)
    } == {lay.frame.heading}


def test_samples_end_a_stopping_leg_with_their_photo() -> None:
    legs, _, _, samples, _ = _stages()
    assert len(samples) > 5
    photos = {a.sample_id: leg for leg in legs.legs for a in leg.actions}
    assert set(photos) == {s.id for s in samples}
    by_id = {w.id: w for w in legs.waypoints}
    for s in samples:
        leg = photos[s.id]
        assert isinstance(leg.potential, LinePotential) and leg.potential.stop_at_end
        assert legs.pieces[leg.seq].path[-1] == (s.x, s.y) and legs.pieces[leg.seq].stops
        assert by_id[s.id].seq == leg.seq and by_id[s.id].kind == "sample"


def test_a_move_passes_its_corners_and_stops_at_its_last() -> None:
    legs, _, _, _, _ = _stages()
    moves = [k for k, leg in enumerate(legs.legs) if leg.kind != "lane"]
    assert moves
    for k in moves:
        leg, piece = legs.legs[k], legs.pieces[k]
        last = k + 1 == len(legs.legs) or legs.legs[k + 1].kind == "lane"
        assert piece.stops == last
        assert leg.done_when == (AtRest() if last else PASS_TOLERANCE)
    navigation = {w.seq for w in legs.waypoints if w.kind == "navigation"}
    assert navigation == set(moves)


def test_a_route_of_one_cell_makes_that_cells_legs_only() -> None:
    _, lay, _, samples, _ = _stages()
    cell = lay.cells[0]
    legs, *_ = _stages(Route([Visit(cell.index, reversed=True)]))
    lanes = [p for p in legs.pieces if p.kind == "lane"]
    mine = [s for s in samples if lay.lanes[s.lane].cell == cell.index]
    assert len(lanes) == len(cell.lanes) + len(mine)
    assert sum(p.kind == "transition" for p in legs.pieces) >= 1

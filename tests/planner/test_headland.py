"""The headland: free space for the vehicle's centre, lane ends extended off the crop, routes
between lanes that keep every wheel off the rows."""

from __future__ import annotations

import math

import pytest
import shapely
from hypothesis import given, settings
from hypothesis import strategies as st
from shapely.geometry import LineString, Point, Polygon

from planner import Footprint
from planner.headland import Clearance, Headland, headland_strip, lane_ends
from planner.lanes import Layout, cropped_area, layout
from tests.helpers.plans import P

FP = Footprint.of(P)
GAP = Clearance.of(FP, margin_m=0.3)


def _setup(
    boundary: Polygon, *, heading: float, headland_m: float = 4.0
) -> tuple[Headland, Layout]:
    cropped = cropped_area(boundary, headland=headland_m, hole_padding=GAP.hole_padding)
    hl = Headland(boundary, cropped, GAP)
    lay = layout(cropped, heading=heading, row_spacing=0.5, track=P.track, can_join=hl.free.clear)
    return hl, lay


def test_footprint_and_clearances() -> None:
    assert (FP.length, FP.width) == pytest.approx((1.0 + 2 * 0.23, 1.0 + 0.15))
    assert FP.radius == pytest.approx(0.5 * math.hypot(1.46, 1.15))
    assert GAP.boundary == pytest.approx(FP.radius + 0.3)
    assert GAP.crop == pytest.approx(FP.radius + 0.01)
    assert GAP.hole_padding == pytest.approx(GAP.boundary + GAP.crop + 0.5)


def test_lane_ends_are_extended_until_the_footprint_is_off_the_crop() -> None:
    rect = shapely.box(0, 0, 100, 60)
    hl, lay = _setup(rect, heading=0.0)  # rows along x
    ends = lane_ends(lay, hl, reach=8.0 * (4.0 + FP.length))
    assert len(lay.lanes) == 52
    for lane in lay.lanes:
        for forward in (True, False):
            on, off = ends.of(lane, forward=forward)
            start, end = (lane.a0, lane.a1) if forward else (lane.a1, lane.a0)
            for p, lane_end, out in ((on, start, -1.0), (off, end, 1.0)):
                # on the lane's line, beyond its end in the direction of travel
                assert p[1] == pytest.approx(lane.across, abs=1e-9)
                sign = out if forward else -out
                assert (p[0] - lane_end) * sign > 0
                # the whole footprint off the crop, inside the field, and no farther than that
                gap = lay.cropped.distance(Point(p))
                assert GAP.crop <= gap <= GAP.crop + 0.02
                assert hl.free.contains(*p)


def test_a_headland_too_narrow_to_leave_the_crop_keeps_the_lane_ends() -> None:
    hl, lay = _setup(shapely.box(0, 0, 100, 60), heading=0.0, headland_m=1.0)
    ends = lane_ends(lay, hl, reach=50.0)
    for lane in lay.lanes:
        on, off = ends.of(lane, forward=True)
        assert on == pytest.approx(lay.frame.point(lane.a0, lane.across))
        assert off == pytest.approx(lay.frame.point(lane.a1, lane.across))


@settings(max_examples=25, deadline=None)
@given(
    direction=st.floats(0, 180),
    corners=st.lists(st.tuples(st.floats(-10, 10), st.floats(-10, 10)), min_size=4, max_size=4),
)
def test_any_lane_end_is_off_the_crop_or_stays_put_and_never_leaves_free_space(
    direction: float, corners: list[tuple[float, float]]
) -> None:
    base = [(0, 0), (80, 0), (80, 50), (0, 50)]
    poly = Polygon([(x + dx, y + dy) for (x, y), (dx, dy) in zip(base, corners, strict=True)])
    hl, lay = _setup(poly, heading=math.radians(90.0 - direction))
    ends = lane_ends(lay, hl, reach=8.0 * (4.0 + FP.length))
    for lane in lay.lanes:
        for forward in (True, False):
            on, off = ends.of(lane, forward=forward)
            a0, a1 = lay.frame.point(lane.a0, lane.across), lay.frame.point(lane.a1, lane.across)
            for p, lane_end in ((on, a0 if forward else a1), (off, a1 if forward else a0)):
                moved = math.dist(p, lane_end) > 0.0
                if moved:
                    assert lay.cropped.distance(Point(p)) >= GAP.crop
                    assert hl.free.clear(lane_end, p)  # the way out is inside the field
                assert lay.frame.across(*p) == pytest.approx(lane.across, abs=1e-6)


def test_turns_between_neighbouring_lanes_keep_every_wheel_off_the_crop() -> None:
    rect = shapely.box(0, 0, 100, 60)
    hl, lay = _setup(rect, heading=0.0)
    ends = lane_ends(lay, hl, reach=50.0)
    assert hl.turns is not None
    for lane, nxt in zip(lay.lanes, lay.lanes[1:], strict=False):
        _, off = ends.of(lane, forward=True)
        on, _ = ends.of(nxt, forward=False)
        assert ends.joined(off, on)
        path = hl.route(off, on)
        assert path[0] == off and path[-1] == on
        assert lay.cropped.distance(LineString(path)) >= GAP.crop - 1e-6


def test_the_vehicle_sets_off_from_the_free_space_nearest_the_entry() -> None:
    hl, _ = _setup(shapely.box(0, 0, 100, 60), heading=0.0)
    assert hl.set_off((50.0, 2.0)) == (50.0, 2.0)
    start = hl.set_off((50.0, -20.0))  # outside the field
    assert hl.free.contains(*start)
    assert start[0] == pytest.approx(50.0) and start[1] == pytest.approx(GAP.boundary, abs=1e-6)


def test_the_headland_strip_is_the_band_inside_the_boundary() -> None:
    strip = headland_strip(shapely.box(0, 0, 100, 60), 4.0)
    assert strip.area == pytest.approx(100 * 60 - 92 * 52)

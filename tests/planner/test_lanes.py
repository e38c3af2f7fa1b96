"""Lanes: rows a whole number per track, lanes clipped to the crop, cells, the row direction."""

from __future__ import annotations

import math

import numpy as np
import pytest
import shapely
from hypothesis import assume, given, settings
from hypothesis import strategies as st
from pyproj import Geod
from shapely.geometry import Polygon

from geo import Projector
from planner import FieldError, build_field, local_polygon, plan_mission
from planner.lanes import Point, cropped_area, layout, row_direction, rows_per_lane
from protocol.plan import AbLine, CropSpec
from protocol.potentials import LinePotential
from tests.helpers.plans import ALONG_X, crop


def test_rows_and_lanes_follow_the_track_rule() -> None:
    assert (
        rows_per_lane(1.0, 1.0) == 1
        and rows_per_lane(1.0, 0.5) == 2
        and rows_per_lane(1.0, 1 / 3) == 3
    )
    with pytest.raises(FieldError, match="not the vehicle's track"):
        rows_per_lane(1.0, 0.4)
    # n odd: the lane's centre over a row; n even: between two rows
    fld = local_polygon([(0, 0), (50, 0), (50, 30), (0, 30)])
    for spacing, n in ((1.0, 1), (0.5, 2), (1 / 3, 3)):
        lay = plan_mission(fld, crop(direction=ALONG_X, spacing=spacing)).layout
        rows = np.array(lay.row_offsets)
        for lane in lay.lanes[:5]:
            d = np.min(np.abs(rows - lane.across))
            assert d == pytest.approx(0.0 if n % 2 else spacing / 2, abs=1e-9)
            # its wheels (at +-track/2) are midway between rows
            for w in (lane.across - 0.5, lane.across + 0.5):
                assert np.min(np.abs(rows - w)) == pytest.approx(spacing / 2, abs=1e-9)


def test_ab_line_fixes_direction_and_rows() -> None:
    boundary = Polygon([(10.0, 50.0), (10.002, 50.0), (10.002, 50.001), (10.0, 50.001)])
    fld = build_field(boundary)
    ab = AbLine(lon_a=10.0005, lat_a=50.0002, lon_b=10.0015, lat_b=50.0008)
    plan = plan_mission(fld, CropSpec(row_spacing=0.5, ab_line=ab, headland_m=4))
    ax, ay = fld.projector.point_to_local(ab.lon_a, ab.lat_a)
    bx, by = fld.projector.point_to_local(ab.lon_b, ab.lat_b)
    assert plan.layout.frame.heading == pytest.approx(math.atan2(by - ay, bx - ax))
    across_a = plan.layout.frame.across(ax, ay)
    k = (np.array(plan.layout.row_offsets) - across_a) / 0.5
    assert np.allclose(k, np.round(k), atol=1e-6)  # a row passes through A


def test_a_row_spacing_off_the_track_rule_names_the_row_spacing() -> None:
    with pytest.raises(FieldError, match=r"for example 1, 0\.5, 0\.3333, 0\.25 m") as e:
        rows_per_lane(1.0, 0.4)
    assert e.value.loc == ("row_spacing",)


def test_a_headland_that_leaves_nothing_names_the_headland() -> None:
    square = shapely.box(0, 0, 20, 20)
    assert cropped_area(square, headland=4.0, hole_padding=1.0).area == pytest.approx(144.0)
    with pytest.raises(FieldError, match="nothing is left to crop inside a 10 m headland") as e:
        cropped_area(square, headland=10.0, hole_padding=1.0)
    assert e.value.loc == ("headland_m",)


def test_row_direction_from_a_bearing_or_an_ab_line() -> None:
    proj = Projector.for_point(10.0, 50.0)
    # a sowing direction is a true bearing: grid north is `convergence` east of true north
    convergence = math.remainder(proj.true_bearing(0.0, 0.0, math.pi / 2), 360.0)
    assert 0.5 < convergence < 1.0  # 1 deg east of zone 32's meridian (9 E) at 50 N
    north = CropSpec(row_spacing=0.5, sowing_direction_deg=0.0)
    heading, first_row = row_direction(north, proj)
    assert heading == pytest.approx(math.pi / 2 + math.radians(convergence)) and first_row is None
    east = CropSpec(row_spacing=0.5, sowing_direction_deg=90.0)
    heading, first_row = row_direction(east, proj)
    assert heading == pytest.approx(math.radians(convergence)) and first_row is None
    assert proj.true_bearing(0.0, 0.0, heading) == pytest.approx(90.0, abs=1e-6)
    ab = AbLine(lon_a=10.0, lat_a=50.0, lon_b=10.001, lat_b=50.001)
    heading, first_row = row_direction(CropSpec(row_spacing=0.5, ab_line=ab), proj)
    ax, ay = proj.point_to_local(ab.lon_a, ab.lat_a)
    bx, by = proj.point_to_local(ab.lon_b, ab.lat_b)
    assert heading == pytest.approx(math.atan2(by - ay, bx - ax))
    assert first_row == pytest.approx(-math.sin(heading) * ax + math.cos(heading) * ay)


def _box(lon: float, lat: float, east_m: float, north_m: float) -> Polygon:
    dlon = east_m / (111_320.0 * math.cos(math.radians(lat)))
    dlat = north_m / 110_574.0
    return Polygon([(lon, lat), (lon + dlon, lat), (lon + dlon, lat + dlat), (lon, lat + dlat)])


_GEOD = Geod(ellps="WGS84")


@settings(max_examples=20, deadline=None)
@given(bearing=st.floats(0.0, 360.0, exclude_max=True), where=st.sampled_from(
    [(5.6, 52.0), (26.7, 58.4)]))  # fmt: skip
def test_lanes_run_along_the_true_bearing_typed(bearing: float, where: tuple[float, float]) -> None:
    """2 deg (5.6 E, zone 31) and -0.26 deg (26.7 E, zone 35) of convergence: the lanes'
    geodesic azimuth is the bearing typed, either way along them, wherever in the field."""
    fld = build_field(_box(*where, 300.0, 200.0))
    plan = plan_mission(fld, crop(direction=bearing, spacing=0.5))
    lanes = [leg.potential for leg in plan.mission.legs if leg.kind == "lane"]
    assert lanes
    for pot in lanes[:: max(1, len(lanes) // 12)]:
        assert isinstance(pot, LinePotential)
        a = fld.projector.point_to_wgs84(pot.origin.x, pot.origin.y)
        b = fld.projector.point_to_wgs84(
            pot.origin.x + pot.length * math.cos(pot.heading),
            pot.origin.y + pot.length * math.sin(pot.heading),
        )
        azimuth = _GEOD.inv(a[0], a[1], b[0], b[1])[0]
        assert abs(math.remainder(azimuth - bearing, 180.0)) < 0.05


def test_lanes_join_across_a_gap_only_where_the_vehicle_can_drive_through() -> None:
    # a 2 m pole in the middle of a 40 x 20 m crop, rows along x
    crop_area = shapely.box(0, 0, 40, 20).difference(shapely.box(19, 9, 21, 11))
    asked: list[tuple[Point, Point]] = []

    def through(a: Point, b: Point) -> bool:
        asked.append((a, b))
        return True

    split = layout(crop_area, heading=0.0, row_spacing=0.5, track=1.0)
    joined = layout(crop_area, heading=0.0, row_spacing=0.5, track=1.0, can_join=through)
    blocked = [lane for lane in split.lanes if 9 < lane.across < 11]
    assert len(blocked) == 4 and len(split.lanes) == 20 + 2  # two lanes each in two pieces
    assert len(joined.lanes) == 20 and len(asked) == 2
    for a, b in asked:  # the gap's ends, on the lane's line
        assert a[1] == pytest.approx(b[1]) and 9 < a[1] < 11
        assert a[0] == pytest.approx(19.0) and b[0] == pytest.approx(21.0)
    assert [joined.position(lane) for lane in joined.lanes] == list(range(20))


@settings(max_examples=25, deadline=None)
@given(
    direction=st.floats(0, 180),
    per_lane=st.integers(1, 4),
    corners=st.lists(st.tuples(st.floats(-8, 8), st.floats(-8, 8)), min_size=4, max_size=4),
)
def test_lanes_lie_in_the_crop_with_their_wheels_between_rows(
    direction: float, per_lane: int, corners: list[tuple[float, float]]
) -> None:
    base = [(0, 0), (60, 0), (60, 40), (0, 40)]
    poly = Polygon([(x + dx, y + dy) for (x, y), (dx, dy) in zip(base, corners, strict=True)])
    spacing = 1.0 / per_lane
    heading = math.radians(90.0 - direction)
    lay = layout(poly, heading=heading, row_spacing=spacing, track=1.0)
    assert lay.lanes
    inside = poly.buffer(1e-6)
    rows = np.array(lay.row_offsets)
    for lane in lay.lanes:
        assert lane.length >= 1.0
        assert inside.contains(lay.frame.line(lane.across, lane.a0, lane.a1))
        for wheel in (lane.across - 0.5, lane.across + 0.5):  # midway between rows' lines
            off_row = abs(math.remainder(wheel - rows[0], spacing))
            assert off_row == pytest.approx(spacing / 2, abs=1e-9)
    # every lane piece is in exactly one cell, the one it says
    cells = sorted(id(lane) for cell in lay.cells for lane in cell.lanes)
    assert cells == sorted(id(lane) for lane in lay.lanes)
    assert all(lane.cell == cell.index for cell in lay.cells for lane in cell.lanes)


@settings(max_examples=40, deadline=None)
@given(
    corners=st.lists(
        st.tuples(st.floats(-150, 150), st.floats(-100, 100)), min_size=3, max_size=12
    ),
    direction=st.floats(0.0, 180.0),
    per_lane=st.integers(1, 4),
)
def test_a_convex_field_is_one_cell_in_any_direction(
    corners: list[tuple[float, float]], direction: float, per_lane: int
) -> None:
    """Lane ends staggered along an edge nearly parallel to the rows (the 10 ha rectangle at
    2 deg off its edges was 17 cells) still make one snake: the crop between them is convex."""
    hull = shapely.MultiPoint(corners).convex_hull
    assume(isinstance(hull, Polygon) and hull.area > 2000.0)
    assert isinstance(hull, Polygon)
    try:
        crop_area = cropped_area(hull, headland=4.0, hole_padding=1.0)
    except FieldError:
        assume(False)
    heading = math.radians(90.0 - direction)
    lay = layout(crop_area, heading=heading, row_spacing=1.0 / per_lane, track=1.0)
    assume(lay.lanes)
    assert len(lay.cells) == 1
    assert len({lane.index for lane in lay.lanes}) == len(lay.lanes)  # one piece a lane


def test_a_step_in_the_boundary_still_splits_cells() -> None:
    """An L: the lanes past the step end 50 m short of those below it, and the crop does not
    hold the quadrilateral between them."""
    ell = Polygon([(0, 0), (100, 0), (100, 50), (50, 50), (50, 100), (0, 100)])
    lay = layout(cropped_area(ell, headland=4.0, hole_padding=1.0), heading=0.0,
                 row_spacing=1.0, track=1.0)  # fmt: skip
    assert len(lay.cells) == 2
    below, above = sorted(lay.cells, key=lambda c: c.lanes[0].across)
    assert max(lane.across for lane in below.lanes) < 46 < min(lane.across for lane in above.lanes)

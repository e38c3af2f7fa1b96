"""A mission's statistics: wheel crossings of crop rows counted by hand, the path length and the
time estimate leg by leg, coverage, turns and transitions from the route."""

from __future__ import annotations

import numpy as np
import pytest
import shapely

from planner import LaneVisit, PathPiece, Route, TimeModel, Visit, wheel_crossings
from planner.lanes import Layout, layout
from planner.stats import covered_area_m2, mission_stats, path_length_m
from tests.helpers.plans import P

# a 20 x 10 m crop, rows along x every 0.5 m at y = 0.25, 0.75, ..., 9.75; the vehicle's wheels
# sit at (+-0.5, +-0.5) from its centre, its body along the rows
CROP = shapely.box(0, 0, 20, 10)


def _layout() -> Layout:
    return layout(CROP, heading=0.0, row_spacing=0.5, track=1.0)


def test_wheel_crossings_are_counted_as_by_hand() -> None:
    lay = _layout()
    assert len(lay.rows) == 20
    along = PathPiece(0, "lane", [(2.0, 2.0), (18.0, 2.0)], stops=False)
    # sideways 2 m: the left wheels go from y 2.5 to 4.5 over the rows at 2.75, 3.25, 3.75 and
    # 4.25, the right ones from 1.5 to 3.5 over 1.75, 2.25, 2.75 and 3.25: 4 wheels x 4 rows
    crab = PathPiece(1, "turn", [(10.0, 2.0), (10.0, 4.0)], stops=True)
    # the same move with the vehicle beyond the crop's end (x 25): no row there
    outside = PathPiece(2, "transition", [(25.0, 2.0), (25.0, 4.0)], stops=True)
    # diagonally across one row gap only: from y 2.1 to 2.4, each wheel crosses one row
    # (the left ones 2.75, the right ones 1.75)
    step = PathPiece(3, "turn", [(5.0, 2.1), (6.0, 2.4)], stops=True)
    standing = PathPiece(4, "turn", [(5.0, 5.0), (5.0, 5.0)], stops=True)
    assert wheel_crossings([along], lay, P) == 0
    assert wheel_crossings([crab], lay, P) == 16
    assert wheel_crossings([outside], lay, P) == 0
    assert wheel_crossings([step], lay, P) == 4
    assert wheel_crossings([standing], lay, P) == 0
    assert wheel_crossings([along, crab, outside, step, standing], lay, P) == 20


def test_path_length_and_time_add_up_leg_by_leg() -> None:
    pieces = [
        PathPiece(0, "transition", [(0.0, 0.0), (3.0, 4.0)], stops=False),  # 5 m, passed
        PathPiece(1, "transition", [(3.0, 4.0), (3.0, 7.0)], stops=True),  # 3 m, settles
        PathPiece(2, "lane", [(3.0, 7.0), (13.0, 7.0)], stops=True),  # 10 m from rest, a photo
        PathPiece(3, "lane", [(13.0, 7.0), (21.0, 7.0)], stops=False),  # 8 m from rest
        PathPiece(4, "lane", [(21.0, 7.0), (25.0, 7.0)], stops=True),  # 4 m at speed, a photo
    ]
    assert path_length_m(pieces) == pytest.approx(30.0)
    tm = TimeModel.of(P, speed=0.8, photo_s=1.5)
    v = 0.8
    start = tm.align_s + v / (2 * tm.accel)

    def stop(length: float) -> float:
        return tm.fade_factor * min(2.0, 0.5 * length) / v + tm.rest_s + 1.5

    want = 5 / tm.pass_speed + tm.pass_s + tm.transit_s(3.0)
    want += 10 / v + start + stop(10)
    want += 8 / v + start
    want += 4 / v + stop(4)
    assert tm.legs_s(pieces) == pytest.approx(want)
    assert tm.legs_s([]) == path_length_m([]) == 0.0
    # moves to rest by the measured table: interpolated, on at the longest moves' pace
    (d0, t0), (d1, t1) = tm.point_stop[3], tm.point_stop[4]
    assert tm.transit_s((d0 + d1) / 2) == pytest.approx((t0 + t1) / 2)
    assert tm.transit_s(0.0) == 0.0
    lengths = np.array([0.0, 0.5, 2.5, 7.0, 40.0, 100.0])
    assert tm.transits_s(lengths) == pytest.approx([tm.transit_s(x) for x in lengths])
    (d0, t0), (d1, t1) = tm.point_stop[-2:]
    assert tm.transit_s(2 * d1 - d0) == pytest.approx(2 * t1 - t0)
    # a leg too short to reach speed takes at least accelerating and braking over it
    short = tm.leg_s("lane", 0.3, stops=True, from_rest=True)
    assert short >= 2 * (0.3 / tm.accel) ** 0.5 > 0.3 / v


def test_a_slower_drive_accelerates_no_faster_than_its_traction() -> None:
    from planner.timing import braking_distance_m, traction_limit

    weak = P.model_copy(update={"voltage_max": 1.0})
    assert traction_limit(weak, speed=0.0) < traction_limit(P, speed=0.0)
    assert TimeModel.of(weak, speed=0.5).accel <= 0.9 * traction_limit(weak, speed=0.0)
    # braking: v^2 / 2a, a from full reverse voltage and static friction
    assert braking_distance_m(P, speed=2.0) == pytest.approx(4 * braking_distance_m(P, speed=1.0))
    assert 0.05 < braking_distance_m(P, speed=1.0) < 0.5


def test_lanes_a_track_apart_cover_the_crop() -> None:
    lay = _layout()
    assert len(lay.lanes) == 10  # centres at y 0.5, 1.5, ..., 9.5
    assert covered_area_m2(lay, 1.0) == pytest.approx(CROP.area, rel=1e-4)
    assert covered_area_m2(lay, 0.5) == pytest.approx(CROP.area / 2, rel=1e-3)
    # only the lanes driven: every third, a metre-wide swath each
    assert covered_area_m2(lay, 1.0, [0, 3, 6, 9]) == pytest.approx(4 * 20.0)
    assert covered_area_m2(lay, 1.0, []) == 0.0


def test_a_hole_splits_the_swaths_and_they_still_add_up() -> None:
    crop = shapely.box(0, 0, 20, 10).difference(shapely.box(8, 3, 12, 7))
    lay = layout(crop, heading=0.0, row_spacing=0.5, track=1.0)
    assert len(lay.lanes) == 14  # four lanes in two pieces
    assert covered_area_m2(lay, 1.0) == pytest.approx(crop.area, rel=1e-4)


def test_turns_and_transitions_come_from_the_route() -> None:
    lay = _layout()
    (cell,) = lay.cells
    route = Route([Visit(cell.index)])
    tm = TimeModel.of(P, speed=1.0)
    stats = mission_stats(lay, route, [], params=P, times=tm, samples=3, mode="coverage")
    assert (stats.turns, stats.transitions) == (len(cell.lanes) - 1, 1)
    assert (stats.lanes, stats.lanes_driven, stats.cells, stats.samples) == (10, 10, 1, 3)
    assert stats.mode == "coverage"
    assert stats.coverage == pytest.approx(1.0, rel=1e-4)
    assert stats.cropped_area_m2 == pytest.approx(200.0)
    assert stats.wheel_crossings_in_crop == 0 and stats.path_length_m == 0.0


def test_a_sampling_route_drives_and_covers_only_its_lanes() -> None:
    lay = _layout()
    route = Route([LaneVisit(2, True), LaneVisit(7, False)])
    tm = TimeModel.of(P, speed=1.0)
    stats = mission_stats(lay, route, [], params=P, times=tm, samples=4, mode="sampling")
    assert (stats.mode, stats.lanes_driven, stats.lanes) == ("sampling", 2, 10)
    assert (stats.turns, stats.transitions) == (1, 1)  # within the one cell: a turn
    assert stats.coverage == pytest.approx(0.2, rel=1e-6)

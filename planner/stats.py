"""A mission's statistics: coverage, path length, the time estimate, turns, and how often a
wheel crosses a crop row."""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
import shapely
from shapely import STRtree

from planner.lanes import Layout
from planner.legs import PathPiece
from planner.order import Route
from protocol.mission import MissionStats
from protocol.vehicle import VehicleParams

# rough time model for the estimate: a stop for a photo, a point move's settling
PHOTO_STOP_S = 6.0
POINT_SETTLE_S = 4.0
POINT_SPEED = 0.6  # [m/s] average over a point move


def mission_stats(
    layout: Layout,
    route: Route,
    pieces: Sequence[PathPiece],
    *,
    params: VehicleParams,
    speed: float,
    samples: int,
) -> MissionStats:
    """The statistics of the legs `pieces` driving `route` over `layout` at `speed` [m/s]
    along the lanes."""
    cropped = layout.cropped
    covered = covered_area_m2(layout, params.track)
    return MissionStats(
        cropped_area_m2=float(cropped.area),
        covered_area_m2=float(covered),
        coverage=float(covered / cropped.area),
        path_length_m=path_length_m(pieces),
        estimated_time_s=estimated_time_s(pieces, speed=speed),
        samples=samples,
        turns=sum(len(layout.cells[v.cell].lanes) - 1 for v in route.visits),
        transitions=len(route.visits),
        lanes=len(layout.lanes),
        cells=len(layout.cells),
        wheel_crossings_in_crop=wheel_crossings(pieces, layout, params),
    )


def covered_area_m2(layout: Layout, track: float) -> float:
    """The cropped area under the lanes' swaths (a track wide each)."""
    fr = layout.frame
    swaths = [
        # a hair of overlap: a union of exactly touching strips can lose area in GEOS
        fr.line(lane.across, lane.a0, lane.a1).buffer(track / 2 + 1e-4, cap_style="flat")
        for lane in layout.lanes
    ]
    return float(shapely.union_all(swaths).intersection(layout.cropped).area) if swaths else 0.0


# Plain running sums in leg order: sum() compensates float rounding from Python 3.12 on,
# and a plan's numbers must not move with the interpreter.


def path_length_m(pieces: Sequence[PathPiece]) -> float:
    """The centre's path over all legs [m]."""
    total = 0.0
    for p in pieces:
        total += math.dist(p.path[0], p.path[-1])
    return total


def estimated_time_s(pieces: Sequence[PathPiece], *, speed: float) -> float:
    """About how long the legs take [s]: lanes at `speed`, point moves at POINT_SPEED, plus a
    photo stop or a settling at each stop."""
    total = 0.0
    for p in pieces:
        d = math.dist(p.path[0], p.path[-1])
        if p.kind == "lane":
            total += d / speed + (PHOTO_STOP_S if p.stops else 0.0)
        else:
            total += d / POINT_SPEED + (POINT_SETTLE_S if p.stops else 0.0)
    return total


def wheel_crossings(pieces: Sequence[PathPiece], lay: Layout, params: VehicleParams) -> int:
    """How many times a wheel crosses a crop row inside the cropped area, over all legs."""
    if not lay.rows:
        return 0
    c, s = math.cos(lay.frame.heading), math.sin(lay.frame.heading)
    offsets = [
        (c * w.position[0] - s * w.position[1], s * w.position[0] + c * w.position[1])
        for w in params.wheels
    ]  # the body heading is the sowing direction
    ends = np.array([(*p.path[0], *p.path[-1]) for p in pieces], dtype=float).reshape(-1, 4)
    ends = ends[np.hypot(ends[:, 2] - ends[:, 0], ends[:, 3] - ends[:, 1]) >= 1e-9]
    if not len(ends) or not offsets:
        return 0
    off = np.array(offsets)
    a = (ends[:, None, 0:2] + off[None]).reshape(-1, 2)
    b = (ends[:, None, 2:4] + off[None]).reshape(-1, 2)
    tracks = shapely.linestrings(np.stack([a, b], axis=1))
    # in the row frame (along, across) the rows' bounding boxes are thin, so the tree's
    # candidates are few; one bulk query and one vectorised intersection
    u, n = lay.frame.u, lay.frame.n
    rot = np.array([[u[0], n[0]], [u[1], n[1]]])
    rows = shapely.transform(np.asarray(lay.rows, dtype=object), lambda xy: xy @ rot)
    moves = shapely.transform(np.asarray(tracks, dtype=object), lambda xy: xy @ rot)
    ti, ri = STRtree(rows).query(moves, predicate="intersects")
    hits = shapely.intersection(moves[ti], rows[ri])
    return int(np.maximum(shapely.get_num_geometries(hits), 1).sum())

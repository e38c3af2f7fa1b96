"""A mission's statistics: coverage, path length, the time estimate, turns, and how often a
wheel crosses a crop row."""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
import shapely
from shapely import STRtree
from shapely.geometry import Polygon

from planner.lanes import Lane, Layout
from planner.legs import PathPiece
from planner.order import Route
from planner.timing import TimeModel
from protocol.mission import MissionStats
from protocol.plan import MissionMode
from protocol.vehicle import VehicleParams


def mission_stats(
    layout: Layout,
    route: Route,
    pieces: Sequence[PathPiece],
    *,
    params: VehicleParams,
    times: TimeModel,
    samples: int,
    mode: MissionMode,
) -> MissionStats:
    """The statistics of the legs `pieces` driving `route` over `layout`, timed by `times`."""
    cropped = layout.cropped
    driven = route.driven(layout)
    moves = route.moves(layout)
    covered = covered_area_m2(layout, params.track, driven)
    return MissionStats(
        mode=mode,
        cropped_area_m2=float(cropped.area),
        covered_area_m2=float(covered),
        coverage=float(covered / cropped.area),
        path_length_m=path_length_m(pieces),
        estimated_time_s=times.legs_s(pieces),
        samples=samples,
        turns=moves.count("turn"),
        transitions=moves.count("transition"),
        lanes=len(layout.lanes),
        lanes_driven=len(driven),
        cells=len(layout.cells),
        wheel_crossings_in_crop=wheel_crossings(pieces, layout, params),
    )


def covered_area_m2(layout: Layout, track: float, driven: Sequence[int] | None = None) -> float:
    """The cropped area under the swaths (a track wide each) of the lanes `driven` (positions
    in `layout.lanes`; None: all). The swaths of a run of neighbouring lanes make one
    staircase polygon, so a field is a few intersections, not one per lane."""
    fr = layout.frame
    chosen = sorted(set(range(len(layout.lanes)) if driven is None else driven))
    runs: list[list[Lane]] = []
    open_runs: dict[int, list[int]] = {}  # lane index -> the runs ending in that lane
    for li in chosen:
        lane = layout.lanes[li]
        joined = None
        for r in open_runs.get(lane.index - 1, []):
            last = runs[r][-1]
            touching = lane.across - last.across <= track + 1e-9  # swaths side by side
            if touching and min(lane.a1, last.a1) - max(lane.a0, last.a0) > 1e-6:
                joined = r
                break
        if joined is None:
            runs.append([lane])
            joined = len(runs) - 1
        else:
            runs[joined].append(lane)
            open_runs[lane.index - 1].remove(joined)
        open_runs.setdefault(lane.index, []).append(joined)
    h = track / 2
    polys = []
    for run in runs:
        left = [fr.point(lane.a0, lane.across + side) for lane in run for side in (-h, h)]
        right = [fr.point(lane.a1, lane.across + side) for lane in run[::-1] for side in (h, -h)]
        polys.append(Polygon(left + right))
    if not polys:
        return 0.0
    clipped = shapely.intersection(np.asarray(polys, dtype=object), layout.cropped)
    return float(np.sum(shapely.area(clipped)))


# Plain running sums in leg order: sum() compensates float rounding from Python 3.12 on,
# and a plan's numbers must not move with the interpreter.


def path_length_m(pieces: Sequence[PathPiece]) -> float:
    """The centre's path over all legs [m]."""
    total = 0.0
    for p in pieces:
        total += math.dist(p.path[0], p.path[-1])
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

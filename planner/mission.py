"""From a field and a crop to a Mission: ordered potential-function legs.

Route. The vehicle keeps one body heading, the sowing direction, all mission long: a 4WS
vehicle can drive a lane forwards or backwards and move sideways, so it never has to turn
round (the lanes driven against its heading get mirrored lane offsets). Cells are visited
greedily, each from its corner nearest to where the vehicle is (the entry point first), and
driven as a snake. Each lane is extended into the headland at both ends until the whole
footprint is out of the cropped area (or as far as the field allows). Between neighbouring
lanes the turn is a crab: a point leg sideways through the headland to the next lane's
extended start. A semicircle (thesis figure 7.17) would need a radius of half the lane pitch,
0.5 m for 1 m lanes: the inner wheels would pivot on the spot, slower than the 1 m crab and no
gentler on the headland, so every-lane driving always crabs. Between cells and from the entry,
the path is the shortest one for the vehicle's centre through free space (the field shrunk by
the footprint's half-diagonal plus a margin, holes grown likewise), as point legs.

Sampling splits a lane into legs that stop at each sample with a photo action.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import shapely
from shapely import STRtree
from shapely.geometry import Point, Polygon
from shapely.geometry.base import BaseGeometry
from shapely.ops import nearest_points

from planner.field import Field, FieldError
from planner.lanes import Frame2, Lane, Layout, cropped_area, layout
from planner.route import FreeSpace
from planner.sampling import Prior, Sample, adaptive_samples, grid_samples
from protocol import defaults as dflt
from protocol.control import ControllerSettings
from protocol.geometry import Point2D, Pose2D
from protocol.mission import (
    AtRest,
    Geofence,
    LegKind,
    Mission,
    MissionLeg,
    MissionStats,
    PhotoAction,
    Travelled,
    Waypoint,
)
from protocol.plan import CropSpec, PlanOptions, SamplingSpec, sowing_heading
from protocol.potentials import LinePotential, PointPotential
from protocol.vehicle import VehicleParams

# rough time model for the estimate: a stop for a photo, a point move's settling
PHOTO_STOP_S = 6.0
POINT_SETTLE_S = 4.0
POINT_SPEED = 0.6  # [m/s] average over a point move
# width of the ring around holes in which the vehicle's centre can turn [m]
TURN_RING_M = 0.5
# navigation points passed on the way (not stopped at) are reached within this
PASS_TOLERANCE = AtRest(position=0.25, heading=0.05, speed=0.5)


@dataclass(frozen=True)
class Footprint:
    length: float
    width: float

    @classmethod
    def of(cls, params: VehicleParams) -> Footprint:
        return cls(params.wheelbase + 2 * params.r_w, params.track + params.wheel_width)

    @property
    def radius(self) -> float:
        return 0.5 * math.hypot(self.length, self.width)


@dataclass
class PathPiece:
    """Geometry of one leg for display and stats: kind, seq and the centre's path."""

    seq: int
    kind: LegKind
    path: list[tuple[float, float]]


@dataclass
class Plan:
    mission: Mission
    field: Field
    layout: Layout
    samples: list[Sample]
    pieces: list[PathPiece] = dataclasses.field(default_factory=list)
    headland: BaseGeometry | None = None
    start: tuple[float, float] = (0.0, 0.0)  # where the vehicle sets off (local frame)


class _Builder:
    def __init__(self, heading: float, params: VehicleParams, options: PlanOptions) -> None:
        self.h = heading
        self.params = params
        self.options = options
        self.legs: list[MissionLeg] = []
        self.pieces: list[PathPiece] = []
        self.waypoints: list[Waypoint] = []
        self.path_length = 0.0
        self.time_s = 0.0
        self.turns = 0
        self.transitions = 0
        # the vehicle's tilt sensor feeds gravity forward on sloped fields
        c = dict(dflt.PATH_CONTROLLER, v_ref=options.speed, gravity_compensation=1.0)
        self.path_ctrl = ControllerSettings(**c)
        self.point_ctrl = ControllerSettings(**dflt.POINT_CONTROLLER, gravity_compensation=1.0)

    def lane(
        self,
        start: tuple[float, float],
        end: tuple[float, float],
        forward: bool,
        *,
        stop: bool,
        photo: str | None,
    ) -> None:
        length = math.dist(start, end)
        if length < 1e-6:
            return
        t2 = self.params.track / 2
        offsets = (t2, t2, -t2, -t2) if forward else (-t2, -t2, t2, t2)
        pot = LinePotential(
            origin=Point2D(x=start[0], y=start[1]),
            heading=math.atan2(end[1] - start[1], end[0] - start[0]),
            length=length,
            lane_offsets=offsets,
            stop_at_end=stop,
            fade_length=min(2.0, max(0.2, 0.5 * length)),
            **dflt.LINE_POTENTIAL,
        )
        seq = len(self.legs)
        actions = [PhotoAction(sample_id=photo)] if photo else []
        self.legs.append(
            MissionLeg(
                seq=seq,
                kind="lane",
                potential=pot,
                controller=self.path_ctrl,
                done_when=Travelled(length=length),
                actions=actions,
            )
        )
        self.pieces.append(PathPiece(seq, "lane", [start, end]))
        self.path_length += length
        self.time_s += length / self.options.speed + (PHOTO_STOP_S if photo else 0.0)
        if photo:
            self.waypoints.append(Waypoint(id=photo, kind="sample", x=end[0], y=end[1], seq=seq))

    def move(self, path: Sequence[tuple[float, float]], kind: LegKind) -> None:
        """Point legs through the corners of `path` (its first point is where the vehicle is)."""
        if kind == "turn":
            self.turns += 1
        else:
            self.transitions += 1
        for k, p in enumerate(path[1:], start=1):
            last = k == len(path) - 1
            seq = len(self.legs)
            pot = PointPotential(
                target=Pose2D(x=p[0], y=p[1], theta=self.h), **dflt.POINT_POTENTIAL
            )
            done = AtRest(position=0.05, heading=0.02, speed=0.05) if last else PASS_TOLERANCE
            self.legs.append(
                MissionLeg(
                    seq=seq, kind=kind, potential=pot, controller=self.point_ctrl, done_when=done
                )
            )
            self.pieces.append(PathPiece(seq, kind, [path[k - 1], p]))
            self.waypoints.append(
                Waypoint(id=f"n{seq:05d}", kind="navigation", x=p[0], y=p[1], seq=seq)
            )
            d = math.dist(path[k - 1], p)
            self.path_length += d
            self.time_s += d / POINT_SPEED + (POINT_SETTLE_S if last else 0.0)


def _extend_all(
    ends: np.ndarray,
    dirs: np.ndarray,
    *,
    too_close: BaseGeometry,
    too_close_edge: BaseGeometry,
    longest: float,
    free: FreeSpace,
) -> np.ndarray:
    """From each lane end (n, 2), along its lane's direction `dirs` (n, 2, unit) into the
    headland, the nearest point outside `too_close` (the crop grown by the footprint's
    half-diagonal, prepared), so that the whole footprint is off the rows for the turn; the
    lane end itself if there is no room. (n, 2). All at once: a plan has hundreds."""

    def first_cut(a: np.ndarray, b: np.ndarray, edge: BaseGeometry) -> np.ndarray:
        # the distance from a along dirs to the first point past a where [a, b] meets `edge`
        cut = shapely.intersection(shapely.linestrings(np.stack([a, b], axis=1)), edge)
        pts, idx = shapely.get_coordinates(cut, return_index=True)
        d = np.einsum("ij,ij->i", pts - a[idx], dirs[idx])
        out = np.full(len(a), np.inf)
        keep = d > 1e-9
        np.minimum.at(out, idx[keep], d[keep])
        return out

    def off(p: np.ndarray) -> np.ndarray:
        return ~shapely.contains_xy(too_close, p[:, 0], p[:, 1])

    # how far the centre can go (to 1 mm short of the free space's edge)
    inside = free.contains_all(ends)
    to_edge = first_cut(ends, ends + dirs * longest, free.edge)
    far = np.where(inside, np.clip(to_edge - 1e-3, 0.0, longest), 0.0)
    # no room to get off the crop (do not drive into it either), or already off it: the end
    stay = (far <= 0.0) | ~off(ends + dirs * far[:, None]) | off(ends)
    # where the way out first leaves `too_close`, 1 mm beyond
    leave = first_cut(ends, ends + dirs * far[:, None], too_close_edge)
    d = np.where(np.isinf(leave), far, np.minimum(leave + 1e-3, far))
    return np.where(stay[:, None], ends, ends + dirs * d[:, None])


def plan_mission(
    fld: Field,
    crop: CropSpec,
    *,
    params: VehicleParams | None = None,
    sampling: SamplingSpec | None = None,
    options: PlanOptions | None = None,
    entry: tuple[float, float] | None = None,
    prior: Prior | None = None,
) -> Plan:
    """Plan the whole field. `entry` is the field access point in the local frame (default: the
    boundary's first vertex)."""
    params = params or VehicleParams()
    options = options or PlanOptions()
    if fld.area_m2 > options.max_area_m2:
        raise FieldError(
            f"the field is {fld.area_m2 / 1e4:.1f} ha, over the limit of {options.max_area_ha:g} ha"
        )
    fp = Footprint.of(params)
    v_top = params.r_w * (params.d1 * params.voltage_max - params.tau_s0) / params.d2
    if options.speed > v_top:
        raise FieldError(
            f"speed {options.speed:g} m/s is over the vehicle's top speed ({v_top:.2f} m/s)"
        )
    if crop.ab_line is not None:
        ab = crop.ab_line
        ax, ay = fld.projector.point_to_local(ab.lon_a, ab.lat_a)
        bx, by = fld.projector.point_to_local(ab.lon_b, ab.lat_b)
        heading = math.atan2(by - ay, bx - ax)
        first_row = -math.sin(heading) * ax + math.cos(heading) * ay
    else:
        assert crop.sowing_direction_deg is not None
        heading = sowing_heading(crop.sowing_direction_deg)
        first_row = None
    # The vehicle keeps its footprint's half-diagonal plus the margin from the boundary and the
    # holes; in turns, also the half-diagonal from the crop. The crop is therefore padded from
    # holes by both (more than the half width the issue asks for): a ring to turn in.
    clearance = fp.radius + options.margin_m
    off_crop = fp.radius + 0.01
    cropped = cropped_area(
        fld.boundary, headland=crop.headland_m, hole_padding=clearance + off_crop + TURN_RING_M
    )
    free = FreeSpace(fld.boundary, clearance)
    fr0 = Frame2(heading)

    def can_join(across: float, a0: float, a1: float) -> bool:
        return free.clear(fr0.point(a0, across), fr0.point(a1, across))

    lay = layout(
        cropped,
        heading=heading,
        row_spacing=crop.row_spacing,
        track=params.track,
        first_row_across=first_row,
        can_join=can_join,
    )
    if not lay.lanes:
        raise FieldError("no lane fits in the cropped area")
    # turns go through the headland: the centre keeps the footprint's half-diagonal off the
    # crop, so no wheel can reach a row whatever the direction of the move
    headland_space: FreeSpace | None
    try:
        headland_space = FreeSpace(fld.boundary, clearance, blocked=cropped.buffer(off_crop))
    except FieldError:
        headland_space = None

    def into_headland(p: tuple[float, float]) -> tuple[float, float]:
        assert headland_space is not None
        if headland_space.contains(*p):
            return p
        q = nearest_points(headland_space.geom, Point(p))[0]
        return (float(q.x), float(q.y))

    def route(a: tuple[float, float], b_: tuple[float, float]) -> list[tuple[float, float]]:
        """Through the headland where possible: an end that could not get off the crop steps to
        the nearest headland point first (only such steps can cross rows; they are counted)."""
        if headland_space is not None:
            a2, b2 = into_headland(a), into_headland(b_)
            if free.clear(a, a2) and free.clear(b2, b_):
                try:
                    middle = headland_space.path(a2, b2)
                    pts = ([a] if a2 != a else []) + middle + ([b_] if b2 != b_ else [])
                    return [p for k, p in enumerate(pts) if k == 0 or p != pts[k - 1]]
                except FieldError:
                    pass
        return free.path(a, b_)  # across the crop: its wheel crossings are counted

    samples: list[Sample] = []
    if sampling is not None:
        samples = (
            adaptive_samples(lay, sampling, prior)
            if prior is not None
            else grid_samples(lay, sampling)
        )
    by_lane: dict[int, list[Sample]] = {}
    for s in samples:
        by_lane.setdefault(s.lane, []).append(s)
    lane_id = {id(lane): i for i, lane in enumerate(lay.lanes)}

    b = _Builder(heading, params, options)
    fr = lay.frame
    ux, uy = fr.u
    # along an edge nearly parallel to the rows the crop is left slowly: search far (the free
    # space bounds it)
    longest = 8.0 * (crop.headland_m + fp.length)
    v0 = fld.boundary.exterior.coords[0]
    pos: tuple[float, float] = entry if entry is not None else (float(v0[0]), float(v0[1]))
    if not free.contains(*pos):
        # start from the free-space point nearest the access point
        q = nearest_points(free.geom, Point(pos))[0]
        pos = (float(q.x), float(q.y))
    set_off = pos
    todo = list(range(len(lay.cells)))
    too_close = shapely.buffer(cropped, off_crop + 0.01)
    shapely.prepare(too_close)
    too_close_edge = shapely.boundary(too_close)

    # every lane's way on and off, both ways round, at once (the greedy order below asks for
    # them again and again)
    n_l = len(lay.lanes)
    a0s = np.array([fr.point(lane.a0, lane.across) for lane in lay.lanes]).reshape(-1, 2)
    a1s = np.array([fr.point(lane.a1, lane.across) for lane in lay.lanes]).reshape(-1, 2)
    u = np.array([ux, uy])
    # forward: on at a0 going -u, off at a1 going +u; backward: on at a1 (+u), off at a0 (-u)
    pts = np.concatenate([a0s, a1s, a1s, a0s])
    dirs = np.concatenate([np.tile(-u, (n_l, 1)), np.tile(u, (n_l, 1)),
                           np.tile(u, (n_l, 1)), np.tile(-u, (n_l, 1))])  # fmt: skip
    got = _extend_all(
        pts, dirs, too_close=too_close, too_close_edge=too_close_edge, longest=longest, free=free
    )
    index = {id(lane): i for i, lane in enumerate(lay.lanes)}

    def ends(lane: Lane, forward: bool) -> tuple[tuple[float, float], tuple[float, float]]:
        i = index[id(lane)]
        on, off = (got[i], got[n_l + i]) if forward else (got[2 * n_l + i], got[3 * n_l + i])
        return (float(on[0]), float(on[1])), (float(off[0]), float(off[1]))

    while todo:
        best = None
        zone = headland_space.component(*into_headland(pos)) if headland_space else None
        for ci in todo:
            lanes = lay.cells[ci].lanes
            for rev in (False, True):
                first = lanes[-1] if rev else lanes[0]
                for fwd in (True, False):
                    go, _ = ends(first, fwd)
                    d = math.dist(pos, go)
                    if (
                        headland_space is not None
                        and headland_space.component(*into_headland(go)) != zone
                    ):
                        d += 1e6  # only reachable across the crop: last resort
                    if best is None or d < best[0]:
                        best = (d, ci, rev, fwd)
        assert best is not None
        _, ci, rev, fwd = best
        todo.remove(ci)
        lanes = lay.cells[ci].lanes[::-1] if rev else lay.cells[ci].lanes
        for k, lane in enumerate(lanes):
            start, end = ends(lane, fwd)
            path = route(pos, start)
            b.move(path, "transition" if k == 0 else "turn")
            # the lane, cut at its samples in the order of travel
            stops = sorted(
                by_lane.get(lane_id[id(lane)], []), key=lambda s: s.along, reverse=not fwd
            )
            at_pt = start
            for smp in stops:
                b.lane(at_pt, (smp.x, smp.y), fwd, stop=True, photo=smp.id)
                at_pt = (smp.x, smp.y)
            b.lane(at_pt, end, fwd, stop=False, photo=None)
            pos = end
            fwd = not fwd

    stats = _stats(lay, b, cropped, params, len(samples))
    fence = Geofence(boundary=[(round(x, 3), round(y, 3)) for x, y in fld.boundary.exterior.coords])
    first_pot = b.legs[0].potential
    theta = (
        first_pot.target.theta
        if isinstance(first_pot, PointPotential)
        else first_pot.heading
        if isinstance(first_pot, LinePotential)
        else 0.0
    )
    mission = Mission(
        frame=fld.projector.frame,
        legs=b.legs,
        waypoints=b.waypoints,
        stats=stats,
        geofence=fence,
        set_off=Pose2D(x=set_off[0], y=set_off[1], theta=theta),  # facing its first leg
    ).with_id()
    outer = Polygon(fld.boundary.exterior)
    headland = outer.difference(outer.buffer(-crop.headland_m, join_style="mitre"))
    return Plan(mission, fld, lay, samples, b.pieces, headland, set_off)


def _stats(
    lay: Layout, b: _Builder, cropped: BaseGeometry, params: VehicleParams, n_samples: int
) -> MissionStats:
    fr = lay.frame
    t2 = params.track / 2
    swaths = [
        # a hair of overlap: a union of exactly touching strips can lose area in GEOS
        fr.line(lane.across, lane.a0, lane.a1).buffer(t2 + 1e-4, cap_style="flat")
        for lane in lay.lanes
    ]
    covered = shapely.union_all(swaths).intersection(cropped).area if swaths else 0.0
    crossings = wheel_crossings(b.pieces, lay, params)
    return MissionStats(
        cropped_area_m2=float(cropped.area),
        covered_area_m2=float(covered),
        coverage=float(covered / cropped.area),
        path_length_m=b.path_length,
        estimated_time_s=b.time_s,
        samples=n_samples,
        turns=b.turns,
        transitions=b.transitions,
        lanes=len(lay.lanes),
        cells=len(lay.cells),
        wheel_crossings_in_crop=crossings,
    )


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

"""The headland: where the vehicle's centre may go, where it gets on and off the lanes, and the
routes between them.

The vehicle keeps its footprint's half-diagonal plus a margin from the boundary and the holes
(`Headland.free`); in turns it also keeps the half-diagonal off the crop (`Headland.turns`), so
no wheel can reach a row whatever the direction of the move. Each lane is extended into the
headland at both ends until the whole footprint is out of the cropped area (or as far as the
field allows). Between lanes and cells the route goes through the headland where it can, and
otherwise across the crop (its wheel crossings are counted by `planner.stats`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import shapely
from shapely.geometry import Point as ShapelyPoint
from shapely.geometry import Polygon
from shapely.geometry.base import BaseGeometry
from shapely.ops import nearest_points

from planner.field import FieldError
from planner.lanes import Lane, Layout, Point
from planner.route import FreeSpace
from protocol.vehicle import VehicleParams

# width of the ring around holes in which the vehicle's centre can turn [m]
TURN_RING_M = 0.5


@dataclass(frozen=True)
class Footprint:
    """The vehicle's outline: wheel centres plus a wheel radius lengthwise, the track plus a
    wheel's width across [m]."""

    length: float
    width: float

    @classmethod
    def of(cls, params: VehicleParams) -> Footprint:
        return cls(params.wheelbase + 2 * params.r_w, params.track + params.wheel_width)

    @property
    def radius(self) -> float:
        return 0.5 * math.hypot(self.length, self.width)


@dataclass(frozen=True)
class Clearance:
    """How far the vehicle's centre keeps [m]: `boundary` from the boundary and the holes,
    `crop` from the crop while it turns."""

    boundary: float
    crop: float

    @classmethod
    def of(cls, footprint: Footprint, *, margin_m: float) -> Clearance:
        return cls(footprint.radius + margin_m, footprint.radius + 0.01)

    @property
    def hole_padding(self) -> float:
        """How far the crop keeps from holes: both clearances and a ring to turn in (more than
        half the vehicle's width)."""
        return self.boundary + self.crop + TURN_RING_M


class Headland:
    """Free space for the vehicle's centre in the field (`free`) and, inside it, off the
    crop (`turns`; None when the field leaves no such room)."""

    def __init__(self, boundary: Polygon, cropped: BaseGeometry, clearance: Clearance) -> None:
        self.boundary = boundary
        self.cropped = cropped
        self.clearance = clearance
        self.free = FreeSpace(boundary, clearance.boundary)
        self.turns: FreeSpace | None
        try:
            self.turns = FreeSpace(
                boundary, clearance.boundary, blocked=cropped.buffer(clearance.crop)
            )
        except FieldError:
            self.turns = None
        self._zones: dict[Point, int | None] = {}

    def set_off(self, entry: Point | None) -> Point:
        """Where the vehicle sets off from the field access point `entry` (None: the
        boundary's first vertex): the point itself, or the free-space point nearest it."""
        if entry is None:
            v0 = self.boundary.exterior.coords[0]
            entry = (float(v0[0]), float(v0[1]))
        if self.free.contains(*entry):
            return entry
        q = nearest_points(self.free.geom, ShapelyPoint(entry))[0]
        return (float(q.x), float(q.y))

    def route(self, a: Point, b: Point) -> list[Point]:
        """The centre's path a -> b as its corners (a and b included): through the headland
        where possible; an end that could not get off the crop steps to the nearest headland
        point first (only such steps can cross rows)."""
        if self.turns is not None:
            a2, b2 = self._into_turns(a), self._into_turns(b)
            if self.free.clear(a, a2) and self.free.clear(b2, b):
                try:
                    middle = self.turns.path(a2, b2)
                    pts = ([a] if a2 != a else []) + middle + ([b] if b2 != b else [])
                    return [p for k, p in enumerate(pts) if k == 0 or p != pts[k - 1]]
                except FieldError:
                    pass
        return self.free.path(a, b)  # across the crop

    def joined(self, a: Point, b: Point) -> bool:
        """Whether a and b open onto the same part of the headland (always, without one)."""
        return self.turns is None or self._zone(a) == self._zone(b)

    def _zone(self, p: Point) -> int | None:
        assert self.turns is not None
        if p not in self._zones:
            self._zones[p] = self.turns.component(*self._into_turns(p))
        return self._zones[p]

    def _into_turns(self, p: Point) -> Point:
        assert self.turns is not None
        if self.turns.contains(*p):
            return p
        q = nearest_points(self.turns.geom, ShapelyPoint(p))[0]
        return (float(q.x), float(q.y))


@dataclass(frozen=True)
class LaneEnds:
    """Where the vehicle gets on and off each lane of a layout, both ways round."""

    layout: Layout
    points: np.ndarray  # (4, n, 2): forward on, forward off, backward on, backward off
    headland: Headland

    def of(self, lane: Lane, *, forward: bool) -> tuple[Point, Point]:
        """Where the vehicle gets on `lane` and off it, driving it along the rows (+u,
        `forward`) or against them."""
        i, k = self.layout.position(lane), 0 if forward else 2
        on, off = self.points[k, i], self.points[k + 1, i]
        return (float(on[0]), float(on[1])), (float(off[0]), float(off[1]))

    def joined(self, a: Point, b: Point) -> bool:
        """Whether the vehicle can go from a to b through the headland (without crossing the
        crop)."""
        return self.headland.joined(a, b)


def lane_ends(layout: Layout, headland: Headland, *, reach: float) -> LaneEnds:
    """Every lane's ends extended into the headland, both ways round, at most `reach` [m]."""
    n = len(layout.lanes)
    fr = layout.frame
    a0s = np.array([fr.point(lane.a0, lane.across) for lane in layout.lanes]).reshape(-1, 2)
    a1s = np.array([fr.point(lane.a1, lane.across) for lane in layout.lanes]).reshape(-1, 2)
    u = np.array(fr.u)
    # forward: on at a0 going -u, off at a1 going +u; backward: on at a1 (+u), off at a0 (-u)
    pts = np.concatenate([a0s, a1s, a1s, a0s])
    dirs = np.concatenate([np.tile(-u, (n, 1)), np.tile(u, (n, 1)),
                           np.tile(u, (n, 1)), np.tile(-u, (n, 1))])  # fmt: skip
    too_close = shapely.buffer(headland.cropped, headland.clearance.crop + 0.01)
    shapely.prepare(too_close)
    got = _extend_all(
        pts,
        dirs,
        too_close=too_close,
        too_close_edge=shapely.boundary(too_close),
        longest=reach,
        free=headland.free,
    )
    return LaneEnds(layout, got.reshape(4, n, 2), headland)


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


def headland_strip(boundary: Polygon, width: float) -> BaseGeometry:
    """The headland for display: the band `width` [m] inside the outer boundary."""
    outer = Polygon(boundary.exterior)
    return outer.difference(outer.buffer(-width, join_style="mitre"))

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
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import shapely
from shapely.geometry import Point as ShapelyPoint
from shapely.geometry import Polygon
from shapely.geometry.base import BaseGeometry
from shapely.ops import nearest_points

from planner.field import FieldError
from planner.lanes import Frame2, Lane, Layout, Point, chords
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

    def routes(self, moves: Sequence[tuple[Point, Point]]) -> list[list[Point]]:
        """`route` of each (a, b), the straight ones found in a few bulk queries (a plan's
        turns are mostly a straight crab; only the rest are searched one by one)."""
        if not moves:
            return []
        a = np.array([m[0] for m in moves], dtype=float).reshape(-1, 2)
        b = np.array([m[1] for m in moves], dtype=float).reshape(-1, 2)
        straight = np.zeros(len(moves), dtype=bool)
        if self.turns is not None:
            inside = self.turns.contains_all(a) & self.turns.contains_all(b)
            straight = inside & self.turns.clear_all(a, b)
        out: list[list[Point]] = []
        for k, (pa, pb) in enumerate(moves):
            out.append([pa, pb] if straight[k] else self.route(pa, pb))
        return out

    def joined(self, a: Point, b: Point) -> bool:
        """Whether a and b open onto the same part of the headland (always, without one)."""
        return self.turns is None or self._zone(a) == self._zone(b)

    def zone(self, p: Point) -> int | None:
        """Which part of the headland p opens onto (None: no headland, or none near)."""
        return None if self.turns is None else self._zone(p)

    def zones(self, pts: np.ndarray) -> np.ndarray:
        """`zone` of each of the (n, 2) points, -1 for None: (n,) int."""
        if self.turns is None:
            return np.full(len(pts), -1, dtype=np.int64)
        return self.turns.components(self.turns.nearest(pts))

    def transits(self, pts: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """About how long the way between each two of the (n, 2) points `pts` is, through the
        headland where they open onto the same part of it (else straight), and whether it is
        through the headland: (n, n) lengths [m], (n, n) bool. For costing orders."""
        pts = np.asarray(pts, dtype=float).reshape(-1, 2)
        straight = np.hypot(pts[:, None, 0] - pts[None, :, 0], pts[:, None, 1] - pts[None, :, 1])
        if self.turns is None:
            return straight, np.ones(straight.shape, dtype=bool)
        # a lane's end is where one lane is got off and, the other way round, on
        uniq, back = np.unique(pts, axis=0, return_inverse=True)
        back = back.reshape(-1)
        inner = self.turns.nearest(uniq)
        step = np.hypot(*(inner - uniq).T)
        through = self.turns.lengths(inner) + step[:, None] + step[None, :]
        zone = self.turns.components(inner)
        same = (zone[:, None] == zone[None, :]) & (zone[:, None] >= 0)
        ok = same & np.isfinite(through)
        joined = ok[np.ix_(back, back)]
        through = through[np.ix_(back, back)]
        return np.where(joined, through, straight), joined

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

    def zone(self, p: Point) -> int | None:
        """The part of the headland p opens onto (`Headland.zone`)."""
        return self.headland.zone(p)


def lane_ends(layout: Layout, headland: Headland, *, reach: float) -> LaneEnds:
    """Every lane's ends extended into the headland, both ways round, at most `reach` [m]:
    from each end along its lane, the nearest point outside the crop grown by the
    footprint's half-diagonal (so the whole footprint is off the rows for the turn), within
    the free space; the end itself where there is no room. All at once, along the lanes'
    lines: a plan has thousands."""
    n = len(layout.lanes)
    fr = layout.frame
    across = np.array([lane.across for lane in layout.lanes])
    offsets, line = np.unique(across, return_inverse=True)
    line = line.reshape(-1)
    a0 = np.array([lane.a0 for lane in layout.lanes])
    a1 = np.array([lane.a1 for lane in layout.lanes])
    too_close = shapely.buffer(headland.cropped, headland.clearance.crop + 0.01)
    shapely.prepare(too_close)
    # off at a1 going +u (forward off, backward on), off at a0 going -u (the other two)
    ahead = _extend(fr, offsets, line, a1, +1.0, too_close, headland.free, reach)
    behind = _extend(fr, offsets, line, a0, -1.0, too_close, headland.free, reach)
    pts = np.stack([_xy(fr, behind, across), _xy(fr, ahead, across)])
    return LaneEnds(layout, pts[[0, 1, 1, 0]].reshape(4, n, 2), headland)


def _xy(fr: Frame2, along: np.ndarray, across: np.ndarray) -> np.ndarray:
    (ux, uy), (nx, ny) = fr.u, fr.n
    return np.column_stack([along * ux + across * nx, along * uy + across * ny])


def _extend(
    fr: Frame2,
    offsets: np.ndarray,
    line: np.ndarray,
    along: np.ndarray,
    sign: float,
    too_close: BaseGeometry,
    free: FreeSpace,
    longest: float,
) -> np.ndarray:
    """The along-position each lane end at `along` on its `line` (index into `offsets`)
    reaches going `sign` u: out of `too_close` by 1 mm if the free space (to 1 mm short of its
    edge) and `longest` allow it, else where it is."""
    xy = _xy(fr, along, offsets[line])

    def off(p: np.ndarray) -> np.ndarray:
        return ~shapely.contains_xy(too_close, p[:, 0], p[:, 1])

    # how far the centre can go (to 1 mm short of the free space's edge)
    to_edge = _next_crossing(free.grown, fr, offsets, line, along, sign)
    far = np.where(free.contains_all(xy), np.clip(to_edge - 1e-3, 0.0, longest), 0.0)
    # no room to get off the crop (do not drive into it either), or already off it: the end
    stay = (far <= 0.0) | ~off(_xy(fr, along + sign * far, offsets[line])) | off(xy)
    # where the way out first leaves `too_close`, 1 mm beyond
    leave = _next_crossing(too_close, fr, offsets, line, along, sign)
    d = np.minimum(leave + 1e-3, far)
    return np.where(stay, along, along + sign * d)


def _next_crossing(
    geom: BaseGeometry,
    fr: Frame2,
    offsets: np.ndarray,
    line: np.ndarray,
    along: np.ndarray,
    sign: float,
) -> np.ndarray:
    """How far from `along` on each lane's line, going `sign` u, the line next crosses the
    boundary of `geom` (more than 1e-9 on; inf if it does not)."""
    k, c0, c1 = chords(geom, fr, offsets)
    ends_k = np.concatenate([k, k])
    ends_a = np.concatenate([c0, c1])
    if len(ends_a) == 0:
        return np.full(len(along), np.inf)
    # one sorted key, line by line and along each: (line, along) as line * span + along
    lo = min(float(ends_a.min()), float(along.min())) - 1.0
    span = max(float(ends_a.max()), float(along.max())) - lo + 2.0
    key = ends_k * span + (ends_a - lo)
    order = np.argsort(key, kind="stable")
    key, ends_a, ends_k = key[order], ends_a[order], ends_k[order]
    q = line * span + (along - lo)
    out = np.full(len(along), np.inf)
    if sign > 0:
        pos = np.searchsorted(key, q + 1e-9, side="right")
        ok = pos < len(key)
        ok[ok] &= ends_k[pos[ok]] == line[ok]
        out[ok] = ends_a[pos[ok]] - along[ok]
    else:
        pos = np.searchsorted(key, q - 1e-9, side="left") - 1
        ok = pos >= 0
        ok[ok] &= ends_k[pos[ok]] == line[ok]
        out[ok] = along[ok] - ends_a[pos[ok]]
    return out


def headland_strip(boundary: Polygon, width: float) -> BaseGeometry:
    """The headland for display: the band `width` [m] inside the outer boundary."""
    outer = Polygon(boundary.exterior)
    return outer.difference(outer.buffer(-width, join_style="mitre"))

"""Crop rows, driven lanes and their decomposition into cells.

Rows run along the sowing direction u (local angle `heading`), spaced s; n = track / s must be
whole. The vehicle straddles n rows with each wheel pair centred in an inter-row space: its
centre line is over the middle row when n is odd and between the two middle rows when n is
even, i.e. at c_0 = r_0 + (n - 1) s / 2 from the first row r_0. Every lane is driven, at a
pitch of one track: the wheels of neighbouring lanes then use the same inter-row spaces, so
the whole field is traversed with the wheels in only every n-th inter-row space, and every row
passes under the camera (the grid sampling then picks which lanes to photograph).

Lanes are the lines at those offsets clipped to the cropped area (the field minus its headland
minus the padded holes), so a hole splits a lane. Consecutive lane pieces whose extents overlap
form a cell (a boustrophedon decomposition); a cell is driven as a snake.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field
from functools import cached_property

import shapely
from shapely.geometry import LineString, MultiLineString, Polygon
from shapely.geometry.base import BaseGeometry

from geo import Projector
from planner.field import FieldError
from protocol.plan import CropSpec

Point = tuple[float, float]

_MIN_LANE_M = 1.0
_JOIN_GAP_M = 0.1
# neighbouring lanes that end at most this far apart along the rows are in one cell [m]
MAX_END_JUMP_M = 10.0
# how far the quadrilateral between two lane pieces may stray off the crop for them to be
# neighbours [m] (the crop's outline is a buffer's: a few mm off straight)
_HULL_TOLERANCE_M = 0.01


@dataclass(frozen=True)
class Frame2:
    """The row frame: u along the rows, n to their left; `along`/`across` coordinates."""

    heading: float

    @property
    def u(self) -> tuple[float, float]:
        return (math.cos(self.heading), math.sin(self.heading))

    @property
    def n(self) -> tuple[float, float]:
        return (-math.sin(self.heading), math.cos(self.heading))

    def across(self, x: float, y: float) -> float:
        nx, ny = self.n
        return nx * x + ny * y

    def along(self, x: float, y: float) -> float:
        ux, uy = self.u
        return ux * x + uy * y

    def point(self, along: float, across: float) -> tuple[float, float]:
        ux, uy = self.u
        nx, ny = self.n
        return (along * ux + across * nx, along * uy + across * ny)

    def line(self, across: float, a0: float, a1: float) -> LineString:
        return LineString([self.point(a0, across), self.point(a1, across)])


def rows_per_lane(track: float, row_spacing: float) -> int:
    n = track / row_spacing
    k = round(n)
    if k < 1 or abs(n - k) > 1e-6 * max(1.0, n):
        choices = ", ".join(f"{track / i:.4g}" for i in range(1, 5))
        raise FieldError(
            f"row spacing {row_spacing:g} m is not the vehicle's track ({track:g} m) divided by a "
            f"whole number (for example {choices} m)",
            loc=("row_spacing",),
        )
    return k


@dataclass
class Lane:
    """One lane piece: at `across`, from `a0` to `a1` along the rows (a0 < a1)."""

    index: int  # the lane's number across the field
    across: float
    a0: float
    a1: float
    cell: int = -1

    @property
    def length(self) -> float:
        return self.a1 - self.a0


@dataclass
class Cell:
    index: int
    lanes: list[Lane] = field(default_factory=list)


@dataclass(frozen=True)
class Layout:
    frame: Frame2
    cropped: BaseGeometry
    rows: list[LineString]
    lanes: list[Lane]
    cells: list[Cell]
    row_offsets: list[float]

    def position(self, lane: Lane) -> int:
        """Where `lane` is in `lanes` (by identity: two lane pieces can be equal)."""
        return self._positions[id(lane)]

    @cached_property
    def _positions(self) -> dict[int, int]:
        return {id(lane): i for i, lane in enumerate(self.lanes)}


def row_direction(
    crop: CropSpec, projector: Projector, *, at: Point = (0.0, 0.0)
) -> tuple[float, float | None]:
    """The rows' local heading, and the across offset of a row through the AB line (None
    without one: the layout then places the first row). A sowing direction is a true bearing:
    it is turned into the grid frame at `at` (a point of the field: the convergence changes by
    about 0.01 deg per km across a field)."""
    if crop.ab_line is not None:
        ab = crop.ab_line
        ax, ay = projector.point_to_local(ab.lon_a, ab.lat_a)
        bx, by = projector.point_to_local(ab.lon_b, ab.lat_b)
        heading = math.atan2(by - ay, bx - ax)
        return heading, -math.sin(heading) * ax + math.cos(heading) * ay
    assert crop.sowing_direction_deg is not None
    return projector.grid_heading(at[0], at[1], crop.sowing_direction_deg), None


def _segments(geom: BaseGeometry) -> list[LineString]:
    if geom.is_empty:
        return []
    if isinstance(geom, LineString):
        return [geom]
    if isinstance(geom, MultiLineString):
        return list(geom.geoms)
    return [g for g in getattr(geom, "geoms", []) if isinstance(g, LineString)]


def layout(
    cropped: BaseGeometry,
    *,
    heading: float,
    row_spacing: float,
    track: float,
    first_row_across: float | None = None,
    can_join: Callable[[Point, Point], bool] | None = None,
) -> Layout:
    """Rows, lanes and cells of the cropped area.

    `first_row_across`: a row's offset from an AB line; None puts the first row half a row
    spacing inside the cropped area's first edge. `can_join(a, b)`: whether the vehicle can
    drive straight through a gap of the crop from a to b along a lane (then the two pieces are
    one lane).
    """
    fr = Frame2(heading)
    n = rows_per_lane(track, row_spacing)
    coords = [c for poly in getattr(cropped, "geoms", [cropped]) for c in poly.exterior.coords]
    across = [fr.across(x, y) for x, y in coords]
    along = [fr.along(x, y) for x, y in coords]
    lo, hi = min(across), max(across)
    a_lo, a_hi = min(along) - 1.0, max(along) + 1.0
    if first_row_across is None:
        r0 = lo + row_spacing / 2
    else:  # the row through the AB line, moved to the first one inside the cropped area
        r0 = first_row_across + math.ceil((lo - first_row_across) / row_spacing) * row_spacing
    row_offsets = []
    rows: list[LineString] = []
    k = 0
    while r0 + k * row_spacing <= hi:
        off = r0 + k * row_spacing
        row_offsets.append(off)
        rows.extend(_segments(fr.line(off, a_lo, a_hi).intersection(cropped)))
        k += 1
    lanes: list[Lane] = []
    c0 = r0 + (n - 1) * row_spacing / 2
    j = 0
    while c0 + j * track - (n - 1) * row_spacing / 2 <= hi:
        c = c0 + j * track
        pieces = _segments(fr.line(c, a_lo, a_hi).intersection(cropped))
        spans = sorted(
            (min(e), max(e)) for e in ([fr.along(x, y) for x, y in g.coords] for g in pieces)
        )
        merged: list[list[float]] = []
        for a0, a1 in spans:  # a line grazing a vertex comes back in touching pieces
            if merged and (
                a0 - merged[-1][1] < _JOIN_GAP_M
                or (can_join is not None and can_join(fr.point(merged[-1][1], c), fr.point(a0, c)))
            ):
                merged[-1][1] = max(merged[-1][1], a1)
            else:
                merged.append([a0, a1])
        lanes.extend(Lane(j, c, a0, a1) for a0, a1 in merged if a1 - a0 >= _MIN_LANE_M)
        j += 1
    return Layout(fr, cropped, rows, lanes, _cells(lanes, fr, cropped), row_offsets)


def _cells(lanes: list[Lane], frame: Frame2, cropped: BaseGeometry) -> list[Cell]:
    """Group lane pieces into cells (a boustrophedon decomposition): a piece joins the cell of
    the one piece in the previous lane it neighbours, when that piece neighbours nothing else
    in this lane (no split or merge); otherwise it starts a new cell.

    Two pieces of neighbouring lanes are neighbours when their extents overlap and end near
    each other's (a snake turns at both ends), or when the crop holds the quadrilateral
    between them: along an edge nearly parallel to the rows their ends lie far apart, yet the
    crop is convex there (so a convex field is one cell in any direction), whereas at a step
    of the boundary the quadrilateral leaves the crop."""
    cells: list[Cell] = []
    by_lane: dict[int, list[Lane]] = {}
    for lane in lanes:
        by_lane.setdefault(lane.index, []).append(lane)
    inside = shapely.buffer(cropped, _HULL_TOLERANCE_M)
    shapely.prepare(inside)

    def neighbours(a: Lane, b: Lane) -> bool:
        if (
            min(a.a1, b.a1) - max(a.a0, b.a0) > 0.5
            and abs(a.a0 - b.a0) <= MAX_END_JUMP_M
            and abs(a.a1 - b.a1) <= MAX_END_JUMP_M
        ):
            return True
        quad = Polygon(
            [
                frame.point(a.a0, a.across),
                frame.point(a.a1, a.across),
                frame.point(b.a1, b.across),
                frame.point(b.a0, b.across),
            ]
        )
        return bool(inside.contains(quad))

    prev: list[Lane] = []
    for j in sorted(by_lane):
        cur = by_lane[j]
        if prev and j != prev[0].index + 1:
            prev = []
        for lane in cur:
            ups = [p for p in prev if neighbours(p, lane)]
            if len(ups) == 1 and sum(neighbours(ups[0], o) for o in cur) == 1:
                lane.cell = ups[0].cell
                cells[lane.cell].lanes.append(lane)
            else:
                lane.cell = len(cells)
                cells.append(Cell(lane.cell, [lane]))
        prev = cur
    return cells


def crop_layout(
    cropped: BaseGeometry,
    crop: CropSpec,
    *,
    projector: Projector,
    track: float,
    can_join: Callable[[Point, Point], bool] | None = None,
) -> Layout:
    """The layout of `crop`'s rows (in its direction, or through its AB line) on the cropped
    area; FieldError when no lane fits."""
    c = cropped.centroid
    heading, first_row = row_direction(crop, projector, at=(float(c.x), float(c.y)))
    lay = layout(
        cropped,
        heading=heading,
        row_spacing=crop.row_spacing,
        track=track,
        first_row_across=first_row,
        can_join=can_join,
    )
    if not lay.lanes:
        raise FieldError("no lane fits in the cropped area")
    return lay


def cropped_area(boundary: Polygon, *, headland: float, hole_padding: float) -> BaseGeometry:
    """The field minus its headland, minus its holes padded by `hole_padding`."""
    outer: BaseGeometry = Polygon(boundary.exterior).buffer(-headland, join_style="mitre")
    blocked: list[BaseGeometry] = [Polygon(r).buffer(hole_padding) for r in boundary.interiors]
    if blocked:
        outer = outer.difference(shapely.union_all(blocked))
    if outer.is_empty or outer.area < 1.0:
        raise FieldError(
            f"nothing is left to crop inside a {headland:g} m headland", loc=("headland_m",)
        )
    return outer

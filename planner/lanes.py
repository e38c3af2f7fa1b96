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

import numpy as np
import shapely
from shapely.geometry import LineString, Polygon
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
    # an absolute tolerance: one relative to n would take any tiny spacing
    if k < 1 or abs(n - k) > 1e-6:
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


def chords(
    geom: BaseGeometry, frame: Frame2, offsets: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Where the lines along the rows at the (sorted) across `offsets` lie inside `geom` (a
    polygon or several): (k, a0, a1) of each piece, by line k and along it. A scan of the
    rings' edges by the even-odd rule, each edge half-open across (a line through a vertex
    crosses it once): one pass over the crossings, not a polygon clipping per line."""
    count = len(offsets)
    rings = [
        np.asarray(r.coords, dtype=float)
        for poly in getattr(geom, "geoms", [geom])
        if isinstance(poly, Polygon)
        for r in (poly.exterior, *poly.interiors)
    ]
    if not rings or count <= 0:
        return np.zeros(0, dtype=np.int64), np.zeros(0), np.zeros(0)
    p = np.concatenate([r[:-1] for r in rings])
    q = np.concatenate([r[1:] for r in rings])
    (ux, uy), (nx, ny) = frame.u, frame.n
    x0, x1 = p @ (ux, uy), q @ (ux, uy)
    y0, y1 = p @ (nx, ny), q @ (nx, ny)
    lo, hi = np.minimum(y0, y1), np.maximum(y0, y1)
    # the lines each edge may cross (one more either side), then the exact half-open test on
    # the same offsets every edge sees
    k0 = np.clip(np.searchsorted(offsets, lo, side="left") - 1, 0, count)
    k1 = np.clip(np.searchsorted(offsets, hi, side="right") + 1, 0, count)
    n = np.maximum(k1 - k0, 0)
    edge = np.repeat(np.arange(len(p)), n)
    k = np.repeat(k0, n) + (np.arange(n.sum()) - np.repeat(np.cumsum(n) - n, n))
    off = offsets[k]
    hit = (off >= lo[edge]) & (off < hi[edge])
    edge, k, off = edge[hit], k[hit], off[hit]
    t = (off - y0[edge]) / (y1[edge] - y0[edge])
    a = x0[edge] + t * (x1[edge] - x0[edge])
    order = np.lexsort((a, k))
    k, a = k[order], a[order]
    return k[0::2], a[0::2], a[1::2]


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
    coords = np.array(
        [c for poly in getattr(cropped, "geoms", [cropped]) for c in poly.exterior.coords]
    )
    across = coords @ np.array(fr.n)
    lo, hi = float(across.min()), float(across.max())
    if first_row_across is None:
        r0 = lo + row_spacing / 2
    else:  # the row through the AB line, moved to the first one inside the cropped area
        r0 = first_row_across + math.ceil((lo - first_row_across) / row_spacing) * row_spacing
    n_rows = max(0, math.floor((hi - r0) / row_spacing) + 1)
    row_offsets = [r0 + k * row_spacing for k in range(n_rows)]
    k, a0, a1 = chords(cropped, fr, np.array(row_offsets))
    keep = a1 - a0 > 1e-9
    c = np.array(row_offsets)[k[keep]] if n_rows else np.zeros(0)
    ends = np.stack([_points(fr, a0[keep], c), _points(fr, a1[keep], c)], axis=1)
    rows: list[LineString] = list(np.asarray(shapely.linestrings(ends))) if len(ends) else []
    c0 = r0 + (n - 1) * row_spacing / 2
    n_lanes = max(0, math.floor((hi + (n - 1) * row_spacing / 2 - c0) / track) + 1)
    lanes: list[Lane] = []
    lane_offsets = [c0 + j * track for j in range(n_lanes)]
    j_all, b0, b1 = chords(cropped, fr, np.array(lane_offsets))
    starts = np.searchsorted(j_all, np.arange(n_lanes + 1))
    for j, cj in enumerate(lane_offsets):
        merged: list[list[float]] = []
        for s0, s1 in zip(
            b0[starts[j] : starts[j + 1]].tolist(),
            b1[starts[j] : starts[j + 1]].tolist(),
            strict=True,
        ):
            # a line grazing a vertex comes back in touching pieces
            if merged and (
                s0 - merged[-1][1] < _JOIN_GAP_M
                or (
                    can_join is not None and can_join(fr.point(merged[-1][1], cj), fr.point(s0, cj))
                )
            ):
                merged[-1][1] = max(merged[-1][1], s1)
            else:
                merged.append([s0, s1])
        lanes.extend(Lane(j, cj, s0, s1) for s0, s1 in merged if s1 - s0 >= _MIN_LANE_M)
    return Layout(fr, cropped, rows, lanes, _cells(lanes, fr, cropped), row_offsets)


def _points(fr: Frame2, along: np.ndarray, across: np.ndarray) -> np.ndarray:
    """`fr.point` of each (along, across): (n, 2)."""
    (ux, uy), (nx, ny) = fr.u, fr.n
    return np.column_stack([along * ux + across * nx, along * uy + across * ny])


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
    known: dict[tuple[int, int], bool] = {}

    def neighbours(a: Lane, b: Lane) -> bool:
        key = (id(a), id(b))
        if key not in known:
            known[key] = _neighbours(a, b)
        return known[key]

    def _neighbours(a: Lane, b: Lane) -> bool:
        overlap = min(a.a1, b.a1) - max(a.a0, b.a0)
        if (
            overlap > 0.5
            and abs(a.a0 - b.a0) <= MAX_END_JUMP_M
            and abs(a.a1 - b.a1) <= MAX_END_JUMP_M
        ):
            return True
        # apart along the rows, only the one piece of each lane can continue the other
        if overlap <= 0.0 and (len(by_lane[a.index]) > 1 or len(by_lane[b.index]) > 1):
            return False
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

"""Collision-free paths in the field for the vehicle's centre: a visibility graph on free space.

Free space is the field shrunk by the vehicle's footprint radius plus a margin, minus the holes
grown by the same: any straight move of the centre inside it keeps the whole vehicle inside the
field and off the holes, whatever its heading.
"""

from __future__ import annotations

import heapq
import math
from typing import Any

import shapely
from shapely.geometry import LineString, Point, Polygon
from shapely.geometry.base import BaseGeometry
from shapely.prepared import prep

from planner.field import FieldError


class FreeSpace:
    def __init__(
        self,
        boundary: Polygon,
        clearance: float,
        *,
        blocked: BaseGeometry | None = None,
        simplify: float = 0.25,
    ) -> None:
        """`blocked`: more area the centre must keep out of (e.g. the crop, for headland turns)."""
        outer = Polygon(boundary.exterior).buffer(-clearance, join_style="mitre")
        holes: list[BaseGeometry] = [Polygon(r).buffer(clearance) for r in boundary.interiors]
        if blocked is not None:
            holes.append(blocked)
        free = outer.difference(shapely.union_all(holes)) if holes else outer
        if free.is_empty:
            raise FieldError("the field is too narrow for the vehicle anywhere")
        self.geom: BaseGeometry = free
        self._grown = shapely.buffer(free, 1e-6)
        shapely.prepare(self._grown)  # one index for every containment query
        self._edge = shapely.boundary(self._grown)
        # graph nodes: the corners of the (slightly shrunk, simplified) free space
        inner = free.buffer(-1e-3).simplify(simplify)
        self._nodes: list[tuple[float, float]] = []
        for poly in getattr(inner, "geoms", [inner]):
            if isinstance(poly, Polygon):
                for ring in (poly.exterior, *poly.interiors):
                    self._nodes.extend(ring.coords[:-1])
        self._adj: dict[int, list[tuple[int, float]]] | None = None
        self._parts: list[Any] | None = None

    def component(self, x: float, y: float) -> int | None:
        """Which connected piece of free space (x, y) is in (None: outside)."""
        if self._parts is None:
            polys = list(getattr(self.geom, "geoms", [self.geom]))
            self._parts = [prep(p.buffer(1e-6)) for p in polys]
        pt = Point(x, y)
        for i, part in enumerate(self._parts):
            if part.contains(pt):
                return i
        return None

    def contains(self, x: float, y: float) -> bool:
        return bool(shapely.contains_xy(self._grown, x, y))

    @property
    def edge(self) -> BaseGeometry:
        """The boundary of the free space (grown by 1e-6 m, as `contains` sees it)."""
        return self._edge

    def contains_all(self, xy: Any) -> Any:
        """`contains` of each point of (n, 2) xy: (n,) bool."""
        return shapely.contains_xy(self._grown, xy[:, 0], xy[:, 1])

    def clear(self, a: tuple[float, float], b: tuple[float, float]) -> bool:
        """Can the centre move straight from a to b?"""
        if a == b:
            return self.contains(*a)
        return bool(shapely.contains(self._grown, LineString([a, b])))

    def _graph(self) -> dict[int, list[tuple[int, float]]]:
        if self._adj is None:
            nodes = self._nodes
            adj: dict[int, list[tuple[int, float]]] = {i: [] for i in range(len(nodes))}
            for i in range(len(nodes)):
                for j in range(i + 1, len(nodes)):
                    if self.clear(nodes[i], nodes[j]):
                        d = math.dist(nodes[i], nodes[j])
                        adj[i].append((j, d))
                        adj[j].append((i, d))
            self._adj = adj
        return self._adj

    def path(self, a: tuple[float, float], b: tuple[float, float]) -> list[tuple[float, float]]:
        """Shortest path a -> b for the centre, as its corner points (a and b included)."""
        if self.clear(a, b):
            return [a, b]
        for p in (a, b):
            if not self.contains(*p):
                raise FieldError(
                    f"no room for the vehicle at ({p[0]:.1f}, {p[1]:.1f}) in the field"
                )
        adj = self._graph()
        nodes = self._nodes
        start, goal = len(nodes), len(nodes) + 1
        links_a = [(i, math.dist(a, q)) for i, q in enumerate(nodes) if self.clear(a, q)]
        links_b = {i: math.dist(q, b) for i, q in enumerate(nodes) if self.clear(q, b)}
        dist = {start: 0.0}
        back: dict[int, int] = {}
        heap = [(0.0, start)]
        while heap:
            d, i = heapq.heappop(heap)
            if i == goal:
                break
            if d > dist.get(i, math.inf):
                continue
            edges = links_a if i == start else adj[i]
            if i in links_b:
                edges = [*edges, (goal, links_b[i])]
            for j, w in edges:
                nd = d + w
                if nd < dist.get(j, math.inf):
                    dist[j] = nd
                    back[j] = i
                    heapq.heappush(heap, (nd, j))
        if goal not in back:
            raise FieldError(
                f"no path for the vehicle from ({a[0]:.1f}, {a[1]:.1f}) to "
                f"({b[0]:.1f}, {b[1]:.1f}) inside the field: is a headland or a gap too narrow?"
            )
        out = [b]
        i = back[goal]
        while i != start:
            out.append(nodes[i])
            i = back[i]
        out.append(a)
        return out[::-1]

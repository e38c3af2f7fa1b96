"""Collision-free paths in the field for the vehicle's centre: a visibility graph on free space.

Free space is the field shrunk by the vehicle's footprint radius plus a margin, minus the holes
grown by the same: any straight move of the centre inside it keeps the whole vehicle inside the
field and off the holes, whatever its heading.
"""

from __future__ import annotations

import heapq
import math
from typing import Any

import numpy as np
import shapely
from shapely.geometry import LineString, Polygon
from shapely.geometry.base import BaseGeometry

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
        # graph nodes: the corners of the (slightly shrunk, simplified) free space
        inner = free.buffer(-1e-3).simplify(simplify)
        self._nodes: list[tuple[float, float]] = []
        for poly in getattr(inner, "geoms", [inner]):
            if isinstance(poly, Polygon):
                for ring in (poly.exterior, *poly.interiors):
                    self._nodes.extend(ring.coords[:-1])
        self._adj: dict[int, list[tuple[int, float]]] | None = None
        self._parts: list[Any] | None = None

    def _part_list(self) -> list[Any]:
        if self._parts is None:
            polys = list(getattr(self.geom, "geoms", [self.geom]))
            self._parts = [shapely.buffer(p, 1e-6) for p in polys]
            for part in self._parts:
                shapely.prepare(part)
        return self._parts

    def component(self, x: float, y: float) -> int | None:
        """Which connected piece of free space (x, y) is in (None: outside)."""
        for i, part in enumerate(self._part_list()):
            if shapely.contains_xy(part, x, y):
                return i
        return None

    def components(self, xy: np.ndarray) -> np.ndarray:
        """`component` of each point of (n, 2) xy, -1 for None: (n,) int."""
        out = np.full(len(xy), -1, dtype=np.int64)
        for i, part in reversed(list(enumerate(self._part_list()))):  # the first part wins
            out[shapely.contains_xy(part, xy[:, 0], xy[:, 1])] = i
        return out

    def nearest(self, xy: np.ndarray) -> np.ndarray:
        """Each point of (n, 2) xy, or the free-space point nearest it when it is outside."""
        xy = np.asarray(xy, dtype=float).reshape(-1, 2)
        out = xy.copy()
        outside = ~self.contains_all(xy)
        if outside.any():
            lines = shapely.shortest_line(self.geom, shapely.points(xy[outside]))
            out[outside] = shapely.get_coordinates(lines).reshape(-1, 2, 2)[:, 0]
        return out

    def contains(self, x: float, y: float) -> bool:
        return bool(shapely.contains_xy(self._grown, x, y))

    @property
    def grown(self) -> BaseGeometry:
        """The free space grown by 1e-6 m, as `contains` sees it (prepared)."""
        return self._grown

    def contains_all(self, xy: Any) -> Any:
        """`contains` of each point of (n, 2) xy: (n,) bool."""
        return shapely.contains_xy(self._grown, xy[:, 0], xy[:, 1])

    def clear(self, a: tuple[float, float], b: tuple[float, float]) -> bool:
        """Can the centre move straight from a to b?"""
        if a == b:
            return self.contains(*a)
        return bool(shapely.contains(self._grown, LineString([a, b])))

    def clear_all(self, a: np.ndarray, b: np.ndarray) -> np.ndarray:
        """`clear` of each pair of rows of (n, 2) a and b, in one query: (n,) bool."""
        if len(a) == 0:
            return np.zeros(0, dtype=bool)
        same = np.all(a == b, axis=1)
        lines = shapely.linestrings(np.stack([a, b], axis=1))
        ok = np.asarray(shapely.contains(self._grown, lines), dtype=bool)
        if same.any():
            ok[same] = self.contains_all(a[same])
        return ok

    def _graph(self) -> dict[int, list[tuple[int, float]]]:
        if self._adj is None:
            nodes = np.array(self._nodes, dtype=float).reshape(-1, 2)
            adj: dict[int, list[tuple[int, float]]] = {i: [] for i in range(len(nodes))}
            i, j = np.triu_indices(len(nodes), k=1)
            seen = self.clear_all(nodes[i], nodes[j])
            for a, b in zip(i[seen].tolist(), j[seen].tolist(), strict=True):
                d = math.dist(self._nodes[a], self._nodes[b])
                adj[a].append((b, d))
                adj[b].append((a, d))
            self._adj = adj
        return self._adj

    def lengths(self, pts: np.ndarray, *, neighbours: int = 8) -> np.ndarray:
        """About the shortest path lengths between each two of the (n, 2) points `pts` inside
        free space, (n, n), inf where none: on the graph of the points and the free space's
        corners, the corners joined wherever they see each other and each point to the
        `neighbours` nearest nodes it sees (a point's way along a headland goes through the
        lane ends beside it: nearly straight). For costing orders: `path` is exact."""
        n = len(pts)
        corners = np.array(self._nodes, dtype=float).reshape(-1, 2)
        nodes = np.vstack([np.asarray(pts, dtype=float).reshape(-1, 2), corners])
        m = len(nodes)
        d = np.hypot(nodes[:, None, 0] - nodes[None, :, 0], nodes[:, None, 1] - nodes[None, :, 1])
        w = np.full((m, m), np.inf)
        np.fill_diagonal(w, 0.0)
        for a, links in self._graph().items():
            for b, length in links:
                w[n + a, n + b] = length
        k = min(neighbours, m - 1)
        if k > 0 and n > 0:
            near = np.argpartition(d[:n], k, axis=1)[:, : k + 1]
            i = np.repeat(np.arange(n), near.shape[1])
            j = near.ravel()
            keep = i != j
            i, j = i[keep], j[keep]
            seen = self.clear_all(nodes[i], nodes[j])
            w[i[seen], j[seen]] = d[i[seen], j[seen]]
            w[j[seen], i[seen]] = d[i[seen], j[seen]]
            # a point that sees none of its nearest (behind a corner): every corner it sees
            alone = np.isfinite(w[:n]).sum(axis=1) <= 1  # its own diagonal only
            for p in np.flatnonzero(alone).tolist():
                sees = n + np.flatnonzero(
                    self.clear_all(np.tile(nodes[p], (len(corners), 1)), corners)
                )
                w[p, sees] = w[sees, p] = d[p, sees]
        for v in range(m):  # Floyd-Warshall, a row of the matrix at a time
            np.minimum(w, w[:, v : v + 1] + w[v : v + 1, :], out=w)
        return w[:n, :n]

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
        corners = np.array(nodes, dtype=float).reshape(-1, 2)
        sees_a = self.clear_all(np.tile(np.asarray(a, dtype=float), (len(nodes), 1)), corners)
        sees_b = self.clear_all(corners, np.tile(np.asarray(b, dtype=float), (len(nodes), 1)))
        links_a = [(i, math.dist(a, nodes[i])) for i in np.flatnonzero(sees_a).tolist()]
        links_b = {i: math.dist(nodes[i], b) for i in np.flatnonzero(sees_b).tolist()}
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

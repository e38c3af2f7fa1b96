"""WGS84 <-> a field's local metric frame, and true bearings in it.

The local frame is the field's UTM zone (WGS84 / UTM, EPSG 326xx north or 327xx south) shifted
so that a point of the field (the planner takes the boundary's centroid) is the origin: x east,
y north, metres. Its grid north differs from true north by the meridian convergence (about 2
degrees at 5.6 E in zone 31): `Projector.true_bearing` turns a local direction into the bearing
a farmer means.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import shapely
from numpy.typing import NDArray
from pyproj import Geod, Transformer
from shapely.geometry.base import BaseGeometry

from protocol.mission import LocalFrame

_WGS84 = Geod(ellps="WGS84")


@dataclass(frozen=True)
class Projector:
    """WGS84 <-> local frame."""

    frame: LocalFrame
    _fwd: Transformer
    _inv: Transformer

    @classmethod
    def for_point(cls, lon: float, lat: float) -> Projector:
        zone = min(60, max(1, int((lon + 180.0) // 6.0) + 1))
        epsg = (32600 if lat >= 0 else 32700) + zone
        fwd = Transformer.from_crs("EPSG:4326", f"EPSG:{epsg}", always_xy=True)
        inv = Transformer.from_crs(f"EPSG:{epsg}", "EPSG:4326", always_xy=True)
        e0, n0 = fwd.transform(lon, lat)
        frame = LocalFrame(
            crs=f"EPSG:{epsg}",
            origin_lon=lon,
            origin_lat=lat,
            origin_easting=float(e0),
            origin_northing=float(n0),
        )
        return cls(frame, fwd, inv)

    @classmethod
    def from_frame(cls, frame: LocalFrame) -> Projector:
        """The projector of a mission's frame (the vehicle turns its GPS fixes local)."""
        fwd = Transformer.from_crs("EPSG:4326", frame.crs, always_xy=True)
        inv = Transformer.from_crs(frame.crs, "EPSG:4326", always_xy=True)
        return cls(frame, fwd, inv)

    def point_to_wgs84(self, x: float, y: float) -> tuple[float, float]:
        lon, lat = self._inv.transform(
            x + self.frame.origin_easting, y + self.frame.origin_northing
        )
        return float(lon), float(lat)

    def to_local(self, geom: BaseGeometry) -> BaseGeometry:
        def fn(coords: np.ndarray) -> np.ndarray:
            return np.column_stack(self.lonlat_to_local(coords[:, 0], coords[:, 1]))

        return shapely.transform(geom, fn)

    def lonlat_to_local(
        self, lon: NDArray[np.float64], lat: NDArray[np.float64]
    ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Local-frame (x, y) of WGS84 points, in one transformation: `point_to_local` of
        each, as arrays."""
        f = self.frame
        e, n = self._fwd.transform(lon, lat)
        return np.asarray(e) - f.origin_easting, np.asarray(n) - f.origin_northing

    def to_wgs84(self, geom: BaseGeometry) -> BaseGeometry:
        def fn(coords: np.ndarray) -> np.ndarray:
            return np.column_stack(self.xy_to_wgs84(coords[:, 0], coords[:, 1]))

        return shapely.transform(geom, fn)

    def xy_to_wgs84(
        self, x: NDArray[np.float64], y: NDArray[np.float64]
    ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """(lon, lat) of local-frame points (x, y), in one transformation: the numbers
        `to_wgs84` gives a geometry with those coordinates."""
        f = self.frame
        lon, lat = self._inv.transform(x + f.origin_easting, y + f.origin_northing)
        return np.asarray(lon, dtype=np.float64), np.asarray(lat, dtype=np.float64)

    def true_bearing(self, x: float, y: float, theta: float) -> float:
        """The bearing [deg, clockwise from true north, in [0, 360)] of the local-frame
        direction `theta` (counter-clockwise from grid east) at (x, y): the geodesic azimuth
        of a metre along it, so grid convergence and the ellipsoid are both in it."""
        lon, lat = self.point_to_wgs84(x, y)
        lon2, lat2 = self.point_to_wgs84(x + math.cos(theta), y + math.sin(theta))
        return float(_WGS84.inv(lon, lat, lon2, lat2)[0]) % 360.0

    def grid_heading(self, x: float, y: float, bearing_deg: float) -> float:
        """The local-frame direction [rad, counter-clockwise from grid east] whose true bearing
        at (x, y) is `bearing_deg` (clockwise from true north): the grid bearing is the true one
        less the meridian convergence (the true bearing of grid north there); one correction
        step takes out what the ellipsoid leaves (well under a microradian)."""
        convergence = self.true_bearing(x, y, math.pi / 2)
        theta = math.radians(90.0 - (bearing_deg - convergence))
        miss = math.remainder(self.true_bearing(x, y, theta) - bearing_deg, 360.0)
        return theta + math.radians(miss)

    def to_wgs84_all(self, geoms: Sequence[BaseGeometry]) -> list[BaseGeometry]:
        """`to_wgs84` of each, with one transformation of all their coordinates."""
        if not geoms:
            return []
        out: Any = self.to_wgs84(np.asarray(geoms, dtype=object))  # type: ignore[arg-type]
        return list(out)

    def point_to_local(self, lon: float, lat: float) -> tuple[float, float]:
        e, n = self._fwd.transform(lon, lat)
        return float(e) - self.frame.origin_easting, float(n) - self.frame.origin_northing

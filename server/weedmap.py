"""The weed-coverage map: sample points' cover interpolated over the field's grid.

Inverse-distance weighting (power 2) over the `neighbours` nearest samples, on square cells
of `cell_m` (default 1 m) clipped to the field. Each cell also carries an uncertainty: the
weighted standard deviation of the samples it was made from (how much they disagree), and
the distance to its nearest sample (how far it was guessed). Inverse-distance weighting
needs no variogram fit, so it is robust on the few dozen samples a field gets; kriging would
give a model-based variance instead.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
import shapely
from numpy.typing import NDArray
from shapely.geometry import Polygon, box

from geo import Projector
from planner import to_geojson_geometry


@dataclass(frozen=True)
class WeedMap:
    cell_m: float
    centres: NDArray[np.float64]  # (n, 2) local frame [m]
    cells: list[Polygon]  # each clipped to the field
    cover_pct: NDArray[np.float64]  # (n,)
    spread_pct: NDArray[np.float64]  # (n,) weighted std of the samples used
    nearest_m: NDArray[np.float64]  # (n,)
    origin: tuple[float, float]  # the grid's south-west corner, local frame [m]
    shape: tuple[int, int]  # (rows, columns) of the whole grid
    index: NDArray[np.int64]  # (n, 2): each cell's (row from the south, column from the west)
    samples: NDArray[np.float64]  # (k, 2) where the photos were taken
    values: NDArray[np.float64]  # (k,) their cover [%]


def idw(
    samples: NDArray[np.float64],
    values: NDArray[np.float64],
    at: NDArray[np.float64],
    *,
    power: float = 2.0,
    neighbours: int = 12,
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    """(estimate, weighted std, nearest distance) at points `at` (m, 2) from `samples`
    (n, 2) with `values` (n,)."""
    if len(samples) == 0:
        raise ValueError("no samples to interpolate")
    d = np.linalg.norm(at[:, None, :] - samples[None, :, :], axis=2)  # (m, n)
    k = min(neighbours, len(samples))
    idx = np.argpartition(d, k - 1, axis=1)[:, :k]
    dk = np.take_along_axis(d, idx, axis=1)
    vk = values[idx]
    w = 1.0 / np.maximum(dk, 1e-6) ** power
    w /= w.sum(axis=1, keepdims=True)
    est = (w * vk).sum(axis=1)
    spread = np.sqrt((w * (vk - est[:, None]) ** 2).sum(axis=1))
    return est, spread, dk.min(axis=1)


def weed_map(
    field_local: Polygon,
    samples: NDArray[np.float64],
    cover_pct: NDArray[np.float64],
    *,
    cell_m: float = 1.0,
) -> WeedMap:
    if cell_m <= 0:
        raise ValueError("cell_m must be positive")
    x0, y0, x1, y1 = field_local.bounds
    ncols = max(1, int(np.ceil((x1 - x0) / cell_m - 1e-9)))
    nrows = max(1, int(np.ceil((y1 - y0) / cell_m - 1e-9)))
    shapely.prepare(field_local)
    cells: list[Polygon] = []
    index: list[tuple[int, int]] = []
    for r in range(nrows):
        for c in range(ncols):
            g = box(x0 + c * cell_m, y0 + r * cell_m, x0 + (c + 1) * cell_m, y0 + (r + 1) * cell_m)
            if not field_local.intersects(g):
                continue
            part = field_local.intersection(g)
            if part.is_empty or part.area <= 1e-6 * cell_m * cell_m:
                continue
            cells.append(part)  # type: ignore[arg-type]
            index.append((r, c))
    centres = np.array([[c.centroid.x, c.centroid.y] for c in cells], dtype=np.float64)
    est, spread, near = idw(samples, cover_pct, centres)
    return WeedMap(
        cell_m,
        centres,
        cells,
        est,
        spread,
        near,
        origin=(x0, y0),
        shape=(nrows, ncols),
        index=np.array(index, dtype=np.int64).reshape(-1, 2),
        samples=np.asarray(samples, dtype=np.float64),
        values=np.asarray(cover_pct, dtype=np.float64),
    )


NODATA = -9999.0


def to_geotiff(m: WeedMap, projector: Projector) -> bytes:
    """A GeoTIFF in the field's UTM zone (the local frame is UTM shifted to an origin, so the
    map's cells are the raster's pixels): band 1 cover [%], band 2 uncertainty [%]; nodata
    outside the field."""
    import rasterio
    from affine import Affine
    from rasterio.io import MemoryFile

    rows, cols = m.shape
    bands = np.full((2, rows, cols), NODATA, dtype=np.float32)
    # raster rows run from the north; the map's from the south
    r = rows - 1 - m.index[:, 0]
    c = m.index[:, 1]
    bands[0, r, c] = m.cover_pct
    bands[1, r, c] = m.spread_pct
    f = projector.frame
    west = f.origin_easting + m.origin[0]
    north = f.origin_northing + m.origin[1] + rows * m.cell_m
    profile = {
        "driver": "GTiff",
        "width": cols,
        "height": rows,
        "count": 2,
        "dtype": "float32",
        "crs": rasterio.crs.CRS.from_string(f.crs),
        "transform": Affine(m.cell_m, 0.0, west, 0.0, -m.cell_m, north),
        "nodata": NODATA,
        "compress": "deflate",
    }
    with MemoryFile() as mem:
        with mem.open(**profile) as ds:
            ds.write(bands)
            ds.set_band_description(1, "weed cover [%]")
            ds.set_band_description(2, "uncertainty [%]")
            ds.update_tags(method="idw", classes="weed")
        data: bytes = mem.read()
    return data


def to_geojson(m: WeedMap, projector: Projector) -> dict[str, Any]:
    """The map as a GeoJSON FeatureCollection of cells in WGS84."""
    feats = [
        {
            "type": "Feature",
            "geometry": to_geojson_geometry(cell, projector),
            "properties": {
                "cover_pct": {"weed": round(float(m.cover_pct[i]), 3)},
                "uncertainty_pct": round(float(m.spread_pct[i]), 3),
                "nearest_sample_m": round(float(m.nearest_m[i]), 2),
            },
        }
        for i, cell in enumerate(m.cells)
    ]
    return {
        "type": "FeatureCollection",
        "properties": {"cell_m": m.cell_m, "classes": ["weed"], "method": "idw"},
        "features": feats,
    }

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

from planner.field import Projector, to_geojson_geometry


@dataclass(frozen=True)
class WeedMap:
    cell_m: float
    centres: NDArray[np.float64]  # (n, 2) local frame [m]
    cells: list[Polygon]  # each clipped to the field
    cover_pct: NDArray[np.float64]  # (n,)
    spread_pct: NDArray[np.float64]  # (n,) weighted std of the samples used
    nearest_m: NDArray[np.float64]  # (n,)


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
    xs = np.arange(x0, x1, cell_m)
    ys = np.arange(y0, y1, cell_m)
    grid = [box(x, y, x + cell_m, y + cell_m) for y in ys for x in xs]
    shapely.prepare(field_local)
    keep = [g for g in grid if field_local.intersects(g)]
    cells = [field_local.intersection(g) for g in keep]
    cells = [c for c in cells if not c.is_empty and c.area > 1e-6 * cell_m * cell_m]
    centres = np.array([[c.centroid.x, c.centroid.y] for c in cells], dtype=np.float64)
    est, spread, near = idw(samples, cover_pct, centres)
    return WeedMap(cell_m, centres, cells, est, spread, near)  # type: ignore[arg-type]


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

"""The weed-coverage map: sample points' cover interpolated over the field's grid.

Inverse-distance weighting (power 2) over the `neighbours` nearest samples, on square cells
of `cell_m` (default 1 m) clipped to the field. Each cell also carries an uncertainty: the
weighted standard deviation of the samples it was made from (how much they disagree), and
the distance to its nearest sample (how far it was guessed). Inverse-distance weighting
needs no variogram fit, so it is robust on the few dozen samples a field gets; kriging would
give a model-based variance instead.
"""

from __future__ import annotations

import json
from collections.abc import Iterator, Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np
import shapely
from numpy.typing import NDArray
from scipy.spatial import cKDTree
from shapely.geometry import Polygon, mapping

from geo import Projector


@dataclass(frozen=True)
class WeedMap:
    cell_m: float
    centres: NDArray[np.float64]  # (n, 2) local frame [m]
    cells: NDArray[np.object_]  # (n,) shapely polygons, each clipped to the field
    cover_pct: NDArray[np.float64]  # (n,)
    spread_pct: NDArray[np.float64]  # (n,) weighted std of the samples used
    nearest_m: NDArray[np.float64]  # (n,)
    origin: tuple[float, float]  # the grid's south-west corner, local frame [m]
    shape: tuple[int, int]  # (rows, columns) of the whole grid
    index: NDArray[np.int64]  # (n, 2): each cell's (row from the south, column from the west)
    samples: NDArray[np.float64]  # (k, 2) where the photos were taken
    values: NDArray[np.float64]  # (k,) their cover [%]


class TooManyCellsError(ValueError):
    """A grid of more than MAX_CELLS cells was asked for."""


BLOCK = 65_536  # points interpolated at once: bounds the (block, neighbours) arrays
MAX_CELLS = 4_000_000  # a grid larger than this is refused (about 400 ha at 1 m)


def idw(
    samples: NDArray[np.float64],
    values: NDArray[np.float64],
    at: NDArray[np.float64],
    *,
    power: float = 2.0,
    neighbours: int = 12,
    radius_m: float | None = None,
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    """(estimate, weighted std, nearest distance) at points `at` (m, 2) from `samples`
    (n, 2) with `values` (n,): inverse-distance weights over the `neighbours` nearest samples
    (found with a KD-tree), those beyond `radius_m` left out but for the nearest one. Memory
    is O(n + BLOCK * neighbours) whatever m."""
    samples = np.asarray(samples, dtype=np.float64).reshape(-1, 2)
    values = np.asarray(values, dtype=np.float64)
    at = np.asarray(at, dtype=np.float64).reshape(-1, 2)
    if len(samples) == 0:
        raise ValueError("no samples to interpolate")
    tree = cKDTree(samples)
    k = min(neighbours, len(samples))
    est = np.empty(len(at))
    spread = np.empty(len(at))
    near = np.empty(len(at))
    for i in range(0, len(at), BLOCK):
        sl = slice(i, i + BLOCK)
        d, idx = tree.query(at[sl], k=k)
        d, idx = d.reshape(-1, k), idx.reshape(-1, k)  # k = 1 gives flat arrays
        w = 1.0 / np.maximum(d, 1e-6) ** power
        if radius_m is not None:
            w[:, 1:] *= d[:, 1:] <= radius_m  # the nearest always counts
        w /= w.sum(axis=1, keepdims=True)
        vk = values[idx]
        e = (w * vk).sum(axis=1)
        est[sl] = e
        spread[sl] = np.sqrt((w * (vk - e[:, None]) ** 2).sum(axis=1))
        near[sl] = d[:, 0]
    return est, spread, near


def grid_cells(
    field_local: Polygon, *, cell_m: float
) -> tuple[NDArray[np.object_], NDArray[np.int64], tuple[float, float], tuple[int, int]]:
    """The square cells of `cell_m` over the field's bounds that hold some of it, clipped to
    it: (cells, their (row, column), the grid's origin, its shape). Vectorised a block of
    rows at a time; only the cells on the boundary are intersected."""
    if cell_m <= 0:
        raise ValueError("cell_m must be positive")
    x0, y0, x1, y1 = field_local.bounds
    ncols = max(1, int(np.ceil((x1 - x0) / cell_m - 1e-9)))
    nrows = max(1, int(np.ceil((y1 - y0) / cell_m - 1e-9)))
    if nrows * ncols > MAX_CELLS:
        raise TooManyCellsError(
            f"a {cell_m:g} m grid over this field has {nrows * ncols:,} cells, over the limit "
            f"of {MAX_CELLS:,}: ask for larger cells"
        )
    shapely.prepare(field_local)
    min_area = 1e-6 * cell_m * cell_m
    parts: list[NDArray[np.object_]] = []
    where: list[NDArray[np.int64]] = []
    per_block = max(1, BLOCK // ncols)
    for r0 in range(0, nrows, per_block):
        rr, cc = np.divmod(np.arange(r0 * ncols, min(nrows, r0 + per_block) * ncols), ncols)
        boxes = shapely.box(
            x0 + cc * cell_m, y0 + rr * cell_m, x0 + (cc + 1) * cell_m, y0 + (rr + 1) * cell_m
        )
        inside = shapely.contains_properly(field_local, boxes)
        edge = ~inside & shapely.intersects(field_local, boxes)
        cells = boxes.copy()
        cells[edge] = shapely.intersection(boxes[edge], field_local)
        keep = inside | (edge & (shapely.area(cells) > min_area))
        parts.append(cells[keep])
        where.append(np.column_stack([rr[keep], cc[keep]]))
    cells_all = np.concatenate(parts) if parts else np.empty(0, dtype=object)
    index = np.concatenate(where).astype(np.int64) if where else np.zeros((0, 2), np.int64)
    return cells_all, index.reshape(-1, 2), (x0, y0), (nrows, ncols)


def weed_map(
    field_local: Polygon,
    samples: NDArray[np.float64],
    cover_pct: NDArray[np.float64],
    *,
    cell_m: float = 1.0,
) -> WeedMap:
    cells, index, origin, shape = grid_cells(field_local, cell_m=cell_m)
    # a whole cell's centroid is its square's centre; only the clipped ones are computed
    centres = np.asarray(origin) + (index[:, ::-1] + 0.5) * cell_m
    cut = shapely.area(cells) < cell_m * cell_m * (1 - 1e-9)
    if cut.any():
        centres[cut] = shapely.get_coordinates(shapely.centroid(cells[cut])).reshape(-1, 2)
    est, spread, near = idw(samples, cover_pct, centres)
    return WeedMap(
        cell_m,
        centres,
        cells,
        est,
        spread,
        near,
        origin=origin,
        shape=shape,
        index=index,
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


GEOJSON_BLOCK = 4096  # cells a chunk of the GeoJSON text holds (about 1.4 MB of it)
_FEATURE = (
    '{"type":"Feature","geometry":%s,"properties":{"cover_pct":{"weed":%r},'
    '"uncertainty_pct":%r,"nearest_sample_m":%r}}'
)
_SQUARE = '{"type":"Polygon","coordinates":[[%s,%s,%s,%s,%s]]}'
_POLYGON = '{"type":"Polygon","coordinates":[[%s]]}'
_COMPACT = (",", ":")


def geojson_chunks(
    m: WeedMap,
    projector: Projector,
    *,
    properties: Mapping[str, Any] | None = None,
    block: int = GEOJSON_BLOCK,
) -> Iterator[bytes]:
    """The map as a GeoJSON FeatureCollection of its cells in WGS84 (`properties` added to
    the collection's), as compact JSON text in chunks of `block` cells: memory is that of a
    block whatever the map's size. Joined, the chunks are `json.dumps` of the collection
    built as Python objects (each float as its shortest repr), in the map's order of cells."""
    head = {
        "type": "FeatureCollection",
        "properties": {
            "cell_m": m.cell_m,
            "classes": ["weed"],
            "method": "idw",
            **(properties or {}),
        },
    }
    text = json.dumps(head, separators=_COMPACT, allow_nan=False)
    yield (text[:-1] + ',"features":[').encode()
    for i in range(0, len(m.cells), block):
        sl = slice(i, i + block)
        geoms = _geometry_texts(m, projector, sl)
        cover = np.round(m.cover_pct[sl], 3).tolist()
        spread = np.round(m.spread_pct[sl], 3).tolist()
        near = np.round(m.nearest_m[sl], 2).tolist()
        feats = map(_FEATURE.__mod__, zip(geoms, cover, spread, near, strict=True))
        yield (("," if i else "") + ",".join(feats)).encode()
    yield b"]}"


def _geometry_texts(m: WeedMap, projector: Projector, sl: slice) -> list[str]:
    """The GeoJSON geometries (WGS84, as text) of cells `sl`. A whole square (nearly every
    cell: its five coordinates are its grid square's, exactly) is made of its corners, each
    projected and formatted once for all the squares of the block that share it; a clipped
    polygon of one ring from its own coordinates, all of the block's projected at once; the
    few others (a cell cut in two, or round a hole) one by one, from shapely's `mapping`."""
    cells = m.cells[sl]
    rows, cols = m.index[sl, 0], m.index[sl, 1]
    coords, owner = shapely.get_coordinates(cells, return_index=True)
    starts = np.searchsorted(owner, np.arange(len(cells) + 1))
    plain = (shapely.get_type_id(cells) == shapely.GeometryType.POLYGON) & (
        shapely.get_num_interior_rings(cells) == 0
    )
    square = np.zeros(len(cells), dtype=bool)
    five = np.flatnonzero(plain & (np.diff(starts) == 5))
    # the ring shapely.box gives a grid square (grid_cells'), corner by corner: (row, column)
    corners = np.array([[0, 1], [1, 1], [1, 0], [0, 0], [0, 1]])
    x0, y0 = m.origin
    r = rows[five, None] + corners[:, 0]
    c = cols[five, None] + corners[:, 1]
    ring = np.stack([x0 + c * m.cell_m, y0 + r * m.cell_m], axis=-1)
    square[five] = (coords[starts[five, None] + np.arange(5)] == ring).all(axis=(1, 2))
    out: list[str] = [""] * len(cells)
    if square.any():
        # each corner once: its id on the grid's lattice of (rows + 1) x (columns + 1) points
        ids = r * (m.shape[1] + 1) + c
        ids = ids[square[five]]
        unique, back = np.unique(ids, return_inverse=True)
        lr, lc = np.divmod(unique, m.shape[1] + 1)
        pts = _points(*projector.xy_to_wgs84(x0 + lc * m.cell_m, y0 + lr * m.cell_m))
        rings = np.asarray(pts, dtype=object)[back.reshape(-1, 5)].tolist()
        for k, corner in zip(np.flatnonzero(square).tolist(), rings, strict=True):
            out[k] = _SQUARE % tuple(corner)
    cut = plain & ~square
    if cut.any():
        on = cut[owner]
        pts = _points(*projector.xy_to_wgs84(coords[on, 0], coords[on, 1]))
        ends = np.cumsum(np.diff(starts) * cut).tolist()
        for k in np.flatnonzero(cut).tolist():
            n = int(starts[k + 1] - starts[k])
            out[k] = _POLYGON % ",".join(pts[ends[k] - n : ends[k]])
    for k in np.flatnonzero(~plain).tolist():
        out[k] = json.dumps(mapping(projector.to_wgs84(cells[k])), separators=_COMPACT)
    return out


def _points(lon: NDArray[np.float64], lat: NDArray[np.float64]) -> list[str]:
    """Each point as a GeoJSON position's text, "[lon,lat]", the numbers as JSON has them."""
    return [f"[{a!r},{b!r}]" for a, b in zip(lon.tolist(), lat.tolist(), strict=True)]

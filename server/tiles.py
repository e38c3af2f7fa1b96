"""The base map offline: raster tiles in an MBTiles file, made from a GeoTIFF and served to
the UI by the base station (a field has no internet).

MBTiles 1.3: one SQLite file, `metadata(name, value)` and
`tiles(zoom_level, tile_column, tile_row, tile_data)` with rows counted from the south (TMS);
the map asks by XYZ rows, from the north. The tiles are 256 px PNGs in Web Mercator.

`build_mbtiles` warps the source's finest zoom straight from the GeoTIFF (GDAL reads only the
window each tile needs) and makes each coarser zoom from the four tiles below it, so no step
reads more than a few tiles' worth of pixels whatever the scene's size.
"""

from __future__ import annotations

import io
import math
import os
import sqlite3
import threading
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

TILE_PX = 256
WORLD_M = 2 * math.pi * 6378137.0  # the Web Mercator world's width [m]
MAX_ZOOM = 22  # about 2 cm a pixel at mid latitudes: finer than any orthophoto
MAX_TILES = 200_000  # about 4 GB of tiles: past that a lower --max-zoom is asked for
_QUAD = ((0, 0), (1, 0), (0, 1), (1, 1))  # a tile's four children, by offset


class TilesError(ValueError):
    """A file that is not (or cannot make) a tile set: the message says why."""


@dataclass(frozen=True)
class TileSet:
    """What a tile set covers, as the map needs it."""

    min_zoom: int
    max_zoom: int
    bounds: tuple[float, float, float, float]  # west, south, east, north [deg]
    name: str
    attribution: str
    tiles: int


class MBTiles:
    """An MBTiles file opened read-only; `tile` may be called from any thread."""

    def __init__(self, path: Path) -> None:
        if not path.is_file():
            raise TilesError(f"{path}: no such file")
        try:
            self._db = sqlite3.connect(
                f"file:{path.resolve()}?mode=ro", uri=True, check_same_thread=False
            )
            meta = dict(self._db.execute("SELECT name, value FROM metadata").fetchall())
            zooms = self._db.execute("SELECT min(zoom_level), max(zoom_level), count(*) FROM tiles")
            zmin, zmax, count = zooms.fetchone()
        except sqlite3.DatabaseError as e:
            raise TilesError(f"{path}: not an MBTiles file ({e})") from None
        if not count:
            raise TilesError(f"{path}: the file has no tiles")
        if meta.get("format", "png") not in ("png", "jpg", "jpeg", "webp"):
            raise TilesError(f"{path}: {meta['format']!r} tiles are not raster images")
        try:
            w, s, east, n = (float(v) for v in meta.get("bounds", "-180,-85,180,85").split(","))
        except ValueError:
            raise TilesError(f"{path}: its bounds {meta['bounds']!r} are not 4 numbers") from None
        self.path = path
        self.media_type = "image/" + meta.get("format", "png").replace("jpg", "jpeg")
        self.info = TileSet(
            min_zoom=int(meta.get("minzoom", zmin)),
            max_zoom=int(meta.get("maxzoom", zmax)),
            bounds=(w, s, east, n),
            name=meta.get("name", path.stem),
            attribution=meta.get("attribution", ""),
            tiles=int(count),
        )
        self._lock = threading.Lock()

    def tile(self, z: int, x: int, y: int) -> bytes | None:
        """The tile at XYZ (z, x, y), None where the set has none."""
        with self._lock:
            row = self._db.execute(
                "SELECT tile_data FROM tiles WHERE zoom_level=? AND tile_column=? AND tile_row=?",
                (z, x, (1 << z) - 1 - y),
            ).fetchone()
        return bytes(row[0]) if row is not None else None

    def close(self) -> None:
        self._db.close()


# --- building a set from a GeoTIFF --------------------------------------------------------


def tile_bounds(z: int, x: int, y: int) -> tuple[float, float, float, float]:
    """The XYZ tile's bounds in Web Mercator metres: left, bottom, right, top."""
    size = WORLD_M / (1 << z)
    left, top = -WORLD_M / 2 + x * size, WORLD_M / 2 - y * size
    return left, top - size, left + size, top


def tiles_over(z: int, bounds: tuple[float, float, float, float]) -> Iterator[tuple[int, int]]:
    """The (x, y) of the tiles at zoom z that the Web Mercator `bounds` touch."""
    left, bottom, right, top = bounds
    n = 1 << z
    size = WORLD_M / n

    def col(m: float) -> int:
        return min(n - 1, max(0, math.floor((m + WORLD_M / 2) / size)))

    def row(m: float) -> int:
        return min(n - 1, max(0, math.floor((WORLD_M / 2 - m) / size)))

    for x in range(col(left), col(right - 1e-9) + 1):
        for y in range(row(top), row(bottom + 1e-9) + 1):
            yield x, y


def zooms_for(resolution_m: float, extent_m: float) -> tuple[int, int]:
    """The zooms a raster of `resolution_m` Web Mercator metres a pixel over `extent_m` (its
    longer side) needs: the finest whose pixels are no coarser than its own, and the coarsest
    where it still spans a tile."""
    zmax = math.ceil(math.log2(WORLD_M / (TILE_PX * resolution_m)))
    zmax = min(MAX_ZOOM, max(0, zmax))
    zmin = math.floor(math.log2(WORLD_M / max(extent_m, 1e-6)))
    return min(max(0, zmin), zmax), zmax


def _png(rgba: np.ndarray) -> bytes:
    from PIL import Image

    buf = io.BytesIO()
    Image.fromarray(rgba, "RGBA").save(buf, "PNG", optimize=False, compress_level=6)
    return buf.getvalue()


def _stretch(src: Any) -> list[tuple[float, float] | None]:
    """Per band, the 2..98 percentile range to stretch to 0..255 (None: bytes already), from a
    decimated read (a satellite scene's full resolution need not fit in memory)."""
    out: list[tuple[float, float] | None] = []
    for b in range(1, src.count + 1):
        if src.dtypes[b - 1] == "uint8":
            out.append(None)
            continue
        shape = (min(src.height, 1024), min(src.width, 1024))
        a = src.read(b, out_shape=shape, masked=True).astype("float64")
        vals = a.compressed()
        vals = vals[np.isfinite(vals)]
        lo, hi = np.percentile(vals, [2, 98]) if vals.size else (0.0, 1.0)
        out.append((float(lo), float(max(hi, lo + 1e-12))))
    return out


def _warp_tile(src: Any, z: int, x: int, y: int, stretch: list[Any]) -> np.ndarray | None:
    """The tile (256 x 256 RGBA) warped from `src`, None where it covers nothing."""
    from rasterio.enums import Resampling
    from rasterio.transform import from_bounds
    from rasterio.vrt import WarpedVRT

    has_alpha = src.count == 4
    add_alpha = not has_alpha and src.nodata is None
    with WarpedVRT(
        src,
        crs="EPSG:3857",
        transform=from_bounds(*tile_bounds(z, x, y), TILE_PX, TILE_PX),
        width=TILE_PX,
        height=TILE_PX,
        resampling=Resampling.bilinear,
        add_alpha=add_alpha,
    ) as vrt:
        data = vrt.read()
        if has_alpha:
            alpha = data[3].astype(np.uint8)
        elif add_alpha:
            alpha = data[-1].astype(np.uint8)
        else:
            alpha = vrt.dataset_mask().astype(np.uint8)
    if not alpha.any():
        return None
    bands = [0, 0, 0] if src.count == 1 else [0, 1, 2]
    rgba = np.zeros((TILE_PX, TILE_PX, 4), dtype=np.uint8)
    for i, b in enumerate(bands):
        band = data[b].astype(np.float64)
        s = stretch[b]
        if s is not None:
            band = (band - s[0]) / (s[1] - s[0]) * 255.0
        rgba[..., i] = np.clip(np.nan_to_num(band), 0, 255).astype(np.uint8)
    rgba[..., 3] = alpha
    return rgba


def _parent(children: dict[tuple[int, int], bytes | None]) -> np.ndarray | None:
    """A tile from its four children (keyed by their offset (dx, dy)), halved."""
    from PIL import Image

    if not any(children.values()):
        return None
    big = Image.new("RGBa", (2 * TILE_PX, 2 * TILE_PX))
    for (dx, dy), png in children.items():
        if png is not None:
            # premultiplied: transparent pixels' colours do not bleed into the edges
            big.paste(Image.open(io.BytesIO(png)).convert("RGBa"), (dx * TILE_PX, dy * TILE_PX))
    small = big.resize((TILE_PX, TILE_PX), Image.Resampling.BOX).convert("RGBA")
    return np.asarray(small)


def build_mbtiles(
    source: Path,
    out: Path,
    *,
    min_zoom: int | None = None,
    max_zoom: int | None = None,
    max_tiles: int = MAX_TILES,
    name: str | None = None,
    attribution: str = "",
    progress: Callable[[int, int, int], None] | None = None,
) -> TileSet:
    """Cut the GeoTIFF `source` (any CRS; 1 band grey, 3 RGB or 4 RGBA; other than bytes
    stretched over its 2..98 percentiles) into an MBTiles file at `out`, zooms
    `min_zoom`..`max_zoom` (default: from its extent to its resolution). `progress(done,
    total, zoom)` after each tile. TilesError if the file cannot be read or the set would
    be over `max_tiles`; `out` is written whole or not at all."""
    import rasterio
    from rasterio.errors import RasterioIOError
    from rasterio.warp import calculate_default_transform, transform_bounds

    try:
        src = rasterio.open(source)
    except RasterioIOError as e:
        raise TilesError(f"{source}: not a GeoTIFF we can read ({e})") from None
    with src:
        if src.crs is None:
            raise TilesError(f"{source}: the image has no coordinate reference system")
        if src.count not in (1, 3, 4):
            raise TilesError(f"{source}: {src.count} bands: give 1 (grey), 3 (RGB) or 4 (RGBA)")
        merc = transform_bounds(src.crs, "EPSG:3857", *src.bounds, densify_pts=21)
        transform, _, _ = calculate_default_transform(
            src.crs, "EPSG:3857", src.width, src.height, *src.bounds
        )
        auto_min, auto_max = zooms_for(abs(transform.a), max(merc[2] - merc[0], merc[3] - merc[1]))
        zmax = auto_max if max_zoom is None else max_zoom
        zmin = min(auto_min, zmax) if min_zoom is None else min_zoom
        if not 0 <= zmin <= zmax <= MAX_ZOOM:
            raise TilesError(f"zooms {zmin}..{zmax}: give 0 <= min zoom <= max zoom <= {MAX_ZOOM}")
        counts = {z: sum(1 for _ in tiles_over(z, merc)) for z in range(zmin, zmax + 1)}
        total = sum(counts.values())
        if total > max_tiles:
            raise TilesError(
                f"zooms {zmin}..{zmax} over this image are {total} tiles, more than the "
                f"limit of {max_tiles}: give a lower max zoom (its own resolution asks for "
                f"{auto_max})"
            )
        stretch = _stretch(src)
        w, s, east, n = transform_bounds(src.crs, "EPSG:4326", *src.bounds, densify_pts=21)
        out.parent.mkdir(parents=True, exist_ok=True)
        tmp = out.with_name(out.name + ".tmp")
        tmp.unlink(missing_ok=True)
        db = sqlite3.connect(tmp)
        whole = False
        try:
            db.executescript(
                "CREATE TABLE metadata (name TEXT, value TEXT);"
                "CREATE TABLE tiles (zoom_level INTEGER, tile_column INTEGER, tile_row INTEGER,"
                " tile_data BLOB);"
                "CREATE UNIQUE INDEX tile_index ON tiles (zoom_level, tile_column, tile_row);"
            )

            def put(z: int, x: int, y: int, rgba: np.ndarray) -> None:
                db.execute(
                    "INSERT INTO tiles VALUES (?, ?, ?, ?)", (z, x, (1 << z) - 1 - y, _png(rgba))
                )

            def stored(z: int, x: int, y: int) -> bytes | None:
                row = db.execute(
                    "SELECT tile_data FROM tiles WHERE zoom_level=? AND tile_column=?"
                    " AND tile_row=?",
                    (z, x, (1 << z) - 1 - y),
                ).fetchone()
                return bytes(row[0]) if row is not None else None

            def make(z: int, x: int, y: int) -> np.ndarray | None:
                if z == zmax:
                    return _warp_tile(src, z, x, y, stretch)
                kids = {(dx, dy): stored(z + 1, 2 * x + dx, 2 * y + dy) for dx, dy in _QUAD}
                return _parent(kids)

            done = kept = 0
            for z in range(zmax, zmin - 1, -1):  # the finest first: the rest are made of it
                for x, y in tiles_over(z, merc):
                    rgba = make(z, x, y)
                    if rgba is not None:
                        put(z, x, y, rgba)
                        kept += 1
                    done += 1
                    if progress is not None:
                        progress(done, total, z)
            info = TileSet(
                min_zoom=zmin,
                max_zoom=zmax,
                bounds=(w, s, east, n),
                name=name or source.stem,
                attribution=attribution,
                tiles=kept,
            )
            meta = {
                "name": info.name,
                "format": "png",
                "type": "baselayer",
                "version": "1.0",
                "description": f"cut from {source.name} by agbot tiles",
                "attribution": attribution,
                "minzoom": str(zmin),
                "maxzoom": str(zmax),
                "bounds": ",".join(f"{v:.7f}" for v in info.bounds),
                "center": f"{(w + east) / 2:.7f},{(s + n) / 2:.7f},{zmax}",
            }
            db.executemany("INSERT INTO metadata VALUES (?, ?)", meta.items())
            db.commit()
            whole = True
        finally:
            db.close()
            if not whole:  # interrupted or failed: no half-made set left behind
                tmp.unlink(missing_ok=True)
        if not kept:
            tmp.unlink(missing_ok=True)
            raise TilesError(f"{source}: every pixel is transparent or nodata: no tiles")
        os.replace(tmp, out)
        return info

"""A field's orthophoto: the farmer's GeoTIFF warped to Web Mercator (the browser map's CRS,
so an image overlay on its WGS84 corners lies true) and kept as a PNG with its bounds.

Stored under `<data_dir>/orthophotos/<field id>.png` with a `.json` beside it; the JSON is
written last (after an atomic rename of the PNG), so a reader that finds it finds the image.
"""

from __future__ import annotations

import io
import json
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from server.files import write_private

MAX_PX = 4096  # the longer side of the stored image: enough for a field, light for a tablet


class OrthophotoError(ValueError):
    """The file is not a georeferenced raster we can lay under the map."""


class OrthophotoTooLargeError(OrthophotoError):
    """More pixels than the base station reads (413)."""


_REAL = ("uint8", "int8", "uint16", "int16", "uint32", "int32", "float32", "float64")


@dataclass(frozen=True)
class Orthophoto:
    png: Path
    bounds: tuple[float, float, float, float]  # west, south, east, north [deg]

    def public(self) -> dict[str, object]:
        return {"bounds": list(self.bounds)}


def _paths(root: Path, field_id: str) -> tuple[Path, Path]:
    d = root / "orthophotos"
    return d / f"{field_id}.png", d / f"{field_id}.json"


def find(root: Path, *, field_id: str) -> Orthophoto | None:
    png, meta = _paths(root, field_id)
    if not meta.exists() or not png.exists():
        return None
    b = json.loads(meta.read_text())["bounds"]
    return Orthophoto(png, (float(b[0]), float(b[1]), float(b[2]), float(b[3])))


def remove(root: Path, *, field_id: str) -> None:
    for p in reversed(_paths(root, field_id)):
        p.unlink(missing_ok=True)


def _check(src: Any, max_pixels: int) -> None:
    """A raster we can lay under the map, from its header alone (nothing read yet)."""
    if src.crs is None:
        raise OrthophotoError("the image has no coordinate reference system")
    if src.count not in (1, 3, 4):
        raise OrthophotoError(f"{src.count} bands: give 1 (grey), 3 (RGB) or 4 (RGBA)")
    bad = sorted({d for d in src.dtypes if d not in _REAL})
    if bad:
        raise OrthophotoError(f"bands of type {', '.join(bad)}: give real numbers (e.g. uint8)")
    if src.width * src.height > max_pixels:
        raise OrthophotoTooLargeError(
            f"{src.width} x {src.height} pixels: at most {max_pixels / 1e6:g} million"
        )
    if src.crs.is_geographic:
        west, south, east, north = src.bounds
        if not (min(south, north) >= -90 and max(south, north) <= 90):
            raise OrthophotoError(f"its bounds reach latitude {max(abs(south), abs(north)):g}")
        if not (min(west, east) >= -180 and max(west, east) <= 180):
            raise OrthophotoError("its bounds reach past longitude 180")
    # Web Mercator ends at 85.06
    if src.crs.is_geographic and max(abs(src.bounds[1]), abs(src.bounds[3])) > 85:
        raise OrthophotoError("it lies beyond latitude 85: the map cannot show it")


def _read(src: Any, band: int, shape: tuple[int, int]) -> np.ndarray:
    """Band `band` resampled to `shape` by GDAL (overviews where the file has them): a
    decimated read, bounded by `shape` whatever the file's size."""
    from rasterio.enums import Resampling

    out: np.ndarray = src.read(band, out_shape=shape, resampling=Resampling.average)
    return out


def store(root: Path, *, field_id: str, data: bytes, max_pixels: int = 10**9) -> Orthophoto:
    """Warp `data` (a GeoTIFF with a CRS: 1 band grey, or 3-4 bands RGB(A)) to EPSG:3857 and
    store it; OrthophotoError if it cannot be read or has no georeference, OrthophotoTooLargeError
    over `max_pixels`. It is read at most twice the stored size on a side, so its memory is
    bounded whatever it holds."""
    from rasterio.errors import RasterioError

    if not data:
        raise OrthophotoError("the file is empty")
    try:
        rgba, bounds = _warped(data, max_pixels)
    except (RasterioError, ValueError) as e:
        if isinstance(e, OrthophotoError):
            raise
        raise OrthophotoError(f"not a GeoTIFF we can read ({e})") from None
    from PIL import Image

    png, meta = _paths(root, field_id)
    buf = io.BytesIO()
    Image.fromarray(rgba, "RGBA").save(buf, "PNG")
    write_private(png, buf.getvalue())
    write_private(meta, json.dumps({"bounds": bounds, "crs": "EPSG:3857"}).encode())
    return Orthophoto(png, bounds)


def _warped(data: bytes, max_pixels: int) -> tuple[np.ndarray, tuple[float, float, float, float]]:
    from affine import Affine
    from rasterio.io import MemoryFile
    from rasterio.warp import Resampling, calculate_default_transform, reproject, transform_bounds

    with MemoryFile(data) as mem, mem.open() as src:
        _check(src, max_pixels)
        dst_crs = "EPSG:3857"
        transform, w, h = calculate_default_transform(
            src.crs, dst_crs, src.width, src.height, *src.bounds
        )
        if not (w and h and math.isfinite(transform.a) and math.isfinite(transform.e)):
            raise OrthophotoError("it does not project to the web map")
        scale = max(w, h) / MAX_PX
        if scale > 1:  # coarser pixels, the same extent
            w, h = max(1, round(w / scale)), max(1, round(h / scale))
            transform = transform @ Affine.scale(scale, scale)
        # the source read at no more than twice the stored size on a side
        shrink = max(1.0, max(src.width, src.height) / (2 * MAX_PX))
        shape = (max(1, round(src.height / shrink)), max(1, round(src.width / shrink)))
        src_transform = src.transform @ Affine.scale(src.width / shape[1], src.height / shape[0])

        def warp(a: np.ndarray, out: np.ndarray, how: Resampling) -> None:
            reproject(
                a,
                out,
                src_transform=src_transform,
                src_crs=src.crs,
                dst_transform=transform,
                dst_crs=dst_crs,
                resampling=how,
            )

        bands = [1, 1, 1] if src.count == 1 else [1, 2, 3]
        rgb = np.zeros((3, h, w), dtype=np.uint8)
        for i, b in enumerate(bands):
            band = _read(src, b, shape)
            if band.dtype != np.uint8:  # stretch to 0..255 over its 2..98 percentiles
                lo, hi = np.nanpercentile(band, [2, 98])
                band = np.clip((band - lo) / max(hi - lo, 1e-12) * 255, 0, 255)
            out = np.zeros((h, w), dtype=np.float32)
            warp(band.astype(np.float32), out, Resampling.bilinear)
            rgb[i] = np.clip(out, 0, 255).astype(np.uint8)
        alpha = np.zeros((h, w), dtype=np.uint8)
        mask = src.dataset_mask(out_shape=shape)
        warp(mask, alpha, Resampling.nearest)
        left, top = transform @ (0, 0)
        right, bottom = transform @ (w, h)
        west, south, east, north = transform_bounds(dst_crs, "EPSG:4326", left, bottom, right, top)
    bounds = (float(west), float(south), float(east), float(north))
    if not all(math.isfinite(b) for b in bounds):
        raise OrthophotoError("it does not project to the web map")
    return np.dstack([rgb.transpose(1, 2, 0), alpha]), bounds

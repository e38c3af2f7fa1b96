"""A field's orthophoto: the farmer's GeoTIFF warped to Web Mercator (the browser map's CRS,
so an image overlay on its WGS84 corners lies true) and kept as a PNG with its bounds.

Stored under `<data_dir>/orthophotos/<field id>.png` with a `.json` beside it; the JSON is
written last (after an atomic rename of the PNG), so a reader that finds it finds the image.
"""

from __future__ import annotations

import io
import json
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

MAX_PX = 4096  # the longer side of the stored image: enough for a field, light for a tablet


class OrthophotoError(ValueError):
    """The file is not a georeferenced raster we can lay under the map."""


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


def store(root: Path, *, field_id: str, data: bytes) -> Orthophoto:
    """Warp `data` (a GeoTIFF with a CRS: 1 band grey, or 3-4 bands RGB(A)) to EPSG:3857 and
    store it; OrthophotoError if it cannot be read or has no georeference."""
    from affine import Affine
    from PIL import Image
    from rasterio.errors import RasterioIOError
    from rasterio.io import MemoryFile
    from rasterio.warp import Resampling, calculate_default_transform, reproject, transform_bounds

    try:
        with MemoryFile(data) as mem, mem.open() as src:
            if src.crs is None:
                raise OrthophotoError("the image has no coordinate reference system")
            if src.count not in (1, 3, 4):
                raise OrthophotoError(f"{src.count} bands: give 1 (grey), 3 (RGB) or 4 (RGBA)")
            dst_crs = "EPSG:3857"
            transform, w, h = calculate_default_transform(
                src.crs, dst_crs, src.width, src.height, *src.bounds
            )
            scale = max(w, h) / MAX_PX
            if scale > 1:  # coarser pixels, the same extent
                w, h = max(1, round(w / scale)), max(1, round(h / scale))
                transform = transform @ Affine.scale(scale, scale)

            def warp(a: np.ndarray, out: np.ndarray, how: Resampling) -> None:
                reproject(
                    a,
                    out,
                    src_transform=src.transform,
                    src_crs=src.crs,
                    dst_transform=transform,
                    dst_crs=dst_crs,
                    resampling=how,
                )

            bands = [1, 1, 1] if src.count == 1 else [1, 2, 3]
            rgb = np.zeros((3, h, w), dtype=np.uint8)
            for i, b in enumerate(bands):
                band = src.read(b)
                if band.dtype != np.uint8:  # stretch to 0..255 over its 2..98 percentiles
                    lo, hi = np.nanpercentile(band, [2, 98])
                    band = np.clip((band - lo) / max(hi - lo, 1e-12) * 255, 0, 255)
                out = np.zeros((h, w), dtype=np.float32)
                warp(band.astype(np.float32), out, Resampling.bilinear)
                rgb[i] = np.clip(out, 0, 255).astype(np.uint8)
            alpha = np.zeros((h, w), dtype=np.uint8)
            warp(src.dataset_mask(), alpha, Resampling.nearest)
            left, top = transform @ (0, 0)
            right, bottom = transform @ (w, h)
            west, south, east, north = transform_bounds(
                dst_crs, "EPSG:4326", left, bottom, right, top
            )
    except RasterioIOError as e:
        raise OrthophotoError(f"not a GeoTIFF we can read ({e})") from None
    png, meta = _paths(root, field_id)
    png.parent.mkdir(parents=True, exist_ok=True)
    buf = io.BytesIO()
    Image.fromarray(np.dstack([rgb.transpose(1, 2, 0), alpha]), "RGBA").save(buf, "PNG")
    tmp = png.with_suffix(".png.tmp")
    tmp.write_bytes(buf.getvalue())
    os.replace(tmp, png)
    bounds = (float(west), float(south), float(east), float(north))
    meta.write_text(json.dumps({"bounds": bounds, "crs": "EPSG:3857"}))
    return Orthophoto(png, bounds)

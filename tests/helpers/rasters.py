"""Small GeoTIFFs made here (nothing is downloaded): a base map's source in the tests."""

from __future__ import annotations

from pathlib import Path

import numpy as np


def checker_geotiff(
    path: Path, *, lon: float, lat: float, size_m: float = 400.0, px: float = 1.0
) -> Path:
    """An RGB GeoTIFF in the point's UTM zone, `size_m` square from (lon, lat) to the north-
    east, `px` metres a pixel: 40 m squares, red and green, a blue cross at its centre."""
    import rasterio
    from pyproj import CRS, Transformer
    from rasterio.transform import from_origin

    zone = int((lon + 180) // 6) + 1
    crs = CRS.from_epsg((32600 if lat >= 0 else 32700) + zone)
    e, n = Transformer.from_crs("EPSG:4326", crs, always_xy=True).transform(lon, lat)
    side = round(size_m / px)
    rows, cols = np.indices((side, side))
    square = ((rows * px // 40 + cols * px // 40) % 2).astype(bool)
    img = np.zeros((3, side, side), dtype=np.uint8)
    img[0] = np.where(square, 200, 40)
    img[1] = np.where(square, 40, 180)
    mid = side // 2
    img[2, mid - 2 : mid + 2, :] = img[2, :, mid - 2 : mid + 2] = 255
    with rasterio.open(
        path, "w", driver="GTiff", width=side, height=side, count=3, dtype="uint8", crs=crs,
        transform=from_origin(e, n + size_m, px, px),
    ) as ds:  # fmt: skip
        ds.write(img)
    return path

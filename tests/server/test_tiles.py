"""The offline base map: a GeoTIFF cut into an MBTiles file (each tile where the source is,
in Web Mercator), the coarser zooms made from the finer, and the set served to the UI."""

from __future__ import annotations

import io
import math
import sqlite3
from pathlib import Path

import numpy as np
import pytest
from fastapi.testclient import TestClient
from PIL import Image

from server.app import create_app
from server.core.config import Settings
from server.tiles import MBTiles, TilesError, build_mbtiles, tile_bounds
from tests.helpers.api import ADMIN_TOKEN
from tests.helpers.rasters import checker_geotiff
from vehicle_agent.sim.harness import free_port

LON, LAT = 5.6650, 51.9850


def _merc(lon: float, lat: float) -> tuple[float, float]:
    r = 6378137.0
    return r * math.radians(lon), r * math.log(math.tan(math.pi / 4 + math.radians(lat) / 2))


def _xyz(lon: float, lat: float, z: int) -> tuple[int, int, float, float]:
    """The tile holding (lon, lat) at zoom z, and the pixel in it."""
    x, y = _merc(lon, lat)
    left, _, right, top = tile_bounds(z, 0, 0)
    size = right - left
    fx, fy = (x - left) / size, (top - y) / size
    return int(fx), int(fy), (fx % 1) * 256, (fy % 1) * 256


@pytest.fixture(scope="module")
def tileset(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, list[tuple[int, int, int]]]:
    d = tmp_path_factory.mktemp("tiles")
    src = checker_geotiff(d / "ortho.tif", lon=LON, lat=LAT, size_m=400.0, px=1.0)
    seen: list[tuple[int, int, int]] = []
    build_mbtiles(src, d / "farm.mbtiles", progress=lambda *a: seen.append(a))
    return d / "farm.mbtiles", seen


def test_a_geotiff_becomes_tiles_at_its_own_resolution_with_progress(
    tileset: tuple[Path, list[tuple[int, int, int]]],
) -> None:
    path, seen = tileset
    tiles = MBTiles(path)
    info = tiles.info
    # 1 m pixels: zoom 17 (0.74 m ground pixels at 52 deg) keeps them; 400 m spans a tile
    # from zoom 15 on
    assert (info.min_zoom, info.max_zoom) == (15, 17)
    w, s, _, n = info.bounds
    # the UTM square on the earth: its corners turned by the grid convergence (2 deg here)
    assert w == pytest.approx(LON, abs=3e-4) and s == pytest.approx(LAT, abs=3e-4)
    assert (n - s) * 111_320 == pytest.approx(400 * (math.cos(0.037) + math.sin(0.037)), rel=0.01)
    # the progress counted every tile, in order, to the total
    assert [d for d, _, _ in seen] == list(range(1, len(seen) + 1))
    assert seen[-1][1] == len(seen) and seen[0][2] == 17
    # the source's colours at their place: a red square's centre 20 m in from the corner
    for z in (17, 16, 15):
        lon = LON + 20 / (111_320 * math.cos(math.radians(LAT)))
        lat = LAT + 20 / 111_320
        x, y, i, j = _xyz(lon, lat, z)
        png = tiles.tile(z, x, y)
        assert png is not None, z
        px = np.asarray(Image.open(io.BytesIO(png)).convert("RGBA"))[int(j), int(i)]
        assert px[3] == 255 and px[0] > 150 and px[1] < 90, (z, px)
    # outside the image: transparent, or no tile at all
    x, y, i, j = _xyz(LON - 0.001, LAT - 0.001, 17)
    png = tiles.tile(17, x, y)
    if png is not None:
        assert np.asarray(Image.open(io.BytesIO(png)).convert("RGBA"))[int(j), int(i)][3] == 0
    assert tiles.tile(17, 0, 0) is None
    tiles.close()


def test_a_bad_source_or_too_many_tiles_is_refused_and_leaves_nothing(tmp_path: Path) -> None:
    bad = tmp_path / "not.tif"
    bad.write_bytes(b"no image")
    with pytest.raises(TilesError, match="not a GeoTIFF"):
        build_mbtiles(bad, tmp_path / "x.mbtiles")
    src = checker_geotiff(tmp_path / "o.tif", lon=LON, lat=LAT, size_m=200.0, px=2.0)
    with pytest.raises(TilesError, match="more than the limit of 10: give a lower max zoom"):
        build_mbtiles(src, tmp_path / "x.mbtiles", max_zoom=20, max_tiles=10)
    with pytest.raises(TilesError, match="zooms"):
        build_mbtiles(src, tmp_path / "x.mbtiles", min_zoom=18, max_zoom=16)
    assert not list(tmp_path.glob("x.mbtiles*"))
    with pytest.raises(TilesError, match="not an MBTiles file"):
        MBTiles(bad)
    empty = tmp_path / "empty.mbtiles"
    sqlite3.connect(empty).close()
    with pytest.raises(TilesError):
        MBTiles(empty)


def test_the_base_serves_its_tiles_and_says_which_base_map(
    tileset: tuple[Path, list[tuple[int, int, int]]], tmp_path: Path
) -> None:
    path, _ = tileset
    settings = Settings(
        data_dir=tmp_path, tiles=path, admin_token=ADMIN_TOKEN, secret_key="k" * 48,
        zenoh_listen=[f"tcp/127.0.0.1:{free_port()}"],
    )  # fmt: skip
    h = {"Authorization": f"Bearer {ADMIN_TOKEN}"}
    with TestClient(create_app(settings)) as c:
        bm = c.get("/api/v1/basemap", headers=h).json()
        assert bm["kind"] == "offline" and bm["url"] == "/api/v1/tiles/{z}/{x}/{y}"
        assert (bm["min_zoom"], bm["max_zoom"]) == (15, 17)
        x, y, _, _ = _xyz(LON + 0.001, LAT + 0.001, 17)
        # an image request sends no header: the token in the query
        r = c.get(f"/api/v1/tiles/17/{x}/{y}?access_token={ADMIN_TOKEN}")
        assert r.status_code == 200 and r.headers["content-type"] == "image/png"
        assert Image.open(io.BytesIO(r.content)).size == (256, 256)
        assert c.get(f"/api/v1/tiles/17/{x}/{y}").status_code == 401
        assert c.get("/api/v1/tiles/17/0/0", headers=h).status_code == 404
        r = c.get("/api/v1/tiles/3/8/0", headers=h)
        assert r.status_code == 422 and r.json()["detail"][0]["loc"] == ["path", "x"]
        assert c.get("/api/v1/tiles/31/0/0", headers=h).status_code == 422


def test_an_online_base_map_is_a_checked_template(tmp_path: Path) -> None:
    url = "https://tiles.example.org/{z}/{x}/{y}.png"
    settings = Settings(
        data_dir=tmp_path, tile_url=url, tile_attribution="(c) Example",
        admin_token=ADMIN_TOKEN, secret_key="k" * 48, zenoh_listen=[f"tcp/127.0.0.1:{free_port()}"],
    )  # fmt: skip
    with TestClient(create_app(settings)) as c:
        h = {"Authorization": f"Bearer {ADMIN_TOKEN}"}
        bm = c.get("/api/v1/basemap", headers=h).json()
        assert bm == {**bm, "kind": "online", "url": url, "attribution": "(c) Example"}
    with pytest.raises(ValueError, match=r"\{x\}"):
        Settings(tile_url="https://tiles.example.org/{z}/{y}.png")

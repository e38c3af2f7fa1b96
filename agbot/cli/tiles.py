"""`agbot tiles`: a GeoTIFF (an orthophoto or a satellite scene) cut into an MBTiles file,
the base map `agbot server --tiles` serves offline."""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path
from typing import TYPE_CHECKING

from agbot.cli._common import CliError

if TYPE_CHECKING:
    from agbot.cli._common import Subparsers


def add_parser(sub: Subparsers) -> None:
    t = sub.add_parser("tiles", help="cut a GeoTIFF into an MBTiles base map for the server")
    t.add_argument("geotiff", help="the image: any CRS, 1 band grey, 3 RGB or 4 RGBA")
    t.add_argument("--out", required=True, help="the MBTiles file to write")
    t.add_argument("--min-zoom", type=int, help="default: where the image spans one tile")
    t.add_argument("--max-zoom", type=int, help="default: the image's own resolution")
    t.add_argument("--max-tiles", type=int, default=200_000, help="refuse a bigger set")
    t.add_argument("--attribution", default="", help="the words the map shows for the image")
    t.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from server.tiles import TilesError, build_mbtiles

    src, out = Path(args.geotiff), Path(args.out)
    if not src.is_file():
        raise CliError(f"{src}: no such file")
    if out.suffix != ".mbtiles":
        raise CliError(f"--out {out}: name the file .mbtiles")
    if args.max_tiles < 1:
        raise CliError("--max-tiles must be at least 1")
    t0 = time.monotonic()
    last = [0.0]

    def progress(done: int, total: int, zoom: int) -> None:
        # a line on a terminal, redrawn twice a second: thousands of tiles take minutes
        now = time.monotonic()
        if now - last[0] < 0.5 and done < total:
            return
        last[0] = now
        end = "\n" if done == total else "\r"
        print(f"  zoom {zoom:2d}: {done}/{total} tiles ({100 * done / total:.0f} %)", end=end,
              file=sys.stderr, flush=True)  # fmt: skip

    try:
        info = build_mbtiles(
            src,
            out,
            min_zoom=args.min_zoom,
            max_zoom=args.max_zoom,
            max_tiles=args.max_tiles,
            attribution=args.attribution,
            progress=progress,
        )
    except TilesError as e:
        raise CliError(str(e)) from None
    w, s, east, n = info.bounds
    print(
        f"agbot tiles: {out}: {info.tiles} tiles, zooms {info.min_zoom}-{info.max_zoom}, "
        f"{w:.5f},{s:.5f} to {east:.5f},{n:.5f} in {time.monotonic() - t0:.1f} s; serve it with "
        f"`agbot server --tiles {out}`"
    )
    return 0

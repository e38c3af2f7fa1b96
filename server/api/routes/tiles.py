"""The UI's base map: what there is (`GET /basemap`) and the offline tiles themselves."""

from __future__ import annotations

from typing import Annotated

from fastapi import APIRouter, HTTPException, Path, Response

from server.api.deps import CurrentUser, QueryTokenUser, StateDep
from server.schemas import BaseMap

router = APIRouter(tags=["base map"])

Zoom = Annotated[int, Path(ge=0, le=30, description="zoom level")]
Index = Annotated[int, Path(ge=0, lt=1 << 30, description="column or row, from the north-west")]


@router.get("/basemap")
def base_map(state: StateDep, _: CurrentUser) -> BaseMap:
    """The base map the UI lays under the fields: the base station's own tiles (an MBTiles
    file, offline), an online tile URL template, or none (a plain background)."""
    tiles, cfg = state.tiles, state.settings
    if tiles is not None:
        info = tiles.info
        return BaseMap(
            kind="offline",
            url="/api/v1/tiles/{z}/{x}/{y}",
            attribution=info.attribution or info.name,
            min_zoom=info.min_zoom,
            max_zoom=info.max_zoom,
            bounds=list(info.bounds),
        )
    if cfg.tile_url is not None:
        return BaseMap(kind="online", url=cfg.tile_url, attribution=cfg.tile_attribution)
    return BaseMap(kind="none")


@router.get("/tiles/{z}/{x}/{y}", response_class=Response)
def get_tile(z: Zoom, x: Index, y: Index, state: StateDep, _: QueryTokenUser) -> Response:
    """A tile of the base station's MBTiles file (`agbot server --tiles`), XYZ numbering;
    the map passes the token as `access_token` (an image request sends no header)."""
    if state.tiles is None:
        raise HTTPException(status_code=404, detail="no tiles: start the server with --tiles")
    if x >= 1 << z or y >= 1 << z:
        raise HTTPException(
            status_code=422,
            detail=[
                {
                    "type": "value_error",
                    "loc": ["path", "x" if x >= 1 << z else "y"],
                    "msg": f"zoom {z} has tiles 0 to {(1 << z) - 1}",
                }
            ],
        )
    data = state.tiles.tile(z, x, y)
    if data is None:
        raise HTTPException(status_code=404, detail=f"no tile {z}/{x}/{y} in the set")
    # the set does not change while the server runs
    return Response(
        data, media_type=state.tiles.media_type, headers={"Cache-Control": "max-age=3600"}
    )

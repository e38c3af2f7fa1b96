"""A weed map's GeoJSON made the plain way, to check the streamed one against: each cell
projected on its own by `Projector.to_wgs84` and turned into GeoJSON by shapely's `mapping`,
its numbers rounded as the API documents them."""

from __future__ import annotations

import json
from typing import Any

import numpy as np
from shapely.geometry import mapping

from geo import Projector
from server.weedmap import WeedMap


def reference_collection(m: WeedMap, projector: Projector, **properties: Any) -> dict[str, Any]:
    """The FeatureCollection of `m`'s cells in their order, WGS84, `properties` added to the
    collection's; lists for shapely's tuples (as JSON gives them back)."""
    features = [
        {
            "type": "Feature",
            "geometry": json.loads(json.dumps(mapping(projector.to_wgs84(cell)))),
            "properties": {
                "cover_pct": {"weed": float(np.round(m.cover_pct[i], 3))},
                "uncertainty_pct": float(np.round(m.spread_pct[i], 3)),
                "nearest_sample_m": float(np.round(m.nearest_m[i], 2)),
            },
        }
        for i, cell in enumerate(m.cells)
    ]
    return {
        "type": "FeatureCollection",
        "properties": {"cell_m": m.cell_m, "classes": ["weed"], "method": "idw", **properties},
        "features": features,
    }

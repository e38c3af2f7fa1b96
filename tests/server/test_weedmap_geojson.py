"""The weed map's GeoJSON, streamed: its chunks join into the collection made cell by cell
the plain way (the very text `json.dumps` gives of it, so the same numbers), a block of
cells a chunk, and what it holds at once is a block's, not the map's."""

from __future__ import annotations

import json
import math
import tracemalloc

import numpy as np
import shapely
from hypothesis import example, given, settings
from hypothesis import strategies as st
from shapely.geometry import Polygon

from geo import Projector
from planner import local_polygon
from server.weedmap import WeedMap, geojson_chunks, weed_map
from tests.helpers.weedmap import reference_collection


def _map(
    w: float, h: float, angle: float, cell: float, *, holes: bool, samples: int = 12
) -> tuple[WeedMap, Projector]:
    """A w x h m field turned by `angle` degrees, with a square hole in its middle and a hole
    smaller than a cell near a corner if `holes`, mapped from random samples."""
    inner = [
        [(0.4 * w, 0.4 * h), (0.6 * w, 0.4 * h), (0.6 * w, 0.6 * h), (0.4 * w, 0.6 * h)],
        [(0.1 * w, 0.1 * h), (0.1 * w + 0.06, 0.1 * h), (0.1 * w + 0.06, 0.1 * h + 0.04)],
    ]
    fld = local_polygon([(0, 0), (w, 0), (w, h), (0, h)], inner if holes else [])
    poly = shapely.affinity.rotate(fld.boundary, angle, origin="centroid")
    assert isinstance(poly, Polygon)
    rng = np.random.default_rng(samples)
    x0, y0, x1, y1 = poly.bounds
    pts = rng.uniform([x0, y0], [x1, y1], (samples, 2))
    return weed_map(poly, pts, rng.gamma(1.5, 2.0, samples), cell_m=cell), fld.projector


@settings(max_examples=25, deadline=None)
@given(
    w=st.floats(5.0, 60.0),
    h=st.floats(5.0, 60.0),
    angle=st.floats(0.0, 90.0),
    cell=st.sampled_from([0.5, 1.0, 1.7, 2.5]),
    holes=st.booleans(),
    block=st.sampled_from([1, 7, 64, 4096]),
)
@example(w=20.0, h=50.0, angle=61.0, cell=0.5, holes=True, block=500)  # cells cut in two
def test_the_streamed_geojson_is_the_collection_made_cell_by_cell(
    w: float, h: float, angle: float, cell: float, holes: bool, block: int
) -> None:
    m, projector = _map(w, h, angle, cell, holes=holes)
    extra = {"samples": 12, "mean_cover_pct": 2.5}
    chunks = list(geojson_chunks(m, projector, properties=extra, block=block))
    want = reference_collection(m, projector, **extra)
    text = b"".join(chunks)
    assert json.loads(text) == want
    assert text == json.dumps(want, separators=(",", ":")).encode()
    # the head, a chunk of `block` cells at a time (the last one fewer), the tail
    n = len(m.cells)
    assert len(chunks) == 2 + math.ceil(n / block)
    sizes = [len(json.loads(b"[" + c.removeprefix(b",") + b"]")) for c in chunks[1:-1]]
    assert sizes == [min(block, n - i) for i in range(0, n, block)]


def test_squares_clipped_cells_and_cells_cut_in_two_all_come_out() -> None:
    """The example above has each kind of cell the text is made for its own way: whole
    squares, clipped cells of one ring, a cell round a hole and a cell cut in two."""
    m, _ = _map(20.0, 50.0, 61.0, 0.5, holes=True)
    kinds = shapely.get_type_id(m.cells)
    rings = shapely.get_num_interior_rings(m.cells)
    whole = shapely.area(m.cells) == 0.25
    polygon = kinds == shapely.GeometryType.POLYGON
    assert (polygon & whole).sum() > 1000 and (polygon & ~whole & (rings == 0)).sum() > 100
    assert (rings > 0).any() and (kinds == shapely.GeometryType.MULTIPOLYGON).any()


def test_streaming_holds_a_block_not_the_map() -> None:
    """40,000 cells, 14 MB of text: made as Python objects (the answer before it was
    streamed) it took about 90 MB; streamed, what is held at once stays a few blocks'."""
    m, projector = _map(200.0, 200.0, 0.0, 1.0, holes=False)
    assert len(m.cells) == 40_000
    tracemalloc.start()
    try:
        total = sum(len(c) for c in geojson_chunks(m, projector))
        _, peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    assert total > 14e6
    assert peak < 12e6, f"{peak / 1e6:.1f} MB"

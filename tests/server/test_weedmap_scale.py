"""The weed map at farm scale: the KD-tree interpolation is the brute-force inverse-distance
weighting it replaces, its memory does not grow with cells x samples, and the grid's cells
tile the field exactly."""

from __future__ import annotations

import tracemalloc

import numpy as np
import pytest
import shapely
from hypothesis import assume, given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays
from numpy.typing import NDArray

from planner import local_polygon
from server.weedmap import grid_cells, idw, weed_map

coords = st.floats(-100.0, 100.0, allow_nan=False, allow_infinity=False)


def brute_idw(
    samples: NDArray[np.float64],
    values: NDArray[np.float64],
    at: NDArray[np.float64],
    *,
    neighbours: int,
    radius_m: float | None = None,
    power: float = 2.0,
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    """Every distance, sorted, one point at a time: the reference."""
    est, spread, near = [], [], []
    for p in at:
        d = np.hypot(*(samples - p).T)
        order = np.argsort(d, kind="stable")[:neighbours]
        dk, vk = d[order], values[order]
        w = 1.0 / np.maximum(dk, 1e-6) ** power
        if radius_m is not None:
            w[1:] = np.where(dk[1:] <= radius_m, w[1:], 0.0)
        w = w / w.sum()
        e = float((w * vk).sum())
        est.append(e)
        spread.append(float(np.sqrt((w * (vk - e) ** 2).sum())))
        near.append(float(dk[0]))
    return np.array(est), np.array(spread), np.array(near)


@settings(max_examples=60, deadline=None)
@given(
    samples=arrays(np.float64, st.tuples(st.integers(1, 30), st.just(2)), elements=coords),
    at=arrays(np.float64, st.tuples(st.integers(1, 40), st.just(2)), elements=coords),
    values=st.lists(st.floats(0.0, 100.0), min_size=30, max_size=30),
    neighbours=st.integers(1, 14),
    radius=st.none() | st.floats(1.0, 80.0),
)
def test_the_kd_tree_map_is_the_brute_force_idw(
    samples: NDArray[np.float64],
    at: NDArray[np.float64],
    values: list[float],
    neighbours: int,
    radius: float | None,
) -> None:
    vals = np.array(values[: len(samples)])
    k = min(neighbours, len(samples))
    # where two samples tie for the k-th place either may be taken: compare elsewhere
    d = np.sort(np.hypot(*(samples[None, :, :] - at[:, None, :]).transpose(2, 0, 1)), axis=1)
    clear = np.ones(len(at), bool) if k == len(samples) else d[:, k] - d[:, k - 1] > 1e-9
    if radius is not None:  # nor where a neighbour sits on the radius, or ties the nearest
        clear &= ~(np.abs(d[:, :k] - radius) < 1e-9).any(axis=1)
        clear &= ~(np.diff(d[:, : k + 1], axis=1) < 1e-9).any(axis=1)
    assume(clear.any())
    got = idw(samples, vals, at, neighbours=neighbours, radius_m=radius)
    want = brute_idw(samples, vals, at, neighbours=neighbours, radius_m=radius)
    for g, w in zip(got, want, strict=True):
        np.testing.assert_allclose(g[clear], w[clear], rtol=1e-9, atol=1e-9)
    assert (vals.min() - 1e-9 <= got[0]).all() and (got[0] <= vals.max() + 1e-9).all()


def test_memory_does_not_grow_with_cells_times_samples() -> None:
    rng = np.random.default_rng(1)
    samples = rng.uniform(0, 1000, (5000, 2))
    at = rng.uniform(0, 1000, (300_000, 2))  # dense: 300k x 5k distances, 12 GB
    tracemalloc.start()
    try:
        est, _, _ = idw(samples, rng.uniform(0, 10, 5000), at)
        _, peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    assert len(est) == len(at)
    # the inputs' and outputs' own size and a block of neighbours, not cells x samples
    assert peak < 120e6, f"{peak / 1e6:.0f} MB"


@settings(max_examples=15, deadline=None)
@given(
    w=st.floats(5.0, 60.0),
    h=st.floats(5.0, 60.0),
    angle=st.floats(0.0, 90.0),
    cell=st.sampled_from([0.5, 1.0, 2.5]),
)
def test_the_cells_tile_the_field(w: float, h: float, angle: float, cell: float) -> None:
    hole = [(0.4 * w, 0.4 * h), (0.6 * w, 0.4 * h), (0.6 * w, 0.6 * h), (0.4 * w, 0.6 * h)]
    fld = local_polygon([(0, 0), (w, 0), (w, h), (0, h)], [hole])
    poly = shapely.affinity.rotate(fld.boundary, angle, origin="centroid")
    cells, index, (x0, y0), (rows, cols) = grid_cells(poly, cell_m=cell)
    areas = shapely.area(cells)
    assert areas.sum() == pytest.approx(poly.area, rel=1e-6)  # all of it, none twice
    assert (areas <= cell * cell + 1e-9).all()
    assert ((index >= 0) & (index < [rows, cols])).all()
    assert len({(r, c) for r, c in index.tolist()}) == len(index)
    # each cell inside its own grid square
    sq = shapely.box(x0 + index[:, 1] * cell, y0 + index[:, 0] * cell,
                     x0 + (index[:, 1] + 1) * cell, y0 + (index[:, 0] + 1) * cell)  # fmt: skip
    assert shapely.covers(shapely.buffer(sq, 1e-7), cells).all()


def test_a_map_is_made_for_every_cell_and_reproduces_its_samples() -> None:
    fld = local_polygon([(0, 0), (40, 0), (40, 30), (0, 30)])
    pts = np.array([[0.5, 0.5], [20.5, 10.5], [39.5, 29.5]]) + fld.boundary.bounds[:2]
    m = weed_map(fld.boundary, pts, np.array([1.0, 4.0, 9.0]), cell_m=1.0)
    assert len(m.cells) == len(m.centres) == len(m.cover_pct) == 1200
    at = np.argmin(np.hypot(*(m.centres - pts[1]).T))
    assert m.cover_pct[at] == pytest.approx(4.0, abs=1e-6) and m.nearest_m[at] < 1e-9

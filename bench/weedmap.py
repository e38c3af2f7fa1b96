"""Photos to weed map against the ground truth (issue 5): Pearson r of the map's cells with
the seeded weed field, over several seeds; and the time per photo analysed.

At farm scale (issue 15): the map of a 10 ha field from 1213 photos and of a 50 ha field
from 6065, 1 m cells, each in a fresh process: wall and CPU time of the map and of its
streamed GeoJSON, and each one's peak memory over what was resident before it (goals 10 ha
<= 2 s and <= 300 MB, 50 ha <= 10 s); the GeoTIFF's and the ISOXML zip's likewise; and the
KD-tree interpolation against the dense one it replaced, side by side on 2 ha (the dense one
on 10 ha needs cells x samples x 8 bytes several times over).
`python -m bench.weedmap [--scale-only]`."""

from __future__ import annotations

import multiprocessing
import statistics
import sys
import time
from typing import Any

import numpy as np
from numpy.typing import NDArray

from agbot.weed_survey import survey

SEEDS = (1, 2, 3, 4, 5)


def run() -> dict[str, Any]:
    return {**accuracy(), "scale": scale()}


def accuracy() -> dict[str, Any]:
    rows = []
    for seed in SEEDS:
        t0 = time.perf_counter()
        s = survey(seed)
        wall = time.perf_counter() - t0
        rows.append({"seed": seed, "r": s.pearson_r, "mae_pct": s.mae_pct,
                     "truth_mean_pct": s.truth_mean_pct, "photos": s.photos,
                     "ms_per_photo": 1e3 * wall / s.photos})  # fmt: skip
    rs = [r["r"] for r in rows]
    return {"runs": rows, "r_median": statistics.median(rs), "r_min": min(rs)}


def report(res: dict[str, Any]) -> str:
    lines = ["weed map from photos (40 x 60 m, samples every 4 m on every 2nd lane, 1 m cells):"]
    for r in res["runs"]:
        lines.append(
            f"  seed {r['seed']}: r {r['r']:.3f}, MAE {r['mae_pct']:.2f} points "
            f"(truth mean {r['truth_mean_pct']:.2f} %), {r['photos']} photos, "
            f"{r['ms_per_photo']:.0f} ms per photo (render + analysis)"
        )
    lines.append(f"  Pearson r median {res['r_median']:.3f}, min {res['r_min']:.3f} (goal >= 0.8)")
    if "scale" in res:
        lines.append(report_scale(res["scale"]))
    return "\n".join(lines)


SCALE = {"10 ha": (400.0, 250.0, 1213), "50 ha": (1000.0, 500.0, 6065)}
GOALS_S = {"10 ha": 2.0, "50 ha": 10.0}


def _kib(key: str) -> float:
    """A /proc/self/status figure [MB]."""
    text = open("/proc/self/status").read()  # noqa: SIM115 (one read)
    return int(text.split(f"{key}:")[1].split()[0]) / 1024


def _peak_from_here() -> float:
    """The resident memory now [MB], the peak (VmHWM) reset to it (Linux's clear_refs 5):
    each step's peak is then its own, not the largest of the steps before."""
    with open("/proc/self/clear_refs", "w") as f:
        f.write("5")
    return _kib("VmRSS")


def _map_case(w: float, h: float, photos: int) -> dict[str, float]:
    """In a fresh process: the map of a w x h m field from `photos` photos, then its streamed
    GeoJSON (read chunk by chunk, as the answer is sent), its GeoTIFF and its ISOXML
    prescription, each step's CPU time and peak memory over what was resident before it."""
    from planner import local_polygon
    from server.isoxml import prescription
    from server.weedmap import geojson_chunks, to_geotiff, weed_map

    fld = local_polygon([(0, 0), (w, 0), (w, h), (0, h)])
    rng = np.random.default_rng(0)
    x0, y0, x1, y1 = fld.boundary.bounds
    pts = rng.uniform([x0, y0], [x1, y1], (photos, 2))
    cover = rng.gamma(1.5, 2.0, photos)
    before = _peak_from_here()
    t0, c0 = time.perf_counter(), time.process_time()
    m = weed_map(fld.boundary, pts, cover, cell_m=1.0)
    out = {"cells": len(m.cells), "map_s": time.perf_counter() - t0,
           "map_cpu_s": time.process_time() - c0,
           "map_peak_mb": _kib("VmHWM") - before}  # fmt: skip
    base = _peak_from_here()
    t0, c0 = time.perf_counter(), time.process_time()
    size = chunks = largest = 0
    for chunk in geojson_chunks(m, fld.projector):
        size, chunks, largest = size + len(chunk), chunks + 1, max(largest, len(chunk))
    out |= {"geojson_s": time.perf_counter() - t0, "geojson_cpu_s": time.process_time() - c0,
            "geojson_peak_mb": _kib("VmHWM") - base, "geojson_mb": size / 1e6,
            "chunks": chunks, "largest_mb": largest / 1e6}  # fmt: skip
    exports = {
        "geotiff": lambda: to_geotiff(m, fld.projector),
        "isoxml": lambda: prescription(m, fld.boundary, fld.projector, name="bench")[0],
    }
    for name, make in exports.items():
        base = _peak_from_here()
        c0 = time.process_time()
        data = make()
        out |= {f"{name}_cpu_s": time.process_time() - c0,
                f"{name}_peak_mb": _kib("VmHWM") - base, f"{name}_mb": len(data) / 1e6}  # fmt: skip
        del data
    return out


def dense_idw(
    samples: NDArray[np.float64], values: NDArray[np.float64], at: NDArray[np.float64]
) -> NDArray[np.float64]:
    """The interpolation the map had before issue 15: every cell to every sample."""
    d = np.linalg.norm(at[:, None, :] - samples[None, :, :], axis=2)
    k = min(12, len(samples))
    idx = np.argpartition(d, k - 1, axis=1)[:, :k]
    dk = np.take_along_axis(d, idx, axis=1)
    w = 1.0 / np.maximum(dk, 1e-6) ** 2
    w /= w.sum(axis=1, keepdims=True)
    out: NDArray[np.float64] = (w * values[idx]).sum(axis=1)
    return out


def _side_by_side(repeats: int = 5) -> dict[str, float]:
    """Dense and KD-tree interpolation of 2 ha (20,000 cells, 243 photos), alternated."""
    from server.weedmap import idw

    rng = np.random.default_rng(1)
    samples = rng.uniform(0, [200, 100], (243, 2))
    values = rng.gamma(1.5, 2.0, 243)
    gx, gy = np.meshgrid(np.arange(200) + 0.5, np.arange(100) + 0.5)
    at = np.column_stack([gx.ravel(), gy.ravel()])
    dense, tree = [], []
    for _ in range(repeats):
        t0 = time.perf_counter()
        a = dense_idw(samples, values, at)
        t1 = time.perf_counter()
        b = idw(samples, values, at)[0]
        t2 = time.perf_counter()
        dense.append(t1 - t0)
        tree.append(t2 - t1)
    assert np.allclose(a, b)
    d, t = statistics.median(dense), statistics.median(tree)
    return {"dense_ms": 1e3 * d, "kdtree_ms": 1e3 * t, "ratio": d / t}


def scale() -> dict[str, Any]:
    ctx = multiprocessing.get_context("spawn")
    out: dict[str, Any] = {}
    with ctx.Pool(1, maxtasksperchild=1) as pool:
        for name, (w, h, n) in SCALE.items():
            out[name] = pool.apply(_map_case, (w, h, n))
    out["2 ha side by side"] = _side_by_side()
    return out


def report_scale(res: dict[str, Any]) -> str:
    lines = ["weed map at farm scale (1 m cells, a fresh process each; peaks over the memory "
             "resident before each step):"]  # fmt: skip
    for name, (_w, _h, n) in SCALE.items():
        r = res[name]
        lines.append(
            f"  {name}, {n} photos: {r['cells']:,} cells; map {r['map_s']:.2f} s wall "
            f"({r['map_cpu_s']:.2f} s CPU), peak +{r['map_peak_mb']:.0f} MB "
            f"(goal map <= {GOALS_S[name]:g} s" + (", <= 300 MB)" if name == "10 ha" else ")")
        )
        lines.append(
            f"    GeoJSON streamed: {r['geojson_s']:.2f} s wall ({r['geojson_cpu_s']:.2f} s "
            f"CPU), {r['geojson_mb']:.0f} MB of text in {r['chunks']} chunks (largest "
            f"{r['largest_mb']:.1f} MB), peak +{r['geojson_peak_mb']:.0f} MB"
        )
        lines.append(
            f"    GeoTIFF {r['geotiff_cpu_s']:.2f} s CPU, {r['geotiff_mb']:.1f} MB, peak "
            f"+{r['geotiff_peak_mb']:.0f} MB; ISOXML zip {r['isoxml_cpu_s']:.2f} s CPU, "
            f"{r['isoxml_mb']:.1f} MB, peak +{r['isoxml_peak_mb']:.0f} MB"
        )
    s = res["2 ha side by side"]
    lines.append(
        f"  2 ha interpolation, medians: dense {s['dense_ms']:.0f} ms, KD-tree "
        f"{s['kdtree_ms']:.0f} ms ({s['ratio']:.1f}x)"
    )
    return "\n".join(lines)


if __name__ == "__main__":
    if "--scale-only" in sys.argv[1:]:
        print(report_scale(scale()))
    else:
        print(report(run()))

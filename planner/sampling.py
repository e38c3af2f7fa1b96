"""Sample points on the lanes: a regular grid, or adaptive from a prior weed map.

Samples lie on lane centre lines, so the vehicle reaches them without leaving the inter-row
spaces. The grid is aligned across the whole field (every `spacing` along the rows from a
common origin, on every k-th lane); staggered, every other sampled lane is shifted by half a
spacing, so the largest distance from a point of the field to a sample shrinks for the same
number of samples. The adaptive strategy (the base station's dynamic sampling,
thesis ref. [59]) scores candidate positions every spacing/4 along every lane by the prior's
density at that point plus its uncertainty there (large far from the prior's data), and takes
the best `budget` of them at least `min_separation` apart.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import shapely
from shapely.geometry import Point, shape
from shapely.prepared import prep

from geo import Projector
from planner.field import FieldError
from planner.lanes import Lane, Layout
from protocol.plan import SamplingSpec

# adaptive sampling weighs at most this many candidate points
MAX_CANDIDATES = 200_000


@dataclass(frozen=True)
class Sample:
    id: str
    lane: int  # index into layout.lanes
    along: float
    x: float
    y: float


@dataclass(frozen=True)
class Prior:
    """Prior weed density at points in the local frame: xy (m, 2), density (m,) in [0, 1],
    uncertainty (m,) in [0, 1]."""

    xy: np.ndarray
    density: np.ndarray
    uncertainty: np.ndarray

    def score(self, pts: np.ndarray, scale: float) -> np.ndarray:
        """Inverse-distance-weighted density plus uncertainty, which grows with the distance
        to the nearest prior point (1 beyond `scale`)."""
        d = np.hypot(pts[:, None, 0] - self.xy[None, :, 0], pts[:, None, 1] - self.xy[None, :, 1])
        w = 1.0 / np.maximum(d, 0.5) ** 2
        dens = (w * self.density[None, :]).sum(1) / w.sum(1)
        unc_data = (w * self.uncertainty[None, :]).sum(1) / w.sum(1)
        unc_far = np.minimum(1.0, d.min(1) / scale)
        return np.asarray(dens + np.maximum(unc_data, unc_far))


def read_prior(path: str | Path, projector: Projector) -> Prior:
    """A prior map: a GeoJSON FeatureCollection (WGS84) of points or polygons (their centroids)
    with a `density` property (fraction 0-1, or percent if any value exceeds 1) and optionally
    `uncertainty` (same scale)."""
    p = Path(path)
    try:
        obj = json.loads(p.read_text(encoding="utf-8"))
    except (OSError, json.JSONDecodeError) as e:
        raise FieldError(f"{p}: cannot read the prior map ({e})") from None
    xy, dens, unc = [], [], []
    for k, f in enumerate(obj.get("features", []) if isinstance(obj, dict) else []):
        props = f.get("properties") or {}
        if "density" not in props:
            raise FieldError(f"{p}: feature {k} has no 'density' property")
        try:
            g = shape(f["geometry"])
            c = g.centroid
            xy.append(projector.point_to_local(float(c.x), float(c.y)))
            dens.append(float(props["density"]))
            unc.append(float(props.get("uncertainty", 0.0)))
        except (KeyError, TypeError, ValueError) as e:
            raise FieldError(f"{p}: feature {k}: {e}") from None
    if not xy:
        raise FieldError(f"{p}: the prior map has no features")
    d, u = np.array(dens), np.array(unc)
    if not (np.all(np.isfinite(d)) and np.all(np.isfinite(u))):
        raise FieldError(f"{p}: a density or uncertainty is not a finite number")
    scale = 100.0 if max(d.max(), u.max()) > 1.0 else 1.0
    return Prior(np.array(xy), np.clip(d / scale, 0, 1), np.clip(u / scale, 0, 1))


def place_samples(
    lay: Layout,
    spec: SamplingSpec | None,
    prior: Prior | None = None,
    *,
    track: float = 1.0,
    max_samples: int = 10_000,
) -> list[Sample]:
    """The samples `spec` asks for (none without one): placed by `prior` when there is one,
    else on the grid (sampled lanes `spec.lane_step(track)` apart); FieldError naming the
    parameter when the design asks for more than `max_samples`."""
    if spec is None:
        return []
    if prior is not None:
        if spec.budget is not None and spec.budget > max_samples:
            raise FieldError(
                f"a budget of {spec.budget} samples is over the limit of {max_samples}",
                loc=("sampling", "budget"),
            )
        return adaptive_samples(lay, spec, prior)
    return grid_samples(lay, spec, step=spec.lane_step(track), max_samples=max_samples)


def _grid_origin(lay: Layout) -> float:
    return min(lane.a0 for lane in lay.lanes)


def _grid_ks(lane: Lane, origin: float, spacing: float, shift: float) -> range:
    """The grid numbers k whose positions origin + shift + spacing / 2 + k spacing lie on
    `lane` (k >= 0)."""
    base = origin + shift + spacing / 2
    k0 = max(0, math.ceil((lane.a0 - base) / spacing))
    k1 = math.floor((lane.a1 - base) / spacing)
    return range(k0, max(k0, k1 + 1))


def grid_samples(
    lay: Layout, spec: SamplingSpec, *, step: int | None = None, max_samples: int = 10_000
) -> list[Sample]:
    """Every `spec.spacing_m` along every `step`-th lane (default `spec.every_lanes`), from a
    field-wide origin; staggered: every other sampled lane half a spacing on. Counted before
    they are placed, so a design over `max_samples` is refused without being built."""
    fr = lay.frame
    if not lay.lanes:
        return []
    step = step or spec.every_lanes
    origin = _grid_origin(lay)
    sp = spec.spacing_m
    plan: list[tuple[int, Lane, range, float]] = []
    n = 0
    for li, lane in enumerate(lay.lanes):
        if lane.index % step:
            continue
        odd = (lane.index // step) % 2 == 1
        shift = sp / 2 if spec.pattern == "staggered" and odd else 0.0
        ks = _grid_ks(lane, origin, sp, shift)
        plan.append((li, lane, ks, shift))
        n += len(ks)
        if n > max_samples:
            raise FieldError(
                f"the sample design asks for over {max_samples} samples (the limit): "
                f"space them wider than {sp:g} m",
                loc=("sampling", "spacing_m"),
            )
    inside = shapely.buffer(lay.cropped, 1e-9)  # a lane may drive through a gap of the crop
    shapely.prepare(inside)
    out = []
    for li, lane, ks, shift in plan:
        a = origin + shift + sp / 2 + np.arange(ks.start, ks.stop) * sp
        (ux, uy), (nx, ny) = fr.u, fr.n
        x, y = a * ux + lane.across * nx, a * uy + lane.across * ny
        keep = shapely.contains_xy(inside, x, y)
        for k, ak, xk, yk in zip(ks, a.tolist(), x.tolist(), y.tolist(), strict=True):
            if keep[k - ks.start]:
                out.append(Sample(f"s{lane.index:04d}-{k:05d}", li, ak, xk, yk))
    return out


def adaptive_samples(lay: Layout, spec: SamplingSpec, prior: Prior) -> list[Sample]:
    if spec.budget is None:
        raise FieldError("adaptive sampling needs a sample budget", loc=("sampling", "budget"))
    fr = lay.frame
    step = spec.spacing_m / 4
    counts = [max(1, int(lane.length // step)) for lane in lay.lanes]
    if sum(counts) > MAX_CANDIDATES:
        raise FieldError(
            f"adaptive sampling weighs a point every {step:g} m of lane: over "
            f"{MAX_CANDIDATES} points on this field; space the samples wider than "
            f"{spec.spacing_m:g} m",
            loc=("sampling", "spacing_m"),
        )
    cand: list[tuple[int, float]] = []
    for li, (lane, n) in enumerate(zip(lay.lanes, counts, strict=True)):
        cand.extend((li, lane.a0 + (i + 0.5) * lane.length / n) for i in range(n))
    if not cand:
        return []
    inside = prep(lay.cropped.buffer(1e-9))
    cand = [(li, a) for li, a in cand if inside.contains(Point(fr.point(a, lay.lanes[li].across)))]
    if not cand:
        return []
    pts = np.array([fr.point(a, lay.lanes[li].across) for li, a in cand])
    # scored in blocks: the distances to the prior's points are a block by the prior's size
    block = max(1, 2_000_000 // max(1, len(prior.xy)))
    score = np.concatenate(
        [prior.score(pts[k : k + block], spec.spacing_m) for k in range(0, len(pts), block)]
    )
    order = np.argsort(-score, kind="stable")
    chosen: list[int] = []
    sep2 = spec.min_separation_m**2
    for i in order:
        if len(chosen) >= spec.budget:
            break
        if all((pts[i, 0] - pts[j, 0]) ** 2 + (pts[i, 1] - pts[j, 1]) ** 2 >= sep2 for j in chosen):
            chosen.append(int(i))
    out = []
    for i in sorted(chosen, key=lambda i: (cand[i][0], cand[i][1])):
        li, a = cand[i]
        out.append(
            Sample(
                f"a{lay.lanes[li].index:04d}-{int(a * 10):07d}",
                li,
                a,
                float(pts[i, 0]),
                float(pts[i, 1]),
            )
        )
    return out

"""Sample points on the lanes: a regular grid, or adaptive from a prior weed map.

Samples lie on lane centre lines, so the vehicle reaches them without leaving the inter-row
spaces. The grid is aligned across the whole field (every `spacing` along the rows from a
common origin, on every k-th lane). The adaptive strategy (the base station's dynamic sampling,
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
from shapely.geometry import Point, shape
from shapely.prepared import prep

from geo import Projector
from planner.field import FieldError
from planner.lanes import Layout
from protocol.plan import SamplingSpec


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
    lay: Layout, spec: SamplingSpec | None, prior: Prior | None = None
) -> list[Sample]:
    """The samples `spec` asks for (none without one): placed by `prior` when there is one,
    else on the grid."""
    if spec is None:
        return []
    return adaptive_samples(lay, spec, prior) if prior is not None else grid_samples(lay, spec)


def grid_samples(lay: Layout, spec: SamplingSpec) -> list[Sample]:
    fr = lay.frame
    if not lay.lanes:
        return []
    inside = prep(lay.cropped.buffer(1e-9))  # a lane may drive through a gap of the crop
    origin = min(lane.a0 for lane in lay.lanes)
    out = []
    for li, lane in enumerate(lay.lanes):
        if lane.index % spec.every_lanes:
            continue
        k0 = math.ceil((lane.a0 - origin - spec.spacing_m / 2) / spec.spacing_m)
        k = max(k0, 0)
        while True:
            a = origin + spec.spacing_m / 2 + k * spec.spacing_m
            if a > lane.a1:
                break
            if a >= lane.a0:
                x, y = fr.point(a, lane.across)
                if inside.contains(Point(x, y)):
                    out.append(Sample(f"s{lane.index:04d}-{k:05d}", li, a, x, y))
            k += 1
    return out


def adaptive_samples(lay: Layout, spec: SamplingSpec, prior: Prior) -> list[Sample]:
    if spec.budget is None:
        raise FieldError("adaptive sampling needs a sample budget", loc=("sampling", "budget"))
    fr = lay.frame
    step = spec.spacing_m / 4
    cand: list[tuple[int, float]] = []
    for li, lane in enumerate(lay.lanes):
        n = max(1, int(lane.length // step))
        cand.extend((li, lane.a0 + (i + 0.5) * lane.length / n) for i in range(n))
    if not cand:
        return []
    inside = prep(lay.cropped.buffer(1e-9))
    cand = [(li, a) for li, a in cand if inside.contains(Point(fr.point(a, lay.lanes[li].across)))]
    if not cand:
        return []
    pts = np.array([fr.point(a, lay.lanes[li].across) for li, a in cand])
    order = np.argsort(-prior.score(pts, spec.spacing_m))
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

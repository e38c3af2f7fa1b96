"""A simulated weed survey from photos to map, against its ground truth: the vehicle's
simulated camera (each sample photographed where the plan puts it, no driving) wired to the
base station's analysis and map.

Used by the test of the photo-to-map pipeline and by `python -m bench.weedmap`."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from planner.field import Field, local_polygon
from planner.mission import plan_mission
from protocol.plan import CropSpec, SamplingSpec
from server.analysis import analyse, decode_image
from server.weedmap import WeedMap, weed_map
from vehicle_agent.platforms.sim import photograph_samples, world_for
from vehicle_agent.sim.camera import SowingDrift
from vehicle_agent.sim.weeds import WeedField


@dataclass(frozen=True)
class Survey:
    pearson_r: float
    mae_pct: float  # mean absolute error of the cells' cover [percentage points]
    photos: int
    cells: int
    truth_mean_pct: float
    map: WeedMap
    field: Field
    truth: WeedField


def survey(
    seed: int,
    *,
    width_m: float = 40.0,
    length_m: float = 60.0,
    spacing_m: float = 4.0,
    every_lanes: int = 2,
    cell_m: float = 1.0,
    drift_m: float = 0.05,
) -> Survey:
    fld = local_polygon([(0, 0), (width_m, 0), (width_m, length_m), (0, length_m)])
    plan = plan_mission(
        fld,
        CropSpec(row_spacing=0.5, sowing_direction_deg=0.0, headland_m=4.0),
        sampling=SamplingSpec(spacing_m=spacing_m, every_lanes=every_lanes),
    )
    truth = WeedField.seeded(seed, fld.boundary.bounds)
    world = world_for(
        plan.mission.legs,
        row_spacing=0.5,
        track=1.0,
        seed=seed,
        weeds=truth,
        drift=SowingDrift.seeded(seed, scale=drift_m),
    )
    pts, covers = [], []
    for photo in photograph_samples(plan.mission, world):
        a = analyse(
            decode_image(photo.image), row_spacing=0.5, row_angle=world.heading - photo.theta
        )
        pts.append((photo.x, photo.y))
        covers.append(a.weed_cover_pct)
    m = weed_map(fld.boundary, np.array(pts), np.array(covers), cell_m=cell_m)
    want = np.array([100.0 * truth.cover(x, y) for x, y in m.centres])
    return Survey(
        pearson_r=float(np.corrcoef(m.cover_pct, want)[0, 1]),
        mae_pct=float(np.mean(np.abs(m.cover_pct - want))),
        photos=len(pts),
        cells=len(m.cells),
        truth_mean_pct=float(want.mean()),
        map=m,
        field=fld,
        truth=truth,
    )

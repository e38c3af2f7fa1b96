"""Planning speed and quality (issue 3): a 10 ha rectangle, a 50 ha U-shaped field (1000 m x
700 m minus a 500 m x 400 m notch, rows along the long side), and each with a 40 m x 40 m
hole; 1 m lanes. Goals: the whole route (turns joined across cells) in <= 1 s for 50 ha,
coverage >= 99.5 % of the cropped area, no point of any turn outside the field, 10,000 sample
points in <= 0.2 s."""

from __future__ import annotations

import statistics
import time
from typing import Any

from shapely.geometry import LineString

from planner import Field, Footprint, local_polygon, plan_mission
from planner.sampling import grid_samples
from protocol import VehicleParams
from protocol.plan import CropSpec, SamplingSpec
from tests.helpers.plans import ALONG_X

# rows along x, the fields' long side: a true bearing, 2 deg off 90 in this grid (0.5 E, zone 31)
CROP = CropSpec(row_spacing=1.0, sowing_direction_deg=ALONG_X, headland_m=6.0)
HOLE = [(480, 280), (520, 280), (520, 320), (480, 320)]


def fields() -> dict[str, Field]:
    rect = [(0, 0), (400, 0), (400, 250), (0, 250)]  # 10 ha
    u_shape = [
        (0, 0),
        (1000, 0),
        (1000, 700),
        (750, 700),
        (750, 300),
        (250, 300),
        (250, 700),
        (0, 700),
    ]
    hole_rect = [(180, 105), (220, 105), (220, 145), (180, 145)]
    hole_u = [(480, 130), (520, 130), (520, 170), (480, 170)]
    return {
        "10 ha rectangle": local_polygon(rect),
        "10 ha rectangle + hole": local_polygon(rect, [hole_rect]),
        "50 ha U": local_polygon(u_shape),
        "50 ha U + hole": local_polygon(u_shape, [hole_u]),
    }


def outside_m(plan: Any) -> float:
    """How far the vehicle's footprint reaches outside the field on any turn or transition."""
    fp = Footprint.of(VehicleParams())
    worst = 0.0
    outer = plan.field.boundary
    for piece in plan.pieces:
        if piece.kind == "lane":
            continue
        swept = LineString(piece.path).buffer(fp.radius)
        d = swept.difference(outer).area
        if d > 1e-9:
            worst = max(worst, d)
    return worst


def run() -> dict[str, Any]:
    out: dict[str, Any] = {}
    for name, fld in fields().items():
        times = []
        for _ in range(3):
            t0 = time.perf_counter()
            plan = plan_mission(fld, CROP)
            times.append(time.perf_counter() - t0)
        st = plan.mission.stats
        out[name] = {
            "area_ha": fld.area_m2 / 1e4,
            "time_s": statistics.median(times),
            "path_km": st.path_length_m / 1e3,
            "turns": st.turns,
            "cells": st.cells,
            "coverage": st.coverage,
            "crossings": st.wheel_crossings_in_crop,
            "outside_m2": outside_m(plan),
            "legs": len(plan.mission.legs),
        }
    # 10,000 samples: 50 ha, every lane, one per 47 m
    plan = plan_mission(fields()["50 ha U"], CROP)
    spec = SamplingSpec(spacing_m=47.0, every_lanes=1)
    t0 = time.perf_counter()
    samples = grid_samples(plan.layout, spec)
    out["samples"] = {"n": len(samples), "time_s": time.perf_counter() - t0}
    return out


def report(res: dict[str, Any]) -> str:
    lines = [
        "planning (goals: 50 ha <= 1 s, coverage >= 99.5 %, no turn outside the field,"
        " 10,000 samples <= 0.2 s)"
    ]
    for name, r in res.items():
        if name == "samples":
            continue
        lines.append(
            f"  {name:24s} {r['area_ha']:5.1f} ha: {r['time_s']:.2f} s, {r['legs']} legs, "
            f"path {r['path_km']:.1f} km, {r['turns']} turns, {r['cells']} cells, coverage "
            f"{100 * r['coverage']:.2f} %, wheel crossings {r['crossings']}, footprint outside "
            f"the field {r['outside_m2']:.3f} m^2"
        )
    s = res["samples"]
    lines.append(f"  {s['n']} grid samples on the 50 ha field in {s['time_s']:.3f} s")
    return "\n".join(lines)


if __name__ == "__main__":
    print(report(run()))

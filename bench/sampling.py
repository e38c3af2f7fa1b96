"""Sampling missions (issue 13): the figures it asks for, sampling mode unless said.

- The 10 ha rectangle (420 m east-west by 238 m, drawn in WGS84 at 5.6 E 52 N), rows 0.5 m,
  headland 6 m, a 20 x 20 m grid, sown due north (a true bearing): path <= 6 km, estimated
  time <= 3 h, every sample visited, no wheel crossing a crop row, the whole footprint inside
  the field; the same in coverage mode with coverage >= 99.5 %.
- The 50 ha U-field with a 40 m hole (bench.planning's), 1 m lanes, the same grid: the whole
  plan in-process, after a warm-up, <= 0.3 s sampling and <= 0.5 s coverage; the ordering
  strategy's share.
- The four repository fields (0.5 m rows, 4 m headland, a sample every 20 m on every 4th lane,
  sown at 30 deg): lanes driven, km, hours and samples, sampling against coverage.
"""

from __future__ import annotations

import math
import statistics
import time
from typing import Any

from shapely.geometry import LineString, Polygon

from bench.planning import CROP, fields
from planner import Footprint, Order, Plan, Task, build_field, plan_mission, read_field
from planner.order import FastestOrder
from protocol import VehicleParams
from protocol.plan import CropSpec, PlanOptions, SamplingSpec
from tests.helpers.golden import FIELDS

GRID = SamplingSpec(spacing_m=20.0, across_m=20.0)
REPO: list[tuple[str, Any, dict[str, Any]]] = [
    ("nl_field_188", FIELDS / "nl_field_188.wkt", {}),
    ("ee_field_103", FIELDS / "ee_field_103.wkt", {}),
    ("ee_field_130", FIELDS / "ee_field_130.wkt", {}),
    ("at_isoxml_zones", FIELDS / "at_isoxml_zones.geojson",
     {"feature": "border", "holes": ["zone3"]}),
]  # fmt: skip


def rectangle(
    lon: float = 5.6, lat: float = 52.0, east_m: float = 420.0, north_m: float = 238.0
) -> Any:
    dlon = east_m / (111_320.0 * math.cos(math.radians(lat)))
    dlat = north_m / 110_574.0
    return build_field(
        Polygon([(lon, lat), (lon + dlon, lat), (lon + dlon, lat + dlat), (lon, lat + dlat)])
    )


def footprint_outside_m2(plan: Plan) -> float:
    """The largest area of the footprint's sweep outside the field over any leg."""
    fp = Footprint.of(VehicleParams())
    worst = 0.0
    for piece in plan.pieces:
        swept = LineString(piece.path).buffer(fp.radius) if len(set(piece.path)) > 1 else None
        if swept is not None:
            worst = max(worst, swept.difference(plan.field.boundary).area)
    return worst


def every_sample_visited(plan: Plan) -> bool:
    """Each sample ends a stopping lane leg with its photo, once."""
    photos = [a.sample_id for leg in plan.mission.legs for a in leg.actions]
    return sorted(photos) == sorted(s.id for s in plan.samples)


def _row(plan: Plan) -> dict[str, Any]:
    st = plan.mission.stats
    return {
        "mode": st.mode,
        "lanes_driven": st.lanes_driven,
        "lanes": st.lanes,
        "km": st.path_length_m / 1e3,
        "hours": st.estimated_time_s / 3600,
        "samples": st.samples,
        "coverage": st.coverage,
        "crossings": st.wheel_crossings_in_crop,
    }


class _Timed:
    """The order strategy with the time it took."""

    def __init__(self, order: Order) -> None:
        self.order = order
        self.s = 0.0

    def __call__(self, task: Task) -> Any:
        t0 = time.perf_counter()
        route = self.order(task)
        self.s += time.perf_counter() - t0
        return route


def timed(fld: Any, crop: CropSpec, mode: str, repeats: int = 5) -> dict[str, float]:
    """Median whole-plan time in-process after a warm-up, and the order's share of it."""
    options = PlanOptions(mode=mode)
    plan_mission(fld, crop, sampling=GRID, options=options)
    whole, cpu, share = [], [], []
    for _ in range(repeats):
        order = _Timed(FastestOrder())
        t0, c0 = time.perf_counter(), time.process_time()
        plan_mission(fld, crop, sampling=GRID, options=options, order=order)
        dt = time.perf_counter() - t0
        whole.append(dt)
        cpu.append(time.process_time() - c0)  # what a loaded machine's wall time hides
        share.append(order.s / dt)
    return {
        "median_s": statistics.median(whole),
        "cpu_s": statistics.median(cpu),
        "order_share": statistics.median(share),
    }


def run() -> dict[str, Any]:
    out: dict[str, Any] = {}
    rect = rectangle()
    crop = CropSpec(row_spacing=0.5, sowing_direction_deg=0.0, headland_m=6.0)
    for mode in ("sampling", "coverage"):
        options = PlanOptions(mode=mode)
        plan = plan_mission(rect, crop, sampling=GRID, options=options)
        out[f"rectangle {mode}"] = {
            **_row(plan),
            "cells": plan.mission.stats.cells,
            "every_sample_visited": every_sample_visited(plan),
            "outside_m2": footprint_outside_m2(plan),
        }
    u = fields()["50 ha U + hole"]
    out["u_field"] = {mode: timed(u, CROP, mode) for mode in ("sampling", "coverage")}
    for name, path, kw in REPO:
        fld = read_field(path, **kw)
        c30 = CropSpec(row_spacing=0.5, sowing_direction_deg=30.0)
        spec = SamplingSpec(spacing_m=20.0, every_lanes=4)
        out[name] = {}
        for mode in ("sampling", "coverage"):
            options = PlanOptions(mode=mode)
            out[name][mode] = _row(plan_mission(fld, c30, sampling=spec, options=options))
    return out


def report(res: dict[str, Any]) -> str:
    lines = ["sampling missions (issue 13)"]
    for mode, goal in (("sampling", "goals: <= 6 km, <= 3 h"), ("coverage", "goal: >= 99.5 %")):
        r = res[f"rectangle {mode}"]
        lines.append(
            f"  10 ha rectangle 420 x 238 m, 20 x 20 m grid, {mode} ({goal}): "
            f"{r['lanes_driven']}/{r['lanes']} lanes in {r['cells']} cell(s), {r['km']:.2f} km, "
            f"{r['hours']:.2f} h, {r['samples']} samples, every one visited "
            f"{r['every_sample_visited']}, wheel crossings {r['crossings']}, footprint outside "
            f"the field {r['outside_m2']:.3f} m^2, coverage {100 * r['coverage']:.2f} %"
        )
    u = res["u_field"]
    lines.append(
        "  50 ha U + 40 m hole, 1 m lanes, whole plan in-process (goals 0.3 s, 0.5 s): "
        f"sampling {u['sampling']['median_s']:.3f} s (CPU {u['sampling']['cpu_s']:.3f} s; "
        f"ordering {100 * u['sampling']['order_share']:.0f} %), coverage "
        f"{u['coverage']['median_s']:.3f} s (CPU {u['coverage']['cpu_s']:.3f} s; ordering "
        f"{100 * u['coverage']['order_share']:.0f} %)"
    )
    lines.append("  repository fields at 30 deg, 20 m on every 4th lane: sampling vs coverage")
    for name, _, _ in REPO:
        s, c = res[name]["sampling"], res[name]["coverage"]
        lines.append(
            f"    {name:16s} lanes {s['lanes_driven']:3d} vs {c['lanes_driven']:3d}, "
            f"{s['km']:5.2f} vs {c['km']:5.2f} km, {s['hours']:4.2f} vs {c['hours']:4.2f} h, "
            f"{s['samples']} samples, wheel crossings {s['crossings']} vs {c['crossings']}"
        )
    return "\n".join(lines)


if __name__ == "__main__":
    print(report(run()))

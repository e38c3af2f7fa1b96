"""The order of sampled lanes (issue 13): FastestOrder (Held-Karp up to 12 visits, else
OR-tools' routing with a bounded local search) against the greedy nearest-first order, and
OR-tools given 200 more solutions of guided local search, on the repository's fields and the
50 ha U-field with a 40 m hole (sampling mode, a 20 m grid: every 4th 1 m lane on the fields,
every 20th on the U-field). Estimated mission time and path, and the order's own time
(median of 3 in-process runs)."""

from __future__ import annotations

import statistics
import time
from typing import Any

from bench.planning import CROP, fields
from bench.sampling import REPO
from planner import FastestOrder, GreedyOrder, Order, Route, Task, plan_mission, read_field
from protocol.plan import CropSpec, SamplingSpec

STRATEGIES: dict[str, Order] = {
    "greedy": GreedyOrder(),
    "fastest": FastestOrder(),
    "fastest+GLS200": FastestOrder(improve=200),
}


def _cases() -> list[tuple[str, Any, CropSpec, SamplingSpec]]:
    out = []
    for name, path, kw in REPO:
        crop = CropSpec(row_spacing=0.5, sowing_direction_deg=30.0)
        out.append((name, read_field(path, **kw), crop, SamplingSpec(spacing_m=20.0)))
    u = fields()["50 ha U + hole"]
    out.append(("50 ha U + hole", u, CROP, SamplingSpec(spacing_m=20.0, across_m=20.0)))
    return out


def run() -> dict[str, Any]:
    out: dict[str, Any] = {}
    for name, fld, crop, spec in _cases():
        row: dict[str, Any] = {}
        for label, order in STRATEGIES.items():
            spent: list[float] = []
            visits: list[int] = []

            def timed(
                task: Task,
                order: Order = order,
                spent: list[float] = spent,
                visits: list[int] = visits,
            ) -> Route:
                t0 = time.perf_counter()
                route = order(task)
                spent.append(time.perf_counter() - t0)
                visits.append(len(route.visits))
                return route

            plan = None
            for _ in range(3):
                plan = plan_mission(fld, crop, sampling=spec, order=timed)
            assert plan is not None
            st = plan.mission.stats
            row[label] = {
                "hours": st.estimated_time_s / 3600,
                "km": st.path_length_m / 1e3,
                "order_s": statistics.median(spent),
                "visits": visits[-1],
                "crossings": st.wheel_crossings_in_crop,
            }
        out[name] = row
    return out


def report(res: dict[str, Any]) -> str:
    lines = ["ordering the sampled lanes: estimated hours, path km, the order's time"]
    for name, row in res.items():
        g = row["greedy"]
        parts = []
        for label, r in row.items():
            gain = 100 * (1 - r["hours"] / g["hours"])
            parts.append(
                f"{label} {r['hours']:.3f} h ({gain:+.1f} %), {r['km']:.2f} km, "
                f"{1000 * r['order_s']:.0f} ms"
            )
        lines.append(f"  {name:16s} {row['fastest']['visits']:3d} lanes: " + "; ".join(parts))
    return "\n".join(lines)


if __name__ == "__main__":
    print(report(run()))

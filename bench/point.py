"""Point stabilisation: from rest to 15 m away, 8 directions and headings, 5 deg slope, static
friction, realistic sensors. Goal: final error <= 2 cm and <= 0.5 deg within 120 s."""

from __future__ import annotations

import math
import statistics
from typing import Any

import numpy as np

from bench.cases import point
from vehicle_agent.sim.simulator import run_scenario


def run() -> dict[str, Any]:
    rows: list[dict[str, Any]] = []
    for k in range(8):
        sc, (tx, ty, th) = point(k)
        res = run_scenario(sc)
        tel = res.telemetry
        e = np.hypot(tel[:, 1] - tx, tel[:, 2] - ty)
        eh = np.degrees(np.abs(np.remainder(tel[:, 3] - th + math.pi, 2 * math.pi) - math.pi))
        inside = (e <= 0.02) & (eh <= 0.5)
        bad = np.nonzero(~inside)[0]
        settled = None if not inside[-1] else float(tel[bad[-1] + 1, 0]) if bad.size else 0.0
        rows.append(
            {"final_cm": float(e[-1] * 100), "final_deg": float(eh[-1]), "settled_s": settled}
        )
    return {
        "cases": rows,
        "final_cm_median": statistics.median(r["final_cm"] for r in rows),
        "final_cm_max": max(r["final_cm"] for r in rows),
        "final_deg_max": max(r["final_deg"] for r in rows),
        "all_within_goal_by_120s": all(r["settled_s"] is not None for r in rows),
    }


def report(res: dict[str, Any]) -> str:
    lines = [
        "point, 15 m, 5 deg slope, static friction, realistic sensors"
        " (goal <= 2 cm, <= 0.5 deg by 120 s)"
    ]
    for k, r in enumerate(res["cases"]):
        s = "never" if r["settled_s"] is None else f"{r['settled_s']:.1f} s"
        lines.append(
            f"  case {k}: final {r['final_cm']:.2f} cm {r['final_deg']:.3f} deg;"
            f" inside the goal from {s}"
        )
    lines.append(
        f"  final error median {res['final_cm_median']:.2f} cm,"
        f" worst {res['final_cm_max']:.2f} cm, "
        f"{res['final_deg_max']:.3f} deg; all within goal: {res['all_within_goal_by_120s']}"
    )
    return "\n".join(lines)


if __name__ == "__main__":
    print(report(run()))

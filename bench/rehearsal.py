"""Mission rehearsal (issue 17): how fast, and how honest against the whole chain.

- Speed: wall time and simulated vehicle-steps per second, workers 1 and 2, for the 10 ha
  rectangle's sampling mission (bench.sampling's, about 6 km; goal <= 10 s) and the 50 ha
  U-field's coverage mission (bench.planning's, about 480 km and 130 h; goal <= 2 min). The
  U-field's mission is rehearsed over its first legs worth `U_PREFIX_S` of planned driving and
  its whole wall time extrapolated from the steps per second measured (said so in the report).
- Honesty: on two small fields, the rehearsal against `agbot field-sim` (base, Zenoh, agent)
  on the same plan and the planner's own estimate: duration, lane error RMS, samples reached.
  Goals: duration within 3 %, lane RMS within 20 %.

`--quick`: one tiny field against field-sim and a minute of the 10 ha mission (the fast
test runs it; its figures say only that the bench works).
"""

from __future__ import annotations

import argparse
import math
import tempfile
import time
from pathlib import Path
from typing import Any

from agbot.field_sim import run_field_sim
from bench.planning import CROP, fields
from bench.sampling import GRID, rectangle
from planner import Plan, local_polygon, plan_mission
from protocol.mission import Mission
from protocol.plan import CropSpec, PlanOptions, SamplingSpec
from vehicle_agent.sim.rehearsal import RehearsalConfig, rehearse

SPACING = 0.5
U_PREFIX_S = 3600.0  # planned driving of the U-field's mission rehearsed here
QUICK_PREFIX_S = 60.0


def _prefix(mission: Mission, seconds: float) -> Mission:
    """The mission's first legs worth about `seconds` of the planner's driving time."""
    from vehicle_agent.sim.rehearsal import planned_times

    acc, n = 0.0, 0
    for t in planned_times(mission):
        acc += t
        n += 1
        if acc >= seconds:
            break
    return mission.model_copy(update={"legs": mission.legs[:n]})


def _speed(name: str, mission: Mission, spacing: float, whole_s: float) -> dict[str, Any]:
    """Rehearse `mission` on 1 and 2 workers; `whole_s`: the whole mission's planned time,
    when `mission` is a prefix of it (the wall time is extrapolated to it)."""
    out: dict[str, Any] = {"mission": name, "legs": len(mission.legs)}
    planned = mission.stats.estimated_time_s if whole_s <= 0 else whole_s
    for workers in (1, 2):
        r = rehearse(mission, RehearsalConfig(row_spacing=spacing), workers=workers)
        s = r.summary()
        share = r.duration_s / max(planned, 1e-9)  # of the whole mission's planned time
        out[f"workers_{workers}"] = {
            "simulated_s": s["duration_s"],
            "wall_s": s["wall_s"],
            "steps": s["vehicle_steps"],
            "steps_per_s": s["vehicle_steps_per_s"],
            "cpu_s": s["cpu_s"],
            "steps_per_cpu_s": s["vehicle_steps_per_cpu_s"],
            "whole_wall_s": round(s["wall_s"] / share, 1) if whole_s > 0 else s["wall_s"],
            # on an idle machine: the CPU time shared by the workers
            "whole_idle_s": round(s["cpu_s"] / workers / share, 1),
            "legs_failed": len(s["legs_failed"]),
        }
    out["prefix"] = whole_s > 0
    out["km"] = round(mission.stats.path_length_m / 1000.0, 2)  # the whole mission's
    return out


def _small_plans(*, quick: bool) -> dict[str, Plan]:
    crop = CropSpec(row_spacing=SPACING, sowing_direction_deg=0.0, headland_m=4.0)
    if quick:
        return {
            "27 x 28 m": plan_mission(
                local_polygon([(0, 0), (27, 0), (27, 28), (0, 28)]),
                crop,
                sampling=SamplingSpec(spacing_m=10.0, every_lanes=8),
            )
        }
    return {
        "41 x 33 m": plan_mission(
            local_polygon([(0, 0), (41, 0), (41, 33), (0, 33)]),
            crop,
            sampling=SamplingSpec(spacing_m=10.0, every_lanes=5),
        ),
        "60 x 50 m L": plan_mission(
            local_polygon([(0, 0), (60, 0), (60, 25), (30, 25), (30, 50), (0, 50)]),
            crop,
            sampling=SamplingSpec(spacing_m=10.0, every_lanes=4),
        ),
    }


def _honesty(name: str, plan: Plan) -> dict[str, Any]:
    r = rehearse(plan.mission, RehearsalConfig(row_spacing=SPACING)).summary()
    with tempfile.TemporaryDirectory() as tmp:
        fs = run_field_sim(plan, Path(tmp), row_spacing=SPACING, report=lambda m: None)
    return {
        "field": name,
        "legs": len(plan.mission.legs),
        "planner_s": round(plan.mission.stats.estimated_time_s, 1),
        "rehearsal_s": r["duration_s"],
        "field_sim_s": fs.simulated_s,
        "rehearsal_lane_rms_m": r["lane_error_rms_m"],
        "field_sim_lane_rms_m": round(fs.wheel_lane_offset_m.rms, 5),
        "rehearsal_samples": r["samples_reached"],
        "field_sim_samples": fs.photos_stored,
        "samples": r["samples_total"],
        "rehearsal_wall_s": r["wall_s"],
        "field_sim_wall_s": fs.wall_s,
    }


def run(*, quick: bool = False) -> dict[str, Any]:
    rect = plan_mission(rectangle(), CropSpec(row_spacing=0.5, sowing_direction_deg=0.0,
                        headland_m=6.0), sampling=GRID).mission  # fmt: skip
    speed = []
    if quick:
        prefix = _prefix(rect, QUICK_PREFIX_S)
        speed.append(_speed("10 ha sampling (prefix)", prefix, 0.5, rect.stats.estimated_time_s))
    else:
        speed.append(_speed("10 ha sampling", rect, 0.5, 0.0))
        u = plan_mission(
            fields()["50 ha U + hole"], CROP, sampling=GRID, options=PlanOptions(mode="coverage")
        ).mission
        speed.append(
            _speed(
                "50 ha U coverage (prefix)",
                _prefix(u, U_PREFIX_S),
                CROP.row_spacing,
                u.stats.estimated_time_s,
            )
        )
    plans = _small_plans(quick=quick)
    honesty = [_honesty(name, plan) for name, plan in plans.items()]
    return {"speed": speed, "honesty": honesty, "quick": quick}


def _pct(a: float, b: float) -> str:
    return f"{100.0 * (a / b - 1.0):+.1f} %" if b else "n/a"


def report(r: dict[str, Any]) -> str:
    lines = ["mission rehearsal" + (" (--quick)" if r["quick"] else "") + ":"]
    for s in r["speed"]:
        goal = "<= 10 s" if s["mission"].startswith("10 ha") else "<= 120 s"
        lines.append(f"  {s['mission']}: {s['legs']} legs, {s['km']} km planned")
        for w in (1, 2):
            f = s[f"workers_{w}"]
            whole = (
                f"; the whole mission extrapolated: {f['whole_wall_s']:.0f} s (goal {goal})"
                if s["prefix"]
                else f" (goal {goal})"
            )
            lines.append(
                f"    workers {w}: {f['simulated_s']:.0f} s simulated in {f['wall_s']:.1f} s wall,"
                f" {f['steps']} steps = {f['steps_per_s']} steps/s{whole};"
                f" legs failed {f['legs_failed']}"
            )
            lines.append(
                f"      CPU {f['cpu_s']:.1f} s = {f['steps_per_cpu_s']} steps per CPU second;"
                f" on an idle machine the whole mission would take about {f['whole_idle_s']:.0f} s"
            )
        w1, w2 = s["workers_1"]["wall_s"], s["workers_2"]["wall_s"]
        lines.append(f"    2 workers / 1 worker wall: {w2 / w1:.2f}")
    for h in r["honesty"]:
        lines.append(
            f"  {h['field']} ({h['legs']} legs): duration rehearsal {h['rehearsal_s']:.0f} s,"
            f" field-sim {h['field_sim_s']:.0f} s ({_pct(h['rehearsal_s'], h['field_sim_s'])},"
            f" goal within 3 %), planner {h['planner_s']:.0f} s"
            f" ({_pct(h['planner_s'], h['field_sim_s'])} of field-sim)"
        )
        lr, lf = h["rehearsal_lane_rms_m"], h["field_sim_lane_rms_m"]
        lane = (
            f"{lr * 100:.2f} cm vs {lf * 100:.2f} cm ({_pct(lr, lf)}, goal within 20 %)"
            if lr is not None and math.isfinite(lf)
            else "n/a"
        )
        lines.append(
            f"    lane error RMS {lane}; samples reached {h['rehearsal_samples']}"
            f" vs {h['field_sim_samples']} of {h['samples']}; wall {h['rehearsal_wall_s']:.1f} s"
            f" vs {h['field_sim_wall_s']:.1f} s"
        )
    return "\n".join(lines)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0] if __doc__ else None)
    ap.add_argument("--quick", action="store_true", help="small fields and a mission prefix")
    args = ap.parse_args()
    t0 = time.perf_counter()
    print(report(run(quick=args.quick)))
    print(f"  ({time.perf_counter() - t0:.0f} s)")


if __name__ == "__main__":
    main()

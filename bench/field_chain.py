"""The whole chain on a 1 ha field (issue 4): planner, base bridge, a real Zenoh router on
loopback and the simulated agent, against the same mission driven on the simulator alone
(no link), side by side. Goal: >= 50 simulated seconds per wall second over Zenoh."""

from __future__ import annotations

import tempfile
import time
from pathlib import Path
from typing import Any

from agbot.field_sim import run_field_sim
from planner.field import local_polygon
from planner.mission import plan_mission
from protocol.plan import CropSpec, SamplingSpec
from protocol.vehicle import VehicleParams
from vehicle_agent.platforms.sim import SimPlatform, world_for
from vehicle_agent.sim.harness import start_pose

SPACING = 0.5


def _plan() -> Any:
    return plan_mission(
        local_polygon([(0, 0), (100, 0), (100, 100), (0, 100)]),  # 1 ha
        CropSpec(row_spacing=SPACING, sowing_direction_deg=0.0, headland_m=4.0),
        sampling=SamplingSpec(spacing_m=20.0, every_lanes=4),
    )


def _direct(plan: Any) -> tuple[float, float]:
    """Simulated and wall seconds of the mission on the simulator alone, photos included."""
    legs = plan.mission.legs
    p = SimPlatform(
        legs[0],
        start=start_pose(plan),
        world=world_for(legs, row_spacing=SPACING, track=VehicleParams().track),
    )
    t0 = time.perf_counter()
    for leg in legs:
        if p.drive_leg(leg, budget_s=600.0) is None:
            raise RuntimeError(f"leg {leg.seq} not completed")
        for _ in leg.actions:
            p.photograph()
    return p.time, time.perf_counter() - t0


def run() -> dict[str, Any]:
    plan = _plan()
    sim_s, direct_wall = _direct(plan)
    with tempfile.TemporaryDirectory() as tmp:
        s = run_field_sim(plan, Path(tmp), row_spacing=SPACING, report=lambda m: None)
    return {
        "legs": len(plan.mission.legs),
        "samples": s.samples_planned,
        "completed": s.completed and s.record_equals_plan,
        "photos_stored": s.photos_stored,
        "simulated_s": s.simulated_s,
        "chain_wall_s": s.wall_s,
        "chain_sim_s_per_wall_s": s.simulated_s_per_wall_s,
        "direct_sim_s": round(sim_s, 2),
        "direct_wall_s": round(direct_wall, 2),
        "direct_sim_s_per_wall_s": round(sim_s / direct_wall, 1),
        "wheel_lane_offset_m": s.wheel_lane_offset_m.as_dict(),
        "implementation": s.implementation,
    }


def report(r: dict[str, Any]) -> str:
    lo = r["wheel_lane_offset_m"]
    return "\n".join(
        [
            f"whole chain, 1 ha, {r['legs']} legs, {r['samples']} samples ({r['implementation']}):",
            f"  over Zenoh: {r['simulated_s']:.0f} s simulated in {r['chain_wall_s']:.1f} s wall"
            f" = {r['chain_sim_s_per_wall_s']}x (goal >= 50x); completed and equal to the plan:"
            f" {r['completed']}; photos {r['photos_stored']}/{r['samples']}",
            f"  simulator alone: {r['direct_sim_s']:.0f} s in {r['direct_wall_s']:.1f} s"
            f" = {r['direct_sim_s_per_wall_s']}x; the link costs"
            f" {r['chain_wall_s'] / r['direct_wall_s']:.2f}x the wall time",
            f"  wheel lane offset on lanes: RMS {lo['rms'] * 100:.2f} cm,"
            f" p95 {lo['p95'] * 100:.2f} cm, max {lo['max'] * 100:.2f} cm",
        ]
    )


if __name__ == "__main__":
    print(report(run()))

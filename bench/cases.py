"""The benchmark cases of the core issue: realistic sensors and static friction on."""

from __future__ import annotations

import math
from typing import Any

from vehicle_agent.sim.scenario import Scenario

SEEDS = (1, 2, 3, 4, 5)
DRAG_N = 235.0  # the thesis's 40 kg anchor: 40 kg x 9.81 x 0.6
DRAG_START_S = 35.0


def line(seed: int, **leg: Any) -> Scenario:
    """A 100 m row at 1 m/s, started 0.3 m off it; the anchor drops at 35 s."""
    return Scenario.model_validate(
        {
            "duration_s": 60,
            "sensors": "realistic",
            "static_friction": True,
            "seed": seed,
            "start": {"x": 0.0, "y": -0.3, "theta": 0.05},
            "disturbances": {"drag_n": DRAG_N, "drag_start_s": DRAG_START_S},
            "legs": [
                {"type": "line", "origin": {"x": 0, "y": 0}, "heading": 0.0, "length": 100, **leg}
            ],
        }
    )


def circle(seed: int, **leg: Any) -> Scenario:
    """A 5 m circle at 1 m/s, started on it."""
    return Scenario.model_validate(
        {
            "duration_s": 60,
            "sensors": "realistic",
            "static_friction": True,
            "seed": seed,
            "start": {"x": 5.0, "y": 0.0, "theta": -math.pi / 2},
            "legs": [
                {
                    "type": "arc",
                    "center": {"x": 0, "y": 0},
                    "radius": 5,
                    "clockwise": True,
                    "sweep": 6 * math.pi,
                    "form": "heading",
                    "start_angle": 0.0,
                    **leg,
                }
            ],
        }
    )


def point(k: int) -> tuple[Scenario, tuple[float, float, float]]:
    """From rest to a target 15 m away in direction k*45 deg + 0.3 with heading (1.7 k mod 2pi)
    - pi, on a 5 deg slope falling to the north-west."""
    ang = k * math.pi / 4 + 0.3
    hd = ((k * 1.7) % (2 * math.pi)) - math.pi
    target = (15 * math.cos(ang), 15 * math.sin(ang), hd)
    sc = Scenario.model_validate(
        {
            "duration_s": 120,
            "sensors": "realistic",
            "static_friction": True,
            "seed": k,
            "disturbances": {"slope_deg": 5, "downhill_heading": 3 * math.pi / 4},
            "legs": [{"type": "point", "target": {"x": target[0], "y": target[1], "theta": hd}}],
        }
    )
    return sc, target

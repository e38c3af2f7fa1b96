"""The project's tuned leg defaults (docs/model.md "Where this project adds to the printed
thesis", docs/controller.md).

Shared by the planner's missions and the simulator's scenarios so both drive the same way.
"""

from __future__ import annotations

from typing import Any

POINT_POTENTIAL: dict[str, Any] = {"kp": (1600.0, 1600.0, 1600.0), "max_pull": 1000.0}
POINT_CONTROLLER: dict[str, Any] = {
    "kd": 12.0, "ki": 0.1, "integral_p1_bound": 1.0,
    "feasible_steering": True, "aligned_propulsion": True,
}  # fmt: skip
POINT_TOLERANCE: dict[str, float] = {"position": 0.005, "heading": 0.003, "speed": 0.02}

LINE_POTENTIAL: dict[str, Any] = {"kc": 1280.0, "lateral_pull_max": 1600.0}
ARC_POTENTIAL: dict[str, Any] = {
    "curvature_feedforward": True, "lateral_pull_max": 1600.0, "heading_pull_max": 800.0,
}  # fmt: skip
# arcs: 4x the thesis's Kc, made safe far from the path by lateral_pull_max
ARC_KC = {"heading": 5120.0, "inter_row": 1280.0}
PATH_CONTROLLER: dict[str, Any] = {
    "kd": None, "v_ref": 1.0, "td": 0.05, "kd_min": 4.0, "friction_compensation": 0.9,
    "feasible_steering": True, "aligned_propulsion": True,
}  # fmt: skip
PATH_TOLERANCE: dict[str, float] = {"position": 0.1, "heading": 0.05, "speed": 0.02}

"""The live 3D view: what it draws from a mission and telemetry, its buttons, and its imports
(protocol and viser only, so the base station can show it too)."""

from __future__ import annotations

import ast
import math
import time
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest
import viser

from agbot.field_sim import free_port
from protocol.messages import Event, Mode, Telemetry
from protocol.vehicle import VehicleParams
from vehicle_agent.viz import LiveView, lane_error

from ..integration.conftest import small_plan

VIZ = Path(__file__).resolve().parents[2] / "vehicle_agent" / "viz"


def test_the_view_imports_only_protocol_and_viser() -> None:
    allowed = {"protocol", "viser", "numpy", "vehicle_agent.viz", "__future__"}
    for path in VIZ.glob("*.py"):
        for node in ast.walk(ast.parse(path.read_text())):
            names = []
            if isinstance(node, ast.Import):
                names = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom) and node.module:
                names = [node.module]
            for n in names:
                top = n.split(".")[0]
                ours = top in ("protocol", "planner", "vehicle_agent", "server", "agbot")
                if ours or top in ("viser", "numpy"):
                    assert any(n == a or n.startswith(a + ".") for a in allowed), (path, n)


def _tel(t: float, x: float, y: float, seq: int, mode: Mode = "running") -> Telemetry:
    return Telemetry(
        t=t, mission_id="m", seq=seq, mode=mode, x=x, y=y, theta=0.3, speed=1.0,
        beta=(0.1, 0.1, -0.1, -0.1), phidot=(4.3,) * 4, torque=(1.0,) * 4, kd=20.0, p_i=0.0,
        gps_ok=True, position_sigma=0.01, grad=(-30.0, 5.0, 0.0),
    )  # fmt: skip


@pytest.fixture
def server() -> Iterator[viser.ViserServer]:
    s = viser.ViserServer(port=free_port(), verbose=False)
    yield s
    s.stop()


def test_the_view_follows_telemetry_and_colours_photographed_samples(
    server: viser.ViserServer,
) -> None:
    plan = small_plan(12)
    m = plan.mission
    commands: list[str] = []
    speeds: list[float] = []
    view = LiveView(
        server,
        m,
        wheel_positions=[w.position for w in VehicleParams().wheels],
        row_spacing=0.5,
        on_command=commands.append,
        on_speed=speeds.append,
    )
    try:
        sample = next(w for w in m.waypoints if w.kind == "sample")
        view.feed(_tel(1.0, 3.0, 4.0, sample.seq))
        view.feed(Event(t=2.0, kind="photo", detail=f"{sample.id} 1234 bytes", seq=sample.seq))
        deadline = time.time() + 3
        while view.field.states[sample.id] != "photographed" and time.time() < deadline:
            time.sleep(0.02)
        assert view.field.states[sample.id] == "photographed"
        body = view.vehicle.body
        assert np.allclose(body.position[:2], (3.0, 4.0))
        # wheels turned to their steering angles (yaw = theta + beta)
        w1 = view.vehicle.wheels[0]
        assert 2 * math.atan2(w1.wxyz[3], w1.wxyz[0]) == pytest.approx(0.4, abs=1e-6)
        assert view.controls is not None and set(view.controls.buttons) == {
            "pause", "resume", "abort", "emergency_stop", "clear_emergency_stop",
        }  # fmt: skip
        assert [r[0] for r in view.plots.rows] == [1.0]  # the plots got the telemetry
        assert view.vehicle.arrow.points.shape == (1, 2, 3)  # the gradient drawn
    finally:
        view.close()


def test_lane_error_is_the_offset_from_the_lane_line() -> None:
    m = small_plan(12).mission
    leg = next(leg for leg in m.legs if leg.kind == "lane")
    p = leg.potential
    h = p.heading  # type: ignore[union-attr]
    o = p.origin  # type: ignore[union-attr]
    x, y = (
        o.x + 2.0 * math.cos(h) - 0.03 * math.sin(h),
        o.y + 2.0 * math.sin(h) + 0.03 * math.cos(h),
    )
    assert lane_error(m, _tel(0.0, x, y, leg.seq)) == pytest.approx(0.03, abs=1e-9)

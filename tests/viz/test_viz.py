"""The live 3D view: what it draws from a mission and telemetry, its buttons, and its imports
(protocol and viser only, so the base station can show it too)."""

from __future__ import annotations

import ast
import math
import time
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
import pytest
import viser

from protocol.messages import Event, Mode, Telemetry, Teleop
from protocol.vehicle import VehicleParams
from tests.helpers.missions import small_plan
from vehicle_agent.sim.harness import free_port
from viz import LiveView, lane_error

if TYPE_CHECKING:
    from playwright.sync_api import Browser

VIZ = Path(__file__).resolve().parents[2] / "viz"


def test_the_view_imports_only_protocol_and_viser() -> None:
    allowed = {"protocol", "viser", "numpy", "viz", "__future__"}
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
        # room above each chart for its top tick's label and a curve at its top
        for chart in (view.plots.speed, view.plots.lane, view.plots.kd):
            assert chart.padding is not None and chart.padding[0] >= 10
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


def _until(cond: Callable[[], bool], timeout: float = 60.0) -> bool:
    deadline = time.time() + timeout
    while not cond() and time.time() < deadline:
        time.sleep(0.02)
    return cond()


def test_the_joystick_drives_only_in_manual_mode_and_while_a_browser_is_connected(
    server: viser.ViserServer, browser: Browser
) -> None:
    """In a real browser: the Manual mode button asks for manual mode; the joystick's state
    goes out once the vehicle says it is in manual mode; closing the tab stops it (the
    vehicle's dead man's switch then stops the vehicle)."""
    m = small_plan(12).mission
    commands: list[str] = []
    sent: list[Teleop] = []
    view = LiveView(
        server,
        m,
        wheel_positions=[w.position for w in VehicleParams().wheels],
        on_command=commands.append,
        on_speed=lambda v: None,
        on_teleop=sent.append,
        teleop_hz=20.0,
    )
    page = browser.new_page()
    # viser's client is a large bundle drawing WebGL in software: on a loaded machine its first
    # frames take tens of seconds, and the behaviour, not the speed, is what is under test
    page.set_default_timeout(120_000)
    try:
        page.goto(f"http://localhost:{server.get_port()}")
        assert _until(lambda: len(server.get_clients()) == 1)
        page.get_by_text("Manual driving").click()
        page.get_by_role("button", name="Manual mode").click()
        assert _until(lambda: commands == ["manual"])
        time.sleep(0.3)
        assert sent == []  # the vehicle has not said it is in manual mode
        view.feed(_tel(1.0, 0.0, 0.0, 0, mode="manual"))
        joy = view.joystick
        assert joy is not None
        joy.speed.value = 0.5  # type: ignore[misc]  # viser's setter, unseen by mypy
        joy.curvature.value = -0.2  # type: ignore[misc]
        assert _until(lambda: bool(sent) and sent[-1].speed == 0.5)
        assert sent[-1].curvature == -0.2 and sent[-1].crab == 0.0
        page.get_by_role("button", name="Zero speed").click()
        assert _until(lambda: sent[-1].speed == 0.0)
        page.get_by_role("button", name="Back to the mission").click()
        assert _until(lambda: commands == ["manual", "auto"])
        page.close()
        assert _until(lambda: not server.get_clients())
        n = len(sent)
        time.sleep(0.3)
        assert len(sent) == n  # no browser, no joystick
    finally:
        if not page.is_closed():
            page.close()
        view.close()

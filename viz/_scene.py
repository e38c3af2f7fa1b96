"""The live 3D view of a vehicle on its field, in viser.

Imports only `protocol` and viser (and numpy), so the agent (`agbot agent --viz`) and the base
station can both show it from the same messages: a `Mission` for the field and the plan, and
`Telemetry` for the vehicle. Geometry goes in batched primitives (one line-segment set for all
crop rows, one point cloud for all samples), so a field of thousands of rows stays smooth.
"""

from __future__ import annotations

import math
import threading
import time
from collections import deque
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Literal

import numpy as np
import viser
from numpy.typing import NDArray
from viser import uplot

from protocol.messages import (
    MANUAL_CURVATURE_MAX,
    MANUAL_SPEED_MAX,
    CommandName,
    Telemetry,
    Teleop,
)
from protocol.mission import Mission
from protocol.potentials import ArcPotential, LinePotential, PointPotential, Potential

SampleState = Literal["pending", "current", "photographed"]
_SAMPLE_COLOURS: dict[SampleState, tuple[int, int, int]] = {
    "pending": (230, 230, 230),
    "current": (255, 170, 0),
    "photographed": (40, 160, 60),
}
PLOT_PADDING = (14, 24, 0, 0)  # a live chart's padding (top, right, bottom, left) [px]
_KIND_COLOURS = {"lane": (60, 110, 220), "turn": (150, 90, 200), "transition": (120, 120, 120)}


def _leg_polyline(pot: Potential, *, step: float = 0.5) -> NDArray[np.float64]:
    """Points (n, 2) along a leg's path; an arc without a resolved start is drawn from 0."""
    if isinstance(pot, LinePotential):
        h = pot.heading
        o = np.array([pot.origin.x, pot.origin.y])
        return np.stack([o, o + pot.length * np.array([math.cos(h), math.sin(h)])])
    if isinstance(pot, ArcPotential):
        a0 = pot.start_angle or 0.0
        n = max(2, int(pot.radius * pot.sweep / step) + 1)
        a = a0 + pot.direction * np.linspace(0.0, pot.sweep, n)
        return np.stack(
            [pot.center.x + pot.radius * np.cos(a), pot.center.y + pot.radius * np.sin(a)], 1
        )
    if isinstance(pot, PointPotential):
        return np.array([[pot.target.x, pot.target.y]])
    return np.zeros((0, 2))


def _segments(polylines: Sequence[NDArray[np.float64]], z: float) -> NDArray[np.float32]:
    """Line segments (m, 2, 3) of polylines (each (n, 2)) at height z."""
    segs = [np.stack([p[:-1], p[1:]], axis=1) for p in polylines if len(p) >= 2]
    if not segs:
        return np.zeros((0, 2, 3), dtype=np.float32)
    s = np.concatenate(segs)
    return np.concatenate([s, np.full((*s.shape[:2], 1), z)], axis=2).astype(np.float32)


def _yaw(theta: float) -> tuple[float, float, float, float]:
    return (math.cos(theta / 2), 0.0, 0.0, math.sin(theta / 2))


@dataclass
class MissionHandle:
    """The field and plan drawn for a mission; sample points can change state."""

    scene: viser.SceneApi
    mission: Mission
    samples: viser.PointCloudHandle | None
    sample_ids: list[str]
    states: dict[str, SampleState] = field(default_factory=dict)

    def set_sample(self, sample_id: str, state: SampleState) -> None:
        """Colour one sample point: pending (grey), current (orange), photographed (green)."""
        if sample_id not in self.states or self.states[sample_id] == state:
            return
        self.states[sample_id] = state
        if self.samples is not None:
            cols = np.array([_SAMPLE_COLOURS[self.states[s]] for s in self.sample_ids], np.uint8)
            self.samples.colors = cols


@dataclass
class VehicleHandle:
    """The vehicle's body, its four wheels at their steering angles, its trail and the
    potential's gradient at it. `update` throttles to `max_hz` of wall time."""

    scene: viser.SceneApi
    body: viser.BoxHandle
    wheels: list[viser.BoxHandle]
    wheel_xy: list[tuple[float, float]]  # body frame
    trail: viser.LineSegmentsHandle
    arrow: viser.LineSegmentsHandle
    max_hz: float = 20.0
    trail_points: deque[tuple[float, float]] = field(default_factory=lambda: deque(maxlen=4000))
    _last: float = 0.0

    def update(self, tel: Telemetry, *, gradient: tuple[float, float] | None = None) -> bool:
        """Move to the telemetry's pose; False when throttled."""
        self.trail_points.append((tel.x, tel.y))
        now = time.monotonic()
        if now - self._last < 1.0 / self.max_hz:
            return False
        self._last = now
        c, s = math.cos(tel.theta), math.sin(tel.theta)
        self.body.position = (tel.x, tel.y, 0.45)
        self.body.wxyz = _yaw(tel.theta)
        for (bx, by), w, beta in zip(self.wheel_xy, self.wheels, tel.beta, strict=True):
            w.position = (tel.x + c * bx - s * by, tel.y + s * bx + c * by, 0.23)
            w.wxyz = _yaw(tel.theta + beta)
        pts = np.array(self.trail_points, dtype=np.float64)
        if len(pts) >= 2:
            self.trail.points = _segments([pts[:: max(1, len(pts) // 1500)]], 0.02)
        if gradient is not None:
            g = np.array(gradient, dtype=float)
            n = float(np.hypot(*g))
            tip = np.array([tel.x, tel.y]) - (g / n if n > 0 else g)  # downhill: where it is pulled
            self.arrow.points = _segments([np.array([[tel.x, tel.y], tip])], 1.0)
        return True


@dataclass
class PlotsHandle:
    """Live plots over the last `window_s`: speed and its reference, lane error, k_d, the
    integral state."""

    speed: viser.GuiUplotHandle
    lane: viser.GuiUplotHandle
    kd: viser.GuiUplotHandle
    window_s: float = 60.0
    rows: deque[tuple[float, float, float, float, float, float]] = field(
        default_factory=lambda: deque(maxlen=3000)
    )
    _last: float = 0.0

    def add(self, tel: Telemetry, *, v_ref: float, lane_error: float) -> None:
        self.rows.append((tel.t, tel.speed, v_ref, lane_error, tel.kd, tel.p_i))
        now = time.monotonic()
        if now - self._last < 0.2:
            return
        self._last = now
        a = np.array([r for r in self.rows if r[0] >= tel.t - self.window_s])
        self.speed.data = (a[:, 0], a[:, 1], a[:, 2])
        self.lane.data = (a[:, 0], a[:, 3] * 100.0)
        self.kd.data = (a[:, 0], a[:, 4], a[:, 5])


@dataclass
class ControlsHandle:
    """Pause, resume, abort and emergency-stop buttons and the speed reference."""

    buttons: dict[CommandName, viser.GuiButtonHandle]
    speed: viser.GuiSliderHandle[float]
    status: viser.GuiMarkdownHandle


class JoystickHandle:
    """Manual mode's panel: the mode buttons and the joystick's three sliders."""

    buttons: dict[CommandName, viser.GuiButtonHandle]
    speed: viser.GuiSliderHandle[float]
    crab_deg: viser.GuiSliderHandle[float]
    curvature: viser.GuiSliderHandle[float]
    stop: viser.GuiButtonHandle

    def __init__(
        self,
        buttons: dict[CommandName, viser.GuiButtonHandle],
        speed: viser.GuiSliderHandle[float],
        crab_deg: viser.GuiSliderHandle[float],
        curvature: viser.GuiSliderHandle[float],
        stop: viser.GuiButtonHandle,
    ) -> None:
        self.buttons = buttons
        self.speed, self.crab_deg, self.curvature, self.stop = speed, crab_deg, curvature, stop

    def teleop(self, t: float) -> Teleop:
        """The joystick's state now."""
        return Teleop(
            t=t,
            speed=float(self.speed.value),
            crab=math.radians(float(self.crab_deg.value)),
            curvature=float(self.curvature.value),
        )


class FieldView:
    """One vehicle's live view on a viser server."""

    def __init__(self, server: viser.ViserServer) -> None:
        self.server = server
        self._lock = threading.Lock()

    def add_mission(
        self, mission: Mission, *, row_spacing: float | None = None, rows_straddled: int = 2
    ) -> MissionHandle:
        """Field boundary, crop rows (every `row_spacing` along the lanes, `rows_straddled`
        between the wheels), the planned path coloured by leg kind, and the sample points."""
        sc = self.server.scene
        sc.set_up_direction("+z")
        if mission.geofence is not None:
            ring = np.array([*mission.geofence.boundary, mission.geofence.boundary[0]], float)
            lo, hi = ring.min(axis=0), ring.max(axis=0)
            c, size = (lo + hi) / 2, float(max(hi - lo))
            cam = self.server.initial_camera
            cam.look_at = (float(c[0]), float(c[1]), 0.0)
            cam.position = (float(c[0]), float(c[1] - 0.9 * size), 0.8 * size)
            cam.up = (0.0, 0.0, 1.0)
            sc.add_line_segments(
                "/field/boundary", _segments([ring], 0.0), (20, 20, 20), thickness=0.08
            )
        by_kind: dict[str, list[NDArray[np.float64]]] = {}
        rows: list[NDArray[np.float64]] = []
        for leg in mission.legs:
            line = _leg_polyline(leg.potential)
            by_kind.setdefault(leg.kind, []).append(line)
            if row_spacing and leg.kind == "lane" and isinstance(leg.potential, LinePotential):
                h = leg.potential.heading
                nrm = np.array([-math.sin(h), math.cos(h)])
                for k in range(rows_straddled):
                    off = (k - (rows_straddled - 1) / 2) * row_spacing
                    rows.append(line + off * nrm)
        if rows:
            sc.add_line_segments(
                "/field/rows", _segments(rows, 0.01), (60, 150, 50), thickness=0.03
            )
        for kind, lines in by_kind.items():
            sc.add_line_segments(
                f"/plan/{kind}", _segments(lines, 0.03), _KIND_COLOURS.get(kind, (0, 0, 0)),
                thickness=0.04,
            )  # fmt: skip
        samples = [w for w in mission.waypoints if w.kind == "sample"]
        handle = None
        if samples:
            pts = np.array([(w.x, w.y, 0.05) for w in samples], np.float32)
            cols = np.array([_SAMPLE_COLOURS["pending"]] * len(samples), np.uint8)
            handle = sc.add_point_cloud(
                "/plan/samples", pts, cols, point_size=0.4, point_shape="circle"
            )
        return MissionHandle(
            sc,
            mission,
            handle,
            [w.id for w in samples],
            {w.id: "pending" for w in samples},
        )

    def add_vehicle(
        self,
        *,
        wheel_positions: Sequence[tuple[float, float]],
        body: tuple[float, float, float] = (1.3, 0.7, 0.5),
        wheel: tuple[float, float, float] = (0.46, 0.15, 0.46),
    ) -> VehicleHandle:
        """The body (dimensions [m]) and four wheels at `wheel_positions` (4, 2) in the body
        frame [m]."""
        sc = self.server.scene
        b = sc.add_box("/vehicle/body", color=(230, 120, 30), dimensions=body, opacity=0.8)
        wheels = [
            sc.add_box(f"/vehicle/wheel{i + 1}", color=(30, 30, 30), dimensions=wheel)
            for i in range(4)
        ]
        empty = np.zeros((1, 2, 3), np.float32)
        trail = sc.add_line_segments("/vehicle/trail", empty, (30, 110, 230), thickness=0.05)
        arrow = sc.add_line_segments("/vehicle/gradient", empty, (220, 30, 30), thickness=0.06)
        return VehicleHandle(sc, b, wheels, [tuple(p) for p in wheel_positions], trail, arrow)  # type: ignore[misc]

    def add_plots(self, *, window_s: float = 60.0) -> PlotsHandle:
        g = self.server.gui
        x_not_time = {"x": uplot.Scale(time=False)}  # simulated seconds, not dates

        def plot(title: str, *lines: tuple[str, str]) -> viser.GuiUplotHandle:
            series = (
                uplot.Series(label="t [s]"),
                *tuple(uplot.Series(label=label, stroke=colour) for label, colour in lines),
            )
            zeros = tuple(np.zeros(1) for _ in series)
            # viser's default top padding is 0: the top tick's label and a curve at the
            # range's top were cut off (a wider aspect keeps the panel as tall as before)
            return g.add_uplot(
                zeros, series, title=title, aspect=2.4, scales=x_not_time, padding=PLOT_PADDING
            )

        with g.add_folder("Live"):
            speed = plot("speed [m/s]", ("speed", "blue"), ("v_ref", "gray"))
            lane = plot("lane error [cm]", ("lane error", "red"))
            kd = plot("k_d and the integral state", ("k_d", "green"), ("integral", "purple"))
        return PlotsHandle(speed, lane, kd, window_s)

    def add_controls(
        self,
        *,
        on_command: Callable[[CommandName], None],
        on_speed: Callable[[float], None],
        speed: float = 1.0,
    ) -> ControlsHandle:
        """Buttons that call `on_command(name)`, a speed-reference slider calling
        `on_speed(v)`, and a status line."""
        g = self.server.gui
        buttons: dict[CommandName, viser.GuiButtonHandle] = {}
        with g.add_folder("Operator"):
            status = g.add_markdown("**mode:** idle")
            for name, label, colour in (
                ("pause", "Pause", "yellow"),
                ("resume", "Resume", "green"),
                ("abort", "Abort", "orange"),
                ("emergency_stop", "EMERGENCY STOP", "red"),
                ("clear_emergency_stop", "Clear e-stop", "gray"),
            ):
                btn = g.add_button(label, color=colour)  # type: ignore[arg-type]

                def click(_: object, name: CommandName = name) -> None:  # type: ignore[assignment]
                    on_command(name)

                btn.on_click(click)
                buttons[name] = btn  # type: ignore[index]
            slider = g.add_slider("speed reference [m/s]", 0.2, 2.0, 0.1, speed)

            @slider.on_update
            def _(_: object) -> None:
                on_speed(float(slider.value))

        return ControlsHandle(buttons, slider, status)

    def add_joystick(self, *, on_command: Callable[[CommandName], None]) -> JoystickHandle:
        """Manual mode (the thesis's joystick): buttons into and out of it calling
        `on_command("manual" | "auto")`, and sliders for the speed [m/s], the crab angle [deg]
        and the curvature [1/m]; Zero speed puts the speed back to zero."""
        g = self.server.gui
        with g.add_folder("Manual driving", expand_by_default=False):
            into = g.add_button("Manual mode", color="violet")
            back = g.add_button("Back to the mission", color="gray")
            speed = g.add_slider("speed [m/s]", -MANUAL_SPEED_MAX, MANUAL_SPEED_MAX, 0.05, 0.0)
            crab = g.add_slider("crab [deg]", -90.0, 90.0, 1.0, 0.0)
            curv = g.add_slider(
                "curvature [1/m]", -MANUAL_CURVATURE_MAX, MANUAL_CURVATURE_MAX, 0.02, 0.0
            )
            stop = g.add_button("Zero speed", color="red")

        @into.on_click
        def _(_: object) -> None:
            speed.value = 0.0  # type: ignore[misc]  # viser's setter, unseen by mypy
            on_command("manual")

        @back.on_click
        def _(_: object) -> None:
            on_command("auto")

        @stop.on_click
        def _(_: object) -> None:
            speed.value = 0.0  # type: ignore[misc]  # viser's setter, unseen by mypy

        return JoystickHandle({"manual": into, "auto": back}, speed, crab, curv, stop)


def lane_error(mission: Mission, tel: Telemetry) -> float:
    """The vehicle centre's signed offset from its lane leg's line [m] (0 off the lanes)."""
    if tel.seq is None or not 0 <= tel.seq < len(mission.legs):
        return 0.0
    pot = mission.legs[tel.seq].potential
    if not isinstance(pot, LinePotential):
        return 0.0
    h = pot.heading
    return -math.sin(h) * (tel.x - pot.origin.x) + math.cos(h) * (tel.y - pot.origin.y)

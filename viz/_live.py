"""A vehicle's whole live view from protocol messages: the mission once, then telemetry and
events as they come (from the agent in-process, or from the base's bridge).

`feed` only queues a message: a thread of the view's own draws, so a control loop that feeds
it never waits on the scene."""

from __future__ import annotations

import threading
import time
from collections import deque
from collections.abc import Callable, Sequence

import viser

from protocol.messages import CommandName, Event, Telemetry, Teleop
from protocol.mission import Mission
from viz._scene import FieldView, lane_error


class LiveView:
    def __init__(
        self,
        server: viser.ViserServer,
        mission: Mission,
        *,
        wheel_positions: Sequence[tuple[float, float]],
        row_spacing: float | None = None,
        on_command: Callable[[CommandName], None] | None = None,
        on_speed: Callable[[float], None] | None = None,
        on_teleop: Callable[[Teleop], None] | None = None,
        teleop_hz: float = 10.0,
    ) -> None:
        """`wheel_positions` (4, 2): the wheels in the body frame [m]. With `on_command` and
        `on_speed` the GUI gets the operator's buttons and the speed slider; with `on_teleop`
        as well, the manual-driving panel, whose joystick state goes to `on_teleop` at
        `teleop_hz` while the vehicle is in manual mode and a browser is connected (the
        vehicle stops when it stops coming: a closed tab is a released dead man's switch)."""
        self.mission = mission
        view = FieldView(server)
        self.field = view.add_mission(mission, row_spacing=row_spacing)
        self.vehicle = view.add_vehicle(wheel_positions=wheel_positions)
        self.plots = view.add_plots()
        self.controls = None
        self.v_ref_override: float | None = None
        if on_command is not None:

            def speed(v: float) -> None:
                self.v_ref_override = v
                if on_speed is not None:
                    on_speed(v)

            self.controls = view.add_controls(on_command=on_command, on_speed=speed)
        self.joystick = None
        if on_command is not None and on_teleop is not None:
            self.joystick = view.add_joystick(on_command=on_command)
            self._on_teleop = on_teleop
            self._teleop_s = 1.0 / teleop_hz
        self._samples_of = {w.seq: w.id for w in mission.waypoints if w.kind == "sample"}
        self._mode = ""  # the vehicle's mode, from its telemetry
        self._shown = ""
        self._queue: deque[Telemetry | Event] = deque(maxlen=20_000)
        self._wake = threading.Event()
        self._stop = threading.Event()
        self._server = server
        self._thread = threading.Thread(target=self._run, name="live-view", daemon=True)
        self._thread.start()
        self._joy_thread: threading.Thread | None = None
        if self.joystick is not None:
            self._joy_thread = threading.Thread(target=self._send_joystick, daemon=True)
            self._joy_thread.start()

    def feed(self, msg: Telemetry | Event) -> None:
        """Queue a message for the view (cheap: safe to call from the control loop)."""
        self._queue.append(msg)
        self._wake.set()

    def close(self) -> None:
        self._stop.set()
        self._wake.set()
        self._thread.join(5.0)
        if self._joy_thread is not None:
            self._joy_thread.join(5.0)

    def _send_joystick(self) -> None:
        joy = self.joystick
        assert joy is not None
        while not self._stop.wait(self._teleop_s):
            # the vehicle's own word on its mode: a refused "manual" sends nothing
            if self._mode == "manual" and self._server.get_clients():
                self._on_teleop(joy.teleop(time.time()))

    def _run(self) -> None:
        while not self._stop.is_set():
            self._wake.wait(0.5)
            self._wake.clear()
            while self._queue:
                msg = self._queue.popleft()
                if isinstance(msg, Telemetry):
                    self.telemetry(msg)
                else:
                    self.event(msg)

    def telemetry(self, tel: Telemetry) -> None:
        v_ref = 0.0
        if tel.seq is not None and 0 <= tel.seq < len(self.mission.legs):
            v_ref = self.mission.legs[tel.seq].controller.v_ref or 0.0
            if self.v_ref_override is not None and v_ref:
                v_ref = self.v_ref_override
            sid = self._samples_of.get(tel.seq)
            if sid is not None and self.field.states.get(sid) == "pending":
                self.field.set_sample(sid, "current")
        grad = (tel.grad[0], tel.grad[1]) if tel.grad is not None else None
        self.vehicle.update(tel, gradient=grad)
        self.plots.add(tel, v_ref=v_ref, lane_error=lane_error(self.mission, tel))
        self._mode = tel.mode
        if self.controls is not None and tel.mode != self._shown:
            self._shown = tel.mode
            reasons = "; ".join(tel.errors)
            self.controls.status.content = f"**mode:** {tel.mode}" + (
                f"  \n{reasons}" if reasons else ""
            )

    def event(self, ev: Event) -> None:
        if ev.kind == "photo":
            self.field.set_sample(ev.detail.split(" ", 1)[0], "photographed")

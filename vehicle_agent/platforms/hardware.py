"""The real vehicle: four wheel controllers on a CAN bus (python-can) and GPS and compass as
NMEA on a serial line, driven by the same autopilot as the simulator.

Each control tick: take every feedback frame that has arrived (steering encoders and wheel
tachometers, the ground-speed radar) and every NMEA sentence (RTK fix, course and speed,
heading, rate of turn, pitch and roll),
update the estimator, run the autopilot, and send each wheel its steering reference and
propulsion voltage (`can_frames`). A GPS fix goes to the estimator with the time it was
valid, from the receiver's own UTC stamp (`gps_time`: the PPS edge where there is one, else
the system clock's filtered offset), so its latency is compensated. Until every wheel has
reported once, the wheels are sent
disabled commands. A wheel whose feedback stops for `feedback_timeout_s` is a fault: the
platform stops (propulsion off) until every wheel reports again. The silence counts only
while the loop listened: after a gap of the loop's own (a busy computer) the wheels get the
timeout afresh. The sample camera is a
`vehicle_agent.platforms.camera.Camera` (an HTTP snapshot or a capture command); with none
configured `photograph` raises.
"""

from __future__ import annotations

import logging
import math
import time
from collections.abc import Callable
from typing import Any

import can

from protocol.geometry import Pose2D
from protocol.mission import MissionLeg
from protocol.vehicle import VehicleParams
from transport import Callbacks, Handle
from vehicle_agent import accel
from vehicle_agent.control.autopilot import Autopilot, Halt
from vehicle_agent.control.legs import LegFeed, drive_leg
from vehicle_agent.control.manual import ManualInput
from vehicle_agent.estimation.choose import make_estimator
from vehicle_agent.estimation.readings import GpsFix, Readings
from vehicle_agent.platforms import can_frames as cf
from vehicle_agent.platforms.base import Photo, PlatformTelemetry
from vehicle_agent.platforms.camera import Camera, CameraError
from vehicle_agent.platforms.gps_time import PpsSource, ReceiverClock, ShiftedPps
from vehicle_agent.platforms.nmea import RTK_QUALITIES, NmeaReader

log = logging.getLogger(__name__)


class CanPlatform:
    lockstep = False  # the plant runs on the wall clock: a late tick is late for the vehicle

    def __init__(
        self,
        first: MissionLeg,
        *,
        bus: can.BusABC,
        nmea: NmeaReader,
        start: Pose2D,
        params: VehicleParams | None = None,
        hz: float = 50.0,
        clock: Callable[[], float] = time.monotonic,
        feedback_timeout_s: float = 0.2,
        camera: Camera | None = None,
        pps: PpsSource | None = None,
        utc_now: Callable[[], float] | None = time.time,
    ) -> None:
        """`start`: the initial estimate (GPS and compass correct it as they come);
        `camera`: the sample camera; `pps`: the GPS receiver's pulse per second, if wired
        (its edges on `clock`);
        `utc_now`: the vehicle's UTC clock (None: not to be trusted; without a PPS either,
        fixes are stamped on arrival)."""
        self.params = params = params or VehicleParams()
        self.bus = bus
        self.nmea = nmea
        self.clock = clock
        self._t0 = clock()
        self.dt = 1.0 / hz
        self.autopilot = Autopilot(
            [drive_leg(first)],
            params,
            accel.load("pbc"),
            dt=self.dt,
            align_steering_rad=0.05,
        )
        self.legs = LegFeed(self.autopilot, first.seq, lambda: self.time)
        self.estimator = make_estimator("ekf", params, x=start.x, y=start.y, theta=start.theta)
        self.est = self.estimator.update(
            Readings(0.0, None, False, None, None, (0.0,) * 4, (0.0,) * 4, None, None)
        )
        self.feedback: list[cf.WheelFeedback | None] = [None] * 4
        self._fb_t = [-math.inf] * 4
        self._prev_tick_t = -math.inf
        self._listening_since = -math.inf  # since the loop's last gap of its own
        self.feedback_timeout_s = feedback_timeout_s
        self.faults: list[str] = []
        self.rejected_frames = 0
        self._radar: float | None = None  # a new, valid radar reading this tick
        self._counter = 0
        self._camera = camera
        self._ticked = Callbacks[[float]]()
        self._grad: tuple[float, float, float] | None = None
        self.gps_clock = ReceiverClock(
            clock=lambda: self.time,
            utc_now=utc_now,
            pps=ShiftedPps(pps, self._t0) if pps is not None else None,
        )

    # --- the loop's side -------------------------------------------------------------------------

    @property
    def time(self) -> float:
        return self.clock() - self._t0

    @property
    def speed(self) -> float:
        return float(self.est.speed)

    def tick(self) -> None:
        t = self.time
        if t - self._prev_tick_t > self.feedback_timeout_s:
            self._listening_since = t
        self._prev_tick_t = t
        self.gps_clock.sample()
        self._read_bus(t)
        taken = self.nmea.poll(t)
        ready = all(f is not None for f in self.feedback)
        heard = [max(f, self._listening_since) for f in self._fb_t]
        stale = [i + 1 for i in range(4) if ready and t - heard[i] > self.feedback_timeout_s]
        if stale and not self.faults:
            self.faults.append(f"no feedback from wheel(s) {stale}")
            log.error("wheel controller feedback lost: %s", stale)
        elif self.faults and all(t - f <= self.feedback_timeout_s for f in self._fb_t):
            # only frames heard clear it (a gap of the loop's own excuses, never vouches)
            self.faults.clear()
            log.warning("wheel controller feedback back from every wheel")
        if ready:
            readings = self._readings(t, taken)
            self.est = self.estimator.update(readings)
        if ready and not self.est.calibrating:
            cmd = self.autopilot.control(t, self.est, self.est.beta, self.est.pair)
            self._grad = cmd.grad
            off = self.autopilot.halt == "off" or bool(self.faults)
            volts = (0.0,) * 4 if off else cmd.volts
            self._send(cmd.beta_ref, volts, enable=not off)
        elif ready:  # the estimator's still phase: braked, the wheels held where they stand
            self._send(self.est.beta, (0.0,) * 4, enable=False)
        else:
            self._send((0.0,) * 4, (0.0,) * 4, enable=False)
        self._ticked(t)

    def on_tick(self, fn: Callable[[float], None]) -> Handle:
        """Call `fn` with the time [s] after every control tick."""
        return self._ticked.add(fn)

    def _read_bus(self, t: float) -> None:
        self._radar = None
        while True:
            msg = self.bus.recv(0.0)
            if msg is None:
                return
            if msg.arbitration_id == cf.RADAR_ID and not msg.is_extended_id:
                try:
                    radar = cf.decode_radar(msg.data)
                except ValueError as e:
                    self.rejected_frames += 1
                    log.warning("dropped a radar frame: %s", e)
                    continue
                self._radar = radar.speed if radar.valid else None
                continue
            i = msg.arbitration_id - cf.FB_BASE - 1
            if not 0 <= i < 4 or msg.is_extended_id:
                continue  # not ours (commands echo, other nodes)
            try:
                fb = cf.decode_feedback(msg.data)
                prev = self.feedback[i]
                # the encoder reads modulo 2 pi: the estimator needs the wheel's whole turns
                steer = cf.unwrap(fb.steer, prev.steer if prev is not None else None)
                self.feedback[i] = fb._replace(steer=steer)
                self._fb_t[i] = t
            except ValueError as e:
                self.rejected_frames += 1
                log.warning("dropped a frame from wheel %d: %s", i + 1, e)

    def _readings(self, t: float, taken: list[str]) -> Readings:
        st = self.nmea.state
        fb = self.feedback
        rtk = st.quality in RTK_QUALITIES and st.fix_t is not None and t - st.fix_t < 1.0
        gps = None
        if "GGA" in taken and rtk and st.x is not None and st.y is not None:
            # valid at the receiver's time of the fix, not when it came (its latency)
            valid = t if st.fix_utc is None else self.gps_clock.fix_time(st.fix_utc, t)
            gps = GpsFix(valid, st.x, st.y, st.vx, st.vy)
        return Readings(
            t,
            gps,
            rtk,
            st.heading if "HDT" in taken else None,
            st.rot if "ROT" in taken else None,
            tuple(f.steer for f in fb if f is not None),  # type: ignore[arg-type]
            tuple(f.phidot for f in fb if f is not None),  # type: ignore[arg-type]
            self._radar,
            st.tilt if "HPR" in taken else None,
        )

    def _send(self, refs: tuple[float, ...], volts: tuple[float, ...], *, enable: bool) -> None:
        self._counter = (self._counter + 1) & 0xFF
        vmax = self.params.voltage_max
        for i in range(4):
            c = cf.WheelCommand(
                refs[i], 0.0, max(-vmax, min(vmax, volts[i])), enable, not enable, self._counter
            )
            self.bus.send(
                can.Message(
                    arbitration_id=cf.CMD_BASE + i + 1,
                    data=cf.encode_command(c),
                    is_extended_id=False,
                )
            )

    # --- legs, stops, telemetry ------------------------------------------------------------------

    def begin_leg(self, leg: MissionLeg) -> None:
        self.legs.begin(leg)

    def leg_end(self) -> float | None:
        return self.legs.end()

    def stop(self, how: Halt = "brake") -> None:
        self.autopilot.stop(how)
        if how == "off":
            self.bus.send(can.Message(arbitration_id=cf.ESTOP_ID, data=[1], is_extended_id=False))

    def release(self) -> None:
        if self.autopilot.halt == "off":
            self.bus.send(can.Message(arbitration_id=cf.ESTOP_ID, data=[0], is_extended_id=False))
        self.autopilot.release(self.time)

    def set_overrides(self, overrides: dict[str, Any]) -> None:
        self.autopilot.set_overrides(overrides)

    def manual(self, inp: ManualInput | None) -> None:
        self.autopilot.set_manual(inp, self.time)

    def pose(self) -> tuple[float, float, float]:
        return (self.est.x, self.est.y, self.est.theta)

    def render(self, pose: tuple[float, float, float], t: float) -> Photo:
        """Trigger the camera (from the mission thread: the loop goes on meanwhile)."""
        if self._camera is None:
            raise CameraError("no camera configured on this vehicle")
        x, y, theta = pose
        return Photo(image=self._camera.capture(), t=t, x=x, y=y, theta=theta)

    def telemetry(self) -> PlatformTelemetry:
        return PlatformTelemetry.of(self.est, self.autopilot.ctrl, (0.0,) * 4, self._grad)

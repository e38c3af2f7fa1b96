"""A fake vehicle for testing the hardware platform: four wheel controllers on a CAN bus and
a GPS receiver with a compass on an NMEA line, over the simulated plant.

It runs on its own thread with its own bus handle: python-can's `virtual` interface passes
frames between the handles of one process, `udp_multicast` between processes on one machine
(`agbot fake-vehicle` runs it so), `socketcan` (vcan0) too. Every `dt` it takes the newest
command of each wheel (`can_frames`), advances the plant with those voltages and steering
references (the steering motors as rate-limited position loops, as the simulator's), and
answers with each wheel's encoder and tachometer; the GPS (10 Hz, RTK quality, the
simulator's noise and latency), the compass and gyro (20 Hz) and the tilt sensor go out as
NMEA, the ground-speed radar (10 Hz) on the bus. The field may be sloped and the wheels may
slip, as in the simulator (`SensorSuite`). A wheel without a command for
`can_frames.WATCHDOG_S` unpowers its motor, as the real controllers do; an emergency-stop
frame unpowers all until released.
"""

from __future__ import annotations

import math
import threading
import time
from typing import Any

import can

from geo import Projector
from protocol.geometry import Pose2D
from protocol.vehicle import VehicleParams
from vehicle_agent import accel
from vehicle_agent.model.dynamics import slope_force
from vehicle_agent.model.kinematics import choose_pair
from vehicle_agent.platforms import can_frames as cf
from vehicle_agent.platforms.gps_time import DAY_S
from vehicle_agent.platforms.nmea import sentences
from vehicle_agent.sim.plant import Loads, PlantState, steering_path
from vehicle_agent.sim.sensors import SensorConfig, SensorSuite


class FakeVehicle:
    def __init__(
        self,
        bus: can.BusABC,
        nmea_out: Any,
        projector: Projector,
        *,
        start: Pose2D,
        params: VehicleParams | None = None,
        dt: float = 0.01,
        seed: int = 0,
        slope: tuple[float, float] = (0.0, 0.0),
        wheel_slip: list[tuple[float, float, float]] | None = None,
    ) -> None:
        """`nmea_out`: where the NMEA goes (a serial port, or pyserial's loop://). `slope`:
        (slope, downhill heading) [rad]; `wheel_slip`: [t0, t1, excess] windows [s]."""
        self.bus = bus
        self.nmea_out = nmea_out
        self.projector = projector
        self.params = params = params or VehicleParams()
        self.dt = dt
        plant_mod = accel.load("plant")
        self.plant = plant_mod.Plant(params, static_friction=True)
        self.state: PlantState = self.plant.settle(
            plant_mod.PlantState(x=start.x, y=start.y, theta=start.theta, beta=[0.0] * 4)
        )
        f = slope_force(slope[0], slope[1], params)
        self._loads = plant_mod.Loads(float(f[0]), float(f[1]), 0.0)
        self._masters = plant_mod.motor_masters
        self.sensors = SensorSuite(
            SensorConfig(profile="realistic", wheel_slip=wheel_slip or []),
            params,
            seed=seed,
            slope=slope,
        )
        self.commands: list[cf.WheelCommand | None] = [None] * 4
        self._cmd_t = [-math.inf] * 4
        self.estop = False
        self.t = 0.0
        self.frames_in = 0
        self.status = [0, 0, 0, 0]  # the status each controller last reported
        self._counter = 0
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="fake-wheels", daemon=True)
        self.lock = threading.Lock()

    def start(self) -> None:
        self._thread.start()

    def close(self) -> None:
        self._stop.set()
        self._thread.join(5.0)

    def pose(self) -> tuple[float, float, float]:
        with self.lock:
            s = self.state
            return (s.x, s.y, s.theta)

    def _run(self) -> None:
        t0 = time.perf_counter()
        k = 0
        while not self._stop.is_set():
            k += 1
            wait = t0 + k * self.dt - time.perf_counter()
            if wait > 0:
                time.sleep(wait)
            with self.lock:
                self.step()

    def step(self) -> None:
        """One period: commands in, plant advanced, feedback and NMEA out."""
        t = self.t
        while (msg := self.bus.recv(0.0)) is not None:
            self.frames_in += 1
            if msg.arbitration_id == cf.ESTOP_ID and len(msg.data) >= 1:
                self.estop = bool(msg.data[0])
                continue
            i = msg.arbitration_id - cf.CMD_BASE - 1
            if 0 <= i < 4:
                try:
                    self.commands[i] = cf.decode_command(msg.data)
                    self._cmd_t[i] = t
                except ValueError:
                    pass
        volts, refs = [0.0] * 4, list(self.state.beta)
        for i, c in enumerate(self.commands):
            if c is None:
                continue
            # the bus carries angles modulo 2 pi: the position loop takes the shorter way
            refs[i] = cf.unwrap(c.steer_ref, self.state.beta[i])
            fresh = t - self._cmd_t[i] <= cf.WATCHDOG_S
            if c.enable and fresh and not self.estop:
                volts[i] = c.volts
        s = self.state
        pair = choose_pair(s.beta, s.pair, self.params)
        if pair != s.pair:
            s = s.copy()
            s.pair = pair
        path = steering_path(
            self.plant, s, pair, (refs[pair[0]], refs[pair[1]]), self.dt, self._masters
        )
        loads: Loads = self._loads
        self.state = self.plant.advance(s, self.dt, volts, loads, path)
        self.t = t = t + self.dt
        r = self.sensors.sample(t, self.state)
        self._counter = (self._counter + 1) & 0xFF
        for i in range(4):
            status = cf.STATUS_ENABLED if volts[i] != 0.0 else 0
            if self.commands[i] is not None and t - self._cmd_t[i] > cf.WATCHDOG_S:
                status |= cf.STATUS_WATCHDOG
            self.status[i] = status
            fb = cf.WheelFeedback(r.beta[i], 0.0, r.phidot[i], status, self._counter)
            self.bus.send(
                can.Message(
                    arbitration_id=cf.FB_BASE + i + 1,
                    data=cf.encode_feedback(fb),
                    is_extended_id=False,
                )
            )
        if r.radar is not None:
            radar = cf.RadarReading(r.radar, True, self._counter)
            self.bus.send(
                can.Message(
                    arbitration_id=cf.RADAR_ID, data=cf.encode_radar(radar), is_extended_id=False
                )
            )
        text = ""
        if r.gps is not None:
            # stamped, as a receiver does, with the UTC time of the fix (its latency ago)
            utc = (time.time() - (t - r.gps.t_valid)) % DAY_S
            g = r.gps
            text += sentences(self.projector, x=g.x, y=g.y, vx=g.vx, vy=g.vy, utc=utc)
        if r.compass is not None or r.gyro is not None:
            text += sentences(self.projector, theta=r.compass, omega=r.gyro)
        if r.tilt is not None:
            text += sentences(self.projector, theta=self.state.theta, tilt=r.tilt)
        if text:
            self.nmea_out.write(text.encode("ascii"))

"""Closed-loop simulation: plant, sensors, estimator and the PBC under a zero-order hold.

Each control tick (default 50 Hz): sample the sensors, update the estimate, advance the leg
sequence, run the controller, then integrate the plant over the tick with the voltages held and
the steering motors tracking the command. Before t = 0 the vehicle stands still for the
estimator's still phase (`EkfConfig.calibration_s`: the sensors sampled at rest, the gyro's
bias calibrated), so a scenario's times are unchanged. Deterministic given the scenario's seed.
"""

from __future__ import annotations

import gc
import math
import time
from array import array
from dataclasses import dataclass, field
from types import ModuleType
from typing import Any, Literal

import numpy as np
from numpy.typing import NDArray

from protocol.vehicle import VehicleParams
from vehicle_agent import accel
from vehicle_agent.control.autopilot import Autopilot, ControllerFn, LegRecord
from vehicle_agent.control.legs import DriveLeg, final_leg_stops
from vehicle_agent.control.pbc import Command
from vehicle_agent.estimation.choose import Estimator, make_estimator
from vehicle_agent.estimation.rows import RowFollower, RowPattern
from vehicle_agent.estimation.simple import EstimatorConfig
from vehicle_agent.model.dynamics import slope_force
from vehicle_agent.model.energy import battery_power, wheel_speeds
from vehicle_agent.sim.camera import World
from vehicle_agent.sim.plant import (
    STATE_COLUMNS,
    Loads,
    Plant,
    PlantState,
)
from vehicle_agent.sim.row_camera import RowCamera
from vehicle_agent.sim.scenario import Scenario
from vehicle_agent.sim.sensor_config import SensorConfig
from vehicle_agent.sim.sensor_suite import Noise, SensorSuite

TELEMETRY_COLUMNS = (
    *STATE_COLUMNS, "kd", "p1", "p_i", "leg", "x_est", "y_est", "theta_est",
)  # fmt: skip
PATH_COLUMNS = TELEMETRY_COLUMNS[:5]  # t, x, y, theta, v: `Simulation(record="path")`'s
DIAGNOSTIC_COLUMNS = (
    "t",
    "V1",
    "V2",
    "V3",
    "V4",
    "tau1",
    "tau2",
    "tau3",
    "tau4",
    "beta_ref1",
    "beta_ref2",
    "beta_ref3",
    "beta_ref4",
    "gx",
    "gy",
    "gtheta",
    "p1_est",
    "speed_est",
)
Array = NDArray[np.float64]
# why `Simulation.drive` returned
ENDED, TIMED_OUT, STOOD = 0, 1, 2


@dataclass
class SimResult:
    """telemetry: (n, 17) in TELEMETRY_COLUMNS order; diagnostics: (n, 18)."""

    scenario: Scenario
    params: VehicleParams
    legs: list[DriveLeg]
    telemetry: Array
    diagnostics: Array
    leg_records: list[LegRecord]
    final_state: PlantState
    wall_s: float = 0.0
    controller_us: list[float] = field(default_factory=list)
    estimator_us: list[float] = field(default_factory=list)
    implementation: str = "python"  # "compiled" when the accelerated plant and PBC ran

    def column(self, name: str) -> Array:
        return self.telemetry[:, TELEMETRY_COLUMNS.index(name)]


class Simulation(Autopilot):
    """One closed-loop run of a scenario; `run()` steps it to its duration."""

    def __init__(
        self,
        scenario: Scenario,
        params: VehicleParams | None = None,
        *,
        controller: ControllerFn | None = None,
        accelerated: bool = True,
        stop_last: bool = True,
        # Any: compiled (vehicle_agent.accel), RowPattern is the compiled module's, and the
        # caller's the pure one's: its fields are read
        rows: tuple[World, RowPattern | Any] | None = None,
        row_camera_hz: float = 25.0,
        record: Literal["full", "path"] = "full",
    ) -> None:
        """`controller`: default the PBC. `accelerated`: use the compiled plant and PBC when
        they are built and fresh (`vehicle_agent.accel`); False forces pure Python.
        `stop_last`: the last leg stops at its end (False when legs are appended as they come,
        `append_leg`). `rows`: the world as sown and the rows as planned, for a crop-row camera
        (`row_camera_hz`, 1 mm and 0.1 degree noise with realistic sensors) whose measurement
        moves `follow_rows` legs onto the real rows (`vehicle_agent.estimation.rows`).
        `record`: "full" logs every tick's telemetry (`TELEMETRY_COLUMNS`) in `tel`,
        diagnostics and the estimator's time; "path" only the telemetry's first
        `PATH_COLUMNS` (what the rehearsal reduces a leg to: `path()`), `tel` and the
        diagnostics left empty (`cmd`: the last tick's command)."""
        self.scenario = scenario
        plant_mod = accel.load("plant", accelerated=accelerated)
        pbc: ModuleType = accel.load("pbc", accelerated=accelerated)
        suite: ModuleType = accel.load("sensor_suite", accelerated=accelerated)
        self.implementation = (
            "compiled" if accel.is_compiled(plant_mod) and accel.is_compiled(pbc) else "python"
        )
        params = params or VehicleParams()
        self._world: World | None = None
        follower: RowFollower | None = None
        if rows is not None:
            # the follower compiled with the rest when it is (each camera sample folds in)
            rows_mod = accel.load("rows", accelerated=accelerated)
            pat = rows[1]
            planned = rows_mod.RowPattern(pat.heading, pat.phase, pat.spacing)
            self._world, follower = rows[0], rows_mod.RowFollower(planned)
        super().__init__(
            final_leg_stops(list(scenario.legs)) if stop_last else list(scenario.legs),
            params,
            pbc,
            dt=1.0 / scenario.control_hz,
            controller=controller,
            align_steering_rad=scenario.align_steering_rad,
            align_timeout_s=scenario.align_timeout_s,
            rows=follower,
        )
        self.n = round(scenario.duration_s * scenario.control_hz) + 1
        dist = scenario.disturbances
        impl = plant_mod
        self.plant: Plant = impl.Plant(params, static_friction=scenario.static_friction)
        st = scenario.start
        self.state: PlantState = self.plant.settle(
            impl.PlantState(x=st.x, y=st.y, theta=st.theta, beta=[0.0] * 4)
        )
        sensors = scenario.sensors
        sens_cfg: SensorConfig = sensors.model_copy(
            update={
                "gps_outages": [*sensors.gps_outages, *dist.gps_outages],
                "wheel_slip": [*sensors.wheel_slip, *dist.wheel_slip],
            }
        )
        ekf_cfg = sens_cfg.ekf_config()
        # the still phase before t = 0 (its end left a few ticks to spare)
        pre = round(ekf_cfg.calibration_s * scenario.control_hz)
        pre = pre + 5 if pre > 0 else 0
        self.sensors: SensorSuite = suite.SensorSuite(
            sens_cfg,
            params,
            seed=scenario.seed,
            slope=(math.radians(dist.slope_deg), dist.downhill_heading),
            t0=-pre * self.dt,
        )
        self.estimator: Estimator = make_estimator(
            scenario.estimator,
            params,
            x=st.x,
            y=st.y,
            theta=st.theta,
            ekf=ekf_cfg,
            simple=EstimatorConfig.ideal() if sensors.ideal else EstimatorConfig(),
            accelerated=accelerated,
        )
        for k in range(-pre, 0):
            self.estimator.update(self.sensors.sample(k * self.dt, self.state))
        self.est_us: list[float] = []
        f = slope_force(math.radians(dist.slope_deg), dist.downhill_heading, params)
        self.loads: Loads = impl.Loads(float(f[0]), float(f[1]), 0.0)
        self.loads_dragged: Loads = impl.Loads(float(f[0]), float(f[1]), dist.drag_n)
        self._advance_held = impl.advance_held
        self._drag_from = dist.drag_start_s if dist.drag_n > 0.0 else math.inf
        self._substeps = scenario.plant_substeps
        self.tel: list[tuple[float, ...]] = []
        # the path record's PATH_COLUMNS, tick after tick, flat (a tuple a tick costs more to
        # build, and much more for numpy to read back, than its five floats appended)
        self._path: list[float] = []
        self.diag: list[tuple[float, ...]] = []
        self._full = record == "full"
        self.time_controller = self._full
        self.cmd: Command | None = None  # the last tick's
        self.speed = 0.0  # the true speed over the ground at the last tick's start [m/s]
        # drawn from the battery since t = 0, each tick's voltages at its starting wheel
        # speeds (the motor model's, `vehicle_agent.model.energy`) [J]
        self.energy_j = 0.0
        motor = params.propulsion_motor
        self._motor = (motor.k_t, motor.r_a, params.motor_controller_efficiency)
        self._hotel_w = params.hotel_power_w
        self._r_w = params.r_w
        row_every = max(1, round(scenario.control_hz / row_camera_hz))
        row_rng: Noise = suite.Noise(np.random.default_rng(scenario.seed + 0xC0FFEE))
        row_noise = (0.0, 0.0) if sensors.ideal else (1e-3, math.radians(0.1))
        self._row_camera: RowCamera | None = None
        if self._world is not None:
            cam = accel.load("row_camera", accelerated=accelerated)
            self._row_camera = cam.RowCamera(self._world, row_every, self.dt, row_rng, row_noise)

    def step(self, k: int) -> None:
        """Control tick k: sense, estimate, control (the autopilot), log, then integrate."""
        t = k * self.dt
        state = self.state
        readings = self.sensors.sample(t, state)
        full = self._full
        if full:
            c0 = time.perf_counter()
            est = self.estimator.update(readings)
            self.est_us.append((time.perf_counter() - c0) * 1e6)
        else:
            est = self.estimator.update(readings)
        camera = self._row_camera  # the crop-row camera's sample of the real rows, if due
        row = None if camera is None else camera.sample(k, state.x, state.y, state.theta)
        cmd = self.control(t, est, state.beta, state.pair, row)
        self.cmd = cmd
        kin = state.kin
        assert kin is not None
        ups_p = kin.upsilon * state.p1
        speed = abs(ups_p) * kin.sxy
        self.speed = speed
        k_t, r_a, eff = self._motor
        phidot = wheel_speeds(kin.x, kin.upsilon, state.p1, self._r_w)
        self.energy_j += battery_power(cmd.volts, phidot, k_t, r_a, eff, self._hotel_w) * self.dt
        if full:
            seq = self.seq
            ctrl = self.ctrl
            assert ctrl is not None
            self.tel.append(
                (
                    t,
                    state.x,
                    state.y,
                    state.theta,
                    speed,
                    ups_p * kin.sigma[2],
                    *state.beta,
                    ctrl.kd,
                    state.p1,
                    ctrl.p_i,
                    seq.index,
                    est.x,
                    est.y,
                    est.theta,
                )
            )
            self.diag.append((t, *cmd.volts, *cmd.tau, *cmd.beta_ref, *cmd.grad, cmd.p1, est.speed))
        else:
            path = self._path
            path.append(t)
            path.append(state.x)
            path.append(state.y)
            path.append(state.theta)
            path.append(speed)
        if k < self.n - 1:
            loads = self.loads_dragged if t >= self._drag_from else self.loads
            self.state = self._advance_held(
                self.plant,
                state,
                cmd.pair,
                cmd.pair_refs,
                cmd.volts,
                self.dt,
                loads,
                self._substeps,
            )

    def path(self) -> Array:
        """(n, 5): the ticks' `PATH_COLUMNS` logged since the last `clear_logs()`, in either
        record."""
        if self._full:
            return np.array(self.tel, dtype=np.float64).reshape(-1, len(TELEMETRY_COLUMNS))[
                :, : len(PATH_COLUMNS)
            ]
        # array("d") reads the floats in one C loop, numpy's own conversion of a list is slow
        return np.frombuffer(array("d", self._path), dtype=np.float64).reshape(
            -1, len(PATH_COLUMNS)
        )

    def clear_logs(self) -> None:
        """Forget the ticks logged so far (a rehearsal keeps one leg's at a time)."""
        self.tel.clear()
        self._path.clear()
        self.diag.clear()
        self.est_us.clear()
        self.ctrl_us.clear()

    def drive(self, k: int, budget_s: float, still_speed: float, still_s: float) -> tuple[int, int]:
        """Tick from control tick `k` while the current leg is unfinished, at most `budget_s`
        of simulated time, stopping early once the vehicle has stood (true speed below
        `still_speed`) for `still_s`. Returns the next tick and why it stopped: `ENDED`,
        `TIMED_OUT` or `STOOD` (the rehearsal's loop, compiled with the tick)."""
        dt = self.dt
        t0 = k * dt
        still_since = -1.0  # < 0: moving
        while self.records[-1].end_s is None:
            if k * dt - t0 >= budget_s:
                return k, TIMED_OUT
            if k >= self.n:
                raise RuntimeError("the simulation ran out of time")
            self.step(k)
            k += 1
            if self.speed < still_speed:
                if still_since < 0.0:
                    still_since = k * dt
                elif k * dt - still_since >= still_s:
                    return k, STOOD
            else:
                still_since = -1.0
        return k, ENDED

    def run(self) -> SimResult:
        # The loop allocates many small acyclic objects, which refcounting frees; the cyclic
        # collector only costs time here, so it is paused for the run.
        gc_was_enabled = gc.isenabled()
        gc.disable()
        wall0 = time.perf_counter()
        try:
            for k in range(self.n):
                self.step(k)
        finally:
            if gc_was_enabled:
                gc.enable()
        wall = time.perf_counter() - wall0
        return SimResult(
            self.scenario,
            self.params,
            self.legs,
            np.array(self.tel),
            np.array(self.diag),
            self.records,
            self.state,
            wall,
            self.ctrl_us,
            self.est_us,
            self.implementation,
        )


def run_scenario(
    scenario: Scenario,
    params: VehicleParams | None = None,
    *,
    controller: ControllerFn | None = None,
    accelerated: bool = True,
) -> SimResult:
    """Run `scenario` to its duration and return the logs."""
    return Simulation(scenario, params, controller=controller, accelerated=accelerated).run()

"""Closed-loop simulation: plant, sensors, estimator and the PBC under a zero-order hold.

Each control tick (default 50 Hz): sample the sensors, update the estimate, advance the leg
sequence, run the controller, then integrate the plant over the tick with the voltages held and
the steering motors tracking the command. Deterministic given the scenario's seed.
"""

from __future__ import annotations

import gc
import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from types import ModuleType
from typing import Literal

import numpy as np
from numpy.typing import NDArray

from planner.potentials import path_end, path_length, progress
from protocol.control import ControllerSettings
from protocol.geometry import wrap_angle
from protocol.potentials import ArcPotential, LinePotential, PointPotential, Potential
from protocol.vehicle import VehicleParams
from vehicle_agent import accel
from vehicle_agent.control.pbc import (
    Command,
    ControllerState,
    Measured,
)
from vehicle_agent.estimation.rows import RowFollower, RowPattern, shifted
from vehicle_agent.estimation.simple import Estimate, EstimatorConfig, SimpleEstimator
from vehicle_agent.model.dynamics import slope_force
from vehicle_agent.sim.camera import World
from vehicle_agent.sim.plant import (
    STATE_COLUMNS,
    Loads,
    MasterPath,
    Plant,
    PlantState,
    motor_masters,
)
from vehicle_agent.sim.scenario import Scenario, ScenarioLeg, final_leg_stops
from vehicle_agent.sim.sensors import SensorConfig, SensorSuite

TELEMETRY_COLUMNS = (
    *STATE_COLUMNS, "kd", "p1", "p_i", "leg", "x_est", "y_est", "theta_est",
)  # fmt: skip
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
_AT_REST_MPS = 0.1  # a leg begun slower than this may stop to steer first; faster, it drives on
# Controlled stop: V_i = -BRAKE_GAIN * phidot_i adds D1 * BRAKE_GAIN to the motors' own D2
# damping, about doubling it; with static friction 1 m/s comes to rest in well under a second.
BRAKE_GAIN = 0.3  # [V s / rad]
Halt = Literal["brake", "off"]
# (measured, potential, settings, state, params, dt) -> (command, next state), as `pbc_step`
ControllerFn = Callable[
    [Measured, Potential, ControllerSettings, ControllerState, VehicleParams, float],
    tuple[Command, ControllerState],
]


@dataclass
class LegRecord:
    index: int
    kind: str
    start_s: float
    end_s: float | None = None


@dataclass
class SimResult:
    """telemetry: (n, 17) in TELEMETRY_COLUMNS order; diagnostics: (n, 18)."""

    scenario: Scenario
    params: VehicleParams
    legs: list[ScenarioLeg]
    telemetry: Array
    diagnostics: Array
    leg_records: list[LegRecord]
    final_state: PlantState
    wall_s: float = 0.0
    controller_us: list[float] = field(default_factory=list)
    implementation: str = "python"  # "compiled" when the accelerated plant and PBC ran

    def column(self, name: str) -> Array:
        return self.telemetry[:, TELEMETRY_COLUMNS.index(name)]


def steering_path(
    plant: Plant,
    state: PlantState,
    pair: tuple[int, int],
    refs: tuple[float, float],
    dt: float,
    masters: Callable[..., MasterPath] = motor_masters,
) -> MasterPath:
    """The pair's motors tracking `refs`, slowed as a whole if a following wheel would have to
    turn faster than the steering rate limit."""
    p = plant.params
    b0 = (state.beta[pair[0]], state.beta[pair[1]])
    path = masters(b0, refs, p.steer_gain, p.steer_rate_max)
    limit = p.steer_rate_max * dt
    m1 = path(dt)
    if abs(m1[0] - b0[0]) + abs(m1[1] - b0[1]) < 0.05 * limit:
        return path  # the wheels barely move: the followers cannot outrun the limit
    end = list(state.beta)
    end[pair[0]], end[pair[1]] = m1
    end = plant.icr(end, pair, state.sigma)
    worst = max(abs(end[i] - state.beta[i]) for i in range(4) if i not in pair)
    if worst > limit * 1.001:
        return masters(b0, refs, p.steer_gain, p.steer_rate_max, time_scale=limit / worst)
    return path


class LegSequencer:
    """Which leg is active; resolves arcs that start where the vehicle is."""

    def __init__(self, legs: list[ScenarioLeg]) -> None:
        self.legs = legs
        self.index = 0
        self.potential: Potential = legs[0].potential
        self._fading = [leg.controller.model_copy(update={"v_ref": None}) for leg in legs]
        self._arc_travel = 0.0
        self._arc_prev: float | None = None
        self._can_fade = False
        self._stop_end: tuple[float, float, float] | None = None

    @property
    def leg(self) -> ScenarioLeg:
        return self.legs[self.index]

    def begin(self, est: Estimate) -> None:
        pot = self.leg.potential
        if isinstance(pot, ArcPotential) and pot.start_angle is None:
            pot = pot.model_copy(
                update={"start_angle": math.atan2(est.y - pot.center.y, est.x - pot.center.x)}
            )
        self.potential = pot
        self._arc_travel = 0.0
        self._arc_prev = None
        # resolved once per leg, not per tick
        stops = isinstance(pot, LinePotential | ArcPotential) and pot.stop_at_end
        self._stop_end = path_end(pot) if stops else None
        self._can_fade = (
            isinstance(pot, LinePotential | ArcPotential)
            and pot.stop_at_end
            and self.leg.controller.v_ref is not None
        )

    def reached(self, est: Estimate) -> bool:
        pot = self.potential
        if isinstance(pot, PointPotential):
            tol = self.leg.tolerance
            d = math.hypot(est.x - pot.target.x, est.y - pot.target.y)
            e = abs(wrap_angle(est.theta - pot.target.theta))
            return d <= tol.position and e <= tol.heading and est.speed <= tol.speed
        if isinstance(pot, ArcPotential):
            psi = math.atan2(est.y - pot.center.y, est.x - pot.center.x)
            if self._arc_prev is not None:
                self._arc_travel += pot.direction * wrap_angle(psi - self._arc_prev)
            self._arc_prev = psi
            return self._arc_travel >= pot.sweep or self._stopped_near_end(est)
        if isinstance(pot, LinePotential):
            return progress(pot, (est.x, est.y, est.theta)) >= path_length(
                pot
            ) or self._stopped_near_end(est)
        return False

    def _stopped_near_end(self, est: Estimate) -> bool:
        end = self._stop_end
        if end is None:
            return False
        tol = self.leg.tolerance
        return est.speed <= tol.speed and math.hypot(est.x - end[0], est.y - end[1]) <= tol.position

    def settings(self, est: Estimate) -> ControllerSettings:
        """The leg's controller settings; inside the fading pull of a leg that stops, the
        adaptive damping is frozen (holding v_ref there would fight the fade)."""
        pot = self.potential
        if self._can_fade and isinstance(pot, LinePotential | ArcPotential):
            remaining = path_length(pot) - (
                progress(pot, (est.x, est.y, est.theta))
                if isinstance(pot, LinePotential)
                else pot.radius * self._arc_travel
            )
            if remaining <= pot.fade_length:
                return self._fading[self.index]
        return self.leg.controller

    def outside_hold(self, est: Estimate) -> bool:
        """True once a holding vehicle is more than twice its tolerance away from the end."""
        pot = self.potential
        tol = self.leg.tolerance
        target: tuple[float, float, float] | None = None
        if isinstance(pot, PointPotential):
            target = (pot.target.x, pot.target.y, pot.target.theta)
        elif isinstance(pot, LinePotential | ArcPotential):
            target = path_end(pot)
        if target is None:
            return False
        d = math.hypot(est.x - target[0], est.y - target[1])
        e = abs(wrap_angle(est.theta - target[2])) if isinstance(pot, PointPotential) else 0.0
        return d > 2.0 * tol.position or e > 2.0 * tol.heading

    def append(self, leg: ScenarioLeg) -> None:
        self.legs.append(leg)
        self._fading.append(leg.controller.model_copy(update={"v_ref": None}))

    def advance(self) -> bool:
        if self.index + 1 >= len(self.legs):
            return False
        self.index += 1
        return True


class Simulation:
    """One closed-loop run of a scenario; `run()` steps it to its duration."""

    def __init__(
        self,
        scenario: Scenario,
        params: VehicleParams | None = None,
        *,
        controller: ControllerFn | None = None,
        accelerated: bool = True,
        stop_last: bool = True,
        rows: tuple[World, RowPattern] | None = None,
        row_camera_hz: float = 25.0,
    ) -> None:
        """`controller`: default the PBC. `accelerated`: use the compiled plant and PBC when
        they are built and fresh (`vehicle_agent.accel`); False forces pure Python.
        `stop_last`: the last leg stops at its end (False when legs are appended as they come,
        `append_leg`). `rows`: the world as sown and the rows as planned, for a crop-row camera
        (`row_camera_hz`, 1 mm and 0.1 degree noise with realistic sensors) whose measurement
        moves `follow_rows` legs onto the real rows (`vehicle_agent.estimation.rows`)."""
        self.scenario = scenario
        plant_mod = accel.load("plant", accelerated=accelerated)
        self._pbc: ModuleType = accel.load("pbc", accelerated=accelerated)
        self.controller: ControllerFn = controller or self._pbc.pbc_step
        self._measured = self._pbc.Measured
        self.implementation = (
            "compiled"
            if accel.is_compiled(plant_mod) and accel.is_compiled(self._pbc)
            else "python"
        )
        self.params = params = params or VehicleParams()
        self.dt = 1.0 / scenario.control_hz
        self.n = round(scenario.duration_s * scenario.control_hz) + 1
        dist = scenario.disturbances
        self.legs = final_leg_stops(list(scenario.legs)) if stop_last else list(scenario.legs)
        impl = plant_mod
        self.plant: Plant = impl.Plant(params, static_friction=scenario.static_friction)
        st = scenario.start
        self.state: PlantState = self.plant.settle(
            impl.PlantState(x=st.x, y=st.y, theta=st.theta, beta=[0.0] * 4)
        )
        sens_cfg = SensorConfig(mode=scenario.sensors, gps_outages=list(dist.gps_outages))
        self.sensors = SensorSuite(
            sens_cfg, params, seed=scenario.seed, tilt=(0.0, math.radians(dist.slope_deg))
        )
        est_cfg = EstimatorConfig.ideal() if scenario.sensors == "ideal" else EstimatorConfig()
        self.estimator = SimpleEstimator(
            params, est_cfg, x=st.x, y=st.y, theta=st.theta, accelerated=accelerated
        )
        f = slope_force(math.radians(dist.slope_deg), dist.downhill_heading, params)
        self.loads: Loads = impl.Loads(float(f[0]), float(f[1]), 0.0)
        self.loads_dragged: Loads = impl.Loads(float(f[0]), float(f[1]), dist.drag_n)
        self._masters = impl.motor_masters
        self._drag_from = dist.drag_start_s if dist.drag_n > 0.0 else math.inf
        self._substeps = scenario.plant_substeps
        self.seq = LegSequencer(self.legs)
        self.records = [LegRecord(0, self.legs[0].potential.type, 0.0)]
        self.ctrl: ControllerState | None = None
        self.finished = False
        self.holding = False
        self.tel: list[tuple[float, ...]] = []
        self.diag: list[tuple[float, ...]] = []
        self.ctrl_us: list[float] = []
        self.est: Estimate
        self.align_until: float | None = None  # aligning the steering until this time at most
        self.align_s = 0.0  # total time spent aligning
        # "brake": a controlled stop and hold; "off": propulsion unpowered (emergency stop)
        self.halt: Halt | None = None
        self._world: World | None = None
        self.rows: RowFollower | None = None
        if rows is not None:
            self._world, self.rows = rows[0], RowFollower(rows[1])
        self._row_every = max(1, round(scenario.control_hz / row_camera_hz))
        self._row_rng = np.random.default_rng(scenario.seed + 0xC0FFEE)
        self._row_noise = (0.0, 0.0) if scenario.sensors == "ideal" else (1e-3, math.radians(0.1))
        self._row_pot: tuple[Potential, float, Potential] | None = None

    def step(self, k: int) -> None:
        """Control tick k: sense, estimate, sequence legs, control, log, then integrate."""
        t = k * self.dt
        seq, params, state = self.seq, self.params, self.state
        est = self.estimator.update(self.sensors.sample(t, state))
        halted = self.halt is not None
        if self.ctrl is None:
            seq.begin(est)
            self.ctrl = self._pbc.initial_state(seq.leg.controller, seq.potential, params, est.beta)
            self._start_align(est, t)
        elif not self.finished and seq.reached(est):
            self.records[-1].end_s = t
            if not self._switch(est, t):
                self.finished = self.holding = True
        elif self.holding and seq.outside_hold(est):
            self.holding = False  # pushed away: the last leg's potential takes over again
        elif self.finished and not self.holding and seq.reached(est):
            self.holding = True
        self.est = est
        pot = seq.potential
        if self.rows is not None:
            pot = self._follow_rows(k, est, pot)
        m = self._measured(
            est.x, est.y, est.theta, est.speed, est.beta, est.phidot, est.kin, est.pair
        )
        c0 = time.perf_counter()
        cmd, ctrl_next = self.controller(m, pot, seq.settings(est), self.ctrl, params, self.dt)
        self.ctrl_us.append((time.perf_counter() - c0) * 1e6)
        if halted:
            # the controller's state is frozen; the steering holds where it is
            cmd = hold_command(cmd, state)
            if self.halt == "brake":
                v = params.voltage_max
                w1, w2, w3, w4 = (max(-v, min(v, -BRAKE_GAIN * w)) for w in est.phidot)
                volts = (w1, w2, w3, w4)
            else:
                volts = (0.0, 0.0, 0.0, 0.0)
            cmd = cmd._replace(volts=volts, tau=(0.0, 0.0, 0.0, 0.0))
        elif self.align_until is not None and self._aligning(cmd, est, t):
            # propulsion off and the controller's state (adaptive damping, integral) frozen
            # while the wheels turn to where the leg's potential points them
            cmd = cmd._replace(volts=(0.0, 0.0, 0.0, 0.0), tau=(0.0, 0.0, 0.0, 0.0))
            self.align_s += self.dt
        else:
            self.ctrl = ctrl_next
        if self.holding and not halted:
            cmd = hold_command(cmd, state)  # stopped at the end (thesis 8.1)
        kin = state.kin
        assert kin is not None
        ups_p = kin.upsilon * state.p1
        ctrl = self.ctrl
        self.tel.append(
            (
                t,
                state.x,
                state.y,
                state.theta,
                abs(ups_p) * kin.sxy,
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
        if k < self.n - 1:
            loads = self.loads_dragged if t >= self._drag_from else self.loads
            self.state = _apply(
                self.plant, state, cmd, self.dt, loads, self._substeps, self._masters
            )

    def _follow_rows(self, k: int, est: Estimate, pot: Potential) -> Potential:
        """The crop-row camera's tick, and the potential the controller should see."""
        rows, world = self.rows, self._world
        assert rows is not None and world is not None
        if k % self._row_every == 0:
            s = self.state
            meas = world.row_offset(s.x, s.y, s.theta)
            if meas is not None and self._row_noise[0] > 0.0:
                e = self._row_rng.normal(0.0, 1.0, 2)
                meas = (meas[0] + self._row_noise[0] * e[0], meas[1] + self._row_noise[1] * e[1])
            rows.update(meas, est.x, est.y, est.theta, self._row_every * self.dt)
        shift = rows.shift
        if not (self.seq.leg.follow_rows and isinstance(pot, LinePotential)) or shift is None:
            return pot
        cached = self._row_pot
        if cached is None or cached[0] is not pot or abs(cached[1] - shift) > 5e-4:
            sign = 1.0 if math.cos(pot.heading - rows.pattern.heading) >= 0.0 else -1.0
            self._row_pot = cached = (pot, shift, shifted(pot, sign * shift))
        return cached[2]

    def _switch(self, est: Estimate, t: float) -> bool:
        """Begin the next leg, if there is one."""
        seq = self.seq
        assert self.ctrl is not None
        prev = seq.leg.controller
        if not seq.advance():
            return False
        seq.begin(est)
        new = seq.leg.controller
        if new.kd is None and prev.v_ref is not None and new.v_ref is not None:
            # Speed-controlled legs in a row keep the adapted damping, rescaled to the
            # new speed (the steady state has kd proportional to 1 / v).
            kd = self.ctrl.kd * prev.v_ref / new.v_ref
        else:
            kd = self._pbc.starting_kd(new, seq.potential, self.params)
        self.ctrl = self.ctrl._replace(kd=kd, p_i=0.0, integral_on=False)
        self.records.append(LegRecord(seq.index, seq.leg.potential.type, t))
        self._start_align(est, t)
        if self.rows is not None and seq.leg.follow_rows:
            self.rows.reset()  # this lane's rows, not the last one's
        return True

    def _start_align(self, est: Estimate, t: float) -> None:
        tol = self.scenario.align_steering_rad
        if tol is not None and est.speed < _AT_REST_MPS:
            self.align_until = t + self.scenario.align_timeout_s

    def _aligning(self, cmd: Command, est: Estimate, t: float) -> bool:
        tol = self.scenario.align_steering_rad
        assert tol is not None and self.align_until is not None
        i, j = cmd.pair
        err = max(abs(cmd.pair_refs[0] - est.beta[i]), abs(cmd.pair_refs[1] - est.beta[j]))
        if err <= tol or t >= self.align_until:
            self.align_until = None
            return False
        return True

    def stop(self, how: Halt = "brake") -> None:
        """Override the controller from the next tick: "brake" comes to a controlled stop and
        holds (steering held, propulsion braking the wheels); "off" unpowers propulsion."""
        self.halt = how

    def release(self, t: float) -> None:
        """Hand back to the controller (time `t`, the next tick's): the active leg goes on
        from where the vehicle stands, its adaptive damping and integral started afresh."""
        if self.halt is None or self.ctrl is None:
            self.halt = None
            return
        self.halt = None
        pot, ctl = self.seq.potential, self.seq.leg.controller
        kd = self._pbc.starting_kd(ctl, pot, self.params)
        self.ctrl = self.ctrl._replace(kd=kd, p_i=0.0, integral_on=False)
        self._start_align(self.est, t)

    def append_leg(self, leg: ScenarioLeg, t: float) -> None:
        """Add a leg after the last; a vehicle holding at the end of the last one starts it
        at once (time `t`, the next tick's)."""
        self.seq.append(leg)
        if self.finished and self.ctrl is not None:
            self.finished = self.holding = False
            self._switch(self.est, t)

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


def hold_command(cmd: Command, state: PlantState) -> Command:
    """`cmd` with the steering held where it is: at the end the wheels stop re-steering, so
    the potential and the integral act along one fixed direction (the thesis's assumption
    for integral action, section 7.4) instead of hunting after every small error."""
    pair = state.pair
    return cmd._replace(
        pair=pair,
        pair_refs=(state.beta[pair[0]], state.beta[pair[1]]),
        beta_ref=(state.beta[0], state.beta[1], state.beta[2], state.beta[3]),
    )


def _apply(
    plant: Plant,
    state: PlantState,
    cmd: Command,
    dt: float,
    loads: Loads,
    substeps: int = 1,
    masters: Callable[..., MasterPath] = motor_masters,
) -> PlantState:
    if cmd.pair != state.pair:
        state = state.copy()
        state.pair = cmd.pair
    path = steering_path(plant, state, cmd.pair, cmd.pair_refs, dt, masters)
    if substeps == 1:
        return plant.advance(state, dt, cmd.volts, loads, path)
    h = dt / substeps
    for j in range(substeps):
        t0 = j * h

        def sub_path(t: float, t0: float = t0) -> tuple[float, float]:
            return path(t0 + t)

        state = plant.advance(state, h, cmd.volts, loads, sub_path)
    return state

"""Fixed-step integration of the reduced model (5.6) with motors, friction and steering.

One `advance` call moves the plant over one zero-order-hold interval: the four voltages and
the external forces are held, and the steering follows a given trajectory of the two wheels
that define the ICR (the others follow the ICR at every instant, the thesis's assumption for
wheels 3 and 4). The momentum and the pose are integrated with classical RK4, the steering
configuration being evaluated exactly at the RK4 stage times. Static friction and drag are
discontinuous at rest, so a step in which p1 reaches zero is split there, and a step that
starts at rest is split where the driving force first exceeds the breakaway force.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Final

from protocol.vehicle import VehicleParams
from vehicle_agent.model.dynamics import MotorConsts, drive_at_rest, motor_consts, plant_rates
from vehicle_agent.model.kinematics import (
    PAIR_12,
    Geometry,
    IcrConfig,
    Kin,
    Vec3,
    Vec4,
    as_vec4,
    config_of,
    geometry_of,
    icr_config,
    icr_steer,
)

MasterPath = Callable[[float], tuple[float, float]]
# The true state as logged by `agbot replay` and `agbot sim` (v: translational speed, omega:
# yaw rate); each appends its own columns.
STATE_COLUMNS = (
    "t", "x", "y", "theta", "v", "omega", "beta1", "beta2", "beta3", "beta4",
)  # fmt: skip
_MAX_EVENTS: Final = 6
_SMALL_STEER: Final = 2e-3  # [rad] of master-wheel motion in one step


# init=False: the dataclass's generated __init__ is interpreted Python, a keyword call when
# compiled; this one is native (the plant builds a state a tick)
@dataclass(init=False)
class PlantState:
    """True state of the simulated vehicle.

    beta: the four steering angles (always ICR-consistent); pair: the two wheels whose angles
    define the ICR; sigma: the unit twist direction, the sign reference that keeps p1
    continuous (once settled, kin's); phi: integrated wheel angles (for tachometer/encoder
    simulation).
    """

    x: float
    y: float
    theta: float
    p1: float
    beta: list[float]
    pair: tuple[int, int]
    sigma: Vec3
    kin: Kin | None

    def __init__(
        self,
        x: float = 0.0,
        y: float = 0.0,
        theta: float = 0.0,
        p1: float = 0.0,
        beta: list[float] | None = None,
        pair: tuple[int, int] = PAIR_12,
        sigma: Vec3 = (1.0, 0.0, 0.0),
        kin: Kin | None = None,
    ) -> None:
        self.x = x
        self.y = y
        self.theta = theta
        self.p1 = p1
        self.beta = [0.0, 0.0, 0.0, 0.0] if beta is None else beta
        self.pair = pair
        self.sigma = sigma
        self.kin = kin

    def copy(self) -> PlantState:
        return PlantState(
            self.x, self.y, self.theta, self.p1, list(self.beta), self.pair, self.sigma, self.kin
        )


@dataclass(frozen=True)
class Loads:
    """Held external loads over a step: slope force (fx, fy) [N] and Coulomb drag [N]."""

    fx: float = 0.0
    fy: float = 0.0
    drag: float = 0.0


class SteerPath:
    """The pair's master-wheel angles over a plant step, t in [0, h]: a `MasterPath` (call
    it), whose `at` the plant calls directly (compiled, a native method on plain floats, where
    a closure is a generic call on boxed ones)."""

    def at(self, t: float) -> tuple[float, float]:
        raise NotImplementedError

    def __call__(self, t: float) -> tuple[float, float]:
        return self.at(t)


class MotorPath(SteerPath):
    """Two steering motors tracking `refs` from `b0` (`steer_motor`), `time_scale` slowing
    both."""

    def __init__(
        self,
        b0: tuple[float, float],
        refs: tuple[float, float],
        gain: float,
        rate: float,
        time_scale: float = 1.0,
    ) -> None:
        self.b0 = b0
        self.refs = refs
        self.gain = gain
        self.rate = rate
        self.time_scale = time_scale
        # the last angles asked for (the step's end is asked for more than once)
        self._last_t = math.nan
        self._last = (0.0, 0.0)

    def at(self, t: float) -> tuple[float, float]:
        if t == self._last_t:
            return self._last
        ts = t * self.time_scale
        b0, refs = self.b0, self.refs
        a = steer_motor(b0[0], refs[0], ts, self.gain, self.rate)
        b = steer_motor(b0[1], refs[1], ts, self.gain, self.rate)
        self._last_t, self._last = t, (a, b)
        return (a, b)


class LinearPath(SteerPath):
    """Master-wheel angles imposed linearly in time from b0 (t=0) to b1 (t=h)."""

    def __init__(self, b0: tuple[float, float], b1: tuple[float, float], h: float) -> None:
        self.b0 = b0
        self.b1 = b1
        self.h = h

    def at(self, t: float) -> tuple[float, float]:
        b0, b1 = self.b0, self.b1
        f = t / self.h
        return (b0[0] + f * (b1[0] - b0[0]), b0[1] + f * (b1[1] - b0[1]))


class _Shifted(SteerPath):
    """`path` from time `t0` on."""

    def __init__(self, path: SteerPath, t0: float) -> None:
        self.path = path
        self.t0 = t0

    def at(self, t: float) -> tuple[float, float]:
        return self.path.at(self.t0 + t)


class _Called(SteerPath):
    """Any other MasterPath, called."""

    def __init__(self, path: MasterPath) -> None:
        self.path = path

    def at(self, t: float) -> tuple[float, float]:
        return self.path(t)


class Plant:
    """The simulated vehicle body; holds the constants, not the state."""

    def __init__(self, params: VehicleParams, *, static_friction: bool = True) -> None:
        self.params = params
        self.geom: Geometry = geometry_of(params)
        self.mc: MotorConsts = motor_consts(params, static_friction=static_friction)
        # plain floats for `steering_path`, every tick (a pydantic attribute is a look-up)
        self.steer_gain: float = params.steer_gain
        self.steer_rate: float = params.steer_rate_max
        # the configuration of the last state `advance` returned and that state's kin: the
        # next step usually starts there (reused, not read back from the state's boxed floats)
        self._last_cfg: IcrConfig | None = None
        self._last_kin: Kin | None = None

    def settle(self, state: PlantState) -> PlantState:
        """Make `state` consistent: wheels outside the pair on the ICR, Sigma and kin cached."""
        beta, kin = icr_config(state.beta, state.pair, self.geom, state.sigma)
        state.beta = beta
        state.sigma = kin.sigma
        state.kin = kin
        return state

    def icr(
        self, beta: Sequence[float], pair: tuple[int, int], ref: Sequence[float] | None
    ) -> list[float]:
        """`beta` (4,) with the wheels outside `pair` steered to the ICR that pair defines."""
        return icr_config(beta, pair, self.geom, ref)[0]

    def steer(
        self, beta: Vec4, ref: Vec3, pair: tuple[int, int], masters: tuple[float, float]
    ) -> IcrConfig:
        """`beta` with the pair at `masters` and the others on their ICR (`ref`: Sigma's sign
        reference)."""
        return icr_steer(beta, pair, masters[0], masters[1], self.geom, ref)

    def _config(
        self, masters: tuple[float, float], prev: IcrConfig, pair: tuple[int, int]
    ) -> IcrConfig:
        return icr_steer(prev.beta, pair, masters[0], masters[1], self.geom, prev.sigma)

    def advance(
        self,
        state: PlantState,
        h: float,
        volts: Sequence[float],
        loads: Loads,
        masters: MasterPath,
    ) -> PlantState:
        """The state after `h` seconds; `masters(t)` gives the pair's angles for t in [0, h]."""
        if state.kin is None:
            self.settle(state)
        assert state.kin is not None
        path = masters if isinstance(masters, SteerPath) else _Called(masters)
        v0, v1, v2, v3 = as_vec4(volts)  # compiled, a 4-tuple unboxed at once
        v = (float(v0), float(v1), float(v2), float(v3))
        cfg = self._start(state, state.kin)
        y = (state.x, state.y, state.theta, state.p1)
        t = 0.0
        pair = state.pair
        mc = self.mc
        coulomb_on = mc.tau_s0 > 0.0 or loads.drag > 0.0
        for _ in range(_MAX_EVENTS):
            if t >= h:
                break
            direction = 0.0
            if coulomb_on:
                if y[3] == 0.0:
                    drive, brk = drive_at_rest(y[2], cfg, v, loads.fx, loads.fy, loads.drag, mc)
                    if abs(drive) <= brk:
                        end = self._config(path.at(h), cfg, pair)
                        drive1, brk1 = drive_at_rest(
                            y[2], end, v, loads.fx, loads.fy, loads.drag, mc
                        )
                        if abs(drive1) <= brk1:
                            cfg, t = (
                                end,
                                h,
                            )  # at rest for the rest of the step; only the wheels turn
                            break
                        m0, m1 = abs(drive) - brk, abs(drive1) - brk1
                        tb = t + (h - t) * m0 / (m0 - m1)
                        cfg, t = self._config(path.at(tb), cfg, pair), tb
                        drive, _ = drive_at_rest(y[2], cfg, v, loads.fx, loads.fy, loads.drag, mc)
                    direction = 1.0 if drive > 0.0 else -1.0
                else:
                    direction = 1.0 if y[3] > 0.0 else -1.0
            y1, end = self._segment(y, cfg, t, h, v, loads, path, pair, direction)
            if direction != 0.0 and y1[3] * direction <= 0.0:
                # Friction brought p1 to zero inside the segment: find the instant (secant on
                # re-integrated segments) and stop there.
                lo, plo, hi, phi = t, y[3], h, y1[3]
                yc, cc = y1, end
                for _ in range(4):
                    tc = lo + (hi - lo) * plo / (plo - phi) if plo != phi else hi
                    yc, cc = self._segment(y, cfg, t, tc, v, loads, path, pair, direction)
                    if abs(yc[3]) <= 1e-12 * (1.0 + abs(y[3])):
                        break
                    if yc[3] * direction > 0.0:
                        lo, plo = tc, yc[3]
                    else:
                        hi, phi = tc, yc[3]
                y, cfg, t = (yc[0], yc[1], yc[2], 0.0), cc, tc
                continue
            y, cfg, t = y1, end, h
        if t < h:  # event budget used up: finish the step as one segment
            y, cfg = self._segment(y, cfg, t, h, v, loads, path, pair, 0.0)
        kin = cfg.kin()
        self._last_cfg, self._last_kin = cfg, kin
        return PlantState(y[0], y[1], y[2], y[3], cfg.beta_list(), pair, cfg.sigma, kin)

    def _start(self, state: PlantState, kin: Kin) -> IcrConfig:
        """The configuration `state` is at (`kin`: its kin)."""
        last, b = self._last_cfg, state.beta
        if last is not None and kin is self._last_kin and len(b) == 4:
            lb = last.beta
            if b[0] == lb[0] and b[1] == lb[1] and b[2] == lb[2] and b[3] == lb[3]:
                return last  # the state this plant returned last
        return config_of(b, kin)

    def _segment(
        self,
        y: Vec4,
        cfg: IcrConfig,
        t0: float,
        t1: float,
        v: Vec4,
        loads: Loads,
        path: SteerPath,
        pair: tuple[int, int],
        direction: float,
    ) -> tuple[Vec4, IcrConfig]:
        """One classical RK4 step from t0 to t1, the steering evaluated at the stage times."""
        h = t1 - t0
        if h <= 0.0:
            return y, cfg
        m1 = path.at(t1)
        if abs(m1[0] - cfg.angle(pair[0])) + abs(m1[1] - cfg.angle(pair[1])) < _SMALL_STEER:
            # The wheels barely turn in this step: the mid-step kinematics are the mean of the
            # ends to O(dbeta^2), about 1e-6 relative here.
            end = self._config(m1, cfg, pair)
            mid = cfg.mean_kin(end)
        else:
            mid = self._config(path.at(0.5 * (t0 + t1)), cfg, pair)
            end = self._config(m1, mid, pair)
        mc, fx, fy, dr = self.mc, loads.fx, loads.fy, loads.drag
        x0, y0, th0, p0 = y
        a = plant_rates(th0, p0, cfg, v, fx, fy, dr, mc, direction)
        hh = 0.5 * h
        b = plant_rates(th0 + hh * a[2], p0 + hh * a[3], mid, v, fx, fy, dr, mc, direction)
        c = plant_rates(th0 + hh * b[2], p0 + hh * b[3], mid, v, fx, fy, dr, mc, direction)
        d = plant_rates(th0 + h * c[2], p0 + h * c[3], end, v, fx, fy, dr, mc, direction)
        h6 = h / 6.0
        return (
            x0 + h6 * (a[0] + 2.0 * b[0] + 2.0 * c[0] + d[0]),
            y0 + h6 * (a[1] + 2.0 * b[1] + 2.0 * c[1] + d[1]),
            th0 + h6 * (a[2] + 2.0 * b[2] + 2.0 * c[2] + d[2]),
            p0 + h6 * (a[3] + 2.0 * b[3] + 2.0 * c[3] + d[3]),
        ), end


def steer_motor(beta0: float, ref: float, t: float, gain: float, rate: float) -> float:
    """Angle after t seconds of a proportional velocity loop with a rate limit.

    betadot = sat(gain (ref - beta), +-rate): linear at the limit, then exponential.
    """
    e = ref - beta0
    ae = abs(e)
    knee = rate / gain  # below this error the loop is out of saturation
    if ae <= knee:
        return ref - e * math.exp(-gain * t)
    t_sat = (ae - knee) / rate
    sgn = 1.0 if e > 0.0 else -1.0
    if t <= t_sat:
        return beta0 + sgn * rate * t
    return ref - sgn * knee * math.exp(-gain * (t - t_sat))


def motor_masters(
    b0: tuple[float, float],
    refs: tuple[float, float],
    gain: float,
    rate: float,
    time_scale: float = 1.0,
) -> MasterPath:
    """Master-wheel trajectories of two steering motors tracking `refs` from `b0`."""
    return MotorPath(b0, refs, gain, rate, time_scale)


def linear_masters(b0: tuple[float, float], b1: tuple[float, float], h: float) -> MasterPath:
    """Master-wheel angles imposed linearly in time from b0 (t=0) to b1 (t=h)."""
    return LinearPath(b0, b1, h)


def _time_scale(
    plant: Plant, state: PlantState, pair: tuple[int, int], m1: tuple[float, float], dt: float
) -> float:
    """1.0, or the factor that slows the pair's motors as a whole if a following wheel would
    have to turn faster than the steering rate limit while the pair goes to `m1` in `dt`."""
    beta = state.beta
    limit = plant.steer_rate * dt
    b0, b1 = beta[pair[0]], beta[pair[1]]
    if abs(m1[0] - b0) + abs(m1[1] - b1) < 0.05 * limit:
        return 1.0  # the wheels barely move: the followers cannot outrun the limit
    now = (beta[0], beta[1], beta[2], beta[3])
    end = plant.steer(now, state.sigma, pair, m1)
    worst = math.nan  # max() over the followers, in their order
    first = True
    for k in range(4):
        if k != pair[0] and k != pair[1]:
            turn = abs(end.angle(k) - beta[k])
            if first or turn > worst:
                worst, first = turn, False
    return limit / worst if worst > limit * 1.001 else 1.0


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
    gain, rate = plant.steer_gain, plant.steer_rate
    b0 = (state.beta[pair[0]], state.beta[pair[1]])
    path = masters(b0, refs, gain, rate)
    scale = _time_scale(plant, state, pair, path(dt), dt)
    return path if scale == 1.0 else masters(b0, refs, gain, rate, time_scale=scale)


def _motor_path(
    plant: Plant, state: PlantState, pair: tuple[int, int], refs: tuple[float, float], dt: float
) -> MotorPath:
    """`steering_path` of the motors (`motor_masters`), built and called natively."""
    gain, rate = plant.steer_gain, plant.steer_rate
    b0 = (state.beta[pair[0]], state.beta[pair[1]])
    path = MotorPath(b0, refs, gain, rate)
    scale = _time_scale(plant, state, pair, path.at(dt), dt)
    return path if scale == 1.0 else MotorPath(b0, refs, gain, rate, scale)


def advance_held(
    plant: Plant,
    state: PlantState,
    pair: tuple[int, int],
    refs: tuple[float, float],
    volts: Sequence[float],
    dt: float,
    loads: Loads,
    substeps: int = 1,
) -> PlantState:
    """One control period under a zero-order hold: the voltages held, the steering motors of
    `pair` tracking `refs` (`steering_path`), in `substeps` equal plant steps."""
    if pair != state.pair:
        state = state.copy()
        state.pair = pair
    path = _motor_path(plant, state, pair, refs, dt)
    if substeps == 1:
        return plant.advance(state, dt, volts, loads, path)
    h = dt / substeps
    for j in range(substeps):
        state = plant.advance(state, h, volts, loads, _Shifted(path, j * h))
    return state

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
from dataclasses import dataclass, field
from typing import Final

from protocol.vehicle import VehicleParams
from vehicle_agent.model.dynamics import MotorConsts, drive_at_rest, motor_consts, plant_rates
from vehicle_agent.model.kinematics import (
    PAIR_12,
    Geometry,
    Kin,
    geometry_of,
    icr_config,
    new_kin,
)

MasterPath = Callable[[float], tuple[float, float]]
# The true state as logged by `agbot replay` and `agbot sim` (v: translational speed, omega:
# yaw rate); each appends its own columns.
STATE_COLUMNS = (
    "t", "x", "y", "theta", "v", "omega", "beta1", "beta2", "beta3", "beta4",
)  # fmt: skip
_MAX_EVENTS: Final = 6
_SMALL_STEER: Final = 2e-3  # [rad] of master-wheel motion in one step


def _mean_kin(a: Kin, b: Kin) -> Kin:
    sa, sb, xa, xb = a.sigma, b.sigma, a.x, b.x
    return new_kin(
        (0.5 * (sa[0] + sb[0]), 0.5 * (sa[1] + sb[1]), 0.5 * (sa[2] + sb[2])),
        0.5 * (a.upsilon + b.upsilon),
        (
            0.5 * (xa[0] + xb[0]),
            0.5 * (xa[1] + xb[1]),
            0.5 * (xa[2] + xb[2]),
            0.5 * (xa[3] + xb[3]),
        ),
        0.5 * (a.sxy + b.sxy),
    )


@dataclass
class PlantState:
    """True state of the simulated vehicle.

    beta: the four steering angles (always ICR-consistent); pair: the two wheels whose angles
    define the ICR; sigma: the unit twist direction, the sign reference that keeps p1
    continuous; phi: integrated wheel angles (for tachometer/encoder simulation).
    """

    x: float = 0.0
    y: float = 0.0
    theta: float = 0.0
    p1: float = 0.0
    beta: list[float] = field(default_factory=lambda: [0.0, 0.0, 0.0, 0.0])
    pair: tuple[int, int] = PAIR_12
    sigma: tuple[float, float, float] = (1.0, 0.0, 0.0)
    kin: Kin | None = None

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


class _Config:
    """The steering configuration at a point of a plant step (a plain class: compiled, a
    native one, built without the NamedTuple's interpreted constructor; internal)."""

    def __init__(self, beta: list[float], sigma: tuple[float, float, float], kin: Kin) -> None:
        self.beta = beta
        self.sigma = sigma
        self.kin = kin


class Plant:
    """The simulated vehicle body; holds the constants, not the state."""

    def __init__(self, params: VehicleParams, *, static_friction: bool = True) -> None:
        self.params = params
        self.geom: Geometry = geometry_of(params)
        self.mc: MotorConsts = motor_consts(params, static_friction=static_friction)
        # plain floats for `steering_path`, every tick (a pydantic attribute is a look-up)
        self.steer_gain: float = params.steer_gain
        self.steer_rate: float = params.steer_rate_max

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

    def _config(
        self, masters: tuple[float, float], prev: _Config, pair: tuple[int, int]
    ) -> _Config:
        beta = list(prev.beta)
        beta[pair[0]], beta[pair[1]] = masters
        beta, kin = icr_config(beta, pair, self.geom, prev.sigma)
        return _Config(beta, kin.sigma, kin)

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
        v = [float(u) for u in volts]
        cfg = _Config(list(state.beta), state.sigma, state.kin)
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
                    drive, brk = drive_at_rest(y[2], cfg.kin, v, loads.fx, loads.fy, loads.drag, mc)
                    if abs(drive) <= brk:
                        end = self._config(masters(h), cfg, pair)
                        drive1, brk1 = drive_at_rest(
                            y[2], end.kin, v, loads.fx, loads.fy, loads.drag, mc
                        )
                        if abs(drive1) <= brk1:
                            cfg, t = (
                                end,
                                h,
                            )  # at rest for the rest of the step; only the wheels turn
                            break
                        m0, m1 = abs(drive) - brk, abs(drive1) - brk1
                        tb = t + (h - t) * m0 / (m0 - m1)
                        cfg, t = self._config(masters(tb), cfg, pair), tb
                        drive, _ = drive_at_rest(
                            y[2], cfg.kin, v, loads.fx, loads.fy, loads.drag, mc
                        )
                    direction = 1.0 if drive > 0.0 else -1.0
                else:
                    direction = 1.0 if y[3] > 0.0 else -1.0
            y1, end = self._segment(y, cfg, t, h, v, loads, masters, pair, direction)
            if direction != 0.0 and y1[3] * direction <= 0.0:
                # Friction brought p1 to zero inside the segment: find the instant (secant on
                # re-integrated segments) and stop there.
                lo, plo, hi, phi = t, y[3], h, y1[3]
                yc, cc = y1, end
                for _ in range(4):
                    tc = lo + (hi - lo) * plo / (plo - phi) if plo != phi else hi
                    yc, cc = self._segment(y, cfg, t, tc, v, loads, masters, pair, direction)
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
            y, cfg = self._segment(y, cfg, t, h, v, loads, masters, pair, 0.0)
        return PlantState(y[0], y[1], y[2], y[3], cfg.beta, pair, cfg.sigma, cfg.kin)

    def _segment(
        self,
        y: tuple[float, float, float, float],
        cfg: _Config,
        t0: float,
        t1: float,
        v: list[float],
        loads: Loads,
        masters: MasterPath,
        pair: tuple[int, int],
        direction: float,
    ) -> tuple[tuple[float, float, float, float], _Config]:
        """One classical RK4 step from t0 to t1, the steering evaluated at the stage times."""
        h = t1 - t0
        if h <= 0.0:
            return y, cfg
        m1 = masters(t1)
        b0, b1 = cfg.beta[pair[0]], cfg.beta[pair[1]]
        if abs(m1[0] - b0) + abs(m1[1] - b1) < _SMALL_STEER:
            # The wheels barely turn in this step: the mid-step kinematics are the mean of the
            # ends to O(dbeta^2), about 1e-6 relative here.
            end = self._config(m1, cfg, pair)
            mid = _Config(cfg.beta, cfg.sigma, _mean_kin(cfg.kin, end.kin))
        else:
            mid = self._config(masters(0.5 * (t0 + t1)), cfg, pair)
            end = self._config(m1, mid, pair)
        mc, fx, fy, dr = self.mc, loads.fx, loads.fy, loads.drag
        x0, y0, th0, p0 = y
        a = plant_rates(th0, p0, cfg.kin, v, fx, fy, dr, mc, direction)
        hh = 0.5 * h
        b = plant_rates(th0 + hh * a[2], p0 + hh * a[3], mid.kin, v, fx, fy, dr, mc, direction)
        c = plant_rates(th0 + hh * b[2], p0 + hh * b[3], mid.kin, v, fx, fy, dr, mc, direction)
        d = plant_rates(th0 + h * c[2], p0 + h * c[3], end.kin, v, fx, fy, dr, mc, direction)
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
    last: list[float] = [math.nan, 0.0, 0.0]  # the step's end is asked for more than once

    def at(t: float) -> tuple[float, float]:
        if t == last[0]:
            return (last[1], last[2])
        ts = t * time_scale
        a = steer_motor(b0[0], refs[0], ts, gain, rate)
        b = steer_motor(b0[1], refs[1], ts, gain, rate)
        last[0], last[1], last[2] = t, a, b
        return (a, b)

    return at


def linear_masters(b0: tuple[float, float], b1: tuple[float, float], h: float) -> MasterPath:
    """Master-wheel angles imposed linearly in time from b0 (t=0) to b1 (t=h)."""

    def at(t: float) -> tuple[float, float]:
        f = t / h
        return (b0[0] + f * (b1[0] - b0[0]), b0[1] + f * (b1[1] - b0[1]))

    return at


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
    limit = rate * dt
    m1 = path(dt)
    if abs(m1[0] - b0[0]) + abs(m1[1] - b0[1]) < 0.05 * limit:
        return path  # the wheels barely move: the followers cannot outrun the limit
    end = list(state.beta)
    end[pair[0]], end[pair[1]] = m1
    end = plant.icr(end, pair, state.sigma)
    worst = max(abs(end[i] - state.beta[i]) for i in range(4) if i not in pair)
    if worst > limit * 1.001:
        return masters(b0, refs, gain, rate, time_scale=limit / worst)
    return path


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
    path = steering_path(plant, state, pair, refs, dt)
    if substeps == 1:
        return plant.advance(state, dt, volts, loads, path)
    h = dt / substeps
    for j in range(substeps):
        state = plant.advance(state, h, volts, loads, _from(path, j * h))
    return state


def _from(path: MasterPath, t0: float) -> MasterPath:
    """`path` from time `t0` on."""

    def at(t: float) -> tuple[float, float]:
        return path(t0 + t)

    return at

"""A simple estimator for the closed loop (thesis section 8.5: heading from compass and gyro).

Heading: the gyro (bias removed) integrated, pulled towards the compass by a complementary
filter that also estimates the gyro bias. Velocity: the single momentum p1 from the wheel
tachometers and steering encoders (the vehicle has one degree of freedom), giving the body
twist Sigma Upsilon p1. Position: that twist integrated (odometry) and corrected towards each
RTK fix, compared with the estimate at the fix's own (delayed) time. Through a GPS drop-out the
odometry carries on alone, its uncertainty growing with the distance.

Wheel slip and tilt (`vehicle_agent.estimation.common`): while slip is flagged the odometry is
scaled to the radar's speed (the tachometers overstate a spinning wheel's travel); pitch and
roll are low-passed for the gravity feed-forward.

`vehicle_agent.estimation.ekf.EkfEstimator` is the default; this one stays for comparison.
"""

from __future__ import annotations

import math
from collections import deque
from typing import NamedTuple

from pydantic import Field

from protocol.geometry import wrap_angle
from protocol.vehicle import VehicleParams
from vehicle_agent import accel
from vehicle_agent.estimation.common import GroundConfig
from vehicle_agent.estimation.ground import SlipDetector, TiltFilter
from vehicle_agent.estimation.readings import Readings
from vehicle_agent.model.kinematics import PAIR_12, Kin


class EstimatorConfig(GroundConfig):
    """Filter settings.

    Position: a Kalman filter per axis on the odometry-propagated position. Its variance grows
    by (odometry_scale * distance)^2 + walk^2 * dt and each RTK fix (variance gps_sigma^2)
    shrinks it, so a vehicle at rest averages its fixes and a moving one trusts its wheels.
    `gps_sigma_m = 0` trusts every fix completely (ideal sensors).
    Heading: complementary filter, gains per compass sample.
    """

    gps_sigma_m: float = Field(default=0.015, ge=0)
    odometry_scale: float = Field(default=0.01, ge=0)
    walk_m_sqrt_s: float = Field(default=0.001, ge=0)
    compass_gain: float = Field(default=0.02, gt=0, le=1)
    bias_gain: float = Field(default=0.002, ge=0, le=1)

    @classmethod
    def ideal(cls) -> EstimatorConfig:
        return cls(gps_sigma_m=0.0, compass_gain=1.0, bias_gain=0.0)


class Estimate(NamedTuple):
    """The estimated state. beta, phidot (4,) are the encoder and tachometer readings; speed
    is the fused speed (the controller's v), corrected for the odometry's scale."""

    t: float
    x: float
    y: float
    theta: float
    vx: float
    vy: float
    omega: float
    speed: float
    p1: float
    beta: tuple[float, float, float, float]
    phidot: tuple[float, float, float, float]
    gps_ok: bool
    gps_age: float
    gyro_bias: float
    position_sigma: float
    kin: Kin | None = None
    pair: tuple[int, int] = PAIR_12
    tilt: tuple[float, float] | None = None  # (pitch, roll) [rad], low-passed; None: no sensor
    slip: bool = False  # the wheels turn faster or slower than the ground passes (radar)
    radar: float | None = None  # the radar's last ground speed [m/s]
    odometry_scale: float = 1.0  # the tachometers' reading over the true wheel speed
    calibrating: bool = False  # the still phase is on: hold the vehicle still


class SimpleEstimator:
    def __init__(
        self,
        params: VehicleParams,
        config: EstimatorConfig,
        *,
        x: float,
        y: float,
        theta: float,
        accelerated: bool = True,
    ) -> None:
        """`accelerated`: use the compiled kinematics when built and fresh (vehicle_agent.accel)."""
        self.params = params
        k = accel.load("kinematics", accelerated=accelerated)
        self._select_pair = k.select_pair
        self._unit_sigma = k.unit_sigma
        self._kin_from_sigma = k.kin_from_sigma
        self.cfg = config
        # plain floats for the per-tick path (pydantic attribute access is slower)
        self._r_w = params.r_w
        self._gps_r2 = config.gps_sigma_m**2
        self._odo = config.odometry_scale
        self._walk2 = config.walk_m_sqrt_s**2
        self._k_compass = config.compass_gain
        self._k_bias = config.bias_gain
        self.geom = k.geometry_of(params)
        # Position = odometry (raw) + accumulated GPS corrections (offset); the history holds
        # raw values, so comparing a delayed fix needs no rewrite of the past.
        self._raw_x, self._raw_y = x, y
        self._ox = self._oy = 0.0
        self._var = config.gps_sigma_m**2 if config.gps_sigma_m > 0 else 1.0
        self._vx = self._vy = 0.0
        self.theta = theta
        self.bias = 0.0
        self._gyro: float | None = None
        self._pair = PAIR_12
        self._sigma: tuple[float, float, float] | None = None
        self._t_prev: float | None = None
        self._last_fix = -math.inf
        self._hist: deque[tuple[float, float, float]] = deque(maxlen=128)
        self._tilt = TiltFilter(config.tilt_tau_s)
        self._slip = SlipDetector(config)

    def update(self, r: Readings) -> Estimate:
        dt = 0.0 if self._t_prev is None else r.t - self._t_prev
        self._t_prev = r.t
        self._pair, raw = self._select_pair(r.beta, self._pair, self.geom)
        kin = self._kin_from_sigma(
            self._unit_sigma(r.beta, self._pair, self.geom, self._sigma, raw), r.beta, self.geom
        )
        self._sigma = kin.sigma
        xx = sum(xi * xi for xi in kin.x)
        xphi = sum(xi * w for xi, w in zip(kin.x, r.phidot, strict=True))
        p1 = self._r_w * xphi / (kin.upsilon * xx)
        sx, sy, st = kin.sigma
        k = kin.upsilon * p1
        omega_odo = k * st
        if r.gyro is not None:
            self._gyro = r.gyro
        omega = (self._gyro - self.bias) if self._gyro is not None else omega_odo
        self.theta = wrap_angle(self.theta + dt * omega)
        if r.compass is not None:
            e = wrap_angle(r.compass - self.theta)
            self.theta = wrap_angle(self.theta + self._k_compass * e)
            self.bias -= self._k_bias * e
        if r.tilt is not None:
            self._tilt.update(r.t, r.tilt)
        slip = self._slip
        if r.radar is not None:
            slip.check(r.t, abs(k * sx), r.radar)
        if slip.slip:
            k *= slip.scale
        c, s = math.cos(self.theta), math.sin(self.theta)
        vx = k * (c * sx - s * sy)
        vy = k * (s * sx + c * sy)
        # Trapezoid over the interval: its end and start velocities are both measured.
        dx = 0.5 * dt * (self._vx + vx)
        dy = 0.5 * dt * (self._vy + vy)
        self._raw_x += dx
        self._raw_y += dy
        q = self._odo * math.hypot(dx, dy)
        self._var += q * q + self._walk2 * dt
        self._vx, self._vy = vx, vy
        self._hist.append((r.t, self._raw_x, self._raw_y))
        if r.gps is not None:
            ex, ey = self._at(r.gps.t_valid)
            r2 = self._gps_r2
            g = self._var / (self._var + r2)
            self._var *= 1.0 - g
            self._ox += g * (r.gps.x - ex - self._ox)
            self._oy += g * (r.gps.y - ey - self._oy)
            self._last_fix = r.gps.t_valid
        return Estimate(
            t=r.t,
            x=self._raw_x + self._ox,
            y=self._raw_y + self._oy,
            theta=self.theta,
            vx=vx,
            vy=vy,
            omega=omega,
            speed=math.hypot(vx, vy),
            p1=p1,
            beta=r.beta,
            phidot=r.phidot,
            gps_ok=r.gps_available,
            gps_age=r.t - self._last_fix,
            gyro_bias=self.bias,
            position_sigma=math.sqrt(self._var),
            kin=kin,
            pair=self._pair,
            tilt=self._tilt.value,
            slip=slip.slip,
            radar=slip.radar,
        )

    def _at(self, t: float) -> tuple[float, float]:
        h = self._hist
        for k in range(len(h) - 1, 0, -1):
            if h[k - 1][0] <= t:
                a, b = h[k - 1], h[k]
                f = (t - a[0]) / (b[0] - a[0]) if b[0] > a[0] else 0.0
                return (a[1] + f * (b[1] - a[1]), a[2] + f * (b[2] - a[2]))
        return (h[0][1], h[0][2])

"""Simulated sensors as on the thesis's vehicle (chapter 2, tables 2.2-2.7), harsh by default.

`ideal`: every quantity exact at every control tick, no latency, no bias.
`realistic` (the defaults below): a MEMS IMU and an RTK receiver as on today's field robots,
harsher than the thesis's fibre-optic gyro: RTK GPS at 10 Hz, 15 mm per axis, 100 ms latency,
velocity 2 cm/s; compass 0.5 deg at 20 Hz; gyro at 10 Hz with 0.2 deg/s noise and a turn-on
bias of 0.5 deg/s (its sign drawn from the seed) drifting as a random walk; tachometers
reading 1 % fast (the odometry's scale: a tyre's rolling radius is never the nominal one),
with 0.5 % scale noise and up to 0.005 rad/s noise (none at rest); steering encoders quantised
to 0.0144 deg; ground-speed radar at 10 Hz with 5 % (below 0.9 m/s) or 3 % error; tilt sensor
at 20 Hz with 1 deg noise (the table's +-4 deg is an accuracy bound) reading pitch and roll on
the field's slope as the vehicle's heading meets it; optionally a dual-antenna GNSS heading
with the fix (`dual_antenna_sigma_deg`). Every figure is a key of `SensorConfig`, so a
scenario can set any of them (`"sensors": {"profile": "realistic", "gps_latency_s": 0.05}`);
`"sensors": "realistic"` means the defaults. GPS drop-outs can be scheduled as [t0, t1]
windows, and wheel slip as [t0, t1, excess] windows: the wheels turn by `excess` more than the
ground passes under them (spinning on a wet patch), as the tachometers see it; the plant
itself keeps its no-slip dynamics. Deterministic given the seed.
"""

from __future__ import annotations

import math
from collections import deque
from typing import Any, Literal

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, model_validator

from protocol.vehicle import VehicleParams
from vehicle_agent.estimation.readings import GnssHeading, GpsFix, Readings
from vehicle_agent.estimation.settings import EkfConfig
from vehicle_agent.sim.plant import PlantState

DEG = math.pi / 180.0


class SensorConfig(BaseModel):
    """Sensor rates, noise and latency; `profile` selects ideal or realistic behaviour. A
    string is the profile alone. The ideal profile takes no noise figures."""

    model_config = ConfigDict(frozen=True, extra="forbid")

    profile: Literal["ideal", "realistic"] = "realistic"
    gps_hz: float = Field(default=10.0, gt=0)
    gps_sigma_m: float = Field(default=0.015, ge=0)
    gps_latency_s: float = Field(default=0.1, ge=0, le=0.5)
    gps_vel_sigma: float = Field(default=0.02, ge=0)
    compass_hz: float = Field(default=20.0, gt=0)
    compass_sigma_deg: float = Field(default=0.5, ge=0)
    gyro_hz: float = Field(default=10.0, gt=0)
    gyro_noise_dps: float = Field(default=0.2, ge=0)
    gyro_bias_dps: float = Field(default=0.5, ge=0)
    gyro_bias_walk_dps_sqrt_s: float = Field(default=0.002, ge=0)
    odometry_scale: float = Field(default=1.01, gt=0.5, lt=1.5)
    encoder_resolution_deg: float = Field(default=0.0144, ge=0)
    tacho_scale_sigma: float = Field(default=0.005, ge=0)
    tacho_sigma_rad_s: float = Field(default=0.005, ge=0)
    radar_hz: float = Field(default=10.0, gt=0)
    tilt_hz: float = Field(default=20.0, gt=0)
    tilt_sigma_deg: float = Field(default=1.0, ge=0)
    dual_antenna_sigma_deg: float | None = Field(default=None, ge=0)  # None: one antenna
    gps_outages: list[tuple[float, float]] = Field(default_factory=list)
    wheel_slip: list[tuple[float, float, float]] = Field(default_factory=list)

    @model_validator(mode="before")
    @classmethod
    def _profile_alone(cls, data: Any) -> Any:
        return {"profile": data} if isinstance(data, str) else data

    @model_validator(mode="after")
    def _ideal_takes_no_figures(self) -> SensorConfig:
        figures = self.model_fields_set - {"profile", "gps_outages", "wheel_slip"}
        if self.ideal and figures:
            raise ValueError(f"the ideal profile takes no noise figures: {sorted(figures)}")
        return self

    @property
    def ideal(self) -> bool:
        return self.profile == "ideal"

    def ekf_config(self) -> EkfConfig:
        """The EKF's settings for these sensors: their noise figures as a data sheet gives
        them, never the bias or the scale they will have."""
        if self.ideal:
            return EkfConfig.ideal()
        return EkfConfig(
            gps_sigma_m=max(self.gps_sigma_m, 1e-4),
            gps_vel_sigma_mps=max(self.gps_vel_sigma, 1e-3),
            compass_sigma_deg=max(self.compass_sigma_deg, 1e-3),
            gnss_heading_sigma_deg=max(self.dual_antenna_sigma_deg or 0.0, 1e-3),
            gyro_noise_dps=max(self.gyro_noise_dps, 1e-4),
            gyro_hz=self.gyro_hz,
            gyro_bias_walk_dps_sqrt_s=self.gyro_bias_walk_dps_sqrt_s,
            tacho_scale_sigma=self.tacho_scale_sigma,
            tacho_sigma_rad_s=self.tacho_sigma_rad_s,
        )


class _Noise:
    """Standard normal samples drawn in blocks (one generator call per 4096 samples)."""

    _BLOCK = 4096

    def __init__(self, rng: np.random.Generator) -> None:
        self._rng = rng
        self._buf: list[float] = rng.standard_normal(self._BLOCK).tolist()
        self._i = 0

    def __call__(self) -> float:
        i = self._i
        if i == self._BLOCK:
            self._buf = self._rng.standard_normal(self._BLOCK).tolist()
            i = 0
        self._i = i + 1
        return self._buf[i]


class _Schedule:
    """Fires at a fixed rate on a control-tick clock."""

    def __init__(self, hz: float, t0: float = 0.0) -> None:
        self.period = 1.0 / hz
        self.next = t0

    def due(self, t: float) -> bool:
        if t + 1e-9 >= self.next:
            self.next += self.period
            if self.next <= t:
                self.next = t + self.period
            return True
        return False


class SensorSuite:
    """Samples the true plant state into `Readings`."""

    def __init__(
        self,
        config: SensorConfig,
        params: VehicleParams,
        *,
        seed: int,
        slope: tuple[float, float] = (0.0, 0.0),
        t0: float = 0.0,
    ) -> None:
        """`slope`: the field's (slope, downhill heading) [rad], as `slope_force`'s. `t0`: the
        first sample's time (negative for a still phase before a run that starts at 0)."""
        self.cfg = config
        self.params = params
        self._outages = tuple(config.gps_outages)
        self._ideal = config.ideal
        self._r_w = params.r_w
        self.n = _Noise(np.random.default_rng(seed))
        self._slope = math.sin(slope[0])
        self._downhill = slope[1]
        self._slips = tuple(config.wheel_slip)
        self._gps = _Schedule(config.gps_hz, t0)
        self._compass = _Schedule(config.compass_hz, t0)
        self._gyro = _Schedule(config.gyro_hz, t0)
        self._radar = _Schedule(config.radar_hz, t0)
        self._tilt = _Schedule(config.tilt_hz, t0)
        # the turn-on bias: its size as configured (every seed is the harsh case), its sign
        # drawn
        sign = 1.0 if self.n() >= 0.0 else -1.0
        self.gyro_bias = 0.0 if config.ideal else sign * config.gyro_bias_dps * DEG
        self._scale = 1.0 if config.ideal else config.odometry_scale
        dual = config.dual_antenna_sigma_deg
        self._dual = None if config.ideal or dual is None else dual * DEG
        self._last_t = t0
        # (t, x, y, vx, vy, theta) history for the GPS latency
        self._hist: deque[tuple[float, float, float, float, float, float]] = deque(maxlen=256)

    def gps_available(self, t: float) -> bool:
        return not self._outages or not any(a <= t < b for a, b in self._outages)

    def tilt_at(self, theta: float) -> tuple[float, float]:
        """(pitch, roll) [rad] at heading `theta`: gravity's pull in the body frame is
        -m g (sin pitch, sin roll), which is `slope_force` turned into the body frame."""
        if self._slope == 0.0:
            return (0.0, 0.0)
        a = self._downhill - theta
        return (-math.asin(self._slope * math.cos(a)), -math.asin(self._slope * math.sin(a)))

    def slip_at(self, t: float) -> float:
        """The wheels' excess turning over the ground at time `t` (0: rolling)."""
        for a, b, excess in self._slips:
            if a <= t < b:
                return excess
        return 0.0

    def sample(self, t: float, s: PlantState) -> Readings:
        cfg = self.cfg
        kin = s.kin
        assert kin is not None
        ups_p = kin.upsilon * s.p1
        c, si = math.cos(s.theta), math.sin(s.theta)
        sx, sy, st = kin.sigma
        vx = ups_p * (c * sx - si * sy)
        vy = ups_p * (si * sx + c * sy)
        omega = ups_p * st
        k_w = ups_p / self._r_w
        if self._slips:
            k_w *= 1.0 + self.slip_at(t)
        phidot = [xi * k_w for xi in kin.x]
        self._hist.append((t, s.x, s.y, vx, vy, s.theta))
        avail = self.gps_available(t)
        if self._ideal:
            return Readings(
                t,
                GpsFix(t, s.x, s.y, vx, vy),
                avail if cfg.gps_outages else True,
                s.theta,
                omega,
                (s.beta[0], s.beta[1], s.beta[2], s.beta[3]),
                (phidot[0], phidot[1], phidot[2], phidot[3]),
                abs(ups_p * sx),
                self.tilt_at(s.theta),
            )
        n = self.n
        dt = t - self._last_t
        self._last_t = t
        if dt > 0.0:
            self.gyro_bias += cfg.gyro_bias_walk_dps_sqrt_s * DEG * math.sqrt(dt) * n()
        gps = None
        heading = None
        if self._gps.due(t) and avail:
            tv, hx, hy, hvx, hvy, hth = self._delayed(t - cfg.gps_latency_s)
            sg, sv = cfg.gps_sigma_m, cfg.gps_vel_sigma
            gps = GpsFix(tv, hx + sg * n(), hy + sg * n(), hvx + sv * n(), hvy + sv * n())
            if self._dual is not None:
                heading = GnssHeading(tv, hth + self._dual * n())
        compass = None
        if self._compass.due(t):
            compass = s.theta + cfg.compass_sigma_deg * DEG * n()
        gyro = None
        if self._gyro.due(t):
            gyro = omega + self.gyro_bias + cfg.gyro_noise_dps * DEG * n()
        q = cfg.encoder_resolution_deg * DEG
        b = s.beta
        beta = (
            (round(b[0] / q) * q, round(b[1] / q) * q, round(b[2] / q) * q, round(b[3] / q) * q)
            if q > 0
            else tuple(b)
        )
        # A resting wheel gives no tachometer pulses: the additive noise fades in with speed.
        ks, ka = cfg.tacho_scale_sigma, cfg.tacho_sigma_rad_s
        sc = self._scale
        w0, w1, w2, w3 = (sc * w for w in phidot)
        tach = (
            w0 * (1.0 + ks * n()) + ka * min(1.0, abs(w0)) * n(),
            w1 * (1.0 + ks * n()) + ka * min(1.0, abs(w1)) * n(),
            w2 * (1.0 + ks * n()) + ka * min(1.0, abs(w2)) * n(),
            w3 * (1.0 + ks * n()) + ka * min(1.0, abs(w3)) * n(),
        )
        radar = None
        if self._radar.due(t):
            v_long = abs(ups_p * sx)
            rel = 0.05 if v_long < 0.9 else 0.03
            radar = max(0.0, v_long * (1.0 + rel / 2.0 * n()))
        tilt = None
        if self._tilt.due(t):
            ts = cfg.tilt_sigma_deg * DEG
            pitch, roll = self.tilt_at(s.theta)
            tilt = (pitch + ts * n(), roll + ts * n())
        return Readings(t, gps, avail, compass, gyro, beta, tach, radar, tilt, heading)  # type: ignore[arg-type]

    def _delayed(self, t: float) -> tuple[float, float, float, float, float, float]:
        """The history interpolated at time `t` (its first entry before it begins)."""
        h = self._hist
        if t <= h[0][0]:
            return h[0]
        for k in range(len(h) - 1, 0, -1):
            t0 = h[k - 1][0]
            if t0 <= t:
                a, b = h[k - 1], h[k]
                f = (t - a[0]) / (b[0] - a[0]) if b[0] > a[0] else 0.0
                return (
                    t,
                    a[1] + f * (b[1] - a[1]),
                    a[2] + f * (b[2] - a[2]),
                    a[3] + f * (b[3] - a[3]),
                    a[4] + f * (b[4] - a[4]),
                    a[5] + f * math.remainder(b[5] - a[5], 2.0 * math.pi),
                )
        return h[0]

"""The simulated sensors' per-tick sampling (`vehicle_agent.sim.sensors` describes them).

Compiled with the simulator's hot path (`vehicle_agent.accel`): the settings are copied into
plain float attributes once, since a pydantic model's attributes cost a Python look-up each.
Each product keeps the original's order of operations (a * DEG * n() is (a * DEG) * n()), so
the compiled and the pure module give the same readings bit for bit.
"""

from __future__ import annotations

import math
from typing import Final

import numpy as np
from librt.vecs import vec

from protocol.vehicle import VehicleParams
from vehicle_agent.estimation.readings import GnssHeading, GpsFix, Readings
from vehicle_agent.model.kinematics import round_half_even
from vehicle_agent.sim.plant import PlantState
from vehicle_agent.sim.sensor_config import DEG, SensorConfig

# Compiled, C statics: `tuple.__new__` is otherwise a method look-up on `tuple` a call, and
# the NamedTuples look-ups in the module's namespace
_TUPLE_NEW: Final = tuple.__new__
_GPS_FIX: Final = GpsFix
_READINGS: Final = Readings


class Noise:
    """Standard normal samples drawn in blocks (one generator call per 4096 samples): the
    same numbers, in the same order, as drawing them one call at a time."""

    _BLOCK = 4096

    def __init__(self, rng: np.random.Generator) -> None:
        self._rng = rng
        self._buf: list[float] = rng.standard_normal(self._BLOCK).tolist()
        self._i = 0

    def __call__(self) -> float:
        return self.draw()

    def draw(self) -> float:
        """The next sample. Compiled callers use this: a native method call, where calling
        the object itself is a generic Python call."""
        i = self._i
        if i == self._BLOCK:
            self._buf = self._rng.standard_normal(self._BLOCK).tolist()
            i = 0
        self._i = i + 1
        return self._buf[i]


class _History:
    """The last `size` (t, x, y, vx, vy, theta) samples in a ring of unboxed columns (a deque
    of tuples allocated six floats a tick), oldest first by `at`."""

    def __init__(self, size: int) -> None:
        self.size = size
        self.cols = [vec[float]([0.0] * size) for _ in range(6)]
        self.count = 0
        self.head = 0  # the slot the next sample goes to

    def append(self, t: float, x: float, y: float, vx: float, vy: float, th: float) -> None:
        i = self.head
        c = self.cols
        c[0][i], c[1][i], c[2][i], c[3][i], c[4][i], c[5][i] = t, x, y, vx, vy, th
        self.head = i + 1 if i + 1 < self.size else 0
        if self.count < self.size:
            self.count += 1

    def slot(self, k: int) -> int:
        """The ring slot of the k-th oldest sample."""
        i = self.head - self.count + k
        return i + self.size if i < 0 else i

    def row(self, k: int) -> tuple[float, float, float, float, float, float]:
        i = self.slot(k)
        c = self.cols
        return (c[0][i], c[1][i], c[2][i], c[3][i], c[4][i], c[5][i])

    def at(self, t: float) -> tuple[float, float, float, float, float, float]:
        """Interpolated at time `t` (the oldest sample before the history begins)."""
        ts = self.cols[0]
        if t <= ts[self.slot(0)]:
            return self.row(0)
        for k in range(self.count - 1, 0, -1):
            a = self.slot(k - 1)
            if ts[a] <= t:
                b = self.slot(k)
                c = self.cols
                f = (t - ts[a]) / (ts[b] - ts[a]) if ts[b] > ts[a] else 0.0
                xs, ys, vxs, vys, ths = c[1], c[2], c[3], c[4], c[5]
                return (
                    t,
                    xs[a] + f * (xs[b] - xs[a]),
                    ys[a] + f * (ys[b] - ys[a]),
                    vxs[a] + f * (vxs[b] - vxs[a]),
                    vys[a] + f * (vys[b] - vys[a]),
                    ths[a] + f * math.remainder(ths[b] - ths[a], 2.0 * math.pi),
                )
        return self.row(0)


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
        self._outages: list[tuple[float, float]] = [(a, b) for a, b in config.gps_outages]
        self._has_outages = bool(config.gps_outages)
        self._ideal = config.ideal
        self._r_w: float = params.r_w
        self.n = Noise(np.random.default_rng(seed))
        self._slope = math.sin(slope[0])
        self._downhill = slope[1]
        self._slips: list[tuple[float, float, float]] = [(a, b, e) for a, b, e in config.wheel_slip]
        self._gps = _Schedule(config.gps_hz, t0)
        self._compass = _Schedule(config.compass_hz, t0)
        self._gyro = _Schedule(config.gyro_hz, t0)
        self._radar = _Schedule(config.radar_hz, t0)
        self._tilt = _Schedule(config.tilt_hz, t0)
        # the settings as plain floats, each already times DEG where the sample uses that
        self._walk: float = config.gyro_bias_walk_dps_sqrt_s * DEG
        self._latency: float = config.gps_latency_s
        self._sg: float = config.gps_sigma_m
        self._sv: float = config.gps_vel_sigma
        self._compass_sigma: float = config.compass_sigma_deg * DEG
        self._gyro_sigma: float = config.gyro_noise_dps * DEG
        self._q: float = config.encoder_resolution_deg * DEG
        self._ks: float = config.tacho_scale_sigma
        self._ka: float = config.tacho_sigma_rad_s
        self._ts: float = config.tilt_sigma_deg * DEG
        # the turn-on bias: its size as configured (every seed is the harsh case), its sign
        # drawn
        sign = 1.0 if self.n() >= 0.0 else -1.0
        self.gyro_bias: float = 0.0 if config.ideal else sign * config.gyro_bias_dps * DEG
        self._scale: float = 1.0 if config.ideal else config.odometry_scale
        dual = config.dual_antenna_sigma_deg
        self._dual: float | None = None if config.ideal or dual is None else dual * DEG
        self._last_t = t0
        # (t, x, y, vx, vy, theta) history for the GPS latency
        self._hist = _History(256)

    def gps_available(self, t: float) -> bool:
        return not self._outages or all(not a <= t < b for a, b in self._outages)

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
        kx = kin.x
        p0, p1, p2, p3 = kx[0] * k_w, kx[1] * k_w, kx[2] * k_w, kx[3] * k_w
        self._hist.append(t, s.x, s.y, vx, vy, s.theta)
        avail = self.gps_available(t)
        b = s.beta
        if self._ideal:
            return Readings(
                t,
                GpsFix(t, s.x, s.y, vx, vy),
                avail if self._has_outages else True,
                s.theta,
                omega,
                (b[0], b[1], b[2], b[3]),
                (p0, p1, p2, p3),
                abs(ups_p * sx),
                self.tilt_at(s.theta),
            )
        n = self.n
        dt = t - self._last_t
        self._last_t = t
        if dt > 0.0:
            self.gyro_bias += self._walk * math.sqrt(dt) * n.draw()
        gps: GpsFix | None = None
        heading: GnssHeading | None = None
        if self._gps.due(t) and avail:
            tv, hx, hy, hvx, hvy, hth = self._hist.at(t - self._latency)
            sg, sv = self._sg, self._sv
            gps = _TUPLE_NEW(
                _GPS_FIX,
                (
                    tv,
                    hx + sg * n.draw(),
                    hy + sg * n.draw(),
                    hvx + sv * n.draw(),
                    hvy + sv * n.draw(),
                ),
            )
            dual = self._dual
            if dual is not None:
                heading = GnssHeading(tv, hth + dual * n.draw())
        compass: float | None = None
        if self._compass.due(t):
            compass = s.theta + self._compass_sigma * n.draw()
        gyro: float | None = None
        if self._gyro.due(t):
            gyro = omega + self.gyro_bias + self._gyro_sigma * n.draw()
        q = self._q
        beta = (
            (
                round_half_even(b[0] / q) * q,
                round_half_even(b[1] / q) * q,
                round_half_even(b[2] / q) * q,
                round_half_even(b[3] / q) * q,
            )
            if q > 0
            else (b[0], b[1], b[2], b[3])
        )
        # A resting wheel gives no tachometer pulses: the additive noise fades in with speed.
        ks, ka = self._ks, self._ka
        sc = self._scale
        w0, w1, w2, w3 = sc * p0, sc * p1, sc * p2, sc * p3
        tach = (
            w0 * (1.0 + ks * n.draw()) + ka * min(1.0, abs(w0)) * n.draw(),
            w1 * (1.0 + ks * n.draw()) + ka * min(1.0, abs(w1)) * n.draw(),
            w2 * (1.0 + ks * n.draw()) + ka * min(1.0, abs(w2)) * n.draw(),
            w3 * (1.0 + ks * n.draw()) + ka * min(1.0, abs(w3)) * n.draw(),
        )
        radar: float | None = None
        if self._radar.due(t):
            v_long = abs(ups_p * sx)
            rel = 0.05 if v_long < 0.9 else 0.03
            radar = max(0.0, v_long * (1.0 + rel / 2.0 * n.draw()))
        tilt: tuple[float, float] | None = None
        if self._tilt.due(t):
            ts = self._ts
            pitch, roll = self.tilt_at(s.theta)
            tilt = (pitch + ts * n.draw(), roll + ts * n.draw())
        # the tuple's own constructor: the NamedTuple's interpreted __new__ costs more
        return _TUPLE_NEW(
            _READINGS, (t, gps, avail, compass, gyro, beta, tach, radar, tilt, heading)
        )

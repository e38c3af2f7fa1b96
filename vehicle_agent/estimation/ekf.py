"""An extended Kalman filter over pose, speed, gyro bias and odometry scale.

State (x, y, theta, p, b, s): the pose in the local frame N, the momentum p (the thesis's p1,
which the steering cannot change: the body twist is Sigma Upsilon p), the gyro's bias b
[rad/s] and the odometry's scale s (the tachometers read s times the wheels' true speed: a
tyre's rolling radius is never the nominal one).

Each control tick:
1. heading, speed, bias and scale forward: theta += dt (gyro - b) (at rest, theta holds;
   between the gyro's samples, the change of the wheels' yaw rate Upsilon Sigma_theta p since
   the last one is added to it: a 10 Hz sample held through a turn's onset lags by up to a
   tenth of a second); p, b and s random walks;
2. the tachometers' momentum p1 = r_w X.phidot / (Upsilon X.X) measures s p (while the radar
   flags wheel slip, the radar's |Upsilon Sigma_x p| replaces it);
3. the position forward by the mid-interval velocity (the two ends' directions, and the speed
   less half the odometry's change over the tick): a function of the state now;
4. at rest, each new gyro sample measures b (and no heading change is integrated);
5. the compass measures theta.
Delayed measurements (the RTK fix's position and velocity, a dual-antenna heading, each valid
at its `t_valid`) are applied at their own time: the state and covariance after every tick of
the last `history_s` are kept with that tick's inputs, the measurement goes in at the tick it
belongs to, and the ticks after it are run again. A fix further than `gate_sigma` from its
prediction is refused (multipath), unless `gate_reset_count` in a row are: then the position's
variance is opened up to take the next.

The still phase: from construction until `calibration_s` of rest have been seen, new gyro
samples are averaged; at its end b is their mean and its variance their spread squared over
their number. `Estimate.calibrating` says the phase is on (a platform holds the vehicle still
meanwhile). Later stops keep the bias learnt (step 4).

Plain floats, the covariance packed (its upper triangle, 21 floats), the state and covariance
in `librt.vecs.vec[float]` (compiled, unboxed doubles: a list would box every float it
stores): the module is compiled with the simulator's hot path (`vehicle_agent.accel`).
"""

from __future__ import annotations

import math
from typing import Any, Final

from librt.vecs import vec
from mypy_extensions import i64

from protocol.vehicle import VehicleParams
from vehicle_agent.estimation.ground import SlipDetector, TiltFilter
from vehicle_agent.estimation.readings import Readings
from vehicle_agent.estimation.settings import EkfConfig
from vehicle_agent.estimation.simple import Estimate
from vehicle_agent.model.kinematics import (
    PAIR_12,
    Kin,
    geometry_of,
    kin_from_sigma,
    select_pair,
    unit_sigma,
)

# Final: mypyc inlines them
N: Final = 6
IX: Final = 0
IY: Final = 1
ITH: Final = 2
IP: Final = 3
IB: Final = 4
IS: Final = 5
_GPS_POS: Final = 0
_GPS_VEL: Final = 1
_HEADING: Final = 2
_DEG: Final = math.pi / 180.0
_TWO_PI: Final = 2.0 * math.pi
_MIN_RADAR_MPS: Final = 0.05  # below this the radar's speed tells little
_MIN_CAL_SAMPLES: Final = 5
_NP: Final = N * (N + 1) // 2  # the packed covariance's length
_SRC: Final = (ITH, IP, IS, IB)  # what the position step reads
_NSRC: Final = 4


def _wrap(a: float) -> float:
    """(-pi, pi], as protocol.geometry.wrap_angle (inlined for the compiled path)."""
    w = math.fmod(a + math.pi, _TWO_PI)
    if w <= 0.0:
        w += _TWO_PI
    return w - math.pi


def _ix(i: i64, j: i64) -> i64:
    """Where P[i][j] is in the packed covariance (the upper triangle, row by row); i64:
    compiled, native arithmetic (an int is tagged and checked at each step)."""
    if i > j:
        i, j = j, i
    return i * (2 * N - 1 - i) // 2 + j


def _full(p: vec[float]) -> list[float]:
    """The packed covariance as a flat row-major N x N."""
    return [p[_ix(i, j)] for i in range(N) for j in range(N)]


def _shear(p: vec[float], i: int, j: int, e: float) -> None:
    """P <- T P T^T with T = I + e E_ij (i != j): row i gains e times row j."""
    if e == 0.0:
        return
    pij = p[_ix(i, j)]
    pjj = p[_ix(j, j)]
    for c in range(N):
        if c != i:
            p[_ix(i, c)] += e * p[_ix(j, c)]
    p[_ix(i, i)] += e * (2.0 * pij + e * pjj)


def _advance_xy(p: vec[float], e: vec[float]) -> None:
    """P <- F P F^T for F = I + E whose only rows are x (e[:4]) and y (e[4:]), over the
    columns _SRC (theta, p, s, b): the position step."""
    ax = vec[float]([0.0] * N)
    ay = vec[float]([0.0] * N)
    # once, unboxed: compiled, each use of the Final tuple builds it afresh
    srcs = vec[i64](_SRC)
    for c in range(N):
        vx = 0.0
        vy = 0.0
        for q in range(_NSRC):
            pk = p[_ix(srcs[q], c)]
            vx += e[q] * pk
            vy += e[_NSRC + q] * pk
        ax[c] = vx
        ay[c] = vy
    exx = 0.0
    exy = 0.0
    eyy = 0.0
    for q in range(_NSRC):
        src = srcs[q]
        exx += e[q] * ax[src]
        exy += e[_NSRC + q] * ax[src]
        eyy += e[_NSRC + q] * ay[src]
    pxx = p[_ix(IX, IX)] + 2.0 * ax[IX] + exx
    pxy = p[_ix(IX, IY)] + ax[IY] + ay[IX] + exy
    pyy = p[_ix(IY, IY)] + 2.0 * ay[IY] + eyy
    for c in range(2, N):
        p[_ix(IX, c)] += ax[c]
        p[_ix(IY, c)] += ay[c]
    p[_ix(IX, IX)] = pxx
    p[_ix(IX, IY)] = pxy
    p[_ix(IY, IY)] = pyy


def _update(
    x: vec[float], p: vec[float], ia: int, a: float, ib: int, b: float, innov: float, r: float
) -> None:
    """The scalar measurement update with H = a e_ia + b e_ib (ib < 0: none), the
    innovation and its variance r."""
    ph = vec[float]([0.0] * N)
    for c in range(N):
        v = a * p[_ix(c, ia)]
        if ib >= 0:
            v += b * p[_ix(c, ib)]
        ph[c] = v
    s = r + a * ph[ia]
    if ib >= 0:
        s += b * ph[ib]
    if s <= 0.0:
        return
    inv = 1.0 / s
    g = innov * inv
    for c in range(N):
        x[c] += ph[c] * g
    k = 0
    for i in range(N):
        ai = ph[i] * inv
        for j in range(i, N):
            p[k] -= ai * ph[j]
            k += 1


def _nis(p: vec[float], i: int, r: float, innov: float) -> float:
    """The innovation of a measurement of state i, in standard deviations."""
    s = r + p[_ix(i, i)]
    return abs(innov) / math.sqrt(s) if s > 0.0 else 0.0


class _Delayed:
    """A measurement valid at `t_valid`; `accepted` is decided once, when first applied."""

    def __init__(self, kind: int, t_valid: float, a: float, b: float) -> None:
        self.kind = kind
        self.t_valid = t_valid
        self.a = a
        self.b = b
        self.accepted: bool | None = None


class _Tick:
    """One control tick's inputs (enough to run it again) and the state after it."""

    def __init__(
        self,
        t: float,
        dt: float,
        gyro: float,
        has_gyro: bool,
        new_gyro: bool,
        twist: tuple[float, float, float],
        prev_twist: tuple[float, float],
        odo: float,
        odo_var: float,
        d_odo: float,
    ) -> None:
        self.t = t
        self.dt = dt
        self.gyro = gyro  # the yaw rate [rad/s]: the last gyro sample, carried along
        self.has_gyro = has_gyro  # False: no gyro at all, the odometry's yaw rate instead
        self.new_gyro = new_gyro  # a new sample this tick
        self.twist = twist  # Upsilon Sigma: body velocity per unit momentum, this tick
        self.prev_twist = prev_twist  # its (x, y) at the last tick
        self.odo = odo  # the tachometers' momentum
        self.odo_var = odo_var
        self.d_odo = d_odo  # its change since the last tick
        self.compass = math.nan
        self.radar = math.nan
        self.still = False
        self.zupt = False  # at rest after the still phase: a new gyro sample measures b
        self.slip = False
        self.calibration: tuple[float, float] | None = None  # (bias, variance) set here
        self.delayed: list[_Delayed] = []
        self.x = vec[float]()
        self.p = vec[float]()


class EkfEstimator:
    """The estimator the autopilot, the simulator and the hardware platform run by default;
    `update` has `SimpleEstimator`'s interface."""

    def __init__(
        self, params: VehicleParams, config: EkfConfig, *, x: float, y: float, theta: float
    ) -> None:
        self.cfg = config
        self.geom = geometry_of(params)
        self._r_w = params.r_w
        # plain floats for the per-tick path
        self._r_gps = config.gps_sigma_m**2
        vs = config.gps_vel_sigma_mps
        self._r_vel = -1.0 if vs is None else vs * vs
        self._r_compass = (config.compass_sigma_deg * _DEG) ** 2
        self._r_heading = (config.gnss_heading_sigma_deg * _DEG) ** 2
        self._r_gyro = (config.gyro_noise_dps * _DEG) ** 2
        self._q_gyro = self._r_gyro / config.gyro_hz  # white rate noise, held per sample
        self._ks2 = config.tacho_scale_sigma**2
        self._ka2 = config.tacho_sigma_rad_s**2
        self._radar_frac = config.radar_sigma_fraction
        self._accel = config.accel_sigma_mps2
        self._q_pos = config.position_walk_m_sqrt_s**2
        self._q_bias = (config.gyro_bias_walk_dps_sqrt_s * _DEG) ** 2
        self._q_scale = config.odometry_scale_walk_sqrt_s**2
        self._still_rad_s = config.still_rad_s
        self._still_persist = config.still_persist_s
        self._history_s = config.history_s
        self._gate = config.gate_sigma
        self._gate_reset = config.gate_reset_count
        self._x = vec[float]([x, y, _wrap(theta), 0.0, 0.0, 1.0])
        p = vec[float]([0.0] * _NP)
        p[_ix(IX, IX)] = p[_ix(IY, IY)] = config.initial_position_sigma_m**2
        p[_ix(ITH, ITH)] = (config.initial_heading_sigma_deg * _DEG) ** 2
        p[_ix(IP, IP)] = 1e-4
        p[_ix(IB, IB)] = (config.gyro_bias_sigma_dps * _DEG) ** 2
        p[_ix(IS, IS)] = config.odometry_scale_sigma**2
        self._p = p  # packed: the upper triangle
        self._e = vec[float]([0.0] * 8)  # the position step's Jacobian rows
        self._hist: list[_Tick] = []
        self._pair = PAIR_12
        self._sigma: tuple[float, float, float] | None = None
        self._t_prev = math.nan
        self._gyro = math.nan  # the last gyro sample
        self._yaw_at_gyro = 0.0  # the odometry's yaw rate then
        self._rate = math.nan  # the yaw rate integrated this tick, bias included
        self._odo_prev = 0.0
        self._twist_prev = (0.0, 0.0)
        self._moving_t = -math.inf  # when a wheel last turned
        self._last_fix = -math.inf
        self._refused = 0  # fixes refused in a row
        self.refused_total = 0
        self.stale_total = 0  # delayed measurements older than the history
        self._tilt = TiltFilter(config.tilt_tau_s)
        self._slip = SlipDetector(config)
        # the still phase: gyro samples' count, sum and sum of squares
        self._calibrating = config.calibration_s > 0.0
        self._cal_s = config.calibration_s
        self._cal_n = 0
        self._cal_sum = 0.0
        self._cal_sq = 0.0
        self._cal_since = math.nan
        self.calibration_spread_dps = math.nan  # the still phase's gyro spread, once done

    @property
    def calibrating(self) -> bool:
        return self._calibrating

    def state(self) -> list[float]:
        """(x, y, theta, p, b, s), a copy."""
        return list(self._x)

    def covariance(self) -> list[float]:
        """The N x N covariance, flat and row-major, a copy."""
        return _full(self._p)

    # --- one tick ---------------------------------------------------------------------------

    def update(self, r: Readings) -> Estimate:
        t = r.t
        dt = 0.0 if math.isnan(self._t_prev) else t - self._t_prev
        self._t_prev = t
        beta = r.beta
        self._pair, raw = select_pair(beta, self._pair, self.geom)
        sigma = unit_sigma(beta, self._pair, self.geom, self._sigma, raw)
        kin = kin_from_sigma(sigma, beta, self.geom)
        self._sigma = kin.sigma
        odo, odo_var = self._odometry(kin, r.phidot)
        ups = kin.upsilon
        sx, sy, st = kin.sigma
        twist = (ups * sx, ups * sy, ups * st)
        new_gyro = r.gyro is not None
        yaw_odo = twist[2] * odo / self._x[IS]
        if r.gyro is not None:
            self._gyro = r.gyro
            self._yaw_at_gyro = yaw_odo
        # between samples the wheels' change of yaw rate carries the held sample along
        rate = self._gyro + (yaw_odo - self._yaw_at_gyro)
        self._rate = rate
        moving = False
        for w in r.phidot:
            if abs(w) > self._still_rad_s:
                moving = True
        if moving:
            self._moving_t = t
        still = not moving and t - self._moving_t >= self._still_persist
        tick = _Tick(
            t,
            dt,
            0.0 if math.isnan(rate) else rate,
            not math.isnan(rate),
            new_gyro,
            twist,
            self._twist_prev,
            odo,
            odo_var,
            odo - self._odo_prev,
        )
        self._odo_prev = odo
        self._twist_prev = (twist[0], twist[1])
        tick.still = still
        if r.compass is not None:
            tick.compass = r.compass
        slip = self._slip
        if r.radar is not None:
            slip.check(t, abs(odo * twist[0] / self._x[IS]), r.radar)
            tick.radar = r.radar
        tick.slip = slip.slip
        if r.tilt is not None:
            self._tilt.update(t, r.tilt)
        if self._calibrating:
            self._calibrate(tick, r.gyro, moving)
        tick.zupt = still and new_gyro and not self._calibrating
        self._process(tick)
        self._store(tick)
        late: list[_Delayed] = []
        if r.gps is not None:
            g = r.gps
            self._last_fix = g.t_valid
            late.append(_Delayed(_GPS_POS, g.t_valid, g.x, g.y))
            if self._r_vel > 0.0:
                late.append(_Delayed(_GPS_VEL, g.t_valid, g.vx, g.vy))
        if r.gnss_heading is not None:
            gh = r.gnss_heading
            late.append(_Delayed(_HEADING, gh.t_valid, gh.heading, 0.0))
        if late:
            self._delay(late)
        return self._estimate(r, kin)

    def _odometry(self, kin: Kin, phidot: tuple[float, float, float, float]) -> tuple[float, float]:
        """The tachometers' momentum (least squares over the four wheels) and its variance."""
        xs = kin.x
        xx = 0.0
        xphi = 0.0
        var = 0.0
        for i in range(4):
            xi, w = xs[i], phidot[i]
            xx += xi * xi
            xphi += xi * w
            a = min(1.0, abs(w))
            var += xi * xi * (self._ks2 * w * w + self._ka2 * a * a + 1e-10)
        k = self._r_w / (kin.upsilon * xx)
        return k * xphi, k * k * var

    def _calibrate(self, tick: _Tick, gyro: float | None, moving: bool) -> None:
        """The still phase: average the gyro while at rest; done after `calibration_s` of it,
        or, when the vehicle moves first, with what it has."""
        if moving:
            self._finish_calibration(tick)
            return
        if not tick.still:
            return
        if math.isnan(self._cal_since):
            self._cal_since = tick.t
        if gyro is not None:
            self._cal_n += 1
            self._cal_sum += gyro
            self._cal_sq += gyro * gyro
        if tick.t - self._cal_since >= self._cal_s:
            self._finish_calibration(tick)

    def _finish_calibration(self, tick: _Tick) -> None:
        self._calibrating = False
        n = self._cal_n
        if n < _MIN_CAL_SAMPLES:
            return  # too short: the prior stays, and later stops teach the bias
        mean = self._cal_sum / n
        var = max(0.0, (self._cal_sq - n * mean * mean) / (n - 1))
        self.calibration_spread_dps = math.sqrt(var) / _DEG
        span = tick.t - self._cal_since
        # the mean's variance, and the bias's walk over the phase (its mean lags the end)
        tick.calibration = (mean, var / n + self._q_bias * span / 3.0)

    def _process(self, k: _Tick) -> None:
        """Run tick `k` on the live state: everything but its delayed measurements."""
        x, p = self._x, self._p
        dt = k.dt
        th0 = x[ITH]
        # 1. heading, speed, bias and scale forward
        db0 = 0.0  # d theta_start / d b, for the position step
        if k.still:
            pass
        elif k.has_gyro:
            x[ITH] = th0 + dt * (k.gyro - x[IB])
            _shear(p, ITH, IB, -dt)
            p[_ix(ITH, ITH)] += self._q_gyro * dt
            db0 = dt
        else:
            x[ITH] = th0 + dt * k.twist[2] * x[IP]
            _shear(p, ITH, IP, dt * k.twist[2])
            p[_ix(ITH, ITH)] += self._q_gyro * dt
        x[ITH] = _wrap(x[ITH])
        tw = k.twist
        ups = math.sqrt(tw[0] * tw[0] + tw[1] * tw[1] + tw[2] * tw[2])
        qa = self._accel / ups if ups > 0.0 else 0.0
        p[_ix(IP, IP)] += qa * qa * dt
        p[_ix(IB, IB)] += self._q_bias * dt
        p[_ix(IS, IS)] += self._q_scale * dt
        cal = k.calibration
        if cal is not None:
            for i in range(N):
                p[_ix(IB, i)] = 0.0
            x[IB] = cal[0]
            p[_ix(IB, IB)] = cal[1]
        # 2. speed: the tachometers, or the radar while the wheels slip
        d_odo = k.d_odo
        if not k.slip:
            _update(x, p, IP, x[IS], IS, x[IP], k.odo - x[IS] * x[IP], k.odo_var)
        else:
            d_odo = 0.0
            if not math.isnan(k.radar):
                lon = tw[0] * x[IP]
                if abs(lon) > _MIN_RADAR_MPS:
                    rr = self._radar_frac * k.radar
                    h = tw[0] if lon > 0.0 else -tw[0]
                    _update(x, p, IP, h, -1, 0.0, k.radar - abs(lon), rr * rr + 1e-4)
        # 3. position: the mid-interval velocity
        th1 = x[ITH]
        c1, s1 = math.cos(th1), math.sin(th1)
        c0, s0 = math.cos(th0), math.sin(th0)
        bx, by = tw[0], tw[1]
        pbx, pby = k.prev_twist
        u1x, u1y = c1 * bx - s1 * by, s1 * bx + c1 * by
        u0x, u0y = c0 * pbx - s0 * pby, s0 * pbx + c0 * pby
        ux, uy = 0.5 * (u0x + u1x), 0.5 * (u0y + u1y)
        sc = x[IS]
        pm = x[IP] - 0.5 * d_odo / sc
        x[IX] += dt * pm * ux
        x[IY] += dt * pm * uy
        ds = dt * 0.5 * d_odo / (sc * sc)
        e = self._e
        # rows x and y over (theta, p, s, b)
        e[0] = -dt * pm * uy
        e[1] = dt * ux
        e[2] = ds * ux
        e[3] = -0.5 * dt * pm * u0y * db0
        e[4] = dt * pm * ux
        e[5] = dt * uy
        e[6] = ds * uy
        e[7] = 0.5 * dt * pm * u0x * db0
        _advance_xy(p, e)
        p[_ix(IX, IX)] += self._q_pos * dt
        p[_ix(IY, IY)] += self._q_pos * dt
        # 4. at rest the gyro reads its bias
        if k.zupt:
            _update(x, p, IB, 1.0, -1, 0.0, k.gyro - x[IB], self._r_gyro)
        # 5. the compass
        if not math.isnan(k.compass):
            _update(x, p, ITH, 1.0, -1, 0.0, _wrap(k.compass - x[ITH]), self._r_compass)
            x[ITH] = _wrap(x[ITH])

    def _store(self, k: _Tick) -> None:
        k.x = self._x[:]
        k.p = self._p[:]
        hist = self._hist
        hist.append(k)
        horizon = k.t - self._history_s
        if len(hist) > 8 and hist[0].t < horizon:
            drop = 0
            while drop < len(hist) - 2 and hist[drop].t < horizon:
                drop += 1
            del hist[:drop]

    # --- delayed measurements ---------------------------------------------------------------

    def _delay(self, late: list[_Delayed]) -> None:
        """Apply each of `late` at its own tick, then run the ticks after the earliest again."""
        hist = self._hist
        last = len(hist) - 1
        first = last
        for m in late:
            j = last
            while j >= 0 and hist[j].t > m.t_valid + 1e-9:
                j -= 1
            if j < 1 and last > 0:
                self.stale_total += 1  # older than the history (the oldest tick is the anchor)
                continue
            j = max(j, 0)
            hist[j].delayed.append(m)
            first = min(first, j)
        if first == last:
            tick = hist[last]
            for m in late:
                if m.accepted is None and m in tick.delayed:
                    self._apply(tick, m)
            tick.x = self._x[:]
            tick.p = self._p[:]
            return
        self._x = hist[first - 1].x[:]
        self._p = hist[first - 1].p[:]
        for i in range(first, last + 1):
            k = hist[i]
            self._process(k)
            for d in k.delayed:
                self._apply(k, d)
            k.x = self._x[:]
            k.p = self._p[:]

    def _apply(self, k: _Tick, m: _Delayed) -> None:
        x, p = self._x, self._p
        if m.kind == _HEADING:
            _update(x, p, ITH, 1.0, -1, 0.0, _wrap(m.a - x[ITH]), self._r_heading)
            x[ITH] = _wrap(x[ITH])
            return
        c, s = math.cos(x[ITH]), math.sin(x[ITH])
        bx, by = k.twist[0], k.twist[1]
        ux, uy = c * bx - s * by, s * bx + c * by
        if m.kind == _GPS_VEL:
            vx, vy = x[IP] * ux, x[IP] * uy
            _update(x, p, IP, ux, ITH, -vy, m.a - vx, self._r_vel)
            c, s = math.cos(x[ITH]), math.sin(x[ITH])
            ux, uy = c * bx - s * by, s * bx + c * by
            _update(x, p, IP, uy, ITH, x[IP] * ux, m.b - x[IP] * uy, self._r_vel)
            return
        # the fix's position, the state moved on by the part of a tick it lags
        tau = max(0.0, m.t_valid - k.t)
        ex = m.a - (x[IX] + tau * x[IP] * ux)
        ey = m.b - (x[IY] + tau * x[IP] * uy)
        r = self._r_gps
        if m.accepted is None:
            ok = _nis(p, IX, r, ex) <= self._gate and _nis(p, IY, r, ey) <= self._gate
            m.accepted = ok
            if ok:
                self._refused = 0
            else:
                self._refused += 1
                self.refused_total += 1
                if self._refused >= self._gate_reset:
                    # the estimate, not the fixes, is off: let the next fix in
                    p[_ix(IX, IX)] += ex * ex
                    p[_ix(IY, IY)] += ey * ey
                    self._refused = 0
        if not m.accepted:
            return
        _update(x, p, IX, 1.0, -1, 0.0, ex, r)
        ey = m.b - (x[IY] + tau * x[IP] * uy)
        _update(x, p, IY, 1.0, -1, 0.0, ey, r)

    # --- the estimate -----------------------------------------------------------------------

    def _estimate(self, r: Readings, kin: Kin) -> Estimate:
        x, p = self._x, self._p
        c, s = math.cos(x[ITH]), math.sin(x[ITH])
        ups = kin.upsilon
        sx, sy, st = kin.sigma
        k = ups * x[IP]
        vx = k * (c * sx - s * sy)
        vy = k * (s * sx + c * sy)
        omega = k * st if math.isnan(self._rate) else self._rate - x[IB]
        a, b, d = p[_ix(IX, IX)], p[_ix(IX, IY)], p[_ix(IY, IY)]
        big = 0.5 * (a + d) + math.sqrt(0.25 * (a - d) ** 2 + b * b)
        slip = self._slip
        # compiled, this is the compiled kinematics' Kin, which the compiled PBC expects
        kin_out: Any = kin
        # positionally, by the tuple's own constructor: a NamedTuple's keywords cost
        # microseconds, its interpreted __new__ most of the rest
        return tuple.__new__(
            Estimate,
            (
                r.t,
                x[IX],
                x[IY],
                x[ITH],
                vx,
                vy,
                omega,
                math.hypot(vx, vy),
                x[IP],
                r.beta,
                r.phidot,
                r.gps_available,
                r.t - self._last_fix,
                x[IB],
                math.sqrt(max(0.0, big)),
                kin_out,
                self._pair,
                self._tilt.value,
                slip.slip,
                slip.radar,
                x[IS],
                self._calibrating,
            ),
        )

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

Plain floats: the state and the covariance's upper triangle (21 floats) are the fields of a
plain class, `_State` (compiled, a native class: unboxed doubles, read and written without an
index's bounds check), its steps unrolled over named entries; the module is compiled with the
simulator's hot path (`vehicle_agent.accel`).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any, Final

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
_SRC: Final = (ITH, IP, IS, IB)  # what the position step reads (its Jacobian rows' columns)
_ZERO_X: Final[tuple[float, ...]] = (0.0,) * N
_ZERO_P: Final[tuple[float, ...]] = (0.0,) * _NP
_COMPACT: Final = 64  # dropped history ticks are removed from the list in batches of this
# the fields passed on as they came (compiled, a NamedTuple's tuple field read by name is
# unboxed into a C struct, then boxed afresh, a new tuple of new floats, wherever it goes on
# as an object: to the kinematics, into the Estimate); read by position instead
_R_BETA: Final = Readings._fields.index("beta")
_R_PHIDOT: Final = Readings._fields.index("phidot")
_R_RADAR: Final = Readings._fields.index("radar")
_KIN_SIGMA: Final = Kin._fields.index("sigma")
# bound once: compiled, `math.hypot` (no native form) is a module look-up per call, and
# `tuple.__new__` a method look-up
_new_tuple: Final[Any] = tuple.__new__
# Any: called with the boxed floats the Estimate keeps, its result kept boxed for it
_hypot: Final[Any] = math.hypot
# a static (compiled, the imported class is a look-up in the module's dictionary per use)
_ESTIMATE: Final[Any] = Estimate

Row = tuple[float, float, float, float, float, float]  # compiled: a C struct, no objects
Row4 = tuple[float, float, float, float]


def _wrap(a: float) -> float:
    """(-pi, pi], as protocol.geometry.wrap_angle: fmod(a + pi, 2 pi) then into (0, 2 pi].

    Within two turns of the range, fmod is the sum itself or one 2 pi off it, both exact
    (Sterbenz), so the same value natively (compiled, math.fmod is a Python call)."""
    v = a + math.pi
    if -_TWO_PI < v < _TWO_PI:
        w = v
    elif _TWO_PI <= v < 2.0 * _TWO_PI:
        w = v - _TWO_PI
    elif -2.0 * _TWO_PI < v <= -_TWO_PI:
        w = v + _TWO_PI
    else:
        w = math.fmod(v, _TWO_PI)
    if w <= 0.0:
        w += _TWO_PI
    return w - math.pi


def _same(a: float, b: float) -> bool:
    """The same float: == but telling 0.0 from -0.0 (sin keeps the sign); never NaN."""
    return a == b and (a != 0.0 or math.copysign(1.0, a) == math.copysign(1.0, b))


def _ix(i: i64, j: i64) -> i64:
    """Where P[i][j] is in the packed covariance (the upper triangle, row by row); i64:
    compiled, native arithmetic (an int is tagged and checked at each step)."""
    if i > j:
        i, j = j, i
    return i * (2 * N - 1 - i) // 2 + j


def _full(p: Sequence[float]) -> list[float]:
    """The packed covariance as a flat row-major N x N."""
    return [p[_ix(i, j)] for i in range(N) for j in range(N)]


class _State:
    """The state (x, y, theta, p, b, s) and its covariance's upper triangle, P[i][j] named
    p + the two states' letters (t for theta): plain floats, which a compiled native class
    keeps unboxed, and reads and writes without the bounds check of an index."""

    def __init__(self, xs: Sequence[float], packed: Sequence[float]) -> None:
        self.x, self.y, self.th, self.p, self.b, self.s = xs
        self.pxx, self.pxy, self.pxt, self.pxp, self.pxb, self.pxs = packed[0:6]
        self.pyy, self.pyt, self.pyp, self.pyb, self.pys = packed[6:11]
        self.ptt, self.ptp, self.ptb, self.pts = packed[11:15]
        self.ppp, self.ppb, self.pps = packed[15:18]
        self.pbb, self.pbs = packed[18:20]
        self.pss = packed[20]

    def state(self) -> list[float]:
        return [self.x, self.y, self.th, self.p, self.b, self.s]

    def packed(self) -> list[float]:
        """The covariance's upper triangle, row by row (where _ix says)."""
        return [
            *(self.pxx, self.pxy, self.pxt, self.pxp, self.pxb, self.pxs),
            *(self.pyy, self.pyt, self.pyp, self.pyb, self.pys),
            *(self.ptt, self.ptp, self.ptb, self.pts),
            *(self.ppp, self.ppb, self.pps),
            *(self.pbb, self.pbs, self.pss),
        ]

    def copy_from(self, o: _State) -> None:
        self.x, self.y, self.th, self.p, self.b, self.s = o.x, o.y, o.th, o.p, o.b, o.s
        self.pxx, self.pxy, self.pxt = o.pxx, o.pxy, o.pxt
        self.pxp, self.pxb, self.pxs = o.pxp, o.pxb, o.pxs
        self.pyy, self.pyt, self.pyp, self.pyb, self.pys = o.pyy, o.pyt, o.pyp, o.pyb, o.pys
        self.ptt, self.ptp, self.ptb, self.pts = o.ptt, o.ptp, o.ptb, o.pts
        self.ppp, self.ppb, self.pps = o.ppp, o.ppb, o.pps
        self.pbb, self.pbs, self.pss = o.pbb, o.pbs, o.pss

    def row(self, i: i64) -> Row:
        """Row (= column) i of the covariance."""
        if i == IX:
            return (self.pxx, self.pxy, self.pxt, self.pxp, self.pxb, self.pxs)
        if i == IY:
            return (self.pxy, self.pyy, self.pyt, self.pyp, self.pyb, self.pys)
        if i == ITH:
            return (self.pxt, self.pyt, self.ptt, self.ptp, self.ptb, self.pts)
        if i == IP:
            return (self.pxp, self.pyp, self.ptp, self.ppp, self.ppb, self.pps)
        if i == IB:
            return (self.pxb, self.pyb, self.ptb, self.ppb, self.pbb, self.pbs)
        return (self.pxs, self.pys, self.pts, self.pps, self.pbs, self.pss)


def _at(r: Row, i: i64) -> float:
    """r[i] (compiled, a fixed-length tuple indexed by a variable is boxed first)."""
    if i == 0:
        return r[0]
    if i == 1:
        return r[1]
    if i == 2:
        return r[2]
    if i == 3:
        return r[3]
    if i == 4:
        return r[4]
    return r[5]


def _shear(st: _State, j: i64, e: float) -> None:
    """P <- T P T^T with T = I + e E_theta,j (j != theta): row theta gains e times row j."""
    if e == 0.0:
        return
    rj = st.row(j)  # row j is not changed below (but its theta entry, read first)
    pij = rj[ITH]
    pjj = _at(rj, j)
    st.pxt += e * rj[IX]
    st.pyt += e * rj[IY]
    st.ptp += e * rj[IP]
    st.ptb += e * rj[IB]
    st.pts += e * rj[IS]
    st.ptt += e * (2.0 * pij + e * pjj)


def _advance_xy(st: _State, ex: Row4, ey: Row4) -> None:
    """P <- F P F^T for F = I + E whose only rows are x (ex) and y (ey), over the columns
    _SRC (theta, p, s, b): the position step. A = E P (its rows ax, ay); then
    F P F^T = P + A + A^T + E P E^T, of which only rows x and y change."""
    t = st.row(ITH)
    q = st.row(IP)
    s = st.row(IS)
    b = st.row(IB)
    e0, e1, e2, e3 = ex
    e4, e5, e6, e7 = ey
    # each summed from 0.0 in _SRC's order, as a loop over it would
    ax0 = 0.0 + e0 * t[0] + e1 * q[0] + e2 * s[0] + e3 * b[0]
    ax1 = 0.0 + e0 * t[1] + e1 * q[1] + e2 * s[1] + e3 * b[1]
    ax2 = 0.0 + e0 * t[2] + e1 * q[2] + e2 * s[2] + e3 * b[2]
    ax3 = 0.0 + e0 * t[3] + e1 * q[3] + e2 * s[3] + e3 * b[3]
    ax4 = 0.0 + e0 * t[4] + e1 * q[4] + e2 * s[4] + e3 * b[4]
    ax5 = 0.0 + e0 * t[5] + e1 * q[5] + e2 * s[5] + e3 * b[5]
    ay0 = 0.0 + e4 * t[0] + e5 * q[0] + e6 * s[0] + e7 * b[0]
    ay1 = 0.0 + e4 * t[1] + e5 * q[1] + e6 * s[1] + e7 * b[1]
    ay2 = 0.0 + e4 * t[2] + e5 * q[2] + e6 * s[2] + e7 * b[2]
    ay3 = 0.0 + e4 * t[3] + e5 * q[3] + e6 * s[3] + e7 * b[3]
    ay4 = 0.0 + e4 * t[4] + e5 * q[4] + e6 * s[4] + e7 * b[4]
    ay5 = 0.0 + e4 * t[5] + e5 * q[5] + e6 * s[5] + e7 * b[5]
    # E P E^T: A's columns _SRC
    exx = 0.0 + e0 * ax2 + e1 * ax3 + e2 * ax5 + e3 * ax4
    exy = 0.0 + e4 * ax2 + e5 * ax3 + e6 * ax5 + e7 * ax4
    eyy = 0.0 + e4 * ay2 + e5 * ay3 + e6 * ay5 + e7 * ay4
    pxx = st.pxx + 2.0 * ax0 + exx
    pxy = st.pxy + ax1 + ay0 + exy
    pyy = st.pyy + 2.0 * ay1 + eyy
    st.pxt += ax2
    st.pyt += ay2
    st.pxp += ax3
    st.pyp += ay3
    st.pxb += ax4
    st.pyb += ay4
    st.pxs += ax5
    st.pys += ay5
    st.pxx = pxx
    st.pxy = pxy
    st.pyy = pyy


def _update(st: _State, ia: i64, a: float, ib: i64, b: float, innov: float, r: float) -> None:
    """The scalar measurement update with H = a e_ia + b e_ib (ib < 0: none), the
    innovation and its variance r."""
    ra = st.row(ia)
    if ib < 0:
        ph = (a * ra[0], a * ra[1], a * ra[2], a * ra[3], a * ra[4], a * ra[5])
        s = r + a * _at(ph, ia)
    else:
        rb = st.row(ib)
        ph = (
            a * ra[0] + b * rb[0],
            a * ra[1] + b * rb[1],
            a * ra[2] + b * rb[2],
            a * ra[3] + b * rb[3],
            a * ra[4] + b * rb[4],
            a * ra[5] + b * rb[5],
        )
        s = r + a * _at(ph, ia) + b * _at(ph, ib)
    if s <= 0.0:
        return
    inv = 1.0 / s
    g = innov * inv
    h0, h1, h2, h3, h4, h5 = ph
    st.x += h0 * g
    st.y += h1 * g
    st.th += h2 * g
    st.p += h3 * g
    st.b += h4 * g
    st.s += h5 * g
    # P <- P - K (P H)^T with K = P H / s: row by row of the upper triangle
    k = h0 * inv
    st.pxx -= k * h0
    st.pxy -= k * h1
    st.pxt -= k * h2
    st.pxp -= k * h3
    st.pxb -= k * h4
    st.pxs -= k * h5
    k = h1 * inv
    st.pyy -= k * h1
    st.pyt -= k * h2
    st.pyp -= k * h3
    st.pyb -= k * h4
    st.pys -= k * h5
    k = h2 * inv
    st.ptt -= k * h2
    st.ptp -= k * h3
    st.ptb -= k * h4
    st.pts -= k * h5
    k = h3 * inv
    st.ppp -= k * h3
    st.ppb -= k * h4
    st.pps -= k * h5
    k = h4 * inv
    st.pbb -= k * h4
    st.pbs -= k * h5
    k = h5 * inv
    st.pss -= k * h5


def _nis(st: _State, i: i64, r: float, innov: float) -> float:
    """The innovation of a measurement of state i, in standard deviations."""
    s = r + _at(st.row(i), i)
    return abs(innov) / math.sqrt(s) if s > 0.0 else 0.0


def _wheel_var(xi: float, w: float, ks2: float, ka2: float) -> float:
    """One wheel's share of the tachometers' momentum variance."""
    a = min(1.0, abs(w))
    return xi * xi * (ks2 * w * w + ka2 * a * a + 1e-10)


class _Delayed:
    """A measurement valid at `t_valid`; `accepted` is decided once, when first applied."""

    def __init__(self, kind: int, t_valid: float, a: float, b: float) -> None:
        self.kind = kind
        self.t_valid = t_valid
        self.a = a
        self.b = b
        self.accepted: bool | None = None


class _Tick:
    """One control tick's inputs (enough to run it again) and the state after it; plain
    floats (compiled, a native class keeps them unboxed). Reused once out of the history."""

    def __init__(self) -> None:
        self.after = _State(_ZERO_X, _ZERO_P)  # the state and covariance after it
        self.start(0.0, 0.0, 0.0, False, False, (0.0, 0.0, 0.0), (0.0, 0.0), 0.0, 0.0, 0.0)

    def start(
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
        """This tick's inputs; the rest as nothing happened."""
        self.t = t
        self.dt = dt
        self.gyro = gyro  # the yaw rate [rad/s]: the last gyro sample, carried along
        self.has_gyro = has_gyro  # False: no gyro at all, the odometry's yaw rate instead
        self.new_gyro = new_gyro  # a new sample this tick
        # Upsilon Sigma: body velocity per unit momentum, this tick, and its (x, y) at the last
        self.bx, self.by, self.bt = twist
        self.pbx, self.pby = prev_twist
        self.odo = odo  # the tachometers' momentum
        self.odo_var = odo_var
        self.d_odo = d_odo  # its change since the last tick
        self.compass = math.nan
        self.radar = math.nan
        self.still = False
        self.zupt = False  # at rest after the still phase: a new gyro sample measures b
        self.slip = False
        self.calibration: tuple[float, float] | None = None  # (bias, variance) set here
        self.delayed: list[_Delayed] | None = None  # made when one is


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
        st = _State((x, y, _wrap(theta), 0.0, 0.0, 1.0), _ZERO_P)
        st.pxx = st.pyy = config.initial_position_sigma_m**2
        st.ptt = (config.initial_heading_sigma_deg * _DEG) ** 2
        st.ppp = 1e-4
        st.pbb = (config.gyro_bias_sigma_dps * _DEG) ** 2
        st.pss = config.odometry_scale_sigma**2
        self._st = st  # the live state
        # the ticks of the history are _hist[_h0:] (the list trimmed in batches)
        self._hist: list[_Tick] = []
        self._h0 = 0
        self._spare: list[_Tick] = []  # ticks out of the history, to be reused
        # the last angle's cosine and sine: the heading a tick ends at is the next one's start
        self._trig_th = math.nan
        self._trig = (1.0, 0.0)
        self._pair = PAIR_12
        self._pair_obj: object = PAIR_12  # boxed once per change, for the Estimate
        self._sigma: tuple[float, float, float] | None = None
        # the last kinematics computed (see _kinematics): the encoders' angles and the pair
        # it started from, the pair and the Kin it gave (None: none yet) and that Kin's sigma
        self._kb0 = self._kb1 = self._kb2 = self._kb3 = math.nan
        self._kpair_in = PAIR_12
        self._kpair = PAIR_12
        self._kin: Kin | None = None
        self._ksig = (0.0, 0.0, 0.0)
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
        self._tilt_value: tuple[float, float] | None = self._tilt.value
        self._slip = SlipDetector(config)
        # the detector's flag and last radar sample (its `slip`, `radar`), kept natively:
        # compiled, each read of an interpreted object's attribute is a dictionary look-up
        self._slip_flag = self._slip.slip
        self._radar: float | None = self._slip.radar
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
        return self._st.state()

    def covariance(self) -> list[float]:
        """The N x N covariance, flat and row-major, a copy."""
        return _full(self._st.packed())

    # --- one tick ---------------------------------------------------------------------------

    def update(self, r: Readings) -> Estimate:
        t = r.t
        dt = 0.0 if math.isnan(self._t_prev) else t - self._t_prev
        self._t_prev = t
        fields: tuple[Any, ...] = r
        kin = self._kinematics(r)
        phidot = r.phidot
        odo, odo_var = self._odometry(kin, phidot)
        ups = kin.upsilon
        sx, sy, sth = self._ksig
        twist = (ups * sx, ups * sy, ups * sth)
        gyro = r.gyro
        new_gyro = gyro is not None
        yaw_odo = twist[2] * odo / self._st.s
        if gyro is not None:
            self._gyro = gyro
            self._yaw_at_gyro = yaw_odo
        # between samples the wheels' change of yaw rate carries the held sample along
        rate = self._gyro + (yaw_odo - self._yaw_at_gyro)
        self._rate = rate
        w0, w1, w2, w3 = phidot
        lim = self._still_rad_s
        moving = abs(w0) > lim or abs(w1) > lim or abs(w2) > lim or abs(w3) > lim
        if moving:
            self._moving_t = t
        still = not moving and t - self._moving_t >= self._still_persist
        spare = self._spare
        tick = spare.pop() if spare else _Tick()
        tick.start(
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
        compass = r.compass
        if compass is not None:
            tick.compass = compass
        radar = r.radar
        if radar is not None:
            self._radar = fields[_R_RADAR]  # the readings' float itself (radar: unboxed)
            self._slip_flag = self._slip.check(t, abs(odo * twist[0] / self._st.s), radar)
            tick.radar = radar
        tick.slip = self._slip_flag
        tilt = r.tilt
        if tilt is not None:
            self._tilt.update(t, tilt)
            # the filter's own (boxed) value: compiled, the returned pair would be boxed anew
            self._tilt_value = self._tilt.value
        if self._calibrating:
            self._calibrate(tick, gyro, moving)
        tick.zupt = still and new_gyro and not self._calibrating
        self._process(tick)
        self._store(tick)
        gps = r.gps
        heading = r.gnss_heading
        if gps is not None or heading is not None:
            late: list[_Delayed] = []
            if gps is not None:
                self._last_fix = gps.t_valid
                late.append(_Delayed(_GPS_POS, gps.t_valid, gps.x, gps.y))
                if self._r_vel > 0.0:
                    late.append(_Delayed(_GPS_VEL, gps.t_valid, gps.vx, gps.vy))
            if heading is not None:
                late.append(_Delayed(_HEADING, heading.t_valid, heading.heading, 0.0))
            self._delay(late)
        return self._estimate(r, kin, ups, sx, sy, sth)

    def _kinematics(self, r: Readings) -> Kin:
        """The wheel pair, sigma (sign-aligned with the last) and Kin at the encoders' angles.

        The encoders are quantised: at rest or on a straight the angles repeat. The pair and
        the unaligned sigma u are functions of the angles and the pair started from; the
        last result is v = +-u, and aligning u with the reference gives v when v . ref > 0
        (negating is exact: (-u) . ref = -(u . ref)). The reference is the last Kin's sigma,
        v itself: then the last pair and Kin stand."""
        b0, b1, b2, b3 = r.beta
        ref = self._sigma  # the last Kin's sigma (None before the first)
        kin = self._kin
        pair = self._pair
        kp = self._kpair_in
        if (
            kin is not None
            and pair[0] == kp[0]
            and pair[1] == kp[1]
            and _same(b0, self._kb0)
            and _same(b1, self._kb1)
            and _same(b2, self._kb2)
            and _same(b3, self._kb3)
        ):
            v0, v1, v2 = self._ksig  # ref's own floats
            if v0 * v0 + v1 * v1 + v2 * v2 > 0.0:  # v . ref, as unit_sigma sums it
                self._set_pair(self._kpair)
                return kin
        fields: tuple[Any, ...] = r
        beta: Sequence[float] = fields[_R_BETA]  # the readings' tuple itself (_R_BETA)
        new_pair, raw = select_pair(beta, pair, self.geom)
        self._set_pair(new_pair)
        sigma = unit_sigma(beta, new_pair, self.geom, ref, raw)
        kin = kin_from_sigma(sigma, beta, self.geom)
        kin_fields: tuple[Any, ...] = kin
        self._sigma = kin_fields[_KIN_SIGMA]
        self._kb0, self._kb1, self._kb2, self._kb3 = b0, b1, b2, b3
        self._kpair_in = pair
        self._kpair = new_pair
        self._kin = kin
        self._ksig = sigma
        return kin

    def _set_pair(self, pair: tuple[int, int]) -> None:
        old = self._pair
        if pair[0] != old[0] or pair[1] != old[1]:
            self._pair = pair
            self._pair_obj = pair

    def _odometry(self, kin: Kin, phidot: tuple[float, float, float, float]) -> tuple[float, float]:
        """The tachometers' momentum (least squares over the four wheels) and its variance;
        summed wheel by wheel from 0.0 (unrolled: compiled, a tuple indexed by a variable
        boxes its items)."""
        x0, x1, x2, x3 = kin.x
        w0, w1, w2, w3 = phidot
        xx = 0.0 + x0 * x0 + x1 * x1 + x2 * x2 + x3 * x3
        xphi = 0.0 + x0 * w0 + x1 * w1 + x2 * w2 + x3 * w3
        ks2, ka2 = self._ks2, self._ka2
        var = (
            0.0
            + _wheel_var(x0, w0, ks2, ka2)
            + _wheel_var(x1, w1, ks2, ka2)
            + _wheel_var(x2, w2, ks2, ka2)
            + _wheel_var(x3, w3, ks2, ka2)
        )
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
        st = self._st
        dt = k.dt
        th0 = st.th
        bx, by, bt = k.bx, k.by, k.bt
        # 1. heading, speed, bias and scale forward
        db0 = 0.0  # d theta_start / d b, for the position step
        if k.still:
            pass
        elif k.has_gyro:
            st.th = th0 + dt * (k.gyro - st.b)
            _shear(st, IB, -dt)
            st.ptt += self._q_gyro * dt
            db0 = dt
        else:
            st.th = th0 + dt * bt * st.p
            _shear(st, IP, dt * bt)
            st.ptt += self._q_gyro * dt
        st.th = _wrap(st.th)
        ups = math.sqrt(bx * bx + by * by + bt * bt)
        qa = self._accel / ups if ups > 0.0 else 0.0
        st.ppp += qa * qa * dt
        st.pbb += self._q_bias * dt
        st.pss += self._q_scale * dt
        cal = k.calibration
        if cal is not None:
            st.pxb = st.pyb = st.ptb = st.ppb = st.pbb = st.pbs = 0.0
            st.b = cal[0]
            st.pbb = cal[1]
        # 2. speed: the tachometers, or the radar while the wheels slip
        d_odo = k.d_odo
        if not k.slip:
            _update(st, IP, st.s, IS, st.p, k.odo - st.s * st.p, k.odo_var)
        else:
            d_odo = 0.0
            if not math.isnan(k.radar):
                lon = bx * st.p
                if abs(lon) > _MIN_RADAR_MPS:
                    rr = self._radar_frac * k.radar
                    h = bx if lon > 0.0 else -bx
                    _update(st, IP, h, -1, 0.0, k.radar - abs(lon), rr * rr + 1e-4)
        # 3. position: the mid-interval velocity
        th1 = st.th
        c0, s0 = self._cos_sin(th0)
        c1, s1 = self._cos_sin(th1)
        pbx, pby = k.pbx, k.pby
        u1x, u1y = c1 * bx - s1 * by, s1 * bx + c1 * by
        u0x, u0y = c0 * pbx - s0 * pby, s0 * pbx + c0 * pby
        ux, uy = 0.5 * (u0x + u1x), 0.5 * (u0y + u1y)
        sc = st.s
        pm = st.p - 0.5 * d_odo / sc
        st.x += dt * pm * ux
        st.y += dt * pm * uy
        ds = dt * 0.5 * d_odo / (sc * sc)
        # rows x and y over (theta, p, s, b)
        _advance_xy(
            st,
            (-dt * pm * uy, dt * ux, ds * ux, -0.5 * dt * pm * u0y * db0),
            (dt * pm * ux, dt * uy, ds * uy, 0.5 * dt * pm * u0x * db0),
        )
        st.pxx += self._q_pos * dt
        st.pyy += self._q_pos * dt
        # 4. at rest the gyro reads its bias
        if k.zupt:
            _update(st, IB, 1.0, -1, 0.0, k.gyro - st.b, self._r_gyro)
        # 5. the compass
        if not math.isnan(k.compass):
            _update(st, ITH, 1.0, -1, 0.0, _wrap(k.compass - st.th), self._r_compass)
            st.th = _wrap(st.th)

    def _cos_sin(self, th: float) -> tuple[float, float]:
        """(cos th, sin th), remembered for the last th (but 0.0, whose sign sin keeps)."""
        if th == self._trig_th and th != 0.0:
            return self._trig
        cs = (math.cos(th), math.sin(th))
        self._trig_th = th
        self._trig = cs
        return cs

    def _store(self, k: _Tick) -> None:
        k.after.copy_from(self._st)
        hist = self._hist
        hist.append(k)
        h0 = self._h0
        horizon = k.t - self._history_s
        if len(hist) - h0 > 8 and hist[h0].t < horizon:
            n = len(hist)
            while h0 < n - 2 and hist[h0].t < horizon:
                h0 += 1
            if h0 >= _COMPACT:
                self._spare.extend(hist[:h0])
                del hist[:h0]
                h0 = 0
            self._h0 = h0

    # --- delayed measurements ---------------------------------------------------------------

    def _delay(self, late: list[_Delayed]) -> None:
        """Apply each of `late` at its own tick, then run the ticks after the earliest again."""
        hist = self._hist
        h0 = self._h0  # the oldest tick, the anchor
        last = len(hist) - 1
        first = last
        for m in late:
            j = last
            while j >= h0 and hist[j].t > m.t_valid + 1e-9:
                j -= 1
            if j < h0 + 1 and last > h0:
                self.stale_total += 1  # older than the history (the oldest tick is the anchor)
                continue
            j = max(j, h0)
            at = hist[j]
            if at.delayed is None:
                at.delayed = [m]
            else:
                at.delayed.append(m)
            first = min(first, j)
        if first == last:
            tick = hist[last]
            for m in late:
                if m.accepted is None and tick.delayed is not None and m in tick.delayed:
                    self._apply(tick, m)
            tick.after.copy_from(self._st)
            return
        self._st.copy_from(hist[first - 1].after)
        for i in range(first, last + 1):
            k = hist[i]
            self._process(k)
            if k.delayed is not None:
                for d in k.delayed:
                    self._apply(k, d)
            k.after.copy_from(self._st)

    def _apply(self, k: _Tick, m: _Delayed) -> None:
        st = self._st
        if m.kind == _HEADING:
            _update(st, ITH, 1.0, -1, 0.0, _wrap(m.a - st.th), self._r_heading)
            st.th = _wrap(st.th)
            return
        c, s = self._cos_sin(st.th)
        bx, by = k.bx, k.by
        ux, uy = c * bx - s * by, s * bx + c * by
        if m.kind == _GPS_VEL:
            vx, vy = st.p * ux, st.p * uy
            _update(st, IP, ux, ITH, -vy, m.a - vx, self._r_vel)
            c, s = self._cos_sin(st.th)
            ux, uy = c * bx - s * by, s * bx + c * by
            _update(st, IP, uy, ITH, st.p * ux, m.b - st.p * uy, self._r_vel)
            return
        # the fix's position, the state moved on by the part of a tick it lags
        tau = max(0.0, m.t_valid - k.t)
        ex = m.a - (st.x + tau * st.p * ux)
        ey = m.b - (st.y + tau * st.p * uy)
        r = self._r_gps
        if m.accepted is None:
            ok = _nis(st, IX, r, ex) <= self._gate and _nis(st, IY, r, ey) <= self._gate
            m.accepted = ok
            if ok:
                self._refused = 0
            else:
                self._refused += 1
                self.refused_total += 1
                if self._refused >= self._gate_reset:
                    # the estimate, not the fixes, is off: let the next fix in
                    st.pxx += ex * ex
                    st.pyy += ey * ey
                    self._refused = 0
        if not m.accepted:
            return
        _update(st, IX, 1.0, -1, 0.0, ex, r)
        ey = m.b - (st.y + tau * st.p * uy)
        _update(st, IY, 1.0, -1, 0.0, ey, r)

    # --- the estimate -----------------------------------------------------------------------

    def _estimate(
        self, r: Readings, kin: Kin, ups: float, sx: float, sy: float, sth: float
    ) -> Estimate:
        """The Estimate; ups and (sx, sy, sth): kin's upsilon and sigma, as floats."""
        st = self._st
        c, s = self._cos_sin(st.th)
        k = ups * st.p
        # boxed once: the Estimate keeps them, and hypot takes them as they are
        vx: object = k * (c * sx - s * sy)
        vy: object = k * (s * sx + c * sy)
        omega = k * sth if math.isnan(self._rate) else self._rate - st.b
        a, b, d = st.pxx, st.pxy, st.pyy
        # math.pow: native when compiled (** on floats is a generic Python power), the same pow
        big = 0.5 * (a + d) + math.sqrt(0.25 * math.pow(a - d, 2.0) + b * b)
        fields: tuple[Any, ...] = r
        t = r.t
        # positionally, by the tuple's own constructor: a NamedTuple's keywords cost
        # microseconds, its interpreted __new__ most of the rest; compiled, this is the
        # compiled kinematics' Kin, which the compiled PBC expects, and the readings' own
        # t, beta and phidot objects
        est: Estimate = _new_tuple(
            _ESTIMATE,
            (
                fields[0],
                st.x,
                st.y,
                st.th,
                vx,
                vy,
                omega,
                _hypot(vx, vy),  # Any: kept as it comes
                st.p,
                fields[_R_BETA],
                fields[_R_PHIDOT],
                r.gps_available,
                t - self._last_fix,
                st.b,
                math.sqrt(max(0.0, big)),
                kin,
                self._pair_obj,
                self._tilt_value,
                self._slip_flag,
                self._radar,
                st.s,
                self._calibrating,
            ),
        )
        return est

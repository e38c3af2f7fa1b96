"""The EKF (vehicle_agent/estimation/ekf.py) on the harsh sensor profile: its covariance steps
against dense algebra, the still phase, the bias and the odometry scale learnt, the GPS
latency compensated, drop-outs bounded, outliers refused, and its consistency: the
normalised estimation error squared (NEES) of pose and bias over seeded closed-loop runs."""

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from bench.cases import circle, line
from protocol import VehicleParams
from vehicle_agent.estimation import EkfConfig, EkfEstimator, ekf
from vehicle_agent.estimation.readings import GpsFix, Readings
from vehicle_agent.model.kinematics import (
    PAIR_12,
    geometry_of,
    kin_from_sigma,
    select_pair,
    unit_sigma,
)
from vehicle_agent.sim.analysis import arc_errors
from vehicle_agent.sim.plant import Loads, Plant, PlantState, motor_masters
from vehicle_agent.sim.sensors import SensorConfig, SensorSuite
from vehicle_agent.sim.simulator import Simulation

P = VehicleParams()
DEG = math.pi / 180.0
N = ekf.N
POSE_BIAS = [0, 1, 2, 4]  # x, y, theta, b in the state (x, y, theta, p, b, s)


# --- the covariance's steps --------------------------------------------------------------

unit = st.floats(-1.0, 1.0, allow_nan=False)


def _spd(entries):
    a = np.array(entries).reshape(N, N)
    return a @ a.T + 0.05 * np.eye(N)


def _pack(m):
    return [float(m[i, j]) for i in range(N) for j in range(i, N)]


def _unpack(p):
    return np.array(ekf._full(p)).reshape(N, N)


@settings(max_examples=200, deadline=None)
@given(
    st.lists(unit, min_size=N * N, max_size=N * N),
    st.integers(0, N - 1),
    st.integers(0, N - 1),
    unit,
    st.lists(unit, min_size=2 * len(ekf._SRC), max_size=2 * len(ekf._SRC)),
    unit,
    unit,
    st.floats(0.01, 2.0),
)
def test_packed_covariance_steps_are_the_dense_algebra(cov, i, j, e, rows, a, b, r):
    m = _spd(cov)
    p = _pack(m)
    if j != ekf.ITH:  # a shear of the heading's row: T P T^T with T = I + e E_theta,j
        t = np.eye(N)
        t[ekf.ITH, j] += e
        q = ekf._State([0.0] * N, p)
        ekf._shear(q, j, e)
        np.testing.assert_allclose(_unpack(q.packed()), t @ m @ t.T, atol=1e-12)
    # the position step: F = I + E with rows x and y over (theta, p, s, b)
    f = np.eye(N)
    n = len(ekf._SRC)
    for k, col in enumerate(ekf._SRC):
        f[0, col] += rows[k]
        f[1, col] += rows[n + k]
    q = ekf._State([0.0] * N, p)
    ekf._advance_xy(q, tuple(rows[:n]), tuple(rows[n:]))
    np.testing.assert_allclose(_unpack(q.packed()), f @ m @ f.T, atol=1e-12)
    # a scalar update with H = a e_i + b e_j
    h = np.zeros(N)
    h[i] += a
    jj = j if j != i else -1
    if jj >= 0:
        h[jj] += b
    q = ekf._State([0.0] * N, p)
    ekf._update(q, i, a, jj, b if jj >= 0 else 0.0, 0.3, r)
    s = h @ m @ h + r
    k = m @ h / s
    np.testing.assert_allclose(q.state(), 0.3 * k, atol=1e-12)
    np.testing.assert_allclose(_unpack(q.packed()), m - np.outer(k, h @ m), atol=1e-12)
    assert q.packed() == [q.row(u)[v] for u in range(N) for v in range(u, N)]


# --- open loop: straight ahead at 2 V --------------------------------------------------------


def _drive(seconds, *, still_s=5.5, volts=2.0, seed=5, cfg=None, est_cfg=None, outages=()):
    """(t, true state, estimate, estimator) per tick, after `still_s` at rest (t < 0)."""
    sensors = SensorConfig(gps_outages=list(outages), **(cfg or {}))
    plant = Plant(P)
    s = plant.settle(PlantState(beta=[0.0] * 4))
    n0 = round(still_s / 0.02)
    suite = SensorSuite(sensors, P, seed=seed, t0=-n0 * 0.02)
    est = EkfEstimator(P, est_cfg or sensors.ekf_config(), x=0.0, y=0.0, theta=0.0)
    m = motor_masters((0.0, 0.0), (0.0, 0.0), P.steer_gain, P.steer_rate_max)
    out = []
    for k in range(-n0, round(seconds / 0.02)):
        t = k * 0.02
        e = est.update(suite.sample(t, s))
        out.append((t, s, e, suite.gyro_bias))
        if k >= 0:
            s = plant.advance(s, 0.02, [volts] * 4, Loads(), m)
    return out, est


def test_the_still_phase_calibrates_the_gyro_bias_before_the_vehicle_moves():
    """5 s at rest: the gyro's mean is the bias, its spread over the 50 samples' count the
    variance, and the estimate says it is calibrating until then."""
    log, est = _drive(0.0, still_s=5.5)
    assert all(e.calibrating for t, _, e, _ in log if t < -0.6)
    assert not log[-1][2].calibrating
    assert est.calibration_spread_dps == pytest.approx(0.2, rel=0.25)
    sd = math.sqrt(est.covariance()[4 * N + 4])
    assert sd == pytest.approx(0.2 * DEG / math.sqrt(50), rel=0.3)
    e, bias = log[-1][2], log[-1][3]
    assert abs(e.gyro_bias - bias) < 3.5 * sd
    # at rest the heading held: the 0.5 deg/s bias was never integrated
    assert abs(e.theta) < math.radians(0.3)


def test_without_a_still_phase_the_bias_is_learnt_on_the_move_within_10_s():
    """Driven off at once: the compass and the fixes' track teach the 0.5 deg/s bias."""
    log, _ = _drive(30.0, still_s=0.0)
    errs = {round(t, 2): abs(e.gyro_bias - b) / DEG for t, _, e, b in log}
    assert errs[0.0] > 0.4  # it did start from nothing
    assert max(v for t, v in errs.items() if t >= 10.0) < 0.05


def test_the_odometry_scale_is_learnt_within_15_s_of_driving():
    log, est = _drive(30.1)
    scale = {round(t, 2): e.odometry_scale for t, _, e, _ in log}
    assert abs(scale[15.0] - 1.01) < 0.001 and abs(scale[30.0] - 1.01) < 0.0005
    sd = math.sqrt(est.covariance()[5 * N + 5])
    assert abs(scale[30.0] - 1.01) < 3 * sd
    # the speed it reports is the true speed, not the tachometers' 1 % more
    speed = [(e.speed, s.kin.upsilon * abs(s.p1) * s.kin.sxy) for t, s, e, _ in log if t > 15]
    ratio = np.mean([a / b for a, b in speed])
    assert ratio == pytest.approx(1.0, abs=0.001)


def test_a_ten_second_drop_out_stays_bounded_and_inside_its_sigma():
    """No fix from 10 to 20 s at about 0.9 m/s: the estimate dead-reckons on the calibrated
    gyro, the compass and the learnt scale, its sigma growing to cover it; once the fixes
    return it is back within a centimetre in a second."""
    log, _ = _drive(30.0, outages=[(10.0, 20.0)])
    err = [(t, math.hypot(e.x - s.x, e.y - s.y), e.position_sigma) for t, s, e, _ in log]
    gap = [(t, d, sd) for t, d, sd in err if 10.0 <= t < 20.0]
    assert max(d for _, d, _ in gap) < 0.02
    assert all(d < 3.0 * sd for _, d, sd in gap)
    assert gap[-1][2] > 2.0 * gap[0][2]  # the sigma said it was dead-reckoning
    assert max(d for t, d, _ in err if t >= 21.0) < 0.01


def test_a_multipath_fix_is_refused_and_a_wrong_start_is_let_in():
    cfg = EkfConfig(calibration_s=0.0, initial_position_sigma_m=0.01)
    zero = (0.0, 0.0, 0.0, 0.0)

    def at(t, x, y):
        return Readings(t, GpsFix(t, x, y, 0.0, 0.0), True, 0.0, 0.0, zero, zero, None, None)

    est = EkfEstimator(P, cfg, x=0.0, y=0.0, theta=0.0)
    for k in range(20):
        est.update(at(0.02 * k, 0.0, 0.0))
    e = est.update(at(0.4, 1.0, 0.0))  # one fix a metre off
    assert abs(e.x) < 1e-3 and est.refused_total == 1
    # started 3 m from where the fixes put it, sure of itself: after the reset count it
    # takes them
    est = EkfEstimator(P, cfg, x=3.0, y=0.0, theta=0.0)
    for k in range(15):
        e = est.update(at(0.1 * k, 0.0, 0.0))
    assert abs(e.x) < 0.05 and est.refused_total == cfg.gate_reset_count


def _bits(v):
    """A Kin (nested tuples of floats) as text: repr tells -0.0 from 0.0."""
    return repr(tuple(_bits(x) for x in v)) if isinstance(v, tuple) else repr(v)


def test_the_kinematics_are_reused_only_for_the_same_angles():
    # repeats, zeros of the other sign, a pair switch (the front pair near parallel) and back
    b = (0.1, 0.0, -0.1, -0.0)
    nb = (0.1, -0.0, -0.1, 0.0)
    crab = (1.2, 1.2, 1.2, 1.2)
    seq = [b, b, b, nb, nb, b, crab, crab, crab, b, b, (0.2, 0.1, 0.0, -0.1), b, b]
    est = EkfEstimator(P, EkfConfig(calibration_s=0.0), x=0.0, y=0.0, theta=0.0)
    g = geometry_of(P)
    pair, ref = PAIR_12, None
    for k, beta in enumerate(seq):
        r = Readings(0.02 * k, None, True, None, None, beta, (0.0,) * 4, None, None)
        e = est.update(r)
        pair, raw = select_pair(beta, pair, g)
        sigma = unit_sigma(beta, pair, g, ref, raw)
        kin = kin_from_sigma(sigma, beta, g)
        ref = kin.sigma
        assert e.pair == pair and _bits(e.kin) == _bits(kin), k


def test_a_dual_antenna_heading_halves_the_heading_error():
    def heading_rms(cfg):
        log, _ = _drive(30.0, cfg=cfg)
        e = [math.remainder(e.theta - s.theta, 2 * math.pi) for t, s, e, _ in log if t > 10]
        return math.degrees(math.sqrt(np.mean(np.square(e))))

    one, two = heading_rms({}), heading_rms({"dual_antenna_sigma_deg": 0.1})
    assert two < 0.7 * one and two < 0.06


def test_ideal_sensors_are_followed_exactly():
    log, _ = _drive(10.0, still_s=0.0, cfg={"profile": "ideal"})
    assert max(math.hypot(e.x - s.x, e.y - s.y) for _, s, e, _ in log) < 1e-3
    assert max(abs(e.theta - s.theta) for _, s, e, _ in log) < 1e-5


# --- closed loop -------------------------------------------------------------------------------


class _OnArrival:
    """The sensors with every fix stamped when it arrives (as a receiver's fixes are when
    their own time is not used): the 0.1 s latency goes uncorrected."""

    def __init__(self, suite):
        self.suite = suite

    def sample(self, t, s):
        r = self.suite.sample(t, s)
        return r if r.gps is None else r._replace(gps=r.gps._replace(t_valid=t))


def _circle_errors(stamp_on_arrival):
    sim = Simulation(circle(3).model_copy(update={"duration_s": 40}))
    if stamp_on_arrival:
        sim.sensors = _OnArrival(sim.sensors)
    res = sim.run()
    er, eh = arc_errors(res, res.legs[0].potential, res.column("t") > 15.0)
    return float(er.mean()), float(np.degrees(eh.mean()))


def test_latency_compensation_removes_the_lag_bias_on_a_circle():
    """A 5 m circle at 1 m/s with the fixes 0.1 s late: applied at their own time, no radial
    or heading bias; applied on arrival, the lag biases both (issue 14 saw +2.8 cm and
    +0.5 deg on the hardware platform)."""
    radial, heading = _circle_errors(False)
    assert abs(radial) < 0.002 and abs(heading) < 0.1
    late_radial, late_heading = _circle_errors(True)
    assert late_radial > 0.02 and late_heading > 0.2


def _nees_run(sc, every=25):
    """(t, NEES of pose and bias) every `every` ticks of a closed-loop run."""
    sim = Simulation(sc)
    est = sim.estimator  # the compiled EKF where it is built
    out = []
    for k in range(sim.n):
        s = sim.state  # the truth at this tick's time, before it is integrated on
        sim.step(k)
        if k % every:
            continue
        x = est.state()
        cov = np.array(est.covariance()).reshape(N, N)[np.ix_(POSE_BIAS, POSE_BIAS)]
        e = np.array(
            [
                x[0] - s.x,
                x[1] - s.y,
                math.remainder(x[2] - s.theta, 2 * math.pi),
                x[4] - sim.sensors.gyro_bias,
            ]
        )
        out.append((k * sim.dt, float(e @ np.linalg.solve(cov, e))))
    return np.array(out)


def _chi2(dof, z):
    """The chi-square quantile at the standard normal's z (Wilson and Hilferty: within 0.1 %
    at these degrees of freedom)."""
    c = 2.0 / (9.0 * dof)
    return dof * (1.0 - c + z * math.sqrt(c)) ** 3


@pytest.mark.parametrize("case", [line, circle])
def test_nees_of_pose_and_bias_is_inside_its_chi_square_interval(case):
    """20 seeded 20 s runs: the NEES averaged over the runs, at every half second after the
    first two, lies on average inside the two-sided 95 % interval of chi-square with
    20 x 4 degrees of freedom over 20; and seldom above it (an over-confident filter)."""
    n, dof = 20, 4
    runs = np.stack([_nees_run(case(s).model_copy(update={"duration_s": 20})) for s in range(n)])
    t = runs[0, :, 0]
    nees = runs[:, t >= 2.0, 1].mean(axis=0)
    lo, hi = _chi2(n * dof, -1.959964) / n, _chi2(n * dof, 1.959964) / n
    print(f"NEES {case.__name__}: {nees.mean():.2f} in [{lo:.2f}, {hi:.2f}]")
    assert lo < nees.mean() < hi, (lo, nees.mean(), hi)
    assert np.mean(nees > hi) < 0.1

"""Simulated sensors (thesis tables 2.2-2.7, harsh by default) and the estimators through
GPS drop-outs and wheel slip (the EKF's own tests are in test_ekf.py)."""

import math
from collections import deque

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from protocol import VehicleParams
from protocol.vehicle import WheelMount
from vehicle_agent.estimation import EkfEstimator, EstimatorConfig, SimpleEstimator
from vehicle_agent.sim.analysis import lane_offsets
from vehicle_agent.sim.plant import Loads, Plant, PlantState, motor_masters
from vehicle_agent.sim.scenario import Scenario
from vehicle_agent.sim.sensors import SensorConfig, SensorSuite
from vehicle_agent.sim.simulator import run_scenario

P = VehicleParams()
# the thesis's own sensors (tables 2.2-2.7: a fibre-optic gyro, an RTK fix 50 ms late, no
# odometry scale error), which the simple estimator was tuned on
THESIS = {
    "gyro_noise_dps": 0.014,
    "gyro_bias_dps": 0.2,
    "odometry_scale": 1.0,
    "gps_latency_s": 0.05,
}


def drive(seconds, volts=2.0, sensors="realistic", outages=(), dt=0.02, seed=5, still_s=0.0, **cfg):
    """2 V straight ahead from rest, after `still_s` at rest (negative times)."""
    plant = Plant(P)
    s = plant.settle(PlantState(beta=[0.0] * 4))
    config = SensorConfig(profile=sensors, gps_outages=list(outages), **cfg)
    n0 = round(still_s / dt)
    suite = SensorSuite(config, P, seed=seed, t0=-n0 * dt)
    m = motor_masters((0.0, 0.0), (0.0, 0.0), P.steer_gain, P.steer_rate_max)
    out = []
    for k in range(-n0, round(seconds / dt)):
        t = k * dt
        out.append((t, s, suite.sample(t, s)))
        if k >= 0:
            s = plant.advance(s, dt, [volts] * 4, Loads(), m)
    return out, suite


def test_gps_rate_noise_and_latency_are_the_rtk_receivers():
    log, _ = drive(30.0)
    fixes = [(t, r.gps) for t, _, r in log if r.gps is not None]
    assert len(fixes) == pytest.approx(300, abs=2)  # 10 Hz
    # each fix is the position 100 ms before its delivery, plus 15 mm noise per axis
    states = {round(t, 6): s for t, s, _ in log}
    errs = []
    for t, g in fixes[2:]:  # (the first, before 0.1 s, have no history to look back on)
        assert g.t_valid == pytest.approx(t - 0.1)
        a, b = states.get(round(t - 0.12, 6)), states.get(round(t - 0.08, 6))
        if a is None or b is None:
            continue
        errs.append(g.y - 0.5 * (a.y + b.y))
    assert np.std(errs) == pytest.approx(0.015, rel=0.15)


def test_a_scenario_sets_any_sensor_figure_and_a_string_is_the_profile():
    harsh = SensorConfig.model_validate("realistic")
    assert harsh == SensorConfig() == SensorConfig.model_validate({"profile": "realistic"})
    assert (harsh.gyro_bias_dps, harsh.gyro_noise_dps, harsh.odometry_scale) == (0.5, 0.2, 1.01)
    assert (harsh.gps_sigma_m, harsh.gps_latency_s, harsh.gps_hz) == (0.015, 0.1, 10.0)
    assert harsh.compass_sigma_deg == 0.5 and harsh.dual_antenna_sigma_deg is None
    some = SensorConfig.model_validate({"gps_latency_s": 0.2, "dual_antenna_sigma_deg": 0.1})
    assert (some.profile, some.gps_latency_s, some.gyro_bias_dps) == ("realistic", 0.2, 0.5)
    assert SensorConfig.model_validate("ideal").ideal
    with pytest.raises(ValueError, match="ideal profile takes no noise figures"):
        SensorConfig.model_validate({"profile": "ideal", "gps_sigma_m": 0.01})
    with pytest.raises(ValueError, match="profile"):
        SensorConfig.model_validate("noisy")
    sc = Scenario.model_validate(
        {
            "duration_s": 1,
            "sensors": {"gyro_bias_dps": 1.0},
            "legs": [{"type": "point", "target": {"x": 1, "y": 0, "theta": 0}}],
        }
    )
    assert sc.sensors.gyro_bias_dps == 1.0 and sc.estimator == "ekf"


def test_dual_antenna_heading_comes_with_the_fix_when_the_receiver_has_two_antennas():
    log, _ = drive(10.0, dual_antenna_sigma_deg=0.2)
    pairs = [(t, r) for t, _, r in log if r.gps is not None]
    assert all(r.gnss_heading is not None for _, r in pairs)
    assert not any(r.gnss_heading is not None for _, _, r in log if r.gps is None)
    states = {round(t, 6): s for t, s, _ in log}
    errs = []
    for _, r in pairs[2:]:
        assert r.gnss_heading.t_valid == r.gps.t_valid
        errs.append(r.gnss_heading.heading - states[round(r.gps.t_valid, 6)].theta)
    assert math.degrees(np.std(errs)) == pytest.approx(0.2, rel=0.2)
    assert all(r.gnss_heading is None for _, _, r in drive(2.0)[0])  # one antenna by default


def test_compass_gyro_encoders_tachometers():
    log, suite = drive(20.0)
    comp = [r.compass - s.theta for _, s, r in log if r.compass is not None]
    assert len(comp) == pytest.approx(400, abs=2)  # 20 Hz
    assert math.degrees(np.std(comp)) == pytest.approx(0.5, rel=0.15)
    gyro = [r.gyro for _, _, r in log if r.gyro is not None]
    assert len(gyro) == pytest.approx(200, abs=2)  # 10 Hz
    assert math.degrees(abs(suite.gyro_bias)) == pytest.approx(0.5, abs=0.01)  # the turn-on bias
    assert math.degrees(np.std(gyro)) == pytest.approx(0.2, rel=0.15)
    # four standard errors of 200 samples of 0.2 deg/s
    assert np.mean(gyro) == pytest.approx(suite.gyro_bias, abs=math.radians(4 * 0.2 / 200**0.5))
    q = math.radians(0.0144)
    for _, _, r in log[::50]:
        assert all(abs(b / q - round(b / q)) < 1e-6 for b in r.beta)  # encoder counts
    # the tachometers read 1 % fast, within their 0.5 % noise per sample
    ratios = [
        w / (x * s.kin.upsilon * s.p1 / P.r_w)
        for _, s, r in log[100:]
        for w, x in zip(r.phidot, s.kin.x, strict=True)
    ]
    assert np.mean(ratios) == pytest.approx(1.01, abs=0.001)
    assert np.std(ratios) == pytest.approx(0.005, rel=0.2)


def test_gps_outage_and_ideal_mode():
    log, _ = drive(5.0, outages=[(1.0, 3.0)])
    assert not any(r.gps is not None for t, _, r in log if 1.0 <= t < 3.0)
    assert any(r.gps is not None for t, _, r in log if t >= 3.0)
    ideal, _ = drive(2.0, sensors="ideal")
    for _, s, r in ideal:
        assert (r.gps.x, r.gps.y, r.compass) == (s.x, s.y, s.theta)


def test_sensors_are_deterministic_given_the_seed():
    a, _ = drive(3.0, seed=1)
    b, _ = drive(3.0, seed=1)
    c, _ = drive(3.0, seed=2)
    assert [r for _, _, r in a] == [r for _, _, r in b]
    assert [r for _, _, r in a] != [r for _, _, r in c]


def _estimator(kind):
    if kind == "ekf":
        return EkfEstimator(P, SensorConfig().ekf_config(), x=0.0, y=0.0, theta=0.0)
    return SimpleEstimator(P, EstimatorConfig(), x=0.0, y=0.0, theta=0.0)


# the simple estimator on the thesis's sensors, the EKF on the harsh ones after its still phase
CASES = {"simple": ({**THESIS}, 0.0), "ekf": ({}, 5.5)}


@pytest.mark.parametrize("kind", ["simple", "ekf"])
def test_estimator_tracks_position_and_learns_the_gyro_bias(kind):
    cfg, still = CASES[kind]
    log, suite = drive(60.0, still_s=still, **cfg)
    est = _estimator(kind)
    errs, herrs = [], []
    for t, s, r in log:
        e = est.update(r)
        if t > 20:
            errs.append(math.hypot(e.x - s.x, e.y - s.y))
            herrs.append(abs(e.theta - s.theta))
    assert np.sqrt(np.mean(np.square(errs))) < 0.01  # better than one 15 mm fix
    assert math.degrees(max(herrs)) < 0.3
    assert e.gyro_bias == pytest.approx(suite.gyro_bias, abs=math.radians(0.05))


def test_a_rectangular_layout_tracks_its_rows():
    """Nothing is hard-wired to the 1 m square: a 1.4 m x 0.8 m vehicle (track 0.8 m) follows
    a row with its wheels in lanes 0.4 m either side."""
    k1 = math.hypot(0.7, 0.4)
    g = math.atan2(0.4, 0.7)
    params = VehicleParams(
        wheels=(
            WheelMount(kappa=k1, gamma=g),
            WheelMount(kappa=k1, gamma=math.pi - g),
            WheelMount(kappa=k1, gamma=math.pi + g),
            WheelMount(kappa=k1, gamma=-g),
        )
    )
    assert params.track == pytest.approx(0.8) and params.wheelbase == pytest.approx(1.4)
    sc = Scenario.model_validate(
        {
            "duration_s": 40,
            "sensors": "realistic",
            "seed": 3,
            "start": {"x": 0, "y": -0.2, "theta": 0.05},
            "legs": [
                {
                    "type": "line",
                    "origin": {"x": 0, "y": 0},
                    "heading": 0,
                    "length": 60,
                    "lane_offsets": [0.4, 0.4, -0.4, -0.4],
                }
            ],
        }
    )
    res = run_scenario(sc, params)
    off = lane_offsets(res, res.legs[0].potential, res.column("t") > 10)
    assert np.sqrt(np.mean(off**2)) < 0.015
    assert abs(res.column("v")[res.column("t") > 10].mean() - 1.0) < 0.02


def _slip_run(kind, blind=False):
    """2 V straight ahead (about 0.9 m/s), the wheels spinning 30 % over the ground from 10 to
    20 s, and no GPS from 8 to 24 s: (t, slip flag, position error) per tick. `blind`: a
    radar never believed."""
    cfg, still = CASES[kind]
    plant = Plant(P)
    s = plant.settle(PlantState(beta=[0.0] * 4))
    n0 = round(still / 0.02)
    sensors = SensorConfig(gps_outages=[(8.0, 24.0)], wheel_slip=[(10.0, 20.0, 0.3)], **cfg)
    suite = SensorSuite(sensors, P, seed=2, t0=-n0 * 0.02)
    never = {"slip_fraction": 100.0} if blind else {}
    if kind == "ekf":
        ekf = sensors.ekf_config().model_copy(update=never)
        est = EkfEstimator(P, ekf, x=0.0, y=0.0, theta=0.0)
    else:
        est = SimpleEstimator(P, EstimatorConfig(**never), x=0.0, y=0.0, theta=0.0)
    m = motor_masters((0.0, 0.0), (0.0, 0.0), P.steer_gain, P.steer_rate_max)
    out = []
    for k in range(-n0, round(24.0 / 0.02)):
        t = k * 0.02
        e = est.update(suite.sample(t, s))
        if k >= 0:
            out.append((t, e.slip, math.hypot(e.x - s.x, e.y - s.y)))
            s = plant.advance(s, 0.02, [2.0] * 4, Loads(), m)
    return out


@pytest.mark.parametrize("kind", ["simple", "ekf"])
def test_radar_against_the_tachometers_flags_wheel_slip_and_keeps_dead_reckoning_honest(kind):
    """Thesis section 2.1.4: the radar is there to detect slip. The flag rises within a
    second of the wheels starting to spin and falls within one of their gripping again;
    believed meanwhile (the odometry scaled to it, or the EKF's speed measured by it), dead
    reckoning through the GPS gap ends several times closer than on the tachometers alone."""
    log = _slip_run(kind)
    flagged = [t for t, slip, _ in log if slip]
    assert flagged and 10.0 < flagged[0] < 11.0 and 20.0 < flagged[-1] < 21.0
    assert not any(slip for t, slip, _ in log if t < 10.0 or t > 21.0)  # no false alarm
    blind = _slip_run(kind, blind=True)
    assert not any(slip for _, slip, _ in blind)
    with_radar, without = log[-1][2], blind[-1][2]
    assert without > 2.0  # 30 % of about 9 m of spinning: the tachometers overstate it
    assert with_radar < without / 4


@settings(max_examples=100, deadline=None)
@given(
    dts=st.lists(st.floats(0.0, 0.05), min_size=1, max_size=300),
    back=st.floats(-0.1, 2.0),
    size=st.sampled_from([1, 2, 7, 256]),
)
def test_the_gps_latency_history_interpolates_as_a_deque_of_samples(dts, back, size):
    """The ring of the last `size` samples reads as the deque it replaced: interpolated
    between the two samples around the time asked for, the oldest before it begins."""
    hist: deque[tuple[float, ...]] = deque(maxlen=size)
    t = 0.0
    rings = [mod._History(size) for mod in _suites()]
    for k, dt in enumerate(dts):
        t += dt
        row = (t, k * 0.1, -k * 0.2, 0.3, -0.4, math.remainder(k * 1.3, 2.0 * math.pi))
        hist.append(row)
        for ring in rings:
            ring.append(*row)
    ask = t - back
    want = hist[0]
    if ask > hist[0][0]:
        for i in range(len(hist) - 1, 0, -1):
            a, b = hist[i - 1], hist[i]
            if a[0] <= ask:
                f = (ask - a[0]) / (b[0] - a[0]) if b[0] > a[0] else 0.0
                want = (ask, *(a[j] + f * (b[j] - a[j]) for j in range(1, 5)))
                want += (a[5] + f * math.remainder(b[5] - a[5], 2.0 * math.pi),)
                break
    for ring in rings:
        assert ring.at(ask) == want


def _suites():
    """The sensor suite's module, pure and compiled (when built)."""
    from vehicle_agent import accel

    return {accel.load("sensor_suite", accelerated=False), accel.load("sensor_suite")}

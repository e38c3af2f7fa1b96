"""Reduced dynamics (5.6), the motor model (5.10), friction, energy and passivity."""

import itertools
import math

import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st

from protocol import VehicleParams
from vehicle_agent.model import kinematics, reduced_dynamics, slope_force
from vehicle_agent.model.dynamics import motor_torques, static_friction_thesis
from vehicle_agent.sim.plant import (
    Loads,
    Plant,
    PlantState,
    linear_masters,
    motor_masters,
    steer_motor,
)

P = VehicleParams()
# trajectory properties cost ~0.1 s an example: a third of the profile's count
SLOW_EXAMPLES = max(20, settings().max_examples // 3)
M_S = P.m_f + 4 * P.m_w + 4 * P.j_w_phi / P.r_w**2
J_R = P.j_f + (P.m_w + P.j_w_phi / P.r_w**2) * sum(w.kappa**2 for w in P.wheels)


@given(
    st.floats(-math.pi, math.pi),
    st.lists(st.floats(-60, 60), min_size=4, max_size=4),
    st.floats(-3, 3),
)
def test_special_case_1_m_s_vdot_is_sum_tau_over_r(b0, tau, theta):
    """(5.7): m_s vdot = sum tau_i / r_w along the wheels' direction."""
    beta = [b0] * 4
    k = kinematics(beta, P)
    p1 = 3.0
    chidot, p1dot, _ = reduced_dynamics([0, 0, theta], p1, beta, tau, [0, 0, 0], P)
    v = math.hypot(chidot[0], chidot[1])
    assert v == pytest.approx(abs(p1) / math.sqrt(M_S))
    assert chidot[2] == pytest.approx(0.0, abs=1e-12)
    direction = math.atan2(chidot[1], chidot[0])
    assert math.remainder(direction - (theta + b0), math.pi) == pytest.approx(0.0, abs=1e-9)
    # vdot along the motion = Upsilon p1dot; sign so that positive torques drive forwards
    sgn = math.copysign(1.0, np.dot(k.x, [1, 1, 1, 1]))
    assert sgn * k.upsilon * p1dot * M_S == pytest.approx(sum(tau) / P.r_w)


@given(st.lists(st.floats(-60, 60), min_size=4, max_size=4))
def test_special_case_2_j_r_omegadot_is_sum_kappa_tau_over_r(tau):
    """(5.9): j_r omegadot = sum kappa_i tau_i / r_w, each wheel's torque signed by its roll."""
    b = [3 * math.pi / 4, -3 * math.pi / 4, -math.pi / 4, math.pi / 4]
    k = kinematics(b, P)
    chidot, p1dot, _phidot = reduced_dynamics([0, 0, 0], 1.0, b, tau, [0, 0, 0], P)
    assert chidot[0] == pytest.approx(0, abs=1e-12) and chidot[1] == pytest.approx(0, abs=1e-12)
    omega_dot = k.sigma[2] * k.upsilon * p1dot
    # each wheel's rolling direction relative to the rotation: sign of X_i / Sigma_theta
    signs = np.sign(np.array(k.x) / k.sigma[2])
    assert J_R * omega_dot == pytest.approx(
        sum(s * w.kappa * t for s, w, t in zip(signs, P.wheels, tau, strict=True)) / P.r_w
    )


def run_plant(volts, beta, seconds, *, friction=True, h=0.01, loads=None):
    loads = loads or Loads()
    plant = Plant(P, static_friction=friction)
    s = plant.settle(PlantState(beta=list(beta)))
    m = motor_masters((beta[0], beta[1]), (beta[0], beta[1]), P.steer_gain, P.steer_rate_max)
    for _ in range(round(seconds / h)):
        s = plant.advance(s, h, volts, loads, m)
    return s


@pytest.mark.parametrize("volts", [1.0, 2.0, 3.0])
def test_straight_line_steady_speed_is_5_11(volts):
    """(5.11) with static friction in steady state: 0 = D1 V - D2 v / r_w - tau_s0."""
    s = run_plant([volts] * 4, [0.0] * 4, 8.0)
    v = s.kin.upsilon * abs(s.p1)
    assert v == pytest.approx(P.r_w * (P.d1 * volts - P.tau_s0) / P.d2, rel=1e-6)


@pytest.mark.parametrize("volts", [1.0, 2.5])
def test_spin_steady_rate_is_5_12(volts):
    """(5.12): 0 = sum kappa_i (D1 V_i - kappa_i D2 omega / r_w - tau_s0)."""
    b = [3 * math.pi / 4, -3 * math.pi / 4, -math.pi / 4, math.pi / 4]
    k = kinematics(b, P)
    # voltages that all drive the same rotation: V_i with the sign of X_i
    v = [math.copysign(volts, x) for x in k.x]
    s = run_plant(v, b, 10.0)
    omega = abs(s.kin.upsilon * s.p1 * s.kin.sigma[2])
    kappa = P.wheels[0].kappa
    assert omega == pytest.approx(P.r_w * (P.d1 * volts - P.tau_s0) / (kappa * P.d2), rel=1e-6)


def test_static_friction_holds_below_breakaway_and_releases_above():
    """Thesis 5.2: at rest the net torque is zero until sum D1 V exceeds 4 tau_s0."""
    v_hold = 0.95 * 4 * P.tau_s0 / P.d1 / 4
    assert run_plant([v_hold] * 4, [0.0] * 4, 2.0).p1 == 0.0
    assert run_plant([1.05 * 4 * P.tau_s0 / P.d1 / 4] * 4, [0.0] * 4, 2.0).p1 > 0.0
    tau = static_friction_thesis([v_hold] * 4, [0.0] * 4, P)
    np.testing.assert_allclose(P.d1 * v_hold - tau, 0.0)  # stuck: net torque zero
    tau = static_friction_thesis([1.0] * 4, [2.0, 2.0, 2.0, 2.0], P)
    np.testing.assert_allclose(tau, P.tau_s0)


def test_slope_force_is_m_g_sin_slope_downhill():
    f = slope_force(math.radians(5), 3 * math.pi / 4, P)
    assert math.hypot(f[0], f[1]) == pytest.approx(227 * 9.81 * math.sin(math.radians(5)))
    assert math.hypot(f[0], f[1]) == pytest.approx(194, abs=1)
    assert math.atan2(f[1], f[0]) == pytest.approx(3 * math.pi / 4)


@settings(max_examples=SLOW_EXAMPLES)
@given(
    st.lists(st.floats(-math.pi, math.pi), min_size=6, max_size=6),
    st.floats(0.5, 20),
    st.booleans(),
)
def test_momentum_is_conserved_while_steering_through_anything(angles, p1, through_singular):
    """No torque, no force: p1^2/2 stays constant while wheels 1 and 2 are steered along any
    path, through their singular set (beta1 = beta2 = pi/2) included; nothing is NaN."""
    params = P.model_copy(update={"d2": 1e-300, "tau_s0": 0.0})
    plant = Plant(params, static_friction=False)
    pts = [
        (angles[0], angles[1]),
        (math.pi / 2, math.pi / 2) if through_singular else (angles[2], angles[3]),
        (angles[4], angles[5]),
    ]
    s = plant.settle(PlantState(p1=p1, beta=[pts[0][0], pts[0][1], 0.0, 0.0]))
    for a, b in itertools.pairwise(pts):
        n = 200
        for k in range(n):
            m0 = (a[0] + (b[0] - a[0]) * k / n, a[1] + (b[1] - a[1]) * k / n)
            m1 = (a[0] + (b[0] - a[0]) * (k + 1) / n, a[1] + (b[1] - a[1]) * (k + 1) / n)
            s = plant.advance(s, 0.01, [0, 0, 0, 0], Loads(), linear_masters(m0, m1, 0.01))
            assert all(
                math.isfinite(v) for v in (s.x, s.y, s.theta, *s.beta, *s.kin.x, s.kin.upsilon)
            )
    assert 0.5 * s.p1**2 == pytest.approx(0.5 * p1**2, rel=1e-9)


# Twist directions (body frame): the sideways crab, and rotation about the midpoint of the left
# side, both on wheel pair (1, 2)'s singular set.
CRAB = (0.0, 1.0, 0.0)
LEFT_PIVOT = (0.5, 0.0, 1.0)


@settings(max_examples=SLOW_EXAMPLES)
@given(
    st.lists(st.floats(-1, 1), min_size=6, max_size=6),
    st.sampled_from([CRAB, LEFT_PIVOT]),
    st.floats(0.5, 20),
)
def test_velocity_is_continuous_through_the_singular_set_with_pair_switching(ends, via, p1):
    """Steered as the controller does (the pair defining the ICR chosen by conditioning, the
    others following), a twist swept through the singular set moves the vehicle without a
    velocity jump and without changing p1."""
    from vehicle_agent.model import choose_pair, steering_for_twist

    t0, t2 = np.array(ends[:3]), np.array(ends[3:])
    path = [t0 + (np.array(via) - t0) * k / 300 for k in range(301)]
    path += [np.array(via) + (t2 - np.array(via)) * k / 300 for k in range(1, 301)]
    # a commanded twist sweeping close to zero turns the wheels arbitrarily fast: keep away
    assume(min(np.linalg.norm(t) for t in path) > 0.3)
    # likewise an ICR sweeping across a wheel flips that wheel by up to pi in an instant
    pos = np.array([w.position for w in P.wheels])
    for t in path:
        wheel_v = np.stack([t[0] - t[2] * pos[:, 1], t[1] + t[2] * pos[:, 0]], axis=1)
        assume(np.linalg.norm(wheel_v, axis=1).min() > 0.05 * np.linalg.norm(t))
    params = P.model_copy(update={"d2": 1e-300, "tau_s0": 0.0})
    plant = Plant(params, static_friction=False)
    beta0 = steering_for_twist(t0, [0.0] * 4, params)
    s = plant.settle(PlantState(p1=p1, beta=list(beta0), pair=choose_pair(beta0, (0, 1), params)))
    prev_v = None
    for twist in path:
        target = steering_for_twist(twist, s.beta, params)
        pair = choose_pair(s.beta, s.pair, params)
        s = s.copy()
        s.pair = pair
        m0 = (s.beta[pair[0]], s.beta[pair[1]])
        s = plant.advance(
            s,
            0.01,
            [0, 0, 0, 0],
            Loads(),
            linear_masters(m0, (target[pair[0]], target[pair[1]]), 0.01),
        )
        v = np.array(s.kin.sigma) * s.kin.upsilon * s.p1
        if prev_v is not None:
            assert np.linalg.norm(v - prev_v) < 0.05 * np.linalg.norm(v) + 1e-9
        prev_v = v
    assert 0.5 * s.p1**2 == pytest.approx(0.5 * p1**2, rel=1e-9)


def test_passivity_dh_dt_equals_y_dot_u():
    """(4.17)/(6.2): with H = p1^2/2 + m g h, dH/dt = phidot . tau (no friction)."""
    params = P
    plant = Plant(params, static_friction=False)
    f = slope_force(math.radians(4), 0.6, params)
    loads = Loads(float(f[0]), float(f[1]), 0.0)
    rng = np.random.default_rng(3)
    s = plant.settle(PlantState(p1=2.0, beta=[0.2, 0.1, 0.0, 0.0]))

    def energy(st):
        height = -math.sin(math.radians(4)) * (st.x * math.cos(0.6) + st.y * math.sin(0.6))
        return 0.5 * st.p1**2 + params.mass * 9.81 * height

    def power(st, volts):
        k = st.kin
        phidot = np.array(k.x) * k.upsilon * st.p1 / params.r_w
        return float(phidot @ motor_torques(volts, phidot, params))

    h = 0.001
    h0 = energy(s)
    supplied = 0.0
    b = (0.2, 0.1)
    for _seg in range(20):
        volts = list(rng.uniform(-2, 2, 4))
        b_next = (b[0] + rng.uniform(-0.3, 0.3), b[1] + rng.uniform(-0.3, 0.3))
        for k in range(100):
            f0, f1 = k / 100, (k + 1) / 100
            m0 = (b[0] + (b_next[0] - b[0]) * f0, b[1] + (b_next[1] - b[1]) * f0)
            m1 = (b[0] + (b_next[0] - b[0]) * f1, b[1] + (b_next[1] - b[1]) * f1)
            p_start = power(s, volts)
            s = plant.advance(s, h, volts, loads, linear_masters(m0, m1, h))
            supplied += 0.5 * h * (p_start + power(s, volts))
        b = b_next
    assert energy(s) - h0 == pytest.approx(supplied, rel=1e-4, abs=1e-3)


def test_steer_motor_closed_form_matches_the_loop():
    """The closed-form rate-limited P loop equals a fine Euler integration of it."""
    for b0, ref in ((0.0, 1.5), (1.0, -0.7), (0.2, 0.25)):
        b, h = b0, 1e-5
        for _ in range(int(0.4 / h)):
            b += h * max(-P.steer_rate_max, min(P.steer_rate_max, P.steer_gain * (ref - b)))
        assert steer_motor(b0, ref, 0.4, P.steer_gain, P.steer_rate_max) == pytest.approx(
            b, abs=1e-4
        )


def test_rk4_integration_error_below_a_millimetre_over_60_s():
    """Random steering and voltages, static friction on: the default step (10 ms) against one
    eight times finer."""
    rng = np.random.default_rng(11)
    rows = []
    b = np.array([0.0, 0.0])
    for k in range(61):
        rows.append((float(k), list(rng.uniform(-1.5, 3.8, 4)), b.copy()))
        b = b + rng.uniform(-0.6, 0.6, 2)

    def run(h):
        plant = Plant(P, static_friction=True)
        s = plant.settle(PlantState(beta=[0.0, 0.0, 0.0, 0.0]))
        travelled = 0.0
        stops = 0
        for (t0, volts, ba), (t1, _, bb) in itertools.pairwise(rows):
            n = round((t1 - t0) / h)
            for j in range(n):
                m0 = tuple(ba + (bb - ba) * j / n)
                m1 = tuple(ba + (bb - ba) * (j + 1) / n)
                prev = s
                s = plant.advance(s, h, volts, Loads(), linear_masters(m0, m1, h))
                travelled += math.hypot(s.x - prev.x, s.y - prev.y)
                stops += s.p1 == 0.0 and prev.p1 != 0.0
        return s, travelled, stops

    (a, dist, stops), (b_, _, _) = run(0.01), run(0.00125)
    assert math.hypot(a.x - b_.x, a.y - b_.y) < 1e-3
    assert abs(a.theta - b_.theta) < 1e-3
    assert dist > 5 and stops >= 3  # it went somewhere, and friction stopped it on the way

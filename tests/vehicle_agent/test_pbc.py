"""The controller's laws against the thesis's equations (7.2-7.17, 7.5.3), written here in
numpy from the thesis's matrices, independently of the controller's float code."""

import math

import numpy as np
import pytest
from hypothesis import assume, given
from hypothesis import strategies as st

from protocol import (
    ControllerSettings,
    LinePotential,
    Point2D,
    PointPotential,
    Pose2D,
    VehicleParams,
)
from vehicle_agent.control import ControllerState, Measured, pbc_step, steering_references
from vehicle_agent.control.pbc import alignment, feasible_references, pbc_row_step
from vehicle_agent.estimation.rows import shifted
from vehicle_agent.model import c1_matrix, c2_matrix, icr_steering, kinematics, sigma_thesis

P = VehicleParams(voltage_max=1e6)  # no saturation unless a test asks for it
ang = st.floats(-math.pi, math.pi)


def rot(theta):
    c, s = math.cos(theta), math.sin(theta)
    return np.array([[c, s, 0], [-s, c, 0], [0, 0, 1]])


def measured(x, y, th, beta, phidot, speed=0.0):
    return Measured(x, y, th, speed, tuple(beta), tuple(phidot))


@given(ang, ang, ang, st.floats(-5, 5), st.floats(-5, 5), st.floats(-4, 4))
def test_energy_shaping_is_7_4_with_the_power_minimising_distribution(b1, b2, th, x, y, p1):
    """tau_es = -X r_w Sigma^T R g / (Sigma^T C2^T X), X = C2 Sigma, with the thesis's Sigma."""
    s_th = sigma_thesis(b1, b2, P)
    assume(np.linalg.norm(s_th) > 1e-2)
    beta = icr_steering(b1, b2, P)
    k = kinematics(beta, P)
    phidot = np.array(k.x) * k.upsilon * p1 / P.r_w
    pot = PointPotential(target=Pose2D(x=1.0, y=-2.0, theta=0.5), kp=(160, 80, 80))
    settings = ControllerSettings(kd=8.0)
    cmd, _ = pbc_step(
        measured(x, y, th, beta, phidot),
        pot,
        settings,
        ControllerState(kd=8.0, sigma=k.sigma),
        P,
        0.02,
    )
    g = np.array(cmd.grad)
    c2 = c2_matrix(beta, P)
    X = c2 @ s_th
    tau_es = -X * P.r_w * (s_th @ rot(th) @ g) / (s_th @ c2.T @ X)
    tau_di = -8.0 * phidot
    np.testing.assert_allclose(cmd.tau, tau_es + tau_di, rtol=1e-8, atol=1e-8)
    # (7.2): the shaping torques apply exactly the potential's force along the motion
    ups = 1 / math.sqrt(
        s_th @ (np.diag([227, 227, 95 + 40 * 0.5]) + P.j_w_phi / P.r_w**2 * c2.T @ c2) @ s_th
    )
    assert ups * s_th @ c2.T @ tau_es / P.r_w == pytest.approx(
        -ups * s_th @ rot(th) @ g, rel=1e-8, abs=1e-8
    )
    # the voltage trick: V = (tau + D2 phidot) / D1
    np.testing.assert_allclose(
        cmd.volts, (tau_es + tau_di + P.d2 * phidot) / P.d1, rtol=1e-8, atol=1e-8
    )


@given(ang, ang, st.lists(st.floats(-1, 1), min_size=4, max_size=4))
def test_x_c2_sigma_minimises_the_armature_loss_7_10(b1, b2, other):
    s = sigma_thesis(b1, b2, P)
    assume(np.linalg.norm(s) > 1e-2)
    c2 = c2_matrix(icr_steering(b1, b2, P), P)
    X = c2 @ s
    Y = X + np.array(other)
    assume(abs(s @ c2.T @ Y) > 1e-3)
    assert (X @ X) / (s @ c2.T @ X) ** 2 <= (Y @ Y) / (s @ c2.T @ Y) ** 2 + 1e-12


@given(
    st.floats(-500, 500),
    st.floats(-500, 500),
    st.floats(-500, 500),
    ang,
    st.lists(ang, min_size=4, max_size=4),
)
def test_steering_references_put_the_gradient_in_the_allowed_motion_7_11(gx, gy, gt, th, now):
    """(7.11): with beta_ref from (7.13), C1(beta) R g = 0 for every wheel: Sigma is along R g."""
    assume(math.hypot(gx, gy) + abs(gt) > 1e-3)
    g = np.array([gx, gy, gt])
    beta = steering_references(g, th, now, P)
    np.testing.assert_allclose(
        c1_matrix(beta, P) @ rot(th) @ g, 0.0, atol=1e-9 * (1 + np.abs(g).max())
    )
    # each reference is the nearest, modulo pi, to the wheel's present angle
    assert all(abs(b - n) <= math.pi / 2 + 1e-12 for b, n in zip(beta, now, strict=True))


def test_references_hold_when_there_is_no_gradient():
    now = (0.3, -0.2, 0.1, 0.4)
    assert steering_references((0.0, 0.0, 0.0), 1.0, now, P) == now


def test_integral_action_7_16_7_17_with_anti_windup():
    beta = [0.0] * 4
    k = kinematics(beta, P)
    pot = PointPotential(target=Pose2D(x=1.0, y=0.0, theta=0.0), kp=(160, 160, 160))
    s = ControllerSettings(kd=8.0, ki=0.5, integral_p1_bound=1.0, integral_force_bound=1e9)
    state = ControllerState(kd=8.0, sigma=k.sigma)
    fast = np.array(k.x) * k.upsilon * 3.0 / P.r_w  # |p1| = 3 > bound: integral stays off
    _, st1 = pbc_step(measured(0, 0, 0, beta, fast), pot, s, state, P, 0.02)
    assert not st1.integral_on and st1.p_i == 0.0
    slow = np.array(k.x) * k.upsilon * 0.5 / P.r_w
    cmd, st2 = pbc_step(measured(0, 0, 0, beta, slow), pot, s, st1, P, 0.02)
    assert st2.integral_on
    # p_I' = -Upsilon Sigma^T R g
    g = np.array(cmd.grad)
    assert st2.p_i == pytest.approx(0.02 * -k.upsilon * np.dot(k.sigma, g))
    # tau_I = -k_d k_I (Upsilon X / r_w)(p1 - p_I) on top of shaping and damping
    base, _ = pbc_step(
        measured(0, 0, 0, beta, slow), pot, ControllerSettings(kd=8.0), state, P, 0.02
    )
    tau_i = -8.0 * 0.5 * k.upsilon * np.array(k.x) / P.r_w * (0.5 - st2.p_i)
    np.testing.assert_allclose(np.array(cmd.tau) - np.array(base.tau), tau_i, rtol=1e-6, atol=1e-9)
    # latched: it stays on when the vehicle speeds up again
    _, st3 = pbc_step(measured(0, 0, 0, beta, fast), pot, s, st2, P, 0.02)
    assert st3.integral_on


def test_adaptive_damping_7_5_3():
    beta = [0.0] * 4
    k = kinematics(beta, P)
    line = LinePotential(origin=Point2D(x=0, y=0), heading=0.0, length=50)
    s = ControllerSettings(kd=10.0, v_ref=1.0, td=0.2, kd_min=8.0)
    st0 = ControllerState(kd=10.0, sigma=k.sigma)
    _, st1 = pbc_step(measured(0, 0, 0, beta, [0] * 4, speed=1.5), line, s, st0, P, 0.02)
    assert st1.kd == pytest.approx(10.0 + 0.02 * (1.5 - 1.0) / 0.2)
    _, st2 = pbc_step(
        measured(0, 0, 0, beta, [0] * 4, speed=0.0),
        line,
        s,
        ControllerState(kd=8.01, sigma=k.sigma),
        P,
        0.02,
    )
    assert st2.kd == 8.0  # saturated at kd_min


def test_voltages_saturate():
    beta = [0.0] * 4
    k = kinematics(beta, P)
    far = PointPotential(target=Pose2D(x=100.0, y=0.0, theta=0.0), kp=(1600, 1600, 1600))
    params = VehicleParams()
    cmd, _ = pbc_step(
        measured(0, 0, 0, beta, [0] * 4),
        far,
        ControllerSettings(),
        ControllerState(kd=8.0, sigma=k.sigma),
        params,
        0.02,
    )
    assert max(abs(v) for v in cmd.volts) == pytest.approx(params.voltage_max)


def test_controller_is_pure():
    """The same inputs give the same command and next state whatever was computed in between
    (no hidden state), and the inputs are left as they were."""
    beta = (0.1, 0.1, 0.1, 0.1)
    pot = PointPotential(target=Pose2D(x=3.0, y=1.0, theta=0.2))
    settings = ControllerSettings(ki=0.1)
    st0 = ControllerState(kd=8.0)
    m = measured(0, 0, 0, beta, [1, 1, 1, 1], 0.2)
    kept = (m, pot.model_dump(), settings.model_dump(), st0, P.model_dump())
    a = pbc_step(m, pot, settings, st0, P, 0.02)
    # a run of other steps, each fed the state the last one returned
    other = PointPotential(target=Pose2D(x=-5.0, y=4.0, theta=-1.0))
    st = st0
    for k in range(50):
        _, st = pbc_step(
            measured(0.1 * k, 0, 0.3, beta, (2,) * 4, 0.5), other, settings, st, P, 0.02
        )
    assert st != st0  # the other steps did move the controller's state
    b = pbc_step(m, pot, settings, st0, P, 0.02)
    assert a == b
    assert pbc_step(measured(1, 0, 0, beta, [1, 1, 1, 1], 0.2), pot, settings, st0, P, 0.02) != a
    assert (m, pot.model_dump(), settings.model_dump(), st0, P.model_dump()) == kept


@given(ang, ang, ang, st.floats(0.0, 0.35), ang, st.floats(-3, 3))
def test_gravity_feed_forward_cancels_the_slope_in_5_6(b1, b2, th, slope, downhill, p1):
    """With the tilt the sensor reads on a slope, tau_g makes (5.6)'s p1dot what it is on the
    flat: Upsilon Sigma^T C2^T tau_g / r_w = -Upsilon Sigma^T R F_slope, any steering, any
    heading."""
    from vehicle_agent.model.dynamics import reduced_dynamics, slope_force
    from vehicle_agent.sim.sensors import SensorConfig, SensorSuite

    assume(np.linalg.norm(sigma_thesis(b1, b2, P)) > 1e-2)
    beta = icr_steering(b1, b2, P)
    k = kinematics(beta, P)
    phidot = np.array(k.x) * k.upsilon * p1 / P.r_w
    suite = SensorSuite(SensorConfig(profile="ideal"), P, seed=0, slope=(slope, downhill))
    tilt = suite.tilt_at(th)
    pot = PointPotential(target=Pose2D(x=1.0, y=-2.0, theta=0.5), kp=(160, 80, 80))
    state = ControllerState(kd=8.0, sigma=k.sigma)
    m = Measured(0.3, 0.4, th, 0.0, tuple(beta), tuple(phidot))
    with_g, _ = pbc_step(
        m._replace(tilt=tilt),
        pot,
        ControllerSettings(kd=8.0, gravity_compensation=1.0),
        state,
        P,
        0.02,
    )
    without, _ = pbc_step(m, pot, ControllerSettings(kd=8.0), state, P, 0.02)
    tau_g = np.array(with_g.tau) - np.array(without.tau)
    f = slope_force(slope, downhill, P)
    _, p1dot, _ = reduced_dynamics((0.3, 0.4, th), p1, beta, tau_g, f, P, sigma_ref=k.sigma)
    assert p1dot == pytest.approx(0.0, abs=1e-8 * (1 + np.linalg.norm(f)))
    # along the same power-minimising distribution X = C2 Sigma
    x = np.array(k.x)
    assert np.allclose(tau_g, x * (tau_g @ x) / (x @ x), atol=1e-9)
    # and none at all without a tilt sensor
    blind, _ = pbc_step(
        m, pot, ControllerSettings(kd=8.0, gravity_compensation=1.0), state, P, 0.02
    )
    assert blind.tau == without.tau


# --- the project's additions (README / docs/controller.md) -------------------------------------


def test_integral_action_waits_for_the_whole_pull_whatever_the_wheels_angles():
    """From rest with the wheels straight and the target 15 m to the side, |p1| = 0 and the
    pull along the motion is nil, but the whole pull is max_pull: integral action stays off
    (it wound up from t = 0, issue 14); 10 cm from the target it starts."""
    beta = [0.0] * 4
    k = kinematics(beta, P)
    s = ControllerSettings(kd=8.0, ki=0.1, integral_force_bound=400.0)
    state = ControllerState(kd=8.0, sigma=k.sigma)
    far = PointPotential(target=Pose2D(x=0.0, y=15.0, theta=0.0), kp=(1600,) * 3, max_pull=1000)
    cmd, st1 = pbc_step(measured(0, 0, 0, beta, [0] * 4), far, s, state, P, 0.02)
    assert abs(np.dot(k.sigma, rot(0.0) @ np.array(cmd.grad))) < 1.0  # across the pull
    assert not st1.integral_on and st1.p_i == 0.0
    near = far.model_copy(update={"target": Pose2D(x=0.0, y=0.1, theta=0.0)})
    _, st2 = pbc_step(measured(0, 0, 0, beta, [0] * 4), near, s, state, P, 0.02)
    assert st2.integral_on


def test_the_integral_force_is_held_within_its_bound():
    """A vehicle held in place (static friction, a stone) cannot wind the integral up beyond
    the force it is meant to cancel: kd kI Upsilon |X|^2 |p_I| / r_w^2 <= integral_force_bound."""
    beta = [0.3] * 4
    k = kinematics(beta, P)
    x = np.array(k.x)
    pot = PointPotential(target=Pose2D(x=0.1, y=0.0, theta=0.0), kp=(1600,) * 3)
    s = ControllerSettings(kd=8.0, ki=2.0, integral_force_bound=300.0)
    state = ControllerState(kd=8.0, sigma=k.sigma)
    for _ in range(2000):
        _, state = pbc_step(measured(0, 0, 0, beta, [0] * 4), pot, s, state, P, 0.02)
    force = 8.0 * 2.0 * k.upsilon * (x @ x) * abs(state.p_i) / P.r_w**2
    assert force == pytest.approx(300.0)


LEAD = P.steer_rate_max / P.steer_gain


@given(ang, ang, st.floats(-2000, 2000), st.floats(-2000, 2000), st.floats(-2000, 2000), ang)
def test_feasible_references_are_one_icr_that_every_wheel_can_reach(b1, b2, gx, gy, gt, th):
    """Every reference within steer_rate_max / steer_gain of its wheel (no steering loop is
    asked for more than its rate limit), the four on one ICR (the C1 rows share a null
    vector), on the way to (7.13)'s configuration; and (7.13) itself once within reach."""
    assume(np.linalg.norm(sigma_thesis(b1, b2, P)) > 1e-2)
    beta = icr_steering(b1, b2, P)
    k = kinematics(beta, P)
    g = np.array([gx, gy, gt])
    assume(np.linalg.norm(g) > 1.0)
    refs, err, branch = feasible_references(g, th, beta, k.sigma, 0.0, P)
    step = np.abs(np.array(refs) - beta)
    assert step.max() <= LEAD + 1e-12
    assert branch in (-1.0, 1.0)
    goal = np.array(steering_references(g, th, beta, P))
    assert err == pytest.approx(np.abs(goal - beta).max(), abs=1e-9)
    if err <= LEAD:
        np.testing.assert_allclose(refs, goal, atol=1e-12)
        return
    _, sv, vt = np.linalg.svd(c1_matrix(refs, P))
    if step.max() < LEAD * (1 - 1e-9):  # not a wheel next to the ICR turning at its limit
        assert sv[-1] < 1e-6
        # the twist the references make is nearer (7.13)'s than the present one
        u = rot(th) @ g / np.linalg.norm(g)
        assert abs(vt[-1] @ u) >= abs(np.dot(k.sigma, u)) - 1e-9


@pytest.mark.parametrize(("dot", "held"), [(-0.1, 1.0), (-0.3, -1.0), (0.5, 1.0)])
def test_the_steering_branch_keeps_its_sense_until_the_other_is_clearly_nearer(dot, held):
    """With the wheels straight (Sigma = x) and the pull turned just past the perpendicular,
    the configuration goes on towards the branch it was heading for; further past, it flips."""
    beta = [0.0] * 4
    g = (dot, math.sqrt(1 - dot * dot), 0.0)
    _, _, branch = feasible_references(g, 0.0, beta, (1.0, 0.0, 0.0), 1.0, P)
    assert branch == held
    _, _, fresh = feasible_references(g, 0.0, beta, (1.0, 0.0, 0.0), 0.0, P)
    assert fresh == math.copysign(1.0, dot)  # no branch yet: the nearest


@given(ang, ang, ang, st.floats(0.1, 1.5))
def test_aligned_propulsion_scales_the_energy_shaping_by_the_alignment(b1, b2, th, angle):
    """tau_es times max(0, (cos phi - cos a) / (1 - cos a)), phi the angle between Sigma and
    R g: all of (7.4) when the wheels are on (7.13), none while they are a or more off it."""
    assume(np.linalg.norm(sigma_thesis(b1, b2, P)) > 1e-2)
    beta = icr_steering(b1, b2, P)
    k = kinematics(beta, P)
    pot = PointPotential(target=Pose2D(x=1.0, y=-2.0, theta=0.5), kp=(160, 80, 80))
    m = measured(0.3, 0.4, th, beta, [0.0] * 4)
    state = ControllerState(kd=8.0, sigma=k.sigma)
    thesis, _ = pbc_step(m, pot, ControllerSettings(kd=8.0), state, P, 0.02)
    on = ControllerSettings(kd=8.0, aligned_propulsion=True, align_angle=angle)
    cmd, _ = pbc_step(m, pot, on, state, P, 0.02)
    g = rot(th) @ np.array(thesis.grad)
    cos_phi = abs(np.dot(k.sigma, g)) / np.linalg.norm(g)
    share = max(0.0, (cos_phi - math.cos(angle)) / (1 - math.cos(angle)))
    np.testing.assert_allclose(cmd.tau, share * np.array(thesis.tau), rtol=1e-9, atol=1e-9)
    assert alignment(float(np.dot(k.sigma, g)), *thesis.grad, angle) == pytest.approx(share)


@given(ang, st.floats(-0.3, 0.3), st.floats(-2, 2), st.floats(-2, 2), ang)
def test_the_row_step_is_the_step_on_the_shifted_line(h, shift, x, y, th):
    """`pbc_row_step` gives what `pbc_step` gives on `rows.shifted(line, shift)`, bit for bit,
    shift after shift on the same line (the term is moved, not rebuilt)."""
    line = LinePotential(origin=Point2D(x=0.5, y=-1.0), heading=h, length=30, stop_at_end=True)
    s = ControllerSettings(kd=8.0, feasible_steering=True)
    beta = (0.1, -0.2, 0.3, 0.05)
    m = measured(x, y, th, beta, [0.5, 0.4, 0.6, 0.5], speed=0.3)
    state = ControllerState(kd=8.0)
    for d in (shift, -shift, 0.0, shift):
        assert pbc_row_step(m, line, d, s, state, P, 0.02) == pbc_step(
            m, shifted(line, d), s, state, P, 0.02
        )


def test_a_row_step_without_a_finite_line_is_refused():
    line = LinePotential(origin=Point2D(x=0.0, y=0.0), heading=0.0, length=30)
    m = measured(0, 0, 0, [0.0] * 4, [0.0] * 4)
    with pytest.raises(ValueError):
        pbc_row_step(
            m, line, math.nan, ControllerSettings(kd=8.0), ControllerState(kd=8.0), P, 0.02
        )

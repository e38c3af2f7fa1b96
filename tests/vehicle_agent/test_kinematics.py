"""Kinematics against the thesis (chapter 3, chapter 5 steps 2-3, special cases 1 and 2)."""

import math

import numpy as np
import pytest
from hypothesis import assume, given
from hypothesis import strategies as st

from protocol import VehicleParams
from protocol.vehicle import WheelMount
from vehicle_agent import accel
from vehicle_agent.model import (
    PAIR_12,
    PAIR_14,
    c1_matrix,
    c2_matrix,
    choose_pair,
    icr_steering,
    kinematics,
    mbar_matrix,
    pair_conditioning,
    sigma_thesis,
    steering_for_twist,
)
from vehicle_agent.model.kinematics import geometry_of, icr_config

P = VehicleParams()
ang = st.floats(-math.pi, math.pi)


@st.composite
def layouts(draw):
    gam = sorted(draw(st.lists(st.floats(0, 2 * math.pi), min_size=4, max_size=4, unique=True)))
    assume(min(np.diff(gam)) > 0.4 and gam[0] + 2 * math.pi - gam[-1] > 0.4)
    return VehicleParams(
        wheels=tuple(WheelMount(kappa=draw(st.floats(0.3, 1.5)), gamma=g) for g in gam)
    )


def rot(theta):
    c, s = math.cos(theta), math.sin(theta)
    return np.array([[c, s, 0], [-s, c, 0], [0, 0, 1]])


@given(ang, ang)
def test_sigma_of_pair_12_is_the_thesis_sigma(b1, b2):
    s = sigma_thesis(b1, b2, P)
    assume(np.linalg.norm(s) > 1e-6)
    k = kinematics(icr_steering(b1, b2, P), P)
    np.testing.assert_allclose(np.abs(np.dot(k.sigma, s / np.linalg.norm(s))), 1.0, atol=1e-9)
    np.testing.assert_allclose(
        c1_matrix([b1, b2, 0, 0], P)[:2] @ s, 0.0, atol=1e-12
    )  # spans ker C1 (5.4)


@given(ang, ang)
def test_icr_steering_is_thesis_3_2_and_3_3_on_the_square(b1, b2):
    den = math.sin(b1 - b2) + math.cos(b1) * math.cos(b2)
    assume(abs(den) > 1e-3 and abs(math.cos(b1)) > 1e-3 and abs(math.cos(b2)) > 1e-3)
    assume(np.linalg.norm(sigma_thesis(b1, b2, P)) > 1e-3)
    b = icr_steering(b1, b2, P)
    b3 = math.atan(math.cos(b1) * math.sin(b2) / den)
    b4 = math.atan(math.sin(b1) * math.cos(b2) / den)
    assert math.remainder(b[2] - b3, math.pi) == pytest.approx(0.0, abs=1e-9)
    assert math.remainder(b[3] - b4, math.pi) == pytest.approx(0.0, abs=1e-9)


@given(layouts(), ang, ang, ang, st.floats(-20, 20))
def test_all_four_wheels_roll_freely_and_without_slip(params, b1, b2, theta, p1):
    """C1 R chidot = 0 for every wheel once 3 and 4 follow the ICR; C2 R chidot = r_w phidot;
    and the unreduced kinetic energy equals p1^2/2 (Upsilon normalises Sigma in Mbar)."""
    beta = icr_steering(b1, b2, params)
    k = kinematics(beta, params)
    chidot_b = np.array(k.sigma) * k.upsilon * p1
    chidot = rot(theta).T @ chidot_b
    np.testing.assert_allclose(
        c1_matrix(beta, params) @ rot(theta) @ chidot, 0.0, atol=1e-9 * (1 + abs(p1))
    )
    np.testing.assert_allclose(
        c2_matrix(beta, params) @ chidot_b, np.array(k.x) * k.upsilon * p1, atol=1e-9
    )
    t = 0.5 * chidot_b @ mbar_matrix(beta, params) @ chidot_b
    assert t == pytest.approx(0.5 * p1 * p1, rel=1e-9, abs=1e-12)


@given(ang)
def test_special_case_1_straight_line(b0):
    assume(abs(math.cos(b0)) > 1e-3)
    s = sigma_thesis(b0, b0, P)
    np.testing.assert_allclose(s, [math.cos(b0) ** 2, math.sin(b0) * math.cos(b0), 0.0], atol=1e-12)
    k = kinematics([b0] * 4, P)
    m_s = P.m_f + 4 * P.m_w + 4 * P.j_w_phi / P.r_w**2  # the thesis prints j/r_w; units need r_w^2
    # with the thesis's unnormalised Sigma, Upsilon = 1/(|cos b0| sqrt(m_s)); ours is unit Sigma
    assert k.upsilon == pytest.approx(1 / math.sqrt(m_s))
    np.testing.assert_allclose(
        np.abs(k.sigma), [abs(math.cos(b0)), abs(math.sin(b0)), 0.0], atol=1e-12
    )


def test_special_case_2_spin_about_the_centre():
    b = [3 * math.pi / 4, -3 * math.pi / 4, -math.pi / 4, math.pi / 4]
    s = sigma_thesis(b[0], b[1], P)
    np.testing.assert_allclose(s / np.linalg.norm(s), [0, 0, -1], atol=1e-12)
    d = icr_steering(b[0], b[1], P)[2:] - np.array(b[2:])
    np.testing.assert_allclose(
        np.remainder(d + math.pi / 2, math.pi) - math.pi / 2, 0.0, atol=1e-12
    )
    k = kinematics(b, P)
    j_r = P.j_f + (P.m_w + P.j_w_phi / P.r_w**2) * sum(w.kappa**2 for w in P.wheels)
    assert k.upsilon == pytest.approx(1 / math.sqrt(j_r))
    np.testing.assert_allclose(k.sigma, [0, 0, -1], atol=1e-12)


@pytest.mark.parametrize("b0", [math.pi / 2, -math.pi / 2])
def test_parallel_wheels_on_the_singular_set_crab_sideways(b0):
    """beta1 = beta2 = +-pi/2: the thesis's Sigma vanishes; the twist is the translation along
    the wheels (thesis figure 5.7, t = 70 s)."""
    assert np.linalg.norm(sigma_thesis(b0, b0, P)) == pytest.approx(0.0, abs=1e-15)
    beta = icr_steering(b0, b0, P)
    np.testing.assert_allclose(np.remainder(beta - b0, math.pi), 0.0, atol=1e-12)
    k = kinematics(beta, P)
    assert all(math.isfinite(v) for v in (*k.sigma, k.upsilon, *k.x))
    np.testing.assert_allclose(np.abs(k.sigma), [0, 1, 0], atol=1e-12)


def test_sigma_stays_continuous_through_the_crab():
    """All four wheels turning together from 0 to pi (through the singular set at pi/2): the
    unit twist direction moves continuously."""
    g = geometry_of(P)
    prev = None
    for b in np.linspace(0, math.pi, 2001):
        _beta, k = icr_config([b] * 4, PAIR_12, g, prev)
        if prev is not None:
            assert np.linalg.norm(np.subtract(k.sigma, prev)) < 2e-3
        prev = k.sigma


def test_pair_switches_near_the_singular_set_and_back():
    near = [math.pi / 2 + 0.01, math.pi / 2 - 0.02, math.pi / 2, math.pi / 2]
    assert pair_conditioning(near, PAIR_12, P) < 0.05
    assert choose_pair(near, PAIR_12, P) == PAIR_14
    straight = [0.05, 0.0, 0.0, 0.05]
    assert choose_pair(straight, PAIR_14, P) == PAIR_12
    mid = [0.8, 0.8, 0.8, 0.8]  # well conditioned for both: no chattering switch
    assert choose_pair(mid, PAIR_14, P) == PAIR_14 and choose_pair(mid, PAIR_12, P) == PAIR_12


@given(ang, ang, st.sampled_from([PAIR_12, PAIR_14]))
def test_pairs_agree_where_both_are_well_conditioned(b1, b2, pair):
    beta = icr_steering(b1, b2, P)
    assume(pair_conditioning(beta, PAIR_12, P) > 0.2 and pair_conditioning(beta, PAIR_14, P) > 0.2)
    a = kinematics(beta, P, pair=PAIR_12).sigma
    b = kinematics(beta, P, pair=PAIR_14, sigma_ref=a).sigma
    np.testing.assert_allclose(a, b, atol=1e-9)


@given(st.floats(-2, 2), st.floats(-2, 2), st.floats(-2, 2), st.lists(ang, min_size=4, max_size=4))
def test_steering_for_a_twist_realises_it(vx, vy, w, now):
    assume(math.sqrt(vx * vx + vy * vy + w * w) > 1e-2)
    beta = steering_for_twist([vx, vy, w], now, P)
    np.testing.assert_allclose(c1_matrix(beta, P) @ np.array([vx, vy, w]), 0.0, atol=1e-9)
    assert np.all(
        np.abs(np.remainder(beta - np.array(now) + math.pi / 2, math.pi) - math.pi / 2)
        <= math.pi / 2 + 1e-12
    )


# the pure module, and the compiled one when built
KIN_MODULES = [accel.load("kinematics", accelerated=False), accel.load("kinematics")]


@pytest.mark.parametrize("k", KIN_MODULES, ids=lambda m: m.__name__)
@given(st.floats(-1e6, 1e6) | st.integers(-100, 100).map(lambda n: n / 2))
def test_round_half_even_is_round(k, q):
    """The native replacement of `round` gives its integer, ties to even included."""
    assert k.round_half_even(q) == round(q)


@pytest.mark.parametrize("k", KIN_MODULES, ids=lambda m: m.__name__)
@given(st.lists(st.floats(-7, 7), min_size=4, max_size=4), ang, ang)
def test_icr_steer_is_icr_config_of_the_moved_pair(k, beta, bi, bj):
    """The plant's unboxed configuration: the same angles and kinematics as icr_config."""
    g = k.geometry_of(P)
    for pair in (PAIR_12, PAIR_14):
        moved = list(beta)
        moved[pair[0]], moved[pair[1]] = bi, bj
        ref = (0.3, -0.2, 0.5)
        cfg = k.icr_steer(tuple(beta), pair, bi, bj, g, ref)
        out, kin = k.icr_config(moved, pair, g, ref)
        assert cfg.beta_list() == out and cfg.kin() == kin


ENERGY_MODULES = [accel.load("energy", accelerated=False), accel.load("energy")]


@pytest.mark.parametrize("k", KIN_MODULES, ids=lambda m: m.__name__)
@given(st.lists(st.floats(-7, 7), min_size=4, max_size=4), st.sampled_from([PAIR_12, PAIR_14]))
def test_tuple_arguments_are_read_as_sequences(k, beta, pair):
    """The 4-tuple fast paths (`as_vec4`, unboxed at once when compiled) give what a list of
    the same angles gives, bit for bit."""
    g = k.geometry_of(P)
    ref = [0.3, -0.2, 0.5]
    assert k.as_vec4(beta) == tuple(beta) == k.as_vec4(tuple(beta))
    assert k.select_pair(tuple(beta), pair, g) == k.select_pair(beta, pair, g)
    raw = k.select_pair(beta, pair, g)[1]
    sig = k.unit_sigma(tuple(beta), pair, g, tuple(ref), raw)
    assert sig == k.unit_sigma(beta, pair, g, ref, raw)
    assert k.kin_from_sigma(sig, tuple(beta), g) == k.kin_from_sigma(sig, beta, g)
    assert k.icr_config(tuple(beta), pair, g, tuple(ref)) == k.icr_config(beta, pair, g, ref)


@pytest.mark.parametrize("e", ENERGY_MODULES, ids=lambda m: m.__name__)
@given(
    st.lists(st.floats(-30, 30), min_size=4, max_size=4),
    st.lists(st.floats(-50, 50), min_size=4, max_size=4),
)
def test_motor_power_of_four_tuples_is_the_loop(e, volts, phidot):
    """The unrolled four-motor sum is the general loop's, bit for bit."""
    assert e.motor_power(tuple(volts), tuple(phidot), 0.5, 0.3) == e.motor_power(
        volts, phidot, 0.5, 0.3
    )
    assert e.wheel_speeds(tuple(volts), 0.7, 1.3, 0.2) == e.wheel_speeds(volts, 0.7, 1.3, 0.2)

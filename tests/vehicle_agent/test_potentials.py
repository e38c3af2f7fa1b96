"""Values and analytic gradients of the thesis's potentials."""

import math

import numpy as np
import pytest
from hypothesis import assume, given
from hypothesis import strategies as st

from protocol import (
    ArcPotential,
    LinePotential,
    Point2D,
    PointPotential,
    Pose2D,
    SumPotential,
    VehicleParams,
)
from protocol.vehicle import WheelMount
from vehicle_agent.control.potentials import evaluate, layout_of, path_end, progress

SQUARE = layout_of(VehicleParams())
coord = st.floats(-30, 30)
angle = st.floats(-math.pi, math.pi)


@st.composite
def layouts(draw):
    if draw(st.booleans()):
        return SQUARE
    gam = sorted(draw(st.lists(st.floats(0, 2 * math.pi), min_size=4, max_size=4, unique=True)))
    assume(min(np.diff(gam)) > 0.3)
    return tuple((draw(st.floats(0.3, 1.5)), g) for g in gam)


def fd_gradient(spec, pose, layout, h=1e-6):
    g = []
    for k in range(3):
        a = list(pose)
        b = list(pose)
        a[k] += h
        b[k] -= h
        g.append((evaluate(spec, a, layout)[0] - evaluate(spec, b, layout)[0]) / (2 * h))
    return np.array(g)


def assert_gradient(spec, pose, layout):
    _u, g = evaluate(spec, pose, layout)
    fd = fd_gradient(spec, pose, layout)
    scale = 1.0 + np.abs(fd).max()
    np.testing.assert_allclose(g, fd, atol=2e-5 * scale, rtol=1e-5)


@given(
    coord,
    coord,
    angle,
    st.floats(-math.pi, math.pi),
    st.floats(1, 80),
    st.floats(1, 2000),
    st.floats(0, 3000),
    st.booleans(),
    st.floats(0.5, 10),
    layouts(),
)
def test_line_gradient_matches_finite_differences(
    x, y, th, heading, length, kc, ka, stop, fade, layout
):
    spec = LinePotential(
        origin=Point2D(x=1.5, y=-2.0),
        heading=heading,
        length=length,
        kc=kc,
        ka=ka,
        stop_at_end=stop,
        fade_length=fade,
        lateral_pull_max=None if stop else 900.0,
    )
    s = progress(spec, (x, y, th))
    assume(abs(s - (length - fade)) > 1e-3)  # the fade's start is C1, not C2
    assert_gradient(spec, (x, y, th), layout)


@given(
    coord,
    coord,
    angle,
    st.floats(0.5, 20),
    st.booleans(),
    st.sampled_from(["inter_row", "heading"]),
    st.floats(0.2, 6.0),
    st.booleans(),
    st.booleans(),
    st.floats(-math.pi, math.pi),
    layouts(),
    st.none() | st.floats(50, 3000),
)
def test_arc_gradient_matches_finite_differences(
    x, y, th, r0, cw, form, sweep, stop, ff, start, layout, heading_cap
):
    spec = ArcPotential(
        center=Point2D(x=0.5, y=0.25),
        radius=r0,
        clockwise=cw,
        form=form,
        sweep=sweep,
        stop_at_end=stop,
        start_angle=start,
        curvature_feedforward=ff,
        heading_offset=0.3,
        lateral_pull_max=700.0 if ff else None,
        heading_pull_max=heading_cap,
    )
    rx, ry = x - 0.5, y - 0.25
    assume(math.hypot(rx, ry) > 0.5)
    # away from the branch cut of the travelled angle, the fade's start and the heading wrap
    psi = math.atan2(ry, rx)
    travelled = progress(spec, (x, y, th)) / r0
    margin = max(2 * math.pi - sweep, 0.5) / 2
    assume(abs(travelled + margin) > 1e-3 and abs(travelled - (2 * math.pi - margin)) > 1e-3)
    assume(abs(travelled * r0 - (sweep * r0 - spec.fade_length)) > 1e-3)
    if form == "heading":
        _u, _g = evaluate(spec, (x, y, th), layout)
        tangent = psi + spec.direction * math.pi / 2 + 0.3
        assume(abs(abs(math.remainder(th - tangent, 2 * math.pi)) - math.pi) > 0.6)
    assert_gradient(spec, (x, y, th), layout)


@given(
    coord,
    coord,
    angle,
    st.floats(1, 2000),
    st.floats(1, 2000),
    st.floats(0, 2000),
    st.none() | st.floats(10, 3000),
)
def test_point_gradient_matches_finite_differences(x, y, th, kx, ky, kt, max_pull):
    spec = PointPotential(target=Pose2D(x=3, y=-4, theta=2.0), kp=(kx, ky, kt), max_pull=max_pull)
    assume(abs(abs(math.remainder(th - 2.0, 2 * math.pi)) - math.pi) > 1e-3)
    assert_gradient(spec, (x, y, th), SQUARE)


@given(coord, coord, angle)
def test_sum_is_the_sum_of_its_terms(x, y, th):
    a = LinePotential(origin=Point2D(x=0, y=0), heading=0.3, length=10)
    b = PointPotential(target=Pose2D(x=1, y=1, theta=0.5))
    s = SumPotential(terms=[a, b])
    ua, ga = evaluate(a, (x, y, th), SQUARE)
    ub, gb = evaluate(b, (x, y, th), SQUARE)
    us, gs = evaluate(s, (x, y, th), SQUARE)
    assert us == pytest.approx(ua + ub)
    np.testing.assert_allclose(gs, np.add(ga, gb))


@given(st.floats(-5, 5), angle)
def test_line_is_the_thesis_8_2(x2, th):
    """U = 1/2 Kc sum (x2 + kappa_i sin(gamma_i + theta) - delta_i)^2 - Ka x1 (thesis 8.2)."""
    x1 = 3.0
    spec = LinePotential(origin=Point2D(x=0, y=0), heading=0.0, length=100, kc=320, ka=1600)
    u, g = evaluate(spec, (x1, x2, th), SQUARE)
    p = VehicleParams()
    delta = (0.5, 0.5, -0.5, -0.5)
    e = [x2 + w.kappa * math.sin(w.gamma + th) - d for w, d in zip(p.wheels, delta, strict=True)]
    assert u == pytest.approx(0.5 * 320 * sum(v * v for v in e) - 1600 * x1)
    assert g[0] == pytest.approx(-1600)
    assert g[1] == pytest.approx(320 * sum(e))
    assert g[2] == pytest.approx(
        320 * sum(v * w.kappa * math.cos(w.gamma + th) for v, w in zip(e, p.wheels, strict=True))
    )


@given(st.floats(-8, 8), st.floats(-8, 8), angle)
def test_inter_row_circle_is_the_thesis_7_19(x1, x2, th):
    r0 = 5.0
    assume(math.hypot(x1, x2) > 0.5)
    # (7.19) is undefined for a wheel exactly on the centre (the tip of its cone)
    for w in VehicleParams().wheels:
        assume(
            math.hypot(x1 + w.kappa * math.cos(w.gamma + th), x2 + w.kappa * math.sin(w.gamma + th))
            > 0.05
        )
    spec = ArcPotential(
        center=Point2D(x=0, y=0),
        radius=r0,
        clockwise=True,
        form="inter_row",
        kc=300,
        ka=600,
        sweep=6.0,
        start_angle=0.0,
    )
    g = np.array(evaluate(spec, (x1, x2, th), SQUARE)[1])
    p = VehicleParams()
    expect = np.zeros(3)
    for w, dr in zip(p.wheels, (0.5, 0.5, -0.5, -0.5), strict=True):
        wi = np.array(
            [x1 + w.kappa * math.cos(w.gamma + th), x2 + w.kappa * math.sin(w.gamma + th)]
        )
        a = math.atan2(wi[1], wi[0])
        expect += (
            300
            * (np.linalg.norm(wi) - (r0 + dr))
            * np.array([math.cos(a), math.sin(a), -w.kappa * math.sin(w.gamma + th - a)])
        )
    r, psi = math.hypot(x1, x2), math.atan2(x2, x1)
    expect += 600 * r0 / r * np.array([-math.sin(psi), math.cos(psi), 0.0])  # Ka = ka r0
    np.testing.assert_allclose(g, expect, rtol=1e-9, atol=1e-9)


def test_heading_circle_is_the_thesis_8_2_with_heading_offset_pi():
    """U = 1/2 Kc (r - r0)^2 + 1/2 Kth (theta - (psi + pi/2))^2 + Ka psi, Ka = ka r0 (8.2)."""
    spec = ArcPotential(
        center=Point2D(x=0, y=0),
        radius=5,
        clockwise=True,
        form="heading",
        kc=1280,
        kth=1600,
        ka=1600,
        heading_offset=math.pi,
        sweep=6.0,
        start_angle=0.0,
    )
    x1, x2, th = 4.0, -3.5, 2.0  # a quarter of the way along the clockwise arc from psi = 0
    r, psi = math.hypot(x1, x2), math.atan2(x2, x1)
    u, g = evaluate(spec, (x1, x2, th), SQUARE)
    e = math.remainder(th - (psi + math.pi / 2), 2 * math.pi)
    assert u == pytest.approx(0.5 * 1280 * (r - 5) ** 2 + 0.5 * 1600 * e * e + 1600 * 5 * psi)
    assert g[2] == pytest.approx(1600 * e)


def test_pull_fades_to_a_well_at_the_end():
    spec = LinePotential(
        origin=Point2D(x=0, y=0), heading=0.0, length=10, ka=1600, stop_at_end=True, fade_length=2
    )
    on_line = [evaluate(spec, (s, 0.0, 0.0), SQUARE)[1][0] for s in (0.0, 7.9, 9.0, 10.0, 11.0)]
    assert on_line[0] == pytest.approx(-1600) and on_line[1] == pytest.approx(-1600)
    assert on_line[2] == pytest.approx(-800)  # halfway through the fade
    assert on_line[3] == pytest.approx(0.0, abs=1e-9)  # no pull at the end
    assert on_line[4] == pytest.approx(800)  # past the end it pulls back
    assert path_end(spec) == pytest.approx((10.0, 0.0, 0.0))


def test_curvature_feedforward_makes_the_tangent_an_equilibrium_heading():
    """On the circle, (8.2) needs Kth e = Ka / r0 to turn at v/r; with the feed-forward the
    required gradient is met with the vehicle on the tangent."""
    r0 = 5.0
    for cw in (True, False):
        spec = ArcPotential(
            center=Point2D(x=0, y=0),
            radius=r0,
            clockwise=cw,
            form="heading",
            kth=1600,
            ka=1600,
            curvature_feedforward=True,
            sweep=6.0,
            start_angle=0.0,
        )
        psi = 0.7
        tangent = psi + spec.direction * math.pi / 2
        g = evaluate(spec, (r0 * math.cos(psi), r0 * math.sin(psi), tangent), SQUARE)[1]
        # the twist follows g: omega / v_tangential = g_theta / g_tangential must be 1 / r0
        g_t = -g[0] * math.sin(psi) + g[1] * math.cos(psi)
        assert abs(g[2]) / abs(g_t) == pytest.approx(1 / r0)
        off = ArcPotential(**{**spec.model_dump(), "curvature_feedforward": False})
        g0 = evaluate(off, (r0 * math.cos(psi), r0 * math.sin(psi), tangent), SQUARE)[1]
        assert g0[2] == pytest.approx(0.0)  # without it the tangent heading gives no turn at all


def test_arc_centre_is_singular_but_finite():
    spec = ArcPotential(center=Point2D(x=0, y=0), radius=5)
    u, g = evaluate(spec, (0.0, 0.0, 0.0), SQUARE)
    assert all(math.isfinite(v) for v in (u, *g))


def test_wheel_mount_layout_is_general():
    layout = layout_of(
        VehicleParams(
            wheels=(
                WheelMount(kappa=1.0, gamma=0.4),
                WheelMount(kappa=1.0, gamma=2.7),
                WheelMount(kappa=1.0, gamma=3.5),
                WheelMount(kappa=1.0, gamma=5.9),
            )
        )
    )
    assert layout[0] == (1.0, 0.4)


@given(st.floats(-math.pi, math.pi), st.floats(100, 3000))
def test_the_capped_heading_term_is_8_2_within_its_cap_and_bounded_beyond(err, cap):
    """heading_pull_max leaves (8.2) as it is while Kth |e| <= cap, and caps its torque."""
    kth = 1600.0
    spec = ArcPotential(
        center=Point2D(x=0, y=0),
        radius=5.0,
        form="heading",
        kc=0.0,
        ka=0.0,
        kth=kth,
        start_angle=0.0,
        heading_pull_max=cap,
    )
    tangent = -math.pi / 2  # clockwise at psi = 0, the point (5, 0)
    assume(abs(abs(err) - math.pi) > 1e-3)
    u, g = evaluate(spec, (5.0, 0.0, tangent + err), SQUARE)
    if kth * abs(err) <= cap:
        assert u == pytest.approx(0.5 * kth * err * err)
        assert g[2] == pytest.approx(kth * err)
    else:
        assert g[2] == pytest.approx(math.copysign(cap, err))
        assert u == pytest.approx(cap * (abs(err) - 0.5 * cap / kth))


@given(st.floats(-5, 5), angle, st.floats(100, 3000))
def test_the_capped_line_is_8_2_within_its_cap_and_bounded_beyond(x2, th, cap):
    """lateral_pull_max caps the pull towards the line, n Kc times the wheels' mean offset from
    their lanes; within it the line is (8.2) as it is, beyond it the pull is the cap and the
    torque that aligns the body with the lanes is (8.2)'s."""
    kw = {"origin": Point2D(x=0, y=0), "heading": 0.0, "length": 100, "kc": 1280, "ka": 1600}
    capped = LinePotential(**kw, lateral_pull_max=cap)
    u, g = evaluate(capped, (3.0, x2, th), SQUARE)
    u0, g0 = evaluate(LinePotential(**kw), (3.0, x2, th), SQUARE)
    p = VehicleParams()
    delta = (0.5, 0.5, -0.5, -0.5)
    e = [x2 + w.kappa * math.sin(w.gamma + th) - d for w, d in zip(p.wheels, delta, strict=True)]
    e_m = sum(e) / 4
    if 4 * 1280 * abs(e_m) <= cap:
        assert u == pytest.approx(u0)
        np.testing.assert_allclose(g, g0, rtol=1e-9, atol=1e-6)
    else:
        assert g[1] == pytest.approx(math.copysign(cap, e_m))
        align = 1280 * sum(
            (v - e_m) * w.kappa * math.cos(w.gamma + th) for v, w in zip(e, p.wheels, strict=True)
        )
        mean = math.copysign(cap, e_m) * sum(w.kappa * math.cos(w.gamma + th) for w in p.wheels)
        assert g[2] == pytest.approx(align + mean / 4, abs=1e-6)
    assert g[0] == pytest.approx(-1600)


@pytest.mark.parametrize("x2", [-0.6, -0.3, 0.3, 0.6])
def test_facing_against_the_capped_line_pulls_onto_it_and_turns_round(x2):
    """Facing against the line, the left and right wheels are each more than the cap from their
    lanes, on opposite sides (wheels 1, 2 over the right lane): capping each wheel's term left
    neither a pull towards the line nor a torque (a plateau the vehicle drove along backwards,
    issue 14's line started 3 m off at 180 deg). The capped line still has (8.2)'s: a pull
    towards the line and a torque turning the body away from pi, towards the line's heading."""
    spec = LinePotential(
        origin=Point2D(x=0, y=0), heading=0.0, length=100, kc=1280, lateral_pull_max=1600
    )
    _u, g = evaluate(spec, (3.0, x2, math.pi + 0.1), SQUARE)
    assert math.copysign(1.0, g[1]) == math.copysign(1.0, x2) and abs(g[1]) > 1000
    assert g[2] < -100  # dU/dtheta < 0: U falls as theta goes on from pi + 0.1 towards 2 pi


@given(st.floats(-0.25, 0.25), angle, angle, st.floats(1600, 3000))
def test_the_capped_inter_row_circle_is_7_19_within_its_cap(dr, psi, th, cap):
    """As the line's: lateral_pull_max caps only the pull of the wheels' mean offset from their
    rings, so while n Kc |mean offset| <= cap the circle is (7.19) as it is."""
    kw = {"center": Point2D(x=0, y=0), "radius": 5.0, "form": "inter_row", "kc": 1280}
    kw |= {"start_angle": 0.0, "ka": 0.0}
    x1, x2 = (5.0 + dr) * math.cos(psi), (5.0 + dr) * math.sin(psi)
    p = VehicleParams()
    offsets = ArcPotential(**kw).offsets
    e_m = 0.0
    for w, d in zip(p.wheels, offsets, strict=True):
        wx = x1 + w.kappa * math.cos(w.gamma + th)
        wy = x2 + w.kappa * math.sin(w.gamma + th)
        e_m += (math.hypot(wx, wy) - (5.0 + d)) / 4
    assume(4 * 1280 * abs(e_m) <= cap)
    u, g = evaluate(ArcPotential(**kw, lateral_pull_max=cap), (x1, x2, th), SQUARE)
    u0, g0 = evaluate(ArcPotential(**kw), (x1, x2, th), SQUARE)
    assert u == pytest.approx(u0, abs=1e-6)
    np.testing.assert_allclose(g, g0, rtol=1e-9, atol=1e-6)


@pytest.mark.parametrize(("r", "th"), [(4.6, 0.1), (4.6, -0.1), (5.4, 0.1), (5.4, -0.1)])
def test_facing_against_the_capped_inter_row_circle_pulls_onto_it(r, th):
    """At the bottom of a clockwise circle facing against its direction (+x, the left wheels
    inside, on the right wheels' side): capping each wheel's term left almost no pull towards
    the circle 0.4 m off it (2 N); the capped circle pulls with nearly the cap, and turns the
    body round as well."""
    spec = ArcPotential(
        center=Point2D(x=0, y=0),
        radius=5.0,
        form="inter_row",
        kc=1280,
        start_angle=-math.pi / 2,
        sweep=6.0,
        lateral_pull_max=1600,
    )
    _u, g = evaluate(spec, (0.0, -r, th), SQUARE)
    assert math.copysign(1.0, g[1]) == math.copysign(1.0, 5.0 - r) and abs(g[1]) > 1000
    assert math.copysign(1.0, g[2]) == -math.copysign(1.0, th) and abs(g[2]) > 50

"""Values and analytic gradients of the potential specs in `protocol.potentials`.

Everything here is plain float arithmetic: the controller evaluates a gradient every control
tick, and for 3-vectors the math module is several times faster than numpy.

A pose is chi = (x, y, theta); a gradient is dU/dchi = (dU/dx, dU/dy, dU/dtheta) in the N
frame. `Layout` is the wheel layout as ((kappa_1, gamma_1), ..., (kappa_4, gamma_4)).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Final

from protocol.geometry import wrap_angle
from protocol.potentials import (
    ArcPotential,
    LinePotential,
    PointPotential,
    Potential,
    SumPotential,
)
from protocol.vehicle import VehicleParams

Gradient = tuple[float, float, float]
Layout = tuple[tuple[float, float], ...]

TWO_PI: Final = 2.0 * math.pi


_LAYOUTS: dict[int, tuple[VehicleParams, Layout]] = {}


def layout_of(params: VehicleParams) -> Layout:
    """The wheel layout of `params` as plain tuples (cached per params object)."""
    hit = _LAYOUTS.get(id(params))
    if hit is not None and hit[0] is params:
        return hit[1]
    layout = tuple((w.kappa, w.gamma) for w in params.wheels)
    if len(_LAYOUTS) > 256:
        _LAYOUTS.clear()
    _LAYOUTS[id(params)] = (params, layout)
    return layout


def evaluate(spec: Potential, pose: Sequence[float], layout: Layout) -> tuple[float, Gradient]:
    """Value U(chi) and gradient dU/dchi of `spec` at `pose`.

    An arc whose `start_angle` is None is evaluated as if it started at the pose's own angle
    about the centre; runners resolve it once when the leg begins.
    """
    x, y, th = float(pose[0]), float(pose[1]), float(pose[2])
    if isinstance(spec, LinePotential):
        return _line(spec, x, y, th, layout)
    if isinstance(spec, ArcPotential):
        return _arc(spec, x, y, th, layout)
    if isinstance(spec, PointPotential):
        return _point(spec, x, y, th)
    if isinstance(spec, SumPotential):
        u = gx = gy = gt = 0.0
        for term in spec.terms:
            ui, (ax, ay, at) = evaluate(term, (x, y, th), layout)
            u += ui
            gx += ax
            gy += ay
            gt += at
        return u, (gx, gy, gt)
    raise TypeError(f"unknown potential {type(spec).__name__}")


def gradient(spec: Potential, pose: Sequence[float], layout: Layout) -> Gradient:
    """dU/dchi of `spec` at `pose`, shape (3,)."""
    return evaluate(spec, pose, layout)[1]


def progress(spec: Potential, pose: Sequence[float]) -> float:
    """Distance travelled along a path potential's path [m] (0 at its start).

    For a point potential: minus the remaining distance to the target.
    """
    x, y = float(pose[0]), float(pose[1])
    if isinstance(spec, LinePotential):
        h = spec.heading
        return math.cos(h) * (x - spec.origin.x) + math.sin(h) * (y - spec.origin.y)
    if isinstance(spec, ArcPotential):
        return spec.radius * _arc_angle(spec, x - spec.center.x, y - spec.center.y)
    if isinstance(spec, PointPotential):
        return -math.hypot(x - spec.target.x, y - spec.target.y)
    if isinstance(spec, SumPotential):
        return progress(spec.terms[0], pose)
    raise TypeError(f"unknown potential {type(spec).__name__}")


def path_length(spec: Potential) -> float:
    """Length of a path potential's path [m]; 0 for a point."""
    if isinstance(spec, LinePotential):
        return spec.length
    if isinstance(spec, ArcPotential):
        return spec.length
    if isinstance(spec, SumPotential):
        return path_length(spec.terms[0])
    return 0.0


def path_end(spec: Potential) -> tuple[float, float, float] | None:
    """End point (x, y, travel heading) of a line or arc with a resolved start; else None."""
    if isinstance(spec, LinePotential):
        h = spec.heading
        return (
            spec.origin.x + spec.length * math.cos(h),
            spec.origin.y + spec.length * math.sin(h),
            h,
        )
    if isinstance(spec, ArcPotential) and spec.start_angle is not None:
        psi = spec.start_angle + spec.direction * spec.sweep
        return (
            spec.center.x + spec.radius * math.cos(psi),
            spec.center.y + spec.radius * math.sin(psi),
            psi + spec.direction * 0.5 * math.pi,
        )
    return None


def leg_end(spec: Potential) -> tuple[float, float, float] | None:
    """Where a leg driven on `spec` ends (x, y, heading): a point's target pose, a line's or a
    resolved arc's end with its travel heading, a sum's first term's; None for an arc whose
    start is resolved only when the leg begins."""
    if isinstance(spec, PointPotential):
        return (spec.target.x, spec.target.y, spec.target.theta)
    if isinstance(spec, SumPotential):
        return leg_end(spec.terms[0])
    return path_end(spec)


def _pull(s: float, ka: float, length: float, stop: bool, fade: float) -> tuple[float, float]:
    """Potential A(s) along a path and its derivative dA/ds.

    A constant pull -ka; when the leg must stop, over the last `fade` metres the pull fades
    linearly to zero at s = length and the potential becomes the well (ka/2f)(s - length)^2.
    """
    if not stop:
        return -ka * s, -ka
    s_f = length - fade
    if s <= s_f:
        return -ka * s, -ka
    e = s - length
    return -ka * s_f + 0.5 * ka / fade * (e * e - fade * fade), ka / fade * e


def _pull_curvature(s: float, ka: float, length: float, stop: bool, fade: float) -> float:
    """d2A/ds2 of `_pull`."""
    return ka / fade if stop and s > length - fade else 0.0


def _huber(e: float, k: float, e0: float | None) -> tuple[float, float]:
    """(1/2 k e^2, k e), continued linearly beyond |e| = e0 (None: no cap)."""
    if e0 is None or abs(e) <= e0:
        return 0.5 * k * e * e, k * e
    a = abs(e)
    return k * e0 * (a - 0.5 * e0), math.copysign(k * e0, e)


def _cap(spec: LinePotential | ArcPotential, k: float, terms: int) -> float | None:
    """Error at which the pull of `terms` equal springs of stiffness k reaches the cap."""
    if spec.lateral_pull_max is None or k <= 0.0:
        return None
    return spec.lateral_pull_max / (terms * k)


def _line(
    spec: LinePotential, x: float, y: float, th: float, layout: Layout
) -> tuple[float, Gradient]:
    h = spec.heading
    ch, sh = math.cos(h), math.sin(h)
    dx, dy = x - spec.origin.x, y - spec.origin.y
    s = ch * dx + sh * dy
    lateral = -sh * dx + ch * dy
    kc = spec.kc
    n = len(layout)
    # (8.2)'s sum 1/2 Kc sum_i e_i^2 split exactly into the wheels' mean offset from their lanes
    # and each wheel's offset from that mean: 1/2 n Kc e_m^2 + 1/2 Kc sum_i (e_i - e_m)^2.
    # lateral_pull_max caps the first, the pull towards the path; the second, which aligns
    # the body with the lanes, is bounded by the layout and stays (8.2)'s. (Capping each
    # wheel's term instead left a plateau facing against the line: the left and right wheels,
    # each more than the cap from its lane on opposite sides, cancel in both force and torque.)
    se = se2 = sd = sed = 0.0  # sums of e_i, e_i^2, de_i/dtheta, e_i de_i/dtheta
    offs: tuple[float, ...] = spec.lane_offsets  # boxed once: indexed by a variable
    for i in range(n):  # indices, not zip(strict=True): compiled, that zip is slow
        kappa, gamma = layout[i]
        delta = offs[i]
        a = th + gamma - h
        e = lateral + kappa * math.sin(a) - delta
        de = kappa * math.cos(a)
        se += e
        se2 += e * e
        sd += de
        sed += e * de
    e_m = se / n
    u, f_m = _huber(e_m, n * kc, _cap(spec, kc, n))
    u += 0.5 * kc * (se2 - n * e_m * e_m)
    gth = f_m * sd / n + kc * (sed - e_m * sd)
    a_val, a_der = _pull(s, spec.ka, spec.length, spec.stop_at_end, spec.fade_length)
    gx = f_m * (-sh) + a_der * ch
    gy = f_m * ch + a_der * sh
    return u + a_val, (gx, gy, gth)


def _arc_margin(spec: ArcPotential) -> float:
    # Half the angle not covered by the arc lies "before" its start, half "after" its end.
    return max(TWO_PI - spec.sweep, 0.5) / 2.0


def _arc_angle(spec: ArcPotential, rx: float, ry: float) -> float:
    """Angle travelled along the arc from its start, in [-margin, 2 pi - margin)."""
    psi = math.atan2(ry, rx)
    start = psi if spec.start_angle is None else spec.start_angle
    m = _arc_margin(spec)
    d = spec.direction * (psi - start)
    return math.fmod(math.fmod(d + m, TWO_PI) + TWO_PI, TWO_PI) - m


def _arc(
    spec: ArcPotential, x: float, y: float, th: float, layout: Layout
) -> tuple[float, Gradient]:
    rx, ry = x - spec.center.x, y - spec.center.y
    r2 = rx * rx + ry * ry
    if r2 < 1e-12:
        # The centre is the potential's singular point (thesis 7.5.1): no defined direction.
        return 0.0, (0.0, 0.0, 0.0)
    r = math.sqrt(r2)
    r0 = spec.radius
    dpsi_x, dpsi_y = -ry / r2, rx / r2
    u = 0.0
    gx = gy = gth = 0.0
    kc = spec.kc_value
    if spec.form == "inter_row":
        # As the line's: the pull towards the path (the wheels' mean offset from their rings)
        # capped, each wheel's offset from that mean (7.19)'s own.
        n = len(layout)
        se = se2 = 0.0
        sx = sy = st = sex = sey = set_ = 0.0  # sums of grad e_i and of e_i grad e_i
        offs: tuple[float, ...] = spec.offsets
        for i in range(n):  # indices, not zip(strict=True), as in _line
            kappa, gamma = layout[i]
            delta = offs[i]
            a = th + gamma
            wx, wy = rx + kappa * math.cos(a), ry + kappa * math.sin(a)
            w = math.hypot(wx, wy)
            e = w - (r0 + delta)
            se += e
            se2 += e * e
            if w < 1e-12:
                continue  # a wheel on the centre: its ring's direction is undefined
            ex, ey = wx / w, wy / w
            et = kappa * (-wx * math.sin(a) + wy * math.cos(a)) / w
            sx += ex
            sy += ey
            st += et
            sex += e * ex
            sey += e * ey
            set_ += e * et
        e_m = se / n
        u, f_m = _huber(e_m, n * kc, _cap(spec, kc, n))
        u += 0.5 * kc * (se2 - n * e_m * e_m)
        gx = f_m * sx / n + kc * (sex - e_m * sx)
        gy = f_m * sy / n + kc * (sey - e_m * sy)
        gth = f_m * st / n + kc * (set_ - e_m * st)
    s = r0 * _arc_angle(spec, rx, ry)
    a_val, a_der = _pull(s, spec.ka, spec.length, spec.stop_at_end, spec.fade_length)
    if spec.form == "heading":
        psi = math.atan2(ry, rx)
        ur, fr = _huber(r - r0, kc, _cap(spec, kc, 1))
        u += ur
        gx += fr * rx / r
        gy += fr * ry / r
        d = spec.direction
        tangent = psi + d * 0.5 * math.pi + spec.heading_offset
        # d(theta_ref)/dx, d(theta_ref)/dy
        tx, ty = dpsi_x, dpsi_y
        kth = spec.kth
        if spec.curvature_feedforward and kth > 0.0:
            # The twist follows (g_x, g_y, g_theta) (7.13): turning at v/r0 on the circle needs
            # g_theta = g_t / r0, with g_t = (P r0 - Kth ff) / r0 the tangential gradient of
            # the pull and of this term itself, whence ff = P r0 / (Kth (r0^2 + 1)). It is
            # taken at r0, not r, so that it adds no radial gradient (which would shift the
            # equilibrium off the circle).
            den = kth * (r0 * r0 + 1.0)
            ff = -d * a_der * r0 / den
            tangent += ff
            # d(a_der)/ds is ka/fade inside the fade, 0 elsewhere; ds/dpsi = r0 * d.
            a2 = _pull_curvature(s, spec.ka, spec.length, spec.stop_at_end, spec.fade_length)
            dff_dpsi = -d * a2 * r0 * d * r0 / den
            tx += dff_dpsi * dpsi_x
            ty += dff_dpsi * dpsi_y
        eth = wrap_angle(th - tangent)
        cap = spec.heading_pull_max
        uh, fh = _huber(eth, kth, None if cap is None or kth <= 0.0 else cap / kth)
        u += uh
        gx -= fh * tx
        gy -= fh * ty
        gth += fh
    ds = a_der * r0 * spec.direction
    return u + a_val, (gx + ds * dpsi_x, gy + ds * dpsi_y, gth)


def _point(spec: PointPotential, x: float, y: float, th: float) -> tuple[float, Gradient]:
    kx, ky, kt = spec.kp
    ex, ey = x - spec.target.x, y - spec.target.y
    et = wrap_angle(th - spec.target.theta)
    rho2 = kx * ex * ex + ky * ey * ey
    scale = 1.0
    u_t = 0.5 * rho2
    if spec.max_pull is not None:
        # Huber in the Kp metric: the pull never exceeds max_pull.
        rho0 = spec.max_pull / math.sqrt(max(kx, ky))
        rho = math.sqrt(rho2)
        if rho > rho0:
            scale = rho0 / rho
            u_t = rho0 * rho - 0.5 * rho0 * rho0
    return u_t + 0.5 * kt * et * et, (scale * kx * ex, scale * ky * ey, kt * et)

"""Values and analytic gradients of the potential specs in `protocol.potentials`.

Everything here is plain float arithmetic: the controller evaluates a gradient every control
tick, and for 3-vectors the math module is several times faster than numpy.

A pose is chi = (x, y, theta); a gradient is dU/dchi = (dU/dx, dU/dy, dU/dtheta) in the N
frame. `Layout` is the wheel layout as ((kappa_1, gamma_1), ..., (kappa_4, gamma_4)).

Each spec is read once into a term (`_term_of`, cached per spec object): a plain class whose
constants are plain floats (compiled with the hot path, `vehicle_agent.accel`, a native class:
its floats stay unboxed, where each attribute of the frozen pydantic spec is a Python look-up).
The arithmetic is the specs' own, operation for operation.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Final

from librt.vecs import vec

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
# `_huber`'s e0 when the term has no cap
_NO_CAP: Final = -1.0
_INF: Final = math.inf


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
    u, gx, gy, gt = value_gradient(spec, float(pose[0]), float(pose[1]), float(pose[2]), layout)
    return u, (gx, gy, gt)


def gradient(spec: Potential, pose: Sequence[float], layout: Layout) -> Gradient:
    """dU/dchi of `spec` at `pose`, shape (3,)."""
    _u, gx, gy, gt = value_gradient(spec, float(pose[0]), float(pose[1]), float(pose[2]), layout)
    return (gx, gy, gt)


def value_gradient(
    spec: Potential, x: float, y: float, th: float, layout: Layout
) -> tuple[float, float, float, float]:
    """(U, dU/dx, dU/dy, dU/dtheta) of `spec` at the pose (x, y, th): `evaluate` without the
    pose and the gradient as tuples (the controller's tick)."""
    return _TERMS.of(spec).value_gradient(x, y, th, _TERMS.wheels_of(layout))


def term_of(spec: Potential) -> Term:
    """The term `spec` is read into (cached per spec object)."""
    return _TERMS.of(spec)


def shifted_term(line: LinePotential, shift: float) -> Term:
    """The term of `line` moved `shift` [m] across, as `vehicle_agent.estimation.rows.shifted`
    moves it (the same floats), without building that spec: a lane's line on the rows as sown
    moves with the filtered shift, and a new spec and term each time cost more than the tick.
    One such term, kept and moved: valid until the next call."""
    return _TERMS.shifted(line, shift)


def term_value_gradient(
    term: Term, x: float, y: float, th: float, layout: Layout
) -> tuple[float, float, float, float]:
    """`value_gradient` of the spec `term` was read from (or `shifted_term`'s line)."""
    return term.value_gradient(x, y, th, _TERMS.wheels_of(layout))


def progress(spec: Potential, pose: Sequence[float]) -> float:
    """Distance travelled along a path potential's path [m] (0 at its start).

    For a point potential: minus the remaining distance to the target.
    """
    return _TERMS.of(spec).progress(float(pose[0]), float(pose[1]))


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


def _huber(e: float, k: float, e0: float) -> tuple[float, float]:
    """(1/2 k e^2, k e), continued linearly beyond |e| = e0 (e0 < 0, `_NO_CAP`: no cap)."""
    if e0 < 0.0 or abs(e) <= e0:
        return 0.5 * k * e * e, k * e
    a = abs(e)
    return k * e0 * (a - 0.5 * e0), math.copysign(k * e0, e)


def _fmod_2pi(a: float) -> float:
    """math.fmod(a, TWO_PI), exactly (compiled, math.fmod is a boxed Python call): within a
    period of 0 it is `a`, in the next one up `a - TWO_PI` (exact, as fmod's result is)."""
    if -TWO_PI < a < TWO_PI:
        return a
    if TWO_PI <= a < 2.0 * TWO_PI:
        return a - TWO_PI
    return math.fmod(a, TWO_PI)


def wrap_angle(a: float) -> float:
    """protocol.geometry.wrap_angle, to (-pi, pi], the same operations (compiled, the
    protocol's is an interpreted call)."""
    w = _fmod_2pi(a + math.pi)
    if w <= 0.0:
        w += TWO_PI
    return w - math.pi


class _Wheels:
    """A layout's kappa_i and gamma_i as unboxed vectors."""

    def __init__(self, layout: Layout) -> None:
        self.layout = layout
        self.n = len(layout)
        self.kappa = vec[float]([kappa for kappa, _ in layout])
        self.gamma = vec[float]([gamma for _, gamma in layout])


class Term:
    """One spec's constants (`spec`: the spec they were read from)."""

    def __init__(self, spec: Potential) -> None:
        self.spec = spec

    def value_gradient(
        self, x: float, y: float, th: float, w: _Wheels
    ) -> tuple[float, float, float, float]:
        raise NotImplementedError

    def progress(self, x: float, y: float) -> float:
        raise NotImplementedError


class _PathTerm(Term):
    """The pull along a path and its fade, and the cap on the pull towards it."""

    def __init__(self, spec: LinePotential | ArcPotential) -> None:
        super().__init__(spec)
        # each field read once: a pydantic attribute is a Python look-up
        self.ka = spec.ka
        self.length = spec.length
        self.stop = spec.stop_at_end
        self.fade = spec.fade_length
        pull_max = spec.lateral_pull_max
        self.capped = pull_max is not None
        self.pull_max = 0.0 if pull_max is None else pull_max

    def pull(self, s: float) -> tuple[float, float]:
        return _pull(s, self.ka, self.length, self.stop, self.fade)

    def cap(self, k: float, terms: int) -> float:
        """Error at which the pull of `terms` equal springs of stiffness k reaches the cap."""
        if not self.capped or k <= 0.0:
            return _NO_CAP
        return self.pull_max / (terms * k)


class _Line(_PathTerm):
    def __init__(self, spec: LinePotential) -> None:
        super().__init__(spec)
        h = self.h = spec.heading
        self.ch = math.cos(h)
        self.sh = math.sin(h)
        origin = spec.origin
        self.ox = origin.x
        self.oy = origin.y
        self.kc = spec.kc
        # unboxed (compiled, indexing a tuple[float, ...] boxes the index and the item)
        self.offs = vec[float](spec.lane_offsets)

    def value_gradient(
        self, x: float, y: float, th: float, w: _Wheels
    ) -> tuple[float, float, float, float]:
        h, ch, sh = self.h, self.ch, self.sh
        dx, dy = x - self.ox, y - self.oy
        s = ch * dx + sh * dy
        lateral = -sh * dx + ch * dy
        kc = self.kc
        n = w.n
        # (8.2)'s sum 1/2 Kc sum_i e_i^2 split exactly into the wheels' mean offset from their
        # lanes and each wheel's offset from that mean: 1/2 n Kc e_m^2 + 1/2 Kc sum_i (e_i -
        # e_m)^2. lateral_pull_max caps the first, the pull towards the path; the second, which
        # aligns the body with the lanes, is bounded by the layout and stays (8.2)'s. (Capping
        # each wheel's term instead left a plateau facing against the line: the left and right
        # wheels, each more than the cap from its lane on opposite sides, cancel in both force
        # and torque.)
        se = se2 = sd = sed = 0.0  # sums of e_i, e_i^2, de_i/dtheta, e_i de_i/dtheta
        offs, kap, gam = self.offs, w.kappa, w.gamma
        for i in range(n):
            kappa = kap[i]
            a = th + gam[i] - h
            e = lateral + kappa * math.sin(a) - offs[i]
            de = kappa * math.cos(a)
            se += e
            se2 += e * e
            sd += de
            sed += e * de
        e_m = se / n
        u, f_m = _huber(e_m, n * kc, self.cap(kc, n))
        u += 0.5 * kc * (se2 - n * e_m * e_m)
        gth = f_m * sd / n + kc * (sed - e_m * sd)
        a_val, a_der = self.pull(s)
        gx = f_m * (-sh) + a_der * ch
        gy = f_m * ch + a_der * sh
        return u + a_val, gx, gy, gth

    def progress(self, x: float, y: float) -> float:
        return self.ch * (x - self.ox) + self.sh * (y - self.oy)


class _Arc(_PathTerm):
    def __init__(self, spec: ArcPotential) -> None:
        super().__init__(spec)
        center = spec.center
        self.cx = center.x
        self.cy = center.y
        self.r0 = spec.radius
        self.kc = spec.kc_value
        form = spec.form
        self.inter_row = form == "inter_row"
        self.heading = form == "heading"
        self.offs = vec[float](spec.offsets)
        # +-1.0, the int's value (the arithmetic below is the same in floats)
        self.d = float(spec.direction)
        start = spec.start_angle
        self.resolved = start is not None
        self.start = 0.0 if start is None else start
        # Half the angle not covered by the arc lies "before" its start, half "after" its end.
        self.margin = max(TWO_PI - spec.sweep, 0.5) / 2.0
        kth = self.kth = spec.kth
        self.heading_offset = spec.heading_offset
        cap = spec.heading_pull_max
        self.heading_cap = _NO_CAP if cap is None or kth <= 0.0 else cap / kth
        self.feedforward = spec.curvature_feedforward

    def angle(self, psi: float) -> float:
        """Angle travelled along the arc from its start to psi (the angle of the position about
        the centre), in [-margin, 2 pi - margin)."""
        start = self.start if self.resolved else psi
        m = self.margin
        d = self.d * (psi - start)
        return _fmod_2pi(_fmod_2pi(d + m) + TWO_PI) - m

    def value_gradient(
        self, x: float, y: float, th: float, w: _Wheels
    ) -> tuple[float, float, float, float]:
        rx, ry = x - self.cx, y - self.cy
        r2 = rx * rx + ry * ry
        if r2 < 1e-12:
            # The centre is the potential's singular point (thesis 7.5.1): no defined direction.
            return 0.0, 0.0, 0.0, 0.0
        r = math.sqrt(r2)
        r0 = self.r0
        dpsi_x, dpsi_y = -ry / r2, rx / r2
        u = 0.0
        gx = gy = gth = 0.0
        kc = self.kc
        if self.inter_row:
            # As the line's: the pull towards the path (the wheels' mean offset from their
            # rings) capped, each wheel's offset from that mean (7.19)'s own.
            n = w.n
            se = se2 = 0.0
            sx = sy = st = sex = sey = set_ = 0.0  # sums of grad e_i and of e_i grad e_i
            offs, kap, gam = self.offs, w.kappa, w.gamma
            for i in range(n):
                kappa = kap[i]
                a = th + gam[i]
                ca, sa = math.cos(a), math.sin(a)
                wx, wy = rx + kappa * ca, ry + kappa * sa
                wr = math.hypot(wx, wy)
                e = wr - (r0 + offs[i])
                se += e
                se2 += e * e
                if wr < 1e-12:
                    continue  # a wheel on the centre: its ring's direction is undefined
                ex, ey = wx / wr, wy / wr
                et = kappa * (-wx * sa + wy * ca) / wr
                sx += ex
                sy += ey
                st += et
                sex += e * ex
                sey += e * ey
                set_ += e * et
            e_m = se / n
            u, f_m = _huber(e_m, n * kc, self.cap(kc, n))
            u += 0.5 * kc * (se2 - n * e_m * e_m)
            gx = f_m * sx / n + kc * (sex - e_m * sx)
            gy = f_m * sy / n + kc * (sey - e_m * sy)
            gth = f_m * st / n + kc * (set_ - e_m * st)
        psi = math.atan2(ry, rx)
        s = r0 * self.angle(psi)
        a_val, a_der = self.pull(s)
        d = self.d
        if self.heading:
            ur, fr = _huber(r - r0, kc, self.cap(kc, 1))
            u += ur
            gx += fr * rx / r
            gy += fr * ry / r
            tangent = psi + d * 0.5 * math.pi + self.heading_offset
            # d(theta_ref)/dx, d(theta_ref)/dy
            tx, ty = dpsi_x, dpsi_y
            kth = self.kth
            if self.feedforward and kth > 0.0:
                # The twist follows (g_x, g_y, g_theta) (7.13): turning at v/r0 on the circle
                # needs g_theta = g_t / r0, with g_t = (P r0 - Kth ff) / r0 the tangential
                # gradient of the pull and of this term itself, whence ff = P r0 / (Kth (r0^2 +
                # 1)). It is taken at r0, not r, so that it adds no radial gradient (which would
                # shift the equilibrium off the circle).
                den = kth * (r0 * r0 + 1.0)
                ff = -d * a_der * r0 / den
                tangent += ff
                # d(a_der)/ds is ka/fade inside the fade, 0 elsewhere; ds/dpsi = r0 * d.
                a2 = _pull_curvature(s, self.ka, self.length, self.stop, self.fade)
                dff_dpsi = -d * a2 * r0 * d * r0 / den
                tx += dff_dpsi * dpsi_x
                ty += dff_dpsi * dpsi_y
            eth = wrap_angle(th - tangent)
            uh, fh = _huber(eth, kth, self.heading_cap)
            u += uh
            gx -= fh * tx
            gy -= fh * ty
            gth += fh
        ds = a_der * r0 * d
        return u + a_val, gx + ds * dpsi_x, gy + ds * dpsi_y, gth

    def progress(self, x: float, y: float) -> float:
        rx, ry = x - self.cx, y - self.cy
        return self.r0 * self.angle(math.atan2(ry, rx))


class _Point(Term):
    def __init__(self, spec: PointPotential) -> None:
        super().__init__(spec)
        self.kx, self.ky, self.kt = spec.kp
        target = spec.target
        self.tx = target.x
        self.ty = target.y
        self.tt = target.theta
        max_pull = spec.max_pull
        self.capped = max_pull is not None
        # Huber in the Kp metric: the pull never exceeds max_pull.
        self.rho0 = 0.0 if max_pull is None else max_pull / math.sqrt(max(self.kx, self.ky))

    def value_gradient(
        self, x: float, y: float, th: float, w: _Wheels
    ) -> tuple[float, float, float, float]:
        kx, ky, kt = self.kx, self.ky, self.kt
        ex, ey = x - self.tx, y - self.ty
        et = wrap_angle(th - self.tt)
        rho2 = kx * ex * ex + ky * ey * ey
        scale = 1.0
        u_t = 0.5 * rho2
        if self.capped:
            rho0 = self.rho0
            rho = math.sqrt(rho2)
            if rho > rho0:
                scale = rho0 / rho
                u_t = rho0 * rho - 0.5 * rho0 * rho0
        return u_t + 0.5 * kt * et * et, scale * kx * ex, scale * ky * ey, kt * et

    def progress(self, x: float, y: float) -> float:
        return -math.hypot(x - self.tx, y - self.ty)


class _Sum(Term):
    def __init__(self, spec: SumPotential) -> None:
        super().__init__(spec)
        self.terms = [_new_term(term) for term in spec.terms]

    def value_gradient(
        self, x: float, y: float, th: float, w: _Wheels
    ) -> tuple[float, float, float, float]:
        u = gx = gy = gt = 0.0
        for term in self.terms:
            ui, ax, ay, at = term.value_gradient(x, y, th, w)
            u += ui
            gx += ax
            gy += ay
            gt += at
        return u, gx, gy, gt

    def progress(self, x: float, y: float) -> float:
        return self.terms[0].progress(x, y)


def _new_term(spec: Potential) -> Term:
    if isinstance(spec, LinePotential):
        return _Line(spec)
    if isinstance(spec, ArcPotential):
        return _Arc(spec)
    if isinstance(spec, PointPotential):
        return _Point(spec)
    if isinstance(spec, SumPotential):
        return _Sum(spec)
    raise TypeError(f"unknown potential {type(spec).__name__}")


class _Terms:
    """The terms of the specs seen, per spec object (the specs are frozen); the last two
    looked up first (each tick the controller's and the leg sequencer's, which may differ).
    And the wheels of the layout last evaluated with."""

    def __init__(self) -> None:
        self.last: Term | None = None
        self.before: Term | None = None
        self.table: dict[int, Term] = {}
        self.wheels: _Wheels | None = None
        # `shifted`'s: the line's own term, moved across, and its origin before the move
        self.moved: _Line | None = None
        self.ox = self.oy = 0.0

    def wheels_of(self, layout: Layout) -> _Wheels:
        w = self.wheels
        if w is None or w.layout is not layout:
            w = self.wheels = _Wheels(layout)
        return w

    def of(self, spec: Potential) -> Term:
        t = self.last
        if t is not None and t.spec is spec:
            return t
        t = self.before
        if t is not None and t.spec is spec:
            return t
        t = self.table.get(id(spec))
        if t is None or t.spec is not spec:
            if len(self.table) > 256:
                self.table.clear()
            t = self.table[id(spec)] = _new_term(spec)
        self.before = self.last
        self.last = t
        return t

    def shifted(self, line: LinePotential, shift: float) -> Term:
        t = self.moved
        if t is None or t.spec is not line:
            t = self.moved = _Line(line)  # its own, not the cached one: it is moved
            self.ox, self.oy = t.ox, t.oy
        # rows.shifted's origin, o.x - sin(h) * shift, o.y + cos(h) * shift (two products:
        # cheaper than remembering the last shift), finite as its Point2D must be
        ox = self.ox - t.sh * shift
        oy = self.oy + t.ch * shift
        if not (abs(ox) < _INF and abs(oy) < _INF):  # math.isfinite: a Python call, compiled
            raise ValueError(f"a line moved {shift} m across has no finite origin")
        t.ox, t.oy = ox, oy
        return t


_TERMS: Final = _Terms()

"""Energy shaping, damping injection, integral action and adaptive damping (thesis ch. 7).

Pure: `pbc_step(measured, potential, settings, state, params, dt)` returns the four
propulsion voltages, the steering command (the two wheels that define the ICR and their
reference angles) and the controller's next state. With g = dU/dchi at the estimated pose,
Sigma from the measured steering angles and X = C2 Sigma (7.7):

    tau_es = -X r_w (Sigma^T R g) / (Sigma^T C2^T X)           (7.4 with 7.7)
    tau_di = -k_d phidot                                         (7.1, damping injection)
    tau_I  = -k_d k_I (Upsilon X / r_w)(p1 - p_I),  p_Idot = -Upsilon Sigma^T R g   (7.16-7.17)
    k_d'   = (v - v_ref) / T_d,  k_d >= k_d,min                  (7.5.3)
    beta_i = angle(g_xy + kappa_i g_theta e_i) - theta  nearest modulo pi      (7.13)
    V      = (tau + D2_est phidot) / D1, saturated              (the voltage trick, 5.10)

Gravity feed-forward (`gravity_compensation`, off in the thesis's law): on a slope the reduced
dynamics (5.6) gain Upsilon Sigma^T R F_ext, with R F_ext = -m g (sin pitch, sin roll, 0) in
the body frame as the tilt sensor sees it. The torque along the same distribution X,

    tau_g = -X r_w (Sigma^T R F_ext) / (Sigma^T C2^T X),

cancels it exactly: energy shaping against the physical potential m g h.

Integral action starts once |p1| <= integral_p1_bound and the whole pull |g| <=
integral_force_bound, and stays on (anti-windup: the thesis neither updates p_I nor feeds it
back before); its own force is clamped to integral_force_bound. The optional friction
compensation feeds the estimated static friction forward (see `ControllerSettings`); at 0 this
is the thesis's law.

Feasible steering (`feasible_steering`, off in the thesis's law): (7.13) gives each wheel its
angle on its own, nearest modulo pi to where it is. Far from those angles that asks for steering
the four wheels cannot follow together (a reference 90 degrees off flips by pi as the pull
turns; the ICR sweeps past a wheel that would have to turn faster than its motor). Instead the
configuration is moved as a whole: the twist direction Sigma_ref = +-R g / |R g| of (7.13), its
sign (the branch modulo pi of all four wheels at once) kept with hysteresis, and the command is
the configuration on the great circle from the present Sigma towards it that no wheel is more
than steer_rate_max / steer_gain from: each steering loop is asked for at most its rate limit,
all in proportion, so the wheels stay on one ICR. Once within that of (7.13) it is (7.13).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Final, NamedTuple

from librt.vecs import vec

from protocol.control import ControllerSettings
from protocol.potentials import ArcPotential, LinePotential, Potential, SumPotential
from protocol.vehicle import VehicleParams
from vehicle_agent.control.potentials import (
    Term,
    layout_of,
    shifted_term,
    term_of,
    term_value_gradient,
)
from vehicle_agent.model.dynamics import GRAVITY
from vehicle_agent.model.kinematics import (
    PAIR_12,
    Geometry,
    Kin,
    choose_pair,
    geometry_of,
    kin_at,
    nearest_mod_pi,
)

Vec3 = tuple[float, float, float]
Vec4 = tuple[float, float, float, float]

# Below this |p1| [sqrt(J)] the friction compensation acts along the pull, not the motion.
_P1_MOVING: Final = 0.05
_GRAD_EPS: Final = 1e-9
# A wheel this close to the ICR (squared speed per unit twist) rolls at any angle.
_AT_ICR: Final = 1e-9
# Feasible steering: the branch of the configuration flips only once the other one is nearer
# by this (cosine of the angle from the present twist: about 12 degrees past the perpendicular).
_BRANCH_HYSTERESIS: Final = 0.2
# Bisection steps for the furthest feasible configuration (the angle to go / 2^n).
_BISECTIONS: Final = 8
# Compiled, a Final is a C static: calling it skips the look-up of the name on its module or
# type (math.atan2 has no native form; tuple.__new__ builds the NamedTuples, see pbc_step).
_ATAN2: Final = math.atan2
_TUPLE_NEW: Final = tuple.__new__


class Measured(NamedTuple):
    """What the controller is given each tick: the estimated pose and speed, and the steering
    encoders and wheel tachometers as measured. beta, phidot: shape (4,).

    kin and pair, if given, are the kinematics the estimator already derived from these
    encoder readings (so they are not computed twice); the controller aligns their sign.
    tilt: (pitch, roll) [rad] from the tilt sensor (nose up, left side up), if there is one.
    """

    x: float
    y: float
    theta: float
    speed: float
    beta: Vec4
    phidot: Vec4
    kin: Kin | None = None
    pair: tuple[int, int] | None = None
    tilt: tuple[float, float] | None = None


class ControllerState(NamedTuple):
    """kd: present damping; p_i: the integral state (7.16); integral_on: latched anti-windup switch;
    sigma: the twist direction's sign reference; pair: wheels defining the ICR; branch: the sign
    of the steering target relative to R g (feasible steering; 0 = not chosen yet)."""

    kd: float
    p_i: float = 0.0
    integral_on: bool = False
    sigma: Vec3 = (1.0, 0.0, 0.0)
    pair: tuple[int, int] = PAIR_12
    branch: float = 0.0


class Command(NamedTuple):
    """The controller's output for one tick.

    volts (4,) propulsion voltages; pair and pair_refs: the steering command, the two wheels
    that define the ICR and their reference angles; beta_ref (4,) all four references (7.13);
    tau (4,) the torques asked for; p1 the momentum estimate; grad the potential's gradient;
    steer_error: the largest angle [rad] from a wheel to where the steering is going ((7.13),
    of which beta_ref may be a feasible step).
    """

    volts: Vec4
    pair: tuple[int, int]
    pair_refs: tuple[float, float]
    beta_ref: Vec4
    tau: Vec4
    p1: float
    grad: Vec3
    steer_error: float = 0.0


DEFAULT_KD = 8.0

# C statics (compiled) for pbc_step's return, not look-ups in the module's namespace
_COMMAND: Final = Command
_STATE: Final = ControllerState


class _Wheels:
    """The wheels' body positions (px_i, py_i) as unboxed vectors (compiled, indexing the
    geometry's fixed-length tuples re-boxes them)."""

    def __init__(self, g: Geometry) -> None:
        self.px = vec[float](g.px)
        self.py = vec[float](g.py)


class _Consts:
    """A leg's settings and the vehicle's constants as plain attributes, read once per
    settings object (compiled, a native class: each pydantic attribute is a Python look-up;
    both models are frozen)."""

    def __init__(self, settings: ControllerSettings, params: VehicleParams) -> None:
        self.settings = settings
        self.params = params
        self.geom = geometry_of(params)
        self.wheels = _Wheels(self.geom)
        self.layout = layout_of(params)
        self.ki = settings.ki
        self.p1_bound = settings.integral_p1_bound
        self.force_bound = settings.integral_force_bound
        self.aligned = settings.aligned_propulsion
        self.align_angle = settings.align_angle
        self.friction = settings.friction_compensation
        self.gravity = settings.gravity_compensation
        self.v_ref = settings.v_ref
        self.td = settings.td
        self.kd_min = settings.kd_min
        self.kd_max = settings.kd_max
        self.feasible = settings.feasible_steering
        self.r_w = params.r_w
        self.tau_s0 = params.tau_s0
        self.lead = params.steer_rate_max / params.steer_gain
        self.weight = params.mass * GRAVITY
        self.d1 = params.d1
        self.d2 = params.d2
        self.v_max = params.voltage_max


class _ConstsCache:
    """The constants per settings object; the last ones looked up first (a leg's settings
    are the same object tick after tick)."""

    def __init__(self) -> None:
        self.last: _Consts | None = None
        self.table: dict[int, _Consts] = {}

    def of(self, settings: ControllerSettings, params: VehicleParams) -> _Consts:
        c = self.last
        if c is not None and c.settings is settings and c.params is params:
            return c
        c = self.table.get(id(settings))
        if c is None or c.settings is not settings or c.params is not params:
            if len(self.table) > 256:
                self.table.clear()
            c = self.table[id(settings)] = _Consts(settings, params)
        self.last = c
        return c


_CONSTS: Final = _ConstsCache()


def _consts_of(settings: ControllerSettings, params: VehicleParams) -> _Consts:
    return _CONSTS.of(settings, params)


def _pull_of(potential: Potential) -> float | None:
    if isinstance(potential, LinePotential | ArcPotential):
        return potential.ka
    if isinstance(potential, SumPotential):
        for term in potential.terms:
            ka = _pull_of(term)
            if ka is not None:
                return ka
    return None


def starting_kd(settings: ControllerSettings, potential: Potential, params: VehicleParams) -> float:
    """k_d to start a leg with: the settings' own, or (kd None) the steady-state damping for
    v_ref under the potential's pull, Ka r_w^2 / (n_wheels v_ref), clamped to the bounds."""
    if settings.kd is not None:
        return settings.kd
    ka = _pull_of(potential)
    if settings.v_ref is None or ka is None or ka == 0.0:
        return DEFAULT_KD
    kd = ka * params.r_w**2 / (len(params.wheels) * settings.v_ref)
    return min(settings.kd_max, max(settings.kd_min, kd))


def initial_state(
    settings: ControllerSettings,
    potential: Potential,
    params: VehicleParams,
    beta: Sequence[float] | None = None,
) -> ControllerState:
    """A fresh controller state for a leg; with `beta`, the wheel pair and the sign reference
    are taken from the present steering configuration."""
    kd = starting_kd(settings, potential, params)
    if beta is None:
        return ControllerState(kd=kd)
    pair = choose_pair(beta, PAIR_12, params)
    kin = kin_at(list(beta), pair, geometry_of(params), None)
    return ControllerState(kd=kd, sigma=kin.sigma, pair=pair)


def torques_to_volts(
    tau: Sequence[float],
    phidot: Sequence[float],
    params: VehicleParams,
    d2_estimate: float | None = None,
) -> Vec4:
    """The voltage trick (5.10 inverted): V = (tau + D2_est phidot) / D1, saturated."""
    d2 = params.d2 if d2_estimate is None else d2_estimate
    vmax, d1 = params.voltage_max, params.d1
    return (
        _volt(float(tau[0]), float(phidot[0]), d2, vmax, d1),
        _volt(float(tau[1]), float(phidot[1]), d2, vmax, d1),
        _volt(float(tau[2]), float(phidot[2]), d2, vmax, d1),
        _volt(float(tau[3]), float(phidot[3]), d2, vmax, d1),
    )


def _volt(tau: float, phidot: float, d2: float, vmax: float, d1: float) -> float:
    v = (tau + d2 * phidot) / d1
    return vmax if v > vmax else (-vmax if v < -vmax else v)


def steering_references(
    grad: Sequence[float], theta: float, beta_now: Sequence[float], params: VehicleParams
) -> Vec4:
    """(7.13): each wheel along g_xy + kappa_i g_theta e_i, nearest modulo pi to its present
    angle; with no gradient the wheels hold their angles."""
    beta = (float(beta_now[0]), float(beta_now[1]), float(beta_now[2]), float(beta_now[3]))
    r = _steering_references(
        float(grad[0]),
        float(grad[1]),
        float(grad[2]),
        theta,
        math.cos(theta),
        math.sin(theta),
        beta,
        _Wheels(geometry_of(params)),
    )
    return (r[0], r[1], r[2], r[3])


def _steering_references(
    gx: float, gy: float, gt: float, theta: float, c: float, s: float, b: Vec4, w: _Wheels
) -> tuple[float, float, float, float, float]:
    """(7.13)'s four references and the largest angle from a wheel to its own; c, s: cos and
    sin of theta."""
    px, py = w.px, w.py
    r0 = _reference(gx, gy, gt, theta, c, s, px[0], py[0], b[0])
    r1 = _reference(gx, gy, gt, theta, c, s, px[1], py[1], b[1])
    r2 = _reference(gx, gy, gt, theta, c, s, px[2], py[2], b[2])
    r3 = _reference(gx, gy, gt, theta, c, s, px[3], py[3], b[3])
    err = max(0.0, abs(r0 - b[0]))
    err = max(err, abs(r1 - b[1]))
    err = max(err, abs(r2 - b[2]))
    err = max(err, abs(r3 - b[3]))
    return r0, r1, r2, r3, err


def _reference(
    gx: float,
    gy: float,
    gt: float,
    theta: float,
    c: float,
    s: float,
    px: float,
    py: float,
    b: float,
) -> float:
    # kappa_i e_i = kappa_i (-sin(theta + gamma_i), cos(theta + gamma_i)) from the wheel's body
    # position (px, py) rotated by theta.
    ex = -(s * px + c * py)
    ey = c * px - s * py
    vx = gx + ex * gt
    vy = gy + ey * gt
    if vx * vx + vy * vy < _GRAD_EPS:
        return b
    return nearest_mod_pi(_ATAN2(vy, vx) - theta, b)


def _config_angles(
    sx: float, sy: float, st: float, b: Vec4, w: _Wheels
) -> tuple[float, float, float, float, float]:
    """The wheel angles of the body twist direction (sx, sy, st), each nearest modulo pi to
    `b`, and the largest change from `b`. A wheel at the ICR keeps its angle. (Four wheels
    written out: compiled, the five floats come back unboxed.)"""
    px, py = w.px, w.py
    a0 = _wheel_angle(sx, sy, st, px[0], py[0], b[0])
    a1 = _wheel_angle(sx, sy, st, px[1], py[1], b[1])
    a2 = _wheel_angle(sx, sy, st, px[2], py[2], b[2])
    a3 = _wheel_angle(sx, sy, st, px[3], py[3], b[3])
    worst = max(0.0, abs(a0 - b[0]))
    worst = max(worst, abs(a1 - b[1]))
    worst = max(worst, abs(a2 - b[2]))
    worst = max(worst, abs(a3 - b[3]))
    return a0, a1, a2, a3, worst


def _wheel_angle(sx: float, sy: float, st: float, px: float, py: float, b: float) -> float:
    vx = sx - py * st
    vy = sy + px * st
    return b if vx * vx + vy * vy < _AT_ICR else nearest_mod_pi(_ATAN2(vy, vx), b)


def feasible_references(
    grad: Sequence[float],
    theta: float,
    beta_now: Sequence[float],
    sigma_now: Sequence[float],
    branch: float,
    params: VehicleParams,
) -> tuple[Vec4, float, float]:
    """Feasible steering (see the module docstring): the references, the largest angle from a
    wheel to (7.13)'s configuration, and the branch (+-1) the target was taken on.

    `sigma_now` is the present unit twist direction (sign-continuous), `branch` the last
    tick's (0: none yet)."""
    r = _feasible_references(
        float(grad[0]),
        float(grad[1]),
        float(grad[2]),
        math.cos(theta),
        math.sin(theta),
        (float(beta_now[0]), float(beta_now[1]), float(beta_now[2]), float(beta_now[3])),
        (float(sigma_now[0]), float(sigma_now[1]), float(sigma_now[2])),
        branch,
        _Wheels(geometry_of(params)),
        params.steer_rate_max / params.steer_gain,
    )
    return (r[0], r[1], r[2], r[3]), r[4], r[5]


def _feasible_references(
    gx: float,
    gy: float,
    gt: float,
    c: float,
    s: float,
    b: Vec4,
    sig: Vec3,
    branch: float,
    w: _Wheels,
    lead: float,
) -> tuple[float, float, float, float, float, float]:
    """`feasible_references`' four references, the angle to (7.13) and the branch, as six
    floats (compiled, unboxed). c, s: cos and sin of the heading."""
    # (7.13) as a body twist direction: R g (each wheel along its own velocity under it)
    bx, by, bt = c * gx + s * gy, -s * gx + c * gy, gt
    n = math.sqrt(bx * bx + by * by + bt * bt)
    b0, b1, b2, b3 = b
    if n * n < _GRAD_EPS:
        return b0, b1, b2, b3, 0.0, branch
    ux, uy, ut = bx / n, by / n, bt / n
    s0, s1, s2 = sig
    dot = s0 * ux + s1 * uy + s2 * ut
    if branch == 0.0:
        branch = 1.0 if dot >= 0.0 else -1.0
    elif branch * dot < -_BRANCH_HYSTERESIS:
        branch = -branch
    tx, ty, tt = branch * ux, branch * uy, branch * ut
    goal = _config_angles(tx, ty, tt, b, w)
    err = goal[4]
    if err <= lead:
        return goal[0], goal[1], goal[2], goal[3], err, branch
    # Along the great circle from sig to the target, the furthest configuration that every
    # wheel is within `lead` of: cos(a) sig + sin(a) w, w the unit tangent towards the target.
    cos_a = max(-1.0, min(1.0, branch * dot))
    wx, wy, wt = tx - cos_a * s0, ty - cos_a * s1, tt - cos_a * s2
    wn = math.sqrt(wx * wx + wy * wy + wt * wt)
    best = goal
    if wn > 1e-12:
        wx, wy, wt = wx / wn, wy / wn, wt / wn
        alpha = math.acos(cos_a)
        lo, hi = 0.0, 1.0
        found = False
        for _ in range(_BISECTIONS):
            mid = 0.5 * (lo + hi)
            ca, sa = math.cos(alpha * mid), math.sin(alpha * mid)
            cand = _config_angles(ca * s0 + sa * wx, ca * s1 + sa * wy, ca * s2 + sa * wt, b, w)
            if cand[4] <= lead:
                lo, best, found = mid, cand, True
            else:
                hi = mid
                if not found:
                    best = cand
    # No step is small enough for every wheel when one is at (or next to) the ICR: on the way
    # out its line is wherever the ICR leaves it. It turns there at its rate limit (a wheel
    # at the ICR barely rolls) while the others move by the smallest step.
    return (
        max(b0 - lead, min(b0 + lead, best[0])),
        max(b1 - lead, min(b1 + lead, best[1])),
        max(b2 - lead, min(b2 + lead, best[2])),
        max(b3 - lead, min(b3 + lead, best[3])),
        err,
        branch,
    )


def alignment(sig_rg: float, gx: float, gy: float, gt: float, angle: float) -> float:
    """The share of the energy shaping kept while the twist is phi from (7.13)'s: 1 at phi = 0,
    falling as cos(phi) does to 0 at phi = `angle` and beyond (cos(phi) = |Sigma^T R g| / |g|,
    Sigma being a unit vector)."""
    g2 = gx * gx + gy * gy + gt * gt
    if g2 < _GRAD_EPS:
        return 1.0
    cos_phi = abs(sig_rg) / math.sqrt(g2)
    c0 = math.cos(angle)
    return max(0.0, min(1.0, (cos_phi - c0) / (1.0 - c0)))


def gravity_body_force(tilt: tuple[float, float], params: VehicleParams) -> tuple[float, float]:
    """Gravity's pull [N] in the body frame on a vehicle pitched and rolled by `tilt` [rad]."""
    return _body_force(tilt, params.mass * GRAVITY)


def _body_force(tilt: tuple[float, float], w: float) -> tuple[float, float]:
    return (-w * math.sin(tilt[0]), -w * math.sin(tilt[1]))


def _friction(tau: float, f: float, x: float) -> float:
    """tau plus the friction feed-forward f on a wheel whose share of the twist is x."""
    return tau + f * math.copysign(1.0, x) * min(1.0, abs(x) * 1e3)


def pbc_step(
    m: Measured,
    potential: Potential,
    settings: ControllerSettings,
    state: ControllerState,
    params: VehicleParams,
    dt: float,
    *,
    d2_estimate: float | None = None,
    tau_s0_estimate: float | None = None,
) -> tuple[Command, ControllerState]:
    """One control tick. See the module docstring for the law."""
    return _step(m, term_of(potential), settings, state, params, dt, d2_estimate, tau_s0_estimate)


def pbc_row_step(
    m: Measured,
    line: LinePotential,
    shift: float,
    settings: ControllerSettings,
    state: ControllerState,
    params: VehicleParams,
    dt: float,
) -> tuple[Command, ControllerState]:
    """`pbc_step` on `vehicle_agent.estimation.rows.shifted(line, shift)`, the lane's line
    on the rows as sown, without building that potential (the same floats)."""
    return _step(m, shifted_term(line, shift), settings, state, params, dt, None, None)


def _step(
    m: Measured,
    term: Term,
    settings: ControllerSettings,
    state: ControllerState,
    params: VehicleParams,
    dt: float,
    d2_estimate: float | None,
    tau_s0_estimate: float | None,
) -> tuple[Command, ControllerState]:
    """`pbc_step` on the potential read into `term`."""
    consts = _consts_of(settings, params)
    theta = m.theta
    # the wheels' quantities as four floats each (compiled, unboxed; lists would box them)
    beta = m.beta
    _u, gx, gy, gt = term_value_gradient(term, m.x, m.y, theta, consts.layout)
    mkin = m.kin
    pair = m.pair
    if mkin is not None and pair is not None:
        kin = mkin
        ref = state.sigma
        sx, sy, st = kin.sigma
        x0, x1, x2, x3 = kin.x
        if sx * ref[0] + sy * ref[1] + st * ref[2] < 0.0:
            sx, sy, st = -sx, -sy, -st
            x0, x1, x2, x3 = -x0, -x1, -x2, -x3
    else:
        pair = choose_pair(beta, state.pair, params)
        kin = kin_at(beta, pair, consts.geom, state.sigma)
        sx, sy, st = kin.sigma
        x0, x1, x2, x3 = kin.x
    ups = kin.upsilon
    r_w = consts.r_w
    c, s = math.cos(theta), math.sin(theta)
    # Sigma^T R g: the gradient's component along the allowed motion.
    sig_rg = sx * (c * gx + s * gy) + sy * (-s * gx + c * gy) + st * gt
    w0, w1, w2, w3 = m.phidot
    xx = x0 * x0 + x1 * x1 + x2 * x2 + x3 * x3
    xphi = x0 * w0 + x1 * w1 + x2 * w2 + x3 * w3
    # p1 from the tachometers: phidot = X Upsilon p1 / r_w, least squares.
    p1 = r_w * xphi / (ups * xx)

    kd = state.kd
    p_i, on = state.p_i, state.integral_on
    ki = consts.ki
    if ki > 0.0 and not on:
        # The whole pull, not its part along the present motion (Sigma^T R g): with the wheels
        # across the pull that part is small however far the target is. |g| is the most any
        # unit Sigma can see (7.12), what the pull along the motion becomes once the wheels
        # are on (7.13).
        pull = math.sqrt(gx * gx + gy * gy + gt * gt)
        on = abs(p1) <= consts.p1_bound and pull <= consts.force_bound

    es = -r_w * sig_rg / xx
    share = 1.0
    if consts.aligned:
        share = alignment(sig_rg, gx, gy, gt, consts.align_angle)
        es *= share
    t0, t1, t2, t3 = es * x0 - kd * w0, es * x1 - kd * w1, es * x2 - kd * w2, es * x3 - kd * w3

    if on:
        p_i += dt * (-ups * sig_rg)
        # The integral's own force along the motion, kd kI Upsilon |X|^2 p_I / r_w^2, is held
        # within the largest disturbance it is meant to cancel.
        p_max = consts.force_bound * r_w * r_w / (kd * ki * ups * xx)
        p_i = max(-p_max, min(p_max, p_i))
        k = -kd * ki * ups / r_w * (p1 - p_i)
        t0, t1, t2, t3 = t0 + k * x0, t1 + k * x1, t2 + k * x2, t3 + k * x3

    if consts.friction > 0.0:
        ts0 = consts.tau_s0 if tau_s0_estimate is None else tau_s0_estimate
        if abs(p1) > _P1_MOVING:
            direction = 1.0 if p1 > 0.0 else -1.0
        else:
            # At rest: along the pull, faded in over the last 5 % of the breakaway force.
            pull = -ups * sig_rg
            pull *= share
            breakaway = ups * ts0 * (abs(x0) + abs(x1) + abs(x2) + abs(x3)) / r_w
            direction = max(-1.0, min(1.0, pull / (0.05 * breakaway + 1e-12)))
        f = consts.friction * ts0 * direction
        t0, t1 = _friction(t0, f, x0), _friction(t1, f, x1)
        t2, t3 = _friction(t2, f, x2), _friction(t3, f, x3)

    tilt = m.tilt
    if consts.gravity > 0.0 and tilt is not None:
        # tau_g (module docstring): along X, against gravity's pull along the motion
        fx, fy = _body_force(tilt, consts.weight)
        g = -consts.gravity * r_w * (sx * fx + sy * fy) / xx
        t0, t1, t2, t3 = t0 + g * x0, t1 + g * x1, t2 + g * x2, t3 + g * x3

    v_ref = consts.v_ref
    if v_ref is not None:
        # adapted only as far as the potential drives (a vehicle stopped to steer is not slow)
        kd += share * dt * (m.speed - v_ref) / consts.td
        kd = min(consts.kd_max, max(consts.kd_min, kd))

    d2 = consts.d2 if d2_estimate is None else d2_estimate
    vmax, d1 = consts.v_max, consts.d1
    volts = (
        _volt(t0, w0, d2, vmax, d1),
        _volt(t1, w1, d2, vmax, d1),
        _volt(t2, w2, d2, vmax, d1),
        _volt(t3, w3, d2, vmax, d1),
    )

    branch = state.branch
    sigma = (sx, sy, st)
    if consts.feasible:
        r0, r1, r2, r3, steer_err, branch = _feasible_references(
            gx, gy, gt, c, s, beta, sigma, branch, consts.wheels, consts.lead
        )
    else:
        r0, r1, r2, r3, steer_err = _steering_references(
            gx, gy, gt, theta, c, s, beta, consts.wheels
        )
    # boxed once each, as objects: compiled, every use of an unboxed tuple as an object
    # builds a new one (and picking a reference by the wheel's index would box it again)
    refs: tuple[object, ...] = (r0, r1, r2, r3)
    pair_obj: tuple[object, ...] = pair
    # positionally, by the tuple's own constructor (in the fields' order): compiled, the
    # NamedTuples' keywords and interpreted __new__ cost more than the rest of this return
    cmd: Command = _TUPLE_NEW(
        _COMMAND,
        (
            volts,  # volts
            pair_obj,  # pair
            (refs[pair[0]], refs[pair[1]]),  # pair_refs
            refs,  # beta_ref
            (t0, t1, t2, t3),  # tau
            p1,  # p1
            (gx, gy, gt),  # grad
            steer_err,  # steer_error
        ),
    )
    nxt: ControllerState = _TUPLE_NEW(_STATE, (kd, p_i, on, sigma, pair_obj, branch))
    return cmd, nxt

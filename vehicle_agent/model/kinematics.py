"""Kinematics of the 4WS4WD vehicle (thesis chapter 3, chapter 5 step 2).

Wheel i at polar (kappa_i, gamma_i), i.e. at (px_i, py_i) in the body frame B, steered to beta_i
relative to B. Free rolling (3.6): C1 rows [-sin b, cos b, kappa cos(b - gamma)];
rolling without slip (3.7): C2 rows [cos b, sin b, kappa sin(b - gamma)]; C1 R chidot = 0 and
C2 R chidot = r_w phidot.

The thesis lets wheels 1 and 2 define the instantaneous centre of rotation (ICR) and steers 3
and 4 to match. The twist direction Sigma spans ker C1; for the pair (1, 2) it is exactly the
thesis's Sigma(beta1, beta2) (= row2 x row1 of C1). It vanishes when the two rows coincide
(both wheels perpendicular to the line joining them: beta1 = beta2 = +-pi/2 on the square),
where the pair no longer fixes the ICR. Then:
- if the pair's wheels are parallel, the twist is the translation along them (the sideways crab
  of thesis figure 5.7);
- in closed loop the steering uses another pair, (1, 4), near that set (thesis remark p. 43):
  `choose_pair` switches with hysteresis, and wheels outside the pair follow the ICR.
Sigma's sign is kept continuous against a reference (its previous value), so the momentum p1
never changes sign because of a change of basis.

Internals use plain floats (this runs inside the simulator's integration step); the public
functions documented with shapes accept and return numpy arrays.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Final, NamedTuple

import numpy as np
from numpy.typing import NDArray

from protocol.vehicle import VehicleParams

PAIR_12 = (0, 1)
PAIR_14 = (0, 3)
_PAIRS: Final = (PAIR_12, PAIR_14)

# Conditioning (sine of the angle between the pair's C1 rows) below which a pair is switched
# away from, and the margin the other pair must beat it by (hysteresis).
SWITCH_BELOW: Final = 0.35
SWITCH_MARGIN: Final = 0.15
_PARALLEL_TOL: Final = 1e-12
_ICR_AT_WHEEL_TOL: Final = 1e-9
# Compiled, these are Python calls (mypyc has no native atan2, and a tuple subclass is built
# by tuple's own __new__): held once, each call skips a look-up
_ATAN2: Final = math.atan2
_TUPLE_NEW: Final = tuple.__new__

Vec3 = tuple[float, float, float]
Vec4 = tuple[float, float, float, float]
Array = NDArray[np.float64]


@dataclass(frozen=True)
class Geometry:
    """Constants derived once from VehicleParams for the hot path."""

    px: tuple[float, float, float, float]
    py: tuple[float, float, float, float]
    kappa: tuple[float, float, float, float]
    gamma: tuple[float, float, float, float]
    m: float  # m_f + 4 m_w
    m13: float  # M[0, 2] = -m_w sum kappa sin gamma
    m23: float  # M[1, 2] =  m_w sum kappa cos gamma
    m33: float  # j_f + m_w sum kappa^2
    jr2: float  # j_w_phi / r_w^2
    r_w: float

    @property
    def inertia(self) -> Array:
        """The constant inertia matrix M of section 3.3, shape (3, 3)."""
        return np.array(
            [[self.m, 0.0, self.m13], [0.0, self.m, self.m23], [self.m13, self.m23, self.m33]]
        )


_GEOM_CACHE: dict[int, tuple[VehicleParams, Geometry]] = {}


def geometry_of(params: VehicleParams) -> Geometry:
    """The hot-path constants of `params` (cached per params object: hashing a pydantic
    model costs more than the kinematics it serves)."""
    hit = _GEOM_CACHE.get(id(params))
    if hit is not None and hit[0] is params:
        return hit[1]
    geom = _geometry(params)
    if len(_GEOM_CACHE) > 256:
        _GEOM_CACHE.clear()
    _GEOM_CACHE[id(params)] = (params, geom)
    return geom


@functools.lru_cache(maxsize=64)
def _geometry(params: VehicleParams) -> Geometry:
    kap = tuple(w.kappa for w in params.wheels)
    gam = tuple(w.gamma for w in params.wheels)
    px = tuple(k * math.cos(g) for k, g in zip(kap, gam, strict=True))
    py = tuple(k * math.sin(g) for k, g in zip(kap, gam, strict=True))
    mw = params.m_w
    return Geometry(
        px=px,  # type: ignore[arg-type]
        py=py,  # type: ignore[arg-type]
        kappa=kap,  # type: ignore[arg-type]
        gamma=gam,  # type: ignore[arg-type]
        m=params.m_f + 4.0 * mw,
        m13=-mw * sum(py),
        m23=mw * sum(px),
        m33=params.j_f + mw * sum(k * k for k in kap),
        jr2=params.j_w_phi / params.r_w**2,
        r_w=params.r_w,
    )


class Kin(NamedTuple):
    """Kinematic quantities at one steering configuration.

    sigma: unit twist direction in B, sign-aligned with the reference it was computed against.
    upsilon: 1 / sqrt(Sigma^T Mbar Sigma) for this (unit) Sigma, so chidot_B = sigma*upsilon*p1.
    x: C2 Sigma, shape (4,): the power-minimising torque distribution (7.7); also
       phidot = x * upsilon * p1 / r_w.
    sxy: |(Sigma_x, Sigma_y)|, the translational part of the unit twist.
    """

    sigma: Vec3
    upsilon: float
    x: tuple[float, float, float, float]
    sxy: float


_KIN: Final = Kin  # compiled, a C static (the class's name is a look-up in the namespace)


def new_kin(sigma: Vec3, upsilon: float, x: tuple[float, float, float, float], sxy: float) -> Kin:
    """`Kin(sigma, upsilon, x, sxy)`, built by the tuple's own constructor: the same object,
    without the NamedTuple's interpreted `__new__` (compiled, that call is most of its cost;
    the hot path builds three a tick)."""
    return _TUPLE_NEW(_KIN, (sigma, upsilon, x, sxy))


def _c1_row(b: float, i: int, g: Geometry) -> Vec3:
    c, s = math.cos(b), math.sin(b)
    return (-s, c, g.px[i] * c + g.py[i] * s)


def as_vec4(b: Sequence[float]) -> Vec4:
    """`b`'s first four items as a fixed-length tuple: compiled, a 4-tuple is unboxed at once
    (indexing a Sequence is a generic look-up with a boxed index each)."""
    if isinstance(b, tuple) and len(b) == 4:
        return b
    return (b[0], b[1], b[2], b[3])


def _as_vec3(r: Sequence[float]) -> Vec3:
    """`as_vec4` of a 3-vector."""
    if isinstance(r, tuple) and len(r) == 3:
        return r
    return (r[0], r[1], r[2])


def _pair_trig(
    beta: Sequence[float], pair: tuple[int, int], g: Geometry
) -> tuple[Vec3, float, float, float, float, float]:
    """Raw twist direction of `pair` (row_j x row_i of C1), its conditioning (the sine of the
    angle between the two rows), and the pair's cosines and sines."""
    return _pair_trig4(as_vec4(beta), pair[0], pair[1], g)


def _pair_trig4(
    b: Vec4, i: int, j: int, g: Geometry
) -> tuple[Vec3, float, float, float, float, float]:
    """`_pair_trig` of the four angles `b` and the pair (i, j)."""
    bi, bj = _nth(b, i), _nth(b, j)
    ci, si = math.cos(bi), math.sin(bi)
    cj, sj = math.cos(bj), math.sin(bj)
    px, py = g.px, g.py
    ai = _nth(px, i) * ci + _nth(py, i) * si
    aj = _nth(px, j) * cj + _nth(py, j) * sj
    # row_i = (-si, ci, ai), row_j = (-sj, cj, aj); both have |(-s, c)| = 1
    s = (cj * ai - aj * ci, sj * ai - aj * si, cj * si - sj * ci)
    n = math.sqrt(s[0] * s[0] + s[1] * s[1] + s[2] * s[2])
    return s, n / math.sqrt((1.0 + ai * ai) * (1.0 + aj * aj)), ci, si, cj, sj


def _pair_sigma(beta: Sequence[float], pair: tuple[int, int], g: Geometry) -> tuple[Vec3, float]:
    """Raw twist direction of `pair` and its conditioning."""
    trig = _pair_trig(beta, pair, g)  # no star-unpacking: compiled, it builds a list
    return trig[0], trig[1]


def unit_sigma(
    beta: Sequence[float],
    pair: tuple[int, int],
    g: Geometry,
    ref: Sequence[float] | None,
    raw: tuple[Vec3, float] | None = None,
) -> Vec3:
    """Unit twist direction defined by `pair`, sign-aligned with `ref` (`raw`: the pair's
    already computed `_pair_sigma`)."""
    s, cond = _pair_sigma(beta, pair, g) if raw is None else raw
    if cond < _PARALLEL_TOL:
        # The pair's rows coincide: the wheels are parallel and both perpendicular to the line
        # joining them. Take the translation along them (the crab).
        b = beta[pair[0]]
        s = (math.cos(b), math.sin(b), 0.0)
    n = math.sqrt(s[0] * s[0] + s[1] * s[1] + s[2] * s[2])
    sx, sy, st = s[0] / n, s[1] / n, s[2] / n
    if ref is not None:
        r = _as_vec3(ref)
        if sx * r[0] + sy * r[1] + st * r[2] < 0.0:
            sx, sy, st = -sx, -sy, -st
    return (sx, sy, st)


def kin_from_sigma(sig: Vec3, beta: Sequence[float], g: Geometry) -> Kin:
    sx, sy, st = sig
    px, py = g.px, g.py
    b0, b1, b2, b3 = as_vec4(beta)
    # math.cos itself, not an alias: compiled, that is the C function, an alias a Python call
    c0, s0 = math.cos(b0), math.sin(b0)
    c1, s1 = math.cos(b1), math.sin(b1)
    c2, s2 = math.cos(b2), math.sin(b2)
    c3, s3 = math.cos(b3), math.sin(b3)
    x0 = c0 * sx + s0 * sy + (px[0] * s0 - py[0] * c0) * st
    x1 = c1 * sx + s1 * sy + (px[1] * s1 - py[1] * c1) * st
    x2 = c2 * sx + s2 * sy + (px[2] * s2 - py[2] * c2) * st
    x3 = c3 * sx + s3 * sy + (px[3] * s3 - py[3] * c3) * st
    xx = x0 * x0 + x1 * x1 + x2 * x2 + x3 * x3
    sms = g.m * (sx * sx + sy * sy) + 2.0 * st * (g.m13 * sx + g.m23 * sy) + g.m33 * st * st
    ups = 1.0 / math.sqrt(sms + g.jr2 * xx)
    return new_kin(sig, ups, (x0, x1, x2, x3), math.sqrt(sx * sx + sy * sy))


def kin_at(
    beta: Sequence[float], pair: tuple[int, int], g: Geometry, ref: Sequence[float] | None
) -> Kin:
    return kin_from_sigma(unit_sigma(beta, pair, g, ref), beta, g)


def nearest_mod_pi(angle: float, current: float) -> float:
    """The angle equal to `angle` modulo pi that lies nearest to `current`."""
    return current + (angle - current) - math.pi * round_half_even((angle - current) / math.pi)


def _wheel_angle(sig: Vec3, i: int, current: float, g: Geometry) -> float:
    px: tuple[float, ...] = g.px  # boxed once, as in _pair_trig
    py: tuple[float, ...] = g.py
    vx = sig[0] - py[i] * sig[2]
    vy = sig[1] + px[i] * sig[2]
    if vx * vx + vy * vy < _ICR_AT_WHEEL_TOL:
        return current  # the ICR is at this wheel: any angle rolls freely
    return nearest_mod_pi(math.atan2(vy, vx), current)


def follow_icr(
    beta: Sequence[float], pair: tuple[int, int], g: Geometry, ref: Sequence[float] | None
) -> tuple[list[float], Vec3]:
    """Steer the wheels outside `pair` to the ICR the pair defines.

    Returns the consistent four angles (the pair's own unchanged) and the unit Sigma.
    """
    out, kin = icr_config(beta, pair, g, ref)
    return out, kin.sigma


def icr_config(
    beta: Sequence[float], pair: tuple[int, int], g: Geometry, ref: Sequence[float] | None
) -> tuple[list[float], Kin]:
    """`follow_icr` and `kin_from_sigma` in one pass (`icr_steer` as a list and a Kin)."""
    b = as_vec4(beta)
    cfg = icr_steer(
        b,
        pair,
        _nth(b, pair[0]),
        _nth(b, pair[1]),
        g,
        (0.0, 0.0, 0.0) if ref is None else _as_vec3(ref),  # zero: flips nothing
    )
    return cfg.beta_list(), cfg.kin()


class IcrConfig:
    """A steering configuration consistent with one ICR and its kinematics, in plain floats:
    the four angles `beta` and the fields of `Kin` (the simulator's integration step builds a
    few a tick: compiled, a native class keeps its floats unboxed, where a Kin boxes each)."""

    def __init__(self, beta: Vec4, sigma: Vec3, upsilon: float, x: Vec4, sxy: float) -> None:
        self.beta = beta
        self.sigma = sigma
        self.upsilon = upsilon
        self.x = x
        self.sxy = sxy

    def angle(self, k: int) -> float:
        """beta[k]."""
        return _nth(self.beta, k)

    def kin(self) -> Kin:
        return new_kin(self.sigma, self.upsilon, self.x, self.sxy)

    def beta_list(self) -> list[float]:
        b = self.beta
        return [b[0], b[1], b[2], b[3]]

    def mean_kin(self, other: IcrConfig) -> IcrConfig:
        """This configuration's angles with the mean of its and `other`'s kinematics."""
        sa, sb, xa, xb = self.sigma, other.sigma, self.x, other.x
        return IcrConfig(
            self.beta,
            (0.5 * (sa[0] + sb[0]), 0.5 * (sa[1] + sb[1]), 0.5 * (sa[2] + sb[2])),
            0.5 * (self.upsilon + other.upsilon),
            (
                0.5 * (xa[0] + xb[0]),
                0.5 * (xa[1] + xb[1]),
                0.5 * (xa[2] + xb[2]),
                0.5 * (xa[3] + xb[3]),
            ),
            0.5 * (self.sxy + other.sxy),
        )


def config_of(beta: Sequence[float], kin: Kin) -> IcrConfig:
    """The IcrConfig of angles `beta` (4,) and their kinematics `kin`."""
    sig, x = kin.sigma, kin.x
    return IcrConfig(
        as_vec4(beta),
        (sig[0], sig[1], sig[2]),
        kin.upsilon,
        (x[0], x[1], x[2], x[3]),
        kin.sxy,
    )


def icr_steer(
    beta: Vec4, pair: tuple[int, int], bi: float, bj: float, g: Geometry, ref: Vec3
) -> IcrConfig:
    """The wheels of `pair` steered to (bi, bj), the others to the ICR they define (from their
    angles in `beta`), with the kinematics there (`ref`: Sigma's sign reference, (0, 0, 0) for
    none). The simulator's hot path: the followers' cosines and sines come from their velocity
    directions, not from trig; every quantity is a plain float.
    """
    i, j = pair
    px, py = g.px, g.py
    ci, si = math.cos(bi), math.sin(bi)
    cj, sj = math.cos(bj), math.sin(bj)
    # the pair's raw twist direction and conditioning, exactly as `_pair_trig`
    ai = _nth(px, i) * ci + _nth(py, i) * si
    aj = _nth(px, j) * cj + _nth(py, j) * sj
    sx, sy, st = cj * ai - aj * ci, sj * ai - aj * si, cj * si - sj * ci
    n = math.sqrt(sx * sx + sy * sy + st * st)
    if n / math.sqrt((1.0 + ai * ai) * (1.0 + aj * aj)) < _PARALLEL_TOL:
        sx, sy, st = ci, si, 0.0  # parallel pair on its singular set: the crab
    n = math.sqrt(sx * sx + sy * sy + st * st)
    sx, sy, st = sx / n, sy / n, st / n
    if sx * ref[0] + sy * ref[1] + st * ref[2] < 0.0:
        sx, sy, st = -sx, -sy, -st
    # each wheel's (angle, cos, sin): the pair's own, the followers' on the ICR
    wi, wj = (bi, ci, si), (bj, cj, sj)
    w0 = wi if i == 0 else wj if j == 0 else _follow(beta[0], px[0], py[0], sx, sy, st)
    w1 = wi if i == 1 else wj if j == 1 else _follow(beta[1], px[1], py[1], sx, sy, st)
    w2 = wi if i == 2 else wj if j == 2 else _follow(beta[2], px[2], py[2], sx, sy, st)
    w3 = wi if i == 3 else wj if j == 3 else _follow(beta[3], px[3], py[3], sx, sy, st)
    x0 = w0[1] * sx + w0[2] * sy + (px[0] * w0[2] - py[0] * w0[1]) * st
    x1 = w1[1] * sx + w1[2] * sy + (px[1] * w1[2] - py[1] * w1[1]) * st
    x2 = w2[1] * sx + w2[2] * sy + (px[2] * w2[2] - py[2] * w2[1]) * st
    x3 = w3[1] * sx + w3[2] * sy + (px[3] * w3[2] - py[3] * w3[1]) * st
    xx = x0 * x0 + x1 * x1 + x2 * x2 + x3 * x3
    sms = g.m * (sx * sx + sy * sy) + 2.0 * st * (g.m13 * sx + g.m23 * sy) + g.m33 * st * st
    ups = 1.0 / math.sqrt(sms + g.jr2 * xx)
    return IcrConfig(
        (w0[0], w1[0], w2[0], w3[0]),
        (sx, sy, st),
        ups,
        (x0, x1, x2, x3),
        math.sqrt(sx * sx + sy * sy),
    )


def _nth(t: Vec4, k: int) -> float:
    """`t[k]` (compiled, indexing a fixed-length tuple by a variable boxes it)."""
    return t[0] if k == 0 else t[1] if k == 1 else t[2] if k == 2 else t[3]


def _follow(
    current: float, pxk: float, pyk: float, sx: float, sy: float, st: float
) -> tuple[float, float, float]:
    """A wheel at (pxk, pyk) steered to the ICR of the unit twist (sx, sy, st): its angle
    modulo pi nearest to `current`, and that angle's cosine and sine."""
    vx = sx - pyk * st
    vy = sy + pxk * st
    v2 = vx * vx + vy * vy
    if v2 < _ICR_AT_WHEEL_TOL:
        return current, math.cos(current), math.sin(current)  # at the ICR: keep its angle
    a = _ATAN2(vy, vx)
    turns = round_half_even((current - a) / math.pi)
    v = math.sqrt(v2)
    sgn = -1.0 if turns % 2 else 1.0
    return a + math.pi * turns, sgn * vx / v, sgn * vy / v


def round_half_even(q: float) -> int:
    """`round(q)`, ties to even, without the boxed call (compiled, `round` is a Python call
    and `math.floor` a native one). q - floor(q) is exact, so the comparisons decide as
    round's own."""
    f = math.floor(q)
    d = q - f
    if d > 0.5 or (d == 0.5 and f % 2 == 1):
        return f + 1
    return f


def choose_pair(
    beta: Sequence[float], current: tuple[int, int], params: VehicleParams
) -> tuple[int, int]:
    """The wheel pair that should define the ICR at `beta`, with hysteresis."""
    return select_pair(beta, current, geometry_of(params))[0]


def select_pair(
    beta: Sequence[float], current: tuple[int, int], g: Geometry
) -> tuple[tuple[int, int], tuple[Vec3, float]]:
    """`choose_pair` on a Geometry, also returning the chosen pair's raw `_pair_sigma`."""
    b = as_vec4(beta)  # unboxed once for every pair tried
    trig = _pair_trig4(b, current[0], current[1], g)
    raw = (trig[0], trig[1])
    if raw[1] >= SWITCH_BELOW:
        return current, raw
    best, best_raw = current, raw
    for p in _PAIRS:
        if p != current:
            t = _pair_trig4(b, p[0], p[1], g)
            if t[1] > best_raw[1] + SWITCH_MARGIN:
                best, best_raw = p, (t[0], t[1])
    return best, best_raw


def pair_conditioning(beta: Sequence[float], pair: tuple[int, int], params: VehicleParams) -> float:
    """Sine of the angle between the pair's C1 rows: 0 on the pair's singular set, at most 1."""
    return _pair_sigma(beta, pair, geometry_of(params))[1]


def steering_for_twist(
    twist_b: Sequence[float], beta_now: Sequence[float], params: VehicleParams
) -> Array:
    """Wheel angles, shape (4,), that realise a body twist direction `twist_b` (3,).

    Each angle is chosen modulo pi nearest to the present one in `beta_now` (4,).
    """
    g = geometry_of(params)
    n = math.sqrt(sum(float(t) ** 2 for t in twist_b))
    if n == 0.0:
        return np.asarray(beta_now, dtype=float).copy()
    sig = (float(twist_b[0]) / n, float(twist_b[1]) / n, float(twist_b[2]) / n)
    return np.array([_wheel_angle(sig, i, float(beta_now[i]), g) for i in range(4)])


# --- public numpy API (tests, analysis, replay set-up) ---------------------------------------


def c1_matrix(beta: Sequence[float], params: VehicleParams) -> Array:
    """Free-rolling rows (3.6) for all four wheels, shape (4, 3); the thesis's C1 is rows 0-1."""
    g = geometry_of(params)
    return np.array([_c1_row(float(beta[i]), i, g) for i in range(4)])


def c2_matrix(beta: Sequence[float], params: VehicleParams) -> Array:
    """Rolling-without-slip matrix C2 (3.7), shape (4, 3)."""
    g = geometry_of(params)
    rows = []
    for i in range(4):
        c, s = math.cos(beta[i]), math.sin(beta[i])
        rows.append((c, s, g.px[i] * s - g.py[i] * c))
    return np.array(rows)


def mbar_matrix(beta: Sequence[float], params: VehicleParams) -> Array:
    """Augmented inertia Mbar = M + (j_w_phi / r_w^2) C2^T C2, shape (3, 3)."""
    g = geometry_of(params)
    c2 = c2_matrix(beta, params)
    return g.inertia + g.jr2 * c2.T @ c2


def sigma_thesis(beta1: float, beta2: float, params: VehicleParams) -> Array:
    """The thesis's Sigma(beta1, beta2) of chapter 5, step 2, exactly as printed, shape (3,)."""
    w1, w2 = params.wheels[0], params.wheels[1]
    a1 = w1.kappa * math.cos(beta1 - w1.gamma)
    a2 = w2.kappa * math.cos(beta2 - w2.gamma)
    return np.array(
        [
            math.cos(beta2) * a1 - math.cos(beta1) * a2,
            math.sin(beta2) * a1 - math.sin(beta1) * a2,
            math.sin(beta1 - beta2),
        ]
    )


def icr_steering(
    beta1: float, beta2: float, params: VehicleParams, beta_now: Sequence[float] | None = None
) -> Array:
    """All four wheel angles, shape (4,), with 3 and 4 steered to the ICR of wheels 1 and 2.

    Generalises (3.2)/(3.3) to any layout; angles of 3 and 4 are chosen modulo pi nearest to
    `beta_now` (default: nearest to beta1).
    """
    start = (
        [beta1, beta2, beta1, beta1]
        if beta_now is None
        else [beta1, beta2, beta_now[2], beta_now[3]]
    )
    out, _ = follow_icr(start, PAIR_12, geometry_of(params), None)
    return np.array(out)


def kinematics(
    beta: Sequence[float],
    params: VehicleParams,
    *,
    pair: tuple[int, int] = PAIR_12,
    sigma_ref: Sequence[float] | None = None,
) -> Kin:
    """Sigma, Upsilon and X = C2 Sigma at a consistent steering configuration `beta` (4,)."""
    return kin_at([float(b) for b in beta], pair, geometry_of(params), sigma_ref)


def wheel_speeds(kin: Kin, p1: float, params: VehicleParams) -> Array:
    """phidot = C2 Sigma Upsilon p1 / r_w, shape (4,) [rad/s]."""
    k = kin.upsilon * p1 / params.r_w
    return np.array([xi * k for xi in kin.x])

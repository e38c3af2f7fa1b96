"""Reduced dynamics (5.6), the propulsion motor model (5.10) and external generalised forces.

State: chi = (x, y, theta) in N, the scalar momentum p1 (the thesis's p~1), and the steering
configuration beta. With Sigma a unit twist direction and Upsilon = 1/sqrt(Sigma^T Mbar Sigma):

    chidot = R^T Sigma Upsilon p1
    p1dot  = Upsilon Sigma^T C2^T tau / r_w + Upsilon Sigma^T R F_ext
    phidot = C2 Sigma Upsilon p1 / r_w

Kinetic energy is p1^2/2; steering (the kinematic input) does no work.

Static friction (section 5.2). The thesis states it per wheel for its straight-line and
spin experiments: while at rest the wheels stick unless sum D1 V_i >= 4 tau_s0, and while moving
each wheel loses tau_s0 against its rotation. The wheels are kinematically tied to one degree
of freedom, so here the same law acts on p1: moving, the friction's generalised force is
-Upsilon (tau_s0/r_w) sum|X_i| sign(p1) (each wheel's tau_s0 against sign(phidot_i), phidot_i
having the sign of X_i p1); at rest the vehicle sticks while the driving generalised force
is no larger than that breakaway value. For straight driving (all X_i equal) this is exactly
the thesis's rule. A dragged anchor (section 8.2) is Coulomb friction on the translation:
a force F_drag against the velocity, which in p1 is -Upsilon F_drag |Sigma_xy| sign(p1), and
which holds the vehicle at rest up to the same magnitude.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Final

import numpy as np
from numpy.typing import NDArray

from protocol.vehicle import VehicleParams
from vehicle_agent.model.kinematics import (
    PAIR_12,
    IcrConfig,
    Kin,
    Vec4,
    geometry_of,
    kinematics,
)

Array = NDArray[np.float64]
GRAVITY: Final = 9.81


@dataclass(frozen=True)
class ExternalForces:
    """External generalised forces on the body.

    slope: a plane tilted by `slope_rad`, falling towards `downhill_heading` (N frame, rad).
    drag_n: Coulomb drag magnitude [N] against the direction of travel (0 = none).
    """

    slope_rad: float = 0.0
    downhill_heading: float = 0.0
    drag_n: float = 0.0


def slope_force(slope_rad: float, downhill_heading: float, params: VehicleParams) -> Array:
    """Gravity's generalised force on a sloped field, shape (3,): minus the gradient of m g h.

    h falls by sin(slope) per metre towards `downhill_heading`; 5 deg gives about 194 N.
    """
    f = params.mass * GRAVITY * math.sin(slope_rad)
    return np.array([f * math.cos(downhill_heading), f * math.sin(downhill_heading), 0.0])


def motor_torques(volts: Sequence[float], phidot: Sequence[float], params: VehicleParams) -> Array:
    """Propulsion torques (5.10) without static friction: tau = D1 V - D2 phidot, shape (4,)."""
    return np.array(
        [params.d1 * float(v) - params.d2 * float(w) for v, w in zip(volts, phidot, strict=True)]
    )


def static_friction_thesis(
    volts: Sequence[float], phidot: Sequence[float], params: VehicleParams
) -> Array:
    """The thesis's per-wheel static friction tau_s,i of section 5.2, shape (4,).

    Printed with sign(phi_i) in the moving case; read as sign(phidot_i), the only reading
    that opposes rotation.
    """
    drive = [params.d1 * float(v) for v in volts]
    moving = any(float(w) != 0.0 for w in phidot)
    out = []
    for d, w in zip(drive, phidot, strict=True):
        if not moving and sum(drive) < 4.0 * params.tau_s0:
            out.append(d)
        elif not moving:
            out.append(math.copysign(params.tau_s0, d) if d != 0.0 else 0.0)
        else:
            out.append(math.copysign(params.tau_s0, float(w)) if w != 0.0 else 0.0)
    return np.array(out)


def generalized_force(kin: Kin, theta: float, f_n: Sequence[float]) -> float:
    """Upsilon Sigma^T R(theta) F for a generalised force F in N, shape (3,)."""
    c, s = math.cos(theta), math.sin(theta)
    fbx = c * f_n[0] + s * f_n[1]
    fby = -s * f_n[0] + c * f_n[1]
    sx, sy, st = kin.sigma
    return kin.upsilon * (sx * fbx + sy * fby + st * f_n[2])


def reduced_dynamics(
    chi: Sequence[float],
    p1: float,
    beta: Sequence[float],
    tau: Sequence[float],
    f_ext: Sequence[float],
    params: VehicleParams,
    *,
    pair: tuple[int, int] = PAIR_12,
    sigma_ref: Sequence[float] | None = None,
) -> tuple[Array, float, Array]:
    """The reduced Hamiltonian model (5.6) as a pure function.

    chi (3,), beta (4,) a consistent steering configuration, tau (4,) wheel torques [N m],
    f_ext (3,) an external generalised force in N. Returns (chidot (3,), p1dot, phidot (4,)).
    """
    kin = kinematics(beta, params, pair=pair, sigma_ref=sigma_ref)
    th = float(chi[2])
    c, s = math.cos(th), math.sin(th)
    sx, sy, st = kin.sigma
    k = kin.upsilon * p1
    chidot = np.array([k * (c * sx - s * sy), k * (s * sx + c * sy), k * st])
    phidot = np.array([xi * k / params.r_w for xi in kin.x])
    p1dot = kin.upsilon / params.r_w * sum(
        xi * float(t) for xi, t in zip(kin.x, tau, strict=True)
    ) + generalized_force(kin, th, f_ext)
    return chidot, p1dot, phidot


def kinetic_energy_full(
    beta: Sequence[float], chi: Sequence[float], chidot: Sequence[float], params: VehicleParams
) -> float:
    """T = 1/2 chidot^T R^T Mbar(beta) R chidot of the unreduced Lagrangian (section 3.3)."""
    from vehicle_agent.model.kinematics import mbar_matrix

    th = float(chi[2])
    c, s = math.cos(th), math.sin(th)
    r = np.array([[c, s, 0.0], [-s, c, 0.0], [0.0, 0.0, 1.0]])
    vb = r @ np.asarray(chidot, dtype=float)
    return 0.5 * float(vb @ mbar_matrix(beta, params) @ vb)


@dataclass(frozen=True)
class MotorConsts:
    """Plain-float constants of the plant's rate function."""

    d1: float
    d2: float
    tau_s0: float
    r_w: float
    v_max: float


def motor_consts(params: VehicleParams, *, static_friction: bool) -> MotorConsts:
    return MotorConsts(
        params.d1,
        params.d2,
        params.tau_s0 if static_friction else 0.0,
        params.r_w,
        params.voltage_max,
    )


def plant_rates(
    theta: float,
    p1: float,
    kin: IcrConfig,
    volts: Vec4,
    fx: float,
    fy: float,
    drag: float,
    mc: MotorConsts,
    direction: float,
) -> Vec4:
    """(xdot, ydot, thetadot, p1dot) under voltages `volts` (4,), saturated at +-v_max.

    (5.6) with (5.10); (fx, fy) is a translational generalised force in N (the slope). The
    Coulomb terms (static friction while rolling, drag) act against `direction`, the sign of
    the motion over the integration segment (0: none), which the integrator holds fixed so
    that each segment's right-hand side is smooth. `kin`: the configuration's kinematics
    (`kinematics.config_of` makes one of a Kin).
    """
    sx, sy, st = kin.sigma
    ups = kin.upsilon
    c, s = math.cos(theta), math.sin(theta)
    vm = mc.v_max
    x0, x1, x2, x3 = kin.x
    v0, v1, v2, v3 = volts
    v0 = vm if v0 > vm else (-vm if v0 < -vm else v0)
    v1 = vm if v1 > vm else (-vm if v1 < -vm else v1)
    v2 = vm if v2 > vm else (-vm if v2 < -vm else v2)
    v3 = vm if v3 > vm else (-vm if v3 < -vm else v3)
    xv = x0 * v0 + x1 * v1 + x2 * v2 + x3 * v3
    xx = x0 * x0 + x1 * x1 + x2 * x2 + x3 * x3
    p1dot = ups * (mc.d1 * xv / mc.r_w + sx * (c * fx + s * fy) + sy * (-s * fx + c * fy))
    p1dot -= ups * ups * mc.d2 * xx / (mc.r_w * mc.r_w) * p1
    if direction != 0.0:
        coulomb = ups * (
            mc.tau_s0 * (abs(x0) + abs(x1) + abs(x2) + abs(x3)) / mc.r_w + drag * kin.sxy
        )
        p1dot -= direction * coulomb
    k = ups * p1
    return (k * (c * sx - s * sy), k * (s * sx + c * sy), k * st, p1dot)


def drive_at_rest(
    theta: float,
    kin: IcrConfig,
    volts: Vec4,
    fx: float,
    fy: float,
    drag: float,
    mc: MotorConsts,
) -> tuple[float, float]:
    """(driving generalised force, breakaway force) on a vehicle at rest (p1 = 0).

    It stays at rest while |drive| <= breakaway, else starts moving with the sign of drive.
    """
    sx, sy, _ = kin.sigma
    ups = kin.upsilon
    c, s = math.cos(theta), math.sin(theta)
    vm = mc.v_max
    x0, x1, x2, x3 = kin.x
    v0, v1, v2, v3 = volts
    # the sums from 0.0, wheel by wheel
    xv = (
        0.0
        + x0 * (vm if v0 > vm else (-vm if v0 < -vm else v0))
        + x1 * (vm if v1 > vm else (-vm if v1 < -vm else v1))
        + x2 * (vm if v2 > vm else (-vm if v2 < -vm else v2))
        + x3 * (vm if v3 > vm else (-vm if v3 < -vm else v3))
    )
    xabs = 0.0 + abs(x0) + abs(x1) + abs(x2) + abs(x3)
    drive = ups * (mc.d1 * xv / mc.r_w + sx * (c * fx + s * fy) + sy * (-s * fx + c * fy))
    return drive, ups * (mc.tau_s0 * xabs / mc.r_w + drag * kin.sxy)


__all__ = [
    "GRAVITY",
    "ExternalForces",
    "MotorConsts",
    "drive_at_rest",
    "generalized_force",
    "geometry_of",
    "kinetic_energy_full",
    "motor_consts",
    "motor_torques",
    "plant_rates",
    "reduced_dynamics",
    "slope_force",
    "static_friction_thesis",
]

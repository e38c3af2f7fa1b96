"""A conventional path tracker to compare the PBC against: Stanley adapted to 4WS.

Stanley (Hoffmann et al. 2007) steers so that the travel direction is the path tangent plus
atan(k e / v) for a cross-track error e. A 4WS vehicle can realise that travel direction
independently of its heading (a crab), so here the heading gets its own loop: a yaw-rate
command from the path's curvature (feed-forward) plus k_psi times the heading error. The body
twist (travel velocity and yaw rate) gives all four wheel angles through the ICR; the speed is
held by a PI loop on the estimated speed, its force spread with the same power-minimising
distribution X = C2 Sigma as the PBC, plus the same static-friction feed-forward, through the
same voltage trick. Same signature as `pbc_step`; the speed integral lives in state.p_i.
"""

from __future__ import annotations

import math

from protocol.control import ControllerSettings
from protocol.geometry import wrap_angle
from protocol.potentials import ArcPotential, LinePotential, Potential
from protocol.vehicle import VehicleParams
from vehicle_agent.control.pbc import Command, ControllerState, Measured, torques_to_volts
from vehicle_agent.model.kinematics import (
    choose_pair,
    geometry_of,
    kin_at,
    steering_for_twist,
)

K_CROSS = 1.5  # Stanley cross-track gain [1/s]
V_SOFT = 0.3  # keeps atan(k e / v) defined at low speed [m/s]
K_PSI = 2.0  # heading loop [1/s]
K_SPEED_P = 700.0  # [N per m/s]
K_SPEED_I = 400.0  # [N per m]


def _lane_heading(line: LinePotential, params: VehicleParams) -> float:
    """The body heading that puts every wheel on its lane offset (one of four for a square)."""
    best, best_cost = line.heading, math.inf
    for k in range(4):
        th = line.heading + k * math.pi / 2
        cost = sum(
            (w.kappa * math.sin(th + w.gamma - line.heading) - d) ** 2
            for w, d in zip(params.wheels, line.lane_offsets, strict=True)
        )
        if cost < best_cost - 1e-9:
            best, best_cost = th, cost
    return best


def path_frame(
    pot: Potential, x: float, y: float, params: VehicleParams
) -> tuple[float, float, float, float]:
    """(tangent direction of travel, signed cross-track error (left +), curvature, desired
    heading) of a line or arc potential's path at (x, y)."""
    if isinstance(pot, LinePotential):
        h = pot.heading
        e = -math.sin(h) * (x - pot.origin.x) + math.cos(h) * (y - pot.origin.y)
        return h, e, 0.0, _lane_heading(pot, params)
    if isinstance(pot, ArcPotential):
        rx, ry = x - pot.center.x, y - pot.center.y
        psi = math.atan2(ry, rx)
        d = pot.direction
        tangent = psi + d * math.pi / 2
        # left of the travel direction is towards the centre when counter-clockwise
        e = -d * (math.hypot(rx, ry) - pot.radius)
        return tangent, e, d / pot.radius, tangent + pot.heading_offset
    raise TypeError("the baseline tracks lines and arcs only")


def baseline_step(
    m: Measured,
    potential: Potential,
    settings: ControllerSettings,
    state: ControllerState,
    params: VehicleParams,
    dt: float,
) -> tuple[Command, ControllerState]:
    """One tick of the 4WS Stanley tracker (interface of `pbc_step`)."""
    v_ref = settings.v_ref if settings.v_ref is not None else 1.0
    tangent, e, curv, heading = path_frame(potential, m.x, m.y, params)
    travel = tangent + math.atan2(-K_CROSS * e, max(m.speed, V_SOFT))
    omega = curv * v_ref + K_PSI * wrap_angle(heading - m.theta)
    # desired body twist: velocity rotated into B, and the yaw rate
    c, s = math.cos(m.theta), math.sin(m.theta)
    vx_n, vy_n = v_ref * math.cos(travel), v_ref * math.sin(travel)
    twist = (c * vx_n + s * vy_n, -s * vx_n + c * vy_n, omega)
    refs = steering_for_twist(twist, m.beta, params)
    pair = choose_pair(m.beta, state.pair, params)
    geom = geometry_of(params)
    kin = kin_at(m.beta, pair, geom, state.sigma)
    xs = kin.x
    xx = sum(xi * xi for xi in xs)
    # drive along the measured twist, in the sense of the desired one
    sign = (
        1.0
        if (kin.sigma[0] * twist[0] + kin.sigma[1] * twist[1] + kin.sigma[2] * twist[2]) >= 0
        else -1.0
    )
    err = v_ref - m.speed
    integ = state.p_i + dt * err
    force = sign * (K_SPEED_P * err + K_SPEED_I * integ)
    ff = sign * params.tau_s0 * settings.friction_compensation
    tau = [params.r_w * force * xi / xx + ff * math.copysign(1.0, xi) for xi in xs]
    volts = torques_to_volts(tau, m.phidot, params)
    p1 = params.r_w * sum(xi * w for xi, w in zip(xs, m.phidot, strict=True)) / (kin.upsilon * xx)
    cmd = Command(
        volts=volts,
        pair=pair,
        pair_refs=(float(refs[pair[0]]), float(refs[pair[1]])),
        beta_ref=(float(refs[0]), float(refs[1]), float(refs[2]), float(refs[3])),
        tau=(tau[0], tau[1], tau[2], tau[3]),
        p1=p1,
        grad=(0.0, 0.0, 0.0),
        steer_error=max(abs(float(refs[i]) - m.beta[i]) for i in range(4)),
    )
    return cmd, state._replace(p_i=integ, sigma=kin.sigma, pair=pair)

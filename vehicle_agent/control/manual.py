"""Manual driving: the joystick's state to steering references and propulsion voltages.

The thesis's joystick set the steering references and one voltage for all four propulsion
motors (section 5.3, figure 5.5). Here the operator asks for a motion instead, as a joystick
on a 4WS vehicle would: a speed of the centre, a crab angle (the direction of travel from the
body's x axis) and a curvature (the turn per metre travelled). That is the body twist
direction

    Sigma_B = (cos crab, sin crab, curvature)    (per metre of the centre's travel)

whose wheel angles follow from the layout (each wheel along its own velocity, the ICR
unique). Each wheel is driven towards the speed that rolls it along Sigma_B at the ramped
speed: damping injection about a reference, tau_i = -k_m (phidot_i - phidot_ref_i), with
the static friction fed forward; V by the voltage trick, as the PBC's. Propulsion fades out
while the wheels are far from their references (wheels not at one ICR fight each other), so
the vehicle first steers, then drives.

Pure: state in, command out.
"""

from __future__ import annotations

import math
from typing import NamedTuple

from protocol.vehicle import VehicleParams
from vehicle_agent.control.pbc import Command, Measured, torques_to_volts
from vehicle_agent.model.kinematics import PAIR_12, choose_pair, geometry_of, nearest_mod_pi

MANUAL_GAIN = 30.0  # k_m [N m s / rad]: about 0.1 s to a wheel speed, on top of the ramp
MANUAL_ACCEL = 0.5  # [m/s^2] the speed reference's ramp: a joystick's step is not a jerk
# propulsion is full below STEER_OK of steering error and none above STEER_STOP [rad]
STEER_OK = 0.05
STEER_STOP = 0.2


class ManualInput(NamedTuple):
    """The joystick: `speed` [m/s] of the centre (negative: backwards), `crab` [rad],
    `curvature` [1/m] (positive turns left)."""

    speed: float
    crab: float = 0.0
    curvature: float = 0.0


class ManualState(NamedTuple):
    """`speed`: the ramped speed reference [m/s]; `pair`: the wheels that define the ICR."""

    speed: float = 0.0
    pair: tuple[int, int] = PAIR_12


def manual_step(
    m: Measured,
    inp: ManualInput,
    state: ManualState,
    params: VehicleParams,
    dt: float,
    *,
    gain: float = MANUAL_GAIN,
    accel: float = MANUAL_ACCEL,
) -> tuple[Command, ManualState]:
    """One tick of manual driving: the command for the joystick's state `inp`."""
    g = geometry_of(params)
    sx, sy, st = math.cos(inp.crab), math.sin(inp.crab), inp.curvature
    refs: list[float] = []
    rates: list[float] = []  # each wheel's speed [m/s] per m/s of the centre, signed
    for i in range(4):
        vx = sx - g.py[i] * st
        vy = sy + g.px[i] * st
        a = math.atan2(vy, vx)
        b = nearest_mod_pi(a, m.beta[i])
        refs.append(b)
        # turned half a turn from its velocity, the wheel rolls backwards
        rates.append(math.hypot(vx, vy) * (1.0 if math.cos(b - a) > 0.0 else -1.0))
    err = max(abs(refs[i] - m.beta[i]) for i in range(4))
    fade = min(1.0, max(0.0, (STEER_STOP - err) / (STEER_STOP - STEER_OK)))
    target = inp.speed * fade
    step = accel * dt
    v = state.speed + max(-step, min(step, target - state.speed))
    r_w, ts0 = params.r_w, params.tau_s0
    tau: list[float] = []
    for i in range(4):
        w_ref = v * rates[i] / r_w
        # friction fed forward in the direction asked, faded in over the first 0.2 rad/s
        ff = ts0 * max(-1.0, min(1.0, w_ref / 0.2))
        tau.append(-gain * (m.phidot[i] - w_ref) + ff)
    volts = torques_to_volts(tau, m.phidot, params)
    pair = choose_pair(refs, state.pair, params)
    beta_ref = (refs[0], refs[1], refs[2], refs[3])
    cmd = Command(
        volts=volts,
        pair=pair,
        pair_refs=(refs[pair[0]], refs[pair[1]]),
        beta_ref=beta_ref,
        tau=(tau[0], tau[1], tau[2], tau[3]),
        p1=0.0,
        grad=(0.0, 0.0, 0.0),
        steer_error=err,
    )
    return cmd, ManualState(speed=v, pair=pair)

"""The propulsion's electrical power from the thesis's motor model.

Each propulsion motor is the first-order DC motor of figure 2.17 behind (5.10),
tau = D1 V - D2 phidot with D1 = K_t / R_a: its armature current is I = (V - K_e phidot) / R_a
and the power drawn is P_e = sum V_i I_i, the total of (7.8) (section 7.2: armature loss,
friction and mechanical power; K_e = K_t in SI units). The motor constants are
`VehicleParams.propulsion_motor` (table 2.10); the torque split itself is the controller's
(7.7), so P_e is what its commands cost.
"""

from __future__ import annotations

from collections.abc import Sequence

from protocol.vehicle import VehicleParams
from vehicle_agent.model.kinematics import Vec4, as_vec4


def wheel_speeds(
    x: Sequence[float], upsilon: float, p1: float, r_w: float
) -> tuple[float, float, float, float]:
    """phidot = C2 Sigma Upsilon p1 / r_w (5.6), from the kinematics' X = C2 Sigma [rad/s]."""
    k = upsilon * p1 / r_w
    x0, x1, x2, x3 = as_vec4(x)  # compiled, unboxed at once
    return (x0 * k, x1 * k, x2 * k, x3 * k)


def propulsion_power_w(
    volts: Sequence[float], phidot: Sequence[float], params: VehicleParams
) -> float:
    """The electrical power the four propulsion motors draw [W]. A motor braking against its
    own back-emf would feed the battery; the controllers are taken not to recover it (a
    brushed-motor H-bridge without regeneration), so each motor counts at least zero."""
    m = params.propulsion_motor
    return motor_power(volts, phidot, m.k_t, m.r_a)


def motor_power(volts: Sequence[float], phidot: Sequence[float], k_t: float, r_a: float) -> float:
    """`propulsion_power_w` with the motor's constants given (the simulator's per-tick sum)."""
    if len(volts) != len(phidot):
        raise ValueError(f"{len(volts)} voltages for {len(phidot)} wheel speeds")
    if len(volts) == 4:  # the vehicle's: unrolled on unboxed floats
        return _motor_power4(as_vec4(volts), as_vec4(phidot), k_t, r_a)
    total = 0.0
    for i in range(len(volts)):  # indices, not zip(strict=True): compiled, that zip is slow
        v = volts[i]
        total += max(v * (v - k_t * phidot[i]) / r_a, 0.0)
    return total


def _motor_power4(volts: Vec4, phidot: Vec4, k_t: float, r_a: float) -> float:
    """`motor_power` of four motors, unrolled on unboxed floats (the same sum, in order)."""
    v0, v1, v2, v3 = volts
    w0, w1, w2, w3 = phidot
    total = 0.0
    total += max(v0 * (v0 - k_t * w0) / r_a, 0.0)
    total += max(v1 * (v1 - k_t * w1) / r_a, 0.0)
    total += max(v2 * (v2 - k_t * w2) / r_a, 0.0)
    total += max(v3 * (v3 - k_t * w3) / r_a, 0.0)
    return total


def battery_power_w(
    volts: Sequence[float], phidot: Sequence[float], params: VehicleParams
) -> float:
    """What the battery gives [W]: the motors' power through the motor controllers, and the
    always-on load."""
    m = params.propulsion_motor
    return battery_power(
        volts, phidot, m.k_t, m.r_a, params.motor_controller_efficiency, params.hotel_power_w
    )


def battery_power(
    volts: Sequence[float],
    phidot: Sequence[float],
    k_t: float,
    r_a: float,
    efficiency: float,
    hotel_w: float,
) -> float:
    """`battery_power_w` with the constants given: `efficiency`, the motor controllers';
    `hotel_w`, the always-on load [W]."""
    return motor_power(volts, phidot, k_t, r_a) / efficiency + hotel_w

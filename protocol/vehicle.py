"""Vehicle parameters: the thesis's values as defaults (tables 2.10, 5.1, 5.2).

Data only, so the planner (lane geometry), the controller and the simulator read one source.
The wheel layout is general: wheel i sits at polar (kappa_i, gamma_i) from the geometric centre,
x forward, y left; the defaults are the thesis's 1 m square (1 front-left, 2 rear-left,
3 rear-right, 4 front-right).
"""

from __future__ import annotations

import json
import math
import tomllib
from pathlib import Path
from typing import Annotated, Self

from pydantic import BaseModel, ConfigDict, Field, model_validator

Positive = Annotated[float, Field(gt=0.0, allow_inf_nan=False)]
NonNegative = Annotated[float, Field(ge=0.0, allow_inf_nan=False)]
Fraction = Annotated[float, Field(gt=0.0, le=1.0, allow_inf_nan=False)]


class WheelMount(BaseModel):
    """Polar mounting position of one wheel: kappa [m], gamma [rad]."""

    model_config = ConfigDict(frozen=True, extra="forbid")

    kappa: Positive
    gamma: float = Field(allow_inf_nan=False)

    @property
    def position(self) -> tuple[float, float]:
        return (self.kappa * math.cos(self.gamma), self.kappa * math.sin(self.gamma))


def _square_layout() -> tuple[WheelMount, WheelMount, WheelMount, WheelMount]:
    k = math.sqrt(0.5)
    return (
        WheelMount(kappa=k, gamma=math.pi / 4),
        WheelMount(kappa=k, gamma=3 * math.pi / 4),
        WheelMount(kappa=k, gamma=5 * math.pi / 4),
        WheelMount(kappa=k, gamma=7 * math.pi / 4),
    )


class DcMotor(BaseModel):
    """First-order DC motor of thesis figure 2.17 / table 2.10 (unloaded, identified in [7])."""

    model_config = ConfigDict(frozen=True, extra="forbid")

    r_a: Positive  # armature resistance [ohm]
    k_t: Positive  # torque constant = back-emf constant [N m/A] = [V s]
    j: Positive  # rotor inertia [kg m^2]
    b: NonNegative  # viscous friction [N m s]


class VehicleParams(BaseModel):
    """All physical parameters of the 4WS4WD vehicle.

    Inertias and masses: table 5.1. Propulsion (5.10): tau = D1 V - D2 phidot - static friction,
    D1, D2, tau_s0 from table 5.2. The thesis gives no voltage limit; `voltage_max` is chosen so
    that the top speed on flat gravel is about 2 m/s, as the thesis saw (section 8.2). The
    steering loops (thesis section 2.2.4) are rate-limited proportional velocity loops; their
    rate and gain are not in the thesis and are this project's assumptions.

    Energy: the thesis gives no battery or electrical figures, so these are this project's
    assumptions, each stated where it is set; only the rolling loss is the thesis's (the
    static friction tau_s0 of table 5.2 on each of the four wheels, 202 N while moving).
    `mission_energy_wh` is what a plan's summary and a rehearsal estimate from them.
    """

    model_config = ConfigDict(frozen=True, extra="forbid")

    m_f: Positive = 187.0
    j_f: Positive = 95.0
    m_w: Positive = 10.0
    j_w_phi: Positive = 0.5
    r_w: Positive = 0.23
    wheels: tuple[WheelMount, WheelMount, WheelMount, WheelMount] = Field(
        default_factory=_square_layout
    )
    d1: Positive = 18.2
    d2: Positive = 6.5
    tau_s0: NonNegative = 11.6
    voltage_max: Positive = 3.8
    steer_rate_max: Positive = 2.0
    steer_gain: Positive = 15.0
    wheel_width: Positive = 0.15
    steer_motor: DcMotor = DcMotor(r_a=1.43, k_t=0.1, j=3.1e-4, b=0.003)
    propulsion_motor: DcMotor = DcMotor(r_a=0.017, k_t=0.31, j=0.18, b=0.37)
    # a 48 V 50 Ah LiFePO4 pack, the common size for a 230 kg field robot (assumption)
    battery_wh: Positive = 2400.0
    # the charge kept back to drive home and for the cold (LiFePO4 guidance: 20 %)
    battery_reserve: Fraction = 0.2
    # battery to wheel rim: controllers (~95 %), brushed DC motors (~75 %), gears (~85 %)
    drive_efficiency: Fraction = 0.6
    # always on: the computer, RTK GPS, radio, cameras and steering motors holding (assumption)
    hotel_power_w: NonNegative = 80.0
    # battery to motor terminals in a rehearsal, whose motor model (5.10, 7.8) has the motors'
    # and gears' losses itself: the motor controllers alone (MOSFET drives, ~95 %; assumption)
    motor_controller_efficiency: Fraction = 0.95

    @model_validator(mode="after")
    def _distinct_wheels(self) -> Self:
        pos = [w.position for w in self.wheels]
        for i in range(4):
            for j in range(i + 1, 4):
                if math.dist(pos[i], pos[j]) < 1e-3:
                    raise ValueError(f"wheels {i + 1} and {j + 1} are at the same position")
        return self

    @property
    def mass(self) -> float:
        """Translating mass m_f + 4 m_w [kg]."""
        return self.m_f + 4.0 * self.m_w

    @property
    def track(self) -> float:
        """Lateral distance between the left (1, 2) and right (3, 4) wheel centres [m]."""
        left = (self.wheels[0].position[1] + self.wheels[1].position[1]) / 2
        right = (self.wheels[2].position[1] + self.wheels[3].position[1]) / 2
        return left - right

    @property
    def wheelbase(self) -> float:
        """Longitudinal distance between the front (1, 4) and rear (2, 3) wheel centres [m]."""
        front = (self.wheels[0].position[0] + self.wheels[3].position[0]) / 2
        rear = (self.wheels[1].position[0] + self.wheels[2].position[0]) / 2
        return front - rear

    @property
    def rolling_force_n(self) -> float:
        """The thesis's rolling loss while moving: tau_s0 on each wheel at its rim [N]."""
        return 4.0 * self.tau_s0 / self.r_w

    def mission_energy_wh(self, distance_m: float, duration_s: float) -> float:
        """The battery energy [Wh] to drive `distance_m` on the flat in `duration_s`: the
        rolling loss through the drive's efficiency, and the always-on load."""
        drive_j = self.rolling_force_n * max(distance_m, 0.0) / self.drive_efficiency
        return (drive_j + self.hotel_power_w * max(duration_s, 0.0)) / 3600.0

    @property
    def usable_wh(self) -> float:
        """The charge a mission may use [Wh]: the battery less its reserve."""
        return self.battery_wh * (1.0 - self.battery_reserve)

    @classmethod
    def from_file(cls, path: str | Path) -> VehicleParams:
        """Load from a TOML or JSON file; omitted keys keep the thesis's values."""
        p = Path(path)
        suffix = p.suffix.lower()
        if suffix not in (".toml", ".json"):
            raise ValueError(f"{p}: vehicle parameters must be a .toml or .json file")
        text = p.read_text(encoding="utf-8")
        try:
            data = tomllib.loads(text) if suffix == ".toml" else json.loads(text)
        except (tomllib.TOMLDecodeError, json.JSONDecodeError) as e:
            raise ValueError(f"{p}: not valid {suffix[1:].upper()}: {e}") from None
        return cls.model_validate(data)

"""What the agent needs of a vehicle: drive one leg, photograph the ground, say where it is."""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any, Literal, Protocol

from protocol.mission import MissionLeg
from vehicle_agent.control.manual import ManualInput
from vehicle_agent.control.pbc import ControllerState
from vehicle_agent.estimation.simple import Estimate


@dataclass(frozen=True)
class Photo:
    """An image (PNG or JPEG bytes) and the pose and time [s] it was taken at."""

    image: bytes
    t: float
    x: float
    y: float
    theta: float


def telemetry_fields(
    est: Estimate,
    ctrl: ControllerState | None,
    torque: Sequence[float],
    grad: Sequence[float] | None = None,
) -> dict[str, Any]:
    """A platform's fields of a `Telemetry` message: the estimate and the controller."""
    return {
        "x": est.x,
        "y": est.y,
        "theta": est.theta,
        "speed": est.speed,
        "vx": est.vx,
        "vy": est.vy,
        "omega": est.omega,
        "beta": est.beta,
        "phidot": est.phidot,
        "torque": tuple(torque),
        "kd": ctrl.kd if ctrl is not None else 0.0,
        "p_i": ctrl.p_i if ctrl is not None else 0.0,
        "gps_ok": est.gps_ok,
        "position_sigma": est.position_sigma,
        "grad": (grad[0], grad[1], grad[2]) if grad is not None else None,
        "tilt": est.tilt,
        "radar_speed": est.radar,
        "wheel_slip": est.slip,
    }


class Platform(Protocol):
    @property
    def time(self) -> float:
        """The platform's clock [s] (simulated seconds for the simulator)."""
        ...

    def drive_leg(self, leg: MissionLeg, *, budget_s: float) -> float | None:
        """Drive `leg` to its end; the time it was completed, or None if it was not within
        `budget_s`. Asked again for the same leg, it goes on driving it (or, if it is done,
        returns its completion time); a different leg while one is unfinished is an error."""
        ...

    def tick(self) -> None:
        """Run one control tick on what the vehicle is doing now (holding, between legs)."""
        ...

    def interrupt(self) -> None:
        """Make a running `drive_leg` return None after the current tick."""
        ...

    def stop(self, how: Literal["brake", "off"] = "brake") -> None:
        """Override the controller: "brake" is a controlled stop that then holds, "off"
        unpowers propulsion (emergency stop). Lasts until `release`."""
        ...

    def release(self) -> None:
        """Hand back to the controller: the active leg goes on from where the vehicle is."""
        ...

    @property
    def speed(self) -> float:
        """Estimated speed [m/s]."""
        ...

    def set_overrides(self, overrides: dict[str, Any]) -> None:
        """Controller settings over every leg's own, from the next tick (live tuning)."""
        ...

    def manual(self, inp: ManualInput | None) -> None:
        """Drive by the joystick's state from the next tick (manual mode); None hands back to
        the legs (the active one goes on from where the vehicle is). `stop` overrides it."""
        ...

    @property
    def tick_late_s(self) -> float:
        """How late the last control tick started [s] (0 in simulated time)."""
        ...

    def photograph(self) -> Photo:
        """Trigger the camera (the vehicle is at rest)."""
        ...

    def telemetry(self) -> dict[str, Any]:
        """The platform's fields of a `protocol.messages.Telemetry`: estimate, steering,
        wheel speeds, torques, k_d, the integral state, GPS status."""
        ...

    on_tick: Callable[[float], None] | None
    """Called after every control tick with the platform's time."""

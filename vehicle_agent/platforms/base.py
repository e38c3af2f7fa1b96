"""What the agent needs of a vehicle: a core that drives legs and says where it is
(`Platform`), and the capabilities a vehicle may have besides (`ManualDriving`, `LiveTuning`,
`SampleCamera`), each its own protocol so that a platform without one is still a platform."""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any, Literal, Protocol, runtime_checkable

from protocol.messages import Mode, Telemetry
from protocol.mission import MissionLeg
from transport import Handle
from vehicle_agent.control.manual import ManualInput
from vehicle_agent.control.pbc import ControllerState
from vehicle_agent.estimation.simple import Estimate

Wheels = tuple[float, float, float, float]

# a sample is photographed only below this speed [m/s] (`AtRest`'s default): a lane leg is done
# when its length is travelled, which may be while the fading pull still slows the vehicle
PHOTO_REST_MPS = 0.05


def settled(leg: MissionLeg, speed: float) -> bool:
    """Whether a completed `leg` may be handed back: at once, unless it has a sample to
    photograph and the vehicle is not at rest yet (the brake holds it meanwhile)."""
    return not leg.actions or speed <= PHOTO_REST_MPS


@dataclass(frozen=True)
class Photo:
    """An image (PNG or JPEG bytes) and the pose and time [s] it was taken at."""

    image: bytes
    t: float
    x: float
    y: float
    theta: float


@dataclass(frozen=True)
class PlatformTelemetry:
    """A platform's fields of a `protocol.messages.Telemetry`: the estimate (local frame, SI
    units), the controller's state, the loop's lateness. Per wheel: `beta` steering [rad],
    `phidot` wheel speed [rad/s], `torque` [N m], each (4,)."""

    x: float
    y: float
    theta: float
    speed: float
    vx: float
    vy: float
    omega: float
    beta: Wheels
    phidot: Wheels
    torque: Wheels
    kd: float
    p_i: float
    gps_ok: bool
    position_sigma: float
    grad: tuple[float, float, float] | None = None  # the potential's gradient (x, y, theta)
    tilt: tuple[float, float] | None = None  # (pitch, roll) [rad]
    radar_speed: float | None = None
    wheel_slip: bool = False
    loop_jitter_ms: float = 0.0
    battery: float | None = None  # state of charge 0..1, where the platform knows it

    @classmethod
    def of(
        cls,
        est: Estimate,
        ctrl: ControllerState | None,
        torque: Sequence[float],
        grad: Sequence[float] | None = None,
    ) -> PlatformTelemetry:
        """From the estimate and the controller (None before its first tick)."""
        return cls(
            x=est.x,
            y=est.y,
            theta=est.theta,
            speed=est.speed,
            vx=est.vx,
            vy=est.vy,
            omega=est.omega,
            beta=est.beta,
            phidot=est.phidot,
            torque=tuple(torque),  # type: ignore[arg-type]
            kd=ctrl.kd if ctrl is not None else 0.0,
            p_i=ctrl.p_i if ctrl is not None else 0.0,
            gps_ok=est.gps_ok,
            position_sigma=est.position_sigma,
            grad=(grad[0], grad[1], grad[2]) if grad is not None else None,
            tilt=est.tilt,
            radar_speed=est.radar,
            wheel_slip=est.slip,
        )

    def message(
        self, *, t: float, mission_id: str | None, seq: int | None, mode: Mode, errors: list[str]
    ) -> Telemetry:
        """The `Telemetry` message of these fields at time `t` [s]."""
        fields = vars(self)
        return Telemetry(t=t, mission_id=mission_id, seq=seq, mode=mode, errors=errors, **fields)


class Platform(Protocol):
    """The core drive: legs, ticks, stops, and where the vehicle is. The mission runner needs
    no more (and the capabilities below when it has them)."""

    @property
    def time(self) -> float:
        """The platform's clock [s] (simulated seconds for the simulator)."""
        ...

    @property
    def speed(self) -> float:
        """Estimated speed [m/s]."""
        ...

    @property
    def tick_late_s(self) -> float:
        """How late the last control tick started [s] (0 in simulated time)."""
        ...

    @property
    def faults(self) -> list[str]:
        """The drive's own faults that keep propulsion off (a wheel controller gone silent),
        in words; empty when there is none."""
        ...

    def drive_leg(self, leg: MissionLeg, *, budget_s: float) -> float | None:
        """Drive `leg` to its end; the time it was completed, or None if it was not within
        `budget_s`. Asked again for the same leg, it goes on driving it (or, if it is done,
        returns its completion time); a different leg while one is unfinished is an error.
        A leg with a sample returns only once the vehicle is at rest (`settled`): the camera
        photographs at rest."""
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

    def telemetry(self) -> PlatformTelemetry:
        """The estimate, steering, wheel speeds, torques, k_d, the integral state, GPS status."""
        ...

    def on_tick(self, fn: Callable[[float], None]) -> Handle:
        """Call `fn` with the platform's time after every control tick, after the callbacks
        added before it."""
        ...


@runtime_checkable
class ManualDriving(Protocol):
    """A vehicle that can be driven by a joystick."""

    def manual(self, inp: ManualInput | None) -> None:
        """Drive by the joystick's state from the next tick (manual mode); None hands back to
        the legs (the active one goes on from where the vehicle is). `stop` overrides it."""
        ...


@runtime_checkable
class LiveTuning(Protocol):
    """A vehicle whose controller settings can change while it drives."""

    def set_overrides(self, overrides: dict[str, Any]) -> None:
        """Controller settings over every leg's own, from the next tick."""
        ...


@runtime_checkable
class SampleCamera(Protocol):
    """A vehicle with a camera to photograph the samples."""

    def photograph(self) -> Photo:
        """Trigger the camera (the vehicle is at rest)."""
        ...

"""The messages exchanged over Zenoh between the base station and a vehicle agent.

Every payload is a JSON object `{"v": SCHEMA_VERSION, "type": ..., ...}`; `decode` checks the
version and the type and returns the model, or raises `ProtocolError` (a receiver logs it and
ignores the message). The mission exchange is modelled on the MAVLink mission protocol: the
agent asks for the leg after `last_done` (naming the mission), the base answers with that leg,
"done" or an error; the agent reports each completed leg and the base acknowledges it. Every
exchange names the mission id, and the base refuses a report for any leg but the next one, so
a leg is never skipped or done twice whatever is lost, duplicated or replayed.
"""

from __future__ import annotations

import base64
import hashlib
import json
import math
from typing import Annotated, Any, Literal

from pydantic import BaseModel, ConfigDict, Field, TypeAdapter, ValidationError, field_validator

from protocol.control import ControllerSettings
from protocol.mission import Mission, MissionLeg

PROTOCOL_VERSION: Literal[1] = 1
MAX_EVENT_DETAIL = 2000  # [characters] an event's detail: a line an operator reads, not a log
MAX_PHOTO_CHUNK = 256 * 1024  # [bytes] per chunk: large messages are dropped under congestion


class ProtocolError(ValueError):
    """A payload that is not a valid message of this protocol version."""


class _Msg(BaseModel):
    model_config = ConfigDict(frozen=True, extra="forbid")

    v: Literal[1] = PROTOCOL_VERSION


# --- mission exchange -------------------------------------------------------------------------


class LegRequest(_Msg):
    """Agent -> base: the leg after `last_done` (-1: the first) of `mission_id`."""

    type: Literal["leg_request"] = "leg_request"
    mission_id: str = Field(min_length=1)
    last_done: int = Field(ge=-1)
    request_id: int = Field(ge=0)
    t: float | None = Field(default=None, description="agent time [s]", allow_inf_nan=False)


class LegReply(_Msg):
    """Base -> agent: `leg` (status "leg"), "done" (no more legs) or "error" (`error` says why:
    an unknown or replaced mission, or a `last_done` the base has not recorded)."""

    type: Literal["leg_reply"] = "leg_reply"
    mission_id: str
    request_id: int = Field(ge=0)
    status: Literal["leg", "done", "error"]
    leg: MissionLeg | None = None
    error: str | None = None


class LegDone(_Msg):
    """Agent -> base: leg `seq` is completed (its actions included)."""

    type: Literal["leg_done"] = "leg_done"
    mission_id: str = Field(min_length=1)
    seq: int = Field(ge=0)
    t: float = Field(description="agent time [s] when it completed", allow_inf_nan=False)


class LegDoneAck(_Msg):
    """Base -> agent: the base recorded `seq` (also for a repeat of an already recorded one),
    or refused it (`ok` false, `error` says why)."""

    type: Literal["leg_done_ack"] = "leg_done_ack"
    mission_id: str
    seq: int = Field(ge=0)
    ok: bool
    next_seq: int = Field(ge=0, description="the leg the base expects next")
    error: str | None = None


# --- commands and live settings ---------------------------------------------------------------

CommandName = Literal[
    "start",
    "pause",
    "resume",
    "abort",
    "emergency_stop",
    "clear_emergency_stop",
    "manual",  # hand the vehicle to teleoperation (the thesis's joystick)
    "auto",  # back to the mission; the vehicle is left paused until a resume
]


class Command(_Msg):
    """Base -> agent. `command_id` lets the agent acknowledge and ignore repeats."""

    type: Literal["command"] = "command"
    command: CommandName
    command_id: int = Field(ge=0)
    mission_id: str | None = None


class CommandAck(_Msg):
    type: Literal["command_ack"] = "command_ack"
    command_id: int = Field(ge=0)
    accepted: bool
    mode: str
    reason: str | None = None


class ParamUpdate(_Msg):
    """Base -> agent: controller settings to change from the next loop boundary. `changes`
    names only the fields that change (any of `ControllerSettings`'); they must make valid
    settings together."""

    type: Literal["param_update"] = "param_update"
    update_id: int = Field(ge=0)
    changes: dict[str, float | None] = Field(min_length=1)

    @field_validator("changes")
    @classmethod
    def _known(cls, v: dict[str, float | None]) -> dict[str, float | None]:
        unknown = sorted(set(v) - set(ControllerSettings.model_fields))
        if unknown:
            raise ValueError(f"unknown controller settings {unknown}")
        ControllerSettings.model_validate(v)
        return v


MANUAL_SPEED_MAX = 1.5  # [m/s] below the vehicle's top speed: a person walks beside it
MANUAL_CURVATURE_MAX = 1.0  # [1/m] turns of 1 m radius and wider


class Teleop(_Msg):
    """Base or the vehicle's GUI -> agent, at about 10 Hz while an operator drives it in
    manual mode: the joystick's state. The agent stops the vehicle when these stop coming
    (a dead man's switch). `speed` [m/s] of the centre, negative backwards; `crab` [rad] the
    direction of travel from the body's x axis; `curvature` [1/m] the turn per metre
    travelled, positive to the left."""

    type: Literal["teleop"] = "teleop"
    t: float = Field(allow_inf_nan=False)
    speed: float = Field(ge=-MANUAL_SPEED_MAX, le=MANUAL_SPEED_MAX)
    crab: float = Field(default=0.0, ge=-math.pi / 2, le=math.pi / 2)
    curvature: float = Field(default=0.0, ge=-MANUAL_CURVATURE_MAX, le=MANUAL_CURVATURE_MAX)


# --- telemetry --------------------------------------------------------------------------------

Mode = Literal[
    "idle",
    "running",
    "paused",
    "holding",
    "manual",
    "stopped",
    "emergency_stop",
    "aborted",
    "done",
    "failed",
]


class Telemetry(_Msg):
    """Agent -> base at 10 Hz: the estimate and the controller's state (local frame)."""

    type: Literal["telemetry"] = "telemetry"
    t: float = Field(allow_inf_nan=False)
    mission_id: str | None = None
    seq: int | None = None
    mode: Mode
    x: float = Field(allow_inf_nan=False)
    y: float = Field(allow_inf_nan=False)
    theta: float = Field(allow_inf_nan=False)
    speed: float = Field(allow_inf_nan=False)
    vx: float = Field(default=0.0, allow_inf_nan=False)
    vy: float = Field(default=0.0, allow_inf_nan=False)
    omega: float = Field(default=0.0, allow_inf_nan=False)
    beta: tuple[float, float, float, float]
    phidot: tuple[float, float, float, float]
    torque: tuple[float, float, float, float]
    kd: float
    p_i: float
    gps_ok: bool
    position_sigma: float = Field(ge=0)
    errors: list[str] = Field(default_factory=list)
    loop_jitter_ms: float = Field(default=0.0, ge=0)
    grad: tuple[float, float, float] | None = Field(
        default=None, description="the potential's gradient at the vehicle (x, y, theta)"
    )
    battery: float | None = Field(default=None, ge=0, le=1)
    tilt: tuple[float, float] | None = Field(
        default=None, description="(pitch, roll) [rad] from the tilt sensor, low-passed"
    )
    radar_speed: float | None = Field(default=None, ge=0, description="ground-speed radar")
    wheel_slip: bool = Field(default=False, description="radar and tachometers disagree")


class Heartbeat(_Msg):
    """Agent -> base, a query at 1 Hz: its answer tells the agent the link is up.
    `last_command_id`: the newest command the agent has handled (-1: none)."""

    type: Literal["heartbeat"] = "heartbeat"
    t: float = Field(allow_inf_nan=False)
    mode: Mode
    uptime_s: float = Field(ge=0)
    last_command_id: int = Field(default=-1, ge=-1)
    reasons: list[str] = Field(default_factory=list, description="active stop reasons")


class BaseHeartbeat(_Msg):
    """Base -> agent, the answer to a heartbeat: the commands the agent has not confirmed
    yet (oldest first), so a command lost on the push key still arrives, and the mission the
    base has assigned to the vehicle (an agent that starts without one waits for it)."""

    type: Literal["base_heartbeat"] = "base_heartbeat"
    commands: list[Command] = Field(default_factory=list)
    mission_id: str | None = Field(default=None, description="the mission assigned, if any")


class MissionRequest(_Msg):
    """Agent -> base: the whole plan of `mission_id` (frame, geofence, legs), for a vehicle
    not given it as a file. The legs are still served one by one (`LegRequest`)."""

    type: Literal["mission_request"] = "mission_request"
    mission_id: str = Field(min_length=1)


class MissionReply(_Msg):
    """Base -> agent: the plan, or `error` (not the mission assigned to this vehicle)."""

    type: Literal["mission_reply"] = "mission_reply"
    mission_id: str
    mission: Mission | None = None
    error: str | None = None


class Event(_Msg):
    """Agent -> base: something an operator should see (mode change, fault, stop)."""

    type: Literal["event"] = "event"
    t: float = Field(allow_inf_nan=False)
    kind: str = Field(min_length=1)
    detail: str = Field(default="", description=f"the base keeps {MAX_EVENT_DETAIL} characters")
    seq: int | None = None


# --- photos -----------------------------------------------------------------------------------


class PhotoChunk(_Msg):
    """Agent -> base: chunk `index` of `count` of a photo (base64 data, at most
    MAX_PHOTO_CHUNK bytes before encoding). The first chunk carries the metadata."""

    type: Literal["photo_chunk"] = "photo_chunk"
    sha256: str = Field(pattern=r"^[0-9a-f]{64}$")
    index: int = Field(ge=0)
    count: int = Field(ge=1)
    data_b64: str
    sample_id: str | None = None
    mission_id: str | None = None
    seq: int | None = None
    x: float | None = Field(default=None, allow_inf_nan=False)
    y: float | None = Field(default=None, allow_inf_nan=False)
    theta: float | None = Field(default=None, allow_inf_nan=False)
    t: float | None = Field(default=None, allow_inf_nan=False)
    bytes: int | None = Field(default=None, ge=0)
    content_type: str = "image/png"


class PhotoAck(_Msg):
    """Base -> agent: `received` chunk indices so far; `complete` once the photo is stored and
    its sha256 checked."""

    type: Literal["photo_ack"] = "photo_ack"
    sha256: str
    index: int = Field(ge=0)
    complete: bool
    error: str | None = None


Message = Annotated[
    LegRequest
    | LegReply
    | LegDone
    | LegDoneAck
    | Command
    | CommandAck
    | ParamUpdate
    | Teleop
    | Telemetry
    | Heartbeat
    | BaseHeartbeat
    | MissionRequest
    | MissionReply
    | Event
    | PhotoChunk
    | PhotoAck,
    Field(discriminator="type"),
]
_adapter: TypeAdapter[Message] = TypeAdapter(Message)


def encode(msg: BaseModel) -> bytes:
    return msg.model_dump_json().encode()


def decode(payload: bytes | str, expect: type[Any] | tuple[type[Any], ...] | None = None) -> Any:
    """The message in `payload`; ProtocolError for garbage, another version, an unknown type,
    invalid fields, or (with `expect`) a message of another type."""
    try:
        obj = json.loads(payload)
    except (json.JSONDecodeError, UnicodeDecodeError) as e:
        raise ProtocolError(f"not JSON: {e}") from None
    if not isinstance(obj, dict):
        raise ProtocolError("not a JSON object")
    if obj.get("v") != PROTOCOL_VERSION:
        raise ProtocolError(f"protocol version {obj.get('v')!r}, expected {PROTOCOL_VERSION}")
    try:
        msg = _adapter.validate_python(obj)
    except ValidationError as e:
        first = e.errors()[0]
        where = ".".join(str(x) for x in first["loc"])
        raise ProtocolError(f"invalid message: {where}: {first['msg']}") from None
    if expect is not None and not isinstance(msg, expect):
        raise ProtocolError(f"expected {expect}, got a {type(msg).__name__}")
    return msg


ImageKind = Literal["jpeg", "png"]


def image_kind(data: bytes) -> ImageKind | None:
    """ "jpeg" or "png" from a photo's signature bytes, or None (photos must be one of them)."""
    if data[:3] == b"\xff\xd8\xff":
        return "jpeg"
    if data[:8] == b"\x89PNG\r\n\x1a\n":
        return "png"
    return None


def chunks_of(data: bytes, **meta: Any) -> list[PhotoChunk]:
    """The chunks of a photo; `meta` (sample_id, pose, ...) rides on the first."""
    sha = hashlib.sha256(data).hexdigest()
    pieces = [data[i : i + MAX_PHOTO_CHUNK] for i in range(0, len(data), MAX_PHOTO_CHUNK)] or [b""]
    return [
        PhotoChunk(
            sha256=sha,
            index=i,
            count=len(pieces),
            data_b64=base64.b64encode(p).decode(),
            bytes=len(data) if i == 0 else None,
            **(meta if i == 0 else {}),
        )
        for i, p in enumerate(pieces)
    ]

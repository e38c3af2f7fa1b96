"""Zenoh key expressions: `agbot/<farm>/<vehicle>/<topic>`.

Ids are lower-case letters, digits, `-` and `_` (no `/`, `*`, `$` or `?`, which mean something
to Zenoh). docs/protocol.md tabulates each key's direction, rate, payload and QoS.
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from enum import StrEnum

ROOT = "agbot"
_ID = re.compile(r"^[a-z0-9][a-z0-9_-]{0,62}$")


class Topic(StrEnum):
    """The keys below a vehicle."""

    LEG_QUERY = "mission/leg"  # queryable on the base: the agent asks for its next leg
    LEG_DONE = "mission/done"  # queryable on the base: the agent reports a leg completed
    MISSION = "mission/plan"  # queryable on the base: the whole plan, for an agent without it
    TELEMETRY = "telemetry"  # agent -> base, 10 Hz
    HEARTBEAT = "heartbeat"  # agent -> base, 1 Hz
    ALIVE = "alive"  # the agent's liveliness token
    COMMAND = "command"  # base -> agent: start, pause, resume, abort, e-stop
    COMMAND_ACK = "command/ack"  # agent -> base
    PARAMS = "params"  # base -> agent: live controller settings
    TELEOP = "teleop"  # base -> agent: the joystick in manual mode, about 10 Hz
    PHOTO = "photo"  # queryable on the base: the agent uploads a photo chunk by chunk
    EVENT = "event"  # agent -> base: mode changes, faults, stops


def check_id(value: str, what: str) -> str:
    if not _ID.match(value):
        raise ValueError(
            f"{what} {value!r} must be 1-63 lower-case letters, digits, '-' or '_', "
            "starting with a letter or digit"
        )
    return value


@dataclass(frozen=True)
class VehicleKeys:
    """Key expressions of one vehicle on one farm."""

    farm: str
    vehicle: str

    def __post_init__(self) -> None:
        check_id(self.farm, "farm id")
        check_id(self.vehicle, "vehicle id")

    @property
    def prefix(self) -> str:
        return f"{ROOT}/{self.farm}/{self.vehicle}"

    def key(self, topic: Topic) -> str:
        return f"{self.prefix}/{topic.value}"

    @staticmethod
    def any_vehicle(farm: str, topic: Topic) -> str:
        """A selector for `topic` of every vehicle on `farm` (the base subscribes to it)."""
        return f"{ROOT}/{check_id(farm, 'farm id')}/*/{topic.value}"

    @staticmethod
    def parse(key: str) -> tuple[str, str, Topic]:
        """(farm, vehicle, topic) of a concrete key; ValueError if it is not one of ours."""
        parts = key.split("/")
        if len(parts) < 4 or parts[0] != ROOT:
            raise ValueError(f"not an agbot key: {key!r}")
        farm, vehicle = check_id(parts[1], "farm id"), check_id(parts[2], "vehicle id")
        try:
            topic = Topic("/".join(parts[3:]))
        except ValueError:
            raise ValueError(f"unknown topic in {key!r}") from None
        return farm, vehicle, topic

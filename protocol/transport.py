"""Zenoh session settings as data (each side opens its own session from them)."""

from __future__ import annotations

import json
from typing import Literal

from pydantic import BaseModel, ConfigDict, Field, field_validator


class ZenohEndpoints(BaseModel):
    """`router`: the base station embeds the router and listens; `client`: connect to one;
    `peer`: both. Endpoints look like `tcp/127.0.0.1:7447`. Multicast scouting is off: the
    endpoints are explicit."""

    model_config = ConfigDict(frozen=True, extra="forbid")

    mode: Literal["router", "peer", "client"] = "client"
    listen: list[str] = Field(default_factory=list)
    connect: list[str] = Field(default_factory=list)

    @field_validator("listen", "connect")
    @classmethod
    def _endpoints(cls, v: list[str]) -> list[str]:
        for e in v:
            if "/" not in e or e.split("/", 1)[0] not in (
                "tcp",
                "udp",
                "quic",
                "tls",
                "ws",
                "unixsock-stream",
            ):
                raise ValueError(f"{e!r} is not a Zenoh endpoint like tcp/127.0.0.1:7447")
        return v

    def config_items(self) -> list[tuple[str, str]]:
        """(key, JSON5 value) pairs for zenoh.Config.insert_json5."""
        items = [("mode", json.dumps(self.mode)), ("scouting/multicast/enabled", "false")]
        if self.listen:
            items.append(("listen/endpoints", json.dumps(self.listen)))
        if self.connect:
            items.append(("connect/endpoints", json.dumps(self.connect)))
        return items

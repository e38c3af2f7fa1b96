"""Zenoh session settings as data (each side opens its own session from them)."""

from __future__ import annotations

import json
from typing import Any, Literal, Self

from pydantic import BaseModel, ConfigDict, Field, field_validator, model_validator


class ZenohEndpoints(BaseModel):
    """`router`: the base station embeds the router and listens; `client`: connect to one;
    `peer`: both. Endpoints look like `tcp/127.0.0.1:7447`. Multicast scouting is off: the
    endpoints are explicit."""

    model_config = ConfigDict(frozen=True, extra="forbid")

    mode: Literal["router", "peer", "client"] = "client"
    listen: list[str] = Field(default_factory=list)
    connect: list[str] = Field(default_factory=list)
    # Zenoh's usrpwd authentication: this node's own credentials, and on a router the file of
    # `user:password` lines it accepts
    user: str | None = None
    password: str | None = Field(default=None, repr=False)
    credentials_file: str | None = None
    # a router's access control (Zenoh's `access_control` configuration)
    access_control: dict[str, Any] | None = Field(default=None, repr=False)

    @model_validator(mode="after")
    def _auth(self) -> Self:
        if (self.user is None) != (self.password is None):
            raise ValueError("give both the Zenoh user and its password, or neither")
        if self.credentials_file is not None and self.user is None:
            raise ValueError("a router checking credentials needs its own user and password")
        return self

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
        if self.user is not None:
            auth: dict[str, str] = {"user": self.user, "password": self.password or ""}
            if self.credentials_file is not None:
                auth["dictionary_file"] = self.credentials_file
            items.append(("transport/auth/usrpwd", json.dumps(auth)))
        if self.access_control is not None:
            items.append(("access_control", json.dumps(self.access_control)))
        return items

"""The link under the protocol, as httpx has one transport interface with swappable
implementations: `Link` is what the base station and the vehicle use; `ZenohLink` drives a
real Zenoh session, `LoopbackLink` connects parties in one process (tests, simulations) with
Zenoh's semantics, and `LossyLink` wraps either with seeded message loss and link cuts.
Imports only `protocol` and zenoh, so both ends may use it."""

from transport._handles import Callbacks, Handle
from transport._link import (
    Congestion,
    Link,
    LinkError,
    Priority,
    Publisher,
    Query,
    Reliability,
    Reply,
    Sample,
)
from transport._loopback import Loopback, LoopbackLink
from transport._lossy import LossyLink, MessageLoss
from transport._zenoh import ZenohLink

__all__ = [
    "Callbacks",
    "Congestion",
    "Handle",
    "Link",
    "LinkError",
    "Loopback",
    "LoopbackLink",
    "LossyLink",
    "MessageLoss",
    "Priority",
    "Publisher",
    "Query",
    "Reliability",
    "Reply",
    "Sample",
    "ZenohLink",
]

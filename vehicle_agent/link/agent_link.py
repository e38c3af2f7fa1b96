"""The agent's end of the protocol on a link (`transport.Link`: Zenoh in the field, the
loopback in tests): the mission queries (with timeouts), the heartbeat query that proves the
link is up, the operator's commands and the agent's publications.

`last_answer` is the agent's time of the last answer from the base (any query); the safety
supervisor stops the vehicle when it gets too old. Commands arrive on a subscription (and
again in heartbeat answers until confirmed) and wait in `commands` for the control loop;
anything undecodable on the listened keys is logged, counted in `rejected` and ignored.
"""

from __future__ import annotations

import logging
import threading
import time
from collections import deque
from collections.abc import Callable
from typing import Any

from protocol.keys import Topic, VehicleKeys
from protocol.messages import (
    BaseHeartbeat,
    Command,
    CommandAck,
    Event,
    Heartbeat,
    LegDone,
    LegDoneAck,
    LegReply,
    LegRequest,
    MissionReply,
    MissionRequest,
    ParamUpdate,
    PhotoAck,
    PhotoChunk,
    ProtocolError,
    Teleop,
    decode,
    encode,
)
from transport import Congestion, Handle, Link, LinkError, Priority, Reliability, Sample

log = logging.getLogger(__name__)


class AgentLink:
    """One vehicle's end of the protocol on `link` (which it does not close)."""

    def __init__(
        self,
        link: Link,
        keys: VehicleKeys,
        *,
        timeout_s: float = 1.0,
        clock: Callable[[], float] = time.monotonic,
    ) -> None:
        """`clock`: the agent's time (simulated time in a simulation)."""
        self.link = link
        self.keys = keys
        self.timeout_s = timeout_s
        self.clock = clock
        self.last_answer = clock()
        self.rejected = 0
        self.commands: deque[Command] = deque()
        self._cmd_lock = threading.Lock()
        self.param_updates: deque[ParamUpdate] = deque()
        # only the newest joystick state matters
        self.teleop: Teleop | None = None
        self._acks = link.declare_publisher(
            keys.key(Topic.COMMAND_ACK),
            congestion=Congestion.BLOCK,
            reliability=Reliability.RELIABLE,
        )
        self._telemetry = link.declare_publisher(
            keys.key(Topic.TELEMETRY), congestion=Congestion.DROP, priority=Priority.DATA
        )
        self._events = link.declare_publisher(
            keys.key(Topic.EVENT), congestion=Congestion.BLOCK, reliability=Reliability.RELIABLE
        )
        self._declared: list[Handle] = [
            link.declare_subscriber(keys.key(Topic.COMMAND), self._on_command),
            link.declare_subscriber(keys.key(Topic.PARAMS), self._on_params),
            link.declare_subscriber(keys.key(Topic.TELEOP), self._on_teleop),
            link.declare_token(keys.key(Topic.ALIVE)),
            self._acks,
            self._telemetry,
            self._events,
        ]

    def _query(
        self, topic: Topic, msg: Any, expect: type, *, timeout_s: float | None = None
    ) -> Any | None:
        """One query; the decoded reply, or None on timeout, error reply or garbage."""
        try:
            replies = self.link.query(
                self.keys.key(topic),
                encode(msg),
                timeout_s=self.timeout_s if timeout_s is None else timeout_s,
                priority=Priority.DATA_HIGH,
                congestion=Congestion.BLOCK,
            )
        except LinkError as e:
            log.warning("%s: query failed: %s", topic, e)
            return None
        for r in replies:
            if r.error:
                log.warning("%s: the base answered an error: %s", topic, r.payload)
                continue
            try:
                msg = decode(r.payload, expect=expect)
            except ProtocolError as e:
                self.rejected += 1
                log.warning("%s: ignored a reply: %s", topic, e)
                continue
            self.last_answer = self.clock()
            return msg
        return None

    def request_leg(self, req: LegRequest) -> LegReply | None:
        reply: LegReply | None = self._query(Topic.LEG_QUERY, req, LegReply)
        return reply

    def fetch_mission(self, mission_id: str, *, timeout_s: float = 10.0) -> MissionReply | None:
        """The whole plan from the base (a large reply: a longer timeout)."""
        reply: MissionReply | None = self._query(
            Topic.MISSION, MissionRequest(mission_id=mission_id), MissionReply, timeout_s=timeout_s
        )
        return reply

    def report_done(self, rep: LegDone) -> LegDoneAck | None:
        ack: LegDoneAck | None = self._query(Topic.LEG_DONE, rep, LegDoneAck)
        return ack

    def upload_photo(self, chunks: list[PhotoChunk], *, attempts: int = 20) -> bool:
        """Send every chunk until the base has acknowledged the whole photo (True), giving up
        after `attempts` rounds (False: the caller keeps the photo and tries again later)."""
        todo = list(chunks)
        for _ in range(attempts):
            left = []
            for c in todo:
                ack: PhotoAck | None = self._query(Topic.PHOTO, c, PhotoAck)
                if ack is not None and ack.complete:
                    return True
                if ack is None or ack.error is not None:
                    left.append(c)
            if ack is not None and ack.error and "mismatch" in ack.error:
                left = list(chunks)  # the base threw the parts away: start over
            todo = left or todo
        return False

    def heartbeat(self, msg: Heartbeat) -> BaseHeartbeat | None:
        """Ask the base whether it is there; its answer carries unconfirmed commands."""
        reply: BaseHeartbeat | None = self._query(Topic.HEARTBEAT, msg, BaseHeartbeat)
        if reply is not None:
            self._queue(self.commands, reply.commands)
        return reply

    def _received(self, sample: Sample, kind: type) -> Any | None:
        """A pushed message on a listened key; None for garbage (logged, counted)."""
        try:
            return decode(sample.payload, expect=kind)
        except ProtocolError as e:
            self.rejected += 1
            log.warning("ignored a message on %s: %s", sample.key, e)
            return None

    def _on_command(self, sample: Sample) -> None:
        cmd = self._received(sample, Command)
        if cmd is not None:
            self._queue(self.commands, [cmd])

    def _on_params(self, sample: Sample) -> None:
        upd = self._received(sample, ParamUpdate)
        if upd is not None:
            self._queue(self.param_updates, [upd])

    def _on_teleop(self, sample: Sample) -> None:
        msg = self._received(sample, Teleop)
        if msg is not None:
            self.teleop = msg

    def take_teleop(self) -> Teleop | None:
        """The newest joystick state received since the last call, if any."""
        with self._cmd_lock:
            msg, self.teleop = self.teleop, None
        return msg

    def _queue(self, q: deque[Any], items: list[Any]) -> None:
        with self._cmd_lock:
            q.extend(items)

    def _take(self, q: deque[Any]) -> list[Any]:
        with self._cmd_lock:
            out = list(q)
            q.clear()
        return out

    def take_commands(self) -> list[Command]:
        """The commands received since the last call, in order (repeats included)."""
        return self._take(self.commands)

    def take_param_updates(self) -> list[ParamUpdate]:
        """The controller-settings updates received since the last call."""
        return self._take(self.param_updates)

    def acknowledge(self, ack: CommandAck) -> None:
        self._acks.put(encode(ack))

    def publish(self, msg: Any) -> None:
        """Telemetry (dropped rather than queued when the link is congested)."""
        self._telemetry.put(encode(msg))

    def publish_event(self, msg: Event) -> None:
        self._events.put(encode(msg))

    def close(self) -> None:
        """Undeclare what it declared (again: a no-op)."""
        for d in self._declared:
            d.remove()

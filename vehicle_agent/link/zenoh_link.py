"""The agent's Zenoh link: the mission queries (with timeouts), the heartbeat query that
proves the link is up, the operator's commands and the agent's publications.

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

import zenoh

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
from protocol.transport import ZenohEndpoints
from transport import MessageLoss

log = logging.getLogger(__name__)


def open_session(endpoints: ZenohEndpoints) -> Any:
    cfg = zenoh.Config()
    for key, value in endpoints.config_items():
        cfg.insert_json5(key, value)
    return zenoh.open(cfg)


class AgentLink:
    """One vehicle's end of the protocol over a Zenoh session."""

    def __init__(
        self,
        session: Any,
        keys: VehicleKeys,
        *,
        timeout_s: float = 1.0,
        loss: MessageLoss | None = None,
        clock: Callable[[], float] = time.monotonic,
    ) -> None:
        """`loss`: drop that fraction of messages each way (fault injection): a query's
        request before it is sent, or its reply after the base has handled it; puts and
        received commands too. `clock`: the agent's time (simulated time in a simulation)."""
        self.session = session
        self.loss = loss
        self.keys = keys
        self.timeout_s = timeout_s
        self.clock = clock
        self.last_answer = clock()
        self.rejected = 0
        self.commands: deque[Command] = deque()
        self._cmd_lock = threading.Lock()
        self._command_sub = session.declare_subscriber(keys.key(Topic.COMMAND), self._on_command)
        self.param_updates: deque[ParamUpdate] = deque()
        self._params_sub = session.declare_subscriber(keys.key(Topic.PARAMS), self._on_params)
        # only the newest joystick state matters
        self.teleop: Teleop | None = None
        self._teleop_sub = session.declare_subscriber(keys.key(Topic.TELEOP), self._on_teleop)
        self._acks = session.declare_publisher(
            keys.key(Topic.COMMAND_ACK),
            congestion_control=zenoh.CongestionControl.BLOCK,
            reliability=zenoh.Reliability.RELIABLE,
        )
        self._telemetry = session.declare_publisher(
            keys.key(Topic.TELEMETRY),
            congestion_control=zenoh.CongestionControl.DROP,
            priority=zenoh.Priority.DATA,
        )
        self._events = session.declare_publisher(
            keys.key(Topic.EVENT),
            congestion_control=zenoh.CongestionControl.BLOCK,
            reliability=zenoh.Reliability.RELIABLE,
        )
        self._alive = session.liveliness().declare_token(keys.key(Topic.ALIVE))

    def _query(
        self, topic: Topic, msg: Any, expect: type, *, timeout_s: float | None = None
    ) -> Any | None:
        """One query; the decoded reply, or None on timeout, error reply or garbage."""
        if self.loss is not None and self.loss.drop():
            return None  # lost on the way out: the base never sees it
        try:
            replies = self.session.get(
                self.keys.key(topic),
                payload=encode(msg),
                timeout=self.timeout_s if timeout_s is None else timeout_s,
                priority=zenoh.Priority.DATA_HIGH,
                congestion_control=zenoh.CongestionControl.BLOCK,
            )
            for r in replies:
                if r.ok is None:
                    log.warning(
                        "%s: the base answered an error: %s", topic, r.err.payload.to_bytes()
                    )
                    continue
                if self.loss is not None and self.loss.drop():
                    return None  # lost on the way back, after the base acted on it
                try:
                    msg = decode(r.ok.payload.to_bytes(), expect=expect)
                except ProtocolError as e:
                    self.rejected += 1
                    log.warning("%s: ignored a reply: %s", topic, e)
                    continue
                self.last_answer = self.clock()
                return msg
        except zenoh.ZError as e:
            log.warning("%s: query failed: %s", topic, e)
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

    def _received(self, sample: Any, kind: type) -> Any | None:
        """A pushed message on a listened key; None for garbage (logged, counted) or a drop."""
        try:
            msg = decode(sample.payload.to_bytes(), expect=kind)
        except ProtocolError as e:
            self.rejected += 1
            log.warning("ignored a message on %s: %s", sample.key_expr, e)
            return None
        if self.loss is not None and self.loss.drop():
            return None
        return msg

    def _on_command(self, sample: Any) -> None:
        cmd = self._received(sample, Command)
        if cmd is not None:
            self._queue(self.commands, [cmd])

    def _on_params(self, sample: Any) -> None:
        upd = self._received(sample, ParamUpdate)
        if upd is not None:
            self._queue(self.param_updates, [upd])

    def _on_teleop(self, sample: Any) -> None:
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
        self._put(self._acks, ack)

    def publish(self, msg: Any) -> None:
        """Telemetry (dropped rather than queued when the link is congested)."""
        self._put(self._telemetry, msg)

    def publish_event(self, msg: Event) -> None:
        self._put(self._events, msg)

    def _put(self, publisher: Any, msg: Any) -> None:
        if self.loss is None or not self.loss.drop():
            publisher.put(encode(msg))

    def close(self) -> None:
        self._alive.undeclare()
        self._command_sub.undeclare()
        self._params_sub.undeclare()
        self._teleop_sub.undeclare()
        for pub in (self._telemetry, self._events, self._acks):
            pub.undeclare()

"""The agent's Zenoh link: the mission queries (with timeouts) and its publications."""

from __future__ import annotations

import logging
from typing import Any

import zenoh

from protocol.keys import Topic, VehicleKeys
from protocol.messages import (
    Event,
    Heartbeat,
    LegDone,
    LegDoneAck,
    LegReply,
    LegRequest,
    PhotoAck,
    PhotoChunk,
    ProtocolError,
    decode,
    encode,
)
from protocol.transport import ZenohEndpoints
from vehicle_agent.link.faults import MessageLoss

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
    ) -> None:
        """`loss`: drop that fraction of messages each way (fault injection): a query's
        request before it is sent, or its reply after the base has handled it; puts too."""
        self.session = session
        self.loss = loss
        self.keys = keys
        self.timeout_s = timeout_s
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
        self._heartbeat = session.declare_publisher(
            keys.key(Topic.HEARTBEAT), congestion_control=zenoh.CongestionControl.DROP
        )
        self._alive = session.liveliness().declare_token(keys.key(Topic.ALIVE))

    def _query(self, topic: Topic, msg: Any, expect: type) -> Any | None:
        """One query; the decoded reply, or None on timeout, error reply or garbage."""
        if self.loss is not None and self.loss.drop():
            return None  # lost on the way out: the base never sees it
        try:
            replies = self.session.get(
                self.keys.key(topic),
                payload=encode(msg),
                timeout=self.timeout_s,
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
                    return decode(r.ok.payload.to_bytes(), expect=expect)
                except ProtocolError as e:
                    log.warning("%s: ignored a reply: %s", topic, e)
        except zenoh.ZError as e:
            log.warning("%s: query failed: %s", topic, e)
        return None

    def request_leg(self, req: LegRequest) -> LegReply | None:
        reply: LegReply | None = self._query(Topic.LEG_QUERY, req, LegReply)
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

    def publish(self, msg: Any) -> None:
        """Telemetry (dropped rather than queued when the link is congested)."""
        self._put(self._telemetry, msg)

    def publish_event(self, msg: Event) -> None:
        self._put(self._events, msg)

    def publish_heartbeat(self, msg: Heartbeat) -> None:
        self._put(self._heartbeat, msg)

    def _put(self, publisher: Any, msg: Any) -> None:
        if self.loss is None or not self.loss.drop():
            publisher.put(encode(msg))

    def close(self) -> None:
        self._alive.undeclare()
        for pub in (self._telemetry, self._events, self._heartbeat):
            pub.undeclare()

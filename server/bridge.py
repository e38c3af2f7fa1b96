"""The base station's end of the mission protocol, on a link (`transport.Link`).

It answers the agents' `mission/leg` and `mission/done` queries from each vehicle's stored
mission and persisted progress (`server.progress`), and keeps the latest telemetry, heartbeat
and events per vehicle. Operator commands are pushed on the vehicle's `command` key and kept
in a persisted outbox, answered with every heartbeat, until the agent confirms it has handled
them. Anything undecodable is answered with a query error (or, on a
subscription, dropped) and logged; the bridge carries on.

A vehicle writes only into its own jobs: its key names it (the router lets it use no other),
and a photo it sends must name a mission handed to it (`assign`); leg completions are checked
against its own mission's progress. Messages over MAX_MESSAGE bytes are dropped, event
details are cut to MAX_EVENT_DETAIL; every refusal is counted by its reason (`rejections`).
"""

from __future__ import annotations

import logging
import threading
import time
from collections import Counter, defaultdict, deque
from collections.abc import Callable
from pathlib import Path
from typing import Any

from protocol.keys import Topic, VehicleKeys, check_id
from protocol.messages import (
    MAX_EVENT_DETAIL,
    BaseHeartbeat,
    Command,
    CommandAck,
    CommandName,
    Event,
    Heartbeat,
    LegDone,
    LegRequest,
    MissionReply,
    MissionRequest,
    ParamUpdate,
    PhotoAck,
    PhotoChunk,
    ProtocolError,
    Telemetry,
    Teleop,
    decode,
    encode,
)
from protocol.mission import Mission
from protocol.store import JsonRecord
from server.files import private_dir
from server.photos import PhotoLimits, PhotoStore
from server.progress import MissionProgress
from transport import Callbacks, Congestion, Handle, Link, Priority, Query, Sample

log = logging.getLogger(__name__)
MAX_MESSAGE = 512 * 1024  # [bytes] any message: a photo chunk (256 kB as base64) fits


class CommandOutbox:
    """One vehicle's commands not yet confirmed, in memory and persisted on every change
    (read from disk once: a restarted base goes on with the same ids and pending ones)."""

    def __init__(self, path: Path) -> None:
        self._store = JsonRecord(path)
        data = self._store.load() or {}
        self.next_id = int(data.get("next_id", 0))
        self.pending = [Command.model_validate(c) for c in data.get("pending", [])]

    def add(self, name: CommandName, mission_id: str | None) -> Command:
        cmd = Command(command=name, command_id=self.next_id, mission_id=mission_id)
        self.next_id += 1
        self.pending.append(cmd)
        self._save()
        return cmd

    def confirm(self, last_handled: int) -> list[Command]:
        """Drop what the agent has handled (ids up to `last_handled`); the rest."""
        left = [c for c in self.pending if c.command_id > last_handled]
        if len(left) != len(self.pending):
            self.pending = left
            self._save()
        return list(left)

    def _save(self) -> None:
        self._store.save(
            {"next_id": self.next_id, "pending": [c.model_dump(mode="json") for c in self.pending]}
        )


def ping_key(farm: str) -> str:
    return f"agbot/{farm}/_base/ping"


class Bridge:
    """The base's end on `link` (which it does not close), serving `farm`'s vehicles from the
    missions assigned to them, its records kept under `data_dir`."""

    def __init__(
        self,
        link: Link,
        farm: str,
        data_dir: str | Path,
        *,
        photo_limits: PhotoLimits | None = None,
    ) -> None:
        self.link = link
        private_dir(Path(data_dir) / "photos")  # 0700, as the progress and outboxes in it
        self.photos = PhotoStore(Path(data_dir) / "photos", limits=photo_limits)
        self.farm = farm
        self.data_dir = Path(data_dir)
        self._lock = threading.Lock()
        self._progress: dict[str, MissionProgress] = {}
        self.telemetry: dict[str, Telemetry] = {}
        self.heartbeats: dict[str, Heartbeat] = {}
        self.events: dict[str, deque[Event]] = defaultdict(lambda: deque(maxlen=1000))
        self.command_acks: dict[str, list[CommandAck]] = defaultdict(list)
        self.last_seen: dict[str, float] = {}  # vehicle -> wall time of its last heartbeat
        self.rejections: Counter[str] = Counter()  # refused messages by reason
        self._handed: dict[str, set[str]] = defaultdict(set)  # vehicle -> its missions' ids
        self._listeners: Callbacks[[str, Telemetry | Event]] = Callbacks()
        self._update_id = 0
        self._outboxes: dict[str, CommandOutbox] = {}
        any_ = VehicleKeys.any_vehicle
        self._decls = [
            link.declare_queryable(any_(farm, Topic.LEG_QUERY), self._on_leg_query),
            link.declare_queryable(any_(farm, Topic.LEG_DONE), self._on_done_query),
            link.declare_queryable(any_(farm, Topic.MISSION), self._on_mission_query),
            link.declare_queryable(any_(farm, Topic.PHOTO), self._on_photo_query),
            link.declare_queryable(any_(farm, Topic.HEARTBEAT), self._on_heartbeat),
            link.declare_subscriber(any_(farm, Topic.TELEMETRY), self._on_telemetry),
            link.declare_subscriber(any_(farm, Topic.EVENT), self._on_event),
            link.declare_subscriber(any_(farm, Topic.COMMAND_ACK), self._on_command_ack),
            # proves the bridge is reachable through the router (vehicles may not ask it)
            link.declare_queryable(ping_key(farm), lambda q: q.reply(b"")),
        ]

    def on_message(self, listener: Callable[[str, Telemetry | Event], None]) -> Handle:
        """Call `listener(vehicle, message)` with each telemetry message and event as it comes
        (on the link's thread; one that raises is logged), until the handle is removed."""
        return self._listeners.add(listener)

    def assign(self, vehicle: str, mission: Mission) -> MissionProgress:
        """Give `vehicle` its mission (resuming its persisted progress if it is the same one)."""
        path = self.data_dir / vehicle / "progress.json"
        with self._lock:
            p = MissionProgress.open(mission, path)
            self._progress[vehicle] = p
            self._handed[vehicle].add(mission.mission_id)
            return p

    @property
    def rejected(self) -> int:
        """Messages refused, of any reason."""
        return sum(self.rejections.values())

    def _reject(self, reason: str) -> None:
        self.rejections[reason] += 1

    def progress(self, vehicle: str) -> MissionProgress | None:
        return self._progress.get(vehicle)

    def command(self, vehicle: str, name: CommandName) -> Command:
        """Send `vehicle` an operator command: pushed now, and repeated in every heartbeat
        answer until the agent confirms it (the outbox survives a base restart)."""
        check_id(vehicle, "vehicle id")
        with self._lock:
            mission = self._progress.get(vehicle)
            cmd = self._outbox(vehicle).add(
                name, mission.mission.mission_id if mission is not None else None
            )
        self.link.put(
            VehicleKeys(self.farm, vehicle).key(Topic.COMMAND),
            encode(cmd),
            congestion=Congestion.BLOCK,
            priority=Priority.INTERACTIVE_HIGH,
        )
        return cmd

    def tune(self, vehicle: str, changes: dict[str, float | None]) -> ParamUpdate:
        """Send `vehicle` live controller settings to change (raises ValueError for invalid
        ones); the agent checks them again (its own limits), applies them at a loop boundary
        and logs an event either way."""
        check_id(vehicle, "vehicle id")
        with self._lock:
            self._update_id += 1
            upd = ParamUpdate(update_id=self._update_id, changes=changes)
        self.link.put(
            VehicleKeys(self.farm, vehicle).key(Topic.PARAMS),
            encode(upd),
            congestion=Congestion.BLOCK,
        )
        return upd

    def teleop(self, vehicle: str, msg: Teleop) -> None:
        """Pass the operator's joystick state to `vehicle` (in manual mode, about 10 Hz; the
        agent stops the vehicle when these stop coming)."""
        self.link.put(
            VehicleKeys(self.farm, check_id(vehicle, "vehicle id")).key(Topic.TELEOP),
            encode(msg),
            congestion=Congestion.DROP,
            priority=Priority.INTERACTIVE_HIGH,
            express=True,
        )

    def pending_commands(self, vehicle: str) -> list[Command]:
        with self._lock:
            return list(self._outbox(vehicle).pending)

    def _outbox(self, vehicle: str) -> CommandOutbox:
        box = self._outboxes.get(vehicle)
        if box is None:
            box = self._outboxes[vehicle] = CommandOutbox(self.data_dir / vehicle / "commands.json")
        return box

    def connected(self, vehicle: str, *, within_s: float = 3.0) -> bool:
        seen = self.last_seen.get(vehicle)
        return seen is not None and time.monotonic() - seen <= within_s

    def close(self) -> None:
        """Undeclare everything (again: a no-op)."""
        decls, self._decls = self._decls, []
        for d in decls:
            d.remove()

    # --- handlers (the link's callback threads) ---------------------------------------------

    def _vehicle(self, key: str) -> str | None:
        try:
            _, vehicle, _ = VehicleKeys.parse(key)
        except ValueError as e:
            log.warning("ignored a message on %s: %s", key, e)
            return None
        return vehicle

    def _decode_query(self, query: Query, kind: type) -> Any | None:
        """The query's message, or None after answering an error (garbage is counted)."""
        if len(query.payload) > MAX_MESSAGE:
            self._reject("too_large")
            query.reply_err(f"over {MAX_MESSAGE} bytes".encode())
            return None
        try:
            return decode(query.payload, expect=kind)
        except ProtocolError as e:
            self._reject("undecodable")
            log.warning("rejected a query on %s: %s", query.key, e)
            query.reply_err(f"protocol error: {e}".encode())
            return None

    def _on_photo_query(self, query: Query) -> None:
        chunk = self._decode_query(query, PhotoChunk)
        if chunk is None:
            return
        vehicle = self._vehicle(query.key)
        with self._lock:
            handed = vehicle is not None and chunk.mission_id in self._handed.get(vehicle, ())
        if chunk.mission_id is not None and not handed:
            self._reject("photo_foreign_mission")
            log.warning("refused a photo of mission %s from %s", chunk.mission_id[:12], vehicle)
            ack = PhotoAck(
                sha256=chunk.sha256,
                index=chunk.index,
                complete=False,
                error=f"mission {chunk.mission_id[:12]} was not handed to {vehicle}",
            )
        else:
            ack = self.photos.on_chunk(chunk, vehicle=vehicle)
            if ack.error is not None:
                self._reject("photo")
        query.reply(encode(ack))

    def _answer(self, query: Query, kind: type, handle: Any) -> None:
        key = query.key
        msg = self._decode_query(query, kind)
        if msg is None:
            return
        vehicle = self._vehicle(key)
        with self._lock:
            progress = self._progress.get(vehicle or "")
            if progress is None:
                query.reply_err(f"no mission for vehicle {vehicle!r}".encode())
                return
            reply = handle(progress, msg)
        query.reply(encode(reply))

    def _on_leg_query(self, query: Query) -> None:
        self._answer(query, LegRequest, lambda p, m: p.on_request(m))

    def _on_mission_query(self, query: Query) -> None:
        def plan(p: MissionProgress, m: MissionRequest) -> MissionReply:
            if m.mission_id != p.mission.mission_id:
                return MissionReply(
                    mission_id=m.mission_id,
                    error=f"the vehicle's mission is {p.mission.mission_id[:12]}, not this one",
                )
            return MissionReply(mission_id=m.mission_id, mission=p.mission)

        self._answer(query, MissionRequest, plan)

    def _on_done_query(self, query: Query) -> None:
        self._answer(query, LegDone, lambda p, m: p.on_done(m))

    def _on_sample(self, sample: Sample, kind: type, store: Any) -> None:
        vehicle = self._vehicle(sample.key)
        if vehicle is None:
            return
        if len(sample.payload) > MAX_MESSAGE:
            self._reject("too_large")
            log.warning("dropped a message of %d bytes on %s", len(sample.payload), sample.key)
            return
        try:
            store(vehicle, decode(sample.payload, expect=kind))
        except ProtocolError as e:
            self._reject("undecodable")
            log.warning("dropped a message on %s: %s", sample.key, e)

    def _tell(self, vehicle: str, msg: Telemetry | Event) -> None:
        for listen in self._listeners:
            try:
                listen(vehicle, msg)
            except Exception:  # a listener's fault must not stop the protocol
                log.exception("a bridge listener failed")

    def _on_telemetry(self, sample: Sample) -> None:
        def store(v: str, t: Telemetry) -> None:
            self.telemetry[v] = t
            self._tell(v, t)

        self._on_sample(sample, Telemetry, store)

    def _on_heartbeat(self, query: Query) -> None:
        hb = self._decode_query(query, Heartbeat)
        if hb is None:
            return
        vehicle = self._vehicle(query.key)
        if vehicle is None:
            query.reply_err(b"not a vehicle key")
            return
        with self._lock:
            self.heartbeats[vehicle] = hb
            self.last_seen[vehicle] = time.monotonic()
            left = self._outbox(vehicle).confirm(hb.last_command_id)
            progress = self._progress.get(vehicle)
        reply = BaseHeartbeat(
            commands=left,
            mission_id=progress.mission.mission_id if progress is not None else None,
        )
        query.reply(encode(reply))

    def _on_command_ack(self, sample: Sample) -> None:
        self._on_sample(sample, CommandAck, lambda v, a: self.command_acks[v].append(a))

    def _on_event(self, sample: Sample) -> None:
        def store(v: str, e: Event) -> None:
            if len(e.detail) > MAX_EVENT_DETAIL:  # kept: its start says what happened
                self._reject("event_detail_cut")
                e = e.model_copy(update={"detail": e.detail[:MAX_EVENT_DETAIL] + "..."})
            self.events[v].append(e)
            self._tell(v, e)

        self._on_sample(sample, Event, store)

"""The agent's side of the mission exchange.

It persists what it knows before acting on it: `acked` (the last leg the base acknowledged as
done), `pending` (a leg it completed but whose report is not yet acknowledged) and `photos`
(the samples whose photo the base has). After a
restart it first re-reports a pending leg, never drives it again; an unfinished leg is driven
again from its start (it was never done). Requests and reports are retried until answered.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Literal

from protocol.messages import LegDone, LegDoneAck, LegReply, LegRequest
from protocol.mission import MissionLeg
from protocol.store import JsonRecord

Next = tuple[Literal["request"], LegRequest] | tuple[Literal["report"], LegDone]


@dataclass
class MissionClient:
    mission_id: str
    store: JsonRecord
    acked: int = -1
    pending: int | None = None
    pending_t: float = 0.0
    current: MissionLeg | None = None
    finished: bool = False
    photos: set[str] = field(default_factory=set)  # samples whose photo the base acknowledged
    _request_id: int = 0

    @classmethod
    def open(cls, mission_id: str, path: str | Path) -> MissionClient:
        store = JsonRecord(path)
        c = cls(mission_id, store)
        data = store.load()
        if data is not None and data.get("mission_id") == mission_id:
            c.acked = int(data["acked"])
            c.pending = data.get("pending")
            c.pending_t = float(data.get("pending_t", 0.0))
            c._request_id = int(data.get("request_id", 0))
            c.photos = set(data.get("photos", []))
        c._save()
        return c

    def _save(self) -> None:
        self.store.save(
            {
                "mission_id": self.mission_id,
                "acked": self.acked,
                "pending": self.pending,
                "pending_t": self.pending_t,
                "request_id": self._request_id,
                "photos": sorted(self.photos),
            }
        )

    def next_message(self) -> Next | None:
        """What to send now (and again on every timeout until it is answered); None while a
        leg is being driven or when the mission is finished."""
        if self.finished:
            return None
        if self.pending is not None:
            return (
                "report",
                LegDone(mission_id=self.mission_id, seq=self.pending, t=self.pending_t),
            )
        if self.current is not None:
            return None
        self._request_id += 1
        return (
            "request",
            LegRequest(
                mission_id=self.mission_id, last_done=self.acked, request_id=self._request_id
            ),
        )

    def on_reply(self, rep: LegReply) -> MissionLeg | None:
        """The leg to drive, if this reply gives one (stale or foreign replies are ignored)."""
        if (
            rep.mission_id != self.mission_id
            or self.current is not None
            or self.pending is not None
        ):
            return None
        if rep.status == "done":
            self.finished = True
            return None
        if rep.status != "leg" or rep.leg is None or rep.leg.seq <= self.acked:
            return None
        # the base may be ahead of us (we lost an ack): its record is the truth
        self.acked = rep.leg.seq - 1
        self.current = rep.leg
        self._save()
        return rep.leg

    def completed(self, t: float) -> LegDone:
        """The leg being driven is complete: remember it before reporting it."""
        assert self.current is not None
        self.pending, self.pending_t = self.current.seq, t
        self.current = None
        self._save()
        return LegDone(mission_id=self.mission_id, seq=self.pending, t=t)

    def on_ack(self, ack: LegDoneAck) -> None:
        if ack.mission_id != self.mission_id or self.pending is None or ack.seq != self.pending:
            return
        if ack.ok:
            self.acked, self.pending = self.pending, None
        else:  # the base expects another leg: drop the report and ask again
            self.pending = None
            self.acked = ack.next_seq - 1
        self._save()

    def photo_stored(self, sample_id: str) -> None:
        """The base acknowledged this sample's photo: never take it again."""
        self.photos.add(sample_id)
        self._save()

    def abandon_current(self) -> None:
        """A restart interrupted the leg being driven: it will be served again."""
        self.current = None

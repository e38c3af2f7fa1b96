"""The base station's side of the mission exchange: serve legs, record completions.

The base is the authority on progress: `done` is the highest leg it has recorded as completed
(legs complete strictly in order). A report for the next leg is recorded; a repeat of a
recorded one is acknowledged again (its first ack was lost); a report that would skip a leg is
refused. A request names the agent's `last_done`: if the agent is behind the base's record
(it lost an ack), the base serves its own next leg, which tells the agent where it is. The
record is persisted before any acknowledgement leaves, so a base restart loses nothing.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

from protocol.messages import LegDone, LegDoneAck, LegReply, LegRequest
from protocol.mission import Mission
from protocol.store import JsonRecord


@dataclass
class LegRecord:
    seq: int
    completed_t: float | None = None
    served: int = 0  # how often the leg was served (attempts, across retries and restarts)
    started_t: float | None = None  # agent time of the first request that served it


@dataclass
class MissionProgress:
    mission: Mission
    store: JsonRecord
    done: int = -1
    records: dict[int, LegRecord] = field(default_factory=dict)

    @classmethod
    def open(cls, mission: Mission, path: str | Path) -> MissionProgress:
        """Progress of `mission`, resumed from `path` if it holds this mission's record."""
        store = JsonRecord(path)
        p = cls(mission, store)
        data = store.load()
        if data is not None and data.get("mission_id") == mission.mission_id:
            p.done = int(data["done"])
            for r in data.get("records", []):
                p.records[int(r["seq"])] = LegRecord(
                    int(r["seq"]), r.get("completed_t"), int(r.get("served", 0)), r.get("started_t")
                )
        else:
            p._save()
        return p

    @property
    def finished(self) -> bool:
        return self.done >= len(self.mission.legs) - 1

    def _save(self) -> None:
        self.store.save(
            {
                "mission_id": self.mission.mission_id,
                "done": self.done,
                "records": [r.__dict__ for r in sorted(self.records.values(), key=lambda r: r.seq)],
            }
        )

    def on_request(self, req: LegRequest) -> LegReply:
        mid = self.mission.mission_id
        if req.mission_id != mid:
            return LegReply(
                mission_id=mid,
                request_id=req.request_id,
                status="error",
                error=f"unknown mission {req.mission_id!r}; the vehicle's mission is {mid!r}",
            )
        if req.last_done > self.done:
            return LegReply(
                mission_id=mid,
                request_id=req.request_id,
                status="error",
                error=f"leg {req.last_done} is not recorded as done (the base has {self.done})",
            )
        if self.finished:
            return LegReply(mission_id=mid, request_id=req.request_id, status="done")
        seq = self.done + 1
        rec = self.records.setdefault(seq, LegRecord(seq))
        rec.served += 1
        if rec.started_t is None:
            rec.started_t = req.t
        self._save()
        return LegReply(
            mission_id=mid, request_id=req.request_id, status="leg", leg=self.mission.legs[seq]
        )

    def on_done(self, rep: LegDone) -> LegDoneAck:
        mid = self.mission.mission_id
        if rep.mission_id != mid:
            return LegDoneAck(
                mission_id=mid,
                seq=rep.seq,
                ok=False,
                next_seq=self.done + 1,
                error=f"unknown mission {rep.mission_id!r}",
            )
        if rep.seq <= self.done:  # a repeat: its first ack was lost
            return LegDoneAck(mission_id=mid, seq=rep.seq, ok=True, next_seq=self.done + 1)
        if rep.seq != self.done + 1 or rep.seq >= len(self.mission.legs):
            return LegDoneAck(
                mission_id=mid,
                seq=rep.seq,
                ok=False,
                next_seq=self.done + 1,
                error=f"leg {rep.seq} cannot be done before leg {self.done + 1}",
            )
        self.done = rep.seq
        self.records.setdefault(rep.seq, LegRecord(rep.seq)).completed_t = rep.t
        self._save()  # persisted before the ack leaves
        return LegDoneAck(mission_id=mid, seq=rep.seq, ok=True, next_seq=self.done + 1)

"""The agent's mission runner: ask for a leg, drive it on the platform, photograph its sample,
upload the photo until the base has it, report the leg, and so on until the base says done.

A leg is reported only after its photo is acknowledged, so the base's record of a leg means
its photo is stored. Telemetry goes out at `telemetry_hz` and a heartbeat at 1 Hz, both in the
platform's time.
"""

from __future__ import annotations

import logging
from collections.abc import Callable
from dataclasses import dataclass, field

from protocol.messages import Event, Heartbeat, Mode, Telemetry, chunks_of
from protocol.mission import MissionLeg
from vehicle_agent.link.mission_client import MissionClient
from vehicle_agent.link.mission_loop import run_mission
from vehicle_agent.link.zenoh_link import AgentLink
from vehicle_agent.platforms.base import Photo, Platform

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class PhotoRecord:
    sample_id: str
    seq: int
    photo: Photo
    sha256: str
    uploads: int  # rounds of upload it took


@dataclass
class MissionAgent:
    link: AgentLink
    client: MissionClient
    platform: Platform
    telemetry_hz: float = 10.0
    leg_budget_s: float = 600.0
    photo_rounds: int = 5
    on_leg: Callable[[int, float | None], None] | None = None  # (seq, completed at or None)
    mode: Mode = "idle"
    photos: dict[str, PhotoRecord] = field(default_factory=dict)
    events: list[Event] = field(default_factory=list)
    _next_tel: float = 0.0
    _next_hb: float = 0.0
    _seq: int | None = None

    def __post_init__(self) -> None:
        self.platform.on_tick = self._tick

    @property
    def seq(self) -> int | None:
        """The leg being driven (or last driven)."""
        return self._seq

    def event(self, kind: str, detail: str = "", seq: int | None = None) -> None:
        ev = Event(t=self.platform.time, kind=kind, detail=detail, seq=seq)
        self.events.append(ev)
        self.link.publish_event(ev)

    def _set_mode(self, mode: Mode) -> None:
        if mode != self.mode:
            self.event("mode", f"{self.mode} -> {mode}", self._seq)
            self.mode = mode

    def _tick(self, t: float) -> None:
        if t + 1e-9 >= self._next_tel:
            self._next_tel += 1.0 / self.telemetry_hz
            self.link.publish(
                Telemetry(
                    t=t,
                    mission_id=self.client.mission_id,
                    seq=self._seq,
                    mode=self.mode,
                    **self.platform.telemetry(),
                )
            )
        if t + 1e-9 >= self._next_hb:
            self._next_hb += 1.0
            self.link.publish_heartbeat(Heartbeat(t=t, mode=self.mode, uptime_s=t))

    def _drive(self, leg: MissionLeg) -> float | None:
        self._seq = leg.seq
        self._set_mode("running")
        t = self._drive_and_photograph(leg)
        if self.on_leg is not None:
            self.on_leg(leg.seq, t)
        return t

    def _drive_and_photograph(self, leg: MissionLeg) -> float | None:
        t = self.platform.drive_leg(leg, budget_s=self.leg_budget_s)
        if t is None:
            self.event("leg_timeout", f"not completed within {self.leg_budget_s:g} s", leg.seq)
            return None
        for action in leg.actions:
            if action.sample_id in self.photos:
                continue
            if not self._photograph(leg, action.sample_id):
                return None  # the base will serve this leg again; the photo is retried then
        return t

    def _photograph(self, leg: MissionLeg, sample_id: str) -> bool:
        photo = self.platform.photograph()
        chunks = chunks_of(
            photo.png,
            sample_id=sample_id,
            mission_id=self.client.mission_id,
            seq=leg.seq,
            x=photo.x,
            y=photo.y,
            theta=photo.theta,
            t=photo.t,
        )
        for k in range(1, self.photo_rounds + 1):
            if self.link.upload_photo(chunks):
                self.photos[sample_id] = PhotoRecord(sample_id, leg.seq, photo, chunks[0].sha256, k)
                self.event("photo", f"{sample_id} {len(photo.png)} bytes", leg.seq)
                return True
            log.warning("photo %s not acknowledged yet (round %d)", sample_id, k)
        self.event("photo_retry", f"{sample_id} not acknowledged", leg.seq)
        return False

    def run(self, *, max_rounds: int = 1_000_000) -> bool:
        """True once the base says the mission is done."""
        self.event("start", self.client.mission_id)
        done = run_mission(
            self.link,
            self.client,
            self._drive,
            max_rounds=max_rounds,
            clock=lambda: self.platform.time,
        )
        self._set_mode("done" if done else "failed")
        return done

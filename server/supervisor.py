"""The job supervisor: a thread that keeps the stored jobs in step with their vehicles, starts
scheduled jobs when their time has come, and analyses new photos. The writes that follow the
vehicles are made here, so that the API's reads need make none."""

from __future__ import annotations

import logging
import threading
from collections.abc import Callable
from dataclasses import dataclass
from datetime import UTC, datetime

from sqlalchemy.orm import Session, sessionmaker

from server import crud
from server.bridge import Bridge
from server.errors import ConflictError
from server.jobs import apply_command, sync_progress
from server.models import aware
from server.weeds import analyse_new_photos

log = logging.getLogger(__name__)
THREAD = "job-supervisor"  # its thread's name: the writes a test of the reads leaves out


@dataclass
class JobSupervisor:
    sessions: sessionmaker[Session]
    bridge: Bridge
    period_s: float = 1.0

    def __post_init__(self) -> None:
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name=THREAD, daemon=True)
        self._unreadable: set[str] = set()  # photos that would not analyse: not tried again

    def start(self) -> None:
        self._thread.start()

    def close(self) -> None:
        self._stop.set()
        if self._thread.is_alive():
            self._thread.join(5.0)

    def _run(self) -> None:
        rounds: tuple[Callable[[], object], ...] = (
            lambda: self.step(datetime.now(UTC)),
            self.analyse_photos,
        )
        while not self._stop.wait(self.period_s):
            for work in rounds:
                try:
                    work()
                except Exception:  # a bad row must not stop the supervision of the others
                    log.exception("job supervision failed; trying again")

    def step(self, now: datetime) -> list[tuple[str, str]]:
        """One round: (job id, what happened) for each job that changed."""
        out: list[tuple[str, str]] = []
        with self.sessions() as s, s.begin():
            for job in crud.running_jobs(s):
                if sync_progress(job, self.bridge):
                    out.append((job.id, job.status))
            for job in crud.scheduled_jobs(s):
                start_at = aware(job.start_at) if job.start_at is not None else None
                if start_at is None or start_at > now or job.vehicle_id is None:
                    continue
                if not self.bridge.connected(job.vehicle_id):
                    continue
                try:
                    apply_command(s, job, "start", self.bridge)
                except ConflictError as e:
                    log.info("scheduled job %s waits: %s", job.id, e)
                    continue
                out.append((job.id, "running"))
        return out

    def analyse_photos(self) -> int:
        """Analyse a few new photos and keep the analyses; how many."""
        return analyse_new_photos(self.sessions, self.bridge.photos, skip=self._unreadable)

"""Mission rehearsals on the base station: a planned job's mission driven in simulation
before the vehicle goes out.

The server never imports the vehicle: it depends on a `Rehearser`, which the composition
root (agbot) fills (worker processes running `agbot rehearse`). `Rehearsals` runs at most
`running` of them at once and queues at most `queued` more (a full queue is `BusyError`,
503 with Retry-After); each keeps its files under <data>/rehearsals/<job_id>/ (the
rehearser's outputs and `status.json`), so a result outlives a restart with no database
table.
"""

from __future__ import annotations

import json
import logging
import shutil
import threading
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal, Protocol

from pydantic import BaseModel, Field

from protocol.mission import Mission
from server.errors import ConflictError, NotFoundError

log = logging.getLogger(__name__)

State = Literal["queued", "running", "done", "failed"]
ProgressFn = Callable[[int, int], None]  # legs rehearsed, legs in all


class RehearsalError(Exception):
    """The rehearser could not rehearse (its message says why, for the farmer)."""


class BusyError(Exception):
    """As many rehearsals as allowed are running or queued: try again in `retry_after_s`."""

    def __init__(self, message: str, retry_after_s: int) -> None:
        super().__init__(message)
        self.retry_after_s = retry_after_s


@dataclass(frozen=True)
class RehearsalRequest:
    """What a rehearsal needs: the mission, the crop's row spacing [m] and the field's holes
    (GeoJSON geometries, WGS84) that the vehicle must not enter."""

    mission: Mission
    row_spacing: float
    holes: list[dict[str, Any]]


class Rehearser(Protocol):
    """Rehearses one mission into `out` (summary.json, legs.csv, damage.geojson,
    path.geojson, rehearsal.png), calling `progress` as legs are done; raises
    RehearsalError if it cannot. Blocking: `Rehearsals` calls it on its own threads."""

    def __call__(self, request: RehearsalRequest, out: Path, *, progress: ProgressFn) -> None: ...

    def close(self) -> None:
        """Stop the rehearsals under way (the base station is stopping)."""


class RehearsalPublic(BaseModel):
    """A job's rehearsal: its state and progress, and once done its summary (the figures of
    `agbot rehearse`), the driven path and the crop damage as GeoJSON (WGS84)."""

    job_id: str
    state: State
    legs_done: int = 0
    legs_total: int = 0
    error: str | None = None
    summary: dict[str, Any] | None = None
    damage: dict[str, Any] | None = Field(default=None, description="GeoJSON, WGS84")
    path: dict[str, Any] | None = Field(default=None, description="GeoJSON, WGS84")


class Rehearsals:
    """The base station's rehearsals, bounded: `running` at once, `queued` more waiting."""

    def __init__(
        self, rehearser: Rehearser, root: Path, *, running: int = 1, queued: int = 2
    ) -> None:
        self.rehearser, self.root = rehearser, root
        self.limit = running + queued
        self._pool = ThreadPoolExecutor(max_workers=running, thread_name_prefix="rehearsal")
        self._lock = threading.Lock()
        self._active: dict[str, RehearsalPublic] = {}  # queued or running, by job

    def _dir(self, job_id: str) -> Path:
        return self.root / job_id

    def start(self, job_id: str, request: RehearsalRequest) -> RehearsalPublic:
        """Queue a rehearsal of the job (ConflictError if one is under way for it, BusyError
        if the queue is full)."""
        total = len(request.mission.legs)
        with self._lock:
            if job_id in self._active:
                raise ConflictError("a rehearsal of this job is under way", "rehearsing")
            if len(self._active) >= self.limit:
                raise BusyError(
                    f"{len(self._active)} rehearsals are running or queued; try again later",
                    retry_after_s=30,
                )
            st = RehearsalPublic(job_id=job_id, state="queued", legs_total=total)
            self._active[job_id] = st
        out = self._dir(job_id)
        if out.exists():
            shutil.rmtree(out)  # the new rehearsal replaces the last
        out.mkdir(parents=True)
        self._save(st)
        self._pool.submit(self._run, job_id, request)
        return st

    def _run(self, job_id: str, request: RehearsalRequest) -> None:
        self._update(job_id, state="running")
        try:
            self.rehearser(
                request,
                self._dir(job_id),
                progress=lambda done, total: self._update(job_id, legs_done=done, legs_total=total),
            )
        except RehearsalError as e:
            self._finish(job_id, state="failed", error=str(e))
        except Exception as e:  # a bug must not kill the worker thread: say it, keep it
            log.exception("rehearsal of job %s", job_id)
            self._finish(job_id, state="failed", error=f"internal error: {e}")
        else:
            self._finish(job_id, state="done", error=None)

    def _update(self, job_id: str, **changes: Any) -> None:
        with self._lock:
            st = self._active[job_id].model_copy(update=changes)
            self._active[job_id] = st
        self._save(st)

    def _finish(self, job_id: str, *, state: State, error: str | None) -> None:
        with self._lock:
            st = self._active.pop(job_id)
        done = st.legs_total if state == "done" else st.legs_done
        self._save(st.model_copy(update={"state": state, "error": error, "legs_done": done}))

    def _save(self, st: RehearsalPublic) -> None:
        path = self._dir(st.job_id) / "status.json"
        tmp = path.with_suffix(".tmp")
        tmp.write_text(st.model_dump_json(), encoding="utf-8")
        tmp.replace(path)

    def status(self, job_id: str) -> RehearsalPublic | None:
        """The state and progress only (cheap: for the event stream)."""
        with self._lock:
            st = self._active.get(job_id)
        if st is not None:
            return st
        path = self._dir(job_id) / "status.json"
        try:
            st = RehearsalPublic.model_validate_json(path.read_text(encoding="utf-8"))
        except (FileNotFoundError, ValueError):
            return None
        if st.state in ("queued", "running"):  # under way when the base station stopped
            return st.model_copy(update={"state": "failed", "error": "stopped by a restart"})
        return st

    def get(self, job_id: str) -> RehearsalPublic:
        """The rehearsal with its results once done (NotFoundError if there was none)."""
        st = self.status(job_id)
        if st is None:
            raise NotFoundError(f"job {job_id} has not been rehearsed")
        if st.state != "done":
            return st
        out = self._dir(job_id)
        return st.model_copy(
            update={
                "summary": _read_json(out / "summary.json"),
                "damage": _read_json(out / "damage.geojson"),
                "path": _read_json(out / "path.geojson"),
            }
        )

    def png(self, job_id: str) -> Path:
        path = self._dir(job_id) / "rehearsal.png"
        if not path.is_file():
            raise NotFoundError(f"job {job_id} has no rehearsal picture")
        return path

    def forget(self, job_id: str) -> None:
        """Drop a finished rehearsal's files (its job is deleted)."""
        with self._lock:
            if job_id in self._active:
                return
        shutil.rmtree(self._dir(job_id), ignore_errors=True)

    def close(self) -> None:
        self.rehearser.close()
        self._pool.shutdown(wait=True, cancel_futures=True)


def _read_json(path: Path) -> dict[str, Any] | None:
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except (FileNotFoundError, ValueError):
        return None
    return data if isinstance(data, dict) else None

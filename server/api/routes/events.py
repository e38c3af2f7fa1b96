"""`GET /jobs/{id}/events`: Server-Sent Events of a job as it runs.

`progress` (status, legs done of all, the commands it takes and its vehicle's stops) when it
changes; `telemetry` (the vehicle's, at up to 10 Hz, as it comes, with `lon`, `lat` and
`heading_deg` for a map); `alert` (stops and their clearing, faults, wheel slip, camera
errors, as the agent reports them, and `telemetry_lost` from the base itself when a running
or paused job's vehicle has sent no telemetry for 5 s (`telemetry_lost_s`), cleared when it
comes again); `rehearsal` (state, legs rehearsed of all) as a rehearsal of the job goes.
The stream ends after the job's final status.
"""

from __future__ import annotations

import asyncio
import contextlib
import json
from collections.abc import AsyncIterator
from dataclasses import dataclass
from typing import Any

from fastapi import APIRouter, HTTPException, Request
from fastapi.responses import StreamingResponse
from sqlalchemy.orm import Session, sessionmaker

from geo import Projector
from protocol.messages import Event, Telemetry
from protocol.mission import LocalFrame
from server import crud
from server.api.deps import AppState, QueryTokenUser, StateDep
from server.api.watch import RowWatch
from server.bridge import Bridge
from server.jobs import FINAL, commands_for, job_stops, legs_total, vehicle_progress

router = APIRouter(tags=["jobs"])
ALERTS = frozenset({"stop", "clear", "fault", "wheel_slip", "grip", "camera_error", "leg_timeout"})
PERIOD_S = 0.1
STATUS_PERIOD_S = 0.5
QUEUE = 1000  # messages a slow client may fall behind by


def _sse(kind: str, data: Any) -> str:
    return f"event: {kind}\ndata: {json.dumps(data, default=str)}\n\n"


@dataclass(frozen=True)
class _Seen:
    status: str
    legs_done: int
    legs_total: int
    vehicle: str | None
    mission_id: str | None
    frame: dict[str, Any] | None


def _read(sessions: sessionmaker[Session], job_id: str) -> _Seen | None:
    """The job as stored (read only: the supervisor keeps the row in step)."""
    with sessions() as db:
        job = crud.get_job(db, job_id=job_id)
        if job is None:
            return None
        # the columns only: the mission itself is never loaded here
        return _Seen(
            job.status, job.legs_done, legs_total(job), job.vehicle_id, job.mission_id, job.frame
        )


def _rehearsal(state: AppState, job_id: str) -> dict[str, Any] | None:
    """The job's rehearsal's state and progress, if it has one."""
    st = state.rehearsals.status(job_id) if state.rehearsals is not None else None
    return st.model_dump(include={"state", "legs_done", "legs_total", "error"}) if st else None


def _on_map(msg: Telemetry, projector: Projector | None) -> dict[str, Any]:
    """The telemetry, with where the vehicle is for a map: `lon`, `lat` (WGS84) and
    `heading_deg` (clockwise from true north, from the local frame's axes at that point)."""
    d = msg.model_dump(mode="json")
    if projector is not None:
        lon, lat = projector.point_to_wgs84(msg.x, msg.y)
        d.update(lon=lon, lat=lat, heading_deg=projector.true_bearing(msg.x, msg.y, msg.theta))
    return d


def _live(seen: _Seen, bridge: Bridge) -> tuple[str, int]:
    """Status and legs done, ahead of the row by what the vehicle's record says already."""
    live = vehicle_progress(seen.status, seen.vehicle, seen.mission_id, bridge)
    return live if live is not None else (seen.status, seen.legs_done)


def _watch(state: AppState) -> RowWatch[_Seen]:
    """The app's watch of the rows its streams follow (made with the first stream)."""
    if state.job_rows is None:
        sessions = state.sessions
        state.job_rows = RowWatch(lambda job_id: _read(sessions, job_id), period_s=STATUS_PERIOD_S)
    watch: RowWatch[_Seen] = state.job_rows
    return watch


@router.get("/jobs/{job_id}/events", response_class=StreamingResponse)
async def job_events(
    job_id: str, request: Request, state: StateDep, _: QueryTokenUser
) -> StreamingResponse:
    # the first read is the stream's own (a 404 before any stream), off the event loop
    first = await asyncio.to_thread(_read, state.sessions, job_id)
    if first is None:
        raise HTTPException(status_code=404, detail=f"no job {job_id}")
    watch = _watch(state)

    async def stream() -> AsyncIterator[str]:
        # telemetry and alerts are pushed by the bridge as they arrive (a queue per stream);
        # progress comes from the bridge's memory; the row from the database every
        # STATUS_PERIOD_S, one read for all the streams of the job (RowWatch)
        loop = asyncio.get_running_loop()
        pushed: asyncio.Queue[Telemetry | Event] = asyncio.Queue(maxsize=QUEUE)
        row = first
        vehicle = row.vehicle
        projector = (
            Projector.from_frame(LocalFrame.model_validate(row.frame)) if row.frame else None
        )

        def offer(msg: Telemetry | Event) -> None:
            # a client this far behind loses telemetry, not the server its memory
            with contextlib.suppress(asyncio.QueueFull):
                pushed.put_nowait(msg)

        def listen(v: str, msg: Telemetry | Event) -> None:
            if v == vehicle:
                loop.call_soon_threadsafe(offer, msg)

        listening = state.bridge.on_message(listen)

        silent_s = state.settings.telemetry_lost_s

        def lost_alert(on: bool) -> str:
            detail = (
                f"telemetry_lost: no telemetry from {vehicle} for {silent_s:g} s"
                if on
                else f"telemetry_lost: telemetry from {vehicle} again"
            )
            kind = "telemetry_lost" if on else "clear"
            return _sse("alert", {"t": 0.0, "kind": kind, "detail": detail, "seq": None})

        watched = watch.join(job_id)
        try:
            seen_reads = watched.reads  # only reads newer than the stream's own
            last: tuple[str, int, tuple[str, ...]] | None = None
            last_rehearsal: dict[str, Any] | None = None
            heard, lost = loop.time(), False  # the stream's start counts as heard
            # the alerts so far, then each as it comes
            backlog = [e for e in state.bridge.events.get(vehicle or "", ()) if e.kind in ALERTS]
            for ev in backlog if row.status in ("running", "paused") else []:
                yield _sse("alert", ev.model_dump(mode="json"))
            while not await request.is_disconnected():
                if watched.reads != seen_reads:
                    seen_reads = watched.reads
                    if watched.error is not None:
                        raise watched.error
                    if watched.row is None:
                        return
                    row = watched.row
                    rehearsal = _rehearsal(state, job_id)
                    if rehearsal is not None and rehearsal != last_rehearsal:
                        last_rehearsal = rehearsal
                        yield _sse("rehearsal", rehearsal)
                status, done = _live(row, state.bridge)
                stops = tuple(job_stops(status, vehicle, state.bridge))
                if (status, done, stops) != last:
                    last = (status, done, stops)
                    progress = {
                        "status": status,
                        "legs_done": done,
                        "legs_total": row.legs_total,
                        "commands": commands_for(status, stops),
                        "stops": list(stops),
                    }
                    yield _sse("progress", progress)
                if status in FINAL:
                    return
                out = status in ("running", "paused")
                if out and not lost and loop.time() - heard > silent_s:
                    lost = True
                    yield lost_alert(True)
                try:
                    msg = await asyncio.wait_for(pushed.get(), timeout=PERIOD_S)
                except TimeoutError:
                    continue
                if status not in ("running", "paused"):
                    continue
                if isinstance(msg, Telemetry):
                    heard = loop.time()
                    if lost:
                        lost = False
                        yield lost_alert(False)
                    yield _sse("telemetry", _on_map(msg, projector))
                elif msg.kind in ALERTS:
                    yield _sse("alert", msg.model_dump(mode="json"))
        finally:
            watch.leave(watched)
            listening.remove()

    return StreamingResponse(
        stream(), media_type="text/event-stream", headers={"Cache-Control": "no-cache"}
    )

"""`GET /jobs/{id}/events`: Server-Sent Events of a job as it runs.

`progress` (status, legs done of all) when it changes, `telemetry` (the vehicle's, at up to
10 Hz, as it comes), `alert` (stops and their clearing, faults, wheel slip, camera errors, as
the agent reports them). The stream ends after the job's final status.
"""

from __future__ import annotations

import asyncio
import json
from collections.abc import AsyncIterator
from typing import Any

from fastapi import APIRouter, HTTPException, Request
from fastapi.responses import StreamingResponse

from server import crud
from server.api.deps import CurrentUser, SessionDep, StateDep
from server.jobs import FINAL, legs_total, sync_progress
from server.models import JobRow

router = APIRouter(tags=["jobs"])
ALERTS = frozenset({"stop", "clear", "fault", "wheel_slip", "grip", "camera_error", "leg_timeout"})
PERIOD_S = 0.1


def _sse(kind: str, data: Any) -> str:
    return f"event: {kind}\ndata: {json.dumps(data, default=str)}\n\n"


@router.get("/jobs/{job_id}/events", response_class=StreamingResponse)
async def job_events(
    job_id: str, request: Request, s: SessionDep, state: StateDep, _: CurrentUser
) -> StreamingResponse:
    if crud.get_job(s, job_id=job_id) is None:
        raise HTTPException(status_code=404, detail=f"no job {job_id}")

    async def stream() -> AsyncIterator[str]:
        last: tuple[str, int] | None = None
        tel_t: float | None = None
        seen: set[tuple[float, str, str]] = set()
        while not await request.is_disconnected():
            with state.sessions() as db, db.begin():
                job = db.get(JobRow, job_id)
                if job is None:
                    return
                sync_progress(job, state.bridge)
                status, done, total, vehicle = (
                    job.status,
                    job.legs_done,
                    legs_total(job),
                    job.vehicle_id,
                )
            if (status, done) != last:
                last = (status, done)
                yield _sse("progress", {"status": status, "legs_done": done, "legs_total": total})
            if vehicle is not None and status in ("running", "paused"):
                tel = state.bridge.telemetry.get(vehicle)
                if tel is not None and tel.t != tel_t:
                    tel_t = tel.t
                    yield _sse("telemetry", tel.model_dump(mode="json"))
                for ev in list(state.bridge.events.get(vehicle, ())):
                    key = (ev.t, ev.kind, ev.detail)
                    if ev.kind in ALERTS and key not in seen:
                        seen.add(key)
                        yield _sse("alert", ev.model_dump(mode="json"))
            if status in FINAL:
                return
            await asyncio.sleep(PERIOD_S)

    return StreamingResponse(
        stream(), media_type="text/event-stream", headers={"Cache-Control": "no-cache"}
    )

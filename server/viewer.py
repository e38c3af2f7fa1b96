"""The base station's 3D view: a viser server showing a running job's field, plan and vehicle
live, fed from the bridge's telemetry and events (the scene code is the agent's `--viz`,
`viz`, which builds on protocol messages only).

One job is shown at a time; a dropdown picks it when several run. Once none runs, the last one
shown stays (its field, plan and the path driven), marked ended and fed no more, until another
starts. The view only watches: the operator's commands go through the API
(`POST /jobs/{id}/commands`), where the job's status is kept.

The path driven and the vehicle's last pose are saved under `store` (a few seconds apart, from
the view's own thread, never the bridge's), so a restarted base shows them again: the running
job's, or when none runs the most recent job's (`latest`), ended, its photographed samples
green.
"""

from __future__ import annotations

import logging
import threading
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import viser

from protocol.messages import Event, Telemetry
from protocol.mission import Mission
from protocol.store import JsonRecord
from viz import LiveView

log = logging.getLogger(__name__)
NONE = "(no job running)"
ENDED = " (ended)"  # after the label of the job still shown once it has ended


@dataclass(frozen=True)
class ViewedJob:
    job_id: str
    vehicle: str
    mission: Mission
    row_spacing: float
    label: str
    # its photographed samples' ids as stored (None: not looked up; the view's saved ones)
    photographed: tuple[str, ...] | None = field(default=None, compare=False)


class BaseView:
    def __init__(
        self,
        server: viser.ViserServer,
        *,
        wheel_positions: Sequence[tuple[float, float]],
        jobs: Callable[[], list[ViewedJob]],
        latest: Callable[[], ViewedJob | None] | None = None,
        store: Path | None = None,
        period_s: float = 1.0,
        save_every_s: float = 5.0,
    ) -> None:
        """`jobs()`: the running jobs, newest first (asked every `period_s`); `latest()`: the
        most recent job that ran, shown (ended) at the start when none runs; `store`: the
        directory of the saved paths; `wheel_positions` (4, 2): the vehicles' wheels in the
        body frame [m]."""
        self.server = server
        self.wheel_positions = list(wheel_positions)
        self._jobs_of = jobs
        self._latest = latest
        self._store = store
        self._save_every_s = save_every_s
        self._saved_at = 0.0
        self._saved: Telemetry | None = None  # the last telemetry saved, of the shown job
        self._last_tel: Telemetry | None = None  # the shown vehicle's newest
        self._looked_back = False
        self._jobs: dict[str, ViewedJob] = {}
        self.current: ViewedJob | None = None
        self.ended = False  # the job shown has ended: kept on screen, fed no more
        self.live: LiveView | None = None
        self._lock = threading.RLock()
        self._picker: viser.GuiDropdownHandle[str] | None = None
        self._stop = threading.Event()
        self._build_gui([])
        self._thread = threading.Thread(target=self._run, args=(period_s,), daemon=True)
        self._thread.start()

    def feed(self, vehicle: str, msg: Telemetry | Event) -> None:
        """A bridge listener: the shown vehicle's messages go to its view."""
        live, cur = self.live, self.current
        if live is not None and cur is not None and cur.vehicle == vehicle and not self.ended:
            live.feed(msg)
            if isinstance(msg, Telemetry):
                self._last_tel = msg

    def refresh(self) -> None:
        """Ask for the running jobs; show the newest if the shown one has ended, or keep it
        (ended) when none runs."""
        jobs = self._jobs_of()
        with self._lock:
            ids = {j.job_id for j in jobs}
            if not jobs and self.current is None and not self._looked_back:
                self._looked_back = True  # once: after that the last one shown stays
                last = self._latest() if self._latest is not None else None
                if last is not None:
                    self._show(last)
                    self._end()
                return
            if ids == set(self._jobs):
                return
            self._jobs = {j.job_id: j for j in jobs}
            assert self._picker is not None
            if self.current is not None and self.current.job_id in ids:
                self._picker.options = [j.label for j in jobs]  # the choices, not the scene
            elif jobs:
                self._show(jobs[0])
            elif self.current is not None:
                self.save()
                self._end()

    def save(self, *, every_s: float = 0.0) -> None:
        """Save the shown job's path and last pose if they changed (and `every_s` has passed
        since the last save)."""
        with self._lock:
            tel, live, cur = self._last_tel, self.live, self.current
            if self._store is None or tel is None or live is None or cur is None or self.ended:
                return
            if tel is self._saved or time.monotonic() - self._saved_at < every_s:
                return
            trail = [[round(x, 3), round(y, 3)] for x, y in list(live.vehicle.trail_points)]
            photographed = [s for s, st in live.field.states.items() if st == "photographed"]
            JsonRecord(self._store / f"{cur.job_id}.json").save(
                {"trail": trail, "last": tel.model_dump(mode="json"), "photographed": photographed}
            )
            self._saved, self._saved_at = tel, time.monotonic()

    def unphotographed(self, job_id: str, sample_id: str) -> None:
        """A photo deleted: its sample pending again, if its job is the one shown."""
        with self._lock:
            live, cur = self.live, self.current
            if live is not None and cur is not None and cur.job_id == job_id:
                live.field.set_sample(sample_id, "pending")

    def forget(self, job_id: str) -> None:
        """A deleted job: its saved path goes, and so does its view if it is the one shown."""
        with self._lock:
            if self.current is not None and self.current.job_id == job_id:
                self._show(None)
            if self._store is not None:
                (self._store / f"{job_id}.json").unlink(missing_ok=True)

    def close(self) -> None:
        self._stop.set()
        self._thread.join(5.0)
        with self._lock:
            self.save()
            if self.live is not None:
                self.live.close()

    def _end(self) -> None:
        assert self._picker is not None and self.current is not None
        self.ended = True
        self._picker.options = [self.current.label + ENDED]
        self._picker.value = self.current.label + ENDED  # type: ignore[misc]  # viser's setter, unseen by mypy

    def _run(self, period_s: float) -> None:
        while not self._stop.wait(period_s):
            try:
                self.refresh()
                self.save(every_s=self._save_every_s)
            except Exception:  # the view must not die with one bad refresh
                log.exception("the 3D view could not refresh")

    def _build_gui(self, jobs: list[ViewedJob]) -> None:
        options = [j.label for j in jobs] or [NONE]
        current = self.current.label if self.current is not None else options[0]
        self._picker = self.server.gui.add_dropdown(
            "job", options, initial_value=current if current in options else options[0]
        )

        @self._picker.on_update
        def _(_: object) -> None:
            assert self._picker is not None
            chosen = next((j for j in self._jobs.values() if j.label == self._picker.value), None)
            if chosen is not None and chosen != self.current:
                with self._lock:
                    self._show(chosen)

    def _show(self, job: ViewedJob | None) -> None:
        self.save()  # the one shown until now
        if self.live is not None:
            self.live.close()
            self.live = None
        self._last_tel = self._saved = None
        self.server.scene.reset()
        self.server.gui.reset()
        self.current = job
        self.ended = False
        self._build_gui(list(self._jobs.values()))
        if job is not None:
            live = LiveView(
                self.server,
                job.mission,
                wheel_positions=self.wheel_positions,
                row_spacing=job.row_spacing,
            )
            self._restore(live, job)
            self.live = live  # fed only from now: the restored path comes first

    def _restore(self, live: LiveView, job: ViewedJob) -> None:
        """Draw what is stored of `job`: its photographed samples, its path and last pose."""
        saved = None
        if self._store is not None:
            try:
                saved = JsonRecord(self._store / f"{job.job_id}.json").load()
            except ValueError:  # a record this view did not write: shown without it
                log.warning("the saved path of job %s is unreadable", job.job_id)
        # the stored photos are the truth (one may have been deleted since the view saw it)
        shot = (
            job.photographed
            if job.photographed is not None
            else (saved or {}).get("photographed", [])
        )
        for sid in shot:
            live.field.set_sample(sid, "photographed")
        if saved is None:
            return
        try:
            last = Telemetry.model_validate(saved["last"])
            trail = [(float(x), float(y)) for x, y in saved["trail"]]
        except (KeyError, TypeError, ValueError):
            log.warning("the saved path of job %s is unreadable", job.job_id)
            return
        live.vehicle.trail_points.extend(trail[:-1])
        live.vehicle.update(last)  # the body at its last pose, the whole trail drawn
        self._last_tel = self._saved = last

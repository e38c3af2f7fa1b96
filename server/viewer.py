"""The base station's 3D view: a viser server showing a running job's field, plan and vehicle
live, fed from the bridge's telemetry and events (the scene code is the agent's `--viz`,
`viz`, which builds on protocol messages only).

One job is shown at a time; a dropdown picks it when several run. Once none runs, the last one
shown stays (its field, plan and the path driven), marked ended and fed no more, until another
starts. The view only watches: the operator's commands go through the API
(`POST /jobs/{id}/commands`), where the job's status is kept.
"""

from __future__ import annotations

import logging
import threading
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import viser

from protocol.messages import Event, Telemetry
from protocol.mission import Mission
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


class BaseView:
    def __init__(
        self,
        server: viser.ViserServer,
        *,
        wheel_positions: Sequence[tuple[float, float]],
        jobs: Callable[[], list[ViewedJob]],
        period_s: float = 1.0,
    ) -> None:
        """`jobs()`: the running jobs, newest first (asked every `period_s`); `wheel_positions`
        (4, 2): the vehicles' wheels in the body frame [m]."""
        self.server = server
        self.wheel_positions = list(wheel_positions)
        self._jobs_of = jobs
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

    def refresh(self) -> None:
        """Ask for the running jobs; show the newest if the shown one has ended, or keep it
        (ended) when none runs."""
        jobs = self._jobs_of()
        with self._lock:
            ids = {j.job_id for j in jobs}
            if ids == set(self._jobs):
                return
            self._jobs = {j.job_id: j for j in jobs}
            assert self._picker is not None
            if self.current is not None and self.current.job_id in ids:
                self._picker.options = [j.label for j in jobs]  # the choices, not the scene
            elif jobs:
                self._show(jobs[0])
            elif self.current is not None:
                self.ended = True
                self._picker.options = [self.current.label + ENDED]
                self._picker.value = self.current.label + ENDED  # type: ignore[misc]  # viser's setter, unseen by mypy

    def close(self) -> None:
        self._stop.set()
        self._thread.join(5.0)
        with self._lock:
            if self.live is not None:
                self.live.close()

    def _run(self, period_s: float) -> None:
        while not self._stop.wait(period_s):
            try:
                self.refresh()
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
        if self.live is not None:
            self.live.close()
            self.live = None
        self.server.scene.reset()
        self.server.gui.reset()
        self.current = job
        self.ended = False
        self._build_gui(list(self._jobs.values()))
        if job is not None:
            self.live = LiveView(
                self.server,
                job.mission,
                wheel_positions=self.wheel_positions,
                row_spacing=job.row_spacing,
            )

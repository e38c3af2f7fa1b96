"""The base station's 3D view: the running job's field and vehicle from the bridge's messages,
the newest job shown, a dropdown to pick among several, the last one kept (ended) once none
runs; the path driven saved, so a restarted base shows the most recent job again; and the app
serving it on its port."""

from __future__ import annotations

import threading
import time
import urllib.request
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest
import viser

from protocol.messages import Event
from protocol.mission import Mission
from protocol.vehicle import VehicleParams
from server.viewer import ENDED, NONE, BaseView, ViewedJob
from tests.helpers.api import (
    admin_headers,
    base_settings,
    farmer,
    heartbeat,
    rectangle,
    sim_vehicle,
    small_job,
    wait_done,
)
from tests.helpers.missions import small_plan
from vehicle_agent.sim.harness import free_port

from ..viz.test_viz import _tel

WHEELS = [w.position for w in VehicleParams().wheels]


@pytest.fixture
def server() -> Iterator[viser.ViserServer]:
    s = viser.ViserServer(port=free_port(), verbose=False)
    yield s
    s.stop()


def _wait(cond: object, timeout: float = 5.0) -> bool:
    deadline = time.time() + timeout
    while time.time() < deadline:
        if cond():  # type: ignore[operator]
            return True
        time.sleep(0.02)
    return False


def test_the_running_job_is_shown_live_and_others_are_picked(server: viser.ViserServer) -> None:
    m1, m2 = small_plan(12).mission, small_plan(14).mission
    running: list[ViewedJob] = []
    view = BaseView(server, wheel_positions=WHEELS, jobs=lambda: list(running), period_s=3600)
    try:
        view.refresh()
        assert view.current is None and view.live is None and view._picker is not None
        assert view._picker.options == (NONE,)
        a = ViewedJob("job-a", "av01", m1, 1.0, "job-a on av01")
        running.append(a)
        view.refresh()
        assert view.current == a and view.live is not None
        live = view.live
        for k in range(5):
            view.feed("av01", _tel(0.1 * k, 1.0 + 0.1 * k, 2.0, seq=0))
            view.feed("av02", _tel(0.1 * k, 9.0, 9.0, seq=0))  # not the shown vehicle
        assert _wait(lambda: len(live.vehicle.trail_points) == 5)
        assert all(x < 2.0 for x, _ in live.vehicle.trail_points)
        sample = next(w for w in m1.waypoints if w.kind == "sample")
        view.feed("av01", Event(t=1.0, kind="photo", detail=f"{sample.id} 1000 bytes", seq=0))
        assert _wait(lambda: live.field.states[sample.id] == "photographed")
        # a second job: the shown one stays until it is picked
        b = ViewedJob("job-b", "av02", m2, 1.0, "job-b on av02")
        running.insert(0, b)
        view.refresh()
        assert view.current == a and set(view._picker.options) == {a.label, b.label}
        view._picker.value = b.label
        assert _wait(lambda: view.current == b)
        assert view.live is not None and view.live is not live
        # the shown one ends: the other is shown; none runs: nothing is
        running.remove(b)
        view.refresh()
        assert view.current == a and view.live is not None
        live = view.live
        for k in range(3):
            view.feed("av01", _tel(0.1 * k, 1.0 + 0.1 * k, 2.0, seq=0))
        assert _wait(lambda: len(live.vehicle.trail_points) == 3)
        # none runs: the last one shown stays (field, plan, path driven), ended, fed no more
        running.clear()
        view.refresh()
        assert view.current == a and view.live is live and view.ended
        assert view._picker.options == (a.label + ENDED,)
        assert view._picker.value == a.label + ENDED
        assert len(live.vehicle.trail_points) == 3
        assert server.scene.get_handle_by_name("/field/boundary") is not None
        view.feed("av01", _tel(1.0, 5.0, 2.0, seq=0))
        time.sleep(0.3)
        assert len(live.vehicle.trail_points) == 3
        # a new job: shown, live
        running.append(b)
        view.refresh()
        assert view.current == b and not view.ended and view.live is not live
    finally:
        view.close()


def test_the_app_serves_the_view_on_its_port(tmp_path: Path) -> None:
    from fastapi.testclient import TestClient

    from server.app import create_app
    from server.core.config import Settings

    port = free_port()
    settings = Settings(
        data_dir=tmp_path,
        zenoh_listen=[f"tcp/127.0.0.1:{free_port()}"],
        viser_port=port,
        secret_key="k" * 48,
    )
    with TestClient(create_app(settings)) as c:
        assert c.app.state.agbot.view is not None  # type: ignore[attr-defined]
        page = urllib.request.urlopen(f"http://127.0.0.1:{port}/", timeout=10).read()
        assert b"<html" in page.lower()
        state = c.app.state.agbot  # type: ignore[attr-defined]
        assert state.view.feed in state.bridge._listeners  # fed by the bridge


def test_the_shown_path_is_saved_and_shown_again_by_a_new_view(
    server: viser.ViserServer, tmp_path: Path
) -> None:
    m = small_plan(12).mission
    a = ViewedJob("job-a", "av01", m, 1.0, "job-a on av01")
    running = [a]
    view = BaseView(
        server, wheel_positions=WHEELS, jobs=lambda: list(running), store=tmp_path, period_s=3600
    )
    try:
        view.refresh()
        live = view.live
        assert live is not None
        for k in range(6):
            view.feed("av01", _tel(0.1 * k, 1.0 + 0.5 * k, 2.0, seq=0))
        sample = next(w for w in m.waypoints if w.kind == "sample")
        view.feed("av01", Event(t=1.0, kind="photo", detail=f"{sample.id} 1000 bytes", seq=0))
        assert _wait(lambda: len(live.vehicle.trail_points) == 6)
        assert _wait(lambda: live.field.states[sample.id] == "photographed")
        running.clear()
        view.refresh()  # ended: saved as it was last
        assert view.ended
    finally:
        view.close()
    assert (tmp_path / "job-a.json").is_file()
    # a new view (the base restarted) with no job running shows the latest, ended, as it was
    other = viser.ViserServer(port=free_port(), verbose=False)
    again = BaseView(
        other, wheel_positions=WHEELS, jobs=list, latest=lambda: a, store=tmp_path, period_s=3600
    )
    try:
        again.refresh()
        assert again.current == a and again.ended and again.live is not None
        assert again._picker is not None and again._picker.value == a.label + ENDED
        trail = list(again.live.vehicle.trail_points)
        assert len(trail) == 6 and trail[-1] == (3.5, 2.0)
        assert again.live.vehicle.body.position == pytest.approx((3.5, 2.0, 0.45))
        assert again.live.field.states[sample.id] == "photographed"
        assert other.scene.get_handle_by_name("/field/boundary") is not None
        again.refresh()  # stays: it looks back once only
        assert again.current == a and again.ended
        # the job deleted: its saved path and its view go
        again.forget("job-a")
        assert again.current is None and again.live is None
        assert not (tmp_path / "job-a.json").exists()
        assert other.scene.get_handle_by_name("/field/boundary") is None
    finally:
        again.close()
        other.stop()


def test_a_restarted_base_shows_the_most_recent_job_from_what_it_stored(tmp_path: Path) -> None:
    from fastapi.testclient import TestClient

    from server.app import create_app

    settings = base_settings(db_url=None, tmp_path=tmp_path, viser_port=free_port())
    with TestClient(create_app(settings)) as c:
        h = farmer(c)
        fid = c.post(
            "/api/v1/fields", json={"name": "small", "boundary": rectangle(0.4, 0.4)}, headers=h
        ).json()["id"]
        creds = c.post("/api/v1/vehicles", json={"id": "av01"}, headers=admin_headers()).json()
        job = c.post("/api/v1/jobs", json=small_job(fid, "av01"), headers=h).json()
        mission = Mission.model_validate(c.get(f"/api/v1/jobs/{job['id']}/plan", headers=h).json())
        heartbeat(settings, creds)
        r = c.post(f"/api/v1/jobs/{job['id']}/commands", json={"command": "start"}, headers=h)
        assert r.status_code == 200, r.text
        view = c.app.state.agbot.view  # type: ignore[attr-defined]
        assert _wait(lambda: view.current is not None and view.current.job_id == job["id"])
        vehicle = sim_vehicle(settings, creds, mission, tmp_path / "agent.json")
        result: dict[str, Any] = {}
        th = threading.Thread(target=lambda: result.setdefault("done", vehicle.agent.run()))
        th.start()
        try:
            th.join(120)
            assert result.get("done") is True
            wait_done(c, h, job["id"])
        finally:
            vehicle.close()
        assert _wait(lambda: view.ended, timeout=10)
        driven = list(view.live.vehicle.trail_points)
        assert len(driven) > 20
    # restarted (new ports, the same data): nothing runs, the job is shown again, ended
    restarted = settings.model_copy(
        update={"viser_port": free_port(), "zenoh_listen": [f"tcp/127.0.0.1:{free_port()}"]}
    )
    with TestClient(create_app(restarted)) as c:
        view = c.app.state.agbot.view  # type: ignore[attr-defined]

        # the view's thread shows the job, then marks it ended: waited for under its lock
        def shown() -> bool:
            with view._lock:
                return view.current is not None and view.live is not None and view.ended

        assert _wait(shown, timeout=10)
        assert view.current.job_id == job["id"]
        assert view._picker.value == view.current.label + ENDED
        assert view.server.scene.get_handle_by_name("/field/boundary") is not None
        trail = list(view.live.vehicle.trail_points)
        assert len(trail) > 20
        assert trail[-1] == pytest.approx(driven[-1], abs=1e-3)  # its last pose
        x, y, _ = view.live.vehicle.body.position
        assert (x, y) == pytest.approx(driven[-1], abs=1e-3)
        samples = {w.id for w in mission.waypoints if w.kind == "sample"}
        states = view.live.field.states
        assert samples and all(states[s] == "photographed" for s in samples)
    # a photo deleted: its sample pending at once in the view, and after the next start (the
    # stored photos, not the view's saved record, say which were taken)
    with TestClient(create_app(restarted)) as c:
        view = c.app.state.agbot.view  # type: ignore[attr-defined]
        assert _wait(lambda: view.current is not None and view.live is not None, timeout=10)
        photos = c.get(f"/api/v1/jobs/{job['id']}/photos", headers=admin_headers()).json()
        gone = photos[0]
        assert view.live.field.states[gone["sample_id"]] == "photographed"
        r = c.delete(f"/api/v1/jobs/{job['id']}/photos/{gone['sha256']}", headers=admin_headers())
        assert r.status_code == 204, r.text
        assert view.live.field.states[gone["sample_id"]] == "pending"
    with TestClient(create_app(restarted)) as c:
        view = c.app.state.agbot.view  # type: ignore[attr-defined]
        assert _wait(lambda: view.current is not None and view.live is not None, timeout=10)
        states = view.live.field.states
        assert states[gone["sample_id"]] == "pending"
        assert sum(st == "photographed" for st in states.values()) == len(samples) - 1
        assert len(view.live.vehicle.trail_points) > 20
        page = urllib.request.urlopen(f"http://127.0.0.1:{restarted.viser_port}/", timeout=10)
        assert b"<html" in page.read().lower()
        # deleted: nothing of it is shown, nor shown after the next restart
        r = c.delete(f"/api/v1/jobs/{job['id']}", headers=admin_headers())
        assert r.status_code == 204, r.text
        assert view.current is None
        assert not (restarted.data_dir / "view" / f"{job['id']}.json").exists()

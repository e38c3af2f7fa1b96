"""The base station's 3D view: the running job's field and vehicle from the bridge's messages,
the newest job shown, a dropdown to pick among several, the last one kept (ended) once none
runs; and the app serving it on its port."""

from __future__ import annotations

import time
import urllib.request
from collections.abc import Iterator
from pathlib import Path

import pytest
import viser

from protocol.messages import Event
from protocol.vehicle import VehicleParams
from server.viewer import ENDED, NONE, BaseView, ViewedJob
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

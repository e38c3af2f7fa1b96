"""A real base station for the browser tests (uvicorn on a free port with a temporary data
directory, its embedded Zenoh router with authentication, a user) and helpers to act on the
map the way a farmer does (by pixels)."""

from __future__ import annotations

import json
import threading
import time
import urllib.request
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import uvicorn

from server.app import create_app
from server.core.config import Settings
from vehicle_agent.sim.harness import free_port

REPO = Path(__file__).resolve().parents[2]
SHOTS = REPO / "artifacts" / "test-ui"
ADMIN = "ui-test-admin-token-0123456789abcdef"
USER, PASSWORD = "anna", "correct horse battery"


@dataclass
class Base:
    url: str
    settings: Settings

    def photographed_job(self, spec: dict[str, Any], photos: int = 2) -> dict[str, Any]:
        """The job `spec` planned, with soil photos uploaded at its first `photos` samples
        (each greener than the last); the job with `samples`, those samples' ids."""
        import httpx2

        from tests.helpers.photos import soil_photo

        job = self.call("/api/v1/jobs", spec)
        plan = self.call(f"/api/v1/jobs/{job['id']}/plan")
        samples = [w["id"] for w in plan["waypoints"] if w["kind"] == "sample"][:photos]
        for k, sample in enumerate(samples):
            r = httpx2.post(
                f"{self.url}/api/v1/jobs/{job['id']}/photos",
                data={"sample_id": sample},
                files={"file": ("p.jpg", soil_photo(green=0.05 + 0.1 * k, seed=k), "image/jpeg")},
                headers={"Authorization": f"Bearer {ADMIN}"},
            )
            assert r.status_code == 201, r.text
        return {**job, "samples": samples}

    def call(self, path: str, body: dict[str, Any] | None = None) -> Any:
        """An admin's call to the API (POST with a body, GET without)."""
        req = urllib.request.Request(
            self.url + path,
            data=json.dumps(body).encode() if body is not None else None,
            headers={"Authorization": f"Bearer {ADMIN}", "Content-Type": "application/json"},
        )
        with urllib.request.urlopen(req, timeout=30) as r:
            return json.loads(r.read() or b"null")


@contextmanager
def running_base(data_dir: Path, param: dict[str, Any]) -> Iterator[Base]:
    """The base station with the user USER; `{"viser": True}` in `param` adds its 3D view,
    `{"rehearser": True}` the real rehearser (`agbot rehearse` processes), any other key is
    a setting (`tiles`, `telemetry_lost_s`)."""
    port = free_port()
    extra = {k: v for k, v in param.items() if k not in ("viser", "rehearser")}
    settings = Settings(
        **extra,
        data_dir=data_dir,
        port=port,
        zenoh_listen=[f"tcp/127.0.0.1:{free_port()}"],
        admin_token=ADMIN,
        secret_key="k" * 48,
        viser_port=free_port() if param.get("viser") else None,
    )
    server = uvicorn.Server(
        uvicorn.Config(
            create_app(settings, rehearser=_rehearser() if param.get("rehearser") else None),
            host="127.0.0.1",
            port=port,
            log_level="warning",
        )
    )
    th = threading.Thread(target=server.run, daemon=True)
    th.start()
    url = f"http://127.0.0.1:{port}"
    for _ in range(400):
        try:
            urllib.request.urlopen(url + "/api/v1/health", timeout=1)
            break
        except OSError:
            time.sleep(0.05)
    b = Base(url, settings)
    b.call("/api/v1/users", {"username": USER, "password": PASSWORD})
    try:
        yield b
    finally:
        server.should_exit = True
        th.join(10)


def _rehearser() -> Any:
    from agbot.rehearser import SubprocessRehearser

    return SubprocessRehearser()


class Console:
    """The page's console errors and uncaught exceptions."""

    def __init__(self, page: Any) -> None:
        self.errors: list[str] = []
        page.on("console", lambda m: self.errors.append(m.text) if m.type == "error" else None)
        page.on("pageerror", lambda e: self.errors.append(str(e)))

    def unexpected(self, *allowed: str) -> list[str]:
        """Errors other than the HTTP refusals the test provoked (`allowed` statuses)."""
        ok = tuple(f"status of {a}" for a in allowed)
        return [e for e in self.errors if not e.endswith(ok)]


def log_in(page: Any, url: str) -> None:
    page.goto(url + "/")
    page.get_by_label("User name").fill(USER)
    page.get_by_label("Password").fill(PASSWORD)
    page.get_by_role("button", name="Log in").click()
    page.get_by_text(USER).wait_for()


def px(page: Any, lat: float, lon: float) -> tuple[float, float]:
    """Where (lat, lon) is on the screen, from the page's own map."""
    x, y = page.evaluate(
        "([lat, lon]) => { const p = map.latLngToContainerPoint([lat, lon]);"
        " const r = map.getContainer().getBoundingClientRect();"
        " return [r.left + p.x, r.top + p.y]; }",
        [lat, lon],
    )
    return float(x), float(y)


def offset(lat0: float, lon0: float, east_m: float, north_m: float) -> tuple[float, float]:
    import math

    return (
        lat0 + north_m / 111_320.0,
        lon0 + east_m / (111_320.0 * math.cos(math.radians(lat0))),
    )


def draw_polygon(page: Any, corners: list[tuple[float, float]]) -> None:
    """Click the corners (lat, lon) in turn and the first again, which closes the ring."""
    for lat, lon in [*corners, corners[0]]:
        x, y = px(page, lat, lon)
        page.mouse.click(x, y)
        page.wait_for_timeout(80)

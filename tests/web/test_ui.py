"""The farmer's UI in Debian's chromium (Playwright), against a real server on a free port with
a temporary data directory: log in, import a field, plan a job (an error shown next to the
input at fault first), see the plan on the map, log out; no console errors; screenshots at a
1366 x 768 laptop's and a tablet's size under artifacts/test-ui/."""

from __future__ import annotations

import threading
import time
import urllib.request
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest
import uvicorn

from agbot.field_sim import free_port
from server.app import create_app
from server.core.config import Settings

REPO = Path(__file__).resolve().parents[2]
SHOTS = REPO / "artifacts" / "test-ui"
ADMIN = "ui-test-admin-token-0123456789"


@pytest.fixture
def base_url(tmp_path: Path) -> Iterator[str]:
    port = free_port()
    settings = Settings(
        data_dir=tmp_path,
        port=port,
        zenoh_listen=[f"tcp/127.0.0.1:{free_port()}"],
        admin_token=ADMIN,
        secret_key="k" * 48,
    )
    server = uvicorn.Server(
        uvicorn.Config(create_app(settings), host="127.0.0.1", port=port, log_level="warning")
    )
    th = threading.Thread(target=server.run, daemon=True)
    th.start()
    url = f"http://127.0.0.1:{port}"
    for _ in range(200):
        try:
            urllib.request.urlopen(url + "/api/v1/health", timeout=1)
            break
        except OSError:
            time.sleep(0.05)
    _call(url, "/api/v1/users", {"username": "anna", "password": "correct horse battery"})
    yield url
    server.should_exit = True
    th.join(10)


def _call(url: str, path: str, body: dict[str, Any]) -> None:
    import json

    req = urllib.request.Request(
        url + path,
        data=json.dumps(body).encode(),
        headers={"Authorization": f"Bearer {ADMIN}", "Content-Type": "application/json"},
    )
    urllib.request.urlopen(req, timeout=10)


@pytest.mark.parametrize(("name", "size"), [("laptop", (1366, 768)), ("tablet", (820, 1180))])
def test_log_in_import_a_field_and_plan_a_job(
    browser: Any, base_url: str, name: str, size: tuple[int, int]
) -> None:
    page = browser.new_page(viewport={"width": size[0], "height": size[1]})
    errors: list[str] = []
    page.on("console", lambda m: errors.append(m.text) if m.type == "error" else None)
    page.on("pageerror", lambda e: errors.append(str(e)))
    page.goto(base_url + "/")
    # a wrong password is said so, by the form
    page.get_by_label("User name").fill("anna")
    page.get_by_label("Password").fill("wrong password")
    page.get_by_role("button", name="Log in").click()
    page.get_by_role("alert").filter(has_text="wrong username or password").wait_for()
    page.get_by_label("Password").fill("correct horse battery")
    page.get_by_role("button", name="Log in").click()
    page.get_by_text("anna").wait_for()

    page.get_by_label("Import GeoJSON, WKT or ISOXML").set_input_files(
        str(REPO / "tests" / "data" / "fields" / "ee_field_103.wkt")
    )
    page.get_by_role("button", name="Import", exact=True).click()
    page.get_by_role("button", name="ee_field_103").wait_for()
    assert " ha" in page.get_by_role("button", name="ee_field_103").inner_text()
    assert page.locator("#map path.leaflet-interactive").count() >= 1  # the outline

    # an impossible headland: the API's error appears next to that input
    page.get_by_label("Headland [m]").fill("500")
    page.get_by_role("button", name="Plan the job").click()
    err = page.locator('#job .error[data-for="headland_m"]')
    err.wait_for()
    assert "less than or equal to 100" in err.inner_text()
    page.get_by_label("Headland [m]").fill("4")
    page.get_by_role("button", name="Plan the job").click()
    page.locator("#job-stats").filter(has_text="samples").wait_for()
    assert page.locator("#jobs li").count() == 1
    assert page.locator("#map path.leaflet-interactive").count() > 20  # lanes and samples
    assert "planned: 0 of" in page.locator("#job-progress").inner_text()
    assert page.locator(".leaflet-control-scale").count() == 1
    assert page.locator(".north").count() == 1
    SHOTS.mkdir(parents=True, exist_ok=True)
    page.screenshot(path=str(SHOTS / f"plan-{name}.png"))
    # keyboard: the job list's entry is reachable and shows the plan again
    page.locator("#jobs li button").focus()
    page.keyboard.press("Enter")
    page.locator('#jobs li button[aria-current="true"]').wait_for()
    page.get_by_role("button", name="Log out").click()
    page.get_by_role("button", name="Log in").wait_for()
    # the browser logs the two refusals the test asked for; nothing else
    expected = ("status of 401 (Unauthorized)", "status of 422 (Unprocessable Entity)")
    assert [e for e in errors if not e.endswith(expected)] == [], errors
    assert len(errors) <= 2, errors
    page.close()

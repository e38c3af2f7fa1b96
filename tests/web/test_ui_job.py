"""A whole job watched in the browser: the farmer draws a field and plans it for the simulated
vehicle (a real `agbot agent` process with its own Zenoh credentials), starts it, sees the
vehicle move with its trail, stops it with the emergency stop and sends it on, watches the
progress until the job is done, studies the weed map (cover, then uncertainty), opens a
sample's photo and analysis, and downloads each export; no console errors. Screenshots of
the running job and of the results at the laptop's and the tablet's size."""

from __future__ import annotations

import io
import json
import os
import subprocess
import sys
import zipfile
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import pytest

from tests.helpers.browser import SHOTS, Base, Console, draw_polygon, log_in, offset, px

AGBOT = str(Path(sys.executable).with_name("agbot"))
LAT0, LON0 = 52.0, 5.6
W, H = 30.0, 20.0  # [m]
SPEED = 25  # the simulated vehicle's time, to the wall clock's

pytestmark = pytest.mark.slow


@pytest.fixture
def agents(base: Base, tmp_path: Path) -> Iterator[Callable[..., subprocess.Popen[bytes]]]:
    """Start simulated vehicles by id (at `speed` times real time), each registered by the
    admin and waiting for a job."""
    procs: list[tuple[subprocess.Popen[bytes], Path]] = []

    def start(vid: str, speed: float = SPEED) -> subprocess.Popen[bytes]:
        creds = base.call("/api/v1/vehicles", {"id": vid, "name": f"Simulated {vid}"})
        path = tmp_path / f"{vid}.log"
        with path.open("wb") as log:
            proc = subprocess.Popen(
                [AGBOT, "agent", "--connect", base.settings.zenoh_listen[0], "--farm",
                 base.settings.farm, "--vehicle", vid, "--data-dir", str(tmp_path / vid),
                 "--zenoh-user", creds["zenoh_user"], "--speed", str(speed)],
                env={**os.environ, "PYTHONUNBUFFERED": "1",
                     "AGBOT_ZENOH_PASSWORD": creds["zenoh_password"]},
                stdout=log, stderr=subprocess.STDOUT,
            )  # fmt: skip
        procs.append((proc, path))
        return proc

    yield start
    for proc, path in procs:
        proc.terminate()
        try:
            proc.wait(10)
        except subprocess.TimeoutExpired:
            proc.kill()
        print(path.name, path.read_text(errors="replace")[-2000:])


@pytest.fixture
def agent(agents: Callable[..., subprocess.Popen[bytes]]) -> subprocess.Popen[bytes]:
    """The simulated vehicle `ui01`."""
    return agents("ui01")


def _vehicle_at(page: Any) -> tuple[float, float]:
    ll = page.evaluate("() => { const m = trail.marker.getLatLng(); return [m.lat, m.lng]; }")
    return float(ll[0]), float(ll[1])


def _download(page: Any, name: str) -> bytes:
    with page.expect_download() as d:
        page.get_by_role("button", name=name, exact=True).click()
    path = d.value.path()
    return Path(path).read_bytes()


@pytest.mark.parametrize("base", [{"viser": True}], indirect=True)
def test_a_whole_job_from_drawing_to_the_weed_map(
    browser: Any, base: Base, agent: subprocess.Popen[bytes]
) -> None:
    page = browser.new_page(viewport={"width": 1366, "height": 768}, accept_downloads=True)
    console = Console(page)
    log_in(page, base.url)
    page.get_by_label("Go to (latitude, longitude)").fill(f"{LAT0 + 0.00009}, {LON0 + 0.0002}")
    page.get_by_role("button", name="Go", exact=True).click()
    page.wait_for_timeout(300)
    page.get_by_role("button", name="Draw a field").click()
    draw_polygon(page, [offset(LAT0, LON0, e, n) for e, n in [(0, 0), (W, 0), (W, H), (0, H)]])
    page.get_by_label("Field name").fill("strip")
    page.get_by_role("button", name="Save the field").click()
    page.locator("#fields button").filter(has_text="strip").wait_for()
    page.get_by_label("Sowing direction [deg, clockwise from true north]").fill("90")
    page.get_by_label("Headland [m]").fill("3")
    page.get_by_label("Sample every [m]").fill("8")
    page.get_by_label("on every n-th lane").fill("3")
    page.get_by_label("Vehicle", exact=True).select_option("ui01")
    page.locator("#preview-stats").filter(has_text="Preview:").wait_for()
    page.get_by_role("button", name="Plan the job").click()
    page.locator("#job-stats").filter(has_text="samples").wait_for()
    job = base.call("/api/v1/jobs")[0]
    samples = job["stats"]["samples"]
    assert samples >= 4

    # live: the vehicle on the map with its trail, the progress, the 3D view's link
    page.get_by_role("button", name="Start", exact=True).click()
    page.locator("#job-progress").filter(has_text="running").wait_for()
    page.locator(".vehicle").wait_for(timeout=60_000)
    page.wait_for_function("() => trail.line.getLatLngs().length > 20", timeout=60_000)
    # the base station's 3D view (viser's own page, served by the base), linked
    assert page.get_by_role("link", name="Open the 3D view").get_attribute("href") == (
        f"http://127.0.0.1:{base.settings.viser_port}/"
    )
    page.screenshot(path=str(SHOTS / "live-laptop.png"))

    # the emergency stop (the header's, for every vehicle out): the vehicle stops where it
    # is, the alert says so
    page.get_by_role("button", name="Emergency stop all vehicles").click()
    page.locator("#job-progress").filter(has_text="paused").wait_for()
    page.locator("#alerts li").filter(has_text="emergency stop").first.wait_for(timeout=20_000)
    page.wait_for_timeout(1000)  # it was already stopping
    at = _vehicle_at(page)
    page.wait_for_timeout(1500)
    moved_m = ((_vehicle_at(page)[0] - at[0]) ** 2 + (_vehicle_at(page)[1] - at[1]) ** 2) ** 0.5
    assert moved_m * 111_320 < 0.05, moved_m * 111_320
    assert page.get_by_role("button", name="Resume").is_enabled()
    page.get_by_role("button", name="Clear the emergency stop").click()
    page.get_by_role("button", name="Resume").click()
    page.locator("#job-progress").filter(has_text="running").wait_for()

    # to the end: every leg, every sample photographed
    page.locator("#job-progress").filter(has_text="done").wait_for(timeout=240_000)
    text = page.locator("#job-progress").inner_text()
    legs = job["legs_total"]
    assert f"{legs} of {legs} legs" in text
    page.locator("#job-progress").filter(
        has_text=f"{samples} of {samples} samples photographed"
    ).wait_for(timeout=20_000)

    # the weed map: coloured cells with a legend, then their uncertainty
    page.locator(".legend").filter(has_text="weed cover").wait_for()
    cells = page.evaluate("() => weedLayer.getLayers().length")
    assert cells > 100  # 1 m cells over 600 m2
    # a large field's map is drawn in coarser cells: at most about 25,000 polygons
    assert page.evaluate("() => [1e3, 1e5, 6.25e5].map(a => drawnCellM(a))") == [1, 2, 5]
    page.get_by_label("show the uncertainty").check()
    page.locator(".legend").filter(has_text="uncertainty").wait_for()
    page.get_by_label("show the uncertainty").uncheck()
    page.locator(".legend").filter(has_text="weed cover").wait_for()

    # a sample clicked with the mouse where it is on the screen (over the weed map's cells):
    # its photo (decoded by the browser) and its analysis
    shot = page.evaluate("() => samplePoints().find(s => s.photographed)")
    page.evaluate("([lat, lng]) => { map.setView([lat, lng], 21); }", [shot["lat"], shot["lng"]])
    page.wait_for_timeout(400)
    page.mouse.click(*px(page, shot["lat"], shot["lng"]))
    page.locator(".sample-popup img").wait_for()
    img = page.locator("#sample img")
    img.wait_for()
    page.wait_for_function("() => document.querySelector('#sample img').naturalWidth > 0")
    assert "weed cover" in page.locator("#sample dl").inner_text()
    assert "%" in page.locator("#sample dl").inner_text()
    with page.context.expect_page() as full:
        page.locator(".sample-popup").get_by_role("button", name="Open the full photo").click()
    full.value.wait_for_load_state()
    assert full.value.evaluate("() => document.images[0].naturalWidth") > 256  # not the thumb
    full.value.close()
    SHOTS.mkdir(parents=True, exist_ok=True)
    page.wait_for_timeout(400)  # the popup's fade
    page.screenshot(path=str(SHOTS / "done-laptop.png"))
    page.set_viewport_size({"width": 820, "height": 1180})
    page.wait_for_timeout(300)
    page.screenshot(path=str(SHOTS / "done-tablet.png"))

    # each export, as the farmer's browser saves it
    gj = json.loads(_download(page, "Weed map GeoJSON"))
    assert gj["type"] == "FeatureCollection" and len(gj["features"]) == cells
    tif = _download(page, "GeoTIFF")
    assert tif[:4] in (b"II*\x00", b"MM\x00*")
    with zipfile.ZipFile(io.BytesIO(_download(page, "ISOXML"))) as z:
        assert "TASKDATA/TASKDATA.XML" in [n.upper() for n in z.namelist()]
    assert agent.wait(30) == 0  # the vehicle's process ends with its mission done
    assert console.unexpected() == [], console.errors
    # the 3D view embedded, last: without a GPU its WebGL keeps the page's renderer busy
    page.get_by_role("button", name="Show the 3D view here").click()
    frame = page.frame_locator("#viewer-frame iframe")
    frame.locator("canvas").first.wait_for(timeout=60_000)
    page.close()


def _plan_field(page: Any, name: str, lat0: float, lon0: float, vehicle: str) -> None:
    page.get_by_label("Go to (latitude, longitude)").fill(f"{lat0 + 0.00009}, {lon0 + 0.0002}")
    page.get_by_role("button", name="Go", exact=True).click()
    page.wait_for_timeout(300)
    page.get_by_role("button", name="Draw a field").click()
    draw_polygon(page, [offset(lat0, lon0, e, n) for e, n in [(0, 0), (W, 0), (W, H), (0, H)]])
    page.get_by_label("Field name").fill(name)
    page.get_by_role("button", name="Save the field").click()
    page.locator("#fields button").filter(has_text=name).wait_for()
    page.get_by_label("Vehicle", exact=True).select_option(vehicle)
    page.locator("#preview-stats").filter(has_text="Preview:").wait_for()
    page.get_by_role("button", name="Plan the job").click()
    page.locator("#job-progress").filter(has_text="planned").wait_for()
    page.get_by_role("button", name="Start", exact=True).click()
    page.locator("#job-progress").filter(has_text="running").wait_for()


def test_two_vehicles_on_the_map_at_once_and_one_stop_for_both(
    browser: Any, base: Base, agents: Callable[..., subprocess.Popen[bytes]]
) -> None:
    # slower: two real-time loops and the browser share the machine's cores
    agents("ui01", speed=5)
    agents("ui02", speed=5)
    page = browser.new_page(viewport={"width": 1366, "height": 768})
    console = Console(page)
    log_in(page, base.url)
    _plan_field(page, "west", LAT0, LON0, "ui01")
    _plan_field(page, "east", LAT0, LON0 + 0.0006, "ui02")  # 41 m further east
    page.get_by_role("button", name="Go", exact=True).click()  # both in view
    # both vehicles, by name, each moving, whichever job is selected (the second)
    for vid in ("ui01", "ui02"):
        page.locator(".leaflet-tooltip").filter(has_text=vid).wait_for(timeout=60_000)
    page.wait_for_function(
        "() => [...live.values()].every(w => w.line.getLatLngs().length > 20)", timeout=60_000
    )
    where = page.evaluate(
        "() => Object.fromEntries([...live.values()].map(w => [w.vehicle,"
        " [w.marker.getLatLng().lat, w.marker.getLatLng().lng]]))"
    )
    assert where["ui01"][1] < LON0 + 0.0005 < where["ui02"][1]  # each on its own field
    page.screenshot(path=str(SHOTS / "two-vehicles-laptop.png"))
    # one button stops both; each job waits, paused
    page.get_by_role("button", name="Emergency stop all vehicles").click()
    for vid in ("ui01", "ui02"):
        page.locator("#alerts li").filter(has_text=f"{vid} emergency stop").first.wait_for(
            timeout=20_000
        )
    assert {j["status"] for j in base.call("/api/v1/jobs")} == {"paused"}
    for j in base.call("/api/v1/jobs"):
        base.call(f"/api/v1/jobs/{j['id']}/commands", {"command": "abort"})
    assert console.unexpected() == [], console.errors
    page.close()

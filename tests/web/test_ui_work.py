"""The farmer's UI at work, in Debian's chromium against a real server with its own base map
(an MBTiles file cut from a generated GeoTIFF): the first view on the newest field, a vehicle
registered with the keyboard (its agent command shown), a job selected and zoomed to, Start
refused at its button while the vehicle is away, photographed samples clicked with the mouse
(photo and analysis in the popup), the vehicle's silence and a safety stop as banners with
Resume right after, Abort confirmed, a job renamed, a field's deletion refused with its
reason, the weed map's colours as weedmap.png's; at a laptop's and a tablet's size, and a
phone's layout keeping most of the screen for the map."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import pytest

from tests.helpers.browser import SHOTS, Base, Console, log_in, offset, px, running_base
from tests.helpers.rasters import checker_geotiff

from .test_ui import CONTRAST_JS

LAT0, LON0 = 51.985, 5.665
SIZES = [("laptop", (1366, 768)), ("tablet", (820, 1180))]


@pytest.fixture(scope="module")
def tiles(tmp_path_factory: pytest.TempPathFactory) -> Path:
    from server.tiles import build_mbtiles

    d = tmp_path_factory.mktemp("basemap")
    src = checker_geotiff(d / "scene.tif", lon=LON0 - 0.001, lat=LAT0 - 0.001, size_m=300, px=1.0)
    build_mbtiles(src, d / "farm.mbtiles")
    return d / "farm.mbtiles"


def _rect(lat: float, lon: float, w: float, h: float) -> dict[str, Any]:
    ring = [offset(lat, lon, e, n)[::-1] for e, n in [(0, 0), (w, 0), (w, h), (0, h), (0, 0)]]
    return {"type": "Polygon", "coordinates": [ring]}


def _heartbeat(base: Base, creds: dict[str, Any], reasons: tuple[str, ...] = ()) -> None:
    from tests.helpers.api import heartbeat

    heartbeat(base.settings, creds, mode="stopped" if reasons else "idle", reasons=reasons)


def _telemetry(
    base: Base, creds: dict[str, Any], *, battery: float, at: tuple[float, float] = (2.0, 2.0)
) -> None:
    from tests.helpers.api import telemetry

    telemetry(base.settings, creds, battery=battery, at=at)


def _fields(base: Base) -> dict[str, Any]:
    """Two fields, the older one in another country; the newer."""
    base.call("/api/v1/fields", {"name": "far away", "boundary": _rect(40.0, -3.7, 50, 50)})
    return dict(
        base.call("/api/v1/fields", {"name": "home plot", "boundary": _rect(LAT0, LON0, 40, 30)})
    )


def _job(base: Base, field_id: str) -> dict[str, Any]:
    """A job on the field for vehicle av01, with photos at its first two samples."""
    return base.photographed_job({
        "field_id": field_id, "row_spacing": 0.5, "sowing_direction_deg": 0.0, "headland_m": 4.0,
        "sampling": {"spacing_m": 8.0, "every_lanes": 4}, "vehicle_id": "av01",
        "name": "spring survey"})  # fmt: skip


def _map_centre(page: Any) -> tuple[float, float, float]:
    c = page.evaluate("() => { const c = map.getCenter(); return [c.lat, c.lng, map.getZoom()]; }")
    return float(c[0]), float(c[1]), float(c[2])


@pytest.mark.parametrize("base", [{"telemetry_lost_s": 1.0}], indirect=True)
@pytest.mark.parametrize(("name", "size"), SIZES)
def test_the_map_follows_the_work_and_the_vehicle_answers(
    browser: Any, base: Base, name: str, size: tuple[int, int]
) -> None:
    near = _fields(base)
    base.call("/api/v1/users", {"username": "boss", "password": "correct horse battery",
                                "role": "admin"})  # fmt: skip
    page = browser.new_page(viewport={"width": size[0], "height": size[1]})
    console = Console(page)
    page.goto(base.url + "/")
    page.get_by_label("User name").fill("boss")
    page.get_by_label("Password").fill("correct horse battery")
    page.keyboard.press("Enter")
    page.get_by_text("boss").wait_for()
    page.wait_for_timeout(500)
    # the first view: the newest field, close up, not both fields 2000 km apart
    lat, lon, zoom = _map_centre(page)
    assert abs(lat - (LAT0 + 15 / 111_320)) < 2e-4 and zoom >= 18, (lat, lon, zoom)

    # an admin registers a vehicle by the keyboard: its one-time command is shown
    page.get_by_text("Register a vehicle (admin)").click()
    page.get_by_label("Vehicle id (lower case letters, digits, - and _)").fill("Bad Id")
    page.keyboard.press("Enter")
    page.locator('#vehicle-form .error[data-for="id"]').filter(has_text="lower case").wait_for()
    page.get_by_label("Vehicle id (lower case letters, digits, - and _)").fill("av01")
    page.get_by_label("Name", exact=True).fill("Robot one")
    page.keyboard.press("Enter")
    command = page.locator("pre.command")
    command.wait_for()
    text = command.inner_text()
    assert text.startswith("AGBOT_ZENOH_PASSWORD=") and "agbot agent --connect tcp/" in text
    assert "--vehicle av01 --zenoh-user av01" in text
    password = text.split()[0].split("=", 1)[1]
    creds = {"zenoh_user": "av01", "zenoh_password": password}
    page.locator("#vehicles li").filter(has_text="Robot one (av01): never connected").wait_for()
    # its line reads across the list, its Find button beside it
    line = page.locator("#vehicles li span").first.bounding_box()
    find = page.get_by_role("button", name="Find Robot one on the map").bounding_box()
    assert line is not None and find is not None and line["width"] > 2 * find["width"], (line, find)

    # a job planned elsewhere: selected, the map goes to it; its summary before Start
    job = _job(base, near["id"])
    page.reload()
    page.get_by_text("boss").wait_for()
    entry = page.locator("#jobs button").filter(has_text="spring survey")
    page.evaluate("() => { map.setView([40.0, -3.7], 12); }")  # looking at the other field
    entry.click()
    page.wait_for_function(
        "() => planLayer.getLayers().length > 0 && map.getZoom() >= 18"
        " && map.getBounds().contains(planLayer.getBounds().getCenter())"
    )
    page.locator("#job-stats").filter(has_text="h:min").wait_for()
    stats = page.locator("#job-stats").inner_text()
    assert " m to drive" in stats and " samples" in stats and "% of the battery" in stats
    # no rehearser on this base station: said at its button, which is off
    page.locator("#rehearsal-summary").filter(has_text="has no rehearser").wait_for()
    assert page.get_by_role("button", name="Rehearse in simulation").is_disabled()
    # the field clicked in the list: the job stays selected
    page.locator("#fields button").filter(has_text="home plot").click()
    page.wait_for_timeout(400)
    assert page.locator("#job-detail").is_visible()
    assert entry.get_attribute("aria-current") == "true"

    # not connected: said at the Start button, and the refusal names the vehicle
    hint = page.locator("#start-hint")
    hint.filter(has_text="Robot one (av01) is not connected").wait_for()
    page.get_by_role("button", name="Start", exact=True).click()
    page.locator("#command-error").filter(has_text="vehicle av01 is not connected").wait_for()

    # photographed samples are filled, and a real mouse click opens the photo and analysis
    page.wait_for_function("() => samplePoints().filter(s => s.photographed).length === 2")
    shot = page.evaluate("() => samplePoints().find(s => s.photographed)")
    page.evaluate("([lat, lng]) => { map.setView([lat, lng], 21); }", [shot["lat"], shot["lng"]])
    page.wait_for_timeout(400)
    x, y = px(page, shot["lat"], shot["lng"])
    page.mouse.click(x, y)
    popup = page.locator(".sample-popup")
    popup.wait_for()
    popup.locator("img").wait_for()
    page.wait_for_function("() => document.querySelector('.sample-popup img').naturalWidth > 0")
    assert "weed cover" in popup.inner_text() and "%" in popup.inner_text()
    page.keyboard.press("Escape")

    # connected: started from the button; then silent for 1 s: a banner says what to do
    _heartbeat(base, creds)
    page.get_by_role("button", name="Start", exact=True).click()
    banner = page.locator("#banner")
    banner.filter(has_text="No word from the vehicle").wait_for(timeout=15_000)
    assert "go and look" in banner.inner_text()
    # and the alert says it once, in words
    page.locator("#alerts li").filter(
        has_text="av01 telemetry lost: no telemetry from av01 for 1 s"
    ).wait_for()
    # a wheel controller gone silent: the motors are off, said in words
    _heartbeat(base, creds, reasons=("wheel_fault",))
    banner.filter(has_text="motor controller stopped answering").wait_for(timeout=15_000)
    # a safety stop on the vehicle: said in plain words, Resume at once (no pause first)
    _heartbeat(base, creds, reasons=("loop_stall",))
    banner.filter(has_text="control computer fell behind").wait_for(timeout=15_000)
    resume = page.get_by_role("button", name="Resume")
    page.wait_for_function("() => !document.querySelector('[data-command=resume]').disabled")
    resume.click()
    page.wait_for_timeout(300)
    assert page.locator("#command-error").inner_text() == ""
    # its state of charge, as its telemetry reports it: by its name on the map, in the panel
    _telemetry(base, creds, battery=0.734)
    page.locator(".leaflet-tooltip").filter(has_text="av01 · battery 73 %").wait_for()
    page.locator("#job-battery").filter(has_text="Vehicle battery 73 %").wait_for()
    assert "h:min left" in page.locator("#job-progress").inner_text()  # the time remaining
    # found with the mouse from the list, and followed as it drives out of view
    page.evaluate("() => { map.setView([40.0, -3.7], 12); }")
    page.get_by_role("button", name="Find Robot one on the map").click()
    page.wait_for_function(
        "() => map.getZoom() >= 19 && map.getBounds().contains(trail.marker.getLatLng())"
    )
    page.evaluate("() => { map.setZoom(21); }")
    _telemetry(base, creds, battery=0.73, at=(38.0, 28.0))  # the field's far corner
    page.wait_for_function(
        "() => map.getBounds().contains(trail.marker.getLatLng())"
        " && trail.marker.getLatLng().distanceTo(L.latLng(map.getCenter())) < 25"
    )
    page.get_by_role("button", name="Find Robot one on the map").click()  # "Following": off
    SHOTS.mkdir(parents=True, exist_ok=True)
    page.screenshot(path=str(SHOTS / f"work-{name}.png"))

    # renamed by the keyboard; the field is not deleted under a running job, and says why
    page.get_by_text("Rename or delete the job").click()
    page.get_by_label("Job name", exact=True).fill("first survey")
    page.keyboard.press("Enter")
    page.locator("#jobs button").filter(has_text="first survey").wait_for()
    page.once("dialog", lambda d: d.accept())
    page.get_by_role("button", name="Delete the field").click()
    page.locator("#field-edit-error").filter(has_text="is running on it").wait_for()
    # Abort asks first: dismissed, the job runs on; confirmed, it is aborted
    page.once("dialog", lambda d: d.dismiss())
    page.get_by_role("button", name="Abort").click()
    page.wait_for_timeout(300)
    assert base.call(f"/api/v1/jobs/{job['id']}")["status"] == "running"
    page.once("dialog", lambda d: d.accept())
    page.get_by_role("button", name="Abort").click()
    page.locator("#job-progress").filter(has_text="aborted").wait_for()

    # the weed map's colours are weedmap.png's: matplotlib's YlOrRd over the data's range
    from matplotlib import colormaps

    got = page.evaluate(
        "() => [0, 0.3, 0.5, 1].map(t => weedColour(2 + 4 * t, false, 2, 6))"
        ".concat([weedColour(0.4, true, 0, 1)])"
    )
    # floats: a colormap called with an int takes it as an index into its 256 colours
    want = [colormaps["YlOrRd"](t) for t in (0.0, 0.3, 0.5, 1.0)] + [colormaps["Greys"](0.4)]
    for g, w in zip(got, want, strict=True):
        rgb = [int(v) for v in g[4:-1].split(",")]
        assert max(abs(a - round(255 * b)) for a, b in zip(rgb, w[:3], strict=False)) <= 3, (g, w)

    low = page.evaluate(CONTRAST_JS)
    assert low == [], low
    unlabelled = page.evaluate(
        "() => [...document.querySelectorAll('input, select')].filter(e => !e.labels ||"
        " !e.labels.length).map(e => e.id)"
    )
    assert unlabelled == []
    allowed = ("409 (Conflict)", "422 (Unprocessable Entity)")
    assert console.unexpected(*allowed) == []
    page.close()


def test_the_base_map_tiles_and_a_phone_keeps_the_map(
    browser: Any, tiles: Path, tmp_path: Path
) -> None:
    # the base station with its tiles and the user (running_base, as the fixture starts it)
    with running_base(tmp_path / "base", {"tiles": tiles}) as base:
        url = base.url
        base.call("/api/v1/fields", {"name": "home plot", "boundary": _rect(LAT0, LON0, 40, 30)})
        page = browser.new_page(viewport={"width": 390, "height": 844}, has_touch=True)
        console = Console(page)
        log_in(page, url)
        # the base station's own tiles under the field, loaded whole, with no request refused
        page.wait_for_function(
            "() => [...document.querySelectorAll('.leaflet-tile-pane img')]"
            ".filter(i => i.complete && i.naturalWidth === 256).length >= 1"
        )
        box = page.locator("#map").bounding_box()
        assert box is not None and box["height"] >= 0.6 * 844, box
        assert box["width"] >= 380
        # the controls are still there, below the map, by scrolling
        page.locator("#jobs-title").scroll_into_view_if_needed()
        assert page.locator("#jobs-title").is_visible()
        SHOTS.mkdir(parents=True, exist_ok=True)
        page.screenshot(path=str(SHOTS / "phone.png"))
        assert console.unexpected() == []
        page.close()

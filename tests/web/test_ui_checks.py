"""What the UI checks before the farmer's click does harm, with a real mouse at a laptop's size
(and a phone's, for the battery):
a job that needs more than the battery's usable charge is flagged in its preview, its plan
and at Start, which asks before sending it (and once out, it is not deleted, and says why);
a sample's photo is deleted from its popup (asked first), the sample shown un-photographed
again; a field renamed only to a free name, and deleted; a registered vehicle's one-time
command shown where the admin looks; the vehicle's label kept on the map at its edge."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import pytest

from tests.helpers.api import heartbeat, telemetry
from tests.helpers.browser import SHOTS, Base, Console, log_in, offset, px

LAT0, LON0 = 51.985, 5.665


def _rect(w: float, h: float) -> dict[str, Any]:
    ring = [offset(LAT0, LON0, e, n)[::-1] for e, n in [(0, 0), (w, 0), (w, h), (0, h), (0, 0)]]
    return {"type": "Polygon", "coordinates": [ring]}


def _click(page: Any, locator: Any) -> None:
    """A real mouse click at the middle of what `locator` finds, as the farmer's hand does."""
    locator.scroll_into_view_if_needed()
    # where it rests: a list above it that grows, or a scroll, moves it under the hand (a
    # click that lands on the "Register a vehicle" summary instead closes the form)
    box, prev = locator.bounding_box(), None
    for _ in range(50):
        if box is not None and box == prev:
            break
        page.wait_for_timeout(50)
        prev, box = box, locator.bounding_box()
    assert box is not None
    page.mouse.click(box["x"] + box["width"] / 2, box["y"] + box["height"] / 2)


def _answer(asked: list[str], *, accept: bool) -> Callable[[Any], None]:
    """A dialog's handler: its message noted in `asked`, then accepted or dismissed."""

    def on(dialog: Any) -> None:
        asked.append(dialog.message)
        if accept:
            dialog.accept()
        else:
            dialog.dismiss()

    return on


@pytest.mark.parametrize(("name", "size"), [("laptop", (1366, 768)), ("phone", (390, 844))])
def test_a_job_over_the_battery_is_flagged_before_it_starts(
    browser: Any, base: Base, name: str, size: tuple[int, int]
) -> None:
    # 400 x 420 m (17 ha): about 17 km to drive, more than the 1920 Wh usable of 2400 Wh
    base.call("/api/v1/fields", {"name": "big field", "boundary": _rect(400, 420)})
    creds = base.call("/api/v1/vehicles", {"id": "av01", "name": "Robot one"})
    page = browser.new_page(viewport={"width": size[0], "height": size[1]})
    console = Console(page)
    log_in(page, base.url)
    _click(page, page.locator("#fields button").filter(has_text="big field"))
    page.get_by_label("Sowing direction [deg, clockwise from true north]").fill("0")
    page.get_by_label("Headland [m]").fill("3")
    page.get_by_label("Sample every [m]").fill("30")
    page.get_by_label("on every n-th lane").fill("10")
    page.get_by_label("Vehicle", exact=True).select_option("av01")
    preview = page.locator("#preview-stats")
    preview.filter(has_text="over its usable 1920 Wh: split the field").wait_for(timeout=60_000)
    assert "over" in (preview.get_attribute("class") or "")
    _click(page, page.get_by_role("button", name="Plan the job"))
    stats = page.locator("#job-stats")
    stats.filter(has_text="over its usable 1920 Wh: split the field").wait_for(timeout=60_000)
    assert "over" in (stats.get_attribute("class") or "")
    # the preview's plan is replaced by the job's: its summary goes too (not two at once)
    assert preview.inner_text() == ""
    job = base.call("/api/v1/jobs")[0]
    need, usable = job["stats"]["energy_wh"], job["stats"]["usable_wh"]
    assert need > usable == 1920.0 and job["stats"]["battery_ok"] is False
    # said at Start before it is pressed, in Wh
    hint = page.locator("#start-hint")
    hint.filter(has_text="Too much for one battery").wait_for()
    assert f"needs {round(need)} Wh" in hint.inner_text()
    assert f"more than its usable {round(usable)} Wh" in hint.inner_text()
    assert "over" in (hint.get_attribute("class") or "")
    SHOTS.mkdir(parents=True, exist_ok=True)
    hint.scroll_into_view_if_needed()
    page.screenshot(path=str(SHOTS / f"battery-over-{name}.png"))
    # 560 samples on the whole field in view: small dots, not one band over the lanes; close
    # up, 7 px to be clicked
    radius = (
        "() => planLayer.getLayers().find(l => l.feature.properties.kind === 'sample').getRadius()"
    )
    page.wait_for_function("() => map.getZoom() < 17.5")  # fitted to the field
    assert page.evaluate(radius) <= 4
    page.evaluate("() => { map.setZoom(20, { animate: false }); }")
    page.wait_for_function(f"() => ({radius})() === 7")
    # pressed: it asks; dismissed, the job stays planned; confirmed, it starts
    heartbeat(base.settings, creds)  # connected: only the battery stands in the way
    asked: list[str] = []
    page.once("dialog", _answer(asked, accept=False))
    _click(page, page.get_by_role("button", name="Start", exact=True))
    page.wait_for_timeout(500)
    assert asked and "Start it anyway?" in asked[0] and f"{round(need)} Wh" in asked[0]
    assert base.call(f"/api/v1/jobs/{job['id']}")["status"] == "planned"
    heartbeat(base.settings, creds)
    page.once("dialog", _answer(asked, accept=True))
    _click(page, page.get_by_role("button", name="Start", exact=True))
    page.locator("#job-progress").filter(has_text="running").wait_for(timeout=30_000)
    assert len(asked) == 2
    # out on its vehicle: not deleted, and the reason is said
    _click(page, page.get_by_text("Rename or delete the job"))
    page.once("dialog", lambda d: d.accept())
    _click(page, page.get_by_role("button", name="Delete the job"))
    page.locator("#job-edit-error").filter(has_text="abort it before deleting it").wait_for()
    assert "running on vehicle av01" in page.locator("#job-edit-error").inner_text()
    assert base.call(f"/api/v1/jobs/{job['id']}")["status"] == "running"
    assert console.unexpected("409 (Conflict)") == [], console.errors
    page.close()


def test_a_photo_is_deleted_from_its_popup(browser: Any, base: Base) -> None:
    fid = base.call("/api/v1/fields", {"name": "plot", "boundary": _rect(40, 30)})["id"]
    job = base.photographed_job({
        "field_id": fid, "row_spacing": 0.5, "sowing_direction_deg": 0.0, "headland_m": 4.0,
        "sampling": {"spacing_m": 8.0, "every_lanes": 4}, "name": "survey"})  # fmt: skip
    samples = job["samples"]
    page = browser.new_page(viewport={"width": 1366, "height": 768})
    console = Console(page)
    log_in(page, base.url)  # a farmer, not an admin: the route asks for any user
    _click(page, page.locator("#jobs button").filter(has_text="survey"))
    page.wait_for_function("() => samplePoints().filter(s => s.photographed).length === 2")
    shot = page.evaluate(f"() => samplePoints().find(s => s.id === {samples[0]!r})")
    page.evaluate("([lat, lng]) => { map.setView([lat, lng], 21); }", [shot["lat"], shot["lng"]])
    page.wait_for_timeout(400)

    def open_popup() -> Any:
        page.mouse.click(*px(page, shot["lat"], shot["lng"]))
        popup = page.locator(".sample-popup")
        popup.locator("img").wait_for()
        return popup

    # asked first: dismissed, the photo stays
    popup = open_popup()
    # the whole card on the map (the map pans for it), its photo's top not under the header
    page.wait_for_function("() => document.querySelector('.sample-popup img').naturalWidth > 0")
    page.wait_for_timeout(600)  # the pan's animation
    card, on = popup.bounding_box(), page.locator("#map").bounding_box()
    assert card is not None and on is not None
    assert on["y"] <= card["y"] and card["y"] + card["height"] <= on["y"] + on["height"], (card, on)
    SHOTS.mkdir(parents=True, exist_ok=True)
    page.screenshot(path=str(SHOTS / "photo-popup-laptop.png"))
    page.once("dialog", lambda d: d.dismiss())
    _click(page, popup.get_by_role("button", name="Delete this photo"))
    page.wait_for_timeout(500)
    assert len(base.call(f"/api/v1/jobs/{job['id']}/photos")) == 2
    # confirmed: gone from the server, the sample un-photographed, its card says so
    asked: list[str] = []
    page.once("dialog", _answer(asked, accept=True))
    _click(page, popup.get_by_role("button", name="Delete this photo"))
    page.wait_for_function(
        f"() => !samplePoints().find(s => s.id === {samples[0]!r}).photographed"
        " && samplePoints().filter(s => s.photographed).length === 1"
    )
    assert asked and f"sample {samples[0]}" in asked[0]
    # the photo's popup closes (gone once its fade is over)
    page.locator(".sample-popup").wait_for(state="detached")
    page.locator("#sample").filter(has_text="no photo yet").wait_for()
    left = base.call(f"/api/v1/jobs/{job['id']}/photos")
    assert [p["sample_id"] for p in left] == [samples[1]]
    # clicked again: no photo to show, nothing to delete
    page.mouse.click(*px(page, shot["lat"], shot["lng"]))
    page.locator(".sample-popup").filter(has_text="no photo yet").wait_for()
    assert (
        page.locator(".sample-popup").get_by_role("button", name="Delete this photo").count() == 0
    )
    assert console.unexpected() == [], console.errors
    page.close()


def test_a_field_is_renamed_only_to_a_free_name_and_deleted(browser: Any, base: Base) -> None:
    base.call("/api/v1/fields", {"name": "north", "boundary": _rect(40, 30)})
    base.call("/api/v1/fields", {"name": "south", "boundary": _rect(30, 20)})
    page = browser.new_page(viewport={"width": 1366, "height": 768})
    console = Console(page)
    log_in(page, base.url)
    _click(page, page.locator("#fields button").filter(has_text="south"))
    # a name another field has: refused next to the name, in words
    name = page.get_by_label("Name of the selected field")
    _click(page, name)
    name.fill("north")
    page.keyboard.press("Enter")
    page.locator("#field-edit-error").filter(has_text="a field named 'north' exists").wait_for()
    name.fill("south plot")
    page.keyboard.press("Enter")
    page.locator("#fields button").filter(has_text="south plot").wait_for()
    assert page.locator("#field-edit-error").inner_text() == ""
    # deleted (asked first): gone from the server, the list and the map; the other selected
    asked: list[str] = []
    page.once("dialog", _answer(asked, accept=True))
    _click(page, page.get_by_role("button", name="Delete the field"))
    page.wait_for_function("() => document.querySelectorAll('#fields button').length === 1")
    assert asked == ["Delete the field “south plot”?"]
    assert [f["properties"]["name"] for f in base.call("/api/v1/fields")] == ["north"]
    assert page.locator("#field-edit-error").inner_text() == ""
    assert page.locator("#fields button").first.get_attribute("aria-current") == "true"
    assert page.evaluate("() => fieldLayer.getLayers().length") == 1
    assert console.unexpected("409 (Conflict)") == [], console.errors
    page.close()


def test_a_registered_vehicles_one_time_command_is_in_view(browser: Any, base: Base) -> None:
    base.call("/api/v1/fields", {"name": "plot", "boundary": _rect(40, 30)})
    base.call("/api/v1/users", {"username": "boss", "password": "correct horse battery",
                                "role": "admin"})  # fmt: skip
    page = browser.new_page(viewport={"width": 1366, "height": 768})
    console = Console(page)
    page.goto(base.url + "/")
    page.get_by_label("User name").fill("boss")
    page.get_by_label("Password").fill("correct horse battery")
    page.get_by_role("button", name="Log in").click()
    page.get_by_text("boss").wait_for()
    # the field's plan previewed first: its summary, shown above, moves the form down (a
    # click aimed at the form as it arrives lands on the summary and closes the form)
    page.locator("#preview-stats").filter(has_text="Preview:").wait_for()
    _click(page, page.get_by_text("Register a vehicle (admin)"))
    _click(page, page.get_by_label("Vehicle id (lower case letters, digits, - and _)"))
    page.keyboard.type("av02")
    _click(page, page.get_by_label("Name", exact=True))
    page.keyboard.type("Second robot")
    _click(page, page.get_by_role("button", name="Register"))
    command = page.locator("pre.command")
    command.wait_for()
    assert "--vehicle av02 --zenoh-user av02" in command.inner_text()
    # shown once: it must be on the screen, not below the fold of the side panel
    page.wait_for_timeout(500)  # a smooth scroll's end
    box, side = command.bounding_box(), page.locator("#side").bounding_box()
    assert box is not None and side is not None
    assert side["y"] <= box["y"] and box["y"] + box["height"] <= side["y"] + side["height"], (
        box,
        side,
    )
    assert box["y"] + box["height"] <= 768
    assert console.unexpected() == [], console.errors
    page.close()


def test_the_vehicles_label_stays_on_the_map_at_its_right_edge(browser: Any, base: Base) -> None:
    fid = base.call("/api/v1/fields", {"name": "plot", "boundary": _rect(40, 30)})["id"]
    creds = base.call("/api/v1/vehicles", {"id": "av01", "name": "Robot one"})
    job = base.call("/api/v1/jobs", {
        "field_id": fid, "row_spacing": 0.5, "sowing_direction_deg": 0.0, "headland_m": 4.0,
        "sampling": {"spacing_m": 8.0, "every_lanes": 4}, "vehicle_id": "av01",
        "name": "survey"})  # fmt: skip
    heartbeat(base.settings, creds)
    base.call(f"/api/v1/jobs/{job['id']}/commands", {"command": "start"})
    page = browser.new_page(viewport={"width": 1366, "height": 768})
    console = Console(page)
    log_in(page, base.url)
    _click(page, page.locator("#jobs button").filter(has_text="survey"))
    telemetry(base.settings, creds, battery=0.5, at=(20.0, 15.0))
    label = page.locator(".leaflet-tooltip").filter(has_text="av01 · battery 50 %")
    label.wait_for(timeout=20_000)
    # the map moved so the vehicle is 40 px from its right edge; it moves on a little: its
    # label turns to its left rather than run off the map
    page.evaluate(
        "() => { const r = map.getContainer().getBoundingClientRect();"
        " const v = document.querySelector('.vehicle').getBoundingClientRect();"
        " map.panBy([v.left + v.width / 2 - (r.right - 40), 0], { animate: false }); }"
    )
    telemetry(base.settings, creds, battery=0.49, at=(20.2, 15.0))
    label = page.locator(".leaflet-tooltip").filter(has_text="av01 · battery 49 %")
    label.wait_for(timeout=20_000)
    box, on = label.bounding_box(), page.locator("#map").bounding_box()
    assert box is not None and on is not None
    assert on["x"] <= box["x"] and box["x"] + box["width"] <= on["x"] + on["width"], (box, on)
    assert console.unexpected() == [], console.errors
    page.close()

"""The farmer's UI in Debian's chromium (Playwright), against a real server (see conftest):
log in, draw a field with a hole, import one, set the sowing direction four ways, see the plan
re-made as the form changes, an API error next to its input, plan a job, log out; no console
errors; screenshots at a 1366 x 768 laptop's and a tablet's size under artifacts/test-ui/."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import pytest

from tests.helpers.browser import REPO, SHOTS, Base, Console, draw_polygon, log_in, offset, px

LAT0, LON0 = 52.0, 5.6  # the drawn field's south-west corner
W, H = 40.0, 24.0  # its size, east and north [m]
SIZES = [("laptop", (1366, 768)), ("tablet", (820, 1180))]


# the contrast ratio of each visible element's own text against the first opaque background
# behind it; disabled controls are exempt (WCAG 1.4.3)
CONTRAST_JS = """() => {
  const rgb = (c) => (c.match(/[\\d.]+/g) || []).map(Number);
  const lum = ([r, g, b]) => [r, g, b].map((v) => { v /= 255;
    return v <= 0.03928 ? v / 12.92 : ((v + 0.055) / 1.055) ** 2.4; })
    .reduce((s, v, i) => s + v * [0.2126, 0.7152, 0.0722][i], 0);
  const bg = (el) => { for (; el; el = el.parentElement) { const c = rgb(getComputedStyle(el)
    .backgroundColor); if (c.length === 3 || c[3] > 0.5) return c.slice(0, 3); }
    return [255, 255, 255]; };
  const out = [];
  for (const el of document.querySelectorAll("#side *, header *, .legend, .north")) {
    if (!el.offsetParent || el.disabled || el.closest(":disabled")) continue;
    const own = [...el.childNodes].some((n) => n.nodeType === 3 && n.textContent.trim());
    if (!own) continue;
    const a = lum(rgb(getComputedStyle(el).color)), b = lum(bg(el));
    const ratio = (Math.max(a, b) + 0.05) / (Math.min(a, b) + 0.05);
    if (ratio < 4.5) out.push(`${el.tagName}#${el.id} "${el.textContent.trim().slice(0, 30)}"`
      + ` ${ratio.toFixed(2)}`);
  }
  return out;
}"""


def _orthophoto(lat0: float, lon0: float) -> bytes:
    """A 60 x 40 m RGB GeoTIFF in UTM 31N (0.25 m pixels) over the drawn field's corner."""
    import numpy as np
    from pyproj import Transformer
    from rasterio.io import MemoryFile
    from rasterio.transform import from_origin

    e, n = Transformer.from_crs("EPSG:4326", "EPSG:32631", always_xy=True).transform(lon0, lat0)
    img = np.zeros((3, 160, 240), dtype=np.uint8)
    img[1] = 120 + (np.indices((160, 240))[1] % 16 < 8) * 60  # green stripes
    with MemoryFile() as mem:
        with mem.open(
            driver="GTiff", width=240, height=160, count=3, dtype="uint8", crs="EPSG:32631",
            transform=from_origin(e - 10, n + 30, 0.25, 0.25),
        ) as ds:  # fmt: skip
            ds.write(img)
        return bytes(mem.read())


def _bearing(a: tuple[float, float], b: tuple[float, float]) -> float:
    """The true bearing [deg] from a to b (lat, lon): the geodesic's azimuth, as the planner
    takes a sowing direction."""
    from pyproj import Geod

    return float(Geod(ellps="WGS84").inv(a[1], a[0], b[1], b[0])[0]) % 360


def _stats(page: Any) -> str:
    return str(page.locator("#preview-stats").inner_text())


def _replanned(page: Any, before: str) -> str:
    """The preview's statistics once they differ from `before` (the form re-planned)."""
    page.wait_for_function(
        "(b) => { const t = document.getElementById('preview-stats').textContent;"
        " return t.startsWith('Preview:') && t !== b; }",
        arg=before,
        timeout=10_000,
    )
    return _stats(page)


def _direction(page: Any) -> float:
    return float(
        page.get_by_label("Sowing direction [deg, clockwise from true north]").input_value()
    )


@pytest.mark.parametrize(("name", "size"), SIZES)
def test_draw_a_field_set_its_direction_and_plan_a_job(
    browser: Any, base: Base, name: str, size: tuple[int, int], tmp_path: Path
) -> None:
    page = browser.new_page(viewport={"width": size[0], "height": size[1]})
    console = Console(page)
    page.goto(base.url + "/")
    # a wrong password is said so, by the form
    page.get_by_label("User name").fill("anna")
    page.get_by_label("Password").fill("wrong password")
    page.get_by_role("button", name="Log in").click()
    page.get_by_role("alert").filter(has_text="wrong username or password").wait_for()
    log_in(page, base.url)

    # no tiles: the farmer goes to the field's coordinates, then draws it
    page.get_by_label("Go to (latitude, longitude)").fill("what")
    page.get_by_role("button", name="Go", exact=True).click()
    page.get_by_role("alert").filter(has_text="give a latitude and a longitude").wait_for()
    page.get_by_label("Go to (latitude, longitude)").fill(f"{LAT0 + 0.0001}, {LON0 + 0.0003}")
    page.get_by_role("button", name="Go", exact=True).click()
    page.wait_for_timeout(300)
    page.get_by_role("button", name="Draw a field").click()
    corners = [offset(LAT0, LON0, e, n) for e, n in [(0, 0), (W, 0), (W, H), (0, H)]]
    draw_polygon(page, corners)
    page.get_by_label("Field name").wait_for()
    # a 4 m square hole in the middle, cut out of the drawing
    page.get_by_role("button", name="Cut a hole").click()
    square = [(-2, -2), (2, -2), (2, 2), (-2, 2)]
    hole = [offset(LAT0, LON0, W / 2 + e, H / 2 + n) for e, n in square]
    draw_polygon(page, hole)
    page.locator("#draft-area").filter(has_text="1 hole(s)").wait_for()
    page.get_by_label("Field name").fill("drawn plot")
    page.get_by_role("button", name="Save the field").click()
    entry = page.locator("#fields button").filter(has_text="drawn plot")
    entry.wait_for()
    # the area the server computed: 40 x 24 m less the 4 x 4 m hole, to the clicks' pixels
    # (half a pixel, 0.1 m at this zoom, along both rings' 144 m)
    field = base.call("/api/v1/fields")[0]
    assert field["properties"]["area_m2"] == pytest.approx(W * H - 16, abs=15)
    assert field["properties"]["holes"] == 1
    assert f"{field['properties']['area_ha']:.3f} ha" in entry.inner_text()

    # an orthophoto under it: a GeoTIFF in UTM, warped by the server, laid on the map
    tif = tmp_path / "ortho.tif"
    tif.write_bytes(_orthophoto(LAT0, LON0))
    page.get_by_label("Orthophoto under the selected field (GeoTIFF)").set_input_files(str(tif))
    page.get_by_role("button", name="Upload").click()
    ortho = page.locator(".leaflet-ortho-pane img")
    ortho.wait_for()
    page.wait_for_function("() => document.querySelector('.leaflet-ortho-pane img').naturalWidth")
    page.get_by_label("show", exact=True).uncheck()
    ortho.wait_for(state="detached")
    page.get_by_label("show", exact=True).check()
    ortho.wait_for()

    # the form re-plans by itself: a preview for the new field, then for each change
    page.locator("#preview-stats").filter(has_text="Preview:").wait_for()
    first = _stats(page)
    assert "samples" in first and "ms)" in first
    page.get_by_label("Headland [m]").fill("3")
    second = _replanned(page, first)
    assert "sampling:" in second  # only the lanes with samples, by default
    page.get_by_label("Mode").select_option("coverage")
    covered = _replanned(page, second)
    assert "coverage:" in covered
    page.get_by_label("Mode").select_option("sampling")
    second = _replanned(page, covered)

    # the direction from a field edge: the southern one, as the AB line along it; its true
    # bearing, taken in [0, 180) whichever way the ring runs
    page.get_by_role("button", name="take a field edge").click()
    x, y = px(page, *offset(LAT0, LON0, W * 0.3, 0.0))
    page.mouse.click(x, y + 2)
    page.locator("#ab-line").filter(has_text="field edge set").wait_for()
    assert _direction(page) == pytest.approx(_bearing(corners[0], corners[1]), abs=0.2)
    third = _replanned(page, second)
    # the planner's lanes run along that edge (to the millimetre over its 40 m)
    lanes = page.evaluate(
        "() => planLayer.getLayers().filter(l => l.feature.properties.kind === 'lane')"
        ".map(l => l.feature.geometry.coordinates)"
    )
    for (lon_a, lat_a), (lon_b, lat_b) in lanes:
        lane = _bearing((lat_a, lon_a), (lat_b, lon_b)) % 180
        assert lane == pytest.approx(_bearing(corners[0], corners[1]) % 180, abs=0.01)
    # dragging the arrow's head turns it: north of the centre is 0 deg
    head = page.locator(".arrow-head")
    box = head.bounding_box()
    assert box is not None
    cx, cy = px(page, *offset(LAT0, LON0, W / 2, H / 2))
    page.mouse.move(box["x"] + box["width"] / 2, box["y"] + box["height"] / 2)
    page.mouse.down()
    page.mouse.move(cx + 5, cy - 60, steps=8)
    page.mouse.up()
    want = math.degrees(math.atan2(5, 60))  # the map is drawn to true north
    assert _direction(page) == pytest.approx(want % 360, abs=2.0)
    fourth = _replanned(page, third)
    # an AB line drawn: two clicks, A then B, to the north-east
    page.get_by_role("button", name="draw an AB line").click()
    for e, n in [(5, 5), (25, 25)]:
        x, y = px(page, *offset(LAT0, LON0, e, n))
        page.mouse.click(x, y)
    page.locator("#ab-line").filter(has_text="AB line set").wait_for()
    a_b = [offset(LAT0, LON0, 5, 5), offset(LAT0, LON0, 25, 25)]
    assert _direction(page) == pytest.approx(_bearing(*a_b), abs=1.0)
    _replanned(page, fourth)
    # typing a direction drops the AB line
    page.get_by_label("Sowing direction [deg, clockwise from true north]").fill("0")
    assert page.locator("#ab-line").inner_text() == ""

    # an impossible headland: the error appears next to that input, as you type, in plain
    # words with its unit; the plan drawn goes, and the map says why
    headland = page.get_by_label("Headland [m]")
    err = page.locator('#job .error[data-for="headland_m"]')
    note = page.locator(".map-note")
    for typed, said in [
        ("500", "The headland must be at most 100 m"),
        ("", "Give the headland in m"),  # empty is no 0
        ("13", "Nothing is left to crop inside a 13 m headland"),  # the planner's own refusal
    ]:
        headland.fill(typed)
        page.wait_for_function(
            "(said) => document.querySelector('#job .error[data-for=\"headland_m\"]')"
            ".textContent.includes(said)",
            arg=said,
        )
        assert said in note.inner_text() and note.is_visible()
        assert page.evaluate("() => planLayer.getLayers().length") == 0
        assert headland.get_attribute("aria-invalid") == "true"
    headland.fill("4")
    err.wait_for(state="hidden")
    note.wait_for(state="detached")
    assert page.evaluate("() => planLayer.getLayers().length") > 0

    # an imported field joins the list and the form
    page.get_by_label("Import GeoJSON, WKT or ISOXML").set_input_files(
        str(REPO / "tests" / "data" / "fields" / "ee_field_103.wkt")
    )
    page.get_by_role("button", name="Import", exact=True).click()
    page.locator("#fields button").filter(has_text="ee_field_103").wait_for()
    # and one typed, by keyboard alone: its corners, then its name
    page.get_by_text("or type its corners").click()
    corners_box = page.get_by_label("Corners, one per line: latitude, longitude")
    corners_box.fill("52.0003, 5.6\n52.0003, 5.6004\n52.0006, 5.6004\n52.0006, 5.6")
    corners_box.focus()
    page.keyboard.press("Tab")
    page.keyboard.press("Enter")
    page.get_by_label("Field name").fill("typed")
    page.keyboard.press("Enter")
    page.locator("#fields button").filter(has_text="typed").wait_for()
    typed = next(f for f in base.call("/api/v1/fields") if f["properties"]["name"] == "typed")
    side_m = (0.0003 * 111_320, 0.0004 * 111_320 * math.cos(math.radians(52.00045)))
    assert typed["properties"]["area_m2"] == pytest.approx(side_m[0] * side_m[1], rel=0.01)
    assert page.locator("#job-field_id option").count() == 3
    # edited: its north-east corner dragged 10 m north adds a 27 x 10 m triangle
    page.locator("#fields button").filter(has_text="typed").click()
    page.get_by_role("button", name="Edit the selected field").click()
    page.wait_for_timeout(300)
    x, y = px(page, 52.0006, 5.6004)
    x2, y2 = px(page, 52.0006 + 10 / 111_320, 5.6004)
    page.mouse.move(x, y)
    page.mouse.down()
    page.mouse.move(x2, y2, steps=6)
    page.mouse.up()
    page.get_by_role("button", name="Save the field").click()
    page.locator("#save-field").wait_for(state="hidden")
    edited = next(f for f in base.call("/api/v1/fields") if f["properties"]["name"] == "typed")
    assert edited["id"] == typed["id"]
    grown = edited["properties"]["area_m2"] - typed["properties"]["area_m2"]
    assert grown == pytest.approx(0.5 * side_m[1] * 10, abs=8)
    page.get_by_label("Field", exact=True).select_option(label="drawn plot")
    page.get_by_role("button", name="Plan the job").click()
    page.locator("#job-stats").filter(has_text="samples").wait_for()
    # the job's plan, which comes after its statistics
    page.wait_for_function(
        "() => planLayer.getLayers().some(l => l.feature.properties.kind === 'lane')"
    )
    assert page.locator("#jobs li").count() == 1
    assert page.locator(".leaflet-overlay-pane svg path").count() >= 3  # the outlines
    kinds = page.evaluate("() => planLayer.getLayers().map(l => l.feature.properties.kind)")
    assert {"lane", "crop_row", "sample", "turn", "boundary"} <= set(kinds)
    # a sampling job drives only the lanes with samples: those blue, the others faint
    colours = page.evaluate(
        """() => planLayer.getLayers().filter(l => l.feature.properties.kind === 'lane')
        .map(l => [l.feature.properties.driven, l.options.color])"""
    )
    assert {c for d, c in colours if d} == {"#2f6fd0"}
    assert {c for d, c in colours if not d} == {"#a9c4ec"}
    assert "planned: 0 of" in page.locator("#job-progress").inner_text()
    assert page.locator(".leaflet-control-scale").count() == 1
    assert page.locator(".north").count() == 1
    SHOTS.mkdir(parents=True, exist_ok=True)
    page.screenshot(path=str(SHOTS / f"plan-{name}.png"))
    # a field with a job planned on it keeps its boundary: the refusal is said, nothing moves
    page.locator("#fields button").filter(has_text="drawn plot").click()
    page.get_by_role("button", name="Edit the selected field").click()
    page.get_by_role("button", name="Save the field").click()
    page.locator("#save-field-error").filter(has_text="jobs were planned").wait_for()
    page.get_by_role("button", name="Discard").click()
    kept = base.call(f"/api/v1/fields/{field['id']}")
    assert kept["geometry"] == field["geometry"]
    assert kept["properties"]["area_m2"] == field["properties"]["area_m2"]

    # keyboard: the job list's entry is reachable and shows the plan again
    page.locator("#jobs li button").focus()
    page.keyboard.press("Enter")
    page.locator('#jobs li button[aria-current="true"]').wait_for()
    # text contrast: WCAG AA (4.5:1) for every visible enabled control and text
    low = page.evaluate(CONTRAST_JS)
    assert low == [], low
    # every input has a label, every button a name
    unlabelled = page.evaluate(
        "() => [...document.querySelectorAll('input, select')].filter(e => !e.labels ||"
        " !e.labels.length).map(e => e.id)"
    )
    assert unlabelled == []
    page.get_by_role("button", name="Log out").click()
    page.get_by_role("button", name="Log in").wait_for()
    # the browser logs the refusals the test asked for; nothing else
    allowed = ("401 (Unauthorized)", "409 (Conflict)", "422 (Unprocessable Entity)")
    assert console.unexpected(*allowed) == []
    page.close()

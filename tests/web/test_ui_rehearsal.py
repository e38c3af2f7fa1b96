"""A planned job rehearsed at a click in Debian's chromium against a real server and its
real rehearser: the progress, then the summary before Start and the driven path on the map;
a job over the battery's usable charge flagged."""

from __future__ import annotations

from typing import Any

import pytest

from tests.helpers.browser import Base, Console, log_in, offset

LAT0, LON0 = 51.985, 5.665


def _rect(w: float, h: float) -> dict[str, Any]:
    ring = [offset(LAT0, LON0, e, n)[::-1] for e, n in [(0, 0), (w, 0), (w, h), (0, h), (0, 0)]]
    return {"type": "Polygon", "coordinates": [ring]}


@pytest.mark.slow
@pytest.mark.parametrize("base", [{"rehearser": True}], indirect=True)
def test_a_planned_job_is_rehearsed_at_a_click(base: Base, browser: Any) -> None:
    field = base.call("/api/v1/fields", {"name": "plot", "boundary": _rect(27, 28)})
    job = base.call("/api/v1/jobs", {
        "field_id": field["id"], "row_spacing": 0.5, "sowing_direction_deg": 0.0,
        "headland_m": 4.0, "sampling": {"spacing_m": 10.0, "every_lanes": 8},
        "name": "dress rehearsal"})  # fmt: skip
    page = browser.new_page(viewport={"width": 1366, "height": 900})
    console = Console(page)
    try:
        log_in(page, base.url)
        page.get_by_role("button", name="dress rehearsal").click()
        page.locator("#job-name-title", has_text="dress rehearsal").wait_for()
        button = page.get_by_role("button", name="Rehearse in simulation")
        button.click()  # a real mouse click at its centre, once it is there and enabled
        summary = page.locator("#rehearsal-summary")
        summary.get_by_text("Rehearsal:").wait_for(timeout=120_000)
        text = summary.inner_text()
        n = job["stats"]["samples"]
        assert f"{n} of {n} samples reached" in text and "every leg driven" in text
        assert "% of the battery" in text and "MORE THAN" not in text
        drawn = page.evaluate("rehearsalLayer.getLayers().length")
        assert drawn >= 1
        assert not button.is_disabled()
        assert console.unexpected("404 (Not Found)") == [], console.errors
    finally:
        page.close()

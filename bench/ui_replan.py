"""How fast the job form re-plans (issue 6: "within a second of a change for a 5 ha field"):
a 250 x 200 m field, rows 0.5 m apart at 30 degrees, samples every 20 m on every 4th lane.

- `POST /jobs/preview` on the server process (`agbot server`): median and worst of 7 calls,
  each with another headland width (so nothing is cached).
- In Debian's chromium (Playwright): from typing a new headland width to the new plan drawn on
  the map and its statistics shown, the form's 100 ms pause after a keystroke included;
  median and worst of 7 changes.

`python -m bench.ui_replan`.
"""

from __future__ import annotations

import statistics
import tempfile
import time
from pathlib import Path
from typing import Any

from bench.base_station import _rectangle, _server

CHROMIUM = "/usr/bin/chromium"
HEADLANDS = [3.0, 3.5, 4.0, 4.5, 5.0, 5.5, 6.0]
JOB = {"row_spacing": 0.5, "sowing_direction_deg": 30.0,
       "sampling": {"spacing_m": 20.0, "every_lanes": 4}}  # fmt: skip


def _browser_times(url: str, token: str, field_name: str) -> list[float]:
    from playwright.sync_api import sync_playwright

    out = []
    with sync_playwright() as pw:
        b = pw.chromium.launch(
            executable_path=CHROMIUM, args=["--headless", "--no-sandbox", "--disable-gpu"]
        )
        page = b.new_page(viewport={"width": 1366, "height": 768})
        page.add_init_script(f"sessionStorage.setItem('agbot-token', {token!r})")
        page.goto(url + "/")
        page.locator("#fields button").filter(has_text=field_name).wait_for()
        page.locator("#preview-stats").filter(has_text="Preview:").wait_for(timeout=30_000)
        page.get_by_label("Sowing direction [deg, clockwise from north]").fill("30")
        for h in HEADLANDS:
            before = page.locator("#preview-stats").inner_text()
            t0 = time.perf_counter()
            page.get_by_label("Headland [m]").fill(str(h))
            page.wait_for_function(
                "(b) => { const t = document.getElementById('preview-stats').textContent;"
                " return t.startsWith('Preview:') && t !== b; }",
                arg=before,
                timeout=30_000,
            )
            out.append(time.perf_counter() - t0)
        b.close()
    return out


def run() -> dict[str, Any]:
    with tempfile.TemporaryDirectory() as tmp, _server(None, Path(tmp)) as (api, _, _farm):
        f = api.post("/api/v1/fields", json={"name": "five", "boundary": _rectangle(250, 200)})
        assert f.status_code == 201, f.text
        field = f.json()
        server = []
        for h in HEADLANDS:
            t0 = time.perf_counter()
            r = api.post(
                "/api/v1/jobs/preview", json={**JOB, "field_id": field["id"], "headland_m": h}
            )
            server.append(time.perf_counter() - t0)
            assert r.status_code == 200, r.text
        stats = r.json()["stats"]
        token = api.headers["Authorization"].split()[1]
        browser = _browser_times(str(api.base_url).rstrip("/"), token, "five")
    return {
        "area_ha": field["properties"]["area_ha"],
        "legs": stats["lanes"],
        "samples": stats["samples"],
        "server_median_s": statistics.median(server),
        "server_max_s": max(server),
        "browser_median_s": statistics.median(browser),
        "browser_max_s": max(browser),
    }


def report(r: dict[str, Any]) -> str:
    return (
        f"re-planning a {r['area_ha']:.1f} ha field ({r['legs']} lanes, {r['samples']} samples): "
        f"POST /jobs/preview median {r['server_median_s']:.2f} s (worst {r['server_max_s']:.2f}); "
        f"in the browser, keystroke to plan drawn, median {r['browser_median_s']:.2f} s "
        f"(worst {r['browser_max_s']:.2f}), goal 1 s"
    )


if __name__ == "__main__":
    print(report(run()))

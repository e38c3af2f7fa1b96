"""Run every benchmark, print its figures and save them to artifacts/bench/results.json."""

from __future__ import annotations

import json
import platform
import time
from pathlib import Path

from bench import (
    attraction,
    base_station,
    estimation,
    field_chain,
    loop_jitter,
    planning,
    point,
    speed,
    telemetry_latency,
    tracking,
    ui_replan,
    weedmap,
)


def main() -> None:
    out = Path("artifacts/bench")
    out.mkdir(parents=True, exist_ok=True)
    results = {"when": time.strftime("%Y-%m-%d %H:%M:%S"), "python": platform.python_version()}
    for name, mod in (
        ("speed", speed),
        ("tracking", tracking),
        ("estimation", estimation),
        ("point", point),
        ("attraction", attraction),
        ("planning", planning),
        ("field_chain", field_chain),
        ("telemetry_latency", telemetry_latency),
        ("loop_jitter", loop_jitter),
        ("weedmap", weedmap),
        ("base_station", base_station),
        ("ui_replan", ui_replan),
    ):
        t0 = time.perf_counter()
        res = mod.run()
        print(mod.report(res), flush=True)
        print(f"  ({name}: {time.perf_counter() - t0:.0f} s)\n", flush=True)
        results[name] = res
    (out / "results.json").write_text(json.dumps(results, indent=2) + "\n")
    print(f"saved {out / 'results.json'}")


if __name__ == "__main__":
    main()

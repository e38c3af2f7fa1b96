"""Control-loop jitter of `agbot agent` at 50 Hz in real time (issue 4: p99 <= 2 ms while
telemetry and viser run).

The base (a router and the bridge) runs in this process; the agent is its own process, driving
a small field in real time with telemetry at 10 Hz, for `SECONDS` of wall time, then the bench
aborts the mission and reads the loop's figures from the agent's loop.json. Once without and
once with the live 3D view (`--viz`, a viser server fed from the loop; no browser attached).
Jitter is how late each tick woke against its absolute deadline.
"""

from __future__ import annotations

import json
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

from planner.field import local_polygon
from planner.mission import plan_mission
from protocol.plan import CropSpec, SamplingSpec
from protocol.transport import ZenohEndpoints
from server.bridge import Bridge
from transport import ZenohLink
from vehicle_agent.sim.harness import free_port

SECONDS = 30.0
FARM = "bench"


def _one(viz: bool) -> dict[str, Any]:
    plan = plan_mission(
        local_polygon([(0, 0), (30, 0), (30, 40), (0, 40)]),
        CropSpec(row_spacing=0.5, sowing_direction_deg=90.0, headland_m=4.0),
        sampling=SamplingSpec(spacing_m=10.0, every_lanes=3),
    )
    ep = f"tcp/127.0.0.1:{free_port()}"
    router = ZenohLink(ZenohEndpoints(mode="router", listen=[ep]))
    with tempfile.TemporaryDirectory(prefix="agbot-jitter-") as tmp:
        bridge = Bridge(router, FARM, Path(tmp) / "base")
        bridge.assign("v1", plan.mission)
        mission_file = Path(tmp) / "mission.json"
        mission_file.write_text(plan.mission.model_dump_json())
        agbot = str(Path(sys.executable).with_name("agbot"))
        cmd = [
            agbot, "agent", "--connect", ep, "--farm", FARM, "--vehicle", "v1",
            "--data-dir", str(Path(tmp) / "agent"), "--mission", str(mission_file),
        ]  # fmt: skip
        if viz:
            cmd += ["--viz", "--viz-port", str(free_port())]
        proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
        try:
            deadline = time.time() + 20
            while "v1" not in bridge.telemetry and time.time() < deadline:
                time.sleep(0.05)
            time.sleep(SECONDS)
            bridge.command("v1", "abort")
            proc.communicate(timeout=60)
            out: dict[str, Any] = json.loads((Path(tmp) / "agent" / "loop.json").read_text())
            out["telemetry_received"] = "v1" in bridge.telemetry
        finally:
            if proc.poll() is None:
                proc.kill()
            bridge.close()
            router.close()
    return out


def run() -> dict[str, Any]:
    return {"without_viz": _one(False), "with_viz": _one(True)}


def report(res: dict[str, Any]) -> str:
    lines = [f"control loop at 50 Hz in real time, {SECONDS:.0f} s each (agbot agent):"]
    for name, r in res.items():
        lp = r["loop"]
        lines.append(
            f"  {name:12s} ticks {lp['ticks']:5d}  jitter p50 {lp['jitter_p50_ms']:.3f} ms  "
            f"p99 {lp['jitter_p99_ms']:.3f} ms  max {lp['jitter_max_ms']:.2f} ms  "
            f"work p50 {lp['work_p50_ms']:.2f} ms p99 {lp['work_p99_ms']:.2f} ms  "
            f"overruns {lp['overruns']}  (goal p99 <= 2 ms)"
        )
    return "\n".join(lines)


if __name__ == "__main__":
    print(report(run()))

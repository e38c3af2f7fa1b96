"""`agbot agent` as its own process against a base bridge on a real router: a mission in
(sped-up) real time, and the agent process killed with SIGKILL mid-mission and started again."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Callable
from pathlib import Path

from server.bridge import Bridge
from tests.helpers.missions import FARM, small_plan
from transport import Link

AGBOT = str(Path(sys.executable).with_name("agbot"))


def _agent(router: str, tmp: Path, mission_file: Path, *extra: str) -> subprocess.Popen[str]:
    return subprocess.Popen(
        [
            AGBOT, "agent", "--connect", router, "--farm", FARM, "--vehicle", "av01",
            "--data-dir", str(tmp / "agent"), "--sim-mission", str(mission_file),
            "--speed", "10", *extra,
        ],
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
        env={**os.environ, "PYTHONUNBUFFERED": "1"},
    )  # fmt: skip


def _finish(proc: subprocess.Popen[str], timeout: float, bridge: Bridge) -> str:
    """The agent's output once it has ended. Nothing here resumes a stopped vehicle, so a
    stop fails the test at once, and so does a hang: with every thread's stack (the agent
    prints them on SIGUSR1) and the events the base has seen."""
    lines: list[str] = []
    assert proc.stdout is not None
    reader = threading.Thread(target=lambda: lines.extend(proc.stdout or []), daemon=True)
    reader.start()  # read all along: a full pipe would block the agent
    deadline = time.time() + timeout
    stopped = False
    while proc.poll() is None and time.time() < deadline and not stopped:
        stopped = any(e.kind == "stop" for e in list(bridge.events.get("av01", [])))
        time.sleep(0.1)
    if proc.poll() is None:
        proc.send_signal(signal.SIGUSR1)
        time.sleep(2.0)
        proc.kill()
    proc.wait(10)
    reader.join(10)
    out = "".join(lines)
    if stopped or time.time() >= deadline:
        events = "\n".join(map(repr, list(bridge.events.get("av01", []))))
        raise AssertionError(f"the agent stopped or hung:\n{out}\n{events}")
    return out


def test_the_agent_process_runs_a_mission_on_its_real_time_loop(
    router: str, zenoh_links: Callable[[], Link], tmp_path: Path
) -> None:
    plan = small_plan(12)
    mission_file = tmp_path / "mission.json"
    mission_file.write_text(plan.mission.model_dump_json())
    bridge = Bridge(zenoh_links(), FARM, tmp_path / "base")
    try:
        bridge.assign("av01", plan.mission)
        proc = _agent(router, tmp_path, mission_file)
        out = _finish(proc, 240, bridge)
        assert proc.returncode == 0, out
        assert "completed (done)" in out
        p = bridge.progress("av01")
        assert p is not None and p.finished
        assert all(r.served == 1 for r in p.records.values())
        loop = json.loads((tmp_path / "agent" / "loop.json").read_text())
        assert loop["completed"] and loop["loop"]["ticks"] > 1000
        assert loop["photos"] == plan.mission.stats.samples
        # telemetry carried the loop's jitter to the base, the events the end
        assert bridge.telemetry["av01"].loop_jitter_ms >= 0.0
        deadline = time.time() + 3
        while not bridge.events["av01"][-1].detail.endswith("-> done") and time.time() < deadline:
            time.sleep(0.05)
        assert bridge.events["av01"][-1].detail == "running -> done"
        # started again while the base still names the finished mission: it waits for a new
        # job instead of driving this one again
        again = subprocess.run(
            [AGBOT, "agent", "--connect", router, "--farm", FARM, "--vehicle", "av01",
             "--data-dir", str(tmp_path / "agent"), "--wait-for-mission", "2"],
            capture_output=True, text=True, timeout=60, check=False,
        )  # fmt: skip
        assert again.returncode == 2 and "no mission assigned within 2 s" in again.stderr
    finally:
        bridge.close()


def test_an_agent_process_killed_mid_mission_goes_on_at_the_next_undone_leg(
    router: str, zenoh_links: Callable[[], Link], tmp_path: Path
) -> None:
    plan = small_plan(12)
    n = len(plan.mission.legs)
    mission_file = tmp_path / "mission.json"
    mission_file.write_text(plan.mission.model_dump_json())
    bridge = Bridge(zenoh_links(), FARM, tmp_path / "base")
    try:
        p = bridge.assign("av01", plan.mission)
        proc = _agent(router, tmp_path, mission_file)
        deadline = time.time() + 120
        while p.done < n // 2 and time.time() < deadline and proc.poll() is None:
            time.sleep(0.05)
        assert proc.poll() is None, "the agent ended before it could be killed"
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait(10)
        killed_at = p.done
        assert 0 < killed_at < n - 1
        proc = _agent(router, tmp_path, mission_file)
        out = _finish(proc, 240, bridge)
        assert proc.returncode == 0, out
        assert p.finished and sorted(p.records) == list(range(n))
        # only the leg being driven when it was killed was served again
        again = [r.seq for r in p.records.values() if r.served > 1]
        assert len(again) <= 1 and all(seq > killed_at - 1 for seq in again)
        photos = {
            json.loads(f.read_text())["sample_id"] for f in bridge.photos.root.glob("*/*.json")
        }
        assert len(photos) == plan.mission.stats.samples
    finally:
        bridge.close()


def test_bad_agent_options_name_the_problem(tmp_path: Path, capsys: object) -> None:
    from agbot.cli import main

    base = ["agent", "--farm", FARM, "--vehicle", "av01", "--data-dir", str(tmp_path)]
    cases = [
        ([*base], "--connect ENDPOINT is needed"),
        (["agent", "--farm", "Bad/Farm", "--vehicle", "v", "--data-dir", "x"], "--farm"),
        ([*base, "--connect", "tcp/127.0.0.1:1", "--hz", "0"], "--hz must be"),
        ([*base, "--connect", "nonsense"], "--connect"),
        ([*base, "--connect", "tcp/127.0.0.1:1", "--zenoh-user", "av01"],
         "--zenoh-user needs its password in AGBOT_ZENOH_PASSWORD"),
    ]  # fmt: skip
    for argv, message in cases:
        assert main(argv) == 2
        err = capsys.readouterr().err  # type: ignore[attr-defined]
        assert message in err and err.startswith("agbot: "), (argv, err)

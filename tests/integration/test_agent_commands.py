"""Operator commands from the base to a simulated vehicle, on the in-process loopback (the
e-stop also over a real Zenoh router): e-stop latching, pause and resume, abort, commands that
miss the push, garbage on the agent's keys, and two vehicles on one link."""

from __future__ import annotations

import math
import threading
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from planner.mission import Plan
from protocol.keys import Topic, VehicleKeys
from protocol.messages import Command, CommandName, Teleop, encode
from server.bridge import Bridge
from tests.helpers.missions import FARM, small_plan
from transport import Link
from vehicle_agent.link.agent_link import AgentLink
from vehicle_agent.link.mission_client import MissionClient
from vehicle_agent.platforms.sim import SimPlatform, world_for
from vehicle_agent.runner import MissionAgent
from vehicle_agent.sim.harness import start_pose
from vehicle_agent.sim.simulator import TELEMETRY_COLUMNS

V = TELEMETRY_COLUMNS.index("v")
Open = Callable[[], Link]


class Rig:
    """A base bridge and one simulated agent, each on a link `links` opens; `script` maps
    simulated times to the commands the operator sends then."""

    def __init__(
        self,
        links: Open,
        tmp: Path,
        plan: Plan,
        *,
        vehicle: str = "av01",
        bridge: Bridge | None = None,
        script: dict[float, CommandName] | None = None,
    ) -> None:
        if bridge is None:
            bridge = Bridge(links(), FARM, tmp / "base")
        self.bridge = bridge
        bridge.assign(vehicle, plan.mission)
        self.vehicle = vehicle
        self.platform = SimPlatform(
            plan.mission.legs[0],
            start=start_pose(plan),
            world=world_for(plan.mission.legs, row_spacing=1.0, track=1.0),
        )
        self.link = AgentLink(links(), VehicleKeys(FARM, vehicle), clock=lambda: self.platform.time)
        client = MissionClient.open(plan.mission.mission_id, tmp / f"{vehicle}.json")
        self.agent = MissionAgent(self.link, client, self.platform, geofence=plan.mission.geofence)
        self.script = sorted((script or {}).items())
        self.sent: list[tuple[float, Command]] = []

        def on_tick(t: float) -> None:
            while self.script and t >= self.script[0][0]:
                _, name = self.script.pop(0)
                self.send(name, t)

        self.platform.on_tick(on_tick)  # after the agent's own tick

    def send(self, name: CommandName, t: float) -> Command:
        cmd = self.bridge.command(self.vehicle, name)
        self.sent.append((t, cmd))
        deadline = time.perf_counter() + 2.0  # let the push land: repeatable in simulated time
        while not self.link.commands and time.perf_counter() < deadline:
            time.sleep(0.0005)
        return cmd

    def tel(self) -> np.ndarray:
        return np.array(self.platform.sim.tel)

    def events(self, kind: str) -> list[tuple[float, str]]:
        return [(e.t, e.detail) for e in self.agent.events if e.kind == kind]

    def close(self) -> None:
        self.link.close()


def _window(tel: np.ndarray, t0: float, t1: float) -> np.ndarray:
    return tel[(tel[:, 0] >= t0) & (tel[:, 0] <= t1)]


def _acks(bridge: Bridge, vehicle: str, n: int) -> list[Any]:
    deadline = time.time() + 3.0
    while len(bridge.command_acks[vehicle]) < n and time.time() < deadline:
        time.sleep(0.01)
    return bridge.command_acks[vehicle]


@pytest.mark.parametrize("medium", ["loopback", "zenoh"])
def test_emergency_stop_latches_until_cleared_then_needs_resume(
    medium: str, request: pytest.FixtureRequest, tmp_path: Path
) -> None:
    links: Open = request.getfixturevalue(f"{medium}_links")
    plan = small_plan(12)
    script: dict[float, CommandName] = {
        12.0: "emergency_stop",
        16.0: "resume",  # refused: the e-stop is latched
        20.0: "clear_emergency_stop",
        24.0: "resume",
    }
    rig = Rig(links, tmp_path, plan, script=script)
    try:
        assert rig.agent.run()
        tel = rig.tel()
        assert np.abs(_window(tel, 13.0, 24.0)[:, V]).max() < 0.01  # unpowered, rolled to rest
        assert np.hypot(*np.ptp(_window(tel, 13.0, 24.0)[:, 1:3], axis=0)) < 0.01
        assert _window(tel, 26.0, 28.0)[:, V].max() > 0.3  # going on after the resume
        cmds = rig.events("command")
        assert [d for _, d in cmds] == [
            "emergency_stop (accepted)",
            "resume (refused): emergency stop latched: clear it first",
            "clear_emergency_stop (accepted)",
            "resume (accepted)",
        ]
        modes = [d for _, d in rig.events("mode")]
        assert "running -> emergency_stop" in modes and "emergency_stop -> paused" in modes
        acks = _acks(rig.bridge, "av01", 4)
        assert [(a.command_id, a.accepted) for a in acks] == [
            (0, True), (1, False), (2, True), (3, True),
        ]  # fmt: skip
        assert rig.bridge.pending_commands("av01") == []  # confirmed by the heartbeats
        p = rig.bridge.progress("av01")
        assert p is not None and p.finished
        assert all(r.served == 1 for r in p.records.values())
    finally:
        rig.close()


def test_pause_holds_mid_leg_and_resume_goes_on_with_the_same_leg(
    loopback_links: Open, tmp_path: Path
) -> None:
    plan = small_plan(12)
    rig = Rig(loopback_links, tmp_path, plan, script={10.0: "pause", 20.0: "resume"})
    try:
        assert rig.agent.run()
        tel = rig.tel()
        leg = TELEMETRY_COLUMNS.index("leg")
        held = _window(tel, 11.0, 20.0)
        assert np.abs(held[:, V]).max() < 0.01
        assert len(set(_window(tel, 10.0, 22.0)[:, leg].astype(int))) == 1
        p = rig.bridge.progress("av01")
        assert p is not None and p.finished and all(r.served == 1 for r in p.records.values())
    finally:
        rig.close()


def test_abort_stops_the_vehicle_and_ends_the_mission(loopback_links: Open, tmp_path: Path) -> None:
    plan = small_plan(12)
    rig = Rig(loopback_links, tmp_path, plan, script={10.0: "abort"})
    try:
        assert rig.agent.run() is False
        assert rig.agent.mode == "aborted"
        end = rig.platform.time
        assert end < 15.0
        # the run ends at the abort (the vehicle may be driving then); the platform it leaves
        # makes a controlled stop
        for _ in range(100):
            rig.platform.tick()
        assert np.abs(_window(rig.tel(), end + 1.0, end + 2.0)[:, V]).max() < 0.05
        p = rig.bridge.progress("av01")
        assert p is not None and not p.finished
    finally:
        rig.close()


def test_a_command_sent_while_the_agent_was_away_arrives_with_a_heartbeat(
    loopback_links: Open, tmp_path: Path
) -> None:
    plan = small_plan(12)
    bridge = Bridge(loopback_links(), FARM, tmp_path / "base")
    bridge.assign("av01", plan.mission)
    bridge.command("av01", "pause")  # nobody listens yet: it waits in the outbox
    rig = Rig(loopback_links, tmp_path, plan, bridge=bridge, script={8.0: "resume"})
    try:
        assert rig.agent.run()
        t, detail = rig.events("command")[0]
        assert detail == "pause (accepted)" and t <= 0.1  # with the first heartbeat's answer
        assert np.abs(_window(rig.tel(), 0.0, 8.0)[:, V]).max() < 0.01
    finally:
        rig.close()


def test_garbage_on_the_agents_keys_is_logged_and_ignored(
    loopback_links: Open, tmp_path: Path
) -> None:
    plan = small_plan(12)
    rig = Rig(loopback_links, tmp_path, plan)
    rogue = loopback_links()
    key = VehicleKeys(FARM, "av01").key(Topic.COMMAND)
    bad = [
        b"",
        b"\xff\xfe garbage",
        b"[1, 2, 3]",
        b'{"v": 2, "type": "command", "command": "pause", "command_id": 0}',
        b'{"v": 1, "type": "command", "command": "self_destruct", "command_id": 0}',
        b'{"v": 1, "type": "command", "command": "pause", "command_id": -4}',
        encode(Command(command="pause", command_id=0))[:-3],  # cut short
    ]
    params_key = VehicleKeys(FARM, "av01").key(Topic.PARAMS)
    bad_params = [
        b"{}",
        b'{"v": 1, "type": "param_update", "update_id": 1, "changes": {"warp": 9}}',
        b'{"v": 1, "type": "param_update", "update_id": 1, "changes": {"v_ref": -1}}',
        b'{"v": 1, "type": "param_update", "update_id": 1, "changes": {}}',
    ]
    sent = {"done": False}

    def flood(t: float) -> None:
        if t >= 5.0 and not sent["done"]:
            sent["done"] = True
            for b in bad:
                rogue.put(key, b)
            for b in bad_params:
                rogue.put(params_key, b)
            # a well-formed command for another mission: refused, not obeyed
            rogue.put(key, encode(Command(command="abort", command_id=7, mission_id="other")))
            deadline = time.perf_counter() + 2.0
            while rig.link.rejected < len(bad) + len(bad_params) and time.perf_counter() < deadline:
                time.sleep(0.001)

    rig.platform.on_tick(flood)
    try:
        assert rig.agent.run()
        assert rig.link.rejected == len(bad) + len(bad_params)
        assert rig.events("params") == []
        assert rig.events("command") == [
            (rig.events("command")[0][0], "abort (refused): for mission other, not this one")
        ]
        p = rig.bridge.progress("av01")
        assert p is not None and p.finished
    finally:
        rig.close()


def test_two_simulated_vehicles_on_one_base_without_crosstalk(
    loopback_links: Open, tmp_path: Path
) -> None:
    bridge = Bridge(loopback_links(), FARM, tmp_path / "base")
    p1, p2 = small_plan(12), small_plan(16)
    r1 = Rig(loopback_links, tmp_path, p1, vehicle="av01", bridge=bridge, script={8.0: "pause"})
    r2 = Rig(loopback_links, tmp_path, p2, vehicle="av02", bridge=bridge)
    # av01 stays paused until av02 is done: its pause must not reach av02
    results: dict[str, bool] = {}

    def go(rig: Rig) -> None:
        results[rig.vehicle] = rig.agent.run()

    t2 = threading.Thread(target=go, args=(r2,))
    t1 = threading.Thread(target=go, args=(r1,))
    try:
        t1.start()
        t2.start()
        t2.join(120)
        assert results.get("av02") is True
        assert r1.agent.mode == "paused" and r2.events("command") == []
        r1.send("resume", r1.platform.time)
        t1.join(120)
        assert results.get("av01") is True
        for rig, plan in ((r1, p1), (r2, p2)):
            prog = bridge.progress(rig.vehicle)
            assert prog is not None and prog.finished
            assert sorted(prog.records) == list(range(len(plan.mission.legs)))
            assert {ph.sample_id for ph in rig.agent.photos.values()} == {
                w.id for w in plan.mission.waypoints if w.kind == "sample"
            }
    finally:
        r1.close()
        r2.close()


def test_live_tuning_from_the_base_is_validated_applied_and_logged(
    loopback_links: Open, tmp_path: Path
) -> None:
    plan = small_plan(12)
    rig = Rig(loopback_links, tmp_path, plan)
    sent = {"done": False}

    def operator(t: float) -> None:
        if t >= 3.0 and not sent["done"]:
            sent["done"] = True
            rig.bridge.tune("av01", {"v_ref": 5.0})  # refused: too fast
            rig.bridge.tune("av01", {"v_ref": 0.6})
            deadline = time.perf_counter() + 2.0
            while len(rig.link.param_updates) < 2 and time.perf_counter() < deadline:
                time.sleep(0.001)

    rig.platform.on_tick(operator)
    try:
        assert rig.agent.run()
        refused = [d for _, d in rig.events("params_refused")]
        applied = [d for _, d in rig.events("params")]
        assert refused == ["base #1: v_ref 5.0 above 2.0 m/s"]
        assert applied == ["base #2: {'v_ref': 0.6}"]
        # the lanes after it were driven at the new speed
        tel = rig.tel()
        leg = TELEMETRY_COLUMNS.index("leg")
        lanes = [lg.seq for lg in plan.mission.legs if lg.kind == "lane"]
        late = tel[(tel[:, 0] > 20.0) & np.isin(tel[:, leg], lanes)]
        v = np.abs(late[:, V])
        assert late.size and 0.55 < float(np.median(v)) < 0.65  # was 1.0
    finally:
        rig.close()


def test_manual_mode_over_the_base_link_drives_by_joystick_and_hands_back_paused(
    loopback_links: Open, tmp_path: Path
) -> None:
    """Manual at 10 s (the vehicle may be driving its lane then); the joystick (from the base,
    10 Hz) crabs it sideways until 16 s and then falls silent: the dead man's switch stops it.
    Back to auto, resumed: the same leg goes on from where it stands and the mission completes
    as planned."""
    plan = small_plan(12)
    rig = Rig(loopback_links, tmp_path, plan, script={10.0: "manual", 24.0: "auto", 26.0: "resume"})
    nxt = {"t": 10.5}

    def joystick(t: float) -> None:
        if nxt["t"] <= t < 16.0:
            nxt["t"] += 0.1
            rig.bridge.teleop("av01", Teleop(t=t, speed=0.4, crab=math.pi / 2))
            deadline = time.perf_counter() + 2.0
            while rig.link.teleop is None and time.perf_counter() < deadline:
                time.sleep(0.0005)

    rig.platform.on_tick(joystick)
    try:
        assert rig.agent.run()
        tel = rig.tel()
        leg = TELEMETRY_COLUMNS.index("leg")
        seq_at_10 = _window(tel, 9.9, 10.0)[-1, leg]
        # once it has come off the lane's speed, turned its wheels and ramped up (2 s)
        a, b = _window(tel, 12.0, 12.02)[0], _window(tel, 16.0, 16.02)[0]
        dx, dy = b[1] - a[1], b[2] - a[2]
        heading = a[3]
        # sideways (90 degrees from the heading) at the joystick's 0.4 m/s
        assert abs(math.cos(math.atan2(dy, dx) - heading)) < 0.05
        assert 1.4 < math.hypot(dx, dy) < 1.7
        stopped = _window(tel, 17.2, 26.0)
        assert np.abs(stopped[:, V]).max() < 0.01  # silent joystick: stopped within ~1 s
        assert set(_window(tel, 10.0, 26.0)[:, leg]) == {seq_at_10}  # no leg done by hand
        modes = [d for _, d in rig.events("mode")]
        assert "running -> manual" in modes and "manual -> paused" in modes
        stops = [d for _, d in rig.events("stop")]
        assert any(d.startswith("teleop_lost: no joystick input") for d in stops)
        p = rig.bridge.progress("av01")
        assert p is not None and p.finished and all(r.served == 1 for r in p.records.values())
        assert sorted(p.records) == list(range(len(plan.mission.legs)))
    finally:
        rig.close()

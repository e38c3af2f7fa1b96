"""The mission exchange never skips a leg or does one twice, whatever the link loses,
duplicates or replays and however often either side restarts."""

import random

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from planner.field import local_polygon
from planner.mission import plan_mission
from protocol.messages import LegDone, LegReply, LegRequest, decode, encode
from protocol.plan import CropSpec, SamplingSpec
from server.progress import MissionProgress
from vehicle_agent.link.mission_client import MissionClient

MISSION = plan_mission(
    local_polygon([(0, 0), (30, 0), (30, 20), (0, 20)]),
    CropSpec(row_spacing=1.0, sowing_direction_deg=90.0, headland_m=4.0),
    sampling=SamplingSpec(spacing_m=8.0, every_lanes=3),
).mission


def run(tmp, seed, drop, dup, agent_crash, base_restart, max_steps=20000):
    rng = random.Random(seed)
    base = MissionProgress.open(MISSION, tmp / "base.json")
    agent = MissionClient.open(MISSION.mission_id, tmp / "agent.json")
    completed: list[int] = []
    in_flight: list[bytes] = []  # old replies the network may still deliver
    t = 0.0
    for _ in range(max_steps):
        if agent.finished:
            break
        t += 1.0
        if rng.random() < base_restart:
            base = MissionProgress.open(MISSION, tmp / "base.json")
        if agent.current is not None:
            if rng.random() < agent_crash:  # killed mid-leg: it restarts from its record
                agent = MissionClient.open(MISSION.mission_id, tmp / "agent.json")
                continue
            completed.append(agent.current.seq)
            agent.completed(t)
        if in_flight and rng.random() < dup:  # a stale or duplicated reply arrives
            old = decode(rng.choice(in_flight))
            (agent.on_reply if isinstance(old, LegReply) else agent.on_ack)(old)
        nxt = agent.next_message()
        if nxt is None or rng.random() < drop:
            continue
        _, msg = nxt
        wire = decode(encode(msg))  # through the wire format
        reply = base.on_request(wire) if isinstance(wire, LegRequest) else base.on_done(wire)
        payload = encode(reply)
        in_flight.append(payload)
        if rng.random() < drop:
            continue
        got = decode(payload)
        if isinstance(got, LegReply):
            agent.on_reply(got)
        else:
            agent.on_ack(got)
    return base, agent, completed


def test_a_clean_link_serves_every_leg_once(tmp_path):
    base, agent, completed = run(tmp_path, 0, 0.0, 0.0, 0.0, 0.0)
    n = len(MISSION.legs)
    assert agent.finished and base.finished
    assert completed == list(range(n))
    assert all(
        base.records[s].served == 1 and base.records[s].completed_t is not None for s in range(n)
    )


@settings(max_examples=40, deadline=None)
@given(
    st.integers(0, 10**6),
    st.floats(0, 0.4),
    st.floats(0, 0.5),
    st.floats(0, 0.2),
    st.floats(0, 0.1),
)
def test_loss_duplicates_and_restarts_never_skip_or_repeat(
    tmp_path_factory, seed, drop, dup, crash, restart
):
    tmp = tmp_path_factory.mktemp("x")
    base, agent, completed = run(tmp, seed, drop, dup, crash, restart)
    n = len(MISSION.legs)
    assert agent.finished, "the mission did not finish"
    assert base.done == n - 1
    assert completed == list(range(n)), "a leg was skipped or completed twice"
    # every leg was recorded, in order, and the photos' legs are among them
    assert sorted(base.records) == list(range(n))


def test_foreign_mission_and_skips_are_refused(tmp_path):
    base = MissionProgress.open(MISSION, tmp_path / "b.json")
    r = base.on_request(LegRequest(mission_id="other", last_done=-1, request_id=1))
    assert r.status == "error" and "unknown mission" in (r.error or "")
    ack = base.on_done(LegDone(mission_id=MISSION.mission_id, seq=3, t=1.0))
    assert not ack.ok and ack.next_seq == 0
    r = base.on_request(LegRequest(mission_id=MISSION.mission_id, last_done=5, request_id=2))
    assert r.status == "error" and "not recorded" in (r.error or "")
    r = base.on_request(LegRequest(mission_id=MISSION.mission_id, last_done=-1, request_id=3))
    assert r.status == "leg" and r.leg is not None and r.leg.seq == 0


def test_a_new_mission_replaces_an_old_record(tmp_path):
    MissionProgress.open(MISSION, tmp_path / "b.json").on_done(
        LegDone(mission_id=MISSION.mission_id, seq=0, t=1.0)
    )
    assert MissionProgress.open(MISSION, tmp_path / "b.json").done == 0  # resumed
    other = MISSION.model_copy(update={"mission_id": "f" * 64})
    assert (
        MissionProgress.open(other, tmp_path / "b.json").done == -1
    )  # a different mission starts afresh


@pytest.mark.parametrize(
    "payload",
    [
        b"",
        b"nope",
        b"[]",
        b'{"v": 2, "type": "leg_request"}',
        b'{"v": 1, "type": "launch"}',
        b'{"v": 1, "type": "leg_request", "last_done": -5}',
    ],
)
def test_garbage_is_a_protocol_error(payload):
    from protocol.messages import ProtocolError

    with pytest.raises(ProtocolError):
        decode(payload)

"""Every wire message round-trips; keys are built and parsed strictly."""

import base64
import hashlib

import pytest
from hypothesis import given
from hypothesis import strategies as st

from protocol.keys import Topic, VehicleKeys
from protocol.messages import (
    Command,
    CommandAck,
    Event,
    Heartbeat,
    LegDone,
    LegDoneAck,
    LegReply,
    LegRequest,
    MissionReply,
    MissionRequest,
    ParamUpdate,
    PhotoAck,
    PhotoChunk,
    ProtocolError,
    Telemetry,
    Teleop,
    decode,
    encode,
)

finite = st.floats(-1e6, 1e6, allow_nan=False)


def _a_mission():
    from tests.helpers.missions import mission

    return mission(12)


four = st.tuples(finite, finite, finite, finite)
data = b"\x89PNG fake image bytes"
sha = hashlib.sha256(data).hexdigest()

MESSAGES = st.one_of(
    st.builds(
        LegRequest,
        mission_id=st.text(min_size=1, max_size=8),
        last_done=st.integers(-1, 10**6),
        request_id=st.integers(0, 10**9),
    ),
    st.builds(
        LegReply,
        mission_id=st.text(max_size=8),
        request_id=st.integers(0, 10**9),
        status=st.sampled_from(["done", "error"]),
        error=st.none() | st.text(max_size=20),
    ),
    st.builds(
        LegDone, mission_id=st.text(min_size=1, max_size=8), seq=st.integers(0, 10**6), t=finite
    ),
    st.builds(
        LegDoneAck,
        mission_id=st.text(max_size=8),
        seq=st.integers(0, 10**6),
        ok=st.booleans(),
        next_seq=st.integers(0, 10**6),
    ),
    st.builds(
        Command,
        command=st.sampled_from(
            ["start", "pause", "resume", "abort", "emergency_stop", "manual", "auto"]
        ),
        command_id=st.integers(0, 10**9),
    ),
    st.builds(
        CommandAck,
        command_id=st.integers(0, 10**9),
        accepted=st.booleans(),
        mode=st.text(max_size=8),
    ),
    st.builds(
        ParamUpdate,
        update_id=st.integers(0, 10**6),
        changes=st.fixed_dictionaries({"v_ref": st.floats(0.1, 2.0), "ki": st.floats(0, 5)}),
    ),
    st.builds(
        Teleop,
        t=finite,
        speed=st.floats(-1.5, 1.5),
        crab=st.floats(-1.5, 1.5),
        curvature=st.floats(-1.0, 1.0),
    ),
    st.builds(
        Telemetry,
        t=finite,
        mode=st.sampled_from(["idle", "running", "paused"]),
        x=finite,
        y=finite,
        theta=finite,
        speed=finite,
        beta=four,
        phidot=four,
        torque=four,
        kd=finite,
        p_i=finite,
        gps_ok=st.booleans(),
        position_sigma=st.floats(0, 10),
    ),
    st.builds(Heartbeat, t=finite, mode=st.just("idle"), uptime_s=st.floats(0, 1e6)),
    st.builds(Event, t=finite, kind=st.text(min_size=1, max_size=10), detail=st.text(max_size=30)),
    st.builds(
        PhotoChunk,
        sha256=st.just(sha),
        index=st.integers(0, 10),
        count=st.integers(1, 11),
        data_b64=st.just(base64.b64encode(data).decode()),
        sample_id=st.none() | st.text(max_size=8),
    ),
    st.builds(PhotoAck, sha256=st.just(sha), index=st.integers(0, 10), complete=st.booleans()),
    st.builds(MissionRequest, mission_id=st.text(min_size=1, max_size=64)),
    st.builds(
        MissionReply,
        mission_id=st.text(max_size=64),
        mission=st.none() | st.just(_a_mission()),
        error=st.none() | st.text(max_size=30),
    ),
)


@given(MESSAGES)
def test_messages_round_trip(msg):
    back = decode(encode(msg))
    assert back == msg and type(back) is type(msg)
    assert decode(encode(msg), expect=type(msg)) == msg


def test_decode_refuses_the_wrong_type():
    with pytest.raises(ProtocolError, match="expected"):
        decode(encode(Heartbeat(t=1.0, mode="idle", uptime_s=2.0)), expect=LegRequest)


def test_keys():
    k = VehicleKeys("farm-1", "av01")
    assert k.key(Topic.LEG_QUERY) == "agbot/farm-1/av01/mission/leg"
    assert VehicleKeys.parse("agbot/farm-1/av01/command/ack") == (
        "farm-1",
        "av01",
        Topic.COMMAND_ACK,
    )
    assert VehicleKeys.any_vehicle("farm-1", Topic.TELEMETRY) == "agbot/farm-1/*/telemetry"
    for bad in ("Farm", "a/b", "*", "", "x" * 64, "-x"):
        with pytest.raises(ValueError):
            VehicleKeys(bad, "av01")
    for key in ("other/farm/av/telemetry", "agbot/farm/av/nothing", "agbot/farm/av"):
        with pytest.raises(ValueError):
            VehicleKeys.parse(key)

"""The mission exchange between an agent and a bridge: on the in-process loopback where the
protocol is the point, over a real Zenoh router on loopback where Zenoh is (a whole mission
and its telemetry, a photo too large for one message, a plan in one large reply)."""

import threading
import time

from protocol.keys import Topic, VehicleKeys
from protocol.messages import Telemetry
from server.bridge import Bridge
from tests.helpers.missions import FARM, mission
from vehicle_agent.link.agent_link import AgentLink
from vehicle_agent.link.mission_client import MissionClient
from vehicle_agent.link.mission_loop import run_mission


def test_a_mission_completes_over_zenoh_and_the_record_equals_the_plan(zenoh_links, tmp_path):
    m = mission(30)
    bridge = Bridge(zenoh_links(), FARM, tmp_path / "base")
    bridge.assign("av01", m)
    link = AgentLink(zenoh_links(), VehicleKeys(FARM, "av01"))
    client = MissionClient.open(m.mission_id, tmp_path / "agent.json")
    driven = []
    assert run_mission(
        link, client, lambda leg: driven.append(leg.seq) or float(leg.seq), max_rounds=10000
    )
    p = bridge.progress("av01")
    assert p is not None and p.finished
    assert driven == list(range(len(m.legs)))
    assert all(p.records[s].served == 1 for s in range(len(m.legs)))
    # telemetry reaches the base
    link.publish(
        Telemetry(
            t=1.0,
            mode="running",
            x=1,
            y=2,
            theta=0.1,
            speed=1.0,
            beta=(0, 0, 0, 0),
            phidot=(0, 0, 0, 0),
            torque=(0, 0, 0, 0),
            kd=20,
            p_i=0,
            gps_ok=True,
            position_sigma=0.01,
        )
    )
    deadline = time.time() + 2
    while "av01" not in bridge.telemetry and time.time() < deadline:
        time.sleep(0.02)
    assert bridge.telemetry["av01"].x == 1


def test_garbage_is_rejected_and_the_bridge_keeps_serving(loopback_links, tmp_path):
    m = mission(30)
    bridge = Bridge(loopback_links(), FARM, tmp_path / "base")
    bridge.assign("av01", m)
    agent_link = loopback_links()
    key = VehicleKeys(FARM, "av01")
    for payload in (
        b"",
        b"garbage",
        b'{"v": 9}',
        b'{"v": 1, "type": "leg_request", "mission_id": ""}',
    ):
        replies = agent_link.query(key.key(Topic.LEG_QUERY), payload, timeout_s=1.0)
        assert replies and replies[0].error  # an error reply, not silence or a crash
    agent_link.put(key.key(Topic.TELEMETRY), b"not telemetry")
    link = AgentLink(agent_link, key)
    client = MissionClient.open(m.mission_id, tmp_path / "agent.json")
    assert run_mission(link, client, lambda leg: 0.0, max_rounds=10000)
    assert bridge.rejected >= 4


def test_the_base_restarting_mid_mission_resumes_from_its_record(loopback_links, tmp_path):
    m = mission(30)
    base_link = loopback_links()
    bridge = Bridge(base_link, FARM, tmp_path / "base")
    bridge.assign("av01", m)
    link = AgentLink(loopback_links(), VehicleKeys(FARM, "av01"), timeout_s=0.5)
    client = MissionClient.open(m.mission_id, tmp_path / "agent.json")
    half = len(m.legs) // 2
    state = {"bridge": bridge, "link": base_link}

    def drive(leg):
        if leg.seq == half:  # the base goes down and comes back while this leg is driven
            state["bridge"].close()
            state["link"].close()
            state["link"] = loopback_links()
            state["bridge"] = Bridge(state["link"], FARM, tmp_path / "base")
            state["bridge"].assign("av01", m)
        return float(leg.seq)

    assert run_mission(link, client, drive, max_rounds=10000)
    p = state["bridge"].progress("av01")
    assert p is not None and p.finished and sorted(p.records) == list(range(len(m.legs)))


def test_two_vehicles_run_two_missions_without_crosstalk(loopback_links, tmp_path):
    m1, m2 = mission(30), mission(45)
    assert m1.mission_id != m2.mission_id
    bridge = Bridge(loopback_links(), FARM, tmp_path / "base")
    bridge.assign("av01", m1)
    bridge.assign("av02", m2)
    results = {}

    def agent(name, m):
        s = loopback_links()
        link = AgentLink(s, VehicleKeys(FARM, name))
        client = MissionClient.open(m.mission_id, tmp_path / f"{name}.json")
        seen = []
        results[name] = (
            run_mission(link, client, lambda leg: seen.append(leg.seq) or 0.0, max_rounds=20000),
            seen,
        )
        s.close()

    threads = [
        threading.Thread(target=agent, args=("av01", m1)),
        threading.Thread(target=agent, args=("av02", m2)),
    ]
    for t in threads:
        t.start()
    for t in threads:
        t.join(60)
    assert results["av01"] == (True, list(range(len(m1.legs))))
    assert results["av02"] == (True, list(range(len(m2.legs))))


def test_a_large_photo_arrives_whole_over_zenoh(zenoh_links, tmp_path):
    import hashlib
    import json as _json

    from protocol.messages import chunks_of

    bridge = Bridge(zenoh_links(), FARM, tmp_path / "base")
    m = mission(30)
    bridge.assign("av01", m)  # a photo must name a mission handed to its vehicle
    link = AgentLink(zenoh_links(), VehicleKeys(FARM, "av01"), timeout_s=2.0)
    photo = _noise_png(1450, 1450)  # over 6 MB: Zenoh would drop it as one message
    assert len(photo) > 6_000_000
    chunks = chunks_of(
        photo,
        sample_id="s0003-00002",
        mission_id=m.mission_id,
        seq=12,
        x=1.5,
        y=-2.0,
        theta=0.1,
        t=33.0,
    )
    assert len(chunks) == 25
    assert link.upload_photo(chunks)
    sha = hashlib.sha256(photo).hexdigest()
    assert bridge.photos.path(sha).read_bytes() == photo
    meta = _json.loads(bridge.photos.meta_path(sha).read_text())
    assert meta["sample_id"] == "s0003-00002" and meta["bytes"] == len(photo)
    assert link.upload_photo(chunks[:1])  # a repeat after a lost ack is acknowledged at once


def test_photo_store_refuses_bad_chunks_and_checks_the_hash(tmp_path):
    from protocol.messages import chunks_of
    from server.photos import PhotoStore

    store = PhotoStore(tmp_path)
    chunks = chunks_of(_noise_png(450, 450))
    assert len(chunks) > 2
    tampered = chunks[-1].model_copy(update={"data_b64": chunks[0].data_b64})
    for c in chunks[:-1]:
        assert not store.on_chunk(c).complete
    ack = store.on_chunk(tampered)
    assert not ack.complete and "mismatch" in (ack.error or "")
    for c in chunks:  # sent again whole, in another order
        ack = store.on_chunk(c)
    assert ack.complete and store.has(chunks[0].sha256)
    # whole and hashing right, but not a photo: refused, never stored
    junk = chunks_of(b"x" * 600_000)
    acks = [store.on_chunk(c) for c in junk]
    assert not acks[-1].complete and acks[-1].error == "not a JPEG or PNG image"
    assert not store.has(junk[0].sha256)


def _noise_png(w: int, h: int) -> bytes:
    """A PNG of random pixels: it does not compress, so its size is about 3 w h bytes."""
    import io

    import numpy as np
    from PIL import Image

    px = np.random.default_rng(0).integers(0, 256, (h, w, 3), dtype=np.uint8)
    buf = io.BytesIO()
    Image.fromarray(px).save(buf, format="PNG", compress_level=1)
    return buf.getvalue()


def test_the_whole_plan_of_a_large_field_comes_over_zenoh(zenoh_links, tmp_path):
    """A vehicle without the plan's file asks the base for it: nl_field_188's 350 legs,
    about 200 kB of JSON in one reply; only the vehicle's own mission is given."""
    from pathlib import Path

    from planner import plan_mission, read_field
    from protocol.plan import CropSpec

    fields = Path(__file__).resolve().parents[1] / "data" / "fields"
    big = plan_mission(
        read_field(fields / "nl_field_188.wkt"),
        CropSpec(row_spacing=0.5, sowing_direction_deg=0.0),
    ).mission
    assert len(big.model_dump_json()) > 150_000
    bridge = Bridge(zenoh_links(), FARM, tmp_path / "base")
    bridge.assign("av01", big)
    agent_link = zenoh_links()
    link = AgentLink(agent_link, VehicleKeys(FARM, "av01"))
    reply = link.fetch_mission(big.mission_id)
    assert reply is not None and reply.mission == big
    other = link.fetch_mission("0" * 64)
    assert other is not None and other.mission is None and "not this one" in (other.error or "")
    stranger = AgentLink(agent_link, VehicleKeys(FARM, "av02"), timeout_s=0.5)
    assert stranger.fetch_mission(big.mission_id, timeout_s=1.0) is None  # no mission: an error

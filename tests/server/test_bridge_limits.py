"""The bridge keeps each vehicle to its own missions and bounds what it holds for it: on
loopback links and a real Zenoh router, as the agent's own link sends."""

from __future__ import annotations

import hashlib
import time
from collections.abc import Callable

import pytest

from planner.field import local_polygon
from planner.mission import plan_mission
from protocol.keys import Topic, VehicleKeys
from protocol.messages import (
    MAX_EVENT_DETAIL,
    Event,
    PhotoAck,
    PhotoChunk,
    chunks_of,
    decode,
    encode,
)
from protocol.mission import Mission
from protocol.plan import CropSpec, SamplingSpec
from server.bridge import Bridge
from server.photos import PhotoLimits
from tests.helpers.photos import soil_photo
from transport import Link
from vehicle_agent.link.agent_link import AgentLink

FARM = "farm"


def _mission(width: float) -> Mission:
    return plan_mission(
        local_polygon([(0, 0), (width, 0), (width, 20), (0, 20)]),
        CropSpec(row_spacing=1.0, sowing_direction_deg=90.0, headland_m=4.0),
        sampling=SamplingSpec(spacing_m=8.0, every_lanes=3),
    ).mission


def _send(link: Link, vehicle: str, chunk: PhotoChunk) -> PhotoAck:
    replies = link.query(VehicleKeys(FARM, vehicle).key(Topic.PHOTO), encode(chunk), timeout_s=5.0)
    ack = decode(replies[-1].payload, expect=PhotoAck)
    assert isinstance(ack, PhotoAck)
    return ack


@pytest.mark.parametrize("links", ["loopback_links", "zenoh_links"])
def test_a_vehicle_cannot_put_a_photo_into_another_vehicles_mission(
    links: str, request: pytest.FixtureRequest, tmp_path: object
) -> None:
    open_link: Callable[[], Link] = request.getfixturevalue(links)
    bridge = Bridge(open_link(), FARM, tmp_path / "base")  # type: ignore[operator]
    m1, m2 = _mission(30), _mission(24)
    bridge.assign("av01", m1)
    bridge.assign("av02", m2)
    photo = soil_photo(seed=1)
    sha = hashlib.sha256(photo).hexdigest()
    av02 = AgentLink(open_link(), VehicleKeys(FARM, "av02"), timeout_s=2.0)
    foreign = chunks_of(photo, sample_id="s0001-00000", mission_id=m1.mission_id)
    assert not av02.upload_photo(foreign, attempts=2)
    assert not bridge.photos.has(sha)
    assert bridge.rejections["photo_foreign_mission"] >= 1
    # its own mission's photo is taken
    own = chunks_of(photo, sample_id="s0001-00000", mission_id=m2.mission_id)
    assert av02.upload_photo(own)
    meta = bridge.photos.meta(sha)
    assert meta is not None and meta["mission_id"] == m2.mission_id
    assert meta["vehicle"] == "av02"


def _first_chunks(n: int, *, mission_id: str, seed0: int = 0) -> list[PhotoChunk]:
    """The first chunk of `n` photos of two chunks each (PNG noise over 256 kB)."""
    import io

    import numpy as np
    from PIL import Image

    out = []
    for k in range(n):
        rng = np.random.default_rng(seed0 + k)
        buf = io.BytesIO()
        Image.fromarray(rng.integers(0, 255, (300, 400, 3), dtype=np.uint8)).save(buf, "PNG")
        chunks = chunks_of(buf.getvalue(), mission_id=mission_id)
        assert len(chunks) >= 2
        out.append(chunks[0])
    return out


def test_half_sent_photos_are_capped_per_vehicle_and_expire(
    loopback_links: Callable[[], Link], tmp_path: object
) -> None:
    limits = PhotoLimits(partials=2, partial_bytes=4 * 1024 * 1024, partial_s=0.5)
    bridge = Bridge(loopback_links(), FARM, tmp_path / "base", photo_limits=limits)  # type: ignore[operator]
    m1, m2 = _mission(30), _mission(24)
    bridge.assign("av01", m1)
    bridge.assign("av02", m2)
    link = loopback_links()
    first = _first_chunks(3, mission_id=m1.mission_id)
    assert [_send(link, "av01", c).error for c in first[:2]] == [None, None]
    third = _send(link, "av01", first[2])
    assert third.error is not None and "half sent" in third.error
    # another vehicle has its own room
    assert _send(link, "av02", _first_chunks(1, mission_id=m2.mission_id, seed0=9)[0]).error is None
    assert bridge.photos.partials() == {"av01": 2, "av02": 1}
    # a photo of more chunks than its bytes allow is refused at its first chunk
    big = first[0].model_copy(update={"count": 17, "sha256": "0" * 64, "mission_id": m2.mission_id})
    assert "17 chunks" in (_send(link, "av02", big).error or "")
    time.sleep(0.6)  # past partial_s: the half-sent ones are dropped at the next chunk
    assert _send(link, "av01", first[2]).error is None
    assert bridge.photos.partials() == {"av01": 1}
    assert bridge.photos.expired == 3  # av01's two, av02's one


def test_event_details_are_cut_and_huge_messages_dropped(
    loopback_links: Callable[[], Link], tmp_path: object
) -> None:
    bridge = Bridge(loopback_links(), FARM, tmp_path / "base")  # type: ignore[operator]
    link = loopback_links()
    key = VehicleKeys(FARM, "av02").key(Topic.EVENT)
    link.put(key, encode(Event(t=1.0, kind="fault", detail="x" * 100_000)))
    link.put(key, encode(Event(t=2.0, kind="fault", detail="y" * (1024 * 1024))))
    link.put(key, encode(Event(t=3.0, kind="ok", detail="fine")))
    deadline = time.monotonic() + 5.0
    while len(bridge.events["av02"]) < 2 and time.monotonic() < deadline:
        time.sleep(0.01)
    kept = list(bridge.events["av02"])
    assert [e.t for e in kept] == [1.0, 3.0]
    assert len(kept[0].detail) <= MAX_EVENT_DETAIL + 3 and kept[0].detail.startswith("xxx")
    assert bridge.rejections["too_large"] == 1 and bridge.rejections["event_detail_cut"] == 1

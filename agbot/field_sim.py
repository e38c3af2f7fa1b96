"""`agbot field-sim`'s wiring: the vehicle's harness (`vehicle_agent.sim.harness`) against the
base station's real bridge, which it restarts when a fault says so."""

from __future__ import annotations

import functools
import shutil
from pathlib import Path

from protocol.messages import CommandName
from protocol.mission import Mission
from protocol.transport import ZenohEndpoints
from server.bridge import Bridge
from transport import ZenohLink
from vehicle_agent.sim import harness
from vehicle_agent.sim.harness import FARM, VEHICLE, BaseRecord, StoredPhoto


class BridgeBase:
    """The base station's side (`harness.BaseStation`): a session and the bridge on a
    persistent store, assigning `mission` to the harness's vehicle; restarted, it is closed
    and opened again on the same store."""

    def __init__(self, endpoints: ZenohEndpoints, store: Path, mission: Mission) -> None:
        self.endpoints, self.store, self.mission = endpoints, store, mission
        self.restarts = 0
        self._open()

    def _open(self) -> None:
        self.session = ZenohLink(self.endpoints)
        self.bridge = Bridge(self.session, FARM, self.store)
        self.bridge.assign(VEHICLE, self.mission)

    def restart(self) -> None:
        self.close()
        self._open()
        self.restarts += 1

    def last_heartbeat_t(self) -> float | None:
        hb = self.bridge.heartbeats.get(VEHICLE)
        return hb.t if hb is not None else None

    def command(self, name: CommandName) -> int:
        return self.bridge.command(VEHICLE, name).command_id

    def events_received(self) -> int:
        return len(self.bridge.events[VEHICLE])

    def record(self, photos_to: Path) -> BaseRecord:
        progress = self.bridge.progress(VEHICLE)
        assert progress is not None  # assigned when the base opened
        legs = sorted(progress.records.values(), key=lambda r: r.seq)
        photos = self._copy_photos(photos_to)
        return BaseRecord(
            legs=legs, finished=progress.finished, events=self.events_received(), photos=photos
        )

    def _copy_photos(self, dest: Path) -> list[StoredPhoto]:
        """The photos the base stored, with their metadata, copied out as <sample_id>.png."""
        dest.mkdir(parents=True, exist_ok=True)
        rows = []
        for meta in self.bridge.photos.all():
            sha = meta["sha256"]
            shutil.copyfile(self.bridge.photos.path(sha), dest / f"{meta['sample_id']}.png")
            rows.append(
                StoredPhoto(
                    sample_id=meta["sample_id"], seq=meta["seq"], t=meta["t"], x=meta["x"],
                    y=meta["y"], sha256=sha, bytes=meta["bytes"],
                )
            )  # fmt: skip
        rows.sort(key=lambda r: (r.seq, r.sample_id))
        return rows

    def close(self) -> None:
        self.bridge.close()
        self.session.close()


run_field_sim = functools.partial(harness.run_field_sim, open_base=BridgeBase)
"""`harness.run_field_sim` against the server's bridge: what `agbot field-sim` runs."""

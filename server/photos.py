"""Photos arriving in chunks: assembled, checked against their sha256, stored by content.

Chunks may arrive more than once or out of order (the agent retries until acknowledged); a
photo is stored once, atomically, when all its chunks are in, its bytes hash to its name and
they are a JPEG or PNG. The bytes and a metadata sidecar are written first, then the
`on_stored` hooks are told (the server records the photo in its database): a crash between
the two loses nothing, since the server records every sidecar it does not know yet when it
starts.

Half-sent photos are held in memory within `PhotoLimits`: so many per vehicle, so many bytes
per vehicle, dropped after a while; a photo of more pixels than the base decodes is refused
from its header. Files are 0600, directories 0700.
"""

from __future__ import annotations

import base64
import hashlib
import json
import logging
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from protocol.messages import MAX_PHOTO_CHUNK, PhotoAck, PhotoChunk, chunks_of, image_kind
from server.analysis import MAX_PIXELS, check_pixels
from server.files import private_dir, write_private
from transport import Callbacks, Handle

log = logging.getLogger(__name__)

__all__ = ["PhotoStore", "chunks_of"]


@dataclass(frozen=True, kw_only=True)
class PhotoLimits:
    """What one vehicle may hold half sent, and the largest photo decoded."""

    partials: int = 8  # photos at once
    partial_bytes: int = 32 * 1024 * 1024  # their chunks together
    partial_s: float = 300.0  # a photo not finished this long after its first chunk is dropped
    max_pixels: int = MAX_PIXELS


@dataclass
class _Partial:
    count: int
    vehicle: str | None
    started: float  # monotonic
    chunks: dict[int, bytes] = field(default_factory=dict)
    meta: dict[str, Any] = field(default_factory=dict)
    size: int = 0

    def add(self, index: int, data: bytes) -> None:
        self.size += len(data) - len(self.chunks.get(index, b""))
        self.chunks[index] = data


class PhotoStore:
    def __init__(self, root: str | Path, *, limits: PhotoLimits | None = None) -> None:
        self.root = Path(root)
        self.limits = limits or PhotoLimits()
        self._stored: Callbacks[[dict[str, Any]]] = Callbacks()
        self._partial: dict[str, _Partial] = {}
        self._lock = threading.Lock()
        self.expired = 0  # half-sent photos dropped, for the health figures

    def on_stored(self, hook: Callable[[dict[str, Any]], None]) -> Handle:
        """Call `hook(meta)` once each photo is on disk, with its metadata and sha256, until
        the handle is removed (a hook that raises is logged: the photo stays stored)."""
        return self._stored.add(hook)

    def path(self, sha256: str) -> Path:
        return self.root / sha256[:2] / f"{sha256}.bin"

    def meta_path(self, sha256: str) -> Path:
        return self.root / sha256[:2] / f"{sha256}.json"

    def has(self, sha256: str) -> bool:
        return self.path(sha256).exists()

    def on_chunk(self, c: PhotoChunk, *, vehicle: str | None = None) -> PhotoAck:
        if self.has(c.sha256):  # already stored: a repeat after a lost ack
            return PhotoAck(sha256=c.sha256, index=c.index, complete=True)
        try:
            data = base64.b64decode(c.data_b64, validate=True)
        except ValueError:
            return PhotoAck(
                sha256=c.sha256, index=c.index, complete=False, error="chunk is not base64"
            )
        if len(data) > MAX_PHOTO_CHUNK or c.index >= c.count:
            return PhotoAck(
                sha256=c.sha256, index=c.index, complete=False, error="bad chunk size or index"
            )
        with self._lock:
            self._expire(time.monotonic())
            part = self._partial.get(c.sha256)
            if part is None:
                refused = self._room(vehicle, c.count)
                if refused is not None:
                    return PhotoAck(sha256=c.sha256, index=c.index, complete=False, error=refused)
                part = self._partial[c.sha256] = _Partial(c.count, vehicle, time.monotonic())
            if part.vehicle != vehicle:
                return PhotoAck(
                    sha256=c.sha256, index=c.index, complete=False,
                    error="another vehicle is sending this photo",
                )  # fmt: skip
            if part.count != c.count:
                return PhotoAck(
                    sha256=c.sha256, index=c.index, complete=False, error="chunk count changed"
                )
            grown = len(data) - len(part.chunks.get(c.index, b""))
            if self._held(vehicle) + grown > self.limits.partial_bytes:
                return PhotoAck(
                    sha256=c.sha256, index=c.index, complete=False,
                    error="too many bytes half sent: finish a photo first",
                )  # fmt: skip
            part.add(c.index, data)
            if c.index == 0:
                part.meta = {
                    k: v
                    for k, v in c.model_dump().items()
                    if k
                    in (
                        "sample_id",
                        "mission_id",
                        "seq",
                        "x",
                        "y",
                        "theta",
                        "t",
                        "bytes",
                        "content_type",
                    )
                }
                part.meta["vehicle"] = vehicle
            if len(part.chunks) < part.count:
                return PhotoAck(sha256=c.sha256, index=c.index, complete=False)
            blob = b"".join(part.chunks[i] for i in range(part.count))
            del self._partial[c.sha256]
        if hashlib.sha256(blob).hexdigest() != c.sha256:
            return PhotoAck(
                sha256=c.sha256,
                index=c.index,
                complete=False,
                error="sha256 mismatch: send it again",
            )
        kind = image_kind(blob)
        if kind is None:
            # the agent's camera drivers check this too: these bytes will never be a photo
            return PhotoAck(
                sha256=c.sha256, index=c.index, complete=False, error="not a JPEG or PNG image"
            )
        try:
            check_pixels(blob, self.limits.max_pixels)
        except ValueError as e:
            return PhotoAck(sha256=c.sha256, index=c.index, complete=False, error=str(e))
        meta = {**part.meta, "bytes": len(blob), "content_type": f"image/{kind}"}
        self.store(blob, meta)
        return PhotoAck(sha256=c.sha256, index=c.index, complete=True)

    def _held(self, vehicle: str | None) -> int:
        return sum(p.size for p in self._partial.values() if p.vehicle == vehicle)

    def _room(self, vehicle: str | None, count: int) -> str | None:
        """Why `vehicle` may not start another photo of `count` chunks, or None."""
        mine = sum(1 for p in self._partial.values() if p.vehicle == vehicle)
        if mine >= self.limits.partials:
            return f"{mine} photos half sent: finish one first"
        if count * MAX_PHOTO_CHUNK > self.limits.partial_bytes:
            return f"{count} chunks: over the {self.limits.partial_bytes} bytes a photo may have"
        return None

    def _expire(self, now: float) -> None:
        """Drop half-sent photos older than the limits' `partial_s` (under the lock)."""
        old = [k for k, p in self._partial.items() if now - p.started > self.limits.partial_s]
        for k in old:
            del self._partial[k]
        self.expired += len(old)

    def partials(self) -> dict[str, int]:
        """Half-sent photos per vehicle (vehicle "" for none)."""
        with self._lock:
            out: dict[str, int] = {}
            for p in self._partial.values():
                out[p.vehicle or ""] = out.get(p.vehicle or "", 0) + 1
            return out

    def remove(self, sha256: str) -> None:
        """Forget a stored photo: its sidecar first (then it is no longer listed), its bytes."""
        self.meta_path(sha256).unlink(missing_ok=True)
        self.path(sha256).unlink(missing_ok=True)

    def store(self, blob: bytes, meta: dict[str, Any], *, notify: bool = True) -> str:
        """Write a whole photo and its metadata (atomically, the bytes first) and tell
        the `on_stored` hooks (unless not `notify`); its sha256."""
        sha = hashlib.sha256(blob).hexdigest()
        self._write(self.path(sha), blob)
        self._write(self.meta_path(sha), json.dumps(meta).encode())
        for hook in self._stored if notify else ():
            try:
                hook({**meta, "sha256": sha})
            except Exception:  # recorded from its sidecar when the server starts again
                log.exception("photo %s stored, but not recorded", sha[:12])
        return sha

    def all(self) -> list[dict[str, Any]]:
        """The metadata of every stored photo (from the sidecars)."""
        out = []
        for p in self.root.glob("*/*.json"):
            m = self.meta(p.stem)
            if m is not None and self.has(p.stem):
                out.append(m)
        return out

    def meta(self, sha256: str) -> dict[str, Any] | None:
        """A stored photo's metadata (sample, mission, leg, pose, time, size), or None."""
        try:
            meta: dict[str, Any] = json.loads(self.meta_path(sha256).read_text())
        except (OSError, ValueError):
            return None
        return {**meta, "sha256": sha256}

    @staticmethod
    def _write(path: Path, data: bytes) -> None:
        private_dir(path.parent)
        write_private(path, data)

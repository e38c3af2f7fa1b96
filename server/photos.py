"""Photos arriving in chunks: assembled, checked against their sha256, stored by content.

Chunks may arrive more than once or out of order (the agent retries until acknowledged); a
photo is stored once, atomically, when all its chunks are in, its bytes hash to its name and
they are a JPEG or PNG. The bytes and a metadata sidecar are written first, then the
`on_stored` hooks are told (the server records the photo in its database): a crash between
the two loses nothing, since the server records every sidecar it does not know yet when it
starts.
"""

from __future__ import annotations

import base64
import hashlib
import json
import logging
import os
import tempfile
import threading
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from protocol.messages import MAX_PHOTO_CHUNK, PhotoAck, PhotoChunk, chunks_of, image_kind
from transport import Callbacks, Handle

log = logging.getLogger(__name__)

__all__ = ["PhotoStore", "chunks_of"]


@dataclass
class _Partial:
    count: int
    chunks: dict[int, bytes] = field(default_factory=dict)
    meta: dict[str, Any] = field(default_factory=dict)


class PhotoStore:
    def __init__(self, root: str | Path) -> None:
        self.root = Path(root)
        self._stored: Callbacks[[dict[str, Any]]] = Callbacks()
        self._partial: dict[str, _Partial] = {}
        self._lock = threading.Lock()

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
            part = self._partial.setdefault(c.sha256, _Partial(c.count))
            if part.count != c.count:
                return PhotoAck(
                    sha256=c.sha256, index=c.index, complete=False, error="chunk count changed"
                )
            part.chunks[c.index] = data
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
        meta = {**part.meta, "bytes": len(blob), "content_type": f"image/{kind}"}
        self.store(blob, meta)
        return PhotoAck(sha256=c.sha256, index=c.index, complete=True)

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
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(dir=path.parent, suffix=".tmp")
        with os.fdopen(fd, "wb") as f:
            f.write(data)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)

"""Camera drivers for the real vehicle: what triggers the sample camera and returns its image.

Two ways a field camera is commonly reached, both behind `Camera.capture()`:

- `HttpSnapshotCamera`: an IP or industrial camera that answers an HTTP GET on a snapshot URL
  with a JPEG or PNG (most have one; a Raspberry Pi camera behind a small web server too).
- `CommandCamera`: an external capture program that writes the image to a file, e.g.
  `gphoto2 --capture-image-and-download --filename {out}` for a tethered DSLR,
  `libcamera-still -n -o {out}`, or `fswebcam -r 1920x1080 {out}`; `{out}` is replaced by a
  temporary path.

Either way the bytes must be a JPEG or PNG (checked by their signature), or `CameraError`
says what came instead; the agent logs it and tries again, the vehicle waiting at the sample.
"""

from __future__ import annotations

import shlex
import subprocess
import tempfile
import urllib.error
import urllib.request
from pathlib import Path
from typing import Protocol

from protocol.messages import image_kind


class CameraError(RuntimeError):
    """The camera gave no image (the message says why)."""


def _checked(data: bytes, source: str) -> bytes:
    if image_kind(data) is None:
        head = data[:16]
        raise CameraError(f"{source} gave {len(data)} bytes that are not a JPEG or PNG: {head!r}")
    return data


class Camera(Protocol):
    def capture(self) -> bytes:
        """Take a picture now; its JPEG or PNG bytes. Raises CameraError."""
        ...


class HttpSnapshotCamera:
    def __init__(self, url: str, *, timeout_s: float = 10.0, max_bytes: int = 50_000_000) -> None:
        if not url.startswith(("http://", "https://")):
            raise ValueError(f"camera URL {url!r}: must be http:// or https://")
        self.url = url
        self.timeout_s = timeout_s
        self.max_bytes = max_bytes

    def capture(self) -> bytes:
        try:
            with urllib.request.urlopen(self.url, timeout=self.timeout_s) as r:
                data: bytes = r.read(self.max_bytes + 1)
        except urllib.error.HTTPError as e:
            raise CameraError(f"{self.url}: HTTP {e.code} {e.reason}") from None
        except (urllib.error.URLError, TimeoutError, OSError) as e:
            raise CameraError(f"{self.url}: {getattr(e, 'reason', e)}") from None
        if len(data) > self.max_bytes:
            raise CameraError(f"{self.url}: more than {self.max_bytes} bytes")
        return _checked(data, self.url)


class CommandCamera:
    def __init__(self, command: str | list[str], *, timeout_s: float = 30.0) -> None:
        """`command`: the program and its arguments (a string is split as a shell would,
        without running a shell); one argument must contain `{out}`."""
        argv = shlex.split(command) if isinstance(command, str) else list(command)
        if not argv or not any("{out}" in a for a in argv):
            raise ValueError(f"camera command {command!r}: it must name {{out}}, the image file")
        self.argv = argv
        self.timeout_s = timeout_s

    def capture(self) -> bytes:
        with tempfile.TemporaryDirectory(prefix="agbot-camera-") as tmp:
            out = Path(tmp) / "photo"
            argv = [a.replace("{out}", str(out)) for a in self.argv]
            try:
                done = subprocess.run(
                    argv, capture_output=True, timeout=self.timeout_s, check=False
                )
            except FileNotFoundError:
                raise CameraError(f"camera command {argv[0]!r} not found") from None
            except subprocess.TimeoutExpired:
                raise CameraError(f"camera command timed out after {self.timeout_s:g} s") from None
            if done.returncode != 0:
                err = done.stderr.decode("utf-8", "replace").strip().splitlines()
                raise CameraError(
                    f"camera command exited {done.returncode}: {err[-1] if err else ''}"
                )
            if not out.exists():
                raise CameraError(f"camera command wrote no image to {out}")
            return _checked(out.read_bytes(), f"camera command {argv[0]!r}")

"""The hardware platform's camera drivers against a real HTTP server and real processes."""

from __future__ import annotations

import io
import sys
import threading
from collections.abc import Iterator
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from pathlib import Path
from typing import ClassVar

import numpy as np
import pytest
from PIL import Image

from protocol.messages import image_kind
from vehicle_agent.platforms.camera import (
    CameraError,
    CommandCamera,
    HttpSnapshotCamera,
)


def jpeg(seed: int = 0) -> bytes:
    rng = np.random.default_rng(seed)
    img = Image.fromarray(rng.integers(0, 255, (48, 64, 3), dtype=np.uint8))
    buf = io.BytesIO()
    img.save(buf, format="JPEG")
    return buf.getvalue()


class _Snap(BaseHTTPRequestHandler):
    served: ClassVar[list[str]] = []

    def do_GET(self) -> None:
        self.served.append(self.path)
        if self.path == "/snapshot.jpg":
            body, code, kind = jpeg(len(self.served)), 200, "image/jpeg"
        elif self.path == "/login":
            body, code, kind = b"<html>please log in</html>", 200, "text/html"
        else:
            body, code, kind = b"no such camera", 404, "text/plain"
        self.send_response(code)
        self.send_header("Content-Type", kind)
        self.send_header("Content-Length", str(len(body)))
        self.end_headers()
        self.wfile.write(body)

    def log_message(self, *args: object) -> None:
        pass


@pytest.fixture
def camera_server() -> Iterator[str]:
    srv = ThreadingHTTPServer(("127.0.0.1", 0), _Snap)
    th = threading.Thread(target=srv.serve_forever, daemon=True)
    th.start()
    yield f"http://127.0.0.1:{srv.server_address[1]}"
    srv.shutdown()
    srv.server_close()


def test_an_http_snapshot_is_a_fresh_jpeg_each_time(camera_server: str) -> None:
    cam = HttpSnapshotCamera(camera_server + "/snapshot.jpg")
    a, b = cam.capture(), cam.capture()
    assert image_kind(a) == image_kind(b) == "jpeg" and a != b
    assert Image.open(io.BytesIO(a)).size == (64, 48)


def test_an_http_camera_that_answers_no_image_says_so(camera_server: str) -> None:
    with pytest.raises(CameraError, match="HTTP 404"):
        HttpSnapshotCamera(camera_server + "/nope").capture()
    with pytest.raises(CameraError, match="not a JPEG or PNG: b'<html>"):
        HttpSnapshotCamera(camera_server + "/login").capture()
    with pytest.raises(CameraError, match=r"refused|Connection"):
        HttpSnapshotCamera("http://127.0.0.1:9/snap.jpg", timeout_s=2).capture()
    with pytest.raises(ValueError, match="http"):
        HttpSnapshotCamera("file:///etc/passwd")


def _script(tmp: Path, body: str) -> list[str]:
    p = tmp / "capture.py"
    p.write_text(body)
    return [sys.executable, str(p), "{out}"]


def test_a_capture_command_writes_the_image(tmp_path: Path) -> None:
    src = tmp_path / "frame.jpg"
    src.write_bytes(jpeg(3))
    cam = CommandCamera(
        _script(tmp_path, f"import shutil, sys\nshutil.copy({str(src)!r}, sys.argv[1])\n")
    )
    assert cam.capture() == src.read_bytes()


def test_a_failing_capture_command_says_why(tmp_path: Path) -> None:
    fail = _script(tmp_path, "import sys\nprint('no camera on usb', file=sys.stderr)\nsys.exit(3)")
    with pytest.raises(CameraError, match="exited 3: no camera on usb"):
        CommandCamera(fail).capture()
    (tmp_path / "quiet.py").write_text("pass\n")
    with pytest.raises(CameraError, match="wrote no image"):
        CommandCamera([sys.executable, str(tmp_path / "quiet.py"), "{out}"]).capture()
    (tmp_path / "slow.py").write_text("import time\ntime.sleep(30)\n")
    with pytest.raises(CameraError, match="timed out"):
        CommandCamera([sys.executable, str(tmp_path / "slow.py"), "{out}"], timeout_s=0.5).capture()
    with pytest.raises(CameraError, match="not found"):
        CommandCamera("no-such-capture-program {out}").capture()
    with pytest.raises(ValueError, match="out"):
        CommandCamera("fswebcam photo.jpg")

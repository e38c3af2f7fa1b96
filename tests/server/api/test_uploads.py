"""A body without Content-Length is counted as it comes: a chunked 2 GB upload to a real
server (uvicorn, on a socket) is refused with 413 soon after the limit, not read to its end."""

from __future__ import annotations

import select
import socket
import threading
import time
from collections.abc import Callable, Iterator

import pytest
import uvicorn

from server.app import create_app
from server.core.config import Settings
from tests.helpers.api import ADMIN_TOKEN
from vehicle_agent.sim.harness import free_port

LIMIT_MB = 4


@pytest.fixture
def served(settings_for: Callable[..., Settings]) -> Iterator[int]:
    """The base station under uvicorn on a free port (its limit LIMIT_MB)."""
    port = free_port()
    app = create_app(settings_for(max_upload_mb=LIMIT_MB))
    server = uvicorn.Server(uvicorn.Config(app, host="127.0.0.1", port=port, log_level="error"))
    thread = threading.Thread(target=server.run, daemon=True)
    thread.start()
    deadline = time.monotonic() + 30
    while not server.started:
        assert time.monotonic() < deadline and thread.is_alive(), "uvicorn did not start"
        time.sleep(0.05)
    yield port
    server.should_exit = True
    thread.join(30)


def _stream(port: int, *, total: int) -> tuple[int, bytes]:
    """POST a chunked multipart body of up to `total` bytes until the server answers: (the
    bytes sent, the answer's first bytes)."""
    sock = socket.create_connection(("127.0.0.1", port), timeout=10)
    head = (
        "POST /api/v1/fields/import HTTP/1.1\r\nHost: x\r\n"
        f"Authorization: Bearer {ADMIN_TOKEN}\r\n"
        "Content-Type: multipart/form-data; boundary=b\r\nTransfer-Encoding: chunked\r\n\r\n"
    ).encode()
    part = b'--b\r\nContent-Disposition: form-data; name="file"; filename="f.json"\r\n\r\n'
    block = b"x" * (1024 * 1024)
    chunk = f"{len(block):x}\r\n".encode() + block + b"\r\n"
    sock.sendall(head + f"{len(part):x}\r\n".encode() + part + b"\r\n")
    sock.setblocking(False)
    sent, pending = 0, memoryview(chunk)
    deadline = time.monotonic() + 120
    while sent < total and time.monotonic() < deadline:
        readable, writable, _ = select.select([sock], [sock], [], 1.0)
        if readable:
            break
        if writable:
            try:
                n = sock.send(pending)
            except (BrokenPipeError, ConnectionResetError):
                break
            sent += n
            pending = pending[n:] or memoryview(chunk)
    sock.setblocking(True)
    sock.settimeout(10)
    answer = b""
    try:
        while len(answer) < 4096 and (got := sock.recv(4096)):
            answer += got
    except (ConnectionResetError, TimeoutError):
        pass
    sock.close()
    return sent, answer


def test_a_chunked_2_gb_upload_is_refused_after_the_limit(served: int) -> None:
    sent, answer = _stream(served, total=2 * 1024**3)
    assert answer.startswith(b"HTTP/1.1 413"), answer[:200]
    assert b"upload limit" in answer
    # the limit plus what the socket buffers held: nowhere near the 2 GB offered
    assert sent < 20 * LIMIT_MB * 1024 * 1024, sent

"""The vehicle's hardware, simulated, as its own process (`agbot fake-vehicle`).

Four wheel controllers on a CAN bus (`FakeVehicle` over the plant), the GPS receiver and the
compass with its tilt sensor as NMEA on a TCP port (what `agbot agent --nmea-port
socket://HOST:PORT` reads, as from a serial-to-network adapter), and the sample camera as an
HTTP snapshot URL rendering the synthetic ground under the vehicle's true pose. With
python-can's `udp_multicast` interface the agent's platform and this process share a bus
across processes on one machine, as `socketcan` does on a vehicle.

It prints one JSON line when it is ready ({"nmea": URL, "camera": URL}), runs until SIGTERM
or SIGINT, and then writes its true trajectory (t, x, y, theta, beta1..4) to `--trace`.
"""

from __future__ import annotations

import csv
import json
import math
import signal
import socket
import threading
from dataclasses import dataclass
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from pathlib import Path
from typing import Any

from geo import Projector
from protocol.geometry import Pose2D
from protocol.mission import Mission
from vehicle_agent.platforms.fake_wheels import FakeVehicle
from vehicle_agent.platforms.sim import world_for
from vehicle_agent.sim.camera import CameraModel, World, png_bytes, render


class LineServer:
    """A TCP port that sends what is written to every client connected (NMEA's fan-out)."""

    def __init__(self, host: str, port: int) -> None:
        self._sock = socket.create_server((host, port))
        self._sock.settimeout(0.2)
        self.address: tuple[str, int] = self._sock.getsockname()[:2]
        self._clients: list[socket.socket] = []
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._accept, daemon=True)
        self._thread.start()

    def _accept(self) -> None:
        while not self._stop.is_set():
            try:
                conn, _ = self._sock.accept()
            except TimeoutError:
                continue
            except OSError:
                return
            conn.setblocking(False)
            with self._lock:
                self._clients.append(conn)

    def write(self, data: bytes) -> None:
        with self._lock:
            for c in list(self._clients):
                try:
                    c.sendall(data)
                except BlockingIOError:
                    pass  # a reader that falls behind loses lines, as on a serial port
                except OSError:
                    self._clients.remove(c)  # gone
                    c.close()

    def close(self) -> None:
        self._stop.set()
        self._sock.close()
        self._thread.join(2.0)
        with self._lock:
            for c in self._clients:
                c.close()
            self._clients.clear()


def camera_server(
    host: str, port: int, fake: FakeVehicle, world: World, camera: CameraModel
) -> ThreadingHTTPServer:
    """GET /snapshot.png: the ground under the fake vehicle's true pose, rendered now."""

    class Snapshot(BaseHTTPRequestHandler):
        def do_GET(self) -> None:
            if self.path.split("?")[0] != "/snapshot.png":
                self.send_error(404, "the camera serves /snapshot.png")
                return
            x, y, theta = fake.pose()
            body = png_bytes(render(world, x, y, theta, camera))
            self.send_response(200)
            self.send_header("Content-Type", "image/png")
            self.send_header("Content-Length", str(len(body)))
            self.end_headers()
            self.wfile.write(body)

        def log_message(self, *args: Any) -> None:
            pass

    srv = ThreadingHTTPServer((host, port), Snapshot)
    threading.Thread(target=srv.serve_forever, daemon=True).start()
    return srv


@dataclass(frozen=True)
class FakeOptions:
    mission: Path
    can_interface: str = "udp_multicast"
    can_channel: str = "239.74.163.2"
    nmea_listen: tuple[str, int] = ("127.0.0.1", 0)
    camera_listen: tuple[str, int] = ("127.0.0.1", 0)
    row_spacing: float = 0.5
    slope_deg: float = 0.0
    downhill_deg: float = 0.0
    seed: int = 0
    trace: Path | None = None


def run_fake_vehicle(opts: FakeOptions, *, stop: threading.Event | None = None) -> None:
    import can

    mission = Mission.model_validate_json(opts.mission.read_text(encoding="utf-8"))
    stop = stop or threading.Event()
    for sig in (signal.SIGTERM, signal.SIGINT):
        signal.signal(sig, lambda *_: stop.set())
    bus = can.Bus(channel=opts.can_channel, interface=opts.can_interface)
    nmea = LineServer(*opts.nmea_listen)
    start = mission.set_off or Pose2D(x=0.0, y=0.0, theta=0.0)
    fake = FakeVehicle(
        bus,
        nmea,
        Projector.from_frame(mission.frame),
        start=start,
        seed=opts.seed,
        slope=(math.radians(opts.slope_deg), math.radians(opts.downhill_deg)),
    )
    world = world_for(
        mission.legs, row_spacing=opts.row_spacing, track=fake.params.track, seed=opts.seed
    )
    cam = camera_server(*opts.camera_listen, fake, world, CameraModel())
    trace: list[tuple[float, ...]] = []
    fake.start()
    host, port = nmea.address
    chost, cport = str(cam.server_address[0]), int(cam.server_address[1])
    urls = {"nmea": f"socket://{host}:{port}", "camera": f"http://{chost}:{cport}/snapshot.png"}
    print(json.dumps(urls), flush=True)
    try:
        while not stop.wait(0.05):
            with fake.lock:
                s = fake.state
                trace.append((fake.t, s.x, s.y, s.theta, *s.beta))
    finally:
        fake.close()
        cam.shutdown()
        cam.server_close()
        nmea.close()
        bus.shutdown()
        if opts.trace is not None:
            with opts.trace.open("w", newline="") as f:
                w = csv.writer(f)
                w.writerow(["t", "x", "y", "theta", "beta1", "beta2", "beta3", "beta4"])
                w.writerows(trace)

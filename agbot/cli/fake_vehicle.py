"""`agbot fake-vehicle`: the vehicle's hardware simulated in a process (CAN wheels, NMEA, a
camera), for `agbot agent --platform hardware` to drive."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import TYPE_CHECKING

from agbot.cli._common import CliError

if TYPE_CHECKING:
    from agbot.cli._common import Subparsers


def add_parser(sub: Subparsers) -> None:
    fv = sub.add_parser(
        "fake-vehicle",
        help="the vehicle's hardware simulated in a process: CAN wheels, NMEA, a camera",
    )
    fv.add_argument("mission", help="the mission.json the agent drives (frame, set-off, rows)")
    fv.add_argument("--can-interface", default="udp_multicast")
    fv.add_argument("--can-channel", default="239.74.163.2")
    fv.add_argument("--nmea-listen", default="127.0.0.1:0", help="HOST:PORT for the NMEA")
    fv.add_argument("--camera-listen", default="127.0.0.1:0", help="HOST:PORT for the camera")
    fv.add_argument("--row-spacing", type=float, default=0.5)
    fv.add_argument("--slope-deg", type=float, default=0.0)
    fv.add_argument("--downhill-deg", type=float, default=0.0, help="counter-clockwise from east")
    fv.add_argument("--seed", type=int, default=0)
    fv.add_argument("--trace", help="write the true trajectory here (CSV) at the end")
    fv.set_defaults(func=run)


def _host_port(value: str, option: str) -> tuple[str, int]:
    host, sep, port = value.rpartition(":")
    if not sep or not host or not port.isdigit() or int(port) > 65535:
        raise CliError(f"{option} {value!r}: expected HOST:PORT")
    return host, int(port)


def run(args: argparse.Namespace) -> int:
    from vehicle_agent.sim.fake_vehicle import FakeOptions, run_fake_vehicle

    mission = Path(args.mission)
    if not mission.is_file():
        raise CliError(f"mission {mission}: no such file")
    if not 0 <= args.slope_deg < 30:
        raise CliError("--slope-deg must be in [0, 30)")
    opts = FakeOptions(
        mission=mission,
        can_interface=args.can_interface,
        can_channel=args.can_channel,
        nmea_listen=_host_port(args.nmea_listen, "--nmea-listen"),
        camera_listen=_host_port(args.camera_listen, "--camera-listen"),
        row_spacing=args.row_spacing,
        slope_deg=args.slope_deg,
        downhill_deg=args.downhill_deg,
        seed=args.seed,
        trace=Path(args.trace) if args.trace else None,
    )
    try:
        run_fake_vehicle(opts)
    except (OSError, ValueError) as e:
        raise CliError(f"fake-vehicle: {e}") from None
    return 0

"""`agbot agent`: the vehicle's agent, a real-time control loop against a base station."""

from __future__ import annotations

import argparse
import os
from pathlib import Path
from typing import TYPE_CHECKING

from agbot.cli._common import CliError, add_params_option, vehicle_params

if TYPE_CHECKING:
    from agbot.cli._common import Subparsers
    from vehicle_agent.bootstrap import AgentOptions


def add_parser(sub: Subparsers) -> None:
    ag = sub.add_parser("agent", help="the vehicle's agent: a real-time loop against a base")
    ag.add_argument("--connect", action="append", metavar="ENDPOINT", help="Zenoh router")
    ag.add_argument(
        "--zenoh-user",
        help="the vehicle's Zenoh user (POST /vehicles gives it); the password from the "
        "environment, AGBOT_ZENOH_PASSWORD, so that it is not in the process list",
    )
    ag.add_argument("--farm", required=True)
    ag.add_argument("--vehicle", required=True)
    ag.add_argument("--data-dir", required=True, help="where the agent persists its progress")
    ag.add_argument("--platform", choices=["sim", "hardware"], default="sim")
    ag.add_argument(
        "--mission",
        "--sim-mission",
        dest="sim_mission",
        help="the plan's mission.json (frame, geofence; the sim's field); without it the "
        "plan comes from the base; the legs always do",
    )
    ag.add_argument("--can-interface", default="socketcan", help="hardware: python-can interface")
    ag.add_argument("--can-channel", default="can0", help="hardware: CAN channel")
    ag.add_argument("--nmea-port", default="/dev/ttyUSB0", help="hardware: GPS/compass serial")
    ag.add_argument("--nmea-baud", type=int, default=115200)
    ag.add_argument(
        "--pps",
        help="hardware: the GPS receiver's PPS device, e.g. /sys/class/pps/pps0/assert (fixes "
        "are timed by its edge; without it, by the system clock)",
    )
    ag.add_argument("--camera-url", help="hardware: the sample camera's HTTP snapshot URL")
    ag.add_argument(
        "--camera-command",
        help="hardware: a capture command writing the image to {out}, e.g. "
        "'gphoto2 --capture-image-and-download --filename {out}'",
    )
    ag.add_argument("--row-spacing", type=float, default=0.5, help="sim: the field's rows [m]")
    ag.add_argument("--hz", type=float, default=50.0, help="control loop rate")
    ag.add_argument(
        "--speed", type=float, default=1.0, help="sim: simulated seconds per wall second"
    )
    ag.add_argument("--seed", type=int, default=0)
    ag.add_argument("--link-timeout", type=float, default=2.0, help="stop after this [s]")
    ag.add_argument("--auto-resume", action="store_true", help="resume when the link is back")
    ag.add_argument("--wait-for-mission", type=float, default=60.0, metavar="S")
    add_params_option(ag)
    ag.add_argument("--viz", action="store_true", help="serve the live 3D view (viser)")
    ag.add_argument("--viz-port", type=int, default=8081)
    ag.add_argument(
        "--viz-host",
        default="127.0.0.1",
        help="the 3D view's address (default loopback: it has no login; 0.0.0.0 for all)",
    )
    ag.add_argument(
        "--keep-serving",
        action="store_true",
        help="after a mission stay connected and wait for the next job (until Ctrl-C)",
    )
    ag.set_defaults(func=run)


def agent_options(args: argparse.Namespace) -> AgentOptions:
    """The agent's options from `agbot agent`'s arguments (CliError naming what is wrong)."""
    from protocol.keys import check_id
    from protocol.transport import ZenohEndpoints
    from vehicle_agent.bootstrap import AgentOptions
    from vehicle_agent.safety import SafetyConfig

    try:
        check_id(args.farm, "--farm")
        check_id(args.vehicle, "--vehicle")
    except ValueError as e:
        raise CliError(str(e)) from None
    if not (0 < args.hz <= 1000) or not (0 < args.speed <= 100):
        raise CliError("--hz must be in (0, 1000] and --speed in (0, 100]")
    if not args.connect:
        raise CliError("--connect ENDPOINT is needed (the base station's Zenoh router)")
    try:
        password = os.environ.get("AGBOT_ZENOH_PASSWORD") if args.zenoh_user else None
        if args.zenoh_user and not password:
            raise CliError("--zenoh-user needs its password in AGBOT_ZENOH_PASSWORD")
        endpoints = ZenohEndpoints(
            mode="client", connect=args.connect, user=args.zenoh_user, password=password
        )
    except ValueError as e:
        raise CliError(f"--connect: {e}") from None
    opts = AgentOptions(
        endpoints=endpoints,
        farm=args.farm,
        vehicle=args.vehicle,
        data_dir=Path(args.data_dir),
        platform=args.platform,
        sim_mission=Path(args.sim_mission) if args.sim_mission else None,
        can_interface=args.can_interface,
        can_channel=args.can_channel,
        nmea_port=args.nmea_port,
        nmea_baud=args.nmea_baud,
        pps=Path(args.pps) if args.pps else None,
        camera_url=args.camera_url,
        camera_command=args.camera_command,
        viz_port=args.viz_port if args.viz else None,
        row_spacing=args.row_spacing,
        hz=args.hz,
        speed=args.speed,
        seed=args.seed,
        wait_for_mission_s=args.wait_for_mission,
        keep_serving=args.keep_serving,
        viz_host=args.viz_host,
        safety=SafetyConfig(link_timeout_s=args.link_timeout, auto_resume_on_link=args.auto_resume),
        params=vehicle_params(args.params),
    )
    if args.wait_for_mission <= 0:
        raise CliError("--wait-for-mission must be a positive number of seconds")
    return opts


def run(args: argparse.Namespace) -> int:
    from vehicle_agent.bootstrap import AgentError, run_agent

    opts = agent_options(args)
    Path(args.data_dir).mkdir(parents=True, exist_ok=True)
    try:
        out = run_agent(opts, report=lambda m: print(m, flush=True))
    except AgentError as e:
        raise CliError(str(e)) from None
    loop = out.loop
    print(
        f"{'completed' if out.completed else 'NOT completed'} ({out.mode}): "
        f"{out.photos} photos, {out.simulated_s:.0f} s in {out.wall_s:.1f} s wall; "
        f"loop jitter p50 {loop.get('jitter_p50_ms', 0):.2f} ms, "
        f"p99 {loop.get('jitter_p99_ms', 0):.2f} ms, overruns {loop.get('overruns', 0)}"
    )
    return 0 if out.completed else 1

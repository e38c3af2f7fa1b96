"""`agbot demo`: the whole system on this machine, on the data the package ships.

Live (the default): the base station and a simulated vehicle as two processes over Zenoh, one
job on the demo plot (`agbot.live_demo`). `--offline`: the thesis's four-row scenario on the
simulator, then the mission chain of `agbot field-sim` on a real field in one process.
"""

from __future__ import annotations

import argparse
import math
import sys
from contextlib import ExitStack
from importlib.resources import as_file, files
from importlib.resources.abc import Traversable
from pathlib import Path
from typing import TYPE_CHECKING

from agbot.cli._common import CliError
from protocol.vehicle import VehicleParams

if TYPE_CHECKING:
    from agbot.cli._common import Subparsers

# package data: an installed wheel has them without the repository
DEMO_SCENARIO = files("vehicle_agent.sim") / "scenarios" / "fig7_17_four_rows.json"
DEMO_FIELD = files("agbot") / "fields" / "nl_field_188.wkt"
DEMO_PLOT = files("agbot") / "fields" / "demo_plot.geojson"


def add_parser(sub: Subparsers) -> None:
    d = sub.add_parser(
        "demo",
        help="the whole system: base station and a simulated vehicle over Zenoh, one job",
    )
    d.add_argument("--out", default="artifacts/demo")
    d.add_argument("--port", type=int, default=8000, help="the base station's HTTP port")
    d.add_argument("--viz-port", type=int, default=8081, help="the vehicle's 3D view")
    d.add_argument("--base-viz-port", type=int, default=8082, help="the base station's")
    d.add_argument("--speed", type=float, default=10.0, help="simulated time per wall time")
    d.add_argument(
        "--exit-when-done", action="store_true", help="stop once the job is done and mapped"
    )
    d.add_argument(
        "--offline",
        action="store_true",
        help="instead: the thesis's four-row scenario, then the mission chain in one process",
    )
    d.add_argument("--scenario", help="(--offline)")
    d.add_argument(
        "--field",
        default=None,
        help=f"the job's field (default {DEMO_PLOT.name}; --offline: {DEMO_FIELD.name}, "
        "'' to skip the chain)",
    )
    d.set_defaults(func=run)


def _path(given: str | None, shipped: Traversable, files_: ExitStack) -> str:
    """The file the user gave, else the shipped one (as a file for as long as `files_`)."""
    return given if given is not None else str(files_.enter_context(as_file(shipped)))


def run(args: argparse.Namespace) -> int:
    with ExitStack() as files_:
        if not args.offline:
            return _live(args, _path(args.field or None, DEMO_PLOT, files_))
        scenario = _path(args.scenario, DEMO_SCENARIO, files_)
        field = None if args.field == "" else _path(args.field, DEMO_FIELD, files_)
        return _offline(args, scenario, field)


def _live(args: argparse.Namespace, field: str) -> int:
    from agbot.live_demo import DemoError, DemoOptions, run_demo

    if not (args.speed > 0 and math.isfinite(args.speed)):
        raise CliError("--speed must be a positive number")
    try:
        return run_demo(
            DemoOptions(
                out=Path(args.out),
                field=Path(field),
                http_port=args.port,
                viz_port=args.viz_port,
                base_viz_port=args.base_viz_port,
                speed=args.speed,
                exit_when_done=args.exit_when_done,
            )
        )
    except DemoError as e:
        raise CliError(f"demo: {e}") from None


def _offline(args: argparse.Namespace, scenario: str, field: str | None) -> int:
    from agbot.cli import build_parser, field_sim
    from agbot.cli.sim import format_summary, run_sim

    out = Path(args.out)
    print("agbot demo: the thesis's four-row example (figure 7.17) on the simulated vehicle")
    summary = run_sim(scenario, out, plot=True, params=VehicleParams())
    print(format_summary(summary))
    print(
        f"figures: {out / 'path.png'}, {out / 'timeseries.png'}; telemetry: {out / 'telemetry.csv'}"
    )
    if not summary["all_legs_completed"]:
        print("agbot demo: not every leg was completed", file=sys.stderr)
        return 1
    if field is None:
        return 0
    print(f"\nagbot demo: the whole mission chain on {Path(field).name} over Zenoh")
    field_args = ["--row-spacing", "0.5", "--sowing-direction-deg", "0"]
    fs = build_parser().parse_args(
        ["field-sim", field, *field_args, "--out", str(out / "field-sim")]
    )
    code = field_sim.run(fs)
    print(f"map: {out / 'field-sim' / 'map.png'}; photos: {out / 'field-sim' / 'photos'}")
    return code

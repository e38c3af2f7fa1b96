"""`agbot field-sim`: a field planned and its mission run through the base station and a
simulated vehicle over Zenoh on this machine, with faults injected if asked."""

from __future__ import annotations

import argparse
import math
from pathlib import Path
from typing import TYPE_CHECKING

from agbot.cli._common import CliError, vehicle_params
from agbot.cli.plan import add_plan_options, plan_from_args

if TYPE_CHECKING:
    from agbot.cli._common import Subparsers


def add_parser(sub: Subparsers) -> None:
    fs = sub.add_parser(
        "field-sim", help="plan a field and run the mission: base, Zenoh and a simulated vehicle"
    )
    add_plan_options(fs)
    fs.add_argument("--out", required=True, help="output directory")
    fs.add_argument("--seed", type=int, default=0, help="sensor noise and ground seed")
    fs.add_argument("--faults", help='FAULTS.json: {"drop_rate": 0.05, "seed": 1}')
    fs.add_argument(
        "--sowing-drift",
        type=float,
        default=0.0,
        metavar="M",
        help="rows sown off the plan by about M metres (seeded by --seed); 0: as planned",
    )
    fs.add_argument(
        "--no-row-camera",
        action="store_true",
        help="drive the lanes on the plan's lines only, without the crop-row camera",
    )
    fs.add_argument("--viz", action="store_true", help="serve the live 3D view (viser)")
    fs.add_argument("--viz-port", type=int, default=8081)
    fs.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from agbot.field_sim import run_field_sim
    from vehicle_agent.sim.harness import Faults

    try:
        faults = Faults.load(args.faults) if args.faults else None
    except ValueError as e:
        raise CliError(f"--faults: {e}") from None
    if not (math.isfinite(args.sowing_drift) and 0.0 <= args.sowing_drift <= 0.2):
        raise CliError(f"--sowing-drift: {args.sowing_drift} is not in [0, 0.2] m")
    plan = plan_from_args(args)
    st = plan.mission.stats
    out = Path(args.out)
    print(
        f"agbot field-sim: {len(plan.mission.legs)} legs, {st.samples} samples, "
        f"about {st.estimated_time_s / 60:.0f} min of driving; base, router and agent on loopback",
        flush=True,
    )
    s = run_field_sim(
        plan,
        out,
        row_spacing=args.row_spacing,
        params=vehicle_params(args.params),
        seed=args.seed,
        faults=faults,
        sowing_drift=args.sowing_drift,
        row_camera=not args.no_row_camera,
        viz_port=args.viz_port if args.viz else None,
        report=lambda m: print(m, flush=True),
    )
    print(
        f"{'completed' if s.completed else 'NOT completed'}: {s.legs_recorded}/"
        f"{s.legs_planned} legs recorded by the base"
        f"{' (equal to the plan)' if s.record_equals_plan else ' (NOT equal to the plan)'}, "
        f"{s.photos_stored}/{s.samples_planned} photos stored; "
        f"{s.simulated_s:.0f} s simulated in {s.wall_s:.1f} s wall "
        f"({s.simulated_s_per_wall_s}x)"
        + (f"; {s.messages_dropped} messages dropped" if s.messages_dropped else "")
        + f" -> {out}"
    )
    ok = s.completed and s.record_equals_plan and s.every_sample_photographed
    return 0 if ok else 1

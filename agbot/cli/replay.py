"""`agbot replay`: the open-loop model run on recorded inputs (thesis figure 5.5)."""

from __future__ import annotations

import argparse
from typing import TYPE_CHECKING

from agbot.cli._common import CliError, add_params_option, vehicle_params

if TYPE_CHECKING:
    from agbot.cli._common import Subparsers


def add_parser(sub: Subparsers) -> None:
    r = sub.add_parser("replay", help="open-loop model run of recorded inputs (thesis figure 5.5)")
    r.add_argument("inputs", help="CSV with columns t,V1,V2,V3,V4,beta1,beta2 [x,y,theta on row 1]")
    r.add_argument("--out", required=True, help="output CSV")
    r.add_argument("--static-friction", choices=("on", "off"), default="on")
    add_params_option(r)
    r.add_argument(
        "--max-step", type=float, default=0.01, help="largest integration step [s] (default 0.01)"
    )
    r.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from vehicle_agent.sim.replay import (
        OUTPUT_COLUMNS,
        ReplayInputError,
        read_inputs,
        replay,
        write_csv,
    )

    if args.max_step <= 0:
        raise CliError("--max-step must be positive")
    params = vehicle_params(args.params)
    try:
        inp = read_inputs(args.inputs)
    except ReplayInputError as e:
        raise CliError(str(e)) from None
    out = replay(inp, params, static_friction=args.static_friction == "on", max_step=args.max_step)
    write_csv(args.out, OUTPUT_COLUMNS, out)
    print(f"replayed {len(out)} rows over {out[-1, 0] - out[0, 0]:.2f} s -> {args.out}")
    return 0

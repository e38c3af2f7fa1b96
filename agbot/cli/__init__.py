"""`agbot` subcommands, one module each. Each reports a bad input as one line naming the
problem, exit code 2 (`CliError`)."""

from __future__ import annotations

import argparse
import faulthandler
import signal
import sys
from collections.abc import Sequence

from agbot.cli import (
    agent,
    demo,
    fake_vehicle,
    field_sim,
    plan,
    rehearse,
    replay,
    server,
    sim,
    tiles,
)
from agbot.cli._common import CliError

# in the order `agbot --help` lists them
COMMANDS = (replay, sim, plan, rehearse, field_sim, agent, server, fake_vehicle, demo, tiles)

__all__ = ["CliError", "build_parser", "main"]


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="agbot", description="Autonomous weed-mapping robot: model, control, simulation."
    )
    sub = p.add_subparsers(dest="command", required=True)
    for command in COMMANDS:
        command.add_parser(sub)
    return p


def main(argv: Sequence[str] | None = None) -> int:
    if hasattr(signal, "SIGUSR1") and argv is None:
        # `kill -USR1 <pid>` prints every thread's stack: how a hung process is diagnosed
        faulthandler.register(signal.SIGUSR1, all_threads=True)
    args = build_parser().parse_args(argv)
    try:
        return int(args.func(args))
    except CliError as e:
        print(f"agbot: {e}", file=sys.stderr)
        return 2

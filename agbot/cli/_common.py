"""What the commands share: the user-facing error and the options several of them take."""

from __future__ import annotations

import argparse
from typing import TYPE_CHECKING, TypeAlias

from pydantic import ValidationError

from protocol.vehicle import VehicleParams

if TYPE_CHECKING:
    Subparsers: TypeAlias = argparse._SubParsersAction[argparse.ArgumentParser]


class CliError(Exception):
    """A user-facing error: printed as `agbot: <message>`, exit code 2."""


def vehicle_params(path: str | None) -> VehicleParams:
    """The vehicle parameters `--params` names (the defaults without it)."""
    if path is None:
        return VehicleParams()
    try:
        return VehicleParams.from_file(path)
    except FileNotFoundError:
        raise CliError(f"--params: {path}: no such file") from None
    except (ValueError, ValidationError) as e:
        raise CliError(f"--params: {path}: {describe(e)}") from None


def describe(e: Exception) -> str:
    """A validation error in one line: its first three locations and messages."""
    if isinstance(e, ValidationError):
        parts = []
        for err in e.errors()[:3]:
            loc = ".".join(str(x) for x in err["loc"])
            parts.append(f"{loc}: {err['msg']}")
        return "; ".join(parts)
    return str(e)


def add_params_option(p: argparse.ArgumentParser) -> None:
    p.add_argument("--params", help="vehicle parameters, TOML or JSON")

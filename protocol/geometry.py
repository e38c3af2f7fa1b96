"""Poses and points in the local metric frame: x east, y north, theta counter-clockwise from x."""

from __future__ import annotations

import math

from pydantic import BaseModel, ConfigDict, Field


class Point2D(BaseModel):
    """A point in the local frame, metres."""

    model_config = ConfigDict(frozen=True, extra="forbid")

    x: float = Field(allow_inf_nan=False)
    y: float = Field(allow_inf_nan=False)


class Pose2D(BaseModel):
    """A body pose chi = (x1, x2, theta) in the local frame; theta in radians."""

    model_config = ConfigDict(frozen=True, extra="forbid")

    x: float = Field(allow_inf_nan=False)
    y: float = Field(allow_inf_nan=False)
    theta: float = Field(default=0.0, allow_inf_nan=False)


def wrap_angle(a: float) -> float:
    """Wrap an angle to (-pi, pi]."""
    w = math.fmod(a + math.pi, 2.0 * math.pi)
    if w <= 0.0:
        w += 2.0 * math.pi
    return w - math.pi

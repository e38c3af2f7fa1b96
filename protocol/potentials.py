"""Artificial potential functions as data: the JSON form a mission leg carries.

Each spec names one of the thesis's shaping functions (chapters 7 and 8);
`vehicle_agent.control.potentials` gives it a value and an analytic gradient. Units: metres,
radians, newtons. The pull `ka` of the path potentials is a force along the path [N]: the
thesis's line (8.2) uses it directly (-Ka s), its circle (7.19/8.1/8.2) writes Ka psi with
Ka = ka * r0.
"""

from __future__ import annotations

import math
from typing import Annotated, Any, Literal

from pydantic import BaseModel, ConfigDict, Field, TypeAdapter, model_validator

from protocol.geometry import Point2D, Pose2D

# Default lateral offsets delta_i of wheels 1..4 from a row line (thesis 8.2): wheels 1, 2 (left)
# half a metre to the left, wheels 3, 4 half a metre to the right.
DEFAULT_LANE_OFFSETS: tuple[float, float, float, float] = (0.5, 0.5, -0.5, -0.5)

Finite = Annotated[float, Field(allow_inf_nan=False)]
Positive = Annotated[float, Field(gt=0.0, allow_inf_nan=False)]
NonNegative = Annotated[float, Field(ge=0.0, allow_inf_nan=False)]


class _Spec(BaseModel):
    model_config = ConfigDict(frozen=True, extra="forbid")


class PointPotential(_Spec):
    """Point with heading (7.3, 8.1): U = 1/2 (chi - chi0)^T Kp (chi - chi0).

    The heading error is wrapped to (-pi, pi]. `max_pull` [N], if set, caps the translational
    pull: beyond kp*d = max_pull the potential grows linearly (a Huber shape), so a far target
    does not ask for more force than the motors have. None is the thesis's quadratic.
    """

    type: Literal["point"] = "point"
    target: Pose2D
    kp: tuple[Positive, Positive, NonNegative] = (160.0, 80.0, 80.0)
    max_pull: Positive | None = None


class _PathSpec(_Spec):
    """Common fields of path potentials: the pull along the path and its fade at the end."""

    ka: NonNegative = 1600.0
    # Caps the pull towards the path [N] (a Huber shape: quadratic near the path, linear far
    # from it), so a stiff Kc tracks tightly without the sharp turn onto the path the thesis
    # warns of (figure 7.14). It caps the pull of the wheels' mean offset from their lanes;
    # each wheel's offset from that mean (what aligns the body) stays the thesis's. None
    # keeps the thesis's quadratic.
    lateral_pull_max: Positive | None = None
    stop_at_end: bool = False
    # Over the last fade_length metres the pull fades linearly to zero at the end point and
    # becomes a restoring well around it (C1: the gradient is continuous).
    fade_length: Positive = 2.0


class LinePotential(_PathSpec):
    """Line with inter-row wheel potentials (8.2).

    U = 1/2 Kc sum_i (y_i - delta_i)^2 - Ka s: y_i is wheel i's lateral offset from the line
    (positive to the left of `heading`), s the centre's distance along it from `origin`.
    """

    type: Literal["line"] = "line"
    origin: Point2D
    heading: Finite
    length: Positive
    lane_offsets: tuple[Finite, Finite, Finite, Finite] = DEFAULT_LANE_OFFSETS
    kc: NonNegative = 320.0


class ArcPotential(_PathSpec):
    """Circle or arc about `center` in either thesis form.

    form "inter_row" (7.19/8.1): U = 1/2 Kc sum_i (|w_i| - (r0 + delta_i))^2 + Ka psi.
    form "heading" (8.2): U = 1/2 Kc (r - r0)^2 + 1/2 Kth (theta - theta_t)^2 + Ka psi, with
    theta_t the tangent direction of travel plus `heading_offset` (the thesis's printed (8.2),
    theta_t = psi + pi/2 when clockwise, is heading_offset = pi: it drives backwards).
    `curvature_feedforward` shifts theta_t by dir * P * r0 / (Kth (r0^2 + 1)), P the present
    pull: (8.2) needs a heading error of about Ka/(Kth r0) to make the vehicle turn at v/r, and
    the shift makes the tangent itself the equilibrium (off = the thesis's form).
    `heading_pull_max` [N m], if set, caps the heading term's torque (a Huber shape: beyond
    kth * e = heading_pull_max it grows linearly in the heading error e), so a start far off the
    tangent turns the vehicle towards it at a bounded rate instead of spinning it about an ICR
    among its wheels (None: the thesis's quadratic).
    `start_angle` is psi where the arc starts; None means "where the vehicle is when the leg
    begins" (a runner resolves it). `sweep` is the angle to travel [rad].
    lane_offsets default to the thesis's +-0.5 with the left wheels outside when clockwise and
    inside when counter-clockwise.
    """

    type: Literal["arc"] = "arc"
    center: Point2D
    radius: Positive
    clockwise: bool = True
    start_angle: Finite | None = None
    sweep: Positive = 2.0 * math.pi
    form: Literal["inter_row", "heading"] = "heading"
    kc: NonNegative | None = None
    kth: NonNegative = 1600.0
    heading_offset: Finite = 0.0
    heading_pull_max: Positive | None = None
    curvature_feedforward: bool = False
    lane_offsets: tuple[Finite, Finite, Finite, Finite] | None = None

    @model_validator(mode="before")
    @classmethod
    def _form_defaults(cls, data: Any) -> Any:
        if isinstance(data, dict) and data.get("kc") is None:
            data = dict(data)
            data["kc"] = 320.0 if data.get("form", "heading") == "inter_row" else 1280.0
        return data

    @property
    def kc_value(self) -> float:
        assert self.kc is not None  # filled by the validator
        return self.kc

    @property
    def direction(self) -> int:
        """+1 when psi grows along the path (counter-clockwise), -1 when clockwise."""
        return -1 if self.clockwise else 1

    @property
    def offsets(self) -> tuple[float, float, float, float]:
        if self.lane_offsets is not None:
            return self.lane_offsets
        d = DEFAULT_LANE_OFFSETS
        return d if self.clockwise else (-d[0], -d[1], -d[2], -d[3])

    @property
    def length(self) -> float:
        return self.radius * self.sweep


class SumPotential(_Spec):
    """A sum of potentials: values and gradients add."""

    type: Literal["sum"] = "sum"
    terms: list[Potential] = Field(min_length=1)


Potential = Annotated[
    PointPotential | LinePotential | ArcPotential | SumPotential, Field(discriminator="type")
]
SumPotential.model_rebuild()

potential_adapter: TypeAdapter[Potential] = TypeAdapter(Potential)

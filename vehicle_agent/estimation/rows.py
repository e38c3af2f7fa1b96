"""Following the crop rows as sown (thesis sections 2.1.4 and 8.5).

The crop-row camera sees the nearest row under the vehicle: its perpendicular distance and
its angle in the body frame. From the estimated pose and the planned rows the follower
predicts the same two numbers; the difference, wrapped to half a row spacing, is how far the
rows as sown (and the estimate's own error) put the lane across from the plan. Low-pass
filtered, it shifts a lane leg's line potential across, so the wheels follow the rows in the
ground rather than the lines on the map. A measurement is valid only while the angle
difference is small and the shift is well inside half a spacing (beyond that the camera
could be looking at the neighbouring row).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from protocol.geometry import Point2D
from protocol.potentials import LinePotential
from vehicle_agent.model.kinematics import round_half_even


@dataclass(frozen=True)
class RowPattern:
    """The planned rows: along `heading`, across it at `phase + k * spacing` [m]."""

    heading: float
    phase: float
    spacing: float

    @classmethod
    def of_lane(cls, lane: LinePotential, *, spacing: float, rows_straddled: int) -> RowPattern:
        """The rows a lane leg's line sits among: its centre over the middle of the
        `rows_straddled` rows between the wheels."""
        h = lane.heading
        centre = -math.sin(h) * lane.origin.x + math.cos(h) * lane.origin.y
        return cls(h, centre + (rows_straddled - 1) * spacing / 2, spacing)

    def predict(self, x: float, y: float, theta: float) -> tuple[float, float]:
        """What the camera should see at (x, y, theta) if the rows were where planned."""
        h = self.heading
        across = -math.sin(h) * x + math.cos(h) * y
        # round_half_even: `round` itself, without the boxed call (compiled)
        row = self.phase + round_half_even((across - self.phase) / self.spacing) * self.spacing
        sign = 1.0 if math.cos(theta - h) >= 0.0 else -1.0
        angle = (h - theta + math.pi / 2) % math.pi - math.pi / 2
        return sign * (row - across), angle


@dataclass
class RowFollower:
    pattern: RowPattern
    tau_s: float = 0.3  # low-pass time constant
    max_angle: float = math.radians(5.0)
    max_shift_fraction: float = 0.4  # of the spacing
    shift: float | None = None  # the filtered shift across [m], None until a valid measurement
    rejected: int = 0

    def reset(self) -> None:
        self.shift = None

    def update(
        self, meas: tuple[float, float] | None, x: float, y: float, theta: float, dt: float
    ) -> float | None:
        """Fold in one camera measurement (None: no row seen) taken at estimated pose
        (x, y, theta); the filtered shift, or None while there is no valid one."""
        if meas is None:
            return self.shift
        off, ang = self.pattern.predict(x, y, theta)
        sign = 1.0 if math.cos(theta - self.pattern.heading) >= 0.0 else -1.0
        sp = self.pattern.spacing
        d = sign * (meas[0] - off)
        d = (d + sp / 2) % sp - sp / 2
        da = (meas[1] - ang + math.pi / 2) % math.pi - math.pi / 2
        if abs(da) > self.max_angle or abs(d) > self.max_shift_fraction * sp:
            self.rejected += 1
            return self.shift
        if self.shift is None:
            self.shift = d
        else:
            self.shift += min(1.0, dt / self.tau_s) * (d - self.shift)
        return self.shift


def shifted(line: LinePotential, shift: float) -> LinePotential:
    """`line` moved `shift` [m] across (towards the rows' left normal of the pattern, which
    is the line's own left normal when it runs with the rows)."""
    h = line.heading
    o = line.origin
    return line.model_copy(
        update={"origin": Point2D(x=o.x - math.sin(h) * shift, y=o.y + math.cos(h) * shift)}
    )

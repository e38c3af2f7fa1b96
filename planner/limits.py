"""Bounds on the work one plan may ask for, checked before anything is built.

A plan's cost grows with its rows (field width over row spacing), its lanes (width over the
track), its legs (about two per lane piece, two more per sample stop) and its samples (the
sampled lane length over the sample spacing). `PlanLimits.check` estimates each from the
field's area and extent and the spacings alone, in microseconds, and refuses a plan over a
limit with a `FieldError` naming the input at fault. `Deadline` bounds the time the stages
take (checked between them; a caller that must be sure runs the planner in a process it can
kill, as the base station does).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

from planner.field import Field, FieldError, Loc
from protocol.plan import CropSpec, SamplingSpec


class PlanTimeoutError(FieldError):
    """The plan took longer than its time budget."""


@dataclass(frozen=True)
class Estimate:
    """The counts a plan is expected to reach (upper-bound estimates)."""

    rows: int
    rows_per_lane: int
    lanes: int
    legs: int
    samples: int
    candidates: int  # points adaptive sampling weighs


@dataclass(frozen=True)
class PlanLimits:
    """The most one plan may ask for. The defaults hold a 50 ha coverage plan (about 1,200
    lanes and 2,300 legs on 1 m lanes) and a 10 ha sampling plan (a few thousand samples) with
    room to spare; a 1e-9 m row spacing or 1 cm sample spacing is refused at once."""

    max_rows: int = 200_000
    max_rows_per_lane: int = 64
    max_lanes: int = 20_000
    max_legs: int = 60_000
    max_samples: int = 10_000
    max_candidates: int = 200_000
    time_budget_s: float = 30.0

    def estimate(
        self, fld: Field, crop: CropSpec, *, track: float, sampling: SamplingSpec | None
    ) -> Estimate:
        """Upper bounds from the area and the bounding box's diagonal (no heading needed: the
        field's width across any direction is at most the diagonal)."""
        x0, y0, x1, y1 = fld.boundary.bounds
        width = math.hypot(x1 - x0, y1 - y0)
        holes = len(fld.boundary.interiors)
        rows = math.ceil(width / crop.row_spacing) + 1
        lanes = math.ceil(width / track) + 1
        lane_m = fld.area_m2 / track  # the lanes' total length, about
        samples = candidates = 0
        if sampling is not None:
            step = sampling.lane_step(track)
            samples = math.ceil(lane_m / step / sampling.spacing_m) + lanes
            if sampling.budget is not None:
                samples = min(samples, sampling.budget)
            candidates = math.ceil(lane_m / (sampling.spacing_m / 4)) + lanes
        legs = 2 * lanes * (1 + holes) + 2 * samples + 2
        return Estimate(
            rows=rows,
            rows_per_lane=max(1, round(track / crop.row_spacing)),
            lanes=lanes,
            legs=legs,
            samples=samples,
            candidates=candidates,
        )

    def check(
        self, fld: Field, crop: CropSpec, *, track: float, sampling: SamplingSpec | None
    ) -> Estimate:
        """The estimate, or a FieldError naming the input that asks for too much."""
        e = self.estimate(fld, crop, track=track, sampling=sampling)
        row: Loc = ("row_spacing",)
        spacing: Loc = ("sampling", "spacing_m")
        s = crop.row_spacing
        # (count, limit, what, the input at fault, what makes it)
        checks: list[tuple[int, int, str, Loc, str]] = [
            (e.rows_per_lane, self.max_rows_per_lane, "rows per lane", row,
             f"a {s:g} m row spacing on a {track:g} m track"),
            (e.rows, self.max_rows, "crop rows", row, f"a {s:g} m row spacing on this field"),
            (e.lanes, self.max_lanes, "lanes", (), f"this field on a {track:g} m track"),
        ]  # fmt: skip
        if sampling is not None:
            apart = f"samples {sampling.spacing_m:g} m apart on this field"
            if sampling.budget is not None:
                checks += [
                    (sampling.budget, self.max_samples, "samples", ("sampling", "budget"),
                     f"a budget of {sampling.budget}"),
                    (e.candidates, self.max_candidates, "candidate points", spacing,
                     f"adaptive {apart}"),
                ]  # fmt: skip
            checks.append((e.samples, self.max_samples, "samples", spacing, apart))
        legs_loc = spacing if sampling is not None else ()
        checks.append((e.legs, self.max_legs, "legs", legs_loc, "this plan"))
        for count, limit, what, loc, because in checks:
            if count > limit:
                raise FieldError(
                    f"{because} makes about {count:,} {what}, over the limit of {limit:,}",
                    loc=loc,
                )
        return e

    def deadline(self) -> Deadline:
        return Deadline.after(self.time_budget_s)


@dataclass(frozen=True)
class Deadline:
    """A monotonic time by which planning must be done."""

    at: float
    budget_s: float

    @classmethod
    def after(cls, seconds: float) -> Deadline:
        return cls(time.monotonic() + seconds, seconds)

    def check(self, stage: str) -> None:
        if time.monotonic() > self.at:
            raise PlanTimeoutError(
                f"planning took over its {self.budget_s:g} s budget (at {stage}): "
                "plan a smaller field or space the rows or samples wider"
            )

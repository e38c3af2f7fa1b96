"""The planner's time model against the simulator (issue 13).

`calibrate`: legs as the planner builds them driven on the simulated vehicle (realistic
sensors, static friction, the crop-row camera; as `agbot field-sim` drives them, without the
link, whose round trips take no simulated time), each where it occurs in a plan, timed, and
the constants of `planner.timing.Calibration` fitted: for lane legs by least squares (no
term negative) t - L / v = (align_s + v / 2a) [begun at rest] + fade_factor fade / v + rest_s
[stops], at two speeds so that the alignment and the acceleration separate; for passed
corners t = L / v_pass + pass_s; point moves to rest (a spring-damper pull: not linear in
their length) as the table measured, interpolated.

`compare`: `agbot field-sim` (base, router and agent over Zenoh) on the sampling plans of two
repository fields; the estimate against the simulated time. Goal: within 5 %.

    python -m bench.time_model            # both
    python -m bench.time_model calibrate  # only the fit
"""

from __future__ import annotations

import dataclasses
import sys
import tempfile
from pathlib import Path
from typing import Any

import numpy as np

from agbot.field_sim import run_field_sim
from planner import TimeModel, plan_mission, read_field
from planner.legs import PASS_TOLERANCE, _Builder
from planner.timing import Calibration
from protocol.geometry import Pose2D
from protocol.mission import MissionLeg
from protocol.plan import CropSpec, PlanOptions, SamplingSpec
from protocol.vehicle import VehicleParams
from tests.helpers.golden import FIELDS
from vehicle_agent.platforms.sim import SimPlatform, world_for

P = VehicleParams()

ROW_SPACING = 0.5


def _legs(
    pieces: list[tuple[str, tuple[float, float], tuple[float, float] | None, bool]], speed: float
) -> list[MissionLeg]:
    """Mission legs as the planner builds them (its leg builder): ("lane", a, b, photo) or
    ("move", a, b, stops) pieces, the body heading along +x."""
    b = _Builder(0.0, P, PlanOptions(speed=speed))
    for kind, a, end, flag in pieces:
        assert end is not None
        if kind == "lane":
            b.lane(a, end, True, photo="s" if flag else None)
        else:
            b.move([a, end], "turn")
            if not flag:  # a passed corner: the move goes on
                b.legs[-1] = b.legs[-1].model_copy(update={"done_when": PASS_TOLERANCE})
    return [leg.model_copy(update={"seq": k}) for k, leg in enumerate(b.legs)]


def _durations(legs: list[MissionLeg]) -> list[float]:
    """How long each leg takes on the simulated vehicle [s], driven in turn from rest."""
    platform = SimPlatform(
        legs[0],
        start=Pose2D(x=0.0, y=0.0, theta=0.0),
        world=world_for(legs, row_spacing=ROW_SPACING, track=P.track),
        params=P,
    )
    out = []
    for leg in legs:
        t0 = platform.time
        end = platform.drive_leg(leg, budget_s=600.0)
        if end is None:
            raise RuntimeError(f"leg {leg.seq} not completed")
        out.append(end - t0)
    return out


MOVES_M = (1.0, 2.0, 3.0, 4.0, 6.0, 8.0, 12.0, 16.0, 24.0, 32.0, 64.0)
LANES_M = (1.0, 2.0, 4.0, 8.0, 16.0, 32.0)


def measure() -> dict[str, Any]:
    """The legs the planner makes, each measured where it occurs in a plan: a point move
    sideways off a lane's end to rest (a turn, a transition), the same through a passed
    corner half-way, and lanes of each length begun at rest or at speed, stopping or not, at
    two speeds."""
    moves, passes, lanes = [], [], []
    for d in MOVES_M:
        t = _durations(_legs([("lane", (0.0, 0.0), (20.0, 0.0), False),
                              ("move", (20.0, 0.0), (20.0, d), True)], 1.0))  # fmt: skip
        moves.append((d, t[1]))
        t = _durations(_legs([("lane", (0.0, 0.0), (20.0, 0.0), False),
                              ("move", (20.0, 0.0), (20.0, d / 2), False),
                              ("move", (20.0, d / 2), (20.0, d), True)], 1.0))  # fmt: skip
        passes.append((d / 2, t[1]))
    for speed in (1.0, 0.6):
        for length in LANES_M:
            x = [0.0, 20.0]
            for _ in range(3):
                x.append(x[-1] + length)
            t = _durations(_legs([("lane", (0.0, 0.0), (20.0, 0.0), False),
                                  ("move", (20.0, 0.0), (20.0, 1.0), True),
                                  ("lane", (x[1], 1.0), (x[2], 1.0), True),
                                  ("lane", (x[2], 1.0), (x[3], 1.0), False),
                                  ("lane", (x[3], 1.0), (x[4], 1.0), True)], speed))  # fmt: skip
            # (speed, length, from rest, stops, seconds)
            lanes += [(speed, length, 1.0, 1.0, t[2]), (speed, length, 1.0, 0.0, t[3]),
                      (speed, length, 0.0, 1.0, t[4])]  # fmt: skip
    return {"moves": moves, "passes": passes, "lanes": lanes}


def _nonnegative_fit(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Least squares with every coefficient >= 0: the terms are durations and rates, so a
    term that would come out negative is dropped and the rest refitted."""
    keep = np.ones(a.shape[1], dtype=bool)
    for _ in range(a.shape[1]):
        x = np.zeros(a.shape[1])
        x[keep], *_ = np.linalg.lstsq(a[:, keep], b, rcond=None)
        if (x >= 0).all():
            return x
        keep &= x > 0
    return np.zeros(a.shape[1])


def calibrate() -> tuple[Calibration, dict[str, Any]]:
    m = measure()
    # lanes: t - L / v = (align_s + v / 2a) [from rest] + fade_factor fade / v + rest_s [stops];
    # too short a lane to reach speed is the model's own floor, left out of the fit
    rows, b = [], []
    for v, length, rest, stops, t in m["lanes"]:
        if length < 2 * v * v:
            continue
        fade = min(2.0, max(0.2, 0.5 * length)) if stops else 0.0
        rows.append([rest, rest * v, fade / v, stops])
        b.append(t - length / v)
    x = _nonnegative_fit(np.array(rows), np.array(b))
    # passed corners: t = L / v_pass + pass_s
    pa = np.array([[d, 1.0] for d, _ in m["passes"]])
    px = _nonnegative_fit(pa, np.array([t for _, t in m["passes"]]))
    cal = Calibration(
        lane_accel=float(1.0 / (2.0 * x[1])) if x[1] > 0 else 10.0,
        align_s=float(x[0]),
        fade_factor=float(x[2]),
        rest_s=float(x[3]),
        point_stop=tuple((round(d, 3), round(t, 3)) for d, t in m["moves"]),
        pass_speed=float(1.0 / px[0]),
        pass_s=float(px[1]),
    )
    tm = TimeModel.of(P, speed=1.0, calibration=cal)
    err = []
    for v, length, rest, stops, t in m["lanes"]:
        tv = dataclasses.replace(tm, speed=v)
        err.append(tv.leg_s("lane", length, stops=bool(stops), from_rest=bool(rest)) - t)
    err += [tm.leg_s("turn", d, stops=False, from_rest=False) - t for d, t in m["passes"]]
    fit = {
        "legs": len(m["lanes"]) + 2 * len(m["moves"]),
        "lane_rms_s": float(np.sqrt(np.mean(np.square(err[: len(m["lanes"])])))),
        "pass_rms_s": float(np.sqrt(np.mean(np.square(err[len(m["lanes"]) :])))),
        "lane_worst_s": float(np.max(np.abs(err[: len(m["lanes"])]))),
    }
    return cal, fit


def compare() -> list[dict[str, Any]]:
    """`agbot field-sim` on the sampling plans of two repository fields."""
    cases = [
        ("nl_field_188", read_field(FIELDS / "nl_field_188.wkt"), 0.0),
        ("ee_field_103", read_field(FIELDS / "ee_field_103.wkt"), 30.0),
    ]
    out = []
    for name, fld, bearing in cases:
        plan = plan_mission(
            fld,
            CropSpec(row_spacing=ROW_SPACING, sowing_direction_deg=bearing),
            sampling=SamplingSpec(spacing_m=20.0, every_lanes=4),
        )
        with tempfile.TemporaryDirectory() as d:
            s = run_field_sim(plan, Path(d), row_spacing=ROW_SPACING, report=lambda m: None)
        est = plan.mission.stats.estimated_time_s
        sim = float(s.simulated_s)
        out.append(
            {
                "field": name,
                "bearing": bearing,
                "legs": len(plan.mission.legs),
                "samples": plan.mission.stats.samples,
                "estimated_s": est,
                "simulated_s": sim,
                "error": est / sim - 1.0,
                "completed": s.completed,
                "photos": f"{s.photos_stored}/{s.samples_planned}",
            }
        )
    return out


def report(cal: Calibration | None, fit: dict[str, Any] | None, runs: list[dict[str, Any]]) -> str:
    lines = []
    if cal is not None and fit is not None:
        lines.append(
            f"time model fitted to {fit['legs']} simulated legs: lane legs RMS "
            f"{fit['lane_rms_s']:.2f} s (worst {fit['lane_worst_s']:.2f} s), passed corners "
            f"RMS {fit['pass_rms_s']:.2f} s; moves to rest by the measured table"
        )
        lines.append(f"  {cal}")
    for r in runs:
        lines.append(
            f"  field-sim {r['field']} at {r['bearing']:g} deg: {r['legs']} legs, "
            f"{r['samples']} samples, photos {r['photos']}: estimated {r['estimated_s']:.0f} s, "
            f"simulated {r['simulated_s']:.0f} s ({100 * r['error']:+.1f} %; goal within 5 %)"
        )
    return "\n".join(lines)


if __name__ == "__main__":
    what = sys.argv[1:] or ["calibrate", "compare"]
    cal = fit = None
    if "calibrate" in what:
        cal, fit = calibrate()
    runs = compare() if "compare" in what else []
    print(report(cal, fit, runs))

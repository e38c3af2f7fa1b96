"""The estimators side by side (issue 14): the complementary filter (`SimpleEstimator`) and
the EKF, on the harsh sensor profile (gyro bias 0.5 deg/s, noise 0.2 deg/s, odometry 1 %
fast, RTK 15 mm at 10 Hz 0.1 s late, compass 0.5 deg), static friction on, medians and worst
of 5 seeds, the same PBC and simulator. Goals from the issue.

- line: `bench.cases.line` (a 100 m row at 1 m/s from 0.3 m off it, the 235 N anchor at
  35 s): the wheels' lane offsets after 10 s, the true speed's steady error (its mean over
  15 s to the anchor, and over the last 20 s with the anchor: the worse of the two), the time
  until the speed is back within 2 % after the anchor drops;
- circle: `bench.cases.circle` (r 5 m at 1 m/s, started on it along the tangent) and the
  issue's case started on the circle 90 deg off its tangent: radial and heading RMS after 10 s;
- the controller-plus-estimator step time per tick, median.
"""

from __future__ import annotations

import math
import statistics
from typing import Any

import numpy as np

from bench.cases import DRAG_START_S, SEEDS, circle, line
from vehicle_agent.estimation.settings import EstimatorKind
from vehicle_agent.sim.analysis import arc_errors, lane_offsets, recovery_time
from vehicle_agent.sim.scenario import Scenario
from vehicle_agent.sim.simulator import SimResult, run_scenario

ESTIMATORS: tuple[EstimatorKind, ...] = ("simple", "ekf")
GOALS = {
    "lane_rms_cm": 1.0,
    "lane_p95_cm": 2.0,
    "speed_err_pct": 0.5,
    "drag_recovery_s": 2.5,
    "circle_radial_rms_cm": 1.5,
    "circle_heading_rms_deg": 1.0,
    "circle90_radial_rms_cm": 1.5,
    "circle90_heading_rms_deg": 1.0,
    "step_us": 50.0,
}
AFTER_S = 10.0


def circle_90_off(seed: int) -> Scenario:
    """Issue 14's arc in the heading form (8.2), started on the circle but 90 deg off its
    tangent."""
    return Scenario.model_validate(
        {
            "duration_s": 60,
            "sensors": "realistic",
            "static_friction": True,
            "seed": seed,
            "start": {"x": 4, "y": -3, "theta": -math.pi / 2},
            "legs": [
                {
                    "type": "arc",
                    "center": {"x": 4, "y": 2},
                    "radius": 5,
                    "clockwise": True,
                    "form": "heading",
                    "v_ref": 1,
                }
            ],
        }
    )


def _run(sc: Scenario, kind: EstimatorKind) -> SimResult:
    return run_scenario(sc.model_copy(update={"estimator": kind}))


def _step_us(res: SimResult) -> list[float]:
    return [a + b for a, b in zip(res.controller_us, res.estimator_us, strict=True)]


def line_figures(kind: EstimatorKind, seed: int) -> tuple[dict[str, float], list[float]]:
    res = _run(line(seed), kind)
    t, v = res.column("t"), res.column("v")
    off = np.abs(lane_offsets(res, res.legs[0].potential, t > AFTER_S))  # type: ignore[arg-type]
    before = v[(t > 15.0) & (t < DRAG_START_S)].mean()
    after = v[t > t[-1] - 20.0].mean()
    rec = recovery_time(t, v, 1.0, DRAG_START_S)
    return {
        "lane_rms_cm": float(np.sqrt(np.mean(off**2)) * 100),
        "lane_p95_cm": float(np.percentile(off, 95) * 100),
        "speed_err_pct": float(max(abs(before - 1.0), abs(after - 1.0)) * 100),
        "drag_recovery_s": math.inf if rec is None else rec,
    }, _step_us(res)


def circle_figures(sc: Scenario, kind: EstimatorKind, name: str) -> dict[str, float]:
    res = _run(sc, kind)
    arc = res.legs[0].potential
    t = res.column("t")
    if arc.start_angle is None:  # type: ignore[union-attr]
        row = res.telemetry[0]
        c = arc.center  # type: ignore[union-attr]
        start = math.atan2(row[2] - c.y, row[1] - c.x)
        arc = arc.model_copy(update={"start_angle": start})
    er, eh = arc_errors(res, arc, t > AFTER_S)  # type: ignore[arg-type]
    return {
        f"{name}_radial_rms_cm": float(np.sqrt(np.mean(er**2)) * 100),
        f"{name}_heading_rms_deg": float(np.degrees(np.sqrt(np.mean(eh**2)))),
    }


def run() -> dict[str, Any]:
    out: dict[str, Any] = {}
    rows: dict[str, list[dict[str, float]]] = {k: [] for k in ESTIMATORS}
    steps: dict[str, list[float]] = {k: [] for k in ESTIMATORS}
    for seed in SEEDS:
        for kind in ESTIMATORS:  # interleaved, so a busy spell hits both
            figs, us = line_figures(kind, seed)
            figs |= circle_figures(circle(seed), kind, "circle")
            figs |= circle_figures(circle_90_off(seed), kind, "circle90")
            rows[kind].append(figs)
            steps[kind] += us
    for kind in ESTIMATORS:
        r = rows[kind]
        out[kind] = {k: statistics.median(x[k] for x in r) for k in r[0]}
        out[kind]["worst"] = {k: max(x[k] for x in r) for k in r[0]}
        out[kind]["step_us"] = out[kind]["worst"]["step_us"] = float(np.median(steps[kind]))
    return out


def goal_table(res: dict[str, Any], names: list[str], goals: dict[str, float]) -> list[str]:
    """A header and a row per figure: its goal, then per column of `names` the median and
    the worst (`res[name][figure]`, `res[name]["worst"][figure]`) and whether it is met."""
    lines = [f"{'figure':26s}{'goal':>8s}" + "".join(f"{n:>26s}" for n in names)]
    for k, goal in goals.items():
        row = f"{k:26s}{'<= ' + format(goal, 'g'):>8s}"
        for n in names:
            med, worst = res[n][k], res[n]["worst"][k]
            ok = " ok" if worst <= goal else " MISS"
            row += f"{med:>12.3f} ({worst:8.3f}){ok:5s}"
        lines.append(row)
    return lines


def report(res: dict[str, Any]) -> str:
    lines = [
        f"estimation, median (worst) of {len(SEEDS)} seeds, harsh sensors, static friction on",
        *goal_table(res, list(ESTIMATORS), GOALS),
        "step_us: controller plus estimator per tick, median over every tick of the runs",
    ]
    return "\n".join(lines)


if __name__ == "__main__":
    print(report(run()))

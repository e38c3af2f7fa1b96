"""Issue 14's figures in one run: the harsh sensor profile, static friction on, the EKF, the
PBC and the 4WS Stanley baseline on the same runs side by side, median and worst of 5 seeds.

- line (`bench.cases.line`: a 100 m row at 1 m/s from 0.3 m off, the 235 N drag from 35 s):
  the wheels' lane offset RMS and p95 after 10 s, the true speed's steady error (its mean over
  15 s to the drag, and over the last 20 s with it: the worse), and the time until the speed is
  back within 2 % after the drag starts;
- circle r = 5 m at 1 m/s started on it along its tangent and 90 deg off it
  (`bench.attraction.circle_case`): radial and heading RMS after 10 s;
- point 15 m away on a 5 deg slope, 8 directions x 3 start headings, as missions drive it
  (gravity feed-forward on; `bench.attraction.point_slope_case`): the worst final error,
  final heading error and overshoot (the PBC only: the baseline tracks paths);
- the controller-plus-estimator step per tick, median over every tick of the PBC's line runs.

Run: `python -m bench.issue14`.
"""

from __future__ import annotations

import math
import statistics
from typing import Any

import numpy as np

from bench.attraction import POINT_CASES, POINT_VARIANTS, _point_slope, circle_case
from bench.cases import DRAG_START_S, SEEDS, line
from bench.estimation import goal_table
from protocol.potentials import ArcPotential
from vehicle_agent.control.autopilot import ControllerFn
from vehicle_agent.control.baseline import baseline_step
from vehicle_agent.control.pbc import pbc_step
from vehicle_agent.sim.analysis import arc_errors, lane_offsets, recovery_time
from vehicle_agent.sim.simulator import Simulation, run_scenario

CONTROLLERS: dict[str, ControllerFn] = {"pbc": pbc_step, "stanley-4ws": baseline_step}
AFTER_S = 10.0
GOALS: dict[str, float] = {
    "line_lane_rms_cm": 1.0,
    "line_lane_p95_cm": 2.0,
    "line_speed_err_pct": 0.5,
    "line_drag_recovery_s": 2.5,
    "circle0_radial_rms_cm": 1.5,
    "circle0_heading_rms_deg": 1.0,
    "circle90_radial_rms_cm": 1.5,
    "circle90_heading_rms_deg": 1.0,
}
POINT_GOALS: dict[str, float] = {"final_cm_max": 1.0, "final_deg_max": 0.2, "overshoot_cm_max": 5.0}
STEP_GOAL_US = 50.0


def line_figures(ctl: ControllerFn, seed: int) -> tuple[dict[str, float], list[float]]:
    res = run_scenario(line(seed), controller=ctl)
    t, v = res.column("t"), res.column("v")
    off = np.abs(lane_offsets(res, res.legs[0].potential, t > AFTER_S))  # type: ignore[arg-type]
    before = v[(t > 15.0) & (t < DRAG_START_S)].mean()
    after = v[t > t[-1] - 20.0].mean()
    rec = recovery_time(t, v, 1.0, DRAG_START_S)
    steps = [a + b for a, b in zip(res.controller_us, res.estimator_us, strict=True)]
    return {
        "line_lane_rms_cm": float(np.sqrt(np.mean(off**2)) * 100),
        "line_lane_p95_cm": float(np.percentile(off, 95) * 100),
        "line_speed_err_pct": float(max(abs(before - 1.0), abs(after - 1.0)) * 100),
        "line_drag_recovery_s": math.inf if rec is None else rec,
    }, steps


def circle_figures(ctl: ControllerFn, off_deg: float, seed: int) -> dict[str, float]:
    res = Simulation(circle_case(off_deg, seed), controller=ctl, stop_last=False).run()
    pot = res.legs[0].potential
    assert isinstance(pot, ArcPotential)
    er, eh = arc_errors(res, pot, res.column("t") > AFTER_S)
    name = f"circle{off_deg:.0f}"
    return {
        f"{name}_radial_rms_cm": float(np.sqrt(np.mean(er**2)) * 100),
        f"{name}_heading_rms_deg": float(np.degrees(np.sqrt(np.mean(eh**2)))),
    }


def run(
    seeds: tuple[int, ...] = SEEDS, point_runs: tuple[tuple[int, int], ...] = POINT_CASES
) -> dict[str, Any]:
    """Every figure; fewer `seeds` and (direction, heading) `point_runs` make a quick check."""
    rows: dict[str, list[dict[str, float]]] = {k: [] for k in CONTROLLERS}
    steps: list[float] = []
    for seed in seeds:
        for name, ctl in CONTROLLERS.items():  # interleaved: a busy spell hits both
            figs, us = line_figures(ctl, seed)
            for off in (0.0, 90.0):
                figs |= circle_figures(ctl, off, seed)
            rows[name].append(figs)
            if name == "pbc":
                steps += us
    out: dict[str, Any] = {}
    for name, r in rows.items():
        out[name] = {k: statistics.median(x[k] for x in r) for k in GOALS}
        out[name]["worst"] = {k: max(x[k] for x in r) for k in GOALS}
    out["point"] = _point_slope(POINT_VARIANTS["with gravity feed-forward"], point_runs)
    out["seeds"] = len(seeds)
    out["step_us"] = float(np.median(steps))
    return out


def _ok(worst: float, goal: float) -> str:
    return "ok" if worst <= goal else "MISS"


def report(res: dict[str, Any]) -> str:
    lines = [
        f"issue 14: median (worst) of {res['seeds']} seeds, harsh sensors, static friction, EKF",
        *goal_table(res, list(CONTROLLERS), GOALS),
    ]
    p = res["point"]
    lines.append(f"point 15 m, 5 deg slope, {p['runs']} runs (PBC, gravity feed-forward), worst:")
    for k, goal in POINT_GOALS.items():
        lines.append(f"  {k:24s}{'<= ' + format(goal, 'g'):>8s}{p[k]:>10.3f} {_ok(p[k], goal)}")
    lines.append(f"  {'overshoot_cm_median':24s}{'':8s}{p['overshoot_cm_median']:>10.3f}")
    s = res["step_us"]
    lines.append(
        f"controller + estimator step, median [us]  <= {STEP_GOAL_US:g}: {s:.1f} "
        f"{_ok(s, STEP_GOAL_US)}"
    )
    return "\n".join(lines)


def main() -> None:
    print(report(run()))


if __name__ == "__main__":
    main()

"""Line and circle tracking, PBC and the 4WS Stanley baseline side by side (same simulator,
sensors, estimator and seeds). Goals from the core issue."""

from __future__ import annotations

import statistics
from typing import Any

import numpy as np

from bench.cases import DRAG_START_S, SEEDS, circle, line
from vehicle_agent.control.autopilot import ControllerFn
from vehicle_agent.control.baseline import baseline_step
from vehicle_agent.control.pbc import pbc_step
from vehicle_agent.sim.analysis import arc_errors, lane_offsets, recovery_time
from vehicle_agent.sim.simulator import run_scenario

CONTROLLERS: dict[str, ControllerFn] = {"pbc": pbc_step, "stanley-4ws": baseline_step}


def line_figures(ctl: ControllerFn, seed: int) -> dict[str, float]:
    res = run_scenario(line(seed), controller=ctl)
    t, v = res.column("t"), res.column("v")
    pot = res.legs[0].potential
    off = np.abs(lane_offsets(res, pot, t > 10.0))  # type: ignore[arg-type]
    steady = (t > 15.0) & (t < DRAG_START_S)
    rec = recovery_time(t, v, 1.0, DRAG_START_S)
    return {
        "lane_rms_cm": float(np.sqrt(np.mean(off**2)) * 100),
        "lane_p95_cm": float(np.percentile(off, 95) * 100),
        "speed_err_max_pct": float(np.abs(v[steady] - 1.0).max() * 100),
        "drag_recovery_s": float("inf") if rec is None else rec,
        "drag_dip_pct": float((1.0 - v[t > DRAG_START_S].min()) * 100),
    }


def circle_figures(ctl: ControllerFn, seed: int) -> dict[str, float]:
    res = run_scenario(circle(seed), controller=ctl)
    t = res.column("t")
    er, eh = arc_errors(res, res.legs[0].potential, t > 15.0)  # type: ignore[arg-type]
    return {
        "radial_rms_cm": float(np.sqrt(np.mean(er**2)) * 100),
        "heading_rms_deg": float(np.degrees(np.sqrt(np.mean(eh**2)))),
    }


GOALS = {
    "lane_rms_cm": 1.5,
    "lane_p95_cm": 3.0,
    "speed_err_max_pct": 2.0,
    "drag_recovery_s": 3.0,
    "radial_rms_cm": 3.0,
    "heading_rms_deg": 2.0,
}


def run() -> dict[str, Any]:
    out: dict[str, Any] = {}
    for name, ctl in CONTROLLERS.items():
        rows = [line_figures(ctl, s) | circle_figures(ctl, s) for s in SEEDS]
        out[name] = {k: statistics.median(r[k] for r in rows) for k in rows[0]}
        out[name]["worst"] = {k: max(r[k] for r in rows) for k in rows[0]}
    return out


def report(res: dict[str, Any]) -> str:
    keys = [*GOALS, "drag_dip_pct"]
    lines = [
        f"tracking, median (worst) of {len(SEEDS)} seeds, realistic sensors, static friction on",
        f"{'figure':22s}{'goal':>8s}" + "".join(f"{n:>24s}" for n in CONTROLLERS),
    ]
    for k in keys:
        goal = GOALS.get(k)
        row = f"{k:22s}{'<= ' + format(goal, 'g') if goal else '':>8s}"
        for n in CONTROLLERS:
            med, worst = res[n][k], res[n]["worst"][k]
            ok = "" if goal is None else (" ok" if worst <= goal else " MISS")
            row += f"{med:>12.3f} ({worst:7.3f}){ok:5s}"
        lines.append(row)
    p, b = res["pbc"], res["stanley-4ws"]
    lines.append(
        "PBC / baseline (median): lane RMS {:.2f}, radial RMS {:.2f}, heading RMS {:.2f}".format(
            p["lane_rms_cm"] / b["lane_rms_cm"],
            p["radial_rms_cm"] / b["radial_rms_cm"],
            p["heading_rms_deg"] / b["heading_rms_deg"],
        )
    )
    return "\n".join(lines)


if __name__ == "__main__":
    print(report(run()))

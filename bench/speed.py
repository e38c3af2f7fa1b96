"""Simulator speed and accuracy: simulated seconds per wall second (one vehicle, realistic
sensors), the closed loop's integration error against a 16x finer plant step, and the
controller step's median time. Goals: >= 300x real time, < 1 mm over 60 s, <= 100 us."""

from __future__ import annotations

import math
import statistics
import time
from typing import Any

from bench.cases import circle, line
from protocol import ControllerSettings, LinePotential, Point2D, VehicleParams
from protocol.defaults import PATH_CONTROLLER
from vehicle_agent import accel
from vehicle_agent.sim.scenario import Scenario
from vehicle_agent.sim.simulator import Simulation, run_scenario

REPEATS = 5


def realtime_factor() -> dict[str, float]:
    """Median and best of REPEATS runs, the pure-Python and (if built) the compiled plant
    interleaved so that both see the same machine load."""
    impls = {"python": False}
    if accel.is_compiled(accel.load("plant")):
        impls["compiled"] = True
    out: dict[str, float] = {}
    for name, sc in (("line", line(1)), ("circle", circle(2))):
        factors: dict[str, list[float]] = {k: [] for k in impls}
        for _ in range(REPEATS):
            for k, impl in impls.items():
                res = Simulation(sc, accelerated=impl).run()
                factors[k].append(sc.duration_s / res.wall_s)
        for k, f in factors.items():
            out[f"{name}_{k}"] = statistics.median(f)
            out[f"{name}_{k}_best"] = max(f)
    return out


def integration_error() -> dict[str, float]:
    out = {}
    for name, sc in (("line", line(1)), ("circle", circle(2))):
        a = run_scenario(Scenario.model_validate({**sc.model_dump(), "sensors": "ideal"}))
        b = run_scenario(
            Scenario.model_validate({**sc.model_dump(), "sensors": "ideal", "plant_substeps": 16})
        )
        d = a.telemetry[:, 1:3] - b.telemetry[:, 1:3]
        out[name + "_mm"] = float(max(math.hypot(*row) for row in d) * 1000)
    return out


def controller_step_us(compiled: bool = False, turning: bool = False) -> float:
    """Median time of one PBC step on a line leg with the tuned defaults (the pure or the
    compiled module); `turning`: with the wheels far from (7.13)'s angles, where feasible
    steering searches for the furthest step the wheels can follow."""
    mod = accel.load("pbc", accelerated=compiled)
    params = VehicleParams()
    pot = LinePotential(
        origin=Point2D(x=0, y=0), heading=0.0, length=100, kc=1280, lateral_pull_max=1600
    )
    settings = ControllerSettings(**(PATH_CONTROLLER | {"kd": 7.0}))
    state = mod.ControllerState(kd=7.0)
    beta = (1.2, 0.9, 1.0, 1.3) if turning else (0.01, 0.012, 0.011, 0.01)
    m = mod.Measured(3.0, 0.02, 0.01, 1.0, beta, (4.3, 4.3, 4.4, 4.3))
    times = []
    for _ in range(5000):
        t0 = time.perf_counter()
        _, state = mod.pbc_step(m, pot, settings, state, params, 0.02)
        times.append(time.perf_counter() - t0)
    return statistics.median(times) * 1e6


def run() -> dict[str, Any]:
    out: dict[str, Any] = {
        "realtime": realtime_factor(),
        "integration": integration_error(),
        "controller_us": controller_step_us(),
        "controller_us_turning": controller_step_us(turning=True),
    }
    if accel.is_compiled(accel.load("pbc")):
        out["controller_us_compiled"] = controller_step_us(compiled=True)
        out["controller_us_compiled_turning"] = controller_step_us(compiled=True, turning=True)
    return out


def report(res: dict[str, Any]) -> str:
    rt, ie = res["realtime"], res["integration"]
    rows = [
        f"  simulated s per wall s, median of {REPEATS} ({k}): line {rt['line_' + k]:.0f}x"
        f" (best {rt['line_' + k + '_best']:.0f}x), circle {rt['circle_' + k]:.0f}x"
        f" (best {rt['circle_' + k + '_best']:.0f}x)"
        for k in ("python", "compiled")
        if "line_" + k in rt
    ]
    return "\n".join(
        [
            "speed (goals: >= 300x real time, < 1 mm integration error over 60 s,"
            " controller <= 100 us)",
            *rows,
            f"  closed-loop integration error vs 16 RK4 substeps, 60 s:"
            f" line {ie['line_mm']:.4f} mm,"
            f" circle {ie['circle_mm']:.4f} mm",
            f"  controller step median (tuned line leg): {res['controller_us']:.1f} us (python)"
            + (
                f", {res['controller_us_compiled']:.1f} us (compiled)"
                if "controller_us_compiled" in res
                else ""
            )
            + f"; while the wheels turn far: {res['controller_us_turning']:.1f} us"
            + (
                f", {res['controller_us_compiled_turning']:.1f} us"
                if "controller_us_compiled_turning" in res
                else ""
            ),
        ]
    )


if __name__ == "__main__":
    print(report(run()))

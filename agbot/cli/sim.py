"""`agbot sim`: a scenario on the closed-loop simulator, its telemetry, summary and figures."""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import TYPE_CHECKING

from pydantic import ValidationError

from agbot.cli._common import CliError, add_params_option, describe, vehicle_params
from protocol.vehicle import VehicleParams

if TYPE_CHECKING:
    from agbot.cli._common import Subparsers
    from vehicle_agent.sim.scenario import Scenario


def add_parser(sub: Subparsers) -> None:
    s = sub.add_parser("sim", help="closed-loop simulation of a scenario")
    s.add_argument("scenario", help="scenario JSON")
    s.add_argument("--out", required=True, help="output directory")
    s.add_argument("--plot", action="store_true", help="also write PNG figures")
    add_params_option(s)
    s.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    summary = run_sim(
        args.scenario, Path(args.out), plot=args.plot, params=vehicle_params(args.params)
    )
    print(format_summary(summary))
    print(
        f"wrote {args.out}/telemetry.csv, summary.json"
        + (", path.png, timeseries.png" if args.plot else "")
    )
    return 0


def load_scenario(path: str) -> Scenario:
    from vehicle_agent.sim.scenario import Scenario

    p = Path(path)
    try:
        data = json.loads(p.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise CliError(f"{path}: no such file") from None
    except json.JSONDecodeError as e:
        raise CliError(
            f"{path}: not valid JSON: line {e.lineno} column {e.colno}: {e.msg}"
        ) from None
    try:
        return Scenario.model_validate(data)
    except ValidationError as e:
        raise CliError(f"{path}: {describe(e)}") from None


def run_sim(
    scenario_path: str, out: Path, *, plot: bool, params: VehicleParams, quiet: bool = False
) -> dict[str, object]:
    """Simulate the scenario at `scenario_path`, write its files to `out`; its summary (what
    summary.json holds)."""
    from vehicle_agent.sim.analysis import summarize
    from vehicle_agent.sim.replay import write_csv
    from vehicle_agent.sim.simulator import DIAGNOSTIC_COLUMNS, TELEMETRY_COLUMNS, run_scenario

    scenario = load_scenario(scenario_path)
    if not quiet:
        print(
            f"simulating {scenario_path}: {scenario.duration_s:g} s at {scenario.control_hz:g} Hz, "
            f"{len(scenario.legs)} legs, {scenario.sensors.profile} sensors, {scenario.estimator}",
            flush=True,
        )
    res = run_scenario(scenario, params)
    out.mkdir(parents=True, exist_ok=True)
    write_csv(out / "telemetry.csv", TELEMETRY_COLUMNS, res.telemetry)
    write_csv(out / "diagnostics.csv", DIAGNOSTIC_COLUMNS, res.diagnostics)
    summary = summarize(res)
    (out / "summary.json").write_text(json.dumps(summary, indent=2) + "\n", encoding="utf-8")
    if plot:
        from vehicle_agent.sim.plots import plot_path, plot_timeseries

        plot_path(res, out / "path.png")
        plot_timeseries(res, out / "timeseries.png")
    return summary


def format_summary(s: dict[str, object]) -> str:
    lines = []
    for leg in s["legs"]:  # type: ignore[attr-defined]
        end = leg["end_s"]
        head = f"  leg {leg['index']} {leg['type']:5s} {leg['start_s']:7.2f} s -> " + (
            f"{end:7.2f} s" if end is not None else "   (not reached)"
        )
        extra = []
        if "lane_offset_all_m" in leg:
            lo = leg["lane_offset_all_m"]
            extra.append(
                f"wheel lane offset RMS {lo['rms'] * 100:.2f} cm, p95 {lo['p95'] * 100:.2f} cm"
            )
        if "radial_error_m" in leg:
            r_rms = leg["radial_error_m"]["rms"] * 100
            h_rms = leg["heading_error_deg"]["rms"]
            extra.append(f"radial RMS {r_rms:.2f} cm, heading RMS {h_rms:.2f} deg")
        if "speed_mps" in leg:
            sp = leg["speed_mps"]
            extra.append(f"speed {sp['mean']:.3f} m/s (ref {sp['v_ref']:g})")
        if "error_at_end" in leg:
            e = leg["error_at_end"]
            extra.append(f"error {e['position_m'] * 100:.2f} cm, {e['heading_deg']:.2f} deg")
        lines.append(head + ("  " + "; ".join(extra) if extra else ""))
    fp = s["final_pose"]
    lines.append(f"  final pose x={fp['x']:.3f} y={fp['y']:.3f} theta={fp['theta']:.4f}")  # type: ignore[index]
    if "drag_recovery_s" in s:
        lines.append(
            f"  speed back within 2 % of v_ref {s['drag_recovery_s']} s after the drag started"
        )
    rt, us = s["realtime_factor"], s["controller_step_us_median"]
    lines.append(
        f"  path {s['path_length_m']:.1f} m; {rt:.0f}x real time; controller step {us:.0f} µs"
    )
    return "\n".join(lines)

"""`agbot rehearse`: a mission driven in simulation before the vehicle leaves the yard, with
the real autopilot, the estimator and the plant; how long, how much battery, where the
wheels will damage the crop, which samples are missed and which legs cannot be driven."""

from __future__ import annotations

import argparse
import itertools
import json
import math
import time
from pathlib import Path
from typing import TYPE_CHECKING, Any

from pydantic import ValidationError

from agbot.cli._common import CliError, add_params_option, describe, vehicle_params

if TYPE_CHECKING:
    from shapely.geometry import Polygon

    from agbot.cli._common import Subparsers
    from protocol.mission import Mission
    from vehicle_agent.sim.sensors import SensorConfig

_MAX_WORKERS = 64


def add_parser(sub: Subparsers) -> None:
    p = sub.add_parser(
        "rehearse", help="drive a mission in simulation first: time, battery, damage, misses"
    )
    p.add_argument("mission", help="MISSION.json (as `agbot plan` writes it)")
    p.add_argument("--out", required=True, help="output directory")
    add_params_option(p)
    p.add_argument(
        "--sensors",
        default="realistic",
        metavar="PROFILE",
        help="ideal, realistic (the harsh profile, default) or a sensor settings JSON file",
    )
    p.add_argument("--seed", type=int, default=0, help="sensor noise seed")
    p.add_argument("--workers", type=int, default=1, help="processes (default 1)")
    p.add_argument(
        "--row-spacing", type=float, default=0.5, help="the crop's row spacing [m] (default 0.5)"
    )
    p.add_argument("--slope-deg", type=float, default=0.0, help="the field's slope [degrees]")
    p.add_argument(
        "--downhill-deg",
        type=float,
        default=0.0,
        help="the direction downhill, degrees from the local x axis (east), anticlockwise",
    )
    p.add_argument(
        "--keep-out", help="GeoJSON (WGS84) of polygons the vehicle must not enter (holes)"
    )
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from vehicle_agent.sim.rehearsal import (
        RehearsalConfig,
        planned_times,
        rehearse,
        write_outputs,
    )

    mission = _mission(args.mission)
    config = RehearsalConfig(
        row_spacing=_row_spacing(args.row_spacing, vehicle_params(args.params).track),
        params=vehicle_params(args.params),
        sensors=_sensors(args.sensors),
        seed=args.seed,
        slope_deg=_bounded(args.slope_deg, "--slope-deg", 0.0, 60.0),
        downhill_heading=math.radians(_bounded(args.downhill_deg, "--downhill-deg", -360, 360)),
        keep_out=_keep_out(args.keep_out, mission),
    )
    if not 1 <= args.workers <= _MAX_WORKERS:
        raise CliError(f"--workers: {args.workers} is not in 1..{_MAX_WORKERS}")
    n = len(mission.legs)
    print(
        f"agbot rehearse: {n} legs, planned {mission.stats.path_length_m:.0f} m in about "
        f"{mission.stats.estimated_time_s / 60:.0f} min; {args.workers} worker(s)",
        flush=True,
    )
    wall0 = time.perf_counter()
    step = max(1, n // 20)
    # the share of the planned driving done, for the time left (legs differ a hundredfold)
    planned = list(itertools.accumulate(planned_times(mission)))

    def progress(done: int, total: int, t: float) -> None:
        if done % step == 0 or done == total:
            wall = time.perf_counter() - wall0
            share = planned[done - 1] / planned[-1] if planned[-1] > 0 else done / total
            left = f", about {wall * (1.0 / share - 1.0):.0f} s left" if 0 < share < 1 else ""
            print(f"  leg {done}/{total} rehearsed ({wall:.1f} s wall{left})", flush=True)

    r = rehearse(mission, config, workers=args.workers, progress=progress)
    s = write_outputs(r, Path(args.out))
    _report(s, Path(args.out))
    return 0


def _report(s: dict[str, Any], out: Path) -> None:
    print(
        f"rehearsed: {s['duration_s'] / 60:.1f} min (planner: {s['planned_duration_s'] / 60:.1f}),"
        f" {s['distance_m']:.0f} m, {s['energy_wh']:.0f} Wh = {s['battery_used_pct']:.1f} % of"
        f" the battery{'' if s['battery_ok'] else ' (MORE THAN ITS USABLE CHARGE)'};"
        f" {len(s['legs_failed'])}/{s['legs']} legs failed,"
        f" {s['samples_reached']}/{s['samples_total']} samples reached,"
        f" lane error RMS {_cm(s['lane_error_rms_m'])}, {s['wheel_crossings']} wheel crossings;"
        f" {s['vehicle_steps']} vehicle steps in {s['wall_s']:.1f} s wall"
        f" ({s['vehicle_steps_per_s']}/s) -> {out}",
        flush=True,
    )
    for f in s["legs_failed"][:20]:
        print(f"  leg {f['seq']} ({f['kind']}) failed: {f['reason']}", flush=True)


def _cm(v: float | None) -> str:
    return "n/a" if v is None else f"{100 * v:.1f} cm"


def _mission(path: str) -> Mission:
    from protocol.mission import Mission

    try:
        text = Path(path).read_text(encoding="utf-8")
    except FileNotFoundError:
        raise CliError(f"{path}: no such file") from None
    except (OSError, UnicodeDecodeError) as e:
        raise CliError(f"{path}: cannot be read: {e}") from None
    try:
        m = Mission.model_validate_json(text)
    except ValidationError as e:
        raise CliError(f"{path}: not a mission: {describe(e)}") from None
    if not m.legs:
        raise CliError(f"{path}: the mission has no legs")
    return m


def _bounded(v: float, flag: str, lo: float, hi: float) -> float:
    if not (math.isfinite(v) and lo <= v <= hi):
        raise CliError(f"{flag}: {v} is not in [{lo:g}, {hi:g}]")
    return v


def _row_spacing(v: float, track: float) -> float:
    _bounded(v, "--row-spacing", 0.05, track)
    return v


def _sensors(text: str) -> SensorConfig:
    from vehicle_agent.sim.sensors import SensorConfig

    if text in ("ideal", "realistic"):
        return SensorConfig.model_validate(text)
    try:
        data = json.loads(Path(text).read_text(encoding="utf-8"))
        return SensorConfig.model_validate(data)
    except FileNotFoundError:
        raise CliError(f"--sensors: {text}: not ideal, realistic or a file") from None
    except json.JSONDecodeError as e:
        raise CliError(f"--sensors: {text}: not valid JSON: {e}") from None
    except ValidationError as e:
        raise CliError(f"--sensors: {text}: {describe(e)}") from None


def _keep_out(path: str | None, mission: Mission) -> tuple[Polygon, ...]:
    """The polygons of a GeoJSON file, in the mission's local frame."""
    if path is None:
        return ()
    from shapely.geometry import MultiPolygon, Polygon, shape

    from geo import Projector

    try:
        data = json.loads(Path(path).read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise CliError(f"--keep-out: {path}: no such file") from None
    except json.JSONDecodeError as e:
        raise CliError(f"--keep-out: {path}: not valid JSON: {e}") from None
    feats = data.get("features", [data]) if isinstance(data, dict) else []
    proj = Projector.from_frame(mission.frame)
    out: list[Polygon] = []
    for f in feats:
        try:
            g = shape(f.get("geometry", f))
        except (AttributeError, KeyError, TypeError, ValueError) as e:
            raise CliError(f"--keep-out: {path}: not a GeoJSON geometry: {e}") from None
        parts = g.geoms if isinstance(g, MultiPolygon) else [g]
        for part in parts:
            if not isinstance(part, Polygon) or not part.is_valid or part.is_empty:
                raise CliError(f"--keep-out: {path}: {part.geom_type} is not a valid polygon")
            local = proj.to_local(part)
            assert isinstance(local, Polygon)
            out.append(local)
    return tuple(out)

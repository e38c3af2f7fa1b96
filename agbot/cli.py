"""`agbot` subcommands. Each reports a bad input as one line naming the problem, exit code 2."""

from __future__ import annotations

import argparse
import faulthandler
import json
import math
import os
import signal
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

from pydantic import ValidationError

from protocol.vehicle import VehicleParams

if TYPE_CHECKING:
    from planner import FieldError, Loc

REPO_ROOT = Path(__file__).resolve().parents[1]
DEMO_SCENARIO = REPO_ROOT / "scenarios" / "fig7_17_four_rows.json"
DEMO_FIELD = REPO_ROOT / "tests" / "data" / "fields" / "nl_field_188.wkt"
DEMO_PLOT = REPO_ROOT / "scenarios" / "demo_plot.geojson"


class CliError(Exception):
    """A user-facing error: printed as `agbot: <message>`, exit code 2."""


def _params(path: str | None) -> VehicleParams:
    if path is None:
        return VehicleParams()
    try:
        return VehicleParams.from_file(path)
    except FileNotFoundError:
        raise CliError(f"--params: {path}: no such file") from None
    except (ValueError, ValidationError) as e:
        raise CliError(f"--params: {path}: {_describe(e)}") from None


def _describe(e: Exception) -> str:
    if isinstance(e, ValidationError):
        parts = []
        for err in e.errors()[:3]:
            loc = ".".join(str(x) for x in err["loc"])
            parts.append(f"{loc}: {err['msg']}")
        return "; ".join(parts)
    return str(e)


def cmd_replay(args: argparse.Namespace) -> int:
    from vehicle_agent.sim.replay import (
        OUTPUT_COLUMNS,
        ReplayInputError,
        read_inputs,
        replay,
        write_csv,
    )

    params = _params(args.params)
    try:
        inp = read_inputs(args.inputs)
    except ReplayInputError as e:
        raise CliError(str(e)) from None
    out = replay(inp, params, static_friction=args.static_friction == "on", max_step=args.max_step)
    write_csv(args.out, OUTPUT_COLUMNS, out)
    print(f"replayed {len(out)} rows over {out[-1, 0] - out[0, 0]:.2f} s -> {args.out}")
    return 0


def _load_scenario(path: str):  # type: ignore[no-untyped-def]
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
        raise CliError(f"{path}: {_describe(e)}") from None


def run_sim(
    scenario_path: str, out: Path, *, plot: bool, params: VehicleParams, quiet: bool = False
) -> dict[str, object]:
    from vehicle_agent.sim.analysis import summarize
    from vehicle_agent.sim.replay import write_csv
    from vehicle_agent.sim.simulator import DIAGNOSTIC_COLUMNS, TELEMETRY_COLUMNS, run_scenario

    scenario = _load_scenario(scenario_path)
    if not quiet:
        print(
            f"simulating {scenario_path}: {scenario.duration_s:g} s at {scenario.control_hz:g} Hz, "
            f"{len(scenario.legs)} legs, {scenario.sensors} sensors",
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


def cmd_sim(args: argparse.Namespace) -> int:
    summary = run_sim(args.scenario, Path(args.out), plot=args.plot, params=_params(args.params))
    print(format_summary(summary))
    print(
        f"wrote {args.out}/telemetry.csv, summary.json"
        + (", path.png, timeseries.png" if args.plot else "")
    )
    return 0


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


def server_settings(args: argparse.Namespace) -> Any:
    """The base station's settings: the environment's (AGBOT_*), then these options."""
    from server.core.config import Settings

    given = {
        "data_dir": args.data_dir,
        "host": args.host,
        "port": args.port,
        "db_url": args.db,
        "farm": args.farm,
        "zenoh_listen": [args.zenoh_listen] if args.zenoh_listen else None,
        "zenoh_connect": [args.zenoh_connect] if args.zenoh_connect else None,
        "viser_port": args.viser_port,
    }
    if args.zenoh_listen and args.zenoh_connect:
        raise CliError("--zenoh-listen and --zenoh-connect: embed a router or use one, not both")
    try:
        s = Settings(**{k: v for k, v in given.items() if v is not None})
        from protocol.transport import ZenohEndpoints

        ZenohEndpoints(listen=s.zenoh_listen, connect=s.zenoh_connect)
    except ValidationError as e:
        err = e.errors()[0]
        where = ".".join(str(x) for x in err["loc"])
        raise CliError(f"--{where.replace('_', '-')}: {err['msg']}") from None
    return s


def cmd_server(args: argparse.Namespace) -> int:
    import uvicorn

    from server.app import create_app

    s = server_settings(args)
    zenoh = s.zenoh_connect or s.zenoh_listen
    print(
        f"agbot server: http://{s.host}:{s.port}/ (API /api/v1, docs /docs); "
        f"database {s.database_url.split('://')[0]}; Zenoh "
        f"{'client of ' if s.zenoh_connect else 'router on '}{', '.join(zenoh)}"
        + (f"; 3D view http://{s.host}:{s.viser_port}/" if s.viser_port is not None else ""),
        flush=True,
    )
    uvicorn.run(create_app(s), host=s.host, port=s.port, log_level="warning")
    return 0


def cmd_demo(args: argparse.Namespace) -> int:
    if not args.offline:
        from agbot.live_demo import DemoError, DemoOptions, run_demo

        if not (args.speed > 0 and math.isfinite(args.speed)):
            raise CliError("--speed must be a positive number")
        try:
            return run_demo(
                DemoOptions(
                    out=Path(args.out),
                    field=Path(args.field) if args.field else DEMO_PLOT,
                    http_port=args.port,
                    viz_port=args.viz_port,
                    base_viz_port=args.base_viz_port,
                    speed=args.speed,
                    exit_when_done=args.exit_when_done,
                )
            )
        except DemoError as e:
            raise CliError(f"demo: {e}") from None
    if args.field is None:
        args.field = str(DEMO_FIELD)
    elif args.field == "":
        args.field = None
    out = Path(args.out)
    print("agbot demo: the thesis's four-row example (figure 7.17) on the simulated vehicle")
    summary = run_sim(str(args.scenario), out, plot=True, params=VehicleParams())
    print(format_summary(summary))
    print(
        f"figures: {out / 'path.png'}, {out / 'timeseries.png'}; telemetry: {out / 'telemetry.csv'}"
    )
    if not summary["all_legs_completed"]:
        print("agbot demo: not every leg was completed", file=sys.stderr)
        return 1
    if args.field is None:
        return 0
    print(f"\nagbot demo: the whole mission chain on {Path(args.field).name} over Zenoh")
    field_args = ["--row-spacing", "0.5", "--sowing-direction-deg", "0"]
    fs = build_parser().parse_args(
        ["field-sim", str(args.field), *field_args, "--out", str(out / "field-sim")]
    )
    code = cmd_field_sim(fs)
    print(f"map: {out / 'field-sim' / 'map.png'}; photos: {out / 'field-sim' / 'photos'}")
    return code


def _lonlat(text: str, what: str) -> tuple[float, ...]:
    try:
        vals = tuple(float(v) for v in text.split(","))
    except ValueError:
        raise CliError(f"{what}: {text!r} is not a comma-separated list of numbers") from None
    if not all(map(math.isfinite, vals)):
        raise CliError(f"{what}: {text!r} has a value that is not finite")
    return vals


def _plan(args: argparse.Namespace):  # type: ignore[no-untyped-def]
    """The plan the planner options of `args` ask for (raises CliError on bad input)."""
    from planner import FieldError, plan_mission, read_field
    from planner.sampling import read_prior
    from protocol.plan import AbLine, CropSpec, PlanOptions, SamplingSpec

    try:
        options = PlanOptions(speed=args.speed, max_area_ha=args.max_area_ha)
        ab = None
        if args.ab is not None:
            v = _lonlat(args.ab, "--ab")
            if len(v) != 4:
                raise CliError("--ab takes LON1,LAT1,LON2,LAT2")
            ab = AbLine(lon_a=v[0], lat_a=v[1], lon_b=v[2], lat_b=v[3])
        if args.sowing_direction_deg is not None and not math.isfinite(args.sowing_direction_deg):
            raise CliError("--sowing-direction-deg must be a finite number of degrees")
        crop = CropSpec(
            row_spacing=args.row_spacing,
            sowing_direction_deg=args.sowing_direction_deg,
            ab_line=ab,
            headland_m=args.headland,
        )
        sampling = SamplingSpec(
            spacing_m=args.sample_spacing, every_lanes=args.sample_every_lanes, budget=args.budget
        )
        fld = read_field(
            args.field, feature=args.feature, holes=args.hole, max_area_m2=options.max_area_m2
        )
        entry = None
        if args.entry is not None:
            e = _lonlat(args.entry, "--entry")
            if len(e) != 2:
                raise CliError("--entry takes LON,LAT")
            entry = fld.projector.point_to_local(e[0], e[1])
        prior = read_prior(args.prior, fld.projector) if args.prior else None
        if prior is not None and sampling.budget is None:
            raise CliError("--prior needs --budget (the number of samples to place)")
        params = _params(args.params)
        plan = plan_mission(
            fld, crop, params=params, sampling=sampling, options=options, entry=entry, prior=prior
        )
    except ValidationError as e:
        raise CliError(_describe(e)) from None
    except FieldError as e:
        raise CliError(_field_error(e, args)) from None
    return plan


# the flag of each planner input a FieldError can name (its `loc`)
_PLAN_FLAGS: dict[Loc, str] = {
    ("feature",): "--feature",
    ("holes",): "--hole",
    ("row_spacing",): "--row-spacing",
    ("headland_m",): "--headland",
    ("speed",): "--speed",
    ("sampling", "budget"): "--budget",
}


def _field_error(e: FieldError, args: argparse.Namespace) -> str:
    """A planner error worded with the flag it is about (`--hole zone3: ...`)."""
    match e.loc:
        case ("holes", int(k)):
            return f"--hole {args.hole[k]}: {e}"
        case loc if loc in _PLAN_FLAGS:
            return f"{_PLAN_FLAGS[loc]}: {e}"
    return str(e)


def cmd_plan(args: argparse.Namespace) -> int:
    from planner.export import plan_geojson

    plan = _plan(args)
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(plan.mission.model_dump_json(indent=1) + "\n", encoding="utf-8")
    if args.geojson:
        gj = Path(args.geojson)
        gj.parent.mkdir(parents=True, exist_ok=True)
        gj.write_text(json.dumps(plan_geojson(plan)) + "\n", encoding="utf-8")
    st = plan.mission.stats
    print(
        f"planned {len(plan.mission.legs)} legs over {st.lanes} lanes in {st.cells} cells: "
        f"{st.path_length_m:.0f} m, about {st.estimated_time_s / 60:.0f} min, "
        f"{st.samples} samples, {st.turns} turns; crop {st.cropped_area_m2 / 1e4:.2f} ha, "
        f"covered {100 * st.coverage:.1f} %, "
        f"wheel crossings of crop rows {st.wheel_crossings_in_crop} -> {out}"
    )
    return 0


def _plan_options(p: argparse.ArgumentParser) -> None:
    p.add_argument("field", help="GeoJSON or WKT boundary in WGS84")
    p.add_argument(
        "--row-spacing", type=float, required=True, help="[m]: the track divided by a whole number"
    )
    way = p.add_mutually_exclusive_group(required=True)
    way.add_argument("--sowing-direction-deg", type=float, help="degrees clockwise from north")
    way.add_argument("--ab", help="AB line LON1,LAT1,LON2,LAT2")
    p.add_argument("--headland", type=float, default=4.0, help="headland width [m] (default 4)")
    p.add_argument(
        "--sample-spacing", type=float, default=20.0, help="[m] along the lanes (default 20)"
    )
    p.add_argument(
        "--sample-every-lanes", type=int, default=4, help="sample every k-th lane (default 4)"
    )
    p.add_argument("--prior", help="prior weed map (GeoJSON with 'density'): adaptive sampling")
    p.add_argument("--budget", type=int, help="number of samples for adaptive sampling")
    p.add_argument("--entry", help="field access point LON,LAT")
    p.add_argument("--feature", help="the boundary's name in a FeatureCollection")
    p.add_argument("--hole", action="append", default=[], help="a feature to subtract (repeatable)")
    p.add_argument("--speed", type=float, default=1.0, help="speed along lanes [m/s]")
    p.add_argument("--max-area-ha", type=float, default=1000.0, help="refuse larger fields")
    p.add_argument("--params", help="vehicle parameters, TOML or JSON")


def cmd_field_sim(args: argparse.Namespace) -> int:
    from agbot.field_sim import Faults, run_field_sim

    try:
        faults = Faults.load(args.faults) if args.faults else None
    except ValueError as e:
        raise CliError(f"--faults: {e}") from None
    if not (math.isfinite(args.sowing_drift) and 0.0 <= args.sowing_drift <= 0.2):
        raise CliError(f"--sowing-drift: {args.sowing_drift} is not in [0, 0.2] m")
    plan = _plan(args)
    st = plan.mission.stats
    out = Path(args.out)
    print(
        f"agbot field-sim: {len(plan.mission.legs)} legs, {st.samples} samples, "
        f"about {st.estimated_time_s / 60:.0f} min of driving; base, router and agent on loopback",
        flush=True,
    )
    s = run_field_sim(
        plan,
        out,
        row_spacing=args.row_spacing,
        params=_params(args.params),
        seed=args.seed,
        faults=faults,
        sowing_drift=args.sowing_drift,
        row_camera=not args.no_row_camera,
        viz_port=args.viz_port if args.viz else None,
        report=lambda m: print(m, flush=True),
    )
    print(
        f"{'completed' if s['completed'] else 'NOT completed'}: {s['legs_recorded']}/"
        f"{s['legs_planned']} legs recorded by the base"
        f"{' (equal to the plan)' if s['record_equals_plan'] else ' (NOT equal to the plan)'}, "
        f"{s['photos_stored']}/{s['samples_planned']} photos stored; "
        f"{s['simulated_s']:.0f} s simulated in {s['wall_s']:.1f} s wall "
        f"({s['simulated_s_per_wall_s']}x)"
        + (f"; {s['messages_dropped']} messages dropped" if s["messages_dropped"] else "")
        + f" -> {out}"
    )
    ok = s["completed"] and s["record_equals_plan"] and s["every_sample_photographed"]
    return 0 if ok else 1


def _host_port(value: str, option: str) -> tuple[str, int]:
    host, sep, port = value.rpartition(":")
    if not sep or not host or not port.isdigit() or int(port) > 65535:
        raise CliError(f"{option} {value!r}: expected HOST:PORT")
    return host, int(port)


def cmd_fake_vehicle(args: argparse.Namespace) -> int:
    from agbot.fake_vehicle import FakeOptions, run_fake_vehicle

    mission = Path(args.mission)
    if not mission.is_file():
        raise CliError(f"mission {mission}: no such file")
    if not 0 <= args.slope_deg < 30:
        raise CliError("--slope-deg must be in [0, 30)")
    opts = FakeOptions(
        mission=mission,
        can_interface=args.can_interface,
        can_channel=args.can_channel,
        nmea_listen=_host_port(args.nmea_listen, "--nmea-listen"),
        camera_listen=_host_port(args.camera_listen, "--camera-listen"),
        row_spacing=args.row_spacing,
        slope_deg=args.slope_deg,
        downhill_deg=args.downhill_deg,
        seed=args.seed,
        trace=Path(args.trace) if args.trace else None,
    )
    try:
        run_fake_vehicle(opts)
    except (OSError, ValueError) as e:
        raise CliError(f"fake-vehicle: {e}") from None
    return 0


def agent_options(args: argparse.Namespace) -> Any:
    """The agent's options from `agbot agent`'s arguments (CliError naming what is wrong)."""
    from agbot.agent import AgentOptions
    from protocol.keys import check_id
    from protocol.transport import ZenohEndpoints
    from vehicle_agent.safety import SafetyConfig

    try:
        check_id(args.farm, "--farm")
        check_id(args.vehicle, "--vehicle")
    except ValueError as e:
        raise CliError(str(e)) from None
    if not (0 < args.hz <= 1000) or not (0 < args.speed <= 100):
        raise CliError("--hz must be in (0, 1000] and --speed in (0, 100]")
    if not args.connect:
        raise CliError("--connect ENDPOINT is needed (the base station's Zenoh router)")
    try:
        password = os.environ.get("AGBOT_ZENOH_PASSWORD") if args.zenoh_user else None
        if args.zenoh_user and not password:
            raise CliError("--zenoh-user needs its password in AGBOT_ZENOH_PASSWORD")
        endpoints = ZenohEndpoints(
            mode="client", connect=args.connect, user=args.zenoh_user, password=password
        )
    except ValueError as e:
        raise CliError(f"--connect: {e}") from None
    opts = AgentOptions(
        endpoints=endpoints,
        farm=args.farm,
        vehicle=args.vehicle,
        data_dir=Path(args.data_dir),
        platform=args.platform,
        sim_mission=Path(args.sim_mission) if args.sim_mission else None,
        can_interface=args.can_interface,
        can_channel=args.can_channel,
        nmea_port=args.nmea_port,
        nmea_baud=args.nmea_baud,
        camera_url=args.camera_url,
        camera_command=args.camera_command,
        viz_port=args.viz_port if args.viz else None,
        row_spacing=args.row_spacing,
        hz=args.hz,
        speed=args.speed,
        seed=args.seed,
        wait_for_mission_s=args.wait_for_mission,
        safety=SafetyConfig(link_timeout_s=args.link_timeout, auto_resume_on_link=args.auto_resume),
        params=_params(args.params),
    )
    if args.wait_for_mission <= 0:
        raise CliError("--wait-for-mission must be a positive number of seconds")
    return opts


def cmd_agent(args: argparse.Namespace) -> int:
    from agbot.agent import AgentError, run_agent

    opts = agent_options(args)
    Path(args.data_dir).mkdir(parents=True, exist_ok=True)
    try:
        out = run_agent(opts, report=lambda m: print(m, flush=True))
    except AgentError as e:
        raise CliError(str(e)) from None
    loop = out["loop"]
    print(
        f"{'completed' if out['completed'] else 'NOT completed'} ({out['mode']}): "
        f"{out['photos']} photos, {out['simulated_s']:.0f} s in {out['wall_s']:.1f} s wall; "
        f"loop jitter p50 {loop.get('jitter_p50_ms', 0):.2f} ms, "
        f"p99 {loop.get('jitter_p99_ms', 0):.2f} ms, overruns {loop.get('overruns', 0)}"
    )
    return 0 if out["completed"] else 1


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="agbot", description="Autonomous weed-mapping robot: model, control, simulation."
    )
    sub = p.add_subparsers(dest="command", required=True)

    r = sub.add_parser("replay", help="open-loop model run of recorded inputs (thesis figure 5.5)")
    r.add_argument("inputs", help="CSV with columns t,V1,V2,V3,V4,beta1,beta2 [x,y,theta on row 1]")
    r.add_argument("--out", required=True, help="output CSV")
    r.add_argument("--static-friction", choices=("on", "off"), default="on")
    r.add_argument("--params", help="vehicle parameters, TOML or JSON")
    r.add_argument(
        "--max-step", type=float, default=0.01, help="largest integration step [s] (default 0.01)"
    )
    r.set_defaults(func=cmd_replay)

    s = sub.add_parser("sim", help="closed-loop simulation of a scenario")
    s.add_argument("scenario", help="scenario JSON")
    s.add_argument("--out", required=True, help="output directory")
    s.add_argument("--plot", action="store_true", help="also write PNG figures")
    s.add_argument("--params", help="vehicle parameters, TOML or JSON")
    s.set_defaults(func=cmd_sim)

    pl = sub.add_parser("plan", help="plan a field: lanes, turns and samples as a mission")
    _plan_options(pl)
    pl.add_argument("--out", required=True, help="mission JSON")
    pl.add_argument("--geojson", help="also write the plan as GeoJSON (WGS84)")
    pl.set_defaults(func=cmd_plan)

    fs = sub.add_parser(
        "field-sim", help="plan a field and run the mission: base, Zenoh and a simulated vehicle"
    )
    _plan_options(fs)
    fs.add_argument("--out", required=True, help="output directory")
    fs.add_argument("--seed", type=int, default=0, help="sensor noise and ground seed")
    fs.add_argument("--faults", help='FAULTS.json: {"drop_rate": 0.05, "seed": 1}')
    fs.add_argument(
        "--sowing-drift",
        type=float,
        default=0.0,
        metavar="M",
        help="rows sown off the plan by about M metres (seeded by --seed); 0: as planned",
    )
    fs.add_argument(
        "--no-row-camera",
        action="store_true",
        help="drive the lanes on the plan's lines only, without the crop-row camera",
    )
    fs.add_argument("--viz", action="store_true", help="serve the live 3D view (viser)")
    fs.add_argument("--viz-port", type=int, default=8081)
    fs.set_defaults(func=cmd_field_sim)

    ag = sub.add_parser("agent", help="the vehicle's agent: a real-time loop against a base")
    ag.add_argument("--connect", action="append", metavar="ENDPOINT", help="Zenoh router")
    ag.add_argument(
        "--zenoh-user",
        help="the vehicle's Zenoh user (POST /vehicles gives it); the password from the "
        "environment, AGBOT_ZENOH_PASSWORD, so that it is not in the process list",
    )
    ag.add_argument("--farm", required=True)
    ag.add_argument("--vehicle", required=True)
    ag.add_argument("--data-dir", required=True, help="where the agent persists its progress")
    ag.add_argument("--platform", choices=["sim", "hardware"], default="sim")
    ag.add_argument(
        "--mission",
        "--sim-mission",
        dest="sim_mission",
        help="the plan's mission.json (frame, geofence; the sim's field); without it the "
        "plan comes from the base; the legs always do",
    )
    ag.add_argument("--can-interface", default="socketcan", help="hardware: python-can interface")
    ag.add_argument("--can-channel", default="can0", help="hardware: CAN channel")
    ag.add_argument("--nmea-port", default="/dev/ttyUSB0", help="hardware: GPS/compass serial")
    ag.add_argument("--nmea-baud", type=int, default=115200)
    ag.add_argument("--camera-url", help="hardware: the sample camera's HTTP snapshot URL")
    ag.add_argument(
        "--camera-command",
        help="hardware: a capture command writing the image to {out}, e.g. "
        "'gphoto2 --capture-image-and-download --filename {out}'",
    )
    ag.add_argument("--row-spacing", type=float, default=0.5, help="sim: the field's rows [m]")
    ag.add_argument("--hz", type=float, default=50.0, help="control loop rate")
    ag.add_argument(
        "--speed", type=float, default=1.0, help="sim: simulated seconds per wall second"
    )
    ag.add_argument("--seed", type=int, default=0)
    ag.add_argument("--link-timeout", type=float, default=2.0, help="stop after this [s]")
    ag.add_argument("--auto-resume", action="store_true", help="resume when the link is back")
    ag.add_argument("--wait-for-mission", type=float, default=60.0, metavar="S")
    ag.add_argument("--params", help="vehicle parameters, TOML or JSON")
    ag.add_argument("--viz", action="store_true", help="serve the live 3D view (viser)")
    ag.add_argument("--viz-port", type=int, default=8081)
    ag.set_defaults(func=cmd_agent)

    sv = sub.add_parser("server", help="the base station: REST API, Zenoh bridge, jobs")
    sv.add_argument("--data-dir", help="database, photos and progress (AGBOT_DATA_DIR)")
    sv.add_argument("--host", help="listen address (default 127.0.0.1)")
    sv.add_argument("--port", type=int, help="HTTP port (default 8000)")
    sv.add_argument("--db", help="SQLAlchemy URL; default SQLite in the data directory")
    sv.add_argument("--farm", help="the farm id in the Zenoh keys")
    sv.add_argument("--zenoh-listen", help="embed a router listening here (tcp/0.0.0.0:7447)")
    sv.add_argument("--zenoh-connect", help="use an external router (zenohd) here instead")
    sv.add_argument(
        "--viser-port", type=int, help="the 3D view of the running jobs (AGBOT_VISER_PORT)"
    )
    sv.set_defaults(func=cmd_server)

    fv = sub.add_parser(
        "fake-vehicle",
        help="the vehicle's hardware simulated in a process: CAN wheels, NMEA, a camera",
    )
    fv.add_argument("mission", help="the mission.json the agent drives (frame, set-off, rows)")
    fv.add_argument("--can-interface", default="udp_multicast")
    fv.add_argument("--can-channel", default="239.74.163.2")
    fv.add_argument("--nmea-listen", default="127.0.0.1:0", help="HOST:PORT for the NMEA")
    fv.add_argument("--camera-listen", default="127.0.0.1:0", help="HOST:PORT for the camera")
    fv.add_argument("--row-spacing", type=float, default=0.5)
    fv.add_argument("--slope-deg", type=float, default=0.0)
    fv.add_argument("--downhill-deg", type=float, default=0.0, help="counter-clockwise from east")
    fv.add_argument("--seed", type=int, default=0)
    fv.add_argument("--trace", help="write the true trajectory here (CSV) at the end")
    fv.set_defaults(func=cmd_fake_vehicle)

    d = sub.add_parser(
        "demo",
        help="the whole system: base station and a simulated vehicle over Zenoh, one job",
    )
    d.add_argument("--out", default="artifacts/demo")
    d.add_argument("--port", type=int, default=8000, help="the base station's HTTP port")
    d.add_argument("--viz-port", type=int, default=8081, help="the vehicle's 3D view")
    d.add_argument("--base-viz-port", type=int, default=8082, help="the base station's")
    d.add_argument("--speed", type=float, default=10.0, help="simulated time per wall time")
    d.add_argument(
        "--exit-when-done", action="store_true", help="stop once the job is done and mapped"
    )
    d.add_argument(
        "--offline",
        action="store_true",
        help="instead: the thesis's four-row scenario, then the mission chain in one process",
    )
    d.add_argument("--scenario", default=str(DEMO_SCENARIO), help="(--offline)")
    d.add_argument(
        "--field",
        default=None,
        help=f"the job's field (default {DEMO_PLOT.name}; --offline: {DEMO_FIELD.name}, "
        "'' to skip the chain)",
    )
    d.set_defaults(func=cmd_demo)
    return p


def main(argv: Sequence[str] | None = None) -> int:
    if hasattr(signal, "SIGUSR1") and argv is None:
        # `kill -USR1 <pid>` prints every thread's stack: how a hung process is diagnosed
        faulthandler.register(signal.SIGUSR1, all_threads=True)
    args = build_parser().parse_args(argv)
    if getattr(args, "max_step", 1.0) <= 0:
        print("agbot: --max-step must be positive", file=sys.stderr)
        return 2
    try:
        return int(args.func(args))
    except CliError as e:
        print(f"agbot: {e}", file=sys.stderr)
        return 2

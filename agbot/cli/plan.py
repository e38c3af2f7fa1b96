"""`agbot plan`: a field planned into lanes, turns and samples, written as a mission."""

from __future__ import annotations

import argparse
import json
import math
from pathlib import Path
from typing import TYPE_CHECKING

from pydantic import ValidationError

from agbot.cli._common import CliError, add_params_option, describe, vehicle_params

if TYPE_CHECKING:
    from agbot.cli._common import Subparsers
    from planner import FieldError, Loc
    from planner.mission import Plan


def add_parser(sub: Subparsers) -> None:
    pl = sub.add_parser("plan", help="plan a field: lanes, turns and samples as a mission")
    add_plan_options(pl)
    pl.add_argument("--out", required=True, help="mission JSON")
    pl.add_argument("--geojson", help="also write the plan as GeoJSON (WGS84)")
    pl.add_argument(
        "--plot", help="also draw the plan as a PNG: field, lanes, turns, samples, scale bar"
    )
    pl.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from planner.export import plan_geojson

    plan = plan_from_args(args)
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(plan.mission.model_dump_json(indent=1) + "\n", encoding="utf-8")
    if args.geojson:
        gj = Path(args.geojson)
        gj.parent.mkdir(parents=True, exist_ok=True)
        gj.write_text(json.dumps(plan_geojson(plan)) + "\n", encoding="utf-8")
    if args.plot:
        if not args.plot.endswith(".png"):
            raise CliError(f"--plot {args.plot}: name the file .png")
        plot_plan(plan, Path(args.plot), title=Path(args.field).name)
    st = plan.mission.stats
    print(
        f"planned {len(plan.mission.legs)} legs, {st.mode}: {st.lanes_driven} of {st.lanes} "
        f"lanes in {st.cells} cells, {st.path_length_m:.0f} m, about "
        f"{st.estimated_time_s / 60:.0f} min, "
        f"{st.samples} samples, {st.turns} turns; crop {st.cropped_area_m2 / 1e4:.2f} ha, "
        f"covered {100 * st.coverage:.1f} %, "
        f"wheel crossings of crop rows {st.wheel_crossings_in_crop} -> {out}"
    )
    return 0


# how each kind of the plan's GeoJSON is drawn: colour, line width, legend label
_KINDS = {
    "crop_row": ("#3c8c3c", 0.4, "crop rows"),
    "lane": ("#2f6fd0", 1.2, "lanes driven (wheels between the rows)"),
    "turn": ("#d07000", 1.2, "turns"),
    "transition": ("#8a5a00", 1.0, "transits"),
}


def plot_plan(plan: Plan, path: Path, *, title: str) -> None:
    """The plan in the field's local metres (x east, y north): boundary and headland, crop
    rows, lanes, turns and transits and the samples, with a legend and a scale bar."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.patches import Polygon as Patch

    from geo import Projector
    from planner.export import plan_geojson

    proj = Projector.from_frame(plan.mission.frame)

    def local(coords: list[list[float]]) -> list[tuple[float, float]]:
        return [proj.point_to_local(lon, lat) for lon, lat in coords]

    fig, ax = plt.subplots(figsize=(9, 7))
    feats = plan_geojson(plan)["features"]
    labelled: set[str] = set()
    for f in feats:
        kind, g = f["properties"]["kind"], f["geometry"]
        if g["type"] == "Polygon" and kind in ("boundary", "headland"):
            edge = "#1d3b1d" if kind == "boundary" else "#8a5a00"
            label = "field boundary" if kind == "boundary" else "headland edge"
            for k, ring in enumerate(g["coordinates"]):
                ax.add_patch(Patch(local(ring), closed=True, fill=kind == "boundary" and k == 0,
                                   facecolor="#f2efe2", edgecolor=edge, lw=1.5,
                                   ls="-" if kind == "boundary" else "--",
                                   label=label if k == 0 else None, zorder=1))  # fmt: skip
        elif g["type"] == "LineString" and kind in _KINDS:
            colour, lw, label = _KINDS[kind]
            if kind == "lane" and not f["properties"].get("driven", True):
                colour, lw, label = "#a9c4ec", 0.6, "lanes not driven"
            xs, ys = zip(*local(g["coordinates"]), strict=True)
            ax.plot(xs, ys, color=colour, lw=lw, zorder=2,
                    label=label if label not in labelled else None)  # fmt: skip
            labelled.add(label)
    samples = [proj.point_to_local(*f["geometry"]["coordinates"]) for f in feats
               if f["properties"]["kind"] == "sample"]  # fmt: skip
    if samples:
        ax.plot(*zip(*samples, strict=True), "o", ms=6, mfc="white", mec="#c00000", mew=1.5,
                zorder=3, label=f"samples ({len(samples)})")  # fmt: skip
    ax.set_aspect("equal")
    ax.autoscale()
    ax.set_xlabel("east [m]")
    ax.set_ylabel("north [m]")
    st = plan.mission.stats
    ax.set_title(f"{title}: {len(plan.mission.legs)} legs, {st.path_length_m:.0f} m, "
                 f"{st.samples} samples, {st.turns} turns")  # fmt: skip
    # a scale bar: a round length about a fifth of the width, bottom left
    x0, x1 = ax.get_xlim()
    y0, y1 = ax.get_ylim()
    raw = (x1 - x0) / 5
    bar = min((m * 10**e for e in range(-1, 5) for m in (1, 2, 5)), key=lambda v: abs(v - raw))
    bx, by = x0 + 0.04 * (x1 - x0), y0 + 0.05 * (y1 - y0)
    ax.plot([bx, bx + bar], [by, by], color="black", lw=3, zorder=5)
    ax.text(bx + bar / 2, by + 0.015 * (y1 - y0), f"{bar:g} m", ha="center", va="bottom")
    ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=8)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=130)
    plt.close(fig)


def add_plan_options(p: argparse.ArgumentParser) -> None:
    """The planner's options (`plan` and `field-sim` take them)."""
    p.add_argument("field", help="GeoJSON or WKT boundary in WGS84")
    p.add_argument(
        "--row-spacing", type=float, required=True, help="[m]: the track divided by a whole number"
    )
    way = p.add_mutually_exclusive_group(required=True)
    way.add_argument(
        "--sowing-direction-deg",
        type=float,
        help="a true bearing: degrees clockwise from true north",
    )
    way.add_argument("--ab", help="AB line LON1,LAT1,LON2,LAT2")
    p.add_argument("--headland", type=float, default=4.0, help="headland width [m] (default 4)")
    p.add_argument(
        "--sample-spacing", type=float, default=20.0, help="[m] along the lanes (default 20)"
    )
    p.add_argument("--sample-every-lanes", type=int, help="sample every k-th lane (default 4)")
    p.add_argument(
        "--sample-across",
        type=float,
        metavar="M",
        help="sampled lanes about M m apart (whole lanes)",
    )
    p.add_argument(
        "--sample-pattern",
        choices=("grid", "staggered"),
        default="grid",
        help="staggered: every other sampled lane half a spacing on (default grid)",
    )
    p.add_argument(
        "--mode",
        choices=("sampling", "coverage"),
        help="sampling (the default): drive only the lanes with samples; coverage: every lane",
    )
    p.add_argument("--prior", help="prior weed map (GeoJSON with 'density'): adaptive sampling")
    p.add_argument("--budget", type=int, help="number of samples for adaptive sampling")
    p.add_argument("--entry", help="field access point LON,LAT")
    p.add_argument("--feature", help="the boundary's name in a FeatureCollection")
    p.add_argument("--hole", action="append", default=[], help="a feature to subtract (repeatable)")
    p.add_argument("--speed", type=float, default=1.0, help="speed along lanes [m/s]")
    p.add_argument("--max-area-ha", type=float, default=1000.0, help="refuse larger fields")
    add_params_option(p)


def _lonlat(text: str, what: str) -> tuple[float, ...]:
    try:
        vals = tuple(float(v) for v in text.split(","))
    except ValueError:
        raise CliError(f"{what}: {text!r} is not a comma-separated list of numbers") from None
    if not all(map(math.isfinite, vals)):
        raise CliError(f"{what}: {text!r} has a value that is not finite")
    return vals


def plan_from_args(args: argparse.Namespace) -> Plan:
    """The plan the planner options of `args` ask for (raises CliError on bad input)."""
    from planner import FieldError, plan_mission, read_field
    from planner.sampling import read_prior
    from protocol.plan import AbLine, CropSpec, PlanOptions, SamplingSpec

    try:
        options = PlanOptions(speed=args.speed, max_area_ha=args.max_area_ha, mode=args.mode)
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
        across = {} if args.sample_across is None else {"across_m": args.sample_across}
        every = {} if args.sample_every_lanes is None else {"every_lanes": args.sample_every_lanes}
        if across and every:
            raise CliError("--sample-every-lanes and --sample-across: give one or the other")
        sampling = SamplingSpec(
            spacing_m=args.sample_spacing,
            budget=args.budget,
            pattern=args.sample_pattern,
            **every,
            **across,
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
        params = vehicle_params(args.params)
        plan = plan_mission(
            fld, crop, params=params, sampling=sampling, options=options, entry=entry, prior=prior
        )
    except ValidationError as e:
        raise CliError(describe(e)) from None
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
    ("sampling", "spacing_m"): "--sample-spacing",
    ("mode",): "--mode",
}


def _field_error(e: FieldError, args: argparse.Namespace) -> str:
    """A planner error worded with the flag it is about (`--hole zone3: ...`)."""
    match e.loc:
        case ("holes", int(k)):
            return f"--hole {args.hole[k]}: {e}"
        case loc if loc in _PLAN_FLAGS:
            return f"{_PLAN_FLAGS[loc]}: {e}"
    return str(e)

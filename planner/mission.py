"""From a field and a crop to a Mission: ordered potential-function legs, in stages.

    lanes (rows, lanes, cells) -> headland (free space, lane ends) -> order (a route of
    cells) -> legs (potentials, path pieces, waypoints) -> stats

The vehicle keeps one body heading, the sowing direction, all mission long; each stage's module
says how it does its part.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

from shapely.geometry.base import BaseGeometry

from planner.field import Field, FieldError
from planner.headland import Clearance, Footprint, Headland, headland_strip, lane_ends
from planner.lanes import Layout, Point, crop_layout, cropped_area
from planner.legs import Legs, PathPiece, build_legs
from planner.limits import PlanLimits
from planner.order import FastestOrder, Order, Task
from planner.sampling import Prior, Sample, place_samples
from planner.stats import mission_stats
from planner.timing import TimeModel, braking_distance_m
from protocol.geometry import Pose2D
from protocol.mission import Geofence, Mission, MissionStats
from protocol.plan import CropSpec, MissionMode, PlanOptions, SamplingSpec
from protocol.potentials import LinePotential, PointPotential
from protocol.vehicle import VehicleParams


@dataclass
class Plan:
    mission: Mission
    field: Field
    layout: Layout
    samples: list[Sample]
    pieces: list[PathPiece] = dataclasses.field(default_factory=list)
    headland: BaseGeometry | None = None
    start: tuple[float, float] = (0.0, 0.0)  # where the vehicle sets off (local frame)
    driven: tuple[int, ...] = ()  # the positions in `layout.lanes` of the lanes driven


def plan_mission(
    fld: Field,
    crop: CropSpec,
    *,
    params: VehicleParams | None = None,
    sampling: SamplingSpec | None = None,
    options: PlanOptions | None = None,
    entry: Point | None = None,
    prior: Prior | None = None,
    order: Order = FastestOrder(),  # noqa: B008 (frozen and stateless: safe to share)
    limits: PlanLimits = PlanLimits(),  # noqa: B008 (frozen)
) -> Plan:
    """Plan the whole field. `entry` is the field access point in the local frame (default: the
    boundary's first vertex); `order` picks the order of cells and lanes. In sampling mode
    (`options.mode`; the default when `sampling` is given) only the lanes that hold samples
    are driven, in coverage mode every lane. `limits` bound the work: estimated and checked
    before anything is built, and the time checked between the stages."""
    params = params or VehicleParams()
    options = options or PlanOptions()
    mode: MissionMode = options.mode or ("sampling" if sampling is not None else "coverage")
    _check_feasible(fld, params, options)
    _check_sampling(sampling, params, options, mode)
    limits.check(fld, crop, track=params.track, sampling=sampling)
    deadline = limits.deadline()
    fp = Footprint.of(params)
    clearance = Clearance.of(fp, margin_m=options.margin_m)
    cropped = cropped_area(
        fld.boundary, headland=crop.headland_m, hole_padding=clearance.hole_padding
    )
    headland = Headland(fld.boundary, cropped, clearance)
    lay = crop_layout(
        cropped, crop, projector=fld.projector, track=params.track, can_join=headland.free.clear
    )
    deadline.check("the crop layout")
    samples = place_samples(
        lay, sampling, prior, track=params.track, max_samples=options.max_samples
    )
    if mode == "sampling" and not samples:
        raise FieldError(
            "the sample design places no sample in the cropped area", loc=("sampling", "spacing_m")
        )
    deadline.check("the samples")
    start = headland.set_off(entry)
    # along an edge nearly parallel to the rows the crop is left slowly: search far (the free
    # space bounds it)
    ends = lane_ends(lay, headland, reach=8.0 * (crop.headland_m + fp.length))
    times = TimeModel.of(params, speed=options.speed)
    wanted = tuple(sorted({s.lane for s in samples})) if mode == "sampling" else None
    stops: dict[int, list[float]] = {}
    for smp in samples:
        stops.setdefault(smp.lane, []).append(smp.along)
    route = order(Task(lay, ends, start, wanted, times, stops))
    route.check(lay, wanted)
    deadline.check("the order of the lanes")
    legs = build_legs(
        route,
        layout=lay,
        ends=ends,
        paths=headland.routes,
        samples=samples,
        start=start,
        params=params,
        options=options,
    )
    deadline.check("the legs")
    stats = mission_stats(
        lay, route, legs.pieces, params=params, times=times, samples=len(samples), mode=mode
    )
    mission = _mission(fld, legs, stats, start)
    strip = headland_strip(fld.boundary, crop.headland_m)
    return Plan(mission, fld, lay, samples, legs.pieces, strip, start, tuple(route.driven(lay)))


def _check_feasible(fld: Field, params: VehicleParams, options: PlanOptions) -> None:
    if fld.area_m2 > options.max_area_m2:
        raise FieldError(
            f"the field is {fld.area_m2 / 1e4:.1f} ha, over the limit of {options.max_area_ha:g} ha"
        )
    v_top = params.r_w * (params.d1 * params.voltage_max - params.tau_s0) / params.d2
    if options.speed > v_top:
        raise FieldError(
            f"speed {options.speed:g} m/s is over the vehicle's top speed ({v_top:.2f} m/s)",
            loc=("speed",),
        )


def _check_sampling(
    sampling: SamplingSpec | None, params: VehicleParams, options: PlanOptions, mode: MissionMode
) -> None:
    if mode == "sampling" and sampling is None:
        raise FieldError("sampling mode needs a sample design", loc=("mode",))
    if sampling is None or sampling.budget is not None:
        return
    stop = braking_distance_m(params, speed=options.speed)
    if sampling.spacing_m < stop:
        raise FieldError(
            f"samples {sampling.spacing_m:g} m apart are closer than the vehicle's stopping "
            f"distance at {options.speed:g} m/s ({stop:.2f} m)",
            loc=("sampling", "spacing_m"),
        )


def _mission(fld: Field, legs: Legs, stats: MissionStats, start: Point) -> Mission:
    fence = Geofence(boundary=[(round(x, 3), round(y, 3)) for x, y in fld.boundary.exterior.coords])
    first = legs.legs[0].potential
    theta = (
        first.target.theta
        if isinstance(first, PointPotential)
        else first.heading
        if isinstance(first, LinePotential)
        else 0.0
    )
    return Mission(
        frame=fld.projector.frame,
        legs=legs.legs,
        waypoints=legs.waypoints,
        stats=stats,
        geofence=fence,
        set_off=Pose2D(x=start[0], y=start[1], theta=theta),  # facing its first leg
    ).with_id()

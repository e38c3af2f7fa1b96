"""A job's plan as the planning workers make it (server/workers.py): plain data in, plain
data out, nothing of the database, so that it runs in a process of its own."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Any

from planner import Plan, field_from_input, plan_geojson, plan_mission
from planner.limits import PlanLimits
from planner.sampling import Prior
from protocol.mission import Mission
from protocol.plan import CropSpec, FieldInput, PlanOptions, SamplingSpec
from protocol.vehicle import VehicleParams
from server.schemas import JobCreate, JobPreview


@dataclass(frozen=True)
class PlanInput:
    """What one plan needs: the stored field (WGS84 GeoJSON), the job as asked, the prior
    map of adaptive sampling, and the job id that names the mission (None: a preview)."""

    boundary: dict[str, Any]
    holes: list[Any]
    field_name: str
    spec: JobCreate
    prior: Prior | None = None
    run: str | None = None
    limits: PlanLimits = PlanLimits()  # noqa: RUF009 (frozen)


@dataclass(frozen=True)
class PlanOutput:
    """The plan as stored and shown: the mission (as JSON), its statistics with the energy
    it needs, and the plan's GeoJSON."""

    mission: dict[str, Any] | None  # None for a preview (nothing stores it)
    stats: dict[str, Any]
    geojson: dict[str, Any]


def with_energy(stats: dict[str, Any], params: VehicleParams | None = None) -> dict[str, Any]:
    """A plan's statistics with the battery energy it needs (`energy_wh`), that as a share of
    the battery (`battery_pct`), the usable charge (`usable_wh`: the battery less its reserve)
    and whether it fits in that (`battery_ok`), from the vehicle parameters' energy figures
    (protocol.vehicle)."""
    p = params or VehicleParams()
    wh = p.mission_energy_wh(
        float(stats.get("path_length_m") or 0.0), float(stats.get("estimated_time_s") or 0.0)
    )
    return {
        **stats,
        "energy_wh": round(wh, 1),
        "battery_pct": round(100.0 * wh / p.battery_wh, 1),
        "usable_wh": round(p.usable_wh, 1),
        "battery_ok": wh <= p.usable_wh,
    }


def plan_spec(inp: PlanInput) -> Plan:
    """The plan of `inp.spec` on the field (samples placed by the prior when the spec asks for
    adaptive sampling); FieldError if it cannot be made, or asks for too much."""
    spec = inp.spec
    crop = CropSpec(
        row_spacing=spec.row_spacing,
        sowing_direction_deg=spec.sowing_direction_deg,
        ab_line=spec.ab_line,
        headland_m=spec.headland_m,
    )
    adaptive = spec.sampling.adaptive
    across = spec.sampling.across_m
    prior = inp.prior
    sampling = SamplingSpec(
        spacing_m=spec.sampling.spacing_m,
        pattern=spec.sampling.pattern,
        budget=adaptive.budget if adaptive is not None and prior is not None else None,
        **(
            {"across_m": across}
            if across is not None
            else {"every_lanes": spec.sampling.every_lanes}
        ),
    )
    fld = field_from_input(FieldInput(geometry=inp.boundary, holes=inp.holes, name=inp.field_name))
    return plan_mission(
        fld,
        crop,
        sampling=sampling,
        options=PlanOptions(speed=spec.speed, mode=spec.mode),
        prior=prior if adaptive is not None else None,
        limits=inp.limits,
    )


def make_plan(inp: PlanInput) -> PlanOutput:
    """The worker's task: the plan, its mission named by the job (`inp.run`; the same plan
    run by another job is another mission, its own id, progress and photos)."""
    made = plan_spec(inp)
    mission: Mission = made.mission
    if inp.run is not None:
        mission = mission.model_copy(update={"run": inp.run}).with_id()
        made = dataclasses.replace(made, mission=mission)
    return PlanOutput(
        mission=mission.model_dump(mode="json") if inp.run is not None else None,
        stats=with_energy(mission.stats.model_dump(mode="json")),
        geojson=plan_geojson(made),
    )


def make_preview(inp: PlanInput) -> bytes:
    """The worker's task for a preview: the answer itself, JobPreview's JSON. It is megabytes
    on a large field: rendered (and then sent as bytes) here, not by the server, where a dump
    or an unpickling of that size holds the GIL and stalls its event loop for as long."""
    out = make_plan(inp)
    return JobPreview(stats=out.stats, plan=out.geojson).model_dump_json().encode()

"""Figures of a mission's run against its plan, from the vehicle's true-state telemetry
(rows in `TELEMETRY_COLUMNS` order, every control tick)."""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from planner.mission import Plan
from protocol.mission import MissionLeg
from protocol.potentials import LinePotential
from protocol.vehicle import VehicleParams
from vehicle_agent.sim.analysis import Stats, wheel_lane_offsets, wheel_positions
from vehicle_agent.sim.camera import SowingDrift, World
from vehicle_agent.sim.simulator import TELEMETRY_COLUMNS


def lane_tracking(
    tel: NDArray[np.float64],
    legs: list[MissionLeg],
    params: VehicleParams,
    world: World | None = None,
) -> Stats:
    """Every wheel's offset from its inter-row lane as sown (`world`'s rows) over all lane
    legs (true state): RMS, p95 and max [m]."""
    leg_col = tel[:, TELEMETRY_COLUMNS.index("leg")].astype(int)
    offsets = []
    for leg in legs:
        if leg.kind == "lane" and isinstance(leg.potential, LinePotential):
            rows = tel[leg_col == leg.seq]
            if rows.size:
                off = wheel_lane_offsets(rows, leg.potential, params)
                if world is not None and world.drift != SowingDrift():
                    off = off - _drift_across(rows, leg.potential, params, world)
                offsets.append(off)
    if not offsets:
        return Stats(math.nan, math.nan, math.nan)
    return Stats.of(np.concatenate(offsets))


def _drift_across(
    rows: NDArray[np.float64], lane: LinePotential, params: VehicleParams, world: World
) -> NDArray[np.float64]:
    """The sowing drift at each wheel, (m, 4), across the lane towards its left normal (the
    world's rows run along the lanes, one way or the other)."""
    wx, wy = wheel_positions(rows[:, 1], rows[:, 2], rows[:, 3], params)
    h = world.heading
    sign = 1.0 if math.cos(lane.heading - h) >= 0.0 else -1.0
    out: NDArray[np.float64] = sign * world.drift.at(math.cos(h) * wx + math.sin(h) * wy)
    return out


def off_path(plan: Plan, tel: NDArray[np.float64]) -> dict[str, float]:
    """How far the vehicle's centre (true state, every 10th tick) got from the planned path
    [m], the worst per kind of leg (lane, turn, transition)."""
    import shapely
    from shapely.geometry import MultiLineString

    rows = tel[::10]
    paths = MultiLineString([p.path for p in plan.pieces if len(p.path) >= 2])
    d = np.asarray(shapely.distance(shapely.points(rows[:, 1], rows[:, 2]), paths), dtype=float)
    kinds = np.array([leg.kind for leg in plan.mission.legs])
    kind_of = kinds[rows[:, TELEMETRY_COLUMNS.index("leg")].astype(int)]
    return {k: round(float(d[kind_of == k].max()), 4) for k in sorted(set(kind_of.tolist()))}


def wheels_outside(plan: Plan, tel: NDArray[np.float64], params: VehicleParams) -> int:
    """How many ticks (of every 10th) had a wheel outside the field or inside a hole."""
    import shapely

    rows = tel[::10]
    wx, wy = wheel_positions(rows[:, 1], rows[:, 2], rows[:, 3], params)
    inside = shapely.contains_xy(plan.field.boundary, wx.ravel(), wy.ravel()).reshape(wx.shape)
    return int((~inside.all(axis=1)).sum())

"""Figures computed from a simulation's true-state telemetry."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from protocol.geometry import wrap_angle
from protocol.potentials import ArcPotential, LinePotential, PointPotential
from protocol.vehicle import VehicleParams
from vehicle_agent.sim.simulator import SimResult

Array = NDArray[np.float64]
Mask = NDArray[np.bool_]


def wheel_positions(x: Array, y: Array, theta: Array, params: VehicleParams) -> tuple[Array, Array]:
    """Wheel contact points in N, each (n, 4), from poses (n,)."""
    k = np.array([w.kappa for w in params.wheels])
    g = np.array([w.gamma for w in params.wheels])
    a = theta[:, None] + g[None, :]
    return x[:, None] + k * np.cos(a), y[:, None] + k * np.sin(a)


def lane_offsets(res: SimResult, line: LinePotential, mask: Mask) -> Array:
    """Each wheel's signed offset from its inter-row lane (y_i - delta_i), shape (m, 4)."""
    return wheel_lane_offsets(res.telemetry[mask], line, res.params)


def wheel_lane_offsets(tel: Array, line: LinePotential, params: VehicleParams) -> Array:
    """Each wheel's signed offset from its lane, (m, 4), for telemetry rows (m, >= 4) in
    TELEMETRY_COLUMNS order (t, x, y, theta, ...)."""
    wx, wy = wheel_positions(tel[:, 1], tel[:, 2], tel[:, 3], params)
    h = line.heading
    lat = -math.sin(h) * (wx - line.origin.x) + math.cos(h) * (wy - line.origin.y)
    out: Array = lat - np.array(line.lane_offsets)[None, :]
    return out


def arc_errors(res: SimResult, arc: ArcPotential, mask: Mask) -> tuple[Array, Array]:
    """Radial error r - r0 [m] and heading error to the travel tangent [rad], each (m,)."""
    t = res.telemetry[mask]
    rx, ry = t[:, 1] - arc.center.x, t[:, 2] - arc.center.y
    r = np.hypot(rx, ry)
    psi = np.arctan2(ry, rx)
    tangent = psi + arc.direction * 0.5 * math.pi + arc.heading_offset
    eh = np.remainder(t[:, 3] - tangent + math.pi, 2 * math.pi) - math.pi
    return r - arc.radius, eh


@dataclass(frozen=True)
class Stats:
    rms: float
    p95: float
    max: float

    @classmethod
    def of(cls, v: Array) -> Stats:
        a = np.abs(np.asarray(v, dtype=float)).ravel()
        if a.size == 0:
            return cls(math.nan, math.nan, math.nan)
        return cls(float(np.sqrt(np.mean(a * a))), float(np.percentile(a, 95)), float(a.max()))

    def as_dict(self) -> dict[str, float]:
        return {"rms": self.rms, "p95": self.p95, "max": self.max}


def leg_mask(
    res: SimResult, index: int, *, skip_s: float = 0.0, until_s: float | None = None
) -> Mask:
    """Rows of leg `index`, after skipping its first `skip_s` seconds."""
    t = res.column("t")
    m: Mask = np.asarray(res.column("leg") == index)
    if m.any():
        t0 = t[m][0]
        m &= t >= t0 + skip_s
    if until_s is not None:
        m &= t <= until_s
    return m


def recovery_time(
    t: Array, v: Array, v_ref: float, t_event: float, band: float = 0.02, hold_s: float = 1.0
) -> float | None:
    """Seconds after `t_event` until v stays within band*v_ref of v_ref for `hold_s`."""
    ok = np.abs(v - v_ref) <= band * v_ref
    after = np.nonzero(t >= t_event)[0]
    dt = t[1] - t[0] if len(t) > 1 else 1.0
    need = max(1, round(hold_s / dt))
    run = 0
    for i in after:
        run = run + 1 if ok[i] else 0
        if run >= need:
            return float(t[i - need + 1] - t_event)
    return None


def summarize(res: SimResult) -> dict[str, object]:
    """The figures `agbot sim` writes to summary.json."""
    t = res.column("t")
    legs_out: list[dict[str, object]] = []
    for rec in res.leg_records:
        leg = res.legs[rec.index]
        pot = leg.potential
        entry: dict[str, object] = {
            "index": rec.index,
            "type": pot.type,
            "name": leg.name,
            "start_s": rec.start_s,
            "end_s": rec.end_s,
            "completed": rec.end_s is not None,
        }
        end = rec.end_s if rec.end_s is not None else float(t[-1])
        mask = leg_mask(res, rec.index, skip_s=min(5.0, 0.3 * (end - rec.start_s)))
        if isinstance(pot, LinePotential) and mask.any():
            off = lane_offsets(res, pot, mask)
            entry["lane_offset_m"] = {
                f"wheel{i + 1}": Stats.of(off[:, i]).as_dict() for i in range(4)
            }
            entry["lane_offset_all_m"] = Stats.of(off).as_dict()
        if isinstance(pot, ArcPotential) and mask.any():
            rs = [r for r in res.leg_records if r.index == rec.index]
            arc = pot
            if arc.start_angle is None and rs:
                i0 = int(np.searchsorted(t, rs[0].start_s))
                row = res.telemetry[i0]
                arc = arc.model_copy(
                    update={"start_angle": math.atan2(row[2] - arc.center.y, row[1] - arc.center.x)}
                )
            er, eh = arc_errors(res, arc, mask)
            entry["radial_error_m"] = Stats.of(er).as_dict()
            entry["heading_error_deg"] = Stats.of(np.degrees(eh)).as_dict()
        if mask.any() and leg.controller.v_ref is not None:
            v = res.column("v")[mask]
            entry["speed_mps"] = {
                "mean": float(v.mean()),
                "std": float(v.std()),
                "v_ref": leg.controller.v_ref,
            }
        if isinstance(pot, PointPotential):
            i = int(np.searchsorted(t, end)) if rec.end_s is not None else len(t) - 1
            i = min(i, len(t) - 1)
            row = res.telemetry[i]
            entry["error_at_end"] = {
                "position_m": math.hypot(row[1] - pot.target.x, row[2] - pot.target.y),
                "heading_deg": math.degrees(abs(wrap_angle(row[3] - pot.target.theta))),
            }
        legs_out.append(entry)
    last = res.telemetry[-1]
    final: dict[str, object] = {
        "x": last[1],
        "y": last[2],
        "theta": last[3],
        "x_est": last[14],
        "y_est": last[15],
        "theta_est": last[16],
    }
    pot = res.legs[-1].potential
    if isinstance(pot, PointPotential):
        final["error_m"] = math.hypot(last[1] - pot.target.x, last[2] - pot.target.y)
        final["heading_error_deg"] = math.degrees(abs(wrap_angle(last[3] - pot.target.theta)))
    dist = res.scenario.disturbances
    out: dict[str, object] = {
        "duration_s": float(t[-1]),
        "control_hz": res.scenario.control_hz,
        "sensors": res.scenario.sensors.model_dump(mode="json"),
        "estimator": res.scenario.estimator,
        "static_friction": res.scenario.static_friction,
        "legs": legs_out,
        "all_legs_completed": all(r.end_s is not None for r in res.leg_records)
        and len(res.leg_records) == len(res.legs),
        "final_pose": final,
        "path_length_m": float(
            np.sum(np.hypot(np.diff(res.column("x")), np.diff(res.column("y"))))
        ),
        "wall_s": res.wall_s,
        "implementation": res.implementation,
        "realtime_factor": float(t[-1]) / res.wall_s if res.wall_s > 0 else None,
        "controller_step_us_median": float(np.median(res.controller_us))
        if res.controller_us
        else None,
        "estimator_step_us_median": float(np.median(res.estimator_us))
        if res.estimator_us
        else None,
    }
    if dist.drag_n > 0:
        idx = next(
            (
                i
                for i, r in enumerate(res.leg_records)
                if r.start_s <= dist.drag_start_s
                and (r.end_s is None or r.end_s > dist.drag_start_s)
            ),
            None,
        )
        if idx is not None:
            v_ref = res.legs[res.leg_records[idx].index].controller.v_ref
            if v_ref is not None:
                out["drag_recovery_s"] = recovery_time(t, res.column("v"), v_ref, dist.drag_start_s)
    return out

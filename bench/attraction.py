"""Region of attraction: does every leg type converge from anywhere reasonable?

Starts 0 to 3 m off the path (or the target) x 8 start headings x the four leg types (point,
line, arc in the inter-row form (8.1) and in the heading form (8.2)), realistic sensors and
static friction on. For each run: converged (inside the leg's band at the end and from some
time on), the time it entered the band for good, the speed reversals after the first 5 s
(the momentum p1 changing sign: a vehicle rocking back and forth, the crab trap of issue 14)
and the fastest any wheel's steering reference moved (the wheels' rate limit is 2 rad/s).
The PBC and the 4WS Stanley baseline run the same cases side by side (the baseline tracks
paths only). Then the issue's figures: the point 15 m away on a 5 deg slope (8 directions x
3 start headings) and the 5 m circle at 1 m/s started on its tangent and 90 deg off it.
"""

from __future__ import annotations

import math
import statistics
from dataclasses import dataclass
from typing import Any

import numpy as np

from protocol.geometry import wrap_angle
from protocol.potentials import ArcPotential, LinePotential, PointPotential
from vehicle_agent.control.autopilot import ControllerFn
from vehicle_agent.control.baseline import baseline_step
from vehicle_agent.control.pbc import pbc_step
from vehicle_agent.sim.analysis import arc_errors, wheel_lane_offsets
from vehicle_agent.sim.scenario import Scenario
from vehicle_agent.sim.simulator import DIAGNOSTIC_COLUMNS, Simulation

KINDS = ("point", "line", "arc_inter_row", "arc_heading")
OFFSETS_M = (0.0, 1.0, 2.0, 3.0)
HEADINGS_DEG = tuple(45.0 * k for k in range(8))
RADIUS = 5.0
DURATION_S = 40.0
REVERSALS_AFTER_S = 5.0
# |p1| [sqrt(J)] above which the sense of motion counts (about 3 cm/s): sensor noise at rest
# is not a reversal.
P1_MOVING = 0.5
# The bands a run must end in and stay in: position [m] and heading [rad] (for a path: its
# distance and heading to the path's steady state).
BANDS = {
    "point": (0.02, math.radians(0.5)),
    "line": (0.03, math.radians(2.0)),
    "arc_inter_row": (0.03, math.radians(2.0)),
    "arc_heading": (0.03, math.radians(1.0)),
}
CONTROLLERS: dict[str, ControllerFn] = {"pbc": pbc_step, "stanley-4ws": baseline_step}
_REF = slice(DIAGNOSTIC_COLUMNS.index("beta_ref1"), DIAGNOSTIC_COLUMNS.index("beta_ref4") + 1)


@dataclass(frozen=True)
class Case:
    kind: str
    offset_m: float
    heading_deg: float
    seed: int


def cases() -> list[Case]:
    """Every case of the sweep, seeded one by one."""
    out: list[Case] = []
    for kind in KINDS:
        for offset in OFFSETS_M:
            for heading in HEADINGS_DEG:
                out.append(Case(kind, offset, heading, len(out)))
    return out


def _side(case: Case) -> float:
    """The side of the path the start lies on: left and right (outside and inside) in turn."""
    return 1.0 if round(case.heading_deg / 45.0) % 2 == 0 else -1.0


def scenario(case: Case, duration_s: float = DURATION_S) -> Scenario:
    """The run of `case`: a path about the origin (a line along x, a clockwise circle of 5 m
    started at its bottom) or a target at the origin facing x; the start `offset_m` off it
    (to the side `_side`; a point's start in the direction of the heading index times 135
    degrees) and turned `heading_deg` from the path's tangent (the target's heading)."""
    h = math.radians(case.heading_deg)
    d = case.offset_m * _side(case)
    leg: dict[str, Any]
    if case.kind == "point":
        a = math.radians(135.0 * round(case.heading_deg / 45.0))
        start = {"x": case.offset_m * math.cos(a), "y": case.offset_m * math.sin(a), "theta": h}
        leg = {"type": "point", "target": {"x": 0.0, "y": 0.0, "theta": 0.0}}
    elif case.kind == "line":
        start = {"x": 0.0, "y": d, "theta": h}
        leg = {"type": "line", "origin": {"x": -5.0, "y": 0.0}, "heading": 0.0, "length": 200}
    else:
        # clockwise about the origin, starting at the bottom, where the tangent points to -x
        start = {"x": 0.0, "y": -(RADIUS + d), "theta": math.pi + h}
        leg = {
            "type": "arc",
            "center": {"x": 0.0, "y": 0.0},
            "radius": RADIUS,
            "clockwise": True,
            "sweep": 8.0 * math.pi,
            "start_angle": -0.5 * math.pi,
            "form": "inter_row" if case.kind == "arc_inter_row" else "heading",
        }
    return Scenario.model_validate(
        {
            "duration_s": duration_s,
            "sensors": "realistic",
            "static_friction": True,
            "seed": case.seed,
            "start": start,
            "legs": [leg],
        }
    )


@dataclass(frozen=True)
class Run:
    """One run's figures: `errors` (n, 2) position and heading error to the band's centre."""

    t: np.ndarray
    p1: np.ndarray
    beta: np.ndarray
    refs: np.ndarray
    driving: np.ndarray
    errors: np.ndarray
    steer_gain: float


def simulate(
    case: Case, controller: ControllerFn = pbc_step, duration_s: float = DURATION_S
) -> Run:
    """Run `case` tick by tick, noting when the controller drove (not holding at the end)."""
    sc = scenario(case, duration_s)
    # a path leg runs on (it does not stop at the end of a sweep it never finishes)
    sim = Simulation(sc, controller=controller, stop_last=case.kind == "point")
    driving = []
    for k in range(sim.n):
        sim.step(k)
        driving.append(not sim.holding and sim.align_until is None)
    tel = np.array(sim.tel)
    diag = np.array(sim.diag)
    return Run(
        tel[:, 0],
        tel[:, 11],
        tel[:, 6:10],
        diag[:, _REF],
        np.array(driving),
        _errors(case, sim, tel, controller),
        sim.params.steer_gain,
    )


def _errors(case: Case, sim: Simulation, tel: np.ndarray, controller: ControllerFn) -> np.ndarray:
    pot = sim.legs[0].potential
    if isinstance(pot, PointPotential):
        e = np.hypot(tel[:, 1] - pot.target.x, tel[:, 2] - pot.target.y)
        eh = np.abs(np.remainder(tel[:, 3] - pot.target.theta + math.pi, 2 * math.pi) - math.pi)
        return np.column_stack([e, eh])
    if isinstance(pot, LinePotential):
        off = np.abs(wheel_lane_offsets(tel, pot, sim.params)).max(axis=1)
        eh = np.abs(np.remainder(tel[:, 3] - pot.heading + math.pi, 2 * math.pi) - math.pi)
        return np.column_stack([off, eh])
    assert isinstance(pot, ArcPotential)
    r0, h0 = _arc_steady_state(pot, controller)
    rx, ry = tel[:, 1] - pot.center.x, tel[:, 2] - pot.center.y
    tangent = np.arctan2(ry, rx) + pot.direction * 0.5 * math.pi + pot.heading_offset
    eh = np.remainder(tel[:, 3] - tangent - h0 + math.pi, 2 * math.pi) - math.pi
    return np.column_stack([np.abs(np.hypot(rx, ry) - r0), np.abs(eh)])


_STEADY: dict[tuple[str, ControllerFn], tuple[float, float]] = {}


def _arc_steady_state(pot: ArcPotential, controller: ControllerFn) -> tuple[float, float]:
    """Radius and heading to the tangent `controller` settles at on the arc, from an ideal run
    started on the circle on its tangent: the inter-row form (8.1) keeps the PBC's centre off
    r0 and its body off the tangent (its four wheels cannot all be on their rings), while the
    baseline tracks the centre line itself."""
    key = (pot.form, controller)
    hit = _STEADY.get(key)
    if hit is not None:
        return hit
    sc = scenario(Case(f"arc_{pot.form}", 0.0, 0.0, 0), duration_s=30.0)
    sc = Scenario.model_validate({**sc.model_dump(), "sensors": "ideal", "static_friction": False})
    res = Simulation(sc, controller=controller, stop_last=False).run()
    t = res.column("t")
    er, eh = arc_errors(res, pot, t > 20.0)
    _STEADY[key] = hit = (RADIUS + float(np.mean(er)), float(np.mean(eh)))
    return hit


def reversals(run: Run, after_s: float = REVERSALS_AFTER_S) -> int:
    """Sign changes of p1 after `after_s` (counting only while |p1| > P1_MOVING)."""
    sense = np.sign(run.p1[(run.t > after_s) & (np.abs(run.p1) > P1_MOVING)])
    return int(np.count_nonzero(np.diff(sense)))


def max_ref_rate(run: Run) -> float:
    """The fastest any wheel's steering loop was asked to turn while the controller drove
    [rad/s]: its gain times its reference's distance (beyond its rate limit the loop
    saturates, and the four wheels no longer turn together)."""
    if not run.driving.any():
        return 0.0
    return float(run.steer_gain * np.abs(run.refs - run.beta)[run.driving].max())


def converged_at(run: Run, kind: str) -> float | None:
    """When the run entered its band for good; None if it did not end inside it."""
    pos, head = BANDS[kind]
    inside = (run.errors[:, 0] <= pos) & (run.errors[:, 1] <= head)
    if not inside[-1]:
        return None
    out = np.nonzero(~inside)[0]
    return float(run.t[out[-1] + 1]) if out.size else 0.0


def figures(case: Case, controller: ControllerFn = pbc_step) -> dict[str, Any]:
    run = simulate(case, controller)
    return {
        "kind": case.kind,
        "offset_m": case.offset_m,
        "heading_deg": case.heading_deg,
        "converged_s": converged_at(run, case.kind),
        "reversals": reversals(run),
        "max_ref_rate": max_ref_rate(run),
    }


def _p95(xs: list[float]) -> float | None:
    return float(np.percentile(xs, 95)) if xs else None


def sweep() -> dict[str, Any]:
    out: dict[str, Any] = {}
    for name, ctl in CONTROLLERS.items():
        rows = [
            figures(c, ctl) for c in cases() if name == "pbc" or c.kind != "point"
        ]  # the baseline tracks paths only
        per: dict[str, Any] = {}
        for kind in KINDS:
            rk = [r for r in rows if r["kind"] == kind]
            if not rk:
                continue
            conv = [r["converged_s"] for r in rk if r["converged_s"] is not None]
            per[kind] = {
                "runs": len(rk),
                "converged_pct": 100.0 * len(conv) / len(rk),
                "reversals": sum(r["reversals"] for r in rk),
                "runs_with_reversals": sum(1 for r in rk if r["reversals"]),
                "p95_converge_s": _p95(conv),
                "max_ref_rate": max(r["max_ref_rate"] for r in rk),
                "failed": [
                    (r["offset_m"], r["heading_deg"]) for r in rk if r["converged_s"] is None
                ],
            }
        out[name] = per
    return out


# --- the figures ------------------------------------------------------------------------


def point_slope_case(
    direction: int, heading: int, **leg: Any
) -> tuple[Scenario, tuple[float, float, float]]:
    """From rest to a target 15 m away in direction 45 deg x `direction` + 0.3 rad, started
    at heading 120 deg x `heading` off the target's, on a 5 deg slope falling to the
    north-west."""
    ang = direction * math.pi / 4 + 0.3
    hd = wrap_angle(direction * 1.7)
    target = (15 * math.cos(ang), 15 * math.sin(ang), hd)
    sc = Scenario.model_validate(
        {
            "duration_s": 60,
            "sensors": "realistic",
            "static_friction": True,
            "seed": 3 * direction + heading,
            "start": {"x": 0.0, "y": 0.0, "theta": wrap_angle(hd + heading * 2 * math.pi / 3)},
            "disturbances": {"slope_deg": 5, "downhill_heading": 3 * math.pi / 4},
            "legs": [
                {"type": "point", "target": {"x": target[0], "y": target[1], "theta": hd}, **leg}
            ],
        }
    )
    return sc, target


# The point leg as the tuned defaults drive it (integral action closes what the slope leaves),
# and as missions do (the tilt sensor's gravity feed-forward on as well).
POINT_VARIANTS: dict[str, dict[str, Any]] = {
    "integral action only": {},
    "with gravity feed-forward": {"gravity_compensation": 1.0},
}


def point_slope() -> dict[str, Any]:
    return {name: _point_slope(leg) for name, leg in POINT_VARIANTS.items()}


POINT_CASES: tuple[tuple[int, int], ...] = tuple((d, h) for d in range(8) for h in range(3))


def _point_slope(
    leg: dict[str, Any], runs: tuple[tuple[int, int], ...] = POINT_CASES
) -> dict[str, Any]:
    """The worst of the (direction, heading) `runs` of `point_slope_case`, judged on the true
    pose (the plant's, not the estimate) at the end of the 60 s."""
    rows = []
    for direction, heading in runs:
        sc, (tx, ty, th) = point_slope_case(direction, heading, **leg)
        res = Simulation(sc).run()
        tel = res.telemetry
        e = np.hypot(tel[:, 1] - tx, tel[:, 2] - ty)
        eh = np.abs(np.remainder(tel[:, 3] - th + math.pi, 2 * math.pi) - math.pi)
        # past the target: the distance travelled beyond it along the start-target line
        u = np.array([tx, ty]) / math.hypot(tx, ty)
        past = tel[:, 1] * u[0] + tel[:, 2] * u[1] - math.hypot(tx, ty)
        rows.append(
            {
                "final_cm": float(e[-1] * 100),
                "final_deg": float(np.degrees(eh[-1])),
                "overshoot_cm": float(max(0.0, past.max()) * 100),
                "max_p_i": float(np.abs(res.column("p_i")).max()),
            }
        )
    return {
        "runs": len(rows),
        "final_cm_max": max(r["final_cm"] for r in rows),
        "final_deg_max": max(r["final_deg"] for r in rows),
        "overshoot_cm_max": max(r["overshoot_cm"] for r in rows),
        "overshoot_cm_median": statistics.median(r["overshoot_cm"] for r in rows),
        "max_p_i": max(r["max_p_i"] for r in rows),
    }


def circle_case(off_tangent_deg: float, seed: int) -> Scenario:
    """The 5 m circle at 1 m/s (form (8.2)) started on it, on its tangent or turned off it."""
    return scenario(Case("arc_heading", 0.0, off_tangent_deg, seed), duration_s=60.0)


def circle() -> dict[str, Any]:
    out: dict[str, Any] = {}
    for name, ctl in CONTROLLERS.items():
        for off in (0.0, 90.0):
            rows = []
            for seed in (1, 2, 3, 4, 5):
                res = Simulation(circle_case(off, seed), controller=ctl, stop_last=False).run()
                t = res.column("t")
                pot = res.legs[0].potential
                assert isinstance(pot, ArcPotential)
                er, eh = arc_errors(res, pot, t > 10.0)
                rows.append(
                    (
                        float(np.sqrt(np.mean(er**2)) * 100),
                        float(np.degrees(np.sqrt(np.mean(eh**2)))),
                    )
                )
            out[f"{name}_{off:.0f}"] = {
                "radial_rms_cm": statistics.median(r[0] for r in rows),
                "radial_rms_cm_worst": max(r[0] for r in rows),
                "heading_rms_deg": statistics.median(r[1] for r in rows),
                "heading_rms_deg_worst": max(r[1] for r in rows),
            }
    return out


def run() -> dict[str, Any]:
    return {"sweep": sweep(), "point_slope": point_slope(), "circle": circle()}


def _fmt(x: float | None, spec: str = ".1f") -> str:
    return "-" if x is None else format(x, spec)


def report(res: dict[str, Any]) -> str:
    n = len(OFFSETS_M) * len(HEADINGS_DEG)
    cols = f"{'conv %':>8s}{'rev (runs)':>12s}{'p95 s':>7s}{'asked':>7s}"
    lines = [
        f"attraction: starts {OFFSETS_M[0]:g}-{OFFSETS_M[-1]:g} m off x {len(HEADINGS_DEG)}"
        f" headings = {n} runs per leg type, {DURATION_S:g} s, realistic sensors, static"
        " friction (goal: 100 % converged, no speed reversal after 5 s; asked: the fastest a"
        " steering loop was asked to turn [rad/s], its limit 2)",
        f"{'leg':15s}" + "".join(f"{name:>34s}" for name in CONTROLLERS),
        f"{'':15s}" + "".join(cols for _ in CONTROLLERS),
    ]
    for kind in KINDS:
        row = f"{kind:15s}"
        for name in CONTROLLERS:
            r = res["sweep"][name].get(kind)
            if r is None:
                row += f"{'-':>8s}{'-':>12s}{'-':>7s}{'-':>7s}"
                continue
            rev = f"{r['reversals']} ({r['runs_with_reversals']})"
            row += (
                f"{r['converged_pct']:8.1f}{rev:>12s}{_fmt(r['p95_converge_s']):>7s}"
                f"{r['max_ref_rate']:7.2f}"
            )
        lines.append(row)
    for name in CONTROLLERS:
        for kind, r in res["sweep"][name].items():
            if r["failed"]:
                fails = ", ".join(f"{o:g} m/{h:g} deg" for o, h in r["failed"])
                lines.append(f"  {name} {kind} not converged: {fails}")
    lines.append(
        "point 15 m away, 5 deg slope, 8 directions x 3 start headings, 60 s"
        " (goal: final <= 1 cm and 0.2 deg, overshoot past the target <= 5 cm):"
    )
    for key, p in res["point_slope"].items():
        lines.append(
            f"  {key:28s} final worst {p['final_cm_max']:.2f} cm {p['final_deg_max']:.3f} deg;"
            f" overshoot median {p['overshoot_cm_median']:.1f} cm,"
            f" worst {p['overshoot_cm_max']:.1f} cm; |p_I| max {p['max_p_i']:.0f}"
        )
    lines.append(
        "circle r 5 m at 1 m/s, after 10 s, median (worst) of 5 seeds"
        " (goal: radial RMS <= 1.5 cm, heading RMS <= 1 deg):"
    )
    for key, c in res["circle"].items():
        lines.append(
            f"  {key:18s} radial RMS {c['radial_rms_cm']:.2f} ({c['radial_rms_cm_worst']:.2f}) cm,"
            f" heading RMS {c['heading_rms_deg']:.3f} ({c['heading_rms_deg_worst']:.3f}) deg"
        )
    return "\n".join(lines)


if __name__ == "__main__":
    print(report(run()))

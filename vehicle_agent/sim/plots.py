"""PNG figures of a closed-loop run, in the style of the thesis's chapter 7 figures, and the
map of a mission's run on its field."""

from __future__ import annotations

import math
from collections.abc import Collection
from pathlib import Path
from typing import TYPE_CHECKING

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np
from matplotlib.axes import Axes
from numpy.typing import NDArray

from protocol.potentials import ArcPotential, LinePotential, PointPotential
from vehicle_agent.control.potentials import evaluate, layout_of
from vehicle_agent.sim.analysis import arc_errors, lane_offsets, leg_mask, wheel_positions
from vehicle_agent.sim.simulator import SimResult

if TYPE_CHECKING:
    from planner.mission import Plan


def _draw_vehicle(ax: Axes, x: float, y: float, th: float, res: SimResult, alpha: float) -> None:
    wx, wy = wheel_positions(np.array([x]), np.array([y]), np.array([th]), res.params)
    order = [0, 1, 2, 3, 0]
    ax.plot(wx[0, order], wy[0, order], "-", color="tab:blue", lw=0.8, alpha=alpha)
    ax.plot(wx[0], wy[0], "s", color="k", ms=2.5, alpha=alpha)
    ax.plot(
        [x, x + 0.4 * math.cos(th)],
        [y, y + 0.4 * math.sin(th)],
        "-",
        color="tab:red",
        lw=0.8,
        alpha=alpha,
    )


def plot_path(res: SimResult, path: Path, every_s: float = 2.0) -> None:
    """The path with the vehicle drawn every `every_s` seconds over the first leg's potential
    contours (its x, y part at the final heading)."""
    t = res.column("t")
    x, y, th = res.column("x"), res.column("y"), res.column("theta")
    fig, ax = plt.subplots(figsize=(8, 7))
    pad = 2.0
    xs = np.linspace(x.min() - pad, x.max() + pad, 160)
    ys = np.linspace(y.min() - pad, y.max() + pad, 160)
    layout = layout_of(res.params)
    pot = res.legs[0].potential
    if isinstance(pot, ArcPotential) and pot.start_angle is None:
        pot = pot.model_copy(
            update={"start_angle": math.atan2(y[0] - pot.center.y, x[0] - pot.center.x)}
        )
    theta_c = float(th[-1]) if not isinstance(pot, PointPotential) else pot.target.theta
    zz = np.array([[evaluate(pot, (xx, yy, theta_c), layout)[0] for xx in xs] for yy in ys])
    ax.contour(xs, ys, zz, levels=25, colors="0.7", linestyles="dashed", linewidths=0.6)
    ax.plot(x, y, "-", color="tab:gray", lw=1.0, label="centre path")
    step = max(1, round(every_s * res.scenario.control_hz))
    for i in range(0, len(t), step):
        _draw_vehicle(ax, float(x[i]), float(y[i]), float(th[i]), res, 0.85)
    for leg in res.legs:
        p = leg.potential
        if isinstance(p, PointPotential):
            _draw_vehicle(ax, p.target.x, p.target.y, p.target.theta, res, 0.35)
        if isinstance(p, LinePotential):
            h = p.heading
            ex, ey = p.origin.x + p.length * math.cos(h), p.origin.y + p.length * math.sin(h)
            ax.plot([p.origin.x, ex], [p.origin.y, ey], ":", color="tab:green", lw=1.2)
        if isinstance(p, ArcPotential):
            a = np.linspace(0, 2 * math.pi, 200)
            ax.plot(
                p.center.x + p.radius * np.cos(a),
                p.center.y + p.radius * np.sin(a),
                ":",
                color="tab:green",
                lw=1.2,
            )
    ax.set_aspect("equal")
    ax.set_xlabel("x (east) [m]")
    ax.set_ylabel("y (north) [m]")
    import textwrap

    ax.set_title(
        "\n".join(textwrap.wrap(res.scenario.description or "closed-loop run", 90)), fontsize=9
    )
    ax.grid(True, alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def plot_timeseries(res: SimResult, path: Path) -> None:
    """Errors, speed and k_d against time."""
    t = res.column("t")
    fig, axs = plt.subplots(3, 1, figsize=(9, 8), sharex=True)
    err = np.full_like(t, np.nan)
    herr = np.full_like(t, np.nan)
    for rec in res.leg_records:
        leg = res.legs[rec.index]
        pot = leg.potential
        m = leg_mask(res, rec.index)
        if not m.any():
            continue
        if isinstance(pot, PointPotential):
            err[m] = np.hypot(res.column("x")[m] - pot.target.x, res.column("y")[m] - pot.target.y)
            herr[m] = np.degrees(
                np.abs(
                    np.remainder(res.column("theta")[m] - pot.target.theta + math.pi, 2 * math.pi)
                    - math.pi
                )
            )
        elif isinstance(pot, LinePotential):
            err[m] = np.abs(lane_offsets(res, pot, m)).max(axis=1)
        elif isinstance(pot, ArcPotential):
            i0 = int(np.nonzero(m)[0][0])
            arc = (
                pot
                if pot.start_angle is not None
                else pot.model_copy(
                    update={
                        "start_angle": math.atan2(
                            res.column("y")[i0] - pot.center.y, res.column("x")[i0] - pot.center.x
                        )
                    }
                )
            )
            er, eh = arc_errors(res, arc, m)
            err[m] = np.abs(er)
            herr[m] = np.degrees(np.abs(eh))
    axs[0].semilogy(t, np.maximum(err, 1e-4), label="position / worst wheel lane error [m]")
    ax2 = axs[0].twinx()
    ax2.plot(t, herr, color="tab:orange", lw=0.8, label="heading error [deg]")
    ax2.set_ylabel("heading error [deg]")
    axs[0].set_ylabel("error [m]")
    axs[0].legend(loc="upper right")
    axs[1].plot(t, res.column("v"), label="speed (true)")
    axs[1].plot(t, res.diagnostics[:, -1], lw=0.6, alpha=0.7, label="speed (estimated)")
    axs[1].set_ylabel("v [m/s]")
    axs[1].legend(loc="upper right")
    axs[2].plot(t, res.column("kd"))
    axs[2].set_ylabel("k_d [N m s/rad]")
    axs[2].set_xlabel("t [s]")
    for rec in res.leg_records:
        for a in axs:
            a.axvline(rec.start_s, color="0.8", lw=0.6)
    for a in axs:
        a.grid(True, alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def plot_run(
    plan: Plan, tel: NDArray[np.float64], photographed: Collection[str], path: Path
) -> None:
    """A map of a mission's run: field, crop rows, planned path, the driven track (true-state
    telemetry rows, x and y in columns 1 and 2) and the samples (filled: photographed, the
    ids in `photographed`)."""
    fig, ax = plt.subplots(figsize=(9, 9))
    b = plan.field.boundary
    for ring in [b.exterior, *b.interiors]:
        xs, ys = ring.xy
        ax.plot(xs, ys, "-", color="k", lw=1.0)
    for row in plan.layout.rows:
        xs, ys = row.xy
        ax.plot(xs, ys, "-", color="tab:green", lw=0.3, alpha=0.5)
    for piece in plan.pieces:
        xs, ys = zip(*piece.path, strict=True)
        ax.plot(xs, ys, "--", color="0.6", lw=0.6)
    ax.plot(tel[:, 1], tel[:, 2], "-", color="tab:blue", lw=0.8, label="driven (true state)")
    shot = set(photographed)
    sx = [w.x for w in plan.mission.waypoints if w.kind == "sample"]
    sy = [w.y for w in plan.mission.waypoints if w.kind == "sample"]
    ok = [w.id in shot for w in plan.mission.waypoints if w.kind == "sample"]
    ax.scatter(
        [x for x, o in zip(sx, ok, strict=True) if o],
        [y for y, o in zip(sy, ok, strict=True) if o],
        s=18, c="tab:orange", edgecolors="k", lw=0.4, label="sample, photo stored", zorder=3,
    )  # fmt: skip
    missed = [(x, y) for x, y, o in zip(sx, sy, ok, strict=True) if not o]
    if missed:
        mx, my = zip(*missed, strict=True)
        ax.scatter(mx, my, s=18, facecolors="none", edgecolors="tab:red", label="sample, no photo")
    ax.set_aspect("equal")
    ax.set_xlabel("x east [m]")
    ax.set_ylabel("y north [m]")
    ax.set_title(f"mission {plan.mission.mission_id[:12]}: {len(shot)}/{len(sx)} samples")
    ax.legend(loc="upper right", fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=130)
    plt.close(fig)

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
from matplotlib.figure import Figure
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


LEG_LABELS_MAX = 40  # legs named on a figure; past that the names would cover the path


def _leg_name(rec_index: int, kind: str) -> str:
    return f"{rec_index + 1} {kind}"


def _label_legs(ax: Axes, res: SimResult, x: NDArray[np.float64], y: NDArray[np.float64]) -> None:
    """Each leg's number and kind where the vehicle was halfway through it."""
    t = res.column("t")
    if len(res.leg_records) > LEG_LABELS_MAX or len(t) == 0:
        return
    for rec in res.leg_records:
        end = rec.end_s if rec.end_s is not None else float(t[-1])
        i = min(len(t) - 1, int(np.searchsorted(t, (rec.start_s + end) / 2)))
        ax.annotate(
            _leg_name(rec.index, rec.kind), (float(x[i]), float(y[i])), xytext=(6, 6),
            textcoords="offset points", fontsize=8, color="tab:purple",
            bbox={"boxstyle": "round,pad=0.2", "fc": "white", "ec": "none", "alpha": 0.8},
        )  # fmt: skip


def _title(res: SimResult, what: str) -> str:
    import textwrap

    desc = res.scenario.description or "closed-loop run"
    return "\n".join(textwrap.wrap(f"{desc}: {what}", 90))


def path_figure(res: SimResult, every_s: float = 2.0) -> Figure:
    """The path with the vehicle drawn every `every_s` seconds over the first leg's potential
    contours (its x, y part at the final heading), the legs' references and names, a legend."""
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
    ax.plot([], [], "--", color="0.7", lw=0.6, label="first leg's potential (contours)")
    ax.plot(x, y, "-", color="tab:gray", lw=1.0, label="centre path")
    step = max(1, round(every_s * res.scenario.control_hz))
    for i in range(0, len(t), step):
        _draw_vehicle(ax, float(x[i]), float(y[i]), float(th[i]), res, 0.85)
    ax.plot([], [], "-", color="tab:blue", lw=0.8, label=f"vehicle every {every_s:g} s (wheels)")
    ax.plot([], [], "-", color="tab:red", lw=0.8, label="heading")
    labelled: set[str] = set()

    def once(name: str) -> str | None:  # each reference kind in the legend once
        if name in labelled:
            return None
        labelled.add(name)
        return name

    for leg in res.legs:
        p = leg.potential
        if isinstance(p, PointPotential):
            _draw_vehicle(ax, p.target.x, p.target.y, p.target.theta, res, 0.35)
            ax.plot([], [], "-", color="tab:blue", alpha=0.35, label=once("target pose"))
        if isinstance(p, LinePotential):
            h = p.heading
            ex, ey = p.origin.x + p.length * math.cos(h), p.origin.y + p.length * math.sin(h)
            ax.plot(
                [p.origin.x, ex], [p.origin.y, ey], ":", color="tab:green", lw=1.2,
                label=once("lane (reference line)"),
            )  # fmt: skip
        if isinstance(p, ArcPotential):
            a = np.linspace(0, 2 * math.pi, 200)
            ax.plot(
                p.center.x + p.radius * np.cos(a), p.center.y + p.radius * np.sin(a), ":",
                color="tab:olive", lw=1.2, label=once("arc (reference circle)"),
            )  # fmt: skip
    _label_legs(ax, res, x, y)
    ax.set_aspect("equal")
    ax.set_xlabel("x (east) [m]")
    ax.set_ylabel("y (north) [m]")
    ax.set_title(_title(res, "the path, legs numbered"), fontsize=9)
    # below the axes: the path fills them
    ax.legend(loc="upper center", bbox_to_anchor=(0.5, -0.15), ncol=3, fontsize=7)
    ax.grid(True, alpha=0.3)
    fig.tight_layout()
    return fig


def plot_path(res: SimResult, path: Path, every_s: float = 2.0) -> None:
    """`path_figure` as a PNG."""
    fig = path_figure(res, every_s)
    fig.savefig(path, dpi=120, bbox_inches="tight")
    plt.close(fig)


def timeseries_figure(res: SimResult) -> Figure:
    """Errors, speed and k_d against time; each leg's start marked with its number and kind."""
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
    # one legend for both y axes
    lines = axs[0].get_lines() + ax2.get_lines()
    axs[0].legend(lines, [str(ln.get_label()) for ln in lines], loc="upper right", fontsize=8)
    axs[0].set_title("tracking error", fontsize=9, loc="left")
    axs[1].plot(t, res.column("v"), label="speed (true)")
    axs[1].plot(t, res.diagnostics[:, -1], lw=0.6, alpha=0.7, label="speed (estimated)")
    axs[1].set_ylabel("v [m/s]")
    axs[1].legend(loc="upper right", fontsize=8)
    axs[1].set_title("speed", fontsize=9, loc="left")
    axs[2].plot(t, res.column("kd"), label="k_d (damping injection)")
    axs[2].set_ylabel("k_d [N m s/rad]")
    axs[2].set_xlabel("t [s]")
    axs[2].legend(loc="upper right", fontsize=8)
    axs[2].set_title("damping gain", fontsize=9, loc="left")
    for rec in res.leg_records:
        for a in axs:
            a.axvline(rec.start_s, color="0.8", lw=0.6)
    if len(res.leg_records) <= LEG_LABELS_MAX:
        for rec in res.leg_records:  # above the top axes, where no curve is
            axs[0].annotate(
                _leg_name(rec.index, rec.kind), (rec.start_s, 1.0), xytext=(2, 2),
                xycoords=("data", "axes fraction"), textcoords="offset points", fontsize=7,
                rotation=60, color="tab:purple", va="bottom",
            )  # fmt: skip
    for a in axs:
        a.grid(True, alpha=0.3)
    fig.suptitle(_title(res, "errors, speed and k_d against time (legs numbered)"), fontsize=9)
    fig.tight_layout()
    return fig


def plot_timeseries(res: SimResult, path: Path) -> None:
    """`timeseries_figure` as a PNG."""
    fig = timeseries_figure(res)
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

"""`agbot field-sim`: the whole chain on one machine over real Zenoh.

A router (a Python session in router mode on a free loopback port), the base station's bridge
with a temporary store serving the planned mission, and the simulated vehicle's agent as a
client of the router; run until the base says the mission is done or the agent gives up.
Afterwards the base's records (legs, photos) and the vehicle's true state are written out.
"""

from __future__ import annotations

import csv
import json
import math
import shutil
import socket
import tempfile
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray
from pydantic import BaseModel, ConfigDict, Field, ValidationError, field_validator

from planner.mission import Plan
from protocol.geometry import Pose2D
from protocol.keys import VehicleKeys
from protocol.messages import Event
from protocol.mission import Mission, MissionLeg
from protocol.potentials import LinePotential
from protocol.transport import ZenohEndpoints
from protocol.vehicle import VehicleParams
from server.bridge import Bridge
from server.zenoh_session import open_session
from vehicle_agent.link.faults import MessageLoss
from vehicle_agent.link.mission_client import MissionClient
from vehicle_agent.link.zenoh_link import AgentLink
from vehicle_agent.platforms.sim import SimPlatform, world_for
from vehicle_agent.runner import MissionAgent
from vehicle_agent.sim.analysis import Stats, wheel_lane_offsets, wheel_positions
from vehicle_agent.sim.camera import SowingDrift, World
from vehicle_agent.sim.replay import write_csv
from vehicle_agent.sim.scenario import Disturbances
from vehicle_agent.sim.simulator import TELEMETRY_COLUMNS

Window = tuple[float, float]


class Faults(BaseModel):
    """FAULTS.json; times are simulated seconds from the start.

    `drop_rate`: the fraction of protocol messages dropped each way (queries, their replies,
    telemetry, events, commands), seeded by `seed`. `link_cuts`: windows with no traffic
    either way; once a cut link is back the harness, playing the operator, sends resume.
    `gps_outages`: windows without a GPS fix. `agent_restarts`: times at which the agent is
    killed (its session closed, propulsion unpowered) and started again `agent_down_s` later
    on its persisted state. `base_restarts`: times at which the base station is closed and
    opened again on its store."""

    model_config = ConfigDict(frozen=True, extra="forbid")

    drop_rate: float = Field(default=0.0, ge=0.0, lt=1.0)
    seed: int = 0
    link_cuts: list[Window] = Field(default_factory=list)
    gps_outages: list[Window] = Field(default_factory=list)
    agent_restarts: list[float] = Field(default_factory=list)
    agent_down_s: float = Field(default=3.0, gt=0.0)
    base_restarts: list[float] = Field(default_factory=list)

    @field_validator("link_cuts", "gps_outages")
    @classmethod
    def _windows(cls, v: list[Window]) -> list[Window]:
        for t0, t1 in v:
            if not (math.isfinite(t0) and math.isfinite(t1)) or t1 <= t0 or t0 < 0:
                raise ValueError(
                    f"window [{t0}, {t1}] must start at or after 0 and end after it starts"
                )
        return sorted(v)

    @field_validator("agent_restarts", "base_restarts")
    @classmethod
    def _times(cls, v: list[float]) -> list[float]:
        if any(not math.isfinite(t) or t < 0 for t in v):
            raise ValueError("times must be finite and at or after 0")
        return sorted(v)

    @classmethod
    def load(cls, path: str | Path) -> Faults:
        """Read FAULTS.json; raises ValueError naming the problem."""
        try:
            data = json.loads(Path(path).read_text(encoding="utf-8"))
        except FileNotFoundError:
            raise ValueError(f"{path}: no such file") from None
        except json.JSONDecodeError as e:
            raise ValueError(f"{path}: not valid JSON: line {e.lineno}: {e.msg}") from None
        if not isinstance(data, dict):
            raise ValueError(f"{path}: expected a JSON object of fault keys")
        try:
            return cls.model_validate(data)
        except ValidationError as e:
            err = e.errors()[0]
            raise ValueError(f"{path}: {'.'.join(map(str, err['loc']))}: {err['msg']}") from None


class AgentKilledError(Exception):
    """Raised from a control tick to kill the agent mid-mission (fault injection)."""


FARM = "field-sim"
VEHICLE = "sim01"


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port: int = s.getsockname()[1]
        return port


def start_pose(plan: Plan) -> Pose2D:
    """Where the vehicle sets off, facing its first leg."""
    return plan.mission.set_off or Pose2D(x=plan.start[0], y=plan.start[1], theta=0.0)


def run_field_sim(
    plan: Plan,
    out: Path,
    *,
    row_spacing: float,
    params: VehicleParams | None = None,
    seed: int = 0,
    faults: Faults | None = None,
    sowing_drift: float = 0.0,
    row_camera: bool = True,
    viz_port: int | None = None,
    report: Callable[[str], None] = print,
) -> dict[str, Any]:
    """Run the mission of `plan` through base and agent over Zenoh; write DIR's files and
    return the summary. `sowing_drift`: the rows were sown off the plan by about this [m]
    (`SowingDrift.seeded(seed)`); lane offsets are then measured from the lanes as sown.
    `row_camera`: lane legs follow the rows seen by the crop-row camera. `viz_port`: serve
    the live 3D view there (it stays up until the run ends)."""
    params = params or VehicleParams()
    mission = plan.mission
    out.mkdir(parents=True, exist_ok=True)
    (out / "mission.json").write_text(mission.model_dump_json(indent=1) + "\n", encoding="utf-8")
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    faults = faults or Faults()
    drift = SowingDrift.seeded(seed, scale=sowing_drift) if sowing_drift > 0 else SowingDrift()
    wall0 = time.perf_counter()
    with tempfile.TemporaryDirectory(prefix="agbot-field-sim-") as tmp:
        router = open_session(ZenohEndpoints(mode="router", listen=[endpoint]))
        client_ep = ZenohEndpoints(mode="client", connect=[endpoint])
        base = _Base(client_ep, Path(tmp) / "base", mission)
        platform = SimPlatform(
            mission.legs[0],
            start=start_pose(plan),
            world=world_for(
                mission.legs, row_spacing=row_spacing, track=params.track, seed=seed, drift=drift
            ),
            params=params,
            seed=seed,
            disturbances=Disturbances(gps_outages=list(faults.gps_outages)),
            row_camera=row_camera,
        )
        loss: MessageLoss | None = None
        if faults.drop_rate > 0 or faults.link_cuts:
            loss = MessageLoss(
                faults.drop_rate,
                faults.seed,
                cuts=list(faults.link_cuts),
                clock=lambda: platform.time,
            )
        n = len(mission.legs)
        step = max(1, n // 10)

        def on_leg(seq: int, t: float | None) -> None:
            if t is not None and (seq % step == 0 or seq == n - 1):
                report(
                    f"  leg {seq + 1}/{n} done at {t:7.1f} s simulated "
                    f"({time.perf_counter() - wall0:.1f} s wall)"
                )

        base_restarts = list(faults.base_restarts)
        agent_restarts = list(faults.agent_restarts)
        cuts_to_resume = [t1 for _, t1 in faults.link_cuts]
        events: list[Event] = []  # the agent's, across restarts
        harness: list[Event] = []  # what the harness did (faults, the operator)
        agent_s: Any = None
        link: AgentLink | None = None
        view: Any = None
        if viz_port is not None:
            import viser

            from viz import LiveView

            view = LiveView(
                viser.ViserServer(port=viz_port, verbose=False),
                mission,
                wheel_positions=[w.position for w in params.wheels],
                row_spacing=row_spacing,
            )
            report(f"  live 3D view: http://localhost:{viz_port}")
        completed = False

        def _base_faults(t: float) -> None:
            if base_restarts and t >= base_restarts[0]:
                base_restarts.pop(0)
                base.restart()
                harness.append(Event(t=t, kind="fault", detail="base station restarted"))
                report(f"  base station restarted at {t:.1f} s simulated")
            if cuts_to_resume and t >= cuts_to_resume[0]:
                hb = base.bridge.heartbeats.get(VEHICLE)
                if hb is not None and hb.t >= cuts_to_resume[0]:
                    # the operator sees the vehicle again and tells it to go on
                    cuts_to_resume.pop(0)
                    cmd = base.bridge.command(VEHICLE, "resume")
                    # the push lands in wall time; wait for it so that a run stays
                    # repeatable in simulated time (if it was lost, a heartbeat brings it)
                    deadline = time.perf_counter() + 1.0
                    while link and not link.commands and time.perf_counter() < deadline:
                        time.sleep(0.0005)
                    harness.append(Event(t=t, kind="operator", detail=f"resume #{cmd.command_id}"))
                    report(f"  link back: operator sent resume at {t:.1f} s simulated")

        try:
            while True:
                agent_s = open_session(client_ep)
                link = AgentLink(
                    agent_s, VehicleKeys(FARM, VEHICLE), loss=loss, clock=lambda: platform.time
                )
                client = MissionClient.open(
                    mission.mission_id, Path(tmp) / "agent" / "mission.json"
                )
                agent = MissionAgent(
                    link, client, platform, geofence=mission.geofence, on_leg=on_leg
                )
                agent.events = events  # one log across restarts
                if view is not None:
                    agent.on_telemetry = agent.on_event = view.feed

                def on_tick(t: float, agent: MissionAgent = agent) -> None:
                    agent._tick(t)
                    _base_faults(t)
                    if agent_restarts and t >= agent_restarts[0]:
                        agent_restarts.pop(0)
                        harness.append(Event(t=t, kind="fault", detail="agent killed"))
                        report(f"  agent killed at {t:.1f} s simulated")
                        raise AgentKilledError

                platform.on_tick = on_tick
                try:
                    completed = agent.run()
                    break
                except AgentKilledError:
                    # the process is gone: no goodbye on the link, propulsion unpowered
                    platform.stop("off")
                    platform.on_tick = _base_faults
                    agent_s.close()
                    agent_s = None
                    end = platform.time + faults.agent_down_s
                    while platform.time < end:
                        platform.tick()
                    harness.append(Event(t=platform.time, kind="fault", detail="agent started"))
                    report(f"  agent started again at {platform.time:.1f} s simulated")
            bridge = base.bridge
            # events are reliable: give the last ones a moment to land before counting
            deadline = time.perf_counter() + 2.0
            while len(bridge.events[VEHICLE]) < len(events) and time.perf_counter() < deadline:
                time.sleep(0.01)
            link.close()
            # the base's records
            progress = bridge.progress(VEHICLE)
            assert progress is not None
            legs = sorted(progress.records.values(), key=lambda r: r.seq)
            photo_rows = _copy_photos(bridge, out / "photos")
            base_events = list(bridge.events[VEHICLE])
        finally:
            if view is not None:
                view.close()
            base.close()
            for sess in (agent_s, router):
                if sess is not None:
                    sess.close()
    wall = time.perf_counter() - wall0
    sim_s = platform.time
    with (out / "legs.csv").open("w", newline="", encoding="utf-8") as f:
        w = csv.writer(f)
        w.writerow(["seq", "started_s", "completed_s", "attempts"])
        for r in legs:
            w.writerow([r.seq, _num(r.started_t), _num(r.completed_t), r.served])
    with (out / "photos.csv").open("w", newline="", encoding="utf-8") as f:
        w = csv.writer(f)
        w.writerow(["sample_id", "seq", "t", "x", "y", "sha256", "bytes"])
        for p in photo_rows:
            w.writerow([p["sample_id"], p["seq"], p["t"], p["x"], p["y"], p["sha256"], p["bytes"]])
    _write_events(out / "events.csv", sorted([*events, *harness], key=lambda e: e.t))
    tel = np.array(platform.sim.tel)
    write_csv(out / "telemetry.csv", TELEMETRY_COLUMNS, tel)
    lane = lane_tracking(tel, mission.legs, params, platform.world)
    plot_run(plan, tel, photo_rows, out / "map.png")
    samples = [w.id for w in mission.waypoints if w.kind == "sample"]
    recorded = [r.seq for r in legs if r.completed_t is not None]
    summary: dict[str, Any] = {
        "mission_id": mission.mission_id,
        "completed": completed and progress.finished,
        "legs_planned": n,
        "legs_recorded": len(recorded),
        "record_equals_plan": recorded == list(range(n)),
        "samples_planned": len(samples),
        "photos_stored": len(photo_rows),
        "every_sample_photographed": sorted(p["sample_id"] for p in photo_rows) == sorted(samples),
        "leg_serves": sum(r.served for r in legs),
        "events_received_by_base": len(base_events),
        "messages_dropped": loss.dropped if loss is not None else 0,
        "messages_lost_in_link_cuts": loss.cut_dropped if loss is not None else 0,
        "stops": [{"t": e.t, "seq": e.seq, "detail": e.detail} for e in events if e.kind == "stop"],
        "agent_restarts": len(faults.agent_restarts) - len(agent_restarts),
        "base_restarts": base.restarts,
        "messages_passed": loss.passed if loss is not None else None,
        "wheel_lane_offset_m": lane,
        "max_distance_from_planned_path_m": off_path(plan, tel),
        "ticks_with_a_wheel_outside_the_field": wheels_outside(plan, tel, params),
        "simulated_s": round(sim_s, 2),
        "wall_s": round(wall, 2),
        "simulated_s_per_wall_s": round(sim_s / wall, 1) if wall > 0 else None,
        "implementation": platform.sim.implementation,
    }
    (out / "summary.json").write_text(json.dumps(summary, indent=2) + "\n", encoding="utf-8")
    return summary


def lane_tracking(
    tel: NDArray[np.float64],
    legs: list[MissionLeg],
    params: VehicleParams,
    world: World | None = None,
) -> dict[str, float]:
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
        return {"rms": math.nan, "p95": math.nan, "max": math.nan}
    return Stats.of(np.concatenate(offsets)).as_dict()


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


def plot_run(
    plan: Plan, tel: NDArray[np.float64], photos: list[dict[str, Any]], path: Path
) -> None:
    """A map of the run: field, crop rows, planned path, the driven track and the samples
    (filled: photographed and stored at the base)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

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
    shot = {p["sample_id"] for p in photos}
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


class _Base:
    """The base station's side: a session and the bridge on a persistent store, which can be
    restarted (closed and opened again on the same store) mid-mission."""

    def __init__(self, endpoints: ZenohEndpoints, store: Path, mission: Mission) -> None:
        self.endpoints, self.store, self.mission = endpoints, store, mission
        self.restarts = 0
        self._open()

    def _open(self) -> None:
        self.session = open_session(self.endpoints)
        self.bridge = Bridge(self.session, FARM, self.store)
        self.bridge.assign(VEHICLE, self.mission)

    def restart(self) -> None:
        self.close()
        self._open()
        self.restarts += 1

    def close(self) -> None:
        self.bridge.close()
        self.session.close()


def _num(v: float | None) -> str:
    return "" if v is None or not math.isfinite(v) else f"{v:.2f}"


def _copy_photos(bridge: Bridge, dest: Path) -> list[dict[str, Any]]:
    """The photos the base stored, with their metadata, copied out as <sample_id>.png."""
    dest.mkdir(parents=True, exist_ok=True)
    rows = []
    for meta_file in sorted(bridge.photos.root.glob("*/*.json")):
        meta = json.loads(meta_file.read_text(encoding="utf-8"))
        sha = meta_file.stem
        shutil.copyfile(bridge.photos.path(sha), dest / f"{meta['sample_id']}.png")
        rows.append({**meta, "sha256": sha})
    rows.sort(key=lambda r: (r["seq"], r["sample_id"]))
    return rows


def _write_events(path: Path, events: list[Event]) -> None:
    with path.open("w", newline="", encoding="utf-8") as f:
        w = csv.writer(f)
        w.writerow(["t", "kind", "seq", "detail"])
        for e in events:
            w.writerow([f"{e.t:.2f}", e.kind, "" if e.seq is None else e.seq, e.detail])

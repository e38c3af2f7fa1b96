"""The whole chain on one machine, with faults: a mission driven by the simulated vehicle's
agent against a base station over a real Zenoh router on a free loopback port.

The harness plays the world around the agent: it injects the faults of `Faults` on their
schedule (message loss and link cuts on the agent's link, GPS outages in the simulator, the
agent killed and started again on its persisted state, the base station restarted), and the
operator who sends resume once a cut link is back. It runs until the base says the mission is
done or the agent gives up, then writes the base's records (legs, photos), the events, the
vehicle's true state and a summary.

The base station is whatever `BaseStation` the caller opens (agbot wires the server's bridge
in): the vehicle does not import the server.
"""

from __future__ import annotations

import csv
import dataclasses
import json
import math
import socket
import tempfile
import time
from collections.abc import Callable, Iterator, Sequence
from contextlib import ExitStack, contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any, Protocol

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, ValidationError, field_validator

from planner.mission import Plan
from protocol.geometry import Pose2D
from protocol.keys import VehicleKeys
from protocol.messages import CommandName, Event
from protocol.mission import Mission
from protocol.transport import ZenohEndpoints
from protocol.vehicle import VehicleParams
from transport import Handle, Link, LossyLink, MessageLoss, ZenohLink
from vehicle_agent.link.agent_link import AgentLink
from vehicle_agent.link.mission_client import MissionClient
from vehicle_agent.platforms.sim import SimPlatform, world_for
from vehicle_agent.runner import MissionAgent
from vehicle_agent.sim.analysis import Stats
from vehicle_agent.sim.camera import SowingDrift
from vehicle_agent.sim.metrics import lane_tracking, off_path, wheels_outside
from vehicle_agent.sim.plots import plot_run
from vehicle_agent.sim.replay import write_csv
from vehicle_agent.sim.scenario import Disturbances
from vehicle_agent.sim.simulator import TELEMETRY_COLUMNS

if TYPE_CHECKING:
    from viz import LiveView

Window = tuple[float, float]
FARM = "field-sim"
VEHICLE = "sim01"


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


class BaseLeg(Protocol):
    """The base station's record of one leg (`server.progress.LegRecord` is one)."""

    @property
    def seq(self) -> int: ...
    @property
    def started_t(self) -> float | None: ...
    @property
    def completed_t(self) -> float | None: ...
    @property
    def served(self) -> int:
        """How often the base served the leg (across retries and restarts)."""
        ...


@dataclass(frozen=True)
class StoredPhoto:
    """A photo the base stored: its sample, leg, pose and time as the agent sent them, its
    sha256 and size [bytes]."""

    sample_id: str
    seq: int
    t: float
    x: float
    y: float
    sha256: str
    bytes: int


@dataclass(frozen=True)
class BaseRecord:
    """What the base station recorded of the mission: its legs by seq, whether it counts the
    mission finished, how many of the agent's events it received, its photos."""

    legs: Sequence[BaseLeg]
    finished: bool
    events: int
    photos: list[StoredPhoto]


class BaseStation(Protocol):
    """What the harness needs of the base station, which has assigned the mission to
    `VEHICLE` of `FARM`."""

    @property
    def restarts(self) -> int: ...

    def restart(self) -> None:
        """Close the base and open it again on the same store."""
        ...

    def last_heartbeat_t(self) -> float | None:
        """The agent's time [s] in the last heartbeat the base received (None: none yet)."""
        ...

    def command(self, name: CommandName) -> int:
        """Send the vehicle an operator command; its id."""
        ...

    def events_received(self) -> int: ...

    def record(self, photos_to: Path) -> BaseRecord:
        """The base's record, its photos copied to `photos_to` as <sample_id>.png."""
        ...

    def close(self) -> None: ...


# the base station, opened on the router at these endpoints with its store in this directory,
# the mission assigned to the vehicle
BaseFactory = Callable[[ZenohEndpoints, Path, Mission], BaseStation]


@dataclass(frozen=True)
class Stop:
    t: float
    seq: int | None
    detail: str


@dataclass(frozen=True)
class FieldSimSummary:
    """The outcome of a run (summary.json). Lengths [m], times [s]; `wheel_lane_offset_m`
    over all lane legs, `max_distance_from_planned_path_m` the worst per kind of leg."""

    mission_id: str
    completed: bool
    legs_planned: int
    legs_recorded: int
    record_equals_plan: bool
    samples_planned: int
    photos_stored: int
    every_sample_photographed: bool
    leg_serves: int
    events_received_by_base: int
    messages_dropped: int
    messages_lost_in_link_cuts: int
    stops: list[Stop]
    agent_restarts: int
    base_restarts: int
    messages_passed: int | None
    wheel_lane_offset_m: Stats
    max_distance_from_planned_path_m: dict[str, float]
    ticks_with_a_wheel_outside_the_field: int
    simulated_s: float
    wall_s: float
    simulated_s_per_wall_s: float | None
    implementation: str

    def as_json(self) -> dict[str, Any]:
        return dataclasses.asdict(self)


def free_port() -> int:
    """A TCP port on the loopback interface that nothing listens on now."""
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port: int = s.getsockname()[1]
        return port


def start_pose(plan: Plan) -> Pose2D:
    """Where the vehicle sets off, facing its first leg."""
    return plan.mission.set_off or Pose2D(x=plan.start[0], y=plan.start[1], theta=0.0)


@contextmanager
def _router(endpoint: str) -> Iterator[None]:
    """A Zenoh router (a Python session in router mode) listening at `endpoint`."""
    router = ZenohLink(ZenohEndpoints(mode="router", listen=[endpoint]))
    try:
        yield
    finally:
        router.close()


# In lockstep the simulated world waits while the agent waits for the base: an answer's wall
# time costs no simulated time, and a wall-clock timeout would make a busy machine's run differ
# (a retry, a hold, every later leg shifted). The link's faults are decided in simulated time
# (`MessageLoss`, a dropped query returns at once); the wall clock only bounds a base gone.
LOCKSTEP_WAIT_S = 10.0


def _agent_link(
    endpoints: ZenohEndpoints, loss: MessageLoss | None, clock: Callable[[], float]
) -> tuple[Link, AgentLink]:
    """A session on the router and the vehicle's link over it, losing what `loss` drops."""
    session: Link = ZenohLink(endpoints)
    if loss is not None:
        session = LossyLink(session, loss)
    keys = VehicleKeys(FARM, VEHICLE)
    return session, AgentLink(session, keys, clock=clock, timeout_s=LOCKSTEP_WAIT_S)


def _message_loss(faults: Faults, clock: Callable[[], float]) -> MessageLoss | None:
    if faults.drop_rate <= 0 and not faults.link_cuts:
        return None
    return MessageLoss(faults.drop_rate, faults.seed, cuts=list(faults.link_cuts), clock=clock)


def _live_view(plan: Plan, params: VehicleParams, row_spacing: float, port: int) -> LiveView:
    import viser

    from viz import LiveView

    return LiveView(
        viser.ViserServer(port=port, verbose=False),
        plan.mission,
        wheel_positions=[w.position for w in params.wheels],
        row_spacing=row_spacing,
    )


class FieldSim:
    """One run of a mission: the simulated vehicle, and its agent (started again when a fault
    kills it), against `base` on the router at `endpoints`; the agent keeps its state in
    `agent_dir`."""

    def __init__(
        self,
        plan: Plan,
        base: BaseStation,
        endpoints: ZenohEndpoints,
        agent_dir: Path,
        *,
        row_spacing: float,
        params: VehicleParams,
        seed: int,
        faults: Faults,
        drift: SowingDrift,
        row_camera: bool,
        view: LiveView | None,
        report: Callable[[str], None],
        wall0: float,
    ) -> None:
        self.mission = mission = plan.mission
        self.base, self.endpoints, self.agent_dir = base, endpoints, agent_dir
        self.faults, self.view, self.report, self.wall0 = faults, view, report, wall0
        self.params = params
        self.platform = SimPlatform(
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
        self.loss = _message_loss(faults, clock=lambda: self.platform.time)
        self.events: list[Event] = []  # the agent's, across restarts
        self.harness: list[Event] = []  # what the harness did (faults, the operator)
        self._base_restarts = list(faults.base_restarts)
        self._agent_restarts = list(faults.agent_restarts)
        self._cuts_to_resume = [t1 for _, t1 in faults.link_cuts]
        self._session: Any = None
        self._link: AgentLink | None = None  # the last agent's (a killed one's, while down)
        self._step = max(1, len(mission.legs) // 10)

    @property
    def agent_restarts(self) -> int:
        return len(self.faults.agent_restarts) - len(self._agent_restarts)

    def run(self) -> bool:
        """Drive the mission to its end: True if the base says it is done."""
        while True:
            agent, faults = self._start_agent()
            try:
                return agent.run()
            except AgentKilledError:
                faults.remove()
                self._down(agent)

    def _start_agent(self) -> tuple[MissionAgent, Handle]:
        """A new agent on its persisted state, and the harness's tick after the agent's."""
        self._session, self._link = _agent_link(
            self.endpoints, self.loss, clock=lambda: self.platform.time
        )
        client = MissionClient.open(self.mission.mission_id, self.agent_dir / "mission.json")
        agent = MissionAgent(
            self._link, client, self.platform, geofence=self.mission.geofence, events=self.events
        )
        agent.on_leg(self._on_leg)
        if self.view is not None:
            agent.on_telemetry(self.view.feed)
            agent.on_event(self.view.feed)
        return agent, self.platform.on_tick(self._after_agent_tick)

    def _after_agent_tick(self, t: float) -> None:
        self._base_faults(t)
        if self._agent_restarts and t >= self._agent_restarts[0]:
            self._agent_restarts.pop(0)
            self._log(t, "fault", "agent killed")
            self.report(f"  agent killed at {t:.1f} s simulated")
            raise AgentKilledError

    def _down(self, agent: MissionAgent) -> None:
        """The killed agent's process is gone (no goodbye on the link, propulsion unpowered)
        for `agent_down_s`; the world goes on."""
        agent.detach()
        self.platform.stop("off")
        down = self.platform.on_tick(self._base_faults)
        self._session.close()
        self._session = None
        end = self.platform.time + self.faults.agent_down_s
        while self.platform.time < end:
            self.platform.tick()
        down.remove()
        self._log(self.platform.time, "fault", "agent started")
        self.report(f"  agent started again at {self.platform.time:.1f} s simulated")

    def _base_faults(self, t: float) -> None:
        if self._base_restarts and t >= self._base_restarts[0]:
            self._base_restarts.pop(0)
            self.base.restart()
            self._log(t, "fault", "base station restarted")
            self.report(f"  base station restarted at {t:.1f} s simulated")
        if self._cuts_to_resume and t >= self._cuts_to_resume[0]:
            hb = self.base.last_heartbeat_t()
            if hb is not None and hb >= self._cuts_to_resume[0]:
                # the operator sees the vehicle again and tells it to go on
                self._cuts_to_resume.pop(0)
                command_id = self.base.command("resume")
                self._wait_for_push()
                self._log(t, "operator", f"resume #{command_id}")
                self.report(f"  link back: operator sent resume at {t:.1f} s simulated")

    def _wait_for_push(self) -> None:
        """The push lands in wall time: wait for it, so that a run stays repeatable in
        simulated time (if it was lost, a heartbeat brings it)."""
        deadline = time.perf_counter() + LOCKSTEP_WAIT_S
        while self._link and not self._link.commands and time.perf_counter() < deadline:
            time.sleep(0.0005)

    def _on_leg(self, seq: int, t: float | None) -> None:
        n = len(self.mission.legs)
        if t is not None and (seq % self._step == 0 or seq == n - 1):
            self.report(
                f"  leg {seq + 1}/{n} done at {t:7.1f} s simulated "
                f"({time.perf_counter() - self.wall0:.1f} s wall)"
            )

    def _log(self, t: float, kind: str, detail: str) -> None:
        self.harness.append(Event(t=t, kind=kind, detail=detail))

    def record(self, photos_to: Path) -> BaseRecord:
        """The base's record once the agent's last events have landed (they are reliable:
        give them a moment before counting)."""
        deadline = time.perf_counter() + LOCKSTEP_WAIT_S
        while self.base.events_received() < len(self.events) and time.perf_counter() < deadline:
            time.sleep(0.01)
        if self._link is not None:
            self._link.close()
        return self.base.record(photos_to)

    def close(self) -> None:
        """Close the agent's session (the view is the caller's)."""
        if self._session is not None:
            self._session.close()


def run_field_sim(
    plan: Plan,
    out: Path,
    *,
    open_base: BaseFactory,
    row_spacing: float,
    params: VehicleParams | None = None,
    seed: int = 0,
    faults: Faults | None = None,
    sowing_drift: float = 0.0,
    row_camera: bool = True,
    viz_port: int | None = None,
    report: Callable[[str], None] = print,
) -> FieldSimSummary:
    """Run the mission of `plan` through the base `open_base` opens and the agent over
    Zenoh; write OUT's files and return the summary. `sowing_drift`: the rows were sown off
    the plan by about this [m] (`SowingDrift.seeded(seed)`); lane offsets are then measured
    from the lanes as sown. `row_camera`: lane legs follow the rows seen by the crop-row
    camera. `viz_port`: serve the live 3D view there (it stays up until the run ends)."""
    params = params or VehicleParams()
    out.mkdir(parents=True, exist_ok=True)
    (out / "mission.json").write_text(
        plan.mission.model_dump_json(indent=1) + "\n", encoding="utf-8"
    )
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    faults = faults or Faults()
    drift = SowingDrift.seeded(seed, scale=sowing_drift) if sowing_drift > 0 else SowingDrift()
    wall0 = time.perf_counter()
    with ExitStack() as stack:  # closed in reverse: the run, the base, the router, the store
        tmp = Path(stack.enter_context(tempfile.TemporaryDirectory(prefix="agbot-field-sim-")))
        stack.enter_context(_router(endpoint))
        client = ZenohEndpoints(mode="client", connect=[endpoint])
        base = open_base(client, tmp / "base", plan.mission)
        stack.callback(base.close)
        view = None
        if viz_port is not None:
            view = _live_view(plan, params, row_spacing, viz_port)
            stack.callback(view.close)
            report(f"  live 3D view: http://localhost:{viz_port}")
        run = FieldSim(
            plan, base, client, tmp / "agent", row_spacing=row_spacing, params=params,
            seed=seed, faults=faults, drift=drift, row_camera=row_camera, view=view,
            report=report, wall0=wall0,
        )  # fmt: skip
        stack.callback(run.close)
        completed = run.run()
        record = run.record(out / "photos")
    summary = _summary(plan, run, record, completed, wall_s=time.perf_counter() - wall0)
    _write_outputs(out, plan, run, record, summary)
    return summary


def _summary(
    plan: Plan, run: FieldSim, record: BaseRecord, completed: bool, *, wall_s: float
) -> FieldSimSummary:
    mission, platform, loss = plan.mission, run.platform, run.loss
    tel = np.array(platform.sim.tel)
    n = len(mission.legs)
    samples = [w.id for w in mission.waypoints if w.kind == "sample"]
    recorded = [r.seq for r in record.legs if r.completed_t is not None]
    sim_s = platform.time
    return FieldSimSummary(
        mission_id=mission.mission_id,
        completed=completed and record.finished,
        legs_planned=n,
        legs_recorded=len(recorded),
        record_equals_plan=recorded == list(range(n)),
        samples_planned=len(samples),
        photos_stored=len(record.photos),
        every_sample_photographed=sorted(p.sample_id for p in record.photos) == sorted(samples),
        leg_serves=sum(r.served for r in record.legs),
        events_received_by_base=record.events,
        messages_dropped=loss.dropped if loss is not None else 0,
        messages_lost_in_link_cuts=loss.cut_dropped if loss is not None else 0,
        stops=[Stop(t=e.t, seq=e.seq, detail=e.detail) for e in run.events if e.kind == "stop"],
        agent_restarts=run.agent_restarts,
        base_restarts=run.base.restarts,
        messages_passed=loss.passed if loss is not None else None,
        wheel_lane_offset_m=lane_tracking(tel, mission.legs, run.params, platform.world),
        max_distance_from_planned_path_m=off_path(plan, tel),
        ticks_with_a_wheel_outside_the_field=wheels_outside(plan, tel, run.params),
        simulated_s=round(sim_s, 2),
        wall_s=round(wall_s, 2),
        simulated_s_per_wall_s=round(sim_s / wall_s, 1) if wall_s > 0 else None,
        implementation=platform.sim.implementation,
    )


def _write_outputs(
    out: Path, plan: Plan, run: FieldSim, record: BaseRecord, summary: FieldSimSummary
) -> None:
    """legs.csv and photos.csv (the base's records), events.csv (the agent's and the
    harness's), telemetry.csv (true state), map.png and summary.json."""
    with (out / "legs.csv").open("w", newline="", encoding="utf-8") as f:
        w = csv.writer(f)
        w.writerow(["seq", "started_s", "completed_s", "attempts"])
        for r in record.legs:
            w.writerow([r.seq, _num(r.started_t), _num(r.completed_t), r.served])
    with (out / "photos.csv").open("w", newline="", encoding="utf-8") as f:
        w = csv.writer(f)
        w.writerow(["sample_id", "seq", "t", "x", "y", "sha256", "bytes"])
        for p in record.photos:
            w.writerow([p.sample_id, p.seq, p.t, p.x, p.y, p.sha256, p.bytes])
    _write_events(out / "events.csv", sorted([*run.events, *run.harness], key=lambda e: e.t))
    tel = np.array(run.platform.sim.tel)
    write_csv(out / "telemetry.csv", TELEMETRY_COLUMNS, tel)
    plot_run(plan, tel, [p.sample_id for p in record.photos], out / "map.png")
    (out / "summary.json").write_text(
        json.dumps(summary.as_json(), indent=2) + "\n", encoding="utf-8"
    )


def _num(v: float | None) -> str:
    return "" if v is None or not math.isfinite(v) else f"{v:.2f}"


def _write_events(path: Path, events: list[Event]) -> None:
    with path.open("w", newline="", encoding="utf-8") as f:
        w = csv.writer(f)
        w.writerow(["t", "kind", "seq", "detail"])
        for e in events:
            w.writerow([f"{e.t:.2f}", e.kind, "" if e.seq is None else e.seq, e.detail])

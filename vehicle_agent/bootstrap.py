"""The vehicle's start: from its options to a mission driven on a real-time loop.

It opens the link to the base station, waits until the base has assigned the vehicle a mission
(the heartbeat's answer names it), takes the mission's plan (kept from an earlier run, or asked
from the base), builds the platform where the mission stands (`resume_point`), starts the
fixed-rate control loop on its own thread and carries out the mission: legs and photos through
the base, safety stops, the operator's commands. Its progress persists in `data_dir`, so a
restarted agent goes on at the next undone leg; the missions it has completed are kept there
too (`FinishedMissions`), so that a base still naming one is not driven again. The loop's
jitter and overruns go out with the telemetry and are written to `data_dir/loop.json` at the
end.

The simulator is imported only for `platform="sim"`: the real vehicle never loads it.
"""

from __future__ import annotations

import dataclasses
import json
import time
from collections.abc import Callable, Collection
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Literal

from geo import Projector
from protocol.geometry import Pose2D
from protocol.keys import VehicleKeys
from protocol.messages import Heartbeat
from protocol.mission import Mission
from protocol.transport import ZenohEndpoints
from protocol.vehicle import VehicleParams
from transport import Link, LinkError, ZenohLink
from vehicle_agent.control.legs import end_pose
from vehicle_agent.link.agent_link import AgentLink
from vehicle_agent.link.mission_client import MissionClient
from vehicle_agent.loop import RealtimePlatform
from vehicle_agent.platforms.camera import Camera, CommandCamera, HttpSnapshotCamera
from vehicle_agent.platforms.gps_time import SysfsPps
from vehicle_agent.platforms.hardware import CanPlatform
from vehicle_agent.platforms.nmea import NmeaReader
from vehicle_agent.runner import MissionAgent
from vehicle_agent.safety import SafetyConfig

PPS_EXAMPLE = "/sys/class/pps/pps0/assert"

if TYPE_CHECKING:
    from vehicle_agent.platforms.sim import SimPlatform
    from viz import LiveView


class AgentError(RuntimeError):
    """A problem an operator must fix (the message says which)."""


@dataclass(frozen=True)
class AgentOptions:
    endpoints: ZenohEndpoints
    farm: str
    vehicle: str
    data_dir: Path
    platform: Literal["sim", "hardware"] = "sim"
    sim_mission: Path | None = None  # the mission's plan (frame, geofence, the sim's field)
    can_interface: str = "socketcan"
    can_channel: str = "can0"
    nmea_port: str = "/dev/ttyUSB0"  # or a pyserial URL (socket://host:port, loop://)
    nmea_baud: int = 115200
    pps: Path | None = None  # the GPS receiver's PPS device's assert file (PPS_EXAMPLE)
    camera_url: str | None = None  # the sample camera: an HTTP snapshot URL ...
    camera_command: str | None = None  # ... or a capture command naming {out}
    viz_port: int | None = None  # the live 3D view (viser) on this port
    row_spacing: float = 0.5
    hz: float = 50.0
    speed: float = 1.0
    seed: int = 0
    wait_for_mission_s: float = 60.0
    keep_serving: bool = False  # after a mission, stay connected and wait for the next
    viz_host: str = "127.0.0.1"  # the live 3D view's address (it has no login)
    safety: SafetyConfig = field(default_factory=SafetyConfig)
    params: VehicleParams = field(default_factory=VehicleParams)


@dataclass(frozen=True)
class AgentOutcome:
    """How a run ended (what `loop.json` holds): `loop` is the control loop's figures
    (`LoopStats.summary`)."""

    mission_id: str
    completed: bool
    mode: str
    photos: int
    simulated_s: float
    wall_s: float
    loop: dict[str, float]


class FinishedMissions:
    """The missions this vehicle has completed, one id a line in a file of its data."""

    def __init__(self, path: Path) -> None:
        self.path = path

    def ids(self) -> list[str]:
        return self.path.read_text().split() if self.path.exists() else []

    def add(self, mission_id: str) -> None:
        with self.path.open("a") as f:
            f.write(mission_id + "\n")


def wait_for_mission(
    link: AgentLink,
    *,
    timeout_s: float,
    report: Callable[[str], None],
    done: Collection[str] = (),
) -> str:
    """Heartbeat the base until it names the mission assigned to this vehicle (one not in
    `done`: a base still naming a finished mission has no new job yet)."""
    t0 = time.monotonic()
    said = False
    while time.monotonic() - t0 < timeout_s:
        reply = link.heartbeat(Heartbeat(t=0.0, mode="idle", uptime_s=time.monotonic() - t0))
        if reply is not None and reply.mission_id and reply.mission_id not in done:
            return reply.mission_id
        if not said:
            report("  waiting for the base station to assign a mission ...")
            said = True
        time.sleep(0.5)
    raise AgentError(f"no mission assigned within {timeout_s:g} s (is the base station up?)")


def fetch_mission(
    link: AgentLink, mission_id: str, data_dir: Path, *, report: Callable[[str], None]
) -> Mission:
    """The assigned mission's plan: kept from an earlier run, or asked from the base (a
    restarted agent needs no base to know its field)."""
    path = data_dir / "plan.json"
    try:
        kept = Mission.model_validate_json(path.read_text(encoding="utf-8"))
        if kept.mission_id == mission_id:
            return kept
    except (OSError, ValueError):
        pass
    for _ in range(5):
        reply = link.fetch_mission(mission_id)
        if reply is not None and reply.mission is not None:
            data_dir.mkdir(parents=True, exist_ok=True)
            tmp = path.with_suffix(".tmp")
            tmp.write_text(reply.mission.model_dump_json(), encoding="utf-8")
            tmp.replace(path)
            report(f"  the plan of mission {mission_id[:12]} came from the base")
            return reply.mission
        if reply is not None:
            raise AgentError(f"the base refused the plan: {reply.error}")
    raise AgentError("the base did not send the mission's plan (5 tries)")


def resume_point(
    mission: Mission, client: MissionClient, params: VehicleParams
) -> tuple[int, Pose2D]:
    """The leg to drive next (after the last completed, its report pending or not) and
    where the vehicle stands then: the end of that leg, or the set-off point."""
    done = client.pending if client.pending is not None else client.acked
    start = mission.set_off or Pose2D(x=0.0, y=0.0, theta=0.0)
    if done >= 0:
        # facing as it drove that leg: a lane driven backwards ends facing back along it
        start = end_pose(mission.legs[done].potential, params) or start
    return min(max(done + 1, 0), len(mission.legs) - 1), start


def build_platform(
    mission: Mission, client: MissionClient, opts: AgentOptions
) -> SimPlatform | CanPlatform:
    """The platform `opts.platform` names, set where the mission stands."""
    if opts.platform == "sim":
        return sim_platform(mission, client, opts)
    return hardware_platform(mission, client, opts)


def sim_platform(mission: Mission, client: MissionClient, opts: AgentOptions) -> SimPlatform:
    """The simulated vehicle, set where the mission stands (`resume_point`)."""
    from vehicle_agent.platforms.sim import SimPlatform, world_for

    nxt, start = resume_point(mission, client, opts.params)
    return SimPlatform(
        mission.legs[nxt],
        start=start,
        world=world_for(
            mission.legs, row_spacing=opts.row_spacing, track=opts.params.track, seed=opts.seed
        ),
        params=opts.params,
        seed=opts.seed,
    )


def hardware_platform(mission: Mission, client: MissionClient, opts: AgentOptions) -> CanPlatform:
    """The vehicle on its CAN bus and NMEA line."""
    import can
    import serial

    camera = hardware_camera(opts)
    if camera is None and mission.stats.samples > 0:
        raise AgentError(
            f"--platform hardware: the mission has {mission.stats.samples} sample points to "
            "photograph: give the camera with --camera-url or --camera-command"
        )
    nxt, start = resume_point(mission, client, opts.params)  # the start is only the first estimate
    try:
        bus = can.Bus(channel=opts.can_channel, interface=opts.can_interface)
    except (can.CanError, OSError, ValueError, ImportError) as e:
        raise AgentError(f"CAN {opts.can_interface}:{opts.can_channel}: {e}") from None
    try:
        port = serial.serial_for_url(opts.nmea_port, baudrate=opts.nmea_baud, timeout=0)
    except (serial.SerialException, ValueError) as e:
        bus.shutdown()
        raise AgentError(f"NMEA {opts.nmea_port}: {e}") from None
    if opts.pps is not None and not opts.pps.is_file():
        bus.shutdown()
        port.close()
        raise AgentError(f"--pps {opts.pps}: no such file (a PPS device's, e.g. {PPS_EXAMPLE})")
    pps = SysfsPps(opts.pps) if opts.pps is not None else None
    return CanPlatform(
        mission.legs[nxt],
        bus=bus,
        nmea=NmeaReader(port, Projector.from_frame(mission.frame)),
        start=start,
        params=opts.params,
        hz=opts.hz,
        camera=camera,
        pps=pps,
    )


def hardware_camera(opts: AgentOptions) -> Camera | None:
    if opts.camera_url is not None and opts.camera_command is not None:
        raise AgentError("--camera-url and --camera-command: give one camera, not both")
    try:
        if opts.camera_url is not None:
            return HttpSnapshotCamera(opts.camera_url)
        if opts.camera_command is not None:
            return CommandCamera(opts.camera_command)
    except ValueError as e:
        raise AgentError(str(e)) from None
    return None


def live_view(mission: Mission, agent: MissionAgent, opts: AgentOptions) -> LiveView:
    """The viser view of this vehicle, its buttons and slider wired to the agent."""
    import viser

    from viz import LiveView

    # loopback unless told: the view has buttons and a joystick and no login
    server = viser.ViserServer(host=opts.viz_host, port=opts.viz_port or 8081, verbose=False)
    view = LiveView(
        server,
        mission,
        wheel_positions=[w.position for w in opts.params.wheels],
        row_spacing=opts.row_spacing,
        on_command=agent.local_command,
        on_speed=lambda v: _tune_speed(agent, v),
        on_teleop=agent.teleop,
    )
    agent.on_telemetry(view.feed)
    agent.on_event(view.feed)
    return view


def _tune_speed(agent: MissionAgent, v: float) -> None:
    agent.tune({"v_ref": v}, source="gui")  # a refusal is logged as an event


def read_mission(path: Path) -> Mission:
    """The mission's plan given on the command line (`--mission`)."""
    try:
        return Mission.model_validate_json(path.read_text(encoding="utf-8"))
    except (OSError, ValueError) as e:
        raise AgentError(f"--mission {path}: {e}") from None


def open_link(opts: AgentOptions) -> tuple[Link, AgentLink]:
    """The session to the base station's router and the vehicle's link over it."""
    try:
        session = ZenohLink(opts.endpoints)
    except LinkError as e:
        who = f" as {opts.endpoints.user!r}" if opts.endpoints.user else " without credentials"
        raise AgentError(
            f"cannot join the Zenoh router at {', '.join(opts.endpoints.connect)}{who} "
            f"(is it up, and are the credentials right?): {str(e).split(' at ')[0]}"
        ) from None
    return session, AgentLink(session, VehicleKeys(opts.farm, opts.vehicle))


def run_agent(opts: AgentOptions, *, report: Callable[[str], None] = print) -> AgentOutcome:
    """Run until the mission is done, aborted or failed; the outcome and the loop's figures.
    With `keep_serving`, the vehicle stays connected after each mission and waits for the
    next, until Ctrl-C (the last mission's outcome then)."""
    given = read_mission(opts.sim_mission) if opts.sim_mission is not None else None
    if opts.platform == "hardware" and opts.speed != 1.0:
        raise AgentError("--speed: the hardware runs in real time only")
    session, link = open_link(opts)
    try:
        outcome = _serve(link, given, opts, report)
        ended = {outcome.mission_id}  # done or not: the base's next job is another mission
        while opts.keep_serving:
            report(
                f"  mission {outcome.mission_id[:12]} "
                f"{'completed' if outcome.completed else 'ended: ' + outcome.mode}; "
                f"{opts.vehicle} stays connected, waiting for its next job (Ctrl-C stops)"
            )
            try:
                outcome = _serve(link, None, opts, report, skip=ended)
                ended.add(outcome.mission_id)
            except KeyboardInterrupt:
                return outcome
            except AgentError as e:
                if not str(e).startswith("no mission assigned"):
                    raise
                # no job yet: the heartbeats go on, and so does the wait
        return outcome
    except KeyboardInterrupt:
        raise AgentError("interrupted while waiting for a mission") from None
    finally:
        link.close()
        session.close()


def _serve(
    link: AgentLink,
    given: Mission | None,
    opts: AgentOptions,
    report: Callable[[str], None],
    *,
    skip: Collection[str] = (),
) -> AgentOutcome:
    """The assigned mission (not one in `skip`), driven on the platform; its outcome kept in
    `opts.data_dir`."""
    finished = FinishedMissions(opts.data_dir / "finished.txt")
    mission_id = wait_for_mission(
        link, timeout_s=opts.wait_for_mission_s, report=report, done={*finished.ids(), *skip}
    )
    mission = given or fetch_mission(link, mission_id, opts.data_dir, report=report)
    if mission_id != mission.mission_id:
        raise AgentError(
            f"the base assigned mission {mission_id[:12]}, but --sim-mission is "
            f"{mission.mission_id[:12]}: --mission must be the assigned one"
        )
    client = MissionClient.open(mission_id, opts.data_dir / "mission.json")
    rt = RealtimePlatform(build_platform(mission, client, opts), hz=opts.hz, speed=opts.speed)
    try:
        agent = MissionAgent(
            link, client, rt, safety=opts.safety, geofence=mission.geofence, heartbeat_thread=True
        )
        outcome = _drive(agent, rt, mission, opts, report)
    finally:
        rt.close()
    (opts.data_dir / "loop.json").write_text(
        json.dumps(dataclasses.asdict(outcome), indent=2) + "\n"
    )
    if outcome.completed:
        finished.add(mission_id)
    return outcome


def _drive(
    agent: MissionAgent,
    rt: RealtimePlatform,
    mission: Mission,
    opts: AgentOptions,
    report: Callable[[str], None],
) -> AgentOutcome:
    """Start the control loop and run the mission on it (Ctrl-C brakes to a stop)."""
    view = None
    if opts.viz_port is not None:
        view = live_view(mission, agent, opts)
        report(f"  live 3D view: http://{opts.viz_host}:{opts.viz_port}")
    report(
        f"agbot agent {opts.vehicle}: mission {mission.mission_id[:12]}, {len(mission.legs)} "
        f"legs, control loop {opts.hz:g} Hz" + (f" at {opts.speed:g}x" if opts.speed != 1 else "")
    )
    rt.start()
    wall0 = time.perf_counter()
    try:
        done = agent.run()
    except KeyboardInterrupt:
        rt.stop("brake")
        report("  interrupted: braking to a stop")
        done = False
    outcome = AgentOutcome(
        mission_id=mission.mission_id,
        completed=done,
        mode=agent.mode,
        photos=len(agent.client.photos),
        simulated_s=round(rt.time, 2),
        wall_s=round(time.perf_counter() - wall0, 2),
        loop=rt.loop.stats.summary(),
    )
    if view is not None:
        view.close()
    return outcome

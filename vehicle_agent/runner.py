"""The agent's mission runner: ask for a leg, drive it on the platform, photograph its sample,
upload the photo until the base has it, report the leg, and so on until the base says done.

A leg is reported only after its photo is acknowledged, so the base's record of a leg means
its photo is stored. Every control tick the safety supervisor (`vehicle_agent.safety`) is fed
the link's age, the GPS fix, the geofence and the operator's commands, and the platform is
stopped or released as it decides. Telemetry goes out at `telemetry_hz`; the heartbeat query
(which proves the link) at 1 Hz, retried every `heartbeat_retry_s` after a miss; both in the
platform's time.
"""

from __future__ import annotations

import logging
import threading
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

from pydantic import ValidationError

from protocol.messages import (
    CommandAck,
    CommandName,
    Event,
    Heartbeat,
    Mode,
    ParamUpdate,
    PhotoChunk,
    Telemetry,
    Teleop,
    chunks_of,
)
from protocol.mission import Geofence, MissionLeg
from transport import Callbacks, Handle
from vehicle_agent.control.manual import ManualInput
from vehicle_agent.link.agent_link import AgentLink
from vehicle_agent.link.mission_client import MissionClient
from vehicle_agent.link.mission_loop import run_mission
from vehicle_agent.platforms.base import (
    LiveTuning,
    ManualDriving,
    Photo,
    Platform,
    SampleCamera,
)
from vehicle_agent.platforms.camera import CameraError
from vehicle_agent.safety import SafetyConfig, Supervisor

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class PhotoRecord:
    sample_id: str
    seq: int
    photo: Photo
    sha256: str
    uploads: int  # rounds of upload it took


class Fence:
    """A geofence prepared for fast point tests."""

    def __init__(self, fence: Geofence) -> None:
        import shapely
        from shapely.geometry import Polygon

        poly = Polygon(fence.boundary).buffer(fence.margin, join_style="mitre")
        shapely.prepare(poly)
        self._poly = poly
        self._contains_xy = shapely.contains_xy

    def contains(self, x: float, y: float) -> bool:
        return bool(self._contains_xy(self._poly, x, y))


NO_TUNING = "this vehicle cannot be tuned while it drives"
V_REF_MAX = 2.0  # [m/s] about the vehicle's top speed on gravel (thesis section 8.2)


def check_overrides(overrides: dict[str, Any]) -> str | None:
    """Why these live settings are refused (what `ParamUpdate` refuses: an unknown field, an
    invalid value or combination; and v_ref above the top speed), or None."""
    try:
        upd = ParamUpdate(update_id=0, changes=overrides)
    except ValidationError as e:
        err = e.errors()[0]
        where = ".".join(str(x) for x in err["loc"]) or "settings"
        return f"{where}: {err['msg']}"
    v_ref = upd.changes.get("v_ref")
    if v_ref is not None and v_ref > V_REF_MAX:
        return f"v_ref {v_ref} above {V_REF_MAX} m/s"
    return None


@dataclass
class MissionAgent:
    link: AgentLink
    client: MissionClient
    platform: Platform
    safety: SafetyConfig = field(default_factory=SafetyConfig)
    geofence: Geofence | None = None
    telemetry_hz: float = 10.0
    heartbeat_s: float = 1.0
    heartbeat_retry_s: float = 0.2
    retry_s: float = 0.5  # the vehicle holds this long between unanswered queries
    camera_retry_s: float = 2.0  # and this long between failed camera triggers
    leg_budget_s: float = 600.0
    # True on a real-time loop: the heartbeat query runs on its own thread, never in a tick
    heartbeat_thread: bool = False
    mode: Mode = "idle"
    photos: dict[str, PhotoRecord] = field(default_factory=dict)
    events: list[Event] = field(default_factory=list)  # a list shared across restarts: one log
    supervisor: Supervisor = field(init=False)
    _legs: Callbacks[[int, float | None]] = field(default_factory=Callbacks, init=False)
    _telemetry: Callbacks[[Telemetry]] = field(default_factory=Callbacks, init=False)
    _events: Callbacks[[Event]] = field(default_factory=Callbacks, init=False)
    _ticks: Handle = field(init=False)
    # the platform's capabilities (None: it has not got it)
    _manual: ManualDriving | None = field(default=None, init=False)
    _tuning: LiveTuning | None = field(default=None, init=False)
    _camera: SampleCamera | None = field(default=None, init=False)
    _next_tel: float = 0.0
    _next_hb: float = 0.0
    _seq: int | None = None
    _halt: str | None = field(default="unknown")  # what the platform was last told; first tick says
    _last_cmd: int = -1
    _held: bool = False  # the platform was stopped at some point of the current drive call
    _shots: dict[str, tuple[Photo, list[PhotoChunk], int]] = field(default_factory=dict)
    _fence: Fence | None = None
    _ended: bool = False
    _t_start: float = 0.0
    _local: list[CommandName] = field(default_factory=list)  # from the vehicle's own GUI
    _params: list[tuple[dict[str, Any], str]] = field(default_factory=list)
    overrides: dict[str, Any] = field(default_factory=dict)
    # manual mode: the newest joystick state and when (platform time) it came
    _teleop: tuple[ManualInput, float] | None = None
    _manual_sent: ManualInput | None = None
    _slip: bool = False
    # the base's last answer as the link stamped it, and the platform's time when it was seen
    _answer: float = 0.0
    _answer_t: float = 0.0

    def __post_init__(self) -> None:
        self.supervisor = Supervisor(self.safety)
        if self.geofence is not None:
            self._fence = Fence(self.geofence)
        p = self.platform
        self._manual = p if isinstance(p, ManualDriving) else None
        self._tuning = p if isinstance(p, LiveTuning) else None
        self._camera = p if isinstance(p, SampleCamera) else None
        self._ticks = p.on_tick(self._tick)
        self._next_tel = self._next_hb = self._t_start = self._answer_t = self.platform.time
        self.link.last_answer = self._answer = self.link.clock()

    @property
    def seq(self) -> int | None:
        """The leg being driven (or last driven)."""
        return self._seq

    def on_leg(self, fn: Callable[[int, float | None], None]) -> Handle:
        """Call `fn(seq, t)` after each leg driven: completed at `t`, or None if it was not."""
        return self._legs.add(fn)

    def on_telemetry(self, fn: Callable[[Telemetry], None]) -> Handle:
        """Call `fn` with each telemetry message as it is published (e.g. the live view)."""
        return self._telemetry.add(fn)

    def on_event(self, fn: Callable[[Event], None]) -> Handle:
        """Call `fn` with each event as it is logged."""
        return self._events.add(fn)

    def detach(self) -> None:
        """Stop listening to the platform's ticks (the agent is gone; the platform stays)."""
        self._ticks.remove()

    def event(self, kind: str, detail: str = "", seq: int | None = None) -> None:
        ev = Event(t=self.platform.time, kind=kind, detail=detail, seq=seq)
        self.events.append(ev)
        self.link.publish_event(ev)
        self._events(ev)

    def local_command(self, name: CommandName) -> None:
        """An operator command from the vehicle's own GUI (the thesis's joystick station),
        handled at the next tick with the same supervisor as the base's."""
        self._local.append(name)

    def teleop(self, msg: Teleop) -> None:
        """The joystick's state from the vehicle's own GUI (as from the base, `Topic.TELEOP`);
        it drives only in manual mode, and stops the vehicle when it stops coming."""
        self._teleop = (ManualInput(msg.speed, msg.crab, msg.curvature), self.platform.time)

    def tune(self, overrides: dict[str, Any], *, source: str = "local") -> str | None:
        """Queue controller settings to apply at the next loop boundary; the reason they are
        refused, or None. Every field of `ControllerSettings` may be given."""
        why = check_overrides(overrides) if self._tuning is not None else NO_TUNING
        if why is not None:
            self.event("params_refused", f"{source}: {why}", self._seq)
            return why
        self._params.append((dict(overrides), source))
        return None

    def _set_mode(self, mode: Mode) -> None:
        if mode != self.mode:
            self.event("mode", f"{self.mode} -> {mode}", self._seq)
            self.mode = mode

    # --- every control tick -----------------------------------------------------------------

    def _heartbeat(self, t: float) -> None:
        ok = self.link.heartbeat(
            Heartbeat(
                t=t,
                mode=self.mode,
                uptime_s=max(t - self._t_start, 0.0),
                last_command_id=self._last_cmd,
                reasons=sorted(self.supervisor.reasons),
            )
        )
        self._next_hb = t + (self.heartbeat_s if ok is not None else self.heartbeat_retry_s)

    def _heartbeats(self, stop: threading.Event) -> None:
        """The heartbeat thread: due on the platform's clock (the link's age is on the link's)."""
        while not stop.is_set():
            t = self.platform.time
            if t + 1e-9 >= self._next_hb:
                self._heartbeat(t)
            stop.wait(0.005)

    def _tick(self, t: float) -> None:
        self._commands()
        remote = self.link.take_teleop()
        if remote is not None:
            self._teleop = (ManualInput(remote.speed, remote.crab, remote.curvature), t)
        teleop = self._teleop
        if not self.heartbeat_thread and t + 1e-9 >= self._next_hb:
            self._heartbeat(t)
        tel = self.platform.telemetry()
        sup = self.supervisor
        sup.update(
            t,
            link_age_s=self._link_age(t),
            gps_ok=bool(tel.gps_ok),
            position_sigma=float(tel.position_sigma),
            inside_fence=self._fence is None or self._fence.contains(tel.x, tel.y),
            tick_late_s=self.platform.tick_late_s,
            teleop_age_s=t - teleop[1] if teleop is not None else float("inf"),
            faults=self.platform.faults,
        )
        self._apply()
        if bool(tel.wheel_slip) != self._slip:
            self._slip = not self._slip
            radar = tel.radar_speed
            detail = f"ground speed (radar) {radar:.2f} m/s" if radar is not None else ""
            self.event("wheel_slip" if self._slip else "grip", detail, self._seq)
        if t + 1e-9 >= self._next_tel:
            self._next_tel += 1.0 / self.telemetry_hz
            msg = tel.message(
                t=t,
                mission_id=self.client.mission_id,
                seq=self._seq,
                mode=self.mode,
                errors=[f"{r}: {d}" for r, d in sup.reasons.items()],
            )
            self.link.publish(msg)
            self._telemetry(msg)

    def _link_age(self, t: float) -> float:
        """How long the base has not answered: the shorter on the link's clock and on the
        platform's. A simulation slower than real time (a busy machine) spaces its heartbeats
        further apart in wall time, one faster spaces an answer's round trip further apart in
        simulated time; neither is a lost link. On a vehicle the two clocks are one."""
        answer, wall_age = self.link.last_answer, self.link.clock() - self.link.last_answer
        if answer != self._answer:  # a new answer, seen now: it came wall_age ago
            self._answer, self._answer_t = answer, t - max(wall_age, 0.0)
        return min(wall_age, t - self._answer_t)

    def _commands(self) -> None:
        ok: bool
        why: str | None
        while self._local:
            name = self._local.pop(0)
            ok, why = self._command(name)
            self.event("command", f"{name} (local, {'accepted' if ok else 'refused'})"
                       + (f": {why}" if why else ""), self._seq)  # fmt: skip
        for upd in self.link.take_param_updates():
            self.tune(dict(upd.changes), source=f"base #{upd.update_id}")
        while self._params:
            overrides, source = self._params.pop(0)
            self.overrides = {**self.overrides, **overrides}
            if self._tuning is not None:
                self._tuning.set_overrides(self.overrides)
            self.event("params", f"{source}: {overrides}", self._seq)
        for cmd in self.link.take_commands():
            if cmd.command_id <= self._last_cmd:
                continue  # a repeat from the outbox: handled already
            self._last_cmd = cmd.command_id
            if cmd.mission_id is not None and cmd.mission_id != self.client.mission_id:
                ok, why = False, f"for mission {cmd.mission_id[:12]}, not this one"
            else:
                ok, why = self._command(cmd.command)
            self.event("command", f"{cmd.command} ({'accepted' if ok else 'refused'})"
                       + (f": {why}" if why else ""), self._seq)  # fmt: skip
            self.link.acknowledge(
                CommandAck(
                    command_id=cmd.command_id, accepted=ok, mode=self.supervisor.mode(), reason=why
                )
            )

    def _command(self, name: CommandName) -> tuple[bool, str | None]:
        """The supervisor's answer to an operator's command, which a platform without manual
        driving refuses for manual mode."""
        if name == "manual" and self._manual is None:
            return False, "this vehicle cannot be driven by hand"
        return self.supervisor.command(name)

    def _apply(self) -> None:
        sup = self.supervisor
        for ch in sup.changes():
            self.event("stop" if ch.on else "clear", f"{ch.reason}: {ch.detail}", self._seq)
        halt = sup.halt
        if halt != self._halt:
            if halt is None:
                self.platform.release()
            else:
                self.platform.stop(halt)
                self._held = True
            self._halt = halt
        if sup.manual:
            inp = self._teleop[0] if self._teleop is not None else ManualInput(0.0)
            cap = sup.manual_speed_limit
            if cap is not None and abs(inp.speed) > cap:
                inp = inp._replace(speed=max(-cap, min(cap, inp.speed)))
            if inp != self._manual_sent and self._manual is not None:
                self._manual.manual(inp)
                self._manual_sent = inp
            self._held = True  # a leg driven by hand is not late
        elif self._manual_sent is not None and self._manual is not None:
            self._manual.manual(None)
            self._manual_sent = None
        if not self._ended:
            self._set_mode(sup.mode())
        if sup.aborted:
            self.platform.interrupt()

    def _wait(self, seconds: float | None = None) -> None:
        """Let `seconds` of platform time pass (with no leg to drive the platform holds)."""
        end = self.platform.time + (self.retry_s if seconds is None else seconds)
        while self.platform.time < end and not self.supervisor.aborted:
            self.platform.tick()

    # --- legs and photos --------------------------------------------------------------------

    def _drive(self, leg: MissionLeg) -> float | None:
        self._seq = leg.seq
        t = self._drive_and_photograph(leg)
        self._legs(leg.seq, t)
        return t

    def _drive_and_photograph(self, leg: MissionLeg) -> float | None:
        while True:
            self._held = self._halt is not None
            t = self.platform.drive_leg(leg, budget_s=self.leg_budget_s)
            if t is not None or self.supervisor.aborted:
                break
            if not self._held:
                self.event("leg_timeout", f"not completed within {self.leg_budget_s:g} s", leg.seq)
                return None
            # it was stopped for part of the budget: go on driving it
        if t is None:
            return None
        for action in leg.actions:
            sid = action.sample_id
            if sid not in self.client.photos and not self._photograph(leg, sid):
                return None
        return t

    def _take_photo(self, leg: MissionLeg, sample_id: str) -> Photo | None:
        """Trigger the camera until it gives an image (the vehicle holds at the sample
        meanwhile; a sample is never left out); None only if aborted."""
        failures = 0
        while not self.supervisor.aborted:
            try:
                if self._camera is None:
                    raise CameraError("this vehicle has no sample camera")
                return self._camera.photograph()
            except CameraError as e:
                failures += 1
                if failures <= 3 or failures % 10 == 0:
                    self.event("camera_error", f"{sample_id} (try {failures}): {e}", leg.seq)
                self._wait(self.camera_retry_s)
        return None

    def _photograph(self, leg: MissionLeg, sample_id: str) -> bool:
        """Photograph (once) and upload until acknowledged; False only if aborted."""
        if sample_id not in self._shots:
            photo = self._take_photo(leg, sample_id)
            if photo is None:
                return False
            chunks = chunks_of(
                photo.image,
                sample_id=sample_id,
                mission_id=self.client.mission_id,
                seq=leg.seq,
                x=photo.x,
                y=photo.y,
                theta=photo.theta,
                t=photo.t,
            )
            self._shots[sample_id] = (photo, chunks, 0)
        photo, chunks, rounds = self._shots[sample_id]
        while not self.supervisor.aborted:
            rounds += 1
            if self.link.upload_photo(chunks, attempts=3):
                del self._shots[sample_id]
                self.client.photo_stored(sample_id)
                self.photos[sample_id] = PhotoRecord(
                    sample_id, leg.seq, photo, chunks[0].sha256, rounds
                )
                self.event("photo", f"{sample_id} {len(photo.image)} bytes", leg.seq)
                return True
            if rounds % 5 == 0:
                log.warning("photo %s not acknowledged after %d rounds", sample_id, rounds)
            self._wait()
        return False

    def run(self, *, max_rounds: int = 1_000_000) -> bool:
        """True once the base says the mission is done; False if it was aborted (or the
        rounds ran out)."""
        self.event("start", self.client.mission_id)
        stop = threading.Event()
        beats = threading.Thread(target=self._heartbeats, args=(stop,), daemon=True)
        if self.heartbeat_thread:
            beats.start()
        try:
            done = run_mission(
                self.link,
                self.client,
                self._drive,
                max_rounds=max_rounds,
                clock=lambda: self.platform.time,
                wait=self._wait,
                stop=lambda: self.supervisor.aborted,
            )
        finally:
            stop.set()
            if beats.is_alive():
                beats.join(5.0)
        self._ended = True
        if done:
            self._set_mode("done")
        elif self.supervisor.aborted:
            self._set_mode("aborted")
        else:
            self._set_mode("failed")
        return done

"""The agent's safety supervisor: which stops are active, and what they make the vehicle do.

Pure logic, fed each tick with the time and what the agent knows (how long since the base
last answered, the GPS fix, whether the estimate is inside the geofence, whether the control
loop kept its rate) and with the operator's commands. A stop is a *reason*; several may be
active at once and the vehicle moves only when none is:

- paused: set by a pause command; cleared by resume.
- link_lost: no answer from the base for `link_timeout_s`; cleared by resume once the link
  is back (or by itself, if `auto_resume_on_link`).
- gps_lost: no fix for `gps_outage_limit_s`, or the position sigma above
  `position_sigma_max`; cleared by itself when the fix returns.
- geofence: the estimate outside the fence; cleared by resume (refused while outside).
- loop_stall: a control tick later than `loop_stall_s`; cleared by itself once the loop has
  kept its rate for `loop_recover_s` (one slow tick on a busy computer must not end a job),
  unless it is the `loop_stall_latch`-th stall within `loop_stall_window_s` (a computer too
  busy to drive): then, and always, by resume.
- wheel_fault: the platform's own fault that keeps propulsion off (a wheel controller gone
  silent on the CAN bus); cleared by itself when the platform clears it (every wheel answers
  again).
- emergency_stop: an emergency_stop command; cleared by clear_emergency_stop, which leaves
  the vehicle paused (a resume is still needed).
- aborted: an abort command; never cleared, the mission is over.

An emergency stop unpowers propulsion at once; every other reason is a controlled stop and
hold. Commands are acknowledged with whether they were accepted and why not.

Manual mode (the `manual` command; `auto` hands back, leaving the vehicle paused): an operator
drives by the joystick (`protocol.messages.Teleop`). There the vehicle stops for an emergency
stop (propulsion off), a pause, a stalled loop, and for
- teleop_lost: no joystick state for `teleop_timeout_s` (a dead man's switch); cleared by
  itself when the joystick's states come again.
A lost base link, GPS or geofence does not stop a driver who sees the vehicle, but limits it to
`manual_creep_mps`: so a vehicle stopped by the geofence can be driven back in.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Literal

from protocol.messages import CommandName, Mode

Reason = Literal[
    "paused",
    "link_lost",
    "gps_lost",
    "geofence",
    "loop_stall",
    "wheel_fault",
    "emergency_stop",
    "aborted",
    "teleop_lost",
]
_BY_RESUME: tuple[Reason, ...] = ("paused", "link_lost", "geofence", "loop_stall")
# what stops a vehicle in manual mode (besides the emergency stop, which unpowers it)
_MANUAL_STOPS: tuple[Reason, ...] = ("paused", "loop_stall", "teleop_lost", "wheel_fault")
# what limits it to a creep there: the operator sees it, the autonomy does not
_MANUAL_CREEP: tuple[Reason, ...] = ("link_lost", "gps_lost", "geofence")


@dataclass(frozen=True)
class SafetyConfig:
    link_timeout_s: float = 2.0
    auto_resume_on_link: bool = False
    gps_outage_limit_s: float = 5.0
    position_sigma_max: float = 0.30  # [m] beyond this the estimate is not good enough to drive
    loop_stall_s: float = 0.2  # a control tick this late stops the vehicle
    loop_recover_s: float = 1.0  # punctual ticks for this long clear a stall
    loop_stall_latch: int = 3  # this many stalls within the window need the operator's resume
    loop_stall_window_s: float = 60.0
    teleop_timeout_s: float = 0.5  # in manual mode, no joystick state for this long stops it
    manual_creep_mps: float = 0.3  # manual speed limit without link, GPS or inside the fence
    wait_for_start: bool = False  # idle until a start command (else start at once)


@dataclass(frozen=True)
class Change:
    """A reason set (`on`) or cleared, with why: the agent logs it as an event."""

    reason: Reason
    on: bool
    detail: str


@dataclass
class Supervisor:
    config: SafetyConfig = field(default_factory=SafetyConfig)
    reasons: dict[Reason, str] = field(default_factory=dict)  # active reasons and why
    started: bool = False
    manual: bool = False  # an operator drives it by the joystick
    _link_ok: bool = True
    _last_fix_t: float | None = None
    _inside: bool = True
    _stalls: list[float] = field(default_factory=list)  # when each loop stall began
    _stall_latched: bool = False
    _punctual_since: float = 0.0
    _changes: list[Change] = field(default_factory=list)

    def __post_init__(self) -> None:
        self.started = not self.config.wait_for_start

    # --- what the vehicle does --------------------------------------------------------------

    @property
    def halt(self) -> Literal["brake", "off"] | None:
        if "emergency_stop" in self.reasons:
            return "off"
        if self.manual:
            return "brake" if any(r in self.reasons for r in _MANUAL_STOPS) else None
        if self.reasons or not self.started:
            return "brake"
        return None

    @property
    def manual_speed_limit(self) -> float | None:
        """In manual mode, the creep speed [m/s] while the autonomy's own checks fail."""
        if self.manual and any(r in self.reasons for r in _MANUAL_CREEP):
            return self.config.manual_creep_mps
        return None

    @property
    def aborted(self) -> bool:
        return "aborted" in self.reasons

    def mode(self) -> Mode:
        r = self.reasons
        if "emergency_stop" in r:
            return "emergency_stop"
        if "aborted" in r:
            return "aborted"
        if self.manual:
            return "manual"
        if "geofence" in r or "loop_stall" in r or "wheel_fault" in r:
            return "stopped"
        if "link_lost" in r or "gps_lost" in r:
            return "holding"
        if "paused" in r:
            return "paused"
        return "running" if self.started else "idle"

    def changes(self) -> list[Change]:
        """The reasons set or cleared since the last call."""
        out, self._changes = self._changes, []
        return out

    # --- inputs -------------------------------------------------------------------------------

    def update(
        self,
        t: float,
        *,
        link_age_s: float,
        gps_ok: bool,
        position_sigma: float,
        inside_fence: bool = True,
        tick_late_s: float = 0.0,
        teleop_age_s: float = 0.0,
        faults: Sequence[str] = (),
    ) -> None:
        """`teleop_age_s`: in manual mode, how long since the joystick's last state.
        `faults`: the platform's own, in words (`Platform.faults`)."""
        cfg = self.config
        link_ok = link_age_s <= cfg.link_timeout_s
        if not link_ok:
            self._set("link_lost", f"no answer from the base for {link_age_s:.1f} s")
        elif not self._link_ok and cfg.auto_resume_on_link:
            self._clear("link_lost", "the link is back")
        self._link_ok = link_ok

        if gps_ok or self._last_fix_t is None:
            self._last_fix_t = t
        outage = t - self._last_fix_t if self._last_fix_t is not None else 0.0
        if outage > cfg.gps_outage_limit_s:
            self._set("gps_lost", f"no GPS fix for {outage:.1f} s")
        elif position_sigma > cfg.position_sigma_max:
            self._set("gps_lost", f"position uncertainty {position_sigma:.2f} m")
        elif gps_ok and position_sigma <= cfg.position_sigma_max:
            self._clear("gps_lost", "GPS fix back")

        self._inside = inside_fence
        if not inside_fence:
            self._set("geofence", "outside the geofence")
        if tick_late_s > cfg.loop_stall_s:
            self._stalled(t, tick_late_s)
        elif (
            "loop_stall" in self.reasons
            and not self._stall_latched
            and t - self._punctual_since >= cfg.loop_recover_s
        ):
            self._clear("loop_stall", f"the loop kept its rate for {cfg.loop_recover_s:g} s")
        if faults:
            self._set("wheel_fault", "; ".join(faults))
        else:
            self._clear("wheel_fault", "every wheel controller answers again")
        if self.manual:
            if teleop_age_s > cfg.teleop_timeout_s:
                self._set("teleop_lost", f"no joystick input for {teleop_age_s:.1f} s")
            else:
                self._clear("teleop_lost", "joystick input")

    def command(self, name: CommandName) -> tuple[bool, str | None]:
        """Apply an operator command: (accepted, why not)."""
        r = self.reasons
        if name == "emergency_stop":
            self._set("emergency_stop", "emergency stop")
            return True, None
        if name == "clear_emergency_stop":
            if "emergency_stop" not in r:
                return True, None
            self._clear("emergency_stop", "emergency stop cleared by the operator")
            self._set("paused", "waiting for resume after an emergency stop")
            return True, None
        if "aborted" in r:
            return False, "the mission was aborted"
        if name == "abort":
            self._set("aborted", "aborted by the operator")
            return True, None
        if name == "start":
            self.started = True
            return True, None
        if name == "pause":
            self._set("paused", "paused by the operator")
            return True, None
        if name == "manual":
            if not self.manual:
                self.manual = True
                self._set("teleop_lost", "waiting for the joystick")
            return True, None
        if name == "auto":
            if self.manual:
                self.manual = False
                self._clear("teleop_lost", "back to the mission")
                self._set("paused", "waiting for resume after manual driving")
            return True, None
        # resume
        if "emergency_stop" in r:
            return False, "emergency stop latched: clear it first"
        if self.manual:
            # what still holds (link, fence) only limits a manual driver's speed
            for reason in _BY_RESUME:
                if (reason != "link_lost" or self._link_ok) and (
                    reason != "geofence" or self._inside
                ):
                    self._clear(reason, "resumed by the operator")
            return True, None
        if "link_lost" in r and not self._link_ok:
            return False, "the base link is still down"
        if not self._outside_ok():
            return False, "outside the geofence: drive it back in manual mode"
        self.started = True
        for reason in _BY_RESUME:
            self._clear(reason, "resumed by the operator")
        if "gps_lost" in r:
            return True, "resumed; still holding until the GPS fix returns"
        return True, None

    # --- internals ----------------------------------------------------------------------------

    def _stalled(self, t: float, late_s: float) -> None:
        self._punctual_since = t  # a late tick while stopped puts the recovery off
        if "loop_stall" in self.reasons:
            return
        cfg = self.config
        self._stalls = [s for s in self._stalls if t - s < cfg.loop_stall_window_s] + [t]
        self._stall_latched = len(self._stalls) >= cfg.loop_stall_latch
        detail = f"a control tick came {late_s * 1e3:.0f} ms late"
        if self._stall_latched:
            n, window = len(self._stalls), cfg.loop_stall_window_s
            detail += f"; {n} stalls in {window:g} s: waiting for resume"
        self._set("loop_stall", detail)

    def _outside_ok(self) -> bool:
        return "geofence" not in self.reasons or self._inside

    def _set(self, reason: Reason, detail: str) -> None:
        if reason not in self.reasons:
            self.reasons[reason] = detail
            self._changes.append(Change(reason, True, detail))

    def _clear(self, reason: Reason, detail: str) -> None:
        if self.reasons.pop(reason, None) is not None:
            self._changes.append(Change(reason, False, detail))

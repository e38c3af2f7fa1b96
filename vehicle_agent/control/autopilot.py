"""The vehicle's autopilot: the leg sequence and the PBC, one control tick at a time.

Platform-neutral: each tick it takes the estimate (and, when the platform has a crop-row
camera, its measurement) and returns the command: the propulsion voltages and the steering
references. It sequences the legs (an arc that starts where the vehicle is, a path leg that
stops at its end, holding at the last one), steers before driving off from rest, follows the
rows as sown on lane legs, and carries out the supervisor's stops: a controlled stop and hold
(the steering held, each wheel braked by V = -BRAKE_GAIN * phidot) or propulsion off. With
no leg to drive (the first not handed over yet, or a pass-through leg done and the next not
in) it brakes to a hold as well. In manual mode (`set_manual`) the joystick drives instead of
the legs (`vehicle_agent.control.manual`), under the same stops. The simulator runs it against
the plant; the hardware platform against the wheel controllers.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from types import ModuleType
from typing import Any, Final, Literal

from protocol.control import ControllerSettings
from protocol.potentials import ArcPotential, LinePotential, PointPotential, Potential
from protocol.vehicle import VehicleParams
from vehicle_agent import accel
from vehicle_agent.control.legs import DriveLeg
from vehicle_agent.control.manual import ManualInput, ManualState, manual_step
from vehicle_agent.control.pbc import (
    Command,
    ControllerState,
    Measured,
    pbc_row_step,
    pbc_step,
)
from vehicle_agent.control.potentials import leg_end, path_end, wrap_angle
from vehicle_agent.estimation.rows import RowFollower, shifted
from vehicle_agent.estimation.simple import Estimate
from vehicle_agent.model.kinematics import Kin

_AT_REST_MPS = 0.1  # a leg begun slower than this may stop to steer first; faster, it drives on
# Controlled stop: V_i = -BRAKE_GAIN * phidot_i adds D1 * BRAKE_GAIN to the motors' own D2
# damping, about doubling it; with static friction 1 m/s comes to rest in well under a second.
BRAKE_GAIN = 0.3  # [V s / rad]
Halt = Literal["brake", "off"]
# `LegSequencer._kind`: the leg's potential's type, tested each tick (an int, not isinstance)
_POINT: Final = 0
_ARC: Final = 1
_LINE: Final = 2
_OTHER: Final = 3
# a C static (compiled): math.atan2 has no native form, this skips the look-up of the name
_ATAN2: Final = math.atan2
# A hold is left once the estimate is this many of its standard deviations beyond twice the
# tolerance: the noise of a vehicle at rest is not a push.
_HOLD_SIGMAS = 3.0
# (measured, potential, settings, state, params, dt) -> (command, next state), as `pbc_step`
ControllerFn = Callable[
    [Measured, Potential, ControllerSettings, ControllerState, VehicleParams, float],
    tuple[Command, ControllerState],
]

# (measured, line, shift, settings, state, params, dt) -> (command, next state), as
# `pbc_row_step`: `ControllerFn` on the line moved `shift` across (`rows.shifted`)
RowControllerFn = Callable[
    [Measured, LinePotential, float, ControllerSettings, ControllerState, VehicleParams, float],
    tuple[Command, ControllerState],
]


@dataclass
class LegRecord:
    index: int
    kind: str
    start_s: float
    end_s: float | None = None


class LegSequencer:
    """Which leg is active; resolves arcs that start where the vehicle is. `potentials`: the
    module whose `path_length` it calls on each leg (the compiled one beside a compiled PBC,
    `vehicle_agent.accel`)."""

    def __init__(self, legs: list[DriveLeg], potentials: ModuleType | None = None) -> None:
        mod = potentials or accel.load("potentials", accelerated=False)
        self._path_length: Callable[[Potential], float] = mod.path_length
        self.legs = legs
        self.index = 0
        self.potential: Potential = legs[0].potential
        self._fading = [leg.controller.model_copy(update={"v_ref": None}) for leg in legs]
        self._arc_travel = 0.0
        self._arc_prev: float | None = None
        self._can_fade = False
        self._stop_end: tuple[float, float, float] | None = None
        self._fade = 0.0
        self._length = 0.0  # a line leg's path length, constant over the leg
        self._progress_of: Estimate | None = None  # the estimate `_line_progress` last took
        self._progress_at = 0.0
        self.controller: ControllerSettings = legs[0].controller  # the leg's, from `begin`
        self.follow_rows = False
        self._tol = (0.0, 0.0, 0.0)  # the leg's tolerance: position, heading, speed
        # the potential's fields `reached` reads each tick, read once per leg (compiled,
        # native floats; each pydantic attribute is a Python look-up): its kind, a point's
        # target (tx, ty, tt), an arc's centre (cx, cy), direction and sweep and radius, a
        # line's origin (ox, oy) and heading's cosine and sine (ch, sh)
        self._kind = _OTHER
        self._tx = self._ty = self._tt = 0.0
        self._cx = self._cy = self._dir = self._sweep = self._radius = 0.0
        self._ox = self._oy = self._ch = self._sh = 0.0
        self._end: tuple[float, float, float] | None = None  # `leg_end` of the potential
        self._read(legs[0], self.potential)

    @property
    def leg(self) -> DriveLeg:
        return self.legs[self.index]

    def begin(self, est: Estimate) -> None:
        leg = self.leg
        # the leg's settings read once (each a pydantic look-up a tick otherwise)
        self.controller = leg.controller
        self.follow_rows = leg.follow_rows
        pot = leg.potential
        if isinstance(pot, ArcPotential) and pot.start_angle is None:
            pot = pot.model_copy(
                update={"start_angle": math.atan2(est.y - pot.center.y, est.x - pot.center.x)}
            )
        self.potential = pot
        self._read(leg, pot)
        self._arc_travel = 0.0
        self._arc_prev = None
        # resolved once per leg, not per tick
        stops = isinstance(pot, LinePotential | ArcPotential) and pot.stop_at_end
        self._stop_end = path_end(pot) if stops else None
        self._fade = pot.fade_length if isinstance(pot, LinePotential | ArcPotential) else 0.0
        self._length = self._path_length(pot) if isinstance(pot, LinePotential) else 0.0
        self._progress_of = None
        self._can_fade = (
            isinstance(pot, LinePotential | ArcPotential)
            and pot.stop_at_end
            and self.controller.v_ref is not None
        )

    def _read(self, leg: DriveLeg, pot: Potential) -> None:
        """The leg's tolerance and the potential's fields, read once (see `__init__`)."""
        tol = leg.tolerance
        self._tol = (tol.position, tol.heading, tol.speed)
        self._end = leg_end(pot)
        if isinstance(pot, PointPotential):
            self._kind = _POINT
            target = pot.target
            self._tx, self._ty, self._tt = target.x, target.y, target.theta
        elif isinstance(pot, ArcPotential):
            self._kind = _ARC
            center = pot.center
            self._cx, self._cy = center.x, center.y
            # +-1.0, the int's value (a float times it is the same)
            self._dir = float(pot.direction)
            self._sweep, self._radius = pot.sweep, pot.radius
        elif isinstance(pot, LinePotential):
            self._kind = _LINE
            origin, h = pot.origin, pot.heading
            # as `potentials.progress` takes it: the same floats, the same operations
            self._ox, self._oy, self._ch, self._sh = origin.x, origin.y, math.cos(h), math.sin(h)
        else:
            self._kind = _OTHER

    def reached(self, est: Estimate) -> bool:
        kind = self._kind
        if kind == _POINT:
            position, heading, speed = self._tol
            d = math.hypot(est.x - self._tx, est.y - self._ty)
            e = abs(wrap_angle(est.theta - self._tt))
            return d <= position and e <= heading and est.speed <= speed
        if kind == _ARC:
            psi = _ATAN2(est.y - self._cy, est.x - self._cx)
            prev = self._arc_prev
            if prev is not None:
                self._arc_travel += self._dir * wrap_angle(psi - prev)
            self._arc_prev = psi
            return self._arc_travel >= self._sweep or self._stopped_near_end(est)
        if kind == _LINE:
            return self._line_progress(est) >= self._length or self._stopped_near_end(est)
        return False

    def _stopped_near_end(self, est: Estimate) -> bool:
        end = self._stop_end
        if end is None or self._remaining(est) > self._fade:
            return False  # not in the fading pull yet (a closed arc begins at its end)
        position, _, speed = self._tol
        return est.speed <= speed and math.hypot(est.x - end[0], est.y - end[1]) <= position

    def _line_progress(self, est: Estimate) -> float:
        """The progress along the leg's line at `est` (`potentials.progress`'s arithmetic),
        computed once per estimate (a tick asks for it up to three times)."""
        if est is not self._progress_of:
            self._progress_at = self._ch * (est.x - self._ox) + self._sh * (est.y - self._oy)
            self._progress_of = est
        return self._progress_at

    def _remaining(self, est: Estimate) -> float:
        """Path left to travel on a line or arc leg [m]."""
        kind = self._kind
        if kind == _LINE:
            return self._length - self._line_progress(est)
        if kind == _ARC:
            return self._radius * (self._sweep - self._arc_travel)
        return 0.0

    def settings(self, est: Estimate) -> ControllerSettings:
        """The leg's controller settings; inside the fading pull of a leg that stops, the
        adaptive damping is frozen (holding v_ref there would fight the fade)."""
        if self._can_fade and self._remaining(est) <= self._fade:
            return self._fading[self.index]
        return self.controller

    def outside_hold(self, est: Estimate) -> bool:
        """True once a holding vehicle is more than twice its tolerance away from the end, and
        further than the estimate's own noise explains (a vehicle at rest 8 mm from a target
        with a 5 mm tolerance reads up to 1 cm off with the 15 mm RTK: that is no push)."""
        target = self._end
        if target is None:
            return False
        position, heading, _ = self._tol
        d = math.hypot(est.x - target[0], est.y - target[1])
        e = abs(wrap_angle(est.theta - target[2])) if self._kind == _POINT else 0.0
        return d > 2.0 * position + _HOLD_SIGMAS * est.position_sigma or e > 2.0 * heading

    def append(self, leg: DriveLeg) -> None:
        self.legs.append(leg)
        self._fading.append(leg.controller.model_copy(update={"v_ref": None}))

    def advance(self) -> bool:
        if self.index + 1 >= len(self.legs):
            return False
        self.index += 1
        return True


class Autopilot:
    """Leg sequencing, the controller and the stops; `control` is one tick."""

    def __init__(
        self,
        legs: list[DriveLeg],
        params: VehicleParams,
        pbc: ModuleType,
        *,
        dt: float,
        controller: ControllerFn | None = None,
        align_steering_rad: float | None = None,
        align_timeout_s: float = 10.0,
        rows: RowFollower | None = None,
    ) -> None:
        """`pbc`: the controller module (pure Python or compiled, `vehicle_agent.accel`);
        `controller`: default its `pbc_step`. `align_steering_rad`: a leg begun at rest first
        steers to within this of its references (None: drive at once). `rows`: a crop-row
        follower for `follow_rows` legs."""
        self.params = params
        self.dt = dt
        self._pbc = pbc
        self.controller: ControllerFn = controller or pbc.pbc_step
        # the default controller, and its form for a line moved onto the rows (`_follow_rows`)
        self._pbc_step: ControllerFn = pbc.pbc_step
        self._pbc_row_step: RowControllerFn = pbc.pbc_row_step
        # whether that is this module's own PBC (compiled, then a native call: through the
        # attributes above, each call parses and checks its arguments as a Python call does)
        self._own_pbc = pbc.pbc_step is pbc_step
        self._measured = pbc.Measured
        self.legs = legs
        self.align_steering_rad = align_steering_rad
        self.align_timeout_s = align_timeout_s
        self._potentials = accel.load("potentials", accelerated=accel.is_compiled(pbc))
        self.seq = LegSequencer(self.legs, self._potentials)
        self.records = [LegRecord(0, self.legs[0].potential.type, 0.0)]
        self.ctrl: ControllerState | None = None
        self.finished = False
        self.holding = False
        # while holding with the integral released (`_hold`): the integral state before it
        self._unreleased_p_i: float | None = None
        self.ctrl_us: list[float] = []
        self.time_controller = True  # each tick's controller time into ctrl_us
        self.est: Estimate
        self.align_until: float | None = None  # aligning the steering until this time at most
        self.align_s = 0.0  # total time spent aligning
        # "brake": a controlled stop and hold; "off": propulsion unpowered (emergency stop)
        self.halt: Halt | None = None
        self.rows = rows
        # `_follow_rows`': the lane's line, the follower's shift and the line's (signed) shift
        # it was moved by, and the moved line once built (only a controller not the default
        # one needs it)
        self._row_pot: tuple[LinePotential, float, float, Potential | None] | None = None
        # True until a platform fed legs one by one hands over its first (it holds till then)
        self.waiting = False
        # live tuning: controller settings applied over every leg's own (validated upstream)
        self.overrides: dict[str, Any] = {}
        self._overridden: dict[int, tuple[ControllerSettings, ControllerSettings]] = {}
        # manual mode: the joystick's state (None: the legs drive)
        self.manual: ManualInput | None = None
        self._manual = ManualState()

    def control(
        self,
        t: float,
        est: Estimate,
        beta_now: Sequence[float],
        pair_now: tuple[int, int],
        row_meas: tuple[tuple[float, float] | None, float] | None = None,
    ) -> Command:
        """One tick at time `t`: the command for the estimate `est`. `beta_now`, `pair_now`:
        the steering as it stands (held on a hold). `row_meas`: a crop-row camera sample
        this tick and the time since the last one, if the camera gave one."""
        seq, params = self.seq, self.params
        halt = self.halt
        if self.manual is not None:
            self.est = est
            if self.ctrl is None:  # a leg's controller to hand back to
                self._begin_first(est)
            return self._drive_manual(self.manual, est, beta_now, pair_now)
        if halt is None and (self.waiting or (self.finished and not _stops(seq.potential))):
            halt = "brake"  # no leg to drive: never drive on past a way-point without one
        halted = halt is not None
        if self.ctrl is None:
            self._begin_first(est)
            self._start_align(est, t)
        elif self.waiting:
            pass  # the leg is not handed over: it cannot be reached yet
        elif not self.finished and seq.reached(est):
            self.records[-1].end_s = t
            if not self._switch(est, t):
                self.finished = True
                self._hold(est)
        elif self.holding and seq.outside_hold(est):
            # pushed away: the last leg's potential takes over again, and the wheels re-steer;
            # the integral learnt along the held direction does not hold along the new one
            self.holding = False
            if self.ctrl is not None:
                self.ctrl = self.ctrl._replace(p_i=0.0, integral_on=False)
        elif self.finished and not self.holding and seq.reached(est):
            self._hold(est)
        elif (
            self.holding
            and self._unreleased_p_i is not None
            and est.speed > seq.leg.tolerance.speed
        ):
            # moving off although released: no static friction held it (a plant without it),
            # the integral was holding a disturbance: it takes it back and integrates again
            if self.ctrl is not None:
                self.ctrl = self.ctrl._replace(p_i=self._unreleased_p_i)
            self._unreleased_p_i = None
        self.est = est
        pot = seq.potential
        row: tuple[LinePotential, float, float, Potential | None] | None = None
        if self.rows is not None:
            if row_meas is not None:
                self.rows.update(row_meas[0], est.x, est.y, est.theta, row_meas[1])
            row = self._follow_rows(pot)
        m = self._measured_of(est)
        timed = self.time_controller
        c0 = time.perf_counter() if timed else 0.0
        settings = seq.settings(est)
        if self.overrides:
            settings = self._override(settings)
        ctrl = self.ctrl
        assert ctrl is not None  # begun above
        default = self.controller is self._pbc_step
        if row is None:
            if default and self._own_pbc:
                cmd, ctrl_next = pbc_step(m, pot, settings, ctrl, params, self.dt)
            else:
                cmd, ctrl_next = self.controller(m, pot, settings, ctrl, params, self.dt)
        elif default:
            # the line moved onto the rows, as the PBC's term (no potential built each move)
            if self._own_pbc:
                cmd, ctrl_next = pbc_row_step(m, row[0], row[2], settings, ctrl, params, self.dt)
            else:
                cmd, ctrl_next = self._pbc_row_step(
                    m, row[0], row[2], settings, ctrl, params, self.dt
                )
        else:
            cmd, ctrl_next = self.controller(
                m, self._row_line(row), settings, ctrl, params, self.dt
            )
        if timed:
            self.ctrl_us.append((time.perf_counter() - c0) * 1e6)
        if halt is not None:
            # the controller's state is frozen; the steering holds where it is
            cmd = self._halted(cmd, halt, est, beta_now, pair_now)
        elif self.align_until is not None and self._aligning(cmd, est, t):
            # propulsion off and the controller's state (adaptive damping, integral) frozen
            # while the wheels turn to where the leg's potential points them
            cmd = cmd._replace(volts=(0.0, 0.0, 0.0, 0.0), tau=(0.0, 0.0, 0.0, 0.0))
            self.align_s += self.dt
        elif self.holding and self._unreleased_p_i is not None:
            # the integral's work is done at the end: integrating on at rest would wind it up
            # against static friction until the vehicle breaks away and creeps off the target
            self.ctrl = ctrl_next._replace(p_i=ctrl.p_i)
        else:
            self.ctrl = ctrl_next
        if self.holding and not halted:
            cmd = hold_command(cmd, beta_now, pair_now)  # stopped at the end (thesis 8.1)
        return cmd

    def _hold(self, est: Estimate) -> None:
        """Stop at the end: the steering held, and the integral released from the static
        friction it was overcoming and frozen (given back if the vehicle then moves off)."""
        self.holding = True
        self._unreleased_p_i = None
        ctrl = self.ctrl
        if ctrl is not None and est.kin is not None and ctrl.integral_on:
            settings = self.seq.leg.controller
            # Any: compiled (vehicle_agent.accel), the estimate's Kin is the compiled one's
            kin: Any = est.kin
            p_i = released_integral(ctrl.p_i, ctrl.kd, settings.ki, kin, self.params)
            self.ctrl = ctrl._replace(p_i=p_i)
            self._unreleased_p_i = ctrl.p_i

    def _begin_first(self, est: Estimate) -> None:
        seq = self.seq
        seq.begin(est)
        self.ctrl = self._pbc.initial_state(
            seq.leg.controller, seq.potential, self.params, est.beta
        )

    def _measured_of(self, est: Estimate) -> Measured:
        # the tuple's own constructor: the NamedTuple's interpreted __new__ costs more; its
        # items as objects (compiled, a float field read is unboxed, and boxed again here)
        e: tuple[object, ...] = est
        return tuple.__new__(  # type: ignore[no-any-return]
            self._measured, (e[1], e[2], e[3], e[7], e[9], e[10], e[15], e[16], e[17])
        )

    def _halted(
        self,
        cmd: Command,
        halt: Halt,
        est: Estimate,
        beta_now: Sequence[float],
        pair_now: tuple[int, int],
    ) -> Command:
        cmd = hold_command(cmd, beta_now, pair_now)
        if halt == "brake":
            v = self.params.voltage_max
            w1, w2, w3, w4 = (max(-v, min(v, -BRAKE_GAIN * w)) for w in est.phidot)
            volts = (w1, w2, w3, w4)
        else:
            volts = (0.0, 0.0, 0.0, 0.0)
        return cmd._replace(volts=volts, tau=(0.0, 0.0, 0.0, 0.0))

    def _drive_manual(
        self,
        inp: ManualInput,
        est: Estimate,
        beta_now: Sequence[float],
        pair_now: tuple[int, int],
    ) -> Command:
        # Any: compiled, this module's Measured and Command are the compiled PBC's and the
        # manual drive's the interpreted one's (the same tuples)
        step: Any = manual_step
        out: tuple[Command, ManualState] = step(
            self._measured_of(est), inp, self._manual, self.params, self.dt
        )
        cmd, nxt = out
        if self.halt is not None:
            self._manual = ManualState(pair=nxt.pair)  # from rest again after the stop
            return self._halted(cmd, self.halt, est, beta_now, pair_now)
        self._manual = nxt
        return cmd

    def set_manual(self, inp: ManualInput | None, t: float) -> None:
        """Drive by the joystick's state `inp` from the next tick (time `t`), or, with None,
        hand back to the legs: the active one goes on from where the vehicle stands, as after
        a stop (`release`)."""
        if inp is None and self.manual is not None:
            self.manual = None
            self._manual = ManualState()
            if self.ctrl is not None:
                self.holding = False  # driven away: back to its leg's potential
                self._restart_leg(t)
            return
        self.manual = inp

    def set_overrides(self, overrides: dict[str, Any]) -> None:
        """Controller settings to use over every leg's own from the next tick (v_ref only on
        the legs that have one); {} goes back to the legs' own."""
        self.overrides = dict(overrides)
        self._overridden.clear()

    def _override(self, s: ControllerSettings) -> ControllerSettings:
        hit = self._overridden.get(id(s))
        if hit is None or hit[0] is not s:
            upd = {k: v for k, v in self.overrides.items() if k != "v_ref" or s.v_ref is not None}
            hit = (s, s.model_copy(update=upd))
            self._overridden[id(s)] = hit
        return hit[1]

    def _follow_rows(
        self, pot: Potential
    ) -> tuple[LinePotential, float, float, Potential | None] | None:
        """On a lane leg following the rows: the line `pot`, the follower's shift and how far
        the line is moved across to lie on the rows as sown (kept until the shift moves by
        more than 0.5 mm); None where the controller sees `pot` itself."""
        rows = self.rows
        assert rows is not None
        shift = rows.shift
        if not self.seq.follow_rows or shift is None:
            return None
        cached = self._row_pot
        if cached is not None and cached[0] is pot:
            line = cached[0]  # a line, known (isinstance on a pydantic class is a Python call)
            if not abs(cached[1] - shift) > 5e-4:  # (a NaN shift keeps it, as it did)
                return cached
        elif isinstance(pot, LinePotential):
            line = pot
        else:
            return None
        sign = 1.0 if math.cos(line.heading - rows.pattern.heading) >= 0.0 else -1.0
        self._row_pot = cached = (line, shift, sign * shift, None)
        return cached

    def _row_line(self, row: tuple[LinePotential, float, float, Potential | None]) -> Potential:
        """The moved line of `_follow_rows` as a potential (`rows.shifted`), built once."""
        line = row[3]
        if line is None:
            line = shifted(row[0], row[2])
            self._row_pot = (row[0], row[1], row[2], line)
        return line

    def _switch(self, est: Estimate, t: float) -> bool:
        """Begin the next leg, if there is one."""
        seq = self.seq
        assert self.ctrl is not None
        prev = seq.leg.controller
        if not seq.advance():
            return False
        seq.begin(est)
        new = seq.leg.controller
        if new.kd is None and prev.v_ref is not None and new.v_ref is not None:
            # Speed-controlled legs in a row keep the adapted damping, rescaled to the
            # new speed (the steady state has kd proportional to 1 / v).
            kd = self.ctrl.kd * prev.v_ref / new.v_ref
        else:
            kd = self._pbc.starting_kd(new, seq.potential, self.params)
        self.ctrl = self.ctrl._replace(kd=kd, p_i=0.0, integral_on=False)
        self.records.append(LegRecord(seq.index, seq.leg.potential.type, t))
        self._start_align(est, t)
        if self.rows is not None and seq.leg.follow_rows:
            self.rows.reset()  # this lane's rows, not the last one's
        return True

    def _start_align(self, est: Estimate, t: float) -> None:
        if self.align_steering_rad is not None and est.speed < _AT_REST_MPS:
            self.align_until = t + self.align_timeout_s

    def _aligning(self, cmd: Command, est: Estimate, t: float) -> bool:
        tol = self.align_steering_rad
        assert tol is not None and self.align_until is not None
        # how far the wheels are from where they are going (with feasible steering the
        # references themselves are only a step on the way)
        if cmd.steer_error <= tol or t >= self.align_until:
            self.align_until = None
            return False
        return True

    def stop(self, how: Halt = "brake") -> None:
        """Override the controller from the next tick: "brake" comes to a controlled stop and
        holds (steering held, propulsion braking the wheels); "off" unpowers propulsion."""
        self.halt = how

    def release(self, t: float) -> None:
        """Hand back to the controller (time `t`, the next tick's): the active leg goes on
        from where the vehicle stands, its adaptive damping and integral started afresh."""
        if self.halt is None or self.ctrl is None:
            self.halt = None
            return
        self.halt = None
        self._restart_leg(t)

    def _restart_leg(self, t: float) -> None:
        """The active leg from where the vehicle stands: fresh damping and integral."""
        assert self.ctrl is not None
        pot, ctl = self.seq.potential, self.seq.leg.controller
        kd = self._pbc.starting_kd(ctl, pot, self.params)
        self.ctrl = self.ctrl._replace(kd=kd, p_i=0.0, integral_on=False)
        self._start_align(self.est, t)

    def hand_over(self, t: float) -> None:
        """The first leg is handed over (time `t`): drive it, steering first from rest."""
        if self.waiting:
            self.waiting = False
            if self.ctrl is not None:
                self._start_align(self.est, t)

    def restart_with(self, leg: DriveLeg, t: float) -> None:
        """Make `leg` the first one after all (the base served another than expected): only
        while no leg has been completed; the controller starts afresh on it next tick."""
        if len(self.records) > 1 or self.records[0].end_s is not None:
            raise ValueError("legs have been driven already")
        self.legs[0] = leg
        self.seq = LegSequencer(self.legs, self._potentials)
        self.records = [LegRecord(0, leg.potential.type, t)]
        self.ctrl = None
        self.finished = self.holding = False

    def append_leg(self, leg: DriveLeg, t: float) -> None:
        """Add a leg after the last; a vehicle holding at the end of the last one starts it
        at once (time `t`, the next tick's)."""
        self.seq.append(leg)
        if self.finished and self.ctrl is not None:
            self.finished = self.holding = False
            self._switch(self.est, t)


def _stops(pot: Potential) -> bool:
    """Whether a leg comes to rest at its end (a pass-through one drives on past it)."""
    if isinstance(pot, LinePotential | ArcPotential):
        return pot.stop_at_end
    return True


def released_integral(p_i: float, kd: float, ki: float, kin: Kin, params: VehicleParams) -> float:
    """The integral state (7.16) less the part that overcame static friction.

    Integral action closes the last gap by winding up until its force along the motion,
    kd kI Upsilon |X|^2 p_I / r_w^2, breaks the wheels' static friction, sum tau_s0 |X_i| / r_w
    along the same motion: at rest on the target it pushes at the friction's edge, and the
    smallest change of the pull (the estimate's noise, the tilt sensor's) makes the vehicle
    creep off. What is left after taking the friction off is the disturbance it cancels (an
    uncompensated slope), which the hold keeps; the friction holds the vehicle at rest against
    what remains of the pull."""
    xs = kin.x
    xx = xs[0] * xs[0] + xs[1] * xs[1] + xs[2] * xs[2] + xs[3] * xs[3]
    gain = kd * ki * kin.upsilon * xx
    if gain <= 0.0:
        return p_i
    friction = params.tau_s0 * (abs(xs[0]) + abs(xs[1]) + abs(xs[2]) + abs(xs[3])) / params.r_w
    dp = friction * params.r_w * params.r_w / gain
    return math.copysign(max(0.0, abs(p_i) - dp), p_i)


def hold_command(cmd: Command, beta: Sequence[float], pair: tuple[int, int]) -> Command:
    """`cmd` with the steering held where it is (`beta`, defined by `pair`): at the end the
    wheels stop re-steering, so the potential (and the integral, if it had to be given back:
    `Autopilot._hold`) acts along one fixed direction (the thesis's assumption for integral
    action, section 7.4) instead of hunting after every small error."""
    return cmd._replace(
        pair=pair,
        pair_refs=(beta[pair[0]], beta[pair[1]]),
        beta_ref=(beta[0], beta[1], beta[2], beta[3]),
    )

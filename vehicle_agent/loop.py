"""The fixed-rate control loop on its own thread, and a platform adapter that runs a steppable
platform (the simulator, or the CAN hardware) on it in wall-clock time.

A simulated platform runs in lockstep with its controller (as flight-stack simulators run
their autopilots): its time advances one control period per tick and only when the tick has
run, so the wall clock only paces it (the real-time factor drops on a busy machine, the run's
result does not change) and a late tick is no stall: the loop-stall watchdog sees its
lateness only on hardware, whose plant does not wait.

The loop wakes at absolute deadlines (`t0 + k * period`, so lateness never accumulates),
steps the platform under a lock, and measures each tick: how late it woke (jitter) and
whether the tick's work ran past the next deadline (an overrun; the loop then skips to the
next deadline in the future rather than bursting to catch up). The mission thread talks to
the platform only through the adapter, whose calls take the same lock and never block the
loop for longer than a copy; photographs are rendered outside the lock from a pose snapshot.
"""

from __future__ import annotations

import dataclasses
import math
import threading
import time
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any, Literal, Protocol

import numpy as np

from protocol.mission import MissionLeg
from transport import Callbacks, Handle
from vehicle_agent.control.manual import ManualInput
from vehicle_agent.platforms.base import (
    LiveTuning,
    ManualDriving,
    Photo,
    PlatformTelemetry,
    settled,
)


class Steppable(ManualDriving, LiveTuning, Protocol):
    """What the loop needs of a platform: one tick at a time (SimPlatform, CanPlatform), and
    the capabilities the loop passes on (both platforms have them; the camera is split into a
    pose taken under the loop's lock and a render outside it). `lockstep`: its time advances
    only by its ticks (a simulator), not by the wall clock (hardware)."""

    lockstep: bool

    @property
    def time(self) -> float: ...
    @property
    def speed(self) -> float: ...
    @property
    def faults(self) -> list[str]: ...
    def tick(self) -> None: ...
    def on_tick(self, fn: Callable[[float], None]) -> Handle: ...
    def begin_leg(self, leg: MissionLeg) -> None: ...
    def leg_end(self) -> float | None: ...
    def stop(self, how: Literal["brake", "off"] = "brake") -> None: ...
    def release(self) -> None: ...
    def telemetry(self) -> PlatformTelemetry: ...
    def pose(self) -> tuple[float, float, float]: ...
    def render(self, pose: tuple[float, float, float], t: float) -> Photo: ...


@dataclass
class LoopStats:
    """Per-tick wake-up lateness [s] (the last `window` ticks) and counts."""

    period_s: float
    window: int = 3000
    late: deque[float] = field(default_factory=deque)
    work: deque[float] = field(default_factory=deque)
    ticks: int = 0
    overruns: int = 0
    missed: int = 0  # deadlines skipped after an overrun

    def add(self, late_s: float, work_s: float) -> None:
        self.ticks += 1
        for q, v in ((self.late, late_s), (self.work, work_s)):
            q.append(v)
            if len(q) > self.window:
                q.popleft()

    def summary(self) -> dict[str, float]:
        """Jitter (wake-up lateness) p50/p99/max and tick work p50/p99 [ms], overruns."""
        if not self.late:
            return {"ticks": 0}
        lat = np.array(self.late) * 1e3
        work = np.array(self.work) * 1e3
        return {
            "ticks": self.ticks,
            "jitter_p50_ms": float(np.percentile(lat, 50)),
            "jitter_p99_ms": float(np.percentile(lat, 99)),
            "jitter_max_ms": float(lat.max()),
            "work_p50_ms": float(np.percentile(work, 50)),
            "work_p99_ms": float(np.percentile(work, 99)),
            "overruns": self.overruns,
            "missed": self.missed,
        }


class ControlLoop:
    """Calls `step()` every `period_s` of wall time on a thread of its own."""

    def __init__(self, step: Callable[[], None], period_s: float) -> None:
        self.step = step
        self.period_s = period_s
        self.stats = LoopStats(period_s)
        self.last_late_s = 0.0
        self.error: BaseException | None = None
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="control-loop", daemon=True)

    def start(self) -> None:
        self._thread.start()

    def stop(self) -> None:
        self._stop.set()
        if self._thread.is_alive() and threading.current_thread() is not self._thread:
            self._thread.join(5.0)

    @property
    def running(self) -> bool:
        return self._thread.is_alive()

    def _run(self) -> None:
        period = self.period_s
        t0 = time.perf_counter()
        prev: float | None = None
        k = 0
        while not self._stop.is_set():
            deadline = t0 + k * period
            now = time.perf_counter()
            if deadline > now:
                # sleep most of the way, then spin the last half millisecond: the OS wakes late
                if deadline - now > 0.001:
                    time.sleep(deadline - now - 0.0005)
                while time.perf_counter() < deadline:
                    pass
            woke = time.perf_counter()
            late = woke - deadline
            # how late this tick is for the vehicle: also counts deadlines skipped after a stall
            self.last_late_s = late if prev is None else max(late, woke - prev - period)
            prev = woke
            try:
                self.step()
            except BaseException as e:  # the loop must not die silently
                self.error = e
                self._stop.set()
                raise
            done = time.perf_counter()
            self.stats.add(late, done - woke)
            k += 1
            if done > t0 + k * period:
                self.stats.overruns += 1
                skip = math.ceil((done - t0) / period) - k
                self.stats.missed += skip
                k += skip


class RealtimePlatform:
    """A steppable platform run by a `ControlLoop` at `hz` (x `speed`: simulated time may run
    faster than wall time for tests), seen by the mission thread as a `Platform` with every
    capability. Tick callbacks run on the loop's thread, under its lock."""

    def __init__(self, inner: Steppable, *, hz: float = 50.0, speed: float = 1.0) -> None:
        if not (hz > 0 and speed > 0 and math.isfinite(hz * speed)):
            raise ValueError(f"loop rate {hz} Hz at speed {speed} is not positive")
        self.inner = inner
        self._lock = threading.RLock()
        self._ticked = threading.Condition(self._lock)
        self._interrupted = False
        self._callbacks = Callbacks[[float]]()
        self._inner_ticks = inner.on_tick(self._callbacks)
        self.loop = ControlLoop(self._step, 1.0 / (hz * speed))

    def start(self) -> None:
        self.loop.start()

    def close(self) -> None:
        self.loop.stop()
        self._inner_ticks.remove()

    def _step(self) -> None:
        with self._lock:
            self.inner.tick()
            self._ticked.notify_all()

    def on_tick(self, fn: Callable[[float], None]) -> Handle:
        return self._callbacks.add(fn)

    # --- the Platform interface (mission thread) -----------------------------------------------

    @property
    def time(self) -> float:
        return self.inner.time

    @property
    def speed(self) -> float:
        return self.inner.speed

    @property
    def tick_late_s(self) -> float:
        """How late the last tick came for the plant: never, in lockstep (a simulated plant
        waits for its tick); on hardware, the wall clock's lateness."""
        return 0.0 if self.inner.lockstep else self.loop.last_late_s

    @property
    def faults(self) -> list[str]:
        return list(self.inner.faults)  # a copy: the loop's thread changes the platform's

    def _check(self) -> None:
        if self.loop.error is not None:
            raise RuntimeError("the control loop stopped") from self.loop.error

    def drive_leg(self, leg: MissionLeg, *, budget_s: float) -> float | None:
        with self._lock:
            self.inner.begin_leg(leg)
            self._interrupted = False
            end = self.inner.time + budget_s
            while not self._done(leg) and self.inner.time < end and not self._interrupted:
                self._check()
                self._ticked.wait(1.0)
            return self.inner.leg_end() if self._done(leg) else None

    def _done(self, leg: MissionLeg) -> bool:
        return self.inner.leg_end() is not None and settled(leg, self.inner.speed)

    def tick(self) -> None:
        """Wait for the loop's next tick."""
        with self._lock:
            self._check()
            self._ticked.wait(1.0)

    def interrupt(self) -> None:
        self._interrupted = True

    def stop(self, how: Literal["brake", "off"] = "brake") -> None:
        with self._lock:
            self.inner.stop(how)

    def release(self) -> None:
        with self._lock:
            self.inner.release()

    def set_overrides(self, overrides: dict[str, Any]) -> None:
        with self._lock:
            self.inner.set_overrides(overrides)

    def manual(self, inp: ManualInput | None) -> None:
        with self._lock:
            self.inner.manual(inp)

    def telemetry(self) -> PlatformTelemetry:
        with self._lock:
            tel = self.inner.telemetry()
        return dataclasses.replace(tel, loop_jitter_ms=max(0.0, self.loop.last_late_s * 1e3))

    def photograph(self) -> Photo:
        with self._lock:
            pose, t = self.inner.pose(), self.inner.time
        return self.inner.render(pose, t)

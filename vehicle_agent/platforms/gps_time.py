"""A GPS fix's own time on the vehicle's clock: the receiver stamps each fix with the UTC time
of its epoch (GGA, RMC), which comes over the serial line a latency later (the receiver's
computing and the line: about 0.1 s on an RTK receiver). The estimator applies a fix at the
time it was valid (`GpsFix.t_valid`), so the fix must carry that time, not its arrival.

The UTC time of day is put on the platform's clock by
- the PPS edge, where the receiver has one wired: the edge marks a whole UTC second on the
  vehicle's clock, so a fix at UTC S + f was valid f after the edge of second S; or else
- a filtered offset between the vehicle's UTC clock (the system clock, kept by NTP or
  chrony) and the platform's: the median of the last `window` readings of both.

A time that maps outside [arrival - `max_age_s`, arrival] is not trusted (a PPS edge that
stopped, a system clock off): the fix is stamped on arrival and counted in `untimed`.
"""

from __future__ import annotations

import datetime as dt
import math
import time
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Protocol

DAY_S = 86400.0
_STAMP_S = 0.01  # NMEA gives the time of day in hundredths of a second
# an edge this little after a fix's arrival came with it: the two stamps differ by the clocks'
# rounding (an edge and an arrival on the same instant read 1e-16 s apart)
_EDGE_SLACK_S = 1e-6


def seconds_of_day(stamp: dt.time) -> float:
    """A sentence's UTC time as seconds since midnight."""
    return stamp.hour * 3600.0 + stamp.minute * 60.0 + stamp.second + stamp.microsecond * 1e-6


def _wrap_day(s: float) -> float:
    """A difference of times of day, taken the short way round midnight."""
    return math.remainder(s, DAY_S)


class PpsSource(Protocol):
    """The receiver's pulse per second: the newest edge [s], on the clock it is read against
    (for `CanPlatform`, the `clock` it is given: `time.monotonic`)."""

    def edge(self) -> float | None: ...


@dataclass
class ShiftedPps:
    """A pulse put on a clock that starts `t0` later (the platform's time from its start)."""

    pps: PpsSource
    t0: float

    def edge(self) -> float | None:
        e = self.pps.edge()
        return None if e is None else e - self.t0


@dataclass
class SysfsPps:
    """A Linux PPS device's newest assert edge (/sys/class/pps/ppsN/assert, the kernel's
    time stamp on the system clock), put on `clock`."""

    path: Path = Path("/sys/class/pps/pps0/assert")
    clock: Callable[[], float] = time.monotonic

    def edge(self) -> float | None:
        try:
            text = self.path.read_text().strip()
        except OSError:
            return None
        stamp = text.split("#", 1)[0]
        try:
            realtime = float(stamp)
        except ValueError:
            return None
        if realtime <= 0.0:
            return None  # no edge yet
        return realtime - (time.time() - self.clock())


@dataclass
class ReceiverClock:
    """Maps a fix's UTC time of day to the platform's clock (`clock`). `utc_now`: the
    vehicle's UTC clock [s since the epoch] (None: none to trust); `pps`: the receiver's
    pulse, if wired."""

    clock: Callable[[], float]
    utc_now: Callable[[], float] | None = time.time
    pps: PpsSource | None = None
    window: int = 32
    max_age_s: float = 0.5
    untimed: int = 0  # fixes stamped on arrival: their time did not map
    via: str = "arrival"  # how the last fix was timed: "pps", "offset" or "arrival"
    _offsets: deque[float] = field(default_factory=deque)

    def sample(self) -> None:
        """Read the UTC clock and the platform's together (once a tick)."""
        if self.utc_now is None:
            return
        self._offsets.append(_wrap_day(self.utc_now() % DAY_S - self.clock()))
        if len(self._offsets) > self.window:
            self._offsets.popleft()

    def offset(self) -> float | None:
        """UTC time of day less the platform's time [s], the median of the readings."""
        if not self._offsets:
            return None
        ordered = sorted(self._offsets)
        return ordered[len(ordered) // 2]

    def fix_time(self, utc_s: float, arrival: float) -> float:
        """When a fix stamped `utc_s` (UTC seconds of day), which arrived at `arrival`, was
        valid, on the platform's clock."""
        t = self._from_pps(utc_s, arrival)
        via = "pps"
        if t is None:
            t, via = self._from_offset(utc_s), "offset"
        # (a time of day in hundredths may round up to 5 ms past the fix: not the future)
        if t is None or not arrival - self.max_age_s <= t <= arrival + _STAMP_S:
            self.untimed += 1
            self.via = "arrival"
            return arrival
        self.via = via
        return min(t, arrival)

    def _from_pps(self, utc_s: float, arrival: float) -> float | None:
        edge = self.pps.edge() if self.pps is not None else None
        if edge is None or not -_EDGE_SLACK_S <= arrival - edge < 1.0 + self.max_age_s:
            return None
        # the edge's whole second: the fix's time less its age since the edge, rounded (the
        # latency is well under half a second)
        second = round(utc_s - (arrival - edge))
        return edge + _wrap_day(utc_s - second)

    def _from_offset(self, utc_s: float) -> float | None:
        off = self.offset()
        if off is None:
            return None
        now = self.clock()
        # the fix's age by the UTC clock, taken from the platform's now
        return now - _wrap_day((now + off) - utc_s)

"""GPS and compass input as NMEA 0183 sentences on a serial line (thesis section 2.1.4: RTK
GPS, a compass and a gyro).

Sentences read: GGA (position, fix quality: 4 is RTK fixed, 5 RTK float, and the fix's UTC
time), RMC (the fix's UTC time, course and speed), VTG (course and speed over ground, for
the velocity), HDT (true heading from the compass), ROT (rate of
turn from the gyro) and the Honeywell HMR3000's proprietary PTNTHPR (heading, pitch and roll
from its tilt sensor, thesis table 2.3: pitch positive nose up, roll positive right side
down; a field whose status is not N, normal, is not used). Positions become the mission's
local frame through its projector.
Sentences with a bad checksum or that do not parse are counted and dropped.
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass, field
from typing import Any, Protocol

import pynmea2  # type: ignore[import-untyped]

from geo import Projector
from vehicle_agent.platforms.gps_time import DAY_S, seconds_of_day

log = logging.getLogger(__name__)
RTK_QUALITIES = (4, 5)


class LineSource(Protocol):
    """A serial port (pyserial) or anything with a non-blocking `read(n)`."""

    def read(self, size: int = 1) -> bytes: ...
    @property
    def in_waiting(self) -> int: ...


@dataclass
class NmeaState:
    """The newest of each quantity, with the time it arrived."""

    x: float | None = None
    y: float | None = None
    quality: int = 0
    fix_t: float | None = None
    fix_utc: float | None = None  # the newest fix's own UTC time [s of day] (GGA, RMC)
    vx: float = 0.0
    vy: float = 0.0
    heading: float | None = None  # local angle [rad], counter-clockwise from east
    heading_t: float | None = None
    rot: float | None = None  # rate of turn [rad/s], counter-clockwise positive
    rot_t: float | None = None
    tilt: tuple[float, float] | None = None  # (pitch, roll) [rad], nose up, left side up
    tilt_t: float | None = None
    rejected: int = 0


@dataclass
class NmeaReader:
    source: LineSource
    projector: Projector
    state: NmeaState = field(default_factory=NmeaState)
    _buf: bytes = b""

    def poll(self, t: float) -> list[str]:
        """Read what has arrived (without blocking) and fold it in at time `t`; the kinds of
        sentences taken."""
        # in_waiting is a byte count on a serial port, but only 0 or 1 on pyserial's
        # socket:// (a network adapter): ask for more, a non-blocking read returns what is there
        n = self.source.in_waiting
        while n:
            chunk = self.source.read(max(n, 4096))
            self._buf += chunk
            n = self.source.in_waiting if len(chunk) >= 4096 else 0
        taken: list[str] = []
        while b"\n" in self._buf:
            line, self._buf = self._buf.split(b"\n", 1)
            kind = self.feed(line.decode("ascii", "replace").strip(), t)
            if kind is not None:
                taken.append(kind)
        if len(self._buf) > 4096:  # no line end in sight: garbage
            self._buf = b""
            self.state.rejected += 1
        return taken

    def feed(self, line: str, t: float) -> str | None:
        if not line:
            return None
        try:
            msg: Any = pynmea2.parse(line, check=True)
        except (pynmea2.ParseError, ValueError, AttributeError) as e:
            self.state.rejected += 1
            log.debug("dropped an NMEA sentence %r: %s", line[:40], e)
            return None
        st = self.state
        if isinstance(msg, pynmea2.ProprietarySentence):
            return self._proprietary(msg, t)
        kind = str(msg.sentence_type)
        try:
            if kind == "GGA":
                st.quality = int(msg.gps_qual or 0)
                if st.quality > 0 and msg.latitude is not None:
                    st.x, st.y = self.projector.point_to_local(
                        float(msg.longitude), float(msg.latitude)
                    )
                    st.fix_t = t
                    st.fix_utc = _utc(msg)
            elif kind == "RMC":
                if msg.status != "A":
                    return None  # the receiver says the fix is void
                st.fix_utc = _utc(msg)
                st.vx, st.vy = _velocity(float(msg.spd_over_grnd or 0.0) * 1.852, msg.true_course)
            elif kind == "VTG":
                st.vx, st.vy = _velocity(float(msg.spd_over_grnd_kmph or 0.0), msg.true_track)
            elif kind == "HDT":
                st.heading = math.pi / 2 - math.radians(float(msg.heading))
                st.heading_t = t
            elif kind == "ROT":
                # degrees per minute, positive turning to starboard (clockwise)
                st.rot = -math.radians(float(msg.rate_of_turn)) / 60.0
                st.rot_t = t
            else:
                return None
        except (TypeError, ValueError) as e:
            st.rejected += 1
            log.debug("dropped an NMEA %s: %s", kind, e)
            return None
        return kind

    def _proprietary(self, msg: Any, t: float) -> str | None:
        st = self.state
        data = list(msg.data)
        if msg.manufacturer != "TNT" or not data or data[0] != "HPR":
            return None
        try:
            _, _hdg, _hs, pitch, ps, roll, rs = data[:7]
            if ps != "N" or rs != "N":
                return None  # the sensor says its reading is out of range or alarmed
            # roll right side down is left side up: the same sign as ours
            st.tilt = (math.radians(float(pitch)), math.radians(float(roll)))
            st.tilt_t = t
        except ValueError as e:
            st.rejected += 1
            log.debug("dropped a PTNTHPR: %s", e)
            return None
        return "HPR"


def _utc(msg: Any) -> float | None:
    stamp = msg.timestamp
    return seconds_of_day(stamp) if stamp is not None else None


def _velocity(kmh: float, course_deg: Any) -> tuple[float, float]:
    """(east, north) [m/s] of a speed over ground and a true course [deg]."""
    course = math.radians(float(course_deg or 0.0))
    v = kmh / 3.6
    return v * math.sin(course), v * math.cos(course)


def _hhmmss(seconds_of_day: float) -> str:
    s = round(seconds_of_day % DAY_S, 2) % DAY_S
    h, rest = divmod(s, 3600.0)
    m, sec = divmod(rest, 60.0)
    return f"{int(h):02d}{int(m):02d}{sec:05.2f}"


def _nmea(body: str) -> str:
    cs = 0
    for ch in body:
        cs ^= ord(ch)
    return f"${body}*{cs:02X}\r\n"


def sentences(
    projector: Projector,
    *,
    x: float | None = None,
    y: float | None = None,
    vx: float = 0.0,
    vy: float = 0.0,
    theta: float | None = None,
    omega: float | None = None,
    tilt: tuple[float, float] | None = None,
    quality: int = 4,
    utc: float = 43200.0,
) -> str:
    """NMEA sentences for a pose in the local frame (a GPS receiver and a compass would
    send these; the fake wheel-controller rig does); `utc`: the fix's time [s of day]."""
    out = []
    if x is not None and y is not None:
        lon, lat = projector.point_to_wgs84(x, y)
        la, lo = abs(lat), abs(lon)
        lat_s = f"{int(la):02d}{(la - int(la)) * 60:010.7f}"
        lon_s = f"{int(lo):03d}{(lo - int(lo)) * 60:010.7f}"
        out.append(
            _nmea(
                f"GPGGA,{_hhmmss(utc)},{lat_s},{'N' if lat >= 0 else 'S'},{lon_s},"
                f"{'E' if lon >= 0 else 'W'},{quality},12,0.8,10.0,M,46.0,M,1.0,0000"
            )
        )
        course = math.degrees(math.atan2(vx, vy)) % 360.0
        kmh = math.hypot(vx, vy) * 3.6
        out.append(_nmea(f"GPVTG,{course:.2f},T,,M,{kmh / 1.852:.3f},N,{kmh:.3f},K,D"))
    if theta is not None:
        hdg = math.degrees(math.pi / 2 - theta) % 360.0
        out.append(_nmea(f"HEHDT,{hdg:.3f},T"))
    if omega is not None:
        out.append(_nmea(f"TIROT,{-math.degrees(omega) * 60.0:.3f},A"))
    if tilt is not None:
        hdg = math.degrees(math.pi / 2 - (theta or 0.0)) % 360.0
        pitch, roll = math.degrees(tilt[0]), math.degrees(tilt[1])
        out.append(_nmea(f"PTNTHPR,{hdg:.1f},N,{pitch:.1f},N,{roll:.1f},N"))
    return "".join(out)

"""The CAN frame layout between the agent and the four wheel controllers.

Modelled on the thesis's vehicle (section 2.2): one controller per wheel (the LH-Agro
computers), each running the steering motor's position and velocity loops and the propulsion
motor's voltage, and reporting the steering encoder and the wheel tachometer. Standard 11-bit
ids, little-endian, 8 data bytes, at the control rate (50 Hz):

- 0x200 + i, agent -> wheel i (command):
  bytes 0-1 steering position reference, int16, 1e-4 rad; 2-3 steering velocity reference
  (feed-forward), int16, 1e-3 rad/s; 4-5 propulsion voltage, int16, 1 mV; 6 flags (bit 0
  enable, bit 1 brake: short the motor); 7 counter, +1 per frame (the watchdog's).
- 0x180 + i, wheel i -> agent (feedback):
  bytes 0-1 steering angle (encoder), int16, 1e-4 rad; 2-3 steering rate, int16, 1e-3 rad/s;
  4-5 wheel speed phidot (tachometer), int16, 1e-3 rad/s; 6 status (bit 0 enabled, bit 1
  fault, bit 2 watchdog timeout); 7 counter.
- 0x190, the rear-right controller (wheel 3: the radar is wired to it) -> agent, 10 Hz, the
  ground-speed radar as the thesis's vehicle passed it on (section 2.2): bytes 0-1 speed,
  uint16, 1 mm/s; 2 status (bit 0 valid); 7 counter.
- 0x080, agent -> all: byte 0 = 1 emergency stop (every controller unpowers propulsion and
  latches), 0 release.

Wheel i is 1..4 in the thesis's numbering (front left, rear left, rear right, front right).
Steering angles go on the bus modulo 2 pi, in [-pi, pi]: the wheels steer without end stops
(the thesis's vehicle drives circles at a fixed heading, its wheels turning round and round),
so a controller's position loop takes the shorter way to its reference, and the agent unwraps
the encoder into a continuous angle (`unwrap`).
A controller that sees no command for 100 ms unpowers its propulsion motor (watchdog).
"""

from __future__ import annotations

import math
import struct
from typing import NamedTuple

CMD_BASE = 0x200
FB_BASE = 0x180
ESTOP_ID = 0x080
RADAR_ID = 0x190
WATCHDOG_S = 0.1

_ANGLE = 1e-4  # rad per count
_RATE = 1e-3  # rad/s per count
_VOLT = 1e-3  # V per count
_FMT = "<hhhBB"

FLAG_ENABLE = 0x01
FLAG_BRAKE = 0x02
STATUS_ENABLED = 0x01
STATUS_FAULT = 0x02
STATUS_WATCHDOG = 0x04


class WheelCommand(NamedTuple):
    steer_ref: float  # [rad]
    steer_rate_ref: float  # [rad/s]
    volts: float  # [V]
    enable: bool
    brake: bool
    counter: int


class WheelFeedback(NamedTuple):
    steer: float  # [rad]
    steer_rate: float  # [rad/s]
    phidot: float  # [rad/s]
    status: int
    counter: int


def wrap(angle: float) -> float:
    """`angle` modulo 2 pi, in [-pi, pi]."""
    return math.remainder(angle, 2.0 * math.pi)


def unwrap(angle: float, previous: float | None) -> float:
    """The angle equal to `angle` modulo 2 pi nearest to `previous` (a continuous reading)."""
    if previous is None:
        return angle
    return previous + math.remainder(angle - previous, 2.0 * math.pi)


def _count(value: float, scale: float, what: str) -> int:
    c = round(value / scale)
    if not -32768 <= c <= 32767:
        raise ValueError(f"{what} {value:g} is outside the frame's range")
    return c


def encode_command(c: WheelCommand) -> bytes:
    flags = (FLAG_ENABLE if c.enable else 0) | (FLAG_BRAKE if c.brake else 0)
    return struct.pack(
        _FMT,
        _count(wrap(c.steer_ref), _ANGLE, "steering reference"),
        _count(c.steer_rate_ref, _RATE, "steering rate reference"),
        _count(c.volts, _VOLT, "voltage"),
        flags,
        c.counter & 0xFF,
    )


def decode_command(data: bytes | bytearray) -> WheelCommand:
    if len(data) != 8:
        raise ValueError(f"a wheel command has 8 bytes, not {len(data)}")
    a, r, v, flags, counter = struct.unpack(_FMT, bytes(data))
    return WheelCommand(
        a * _ANGLE,
        r * _RATE,
        v * _VOLT,
        bool(flags & FLAG_ENABLE),
        bool(flags & FLAG_BRAKE),
        counter,
    )


def encode_feedback(f: WheelFeedback) -> bytes:
    return struct.pack(
        _FMT,
        _count(wrap(f.steer), _ANGLE, "steering angle"),
        _count(f.steer_rate, _RATE, "steering rate"),
        _count(f.phidot, _RATE, "wheel speed"),
        f.status & 0xFF,
        f.counter & 0xFF,
    )


def decode_feedback(data: bytes | bytearray) -> WheelFeedback:
    if len(data) != 8:
        raise ValueError(f"wheel feedback has 8 bytes, not {len(data)}")
    a, r, w, status, counter = struct.unpack(_FMT, bytes(data))
    return WheelFeedback(a * _ANGLE, r * _RATE, w * _RATE, status, counter)


class RadarReading(NamedTuple):
    speed: float  # [m/s], the longitudinal ground speed's magnitude
    valid: bool
    counter: int


def encode_radar(r: RadarReading) -> bytes:
    mm = round(r.speed * 1e3)
    if not 0 <= mm <= 65535:
        raise ValueError(f"radar speed {r.speed:g} is outside the frame's range")
    return struct.pack("<HBxxxxB", mm, 1 if r.valid else 0, r.counter & 0xFF)


def decode_radar(data: bytes | bytearray) -> RadarReading:
    if len(data) != 8:
        raise ValueError(f"a radar frame has 8 bytes, not {len(data)}")
    mm, status, counter = struct.unpack("<HBxxxxB", bytes(data))
    return RadarReading(mm * 1e-3, bool(status & 1), counter)

"""GPS fixes stamped with the receiver's time: the UTC time of the fix (GGA, RMC) put on the
vehicle's clock by the PPS edge or by the system clock's filtered offset, so that the
estimator's latency compensation works on the hardware platform as in the simulator."""

from __future__ import annotations

import math
import time
from pathlib import Path
from typing import Any

import numpy as np
import serial
from hypothesis import example, given
from hypothesis import strategies as st

from bench.cases import circle
from geo import Projector
from protocol.potentials import ArcPotential
from vehicle_agent.estimation.readings import GpsFix, Readings
from vehicle_agent.platforms.gps_time import DAY_S, ReceiverClock, ShiftedPps, SysfsPps
from vehicle_agent.platforms.nmea import NmeaReader, sentences
from vehicle_agent.sim.analysis import arc_errors
from vehicle_agent.sim.simulator import Simulation

PROJ = Projector.for_point(5.0, 52.0)


class Clock:
    """The platform's clock, set by hand; the UTC time of day is `utc0` ahead of it."""

    def __init__(self, utc0: float) -> None:
        self.t, self.utc0 = 0.0, utc0

    def __call__(self) -> float:
        return self.t

    def utc(self) -> float:
        return 1.7e9 - (1.7e9 % DAY_S) + self.utc0 + self.t  # seconds since the epoch


class Pps:
    """A receiver's pulse: an edge at every whole UTC second, on the platform's clock."""

    def __init__(self, clock: Clock) -> None:
        self.clock = clock

    def edge(self) -> float:
        c = self.clock
        return math.floor(c.utc0 + c.t) - c.utc0


fix_at = st.floats(0.0, 100.0)
latency = st.floats(0.0, 0.4)
utc0 = st.floats(0.0, DAY_S)  # the time of day at the platform's zero: crosses midnight too


@given(utc0, fix_at, latency)
# a fix arriving on the edge itself, which the edge's stamp reads 1e-16 s after the arrival
@example(1 / 3, 1 / 3, 1 / 3)
def test_the_pps_edge_puts_the_fix_at_its_own_time(u0: float, t_fix: float, lat: float) -> None:
    clock = Clock(u0)
    rc = ReceiverClock(clock=clock, utc_now=None, pps=Pps(clock))
    clock.t = t_fix + lat
    got = rc.fix_time((u0 + t_fix) % DAY_S, clock.t)
    assert abs(got - t_fix) < 1e-6 and rc.via == "pps"


@given(utc0, fix_at, latency)
def test_the_system_clocks_offset_puts_the_fix_at_its_own_time(
    u0: float, t_fix: float, lat: float
) -> None:
    clock = Clock(u0)
    rc = ReceiverClock(clock=clock, utc_now=clock.utc)
    for k in range(5):  # a few ticks' readings of both clocks
        clock.t = t_fix + lat * k / 4
        rc.sample()
    got = rc.fix_time((u0 + t_fix) % DAY_S, clock.t)
    assert abs(got - t_fix) < 1e-6 and rc.via == "offset"


def test_a_time_that_does_not_map_is_the_arrival_and_counted() -> None:
    clock = Clock(1000.0)
    off = ReceiverClock(clock=lambda: clock.t, utc_now=lambda: clock.utc() + 5.0)  # 5 s off
    clock.t = 10.0
    off.sample()
    assert off.fix_time((1000.0 + 9.9) % DAY_S, 10.0) == 10.0
    assert off.untimed == 1 and off.via == "arrival"
    none = ReceiverClock(clock=clock, utc_now=None)  # no clock to trust, no pulse
    assert none.fix_time(1009.9, 10.0) == 10.0 and none.untimed == 1


def test_gga_and_rmc_carry_the_fixs_utc_time() -> None:
    r = NmeaReader(serial.serial_for_url("loop://", timeout=0), PROJ)
    text = sentences(PROJ, x=3.0, y=4.0, vx=1.0, utc=86399.57)
    assert r.feed(text.splitlines()[0], 5.0) == "GGA"
    assert r.state.fix_utc is not None and abs(r.state.fix_utc - 86399.57) < 1e-6
    rmc = "GPRMC,000001.20,A,5200.000,N,00500.000,E,1.944,90.0,171226,,"
    cs = 0
    for ch in rmc:
        cs ^= ord(ch)
    assert r.feed(f"${rmc}*{cs:02X}", 6.0) == "RMC"
    assert r.state.fix_utc is not None and abs(r.state.fix_utc - 1.2) < 1e-6
    assert abs(r.state.vx - 1.0) < 1e-3 and abs(r.state.vy) < 1e-3  # 1.944 kn east


class ThroughNmea:
    """The simulator's sensors with every GPS fix sent as the receiver's NMEA (GGA and VTG,
    stamped with the UTC time of the fix), read back by the hardware platform's reader at its
    arrival and timed by a `ReceiverClock` (`how`: "pps", "offset" or "arrival")."""

    def __init__(self, suite: Any, how: str) -> None:
        self.suite, self.how = suite, how
        self.clock = Clock(86395.0)  # a few seconds before midnight: the run crosses it
        self.reader = NmeaReader(serial.serial_for_url("loop://", timeout=0), PROJ)
        self.rc = ReceiverClock(
            clock=self.clock,
            utc_now=self.clock.utc if how == "offset" else None,
            pps=Pps(self.clock) if how == "pps" else None,
        )

    def __getattr__(self, name: str) -> Any:
        return getattr(self.suite, name)

    def sample(self, t: float, s: Any) -> Readings:
        r: Readings = self.suite.sample(t, s)
        self.clock.t = t
        self.rc.sample()
        if r.gps is None:
            return r
        g = r.gps
        utc = (self.clock.utc0 + g.t_valid) % DAY_S
        text = sentences(PROJ, x=g.x, y=g.y, vx=g.vx, vy=g.vy, utc=utc)
        kinds = [self.reader.feed(line, t) for line in text.splitlines()]
        st_ = self.reader.state
        assert kinds == ["GGA", "VTG"] and st_.x is not None and st_.y is not None
        assert st_.fix_utc is not None
        valid = t if self.how == "arrival" else self.rc.fix_time(st_.fix_utc, t)
        return r._replace(gps=GpsFix(valid, st_.x, st_.y, st_.vx, st_.vy))


def _circle_bias(how: str) -> tuple[float, float, ThroughNmea]:
    sim = Simulation(circle(3).model_copy(update={"duration_s": 40}))
    wrapped = ThroughNmea(sim.sensors, how)
    sim.sensors = wrapped  # type: ignore[assignment]
    res = sim.run()
    arc = res.legs[0].potential
    assert isinstance(arc, ArcPotential)
    er, eh = arc_errors(res, arc, res.column("t") > 15.0)
    return float(er.mean()), float(np.degrees(eh.mean())), wrapped


def test_nmea_fixes_timed_by_the_receiver_have_no_latency_bias_on_a_circle() -> None:
    """A 5 m circle at 1 m/s, the fixes 0.1 s late, through NMEA: timed by the PPS edge or by
    the system clock's offset, no radial or heading bias (as in the simulator's own
    compensation); stamped on arrival, the lag biases both."""
    for how in ("pps", "offset"):
        radial, heading, w = _circle_bias(how)
        assert abs(radial) < 0.002 and abs(heading) < 0.1, how
        assert w.rc.untimed == 0 and w.rc.via == how
    late_radial, late_heading, _ = _circle_bias("arrival")
    assert late_radial > 0.02 and late_heading > 0.2


def test_a_linux_pps_devices_edge_is_read_onto_the_platforms_clock(tmp_path: Path) -> None:
    """/sys/class/pps/ppsN/assert holds the kernel's stamp of the newest edge on the system
    clock and its sequence number; an edge 0.3 s ago is 0.3 s ago on the platform's clock."""
    assert_file = tmp_path / "assert"
    pps = ShiftedPps(SysfsPps(assert_file, clock=time.monotonic), t0=time.monotonic() - 5.0)
    assert pps.edge() is None  # no device
    assert_file.write_text("0.000000000#0\n")
    assert pps.edge() is None  # no edge yet
    assert_file.write_text(f"{time.time() - 0.3:.9f}#42\n")
    edge = pps.edge()
    assert edge is not None and abs(edge - 4.7) < 0.01

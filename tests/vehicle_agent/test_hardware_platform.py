"""The hardware platform: its CAN frames and NMEA input, and a lane driven in real time on
python-can's virtual bus against the fake wheel controllers and GPS."""

from __future__ import annotations

import math
import time
import uuid

import can
import numpy as np
import pytest
import serial
from hypothesis import given
from hypothesis import strategies as st

from geo import Projector
from protocol import defaults as d
from protocol.control import ControllerSettings
from protocol.geometry import Point2D, Pose2D
from protocol.mission import AtRest, MissionLeg
from protocol.potentials import LinePotential
from protocol.vehicle import VehicleParams
from vehicle_agent.loop import RealtimePlatform
from vehicle_agent.platforms import can_frames as cf
from vehicle_agent.platforms.fake_wheels import FakeVehicle
from vehicle_agent.platforms.hardware import CanPlatform
from vehicle_agent.platforms.nmea import NmeaReader, sentences
from vehicle_agent.sim.analysis import wheel_lane_offsets

angle = st.floats(-3.2, 3.2)


@given(angle, st.floats(-30, 30), st.floats(-3.8, 3.8), st.booleans(), st.integers(0, 255))
def test_wheel_commands_round_trip_to_their_resolution(
    a: float, r: float, v: float, en: bool, k: int
) -> None:
    c = cf.decode_command(cf.encode_command(cf.WheelCommand(a, r, v, en, not en, k)))
    assert abs(math.remainder(c.steer_ref - a, 2 * math.pi)) <= 0.5e-4 + 1e-9
    assert abs(c.steer_rate_ref - r) <= 0.5e-3 + 1e-12
    assert abs(c.volts - v) <= 0.5e-3 + 1e-12
    assert (c.enable, c.brake, c.counter) == (en, not en, k)


@given(angle, st.floats(-30, 30), st.floats(-30, 30), st.integers(0, 7))
def test_wheel_feedback_round_trips(a: float, r: float, w: float, status: int) -> None:
    f = cf.decode_feedback(cf.encode_feedback(cf.WheelFeedback(a, r, w, status, 9)))
    assert abs(math.remainder(f.steer - a, 2 * math.pi)) <= 0.5e-4 + 1e-9
    assert abs(f.phidot - w) <= 0.5e-3 + 1e-12
    assert f.status == status


@given(st.floats(-40, 40), st.floats(-40, 40))
def test_steering_goes_on_the_bus_modulo_a_turn_and_comes_back_whole(a: float, prev: float) -> None:
    """The wheels steer without end stops: an angle wound past pi is sent modulo 2 pi, and the
    agent unwraps the encoder to the continuous angle nearest its last reading."""
    c = cf.decode_command(cf.encode_command(cf.WheelCommand(a, 0.0, 0.0, True, False, 0)))
    assert -math.pi - 1e-4 <= c.steer_ref <= math.pi + 1e-4
    assert abs(math.remainder(c.steer_ref - a, 2 * math.pi)) <= 0.5e-4 + 1e-9
    f = cf.decode_feedback(cf.encode_feedback(cf.WheelFeedback(a, 0.0, 0.0, 0, 0)))
    whole = cf.unwrap(f.steer, prev)
    assert abs(math.remainder(whole - a, 2 * math.pi)) <= 0.5e-4 + 1e-9
    assert abs(whole - prev) <= math.pi + 1e-9


def test_frames_out_of_range_or_short_are_refused() -> None:
    with pytest.raises(ValueError, match="voltage"):
        cf.encode_command(cf.WheelCommand(0.0, 0.0, 40.0, True, False, 0))
    with pytest.raises(ValueError, match="8 bytes"):
        cf.decode_feedback(b"\x00\x01")


PROJ = Projector.for_point(5.0, 52.0)


@given(st.floats(-500, 500), st.floats(-500, 500), angle, st.floats(-1, 1))
def test_nmea_sentences_parse_back_to_the_local_pose(
    x: float, y: float, theta: float, omega: float
) -> None:
    r = NmeaReader(serial.serial_for_url("loop://", timeout=0), PROJ)
    text = sentences(PROJ, x=x, y=y, vx=0.5, vy=-0.2, theta=theta, omega=omega)
    kinds = [r.feed(line, 1.0) for line in text.splitlines()]
    assert kinds == ["GGA", "VTG", "HDT", "ROT"]
    s = r.state
    assert s.x is not None and s.y is not None
    assert math.hypot(s.x - x, s.y - y) < 0.002 and s.quality == 4
    assert s.heading is not None and abs(math.remainder(s.heading - theta, 2 * math.pi)) < 1e-4
    assert s.rot == pytest.approx(omega, abs=1e-4)
    assert s.vx == pytest.approx(0.5, abs=0.01) and s.vy == pytest.approx(-0.2, abs=0.01)


def test_bad_nmea_is_counted_and_dropped() -> None:
    port = serial.serial_for_url("loop://", timeout=0)
    r = NmeaReader(port, PROJ)
    good = sentences(PROJ, theta=0.3)
    port.write(b"$GPGGA,garbage*00\r\n" + good.replace("*", "*F").encode() + b"\xff\xfe\n")
    port.write(good.encode())
    assert r.poll(0.0) == ["HDT"]
    assert r.state.rejected == 3


@given(st.floats(0, 65.5), st.booleans(), st.integers(0, 255))
def test_radar_frames_round_trip_to_a_millimetre_per_second(
    v: float, valid: bool, counter: int
) -> None:
    r = cf.decode_radar(cf.encode_radar(cf.RadarReading(v, valid, counter)))
    assert abs(r.speed - v) <= 5e-4 and r.valid == valid and r.counter == counter


@given(angle, st.floats(-0.5, 0.5), st.floats(-0.5, 0.5))
def test_the_tilt_sensors_sentence_parses_back(theta: float, pitch: float, roll: float) -> None:
    r = NmeaReader(serial.serial_for_url("loop://", timeout=0), PROJ)
    (line,) = sentences(PROJ, theta=theta, tilt=(pitch, roll)).splitlines()[1:]
    assert line.startswith("$PTNTHPR,") and r.feed(line, 2.0) == "HPR"
    assert r.state.tilt is not None
    assert np.allclose(r.state.tilt, (pitch, roll), atol=math.radians(0.06))
    # an alarmed reading (status not N) is not used
    r.state.tilt = None
    assert r.feed("$PTNTHPR,85.9,N,-0.9,O,0.8,N*2D", 3.0) is None and r.state.tilt is None


def _lane_leg(gravity: float = 1.0) -> MissionLeg:
    return MissionLeg(
        seq=0,
        kind="lane",
        potential=LinePotential(
            origin=Point2D(x=0.0, y=0.0), heading=0.0, length=8.0, stop_at_end=True,
            **d.LINE_POTENTIAL,
        ),
        controller=ControllerSettings(**d.PATH_CONTROLLER, gravity_compensation=gravity),
        done_when=AtRest(),
    )  # fmt: skip


@pytest.mark.slow
@pytest.mark.parametrize("slope_deg", [0.0, 4.0])
def test_a_lane_driven_on_the_can_bus_against_the_fake_wheel_controllers(
    slope_deg: float,
) -> None:
    """Flat, and climbing 4 degrees (the slope falls behind the lane): the tilt sensor's
    pitch, fed forward, lets the leg's fading pull stop it at its end all the same. (Without
    the feed-forward it stalls short of the end and the leg is not done within the 40 s;
    `test_the_gravity_feed_forward_closes_the_slope_gap_without_integral_action` shows the
    difference in simulated time.)"""
    channel = f"agbot-{uuid.uuid4().hex[:8]}"
    vehicle_bus = can.Bus(channel=channel, interface="virtual")
    agent_bus = can.Bus(channel=channel, interface="virtual")
    port = serial.serial_for_url("loop://", timeout=0)
    start = Pose2D(x=0.0, y=0.0, theta=0.0)
    slope = (math.radians(slope_deg), math.pi)
    fake = FakeVehicle(vehicle_bus, port, PROJ, start=start, slope=slope)
    leg = _lane_leg()
    hw = CanPlatform(leg, bus=agent_bus, nmea=NmeaReader(port, PROJ), start=start)
    rt = RealtimePlatform(hw, hz=50.0)
    poses: list[tuple[float, float, float]] = []
    hw.on_tick(lambda t: poses.append(fake.pose()))
    fake.start()
    rt.start()
    try:
        done = rt.drive_leg(leg, budget_s=40.0)
        assert done is not None, hw.faults
        assert not hw.faults and hw.rejected_frames == 0
        # the fake vehicle (the truth) drove the lane: wheels in their inter-row lanes
        tel = np.array([(0.0, *p) for p in poses])
        moving = tel[tel[:, 1] > 0.5]
        assert len(moving) > 100
        off = wheel_lane_offsets(moving, leg.potential, VehicleParams())  # type: ignore[arg-type]
        assert np.abs(off).max() < 0.03
        x, y, _ = fake.pose()
        assert x == pytest.approx(8.0, abs=0.15) and abs(y) < 0.03
        # the estimate from CAN and NMEA agrees with the truth
        ex, ey, _ = hw.pose()
        assert math.hypot(ex - x, ey - y) < 0.05
        # pitch from the NMEA tilt sentence (nose up on the climb), the radar from the bus
        assert hw.est.tilt is not None and hw.est.radar is not None
        assert math.degrees(hw.est.tilt[0]) == pytest.approx(slope_deg, abs=0.7)
        assert not hw.est.slip
        assert rt.loop.stats.summary()["ticks"] > 200
        # commands stop: the controllers' watchdog unpowers the motors
        rt.close()
        time.sleep(0.3)
        assert all(c is not None and c.enable for c in fake.commands)
        assert fake.t - max(fake._cmd_t) > cf.WATCHDOG_S
        assert all(st & cf.STATUS_WATCHDOG and not st & cf.STATUS_ENABLED for st in fake.status)
    finally:
        rt.close()
        fake.close()
        agent_bus.shutdown()
        vehicle_bus.shutdown()


def test_nmea_over_a_network_adapter_is_read_whole_each_poll() -> None:
    """pyserial's socket:// says 1 byte waiting whatever has arrived: one poll must still
    take every complete sentence (a reader a byte per tick behind is a vehicle blind)."""
    import socket

    srv = socket.create_server(("127.0.0.1", 0))
    port = serial.serial_for_url(f"socket://127.0.0.1:{srv.getsockname()[1]}", timeout=0)
    conn, _ = srv.accept()
    text = "".join(sentences(PROJ, x=float(k), y=2.0, theta=0.1) for k in range(100))
    conn.sendall(text.encode())
    r = NmeaReader(port, PROJ)
    time.sleep(0.3)  # all of it has arrived
    taken = r.poll(0.0)
    assert len(taken) == 300 and r.state.x == pytest.approx(99.0, abs=0.01)
    port.close()
    conn.close()
    srv.close()


def test_silent_wheels_are_a_fault_while_the_loop_listens_and_clear_when_they_report() -> None:
    """Propulsion off while a wheel is silent; a gap of the loop's own (its computer busy,
    the wheels' frames late with it) is no silence of theirs; the wheels back, it drives."""
    channel = f"agbot-{uuid.uuid4().hex[:8]}"
    wheels = can.Bus(channel=channel, interface="virtual")
    agent_bus = can.Bus(channel=channel, interface="virtual")
    now = [0.0]
    nmea = NmeaReader(serial.serial_for_url("loop://", timeout=0), PROJ)
    start = Pose2D(x=0.0, y=0.0, theta=0.0)
    hw = CanPlatform(_lane_leg(), bus=agent_bus, nmea=nmea, start=start, clock=lambda: now[0])

    def tick(at: float, *, report: bool) -> None:
        now[0] = at
        for i in range(4 if report else 0):
            data = cf.encode_feedback(cf.WheelFeedback(0.0, 0.0, 0.0, 0, 1))
            wheels.send(
                can.Message(arbitration_id=cf.FB_BASE + i + 1, data=data, is_extended_id=False)
            )
        hw.tick()

    try:
        for k in range(10):
            tick(0.02 * k, report=True)
        assert not hw.faults
        tick(0.9, report=False)  # the loop itself away for 0.7 s, the wheels with it
        assert not hw.faults
        tick(1.0, report=False)
        assert not hw.faults
        tick(1.12, report=False)  # 0.22 s of silence while it listened
        assert hw.faults == ["no feedback from wheel(s) [1, 2, 3, 4]"]
        tick(2.0, report=False)  # a gap of the loop's own clears nothing
        assert hw.faults
        tick(2.02, report=True)
        assert not hw.faults
    finally:
        agent_bus.shutdown()
        wheels.shutdown()

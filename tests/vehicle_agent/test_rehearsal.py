"""Mission rehearsal (vehicle_agent/sim/rehearsal.py): legs that cannot be driven are failed
with their reason; the energy is the motor model's; the segments cut where the vehicle
stops; a mission rehearsed on two workers agrees with one."""

from __future__ import annotations

import itertools
import math
import os
from functools import cache

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st
from shapely.geometry import box

from planner.field import local_polygon
from planner.mission import Plan, plan_mission
from protocol.geometry import wrap_angle
from protocol.mission import AtRest, Mission
from protocol.plan import CropSpec, SamplingSpec
from protocol.potentials import LinePotential, PointPotential
from protocol.vehicle import VehicleParams
from vehicle_agent import accel
from vehicle_agent.control.potentials import leg_end
from vehicle_agent.model.energy import propulsion_power_w
from vehicle_agent.platforms.sim import SimPlatform, world_for
from vehicle_agent.sim.rehearsal import (
    RehearsalConfig,
    _LaneStats,
    _runs,
    _SegmentDriver,
    planned_start,
    rehearse,
    segments,
    top_speed,
)
from vehicle_agent.sim.simulator import PATH_COLUMNS


@cache
def _plan() -> Plan:
    return plan_mission(
        local_polygon([(0, 0), (40, 0), (40, 30), (0, 30)]),
        CropSpec(row_spacing=0.5, sowing_direction_deg=0.0, headland_m=4.0),
        sampling=SamplingSpec(spacing_m=10.0, every_lanes=5),
    )


def _first(k: int) -> Mission:
    m = _plan().mission
    return m.model_copy(update={"legs": m.legs[:k]})


def test_a_point_inside_a_hole_fails_its_leg_with_the_reason() -> None:
    m = _first(2)
    target = m.legs[0].potential
    assert isinstance(target, PointPotential)
    hole = box(target.target.x - 1, target.target.y - 1, target.target.x + 1, target.target.y + 1)
    r = rehearse(m, RehearsalConfig(row_spacing=0.5, keep_out=(hole,)))
    assert not r.legs[0].converged and "keep-out" in (r.legs[0].reason or "")
    assert r.summary()["legs_failed"][0]["seq"] == 0
    # the lane that begins at that point begins in the hole too
    assert [f["seq"] for f in r.summary()["legs_failed"]] == [0, 1]


def test_a_speed_above_the_vehicles_limit_fails_with_the_reason() -> None:
    m = _first(3)
    fast = m.legs[2].model_copy(
        update={"controller": m.legs[2].controller.model_copy(update={"v_ref": 3.0})}
    )
    m = m.model_copy(update={"legs": [*m.legs[:2], fast]})
    r = rehearse(m, RehearsalConfig(row_spacing=0.5))
    assert [leg.converged for leg in r.legs] == [True, True, False]
    reason = r.legs[2].reason or ""
    assert "speed above the vehicle's limit" in reason and "v_ref 3 m/s" in reason
    assert r.summary()["samples_reached"] == r.summary()["samples_total"] - 1


def test_a_slope_beyond_the_motors_torque_fails_the_leg_up_it() -> None:
    m = _first(2)
    lane = m.legs[1].potential
    assert isinstance(lane, LinePotential)
    cfg = RehearsalConfig(row_spacing=0.5, slope_deg=30.0, downhill_heading=lane.heading + math.pi)
    r = rehearse(m, cfg)
    assert not r.legs[1].converged
    assert "the motors push at most" in (r.legs[1].reason or ""), r.legs[1].reason
    p = VehicleParams()
    assert top_speed(p, slope_deg=30.0) == 0.0 < top_speed(p, slope_deg=0.0)


def test_legs_driven_well_converge_and_the_figures_are_sane() -> None:
    m = _first(6)
    r = rehearse(m, RehearsalConfig(row_spacing=0.5))
    s = r.summary()
    assert s["legs_failed"] == [] and s["legs"] == 6
    assert s["samples_reached"] == s["samples_total"] == sum(len(leg.actions) for leg in m.legs)
    # the legs follow one another on one clock
    for a, b in itertools.pairwise(r.legs):
        assert a.start_s < a.end_s <= b.start_s + 1e-9
    assert s["lane_error_rms_m"] < 0.05 and s["wheel_crossings"] >= 0
    # at least the always-on load over the time, at most the motors at full power
    p = VehicleParams()
    hotel_wh = p.hotel_power_w * s["duration_s"] / 3600
    full_wh = 4 * p.voltage_max**2 / p.propulsion_motor.r_a * s["duration_s"] / 3600
    assert hotel_wh < s["energy_wh"] < hotel_wh + full_wh


def test_segments_cut_at_stops_cover_every_leg_once() -> None:
    m = _plan().mission
    for parts in (1, 2, 3, 8):
        segs = segments(m, parts=parts)
        assert [k for seg in segs for k in seg] == list(range(len(m.legs)))
        for seg in segs[1:]:
            assert planned_start(m, seg.start) is not None
            # a few parts find a stop (a turn's) near each cut; many may not
            assert parts > 3 or isinstance(m.legs[seg.start - 1].done_when, AtRest)


@cache
def _every_lane() -> Mission:
    """Every lane sampled every 5 m: the lanes are driven in turn forwards and backwards and
    their legs end on the move (no stop to cut at)."""
    return plan_mission(
        local_polygon([(0, 0), (16, 0), (16, 22), (0, 22)]),
        CropSpec(row_spacing=0.5, sowing_direction_deg=10.0, headland_m=4.0),
        sampling=SamplingSpec(spacing_m=5.0, every_lanes=1),
    ).mission


def test_a_leg_starts_facing_as_the_vehicle_drove_the_leg_before() -> None:
    # the chain's true heading at each leg's end against the planned start of the next
    m = _every_lane()
    cfg = RehearsalConfig(row_spacing=0.5)
    first = planned_start(m, 0)
    assert first is not None
    driver = _SegmentDriver(m, range(len(m.legs)), cfg, first)
    backwards = 0
    for leg in m.legs[:-1]:
        _, ended = driver._leg(leg)
        assert ended
        s = driver.platform.sim.state
        start = planned_start(m, leg.seq + 1, cfg.params)
        assert start is not None
        assert math.dist((s.x, s.y), (start.x, start.y)) < 0.5  # within its tolerances
        assert abs(math.degrees(wrap_angle(s.theta - start.theta))) < 10.0, leg.seq
        end = leg_end(leg.potential)
        assert end is not None
        backwards += abs(wrap_angle(start.theta - end[2])) > 3.0
    assert backwards >= 5  # lanes driven backwards: their starts face back along them


@pytest.mark.slow
@pytest.mark.parametrize("which", ["stops", "every lane"])
def test_two_workers_agree_with_one(which: str) -> None:
    m = _plan().mission if which == "stops" else _every_lane()
    one = rehearse(m, RehearsalConfig(row_spacing=0.5), workers=1).summary()
    two = rehearse(m, RehearsalConfig(row_spacing=0.5), workers=2).summary()
    assert two["legs_failed"] == one["legs_failed"] == []
    assert two["samples_reached"] == one["samples_reached"]
    assert abs(two["duration_s"] / one["duration_s"] - 1) < 0.03
    assert abs(two["energy_wh"] / one["energy_wh"] - 1) < 0.05
    # a segment begun facing the wrong way along a lane spun round on the crop: 1 m RMS (the
    # cuts' own effect is tens of %: a segment begins on its line, the chain from a turn)
    assert 0.5 < two["lane_error_rms_m"] / one["lane_error_rms_m"] < 1.5
    assert two["wheel_crossings"] == one["wheel_crossings"] == 0


COMPILED = all(accel.is_compiled(accel.load(name)) for name in accel.MODULES)


@pytest.mark.skipif(
    not COMPILED and os.environ.get("AGBOT_REQUIRE_ACCEL") != "1", reason="not compiled"
)
def test_the_compiled_chain_drives_the_legs_as_the_pure_python_one() -> None:
    """The rehearsal's chain (sensors, row camera, EKF, autopilot, plant, energy) compiled
    gives the telemetry, the energy and the leg figures of the pure-Python modules."""
    assert COMPILED, "make builds the compiled modules: they should be here and fresh"
    m = _first(3)
    start = planned_start(m, 0)
    assert start is not None
    runs = []
    for compiled in (False, True):
        world = world_for(m.legs, row_spacing=0.5, track=VehicleParams().track)
        pf = SimPlatform(m.legs[0], start=start, world=world, accelerated=compiled)
        assert pf.sim.implementation == ("compiled" if compiled else "python")
        ends = [pf.drive_leg(leg, budget_s=120.0) for leg in m.legs]
        runs.append((np.array(pf.sim.tel), np.array(pf.sim.diag), pf.energy_j, ends))
    (tel_a, diag_a, e_a, ends_a), (tel_b, diag_b, e_b, ends_b) = runs
    assert None not in ends_a and ends_a == ends_b and len(tel_a) > 1000
    np.testing.assert_allclose(tel_a, tel_b, rtol=0, atol=1e-9)
    np.testing.assert_allclose(diag_a, diag_b, rtol=0, atol=1e-9)
    assert e_b == pytest.approx(e_a, rel=1e-12)
    pure = rehearse(m, RehearsalConfig(row_spacing=0.5, accelerated=False))
    fast = rehearse(m, RehearsalConfig(row_spacing=0.5))
    assert (pure.implementation, fast.implementation) == ("python", "compiled")
    for a, b in zip(pure.legs, fast.legs, strict=True):
        assert (a.seq, a.converged, a.reason) == (b.seq, b.converged, b.reason)
        assert b.end_s == pytest.approx(a.end_s, abs=1e-9)
        assert b.energy_wh == pytest.approx(a.energy_wh, rel=1e-12)
    np.testing.assert_allclose(pure.path, fast.path, rtol=0, atol=1e-9)


def test_the_path_record_keeps_the_full_records_pose_speed_and_energy() -> None:
    """The rehearsal's slim recording (`record="path"`) logs the full one's first columns,
    tick for tick (`Simulation.path()` in either), and the same energy; no diagnostics."""
    m = _first(2)
    start = planned_start(m, 0)
    assert start is not None
    runs = []
    for record in ("full", "path"):
        world = world_for(m.legs, row_spacing=0.5, track=VehicleParams().track)
        pf = SimPlatform(m.legs[0], start=start, world=world, record=record)
        ends = [pf.drive_leg(leg, budget_s=120.0) for leg in m.legs]
        sim = pf.sim
        runs.append((np.array(sim.tel), sim.path(), len(sim.diag), pf.energy_j, ends))
    (full, full_path, n_diag, e_full, ends_full), (empty, path, n_none, e_path, ends_path) = runs
    assert None not in ends_full and ends_full == ends_path and len(full) > 500
    assert path.shape == (len(full), len(PATH_COLUMNS))
    assert (n_diag, n_none, len(empty)) == (len(full), 0, 0)
    assert np.array_equal(full[:, : len(PATH_COLUMNS)], path) and np.array_equal(full_path, path)
    assert e_path == e_full > 0.0


@given(
    v=st.floats(-5.0, 5.0),
    w=st.floats(-20.0, 20.0),
)
def test_a_motor_draws_the_armature_current_times_the_voltage(v: float, w: float) -> None:
    """P = V (V - K_e phidot) / R_a (5.10, 7.8), never below zero (no regeneration)."""
    p = VehicleParams()
    m = p.propulsion_motor
    one = propulsion_power_w([v, 0, 0, 0], [w, 0, 0, 0], p)
    assert one == pytest.approx(max(v * (v - m.k_t * w) / m.r_a, 0.0))
    # the torque D1 V - (D2 - b') phidot times phidot is the mechanical part: the power is
    # at least that whenever the motor drives
    torque = v * m.k_t / m.r_a - m.k_t**2 / m.r_a * w
    if torque * w > 0:
        assert one >= torque * w - 1e-9


def test_the_simulated_telemetry_reports_the_batterys_charge() -> None:
    """The state of charge falls from full by what the rehearsal counts as energy."""
    m = _first(2)
    p = VehicleParams(battery_wh=50.0)
    start = planned_start(m, 0)
    assert start is not None
    pf = SimPlatform(m.legs[0], start=start, world=world_for(m.legs, row_spacing=0.5,
                     track=p.track), params=p)  # fmt: skip
    assert pf.state_of_charge == 1.0
    for leg in m.legs:
        assert pf.drive_leg(leg, budget_s=120.0) is not None
    tel = pf.telemetry()
    used_wh = pf.energy_j / 3600.0
    assert tel.battery is not None and 0.0 < tel.battery < 1.0
    assert tel.battery == pytest.approx(1.0 - used_wh / 50.0)
    msg = tel.message(t=pf.time, mission_id=None, seq=1, mode="running", errors=[])
    assert msg.battery == tel.battery
    # the rehearsal's figure is the platform's meter
    r = rehearse(m, RehearsalConfig(row_spacing=0.5, params=p))
    assert sum(leg.energy_wh for leg in r.legs) == pytest.approx(used_wh, rel=0.02)


@given(st.lists(st.booleans(), max_size=60))
def test_the_damage_runs_are_exactly_the_true_stretches(mask: list[bool]) -> None:
    runs = list(_runs(np.array(mask, dtype=bool)))
    covered = [i for a, b in runs for i in range(a, b)]
    assert covered == [i for i, m in enumerate(mask) if m]
    # maximal: a run neither touches another nor is followed by a True
    for (_, b), (a2, _) in itertools.pairwise(runs):
        assert a2 > b
    for _, b in runs:
        assert b == len(mask) or not mask[b]


@given(st.lists(st.floats(-0.3, 0.3), min_size=1, max_size=200))
def test_the_lane_statistics_are_those_of_the_offsets(values: list[float]) -> None:
    """RMS exactly, p95 to within a histogram bin, whatever the legs' split."""
    a = np.array(values)
    whole, halves = _LaneStats(), _LaneStats()
    whole.add(a)
    one, two = _LaneStats(), _LaneStats()
    one.add(a[: len(a) // 2])
    two.add(a[len(a) // 2 :])
    halves.merge(one)
    halves.merge(two)
    for s in (whole, halves):
        assert s.rms == pytest.approx(float(np.sqrt(np.mean(a * a))), abs=1e-12)
        ranked = np.sort(np.abs(a))
        k = int(np.ceil(0.95 * len(a))) - 1  # the smallest value with 95 % at or below it
        assert abs(s.p95 - ranked[max(k, 0)]) <= 2e-4

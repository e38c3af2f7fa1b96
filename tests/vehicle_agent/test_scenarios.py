"""Closed-loop behaviour the thesis reports (chapters 7 and 8), on the shipped scenarios."""

import json
import math
from pathlib import Path

import numpy as np
import pytest

from vehicle_agent.sim.analysis import arc_errors, lane_offsets, recovery_time, summarize
from vehicle_agent.sim.scenario import Scenario
from vehicle_agent.sim.simulator import run_scenario

SCENARIOS = Path(__file__).resolve().parents[2] / "vehicle_agent" / "sim" / "scenarios"


def load(name, **changes):
    data = json.loads((SCENARIOS / name).read_text())
    data.update(changes)
    return Scenario.model_validate(data)


def target_error(res, x, y, theta=None):
    row = res.telemetry[-1]
    e = math.hypot(row[1] - x, row[2] - y)
    if theta is None:
        return e
    return e, abs(math.remainder(row[3] - theta, 2 * math.pi))


def test_fig_7_3_point_stabilisation_converges():
    res = run_scenario(load("fig7_3_point.json"))
    t = res.column("t")
    e = np.hypot(res.column("x") - 10, res.column("y") + 10)
    assert e[0] == pytest.approx(math.hypot(10, 10))
    reached = t[np.argmax(e < 0.1)]
    assert 25 < reached < 40  # control.md's reference run: within 0.1 m at about 32 s
    assert np.all(np.diff(e[t > 20]) <= 1e-3)  # no overshoot once close


def test_fig_7_4_a_slope_stops_it_short():
    res = run_scenario(load("fig7_4_point_slope.json"))
    assert 1.0 < target_error(res, 10, -10) < 3.0  # about 2 m short (thesis: "a few meters")
    assert abs(res.final_state.p1) < 0.05  # it has stopped


@pytest.mark.parametrize("sensors", ["ideal", "realistic"])
def test_the_gravity_feed_forward_closes_the_slope_gap_without_integral_action(sensors):
    """Fig. 7.4's slope with the tilt sensor's pitch and roll fed forward (no integral
    action): it reaches the target. With the realistic 1 degree tilt noise, low-passed, the
    residual pull leaves a few centimetres at most."""
    data = json.loads((SCENARIOS / "fig7_4_point_slope.json").read_text())
    data["legs"][0]["gravity_compensation"] = 1.0
    data.update(sensors=sensors, duration_s=80)
    res = run_scenario(Scenario.model_validate(data))
    assert target_error(res, 10, -10) < (0.01 if sensors == "ideal" else 0.06)


def test_fig_7_5_integral_action_closes_the_gap():
    res = run_scenario(load("fig7_5_point_slope_integral.json"))
    assert target_error(res, 10, -10) < 0.05


def test_static_friction_stalls_the_pure_point_potential_and_the_default_leg_reaches_it():
    pure = run_scenario(load("fig7_3_point.json", static_friction=True, duration_s=60))
    assert target_error(pure, 10, -10) > 0.5  # 4 x 11.6 N m / 0.23 m = 200 N beats the pull
    default = Scenario.model_validate(
        {
            "duration_s": 90,
            "sensors": "realistic",
            "static_friction": True,
            "seed": 3,
            "disturbances": {"slope_deg": 5, "downhill_heading": 2.4},
            "legs": [{"type": "point", "target": {"x": 10, "y": -10, "theta": math.pi}}],
        }
    )
    res = run_scenario(default)
    e, eh = target_error(res, 10, -10, math.pi)
    assert e < 0.02 and math.degrees(eh) < 0.5


def test_fig_8_7_line_adaptive_damping_holds_the_speed_and_recovers_from_the_anchor():
    res = run_scenario(load("fig8_7_line_adaptive_damping.json", duration_s=40))
    t, v = res.column("t"), res.column("v")
    steady = (t > 10) & (t < 17)
    assert abs(v[steady].mean() - 1.0) < 0.02
    after = t > 30
    assert abs(v[after].mean() - 1.0) < 0.02  # back at v_ref with the 235 N anchor
    off = lane_offsets(res, res.legs[0].potential, t > 8)
    assert np.sqrt(np.mean(off**2)) < 0.02  # wheels within about 2 cm of their lanes
    assert recovery_time(t, v, 1.0, 17.0) is not None


def test_fig_8_4_constant_damping_slows_under_the_anchor():
    res = run_scenario(load("fig8_4_line_constant_damping.json"))
    t, v = res.column("t"), res.column("v")
    before = v[(t > 8) & (t < 13)].mean()
    after = v[t > 20].mean()
    assert after < before - 0.02  # no speed control: the anchor costs speed
    assert np.all(res.column("kd") == 7.0)


def test_fig_7_11_circle_is_tracked():
    res = run_scenario(load("fig7_11_circle.json"))
    pot = res.legs[0].potential.model_copy(update={"start_angle": 0.0})
    er, _ = arc_errors(res, pot, res.column("t") > 4)
    assert np.abs(er).max() < 0.05


def test_fig_8_10_circle_heading_form_is_tracked():
    res = run_scenario(load("fig8_10_circle_heading_form.json"))
    s = summarize(res)
    assert s["legs"][0]["radial_error_m"]["rms"] < 0.05


def test_four_rows_demo_completes_every_leg_in_order():
    res = run_scenario(load("fig7_17_four_rows.json"))
    s = summarize(res)
    assert s["all_legs_completed"]
    legs = res.column("leg")
    # no way-point skipped or repeated: the leg index only ever steps up by one
    assert set(np.diff(legs)) <= {0.0, 1.0}
    assert legs[0] == 0 and legs[-1] == len(res.legs) - 1
    rows = [leg for leg in s["legs"] if leg["type"] == "line"]
    assert all(leg["lane_offset_all_m"]["p95"] < 0.05 for leg in rows)


def test_runs_are_deterministic_given_the_seed():
    a = run_scenario(load("fig8_7_line_adaptive_damping.json", duration_s=5))
    b = run_scenario(load("fig8_7_line_adaptive_damping.json", duration_s=5))
    c = run_scenario(load("fig8_7_line_adaptive_damping.json", duration_s=5, seed=99))
    np.testing.assert_array_equal(a.telemetry, b.telemetry)
    assert not np.array_equal(a.telemetry, c.telemetry)


def test_gps_outage_leaves_the_estimate_on_odometry():
    sc = load(
        "fig8_7_line_adaptive_damping.json",
        duration_s=20,
        disturbances={"gps_outages": [[5.0, 15.0]]},
    )
    res = run_scenario(sc)
    err = np.hypot(res.column("x") - res.column("x_est"), res.column("y") - res.column("y_est"))
    assert np.all(np.isfinite(err))
    assert err.max() < 0.1

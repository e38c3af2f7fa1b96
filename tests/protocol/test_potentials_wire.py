"""The potential specs are the mission protocol's JSON: they must round-trip exactly."""

import math

import pytest
from hypothesis import given
from hypothesis import strategies as st
from pydantic import ValidationError

from protocol import (
    ArcPotential,
    ControllerSettings,
    LinePotential,
    Point2D,
    PointPotential,
    Pose2D,
    SumPotential,
    VehicleParams,
    potential_adapter,
)

finite = st.floats(-1e4, 1e4, allow_nan=False)
pos = st.floats(0.01, 1e4, allow_nan=False)


@st.composite
def specs(draw, depth=0):
    kind = draw(st.sampled_from(["point", "line", "arc"] + (["sum"] if depth < 2 else [])))
    if kind == "point":
        return PointPotential(
            target=Pose2D(x=draw(finite), y=draw(finite), theta=draw(finite)),
            kp=(draw(pos), draw(pos), draw(pos)),
            max_pull=draw(st.none() | pos),
        )
    if kind == "line":
        return LinePotential(
            origin=Point2D(x=draw(finite), y=draw(finite)),
            heading=draw(finite),
            length=draw(pos),
            kc=draw(pos),
            ka=draw(pos),
            stop_at_end=draw(st.booleans()),
        )
    if kind == "arc":
        return ArcPotential(
            center=Point2D(x=draw(finite), y=draw(finite)),
            radius=draw(pos),
            clockwise=draw(st.booleans()),
            sweep=draw(st.floats(0.1, 6.0)),
            form=draw(st.sampled_from(["inter_row", "heading"])),
            start_angle=draw(st.none() | finite),
            curvature_feedforward=draw(st.booleans()),
        )
    return SumPotential(terms=draw(st.lists(specs(depth=depth + 1), min_size=1, max_size=3)))


@given(specs())
def test_potential_specs_round_trip_through_json(spec):
    text = potential_adapter.dump_json(spec)
    back = potential_adapter.validate_json(text)
    assert back == spec
    assert potential_adapter.dump_json(back) == text


def test_arc_form_sets_the_thesis_gains():
    assert ArcPotential(center=Point2D(x=0, y=0), radius=5, form="inter_row").kc_value == 320.0
    assert ArcPotential(center=Point2D(x=0, y=0), radius=5, form="heading").kc_value == 1280.0


def test_bad_specs_name_the_field():
    with pytest.raises(ValidationError) as e:
        potential_adapter.validate_python(
            {"type": "line", "origin": {"x": 0, "y": 0}, "heading": 0, "length": -1}
        )
    assert "length" in str(e.value)
    with pytest.raises(ValidationError) as e:
        potential_adapter.validate_python({"type": "point", "target": {"x": math.nan, "y": 0}})
    assert "target.x" in str(e.value)
    with pytest.raises(ValidationError):
        potential_adapter.validate_python({"type": "spiral"})


def test_controller_settings_validate_bounds():
    with pytest.raises(ValidationError):
        ControllerSettings(kd=0.0)
    with pytest.raises(ValidationError):
        ControllerSettings(kd_min=10.0, kd_max=5.0)
    assert (
        ControllerSettings.model_validate_json(
            ControllerSettings(v_ref=1.0).model_dump_json()
        ).v_ref
        == 1.0
    )


def test_vehicle_params_defaults_are_the_thesis_tables():
    p = VehicleParams()
    assert (p.m_f, p.j_f, p.m_w, p.j_w_phi, p.r_w) == (187.0, 95.0, 10.0, 0.5, 0.23)  # table 5.1
    assert (p.d1, p.d2, p.tau_s0) == (18.2, 6.5, 11.6)  # table 5.2
    # D1 = K_t / R_a of the propulsion motor (table 2.10)
    assert p.propulsion_motor.k_t / p.propulsion_motor.r_a == pytest.approx(p.d1, rel=2e-3)
    for i, w in enumerate(p.wheels):
        assert w.kappa == pytest.approx(math.sqrt(0.5))
        assert w.gamma == pytest.approx(math.pi / 4 + i * math.pi / 2)
    assert p.track == pytest.approx(1.0) and p.wheelbase == pytest.approx(1.0)


def test_vehicle_params_load_from_toml_and_json(tmp_path):
    (tmp_path / "v.toml").write_text("m_f = 200.0\nvoltage_max = 5.0\n")
    p = VehicleParams.from_file(tmp_path / "v.toml")
    assert p.m_f == 200.0 and p.voltage_max == 5.0 and p.d1 == 18.2
    (tmp_path / "v.json").write_text(
        '{"wheels": [{"kappa": 1, "gamma": 0.5}, {"kappa": 1, "gamma": 2.6},'
        ' {"kappa": 1, "gamma": 3.7}, {"kappa": 1, "gamma": 5.8}]}'
    )
    q = VehicleParams.from_file(tmp_path / "v.json")
    assert q.wheels[0].gamma == 0.5
    (tmp_path / "bad.toml").write_text("m_f = -1\n")
    with pytest.raises(ValidationError, match="m_f"):
        VehicleParams.from_file(tmp_path / "bad.toml")
    with pytest.raises(ValueError, match=r"toml or \.json"):
        VehicleParams.from_file(tmp_path / "v.yaml")

"""Telemetry on the farmer's map: the event stream adds WGS84 `lon`, `lat` and a heading from
true north to the vehicle's local-frame pose; checked against pyproj's own geodesy."""

from __future__ import annotations

import math

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from pyproj import Geod

from geo import Projector
from protocol.messages import Telemetry
from server.api.routes.events import _on_map


def _tel(x: float, y: float, theta: float) -> Telemetry:
    return Telemetry(
        t=1.0, mode="running", x=x, y=y, theta=theta, speed=1.0, beta=(0.0,) * 4,
        phidot=(0.0,) * 4, torque=(0.0,) * 4, kd=20.0, p_i=0.0, gps_ok=True, position_sigma=0.01,
    )  # fmt: skip


@settings(max_examples=60, deadline=None)
@given(
    lon=st.floats(-179, 179),
    lat=st.floats(-70, 70),
    x=st.floats(-500, 500),
    y=st.floats(-500, 500),
    theta=st.floats(-math.pi, math.pi),
)
def test_position_and_heading_are_the_vehicles_on_the_earth(
    lon: float, lat: float, x: float, y: float, theta: float
) -> None:
    proj = Projector.for_point(lon, lat)
    d = _on_map(_tel(x, y, theta), proj)
    # the position maps back to the local frame to a millimetre
    assert proj.point_to_local(d["lon"], d["lat"]) == pytest.approx((x, y), abs=1e-3)
    # the heading is the geodesic azimuth of a metre driven on it (UTM's grid convergence
    # included: grid east is not true east away from the zone's central meridian)
    lon2, lat2 = proj.point_to_wgs84(x + math.cos(theta), y + math.sin(theta))
    az = Geod(ellps="WGS84").inv(d["lon"], d["lat"], lon2, lat2)[0] % 360.0
    diff = (d["heading_deg"] - az + 180.0) % 360.0 - 180.0
    assert abs(diff) < 0.05
    assert 0.0 <= d["heading_deg"] < 360.0


def test_east_is_90_and_north_0_on_the_central_meridian() -> None:
    proj = Projector.for_point(3.0, 52.0)  # UTM 31N's central meridian: no convergence
    assert _on_map(_tel(0, 0, 0.0), proj)["heading_deg"] == pytest.approx(90.0, abs=0.01)
    north = _on_map(_tel(0, 0, math.pi / 2), proj)["heading_deg"]
    assert min(north, 360 - north) == pytest.approx(0.0, abs=0.01)
    assert "lon" not in _on_map(_tel(0, 0, 0.0), None)  # no frame, no map position

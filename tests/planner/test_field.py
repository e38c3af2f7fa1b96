"""The field model and its validation: a WGS84 boundary projected to the local frame, holes cut
out, and each problem a FieldError that says which input it is about."""

from __future__ import annotations

import pytest
import shapely
from hypothesis import given, settings
from hypothesis import strategies as st
from shapely.geometry import MultiPolygon, Polygon
from shapely.geometry.base import BaseGeometry

from planner import FieldError, Hole, build_field, local_polygon
from planner.field import local_field
from tests.helpers.taskdata import zones

Z = zones()
BORDER = Z["border"]


def test_a_field_is_its_boundary_in_metres_around_its_centroid() -> None:
    fld = build_field(BORDER, name="border")
    assert fld.name == "border"
    assert fld.boundary.centroid.distance(shapely.Point(0, 0)) < 1.0
    assert fld.area_m2 / 1e4 == pytest.approx(1.71, abs=0.02)
    assert fld.projector.to_local(BORDER).area == pytest.approx(fld.area_m2, rel=1e-9)


def test_holes_are_cut_out_and_a_bad_one_is_named_by_its_loc() -> None:
    pond = Hole("pond", Z["zone3"], ("holes", 0))
    fld = build_field(BORDER, holes=[pond])
    plain = build_field(BORDER)
    assert len(fld.boundary.interiors) == 1
    assert fld.area_m2 == pytest.approx(plain.area_m2 - plain.projector.to_local(Z["zone3"]).area)
    far = Hole("far", shapely.affinity.translate(Z["zone3"], xoff=0.1), ("holes", 1))
    with pytest.raises(FieldError, match="hole 'far' lies outside the boundary") as e:
        build_field(BORDER, holes=[pond, far])
    assert e.value.loc == ("holes", 1)
    bow = Polygon([(15.1451, 48.1247), (15.1460, 48.1255), (15.1460, 48.1247), (15.1451, 48.1255)])
    with pytest.raises(FieldError, match="hole 'bow' intersects itself") as e:
        build_field(BORDER, holes=[Hole("bow", bow, ("exclusions", 3))])
    assert e.value.loc == ("exclusions", 3)


def test_a_hole_that_cuts_the_field_in_two_is_named() -> None:
    minx, miny, maxx, maxy = BORDER.bounds
    mid = (miny + maxy) / 2
    band = shapely.box(minx - 0.01, mid - 0.00005, maxx + 0.01, mid + 0.00005)
    with pytest.raises(FieldError, match="the field boundary minus hole 'road' has 2 separate"):
        build_field(BORDER, holes=[Hole("road", band, ("holes", 0))])


@pytest.mark.parametrize(
    ("boundary", "message"),
    [
        (Polygon([(0, 0), (0.001, 0.001), (0.001, 0), (0, 0.001)]), "intersects itself"),
        (Polygon([(0, 0), (0.001, 0), (0.002, 0)]), "zero area (its corners lie on one line)"),
        (Polygon([(0, 0), (200, 0), (200, 1), (0, 1)]), "out of range for WGS84"),
        (shapely.box(0, 0, 1, 1), "over the limit of 1000 ha"),
        (MultiPolygon([shapely.box(0, 0, 0.001, 0.001), shapely.box(0.01, 0, 0.011, 0.001)]),
         "2 separate parts; plan each part as its own field"),
        (shapely.LineString([(0, 0), (0.001, 0)]), "must be a Polygon or MultiPolygon"),
    ],
)  # fmt: skip
def test_a_bad_boundary_is_the_field_as_a_whole(boundary: BaseGeometry, message: str) -> None:
    with pytest.raises(FieldError, match=message.replace("(", r"\(").replace(")", r"\)")) as e:
        build_field(boundary)
    assert e.value.loc == ()
    assert isinstance(e.value, ValueError)


def test_local_fields_check_their_holes_and_limit() -> None:
    square = shapely.box(0, 0, 100, 80)
    fld = local_field(square, holes=[Hole("holes[0]", shapely.box(40, 30, 60, 50), ("holes", 0))])
    assert fld.area_m2 == pytest.approx(8000 - 400)
    with pytest.raises(FieldError, match=r"the field is 0\.8 ha, over the limit of 0 ha"):
        local_field(square, max_area_m2=100.0)
    with pytest.raises(FieldError, match=r"zero area \(0\.5 m\^2\)"):
        local_polygon([(0, 0), (1, 0), (0, 1)])


@settings(max_examples=30, deadline=None)
@given(
    w=st.floats(20, 300),
    h=st.floats(20, 300),
    hx=st.floats(0.1, 0.8),
    hy=st.floats(0.1, 0.8),
    size=st.floats(0.05, 0.2),
)
def test_a_hole_anywhere_inside_takes_its_own_area(
    w: float, h: float, hx: float, hy: float, size: float
) -> None:
    hole = shapely.box(hx * w, hy * h, (hx + size) * w, (hy + size) * h)
    fld = local_field(shapely.box(0, 0, w, h), holes=[Hole("h", hole, ("holes", 0))])
    assert fld.area_m2 == pytest.approx(w * h - hole.area, rel=1e-9)
    assert len(fld.boundary.interiors) == 1 and fld.boundary.is_valid

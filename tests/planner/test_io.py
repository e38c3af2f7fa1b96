"""Fields from bytes: GeoJSON, WKT and TaskData (XML or zip), and the API's FieldInput; every
problem a FieldError in plain words (no command-line flags) whose `loc` names the argument at
fault."""

from __future__ import annotations

import io
import json
import zipfile
from typing import Any

import pytest
import shapely
from hypothesis import given, settings
from hypothesis import strategies as st
from shapely.geometry import MultiPolygon, Polygon, mapping

from planner import (
    FieldError,
    Hole,
    build_field,
    field_from_input,
    parse_field,
    plan_mission,
    read_field,
    to_geojson_geometry,
)
from protocol.plan import FieldInput
from tests.helpers.golden import FIELDS
from tests.helpers.plans import check_plan, crop
from tests.helpers.taskdata import pfd, taskdata, zones

Z = zones()
BORDER = Z["border"]
ZONES = (FIELDS / "at_isoxml_zones.geojson").read_bytes()


def _geojson(obj: Any) -> bytes:
    return json.dumps(obj).encode()


def _zip(xml: bytes) -> bytes:
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w") as zf:
        zf.writestr("TASKDATA/TASKDATA.XML", xml)
    return buf.getvalue()


def _collection(**polygons: Polygon) -> bytes:
    feats = [
        {"type": "Feature", "geometry": mapping(p), "properties": {"name": n}}
        for n, p in polygons.items()
    ]
    return _geojson({"type": "FeatureCollection", "features": feats})


FORMATS = {
    "geojson polygon": (_geojson(mapping(BORDER)), "border"),
    "geojson feature": (_geojson({"type": "Feature", "geometry": mapping(BORDER)}), "border"),
    "geojson multipolygon": (_geojson(mapping(MultiPolygon([BORDER]))), "border"),
    "geojson collection of one": (_collection(border=BORDER), "border"),
    "wkt": (BORDER.wkt.encode(), "border"),
    "taskdata xml": (taskdata(pfd("Schlag 1", BORDER)), "Schlag 1"),
    "taskdata zip": (_zip(taskdata(pfd("Schlag 1", BORDER))), "Schlag 1"),
}


@pytest.mark.parametrize("fmt", FORMATS)
def test_every_format_reads_from_bytes_as_the_same_field(fmt: str) -> None:
    data, name = FORMATS[fmt]
    fld = parse_field(data, source=f"uploads/border.{fmt.split(maxsplit=1)[0]}")
    want = build_field(BORDER, name="border")
    # TaskData keeps 9 decimals of a degree (0.1 mm)
    assert fld.area_m2 == pytest.approx(want.area_m2, rel=1e-6 if "taskdata" in fmt else 1e-12)
    assert fld.name == name  # the file's stem, or the partfield's name


def test_a_collection_picks_its_boundary_and_holes_by_name() -> None:
    fld = parse_field(ZONES, source="zones.geojson", feature="border", holes=["zone3"])
    want = build_field(BORDER, holes=[Hole("zone3", Z["zone3"], ("holes", 0))], name="border")
    assert fld.boundary.equals_exact(want.boundary, 0.0)
    assert fld.name == "border" and len(fld.boundary.interiors) == 1
    # a file is its bytes
    same = read_field(FIELDS / "at_isoxml_zones.geojson", feature="border", holes=["zone3"])
    assert same.boundary.equals_exact(fld.boundary, 0.0)


FAR = shapely.affinity.translate(Z["zone3"], xoff=0.1)
TWO_PARTFIELDS = taskdata(
    pfd("north", Z["zone0"], pid="PFD1"), pfd("south", Z["zone1"], pid="PFD2")
)
NAMES = "border, zone0, zone1, zone3"
BAD: list[tuple[bytes, dict[str, Any], tuple[str | int, ...], str]] = [
    (ZONES, {}, ("feature",), f"4 features; name the one that is the boundary ({NAMES})"),
    (ZONES, {"feature": "field"}, ("feature",), f"no feature named 'field' (there are: {NAMES})"),
    (ZONES, {"feature": "border", "holes": ["zone3", "pond"]}, ("holes", 1),
     "no feature named 'pond' to use as a hole"),
    (_collection(border=BORDER, far=FAR), {"feature": "border", "holes": ["far"]},
     ("holes", 0), "hole 'far' lies outside the boundary"),
    (BORDER.wkt.encode(), {"feature": "border"}, ("feature",),
     "picking the boundary or holes by name needs a GeoJSON FeatureCollection"),
    (_geojson(mapping(BORDER)), {"holes": ["zone3"]}, ("holes",), "needs a GeoJSON Feature"),
    (TWO_PARTFIELDS, {}, ("feature",), "2 partfields; pick one by name (north (PFD1), south"),
    (TWO_PARTFIELDS, {"feature": "east"}, ("feature",), "no partfield named 'east'"),
    (TWO_PARTFIELDS, {"holes": ["zone3"]}, ("holes",), "holes by name need GeoJSON"),
    (b"{not json", {}, (), "not valid JSON: line 1 column 2"),
    (b"\xff\xfe\x00", {}, (), "neither GeoJSON, WKT nor TaskData (not UTF-8 text)"),
    (b"POLYGON ((0 0, 1", {}, (), "neither GeoJSON nor valid WKT"),
    (_geojson({"type": "Polygon", "coordinates": "no"}), {}, (), "not a GeoJSON geometry"),
    (_geojson({"type": "Polygon", "coordinates": [[[0, 0], [0.001, 0.001], [0.001, 0],
                                                   [0, 0.001], [0, 0]]]}), {}, (),
     "intersects itself"),
]  # fmt: skip


@pytest.mark.parametrize(("data", "kw", "loc", "message"), BAD)
def test_bad_input_names_the_problem_and_where_it_is(
    data: bytes, kw: dict[str, Any], loc: tuple[str | int, ...], message: str
) -> None:
    with pytest.raises(FieldError) as e:
        parse_field(data, source="upload", **kw)
    assert message in str(e.value)
    assert e.value.loc == loc
    assert "--" not in str(e.value)  # no command line's flags: each front end words its own


def test_an_unreadable_file_is_a_field_error(tmp_path: Any) -> None:
    with pytest.raises(FieldError, match=r"nope\.wkt: cannot read") as e:
        read_field(tmp_path / "nope.wkt")
    assert e.value.loc == ()


def test_field_input_models_wgs84_and_local() -> None:

    sq = {"type": "Polygon", "coordinates": [[[0, 0], [100, 0], [100, 80], [0, 80], [0, 0]]]}
    hole = {"type": "Polygon", "coordinates": [[[40, 30], [60, 30], [60, 50], [40, 50], [40, 30]]]}
    fld = field_from_input(FieldInput(geometry=sq, crs="local", exclusions=[hole]))
    assert fld.area_m2 == pytest.approx(8000 - 400)
    check_plan(plan_mission(fld, crop(direction=90.0)))
    w = field_from_input(FieldInput(wkt=(FIELDS / "nl_field_188.wkt").read_text()))
    assert w.area_m2 / 1e4 == pytest.approx(0.81, abs=0.01)
    with pytest.raises(ValueError, match="exactly one of geometry and wkt"):
        FieldInput()
    far = {"type": "Polygon", "coordinates": [[[500, 500], [510, 500], [510, 510], [500, 500]]]}
    with pytest.raises(FieldError, match="outside the boundary"):
        field_from_input(FieldInput(geometry=sq, crs="local", holes=[far]))


SQ = {"type": "Polygon", "coordinates": [[[0, 0], [100, 0], [100, 80], [0, 80], [0, 0]]]}
INSIDE = {"type": "Polygon", "coordinates": [[[40, 30], [60, 30], [60, 50], [40, 50], [40, 30]]]}
OUTSIDE = {"type": "Polygon", "coordinates": [[[500, 500], [510, 500], [510, 510], [500, 500]]]}
# cuts the square in two
ACROSS = {"type": "Polygon", "coordinates": [[[-1, 39], [101, 39], [101, 41], [-1, 41], [-1, 39]]]}


@pytest.mark.parametrize(
    ("inp", "loc", "message"),
    [
        (FieldInput(geometry=SQ, crs="local", holes=[INSIDE, OUTSIDE]), ("holes", 1),
         "holes[1] lies outside the boundary"),
        (FieldInput(geometry=SQ, crs="local", exclusions=[OUTSIDE]), ("exclusions", 0),
         "exclusions[0] lies outside the boundary"),
        (FieldInput(geometry=SQ, crs="local", holes=[ACROSS]), ("holes", 0),
         "the field minus holes[0] has 2 separate parts"),
        (FieldInput(geometry=SQ, crs="local", holes=[{"type": "Polygon", "coordinates": "no"}]),
         ("holes", 0), "holes[0]: not a GeoJSON geometry"),
        (FieldInput(geometry={"type": "Point", "coordinates": [5.6, 51.9]}), (),
         "must be a Polygon or MultiPolygon, not a Point"),
        (FieldInput(wkt="POLYGON ((0 0, 1"), (), "wkt: not valid WKT"),
        (FieldInput(geometry=mapping(BORDER), holes=[mapping(FAR)]), ("holes", 0),
         "hole 'holes[0]' lies outside the boundary"),
    ],
)  # fmt: skip
def test_field_input_errors_name_the_hole_or_exclusion(
    inp: FieldInput, loc: tuple[str | int, ...], message: str
) -> None:
    with pytest.raises(FieldError) as e:
        field_from_input(inp)
    assert message in str(e.value) and e.value.loc == loc


@settings(max_examples=25, deadline=None)
@given(
    lon=st.floats(-170, 170),
    lat=st.floats(-70, 70),
    w=st.floats(20, 500),
    h=st.floats(20, 500),
)
def test_a_field_written_as_geojson_reads_back_as_itself(
    lon: float, lat: float, w: float, h: float
) -> None:
    outer = shapely.box(lon, lat, lon + w / 70_000, lat + h / 111_000)
    fld = build_field(outer)
    back = parse_field(_geojson(to_geojson_geometry(fld.boundary, fld.projector)), source="b")
    # a round trip through WGS84 and a fresh projection: the same to well under a millimetre
    assert back.area_m2 == pytest.approx(fld.area_m2, rel=1e-9)
    wkt = parse_field(outer.wkt.encode(), source="w")  # 16 digits: the same to a micrometre
    assert wkt.boundary.equals_exact(fld.boundary, 1e-6)

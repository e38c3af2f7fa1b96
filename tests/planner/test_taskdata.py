"""Fields from ISO 11783-10 TaskData: partfield boundaries with inner rings, obstacles as holes,
AB lines, external partfield files in a zip, our own weed-map export read back, and bad files
refused with the reason (never an exception other than FieldError)."""

from __future__ import annotations

import io
import zipfile
from pathlib import Path
from xml.etree.ElementTree import Element, SubElement, tostring

import pytest
import shapely
from hypothesis import given, settings
from hypothesis import strategies as st
from shapely.geometry import Polygon

from agbot.cli import main
from planner import FieldError, build_field, read_field
from planner.taskdata import is_taskdata, read_taskdata, taskdata_field
from tests.helpers.golden import FIELDS
from tests.helpers.taskdata import pfd, taskdata, zones


def test_a_partfield_with_an_inner_ring_and_an_ab_line_is_the_field_minus_the_ring() -> None:
    z = zones()
    border, zone3 = z["border"], z["zone3"]
    with_ring = Polygon(border.exterior.coords, [zone3.exterior.coords])
    a, b = border.exterior.coords[0], border.exterior.coords[1]
    data = taskdata(pfd("Schlag 1", with_ring, ab=(a, b)))
    assert is_taskdata(data)
    fld, part = taskdata_field(data)
    expected = read_field(FIELDS / "at_isoxml_zones.geojson", feature="border", holes=["zone3"])
    assert part.name == "Schlag 1" and fld.name == "Schlag 1"
    assert len(fld.boundary.interiors) == len(expected.boundary.interiors) == 1
    assert fld.area_m2 == pytest.approx(expected.area_m2, rel=1e-6)
    ((label, line),) = part.ab_lines
    assert label == "sowing AB"
    assert (line.lon_a, line.lat_a, line.lon_b, line.lat_b) == pytest.approx((*a, *b), abs=1e-9)


def test_obstacles_are_holes_and_other_polygons_are_not() -> None:
    z = zones()
    border = z["border"]
    pylon = border.centroid.buffer(0.0001)  # about 10 m across
    fld, part = taskdata_field(taskdata(pfd("f", border, obstacles=(pylon,))))
    plain = build_field(border)
    assert [n for n, _ in part.obstacles] == ["pylon 0"]
    assert len(fld.boundary.interiors) == 1
    hole = plain.projector.to_local(pylon).area
    assert fld.area_m2 == pytest.approx(plain.area_m2 - hole, rel=1e-4)


def test_a_zip_with_external_partfield_files_picks_the_one_named() -> None:
    z = zones()
    root = Element("ISO11783_TaskData", VersionMajor="4", VersionMinor="2")
    SubElement(root, "XFR", A="PFD00001", B="1")
    xfc = Element("XFC")
    xfc.append(pfd("north", z["zone0"], pid="PFD1"))
    xfc.append(pfd("south", z["zone1"], pid="PFD2"))
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w") as zf:
        zf.writestr("TASKDATA/TASKDATA.XML", tostring(root))
        zf.writestr("TASKDATA/PFD00001.XML", tostring(xfc))
        zf.writestr("TASKDATA/GRD00001.BIN", b"\0" * 16)
    data = buf.getvalue()
    assert [p.name for p in read_taskdata(data)] == ["north", "south"]
    with pytest.raises(FieldError, match=r"2 partfields; pick one by name \(north \(PFD1\)"):
        taskdata_field(data)
    fld, _ = taskdata_field(data, feature="PFD2")
    assert fld.name == "south"
    assert fld.area_m2 == pytest.approx(build_field(z["zone1"]).area_m2, rel=1e-6)
    with pytest.raises(FieldError, match="no partfield named 'east'"):
        taskdata_field(data, feature="east")


def test_our_weed_map_prescription_reads_back_as_its_field() -> None:
    """The server's TaskData export and this reader agree on the partfield."""
    import numpy as np

    from server.isoxml import prescription
    from server.weedmap import weed_map

    fld = read_field(FIELDS / "at_isoxml_zones.geojson", feature="border", holes=["zone3"])
    c = fld.boundary.representative_point()
    m = weed_map(fld.boundary, np.array([[c.x, c.y]]), np.array([3.0]), cell_m=5.0)
    data, _ = prescription(m, fld.boundary, fld.projector, name="border")
    back, _ = taskdata_field(data)
    assert back.area_m2 == pytest.approx(fld.area_m2, rel=1e-4)
    local = fld.projector.to_local(back.projector.to_wgs84(back.boundary))
    assert local.symmetric_difference(fld.boundary).area < 1e-4 * fld.area_m2


@settings(max_examples=40, deadline=None)
@given(
    w=st.floats(20, 400),
    h=st.floats(20, 400),
    lon=st.floats(-170, 170),
    lat=st.floats(-70, 70),
    hole=st.floats(0.1, 0.6),
)
def test_any_rectangle_with_a_hole_reads_back_with_its_area(
    w: float, h: float, lon: float, lat: float, hole: float
) -> None:
    import math

    dlon = 1 / (111_320 * math.cos(math.radians(lat)))
    dlat = 1 / 111_320  # close enough for 1 %: the area check against build_field is exact
    outer = shapely.box(lon, lat, lon + w * dlon, lat + h * dlat)
    inner = shapely.affinity.scale(outer, hole, hole)
    with_hole = Polygon(outer.exterior, [inner.exterior])
    fld, _ = taskdata_field(taskdata(pfd("r", with_hole)))
    # the same field as from GeoJSON, and its hole takes the share it should, to what the
    # 9 decimals of a degree that ISOXML writes allow: each vertex within 0.5e-9 degrees
    # (0.06 mm), so the area within both rings' perimeters times that (twice, for margin)
    ref = build_field(with_hole)
    rings_m = ref.boundary.exterior.length + sum(r.length for r in ref.boundary.interiors)
    assert fld.area_m2 == pytest.approx(ref.area_m2, abs=rings_m * 2 * 0.5e-9 * 111_320)
    assert fld.area_m2 / build_field(outer).area_m2 == pytest.approx(1 - hole**2, rel=1e-3)
    assert build_field(outer).area_m2 == pytest.approx(w * h, rel=0.01)


BOMB = b"""<?xml version="1.0"?>
<!DOCTYPE lolz [<!ENTITY lol "lol"><!ENTITY lol2 "&lol;&lol;&lol;&lol;&lol;&lol;&lol;&lol;">]>
<ISO11783_TaskData><PFD A="PFD1" C="&lol2;"/></ISO11783_TaskData>"""


@pytest.mark.parametrize(
    ("data", "message"),
    [
        (b"<ISO11783_TaskData><PFD A='1'", "not well-formed XML"),
        (BOMB, "refused (EntitiesForbidden)"),
        (b"<ISO11783_TaskData/>", "no partfield (PFD) with a boundary"),
        (b"<ISO11783_TaskData><PFD A='P' C='x'><PLN A='1'><LSG A='1'><PNT C='48.1' D='east'/>"
         b"</LSG></PLN></PFD></ISO11783_TaskData>", "no numeric C (north) and D (east)"),
        (b"<ISO11783_TaskData><PFD A='P' C='x'><PLN A='1'><LSG A='1'><PNT C='48.1' D='16'/>"
         b"<PNT C='48.2' D='16'/></LSG></PLN></PFD></ISO11783_TaskData>", "needs 3 points"),
        (b"<ISO11783_TaskData><XFR A='PFD00009' B='1'/></ISO11783_TaskData>",
         "refers to PFD00009.XML, which is not there"),
        (b"PK\x03\x04not a zip at all", "not a readable zip"),
    ],
)  # fmt: skip
def test_bad_taskdata_is_refused_with_the_reason(data: bytes, message: str) -> None:
    with pytest.raises(FieldError, match=message.replace("(", r"\(").replace(")", r"\)")):
        taskdata_field(data, source="upload.xml")


def test_a_zip_without_taskdata_is_refused() -> None:
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w") as zf:
        zf.writestr("readme.txt", "nothing here")
    with pytest.raises(FieldError, match=r"holds no TASKDATA\.XML"):
        taskdata_field(buf.getvalue())


def test_agbot_plan_reads_taskdata_files(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    z = zones()
    path = tmp_path / "TASKDATA.XML"
    path.write_bytes(taskdata(pfd("f", z["border"])))
    assert read_field(path).area_m2 == pytest.approx(build_field(z["border"]).area_m2)
    # the planner says what is wrong in plain words and where; the command line names its flag
    with pytest.raises(FieldError, match="holes by name need GeoJSON") as e:
        read_field(path, holes=["zone3"])
    assert e.value.loc == ("holes",) and "--hole" not in str(e.value)
    out = str(tmp_path / "m.json")
    args = ["plan", str(path), "--hole", "zone3", "--row-spacing", "0.5",
            "--sowing-direction-deg", "0", "--out", out]  # fmt: skip
    assert main(args) == 2
    err = capsys.readouterr().err
    assert "--hole" in err and "need GeoJSON" in err

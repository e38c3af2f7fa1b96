"""Fields from ISO 11783-10 TaskData (ISOXML): partfields, their boundaries with inner rings,
obstacles, and guidance AB lines. Our own reader of the few elements a field needs, as the
standard defines them:

- `PFD` partfield: A id, C designator (its name).
- `PLN` polygon, A its type: 1 partfield boundary; 3 water, 4 building, 6 obstacle (taken as
  holes: not cropped, not driven); the others (treatment zones, headlands, flags, ...) are
  ignored.
- `LSG` line string, A its type: 1 polygon exterior, 2 polygon interior, 5 guidance pattern.
- `PNT` point: C north (latitude), D east (longitude), WGS84 decimal degrees.
- `GGP` guidance group > `GPN` guidance pattern (B designator, C type: 1 AB line) > an `LSG`
  of type 5 whose first and last points are A and B (`PNT` types 6 and 7 where given).
- `XFR` external file references (`PFD00001.XML` holding more partfields in an `XFC` root),
  followed in a zip.

Input is a TASKDATA.XML file or a zip holding one (anywhere, any case). XML is parsed by
defusedxml (no entity expansion, no external entities): uploads come from anyone.
"""

from __future__ import annotations

import io
import zipfile
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any
from xml.etree.ElementTree import Element

import defusedxml.ElementTree as SafeET
from defusedxml import DefusedXmlException
from shapely.geometry import Polygon

from planner.field import Field, FieldError, Hole, build_field
from protocol.plan import AbLine

_HOLE_TYPES = {"3": "water", "4": "building", "6": "obstacle"}
MAX_XML_BYTES = 50 * 1024 * 1024  # a TaskData zip member larger than this is refused


@dataclass(frozen=True)
class Partfield:
    """One partfield, in WGS84: its boundary (holes as interiors), the obstacles inside it
    (name, polygon) and its AB lines (name, line)."""

    id: str
    name: str
    boundary: Polygon
    obstacles: list[tuple[str, Polygon]] = field(default_factory=list)
    ab_lines: list[tuple[str, AbLine]] = field(default_factory=list)


def is_taskdata(data: bytes) -> bool:
    """Whether these bytes look like TaskData: a zip, or XML with an ISO11783_TaskData root."""
    if data[:4] == b"PK\x03\x04":
        return True
    head = data[:2000].lstrip(b"\xef\xbb\xbf \t\r\n")
    return head.startswith(b"<") and b"ISO11783_TaskData" in head


def read_taskdata(data: bytes, *, source: str = "TaskData") -> list[Partfield]:
    """Every partfield with a boundary, in file order."""
    files = _files(data, source)
    root = _parse(files["TASKDATA.XML"], f"{source}: TASKDATA.XML")
    if root.tag != "ISO11783_TaskData":
        raise FieldError(f"{source}: the root element is <{root.tag}>, not <ISO11783_TaskData>")
    pfds = list(root.iter("PFD"))
    for xfr in root.iter("XFR"):
        name = f"{xfr.get('A', '')}.XML".upper()
        if name not in files:
            raise FieldError(f"{source}: TASKDATA.XML refers to {name}, which is not there")
        pfds += list(_parse(files[name], f"{source}: {name}").iter("PFD"))
    out = [p for p in (_partfield(e, source) for e in pfds) if p is not None]
    if not out:
        raise FieldError(f'{source}: no partfield (PFD) with a boundary polygon (PLN A="1")')
    return out


def taskdata_field(
    data: bytes,
    *,
    source: str = "TaskData",
    feature: str | None = None,
    max_area_m2: float = 1e7,
) -> tuple[Field, Partfield]:
    """The field of one partfield (picked by its name or id, `feature`, when there are more),
    its obstacles subtracted, and the partfield as read."""
    parts = read_taskdata(data, source=source)
    if feature is None:
        if len(parts) > 1:
            names = ", ".join(f"{p.name} ({p.id})" for p in parts)
            raise FieldError(
                f"{source}: {len(parts)} partfields; pick one by name ({names})", loc=("feature",)
            )
        chosen = parts[0]
    else:
        found = [p for p in parts if feature in (p.name, p.id)]
        if not found:
            names = ", ".join(f"{p.name} ({p.id})" for p in parts)
            raise FieldError(
                f"{source}: no partfield named {feature!r} (there are: {names})", loc=("feature",)
            )
        chosen = found[0]
    fld = build_field(
        chosen.boundary,
        holes=[Hole(label, poly, ()) for label, poly in chosen.obstacles],  # in the data
        name=chosen.name,
        max_area_m2=max_area_m2,
    )
    return fld, chosen


def _files(data: bytes, source: str) -> dict[str, bytes]:
    """The XML files by upper-case base name: TASKDATA.XML and any others beside it."""
    if data[:4] != b"PK\x03\x04":
        return {"TASKDATA.XML": data}
    try:
        z = zipfile.ZipFile(io.BytesIO(data))
    except zipfile.BadZipFile as e:
        raise FieldError(f"{source}: not a readable zip ({e})") from None
    with z:
        infos = [i for i in z.infolist() if i.filename.upper().endswith("TASKDATA.XML")]
        if not infos:
            raise FieldError(f"{source}: the zip holds no TASKDATA.XML")
        folder = infos[0].filename[: -len("TASKDATA.XML")]
        out: dict[str, bytes] = {}
        for i in z.infolist():
            name = i.filename
            if not name.upper().endswith(".XML") or name[: len(folder)] != folder:
                continue
            base = name[len(folder) :].upper()
            if "/" in base:
                continue
            if i.file_size > MAX_XML_BYTES:
                raise FieldError(f"{source}: {name} is over {MAX_XML_BYTES >> 20} MB unpacked")
            try:
                out[base] = z.read(i)
            except (zipfile.BadZipFile, OSError, RuntimeError) as e:
                raise FieldError(f"{source}: {name} cannot be read ({e})") from None
    return out


def _parse(data: bytes, what: str) -> Element:
    try:
        root: Element = SafeET.fromstring(data)
    except DefusedXmlException as e:
        raise FieldError(f"{what}: refused ({type(e).__name__})") from None
    except SafeET.ParseError as e:
        raise FieldError(f"{what}: not well-formed XML ({e})") from None
    return root


def _points(lsg: Element, what: str) -> list[tuple[float, float]]:
    pts = []
    for k, pnt in enumerate(lsg.iter("PNT")):
        try:
            lat, lon = float(pnt.get("C", "")), float(pnt.get("D", ""))
        except ValueError:
            raise FieldError(
                f"{what}: point {k} has no numeric C (north) and D (east): "
                f"C={pnt.get('C')!r}, D={pnt.get('D')!r}"
            ) from None
        pts.append((lon, lat))
    return pts


def _ring(lsg: Element, what: str) -> list[tuple[float, float]]:
    pts = _points(lsg, what)
    if len(pts) > 1 and pts[0] == pts[-1]:
        pts = pts[:-1]
    if len(pts) < 3:
        raise FieldError(f"{what}: a polygon ring needs 3 points or more, it has {len(pts)}")
    return pts


def _polygon(pln: Element, what: str) -> Polygon:
    outer = [lsg for lsg in pln.findall("LSG") if lsg.get("A") == "1"]
    if len(outer) != 1:
        raise FieldError(f'{what}: {len(outer)} exterior rings (LSG A="1"); one is needed')
    inner = [lsg for lsg in pln.findall("LSG") if lsg.get("A") == "2"]
    return Polygon(
        _ring(outer[0], f"{what} exterior"),
        [_ring(r, f"{what} interior {k}") for k, r in enumerate(inner)],
    )


def _partfield(pfd: Element, source: str) -> Partfield | None:
    pid = pfd.get("A", "?")
    name = pfd.get("C") or pid
    what = f"{source}: partfield {name!r}"
    boundaries = [pln for pln in pfd.findall("PLN") if pln.get("A") == "1"]
    if not boundaries:
        return None
    if len(boundaries) > 1:
        raise FieldError(
            f"{what} has {len(boundaries)} boundary polygons; plan each part as its own field"
        )
    boundary = _polygon(boundaries[0], f"{what} boundary")
    obstacles = []
    for k, pln in enumerate(pfd.findall("PLN")):
        kind = _HOLE_TYPES.get(pln.get("A", ""))
        if kind is not None:
            label = pln.get("B") or f"{kind} {k}"
            obstacles.append((label, _polygon(pln, f"{what} {kind} {label!r}")))
    return Partfield(
        id=pid, name=name, boundary=boundary, obstacles=obstacles, ab_lines=_ab_lines(pfd, what)
    )


def _ab_lines(pfd: Element, what: str) -> list[tuple[str, AbLine]]:
    out = []
    for gpn in pfd.iter("GPN"):
        if gpn.get("C", "1") != "1":  # A+, curves, pivots, spirals: not straight rows
            continue
        label = gpn.get("B") or gpn.get("A") or "AB"
        lsgs = [lsg for lsg in gpn.findall("LSG") if lsg.get("A") == "5"]
        if not lsgs:
            continue
        pnts = list(lsgs[0].iter("PNT"))
        a = next((p for p in pnts if p.get("A") == "6"), pnts[0] if pnts else None)
        b = next((p for p in pnts if p.get("A") == "7"), pnts[-1] if pnts else None)
        if a is None or b is None or a is b:
            raise FieldError(f"{what}: guidance pattern {label!r} needs points A and B")
        (lon_a, lat_a), (lon_b, lat_b) = _points(_wrap(a, b), f"{what} guidance {label!r}")
        try:
            out.append((label, AbLine(lon_a=lon_a, lat_a=lat_a, lon_b=lon_b, lat_b=lat_b)))
        except ValueError as e:
            raise FieldError(f"{what}: guidance pattern {label!r}: {e}") from None
    return out


def _wrap(*pnts: Element) -> Element:
    e = Element("LSG")
    e.extend(pnts)
    return e


def partfield_summary(p: Partfield) -> dict[str, Any]:
    """What an import reports besides the field: its id and AB lines."""
    return {
        "partfield": p.id,
        "ab_lines": [{"name": n, **line.model_dump()} for n, line in p.ab_lines],
    }


__all__: Sequence[str] = (
    "Partfield",
    "is_taskdata",
    "partfield_summary",
    "read_taskdata",
    "taskdata_field",
)

"""ISO 11783-10 TaskData built in memory: partfields with boundaries, obstacles and AB lines."""

from __future__ import annotations

import json
from typing import Any
from xml.etree.ElementTree import Element, SubElement, tostring

from shapely.geometry import Polygon, shape

from tests.helpers.golden import FIELDS


def lsg(parent: Element, kind: str, pts: Any) -> Element:
    """A line string of `kind` under `parent`; `pts`: (n, 2) lon, lat."""
    line = SubElement(parent, "LSG", A=kind)
    for lon, lat in pts:
        SubElement(line, "PNT", A="2", C=f"{lat:.9f}", D=f"{lon:.9f}")
    return line


def pln(parent: Element, kind: str, poly: Polygon, name: str | None = None) -> None:
    """A polygon of `kind` (1 boundary, 6 obstacle, ...) under `parent`."""
    el = SubElement(parent, "PLN", {"A": kind, **({"B": name} if name else {})})
    lsg(el, "1", list(poly.exterior.coords))
    for ring in poly.interiors:
        lsg(el, "2", list(ring.coords))


def pfd(
    name: str,
    boundary: Polygon,
    *,
    pid: str = "PFD1",
    obstacles: tuple[Polygon, ...] = (),
    ab: tuple[Any, Any] | None = None,
) -> Element:
    """A partfield: its boundary, a treatment zone (not a hole), obstacles, an AB line."""
    el = Element("PFD", A=pid, C=name, D=str(int(boundary.area * 1e10)))
    pln(el, "1", boundary)
    pln(el, "2", boundary.buffer(-1e-5), "a treatment zone, not a hole")
    for k, o in enumerate(obstacles):
        pln(el, "6", o, f"pylon {k}")
    if ab is not None:
        ggp = SubElement(el, "GGP", A="GGP1", B="rows")
        gpn = SubElement(ggp, "GPN", A="GPN1", B="sowing AB", C="1")
        line = SubElement(gpn, "LSG", A="5")
        SubElement(line, "PNT", A="6", C=str(ab[0][1]), D=str(ab[0][0]))
        SubElement(line, "PNT", A="7", C=str(ab[1][1]), D=str(ab[1][0]))
    return el


def taskdata(*pfds: Element) -> bytes:
    """A TASKDATA.XML holding the partfields."""
    root = Element("ISO11783_TaskData", VersionMajor="4", VersionMinor="2", DataTransferOrigin="1")
    root.extend(pfds)
    return b'<?xml version="1.0" encoding="UTF-8"?>\n' + tostring(root)


def zones() -> dict[str, Polygon]:
    """The Austrian field's polygons (WGS84) by name: border, zone0, zone1, zone3."""
    fc = json.loads((FIELDS / "at_isoxml_zones.geojson").read_text())
    out = {}
    for f in fc["features"]:
        poly = shape(f["geometry"])
        assert isinstance(poly, Polygon)
        out[f["properties"]["name"]] = poly
    return out

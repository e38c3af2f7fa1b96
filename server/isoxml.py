"""A weed map as an ISO 11783-10 TaskData prescription: a task with a type 2 grid that a
variable-rate sprayer's terminal can load (TASKDATA/TASKDATA.XML and TASKDATA/GRD00001.BIN in
a zip).

The grid is in WGS84 degrees (as the standard wants) over the field's bounding box, cells of
about `cell_m`; each cell holds one 32-bit little-endian process data value, rows from the
south, columns from the west: DDI 0x0001, setpoint volume per area application rate, in
mm^3/m^2 (1 L/ha = 100 mm^3/m^2). A cell is sprayed at `rate_l_ha` where its weed cover is at
least `threshold_pct`, and not at all elsewhere or outside the field. The partfield carries
the boundary (and holes) as a polygon.
"""

from __future__ import annotations

import io
import math
import xml.etree.ElementTree as ET
import zipfile
from typing import Any

import numpy as np
import shapely
from shapely.geometry import Polygon

from geo import Projector
from server.weedmap import WeedMap, idw

DDI_VOLUME_PER_AREA = "0001"
MM3_PER_M2_PER_L_HA = 100


def _polygon(parent: ET.Element, poly: Polygon, projector: Projector) -> None:
    pln = ET.SubElement(parent, "PLN", A="1")  # A: polygon type 1, partfield boundary
    for k, ring in enumerate([poly.exterior, *poly.interiors]):
        # LSG A: 1 exterior, 2 interior (a hole)
        lsg = ET.SubElement(pln, "LSG", A="1" if k == 0 else "2")
        for x, y in ring.coords:
            lon, lat = projector.point_to_wgs84(float(x), float(y))
            ET.SubElement(lsg, "PNT", A="2", C=f"{lat:.9f}", D=f"{lon:.9f}")


def prescription(
    m: WeedMap,
    field_local: Polygon,
    projector: Projector,
    *,
    name: str,
    rate_l_ha: float = 200.0,
    threshold_pct: float = 1.0,
    cell_m: float | None = None,
) -> tuple[bytes, dict[str, Any]]:
    """(the zip's bytes, a summary: grid size, sprayed cells and area fraction)."""
    if rate_l_ha <= 0 or threshold_pct < 0:
        raise ValueError("rate_l_ha must be positive and threshold_pct not negative")
    cell = cell_m or m.cell_m
    wgs = projector.to_wgs84(field_local)
    lon0, lat0, lon1, lat1 = wgs.bounds
    dlat = cell / 111_320.0
    dlon = cell / (111_320.0 * math.cos(math.radians(0.5 * (lat0 + lat1))))
    cols = max(1, math.ceil((lon1 - lon0) / dlon))
    rows = max(1, math.ceil((lat1 - lat0) / dlat))
    lon_c = lon0 + (np.arange(cols) + 0.5) * dlon
    lat_c = lat0 + (np.arange(rows) + 0.5) * dlat
    glon, glat = np.meshgrid(lon_c, lat_c)  # (rows, cols), row 0 in the south
    local = np.column_stack(projector.lonlat_to_local(glon.ravel(), glat.ravel()))
    inside = shapely.contains_xy(field_local, local[:, 0], local[:, 1])
    cover = np.zeros(len(local))
    if inside.any():
        cover[inside] = idw(m.samples, m.values, local[inside])[0]
    rate = round(rate_l_ha * MM3_PER_M2_PER_L_HA)
    values = np.where(inside & (cover >= threshold_pct), rate, 0).astype("<i4")
    blob = values.tobytes()

    root = ET.Element(
        "ISO11783_TaskData",
        VersionMajor="4",
        VersionMinor="2",
        ManagementSoftwareManufacturer="agbot",
        ManagementSoftwareVersion="1",
        DataTransferOrigin="1",
    )
    ET.SubElement(root, "CTR", A="CTR1", B="agbot")
    ET.SubElement(root, "FRM", A="FRM1", B="farm", I="CTR1")
    pfd = ET.SubElement(
        root, "PFD", A="PFD1", C=name, D=str(round(field_local.area)), E="CTR1", F="FRM1"
    )
    _polygon(pfd, field_local, projector)
    ET.SubElement(root, "PDT", A="PDT1", B="herbicide")
    tsk = ET.SubElement(root, "TSK", A="TSK1", B=f"spray {name}", C="CTR1", D="FRM1", E="PFD1",
                        G="1")  # fmt: skip
    tzn = ET.SubElement(tsk, "TZN", A="1", B="weed cover prescription")
    ET.SubElement(tzn, "PDV", A=DDI_VOLUME_PER_AREA, B="0", E="PDT1")
    ET.SubElement(
        tsk,
        "GRD",
        A=f"{lat0:.9f}",
        B=f"{lon0:.9f}",
        C=f"{dlat:.12f}",
        D=f"{dlon:.12f}",
        E=str(cols),
        F=str(rows),
        G="GRD00001",
        H=str(len(blob)),
        I="2",
        J="1",
    )
    xml = ET.tostring(root, encoding="UTF-8", xml_declaration=True)
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w", zipfile.ZIP_DEFLATED) as z:
        z.writestr("TASKDATA/TASKDATA.XML", xml)
        z.writestr("TASKDATA/GRD00001.BIN", blob)
    sprayed = int((values > 0).sum())
    return buf.getvalue(), {
        "rows": rows,
        "cols": cols,
        "cells_in_field": int(inside.sum()),
        "cells_sprayed": sprayed,
        "sprayed_fraction": sprayed / max(1, int(inside.sum())),
        "rate_mm3_m2": rate,
    }

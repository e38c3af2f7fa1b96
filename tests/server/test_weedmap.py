"""Photos to weed map against a seeded ground truth: vegetation by excess green and Otsu,
crop by the rows' phase, cover per photo, inverse-distance weighting over the field."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st
from shapely.geometry import Point

from agbot.weed_survey import Survey, survey
from server.analysis import analyse, decode_image, otsu
from server.isoxml import prescription
from server.weedmap import idw, to_geotiff
from vehicle_agent.sim.camera import WEED, SowingDrift, World, png_bytes, render


def test_otsu_splits_two_classes_between_them() -> None:
    rng = np.random.default_rng(0)
    v = np.r_[rng.normal(-0.02, 0.02, 5000), rng.normal(0.6, 0.05, 800)]
    thr, sep = otsu(v)
    assert 0.1 < thr < 0.45 and sep > 0.5


@given(st.floats(-0.24, 0.24), st.sampled_from([0.0, math.pi]))
def test_a_photos_weed_cover_is_the_weeds_it_shows(offset: float, theta: float) -> None:
    """Whatever the rows' phase (sown off the plan) and whichever way the vehicle faces, the
    cover is the weed pixels' share of the ground outside the crop bands, to within 1 %."""
    world = World(
        heading=0.0,
        row_offsets=[0.0],
        row_spacing=0.5,
        seed=3,
        weed_density=lambda x, y: 0.35,
        drift=SowingDrift(offset=offset),
    )
    img = render(world, 7.3, 0.1, theta)
    a = analyse(decode_image(png_bytes(img)), row_spacing=0.5, row_angle=0.0 - theta)
    truth = 100.0 * float(np.all(img == WEED.astype(np.uint8), axis=2).mean())
    assert abs(a.weed_cover_pct - truth) < 1.0 + 0.15 * truth  # weeds in the bands are lost
    assert a.crop_pct > 2.0  # the rows were found


def test_a_classifier_plugged_in_gets_the_weed_mask() -> None:
    class Halves:
        def classify(self, image: np.ndarray, weeds: np.ndarray) -> dict[str, float]:
            h = weeds.shape[0] // 2
            return {"top": 100.0 * weeds[:h].mean(), "bottom": 100.0 * weeds[h:].mean()}

    world = World(heading=0.0, row_offsets=[0.0], row_spacing=0.5, weed_density=lambda x, y: 0.4)
    img = render(world, 3.0, 0.0, 0.0)
    plain = analyse(img, row_spacing=0.5)
    a = analyse(img, row_spacing=0.5, classifier=Halves())
    assert plain.classes == {} and set(a.classes) == {"top", "bottom"}
    # the mask it got is the weeds the cover counts: over the whole image rather than the part
    # outside the crop bands (2 x 3 cm of every 50 cm)
    whole = (a.classes["top"] + a.classes["bottom"]) / 2
    assert whole == pytest.approx(a.weed_cover_pct * (1 - 2 * 0.03 / 0.5), rel=0.05)


def test_bare_soil_has_no_weeds() -> None:
    world = World(heading=0.0, row_offsets=[0.0], row_spacing=0.5, weed_density=lambda x, y: 0.0)
    a = analyse(render(world, 1.0, 0.0, 0.0), row_spacing=0.5)
    assert a.weed_cover_pct < 0.2 and a.crop_pct > 2.0


def test_idw_reproduces_samples_and_stays_within_their_range() -> None:
    pts = np.array([[0.0, 0.0], [10.0, 0.0], [0.0, 10.0]])
    vals = np.array([1.0, 5.0, 9.0])
    est, spread, near = idw(pts, vals, np.array([[0.0, 0.0], [3.0, 3.0], [50.0, 50.0]]))
    assert est[0] == pytest.approx(1.0, abs=1e-6) and near[0] == 0.0
    assert vals.min() <= est.min() and est.max() <= vals.max()
    assert spread[2] > spread[0]


@pytest.mark.slow
def test_the_map_correlates_with_the_ground_truth() -> None:
    """A 40 x 60 m field, rows sown 5 cm off the plan, a seeded weed field of patches: the
    map from 200-odd photos correlates with the truth (the issue's bar: r >= 0.8)."""
    s = survey(seed=11)
    assert s.photos > 150 and s.cells > 2000
    assert s.pearson_r >= 0.8, (s.pearson_r, s.mae_pct)
    assert s.mae_pct < 0.5 * s.truth_mean_pct


@pytest.fixture(scope="module")
def surveyed() -> Survey:
    return survey(seed=2, width_m=20.0, length_m=30.0, spacing_m=3.0)


def test_the_geotiff_is_the_map_in_utm(surveyed: Survey) -> None:
    import rasterio
    from rasterio.io import MemoryFile

    m, f = surveyed.map, surveyed.field
    with MemoryFile(to_geotiff(m, f.projector)) as mem, mem.open() as ds:
        assert ds.crs == rasterio.crs.CRS.from_string(f.projector.frame.crs)
        assert ds.count == 2 and ds.res == (m.cell_m, m.cell_m)
        assert (ds.height, ds.width) == m.shape
        band = ds.read(1)
        # each map cell is the pixel under its centre, in UTM
        for k in range(0, len(m.cells), 37):
            e = f.projector.frame.origin_easting + m.centres[k, 0]
            n = f.projector.frame.origin_northing + m.centres[k, 1]
            r, c = ds.index(e, n)
            assert band[r, c] == pytest.approx(m.cover_pct[k], abs=1e-3)
        assert (band == ds.nodata).sum() == m.shape[0] * m.shape[1] - len(m.cells)


def test_the_isoxml_prescription_sprays_where_the_weeds_are(surveyed: Survey) -> None:
    import io
    import xml.etree.ElementTree as ET
    import zipfile

    m, f = surveyed.map, surveyed.field
    data, summary = prescription(m, f.boundary, f.projector, name="plot", rate_l_ha=150.0,
                                 threshold_pct=float(np.median(m.cover_pct)))  # fmt: skip
    z = zipfile.ZipFile(io.BytesIO(data))
    assert set(z.namelist()) == {"TASKDATA/TASKDATA.XML", "TASKDATA/GRD00001.BIN"}
    root = ET.fromstring(z.read("TASKDATA/TASKDATA.XML"))
    assert root.tag == "ISO11783_TaskData" and root.get("VersionMajor") == "4"
    grd = root.find("TSK/GRD")
    assert grd is not None and grd.get("I") == "2" and grd.get("G") == "GRD00001"
    cols, rows = int(grd.get("E", "0")), int(grd.get("F", "0"))
    blob = z.read("TASKDATA/GRD00001.BIN")
    assert len(blob) == cols * rows * 4 == int(grd.get("H", "0"))
    vals = np.frombuffer(blob, dtype="<i4").reshape(rows, cols)
    assert set(np.unique(vals)) <= {0, 15000}  # 150 L/ha in mm^3/m^2
    # about half the field sprayed (the threshold is the median cover), none outside it
    assert 0.3 < summary["sprayed_fraction"] < 0.7
    # the sprayed cells lie where the truth has more weeds than the unsprayed ones
    lat0, lon0 = float(grd.get("A", "0")), float(grd.get("B", "0"))
    dlat, dlon = float(grd.get("C", "0")), float(grd.get("D", "0"))
    truth = {0: [], 1: []}  # type: dict[int, list[float]]
    for r in range(rows):
        for c in range(cols):
            x, y = f.projector.point_to_local(lon0 + (c + 0.5) * dlon, lat0 + (r + 0.5) * dlat)
            if f.boundary.contains(Point(x, y)):
                truth[int(vals[r, c] > 0)].append(surveyed.truth.cover(x, y))
    assert np.mean(truth[1]) > 1.5 * np.mean(truth[0])
    pdv = root.find("TSK/TZN/PDV")
    assert pdv is not None and pdv.get("A") == "0001"
    assert root.find("PFD/PLN/LSG/PNT") is not None

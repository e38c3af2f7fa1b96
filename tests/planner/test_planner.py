"""Fields, lanes, routes and missions (issue 3), on real fields and random ones."""

import json
import math
from pathlib import Path

import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st
from shapely.geometry import LineString, Point, Polygon

from agbot.cli import main
from planner import (
    FieldError,
    Footprint,
    build_field,
    local_polygon,
    plan_mission,
    read_field,
    wheel_crossings,
)
from planner.lanes import rows_per_lane
from protocol import VehicleParams
from protocol.mission import Mission
from protocol.plan import AbLine, CropSpec, SamplingSpec
from vehicle_agent.control.potentials import evaluate, layout_of

# copies of ../shared/fields (their README gives sources and licences)
FIELDS = Path(__file__).resolve().parents[1] / "data" / "fields"
REAL = [
    ("nl_field_188.wkt", {}, 0.81),
    ("ee_field_103.wkt", {}, 0.69),
    ("ee_field_130.wkt", {}, 1.96),
    ("at_isoxml_zones.geojson", {"feature": "border", "holes": ["zone3"]}, 1.71),
]
P = VehicleParams()


def crop(direction=30.0, spacing=0.5, headland=4.0):
    return CropSpec(row_spacing=spacing, sowing_direction_deg=direction, headland_m=headland)


def check_plan(plan):
    """The properties every plan must have."""
    m = plan.mission
    fp = Footprint.of(P)
    boundary = plan.field.boundary
    seqs = [leg.seq for leg in m.legs]
    assert seqs == list(range(len(m.legs)))  # ordered from 0, none skipped or repeated
    # consecutive legs join: each piece starts where the previous one ended
    for a, b in zip(plan.pieces, plan.pieces[1:], strict=False):
        assert math.dist(a.path[-1], b.path[0]) < 1e-6
    # and the first starts where the vehicle sets off
    assert math.dist(plan.start, plan.pieces[0].path[0]) < 1e-6
    # the whole footprint stays inside the field and off the holes on every leg
    inside = boundary.buffer(1e-6)
    for piece in plan.pieces:
        path = LineString(piece.path) if len(piece.path) > 1 else Point(piece.path[0])
        assert inside.contains(path.buffer(fp.radius)), piece
    # lanes are parallel to the rows and a whole number of tracks apart
    offs = sorted({round(lane.across, 6) for lane in plan.layout.lanes})
    steps = np.diff(offs) / P.track
    assert np.allclose(steps, np.round(steps), atol=1e-6)
    for leg in m.legs:
        if leg.kind == "lane":
            assert math.remainder(
                leg.potential.heading - plan.layout.frame.heading, math.pi
            ) == pytest.approx(0, abs=1e-9)
    # samples lie on lanes inside the cropped area
    crop_area = plan.layout.cropped.buffer(1e-6)
    for s in plan.samples:
        assert crop_area.contains(Point(s.x, s.y))
    # a stopping leg ends at each sample, with its photo
    photos = {a.sample_id: leg for leg in m.legs for a in leg.actions}
    assert set(photos) == {s.id for s in plan.samples}
    for s in plan.samples:
        leg = photos[s.id]
        end = (
            leg.potential.origin.x + leg.potential.length * math.cos(leg.potential.heading),
            leg.potential.origin.y + leg.potential.length * math.sin(leg.potential.heading),
        )
        assert math.dist(end, (s.x, s.y)) < 1e-6 and leg.potential.stop_at_end
    assert m.mission_id == m.content_hash()
    # no wheel crosses a crop row on a lane
    assert wheel_crossings([p for p in plan.pieces if p.kind == "lane"], plan.layout, P) == 0
    return m.stats


@pytest.mark.parametrize("direction", [30.0, 100.0])
@pytest.mark.parametrize(("name", "kw", "ha"), REAL)
def test_real_fields_plan(name, kw, ha, direction):
    fld = read_field(FIELDS / name, **kw)
    if name.startswith("at_"):
        assert fld.area_m2 / 1e4 == pytest.approx(ha - 0.044, abs=0.02)  # zone3 subtracted
    else:
        assert fld.area_m2 / 1e4 == pytest.approx(ha, abs=0.01)
    plan = plan_mission(fld, crop(direction), sampling=SamplingSpec(spacing_m=20, every_lanes=4))
    stats = check_plan(plan)
    assert stats.coverage > 0.99
    assert stats.samples > 20
    assert stats.wheel_crossings_in_crop == 0
    Mission.model_validate_json(plan.mission.model_dump_json())  # the JSON round-trips


def test_a_rectangle_is_one_cell_crossed_nowhere_and_covered():
    fld = local_polygon([(0, 0), (100, 0), (100, 60), (0, 60)])
    plan = plan_mission(fld, crop(direction=90.0, spacing=1.0))  # rows along x (east)
    stats = check_plan(plan)
    assert stats.cells == 1 and stats.wheel_crossings_in_crop == 0
    assert stats.lanes == 52  # 60 m - 2 x 4 m headland, 1 m lanes
    assert stats.turns == stats.lanes - 1
    assert stats.coverage > 0.995


def test_holes_split_lanes_and_are_never_crossed():
    fld = local_polygon(
        [(0, 0), (120, 0), (120, 80), (0, 80)], holes=[[(50, 30), (70, 30), (70, 50), (50, 50)]]
    )
    plan = plan_mission(fld, crop(direction=90.0, spacing=0.5))
    stats = check_plan(plan)
    assert stats.cells >= 3  # below, beside (two) and above the hole
    hole = Polygon([(50, 30), (70, 30), (70, 50), (50, 50)])
    fr = plan.layout.frame
    for lane in plan.layout.lanes:
        assert not fr.line(lane.across, lane.a0, lane.a1).intersects(hole.buffer(1.0))
    assert stats.wheel_crossings_in_crop == 0


@st.composite
def polygons(draw):
    n = draw(st.integers(5, 10))
    angles = sorted(draw(st.lists(st.floats(0, 2 * math.pi), min_size=n, max_size=n, unique=True)))
    radii = [draw(st.floats(25, 60)) for _ in range(n)]
    pts = [(r * math.cos(a), r * math.sin(a)) for r, a in zip(radii, angles, strict=True)]
    poly = Polygon(pts)
    assume(poly.is_valid and poly.area > 1500)
    return pts


@settings(max_examples=max(15, settings().max_examples // 10), deadline=None)
@given(polygons(), st.floats(0, 180), st.booleans())
def test_random_fields_keep_the_vehicle_inside(pts, direction, hole):
    holes = [[(-4, -4), (4, -4), (4, 4), (-4, 4)]] if hole else []
    poly = Polygon(pts, holes)
    assume(poly.is_valid)
    try:
        plan = plan_mission(local_polygon(pts, holes), crop(direction=direction, spacing=1.0))
    except FieldError as e:  # a star too thin to turn in is refused, with a reason
        assert "narrow" in str(e) or "no lane" in str(e) or "nothing is left" in str(e)
        return
    check_plan(plan)


@settings(max_examples=max(10, settings().max_examples // 20), deadline=None)
@given(st.floats(0, 180), st.floats(-3, 3), st.floats(-3, 3))
def test_generated_potentials_have_finite_difference_gradients(direction, dx, dy):
    plan = plan_mission(
        local_polygon([(0, 0), (40, 0), (40, 30), (0, 30)]),
        crop(direction=direction),
        sampling=SamplingSpec(spacing_m=10, every_lanes=3),
    )
    layout = layout_of(P)
    for leg in plan.mission.legs[:: max(1, len(plan.mission.legs) // 15)]:
        pot = leg.potential
        ox, oy = (
            (pot.origin.x, pot.origin.y) if hasattr(pot, "origin") else (pot.target.x, pot.target.y)
        )
        pose = (ox + dx, oy + dy, 0.3)
        g = np.array(evaluate(pot, pose, layout)[1])
        h = 1e-6
        fd = [
            (
                evaluate(pot, [*pose[:k], pose[k] + h, *pose[k + 1 :]], layout)[0]
                - evaluate(pot, [*pose[:k], pose[k] - h, *pose[k + 1 :]], layout)[0]
            )
            / (2 * h)
            for k in range(3)
        ]
        np.testing.assert_allclose(g, fd, atol=2e-4 * (1 + np.abs(fd).max()))


def test_rows_and_lanes_follow_the_track_rule():
    assert (
        rows_per_lane(1.0, 1.0) == 1
        and rows_per_lane(1.0, 0.5) == 2
        and rows_per_lane(1.0, 1 / 3) == 3
    )
    with pytest.raises(FieldError, match="not the vehicle's track"):
        rows_per_lane(1.0, 0.4)
    # n odd: the lane's centre over a row; n even: between two rows
    fld = local_polygon([(0, 0), (50, 0), (50, 30), (0, 30)])
    for spacing, n in ((1.0, 1), (0.5, 2), (1 / 3, 3)):
        lay = plan_mission(fld, crop(direction=90.0, spacing=spacing)).layout
        rows = np.array(lay.row_offsets)
        for lane in lay.lanes[:5]:
            d = np.min(np.abs(rows - lane.across))
            assert d == pytest.approx(0.0 if n % 2 else spacing / 2, abs=1e-9)
            # its wheels (at +-track/2) are midway between rows
            for w in (lane.across - 0.5, lane.across + 0.5):
                assert np.min(np.abs(rows - w)) == pytest.approx(spacing / 2, abs=1e-9)


def test_ab_line_fixes_direction_and_rows():
    boundary = Polygon([(10.0, 50.0), (10.002, 50.0), (10.002, 50.001), (10.0, 50.001)])
    fld = build_field(boundary)
    ab = AbLine(lon_a=10.0005, lat_a=50.0002, lon_b=10.0015, lat_b=50.0008)
    plan = plan_mission(fld, CropSpec(row_spacing=0.5, ab_line=ab, headland_m=4))
    ax, ay = fld.projector.point_to_local(ab.lon_a, ab.lat_a)
    bx, by = fld.projector.point_to_local(ab.lon_b, ab.lat_b)
    assert plan.layout.frame.heading == pytest.approx(math.atan2(by - ay, bx - ax))
    across_a = plan.layout.frame.across(ax, ay)
    k = (np.array(plan.layout.row_offsets) - across_a) / 0.5
    assert np.allclose(k, np.round(k), atol=1e-6)  # a row passes through A


def test_adaptive_sampling_goes_where_the_prior_says(tmp_path):
    fld = local_polygon([(0, 0), (100, 0), (100, 60), (0, 60)])
    wgs = fld.projector
    feats = []
    for x in range(5, 100, 10):
        for y in range(5, 60, 10):
            p = wgs.to_wgs84(Point(x, y))
            dens = 0.9 if x > 60 else 0.05
            feats.append(
                {
                    "type": "Feature",
                    "geometry": {"type": "Point", "coordinates": [p.x, p.y]},
                    "properties": {"density": dens, "uncertainty": 0.05},
                }
            )
    (tmp_path / "prior.geojson").write_text(
        json.dumps({"type": "FeatureCollection", "features": feats})
    )
    from planner.sampling import read_prior

    prior = read_prior(tmp_path / "prior.geojson", wgs)
    plan = plan_mission(
        fld,
        crop(direction=90.0),
        sampling=SamplingSpec(spacing_m=10, budget=30, min_separation_m=5),
        prior=prior,
    )
    check_plan(plan)
    xs = np.array([s.x for s in plan.samples])
    assert len(xs) == 30
    assert np.mean(xs > 60) > 0.8  # the dense part gets most of the budget
    pts = np.array([(s.x, s.y) for s in plan.samples])
    d = (
        np.hypot(pts[:, None, 0] - pts[None, :, 0], pts[:, None, 1] - pts[None, :, 1])
        + np.eye(len(pts)) * 1e9
    )
    assert d.min() >= 5 - 1e-9


@pytest.mark.parametrize(
    ("geom", "message"),
    [
        (
            {
                "type": "Polygon",
                "coordinates": [[[0, 0], [0.001, 0.001], [0.001, 0], [0, 0.001], [0, 0]]],
            },
            "intersects itself",
        ),
        (
            {"type": "Polygon", "coordinates": [[[0, 0], [0.001, 0], [0.002, 0], [0, 0]]]},
            "zero area",
        ),
        (
            {"type": "Polygon", "coordinates": [[[0, 0], [200, 0], [200, 1], [0, 1], [0, 0]]]},
            "out of range",
        ),
        (
            {
                "type": "Polygon",
                "coordinates": [
                    [[0, 0], [0.001, 0], [0.001, 0.001], [0, 0.001], [0, 0]],
                    [[0.01, 0.01], [0.011, 0.01], [0.011, 0.011], [0.01, 0.01]],
                ],
            },
            "hole outside",
        ),
        (
            {"type": "Polygon", "coordinates": [[[0, 0], [1, 0], [1, 1], [0, 1], [0, 0]]]},
            "over the limit",
        ),
        ({"type": "Point", "coordinates": [0, 0]}, "must be a Polygon"),
    ],
)
def test_bad_fields_name_the_problem(tmp_path, capsys, geom, message):
    (tmp_path / "f.geojson").write_text(json.dumps(geom))
    code = main(
        [
            "plan",
            str(tmp_path / "f.geojson"),
            "--row-spacing",
            "0.5",
            "--sowing-direction-deg",
            "30",
            "--out",
            str(tmp_path / "m.json"),
        ]
    )
    assert code == 2
    assert message in capsys.readouterr().err
    assert not (tmp_path / "m.json").exists()


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["--row-spacing", "0.4", "--sowing-direction-deg", "30"], "not the vehicle's track"),
        (["--row-spacing", "0.5", "--sowing-direction-deg", "nan"], "finite"),
        (["--row-spacing", "0.5", "--ab", "1,2,3"], "LON1,LAT1,LON2,LAT2"),
        (["--row-spacing", "-1", "--sowing-direction-deg", "30"], "row_spacing"),
    ],
)
def test_bad_options_name_the_problem(tmp_path, capsys, args, message):
    code = main(
        ["plan", str(FIELDS / "nl_field_188.wkt"), *args, "--out", str(tmp_path / "m.json")]
    )
    assert code == 2
    assert message in capsys.readouterr().err


def test_cli_writes_the_mission_and_the_geojson_contract(tmp_path):
    code = main(
        [
            "plan",
            str(FIELDS / "at_isoxml_zones.geojson"),
            "--feature",
            "border",
            "--hole",
            "zone3",
            "--row-spacing",
            "0.5",
            "--sowing-direction-deg",
            "100",
            "--entry",
            "15.1440,48.1250",
            "--out",
            str(tmp_path / "m.json"),
            "--geojson",
            str(tmp_path / "m.geojson"),
        ]
    )
    assert code == 0
    m = Mission.model_validate_json((tmp_path / "m.json").read_text())
    assert m.schema_version == 1 and len(m.mission_id) == 64
    gj = json.loads((tmp_path / "m.geojson").read_text())
    kinds = {f["properties"]["kind"] for f in gj["features"]}
    assert kinds >= {
        "boundary",
        "headland",
        "cropped_area",
        "crop_row",
        "lane",
        "turn",
        "transition",
        "sample",
        "waypoint",
    }
    for f in gj["features"]:
        if f["properties"]["kind"] in ("turn", "transition"):
            assert isinstance(f["properties"]["seq"], int)
        lon, lat = (
            f["geometry"]["coordinates"]
            if f["geometry"]["type"] == "Point"
            else f["geometry"]["coordinates"][0]
            if f["geometry"]["type"] == "LineString"
            else [15.15, 48.15]
        )
        assert 15.1 < lon < 15.2 and 48.1 < lat < 48.2  # WGS84, Austria


def test_field_input_models_wgs84_and_local():
    from planner import field_from_input
    from protocol.plan import FieldInput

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


def test_speed_over_the_top_speed_is_refused():
    from protocol.plan import PlanOptions

    fld = local_polygon([(0, 0), (50, 0), (50, 30), (0, 30)])
    with pytest.raises(FieldError, match="top speed"):
        plan_mission(fld, crop(), options=PlanOptions(speed=2.5))


def test_plan_is_deterministic_and_its_id_follows_its_content():
    fld = read_field(FIELDS / "nl_field_188.wkt")
    a = plan_mission(fld, crop()).mission
    b = plan_mission(fld, crop()).mission
    c = plan_mission(fld, crop(direction=31.0)).mission
    assert a.mission_id == b.mission_id != c.mission_id

"""Whole plans, end to end: real fields and random ones, the command line's contract and its errors
(each stage has its own tests: test_field, test_io, test_lanes, test_headland, test_order,
test_legs, test_stats)."""

import json
import math

import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st
from shapely.geometry import Point, Polygon

from agbot.cli import main
from planner import FieldError, local_polygon, plan_mission, read_field, wheel_crossings
from protocol.mission import Mission
from protocol.plan import PlanOptions, SamplingSpec
from tests.helpers.golden import FIELDS  # copies of ../shared/fields (see their README)
from tests.helpers.plans import ALONG_X, P, check_plan, crop
from vehicle_agent.control.potentials import evaluate, layout_of

REAL = [
    ("nl_field_188.wkt", {}, 0.81),
    ("ee_field_103.wkt", {}, 0.69),
    ("ee_field_130.wkt", {}, 1.96),
    ("at_isoxml_zones.geojson", {"feature": "border", "holes": ["zone3"]}, 1.71),
]


@pytest.mark.parametrize("mode", ["coverage", "sampling"])
@pytest.mark.parametrize("direction", [30.0, 100.0])
@pytest.mark.parametrize(("name", "kw", "ha"), REAL)
def test_real_fields_plan(name, kw, ha, direction, mode):
    fld = read_field(FIELDS / name, **kw)
    if name.startswith("at_"):
        assert fld.area_m2 / 1e4 == pytest.approx(ha - 0.044, abs=0.02)  # zone3 subtracted
    else:
        assert fld.area_m2 / 1e4 == pytest.approx(ha, abs=0.01)
    plan = plan_mission(
        fld,
        crop(direction),
        sampling=SamplingSpec(spacing_m=20, every_lanes=4),
        options=PlanOptions(mode=mode),
    )
    stats = check_plan(plan)
    assert stats.mode == mode
    if mode == "coverage":
        assert stats.coverage > 0.99 and stats.lanes_driven == stats.lanes
    else:  # every 4th lane, and a few more only as ways out of a ring round a hole
        sampled = {s.lane for s in plan.samples}
        assert len(sampled) <= stats.lanes_driven <= len(sampled) + 6
        assert stats.lanes_driven < 0.3 * stats.lanes
    assert stats.samples > 20
    if mode == "sampling":
        assert stats.wheel_crossings_in_crop == 0
    else:  # only where no headland joins two cells (ee_field_130 at 30 deg pinches one off)
        for piece in plan.pieces:
            if wheel_crossings([piece], plan.layout, P):
                assert piece.kind == "transition"
                assert name == "ee_field_130.wkt" and direction == 30.0
    Mission.model_validate_json(plan.mission.model_dump_json())  # the JSON round-trips


def test_a_rectangle_is_one_cell_crossed_nowhere_and_covered():
    fld = local_polygon([(0, 0), (100, 0), (100, 60), (0, 60)])
    plan = plan_mission(fld, crop(direction=ALONG_X, spacing=1.0))  # rows along x
    stats = check_plan(plan)
    assert stats.cells == 1 and stats.wheel_crossings_in_crop == 0
    assert stats.lanes == 52  # 60 m - 2 x 4 m headland, 1 m lanes
    assert stats.turns == stats.lanes - 1
    assert stats.coverage > 0.995


def test_holes_split_lanes_and_are_never_crossed():
    fld = local_polygon(
        [(0, 0), (120, 0), (120, 80), (0, 80)], holes=[[(50, 30), (70, 30), (70, 50), (50, 50)]]
    )
    plan = plan_mission(fld, crop(direction=ALONG_X, spacing=0.5))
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
        crop(direction=ALONG_X),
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


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["--row-spacing", "0.5"], "--feature: "),
        (["--feature", "field", "--row-spacing", "0.5"], "--feature: "),
        (["--feature", "border", "--hole", "zone3", "--hole", "pond", "--row-spacing", "0.5"],
         "--hole pond: "),
        (["--feature", "border", "--row-spacing", "0.4"], "--row-spacing: row spacing 0.4 m"),
        (["--feature", "border", "--row-spacing", "0.5", "--headland", "60"],
         "--headland: nothing is left to crop"),
        (["--feature", "border", "--row-spacing", "0.5", "--speed", "2.5"],
         "--speed: speed 2.5 m/s is over"),
        (["--feature", "border", "--row-spacing", "0.5", "--sample-spacing", "0.05"],
         "--sample-spacing: samples 0.05 m apart are closer than the vehicle's stopping"),
        (["--feature", "border", "--row-spacing", "0.5", "--sample-spacing", "0.2",
          "--sample-every-lanes", "1"],
         "--sample-spacing: samples 0.2 m apart on this field makes about"),
        (["--feature", "border", "--row-spacing", "0.5", "--sample-spacing", "900"],
         "--sample-spacing: the sample design places no sample"),
    ],
)  # fmt: skip
def test_cli_names_the_flag_a_planner_error_is_about(tmp_path, capsys, args, message):
    """The planner says where (FieldError.loc) in plain words; the command line its flag."""
    code = main(["plan", str(FIELDS / "at_isoxml_zones.geojson"), *args,
                 "--sowing-direction-deg", "30", "--out", str(tmp_path / "m.json")])  # fmt: skip
    assert code == 2
    err = capsys.readouterr().err
    assert err.startswith(f"agbot: {message}")
    assert err.count("--") == 1  # the flag, once: none in the planner's words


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
            "--mode",
            "coverage",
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


def test_the_sample_design_and_the_mode_from_the_command_line(tmp_path, capsys):
    """Lanes about 6 m apart, staggered; coverage drives every lane with the same samples."""
    base = ["plan", str(FIELDS / "nl_field_188.wkt"), "--row-spacing", "0.5",
            "--sowing-direction-deg", "0", "--sample-spacing", "15"]  # fmt: skip
    out = {}
    for name, extra in [
        ("every6", ["--sample-every-lanes", "6"]),
        ("across6", ["--sample-across", "6.3", "--sample-pattern", "staggered"]),
        ("coverage", ["--sample-across", "6.3", "--sample-pattern", "staggered",
                      "--mode", "coverage"]),
    ]:  # fmt: skip
        assert main([*base, *extra, "--out", str(tmp_path / f"{name}.json")]) == 0
        out[name] = Mission.model_validate_json((tmp_path / f"{name}.json").read_text())
    assert "sampling: " in capsys.readouterr().out
    a, b, c = out["every6"].stats, out["across6"].stats, out["coverage"].stats
    assert a.mode == b.mode == "sampling" and c.mode == "coverage"
    assert a.lanes_driven == b.lanes_driven < c.lanes_driven == c.lanes  # 6.3 m: 6 lanes
    assert b.samples == c.samples
    # staggered: the sampled lanes' grids alternate by half the spacing
    ids = {w.id for w in out["across6"].waypoints if w.kind == "sample"}
    plain = {w.id for w in out["every6"].waypoints if w.kind == "sample"}
    assert ids != plain and ids & plain
    code = main([*base, "--sample-every-lanes", "6", "--sample-across", "6",
                 "--out", str(tmp_path / "x.json")])  # fmt: skip
    err = capsys.readouterr().err
    assert code == 2 and err.count("\n") == 1 and "--sample-every-lanes and --sample-across" in err


@pytest.mark.parametrize("mode", ["sampling", "coverage"])
def test_the_geojson_says_which_lanes_are_driven(mode):
    from planner.export import plan_geojson

    plan = plan_mission(
        local_polygon([(0, 0), (30, 0), (30, 25), (0, 25)]),
        crop(ALONG_X, headland=4.0),
        sampling=SamplingSpec(spacing_m=8.0, every_lanes=5),
        options=PlanOptions(mode=mode),
    )
    lay = plan.layout
    fr = lay.frame
    lines = [fr.line(lane.across, lane.a0, lane.a1) for lane in lay.lanes]
    holding = {
        k for k, ln in enumerate(lines) for s in plan.samples if ln.distance(Point(s.x, s.y)) < 1e-6
    }
    want = holding if mode == "sampling" else set(range(len(lines)))
    assert 0 < len(holding) < len(lines)
    assert set(plan.driven) == want
    assert len(set(plan.driven)) == plan.mission.stats.lanes_driven
    flags = [f["properties"]["driven"] for f in plan_geojson(plan)["features"]
             if f["properties"]["kind"] == "lane"]  # fmt: skip
    assert flags == [k in want for k in range(len(lines))]

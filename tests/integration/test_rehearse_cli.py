"""`agbot rehearse` end to end on a small field: the files written, the summary's keys and
types, its figures against the plan, and bad input named."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import pytest

from agbot.cli import main

PLAN = ["--row-spacing", "0.5", "--sowing-direction-deg", "0", "--sample-spacing", "10",
        "--sample-every-lanes", "8"]  # fmt: skip
KEYS = {"duration_s": float, "distance_m": float, "energy_wh": float, "battery_used_pct": float,
        "legs": int, "legs_failed": list, "samples_total": int, "samples_reached": int,
        "lane_error_rms_m": float, "lane_error_p95_m": float, "max_off_path_m": float,
        "wheel_crossings": int, "planned_duration_s": float, "wall_s": float}  # fmt: skip


def _mission(tmp_path: Path) -> Path:
    lon, lat, dlon, dlat = 5.0, 52.0, 0.0004, 0.00025  # about 27 m by 28 m
    ring = [[lon, lat], [lon + dlon, lat], [lon + dlon, lat + dlat], [lon, lat + dlat], [lon, lat]]
    field = tmp_path / "field.geojson"
    field.write_text(json.dumps({"type": "Polygon", "coordinates": [ring]}))
    mission = tmp_path / "mission.json"
    assert main(["plan", str(field), *PLAN, "--out", str(mission)]) == 0
    return mission


def test_a_small_field_is_rehearsed_into_its_files(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    mission_path = _mission(tmp_path)
    mission = json.loads(mission_path.read_text())
    out = tmp_path / "rehearsal"
    assert main(["rehearse", str(mission_path), "--out", str(out)]) == 0
    text = capsys.readouterr().out
    n = len(mission["legs"])
    assert f"leg {n}/{n} rehearsed" in text and "rehearsed:" in text
    s = json.loads((out / "summary.json").read_text())
    for key, kind in KEYS.items():
        assert isinstance(s[key], kind), (key, s[key])
    st = mission["stats"]
    assert s["legs"] == n and s["legs_failed"] == []
    assert s["samples_total"] == st["samples"] == s["samples_reached"] > 0
    # against the plan: the same path, in about the planner's time
    assert abs(s["distance_m"] / st["path_length_m"] - 1) < 0.05
    assert abs(s["duration_s"] / s["planned_duration_s"] - 1) < 0.15
    assert s["planned_duration_s"] == pytest.approx(st["estimated_time_s"], abs=0.01)
    assert 0 < s["battery_used_pct"] < 10 and s["lane_error_rms_m"] < 0.03
    assert s["lane_error_p95_m"] <= s["max_off_path_m"] + 0.05
    with (out / "legs.csv").open() as f:
        rows = list(csv.DictReader(f))
    assert [int(r["seq"]) for r in rows] == list(range(n))
    assert {r["converged"] for r in rows} == {"1"}
    assert sum(float(r["energy_wh"]) for r in rows) == pytest.approx(s["energy_wh"], abs=0.05)
    assert float(rows[-1]["end_s"]) == pytest.approx(s["duration_s"], abs=0.1)
    damage = json.loads((out / "damage.geojson").read_text())
    assert damage["type"] == "FeatureCollection"
    assert all(f["geometry"]["type"] == "LineString" for f in damage["features"])
    path = json.loads((out / "path.geojson").read_text())
    lon, lat = path["features"][0]["geometry"]["coordinates"][0]
    assert 4.99 < lon < 5.01 and 51.99 < lat < 52.01  # WGS84, on the field
    assert (out / "rehearsal.png").read_bytes()[:4] == b"\x89PNG"


@pytest.mark.parametrize(
    ("args", "said"),
    [
        (["nowhere.json"], "nowhere.json: no such file"),
        (["{bad}", "--workers", "0"], "--workers: 0 is not in"),
        (["{bad}", "--row-spacing", "nan"], "--row-spacing"),
        (["{bad}", "--sensors", "harsher"], "--sensors: harsher"),
        (["{bad}", "--slope-deg", "95"], "--slope-deg: 95"),
        (["{notmission}"], "not a mission: frame: Field required"),
        (["{bad}", "--keep-out", "{notmission}"], "--keep-out"),
    ],
)
def test_bad_input_is_named(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], args: list[str], said: str
) -> None:
    bad = _mission(tmp_path)
    notmission = tmp_path / "x.json"
    notmission.write_text('{"type": "Point"}')
    argv = [a.format(bad=bad, notmission=notmission) for a in args]
    assert main(["rehearse", *argv, "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert said in err, err

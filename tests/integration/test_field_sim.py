"""`agbot field-sim`: planner, base bridge, a real Zenoh router and the simulated agent."""

from __future__ import annotations

import csv
import hashlib
import io
import json
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from agbot.cli import main
from agbot.field_sim import run_field_sim
from planner import plan_mission, read_field
from protocol.plan import CropSpec, SamplingSpec

FIELDS = Path(__file__).resolve().parents[1] / "data" / "fields"


def _rows(path: Path) -> list[dict[str, str]]:
    with path.open(newline="", encoding="utf-8") as f:
        return list(csv.DictReader(f))


def _check_outputs(out: Path, summary: dict[str, object], *, lossy: bool = False) -> None:
    mission = json.loads((out / "mission.json").read_text())
    n = len(mission["legs"])
    legs = _rows(out / "legs.csv")
    # the base's record equals the plan: every leg once, in order, each served once
    assert [int(r["seq"]) for r in legs] == list(range(n))
    assert all(r["completed_s"] != "" for r in legs)
    # a leg is served again only when its reply was lost
    assert all(int(r["attempts"]) >= 1 for r in legs)
    if not lossy:
        assert all(int(r["attempts"]) == 1 for r in legs)
    done = [float(r["completed_s"]) for r in legs]
    started = [float(r["started_s"]) for r in legs]
    assert all(a <= b for a, b in zip(started, done, strict=True))
    # round trips take no simulated time; an unanswered query costs a 0.5 s hold before its retry
    gap = 0.05 if not lossy else 5.0
    assert all(b <= a + gap for a, b in zip(done, started[1:], strict=False))
    # every sample photographed, once, at the end of its leg, and the stored bytes are intact
    samples = {w["id"]: w for w in mission["waypoints"] if w["kind"] == "sample"}
    photos = _rows(out / "photos.csv")
    assert sorted(p["sample_id"] for p in photos) == sorted(samples)
    for p in photos:
        w = samples[p["sample_id"]]
        assert int(p["seq"]) == w["seq"]
        assert abs(float(p["x"]) - w["x"]) < 0.15 and abs(float(p["y"]) - w["y"]) < 0.15
        data = (out / "photos" / f"{p['sample_id']}.png").read_bytes()
        assert hashlib.sha256(data).hexdigest() == p["sha256"] and len(data) == int(p["bytes"])
        assert np.asarray(Image.open(io.BytesIO(data))).shape == (480, 640, 3)
    tel = np.loadtxt(out / "telemetry.csv", delimiter=",", skiprows=1)
    assert tel.shape[0] > 100 and np.isfinite(tel).all()
    assert summary["completed"] and summary["record_equals_plan"]
    # it drove the plan: never far from the planned path, wheels in their lanes on the lanes
    # (with losses the vehicle brakes at a leg's end while the next leg is not in, and
    # overshoots the lane's end into the headland by up to its braking distance)
    off = summary["max_distance_from_planned_path_m"]["lane"]  # type: ignore[index]
    assert off < (0.06 if not lossy else 0.3)
    assert summary["wheel_lane_offset_m"]["max"] < 0.06  # type: ignore[index]
    assert summary["ticks_with_a_wheel_outside_the_field"] == 0
    assert summary["wheel_lane_offset_m"]["max"] < 0.06  # type: ignore[index]
    assert summary["every_sample_photographed"]


def _small_field(tmp_path: Path) -> Path:
    lon, lat, dlon, dlat = 5.0, 52.0, 0.0006, 0.0003  # about 41 m by 33 m
    ring = [[lon, lat], [lon + dlon, lat], [lon + dlon, lat + dlat], [lon, lat + dlat], [lon, lat]]
    field = tmp_path / "field.geojson"
    field.write_text(json.dumps({"type": "Polygon", "coordinates": [ring]}))
    return field


SMALL = ["--row-spacing", "0.5", "--sowing-direction-deg", "0", "--sample-spacing", "10"]


@pytest.mark.slow
def test_five_percent_of_messages_dropped_each_way_gives_the_same_records(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    field = _small_field(tmp_path)
    clean, lossy = tmp_path / "clean", tmp_path / "lossy"
    faults = tmp_path / "faults.json"
    faults.write_text(json.dumps({"drop_rate": 0.05, "seed": 3}))
    assert main(["field-sim", str(field), *SMALL, "--out", str(clean)]) == 0
    assert (
        main(["field-sim", str(field), *SMALL, "--faults", str(faults), "--out", str(lossy)]) == 0
    )
    assert "messages dropped" in capsys.readouterr().out
    summary = json.loads((lossy / "summary.json").read_text())
    assert summary["messages_dropped"] > 20
    _check_outputs(lossy, summary, lossy=True)
    a, b = _rows(clean / "legs.csv"), _rows(lossy / "legs.csv")
    assert [r["seq"] for r in a] == [r["seq"] for r in b]
    assert sum(int(r["attempts"]) for r in b) > len(b)  # some replies were lost and re-served
    pa, pb = _rows(clean / "photos.csv"), _rows(lossy / "photos.csv")
    assert [r["sample_id"] for r in pa] == [r["sample_id"] for r in pb]


@pytest.mark.slow
def test_base_restarted_mid_mission_resumes_at_the_next_undone_leg(tmp_path: Path) -> None:
    field = _small_field(tmp_path)
    faults = tmp_path / "faults.json"
    faults.write_text(json.dumps({"base_restarts": [30.0, 95.5, 160.0]}))
    out = tmp_path / "run"
    assert main(["field-sim", str(field), *SMALL, "--faults", str(faults), "--out", str(out)]) == 0
    summary = json.loads((out / "summary.json").read_text())
    assert summary["base_restarts"] == 3
    _check_outputs(out, summary)  # every leg once and served once: nothing lost or repeated
    events = _rows(out / "events.csv")
    assert sum(e["kind"] == "fault" for e in events) == 3


@pytest.mark.parametrize(
    ("content", "message"),
    [
        ({"link_cuts": [[20, 10]]}, "link_cuts: Value error, window [20.0, 10.0]"),
        ({"gps_outages": [[5, "x"]]}, "gps_outages.0.1"),
        ({"agent_restarts": [-1]}, "agent_restarts"),
        ({"drop_rate": 1.5}, "drop_rate"),
        ({"drop_rat": 0.1}, "drop_rat"),
        ([0.1], "expected a JSON object"),
    ],
)
def test_bad_faults_name_the_problem(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], content: object, message: str
) -> None:
    faults = tmp_path / "faults.json"
    faults.write_text(json.dumps(content))
    code = main(["field-sim", "nowhere.wkt", *SMALL, "--faults", str(faults), "--out", "x"])
    err = capsys.readouterr().err
    assert code == 2 and message in err and err.startswith("agbot: --faults:")


def test_cli_runs_a_small_field_end_to_end(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    lon, lat, dlon, dlat = 5.0, 52.0, 0.0006, 0.0003  # about 41 m by 33 m
    ring = [[lon, lat], [lon + dlon, lat], [lon + dlon, lat + dlat], [lon, lat + dlat], [lon, lat]]
    field = tmp_path / "field.geojson"
    field.write_text(json.dumps({"type": "Polygon", "coordinates": [ring]}))
    out = tmp_path / "run"
    code = main(
        [
            "field-sim",
            str(field),
            "--row-spacing",
            "0.5",
            "--sowing-direction-deg",
            "0",
            "--sample-spacing",
            "10",
            "--sample-every-lanes",
            "5",
            "--out",
            str(out),
        ]
    )
    text = capsys.readouterr().out
    assert code == 0, text
    assert "completed" in text and "(equal to the plan)" in text
    summary = json.loads((out / "summary.json").read_text())
    _check_outputs(out, summary)
    events = _rows(out / "events.csv")
    assert events[0]["kind"] == "start" and events[-1]["detail"].endswith("-> done")
    assert summary["events_received_by_base"] == len(events)


@pytest.mark.slow
def test_nl_field_188_mission_completes_with_every_sample_photographed(tmp_path: Path) -> None:
    """A sampling mission (the default): only the lanes with samples, every sample
    photographed, the base's record the plan, and the time the planner said."""
    fld = read_field(FIELDS / "nl_field_188.wkt")
    plan = plan_mission(
        fld,
        CropSpec(row_spacing=0.5, sowing_direction_deg=0.0),
        sampling=SamplingSpec(spacing_m=20.0, every_lanes=4),
    )
    st = plan.mission.stats
    assert st.mode == "sampling" and st.lanes_driven is not None
    assert st.lanes_driven < st.lanes / 3
    summary = run_field_sim(plan, tmp_path, row_spacing=0.5, report=lambda m: None)
    assert summary.samples_planned == len(plan.samples) == 85
    _check_outputs(tmp_path, summary.as_json())
    assert abs(st.estimated_time_s / summary.simulated_s - 1.0) < 0.05

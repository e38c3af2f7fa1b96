"""`agbot` command line: the contract other tools depend on, and its error messages."""

import csv
import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from agbot.cli import main
from vehicle_agent.sim.replay import OUTPUT_COLUMNS

REPO = Path(__file__).resolve().parents[1]
SCENARIOS = REPO / "vehicle_agent" / "sim" / "scenarios"


def write_inputs(path, rows, header="t,V1,V2,V3,V4,beta1,beta2"):
    path.write_text(header + "\n" + "\n".join(",".join(str(v) for v in r) for r in rows) + "\n")


def read_csv(path):
    with path.open() as f:
        r = csv.reader(f)
        head = next(r)
        return head, np.array([[float(v) for v in row] for row in r])


def test_replay_straight_run_matches_5_11(tmp_path):
    """Equal voltages, wheels straight: the speed settles at (5.11) with static friction."""
    rows = [(t * 0.5, 2.0, 2.0, 2.0, 2.0, 0.0, 0.0) for t in range(41)]
    write_inputs(tmp_path / "in.csv", rows)
    assert main(["replay", str(tmp_path / "in.csv"), "--out", str(tmp_path / "out.csv")]) == 0
    head, out = read_csv(tmp_path / "out.csv")
    assert tuple(head) == OUTPUT_COLUMNS
    assert out.shape == (41, 14)
    np.testing.assert_allclose(out[:, 0], [r[0] for r in rows])
    v_ss = 0.23 * (18.2 * 2.0 - 11.6) / 6.5
    assert out[-1, 4] == pytest.approx(v_ss, rel=1e-4)
    assert out[-1, 10] == pytest.approx(v_ss / 0.23, rel=1e-4)  # phidot1
    # friction off: faster
    assert (
        main(
            [
                "replay",
                str(tmp_path / "in.csv"),
                "--out",
                str(tmp_path / "o2.csv"),
                "--static-friction",
                "off",
            ]
        )
        == 0
    )
    assert read_csv(tmp_path / "o2.csv")[1][-1, 4] == pytest.approx(
        0.23 * 18.2 * 2.0 / 6.5, rel=1e-4
    )


def test_replay_start_pose_and_crab(tmp_path):
    """Start pose from the first row; wheels 1, 2 at -pi/2 (thesis fig. 5.7, t = 70 s): the
    vehicle crabs to its right, wheels 3 and 4 parallel."""
    b = -math.pi / 2
    rows = [(t * 0.5, 2.0, 2.0, 2.0, 2.0, b, b, 5.0, 6.0, 0.5) for t in range(11)]
    write_inputs(tmp_path / "in.csv", rows, header="t,V1,V2,V3,V4,beta1,beta2,x,y,theta")
    assert main(["replay", str(tmp_path / "in.csv"), "--out", str(tmp_path / "out.csv")]) == 0
    _, out = read_csv(tmp_path / "out.csv")
    assert out[0, 1:4] == pytest.approx([5.0, 6.0, 0.5])
    mod_pi = np.remainder(out[-1, 6:10] - b + math.pi / 2, math.pi) - math.pi / 2
    np.testing.assert_allclose(mod_pi, 0.0, atol=1e-7)
    d = np.array([out[-1, 1] - 5.0, out[-1, 2] - 6.0])
    assert math.atan2(d[1], d[0]) == pytest.approx(0.5 - math.pi / 2, abs=1e-6)
    assert out[-1, 5] == pytest.approx(0.0, abs=1e-9)


@pytest.mark.parametrize(
    ("content", "message"),
    [
        ("t,V1,V2,V3,V4,beta1\n0,1,1,1,1,0\n1,1,1,1,1,0\n", "missing column(s) beta2"),
        (
            "t,V1,V2,V3,V4,beta1,beta2\n0,1,1,1,1,0,0\n1,1,x,1,1,0,0\n",
            "line 3, column V2: 'x' is not a number",
        ),
        (
            "t,V1,V2,V3,V4,beta1,beta2\n0,1,1,1,1,0,0\n0,1,1,1,1,0,0\n",
            "line 3, column t: times must increase",
        ),
        ("t,V1,V2,V3,V4,beta1,beta2\n0,1,1,1,1,0,0\n", "need at least two data rows"),
        (
            "t,V1,V2,V3,V4,beta1,beta2\n0,1,1,1,1,0,nan\n1,1,1,1,1,0,0\n",
            "column beta2: 'nan' is not finite",
        ),
    ],
)
def test_replay_bad_input_names_the_problem(tmp_path, capsys, content, message):
    (tmp_path / "in.csv").write_text(content)
    assert main(["replay", str(tmp_path / "in.csv"), "--out", str(tmp_path / "out.csv")]) == 2
    assert message in capsys.readouterr().err
    assert not (tmp_path / "out.csv").exists()


def test_replay_missing_file_and_bad_params(tmp_path, capsys):
    assert main(["replay", str(tmp_path / "nope.csv"), "--out", str(tmp_path / "o.csv")]) == 2
    assert "cannot read" in capsys.readouterr().err
    write_inputs(tmp_path / "in.csv", [(0, 1, 1, 1, 1, 0, 0), (1, 1, 1, 1, 1, 0, 0)])
    (tmp_path / "p.toml").write_text("r_w = -0.2\n")
    assert (
        main(
            [
                "replay",
                str(tmp_path / "in.csv"),
                "--out",
                str(tmp_path / "o.csv"),
                "--params",
                str(tmp_path / "p.toml"),
            ]
        )
        == 2
    )
    assert "r_w" in capsys.readouterr().err


def test_params_file_changes_the_model(tmp_path):
    write_inputs(tmp_path / "in.csv", [(t, 2.0, 2.0, 2.0, 2.0, 0.0, 0.0) for t in range(21)])
    (tmp_path / "p.json").write_text(json.dumps({"r_w": 0.3}))
    main(
        [
            "replay",
            str(tmp_path / "in.csv"),
            "--out",
            str(tmp_path / "o.csv"),
            "--params",
            str(tmp_path / "p.json"),
        ]
    )
    assert read_csv(tmp_path / "o.csv")[1][-1, 4] == pytest.approx(
        0.3 * (18.2 * 2 - 11.6) / 6.5, rel=1e-3
    )


def test_sim_writes_telemetry_summary_and_plots(tmp_path):
    out = tmp_path / "run"
    assert main(["sim", str(SCENARIOS / "fig7_3_point.json"), "--out", str(out), "--plot"]) == 0
    head, tel = read_csv(out / "telemetry.csv")
    assert head == [
        "t",
        "x",
        "y",
        "theta",
        "v",
        "omega",
        "beta1",
        "beta2",
        "beta3",
        "beta4",
        "kd",
        "p1",
        "p_i",
        "leg",
        "x_est",
        "y_est",
        "theta_est",
    ]
    assert tel[1, 0] - tel[0, 0] == pytest.approx(0.02)  # at the control rate
    s = json.loads((out / "summary.json").read_text())
    assert s["legs"][0]["end_s"] is not None
    assert s["final_pose"]["error_m"] < 0.1
    for png in ("path.png", "timeseries.png"):
        assert (out / png).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


@pytest.mark.parametrize(
    ("scenario", "message"),
    [
        ({"duration_s": 10}, "legs: Field required"),
        ({"duration_s": -1, "legs": [{"type": "point", "target": {"x": 0, "y": 0}}]}, "duration_s"),
        (
            {
                "duration_s": 10,
                "legs": [{"type": "line", "origin": {"x": 0, "y": 0}, "heading": 0, "length": 0}],
            },
            "length",
        ),
        ({"duration_s": 10, "legs": [{"type": "hop"}]}, "leg type must be one of"),
        (
            {
                "duration_s": 10,
                "sensors": "perfect",
                "legs": [{"type": "point", "target": {"x": 0, "y": 0}}],
            },
            "sensors",
        ),
    ],
)
def test_sim_bad_scenario_names_the_field(tmp_path, capsys, scenario, message):
    (tmp_path / "s.json").write_text(json.dumps(scenario))
    assert main(["sim", str(tmp_path / "s.json"), "--out", str(tmp_path / "o")]) == 2
    assert message in capsys.readouterr().err


def test_sim_not_json(tmp_path, capsys):
    (tmp_path / "s.json").write_text("{oops")
    assert main(["sim", str(tmp_path / "s.json"), "--out", str(tmp_path / "o")]) == 2
    assert "not valid JSON: line 1" in capsys.readouterr().err


def test_console_script_is_installed():
    exe = Path(sys.executable).with_name("agbot")
    r = subprocess.run([str(exe), "--help"], capture_output=True, text=True, check=True)
    assert "replay" in r.stdout and "sim" in r.stdout and "demo" in r.stdout


def test_plan_plot_and_tiles_write_their_files(tmp_path: Path) -> None:
    from PIL import Image

    from agbot.cli import main
    from server.tiles import MBTiles
    from tests.helpers.rasters import checker_geotiff

    field = Path(__file__).resolve().parents[1] / "agbot" / "fields" / "demo_plot.geojson"
    png = tmp_path / "plan.png"
    args = [str(field), "--row-spacing", "0.5", "--sowing-direction-deg", "0"]
    assert main(["plan", *args, "--out", str(tmp_path / "m.json"), "--plot", str(png)]) == 0
    assert Image.open(png).size[0] > 800
    assert main(["plan", *args, "--out", str(tmp_path / "m.json"), "--plot", "x.jpg"]) == 2
    src = checker_geotiff(tmp_path / "o.tif", lon=5.665, lat=51.985, size_m=200.0, px=2.0)
    out = tmp_path / "base.mbtiles"
    assert main(["tiles", str(src), "--out", str(out)]) == 0
    assert MBTiles(out).info.max_zoom == 16
    assert main(["tiles", str(src), "--out", str(out), "--max-zoom", "21", "--max-tiles", "5"]) == 2

"""The built wheel, installed where no repository is around it, runs on its package data."""

from __future__ import annotations

import shutil
import subprocess
import sys
import sysconfig
import zipfile
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
# what the wheel is built from: pyproject.toml names the packages, README.md is its readme
SOURCES = ["pyproject.toml", "README.md", "agbot", "protocol", "geo", "planner",
           "vehicle_agent", "viz", "server"]  # fmt: skip


def _build_wheel(tmp: Path) -> Path:
    """The wheel, built from a copy of the sources (the build writes nothing in the tree)."""
    src = tmp / "src"
    src.mkdir()
    ignore = shutil.ignore_patterns("__pycache__", "*.egg-info", "_accel*", "*.so")
    for name in SOURCES:
        if (REPO / name).is_dir():
            shutil.copytree(REPO / name, src / name, ignore=ignore)
        else:
            shutil.copy(REPO / name, src / name)
    subprocess.run(
        [sys.executable, "-m", "pip", "wheel", "--quiet", "--no-deps", "--no-build-isolation",
         "--wheel-dir", str(tmp / "dist"), str(src)],
        check=True, capture_output=True, text=True,
    )  # fmt: skip
    (wheel,) = (tmp / "dist").glob("agbot-*.whl")
    return wheel


def test_an_installed_wheel_runs_the_offline_demo_on_its_own_data(tmp_path: Path) -> None:
    wheel = _build_wheel(tmp_path)
    names = zipfile.ZipFile(wheel).namelist()
    for data in ("agbot/fields/demo_plot.geojson", "agbot/fields/nl_field_188.wkt",
                 "vehicle_agent/sim/scenarios/fig7_17_four_rows.json",
                 "server/migrations/script.py.mako"):  # fmt: skip
        assert data in names, data
    target = tmp_path / "site"
    subprocess.run(
        [sys.executable, "-m", "pip", "install", "--quiet", "--no-deps", "--no-index",
         "--target", str(target), str(wheel)],
        check=True, capture_output=True, text=True,
    )  # fmt: skip
    # -S: no site processing, so neither this checkout's editable install nor any .pth file
    # is on the path; the dependencies come from this environment's site-packages
    env = {"PYTHONPATH": f"{target}:{sysconfig.get_paths()['purelib']}", "MPLBACKEND": "Agg"}
    run = tmp_path / "elsewhere"
    run.mkdir()
    r = subprocess.run(
        [sys.executable, "-S", "-m", "agbot", "demo", "--offline", "--field", "", "--out", "out"],
        cwd=run, env=env, capture_output=True, text=True, timeout=600, check=False,
    )  # fmt: skip
    assert r.returncode == 0, r.stdout + r.stderr
    shipped = target / "vehicle_agent" / "sim" / "scenarios" / "fig7_17_four_rows.json"
    assert f"simulating {shipped}:" in r.stdout
    assert str(REPO) not in r.stdout + r.stderr
    assert (run / "out" / "path.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"

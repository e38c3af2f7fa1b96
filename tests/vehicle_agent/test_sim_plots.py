"""`agbot sim --plot`'s figures say what they show: a title, each leg reached named by its
number and kind, and a legend entry for every kind of line drawn."""

from __future__ import annotations

import json
from pathlib import Path

import matplotlib.pyplot as plt
import pytest
from matplotlib.figure import Figure

from vehicle_agent.sim.plots import path_figure, plot_path, plot_timeseries, timeseries_figure
from vehicle_agent.sim.scenario import Scenario
from vehicle_agent.sim.simulator import SimResult, run_scenario

SCENARIOS = Path(__file__).resolve().parents[2] / "vehicle_agent" / "sim" / "scenarios"


@pytest.fixture(scope="module")
def four_rows() -> SimResult:
    """The thesis's four-row example: lanes, a semicircle and point moves."""
    data = json.loads((SCENARIOS / "fig7_17_four_rows.json").read_text())
    return run_scenario(Scenario.model_validate(data))


def _texts(fig: Figure) -> list[str]:
    return [t.get_text() for ax in fig.axes for t in ax.texts]


def test_the_path_has_a_title_named_legs_and_a_legend(four_rows: SimResult) -> None:
    fig = path_figure(four_rows)
    ax = fig.axes[0]
    assert ax.get_title().startswith("Thesis fig. 7.17") and "legs numbered" in ax.get_title()
    legend = ax.get_legend()
    assert legend is not None
    labels = {t.get_text() for t in legend.get_texts()}
    kinds = {type(leg.potential).__name__ for leg in four_rows.legs}
    assert {"centre path", "heading"} <= labels
    assert ("lane (reference line)" in labels) == ("LinePotential" in kinds)
    assert ("arc (reference circle)" in labels) == ("ArcPotential" in kinds)
    assert ("target pose" in labels) == ("PointPotential" in kinds)
    # every leg the vehicle reached, by number and kind, once
    names = _texts(fig)
    want = [f"{r.index + 1} {r.kind}" for r in four_rows.leg_records]
    assert len(want) >= 3 and sorted(names) == sorted(want)
    plt.close(fig)


def test_the_timeseries_has_titles_a_legend_per_axes_and_the_legs(four_rows: SimResult) -> None:
    fig = timeseries_figure(four_rows)
    assert fig.get_suptitle().startswith("Thesis fig. 7.17")
    top, speed, kd = fig.axes[:3]
    # the top axes' legend holds its twin's heading error too
    top_legend = top.get_legend()
    assert top_legend is not None
    assert {t.get_text() for t in top_legend.get_texts()} == {
        "position / worst wheel lane error [m]",
        "heading error [deg]",
    }
    for ax in (speed, kd):
        assert ax.get_legend() is not None and ax.get_title(loc="left")
    assert sorted(_texts(fig)) == sorted(f"{r.index + 1} {r.kind}" for r in four_rows.leg_records)
    plt.close(fig)


def test_the_pngs_are_written(four_rows: SimResult, tmp_path: Path) -> None:
    plot_path(four_rows, tmp_path / "path.png")
    plot_timeseries(four_rows, tmp_path / "timeseries.png")
    for name in ("path.png", "timeseries.png"):
        assert (tmp_path / name).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"

"""`bench.issue14` runs and reports: one seed and one point run, so the bench cannot break
silently (its report crashed with a KeyError until it was fixed)."""

from __future__ import annotations

from bench.issue14 import GOALS, POINT_GOALS, report, run


def test_the_issue14_report_runs_on_one_seed_and_one_point_run() -> None:
    # (7, 2): the point run the heading goal missed on (0.279 deg)
    res = run(seeds=(1,), point_runs=((7, 2),))
    text = report(res)
    assert "of 1 seeds" in text and "1 runs" in text
    for key in [*GOALS, *POINT_GOALS, "controller + estimator step"]:
        assert key in text
    assert res["step_us"] > 0.0
    for key, goal in POINT_GOALS.items():
        assert res["point"][key] <= goal

"""`bench.rehearsal --quick` runs and prints its figures; on the tiny field the rehearsal
agrees with `agbot field-sim` within the issue's bounds (3 % duration, 20 % lane RMS)."""

from __future__ import annotations

from bench import rehearsal


def test_the_quick_bench_runs_and_the_rehearsal_matches_field_sim() -> None:
    r = rehearsal.run(quick=True)
    text = rehearsal.report(r)
    assert "steps/s" in text and "field-sim" in text
    (h,) = r["honesty"]
    assert abs(h["rehearsal_s"] / h["field_sim_s"] - 1) < 0.03
    assert abs(h["rehearsal_lane_rms_m"] / h["field_sim_lane_rms_m"] - 1) < 0.2
    assert h["rehearsal_samples"] == h["field_sim_samples"] == h["samples"]
    for s in r["speed"]:
        for w in (1, 2):
            assert s[f"workers_{w}"]["steps"] > 0 and s[f"workers_{w}"]["legs_failed"] == 0

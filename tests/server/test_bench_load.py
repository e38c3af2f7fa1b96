"""`python -m bench.load --quick` runs and says its figures (a real server, real clients)."""

from __future__ import annotations

import pytest

from bench import load


def test_the_quick_load_bench_runs_and_prints_its_figures(
    capsys: pytest.CaptureFixture[str],
) -> None:
    load.main(["--quick"])
    out = capsys.readouterr().out
    assert "sqlite: GET /jobs p50" in out and "/health p99" in out
    assert "errors 0" in out  # a light load: no request failed
    assert "planned" in out and "other []" in out  # each preview planned or refused, no 500

"""The plans of the repository's fields, byte for byte as they were written before a refactor.

A change that means to change plans rewrites them (`python -m tests.helpers.golden`) and says
why in its commit; any other difference is a regression.
"""

from __future__ import annotations

import json

import pytest

from tests.helpers.golden import CASES, Case, plan_bytes, read_golden, sha


def _first_difference(a: bytes, b: bytes) -> str:
    la, lb = a.decode().splitlines(), b.decode().splitlines()
    for k, (x, y) in enumerate(zip(la, lb, strict=False)):
        if x != y:
            return f"line {k + 1}: {x[:120]!r} != {y[:120]!r}"
    return f"{len(la)} lines != {len(lb)} lines"


@pytest.mark.parametrize("case", CASES, ids=lambda c: c.name)
def test_plan_is_byte_identical_to_the_golden_one(case: Case) -> None:
    mission, geojson = plan_bytes(case)
    want_mission, want_geojson = read_golden(case)
    assert sha(mission) == sha(want_mission), _first_difference(mission, want_mission)
    assert sha(geojson) == sha(want_geojson), _first_difference(geojson, want_geojson)
    # and the mission is what it says it is: its id is its content's hash
    assert json.loads(mission)["mission_id"] == json.loads(want_mission)["mission_id"]

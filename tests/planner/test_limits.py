"""Plan limits: estimated before anything is built, refusals naming the input, and the
estimates bounding what a plan really makes."""

from __future__ import annotations

import time

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from planner import FieldError, local_polygon, plan_mission
from planner.lanes import rows_per_lane
from planner.limits import Deadline, PlanLimits, PlanTimeoutError
from protocol import VehicleParams
from protocol.plan import SamplingSpec
from tests.helpers.plans import crop

P = VehicleParams()
HA10 = local_polygon([(0, 0), (400, 0), (400, 250), (0, 250)])
HA50 = local_polygon(
    [(0, 0), (1000, 0), (1000, 700), (750, 700), (750, 300), (250, 300), (250, 700), (0, 700)]
)


def test_a_tiny_row_spacing_is_refused_at_once_naming_it() -> None:
    t0 = time.process_time()
    with pytest.raises(FieldError) as e:
        plan_mission(HA10, crop(spacing=1e-9))
    assert e.value.loc == ("row_spacing",)
    assert "limit" in str(e.value)
    assert time.process_time() - t0 < 1.0  # nothing was built (a build takes hours)


def test_the_track_over_row_spacing_check_is_absolute() -> None:
    # 1e-6 relative to n accepted any spacing once n was large: 1.3e-9 on a 1 m track
    with pytest.raises(FieldError):
        rows_per_lane(1.0, 1.3e-9 * 1.0000037)
    assert rows_per_lane(1.0, 1 / 3) == 3
    with pytest.raises(FieldError):
        rows_per_lane(1.0, 0.3334)


def test_a_dense_sample_design_is_refused_naming_the_spacing() -> None:
    with pytest.raises(FieldError) as e:
        PlanLimits().check(HA10, crop(), track=P.track, sampling=SamplingSpec(spacing_m=0.01))
    assert e.value.loc == ("sampling", "spacing_m")


def test_farm_scale_plans_fit_under_the_defaults() -> None:
    lim = PlanLimits()
    e50 = lim.check(HA50, crop(spacing=1.0), track=P.track, sampling=None)
    e10 = lim.check(HA10, crop(), track=P.track, sampling=SamplingSpec(every_lanes=2))
    # comfortably: at most half of each limit
    assert e50.lanes <= lim.max_lanes / 2 and e50.legs <= lim.max_legs / 2
    assert e10.samples <= lim.max_samples / 2


def test_a_plan_over_its_time_budget_is_refused() -> None:
    with pytest.raises(PlanTimeoutError) as e:
        plan_mission(HA10, crop(spacing=1.0), limits=PlanLimits(time_budget_s=0.0))
    assert "budget" in str(e.value)
    Deadline.after(60.0).check("anything")  # within its budget: nothing


@settings(max_examples=12, deadline=None)
@given(
    w=st.floats(30.0, 120.0),
    h=st.floats(30.0, 120.0),
    direction=st.floats(0.0, 180.0),
    spacing=st.sampled_from([0.25, 0.5, 1.0]),
    sample_m=st.floats(3.0, 30.0),
    every=st.integers(1, 4),
)
def test_the_estimates_bound_what_the_plan_makes(
    w: float, h: float, direction: float, spacing: float, sample_m: float, every: int
) -> None:
    fld = local_polygon([(0, 0), (w, 0), (w, h), (0, h)])
    spec = SamplingSpec(spacing_m=sample_m, every_lanes=every)
    c = crop(direction=direction, spacing=spacing, headland=4.0)
    est = PlanLimits().check(fld, c, track=P.track, sampling=spec)
    plan = plan_mission(fld, c, sampling=spec)
    assert len(plan.layout.rows) <= est.rows
    assert len(plan.layout.lanes) <= est.lanes
    assert len(plan.samples) <= est.samples
    assert len(plan.mission.legs) <= est.legs

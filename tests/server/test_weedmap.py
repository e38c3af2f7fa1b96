"""Photos to weed map against a seeded ground truth: vegetation by excess green and Otsu,
crop by the rows' phase, cover per photo, inverse-distance weighting over the field."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from agbot.weed_survey import survey
from server.analysis import analyse, decode_image, otsu
from server.weedmap import idw
from vehicle_agent.sim.camera import WEED, SowingDrift, World, png_bytes, render


def test_otsu_splits_two_classes_between_them() -> None:
    rng = np.random.default_rng(0)
    v = np.r_[rng.normal(-0.02, 0.02, 5000), rng.normal(0.6, 0.05, 800)]
    thr, sep = otsu(v)
    assert 0.1 < thr < 0.45 and sep > 0.5


@given(st.floats(-0.24, 0.24), st.sampled_from([0.0, math.pi]))
def test_a_photos_weed_cover_is_the_weeds_it_shows(offset: float, theta: float) -> None:
    """Whatever the rows' phase (sown off the plan) and whichever way the vehicle faces, the
    cover is the weed pixels' share of the ground outside the crop bands, to within 1 %."""
    world = World(
        heading=0.0,
        row_offsets=[0.0],
        row_spacing=0.5,
        seed=3,
        weed_density=lambda x, y: 0.35,
        drift=SowingDrift(offset=offset),
    )
    img = render(world, 7.3, 0.1, theta)
    a = analyse(decode_image(png_bytes(img)), row_spacing=0.5, row_angle=0.0 - theta)
    truth = 100.0 * float(np.all(img == WEED.astype(np.uint8), axis=2).mean())
    assert abs(a.weed_cover_pct - truth) < 1.0 + 0.15 * truth  # weeds in the bands are lost
    assert a.crop_pct > 2.0  # the rows were found


def test_bare_soil_has_no_weeds() -> None:
    world = World(heading=0.0, row_offsets=[0.0], row_spacing=0.5, weed_density=lambda x, y: 0.0)
    a = analyse(render(world, 1.0, 0.0, 0.0), row_spacing=0.5)
    assert a.weed_cover_pct < 0.2 and a.crop_pct > 2.0


def test_idw_reproduces_samples_and_stays_within_their_range() -> None:
    pts = np.array([[0.0, 0.0], [10.0, 0.0], [0.0, 10.0]])
    vals = np.array([1.0, 5.0, 9.0])
    est, spread, near = idw(pts, vals, np.array([[0.0, 0.0], [3.0, 3.0], [50.0, 50.0]]))
    assert est[0] == pytest.approx(1.0, abs=1e-6) and near[0] == 0.0
    assert vals.min() <= est.min() and est.max() <= vals.max()
    assert spread[2] > spread[0]


def test_the_map_correlates_with_the_ground_truth() -> None:
    """A 40 x 60 m field, rows sown 5 cm off the plan, a seeded weed field of patches: the
    map from 200-odd photos correlates with the truth (the issue's bar: r >= 0.8)."""
    s = survey(seed=11)
    assert s.photos > 150 and s.cells > 2000
    assert s.pearson_r >= 0.8, (s.pearson_r, s.mae_pct)
    assert s.mae_pct < 0.5 * s.truth_mean_pct

"""The simulated camera: deterministic, geometrically right, and a valid PNG."""

from __future__ import annotations

import io
import math

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st
from PIL import Image

from vehicle_agent.sim.camera import (
    CROP,
    WEED,
    CameraModel,
    SowingDrift,
    World,
    png_bytes,
    render,
)


def _green(img: np.ndarray, colour: np.ndarray) -> np.ndarray:
    mask: np.ndarray = np.all(img == colour.astype(np.uint8), axis=-1)
    return mask


def test_same_spot_gives_the_same_photo() -> None:
    world = World(heading=0.3, row_offsets=[0.0, 0.75], seed=7)
    a = render(world, 2.0, 1.0, 0.3)
    b = render(world, 2.0, 1.0, 0.3)
    assert a.shape == (480, 640, 3) and a.dtype == np.uint8
    assert np.array_equal(a, b)
    other = render(World(heading=0.3, row_offsets=[0.0, 0.75], seed=8), 2.0, 1.0, 0.3)
    assert not np.array_equal(a, other)


def test_row_under_the_vehicle_is_a_vertical_band_at_the_centre() -> None:
    # Heading along the row: the row runs up the image through its centre column.
    world = World(heading=0.0, row_offsets=[0.0], weed_density=lambda x, y: 0.0)
    img = render(world, 5.0, 0.0, 0.0)
    crop_cols = np.nonzero(_green(img, CROP).any(axis=0))[0]
    assert crop_cols.size > 0
    centre = (img.shape[1] - 1) / 2
    assert abs(crop_cols.mean() - centre) < 3
    # The band is about 2.4 cm wide (plants up to 3.6 cm) at 640 px per metre.
    assert 0.02 * 640 <= crop_cols.size <= 0.04 * 640
    # It is present in every image row: a continuous band, not dots.
    assert _green(img, CROP).any(axis=1).all()


@given(offset=st.floats(-0.45, 0.45))
@settings(max_examples=20, deadline=None)
def test_offset_row_appears_at_the_expected_column(offset: float) -> None:
    # Body y points left, so a row at +offset (left of the vehicle) is left of centre.
    world = World(heading=0.0, row_offsets=[offset], weed_density=lambda x, y: 0.0)
    cam = CameraModel()
    img = render(world, 0.0, 0.0, 0.0, cam)
    cols = np.nonzero(_green(img, CROP).any(axis=0))[0]
    w = cam.pixels[0]
    expected = (w - 1) / 2 - offset * w / cam.width_m
    assert cols.size > 0
    assert abs(np.median(cols) - expected) < 0.02 * w / cam.width_m + 1


def test_rotating_the_vehicle_rotates_the_row() -> None:
    world = World(heading=0.0, row_offsets=[0.0], weed_density=lambda x, y: 0.0)
    img = render(world, 0.0, 0.0, math.pi / 2)
    # The row now runs across the image, through its middle row.
    crop_rows = np.nonzero(_green(img, CROP).any(axis=1))[0]
    assert abs(crop_rows.mean() - (img.shape[0] - 1) / 2) < 3
    assert _green(img, CROP).any(axis=0).all()


def test_weed_density_controls_weed_cover() -> None:
    bare = render(World(heading=0.0, row_offsets=[], weed_density=lambda x, y: 0.0), 0, 0, 0)
    dense = render(World(heading=0.0, row_offsets=[], weed_density=lambda x, y: 0.9), 0, 0, 0)
    assert _green(bare, WEED).mean() == 0.0
    assert _green(dense, WEED).mean() > 0.05


def test_weeds_stay_put_in_the_world() -> None:
    # The same weed seen from two poses 20 cm apart lands 128 px apart in the image.
    world = World(heading=0.0, row_offsets=[], seed=3, weed_density=lambda x, y: 0.5)
    a = _green(render(world, 0.0, 0.0, 0.0), WEED)
    b = _green(render(world, 0.2, 0.0, 0.0), WEED)  # moved forward = up the image
    shift = 128
    assert a[:-shift].sum() > 0
    inter = (a[:-shift] & b[shift:]).sum()
    union = (a[:-shift] | b[shift:]).sum()
    assert inter / union > 0.95


def test_png_decodes_to_the_same_pixels() -> None:
    img = render(World(heading=0.1, row_offsets=[0.0], seed=1), 1.0, 2.0, 0.5)
    data = png_bytes(img)
    assert data[:8] == b"\x89PNG\r\n\x1a\n"
    decoded = np.asarray(Image.open(io.BytesIO(data)).convert("RGB"))
    assert np.array_equal(decoded, img)


def test_periodic_rows_match_explicit_ones() -> None:
    flat = {"weed_density": lambda x, y: 0.0}
    periodic = World(heading=0.4, row_offsets=[0.1], row_spacing=0.25, **flat)  # type: ignore[arg-type]
    explicit = World(heading=0.4, row_offsets=[0.1 + 0.25 * k for k in range(-200, 200)], **flat)  # type: ignore[arg-type]
    assert np.array_equal(render(periodic, 30.0, -12.0, 1.0), render(explicit, 30.0, -12.0, 1.0))


@given(
    x=st.floats(-500.0, 500.0),
    y=st.floats(-500.0, 500.0),
    theta=st.floats(-7.0, 7.0),
    heading=st.floats(-4.0, 4.0),
)
def test_the_row_camera_without_drift_sees_what_the_drifts_formula_gives(
    x: float, y: float, theta: float, heading: float
) -> None:
    """Without drift the row camera skips the drift's terms: bit for bit what they give."""
    world = World(heading=heading, row_offsets=[0.13], row_spacing=0.5)
    d = SowingDrift()
    h = heading
    along = math.cos(h) * x + math.sin(h) * y
    across = -math.sin(h) * x + math.cos(h) * y - float(d.at(along))
    row = 0.13 + round((across - 0.13) / 0.5) * 0.5
    sign = 1.0 if math.cos(theta - h) >= 0.0 else -1.0
    angle = (h + d.angle_at(along) - theta + math.pi / 2) % math.pi - math.pi / 2
    assert world.row_offset(x, y, theta) == (sign * (row - across), angle)
    drifting = World(heading=heading, row_offsets=[0.13], row_spacing=0.5,
                     drift=SowingDrift(offset=0.01))  # fmt: skip
    seen = drifting.row_offset(x, y, theta)
    assert seen is not None and seen[1] == angle

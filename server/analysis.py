"""A sample photo's weed cover: vegetation by colour, crop by where the rows lie, weeds the rest.

1. Vegetation: the excess-green index ExG = 2g - r - b on chromatic coordinates (r + g + b =
   1), thresholded by Otsu's method (the threshold that best separates its histogram in two).
   An image with no bimodal histogram (bare soil, or all leaves) keeps a fixed threshold.
2. Crop: the rows run along the lane the photo was taken on, `row_spacing` apart, at an
   angle known from the vehicle's heading; only their phase across the image is unknown (the
   rows as sown may be off the plan). It is found as the phase that puts most vegetation within
   `crop_band_m` of a row line; vegetation within that band is crop.
3. Weeds: the vegetation outside the crop bands; cover = weed pixels / pixels outside the bands.

The camera looks straight down; its footprint is `width_m` across the image (the simulated
camera's 1 m by default). Classes beyond "weed" come from a classifier passed to `analyse`
(`Classifier`: it gets the image and the weed mask); this project ships none (the thesis's
project matched active shape models), so the server's maps have the one class "weed".
"""

from __future__ import annotations

import io
import math
from dataclasses import dataclass, field
from typing import Protocol

import numpy as np
from numpy.typing import NDArray

EXG_FALLBACK = 0.2  # a threshold for images without two classes to separate
_MIN_SEPARATION = 0.15  # Otsu's two class means must be this far apart on ExG


@dataclass(frozen=True)
class PhotoAnalysis:
    weed_cover_pct: float
    vegetation_pct: float
    crop_pct: float
    exg_threshold: float
    row_phase_m: float | None  # where the rows were found across the image, from its centre
    classes: dict[str, float] = field(default_factory=dict)  # cover % per class, if classified


class Classifier(Protocol):
    """Weed classes from the weed mask: {class: cover %}. Not implemented here."""

    def classify(self, image: NDArray[np.uint8], weeds: NDArray[np.bool_]) -> dict[str, float]: ...


MAX_PIXELS = 40_000_000  # a photo's pixels: a 13000 x 13000 PNG is 4 GB of float64 ExG


class TooManyPixelsError(ValueError):
    """An image larger than the base station decodes (known from its header)."""


def image_size(data: bytes) -> tuple[int, int]:
    """(width, height) from a PNG's or JPEG's header, nothing decoded (ValueError if the
    bytes are neither)."""
    from PIL import Image, UnidentifiedImageError

    try:
        with Image.open(io.BytesIO(data)) as img:  # reads the header only
            if img.format not in ("PNG", "JPEG"):
                raise ValueError(f"a {img.format} image: photos must be PNG or JPEG")
            return img.size
    except (UnidentifiedImageError, OSError, Image.DecompressionBombError) as e:
        raise ValueError(f"not an image: {e}") from None


def check_pixels(data: bytes, max_pixels: int = MAX_PIXELS) -> tuple[int, int]:
    """The image's size, or TooManyPixelsError over `max_pixels` (before any decoding)."""
    w, h = image_size(data)
    if w * h > max_pixels:
        raise TooManyPixelsError(
            f"{w} x {h} pixels: at most {max_pixels / 1e6:g} million (a camera's photo)"
        )
    return w, h


def decode_image(data: bytes, *, max_pixels: int = MAX_PIXELS) -> NDArray[np.uint8]:
    """(h, w, 3) uint8 RGB from PNG or JPEG bytes (ValueError if they are neither, or
    TooManyPixelsError over `max_pixels`, checked from the header before decoding)."""
    from PIL import Image, UnidentifiedImageError

    check_pixels(data, max_pixels)
    try:
        img = Image.open(io.BytesIO(data))
        img.load()
    except (UnidentifiedImageError, OSError, Image.DecompressionBombError) as e:
        raise ValueError(f"not an image: {e}") from None
    out: NDArray[np.uint8] = np.asarray(img.convert("RGB"), dtype=np.uint8)
    return out


def excess_green(img: NDArray[np.uint8]) -> NDArray[np.float64]:
    rgb = img.astype(np.float64)
    total = rgb.sum(axis=2)
    total[total == 0] = 1.0
    r, g, b = (rgb[..., k] / total for k in range(3))
    out: NDArray[np.float64] = 2.0 * g - r - b
    return out


def otsu(values: NDArray[np.float64], bins: int = 256) -> tuple[float, float]:
    """(threshold, separation of the two class means) by Otsu's method."""
    lo, hi = float(values.min()), float(values.max())
    if hi - lo < 1e-9:
        return lo, 0.0
    hist, edges = np.histogram(values, bins=bins, range=(lo, hi))
    p = hist.astype(np.float64) / hist.sum()
    centres = 0.5 * (edges[:-1] + edges[1:])
    w0 = np.cumsum(p)
    m = np.cumsum(p * centres)
    mt = m[-1]
    w1 = 1.0 - w0
    with np.errstate(divide="ignore", invalid="ignore"):
        between = (mt * w0 - m) ** 2 / (w0 * w1)
    between[~np.isfinite(between)] = 0.0
    # over an empty gap between the classes the criterion is flat: take its middle
    best = np.flatnonzero(between >= between.max() * (1.0 - 1e-9))
    k = int(best[len(best) // 2])
    m0 = m[k] / w0[k] if w0[k] > 0 else lo
    m1 = (mt - m[k]) / w1[k] if w1[k] > 0 else hi
    return float(edges[k + 1]), float(m1 - m0)


def analyse(
    img: NDArray[np.uint8],
    *,
    row_spacing: float | None,
    row_angle: float = 0.0,
    width_m: float = 1.0,
    crop_band_m: float = 0.03,
    classifier: Classifier | None = None,
) -> PhotoAnalysis:
    """The weed cover of a photo (h, w, 3). `row_angle` [rad]: the rows' direction from the
    image's up axis (the body's x axis), counter-clockwise; None `row_spacing`: no crop."""
    h, w, _ = img.shape
    exg = excess_green(img)
    thr, sep = otsu(exg)
    if sep < _MIN_SEPARATION:
        thr = EXG_FALLBACK
    veg = exg > thr
    mpp = width_m / w
    phase: float | None = None
    if row_spacing is not None:
        cols = (np.arange(w) - (w - 1) / 2) * mpp
        rows = ((h - 1) / 2 - np.arange(h)) * mpp
        by, bx = np.meshgrid(-cols, rows)  # image right is the body's -y
        across = -math.sin(row_angle) * bx + math.cos(row_angle) * by
        sp = row_spacing
        frac = np.mod(across, sp)
        hist, edges = np.histogram(frac[veg], bins=120, range=(0.0, sp))
        # circular smoothing over the band: the phase with most vegetation within it
        k = max(1, round(crop_band_m / sp * 120))
        padded = np.concatenate([hist[-k:], hist, hist[:k]])
        window = np.convolve(padded, np.ones(2 * k + 1), mode="valid")
        phase = float(0.5 * (edges[int(np.argmax(window))] + edges[int(np.argmax(window)) + 1]))
        dist = np.abs(np.mod(across - phase + sp / 2, sp) - sp / 2)
        band = dist < crop_band_m
    else:
        band = np.zeros_like(veg)
    crop = veg & band
    weeds = veg & ~band
    outside = int((~band).sum())
    return PhotoAnalysis(
        weed_cover_pct=100.0 * int(weeds.sum()) / outside if outside else 0.0,
        vegetation_pct=100.0 * float(veg.mean()),
        crop_pct=100.0 * float(crop.mean()),
        exg_threshold=thr,
        row_phase_m=phase,
        classes=classifier.classify(img, weeds) if classifier is not None else {},
    )

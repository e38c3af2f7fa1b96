"""The simulated camera: a synthetic photo of the ground under the vehicle.

The world is deterministic given a seed: brown soil with texture, crop rows (green bands with
plants along them) where the rows really are, and weeds, whose positions and sizes come from
a hash of the world cell they lie in (so the same spot always looks the same, whichever lane
or pose photographs it), denser where `weed_density(x, y)` says. The image is RGB, the camera
looks straight down from the vehicle's centre, and its footprint (`width_m` across the body's
x axis) is centred on the vehicle; PNG encoding uses zlib only.
"""

from __future__ import annotations

import functools
import hashlib
import math
import struct
import zlib
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from vehicle_agent.sim.row_camera import nearest_row, seen_from

SOIL = np.array([110, 82, 56], dtype=float)
CROP = np.array([58, 140, 52], dtype=float)
WEED = np.array([92, 170, 40], dtype=float)
_CELL = 0.25  # [m] weeds are drawn per world cell of this size


@dataclass(frozen=True)
class CameraModel:
    pixels: tuple[int, int] = (640, 480)  # (width, height)
    width_m: float = 1.0  # ground width in the image


@dataclass(frozen=True)
class SowingDrift:
    """How far the rows as sown lie from the plan, across them [m] (towards the rows' left
    normal), as a function of the distance `s` along them from the local origin [m]:
    offset + slope * s + amplitude * sin(2 pi s / wavelength + phase). A drill steered a
    little off its line gives the slope; a wandering one the sine."""

    offset: float = 0.0
    slope: float = 0.0
    amplitude: float = 0.0
    wavelength: float = 30.0
    phase: float = 0.0

    def at(self, s: Any) -> Any:
        """The deviation at `s` (a float or an array of any shape)."""
        w = 2.0 * math.pi / self.wavelength
        return self.offset + self.slope * s + self.amplitude * np.sin(w * s + self.phase)

    def angle_at(self, s: float) -> float:
        """The rows' angle to the planned direction at `s` [rad]."""
        w = 2.0 * math.pi / self.wavelength
        return math.atan(self.slope + self.amplitude * w * math.cos(w * s + self.phase))

    @classmethod
    def seeded(cls, seed: int, *, scale: float = 0.05) -> SowingDrift:
        """A random drift of about `scale` [m]: offset, a slope over 50 m and a wander."""
        rng = np.random.default_rng(seed)
        return cls(
            offset=float(rng.normal(0.0, scale)),
            slope=float(rng.normal(0.0, scale / 50.0)),
            amplitude=float(abs(rng.normal(0.0, scale / 2))),
            wavelength=float(rng.uniform(20.0, 60.0)),
            phase=float(rng.uniform(0.0, 2.0 * math.pi)),
        )


@dataclass(frozen=True)
class World:
    """Rows along `heading` (local angle), at the offsets `row_offsets` across it from the
    origin, or, with `row_spacing`, at every `row_offsets[0] + k * row_spacing`: where the
    plan put them, moved across by `drift` where they were really sown."""

    heading: float
    row_offsets: Sequence[float]
    seed: int = 0
    row_spacing: float | None = None
    weed_density: Callable[[float, float], float] = lambda x, y: 0.05
    drift: SowingDrift = SowingDrift()

    def row_offset(self, x: float, y: float, theta: float) -> tuple[float, float] | None:
        """What a downward camera at pose (x, y, theta) sees of the nearest real row: its
        perpendicular distance from the camera [m], positive to the vehicle's left, and its
        direction relative to the body x axis [rad], in (-pi/2, pi/2]. None without rows."""
        if not self.row_offsets:
            return None
        h = self.heading
        c, s = math.cos(h), math.sin(h)
        along = c * x + s * y
        across = -s * x + c * y - float(self.drift.at(along))
        drift_angle = self.drift.angle_at(along)
        if self.row_spacing is not None:
            row = nearest_row(across, self.row_offsets[0], self.row_spacing)
        else:
            row = min(self.row_offsets, key=lambda o: abs(o - across))
        return seen_from(row, across, theta, h, drift_angle)

    @functools.cached_property
    def drift_free(self) -> bool:
        """Whether the rows lie exactly where planned (every term of `drift` zero)."""
        d = self.drift
        return d.offset == 0.0 and d.slope == 0.0 and d.amplitude == 0.0 and d.wavelength != 0.0

    def _cell_weeds(self, i: int, j: int) -> list[tuple[float, float, float]]:
        h = hashlib.blake2b(f"{self.seed}:{i}:{j}".encode(), digest_size=16).digest()
        u = [b / 255.0 for b in h]
        cx, cy = (i + 0.5) * _CELL, (j + 0.5) * _CELL
        n = 0
        p = self.weed_density(cx, cy)
        while n < 3 and u[n] < p:
            n += 1
        return [
            ((i + u[4 + 3 * k]) * _CELL, (j + u[5 + 3 * k]) * _CELL, 0.01 + 0.03 * u[6 + 3 * k])
            for k in range(n)
        ]


def render(
    world: World, x: float, y: float, theta: float, cam: CameraModel = CameraModel()
) -> NDArray[np.uint8]:
    """The photo (h, w, 3) uint8 taken at pose (x, y, theta)."""
    w, h = cam.pixels
    mpp = cam.width_m / w  # metres per pixel
    c, s = math.cos(theta), math.sin(theta)
    # pixel (col, row) -> body (bx to the right of the image... image x = body y, image up = body x)
    cols = (np.arange(w) - (w - 1) / 2) * mpp
    rows = ((h - 1) / 2 - np.arange(h)) * mpp
    by, bx = np.meshgrid(-cols, rows)
    gx = x + c * bx - s * by
    gy = y + s * bx + c * by
    # soil texture: deterministic value noise
    rng = np.random.default_rng(world.seed ^ 0x5EED)
    tex = rng.normal(0.0, 1.0, (64, 64))
    ti = (np.floor(gx / 0.02).astype(int) % 64, np.floor(gy / 0.02).astype(int) % 64)
    img = SOIL[None, None, :] * (1.0 + 0.06 * tex[ti][..., None])
    # crop rows: a narrow band with plants every 5 cm
    nx, ny = -math.sin(world.heading), math.cos(world.heading)
    ux, uy = math.cos(world.heading), math.sin(world.heading)
    along = ux * gx + uy * gy
    across = nx * gx + ny * gy - world.drift.at(along)
    offsets: Sequence[float] = world.row_offsets
    if world.row_spacing is not None and offsets:
        sp, ph = world.row_spacing, offsets[0]
        k0 = math.floor((float(across.min()) - ph) / sp)
        k1 = math.ceil((float(across.max()) - ph) / sp)
        offsets = [ph + k * sp for k in range(k0, k1 + 1)]
    for off in offsets:
        d = np.abs(across - off)
        if d.min() > 0.05:
            continue
        plant = np.abs(((along / 0.05) % 1.0) - 0.5) * 0.05
        mask = (d < 0.012) | (np.hypot(d, plant) < 0.018)
        img[mask] = CROP
    # weeds from the cells the image covers
    i0, i1 = math.floor(gx.min() / _CELL), math.floor(gx.max() / _CELL)
    j0, j1 = math.floor(gy.min() / _CELL), math.floor(gy.max() / _CELL)
    for i in range(i0, i1 + 1):
        for j in range(j0, j1 + 1):
            for wx, wy, r in world._cell_weeds(i, j):
                mask = (gx - wx) ** 2 + (gy - wy) ** 2 < r * r
                img[mask] = WEED
    out: NDArray[np.uint8] = np.clip(img, 0, 255).astype(np.uint8)
    return out


def png_bytes(img: NDArray[np.uint8]) -> bytes:
    """Encode an (h, w, 3) uint8 image as PNG."""
    h, w, _ = img.shape
    raw = b"".join(b"\x00" + img[r].tobytes() for r in range(h))

    def chunk(tag: bytes, data: bytes) -> bytes:
        return (
            struct.pack(">I", len(data))
            + tag
            + data
            + struct.pack(">I", zlib.crc32(tag + data) & 0xFFFFFFFF)
        )

    ihdr = struct.pack(">IIBBBBB", w, h, 8, 2, 0, 0, 0)
    return (
        b"\x89PNG\r\n\x1a\n"
        + chunk(b"IHDR", ihdr)
        + chunk(b"IDAT", zlib.compress(raw, 6))
        + chunk(b"IEND", b"")
    )

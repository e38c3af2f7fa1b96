"""A seeded ground-truth weed field for the simulated camera: weed patches with spatial
structure over a low background, as weeds grow in fields (in patches that persist from year
to year, thesis section 1.1), so a weed map made from the photos can be checked against it.

`density(x, y)` is the probability per 0.25 m world cell and weed slot that the camera's
world (`camera.World.weed_density`) draws a weed there; `cover(x, y)` the ground fraction the
weeds are then expected to cover, which is what a photo's analysis estimates.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

_CELL_AREA = 0.25 * 0.25  # [m^2] camera.World's weed cell
# E[pi r^2] for r = 0.01 + 0.03 u, u uniform: pi (1e-4 + 3e-4 + 3e-4) [m^2]
_WEED_AREA = math.pi * 7e-4
_MAX_DENSITY = 0.9


@dataclass(frozen=True)
class WeedPatch:
    x: float
    y: float
    radius: float  # [m] the Gaussian's standard deviation
    peak: float  # density at its centre


@dataclass(frozen=True)
class WeedField:
    patches: tuple[WeedPatch, ...]
    background: float = 0.02

    def density(self, x: float, y: float) -> float:
        d = self.background
        for p in self.patches:
            r2 = (x - p.x) ** 2 + (y - p.y) ** 2
            if r2 < 16.0 * p.radius * p.radius:
                d += p.peak * math.exp(-0.5 * r2 / (p.radius * p.radius))
        return min(_MAX_DENSITY, d)

    def cover(self, x: float, y: float) -> float:
        """The expected weed cover [fraction of the ground] at (x, y): up to three weeds per
        cell, the k-th drawn when the first k of its cell's uniforms fall below the density."""
        p = self.density(x, y)
        return (p + p * p + p**3) * _WEED_AREA / _CELL_AREA

    @classmethod
    def seeded(
        cls,
        seed: int,
        bounds: tuple[float, float, float, float],
        *,
        patches_per_ha: float = 30.0,
        radius_m: tuple[float, float] = (2.5, 7.0),
        peak: tuple[float, float] = (0.3, 0.8),
        background: float = 0.02,
    ) -> WeedField:
        """Patches at random over `bounds` (xmin, ymin, xmax, ymax) [m], at least three."""
        x0, y0, x1, y1 = bounds
        rng = np.random.default_rng(seed)
        n = max(3, round(patches_per_ha * (x1 - x0) * (y1 - y0) / 1e4))
        patches = tuple(
            WeedPatch(
                x=float(rng.uniform(x0, x1)),
                y=float(rng.uniform(y0, y1)),
                radius=float(rng.uniform(*radius_m)),
                peak=float(rng.uniform(*peak)),
            )
            for _ in range(n)
        )
        return cls(patches=patches, background=background)

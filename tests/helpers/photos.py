"""Photos of soil with plants, as a camera looking down would take them."""

from __future__ import annotations

import io

import numpy as np


def soil_photo(kind: str = "JPEG", *, green: float = 0.2, seed: int = 0) -> bytes:
    """Soil with a `green` fraction of plant-green pixels, as a JPEG or PNG."""
    from PIL import Image

    rng = np.random.default_rng(seed)
    img = np.empty((120, 160, 3), np.uint8)
    img[:] = (110, 80, 55)
    img[rng.random((120, 160)) < green] = (40, 150, 40)
    buf = io.BytesIO()
    Image.fromarray(img).save(buf, format=kind)
    return buf.getvalue()

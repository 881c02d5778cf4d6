"""Small whole-layer operations shared by the render workers and inspect (numpy only, so a
worker that does not check imports nothing more)."""

from __future__ import annotations

import numpy as np


def grey_total(img: np.ndarray) -> int:
    """Sum of a 2-D uint8 layer's grey levels (row sums in uint32 first: 2× numpy's direct
    uint64 sum, exact below 16.8 M pixels a row)."""
    return int(img.sum(axis=1, dtype=np.uint32).sum(dtype=np.uint64)) if img.size else 0

"""Realised strut and pore sizes at the pixel grid: largest inscribed spheres, streamed.

The exact 3-D Euclidean distance from a voxel to the nearest voxel of the other phase is
``min over |Δ| ≤ R of √((Δ·h)² + d₂(k+Δ)²)`` where d₂ is the in-plane distance transform of layer
k+Δ (scipy.ndimage, anisotropic pixels), exact whenever the true distance is ≤ R·h (DESIGN.md §2).
So only 2R+1 layers are held. The largest inscribed sphere of the solid is the realised strut
size, of the void inside the envelope the realised pore size. A voxel's distance is measured to
the nearest *centre* of the other phase, half a pixel beyond the surface, so the diameter is
``2·r − p`` (p the in-plane pixel pitch); accuracy about ±1 pixel.

For a gyroid the largest inscribed sphere reads 0–6 % under the paper's [111] chord
(DESIGN.md §2), which is what ``design.strut_um`` / ``pore_um`` hold.
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Callable, Iterable
from dataclasses import asdict, dataclass

import numpy as np
from scipy import ndimage

from dlpprep.inspect.geometry import hull_mask


@dataclass
class FeatureSizes:
    strut_um: float | None  # realised largest inscribed sphere diameter of the solid
    pore_um: float | None  # same for the void inside the envelope
    strut_lower_bound: bool  # True: at least this (the search window was the limit)
    pore_lower_bound: bool
    window_mm: float
    pitch_um: float

    @property
    def strut_px(self) -> float | None:
        return None if self.strut_um is None else self.strut_um / self.pitch_um

    @property
    def pore_px(self) -> float | None:
        return None if self.pore_um is None else self.pore_um / self.pitch_um

    def to_dict(self) -> dict:
        d = asdict(self)
        d["strut_px"], d["pore_px"] = self.strut_px, self.pore_px
        return d


class _MaxInscribed:
    """Running maximum of the 3-D distance transform of one phase over a stream of layers."""

    def __init__(self, radius_layers: int, layer_mm: float):
        self.r = radius_layers
        self.dz2 = [(d * layer_mm) ** 2 for d in range(-radius_layers, radius_layers + 1)]
        self.buf: deque[np.ndarray | None] = deque(
            [None] * radius_layers, maxlen=2 * radius_layers + 1
        )
        self.best2 = 0.0

    def push(self, d2: np.ndarray | None) -> None:
        """Add the next layer's squared in-plane distances (None: a layer without this phase)."""
        self.buf.append(d2)
        if len(self.buf) < self.buf.maxlen:
            return
        centre = self.buf[self.r]
        if centre is None:
            return
        cand = np.flatnonzero(centre.ravel() > self.best2)
        if cand.size == 0:
            return
        m = np.full(cand.size, np.inf)
        for dz2, layer in zip(self.dz2, self.buf, strict=True):
            if layer is None:
                m = np.minimum(m, dz2)
            else:
                m = np.minimum(m, dz2 + layer.ravel()[cand])
        self.best2 = max(self.best2, float(m.max()))

    def flush(self) -> float:
        for _ in range(self.r):
            self.push(None)
        return math.sqrt(self.best2)


def measure(
    layers: Iterable[np.ndarray],
    bbox: tuple[int, int, int, int],
    hulls: list[np.ndarray],
    pitch_um: tuple[float, float],
    layer_mm: float,
    threshold: int = 128,
    window_mm: float = 1.0,
    progress: Callable[[int], None] | None = None,
    first_layer: int = 0,
) -> FeatureSizes:
    """Largest inscribed strut and pore spheres of the layer stack (cropped to ``bbox`` =
    (row0, row1, col0, col1)); ``hulls`` are each layer's envelope polygons and ``layers`` may
    start at ``first_layer`` (a band of the stack; its ends count as the other phase)."""
    r0, r1, c0, c1 = bbox
    px, py = pitch_um[0] / 1000.0, pitch_um[1] / 1000.0
    radius = max(1, math.ceil(window_mm / layer_mm - 1e-9))
    solid_m, void_m = _MaxInscribed(radius, layer_mm), _MaxInscribed(radius, layer_mm)
    shape = (r1 - r0 + 2, c1 - c0 + 2)  # one pixel of margin: the border is another phase
    for k, img in enumerate(layers, start=first_layer):
        solid = np.zeros(shape, dtype=bool)
        solid[1:-1, 1:-1] = img[r0:r1, c0:c1] >= threshold
        if solid.any():
            solid_m.push(ndimage.distance_transform_edt(solid, sampling=(py, px)) ** 2)
        else:
            solid_m.push(None)
        env = hull_mask(hulls[k], shape, (r0 - 1, c0 - 1)) if len(hulls[k]) else None
        void = env & ~solid if env is not None else None
        if void is not None and void.any():
            void_m.push(ndimage.distance_transform_edt(void, sampling=(py, px)) ** 2)
        else:
            void_m.push(None)
        if progress:
            progress(k + 1 - first_layer)
    rs, rv = solid_m.flush(), void_m.flush()
    p = (px + py) / 2.0
    limit = radius * layer_mm  # beyond it the window min is only known to exceed the limit
    capped_s, capped_v = rs >= limit - 1e-9, rv >= limit - 1e-9
    rs, rv = min(rs, limit), min(rv, limit)

    def size(r: float) -> float | None:
        return None if r <= 0 else 2.0 * r * 1000.0

    return FeatureSizes(size(rs), size(rv), capped_s, capped_v, limit, p * 1000.0)

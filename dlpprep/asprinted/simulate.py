"""Streaming prediction of the cured solid from a layer stream (the dose model of dose.py).

Layers are read once, in order. Layer j's final dose needs the light of the K layers above it
(:meth:`DoseModel.lookahead_layers`: the rest is < tolerance·Ec), so light fields are kept in a
buffer of 2K layers; when it is full the backward recursion B_j = A_j + a·B_{j+1} runs over it
and the lower K layers leave with their dose complete (each layer is in two recursions: two
multiply-adds per pixel). Memory is 2K crops of the part's window, whatever the layer count.
"""

from __future__ import annotations

from collections.abc import Iterable, Iterator
from dataclasses import dataclass

import numpy as np

from dlpprep.asprinted.dose import DoseModel

THRESHOLD = 128  # a mask pixel at or above this is designed solid (as inspect counts it)


@dataclass
class PredictedLayer:
    """One layer of the prediction, on the window (row0, row1, col0, col1) of the frame."""

    index: int
    design: np.ndarray  # (h, w) bool: the mask's solid
    dose_top: np.ndarray  # (h, w) float32 B_j: dose at the top of the layer, mJ/cm²
    cured: np.ndarray  # (N, h, w) bool: sample s at (s + ½)·h/N above the layer's bottom


def predict(
    masks: Iterable[np.ndarray],
    exposures_s: list[float],
    model: DoseModel,
    window: tuple[int, int, int, int],
) -> Iterator[PredictedLayer]:
    """Predicted cure of every layer, in order, from full-frame uint8 masks."""
    r0, r1, c0, c1 = window
    k = model.lookahead_layers(model.dose_mj_cm2(max(exposures_s, default=0.0)))
    a = np.float32(model.attenuation)
    thresholds = model.sample_thresholds()[:, None, None]
    buf: list[tuple[int, np.ndarray, np.ndarray]] = []
    for j, img in enumerate(masks):
        crop = img[r0:r1, c0:c1]
        light = model.light_field(crop, exposures_s[j], window)
        buf.append((j, crop >= THRESHOLD, light))
        if len(buf) == 2 * k:
            yield from _complete(buf, k, a, thresholds)
            del buf[:k]
    yield from _complete(buf, len(buf), a, thresholds)


def _complete(buf, count: int, a: np.float32, thresholds: np.ndarray) -> Iterator[PredictedLayer]:
    """B_j of the buffer's first ``count`` layers by the backward recursion over all of it."""
    if not buf:
        return
    total = np.zeros_like(buf[-1][2])
    done: list[np.ndarray] = [None] * count  # type: ignore[list-item]
    for i in range(len(buf) - 1, -1, -1):
        total *= a
        total += buf[i][2]
        if i < count:
            done[i] = total.copy()
    for i in range(count):
        j, design, _ = buf[i]
        yield PredictedLayer(j, design, done[i], done[i][None] >= thresholds)


def window_of(masks: Iterable[np.ndarray], margin: int, shape: tuple[int, int]):
    """Bounding window (row0, row1, col0, col1) of every non-zero pixel, grown by ``margin``
    and clipped to the frame ``shape`` = (H, W); None when every layer is dark."""
    h, w = shape
    lo_r, hi_r, lo_c, hi_c = h, 0, w, 0
    for img in masks:
        rows = np.flatnonzero(img.any(axis=1))
        if rows.size == 0:
            continue
        cols = np.flatnonzero(img[rows[0] : rows[-1] + 1].any(axis=0))
        lo_r, hi_r = min(lo_r, rows[0]), max(hi_r, rows[-1] + 1)
        lo_c, hi_c = min(lo_c, cols[0]), max(hi_c, cols[-1] + 1)
    if hi_r <= lo_r:
        return None
    return (
        int(max(0, lo_r - margin)),
        int(min(h, hi_r + margin)),
        int(max(0, lo_c - margin)),
        int(min(w, hi_c + margin)),
    )

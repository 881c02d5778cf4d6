"""Print-through compensation: masks corrected so the predicted solid matches the design.

Under a roof (a run of solid layers j0 … j0+n−1 over designed void, j0 > 0) the light of every
roof layer reaches the void: the dose at the roof's designed underside z = j0·h is
D₀(m) = Σ_{i=m}^{n−1} E_{j0+i}·a^{i+1} when its lowest m layers are left dark, and the void
then ends at z = j0·h − Dp·ln(D₀(m)/Ec) (the dark layers cure from the light above them). For
each pixel the lowest m ∈ [0, n−1] layers of the roof are left dark, m minimising
|ln(D₀(m)/Ec)|, so the roof's underside lands within about half a layer of the design. Without
blur the model is exact per pixel column; with blur the correction is the same per column.

The transform streams: it holds 2K layers (K = the model's look-ahead, beyond which a roof's
depth no longer matters), so memory is flat in the layer count.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Iterator
from functools import lru_cache

import numpy as np

from dlpprep.asprinted.dose import DoseModel
from dlpprep.asprinted.simulate import THRESHOLD

KINDS = ("print-through", "irradiance")


def dark_layers(doses: tuple[float, ...], a: float, ec: float) -> tuple[int, ...]:
    """m(n) for n = 1 … len(doses): roof layers to leave dark under a roof of n layers whose
    layers get ``doses`` (mJ/cm², lowest first)."""
    out = []
    for n in range(1, len(doses) + 1):
        best, best_err = 0, math.inf
        for m in range(n):
            d0 = sum(doses[i] * a ** (i + 1) for i in range(m, n))
            err = abs(math.log(d0 / ec)) if d0 > 0 else math.inf
            if err < best_err - 1e-12:
                best, best_err = m, err
        out.append(best)
    return tuple(out)


def compensate_print_through(
    masks: Iterable[np.ndarray], exposures_s: list[float], model: DoseModel
) -> Iterator[np.ndarray]:
    """The masks in order, roof layers that print-through cures anyway left dark (0)."""
    k = model.lookahead_layers(model.dose_mj_cm2(max(exposures_s, default=0.0)))
    a = model.attenuation
    tables = lru_cache(maxsize=64)(
        lambda doses: np.array((0, *dark_layers(doses, a, model.ec_mj_cm2)))
    )
    buf: list[np.ndarray] = []
    state = {"start": None, "below": None, "next": 0}
    for img in masks:
        buf.append(img)
        if len(buf) == 2 * k:
            yield from _emit(buf, k, k, state, exposures_s, model, tables)
            del buf[:k]
    yield from _emit(buf, len(buf), k, state, exposures_s, model, tables)


def _emit(buf, count, k, state, exposures_s, model, tables) -> Iterator[np.ndarray]:
    """Corrected masks of the buffer's first ``count`` layers (the rest is their look-ahead)."""
    if not buf:
        return
    solid = [img >= THRESHOLD for img in buf]
    up = np.zeros(solid[0].shape, dtype=np.int32)  # solid layers from i upwards, capped at k
    ups: list[np.ndarray] = [None] * count  # type: ignore[list-item]
    for i in range(len(buf) - 1, -1, -1):
        up = np.where(solid[i], np.minimum(up + 1, k), 0)
        if i < count:
            ups[i] = up
    for i in range(count):
        j = state["next"]
        s = solid[i]
        if state["start"] is None:
            state["start"] = np.zeros(s.shape, dtype=np.int32)
            state["below"] = np.zeros(s.shape, dtype=bool)
        start = state["start"]
        start[s & ~state["below"]] = j
        state["below"], state["next"] = s, j + 1
        offset = j - start
        roof = s & (start > 0) & (offset < k)
        img = buf[i]
        if roof.any():
            img = img.copy()
            n = np.minimum(offset + ups[i], k)
            groups: dict[tuple[float, ...], list[int]] = {}
            for j0 in np.unique(start[roof]).tolist():
                stop = min(j0 + k, len(exposures_s))
                doses = tuple(round(model.dose_mj_cm2(exposures_s[q]), 9) for q in range(j0, stop))
                groups.setdefault(doses, []).append(j0)
            dark = np.zeros_like(roof)
            for doses, starts in groups.items():
                sel = roof if len(groups) == 1 else roof & np.isin(start, starts)
                m = tables(doses)[np.minimum(n[sel], len(doses))]
                dark[sel] = offset[sel] < m
            img[dark] = 0
        yield img

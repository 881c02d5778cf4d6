"""Islands: solid that starts in mid-air on a layer, found and classified layer by layer.

An island (as UVtools defines it) is a connected region of layer k (8-connected pixels) with no
pixel over solid of layer k−1: printed bottom-up, it has nothing to hang from and sticks to the
vat. Layer 0 stands on the platform and has none. Classes, from what the object's envelope (its
implicit inside test, without the lattice) says about the pixels:

- ``speck``: under 3 pixels (below the minimum printable feature, vendor guidance);
- ``overhang``: the object's own envelope starts here (an unsupported outer overhang or lowest
  point: supports belong under it);
- ``boundary-stub``: a lattice strut cut by the object's wall, starting at the wall (within
  ``band_mm`` of the envelope surface);
- ``interior``: anything else (a lattice island inside the object).

Without an envelope (reading an archive) the classes are ``speck`` and ``island``.
"""

from __future__ import annotations

from collections import Counter
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np


def _ndimage():
    """scipy.ndimage, imported on first use (it costs ~0.3 s of every CLI start otherwise)."""
    from scipy import ndimage

    return ndimage


SPECK_PX = 3
EIGHT = np.ones((3, 3), dtype=bool)


@dataclass(frozen=True)
class Island:
    layer: int
    pixels: int
    kind: str
    row: int  # first pixel (window row, col) for locating it
    col: int
    part: str | None = None


def unsupported(cur: np.ndarray, prev: np.ndarray | None) -> tuple[np.ndarray, np.ndarray]:
    """Labels of ``cur`` (8-connected) and the ids of components with no pixel over ``prev``."""
    labels, n = _ndimage().label(cur, structure=EIGHT)
    if n == 0:
        return labels, np.zeros(0, dtype=np.int64)
    if prev is None:
        return labels, np.zeros(0, dtype=np.int64)
    touched = np.zeros(n + 1, dtype=bool)
    touched[labels[prev & cur]] = True
    ids = np.flatnonzero(~touched[1:]) + 1
    return labels, ids


def prune_layer(cur: np.ndarray, kept_prev: np.ndarray | None) -> np.ndarray:
    """The part of ``cur`` connected to what was kept on the layer below (all of layer 0)."""
    if kept_prev is None:
        return cur.copy()
    labels, ids = unsupported(cur, kept_prev)
    if len(ids) == 0:
        return cur.copy()
    drop = np.zeros(labels.max() + 1, dtype=bool)
    drop[ids] = True
    return cur & ~drop[labels]


def classify_layer(
    k: int,
    cur: np.ndarray,
    prev: np.ndarray | None,
    envelope: np.ndarray | None = None,
    envelope_prev: np.ndarray | None = None,
    near_wall: np.ndarray | Callable[[], np.ndarray] | None = None,
    part: str | None = None,
) -> list[Island]:
    """Islands of layer ``k`` (boolean masks on the same window), classified.

    ``envelope``: the object's inside test on layer k (and k−1); ``near_wall``: pixels within the
    boundary band of the object's surface, or a function giving them (called only when an
    island needs it). Both optional."""
    if prev is None or not cur.any():
        return []
    labels, ids = unsupported(cur, prev)
    if len(ids) == 0:
        return []
    sizes = np.bincount(labels.ravel(), minlength=labels.max() + 1)
    new_env = None
    if envelope is not None:
        below = prev if envelope_prev is None else (prev | envelope_prev)
        elab, eids = unsupported(envelope, below)
        new_env = np.zeros(elab.max() + 1, dtype=bool)
        new_env[eids] = True
        new_env = new_env[elab]
    objs = _ndimage().find_objects(labels)
    out = []
    for i in ids:
        sl = objs[i - 1]
        m = labels[sl] == i
        r, c = np.argwhere(m)[0]
        size = int(sizes[i])
        if size < SPECK_PX:
            kind = "speck"
        elif new_env is None:
            kind = "island"
        elif new_env[sl][m].any():
            kind = "overhang"
        elif near_wall is not None and _resolved(near_wall)[sl][m].any():
            kind = "boundary-stub"
        else:
            kind = "interior"
        out.append(Island(k, size, kind, int(r + sl[0].start), int(c + sl[1].start), part))
    return out


def _resolved(near_wall):
    return near_wall() if callable(near_wall) else near_wall


def _ranges(layers: list[int], limit: int = 8) -> str:
    """``3, 7–9, 12 …`` for a sorted list of layer indices."""
    if not layers:
        return ""
    spans: list[list[int]] = []
    for v in sorted(set(layers)):
        if spans and v == spans[-1][1] + 1:
            spans[-1][1] = v
        else:
            spans.append([v, v])
    text = [f"{a}" if a == b else f"{a}–{b}" for a, b in spans[:limit]]
    return ", ".join(text) + (" …" if len(spans) > limit else "")


def summarize(islands: list[Island]) -> dict[str, dict]:
    """Per class: count, pixel total and the (0-based) layers they start on."""
    out: dict[str, dict] = {}
    for kind in sorted({i.kind for i in islands}):
        sel = [i for i in islands if i.kind == kind]
        out[kind] = {
            "count": len(sel),
            "pixels": int(sum(i.pixels for i in sel)),
            "layers": sorted({i.layer for i in sel}),
        }
    return out


def summary_lines(islands: list[Island], layer_offset: int = 0) -> list[str]:
    """Human lines for a build summary or ``inspect`` (layer numbers shown 1-based as in the
    archive when ``layer_offset`` is 1)."""
    if not islands:
        return ["islands: none (every region of every layer rests on the layer below)"]
    by = Counter(i.kind for i in islands)
    lines = [
        "islands: " + ", ".join(f"{by[k]} {k}" for k in sorted(by)) + f" ({len(islands)} in all)"
    ]
    for kind, s in summarize(islands).items():
        layers = [v + layer_offset for v in s["layers"]]
        lines.append(
            f"  {kind}: {s['count']} ({s['pixels']} px), starting on layers {_ranges(layers)}"
        )
    return lines

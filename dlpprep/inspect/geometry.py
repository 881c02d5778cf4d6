"""Small pure functions over layer masks: envelope (2-D and 3-D convex hulls), downsampling.
Islands are found in :mod:`dlpprep.islands`.

Units are pixels; (x, y) = (column, row) with pixel (i, j) covering [j, j+1) × [i, i+1).
"""

from __future__ import annotations

import numpy as np
from scipy.spatial import ConvexHull, QhullError


def hull(solid: np.ndarray) -> tuple[float, np.ndarray]:
    """Area (px²) and counter-clockwise vertices (x, y) of the convex hull of the solid pixels
    (their squares, not their centres, so a filled rectangle's hull is that rectangle).

    Only each row's leftmost and rightmost pixel can be hull vertices, and of those only the
    rows whose leftmost (rightmost) pixel lies strictly further out than every row above it or
    every row below it (:func:`_outer_rows`): any other lies between a row above and a row
    below that reach as far, so it is no vertex. The hull is taken of their square corners.
    """
    rows = np.flatnonzero(solid.any(axis=1))
    if rows.size == 0:
        return 0.0, np.zeros((0, 2))
    sub = solid[rows]
    left = sub.argmax(axis=1)
    right = sub.shape[1] - 1 - _last_true(sub)
    r = rows.astype(float)
    lk, rk = _outer_rows(left), _outer_rows(-right)
    pts = np.concatenate(
        [
            np.stack([left[lk], r[lk]], 1),
            np.stack([left[lk], r[lk] + 1], 1),
            np.stack([right[rk] + 1.0, r[rk]], 1),
            np.stack([right[rk] + 1.0, r[rk] + 1], 1),
        ]
    ).astype(float)
    try:
        h = ConvexHull(pts)
    except QhullError:  # pragma: no cover - corner points never all lie on one line
        return float(np.count_nonzero(solid)), pts
    return float(h.volume), pts[h.vertices]


def _outer_rows(x: np.ndarray) -> np.ndarray:
    """Rows i whose x[i] is smaller than every x of the rows before it, or smaller than every
    x of the rows after it (strictly; the first and the last row always qualify)."""
    big = np.iinfo(np.int64).max
    above = np.minimum.accumulate(np.concatenate(([big], x[:-1].astype(np.int64))))
    below = np.minimum.accumulate(np.concatenate(([big], x[:0:-1].astype(np.int64))))[::-1]
    return np.flatnonzero((x < above) | (x < below))


def _reverse_argmax(sub: np.ndarray) -> np.ndarray:
    return sub[:, ::-1].argmax(axis=1)


def _last_true(sub: np.ndarray, tail: int = 64) -> np.ndarray:
    """Per row of a boolean array with a True in every row: how far its last True lies from the
    row's end (0: the last column). The last ``tail`` columns are searched first (a reversed
    scan of the whole row is 20× slower than a forward one), the rest only for rows without a
    True there."""
    w = sub.shape[1]
    if w <= tail:
        return _reverse_argmax(sub)
    end = sub[:, w - tail :]
    out = _reverse_argmax(end)
    miss = np.flatnonzero(~end.any(axis=1))
    if miss.size:
        out[miss] = tail + _reverse_argmax(sub[miss, : w - tail])
    return out


def hull_mask(
    vertices: np.ndarray, shape: tuple[int, int], origin: tuple[int, int] = (0, 0)
) -> np.ndarray:
    """Pixels whose centre lies in the convex polygon ``vertices`` (image px), on a crop of
    ``shape`` whose top-left pixel is ``origin`` = (row, col)."""
    h, w = shape
    out = np.zeros(shape, dtype=bool)
    if len(vertices) < 3:
        return out
    yc = np.arange(h) + origin[0] + 0.5
    xl = np.full(h, np.inf)
    xr = np.full(h, -np.inf)
    v = np.asarray(vertices, float)
    for (x1, y1), (x2, y2) in zip(v, np.roll(v, -1, axis=0), strict=True):
        lo, hi = min(y1, y2), max(y1, y2)
        sel = (yc >= lo) & (yc <= hi)
        if not sel.any():
            continue
        if y1 == y2:
            xs = np.array([min(x1, x2), max(x1, x2)])
            xl[sel] = np.minimum(xl[sel], xs[0])
            xr[sel] = np.maximum(xr[sel], xs[1])
            continue
        x = x1 + (yc[sel] - y1) * (x2 - x1) / (y2 - y1)
        xl[sel] = np.minimum(xl[sel], x)
        xr[sel] = np.maximum(xr[sel], x)
    xc = np.arange(w) + origin[1] + 0.5
    return (xc[None, :] >= xl[:, None]) & (xc[None, :] <= xr[:, None])


def block_mean(img: np.ndarray, f: int) -> np.ndarray:
    """Downsample by averaging f×f blocks (keeps thin struts visible as grey)."""
    if f <= 1:
        return img.astype(np.float32)
    h, w = img.shape
    ph, pw = -h % f, -w % f
    a = np.pad(img.astype(np.float32), ((0, ph), (0, pw)))
    return a.reshape(a.shape[0] // f, f, a.shape[1] // f, f).mean(axis=(1, 3))


def hull3d_sections(layer_vertices: list[np.ndarray]) -> list[tuple[float, np.ndarray]]:
    """Sections at each layer's mid-plane of the 3-D convex hull of the solid.

    ``layer_vertices[k]`` is layer k's 2-D hull (image px); its slab spans z = k..k+1 (layer
    units), so the 3-D hull is that of every vertex at both heights. Returns (area px²,
    vertices) per layer; layers outside the hull get (0, empty).
    """
    pts = [
        np.column_stack([v, np.full(len(v), z)])
        for k, v in enumerate(layer_vertices)
        if len(v)
        for z in (k, k + 1)
    ]
    n = len(layer_vertices)
    empty = (0.0, np.zeros((0, 2)))
    if not pts:
        return [empty] * n
    p = np.concatenate(pts)
    zs = np.unique(p[:, 2])
    if len(zs) == 2 or np.ptp(p[:, 0]) == 0 or np.ptp(p[:, 1]) == 0:  # one slab: flat hull
        return [
            (hull_of_points(p[:, :2]) if zs[0] <= k + 0.5 <= zs[-1] else empty) for k in range(n)
        ]
    try:
        h = ConvexHull(p)
    except QhullError:  # pragma: no cover - degenerate stacks fall back to per-layer hulls
        return [hull_of_points(v) if len(v) else empty for v in layer_vertices]
    tri = p[h.simplices]  # (m, 3, 3)
    a = tri.reshape(-1, 3)[np.arange(3 * len(tri))]
    b = np.roll(tri, -1, axis=1).reshape(-1, 3)
    out = []
    for k in range(n):
        c = k + 0.5
        cross = (a[:, 2] - c) * (b[:, 2] - c) < 0
        if not cross.any():
            out.append(empty)
            continue
        aa, bb = a[cross], b[cross]
        t = (c - aa[:, 2]) / (bb[:, 2] - aa[:, 2])
        out.append(hull_of_points(aa[:, :2] + t[:, None] * (bb[:, :2] - aa[:, :2])))
    return out


def hull_of_points(xy: np.ndarray) -> tuple[float, np.ndarray]:
    """Area and counter-clockwise vertices of the 2-D convex hull of points."""
    xy = np.unique(np.round(np.asarray(xy, float), 9), axis=0)
    if len(xy) < 3:
        return 0.0, xy
    try:
        h = ConvexHull(xy)
    except QhullError:
        return 0.0, xy
    return float(h.volume), xy[h.vertices]

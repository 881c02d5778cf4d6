"""Realised strut and pore sizes at the pixel grid: largest inscribed spheres, streamed.

The exact 3-D Euclidean distance from a voxel to the nearest voxel of the other phase is
``min over |Δ| ≤ R of √((Δ·h)² + d₂(k+Δ)²)`` where d₂ is the in-plane distance transform of layer
k+Δ (scipy.ndimage, anisotropic pixels), exact whenever the true distance is ≤ R·h.
So only 2R+1 layers are held. The largest inscribed sphere of the solid is the realised strut
size, of the void inside the envelope the realised pore size. A voxel's distance is measured to
the nearest *centre* of the other phase, half a pixel beyond the surface, so the diameter is
``2·r − p`` (p the in-plane pixel pitch); accuracy about ±1 pixel.

For a gyroid the largest inscribed pore sphere is 0.94–1.07 times the paper's [111] chord
(measured, dlpprep/design/lattices/gyroid.py; docs/design-math.md), which is what
``design.strut_um`` / ``pore_um`` hold.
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


# ------------------------------------------------------------------ sampled sections


def choose_tiles(
    solid: np.ndarray, void: np.ndarray | None, tile_px: int, count: int
) -> list[tuple[int, int]]:
    """Top-left corners (row, col) on the crop of up to ``count`` tiles holding the most solid
    and up to ``count`` holding the most void (grid of ``tile_px`` squares, deterministic)."""
    h, w = solid.shape
    nr, nc = -(-h // tile_px), -(-w // tile_px)

    def score(m: np.ndarray) -> np.ndarray:
        pad = np.zeros((nr * tile_px, nc * tile_px), dtype=np.int32)
        pad[:h, :w] = m
        return pad.reshape(nr, tile_px, nc, tile_px).sum(axis=(1, 3)).ravel()

    picked: list[int] = []
    for m in (solid, void):
        if m is None:
            continue
        s = score(m)
        order = np.argsort(-s, kind="stable")
        picked += [int(i) for i in order[:count] if s[i] > 0 and int(i) not in picked]
    return [(i // nc * tile_px, i % nc * tile_px) for i in picked]


def measure_sampled(
    read_layers: Callable[[int, int], Iterable[np.ndarray]],
    layer_count: int,
    bbox: tuple[int, int, int, int],
    hulls: list[np.ndarray],
    pitch_um: tuple[float, float],
    layer_mm: float,
    threshold: int = 128,
    window_mm: float = 1.0,
    cell_mm: float | None = None,
    bands: list[float] = (0.5,),
    tiles: int = 2,
    pores: bool = True,
    solid_layers: tuple[int, int] | None = None,
    mapper: Callable[[Callable, list], list] | None = None,
) -> FeatureSizes:
    """Largest inscribed spheres on sampled sections: ``bands`` (fractions of the solid's
    height, each 2 windows + 1 cell tall) × ``tiles`` tiles per phase (one cell square, at
    least 32 px), each tile padded by the search radius in-plane.

    Within the tiles the result equals :func:`measure`'s exact transform restricted to them
    (a pixel's nearest other-phase pixel within the radius always lies in its padded tile);
    the whole-stack maximum can only be larger (docs/inspect.md gives the measured spread).
    ``read_layers(lo, hi)`` yields layers lo..hi−1; ``pores`` False skips the void phase.
    ``mapper(fn, bands)``: how the bands are measured (default in turn; inspect passes a
    process pool), each band on its own, so the result does not depend on it.
    """
    px, py = pitch_um[0] / 1000.0, pitch_um[1] / 1000.0
    radius = max(1, math.ceil(window_mm / layer_mm - 1e-9))
    limit = radius * layer_mm
    margin = math.ceil(limit / min(px, py)) + 1
    cell = cell_mm if cell_mm else 2 * window_mm
    tile_px = int(min(256, max(32, math.ceil(cell / min(px, py)))))
    lo_k, hi_k = solid_layers if solid_layers else (0, layer_count)
    half = math.ceil((2 * window_mm + cell) / layer_mm / 2)
    geo = _Geometry(bbox, hulls, (py, px), threshold, pores)

    def one(band: tuple[int, int, int]) -> tuple[float, float]:
        return _band(read_layers, *band, geo, layer_mm, radius, margin, tile_px, tiles)

    ranges = band_ranges(bands, half, lo_k, hi_k, layer_count)
    got = (mapper or _in_turn)(one, ranges)
    best_s, best_v = max(r[0] for r in got), max(r[1] for r in got)
    p = (px + py) / 2.0
    capped_s, capped_v = best_s >= limit - 1e-9, best_v >= limit - 1e-9
    rs, rv = min(best_s, limit), min(best_v, limit)

    def size(r: float) -> float | None:
        return None if r <= 0 else 2.0 * r * 1000.0

    return FeatureSizes(
        size(rs), size(rv) if pores else None, capped_s, capped_v, limit, p * 1000.0
    )


def _in_turn(fn: Callable, items: list) -> list:
    return [fn(x) for x in items]


def band_ranges(bands, half: int, lo_k: int, hi_k: int, n: int) -> list[tuple[int, int, int]]:
    """(first, middle, end) layers of each band; bands that would overlap become one band over
    the solid's whole height (a short stack is measured whole)."""
    out = []
    for frac in bands:
        mid = lo_k + int(round(frac * (hi_k - 1 - lo_k)))
        out.append((max(0, mid - half), mid, min(n, mid + half + 1)))
    if any(b[0] < a[2] for a, b in zip(out, out[1:], strict=False)):
        lo, hi = max(0, lo_k - half), min(n, hi_k + half)
        return [(lo, (lo_k + hi_k - 1) // 2, hi)]
    return out


@dataclass
class _Geometry:
    bbox: tuple[int, int, int, int]
    hulls: list[np.ndarray]
    sampling: tuple[float, float]  # (row, column) pitch, mm
    threshold: int
    pores: bool

    def phases(self, img: np.ndarray, k: int, rows: slice, cols: slice):
        """Solid and void-in-envelope masks of layer k on ``rows`` × ``cols`` of the bbox crop
        with a 1-px border of the other phase (coordinates of that crop)."""
        r0, r1, c0, c1 = self.bbox
        shape = (rows.stop - rows.start, cols.stop - cols.start)
        ia, ib = max(r0, r0 - 1 + rows.start), min(r1, r0 - 1 + rows.stop)
        ja, jb = max(c0, c0 - 1 + cols.start), min(c1, c0 - 1 + cols.stop)
        solid = np.zeros(shape, dtype=bool)
        if ib > ia and jb > ja:
            oa, oc = ia - (r0 - 1 + rows.start), ja - (c0 - 1 + cols.start)
            solid[oa : oa + ib - ia, oc : oc + jb - ja] = img[ia:ib, ja:jb] >= self.threshold
        void = None
        if self.pores and len(self.hulls[k]):
            origin = (r0 - 1 + rows.start, c0 - 1 + cols.start)
            void = hull_mask(self.hulls[k], shape, origin) & ~solid
        return solid, void


def _band(read_layers, lo, mid, hi, geo: _Geometry, layer_mm, radius, margin, tile_px, tiles):
    """(solid radius, void radius) in mm over layers lo..hi−1, on the tiles that the middle
    layer's solid and void fill most."""
    r0, r1, c0, c1 = geo.bbox
    h, w = r1 - r0 + 2, c1 - c0 + 2
    middle = next(iter(read_layers(mid, mid + 1)))  # it chooses the tiles (one more decode)
    solid, void = geo.phases(middle, mid, slice(0, h), slice(0, w))
    del middle
    corners = choose_tiles(solid, void, tile_px, tiles)
    del solid, void
    wins = []
    for r, c in corners:
        a, b = max(0, r - margin), min(h, r + tile_px + margin)
        e, f = max(0, c - margin), min(w, c + tile_px + margin)
        inner = (slice(r - a, min(h, r + tile_px) - a), slice(c - e, min(w, c + tile_px) - e))
        wins.append(((slice(a, b), slice(e, f)), inner))
    ms = [_MaxInscribed(radius, layer_mm) for _ in wins]
    mv = [_MaxInscribed(radius, layer_mm) for _ in wins]
    for k, img in enumerate(read_layers(lo, hi) if wins else (), start=lo):
        for ((rows, cols), inner), m_s, m_v in zip(wins, ms, mv, strict=True):
            sol, vo = geo.phases(img, k, rows, cols)
            m_s.push(_d2(sol, inner, geo.sampling))
            if geo.pores:
                m_v.push(None if vo is None else _d2(vo, inner, geo.sampling))
    rs = max((m.flush() for m in ms), default=0.0)
    rv = max((m.flush() for m in mv), default=0.0) if geo.pores else 0.0
    return rs, rv


def _d2(phase: np.ndarray, inner: tuple[slice, slice], sampling) -> np.ndarray | None:
    """Squared in-plane distance to the other phase on the tile's centre (None: no phase)."""
    if not phase[inner].any():
        return None
    if phase.all():  # no other phase within the padded tile: beyond the search radius
        return np.full(phase[inner].shape, np.inf)
    return (ndimage.distance_transform_edt(phase, sampling=sampling) ** 2)[inner]

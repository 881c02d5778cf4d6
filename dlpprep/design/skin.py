"""Solid skin: the exact 3-D distance to the object's surface, streamed layer by layer.

The object is known as a stack of inside masks, one per layer (pixel centres × layer
mid-planes). For an inside sample the distance to the nearest outside sample is

    d3(x, y, z) = min over |Δz| ≤ t of √(Δz² + d2(x, y, z + Δz)²)

where ``d2(·, z')`` is the 2-D Euclidean distance transform of layer z' (0 on outside pixels).
That is exact for the sampled object (the minimum over all outside samples, grouped by layer),
and needs only the layers within t of z, so a worker that renders layer k computes the
neighbouring layers' masks and transforms itself and keeps them for the next layers.

The surface lies halfway between the last inside and the first outside sample, so a sample is in
the skin when ``d3 ≤ t + ½·min(pitch)``: every sample within t of the surface is solid.

``faces`` limits which surface counts. The surface is made of the faces between an inside
sample and an outside neighbour: *top* faces have the outside sample directly above (next layer
up), *bottom* directly below, *sides* next to it in the same layer. With all three (the default)
the nearest such outside sample is the nearest outside sample of any kind, so this is the plain
skin above. With a subset, distances are measured to the outside samples of the chosen faces
only (distance transforms of those face sets): ``[top, bottom]`` gives a cube a solid lid and
floor of thickness t and leaves its cut sides open; on slanted walls the skin thins towards
vertical, where a wall has no top or bottom faces at all.
"""

from __future__ import annotations

from collections import OrderedDict
from collections.abc import Callable, Sequence

import numpy as np
from scipy import ndimage

FACES = ("top", "bottom", "sides")


def _bbox(mask: np.ndarray) -> tuple[int, int, int, int] | None:
    rows = np.flatnonzero(mask.any(axis=1))
    if len(rows) == 0:
        return None
    cols = np.flatnonzero(mask.any(axis=0))
    return int(rows[0]), int(rows[-1]) + 1, int(cols[0]), int(cols[-1]) + 1


class SkinField:
    """Which samples of layer k lie within ``thickness_mm`` of the chosen surface faces.

    ``inside(j)`` returns layer j's boolean inside mask (the same shape for every j; layers
    outside ``0..layer_count-1`` are empty). Results for neighbouring layers are cached, so
    consecutive layers cost about one mask and one distance transform each.
    """

    def __init__(
        self,
        inside: Callable[[int], np.ndarray],
        layer_count: int,
        dz: float,
        dy: float,
        dx: float,
        thickness_mm: float,
        faces: Sequence[str] = FACES,
    ):
        unknown = set(faces) - set(FACES)
        if unknown or not faces:
            raise ValueError(f"faces must be a non-empty subset of {FACES}")
        self._inside_fn = inside
        self.n = layer_count
        self.dz, self.dy, self.dx = dz, dy, dx
        self.t = float(thickness_mm)
        self.limit = self.t + 0.5 * min(dx, dy, dz)  # distance from samples to surface
        self.reach = int(np.floor(self.limit / dz + 1e-9))  # neighbour layers that can count
        self.faces = tuple(f for f in FACES if f in faces)
        self.all_faces = len(self.faces) == 3
        cap = 2 * self.reach + 2  # the window of consecutive layers, plus one
        self._masks: OrderedDict[int, np.ndarray | None] = OrderedDict()
        self._dist: OrderedDict[int, tuple | None] = OrderedDict()
        self._cap = cap
        self.shape: tuple[int, int] | None = None

    # ------------------------------------------------------------------ cached per layer

    def inside(self, j: int) -> np.ndarray | None:
        """Layer j's inside mask, or None when it is empty (includes j outside the part)."""
        if j in self._masks:
            self._masks.move_to_end(j)
            return self._masks[j]
        m = None
        if 0 <= j < self.n:
            m = np.asarray(self._inside_fn(j), dtype=bool)
            self.shape = m.shape
            if not m.any():
                m = None
        self._masks[j] = m
        if len(self._masks) > self._cap + 2:
            self._masks.popitem(last=False)
        return m

    def _face_set(self, j: int) -> np.ndarray | None:
        """Outside samples of layer j that bound an inside sample across a chosen face, on the
        layer padded by one sample (beyond the grid is outside, so it can hold side faces)."""
        own = self.inside(j)
        own = None if own is None else np.pad(own, 1)
        parts = []
        if "top" in self.faces and (below := self.inside(j - 1)) is not None:
            parts.append(np.pad(below, 1))
        if "bottom" in self.faces and (above := self.inside(j + 1)) is not None:
            parts.append(np.pad(above, 1))
        if "sides" in self.faces and own is not None:
            parts.append(ndimage.binary_dilation(own))  # 4-neighbours, same layer
        if not parts:
            return None
        f = np.logical_or.reduce(parts)
        if own is not None:
            f &= ~own
        return f if f.any() else None

    def _sq_distance(self, j: int) -> tuple | None:
        """Squared in-plane distance on layer j, as (r0, c0, array) over a crop; elsewhere 0
        (all faces: distance to the nearest outside sample) or None meaning "no face here"."""
        if j in self._dist:
            self._dist.move_to_end(j)
            return self._dist[j]
        if self.all_faces:
            m = self.inside(j)
            if m is None:
                res = None
            else:
                r0, r1, c0, c1 = _bbox(m)
                crop = np.pad(m[r0:r1, c0:c1], 1)  # outside beyond the crop (and the window)
                d = ndimage.distance_transform_edt(crop, sampling=(self.dy, self.dx))
                res = (r0, c0, np.square(d[1:-1, 1:-1]).astype(np.float32))
        else:
            f = self._face_set(j)
            if f is None:
                res = None
            else:
                d = ndimage.distance_transform_edt(~f, sampling=(self.dy, self.dx))
                res = (0, 0, np.square(d[1:-1, 1:-1]).astype(np.float32))
        self._dist[j] = res
        if len(self._dist) > self._cap:
            self._dist.popitem(last=False)
        return res

    # ------------------------------------------------------------------ per layer

    def squared_distance(
        self, k: int, cap_mm: float | None = None
    ) -> tuple[np.ndarray, np.ndarray] | None:
        """(inside mask, d3²) of layer k, d3² capped at ``cap_mm²`` (default: just above
        ``limit²``, as only "within the skin or not" is needed) and set to the cap outside the
        mask's bounding box."""
        ins = self.inside(k)
        if ins is None:
            return None
        cap = np.float32((cap_mm if cap_mm is not None else self.limit * 1.00005) ** 2 + 1e-12)
        best = np.full(ins.shape, cap, dtype=np.float32)
        r0, r1, c0, c1 = _bbox(ins)
        view = best[r0:r1, c0:c1]
        if self.all_faces and any(
            self.inside(k + d) is None for d in range(-self.reach, self.reach + 1)
        ):  # an empty layer within reach (the platform, the top): all of layer k is skin
            view[...] = 0.0
            return ins, best
        for delta in range(-self.reach, self.reach + 1):
            dz2 = np.float32((delta * self.dz) ** 2)
            if dz2 > cap or abs(delta) * self.dz > self.limit:
                continue
            e = self._sq_distance(k + delta)
            if e is None:
                if self.all_faces:  # an empty layer is all outside: every pixel is at Δz
                    np.minimum(view, dz2, out=view)
                continue
            er0, ec0, sq = e
            if self.all_faces:
                # d2 is 0 outside layer k+Δ's crop (all outside there), sq inside it
                term = np.full(view.shape, dz2, dtype=np.float32)
                rr0, rr1 = max(r0, er0), min(r1, er0 + sq.shape[0])
                cc0, cc1 = max(c0, ec0), min(c1, ec0 + sq.shape[1])
                if rr0 < rr1 and cc0 < cc1:
                    term[rr0 - r0 : rr1 - r0, cc0 - c0 : cc1 - c0] += sq[
                        rr0 - er0 : rr1 - er0, cc0 - ec0 : cc1 - ec0
                    ]
                np.minimum(view, term, out=view)
            else:
                np.minimum(view, sq[r0:r1, c0:c1] + dz2, out=view)
        return ins, best

    def mask(self, k: int) -> np.ndarray | None:
        """Boolean skin of layer k (inside and within the skin), or None if layer k is empty."""
        res = self.squared_distance(k)
        if res is None:
            return None
        ins, best = res
        return ins & (best <= np.float32(self.limit**2))

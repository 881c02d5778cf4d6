"""Islands: solid that starts in mid-air on a layer, found and classified layer by layer. The
one owner of island finding (:func:`floating` for ``inspect``'s read-back, :class:`LayerComponents`
for the plate, :func:`classify_layer` for the build's workers) and of the :class:`Island` record.

An island (as UVtools defines it) is a connected region of layer k (8-connected pixels) with no
pixel over solid of layer k−1: printed bottom-up, it has nothing to hang from and sticks to the
vat. Layer 0 stands on the platform and has none. Classes, from what the object's envelope (its
implicit inside test, without the lattice) says about the pixels:

- ``speck``: under ``SPECK_PX`` = 3 pixels in all (below the minimum printable feature, vendor
  guidance);
- ``overhang``: the object's own envelope starts here (an unsupported outer overhang or lowest
  point: supports belong under it);
- ``boundary-stub``: a lattice strut cut by the object's wall, starting at the wall (within
  ``band_mm`` of the envelope surface);
- ``interior``: anything else (a lattice island inside the object).

Without an envelope (reading an archive) the classes are ``speck`` and ``island``
(:func:`plain_kind`). ``inspect`` also counts a component resting on fewer than
``min_support_px`` pixels below as an island.
"""

from __future__ import annotations

from collections import Counter
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np


def _ndimage():
    """scipy.ndimage, imported on first use (it costs ~0.3 s of every CLI start otherwise)."""
    from scipy import ndimage

    return ndimage


SPECK_PX = 3  # pixels (a count, an area): an island smaller than this is a speck
EIGHT = np.ones((3, 3), dtype=bool)  # 8-connectivity, as UVtools' contour-based detection


@dataclass(frozen=True)
class Island:
    """One island: solid of layer ``layer`` (0-based) resting on nothing below.

    The build's classifier knows its first pixel (``row``, ``col``: window pixels, raster
    order) and ``part``; ``inspect`` reading an archive back measures its ``centroid_px``
    instead ((x, y) = (column, row) in image pixels). ``kind``: see the module docstring."""

    layer: int
    pixels: int
    kind: str
    row: int | None = None  # first pixel (window row, col) for locating it
    col: int | None = None
    part: str | None = None
    centroid_px: tuple[float, float] | None = None

    def to_dict(self) -> dict[str, Any]:
        """The record (dlpprep.json): the fields known, ``row``/``col`` and ``centroid_px``
        only when set."""
        out: dict[str, Any] = {"layer": self.layer, "pixels": self.pixels, "kind": self.kind}
        if self.row is not None:
            out.update(row=self.row, col=self.col)
        out["part"] = self.part
        if self.centroid_px is not None:
            out["centroid_px"] = list(self.centroid_px)
        return out


def plain_kind(pixels: int) -> str:
    """The class of an island of ``pixels`` pixels without an envelope: speck or island."""
    return "speck" if pixels < SPECK_PX else "island"


def _label(
    cur: np.ndarray, prev: np.ndarray | None, min_support_px: int = 1
) -> tuple[np.ndarray, int, np.ndarray]:
    """Labels of ``cur`` (8-connected), their count and the ids of the components resting on
    fewer than ``min_support_px`` pixels of ``prev`` (none when ``prev`` is None)."""
    labels, n = _ndimage().label(cur, structure=EIGHT)
    if n == 0 or prev is None:
        return labels, n, np.zeros(0, dtype=np.int64)
    support = np.bincount(labels[prev & cur], minlength=n + 1)
    return labels, n, np.flatnonzero(support[1:] < min_support_px) + 1


def unsupported(cur: np.ndarray, prev: np.ndarray | None) -> tuple[np.ndarray, np.ndarray]:
    """Labels of ``cur`` (8-connected) and the ids of components with no pixel over ``prev``."""
    labels, _, ids = _label(cur, prev)
    return labels, ids


def floating(
    solid: np.ndarray,
    below: np.ndarray | None,
    min_support_px: int = 1,
    pixels: list | None = None,
) -> list[tuple[int, tuple[float, float]]]:
    """Connected components (8-connected) of ``solid`` resting on fewer than ``min_support_px``
    solid pixels of the layer ``below`` (UVtools' island): (pixels, centroid (x, y) in pixels,
    pixel (i, j) covering [j, j+1) × [i, i+1)), in raster order of each island's first pixel.
    ``pixels``, if given, receives the flat indices of the islands' pixels and a component
    number for each (same number, same island).

    With ``min_support_px`` 1 only the layer's new pixels are joined (:class:`LayerComponents`:
    an island lies wholly in them), not the whole window, whose labelling scan costs ~5 ns a
    pixel however little is solid: the vertebra's inspect 40.9 → 20.6 s of CPU (measured)."""
    if below is None or not solid.any():
        return []
    if min_support_px <= 1:  # one pixel over solid holds it: only the new pixels are joined
        comps = LayerComponents(solid, below, whole=True)  # callers pass the solid's crop
        ids = comps.free()[1]
        if ids.size == 0:
            return []
        idx, n, floating_ids = comps.free_mask_flat(), comps.count, np.unique(ids)
    else:
        lab, n, floating_ids = _label(solid, below, min_support_px)
        if floating_ids.size == 0:
            return []
        is_float = np.zeros(n + 1, dtype=bool)
        is_float[floating_ids] = True
        idx = np.flatnonzero(solid)
        ids = lab.ravel()[idx]
        keep = is_float[ids]
        idx, ids = idx[keep], ids[keep]
    size = np.bincount(ids, minlength=n + 1)
    if pixels is not None:
        pixels.append((idx, ids))
    rows, cols = np.divmod(idx, solid.shape[1])
    sy = np.bincount(ids, weights=rows + 0.5, minlength=n + 1)
    sx = np.bincount(ids, weights=cols + 0.5, minlength=n + 1)
    return [(int(size[i]), (float(sx[i] / size[i]), float(sy[i] / size[i]))) for i in floating_ids]


_DIRECTIONS = ((0, 1), (1, -1), (1, 0), (1, 1), (0, -1), (-1, 1), (-1, 0), (-1, -1))
_LATER = tuple(dr > 0 or (dr == 0 and dc > 0) for dr, dc in _DIRECTIONS)  # raster-later


def _neighbour_steps(r: np.ndarray, c: np.ndarray, h: int, w: int) -> list:
    """Per 8-neighbour direction: (flat index offset, positions whose neighbour that way is
    inside the h × w array) for pixels at rows ``r``, columns ``c``."""
    inside_r = {-1: r > 0, 1: r < h - 1}
    inside_c = {-1: c > 0, 1: c < w - 1}
    out = []
    for dr, dc in _DIRECTIONS:
        if dr == 0:
            ok = inside_c[dc]
        elif dc == 0:
            ok = inside_r[dr]
        else:
            ok = inside_r[dr] & inside_c[dc]
        out.append((dr * w + dc, np.flatnonzero(ok)))
    return out


def _dilate8(m: np.ndarray) -> np.ndarray:
    """``m`` grown by its 8 neighbours (a 3 × 3 dilation within the array, edges not wrapped)."""
    d = m.copy()
    d[:, 1:] |= m[:, :-1]
    d[:, :-1] |= m[:, 1:]
    e = d.copy()
    e[1:] |= d[:-1]
    e[:-1] |= d[1:]
    return e


class LayerComponents:
    """The 8-connected components of one layer that rest on nothing below, found once and
    shared by the support planning, pruning and island classification of that layer.

    Such a component lies wholly in the layer's new growth ``cur & ~below`` (a few percent of
    the layer's solid): it is a component of the new growth with no 8-neighbour on ``cur &
    below``. So only the new pixels are labelled (a sparse graph of their 8-neighbour pairs,
    ``scipy.sparse.csgraph.connected_components``), never the whole layer. Component ids run
    in raster order of their first pixel, as ``scipy.ndimage.label`` numbers them. A
    component is *held* once any of its pixels touches solid passed to :meth:`hold`."""

    def __init__(self, cur: np.ndarray, below: np.ndarray | None, whole: bool = False):
        """``whole``: work on all of ``cur`` instead of first finding its solid's bounding box
        (the same components; for a layer already cropped to its solid, as inspect's)."""
        self.shape = cur.shape
        if whole:
            rows, cols = range(cur.shape[0]), range(cur.shape[1])
        else:
            rows, cols = np.flatnonzero(cur.any(1)), np.flatnonzero(cur.any(0))
        if len(rows):
            self.box = np.s_[rows[0] : rows[-1] + 1, cols[0] : cols[-1] + 1]
        else:
            self.box = np.s_[0:0, 0:0]
        c = cur[self.box]
        self._w = max(1, c.shape[1])
        self._idx = self._lab = np.zeros(0, dtype=np.int64)  # box-flat pixels, their ids
        self.count = 0
        self.held = np.ones(1, dtype=bool)
        if below is not None and c.size:  # (the first layer stands on the platform)
            self._label_new(c, below[self.box])

    def _label_new(self, c: np.ndarray, b: np.ndarray) -> None:
        """The free components of the new pixels ``c & ~b`` (those with no 8-neighbour on
        ``c & b``).

        A component touches old solid exactly when one of its pixels does, so the new pixels
        next to old solid (most of them: growth at the rim of what is below) are removed
        first, with one 3 × 3 dilation of the old solid on the box (a few boolean passes, in
        place of per-pixel gathers); the free components are then the components of the rest
        (``lone``) that have no new neighbour outside it. Only those few pixels are joined
        (8-neighbour pairs by binary search, scipy's connected_components); held components
        are not kept (nothing can free them)."""
        new = np.greater(c, b)
        lone = np.greater(new, _dilate8(np.logical_and(c, b)))  # new, no old neighbour
        at = np.flatnonzero(lone)
        if at.size == 0:
            return
        (h, w), newf, lonef = c.shape, new.ravel(), lone.ravel()
        r, cc = np.divmod(at, w)
        src, dst, held_px = [], [], []
        for (off, ok), later in zip(_neighbour_steps(r, cc, h, w), _LATER, strict=True):
            q = at[ok] + off
            nw, alone = newf[q], lonef[q]
            held_px.append(ok[nw > alone])  # a new neighbour that touches old: held
            if later:  # each lone-lone pair once
                pair = ok[alone]
                src.append(pair)
                dst.append(np.searchsorted(at, q[alone]))
        self._keep_free(at, np.concatenate(src), np.concatenate(dst), np.concatenate(held_px))

    def _keep_free(self, at, src, dst, held_px) -> None:
        """Label the lone pixels ``at`` (edges ``src``–``dst``), drop components with a pixel in
        ``held_px``; number the rest by their first pixel, from 1 (raster order)."""
        from scipy.sparse import coo_matrix
        from scipy.sparse.csgraph import connected_components

        n = at.size
        graph = coo_matrix((np.ones(len(src), dtype=np.int8), (src, dst)), shape=(n, n))
        count, lab = connected_components(graph, directed=False)
        held = np.zeros(count, dtype=bool)
        held[lab[held_px]] = True
        free = ~held[lab]
        at, lab = at[free], lab[free]
        if at.size == 0:
            return
        ids, first = np.unique(lab, return_index=True)
        rank = np.zeros(count, dtype=np.int64)
        rank[ids[np.argsort(first, kind="stable")]] = np.arange(1, ids.size + 1)
        self._idx, self._lab, self.count = at, rank[lab], ids.size
        self.held = np.zeros(ids.size + 1, dtype=bool)
        self.held[0] = True

    @property
    def origin(self) -> tuple[int, int]:
        """(row, col) of the layer's bounding box, where the pixel indices start."""
        return self.box[0].start, self.box[1].start

    def hold(self, below: np.ndarray) -> None:
        """Mark the components with a pixel over ``below`` (a mask of the layer's shape)."""
        if not len(self._idx):
            return
        r, c = np.divmod(self._idx, self._w)
        hit = below[self.box][r, c]
        self.held[self._lab[hit]] = True

    def drop_free(self) -> None:
        """The free components were removed from the layer (pruned): none is left free."""
        self.held[:] = True

    def free(self) -> tuple[np.ndarray, np.ndarray]:
        """(box-flat pixel indices, ids) of every pixel of a component not held, ascending."""
        keep = ~self.held[self._lab]
        return self._idx[keep], self._lab[keep]

    def component(self, j: int) -> tuple[tuple[slice, slice], np.ndarray]:
        """(bounding slices in the box, boolean mask on them) of component ``j``."""
        idx, lab = self.free()
        r, c = np.divmod(idx[lab == j], self._w)
        sl = np.s_[r.min() : r.max() + 1, c.min() : c.max() + 1]
        mask = np.zeros((sl[0].stop - sl[0].start, sl[1].stop - sl[1].start), dtype=bool)
        mask[r - sl[0].start, c - sl[1].start] = True
        return sl, mask

    def free_ids(self) -> np.ndarray:
        """Ids of the components not held, ascending."""
        return np.unique(self.free()[1])

    def sizes(self) -> np.ndarray:
        """Pixels per label (0 for held components and the background)."""
        return np.bincount(self.free()[1], minlength=self.count + 1)

    def free_mask_flat(self) -> np.ndarray:
        """Layer-flat indices (row-major on the whole layer, ascending) of the free pixels."""
        idx = self.free()[0]
        w = self._w
        r0, c0 = self.origin
        return ((idx // w + r0) * self.shape[1] + (idx % w + c0)).astype(np.int64)

    def islands(
        self,
        k: int,
        prev: np.ndarray,
        envelope: np.ndarray | None = None,
        envelope_prev: np.ndarray | None = None,
        near_wall: np.ndarray | Callable[[], np.ndarray] | None = None,
        part: str | None = None,
    ) -> list[Island]:
        """The components still free, classified as :func:`classify_layer` does (``prev``:
        what lies under the layer, used for the envelope classes)."""
        idx, lab = self.free()
        if not len(idx):
            return []
        order = np.argsort(lab, kind="stable")  # by label, raster order inside each
        idx, lab = idx[order], lab[order]
        _, first, sizes = np.unique(lab, return_index=True, return_counts=True)
        w = self._w
        r0, c0 = self.origin
        new_env = _new_envelope(envelope, prev, envelope_prev)
        if new_env is not None:
            new_env = new_env[self.box].ravel()
        near: list[np.ndarray] = []  # the wall band, on the box, once a layer asks for it

        def near_at(pix: np.ndarray) -> bool:
            if not near:
                near.append(_resolved(near_wall)[self.box].ravel())
            return bool(near[0][pix].any())

        out = []
        for f, size in zip(first, sizes, strict=True):
            pix = idx[f : f + size]
            kind = _kind(
                int(size),
                None if new_env is None else (lambda pix=pix: new_env[pix].any()),
                None if near_wall is None else (lambda pix=pix: near_at(pix)),
            )
            r, c = divmod(int(pix[0]), w)
            out.append(Island(k, int(size), kind, int(r + r0), int(c + c0), part))
        return out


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
    new_env = _new_envelope(envelope, prev, envelope_prev)
    objs = _ndimage().find_objects(labels)
    out = []
    for i in ids:
        sl = objs[i - 1]
        m = labels[sl] == i
        r, c = np.argwhere(m)[0]
        size = int(sizes[i])
        kind = _kind(
            size,
            None if new_env is None else (lambda sl=sl, m=m: new_env[sl][m].any()),
            None if near_wall is None else (lambda sl=sl, m=m: _resolved(near_wall)[sl][m].any()),
        )
        out.append(Island(k, size, kind, int(r + sl[0].start), int(c + sl[1].start), part))
    return out


def _new_envelope(envelope, prev, envelope_prev) -> np.ndarray | None:
    """Pixels of the object's section that start on this layer: its components resting on
    neither the solid nor the section of the layer below (None without a section)."""
    if envelope is None:
        return None
    below = prev if envelope_prev is None else (prev | envelope_prev)
    elab, eids = unsupported(envelope, below)
    lut = np.zeros(elab.max() + 1, dtype=bool)
    lut[eids] = True
    return lut[elab]


def _kind(size: int, on_new_envelope, near_wall) -> str:
    """An island's class from its size and two lazy tests (None: not known): does it lie on
    a new piece of the object's section, does it touch the wall band."""
    if size < SPECK_PX:
        return "speck"
    if on_new_envelope is None:
        return "island"
    if on_new_envelope():
        return "overhang"
    if near_wall is not None and near_wall():
        return "boundary-stub"
    return "interior"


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

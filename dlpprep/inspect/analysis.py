"""Print-readiness analysis of an archive's layers, in one streaming pass (two layers held).

Definitions (docs/inspect.md):
- solid: a pixel at or above ``threshold`` (128 of 255) for topology; areas and volumes count
  grey coverage (value/255), exact for binary layers and for anti-aliased ones alike.
- envelope: the 3-D convex hull of the solid voxels (each layer's solid pixel squares as a
  slab of one layer); a layer's envelope is its section at the layer's mid-plane. Exact for
  convex objects (box, cylinder, sphere, ellipsoid in any orientation) whose surface the lattice
  reaches somewhere; for a non-convex object or several parts it is larger than the object, so
  porosity reads high.
- porosity: 1 − Σ solid / Σ envelope over all layers; per layer the same ratio.
- island (UVtools): an 8-connected component of layer k (k ≥ 1) resting on fewer than
  ``min_support_px`` solid pixels of layer k−1 (default 1: touching nothing).
- empty layer: no solid pixel (all of them, including the top and the bottom).
- border: solid on the first or last row or column of the image.
- over height: layer count × layer height above the machine's Z.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from dlpprep.inspect import geometry
from dlpprep.inspect.curing import ExposureCheck
from dlpprep.inspect.features import FeatureSizes
from dlpprep.inspect.readers import Archive
from dlpprep.islands import Island, floating, plain_kind
from dlpprep.limits import MIN_FEATURE_PX
from dlpprep.masks import grey_total

MONTAGE_LAYERS = 12


def island_json(i: Island) -> dict[str, Any]:
    """An island as ``inspect --json`` lists it: layer (0-based), pixels, centroid (x, y) px."""
    cx, cy = i.centroid_px  # inspect measures every island's centroid
    return {"layer": i.layer, "pixels": i.pixels, "centroid_px": [round(cx, 2), round(cy, 2)]}


@dataclass
class PartsAnalysis:
    """A plate's parts measured apart from the pad and the pillars (:mod:`.parts`): each part's
    own envelope (3-D hull of its solid), so the gaps between parts are no envelope either."""

    mask: Any  # dlpprep.inspect.parts.PartsMask
    solid_px: list[float]  # per layer, all parts
    envelope_px: list[float]
    first_bbox: tuple[int, int, int, int] | None  # part 0's solid box (its feature sizes)
    first_hulls: list[np.ndarray]
    first_layers: list[LayerStats | None]

    @property
    def porosity(self) -> float | None:
        env = sum(self.envelope_px)
        return None if env <= 0 else 1.0 - sum(self.solid_px) / env

    def to_dict(self, voxel_mm3: float) -> dict[str, Any]:
        por = self.porosity
        return {
            "names": [p.name for p in self.mask.parts],
            "porosity": None if por is None else round(por, 5),
            "solid_volume_mm3": round(sum(self.solid_px) * voxel_mm3, 4),
            "envelope_volume_mm3": round(sum(self.envelope_px) * voxel_mm3, 4),
            "excluded": f"{self.mask.pad_layers} pad layers; "
            f"{sum(len(p.pillars) for p in self.mask.parts)} support pillars' footprints",
        }


def parts_analysis(mask: Any, stats: list[LayerStats]) -> PartsAnalysis:
    """Stitch the per-layer part statistics into each part's envelope and the parts' porosity."""
    n = len(stats)
    solid, env = [0.0] * n, [0.0] * n
    first_hulls: list[np.ndarray] = []
    first_bbox, first_layers = None, []
    for i in range(len(mask.parts)):
        per = [st.parts[i] if st.parts else None for st in stats]
        hulls = [p.hull if p is not None else np.zeros((0, 2)) for p in per]
        sections = geometry.hull3d_sections(hulls)
        for k, p in enumerate(per):
            if p is not None:
                solid[k] += p.coverage
                env[k] += max(sections[k][0], p.coverage)
        if i == 0:
            first_hulls, first_layers = [v for _, v in sections], per
            boxes = [p.box for p in per if p is not None and p.box is not None]
            if boxes:
                first_bbox = (
                    min(b[0] for b in boxes),
                    max(b[1] for b in boxes),
                    min(b[2] for b in boxes),
                    max(b[3] for b in boxes),
                )
    return PartsAnalysis(mask, solid, env, first_bbox, first_hulls, first_layers)


def part_stats(img: np.ndarray, k: int, mask: Any, threshold: int = 128) -> list:
    """Layer k's statistics of each part of a plate alone (None where it has no layer k)."""
    out: list[LayerStats | None] = []
    for i, p in enumerate(mask.parts):
        crop = mask.part_crop(img, k, i)
        if crop is None:
            out.append(None)
            continue
        st, _ = layer_stats(
            crop,
            None,
            threshold,
            offset=(p.rect[0], p.rect[2]),
            shape=img.shape,
            find_islands=False,
        )
        out.append(st)
    return out


@dataclass
class Analysis:
    archive: Archive
    threshold: int
    solid_px: list[float] = field(default_factory=list)
    envelope_px: list[float] = field(default_factory=list)
    hulls: list[np.ndarray] = field(default_factory=list)
    islands: list[Island] = field(default_factory=list)
    empty_layers: list[int] = field(default_factory=list)
    border_layers: list[int] = field(default_factory=list)
    bbox: tuple[int, int, int, int] | None = None  # row0, row1, col0, col1 (exclusive ends)
    montage_layers: list[int] = field(default_factory=list)  # evenly spaced, for previews
    features: FeatureSizes | None = None
    exposure: ExposureCheck | None = None
    parts: PartsAnalysis | None = None  # a plate's parts apart from pad and supports
    designed: dict[str, float] = field(default_factory=dict)
    issues: list[str] = field(default_factory=list)

    # ------------------------------------------------------------------------ derived numbers

    @property
    def pixel_area_mm2(self) -> float:
        px, py = self.archive.pixel_pitch_um
        return px * py / 1e6

    @property
    def voxel_mm3(self) -> float:
        return self.pixel_area_mm2 * self.archive.layer_height_mm

    @property
    def solid_volume_mm3(self) -> float:
        return float(sum(self.solid_px)) * self.voxel_mm3

    @property
    def envelope_volume_mm3(self) -> float:
        return float(sum(self.envelope_px)) * self.voxel_mm3

    @property
    def porosity(self) -> float | None:
        env = sum(self.envelope_px)
        return None if env <= 0 else 1.0 - sum(self.solid_px) / env

    @property
    def layer_porosity(self) -> list[float | None]:
        return [
            None if e <= 0 else 1.0 - s / e
            for s, e in zip(self.solid_px, self.envelope_px, strict=True)
        ]

    @property
    def height_mm(self) -> float:
        return self.archive.layer_count * self.archive.layer_height_mm

    def bbox_mm(self) -> dict[str, Any] | None:
        if self.bbox is None:
            return None
        r0, r1, c0, c1 = self.bbox
        px, py = (v / 1000.0 for v in self.archive.pixel_pitch_um)
        nz = [k for k, s in enumerate(self.solid_px) if s > 0]
        h = self.archive.layer_height_mm
        return {
            "px": {"col0": c0, "col1": c1, "row0": r0, "row1": r1},
            "min_mm": [round(c0 * px, 4), round(r0 * py, 4), round(nz[0] * h, 4)],
            "max_mm": [round(c1 * px, 4), round(r1 * py, 4), round((nz[-1] + 1) * h, 4)],
            "size_mm": [
                round((c1 - c0) * px, 4),
                round((r1 - r0) * py, 4),
                round((nz[-1] + 1 - nz[0]) * h, 4),
            ],
        }

    def to_dict(self) -> dict[str, Any]:
        a = self.archive
        px2 = self.pixel_area_mm2
        por = self.porosity
        return {
            "archive": str(a.path),
            "format": a.format,
            "machine": a.machine,
            "layer_count": a.layer_count,
            "layer_height_mm": a.layer_height_mm,
            "height_mm": round(self.height_mm, 6),
            "machine_z_mm": a.machine_z_mm,
            "resolution_px": list(a.resolution_px),
            "pixel_pitch_um": [round(v, 4) for v in a.pixel_pitch_um],
            "mirror": list(a.mirror) if a.mirror is not None else None,
            "exposure_s": a.exposure_s,
            "bottom_layer_count": a.bottom_layer_count,
            "bottom_exposure_s": a.bottom_exposure_s,
            "fade_layers": a.fade_layers,
            "layer_exposure_s": [round(t, 4) for t in a.layer_exposure_s],
            "solid_volume_mm3": round(self.solid_volume_mm3, 4),
            "resin_ml": round(self.solid_volume_mm3 / 1000.0, 5),
            "envelope": "3-D convex hull of the solid voxels, sectioned at each layer",
            "envelope_volume_mm3": round(self.envelope_volume_mm3, 4),
            "porosity": None if por is None else round(por, 5),
            "layer_porosity": [None if p is None else round(p, 5) for p in self.layer_porosity],
            "solid_area_mm2": [round(s * px2, 5) for s in self.solid_px],
            "bbox": self.bbox_mm(),
            "threshold": self.threshold,
            "islands": [island_json(i) for i in self.islands],
            "empty_layers": self.empty_layers,
            "border_layers": self.border_layers,
            "over_height": bool(
                a.machine_z_mm is not None and self.height_mm > a.machine_z_mm + 1e-9
            ),
            "parts": self.parts.to_dict(self.voxel_mm3) if self.parts else None,
            "features": self.features.to_dict() if self.features else None,
            "designed": self.designed or None,
            "exposure_check": self.exposure.to_dict() if self.exposure else None,
            "notes": a.notes,
            "issues": self.issues,
        }


@dataclass
class LayerStats:
    """What one layer adds to the analysis, computed where its mask is (a reader's or a
    renderer's worker process): image pixel coordinates, small to send between processes."""

    shape: tuple[int, int]  # (rows, cols) of the image the mask came from
    coverage: float  # grey coverage, value/255 summed (exact for binary and grey layers)
    box: tuple[int, int, int, int] | None  # solid bounding box (row0, row1, col0, col1)
    hull: np.ndarray  # convex hull vertices (x, y) of the solid pixel squares
    islands: list[tuple[int, tuple[float, float]]]  # (pixels, centroid (x, y))
    classified: list[Island] = field(default_factory=list)  # classified by the build
    parts: list[LayerStats | None] | None = None  # a plate's parts alone (inspect.parts)


Below = tuple[tuple[int, int, int, int], np.ndarray] | None  # (box, solid crop) of layer k−1


def layer_stats(
    img: np.ndarray,
    below: Below,
    threshold: int = 128,
    min_support_px: int = 1,
    *,
    first: bool = False,
    offset: tuple[int, int] = (0, 0),
    shape: tuple[int, int] | None = None,
    find_islands: bool = True,
    island_pixels: list | None = None,
) -> tuple[LayerStats, Below]:
    """Layer statistics of ``img`` (a crop of the image at ``offset`` = (row, col), or the
    whole image) and the state the next layer needs. ``below`` is what this function returned
    for the layer underneath (None: that layer was empty); layer 0 (``first``) has no islands.
    ``island_pixels``, if given, receives the islands' (rows, cols, labels) in image pixels.
    """
    shape = shape or img.shape
    box, crop = _solid_window(img, threshold)
    if box is None:
        cov = grey_total(img) / 255.0
        return LayerStats(shape, cov, None, np.zeros((0, 2)), []), None
    box = (box[0] + offset[0], box[1] + offset[0], box[2] + offset[1], box[3] + offset[1])
    solid = crop[0]
    _, verts = geometry.hull(solid)
    hull = verts + np.array([box[2], box[0]], dtype=float)
    found: list[tuple[int, tuple[float, float]]] = []
    if not first and find_islands:
        sup = np.zeros_like(solid)
        if below is not None:
            (pr0, pr1, pc0, pc1), prev = below
            r0, r1 = max(pr0, box[0]), min(pr1, box[1])
            c0, c1 = max(pc0, box[2]), min(pc1, box[3])
            if r1 > r0 and c1 > c0:
                sup[r0 - box[0] : r1 - box[0], c0 - box[2] : c1 - box[2]] = prev[
                    r0 - pr0 : r1 - pr0, c0 - pc0 : c1 - pc0
                ]
        got: list = []
        for pixels, (cx, cy) in floating(solid, sup, min_support_px, got):
            found.append((pixels, (cx + box[2], cy + box[0])))
        if island_pixels is not None and got:  # (rows, cols, label) in image pixels
            r, c = np.divmod(got[0][0], solid.shape[1])
            island_pixels.append((r + box[0], c + box[2], got[0][1]))
    return LayerStats(shape, crop[1], box, hull, found), (box, solid)


def analysis_from_stats(
    archive: Archive, threshold: int, stats: list[LayerStats], parts_mask: Any = None
) -> Analysis:
    """Stitch per-layer statistics (in layer order) into the stack's :class:`Analysis` (and,
    with ``parts_mask``, the plate's parts apart from pad and supports)."""
    res = Analysis(archive, threshold)
    n = archive.layer_count
    w, h = archive.resolution_px
    res.montage_layers = np.unique(
        np.linspace(0, n - 1, min(n, MONTAGE_LAYERS)).round().astype(int)
    ).tolist()
    bb = [h, 0, w, 0]
    for k, st in enumerate(stats):
        if st.shape != (h, w):
            raise_shape(archive, k, st.shape)
        res.solid_px.append(st.coverage)
        res.hulls.append(st.hull)
        box = st.box
        if box is None:
            res.empty_layers.append(k)
            continue
        bb = [min(bb[0], box[0]), max(bb[1], box[1]), min(bb[2], box[2]), max(bb[3], box[3])]
        if box[0] == 0 or box[1] == h or box[2] == 0 or box[3] == w:
            res.border_layers.append(k)
        res.islands += [Island(k, px, plain_kind(px), centroid_px=c) for px, c in st.islands]
    if bb[1] > bb[0]:
        res.bbox = (bb[0], bb[1], bb[2], bb[3])
    sections = geometry.hull3d_sections(res.hulls)
    res.hulls = [v for _, v in sections]
    res.envelope_px = [max(a, s) for (a, _), s in zip(sections, res.solid_px, strict=True)]
    if parts_mask is not None:
        res.parts = parts_analysis(parts_mask, stats)
    return res


def _solid_window(img: np.ndarray, threshold: int):
    """Bounding box (row0, row1, col0, col1) of the solid pixels, with (solid crop, grey
    coverage of the whole layer); (None, None) for a layer without solid."""
    if img.size == 0:
        return None, None
    rows = np.flatnonzero(img.max(axis=1))  # (max, not any: 1.7× faster on uint8 rows)
    if rows.size == 0:
        return None, None
    band = img[rows[0] : rows[-1] + 1]
    cols = np.flatnonzero(band.max(axis=0))
    nz = band[:, cols[0] : cols[-1] + 1]
    coverage = grey_total(nz) / 255.0
    solid = nz >= threshold
    sr = np.flatnonzero(solid.any(axis=1))
    if sr.size == 0:
        return None, None
    sc = np.flatnonzero(solid[sr[0] : sr[-1] + 1].any(axis=0))
    r0, c0 = int(rows[0] + sr[0]), int(cols[0] + sc[0])
    box = (r0, int(rows[0] + sr[-1]) + 1, c0, int(cols[0] + sc[-1]) + 1)
    crop = solid[sr[0] : sr[-1] + 1, sc[0] : sc[-1] + 1]
    return box, (crop, coverage)


def raise_shape(archive: Archive, k: int, shape: tuple[int, ...]) -> None:
    from dlpprep.errors import ArchiveError

    w, h = archive.resolution_px
    raise ArchiveError(
        f"layer {k + 1} ({archive.layer_names[k]}) is {shape[1]} × {shape[0]} px, "
        f"the first layer {w} × {h}"
    )


def collect_issues(res: Analysis) -> list[str]:
    """The analysis' findings as one-line warnings (what `--strict` fails on)."""
    a, out = res.archive, []
    if res.islands:
        layers = sorted({i.layer for i in res.islands})
        first = res.islands[0]
        out.append(
            f"{len(res.islands)} island(s) on {len(layers)} layer(s), first on layer "
            f"{first.layer + 1} ({first.pixels} px at x={first.centroid_px[0]:.0f}, "
            f"y={first.centroid_px[1]:.0f} px): they rest on nothing and will print loose"
        )
    if res.empty_layers:
        out.append(
            f"{len(res.empty_layers)} empty layer(s): {_ranges([k + 1 for k in res.empty_layers])}"
        )
    if res.border_layers:
        out.append(
            f"solid touches the image border on {len(res.border_layers)} layer(s) "
            f"({_ranges([k + 1 for k in res.border_layers])}): the part may be cut off"
        )
    if a.machine_z_mm is not None and res.height_mm > a.machine_z_mm + 1e-9:
        out.append(
            f"the job is {res.height_mm:.2f} mm tall, over the machine's {a.machine_z_mm:g} mm"
        )
    f = res.features
    if f is not None:
        for what, um, px in (("strut", f.strut_um, f.strut_px), ("pore", f.pore_um, f.pore_px)):
            if um is not None and px is not None and px < MIN_FEATURE_PX:
                out.append(
                    f"realised {what} {um:.0f} µm is {px:.1f} pixels, under "
                    f"{MIN_FEATURE_PX} pixels: it may not print"
                )
    if res.exposure is not None:
        out += res.exposure.issues
    out += [f"archive: {n}" for n in a.notes]
    return out


def _ranges(ks: list[int], limit: int = 6) -> str:
    """[1, 2, 3, 7] → '1–3, 7' (callers pass 1-based layer numbers, as the archive's files)."""
    parts: list[str] = []
    start = prev = ks[0]
    for k in ks[1:] + [None]:
        if k is not None and k == prev + 1:
            prev = k
            continue
        parts.append(f"{start}" if start == prev else f"{start}–{prev}")
        if k is not None:
            start = prev = k
    more = f", … ({len(parts) - limit} more)" if len(parts) > limit else ""
    return ", ".join(parts[:limit]) + more

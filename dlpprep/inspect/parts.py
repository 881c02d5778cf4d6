"""The parts of a build plate apart from its base pad and support pillars.

A plate archive's layers hold the parts, the pillars under them and the pad below. Folded
together they misreport the parts: a tall pad and pillars widen the envelope and thicken the
"struts". dlpprep.json records where each part is (its placed bounding box), how many layers the
pad has and where each pillar touches the part, so each part is measured on its own box with
the pad layers left out and every pillar's footprint (its body radius plus one pixel, up to its
tip) cleared. Clearing also clears the few part pixels within that radius of a contact point,
so a part's solid reads a little low near its supports (docs/inspect.md).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

DEFAULT_PILLAR_DIAMETER_MM = 0.4  # dlpprep.job.SupportsSpec defaults
DEFAULT_TIP_DIAMETER_MM = 0.3


@dataclass(frozen=True)
class PartBox:
    name: str
    rect: tuple[int, int, int, int]  # image pixels (row0, row1, col0, col1), mirror applied
    z_mm: tuple[float, float]
    pillars: tuple[tuple[float, float, float], ...]  # (row, col) image px centre, top z mm


@dataclass(frozen=True)
class PartsMask:
    """Where a plate's parts are in its images; small and picklable (sent to workers)."""

    parts: tuple[PartBox, ...]
    pad_layers: int
    layer_mm: float
    pillar_radius_px: float
    tip_reach_mm: float  # a pillar is drawn up to this far above its contact

    @classmethod
    def from_doc(cls, doc: dict[str, Any] | None, layer_mm: float) -> PartsMask | None:
        """From dlpprep.json (or ``ResolvedJob.info()`` plus the printer record); None when
        the job has no plate with a pad or supports (nothing to tell apart)."""
        plate = (doc or {}).get("plate")
        pr = ((doc or {}).get("printer") or {}).get("projector") or {}
        if not plate or not pr.get("resolution_px") or not pr.get("pixel_pitch_um"):
            return None
        pad = int((plate.get("pad") or {}).get("layers") or 0)
        any_sup = any(p.get("supports") for p in plate.get("parts", []))
        if pad == 0 and not any_sup:
            return None
        (w, h), (ux, uy) = pr["resolution_px"], pr["pixel_pitch_um"]
        px, py = ux / 1000.0, uy / 1000.0
        mx, my = bool(pr.get("mirror_x")), bool(pr.get("mirror_y"))
        sup = ((doc.get("job") or {}).get("supports")) or {}
        diameter = float(sup.get("diameter_mm") or DEFAULT_PILLAR_DIAMETER_MM)
        tip = float(sup.get("tip_diameter_mm") or DEFAULT_TIP_DIAMETER_MM)

        def col(x: float) -> float:
            return w - x / px if mx else x / px

        def row(y: float) -> float:
            return h - y / py if my else y / py

        parts = []
        for p in plate.get("parts", []):
            lo, hi = p["placement"]["bbox_min_mm"], p["placement"]["bbox_max_mm"]
            cs, rs = sorted((col(lo[0]), col(hi[0]))), sorted((row(lo[1]), row(hi[1])))
            rect = (
                max(0, math.floor(rs[0])),
                min(h, math.ceil(rs[1])),
                max(0, math.floor(cs[0])),
                min(w, math.ceil(cs[1])),
            )
            contacts = (p.get("supports") or {}).get("contacts_mm") or []
            pillars = tuple((row(y), col(x), float(zt)) for x, y, zt in contacts)
            parts.append(PartBox(p.get("name", ""), rect, (float(lo[2]), float(hi[2])), pillars))
        radius = diameter / 2.0 / min(px, py) + 1.0
        return cls(tuple(parts), pad, layer_mm, radius, tip + 0.2 + layer_mm)

    def part_crop(self, img: np.ndarray, k: int, i: int) -> np.ndarray | None:
        """Part i's pixels of layer k (a copy of its box, pillars cleared); None where the
        layer is pad or outside the part's height."""
        p = self.parts[i]
        z = (k + 0.5) * self.layer_mm
        if k < self.pad_layers or not (p.z_mm[0] - self.layer_mm <= z <= p.z_mm[1] + self.layer_mm):
            return None
        r0, r1, c0, c1 = p.rect
        crop = np.array(img[r0:r1, c0:c1])
        gone = self._cleared(i, z)
        if gone is not None:
            crop.ravel()[gone] = 0
        return crop

    def _cleared(self, i: int, z: float) -> np.ndarray | None:
        """Flat indices (in part i's box) of the pillar footprints still standing at height z:
        the pillars whose top + tip reach is at or above z. Each pillar's disc is computed once
        and each set of standing pillars joined once (per process: the set changes only where
        z passes a pillar's top)."""
        p = self.parts[i]
        if not p.pillars:
            return None
        cache = self.__dict__.setdefault("_cache", {})  # not a field: eq, hash, repr ignore it
        if ("discs", i) not in cache:
            tops = np.array([t for _, _, t in p.pillars], dtype=float) + self.tip_reach_mm
            cache[("discs", i)] = (tops, [self._disc(p, pr, pc) for pr, pc, _ in p.pillars])
        tops, discs = cache[("discs", i)]
        standing = np.flatnonzero(z <= tops)
        key = ("set", i, standing.tobytes())
        if key not in cache:
            for old in [k for k in cache if k[0] == "set" and k[1] == i]:
                del cache[old]  # z only rises: an earlier set is not asked for again
            got = [discs[j] for j in standing if discs[j].size]
            cache[key] = np.concatenate(got) if got else None
        return cache[key]

    def _disc(self, p: PartBox, pr: float, pc: float) -> np.ndarray:
        """Flat indices in ``p``'s box of the pixels whose centre lies within
        ``pillar_radius_px`` of the pillar centre (row ``pr``, col ``pc``, image px)."""
        r0, r1, c0, c1 = p.rect
        rad = self.pillar_radius_px
        a, b = max(r0, math.floor(pr - rad)), min(r1, math.ceil(pr + rad) + 1)
        e, f = max(c0, math.floor(pc - rad)), min(c1, math.ceil(pc + rad) + 1)
        if a >= b or e >= f:
            return np.zeros(0, dtype=np.intp)
        rr = (np.arange(a, b) + 0.5 - pr)[:, None]
        cc = (np.arange(e, f) + 0.5 - pc)[None, :]
        ii, jj = np.nonzero(rr * rr + cc * cc <= rad * rad)
        return (ii + (a - r0)) * (c1 - c0) + (jj + (e - c0))

    def masked_layers(self, layers, i: int, start: int = 0):
        """``layers`` (full images from layer ``start`` on) with everything but part i zeroed."""
        r0, r1, c0, c1 = self.parts[i].rect
        for k, img in enumerate(layers, start=start):
            out = np.zeros_like(img)
            crop = self.part_crop(img, k, i)
            if crop is not None:
                out[r0:r1, c0:c1] = crop
            yield out
